//! The bridge process: the [`Plan`] carried out over iceoryx2 on this host and zenoh
//! between hosts.
//!
//! Two paths, each as short as it can be:
//! - **out** (this thread): wait on the sent topics' iceoryx2 events, take each message
//!   from the publisher that holds its role's claim here (any other is counted and
//!   dropped, as a receiver would), validate it, and `put` its wire form over zenoh —
//!   express (unbatched), dropped rather than queued when the link is congested (the loop
//!   wants the newest state, not a backlog);
//! - **in** (zenoh's callback, on its own thread): check the envelope, believe only the
//!   peer bridge ([`PeerLock`]), decode and validate, and publish the message here under
//!   the claim of its producer role, with its original timestamps. That is why the proxies
//!   use iceoryx2's thread-safe ports: they are made here and used from zenoh's thread.
//!
//! The proxied roles are claimed only once the peer's hello says their real processes run
//! over there, so a plant does not start its clock against a controller that is not there
//! yet — and, on the plant's side, once the other bridge has claimed its own proxies, so
//! the first frames relayed over there are believed. A claim, once taken, is held: a partition then looks to the plant like a silent
//! controller (misses, hold, safe stop) and the loop recovers when the link returns.
//! The bridge exits 0 after the run's end-of-run frame has crossed, `128 + signal` on a
//! stop request.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use anyhow::{Context, bail};
use hdrhistogram::Histogram;
use iceoryx2::prelude::ZeroCopySend;
use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::intake::Origin;
use omnifuzz_common::ipc::{
    ClaimWatch, Inbox, Loop, Outbox, RoleClaim, ThreadsafeService, WaitMode, Wakeable, wait,
};
use omnifuzz_common::latency::{histogram, record};
use omnifuzz_common::link_security::{LinkSecurity, TlsIdentity};
use omnifuzz_common::messages::{LoopMessage, ObstacleEstimate, SensorFrame, WheelCommand};
use omnifuzz_common::roster::Trust;
use omnifuzz_common::signals::Termination;
use omnifuzz_common::wire::Wire;
use serde::{Deserialize, Serialize};
use zenoh::Wait;

use crate::link::{BridgeId, Envelope, HELLO_PERIOD_NS, Hello, Kind, LinkEnd, PeerNews, PeerWatch, Received};
use crate::plan::{Plan, RoleSet, TopicKind};

/// A peer bridge not heard from for this long is released (another may take over).
pub(crate) const PEER_TIMEOUT_NS: u64 = 1_000_000_000;

/// How often a bridge without a peer says it is still waiting.
pub(crate) const WAITING_NOTE_NS: u64 = 10_000_000_000;

/// How long the bridge stays after the end of the run crossed, so the last samples leave.
pub(crate) const LINGER_NS: u64 = 300_000_000;

/// What one bridge is told.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeOptions {
    /// This host's loop namespace (iceoryx2 service prefix).
    pub namespace: String,
    /// The zenoh key prefix both bridges of the pair use (`omnifuzz/<link>/…`).
    pub link: String,
    /// The roles that run on the other host.
    pub remote: Vec<omnifuzz_common::mode::Role>,
    /// zenoh endpoints to listen on (e.g. `tcp/10.0.0.1:7447`).
    pub listen: Vec<String>,
    /// zenoh endpoints to connect to.
    pub connect: Vec<String>,
    /// CPUs for the bridge's own thread (the one that waits on iceoryx2), set after
    /// zenoh's runtime threads have started, so those stay unpinned.
    #[serde(default)]
    pub pin: Option<Vec<usize>>,
    /// The loop runs in lockstep: every sample is awaited, so a congested link blocks a
    /// put instead of dropping it ([`express`]).
    #[serde(default)]
    pub lockstep: bool,
    /// How the link authenticates its peer.
    pub security: LinkSecurity,
    /// Whom to believe on iceoryx2: the launcher's roster, which names this bridge for the
    /// other host's roles (a launched run), or each role's first claimant (by hand).
    #[serde(default)]
    pub trust: Trust,
}

/// Per topic: messages carried.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TopicCounts {
    /// Frames.
    pub sensor: u64,
    /// Estimates.
    pub estimate: u64,
    /// Commands.
    pub command: u64,
}

impl TopicCounts {
    pub(crate) fn add(&mut self, t: TopicKind) {
        match t {
            TopicKind::Sensor => self.sensor += 1,
            TopicKind::Estimate => self.estimate += 1,
            TopicKind::Command => self.command += 1,
        }
    }
}

