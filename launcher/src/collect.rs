//! After the run: the reports the processes wrote and the plant's log, gathered into
//! `summary.json`'s [`LoopSummary`] — the outcome and figures of `sim`, the timing, the
//! faults, and what each process was granted and cost.
//!
//! Everything that counts cycles or ticks comes from the logs — `trajectory.csv` (a row
//! per cycle) and `timing.csv` (a row per tick) — which span every plant incarnation, read
//! once a row at a time; a process's own report covers its last incarnation.

use std::path::{Path, PathBuf};

use anyhow::Context;
use omnifuzz_common::counts::ReceiverCounts;
use omnifuzz_common::latency::{Hop, HopHistograms, LatencyStats, Timing, to_hgrm};
use omnifuzz_common::mode::{Mode, Role};
use omnifuzz_common::process::ReceiverReport;
use omnifuzz_common::realtime::{RealtimeStatus, format_cpu_list};
use omnifuzz_common::record::{ControllerMode, CycleRow, PlantMode, RowSink, TickRecord};
use omnifuzz_common::rusage::ProcessUsage;
use omnifuzz_common::scenario::Scenario;
use omnifuzz_plant::process::PlantReport;
use serde::Serialize;

use crate::faults::{FaultEvent, FaultKind, Kill};
use crate::options::RunOptions;
use crate::placement::{CpuAssignment, Placement};
use crate::rogue::Forged;
use crate::roles::PerRole;
use crate::sample::PlotRows;
use crate::summary::{Summary, SummaryBuilder};

/// A stretch of consecutive cycles the loop spent outside normal operation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DegradedStretch {
    /// Its first cycle.
    pub first_cycle: u64,
    /// Cycles until the first normal one (the recovery time).
    pub cycles: u64,
    /// Of which the plant held the last command.
    pub holding: u64,
    /// Of which the plant braked on its own.
    pub safe_stop: u64,
    /// Of which the controller coasted.
    pub coasting: u64,
    /// Of which the controller commanded a stop.
    pub stopping: u64,
    /// False if the run ended before the loop was normal again.
    pub recovered: bool,
    /// The least clearance to the obstacle during it, m: a safe stop that ends 5 cm from
    /// the obstacle is worth seeing.
    pub min_clearance_m: f64,
}

impl DegradedStretch {
    /// Whether the loop stayed degraded longer than `allowance` cycles in it, in a run
    /// clocked by `mode`. In realtime a stretch the end of the run cut off (`recovered`
    /// false) is censored, as a survival time is: it counts by its cycles so far, and fails
    /// only once it is past the allowance. Before that the run left it no time to come
    /// back: a missed last tick on a loaded machine is a deadline miss, not a loop that
    /// never recovered. The price is that a loop dying for good less than `allowance`
    /// cycles before the end passes; so a test plan refuses a fault scheduled that late
    /// (a test plan's). In lockstep nothing misses a deadline: every degraded cycle is a
    /// fault, and one the run ended in never recovered.
    pub fn outlasted(&self, allowance: u64, mode: Mode) -> bool {
        self.cycles > allowance || (!self.recovered && mode == Mode::Lockstep)
    }
}

impl DegradedStretch {
    /// A stretch of `cycles` held cycles from `first_cycle` (what a judge's test makes by
    /// hand).
    pub fn held(first_cycle: u64, cycles: u64, recovered: bool) -> DegradedStretch {
        DegradedStretch {
            first_cycle,
            cycles,
            holding: cycles,
            safe_stop: 0,
            coasting: 0,
            stopping: 0,
            recovered,
            min_clearance_m: 1.0,
        }
    }
}

/// Finds the degraded stretches of a run's rows as they stream by.
#[derive(Debug, Clone, Default)]
pub struct Stretches {
    done: Vec<DegradedStretch>,
    current: Option<DegradedStretch>,
}

