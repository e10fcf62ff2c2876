//! The loop's messages: the interface a foreign plant, estimator or controller implements.
//!
//! Every message is `#[repr(C)]`, `Copy`, fixed-size and pointer-free, so it travels through
//! iceoryx2 shared memory as it is. Each carries the layout [`VERSION`], the run's epoch
//! (set by the plant at start; a new epoch means a new run), the cycle `k` it answers, and
//! the CLOCK_MONOTONIC timestamps of the hops it has passed. `docs/protocol.md` documents
//! every field with its offset; a test pins the offsets, so changing a layout is a
//! deliberate act that bumps [`VERSION`] and the `type_name`s.
//!
//! Flags are typed bit sets over the wire's `u32` ([`FrameFlags`], [`EstimateFlags`],
//! [`CommandFlags`]): any bit pattern a foreign process writes is a valid value, and no
//! caller tests a raw bit. The track status stays a raw `u32` on the wire for the same
//! reason and is read through [`ObstacleEstimate::track_status`].
//!
//! Every message implements [`LoopMessage`]: its content check, epoch, cycle and the
//! timestamp its publisher stamps — what the intake and the transport need, written
//! once. Receivers drop (and count) anything whose `validate()` fails.
//!
//! ```
//! use omnifuzz_common::messages::{FrameFlags, LoopMessage, Reject, SensorFrame};
//! let mut f = SensorFrame { flags: FrameFlags::MEASUREMENT_VALID, ..Default::default() };
//! assert!(f.validate().is_ok() && f.flags.contains(FrameFlags::MEASUREMENT_VALID));
//! f.robot[0] = f64::NAN;
//! assert_eq!(f.validate(), Err(Reject::NotFinite));
//! ```

#[cfg(feature = "ipc")]
use iceoryx2::prelude::ZeroCopySend;

/// Layout version of every message.
pub const VERSION: u32 = 3;

/// Largest magnitude a position, velocity or torque may have (m, m/s, N·m): anything
/// beyond is a corrupt or hostile message, not physics.
pub const MAX_MAGNITUDE: f64 = 1.0e6;

