//! Scenario files: everything one run needs — start, target, obstacle motion, camera,
//! filter and controller settings, seed — in TOML, with unknown fields rejected and every
//! value range-checked (errors name the file and the field).
//!
//! ```
//! use omnifuzz_common::scenario::Scenario;
//! let s = Scenario::from_toml_str(r#"
//!     name = "demo"
//!     seed = 7
//!     [robot]
//!     start = [6.0, 10.0]
//!     [target]
//!     position = [7.2, 0.8]
//!     [obstacle.motion]
//!     kind = "constant-velocity"
//!     start = [4.0, 5.0]
//!     velocity = [0.2, 0.0]
//! "#, "demo.toml").unwrap();
//! assert_eq!(s.rate_hz, 1000.0);
//! let err = Scenario::from_toml_str("name = 'x'\nseed = 1\nspeed = 3\n", "bad.toml").unwrap_err();
//! assert!(err.to_string().contains("bad.toml") && err.to_string().contains("speed"));
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::camera::CameraConfig;
use crate::robot::RobotParams;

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

/// Where a fuzzy system comes from: one of the systems built into the controller
/// (`builtin:angle`), or a `.fis` file (a path; relative to the scenario file).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum FisRef {
    /// A system shipped inside the controller, by name (`force`, `angle`, …).
    Builtin(String),
    /// A `.fis` file.
    File(PathBuf),
}

impl FisRef {
    /// The prefix that names a built-in system in a scenario file.
    pub const BUILTIN_PREFIX: &'static str = "builtin:";

    /// Reads a reference as a scenario file writes it.
    pub fn parse(s: &str) -> FisRef {
        match s.strip_prefix(FisRef::BUILTIN_PREFIX) {
            Some(name) => FisRef::Builtin(name.trim_end_matches(".fis").to_string()),
            None => FisRef::File(PathBuf::from(s)),
        }
    }
}

impl std::fmt::Display for FisRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FisRef::Builtin(name) => write!(f, "{}{name}", FisRef::BUILTIN_PREFIX),
            FisRef::File(p) => write!(f, "{}", p.display()),
        }
    }
}

impl Serialize for FisRef {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for FisRef {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<FisRef, D::Error> {
        let s = String::deserialize(d)?;
        if s.trim().is_empty() {
            return Err(serde::de::Error::custom("a FIS reference must not be empty"));
        }
        Ok(FisRef::parse(&s))
    }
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

/// Where the robot starts, and what it is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Start position, m.
    pub start: [f64; 2],
    /// Start heading, rad.
    #[serde(default)]
    pub theta: f64,
    /// Its physical parameters.
    #[serde(default)]
    pub params: RobotParams,
}

/// Where the robot must go — one target, or a patrol route of waypoints taken in turn —
/// and what "reached" means (the same rule at every waypoint).
///
/// A file gives either `position = [x, y]` or `waypoints = [[x, y], …]` (with
/// `looped = true` to start over after the last). Leg `k` is the way to waypoint
/// `k mod n`; a looped patrol never ends by reaching, so its run ends at its timeout or
/// duration. [`crate::route::RouteProgress`] keeps to the rule.
///
/// ```
/// use omnifuzz_common::scenario::TargetConfig;
/// let t: TargetConfig = toml::from_str("waypoints = [[1.0, 1.0], [5.0, 1.0]]\nlooped = true").unwrap();
/// assert_eq!((t.waypoint(0), t.waypoint(3), t.legs()), ([1.0, 1.0], [5.0, 1.0], None));
/// let one: TargetConfig = toml::from_str("position = [2.0, 3.0]").unwrap();
/// assert_eq!((one.waypoints(), one.legs()), (&[[2.0, 3.0]][..], Some(1)));
/// assert!(toml::from_str::<TargetConfig>("position = [2.0, 3.0]\nwaypoints = [[1.0, 1.0]]").is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TargetFile", into = "TargetFile")]
pub struct TargetConfig {
    /// Never empty.
    waypoints: Vec<[f64; 2]>,
    looped: bool,
    /// "Reached" means within this distance of the target… m.
    pub tolerance_m: f64,
    /// …and slower than this. m/s.
    pub speed_tolerance: f64,
}

/// [`TargetConfig`] as a file writes it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TargetFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    position: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    waypoints: Option<Vec<[f64; 2]>>,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    looped: bool,
    #[serde(default = "default_tolerance")]
    tolerance_m: f64,
    #[serde(default = "default_speed_tolerance")]
    speed_tolerance: f64,
}

