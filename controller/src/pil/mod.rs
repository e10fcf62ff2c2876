//! The controller node served over a byte link: processor-in-the-loop. The target (a
//! microcontroller, `firmware/`) runs a [`Server`]; the host's driver, in the controller
//! role's process, makes the same calls on it that the iceoryx2 driver makes on a
//! [`ControllerNode`] of its own, each as one [`omnifuzz_link`] frame, and gets one
//! answer per call, in order. The calls carry the driver's clock, so the node on the
//! target decides on the host's time, as a node in the host's process would.
//!
//! What crosses the link:
//!
//! * [`kind::SETUP`] chunks, then [`kind::START`]: a [`Setup`] (postcard) — the two fuzzy
//!   systems parsed on the host, the robot, the law's settings, target, heading, rate and
//!   mode. The target builds its controller from it and answers [`kind::READY`] (with a
//!   reason if it refused).
//! * [`kind::CALL`]: one [`Call`] (`op` byte, then its fields); the messages in their
//!   wire forms ([`Wire`]), publishers as one-byte tags the host assigns (the node only
//!   compares them). Answered by one [`kind::ANSWER`] each, but [`Call::Poll`], which is
//!   answered by one frame per command and then one with the node's [`WakePlan`].
//!
//! ```
//! use omnifuzz_controller::pil::{Call, Server, kind};
//! let mut server = Server::new();
//! let mut said = Vec::new();
//! // No setup yet: a call is refused, not a panic.
//! let mut buf = [0u8; 256];
//! let n = Call::Poll { now_ns: 0 }.encode(&mut buf);
//! server.handle(kind::CALL, &buf[..n], &mut |k, p| said.push((k, p.to_vec())));
//! assert_eq!(said[0].0, kind::READY);
//! ```

use omnifuzz_common::intake::Origin;
use omnifuzz_common::messages::{ObstacleEstimate, SensorFrame, WheelCommand};
use omnifuzz_common::wire::Wire;

use crate::node::{ControllerNode, FrameIntake, WakePlan};

mod cost;
mod setup;
pub use cost::{CALIBRATION_INSTRUCTIONS, Cost};
pub use setup::Setup;

/// The link's frame kinds.
pub mod kind {
    /// Host → target: the next chunk of the [`super::Setup`].
    pub const SETUP: u8 = 1;
    /// Host → target: the setup is whole; build the node.
    pub const START: u8 = 2;
    /// Host → target: one [`super::Call`].
    pub const CALL: u8 = 3;
    /// Target → host: the answer to one call.
    pub const ANSWER: u8 = 4;
    /// Target → host: the node is built (empty payload), or why not (text).
    pub const READY: u8 = 5;
}

/// The most bytes a setup may take on the target.
pub const MAX_SETUP: usize = 16 * 1024;

/// One call on the node, as the driver makes it (see [`ControllerNode`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Call {
    /// `estimator_check_due(now)`; answered with one byte, 1 if due.
    Check {
        /// The driver's clock, ns.
        now_ns: u64,
    },
    /// `estimator_gone(gone)`; answered empty.
    Gone(bool),
    /// `follow_plant` of the publisher tagged so; answered empty.
    FollowPlant(u8),
    /// `follow_estimator` of the publisher tagged so; answered empty.
    FollowEstimator(u8),
    /// `on_frame`; answered with one byte, 1 if it ended the run.
    Frame {
        /// The publisher's tag.
        from: u8,
        /// When it arrived, ns.
        now_ns: u64,
        /// The frame.
        frame: SensorFrame,
    },
    /// `on_estimate`; answered empty.
    Estimate {
        /// The publisher's tag.
        from: u8,
        /// When it arrived, ns.
        now_ns: u64,
        /// The estimate.
        estimate: ObstacleEstimate,
    },
    /// `next_command(now)` until `None`, then `wake_plan(now)`: answered by one frame per
    /// command (`1`, its wire form) and a last one with the plan (`0`, deadline `u64`,
    /// listen-to-frames `u8`).
    Poll {
        /// The driver's clock, ns.
        now_ns: u64,
    },
    /// `counts()`; answered with its seven `u64`s in the order of `ReceiverCounts`.
    Counts,
    /// What the target measured of its own work: answered with a [`Cost`] (its four
    /// `u64`s), all 0 on a target without a clock.
    Cost,
}

