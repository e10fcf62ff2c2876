//! The controller node: the controller process's whole per-cycle behaviour, without a
//! transport — frames and estimates in, one command per frame out, and the degraded modes
//! that keep the robot safe when estimates stop coming.
//!
//! Normally each frame is answered when the estimate of the same cycle arrives (the robot
//! state comes from the frame, the obstacle from the estimate). Frames and estimates go
//! through one [`Intake`] each. When the newest frame is unanswered and its estimate is
//! overdue, the node answers the frame itself. In realtime, overdue means more than
//! `coast_after_cycles` behind, or [`ESTIMATE_WAIT_NS`] of waiting for the very first one.
//! In lockstep, where frames wait for their answers, waiting says nothing — a stalled
//! estimator must not change a deterministic run — so overdue means the estimator is gone
//! ([`ControllerNode::estimator_gone`], which the driver learns from the OS):
//!
//! * **coasting**, up to `stop_after_s` of estimate age: the last estimate extrapolated at
//!   its velocity ([`ObstacleState::extrapolate`]), taken `coast_margin_m` nearer;
//! * **stopping**, beyond that or with no estimate of this run at all: brake to rest.
//!
//! Fresh estimates bring it back to normal. Every frame is answered at most once.
//!
//! ```
//! use omnifuzz_common::intake::Origin;
//! use omnifuzz_common::messages::{ObstacleEstimate, SensorFrame};
//! use omnifuzz_controller::{Controller, ControllerNode, systems};
//! use omnifuzz_controller::fuzzy::Fis;
//! let force = Fis::from_fis_str(systems::builtin("force").unwrap(), "force.fis")?;
//! let angle = Fis::from_fis_str(systems::builtin("angle").unwrap(), "angle.fis")?;
//! // The builder's target is for `Controller::step`; the node steers to each frame's.
//! let controller = Controller::builder(force, angle).build()?;
//! let mut node = ControllerNode::new(controller, 1000.0);
//! node.follow_plant(Origin::default());
//! node.follow_estimator(Origin::default());
//! let robot = [6.0, 10.0, 0.0, 0.0, 0.0, 0.0];
//! let frame = SensorFrame { epoch: 1, cycle: 0, robot, target: [7.2, 0.8], ..Default::default() };
//! node.on_frame(&frame, Origin::default(), 0);
//! assert!(node.next_command(0).is_none(), "waits for the estimate");
//! node.on_estimate(&ObstacleEstimate { epoch: 1, cycle: 0, ..Default::default() }, Origin::default(), 0);
//! let command = node.next_command(0).expect("answered");
//! assert_eq!((command.epoch, command.cycle), (1, 0));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use heapless::Deque;
use omnifuzz_common::counts::ReceiverCounts;
use omnifuzz_common::intake::{Admission, Intake, Origin, Sequence};
use omnifuzz_common::math;
use omnifuzz_common::messages::{
    CommandFlags, EstimateFlags, ObstacleEstimate, SensorFrame, TrackStatus, WheelCommand,
};
use omnifuzz_common::obstacle::ObstacleState;

use crate::Controller;
use crate::turn_rate::TurnRate;
use omnifuzz_common::guard::TrackMotion;

/// Frames kept while waiting for their estimates, and estimates kept while waiting for
/// their frames.
const WINDOW: usize = 16;

/// How long a frame may wait for its estimate before the controller answers it alone,
/// even if frames are not advancing (lockstep with a dead estimator). Far above any
/// honest delay, so a live estimator is always waited for in lockstep.
pub const ESTIMATE_WAIT_NS: u64 = 250_000_000;

/// How long the driver may sleep with nothing to wait for before looking again.
pub const IDLE_WAIT_NS: u64 = 100_000_000;

/// When the driver must call the node again at the latest, and on what it may sleep.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WakePlan {
    /// Call [`ControllerNode::next_command`] again by then (CLOCK_MONOTONIC, ns).
    pub deadline_ns: u64,
    /// Whether frames must wake the driver too. While estimates flow they need not: each
    /// estimate's frame is always queued first (the plant publishes before it notifies),
    /// and a second wake-up per cycle would sit on the loop's path (measured: it doubled
    /// the estimator hop). Frames must wake it when there is no estimate yet, when one is
    /// overdue (the degraded modes answer frames) or while an estimate waits for its frame.
    pub listen_frames: bool,
}

