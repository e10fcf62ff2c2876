//! The loop's messages: the interface a foreign plant, estimator or controller implements.
//!
//! Every message is `#[repr(C)]`, `Copy`, fixed-size and pointer-free, so it travels through
//! iceoryx2 shared memory as it is. Each carries the layout [`VERSION`], the run's epoch
//! (set by the plant at start; a new epoch means a new run), the cycle `k` it answers, and
//! the CLOCK_MONOTONIC timestamps of the hops it has passed. `docs/protocol.md` documents
//! every field with its offset; a test pins the offsets, so changing a layout is a
//! deliberate act that bumps [`VERSION`] and the `type_name`s.
//!
//! Receivers call `validate()` and drop (and count) anything that fails it.
//!
//! ```
//! use omnifuzz_common::messages::{SensorFrame, Reject};
//! let mut f = SensorFrame::default();
//! assert!(f.validate().is_ok());
//! f.robot[0] = f64::NAN;
//! assert_eq!(f.validate(), Err(Reject::NotFinite));
//! ```

use iceoryx2::prelude::ZeroCopySend;

/// Layout version of every message.
pub const VERSION: u32 = 1;

/// Largest magnitude a position, velocity or torque may have (m, m/s, N·m): anything
/// beyond is a corrupt or hostile message, not physics.
pub const MAX_MAGNITUDE: f64 = 1.0e6;

/// `SensorFrame::flags`: the pixel measurement is valid.
pub const FRAME_MEASUREMENT_VALID: u32 = 1;
/// `SensorFrame::flags`: the run is over; receivers exit.
pub const FRAME_END_OF_RUN: u32 = 2;
/// `SensorFrame::flags`: the plant skipped the periods before this frame (it woke a
/// period or more late; the cycle numbers jump): predict through the gap, don't reset.
pub const FRAME_AFTER_SKIP: u32 = 4;

/// Plant → estimator and controller, once per cycle.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("omnifuzz.SensorFrame.v1")]
pub struct SensorFrame {
    pub version: u32,
    /// `FRAME_*` bits.
    pub flags: u32,
    pub epoch: u64,
    pub cycle: u64,
    /// CLOCK_MONOTONIC when the plant published the frame, ns.
    pub t_sensor_ns: u64,
    /// Simulated time of the frame, s.
    pub sim_time: f64,
    /// Robot `[x, y, θ, ẋ, ẏ, θ̇]` (m, rad, m/s, rad/s).
    pub robot: [f64; 6],
    /// Camera pixel `[u, v]` of the obstacle (meaningful only if valid), px.
    pub pixel: [f64; 2],
}

/// `ObstacleEstimate::flags`: this frame's measurement was fused.
pub const ESTIMATE_FUSED: u32 = 1;
/// `ObstacleEstimate::flags`: this frame's measurement was refused by the gate.
pub const ESTIMATE_GATED: u32 = 2;

/// Estimator → controller, once per frame.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("omnifuzz.ObstacleEstimate.v1")]
pub struct ObstacleEstimate {
    pub version: u32,
    /// 0 uninitialized, 1 tracking, 2 coasting, 3 lost.
    pub status: u32,
    pub epoch: u64,
    pub cycle: u64,
    pub t_sensor_ns: u64,
    /// CLOCK_MONOTONIC when the estimate was published, ns.
    pub t_estimate_ns: u64,
    /// Time the EKF step took inside the estimator, ns.
    pub compute_ns: u64,
    /// `[x, ẋ, y, ẏ]` (eq. 8).
    pub state: [f64; 4],
    /// P, row-major, in the state's order.
    pub covariance: [f64; 16],
    /// NIS of this frame's innovation; NaN if there was none.
    pub nis: f64,
    /// `ESTIMATE_*` bits.
    pub flags: u32,
    pub reserved: u32,
}

/// `WheelCommand::flags`: the torques were scaled down to the actuator limit.
pub const COMMAND_SATURATED: u32 = 1;
/// `WheelCommand::flags`: a fuzzy system fired no rule.
pub const COMMAND_FIS_DEFAULTED: u32 = 2;
/// `WheelCommand::flags`: no fresh estimate; the obstacle was coasted on the last one.
pub const COMMAND_COASTING: u32 = 4;
/// `WheelCommand::flags`: the estimate is too old; the command brings the robot to rest.
pub const COMMAND_STOPPING: u32 = 8;

