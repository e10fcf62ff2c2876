//! The plant node: the plant process's whole per-cycle behaviour, without a transport or a
//! clock — commands and tick times in, frames and log rows out.
//!
//! **When a command takes effect** (the one rule of `sim`, lockstep and realtime, because
//! all three run this node): the command answering frame `k` drives the step from
//! `t_{k+1}` to `t_{k+2}`. Frame `k` is published at tick `k`, its answer arrives during
//! `[t_k, t_{k+1})` and is judged at tick `k+1`, and applied from then on — the one-sample
//! delay of any digital controller. Before the first answer the wheels get zero torque.
//!
//! At each tick the node:
//!
//! 1. judges the frame published at the previous tick: answered in time (its command is
//!    taken, its hops measured if [`PlantNode::measuring_latency`] asked) or a deadline
//!    miss; the [`Watchdog`] turns that into the period's mode; the cycle is logged and
//!    the end conditions are checked;
//! 2. steps the world one period on the torques decided before, and decides the next ones
//!    (the fresh command; the brake in a safe stop; else the held command);
//! 3. steps the world through the periods the driver skipped (it woke a whole period late
//!    or more: see `omnifuzz_common::clock::Ticker`) — each a period without a command for
//!    the watchdog, logged as skipped, with no frame;
//! 4. senses the world, judges the route on that state (`omnifuzz_common::route`: the
//!    frame carries the leg and its waypoint), and returns the frame to publish.
//!
//! ```
//! use omnifuzz_common::intake::Origin;
//! use omnifuzz_common::messages::WheelCommand;
//! use omnifuzz_common::record::CycleRow;
//! use omnifuzz_common::scenario::Scenario;
//! use omnifuzz_plant::{PlantNode, Start, Step, TickTime};
//! let s = Scenario::from_toml_str(r#"
//!     name = "demo"
//!     seed = 1
//!     [robot]
//!     start = [6.0, 10.0]
//!     [target]
//!     position = [7.2, 0.8]
//!     [obstacle.motion]
//!     kind = "constant-velocity"
//!     start = [4.0, 5.0]
//!     velocity = [0.2, 0.0]
//! "#, "demo.toml")?;
//! let mut node = PlantNode::new(&s, 1, Start::Fresh, None)?;
//! node.follow_controller(Origin::default());
//! let mut rows: Vec<CycleRow> = Vec::new();
//! let Step::Publish(frame) = node.tick(TickTime::at(0), &mut rows) else { panic!() };
//! assert_eq!((frame.epoch, frame.cycle), (1, 0));
//! let answer = WheelCommand { epoch: 1, cycle: 0, ..Default::default() };
//! node.offer(&answer, Origin::default(), 10);
//! let Step::Publish(next) = node.tick(TickTime::at(1_000_000), &mut rows) else { panic!() };
//! assert_eq!((next.cycle, rows.len(), rows[0].missed), (1, 1, false));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use hdrhistogram::Histogram;
use nalgebra::Vector3;
use omnifuzz_common::camera::CameraError;
use omnifuzz_common::guard::{Guard, TrackMotion, Verdict};
use omnifuzz_common::intake::{AnswerAdmission, AnswerIntake, Origin};
use omnifuzz_common::latency::{self, Hop, HopHistograms, LatencyStats};
use omnifuzz_common::messages::{CommandFlags, FrameFlags, SensorFrame, WheelCommand};
use omnifuzz_common::obstacle::ObstacleState;
use omnifuzz_common::record::{CycleRow, Outcome, PlantMode, RowSink, TickRecord, judge};
use omnifuzz_common::robot::{RobotState, WheelTorques};
use omnifuzz_common::route::RouteProgress;
use omnifuzz_common::scenario::{Motion, Scenario};
use serde::{Deserialize, Serialize};

use crate::{Observation, Plant, Watchdog, WatchdogCounts, zero_torque};

/// Where a plant starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    /// At cycle 0, from the scenario's start.
    Fresh,
    /// At `cycle`, continuing an earlier plant's run: the obstacle and every random
    /// stream are where an uninterrupted run would have them; the robot is at `robot` on
    /// leg `leg` of the route, or at the scenario's start on leg 0 if `None`.
    Continue {
        /// The first cycle to run.
        cycle: u64,
        /// The robot's state then and the leg it was on (a resumed run).
        robot: Option<(RobotState, u64)>,
    },
}

/// When the driver woke for a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickTime {
    /// CLOCK_MONOTONIC at the tick, ns (any monotonic count in a simulation).
    pub now_ns: u64,
    /// How late the tick woke, ns (None when the loop is not clocked: lockstep, sim).
    pub late_ns: Option<u64>,
    /// Periods the driver skipped before this tick (it woke a period or more late).
    pub skipped: u64,
}

impl TickTime {
    /// An unclocked tick at `now_ns` (lockstep, sim).
    pub fn at(now_ns: u64) -> TickTime {
        TickTime { now_ns, late_ns: None, skipped: 0 }
    }
}

/// What a tick produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// Publish this frame (its `t_sensor_ns` is the transport's to stamp).
    Publish(SensorFrame),
    /// The run is over.
    End(Outcome),
    /// The simulation left what the loop can carry: an error, not a result.
    Diverged(Divergence),
}