/// A typed set of flag bits over a wire `u32`.
macro_rules! flag_set {
    ($(#[$doc:meta])* $name:ident { $($(#[$fdoc:meta])* $flag:ident = $bit:expr;)* }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
        #[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
        #[repr(C)]
        pub struct $name {
            /// The raw bits, as on the wire.
            pub bits: u32,
        }

        impl $name {
            $($(#[$fdoc])* pub const $flag: $name = $name { bits: $bit };)*
            /// No flag set.
            pub const NONE: $name = $name { bits: 0 };

            /// Whether every bit of `other` is set.
            pub const fn contains(self, other: $name) -> bool {
                self.bits & other.bits == other.bits
            }

            /// `self` with `other` set if `on`.
            #[must_use]
            pub const fn with(self, other: $name, on: bool) -> $name {
                if on { $name { bits: self.bits | other.bits } } else { self }
            }
        }

        impl core::ops::BitOr for $name {
            type Output = $name;
            fn bitor(self, rhs: $name) -> $name {
                $name { bits: self.bits | rhs.bits }
            }
        }

        impl core::ops::BitOrAssign for $name {
            fn bitor_assign(&mut self, rhs: $name) {
                self.bits |= rhs.bits;
            }
        }
    };
}

flag_set! {
    /// [`SensorFrame::flags`].
    FrameFlags {
        /// The pixel measurement is valid.
        MEASUREMENT_VALID = 1;
        /// The run is over; receivers exit.
        END_OF_RUN = 2;
        /// The plant skipped the periods before this frame (it woke a period or more late;
        /// the cycle numbers jump): predict through the gap, don't reset.
        AFTER_SKIP = 4;
    }
}

flag_set! {
    /// [`ObstacleEstimate::flags`].
    EstimateFlags {
        /// This frame's measurement was fused.
        FUSED = 1;
        /// This frame's measurement was refused by the gate.
        GATED = 2;
    }
}

flag_set! {
    /// [`WheelCommand::flags`].
    CommandFlags {
        /// The torques were scaled down to the actuator limit.
        SATURATED = 1;
        /// A fuzzy system fired no rule.
        FIS_DEFAULTED = 2;
        /// No fresh estimate; the obstacle was coasted on the last one.
        COASTING = 4;
        /// The estimate is too old; the command brings the robot to rest.
        STOPPING = 8;
    }
}

/// How much the estimator knows of the obstacle (`ObstacleEstimate::status` on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
pub enum TrackStatus {
    /// No measurement yet (or the track was reset): the state means nothing.
    #[default]
    Uninitialized = 0,
    /// The last frame's measurement was fused.
    Tracking = 1,
    /// Predicting without fused measurements, for at most `lost_after_s`.
    Coasting = 2,
    /// Coasted too long: the next valid frame re-initializes the track.
    Lost = 3,
}

impl TrackStatus {
    /// Every status, in wire order.
    pub const ALL: [TrackStatus; 4] =
        [TrackStatus::Uninitialized, TrackStatus::Tracking, TrackStatus::Coasting, TrackStatus::Lost];

    /// The status a wire value stands for, if any.
    pub fn from_wire(v: u32) -> Option<TrackStatus> {
        TrackStatus::ALL.get(v as usize).copied()
    }

    /// Its wire value.
    pub fn to_wire(self) -> u32 {
        self as u32
    }

    /// Its name in logs and CSV files.
    pub fn name(self) -> &'static str {
        match self {
            TrackStatus::Uninitialized => "uninitialized",
            TrackStatus::Tracking => "tracking",
            TrackStatus::Coasting => "coasting",
            TrackStatus::Lost => "lost",
        }
    }

    /// The status a name stands for (the inverse of [`TrackStatus::name`]).
    pub fn from_name(name: &str) -> Option<TrackStatus> {
        TrackStatus::ALL.into_iter().find(|s| s.name() == name)
    }

    /// Whether the state means anything (a position, current or last known).
    pub fn has_estimate(self) -> bool {
        !matches!(self, TrackStatus::Uninitialized)
    }

    /// Whether the state is the obstacle's *current* position: tracking, or coasting on
    /// the motion model for less than `lost_after_s`. This is what the controller avoids.
    /// A lost track is not: its position is where the obstacle was last seen, a second or
    /// more ago, and steering round that ghost costs detours (and can steer the robot into
    /// the real obstacle). The camera sees the whole arena, so in practice a track is lost
    /// when the obstacle has left the field of view — far from anywhere the robot goes.
    pub fn is_current(self) -> bool {
        matches!(self, TrackStatus::Tracking | TrackStatus::Coasting)
    }
}

/// Plant → estimator and controller, once per cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("omnifuzz.SensorFrame.v3"))]
#[repr(C)]
pub struct SensorFrame {
    /// [`VERSION`].
    pub version: u32,
    /// What the frame carries and announces.
    pub flags: FrameFlags,
    /// The plant's run (a new plant, a new and larger epoch).
    pub epoch: u64,
    /// The frame number `k`.
    pub cycle: u64,
    /// CLOCK_MONOTONIC when the plant published the frame, ns.
    pub t_sensor_ns: u64,
    /// Simulated time of the frame, s.
    pub sim_time: f64,
    /// Robot `[x, y, θ, ẋ, ẏ, θ̇]` (m, rad, m/s, rad/s).
    pub robot: [f64; 6],
    /// Camera pixel `[u, v]` of the obstacle (meaningful only if valid), px.
    pub pixel: [f64; 2],
    /// The leg of the route the robot is on, from 0 (a single target's run has one leg);
    /// the plant decides it (`omnifuzz_common::route`). New in layout 3.
    pub leg: u64,
    /// `[x, y]` of the waypoint that leg goes to: where the controller steers, m. The
    /// plant sends it so that a controller holds no route state and one restarted
    /// mid-route heads for the right waypoint. New in layout 3.
    pub target: [f64; 2],
}

/// Estimator → controller, once per frame.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("omnifuzz.ObstacleEstimate.v3"))]
#[repr(C)]
pub struct ObstacleEstimate {
    /// [`VERSION`].
    pub version: u32,
    /// [`TrackStatus`] as its wire value (read it with [`ObstacleEstimate::track_status`]).
    pub status: u32,
    /// Copied from the frame.
    pub epoch: u64,
    /// Copied from the frame.
    pub cycle: u64,
    /// Copied from the frame.
    pub t_sensor_ns: u64,
    /// CLOCK_MONOTONIC when the estimate was published, ns.
    pub t_estimate_ns: u64,
    /// Time the EKF step took inside the estimator, ns.
    pub compute_ns: u64,
    /// `[x, ẋ, y, ẏ]` (eq. 8; read it with [`ObstacleEstimate::obstacle`]).
    pub state: [f64; 4],
    /// P, row-major, in the state's order.
    pub covariance: [f64; 16],
    /// NIS of this frame's innovation; NaN if there was none.
    pub nis: f64,
    /// What happened to this frame's measurement.
    pub flags: EstimateFlags,
    /// Zero.
    pub reserved: u32,
}

/// Controller → plant, once per frame. Besides the torques it echoes what the controller
/// used (the estimate and the fuzzy inputs and outputs), so the plant's log of the loop is
/// the same as the single-process simulation's.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("omnifuzz.WheelCommand.v3"))]
#[repr(C)]
pub struct WheelCommand {
    /// [`VERSION`].
    pub version: u32,
    /// How the command was made.
    pub flags: CommandFlags,
    /// Copied from the frame.
    pub epoch: u64,
    /// The frame this command answers.
    pub cycle: u64,
    /// Copied from the frame.
    pub t_sensor_ns: u64,
    /// Copied from the estimate (or when the controller answered without one).
    pub t_estimate_ns: u64,
    /// CLOCK_MONOTONIC when the command was published, ns.
    pub t_command_ns: u64,
    /// Time the controller step took, ns.
    pub compute_ns: u64,
    /// Wheel torques `[u1, u2, u3]`, N·m.
    pub torques: [f64; 3],
    /// Force F of the force system, N.
    pub force: f64,
    /// Rotation angle α of the angle system, rad.
    pub alpha: f64,
    /// `[R2, θ1, θ2, R12, ψ]`: the fuzzy inputs and the bearing reference.
    pub fuzzy_inputs: [f64; 5],
    /// The estimate used, `[x, ẋ, y, ẏ]` (extrapolated when coasting).
    pub estimate: [f64; 4],
    /// trace(P) of the estimate used.
    pub estimate_trace: f64,
    /// NIS of the estimate used (NaN when coasting).
    pub estimate_nis: f64,
    /// Status of the estimate used (wire value of [`TrackStatus`]).
    pub estimate_status: u32,
    /// Flags of the estimate used (none when coasting).
    pub estimate_flags: EstimateFlags,
    /// The estimator's compute time for that estimate, ns (passed on for the plant's
    /// statistics).
    pub estimate_compute_ns: u64,
    /// The commanded acceleration u* = (ẍ*, ÿ*, θ̈*) the torques were solved for (eq. 16),
    /// before the actuator limit; NaN for a stop command. m/s², m/s², rad/s².
    pub desired_accel: [f64; 3],
}

/// Why a message was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum Reject {
    /// Another layout version.
    #[error("layout version differs")]
    Version,
    /// A value the receiver would act on is NaN or infinite.
    #[error("a value is NaN or infinite")]
    NotFinite,
    /// A value is beyond [`MAX_MAGNITUDE`] or a code is unknown.
    #[error("a value is out of range")]
    OutOfRange,
    /// The message belongs to an older run.
    #[error("epoch of another run")]
    Epoch,
    /// The cycle was already seen or is older than one already seen.
    #[error("cycle out of order or repeated")]
    Cycle,
    /// Another publisher than the one holding the role's claim sent it.
    #[error("not from the publisher that holds the role")]
    Foreign,
}

impl Reject {
    /// Whether the message itself is malformed (version, NaN, range), as opposed to
    /// well-formed but out of place (epoch, cycle) or from the wrong sender.
    pub fn is_malformed(self) -> bool {
        matches!(self, Reject::Version | Reject::NotFinite | Reject::OutOfRange)
    }
}

/// What every loop message offers its receivers and its transport.
pub trait LoopMessage: Copy + core::fmt::Debug + 'static {
    /// The message's name in logs ("frame", "estimate", "command").
    const KIND: &'static str;

    /// Content checks (version, finite and plausible values); epoch and order are the
    /// receiver's to judge.
    fn validate(&self) -> Result<(), Reject>;

    /// The run it belongs to.
    fn epoch(&self) -> u64;

    /// The frame number it carries or answers.
    fn cycle(&self) -> u64;

    /// Whether it announces the end of the run (only frames do).
    fn end_of_run(&self) -> bool {
        false
    }

    /// Sets its publisher's CLOCK_MONOTONIC timestamp (called as it is sent).
    fn stamp(&mut self, now_ns: u64);

    /// Its publisher's timestamp, as [`LoopMessage::stamp`] set it.
    fn stamped_ns(&self) -> u64;
}

