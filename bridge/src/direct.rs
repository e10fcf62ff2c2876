//! A controller that speaks zenoh itself: on the controller's host, one process runs our
//! [`ControllerNode`] on the frames and estimates the plant's side sends (its bridge, or
//! the plant on zenoh itself: `direct_plant`), and answers
//! over zenoh — no iceoryx2 and no bridge there. It is the other half of a bridge pair to
//! the plant's bridge (the same envelopes, hellos and [`PeerLock`]), and it takes one
//! iceoryx2 hop out of each direction: a bridged command went controller → iceoryx2 →
//! far bridge → zenoh, and the first hop cost about a raw iceoryx2 hop (the controller's
//! notification and its way back to sleep before the bridge ran on their shared CPU).
//!
//! [`HostedController`] is the policy without a transport — samples in, commands out —
//! so a test drives it with envelopes and time; [`run`] is the driver: the node's work
//! happens in zenoh's callback as each sample arrives, and this thread only says hello and
//! gives the node its deadlines (a degraded answer when estimates stop).
//!
//! ```
//! use omnifuzz_bridge::direct::HostedController;
//! use omnifuzz_bridge::link::{Envelope, Hello, Kind};
//! use omnifuzz_bridge::plan::{RoleSet, TopicKind};
//! use omnifuzz_common::messages::{ObstacleEstimate, SensorFrame};
//! use omnifuzz_common::wire::Wire;
//! use omnifuzz_controller::{Controller, ControllerNode};
//! let s = omnifuzz_common::scenario::Scenario::from_toml_str(
//!     "name = 'x'\nseed = 1\n[robot]\nstart = [6.0, 10.0]\n[target]\nposition = [7.0, 1.0]\n\
//!      [obstacle.motion]\nkind = 'constant-velocity'\nstart = [4.0, 5.0]\nvelocity = [0.2, 0.0]\n",
//!     "inline",
//! )?;
//! let node = ControllerNode::new(Controller::from_scenario(&s)?, s.rate_hz);
//! let mut hosted = HostedController::new([1; 16], node, false);
//! let peer = [2; 16];
//! let sample = |kind, body: &[u8]| {
//!     let mut b = Vec::new();
//!     Envelope { kind, sender: peer, t_send_ns: 0 }.write(&mut b, body);
//!     b
//! };
//! let hello = Hello { present: RoleSet(0b011), ready: true, echo_t_ns: 0, held_ns: 0 };
//! let mut out = heapless::Vec::new();
//! hosted.on_sample(&sample(Kind::Hello, &hello.body()), 10, &mut out);
//! let frame = SensorFrame { epoch: 1, robot: [6.0, 10.0, 0.0, 0.0, 0.0, 0.0], target: [7.0, 1.0], ..Default::default() };
//! let mut body = [0u8; SensorFrame::WIRE_SIZE];
//! frame.encode(&mut body);
//! hosted.on_sample(&sample(Kind::Message(TopicKind::Sensor), &body), 20, &mut out);
//! let mut body = [0u8; ObstacleEstimate::WIRE_SIZE];
//! ObstacleEstimate { epoch: 1, ..Default::default() }.encode(&mut body);
//! hosted.on_sample(&sample(Kind::Message(TopicKind::Estimate), &body), 30, &mut out);
//! assert_eq!(out.len(), 1, "the frame is answered once its estimate is in");
//! assert_eq!((out[0].epoch, out[0].cycle), (1, 0));
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::cell::RefCell;
use std::sync::{Arc, Mutex};

use anyhow::bail;
use hdrhistogram::Histogram;
use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::counts::ReceiverCounts;
use omnifuzz_common::intake::Origin;
use omnifuzz_common::latency::{histogram, record};
use omnifuzz_common::messages::{LoopMessage, ObstacleEstimate, SensorFrame, WheelCommand};
use omnifuzz_common::mode::Role;
use omnifuzz_common::signals::Termination;
use omnifuzz_common::wire::Wire;
use omnifuzz_controller::{ControllerNode, FrameIntake};
use serde::{Deserialize, Serialize};
use zenoh::Wait;