/// Why bytes are not a call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CallError {
    /// An op byte no call has.
    #[error("no call with op {0}")]
    Op(u8),
    /// Fewer or more bytes than the call's.
    #[error("a call of op {op} takes {expected} bytes, got {got}")]
    Size {
        /// The op.
        op: u8,
        /// Its size.
        expected: usize,
        /// What came.
        got: usize,
    },
}

mod op {
    pub const CHECK: u8 = 1;
    pub const GONE: u8 = 2;
    pub const FOLLOW_PLANT: u8 = 3;
    pub const FOLLOW_ESTIMATOR: u8 = 4;
    pub const FRAME: u8 = 5;
    pub const ESTIMATE: u8 = 6;
    pub const POLL: u8 = 7;
    pub const COUNTS: u8 = 8;
    pub const COST: u8 = 9;
}

impl Call {
    /// Its name, for errors.
    pub fn name(&self) -> &'static str {
        match self {
            Call::Check { .. } => "check",
            Call::Gone(_) => "gone",
            Call::FollowPlant(_) => "follow-plant",
            Call::FollowEstimator(_) => "follow-estimator",
            Call::Frame { .. } => "frame",
            Call::Estimate { .. } => "estimate",
            Call::Poll { .. } => "poll",
            Call::Counts => "counts",
            Call::Cost => "cost",
        }
    }

    /// The most bytes a call takes (an estimate's).
    pub const MAX_SIZE: usize = 1 + 1 + 8 + ObstacleEstimate::WIRE_SIZE;

    /// Writes it into `out` (at least [`Call::MAX_SIZE`] bytes); returns its length.
    pub fn encode(&self, out: &mut [u8]) -> usize {
        let time = |out: &mut [u8], at: usize, t: u64| out[at..at + 8].copy_from_slice(&t.to_le_bytes());
        match *self {
            Call::Check { now_ns } => {
                out[0] = op::CHECK;
                time(out, 1, now_ns);
                9
            }
            Call::Gone(gone) => {
                out[..2].copy_from_slice(&[op::GONE, gone as u8]);
                2
            }
            Call::FollowPlant(tag) => {
                out[..2].copy_from_slice(&[op::FOLLOW_PLANT, tag]);
                2
            }
            Call::FollowEstimator(tag) => {
                out[..2].copy_from_slice(&[op::FOLLOW_ESTIMATOR, tag]);
                2
            }
            Call::Frame { from, now_ns, frame } => {
                out[..2].copy_from_slice(&[op::FRAME, from]);
                time(out, 2, now_ns);
                frame.encode(&mut out[10..10 + SensorFrame::WIRE_SIZE]);
                10 + SensorFrame::WIRE_SIZE
            }
            Call::Estimate { from, now_ns, estimate } => {
                out[..2].copy_from_slice(&[op::ESTIMATE, from]);
                time(out, 2, now_ns);
                estimate.encode(&mut out[10..10 + ObstacleEstimate::WIRE_SIZE]);
                10 + ObstacleEstimate::WIRE_SIZE
            }
            Call::Poll { now_ns } => {
                out[0] = op::POLL;
                time(out, 1, now_ns);
                9
            }
            Call::Counts => {
                out[0] = op::COUNTS;
                1
            }
            Call::Cost => {
                out[0] = op::COST;
                1
            }
        }
    }

    /// Reads one back.
    pub fn decode(b: &[u8]) -> Result<Call, CallError> {
        let Some(&code) = b.first() else { return Err(CallError::Op(0)) };
        let size = |expected: usize| {
            if b.len() == expected {
                Ok(())
            } else {
                Err(CallError::Size { op: code, expected, got: b.len() })
            }
        };
        let time = |at: usize| u64::from_le_bytes(b[at..at + 8].try_into().unwrap_or_default());
        let wire = |e| CallError::Size { op: code, expected: b.len(), got: e };
        Ok(match code {
            op::CHECK => {
                size(9)?;
                Call::Check { now_ns: time(1) }
            }
            op::GONE => {
                size(2)?;
                Call::Gone(b[1] != 0)
            }
            op::FOLLOW_PLANT => {
                size(2)?;
                Call::FollowPlant(b[1])
            }
            op::FOLLOW_ESTIMATOR => {
                size(2)?;
                Call::FollowEstimator(b[1])
            }
            op::FRAME => {
                size(10 + SensorFrame::WIRE_SIZE)?;
                let frame = SensorFrame::decode(&b[10..]).map_err(|_| wire(b.len()))?;
                Call::Frame { from: b[1], now_ns: time(2), frame }
            }
            op::ESTIMATE => {
                size(10 + ObstacleEstimate::WIRE_SIZE)?;
                let estimate = ObstacleEstimate::decode(&b[10..]).map_err(|_| wire(b.len()))?;
                Call::Estimate { from: b[1], now_ns: time(2), estimate }
            }
            op::POLL => {
                size(9)?;
                Call::Poll { now_ns: time(1) }
            }
            op::COUNTS => {
                size(1)?;
                Call::Counts
            }
            op::COST => {
                size(1)?;
                Call::Cost
            }
            other => return Err(CallError::Op(other)),
        })
    }
}

