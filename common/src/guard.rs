//! The avoidance guard: a safety layer for obstacles the fuzzy law cannot read, one that
//! turns (the paper's moving arm) or one that overtakes the robot from behind, where
//! Table 3 steers straight on (`GuardConfig` says why it exists). The controller runs it
//! over the fuzzy command; the plant's safe stop runs it over braking (`watchdog.evade`),
//! so a robot whose controller is silent does not brake to rest in the obstacle's path.
//!
//! Each step it predicts the next `horizon_s` at [`SAMPLES`] instants: the obstacle on
//! two paths, its turning one (the controller's estimate of the turn rate, the plant's
//! truth) and a straight one, so that a wrong turn rate cannot make it bolder than the law it guards;
//! the robot as the linearized robot moves under the force law `u* = (F·û − b·v)/m`,
//! in closed form. A command's *predicted clearance* is the smallest gap over both paths
//! and every instant. The fuzzy command stands while its predicted clearance is at least
//! `margin_m`; otherwise the guard commands full force in the direction nearest the fuzzy
//! one (or braking, as if that were a direction at right angles to it) that clears by
//! `steer_extra_m` more, or, if none does, whatever keeps the most clearance. It keeps no state: a restarted controller
//! guards from its first step, and a lockstep run stays deterministic.
//!
//! ```
//! use omnifuzz_common::obstacle::ObstacleState;
//! use omnifuzz_common::robot::RobotState;
//! use omnifuzz_common::scenario::GuardConfig;
//! use omnifuzz_common::guard::{Guard, TrackMotion, Verdict};
//! let straight = TrackMotion::default();
//! let guard = Guard::new(GuardConfig::default(), 0.55, 10.0, 20.0, 14.0);
//! let robot = RobotState { vx: 0.7, ..Default::default() };
//! // Overtaking from behind on the robot's own line at 1.2 m/s, 1 m of gap left.
//! let chaser = ObstacleState { x: -1.55, y: 0.0, vx: 1.2, vy: 0.0 };
//! match guard.check(&robot, &chaser, straight, 0.0, (1.0, 0.0), 14.0) {
//!     Verdict::Steer { direction: (ux, uy), .. } => assert!(uy.abs() > 0.5 && ux < 0.9, "aside"),
//!     Verdict::Keep => panic!("straight on is what the law does, and it is hit"),
//! }
//! // Far away, nothing to guard.
//! let far = ObstacleState { x: -9.0, ..chaser };
//! assert_eq!(guard.check(&robot, &far, straight, 0.0, (1.0, 0.0), 14.0), Verdict::Keep);
//! ```

use crate::math;
use crate::obstacle::ObstacleState;
use crate::robot::RobotState;
use crate::scenario::GuardConfig;

/// Instants of the horizon the prediction is checked at: at the default 2.5 s, one per
/// 0.125 s, in which bodies closing at 2 m/s come 0.25 m nearer, well under the 0.55 m of
/// the two radii (`horizon_s` is at most 4 s: 0.4 m).
pub const SAMPLES: usize = 20;

/// What the guard knows of the obstacle's motion beyond its position and velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackMotion {
    /// rad/s, counter-clockwise positive (0: a straight line).
    pub turn_rate: f64,
    /// The standard deviation of the velocity's estimate, m/s (0: known exactly). The
    /// guard asks for `velocity_sigma · horizon_s / 2` more clearance: a young track (the
    /// EKF starts at rest with `init_velocity_sigma`) is not trusted to be where it says.
    pub velocity_sigma: f64,
}

/// What the guard decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// The fuzzy command is safe for the horizon.
    Keep,
    /// Command `force` (N) along the unit vector `direction` instead (a zero vector and
    /// force: brake, the damping alone).
    Steer {
        /// Unit vector (world frame), or `(0, 0)` to brake.
        direction: (f64, f64),
        /// N.
        force: f64,
        /// The predicted clearance of what it chose, m.
        clearance: f64,
    },
}

