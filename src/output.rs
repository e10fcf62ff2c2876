//! The files a run writes: `trajectory.csv`, `measurements.csv`, `summary.json`.
//!
//! Numbers are written in Rust's shortest round-trip form, so the same seed gives the
//! same bytes and a reader gets back exactly the values the run used.

use std::io::Write;
use std::path::Path;

use anyhow::Context;

use omnifuzz_common::record::CycleRow;

pub use omnifuzz_common::record::{MEASUREMENTS_HEADER, TRAJECTORY_HEADER};

fn create(path: &Path) -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
    Ok(std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?,
    ))
}

/// Writes `trajectory.csv`.
pub fn write_trajectory(rows: &[CycleRow], path: &Path) -> anyhow::Result<()> {
    let mut w = create(path)?;
    writeln!(w, "{TRAJECTORY_HEADER}")?;
    let mut line = String::with_capacity(512);
    for r in rows {
        line.clear();
        r.write_csv(&mut line);
        writeln!(w, "{line}")?;
    }
    w.flush().with_context(|| format!("cannot write {}", path.display()))
}

/// Writes `measurements.csv`.
pub fn write_measurements(rows: &[CycleRow], path: &Path) -> anyhow::Result<()> {
    let mut w = create(path)?;
    writeln!(w, "{MEASUREMENTS_HEADER}")?;
    let mut line = String::with_capacity(128);
    for r in rows {
        line.clear();
        r.write_measurement_csv(&mut line);
        writeln!(w, "{line}")?;
    }
    w.flush().with_context(|| format!("cannot write {}", path.display()))
}

/// Reads `trajectory.csv` back. A final line without its newline is a record torn by a
/// crash mid-write (the plant SIGKILLed): it is dropped, never misread, and the return
/// value says so. Any other malformed line is an error naming it.
pub fn read_trajectory_tolerant(path: &Path) -> anyhow::Result<(Vec<CycleRow>, bool)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let (rows, torn, _) = omnifuzz_common::record::parse_trajectory(&text)
        .map_err(|e| anyhow::anyhow!("{}:{e}", path.display()))?;
    Ok((rows, torn))
}

/// Reads `trajectory.csv` back (see [`read_trajectory_tolerant`]; a torn last record is
/// dropped with a warning).
pub fn read_trajectory(path: &Path) -> anyhow::Result<Vec<CycleRow>> {
    let (rows, torn) = read_trajectory_tolerant(path)?;
    if torn {
        tracing::warn!("{}: dropped a torn final record", path.display());
    }
    Ok(rows)
}

/// Writes `summary.json`.
pub fn write_summary<T: serde::Serialize>(summary: &T, path: &Path) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(summary)?;
    std::fs::write(path, text + "\n").with_context(|| format!("cannot write {}", path.display()))
}
