//! The three-wheeled omnidirectional robot's dynamic model, paper eq. 13–15, shared by the
//! plant (which integrates it) and the controller (which inverts it, eq. 16).
//!
//! **Derivation.** Wheel `i` sits at angle `φ_i` (body frame) at distance `L` from the
//! centre; its drive direction in the world is `d_i = (−sin(θ+φ_i), cos(θ+φ_i))`. An omni
//! wheel rolls along `d_i` only, so `r ω_i = d_i·v + L θ̇`. Eq. 13 gives the traction force
//! `D_i = (k u_i − c ω_i − I_ω ω̇_i) / r`, and Newton–Euler `m a = Σ D_i d_i`,
//! `I_v θ̈ = L Σ D_i`. With three wheels 120° apart `Σ d_i = 0`, `Σ d_i d_iᵀ = 3/2 I` and
//! `Σ d_i n_iᵀ = 3/2 J` (`n_i` the radial direction, `J` the 90° rotation), which yields
//!
//! ```text
//! ẍ = (−3c ẋ − 3I_ω θ̇ ẏ + 2kr Σ d_ix u_i) / (3I_ω + 2mr²)
//! ÿ = (−3c ẏ + 3I_ω θ̇ ẋ + 2kr Σ d_iy u_i) / (3I_ω + 2mr²)
//! θ̈ = (−3cL² θ̇ + krL Σ u_i) / (3I_ω L² + I_v r²)
//! ```
//!
//! **Against the print.** A(x) of eq. 15 agrees term by term. B(x) does not: we place the
//! wheels at `φ = 150°, 30°, 270°` (wheel 3 under the robot's centre on the −y_b side,
//! driving along +x_b), which reproduces the print's third column and second row exactly,
//! but the print's first row reads `−(√3 sinθ − cosθ)` and `(√3 sinθ − cosθ)` for wheels 1
//! and 2 where the derivation gives `(√3 sinθ − cosθ)` and `−(√3 sinθ + cosθ)`. At θ = 0 the
//! printed columns 1 and 2 are exactly opposite, so the three printed drive directions do
//! not sum to zero and cannot be three wheels 120° apart. We use the derivation.
//!
//! ```
//! use omnifuzz_common::robot::{RobotParams, RobotState};
//! let p = RobotParams::default();
//! let s = RobotState { x: 0.0, y: 0.0, theta: 0.3, vx: 0.5, vy: -0.2, omega: 0.1 };
//! // Feedback linearization (eq. 16) is exact: u = B⁻¹(u* − A x) gives ẋ = u*.
//! let want = nalgebra::Vector3::new(0.4, -0.3, 0.0);
//! let u = p.feedback_linearize(&s, &want).unwrap();
//! let got = p.acceleration(&s, &u);
//! assert!((got - want).norm() < 1e-12);
//! ```

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Body-frame angles of the three wheels (see the module doc for why these).
pub const WHEEL_ANGLES: [f64; 3] =
    [5.0 * core::f64::consts::PI / 6.0, core::f64::consts::PI / 6.0, 3.0 * core::f64::consts::FRAC_PI_2];

/// `(sin φ_i, cos φ_i)` of [`WHEEL_ANGLES`], exactly (to the nearest double): the drive
/// directions at any heading follow from one `sin_cos(θ)` by the angle-addition formulas,
/// instead of one per wheel, in the plant's four RK4 stages and the controller's inverse.
const WHEEL_SIN_COS: [(f64, f64); 3] = [(0.5, -HALF_SQRT_3), (0.5, HALF_SQRT_3), (-1.0, 0.0)];
const HALF_SQRT_3: f64 = 0.866_025_403_784_438_6;