/// Whether a frame arrival ended the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameIntake {
    /// The frame was taken (or rejected and counted).
    Taken,
    /// The plant ended the run.
    EndOfRun,
}

/// The controller's per-frame behaviour.
#[derive(Debug, Clone)]
pub struct ControllerNode {
    controller: Controller,
    period_s: f64,
    coast_check_ns: u64,
    stop_after_cycles: u64,
    frames: Intake,
    estimates: Intake,
    /// Recent frames with the time each arrived.
    window: Deque<(SensorFrame, u64), WINDOW>,
    /// Estimates waiting for their frame.
    waiting: Deque<ObstacleEstimate, WINDOW>,
    last_estimate: Option<ObstacleEstimate>,
    last_estimate_rx: Option<u64>,
    /// Lockstep: only a gone estimator makes an estimate overdue.
    lockstep: bool,
    estimator_gone: bool,
    /// Lockstep: when the driver last looked whether the estimator lives.
    looked_for_estimator: Option<u64>,
    /// The newest frame answered, `(epoch, cycle)`.
    answered: Option<(u64, u64)>,
    processed: u64,
    degraded: u64,
    unanswerable: u64,
    resets: u64,
    /// The obstacle's turn rate, for the guard (kept only when there is one).
    turn: Option<TurnRate>,
    /// `(epoch, cycle)` of the first lost estimate since the track was last current: a
    /// lost track is remembered from there for `remember_lost_s` ([`Self::remembered`]).
    lost_since: Option<(u64, u64)>,
}

impl ControllerNode {
    /// A node for a loop at `rate_hz`.
    pub fn new(controller: Controller, rate_hz: f64) -> ControllerNode {
        let cfg = controller.config();
        let turn = cfg.guard.map(|g| TurnRate::new(g.turn_window_s));
        let period_ns = math::round(1e9 / rate_hz) as u64;
        ControllerNode {
            period_s: 1.0 / rate_hz,
            coast_check_ns: (cfg.coast_after_cycles as u64 + 1) * period_ns,
            stop_after_cycles: math::ceil(cfg.stop_after_s * rate_hz) as u64,
            controller,
            frames: Intake::default(),
            estimates: Intake::default(),
            window: Deque::new(),
            waiting: Deque::new(),
            last_estimate: None,
            last_estimate_rx: None,
            lockstep: false,
            estimator_gone: false,
            looked_for_estimator: None,
            answered: None,
            processed: 0,
            degraded: 0,
            unanswerable: 0,
            resets: 0,
            turn,
            lost_since: None,
        }
    }

    /// Lockstep mode (see the module docs): waiting never makes an estimate overdue.
    pub fn set_lockstep(&mut self, lockstep: bool) {
        self.lockstep = lockstep;
    }

    /// Whether the estimator process is gone (dead, not merely slow); an estimate arriving
    /// says it is back.
    pub fn estimator_gone(&mut self, gone: bool) {
        self.estimator_gone = gone;
    }

    /// Lockstep: whether the driver should look now whether the estimator lives, and say
    /// so with [`ControllerNode::estimator_gone`] — only once the newest frame has waited
    /// [`ESTIMATE_WAIT_NS`] for its estimate, and then at most every `ESTIMATE_WAIT_NS`. A
    /// look at any other moment (a claim not yet taken at start-up, a process being
    /// restarted) must not change a deterministic run; every driver asks this.
    pub fn estimator_check_due(&mut self, now_ns: u64) -> bool {
        let waited =
            self.unanswered_since().is_some_and(|since| now_ns.saturating_sub(since) >= ESTIMATE_WAIT_NS);
        let rested = self.looked_for_estimator.is_none_or(|t| now_ns.saturating_sub(t) >= ESTIMATE_WAIT_NS);
        let due = self.lockstep && waited && rested;
        if due {
            self.looked_for_estimator = Some(now_ns);
        }
        due
    }

