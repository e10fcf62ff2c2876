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
//! **What a family guarantees.** A crossing family's straight line collides
//! (`straight_miss_m < 0`), and the obstacle has been in the camera's view for
//! [`MIN_SEEN_S`] when it would — but a late-seen crosser's, in view for only
//! [`LATE_SEEN_S`]; an escort or a parked obstacle is the situation itself, whatever the
//! straight line does; a control's straight line misses by at least [`CONTROL_MISS_M`].
//! Start and target lie in the camera's image (with a margin) no more than 18 m out, 5–12 m
//! apart (a long trip: 15–25 m); the obstacle starts at least 1 m from the robot (edge to
//! edge) and a circling one never passes within 1 m of the start or the target, so no case
//! is lost before it begins. A parked obstacle may leave no room for the robot at the
//! target: such a case is labelled infeasible ([`feasible`]), and a sweep reports it apart
//! (the robot should not touch the obstacle, and cannot reach). Each case draws one camera
//! drop rate from the sweep's list. The three first families and the controls draw exactly
//! as they did before the others were added, so `--families` with those alone repeats an
//! earlier sweep.
//!
//! ```
//! use omnifuzz::sweep::families::{Family, generate};
//! let a = generate(1, 7, &Family::ALL, &[0.0, 0.2])?;
//! let b = generate(1, 7, &Family::ALL, &[0.0, 0.2])?;
//! assert_eq!(a.scenario, b.scenario, "a case is a function of (seed, index)");
//! match a.label.family {
//!     Some(Family::Control) => assert!(a.label.straight_miss_m >= 1.0),
//!     Some(Family::Escort | Family::ParkedNearTarget) => {}
//!     _ => assert!(a.label.straight_miss_m < 0.0),
//! }
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::f64::consts::PI;

use anyhow::{Context, bail};
use omnifuzz_common::bearing::wrap_angle;
use omnifuzz_common::camera::{Bursts, PinholeCamera};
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

/// A late-seen crosser enters the camera's image this long before it would meet the
/// straight-line robot, s (shortest, longest): less than the EKF needs for a velocity.
pub const LATE_SEEN_S: (f64, f64) = (0.75, 2.0);

/// How far a parked obstacle's centre is from the target, m (nearest, farthest): where the
/// "turn away" and "go to the target" rules meet.
pub const PARKED_FROM_TARGET_M: (f64, f64) = (0.3, 1.5);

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
    /// An obstacle standing still, its centre 0.3–1.5 m from the target
    /// ([`PARKED_FROM_TARGET_M`]); where the robot's body cannot be within the target's
    /// tolerance without touching it, the case is labelled infeasible.
    ParkedNearTarget,
    /// A constant-velocity crosser (0.3–1.6 m/s) that enters the camera's image only
    /// 0.75–2 s before the meeting ([`LATE_SEEN_S`]): the track is young, its velocity
    /// barely known.
    LateSeen,
    /// A constant-velocity crosser faster than the robot, 1.0–1.6 m/s.
    FastCrosser,
    /// An obstacle running beside the robot's path at about its cruise speed
    /// (0.55–0.85 m/s, within 12° of the path), 1–2 m to one side, starting 0.5–2 m
    /// behind it: no crossing, a companion the straight line may or may not touch.
    Escort,
    /// A faster obstacle (1.0–1.5 m/s) from behind, within 15° of the path, timed to run
    /// the straight-line robot down.
    FromBehind,
    /// A constant-velocity crosser with the camera blind in bursts of 0.2–1 s, one every
    /// 2–5 s of seeing on average (`camera.bursts`), besides the drop rate.
    BurstDrops,
    /// A constant-velocity crosser on a trip of 15–25 m (the others: 5–12 m), timeout 90 s.
    LongTrip,
    /// Any of the three motions, timed 4–10 s away from the robot: a straight line misses.
    Control,
}

impl Family {
    /// Every family, in the order the sweep interleaves them.
    pub const ALL: [Family; 11] = [
        Family::ConstantVelocity,
        Family::Circular,
        Family::RandomAcceleration,
        Family::ParkedNearTarget,
        Family::LateSeen,
        Family::FastCrosser,
        Family::Escort,
        Family::FromBehind,
        Family::BurstDrops,
        Family::LongTrip,
        Family::Control,
    ];

