//! CLOCK_MONOTONIC in nanoseconds, sleeping to an absolute deadline on it, and the
//! periodic [`Ticker`]: the clock every hop timestamp is taken from, shared by all
//! processes of one machine.
//!
//! ```
//! use omnifuzz_common::clock::{Ticker, monotonic_ns};
//! let mut t = Ticker::new(monotonic_ns(), 1_000_000);
//! let tick = t.wait();
//! assert_eq!(tick.index, 0);
//! assert_eq!(t.index(), 1 + tick.skipped);
//! ```

use rustix::time::{ClockId, Timespec};

/// CLOCK_MONOTONIC now, ns.
pub fn monotonic_ns() -> u64 {
    let t = rustix::time::clock_gettime(ClockId::Monotonic);
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

/// Nanoseconds as a `timespec`.
pub fn timespec(ns: u64) -> Timespec {
    Timespec { tv_sec: (ns / 1_000_000_000) as i64, tv_nsec: (ns % 1_000_000_000) as i64 }
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (clock_nanosleep, TIMER_ABSTIME),
/// as cyclictest does: no drift, however long the work between ticks took.
pub fn sleep_until(deadline_ns: u64) {
    let ts = timespec(deadline_ns);
    // An absolute sleep interrupted by a signal is simply resumed: the deadline stays put.
    while let Err(rustix::io::Errno::INTR) =
        rustix::thread::clock_nanosleep_absolute(rustix::thread::ClockId::Monotonic, &ts)
    {}
}

/// Periodic ticks on absolute deadlines, kept as cyclictest keeps them: tick `k` is due at
/// `t0 + k·T` however long the work between ticks took (no drift), and a wake-up a whole
/// period late or more *skips* the deadlines already past instead of bursting through
/// them back to back.
///
/// Why skip: a burst of ticks with no time between them is not a real-time loop — every
/// one of them misses (its answer cannot have arrived), so one late wake-up of the OS
/// would count as several misses of the loop. Skipped, it costs one late tick, exactly as
/// it costs the timer floor one late wake-up, and the world of a plant advances through
/// the skipped periods as a physical one would.
#[derive(Debug, Clone)]
pub struct Ticker {
    t0: u64,
    period: u64,
    next: u64,
}

/// One tick as it happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Its index (`t0 + index·T` was its deadline).
    pub index: u64,
    /// How late it woke, ns.
    pub late_ns: u64,
    /// Deadlines after it that had already passed, now skipped (0 unless `late_ns ≥ T`).
    pub skipped: u64,
}

impl Ticker {
    /// Ticks every `period_ns` from `t0_ns` (the deadline of tick 0).
    pub fn new(t0_ns: u64, period_ns: u64) -> Ticker {
        Ticker { t0: t0_ns, period: period_ns.max(1), next: 0 }
    }

    /// The period, ns.
    pub fn period_ns(&self) -> u64 {
        self.period
    }

    /// The index of the next tick.
    pub fn index(&self) -> u64 {
        self.next
    }

    /// The deadline of the next tick.
    pub fn deadline(&self) -> u64 {
        self.t0 + self.next * self.period
    }

    /// Sleeps to the next deadline and completes the tick.
    pub fn wait(&mut self) -> Tick {
        sleep_until(self.deadline());
        self.complete(monotonic_ns())
    }

    /// Completes the next tick as woken at `now_ns` (for a caller that waited its own way).
    pub fn complete(&mut self, now_ns: u64) -> Tick {
        let index = self.next;
        let late_ns = now_ns.saturating_sub(self.deadline());
        let skipped = late_ns / self.period;
        self.next += 1 + skipped;
        Tick { index, late_ns, skipped }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_late_wake_up_skips_the_deadlines_already_past() {
        let mut t = Ticker::new(1_000, 100);
        assert_eq!(t.complete(1_030), Tick { index: 0, late_ns: 30, skipped: 0 });
        assert_eq!(t.deadline(), 1_100);
        // Woken 350 late for tick 1 (due 1100): ticks 2, 3, 4 (1200, 1300, 1400) are past.
        assert_eq!(t.complete(1_450), Tick { index: 1, late_ns: 350, skipped: 3 });
        assert_eq!((t.index(), t.deadline()), (5, 1_500));
        // Exactly one period late: the next deadline is now, so it is skipped too.
        assert_eq!(t.complete(1_600).skipped, 1);
        assert_eq!(t.deadline(), 1_700);
    }
}