    /// When the newest frame, still unanswered, arrived.
    pub fn unanswered_since(&self) -> Option<u64> {
        self.window.back().filter(|(f, _)| !self.is_answered(f.epoch, f.cycle)).map(|(_, rx)| *rx)
    }

    /// Believe frames from `plant` only.
    pub fn follow_plant(&mut self, plant: Origin) {
        self.frames.follow(plant);
    }

    /// Believe estimates from `estimator` only.
    pub fn follow_estimator(&mut self, estimator: Origin) {
        self.estimates.follow(estimator);
    }

    /// The publishers believed: `(plant, estimator)`.
    pub fn owners(&self) -> (Option<Origin>, Option<Origin>) {
        (self.frames.owner(), self.estimates.owner())
    }

    fn is_answered(&self, epoch: u64, cycle: u64) -> bool {
        self.answered.is_some_and(|(e, c)| e == epoch && c >= cycle)
    }

    /// Takes a frame that arrived at `now_ns`.
    pub fn on_frame(&mut self, f: &SensorFrame, origin: Origin, now_ns: u64) -> FrameIntake {
        match self.frames.admit(f, origin) {
            Admission::Rejected(_) => return FrameIntake::Taken,
            Admission::EndOfRun => return FrameIntake::EndOfRun,
            Admission::Accepted(Sequence::Restart) => {
                self.window.clear();
                self.waiting.clear();
                if self.last_estimate.is_some_and(|e| e.epoch != f.epoch) {
                    self.last_estimate = None;
                }
                self.resets += 1;
            }
            // Skipped periods: the frames that remain are still good.
            Admission::Accepted(Sequence::Gap(_) | Sequence::Next) => {}
        }
        if self.window.is_full() {
            self.window.pop_front();
        }
        let _ = self.window.push_back((*f, now_ns));
        FrameIntake::Taken
    }

    /// Takes an estimate that arrived at `now_ns`.
    pub fn on_estimate(&mut self, e: &ObstacleEstimate, origin: Origin, now_ns: u64) {
        if matches!(self.estimates.admit(e, origin), Admission::Rejected(_)) {
            return;
        }
        if self.waiting.is_full() {
            self.waiting.pop_front();
            self.unanswerable += 1;
        }
        self.estimator_gone = false;
        self.last_estimate_rx = Some(now_ns);
        if e.track_status() == Some(TrackStatus::Lost) {
            if self.lost_since.is_none_or(|(epoch, _)| epoch != e.epoch) {
                self.lost_since = Some((e.epoch, e.cycle));
            }
        } else {
            self.lost_since = None;
        }
        let _ = self.waiting.push_back(*e);
    }

