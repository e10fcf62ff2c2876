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
//! let sample = |kind, t_send_ns, body: &[u8]| {
//!     let mut b = Vec::new();
//!     Envelope { kind, sender: [2; 16], t_send_ns }.write(&mut b, body);
//!     b
//! };
//! // Our first hello goes out at t = 100; the controller's side answers.
//! let _mine = plant.hello(100, true);
//! let theirs = Hello { present: RoleSet::of(&[Role::Controller]), ready: true, echo_t_ns: 0, held_ns: 0 };
//! plant.on_sample(&sample(Kind::Hello, 0, &theirs.body()), 110);
//! assert!(!plant.ready(120), "it has not heard us yet: our frames would be foreign to it");
//! let theirs = Hello { echo_t_ns: 100, ..theirs };
//! plant.on_sample(&sample(Kind::Hello, 0, &theirs.body()), 210);
//! assert!(plant.ready(220), "it echoes our hello: it believes us");
//! let mut body = [0u8; WheelCommand::WIRE_SIZE];
//! WheelCommand { epoch: 1, cycle: 0, ..Default::default() }.encode(&mut body);
//! let (command, _origin) = plant.on_sample(&sample(Kind::Message(TopicKind::Command), 0, &body), 230).unwrap();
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
use omnifuzz_common::messages::{LoopMessage, SensorFrame, WheelCommand};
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
    BridgeOptions, BridgeReport, LINGER_NS, OutStages, PEER_TIMEOUT_NS, Sent, Stages, WAITING_NOTE_NS,
    express, key, percentiles, zenoh_error,
};

/// Commands waiting for the plant's thread: one period's answer, and room for a burst
/// after a stall (a full queue drops the newest, which the plant would count late).
const QUEUE: usize = 64;

/// The plant's side of the link, without a transport: whom to believe, what a sample from
/// the direct controller is, and when the controller is there to answer.
pub struct HostedPlant {
    end: LinkEnd,
    /// When this side said its first hello (its own clock), if it has.
    first_hello_ns: Option<u64>,
    /// Whether the peer's newest hello says the controller runs there.
    controller_there: bool,
    /// Whether the peer's newest hello echoes one of ours: it has taken this side as its
    /// peer, so it believes our frames.
    echoes_us: bool,
    invalid: u64,
    transit: Histogram<u64>,
}

impl HostedPlant {
    /// This side, `me` (its zenoh id).
    pub fn new(me: BridgeId) -> HostedPlant {
        HostedPlant {
            end: LinkEnd::new(me, PEER_TIMEOUT_NS),
            first_hello_ns: None,
            controller_there: false,
            echoes_us: false,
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
                // Our clock's times: an echo of a hello from before our first (a plant this
                // one replaced) is not us.
                self.echoes_us = self.first_hello_ns.is_some_and(|first| h.echo_t_ns >= first);
                None
            }
            // Frames and estimates go the other way: the controller sends neither.
            Received::Message { topic: TopicKind::Command, body, t_send_ns, sender } => {
                let c: WheelCommand =
                    crate::link::decode_valid(body, &mut self.end.undecodable, &mut self.invalid)?;
                record(&mut self.transit, now_ns.saturating_sub(t_send_ns));
                Some((c, Origin(u128::from_le_bytes(sender))))
            }
            Received::Message { .. } => None,
        }
    }

    /// Whether the controller is there to answer: its side heard within the timeout,
    /// saying the controller runs there, and echoing one of our hellos — so the first frame
    /// is not dropped as a stranger's (its lock takes a peer by its hello; it may still
    /// hold a plant this one replaced).
    pub fn ready(&self, now_ns: u64) -> bool {
        self.end.connected(now_ns) && self.controller_there && self.echoes_us
    }

    /// Whether the peer is heard.
    pub fn connected(&self, now_ns: u64) -> bool {
        self.end.connected(now_ns)
    }

    /// The hello this side says at `now_ns` (the time its envelope carries): the plant
    /// runs here, and the estimator if `estimator_here` (its claim is held); nothing is
    /// left to claim on either side.
    pub fn hello(&mut self, now_ns: u64, estimator_here: bool) -> Hello {
        self.first_hello_ns.get_or_insert(now_ns);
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
    /// Commands handed to the plant's thread.
    delivered: u64,
    /// Commands the plant's queue had no room for.
    overflowed: u64,
    /// Commands: zenoh's callback → handed to the plant's thread.
    publish: Histogram<u64>,
}

