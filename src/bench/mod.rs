//! `omnifuzz bench`: the loop's timing against the two floors under it, side by side in
//! one invocation, at each of several rates.
//!
//! Per rate, four phases run one after the other with the same placement, scheduling
//! and memory locking: the [`timer_floor`] (how late this OS wakes a periodic thread),
//! the [`raw_hop`] (a bare iceoryx2 hop between two processes), the [`raw_ring`] (the
//! loop's three processes passing bare messages round, deadlines judged as the plant
//! judges them) and the real three-process loop (`omnifuzz run`, realtime mode, the
//! `bench` scenario that keeps the robot moving).
//! The ratios between them are what a benchmark here can honestly claim: these VMs are
//! not PREEMPT_RT and are shared, so absolute numbers move from run to run, ratios
//! measured minutes apart much less. Each phase also records what else the machine was
//! doing ([`machine::Conditions`]); a contended phase is flagged in the tables and in
//! `bench.json`.
//!
//! Results: `bench.json` (everything), `bench.txt` (the printed tables), and per rate a
//! directory `<rate>hz/` with one `.hgrm` per distribution, `percentiles.png`, the raw
//! hop's reports and the loop's run directory; `misses.png` over all rates.

#[cfg(feature = "zenoh")]
pub mod link;
use omnifuzz_launcher::machine;
pub mod plots;
pub mod raw_hop;
pub mod raw_ring;
pub mod report;
pub mod rig;
pub mod side;
pub mod timer_floor;

use std::path::PathBuf;

use anyhow::{Context, bail};
use omnifuzz_common::latency::{self, Hop, LatencyStats};
use omnifuzz_common::mode::Role;
use omnifuzz_common::realtime::RealtimeRequest;
use omnifuzz_common::signals::Termination;
use serde::Serialize;

use machine::Snapshot;
use omnifuzz_launcher::ProcessInfo;
use omnifuzz_launcher::{Placement, RealtimeOptions, assign_cpus, describe_cpus};
use report::{BenchReport, RateResult, Ratio, Settings, machine_header, rate_table, summary_text};

/// The phases a benchmark can run at each rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Phase {
    /// How late this OS wakes a periodic thread.
    TimerFloor,
    /// A bare iceoryx2 hop between two processes.
    RawHop,
    /// Three processes passing bare messages round the loop's path.
    RawRing,
    /// The real three-process loop.
    Loop,
    /// The loop with the controller across a network-namespace link over zenoh, beside
    /// zenoh's own ping-pong on that link (root; the `zenoh` feature).
    #[cfg(feature = "zenoh")]
    Link,
}

/// What to benchmark.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// The rates, Hz.
    pub rates: Vec<f64>,
    /// Seconds per phase and rate.
    pub duration_s: f64,
    /// Where the results go.
    pub out: PathBuf,
    /// The loop's scenario.
    pub scenario: String,
    /// Override its seed.
    pub seed: Option<u64>,
    /// Where the processes run.
    pub placement: Placement,
    /// Real-time settings.
    pub realtime: RealtimeOptions,
    /// Which phases to run.
    pub phases: Vec<Phase>,
    /// Prefix of the service names.
    pub namespace: Option<String>,
    /// Draw the plots.
    pub plots: bool,
}

/// The miss rate a loop must stay under to count as holding a rate.
pub const MISS_RATE_LIMIT: f64 = 0.001;

