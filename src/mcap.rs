//! MCAP export of a run, for Foxglove and the other tools robotics people look at runs with.
//!
//! A run directory's logs become one `run.mcap`: the robot's pose and a 3D scene (robot
//! footprint, the obstacle's true disc, the disc where the controller believed it was, the
//! target) as Foxglove's well-known `foxglove.PoseInFrame` and `foxglove.SceneUpdate`, and
//! every cycle's record (`omnifuzz.Cycle`: commands, fuzzy inputs and outputs, modes) and,
//! for a `run`, every tick's timing (`omnifuzz.Tick`). Messages are JSON with a JSON schema
//! (Foxglove reads both), chunked and zstd-compressed. Log time is simulated time, so a
//! realtime run and its lockstep twin line up; the wall-clock tick stamps are kept as the
//! timing channel's publish time. `docs/mcap.md` lists the channels.
//!
//! The export reads the logs rather than tapping the loop, so it costs the real-time
//! processes nothing and works on any run directory written before it existed.
//!
//! ```
//! # let dir = std::env::temp_dir().join(format!("omnifuzz-mcap-doc-{}", std::process::id()));
//! # std::fs::create_dir_all(&dir)?;
//! let s = omnifuzz_launcher::catalog::load_scenario("case-a", None)?;
//! let rows = omnifuzz::sim::run(&s, |_| {})?.rows;
//! omnifuzz_launcher::output::write_trajectory(&rows[..100], &dir.join("trajectory.csv"))?;
//! let written = omnifuzz::mcap::export(&dir, &s, &dir.join("run.mcap"))?;
//! assert_eq!(written.count("/robot/pose"), 100);
//! # std::fs::remove_dir_all(&dir)?;
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

use anyhow::Context;
use mcap::records::MessageHeader;
use omnifuzz_common::record::{CycleRow, TickRecord};
use omnifuzz_common::scenario::{Scenario, TargetConfig};
use serde_json::{Value, json};

/// Topic of the robot's pose (`foxglove.PoseInFrame`).
pub const POSE_TOPIC: &str = "/robot/pose";
/// Topic of the 3D scene (`foxglove.SceneUpdate`).
pub const SCENE_TOPIC: &str = "/scene";
/// Topic of every cycle's record (`omnifuzz.Cycle`).
pub const CYCLE_TOPIC: &str = "/omnifuzz/cycle";
/// Topic of every tick's timing (`omnifuzz.Tick`, `run` only).
pub const TICK_TOPIC: &str = "/omnifuzz/tick";
/// The frame every pose and entity is in: the arena's, x right, y up, metres.
pub const FRAME: &str = "world";

/// What an export wrote: messages per topic, and the file's size.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Written {
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    /// Bytes of the file.
    pub bytes: u64,
}

impl Written {
    /// Messages written on `topic` (0 for a topic not written).
    pub fn count(&self, topic: &str) -> u64 {
        self.messages.get(topic).copied().unwrap_or(0)
    }

    /// "wrote run.mcap (…)" with the file's size and its messages per topic.
    pub fn line(&self, path: &std::path::Path) -> String {
        let topics: Vec<String> = self.messages.iter().map(|(t, n)| format!("{t} {n}")).collect();
        format!("wrote {} ({:.1} MB: {})\n", path.display(), self.bytes as f64 / 1e6, topics.join(", "))
    }
}

/// Writes `out` from the logs in `dir` (`trajectory.csv`, and `timing.csv` if there is one)
/// for a run of `s`.
pub fn export(dir: &Path, s: &Scenario, out: &Path) -> anyhow::Result<Written> {
    anyhow::ensure!(dir.is_dir(), "{}: no such run directory", dir.display());
    // Written aside and renamed into place only when whole: a failed export never leaves
    // (or replaces a good file with) a short MCAP that reads as complete.
    let partial = omnifuzz_launcher::output::aside(out, "partial");
    match export_to(dir, s, out, &partial) {
        Ok(w) => {
            std::fs::rename(&partial, out).with_context(|| format!("cannot write {}", out.display()))?;
            Ok(w)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&partial);
            Err(e)
        }
    }
}

