//! What a process cost the machine over its measured window: CPU time, peak resident
//! memory, page faults and context switches (getrusage), as ROS 2's real-time demos
//! report them.
//!
//! A process takes a [`Usage::now`] when its cycle loop starts and another when it ends;
//! [`Usage::since`] is the window. Start-up (mapping shared memory, allocating
//! histograms) faults by nature; a loop that keeps faulting after it is locked and
//! pre-faulted is a loop with a hidden allocation or a first-touched buffer.
//!
//! ```
//! use omnifuzz_common::rusage::Usage;
//! let start = Usage::now();
//! let v: Vec<u8> = vec![1; 1 << 20];
//! let window = Usage::now().since(&start);
//! assert!(window.max_rss_kib >= start.max_rss_kib);
//! # drop(v);
//! ```

use serde::{Deserialize, Serialize};

/// getrusage(RUSAGE_SELF): every thread of the process.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Usage {
    /// CPU time in user mode, s.
    pub user_cpu_s: f64,
    /// CPU time in the kernel, s.
    pub system_cpu_s: f64,
    /// Peak resident set size so far, KiB (a high-water mark: not a difference).
    pub max_rss_kib: u64,
    /// Page faults served without I/O.
    pub minor_faults: u64,
    /// Page faults that needed I/O.
    pub major_faults: u64,
    /// Context switches the process asked for (it waited).
    pub voluntary_switches: u64,
    /// Context switches forced on it (preempted).
    pub involuntary_switches: u64,
}

impl Usage {
    /// The process's usage so far.
    pub fn now() -> Usage {
        Usage::of(libc::RUSAGE_SELF)
    }

    /// The usage of the process's children that have been waited for (RUSAGE_CHILDREN).
    pub fn children() -> Usage {
        Usage::of(libc::RUSAGE_CHILDREN)
    }

    /// The calling thread's usage (RUSAGE_THREAD); its peak RSS is the process's.
    pub fn thread() -> Usage {
        Usage::of(libc::RUSAGE_THREAD)
    }

    fn of(who: libc::c_int) -> Usage {
        // SAFETY: an all-zero rusage is a valid value of this plain C struct.
        let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
        // SAFETY: `ru` is a valid, writable rusage for the duration of the call; rustix
        // has no getrusage.
        if unsafe { libc::getrusage(who, &mut ru) } != 0 {
            return Usage::default();
        }
        let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        // ru_maxrss of a process started by fork + exec begins at its parent's peak (the
        // kernel carries it over exec), so a small child of a big launcher would report
        // the launcher's size. The memory map's own peak, VmHWM, starts fresh at exec.
        let max_rss_kib = match who {
            libc::RUSAGE_CHILDREN => ru.ru_maxrss.max(0) as u64,
            _ => vm_hwm_kib().unwrap_or(ru.ru_maxrss.max(0) as u64),
        };
        Usage {
            user_cpu_s: secs(ru.ru_utime),
            system_cpu_s: secs(ru.ru_stime),
            max_rss_kib,
            minor_faults: ru.ru_minflt.max(0) as u64,
            major_faults: ru.ru_majflt.max(0) as u64,
            voluntary_switches: ru.ru_nvcsw.max(0) as u64,
            involuntary_switches: ru.ru_nivcsw.max(0) as u64,
        }
    }

    /// CPU time, user and system, s.
    pub fn cpu_s(&self) -> f64 {
        self.user_cpu_s + self.system_cpu_s
    }

    /// The usage between `start` and `self`; the peak RSS is the one at `self`.
    pub fn since(&self, start: &Usage) -> Usage {
        Usage {
            user_cpu_s: (self.user_cpu_s - start.user_cpu_s).max(0.0),
            system_cpu_s: (self.system_cpu_s - start.system_cpu_s).max(0.0),
            max_rss_kib: self.max_rss_kib,
            minor_faults: self.minor_faults.saturating_sub(start.minor_faults),
            major_faults: self.major_faults.saturating_sub(start.major_faults),
            voluntary_switches: self.voluntary_switches.saturating_sub(start.voluntary_switches),
            involuntary_switches: self.involuntary_switches.saturating_sub(start.involuntary_switches),
        }
    }
}

/// `VmHWM` of `/proc/self/status`: this process image's peak resident set, KiB.
fn vm_hwm_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    parse_vm_hwm(&status)
}

fn parse_vm_hwm(status: &str) -> Option<u64> {
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// A process's usage: its start-up, and its measured window (the cycle loop).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessUsage {
    /// From the process's start to its window's.
    pub startup: Usage,
    /// Over the window.
    pub window: Usage,
    /// Length of the window, s.
    pub window_s: f64,
}

/// Takes the two snapshots of a window.
#[derive(Debug, Clone, Copy)]
pub struct Window {
    startup: Usage,
    started_ns: u64,
}

impl Window {
    /// Opens the window now: everything before is start-up.
    pub fn open() -> Window {
        Window { startup: Usage::now(), started_ns: crate::clock::monotonic_ns() }
    }

    /// Closes the window now.
    pub fn close(&self) -> ProcessUsage {
        ProcessUsage {
            startup: self.startup,
            window: Usage::now().since(&self.startup),
            window_s: (crate::clock::monotonic_ns() - self.started_ns) as f64 * 1e-9,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peak_rss_is_read_from_proc_status() {
        assert_eq!(parse_vm_hwm("Name:\tx\nVmPeak:\t  9000 kB\nVmHWM:\t    1234 kB\n"), Some(1234));
        assert_eq!(parse_vm_hwm("Name:\tx\n"), None);
    }

    #[test]
    fn touching_fresh_memory_shows_as_minor_faults_and_cpu_time() {
        let start = Usage::now();
        // 8 MiB of fresh pages, written once each: at least one fault per few pages even
        // with transparent huge pages.
        let mut v: Vec<u8> = Vec::with_capacity(8 << 20);
        v.resize(8 << 20, 1);
        let mut x = 0u64;
        for i in 0..2_000_000u64 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(i);
        }
        std::hint::black_box((x, &v));
        let w = Usage::now().since(&start);
        assert!(w.minor_faults > 0, "{w:?}");
        assert!(w.user_cpu_s + w.system_cpu_s > 0.0, "{w:?}");
        assert!(w.max_rss_kib >= 8 << 10, "{w:?}");
    }
}
