//! The estimator process: frames in, estimates out, over iceoryx2.
//!
//! It sleeps on the sensor event, runs one EKF step per frame in cycle order, and
//! publishes the estimate with the frame's timestamps plus its own. A frame that fails
//! validation, belongs to another epoch than the newest, or repeats or precedes the last
//! cycle is dropped and counted. A new epoch (the plant restarted) or a gap in the cycle
//! numbers resets the filter — except the gap the plant announces (`FRAME_AFTER_SKIP`:
//! periods it skipped after a late wake-up of the OS), which is predicted through, so an
//! OS stall does not throw the track away. The end-of-run frame ends the process.

use std::path::PathBuf;

use anyhow::Context;
use nalgebra::Matrix4;
use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::ipc::{Loop, WaitMode, has_samples, publish, wait_until};
use omnifuzz_common::messages::{
    ESTIMATE_FUSED, ESTIMATE_GATED, FRAME_AFTER_SKIP, ObstacleEstimate, SensorFrame,
};
use omnifuzz_common::realtime::{RealtimeRequest, RealtimeStatus};
use omnifuzz_common::rusage::ProcessUsage;
use omnifuzz_common::scenario::Scenario;
use omnifuzz_common::signals::Termination;

use crate::Ekf;

/// What a receiver process tells the launcher at exit (`<role>.json`).
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct ReceiverReport {
    pub processed: u64,
    pub rejected: u64,
    pub resets: u64,
    /// Frames the controller answered without a fresh estimate (coasting or stopping).
    #[serde(default)]
    pub degraded: u64,
    /// What the OS granted, and what the process cost from its set-up to its exit.
    #[serde(default)]
    pub realtime: RealtimeStatus,
    #[serde(default)]
    pub usage: ProcessUsage,
}

/// How a receiver process runs: its real-time set-up and how it waits for input.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReceiverOptions {
    pub realtime: RealtimeRequest,
    pub wait: WaitMode,
}

/// Sequencing of one input stream: which epoch, which cycle comes next.
#[derive(Debug, Default)]
pub struct Sequencer {
    epoch: Option<u64>,
    last: Option<u64>,
}

/// What to do with a message, given its epoch and cycle.
#[derive(Debug, PartialEq, Eq)]
pub enum Sequence {
    /// The next cycle of the current run.
    Next,
    /// A later cycle of the current run, after this many missing ones.
    Gap(u64),
    /// A new run (or the first message): reset, then use it.
    Restart,
    /// Old, repeated, or of a stale epoch: drop it.
    Drop,
}

impl Sequencer {
    /// Classifies a message. A newer epoch always wins, so a restarted plant is followed;
    /// an older or repeated cycle is dropped, so a replay cannot rewind the filter.
    pub fn classify(&mut self, epoch: u64, cycle: u64) -> Sequence {
        match (self.epoch, self.last) {
            (Some(e), Some(l)) if e == epoch => {
                if cycle <= l {
                    Sequence::Drop
                } else {
                    self.last = Some(cycle);
                    if cycle == l + 1 { Sequence::Next } else { Sequence::Gap(cycle - l - 1) }
                }
            }
            (Some(e), _) if epoch < e => Sequence::Drop,
            _ => {
                self.epoch = Some(epoch);
                self.last = Some(cycle);
                Sequence::Restart
            }
        }
    }
}

/// Runs the estimator until the end-of-run frame or a signal.
pub fn run(
    s: &Scenario,
    namespace: &str,
    report: Option<PathBuf>,
    options: ReceiverOptions,
    stop: &Termination,
) -> anyhow::Result<ReceiverReport> {
    let lp = Loop::open(namespace, "estimator")?;
    let _claim = lp.claim_role("estimator")?;
    let frames = lp.sensor_subscriber()?;
    let frame_event = lp.sensor_listener()?;
    let estimates = lp.estimate_publisher()?;
    let estimate_event = lp.estimate_notifier()?;
    let camera = s.camera.model().context("camera")?;
    let mut ekf = Ekf::new(camera, s.estimator, s.period_s());
    let mut seq = Sequencer::default();
    let mut rep = ReceiverReport { realtime: options.realtime.apply(), ..Default::default() };
    // Opened at the first estimate sent: iceoryx2 maps a connection's memory on first
    // use, and that belongs to start-up.
    let mut window: Option<omnifuzz_common::rusage::Window> = None;
    'run: while !stop.requested() {
        wait_until(options.wait, &[&frame_event], || has_samples(&frames), monotonic_ns() + 100_000_000)?;
        while let Some(sample) = frames.receive().map_err(|e| anyhow::anyhow!("receive: {e:?}"))? {
            let f: SensorFrame = *sample;
            if f.validate().is_err() {
                rep.rejected += 1;
                continue;
            }
            if f.end_of_run() {
                break 'run;
            }
            match seq.classify(f.epoch, f.cycle) {
                Sequence::Drop => {
                    rep.rejected += 1;
                    continue;
                }
                Sequence::Restart => {
                    ekf.reset();
                    rep.resets += 1;
                }
                Sequence::Gap(n) if f.flags & FRAME_AFTER_SKIP != 0 => ekf.skip(n),
                Sequence::Gap(_) => {
                    ekf.reset();
                    rep.resets += 1;
                }
                Sequence::Next => {}
            }
            let t0 = monotonic_ns();
            let e = ekf.step(f.measurement_valid().then_some((f.pixel[0], f.pixel[1])));
            let compute_ns = monotonic_ns() - t0;
            let mut covariance = [0.0; 16];
            covariance.copy_from_slice(Matrix4::from(e.covariance).transpose().as_slice());
            let msg = ObstacleEstimate {
                status: e.status as u32,
                epoch: f.epoch,
                cycle: f.cycle,
                t_sensor_ns: f.t_sensor_ns,
                t_estimate_ns: monotonic_ns(),
                compute_ns,
                state: [e.state[0], e.state[1], e.state[2], e.state[3]],
                covariance,
                nis: e.nis,
                flags: (e.fused as u32 * ESTIMATE_FUSED) | (e.gated as u32 * ESTIMATE_GATED),
                ..Default::default()
            };
            publish(&estimates, msg)?;
            estimate_event.notify().map_err(|e| anyhow::anyhow!("notify: {e:?}"))?;
            rep.processed += 1;
            window.get_or_insert_with(omnifuzz_common::rusage::Window::open);
        }
    }
    rep.usage = window.map(|w| w.close()).unwrap_or_default();
    if let Some(p) = report {
        std::fs::write(&p, serde_json::to_string(&rep)? + "\n")
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(rep)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sequencer_follows_new_epochs_and_drops_replays() {
        let mut s = Sequencer::default();
        assert_eq!(s.classify(10, 0), Sequence::Restart);
        assert_eq!(s.classify(10, 1), Sequence::Next);
        assert_eq!(s.classify(10, 1), Sequence::Drop);
        assert_eq!(s.classify(10, 0), Sequence::Drop);
        assert_eq!(s.classify(10, 5), Sequence::Gap(3));
        assert_eq!(s.classify(9, 6), Sequence::Drop);
        assert_eq!(s.classify(11, 0), Sequence::Restart);
        assert_eq!(s.classify(11, 1), Sequence::Next);
    }
}
