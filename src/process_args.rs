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
