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

use crate::messages::TrackStatus;
use crate::obstacle::ObstacleState;
use crate::robot::RobotState;

/// What the plant did after a cycle's verdict (`trajectory.csv`'s `plant_mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum PlantMode {
    /// Commands arrive; the plant applies them.
    #[default]
    Normal,
    /// A command is missing; the last one is held.
    Holding,
    /// Commands missing for longer than the hold; the plant brakes on its own.
    SafeStop,
}

impl PlantMode {
    /// Every mode, in code order.
    pub const ALL: [PlantMode; 3] = [PlantMode::Normal, PlantMode::Holding, PlantMode::SafeStop];

    /// Its code in `trajectory.csv` (0–2).
    pub fn code(self) -> u8 {
        self as u8
    }

    /// The mode of a code.
    pub fn from_code(code: u8) -> Option<PlantMode> {
        PlantMode::ALL.get(code as usize).copied()
    }

    /// Its name: `normal`, `holding`, `safe-stop`.
    pub fn name(self) -> &'static str {
        match self {
            PlantMode::Normal => "normal",
            PlantMode::Holding => "holding",
            PlantMode::SafeStop => "safe-stop",
        }
    }

    /// Whether the plant ran without a fresh command (holding or braking).
    pub fn is_degraded(self) -> bool {
        matches!(self, PlantMode::Holding | PlantMode::SafeStop)
    }
}

/// How the controller answered a frame (`trajectory.csv`'s `controller_mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ControllerMode {
    /// From a fresh estimate.
    #[default]
    Normal,
    /// From an old estimate extrapolated at its velocity, with a wider margin.
    Coasting,
    /// The estimate is far too old: a stop.
    Stopping,
}

impl ControllerMode {
    /// Every mode, in code order.
    pub const ALL: [ControllerMode; 3] =
        [ControllerMode::Normal, ControllerMode::Coasting, ControllerMode::Stopping];

    /// Its code in `trajectory.csv` (0–2).
    pub fn code(self) -> u8 {
        self as u8
    }

    /// The mode of a code.
    pub fn from_code(code: u8) -> Option<ControllerMode> {
        ControllerMode::ALL.get(code as usize).copied()
    }

    /// Its name: `normal`, `coasting`, `stopping`.
    pub fn name(self) -> &'static str {
        match self {
            ControllerMode::Normal => "normal",
            ControllerMode::Coasting => "coasting",
            ControllerMode::Stopping => "stopping",
        }
    }

    /// The mode a command's flags announce.
    pub fn of_command(flags: crate::messages::CommandFlags) -> ControllerMode {
        use crate::messages::CommandFlags;
        if flags.contains(CommandFlags::STOPPING) {
            ControllerMode::Stopping
        } else if flags.contains(CommandFlags::COASTING) {
            ControllerMode::Coasting
        } else {
            ControllerMode::Normal
        }
    }
}

/// Column names of `trajectory.csv`, one row per cycle (`docs/logs.md` explains each).
pub const TRAJECTORY_HEADER: &str = "cycle,t,x,y,theta,vx,vy,omega,obstacle_x,obstacle_y,est_x,est_y,est_vx,est_vy,\
trace_p,est_status,r2,theta1,theta2,r12,force,alpha,ustar_x,ustar_y,ustar_theta,u1,u2,u3,nis,fused,clearance,saturated,missed,plant_mode,\
controller_mode,skipped,leg";

/// The number of columns of `trajectory.csv`.
const TRAJECTORY_COLUMNS: usize = 37;

/// The last columns of `trajectory.csv` that an older log may lack, with the value that
/// means what that log meant: there was no `leg` before routes, and every run had one leg.
pub const TRAJECTORY_ADDED_COLUMNS: &[(&str, &str)] = &[("leg", "0")];

/// Column names of `measurements.csv` (the input of `omnifuzz ekf replay`).
pub const MEASUREMENTS_HEADER: &str = "t,u,v,valid";

