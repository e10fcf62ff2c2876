//! After the run: the reports the processes wrote and the plant's log, gathered into
//! `summary.json`'s [`LoopSummary`] — the outcome and figures of `sim`, the timing, the
//! faults, and what each process was granted and cost.
//!
//! Fault accounting comes from the log (`trajectory.csv`), which spans every plant
//! incarnation; a process's own report covers its last incarnation.

use std::path::{Path, PathBuf};

use anyhow::Context;
use omnifuzz_common::latency::{LatencyStats, Timing};
use omnifuzz_common::mode::{Mode, Role};
use omnifuzz_common::process::ReceiverReport;
use omnifuzz_common::realtime::{RealtimeStatus, format_cpu_list};
use omnifuzz_common::record::{ControllerMode, CycleRow, PlantMode};
use omnifuzz_common::rusage::ProcessUsage;
use omnifuzz_plant::process::PlantReport;
use serde::Serialize;

use super::PerRole;
use super::faults::{FaultEvent, Kill};
use super::placement::{CpuAssignment, Placement};
use super::rogue::Forged;
use crate::summary::Summary;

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
}

/// Finds the degraded stretches of a run's rows (isolated single misses included).
pub fn degraded_stretches(rows: &[CycleRow]) -> Vec<DegradedStretch> {
    let mut out: Vec<DegradedStretch> = Vec::new();
    let mut cur: Option<DegradedStretch> = None;
    for r in rows {
        // A skipped period is degraded by the watchdog's verdict like any other.
        let bad = r.plant_mode.is_degraded() || r.controller_mode != ControllerMode::Normal;
        match (&mut cur, bad) {
            (None, true) => {
                cur = Some(DegradedStretch {
                    first_cycle: r.cycle,
                    cycles: 0,
                    holding: 0,
                    safe_stop: 0,
                    coasting: 0,
                    stopping: 0,
                    recovered: false,
                })
            }
            (Some(c), false) => {
                c.recovered = true;
                out.extend(cur.take());
                continue;
            }
            _ => {}
        }
        if let Some(c) = &mut cur {
            c.cycles += 1;
            c.holding += (r.plant_mode == PlantMode::Holding) as u64;
            c.safe_stop += (r.plant_mode == PlantMode::SafeStop) as u64;
            c.coasting += (r.controller_mode == ControllerMode::Coasting) as u64;
            c.stopping += (r.controller_mode == ControllerMode::Stopping) as u64;
        }
    }
    out.extend(cur);
    out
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
}

impl Faults {
    fn of(rows: &[CycleRow], events: Vec<FaultEvent>) -> Faults {
        let stretches = degraded_stretches(rows);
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
    /// Messages the three processes rejected (their last incarnations).
    pub rejected_messages: u64,
    /// Of which: from another publisher than the role's claimed one.
    pub foreign_messages: u64,
    /// What `--rogue` forged (null without it); every one must be among the rejected.
    pub forged: Option<Forged>,
    /// Log rows the plant had to drop.
    pub dropped_log_records: u64,
    /// Per-hop latency distributions.
    pub timing: Timing,
    /// The estimator's compute time per frame.
    pub estimator_compute: LatencyStats,
    /// The controller's compute time per frame.
    pub controller_compute: LatencyStats,
    /// Per process (its last incarnation): where it ran, what the OS granted, what it
    /// cost; null for a process that was killed and left dead.
    pub processes: PerRole<Option<ProcessInfo>>,
    /// Where the results were written.
    #[serde(skip)]
    pub out_dir: PathBuf,
    /// Whether the plots were drawn.
    #[serde(skip)]
    pub plotted: bool,
}

/// What the run left behind, before it is summarized.
pub struct Collected {
    /// The plant's report.
    pub plant: PlantReport,
    /// The receivers' reports (None for one killed and left dead).
    pub estimator: Option<ReceiverReport>,
    /// The controller's.
    pub controller: Option<ReceiverReport>,
    /// Every logged cycle.
    pub rows: Vec<CycleRow>,
}

/// Reads a report a process must have written.
fn read_report<T: serde::de::DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("no report: cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not a valid report", path.display()))
}

/// Reads the reports and the log in `out`. A receiver whose last incarnation was killed
/// and not restarted wrote no report (`dead`); every other report must be there.
pub fn collect(out: &Path, dead: &[Role]) -> anyhow::Result<Collected> {
    let receiver = |role: Role| -> anyhow::Result<Option<ReceiverReport>> {
        if dead.contains(&role) {
            return Ok(None);
        }
        read_report(&out.join(format!("{role}.json")))
            .map(Some)
            .with_context(|| format!("the {role} exited without its report"))
    };
    Ok(Collected {
        plant: read_report(&out.join("timing.json")).context("the plant exited without its report")?,
        estimator: receiver(Role::Estimator)?,
        controller: receiver(Role::Controller)?,
        rows: crate::output::read_trajectory(&out.join("trajectory.csv"))?,
    })
}

/// Where, how and with what faults the run went, for [`summarize`].
pub struct RunContext<'a> {
    /// The effective scenario.
    pub scenario: &'a omnifuzz_common::scenario::Scenario,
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
}

/// The summary of a collected run.
pub fn summarize(c: &Collected, ctx: RunContext<'_>) -> LoopSummary {
    let rows = &c.rows;
    let p = &c.plant;
    let count = |mode: PlantMode| rows.iter().filter(|r| r.plant_mode == mode).count() as u64;
    // Runs of rows that satisfy `f`.
    let runs = |f: &dyn Fn(&CycleRow) -> bool| {
        rows.windows(2).filter(|w| !f(&w[0]) && f(&w[1])).count() as u64 + rows.first().is_some_and(f) as u64
    };
    let receivers = [&c.estimator, &c.controller];
    LoopSummary {
        sim: Summary::of(ctx.scenario, rows, p.outcome),
        mode: p.mode,
        namespace: ctx.namespace.to_string(),
        placement: ctx.placement,
        ticks: p.stats.ticks,
        elapsed_s: p.stats.elapsed_s,
        deadline_misses: rows.iter().filter(|r| r.missed).count() as u64,
        late_commands: p.stats.late_commands,
        tick_overruns: runs(&|r| r.skipped),
        skipped_periods: rows.iter().filter(|r| r.skipped).count() as u64,
        holding_cycles: count(PlantMode::Holding),
        safe_stop_cycles: count(PlantMode::SafeStop),
        safe_stops: runs(&|r| r.plant_mode == PlantMode::SafeStop),
        kills: ctx.kills,
        faults: Faults::of(rows, ctx.events),
        rejected_messages: p.stats.rejected_messages
            + receivers.iter().filter_map(|r| r.as_ref()).map(|r| r.counts.rejected).sum::<u64>(),
        foreign_messages: p.stats.foreign_messages
            + receivers.iter().filter_map(|r| r.as_ref()).map(|r| r.counts.foreign).sum::<u64>(),
        forged: ctx.forged,
        dropped_log_records: p.dropped_log_records,
        timing: p.stats.timing,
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
        plotted: false,
    }
}
