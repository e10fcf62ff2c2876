//! `omnifuzz child` (hidden): one loop process, as the launcher starts it.

use std::path::PathBuf;
use std::process::ExitCode;

use omnifuzz_common::mode::Role;

/// `omnifuzz child` (hidden): what the launcher starts.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// plant, estimator or controller.
    pub role: Role,
    /// The effective scenario file the launcher wrote.
    #[arg(long)]
    pub scenario: PathBuf,
    /// The process's options (JSON, as `ChildOptions` serializes).
    #[arg(long)]
    pub options: String,
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    omnifuzz_launcher::child::run_from_launcher(a.role, &a.scenario, &a.options).map(ExitCode::from)
}
