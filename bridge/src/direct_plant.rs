//! A plant that speaks zenoh itself: the other half of the direct controller
//! ([`crate::direct`]), so a loop split across hosts has no bridge on either side. The
//! plant's frames go to the local estimator over iceoryx2 and to the controller over
//! zenoh from the plant's own thread; the controller's commands come from zenoh's
//! callback straight to the plant's thread; a relay thread carries the estimator's
//! estimates (and the hellos) onto the link. That takes the last iceoryx2 hop out of the
//! return path: a command went controller → zenoh → the plant's bridge → iceoryx2 → the
//! plant, and the bridge's publish and the plant's wake-up by another process were about
//! a third of it (`omnifuzz bench --phases link`).
//!
//! The rules are the bridge's: the same envelopes and hellos, only the peer is believed
//! ([`PeerLock`]), what crosses is validated, an estimate is relayed only from the
//! estimator holding its claim here. [`HostedPlant`] is that policy without a transport
//! — samples in, commands out, time as an argument — so a test drives it with
//! envelopes; [`ZenohPlantPorts`] is the plant's [`PlantPorts`] over iceoryx2 and zenoh;
//! [`run`] is the process. The clock, the watchdog and the logs are the plant's own
//! ([`omnifuzz_plant::process::run_with`]).
//!
//! ```
//! use omnifuzz_bridge::direct_plant::HostedPlant;
//! use omnifuzz_bridge::link::{Envelope, Hello, Kind};
//! use omnifuzz_bridge::plan::{RoleSet, TopicKind};
//! use omnifuzz_common::messages::WheelCommand;
//! use omnifuzz_common::mode::Role;
//! use omnifuzz_common::wire::Wire;
//! let mut plant = HostedPlant::new([1; 16]);
//! let sample = |kind, body: &[u8]| {
//!     let mut b = Vec::new();
//!     Envelope { kind, sender: [2; 16], t_send_ns: 0 }.write(&mut b, body);
//!     b
//! };
//! let hello = Hello { present: RoleSet::of(&[Role::Controller]), ready: true, echo_t_ns: 0, held_ns: 0 };
//! assert!(plant.on_sample(&sample(Kind::Hello, &hello.body()), 10).is_none());
//! assert!(plant.ready(20), "the controller is there");
//! let mut body = [0u8; WheelCommand::WIRE_SIZE];
//! WheelCommand { epoch: 1, cycle: 0, ..Default::default() }.encode(&mut body);
//! let (command, _origin) = plant.on_sample(&sample(Kind::Message(TopicKind::Command), &body), 30).unwrap();
//! assert_eq!((command.epoch, command.cycle), (1, 0));
//! ```

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use anyhow::bail;
use hdrhistogram::Histogram;
use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::intake::{AnswerAdmission, Origin};
use omnifuzz_common::ipc::{ClaimWatch, Loop, Outbox, WaitMode, wait};
use omnifuzz_common::latency::{histogram, record};
use omnifuzz_common::messages::{LoopMessage, ObstacleEstimate, SensorFrame, WheelCommand};
use omnifuzz_common::mode::Role;
use omnifuzz_common::process::ProcessOptions;
use omnifuzz_common::signals::Termination;
use omnifuzz_common::wire::Wire;
use omnifuzz_plant::PlantNode;
use omnifuzz_plant::process::{PlantOptions, PlantPorts, PlantRun};
use zenoh::Wait;

use crate::link::{BridgeId, Envelope, HELLO_PERIOD_NS, Hello, Kind, LinkEnd, PeerNews, PeerWatch, Received};
use crate::plan::{RoleSet, TopicKind};
use crate::process::{
    BridgeOptions, BridgeReport, LINGER_NS, PEER_TIMEOUT_NS, Stages, TopicCounts, WAITING_NOTE_NS, express,
    key, percentiles, zenoh_error,
};

/// Commands waiting for the plant's thread: one period's answer, and room for a burst
/// after a stall (a full queue drops the newest, which the plant would count late).
const QUEUE: usize = 64;

