//! The one bearing convention of omnifuzz, used by the angle fuzzy system (paper Table 3),
//! the controller that computes its inputs, and every plot.
//!
//! * Angles are in **radians**.
//! * The world frame is right-handed: `x` to the right, `y` up, angles counter-clockwise
//!   from `+x`.
//! * A *bearing* is measured from a reference direction (the controller uses the robot's
//!   direction of motion, see `omnifuzz_controller`), counter-clockwise positive, and is
//!   wrapped into `(-π, π]`.
//! * **Left** is positive (counter-clockwise of the reference), **right** negative.
//!   **Up** means ahead (`|bearing| < π/2`), **down** means behind (`|bearing| > π/2`).
//!   So the paper's four quadrants are `LU = (0, π/2)`, `LD = (π/2, π]`,
//!   `RU = (-π/2, 0)`, `RD = (-π, -π/2)`, and `Z` (target dead ahead) is `0`.
//! * The rotation angle α (the angle system's output) follows the same rule: positive
//!   steers left ("1 step to left" is `+STEP`), negative right.
//!
//! ```
//! use omnifuzz_common::bearing::{bearing_from, wrap_angle, Quadrant};
//! use std::f64::consts::PI;
//!
//! // Moving along +x, a point up and to the left (in world terms) is ahead-left.
//! let b = bearing_from(0.0, (0.0, 0.0), (1.0, 1.0));
//! assert!((b - PI / 4.0).abs() < 1e-12);
//! assert_eq!(Quadrant::of(b), Quadrant::LeftUp);
//! assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
//! ```

use core::f64::consts::{FRAC_PI_2, PI, TAU};

/// Size of one "step" of the rotation angle α (the angle system's output terms
/// 1SL/1SR sit at ±STEP, 2SL/2SR at ±2·STEP). 45° lets "2 steps" turn the force
/// perpendicular to the motion, the most a steering (not braking) command should do.
pub const ALPHA_STEP: f64 = PI / 4.0;

/// The length of the plane vector `(x, y)`: `√(x² + y²)` without `hypot`'s guard against
/// overflow, which distances and speeds on a floor (metres, metres per second) never come
/// near, and which costs several times the square root on the loop's every cycle.
#[inline]
pub fn length(x: f64, y: f64) -> f64 {
    crate::math::sqrt(x * x + y * y)
}

/// Wraps an angle into `(-π, π]`.
///
/// An angle already there is returned as it is (most are: a bearing, a heading error),
/// which also spares the `fmod` the general case costs.
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    let mut w = crate::math::rem_euclid(a, TAU); // [0, 2π)
    if w > PI {
        w -= TAU;
    }
    w
}

/// Bearing of `to` seen from `from`, relative to the reference direction `reference`
/// (an absolute world angle), in the convention of this module.
pub fn bearing_from(reference: f64, from: (f64, f64), to: (f64, f64)) -> f64 {
    let absolute = crate::math::atan2(to.1 - from.1, to.0 - from.0);
    wrap_angle(absolute - reference)
}

/// The paper's crisp quadrant names, for reports and tests (the FIS itself uses fuzzy
/// memberships over the same quadrants).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quadrant {
    /// Ahead-left, `(0, π/2)`; `0` itself counts as `LeftUp`.
    LeftUp,
    /// Behind-left, `[π/2, π]`.
    LeftDown,
    /// Ahead-right, `(-π/2, 0)`.
    RightUp,
    /// Behind-right, `(-π, -π/2]`.
    RightDown,
}

impl Quadrant {
    /// The quadrant a (wrapped) bearing falls in.
    pub fn of(bearing: f64) -> Quadrant {
        let b = wrap_angle(bearing);
        if b >= 0.0 {
            if b < FRAC_PI_2 { Quadrant::LeftUp } else { Quadrant::LeftDown }
        } else if b > -FRAC_PI_2 {
            Quadrant::RightUp
        } else {
            Quadrant::RightDown
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_lands_in_half_open_interval() {
        for k in -20..=20 {
            let a = k as f64 * 0.7;
            let w = wrap_angle(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            assert!(((a - w) / TAU - ((a - w) / TAU).round()).abs() < 1e-9);
        }
        assert_eq!(wrap_angle(-PI), PI);
        assert_eq!(wrap_angle(PI), PI);
    }

    #[test]
    fn left_is_counter_clockwise_of_the_reference() {
        // Moving along +y: a point at -x is to the left.
        let b = bearing_from(FRAC_PI_2, (0.0, 0.0), (-1.0, 0.1));
        assert!(b > 0.0);
        assert_eq!(Quadrant::of(b), Quadrant::LeftUp);
        let b = bearing_from(FRAC_PI_2, (0.0, 0.0), (1.0, -0.1));
        assert_eq!(Quadrant::of(b), Quadrant::RightDown);
    }
}
