//! CLOCK_MONOTONIC in nanoseconds, and sleeping to an absolute deadline on it: the clock
//! every hop timestamp is taken from, shared by all processes of one machine.

use rustix::time::{ClockId, Timespec};

/// CLOCK_MONOTONIC now, ns.
pub fn monotonic_ns() -> u64 {
    let t = rustix::time::clock_gettime(ClockId::Monotonic);
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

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