impl Stretches {
    /// Takes the next row.
    pub fn push(&mut self, r: &CycleRow) {
        // A skipped period is degraded by the watchdog's verdict like any other.
        let bad = r.plant_mode.is_degraded() || r.controller_mode != ControllerMode::Normal;
        if !bad {
            if let Some(mut c) = self.current.take() {
                c.recovered = true;
                self.done.push(c);
            }
            return;
        }
        let c = self.current.get_or_insert(DegradedStretch {
            first_cycle: r.cycle,
            cycles: 0,
            holding: 0,
            safe_stop: 0,
            coasting: 0,
            stopping: 0,
            recovered: false,
            min_clearance_m: f64::INFINITY,
        });
        c.cycles += 1;
        c.min_clearance_m = c.min_clearance_m.min(r.clearance);
        c.holding += (r.plant_mode == PlantMode::Holding) as u64;
        c.safe_stop += (r.plant_mode == PlantMode::SafeStop) as u64;
        c.coasting += (r.controller_mode == ControllerMode::Coasting) as u64;
        c.stopping += (r.controller_mode == ControllerMode::Stopping) as u64;
    }

    /// Every stretch, the last one (if the run ended degraded) not recovered.
    pub fn finish(mut self) -> Vec<DegradedStretch> {
        self.done.extend(self.current.take());
        self.done
    }
}

/// The degraded stretches of a run's rows (isolated single misses included).
pub fn degraded_stretches(rows: &[CycleRow]) -> Vec<DegradedStretch> {
    let mut s = Stretches::default();
    for r in rows {
        s.push(r);
    }
    s.finish()
}

/// The `faults` object of `summary.json`.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Faults {
    /// Every kill, death and restart.
    pub events: Vec<FaultEvent>,
    /// The degraded stretches longer than two cycles, and any not recovered.
    pub stretches: Vec<DegradedStretch>,
    /// Cycles the plant held the last command.
    pub holding_cycles: u64,
    /// Cycles the plant braked on its own.
    pub safe_stop_cycles: u64,
    /// Cycles the controller coasted.
    pub coasting_cycles: u64,
    /// Cycles the controller commanded a stop.
    pub stopping_cycles: u64,
    /// The faults asked for that never came ([`unfired`]): a run with any is no evidence of
    /// them.
    pub never_injected: Vec<String>,
}

impl Faults {
    fn of(stretches: Vec<DegradedStretch>, events: Vec<FaultEvent>) -> Faults {
        let sum = |f: fn(&DegradedStretch) -> u64| stretches.iter().map(f).sum();
        Faults {
            holding_cycles: sum(|d| d.holding),
            safe_stop_cycles: sum(|d| d.safe_stop),
            coasting_cycles: sum(|d| d.coasting),
            stopping_cycles: sum(|d| d.stopping),
            // Isolated deadline misses (a stretch of one or two cycles) are counted above,
            // not listed.
            stretches: stretches.into_iter().filter(|d| d.cycles > 2 || !d.recovered).collect(),
            events,
            // Judged once the run's events are all in (`run`).
            never_injected: Vec::new(),
        }
    }
}

/// One process's real-time status and resource usage.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ProcessInfo {
    /// The CPUs it was confined to ("" if anywhere).
    pub cpus: String,
    /// What the OS granted.
    pub realtime: RealtimeStatus,
    /// What it cost over its loop.
    pub usage: ProcessUsage,
}

impl ProcessInfo {
    /// The info of a process confined to `cpus`, from what it reported.
    pub fn new(cpus: &Option<Vec<usize>>, realtime: RealtimeStatus, usage: ProcessUsage) -> ProcessInfo {
        ProcessInfo { cpus: cpus.as_deref().map(format_cpu_list).unwrap_or_default(), realtime, usage }
    }

    /// The CPUs it actually ran on, noting a pin the OS refused ("1", "any", "0-1 (asked 1)").
    pub fn cpus_ran(&self) -> String {
        let ran = format_cpu_list(&self.realtime.cpus);
        match (self.cpus.is_empty(), ran.is_empty()) {
            (true, _) => "any".into(),
            (false, true) => self.cpus.clone(),
            (false, false) if ran == self.cpus => ran,
            (false, false) => format!("{ran} (asked {})", self.cpus),
        }
    }
}

