//! The estimator node: the estimator process's whole per-cycle behaviour, without a
//! transport — frames in, estimates out.
//!
//! Each frame goes through the stream's [`Intake`] (content, owner, epoch, order, end of
//! run), then one EKF step. How a frame stands in its stream decides what the filter does
//! first:
//!
//! * a new epoch (the plant restarted) → the track is forgotten (re-initialized from the
//!   next valid pixel);
//! * a gap the plant did not announce (frames lost in transit, a receiver that fell
//!   behind) → forgotten too: the prior is no longer the state of the frame before;
//! * a gap the plant announced (`FrameFlags::AFTER_SKIP`: periods it skipped after an OS
//!   stall, no frame was ever made for them) → predicted through, so an OS stall does not
//!   throw a good track away for a one-pixel prior.
//!
//! ```
//! use omnifuzz_common::camera::CameraConfig;
//! use omnifuzz_common::intake::Origin;
//! use omnifuzz_common::messages::{FrameFlags, SensorFrame};
//! use omnifuzz_common::scenario::EstimatorConfig;
//! use omnifuzz_estimator::{EstimatorNode, EstimatorStep, TrackStatus};
//! let cam = CameraConfig::default().model()?;
//! let mut node = EstimatorNode::new(cam, EstimatorConfig::default(), 0.001);
//! node.follow_plant(Origin::default()); // whoever holds the plant's claim
//! let (u, v) = cam.project(5.0, 7.0).expect("in view");
//! let frame = SensorFrame { epoch: 1, cycle: 0, flags: FrameFlags::MEASUREMENT_VALID, pixel: [u, v], ..Default::default() };
//! let EstimatorStep::Estimate(e) = node.on_frame(&frame, Origin::default()) else { panic!() };
//! assert_eq!((e.cycle, e.track_status()), (0, Some(TrackStatus::Tracking)));
//! # Ok::<(), omnifuzz_common::camera::CameraError>(())
//! ```

use nalgebra::Matrix4;
use omnifuzz_common::camera::{CameraError, PinholeCamera};
use omnifuzz_common::counts::ReceiverCounts;
use omnifuzz_common::intake::{Admission, Intake, Origin, Sequence};
use omnifuzz_common::messages::{EstimateFlags, FrameFlags, ObstacleEstimate, SensorFrame};
use omnifuzz_common::scenario::{EstimatorConfig, Scenario};

use crate::Ekf;

/// What the node made of one frame.
// Returned by value once per frame; boxing the estimate would allocate on the hot path.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EstimatorStep {
    /// Publish this estimate (its `t_estimate_ns` and `compute_ns` are the driver's to
    /// stamp).
    Estimate(ObstacleEstimate),
    /// The frame was rejected (counted).
    Ignored,
    /// The plant ended the run.
    EndOfRun,
}

/// The estimator's per-frame behaviour.
#[derive(Debug, Clone)]
pub struct EstimatorNode {
    ekf: Ekf,
    frames: Intake,
    processed: u64,
    resets: u64,
}

impl EstimatorNode {
    /// A node filtering frames `period_s` apart.
    pub fn new(camera: PinholeCamera, config: EstimatorConfig, period_s: f64) -> EstimatorNode {
        EstimatorNode {
            ekf: Ekf::new(camera, config, period_s),
            frames: Intake::default(),
            processed: 0,
            resets: 0,
        }
    }

    /// The node of a scenario's camera, filter settings and rate.
    pub fn from_scenario(s: &Scenario) -> Result<EstimatorNode, CameraError> {
        Ok(EstimatorNode::new(s.camera.model()?, s.estimator, s.period_s()))
    }

    /// Believe frames from `plant` only (the publisher holding the plant's claim).
    pub fn follow_plant(&mut self, plant: Origin) {
        self.frames.follow(plant);
    }

    /// The publisher whose frames are believed, if known.
    pub fn plant(&self) -> Option<Origin> {
        self.frames.owner()
    }

    /// Handles one frame from `origin`.
    pub fn on_frame(&mut self, f: &SensorFrame, origin: Origin) -> EstimatorStep {
        match self.frames.admit(f, origin) {
            Admission::Rejected(_) => return EstimatorStep::Ignored,
            Admission::EndOfRun => return EstimatorStep::EndOfRun,
            Admission::Accepted(Sequence::Next) => {}
            Admission::Accepted(Sequence::Gap(n)) if f.flags.contains(FrameFlags::AFTER_SKIP) => {
                self.ekf.skip(n)
            }
            Admission::Accepted(Sequence::Gap(_) | Sequence::Restart) => {
                self.ekf.reset();
                self.resets += 1;
            }
        }
        let e = self.ekf.step(f.measurement());
        let mut covariance = [0.0; 16];
        // nalgebra stores columns; the wire wants rows: the transpose's columns are rows.
        covariance.copy_from_slice(Matrix4::from(e.covariance).transpose().as_slice());
        self.processed += 1;
        EstimatorStep::Estimate(ObstacleEstimate {
            status: e.status.to_wire(),
            epoch: f.epoch,
            cycle: f.cycle,
            t_sensor_ns: f.t_sensor_ns,
            state: e.obstacle().to_eq8(),
            covariance,
            nis: e.nis,
            flags: EstimateFlags::NONE
                .with(EstimateFlags::FUSED, e.fused)
                .with(EstimateFlags::GATED, e.gated),
            ..Default::default()
        })
    }