    /// The next command to send at `now_ns`, if any: first the frames whose estimates
    /// have come, then — once — a degraded answer to the newest frame if its estimate is
    /// overdue. Call until `None`. Its `compute_ns` and `t_command_ns` are the driver's to
    /// stamp.
    pub fn next_command(&mut self, now_ns: u64) -> Option<WheelCommand> {
        // The frame and estimate are read where they lie (a frame is 128 bytes, an
        // estimate 224): this runs every cycle, in every sweep.
        while let Some(e) = self.waiting.front() {
            // From the newest: an estimate answers the latest frame but in a fault, and the
            // window's frames are in order with no (epoch, cycle) twice (the intake admits
            // each once; a restart clears it), so this finds what a forward scan would.
            let found = self.window.iter().rev().find(|(f, _)| f.epoch == e.epoch && f.cycle == e.cycle);
            let Some((f, _)) = found else {
                let newest = self.window.back().map(|(f, _)| (f.epoch, f.cycle));
                if newest.is_some_and(|(ep, c)| ep != e.epoch || c > e.cycle) {
                    // Its frame is gone (or of another run): it can never be answered.
                    self.waiting.pop_front();
                    self.unanswerable += 1;
                    continue;
                }
                break;
            };
            if let Some(turn) = &mut self.turn {
                let o = e.obstacle();
                turn.observe(e.epoch, e.cycle, self.period_s, (o.vx, o.vy), velocity_sigma(e));
            }
            // Already answered while coasting, it has no command; the estimate still
            // refreshes the track.
            let answer = (f.epoch, f.cycle);
            if self.is_answered(answer.0, answer.1) {
                self.last_estimate = self.waiting.pop_front();
                continue;
            }
            let command = self.compose(f, e, 0, Answer::Normal, now_ns);
            self.last_estimate = self.waiting.pop_front();
            self.answered = Some(answer);
            self.processed += 1;
            return Some(command);
        }
        // By reference: this runs again, to find nothing to do, after every answer.
        let (f, rx) = self.window.back()?;
        let (epoch, cycle, rx) = (f.epoch, f.cycle, *rx);
        if self.is_answered(epoch, cycle) {
            return None;
        }
        let last = self.last_estimate.as_ref().filter(|e| e.epoch == epoch);
        let age = last.map(|e| cycle.saturating_sub(e.cycle));
        // Without any estimate yet (start-up, a new run) only waiting counts: the first
        // estimate legitimately takes a moment.
        let waited = now_ns.saturating_sub(rx) >= ESTIMATE_WAIT_NS;
        let coast_after = self.controller.config().coast_after_cycles as u64;
        let overdue =
            if self.lockstep { self.estimator_gone } else { waited || age.is_some_and(|a| a > coast_after) };
        if !overdue {
            return None;
        }
        let cmd = match (last, age) {
            (Some(e), Some(a)) if a <= self.stop_after_cycles => self.compose(f, e, a, Answer::Coast, now_ns),
            (e, _) => {
                self.compose(f, &e.copied().unwrap_or_default(), age.unwrap_or(0), Answer::Stop, now_ns)
            }
        };
        self.answered = Some((epoch, cycle));
        self.degraded += 1;
        Some(cmd)
    }

    /// When to be called again, and whether frames must wake the driver (see [`WakePlan`]).
    pub fn wake_plan(&self, now_ns: u64) -> WakePlan {
        let mut deadline_ns = match self.window.back() {
            Some((f, rx)) if !self.is_answered(f.epoch, f.cycle) => rx + ESTIMATE_WAIT_NS,
            _ => now_ns + IDLE_WAIT_NS,
        };
        let listen_frames = match self.last_estimate_rx {
            Some(t) if t + self.coast_check_ns > now_ns && self.waiting.is_empty() => {
                deadline_ns = deadline_ns.min(t + self.coast_check_ns);
                false
            }
            _ => true,
        };
        WakePlan { deadline_ns, listen_frames }
    }

    /// The counts so far.
    pub fn counts(&self) -> ReceiverCounts {
        ReceiverCounts {
            processed: self.processed,
            degraded: self.degraded,
            rejected: self.frames.rejected() + self.estimates.rejected() + self.unanswerable,
            foreign: self.frames.foreign() + self.estimates.foreign(),
            malformed: self.frames.malformed() + self.estimates.malformed(),
            resets: self.resets,
            misstamped: 0,
        }
    }

