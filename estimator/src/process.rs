//! The estimator process: the [`EstimatorNode`] driven over iceoryx2.
//!
//! The driver only waits on the frame event, receives, hands each frame to the node and
//! sends what the node answers; every decision about a frame is the node's. Before it
//! believes a frame from a publisher it has not seen, it reads the plant's claim, so a
//! restarted plant is followed and any other publisher's frames are rejected by the node.

use anyhow::Context;
use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::ipc::{Contesters, Loop, wait};
use omnifuzz_common::mode::Role;
use omnifuzz_common::process::{ConnectWait, ProcessOptions, ReceiverReport};
use omnifuzz_common::rusage::Window;
use omnifuzz_common::scenario::Scenario;
use omnifuzz_common::signals::Termination;

use crate::{EstimatorNode, EstimatorStep};

/// How long one wait may last without input before the stop flag is looked at again.
const IDLE_WAIT_NS: u64 = 100_000_000;

/// Runs the estimator until the end-of-run frame or a signal.
pub fn run(s: &Scenario, o: &ProcessOptions, stop: &Termination) -> anyhow::Result<ReceiverReport> {
    let mut node = EstimatorNode::from_scenario(s).context("camera")?;
    let lp = Loop::open_as(&o.namespace, Role::Estimator.name(), o.trust)?;
    let frames = lp.sensor.inbox()?;
    let estimates = lp.estimate.outbox()?;
    let _claim = lp.claim(Role::Estimator)?;
    let plant = lp.watch(Role::Plant)?;
    let mut contesters = Contesters::default();
    let realtime = o.realtime.apply();
    // Opened at the first estimate sent: iceoryx2 maps a connection's memory on first
    // use, and that belongs to start-up.
    let mut window: Option<Window> = None;
    tracing::info!(namespace = %o.namespace, "waiting for the plant's first frame");
    let mut connecting = Some(ConnectWait::new(&o.namespace, monotonic_ns(), o.connect_timeout_s));
    'run: while !stop.requested() {
        wait(o.wait, &[&frames], monotonic_ns() + IDLE_WAIT_NS)?;
        if let Some(c) = &mut connecting
            && c.check(monotonic_ns())?
        {
            tracing::info!(namespace = %o.namespace, "still waiting for the plant");
        }
        while let Some(d) = frames.receive()? {
            if let Some(owner) = plant.changed_owner(&lp.sensor, node.plant(), d.origin, &d.message) {
                node.follow_plant(owner);
            }
            if node.plant() != Some(d.origin) {
                contesters.note(&plant, &lp.sensor, d.origin);
            }
            let t0 = monotonic_ns();
            match node.on_frame(&d.message, d.origin) {
                EstimatorStep::Estimate(mut e) => {
                    connecting = None;
                    e.compute_ns = monotonic_ns() - t0;
                    estimates.send(e)?;
                    window.get_or_insert_with(Window::open);
                }
                EstimatorStep::Ignored => {}
                EstimatorStep::EndOfRun => break 'run,
            }
        }
    }
    Ok(ReceiverReport {
        counts: node.counts(),
        realtime,
        usage: window.map(|w| w.close()).unwrap_or_default(),
        contested_by: contesters.named().to_vec(),
    })
}