/// The robot's state became non-finite or larger than a message may carry
/// (`messages::MAX_MAGNITUDE`): the scenario's parameters make the integration blow up,
/// and every frame would be refused by the receivers.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "the simulation diverged at cycle {cycle}: the robot's state {robot:?} is beyond what the loop's \
     messages carry (|value| ≤ 1e6); check the scenario's robot.params and controller gains"
)]
pub struct Divergence {
    /// The first cycle with the bad state.
    pub cycle: u64,
    /// The state.
    pub robot: RobotState,
}

fn check_state(cycle: u64, r: &RobotState) -> Result<(), Divergence> {
    let ok =
        r.to_array().iter().all(|v| v.is_finite() && v.abs() <= omnifuzz_common::messages::MAX_MAGNITUDE);
    if ok { Ok(()) } else { Err(Divergence { cycle, robot: *r }) }
}

/// The plant's account of its run (`timing.json`, with the driver's additions).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PlantStats {
    /// Ticks the plant ran.
    pub ticks: u64,
    /// The monotonic time from the first tick to the last, s.
    pub elapsed_s: f64,
    /// Frames whose command was not in by the next tick.
    pub deadline_misses: u64,
    /// Commands that arrived after their deadline (each is also a miss).
    pub late_commands: u64,
    /// What the watchdog did.
    #[serde(flatten)]
    pub watchdog: WatchdogCounts,
    /// Ticks woken a period or more late (what the timer floor's late wake-ups count).
    pub tick_overruns: u64,
    /// Periods skipped after them (logged as overrun cycles).
    pub skipped_periods: u64,
    /// Commands rejected (foreign ones included).
    pub rejected_messages: u64,
    /// Commands rejected because another publisher than the controller sent them.
    #[serde(default)]
    pub foreign_messages: u64,
    /// Commands rejected as malformed (a wrong version, NaN or out-of-range torques).
    #[serde(default)]
    pub malformed_messages: u64,
    /// Commands whose timestamps were out of order, their hops not measured
    /// ([`omnifuzz_common::counts::ReceiverCounts::misstamped`]).
    #[serde(default)]
    pub misstamped_commands: u64,
    /// The per-hop distributions.
    pub timing: latency::Timing,
    /// Compute time inside the estimator, as reported in the messages.
    pub estimator_compute: LatencyStats,
    /// Compute time inside the controller.
    pub controller_compute: LatencyStats,
}

/// The latency distributions a plant process keeps (realtime or lockstep).
#[derive(Debug, Clone)]
struct Latencies {
    hops: HopHistograms,
    estimator_compute: Histogram<u64>,
    controller_compute: Histogram<u64>,
}

/// The plant's per-cycle behaviour (see the module docs).
#[derive(Debug, Clone)]
pub struct PlantNode {
    world: Plant,
    scenario: Scenario,
    epoch: u64,
    /// The cycle of the next frame.
    next_cycle: u64,
    /// Where on its route the robot is (judged at every sensed cycle).
    route: RouteProgress,
    /// The last cycle a run may reach, and the outcome if it does.
    max_cycle: u64,
    at_max: Outcome,
    commands: AnswerIntake,
    watchdog: Watchdog,
    /// The safe stop's evasion (`watchdog.evade`): the guard over braking, and what it
    /// knows of the obstacle's motion (the truth: for the moving arm, its turn rate).
    evade: Option<(Guard, TrackMotion)>,
    /// The torques of the step being decided.
    applied: WheelTorques,
    /// The frame published at the last tick, awaiting its answer.
    awaiting: Option<(Observation, f64)>,
    /// Its answer, once taken, with the time it was taken.
    answer: Option<(WheelCommand, u64)>,
    /// Where latencies are measured (a realtime run); `None` on a simulated clock, where
    /// they are all 0 and the histograms (1.6 MB zeroed per run) would cost a sweep more
    /// than its short runs' simulation.
    latency: Option<Box<Latencies>>,
    ticks: u64,
    first_tick_ns: Option<u64>,
    last_tick_ns: u64,
    misses: u64,
    /// Commands whose stamps were out of order (their hops not measured).
    misstamped: u64,
    tick_overruns: u64,
    skipped_periods: u64,
}

