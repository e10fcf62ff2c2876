//! The messages as bytes: the layout `docs/protocol.md` documents, little-endian, field by
//! field — what a transport without shared memory (the zenoh bridge) carries between hosts.
//!
//! In shared memory a message is its `#[repr(C)]` struct; across a network it must not
//! depend on the sender's struct layout or byte order, so each field is written at its
//! documented offset explicitly (no `unsafe` reinterpretation). A decoded message is only
//! bytes put back in place: it still goes through [`LoopMessage::validate`] and the
//! receiver's intake like any other.
//!
//! ```
//! use omnifuzz_common::messages::SensorFrame;
//! use omnifuzz_common::wire::{Wire, WireError};
//! let f = SensorFrame { cycle: 42, robot: [1.0, 2.0, 0.5, 0.0, 0.0, 0.0], ..Default::default() };
//! let mut bytes = [0u8; SensorFrame::WIRE_SIZE];
//! f.encode(&mut bytes);
//! assert_eq!(bytes[16], 42); // cycle, at offset 16
//! assert_eq!(SensorFrame::decode(&bytes)?, f);
//! assert_eq!(SensorFrame::decode(&bytes[..50]), Err(WireError::Size { expected: 128, got: 50 }));
//! # Ok::<(), WireError>(())
//! ```

use crate::messages::{
    CommandFlags, EstimateFlags, FrameFlags, LoopMessage, ObstacleEstimate, SensorFrame, WheelCommand,
};

/// Why bytes are not a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// Not the message's size.
    #[error("{got} bytes where a message of {expected} was expected")]
    Size {
        /// The message's wire size.
        expected: usize,
        /// What arrived.
        got: usize,
    },
}

/// A message with a wire form.
pub trait Wire: LoopMessage + Sized {
    /// Its size in bytes (equal to its in-memory size: the layout has no padding).
    const WIRE_SIZE: usize;

    /// Writes it into `out`, which must be [`Wire::WIRE_SIZE`] bytes long.
    fn encode(&self, out: &mut [u8]);

    /// Reads one back.
    fn decode(bytes: &[u8]) -> Result<Self, WireError>;
}

/// Writes fields one after another.
struct Put<'a>(&'a mut [u8], usize);

impl Put<'_> {
    fn bytes<const N: usize>(&mut self, b: [u8; N]) {
        self.0[self.1..self.1 + N].copy_from_slice(&b);
        self.1 += N;
    }
    fn u32(&mut self, v: u32) {
        self.bytes(v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.bytes(v.to_le_bytes());
    }
    fn f64s(&mut self, v: &[f64]) {
        v.iter().for_each(|x| self.bytes(x.to_le_bytes()));
    }
}

/// Reads fields one after another (the size was checked before).
struct Take<'a>(&'a [u8], usize);

impl Take<'_> {
    fn bytes<const N: usize>(&mut self) -> [u8; N] {
        let mut b = [0u8; N];
        b.copy_from_slice(&self.0[self.1..self.1 + N]);
        self.1 += N;
        b
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.bytes())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.bytes())
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.bytes())
    }
    fn f64s<const N: usize>(&mut self) -> [f64; N] {
        core::array::from_fn(|_| self.f64())
    }
}

fn sized(bytes: &[u8], expected: usize) -> Result<Take<'_>, WireError> {
    if bytes.len() == expected {
        Ok(Take(bytes, 0))
    } else {
        Err(WireError::Size { expected, got: bytes.len() })
    }
}

impl Wire for SensorFrame {
    const WIRE_SIZE: usize = 128;

    fn encode(&self, out: &mut [u8]) {
        let mut p = Put(out, 0);
        p.u32(self.version);
        p.u32(self.flags.bits);
        p.u64(self.epoch);
        p.u64(self.cycle);
        p.u64(self.t_sensor_ns);
        p.f64s(&[self.sim_time]);
        p.f64s(&self.robot);
        p.f64s(&self.pixel);
        p.u64(self.leg);
        p.f64s(&self.target);
    }

    fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        let mut t = sized(bytes, Self::WIRE_SIZE)?;
        Ok(SensorFrame {
            version: t.u32(),
            flags: FrameFlags { bits: t.u32() },
            epoch: t.u64(),
            cycle: t.u64(),
            t_sensor_ns: t.u64(),
            sim_time: t.f64(),
            robot: t.f64s(),
            pixel: t.f64s(),
            leg: t.u64(),
            target: t.f64s(),
        })
    }
}

impl Wire for ObstacleEstimate {
    const WIRE_SIZE: usize = 224;

    fn encode(&self, out: &mut [u8]) {
        let mut p = Put(out, 0);
        p.u32(self.version);
        p.u32(self.status);
        p.u64(self.epoch);
        p.u64(self.cycle);
        p.u64(self.t_sensor_ns);
        p.u64(self.t_estimate_ns);
        p.u64(self.compute_ns);
        p.f64s(&self.state);
        p.f64s(&self.covariance);
        p.f64s(&[self.nis]);
        p.u32(self.flags.bits);
        p.u32(self.reserved);
    }

    fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        let mut t = sized(bytes, Self::WIRE_SIZE)?;
        Ok(ObstacleEstimate {
            version: t.u32(),
            status: t.u32(),
            epoch: t.u64(),
            cycle: t.u64(),
            t_sensor_ns: t.u64(),
            t_estimate_ns: t.u64(),
            compute_ns: t.u64(),
            state: t.f64s(),
            covariance: t.f64s(),
            nis: t.f64(),
            flags: EstimateFlags { bits: t.u32() },
            reserved: t.u32(),
        })
    }
}

impl Wire for WheelCommand {
    const WIRE_SIZE: usize = 224;

