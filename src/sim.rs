//! `omnifuzz sim`: the loop in one process — the plant, estimator and controller nodes,
//! the very ones the three processes run, passing each cycle's messages by hand, on
//! simulated time. So `sim` and a lockstep loop agree byte for byte by construction (a
//! test keeps watching), and `sim` is the reference a realtime run's misses are measured
//! against.
//!
//! ```
//! let s = omnifuzz_launcher::catalog::load_scenario("case-a", None)?;
//! let run = omnifuzz::sim::run(&s, |_| {})?;
//! assert_eq!(run.summary().outcome, omnifuzz_common::record::Outcome::Reached);
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::ops::ControlFlow;

use anyhow::Context;
use omnifuzz_common::intake::Origin;
use omnifuzz_common::messages::TrackStatus;
use omnifuzz_common::record::{CycleRow, Outcome, RowSink};
use omnifuzz_common::scenario::Scenario;
use omnifuzz_controller::{Controller, ControllerNode};
use omnifuzz_estimator::{EstimatorNode, EstimatorStep};
use omnifuzz_plant::{PlantNode, Start, Step, TickTime};

use crate::sim_faults::{FaultMix, Injector};
use omnifuzz_launcher::summary::Summary;

/// The epoch of a simulated run (any constant: there is one run).
const SIM_EPOCH: u64 = 1;

/// A finished run.
pub struct SimRun {
    /// The scenario it ran.
    pub scenario: Scenario,
    /// Every cycle.
    pub rows: Vec<CycleRow>,
    /// How it ended.
    pub outcome: Outcome,
}

impl SimRun {
    /// Its summary.
    pub fn summary(&self) -> Summary {
        Summary::of(&self.scenario, &self.rows, self.outcome)
    }
}

/// What the controller is told about the obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ObstacleSource {
    /// The EKF's estimate from the camera, as in the three-process loop.
    #[default]
    Estimate,
    /// The obstacle's true state, every cycle (the estimator still runs and is logged as
    /// seeing it exactly): what the control law achieves with perfect sensing, so that a
    /// comparison can tell what sensing costs from what control costs. Only `sim` and
    /// `sweep` have it; the loop's wire carries camera frames, not the truth.
    Truth,
}

/// How a simulated run is run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimOptions {
    /// Stop after this much simulated time, s (before the scenario's own timeout).
    pub duration_s: Option<f64>,
    /// What the controller sees.
    pub obstacle: ObstacleSource,
    /// The launcher's random faults, replayed on the nodes ([`crate::sim_faults`]).
    pub faults: Option<FaultMix>,
}

/// Runs a scenario to its end (or `o.duration_s` of simulated time), rows into `rows`;
/// `progress` is called about once per simulated second with the simulated time, and the
/// run stops (as `Stopped`) if it answers `Break` or the sink has failed.
pub fn run_into(
    s: &Scenario,
    o: SimOptions,
    rows: &mut impl RowSink,
    mut progress: impl FnMut(f64) -> ControlFlow<()>,
) -> anyhow::Result<Outcome> {
    let mut plant = PlantNode::new(s, SIM_EPOCH, Start::Fresh, o.duration_s).context("camera")?;
    let mut estimator = EstimatorNode::from_scenario(s).context("camera")?;
    let mut controller = ControllerNode::new(Controller::from_scenario(s)?, s.rate_hz);
    // One process: every message has one origin, and it owns every role.
    let me = Origin::default();
    plant.follow_controller(me);
    estimator.follow_plant(me);
    controller.follow_plant(me);
    controller.follow_estimator(me);
    // What a restarted process starts as: the nodes before their first message.
    let mut faults =
        o.faults.map(|m| (Injector::new(m, s.seed, s.rate_hz), estimator.clone(), controller.clone()));
    // The nodes' clock is simulated time: nothing here depends on the machine.
    let period_ns = (1e9 / s.rate_hz).round() as u64;
    let per_second = s.rate_hz.round().max(1.0) as u64;
    let mut next_check = per_second;
    let mut k = 0u64;
    loop {
        let mut tick = TickTime::at(k * period_ns);
        let (mut controller_up, mut estimator_up) = (true, true);
        if let Some((injector, fresh_estimator, fresh_controller)) = faults.as_mut() {
            let f = injector.at(k);
            if f.plant_restarted || f.fresh_estimator {
                estimator = fresh_estimator.clone();
            }
            if f.plant_restarted || f.fresh_controller {
                controller = fresh_controller.clone();
            }
            (controller_up, estimator_up) = (f.controller_up, f.estimator_up);
            k += f.plant_skips;
            tick = TickTime { now_ns: k * period_ns, late_ns: None, skipped: f.plant_skips };
        }
        let now = tick.now_ns;
        // The frame and the estimate are read where the nodes returned them, not moved out
        // (128 and 224 bytes, every simulated cycle).
        let step = plant.tick(tick, rows);
        let frame = match &step {
            Step::Publish(f) => f,
            Step::End(outcome) => return Ok(*outcome),
            Step::Diverged(d) => return Err((*d).into()),
        };
        // As in the loop: the frame reaches the controller, the estimator answers it.
        if controller_up {
            controller.on_frame(frame, me, now);
        }
        if estimator_up && let EstimatorStep::Estimate(e) = &mut estimator.on_frame(frame, me) {
            if o.obstacle == ObstacleSource::Truth {
                e.state = plant.true_obstacle().to_eq8();
                e.covariance = [0.0; 16];
                e.status = TrackStatus::Tracking as u32;
            }
            if controller_up {
                controller.on_estimate(e, me, now);
            }
        }
        while controller_up && let Some(command) = controller.next_command(now) {
            plant.offer(&command, me, now);
        }
        k += 1;
        // A plant stall jumps k: the check is due at the first cycle past each second.
        if k >= next_check {
            next_check = (k / per_second + 1) * per_second;
            if rows.failed() || progress(frame.sim_time).is_break() {
                return Ok(Outcome::Stopped);
            }
        }
    }
}

/// Runs a scenario to its end, keeping every row (for tests and short runs; `omnifuzz
/// sim` streams them).
pub fn run(s: &Scenario, mut progress: impl FnMut(f64)) -> anyhow::Result<SimRun> {
    let mut rows = Vec::with_capacity(s.max_cycles().min(1_000_000) as usize + 1);
    let outcome = run_into(s, SimOptions::default(), &mut rows, |t| {
        progress(t);
        ControlFlow::Continue(())
    })?;
    Ok(SimRun { scenario: s.clone(), rows, outcome })
}