    /// Answers frame `f` from estimate `e`, which is `age` cycles older than the frame (0
    /// normally; more when coasting).
    fn compose(
        &self,
        f: &SensorFrame,
        e: &ObstacleEstimate,
        age: u64,
        how: Answer,
        now_ns: u64,
    ) -> WheelCommand {
        let robot = f.robot_state();
        let seen: ObstacleState = e.obstacle().extrapolate(age as f64 * self.period_s);
        let mut flags = CommandFlags::NONE;
        let (torques, force, alpha, fuzzy, accel) = match how {
            Answer::Stop => {
                flags |= CommandFlags::STOPPING;
                (self.controller.stop(&robot, self.period_s), 0.0, 0.0, [f64::NAN; 5], [f64::NAN; 3])
            }
            Answer::Normal | Answer::Coast => {
                let coast = if how == Answer::Coast { self.controller.config().coast_margin_m } else { 0.0 };
                let motion = self.turn.map_or(TrackMotion::default(), |t| TrackMotion {
                    turn_rate: t.rate(),
                    velocity_sigma: velocity_sigma(e),
                });
                let (obstacle, margin) =
                    if e.is_current() { (Some(seen), coast) } else { self.remembered(e, f.cycle, coast) };
                let out = self.controller.step_to(f.target, &robot, obstacle, motion, margin);
                flags = flags
                    .with(CommandFlags::SATURATED, out.saturated)
                    .with(CommandFlags::FIS_DEFAULTED, out.fis_defaulted)
                    .with(CommandFlags::COASTING, age > 0);
                let i = &out.inputs;
                let a = out.desired_accel;
                (
                    out.torques,
                    out.force,
                    out.alpha,
                    [i.r2, i.theta1, i.theta2, i.r12, i.reference],
                    [a.x, a.y, a.z],
                )
            }
        };
        let fresh = age == 0;
        WheelCommand {
            flags,
            epoch: f.epoch,
            cycle: f.cycle,
            t_sensor_ns: f.t_sensor_ns,
            t_estimate_ns: if fresh { e.t_estimate_ns } else { now_ns },
            torques: [torques[0], torques[1], torques[2]],
            force,
            alpha,
            fuzzy_inputs: fuzzy,
            estimate: seen.to_eq8(),
            estimate_trace: e.covariance_trace(),
            estimate_nis: if fresh { e.nis } else { f64::NAN },
            estimate_status: e.status,
            estimate_flags: if fresh { e.flags } else { EstimateFlags::NONE },
            estimate_compute_ns: if fresh { e.compute_ns } else { 0 },
            desired_accel: accel,
            ..Default::default()
        }
    }
}

impl ControllerNode {
    /// A lost track at frame `cycle`, while `remember_lost_s` has not passed since it was
    /// lost: the estimate as it was then (the filter holds it), extrapolated on its
    /// velocity to the frame, taken nearer by the coasting margin plus σ_v × the time
    /// since. The estimator loses a track after `lost_after_s` without a measurement: a
    /// camera blind for a second, or an obstacle out of its view beside the robot, and a
    /// controller that forgot it at once turned back into it (sweep families burst-drops
    /// and escort). `(None, 0)`: forgotten, or never lost.
    fn remembered(&self, e: &ObstacleEstimate, cycle: u64, coast: f64) -> (Option<ObstacleState>, f64) {
        let keep = self.controller.config().remember_lost_s;
        match self.lost_since {
            Some((epoch, since)) if epoch == e.epoch && e.track_status() == Some(TrackStatus::Lost) => {
                let dt = cycle.saturating_sub(since) as f64 * self.period_s;
                if dt >= keep {
                    return (None, 0.0);
                }
                let margin = self.controller.config().coast_margin_m.max(coast) + velocity_sigma(e) * dt;
                (Some(e.obstacle().extrapolate(dt)), margin)
            }
            _ => (None, 0.0),
        }
    }
}

/// The standard deviation of an estimate's velocity, m/s: √(P[ẋẋ] + P[ẏẏ]) of eq. 8's
/// state order (x, ẋ, y, ẏ).
fn velocity_sigma(e: &ObstacleEstimate) -> f64 {
    let v = e.covariance[5] + e.covariance[15];
    // A covariance that is no number trusts nothing (the link refuses one; a bug would not).
    if v.is_finite() { math::sqrt(v.max(0.0)) } else { f64::INFINITY }
}