/// `summary.json` of a loop run: the simulation summary plus the timing.
#[derive(Debug, Clone, Serialize)]
pub struct LoopSummary {
    /// What `sim` would report.
    #[serde(flatten)]
    pub sim: Summary,
    /// How the loop was clocked.
    pub mode: Mode,
    /// Its namespace.
    pub namespace: String,
    /// Where its processes ran.
    pub placement: Placement,
    /// Ticks the (last) plant ran.
    pub ticks: u64,
    /// Wall time from its first tick to its last, s.
    pub elapsed_s: f64,
    /// Frames whose command was not in by the next tick, over the whole log.
    pub deadline_misses: u64,
    /// Commands that came after their deadline.
    pub late_commands: u64,
    /// Ticks the OS woke a period or more late, over the whole log.
    pub tick_overruns: u64,
    /// The periods skipped after them.
    pub skipped_periods: u64,
    /// Cycles the plant held the last command.
    pub holding_cycles: u64,
    /// Cycles the plant braked on its own.
    pub safe_stop_cycles: u64,
    /// Times it entered the safe stop.
    pub safe_stops: u64,
    /// SIGKILLs the launcher injected: process and time after start, s.
    pub kills: Vec<Kill>,
    /// Deaths, restarts and degraded stretches.
    pub faults: Faults,
    /// Messages the three processes rejected (as each one's last incarnation reports:
    /// a killed process takes its counts with it).
    pub rejected_messages: u64,
    /// Of which: from another publisher than the role's claimed one.
    pub foreign_messages: u64,
    /// What each process counted of its input (its last incarnation; null for one killed
    /// and left dead, or run by someone else's program, which reports nothing). The
    /// plant's: the commands it took, and those it rejected.
    pub counts: PerRole<Option<ReceiverCounts>>,
    /// How each process's last incarnation ended ("exit code 0", "stopped by signal 15",
    /// "stopped by the launcher after the run", …).
    pub exits: PerRole<String>,
    /// What `--rogue` forged over the whole run (null without it).
    pub forged: Option<Forged>,
    /// Log rows the plant had to drop.
    pub dropped_log_records: u64,
    /// Per-hop latency distributions.
    pub timing: Timing,
    /// `timing.tick_lateness` corrected for coordinated omission ([`TimingDigest`]): what a
    /// tick scheduled during a stall would have waited.
    pub tick_lateness_corrected: LatencyStats,
    /// The estimator's compute time per frame.
    pub estimator_compute: LatencyStats,
    /// The controller's compute time per frame.
    pub controller_compute: LatencyStats,
    /// Per process (its last incarnation): where it ran, what the OS granted, what it
    /// cost; null for a process that was killed and left dead.
    pub processes: PerRole<Option<ProcessInfo>>,
    /// The command line, version, commit, start time and machine of the run.
    pub context: Option<crate::meta::RunMeta>,
    /// What else the machine did while the loop ran (`bench`'s measure: other processes'
    /// CPU, steal time, load); `busy` says whether it was contended.
    pub conditions: Option<crate::machine::Conditions>,
    /// The loop split over zenoh (`--remote`): where each side ran and what each bridge
    /// carried (null for a loop on one host).
    pub network: Option<serde_json::Value>,
    /// The run was cut short by SIGINT or SIGTERM to the launcher (what it collected up to
    /// then is here, but it is not the run that was asked for).
    pub interrupted: bool,
    /// The signal that cut it short (SIGINT 2, SIGTERM 15, SIGHUP 1), if one did: `run`
    /// exits 128 + it, as a stopped command does.
    pub interrupted_by: Option<i32>,
    /// Outsiders that sent as one of the roles (each "pid P (node N) on NS/topic", as the
    /// process that received it named it): nothing they sent was believed, but the
    /// namespace was not the run's alone, and the run fails.
    #[serde(default)]
    pub contested_by: Vec<String>,
    /// Where the results were written.
    #[serde(skip)]
    pub out_dir: PathBuf,
    /// Whether the plots were drawn.
    #[serde(skip)]
    pub plotted: bool,
    /// Whether `run.mcap` was written.
    #[serde(skip)]
    pub mcap: bool,
}

/// What the plant's log says, read once, a row at a time.
#[derive(Debug, Clone)]
pub struct LogDigest {
    /// What `sim` would report.
    pub summary: SummaryBuilder,
    /// The degraded stretches.
    pub stretches: Stretches,
    /// The rows the figures are drawn from.
    pub plot: PlotRows,
    misses: u64,
    skipped: u64,
    skipped_runs: u64,
    holding: u64,
    safe_stop: u64,
    safe_stop_runs: u64,
    last: Option<CycleRow>,
}