fn lock(shared: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    shared.lock().unwrap_or_else(|p| p.into_inner())
}

/// What the relay thread did: the estimates' side of a bridge's report.
struct Relayed {
    report: BridgeReport,
    stages: OutStages,
}

/// The relay thread, stopped and joined however the ports end (on an error of `open`
/// after it started too), so it never outlives them or leaves its iceoryx2 node behind.
struct RelayThread {
    done: Arc<AtomicBool>,
    /// Its ports are open: the plant may start.
    ready: Arc<AtomicBool>,
    /// It stopped on an error (the error is what `join` returns).
    failed: Arc<AtomicBool>,
    handle: Option<std::thread::JoinHandle<anyhow::Result<Relayed>>>,
}

impl RelayThread {
    fn stop(&mut self) -> Option<anyhow::Result<Relayed>> {
        self.done.store(true, Ordering::Release);
        let h = self.handle.take()?;
        Some(h.join().unwrap_or_else(|_| Err(anyhow::anyhow!("the estimate relay panicked"))))
    }
}

impl Drop for RelayThread {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}

/// The plant's ports when its controller speaks zenoh itself: frames to the local
/// estimator (iceoryx2) and over the link, commands from the link.
pub struct ZenohPlantPorts<'a> {
    lp: &'a Loop,
    frames: Outbox<SensorFrame>,
    estimator: ClaimWatch,
    me: BridgeId,
    sensor: zenoh::pubsub::Publisher<'static>,
    sent_frames: u64,
    shared: Arc<Mutex<Shared>>,
    commands: crossbeam_channel::Receiver<(WheelCommand, Origin)>,
    /// A command taken by the last wait, not yet handed to the node.
    pending: Option<(WheelCommand, Origin)>,
    buf: Vec<u8>,
    ended: bool,
    relay: RelayThread,
    _subscriber: zenoh::pubsub::Subscriber<()>,
    // Last: the session outlives its publishers and subscriber.
    _session: crate::process::LinkSession,
}

impl<'a> ZenohPlantPorts<'a> {
    /// Opens the link `o` (its endpoints, `o.link`) beside the plant's iceoryx2 loop `lp`,
    /// whose frames go out on `frames`. zenoh's threads and the relay thread run on
    /// `free_cpus` (the CPUs the process had before the plant's thread was pinned; empty:
    /// the thread's own).
    pub fn open(
        lp: &'a Loop,
        frames: Outbox<SensorFrame>,
        o: &BridgeOptions,
        free_cpus: &[usize],
    ) -> anyhow::Result<Self> {
        if RoleSet::of(&o.remote) != RoleSet::of(&[Role::Controller]) {
            bail!("a plant on zenoh itself answers a controller on the other host (remote: controller)");
        }
        let estimator = lp.watch(Role::Estimator)?;
        // zenoh's runtime threads start with the session and inherit this thread's CPUs,
        // as the relay does: they get the process's own, as a bridge's threads do (pinned
        // beside the loop they competed for its CPU, and a relay beside a spinning or
        // SCHED_FIFO plant would starve), and the plant's thread is pinned again after.
        let pinned = omnifuzz_common::realtime::allowed_cpus();
        let unpin = !free_cpus.is_empty() && free_cpus != pinned.as_slice();
        if unpin {
            let _ = omnifuzz_common::realtime::pin_current_thread(free_cpus);
        }
        let opened = Self::open_unpinned(lp, o);
        if unpin {
            let _ = omnifuzz_common::realtime::pin_current_thread(&pinned);
        }
        let (session, me, sensor, shared, commands, subscriber, relay) = opened?;
        tracing::info!(link = %o.link, "plant on zenoh; waiting for the direct controller");
        Ok(ZenohPlantPorts {
            lp,
            frames,
            estimator,
            me,
            sensor,
            sent_frames: 0,
            shared,
            commands,
            pending: None,
            buf: Vec::with_capacity(256),
            ended: false,
            relay,
            _subscriber: subscriber,
            _session: session,
        })
    }