/// Runs the benchmark; prints the tables as it goes and writes the results.
pub fn run(o: &BenchOptions) -> anyhow::Result<BenchReport> {
    if o.rates.is_empty() {
        bail!("--rates: give at least one rate");
    }
    if let Some(r) = o.rates.iter().find(|r| !(1.0..=100_000.0).contains(*r)) {
        bail!("--rates: {r} Hz is outside 1–100000 Hz");
    }
    if !(o.duration_s > 0.0 && o.duration_s.is_finite()) {
        bail!("--duration must be a positive number of seconds");
    }
    let (cpus, warnings) = assign_cpus(o.placement, &o.realtime)?;
    for w in &warnings {
        omnifuzz_launcher::note!("warning: {w}");
    }
    let (estimator_cpus, plant_cpus) = (cpus[Role::Estimator].clone(), cpus[Role::Plant].clone());
    let controller_cpus = cpus[Role::Controller].clone();
    std::fs::create_dir_all(&o.out).with_context(|| format!("cannot create {}", o.out.display()))?;
    let namespace = o.namespace.clone().unwrap_or_else(|| format!("omnifuzz-bench-{}", std::process::id()));
    // Every namespace a phase will use, checked before the first phase runs.
    for &rate in &o.rates {
        for what in ["rawhop", "rawring", "loop"] {
            omnifuzz_common::ipc::check_namespace(&phase_namespace(&namespace, what, rate))?;
        }
    }
    let stop = Termination::install()?;
    let context = omnifuzz_launcher::meta::RunMeta::now();
    let machine = context.machine.clone();
    let started = std::time::Instant::now();
    let mut phases = o.phases.clone();
    phases.sort();
    phases.dedup();
    let request = RealtimeRequest { fifo_priority: o.realtime.fifo, lock_memory: !o.realtime.no_mlock };
    let mut text = String::new();
    let header = machine_header(&machine, &describe_cpus(&cpus), &o.realtime);
    omnifuzz_launcher::output::print(&header)?;
    text.push_str(&header);

    let total = o.rates.len() * phases.len();
    let mut step = 0;
    let mut results = Vec::new();
    'rates: for &rate in &o.rates {
        let dir = o.out.join(format!("{}hz", rate_label(rate)));
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let period_ns = (1e9 / rate).round() as u64;
        // The raw phases' settings: the loop's, in a namespace of their own.
        let raw_options = |what: &str, dir: &std::path::Path| raw_hop::HopOptions {
            namespace: phase_namespace(&namespace, what, rate),
            rate_hz: rate,
            duration_s: o.duration_s,
            sender_cpus: plant_cpus.clone(),
            receiver_cpus: estimator_cpus.clone(),
            fifo: o.realtime.fifo,
            no_mlock: o.realtime.no_mlock,
            spin: o.realtime.spin,
            out: dir.to_path_buf(),
        };
        let mut r = RateResult { rate_hz: rate, period_ns, clean: true, ..Default::default() };
        let hgrm = |name: &str, h: &str| -> anyhow::Result<()> {
            let p = dir.join(format!("{name}.hgrm"));
            std::fs::write(&p, h).with_context(|| format!("cannot write {}", p.display()))
        };
        for &phase in &phases {
            step += 1;
            if stop.requested() {
                break;
            }
            let name = match phase {
                Phase::TimerFloor => "timer floor",
                Phase::RawHop => "raw hop",
                Phase::RawRing => "raw ring",
                Phase::Loop => "loop",
                #[cfg(feature = "zenoh")]
                Phase::Link => "link (zenoh)",
            };
            omnifuzz_launcher::note!("[{step}/{total}] {rate} Hz: {name}, {} s…", o.duration_s);
            let before = Snapshot::take();
            match phase {
                Phase::TimerFloor => {
                    let f = timer_floor::measure(
                        &timer_floor::FloorOptions {
                            rate_hz: rate,
                            duration_s: o.duration_s,
                            cpus: plant_cpus.clone(),
                            realtime: request,
                        },
                        &|| stop.requested(),
                    );
                    r.timer_floor = LatencyStats::of(&f.lateness);
                    r.timer_floor_ticks = f.ticks;
                    r.timer_floor_late_periods = f.late_periods;
                    r.timer_floor_late_rate = f.late_periods as f64 / f.ticks.max(1) as f64;
                    r.timer_floor_skipped_periods = f.skipped_periods;
                    hgrm("timer_floor", &latency::to_hgrm(&f.lateness))?;
                    r.processes
                        .insert("timer_floor".into(), ProcessInfo::new(&plant_cpus, f.realtime, f.usage));
                }
                Phase::RawHop => {
                    let h = raw_hop::measure(&raw_options("rawhop", &dir), &stop);
                    // Cut short by a stop: nothing of this phase is kept, and it says so below.
                    let Some(h) = cut_short(h, &stop)? else { break };
                    r.raw_hop = h.receiver.latency;
                    r.processes.insert(
                        "rawhop_sender".into(),
                        ProcessInfo::new(&plant_cpus, h.sender.realtime, h.sender.usage),
                    );
                    r.processes.insert(
                        "rawhop_receiver".into(),
                        ProcessInfo::new(&estimator_cpus, h.receiver.realtime, h.receiver.usage),
                    );
                }
                Phase::RawRing => {
                    let g = raw_ring::measure(&raw_options("rawring", &dir), controller_cpus.clone(), &stop);
                    let Some(g) = cut_short(g, &stop)? else { break };
                    r.raw_ring = g.plant.latency;
                    r.raw_ring_ticks = g.plant.frames;
                    r.raw_ring_misses = g.plant.misses;
                    r.raw_ring_miss_rate = g.plant.misses as f64 / g.plant.frames.max(1) as f64;
                    r.raw_ring_late_ticks = g.plant.late_ticks;
                    r.raw_ring_skipped_periods = g.plant.skipped_periods;
                    for (name, cpus, side) in [
                        ("rawring_plant", &plant_cpus, &g.plant),
                        ("rawring_estimator", &estimator_cpus, &g.estimator),
                        ("rawring_controller", &controller_cpus, &g.controller),
                    ] {
                        r.processes
                            .insert(name.into(), ProcessInfo::new(cpus, side.realtime.clone(), side.usage));
                    }
                }
                #[cfg(feature = "zenoh")]
                Phase::Link => {
                    let l = link::measure(
                        rate,
                        o.duration_s,
                        &dir,
                        &o.scenario,
                        o.seed,
                        &namespace,
                        o.placement,
                        &o.realtime,
                        &stop,
                    );
                    let Some(l) = cut_short(l, &stop)? else { break };
                    // The ratios printed are the ones recorded.
                    let to_zenoh = Ratio::of(&l.bridged_return_hop, &l.zenoh_one_way);
                    let to_callback = Ratio::of(&l.bridged_return_hop, &l.zenoh_one_way_callback);
                    let direct_to_zenoh = Ratio::of(&l.direct.return_hop, &l.zenoh_one_way);
                    let shown = |x: Option<f64>| x.unwrap_or(f64::NAN);
                    let table = format!(
                        "  link at {rate} Hz (µs)        p50      p99    p99.9\n  \
                         zenoh one-way (ping-pong/2) {:>8.1} {:>8.1} {:>8.1}   ({} pings unanswered; as z_ping times it)\n  \
                         ... timed in its callback   {:>8.1} {:>8.1} {:>8.1}   (before the pinger's thread wakes)\n  \
                         bridged return hop          {:>8.1} {:>8.1} {:>8.1}   ratio {:.2}× p50, {:.2}× p99 ({:.2}×, {:.2}× to the callback's)\n  \
                         bridged controller hop      {:>8.1} {:>8.1} {:>8.1}\n  \
                         split loop                  {:>8.1} {:>8.1} {:>8.1}   {} misses in {} ticks, {}\n  \
                         direct return hop           {:>8.1} {:>8.1} {:>8.1}   ratio {:.2}× p50, {:.2}× p99 (our controller on zenoh itself)\n  \
                         direct controller hop       {:>8.1} {:>8.1} {:>8.1}\n  \
                         direct split loop           {:>8.1} {:>8.1} {:>8.1}   {} misses in {} ticks, {}\n",
                        l.zenoh_one_way.p50_ns as f64 / 1e3,
                        l.zenoh_one_way.p99_ns as f64 / 1e3,
                        l.zenoh_one_way.p999_ns as f64 / 1e3,
                        l.unanswered_pings,
                        l.zenoh_one_way_callback.p50_ns as f64 / 1e3,
                        l.zenoh_one_way_callback.p99_ns as f64 / 1e3,
                        l.zenoh_one_way_callback.p999_ns as f64 / 1e3,
                        l.bridged_return_hop.p50_ns as f64 / 1e3,
                        l.bridged_return_hop.p99_ns as f64 / 1e3,
                        l.bridged_return_hop.p999_ns as f64 / 1e3,
                        shown(to_zenoh.p50),
                        shown(to_zenoh.p99),
                        shown(to_callback.p50),
                        shown(to_callback.p99),
                        l.bridged_controller_hop.p50_ns as f64 / 1e3,
                        l.bridged_controller_hop.p99_ns as f64 / 1e3,
                        l.bridged_controller_hop.p999_ns as f64 / 1e3,
                        l.bridged_loop.p50_ns as f64 / 1e3,
                        l.bridged_loop.p99_ns as f64 / 1e3,
                        l.bridged_loop.p999_ns as f64 / 1e3,
                        l.deadline_misses,
                        l.ticks,
                        l.outcome,
                        l.direct.return_hop.p50_ns as f64 / 1e3,
                        l.direct.return_hop.p99_ns as f64 / 1e3,
                        l.direct.return_hop.p999_ns as f64 / 1e3,
                        shown(direct_to_zenoh.p50),
                        shown(direct_to_zenoh.p99),
                        l.direct.controller_hop.p50_ns as f64 / 1e3,
                        l.direct.controller_hop.p99_ns as f64 / 1e3,
                        l.direct.controller_hop.p999_ns as f64 / 1e3,
                        l.direct.whole_loop.p50_ns as f64 / 1e3,
                        l.direct.whole_loop.p99_ns as f64 / 1e3,
                        l.direct.whole_loop.p999_ns as f64 / 1e3,
                        l.direct.deadline_misses,
                        l.direct.ticks,
                        l.direct.outcome,
                    );
                    let stages = match &l.return_stages {
                        Some(s) => {
                            let row = |name: &str, p: &omnifuzz_bridge::process::RoundTrip| {
                                format!("    {name:<26}{:>8.1} {:>8.1}\n", p.p50_us, p.p99_us)
                            };
                            let sum = s.far_take.p50_us
                                + s.far_send.p50_us
                                + s.transit.p50_us
                                + s.near_publish.p50_us;
                            // The rest is a difference of medians, which do not add: an
                            // estimate of the plant's own take, not a measurement.
                            format!(
                                "  the return hop taken apart (µs)  p50      p99\n{}{}{}{}    {:<26}{:>8.1}\n",
                                row("controller → far bridge", &s.far_take),
                                row("far bridge → zenoh put", &s.far_send),
                                row("zenoh put → near callback", &s.transit),
                                row("callback → published", &s.near_publish),
                                "published → plant (≈ rest)",
                                l.bridged_return_hop.p50_ns as f64 / 1e3 - sum,
                            )
                        }
                        None => String::new(),
                    };
                    // What authenticating the peer costs: the same measures over plain TCP.
                    let t = &l.insecure_tcp;
                    let us = |ns: u64| ns as f64 / 1e3;
                    let pair = |name: &str, tls: &LatencyStats, tcp: &LatencyStats| {
                        let r = Ratio::of(tls, tcp);
                        let rows = format!(
                            "    {name:<18} TLS {:>8.1} {:>8.1}   {:>6.2}× {:>6.2}×\n    {:<18} TCP {:>8.1} {:>8.1}\n",
                            us(tls.p50_ns),
                            us(tls.p99_ns),
                            shown(r.p50),
                            shown(r.p99),
                            "",
                            us(tcp.p50_ns),
                            us(tcp.p99_ns),
                        );
                        (rows, r)
                    };
                    let (one_way, tls_over_tcp) = pair("zenoh one-way", &l.zenoh_one_way, &t.zenoh_one_way);
                    let (hop, bridged_tls_over_tcp) =
                        pair("bridged return hop", &l.bridged_return_hop, &t.bridged_return_hop);
                    let security = format!(
                        "  mutual TLS (QUIC) against plain TCP (µs)  p50      p99   TLS/TCP p50  p99\n{one_way}{hop}    (the TCP loop: {} misses)\n",
                        t.deadline_misses
                    );
                    omnifuzz_launcher::output::print(&table)?;
                    omnifuzz_launcher::output::print(&stages)?;
                    omnifuzz_launcher::output::print(&security)?;
                    text.push_str(&table);
                    text.push_str(&stages);
                    text.push_str(&security);
                    r.ratios.insert("zenoh_one_way_tls/zenoh_one_way_tcp".into(), tls_over_tcp);
                    r.ratios
                        .insert("bridged_return_hop_tls/bridged_return_hop_tcp".into(), bridged_tls_over_tcp);
                    r.ratios.insert("bridged_return_hop/zenoh_one_way".into(), to_zenoh);
                    r.ratios.insert("bridged_return_hop/zenoh_one_way_callback".into(), to_callback);
                    r.ratios.insert("direct_return_hop/zenoh_one_way".into(), direct_to_zenoh);
                    r.ratios.insert(
                        "bridged_return_hop/raw_hop".into(),
                        Ratio::of(&l.bridged_return_hop, &r.raw_hop),
                    );
                    r.link = Some(l);
                }
                Phase::Loop => {
                    let loop_dir = dir.join("loop");
                    let phase = rig::LoopPhase {
                        scenario: &o.scenario,
                        seed: o.seed,
                        placement: o.placement,
                        realtime: &o.realtime,
                        rate_hz: rate,
                        duration_s: o.duration_s,
                    };
                    let rig =
                        rig::loop_rig(&phase, loop_dir.clone(), phase_namespace(&namespace, "loop", rate));
                    let summary = omnifuzz_launcher::run(&rig.options()?, &omnifuzz_launcher::NoProducts)?;
                    let t = &summary.timing;
                    r.whole_loop = t.whole_loop;
                    r.estimator_hop = t.estimator_hop;
                    r.controller_hop = t.controller_hop;
                    r.return_hop = t.return_hop;
                    r.tick_lateness = t.tick_lateness;
                    r.deadline_misses = summary.deadline_misses;
                    r.loop_ticks = summary.ticks;
                    r.miss_rate = summary.deadline_misses as f64 / summary.ticks.max(1) as f64;
                    r.loop_outcome = Some(summary.sim.outcome.name().to_string());
                    r.late_commands = summary.late_commands;
                    r.tick_overruns = summary.tick_overruns;
                    r.skipped_periods = summary.skipped_periods;
                    r.rejected_messages = summary.rejected_messages;
                    r.dropped_log_records = summary.dropped_log_records;
                    for hop in Hop::ALL {
                        let src = loop_dir.join(format!("latency-{}.hgrm", hop.name()));
                        std::fs::copy(&src, dir.join(format!("{}.hgrm", hop.name())))
                            .with_context(|| format!("cannot copy {}", src.display()))?;
                    }
                    for (role, p) in summary.processes.iter() {
                        if let Some(p) = p {
                            r.processes.insert(role.name().into(), p.clone());
                        }
                    }
                }
            }
            let c = Snapshot::take().conditions_since(&before, &name.replace(' ', "_"));
            for n in &c.notes {
                omnifuzz_launcher::note!("  warning: {name} at {rate} Hz ran on a busy machine: {n}");
            }
            r.clean &= c.clean;
            r.conditions.push(c);
        }
        for (hop, s) in [
            ("estimator_hop", r.estimator_hop),
            ("controller_hop", r.controller_hop),
            ("return_hop", r.return_hop),
        ] {
            r.ratios.insert(format!("{hop}/raw_hop"), Ratio::of(&s, &r.raw_hop));
        }
        r.ratios.insert("tick_lateness/timer_floor".into(), Ratio::of(&r.tick_lateness, &r.timer_floor));
        r.ratios.insert("loop/raw_ring".into(), Ratio::of(&r.whole_loop, &r.raw_ring));
        let table = rate_table(&r);
        omnifuzz_launcher::output::print(&table)?;
        text.push_str(&table);
        if o.plots {
            plots::percentiles(&dir, rate)?;
        }
        results.push(r);
        if stop.requested() {
            break 'rates;
        }
    }
    // A phase a stop request cut short ended early, and the phases after it never ran:
    // what was measured is kept, marked, and the command exits as stopped.
    let interrupted = stop.signal().map(|s| {
        let why = format!(
            "interrupted by signal {s} after {:.1} s: the benchmark stopped before it was done, and what is here is what had run",
            started.elapsed().as_secs_f64()
        );
        omnifuzz_launcher::note!("{why}");
        text.push_str(&format!("INTERRUPTED: {why}\n"));
        (s, why)
    });
    let highest = results
        .iter()
        .filter(|r| r.loop_ticks > 0 && r.miss_rate < MISS_RATE_LIMIT)
        .map(|r| r.rate_hz)
        .fold(None, |a: Option<f64>, b| Some(a.map_or(b, |a| a.max(b))));
    let clean = results.iter().all(|r| r.clean);
    let report = BenchReport {
        context,
        machine,
        settings: Settings {
            rates: o.rates.clone(),
            duration_s: o.duration_s,
            scenario: o.scenario.clone(),
            placement: describe_cpus(&cpus),
            fifo_priority: o.realtime.fifo,
            mlockall: !o.realtime.no_mlock,
            spin: o.realtime.spin,
            phases,
        },
        highest_rate_below_0_1pct_misses: highest,
        clean,
        elapsed_s: started.elapsed().as_secs_f64(),
        rates: results,
        interrupted: interrupted.is_some(),
        interrupted_by: interrupted.as_ref().map(|(s, _)| *s),
        interrupted_why: interrupted.map(|(_, why)| why),
    };
    let footer = summary_text(&report);
    omnifuzz_launcher::output::print(&footer)?;
    text.push_str(&footer);
    if o.plots
        && report.rates.iter().any(|r| r.loop_ticks > 0 || r.timer_floor_ticks > 0 || r.raw_ring_ticks > 0)
    {
        plots::misses(&o.out, &report.rates)?;
    }
    let p = o.out.join("bench.json");
    std::fs::write(&p, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("cannot write {}", p.display()))?;
    let p = o.out.join("bench.txt");
    std::fs::write(&p, &text).with_context(|| format!("cannot write {}", p.display()))?;
    let images = if o.plots { crate::html::pngs_in(&o.out) } else { Vec::new() };
    let summary = serde_json::to_value(&report)?;
    crate::html::Page { title: "bench", text: &text, summary: &summary, images: &images }.write(&o.out)?;
    omnifuzz_launcher::output::print(&format!(
        "wrote {} (bench.json, bench.txt, <rate>hz/*.hgrm{}, report.html)\n",
        o.out.display(),
        if o.plots { ", plots" } else { "" }
    ))?;
    Ok(report)
}

/// A phase's result, `None` if a stop request cut it short (its error is that stop, not a
/// failure: the report says the bench was interrupted).
fn cut_short<T>(result: anyhow::Result<T>, stop: &Termination) -> anyhow::Result<Option<T>> {
    match result {
        Err(_) if stop.requested() => Ok(None),
        r => r.map(Some),
    }
}

/// The services' namespace of one phase at one rate: `<prefix>-<what>-<rate>`, the
/// rate's `.` as `_` (a namespace allows no dot).
pub fn phase_namespace(prefix: &str, what: &str, rate: f64) -> String {
    format!("{prefix}-{what}-{}", rate_label(rate).replace('.', "_"))
}

/// `1000` for 1000 Hz, `2500.5` for 2500.5 Hz: the per-rate directory names.
pub fn rate_label(rate: f64) -> String {
    if rate.fract() == 0.0 { format!("{rate:.0}") } else { format!("{rate}") }
}
