//! The controller process: the [`ControllerNode`] driven over iceoryx2.
//!
//! The driver waits as the node's [`crate::WakePlan`] says (on estimates alone while they
//! flow, on frames too otherwise, never past the node's deadline), hands every frame and
//! estimate to the node, and sends the commands the node answers. Before it believes a
//! publisher it has not seen, it reads that role's claim, so a restarted plant or estimator
//! is followed and anyone else is rejected by the node.

use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::ipc::{Contesters, Loop, Wakeable, wait};
use omnifuzz_common::mode::{Mode, Role};
use omnifuzz_common::process::{ConnectWait, ProcessOptions, ReceiverReport};
use omnifuzz_common::rusage::Window;
use omnifuzz_common::scenario::Scenario;
use omnifuzz_common::signals::Termination;

use omnifuzz_common::counts::ReceiverCounts;
use omnifuzz_common::intake::Origin;
use omnifuzz_common::messages::{ObstacleEstimate, SensorFrame, WheelCommand};

use crate::{Controller, ControllerNode, FrameIntake, WakePlan};

/// Runs the controller until the end-of-run frame or a signal.
pub fn run(s: &Scenario, o: &ProcessOptions, stop: &Termination) -> anyhow::Result<ReceiverReport> {
    let mut node = ControllerNode::new(Controller::from_scenario(s)?, s.rate_hz);
    node.set_lockstep(o.mode == Mode::Lockstep);
    drive(&mut node, o, stop)
}

/// What the driver calls on a node: the [`ControllerNode`] in this process, or a
/// `remote::RemoteNode` standing in for one on a target (feature `pil-host`). The driver calls
/// `next_command` until `None`, then `wake_plan`, every time round its loop.
pub trait DrivenNode {
    /// See [`ControllerNode::wake_plan`].
    fn wake_plan(&mut self, now_ns: u64) -> anyhow::Result<WakePlan>;
    /// See [`ControllerNode::estimator_check_due`].
    fn estimator_check_due(&mut self, now_ns: u64) -> anyhow::Result<bool>;
    /// See [`ControllerNode::estimator_gone`].
    fn estimator_gone(&mut self, gone: bool) -> anyhow::Result<()>;
    /// See [`ControllerNode::owners`].
    fn owners(&self) -> (Option<Origin>, Option<Origin>);
    /// See [`ControllerNode::follow_plant`].
    fn follow_plant(&mut self, plant: Origin) -> anyhow::Result<()>;
    /// See [`ControllerNode::follow_estimator`].
    fn follow_estimator(&mut self, estimator: Origin) -> anyhow::Result<()>;
    /// See [`ControllerNode::on_frame`].
    fn on_frame(&mut self, f: &SensorFrame, origin: Origin, now_ns: u64) -> anyhow::Result<FrameIntake>;
    /// See [`ControllerNode::on_estimate`].
    fn on_estimate(&mut self, e: &ObstacleEstimate, origin: Origin, now_ns: u64) -> anyhow::Result<()>;
    /// See [`ControllerNode::next_command`].
    fn next_command(&mut self, now_ns: u64) -> anyhow::Result<Option<WheelCommand>>;
    /// See [`ControllerNode::counts`].
    fn counts(&mut self) -> anyhow::Result<ReceiverCounts>;
    /// The most of its owner's messages of one stream the driver hands over before it
    /// turns to the other and to the commands (others' messages are counted and dropped
    /// at once, and do not count). A node in this process takes every message waiting (a
    /// microsecond each); one whose every call takes longer than a period would otherwise
    /// never finish draining the estimates, and never see a frame.
    fn drain_limit(&self) -> usize {
        usize::MAX
    }
}

impl DrivenNode for ControllerNode {
    fn wake_plan(&mut self, now_ns: u64) -> anyhow::Result<WakePlan> {
        Ok(ControllerNode::wake_plan(self, now_ns))
    }
    fn estimator_check_due(&mut self, now_ns: u64) -> anyhow::Result<bool> {
        Ok(ControllerNode::estimator_check_due(self, now_ns))
    }
    fn estimator_gone(&mut self, gone: bool) -> anyhow::Result<()> {
        ControllerNode::estimator_gone(self, gone);
        Ok(())
    }
    fn owners(&self) -> (Option<Origin>, Option<Origin>) {
        ControllerNode::owners(self)
    }
    fn follow_plant(&mut self, plant: Origin) -> anyhow::Result<()> {
        ControllerNode::follow_plant(self, plant);
        Ok(())
    }
    fn follow_estimator(&mut self, estimator: Origin) -> anyhow::Result<()> {
        ControllerNode::follow_estimator(self, estimator);
        Ok(())
    }
    fn on_frame(&mut self, f: &SensorFrame, origin: Origin, now_ns: u64) -> anyhow::Result<FrameIntake> {
        Ok(ControllerNode::on_frame(self, f, origin, now_ns))
    }
    fn on_estimate(&mut self, e: &ObstacleEstimate, origin: Origin, now_ns: u64) -> anyhow::Result<()> {
        ControllerNode::on_estimate(self, e, origin, now_ns);
        Ok(())
    }
    fn next_command(&mut self, now_ns: u64) -> anyhow::Result<Option<WheelCommand>> {
        Ok(ControllerNode::next_command(self, now_ns))
    }
    fn counts(&mut self) -> anyhow::Result<ReceiverCounts> {
        Ok(ControllerNode::counts(self))
    }
}