fn export_to(dir: &Path, s: &Scenario, out: &Path, partial: &Path) -> anyhow::Result<Written> {
    let trajectory = dir.join("trajectory.csv");
    anyhow::ensure!(trajectory.is_file(), "{}: no trajectory.csv to export", dir.display());
    // Creating `out` truncates it: never one of the logs it is made from.
    for input in ["trajectory.csv", "timing.csv", "measurements.csv", "scenario.toml", "summary.json"] {
        let p = dir.join(input);
        // (`/dev/stdout` resolves to no path at all: it is no input, and refused below.)
        let same = |a: &Path, b: &Path| {
            std::fs::canonicalize(a).ok().is_some_and(|a| Some(a) == std::fs::canonicalize(b).ok())
        };
        if out.exists() && p.exists() && same(out, &p) {
            anyhow::bail!("--out {} is the run's own {input}: choose another file", out.display());
        }
    }
    // Renamed into place when whole: over a regular file, never over a device or a link.
    omnifuzz_launcher::output::check_file_target(out, "--out")?;
    let file = omnifuzz_launcher::output::create_aside(partial)
        .with_context(|| format!("cannot create {}", out.display()))?;
    let mut w = McapFile::new(BufWriter::new(file), partial)?;
    let pose = w.channel(POSE_TOPIC, "foxglove.PoseInFrame", &pose_schema())?;
    let scene = w.channel(SCENE_TOPIC, "foxglove.SceneUpdate", &scene_schema())?;
    let cycle = w.channel(CYCLE_TOPIC, "omnifuzz.Cycle", &cycle_schema())?;
    let geometry = Geometry {
        robot_radius: s.robot.params.radius_m,
        obstacle_radius: s.obstacle.radius_m,
        route: s.target.clone(),
    };
    // The covariance ellipse needs the full P, which trajectory.csv does not carry: the
    // measurements are replayed through the scenario's EKF alongside the rows (exactly the
    // live filter for sim and lockstep; for a realtime run with an estimator restart, the
    // filter that was never restarted).
    let meas = dir.join("measurements.csv");
    let mut replay = if meas.is_file() { Some(crate::replay::Replayer::open(s, &meas)?) } else { None };
    let mut failed = None;
    omnifuzz_launcher::output::for_each_row(&trajectory, |row| {
        if failed.is_some() {
            return;
        }
        let ellipse = match replay.as_mut().map(|r| r.next_estimate()) {
            Some(Ok(Some((_, e)))) if e.status.is_current() => Some(Ellipse::of(&e)),
            Some(Err(e)) => {
                failed = Some(e);
                return;
            }
            _ => None,
        };
        if !row.t.is_finite() {
            failed = Some(anyhow::anyhow!(
                "{}: cycle {}: t is {}, not a time",
                trajectory.display(),
                row.cycle,
                row.t
            ));
            return;
        }
        let t = log_time(row.t);
        let r = w
            .write(pose, row.cycle, t, t, &pose_message(&row))
            .and_then(|_| w.write(scene, row.cycle, t, t, &geometry.scene(&row, ellipse)))
            .and_then(|_| w.write(cycle, row.cycle, t, t, &cycle_message(&row)));
        if let Err(e) = r {
            failed = Some(e);
        }
    })?;
    if let Some(e) = failed {
        return Err(e);
    }
    anyhow::ensure!(w.count(pose) > 0, "{}: no rows to export", trajectory.display());
    let timing = dir.join("timing.csv");
    if timing.is_file() {
        let tick = w.channel(TICK_TOPIC, "omnifuzz.Tick", &tick_schema())?;
        let period = s.period_s();
        let mut failed = None;
        omnifuzz_launcher::output::for_each_tick(&timing, |k| {
            if failed.is_none()
                && let Err(e) =
                    w.write(tick, k.cycle, log_time(k.cycle as f64 * period), k.tick_ns, &tick_message(&k))
            {
                failed = Some(e);
            }
        })?;
        if let Some(e) = failed {
            return Err(e);
        }
    }
    w.finish()
}

