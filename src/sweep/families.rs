//! The randomized scenario families `sweep` generates: an obstacle timed to meet the robot
//! on its straight path (constant velocity, a circle, or the EKF's random-acceleration
//! model), and *controls* that the straight line clearly misses. Every case is a pure
//! function of `(seed, index)` — its own random stream — so a case can be regenerated on
//! its own, on any thread, and a sweep's cases do not depend on how many there are.
//!
//! **The straight-line robot.** Conflicts are timed, and every case is labelled, against a
//! nominal robot that drives the straight line from start to target: it accelerates as
//! the damped fuzzy law does at full force, `d(t) = v_c (t − τ (1 − e^(−t/τ)))` with cruise
//! `v_c` = [`NOMINAL_SPEED`] and time constant `τ = m / b`, and stops at the target. The
//! label `straight_miss_m` is the smallest edge-to-edge distance between that robot and the
//! obstacle's *true* motion (the very trajectory the plant will draw, random acceleration
//! included): below 0, driving straight would collide.
//!
//! **What a family guarantees.** A conflict's straight line collides (`straight_miss_m <
//! 0`), and the obstacle has been in the camera's view for [`MIN_SEEN_S`] when it would;
//! a control's straight line misses by at least [`CONTROL_MISS_M`]. Start and target lie in the
//! camera's image (with a margin) no more than 18 m out, 5–12 m apart; the obstacle starts at least 1 m from the
//! robot (edge to edge) and a circling one never passes within 1 m of the start or the
//! target, so no case is lost before it begins or unwinnable by construction. Each case
//! draws one camera drop rate from the sweep's list.
//!
//! ```
//! use omnifuzz::sweep::families::{Family, generate};
//! let a = generate(1, 7, &Family::ALL, &[0.0, 0.2])?;
//! let b = generate(1, 7, &Family::ALL, &[0.0, 0.2])?;
//! assert_eq!(a.scenario, b.scenario, "a case is a function of (seed, index)");
//! if a.label.family == Some(Family::Control) {
//!     assert!(a.label.straight_miss_m >= 1.0);
//! } else {
//!     assert!(a.label.straight_miss_m < 0.0);
//! }
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::f64::consts::PI;

use anyhow::{Context, bail};
use omnifuzz_common::bearing::wrap_angle;
use omnifuzz_common::camera::PinholeCamera;
use omnifuzz_common::scenario::{Motion, Scenario};
use omnifuzz_plant::Plant;
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The nominal robot's cruise speed, m/s: the fuzzy law's at full force, `F_max / b` =
/// 14 N / 20 N·s/m (the potential field's `cruise_speed` is set to the same).
pub const NOMINAL_SPEED: f64 = 0.7;

/// A control's straight line misses the obstacle by at least this, m.
pub const CONTROL_MISS_M: f64 = 1.5;

/// A conflict's obstacle is in the camera's view for at least this long before it would
/// meet the straight-line robot, s: long enough for the EKF to have its velocity (a track
/// begun a second before a collision is a test of the camera's placement, not of control).
pub const MIN_SEEN_S: f64 = 3.0;

/// Attempts at drawing a case that meets its family's guarantee before giving up.
const ATTEMPTS: usize = 500;

/// How far out (y, m) starts and targets may lie.
const FAR_Y_M: f64 = 18.0;

/// Pixels of margin a start or target keeps from the image's edges.
const VIEW_MARGIN_PX: f64 = 20.0;

/// A family of generated scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Family {
    /// Constant velocity, 0.3–1.0 m/s, crossing the path at 30–150°.
    ConstantVelocity,
    /// The paper's "moving arm": a circle of radius 1.5–3.5 m at 0.3–0.8 m/s through the
    /// path.
    Circular,
    /// The EKF's own model (white acceleration, 0.005–0.05 m²/s³) from a crossing
    /// velocity of 0.3–0.8 m/s.
    RandomAcceleration,
    /// Any of the three motions, timed 4–10 s away from the robot: a straight line misses.
    Control,
}