impl TryFrom<TargetFile> for TargetConfig {
    type Error = String;

    fn try_from(f: TargetFile) -> Result<TargetConfig, String> {
        let waypoints = match (f.position, f.waypoints) {
            (Some(p), None) => vec![p],
            (None, Some(w)) if !w.is_empty() => w,
            (None, Some(_)) => return Err("target.waypoints must not be empty".into()),
            (Some(_), Some(_)) => {
                return Err(
                    "give target.position (one target) or target.waypoints (a route), not both".into()
                );
            }
            (None, None) => {
                return Err("give target.position (one target) or target.waypoints (a route)".into());
            }
        };
        if f.looped && waypoints.len() < 2 {
            return Err("a looped route needs at least two waypoints".into());
        }
        Ok(TargetConfig {
            waypoints,
            looped: f.looped,
            tolerance_m: f.tolerance_m,
            speed_tolerance: f.speed_tolerance,
        })
    }
}

impl From<TargetConfig> for TargetFile {
    fn from(t: TargetConfig) -> TargetFile {
        let single = t.waypoints.len() == 1 && !t.looped;
        TargetFile {
            position: single.then(|| t.waypoints[0]),
            waypoints: (!single).then_some(t.waypoints),
            looped: t.looped,
            tolerance_m: t.tolerance_m,
            speed_tolerance: t.speed_tolerance,
        }
    }
}

impl TargetConfig {
    /// One target at `position`, with the default tolerances.
    pub fn at(position: [f64; 2]) -> TargetConfig {
        TargetConfig {
            waypoints: vec![position],
            looped: false,
            tolerance_m: default_tolerance(),
            speed_tolerance: default_speed_tolerance(),
        }
    }

    /// A route through `waypoints` (started over after the last if `looped`), with the
    /// default tolerances; `None` if there is no waypoint, or a looped one has only one.
    pub fn route(waypoints: Vec<[f64; 2]>, looped: bool) -> Option<TargetConfig> {
        let t = TargetConfig { waypoints, looped, ..TargetConfig::at([0.0; 2]) };
        (!t.waypoints.is_empty() && (!looped || t.waypoints.len() >= 2)).then_some(t)
    }

    /// Makes it one target at `position`, keeping the tolerances.
    pub fn set_single(&mut self, position: [f64; 2]) {
        (self.waypoints, self.looped) = (vec![position], false);
    }

    /// The waypoints, in order (one for a single target).
    pub fn waypoints(&self) -> &[[f64; 2]] {
        &self.waypoints
    }

    /// Whether the route starts over after its last waypoint.
    pub fn looped(&self) -> bool {
        self.looped
    }

    /// The first waypoint (the target, for a single one).
    pub fn first(&self) -> [f64; 2] {
        self.waypoints[0]
    }

    /// The waypoint leg `leg` goes to (the last one past the end of an open route).
    pub fn waypoint(&self, leg: u64) -> [f64; 2] {
        let n = self.waypoints.len() as u64;
        let i = if self.looped { leg % n } else { leg.min(n - 1) };
        self.waypoints[i as usize]
    }

    /// How many legs the route has; `None` for a looped one, which has no end.
    pub fn legs(&self) -> Option<u64> {
        (!self.looped).then_some(self.waypoints.len() as u64)
    }

    /// Whether leg `leg` is the route's last (reaching its waypoint ends the run).
    pub fn is_last_leg(&self, leg: u64) -> bool {
        self.legs().is_some_and(|n| leg.saturating_add(1) >= n)
    }