/// Percentiles of a latency, µs: the link's round trip (from the hellos, each side on
/// its own clock), or one stage of a message's way through the bridges.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RoundTrip {
    /// Samples.
    pub count: u64,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Largest.
    pub max_us: f64,
}

/// What a bridge did, written as JSON when it exits.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BridgeReport {
    /// The roles on the other host.
    pub remote: String,
    /// Read here and sent over zenoh.
    pub sent: TopicCounts,
    /// Received over zenoh and published here.
    pub proxied: TopicCounts,
    /// Messages here from another publisher than the role's claimed one (not sent).
    pub rejected_local: u64,
    /// Messages that failed validation, either way (not carried).
    pub invalid: u64,
    /// Samples on the link's keys that were not envelopes (or not of this version).
    pub undecodable: u64,
    /// Samples from another bridge than the peer.
    pub foreign_link: u64,
    /// Commands the plant's queue had no room for (a plant on zenoh itself only).
    #[serde(default)]
    pub queue_full: u64,
    /// How many times a peer bridge was taken (1 without a bridge restart).
    pub peer_changes: u64,
    /// Stretches with no word from the peer for a second or more.
    pub link_losses: u64,
    /// The link's round trip.
    pub round_trip: RoundTrip,
    /// Where a message's time goes in the bridges, stage by stage.
    pub stages: Stages,
}

/// A carried message's way, in the stages a bridge can time: what lets the bridged hop
/// (producer's publish → consumer's take) be taken apart. The consumer's own wake-up, the
/// last stage, is the hop minus these. `transit` compares the two bridges' clocks: a
/// true one-way time on one machine (network namespaces share CLOCK_MONOTONIC), not
/// across hosts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Stages {
    /// Out: the producer's publish here → this bridge took the message: the producer's
    /// send and notification, and the bridge's wake-up (which, on a CPU they share, waits
    /// until the producer sleeps again).
    pub take: RoundTrip,
    /// Out: taken → about to be handed to zenoh (claim check, validation, encoding).
    pub send: RoundTrip,
    /// In: the peer about to `put` → zenoh's callback here (the `put` itself included).
    pub transit: RoundTrip,
    /// In: the callback → published here (the wait for the lock the bridge's own thread
    /// may hold, envelope and peer checks, decoding, validation, the iceoryx2 send and
    /// its notification).
    pub publish: RoundTrip,
}

pub(crate) fn percentiles(h: &Histogram<u64>) -> RoundTrip {
    if h.is_empty() {
        return RoundTrip::default();
    }
    RoundTrip {
        count: h.len(),
        p50_us: h.value_at_quantile(0.5) as f64 / 1e3,
        p99_us: h.value_at_quantile(0.99) as f64 / 1e3,
        max_us: h.max() as f64 / 1e3,
    }
}

/// The out path's stage histograms (this thread's), ns.
pub(crate) struct OutStages {
    pub(crate) take: Histogram<u64>,
    pub(crate) send: Histogram<u64>,
}

impl OutStages {
    pub(crate) fn new() -> OutStages {
        OutStages { take: histogram(), send: histogram() }
    }
}

/// What zenoh's callback and this thread share.
struct Shared {
    end: LinkEnd,
    /// What the peer says runs over there.
    present_there: RoleSet,
    /// Whether the peer has claimed its proxies.
    peer_ready: bool,
    proxy: Proxy,
    proxied: TopicCounts,
    invalid: u64,
    /// The in path's stage histograms, ns.
    transit: Histogram<u64>,
    publish: Histogram<u64>,
}

/// The proxied topics' publishers and the claims of their roles.
struct Proxy {
    lp: Loop<ThreadsafeService>,
    sensor: Option<Outbox<SensorFrame, ThreadsafeService>>,
    estimate: Option<Outbox<ObstacleEstimate, ThreadsafeService>>,
    command: Option<Outbox<WheelCommand, ThreadsafeService>>,
    claims: Vec<RoleClaim<ThreadsafeService>>,
}

/// One sent topic: where it is read, whose claim to believe, and where it goes.
pub(crate) struct Sent<T: LoopMessage + ZeroCopySend> {
    pub(crate) inbox: Inbox<T>,
    watch: ClaimWatch,
    believed: Option<Origin>,
    publisher: zenoh::pubsub::Publisher<'static>,
}

/// How long dropping a [`LinkSession`] waits for zenoh to close it.
const CLOSE_WITHIN: std::time::Duration = std::time::Duration::from_secs(1);