fn check_values(v: &[f64]) -> Result<(), Reject> {
    // Every message is checked on every hop, and nearly every one passes: one compare per
    // value, with no early exit, decides that (NaN and ±inf fail `<=` too); only a
    // failure looks again to say which rule it broke.
    if v.iter().fold(true, |ok, x| ok & (x.abs() <= MAX_MAGNITUDE)) {
        return Ok(());
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(Reject::NotFinite);
    }
    if v.iter().any(|x| x.abs() > MAX_MAGNITUDE) {
        return Err(Reject::OutOfRange);
    }
    Ok(())
}

impl Default for SensorFrame {
    fn default() -> Self {
        SensorFrame {
            version: VERSION,
            flags: FrameFlags::NONE,
            epoch: 0,
            cycle: 0,
            t_sensor_ns: 0,
            sim_time: 0.0,
            robot: [0.0; 6],
            pixel: [0.0; 2],
            leg: 0,
            target: [0.0; 2],
        }
    }
}

impl SensorFrame {
    /// Whether the pixel measurement is valid.
    pub fn measurement_valid(&self) -> bool {
        self.flags.contains(FrameFlags::MEASUREMENT_VALID)
    }

    /// The measurement, if valid.
    pub fn measurement(&self) -> Option<(f64, f64)> {
        self.measurement_valid().then_some((self.pixel[0], self.pixel[1]))
    }