    #[allow(clippy::type_complexity)]
    fn open_unpinned(
        lp: &Loop,
        o: &BridgeOptions,
    ) -> anyhow::Result<(
        crate::process::LinkSession,
        BridgeId,
        zenoh::pubsub::Publisher<'static>,
        Arc<Mutex<Shared>>,
        crossbeam_channel::Receiver<(WheelCommand, Origin)>,
        zenoh::pubsub::Subscriber<()>,
        RelayThread,
    )> {
        let session = crate::process::LinkSession::open(o)?;
        let me: BridgeId = session.zid().to_le_bytes();
        let sensor = express(&session, key(&o.link, TopicKind::Sensor.name()), o.lockstep)?;
        let shared = Arc::new(Mutex::new(Shared {
            hosted: HostedPlant::new(me),
            delivered: 0,
            overflowed: 0,
            publish: histogram(),
        }));
        let (tx, commands) = crossbeam_channel::bounded(QUEUE);
        let cb_shared = Arc::clone(&shared);
        // Remote samples only: this session's own puts (the plant's frames, on the plant's
        // thread) do not come back through this callback and its lock.
        let subscriber = session
            .declare_subscriber(format!("omnifuzz/{}/**", o.link))
            .allowed_origin(zenoh::sample::Locality::Remote)
            .callback(move |sample| {
                let now = monotonic_ns();
                let mut s = lock(&cb_shared);
                if let Some(c) = s.hosted.on_sample(&sample.payload().to_bytes(), now) {
                    if tx.try_send(c).is_ok() {
                        s.delivered += 1;
                        record(&mut s.publish, monotonic_ns().saturating_sub(now));
                    } else {
                        s.overflowed += 1;
                    }
                }
            })
            .wait()
            .map_err(zenoh_error("declare the subscriber"))?;
        let mut relay = RelayThread {
            done: Arc::new(AtomicBool::new(false)),
            ready: Arc::new(AtomicBool::new(false)),
            failed: Arc::new(AtomicBool::new(false)),
            handle: None,
        };
        let (r_session, r_shared, r_o) = (session.clone(), Arc::clone(&shared), o.clone());
        let (done, ready, failed) =
            (Arc::clone(&relay.done), Arc::clone(&relay.ready), Arc::clone(&relay.failed));
        let namespace = lp.namespace.clone();
        relay.handle = Some(std::thread::Builder::new().name("estimate-relay".into()).spawn(move || {
            let r = self::relay(&namespace, &r_o, &r_session, me, &r_shared, &done, &ready);
            if let Err(e) = &r {
                tracing::error!("the estimate relay stopped: {e:#}");
                failed.store(true, Ordering::Release);
            }
            r
        })?);
        Ok((session, me, sensor, shared, commands, subscriber, relay))
    }

