//! What a benchmark ran on, and what else was running: kernel, CPU, real-time support,
//! and, per measured phase, the load average and the CPU time other tasks (and, on a
//! VM, other tenants: steal time) took.
//!
//! A VM shared with other tenants changes under a benchmark. A phase is flagged as
//! contended when other tasks on this machine used a noticeable share of the CPUs, or
//! the hypervisor stole time from it; the tables then say so, so a noisy run is never
//! read as a clean one. A loop confined to some CPUs is judged on those CPUs as well:
//! a neighbour pinned where the loop runs takes its time from the loop while the machine
//! as a whole looks quiet (two 2-vCPU loops pinned to CPU 1 each use a few % of the
//! machine, and one's deadlines suffer the other's).
//!
//! ```
//! use omnifuzz_launcher::machine::{Machine, Snapshot};
//! let m = Machine::probe();
//! assert!(m.cpus_online >= 1);
//! let before = Snapshot::take();
//! let phase = Snapshot::take().conditions_since(&before, "example");
//! assert!(phase.duration_s >= 0.0);
//! ```

use omnifuzz_common::rusage::Usage;
use serde::Serialize;

/// The machine a benchmark ran on.
#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    /// `uname -r`.
    pub kernel: String,
    /// `uname -v` (names the preemption model).
    pub kernel_version: String,
    /// The kernel is PREEMPT_RT.
    pub preempt_rt: bool,
    /// `/proc/cpuinfo`'s model name.
    pub cpu_model: String,
    /// CPUs online.
    pub cpus_online: usize,
    /// CPUs this process may use (`taskset -p`).
    pub cpus_allowed: String,
    /// CPUs isolated from the scheduler (`isolcpus=`): where busy-polling is safe.
    pub cpus_isolated: String,
    /// The clock source (`tsc`, `kvm-clock`, …).
    pub clocksource: String,
    /// A hypervisor was detected (the `hypervisor` CPU flag).
    pub virtualized: bool,
    /// The host's name.
    pub hostname: String,
}

fn read(path: &str) -> String {
    std::fs::read_to_string(path).map(|s| s.trim().to_string()).unwrap_or_default()
}

impl Machine {
    /// Reads what this machine is.
    pub fn probe() -> Machine {
        let u = rustix::system::uname();
        let s = |c: &std::ffi::CStr| c.to_string_lossy().into_owned();
        let kernel_version = s(u.version());
        let cpuinfo = read("/proc/cpuinfo");
        let field = |name: &str| {
            cpuinfo
                .lines()
                .find(|l| l.starts_with(name))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
                .unwrap_or_default()
        };
        Machine {
            kernel: s(u.release()),
            // Mainline PREEMPT_RT kernels say so in uname -v and in /sys/kernel/realtime.
            preempt_rt: read("/sys/kernel/realtime") == "1" || kernel_version.contains("PREEMPT_RT"),
            kernel_version,
            cpu_model: field("model name"),
            cpus_online: std::thread::available_parallelism()
                .map_or(1, |n| n.get())
                .max(cpuinfo.lines().filter(|l| l.starts_with("processor")).count()),
            cpus_allowed: omnifuzz_common::realtime::format_cpu_list(
                &omnifuzz_common::realtime::allowed_cpus(),
            ),
            cpus_isolated: read("/sys/devices/system/cpu/isolated"),
            clocksource: read("/sys/devices/system/clocksource/clocksource0/current_clocksource"),
            virtualized: field("flags").split_whitespace().any(|f| f == "hypervisor"),
            hostname: s(u.nodename()),
        }
    }
}

/// The CPU counters of `/proc/stat` and this process's own usage, at one moment.
#[derive(Debug, Clone)]
pub struct Snapshot {
    at: std::time::Instant,
    loadavg: [f64; 3],
    /// Ticks (USER_HZ) idle and stolen, all CPUs together, and the number of CPUs.
    idle: u64,
    steal: u64,
    cpus: usize,
    /// Per CPU: its number, ticks idle and stolen.
    per_cpu: Vec<(usize, u64, u64)>,
    /// This process and its reaped children.
    own_cpu_s: f64,
}

