//! The raw hop: a bare iceoryx2 publish → event notify → wake between two processes,
//! with the loop's own message (`SensorFrame`), services, placement and scheduling — the
//! floor under every hop of the loop.
//!
//! A *sender* ticks like the plant (absolute deadlines, the same real-time set-up),
//! stamps each frame with CLOCK_MONOTONIC, publishes it and notifies; a *receiver* waits
//! as the estimator does ([`omnifuzz_common::ipc::wait_until`], events or spinning) and
//! records, per frame, the time from the stamp to the frame in its hands. No validation
//! and no compute: what a loop hop adds to this is the loop's own cost.
//!
//! The two roles are the hidden `omnifuzz raw-hop` subcommand; [`measure`] starts both,
//! pinned as the plant and the estimator would be, and collects the receiver's
//! histogram. The same subcommand runs the three sides of the raw ring (`bench::side`).

use std::path::PathBuf;
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use omnifuzz_common::clock::{Ticker, monotonic_ns};
use omnifuzz_common::ipc::{Loop, WaitMode, wait};
use omnifuzz_common::latency::{self, LatencyStats};
use omnifuzz_common::messages::{FrameFlags, LoopMessage, SensorFrame};
use omnifuzz_common::realtime::{RealtimeRequest, RealtimeStatus};
use omnifuzz_common::rusage::{ProcessUsage, Window};
use omnifuzz_common::signals::Termination;
use serde::{Deserialize, Serialize};

use omnifuzz_launcher::progress::{Progress, tail};

/// One side of the raw hop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Side {
    /// Ticks and sends, like the plant.
    Sender,
    /// Waits and receives, like the estimator.
    Receiver,
    /// The raw ring's plant: ticks, sends a frame, waits for its command.
    RingPlant,
    /// The raw ring's estimator: answers each frame with a bare estimate.
    RingEstimator,
    /// The raw ring's controller: answers each estimate with a bare command.
    RingController,
}

impl Side {
    /// The `--side` value, and the stem of the side's log and report files.
    pub(super) fn names(self) -> (&'static str, &'static str) {
        match self {
            Side::Sender => ("sender", "rawhop-sender"),
            Side::Receiver => ("receiver", "rawhop-receiver"),
            Side::RingPlant => ("ring-plant", "rawring-plant"),
            Side::RingEstimator => ("ring-estimator", "rawring-estimator"),
            Side::RingController => ("ring-controller", "rawring-controller"),
        }
    }
}

/// What one side reports at exit.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct HopReport {
    /// Frames sent (sender, ring plant: its ticks), received (receiver) or answered (the
    /// ring's relays).
    pub frames: u64,
    /// Receiver: stamp-to-receipt latency.
    pub latency: LatencyStats,
    /// Sender: its tick lateness (a second look at the timer floor, with publishing).
    pub tick_lateness: LatencyStats,
    /// Ring plant: ticks whose command had not come back by then (as the plant counts
    /// its deadline misses).
    #[serde(default)]
    pub misses: u64,
    /// Ring plant: ticks woken a period or more late (the loop's "tick overruns").
    #[serde(default)]
    pub late_ticks: u64,
    /// Ring plant: the deadlines skipped after them (with `frames`, every period).
    #[serde(default)]
    pub skipped_periods: u64,
    /// What the OS granted.
    pub realtime: RealtimeStatus,
    /// What the side cost.
    pub usage: ProcessUsage,
}

/// The settings both sides share.
#[derive(Debug, Clone)]
pub struct SideOptions {
    /// Which side.
    pub side: Side,
    /// The services' namespace.
    pub namespace: String,
    /// Frames per second.
    pub rate_hz: f64,
    /// How long, s.
    pub duration_s: f64,
    /// SCHED_FIFO and mlockall.
    pub realtime: RealtimeRequest,
    /// How the receiver waits.
    pub wait: WaitMode,
    /// Where the report (`<role>.json`) and, for the receiver and the ring plant,
    /// `raw_hop.hgrm` and `raw_ring.hgrm` go.
    pub out: PathBuf,
}

/// How long the ticking side waits for the others to attach (and, past the run's
/// length, how long a waiting side waits in silence before it gives up).
pub(super) const ATTACH_TIMEOUT: Duration = Duration::from_secs(20);