    /// The families of the first sweeps (docs/navigation.md's first tables; `--families` names them).
    pub const FIRST: [Family; 4] =
        [Family::ConstantVelocity, Family::Circular, Family::RandomAcceleration, Family::Control];

    /// Its name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Family::ConstantVelocity => "constant-velocity",
            Family::Circular => "circular",
            Family::RandomAcceleration => "random-acceleration",
            Family::ParkedNearTarget => "parked-near-target",
            Family::LateSeen => "late-seen",
            Family::FastCrosser => "fast-crosser",
            Family::Escort => "escort",
            Family::FromBehind => "from-behind",
            Family::BurstDrops => "burst-drops",
            Family::LongTrip => "long-trip",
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
    /// Whether any robot can reach the target: false when the obstacle, parked, leaves no
    /// place within the target's tolerance for the robot's body ([`feasible`]).
    pub feasible: bool,
    /// The most edge clearance a robot at the target (within its tolerance) can keep
    /// from a parked obstacle, m ([`target_room_m`]; infinite when the obstacle moves).
    pub target_room_m: f64,
}

/// A target that leaves a robot less room than this beside a parked obstacle is *tight*,
/// m: reachable only by coming closer than the 5th-percentile clearance a controller is
/// asked to keep (0.25 m), so a sweep reports those apart, as it does the unreachable.
pub const TIGHT_ROOM_M: f64 = 0.25;

/// A generated scenario and its label.
#[derive(Debug, Clone)]
pub struct Case {
    /// Its index in the sweep: the scenario files first, then the generated cases (as
    /// [`generate`] makes it, the generated case's own index; the sweep shifts it past the
    /// files).
    pub index: usize,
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
        if !keeps_promise(family, &line) {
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
            feasible: feasible(&scenario),
            target_room_m: target_room_m(&scenario),
        };
        return Ok(Case { index, scenario, label });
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
        feasible: feasible(s),
        target_room_m: target_room_m(s),
    })
}

/// Where an obstacle stands, if its motion never moves it — however a scenario file
/// writes that: no velocity, random acceleration of no velocity and no spectral density,
/// or a circle at no angular speed.
fn standing(m: &Motion) -> Option<[f64; 2]> {
    match *m {
        Motion::ConstantVelocity { start, velocity: [0.0, 0.0], .. } => Some(start),
        Motion::RandomAcceleration { start, velocity: [0.0, 0.0], accel_psd: 0.0, .. } => Some(start),
        Motion::Circular { center, radius_m, angular_speed: 0.0, phase } => {
            Some([center[0] + radius_m * phase.cos(), center[1] + radius_m * phase.sin()])
        }
        _ => None,
    }
}

/// Whether a case drawn for `family` is what the family promises (module docs).
fn keeps_promise(family: Family, line: &StraightLine) -> bool {
    let (miss, seen) = (line.miss_m, line.seen_s);
    if line.start_edge_m < 1.0 {
        return false;
    }
    match family {
        Family::Control => miss >= CONTROL_MISS_M,
        Family::LateSeen => miss < 0.0 && (LATE_SEEN_S.0..LATE_SEEN_S.1).contains(&seen),
        // A companion or a parked obstacle is the situation itself, hit or not.
        Family::Escort | Family::ParkedNearTarget => true,
        _ => miss < 0.0 && seen >= MIN_SEEN_S,
    }
}

/// Whether the robot's body fits within the target's tolerance beside an obstacle that
/// stands still (a moving one leaves the target free at some time: always feasible).
/// The nearest free place to the target is on the line from the obstacle's centre
/// through the target, `radii` from the centre: it is within the tolerance when the
/// target is no deeper than that inside the obstacle's reach.
pub fn feasible(s: &Scenario) -> bool {
    target_room_m(s) >= 0.0
}

