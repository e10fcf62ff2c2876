//! What a run amounted to — outcome, time to goal, each leg of a route, closest approach,
//! encounters, path, EKF error —
//! computed row by row as the run is logged ([`SummaryBuilder`] is a `RowSink`), the same
//! way for `sim` and for the three-process loop, and printed the same way.
//!
//! ```
//! use omnifuzz_common::record::{CycleRow, Outcome, RowSink};
//! use omnifuzz_launcher::summary::SummaryBuilder;
//! let s = omnifuzz_launcher::catalog::load_scenario("case-a", None)?;
//! let mut b = SummaryBuilder::new(&s);
//! b.push_row(CycleRow { clearance: 2.0, ..Default::default() });
//! b.push_row(CycleRow { cycle: 1, t: 0.001, clearance: 1.5, ..Default::default() });
//! let summary = b.finish(Outcome::Stopped);
//! assert_eq!((summary.cycles, summary.min_clearance_m), (2, 1.5));
//! # Ok::<(), anyhow::Error>(())
//! ```

use omnifuzz_common::record::{CycleRow, Outcome, RowSink};
use omnifuzz_common::scenario::{Scenario, TargetConfig};

/// The summary figures of a run (the common part of `summary.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Summary {
    /// The scenario's name.
    pub scenario: String,
    /// How the run ended.
    pub outcome: Outcome,
    /// Simulated time to the target, if reached, s.
    pub time_to_goal_s: Option<f64>,
    /// Simulated time of the last cycle, s.
    pub duration_s: f64,
    /// Smallest distance between the robot's and the obstacle's edges, m.
    pub min_clearance_m: f64,
    /// When it happened, s.
    pub min_clearance_t_s: f64,
    /// Length of the robot's path, m.
    pub path_length_m: f64,
    /// Closest approaches under [`ENCOUNTER_M`] of clearance (see [`Encounters`]): how
    /// often the run tested the avoidance at all.
    pub encounters: u64,
    /// Encounters in which the clearance went negative: 1 at most when a collision ends the
    /// run (the default), any number in a run that drives on (`stop_on_collision = false`).
    pub collisions: u64,
    /// Each leg of the route the run drove (one for a single target), in order.
    pub legs: Vec<LegSummary>,
    /// RMS distance between the estimated and the true obstacle position over the cycles
    /// whose track is current (tracking or coasting: what the controller avoids), m.
    pub ekf_rmse_m: f64,
    /// The same over the cycles whose track is lost (the held, last-known position: large
    /// by nature, and not used), m; NaN if the track was never lost.
    pub ekf_rmse_lost_m: f64,
    /// Cycles whose track was lost.
    pub lost_cycles: u64,
    /// Mean NIS of the fused frames (the gate cuts χ²(2)'s tail: expect 1.986, not 2).
    pub ekf_nis_mean: f64,
    /// Frames the EKF's gate refused.
    pub ekf_gated: u64,
    /// Cycles logged.
    pub cycles: u64,
    /// Cycles whose command was saturated.
    pub saturated_cycles: u64,
    /// The seed.
    pub seed: u64,
    /// The loop rate, Hz.
    pub rate_hz: f64,
    /// The force system used.
    pub force_fis: String,
    /// The angle system used.
    pub angle_fis: String,
}

/// One leg of a route, as the rows' `leg` column tells it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LegSummary {
    /// The leg, from 0 (a looped route's count runs on past its waypoints).
    pub leg: u64,
    /// The waypoint it went to, m.
    pub waypoint: [f64; 2],
    /// Simulated time of its first cycle, s.
    pub start_s: f64,
    /// When it was reached: the first cycle of the next leg, or the run's last cycle for
    /// the last leg of a run that reached; `None` for a leg the run ended on the way.
    pub reached_s: Option<f64>,
    /// Smallest clearance during the leg, m.
    pub min_clearance_m: f64,
}

impl LegSummary {
    /// How long the leg took, if it was reached, s.
    pub fn duration_s(&self) -> Option<f64> {
        self.reached_s.map(|r| r - self.start_s)
    }
}

/// The clearance under which the robot and the obstacle *meet*, m: about one robot
/// diameter and a half of room — close enough that the controller had to dodge.
pub const ENCOUNTER_M: f64 = 1.0;
/// The clearance above which a meeting is over, m: the hysteresis keeps a pass whose
/// clearance wobbles round [`ENCOUNTER_M`] one encounter.
pub const ENCOUNTER_END_M: f64 = 1.25;