/// Everything logged about one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleRow {
    /// The frame number `k`.
    pub cycle: u64,
    /// Simulated time, s.
    pub t: f64,
    /// The robot at the tick.
    pub robot: RobotState,
    /// True obstacle position `[x, y]`, m.
    pub obstacle: [f64; 2],
    /// The estimate the controller used (NaN where no command answered).
    pub estimate: ObstacleState,
    /// trace(P) of that estimate.
    pub trace_p: f64,
    /// Its track status.
    pub est_status: TrackStatus,
    /// Its NIS (NaN if none).
    pub nis: f64,
    /// Whether this frame's measurement was fused.
    pub fused: bool,
    /// `[R2, θ1, θ2, R12]`.
    pub fuzzy: [f64; 4],
    /// Force F, N.
    pub force: f64,
    /// Rotation angle α, rad.
    pub alpha: f64,
    /// The commanded acceleration u* = (ẍ*, ÿ*, θ̈*) the answering command's torques were
    /// solved for (eq. 16), before the actuator limit; NaN without one or for a stop.
    pub desired_accel: [f64; 3],
    /// Torques the plant applied over this cycle's step (the previous command, already
    /// saturated), N·m.
    pub applied: [f64; 3],
    /// Distance between the robot's and the obstacle's edges, m (negative: collision).
    pub clearance: f64,
    /// The answering command was saturated.
    pub saturated: bool,
    /// No command answered this cycle's frame in time (its controller fields are NaN).
    pub missed: bool,
    /// The plant skipped this period (it woke a period or more late): no frame was sent,
    /// the world ran on through it, and the watchdog counted it as a period without a
    /// command (its controller fields are NaN).
    pub skipped: bool,
    /// What the plant did after this cycle's verdict.
    pub plant_mode: PlantMode,
    /// How the controller answered.
    pub controller_mode: ControllerMode,
    /// The camera frame of this cycle.
    pub pixel: [f64; 2],
    /// Whether the camera frame is valid.
    pub pixel_valid: bool,
    /// The route's leg the robot is on (the one this cycle's frame steered to: a leg
    /// reached at this cycle's state is already the next one), from 0.
    pub leg: u64,
}

/// A float as the logs write it: Rust's shortest digits that read back to the same value,
/// in plain notation for the usual magnitudes and in exponent notation for tiny and huge
/// ones (`1e-300`, not 300 zeros: a covariance that decays would otherwise make rows of
/// over a kilobyte). Either form parses back with `str::parse::<f64>`.
///
/// ```
/// use omnifuzz_common::record::Short;
/// assert_eq!(Short(0.25).to_string(), "0.25");
/// assert_eq!(Short(3.0).to_string(), "3");
/// assert_eq!(Short(1e-300).to_string(), "1e-300");
/// assert_eq!(Short(-2.5e20).to_string(), "-2.5e20");
/// assert_eq!(Short(f64::MIN_POSITIVE).to_string().parse::<f64>(), Ok(f64::MIN_POSITIVE));
/// ```
#[derive(Debug, Clone, Copy)]
pub struct Short(pub f64);

impl std::fmt::Display for Short {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        // Where plain notation stops being the shorter: below 1e-4 it needs 4+ zeros, at
        // 1e16 and beyond 16+ digits.
        if a != 0.0 && a.is_finite() && !(1e-4..1e16).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

impl CycleRow {
    /// Records what the cycle's command (or its absence: a miss) said — the estimate the
    /// controller used, the fuzzy inputs and outputs, u*, saturation, its mode. The plant's
    /// log and the live view (`omnifuzz view`) fill a row from a command by this one rule.
    pub fn echo_command(&mut self, cmd: Option<&crate::messages::WheelCommand>) {
        use crate::messages::{CommandFlags, EstimateFlags};
        match cmd {
            Some(c) => {
                self.estimate = ObstacleState::from_eq8(c.estimate);
                self.trace_p = c.estimate_trace;
                self.est_status = TrackStatus::from_wire(c.estimate_status).unwrap_or_default();
                self.nis = c.estimate_nis;
                self.fused = c.estimate_flags.contains(EstimateFlags::FUSED);
                self.fuzzy = [c.fuzzy_inputs[0], c.fuzzy_inputs[1], c.fuzzy_inputs[2], c.fuzzy_inputs[3]];
                self.force = c.force;
                self.alpha = c.alpha;
                self.desired_accel = c.desired_accel;
                self.saturated = c.flags.contains(CommandFlags::SATURATED);
                self.controller_mode = ControllerMode::of_command(c.flags);
                self.missed = false;
            }
            None => {
                let nan = f64::NAN;
                self.estimate = ObstacleState::NAN;
                (self.trace_p, self.nis, self.force, self.alpha) = (nan, nan, nan, nan);
                self.fuzzy = [nan; 4];
                self.desired_accel = [nan; 3];
                self.missed = true;
            }
        }
    }

    /// Appends the row's `trajectory.csv` line (no newline).
    pub fn write_csv(&self, s: &mut String) {
        let r = &self.robot;
        let e = &self.estimate;
        let _ = write!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.cycle,
            Short(self.t),
            Short(r.x),
            Short(r.y),
            Short(r.theta),
            Short(r.vx),
            Short(r.vy),
            Short(r.omega),
            Short(self.obstacle[0]),
            Short(self.obstacle[1]),
            Short(e.x),
            Short(e.y),
            Short(e.vx),
            Short(e.vy),
            Short(self.trace_p),
            self.est_status.name(),
            Short(self.fuzzy[0]),
            Short(self.fuzzy[1]),
            Short(self.fuzzy[2]),
            Short(self.fuzzy[3].min(1e300)),
            Short(self.force),
            Short(self.alpha),
            Short(self.desired_accel[0]),
            Short(self.desired_accel[1]),
            Short(self.desired_accel[2]),
            Short(self.applied[0]),
            Short(self.applied[1]),
            Short(self.applied[2]),
            Short(self.nis),
            self.fused as u8,
            Short(self.clearance),
            self.saturated as u8,
            self.missed as u8,
            self.plant_mode.code(),
            self.controller_mode.code(),
            self.skipped as u8,
            self.leg,
        );
    }

