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
use omnifuzz_common::ipc::{Loop, has_samples, publish, wait_until};
use omnifuzz_common::messages::{
    COMMAND_COASTING, COMMAND_FIS_DEFAULTED, COMMAND_SATURATED, COMMAND_STOPPING, ObstacleEstimate,
    SensorFrame, WheelCommand,
};
use omnifuzz_common::robot::RobotState;
use omnifuzz_common::scenario::Scenario;
use omnifuzz_common::signals::Termination;
use omnifuzz_estimator::process::{ReceiverOptions, ReceiverReport, Sequence, Sequencer};

use crate::Controller;

/// Frames kept while waiting for their estimates.
const FRAME_WINDOW: usize = 16;

/// How long a frame may wait for its estimate before the controller answers it alone,
/// even if frames are not advancing (lockstep with a dead estimator). Far above any
/// honest delay, so a live estimator is always waited for in lockstep.
const ESTIMATE_WAIT_NS: u64 = 250_000_000;

/// Everything needed to answer one frame.
struct Answer<'a> {
    controller: &'a Controller,
    commands: &'a iceoryx2::port::publisher::Publisher<omnifuzz_common::ipc::Service, WheelCommand, ()>,
    command_event: &'a iceoryx2::port::notifier::Notifier<omnifuzz_common::ipc::Service>,
    period: f64,
}

impl Answer<'_> {
    /// Answers frame `f` from estimate `e`, which is `age` cycles older than the frame
    /// (0 normally; more when coasting). Stops if `stop`.
    fn send(
        &self,
        f: &SensorFrame,
        e: &ObstacleEstimate,
        age: u64,
        margin: f64,
        stop: bool,
    ) -> anyhow::Result<()> {
        let t0 = monotonic_ns();
        let r = f.robot;
        let robot = RobotState { x: r[0], y: r[1], theta: r[2], vx: r[3], vy: r[4], omega: r[5] };
        let mut st = e.state;
        let dt = age as f64 * self.period;
        st[0] += st[1] * dt;
        st[2] += st[3] * dt;
        let mut flags = 0;
        let (torques, force, alpha, fuzzy) = if stop {
            flags |= COMMAND_STOPPING;
            let u = self.controller.stop(&robot, self.period);
            (u, 0.0, 0.0, [f64::NAN; 5])
        } else {
            let seen = e.has_estimate().then_some([st[0], st[2], st[1], st[3]]);
            let out = self.controller.step_with_margin(&robot, seen, margin);
            if out.saturated {
                flags |= COMMAND_SATURATED;
            }
            if out.fis_defaulted {
                flags |= COMMAND_FIS_DEFAULTED;
            }
            let i = &out.inputs;
            (out.torques, out.force, out.alpha, [i.r2, i.theta1, i.theta2, i.r12, i.reference])
        };
        if age > 0 && !stop {
            flags |= COMMAND_COASTING;
        }
        let cmd = WheelCommand {
            flags,
            epoch: f.epoch,
            cycle: f.cycle,
            t_sensor_ns: f.t_sensor_ns,
            t_estimate_ns: if age == 0 { e.t_estimate_ns } else { t0 },
            t_command_ns: monotonic_ns(),
            compute_ns: monotonic_ns() - t0,
            torques: [torques[0], torques[1], torques[2]],
            force,
            alpha,
            fuzzy_inputs: fuzzy,
            estimate: st,
            // The same summation as the single-process log (nalgebra's trace).
            estimate_trace: Matrix4::from_row_slice(&e.covariance).trace(),
            estimate_nis: if age == 0 { e.nis } else { f64::NAN },
            estimate_status: e.status,
            estimate_flags: if age == 0 { e.flags } else { 0 },
            estimate_compute_ns: if age == 0 { e.compute_ns } else { 0 },
            ..Default::default()
        };
        publish(self.commands, cmd)?;
        self.command_event.notify().map_err(|e| anyhow::anyhow!("notify: {e:?}"))?;
        Ok(())
    }
}

