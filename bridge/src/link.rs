//! What travels between two bridges: each zenoh sample is an envelope — who sent it (the
//! sending bridge's zenoh session id), when (its own clock), what it is — around one loop
//! message in its wire form ([`omnifuzz_common::wire`]) or a hello; and the rule for whom
//! to believe ([`PeerLock`]).
//!
//! Hellos go both ways every [`HELLO_PERIOD_NS`]: they say which roles run on the sender's
//! host (so the other side claims its proxies only when there is something behind them),
//! and they echo the last hello received, which gives each side the link's round trip on
//! its own clock — the one latency that stays meaningful between hosts whose
//! CLOCK_MONOTONIC are unrelated.
//!
//! ```
//! use omnifuzz_bridge::link::{Envelope, Hello, Kind, PeerLock};
//! use omnifuzz_bridge::plan::RoleSet;
//! let hello = Hello { present: RoleSet(4), ready: false, echo_t_ns: 0, held_ns: 0 };
//! let mut bytes = Vec::new();
//! Envelope { kind: Kind::Hello, sender: [7; 16], t_send_ns: 1_000 }.write(&mut bytes, &hello.body());
//! let (env, body) = Envelope::read(&bytes)?;
//! assert_eq!((env.kind, env.sender), (Kind::Hello, [7; 16]));
//! assert_eq!(Hello::parse(body)?, hello);
//! // The first bridge heard is the peer; another one is not believed while it lives.
//! let mut lock = PeerLock::new(1_000_000_000);
//! assert!(lock.hello([7; 16], 0));
//! assert!(!lock.hello([9; 16], 10));
//! assert!(lock.admit([7; 16], 20) && !lock.admit([9; 16], 30));
//! # Ok::<(), omnifuzz_bridge::link::LinkError>(())
//! ```

use hdrhistogram::Histogram;
use omnifuzz_common::latency::{histogram, record};

use crate::plan::{RoleSet, TopicKind};

/// How often each bridge says hello, ns.
pub const HELLO_PERIOD_NS: u64 = 100_000_000;

/// The first bytes of every envelope: the format and its version.
const MAGIC: [u8; 4] = *b"OFZ1";

/// Envelope header size, bytes.
pub const HEADER: usize = 32;

/// A bridge's identity on the link: its zenoh session id.
pub type BridgeId = [u8; 16];

/// What an envelope holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// A [`Hello`].
    Hello,
    /// A loop message of this topic.
    Message(TopicKind),
}

impl Kind {
    fn code(self) -> u8 {
        match self {
            Kind::Hello => 0,
            Kind::Message(TopicKind::Sensor) => 1,
            Kind::Message(TopicKind::Estimate) => 2,
            Kind::Message(TopicKind::Command) => 3,
        }
    }

    fn from_code(c: u8) -> Option<Kind> {
        Some(match c {
            0 => Kind::Hello,
            1 => Kind::Message(TopicKind::Sensor),
            2 => Kind::Message(TopicKind::Estimate),
            3 => Kind::Message(TopicKind::Command),
            _ => return None,
        })
    }
}

/// Why a sample is not an envelope.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LinkError {
    /// Shorter than its header or its body's size.
    #[error("{0} bytes is too short")]
    Short(usize),
    /// Not this format (another program on the same key, or another version).
    #[error("not an omnifuzz bridge envelope (format OFZ1)")]
    Magic,
    /// A kind this version does not know.
    #[error("unknown envelope kind {0}")]
    Kind(u8),
}

/// An envelope's header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Envelope {
    /// What it holds.
    pub kind: Kind,
    /// The sending bridge.
    pub sender: BridgeId,
    /// The sender's CLOCK_MONOTONIC when it sent it, ns.
    pub t_send_ns: u64,
}

