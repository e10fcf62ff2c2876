//! Real-time set-up of a loop process: SCHED_FIFO, mlockall, a pre-faulted stack and the
//! smallest timer slack — each asked for, and each refusal reported instead of fatal.
//!
//! A process (or thread) calls [`RealtimeRequest::apply`] once, after its start-up
//! allocations and before its cycle loop, and keeps the [`RealtimeStatus`] for its report:
//! a benchmark must say what it actually got, not what it asked for. Scheduling policy
//! and timer slack are per thread on Linux, so a helper thread spawned *before* `apply`
//! (the plant's log writer) stays an ordinary time-shared thread.
//!
//! ```
//! use omnifuzz_common::realtime::RealtimeRequest;
//! // No FIFO, no locking: only the timer slack and the stack pre-fault, which never fail.
//! let status = RealtimeRequest::default().apply();
//! assert!(!status.fifo.requested && !status.mlockall.requested);
//! assert_eq!(status.timer_slack_ns, Some(1));
//! ```

use serde::{Deserialize, Serialize};

/// What a process asks of the OS.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RealtimeRequest {
    /// SCHED_FIFO at this priority (1–99) for the calling thread.
    pub fifo_priority: Option<u8>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE): no page of the process is ever paged out, and
    /// every later mapping is populated when made, so the loop takes no page faults.
    pub lock_memory: bool,
}

/// Whether one request was granted.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Grant {
    /// It was asked for.
    pub requested: bool,
    /// The OS granted it.
    pub granted: bool,
    /// The OS's answer when refused.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl Grant {
    fn from(requested: bool, r: Result<(), String>) -> Grant {
        match (requested, r) {
            (false, _) => Grant::default(),
            (true, Ok(())) => Grant { requested, granted: true, error: None },
            (true, Err(e)) => Grant { requested, granted: false, error: Some(e) },
        }
    }

    /// "granted", "refused (EPERM…)", or "not requested".
    pub fn describe(&self) -> String {
        match (self.requested, self.granted, &self.error) {
            (false, _, _) => "not requested".into(),
            (true, true, _) => "granted".into(),
            (true, false, e) => format!("refused ({})", e.as_deref().unwrap_or("unknown")),
        }
    }
}

/// What the process got.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RealtimeStatus {
    /// The SCHED_FIFO priority asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fifo_priority: Option<u8>,
    /// SCHED_FIFO.
    pub fifo: Grant,
    /// mlockall.
    pub mlockall: Grant,
    /// The thread's timer slack after set-up (None if it could not be read).
    pub timer_slack_ns: Option<u64>,
    /// The CPUs the thread may run on.
    pub cpus: Vec<usize>,
}

/// How deep a cycle loop's stack may get, pre-faulted so its first deep call does not
/// fault. Generous: the loops here use a few KiB.
const STACK_PREFAULT_BYTES: usize = 256 * 1024;

impl RealtimeRequest {
    /// Applies the request to the calling thread (and, for mlockall, the process).
    pub fn apply(&self) -> RealtimeStatus {
        // Ordinary threads have 50 µs of timer slack: every clock_nanosleep and ppoll may
        // wake that much late. A tick wants none (SCHED_FIFO threads have none anyway);
        // 1 ns is the smallest value, 0 would mean "the default".
        let _ = rustix::thread::set_current_timer_slack(std::num::NonZeroU64::new(1));
        let mlockall =
            Grant::from(self.lock_memory, if self.lock_memory { lock_all_memory() } else { Ok(()) });
        prefault_stack();
        let fifo = Grant::from(
            self.fifo_priority.is_some(),
            match self.fifo_priority {
                Some(p) => set_fifo(p),
                None => Ok(()),
            },
        );
        RealtimeStatus {
            fifo_priority: self.fifo_priority,
            fifo,
            mlockall,
            timer_slack_ns: rustix::thread::current_timer_slack().ok(),
            cpus: allowed_cpus(),
        }
    }
}

fn lock_all_memory() -> Result<(), String> {
    use rustix::mm::{MlockAllFlags, mlockall, munlockall};
    mlockall(MlockAllFlags::CURRENT | MlockAllFlags::FUTURE).map_err(|e| {
        // A refused MCL_FUTURE may be half set; left so, every later allocation past the
        // locked-memory limit would fail. Undo it.
        let _ = munlockall();
        format!("mlockall: {e}")
    })
}

