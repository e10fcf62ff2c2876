//! `omnifuzz export`: a run directory's logs for other tools.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Subcommand;

/// `omnifuzz export`.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Write a run directory's logs as MCAP for Foxglove (docs/mcap.md): the robot's pose,
    /// a 3D scene, every cycle's record and, for `run`, every tick's timing.
    Mcap {
        /// A directory `sim` or `run` wrote (trajectory.csv, scenario.toml).
        dir: PathBuf,
        /// Output file [default: DIR/run.mcap].
        #[arg(long)]
        out: Option<PathBuf>,
        /// The scenario the run used [default: DIR/scenario.toml].
        #[arg(long)]
        scenario: Option<String>,
    },
}

/// Runs the command.
pub fn run(c: Command) -> anyhow::Result<ExitCode> {
    let Command::Mcap { dir, out, scenario } = c;
    anyhow::ensure!(dir.is_dir(), "{}: no such run directory", dir.display());
    let s = match scenario {
        Some(name) => omnifuzz_launcher::catalog::load_scenario(&name, None)?,
        None => {
            let p = dir.join("scenario.toml");
            anyhow::ensure!(
                p.is_file(),
                "{}: no scenario.toml (written by sim and run); name the run's scenario with --scenario",
                dir.display()
            );
            omnifuzz_common::scenario::Scenario::from_file(&p)?
        }
    };
    let out = out.unwrap_or_else(|| dir.join("run.mcap"));
    let w = crate::mcap::export(&dir, &s, &out)?;
    omnifuzz_launcher::output::print(&w.line(&out)).map(|()| ExitCode::SUCCESS)
}
