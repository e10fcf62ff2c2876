//! MCAP export of a run, for Foxglove and the other tools robotics people look at runs with.
//!
//! A run directory's logs become one `run.mcap` with the channels of [`crate::foxglove`]:
//! the robot's pose and a 3D scene (robot footprint, the obstacle's true disc, the disc
//! where the controller believed it was, its 2σ ellipse, the target) as Foxglove's
//! `foxglove.PoseInFrame` and `foxglove.SceneUpdate`, every cycle's record
//! (`omnifuzz.Cycle`) and, for a `run`, every tick's timing (`omnifuzz.Tick`). Messages are
//! JSON with a JSON schema, chunked and zstd-compressed, in log-time order across channels.
//! Log time is wall-clock: the run's start ([`run_start`]) plus the cycle's simulated time,
//! so a realtime run and its lockstep twin line up cycle for cycle from their starts; the
//! wall-clock tick stamps are kept as the timing channel's publish time. The run's
//! `scenario.toml`, `rig.toml` and `summary.json` travel inside as attachments, and a
//! metadata record `omnifuzz` says what the run was. `docs/mcap.md` lists the channels.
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
use omnifuzz_common::scenario::Scenario;
use serde_json::Value;

use crate::foxglove::{self, Channel, Clock, Ellipse, Geometry, Scene};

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

/// The files of a run directory that travel inside its MCAP, with their media types.
const ATTACHED: [(&str, &str); 3] = [
    ("scenario.toml", "application/toml"),
    ("rig.toml", "application/toml"),
    ("summary.json", "application/json"),
];

/// When the run in `dir` started, ns since the Unix epoch: `summary.json`'s
/// `context.started_unix_ns` (a `run`), else the modification time of its `scenario.toml`
/// (written as a run or sim starts), else of its `trajectory.csv`. The same directory always
/// gives the same origin, so exporting it twice writes the same file.
pub fn run_start(dir: &Path) -> u64 {
    let from_summary = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        .and_then(|v| v["context"]["started_unix_ns"].as_u64())
        .filter(|&ns| {
            // A start before 2000 or after a day from now is no start this run had (an edited
            // or foreign summary): the files' times are better than a 1970 or 2554 timeline.
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos());
            let plausible =
                (946_684_800_000_000_000..now.saturating_add(86_400_000_000_000)).contains(&u128::from(ns));
            if !plausible {
                tracing::warn!(
                    "{}: context.started_unix_ns {ns} is no time this run started; using the files' times",
                    dir.display()
                );
            }
            plausible
        });
    let modified = |name: &str| {
        std::fs::metadata(dir.join(name))
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .and_then(|d| u64::try_from(d.as_nanos()).ok())
    };
    from_summary.or_else(|| modified("scenario.toml")).or_else(|| modified("trajectory.csv")).unwrap_or(0)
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

/// The channels of one export, and how its rows become messages.
struct Export<'a> {
    w: McapFile<'a>,
    pose: u16,
    scene: u16,
    cycle: u16,
    tick: Option<u16>,
    clock: Clock,
    geometry: Geometry,
    scenario: &'a Scenario,
    period: f64,
}

impl Export<'_> {
    fn row(&mut self, row: &CycleRow, ellipse: Option<Ellipse>) -> anyhow::Result<()> {
        let ns = self.clock.at(row.t);
        let r = &row.robot;
        let e = &row.estimate;
        let scene = Scene {
            ns,
            robot: [r.x, r.y, r.theta],
            obstacle: Some(row.obstacle),
            estimate: (e.x.is_finite() && e.y.is_finite()).then_some([e.x, e.y]),
            ellipse,
            // The waypoint the row's leg steers to.
            target: Some(self.scenario.target.waypoint(row.leg)),
        };
        self.w.write(self.pose, row.cycle, ns, ns, &foxglove::pose(ns, scene.robot))?;
        self.w.write(self.scene, row.cycle, ns, ns, &self.geometry.scene_update(&scene))?;
        self.w.write(self.cycle, row.cycle, ns, ns, &foxglove::cycle(row, true))
    }

    /// A tick at the simulated time of the cycle it judged; published at the wall-clock tick.
    fn tick(&mut self, k: &TickRecord) -> anyhow::Result<()> {
        let Some(channel) = self.tick else { return Ok(()) };
        let ns = self.tick_time(k);
        self.w.write(channel, k.cycle, ns, k.tick_ns, &foxglove::tick(k))
    }

    fn tick_time(&self, k: &TickRecord) -> u64 {
        self.clock.at(k.cycle as f64 * self.period)
    }
}

