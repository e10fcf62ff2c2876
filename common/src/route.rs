//! Progress along a scenario's route: which leg the robot is on, and when a leg is done.
//! The plant owns one and is the only judge (it puts the current leg and its waypoint in
//! every frame, so a controller that restarts mid-route steers to the right waypoint
//! without any memory of its own); a resumed plant takes the leg from its log. One rule,
//! [`TargetConfig::reached`], decides every leg, the last one included.
//!
//! ```
//! use omnifuzz_common::robot::RobotState;
//! use omnifuzz_common::route::{LegEvent, RouteProgress};
//! use omnifuzz_common::scenario::TargetConfig;
//! let route = TargetConfig::route(vec![[1.0, 0.0], [1.0, 2.0], [0.0, 0.0]], false).unwrap();
//! let mut p = RouteProgress::default();
//! let at = |x, y| RobotState { x, y, ..Default::default() };
//! assert_eq!(p.observe(&route, &at(0.0, 0.0)), LegEvent::OnLeg);
//! assert_eq!(p.observe(&route, &at(1.0, 0.0)), LegEvent::NextLeg { reached: 0 });
//! assert_eq!((p.leg(), p.waypoint(&route)), (1, [1.0, 2.0]));
//! let moving = RobotState { vx: 0.5, ..at(1.0, 2.0) };
//! assert_eq!(p.observe(&route, &moving), LegEvent::OnLeg, "not slow enough to count");
//! p.observe(&route, &at(1.0, 2.0));
//! assert_eq!(p.observe(&route, &at(0.0, 0.0)), LegEvent::Finished { reached: 2 });
//! assert!(p.finished());
//! ```

use crate::robot::RobotState;
use crate::scenario::TargetConfig;

/// What one cycle's robot state did to the route.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LegEvent {
    /// Still on the way (or the route is already finished).
    OnLeg,
    /// Leg `reached` is done; the robot now heads for the next waypoint.
    NextLeg {
        /// The leg just completed.
        reached: u64,
    },
    /// The last leg of an open route is done: the run is over, reached.
    Finished {
        /// The leg just completed (the last).
        reached: u64,
    },
}

/// The leg the robot is on, counted from 0 and never wrapped (a looped route's leg `k`
/// goes to waypoint `k mod n`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RouteProgress {
    leg: u64,
    finished: bool,
}

impl RouteProgress {
    /// Progress on leg `leg` (a resumed run), not yet finished.
    pub fn on_leg(leg: u64) -> RouteProgress {
        RouteProgress { leg, finished: false }
    }

    /// The leg the robot is on.
    #[inline]
    pub fn leg(&self) -> u64 {
        self.leg
    }

    /// The waypoint it is heading for.
    #[inline]
    pub fn waypoint(&self, route: &TargetConfig) -> [f64; 2] {
        route.waypoint(self.leg)
    }

    /// Whether the last leg of an open route is done.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// Judges one cycle's robot state: once per cycle the world is sensed, in cycle order.
    pub fn observe(&mut self, route: &TargetConfig, robot: &RobotState) -> LegEvent {
        if self.finished || !route.reached(self.waypoint(route), robot) {
            return LegEvent::OnLeg;
        }
        let reached = self.leg;
        if route.is_last_leg(reached) {
            self.finished = true;
            LegEvent::Finished { reached }
        } else {
            self.leg = self.leg.saturating_add(1);
            LegEvent::NextLeg { reached }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_looped_route_goes_round_and_never_finishes() {
        let route = TargetConfig::route(vec![[0.0, 0.0], [3.0, 0.0]], true).unwrap();
        let mut p = RouteProgress::default();
        for lap in 0..5u64 {
            for (i, x) in [0.0, 3.0].into_iter().enumerate() {
                let leg = 2 * lap + i as u64;
                assert_eq!(p.waypoint(&route), [x, 0.0]);
                let e = p.observe(&route, &RobotState { x, ..Default::default() });
                assert_eq!(e, LegEvent::NextLeg { reached: leg });
            }
        }
        assert_eq!((p.leg(), p.finished()), (10, false));
    }

    #[test]
    fn a_single_target_is_a_one_leg_route_and_a_resumed_leg_carries_on() {
        let one = TargetConfig::at([2.0, 0.0]);
        let mut p = RouteProgress::default();
        assert_eq!(
            p.observe(&one, &RobotState { x: 2.0 + 0.04, ..Default::default() }),
            LegEvent::Finished { reached: 0 }
        );
        // Nothing more happens once finished.
        assert_eq!(p.observe(&one, &RobotState { x: 2.0, ..Default::default() }), LegEvent::OnLeg);
        let open = TargetConfig::route(vec![[0.0, 0.0], [3.0, 0.0], [3.0, 3.0]], false).unwrap();
        let mut resumed = RouteProgress::on_leg(2);
        assert_eq!(resumed.observe(&open, &RobotState { x: 3.0, ..Default::default() }), LegEvent::OnLeg);
        let done = resumed.observe(&open, &RobotState { x: 3.0, y: 3.0, ..Default::default() });
        assert_eq!(done, LegEvent::Finished { reached: 2 });
    }
}