    /// The robot state it carries.
    pub fn robot_state(&self) -> crate::robot::RobotState {
        crate::robot::RobotState::from_array(self.robot)
    }
}

impl LoopMessage for SensorFrame {
    const KIND: &'static str = "frame";

    fn validate(&self) -> Result<(), Reject> {
        if self.version != VERSION {
            return Err(Reject::Version);
        }
        check_values(&self.robot)?;
        check_values(&[self.sim_time])?;
        check_values(&self.target)?;
        if self.measurement_valid() {
            check_values(&self.pixel)?;
        }
        Ok(())
    }

    fn epoch(&self) -> u64 {
        self.epoch
    }

    fn cycle(&self) -> u64 {
        self.cycle
    }

    fn end_of_run(&self) -> bool {
        self.flags.contains(FrameFlags::END_OF_RUN)
    }

    fn stamp(&mut self, now_ns: u64) {
        self.t_sensor_ns = now_ns;
    }

    fn stamped_ns(&self) -> u64 {
        self.t_sensor_ns
    }
}

impl Default for ObstacleEstimate {
    fn default() -> Self {
        ObstacleEstimate {
            version: VERSION,
            status: 0,
            epoch: 0,
            cycle: 0,
            t_sensor_ns: 0,
            t_estimate_ns: 0,
            compute_ns: 0,
            state: [0.0; 4],
            covariance: [0.0; 16],
            nis: f64::NAN,
            flags: EstimateFlags::NONE,
            reserved: 0,
        }
    }
}

impl ObstacleEstimate {
    /// The track status (None for a code no estimator sends; `validate` refuses those).
    pub fn track_status(&self) -> Option<TrackStatus> {
        TrackStatus::from_wire(self.status)
    }

    /// Whether the state means anything.
    pub fn has_estimate(&self) -> bool {
        self.track_status().is_some_and(TrackStatus::has_estimate)
    }

    /// Whether the state is the obstacle's current position ([`TrackStatus::is_current`]).
    pub fn is_current(&self) -> bool {
        self.track_status().is_some_and(TrackStatus::is_current)
    }

    /// The estimated obstacle state.
    pub fn obstacle(&self) -> crate::obstacle::ObstacleState {
        crate::obstacle::ObstacleState::from_eq8(self.state)
    }

    /// trace(P), summed as nalgebra's `trace` sums it (so the loop logs the same bits as
    /// the filter's own matrix would give).
    pub fn covariance_trace(&self) -> f64 {
        nalgebra::Matrix4::from_row_slice(&self.covariance).trace()
    }
}

impl LoopMessage for ObstacleEstimate {
    const KIND: &'static str = "estimate";

    fn validate(&self) -> Result<(), Reject> {
        if self.version != VERSION {
            return Err(Reject::Version);
        }
        if self.track_status().is_none() {
            return Err(Reject::OutOfRange);
        }
        if self.has_estimate() {
            check_values(&self.state)?;
            // As `check_values`: one compare per entry and no early exit.
            if !self.covariance.iter().fold(true, |ok, x| ok & (x.abs() < f64::INFINITY)) {
                return Err(Reject::NotFinite);
            }
        }
        if self.nis.is_infinite() {
            return Err(Reject::NotFinite);
        }
        Ok(())
    }

