//! The plant's watchdog: what the plant does, period by period, when commands stop coming.
//!
//! A real plant keeps moving while its controller is blind, so every period counts — a
//! period whose command missed its deadline, and equally a period the plant skipped
//! because the OS woke it late (no frame was sent, so no command can answer it):
//!
//! * up to `hold_cycles` periods without a fresh command: **hold** the last command (a
//!   single late answer costs nothing but one sample of delay);
//! * beyond: **safe stop** — brake the robot to rest on the plant's own, within the
//!   actuator limit (`RobotParams::brake`, at `brake_decel`);
//! * a fresh command ends either at once: back to **normal**.
//!
//! ```
//! use omnifuzz_common::record::PlantMode;
//! use omnifuzz_plant::Watchdog;
//! let mut w = Watchdog::new(2);
//! let modes: Vec<_> = [true, false, false, false, true].iter().map(|&a| w.period(a)).collect();
//! assert_eq!(modes, [PlantMode::Normal, PlantMode::Holding, PlantMode::Holding, PlantMode::SafeStop, PlantMode::Normal]);
//! assert_eq!(w.counts().safe_stops, 1);
//! ```

use omnifuzz_common::record::PlantMode;
use serde::{Deserialize, Serialize};

/// What the watchdog has done so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct WatchdogCounts {
    /// Periods spent holding the last command.
    pub holding_cycles: u64,
    /// Periods spent braking on the plant's own.
    pub safe_stop_cycles: u64,
    /// Times the safe stop was entered.
    pub safe_stops: u64,
}

/// Hold, then safe stop, then normal again (see the module docs).
#[derive(Debug, Clone)]
pub struct Watchdog {
    hold_cycles: u32,
    silent: u32,
    counts: WatchdogCounts,
    /// Whether entering and leaving the safe stop is logged (the plant process's log;
    /// `sim` counts them, in simulated time, and a chaos sim would print hundreds).
    announce: bool,
}

impl Watchdog {
    /// A watchdog that holds for `hold_cycles` periods.
    pub fn new(hold_cycles: u32) -> Watchdog {
        Watchdog { hold_cycles, silent: 0, counts: WatchdogCounts::default(), announce: false }
    }

    /// The same, logging (`tracing`, warn) each entry into the safe stop and each return.
    pub fn announcing(mut self) -> Watchdog {
        self.announce = true;
        self
    }

    /// One period, with (`true`) or without a fresh command: the mode to run it in.
    pub fn period(&mut self, fresh_command: bool) -> PlantMode {
        if fresh_command {
            if self.announce && self.silent > self.hold_cycles {
                tracing::warn!("commands are back: leaving the safe stop");
            }
            self.silent = 0;
            return PlantMode::Normal;
        }
        self.silent = self.silent.saturating_add(1);
        if self.silent <= self.hold_cycles {
            self.counts.holding_cycles += 1;
            return PlantMode::Holding;
        }
        if self.silent == self.hold_cycles + 1 {
            self.counts.safe_stops += 1;
            if self.announce {
                tracing::warn!(hold = self.hold_cycles, "no command for the hold time: safe stop");
            }
        }
        self.counts.safe_stop_cycles += 1;
        PlantMode::SafeStop
    }

    /// Whether the plant is braking on its own now.
    pub fn braking(&self) -> bool {
        self.silent > self.hold_cycles
    }

    /// The counts so far.
    pub fn counts(&self) -> WatchdogCounts {
        self.counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_for_hold_cycles_then_brakes_until_commands_resume() {
        let mut w = Watchdog::new(5);
        assert_eq!(w.period(true), PlantMode::Normal);
        let silent: Vec<_> = (0..12).map(|_| w.period(false)).collect();
        assert!(silent[..5].iter().all(|m| *m == PlantMode::Holding));
        assert!(silent[5..].iter().all(|m| *m == PlantMode::SafeStop));
        assert!(w.braking());
        assert_eq!(w.period(true), PlantMode::Normal);
        assert!(!w.braking());
        assert_eq!(w.counts(), WatchdogCounts { holding_cycles: 5, safe_stop_cycles: 7, safe_stops: 1 });
        // A second outage is a second safe stop.
        for _ in 0..6 {
            w.period(false);
        }
        assert_eq!(w.counts().safe_stops, 2);
    }

    #[test]
    fn a_hold_of_zero_brakes_at_the_first_silent_period() {
        let mut w = Watchdog::new(0);
        assert_eq!(w.period(false), PlantMode::SafeStop);
    }
}