    fn encode(&self, out: &mut [u8]) {
        let mut p = Put(out, 0);
        p.u32(self.version);
        p.u32(self.flags.bits);
        p.u64(self.epoch);
        p.u64(self.cycle);
        p.u64(self.t_sensor_ns);
        p.u64(self.t_estimate_ns);
        p.u64(self.t_command_ns);
        p.u64(self.compute_ns);
        p.f64s(&self.torques);
        p.f64s(&[self.force, self.alpha]);
        p.f64s(&self.fuzzy_inputs);
        p.f64s(&self.estimate);
        p.f64s(&[self.estimate_trace, self.estimate_nis]);
        p.u32(self.estimate_status);
        p.u32(self.estimate_flags.bits);
        p.u64(self.estimate_compute_ns);
        p.f64s(&self.desired_accel);
    }

    fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        let mut t = sized(bytes, Self::WIRE_SIZE)?;
        Ok(WheelCommand {
            version: t.u32(),
            flags: CommandFlags { bits: t.u32() },
            epoch: t.u64(),
            cycle: t.u64(),
            t_sensor_ns: t.u64(),
            t_estimate_ns: t.u64(),
            t_command_ns: t.u64(),
            compute_ns: t.u64(),
            torques: t.f64s(),
            force: t.f64(),
            alpha: t.f64(),
            fuzzy_inputs: t.f64s(),
            estimate: t.f64s(),
            estimate_trace: t.f64(),
            estimate_nis: t.f64(),
            estimate_status: t.u32(),
            estimate_flags: EstimateFlags { bits: t.u32() },
            estimate_compute_ns: t.u64(),
            desired_accel: t.f64s(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A value per field, all different, so a swapped or shifted field shows.
    fn command() -> WheelCommand {
        WheelCommand {
            version: 2,
            flags: CommandFlags { bits: 5 },
            epoch: 11,
            cycle: 12,
            t_sensor_ns: 13,
            t_estimate_ns: 14,
            t_command_ns: 15,
            compute_ns: 16,
            torques: [1.5, 2.5, 3.5],
            force: 4.5,
            alpha: 5.5,
            fuzzy_inputs: [6.0, 7.0, 8.0, 9.0, 10.0],
            estimate: [11.0, 12.0, 13.0, 14.0],
            estimate_trace: 15.0,
            estimate_nis: f64::NAN,
            estimate_status: 1,
            estimate_flags: EstimateFlags { bits: 2 },
            estimate_compute_ns: 17,
            desired_accel: [18.0, 19.0, 20.0],
        }
    }

    fn round_trip<M: Wire + PartialEq>(m: M) -> M {
        let mut b = vec![0u8; M::WIRE_SIZE];
        m.encode(&mut b);
        M::decode(&b).unwrap()
    }

    #[test]
    fn the_wire_sizes_are_the_in_memory_sizes() {
        assert_eq!(SensorFrame::WIRE_SIZE, size_of::<SensorFrame>());
        assert_eq!(ObstacleEstimate::WIRE_SIZE, size_of::<ObstacleEstimate>());
        assert_eq!(WheelCommand::WIRE_SIZE, size_of::<WheelCommand>());
    }

    #[test]
    fn fields_sit_at_the_documented_offsets() {
        let c = command();
        let mut b = [0u8; WheelCommand::WIRE_SIZE];
        c.encode(&mut b);
        let f64_at = |o: usize| f64::from_le_bytes(b[o..o + 8].try_into().unwrap());
        let u64_at = |o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap());
        // docs/protocol.md, WheelCommand.
        assert_eq!(u64_at(16), 12);
        assert_eq!(u64_at(40), 15);
        assert_eq!(f64_at(56), 1.5);
        assert_eq!(f64_at(96), 6.0);
        assert_eq!(f64_at(168), 15.0);
        assert_eq!(u64_at(192), 17);
        assert_eq!(f64_at(216), 20.0);
        let e = ObstacleEstimate { cycle: 3, nis: 2.25, flags: EstimateFlags::GATED, ..Default::default() };
        let mut b = [0u8; ObstacleEstimate::WIRE_SIZE];
        e.encode(&mut b);
        assert_eq!(f64::from_le_bytes(b[208..216].try_into().unwrap()), 2.25);
        assert_eq!(u32::from_le_bytes(b[216..220].try_into().unwrap()), 2);
    }

    #[test]
    fn every_message_comes_back_bit_for_bit() {
        let c = round_trip(command());
        assert!(c.estimate_nis.is_nan());
        assert_eq!(WheelCommand { estimate_nis: 0.0, ..c }, WheelCommand { estimate_nis: 0.0, ..command() });
        let f = SensorFrame {
            flags: FrameFlags::MEASUREMENT_VALID | FrameFlags::AFTER_SKIP,
            epoch: u64::MAX,
            cycle: 7,
            t_sensor_ns: 9,
            sim_time: 0.007,
            robot: [1.0, -2.0, 3.0, -4.0, 5.0, -6.0],
            pixel: [320.5, 240.25],
            leg: 12,
            target: [7.5, -1.25],
            ..Default::default()
        };
        assert_eq!(round_trip(f), f);
        let mut e = ObstacleEstimate { state: [1.0, 2.0, 3.0, 4.0], nis: 0.5, ..Default::default() };
        e.covariance.iter_mut().enumerate().for_each(|(i, p)| *p = i as f64);
        assert_eq!(round_trip(e), e);
    }

    #[test]
    fn a_wrong_length_is_refused() {
        assert_eq!(WheelCommand::decode(&[0u8; 225]), Err(WireError::Size { expected: 224, got: 225 }));
        assert!(SensorFrame::decode(&[]).is_err());
    }
}
