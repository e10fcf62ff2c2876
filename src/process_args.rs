//! Command-line arguments shared by the three loop processes.

use std::path::PathBuf;

use anyhow::bail;
use omnifuzz_common::scenario::Scenario;

/// The arguments every loop process takes.
#[derive(Debug, Clone, clap::Args)]
pub struct LoopArgs {
    /// Scenario name (case-a, …) or TOML path; all three processes must get the same.
    #[arg(long)]
    pub scenario: String,
    /// Prefix of every iceoryx2 service name: loops in different namespaces are
    /// independent.
    #[arg(long)]
    pub namespace: String,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the scenario's loop rate, Hz.
    #[arg(long)]
    pub rate: Option<f64>,
    /// Write a JSON report (message counts) here at exit.
    #[arg(long)]
    pub report: Option<PathBuf>,
    #[command(flatten)]
    pub realtime: ProcessRealtimeArgs,
}

/// The real-time arguments of one measured process (a loop process, a raw-hop side).
#[derive(Debug, Clone, clap::Args)]
pub struct ProcessRealtimeArgs {
    /// Run the cycle loop under SCHED_FIFO at this priority (1–99). If the OS refuses,
    /// the process says so in its log and report and carries on time-shared.
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(u8).range(1..=99))]
    pub fifo: Option<u8>,
    /// Do not mlockall (by default all memory is locked and pre-faulted before the loop).
    #[arg(long)]
    pub no_mlock: bool,
    /// Confine the process to these CPUs (a list as `taskset -c` takes it: 1, 0-1, 0,2).
    #[arg(long, value_name = "CPUS")]
    pub pin: Option<String>,
    /// Busy-poll the input queues instead of sleeping on events (needs a CPU of its own).
    #[arg(long)]
    pub spin: bool,
}

/// A loop process's real-time settings, from its arguments.
#[derive(Debug, Clone, Copy)]
pub struct Realtime {
    pub request: omnifuzz_common::realtime::RealtimeRequest,
    pub wait: omnifuzz_common::ipc::WaitMode,
}

impl LoopArgs {
    /// The scenario with the overrides applied.
    pub fn scenario(&self) -> anyhow::Result<Scenario> {
        let mut s = crate::cli::load_scenario(&self.scenario, self.seed)?;
        if let Some(r) = self.rate {
            if !(1.0..=100_000.0).contains(&r) {
                bail!("--rate {r}: must be between 1 and 100000 Hz");
            }
            s.rate_hz = r;
        }
        omnifuzz_common::ipc::check_namespace(&self.namespace)?;
        Ok(s)
    }

    /// See [`ProcessRealtimeArgs::setup`].
    pub fn realtime(&self, role: &str) -> anyhow::Result<Realtime> {
        self.realtime.setup(role)
    }
}

impl ProcessRealtimeArgs {
    /// Pins the process (first thing, so every thread it starts inherits the set) and
    /// returns the rest of the real-time request, applied later, just before the loop.
    pub fn setup(&self, role: &str) -> anyhow::Result<Realtime> {
        use omnifuzz_common::realtime::{RealtimeRequest, parse_cpu_list, pin_current_thread};
        if let Some(spec) = &self.pin {
            let cpus = parse_cpu_list(spec).map_err(|e| anyhow::anyhow!("--pin {spec}: {e}"))?;
            if let Err(e) = pin_current_thread(&cpus) {
                tracing::warn!(
                    "the {role} cannot be pinned to CPUs {spec} ({e}); it runs where the OS puts it"
                );
            }
        }
        Ok(Realtime {
            request: RealtimeRequest { fifo_priority: self.fifo, lock_memory: !self.no_mlock },
            wait: if self.spin {
                omnifuzz_common::ipc::WaitMode::Spin
            } else {
                omnifuzz_common::ipc::WaitMode::Event
            },
        })
    }
}

/// Runs a process body, printing its error and choosing the exit code.
pub fn exit_with(role: &str, r: anyhow::Result<()>) -> std::process::ExitCode {
    match r {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("omnifuzz-{role}: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
