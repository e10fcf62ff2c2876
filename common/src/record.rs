//! One cycle of the loop as logged, its CSV form (`trajectory.csv`, `measurements.csv`),
//! and the end-of-run judgement. The single-process simulation and the plant process
//! write the same rows with the same code, which is what lets a lockstep run reproduce
//! `sim` byte for byte.
//!
//! Numbers are written in Rust's shortest round-trip form and parse back to the same
//! bits, so a reader gets exactly what the run used.
//!
//! ```
//! use omnifuzz_common::record::CycleRow;
//! let row = CycleRow { cycle: 3, t: 0.003, ..Default::default() };
//! let mut line = String::new();
//! row.write_csv(&mut line);
//! assert_eq!(CycleRow::parse_csv(&line).unwrap(), row);
//! ```

use std::fmt::Write as _;

use crate::robot::RobotState;
use crate::scenario::Scenario;

/// Names of the estimator's track status codes (`ObstacleEstimate::status`).
pub const STATUS_NAMES: [&str; 4] = ["uninitialized", "tracking", "coasting", "lost"];

/// `CycleRow::plant_mode`: commands arrive; the plant applies them.
pub const PLANT_NORMAL: u8 = 0;
/// `CycleRow::plant_mode`: a command is missing; the last one is held.
pub const PLANT_HOLDING: u8 = 1;
/// `CycleRow::plant_mode`: commands missing for longer than the hold; the plant brakes.
pub const PLANT_SAFE_STOP: u8 = 2;
/// `CycleRow::plant_mode`: a period the OS skipped — the plant woke a whole period late
/// or more, so the world advanced through it on the held command with no frame sent
/// (see `omnifuzz_common::clock::Ticker`).
pub const PLANT_OVERRUN: u8 = 3;

/// `CycleRow::controller_mode`: answered from a fresh estimate.
pub const CONTROLLER_NORMAL: u8 = 0;
/// `CycleRow::controller_mode`: answered from an extrapolated old estimate.
pub const CONTROLLER_COASTING: u8 = 1;
/// `CycleRow::controller_mode`: estimate too old; commanded a stop.
pub const CONTROLLER_STOPPING: u8 = 2;

/// Column names of `trajectory.csv`, one row per cycle.
pub const TRAJECTORY_HEADER: &str = "cycle,t,x,y,theta,vx,vy,obstacle_x,obstacle_y,est_x,est_y,est_vx,est_vy,trace_p,\
est_status,r2,theta1,theta2,r12,force,alpha,u1,u2,u3,nis,fused,clearance,saturated,missed,plant_mode,controller_mode";

/// Column names of `measurements.csv` (the input of `omnifuzz ekf replay`).
pub const MEASUREMENTS_HEADER: &str = "t,u,v,valid";

/// Everything logged about one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleRow {
    pub cycle: u64,
    pub t: f64,
    pub robot: RobotState,
    /// True obstacle position.
    pub obstacle: [f64; 2],
    /// Estimate `[x, y, ẋ, ẏ]` (note: not the EKF's state order).
    pub estimate: [f64; 4],
    pub trace_p: f64,
    pub est_status: u32,
    pub nis: f64,
    pub fused: bool,
    /// `[R2, θ1, θ2, R12]`.
    pub fuzzy: [f64; 4],
    pub force: f64,
    pub alpha: f64,
    /// Torques the plant applied over this cycle's step (the previous command).
    pub applied: [f64; 3],
    pub clearance: f64,
    pub saturated: bool,
    /// No command answered this cycle's frame in time (its controller fields are NaN).
    pub missed: bool,
    /// What the plant did after this cycle's verdict: [`PLANT_NORMAL`], [`PLANT_HOLDING`]
    /// (command missing, the last one held) or [`PLANT_SAFE_STOP`] (braking on its own).
    pub plant_mode: u8,
    /// How the controller answered: [`CONTROLLER_NORMAL`], [`CONTROLLER_COASTING`] (no
    /// fresh estimate) or [`CONTROLLER_STOPPING`] (estimate far too old).
    pub controller_mode: u8,
    /// The camera frame of this cycle.
    pub pixel: [f64; 2],
    pub pixel_valid: bool,
}