use crate::link::{BridgeId, Envelope, HELLO_PERIOD_NS, Hello, Kind, LinkEnd, PeerNews, PeerWatch, Received};
use crate::plan::{RoleSet, TopicKind};
use crate::process::{
    BridgeOptions, BridgeReport, LINGER_NS, PEER_TIMEOUT_NS, RoundTrip, Stages, TopicCounts,
};

/// Commands one sample (or one deadline) can release: a frame's answer, or after a stall
/// the answers of every frame whose estimate came in the burst (the node keeps 16).
pub type Commands = heapless::Vec<WheelCommand, 16>;

/// How often the driver looks at the node's deadlines at the least.
const POLL_NS: u64 = 10_000_000;

/// The controller's side of the link, without a transport: what a sample from the
/// plant's bridge does to the node, and which commands it answers.
pub struct HostedController {
    end: LinkEnd,
    node: ControllerNode,
    /// Whether the peer's newest hello says the estimator runs over there.
    estimator_there: bool,
    ended: bool,
    proxied: TopicCounts,
    invalid: u64,
    transit: Histogram<u64>,
    compute: Histogram<u64>,
}

impl HostedController {
    /// This side (`me`, its zenoh id) hosting `node`; `lockstep` as the loop runs.
    pub fn new(me: BridgeId, mut node: ControllerNode, lockstep: bool) -> HostedController {
        node.set_lockstep(lockstep);
        // Everything it hears comes through the peer lock, which is the claim here: the
        // node believes one origin, the link's.
        node.follow_plant(Origin::default());
        node.follow_estimator(Origin::default());
        HostedController {
            end: LinkEnd::new(me, PEER_TIMEOUT_NS),
            node,
            estimator_there: true,
            ended: false,
            proxied: TopicCounts::default(),
            invalid: 0,
            transit: histogram(),
            compute: histogram(),
        }
    }

    /// One sample from the link at `now_ns`; the commands it releases go to `out`.
    pub fn on_sample(&mut self, bytes: &[u8], now_ns: u64, out: &mut Commands) {
        let Some(received) = self.end.receive(bytes, now_ns) else { return };
        match received {
            Received::Hello(h) => {
                // What the iceoryx2 driver learns from the OS; the node says when it
                // counts (in lockstep only a gone estimator makes an estimate overdue).
                self.estimator_there = h.present.contains(Role::Estimator);
            }
            Received::Message { topic: t, body, t_send_ns, .. } => {
                let taken = match t {
                    TopicKind::Sensor => self.decoded::<SensorFrame>(body).map(|f| {
                        if self.node.on_frame(&f, Origin::default(), now_ns) == FrameIntake::EndOfRun {
                            self.ended = true;
                        }
                    }),
                    TopicKind::Estimate => self
                        .decoded::<ObstacleEstimate>(body)
                        .map(|e| self.node.on_estimate(&e, Origin::default(), now_ns)),
                    // Commands go the other way: the plant's bridge sends none.
                    TopicKind::Command => None,
                };
                if taken.is_some() {
                    self.proxied.add(t);
                    record(&mut self.transit, now_ns.saturating_sub(t_send_ns));
                }
                self.poll(now_ns, out);
            }
        }
    }

    fn decoded<T: LoopMessage + Wire>(&mut self, body: &[u8]) -> Option<T> {
        crate::link::decode_valid(body, &mut self.end.undecodable, &mut self.invalid)
    }

    /// The commands the node answers at `now_ns` (fresh ones, or a degraded answer once
    /// an estimate is overdue), with their compute time; `out` as room allows (the rest
    /// wait for the next call).
    pub fn poll(&mut self, now_ns: u64, out: &mut Commands) {
        if self.node.estimator_check_due(now_ns) {
            self.node.estimator_gone(!self.estimator_there);
        }
        while !out.is_full() {
            let t0 = monotonic_ns();
            let Some(mut c) = self.node.next_command(now_ns) else { break };
            c.compute_ns = monotonic_ns().saturating_sub(t0);
            record(&mut self.compute, c.compute_ns);
            let _ = out.push(c);
        }
    }