impl PlantNode {
    /// A node for scenario `s` in run `epoch`, starting at `start`, stopping after
    /// `duration_s` of simulated time if given (before the scenario's own timeout).
    pub fn new(
        s: &Scenario,
        epoch: u64,
        start: Start,
        duration_s: Option<f64>,
    ) -> Result<PlantNode, CameraError> {
        let mut world = Plant::new(s)?;
        let mut route = RouteProgress::default();
        if let Start::Continue { cycle, robot } = start {
            world.fast_forward(cycle);
            if let Some((r, leg)) = robot {
                world.set_robot(r);
                route = RouteProgress::on_leg(leg);
            }
        }
        let by_duration = duration_s.map(|d| (d * s.rate_hz).round() as u64).filter(|&c| c <= s.max_cycles());
        Ok(PlantNode {
            next_cycle: world.cycle(),
            route,
            world,
            scenario: s.clone(),
            epoch,
            max_cycle: by_duration.unwrap_or(s.max_cycles()),
            at_max: if by_duration.is_some() { Outcome::Stopped } else { Outcome::Timeout },
            commands: AnswerIntake::new(epoch),
            watchdog: Watchdog::new(s.watchdog.hold_cycles),
            evade: s.watchdog.evade.then(|| {
                let p = &s.robot.params;
                let guard = Guard::new(
                    s.controller.guard.unwrap_or_default(),
                    p.radius_m + s.obstacle.radius_m,
                    p.mass_kg,
                    s.controller.damping,
                    s.watchdog.evade_force_n,
                );
                let turn_rate = match s.obstacle.motion {
                    Motion::Circular { angular_speed, .. } => angular_speed,
                    _ => 0.0,
                };
                (guard, TrackMotion { turn_rate, velocity_sigma: 0.0 })
            }),
            applied: zero_torque(),
            awaiting: None,
            answer: None,
            latency: None,
            ticks: 0,
            first_tick_ns: None,
            last_tick_ns: 0,
            misses: 0,
            misstamped: 0,
            tick_overruns: 0,
            skipped_periods: 0,
        })
    }

    /// Measures latencies (hops, lateness, compute times) into histograms, allocated here,
    /// before the loop, and logs the watchdog's steps in and out of the safe stop: what the
    /// plant process does (realtime or lockstep). Without it [`PlantNode::stats`] has no
    /// timing and the log no safe stops, which is right on `sim`'s simulated clock (its
    /// summary counts them).
    pub fn measuring_latency(mut self) -> PlantNode {
        // The process's log says when its watchdog stepped in, in wall-clock time.
        self.watchdog = self.watchdog.announcing();
        self.latency = Some(Box::new(Latencies {
            hops: HopHistograms::new(),
            estimator_compute: latency::histogram(),
            controller_compute: latency::histogram(),
        }));
        self
    }

    /// The run's epoch.
    pub fn epoch(&self) -> u64 {
        self.epoch
    }

    /// Believe commands from `controller` only (the publisher holding its claim).
    pub fn follow_controller(&mut self, controller: Origin) {
        self.commands.follow(controller);
    }

    /// The publisher whose commands are believed, if known.
    pub fn controller(&self) -> Option<Origin> {
        self.commands.owner()
    }

    /// Offers a command from `origin`, taken at `now_ns`.
    pub fn offer(&mut self, c: &WheelCommand, origin: Origin, now_ns: u64) -> AnswerAdmission {
        let awaited = match (&self.awaiting, &self.answer) {
            (Some((obs, _)), None) => Some(obs.cycle),
            _ => None,
        };
        let verdict = self.commands.admit(c, origin, awaited);
        if verdict == AnswerAdmission::Accepted {
            self.answer = Some((*c, now_ns));
        }
        verdict
    }

    /// Whether the frame published at the last tick has its answer (or none is awaited).
    pub fn answered(&self) -> bool {
        self.awaiting.is_none() || self.answer.is_some()
    }

    /// The cycle whose answer is awaited, if one is.
    pub fn awaited_cycle(&self) -> Option<u64> {
        self.awaiting.as_ref().filter(|_| self.answer.is_none()).map(|(o, _)| o.cycle)
    }

    /// One tick (see the module docs); rows go to `rows`.
    pub fn tick(&mut self, t: TickTime, rows: &mut impl RowSink) -> Step {
        self.ticks += 1;
        self.first_tick_ns.get_or_insert(t.now_ns);
        self.last_tick_ns = t.now_ns;
        if let (Some(late), Some(l)) = (t.late_ns, self.latency.as_mut()) {
            l.hops.record(Hop::TickLateness, late);
        }
        if let Some((obs, clearance)) = self.awaiting.take() {
            rows.push_tick(TickRecord {
                cycle: obs.cycle,
                tick_ns: t.now_ns,
                late_ns: t.late_ns,
                hops_ns: self.answer.as_ref().map(|(c, taken)| hops_of(c, *taken)),
            });
            // The answer is judged where `offer` put it, then cleared (not moved out: a
            // command is 224 bytes, and this runs every cycle).
            let end = self.judged_period(&obs, clearance, rows);
            self.answer = None;
            if let Some(outcome) = end {
                return Step::End(outcome);
            }
        }
        self.tick_overruns += (t.skipped > 0) as u64;
        for _ in 0..t.skipped {
            if let Some(outcome) = self.skipped_period(rows) {
                return Step::End(outcome);
            }
        }
        if let Err(d) = check_state(self.world.cycle(), self.world.robot()) {
            return Step::Diverged(d);
        }
        let obs = self.world.sense();
        let clearance = self.world.clearance(self.scenario.obstacle.radius_m);
        self.route.observe(&self.scenario.target, &obs.robot);
        let m = obs.measurement;
        let frame = SensorFrame {
            flags: FrameFlags::NONE
                .with(FrameFlags::MEASUREMENT_VALID, m.valid)
                .with(FrameFlags::AFTER_SKIP, t.skipped > 0),
            epoch: self.epoch,
            cycle: obs.cycle,
            sim_time: obs.t,
            robot: obs.robot.to_array(),
            pixel: [m.u, m.v],
            leg: self.route.leg(),
            target: self.route.waypoint(&self.scenario.target),
            ..Default::default()
        };
        self.awaiting = Some((obs, clearance));
        self.next_cycle = obs.cycle + 1;
        Step::Publish(frame)
    }