    /// The rule of "reached": within `tolerance_m` of `waypoint` and slower than
    /// `speed_tolerance`.
    pub fn reached(&self, waypoint: [f64; 2], robot: &crate::robot::RobotState) -> bool {
        let d = crate::bearing::length(waypoint[0] - robot.x, waypoint[1] - robot.y);
        d < self.tolerance_m && robot.speed() < self.speed_tolerance
    }
}

fn default_tolerance() -> f64 {
    0.05
}
fn default_speed_tolerance() -> f64 {
    0.05
}

/// The moving obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleConfig {
    /// Obstacle radius, m.
    #[serde(default = "default_obstacle_radius")]
    pub radius_m: f64,
    /// How it truly moves.
    pub motion: Motion,
}

fn default_obstacle_radius() -> f64 {
    0.3
}

/// How the obstacle truly moves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Motion {
    /// Straight line at constant velocity; with `bounds`, bouncing off the walls of that
    /// box (mirror reflection: the speed is kept, the component across the wall flips).
    ConstantVelocity {
        /// Position at t = 0, m.
        start: [f64; 2],
        /// m/s.
        velocity: [f64; 2],
        /// The box it bounces inside, if any.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        bounds: Option<Bounds>,
    },
    /// The paper's "moving arm": a circle about `center`.
    Circular {
        /// Centre of the circle, m.
        center: [f64; 2],
        /// Its radius, m.
        radius_m: f64,
        /// rad/s, positive counter-clockwise.
        angular_speed: f64,
        /// Start angle, rad.
        #[serde(default)]
        phase: f64,
    },
    /// The EKF's own model (eq. 9): white acceleration, piecewise constant per step, of
    /// spectral density `accel_psd` (m²/s³).
    RandomAcceleration {
        /// Position at t = 0, m.
        start: [f64; 2],
        /// Velocity at t = 0, m/s.
        velocity: [f64; 2],
        /// Acceleration spectral density, m²/s³.
        accel_psd: f64,
        /// The box it is kept inside by bouncing off its walls, if any (put it inside the
        /// camera's view and the obstacle never leaves it).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        bounds: Option<Bounds>,
    },
}

/// An axis-aligned box an obstacle moves inside: `bounds = { min = [x, y], max = [x, y] }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    /// The lower-left corner, m.
    pub min: [f64; 2],
    /// The upper-right corner, m.
    pub max: [f64; 2],
}

impl Bounds {
    /// Whether `p` is inside (walls included).
    pub fn contains(&self, p: [f64; 2]) -> bool {
        (0..2).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
}

/// Extended Kalman filter settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Acceleration spectral density of the process noise q, m²/s³. Per step the
    /// acceleration variance is q / t (so velocity diffuses by q per second).
    pub accel_psd: f64,
    /// NIS gate: a measurement with yᵀS⁻¹y above this is not fused. Default 13.8 is the
    /// chi-square 99.9% point for 2 degrees of freedom.
    pub gate_chi2: f64,
    /// Prior standard deviation of the velocity at initialization, m/s (the position
    /// prior comes from the pixel noise at the first measurement).
    pub init_velocity_sigma: f64,
    /// Coasting (no fused measurement) for longer than this makes the track "lost", s.
    pub lost_after_s: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig { accel_psd: 0.05, gate_chi2: 13.8, init_velocity_sigma: 1.0, lost_after_s: 1.0 }
    }
}

/// Which control law turns the estimate into a force.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// The paper's two Mamdani systems (force, rotation angle) and eq. 17.
    #[default]
    Fuzzy,
    /// Ge & Cui's potential field (the paper's ref. [16]), the baseline.
    PotentialField,
}

impl ControllerKind {
    /// Every kind.
    pub const ALL: [ControllerKind; 2] = [ControllerKind::Fuzzy, ControllerKind::PotentialField];

    /// Its name in scenario files and reports.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Fuzzy => "fuzzy",
            ControllerKind::PotentialField => "potential-field",
        }
    }
}