/// A link's zenoh session, closed within [`CLOSE_WITHIN`] when dropped. zenoh's close waits
/// for a connection attempt in progress: an end whose peer has just gone is reconnecting
/// (over QUIC, to a port nobody answers), and its close would wait out the handshake's
/// timeout, long after the run — and past the launcher's patience, which kills it before
/// it writes its report. The end's work is done by then; what is left of the close is
/// left to the process's exit.
pub(crate) struct LinkSession(zenoh::Session);

impl LinkSession {
    /// Opens the session of `o` (its endpoints checked, its security applied).
    pub(crate) fn open(o: &BridgeOptions) -> anyhow::Result<LinkSession> {
        check_endpoints(o)?;
        LinkSession::from_config(zenoh_config(o)?)
    }

    /// Opens a session of `config` as it is.
    pub(crate) fn from_config(config: zenoh::Config) -> anyhow::Result<LinkSession> {
        Ok(LinkSession(zenoh::open(config).wait().map_err(zenoh_error("open the session"))?))
    }
}

impl std::ops::Deref for LinkSession {
    type Target = zenoh::Session;

    fn deref(&self) -> &zenoh::Session {
        &self.0
    }
}

impl Drop for LinkSession {
    fn drop(&mut self) {
        let (session, (done, closed)) = (self.0.clone(), std::sync::mpsc::channel());
        std::thread::spawn(move || {
            let _ = session.close().wait();
            let _ = done.send(());
        });
        if closed.recv_timeout(CLOSE_WITHIN).is_err() {
            tracing::info!(
                "zenoh is still closing the session after {CLOSE_WITHIN:?} (a connection attempt in progress): left to the process's exit"
            );
        }
    }
}

pub(crate) fn zenoh_error(what: &str) -> impl FnOnce(zenoh::Error) -> anyhow::Error + '_ {
    move |e| anyhow::anyhow!("zenoh: {what}: {e}")
}

/// The zenoh configuration of a bridge: a peer on the given endpoints, no multicast
/// scouting (the pair finds each other by address, and nothing else joins by accident),
/// and the link's security ([`secure`]).
pub(crate) fn zenoh_config(o: &BridgeOptions) -> anyhow::Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    let list =
        |v: &[String]| format!("[{}]", v.iter().map(|e| format!("{e:?}")).collect::<Vec<_>>().join(","));
    set(&mut c, "mode", "\"peer\"")?;
    set(&mut c, "scouting/multicast/enabled", "false")?;
    // Nor does either end learn of, and connect to, a third peer through the other.
    set(&mut c, "scouting/gossip/enabled", "false")?;
    set(&mut c, "listen/endpoints", &list(&o.listen))?;
    set(&mut c, "connect/endpoints", &list(&o.connect))?;
    secure(&mut c, &o.security, &o.link)?;
    Ok(c)
}

fn set(c: &mut zenoh::Config, k: &str, v: &str) -> anyhow::Result<()> {
    c.insert_json5(k, v).map_err(|e| anyhow::anyhow!("zenoh configuration {k} = {v}: {e}"))
}

/// What zenoh lets through between the two ends of `link`: every kind of message, either
/// way, on the link's keys and no other.
const LINK_MESSAGES: &str = r#"["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
    "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]"#;

/// The link's security in zenoh's terms. Mutual TLS: both ends present a certificate of
/// the authority (`enable_mtls`), so a peer without one, or with one of another authority,
/// fails the handshake; and access control denies by default and allows the link's keys
/// only to the transport whose peer certificate's common name is the expected peer's — so
/// another holder of the same authority gets a connection that carries nothing. The
/// server's name is not checked against the address it is reached at: the peer's name in
/// its certificate is what is checked, at both ends, and the authority is the rig's own.
/// Plain TCP: nothing (the caller has warned).
pub(crate) fn secure(c: &mut zenoh::Config, security: &LinkSecurity, link: &str) -> anyhow::Result<()> {
    let LinkSecurity::Tls(t) = security else { return Ok(()) };
    check_identity(t)?;
    let path = |p: &std::path::Path| format!("{:?}", p.display().to_string());
    set(c, "transport/link/tls/root_ca_certificate", &path(&t.ca))?;
    for side in ["listen", "connect"] {
        set(c, &format!("transport/link/tls/{side}_private_key"), &path(&t.key))?;
        set(c, &format!("transport/link/tls/{side}_certificate"), &path(&t.cert))?;
    }
    set(c, "transport/link/tls/enable_mtls", "true")?;
    set(c, "transport/link/tls/verify_name_on_connect", "false")?;
    let acl = format!(
        r#"{{
            enabled: true,
            default_permission: "deny",
            rules: [{{ id: "link", key_exprs: [{keys:?}], messages: {LINK_MESSAGES},
                       flows: ["ingress", "egress"], permission: "allow" }}],
            subjects: [{{ id: "peer", cert_common_names: [{peer:?}] }}],
            policies: [{{ rules: ["link"], subjects: ["peer"] }}],
        }}"#,
        keys = key(link, "**"),
        peer = t.peer,
    );
    set(c, "access_control", &acl)
}