impl Envelope {
    /// Writes the header and `body` into `out` (cleared first).
    pub fn write(&self, out: &mut Vec<u8>, body: &[u8]) {
        out.clear();
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&[self.kind.code(), 0, 0, 0]);
        out.extend_from_slice(&self.sender);
        out.extend_from_slice(&self.t_send_ns.to_le_bytes());
        out.extend_from_slice(body);
    }

    /// The header and the body of `bytes`.
    pub fn read(bytes: &[u8]) -> Result<(Envelope, &[u8]), LinkError> {
        if bytes.len() < HEADER {
            return Err(LinkError::Short(bytes.len()));
        }
        if bytes[..4] != MAGIC {
            return Err(LinkError::Magic);
        }
        let kind = Kind::from_code(bytes[4]).ok_or(LinkError::Kind(bytes[4]))?;
        let sender: BridgeId = bytes[8..24].try_into().expect("16 bytes");
        let t_send_ns = u64::from_le_bytes(bytes[24..32].try_into().expect("8 bytes"));
        Ok((Envelope { kind, sender, t_send_ns }, &bytes[HEADER..]))
    }
}

/// A bridge's periodic hello.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hello {
    /// The roles whose real processes hold their claims on the sender's host now.
    pub present: RoleSet,
    /// Whether the sender has claimed its proxies (its side's receivers will believe what
    /// it relays): the plant's side waits for it before it lets the plant start.
    pub ready: bool,
    /// `t_send_ns` of the last hello the sender received from us (0: none yet).
    pub echo_t_ns: u64,
    /// How long the sender held that hello before this one, ns: the round trip is
    /// `now − echo_t_ns − held_ns`, all but `held_ns` on our own clock.
    pub held_ns: u64,
}

impl Hello {
    /// Its body bytes.
    pub fn body(&self) -> [u8; 24] {
        let mut b = [0u8; 24];
        b[0] = self.present.0;
        b[1] = self.ready as u8;
        b[8..16].copy_from_slice(&self.echo_t_ns.to_le_bytes());
        b[16..24].copy_from_slice(&self.held_ns.to_le_bytes());
        b
    }

    /// One read back.
    pub fn parse(body: &[u8]) -> Result<Hello, LinkError> {
        if body.len() < 24 {
            return Err(LinkError::Short(body.len()));
        }
        Ok(Hello {
            present: RoleSet(body[0] & 7),
            ready: body[1] == 1,
            echo_t_ns: u64::from_le_bytes(body[8..16].try_into().expect("8 bytes")),
            held_ns: u64::from_le_bytes(body[16..24].try_into().expect("8 bytes")),
        })
    }

    /// The round trip this hello measures, if it echoes one of ours, ns.
    pub fn round_trip_ns(&self, now_ns: u64) -> Option<u64> {
        (self.echo_t_ns != 0).then(|| now_ns.saturating_sub(self.echo_t_ns).saturating_sub(self.held_ns))
    }
}

/// Whom a bridge believes: the claim rule of the iceoryx2 side, for the link. The first
/// bridge heard from becomes the peer; while it is alive (anything from it within the
/// timeout) every other sender's samples are counted and dropped. A peer silent for the
/// timeout is released, so a restarted bridge (a new session id) is followed.
///
/// zenoh does not authenticate senders in this build (TCP, no TLS or auth): the lock keeps
/// out a second bridge or a stray program on the same keys, not an attacker who copies a
/// session id — for that, zenoh's TLS and access control are the tools.
#[derive(Debug, Clone)]
pub struct PeerLock {
    peer: Option<BridgeId>,
    last_heard_ns: u64,
    timeout_ns: u64,
    changes: u64,
    foreign: u64,
}

impl PeerLock {
    /// A lock that releases a peer silent for `timeout_ns`.
    pub fn new(timeout_ns: u64) -> PeerLock {
        PeerLock { peer: None, last_heard_ns: 0, timeout_ns, changes: 0, foreign: 0 }
    }