    /// Cycle `obs.cycle`, whose frame was published: judge its answer (`self.answer`),
    /// log it, step on. The caller clears `self.answer` afterwards, whatever this returns:
    /// left set, the next frame's answer would be refused and this one judged again.
    fn judged_period(
        &mut self,
        obs: &Observation,
        clearance: f64,
        rows: &mut impl RowSink,
    ) -> Option<Outcome> {
        let answer = self.answer.as_ref();
        match answer {
            Some((c, taken)) => {
                if let Some(m) = self.latency.as_mut() {
                    if !stamped_in_order(c, *taken) {
                        // A stamp left 0 (or from another clock) would read as a hop of
                        // the time since boot: counted, not measured.
                        self.misstamped += 1;
                    } else {
                        let [e, k, r, l] = hops_of(c, *taken);
                        m.hops.record(Hop::EstimatorHop, e);
                        m.hops.record(Hop::ControllerHop, k);
                        m.hops.record(Hop::ReturnHop, r);
                        m.hops.record(Hop::Loop, l);
                        latency::record(&mut m.controller_compute, c.compute_ns);
                        latency::record(&mut m.estimator_compute, c.estimate_compute_ns);
                    }
                }
            }
            None => self.misses += 1,
        }
        let mode = self.watchdog.period(answer.is_some());
        // The limit is the plant's to enforce, whatever the command's flag says: a
        // command beyond it is scaled (and logged as scaled) before it is applied.
        let scaled =
            answer.map(|(c, _)| (c.flags, self.world.params().saturate(&WheelTorques::from(c.torques))));
        let mut row = row_from(obs, clearance, self.applied, answer.map(|(c, _)| c));
        (row.plant_mode, row.leg) = (mode, self.route.leg());
        row.saturated |= scaled.is_some_and(|(_, (_, clipped))| clipped);
        rows.push_row(row);
        if let Some(end) = self.end_of(obs, clearance) {
            return Some(end);
        }
        self.world.advance(&self.applied);
        match scaled {
            // A controller that has gone blind (no estimate for `stop_after_s`) asks for a
            // stop; with `watchdog.evade` the plant carries it out as its own safe stop, the
            // one that knows where the obstacle is.
            Some((flags, _)) if self.evade.is_some() && flags.contains(CommandFlags::STOPPING) => {
                self.applied = self.brake()
            }
            Some((_, (torques, _))) => self.applied = torques,
            None if mode == PlantMode::SafeStop => self.applied = self.brake(),
            None => {}
        }
        None
    }

    /// A period the driver skipped: no frame, no answer — a silent period for the
    /// watchdog, logged as skipped; step on.
    fn skipped_period(&mut self, rows: &mut impl RowSink) -> Option<Outcome> {
        let mode = self.watchdog.period(false);
        if mode == PlantMode::SafeStop {
            self.applied = self.brake();
        }
        let obs = self.world.sense();
        let clearance = self.world.clearance(self.scenario.obstacle.radius_m);
        self.route.observe(&self.scenario.target, &obs.robot);
        let mut row = row_from(&obs, clearance, self.applied, None);
        (row.missed, row.skipped, row.plant_mode, row.leg) = (false, true, mode, self.route.leg());
        rows.push_row(row);
        self.skipped_periods += 1;
        if let Some(end) = self.end_of(&obs, clearance) {
            return Some(end);
        }
        self.world.advance(&self.applied);
        None
    }

    fn end_of(&self, obs: &Observation, clearance: f64) -> Option<Outcome> {
        judge(clearance, &self.route, self.scenario.stop_on_collision)
            .or((obs.cycle >= self.max_cycle).then_some(self.at_max))
    }

    /// The safe stop's torques: the brake, or with `watchdog.evade` a step aside when
    /// braking would stop the robot in the obstacle's path (the guard's prediction of
    /// braking is the damping alone, close to the brake's `brake_decel`).
    fn brake(&self) -> WheelTorques {
        let (params, robot) = (self.world.params(), self.world.robot());
        let (decel, period) = (self.scenario.watchdog.brake_decel, self.scenario.period_s());
        if let Some((guard, truth)) = &self.evade
            && let Verdict::Steer { direction: (ux, uy), force, .. } =
                guard.check(robot, &self.world.obstacle(), *truth, 0.0, (0.0, 0.0), 0.0)
        {
            let (m, b) = (params.mass_kg, self.scenario.controller.damping);
            let desired = Vector3::new(
                (force * ux - b * robot.vx) / m,
                (force * uy - b * robot.vy) / m,
                -(robot.omega / period).clamp(-decel, decel),
            );
            let u = params.feedback_linearize(robot, &desired).unwrap_or_else(Vector3::zeros);
            return params.saturate(&u).0;
        }
        params.brake(robot, decel, period)
    }

    /// The obstacle's true state now (at the last tick's frame): for a simulation that
    /// feeds the controller the truth instead of the estimate.
    pub fn true_obstacle(&self) -> ObstacleState {
        self.world.obstacle()
    }