/// Refuses credentials zenoh would fail on later, or on which an end would wait for ever
/// (a connecting end meets a bad key only at the handshake): [`crate::certs::check_end`].
fn check_identity(t: &TlsIdentity) -> anyhow::Result<()> {
    crate::certs::check_end(&t.ca, &t.cert, &t.key, &t.name, &t.peer)
        .context("this end's TLS credentials (omnifuzz certs makes them)")
}

/// Refuses endpoints and a link name zenoh would take badly, before it says why in its
/// own words, and warns of a link that authenticates nobody.
pub(crate) fn check_endpoints(o: &BridgeOptions) -> anyhow::Result<()> {
    if o.listen.is_empty() && o.connect.is_empty() {
        bail!(
            "the bridge needs an endpoint to listen on or to connect to (e.g. {})",
            o.security.endpoint("127.0.0.1", 7447)
        );
    }
    for e in o.listen.iter().chain(&o.connect) {
        o.security.check_endpoint(e)?;
    }
    if o.link.is_empty() || o.link.contains(['/', '*', '$', '?', '#']) {
        bail!("--link '{}': use letters, digits, '-', '_'", o.link);
    }
    if o.security == LinkSecurity::InsecureTcp {
        tracing::warn!(
            "--insecure-tcp: the link authenticates nobody; anyone who reaches {:?} can join it and be believed",
            o.listen.iter().chain(&o.connect).collect::<Vec<_>>()
        );
    }
    Ok(())
}

/// A publisher for the loop's samples: express (unbatched), at real-time priority, and
/// when the link is congested, dropped rather than queued — a realtime loop wants the
/// newest state, not a backlog — unless the loop runs in `lockstep`: there the plant waits
/// for every answer, so a dropped sample would stop the run for good, and a put blocks
/// instead (one cycle's messages are in flight at a time, so nothing piles up).
pub(crate) fn express(
    session: &zenoh::Session,
    k: String,
    lockstep: bool,
) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    use zenoh::qos::CongestionControl;
    session
        .declare_publisher(k)
        .express(true)
        .congestion_control(if lockstep { CongestionControl::Block } else { CongestionControl::Drop })
        .priority(zenoh::qos::Priority::RealTime)
        .wait()
        .map_err(zenoh_error("declare a publisher"))
}

/// The zenoh key of a topic (or of the hellos) on `link`.
pub fn key(link: &str, what: &str) -> String {
    format!("omnifuzz/{link}/{what}")
}

impl<T: LoopMessage + Wire + ZeroCopySend> Sent<T> {
    /// Reads `topic` here, believing `watch`'s claimant, and sends on `publisher`.
    pub(crate) fn open(
        topic: &omnifuzz_common::ipc::Topic<T>,
        watch: ClaimWatch,
        publisher: zenoh::pubsub::Publisher<'static>,
    ) -> anyhow::Result<Sent<T>> {
        Ok(Sent { inbox: topic.inbox()?, watch, believed: None, publisher })
    }

    /// Carries every waiting message; returns whether an end of run went.
    pub(crate) fn pump(
        &mut self,
        topic: &omnifuzz_common::ipc::Topic<T>,
        me: BridgeId,
        buf: &mut Vec<u8>,
        report: &mut BridgeReport,
        stages: &mut OutStages,
        kind: TopicKind,
    ) -> anyhow::Result<bool> {
        let mut ended = false;
        while let Some(d) = self.inbox.receive()? {
            let taken = monotonic_ns();
            if let Some(owner) = self.watch.changed_owner(topic, self.believed, d.origin, &d.message) {
                self.believed = Some(owner);
            }
            if self.believed != Some(d.origin) {
                report.rejected_local += 1;
                continue;
            }
            if d.message.validate().is_err() {
                report.invalid += 1;
                continue;
            }
            let mut body = [0u8; 224];
            d.message.encode(&mut body[..T::WIRE_SIZE]);
            let t_send_ns = monotonic_ns();
            Envelope { kind: Kind::Message(kind), sender: me, t_send_ns }.write(buf, &body[..T::WIRE_SIZE]);
            // A put fails only when the session is closed: the next hello says so.
            if self.publisher.put(buf.as_slice()).wait().is_ok() {
                report.sent.add(kind);
                record(&mut stages.take, taken.saturating_sub(d.message.stamped_ns()));
                record(&mut stages.send, t_send_ns.saturating_sub(taken));
            }
            ended |= d.message.end_of_run();
        }
        Ok(ended)
    }
}

