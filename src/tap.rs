//! A passive listener on a running loop: the fourth, optional process behind `omnifuzz
//! echo` (the messages on the terminal) and `omnifuzz view` (served to Foxglove).
//!
//! It only subscribes — no claim, no publisher — so the real-time three never wait for it:
//! the services discard the oldest sample for a slow subscriber instead of blocking the
//! publisher (`enable_safe_overflow`), and the plant starts on the estimator's and
//! controller's claims, not on subscriber counts a tap could inflate. Every message is
//! shown as it arrived, unvalidated: a tap is for looking, and a forged message is worth
//! seeing.
//!
//! ```
//! use omnifuzz_common::messages::SensorFrame;
//! let (topic, json) = omnifuzz::tap::Tapped::Frame(SensorFrame { cycle: 7, ..Default::default() }).to_json();
//! assert_eq!((topic, json["cycle"].as_u64()), ("sensor", Some(7)));
//! ```

use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::ipc::{Inbox, Loop, WaitMode, wait};
use omnifuzz_common::messages::{FrameFlags, ObstacleEstimate, SensorFrame, WheelCommand};
use serde_json::{Value, json};

/// One message seen on the loop.
#[derive(Debug, Clone, Copy)]
pub enum Tapped {
    /// Plant → estimator, controller.
    Frame(SensorFrame),
    /// Estimator → controller.
    Estimate(ObstacleEstimate),
    /// Controller → plant.
    Command(WheelCommand),
}

/// The topics, as `echo --topics` names them.
pub const TOPICS: [&str; 3] = ["sensor", "estimate", "command"];

/// JSON has no NaN: `echo` prints an absent value (a missed cycle's fields) as null.
fn num(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

fn nums(v: &[f64]) -> Value {
    Value::Array(v.iter().map(|x| num(*x)).collect())
}

impl Tapped {
    /// Its topic and its fields as JSON (NaN as null).
    pub fn to_json(&self) -> (&'static str, Value) {
        match self {
            Tapped::Frame(f) => (
                "sensor",
                json!({
                    "epoch": f.epoch, "cycle": f.cycle, "t_sensor_ns": f.t_sensor_ns, "sim_time": num(f.sim_time),
                    "robot": nums(&f.robot), "pixel": nums(&f.pixel), "leg": f.leg, "target": nums(&f.target),
                    "measurement_valid": f.flags.contains(FrameFlags::MEASUREMENT_VALID),
                    "end_of_run": f.flags.contains(FrameFlags::END_OF_RUN), "flags": f.flags.bits,
                }),
            ),
            Tapped::Estimate(e) => (
                "estimate",
                json!({
                    "epoch": e.epoch, "cycle": e.cycle, "t_sensor_ns": e.t_sensor_ns, "t_estimate_ns": e.t_estimate_ns,
                    "compute_ns": e.compute_ns, "status": e.track_status().map_or("invalid", |s| s.name()),
                    "state": nums(&e.state), "covariance": nums(&e.covariance), "nis": num(e.nis), "flags": e.flags.bits,
                }),
            ),
            Tapped::Command(c) => (
                "command",
                json!({
                    "epoch": c.epoch, "cycle": c.cycle, "t_sensor_ns": c.t_sensor_ns, "t_command_ns": c.t_command_ns,
                    "compute_ns": c.compute_ns, "torques": nums(&c.torques), "force": num(c.force), "alpha": num(c.alpha),
                    "fuzzy_inputs": nums(&c.fuzzy_inputs), "desired_accel": nums(&c.desired_accel),
                    "estimate": nums(&c.estimate), "flags": c.flags.bits,
                }),
            ),
        }
    }

    /// The plant announced the end of its run.
    pub fn is_end_of_run(&self) -> bool {
        matches!(self, Tapped::Frame(f) if f.flags.contains(FrameFlags::END_OF_RUN))
    }
}

/// A tap stopped (a signal) while it waited for a loop to appear.
#[derive(Debug, thiserror::Error)]
#[error("stopped while waiting for a loop in namespace '{namespace}'")]
pub struct Stopped {
    /// The namespace it waited on.
    pub namespace: String,
}

/// Subscribed to a loop's three services.
pub struct Tap {
    _lp: Loop,
    frames: Inbox<SensorFrame>,
    estimates: Inbox<ObstacleEstimate>,
    commands: Inbox<WheelCommand>,
}

impl Tap {
    /// Attaches to the loop in `namespace`, waiting for it to start if it has not yet
    /// (until `stopped()` or `wait` has passed): passive, it takes none of the loop's
    /// ports (its own are in [`omnifuzz_common::ipc::MAX_TAPS`] slots kept for taps) and
    /// makes no service, so a run started after it finds its namespace free.
    pub fn open(
        namespace: &str,
        wait: std::time::Duration,
        stopped: &dyn Fn() -> bool,
    ) -> anyhow::Result<Tap> {
        let since = std::time::Instant::now();
        let lp = loop {
            match Loop::open_tap(namespace) {
                Ok(lp) => break lp,
                Err(omnifuzz_common::ipc::IpcError::Missing { .. })
                    if since.elapsed() < wait && !stopped() =>
                {
                    // No loop yet: nothing to be woken by but its services appearing.
                    std::thread::sleep(std::time::Duration::from_millis(100));
                }
                Err(omnifuzz_common::ipc::IpcError::Missing { .. }) if stopped() => {
                    return Err(Stopped { namespace: namespace.to_string() }.into());
                }
                Err(omnifuzz_common::ipc::IpcError::Missing { .. }) => anyhow::bail!(
                    "no loop in namespace '{namespace}' within {:.0} s: is one running there? (omnifuzz run --namespace {namespace})",
                    wait.as_secs_f64()
                ),
                Err(e) => return Err(e.into()),
            }
        };
        let _turn = omnifuzz_common::ipc::TapLock::take(namespace)?;
        Ok(Tap {
            frames: lp.sensor.tap_inbox()?,
            estimates: lp.estimate.tap_inbox()?,
            commands: lp.command.tap_inbox()?,
            _lp: lp,
        })
    }

    /// Waits up to `timeout_ns` for messages and returns what arrived, in topic order.
    pub fn next(&self, timeout_ns: u64) -> anyhow::Result<Vec<Tapped>> {
        wait(WaitMode::Event, &[&self.frames, &self.estimates, &self.commands], monotonic_ns() + timeout_ns)?;
        let mut out = Vec::new();
        while let Some(d) = self.frames.receive()? {
            out.push(Tapped::Frame(d.message));
        }
        while let Some(d) = self.estimates.receive()? {
            out.push(Tapped::Estimate(d.message));
        }
        while let Some(d) = self.commands.receive()? {
            out.push(Tapped::Command(d.message));
        }
        Ok(out)
    }
}
