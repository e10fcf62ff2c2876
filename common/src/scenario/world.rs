//! What a scenario puts in the world: the robot's start and body, the target (a point or a
//! route) and the obstacle's motion.

use serde::{Deserialize, Serialize};

use crate::robot::RobotParams;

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
    pub(super) waypoints: Vec<[f64; 2]>,
    pub(super) looped: bool,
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
    pub(super) position: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) waypoints: Option<Vec<[f64; 2]>>,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub(super) looped: bool,
    #[serde(default = "default_tolerance")]
    pub(super) tolerance_m: f64,
    #[serde(default = "default_speed_tolerance")]
    pub(super) speed_tolerance: f64,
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
        /// Start angle, rad: any finite angle, taken modulo 2π into (−π, π] when the
        /// scenario is read.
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
