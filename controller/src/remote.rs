//! The host's side of processor-in-the-loop: a [`RemoteNode`] makes the driver's calls on
//! the [`crate::pil::Server`] at the far end of a byte link (the UART of a board, QEMU's
//! serial socket) and reads its answers, so the driver loop that drives a
//! [`ControllerNode`](crate::ControllerNode) in this process drives the one on the target
//! the same way (see [`crate::process::DrivenNode`]).
//!
//! Publishers: the node on the target knows them by one-byte tags. The host keeps which
//! publisher each stream follows (only `follow_*` changes that, on either side), and tags
//! a message with its stream owner's tag or with 0, "not the owner": the node only ever
//! asks whether a message comes from its owner, and so answers exactly as it would here.
//! A message that is not the owner's changes nothing in the node but its counts (see
//! `Intake::admit`), so it never crosses the link: the host counts it and adds it to the
//! target's counts. A flood of forged messages costs the link nothing, and the owner's
//! frames do not queue behind it.
//!
//! The link is trusted to deliver in order or not at all: every answer frame's checksum is
//! checked and a frame refused is counted ([`RemoteNode::link_counts`]); a refused or lost
//! answer is noticed (the sender's sequence numbers have a gap, or none comes within the
//! timeout) and ends the run with an error. The target's state after a lost frame is not
//! known, so nothing is retried: the supervisor restarts the role, target and all.
//!
//! ```
//! use omnifuzz_controller::pil::Server;
//! use omnifuzz_controller::remote::{Loopback, RemoteNode};
//! // Over an in-memory link to a server in this process, no setup yet: refused, not hung.
//! let link = Loopback::new(Box::new(Server::new()));
//! let mut node = RemoteNode::new(link, false);
//! let err = node.counts().unwrap_err();
//! assert!(err.to_string().contains("no setup"), "{err}");
//! ```

use std::collections::VecDeque;
use std::io::{self, Read, Write};

use omnifuzz_common::counts::ReceiverCounts;
use omnifuzz_common::intake::Origin;
use omnifuzz_common::messages::{ObstacleEstimate, SensorFrame, WheelCommand};
use omnifuzz_link::{Counts, Decoder, MAX_FRAME, MAX_PAYLOAD, encode};

use crate::node::{FrameIntake, WakePlan};
use crate::pil::{Call, Cost, PollAnswer, Server, Setup, kind};

/// Why a call on the target failed.
#[derive(Debug, thiserror::Error)]
pub enum RemoteError {
    /// The link itself failed (closed, timed out).
    #[error("the link to the target: {0}")]
    Io(#[from] io::Error),
    /// The target closed the link.
    #[error("the target closed the link")]
    Closed,
    /// The target's answers skipped a frame: one was lost or refused on the way.
    #[error(
        "an answer from the target was lost (its frame {got} came after {expected_before}; {rejected} refused by the checksum so far)"
    )]
    Lost {
        /// The sequence number expected.
        expected_before: u16,
        /// The one that came.
        got: u16,
        /// Frames refused so far.
        rejected: u64,
    },
    /// The target refused: no setup, or the setup did not build (its reason).
    #[error("the target refused: {0}")]
    Refused(String),
    /// The target said it could not read a call (it came garbled).
    #[error("the target could not read a {0} call")]
    Garbled(&'static str),
    /// The answer is not what the call is answered with.
    #[error("the target answered a {call} call with {answer:?}")]
    Unexpected {
        /// The call's name.
        call: &'static str,
        /// The answer's bytes.
        answer: Vec<u8>,
    },
    /// The setup does not fit the target's buffer, or does not serialize.
    #[error("the setup cannot be sent: {0}")]
    Setup(String),
}