/// The sending side of the hop.
pub(crate) fn send(lp: &Loop, o: &SideOptions, stop: &Termination) -> anyhow::Result<HopReport> {
    let frames = lp.sensor.outbox()?;
    wait_attached(o, stop, "the raw-hop receiver", || {
        lp.sensor.subscribers() >= 1 && lp.sensor.listeners() >= 1
    })?;
    let realtime = o.realtime.apply();
    // Opened after the first frame: iceoryx2 maps a connection's memory on first use.
    let mut window: Option<Window> = None;
    let period = (1e9 / o.rate_hz).round().max(1.0) as u64;
    let n = (o.duration_s * o.rate_hz).round() as u64;
    let mut lateness = latency::histogram();
    let epoch = monotonic_ns();
    let mut ticker = Ticker::new(monotonic_ns() + 2 * period.max(1_000_000), period);
    let mut sent = 0;
    while ticker.index() < n && !stop.requested() {
        let tick = ticker.wait();
        latency::record(&mut lateness, tick.late_ns);
        // Stamped, published and notified as the plant does it.
        frames.send(bare_frame(epoch, tick.index))?;
        sent += 1;
        window.get_or_insert_with(Window::open);
    }
    let usage = window.map(|w| w.close()).unwrap_or_default();
    frames.send(SensorFrame { flags: FrameFlags::END_OF_RUN, epoch, ..Default::default() })?;
    Ok(HopReport {
        frames: sent,
        tick_lateness: LatencyStats::of(&lateness),
        realtime,
        usage,
        ..Default::default()
    })
}

/// Waits until `attached` holds, at most [`ATTACH_TIMEOUT`]; `who` names the sides
/// waited for in the error.
pub(super) fn wait_attached(
    o: &SideOptions,
    stop: &Termination,
    who: &str,
    attached: impl Fn() -> bool,
) -> anyhow::Result<()> {
    let waited = Instant::now();
    while !attached() {
        if stop.requested() || waited.elapsed() > ATTACH_TIMEOUT {
            bail!("{who} did not attach to namespace '{}'", o.namespace);
        }
        // Start-up only: the services have no "peer attached" event to wait on.
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}

/// The frame the raw phases send: valid, of `epoch` and `cycle`, and nothing else.
pub(super) fn bare_frame(epoch: u64, cycle: u64) -> SensorFrame {
    SensorFrame { flags: FrameFlags::MEASUREMENT_VALID, epoch, cycle, ..Default::default() }
}

/// The receiving side of the hop.
pub(crate) fn receive(lp: &Loop, o: &SideOptions, stop: &Termination) -> anyhow::Result<HopReport> {
    let frames = lp.sensor.inbox()?;
    let mut hist = latency::histogram();
    let realtime = o.realtime.apply();
    let mut window: Option<Window> = None;
    let mut received = 0;
    let started = Instant::now();
    // The sender ends the run with an end-of-run frame; silence this long means it died.
    let silence = Duration::from_secs_f64(o.duration_s + ATTACH_TIMEOUT.as_secs_f64());
    'run: while !stop.requested() && started.elapsed() < silence {
        wait(o.wait, &[&frames], monotonic_ns() + 100_000_000)?;
        while let Some(d) = frames.receive()? {
            let now = monotonic_ns();
            if d.message.end_of_run() {
                break 'run;
            }
            latency::record(&mut hist, now.saturating_sub(d.message.t_sensor_ns));
            received += 1;
            window.get_or_insert_with(Window::open);
        }
    }
    let usage = window.map(|w| w.close()).unwrap_or_default();
    let p = o.out.join("raw_hop.hgrm");
    std::fs::write(&p, latency::to_hgrm(&hist)).with_context(|| format!("cannot write {}", p.display()))?;
    Ok(HopReport {
        frames: received,
        latency: LatencyStats::of(&hist),
        realtime,
        usage,
        ..Default::default()
    })
}

/// What [`measure`] needs: the rate, how long, where each side runs and how.
#[derive(Debug, Clone)]
pub struct HopOptions {
    /// The services' namespace.
    pub namespace: String,
    /// Frames per second.
    pub rate_hz: f64,
    /// How long, s.
    pub duration_s: f64,
    /// The plant's CPUs (for the sender) and the estimator's (for the receiver).
    pub sender_cpus: Option<Vec<usize>>,
    /// The receiver's CPUs.
    pub receiver_cpus: Option<Vec<usize>>,
    /// SCHED_FIFO priority.
    pub fifo: Option<u8>,
    /// Do not mlockall.
    pub no_mlock: bool,
    /// The sides that wait for messages busy-poll (the raw hop's receiver, the ring's
    /// three sides).
    pub spin: bool,
    /// Where the reports go.
    pub out: PathBuf,
}

/// The raw hop measured: the receiver's histogram (from its `.hgrm`) and both reports.
#[derive(Debug, Clone)]
pub struct HopResult {
    /// The sender's report.
    pub sender: HopReport,
    /// The receiver's report.
    pub receiver: HopReport,
}