/// Physical parameters. The paper gives none; the defaults describe a small research
/// robot: 10 kg, 5 cm wheels on a 0.2 m arm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotParams {
    /// Robot mass `m`, kg.
    pub mass_kg: f64,
    /// Wheel inertia about its shaft `I_ω`, kg·m²: a 0.3 kg, 5 cm solid wheel, ½·m_w·r².
    pub wheel_inertia: f64,
    /// Body inertia about the vertical axis `I_v`, kg·m²: a 10 kg disc of radius 0.25 m.
    pub body_inertia: f64,
    /// Viscous friction of a wheel `c`, N·m·s/rad: light bearing and gearbox drag.
    pub wheel_friction: f64,
    /// Driving gain `k` (torque per unit input): inputs are motor torques in N·m.
    pub drive_gain: f64,
    /// Wheel radius `r`, m.
    pub wheel_radius_m: f64,
    /// Distance from the centre to each wheel `L`, m.
    pub wheel_base_m: f64,
    /// Actuator limit `|u_i| ≤ u_max`, N·m: 20 N of traction per wheel at r = 5 cm.
    pub torque_limit: f64,
    /// Footprint radius, for collision checks, m.
    pub radius_m: f64,
}

impl Default for RobotParams {
    fn default() -> Self {
        RobotParams {
            mass_kg: 10.0,
            wheel_inertia: 0.5 * 0.3 * 0.05 * 0.05,
            body_inertia: 0.5 * 10.0 * 0.25 * 0.25,
            wheel_friction: 1e-3,
            drive_gain: 1.0,
            wheel_radius_m: 0.05,
            wheel_base_m: 0.2,
            torque_limit: 1.0,
            radius_m: 0.25,
        }
    }
}

/// Pose and velocity in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RobotState {
    /// Position along `x`, m.
    pub x: f64,
    /// Position along `y`, m.
    pub y: f64,
    /// Heading θ, rad.
    pub theta: f64,
    /// Velocity ẋ, m/s.
    pub vx: f64,
    /// Velocity ẏ, m/s.
    pub vy: f64,
    /// Turn rate θ̇, rad/s.
    pub omega: f64,
}

impl RobotState {
    /// The velocity state of eq. 14, `x = [ẋ, ẏ, θ̇]ᵀ`.
    pub fn velocity(&self) -> Vector3<f64> {
        Vector3::new(self.vx, self.vy, self.omega)
    }

    /// The translational speed `|(ẋ, ẏ)|`, m/s.
    pub fn speed(&self) -> f64 {
        crate::bearing::length(self.vx, self.vy)
    }

    /// From `[x, y, θ, ẋ, ẏ, θ̇]` (the wire's order, `SensorFrame::robot`).
    #[inline]
    pub fn from_array(a: [f64; 6]) -> RobotState {
        RobotState { x: a[0], y: a[1], theta: a[2], vx: a[3], vy: a[4], omega: a[5] }
    }

    /// As `[x, y, θ, ẋ, ẏ, θ̇]`.
    #[inline]
    pub fn to_array(&self) -> [f64; 6] {
        [self.x, self.y, self.theta, self.vx, self.vy, self.omega]
    }
}

/// The wheel inputs `u = [u1, u2, u3]ᵀ`, N·m.
pub type WheelTorques = Vector3<f64>;

/// x², as `powi(2)` gives it (one rounding), in core.
#[inline]
fn sq(x: f64) -> f64 {
    x * x
}

impl RobotParams {
    fn translational_denominator(&self) -> f64 {
        3.0 * self.wheel_inertia + 2.0 * self.mass_kg * sq(self.wheel_radius_m)
    }

    fn rotational_denominator(&self) -> f64 {
        3.0 * self.wheel_inertia * sq(self.wheel_base_m) + self.body_inertia * sq(self.wheel_radius_m)
    }

    /// A(x) of eq. 15.
    pub fn a_matrix(&self, s: &RobotState) -> Matrix3<f64> {
        let dt = self.translational_denominator();
        let c = -3.0 * self.wheel_friction / dt;
        let g = 3.0 * self.wheel_inertia * s.omega / dt;
        let rot = -3.0 * self.wheel_friction * sq(self.wheel_base_m) / self.rotational_denominator();
        Matrix3::new(c, -g, 0.0, g, c, 0.0, 0.0, 0.0, rot)
    }

