//! What the target measures of its own work: the ticks of its steps, and a calibration
//! that turns them into instructions.
//!
//! ```
//! use omnifuzz_controller::pil::{CALIBRATION_INSTRUCTIONS, Cost};
//! // Under QEMU's -icount shift=0 at 25 MHz a tick is 40 instructions.
//! let cost = Cost { steps: 2, ticks: 8_000, max_ticks: 4_500, calibration_ticks: CALIBRATION_INSTRUCTIONS / 40 };
//! assert_eq!(cost.instructions_per_step(), Some((160_000.0, 180_000.0)));
//! assert_eq!(Cost::decode(&cost.encode()), Some(cost));
//! ```

/// What the target's clock measured of the steps it computed: the polls that answered at
/// least one command, each from the poll's arrival to its last answer's start, in ticks
/// of the target's clock; and how many ticks [`CALIBRATION_INSTRUCTIONS`] instructions
/// took, so a host can turn ticks into instructions when the clock counts them (QEMU's
/// `-icount`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Cost {
    /// Polls that answered a command (a controller step each, sometimes more).
    pub steps: u64,
    /// Their ticks, summed.
    pub ticks: u64,
    /// The most ticks one took.
    pub max_ticks: u64,
    /// The ticks of the firmware's calibration loop, [`CALIBRATION_INSTRUCTIONS`] long.
    pub calibration_ticks: u64,
}

/// The instructions of the firmware's calibration loop (`firmware/src/main.rs`).
pub const CALIBRATION_INSTRUCTIONS: u64 = 1_000_000;

impl Cost {
    /// The answer's bytes.
    pub fn encode(&self) -> [u8; 32] {
        let mut out = [0u8; 32];
        for (k, v) in [self.steps, self.ticks, self.max_ticks, self.calibration_ticks].iter().enumerate() {
            out[8 * k..8 * k + 8].copy_from_slice(&v.to_le_bytes());
        }
        out
    }

    /// Read back from an answer.
    pub fn decode(b: &[u8]) -> Option<Cost> {
        let v = |k: usize| Some(u64::from_le_bytes(b.get(8 * k..8 * k + 8)?.try_into().ok()?));
        (b.len() == 32).then_some(())?;
        Some(Cost { steps: v(0)?, ticks: v(1)?, max_ticks: v(2)?, calibration_ticks: v(3)? })
    }

    /// Instructions per step, mean and most, if the clock counts instructions and the
    /// calibration ran.
    pub fn instructions_per_step(&self) -> Option<(f64, f64)> {
        if self.steps == 0 || self.calibration_ticks == 0 {
            return None;
        }
        let per_tick = CALIBRATION_INSTRUCTIONS as f64 / self.calibration_ticks as f64;
        Some((self.ticks as f64 / self.steps as f64 * per_tick, self.max_ticks as f64 * per_tick))
    }
}