/// The host's stand-in for the node on the target.
pub struct RemoteNode<L> {
    link: L,
    lockstep: bool,
    decoder: Decoder,
    /// Our next frame's sequence number.
    seq: u16,
    /// The target's next frame's, once one has been seen.
    their_seq: Option<u16>,
    /// Bytes read but not yet decoded.
    pending: VecDeque<u8>,
    /// The stream owners, as the node follows them, and the tags it knows them by.
    plant: Option<(Origin, u8)>,
    estimator: Option<(Origin, u8)>,
    next_tag: u8,
    /// Commands the last poll answered, not yet handed out.
    commands: VecDeque<WheelCommand>,
    /// The last poll's plan, until the driver's next `wake_plan` (nothing changed since).
    plan: Option<WakePlan>,
    calls: u64,
    /// Messages not from their stream's owner, counted here and never sent.
    foreign: u64,
    /// Per kind of call: how many, and their round trips' sum, ns.
    round_trips: [(&'static str, (u64, u64)); 4],
}

impl<L: Read + Write> RemoteNode<L> {
    /// A stand-in speaking over `link`, for a loop in lockstep or not (as the target's node
    /// is set up: lockstep's estimator checks are the only calls it needs that realtime
    /// does not).
    pub fn new(link: L, lockstep: bool) -> RemoteNode<L> {
        RemoteNode {
            link,
            lockstep,
            decoder: Decoder::new(),
            seq: 0,
            their_seq: None,
            pending: VecDeque::new(),
            plant: None,
            estimator: None,
            next_tag: 1,
            commands: VecDeque::new(),
            plan: None,
            calls: 0,
            foreign: 0,
            round_trips: [("frame", (0, 0)), ("estimate", (0, 0)), ("poll", (0, 0)), ("other", (0, 0))],
        }
    }

    /// Sends `setup` and waits for the target to build its node from it.
    pub fn start(&mut self, setup: &Setup) -> Result<(), RemoteError> {
        let mut buf = vec![0u8; crate::pil::MAX_SETUP];
        let bytes = postcard::to_slice(setup, &mut buf).map_err(|e| RemoteError::Setup(e.to_string()))?;
        for chunk in bytes.chunks(MAX_PAYLOAD) {
            self.send(kind::SETUP, chunk)?;
        }
        self.send(kind::START, &[])?;
        let (k, payload) = self.receive()?;
        match (k, payload.is_empty()) {
            (kind::READY, true) => Ok(()),
            (kind::READY, false) => Err(RemoteError::Refused(String::from_utf8_lossy(&payload).into_owned())),
            _ => Err(RemoteError::Unexpected { call: "start", answer: payload }),
        }
    }

    /// What the link's decoder has seen of the target's frames (refusals counted).
    pub fn link_counts(&self) -> Counts {
        self.decoder.counts()
    }

    /// Calls made on the target so far.
    pub fn calls(&self) -> u64 {
        self.calls
    }

    /// The link, to inspect or close.
    pub fn link_mut(&mut self) -> &mut L {
        &mut self.link
    }

    fn send(&mut self, k: u8, payload: &[u8]) -> Result<(), RemoteError> {
        let mut out = [0u8; MAX_FRAME];
        let n = encode(k, self.seq, payload, &mut out).map_err(|e| RemoteError::Setup(format!("{e:?}")))?;
        self.seq = self.seq.wrapping_add(1);
        self.link.write_all(&out[..n])?;
        self.link.flush()?;
        Ok(())
    }

    /// The target's next frame whose checksum holds, as `(kind, payload)`.
    fn receive(&mut self) -> Result<(u8, Vec<u8>), RemoteError> {
        loop {
            while let Some(byte) = self.pending.pop_front() {
                let Some(Ok(frame)) = self.decoder.push(byte) else { continue };
                let (k, seq, payload) = (frame.kind, frame.seq, frame.payload.to_vec());
                if let Some(expected) = self.their_seq
                    && seq != expected
                {
                    let rejected = self.decoder.counts().rejected();
                    return Err(RemoteError::Lost { expected_before: expected, got: seq, rejected });
                }
                self.their_seq = Some(seq.wrapping_add(1));
                if k == kind::READY && !payload.is_empty() {
                    return Err(RemoteError::Refused(String::from_utf8_lossy(&payload).into_owned()));
                }
                return Ok((k, payload));
            }
            let mut buf = [0u8; 512];
            match self.link.read(&mut buf) {
                Ok(0) => return Err(RemoteError::Closed),
                Ok(n) => self.pending.extend(&buf[..n]),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e.into()),
            }
        }
    }

    /// Makes `call` and reads its (first) answer.
    fn call(&mut self, call: Call) -> Result<Vec<u8>, RemoteError> {
        let mut buf = [0u8; Call::MAX_SIZE];
        let n = call.encode(&mut buf);
        let t0 = std::time::Instant::now();
        self.send(kind::CALL, &buf[..n])?;
        self.calls += 1;
        let answer = self.answer(call);
        let k = match call {
            Call::Frame { .. } => 0,
            Call::Estimate { .. } => 1,
            Call::Poll { .. } => 2,
            _ => 3,
        };
        let (count, ns) = &mut self.round_trips[k].1;
        *count += 1;
        *ns += t0.elapsed().as_nanos() as u64;
        answer
    }

    fn answer(&mut self, call: Call) -> Result<Vec<u8>, RemoteError> {
        match self.receive()? {
            (kind::ANSWER, a) if a == [0xFF] => Err(RemoteError::Garbled(call.name())),
            (kind::ANSWER, a) => Ok(a),
            (_, answer) => Err(RemoteError::Unexpected { call: call.name(), answer }),
        }
    }

    /// Makes `call`, expecting an empty answer. Anything but a poll may change what the
    /// node would plan, so the last poll's plan is dropped.
    fn call_empty(&mut self, call: Call) -> Result<(), RemoteError> {
        self.plan = None;
        match self.call(call)? {
            a if a.is_empty() => Ok(()),
            answer => Err(RemoteError::Unexpected { call: call.name(), answer }),
        }
    }

    fn call_flag(&mut self, call: Call) -> Result<bool, RemoteError> {
        self.plan = None;
        match self.call(call)?.as_slice() {
            [b @ (0 | 1)] => Ok(*b == 1),
            answer => Err(RemoteError::Unexpected { call: call.name(), answer: answer.to_vec() }),
        }
    }

    /// `next_command(now)` until `None` and `wake_plan(now)` on the target, in one call.
    fn poll(&mut self, now_ns: u64) -> Result<(), RemoteError> {
        let call = Call::Poll { now_ns };
        let mut answer = self.call(call)?;
        loop {
            match PollAnswer::decode(&answer) {
                Some(PollAnswer::Command(c)) => self.commands.push_back(c),
                Some(PollAnswer::Plan(p)) => {
                    self.plan = Some(p);
                    return Ok(());
                }
                None => return Err(RemoteError::Unexpected { call: call.name(), answer }),
            }
            answer = self.answer(call)?;
        }
    }

    fn tag(&mut self) -> u8 {
        // Never 0 ("not the owner") and never the other stream's owner's: the two owners'
        // tags differ, whatever the number of restarts.
        let taken = [self.plant.map(|p| p.1), self.estimator.map(|e| e.1)];
        loop {
            let t = self.next_tag;
            self.next_tag = self.next_tag.wrapping_add(1);
            if t != 0 && !taken.contains(&Some(t)) {
                return t;
            }
        }
    }

    /// See [`crate::ControllerNode::estimator_check_due`]. Realtime never has one due,
    /// so only lockstep asks the target.
    pub fn estimator_check_due(&mut self, now_ns: u64) -> Result<bool, RemoteError> {
        if !self.lockstep {
            return Ok(false);
        }
        self.call_flag(Call::Check { now_ns })
    }

    /// See [`crate::ControllerNode::estimator_gone`].
    pub fn estimator_gone(&mut self, gone: bool) -> Result<(), RemoteError> {
        self.call_empty(Call::Gone(gone))
    }

    /// See [`crate::ControllerNode::follow_plant`].
    pub fn follow_plant(&mut self, plant: Origin) -> Result<(), RemoteError> {
        self.plant = None;
        let tag = self.tag();
        self.call_empty(Call::FollowPlant(tag))?;
        self.plant = Some((plant, tag));
        Ok(())
    }

    /// See [`crate::ControllerNode::follow_estimator`].
    pub fn follow_estimator(&mut self, estimator: Origin) -> Result<(), RemoteError> {
        self.estimator = None;
        let tag = self.tag();
        self.call_empty(Call::FollowEstimator(tag))?;
        self.estimator = Some((estimator, tag));
        Ok(())
    }

    /// See [`crate::ControllerNode::owners`].
    pub fn owners(&self) -> (Option<Origin>, Option<Origin>) {
        (self.plant.map(|p| p.0), self.estimator.map(|e| e.0))
    }

    /// See [`crate::ControllerNode::on_frame`].
    pub fn on_frame(
        &mut self,
        frame: &SensorFrame,
        origin: Origin,
        now_ns: u64,
    ) -> Result<FrameIntake, RemoteError> {
        let Some(from) = self.plant.filter(|p| p.0 == origin).map(|p| p.1) else {
            self.foreign += 1;
            return Ok(FrameIntake::Taken);
        };
        let ended = self.call_flag(Call::Frame { from, now_ns, frame: *frame })?;
        Ok(if ended { FrameIntake::EndOfRun } else { FrameIntake::Taken })
    }

    /// See [`crate::ControllerNode::on_estimate`].
    pub fn on_estimate(
        &mut self,
        estimate: &ObstacleEstimate,
        origin: Origin,
        now_ns: u64,
    ) -> Result<(), RemoteError> {
        let Some(from) = self.estimator.filter(|e| e.0 == origin).map(|e| e.1) else {
            self.foreign += 1;
            return Ok(());
        };
        self.call_empty(Call::Estimate { from, now_ns, estimate: *estimate })
    }

    /// See [`crate::ControllerNode::next_command`]: the first call after anything else
    /// polls the target, which answers every command due at once; they are handed out one
    /// by one, then `None` until the next [`RemoteNode::wake_plan`].
    pub fn next_command(&mut self, now_ns: u64) -> Result<Option<WheelCommand>, RemoteError> {
        if self.commands.is_empty() && self.plan.is_none() {
            self.poll(now_ns)?;
        }
        Ok(self.commands.pop_front())
    }

    /// See [`crate::ControllerNode::wake_plan`]: the plan of the poll that answered the
    /// last commands, if nothing happened since (the driver's loop asks right after them),
    /// else the target's plan now.
    pub fn wake_plan(&mut self, now_ns: u64) -> Result<WakePlan, RemoteError> {
        if self.plan.is_none() {
            self.poll(now_ns)?;
        }
        if !self.commands.is_empty() {
            // Commands came due since the last look: hand them out at once.
            return Ok(WakePlan { deadline_ns: now_ns, listen_frames: true });
        }
        Ok(self.plan.take().unwrap_or(WakePlan { deadline_ns: now_ns, listen_frames: true }))
    }

    /// What the target measured of its steps ([`crate::pil::Cost`]).
    pub fn cost(&mut self) -> Result<Cost, RemoteError> {
        let call = Call::Cost;
        let a = self.call(call)?;
        Cost::decode(&a).ok_or(RemoteError::Unexpected { call: call.name(), answer: a })
    }

    /// Each kind of call's count and mean round trip so far, µs.
    pub fn round_trips(&self) -> impl Iterator<Item = (&'static str, u64, f64)> + '_ {
        self.round_trips
            .iter()
            .filter(|(_, (n, _))| *n > 0)
            .map(|(name, (n, ns))| (*name, *n, *ns as f64 / *n as f64 / 1e3))
    }

    /// See [`crate::ControllerNode::counts`].
    pub fn counts(&mut self) -> Result<ReceiverCounts, RemoteError> {
        let call = Call::Counts;
        let a = self.call(call)?;
        if a.len() != 56 {
            return Err(RemoteError::Unexpected { call: call.name(), answer: a });
        }
        let v = |k: usize| u64::from_le_bytes(a[8 * k..8 * k + 8].try_into().unwrap_or_default());
        Ok(ReceiverCounts {
            processed: v(0),
            degraded: v(1),
            rejected: v(2) + self.foreign,
            foreign: v(3) + self.foreign,
            malformed: v(4),
            resets: v(5),
            misstamped: v(6),
        })
    }
}

/// A link to a [`Server`] in this process: what a call sends is served at once and its
/// answers read back, as over a wire (every byte through the link's encoding). For tests
/// and examples; `corrupt` flips bits on the way to see the checksum at work.
pub struct Loopback {
    server: Box<Server>,
    decoder: Decoder,
    inbound: VecDeque<u8>,
    seq: u16,
    /// Flip this bit mask into the next answer byte at this index, counted from now.
    pub corrupt: Option<(usize, u8)>,
}

impl Loopback {
    /// A link to `server`.
    pub fn new(server: Box<Server>) -> Loopback {
        Loopback { server, decoder: Decoder::new(), inbound: VecDeque::new(), seq: 0, corrupt: None }
    }
}

impl Write for Loopback {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        for &byte in buf {
            let Some(Ok(frame)) = self.decoder.push(byte) else { continue };
            let (k, payload) = (frame.kind, frame.payload.to_vec());
            let (seq, inbound) = (&mut self.seq, &mut self.inbound);
            self.server.handle(k, &payload, &mut |k, p| {
                let mut out = [0u8; MAX_FRAME];
                if let Ok(n) = encode(k, *seq, p, &mut out) {
                    *seq = seq.wrapping_add(1);
                    inbound.extend(&out[..n]);
                }
            });
        }
        if let Some((at, mask)) = self.corrupt
            && at < self.inbound.len()
        {
            self.inbound[at] ^= mask;
            self.corrupt = None;
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Read for Loopback {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        if self.inbound.is_empty() {
            // Nothing will come: a real link would time out here.
            return Err(io::Error::new(io::ErrorKind::TimedOut, "no answer"));
        }
        let n = buf.len().min(self.inbound.len());
        for (slot, byte) in buf.iter_mut().zip(self.inbound.drain(..n)) {
            *slot = byte;
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use omnifuzz_common::scenario::Scenario;

    use super::*;

    fn started(corrupt: Option<(usize, u8)>) -> RemoteNode<Loopback> {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/case-a.toml");
        let s = Scenario::from_file(&path).unwrap();
        let mut node = RemoteNode::new(Loopback::new(Box::default()), false);
        node.start(&Setup::of(&s, false).unwrap()).unwrap();
        node.link_mut().corrupt = corrupt;
        node
    }

    fn frame(k: u64) -> SensorFrame {
        SensorFrame {
            epoch: 1,
            cycle: k,
            t_sensor_ns: k * 1_000_000,
            sim_time: k as f64 * 1e-3,
            robot: [6.0, 10.0, 0.0, 0.0, 0.0, 0.0],
            target: [7.2, 0.8],
            ..Default::default()
        }
    }

    #[test]
    fn only_the_followed_publisher_s_frames_are_the_owner_s_on_the_target() {
        let mut node = started(None);
        let (plant, stranger) = (Origin(0xABCD_0000_0000_0001), Origin(0xABCD_0000_0000_0002));
        node.follow_plant(plant).unwrap();
        assert_eq!(node.owners(), (Some(plant), None));
        node.on_frame(&frame(0), plant, 10).unwrap();
        node.on_frame(&frame(1), stranger, 20).unwrap();
        // A restarted plant is a new publisher: followed, its old self is a stranger now.
        let restarted = Origin(0xABCD_0000_0000_0003);
        node.follow_plant(restarted).unwrap();
        node.on_frame(&frame(2), plant, 30).unwrap();
        node.on_frame(&frame(2), restarted, 40).unwrap();
        let counts = node.counts().unwrap();
        assert_eq!(counts.foreign, 2, "{counts:?}");
        assert_eq!(counts.rejected, 2, "{counts:?}");
    }

    #[test]
    fn a_stranger_s_messages_never_cross_the_link_and_are_counted_as_the_node_would() {
        let mut node = started(None);
        let (plant, estimator, stranger) = (Origin(11), Origin(12), Origin(13));
        node.follow_plant(plant).unwrap();
        node.follow_estimator(estimator).unwrap();
        let calls = node.calls();
        for k in 0..1000 {
            node.on_frame(&frame(k), stranger, 10 + k).unwrap();
            node.on_estimate(&ObstacleEstimate::default(), stranger, 10 + k).unwrap();
            // Before anyone is followed, everyone is a stranger: the estimator's stream here.
            node.on_frame(&frame(k), estimator, 10 + k).unwrap();
        }
        assert_eq!(node.calls(), calls, "a forged message made a call on the target");
        node.on_frame(&frame(0), plant, 2000).unwrap();
        assert_eq!(node.calls(), calls + 1);
        let counts = node.counts().unwrap();
        assert_eq!((counts.foreign, counts.rejected), (3000, 3000), "{counts:?}");
        // What a node in this process counts for the same messages.
        let s = Scenario::from_file(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/case-a.toml"),
        )
        .unwrap();
        let mut here = crate::ControllerNode::new(crate::Controller::from_scenario(&s).unwrap(), s.rate_hz);
        here.follow_plant(plant);
        here.follow_estimator(estimator);
        for k in 0..1000 {
            here.on_frame(&frame(k), stranger, 10 + k);
            here.on_estimate(&ObstacleEstimate::default(), stranger, 10 + k);
            here.on_frame(&frame(k), estimator, 10 + k);
        }
        here.on_frame(&frame(0), plant, 2000);
        let theirs = here.counts();
        assert_eq!((theirs.foreign, theirs.rejected), (counts.foreign, counts.rejected));
    }

    #[test]
    fn a_corrupted_answer_is_refused_by_the_checksum_counted_and_fails_the_call() {
        // The 6th byte of the next answer flipped: its CRC no longer holds.
        let mut node = started(None);
        node.follow_plant(Origin(1)).unwrap();
        node.link_mut().corrupt = Some((5, 0x20));
        let err = node.on_frame(&frame(0), Origin(1), 10).unwrap_err();
        assert!(matches!(err, RemoteError::Io(_)), "{err}");
        assert_eq!(node.link_counts().rejected(), 1);
        assert_eq!(node.link_counts().frames, 2, "only the setup's and the follow's answers came whole");
    }

    #[test]
    fn a_lost_answer_shows_as_a_gap_in_the_target_s_sequence() {
        let mut node = started(None);
        // The target's next frame is numbered as if one had been lost on the way.
        node.their_seq = node.their_seq.map(|s| s.wrapping_sub(1));
        let err = node.counts().unwrap_err();
        assert!(matches!(err, RemoteError::Lost { .. }), "{err}");
    }
}