    /// The gains of B(x): translational `2kr / (3I_ω + 2mr²)` and rotational
    /// `krL / (3I_ω L² + I_v r²)`.
    fn b_gains(&self) -> (f64, f64) {
        let kt = 2.0 * self.drive_gain * self.wheel_radius_m / self.translational_denominator();
        let kr = self.drive_gain * self.wheel_radius_m * self.wheel_base_m / self.rotational_denominator();
        (kt, kr)
    }

    /// B(x) of eq. 15, from the derivation (see the module doc for how it differs from the print).
    pub fn b_matrix(&self, s: &RobotState) -> Matrix3<f64> {
        let (kt, kr) = self.b_gains();
        let mut b = Matrix3::zeros();
        for (i, (dx, dy)) in drive_directions(s.theta).into_iter().enumerate() {
            b[(0, i)] = kt * dx;
            b[(1, i)] = kt * dy;
            b[(2, i)] = kr;
        }
        b
    }

    /// `ẋ = A(x)x + B(x)u`, eq. 14: the accelerations `[ẍ, ÿ, θ̈]`.
    pub fn acceleration(&self, s: &RobotState, u: &WheelTorques) -> Vector3<f64> {
        self.a_matrix(s) * s.velocity() + self.b_matrix(s) * u
    }

    /// Input feedback linearization, eq. 16: `u = B(x)⁻¹(u* − A(x)x)`, so that `ẋ = u*`.
    /// `None` if B(x) is singular, which it never is for positive parameters, or the result
    /// is not finite (a NaN state). B(x) is inverted in closed form (see
    /// [`Dynamics::torques`]).
    pub fn feedback_linearize(&self, s: &RobotState, desired: &Vector3<f64>) -> Option<WheelTorques> {
        self.dynamics().torques(s, desired)
    }

    /// Eq. 14–16's constants, worked out once (the plant and the controller keep them, and
    /// pay none of the divisions of A and B per cycle).
    pub fn dynamics(&self) -> Dynamics {
        let (kt, kr) = self.b_gains();
        let dt = self.translational_denominator();
        Dynamics {
            friction: -3.0 * self.wheel_friction / dt,
            gyro: 3.0 * self.wheel_inertia / dt,
            rotation: -3.0 * self.wheel_friction * sq(self.wheel_base_m) / self.rotational_denominator(),
            kt,
            kr,
            inv_kt: 2.0 / (3.0 * kt),
            inv_kr: 1.0 / (3.0 * kr),
        }
    }

    /// The safe-stop braking law: decelerate at `decel` (m/s²) against the velocity, never
    /// past rest within one period `dt`, and damp any rotation; linearized like the
    /// controller's command and saturated to the actuator limit.
    pub fn brake(&self, s: &RobotState, decel: f64, dt: f64) -> WheelTorques {
        let speed = s.speed();
        let a = if speed > 0.0 { (decel).min(speed / dt) / speed } else { 0.0 };
        let desired = Vector3::new(-a * s.vx, -a * s.vy, -(s.omega / dt).clamp(-decel, decel));
        let u = self.feedback_linearize(s, &desired).unwrap_or_else(Vector3::zeros);
        self.saturate(&u).0
    }

    /// Applies the actuator limit by scaling the whole vector, so the commanded
    /// acceleration keeps its direction (clamping each wheel alone would bend it).
    #[inline]
    pub fn saturate(&self, u: &WheelTorques) -> (WheelTorques, bool) {
        let peak = u.amax();
        if peak > self.torque_limit { (u * (self.torque_limit / peak), true) } else { (*u, false) }
    }
}

