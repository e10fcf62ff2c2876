//! The obstacle's kinematic state — one type for the plant's truth, the filter's estimate,
//! the controller's input and the log — and the one place its order and its
//! constant-velocity extrapolation are written.
//!
//! Paper eq. 8 orders the state `X = (x, ẋ, y, ẏ)`; that order is the EKF's (its `A`, `B`
//! and `H` are written for it) and the wire's (`ObstacleEstimate::state`). Everywhere else
//! the fields are named, so no caller reorders four numbers by hand.
//!
//! ```
//! use omnifuzz_common::obstacle::ObstacleState;
//! let o = ObstacleState { x: 1.0, y: 2.0, vx: 0.5, vy: -1.0 };
//! assert_eq!(o.to_eq8(), [1.0, 0.5, 2.0, -1.0]);
//! assert_eq!(ObstacleState::from_eq8(o.to_eq8()), o);
//! let later = o.extrapolate(2.0);
//! assert_eq!((later.x, later.y), (2.0, 0.0));
//! ```

use nalgebra::Vector4;

/// Position (m) and velocity (m/s) of the obstacle in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ObstacleState {
    /// Position along `x`, m.
    pub x: f64,
    /// Position along `y`, m.
    pub y: f64,
    /// Velocity along `x`, m/s.
    pub vx: f64,
    /// Velocity along `y`, m/s.
    pub vy: f64,
}

impl ObstacleState {
    /// Every field NaN: what a log row holds where there is no estimate.
    pub const NAN: ObstacleState = ObstacleState { x: f64::NAN, y: f64::NAN, vx: f64::NAN, vy: f64::NAN };

    /// From eq. 8's order `(x, ẋ, y, ẏ)` (the wire's and the filter's).
    pub fn from_eq8(s: [f64; 4]) -> ObstacleState {
        ObstacleState { x: s[0], vx: s[1], y: s[2], vy: s[3] }
    }

    /// In eq. 8's order `(x, ẋ, y, ẏ)`.
    #[inline]
    pub fn to_eq8(&self) -> [f64; 4] {
        [self.x, self.vx, self.y, self.vy]
    }

    /// From the filter's state vector (eq. 8's order).
    #[inline]
    pub fn from_vector(v: &Vector4<f64>) -> ObstacleState {
        ObstacleState::from_eq8([v[0], v[1], v[2], v[3]])
    }

    /// As the filter's state vector (eq. 8's order).
    pub fn to_vector(&self) -> Vector4<f64> {
        Vector4::from(self.to_eq8())
    }

    /// Where the obstacle is `dt` seconds later at constant velocity (eq. 9 without the
    /// noise): what the controller assumes of a track it has not heard of since.
    pub fn extrapolate(&self, dt: f64) -> ObstacleState {
        ObstacleState { x: self.x + self.vx * dt, y: self.y + self.vy * dt, ..*self }
    }

    /// The position `(x, y)`.
    pub fn position(&self) -> (f64, f64) {
        (self.x, self.y)
    }
}
