//! The potential-field baseline: Ge & Cui, "Dynamic motion planning for mobile robots
//! using potential field method", Autonomous Robots 13 (2002) — the paper's ref. [16] —
//! on the same estimate and the same feedback linearization as the fuzzy controller, so
//! that comparing the two compares control laws, not sensing.
//!
//! **Attraction** (Ge & Cui eq. 3–4, with their exponents `m = n = 2`): the potential
//! `U_att = α_p ‖p_t − p‖² + α_v ‖v_t − v‖²` on the relative position *and velocity* to the
//! target gives the virtual force `2α_p (p_t − p) + 2α_v (v_t − v)`, a spring to the target
//! and a damper to its velocity (here 0: the target stands still). The spring is capped at
//! `2α_v · cruise_speed`, so in free space the robot settles at the cruise speed instead of
//! accelerating for as long as the target is far.
//!
//! **Repulsion** (their eq. 14–20), from the obstacle's estimated position and velocity:
//! with `ρ_s` the distance between the two bodies' edges, `n_RO` the unit vector from the
//! robot to the obstacle, `v_RO = (v − v_o)·n_RO` the speed at which the robot closes in,
//! and `ρ_m = v_RO² / (2 a_max)` the distance it needs to brake that away, the potential is
//! `U_rep = η (1/(ρ_s − ρ_m) − 1/ρ_0)` while it closes in (`v_RO > 0`) within the
//! influence distance (`ρ_s − ρ_m < ρ_0`), and 0 otherwise. Its negative gradient in
//! position and velocity is
//!
//! ```text
//! F_rep = −η/(ρ_s − ρ_m)² (1 + v_RO/a_max) n_RO  +  η v_RO v_⊥ / (d a_max (ρ_s − ρ_m)²) n_⊥
//! ```
//!
//! where `v_⊥ n_⊥` is the part of the relative velocity across `n_RO` (the derivative of
//! `v_RO` in position points along it) and `d` the centre distance (Ge & Cui's robot is a
//! point, so their `d` is their `ρ_s`; ours has a radius, and the obstacle too): the first
//! term pushes the robot back, the second sideways, out of the obstacle's way. At `ρ_s − ρ_m → 0` a collision can no longer be
//! braked away; the denominator is floored at [`MIN_MARGIN_M`] and the whole command is
//! limited to `a_max` anyway.
//!
//! ```
//! use omnifuzz_common::obstacle::ObstacleState;
//! use omnifuzz_common::robot::RobotState;
//! use omnifuzz_common::scenario::PotentialFieldConfig;
//! use omnifuzz_controller::potential::PotentialField;
//! let pf = PotentialField::new(PotentialFieldConfig::default(), 0.6);
//! let robot = RobotState { vx: 0.5, ..Default::default() };
//! let free = pf.acceleration(&robot, [10.0, 0.0], None);
//! assert!(free.0 > 0.0 && free.1.abs() < 1e-12, "towards the target");
//! let ahead = ObstacleState { x: 1.5, y: 0.05, vx: 0.0, vy: 0.0 };
//! let (ax, _) = pf.acceleration(&robot, [10.0, 0.0], Some(ahead));
//! assert!(ax < free.0, "an obstacle in the way holds the robot back");
//! ```

use omnifuzz_common::bearing::length;
use omnifuzz_common::obstacle::ObstacleState;
use omnifuzz_common::robot::RobotState;
use omnifuzz_common::scenario::PotentialFieldConfig;

/// The smallest braking margin `ρ_s − ρ_m` the repulsion divides by, m.
pub const MIN_MARGIN_M: f64 = 0.01;

/// Ge & Cui's potential field for one robot and one obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PotentialField {
    config: PotentialFieldConfig,
    /// Robot radius plus obstacle radius: centre distance minus this is `ρ_s`.
    radii_m: f64,
}

impl PotentialField {
    /// The field of `config`, for bodies whose radii add up to `radii_m`.
    pub fn new(config: PotentialFieldConfig, radii_m: f64) -> PotentialField {
        PotentialField { config, radii_m }
    }

    /// The attractive force per unit mass towards a standing target, m/s².
    fn attraction(&self, robot: &RobotState, target: [f64; 2]) -> (f64, f64) {
        let c = &self.config;
        let (dx, dy) = (target[0] - robot.x, target[1] - robot.y);
        let (mut sx, mut sy) = (2.0 * c.alpha_p * dx, 2.0 * c.alpha_p * dy);
        let cap = 2.0 * c.alpha_v * c.cruise_speed;
        let spring = length(sx, sy);
        if spring > cap {
            (sx, sy) = (sx * cap / spring, sy * cap / spring);
        }
        (sx - 2.0 * c.alpha_v * robot.vx, sy - 2.0 * c.alpha_v * robot.vy)
    }