impl Family {
    /// Every family, in the order the sweep interleaves them.
    pub const ALL: [Family; 4] =
        [Family::ConstantVelocity, Family::Circular, Family::RandomAcceleration, Family::Control];

    /// Its name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Family::ConstantVelocity => "constant-velocity",
            Family::Circular => "circular",
            Family::RandomAcceleration => "random-acceleration",
            Family::Control => "control",
        }
    }

    /// Whether the obstacle is timed to meet the robot (everything but the controls).
    pub fn is_conflict(self) -> bool {
        self != Family::Control
    }
}

impl std::str::FromStr for Family {
    type Err = String;

    fn from_str(s: &str) -> Result<Family, String> {
        Family::ALL.into_iter().find(|f| f.name() == s).ok_or_else(|| {
            let names: Vec<_> = Family::ALL.iter().map(|f| f.name()).collect();
            format!("no family '{s}' ({})", names.join(", "))
        })
    }
}

/// What a case is, for reports.
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    /// The family that generated it (None: a scenario file).
    pub family: Option<Family>,
    /// The obstacle's motion: `constant-velocity`, `circular` or `random-acceleration`.
    pub motion: &'static str,
    /// Smallest edge distance between the straight-line robot and the obstacle, m.
    pub straight_miss_m: f64,
    /// Length of the straight line from start to target, m.
    pub straight_length_m: f64,
    /// The camera's drop rate.
    pub drop_rate: f64,
}

/// A generated scenario and its label.
#[derive(Debug, Clone)]
pub struct Case {
    /// The scenario, validated as a scenario file would be.
    pub scenario: Scenario,
    /// What it is.
    pub label: Label,
}

/// The family of case `index` among `families`: the conflict families take turns, and if
/// controls are among them they are every fifth case (80 % conflicts, 20 % controls).
pub fn family_of(index: usize, families: &[Family]) -> Family {
    let conflicts: Vec<Family> = families.iter().copied().filter(|f| f.is_conflict()).collect();
    let control = families.contains(&Family::Control);
    match (conflicts.is_empty(), control) {
        (true, _) => Family::Control,
        (false, false) => conflicts[index % conflicts.len()],
        (false, true) if index % 5 == 4 => Family::Control,
        (false, true) => conflicts[(index - index / 5) % conflicts.len()],
    }
}

/// The motion's name in scenario files.
pub fn motion_name(m: &Motion) -> &'static str {
    match m {
        Motion::ConstantVelocity { .. } => "constant-velocity",
        Motion::Circular { .. } => "circular",
        Motion::RandomAcceleration { .. } => "random-acceleration",
    }
}

/// Case `index` of the sweep seeded `seed`.
pub fn generate(seed: u64, index: usize, families: &[Family], drop_rates: &[f64]) -> anyhow::Result<Case> {
    if families.is_empty() || drop_rates.is_empty() {
        bail!("a sweep needs at least one family and one drop rate");
    }
    let family = family_of(index, families);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index as u64);
    let base = base_scenario();
    let camera = base.camera.model().context("the default camera")?;
    for _ in 0..ATTEMPTS {
        let Some(mut s) = draw(&mut rng, family, &base, &camera) else { continue };
        s.camera.drop_rate = drop_rates[rng.random_range(0..drop_rates.len())];
        s.seed = rng.next_u64();
        s.name = format!("s{seed}-{index:05}-{}", family.name());
        let line = straight_line(&s)?;
        let miss = line.miss_m;
        let ok = if family.is_conflict() {
            miss < 0.0 && line.seen_s >= MIN_SEEN_S
        } else {
            miss >= CONTROL_MISS_M
        };
        if !ok {
            continue;
        }
        // Through the file format, so a generated case is checked like any scenario and
        // written out (for a failure) exactly as it ran.
        let text = s.to_effective_toml()?;
        let scenario = Scenario::from_toml_str(&text, &s.name)?;
        let label = Label {
            family: Some(family),
            motion: motion_name(&scenario.obstacle.motion),
            straight_miss_m: miss,
            straight_length_m: length(&scenario),
            drop_rate: scenario.camera.drop_rate,
        };
        return Ok(Case { scenario, label });
    }
    bail!("case {index} ({}): no scenario met the family's conditions in {ATTEMPTS} draws", family.name())
}