/// The robot's dynamics (eq. 14) and their inversion (eq. 16) for one set of
/// [`RobotParams`], with every constant of A(x) and B(x) worked out once, from
/// [`RobotParams::dynamics`]: what the plant integrates and the controller inverts.
///
/// ```
/// use omnifuzz_common::robot::{RobotParams, RobotState};
/// let p = RobotParams::default();
/// let d = p.dynamics();
/// let s = RobotState { theta: 0.3, vx: 0.5, omega: 0.1, ..Default::default() };
/// let want = nalgebra::Vector3::new(0.4, -0.3, 0.0);
/// let u = d.torques(&s, &want).unwrap();
/// assert_eq!(Some(u), p.feedback_linearize(&s, &want));
/// assert!((d.acceleration(&s, &u) - want).norm() < 1e-12);
/// assert!((d.acceleration(&s, &u) - p.acceleration(&s, &u)).norm() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dynamics {
    /// A's translational damping, `−3c / (3I_ω + 2mr²)`.
    friction: f64,
    /// A's gyroscopic coupling per unit θ̇, `3I_ω / (3I_ω + 2mr²)`.
    gyro: f64,
    /// A's rotational damping.
    rotation: f64,
    /// B's translational gain `k_t`.
    kt: f64,
    /// B's rotational gain `k_r`.
    kr: f64,
    /// `2 / (3k_t)`.
    inv_kt: f64,
    /// `1 / (3k_r)`.
    inv_kr: f64,
}

impl Dynamics {
    /// `ẋ = A(x)x + B(x)u`, eq. 14, written out: `A(x)` has the damping on its diagonal
    /// and the gyroscopic coupling `±3I_ω θ̇ / (3I_ω + 2mr²)` off it, `B(x)` the drive
    /// directions scaled by `k_t` over the constant row `k_r`.
    #[inline]
    pub fn acceleration(&self, s: &RobotState, u: &WheelTorques) -> Vector3<f64> {
        self.acceleration_with(s, &self.body_drive(u))
    }

    /// `B(x)u` in the body frame, where it does not depend on the state: the wheels' push
    /// `k_t Σ u_i (−sin φ_i, cos φ_i)` and turn `k_r Σ u_i`. The plant holds `u` over a
    /// step, so its RK4 stages work this out once and each only turns the push by its θ.
    #[inline]
    pub fn body_drive(&self, u: &WheelTorques) -> BodyDrive {
        let [(s0, c0), (s1, c1), (s2, c2)] = WHEEL_SIN_COS;
        BodyDrive {
            push: (
                -self.kt * (s0 * u[0] + s1 * u[1] + s2 * u[2]),
                self.kt * (c0 * u[0] + c1 * u[1] + c2 * u[2]),
            ),
            turn: self.kr * (u[0] + u[1] + u[2]),
        }
    }

    /// `ẋ = A(x)x + B(x)u` with `B(x)u` given by its body-frame [`BodyDrive`]: the drive
    /// directions at heading θ are those at 0 turned by θ, so `B(x)u` is the push turned
    /// by θ over the turn.
    #[inline]
    pub fn acceleration_with(&self, s: &RobotState, drive: &BodyDrive) -> Vector3<f64> {
        let g = self.gyro * s.omega;
        let (st, ct) = crate::math::sin_cos(s.theta);
        let (px, py) = drive.push;
        Vector3::new(
            self.friction * s.vx - g * s.vy + (ct * px - st * py),
            g * s.vx + self.friction * s.vy + (st * px + ct * py),
            self.rotation * s.omega + drive.turn,
        )
    }

    /// `u = B(x)⁻¹(u* − A(x)x)`. B(x) is inverted in closed form: its columns are
    /// `(k_t d_i, k_r)` with the drive directions 120° apart, so `Σ d_i = 0` and
    /// `Σ d_i d_iᵀ = 3/2 I` give `u_i = 2/(3k_t) d_i·f + f_θ/(3k_r)` for `f = u* − A(x)x`.
    /// `None` if B(x) is singular (a zero gain), or the result is not finite.
    #[inline]
    pub fn torques(&self, s: &RobotState, desired: &Vector3<f64>) -> Option<WheelTorques> {
        let g = self.gyro * s.omega;
        let f = Vector3::new(
            desired.x - (self.friction * s.vx - g * s.vy),
            desired.y - (g * s.vx + self.friction * s.vy),
            desired.z - self.rotation * s.omega,
        );
        let cr = f.z * self.inv_kr;
        let d = drive_directions(s.theta);
        let u = WheelTorques::from_fn(|i, _| self.inv_kt * (d[i].0 * f.x + d[i].1 * f.y) + cr);
        u.iter().all(|v| v.is_finite()).then_some(u)
    }
}

