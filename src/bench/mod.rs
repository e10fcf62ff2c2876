//! `omnifuzz bench`: the loop's timing against the two floors under it, side by side in
//! one invocation, at each of several rates.
//!
//! Per rate, three phases run one after the other with the same placement, scheduling
//! and memory locking: the [`timer_floor`] (how late this OS wakes a periodic thread),
//! the [`raw_hop`] (a bare iceoryx2 hop between two processes) and the real three-process
//! loop (`omnifuzz run`, realtime mode, the `bench` scenario that keeps the robot moving).
//! The ratios between them are what a benchmark here can honestly claim: these VMs are
//! not PREEMPT_RT and are shared, so absolute numbers move from run to run, ratios
//! measured minutes apart much less. Each phase also records what else the machine was
//! doing ([`machine::Conditions`]); a contended phase is flagged in the tables and in
//! `bench.json`.
//!
//! Results: `bench.json` (everything), `bench.txt` (the printed tables), and per rate a
//! directory `<rate>hz/` with one `.hgrm` per distribution, `percentiles.png`, the raw
//! hop's reports and the loop's run directory; `misses.png` over all rates.

pub mod machine;
pub mod raw_hop;
pub mod timer_floor;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, bail};
use omnifuzz_common::latency::{self, LatencyStats};
use omnifuzz_common::realtime::{RealtimeRequest, RealtimeStatus, format_cpu_list};
use omnifuzz_common::rusage::ProcessUsage;
use omnifuzz_common::signals::Termination;
use serde::Serialize;

use crate::launcher::{Placement, ProcessInfo, RealtimeOptions, RunOptions, assign_cpus, describe_cpus};
use machine::{Conditions, Machine, Snapshot};

/// The phases a benchmark can run at each rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Phase {
    TimerFloor,
    RawHop,
    Loop,
}

/// What to benchmark.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    pub rates: Vec<f64>,
    /// Seconds per phase and rate.
    pub duration_s: f64,
    pub out: PathBuf,
    pub scenario: String,
    pub seed: Option<u64>,
    pub placement: Placement,
    pub realtime: RealtimeOptions,
    pub phases: Vec<Phase>,
    pub namespace: Option<String>,
    pub plots: bool,
}

/// The miss rate a loop must stay under to count as holding a rate.
pub const MISS_RATE_LIMIT: f64 = 0.001;

/// `p / q` at each percentile (None where the floor is zero or absent).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Ratio {
    pub p50: Option<f64>,
    pub p90: Option<f64>,
    pub p99: Option<f64>,
    pub p999: Option<f64>,
    pub p9999: Option<f64>,
    pub max: Option<f64>,
}

impl Ratio {
    pub fn of(p: &LatencyStats, q: &LatencyStats) -> Ratio {
        let r = |a: u64, b: u64| (p.samples > 0 && q.samples > 0 && b > 0).then(|| a as f64 / b as f64);
        Ratio {
            p50: r(p.p50_ns, q.p50_ns),
            p90: r(p.p90_ns, q.p90_ns),
            p99: r(p.p99_ns, q.p99_ns),
            p999: r(p.p999_ns, q.p999_ns),
            p9999: r(p.p9999_ns, q.p9999_ns),
            max: r(p.max_ns, q.max_ns),
        }
    }
}

/// All figures of one rate.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RateResult {
    pub rate_hz: f64,
    pub period_ns: u64,
    /// Loop ticks whose command was not in by the tick.
    pub deadline_misses: u64,
    pub loop_ticks: u64,
    pub miss_rate: f64,
    /// Timer-floor wake-ups one period or more late: ticks any loop would have missed.
    pub timer_floor_late_periods: u64,
    pub timer_floor_ticks: u64,
    pub timer_floor_late_rate: f64,
    pub timer_floor_skipped_periods: u64,
    /// The loop's own late wake-ups (a period or more, as the floor's are counted) and the
    /// periods skipped after them.
    pub tick_overruns: u64,
    pub skipped_periods: u64,
    pub timer_floor: LatencyStats,
    pub raw_hop: LatencyStats,
    #[serde(rename = "loop")]
    pub whole_loop: LatencyStats,
    pub estimator_hop: LatencyStats,
    pub controller_hop: LatencyStats,
    pub return_hop: LatencyStats,
    pub tick_lateness: LatencyStats,
    /// `estimator_hop/raw_hop`, …, `tick_lateness/timer_floor`.
    pub ratios: BTreeMap<String, Ratio>,
    /// How the loop's run ended ("stopped" when the duration was up).
    pub loop_outcome: Option<String>,
    pub late_commands: u64,
    pub rejected_messages: u64,
    pub dropped_log_records: u64,
    /// Per process (timer_floor, rawhop_sender, rawhop_receiver, plant, estimator,
    /// controller): where it ran, what the OS granted, what it cost over its window.
    pub processes: BTreeMap<String, ProcessInfo>,
    pub conditions: Vec<Conditions>,
    /// False when a phase was contended (see `conditions`).
    pub clean: bool,
}