/// Parses `/proc/stat`: the aggregate (idle + iowait, steal) ticks and the CPU count.
///
/// Busy time is not read from it: it is sampled at the scheduler tick, and a loop that
/// wakes in step with the tick reads as far busier than it is. Idle time is accounted
/// exactly on a tickless kernel, so busy = elapsed × CPUs − idle − steal.
pub fn parse_proc_stat(text: &str) -> Option<(u64, u64, usize)> {
    let line = text.lines().find(|l| l.starts_with("cpu "))?;
    let (idle, steal) = idle_and_steal(line.split_whitespace().skip(1));
    Some((idle, steal, parse_proc_stat_per_cpu(text).len().max(1)))
}

/// One `/proc/stat` CPU line's counters (after its name): ticks idle (+ iowait) and stolen.
fn idle_and_steal<'a>(fields: impl Iterator<Item = &'a str>) -> (u64, u64) {
    let v: Vec<u64> = fields.map(|x| x.parse().unwrap_or(0)).collect();
    let at = |i: usize| v.get(i).copied().unwrap_or(0);
    // user nice system idle iowait irq softirq steal …
    (at(3) + at(4), at(7))
}

/// Parses `/proc/stat`'s per-CPU lines: each CPU's number, ticks idle (+ iowait) and stolen.
pub fn parse_proc_stat_per_cpu(text: &str) -> Vec<(usize, u64, u64)> {
    text.lines()
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            let cpu = it.next()?.strip_prefix("cpu")?.parse().ok()?;
            let (idle, steal) = idle_and_steal(it);
            Some((cpu, idle, steal))
        })
        .collect()
}

/// Parses `/proc/loadavg`'s three averages.
pub fn parse_loadavg(text: &str) -> [f64; 3] {
    let mut it = text.split_whitespace().map(|x| x.parse::<f64>().unwrap_or(f64::NAN));
    [it.next(), it.next(), it.next()].map(|x| x.unwrap_or(f64::NAN))
}

impl Snapshot {
    /// Reads the machine's counters now.
    pub fn take() -> Snapshot {
        let stat = read("/proc/stat");
        let (idle, steal, cpus) = parse_proc_stat(&stat).unwrap_or((0, 0, 1));
        Snapshot {
            at: std::time::Instant::now(),
            loadavg: parse_loadavg(&read("/proc/loadavg")),
            idle,
            steal,
            cpus,
            per_cpu: parse_proc_stat_per_cpu(&stat),
            own_cpu_s: Usage::now().cpu_s() + Usage::children().cpu_s(),
        }
    }

    /// The conditions of the phase from `start` to this snapshot.
    pub fn conditions_since(&self, start: &Snapshot, phase: &str) -> Conditions {
        self.conditions_on(start, phase, None)
    }