    fn alive(&self, now_ns: u64) -> bool {
        self.peer.is_some() && now_ns.saturating_sub(self.last_heard_ns) < self.timeout_ns
    }

    /// A hello from `sender` at `now_ns`: whether it is (now) the peer's.
    pub fn hello(&mut self, sender: BridgeId, now_ns: u64) -> bool {
        if self.peer != Some(sender) {
            if self.alive(now_ns) {
                self.foreign += 1;
                return false;
            }
            self.peer = Some(sender);
            self.changes += 1;
        }
        self.last_heard_ns = now_ns;
        true
    }

    /// A loop message from `sender`: whether to believe it (only the peer's; a message
    /// does not make a peer, a hello does).
    pub fn admit(&mut self, sender: BridgeId, now_ns: u64) -> bool {
        if self.peer == Some(sender) {
            self.last_heard_ns = now_ns;
            true
        } else {
            self.foreign += 1;
            false
        }
    }

    /// Whether the peer was heard from within the timeout.
    pub fn connected(&self, now_ns: u64) -> bool {
        self.alive(now_ns)
    }

    /// How many times a peer was taken (1 for a run without a bridge restart).
    pub fn changes(&self) -> u64 {
        self.changes
    }

    /// Samples dropped for coming from another sender than the peer.
    pub fn foreign(&self) -> u64 {
        self.foreign
    }
}

/// One end of a link as every side keeps it (a bridge, the direct controller, the plant on
/// zenoh): who it is, whom it believes, the peer's last hello (echoed in its own) and the
/// round trip those echoes measure. [`LinkEnd::receive`] is the one reading of a sample.
#[derive(Debug)]
pub struct LinkEnd {
    me: BridgeId,
    peer: PeerLock,
    /// The peer's newest hello: its send time and when it arrived here.
    last_hello: Option<(u64, u64)>,
    round_trip: Histogram<u64>,
    /// Samples that were not envelopes, or whose body did not decode (the side that
    /// decodes a body counts that here too).
    pub undecodable: u64,
}

/// A sample from the peer, read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Received<'a> {
    /// Its hello.
    Hello(Hello),
    /// A loop message: its topic, its body, and when the peer sent it (the peer's clock).
    Message {
        /// The topic.
        topic: TopicKind,
        /// The message's wire form.
        body: &'a [u8],
        /// The envelope's send time.
        t_send_ns: u64,
        /// The peer that sent it.
        sender: BridgeId,
    },
}

impl LinkEnd {
    /// The end `me` (its zenoh id), releasing a peer silent for `peer_timeout_ns`.
    pub fn new(me: BridgeId, peer_timeout_ns: u64) -> LinkEnd {
        LinkEnd {
            me,
            peer: PeerLock::new(peer_timeout_ns),
            last_hello: None,
            round_trip: histogram(),
            undecodable: 0,
        }
    }

    /// Reads one sample at `now_ns`: the peer's hello (which makes the peer, see
    /// [`PeerLock`]) or message; `None` for this end's own samples (zenoh hands them back),
    /// what is not an envelope (counted), and whatever is not the peer's (counted by the lock).
    pub fn receive<'a>(&mut self, bytes: &'a [u8], now_ns: u64) -> Option<Received<'a>> {
        let Ok((env, body)) = Envelope::read(bytes) else {
            self.undecodable += 1;
            return None;
        };
        if env.sender == self.me {
            return None;
        }
        match env.kind {
            Kind::Hello => {
                let Ok(h) = Hello::parse(body) else {
                    self.undecodable += 1;
                    return None;
                };
                if !self.peer.hello(env.sender, now_ns) {
                    return None;
                }
                self.last_hello = Some((env.t_send_ns, now_ns));
                if let Some(rt) = h.round_trip_ns(now_ns) {
                    record(&mut self.round_trip, rt);
                }
                Some(Received::Hello(h))
            }
            Kind::Message(topic) => self.peer.admit(env.sender, now_ns).then_some(Received::Message {
                topic,
                body,
                t_send_ns: env.t_send_ns,
                sender: env.sender,
            }),
        }
    }

    /// The echo of the peer's last hello for the next hello sent at `now_ns`:
    /// `(echo_t_ns, held_ns)` ([`Hello`]).
    pub fn echo(&self, now_ns: u64) -> (u64, u64) {
        self.last_hello.map_or((0, 0), |(t, at)| (t, now_ns.saturating_sub(at)))
    }

    /// The peer lock (its counts).
    pub fn peer(&self) -> &PeerLock {
        &self.peer
    }

    /// Whether the peer was heard within the timeout.
    pub fn connected(&self, now_ns: u64) -> bool {
        self.peer.connected(now_ns)
    }

    /// The link's round trips measured so far, ns.
    pub fn round_trip(&self) -> &Histogram<u64> {
        &self.round_trip
    }
}

