//! Where a restarted plant picks up: the logs of the plant before it.
//!
//! The three logs — `trajectory.csv`, `measurements.csv` (a row per cycle each) and
//! `timing.csv` (a row per judged cycle) — are flushed independently, so a crash leaves
//! each at its own point, the last line of any of them perhaps torn. The new plant
//! continues at the earliest cycle that is the last one some log holds whole, from the
//! robot state its row holds: that cycle and everything after it is cut from all three
//! and made anew, so the robot neither jumps a period ahead nor stands still for one, and
//! every cycle is in every log exactly once.
//!
//! Only the files' tails are read: a restart after an hour costs what one after a second
//! does.

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use anyhow::Context;
use omnifuzz_common::record::{CycleRow, TickRecord};
use omnifuzz_common::robot::RobotState;

/// Where to continue: the cycle, and the robot's state at it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResumePoint {
    /// The first cycle the new plant runs (and logs).
    pub cycle: u64,
    /// The robot then, as logged (θ̇ included).
    pub robot: RobotState,
    /// The route's leg it was on.
    pub leg: u64,
}

/// How much of each log's end is read: far more than the independent flushes of the
/// three can leave them apart (a few buffers of 8 KiB).
const TAIL_BYTES: u64 = 4 << 20;

/// The whole lines at the end of a file after its header, with their byte offsets.
struct Tail {
    path: std::path::PathBuf,
    lines: Vec<(u64, String)>,
    /// The window reaches back to the header: every line is here.
    complete: bool,
}

fn tail(path: &Path) -> anyhow::Result<Option<Tail>> {
    let Ok(mut f) = std::fs::File::open(path) else { return Ok(None) };
    let len = f.metadata()?.len();
    let start = len.saturating_sub(TAIL_BYTES);
    f.seek(SeekFrom::Start(start))?;
    let mut buf = String::new();
    f.read_to_string(&mut buf).with_context(|| format!("cannot read {}", path.display()))?;
    // From the first line start in the window (after the header when it is in it).
    let mut offset = start;
    let mut rest = buf.as_str();
    let skip = match rest.find('\n') {
        Some(i) => i + 1,
        None => return Ok(Some(Tail { path: path.into(), lines: Vec::new(), complete: start == 0 })),
    };
    offset += skip as u64;
    rest = &rest[skip..];
    let mut lines = Vec::new();
    for l in rest.split_inclusive('\n') {
        if l.ends_with('\n') {
            lines.push((offset, l.trim_end_matches(['\n', '\r']).to_string()));
        }
        offset += l.len() as u64;
    }
    Ok(Some(Tail { path: path.into(), lines, complete: start == 0 }))
}

impl Tail {
    /// Cuts the file at the first line for which `from(line)` holds (the file then ends
    /// before it); if none does, leaves it whole (but for a torn last line).
    fn cut(&self, from: impl Fn(&str) -> bool) -> anyhow::Result<()> {
        let end = match self.lines.iter().find(|(_, l)| from(l)) {
            Some((at, _)) => *at,
            None => self.lines.last().map_or(0, |(at, l)| at + l.len() as u64 + 1),
        };
        let f = std::fs::OpenOptions::new().write(true).open(&self.path)?;
        if end > 0 {
            f.set_len(end).with_context(|| format!("cannot cut {}", self.path.display()))?;
        }
        Ok(())
    }
}

