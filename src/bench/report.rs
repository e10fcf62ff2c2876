//! What a benchmark found: the per-rate results and `bench.json`'s shape, and the tables
//! printed (and written to `bench.txt`) from them.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use omnifuzz_common::latency::LatencyStats;
use serde::Serialize;

use super::Phase;
use super::machine::{Conditions, Machine};
use omnifuzz_launcher::{ProcessInfo, RealtimeOptions};

/// `p / q` at each percentile (None where the floor is zero or absent).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Ratio {
    /// At the median.
    pub p50: Option<f64>,
    /// At the 90th percentile.
    pub p90: Option<f64>,
    /// At the 99th percentile.
    pub p99: Option<f64>,
    /// At the 99.9th percentile.
    pub p999: Option<f64>,
    /// At the 99.99th percentile.
    pub p9999: Option<f64>,
    /// At the maximum.
    pub max: Option<f64>,
}

impl Ratio {
    /// `p / q`, percentile by percentile.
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
    /// The loop rate, Hz.
    pub rate_hz: f64,
    /// Its period, ns.
    pub period_ns: u64,
    /// Loop ticks whose command was not in by the tick.
    pub deadline_misses: u64,
    /// Ticks the loop ran.
    pub loop_ticks: u64,
    /// `deadline_misses / loop_ticks`.
    pub miss_rate: f64,
    /// Timer-floor wake-ups one period or more late: ticks any loop would have missed.
    pub timer_floor_late_periods: u64,
    /// Ticks the timer floor ran.
    pub timer_floor_ticks: u64,
    /// `timer_floor_late_periods / timer_floor_ticks`.
    pub timer_floor_late_rate: f64,
    /// Deadlines the floor skipped after its late wake-ups.
    pub timer_floor_skipped_periods: u64,
    /// The loop's own late wake-ups (a period or more, as the floor's are counted) and the
    /// periods skipped after them.
    pub tick_overruns: u64,
    /// Periods skipped after them.
    pub skipped_periods: u64,
    /// How late the floor's thread woke.
    pub timer_floor: LatencyStats,
    /// A bare iceoryx2 hop.
    pub raw_hop: LatencyStats,
    /// The raw ring: frame published → command back, three processes doing nothing else.
    pub raw_ring: LatencyStats,
    /// Ticks the raw ring ran.
    pub raw_ring_ticks: u64,
    /// Its ticks whose command had not come back (counted as the loop's misses are).
    pub raw_ring_misses: u64,
    /// `raw_ring_misses / raw_ring_ticks`: the miss rate of a loop that does no work.
    pub raw_ring_miss_rate: f64,
    /// Its ticks woken a period or more late.
    pub raw_ring_late_ticks: u64,
    /// The deadlines it skipped after them.
    pub raw_ring_skipped_periods: u64,
    /// The loop, frame published to command taken.
    #[serde(rename = "loop")]
    pub whole_loop: LatencyStats,
    /// Frame published to estimate published.
    pub estimator_hop: LatencyStats,
    /// Estimate published to command published.
    pub controller_hop: LatencyStats,
    /// Command published to command taken.
    pub return_hop: LatencyStats,
    /// How late the loop's plant woke for its ticks.
    pub tick_lateness: LatencyStats,
    /// `estimator_hop/raw_hop`, …, `tick_lateness/timer_floor`.
    pub ratios: BTreeMap<String, Ratio>,
    /// How the loop's run ended ("stopped" when the duration was up).
    pub loop_outcome: Option<String>,
    /// The `link` phase: the loop split over zenoh beside zenoh's own ping-pong.
    #[cfg(feature = "zenoh")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link: Option<super::link::LinkResult>,
    /// Commands that came after their deadline.
    pub late_commands: u64,
    /// Messages the loop's processes rejected.
    pub rejected_messages: u64,
    /// Log rows the plant dropped.
    pub dropped_log_records: u64,
    /// Per process (timer_floor, rawhop_sender, rawhop_receiver, plant, estimator,
    /// controller): where it ran, what the OS granted, what it cost over its window.
    pub processes: BTreeMap<String, ProcessInfo>,
    /// What else the machine did in each phase.
    pub conditions: Vec<Conditions>,
    /// False when a phase was contended (see `conditions`).
    pub clean: bool,
}

