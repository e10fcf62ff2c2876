//! The scenario file itself: the [`Scenario`] a run is described by, read from TOML and
//! checked (with the standard library: text, paths, the TOML parser).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::camera::CameraConfig;

use super::{
    Bounds, ControllerConfig, EstimatorConfig, FisRef, Motion, ObstacleConfig, RobotConfig, TargetConfig,
    WatchdogConfig,
};

/// A whole run's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Its name: reports and run directories are named after it.
    pub name: String,
    /// What it is for.
    #[serde(default)]
    pub description: String,
    /// Seeds every random stream of the run (camera noise, frame drops, obstacle motion).
    pub seed: u64,
    /// Loop rate; the plant's integration step is its period. Hz.
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// A run that has neither reached the target nor collided by then is a timeout. s.
    #[serde(default = "default_timeout")]
    pub timeout_s: f64,
    /// Whether a collision ends the run (the default). A soak sets it false to drive on
    /// through collisions and count them (the simulated robot passes through the obstacle:
    /// there is no contact physics), so that a run with faults and one without compare by
    /// how often each collided, not by when the first one did.
    #[serde(default = "default_true")]
    pub stop_on_collision: bool,
    /// The robot.
    pub robot: RobotConfig,
    /// Where it must go.
    pub target: TargetConfig,
    /// What it must avoid.
    pub obstacle: ObstacleConfig,
    /// The camera that sees the obstacle.
    #[serde(default)]
    pub camera: CameraConfig,
    /// The EKF.
    #[serde(default)]
    pub estimator: EstimatorConfig,
    /// The fuzzy controller.
    #[serde(default)]
    pub controller: ControllerConfig,
    /// The plant's watchdog.
    #[serde(default)]
    pub watchdog: WatchdogConfig,
    /// Directory of the scenario file: relative FIS paths are resolved against it (None
    /// for a scenario that is not a file: built in, or text; relative paths are then the
    /// working directory's).
    #[serde(skip)]
    pub base_dir: Option<PathBuf>,
}

fn default_rate() -> f64 {
    1000.0
}
fn default_timeout() -> f64 {
    60.0
}
fn default_true() -> bool {
    true
}

/// Why a scenario could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario {path}")]
    Io {
        /// The file.
        path: String,
        /// The OS's reason.
        source: std::io::Error,
    },
    /// Not TOML, or not a scenario's shape (an unknown field, a wrong type).
    #[error("{source_name}: {message}")]
    Syntax {
        /// The file (or the name the text was given).
        source_name: String,
        /// The parser's message, with the line.
        message: String,
    },
    /// A value out of its range.
    #[error("{source_name}: field `{field}`: {reason}")]
    Field {
        /// The file (or the name the text was given).
        source_name: String,
        /// The field, as a dotted path.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
}

fn check(ok: bool, field: &str, reason: impl Into<String>) -> Result<(), (String, String)> {
    if ok { Ok(()) } else { Err((field.to_string(), reason.into())) }
}

fn finite(v: &[f64], field: &str) -> Result<(), (String, String)> {
    check(v.iter().all(|x| x.is_finite()), field, "must be finite numbers")
}

/// Half the side of the arena a scenario may use, m: ten times below what a message
/// carries (`messages::MAX_MAGNITUDE`), so a robot that starts inside stays within what
/// the loop accepts — a scenario the wire would refuse is refused here, before it runs.
pub const ARENA_M: f64 = 1.0e5;

/// The most waypoints a route may have.
pub const MAX_WAYPOINTS: usize = 10_000;

/// The largest speed, acceleration, gain or rate a scenario may give, in its unit.
const PLAUSIBLE: f64 = 1.0e6;

/// Finite, and each within ±`limit`.
fn within(v: &[f64], limit: f64, field: &str) -> Result<(), (String, String)> {
    finite(v, field)?;
    check(v.iter().all(|x| x.abs() <= limit), field, format!("must be within ±{limit:e}"))
}

