//! `--rogue`: a hostile publisher inside the launcher, forging the loop's messages while it
//! runs — the test that only a role's claimed owner is believed.
//!
//! It listens to the real frames to learn the run's epoch and cycle, then sends, one at a
//! time and round and round, the forgeries that would do the most harm if believed: an end
//! of run of the real epoch; a jump to epoch `u64::MAX` and to cycle `u64::MAX`; a frame
//! teleporting the robot; a "ghost obstacle" estimate on the robot; a full-torque command
//! answering the real cycle. Every one is well-formed, so only its origin gives it away.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context;
use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::ipc::{Loop, WaitMode, wait};
use omnifuzz_common::messages::{FrameFlags, ObstacleEstimate, SensorFrame, TrackStatus, WheelCommand};

/// How often a forgery goes out.
const EVERY: Duration = Duration::from_millis(20);

/// What the rogue sent.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Forged {
    /// Forged frames (each reaches the estimator and the controller).
    pub frames: u64,
    /// Forged estimates (to the controller).
    pub estimates: u64,
    /// Forged commands (to the plant).
    pub commands: u64,
}

/// The rogue publisher's thread.
pub struct Rogue {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<anyhow::Result<Forged>>,
}

impl Rogue {
    /// Starts forging in `namespace`.
    pub fn start(namespace: &str) -> Rogue {
        let stop = Arc::new(AtomicBool::new(false));
        let (ns, flag) = (namespace.to_string(), stop.clone());
        let thread = std::thread::spawn(move || forge(&ns, &flag));
        Rogue { stop, thread }
    }

    /// Stops forging; what was sent.
    pub fn finish(self) -> anyhow::Result<Forged> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().map_err(|_| anyhow::anyhow!("the rogue publisher panicked"))?
    }
}

fn forge(namespace: &str, stop: &AtomicBool) -> anyhow::Result<Forged> {
    let lp = Loop::open(namespace, "rogue").context("the rogue publisher cannot open the loop")?;
    let real = lp.sensor.inbox()?;
    let frames = lp.sensor.outbox()?;
    let estimates = lp.estimate.outbox()?;
    let commands = lp.command.outbox()?;
    let mut sent = Forged::default();
    let mut latest: Option<SensorFrame> = None;
    let mut next = monotonic_ns();
    let mut k = 0u64;
    while !stop.load(Ordering::Relaxed) {
        wait(WaitMode::Event, &[&real], next)?;
        while let Some(d) = real.receive()? {
            if d.origin != frames.id() && !d.message.flags.contains(FrameFlags::END_OF_RUN) {
                latest = Some(d.message);
            }
        }
        if monotonic_ns() < next {
            continue;
        }
        next = monotonic_ns() + EVERY.as_nanos() as u64;
        let Some(f) = latest else { continue };
        let frame = |flags, epoch, cycle| SensorFrame { flags, epoch, cycle, ..f };
        match k % 7 {
            0 => frames.send(frame(FrameFlags::END_OF_RUN, f.epoch, f.cycle + 1))?,
            1 => frames.send(frame(f.flags, u64::MAX, 0))?,
            2 => frames.send(frame(f.flags, f.epoch, u64::MAX))?,
            3 => {
                let mut teleport = frame(f.flags, f.epoch, f.cycle + 1);
                teleport.robot[0] += 3.0;
                frames.send(teleport)?
            }
            4 => estimates.send(ObstacleEstimate {
                status: TrackStatus::Tracking.to_wire(),
                epoch: f.epoch,
                cycle: f.cycle,
                state: [f.robot[0] + 0.2, 0.0, f.robot[1], 0.0],
                covariance: [0.0; 16],
                nis: 0.0,
                ..Default::default()
            })?,
            5 => {
                estimates.send(ObstacleEstimate { epoch: u64::MAX, cycle: f.cycle, ..Default::default() })?
            }
            _ => commands.send(WheelCommand {
                epoch: f.epoch,
                cycle: f.cycle,
                torques: [1.0, -1.0, 1.0],
                ..Default::default()
            })?,
        }
        match k % 7 {
            0..=3 => sent.frames += 1,
            4 | 5 => sent.estimates += 1,
            _ => sent.commands += 1,
        }
        k += 1;
    }
    Ok(sent)
}
