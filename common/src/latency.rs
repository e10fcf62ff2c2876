//! Latency distributions: the loop's [`Hop`]s, percentile summaries (the `timing` object
//! of `summary.json`) and HdrHistogram's percentile-distribution text format (`.hgrm`).
//!
//! The plant measures every cycle's hops from the timestamps the messages carry
//! (`docs/protocol.md`): one histogram per [`Hop`], pre-sized, so recording never
//! allocates.
//!
//! ```
//! use omnifuzz_common::latency::{Hop, HopHistograms};
//! let mut h = HopHistograms::new();
//! h.record(Hop::Loop, 42_000);
//! let timing = h.timing();
//! assert_eq!(timing[Hop::Loop].samples, 1);
//! assert_eq!(Hop::Loop.name(), "loop");
//! assert_eq!(Hop::ALL.len(), 5);
//! ```

use std::fmt::Write as _;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

/// A fixed-range histogram of nanoseconds (1 ns … 100 s, 3 significant digits). Its
/// buckets are allocated here, once; recording never allocates.
pub fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("static bounds are valid")
}

/// Records a value, clamped into the histogram's range (0 → 1 ns; beyond → the top).
pub fn record(h: &mut Histogram<u64>, ns: u64) {
    let _ = h.record(ns.clamp(1, h.high()));
}

/// Percentiles of one distribution, with its least value, mean and standard deviation, ns.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LatencyStats {
    /// Least value.
    #[serde(default)]
    pub min_ns: u64,
    /// Mean (HdrHistogram's, from the recorded buckets).
    #[serde(default)]
    pub mean_ns: f64,
    /// Standard deviation (likewise).
    #[serde(default)]
    pub stddev_ns: f64,
    /// Median.
    pub p50_ns: u64,
    /// 90th percentile.
    pub p90_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// 99.99th percentile.
    pub p9999_ns: u64,
    /// Largest value.
    pub max_ns: u64,
    /// Number of values.
    pub samples: u64,
}

impl LatencyStats {
    /// The percentiles of a histogram (all zero if it is empty).
    pub fn of(h: &Histogram<u64>) -> LatencyStats {
        if h.is_empty() {
            return LatencyStats::default();
        }
        LatencyStats {
            min_ns: h.min(),
            mean_ns: h.mean(),
            stddev_ns: h.stdev(),
            p50_ns: h.value_at_quantile(0.5),
            p90_ns: h.value_at_quantile(0.9),
            p99_ns: h.value_at_quantile(0.99),
            p999_ns: h.value_at_quantile(0.999),
            p9999_ns: h.value_at_quantile(0.9999),
            max_ns: h.max(),
            samples: h.len(),
        }
    }
}

/// One measured stretch of a cycle, as the plant computes it from the message stamps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Hop {
    /// Frame published → estimate published.
    EstimatorHop,
    /// Estimate published → command published.
    ControllerHop,
    /// Command published → command taken by the plant.
    ReturnHop,
    /// Frame published → command taken: the whole loop.
    Loop,
    /// How late the plant woke for its tick (realtime only).
    TickLateness,
}

impl Hop {
    /// Every hop, in `summary.json`'s order.
    pub const ALL: [Hop; 5] =
        [Hop::EstimatorHop, Hop::ControllerHop, Hop::ReturnHop, Hop::Loop, Hop::TickLateness];

    /// Its key in `summary.json` and `bench.json`, and its `.hgrm` file's stem.
    pub fn name(self) -> &'static str {
        match self {
            Hop::EstimatorHop => "estimator_hop",
            Hop::ControllerHop => "controller_hop",
            Hop::ReturnHop => "return_hop",
            Hop::Loop => "loop",
            Hop::TickLateness => "tick_lateness",
        }
    }

    /// How a person reads it ("controller hop").
    pub fn label(self) -> &'static str {
        match self {
            Hop::EstimatorHop => "estimator hop",
            Hop::ControllerHop => "controller hop",
            Hop::ReturnHop => "return hop",
            Hop::Loop => "whole loop",
            Hop::TickLateness => "tick lateness",
        }
    }

    /// What it measures, in a few words (the terminal's latency table says it beside each
    /// row, so nobody has to look the hops up).
    pub fn meaning(self) -> &'static str {
        match self {
            Hop::EstimatorHop => "frame sent → its estimate sent",
            Hop::ControllerHop => "estimate sent → its command sent",
            Hop::ReturnHop => "command sent → the plant took it",
            Hop::Loop => "frame sent → its command taken",
            Hop::TickLateness => "how late the plant woke for a tick",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// The per-hop distributions of a run (`summary.json`'s `timing`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// [`Hop::EstimatorHop`].
    pub estimator_hop: LatencyStats,
    /// [`Hop::ControllerHop`].
    pub controller_hop: LatencyStats,
    /// [`Hop::ReturnHop`].
    pub return_hop: LatencyStats,
    /// [`Hop::Loop`].
    #[serde(rename = "loop")]
    pub whole_loop: LatencyStats,
    /// [`Hop::TickLateness`].
    pub tick_lateness: LatencyStats,
}