/// How a frame is answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Answer {
    Normal,
    Coast,
    Stop,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fuzzy::Fis;
    use crate::systems;
    use omnifuzz_common::scenario::ControllerConfig;

    const RATE: f64 = 1000.0;
    const PERIOD_NS: u64 = 1_000_000;
    const O: Origin = Origin(0);

    fn node() -> ControllerNode {
        node_with(ControllerConfig::default())
    }

    fn node_with(config: ControllerConfig) -> ControllerNode {
        let fis = |n| Fis::from_fis_str(systems::builtin(n).unwrap(), n).unwrap();
        let c = Controller::builder(fis("force"), fis("angle"))
            .config(config)
            .target([7.2, 0.8])
            .build()
            .unwrap();
        let mut n = ControllerNode::new(c, RATE);
        n.follow_plant(O);
        n.follow_estimator(O);
        n
    }

    fn frame(cycle: u64) -> SensorFrame {
        SensorFrame {
            epoch: 1,
            cycle,
            robot: [6.0, 10.0, 0.0, 0.1, -0.3, 0.0],
            target: [7.2, 0.8],
            ..Default::default()
        }
    }

    fn estimate(cycle: u64) -> ObstacleEstimate {
        ObstacleEstimate {
            epoch: 1,
            cycle,
            status: TrackStatus::Tracking.to_wire(),
            state: [6.0, 0.5, 5.0, 0.0],
            covariance: [0.0; 16],
            ..Default::default()
        }
    }

    /// Frame `k` at `t = k·T`; its estimate too if `with_estimate`; returns what the node
    /// answered at that moment.
    fn cycle(n: &mut ControllerNode, k: u64, with_estimate: bool) -> Vec<WheelCommand> {
        let now = k * PERIOD_NS;
        n.on_frame(&frame(k), O, now);
        if with_estimate {
            n.on_estimate(&estimate(k), O, now);
        }
        std::iter::from_fn(|| n.next_command(now)).collect()
    }

    fn mode(c: &WheelCommand) -> &'static str {
        if c.flags.contains(CommandFlags::STOPPING) {
            "stop"
        } else if c.flags.contains(CommandFlags::COASTING) {
            "coast"
        } else {
            "normal"
        }
    }

    #[test]
    fn steers_to_the_waypoint_the_frame_names_from_its_first_frame() {
        // A fresh node (a controller restarted mid-route) knows nothing of the route: the
        // frame's leg and waypoint are all it needs, whatever it was built with.
        let mut n = node();
        let f = SensorFrame { leg: 2, target: [2.0, 10.0], ..frame(0) };
        n.on_frame(&f, O, 0);
        n.on_estimate(&estimate(0), O, 0);
        let c = n.next_command(0).unwrap();
        let r2 = c.fuzzy_inputs[0];
        assert!((r2 - 4.0).abs() < 1e-12, "R2 is the distance to (2, 10): {r2}");
        // Towards −x, where that waypoint is.
        assert!(c.desired_accel[0] < 0.0, "{:?}", c.desired_accel);
    }

    #[test]
    fn answers_each_frame_once_from_its_estimate() {
        let mut n = node();
        for k in 0..10 {
            let out = cycle(&mut n, k, true);
            assert_eq!(out.len(), 1);
            assert_eq!((out[0].cycle, mode(&out[0])), (k, "normal"));
        }
        // A repeated estimate answers nothing twice.
        n.on_estimate(&estimate(9), O, 10 * PERIOD_NS);
        assert!(n.next_command(10 * PERIOD_NS).is_none());
        assert_eq!(n.counts().processed, 10);
    }

    #[test]
    fn coasts_after_coast_after_cycles_missing_estimates_then_stops_after_stop_after_s() {
        let mut n = node();
        let coast_after = n.controller.config().coast_after_cycles as u64;
        let stop_after = (n.controller.config().stop_after_s * RATE).ceil() as u64;
        for k in 0..5 {
            cycle(&mut n, k, true);
        }
        let mut modes = Vec::new();
        for k in 5..5 + stop_after + 200 {
            let out = cycle(&mut n, k, false);
            modes.push(out.first().map(|c| (c.cycle, mode(c))));
        }
        // The first `coast_after` frames wait for their estimates (nothing is sent)…
        assert!(modes[..coast_after as usize].iter().all(Option::is_none), "{:?}", &modes[..5]);
        // …then each frame is answered alone: coasting while the estimate is at most
        // stop_after_s old, stopping beyond.
        let answered: Vec<_> = modes[coast_after as usize..].iter().map(|m| m.unwrap()).collect();
        let coasting = answered.iter().take_while(|(_, m)| *m == "coast").count() as u64;
        assert_eq!(coasting, stop_after - coast_after, "coast until the estimate is stop_after_s old");
        assert!(answered[coasting as usize..].iter().all(|(_, m)| *m == "stop"));
        assert_eq!(n.counts().degraded, answered.len() as u64);
    }

    /// A node that has answered cycles 0..k normally.
    fn node_after(k: u64) -> ControllerNode {
        let mut n = node();
        for c in 0..k {
            cycle(&mut n, c, true);
        }
        n
    }

    #[test]
    fn a_coasted_estimate_is_extrapolated_and_its_margin_applied() {
        let mut n = node_after(5);
        let coast_after = n.controller.config().coast_after_cycles as u64;
        let mut out = Vec::new();
        for k in 5..=5 + coast_after {
            out = cycle(&mut n, k, false);
        }
        let c = out.first().expect("coasting answer");
        assert_eq!(mode(c), "coast");
        let age = c.cycle - 4;
        let want = estimate(4).obstacle().extrapolate(age as f64 / RATE);
        assert_eq!(c.estimate, want.to_eq8());
        assert!(c.estimate_nis.is_nan());
    }

    #[test]
    fn fresh_estimates_bring_it_back_to_normal() {
        let mut n = node_after(5);
        for k in 5..200 {
            cycle(&mut n, k, false);
        }
        let out = cycle(&mut n, 200, true);
        assert_eq!(out.len(), 1);
        assert_eq!((out[0].cycle, mode(&out[0])), (200, "normal"));
    }

    #[test]
    fn without_any_estimate_it_waits_then_stops() {
        let mut n = node();
        n.on_frame(&frame(0), O, 0);
        assert!(n.next_command(ESTIMATE_WAIT_NS - 1).is_none(), "the first estimate may take a moment");
        let plan = n.wake_plan(0);
        assert!(plan.listen_frames && plan.deadline_ns == ESTIMATE_WAIT_NS);
        let c = n.next_command(ESTIMATE_WAIT_NS).expect("answered alone after the wait");
        assert_eq!(mode(&c), "stop");
    }

    #[test]
    fn in_lockstep_a_slow_estimator_is_waited_for_and_only_a_gone_one_is_coasted_around() {
        let mut n = node_after(5);
        n.set_lockstep(true);
        // Frame 5 waits, however long: a stall must not change a lockstep trajectory.
        n.on_frame(&frame(5), O, 5 * PERIOD_NS);
        assert!(n.next_command(5 * PERIOD_NS + 100 * ESTIMATE_WAIT_NS).is_none());
        assert_eq!(n.unanswered_since(), Some(5 * PERIOD_NS));
        // The estimator died: frames are answered alone, coasting, one per frame.
        n.estimator_gone(true);
        let c = n.next_command(5 * PERIOD_NS + 100 * ESTIMATE_WAIT_NS).expect("answered alone");
        assert_eq!((c.cycle, mode(&c)), (5, "coast"));
        // It is back: normal again.
        let out = cycle(&mut n, 6, true);
        assert_eq!((out[0].cycle, mode(&out[0])), (6, "normal"));
    }

    #[test]
    fn while_estimates_flow_frames_need_not_wake_it() {
        let n = node_after(3);
        let plan = n.wake_plan(3 * PERIOD_NS);
        assert!(!plan.listen_frames);
        let coast_after = n.controller.config().coast_after_cycles as u64;
        assert_eq!(plan.deadline_ns, 2 * PERIOD_NS + (coast_after + 1) * PERIOD_NS);
    }

    #[test]
    fn an_estimate_waits_for_its_frame_and_one_whose_frame_is_gone_is_dropped() {
        let mut n = node_after(2);
        // The estimate of cycle 2 arrives before its frame (a spinning estimator).
        n.on_estimate(&estimate(2), O, 2 * PERIOD_NS);
        assert!(n.next_command(2 * PERIOD_NS).is_none());
        assert!(n.wake_plan(2 * PERIOD_NS).listen_frames, "its frame must wake us");
        n.on_frame(&frame(2), O, 2 * PERIOD_NS);
        assert_eq!(n.next_command(2 * PERIOD_NS).map(|c| c.cycle), Some(2));
        // An estimate of a cycle older than the newest frame that has no frame: dropped.
        n.on_frame(&frame(40), O, 3 * PERIOD_NS);
        let rejected = n.counts().rejected;
        n.on_estimate(&estimate(30), O, 3 * PERIOD_NS);
        let _ = n.next_command(3 * PERIOD_NS);
        assert_eq!(n.counts().rejected, rejected + 1);
    }

    #[test]
    fn a_new_epoch_is_followed_and_the_old_estimate_forgotten() {
        let mut n = node_after(5);
        let f = SensorFrame { epoch: 2, cycle: 0, ..frame(0) };
        n.on_frame(&f, O, 0);
        assert_eq!(n.counts().resets, 2);
        let e = ObstacleEstimate { epoch: 2, cycle: 0, ..estimate(0) };
        n.on_estimate(&e, O, 0);
        let c = n.next_command(0).unwrap();
        assert_eq!((c.epoch, c.cycle, mode(&c)), (2, 0, "normal"));
    }

    #[test]
    fn a_lost_track_is_remembered_for_remember_lost_s_moving_on_then_forgotten() {
        let remembering =
            |keep: f64| node_with(ControllerConfig { remember_lost_s: keep, ..Default::default() });
        // Lost at cycle 0 just ahead of the robot, drifting across its path at 0.5 m/s.
        let lost = |k| ObstacleEstimate {
            status: TrackStatus::Lost.to_wire(),
            state: [6.4, 0.5, 9.4, 0.0],
            covariance: [0.0; 16],
            ..estimate(k)
        };
        let answer = |n: &mut ControllerNode, k: u64| {
            n.on_frame(&frame(k), O, k * PERIOD_NS);
            n.on_estimate(&lost(k), O, k * PERIOD_NS);
            n.next_command(k * PERIOD_NS).unwrap()
        };
        let mut forgetful = remembering(0.0);
        let mut keeping = remembering(3.0);
        let first = (answer(&mut forgetful, 0), answer(&mut keeping, 0));
        assert_eq!(first.0.fuzzy_inputs[3], 1e6, "forgotten at once: no obstacle");
        assert!(
            first.1.fuzzy_inputs[3] < 1e6 && first.1.alpha != first.0.alpha,
            "{:?}",
            first.1.fuzzy_inputs
        );
        // 1 s on it is where the lost estimate's velocity took it, and still avoided …
        let later = answer(&mut keeping, 1000);
        assert!(later.fuzzy_inputs[3] < 1e6);
        assert_ne!(later.fuzzy_inputs[1], first.1.fuzzy_inputs[1], "its bearing moved on with it");
        // … until remember_lost_s has passed.
        assert_eq!(answer(&mut keeping, 3001).fuzzy_inputs[3], 1e6);
        // A track found again is current, and its next loss starts the clock again.
        keeping.on_frame(&frame(3002), O, 3002 * PERIOD_NS);
        keeping.on_estimate(&estimate(3002), O, 3002 * PERIOD_NS);
        let _ = keeping.next_command(3002 * PERIOD_NS);
        assert!(answer(&mut keeping, 3003).fuzzy_inputs[3] < 1e6);
    }

    #[test]
    fn a_lost_track_forgotten_at_once_steers_like_none_and_a_coasting_one_is_avoided() {
        // The obstacle right in the robot's way (it moves at (0.1, −0.3) from (6, 10)).
        let in_the_way = |status: TrackStatus| ObstacleEstimate {
            status: status.to_wire(),
            state: [6.1, 0.0, 9.6, 0.0],
            ..estimate(0)
        };
        let answer = |status: Option<TrackStatus>| {
            let mut n = node_with(ControllerConfig { remember_lost_s: 0.0, ..Default::default() });
            n.on_frame(&frame(0), O, 0);
            let e = status.map_or(
                ObstacleEstimate { status: TrackStatus::Uninitialized.to_wire(), ..estimate(0) },
                in_the_way,
            );
            n.on_estimate(&e, O, 0);
            n.next_command(0).unwrap()
        };
        let free = answer(None);
        let lost = answer(Some(TrackStatus::Lost));
        assert_eq!(
            (lost.alpha, lost.fuzzy_inputs),
            (free.alpha, free.fuzzy_inputs),
            "a lost track steers like no track"
        );
        for current in [TrackStatus::Tracking, TrackStatus::Coasting] {
            let c = answer(Some(current));
            assert_ne!(c.alpha, free.alpha, "{current:?} must be avoided");
        }
        // What the robot was told is still logged: the held estimate and its status.
        assert_eq!(lost.estimate_status, TrackStatus::Lost.to_wire());
    }
}