    /// The same, for a phase whose processes were confined to the CPUs `loop_cpus`: the
    /// machine-wide share and, on those CPUs alone, the time neither stolen nor idle nor
    /// ours (all of our own CPU time is counted as spent there, the launcher's too, so
    /// the share of others is if anything low). Either over its limit marks the phase.
    pub fn conditions_on(&self, start: &Snapshot, phase: &str, loop_cpus: Option<&[usize]>) -> Conditions {
        // USER_HZ, the unit /proc/stat counts in: 100 on every Linux seen, but the kernel says.
        let hz = rustix::param::clock_ticks_per_second() as f64;
        let ticks = |a: u64, b: u64| a.saturating_sub(b) as f64;
        let (idle, steal) = (ticks(self.idle, start.idle), ticks(self.steal, start.steal));
        let duration_s = self.at.duration_since(start.at).as_secs_f64();
        let total = (duration_s * hz * self.cpus as f64).max(1.0);
        let busy = (total - idle - steal).max(0.0);
        let own_s = (self.own_cpu_s - start.own_cpu_s).max(0.0);
        let other_s = (busy / hz - own_s).max(0.0);
        let other_pct = 100.0 * other_s * hz / total;
        let steal_pct = 100.0 * steal / total;
        let mut notes = Vec::new();
        if other_pct > OTHER_CPU_LIMIT_PCT {
            notes.push(format!("other tasks used {other_pct:.1}% of the CPUs"));
        }
        let on_loop = loop_cpus.filter(|c| !c.is_empty()).and_then(|set| {
            let sum = |s: &Snapshot| -> Option<(u64, u64)> {
                set.iter().try_fold((0, 0), |(i, t), c| {
                    s.per_cpu.iter().find(|p| p.0 == *c).map(|p| (i + p.1, t + p.2))
                })
            };
            let ((idle1, steal1), (idle0, steal0)) = (sum(self)?, sum(start)?);
            let total = (duration_s * hz * set.len() as f64).max(1.0);
            let busy = (total - ticks(idle1, idle0) - ticks(steal1, steal0)).max(0.0);
            let other_s = (busy / hz - own_s).max(0.0);
            Some(100.0 * other_s * hz / total)
        });
        if let (Some(pct), Some(set)) = (on_loop, loop_cpus)
            && pct > OTHER_CPU_LIMIT_PCT
        {
            notes.push(format!(
                "other tasks used {pct:.1}% of CPU(s) {}, where the loop ran",
                omnifuzz_common::realtime::format_cpu_list(set)
            ));
        }
        if steal_pct > STEAL_LIMIT_PCT {
            notes.push(format!("the hypervisor stole {steal_pct:.1}% of the CPU time (other tenants)"));
        }
        Conditions {
            phase: phase.to_string(),
            duration_s,
            load_before: start.loadavg,
            load_after: self.loadavg,
            own_cpu_s: own_s,
            other_cpu_pct: other_pct,
            loop_cpus: loop_cpus.map(omnifuzz_common::realtime::format_cpu_list),
            loop_cpus_other_pct: on_loop,
            steal_pct,
            clean: notes.is_empty(),
            notes,
        }
    }
}

/// Above this share of all CPUs used by other tasks, a phase is contended. Start-up and
/// shutdown of our own processes are inside "own", so a quiet machine reads ~0–1%.
pub const OTHER_CPU_LIMIT_PCT: f64 = 5.0;
/// Above this share of stolen time, a phase is contended.
pub const STEAL_LIMIT_PCT: f64 = 2.0;

/// What else the machine was doing during one phase.
#[derive(Debug, Clone, Serialize)]
pub struct Conditions {
    /// The phase.
    pub phase: String,
    /// Its length, s.
    pub duration_s: f64,
    /// 1-, 5- and 15-minute load averages before and after.
    pub load_before: [f64; 3],
    /// Load averages after.
    pub load_after: [f64; 3],
    /// CPU time of this process and its children in the phase, s.
    pub own_cpu_s: f64,
    /// Share of all CPUs busy with anything else, %.
    pub other_cpu_pct: f64,
    /// The CPUs the phase's processes were confined to, if they were.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loop_cpus: Option<String>,
    /// Share of those CPUs busy with anything else, %.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loop_cpus_other_pct: Option<f64>,
    /// Share of CPU time the hypervisor gave to other guests, %.
    pub steal_pct: f64,
    /// Nothing else used more than 5% of the CPUs (or of the loop's) and steal stayed under 2%.
    pub clean: bool,
    /// Why not, if not.
    pub notes: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proc_stat_and_loadavg_parse() {
        let stat = "cpu  100 5 50 1000 20 3 2 7 0 0\ncpu0 50 2 25 500 10 1 1 3 0 0\ncpu1 50 3 25 500 10 2 1 4 0 0\nintr 5\n";
        assert_eq!(parse_proc_stat(stat), Some((1020, 7, 2)));
        assert_eq!(parse_proc_stat("intr 1 2 3"), None);
        let l = parse_loadavg("0.52 0.61 1.05 2/345 6789\n");
        assert_eq!(l, [0.52, 0.61, 1.05]);
        assert!(parse_loadavg("").iter().all(|x| x.is_nan()));
    }