    /// The counts so far (`degraded` is the controller's and stays 0).
    pub fn counts(&self) -> ReceiverCounts {
        ReceiverCounts {
            processed: self.processed,
            rejected: self.frames.rejected(),
            foreign: self.frames.foreign(),
            malformed: self.frames.malformed(),
            resets: self.resets,
            degraded: 0,
            misstamped: 0,
        }
    }

    /// Measurements the filter's gate refused so far.
    pub fn gated(&self) -> u64 {
        self.ekf.gated_total()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use omnifuzz_common::camera::CameraConfig;

    const DT: f64 = 0.001;

    /// Frames of an obstacle moving at (0.4, −0.2) m/s from (5, 7), noise-free.
    fn frame(epoch: u64, cycle: u64, flags: FrameFlags) -> SensorFrame {
        let cam = CameraConfig::default().model().unwrap();
        let t = cycle as f64 * DT;
        let (u, v) = cam.project(5.0 + 0.4 * t, 7.0 - 0.2 * t).unwrap();
        SensorFrame {
            epoch,
            cycle,
            flags: flags | FrameFlags::MEASUREMENT_VALID,
            pixel: [u, v],
            ..Default::default()
        }
    }

    fn node() -> EstimatorNode {
        let mut n =
            EstimatorNode::new(CameraConfig::default().model().unwrap(), EstimatorConfig::default(), DT);
        n.follow_plant(Origin::default());
        n
    }

    fn estimate(n: &mut EstimatorNode, f: &SensorFrame) -> ObstacleEstimate {
        match n.on_frame(f, Origin::default()) {
            EstimatorStep::Estimate(e) => e,
            other => panic!("frame {} not estimated: {other:?}", f.cycle),
        }
    }

    fn tracked(n: &mut EstimatorNode, cycles: std::ops::Range<u64>) -> ObstacleEstimate {
        let mut last = None;
        for k in cycles {
            last = Some(estimate(n, &frame(1, k, FrameFlags::NONE)));
        }
        last.unwrap()
    }

    #[test]
    fn an_unannounced_gap_reinitializes_the_track() {
        let mut n = node();
        let before = tracked(&mut n, 0..300);
        assert!(before.obstacle().vx > 0.2, "the filter has learnt the velocity: {:?}", before.obstacle());
        // Frames 300..310 never arrive and the plant did not say it skipped them.
        let after = estimate(&mut n, &frame(1, 310, FrameFlags::NONE));
        assert_eq!(n.counts().resets, 2, "the first frame and the gap");
        assert_eq!(after.obstacle().vx, 0.0, "re-initialized: the velocity prior is zero");
        assert!(after.nis.is_nan(), "no innovation on an initialization");
    }

    #[test]
    fn an_announced_skip_is_predicted_through() {
        let mut n = node();
        tracked(&mut n, 0..300);
        let mut reference = n.clone();
        // The plant skipped 10 periods: the next frame says so.
        let after = estimate(&mut n, &frame(1, 310, FrameFlags::AFTER_SKIP));
        assert_eq!(n.counts().resets, 1, "only the first frame reset");
        assert!(after.nis.is_finite() && after.flags.contains(EstimateFlags::FUSED));
        // The same as ten frames without a measurement, then this one.
        for k in 300..310 {
            let mut f = frame(1, k, FrameFlags::NONE);
            f.flags = FrameFlags::NONE;
            estimate(&mut reference, &f);
        }
        let want = estimate(&mut reference, &frame(1, 310, FrameFlags::NONE));
        for (a, b) in after.state.iter().zip(want.state) {
            assert!((a - b).abs() < 1e-12, "{:?} vs {:?}", after.state, want.state);
        }
    }

    #[test]
    fn a_new_epoch_restarts_and_old_or_repeated_frames_are_dropped() {
        let mut n = node();
        tracked(&mut n, 0..50);
        assert_eq!(n.on_frame(&frame(1, 49, FrameFlags::NONE), Origin::default()), EstimatorStep::Ignored);
        assert_eq!(n.on_frame(&frame(1, 3, FrameFlags::NONE), Origin::default()), EstimatorStep::Ignored);
        let e = estimate(&mut n, &frame(2, 0, FrameFlags::NONE));
        assert_eq!((e.epoch, e.cycle), (2, 0));
        assert_eq!(n.on_frame(&frame(1, 50, FrameFlags::NONE), Origin::default()), EstimatorStep::Ignored);
        assert_eq!(
            n.counts(),
            ReceiverCounts {
                processed: 51,
                rejected: 3,
                foreign: 0,
                malformed: 0,
                resets: 2,
                degraded: 0,
                misstamped: 0
            }
        );
        let end = SensorFrame { flags: FrameFlags::END_OF_RUN, ..frame(2, 1, FrameFlags::NONE) };
        assert_eq!(n.on_frame(&end, Origin::default()), EstimatorStep::EndOfRun);
    }
}