/// The plant's side of the link, without a transport: whom to believe, what a sample from
/// the direct controller is, and what to say in a hello.
pub struct HostedPlant {
    end: LinkEnd,
    /// Whether the peer's newest hello says the controller runs there.
    controller_there: bool,
    proxied: TopicCounts,
    invalid: u64,
    transit: Histogram<u64>,
}

impl HostedPlant {
    /// This side, `me` (its zenoh id).
    pub fn new(me: BridgeId) -> HostedPlant {
        HostedPlant {
            end: LinkEnd::new(me, PEER_TIMEOUT_NS),
            controller_there: false,
            proxied: TopicCounts::default(),
            invalid: 0,
            transit: histogram(),
        }
    }

    /// One sample from the link at `now_ns`: the command it carries, and its origin (the
    /// peer's id: a restarted controller is a new one), if it is a valid command from
    /// the peer.
    pub fn on_sample(&mut self, bytes: &[u8], now_ns: u64) -> Option<(WheelCommand, Origin)> {
        match self.end.receive(bytes, now_ns)? {
            Received::Hello(h) => {
                self.controller_there = h.present.contains(Role::Controller);
                None
            }
            // Frames and estimates go the other way: the controller sends neither.
            Received::Message { topic, body, t_send_ns, sender } if topic == TopicKind::Command => {
                let Ok(c) = WheelCommand::decode(body) else {
                    self.end.undecodable += 1;
                    return None;
                };
                if c.validate().is_err() {
                    self.invalid += 1;
                    return None;
                }
                self.proxied.add(topic);
                record(&mut self.transit, now_ns.saturating_sub(t_send_ns));
                Some((c, Origin(u128::from_le_bytes(sender))))
            }
            Received::Message { .. } => None,
        }
    }

    /// Whether the controller is there to answer: its side heard within the timeout,
    /// saying it runs.
    pub fn ready(&self, now_ns: u64) -> bool {
        self.end.connected(now_ns) && self.controller_there
    }

    /// Whether the peer is heard.
    pub fn connected(&self, now_ns: u64) -> bool {
        self.end.connected(now_ns)
    }

    /// The hello this side says: the plant runs here, and the estimator if `estimator_here`
    /// (its claim is held); nothing is left to claim on either side.
    pub fn hello(&self, now_ns: u64, estimator_here: bool) -> Hello {
        let (echo_t_ns, held_ns) = self.end.echo(now_ns);
        let present = if estimator_here {
            RoleSet::of(&[Role::Plant, Role::Estimator])
        } else {
            RoleSet::of(&[Role::Plant])
        };
        Hello { present, ready: true, echo_t_ns, held_ns }
    }
}

/// What zenoh's callback, the relay thread and the plant's thread share.
struct Shared {
    hosted: HostedPlant,
    /// Whether the estimator's claim is held here (the relay looks at each hello).
    estimator_here: bool,
    /// Sent over zenoh: frames (the plant's thread), estimates (the relay).
    sent: TopicCounts,
    /// Estimates here from another publisher than the estimator's claimed one.
    rejected_local: u64,
    /// Invalid estimates (not relayed).
    invalid_local: u64,
    /// Commands the plant's queue had no room for.
    overflowed: u64,
    link_losses: u64,
    /// Estimates: the estimator's publish → the relay took it; taken → handed to zenoh.
    take: Histogram<u64>,
    send: Histogram<u64>,
    /// Commands: zenoh's callback → handed to the plant's thread.
    publish: Histogram<u64>,
    /// Why the relay stopped, if it failed.
    relay_failed: Option<String>,
}

fn lock(shared: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    shared.lock().unwrap_or_else(|p| p.into_inner())
}