/// Starts the receiver and the sender, waits for both, and collects their reports.
pub fn measure(o: &HopOptions, stop: &Termination) -> anyhow::Result<HopResult> {
    let sides = [(Side::Receiver, o.receiver_cpus.clone()), (Side::Sender, o.sender_cpus.clone())];
    let [receiver, sender] = run_sides(o, &sides, "the raw hop", stop)?;
    Ok(HopResult { sender, receiver })
}

/// Starts `sides` in order (the ticking one last, so the others are waiting when it
/// starts), with `o`'s rate, duration, scheduling and output directory; waits for all of
/// them and reads their reports, in the same order. `what` names them in errors.
pub(super) fn run_sides<const N: usize>(
    o: &HopOptions,
    sides: &[(Side, Option<Vec<usize>>); N],
    what: &str,
    stop: &Termination,
) -> anyhow::Result<[HopReport; N]> {
    let exe = omnifuzz_launcher::ThisExecutable::get()?;
    let log = |side: Side| o.out.join(format!("{}.log", side.names().1));
    let spawn = |side: Side, cpus: &Option<Vec<usize>>| -> anyhow::Result<std::process::Child> {
        let log = log(side);
        let log_file =
            std::fs::File::create(&log).with_context(|| format!("cannot create {}", log.display()))?;
        let mut cmd = exe.command();
        cmd.args(["raw-hop", "--side", side.names().0, "--namespace", &o.namespace])
            .args(["--rate", &o.rate_hz.to_string(), "--duration", &o.duration_s.to_string()])
            .arg("--out")
            .arg(&o.out)
            // A SIGKILLed bench must not leave its sides holding shared memory.
            .args(["--parent", &std::process::id().to_string()]);
        if let Some(c) = cpus {
            cmd.args(["--pin", &omnifuzz_common::realtime::format_cpu_list(c)]);
        }
        if let Some(p) = o.fifo {
            cmd.args(["--fifo", &p.to_string()]);
        }
        if o.no_mlock {
            cmd.arg("--no-mlock");
        }
        // Every side that waits for a message waits as the loop's process in its place
        // would; only the raw hop's sender, which never waits for one, does not spin.
        if o.spin && side != Side::Sender {
            cmd.arg("--spin");
        }
        cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(log_file);
        omnifuzz_launcher::contain::spawn(&mut cmd)
            .with_context(|| format!("cannot start the {} side of {what}", side.names().0))
    };
    let mut children: Vec<std::process::Child> = Vec::with_capacity(N);
    let kill_all = |children: &mut Vec<std::process::Child>| {
        for c in children.iter_mut() {
            let _ = c.kill();
            let _ = c.wait();
            omnifuzz_launcher::contain::end_tree(c.id());
        }
        omnifuzz_common::ipc::cleanup_dead_nodes();
    };
    for (side, cpus) in sides {
        match spawn(*side, cpus) {
            Ok(c) => children.push(c),
            Err(e) => {
                kill_all(&mut children);
                return Err(e);
            }
        }
    }
    let tails = || {
        sides
            .iter()
            .map(|(side, _)| format!("{}: {}", side.names().0, tail(&log(*side), 1)))
            .collect::<Vec<_>>()
            .join("; ")
    };
    let limit = Duration::from_secs_f64(o.duration_s) + 2 * ATTACH_TIMEOUT;
    let started = Instant::now();
    let mut progress = Progress::new("    ");
    let mut statuses: [Option<std::process::ExitStatus>; N] = [None; N];
    while statuses.iter().any(Option::is_none) {
        let mut lost = None;
        for (c, s) in children.iter_mut().zip(statuses.iter_mut()) {
            if s.is_none() {
                match c.try_wait() {
                    Ok(status) => *s = status,
                    Err(e) => lost = Some(e),
                }
            }
        }
        let failed = statuses.iter().any(|s| s.is_some_and(|s| !s.success()));
        let late = started.elapsed() > limit;
        if failed || late || lost.is_some() || stop.requested() {
            kill_all(&mut children);
            if stop.requested() {
                bail!("interrupted");
            }
            if let Some(e) = lost {
                bail!("{what}: cannot watch its processes: {e}");
            }
            if late {
                bail!("{what} did not finish within {} s ({})", limit.as_secs(), tails());
            }
            bail!("{what} failed ({})", tails());
        }
        if statuses.iter().any(Option::is_none) {
            progress.tick();
            // Off the measured path: a coarse poll of the children is enough.
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    for c in &children {
        omnifuzz_launcher::contain::end_tree(c.id());
    }
    let mut reports: [HopReport; N] = std::array::from_fn(|_| HopReport::default());
    for ((side, _), r) in sides.iter().zip(reports.iter_mut()) {
        let p = o.out.join(format!("{}.json", side.names().1));
        let text = std::fs::read_to_string(&p).with_context(|| format!("cannot read {}", p.display()))?;
        *r = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a report of {what}", p.display()))?;
    }
    Ok(reports)
}