/// A publisher as the node on the target knows it: the host's tag for it. Tags are
/// distinct per publisher, and the node only ever compares publishers.
pub fn origin_of(tag: u8) -> Origin {
    Origin(u128::from(tag) + 1)
}

/// One answer to [`Call::Poll`], as the host reads it.
// By value, as the estimator's `EstimatorStep`: the crate builds without an allocator
// (no `Box` on the target), and boxing would allocate once per command on the host.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PollAnswer {
    /// A command, more to follow.
    Command(WheelCommand),
    /// The last: the node's wake plan.
    Plan(WakePlan),
}

impl PollAnswer {
    /// Reads one from an answer's payload.
    pub fn decode(b: &[u8]) -> Option<PollAnswer> {
        match b.first()? {
            1 => WheelCommand::decode(&b[1..]).ok().map(PollAnswer::Command),
            0 if b.len() == 10 => Some(PollAnswer::Plan(WakePlan {
                deadline_ns: u64::from_le_bytes(b[1..9].try_into().ok()?),
                listen_frames: b[9] != 0,
            })),
            _ => None,
        }
    }
}

/// The target's side: the node, built from the setup the host sends, answering calls.
pub struct Server {
    setup: [u8; MAX_SETUP],
    setup_len: usize,
    node: Option<ControllerNode>,
    /// The target's clock (a down-counter, as SysTick's, `mask` wide), if it has one.
    clock: Option<(fn() -> u32, u32)>,
    cost: Cost,
}

impl Default for Server {
    fn default() -> Self {
        Server::new()
    }
}

impl Server {
    /// A server waiting for its setup.
    pub const fn new() -> Server {
        Server {
            setup: [0; MAX_SETUP],
            setup_len: 0,
            node: None,
            clock: None,
            cost: Cost { steps: 0, ticks: 0, max_ticks: 0, calibration_ticks: 0 },
        }
    }