/// The plant's ports when its controller speaks zenoh itself: frames to the local
/// estimator (iceoryx2) and over the link, commands from the link.
pub struct ZenohPlantPorts<'a> {
    lp: &'a Loop,
    frames: Outbox<SensorFrame>,
    estimator: ClaimWatch,
    me: BridgeId,
    sensor: zenoh::pubsub::Publisher<'static>,
    shared: Arc<Mutex<Shared>>,
    commands: crossbeam_channel::Receiver<(WheelCommand, Origin)>,
    /// A command taken by the last wait, not yet handed to the node.
    pending: Option<(WheelCommand, Origin)>,
    buf: Vec<u8>,
    done: Arc<AtomicBool>,
    relay: Option<std::thread::JoinHandle<()>>,
    ended: bool,
    _subscriber: zenoh::pubsub::Subscriber<()>,
    // Last: the session outlives its publishers and subscriber.
    _session: zenoh::Session,
}

impl<'a> ZenohPlantPorts<'a> {
    /// Opens the link `o` (its endpoints, `o.link`) beside the plant's iceoryx2 loop `lp`,
    /// whose frames go out on `frames`.
    pub fn open(lp: &'a Loop, frames: Outbox<SensorFrame>, o: &BridgeOptions) -> anyhow::Result<Self> {
        if RoleSet::of(&o.remote) != RoleSet::of(&[Role::Controller]) {
            bail!("a plant on zenoh itself answers a controller on the other host (remote: controller)");
        }
        crate::process::check_endpoints(o)?;
        // zenoh's runtime threads start with the session and inherit this thread's CPUs:
        // they are left to the OS, as a bridge's are (pinned beside the loop they competed
        // for its CPU), and the plant's thread is pinned again after.
        let pinned = omnifuzz_common::realtime::allowed_cpus();
        let all: Vec<usize> = (0..rustix::thread::CpuSet::MAX_CPU).collect();
        let _ = omnifuzz_common::realtime::pin_current_thread(&all);
        let session =
            zenoh::open(crate::process::zenoh_config(o)?).wait().map_err(zenoh_error("open the session"));
        if !pinned.is_empty() {
            let _ = omnifuzz_common::realtime::pin_current_thread(&pinned);
        }
        let session = session?;
        let me: BridgeId = session.zid().to_le_bytes();
        let sensor = express(&session, key(&o.link, TopicKind::Sensor.name()), o.lockstep)?;
        let shared = Arc::new(Mutex::new(Shared {
            hosted: HostedPlant::new(me),
            estimator_here: false,
            sent: TopicCounts::default(),
            rejected_local: 0,
            invalid_local: 0,
            overflowed: 0,
            link_losses: 0,
            take: histogram(),
            send: histogram(),
            publish: histogram(),
            relay_failed: None,
        }));
        let (tx, commands) = crossbeam_channel::bounded(QUEUE);
        let cb_shared = Arc::clone(&shared);
        let subscriber = session
            .declare_subscriber(format!("omnifuzz/{}/**", o.link))
            .callback(move |sample| {
                let now = monotonic_ns();
                let mut s = lock(&cb_shared);
                if let Some(c) = s.hosted.on_sample(&sample.payload().to_bytes(), now) {
                    if tx.try_send(c).is_err() {
                        s.overflowed += 1;
                    }
                    record(&mut s.publish, monotonic_ns().saturating_sub(now));
                }
            })
            .wait()
            .map_err(zenoh_error("declare the subscriber"))?;
        let done = Arc::new(AtomicBool::new(false));
        let relay = {
            let (session, shared, done) = (session.clone(), Arc::clone(&shared), Arc::clone(&done));
            let (namespace, o) = (lp.namespace.clone(), o.clone());
            std::thread::Builder::new().name("estimate-relay".into()).spawn(move || {
                if let Err(e) = relay(&namespace, &o, &session, me, &shared, &done) {
                    tracing::error!("the estimate relay stopped: {e:#}");
                    lock(&shared).relay_failed = Some(format!("{e:#}"));
                }
            })?
        };
        tracing::info!(link = %o.link, "plant on zenoh; waiting for the direct controller");
        Ok(ZenohPlantPorts {
            lp,
            frames,
            estimator: lp.watch(Role::Estimator)?,
            me,
            sensor,
            shared,
            commands,
            pending: None,
            buf: Vec::with_capacity(256),
            done,
            relay: Some(relay),
            ended: false,
            _subscriber: subscriber,
            _session: session,
        })
    }