/// Handles one sample from zenoh (the callback's body); returns whether it carried the
/// end of the run.
fn on_sample(shared: &Mutex<Shared>, bytes: &[u8]) -> bool {
    let now = monotonic_ns();
    let mut s = shared.lock().unwrap_or_else(|p| p.into_inner());
    let Some(received) = s.end.receive(bytes, now) else { return false };
    match received {
        Received::Hello(h) => {
            s.present_there = h.present;
            s.peer_ready = h.ready;
            false
        }
        Received::Message { topic: t, body, t_send_ns, .. } => {
            let s = &mut *s;
            let undecodable = &mut s.end.undecodable;
            let carried = match t {
                TopicKind::Sensor => proxy(&s.proxy.sensor, body, &mut s.invalid, undecodable),
                TopicKind::Estimate => proxy(&s.proxy.estimate, body, &mut s.invalid, undecodable),
                TopicKind::Command => proxy(&s.proxy.command, body, &mut s.invalid, undecodable),
            };
            match carried {
                Some(end) => {
                    s.proxied.add(t);
                    record(&mut s.transit, now.saturating_sub(t_send_ns));
                    record(&mut s.publish, monotonic_ns().saturating_sub(now));
                    end
                }
                None => false,
            }
        }
    }
}

/// Decodes, validates and publishes one proxied message; `Some(end of run)` if it went.
fn proxy<T: LoopMessage + Wire + ZeroCopySend>(
    out: &Option<Outbox<T, ThreadsafeService>>,
    body: &[u8],
    invalid: &mut u64,
    undecodable: &mut u64,
) -> Option<bool> {
    // A topic this bridge does not proxy (the peer's plan disagrees): not ours to carry.
    let out = out.as_ref()?;
    let m: T = crate::link::decode_valid(body, undecodable, invalid)?;
    out.send_as_is(m).ok().map(|()| m.end_of_run())
}