/// A message's wire form `body` read back and validated, as every side takes what crosses:
/// `None` (and one more `undecodable` or `invalid`) for what does not decode or is not valid.
pub fn decode_valid<T: omnifuzz_common::messages::LoopMessage + omnifuzz_common::wire::Wire>(
    body: &[u8],
    undecodable: &mut u64,
    invalid: &mut u64,
) -> Option<T> {
    let Ok(m) = T::decode(body) else {
        *undecodable += 1;
        return None;
    };
    if m.validate().is_err() {
        *invalid += 1;
        return None;
    }
    Some(m)
}

/// What [`PeerWatch::observe`] saw change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeerNews {
    /// The peer is heard again (or for the first time).
    Heard,
    /// The peer fell silent: one more link loss.
    Lost,
    /// Nothing new.
    Nothing,
}

/// Whether the peer is heard, hello period by hello period, as both ends of a link say it:
/// a loss counted and warned of, the peer's return noted, and while there is none, a
/// note every `note_every_ns` that it is still awaited (`peer` names it in the log).
#[derive(Debug, Clone)]
pub struct PeerWatch {
    peer: &'static str,
    note_every_ns: u64,
    connected: bool,
    losses: u64,
    last_note_ns: u64,
}

impl PeerWatch {
    /// Watching from `now_ns`.
    pub fn new(peer: &'static str, note_every_ns: u64, now_ns: u64) -> PeerWatch {
        PeerWatch { peer, note_every_ns, connected: false, losses: 0, last_note_ns: now_ns }
    }

    /// The peer is `connected` (or not) at `now_ns`; `endpoints` go into the waiting note.
    pub fn observe(&mut self, connected: bool, now_ns: u64, endpoints: &dyn std::fmt::Debug) -> PeerNews {
        let news = match (self.connected, connected) {
            (true, false) => {
                self.losses += 1;
                tracing::warn!("no word from {} for a second", self.peer);
                PeerNews::Lost
            }
            (false, true) => PeerNews::Heard,
            _ => PeerNews::Nothing,
        };
        if !connected && now_ns.saturating_sub(self.last_note_ns) >= self.note_every_ns {
            self.last_note_ns = now_ns;
            tracing::info!(endpoints = ?endpoints, "still no word from {}", self.peer);
        }
        self.connected = connected;
        news
    }