impl LogDigest {
    fn new(s: &Scenario) -> LogDigest {
        LogDigest {
            summary: SummaryBuilder::new(s),
            stretches: Stretches::default(),
            plot: PlotRows::default(),
            misses: 0,
            skipped: 0,
            skipped_runs: 0,
            holding: 0,
            safe_stop: 0,
            safe_stop_runs: 0,
            last: None,
        }
    }
}

impl RowSink for LogDigest {
    fn push_row(&mut self, r: CycleRow) {
        let prev = self.last;
        self.misses += r.missed as u64;
        self.skipped += r.skipped as u64;
        self.skipped_runs += (r.skipped && !prev.is_some_and(|p| p.skipped)) as u64;
        self.holding += (r.plant_mode == PlantMode::Holding) as u64;
        let stop = r.plant_mode == PlantMode::SafeStop;
        self.safe_stop += stop as u64;
        self.safe_stop_runs += (stop && !prev.is_some_and(|p| p.plant_mode == PlantMode::SafeStop)) as u64;
        self.stretches.push(&r);
        self.summary.push_row(r);
        self.plot.push_row(r);
        self.last = Some(r);
    }
}

/// What the plant's `timing.csv` says: every tick of every plant incarnation.
#[derive(Debug, Clone)]
pub struct TimingDigest {
    /// The hop distributions.
    pub hops: HopHistograms,
    /// Tick lateness corrected for coordinated omission: a wake-up `L` late also stands
    /// for the ticks it swallowed, `L − T`, `L − 2T`, … late (HdrHistogram's
    /// `record_correct`), where `hops` records it once.
    pub lateness_corrected: hdrhistogram::Histogram<u64>,
    period_ns: u64,
    /// Ticks.
    pub ticks: u64,
    first_ns: Option<u64>,
    last_ns: u64,
}

impl TimingDigest {
    /// An empty digest for a loop of period `period_ns`.
    pub fn new(period_ns: u64) -> TimingDigest {
        TimingDigest {
            hops: HopHistograms::default(),
            lateness_corrected: omnifuzz_common::latency::histogram(),
            period_ns: period_ns.max(1),
            ticks: 0,
            first_ns: None,
            last_ns: 0,
        }
    }

    fn push(&mut self, t: TickRecord) {
        self.ticks += 1;
        self.first_ns.get_or_insert(t.tick_ns);
        self.last_ns = self.last_ns.max(t.tick_ns);
        self.hops.record_tick(&t);
        if let Some(l) = t.late_ns {
            let _ = self
                .lateness_corrected
                .record_correct(l.clamp(1, self.lateness_corrected.high()), self.period_ns);
        }
    }

    /// From the first tick to the last, s (a restart's downtime included).
    pub fn elapsed_s(&self) -> f64 {
        self.first_ns.map_or(0.0, |f| (self.last_ns - f) as f64 * 1e-9)
    }
}

/// What the run left behind, before it is summarized.
pub struct Collected {
    /// The plant's report (its last incarnation).
    pub plant: PlantReport,
    /// The receivers' reports (None for one killed and left dead).
    pub estimator: Option<ReceiverReport>,
    /// The controller's.
    pub controller: Option<ReceiverReport>,
    /// The log, digested.
    pub log: LogDigest,
    /// The timing, digested.
    pub timing: TimingDigest,
}

/// Reads a report a process must have written.
fn read_report<T: serde::de::DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("no report: cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not a valid report", path.display()))
}