/// A box with room inside, holding the obstacle's start.
fn check_bounds(bounds: &Option<Bounds>, start: &[f64; 2]) -> Result<(), (String, String)> {
    let Some(b) = bounds else { return Ok(()) };
    within(&b.min, ARENA_M, "obstacle.motion.bounds.min")?;
    within(&b.max, ARENA_M, "obstacle.motion.bounds.max")?;
    check(
        (0..2).all(|i| b.max[i] - b.min[i] >= 1e-3),
        "obstacle.motion.bounds",
        "max must exceed min by at least 1 mm on both axes",
    )?;
    check(b.contains(*start), "obstacle.motion.start", "must be inside obstacle.motion.bounds")
}

impl Scenario {
    /// Parses and validates scenario text; `source_name` is what errors call it.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Scenario, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Syntax {
            source_name: source_name.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        s.checked(source_name)
    }

    /// Checks a scenario deserialized some other way (a rig's inline `[scenario]`) as a
    /// file's is checked; `source_name` is what errors call it.
    pub fn checked(mut self, source_name: &str) -> Result<Scenario, ScenarioError> {
        self.validate().map_err(|(field, reason)| ScenarioError::Field {
            source_name: source_name.to_string(),
            field,
            reason,
        })?;
        // A phase is an angle: any finite one is taken modulo 2π, into (−π, π], and the
        // effective scenario (a run's rig.toml) shows it so.
        if let Motion::Circular { phase, .. } = &mut self.obstacle.motion {
            *phase = crate::bearing::wrap_angle(*phase);
        }
        Ok(self)
    }

    /// Reads a scenario file; relative FIS paths then resolve against its directory.
    pub fn from_file(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ScenarioError::Io { path: path.display().to_string(), source })?;
        let mut s = Scenario::from_toml_str(&text, &path.display().to_string())?;
        s.base_dir = Some(path.parent().map(Path::to_path_buf).unwrap_or_default());
        Ok(s)
    }

    /// A FIS reference with a relative path resolved against the scenario file's
    /// directory (built-in systems as they are).
    pub fn resolve(&self, r: &FisRef) -> FisRef {
        match (r, &self.base_dir) {
            (FisRef::File(p), Some(dir)) if p.is_relative() => FisRef::File(dir.join(p)),
            _ => r.clone(),
        }
    }

    /// The scenario as a self-contained file: every FIS path absolute, so the text means
    /// the same from any directory (what the launcher hands its children).
    pub fn to_effective_toml(&self) -> Result<String, ScenarioError> {
        let mut s = self.clone();
        for r in [&mut s.controller.force_fis, &mut s.controller.angle_fis] {
            *r = match self.resolve(r) {
                FisRef::File(p) => FisRef::File(std::path::absolute(&p).unwrap_or(p)),
                b => b,
            };
        }
        toml::to_string(&s).map_err(|e| ScenarioError::Syntax {
            source_name: format!("scenario {}", self.name),
            message: format!("cannot be written as TOML: {e}"),
        })
    }

    /// The loop period (and integration step), s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// Number of cycles before a timeout.
    pub fn max_cycles(&self) -> u64 {
        (self.timeout_s * self.rate_hz).ceil() as u64
    }

    fn validate(&self) -> Result<(), (String, String)> {
        check(!self.name.trim().is_empty(), "name", "must not be empty")?;
        finite(&[self.rate_hz], "rate_hz")?;
        check(
            (1.0..=100_000.0).contains(&self.rate_hz),
            "rate_hz",
            format!("{} is outside [1, 100000] Hz", self.rate_hz),
        )?;
        finite(&[self.timeout_s], "timeout_s")?;
        check(self.timeout_s > 0.0 && self.timeout_s <= 86_400.0, "timeout_s", "must be in (0, 86400] s")?;
        within(&self.robot.start, ARENA_M, "robot.start")?;
        within(&[self.robot.theta], std::f64::consts::TAU, "robot.theta")?;
        let p = &self.robot.params;
        for (v, f) in [
            (p.mass_kg, "robot.params.mass_kg"),
            (p.wheel_inertia, "robot.params.wheel_inertia"),
            (p.body_inertia, "robot.params.body_inertia"),
            (p.drive_gain, "robot.params.drive_gain"),
            (p.wheel_radius_m, "robot.params.wheel_radius_m"),
            (p.wheel_base_m, "robot.params.wheel_base_m"),
            (p.torque_limit, "robot.params.torque_limit"),
            (p.radius_m, "robot.params.radius_m"),
        ] {
            within(&[v], PLAUSIBLE, f)?;
            check(v >= 1e-9, f, format!("must be positive (at least 1e-9), got {v}"))?;
        }
        within(&[p.wheel_friction], PLAUSIBLE, "robot.params.wheel_friction")?;
        check(p.wheel_friction >= 0.0, "robot.params.wheel_friction", "must not be negative")?;
        let t = &self.target;
        check(t.waypoints().len() <= MAX_WAYPOINTS, "target.waypoints", format!("at most {MAX_WAYPOINTS}"))?;
        for (i, w) in t.waypoints().iter().enumerate() {
            let field = if t.waypoints().len() == 1 {
                "target.position".into()
            } else {
                format!("target.waypoints[{i}]")
            };
            within(w, ARENA_M, &field)?;
        }
        for (v, f) in [
            (self.target.tolerance_m, "target.tolerance_m"),
            (self.target.speed_tolerance, "target.speed_tolerance"),
        ] {
            within(&[v], ARENA_M, f)?;
            check(v > 0.0, f, "must be positive")?;
        }
        // A waypoint within reach of the one before would be reached as the leg starts.
        let closing = t.looped().then(|| (t.waypoints().len() - 1, 0));
        for (i, j) in (1..t.waypoints().len()).map(|j| (j - 1, j)).chain(closing) {
            let (a, b) = (t.waypoints[i], t.waypoints[j]);
            check(
                crate::bearing::length(b[0] - a[0], b[1] - a[1]) > 2.0 * t.tolerance_m,
                &format!("target.waypoints[{j}]"),
                format!("is within twice target.tolerance_m of waypoint {i}"),
            )?;
        }
        within(&[self.obstacle.radius_m], ARENA_M, "obstacle.radius_m")?;
        check(self.obstacle.radius_m > 0.0, "obstacle.radius_m", "must be positive")?;
        match &self.obstacle.motion {
            Motion::ConstantVelocity { start, velocity, bounds } => {
                within(start, ARENA_M, "obstacle.motion.start")?;
                within(velocity, PLAUSIBLE, "obstacle.motion.velocity")?;
                check_bounds(bounds, start)?;
            }
            Motion::Circular { center, radius_m, angular_speed, phase } => {
                within(center, ARENA_M, "obstacle.motion.center")?;
                within(&[*radius_m], ARENA_M, "obstacle.motion.radius_m")?;
                within(&[*angular_speed], PLAUSIBLE, "obstacle.motion.angular_speed")?;
                within(&[*phase], PLAUSIBLE, "obstacle.motion.phase")?;
                check(*radius_m > 0.0, "obstacle.motion.radius_m", "must be positive")?;
            }
            Motion::RandomAcceleration { start, velocity, accel_psd, bounds } => {
                within(start, ARENA_M, "obstacle.motion.start")?;
                within(velocity, PLAUSIBLE, "obstacle.motion.velocity")?;
                within(&[*accel_psd], PLAUSIBLE, "obstacle.motion.accel_psd")?;
                check(*accel_psd >= 0.0, "obstacle.motion.accel_psd", "must not be negative")?;
                check_bounds(bounds, start)?;
            }
        }
        let c = &self.camera;
        within(&c.position, ARENA_M, "camera.position")?;
        within(&c.look_at, ARENA_M, "camera.look_at")?;
        for (v, f) in
            [(c.fx, "camera.fx"), (c.fy, "camera.fy"), (c.width, "camera.width"), (c.height, "camera.height")]
        {
            within(&[v], PLAUSIBLE, f)?;
            check(v > 0.0, f, "must be positive")?;
        }
        within(&[c.cx, c.cy], PLAUSIBLE, "camera")?;
        within(&[c.point_height_m], ARENA_M, "camera.point_height_m")?;
        within(&[c.pixel_noise_px], PLAUSIBLE, "camera.pixel_noise_px")?;
        check(c.pixel_noise_px > 0.0, "camera.pixel_noise_px", "must be positive (the filter needs R > 0)")?;
        check((0.0..1.0).contains(&c.drop_rate), "camera.drop_rate", "must be in [0, 1)")?;
        if let Some(b) = &c.bursts {
            within(&[b.every_s], PLAUSIBLE, "camera.bursts.every_s")?;
            check(b.every_s > 0.0, "camera.bursts.every_s", "must be positive")?;
            within(&b.length_s, ARENA_M, "camera.bursts.length_s")?;
            check(
                0.0 < b.length_s[0] && b.length_s[0] <= b.length_s[1],
                "camera.bursts.length_s",
                format!("must be [shortest, longest] with 0 < shortest <= longest, got {:?}", b.length_s),
            )?;
            // A stretch is whole frames, and one may begin at most once a frame.
            let frame = 1.0 / self.rate_hz;
            check(
                b.every_s >= frame,
                "camera.bursts.every_s",
                format!("must be at least one frame ({frame} s at rate_hz {})", self.rate_hz),
            )?;
            check(
                b.length_s[0] >= frame,
                "camera.bursts.length_s",
                format!("the shortest must be at least one frame ({frame} s at rate_hz {})", self.rate_hz),
            )?;
        }
        check(
            c.position[2] > c.point_height_m,
            "camera.position",
            "the camera must be above the tracked point",
        )?;
        c.model().map_err(|e| ("camera".to_string(), e.to_string()))?;
        let e = &self.estimator;
        within(&[e.accel_psd, e.gate_chi2, e.init_velocity_sigma], PLAUSIBLE, "estimator")?;
        within(&[e.lost_after_s], 86_400.0, "estimator.lost_after_s")?;
        check(e.accel_psd > 0.0, "estimator.accel_psd", "must be positive")?;
        check(e.gate_chi2 > 0.0, "estimator.gate_chi2", "must be positive")?;
        check(e.init_velocity_sigma > 0.0, "estimator.init_velocity_sigma", "must be positive")?;
        check(e.lost_after_s > 0.0, "estimator.lost_after_s", "must be positive")?;
        let w = &self.watchdog;
        check(w.hold_cycles <= 1_000_000, "watchdog.hold_cycles", "must be at most 1000000")?;
        within(&[w.brake_decel], PLAUSIBLE, "watchdog.brake_decel")?;
        check(w.brake_decel > 0.0, "watchdog.brake_decel", "must be positive")?;
        within(&[w.evade_force_n], PLAUSIBLE, "watchdog.evade_force_n")?;
        check(w.evade_force_n > 0.0, "watchdog.evade_force_n", "must be positive")?;
        let k = &self.controller;
        within(&[k.damping, k.heading_kp, k.heading_kd, k.reference_blend_speed], PLAUSIBLE, "controller")?;
        finite(&[k.lookahead_s], "controller.lookahead_s")?;
        check((0.0..=60.0).contains(&k.lookahead_s), "controller.lookahead_s", "must be in [0, 60] s")?;
        check(k.target_horizon_m > 0.0, "controller.target_horizon_m", "must be positive (inf: no limit)")?;
        finite(&[k.receding_discount_s], "controller.receding_discount_s")?;
        check(
            (0.0..=60.0).contains(&k.receding_discount_s),
            "controller.receding_discount_s",
            "must be in [0, 60] s",
        )?;
        within(&[k.coast_margin_m], ARENA_M, "controller.coast_margin_m")?;
        within(&[k.stop_after_s], 86_400.0, "controller.stop_after_s")?;
        within(&[k.stop_decel], PLAUSIBLE, "controller.stop_decel")?;
        check(k.coast_after_cycles >= 1, "controller.coast_after_cycles", "must be at least 1")?;
        check(k.coast_after_cycles <= 1_000_000, "controller.coast_after_cycles", "must be at most 1000000")?;
        check(k.coast_margin_m >= 0.0, "controller.coast_margin_m", "must not be negative")?;
        check(k.stop_after_s > 0.0, "controller.stop_after_s", "must be positive")?;
        check(k.stop_decel > 0.0, "controller.stop_decel", "must be positive")?;
        finite(&[k.remember_lost_s], "controller.remember_lost_s")?;
        check(
            (0.0..=60.0).contains(&k.remember_lost_s),
            "controller.remember_lost_s",
            "must be in [0, 60] s",
        )?;
        check(
            k.clear_route_m >= 0.0 && !k.clear_route_m.is_nan(),
            "controller.clear_route_m",
            "must be 0 or more (inf: never)",
        )?;
        if let Some(g) = &k.guard {
            finite(
                &[g.horizon_s, g.margin_m, g.steer_extra_m, g.turn_window_s, g.detour_deg, g.detour_extra_m],
                "controller.guard",
            )?;
            check(
                (0.0..=5.0).contains(&g.steer_extra_m),
                "controller.guard.steer_extra_m",
                "must be in [0, 5] m",
            )?;
            check(
                (0.0..=5.0).contains(&g.detour_extra_m),
                "controller.guard.detour_extra_m",
                "must be in [0, 5] m",
            )?;
            // Its 20 instants must stay close enough that no contact slips between them.
            check((0.5..=4.0).contains(&g.horizon_s), "controller.guard.horizon_s", "must be in [0.5, 4] s")?;
            check((0.0..=5.0).contains(&g.margin_m), "controller.guard.margin_m", "must be in [0, 5] m")?;
            check(
                (4..=crate::guard::MAX_DIRECTIONS as u32).contains(&g.directions),
                "controller.guard.directions",
                "must be in [4, 256]",
            )?;
            check(
                (0.0..=180.0).contains(&g.detour_deg),
                "controller.guard.detour_deg",
                "must be in [0, 180] degrees",
            )?;
            check(
                (0.01..=5.0).contains(&g.turn_window_s),
                "controller.guard.turn_window_s",
                "must be in [0.01, 5] s",
            )?;
        }
        check(k.damping >= 0.0, "controller.damping", "must not be negative")?;
        check(
            k.heading_kp >= 0.0 && k.heading_kd >= 0.0,
            "controller.heading_kp",
            "gains must not be negative",
        )?;
        check(k.reference_blend_speed > 0.0, "controller.reference_blend_speed", "must be positive")?;
        let f = &k.potential_field;
        for (v, name) in [
            (f.alpha_p, "controller.potential_field.alpha_p"),
            (f.alpha_v, "controller.potential_field.alpha_v"),
            (f.cruise_speed, "controller.potential_field.cruise_speed"),
            (f.eta, "controller.potential_field.eta"),
            (f.influence_m, "controller.potential_field.influence_m"),
            (f.max_accel, "controller.potential_field.max_accel"),
        ] {
            within(&[v], PLAUSIBLE, name)?;
            check(v > 0.0, name, "must be positive")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::GuardConfig;
    use super::*;

    fn with_target(target: &str, motion: &str) -> Result<Scenario, String> {
        let text = format!(
            "name = 'r'\nseed = 1\n[robot]\nstart = [1.0, 1.0]\n[target]\n{target}\n[obstacle.motion]\n{motion}\n"
        );
        Scenario::from_toml_str(&text, "r.toml").map_err(|e| e.to_string())
    }

    const STILL: &str = "kind = 'constant-velocity'\nstart = [5.0, 5.0]\nvelocity = [0.0, 0.0]";

    #[test]
    fn camera_bursts_are_checked_field_by_field() {
        let with = |bursts: &str| {
            let text = format!(
                "name = 'b'\nseed = 1\nrate_hz = 100.0\n[robot]\nstart = [1.0, 1.0]\n[target]\nposition = [5.0, 5.0]\n\
                 [obstacle.motion]\n{STILL}\n[camera]\nbursts = {bursts}\n"
            );
            Scenario::from_toml_str(&text, "b.toml").map_err(|e| e.to_string())
        };
        assert!(with("{ every_s = 2.0, length_s = [0.2, 1.0] }").is_ok());
        for (bursts, field) in [
            ("{ every_s = 0.0, length_s = [0.2, 1.0] }", "camera.bursts.every_s"),
            ("{ every_s = nan, length_s = [0.2, 1.0] }", "camera.bursts.every_s"),
            // Below one frame (0.01 s at 100 Hz) a stretch would begin every frame.
            ("{ every_s = 0.005, length_s = [0.2, 1.0] }", "camera.bursts.every_s"),
            ("{ every_s = 2.0, length_s = [1.0, 0.2] }", "camera.bursts.length_s"),
            ("{ every_s = 2.0, length_s = [0.001, 0.2] }", "camera.bursts.length_s"),
            ("{ every_s = 2.0, length_s = [-1.0, 0.2] }", "camera.bursts.length_s"),
            ("{ every_s = 2.0, length_s = [0.2, inf] }", "camera.bursts.length_s"),
        ] {
            let e = with(bursts).unwrap_err();
            assert!(e.contains(field), "{bursts}: {e}");
        }
        assert!(with("{ every_s = 2.0 }").unwrap_err().contains("length_s"));
        assert!(with("{ every_s = 2.0, length_s = [0.2, 1.0], often = 1 }").unwrap_err().contains("often"));
    }

    #[test]
    fn a_circling_obstacles_phase_is_an_angle_taken_modulo_two_pi() {
        let circle = |phase: &str| {
            let motion = format!(
                "kind = 'circular'\ncenter = [5.0, 5.0]\nradius_m = 2.0\nangular_speed = 0.3\n{phase}"
            );
            with_target("position = [9.0, 9.0]", &motion)
        };
        let phase_of = |s: Scenario| match s.obstacle.motion {
            Motion::Circular { phase, .. } => phase,
            m => panic!("{m:?}"),
        };
        let seven = phase_of(circle("phase = 7.0").unwrap());
        assert!((seven - (7.0 - std::f64::consts::TAU)).abs() < 1e-12, "{seven}");
        assert!(
            (phase_of(circle("phase = -40.0").unwrap()) - crate::bearing::wrap_angle(-40.0)).abs() < 1e-15
        );
        assert_eq!(phase_of(circle("phase = 1.0").unwrap()), 1.0, "one in range is as given");
        // Its effective form is the wrapped angle, and reads back as it.
        let s = circle("phase = 7.0").unwrap();
        let again = Scenario::from_toml_str(&s.to_effective_toml().unwrap(), "again").unwrap();
        assert_eq!(phase_of(again), seven);
        // Still a number, and a plausible one.
        assert!(circle("phase = nan").unwrap_err().contains("obstacle.motion.phase"));
        assert!(circle("phase = 1e300").unwrap_err().contains("obstacle.motion.phase"));
    }

    #[test]
    fn a_route_is_refused_with_the_field_that_is_wrong() {
        for (target, says) in [
            ("waypoints = []", "must not be empty"),
            ("waypoints = [[2.0, 2.0]]\nlooped = true", "at least two waypoints"),
            ("looped = true", "give target.position"),
            ("waypoints = [[2.0, 2.0], [2.0, 2.05]]", "target.waypoints[1]"),
            // The closing leg of a loop counts too.
            ("waypoints = [[2.0, 2.0], [5.0, 2.0], [2.0, 2.01]]\nlooped = true", "target.waypoints[0]"),
            ("waypoints = [[2.0, 2.0], [2e6, 2.0]]", "target.waypoints[1]"),
            ("waypoints = [[2.0, 2.0]]\nspeed = 1.0", "unknown field"),
        ] {
            let e = with_target(target, STILL).unwrap_err();
            assert!(e.contains(says), "{target}: {e}");
        }
        let many: Vec<String> = (0..=MAX_WAYPOINTS).map(|i| format!("[{}.0, 0.0]", i % 2 * 3)).collect();
        let e = with_target(&format!("waypoints = [{}]", many.join(", ")), STILL).unwrap_err();
        assert!(e.contains("at most"), "{e}");
    }

    #[test]
    fn bounds_must_hold_the_start_and_have_room() {
        let motion = |b: &str| {
            format!("kind = 'constant-velocity'\nstart = [5.0, 5.0]\nvelocity = [0.1, 0.0]\nbounds = {b}")
        };
        let target = "position = [2.0, 2.0]";
        assert!(with_target(target, &motion("{ min = [0.0, 0.0], max = [9.0, 9.0] }")).is_ok());
        let e = with_target(target, &motion("{ min = [6.0, 0.0], max = [9.0, 9.0] }")).unwrap_err();
        assert!(e.contains("must be inside obstacle.motion.bounds"), "{e}");
        let e = with_target(target, &motion("{ min = [0.0, 5.0], max = [9.0, 5.0] }")).unwrap_err();
        assert!(e.contains("at least 1 mm"), "{e}");
    }

    #[test]
    fn the_guard_is_on_unless_turned_off_the_evading_stop_off_unless_asked_both_checked_and_passed_on() {
        let plain = with_target("position = [2.0, 2.0]", STILL).unwrap();
        assert_eq!((plain.controller.guard, plain.watchdog.evade), (Some(GuardConfig::default()), false));
        let on = |extra: &str| {
            let text = format!(
                "name = 'g'\nseed = 1\n[robot]\nstart = [1.0, 1.0]\n[target]\nposition = [2.0, 2.0]\n[obstacle.motion]\n{STILL}\n{extra}"
            );
            Scenario::from_toml_str(&text, "g.toml").map_err(|e| e.to_string())
        };
        let s = on("[controller.guard]\nmargin_m = 0.3\n[watchdog]\nevade = true").unwrap();
        assert_eq!(s.controller.guard, Some(GuardConfig { margin_m: 0.3, ..GuardConfig::default() }));
        assert!(s.watchdog.evade);
        let again = Scenario::from_toml_str(&s.to_effective_toml().unwrap(), "effective").unwrap();
        assert_eq!(again, s);
        // Off, and still off in the file the children are given; `true` is the defaults.
        let off = on("[controller]\nguard = false").unwrap();
        assert_eq!(off.controller.guard, None);
        let again = Scenario::from_toml_str(&off.to_effective_toml().unwrap(), "effective").unwrap();
        assert_eq!(again, off);
        assert_eq!(on("[controller]\nguard = true").unwrap().controller.guard, Some(GuardConfig::default()));
        for (extra, says) in [
            ("[controller]\nguard = 1", "controller.guard"),
            ("[controller.guard]\nhorizon_s = 0.0", "controller.guard.horizon_s"),
            ("[controller.guard]\nmargin_m = -0.1", "controller.guard.margin_m"),
            ("[controller.guard]\nsteer_extra_m = nan", "controller.guard"),
            ("[controller.guard]\ndirections = 2", "controller.guard.directions"),
            ("[controller.guard]\nturn_window_s = 0.0", "controller.guard.turn_window_s"),
            ("[controller.guard]\ndetour_deg = 181.0", "controller.guard.detour_deg"),
            ("[controller.guard]\ndetour_deg = -1.0", "controller.guard.detour_deg"),
            ("[controller.guard]\ndetour_extra_m = -0.1", "controller.guard.detour_extra_m"),
            ("[controller.guard]\ndetour_extra_m = inf", "controller.guard"),
            ("[controller.guard]\nlook = 1.0", "unknown field"),
            ("[watchdog]\nevade_force_n = 0.0", "watchdog.evade_force_n"),
        ] {
            let e = on(extra).unwrap_err();
            assert!(e.contains(says), "{extra}: {e}");
        }
    }

    #[test]
    fn a_looped_route_and_bounds_survive_the_effective_toml_the_children_get() {
        let s = with_target(
            "waypoints = [[2.0, 2.0], [6.0, 2.0], [6.0, 6.0]]\nlooped = true\ntolerance_m = 0.1",
            "kind = 'random-acceleration'\nstart = [5.0, 5.0]\nvelocity = [0.1, 0.0]\naccel_psd = 0.01\nbounds = { min = [3.0, 3.0], max = [7.0, 7.0] }",
        )
        .unwrap();
        let again = Scenario::from_toml_str(&s.to_effective_toml().unwrap(), "effective").unwrap();
        assert_eq!(again, s);
        assert!(again.target.looped() && again.target.waypoints().len() == 3);
        // One target is written back as `position`, as a user would write it.
        let one = with_target("position = [2.0, 3.0]", STILL).unwrap();
        assert!(one.to_effective_toml().unwrap().contains("position = [2.0, 3.0]"));
    }
}
