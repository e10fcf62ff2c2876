//! `--rogue`: a hostile publisher inside the launcher, forging the loop's messages while it
//! runs — the test that only a role's owner is believed.
//!
//! It imitates the real processes as far as an outsider can: a node per role, named as
//! the real one is (`<ns>.plant`, `<ns>.estimator`, `<ns>.controller`), each forging its
//! role's topic. In a launched run it starts before the processes do and takes every
//! role's claim first (a squatter), and takes a claim again whenever one falls free (a
//! thief in a restart window): so a receiver that goes by node names or by claims believes
//! it, and only one that asks the launcher's roster does not.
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

use crate::roles::PerRole;
use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::ipc::{Loop, RoleClaim, WaitMode, wait};
use omnifuzz_common::messages::{FrameFlags, ObstacleEstimate, SensorFrame, TrackStatus, WheelCommand};
use omnifuzz_common::mode::Role;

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
    /// Starts forging in `namespace`; `squat`: take every role's claim it can, now and
    /// whenever one falls free (only in a run whose processes go by the roster: a process
    /// started by the claims would rightly refuse to start beside a squatter).
    pub fn start(namespace: &str, squat: bool) -> Rogue {
        let stop = Arc::new(AtomicBool::new(false));
        let (ns, flag) = (namespace.to_string(), stop.clone());
        let (squatting, squatted) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || forge(&ns, squat, &flag, squatting));
        // A squatter is there before anyone starts: wait for its first claims (or its end,
        // if it failed: `finish` says why).
        let _ = squatted.recv();
        Rogue { stop, thread }
    }

    /// Stops forging; what was sent.
    pub fn finish(self) -> anyhow::Result<Forged> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().map_err(|_| anyhow::anyhow!("the rogue publisher panicked"))?
    }
}

fn forge(
    namespace: &str,
    squat: bool,
    stop: &AtomicBool,
    squatting: std::sync::mpsc::Sender<()>,
) -> anyhow::Result<Forged> {
    // One node per role, named as the real process's node is.
    let open = |role: Role| {
        Loop::open(namespace, role.name()).with_context(|| format!("the rogue {role} cannot open the loop"))
    };
    let lps = PerRole {
        plant: open(Role::Plant)?,
        estimator: open(Role::Estimator)?,
        controller: open(Role::Controller)?,
    };
    let real = lps.plant.sensor.inbox()?;
    let frames = lps.plant.sensor.outbox()?;
    let estimates = lps.estimator.estimate.outbox()?;
    let commands = lps.controller.command.outbox()?;
    let mut claims: PerRole<Option<RoleClaim>> = PerRole::default();
    let mut sent = Forged::default();
    let mut latest: Option<SensorFrame> = None;
    let mut next = monotonic_ns();
    let mut k = 0u64;
    while !stop.load(Ordering::Relaxed) {
        if squat {
            for role in Role::ALL {
                if claims[role].is_none() {
                    claims[role] = lps[role].claim(role).ok();
                }
            }
        }
        let _ = squatting.send(());
        wait(WaitMode::Event, &[&real], next)?;
        while let Some(d) = real.receive()? {
            if d.origin != frames.id() {
                // A real end of run: the receivers stop at it, so what the rogue sent after
                // would reach nobody, and nobody could count it refused. It waits for the
                // next plant's frames (a restarted plant's), still holding its claims.
                latest = (!d.message.flags.contains(FrameFlags::END_OF_RUN)).then_some(d.message);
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