/// Counts encounters, clearance by clearance: one begins when the clearance drops under
/// [`ENCOUNTER_M`] and ends when it is back above [`ENCOUNTER_END_M`]; a collision is an
/// encounter in which the clearance went negative (once, however long it stayed so).
///
/// ```
/// use omnifuzz_launcher::summary::Encounters;
/// let mut e = Encounters::default();
/// for c in [3.0, 0.9, 1.1, 0.95, 2.0, 0.5, -0.1, 0.2, -0.05, 4.0] {
///     e.push(c);
/// }
/// assert_eq!(e.count(), 2, "the wobble at 0.9–1.1 is one pass");
/// assert_eq!(e.collisions(), 1, "the second pass touched, twice, in one meeting");
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Encounters {
    count: u64,
    inside: bool,
    collisions: u64,
    touched: bool,
}

impl Encounters {
    /// Takes the next cycle's clearance; the count so far.
    pub fn push(&mut self, clearance: f64) -> u64 {
        if !self.inside && clearance < ENCOUNTER_M {
            self.inside = true;
            self.count += 1;
        } else if self.inside && clearance > ENCOUNTER_END_M {
            (self.inside, self.touched) = (false, false);
        }
        if self.inside && !self.touched && clearance < 0.0 {
            self.touched = true;
            self.collisions += 1;
        }
        self.count
    }

    /// Encounters so far that were collisions.
    pub fn collisions(&self) -> u64 {
        self.collisions
    }

    /// Encounters so far (one still going on included).
    pub fn count(&self) -> u64 {
        self.count
    }
}

/// Accumulates a [`Summary`] one row at a time.
#[derive(Debug, Clone)]
pub struct SummaryBuilder {
    head: Summary,
    route: TargetConfig,
    /// The last row's time and robot position: all a next row or the end needs of it
    /// (a whole row copied per cycle showed in the sweep's profile).
    last: Option<(f64, [f64; 2])>,
    encounters: Encounters,
    squared_error: f64,
    estimated: u64,
    lost_squared_error: f64,
    nis_sum: f64,
    nis_count: u64,
}

impl SummaryBuilder {
    /// An empty summary of a run of `s`.
    pub fn new(s: &Scenario) -> SummaryBuilder {
        SummaryBuilder {
            head: Summary {
                scenario: s.name.clone(),
                outcome: Outcome::Stopped,
                time_to_goal_s: None,
                duration_s: 0.0,
                min_clearance_m: f64::INFINITY,
                min_clearance_t_s: 0.0,
                path_length_m: 0.0,
                encounters: 0,
                collisions: 0,
                legs: Vec::new(),
                ekf_rmse_m: f64::NAN,
                ekf_rmse_lost_m: f64::NAN,
                lost_cycles: 0,
                ekf_nis_mean: f64::NAN,
                ekf_gated: 0,
                cycles: 0,
                saturated_cycles: 0,
                seed: s.seed,
                rate_hz: s.rate_hz,
                force_fis: s.resolve(&s.controller.force_fis).to_string(),
                angle_fis: s.resolve(&s.controller.angle_fis).to_string(),
            },
            route: s.target.clone(),
            last: None,
            encounters: Encounters::default(),
            squared_error: 0.0,
            estimated: 0,
            lost_squared_error: 0.0,
            nis_sum: 0.0,
            nis_count: 0,
        }
    }

    /// The summary of the rows so far, for a run that ended with `outcome`.
    pub fn finish(&self, outcome: Outcome) -> Summary {
        let mut s = self.head.clone();
        s.outcome = outcome;
        let last_t = self.last.map_or(0.0, |(t, _)| t);
        s.duration_s = last_t;
        s.time_to_goal_s = (outcome == Outcome::Reached).then_some(last_t);
        s.collisions = self.encounters.collisions();
        if let Some(leg) = s.legs.last_mut()
            && outcome == Outcome::Reached
        {
            leg.reached_s = Some(last_t);
        }
        if self.estimated > 0 {
            s.ekf_rmse_m = (self.squared_error / self.estimated as f64).sqrt();
        }
        if s.lost_cycles > 0 {
            s.ekf_rmse_lost_m = (self.lost_squared_error / s.lost_cycles as f64).sqrt();
        }
        if self.nis_count > 0 {
            s.ekf_nis_mean = self.nis_sum / self.nis_count as f64;
        }
        s
    }
}