impl std::str::FromStr for ControllerKind {
    type Err = String;

    fn from_str(s: &str) -> Result<ControllerKind, String> {
        ControllerKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("no controller kind '{s}' (fuzzy, potential-field)"))
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

/// The potential field's gains (Ge & Cui 2002 with `m = n = 2`; see
/// `omnifuzz_controller::potential`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PotentialFieldConfig {
    /// α_p of the attraction to the target's position, 1/s² (the spring is 2α_p).
    pub alpha_p: f64,
    /// α_v of the attraction to the target's velocity, 1/s (the damper is 2α_v).
    pub alpha_v: f64,
    /// The speed the capped spring settles at in free space, m/s. Default: the fuzzy
    /// controller's cruise at full force (F_max / damping ≈ 0.7 m/s), so that the two are
    /// compared on how they avoid, not on how fast they drive.
    pub cruise_speed: f64,
    /// η, the strength of the repulsion, m³/s².
    pub eta: f64,
    /// ρ_0, the influence distance of the obstacle beyond the braking distance, m.
    pub influence_m: f64,
    /// a_max: the acceleration the command is limited to and braking distances assume, m/s².
    pub max_accel: f64,
}

impl Default for PotentialFieldConfig {
    fn default() -> Self {
        PotentialFieldConfig {
            alpha_p: 0.5,
            alpha_v: 1.0,
            cruise_speed: 0.7,
            eta: 0.1,
            influence_m: 1.5,
            max_accel: 1.0,
        }
    }
}

/// Controller settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// The control law: `fuzzy` (the paper's, the default) or `potential-field` (the
    /// baseline). Both get the same estimate and the same feedback linearization.
    pub kind: ControllerKind,
    /// The potential field's gains (used by `kind = "potential-field"`).
    pub potential_field: PotentialFieldConfig,
    /// The force system (paper Table 2): `builtin:force` (the default) or a `.fis` path,
    /// relative to the scenario file.
    pub force_fis: FisRef,
    /// The rotation-angle system (paper Table 3): `builtin:angle` (the default; also
    /// `builtin:angle-paper`, `builtin:angle-swapped`) or a `.fis` path.
    pub angle_fis: FisRef,
    /// Viscous damping the controller adds, N·s/m: u* = F/m − (b/m)·v. The paper's force
    /// law alone makes the linearized robot a frictionless double integrator that
    /// overshoots and circles the target; b = 20 gives ~0.7 m/s cruise at full force
    /// and a near-critically damped stop (F rises ~12 N/m near the target). 0 = the
    /// paper's law verbatim.
    pub damping: f64,
    /// Heading hold: θ̈* = −k_d θ̇ − k_p (θ − θ₀). The paper takes θ̈* = 0, which holds θ
    /// only while nothing saturates; this restores it after saturation. k_p, 1/s².
    pub heading_kp: f64,
    /// k_d of the heading hold, 1/s.
    pub heading_kd: f64,
    /// Below this speed the bearing reference blends from the direction of motion to the
    /// direction of the target, so the reference is defined at rest. m/s.
    pub reference_blend_speed: f64,
    /// The angle system sees the obstacle where it will be at the closest approach, at
    /// most this far ahead (0 = where it is now, as the paper's inputs read literally). s.
    pub lookahead_s: f64,
    /// Estimate older than this (in cycles, or 5 periods of wall time waiting for it):
    /// the controller answers frames itself, coasting the obstacle on the last estimate's
    /// velocity and treating it as `coast_margin_m` nearer.
    pub coast_after_cycles: u32,
    /// R12 compares the obstacle's distance with the target's, but no farther than this:
    /// `R12 = R1 − min(R2, target_horizon_m)`. The paper's R12 (`inf`) makes any obstacle
    /// nearer than a far target "near", which held the robot 45° off course for seconds;
    /// 1 m asks only "is the obstacle within a metre or two?" until the target is that near. m.
    pub target_horizon_m: f64,
    /// An obstacle moving away from the robot counts as farther by its receding speed
    /// times this (0: the paper's distance). s.
    pub receding_discount_s: f64,
    /// How much nearer a coasted obstacle is taken to be (R12 lowered), m.
    pub coast_margin_m: f64,
    /// Estimate older than this: the controller commands a stop. s.
    pub stop_after_s: f64,
    /// Deceleration of that stop, m/s².
    pub stop_decel: f64,
    /// The avoidance guard over the fuzzy law (`[controller.guard]`; absent = off, the
    /// paper's law alone). See [`GuardConfig`].
    pub guard: Option<GuardConfig>,
}

