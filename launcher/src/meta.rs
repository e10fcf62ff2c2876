//! What a report needs to be read later, on another machine: the command line, the
//! version and commit that ran it, when it started (UTC), and the machine
//! ([`crate::machine::Machine`]: kernel, preemption model, CPU, clock source,
//! virtualization). `summary.json` and `bench.json` carry it as `context`.
//!
//! ```
//! let m = omnifuzz_launcher::meta::RunMeta::now();
//! assert_eq!(m.version, env!("CARGO_PKG_VERSION"));
//! assert!(m.started_utc.ends_with('Z') && m.started_utc.len() == 20, "{}", m.started_utc);
//! assert_eq!(omnifuzz_launcher::meta::utc(86_400 * 365 + 3661), "1971-01-01T01:01:01Z");
//! ```

use crate::machine::Machine;

/// The context of one run or benchmark.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunMeta {
    /// The command line, as given.
    pub command: Vec<String>,
    /// `omnifuzz`'s version.
    pub version: String,
    /// The git commit it was built from (null outside a checkout).
    pub commit: Option<String>,
    /// When it started, UTC, RFC 3339.
    pub started_utc: String,
    /// When it started, ns since the Unix epoch (the origin of `run.mcap`'s log time).
    pub started_unix_ns: u64,
    /// The machine.
    pub machine: Machine,
}

impl RunMeta {
    /// The context of this process, now.
    pub fn now() -> RunMeta {
        let since = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
        let secs = since.as_secs();
        RunMeta {
            command: std::env::args().collect(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            commit: option_env!("OMNIFUZZ_COMMIT").map(str::to_string),
            started_utc: utc(secs),
            started_unix_ns: u64::try_from(since.as_nanos()).unwrap_or(u64::MAX),
            machine: Machine::probe(),
        }
    }
}

/// Seconds since the Unix epoch as `YYYY-MM-DDTHH:MM:SSZ` (the proleptic Gregorian
/// calendar, by the days-to-civil conversion).
pub fn utc(secs: u64) -> String {
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem / 60 % 60, rem % 60)
}

#[cfg(test)]
mod tests {
    #[test]
    fn utc_dates_are_right_across_leap_years_and_centuries() {
        assert_eq!(super::utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(super::utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(super::utc(1_798_761_599), "2026-12-31T23:59:59Z");
        assert_eq!(super::utc(4_107_542_400), "2100-03-01T00:00:00Z");
    }
}