impl CycleRow {
    /// Appends the row's `trajectory.csv` line (no newline).
    pub fn write_csv(&self, s: &mut String) {
        let r = &self.robot;
        let status = STATUS_NAMES.get(self.est_status as usize).copied().unwrap_or("invalid");
        let _ = write!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.cycle,
            self.t,
            r.x,
            r.y,
            r.theta,
            r.vx,
            r.vy,
            self.obstacle[0],
            self.obstacle[1],
            self.estimate[0],
            self.estimate[1],
            self.estimate[2],
            self.estimate[3],
            self.trace_p,
            status,
            self.fuzzy[0],
            self.fuzzy[1],
            self.fuzzy[2],
            self.fuzzy[3].min(1e300),
            self.force,
            self.alpha,
            self.applied[0],
            self.applied[1],
            self.applied[2],
            self.nis,
            self.fused as u8,
            self.clearance,
            self.saturated as u8,
            self.missed as u8,
            self.plant_mode,
            self.controller_mode,
        );
    }

    /// Appends the row's `measurements.csv` line (no newline).
    pub fn write_measurement_csv(&self, s: &mut String) {
        let _ = write!(s, "{},{},{},{}", self.t, self.pixel[0], self.pixel[1], self.pixel_valid as u8);
    }

    /// Parses a `trajectory.csv` line (the measurement columns are not in it).
    pub fn parse_csv(line: &str) -> Result<CycleRow, String> {
        let f: Vec<&str> = line.trim_end().split(',').collect();
        if f.len() != 31 {
            return Err(format!("expected 31 columns, got {}", f.len()));
        }
        let n = |k: usize| {
            f[k].parse::<f64>().map_err(|_| format!("column {}: '{}' is not a number", k + 1, f[k]))
        };
        let b = |k: usize| match f[k] {
            "0" => Ok(false),
            "1" => Ok(true),
            o => Err(format!("column {}: '{o}' is not 0 or 1", k + 1)),
        };
        Ok(CycleRow {
            cycle: f[0].parse().map_err(|_| format!("column 1: '{}' is not a cycle number", f[0]))?,
            t: n(1)?,
            robot: RobotState { x: n(2)?, y: n(3)?, theta: n(4)?, vx: n(5)?, vy: n(6)?, omega: 0.0 },
            obstacle: [n(7)?, n(8)?],
            estimate: [n(9)?, n(10)?, n(11)?, n(12)?],
            trace_p: n(13)?,
            est_status: STATUS_NAMES
                .iter()
                .position(|s| *s == f[14])
                .ok_or(format!("column 15: status '{}'", f[14]))? as u32,
            fuzzy: [n(15)?, n(16)?, n(17)?, n(18)?],
            force: n(19)?,
            alpha: n(20)?,
            applied: [n(21)?, n(22)?, n(23)?],
            nis: n(24)?,
            fused: b(25)?,
            clearance: n(26)?,
            saturated: b(27)?,
            missed: b(28)?,
            plant_mode: match f[29] {
                "0" => PLANT_NORMAL,
                "1" => PLANT_HOLDING,
                "2" => PLANT_SAFE_STOP,
                "3" => PLANT_OVERRUN,
                o => return Err(format!("column 30: plant mode '{o}'")),
            },
            controller_mode: match f[30] {
                "0" => CONTROLLER_NORMAL,
                "1" => CONTROLLER_COASTING,
                "2" => CONTROLLER_STOPPING,
                o => return Err(format!("column 31: controller mode '{o}'")),
            },
            pixel: [0.0; 2],
            pixel_valid: false,
        })
    }
}

/// Parses `trajectory.csv` text. A final line without its newline is a record torn by a
/// crash mid-write: it is left out, never misread. Returns the rows, whether a torn tail
/// was dropped, and the length of the intact prefix in bytes. Any other malformed line is
/// an error naming its (1-based) line.
pub fn parse_trajectory(text: &str) -> Result<(Vec<CycleRow>, bool, usize), String> {
    let torn = !text.is_empty() && !text.ends_with('\n');
    let intact = if torn { text.rfind('\n').map_or(0, |i| i + 1) } else { text.len() };
    let mut lines = text[..intact].lines();
    match lines.next() {
        Some(h) if h == TRAJECTORY_HEADER => {}
        None => return Ok((Vec::new(), torn, 0)),
        _ => return Err("1: not a trajectory.csv header".into()),
    }
    let rows = lines
        .enumerate()
        .filter(|(_, l)| !l.is_empty())
        .map(|(i, l)| CycleRow::parse_csv(l).map_err(|e| format!("{}: {e}", i + 2)))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((rows, torn, intact))
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    Reached,
    Collision,
    Timeout,
    /// Stopped early (a duration limit or a signal).
    Stopped,
}

impl Outcome {
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Reached => "reached",
            Outcome::Collision => "collision",
            Outcome::Timeout => "timeout",
            Outcome::Stopped => "stopped",
        }
    }
}

/// The end conditions on one cycle's state: collision (negative clearance), or reached
/// (near the target and slow).
pub fn judge(s: &Scenario, robot: &RobotState, clearance: f64) -> Option<Outcome> {
    if clearance < 0.0 {
        return Some(Outcome::Collision);
    }
    let r2 = (s.target.position[0] - robot.x).hypot(s.target.position[1] - robot.y);
    (r2 < s.target.tolerance_m && robot.speed() < s.target.speed_tolerance).then_some(Outcome::Reached)
}