    fn epoch(&self) -> u64 {
        self.epoch
    }

    fn cycle(&self) -> u64 {
        self.cycle
    }

    fn stamp(&mut self, now_ns: u64) {
        self.t_estimate_ns = now_ns;
    }

    fn stamped_ns(&self) -> u64 {
        self.t_estimate_ns
    }
}

impl Default for WheelCommand {
    fn default() -> Self {
        WheelCommand {
            version: VERSION,
            flags: CommandFlags::NONE,
            epoch: 0,
            cycle: 0,
            t_sensor_ns: 0,
            t_estimate_ns: 0,
            t_command_ns: 0,
            compute_ns: 0,
            torques: [0.0; 3],
            force: 0.0,
            alpha: 0.0,
            fuzzy_inputs: [0.0; 5],
            estimate: [0.0; 4],
            estimate_trace: 0.0,
            estimate_nis: f64::NAN,
            estimate_status: 0,
            estimate_flags: EstimateFlags::NONE,
            estimate_compute_ns: 0,
            desired_accel: [0.0; 3],
        }
    }
}

impl LoopMessage for WheelCommand {
    const KIND: &'static str = "command";

    /// Only the torques are acted on, so only they must be finite and in range; the
    /// echoed diagnostics may carry NaN (an absent NIS) or huge values (R12 without an
    /// obstacle).
    fn validate(&self) -> Result<(), Reject> {
        if self.version != VERSION {
            return Err(Reject::Version);
        }
        check_values(&self.torques)?;
        Ok(())
    }

    fn epoch(&self) -> u64 {
        self.epoch
    }

    fn cycle(&self) -> u64 {
        self.cycle
    }

    fn stamp(&mut self, now_ns: u64) {
        self.t_command_ns = now_ns;
    }