    /// The hello this side says: the controller runs here, and nothing is left to claim.
    pub fn hello(&self, now_ns: u64) -> Hello {
        let (echo_t_ns, held_ns) = self.end.echo(now_ns);
        Hello { present: RoleSet::of(&[Role::Controller]), ready: true, echo_t_ns, held_ns }
    }

    /// When the node must be polled again at the latest.
    pub fn deadline_ns(&self, now_ns: u64) -> u64 {
        self.node.wake_plan(now_ns).deadline_ns
    }

    /// Whether the end-of-run frame came.
    pub fn ended(&self) -> bool {
        self.ended
    }

    /// Whether the peer is heard.
    pub fn connected(&self, now_ns: u64) -> bool {
        self.end.connected(now_ns)
    }

    /// What it did: the link's side as a bridge reports it, and the node's counts.
    pub fn report(&self, sent: TopicCounts, link_losses: u64) -> DirectReport {
        let p = |h: &Histogram<u64>| crate::process::percentiles(h);
        DirectReport {
            link: BridgeReport {
                remote: RoleSet::of(&[Role::Plant, Role::Estimator]).describe(),
                sent,
                proxied: self.proxied,
                invalid: self.invalid,
                undecodable: self.end.undecodable,
                foreign_link: self.end.peer().foreign(),
                peer_changes: self.end.peer().changes(),
                link_losses,
                round_trip: p(self.end.round_trip()),
                stages: Stages { transit: p(&self.transit), ..Default::default() },
                ..Default::default()
            },
            counts: self.node.counts(),
            compute: p(&self.compute),
        }
    }
}

/// What a direct controller did, written as JSON when it exits.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DirectReport {
    /// Its side of the link, as a bridge reports it (`proxied`: the frames and estimates
    /// handed to the node; `sent`: the commands).
    #[serde(flatten)]
    pub link: BridgeReport,
    /// What the controller node counted of its input.
    pub counts: ReceiverCounts,
    /// The node's compute time per command.
    pub compute: RoundTrip,
}