/// The label of a scenario that was not generated (a file): family-less, measured the same.
pub fn label_of(s: &Scenario) -> anyhow::Result<Label> {
    // Every label is measured against the straight line from start to target, and a sweep's
    // path ratio divides by it: a route has no such line.
    anyhow::ensure!(
        s.target.legs() == Some(1),
        "{}: a sweep judges each case against the straight line from start to target, and this \
         scenario is a patrol route ({} waypoints{}); run it with `sim` or `run`",
        s.name,
        s.target.waypoints().len(),
        if s.target.looped() { ", looped" } else { "" }
    );
    Ok(Label {
        family: None,
        motion: motion_name(&s.obstacle.motion),
        straight_miss_m: straight_miss(s)?,
        straight_length_m: length(s),
        drop_rate: s.camera.drop_rate,
    })
}

/// The project defaults every generated case starts from (robot, camera, filter and
/// controller are all the defaults; only geometry, motion, drop rate and seed vary).
fn base_scenario() -> Scenario {
    let text = r#"
        name = "generated"
        description = "Generated by omnifuzz sweep."
        seed = 0
        [robot]
        start = [0.0, 0.0]
        [target]
        position = [1.0, 0.0]
        [obstacle.motion]
        kind = "constant-velocity"
        start = [5.0, 5.0]
        velocity = [0.0, 0.0]
    "#;
    // A constant text that parses (pinned by a test).
    Scenario::from_toml_str(text, "generated").unwrap_or_else(|e| panic!("base scenario: {e}"))
}

fn length(s: &Scenario) -> f64 {
    let (a, b) = (s.robot.start, s.target.first());
    (b[0] - a[0]).hypot(b[1] - a[1])
}

fn visible(camera: &PinholeCamera, p: [f64; 2]) -> bool {
    let c = &camera.config;
    camera.project(p[0], p[1]).is_some_and(|(u, v)| {
        (VIEW_MARGIN_PX..c.width - VIEW_MARGIN_PX).contains(&u)
            && (VIEW_MARGIN_PX..c.height - VIEW_MARGIN_PX).contains(&v)
    })
}

/// A point in the camera's view, at most [`FAR_Y_M`] out: the default camera (8 m up at
/// y = −6, tilted 34° down) sees a trapezoid from 12 m wide at y = 0 to 30 m wide at
/// y = 18, and on out to the horizon, but beyond ~24 m from the camera a pixel covers
/// more than 20 cm of floor and the scene is no longer one the paper's camera watches.
fn point_in_view(rng: &mut ChaCha8Rng, camera: &PinholeCamera) -> Option<[f64; 2]> {
    (0..100)
        .map(|_| [rng.random_range(-10.0..22.0), rng.random_range(-1.0..FAR_Y_M)])
        .find(|p| visible(camera, *p))
}

/// The straight-line robot's distance along its path at time `t`, m.
fn nominal_distance(t: f64, tau: f64, length: f64) -> f64 {
    (NOMINAL_SPEED * (t - tau * (1.0 - (-t / tau).exp()))).min(length)
}

