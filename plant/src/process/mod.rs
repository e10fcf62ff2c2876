//! The plant process: the [`PlantNode`] driven over iceoryx2, on the loop's clock.
//!
//! In **realtime** mode tick `k` is at `t0 + k·T` ([`Ticker`]: absolute deadlines, late
//! wake-ups skip the deadlines already past). Between ticks the driver wakes on every
//! command event until the awaited command is in — so "command taken" is when it arrived
//! — then sleeps to the tick on clock_nanosleep (TIMER_ABSTIME): exactly the timer floor
//! `omnifuzz bench` measures. In **lockstep** mode the tick is the command's arrival:
//! deterministic, and equal to `omnifuzz sim` byte for byte (both run the same node).
//!
//! Every decision — which command counts, the watchdog, what is logged — is the node's;
//! the driver waits, receives, ticks and publishes. Rows go through a bounded channel to
//! the [`writer`] thread, so nothing on the per-cycle path allocates, locks or writes (over
//! iceoryx2; zenoh's `put` allocates, see [`PlantPorts`]).
//! However the run ends (done, signal, error), the receivers get the end-of-run frame.
//!
//! The transport is a [`PlantPorts`]: [`run`] has it over iceoryx2; [`run_with`] takes
//! another, such as a plant that answers a controller on another host over zenoh itself
//! (`omnifuzz-bridge`), with the clock, the watchdog and the logs unchanged.

pub mod resume;
pub mod writer;

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use omnifuzz_common::clock::{Ticker, monotonic_ns, sleep_until};
use omnifuzz_common::intake::AnswerAdmission;
use omnifuzz_common::ipc::{ClaimWatch, Contesters, Inbox, IpcError, Loop, Outbox, WaitMode, wait};
use omnifuzz_common::latency::HopHistograms;
use omnifuzz_common::messages::{SensorFrame, WheelCommand};
use omnifuzz_common::mode::{Mode, Role};
use omnifuzz_common::process::ProcessOptions;
use omnifuzz_common::realtime::RealtimeStatus;
use omnifuzz_common::record::{Outcome, RowSink};
use omnifuzz_common::rusage::{ProcessUsage, Window};
use omnifuzz_common::scenario::Scenario;
use omnifuzz_common::signals::Termination;
use serde::{Deserialize, Serialize};

use crate::{PlantNode, PlantStats, Start, Step, TickTime};
use writer::LogWriter;

/// The file in the plant's `out_dir` that says it has told the end of the run (its
/// epoch), written just before the end-of-run frame goes out: what a launcher reads to
/// tell a receiver's finish from its death.
pub const END_OF_RUN_FILE: &str = "end-of-run";

/// What the plant process is asked to do, besides what every process is
/// ([`ProcessOptions`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantOptions {
    /// Stop after this much simulated time (before the scenario's own timeout), s.
    pub duration_s: Option<f64>,
    /// Where the logs go (it must exist).
    pub out_dir: PathBuf,
    /// Lockstep: how long a missing command may take before the run is abandoned, s.
    pub answer_timeout_s: f64,
    /// Continue the log in `out_dir` (a restart): see [`resume`].
    pub continue_log: bool,
    /// With `continue_log`: start from the last logged robot state instead of the
    /// scenario's start.
    pub resume: bool,
}

impl PlantOptions {
    /// A fresh run logging to `out_dir`, waiting 10 s at most for a lockstep answer.
    pub fn new(out_dir: PathBuf) -> PlantOptions {
        PlantOptions { duration_s: None, out_dir, answer_timeout_s: 10.0, continue_log: false, resume: false }
    }
}

/// The plant's account of a run (`timing.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlantReport {
    /// How the run ended.
    pub outcome: Outcome,
    /// How it was clocked.
    pub mode: Mode,
    /// Its rate, Hz.
    pub rate_hz: f64,
    /// Its epoch.
    pub epoch: u64,
    /// The node's counts and distributions.
    #[serde(flatten)]
    pub stats: PlantStats,
    /// Rows the log channel had to drop.
    pub dropped_log_records: u64,
    /// What the OS granted.
    #[serde(default)]
    pub realtime: RealtimeStatus,
    /// What the process cost over the cycle loop.
    #[serde(default)]
    pub usage: ProcessUsage,
    /// Outsiders that sent commands in a launched run ([`Contesters`]).
    #[serde(default)]
    pub contested_by: Vec<String>,
}

/// A finished plant run: the report, and the histograms behind its percentiles.
pub struct PlantRun {
    /// The report.
    pub report: PlantReport,
    /// Per hop.
    pub hops: HopHistograms,
}