thread_local! {
    /// Whether this thread asked for SCHED_FIFO yet.
    static FIFO_ASKED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// SCHED_FIFO at `priority` for the calling thread (zenoh's receive thread, where the node
/// runs), asked once per thread; a refusal is said once.
fn fifo_once(priority: u8) {
    if FIFO_ASKED.replace(true) {
        return;
    }
    let request =
        omnifuzz_common::realtime::RealtimeRequest { fifo_priority: Some(priority), lock_memory: false };
    let status = request.apply();
    tracing::info!(fifo = %status.fifo.describe(), "the controller's thread");
}

thread_local! {
    /// The envelope being written, one per thread that sends (zenoh's callback, this one).
    static ENVELOPE: RefCell<Vec<u8>> = RefCell::new(Vec::with_capacity(256));
}

/// Stamps and sends `commands`; returns how many zenoh took.
fn send(publisher: &zenoh::pubsub::Publisher<'static>, me: BridgeId, commands: &Commands) -> u64 {
    if commands.is_empty() {
        return 0;
    }
    // Taken out for the sends, not borrowed across them: zenoh hands a put to this
    // session's own subscriber on this thread, whose callback comes back here (with
    // nothing to send: its own samples answer nothing).
    let mut buf = ENVELOPE.take();
    let mut sent = 0;
    {
        let buf = &mut buf;
        for c in commands {
            let mut c = *c;
            let mut body = [0u8; WheelCommand::WIRE_SIZE];
            let now = monotonic_ns();
            c.stamp(now);
            c.encode(&mut body);
            Envelope { kind: Kind::Message(TopicKind::Command), sender: me, t_send_ns: now }
                .write(buf, &body);
            sent += publisher.put(buf.as_slice()).wait().is_ok() as u64;
        }
    }
    ENVELOPE.set(buf);
    sent
}

/// Runs the controller over zenoh until the end of the run has come, or a stop request.
/// `o.remote` must be the plant and the estimator; `o.namespace` is unused (no iceoryx2
/// here). `lockstep` as the plant runs.
pub fn run(
    o: &BridgeOptions,
    node: ControllerNode,
    lockstep: bool,
    fifo: Option<u8>,
    stop: &Termination,
) -> anyhow::Result<DirectReport> {
    if RoleSet::of(&o.remote) != RoleSet::of(&[Role::Plant, Role::Estimator]) {
        bail!("--as-controller: the other host runs the plant and the estimator (--remote plant,estimator)");
    }
    let session = crate::process::LinkSession::open(o)?;
    let me: BridgeId = session.zid().to_le_bytes();
    if let Some(cpus) = &o.pin
        && let Err(e) = omnifuzz_common::realtime::pin_current_thread(cpus)
    {
        tracing::warn!("the controller's thread cannot be pinned ({e}); it runs where the OS puts it");
    }
    let express = |k: String| crate::process::express(&session, k, lockstep);
    let commands = Arc::new(express(crate::process::key(&o.link, TopicKind::Command.name()))?);
    let hello_pub = express(crate::process::key(&o.link, "hello"))?;
    let hosted = Arc::new(Mutex::new(HostedController::new(me, node, lockstep)));
    let sent = Arc::new(Mutex::new(TopicCounts::default()));
    let (cb_hosted, cb_commands, cb_sent) = (Arc::clone(&hosted), Arc::clone(&commands), Arc::clone(&sent));
    let _subscriber = session
        .declare_subscriber(format!("omnifuzz/{}/**", o.link))
        .callback(move |sample| {
            if let Some(p) = fifo {
                fifo_once(p);
            }
            let mut out = Commands::new();
            {
                let mut h = cb_hosted.lock().unwrap_or_else(|p| p.into_inner());
                h.on_sample(&sample.payload().to_bytes(), monotonic_ns(), &mut out);
            }
            // Not under the lock: zenoh hands a put to this session's own subscriber on
            // this thread, and this callback takes the lock.
            let n = send(&cb_commands, me, &out);
            cb_sent.lock().unwrap_or_else(|p| p.into_inner()).command += n;
        })
        .wait()
        .map_err(crate::process::zenoh_error("declare the subscriber"))?;
    tracing::info!(link = %o.link, "controller up on zenoh; waiting for the plant's side");

    let mut buf = Vec::with_capacity(64);
    let (mut next_hello, mut end_at) = (0u64, None::<u64>);
    let mut watch = PeerWatch::new("the plant's side", crate::process::WAITING_NOTE_NS, monotonic_ns());
    let endpoints = (&o.listen, &o.connect);
    loop {
        if stop.requested() {
            break;
        }
        let now = monotonic_ns();
        if end_at.is_some_and(|t| now >= t) {
            break;
        }
        let mut out = Commands::new();
        let (hello, connected, ended, deadline) = {
            let mut h = hosted.lock().unwrap_or_else(|p| p.into_inner());
            h.poll(now, &mut out);
            (h.hello(now), h.connected(now), h.ended(), h.deadline_ns(now))
        };
        let n = send(&commands, me, &out);
        sent.lock().unwrap_or_else(|p| p.into_inner()).command += n;
        if ended && end_at.is_none() {
            end_at = Some(now + LINGER_NS);
        }
        if now >= next_hello {
            next_hello = now + HELLO_PERIOD_NS;
            Envelope { kind: Kind::Hello, sender: me, t_send_ns: now }.write(&mut buf, &hello.body());
            let _ = hello_pub.put(buf.as_slice()).wait();
            if watch.observe(connected, now, &endpoints) == PeerNews::Heard {
                tracing::info!("the plant's side heard");
            }
        }
        // Never less than a millisecond: a deadline already past (a lockstep frame that
        // waits on a live estimator) must not make this thread spin against the callback.
        let until =
            next_hello.min(deadline).min(end_at.unwrap_or(u64::MAX)).min(now + POLL_NS).max(now + 1_000_000);
        std::thread::sleep(std::time::Duration::from_nanos(until.saturating_sub(monotonic_ns())));
    }
    drop(_subscriber);
    let sent = *sent.lock().unwrap_or_else(|p| p.into_inner());
    let report = hosted.lock().unwrap_or_else(|p| p.into_inner()).report(sent, watch.losses());
    Ok(report)
}

#[cfg(test)]
mod tests {
    use omnifuzz_common::scenario::Scenario;
    use omnifuzz_controller::Controller;

    use super::*;

    const PEER: BridgeId = [2; 16];

    fn hosted(lockstep: bool) -> HostedController {
        let s = Scenario::from_toml_str(
            "name = 'x'\nseed = 1\n[robot]\nstart = [6.0, 10.0]\n[target]\nposition = [7.0, 1.0]\n\
             [obstacle.motion]\nkind = 'constant-velocity'\nstart = [4.0, 5.0]\nvelocity = [0.2, 0.0]\n",
            "inline",
        )
        .unwrap();
        HostedController::new(
            [1; 16],
            ControllerNode::new(Controller::from_scenario(&s).unwrap(), 1000.0),
            lockstep,
        )
    }

    fn sample(sender: BridgeId, kind: Kind, body: &[u8]) -> Vec<u8> {
        let mut b = Vec::new();
        Envelope { kind, sender, t_send_ns: 0 }.write(&mut b, body);
        b
    }

    fn hello(present: &[Role]) -> Vec<u8> {
        let h = Hello { present: RoleSet::of(present), ready: true, echo_t_ns: 0, held_ns: 0 };
        sample(PEER, Kind::Hello, &h.body())
    }

    fn frame(sender: BridgeId, cycle: u64, flags: u32) -> Vec<u8> {
        let f = SensorFrame {
            epoch: 1,
            cycle,
            flags: omnifuzz_common::messages::FrameFlags { bits: flags },
            robot: [6.0, 10.0, 0.0, 0.0, 0.0, 0.0],
            target: [7.0, 1.0],
            ..Default::default()
        };
        let mut body = [0u8; SensorFrame::WIRE_SIZE];
        f.encode(&mut body);
        sample(sender, Kind::Message(TopicKind::Sensor), &body)
    }

    fn estimate(cycle: u64) -> Vec<u8> {
        let mut body = [0u8; ObstacleEstimate::WIRE_SIZE];
        ObstacleEstimate { epoch: 1, cycle, ..Default::default() }.encode(&mut body);
        sample(PEER, Kind::Message(TopicKind::Estimate), &body)
    }

    #[test]
    fn only_the_peer_is_believed_and_every_frame_is_answered_once() {
        let mut h = hosted(false);
        let mut out = Commands::new();
        h.on_sample(&hello(&[Role::Plant, Role::Estimator]), 0, &mut out);
        // Another bridge's frame, and garbage: neither reaches the node.
        h.on_sample(&frame([9; 16], 0, 0), 1, &mut out);
        h.on_sample(b"not an envelope", 2, &mut out);
        h.on_sample(&frame(PEER, 0, 0), 3, &mut out);
        h.on_sample(&estimate(0), 4, &mut out);
        h.on_sample(&estimate(0), 5, &mut out);
        assert_eq!(out.iter().map(|c| c.cycle).collect::<Vec<_>>(), [0]);
        let r = h.report(TopicCounts::default(), 0);
        assert_eq!((r.link.foreign_link, r.link.undecodable), (1, 1));
        assert_eq!((r.link.proxied.sensor, r.link.proxied.estimate), (1, 2));
        assert_eq!(r.counts.processed, 1);
    }

    #[test]
    fn a_malformed_frame_is_refused_and_the_end_of_run_ends_it() {
        let mut h = hosted(false);
        let mut out = Commands::new();
        h.on_sample(&hello(&[Role::Plant, Role::Estimator]), 0, &mut out);
        let mut bad = frame(PEER, 0, 0);
        // The first robot coordinate: NaN fails validation.
        let at = crate::link::HEADER + 40;
        bad[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
        h.on_sample(&bad, 1, &mut out);
        assert!(out.is_empty() && !h.ended());
        let end = omnifuzz_common::messages::FrameFlags::END_OF_RUN.bits;
        h.on_sample(&frame(PEER, 1, end), 2, &mut out);
        assert!(h.ended());
    }

    #[test]
    fn without_estimates_the_node_answers_by_itself_at_its_deadline() {
        // Realtime: a frame waits for its first estimate at most ESTIMATE_WAIT_NS, then
        // the node answers with a stop, when the driver polls at the node's deadline.
        let mut h = hosted(false);
        let mut out = Commands::new();
        h.on_sample(&hello(&[Role::Plant, Role::Estimator]), 0, &mut out);
        let now = monotonic_ns();
        h.on_sample(&frame(PEER, 0, 0), now, &mut out);
        assert!(out.is_empty());
        let deadline = h.deadline_ns(now);
        assert_eq!(deadline, now + omnifuzz_controller::node::ESTIMATE_WAIT_NS);
        h.poll(deadline, &mut out);
        assert_eq!(out.len(), 1);
        assert!(
            out[0].flags.contains(omnifuzz_common::messages::CommandFlags::STOPPING),
            "{:?}",
            out[0].flags
        );
    }

    #[test]
    fn in_lockstep_an_estimator_the_peer_no_longer_has_makes_the_node_coast() {
        let mut h = hosted(true);
        let mut out = Commands::new();
        h.on_sample(&hello(&[Role::Plant, Role::Estimator]), 0, &mut out);
        h.on_sample(&frame(PEER, 0, 0), 1, &mut out);
        h.on_sample(&estimate(0), 2, &mut out);
        // A hello without the estimator (a claim not yet seen, a restart) changes nothing
        // until the frame has waited ESTIMATE_WAIT_NS for its estimate.
        h.on_sample(&hello(&[Role::Plant]), 3, &mut out);
        h.on_sample(&frame(PEER, 1, 0), 4, &mut out);
        h.poll(5, &mut out);
        assert_eq!(out.len(), 1, "frame 0 answered from its estimate, frame 1 waits");
        h.on_sample(&hello(&[Role::Plant, Role::Estimator]), 6, &mut out);
        let wait = omnifuzz_controller::node::ESTIMATE_WAIT_NS;
        h.poll(4 + wait, &mut out);
        assert_eq!(out.len(), 1, "a live estimator is waited for in lockstep");
        h.on_sample(&hello(&[Role::Plant]), 5 + wait, &mut out);
        h.poll(4 + 2 * wait, &mut out);
        assert_eq!(out.iter().map(|c| c.cycle).collect::<Vec<_>>(), [0, 1]);
        assert!(
            out[1].flags.contains(omnifuzz_common::messages::CommandFlags::COASTING),
            "{:?}",
            out[1].flags
        );
    }

    #[test]
    fn it_says_the_controller_is_here_and_echoes_the_peers_hello() {
        let mut h = hosted(false);
        let mut out = Commands::new();
        let mut b = Vec::new();
        let peer_hello =
            Hello { present: RoleSet::of(&[Role::Plant]), ready: true, echo_t_ns: 0, held_ns: 0 };
        Envelope { kind: Kind::Hello, sender: PEER, t_send_ns: 500 }.write(&mut b, &peer_hello.body());
        h.on_sample(&b, 1_000, &mut out);
        let mine = h.hello(1_300);
        assert_eq!(mine.present, RoleSet::of(&[Role::Controller]));
        assert!(mine.ready);
        assert_eq!((mine.echo_t_ns, mine.held_ns), (500, 300));
        assert!(h.connected(1_300));
    }
}