/// Reads the reports and the logs in `out`, and rewrites `latency-<hop>.hgrm` from every
/// tick of every plant incarnation. A receiver whose last incarnation was killed and not
/// restarted wrote no report (`dead`); every other report must be there.
pub fn collect(out: &Path, s: &Scenario, dead: &[Role]) -> anyhow::Result<Collected> {
    let receiver = |role: Role| -> anyhow::Result<Option<ReceiverReport>> {
        if dead.contains(&role) {
            return Ok(None);
        }
        read_report(&out.join(format!("{role}.json")))
            .map(Some)
            .with_context(|| format!("the {role} exited without its report"))
    };
    let mut log = LogDigest::new(s);
    crate::output::for_each_row(&out.join("trajectory.csv"), |r| log.push_row(r))?;
    let mut timing = TimingDigest::new((s.period_s() * 1e9).round() as u64);
    let mut hlog = crate::hlog::IntervalLog::create(&out.join("latency.hlog"))?;
    let mut hlog_error = None;
    crate::output::for_each_tick(&out.join("timing.csv"), |t| {
        if hlog_error.is_none()
            && let Err(e) = hlog.push(&t)
        {
            hlog_error = Some(e);
        }
        timing.push(t)
    })?;
    if let Some(e) = hlog_error {
        return Err(e.context("cannot write latency.hlog"));
    }
    hlog.finish().context("cannot write latency.hlog")?;
    for hop in Hop::ALL {
        let path = out.join(format!("latency-{}.hgrm", hop.name()));
        std::fs::write(&path, to_hgrm(timing.hops.get(hop)))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(Collected {
        plant: read_report(&out.join("timing.json")).context("the plant exited without its report")?,
        estimator: receiver(Role::Estimator)?,
        controller: receiver(Role::Controller)?,
        log,
        timing,
    })
}

/// Where, how and with what faults the run went, for [`summarize`].
pub struct RunContext<'a> {
    /// Its namespace.
    pub namespace: &'a str,
    /// Its placement.
    pub placement: Placement,
    /// Each process's CPUs.
    pub cpus: &'a CpuAssignment,
    /// The kills injected.
    pub kills: Vec<Kill>,
    /// What the launcher saw.
    pub events: Vec<FaultEvent>,
    /// What `--rogue` forged.
    pub forged: Option<Forged>,
    /// The run directory.
    pub out: &'a Path,
    /// How each process ended.
    pub exits: PerRole<String>,
}

/// The summary of a collected run. Everything that counts cycles or ticks comes from the
/// logs, which span every plant incarnation, so one denominator serves all.
pub fn summarize(c: Collected, mut ctx: RunContext<'_>) -> (LoopSummary, Vec<CycleRow>) {
    let p = &c.plant;
    let l = c.log;
    let receivers = [&c.estimator, &c.controller];
    let reported = || receivers.iter().filter_map(|r| r.as_ref());
    // Each outsider once, whoever of ours saw it; an event for each, on the role it posed as.
    let mut contested_by: Vec<String> = Vec::new();
    for who in p.contested_by.iter().chain(reported().flat_map(|r| r.contested_by.iter())) {
        if !contested_by.contains(who) {
            contested_by.push(who.clone());
            let role = ["/sensor", "/estimate", "/command"]
                .iter()
                .zip([Role::Plant, Role::Estimator, Role::Controller])
                .find_map(|(t, r)| who.ends_with(t).then_some(r))
                .unwrap_or(Role::Controller);
            ctx.events.push(FaultEvent {
                t_s: c.timing.elapsed_s(),
                role,
                event: FaultKind::Contested,
                detail: format!("{who}: nothing it sent was believed"),
            });
        }
    }
    let summary = LoopSummary {
        sim: l.summary.finish(p.outcome),
        mode: p.mode,
        namespace: ctx.namespace.to_string(),
        placement: ctx.placement,
        ticks: c.timing.ticks,
        elapsed_s: c.timing.elapsed_s(),
        deadline_misses: l.misses,
        late_commands: p.stats.late_commands,
        tick_overruns: l.skipped_runs,
        skipped_periods: l.skipped,
        holding_cycles: l.holding,
        safe_stop_cycles: l.safe_stop,
        safe_stops: l.safe_stop_runs,
        kills: ctx.kills,
        faults: Faults::of(l.stretches.finish(), ctx.events),
        rejected_messages: p.stats.rejected_messages + reported().map(|r| r.counts.rejected).sum::<u64>(),
        foreign_messages: p.stats.foreign_messages + reported().map(|r| r.counts.foreign).sum::<u64>(),
        counts: PerRole {
            plant: Some(ReceiverCounts {
                processed: c.timing.ticks.saturating_sub(p.stats.deadline_misses),
                rejected: p.stats.rejected_messages,
                foreign: p.stats.foreign_messages,
                malformed: p.stats.malformed_messages,
                misstamped: p.stats.misstamped_commands,
                ..Default::default()
            }),
            estimator: c.estimator.as_ref().map(|r| r.counts),
            controller: c.controller.as_ref().map(|r| r.counts),
        },
        exits: ctx.exits,
        forged: ctx.forged,
        dropped_log_records: p.dropped_log_records,
        timing: c.timing.hops.timing(),
        tick_lateness_corrected: LatencyStats::of(&c.timing.lateness_corrected),
        estimator_compute: p.stats.estimator_compute,
        controller_compute: p.stats.controller_compute,
        processes: PerRole {
            plant: Some(ProcessInfo::new(&ctx.cpus[Role::Plant], p.realtime.clone(), p.usage)),
            estimator: c
                .estimator
                .as_ref()
                .map(|r| ProcessInfo::new(&ctx.cpus[Role::Estimator], r.realtime.clone(), r.usage)),
            controller: c
                .controller
                .as_ref()
                .map(|r| ProcessInfo::new(&ctx.cpus[Role::Controller], r.realtime.clone(), r.usage)),
        },
        out_dir: ctx.out.to_path_buf(),
        network: None,
        interrupted: false,
        interrupted_by: None,
        contested_by,
        plotted: false,
        mcap: false,
        context: None,
        conditions: None,
    };
    (summary, l.plot.into_rows())
}