    /// The frame that tells the receivers the run is over.
    pub fn end_of_run_frame(&self) -> SensorFrame {
        SensorFrame {
            flags: FrameFlags::END_OF_RUN,
            epoch: self.epoch,
            cycle: self.next_cycle,
            ..Default::default()
        }
    }

    /// The per-hop histograms (for `.hgrm` files), if latency is measured.
    pub fn hop_histograms(&self) -> Option<&HopHistograms> {
        self.latency.as_ref().map(|l| &l.hops)
    }

    /// The account so far.
    pub fn stats(&self) -> PlantStats {
        PlantStats {
            ticks: self.ticks,
            elapsed_s: self.first_tick_ns.map_or(0.0, |f| (self.last_tick_ns - f) as f64 * 1e-9),
            deadline_misses: self.misses,
            late_commands: self.commands.late(),
            watchdog: self.watchdog.counts(),
            tick_overruns: self.tick_overruns,
            skipped_periods: self.skipped_periods,
            rejected_messages: self.commands.rejected(),
            foreign_messages: self.commands.foreign(),
            malformed_messages: self.commands.malformed(),
            misstamped_commands: self.misstamped,
            timing: self.latency.as_ref().map(|l| l.hops.timing()).unwrap_or_default(),
            estimator_compute: self
                .latency
                .as_ref()
                .map(|l| LatencyStats::of(&l.estimator_compute))
                .unwrap_or_default(),
            controller_compute: self
                .latency
                .as_ref()
                .map(|l| LatencyStats::of(&l.controller_compute))
                .unwrap_or_default(),
        }
    }
}

/// Whether a command taken at `taken` carries real stamps in the order they were made:
/// none 0, the frame's and the estimate's before the command's, the command's before it
/// was taken. (An estimate older than the frame is allowed: a controller may answer from
/// the last one it has, copying its stamp.)
fn stamped_in_order(c: &WheelCommand, taken: u64) -> bool {
    let (s, e, k) = (c.t_sensor_ns, c.t_estimate_ns, c.t_command_ns);
    s != 0 && e != 0 && s <= k && e <= k && k <= taken
}

/// The estimator, controller, return hop and whole loop of a command taken at `taken`, ns,
/// from the stamps it carries.
fn hops_of(c: &WheelCommand, taken: u64) -> [u64; 4] {
    [
        c.t_estimate_ns.saturating_sub(c.t_sensor_ns),
        c.t_command_ns.saturating_sub(c.t_estimate_ns),
        taken.saturating_sub(c.t_command_ns),
        taken.saturating_sub(c.t_sensor_ns),
    ]
}