    fn stamped_ns(&self) -> u64 {
        self.t_command_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    #[test]
    fn sensor_frame_layout_is_pinned() {
        assert_eq!(size_of::<SensorFrame>(), 128);
        assert_eq!(offset_of!(SensorFrame, version), 0);
        assert_eq!(offset_of!(SensorFrame, flags), 4);
        assert_eq!(offset_of!(SensorFrame, epoch), 8);
        assert_eq!(offset_of!(SensorFrame, cycle), 16);
        assert_eq!(offset_of!(SensorFrame, t_sensor_ns), 24);
        assert_eq!(offset_of!(SensorFrame, sim_time), 32);
        assert_eq!(offset_of!(SensorFrame, robot), 40);
        assert_eq!(offset_of!(SensorFrame, pixel), 88);
        assert_eq!(offset_of!(SensorFrame, leg), 104);
        assert_eq!(offset_of!(SensorFrame, target), 112);
    }

    #[test]
    fn estimate_layout_is_pinned() {
        assert_eq!(size_of::<ObstacleEstimate>(), 224);
        assert_eq!(offset_of!(ObstacleEstimate, status), 4);
        assert_eq!(offset_of!(ObstacleEstimate, epoch), 8);
        assert_eq!(offset_of!(ObstacleEstimate, cycle), 16);
        assert_eq!(offset_of!(ObstacleEstimate, t_sensor_ns), 24);
        assert_eq!(offset_of!(ObstacleEstimate, t_estimate_ns), 32);
        assert_eq!(offset_of!(ObstacleEstimate, compute_ns), 40);
        assert_eq!(offset_of!(ObstacleEstimate, state), 48);
        assert_eq!(offset_of!(ObstacleEstimate, covariance), 80);
        assert_eq!(offset_of!(ObstacleEstimate, nis), 208);
        assert_eq!(offset_of!(ObstacleEstimate, flags), 216);
        assert_eq!(offset_of!(ObstacleEstimate, reserved), 220);
    }

    #[test]
    fn command_layout_is_pinned() {
        assert_eq!(size_of::<WheelCommand>(), 224);
        assert_eq!(offset_of!(WheelCommand, flags), 4);
        assert_eq!(offset_of!(WheelCommand, epoch), 8);
        assert_eq!(offset_of!(WheelCommand, cycle), 16);
        assert_eq!(offset_of!(WheelCommand, t_sensor_ns), 24);
        assert_eq!(offset_of!(WheelCommand, t_estimate_ns), 32);
        assert_eq!(offset_of!(WheelCommand, t_command_ns), 40);
        assert_eq!(offset_of!(WheelCommand, compute_ns), 48);
        assert_eq!(offset_of!(WheelCommand, torques), 56);
        assert_eq!(offset_of!(WheelCommand, force), 80);
        assert_eq!(offset_of!(WheelCommand, alpha), 88);
        assert_eq!(offset_of!(WheelCommand, fuzzy_inputs), 96);
        assert_eq!(offset_of!(WheelCommand, estimate), 136);
        assert_eq!(offset_of!(WheelCommand, estimate_trace), 168);
        assert_eq!(offset_of!(WheelCommand, estimate_nis), 176);
        assert_eq!(offset_of!(WheelCommand, estimate_status), 184);
        assert_eq!(offset_of!(WheelCommand, estimate_flags), 188);
        assert_eq!(offset_of!(WheelCommand, estimate_compute_ns), 192);
        assert_eq!(offset_of!(WheelCommand, desired_accel), 200);
    }

    #[cfg(feature = "ipc")]
    #[test]
    fn type_names_carry_the_version() {
        use iceoryx2::prelude::ZeroCopySend;
        // SAFETY: type_name only reads the name the derive attached.
        let names =
            unsafe { [SensorFrame::type_name(), ObstacleEstimate::type_name(), WheelCommand::type_name()] };
        for n in names {
            assert!(n.ends_with(&format!(".v{VERSION}")), "{n}");
        }
    }

    #[test]
    fn bad_content_is_rejected() {
        let f = SensorFrame { version: 7, ..Default::default() };
        assert_eq!(f.validate(), Err(Reject::Version));
        let f = SensorFrame { robot: [1e9, 0.0, 0.0, 0.0, 0.0, 0.0], ..Default::default() };
        assert_eq!(f.validate(), Err(Reject::OutOfRange));
        let f = SensorFrame {
            flags: FrameFlags::MEASUREMENT_VALID,
            pixel: [f64::INFINITY, 0.0],
            ..Default::default()
        };
        assert_eq!(f.validate(), Err(Reject::NotFinite));
        let f = SensorFrame { target: [f64::NAN, 0.0], ..Default::default() };
        assert_eq!(f.validate(), Err(Reject::NotFinite), "a controller would steer to it");
        let e = ObstacleEstimate { status: 1, state: [f64::NAN, 0.0, 0.0, 0.0], ..Default::default() };
        assert_eq!(e.validate(), Err(Reject::NotFinite));
        let c = WheelCommand { torques: [0.0, f64::NAN, 0.0], ..Default::default() };
        assert_eq!(c.validate(), Err(Reject::NotFinite));
        assert!(WheelCommand::default().validate().is_ok());
    }

    /// The one-pass check against the rules as written: not finite first, then beyond
    /// [`MAX_MAGNITUDE`], for each kind of value in each position of a slice.
    #[test]
    fn the_one_pass_check_decides_as_the_two_rules() {
        let rules = |v: &[f64]| {
            if v.iter().any(|x| !x.is_finite()) {
                Err(Reject::NotFinite)
            } else if v.iter().any(|x| x.abs() > MAX_MAGNITUDE) {
                Err(Reject::OutOfRange)
            } else {
                Ok(())
            }
        };
        let over = f64::from_bits(MAX_MAGNITUDE.to_bits() + 1);
        let kinds = [
            0.0,
            -0.0,
            f64::MIN_POSITIVE / 2.0,
            1.5,
            MAX_MAGNITUDE,
            -MAX_MAGNITUDE,
            over,
            -over,
            1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
        ];
        for len in 1..=6 {
            for pos in 0..len {
                for &a in &kinds {
                    for &b in &kinds {
                        // `a` at `pos`, `b` everywhere else: one bad value alone, and two
                        // bad ones of different kinds (NaN beside 1e300 is NotFinite).
                        let v: Vec<f64> = (0..len).map(|i| if i == pos { a } else { b }).collect();
                        assert_eq!(check_values(&v), rules(&v), "{v:?}");
                    }
                }
            }
        }
        // The covariance only needs to be finite: huge is fine, inf and NaN are not.
        let mut e = ObstacleEstimate { status: 1, ..Default::default() };
        e.covariance[15] = 1e300;
        assert_eq!(e.validate(), Ok(()));
        for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
            e.covariance[7] = bad;
            assert_eq!(e.validate(), Err(Reject::NotFinite), "{bad}");
        }
    }
}