/// Simulated seconds as MCAP's nanosecond log time (negative or NaN times, which no log
/// holds, become 0).
pub(crate) fn log_time(t_s: f64) -> u64 {
    (t_s * 1e9).round().max(0.0) as u64
}

/// The writer with the bookkeeping an export reports.
struct McapFile<'a> {
    writer: mcap::Writer<BufWriter<std::fs::File>>,
    path: &'a Path,
    topics: BTreeMap<u16, (String, u64)>,
    buf: Vec<u8>,
}

impl<'a> McapFile<'a> {
    fn new(file: BufWriter<std::fs::File>, path: &'a Path) -> anyhow::Result<McapFile<'a>> {
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .create(file)
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(McapFile { writer, path, topics: BTreeMap::new(), buf: Vec::with_capacity(2048) })
    }

    fn channel(&mut self, topic: &str, schema_name: &str, schema: &Value) -> anyhow::Result<u16> {
        let ctx = || format!("cannot write {}", self.path.display());
        let schema_id = self
            .writer
            .add_schema(schema_name, "jsonschema", serde_json::to_string(schema)?.as_bytes())
            .with_context(ctx)?;
        let id = self.writer.add_channel(schema_id, topic, "json", &BTreeMap::new()).with_context(ctx)?;
        self.topics.insert(id, (topic.to_string(), 0));
        Ok(id)
    }

    fn write(
        &mut self,
        channel: u16,
        cycle: u64,
        log_ns: u64,
        publish_ns: u64,
        msg: &Value,
    ) -> anyhow::Result<()> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg)?;
        let header = MessageHeader {
            channel_id: channel,
            // Sequence numbers are u32 in MCAP; a day at 10 kHz is 864 M cycles.
            sequence: cycle as u32,
            log_time: log_ns,
            publish_time: publish_ns,
        };
        self.writer
            .write_to_known_channel(&header, &self.buf)
            .with_context(|| format!("cannot write {}", self.path.display()))?;
        if let Some((_, n)) = self.topics.get_mut(&channel) {
            *n += 1;
        }
        Ok(())
    }

    fn count(&self, channel: u16) -> u64 {
        self.topics.get(&channel).map_or(0, |t| t.1)
    }

    fn finish(mut self) -> anyhow::Result<Written> {
        self.writer.finish().with_context(|| format!("cannot write {}", self.path.display()))?;
        drop(self.writer);
        let bytes = std::fs::metadata(self.path).map(|m| m.len()).unwrap_or(0);
        Ok(Written { messages: self.topics.into_values().collect(), bytes })
    }
}