/// When the straight-line robot has covered `d` metres (d below the path's length), s.
fn nominal_time(d: f64, tau: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, d / NOMINAL_SPEED + tau + 1.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if nominal_distance(mid, tau, f64::INFINITY) < d {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

fn tau(s: &Scenario) -> f64 {
    s.robot.params.mass_kg / s.controller.damping.max(1e-9)
}

/// One attempt at a case of `family` (None: a draw that broke a geometric condition).
fn draw(rng: &mut ChaCha8Rng, family: Family, base: &Scenario, camera: &PinholeCamera) -> Option<Scenario> {
    let start = point_in_view(rng, camera)?;
    let heading = rng.random_range(-PI..PI);
    let length = rng.random_range(5.0..12.0);
    let target = [start[0] + length * heading.cos(), start[1] + length * heading.sin()];
    if !visible(camera, target) || target[1] > FAR_Y_M {
        return None;
    }
    let mut s = base.clone();
    s.robot.start = start;
    s.target.set_single(target);
    // Where and when the obstacle meets the straight-line robot: a quarter to three
    // quarters along, a little off the line and off time so that hits vary.
    let along = rng.random_range(0.25..0.75) * length;
    let (ux, uy) = (heading.cos(), heading.sin());
    let side = rng.random_range(-0.2..0.2);
    let meet = [start[0] + along * ux - side * uy, start[1] + along * uy + side * ux];
    let mut when = nominal_time(along, tau(&s)) + rng.random_range(-0.5..0.5);
    let motion = match family {
        Family::Control => {
            let shift: f64 = rng.random_range(4.0..10.0);
            when += if rng.random_bool(0.5) { shift } else { -shift.min(when) };
            [Family::ConstantVelocity, Family::Circular, Family::RandomAcceleration][rng.random_range(0..3)]
        }
        f => f,
    };
    let cross =
        rng.random_range((PI / 6.0)..(5.0 * PI / 6.0)) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let direction = heading + cross;
    s.obstacle.motion = match motion {
        Family::Circular => {
            let radius_m = rng.random_range(1.5..3.5);
            let speed = rng.random_range(0.3..0.8);
            let angular_speed = speed / radius_m * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let at = rng.random_range(-PI..PI);
            let center = [meet[0] - radius_m * at.cos(), meet[1] - radius_m * at.sin()];
            let ring = |p: [f64; 2]| ((p[0] - center[0]).hypot(p[1] - center[1]) - radius_m).abs();
            let keep = s.robot.params.radius_m + s.obstacle.radius_m + 1.0;
            if ring(start) < keep || ring(target) < keep {
                return None;
            }
            Motion::Circular { center, radius_m, angular_speed, phase: wrap_angle(at - angular_speed * when) }
        }
        kind => {
            let speed = if kind == Family::ConstantVelocity {
                rng.random_range(0.3..1.0)
            } else {
                rng.random_range(0.3..0.8)
            };
            let velocity = [speed * direction.cos(), speed * direction.sin()];
            let o = [meet[0] - velocity[0] * when, meet[1] - velocity[1] * when];
            if kind == Family::ConstantVelocity {
                Motion::ConstantVelocity { start: o, velocity, bounds: None }
            } else {
                Motion::RandomAcceleration {
                    start: o,
                    velocity,
                    accel_psd: rng.random_range(0.005..0.05),
                    bounds: None,
                }
            }
        }
    };
    Some(s)
}

/// The label's miss distance: the straight-line robot against the obstacle's true motion,
/// cycle by cycle until it has arrived (the plant's own obstacle, random streams and all).
/// Also 0 or less when the obstacle starts within 1 m of the robot, so that no case begins
/// in a collision the controller cannot avoid.
fn straight_miss(s: &Scenario) -> anyhow::Result<f64> {
    straight_line(s).map(|l| l.miss_m)
}

/// What the straight-line robot meets.
#[derive(Debug, Clone, Copy, PartialEq)]
struct StraightLine {
    /// The smallest edge distance, m (see [`straight_miss`]).
    miss_m: f64,
    /// How long the obstacle had been in the camera's image, without a break, when that
    /// closest approach came (since t = 0 if it was in view all along), s.
    seen_s: f64,
}

fn straight_line(s: &Scenario) -> anyhow::Result<StraightLine> {
    let camera = s.camera.model().context("camera")?;
    // The obstacle alone: the straight line has no robot, and the camera's noise is not
    // drawn (only whether the obstacle is in view counts).
    let mut obstacle = Plant::obstacle_of(s);
    let (a, b) = (s.robot.start, s.target.first());
    let length = length(s);
    let (ux, uy) = if length > 0.0 { ((b[0] - a[0]) / length, (b[1] - a[1]) / length) } else { (0.0, 0.0) };
    let radii = s.robot.params.radius_m + s.obstacle.radius_m;
    let tau = tau(s);
    let period = s.period_s();
    let arrival = nominal_time(length, tau) + 1.0;
    let mut line = StraightLine { miss_m: f64::INFINITY, seen_s: 0.0 };
    let mut seen_since = 0.0;
    let mut k = 0u64;
    loop {
        let t = k as f64 * period;
        let d = nominal_distance(t, tau, length);
        let o = obstacle.state();
        if !camera.project(o.x, o.y).is_some_and(|(u, v)| camera.in_image(u, v)) {
            seen_since = t + period;
        }
        let edge = (o.x - a[0] - d * ux).hypot(o.y - a[1] - d * uy) - radii;
        if k == 0 && edge < 1.0 {
            return Ok(StraightLine { miss_m: edge.min(0.0) - f64::EPSILON, seen_s: 0.0 });
        }
        if edge < line.miss_m {
            line = StraightLine { miss_m: edge, seen_s: (t - seen_since).max(0.0) };
        }
        if t > arrival || t > s.timeout_s {
            return Ok(line);
        }
        obstacle.advance();
        k += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_base_scenario_parses() {
        assert_eq!(base_scenario().name, "generated");
    }

    #[test]
    fn families_interleave_four_conflicts_to_one_control() {
        let f: Vec<Family> = (0..100).map(|i| family_of(i, &Family::ALL)).collect();
        assert_eq!(f.iter().filter(|f| **f == Family::Control).count(), 20);
        for kind in [Family::ConstantVelocity, Family::Circular, Family::RandomAcceleration] {
            let n = f.iter().filter(|f| **f == kind).count();
            assert!((26..=27).contains(&n), "{kind:?}: {n}");
        }
        assert!((0..10).all(|i| family_of(i, &[Family::Circular]) == Family::Circular));
        assert!((0..10).all(|i| family_of(i, &[Family::Control]) == Family::Control));
    }

    #[test]
    fn every_case_keeps_its_familys_promise() {
        for index in 0..40 {
            let c = generate(3, index, &Family::ALL, &[0.0, 0.3]).unwrap();
            let s = &c.scenario;
            let camera = s.camera.model().unwrap();
            assert!(visible(&camera, s.robot.start) && visible(&camera, s.target.first()), "{}", s.name);
            assert!((5.0..12.0).contains(&c.label.straight_length_m), "{}", s.name);
            assert!([0.0, 0.3].contains(&c.label.drop_rate));
            let family = c.label.family.unwrap();
            if family.is_conflict() {
                assert!(c.label.straight_miss_m < 0.0, "{}: {}", s.name, c.label.straight_miss_m);
            } else {
                assert!(c.label.straight_miss_m >= CONTROL_MISS_M, "{}", s.name);
            }
            assert_eq!(c.label.motion, motion_name(&s.obstacle.motion));
            if family.is_conflict() {
                assert_eq!(c.label.motion, family.name());
            }
        }
    }

    #[test]
    fn the_nominal_robot_is_inverted_exactly() {
        for d in [0.1, 1.0, 5.0, 11.0] {
            let t = nominal_time(d, 0.5);
            assert!((nominal_distance(t, 0.5, f64::INFINITY) - d).abs() < 1e-9);
        }
    }

    #[test]
    fn a_scenario_file_gets_the_same_measured_label() {
        let s = omnifuzz_launcher::catalog::load_scenario("case-b", None).unwrap();
        let l = label_of(&s).unwrap();
        assert_eq!((l.family, l.motion), (None, "constant-velocity"));
        assert!(l.straight_miss_m < 0.5, "case B is a crossing: {}", l.straight_miss_m);
    }
}