/// The log row of one cycle: what the plant showed, and what the command that answered it
/// (if any) echoes of the estimate and the controller.
fn row_from(
    obs: &Observation,
    clearance: f64,
    applied: WheelTorques,
    cmd: Option<&WheelCommand>,
) -> CycleRow {
    let mut row = CycleRow {
        cycle: obs.cycle,
        t: obs.t,
        robot: obs.robot,
        obstacle: [obs.obstacle.x, obs.obstacle.y],
        applied: [applied[0], applied[1], applied[2]],
        clearance,
        pixel: [obs.measurement.u, obs.measurement.v],
        pixel_valid: obs.measurement.valid,
        ..Default::default()
    };
    row.echo_command(cmd);
    row
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: u64 = 1_000_000;
    const CTL: Origin = Origin(0);

    fn scenario() -> Scenario {
        Scenario::from_toml_str(
            r#"
            name = "t"
            seed = 3
            [robot]
            start = [0.0, 0.0]
            [target]
            position = [50.0, 0.0]
            [obstacle.motion]
            kind = "constant-velocity"
            start = [20.0, 20.0]
            velocity = [0.0, 0.0]
            [watchdog]
            hold_cycles = 5
            "#,
            "t.toml",
        )
        .unwrap()
    }

    /// The robot at rest, an obstacle coming head-on down its line at 1 m/s from 4 m; the
    /// controller silent (`answer` = None) or answering every frame with `answer`'s flags
    /// and no torque. Returns the closest the two came, m.
    fn head_on(evade: bool, answer: Option<CommandFlags>) -> f64 {
        let mut s = Scenario::from_toml_str(
            r#"
            name = "t"
            seed = 3
            stop_on_collision = false
            [robot]
            start = [2.0, 5.0]
            [target]
            position = [50.0, 5.0]
            [obstacle.motion]
            kind = "constant-velocity"
            start = [6.0, 5.0]
            velocity = [-1.0, 0.0]
            "#,
            "t.toml",
        )
        .unwrap();
        s.watchdog.evade = evade;
        let mut node = PlantNode::new(&s, 7, Start::Fresh, None).unwrap();
        node.follow_controller(CTL);
        let mut rows = Vec::new();
        for k in 0..8_000 {
            let Step::Publish(f) =
                node.tick(TickTime { now_ns: k * T, late_ns: Some(0), skipped: 0 }, &mut rows)
            else {
                panic!("ended")
            };
            if let Some(flags) = answer {
                let c = WheelCommand { epoch: 7, cycle: f.cycle, flags, ..Default::default() };
                assert_eq!(node.offer(&c, CTL, k * T + 10), AnswerAdmission::Accepted);
            }
        }
        rows.iter().map(|r| r.clearance).fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn an_evading_safe_stop_steps_out_of_a_moving_obstacles_path_where_braking_is_hit() {
        assert!(head_on(false, None) < 0.0, "at rest in its path");
        // Clear by about the guard's margin (0.2 m): it steps aside once braking would not be.
        let clear = head_on(true, None);
        assert!(clear > 0.15, "{clear}");
        // A controller's own stop (it is blind) is carried out the same way, with evade only.
        assert!(head_on(false, Some(CommandFlags::STOPPING)) < 0.0);
        assert!(head_on(true, Some(CommandFlags::STOPPING)) > 0.15);
        // Ordinary commands are the controller's: zero torque is zero torque.
        assert!(head_on(true, Some(CommandFlags::NONE)) < 0.0);
    }

    /// A command that pushes the robot along +x.
    fn push(epoch: u64, cycle: u64) -> WheelCommand {
        // Wheel 1 sits at 0°: the other two push the robot along +x, it idles.
        WheelCommand { epoch, cycle, torques: [0.0, -0.5, 0.5], ..Default::default() }
    }

    struct Run {
        node: PlantNode,
        rows: Vec<CycleRow>,
        frame: SensorFrame,
        k: u64,
    }

    impl Run {
        fn new() -> Run {
            let mut node = PlantNode::new(&scenario(), 7, Start::Fresh, None).unwrap();
            node.follow_controller(CTL);
            let mut rows = Vec::new();
            let Step::Publish(frame) = node.tick(TickTime::at(0), &mut rows) else { panic!() };
            Run { node, rows, frame, k: 0 }
        }

        /// Answers the current frame (or not), then ticks, skipping `skipped` periods.
        fn cycle(&mut self, answer: bool, skipped: u64) {
            if answer {
                let c = push(7, self.frame.cycle);
                assert_eq!(self.node.offer(&c, CTL, self.k * T + 10), AnswerAdmission::Accepted);
            }
            self.k += 1 + skipped;
            let t = TickTime { now_ns: self.k * T, late_ns: Some(0), skipped };
            match self.node.tick(t, &mut self.rows) {
                Step::Publish(f) => self.frame = f,
                other => panic!("ended: {other:?}"),
            }
        }

        fn modes(&self) -> Vec<PlantMode> {
            self.rows.iter().map(|r| r.plant_mode).collect()
        }
    }

    #[test]
    fn a_command_drives_the_step_after_the_next_tick() {
        let mut r = Run::new();
        r.cycle(true, 0); // frame 0 answered, judged at tick 1
        r.cycle(true, 0);
        // A row's `applied` is what drove its cycle's step, k → k+1.
        assert_eq!(r.rows[0].applied, [0.0; 3], "zero torque before the first answer");
        assert_eq!(r.rows[1].applied, push(7, 0).torques, "frame 0's answer drives step 1 → 2");
        assert!(!r.rows[0].missed && !r.rows[1].missed);
    }

    #[test]
    fn a_command_whose_stamps_are_out_of_order_is_counted_and_not_timed() {
        // On main a candidate leaving t_estimate_ns = 0 gave the loop a hop of the time since
        // boot instead of a validity failure.
        let mut node = PlantNode::new(&scenario(), 7, Start::Fresh, None).unwrap().measuring_latency();
        node.follow_controller(CTL);
        let mut rows = Vec::new();
        let Step::Publish(mut frame) = node.tick(TickTime::at(0), &mut rows) else { panic!() };
        // (sensor, estimate, command): an estimate stamp left 0, then all three 0, then an
        // answer from an estimate older than the frame (allowed), then a good one.
        let stamps = [(1_000, 0, 2_000), (0, 0, 0), (1_000, 500, 2_000), (1_000, 1_500, 2_000)];
        for (k, (ts, te, tc)) in stamps.into_iter().enumerate() {
            let mut c = push(7, frame.cycle);
            (c.t_sensor_ns, c.t_estimate_ns, c.t_command_ns) = (ts, te, tc);
            assert_eq!(node.offer(&c, CTL, 3_000), AnswerAdmission::Accepted);
            let now = (k as u64 + 1) * T;
            let Step::Publish(f) =
                node.tick(TickTime { now_ns: now, late_ns: Some(0), skipped: 0 }, &mut rows)
            else {
                panic!()
            };
            frame = f;
        }
        let s = node.stats();
        assert_eq!(s.misstamped_commands, 2, "the two with a stamp left 0");
        assert_eq!(s.deadline_misses, 0, "each was still acted on");
        assert_eq!(s.timing.whole_loop.samples, 2, "the two stamped in order were timed");
    }

    #[test]
    fn a_command_beyond_the_limit_is_logged_as_the_plant_applied_it_and_as_saturated() {
        // On main the log showed u = 1000 and saturated = 0 for a controller that sent 1000
        // without its flag, while the plant applied the scaled torque.
        let mut r = Run::new();
        let limit = scenario().robot.params.torque_limit;
        let wild = WheelCommand {
            epoch: 7,
            cycle: r.frame.cycle,
            torques: [0.0, -1000.0, 500.0],
            ..Default::default()
        };
        assert_eq!(r.node.offer(&wild, CTL, 10), AnswerAdmission::Accepted);
        r.k += 1;
        match r.node.tick(TickTime { now_ns: r.k * T, late_ns: Some(0), skipped: 0 }, &mut r.rows) {
            Step::Publish(f) => r.frame = f,
            other => panic!("ended: {other:?}"),
        }
        r.cycle(true, 0);
        assert!(r.rows[0].saturated, "the answer was beyond the limit, flag or no flag");
        let applied = r.rows[1].applied;
        assert!(
            (applied[1] + limit).abs() < 1e-12 && (applied[2] - limit / 2.0).abs() < 1e-12,
            "{applied:?}"
        );
        assert!(!r.rows[1].saturated, "a command within the limit is not");
    }

    #[test]
    fn the_watchdog_holds_for_hold_cycles_then_brakes_within_the_actuator_limit_then_resumes() {
        let mut r = Run::new();
        for _ in 0..300 {
            r.cycle(true, 0);
        }
        let moving = r.node.world.robot().speed();
        assert!(moving > 0.01, "the pushes got the robot going: {moving}");
        for _ in 0..2000 {
            r.cycle(false, 0);
        }
        let modes = r.modes();
        let silent = &modes[300..];
        assert!(silent[..5].iter().all(|m| *m == PlantMode::Holding), "{:?}", &silent[..6]);
        assert!(silent[5..].iter().all(|m| *m == PlantMode::SafeStop));
        let limit = scenario().robot.params.torque_limit;
        assert!(r.rows[306..].iter().all(|row| row.applied.iter().all(|u| u.abs() <= limit + 1e-12)));
        assert!(r.node.world.robot().speed() < 1e-3, "braked to rest: {:?}", r.node.world.robot());
        // Commands resume: normal again at once.
        r.cycle(true, 0);
        r.cycle(true, 0);
        assert_eq!(*r.modes().last().unwrap(), PlantMode::Normal);
        let s = r.node.stats();
        assert_eq!((s.watchdog.holding_cycles, s.watchdog.safe_stops), (5, 1));
        assert_eq!(s.deadline_misses, 2000);
    }

    #[test]
    fn skipped_periods_count_for_the_watchdog() {
        let mut r = Run::new();
        for _ in 0..300 {
            r.cycle(true, 0);
        }
        // The plant's thread stalls for 40 periods: the controller is blind for all of them.
        r.cycle(true, 40);
        let skipped: Vec<_> =
            r.rows[301..].iter().map(|row| (row.plant_mode, row.applied, row.skipped)).collect();
        assert_eq!(skipped.len(), 40);
        assert!(skipped.iter().all(|(_, _, s)| *s));
        // Held for 5 periods, then braked: the torques change after the hold.
        assert!(skipped[..5].iter().all(|(m, u, _)| *m == PlantMode::Holding && *u == push(7, 0).torques));
        assert!(skipped[5..].iter().all(|(m, u, _)| *m == PlantMode::SafeStop && *u != push(7, 0).torques));
        assert_eq!(r.node.stats().watchdog.safe_stops, 1);
        assert_eq!(r.node.stats().skipped_periods, 40);
        assert!(r.frame.flags.contains(FrameFlags::AFTER_SKIP));
    }

    #[test]
    fn late_foreign_and_stale_commands_are_not_taken() {
        let mut r = Run::new();
        r.cycle(true, 0);
        // Frame 1 is awaited now.
        assert_eq!(r.node.offer(&push(7, 0), CTL, 0), AnswerAdmission::Late);
        assert_eq!(
            r.node.offer(&push(6, 1), CTL, 0),
            AnswerAdmission::Rejected(omnifuzz_common::messages::Reject::Epoch)
        );
        assert!(matches!(r.node.offer(&push(7, 1), Origin(99), 0), AnswerAdmission::Rejected(_)));
        assert!(!r.node.answered());
        assert_eq!(r.node.offer(&push(7, 1), CTL, 0), AnswerAdmission::Accepted);
        assert!(r.node.answered());
        let s = r.node.stats();
        assert_eq!((s.late_commands, s.rejected_messages, s.foreign_messages), (1, 2, 1));
    }

    #[test]
    fn a_state_beyond_what_messages_carry_is_a_divergence_not_a_silent_run() {
        // Wheels a millionth of a gram: the first push flings the robot out of the arena.
        let mut s = scenario();
        s.robot.params.mass_kg = 1e-9;
        s.robot.params.wheel_inertia = 1e-9;
        s.robot.params.body_inertia = 1e-9;
        s.robot.params.torque_limit = 1e6;
        let mut node = PlantNode::new(&s, 1, Start::Fresh, None).unwrap();
        node.follow_controller(CTL);
        let mut rows = Vec::new();
        let mut end = None;
        for k in 0..100 {
            match node.tick(TickTime::at(k), &mut rows) {
                Step::Publish(f) => {
                    let c = WheelCommand {
                        epoch: 1,
                        cycle: f.cycle,
                        torques: [0.0, -1e6, 1e6],
                        ..Default::default()
                    };
                    node.offer(&c, CTL, k);
                }
                other => {
                    end = Some(other);
                    break;
                }
            }
        }
        let Some(Step::Diverged(d)) = end else { panic!("no divergence: {end:?}") };
        assert!(d.to_string().contains("robot.params"), "{d}");
    }

    fn route_scenario(extra: &str) -> Scenario {
        Scenario::from_toml_str(
            &format!(
                r#"
                name = "route"
                seed = 3
                {extra}
                [robot]
                start = [0.0, 0.0]
                [target]
                waypoints = [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]]
                [obstacle.motion]
                kind = "constant-velocity"
                start = [0.0, 0.1]
                velocity = [0.0, 0.0]
                "#
            ),
            "route.toml",
        )
        .unwrap()
    }

    /// Ticks a fresh or continued node once per cycle with an answer each time, until it ends
    /// or `cycles` ticks have passed; its frames and rows.
    fn drive(node: &mut PlantNode, cycles: u64) -> (Vec<SensorFrame>, Vec<CycleRow>, Option<Outcome>) {
        node.follow_controller(CTL);
        let (mut frames, mut rows) = (Vec::new(), Vec::new());
        for k in 0..cycles {
            match node.tick(TickTime::at(k * T), &mut rows) {
                Step::Publish(f) => {
                    node.offer(
                        &WheelCommand { epoch: f.epoch, cycle: f.cycle, ..Default::default() },
                        CTL,
                        k * T,
                    );
                    frames.push(f);
                }
                Step::End(o) => return (frames, rows, Some(o)),
                Step::Diverged(d) => panic!("{d}"),
            }
        }
        (frames, rows, None)
    }

    #[test]
    fn frames_and_rows_carry_the_leg_and_a_resumed_plant_goes_on_from_its_leg() {
        // Far from the obstacle this time: the route alone.
        let mut s = route_scenario("");
        s.obstacle.motion = omnifuzz_common::scenario::Motion::ConstantVelocity {
            start: [20.0, 20.0],
            velocity: [0.0, 0.0],
            bounds: None,
        };
        // Fresh, at rest on waypoint 0: leg 0 is done at once, the first frame steers to 1.
        let (frames, rows, _) = drive(&mut PlantNode::new(&s, 1, Start::Fresh, None).unwrap(), 3);
        assert_eq!((frames[0].leg, frames[0].target), (1, [4.0, 0.0]));
        assert_eq!(rows[0].leg, 1, "the row of a cycle shows the leg its frame named");
        // Resumed on leg 1, at rest on waypoint 1: on to leg 2 at the first frame…
        let at = |x, y| RobotState { x, y, ..Default::default() };
        let on_1 = Start::Continue { cycle: 50, robot: Some((at(4.0, 0.0), 1)) };
        let (frames, _, _) = drive(&mut PlantNode::new(&s, 2, on_1, None).unwrap(), 2);
        assert_eq!((frames[0].cycle, frames[0].leg, frames[0].target), (50, 2, [4.0, 4.0]));
        // …and resumed on the last leg at its waypoint, the run is reached.
        let on_2 = Start::Continue { cycle: 50, robot: Some((at(4.0, 4.0), 2)) };
        let (_, rows, end) = drive(&mut PlantNode::new(&s, 3, on_2, None).unwrap(), 3);
        assert_eq!((end, rows.len()), (Some(Outcome::Reached), 1));
        // Continued without the robot's state: back at the start, on leg 0 (then 1).
        let restart = Start::Continue { cycle: 50, robot: None };
        let (frames, _, _) = drive(&mut PlantNode::new(&s, 4, restart, None).unwrap(), 2);
        assert_eq!(frames[0].leg, 1);
    }

    #[test]
    fn a_collision_ends_the_run_unless_the_scenario_drives_on() {
        // The obstacle sits on the robot's start.
        let (_, rows, end) =
            drive(&mut PlantNode::new(&route_scenario(""), 1, Start::Fresh, None).unwrap(), 5);
        assert_eq!((end, rows.len()), (Some(Outcome::Collision), 1));
        let on = route_scenario("stop_on_collision = false");
        let (_, rows, end) = drive(&mut PlantNode::new(&on, 1, Start::Fresh, None).unwrap(), 5);
        assert_eq!(end, None, "drove on");
        assert!(rows.len() == 4 && rows.iter().all(|r| r.clearance < 0.0), "{rows:?}");
    }

    #[test]
    fn the_run_ends_at_the_duration() {
        let mut node = PlantNode::new(&scenario(), 1, Start::Fresh, Some(0.01)).unwrap();
        node.follow_controller(CTL);
        let mut rows = Vec::new();
        let mut k = 0;
        let outcome = loop {
            match node.tick(TickTime::at(k), &mut rows) {
                Step::Publish(f) => {
                    node.offer(&push(1, f.cycle), CTL, k);
                }
                Step::End(o) => break o,
                Step::Diverged(d) => panic!("{d}"),
            }
            k += 1;
        };
        assert_eq!(outcome, Outcome::Stopped);
        assert_eq!(rows.len(), 11, "cycles 0..=10");
        assert_eq!(node.end_of_run_frame().cycle, 11);
    }
}