    /// What the link did, as the plant's bridge would report it (`bridge-near.json`).
    pub fn report(&self) -> BridgeReport {
        let s = lock(&self.shared);
        let h = &s.hosted;
        BridgeReport {
            remote: RoleSet::of(&[Role::Controller]).describe(),
            sent: s.sent,
            proxied: h.proxied,
            rejected_local: s.rejected_local,
            invalid: h.invalid + s.invalid_local,
            undecodable: h.end.undecodable,
            foreign_link: h.end.peer().foreign(),
            peer_changes: h.end.peer().changes(),
            link_losses: s.link_losses,
            round_trip: percentiles(h.end.round_trip()),
            stages: Stages {
                take: percentiles(&s.take),
                send: percentiles(&s.send),
                transit: percentiles(&h.transit),
                publish: percentiles(&s.publish),
            },
        }
    }

    fn relay_failure(&self) -> anyhow::Result<()> {
        match &lock(&self.shared).relay_failed {
            Some(e) => bail!("the estimate relay failed: {e}"),
            None => Ok(()),
        }
    }
}

impl PlantPorts for ZenohPlantPorts<'_> {
    fn peers_ready(&mut self) -> bool {
        // The estimator subscribed here, so it sees frame 0; the controller subscribed
        // over there before it said hello.
        self.estimator.held()
            && self.lp.sensor.subscribers() >= 1
            && lock(&self.shared).hosted.ready(monotonic_ns())
    }

    fn wait_command(&mut self, mode: WaitMode, deadline_ns: u64) -> anyhow::Result<bool> {
        if self.pending.is_some() || !self.commands.is_empty() {
            return Ok(true);
        }
        if mode == WaitMode::Spin {
            while self.commands.is_empty() && monotonic_ns() < deadline_ns {
                std::hint::spin_loop();
            }
            return Ok(!self.commands.is_empty());
        }
        let left = std::time::Duration::from_nanos(deadline_ns.saturating_sub(monotonic_ns()));
        match self.commands.recv_timeout(left) {
            Ok(c) => {
                self.pending = Some(c);
                Ok(true)
            }
            Err(_) => Ok(false),
        }
    }

    fn drain(&mut self, node: &mut PlantNode) -> anyhow::Result<bool> {
        let mut answered = false;
        while let Some((c, origin)) = self.pending.take().or_else(|| self.commands.try_recv().ok()) {
            // Only the peer's commands come through the lock: a new origin is a restarted
            // controller, followed as a new claimant is over iceoryx2.
            if node.controller() != Some(origin) {
                node.follow_controller(origin);
            }
            answered |= node.offer(&c, origin, monotonic_ns()) == AnswerAdmission::Accepted;
        }
        Ok(answered)
    }

    fn publish(&mut self, mut frame: SensorFrame) -> anyhow::Result<()> {
        self.relay_failure()?;
        let now = monotonic_ns();
        frame.stamp(now);
        // The controller's copy first: it is the one a remote answer waits on.
        let mut body = [0u8; SensorFrame::WIRE_SIZE];
        frame.encode(&mut body);
        Envelope { kind: Kind::Message(TopicKind::Sensor), sender: self.me, t_send_ns: monotonic_ns() }
            .write(&mut self.buf, &body);
        // A put fails only when the session is closed: the watchdog then sees the silence.
        if self.sensor.put(self.buf.as_slice()).wait().is_ok() {
            lock(&self.shared).sent.add(TopicKind::Sensor);
        }
        self.frames.send_as_is(frame)?;
        self.ended |= frame.end_of_run();
        Ok(())
    }
}

impl Drop for ZenohPlantPorts<'_> {
    fn drop(&mut self) {
        if self.ended {
            // The end of the run is the last sample: give it time to leave.
            std::thread::sleep(std::time::Duration::from_nanos(LINGER_NS));
        }
        self.done.store(true, Ordering::Release);
        if let Some(r) = self.relay.take() {
            let _ = r.join();
        }
    }
}