/// The most edge clearance a robot standing within the target's tolerance can keep from
/// an obstacle that stands still, m — over a route, the least of its waypoints'; infinite
/// when the obstacle moves. Below 0 the robot's body does not fit ([`feasible`]).
pub fn target_room_m(s: &Scenario) -> f64 {
    let Some(o) = standing(&s.obstacle.motion) else { return f64::INFINITY };
    let radii = s.robot.params.radius_m + s.obstacle.radius_m;
    s.target
        .waypoints()
        .iter()
        .map(|t| (t[0] - o[0]).hypot(t[1] - o[1]) + s.target.tolerance_m - radii)
        .fold(f64::INFINITY, f64::min)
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
    let length =
        if family == Family::LongTrip { rng.random_range(15.0..25.0) } else { rng.random_range(5.0..12.0) };
    let target = [start[0] + length * heading.cos(), start[1] + length * heading.sin()];
    if !visible(camera, target) || target[1] > FAR_Y_M {
        return None;
    }
    let mut s = base.clone();
    s.robot.start = start;
    s.target.set_single(target);
    if family == Family::LongTrip {
        s.timeout_s = 90.0;
    }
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
        Family::ConstantVelocity | Family::RandomAcceleration => {
            let kind = motion;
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
        _ => {
            let path = Path { start, target, heading, meet, when, direction };
            situation(rng, motion, &path, &mut s, camera)?
        }
    };
    Some(s)
}

/// The straight path a case is drawn on, and where and when its obstacle is timed to
/// meet the straight-line robot.
struct Path {
    start: [f64; 2],
    target: [f64; 2],
    /// Direction from start to target, rad.
    heading: f64,
    /// Where the meeting is, m.
    meet: [f64; 2],
    /// When, s.
    when: f64,
    /// A crossing direction, 30–150° off the path, rad.
    direction: f64,
}

/// Constant velocity `speed` along `direction`, through `p.meet` at `p.when`.
fn timed(p: &Path, direction: f64, speed: f64) -> Motion {
    let velocity = [speed * direction.cos(), speed * direction.sin()];
    let start = [p.meet[0] - velocity[0] * p.when, p.meet[1] - velocity[1] * p.when];
    Motion::ConstantVelocity { start, velocity, bounds: None }
}

