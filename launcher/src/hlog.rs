//! `latency.hlog`: the run's latencies as HdrHistogram's interval log — one histogram per
//! hop per second of the run — so a stall can be placed in time (the percentile files and
//! `summary.json` say only that it happened). The format is the Java `HistogramLogWriter`'s
//! (V2 deflate-compressed, base64), so `HistogramLogProcessor`, HdrHistogram's plotters and
//! the Rust reader read it; each interval is tagged with its hop (`loop`, `tick_lateness`…)
//! and its timestamp is seconds since the run's first tick.

use std::io::Write;
use std::path::Path;
use std::time::Duration;

use anyhow::Context;
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use omnifuzz_common::latency::{Hop, HopHistograms};
use omnifuzz_common::record::TickRecord;

/// The length of an interval.
pub const INTERVAL_NS: u64 = 1_000_000_000;

/// Per-second histograms of every hop, written as each second closes.
pub struct IntervalLog<W: Write> {
    out: W,
    serializer: V2DeflateSerializer,
    first_ns: Option<u64>,
    /// Start of the open interval, ns since the first tick.
    open_ns: u64,
    hists: HopHistograms,
    /// Intervals written (per hop with samples).
    pub written: u64,
}

impl IntervalLog<std::io::BufWriter<std::fs::File>> {
    /// Creates `path` with the log's header.
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        let file =
            std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        IntervalLog::new(std::io::BufWriter::new(file))
    }
}

impl<W: Write> IntervalLog<W> {
    /// A log on `out`, header written.
    pub fn new(mut out: W) -> anyhow::Result<Self> {
        let mut serializer = V2DeflateSerializer::new();
        // The header only (the builder's writer borrows `out`; intervals are written one
        // at a time below in the same format).
        IntervalLogWriterBuilder::new()
            .add_comment(
                "omnifuzz run: per-second latency per hop, ns; timestamps are seconds since the first tick",
            )
            .with_max_value_divisor(1000.0)
            .begin_log_with(&mut out, &mut serializer)
            .map_err(|e| anyhow::anyhow!("interval log header: {e:?}"))?;
        Ok(IntervalLog {
            out,
            serializer,
            first_ns: None,
            open_ns: 0,
            hists: HopHistograms::new(),
            written: 0,
        })
    }

    /// Adds one tick's measurements, closing the open interval first if the tick is past it.
    pub fn push(&mut self, t: &TickRecord) -> anyhow::Result<()> {
        let first = *self.first_ns.get_or_insert(t.tick_ns);
        let at = t.tick_ns.saturating_sub(first);
        while at >= self.open_ns + INTERVAL_NS {
            self.close()?;
            self.open_ns += INTERVAL_NS;
        }
        self.hists.record_tick(t);
        Ok(())
    }

    /// Writes the open interval (each hop that has samples) and empties it.
    fn close(&mut self) -> anyhow::Result<()> {
        for hop in Hop::ALL {
            let h = self.hists.get(hop);
            if h.is_empty() {
                continue;
            }
            let mut line = Vec::new();
            let mut w = IntervalLogWriterBuilder::new()
                .with_max_value_divisor(1000.0)
                .begin_log_with(&mut line, &mut self.serializer)
                .map_err(|e| anyhow::anyhow!("interval log: {e:?}"))?;
            w.write_histogram(
                h,
                Duration::from_nanos(self.open_ns),
                Duration::from_nanos(INTERVAL_NS),
                Tag::new(hop.name()),
            )
            .map_err(|e| anyhow::anyhow!("interval log: {e:?}"))?;
            drop(w);
            // The builder wrote its (empty) header lines first; keep the interval line.
            let text = String::from_utf8_lossy(&line);
            if let Some(l) = text.lines().find(|l| l.starts_with("Tag=")) {
                writeln!(self.out, "{l}")?;
                self.written += 1;
            }
        }
        self.hists.reset();
        Ok(())
    }

    /// Closes the last interval and flushes.
    pub fn finish(mut self) -> anyhow::Result<u64> {
        self.close()?;
        self.out.flush()?;
        Ok(self.written)
    }
}