    /// Appends the row's `measurements.csv` line (no newline).
    pub fn write_measurement_csv(&self, s: &mut String) {
        let _ = write!(
            s,
            "{},{},{},{}",
            Short(self.t),
            Short(self.pixel[0]),
            Short(self.pixel[1]),
            self.pixel_valid as u8
        );
    }

    /// Parses a `trajectory.csv` line (the measurement columns are not in it). A line short
    /// of [`TRAJECTORY_ADDED_COLUMNS`] is an older log's: they take their defaults.
    pub fn parse_csv(line: &str) -> Result<CycleRow, String> {
        let mut f: Vec<&str> = line.trim_end().split(',').collect();
        let added = TRAJECTORY_ADDED_COLUMNS.len();
        if (TRAJECTORY_COLUMNS - added..TRAJECTORY_COLUMNS).contains(&f.len()) {
            let missing = TRAJECTORY_COLUMNS - f.len();
            f.extend(TRAJECTORY_ADDED_COLUMNS[added - missing..].iter().map(|&(_, v)| v));
        }
        if f.len() != TRAJECTORY_COLUMNS {
            return Err(format!("expected {TRAJECTORY_COLUMNS} columns, got {}", f.len()));
        }
        let n = |k: usize| {
            f[k].parse::<f64>().map_err(|_| format!("column {}: '{}' is not a number", k + 1, f[k]))
        };
        let b = |k: usize| match f[k] {
            "0" => Ok(false),
            "1" => Ok(true),
            o => Err(format!("column {}: '{o}' is not 0 or 1", k + 1)),
        };
        let code = |k: usize| f[k].parse::<u8>().ok();
        Ok(CycleRow {
            cycle: f[0].parse().map_err(|_| format!("column 1: '{}' is not a cycle number", f[0]))?,
            t: n(1)?,
            robot: RobotState { x: n(2)?, y: n(3)?, theta: n(4)?, vx: n(5)?, vy: n(6)?, omega: n(7)? },
            obstacle: [n(8)?, n(9)?],
            estimate: ObstacleState { x: n(10)?, y: n(11)?, vx: n(12)?, vy: n(13)? },
            trace_p: n(14)?,
            est_status: TrackStatus::from_name(f[15]).ok_or(format!("column 16: status '{}'", f[15]))?,
            fuzzy: [n(16)?, n(17)?, n(18)?, n(19)?],
            force: n(20)?,
            alpha: n(21)?,
            desired_accel: [n(22)?, n(23)?, n(24)?],
            applied: [n(25)?, n(26)?, n(27)?],
            nis: n(28)?,
            fused: b(29)?,
            clearance: n(30)?,
            saturated: b(31)?,
            missed: b(32)?,
            plant_mode: code(33)
                .and_then(PlantMode::from_code)
                .ok_or(format!("column 34: plant mode '{}'", f[33]))?,
            controller_mode: code(34)
                .and_then(ControllerMode::from_code)
                .ok_or(format!("column 35: controller mode '{}'", f[34]))?,
            skipped: b(35)?,
            pixel: [0.0; 2],
            pixel_valid: false,
            leg: f[36].parse().map_err(|_| format!("column 37: '{}' is not a leg number", f[36]))?,
        })
    }
}

/// Column names of `timing.csv`: one row per tick of the plant (`docs/logs.md`).
pub const TIMING_HEADER: &str =
    "cycle,tick_ns,tick_late_ns,estimator_hop_ns,controller_hop_ns,return_hop_ns,loop_ns";

/// What one tick of the plant measured: when it woke, how late, and the hops of the frame
/// it judged (if a command answered it). Kept apart from [`CycleRow`], so a log of the
/// loop's behaviour stays the same bytes whatever the machine's timing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TickRecord {
    /// The cycle judged at this tick (the frame published at the tick before).
    pub cycle: u64,
    /// CLOCK_MONOTONIC at the tick, ns.
    pub tick_ns: u64,
    /// How late the tick woke, ns (None when the loop is not clocked: lockstep).
    pub late_ns: Option<u64>,
    /// Estimator, controller, return hop and the whole loop, ns (None for a miss).
    pub hops_ns: Option<[u64; 4]>,
}