/// The faults a run asked for that it never injected — the run ended first (fault times are
/// wall time: a lockstep run is often over first), or the process was down at the time —
/// each said with when it was due (`summary.json` → `faults.never_injected`). A run without
/// its fault shows nothing about it: `omnifuzz run` fails on one, and a plan's case too. Faults of one kind on one
/// role fire in time order, so the latest ones are those that did not.
pub fn unfired(o: &RunOptions, events: &[FaultEvent], elapsed_s: f64) -> Vec<String> {
    let asked = (o.kills.iter().map(|k| (k.role, k.at_s, FaultKind::Killed, "SIGKILL")))
        .chain(o.terms.iter().map(|k| (k.role, k.at_s, FaultKind::Terminated, "SIGTERM")))
        .chain(o.stalls.iter().map(|k| (k.role, k.at_s, FaultKind::Stalled, "stall")));
    let mut by_kind: Vec<(Role, FaultKind, &str, Vec<f64>)> = Vec::new();
    for (role, at_s, kind, what) in asked {
        match by_kind.iter_mut().find(|(r, k, _, _)| *r == role && *k == kind) {
            Some(entry) => entry.3.push(at_s),
            None => by_kind.push((role, kind, what, vec![at_s])),
        }
    }
    let mut failed = Vec::new();
    for (role, kind, what, mut times) in by_kind {
        times.sort_by(f64::total_cmp);
        let fired = events.iter().filter(|e| e.role == role && e.event == kind).count();
        for at_s in times.iter().skip(fired) {
            failed.push(format!(
                "the {what} of the {role} due at {at_s} s never happened (the run ended {elapsed_s:.2} s after its first tick): a run without its fault shows nothing about it"
            ));
        }
    }
    failed
}

#[cfg(test)]
mod tests {
    use super::*;
    use omnifuzz_common::mode::Role;

    #[test]
    fn a_fault_the_run_ended_before_is_a_failure_of_its_case() {
        let o = RunOptions {
            kills: vec![
                Kill { role: Role::Controller, at_s: 2.0 },
                Kill { role: Role::Controller, at_s: 100.0 },
                Kill { role: Role::Plant, at_s: 1.0 },
            ],
            ..RunOptions::new("case-a")
        };
        let event = |role, event| FaultEvent { t_s: 2.0, role, event, detail: String::new() };
        // The plant's kill and the controller's first fired; its second did not.
        let events = [event(Role::Plant, FaultKind::Killed), event(Role::Controller, FaultKind::Killed)];
        let failed = unfired(&o, &events, 3.0);
        assert_eq!(failed.len(), 1, "{failed:?}");
        assert!(failed[0].contains("SIGKILL of the controller due at 100 s never happened"), "{failed:?}");
        // Another kind of event of the same role does not stand in for it.
        let events = [event(Role::Plant, FaultKind::Killed), event(Role::Controller, FaultKind::Died)];
        assert_eq!(unfired(&o, &events, 3.0).len(), 2);
        assert!(unfired(&RunOptions::new("case-a"), &[], 3.0).is_empty());
    }
}