/// The relay thread: the estimator's estimates onto the link, and the hellos. Its own
/// iceoryx2 node, as iceoryx2's ports stay on the thread that made them.
fn relay(
    namespace: &str,
    o: &BridgeOptions,
    session: &zenoh::Session,
    me: BridgeId,
    shared: &Mutex<Shared>,
    done: &AtomicBool,
) -> anyhow::Result<()> {
    let lp = Loop::open(namespace, "plant-relay")?;
    let estimates = lp.estimate.inbox()?;
    let watch = lp.watch(Role::Estimator)?;
    let estimate_pub = express(session, key(&o.link, TopicKind::Estimate.name()), o.lockstep)?;
    let hello_pub = express(session, key(&o.link, "hello"), o.lockstep)?;
    let mut believed: Option<Origin> = None;
    let mut buf = Vec::with_capacity(256);
    let mut next_hello = 0u64;
    let mut peer = PeerWatch::new("the direct controller", WAITING_NOTE_NS, monotonic_ns());
    let endpoints = (o.listen.clone(), o.connect.clone());
    while !done.load(Ordering::Acquire) {
        let now = monotonic_ns();
        if now >= next_hello {
            next_hello = now + HELLO_PERIOD_NS;
            let here = watch.held();
            let (hello, connected) = {
                let mut s = lock(shared);
                s.estimator_here = here;
                (s.hosted.hello(now, here), s.hosted.connected(now))
            };
            Envelope { kind: Kind::Hello, sender: me, t_send_ns: now }.write(&mut buf, &hello.body());
            // Not under the lock: zenoh hands a put to this session's own subscriber on
            // this thread, and its callback takes the lock.
            let _ = hello_pub.put(buf.as_slice()).wait();
            let news = peer.observe(connected, now, &endpoints);
            if news == PeerNews::Heard {
                tracing::info!("the direct controller heard");
            }
            lock(shared).link_losses = peer.losses();
        }
        wait(WaitMode::Event, &[&estimates], next_hello.min(now + 50_000_000))?;
        while let Some(d) = estimates.receive()? {
            let taken = monotonic_ns();
            if let Some(owner) = watch.changed_owner(&lp.estimate, believed, d.origin, &d.message) {
                believed = Some(owner);
            }
            if believed != Some(d.origin) {
                lock(shared).rejected_local += 1;
                continue;
            }
            if d.message.validate().is_err() {
                lock(shared).invalid_local += 1;
                continue;
            }
            let mut body = [0u8; ObstacleEstimate::WIRE_SIZE];
            d.message.encode(&mut body);
            let t_send_ns = monotonic_ns();
            Envelope { kind: Kind::Message(TopicKind::Estimate), sender: me, t_send_ns }
                .write(&mut buf, &body);
            if estimate_pub.put(buf.as_slice()).wait().is_ok() {
                let mut s = lock(shared);
                s.sent.add(TopicKind::Estimate);
                record(&mut s.take, taken.saturating_sub(d.message.stamped_ns()));
                record(&mut s.send, t_send_ns.saturating_sub(taken));
            }
        }
    }
    Ok(())
}

