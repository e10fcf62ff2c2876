//! The disk budget of a run or a sim, checked before it starts: its logs grow by about
//! [`BYTES_PER_CYCLE`] a cycle, so rate × duration says what it will write. One that would
//! write more than the disk has free, or more than the cap (`--max-log-mb`, default
//! [`DEFAULT_MAX_LOG_MB`]), is refused with the numbers and what to give instead — a
//! day-long scenario's 60 GB is never found by the disk filling.
//!
//! The rule is [`Budget::verdict`], a pure function of the estimate, the free space and the
//! cap, tested without a disk.
//!
//! ```
//! use omnifuzz_launcher::budget::Budget;
//! let b = Budget { rate_hz: 1000.0, seconds: 86_400.0, max_log_mb: None };
//! let e = b.verdict(Some(500 << 30)).unwrap_err();
//! assert!(e.contains("60.5 GB") && e.contains("--duration") && e.contains("--max-log-mb"), "{e}");
//! assert!(Budget { seconds: 60.0, ..b }.verdict(Some(500 << 30)).is_ok());
//! ```

use std::path::Path;

/// Bytes the logs grow by per cycle: `trajectory.csv` (≈ 560 on case A), `measurements.csv`
/// (≈ 50) and a run's `timing.csv` (≈ 60), rounded up.
pub const BYTES_PER_CYCLE: u64 = 700;

/// The cap on a run's or a sim's logs when none is given, MB (10⁶ bytes): the soak
/// scenario's hour at 1 kHz (≈ 2.5 GB) fits, the bench scenario's day (≈ 60 GB) does not.
pub const DEFAULT_MAX_LOG_MB: u64 = 4_000;

/// What a run or sim will write, and the cap it is held to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// Its rate, Hz.
    pub rate_hz: f64,
    /// How long it may run (the duration asked for, else the scenario's timeout), s.
    pub seconds: f64,
    /// The cap given (`--max-log-mb`), MB.
    pub max_log_mb: Option<u64>,
}

impl Budget {
    /// The logs' estimated size, bytes.
    pub fn estimate(&self) -> u64 {
        (self.rate_hz * self.seconds).ceil().min(u64::MAX as f64 / BYTES_PER_CYCLE as f64) as u64
            * BYTES_PER_CYCLE
    }

    /// Whether it may start, given the disk's `free` bytes (None when they cannot be
    /// read): an error says why not, and what to give instead.
    pub fn verdict(&self, free: Option<u64>) -> Result<(), String> {
        let estimate = self.estimate();
        let cap = self.max_log_mb.unwrap_or(DEFAULT_MAX_LOG_MB).saturating_mul(1_000_000);
        // A tenth of the free space is left to everything else on the disk.
        let room = free.map(|f| f / 10 * 9);
        let what = format!(
            "its logs would take about {} ({} Hz × {} s × ~{BYTES_PER_CYCLE} bytes a cycle)",
            size(estimate),
            self.rate_hz,
            self.seconds
        );
        let fits = |bytes: u64| bytes as f64 / BYTES_PER_CYCLE as f64 / self.rate_hz;
        // Whichever limit is the tighter is the one to name: a suggestion must be one that
        // the other limit lets through too.
        match room {
            Some(room) if estimate > room && room <= cap => Err(format!(
                "{what}, and the disk has {} free: give --duration (at most about {:.0} s fits, leaving a tenth of it free)",
                size(free.unwrap_or(room)),
                fits(room)
            )),
            _ if estimate > cap => Err(format!(
                "{what}, over the cap of {}: give --duration (at most about {:.0} s), or --max-log-mb {} to allow it{}",
                size(cap),
                fits(cap),
                estimate.div_ceil(1_000_000),
                match room {
                    Some(room) if estimate > room => format!(
                        " — though the disk has room for about {:.0} s only ({} free)",
                        fits(room),
                        size(free.unwrap_or(room))
                    ),
                    _ => String::new(),
                }
            )),
            _ => Ok(()),
        }
    }

    /// Checks the budget against the disk that holds (or will hold) `dir`: before it is
    /// made, so a refused command leaves nothing.
    pub fn check(&self, dir: &Path) -> anyhow::Result<()> {
        let existing = dir.ancestors().find(|a| a.is_dir()).unwrap_or(Path::new("."));
        let free = rustix::fs::statvfs(existing).ok().map(|s| s.f_bavail.saturating_mul(s.f_frsize));
        self.verdict(free).map_err(|e| anyhow::anyhow!("refused before it starts: {e}"))
    }
}

/// A byte count as people read it (10³ steps).
fn size(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.1} MB", b / 1e6)
    } else {
        format!("{:.0} kB", b / 1e3)
    }
}

/// A `--duration` that is at least one cycle at `rate_hz` (an error says why not): a run of
/// a nanosecond would report one tick in no time as a billion cycles a second.
pub fn check_duration(duration_s: Option<f64>, rate_hz: f64) -> anyhow::Result<()> {
    let Some(d) = duration_s else { return Ok(()) };
    anyhow::ensure!(d > 0.0 && d.is_finite(), "--duration must be a positive number of seconds");
    anyhow::ensure!(
        d * rate_hz >= 1.0,
        "--duration {d} s is shorter than one cycle ({} ms at {rate_hz} Hz)",
        1e3 / rate_hz
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_is_refused_when_its_logs_exceed_the_disk_or_the_cap_and_told_what_to_give() {
        let day = Budget { rate_hz: 1000.0, seconds: 86_400.0, max_log_mb: None };
        assert_eq!(day.estimate(), 86_400_000 * BYTES_PER_CYCLE);
        let e = day.verdict(Some(10 << 30)).unwrap_err();
        assert!(e.contains("over the cap of 4.0 GB"), "the tighter limit is named: {e}");
        let e = Budget { max_log_mb: Some(100_000), ..day }.verdict(Some(10 << 30)).unwrap_err();
        assert!(e.contains("the disk has 10.7 GB free") && e.contains("--duration"), "{e}");
        // A tenth of the disk stays free.
        let hour = Budget { seconds: 3600.0, ..day };
        assert!(
            hour.verdict(Some(hour.estimate())).is_err() && hour.verdict(Some(hour.estimate() * 2)).is_ok()
        );
        let e = day.verdict(None).unwrap_err();
        assert!(e.contains("over the cap of 4.0 GB") && e.contains("--max-log-mb 60480"), "{e}");
        // The cap it names lets it through (the disk permitting), and not a byte less.
        assert!(Budget { max_log_mb: Some(60_480), ..day }.verdict(Some(u64::MAX)).is_ok());
        assert!(Budget { max_log_mb: Some(60_479), ..day }.verdict(Some(u64::MAX)).is_err());
        // An hour's soak fits the default cap; a huge rate × duration does not overflow.
        assert!(Budget { seconds: 3600.0, ..day }.verdict(Some(u64::MAX)).is_ok());
        assert!(Budget { rate_hz: 1e5, seconds: 1e300, max_log_mb: None }.verdict(None).is_err());
    }

    #[test]
    fn a_duration_shorter_than_one_cycle_is_refused() {
        assert!(
            check_duration(Some(1e-9), 1000.0).unwrap_err().to_string().contains("shorter than one cycle")
        );
        assert!(check_duration(Some(0.001), 1000.0).is_ok());
        assert!(check_duration(Some(f64::NAN), 1000.0).is_err());
        assert!(check_duration(None, 1000.0).is_ok());
    }
}