/// Cuts the logs in `out` back to before the cycle to continue at, and returns it with
/// the robot's state then; `None` if there is no log, or no row to continue from (the
/// logs are then started afresh). `period_s` is the loop's period (a measurement row
/// says its cycle by its time).
pub fn resume_point(out: &Path, period_s: f64) -> anyhow::Result<Option<ResumePoint>> {
    let Some(traj) = tail(&out.join("trajectory.csv"))? else { return Ok(None) };
    let meas = tail(&out.join("measurements.csv"))?;
    let timing = tail(&out.join("timing.csv"))?;
    let rows: Vec<CycleRow> = traj
        .lines
        .iter()
        .map(|(_, l)| CycleRow::parse_csv(l))
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("{}: {e}", traj.path.display()))?;
    let measured_cycle = |l: &str| {
        l.split(',').next().and_then(|t| t.parse::<f64>().ok()).map(|t| (t / period_s).round() as u64)
    };
    // The last cycle each log holds whole.
    let mut last = rows.last().map(|r| r.cycle);
    if let Some(m) = &meas {
        last = last.min(m.lines.last().and_then(|(_, l)| measured_cycle(l)));
    }
    if let Some(t) = &timing
        && let Some(tick) = t.lines.last().and_then(|(_, l)| TickRecord::parse_csv(l).ok())
        && let Some(lost) = rows.iter().find(|r| r.cycle > tick.cycle && !r.skipped)
    {
        // A judged cycle after the last tick lost its tick (a skipped one never had one).
        last = last.map(|c| c.min(lost.cycle));
    }
    let Some(cycle) = last else { return Ok(None) };
    let Some(row) = rows.iter().find(|r| r.cycle == cycle) else {
        anyhow::ensure!(
            !traj.complete || rows.is_empty(),
            "{}: no row of cycle {cycle} to continue from",
            traj.path.display()
        );
        return Ok(None);
    };
    tracing::info!(cycle, "continuing where all the logs agree");
    traj.cut(|l| CycleRow::parse_csv(l).is_ok_and(|r| r.cycle >= cycle))?;
    if let Some(m) = &meas {
        m.cut(|l| measured_cycle(l).is_some_and(|c| c >= cycle))?;
    }
    if let Some(t) = &timing {
        t.cut(|l| TickRecord::parse_csv(l).is_ok_and(|r| r.cycle >= cycle))?;
    }
    Ok(Some(ResumePoint { cycle, robot: row.robot, leg: row.leg }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use omnifuzz_common::record::{MEASUREMENTS_HEADER, TIMING_HEADER, TRAJECTORY_HEADER};

    const T: f64 = 1e-3;

    fn logs(dir: &Path, rows: u64, measured: u64, ticked: u64) {
        let mut traj = format!("{TRAJECTORY_HEADER}\n");
        let mut meas = format!("{MEASUREMENTS_HEADER}\n");
        let mut timing = format!("{TIMING_HEADER}\n");
        for k in 0..rows.max(measured) {
            let row = CycleRow {
                cycle: k,
                t: k as f64 * T,
                robot: RobotState { x: k as f64, ..Default::default() },
                // A route whose leg changes every cycle: the resume point's leg is its row's.
                leg: 10 + k,
                ..Default::default()
            };
            if k < rows {
                row.write_csv(&mut traj);
                traj.push('\n');
            }
            if k < measured {
                row.write_measurement_csv(&mut meas);
                meas.push('\n');
            }
            if k < ticked {
                TickRecord { cycle: k, tick_ns: k, late_ns: None, hops_ns: None }.write_csv(&mut timing);
                timing.push('\n');
            }
        }
        traj.push_str("99,0.099,1"); // torn
        std::fs::write(dir.join("trajectory.csv"), traj).unwrap();
        std::fs::write(dir.join("measurements.csv"), meas).unwrap();
        std::fs::write(dir.join("timing.csv"), timing).unwrap();
    }

    fn lines(dir: &Path, f: &str) -> usize {
        let t = std::fs::read_to_string(dir.join(f)).unwrap();
        assert!(t.ends_with('\n'), "{f} ends whole");
        t.lines().count()
    }

    #[test]
    fn resumes_at_the_last_cycle_all_logs_hold_whole_and_cuts_it_off() {
        let dir = std::env::temp_dir().join(format!("omnifuzz-resume-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Rows 0..=3, measurements 0..=2, ticks 0..=3: continue at 2, from its state.
        logs(&dir, 4, 3, 4);
        let p = resume_point(&dir, T).unwrap().unwrap();
        assert_eq!((p.cycle, p.robot.x, p.leg), (2, 2.0, 12), "the row's state and leg");
        for f in ["trajectory.csv", "measurements.csv", "timing.csv"] {
            assert_eq!(lines(&dir, f), 3, "{f}: the header and cycles 0, 1");
        }
        // The tick log lagging behind (ticks of cycles 0 and 1 only): the rows beyond go too.
        logs(&dir, 6, 6, 2);
        assert_eq!(resume_point(&dir, T).unwrap().unwrap().cycle, 2);
        for f in ["trajectory.csv", "measurements.csv", "timing.csv"] {
            assert_eq!(lines(&dir, f), 3, "{f}");
        }
        std::fs::remove_dir_all(dir).unwrap();
    }
}