/// Drives `node` over iceoryx2 until the end-of-run frame or a signal.
pub fn drive(
    node: &mut impl DrivenNode,
    o: &ProcessOptions,
    stop: &Termination,
) -> anyhow::Result<ReceiverReport> {
    let lp = Loop::open_as(&o.namespace, Role::Controller.name(), o.trust)?;
    let frames = lp.sensor.inbox()?;
    let estimates = lp.estimate.inbox()?;
    let commands = lp.command.outbox()?;
    let _claim = lp.claim(Role::Controller)?;
    let (plant, estimator) = (lp.watch(Role::Plant)?, lp.watch(Role::Estimator)?);
    let mut contesters = Contesters::default();
    let realtime = o.realtime.apply();
    // Opened at the first command sent: iceoryx2 maps a connection's memory on first
    // use, and that belongs to start-up.
    let mut window: Option<Window> = None;
    tracing::info!(namespace = %o.namespace, "waiting for the plant's first frame");
    let mut connecting = Some(ConnectWait::new(&o.namespace, monotonic_ns(), o.connect_timeout_s));
    let mut backlog = false;
    'run: while !stop.requested() {
        if let Some(c) = &mut connecting
            && c.check(monotonic_ns())?
        {
            tracing::info!(namespace = %o.namespace, "still waiting for the plant");
        }
        let plan = node.wake_plan(monotonic_ns())?;
        if backlog {
            // A drain stopped at its limit: what is left raised no new event to wait for.
        } else if plan.listen_frames {
            wait(o.wait, &[&estimates, &frames], plan.deadline_ns)?;
        } else {
            // The frame events pile up undrained, which costs nothing: iceoryx2 sends one
            // wake-up datagram per drain, and later notifications see it pending and skip
            // the send (cheaper for the plant, too). The first wait on frames drains them.
            wait(o.wait, &[&estimates], plan.deadline_ns)?;
        }
        if node.estimator_check_due(monotonic_ns())? {
            node.estimator_gone(!estimator.alive())?;
        }
        let limit = node.drain_limit();
        let mut taken = 0;
        while taken < limit
            && let Some(d) = frames.receive()?
        {
            if let Some(owner) = plant.changed_owner(&lp.sensor, node.owners().0, d.origin, &d.message) {
                node.follow_plant(owner)?;
            }
            if node.owners().0 == Some(d.origin) {
                taken += 1;
            } else {
                contesters.note(&plant, &lp.sensor, d.origin);
            }
            match node.on_frame(&d.message, d.origin, monotonic_ns())? {
                FrameIntake::EndOfRun => break 'run,
                FrameIntake::Taken if node.owners().0 == Some(d.origin) => connecting = None,
                FrameIntake::Taken => {}
            }
        }
        backlog = taken == limit && frames.ready();
        taken = 0;
        while taken < limit
            && let Some(d) = estimates.receive()?
        {
            if let Some(owner) = estimator.changed_owner(&lp.estimate, node.owners().1, d.origin, &d.message)
            {
                node.follow_estimator(owner)?;
            }
            if node.owners().1 == Some(d.origin) {
                taken += 1;
            } else {
                contesters.note(&estimator, &lp.estimate, d.origin);
            }
            node.on_estimate(&d.message, d.origin, monotonic_ns())?;
        }
        backlog |= taken == limit && estimates.ready();
        loop {
            let t0 = monotonic_ns();
            let Some(mut command) = node.next_command(t0)? else { break };
            command.compute_ns = monotonic_ns() - t0;
            commands.send(command)?;
            window.get_or_insert_with(Window::open);
        }
    }
    Ok(ReceiverReport {
        counts: node.counts()?,
        realtime,
        usage: window.map(|w| w.close()).unwrap_or_default(),
        contested_by: contesters.named().to_vec(),
    })
}