/// `{sec, nsec}` of a simulated time, as Foxglove's `Time`.
fn stamp(t_s: f64) -> Value {
    let ns = log_time(t_s);
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

/// A yaw as a unit quaternion about z.
fn yaw(theta: f64) -> Value {
    json!({ "x": 0.0, "y": 0.0, "z": (theta / 2.0).sin(), "w": (theta / 2.0).cos() })
}

/// JSON has no NaN: an absent value (a missed cycle's command fields) is null.
pub(crate) fn num(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

fn pose_message(row: &CycleRow) -> Value {
    pose_in_frame(row.t, row.robot.x, row.robot.y, row.robot.theta)
}

/// A `foxglove.PoseInFrame` of a planar pose at simulated time `t_s` (also what `view`
/// serves live).
pub(crate) fn pose_in_frame(t_s: f64, x: f64, y: f64, theta: f64) -> Value {
    json!({
        "timestamp": stamp(t_s),
        "frame_id": FRAME,
        "pose": { "position": { "x": x, "y": y, "z": 0.0 }, "orientation": yaw(theta) },
    })
}

/// The filter's 2σ position ellipse: centre, semi-axes, orientation of the major one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    /// Centre (the filter's estimate), m.
    pub centre: [f64; 2],
    /// 2σ along the major and minor axes, m.
    pub semi_axes: [f64; 2],
    /// Angle of the major axis from x, rad.
    pub angle: f64,
}

impl Ellipse {
    /// The 2σ ellipse of an estimate's position block (P in state order x, ẋ, y, ẏ).
    pub fn of(e: &omnifuzz_estimator::TrackEstimate) -> Ellipse {
        let p = &e.covariance;
        Ellipse::of_covariance([e.state[0], e.state[2]], p[(0, 0)], p[(0, 2)], p[(2, 2)])
    }

    /// The 2σ ellipse of the covariance [[a, b], [b, c]] about `centre`.
    ///
    /// ```
    /// use omnifuzz::mcap::Ellipse;
    /// let e = Ellipse::of_covariance([1.0, 2.0], 4e-4, 0.0, 1e-4);
    /// assert!((e.semi_axes[0] - 0.04).abs() < 1e-12 && (e.semi_axes[1] - 0.02).abs() < 1e-12 && e.angle == 0.0);
    /// let tilted = Ellipse::of_covariance([0.0, 0.0], 2e-4, 1e-4, 2e-4);
    /// assert!((tilted.angle - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
    /// ```
    pub fn of_covariance(centre: [f64; 2], a: f64, b: f64, c: f64) -> Ellipse {
        // Eigen-decomposition of a symmetric 2×2 in closed form.
        let mean = 0.5 * (a + c);
        let d = (0.25 * (a - c).powi(2) + b * b).sqrt();
        let (l1, l2) = (mean + d, (mean - d).max(0.0));
        Ellipse { centre, semi_axes: [2.0 * l1.sqrt(), 2.0 * l2.sqrt()], angle: 0.5 * (2.0 * b).atan2(a - c) }
    }
}

/// What the scene draws besides the rows.
struct Geometry {
    robot_radius: f64,
    obstacle_radius: f64,
    route: TargetConfig,
}

impl Geometry {
    fn disc(&self, x: f64, y: f64, radius: f64, height: f64, rgba: [f64; 4], theta: f64) -> Value {
        json!({
            "pose": { "position": { "x": x, "y": y, "z": height / 2.0 }, "orientation": yaw(theta) },
            "size": { "x": 2.0 * radius, "y": 2.0 * radius, "z": height },
            "bottom_scale": 1.0,
            "top_scale": 1.0,
            "color": { "r": rgba[0], "g": rgba[1], "b": rgba[2], "a": rgba[3] },
        })
    }

    fn entity(&self, t: f64, id: &str, cylinders: Vec<Value>, arrows: Vec<Value>) -> Value {
        json!({
            "timestamp": stamp(t),
            "frame_id": FRAME,
            "id": id,
            "lifetime": { "sec": 0, "nsec": 0 },
            "frame_locked": false,
            "metadata": [],
            "arrows": arrows,
            "cubes": [],
            "spheres": [],
            "cylinders": cylinders,
            "lines": [],
            "triangles": [],
            "texts": [],
            "models": [],
        })
    }

    /// The scene at a row: the robot's footprint with a heading arrow, the obstacle's
    /// true disc, the disc where the controller's estimate put it (none on a missed
    /// cycle), the target.
    fn scene(&self, row: &CycleRow, ellipse: Option<Ellipse>) -> Value {
        let r = &row.robot;
        let heading = json!({
            "pose": { "position": { "x": r.x, "y": r.y, "z": 0.12 }, "orientation": yaw(r.theta) },
            "shaft_length": self.robot_radius,
            "shaft_diameter": 0.03,
            "head_length": 0.08,
            "head_diameter": 0.08,
            "color": { "r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0 },
        });
        let mut entities = vec![
            self.entity(
                row.t,
                "robot",
                vec![self.disc(r.x, r.y, self.robot_radius, 0.1, [0.12, 0.47, 0.71, 0.9], r.theta)],
                vec![heading],
            ),
            self.entity(
                row.t,
                "obstacle",
                vec![self.disc(
                    row.obstacle[0],
                    row.obstacle[1],
                    self.obstacle_radius,
                    0.2,
                    [0.84, 0.15, 0.16, 0.9],
                    0.0,
                )],
                vec![],
            ),
            self.entity(
                row.t,
                "target",
                // The waypoint the row's leg steers to.
                {
                    let w = self.route.waypoint(row.leg);
                    vec![self.disc(w[0], w[1], 0.05, 0.02, [0.17, 0.63, 0.17, 1.0], 0.0)]
                },
                vec![],
            ),
        ];
        let e = &row.estimate;
        let estimate = if e.x.is_finite() && e.y.is_finite() {
            vec![self.disc(e.x, e.y, self.obstacle_radius, 0.05, [1.0, 0.5, 0.05, 0.4], 0.0)]
        } else {
            vec![]
        };
        entities.push(self.entity(row.t, "estimate", estimate, vec![]));
        let covariance = ellipse
            .map(|el| {
                let mut d = self.disc(el.centre[0], el.centre[1], 1.0, 0.01, [1.0, 0.5, 0.05, 0.6], el.angle);
                d["size"] = json!({ "x": 2.0 * el.semi_axes[0], "y": 2.0 * el.semi_axes[1], "z": 0.01 });
                vec![d]
            })
            .unwrap_or_default();
        entities.push(self.entity(row.t, "estimate_2sigma", covariance, vec![]));
        json!({ "deletions": [], "entities": entities })
    }
}

fn cycle_message(row: &CycleRow) -> Value {
    let r = &row.robot;
    let e = &row.estimate;
    json!({
        "cycle": row.cycle,
        "t": row.t,
        "robot": { "x": r.x, "y": r.y, "theta": r.theta, "vx": r.vx, "vy": r.vy, "omega": r.omega },
        "obstacle": { "x": row.obstacle[0], "y": row.obstacle[1] },
        "estimate": { "x": num(e.x), "y": num(e.y), "vx": num(e.vx), "vy": num(e.vy), "trace_p": num(row.trace_p), "status": row.est_status.name(), "nis": num(row.nis), "fused": row.fused },
        "fuzzy": { "r2": num(row.fuzzy[0]), "theta1": num(row.fuzzy[1]), "theta2": num(row.fuzzy[2]), "r12": num(row.fuzzy[3]), "force": num(row.force), "alpha": num(row.alpha) },
        "ustar": [num(row.desired_accel[0]), num(row.desired_accel[1]), num(row.desired_accel[2])],
        "torques": [row.applied[0], row.applied[1], row.applied[2]],
        "clearance": row.clearance,
        "saturated": row.saturated,
        "missed": row.missed,
        "skipped": row.skipped,
        "plant_mode": row.plant_mode.name(),
        "controller_mode": row.controller_mode.name(),
    })
}

fn tick_message(k: &TickRecord) -> Value {
    let hop = |i: usize| k.hops_ns.map_or(Value::Null, |h| json!(h[i]));
    json!({
        "cycle": k.cycle,
        "tick_ns": k.tick_ns,
        "tick_late_ns": k.late_ns,
        "estimator_hop_ns": hop(0),
        "controller_hop_ns": hop(1),
        "return_hop_ns": hop(2),
        "loop_ns": hop(3),
    })
}

// The schemas say what the messages hold; Foxglove recognises its own by name.

fn object(properties: Value) -> Value {
    json!({ "type": "object", "properties": properties })
}

fn time_schema() -> Value {
    object(json!({ "sec": { "type": "integer" }, "nsec": { "type": "integer" } }))
}

fn vector3_schema() -> Value {
    object(json!({ "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" } }))
}

fn pose_schema_inner() -> Value {
    object(json!({
        "position": vector3_schema(),
        "orientation": object(json!({ "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" }, "w": { "type": "number" } })),
    }))
}