/// What held wheel torques do to the body, in its own frame ([`Dynamics::body_drive`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyDrive {
    /// `k_t Σ u_i (−sin φ_i, cos φ_i)`: the translational push at heading 0.
    push: (f64, f64),
    /// `k_r Σ u_i`.
    turn: f64,
}

/// The wheels' drive directions `d_i = (−sin(θ+φ_i), cos(θ+φ_i))` in the world frame.
#[inline]
fn drive_directions(theta: f64) -> [(f64, f64); 3] {
    let (st, ct) = crate::math::sin_cos(theta);
    WHEEL_SIN_COS.map(|(sp, cp)| (-(st * cp + ct * sp), ct * cp - st * sp))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_closed_form_inverse_is_the_factorized_one() {
        let p = RobotParams { wheel_inertia: 0.01, wheel_friction: 0.05, ..Default::default() };
        for k in 0..200 {
            let t = k as f64 * 0.173;
            let s = RobotState {
                theta: 7.0 * t.sin(),
                vx: t.cos(),
                vy: -0.4,
                omega: 0.3 * t.sin(),
                ..Default::default()
            };
            let want = Vector3::new((2.0 * t).sin(), (3.0 * t).cos(), 0.1 * t.sin());
            let lu = p.b_matrix(&s).lu().solve(&(want - p.a_matrix(&s) * s.velocity())).unwrap();
            let closed = p.feedback_linearize(&s, &want).unwrap();
            assert!((lu - closed).norm() <= 1e-12 * lu.norm().max(1.0), "{lu} vs {closed}");
        }
        assert_eq!(
            RobotParams { drive_gain: 0.0, ..Default::default() }
                .feedback_linearize(&RobotState::default(), &Vector3::zeros()),
            None
        );
    }

    #[test]
    fn wheel_sines_and_cosines_are_the_wheel_angles() {
        for (phi, (s, c)) in WHEEL_ANGLES.iter().zip(WHEEL_SIN_COS) {
            assert!((phi.sin() - s).abs() < 1e-15 && (phi.cos() - c).abs() < 1e-15);
        }
    }

    /// Newton–Euler written out per wheel, independently of A and B: the traction force
    /// of each wheel from eq. 13, summed into the body's force and torque.
    fn newton_euler(p: &RobotParams, s: &RobotState, u: &WheelTorques) -> Vector3<f64> {
        // Unknown accelerations appear on both sides (through ω̇_i): solve the 3×3 system
        // M a = f assembled wheel by wheel.
        let mut m = Matrix3::zeros();
        let mut f = Vector3::zeros();
        m[(0, 0)] = p.mass_kg;
        m[(1, 1)] = p.mass_kg;
        m[(2, 2)] = p.body_inertia;
        for (i, phi) in WHEEL_ANGLES.iter().enumerate() {
            let a = s.theta + phi;
            let d = nalgebra::Vector2::new(-a.sin(), a.cos());
            let d_dot = -s.omega * nalgebra::Vector2::new(a.cos(), a.sin());
            let v = nalgebra::Vector2::new(s.vx, s.vy);
            let w = (d.dot(&v) + p.wheel_base_m * s.omega) / p.wheel_radius_m;
            // ω̇_i = (ḋ·v + d·a + L θ̈) / r; D_i = (k u − c ω − I_ω ω̇) / r.
            let known = (p.drive_gain * u[i]
                - p.wheel_friction * w
                - p.wheel_inertia * d_dot.dot(&v) / p.wheel_radius_m)
                / p.wheel_radius_m;
            let coef = p.wheel_inertia / p.wheel_radius_m.powi(2);
            // m a − Σ D_i d_i = 0 and I_v θ̈ − L Σ D_i = 0, with D_i = known − coef (d·a + L θ̈).
            for row in 0..2 {
                f[row] += known * d[row];
                m[(row, 0)] += coef * d[row] * d[0];
                m[(row, 1)] += coef * d[row] * d[1];
                m[(row, 2)] += coef * d[row] * p.wheel_base_m;
            }
            f[2] += p.wheel_base_m * known;
            m[(2, 0)] += p.wheel_base_m * coef * d[0];
            m[(2, 1)] += p.wheel_base_m * coef * d[1];
            m[(2, 2)] += p.wheel_base_m * coef * p.wheel_base_m;
        }
        m.lu().solve(&f).unwrap()
    }

    #[test]
    fn model_matches_newton_euler() {
        let p = RobotParams { wheel_inertia: 0.01, wheel_friction: 0.05, ..Default::default() };
        for k in 0..50 {
            let t = k as f64;
            let s = RobotState {
                x: 0.0,
                y: 0.0,
                theta: 0.37 * t,
                vx: (0.7 * t).sin(),
                vy: (1.3 * t).cos(),
                omega: 0.5 * (0.9 * t).sin(),
            };
            let u = Vector3::new((0.3 * t).sin(), (0.5 * t).cos(), 0.2 - 0.01 * t);
            let a = p.acceleration(&s, &u);
            let b = newton_euler(&p, &s, &u);
            assert!((a - b).norm() < 1e-10, "{a} vs {b}");
            // The plant's form, the body-frame push turned by θ, is the same model.
            let d = p.dynamics();
            let c = d.acceleration_with(&s, &d.body_drive(&u));
            assert!((c - a).norm() < 1e-12 * a.norm().max(1.0), "{c} vs {a}");
        }
    }

    #[test]
    fn drive_directions_sum_to_zero_and_third_column_matches_the_print() {
        let p = RobotParams::default();
        let s = RobotState { theta: 0.4, ..Default::default() };
        let b = p.b_matrix(&s);
        let sum = b.column(0) + b.column(1) + b.column(2);
        assert!(sum[0].abs() < 1e-12 && sum[1].abs() < 1e-12);
        let kt = 2.0 * p.drive_gain * p.wheel_radius_m / p.translational_denominator();
        assert!((b[(0, 2)] - kt * 0.4f64.cos()).abs() < 1e-12);
        assert!((b[(1, 2)] - kt * 0.4f64.sin()).abs() < 1e-12);
    }

    #[test]
    fn braking_stops_the_robot_within_the_actuator_limit() {
        let p = RobotParams::default();
        let mut s = RobotState { vx: 0.8, vy: -0.5, omega: 0.3, ..Default::default() };
        let dt = 1e-3;
        let mut t = 0.0;
        while s.speed() > 1e-6 || s.omega.abs() > 1e-6 {
            let u = p.brake(&s, 1.0, dt);
            assert!(u.amax() <= p.torque_limit + 1e-12);
            let a = p.acceleration(&s, &u);
            // Explicit Euler is enough to check the law's direction and bound.
            s.vx += a[0] * dt;
            s.vy += a[1] * dt;
            s.omega += a[2] * dt;
            t += dt;
            assert!(t < 2.0, "not at rest after 2 s: {s:?}");
        }
        // 0.94 m/s at 1 m/s² takes ~0.94 s.
        assert!(t > 0.8, "stopped implausibly fast: {t}");
    }

    #[test]
    fn saturation_keeps_direction() {
        let p = RobotParams::default();
        let (u, hit) = p.saturate(&Vector3::new(3.0, -1.5, 0.5));
        assert!(hit);
        assert!((u.amax() - p.torque_limit).abs() < 1e-15);
        assert!((u[1] / u[0] + 0.5).abs() < 1e-15);
    }
}