/// The avoidance guard: our addition, not the paper's. The fuzzy law reads the obstacle's
/// closest approach on a straight line, and an obstacle behind the robot counts as
/// harmless (Table 3 steers straight on); an obstacle that turns (the moving arm) or
/// overtakes the robot from behind defeats both. The guard predicts the next `horizon_s`
/// — the obstacle on its estimated turning path and on a straight one, the robot under
/// the force law — and when the fuzzy command's predicted clearance falls below
/// `margin_m`, steers at full force in the direction nearest the fuzzy one that keeps it.
/// It guards the fuzzy law only: the potential field (`kind = "potential-field"`) has its
/// own repulsion and runs without it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuardConfig {
    /// How far ahead the guard looks, s. The robot (τ = m/b = 0.5 s, 0.7 m/s cruise) needs
    /// about 2 s to step a robot's width aside; beyond 3 s the turning prediction drifts
    /// with the turn-rate error and the guard holds the robot back for nothing.
    pub horizon_s: f64,
    /// Predicted clearance below which the fuzzy command is overridden, m (the guard adds
    /// half the horizon times the estimate's velocity uncertainty, ~0.13 m on a converged
    /// track).
    pub margin_m: f64,
    /// A direction the guard steers to must clear by this much more than the margin, m:
    /// steering to the least that will do rides the margin's edge, where a prediction's
    /// error (an obstacle bouncing off a wall, a restarted estimator) ends in contact.
    pub steer_extra_m: f64,
    /// Directions tried, evenly spaced round the circle.
    pub directions: u32,
    /// The obstacle's turn rate is read from its estimated velocity over this long, s
    /// (the EKF's velocity is noisy from one cycle to the next).
    pub turn_window_s: f64,
}

impl Default for GuardConfig {
    fn default() -> Self {
        // Chosen on 600 s runs of the moving arm across a patrol route (a star through its
        // circle) and of `soak`, under the launcher's fault mix replayed in one process
        // (`sim --chaos 4 --chaos-stall 7`), 10–20 seeds each: horizon 2 / 2.5 s, margin
        // 0.2–0.45 m, steer extra 0–0.4 m. At 2 s every setting collided on some seed; at
        // 2.5 s, 0.2 + 0.2 m was the one with none in 20 that kept the most encounters
        // (wider margins keep the robot waiting for the obstacle to go by).
        GuardConfig { horizon_s: 2.5, margin_m: 0.2, steer_extra_m: 0.2, directions: 16, turn_window_s: 0.25 }
    }
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            kind: ControllerKind::Fuzzy,
            potential_field: PotentialFieldConfig::default(),
            force_fis: FisRef::Builtin("force".into()),
            angle_fis: FisRef::Builtin("angle".into()),
            damping: 20.0,
            heading_kp: 4.0,
            heading_kd: 4.0,
            reference_blend_speed: 0.05,
            // The three below were chosen together with `fis/angle.fis` on sweeps (seeds 2
            // and 3, never the reporting seed 1); fis/README.md has the ablation.
            lookahead_s: 3.0,
            target_horizon_m: 1.0,
            receding_discount_s: 2.0,
            coast_after_cycles: 3,
            coast_margin_m: 0.5,
            stop_after_s: 1.0,
            stop_decel: 1.0,
            guard: None,
        }
    }
}