impl std::ops::Index<Hop> for Timing {
    type Output = LatencyStats;
    fn index(&self, hop: Hop) -> &LatencyStats {
        match hop {
            Hop::EstimatorHop => &self.estimator_hop,
            Hop::ControllerHop => &self.controller_hop,
            Hop::ReturnHop => &self.return_hop,
            Hop::Loop => &self.whole_loop,
            Hop::TickLateness => &self.tick_lateness,
        }
    }
}

impl std::ops::IndexMut<Hop> for Timing {
    fn index_mut(&mut self, hop: Hop) -> &mut LatencyStats {
        match hop {
            Hop::EstimatorHop => &mut self.estimator_hop,
            Hop::ControllerHop => &mut self.controller_hop,
            Hop::ReturnHop => &mut self.return_hop,
            Hop::Loop => &mut self.whole_loop,
            Hop::TickLateness => &mut self.tick_lateness,
        }
    }
}

/// One histogram per [`Hop`].
#[derive(Debug, Clone)]
pub struct HopHistograms([Histogram<u64>; 5]);

impl Default for HopHistograms {
    fn default() -> Self {
        HopHistograms::new()
    }
}

impl HopHistograms {
    /// Empty histograms (allocated here, once).
    pub fn new() -> HopHistograms {
        HopHistograms(std::array::from_fn(|_| histogram()))
    }

    /// Records one value of `hop`.
    pub fn record(&mut self, hop: Hop, ns: u64) {
        record(&mut self.0[hop.index()], ns);
    }

    /// The histogram of `hop`.
    pub fn get(&self, hop: Hop) -> &Histogram<u64> {
        &self.0[hop.index()]
    }

    /// Records what one tick of `timing.csv` measured: its lateness (if clocked) and the
    /// hops of the frame it judged (if answered).
    pub fn record_tick(&mut self, t: &crate::record::TickRecord) {
        if let Some(l) = t.late_ns {
            self.record(Hop::TickLateness, l);
        }
        if let Some(h) = t.hops_ns {
            for (hop, v) in
                [Hop::EstimatorHop, Hop::ControllerHop, Hop::ReturnHop, Hop::Loop].into_iter().zip(h)
            {
                self.record(hop, v);
            }
        }
    }

    /// Empties every histogram (keeping its storage).
    pub fn reset(&mut self) {
        self.0.iter_mut().for_each(Histogram::reset);
    }

    /// The percentiles of every hop.
    pub fn timing(&self) -> Timing {
        let mut t = Timing::default();
        for hop in Hop::ALL {
            t[hop] = LatencyStats::of(self.get(hop));
        }
        t
    }
}

/// HdrHistogram's `outputPercentileDistribution` text, values in microseconds.
pub fn to_hgrm(h: &Histogram<u64>) -> String {
    let mut s = String::new();
    let _ =
        writeln!(s, "{:>12} {:>14} {:>10} {:>14}\n", "Value", "Percentile", "TotalCount", "1/(1-Percentile)");
    for (value_ns, percentile, total) in java_percentiles(h) {
        let (value, q) = (java_fixed(value_ns as f64 / 1000.0, 3), percentile / 100.0);
        if percentile < 100.0 {
            let tail = java_fixed(1.0 / (1.0 - q), 2);
            let _ = writeln!(s, "{value:>12} {:>14} {total:>10} {tail:>14}", java_fixed(q, 12));
        } else {
            let _ = writeln!(s, "{value:>12} {:>14} {total:>10}", java_fixed(q, 12));
        }
    }
    let _ = writeln!(
        s,
        "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]",
        h.mean() / 1000.0,
        h.stdev() / 1000.0
    );
    let _ = writeln!(s, "#[Max     = {:>12.3}, Total count    = {:>12}]", h.max() as f64 / 1000.0, h.len());
    // HdrHistogram's own footer: SubBuckets is the sub-bucket count per bucket (2048 at 3
    // significant digits: the next power of two above 2·10^digits), not a count of values.
    let sub_buckets = (2 * 10u64.pow(u32::from(h.sigfig()))).next_power_of_two();
    let _ = writeln!(s, "#[Buckets = {:>12}, SubBuckets     = {:>12}]", h.buckets(), sub_buckets);
    s
}