fn color_schema() -> Value {
    object(
        json!({ "r": { "type": "number" }, "g": { "type": "number" }, "b": { "type": "number" }, "a": { "type": "number" } }),
    )
}

fn pose_schema() -> Value {
    let mut s = object(
        json!({ "timestamp": time_schema(), "frame_id": { "type": "string" }, "pose": pose_schema_inner() }),
    );
    s["title"] = json!("foxglove.PoseInFrame");
    s
}

fn scene_schema() -> Value {
    let cylinder = object(json!({
        "pose": pose_schema_inner(),
        "size": vector3_schema(),
        "bottom_scale": { "type": "number" },
        "top_scale": { "type": "number" },
        "color": color_schema(),
    }));
    let arrow = object(json!({
        "pose": pose_schema_inner(),
        "shaft_length": { "type": "number" },
        "shaft_diameter": { "type": "number" },
        "head_length": { "type": "number" },
        "head_diameter": { "type": "number" },
        "color": color_schema(),
    }));
    let list = |items: Value| json!({ "type": "array", "items": items });
    let any = json!({ "type": "array", "items": { "type": "object" } });
    let entity = object(json!({
        "timestamp": time_schema(),
        "frame_id": { "type": "string" },
        "id": { "type": "string" },
        "lifetime": time_schema(),
        "frame_locked": { "type": "boolean" },
        "metadata": any,
        "arrows": list(arrow),
        "cubes": any,
        "spheres": any,
        "cylinders": list(cylinder),
        "lines": any,
        "triangles": any,
        "texts": any,
        "models": any,
    }));
    let mut s = object(json!({ "deletions": any, "entities": list(entity) }));
    s["title"] = json!("foxglove.SceneUpdate");
    s
}