/// The guard for one robot and obstacle (see the module docs).
#[derive(Debug, Clone)]
pub struct Guard {
    config: GuardConfig,
    /// Robot radius plus obstacle radius, m.
    radii: f64,
    full_force: f64,
    /// The robot's displacement at instant k is `v₀·h[k] + û·F·w[k]`.
    h: [f64; SAMPLES],
    w: [f64; SAMPLES],
    t: [f64; SAMPLES],
    /// The directions tried, unit vectors (at most [`MAX_DIRECTIONS`]).
    directions: heapless::Vec<(f64, f64), MAX_DIRECTIONS>,
}

/// The most directions a guard tries (a scenario's `controller.guard.directions` is checked
/// against it): fixed, so that a guard needs no allocator.
pub const MAX_DIRECTIONS: usize = 256;

/// The obstacle's position at each instant on one path, relative to nothing yet.
type Path = [(f64, f64); SAMPLES];

impl Guard {
    /// A guard for two bodies `radii` (robot + obstacle, m) apart at contact, a robot of
    /// `mass` kg under damping `damping` N·s/m, whose force law gives at most `full_force` N.
    pub fn new(config: GuardConfig, radii: f64, mass: f64, damping: f64, full_force: f64) -> Guard {
        let dt = config.horizon_s / SAMPLES as f64;
        let tau = mass / damping.max(f64::MIN_POSITIVE);
        let (mut h, mut w, mut t) = ([0.0; SAMPLES], [0.0; SAMPLES], [0.0; SAMPLES]);
        for k in 0..SAMPLES {
            let tk = dt * (k + 1) as f64;
            t[k] = tk;
            // ẍ = (F û − b ẋ)/m from ẋ = v₀: x = v₀·τ(1 − e^{−t/τ}) + û·F·(t − τ(1 − e^{−t/τ}))/b,
            // and b → 0 (the paper's law, no damping) is x = v₀·t + û·F·t²/2m. With
            // x = t/τ, 1 − e^{−x} and x − (1 − e^{−x}) through exp_m1, so that a small b
            // keeps its digits.
            if damping > 1e-9 {
                let x = tk / tau;
                let one_minus = -math::exp_m1(-x);
                (h[k], w[k]) = (tau * one_minus, tau * (x - one_minus) / damping);
            } else {
                (h[k], w[k]) = (tk, tk * tk / (2.0 * mass));
            }
        }
        // A scenario file is refused beyond the bound; a config built in code is held to it.
        let n = config.directions.clamp(1, MAX_DIRECTIONS as u32);
        let directions = (0..n)
            .map(|j| {
                let a = core::f64::consts::TAU * j as f64 / n as f64;
                let (s, c) = math::sin_cos(a);
                (c, s)
            })
            .collect();
        Guard { config, radii, full_force, h, w, t, directions }
    }

    /// Its settings.
    pub fn config(&self) -> &GuardConfig {
        &self.config
    }

    /// The obstacle's path at constant velocity, or turning at `turn_rate` rad/s
    /// (counter-clockwise positive) at constant speed.
    fn path(&self, o: &ObstacleState, turn_rate: f64) -> Path {
        let mut p = [(0.0, 0.0); SAMPLES];
        if turn_rate.abs() < 1e-6 {
            for (q, &t) in p.iter_mut().zip(&self.t) {
                *q = (o.x + o.vx * t, o.y + o.vy * t);
            }
            return p;
        }
        // x(t) = x₀ + (v sin ωt + J v (1 − cos ωt))/ω with J the quarter turn; the sines
        // and cosines of kΔ by rotation from one sin_cos.
        let (s1, c1) = math::sin_cos(turn_rate * self.t[0]);
        let (mut s, mut c) = (s1, c1);
        for q in p.iter_mut() {
            let (a, b) = (s / turn_rate, (1.0 - c) / turn_rate);
            *q = (o.x + o.vx * a - o.vy * b, o.y + o.vy * a + o.vx * b);
            (s, c) = (s * c1 + c * s1, c * c1 - s * s1);
        }
        p
    }

    /// The smallest gap between the bodies' edges over the horizon, for the robot under
    /// force `force` along `u`, against each path, m.
    fn clearance(&self, robot: &RobotState, paths: &[Path], u: (f64, f64), force: f64) -> f64 {
        let mut d2 = f64::INFINITY;
        for path in paths {
            for ((o, h), w) in path.iter().zip(&self.h).zip(&self.w) {
                let x = robot.x + robot.vx * h + u.0 * force * w - o.0;
                let y = robot.y + robot.vy * h + u.1 * force * w - o.1;
                d2 = d2.min(x * x + y * y);
            }
        }
        math::sqrt(d2) - self.radii
    }