fn export_to(dir: &Path, s: &Scenario, out: &Path, partial: &Path) -> anyhow::Result<Written> {
    let trajectory = dir.join("trajectory.csv");
    anyhow::ensure!(trajectory.is_file(), "{}: no trajectory.csv to export", dir.display());
    // Creating `out` truncates it: never one of the logs it is made from.
    for input in
        ["trajectory.csv", "timing.csv", "measurements.csv", "scenario.toml", "summary.json", "rig.toml"]
    {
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
    let clock = Clock::starting_at(run_start(dir));
    w.metadata(s, dir)?;
    for (name, media_type) in ATTACHED {
        if let Ok(data) = std::fs::read(dir.join(name)) {
            w.attach(name, media_type, clock.start_ns(), &data)?;
        }
    }
    let pose = w.channel(&Channel::POSE)?;
    let scene = w.channel(&Channel::SCENE)?;
    let cycle = w.channel(&Channel::CYCLE)?;
    let timing = dir.join("timing.csv");
    let tick = if timing.is_file() { Some(w.channel(&Channel::TICK)?) } else { None };
    let mut x = Export {
        w,
        pose,
        scene,
        cycle,
        tick,
        clock,
        geometry: Geometry { robot_radius: s.robot.params.radius_m, obstacle_radius: s.obstacle.radius_m },
        scenario: s,
        period: s.period_s(),
    };
    // The ticks stream in beside the rows, from a reader thread, so both go into the file
    // in log-time order (a reader of chunks never sees time go back) without holding a
    // long run's timing in memory.
    let (ticks_tx, ticks) = crossbeam_channel::bounded::<TickRecord>(4096);
    let reader = if x.tick.is_some() {
        let timing = timing.clone();
        Some(std::thread::spawn(move || {
            omnifuzz_launcher::output::for_each_tick(&timing, |k| {
                // A closed receiver: the export failed and stopped reading.
                let _ = ticks_tx.send(k);
            })
        }))
    } else {
        drop(ticks_tx);
        None
    };
    let mut next_tick = ticks.recv().ok();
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
        let ns = x.clock.at(row.t);
        let mut r = Ok(());
        while let Some(k) = next_tick.filter(|k| x.tick_time(k) <= ns && r.is_ok()) {
            r = x.tick(&k);
            next_tick = ticks.recv().ok();
        }
        if let Err(e) = r.and_then(|_| x.row(&row, ellipse)) {
            failed = Some(e);
        }
    })?;
    if let Some(e) = failed {
        return Err(e);
    }
    anyhow::ensure!(x.w.count(x.pose) > 0, "{}: no rows to export", trajectory.display());
    while let Some(k) = next_tick {
        x.tick(&k)?;
        next_tick = ticks.recv().ok();
    }
    if let Some(reader) = reader {
        match reader.join() {
            Ok(r) => r?,
            Err(_) => anyhow::bail!("the timing.csv reader panicked"),
        }
    }
    x.w.finish()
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

    fn channel(&mut self, c: &Channel) -> anyhow::Result<u16> {
        let ctx = || format!("cannot write {}", self.path.display());
        let schema_id =
            self.writer.add_schema(c.schema_name, "jsonschema", c.schema().as_bytes()).with_context(ctx)?;
        let id = self.writer.add_channel(schema_id, c.topic, "json", &BTreeMap::new()).with_context(ctx)?;
        self.topics.insert(id, (c.topic.to_string(), 0));
        Ok(id)
    }

    /// The `omnifuzz` metadata record: what the run was, as `ros2 bag` keeps its metadata.
    fn metadata(&mut self, s: &Scenario, dir: &Path) -> anyhow::Result<()> {
        let summary = std::fs::read_to_string(dir.join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
            .unwrap_or(Value::Null);
        let text = |v: &Value| match v {
            Value::String(s) => s.clone(),
            Value::Null => String::new(),
            v => v.to_string(),
        };
        let mut m = BTreeMap::new();
        m.insert("scenario".to_string(), s.name.clone());
        m.insert("rate_hz".to_string(), s.rate_hz.to_string());
        m.insert("omnifuzz_version".to_string(), env!("CARGO_PKG_VERSION").to_string());
        for (key, at) in [
            ("mode", "/mode"),
            ("outcome", "/outcome"),
            ("commit", "/context/commit"),
            ("started_utc", "/context/started_utc"),
            ("command", "/context/command"),
        ] {
            if let Some(v) = summary.pointer(at).filter(|v| !v.is_null()) {
                m.insert(key.to_string(), text(v));
            }
        }
        self.writer
            .write_metadata(&mcap::records::Metadata { name: "omnifuzz".into(), metadata: m })
            .with_context(|| format!("cannot write {}", self.path.display()))
    }

    fn attach(&mut self, name: &str, media_type: &str, ns: u64, data: &[u8]) -> anyhow::Result<()> {
        let a = mcap::Attachment {
            log_time: ns,
            create_time: ns,
            name: name.to_string(),
            media_type: media_type.to_string(),
            data: std::borrow::Cow::Borrowed(data),
        };
        self.writer.attach(&a).with_context(|| format!("cannot write {}", self.path.display()))
    }

    fn write(
        &mut self,
        channel: u16,
        cycle: u64,
        log_ns: u64,
        publish_ns: u64,
        msg: &impl serde::Serialize,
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