/// Runs the plant with its controller on zenoh itself (`o.process` as for any plant, the
/// link in `link`) until the run ends; returns the plant's run and the link's report.
pub fn run(
    s: &omnifuzz_common::scenario::Scenario,
    o: &ProcessOptions,
    p: &PlantOptions,
    link: &BridgeOptions,
    stop: &Termination,
) -> anyhow::Result<(PlantRun, BridgeReport)> {
    let lp = Loop::open(&o.namespace, Role::Plant.name())?;
    let frames = lp.sensor.outbox()?;
    let _claim = lp.claim(Role::Plant)?;
    let mut ports = ZenohPlantPorts::open(&lp, frames, link)?;
    let run = omnifuzz_plant::process::run_with(s, o, p, stop, &mut ports);
    let report = ports.report();
    drop(ports);
    Ok((run?, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    const PEER: BridgeId = [2; 16];

    fn sample(sender: BridgeId, kind: Kind, body: &[u8]) -> Vec<u8> {
        let mut b = Vec::new();
        Envelope { kind, sender, t_send_ns: 0 }.write(&mut b, body);
        b
    }

    fn hello(sender: BridgeId, present: &[Role]) -> Vec<u8> {
        let h = Hello { present: RoleSet::of(present), ready: true, echo_t_ns: 0, held_ns: 0 };
        sample(sender, Kind::Hello, &h.body())
    }

    fn command(sender: BridgeId, cycle: u64) -> Vec<u8> {
        let mut body = [0u8; WheelCommand::WIRE_SIZE];
        WheelCommand { epoch: 1, cycle, ..Default::default() }.encode(&mut body);
        sample(sender, Kind::Message(TopicKind::Command), &body)
    }

    #[test]
    fn only_the_peers_valid_commands_come_through_with_the_peer_as_their_origin() {
        let mut p = HostedPlant::new([1; 16]);
        assert!(p.on_sample(&command(PEER, 0), 0).is_none(), "a command does not make a peer");
        assert!(!p.ready(0));
        p.on_sample(&hello(PEER, &[Role::Controller]), 1);
        assert!(p.ready(2));
        let (c, origin) = p.on_sample(&command(PEER, 0), 3).unwrap();
        assert_eq!((c.cycle, origin), (0, Origin(u128::from_le_bytes(PEER))));
        // Another controller's, garbage, a frame (the wrong way) and a NaN: none.
        assert!(p.on_sample(&command([9; 16], 1), 4).is_none());
        assert!(p.on_sample(b"not an envelope", 5).is_none());
        let frame = sample(PEER, Kind::Message(TopicKind::Sensor), &[0u8; SensorFrame::WIRE_SIZE]);
        assert!(p.on_sample(&frame, 6).is_none());
        // The first torque: NaN fails validation.
        let mut nan = command(PEER, 2);
        let at = crate::link::HEADER + 56;
        nan[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
        assert!(p.on_sample(&nan, 7).is_none());
        // Foreign: the command before the hello, and the other controller's.
        assert_eq!((p.end.peer().foreign(), p.end.undecodable, p.invalid, p.proxied.command), (2, 1, 1, 1));
    }

    #[test]
    fn a_restarted_controller_is_followed_once_the_old_one_is_silent() {
        let mut p = HostedPlant::new([1; 16]);
        p.on_sample(&hello(PEER, &[Role::Controller]), 0);
        let fresh = [3; 16];
        p.on_sample(&hello(fresh, &[Role::Controller]), 10);
        assert!(p.on_sample(&command(fresh, 0), 20).is_none(), "the old peer still holds the lock");
        p.on_sample(&hello(fresh, &[Role::Controller]), PEER_TIMEOUT_NS + 1);
        let (_, origin) = p.on_sample(&command(fresh, 1), PEER_TIMEOUT_NS + 2).unwrap();
        assert_eq!(origin, Origin(u128::from_le_bytes(fresh)));
        assert!(!p.ready(3 * PEER_TIMEOUT_NS), "silent: the controller is not there");
    }

    #[test]
    fn it_says_the_plant_is_here_with_the_estimator_when_its_claim_is_held() {
        let mut p = HostedPlant::new([1; 16]);
        let mut b = Vec::new();
        let h = Hello { present: RoleSet::of(&[Role::Controller]), ready: true, echo_t_ns: 0, held_ns: 0 };
        Envelope { kind: Kind::Hello, sender: PEER, t_send_ns: 500 }.write(&mut b, &h.body());
        p.on_sample(&b, 1_000);
        let mine = p.hello(1_300, true);
        assert_eq!(mine.present, RoleSet::of(&[Role::Plant, Role::Estimator]));
        assert_eq!((mine.echo_t_ns, mine.held_ns), (500, 300));
        assert_eq!(p.hello(1_300, false).present, RoleSet::of(&[Role::Plant]));
        // A controller side that does not say it runs the controller is not waited on.
        let mut q = HostedPlant::new([1; 16]);
        q.on_sample(&hello(PEER, &[]), 0);
        assert!(q.connected(1) && !q.ready(1));
    }
}