    /// The guard's verdict on the fuzzy command (force `force` N along the unit vector
    /// `fuzzy`) for `robot` and the obstacle `o` moving as `motion` says; `margin` m more
    /// is asked for an obstacle whose position is only extrapolated.
    pub fn check(
        &self,
        robot: &RobotState,
        o: &ObstacleState,
        motion: TrackMotion,
        margin: f64,
        fuzzy: (f64, f64),
        force: f64,
    ) -> Verdict {
        let Some((paths, need)) = self.within_reach(robot, o, motion, margin, force) else {
            return Verdict::Keep;
        };
        let paths = &paths.0[..paths.1];
        if self.clearance(robot, paths, fuzzy, force) >= need {
            return Verdict::Keep;
        }
        let steer_need = need + self.config.steer_extra_m;
        let brake = ((0.0, 0.0), 0.0);
        let mut best = ((false, f64::NEG_INFINITY), brake, f64::NEG_INFINITY);
        for (u, f) in self.directions.iter().map(|&u| (u, self.full_force)).chain([brake]) {
            let c = self.clearance(robot, paths, u, f);
            // Safe ones rank above every unsafe one, by closeness to the fuzzy direction
            // (with none, as for a safe stop, by clearance); unsafe ones by clearance.
            let safe = c >= steer_need;
            let key =
                if safe && (fuzzy.0 != 0.0 || fuzzy.1 != 0.0) { u.0 * fuzzy.0 + u.1 * fuzzy.1 } else { c };
            let better = match (safe, best.0.0) {
                (true, false) => true,
                (false, true) => false,
                _ => key > best.0.1,
            };
            if better {
                best = ((safe, key), (u, f), c);
            }
        }
        let (_, (direction, force), clearance) = best;
        Verdict::Steer { direction, force, clearance }
    }

    /// The detour (`GuardConfig::detour_deg`): of the directions the guard tries, the one
    /// nearest the unit vector `toward` whose predicted clearance under `force` N leaves
    /// `steer_extra_m` + `detour_extra_m` more than the margin, as `Verdict::Steer`;
    /// `Keep` when none does or the obstacle is out of reach (then `toward` itself is
    /// safe and the caller's to take).
    pub fn detour(
        &self,
        robot: &RobotState,
        o: &ObstacleState,
        motion: TrackMotion,
        margin: f64,
        toward: (f64, f64),
        force: f64,
    ) -> Verdict {
        let Some((paths, need)) = self.within_reach(robot, o, motion, margin, force) else {
            return Verdict::Keep;
        };
        let paths = &paths.0[..paths.1];
        let detour_need = need + self.config.steer_extra_m + self.config.detour_extra_m;
        let mut best: Option<((f64, f64), f64, f64)> = None;
        for &u in &self.directions {
            let near = u.0 * toward.0 + u.1 * toward.1;
            if best.is_some_and(|(_, b, _)| b >= near) {
                continue;
            }
            let c = self.clearance(robot, paths, u, force);
            if c >= detour_need {
                best = Some((u, near, c));
            }
        }
        best.map_or(Verdict::Keep, |(direction, _, clearance)| Verdict::Steer { direction, force, clearance })
    }

    /// The obstacle's paths and the predicted clearance a command must keep (m: the margin,
    /// the caller's, and half the horizon times the velocity's uncertainty), or `None`
    /// when the horizon can bring nothing within reach: neither body moves farther than
    /// its speed (the robot's growing to the force law's) allows.
    fn within_reach(
        &self,
        robot: &RobotState,
        o: &ObstacleState,
        motion: TrackMotion,
        margin: f64,
        force: f64,
    ) -> Option<(([Path; 2], usize), f64)> {
        let need = self.config.margin_m + margin + motion.velocity_sigma * self.config.horizon_s / 2.0;
        let reach = (math::hypot(o.vx, o.vy) + math::hypot(robot.vx, robot.vy)) * self.config.horizon_s
            + self.full_force.max(force) * self.w[SAMPLES - 1];
        let far = math::hypot(o.x - robot.x, o.y - robot.y) - self.radii - need > reach;
        (!far).then(|| (self.paths(o, motion.turn_rate), need))
    }