impl TickRecord {
    /// Appends the record's `timing.csv` line (no newline); an absent value is empty.
    pub fn write_csv(&self, s: &mut String) {
        let _ = write!(s, "{},{},", self.cycle, self.tick_ns);
        if let Some(l) = self.late_ns {
            let _ = write!(s, "{l}");
        }
        match self.hops_ns {
            Some([a, b, c, d]) => {
                let _ = write!(s, ",{a},{b},{c},{d}");
            }
            None => s.push_str(",,,,"),
        }
    }

    /// Parses a `timing.csv` line.
    pub fn parse_csv(line: &str) -> Result<TickRecord, String> {
        let f: Vec<&str> = line.trim_end().split(',').collect();
        if f.len() != 7 {
            return Err(format!("expected 7 columns, got {}", f.len()));
        }
        let n = |k: usize| {
            f[k].parse::<u64>().map_err(|_| format!("column {}: '{}' is not a count", k + 1, f[k]))
        };
        let opt = |k: usize| if f[k].is_empty() { Ok(None) } else { n(k).map(Some) };
        let hops = match (opt(3)?, opt(4)?, opt(5)?, opt(6)?) {
            (Some(a), Some(b), Some(c), Some(d)) => Some([a, b, c, d]),
            (None, None, None, None) => None,
            _ => return Err("columns 4-7: all four hops or none".into()),
        };
        Ok(TickRecord { cycle: n(0)?, tick_ns: n(1)?, late_ns: opt(2)?, hops_ns: hops })
    }
}

/// Where a run's rows go, one per cycle, as they are made: a file writer, a channel to
/// one, or a `Vec` (which implements it).
pub trait RowSink {
    /// Takes one row.
    fn push_row(&mut self, row: CycleRow);

    /// Takes what one tick measured (ignored unless the sink keeps timing).
    fn push_tick(&mut self, tick: TickRecord) {
        let _ = tick;
    }

    /// Whether the sink can take no more (a log file that cannot be written): the run
    /// should stop, and the sink's owner say why.
    fn failed(&self) -> bool {
        false
    }
}

impl<T: RowSink + ?Sized> RowSink for &mut T {
    fn push_row(&mut self, row: CycleRow) {
        (**self).push_row(row);
    }

    fn push_tick(&mut self, tick: TickRecord) {
        (**self).push_tick(tick);
    }

    fn failed(&self) -> bool {
        (**self).failed()
    }
}

/// Both sinks get every row (a log file and a summary, say).
impl<A: RowSink, B: RowSink> RowSink for (A, B) {
    fn push_row(&mut self, row: CycleRow) {
        self.0.push_row(row);
        self.1.push_row(row);
    }

    fn push_tick(&mut self, tick: TickRecord) {
        self.0.push_tick(tick);
        self.1.push_tick(tick);
    }

    fn failed(&self) -> bool {
        self.0.failed() || self.1.failed()
    }
}

impl RowSink for Vec<CycleRow> {
    fn push_row(&mut self, row: CycleRow) {
        self.push(row);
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
    /// Near the target and slow.
    Reached,
    /// The robot touched the obstacle.
    Collision,
    /// Neither by the scenario's `timeout_s`.
    Timeout,
    /// Stopped early (a duration limit or a signal).
    Stopped,
}

impl Outcome {
    /// Its name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Reached => "reached",
            Outcome::Collision => "collision",
            Outcome::Timeout => "timeout",
            Outcome::Stopped => "stopped",
        }
    }
}

/// The end conditions on one cycle: collision (negative clearance, if the scenario stops on
/// one) first, then reached (the route's last leg done, as
/// [`crate::route::RouteProgress`] judged this cycle's state).
pub fn judge(
    clearance: f64,
    route: &crate::route::RouteProgress,
    stop_on_collision: bool,
) -> Option<Outcome> {
    if clearance < 0.0 && stop_on_collision {
        Some(Outcome::Collision)
    } else {
        route.finished().then_some(Outcome::Reached)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_of_tiny_and_huge_floats_is_short_and_reads_back_the_same() {
        // On main, a decaying covariance written in plain notation made fields of 170
        // characters and rows of up to 1 707.
        let mut row = CycleRow {
            cycle: u64::MAX,
            t: 1e-300,
            trace_p: -2.2250738585072014e-308,
            nis: 1.7976931348623157e308,
            ..Default::default()
        };
        row.robot.x = 1.2345678901234567e-200;
        row.estimate.vx = -9.87654321e-45;
        row.fuzzy = [1e-310, 5e-324, 123456.789, 1e300];
        row.applied = [0.1, -0.2, 3.0];
        let mut line = String::new();
        row.write_csv(&mut line);
        assert!(line.len() < 500, "{} characters: {line}", line.len());
        assert!(line.split(',').all(|f| f.len() <= 24), "{line}");
        assert_eq!(CycleRow::parse_csv(&line).unwrap(), row);
    }
}
