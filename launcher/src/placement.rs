//! Where the three processes run. The loop is a chain — only one process works at a time
//! — and on these 2-vCPU VMs waking a process on another vCPU costs tens of µs against
//! ~1 µs on the same one: measured, one core halves the loop's latency (docs/benchmarks.md), so all three share one CPU by default.
//!
//! ```
//! use omnifuzz_launcher::{Placement, RealtimeOptions, assign_cpus};
//! let rt = RealtimeOptions { pin: Some(vec![0]), ..Default::default() };
//! let (cpus, _) = assign_cpus(Placement::Spread, &rt)?;
//! assert!(cpus.iter().all(|(_, c)| c.as_deref() == Some(&[0][..])));
//! assert_eq!(omnifuzz_launcher::placement::confined_to(&cpus), Some(vec![0]));
//! let (spread, _) = assign_cpus(Placement::Spread, &RealtimeOptions::default())?;
//! assert_eq!(omnifuzz_launcher::placement::confined_to(&spread), None);
//! assert!(assign_cpus(Placement::SameCore(Some(4096)), &RealtimeOptions::default()).is_err());
//! # Ok::<(), anyhow::Error>(())
//! ```

use anyhow::bail;
use omnifuzz_common::mode::Role;
use omnifuzz_common::realtime::{allowed_cpus, format_cpu_list};

use crate::roles::PerRole;

/// Where the three processes run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Placement {
    /// All three pinned to one CPU (this one, or the last the launcher may use).
    SameCore(Option<usize>),
    /// Left to the scheduler.
    Spread,
}

/// The CPUs each process is confined to (None: anywhere).
pub type CpuAssignment = PerRole<Option<Vec<usize>>>;

/// Checks that every CPU of `cpus` may be used here.
fn check_available(flag: &str, cpus: &[usize], allowed: &[usize]) -> anyhow::Result<()> {
    if cpus.is_empty() {
        bail!("{flag}: the CPU list is empty");
    }
    if let Some(c) = cpus.iter().find(|c| !allowed.is_empty() && !allowed.contains(c)) {
        bail!(
            "{flag}: CPU {c} is not available here (this process may use CPUs {})",
            format_cpu_list(allowed)
        );
    }
    Ok(())
}

/// Decides where each process runs. Spinning processes get a CPU each when there are
/// enough; under SCHED_FIFO a spinning process sharing a CPU would starve the others, so
/// that is refused. Returns the assignment and warnings to print.
pub fn assign_cpus(
    placement: Placement,
    rt: &RealtimeOptions,
) -> anyhow::Result<(CpuAssignment, Vec<String>)> {
    let allowed = allowed_cpus();
    let mut warnings = Vec::new();
    let set: Option<Vec<usize>> = match (&rt.pin, placement) {
        (Some(pin), _) => {
            check_available("--pin", pin, &allowed)?;
            Some(pin.clone())
        }
        (None, Placement::SameCore(Some(cpu))) => {
            check_available("--cpu", &[cpu], &allowed)?;
            Some(vec![cpu])
        }
        (None, Placement::SameCore(None)) => allowed.last().map(|&c| vec![c]),
        (None, Placement::Spread) => None,
    };
    if !rt.spin {
        return Ok((PerRole::from_fn(|_| set.clone()), warnings));
    }
    let pool = set.clone().unwrap_or_else(|| allowed.clone());
    if pool.len() >= Role::ALL.len() {
        // One CPU each, in the order a cycle passes along: plant, estimator, controller.
        let mut next = pool.iter();
        return Ok((PerRole::from_fn(|_| next.next().map(|&c| vec![c])), warnings));
    }
    if rt.fifo.is_some() {
        bail!(
            "--spin with --fifo needs a CPU for each of the three processes, but only CPUs {} are available: \
             a busy-polling SCHED_FIFO process never yields its CPU and would starve the others",
            format_cpu_list(&pool)
        );
    }
    warnings.push(format!(
        "--spin: three processes share CPUs {}; the spinning ones take CPU time from the others \
         (measure with it, do not deploy it)",
        format_cpu_list(&pool)
    ));
    Ok((PerRole::from_fn(|_| set.clone()), warnings))
}

/// "all on CPU 1", "plant on CPU 0, estimator on CPU 1, …", or "placement left to the OS".
pub fn describe_cpus(cpus: &CpuAssignment) -> String {
    let all: Vec<&Option<Vec<usize>>> = cpus.iter().map(|(_, c)| c).collect();
    if all.iter().all(|c| c.is_none()) {
        return "placement left to the OS".into();
    }
    if let Some(a) = all[0]
        && all.iter().all(|c| c.as_ref() == Some(a))
    {
        return format!("all on CPU{} {}", if a.len() > 1 { "s" } else { "" }, format_cpu_list(a));
    }
    cpus.iter()
        .map(|(r, c)| match c {
            Some(c) => format!("{r} on CPU {}", format_cpu_list(c)),
            None => format!("{r} anywhere"),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The CPUs the three processes are confined to together, sorted, if every one of them
/// is confined (`None` when any is left to the OS).
pub fn confined_to(cpus: &CpuAssignment) -> Option<Vec<usize>> {
    let sets = cpus.iter().map(|(_, c)| c.clone()).collect::<Option<Vec<_>>>()?;
    let mut all = sets.concat();
    all.sort_unstable();
    all.dedup();
    Some(all)
}

/// SCHED_FIFO, CPU pinning, memory locking and busy-polling for the three processes.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RealtimeOptions {
    /// SCHED_FIFO priority of every process's cycle loop.
    pub fifo: Option<u8>,
    /// CPUs the processes are confined to; overrides the placement.
    pub pin: Option<Vec<usize>>,
    /// Busy-poll instead of sleeping on events.
    pub spin: bool,
    /// Do not mlockall.
    pub no_mlock: bool,
}