impl RowSink for SummaryBuilder {
    fn push_row(&mut self, c: CycleRow) {
        let s = &mut self.head;
        if c.clearance < s.min_clearance_m {
            s.min_clearance_m = c.clearance;
            s.min_clearance_t_s = c.t;
        }
        if let Some((_, [x, y])) = self.last {
            s.path_length_m += omnifuzz_common::bearing::length(c.robot.x - x, c.robot.y - y);
        }
        if c.est_status.has_estimate() && !c.missed {
            let e2 = (c.estimate.x - c.obstacle[0]).powi(2) + (c.estimate.y - c.obstacle[1]).powi(2);
            if c.est_status.is_current() {
                self.squared_error += e2;
                self.estimated += 1;
            } else {
                self.lost_squared_error += e2;
                s.lost_cycles += 1;
            }
        }
        if !c.missed && c.nis.is_finite() {
            if c.fused {
                self.nis_sum += c.nis;
                self.nis_count += 1;
            } else {
                s.ekf_gated += 1;
            }
        }
        match s.legs.last_mut() {
            Some(leg) if leg.leg == c.leg => leg.min_clearance_m = leg.min_clearance_m.min(c.clearance),
            open => {
                // A new leg: the one before it was reached at this cycle if this is the next
                // one; a plant restarted without --resume starts the route over, and the leg
                // it left was not reached.
                if let Some(done) = open
                    && done.leg.checked_add(1) == Some(c.leg)
                {
                    done.reached_s = Some(c.t);
                }
                s.legs.push(LegSummary {
                    leg: c.leg,
                    waypoint: self.route.waypoint(c.leg),
                    start_s: c.t,
                    reached_s: None,
                    min_clearance_m: c.clearance,
                });
            }
        }
        s.cycles += 1;
        s.saturated_cycles += c.saturated as u64;
        s.encounters = self.encounters.push(c.clearance);
        self.last = Some((c.t, [c.robot.x, c.robot.y]));
    }
}

impl Summary {
    /// The summary of a run's rows.
    pub fn of(s: &Scenario, rows: &[CycleRow], outcome: Outcome) -> Summary {
        let mut b = SummaryBuilder::new(s);
        for r in rows {
            b.push_row(*r);
        }
        b.finish(outcome)
    }

    /// What every run reports on the terminal (`sim` and `run` add their own lines).
    pub fn text(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let _ = writeln!(s, "{}: {}", self.scenario, self.outcome.name());
        let _ = match self.time_to_goal_s {
            Some(t) => writeln!(s, "  time to goal      {t:.3} s"),
            None => writeln!(s, "  ran for           {:.3} s", self.duration_s),
        };
        let _ = writeln!(
            s,
            "  min clearance     {:.3} m (t = {:.2} s)",
            self.min_clearance_m, self.min_clearance_t_s
        );
        if self.legs.len() > 1 {
            let reached: Vec<f64> = self.legs.iter().filter_map(LegSummary::duration_s).collect();
            let _ = write!(s, "  legs              {} reached of {}", reached.len(), self.legs.len());
            if !reached.is_empty() {
                let (lo, hi) =
                    reached.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &d| (lo.min(d), hi.max(d)));
                let mean = reached.iter().sum::<f64>() / reached.len() as f64;
                let _ = write!(s, ", {lo:.1}–{hi:.1} s each (mean {mean:.1} s)");
            }
            let _ = writeln!(s);
        }
        let _ = writeln!(
            s,
            "  encounters        {} (clearance under {ENCOUNTER_M} m), {} collision(s)",
            self.encounters, self.collisions
        );
        let _ = writeln!(s, "  path length       {:.3} m", self.path_length_m);
        let _ = writeln!(
            s,
            "  EKF position RMSE {:.4} m while tracked, mean NIS {:.3}, gated {}",
            self.ekf_rmse_m, self.ekf_nis_mean, self.ekf_gated
        );
        if self.lost_cycles > 0 {
            let _ = writeln!(
                s,
                "  track lost        {} cycles (held estimate {:.2} m off, not avoided)",
                self.lost_cycles, self.ekf_rmse_lost_m
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn legs_are_read_off_the_rows_and_only_the_next_leg_marks_one_reached() {
        let s = crate::catalog::load_scenario("patrol", None).unwrap();
        let mut b = SummaryBuilder::new(&s);
        // Legs 0, 1, then a plant restarted without --resume: back on leg 0 at 0.4 s.
        for (k, leg, clearance) in
            [(0, 0, 3.0), (1, 0, 2.0), (2, 1, 2.5), (3, 1, 0.5), (4, 0, 4.0), (5, 0, 3.5)]
        {
            b.push_row(CycleRow { cycle: k, t: k as f64 * 0.1, leg, clearance, ..Default::default() });
        }
        let sum = b.finish(Outcome::Stopped);
        let legs: Vec<_> =
            sum.legs.iter().map(|l| (l.leg, l.start_s, l.reached_s, l.min_clearance_m)).collect();
        assert_eq!(legs, [(0, 0.0, Some(0.2), 2.0), (1, 0.2, None, 0.5), (0, 0.4, None, 3.5)]);
        assert_eq!(sum.legs[1].waypoint, s.target.waypoints()[1]);
        // A run that reached: its last leg was reached at its last cycle.
        let mut b = SummaryBuilder::new(&s);
        b.push_row(CycleRow { leg: 2, t: 7.0, clearance: 1.0, ..Default::default() });
        assert_eq!(b.finish(Outcome::Reached).legs[0].duration_s(), Some(0.0));
    }
}