    /// The obstacle's paths to check (the first `.1` of `.0`): the turning one, and the
    /// straight one unless it turns not at all.
    fn paths(&self, o: &ObstacleState, turn_rate: f64) -> ([Path; 2], usize) {
        let straight = self.path(o, 0.0);
        if turn_rate.abs() < 1e-6 {
            ([straight, straight], 1)
        } else {
            ([self.path(o, turn_rate), straight], 2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The clearance a steered direction keeps when one can.
    fn steered() -> f64 {
        GuardConfig::default().margin_m + GuardConfig::default().steer_extra_m
    }

    /// The clearance a detour keeps: more than a steer's.
    fn detoured() -> f64 {
        steered() + GuardConfig::default().detour_extra_m
    }

    fn turning(turn_rate: f64) -> TrackMotion {
        TrackMotion { turn_rate, velocity_sigma: 0.0 }
    }

    fn guard() -> Guard {
        Guard::new(GuardConfig::default(), 0.55, 10.0, 20.0, 14.0)
    }

    #[test]
    fn the_robot_prediction_is_the_linearized_robot_under_the_force_law() {
        // Integrate ẍ = (F û − b ẋ)/m finely and compare with the closed form.
        let g = guard();
        let (f, u, b, m) = (14.0, (0.6, 0.8), 20.0, 10.0);
        let (mut x, mut y, mut vx, mut vy) = (0.0, 0.0, 0.3, -0.5);
        let n = 200_000;
        let dt = g.t[SAMPLES - 1] / n as f64;
        for _ in 0..n {
            let (ax, ay) = ((f * u.0 - b * vx) / m, (f * u.1 - b * vy) / m);
            (x, y, vx, vy) = (
                x + vx * dt + 0.5 * ax * dt * dt,
                y + vy * dt + 0.5 * ay * dt * dt,
                vx + ax * dt,
                vy + ay * dt,
            );
        }
        let k = SAMPLES - 1;
        let (px, py) = (0.3 * g.h[k] + u.0 * f * g.w[k], -0.5 * g.h[k] + u.1 * f * g.w[k]);
        assert!((px - x).abs() < 1e-4 && (py - y).abs() < 1e-4, "{px} {py} vs {x} {y}");
    }

    #[test]
    fn the_turning_path_is_the_circle_it_turns_on() {
        let g = guard();
        // On a circle of 1.55 m about the origin at 0.77 rad/s, starting at angle 0.
        let (r, w) = (1.55, 0.77);
        let o = ObstacleState { x: r, y: 0.0, vx: 0.0, vy: r * w };
        for (k, q) in g.path(&o, w).iter().enumerate() {
            let a = w * g.t[k];
            assert!((q.0 - r * a.cos()).abs() < 1e-12 && (q.1 - r * a.sin()).abs() < 1e-12, "{k}: {q:?}");
        }
    }

    #[test]
    fn a_turning_obstacle_the_straight_reading_misses_is_dodged() {
        let g = guard();
        // The arm's circle about (0, 0); the robot waits on it ahead of the arm, which is a
        // quarter turn away and moving tangentially — on a straight line it would leave the
        // circle and pass 1.55·(√2 − 1) + … clear.
        let (r, w) = (1.55, 0.77);
        let robot = RobotState { x: 0.0, y: r, ..Default::default() };
        let arm = ObstacleState { x: r, y: 0.0, vx: 0.0, vy: r * w };
        let still = (1.0, 0.0);
        assert_eq!(
            g.check(&robot, &arm, turning(0.0), 0.0, still, 0.0),
            Verdict::Keep,
            "straight: it misses"
        );
        match g.check(&robot, &arm, turning(w), 0.0, still, 0.0) {
            Verdict::Steer { clearance, .. } => assert!(clearance >= steered(), "{clearance}"),
            Verdict::Keep => panic!("the arm comes round"),
        }
    }

    #[test]
    fn a_wrong_turn_rate_makes_it_no_bolder_than_the_straight_reading() {
        let g = guard();
        // Head-on on a straight line: whatever turn rate is claimed, the straight path is
        // checked too.
        let robot = RobotState { vx: 0.5, ..Default::default() };
        let o = ObstacleState { x: 2.0, y: 0.0, vx: -1.0, vy: 0.0 };
        for w in [-2.0, -0.5, 0.0, 0.5, 2.0] {
            assert!(
                matches!(g.check(&robot, &o, turning(w), 0.0, (1.0, 0.0), 14.0), Verdict::Steer { .. }),
                "{w}"
            );
        }
    }

    #[test]
    fn the_detour_is_the_safe_direction_nearest_the_target_s_never_through_the_obstacle() {
        let g = guard();
        // Running at 0.7 m/s from a chaser 1.8 m behind at 0.56 m/s; the target is behind
        // both. Straight back would meet the chaser head on.
        let robot = RobotState { vx: 0.7, ..Default::default() };
        let chaser = ObstacleState { x: -1.8, y: 0.0, vx: 0.56, vy: 0.0 };
        let back = (-1.0, 0.0);
        assert_eq!(
            g.check(&robot, &chaser, turning(0.0), 0.0, (1.0, 0.0), 14.0),
            Verdict::Keep,
            "running is safe"
        );
        assert!(g.clearance(&robot, &[g.path(&chaser, 0.0)], back, 14.0) < 0.0, "straight back hits it");
        let Verdict::Steer { direction, force, clearance } =
            g.detour(&robot, &chaser, turning(0.0), 0.0, back, 14.0)
        else {
            panic!("some way back clears it")
        };
        assert!(clearance >= detoured() && force == 14.0, "{clearance} {force}");
        assert!(direction.0 < 0.0 && direction.1.abs() > 0.3, "back, and aside: {direction:?}");
        // None nearer the target's keeps a detour's room, and one at least keeps only a
        // steer's: the detour does not trade room for progress.
        let near = direction.0 * back.0 + direction.1 * back.1;
        let mut steer_room_only = 0;
        for &u in &g.directions {
            if u.0 * back.0 + u.1 * back.1 > near + 1e-9 {
                let c = g.clearance(&robot, &[g.path(&chaser, 0.0)], u, 14.0);
                assert!(c < detoured(), "{u:?}");
                steer_room_only += usize::from(c >= steered());
            }
        }
        assert!(steer_room_only > 0, "the test's chaser leaves no direction between the two rooms");
        // Out of reach, the target's direction is the caller's to take.
        let far = ObstacleState { x: -30.0, ..chaser };
        assert_eq!(g.detour(&robot, &far, turning(0.0), 0.0, back, 14.0), Verdict::Keep);
    }

    #[test]
    fn a_safe_fuzzy_command_stands_and_an_unsafe_one_turns_as_little_as_will_do() {
        let g = guard();
        let robot = RobotState { vx: 0.7, ..Default::default() };
        // An obstacle standing 3 m ahead and 0.5 m to the left: straight on grazes it.
        let o = ObstacleState { x: 2.0, y: 0.4, vx: 0.0, vy: 0.0 };
        let Verdict::Steer { direction, clearance, .. } =
            g.check(&robot, &o, turning(0.0), 0.0, (1.0, 0.0), 14.0)
        else {
            panic!("straight on hits it")
        };
        assert!(clearance >= steered());
        // The nearest safe heading: to the right, and the first one of 16 that clears.
        assert!(direction.1 < 0.0 && direction.0 > 0.0, "{direction:?}");
        // Asked for more margin (an extrapolated obstacle), it turns further.
        let Verdict::Steer { direction: wider, .. } =
            g.check(&robot, &o, turning(0.0), 0.5, (1.0, 0.0), 14.0)
        else {
            panic!()
        };
        assert!(wider.1 < direction.1, "{wider:?} vs {direction:?}");
        // Steering right of it already: kept.
        let right = (0.8f64, -0.6f64);
        assert_eq!(g.check(&robot, &o, turning(0.0), 0.0, right, 14.0), Verdict::Keep);
        // An uncertain velocity asks for more room, as a margin does.
        let unsure = TrackMotion { turn_rate: 0.0, velocity_sigma: 0.4 };
        assert_eq!(
            g.check(&robot, &o, unsure, 0.0, (1.0, 0.0), 14.0),
            g.check(&robot, &o, turning(0.0), 0.4 * 2.5 / 2.0, (1.0, 0.0), 14.0)
        );
    }
}