fn cycle_schema() -> Value {
    let n = json!({ "type": ["number", "null"] });
    let mut s = object(json!({
        "cycle": { "type": "integer" },
        "t": { "type": "number", "description": "simulated time, s" },
        "robot": object(json!({ "x": n, "y": n, "theta": n, "vx": n, "vy": n, "omega": n })),
        "obstacle": object(json!({ "x": n, "y": n })),
        "estimate": object(json!({ "x": n, "y": n, "vx": n, "vy": n, "trace_p": n, "status": { "type": "string" }, "nis": n, "fused": { "type": "boolean" } })),
        "fuzzy": object(json!({ "r2": n, "theta1": n, "theta2": n, "r12": n, "force": n, "alpha": n })),
        "ustar": { "type": "array", "items": n, "description": "commanded acceleration (ẍ*, ÿ*, θ̈*) before the actuator limit" },
        "torques": { "type": "array", "items": n, "description": "torques applied over this cycle's step, N·m" },
        "clearance": n,
        "saturated": { "type": "boolean" },
        "missed": { "type": "boolean" },
        "skipped": { "type": "boolean" },
        "plant_mode": { "type": "string" },
        "controller_mode": { "type": "string" },
    }));
    s["title"] = json!("omnifuzz.Cycle");
    s["description"] = json!("one row of trajectory.csv (docs/logs.md)");
    s
}

fn tick_schema() -> Value {
    let n = json!({ "type": ["integer", "null"] });
    let mut s = object(json!({
        "cycle": { "type": "integer" },
        "tick_ns": { "type": "integer", "description": "CLOCK_MONOTONIC at the tick" },
        "tick_late_ns": n,
        "estimator_hop_ns": n,
        "controller_hop_ns": n,
        "return_hop_ns": n,
        "loop_ns": n,
    }));
    s["title"] = json!("omnifuzz.Tick");
    s["description"] = json!("one row of timing.csv (docs/logs.md)");
    s
}