/// What the plant does when commands stop coming (realtime mode).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogConfig {
    /// Consecutive deadline misses during which the last valid command is held; after
    /// that the plant brakes the robot to rest on its own (safe stop).
    pub hold_cycles: u32,
    /// Deceleration of the safe stop, m/s² (limited further by the actuators).
    pub brake_decel: f64,
    /// A safe stop that gets out of the way (off by default: the plain brake). A robot
    /// braked to rest in the path of a moving obstacle is hit; with this the safe stop
    /// runs the [guard](crate::guard) over braking, as a robot's own short-range sensing
    /// would: the obstacle's true position and velocity (and, for the moving arm, its true
    /// turn rate), with `[controller.guard]`'s settings (or their defaults) and the
    /// controller's damping. When braking would come within the guard's margin, it steers
    /// aside at `evade_force_n` instead. A controller's own stop (it has had no estimate
    /// for `stop_after_s`, so it is as blind as a silent one) is carried out the same way.
    pub evade: bool,
    /// The evading safe stop's force, N (the built-in force system's full force).
    pub evade_force_n: f64,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        WatchdogConfig { hold_cycles: 5, brake_decel: 1.0, evade: false, evade_force_n: 14.0 }
    }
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
        s.validate().map_err(|(field, reason)| ScenarioError::Field {
            source_name: source_name.to_string(),
            field,
            reason,
        })?;
        Ok(s)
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
        check(t.waypoints.len() <= MAX_WAYPOINTS, "target.waypoints", format!("at most {MAX_WAYPOINTS}"))?;
        for (i, w) in t.waypoints.iter().enumerate() {
            let field = if t.waypoints.len() == 1 {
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
        let closing = t.looped.then(|| (t.waypoints.len() - 1, 0));
        for (i, j) in (1..t.waypoints.len()).map(|j| (j - 1, j)).chain(closing) {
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
                within(&[*phase], std::f64::consts::TAU, "obstacle.motion.phase")?;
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
        if let Some(g) = &k.guard {
            finite(&[g.horizon_s, g.margin_m, g.steer_extra_m, g.turn_window_s], "controller.guard")?;
            check(
                (0.0..=5.0).contains(&g.steer_extra_m),
                "controller.guard.steer_extra_m",
                "must be in [0, 5] m",
            )?;
            // Its 20 instants must stay close enough that no contact slips between them.
            check((0.5..=4.0).contains(&g.horizon_s), "controller.guard.horizon_s", "must be in [0.5, 4] s")?;
            check((0.0..=5.0).contains(&g.margin_m), "controller.guard.margin_m", "must be in [0, 5] m")?;
            check((4..=256).contains(&g.directions), "controller.guard.directions", "must be in [4, 256]")?;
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
    use super::*;

    fn with_target(target: &str, motion: &str) -> Result<Scenario, String> {
        let text = format!(
            "name = 'r'\nseed = 1\n[robot]\nstart = [1.0, 1.0]\n[target]\n{target}\n[obstacle.motion]\n{motion}\n"
        );
        Scenario::from_toml_str(&text, "r.toml").map_err(|e| e.to_string())
    }

    const STILL: &str = "kind = 'constant-velocity'\nstart = [5.0, 5.0]\nvelocity = [0.0, 0.0]";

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
    fn the_guard_and_the_evading_stop_are_off_unless_asked_checked_and_passed_on_to_the_children() {
        let plain = with_target("position = [2.0, 2.0]", STILL).unwrap();
        assert_eq!((plain.controller.guard, plain.watchdog.evade), (None, false), "the paper's law alone");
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
        for (extra, says) in [
            ("[controller.guard]\nhorizon_s = 0.0", "controller.guard.horizon_s"),
            ("[controller.guard]\nmargin_m = -0.1", "controller.guard.margin_m"),
            ("[controller.guard]\nsteer_extra_m = nan", "controller.guard"),
            ("[controller.guard]\ndirections = 2", "controller.guard.directions"),
            ("[controller.guard]\nturn_window_s = 0.0", "controller.guard.turn_window_s"),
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
