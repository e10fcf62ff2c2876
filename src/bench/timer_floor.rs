//! The timer floor: how late the OS wakes a periodic thread that sleeps to absolute
//! deadlines — the best any loop ticking on this machine can do.
//!
//! The thread ticks exactly as the plant does, through the same
//! [`omnifuzz_common::clock::Ticker`]: deadline `t0 + k·T` on CLOCK_MONOTONIC,
//! `clock_nanosleep(TIMER_ABSTIME)`, deadlines already past skipped as cyclictest skips
//! them, on the same CPU with the same scheduling policy, memory locking and timer slack.
//! It does no work between ticks, so its lateness is the OS's alone. A wake-up a whole
//! period late or more is a deadline any loop would have missed:
//! [`FloorResult::late_periods`] is what the loop's deadline misses are judged against.
//!
//! ```
//! use omnifuzz::bench::timer_floor::{FloorOptions, measure};
//! let r = measure(&FloorOptions { rate_hz: 2000.0, duration_s: 0.05, ..Default::default() }, &|| false);
//! // Every one of the 100 deadlines was either woken for or skipped after a late wake-up.
//! assert!(r.ticks <= 100 && r.ticks + r.skipped_periods >= 100);
//! assert!(r.late_periods <= r.ticks);
//! ```

use hdrhistogram::Histogram;
use omnifuzz_common::clock::{Ticker, monotonic_ns};
use omnifuzz_common::latency;
use omnifuzz_common::realtime::{RealtimeRequest, RealtimeStatus, pin_current_thread};
use omnifuzz_common::rusage::{ProcessUsage, Usage};

/// What to measure, and under which settings.
#[derive(Debug, Clone, Default)]
pub struct FloorOptions {
    /// Wake-ups per second.
    pub rate_hz: f64,
    /// How long, s.
    pub duration_s: f64,
    /// The plant's CPUs (None: anywhere).
    pub cpus: Option<Vec<usize>>,
    /// SCHED_FIFO and mlockall for the thread.
    pub realtime: RealtimeRequest,
}

/// Wake-up lateness at one rate.
#[derive(Debug, Clone)]
pub struct FloorResult {
    /// How late each wake-up was, ns.
    pub lateness: Histogram<u64>,
    /// Wake-ups measured.
    pub ticks: u64,
    /// Wake-ups one period or more after their deadline.
    pub late_periods: u64,
    /// Deadlines skipped after those.
    pub skipped_periods: u64,
    /// What the OS granted.
    pub realtime: RealtimeStatus,
    /// The thread's own usage over its ticks.
    pub usage: omnifuzz_common::rusage::ProcessUsage,
}

/// Runs the periodic thread for `duration_s` (or until `stop()`); blocks until done.
pub fn measure(o: &FloorOptions, stop: &(dyn Fn() -> bool + Sync)) -> FloorResult {
    std::thread::scope(|scope| {
        scope
            .spawn(|| {
                if let Some(c) = &o.cpus
                    && let Err(e) = pin_current_thread(c)
                {
                    tracing::warn!("timer floor: cannot pin to the plant's CPUs ({e})");
                }
                let realtime = o.realtime.apply();
                let period = (1e9 / o.rate_hz).round().max(1.0) as u64;
                let n = (o.duration_s * o.rate_hz).round() as u64;
                let mut lateness = latency::histogram();
                let (mut late_periods, mut skipped_periods, mut ticks) = (0, 0, 0);
                // The plant's start: two periods (at least 1 ms) of slack after set-up.
                let mut ticker = Ticker::new(monotonic_ns() + 2 * period.max(1_000_000), period);
                let (start, started_ns) = (Usage::thread(), monotonic_ns());
                while ticker.index() < n {
                    let tick = ticker.wait();
                    latency::record(&mut lateness, tick.late_ns);
                    late_periods += (tick.skipped > 0) as u64;
                    // Deadlines past the run's last are not the run's.
                    skipped_periods += tick.skipped.min(n - 1 - tick.index);
                    ticks += 1;
                    if ticks % 1024 == 0 && stop() {
                        break;
                    }
                }
                let usage = ProcessUsage {
                    startup: start,
                    window: Usage::thread().since(&start),
                    window_s: (monotonic_ns() - started_ns) as f64 * 1e-9,
                };
                // The bench process locked its memory for this phase only: its later
                // allocations (the loop's logs it reads back) need not be resident.
                if realtime.mlockall.granted {
                    omnifuzz_common::realtime::unlock_memory();
                }
                FloorResult { lateness, ticks, late_periods, skipped_periods, realtime, usage }
            })
            .join()
            .expect("the timer-floor thread does not panic")
    })
}