/// Undoes mlockall (for a process that locked memory for one measured phase only).
pub fn unlock_memory() {
    let _ = rustix::mm::munlockall();
}

/// Touches the next [`STACK_PREFAULT_BYTES`] of stack, so those pages are present (and,
/// after mlockall, locked) before the loop needs them.
#[inline(never)]
fn prefault_stack() {
    let mut block = [0u8; STACK_PREFAULT_BYTES];
    // Writing through black_box keeps the compiler from eliding the touch.
    for i in (0..block.len()).step_by(4096) {
        block[i] = 1;
    }
    std::hint::black_box(&mut block);
}

/// SCHED_FIFO at `priority` for the calling thread.
fn set_fifo(priority: u8) -> Result<(), String> {
    if !(1..=99).contains(&priority) {
        return Err(format!("priority {priority} is outside 1–99"));
    }
    let param = libc::sched_param { sched_priority: i32::from(priority) };
    // SAFETY: `param` is a valid, initialised sched_param that outlives the call; pid 0
    // is the calling thread. rustix has no wrapper for sched_setscheduler.
    let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if r == 0 { Ok(()) } else { Err(format!("sched_setscheduler: {}", std::io::Error::last_os_error())) }
}

/// The CPUs the calling thread may run on.
pub fn allowed_cpus() -> Vec<usize> {
    match rustix::thread::sched_getaffinity(None) {
        Ok(set) => (0..rustix::thread::CpuSet::MAX_CPU).filter(|&c| set.is_set(c)).collect(),
        Err(_) => Vec::new(),
    }
}

/// Confines the calling thread to `cpus`.
pub fn pin_current_thread(cpus: &[usize]) -> Result<(), String> {
    let mut set = rustix::thread::CpuSet::new();
    for &c in cpus {
        set.set(c);
    }
    rustix::thread::sched_setaffinity(None, &set).map_err(|e| format!("sched_setaffinity: {e}"))
}

/// Parses a CPU list as `taskset -c` takes it: `1`, `0,2`, `0-3`, `0-1,4`.
pub fn parse_cpu_list(spec: &str) -> Result<Vec<usize>, String> {
    let mut cpus = Vec::new();
    for part in spec.split(',').map(str::trim) {
        let num = |s: &str| -> Result<usize, String> {
            let c: usize = s.trim().parse().map_err(|_| format!("'{s}' is not a CPU number"))?;
            if c >= rustix::thread::CpuSet::MAX_CPU {
                return Err(format!("CPU {c} is beyond the largest the OS supports"));
            }
            Ok(c)
        };
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (num(a)?, num(b)?);
                if a > b {
                    return Err(format!("'{part}': a range goes from low to high"));
                }
                cpus.extend(a..=b);
            }
            None if part.is_empty() => return Err(format!("'{spec}': empty entry in the CPU list")),
            None => cpus.push(num(part)?),
        }
    }
    cpus.sort_unstable();
    cpus.dedup();
    Ok(cpus)
}

/// Formats a CPU list compactly (`0-3,6`).
pub fn format_cpu_list(cpus: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < cpus.len() {
        let start = cpus[i];
        while i + 1 < cpus.len() && cpus[i + 1] == cpus[i] + 1 {
            i += 1;
        }
        out.push(if cpus[i] == start { start.to_string() } else { format!("{start}-{}", cpus[i]) });
        i += 1;
    }
    out.join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists_parse_like_taskset_and_round_trip() {
        assert_eq!(parse_cpu_list("1"), Ok(vec![1]));
        assert_eq!(parse_cpu_list("0-3,6, 2"), Ok(vec![0, 1, 2, 3, 6]));
        assert_eq!(format_cpu_list(&[0, 1, 2, 3, 6, 8, 9]), "0-3,6,8-9");
        for bad in ["", "a", "3-1", "1,,2", "-1", "100000"] {
            assert!(parse_cpu_list(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn a_refused_priority_is_reported_not_fatal() {
        let s = RealtimeRequest { fifo_priority: Some(0), lock_memory: false }.apply();
        assert!(s.fifo.requested && !s.fifo.granted);
        assert!(s.fifo.describe().starts_with("refused"), "{}", s.fifo.describe());
        assert!(!s.cpus.is_empty());
    }
}