/// One interval of a log, read back: its hop, when it started and its percentiles.
#[derive(Debug, Clone, PartialEq)]
pub struct Interval {
    /// The hop's tag (`loop`, `tick_lateness`…).
    pub hop: String,
    /// Its start, s since the run's first tick.
    pub start_s: f64,
    /// Samples in it.
    pub count: u64,
    /// Median, p99 and maximum, ns.
    pub p50_ns: u64,
    /// 99th percentile, ns.
    pub p99_ns: u64,
    /// Maximum, ns.
    pub max_ns: u64,
}

/// Reads every interval of a `latency.hlog` (what `latency-over-time.png` is drawn from).
pub fn read_intervals(path: &Path) -> anyhow::Result<Vec<Interval>> {
    use hdrhistogram::Histogram;
    use hdrhistogram::serialization::Deserializer;
    use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut d = Deserializer::new();
    let mut out = Vec::new();
    for e in IntervalLogIterator::new(&bytes) {
        let e = e.map_err(|e| anyhow::anyhow!("{}: not an interval log: {e:?}", path.display()))?;
        let LogEntry::Interval(i) = e else { continue };
        let raw = base64_decode(i.encoded_histogram())
            .ok_or_else(|| anyhow::anyhow!("{}: an interval is not base64", path.display()))?;
        let h: Histogram<u64> = d
            .deserialize(&mut &raw[..])
            .map_err(|e| anyhow::anyhow!("{}: an interval does not decode: {e:?}", path.display()))?;
        out.push(Interval {
            hop: i.tag().map(|t| t.as_str().to_string()).unwrap_or_default(),
            start_s: i.start_timestamp().as_secs_f64(),
            count: h.len(),
            p50_ns: h.value_at_quantile(0.5),
            p99_ns: h.value_at_quantile(0.99),
            max_ns: h.max(),
        });
    }
    Ok(out)
}

/// Standard base64 (RFC 4648, padding optional); None for a character outside it.
fn base64_decode(s: &str) -> Option<Vec<u8>> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => Some(c - b'A'),
        b'a'..=b'z' => Some(c - b'a' + 26),
        b'0'..=b'9' => Some(c - b'0' + 52),
        b'+' => Some(62),
        b'/' => Some(63),
        _ => None,
    };
    let b: Vec<u8> = s.trim_end_matches('=').bytes().map(val).collect::<Option<_>>()?;
    let mut out = Vec::with_capacity(b.len() * 3 / 4);
    for c in b.chunks(4) {
        let n = c.iter().enumerate().fold(0u32, |n, (i, &x)| n | (u32::from(x) << (18 - 6 * i)));
        out.extend_from_slice(&n.to_be_bytes()[1..c.len()]);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stall_lands_in_its_second_and_the_log_reads_back() {
        // 3.5 s at 1 kHz; in second 2 one tick wakes 40 ms late.
        let bytes = {
            let mut l = IntervalLog::new(Vec::new()).unwrap();
            for k in 0..3500u64 {
                let late = if k == 2200 { 40_000_000 } else { 50_000 };
                l.push(&TickRecord {
                    cycle: k,
                    tick_ns: 5_000_000_000 + k * 1_000_000,
                    late_ns: Some(late),
                    hops_ns: Some([10_000, 11_000, 12_000, 40_000]),
                })
                .unwrap();
            }
            l.close().unwrap();
            l.out
        };
        let path = std::env::temp_dir().join(format!("omnifuzz-hlog-test-{}.hlog", std::process::id()));
        std::fs::write(&path, &bytes).unwrap();
        let intervals = read_intervals(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        let worst: Vec<(f64, u64)> =
            intervals.iter().filter(|i| i.hop == "tick_lateness").map(|i| (i.start_s, i.max_ns)).collect();
        assert_eq!(worst.len(), 4, "{worst:?}");
        let stall = worst.iter().max_by_key(|w| w.1).unwrap();
        assert_eq!(stall.0, 2.0, "the 40 ms wake-up is in second 2: {worst:?}");
        assert!(
            intervals
                .iter()
                .filter(|i| i.hop == "loop")
                .all(|i| i.p50_ns.abs_diff(40_000) < 100 && i.count > 0)
        );
        assert_eq!(base64_decode("Zm9vYmE="), Some(b"fooba".to_vec()));
        assert_eq!(base64_decode("Zm9v!"), None);
    }
}
