//! The files a run writes: `trajectory.csv`, `measurements.csv`, `summary.json`.
//!
//! Numbers are written in Rust's shortest round-trip form, so the same seed gives the
//! same bytes and a reader gets back exactly the values the run used.

use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

use anyhow::Context;

use crate::sim::SimRun;

/// Column names of `trajectory.csv`, one row per cycle.
pub const TRAJECTORY_HEADER: &str = "cycle,t,x,y,theta,vx,vy,obstacle_x,obstacle_y,est_x,est_y,est_vx,est_vy,trace_p,\
est_status,r2,theta1,theta2,r12,force,alpha,u1,u2,u3";

/// Column names of `measurements.csv` (the input of `omnifuzz ekf replay`).
pub const MEASUREMENTS_HEADER: &str = "t,u,v,valid";

fn create(path: &Path) -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
    Ok(std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?,
    ))
}

/// Writes `trajectory.csv`.
pub fn write_trajectory(run: &SimRun, path: &Path) -> anyhow::Result<()> {
    let mut w = create(path)?;
    writeln!(w, "{TRAJECTORY_HEADER}")?;
    let mut line = String::with_capacity(512);
    for c in &run.records {
        line.clear();
        let (o, e, k) = (&c.obs, &c.estimate, &c.control);
        let _ = write!(
            line,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            o.cycle,
            o.t,
            o.robot.x,
            o.robot.y,
            o.robot.theta,
            o.robot.vx,
            o.robot.vy,
            o.obstacle.x,
            o.obstacle.y,
            e.state[0],
            e.state[2],
            e.state[1],
            e.state[3],
            e.covariance.trace(),
            e.status.name(),
            k.inputs.r2,
            k.inputs.theta1,
            k.inputs.theta2,
            k.inputs.r12.min(1e300),
            k.force,
            k.alpha,
            c.applied[0],
            c.applied[1],
            c.applied[2]
        );
        writeln!(w, "{line}")?;
    }
    w.flush().with_context(|| format!("cannot write {}", path.display()))
}

/// Writes `measurements.csv`.
pub fn write_measurements(run: &SimRun, path: &Path) -> anyhow::Result<()> {
    let mut w = create(path)?;
    writeln!(w, "{MEASUREMENTS_HEADER}")?;
    for c in &run.records {
        let m = &c.obs.measurement;
        writeln!(w, "{},{},{},{}", c.obs.t, m.u, m.v, m.valid as u8)?;
    }
    w.flush().with_context(|| format!("cannot write {}", path.display()))
}

/// Writes `summary.json`.
pub fn write_summary<T: serde::Serialize>(summary: &T, path: &Path) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(summary)?;
    std::fs::write(path, text + "\n").with_context(|| format!("cannot write {}", path.display()))
}