/// The rows of HdrHistogram's Java `outputPercentileDistribution` at 5 ticks per half
/// distance: `(value, percentile level in %, cumulative count)`, walked over the recorded
/// values exactly as Java's `PercentileIterator` walks them — a level is reached when the
/// count so far is at least that share of the total, compared in doubles as Java does (the
/// Rust crate's quantile iterator steps one bucket further when a level falls exactly on a
/// count), and the last row is the maximum at 100 %.
fn java_percentiles(h: &Histogram<u64>) -> Vec<(u64, f64, u64)> {
    let total = h.len();
    let mut rows = Vec::new();
    if total == 0 {
        return rows;
    }
    let mut level = 0.0f64;
    let mut so_far = 0u64;
    let mut last_value = 0;
    for v in h.iter_recorded() {
        so_far += v.count_at_value();
        last_value = v.value_iterated_to();
        // At the last recorded value Java emits one level, then the 100 % row.
        while (100.0 * so_far as f64) / total as f64 >= level {
            rows.push((last_value, level, so_far));
            let ticks = 5 * 2f64.powi(((100.0 / (100.0 - level)).ln() / 2f64.ln()) as i32 + 1) as u64;
            level += 100.0 / ticks as f64;
            if so_far >= total {
                break;
            }
        }
    }
    rows.push((last_value, 100.0, so_far));
    rows
}

/// `x` with `decimals` digits as Java's `%.Nf` writes it: the shortest decimal that reads
/// back as the double (what `Double.toString` gives), rounded half up. Rust rounds the
/// double's exact binary value instead, and the two differ when the shortest form ends in
/// a 5 just past the last digit — a percentile level such as 0.9997802734375 at 12.
fn java_fixed(x: f64, decimals: usize) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    // Display never uses an exponent, and writes the shortest round-trip digits.
    let shortest = format!("{}", x.abs());
    let (int, frac) = shortest.split_once('.').unwrap_or((&shortest, ""));
    let padded = format!("{frac:0<decimals$}");
    let mut digits: Vec<u8> = int.bytes().chain(padded.bytes().take(decimals)).map(|b| b - b'0').collect();
    if frac.as_bytes().get(decimals).is_some_and(|d| *d >= b'5') {
        let mut i = digits.len();
        loop {
            if i == 0 {
                digits.insert(0, 1);
                break;
            }
            i -= 1;
            if digits[i] == 9 {
                digits[i] = 0;
            } else {
                digits[i] += 1;
                break;
            }
        }
    }
    let split = digits.len() - decimals;
    let text: String = digits.iter().map(|d| char::from(b'0' + d)).collect();
    let (i, f) = text.split_at(split);
    let sign = if x.is_sign_negative() && digits.iter().any(|d| *d != 0) { "-" } else { "" };
    if decimals == 0 { format!("{sign}{i}") } else { format!("{sign}{i}.{f}") }
}

/// Reads `(value µs, percentile)` points back from `.hgrm` text (for plotting).
pub fn parse_hgrm(text: &str) -> Vec<(f64, f64)> {
    text.lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            let v = it.next()?.parse::<f64>().ok()?;
            let q = it.next()?.parse::<f64>().ok()?;
            Some((v, q))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hgrm_round_trips_its_points_and_percentiles_are_ordered() {
        let mut h = histogram();
        for i in 1..=10_000u64 {
            record(&mut h, i * 1000);
        }
        let s = LatencyStats::of(&h);
        assert!(s.p50_ns <= s.p90_ns && s.p90_ns <= s.p99_ns && s.p99_ns <= s.max_ns);
        assert!((s.p50_ns as f64 - 5e6).abs() < 5e6 * 0.002);
        let pts = parse_hgrm(&to_hgrm(&h));
        assert!(pts.len() > 20);
        assert!(pts.windows(2).all(|w| w[0].1 <= w[1].1));
        assert!((pts.last().unwrap().0 - 10_000.0).abs() < 10.0);
        // The footer reads as HdrHistogram's: 2048 sub-buckets at 3 significant digits,
        // whatever was recorded.
        assert!(to_hgrm(&h).ends_with(&format!("SubBuckets     = {:>12}]\n", 2048)), "{}", to_hgrm(&h));
        // TotalCount counts every value up to the row's: it never falls and ends at the total.
        let totals: Vec<u64> =
            to_hgrm(&h).lines().filter_map(|l| l.split_whitespace().nth(2)?.parse().ok()).collect();
        assert!(totals.windows(2).all(|w| w[0] <= w[1]) && totals.last() == Some(&10_000), "{totals:?}");
        // A level that falls exactly on a count (75 % of 8 = 6) is reached at that count, as
        // Java's iterator reaches it: the 6th value, not the 7th.
        let mut h = histogram();
        for i in 1..=8u64 {
            record(&mut h, i * 1_000_000);
        }
        // Ties round half up, as Java's Formatter rounds them.
        assert_eq!(java_fixed(0.9997802734375, 12), "0.999780273438");
        assert_eq!(java_fixed(2.5, 0), "3");
        assert_eq!(java_fixed(9.9996, 3), "10.000");
        assert_eq!(java_fixed(51.359, 3), "51.359");
        assert_eq!(java_fixed(0.0, 12), "0.000000000000");
        let p75 = java_percentiles(&h).into_iter().find(|r| r.1 == 75.0).unwrap();
        assert_eq!((h.highest_equivalent(p75.0), p75.2), (h.highest_equivalent(6_000_000), 6));
    }
}
