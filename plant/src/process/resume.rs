//! Where a restarted plant picks up: the log of the plant before it.
//!
//! The new plant continues at the last cycle the dead one logged whole in *both* files (a
//! crash tears the last record of either), from the robot state that row holds: that row
//! is cut off and made anew, so the robot neither jumps a period ahead nor stands still
//! for one, and every cycle is in the log exactly once.

use std::path::Path;

use omnifuzz_common::record::{TickRecord, parse_trajectory};
use omnifuzz_common::robot::RobotState;

/// Where to continue: the cycle, and the robot's state at it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResumePoint {
    /// The first cycle the new plant runs (and logs).
    pub cycle: u64,
    /// The robot then, as logged (θ̇ included).
    pub robot: RobotState,
}

/// Cuts the logs in `out` back to before the last cycle all three files — the rows of
/// `trajectory.csv` and `measurements.csv`, the ticks of `timing.csv` — hold whole, and
/// returns that row's cycle and robot; `None` if there is no log, or it has no row. The
/// three are flushed independently, so a crash leaves each at its own point: cut to the
/// earliest, every cycle kept has its row, its measurement and (if judged) its tick.
pub fn resume_point(out: &Path) -> anyhow::Result<Option<ResumePoint>> {
    let traj = out.join("trajectory.csv");
    let meas = out.join("measurements.csv");
    let timing = out.join("timing.csv");
    let Ok(text) = std::fs::read_to_string(&traj) else { return Ok(None) };
    let (rows, torn, _) = parse_trajectory(&text).map_err(|e| anyhow::anyhow!("{}:{e}", traj.display()))?;
    if torn {
        tracing::warn!("{}: cutting off a torn final record", traj.display());
    }
    let m = std::fs::read_to_string(&meas).unwrap_or_default();
    let t = std::fs::read_to_string(&timing).unwrap_or_default();
    let whole_lines =
        |text: &str| text.split_inclusive('\n').skip(1).take_while(|l| l.ends_with('\n')).count();
    let ticks: Vec<TickRecord> = t
        .split_inclusive('\n')
        .skip(1)
        .take_while(|l| l.ends_with('\n'))
        .map_while(|l| TickRecord::parse_csv(l).ok())
        .collect();
    // The last cycle with a tick: the rows after it lost theirs in the crash.
    let ticked = ticks.last().map_or(0, |r| r.cycle);
    let whole = rows.len().min(whole_lines(&m));
    let Some(mut last) = whole.checked_sub(1) else { return Ok(None) };
    while last > 0 && rows[last].cycle > ticked {
        last -= 1;
    }
    let cycle = rows[last].cycle;
    // Keep the header and the rows before `cycle`, in all three files.
    let prefix = |t: &str, lines: usize| -> u64 {
        t.split_inclusive('\n').take(lines).map(str::len).sum::<usize>() as u64
    };
    std::fs::OpenOptions::new().write(true).open(&traj)?.set_len(prefix(&text, last + 1))?;
    std::fs::OpenOptions::new().write(true).open(&meas)?.set_len(prefix(&m, last + 1))?;
    if !t.is_empty() {
        let keep = 1 + ticks.iter().take_while(|r| r.cycle < cycle).count();
        std::fs::OpenOptions::new().write(true).open(&timing)?.set_len(prefix(&t, keep))?;
    }
    Ok(Some(ResumePoint { cycle, robot: rows[last].robot }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use omnifuzz_common::record::{CycleRow, MEASUREMENTS_HEADER, TIMING_HEADER, TRAJECTORY_HEADER};

    #[test]
    fn resumes_at_the_last_row_both_logs_hold_whole_and_cuts_it_off() {
        let dir = std::env::temp_dir().join(format!("omnifuzz-resume-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut traj = format!("{TRAJECTORY_HEADER}\n");
        let mut meas = format!("{MEASUREMENTS_HEADER}\n");
        for k in 0..4u64 {
            let row = CycleRow {
                cycle: k,
                t: k as f64 * 1e-3,
                robot: RobotState { x: k as f64, ..Default::default() },
                ..Default::default()
            };
            row.write_csv(&mut traj);
            traj.push('\n');
            if k < 3 {
                row.write_measurement_csv(&mut meas);
                meas.push('\n');
            }
        }
        traj.push_str("4,0.004,1"); // torn
        std::fs::write(dir.join("trajectory.csv"), &traj).unwrap();
        std::fs::write(dir.join("measurements.csv"), &meas).unwrap();
        let mut timing = format!("{TIMING_HEADER}\n");
        for k in 0..4u64 {
            TickRecord { cycle: k, tick_ns: k, late_ns: None, hops_ns: None }.write_csv(&mut timing);
            timing.push('\n');
        }
        std::fs::write(dir.join("timing.csv"), &timing).unwrap();
        // All three hold cycles 0..=2 whole: continue at 2, from its state; 0 and 1 stay.
        let p = resume_point(&dir).unwrap().unwrap();
        assert_eq!((p.cycle, p.robot.x), (2, 2.0));
        let t = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
        let m = std::fs::read_to_string(dir.join("measurements.csv")).unwrap();
        let k = std::fs::read_to_string(dir.join("timing.csv")).unwrap();
        assert_eq!((t.lines().count(), m.lines().count(), k.lines().count()), (3, 3, 3));
        assert!(t.ends_with('\n') && m.ends_with('\n'));
        // The tick log lagging behind: the rows beyond its last tick go too.
        std::fs::write(dir.join("timing.csv"), format!("{TIMING_HEADER}\n0,0,,,,,\n")).unwrap();
        let p = resume_point(&dir).unwrap().unwrap();
        assert_eq!(p.cycle, 0);
        std::fs::remove_dir_all(dir).unwrap();
    }
}