    /// The repulsive force per unit mass from the obstacle, m/s² (0 outside its influence).
    fn repulsion(&self, robot: &RobotState, o: &ObstacleState) -> (f64, f64) {
        let c = &self.config;
        let (px, py) = (o.x - robot.x, o.y - robot.y);
        let centre = length(px, py);
        if centre < 1e-9 {
            return (0.0, 0.0);
        }
        let n = (px / centre, py / centre);
        let rho_s = (centre - self.radii_m).max(MIN_MARGIN_M);
        let (wx, wy) = (robot.vx - o.vx, robot.vy - o.vy);
        let v_ro = wx * n.0 + wy * n.1;
        if v_ro <= 0.0 {
            return (0.0, 0.0);
        }
        let rho_m = v_ro * v_ro / (2.0 * c.max_accel);
        let margin = rho_s - rho_m;
        if margin >= c.influence_m {
            return (0.0, 0.0);
        }
        let d = margin.max(MIN_MARGIN_M);
        let back = -c.eta / (d * d) * (1.0 + v_ro / c.max_accel);
        let (ux, uy) = (wx - v_ro * n.0, wy - v_ro * n.1);
        let v_perp = length(ux, uy);
        // The derivative of n_RO in position goes with the centre distance, which is
        // Ge & Cui's ρ_s for their point robot.
        let side = if v_perp > 1e-12 { c.eta * v_ro * v_perp / (centre * c.max_accel * d * d) } else { 0.0 };
        let (sx, sy) = if v_perp > 1e-12 { (ux / v_perp, uy / v_perp) } else { (0.0, 0.0) };
        (back * n.0 + side * sx, back * n.1 + side * sy)
    }

    /// The commanded acceleration `(ẍ, ÿ)`, m/s²: attraction plus repulsion (none without
    /// an obstacle), limited to `max_accel`.
    pub fn acceleration(
        &self,
        robot: &RobotState,
        target: [f64; 2],
        obstacle: Option<ObstacleState>,
    ) -> (f64, f64) {
        let (mut ax, mut ay) = self.attraction(robot, target);
        if let Some(o) = obstacle {
            let (rx, ry) = self.repulsion(robot, &o);
            (ax, ay) = (ax + rx, ay + ry);
        }
        let a = length(ax, ay);
        let limit = self.config.max_accel;
        if a > limit { (ax * limit / a, ay * limit / a) } else { (ax, ay) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pf() -> PotentialField {
        PotentialField::new(PotentialFieldConfig::default(), 0.6)
    }

    #[test]
    fn the_repulsion_is_the_negative_gradient_of_ge_and_cui_s_potential() {
        // Check the closed form against finite differences of U_rep in position and
        // velocity (the force is −∇_p U − ∇_v U).
        let c = PotentialFieldConfig::default();
        let f = pf();
        let o = ObstacleState { x: 2.0, y: 0.4, vx: -0.2, vy: 0.1 };
        let u = |r: &RobotState| {
            let (px, py) = (o.x - r.x, o.y - r.y);
            let centre = omnifuzz_common::math::hypot(px, py);
            let rho_s = centre - 0.6;
            let v_ro = ((r.vx - o.vx) * px + (r.vy - o.vy) * py) / centre;
            let rho_m = v_ro * v_ro / (2.0 * c.max_accel);
            c.eta * (1.0 / (rho_s - rho_m) - 1.0 / c.influence_m)
        };
        let r = RobotState { vx: 0.6, vy: 0.05, ..Default::default() };
        let h = 1e-6;
        let d = |f: &dyn Fn(&mut RobotState, f64)| {
            let (mut a, mut b) = (r, r);
            f(&mut a, h);
            f(&mut b, -h);
            (u(&a) - u(&b)) / (2.0 * h)
        };
        let gx = d(&|s, e| s.x += e) + d(&|s, e| s.vx += e);
        let gy = d(&|s, e| s.y += e) + d(&|s, e| s.vy += e);
        let (fx, fy) = f.repulsion(&r, &o);
        assert!((fx + gx).abs() < 1e-5 && (fy + gy).abs() < 1e-5, "({fx}, {fy}) vs −({gx}, {gy})");
    }

    #[test]
    fn nothing_repels_when_the_robot_moves_away_or_is_far() {
        let o = ObstacleState { x: 2.0, y: 0.0, vx: 0.0, vy: 0.0 };
        let away = RobotState { vx: -0.5, ..Default::default() };
        assert_eq!(pf().repulsion(&away, &o), (0.0, 0.0));
        let far = ObstacleState { x: 50.0, ..o };
        assert_eq!(pf().repulsion(&RobotState { vx: 0.5, ..Default::default() }, &far), (0.0, 0.0));
    }

    #[test]
    fn in_free_space_the_robot_settles_at_the_cruise_speed() {
        let c = PotentialFieldConfig::default();
        // At the cruise speed towards a far target the spring (capped) balances the damper.
        let r = RobotState { vx: c.cruise_speed, ..Default::default() };
        let (ax, ay) = pf().acceleration(&r, [100.0, 0.0], None);
        assert!(ax.abs() < 1e-12 && ay.abs() < 1e-12);
    }
}