    /// A server that measures its steps with `clock`, a counter counting *down* and
    /// wrapping at `mask` (SysTick's 24 bits: `0xFF_FFFF`), which took
    /// `calibration_ticks` for [`CALIBRATION_INSTRUCTIONS`] instructions.
    pub const fn with_clock(clock: fn() -> u32, mask: u32, calibration_ticks: u64) -> Server {
        let mut s = Server::new();
        s.clock = Some((clock, mask));
        s.cost.calibration_ticks = calibration_ticks;
        s
    }

    /// Whether the node is built.
    pub fn ready(&self) -> bool {
        self.node.is_some()
    }

    /// Handles one frame of `kind` from the host; every frame it answers goes to
    /// `say(kind, payload)`, in order.
    pub fn handle(&mut self, kind: u8, payload: &[u8], say: &mut dyn FnMut(u8, &[u8])) {
        match kind {
            kind::SETUP => {
                // A setup again (the host restarted): it starts over.
                if self.node.is_some() {
                    self.node = None;
                    self.setup_len = 0;
                }
                let end = self.setup_len + payload.len();
                if end > MAX_SETUP {
                    self.setup_len = MAX_SETUP + 1;
                } else {
                    self.setup[self.setup_len..end].copy_from_slice(payload);
                    self.setup_len = end;
                }
            }
            kind::START => {
                let built = if self.setup_len > MAX_SETUP {
                    Err("the setup is larger than the target keeps")
                } else {
                    postcard::from_bytes::<Setup>(&self.setup[..self.setup_len])
                        .map_err(|_| "the setup does not decode")
                        .and_then(|s| s.build())
                };
                self.setup_len = 0;
                match built {
                    Ok(node) => {
                        self.node = Some(node);
                        say(kind::READY, &[]);
                    }
                    Err(why) => {
                        self.node = None;
                        say(kind::READY, why.as_bytes());
                    }
                }
            }
            kind::CALL => {
                let Some(node) = &mut self.node else {
                    say(kind::READY, b"no setup yet");
                    return;
                };
                match Call::decode(payload) {
                    Ok(Call::Cost) => say(kind::ANSWER, &self.cost.encode()),
                    Ok(call @ Call::Poll { .. }) => {
                        // Timed from the poll's arrival to its first answer: the step,
                        // not the link (the answers' bytes are sent inside `say`).
                        let (clock, cost) = (self.clock, &mut self.cost);
                        let t0 = clock.map(|(read, _)| read());
                        let mut first = true;
                        serve(node, call, &mut |k, p| {
                            if first
                                && p.first() == Some(&1)
                                && let (Some((read, mask)), Some(t0)) = (clock, t0)
                            {
                                let ticks = u64::from(t0.wrapping_sub(read()) & mask);
                                cost.steps += 1;
                                cost.ticks += ticks;
                                cost.max_ticks = cost.max_ticks.max(ticks);
                            }
                            first = false;
                            say(k, p)
                        });
                    }
                    Ok(call) => serve(node, call, say),
                    Err(_) => say(kind::ANSWER, &[0xFF]),
                }
            }
            _ => {}
        }
    }
}