/// Controller → plant, once per frame. Besides the torques it echoes what the controller
/// used (the estimate and the fuzzy inputs and outputs), so the plant's log of the loop is
/// the same as the single-process simulation's.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("omnifuzz.WheelCommand.v1")]
pub struct WheelCommand {
    pub version: u32,
    /// `COMMAND_*` bits.
    pub flags: u32,
    pub epoch: u64,
    /// The frame this command answers.
    pub cycle: u64,
    pub t_sensor_ns: u64,
    pub t_estimate_ns: u64,
    /// CLOCK_MONOTONIC when the command was published, ns.
    pub t_command_ns: u64,
    /// Time the controller step took, ns.
    pub compute_ns: u64,
    /// Wheel torques `[u1, u2, u3]`, N·m.
    pub torques: [f64; 3],
    /// Force F (N) and rotation angle α (rad) of the fuzzy systems.
    pub force: f64,
    pub alpha: f64,
    /// `[R2, θ1, θ2, R12, ψ]`: the fuzzy inputs and the bearing reference.
    pub fuzzy_inputs: [f64; 5],
    /// The estimate used, `[x, ẋ, y, ẏ]`, its trace(P), its NIS.
    pub estimate: [f64; 4],
    pub estimate_trace: f64,
    pub estimate_nis: f64,
    /// Status and flags of the estimate used.
    pub estimate_status: u32,
    pub estimate_flags: u32,
    /// The estimator's compute time for that estimate, ns (passed on for the plant's
    /// statistics).
    pub estimate_compute_ns: u64,
}

/// Why a message was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Reject {
    #[error("layout version differs")]
    Version,
    #[error("a value is NaN or infinite")]
    NotFinite,
    #[error("a value is out of range")]
    OutOfRange,
    #[error("epoch of another run")]
    Epoch,
    #[error("cycle out of order or repeated")]
    Cycle,
}

fn check_values(v: &[f64]) -> Result<(), Reject> {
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
            flags: 0,
            epoch: 0,
            cycle: 0,
            t_sensor_ns: 0,
            sim_time: 0.0,
            robot: [0.0; 6],
            pixel: [0.0; 2],
        }
    }
}

impl SensorFrame {
    pub fn measurement_valid(&self) -> bool {
        self.flags & FRAME_MEASUREMENT_VALID != 0
    }

    pub fn end_of_run(&self) -> bool {
        self.flags & FRAME_END_OF_RUN != 0
    }

    /// Content checks (version, finite and plausible values); epoch and order are the
    /// receiver's to judge.
    pub fn validate(&self) -> Result<(), Reject> {
        if self.version != VERSION {
            return Err(Reject::Version);
        }
        check_values(&self.robot)?;
        check_values(&[self.sim_time])?;
        if self.measurement_valid() {
            check_values(&self.pixel)?;
        }
        Ok(())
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
            flags: 0,
            reserved: 0,
        }
    }
}

impl ObstacleEstimate {
    pub fn validate(&self) -> Result<(), Reject> {
        if self.version != VERSION {
            return Err(Reject::Version);
        }
        if self.status > 3 {
            return Err(Reject::OutOfRange);
        }
        if self.status != 0 {
            check_values(&self.state)?;
            if self.covariance.iter().any(|x| !x.is_finite()) {
                return Err(Reject::NotFinite);
            }
        }
        if self.nis.is_infinite() {
            return Err(Reject::NotFinite);
        }
        Ok(())
    }

    pub fn has_estimate(&self) -> bool {
        self.status != 0
    }
}

impl Default for WheelCommand {
    fn default() -> Self {
        WheelCommand {
            version: VERSION,
            flags: 0,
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
            estimate_flags: 0,
            estimate_compute_ns: 0,
        }
    }
}

impl WheelCommand {
    /// Only the torques are acted on, so only they must be finite and in range; the
    /// echoed diagnostics may carry NaN (an absent NIS) or huge values (R12 without an
    /// obstacle).
    pub fn validate(&self) -> Result<(), Reject> {
        if self.version != VERSION {
            return Err(Reject::Version);
        }
        check_values(&self.torques)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    #[test]
    fn sensor_frame_layout_is_pinned() {
        assert_eq!(size_of::<SensorFrame>(), 104);
        assert_eq!(offset_of!(SensorFrame, version), 0);
        assert_eq!(offset_of!(SensorFrame, flags), 4);
        assert_eq!(offset_of!(SensorFrame, epoch), 8);
        assert_eq!(offset_of!(SensorFrame, cycle), 16);
        assert_eq!(offset_of!(SensorFrame, t_sensor_ns), 24);
        assert_eq!(offset_of!(SensorFrame, sim_time), 32);
        assert_eq!(offset_of!(SensorFrame, robot), 40);
        assert_eq!(offset_of!(SensorFrame, pixel), 88);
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
        assert_eq!(size_of::<WheelCommand>(), 200);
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
    }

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
        let f =
            SensorFrame { flags: FRAME_MEASUREMENT_VALID, pixel: [f64::INFINITY, 0.0], ..Default::default() };
        assert_eq!(f.validate(), Err(Reject::NotFinite));
        let e = ObstacleEstimate { status: 1, state: [f64::NAN, 0.0, 0.0, 0.0], ..Default::default() };
        assert_eq!(e.validate(), Err(Reject::NotFinite));
        let c = WheelCommand { torques: [0.0, f64::NAN, 0.0], ..Default::default() };
        assert_eq!(c.validate(), Err(Reject::NotFinite));
        assert!(WheelCommand::default().validate().is_ok());
    }
}