/// The settings a benchmark ran with.
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    pub rates: Vec<f64>,
    pub duration_s: f64,
    pub scenario: String,
    pub placement: String,
    pub fifo_priority: Option<u8>,
    pub mlockall: bool,
    pub spin: bool,
    pub phases: Vec<Phase>,
}

/// `bench.json`.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub machine: Machine,
    pub settings: Settings,
    pub rates: Vec<RateResult>,
    /// The highest rate whose loop missed fewer than 0.1% of its deadlines.
    pub highest_rate_below_0_1pct_misses: Option<f64>,
    /// Every phase of every rate ran on a quiet machine.
    pub clean: bool,
    pub elapsed_s: f64,
}

fn info(cpus: &Option<Vec<usize>>, realtime: RealtimeStatus, usage: ProcessUsage) -> ProcessInfo {
    ProcessInfo { cpus: cpus.as_deref().map(format_cpu_list).unwrap_or_default(), realtime, usage }
}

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
        eprintln!("warning: {w}");
    }
    // ROLES order: estimator, controller, plant.
    let (estimator_cpus, plant_cpus) = (cpus[0].clone(), cpus[2].clone());
    std::fs::create_dir_all(&o.out).with_context(|| format!("cannot create {}", o.out.display()))?;
    let namespace = o.namespace.clone().unwrap_or_else(|| format!("omnifuzz-bench-{}", std::process::id()));
    omnifuzz_common::ipc::check_namespace(&format!("{namespace}-loop-100000"))?;
    let stop = Termination::install()?;
    let machine = Machine::probe();
    let started = std::time::Instant::now();
    let mut phases = o.phases.clone();
    phases.sort();
    phases.dedup();
    let request = RealtimeRequest { fifo_priority: o.realtime.fifo, lock_memory: !o.realtime.no_mlock };
    let mut text = String::new();
    let header = machine_header(&machine, &describe_cpus(&cpus), &o.realtime);
    print!("{header}");
    text.push_str(&header);

    let total = o.rates.len() * phases.len();
    let mut step = 0;
    let mut results = Vec::new();
    for &rate in &o.rates {
        let dir = o.out.join(format!("{}hz", rate_label(rate)));
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let period_ns = (1e9 / rate).round() as u64;
        let mut r = RateResult { rate_hz: rate, period_ns, clean: true, ..Default::default() };
        let hgrm = |name: &str, h: &str| -> anyhow::Result<()> {
            let p = dir.join(format!("{name}.hgrm"));
            std::fs::write(&p, h).with_context(|| format!("cannot write {}", p.display()))
        };
        for &phase in &phases {
            step += 1;
            if stop.requested() {
                bail!("interrupted");
            }
            let name = match phase {
                Phase::TimerFloor => "timer floor",
                Phase::RawHop => "raw hop",
                Phase::Loop => "loop",
            };
            eprintln!("[{step}/{total}] {rate} Hz: {name}, {} s…", o.duration_s);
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
                    r.processes.insert("timer_floor".into(), info(&plant_cpus, f.realtime, f.usage));
                }
                Phase::RawHop => {
                    let h = raw_hop::measure(
                        &raw_hop::HopOptions {
                            namespace: format!("{namespace}-rawhop-{}", rate_label(rate).replace('.', "_")),
                            rate_hz: rate,
                            duration_s: o.duration_s,
                            sender_cpus: plant_cpus.clone(),
                            receiver_cpus: estimator_cpus.clone(),
                            fifo: o.realtime.fifo,
                            no_mlock: o.realtime.no_mlock,
                            spin: o.realtime.spin,
                            out: dir.clone(),
                        },
                        &stop,
                    )?;
                    r.raw_hop = h.receiver.latency;
                    r.processes
                        .insert("rawhop_sender".into(), info(&plant_cpus, h.sender.realtime, h.sender.usage));
                    r.processes.insert(
                        "rawhop_receiver".into(),
                        info(&estimator_cpus, h.receiver.realtime, h.receiver.usage),
                    );
                }
                Phase::Loop => {
                    let loop_dir = dir.join("loop");
                    let summary = crate::launcher::run(&RunOptions {
                        scenario: o.scenario.clone(),
                        mode: omnifuzz_plant::process::Mode::Realtime,
                        rate: Some(rate),
                        duration: Some(o.duration_s),
                        out: Some(loop_dir.clone()),
                        seed: o.seed,
                        namespace: Some(format!("{namespace}-loop-{}", rate_label(rate).replace('.', "_"))),
                        plots: false,
                        placement: o.placement,
                        kills: Vec::new(),
                        supervise: false,
                        resume: false,
                        chaos_s: None,
                        realtime: o.realtime.clone(),
                    })?;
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
                    for hop in omnifuzz_plant::process::HOPS {
                        let src = loop_dir.join(format!("latency-{hop}.hgrm"));
                        std::fs::copy(&src, dir.join(format!("{hop}.hgrm")))
                            .with_context(|| format!("cannot copy {}", src.display()))?;
                    }
                    let p = summary.processes;
                    r.processes.insert("plant".into(), p.plant);
                    r.processes.insert("estimator".into(), p.estimator);
                    r.processes.insert("controller".into(), p.controller);
                }
            }
            let c = Snapshot::take().conditions_since(&before, &name.replace(' ', "_"));
            for n in &c.notes {
                eprintln!("  warning: {name} at {rate} Hz ran on a busy machine: {n}");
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
        let table = rate_table(&r);
        print!("{table}");
        text.push_str(&table);
        if o.plots {
            crate::plot::bench::percentiles(&dir, rate)?;
        }
        results.push(r);
    }
    let highest = results
        .iter()
        .filter(|r| r.loop_ticks > 0 && r.miss_rate < MISS_RATE_LIMIT)
        .map(|r| r.rate_hz)
        .fold(None, |a: Option<f64>, b| Some(a.map_or(b, |a| a.max(b))));
    let clean = results.iter().all(|r| r.clean);
    let report = BenchReport {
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
    };
    let footer = summary_text(&report);
    print!("{footer}");
    text.push_str(&footer);
    if o.plots && report.rates.iter().any(|r| r.loop_ticks > 0 || r.timer_floor_ticks > 0) {
        crate::plot::bench::misses(&o.out, &report.rates)?;
    }
    let p = o.out.join("bench.json");
    std::fs::write(&p, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("cannot write {}", p.display()))?;
    let p = o.out.join("bench.txt");
    std::fs::write(&p, &text).with_context(|| format!("cannot write {}", p.display()))?;
    println!("wrote {} (bench.json, bench.txt, <rate>hz/*.hgrm, plots)", o.out.display());
    Ok(report)
}