/// The obstacle of one of the situation families (all but the first three and the
/// controls); may set the camera's bursts. None: a draw that cannot be that situation.
fn situation(
    rng: &mut ChaCha8Rng,
    family: Family,
    p: &Path,
    s: &mut Scenario,
    camera: &PinholeCamera,
) -> Option<Motion> {
    let degrees = |d: f64| d * PI / 180.0;
    Some(match family {
        Family::ParkedNearTarget => {
            let d = rng.random_range(PARKED_FROM_TARGET_M.0..PARKED_FROM_TARGET_M.1);
            let at = rng.random_range(-PI..PI);
            let start = [p.target[0] + d * at.cos(), p.target[1] + d * at.sin()];
            Motion::ConstantVelocity { start, velocity: [0.0, 0.0], bounds: None }
        }
        Family::LateSeen => {
            // How far back along its line the crosser is out of the image, then the speed
            // that brings it from there to the meeting in the time drawn.
            // Of crossing directions 10° apart (30–150° off the path, either side), one
            // whose crosser would come from outside the image at a speed of 0.3–1.6 m/s.
            let seen = rng.random_range(LATE_SEEN_S.0..LATE_SEEN_S.1);
            let out_of_image = |direction: f64| {
                let (dx, dy) = (direction.cos(), direction.sin());
                (1..800).map(|k| k as f64 * 0.05).find(|&d| {
                    !camera
                        .project(p.meet[0] - d * dx, p.meet[1] - d * dy)
                        .is_some_and(|(u, v)| camera.in_image(u, v))
                })
            };
            let candidates: Vec<(f64, f64)> = (0..13)
                .flat_map(|k| [1.0, -1.0].map(|side| p.heading + side * degrees(30.0 + 10.0 * k as f64)))
                .filter_map(|direction| Some((direction, out_of_image(direction)? / seen)))
                .filter(|(_, speed)| (0.3..=1.6).contains(speed))
                .collect();
            if candidates.is_empty() {
                return None;
            }
            let (direction, speed) = candidates[rng.random_range(0..candidates.len())];
            timed(p, direction, speed)
        }
        Family::FastCrosser => timed(p, p.direction, rng.random_range(1.0..1.6)),
        Family::Escort => {
            let direction = p.heading + rng.random_range(-degrees(12.0)..degrees(12.0));
            let speed = rng.random_range(0.55..0.85);
            let aside = rng.random_range(1.0..2.0) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let behind = rng.random_range(0.5..2.0);
            let (ux, uy) = (p.heading.cos(), p.heading.sin());
            let start = [p.start[0] - behind * ux - aside * uy, p.start[1] - behind * uy + aside * ux];
            let velocity = [speed * direction.cos(), speed * direction.sin()];
            Motion::ConstantVelocity { start, velocity, bounds: None }
        }
        Family::FromBehind => {
            let direction = p.heading + rng.random_range(-degrees(15.0)..degrees(15.0));
            timed(p, direction, rng.random_range(1.0..1.5))
        }
        Family::BurstDrops => {
            s.camera.bursts = Some(Bursts { every_s: rng.random_range(2.0..5.0), length_s: [0.2, 1.0] });
            timed(p, p.direction, rng.random_range(0.3..1.0))
        }
        Family::LongTrip => timed(p, p.direction, rng.random_range(0.3..1.0)),
        Family::ConstantVelocity | Family::Circular | Family::RandomAcceleration | Family::Control => {
            return None;
        }
    })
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
    /// The edge distance between the robot and the obstacle at t = 0, m.
    start_edge_m: f64,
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
    let mut line = StraightLine { miss_m: f64::INFINITY, seen_s: 0.0, start_edge_m: f64::INFINITY };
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
            return Ok(StraightLine {
                miss_m: edge.min(0.0) - f64::EPSILON,
                seen_s: 0.0,
                start_edge_m: edge,
            });
        }
        if k == 0 {
            line.start_edge_m = edge;
        }
        if edge < line.miss_m {
            line = StraightLine { miss_m: edge, seen_s: (t - seen_since).max(0.0), ..line };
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
        let f: Vec<Family> = (0..100).map(|i| family_of(i, &Family::FIRST)).collect();
        assert_eq!(f.iter().filter(|f| **f == Family::Control).count(), 20);
        for kind in [Family::ConstantVelocity, Family::Circular, Family::RandomAcceleration] {
            let n = f.iter().filter(|f| **f == kind).count();
            assert!((26..=27).contains(&n), "{kind:?}: {n}");
        }
        let all: Vec<Family> = (0..1000).map(|i| family_of(i, &Family::ALL)).collect();
        assert_eq!(all.iter().filter(|f| **f == Family::Control).count(), 200);
        for kind in Family::ALL.into_iter().filter(|f| f.is_conflict()) {
            assert_eq!(all.iter().filter(|f| **f == kind).count(), 80, "{kind:?}");
        }
        assert!((0..10).all(|i| family_of(i, &[Family::Circular]) == Family::Circular));
        assert!((0..10).all(|i| family_of(i, &[Family::Control]) == Family::Control));
    }

    #[test]
    fn every_case_keeps_its_familys_promise() {
        let mut infeasible = 0;
        for index in 0..220 {
            let c = generate(3, index, &Family::ALL, &[0.0, 0.3]).unwrap();
            let s = &c.scenario;
            let family = c.label.family.unwrap();
            let camera = s.camera.model().unwrap();
            assert!(visible(&camera, s.robot.start) && visible(&camera, s.target.first()), "{}", s.name);
            let trip = if family == Family::LongTrip { 15.0..25.0 } else { 5.0..12.0 };
            assert!(trip.contains(&c.label.straight_length_m), "{}", s.name);
            assert!([0.0, 0.3].contains(&c.label.drop_rate));
            let line = straight_line(s).unwrap();
            assert!(line.start_edge_m >= 1.0, "{}: starts {} m away", s.name, line.start_edge_m);
            assert_eq!(c.label.feasible, feasible(s));
            let miss = c.label.straight_miss_m;
            let (o, v) = match s.obstacle.motion {
                Motion::ConstantVelocity { start, velocity, .. } => (start, velocity),
                _ => ([f64::NAN; 2], [f64::NAN; 2]),
            };
            let speed = v[0].hypot(v[1]);
            match family {
                Family::Control => assert!(miss >= CONTROL_MISS_M, "{}", s.name),
                Family::ParkedNearTarget => {
                    let t = s.target.first();
                    let d = (t[0] - o[0]).hypot(t[1] - o[1]);
                    assert!(speed == 0.0 && (0.3..1.5).contains(&d), "{}: {d}", s.name);
                    infeasible += usize::from(!c.label.feasible);
                    assert_eq!(c.label.feasible, d + s.target.tolerance_m >= 0.55, "{}: {d}", s.name);
                    assert!((c.label.target_room_m - (d + 0.05 - 0.55)).abs() < 1e-12);
                }
                Family::Escort => {
                    let heading = (t_of(s)[1] - s.robot.start[1]).atan2(t_of(s)[0] - s.robot.start[0]);
                    let off = wrap_angle(v[1].atan2(v[0]) - heading).abs();
                    assert!((0.55..0.85).contains(&speed) && off < 12f64.to_radians(), "{}", s.name);
                }
                _ => {
                    assert!(miss < 0.0, "{}: {miss}", s.name);
                    let seen = if family == Family::LateSeen {
                        LATE_SEEN_S.0..LATE_SEEN_S.1
                    } else {
                        MIN_SEEN_S..1e9
                    };
                    assert!(seen.contains(&line.seen_s), "{}: seen {} s", s.name, line.seen_s);
                }
            }
            match family {
                Family::FastCrosser => assert!((1.0..1.6).contains(&speed), "{}", s.name),
                Family::FromBehind => assert!((1.0..1.5).contains(&speed), "{}", s.name),
                Family::BurstDrops => assert!(s.camera.bursts.is_some()),
                _ => assert!(s.camera.bursts.is_none()),
            }
            assert_eq!(c.label.motion, motion_name(&s.obstacle.motion));
            if Family::FIRST.contains(&family) && family.is_conflict() {
                assert_eq!(c.label.motion, family.name());
            }
        }
        assert!(infeasible > 0, "some parked obstacles leave no room at the target");
    }

    fn t_of(s: &Scenario) -> [f64; 2] {
        s.target.first()
    }

    #[test]
    fn the_first_families_draw_what_they_drew_before_the_others_came() {
        // Labels of seed 1's first ten cases as `sweep --count 10 --seed 1` wrote them
        // (sweep.csv, f7b9c3c) before the situation families were added.
        let before = [
            (-0.547199, 6.535272),
            (-0.447737, 6.739960),
            (-0.209916, 9.439688),
            (-0.187838, 7.743183),
            (1.925791, 10.679515),
            (-0.475344, 8.757965),
            (-0.109433, 9.216848),
            (-0.255176, 8.106303),
            (-0.452980, 11.658604),
            (2.123224, 11.948395),
        ];
        for (i, (miss, length)) in before.into_iter().enumerate() {
            let c = generate(1, i, &Family::FIRST, &[0.0, 0.2, 0.5]).unwrap();
            let l = &c.label;
            assert!(
                (l.straight_miss_m - miss).abs() < 1e-6 && (l.straight_length_m - length).abs() < 1e-6,
                "{i}"
            );
            assert!(l.feasible);
        }
    }

    #[test]
    fn an_obstacle_standing_by_the_target_leaves_no_room_however_it_is_written() {
        let at = |motion: &str| {
            let text = format!(
                "name = 'p'\nseed = 1\n[robot]\nstart = [1.0, 1.0]\n[target]\nposition = [5.0, 5.0]\n[obstacle.motion]\n{motion}\n"
            );
            target_room_m(&Scenario::from_toml_str(&text, "p.toml").unwrap())
        };
        // 0.2 m from the target: 0.2 + 0.05 − 0.55 of room.
        let room = 0.2 + 0.05 - 0.55;
        for still in [
            "kind = 'constant-velocity'\nstart = [5.2, 5.0]\nvelocity = [0.0, 0.0]",
            "kind = 'random-acceleration'\nstart = [5.2, 5.0]\nvelocity = [0.0, 0.0]\naccel_psd = 0.0",
            "kind = 'circular'\ncenter = [4.9, 5.0]\nradius_m = 0.3\nangular_speed = 0.0\nphase = 0.0",
        ] {
            assert!((at(still) - room).abs() < 1e-12, "{still}: {}", at(still));
        }
        for moving in [
            "kind = 'constant-velocity'\nstart = [5.2, 5.0]\nvelocity = [1e-3, 0.0]",
            "kind = 'random-acceleration'\nstart = [5.2, 5.0]\nvelocity = [0.0, 0.0]\naccel_psd = 0.01",
            "kind = 'circular'\ncenter = [4.9, 5.0]\nradius_m = 0.3\nangular_speed = 0.1",
        ] {
            assert_eq!(at(moving), f64::INFINITY, "{moving}");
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