/// Where the plant's frames go and its commands come from: what its driver needs of a
/// transport. Every decision about a command stays the node's ([`PlantNode::offer`]).
pub trait PlantPorts {
    /// Whether the estimator and the controller are there to answer: the clock starts
    /// when they are.
    fn peers_ready(&mut self) -> anyhow::Result<bool>;
    /// Sleeps until a command may be waiting or `deadline_ns` (monotonic); whether one may.
    fn wait_command(&mut self, mode: WaitMode, deadline_ns: u64) -> anyhow::Result<bool>;
    /// Hands every command waiting to the node, taken now; whether one was the awaited
    /// answer.
    fn drain(&mut self, node: &mut PlantNode) -> anyhow::Result<bool>;
    /// Publishes a frame to the estimator and the controller.
    fn publish(&mut self, frame: SensorFrame) -> anyhow::Result<()>;
    /// Outsiders that sent commands ([`Contesters`]), if the transport can tell.
    fn contested(&self) -> Vec<String> {
        Vec::new()
    }
}

/// The plant's ports over iceoryx2.
struct Ports<'a> {
    frames: Outbox<SensorFrame>,
    commands: Inbox<WheelCommand>,
    controller: ClaimWatch,
    contesters: Contesters,
    lp: &'a Loop,
}

impl PlantPorts for Ports<'_> {
    fn peers_ready(&mut self) -> anyhow::Result<bool> {
        Ok(self.lp.peers_connected())
    }

    fn wait_command(&mut self, mode: WaitMode, deadline_ns: u64) -> anyhow::Result<bool> {
        Ok(wait(mode, &[&self.commands], deadline_ns)?)
    }

    fn drain(&mut self, node: &mut PlantNode) -> anyhow::Result<bool> {
        let mut answered = false;
        while let Some(d) = self.commands.receive()? {
            if let Some(owner) =
                self.controller.changed_owner(&self.lp.command, node.controller(), d.origin, &d.message)
            {
                node.follow_controller(owner);
            }
            if node.controller() != Some(d.origin) {
                self.contesters.note(&self.controller, &self.lp.command, d.origin);
            }
            answered |= node.offer(&d.message, d.origin, monotonic_ns()) == AnswerAdmission::Accepted;
        }
        Ok(answered)
    }

    fn contested(&self) -> Vec<String> {
        self.contesters.named().to_vec()
    }

    fn publish(&mut self, frame: SensorFrame) -> anyhow::Result<()> {
        Ok(self.frames.send(frame)?)
    }
}

/// Runs the plant until the scenario ends, the duration is up, or a signal arrives.
pub fn run(
    s: &Scenario,
    o: &ProcessOptions,
    p: &PlantOptions,
    stop: &Termination,
) -> anyhow::Result<PlantRun> {
    let lp = Loop::open_as(&o.namespace, Role::Plant.name(), o.trust)?;
    let frames = lp.sensor.outbox()?;
    let _claim = lp.claim(Role::Plant)?;
    let mut ports = Ports {
        frames,
        commands: lp.command.inbox()?,
        controller: lp.watch(Role::Controller)?,
        contesters: Contesters::default(),
        lp: &lp,
    };
    run_with(s, o, p, stop, &mut ports)
}