    /// Times the peer fell silent.
    pub fn losses(&self) -> u64 {
        self.losses
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn a_peer_lost_and_heard_again_is_one_loss() {
        let mut w = PeerWatch::new("the peer", 10 * S, 0);
        assert_eq!(w.observe(false, S, &()), PeerNews::Nothing);
        assert_eq!(w.observe(true, 2 * S, &()), PeerNews::Heard);
        assert_eq!(w.observe(false, 3 * S, &()), PeerNews::Lost);
        assert_eq!(w.observe(false, 4 * S, &()), PeerNews::Nothing);
        assert_eq!(w.observe(true, 5 * S, &()), PeerNews::Heard);
        assert_eq!(w.losses(), 1);
    }

    #[test]
    fn a_silent_peer_is_released_and_a_new_one_followed() {
        let mut lock = PeerLock::new(S);
        assert!(!lock.admit([1; 16], 0), "a message does not make a peer");
        assert!(lock.hello([1; 16], 0));
        assert!(lock.admit([1; 16], S / 2));
        // Alive (heard at S/2): a second bridge is kept out.
        assert!(!lock.hello([2; 16], S));
        assert!(!lock.admit([2; 16], S));
        // Silent for the timeout: the restarted bridge takes over, the old one is out.
        assert!(lock.hello([2; 16], S / 2 + S));
        assert!(!lock.admit([1; 16], 2 * S));
        assert_eq!((lock.changes(), lock.foreign()), (2, 4));
        assert!(lock.connected(2 * S) && !lock.connected(4 * S));
    }

    #[test]
    fn envelopes_refuse_what_is_not_theirs() {
        let mut b = Vec::new();
        let env = Envelope { kind: Kind::Message(TopicKind::Command), sender: [3; 16], t_send_ns: 99 };
        env.write(&mut b, &[1, 2, 3]);
        assert_eq!(Envelope::read(&b), Ok((env, &[1u8, 2, 3][..])));
        assert_eq!(Envelope::read(&b[..10]), Err(LinkError::Short(10)));
        let mut bad = b.clone();
        bad[0] = b'X';
        assert_eq!(Envelope::read(&bad), Err(LinkError::Magic));
        bad = b.clone();
        bad[4] = 200;
        assert_eq!(Envelope::read(&bad), Err(LinkError::Kind(200)));
        assert_eq!(Hello::parse(&[0; 5]), Err(LinkError::Short(5)));
    }

    #[test]
    fn a_link_end_reads_only_the_peers_samples_and_echoes_its_hello() {
        let mut end = LinkEnd::new([1; 16], S);
        let sample = |sender: BridgeId, kind, t_send_ns, body: &[u8]| {
            let mut b = Vec::new();
            Envelope { kind, sender, t_send_ns }.write(&mut b, body);
            b
        };
        let hello = Hello { present: RoleSet(4), ready: true, echo_t_ns: 0, held_ns: 0 };
        let msg = Kind::Message(TopicKind::Command);
        assert_eq!(end.receive(&sample([2; 16], msg, 5, &[7]), 10), None, "a message makes no peer");
        assert_eq!(end.receive(&sample([1; 16], Kind::Hello, 5, &hello.body()), 10), None, "our own");
        assert_eq!(end.receive(b"junk", 10), None);
        assert_eq!(
            end.receive(&sample([2; 16], Kind::Hello, 500, &hello.body()), 1_000),
            Some(Received::Hello(hello))
        );
        assert_eq!(end.echo(1_300), (500, 300));
        let bytes = sample([2; 16], msg, 900, &[7]);
        let got = end.receive(&bytes, 1_400);
        assert_eq!(
            got,
            Some(Received::Message {
                topic: TopicKind::Command,
                body: &[7],
                t_send_ns: 900,
                sender: [2; 16]
            })
        );
        assert_eq!(end.receive(&sample([3; 16], msg, 900, &[7]), 1_500), None, "not the peer");
        assert_eq!((end.undecodable, end.peer().foreign(), end.peer().changes()), (1, 2, 1));
        assert!(end.connected(1_500) && !end.connected(1_400 + S));
    }

    #[test]
    fn the_round_trip_leaves_out_the_time_the_peer_held_the_hello() {
        let h = Hello { present: RoleSet(1), ready: true, echo_t_ns: 1_000, held_ns: 300 };
        assert_eq!(h.round_trip_ns(1_500), Some(200));
        assert_eq!(Hello { echo_t_ns: 0, ..h }.round_trip_ns(1_500), None);
    }
}