    /// Stops the relay and gives what the link did, as the plant's bridge would report it
    /// (`bridge-near.json`); the relay's error, if it failed.
    pub fn finish(mut self) -> anyhow::Result<BridgeReport> {
        let relayed =
            self.relay.stop().unwrap_or_else(|| Err(anyhow::anyhow!("the estimate relay is gone")))?;
        let s = lock(&self.shared);
        let h = &s.hosted;
        let mut r = relayed.report;
        r.remote = RoleSet::of(&[Role::Controller]).describe();
        r.sent.sensor = self.sent_frames;
        r.proxied.command = s.delivered;
        r.queue_full = s.overflowed;
        r.invalid += h.invalid;
        r.undecodable = h.end.undecodable;
        r.foreign_link = h.end.peer().foreign();
        r.peer_changes = h.end.peer().changes();
        r.round_trip = percentiles(h.end.round_trip());
        r.stages = Stages {
            take: percentiles(&relayed.stages.take),
            send: percentiles(&relayed.stages.send),
            transit: percentiles(&h.transit),
            publish: percentiles(&s.publish),
        };
        Ok(r)
    }

    fn relay_failure(&mut self) -> anyhow::Result<()> {
        if !self.relay.failed.load(Ordering::Acquire) {
            return Ok(());
        }
        match self.relay.stop() {
            Some(Err(e)) => Err(e.context("the estimate relay failed")),
            _ => bail!("the estimate relay failed"),
        }
    }
}

impl PlantPorts for ZenohPlantPorts<'_> {
    fn peers_ready(&mut self) -> anyhow::Result<bool> {
        self.relay_failure()?;
        // The relay and the estimator subscribed here, so neither misses frame 0 or its
        // estimate; the controller subscribed over there before it said hello.
        Ok(self.relay.ready.load(Ordering::Acquire)
            && self.estimator.held()
            && self.lp.sensor.subscribers() >= 1
            && lock(&self.shared).hosted.ready(monotonic_ns()))
    }

    fn wait_command(&mut self, mode: WaitMode, deadline_ns: u64) -> anyhow::Result<bool> {
        self.relay_failure()?;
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
        frame.stamp(monotonic_ns());
        // The controller's copy first: the estimator, woken by its copy, may preempt this
        // thread, and its estimate must not reach the link before its frame (a controller
        // that meets a new run's frame starts afresh and drops what came before it: a
        // lockstep run's frame 0 would then wait for ever).
        let mut body = [0u8; SensorFrame::WIRE_SIZE];
        frame.encode(&mut body);
        Envelope { kind: Kind::Message(TopicKind::Sensor), sender: self.me, t_send_ns: monotonic_ns() }
            .write(&mut self.buf, &body);
        // A put fails only when the session is closed: the watchdog then sees the silence.
        if self.sensor.put(self.buf.as_slice()).wait().is_ok() {
            self.sent_frames += 1;
        }
        self.frames.send_as_is(frame)?;
        self.ended |= frame.end_of_run();
        // After the sends: a failed relay must not keep the end of the run from going.
        self.relay_failure()
    }
}

impl Drop for ZenohPlantPorts<'_> {
    fn drop(&mut self) {
        if self.ended {
            // The end of the run is the last sample: give it time to leave.
            std::thread::sleep(std::time::Duration::from_nanos(LINGER_NS));
        }
    }
}

