//! The controller process: estimate (and the matching frame) in, wheel command out.
//!
//! It sleeps on the estimate event. For each estimate it takes the sensor frame of the
//! same cycle (robot state comes from the plant itself), runs one controller step and
//! publishes the command, echoing the estimate and the fuzzy values it used so the plant
//! can log the cycle. Invalid, stale-epoch, repeated or unmatched messages are dropped and
//! counted; the end-of-run frame ends the process.

use std::path::PathBuf;

use anyhow::Context;
use nalgebra::Matrix4;
use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::ipc::{Loop, publish, wait_for_any};
use omnifuzz_common::messages::{
    COMMAND_FIS_DEFAULTED, COMMAND_SATURATED, ObstacleEstimate, SensorFrame, WheelCommand,
};
use omnifuzz_common::robot::RobotState;
use omnifuzz_common::scenario::Scenario;
use omnifuzz_common::signals::Termination;
use omnifuzz_estimator::process::{ReceiverReport, Sequence, Sequencer};

use crate::Controller;

/// Frames kept while waiting for their estimates.
const FRAME_WINDOW: usize = 16;

/// Runs the controller until the end-of-run frame or a signal.
pub fn run(
    s: &Scenario,
    namespace: &str,
    report: Option<PathBuf>,
    stop: &Termination,
) -> anyhow::Result<ReceiverReport> {
    let controller = Controller::new(s)?;
    let lp = Loop::open(namespace, "controller")?;
    let frames = lp.sensor_subscriber()?;
    let estimates = lp.estimate_subscriber()?;
    let estimate_event = lp.estimate_listener()?;
    // A frame reaches its subscribers one after the other, so the estimate of frame k can
    // arrive before frame k is visible here: wake on frames too, and keep an estimate
    // until its frame shows up.
    let frame_event = lp.sensor_listener()?;
    let mut waiting: heapless::Deque<ObstacleEstimate, FRAME_WINDOW> = heapless::Deque::new();
    let commands = lp.command_publisher()?;
    let command_event = lp.command_notifier()?;
    let mut window: heapless::Deque<SensorFrame, FRAME_WINDOW> = heapless::Deque::new();
    let mut frame_seq = Sequencer::default();
    let mut est_seq = Sequencer::default();
    let mut rep = ReceiverReport::default();
    'run: while !stop.requested() {
        wait_for_any(&[&estimate_event, &frame_event], monotonic_ns() + 100_000_000)?;
        while let Some(sample) = frames.receive().map_err(|e| anyhow::anyhow!("receive: {e:?}"))? {
            let f: SensorFrame = *sample;
            if let Err(why) = f.validate() {
                tracing::debug!(cycle = f.cycle, %why, "frame rejected");
                rep.rejected += 1;
                continue;
            }
            if f.end_of_run() {
                break 'run;
            }
            match frame_seq.classify(f.epoch, f.cycle) {
                Sequence::Drop => {
                    rep.rejected += 1;
                    continue;
                }
                Sequence::Restart => {
                    window.clear();
                    rep.resets += 1;
                }
                Sequence::Next => {}
            }
            if window.is_full() {
                window.pop_front();
            }
            let _ = window.push_back(f);
        }
        while let Some(sample) = estimates.receive().map_err(|e| anyhow::anyhow!("receive: {e:?}"))? {
            let e: ObstacleEstimate = *sample;
            if let Err(why) = e.validate() {
                tracing::debug!(cycle = e.cycle, %why, "estimate rejected");
                rep.rejected += 1;
                continue;
            }
            if est_seq.classify(e.epoch, e.cycle) == Sequence::Drop {
                tracing::debug!(cycle = e.cycle, "estimate out of order, dropped");
                rep.rejected += 1;
                continue;
            }
            if waiting.is_full() {
                waiting.pop_front();
                rep.rejected += 1;
            }
            let _ = waiting.push_back(e);
        }
        while let Some(&e) = waiting.front() {
            let Some(f) = window.iter().find(|f| f.epoch == e.epoch && f.cycle == e.cycle).copied() else {
                let newest = window.back().map(|f| (f.epoch, f.cycle));
                if newest.is_some_and(|(ep, c)| ep != e.epoch || c > e.cycle) {
                    // Its frame is gone (or of another run): it can never be answered.
                    tracing::debug!(cycle = e.cycle, "no frame for this estimate");
                    waiting.pop_front();
                    rep.rejected += 1;
                    continue;
                }
                break;
            };
            waiting.pop_front();
            let t0 = monotonic_ns();
            let r = f.robot;
            let robot = RobotState { x: r[0], y: r[1], theta: r[2], vx: r[3], vy: r[4], omega: r[5] };
            let st = e.state;
            let seen = e.has_estimate().then_some([st[0], st[2], st[1], st[3]]);
            let out = controller.step(&robot, seen);
            let compute_ns = monotonic_ns() - t0;
            let i = &out.inputs;
            let cmd = WheelCommand {
                flags: (out.saturated as u32 * COMMAND_SATURATED)
                    | (out.fis_defaulted as u32 * COMMAND_FIS_DEFAULTED),
                epoch: e.epoch,
                cycle: e.cycle,
                t_sensor_ns: e.t_sensor_ns,
                t_estimate_ns: e.t_estimate_ns,
                t_command_ns: monotonic_ns(),
                compute_ns,
                torques: [out.torques[0], out.torques[1], out.torques[2]],
                force: out.force,
                alpha: out.alpha,
                fuzzy_inputs: [i.r2, i.theta1, i.theta2, i.r12, i.reference],
                estimate: e.state,
                // The same summation as the single-process log (nalgebra's trace).
                estimate_trace: Matrix4::from_row_slice(&e.covariance).trace(),
                estimate_nis: e.nis,
                estimate_status: e.status,
                estimate_flags: e.flags,
                estimate_compute_ns: e.compute_ns,
                ..Default::default()
            };
            publish(&commands, cmd)?;
            command_event.notify().map_err(|e| anyhow::anyhow!("notify: {e:?}"))?;
            rep.processed += 1;
        }
    }
    if let Some(p) = report {
        std::fs::write(&p, serde_json::to_string(&rep)? + "\n")
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(rep)
}