/// Runs the controller until the end-of-run frame or a signal.
///
/// Normally each frame is answered when its estimate arrives. If the estimate falls more
/// than `coast_after_cycles` behind the frames (the estimator died or stalls), the
/// controller answers each new frame itself: up to `stop_after_s` it coasts the obstacle
/// on the last estimate's velocity and treats it as `coast_margin_m` nearer; beyond, or
/// with no estimate at all, it commands a stop. Fresh estimates bring it back.
pub fn run(
    s: &Scenario,
    namespace: &str,
    report: Option<PathBuf>,
    options: ReceiverOptions,
    stop: &Termination,
) -> anyhow::Result<ReceiverReport> {
    let controller = Controller::new(s)?;
    let lp = Loop::open(namespace, "controller")?;
    let _claim = lp.claim_role("controller")?;
    let frames = lp.sensor_subscriber()?;
    let estimates = lp.estimate_subscriber()?;
    let estimate_event = lp.estimate_listener()?;
    // A frame reaches its subscribers one after the other, so a spinning estimator's
    // estimate of frame k can arrive before frame k is visible here: an estimate is kept
    // until its frame shows up (and frames wake us meanwhile; see the wait below).
    let frame_event = lp.sensor_listener()?;
    let commands = lp.command_publisher()?;
    let command_event = lp.command_notifier()?;
    let answer = Answer {
        controller: &controller,
        commands: &commands,
        command_event: &command_event,
        period: s.period_s(),
    };
    let cfg = &s.controller;
    let stop_after_cycles = (cfg.stop_after_s * s.rate_hz).ceil() as u64;
    let mut waiting: heapless::Deque<ObstacleEstimate, FRAME_WINDOW> = heapless::Deque::new();
    let mut window: heapless::Deque<(SensorFrame, u64), FRAME_WINDOW> = heapless::Deque::new();
    let mut frame_seq = Sequencer::default();
    let mut est_seq = Sequencer::default();
    let mut last_est: Option<ObstacleEstimate> = None;
    let mut answered: Option<(u64, u64)> = None;
    let mut rep = ReceiverReport { realtime: options.realtime.apply(), ..Default::default() };
    // Opened at the first command sent: iceoryx2 maps a connection's memory on first
    // use, and that belongs to start-up.
    let mut usage_window: Option<omnifuzz_common::rusage::Window> = None;
    let is_answered = |answered: &Option<(u64, u64)>, epoch: u64, cycle: u64| {
        answered.is_some_and(|(e, c)| e == epoch && c >= cycle)
    };
    let period_ns = (1e9 / s.rate_hz).round() as u64;
    let coast_check_ns = (cfg.coast_after_cycles as u64 + 1) * period_ns;
    // When the last estimate arrived: while estimates flow, only they wake the controller.
    let mut last_estimate_rx: Option<u64> = None;
    'run: while !stop.requested() {
        let now = monotonic_ns();
        let mut deadline = match window.back() {
            Some((f, rx)) if !is_answered(&answered, f.epoch, f.cycle) => rx + ESTIMATE_WAIT_NS,
            _ => now + 100_000_000,
        };
        // Every frame goes to the estimator and to us, each with an event. Waking on both
        // would cost a second wake-up per cycle, on the loop's path (measured: the estimator
        // hop doubled). So while estimates keep coming, sleep on estimates alone — their
        // frame is always queued here first, since the plant publishes before it notifies —
        // with a timer at the point where the next one is overdue. Listen to frames too
        // when there is no estimate yet, when one is overdue (the estimator died or
        // stalls: the degraded modes answer frames), or when an estimate is waiting for its
        // frame (a spinning estimator may see the frame before our queue has it).
        let listen_frames = match last_estimate_rx {
            Some(t) if t + coast_check_ns > now && waiting.is_empty() => {
                deadline = deadline.min(t + coast_check_ns);
                false
            }
            _ => true,
        };
        if listen_frames {
            wait_until(
                options.wait,
                &[&estimate_event, &frame_event],
                || has_samples(&estimates) || has_samples(&frames),
                deadline,
            )?;
        } else {
            // The frame events pile up undrained, which costs nothing: iceoryx2 sends one
            // wake-up datagram per drain, and later notifications see it pending and skip
            // the send (cheaper for the plant, too). The first wait on frames drains them.
            wait_until(options.wait, &[&estimate_event], || has_samples(&estimates), deadline)?;
        }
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
                    waiting.clear();
                    if last_est.is_some_and(|e| e.epoch != f.epoch) {
                        last_est = None;
                    }
                    rep.resets += 1;
                }
                // Skipped periods: the frames that remain are still good.
                Sequence::Gap(_) | Sequence::Next => {}
            }
            if window.is_full() {
                window.pop_front();
            }
            let _ = window.push_back((f, monotonic_ns()));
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
            last_estimate_rx = Some(monotonic_ns());
            let _ = waiting.push_back(e);
        }
        while let Some(&e) = waiting.front() {
            let Some((f, _)) = window.iter().find(|(f, _)| f.epoch == e.epoch && f.cycle == e.cycle).copied()
            else {
                let newest = window.back().map(|(f, _)| (f.epoch, f.cycle));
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
            last_est = Some(e);
            if is_answered(&answered, f.epoch, f.cycle) {
                // Already answered while coasting; the estimate still refreshes the track.
                continue;
            }
            answer.send(&f, &e, 0, 0.0, false)?;
            answered = Some((f.epoch, f.cycle));
            rep.processed += 1;
            usage_window.get_or_insert_with(omnifuzz_common::rusage::Window::open);
        }
        // Degraded modes: the newest frame is unanswered and its estimate is overdue.
        if let Some(&(f, rx)) = window.back()
            && !is_answered(&answered, f.epoch, f.cycle)
        {
            let age = last_est.filter(|e| e.epoch == f.epoch).map(|e| f.cycle.saturating_sub(e.cycle));
            // Without any estimate yet (start-up, a new run) only waiting counts: the first
            // estimate legitimately takes a moment.
            let waited = monotonic_ns().saturating_sub(rx) >= ESTIMATE_WAIT_NS;
            let overdue = waited || age.is_some_and(|a| a > cfg.coast_after_cycles as u64);
            if overdue {
                match (last_est.filter(|e| e.epoch == f.epoch), age) {
                    (Some(e), Some(a)) if a <= stop_after_cycles => {
                        answer.send(&f, &e, a, cfg.coast_margin_m, false)?
                    }
                    (e, _) => answer.send(&f, &e.unwrap_or_default(), age.unwrap_or(0), 0.0, true)?,
                }
                answered = Some((f.epoch, f.cycle));
                rep.degraded += 1;
            }
        }
    }
    rep.usage = usage_window.map(|w| w.close()).unwrap_or_default();
    if let Some(p) = report {
        std::fs::write(&p, serde_json::to_string(&rep)? + "\n")
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(rep)
}