/// Runs a bridge until the end of the run has crossed, or a stop request.
pub fn run(o: &BridgeOptions, stop: &Termination) -> anyhow::Result<BridgeReport> {
    let remote = RoleSet::of(&o.remote);
    let plan = Plan::new(remote)?;
    omnifuzz_common::ipc::check_namespace(&o.namespace)?;
    let session = LinkSession::open(o)?;
    let me: BridgeId = session.zid().to_le_bytes();
    if let Some(cpus) = &o.pin
        && let Err(e) = omnifuzz_common::realtime::pin_current_thread(cpus)
    {
        tracing::warn!("the bridge cannot be pinned ({e}); it runs where the OS puts it");
    }

    let lp: Loop = Loop::open_as(&o.namespace, "bridge", o.trust).context("the bridge's iceoryx2 node")?;
    let proxied = plan.proxied();
    let plp: Loop<ThreadsafeService> =
        Loop::open_as(&o.namespace, "bridge-proxy", o.trust).context("the bridge's proxy node")?;
    // The proxies' publishers are made when their roles are claimed, not before: a
    // launched plant starts its clock when the roles it waits for publish (the roster
    // names this bridge for them from the start), and that must wait until the other
    // side is ready, as the claims do.
    let proxy = Proxy { sensor: None, estimate: None, command: None, claims: Vec::new(), lp: plp };
    let shared = Arc::new(Mutex::new(Shared {
        end: LinkEnd::new(me, PEER_TIMEOUT_NS),
        present_there: RoleSet(0),
        peer_ready: false,
        proxy,
        proxied: TopicCounts::default(),
        invalid: 0,
        transit: histogram(),
        publish: histogram(),
    }));

    let express = |k: String| express(&session, k, o.lockstep);
    let sent_topics = plan.sent();
    let has = |t: TopicKind| sent_topics.contains(&t);
    // Per sent topic: the claim to believe and the zenoh publisher (None: not sent).
    let ends = |t: TopicKind| -> anyhow::Result<Option<(ClaimWatch, zenoh::pubsub::Publisher<'static>)>> {
        if !has(t) {
            return Ok(None);
        }
        Ok(Some((lp.watch(t.producer())?, express(key(&o.link, t.name()))?)))
    };
    let mut sensor = ends(TopicKind::Sensor)?.map(|(w, p)| Sent::open(&lp.sensor, w, p)).transpose()?;
    let mut estimate = ends(TopicKind::Estimate)?.map(|(w, p)| Sent::open(&lp.estimate, w, p)).transpose()?;
    let mut command = ends(TopicKind::Command)?.map(|(w, p)| Sent::open(&lp.command, w, p)).transpose()?;
    let hello_pub = express(key(&o.link, "hello"))?;
    // Opened once: opening a service costs about a millisecond, too much for every hello.
    let local_claims: Vec<(omnifuzz_common::mode::Role, ClaimWatch)> =
        plan.local().roles().map(|r| Ok((r, lp.watch(r)?))).collect::<anyhow::Result<_>>()?;

    // The far side learns the end of the run from the frame it proxies.
    let ended_in = Arc::new(AtomicBool::new(false));
    let callback_shared = Arc::clone(&shared);
    let callback_ended = Arc::clone(&ended_in);
    let _subscriber = session
        .declare_subscriber(format!("omnifuzz/{}/**", o.link))
        .callback(move |sample| {
            if on_sample(&callback_shared, &sample.payload().to_bytes()) {
                callback_ended.store(true, Ordering::Release);
            }
        })
        .wait()
        .map_err(zenoh_error("declare the subscriber"))?;

    tracing::info!(
        namespace = %o.namespace,
        link = %o.link,
        remote = %remote.describe(),
        sent = ?sent_topics.iter().map(|t| t.name()).collect::<Vec<_>>(),
        proxied = ?proxied.iter().map(|t| t.name()).collect::<Vec<_>>(),
        "bridge up; waiting for the peer"
    );
    let mut report = BridgeReport { remote: remote.describe(), ..Default::default() };
    let mut out_stages = OutStages::new();
    let mut buf = Vec::with_capacity(256);
    let mut next_hello = 0u64;
    let mut end_at: Option<u64> = None;
    let mut watch = PeerWatch::new("the peer bridge", WAITING_NOTE_NS, monotonic_ns());
    let endpoints = (&o.listen, &o.connect);
    loop {
        if stop.requested() {
            break;
        }
        let now = monotonic_ns();
        if end_at.is_some_and(|t| now >= t) {
            break;
        }
        if end_at.is_none() && ended_in.load(Ordering::Acquire) {
            end_at = Some(now + LINGER_NS);
        }
        if now >= next_hello {
            next_hello = now + HELLO_PERIOD_NS;
            // Present here: the local roles whose real processes hold their claims.
            let present = RoleSet::of(
                &local_claims.iter().filter(|(_, w)| w.held()).map(|(r, _)| *r).collect::<Vec<_>>(),
            );
            let s = shared.lock().unwrap_or_else(|p| p.into_inner());
            let now = monotonic_ns();
            let (echo_t_ns, held_ns) = s.end.echo(now);
            let hello = Hello { present, ready: !s.proxy.claims.is_empty(), echo_t_ns, held_ns };
            Envelope { kind: Kind::Hello, sender: me, t_send_ns: now }.write(&mut buf, &hello.body());
            // Not under the lock: zenoh hands a put to this session's own subscriber on
            // this thread, and its callback takes the lock.
            drop(s);
            let _ = hello_pub.put(buf.as_slice()).wait();
            let mut s = shared.lock().unwrap_or_else(|p| p.into_inner());
            let connected = s.end.connected(now);
            if watch.observe(connected, now, &endpoints) == PeerNews::Heard {
                tracing::info!(there = %s.present_there.describe(), "peer bridge heard");
            }
            // Claim the proxies once their real processes run over there; hold them after.
            // The plant's side also waits for the other side's proxies: the plant starts
            // its clock when it sees these claims, and frames relayed over there before
            // that side's proxies exist would be rejected as foreign.
            let wanted = plan.claimed();
            let clock_here = plan.local().contains(omnifuzz_common::mode::Role::Plant);
            if s.proxy.claims.is_empty()
                && connected
                && s.present_there.includes(wanted)
                && (s.peer_ready || !clock_here)
            {
                let claims: Result<Vec<_>, _> = wanted.roles().map(|r| s.proxy.lp.claim(r)).collect();
                s.proxy.claims = claims.with_context(|| {
                    format!(
                        "claiming {} in namespace '{}' for the other host",
                        wanted.describe(),
                        o.namespace
                    )
                })?;
                let p = &mut s.proxy;
                if proxied.contains(&TopicKind::Sensor) {
                    p.sensor = Some(p.lp.sensor.outbox()?);
                }
                if proxied.contains(&TopicKind::Estimate) {
                    p.estimate = Some(p.lp.estimate.outbox()?);
                }
                if proxied.contains(&TopicKind::Command) {
                    p.command = Some(p.lp.command.outbox()?);
                }
                tracing::info!(claimed = %wanted.describe(), "proxies claimed");
            }
        }
        let deadline = next_hello.min(end_at.unwrap_or(u64::MAX));
        // On the stack: this runs once per message.
        let inputs: heapless::Vec<&dyn Wakeable, 3> = [
            sensor.as_ref().map(|x| &x.inbox as &dyn Wakeable),
            estimate.as_ref().map(|x| &x.inbox as &dyn Wakeable),
            command.as_ref().map(|x| &x.inbox as &dyn Wakeable),
        ]
        .into_iter()
        .flatten()
        .collect();
        wait(WaitMode::Event, &inputs, deadline)?;
        drop(inputs);
        let mut ended = false;
        if let Some(x) = &mut sensor {
            ended |= x.pump(&lp.sensor, me, &mut buf, &mut report, &mut out_stages, TopicKind::Sensor)?;
        }
        if let Some(x) = &mut estimate {
            x.pump(&lp.estimate, me, &mut buf, &mut report, &mut out_stages, TopicKind::Estimate)?;
        }
        if let Some(x) = &mut command {
            x.pump(&lp.command, me, &mut buf, &mut report, &mut out_stages, TopicKind::Command)?;
        }
        if ended && end_at.is_none() {
            end_at = Some(monotonic_ns() + LINGER_NS);
        }
    }
    let s = shared.lock().unwrap_or_else(|p| p.into_inner());
    report.proxied = s.proxied;
    report.link_losses = watch.losses();
    report.invalid += s.invalid;
    report.undecodable = s.end.undecodable;
    report.foreign_link = s.end.peer().foreign();
    report.peer_changes = s.end.peer().changes();
    report.round_trip = percentiles(s.end.round_trip());
    report.stages = Stages {
        take: percentiles(&out_stages.take),
        send: percentiles(&out_stages.send),
        transit: percentiles(&s.transit),
        publish: percentiles(&s.publish),
    };
    Ok(report)
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};
    use std::sync::mpsc;
    use std::time::{Duration, Instant};

    use super::*;

    fn free_port() -> u16 {
        std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
    }

    fn options(security: LinkSecurity, listen: Vec<String>, connect: Vec<String>) -> BridgeOptions {
        BridgeOptions {
            namespace: String::new(),
            link: "t".into(),
            remote: Vec::new(),
            listen,
            connect,
            pin: None,
            lockstep: false,
            security,
            trust: Trust::FirstClaim,
        }
    }

    fn tls(dir: &Path, me: &str, peer: &str) -> LinkSecurity {
        LinkSecurity::Tls(TlsIdentity::in_dir(dir, me, peer).unwrap())
    }

    /// A session that puts `tag` on the link's command key until `stop`.
    fn putter(
        o: BridgeOptions,
        tag: &'static str,
        stop: Arc<AtomicBool>,
    ) -> std::thread::JoinHandle<zenoh::Session> {
        let session = zenoh::open(zenoh_config(&o).unwrap()).wait().unwrap();
        std::thread::spawn(move || {
            let p = session.declare_publisher(key("t", "command")).wait().unwrap();
            while !stop.load(Ordering::Relaxed) {
                p.put(tag).wait().unwrap();
                std::thread::sleep(Duration::from_millis(2)); // a pace, not a synchronization
            }
            drop(p);
            session
        })
    }

    /// The listening end `near` expects `far`. Three others try the port at once: a holder
    /// of the same authority's certificate named `other`, one named `far` by another
    /// authority, one with no certificate. The legitimate `far` starts putting only once
    /// the outsiders have been at it; the listener hears `far`, and nothing else, ever.
    #[test]
    fn mutual_tls_lets_through_the_expected_peer_and_nobody_else() {
        let root = std::env::temp_dir().join(format!("omnifuzz-tls-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let (ours, theirs): (PathBuf, PathBuf) = (root.join("ours"), root.join("theirs"));
        crate::certs::write_set(&ours, &["near".into(), "far".into(), "other".into()], 1, false).unwrap();
        crate::certs::write_set(&theirs, &["far".into()], 1, false).unwrap();
        let port = free_port();
        let endpoint = format!("quic/127.0.0.1:{port}");
        let near = zenoh::open(
            zenoh_config(&options(tls(&ours, "near", "far"), vec![endpoint.clone()], vec![])).unwrap(),
        )
        .wait()
        .unwrap();
        let (tx, heard) = mpsc::channel::<String>();
        let _sub = near
            .declare_subscriber(key("t", "**"))
            .callback(move |s| {
                let _ = tx.send(String::from_utf8_lossy(&s.payload().to_bytes()).to_string());
            })
            .wait()
            .unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let at = |s: LinkSecurity| options(s, vec![], vec![endpoint.clone()]);
        // No certificate: the authority only, no key of its own.
        let mut no_cert = zenoh::Config::default();
        for (k, v) in [
            ("mode", "\"peer\"".to_string()),
            ("scouting/multicast/enabled", "false".into()),
            ("connect/endpoints", format!("[{endpoint:?}]")),
            (
                "transport/link/tls/root_ca_certificate",
                format!("{:?}", ours.join("ca.pem").display().to_string()),
            ),
            ("transport/link/tls/verify_name_on_connect", "false".into()),
        ] {
            set(&mut no_cert, k, &v).unwrap();
        }
        let no_cert = zenoh::open(no_cert).wait().unwrap();
        let outsiders = [
            putter(at(tls(&ours, "other", "near")), "same authority, other name", stop.clone()),
            putter(at(tls(&theirs, "far", "near")), "other authority", stop.clone()),
        ];
        let p = no_cert.declare_publisher(key("t", "command")).wait().unwrap();
        for _ in 0..50 {
            p.put("no certificate").wait().unwrap();
        }
        // The one outsider that can connect (the same authority's) is connected: the
        // handshake let it in, and only access control keeps it out.
        let deadline = Instant::now() + Duration::from_secs(20);
        while near.info().peers_zid().wait().count() == 0 {
            assert!(Instant::now() < deadline, "the same authority's holder never connected");
            std::thread::sleep(Duration::from_millis(10));
        }
        let far = putter(at(tls(&ours, "far", "near")), "far", stop.clone());
        let mut legit = 0;
        while legit < 100 {
            let m = heard.recv_timeout(Duration::from_secs(20)).expect("the legitimate peer is heard");
            assert_eq!(m, "far", "an outsider got through");
            legit += 1;
        }
        let peers = near.info().peers_zid().wait().count();
        stop.store(true, Ordering::Relaxed);
        for t in outsiders.into_iter().chain([far]) {
            t.join().unwrap().close().wait().unwrap();
        }
        // Two transports: the legitimate peer's and the same authority's other holder; the
        // other authority's and the certificate-less one never completed a handshake.
        assert_eq!(peers, 2);
        assert!(heard.try_iter().all(|m| m == "far"));
        drop(p);
        no_cert.close().wait().unwrap();
        near.close().wait().unwrap();
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn credentials_are_checked_before_zenoh_sees_them() {
        let root = std::env::temp_dir().join(format!("omnifuzz-tls-bad-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        crate::certs::write_set(&root, &["near".into(), "far".into()], 1, false).unwrap();
        let e = |s: LinkSecurity| {
            format!("{:#}", zenoh_config(&options(s, vec!["quic/127.0.0.1:1".into()], vec![])).unwrap_err())
        };
        assert!(e(tls(&root.join("nowhere"), "near", "far")).contains("omnifuzz certs makes them"));
        let end = || TlsIdentity::in_dir(&root, "near", "far").unwrap();
        // Our own certificate, but the peer's name expected of it.
        let as_peer = LinkSecurity::Tls(TlsIdentity { peer: "near".into(), ..end() });
        assert!(e(as_peer).contains("the peer"));
        // Our certificate under another name; another end's key; another authority's
        // certificate; an end's certificate as the authority.
        let renamed = LinkSecurity::Tls(TlsIdentity { name: "third".into(), ..end() });
        assert!(e(renamed).contains("not of 'third'"));
        let foreign_key = LinkSecurity::Tls(TlsIdentity { key: root.join("far.key"), ..end() });
        assert!(e(foreign_key).contains("is not the key of the certificate"));
        let other = root.join("other");
        crate::certs::write_set(&other, &["near".into()], 1, false).unwrap();
        let foreign_cert = LinkSecurity::Tls(TlsIdentity {
            cert: other.join("near.pem"),
            key: other.join("near.key"),
            ..end()
        });
        assert!(e(foreign_cert).contains("was not signed by the authority"));
        let not_ca = LinkSecurity::Tls(TlsIdentity { ca: root.join("far.pem"), ..end() });
        assert!(e(not_ca).contains("not an authority's certificate"));
        std::fs::write(root.join("near.pem"), "not a certificate").unwrap();
        assert!(e(tls(&root, "near", "far")).contains("not a PEM certificate"));
        let o = options(LinkSecurity::InsecureTcp, vec!["quic/127.0.0.1:1".into()], vec![]);
        assert!(check_endpoints(&o).unwrap_err().to_string().contains("drop --insecure-tcp"));
        std::fs::remove_dir_all(&root).unwrap();
    }
}