/// Makes `call` on `node`, answering through `say`.
pub fn serve(node: &mut ControllerNode, call: Call, say: &mut dyn FnMut(u8, &[u8])) {
    match call {
        Call::Check { now_ns } => say(kind::ANSWER, &[node.estimator_check_due(now_ns) as u8]),
        Call::Gone(gone) => {
            node.estimator_gone(gone);
            say(kind::ANSWER, &[]);
        }
        Call::FollowPlant(tag) => {
            node.follow_plant(origin_of(tag));
            say(kind::ANSWER, &[]);
        }
        Call::FollowEstimator(tag) => {
            node.follow_estimator(origin_of(tag));
            say(kind::ANSWER, &[]);
        }
        Call::Frame { from, now_ns, frame } => {
            let ended = node.on_frame(&frame, origin_of(from), now_ns) == FrameIntake::EndOfRun;
            say(kind::ANSWER, &[ended as u8]);
        }
        Call::Estimate { from, now_ns, estimate } => {
            node.on_estimate(&estimate, origin_of(from), now_ns);
            say(kind::ANSWER, &[]);
        }
        Call::Poll { now_ns } => {
            let mut out = [0u8; 1 + WheelCommand::WIRE_SIZE];
            while let Some(command) = node.next_command(now_ns) {
                out[0] = 1;
                command.encode(&mut out[1..]);
                say(kind::ANSWER, &out);
            }
            let plan = node.wake_plan(now_ns);
            out[0] = 0;
            out[1..9].copy_from_slice(&plan.deadline_ns.to_le_bytes());
            out[9] = plan.listen_frames as u8;
            say(kind::ANSWER, &out[..10]);
        }
        // Answered by the server, which keeps the measure.
        Call::Cost => say(kind::ANSWER, &Cost::default().encode()),
        Call::Counts => {
            let c = node.counts();
            let mut out = [0u8; 56];
            for (k, v) in
                [c.processed, c.degraded, c.rejected, c.foreign, c.malformed, c.resets, c.misstamped]
                    .iter()
                    .enumerate()
            {
                out[8 * k..8 * k + 8].copy_from_slice(&v.to_le_bytes());
            }
            say(kind::ANSWER, &out);
        }
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use crate::Controller;
    use omnifuzz_common::messages::TrackStatus;
    use omnifuzz_common::scenario::Scenario;

    use super::*;

    const PERIOD_NS: u64 = 1_000_000;
    const PLANT: u8 = 1;
    const ESTIMATOR: u8 = 2;
    const STRANGER: u8 = 3;

    fn case_a() -> Scenario {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/case-a.toml");
        Scenario::from_file(&path).unwrap()
    }

    /// Everything a handling said.
    fn call(server: &mut Server, kind: u8, payload: &[u8]) -> Vec<(u8, Vec<u8>)> {
        let mut said = Vec::new();
        server.handle(kind, payload, &mut |k, p| said.push((k, p.to_vec())));
        said
    }

    /// A server given `setup` in chunks of at most 250 bytes, then started.
    fn started(setup: &Setup) -> Box<Server> {
        let mut buf = vec![0u8; 64 * 1024];
        let bytes = postcard::to_slice(setup, &mut buf).unwrap();
        assert!(bytes.len() <= MAX_SETUP, "a setup of {} bytes", bytes.len());
        let mut server = Box::new(Server::new());
        for chunk in bytes.chunks(250) {
            assert_eq!(call(&mut server, kind::SETUP, chunk), []);
        }
        assert!(!server.ready());
        assert_eq!(call(&mut server, kind::START, &[]), [(kind::READY, vec![])]);
        assert!(server.ready());
        server
    }

    fn frame(k: u64) -> SensorFrame {
        let t = k as f64 * 1e-3;
        SensorFrame {
            epoch: 1,
            cycle: k,
            t_sensor_ns: k * PERIOD_NS,
            sim_time: t,
            robot: [6.0 + 0.1 * t, 10.0 - 0.5 * t, 0.02 * t, 0.1, -0.5, 0.02],
            target: [7.2, 0.8],
            ..Default::default()
        }
    }

    fn estimate(k: u64) -> ObstacleEstimate {
        let phase = 3.0 + 0.35 * k as f64 * 1e-3;
        let (s, c) = (phase.sin(), phase.cos());
        let mut covariance = [0.0; 16];
        for i in 0..4 {
            covariance[5 * i] = 0.01;
        }
        ObstacleEstimate {
            epoch: 1,
            cycle: k,
            t_sensor_ns: k * PERIOD_NS,
            t_estimate_ns: k * PERIOD_NS + 200_000,
            status: TrackStatus::Tracking.to_wire(),
            state: [6.6 + 1.5 * c, -0.525 * s, 5.5 + 1.5 * s, 0.525 * c],
            covariance,
            nis: 0.5,
            ..Default::default()
        }
    }

    /// The calls of ~200 cycles: a robot on its way, the estimate of each cycle (but a gap
    /// of them, so the node coasts), a stranger's frame, a poll per cycle and between.
    fn calls() -> Vec<Call> {
        let mut calls = vec![Call::FollowPlant(PLANT), Call::FollowEstimator(ESTIMATOR)];
        for k in 0..200 {
            let now = k * PERIOD_NS;
            calls.push(Call::Check { now_ns: now });
            calls.push(Call::Gone(false));
            calls.push(Call::Frame { from: PLANT, now_ns: now + 10_000, frame: frame(k) });
            if k == 50 {
                calls.push(Call::Frame { from: STRANGER, now_ns: now + 20_000, frame: frame(k + 1) });
            }
            calls.push(Call::Poll { now_ns: now + 30_000 });
            if !(120..140).contains(&k) {
                calls.push(Call::Estimate { from: ESTIMATOR, now_ns: now + 200_000, estimate: estimate(k) });
            }
            calls.push(Call::Poll { now_ns: now + 210_000 });
            calls.push(Call::Poll { now_ns: now + 900_000 });
        }
        calls.push(Call::Counts);
        calls
    }

    /// What a node in the host's process answers to `call`: the same methods, the answers
    /// written out by hand (not through [`serve`]).
    fn direct(node: &mut ControllerNode, call: Call, commands: &mut Vec<WheelCommand>) -> Vec<Vec<u8>> {
        match call {
            Call::Check { now_ns } => vec![vec![node.estimator_check_due(now_ns) as u8]],
            Call::Gone(gone) => {
                node.estimator_gone(gone);
                vec![vec![]]
            }
            Call::FollowPlant(tag) => {
                node.follow_plant(origin_of(tag));
                vec![vec![]]
            }
            Call::FollowEstimator(tag) => {
                node.follow_estimator(origin_of(tag));
                vec![vec![]]
            }
            Call::Frame { from, now_ns, frame } => {
                vec![vec![(node.on_frame(&frame, origin_of(from), now_ns) == FrameIntake::EndOfRun) as u8]]
            }
            Call::Estimate { from, now_ns, estimate } => {
                node.on_estimate(&estimate, origin_of(from), now_ns);
                vec![vec![]]
            }
            Call::Poll { now_ns } => {
                let mut said = Vec::new();
                while let Some(c) = node.next_command(now_ns) {
                    let mut b = vec![0u8; 1 + WheelCommand::WIRE_SIZE];
                    b[0] = 1;
                    c.encode(&mut b[1..]);
                    said.push(b);
                    commands.push(c);
                }
                let plan = node.wake_plan(now_ns);
                let mut b = vec![0];
                b.extend_from_slice(&plan.deadline_ns.to_le_bytes());
                b.push(plan.listen_frames as u8);
                said.push(b);
                said
            }
            Call::Cost => vec![Cost::default().encode().to_vec()],
            Call::Counts => {
                let c = node.counts();
                let all =
                    [c.processed, c.degraded, c.rejected, c.foreign, c.malformed, c.resets, c.misstamped];
                vec![all.iter().flat_map(|v| v.to_le_bytes()).collect()]
            }
        }
    }

    #[test]
    fn the_served_node_answers_bit_for_bit_as_the_host_s_own() {
        let s = case_a();
        let mut server = started(&Setup::of(&s, false).unwrap());
        let mut node = ControllerNode::new(Controller::from_scenario(&s).unwrap(), s.rate_hz);
        node.set_lockstep(false);
        let (mut commands, mut served) = (Vec::new(), 0);
        let mut buf = [0u8; Call::MAX_SIZE];
        for c in calls() {
            let n = c.encode(&mut buf);
            let said = call(&mut server, kind::CALL, &buf[..n]);
            let expected = direct(&mut node, c, &mut commands);
            assert!(said.iter().all(|(k, _)| *k == kind::ANSWER), "{c:?}: {said:?}");
            let said: Vec<Vec<u8>> = said.into_iter().map(|(_, p)| p).collect();
            assert_eq!(said, expected, "{c:?}");
            if let Call::Poll { .. } = c {
                for (p, e) in said.iter().zip(&expected) {
                    match PollAnswer::decode(p) {
                        Some(PollAnswer::Command(got)) => {
                            let want = WheelCommand::decode(&e[1..]).unwrap();
                            assert_eq!(got.torques.map(f64::to_bits), want.torques.map(f64::to_bits));
                            served += 1;
                        }
                        Some(PollAnswer::Plan(plan)) => assert_eq!(
                            plan,
                            node.wake_plan(match c {
                                Call::Poll { now_ns } => now_ns,
                                _ => unreachable!(),
                            })
                        ),
                        None => panic!("{c:?}: an answer {p:?} that is no poll answer"),
                    }
                }
            }
        }
        // A command per cycle but the gap's first three (their estimates were not yet overdue
        // when the next frame superseded them), the rest of the gap's made without one.
        let unanswered: Vec<u64> = (0..200).filter(|k| !commands.iter().any(|c| c.cycle == *k)).collect();
        assert_eq!((commands.len(), served, unanswered), (197, 197, vec![120, 121, 122]));
        assert!(commands.iter().any(|c| c.flags.contains(omnifuzz_common::messages::CommandFlags::COASTING)));
        let counts = node.counts();
        assert!(counts.foreign >= 1 && counts.degraded >= 1, "{counts:?}");
    }

    #[test]
    fn every_call_reads_back_as_written() {
        let calls = [
            Call::Check { now_ns: 0x0102_0304_0506_0708 },
            Call::Gone(true),
            Call::Gone(false),
            Call::FollowPlant(7),
            Call::FollowEstimator(255),
            Call::Frame { from: 9, now_ns: u64::MAX, frame: frame(17) },
            Call::Estimate { from: 4, now_ns: 12_345, estimate: estimate(17) },
            Call::Poll { now_ns: 1 },
            Call::Counts,
        ];
        let mut buf = [0u8; Call::MAX_SIZE];
        for c in calls {
            let n = c.encode(&mut buf);
            assert_eq!(Call::decode(&buf[..n]), Ok(c));
            // One byte short is refused.
            assert!(Call::decode(&buf[..n - 1]).is_err(), "{c:?}");
        }
    }

    #[test]
    fn a_garbled_call_is_answered_ff_and_one_before_setup_with_a_reason() {
        let mut buf = [0u8; Call::MAX_SIZE];
        let n = Call::Poll { now_ns: 5 }.encode(&mut buf);
        let mut fresh = Server::new();
        let said = call(&mut fresh, kind::CALL, &buf[..n]);
        assert_eq!(said.len(), 1);
        assert_eq!(said[0].0, kind::READY);
        assert!(!said[0].1.is_empty(), "a reason");
        // A setup that does not decode is refused with a reason, not built.
        assert_eq!(call(&mut fresh, kind::SETUP, &[0xFF; 3]), []);
        let said = call(&mut fresh, kind::START, &[]);
        assert!(said.len() == 1 && said[0].0 == kind::READY && !said[0].1.is_empty(), "{said:?}");
        assert!(!fresh.ready());

        let mut server = started(&Setup::of(&case_a(), false).unwrap());
        for garbled in [&[][..], &[0][..], &[99, 1, 2][..], &buf[..n - 1], &[op::FRAME; 12][..]] {
            assert_eq!(call(&mut server, kind::CALL, garbled), [(kind::ANSWER, vec![0xFF])], "{garbled:?}");
        }
        // It still serves.
        let said = call(&mut server, kind::CALL, &buf[..n]);
        assert!(matches!(PollAnswer::decode(&said[0].1), Some(PollAnswer::Plan(_))), "{said:?}");
    }
}