/// [`run`] over other ports: waits for the peers, then runs the loop on `ports`.
pub fn run_with(
    s: &Scenario,
    o: &ProcessOptions,
    p: &PlantOptions,
    stop: &Termination,
    ports: &mut impl PlantPorts,
) -> anyhow::Result<PlantRun> {
    let waited = monotonic_ns();
    // Past what a Duration holds (or NaN) is "wait for ever", as 0 is: never a panic.
    let connect_timeout = Duration::try_from_secs_f64(o.connect_timeout_s.max(0.0)).unwrap_or(Duration::MAX);
    while !ports.peers_ready()? {
        if stop.requested() {
            // The stop asked for, not a failure: the driver exits as stopped.
            let what = "waiting for the estimator and controller to attach".to_string();
            return Err(IpcError::Interrupted { what, detail: "the stop was asked for".into() }.into());
        }
        if o.connect_timeout_s > 0.0 && monotonic_ns() - waited > connect_timeout.as_nanos() as u64 {
            bail!(
                "the estimator and controller did not attach to namespace '{}' within {connect_timeout:?}",
                o.namespace
            );
        }
        // Start-up only: the services have no "peer attached" event to wait on.
        std::thread::sleep(Duration::from_millis(1));
    }
    tracing::info!(namespace = %o.namespace, mode = %o.mode, rate = s.rate_hz, "peers attached, starting");

    let resumed = if p.continue_log { resume::resume_point(&p.out_dir, s.period_s())? } else { None };
    let start = match resumed {
        Some(r) => {
            tracing::info!(cycle = r.cycle, resume = p.resume, "continuing the log of an earlier plant");
            Start::Continue { cycle: r.cycle, robot: p.resume.then_some((r.robot, r.leg)) }
        }
        None => Start::Fresh,
    };
    // Strictly later for a restarted plant, which is how the receivers know to follow it.
    let epoch = monotonic_ns().max(1);
    let mut node = PlantNode::new(s, epoch, start, p.duration_s).context("camera")?.measuring_latency();
    let (writer, mut sink) = LogWriter::start(&p.out_dir, resumed.is_some())?;

    let result = cycle_loop(s, o, p, stop, ports, &mut node, &mut sink);
    // However the loop ended, the receivers are told; a failed send is no worse than the
    // silence they would notice anyway. The launcher is told first, on disk: a receiver
    // that exits cleanly after this is finished, one that does before it died.
    let marker = p.out_dir.join(END_OF_RUN_FILE);
    if let Err(e) = std::fs::write(&marker, format!("{epoch}\n")) {
        tracing::warn!(
            "cannot write {}: {e} (a launcher would take the receivers' exits for deaths)",
            marker.display()
        );
    }
    let _ = ports.publish(node.end_of_run_frame());
    // A writer that failed ended the loop: its error (which names the file) comes first.
    let (_, dropped) = writer.finish(sink)?;
    let (outcome, realtime, usage) = result?;
    let report = PlantReport {
        outcome,
        mode: o.mode,
        rate_hz: s.rate_hz,
        epoch,
        stats: node.stats(),
        dropped_log_records: dropped,
        realtime,
        usage,
        contested_by: ports.contested(),
    };
    Ok(PlantRun { report, hops: node.hop_histograms().cloned().unwrap_or_default() })
}

fn cycle_loop(
    s: &Scenario,
    o: &ProcessOptions,
    p: &PlantOptions,
    stop: &Termination,
    ports: &mut impl PlantPorts,
    node: &mut PlantNode,
    sink: &mut writer::ChannelSink,
) -> anyhow::Result<(Outcome, RealtimeStatus, ProcessUsage)> {
    let period_ns = (1e9 / s.rate_hz).round() as u64;
    let answer_timeout = Duration::from_secs_f64(p.answer_timeout_s.max(0.0)).as_nanos() as u64;
    // Everything the loop touches exists now: lock it in and go real-time.
    let realtime = o.realtime.apply();
    tracing::info!(fifo = %realtime.fifo.describe(), mlockall = %realtime.mlockall.describe(), "real-time set-up");
    // Opened at the first answer taken: iceoryx2 maps a connection's memory on first use,
    // and that belongs to start-up.
    let mut window: Option<Window> = None;
    // Give the first tick a little slack after set-up; lockstep ignores the ticker.
    let mut ticker = Ticker::new(monotonic_ns() + 2 * period_ns.max(1_000_000), period_ns);
    let outcome = loop {
        let mut answered = false;
        match o.mode {
            Mode::Realtime => {
                let deadline = ticker.deadline();
                while !node.answered() && monotonic_ns() < deadline && !stop.requested() {
                    if ports.wait_command(o.wait, deadline)? {
                        answered |= ports.drain(node)?;
                    }
                }
                sleep_until(deadline);
            }
            Mode::Lockstep => {
                let since = monotonic_ns();
                while !node.answered() && !stop.requested() {
                    ports.wait_command(o.wait, monotonic_ns() + 100_000_000)?;
                    answered |= ports.drain(node)?;
                    if !node.answered() && monotonic_ns() - since > answer_timeout {
                        bail!(
                            "no command for cycle {} within {:.1} s: is the controller alive?",
                            node.awaited_cycle().unwrap_or_default(),
                            p.answer_timeout_s
                        );
                    }
                }
            }
        }
        let now = monotonic_ns();
        let tick = match o.mode {
            Mode::Realtime => {
                let t = ticker.complete(now);
                TickTime { now_ns: now, late_ns: Some(t.late_ns), skipped: t.skipped }
            }
            Mode::Lockstep => TickTime::at(now),
        };
        answered |= ports.drain(node)?;
        if answered {
            window.get_or_insert_with(Window::open);
        }
        if stop.requested() {
            break Outcome::Stopped;
        }
        match node.tick(tick, sink) {
            Step::Publish(frame) => ports.publish(frame)?,
            Step::End(outcome) => break outcome,
            Step::Diverged(d) => return Err(d.into()),
        }
        if sink.failed() {
            bail!("the log writer stopped");
        }
    };
    Ok((outcome, realtime, window.map(|w| w.close()).unwrap_or_default()))
}