/// `1000` for 1000 Hz, `2500.5` for 2500.5 Hz: the per-rate directory names.
pub fn rate_label(rate: f64) -> String {
    if rate.fract() == 0.0 { format!("{rate:.0}") } else { format!("{rate}") }
}

fn machine_header(m: &Machine, placement: &str, rt: &RealtimeOptions) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "machine: {} ({} CPUs{}), kernel {} ({}), clocksource {}",
        if m.cpu_model.is_empty() { "unknown CPU" } else { &m.cpu_model },
        m.cpus_online,
        if m.virtualized { ", virtualized" } else { "" },
        m.kernel,
        if m.preempt_rt { "PREEMPT_RT" } else { "not PREEMPT_RT" },
        if m.clocksource.is_empty() { "unknown" } else { &m.clocksource },
    );
    let _ = writeln!(
        s,
        "settings: {placement}; {}; mlockall {}; {}",
        match rt.fifo {
            Some(p) => format!("SCHED_FIFO {p} requested"),
            None => "SCHED_OTHER".into(),
        },
        if rt.no_mlock { "off" } else { "requested" },
        if rt.spin { "receivers busy-poll" } else { "receivers sleep on events" },
    );
    s
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

/// The table of one rate, as printed and written to `bench.txt`.
pub fn rate_table(r: &RateResult) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "\n{} Hz (period {:.1} µs){}",
        r.rate_hz,
        us(r.period_ns),
        if r.clean {
            ""
        } else {
            "  ** contended: see the warnings; read these numbers as an upper bound **"
        }
    );
    let _ = writeln!(
        s,
        "  {:<15} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "latency (µs)", "p50", "p90", "p99", "p99.9", "p99.99", "max", "samples"
    );
    for (name, v) in [
        ("timer floor", r.timer_floor),
        ("raw hop", r.raw_hop),
        ("estimator hop", r.estimator_hop),
        ("controller hop", r.controller_hop),
        ("return hop", r.return_hop),
        ("loop", r.whole_loop),
        ("tick lateness", r.tick_lateness),
    ] {
        if v.samples == 0 {
            let _ = writeln!(s, "  {name:<15} {:>9}", "—");
            continue;
        }
        let _ = writeln!(
            s,
            "  {name:<15} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9}",
            us(v.p50_ns),
            us(v.p90_ns),
            us(v.p99_ns),
            us(v.p999_ns),
            us(v.p9999_ns),
            us(v.max_ns),
            v.samples
        );
    }
    let _ = writeln!(
        s,
        "  {:<27} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "ratio", "p50", "p90", "p99", "p99.9", "p99.99", "max"
    );
    let f = |x: Option<f64>| x.map_or_else(|| "—".to_string(), |x| format!("{x:.2}×"));
    for (name, q) in &r.ratios {
        let _ = writeln!(
            s,
            "  {name:<27} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
            f(q.p50),
            f(q.p90),
            f(q.p99),
            f(q.p999),
            f(q.p9999),
            f(q.max)
        );
    }
    if r.loop_ticks > 0 {
        let _ = writeln!(
            s,
            "  loop deadline misses: {} of {} ticks ({:.4}%), late commands {}; ticks woken ≥ 1 period late: {} ({:.4}%, {} periods skipped)",
            r.deadline_misses,
            r.loop_ticks,
            100.0 * r.miss_rate,
            r.late_commands,
            r.tick_overruns,
            100.0 * r.tick_overruns as f64 / r.loop_ticks.max(1) as f64,
            r.skipped_periods
        );
    }
    if r.timer_floor_ticks > 0 {
        let _ = writeln!(
            s,
            "  timer floor wake-ups ≥ 1 period late: {} of {} ({:.4}%, {} periods skipped)",
            r.timer_floor_late_periods,
            r.timer_floor_ticks,
            100.0 * r.timer_floor_late_rate,
            r.timer_floor_skipped_periods
        );
    }
    if !r.processes.is_empty() {
        let _ = writeln!(
            s,
            "  {:<16} {:>6} {:>8} {:>9} {:>8} {:>8} {:>10}  SCHED_FIFO / mlockall",
            "process", "CPUs", "CPU s", "RSS MiB", "minflt", "majflt", "invol.csw"
        );
        for (name, p) in &r.processes {
            let w = &p.usage.window;
            let _ = writeln!(
                s,
                "  {name:<16} {:>6} {:>8.3} {:>9.1} {:>8} {:>8} {:>10}  {} / {}",
                p.cpus_ran(),
                w.cpu_s(),
                w.max_rss_kib as f64 / 1024.0,
                w.minor_faults,
                w.major_faults,
                w.involuntary_switches,
                p.realtime.fifo.describe(),
                p.realtime.mlockall.describe()
            );
        }
    }
    for c in &r.conditions {
        let _ = writeln!(
            s,
            "  {:<12} load {:.2} → {:.2}, other tasks {:.1}% of the CPUs, steal {:.1}%{}",
            c.phase,
            c.load_before[0],
            c.load_after[0],
            c.other_cpu_pct,
            c.steal_pct,
            if c.clean { "" } else { "  ** contended **" }
        );
    }
    s
}

fn summary_text(b: &BenchReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s);
    let measured: Vec<&RateResult> = b.rates.iter().filter(|r| r.loop_ticks > 0).collect();
    if !measured.is_empty() {
        match b.highest_rate_below_0_1pct_misses {
            Some(r) => {
                let _ = writeln!(s, "highest rate with loop misses below 0.1%: {r} Hz");
            }
            None => {
                let _ = writeln!(s, "no rate kept the loop's misses below 0.1%");
            }
        }
        for r in measured.iter().filter(|r| r.timer_floor_ticks > 0) {
            let verdict = if r.miss_rate <= r.timer_floor_late_rate { "within" } else { "above" };
            let _ = writeln!(
                s,
                "  {} Hz: loop misses {:.4}% vs timer floor ≥1-period-late {:.4}% ({verdict} the floor)",
                r.rate_hz,
                100.0 * r.miss_rate,
                100.0 * r.timer_floor_late_rate
            );
        }
    }
    if !b.clean {
        let _ = writeln!(s, "** some phases ran on a busy machine: see the per-rate warnings **");
    }
    s
}