/// The relay thread: the estimator's estimates onto the link (believed only from the
/// estimator holding its claim, validated: the bridge's own out path), and the hellos.
/// Its own iceoryx2 node, as iceoryx2's ports stay on the thread that made them.
fn relay(
    namespace: &str,
    o: &BridgeOptions,
    session: &zenoh::Session,
    me: BridgeId,
    shared: &Mutex<Shared>,
    done: &AtomicBool,
    ready: &AtomicBool,
) -> anyhow::Result<Relayed> {
    let lp: Loop = Loop::open_as(namespace, "plant-relay", o.trust)?;
    let watch = lp.watch(Role::Estimator)?;
    let publisher = express(session, key(&o.link, TopicKind::Estimate.name()), o.lockstep)?;
    let mut estimates = Sent::open(&lp.estimate, lp.watch(Role::Estimator)?, publisher)?;
    let hello_pub = express(session, key(&o.link, "hello"), o.lockstep)?;
    ready.store(true, Ordering::Release);
    let mut out = Relayed { report: BridgeReport::default(), stages: OutStages::new() };
    let mut buf = Vec::with_capacity(256);
    let mut next_hello = 0u64;
    let mut peer = PeerWatch::new("the direct controller", WAITING_NOTE_NS, monotonic_ns());
    let endpoints = (o.listen.clone(), o.connect.clone());
    while !done.load(Ordering::Acquire) {
        let now = monotonic_ns();
        if now >= next_hello {
            next_hello = now + HELLO_PERIOD_NS;
            let (hello, connected) = {
                let mut s = lock(shared);
                (s.hosted.hello(now, watch.held()), s.hosted.connected(now))
            };
            Envelope { kind: Kind::Hello, sender: me, t_send_ns: now }.write(&mut buf, &hello.body());
            let _ = hello_pub.put(buf.as_slice()).wait();
            if peer.observe(connected, now, &endpoints) == PeerNews::Heard {
                tracing::info!("the direct controller heard");
            }
        }
        wait(WaitMode::Event, &[&estimates.inbox], next_hello.min(now + 50_000_000))?;
        estimates.pump(&lp.estimate, me, &mut buf, &mut out.report, &mut out.stages, TopicKind::Estimate)?;
    }
    out.report.link_losses = peer.losses();
    Ok(out)
}

/// Runs the plant with its controller on zenoh itself (`o` as for any plant, the link in
/// `link`, zenoh's threads on `free_cpus`) until the run ends; returns the plant's run and
/// the link's report.
pub fn run(
    s: &omnifuzz_common::scenario::Scenario,
    o: &ProcessOptions,
    p: &PlantOptions,
    link: &BridgeOptions,
    free_cpus: &[usize],
    stop: &Termination,
) -> anyhow::Result<(PlantRun, BridgeReport)> {
    let lp: Loop = Loop::open_as(&o.namespace, Role::Plant.name(), o.trust)?;
    let frames = lp.sensor.outbox()?;
    let _claim = lp.claim(Role::Plant)?;
    let mut ports = ZenohPlantPorts::open(&lp, frames, link, free_cpus)?;
    let run = omnifuzz_plant::process::run_with(s, o, p, stop, &mut ports);
    let report = ports.finish();
    // The plant's own error first: it is why the relay was stopped early, if it was.
    let run = run?;
    Ok((run, report?))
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
        echoing(sender, present, 0)
    }

    /// A hello that echoes ours of `echo_t_ns`.
    fn echoing(sender: BridgeId, present: &[Role], echo_t_ns: u64) -> Vec<u8> {
        let h = Hello { present: RoleSet::of(present), ready: true, echo_t_ns, held_ns: 0 };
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
        p.hello(1, true);
        p.on_sample(&echoing(PEER, &[Role::Controller], 1), 2);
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
        assert_eq!((p.end.peer().foreign(), p.end.undecodable, p.invalid), (2, 1, 1));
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
    fn the_clock_waits_until_the_controller_echoes_this_plants_hello() {
        let mut p = HostedPlant::new([1; 16]);
        // A controller still locked on a plant this one replaced echoes that one's hello,
        // from before this plant's first: its frames would be dropped as a stranger's.
        p.hello(1_000, true);
        p.on_sample(&echoing(PEER, &[Role::Controller], 400), 1_100);
        assert!(!p.ready(1_100));
        p.on_sample(&echoing(PEER, &[Role::Controller], 0), 1_200);
        assert!(!p.ready(1_200), "no echo yet");
        p.hello(1_300, true);
        p.on_sample(&echoing(PEER, &[Role::Controller], 1_000), 1_400);
        assert!(p.ready(1_400), "our first hello, echoed");
        p.on_sample(&echoing(PEER, &[], 1_300), 1_500);
        assert!(!p.ready(1_500), "the controller is gone from over there");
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