    #[test]
    fn a_busy_neighbour_marks_the_phase_contended() {
        let t = std::time::Instant::now();
        let quiet = Snapshot {
            at: t,
            loadavg: [0.0; 3],
            idle: 0,
            steal: 0,
            cpus: 2,
            per_cpu: Vec::new(),
            own_cpu_s: 0.0,
        };
        // 10 s on 2 CPUs = 2000 ticks: 400 busy of which 1 s (100 ticks) our own, 100 stolen.
        let at = t + std::time::Duration::from_secs(10);
        let later = Snapshot { at, idle: 1500, steal: 100, own_cpu_s: 1.0, ..quiet.clone() };
        let c = later.conditions_since(&quiet, "loop");
        assert!((c.other_cpu_pct - 15.0).abs() < 1e-6, "{c:?}");
        assert!((c.steal_pct - 5.0).abs() < 1e-6);
        assert!(!c.clean && c.notes.len() == 2);
        let own_only = Snapshot { at, idle: 1900, steal: 0, own_cpu_s: 1.0, ..quiet.clone() };
        assert!(own_only.conditions_since(&quiet, "loop").clean);
    }

    #[test]
    fn a_neighbour_on_the_loop_s_cpu_marks_the_phase_though_the_machine_looks_quiet() {
        let stat = "cpu  100 5 50 1000 20 3 2 7 0 0\ncpu0 50 2 25 500 10 1 1 3 0 0\ncpu1 50 3 25 500 10 2 1 4 0 0\nintr 5\n";
        assert_eq!(parse_proc_stat_per_cpu(stat), vec![(0, 510, 3), (1, 510, 4)]);
        let t = std::time::Instant::now();
        let start = |per_cpu| Snapshot {
            at: t,
            loadavg: [0.0; 3],
            idle: 0,
            steal: 0,
            cpus: 2,
            per_cpu,
            own_cpu_s: 0.0,
        };
        let quiet = start(vec![(0, 0, 0), (1, 0, 0)]);
        // 10 s on 2 CPUs (1000 ticks each): our loop on CPU 1 took 0.5 s, a neighbour
        // pinned there 0.8 s (8 % of CPU 1, 4 % of the machine); CPU 0 idle.
        let at = t + std::time::Duration::from_secs(10);
        let later = Snapshot {
            at,
            idle: 1000 + 870,
            per_cpu: vec![(0, 1000, 0), (1, 870, 0)],
            own_cpu_s: 0.5,
            ..quiet.clone()
        };
        let machine = later.conditions_since(&quiet, "loop");
        assert!(machine.clean && (machine.other_cpu_pct - 4.0).abs() < 1e-6, "{machine:?}");
        let on_loop = later.conditions_on(&quiet, "loop", Some(&[1]));
        assert!((on_loop.loop_cpus_other_pct.unwrap() - 8.0).abs() < 1e-6, "{on_loop:?}");
        assert!(!on_loop.clean && on_loop.notes[0].contains("CPU(s) 1, where the loop ran"), "{on_loop:?}");
        // The same neighbour on the other CPU leaves the loop's alone.
        let elsewhere = Snapshot { per_cpu: vec![(0, 920, 0), (1, 950, 0)], ..later.clone() };
        assert!(elsewhere.conditions_on(&quiet, "loop", Some(&[1])).clean);
        // A CPU the counters do not list: judged machine-wide only.
        assert_eq!(later.conditions_on(&quiet, "loop", Some(&[7])).loop_cpus_other_pct, None);
    }
}