/// The settings a benchmark ran with.
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    /// The rates measured, Hz.
    pub rates: Vec<f64>,
    /// Seconds per phase.
    pub duration_s: f64,
    /// The loop's scenario.
    pub scenario: String,
    /// Where the processes ran.
    pub placement: String,
    /// SCHED_FIFO priority asked for.
    pub fifo_priority: Option<u8>,
    /// mlockall asked for.
    pub mlockall: bool,
    /// The processes that wait for messages busy-polled.
    pub spin: bool,
    /// The phases run at each rate.
    pub phases: Vec<Phase>,
}

/// `bench.json`.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// The command line, version, commit and start time (and the machine again).
    pub context: omnifuzz_launcher::meta::RunMeta,
    /// The machine.
    pub machine: Machine,
    /// The settings.
    pub settings: Settings,
    /// Per rate.
    pub rates: Vec<RateResult>,
    /// The highest rate whose loop missed fewer than 0.1% of its deadlines.
    pub highest_rate_below_0_1pct_misses: Option<f64>,
    /// Every phase of every rate ran on a quiet machine.
    pub clean: bool,
    /// Wall time of the whole benchmark, s.
    pub elapsed_s: f64,
    /// A stop request (SIGINT, SIGTERM) ended it before every phase of every rate had run
    /// its duration: the numbers are those of what ran.
    pub interrupted: bool,
    /// The signal that did.
    pub interrupted_by: Option<i32>,
    /// What that means, in words.
    pub interrupted_why: Option<String>,
}

pub(super) fn machine_header(m: &Machine, placement: &str, rt: &RealtimeOptions) -> String {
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
        if rt.spin { "waiting processes busy-poll" } else { "waiting processes sleep on events" },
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
        ("raw ring", r.raw_ring),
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
    if r.raw_ring_ticks > 0 {
        let _ = writeln!(
            s,
            "  raw ring deadline misses: {} of {} ticks ({:.4}%); ticks woken ≥ 1 period late: {} ({} periods skipped)",
            r.raw_ring_misses,
            r.raw_ring_ticks,
            100.0 * r.raw_ring_miss_rate,
            r.raw_ring_late_ticks,
            r.raw_ring_skipped_periods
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
            "  {:<18} {:>6} {:>8} {:>9} {:>8} {:>8} {:>10}  SCHED_FIFO / mlockall",
            "process", "CPUs", "CPU s", "RSS MiB", "minflt", "majflt", "invol.csw"
        );
        for (name, p) in &r.processes {
            let w = &p.usage.window;
            let _ = writeln!(
                s,
                "  {name:<18} {:>6} {:>8.3} {:>9.1} {:>8} {:>8} {:>10}  {} / {}",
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

pub(super) fn summary_text(b: &BenchReport) -> String {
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
            let _ = write!(
                s,
                "  {} Hz: loop misses {:.4}% vs timer floor ≥1-period-late {:.4}% ({verdict} the floor)",
                r.rate_hz,
                100.0 * r.miss_rate,
                100.0 * r.timer_floor_late_rate
            );
            if r.raw_ring_ticks > 0 {
                let _ = write!(s, "; raw ring {:.4}%", 100.0 * r.raw_ring_miss_rate);
                if r.raw_ring_miss_rate > r.timer_floor_late_rate && r.miss_rate <= r.raw_ring_miss_rate {
                    let _ = write!(s, " (three bare processes miss as often: the platform's limit)");
                }
            }
            let _ = writeln!(s);
        }
    }
    if !b.clean {
        let _ = writeln!(s, "** some phases ran on a busy machine: see the per-rate warnings **");
    }
    s
}
