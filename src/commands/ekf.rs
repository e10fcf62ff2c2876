//! `omnifuzz ekf`: the extended Kalman filter's tools.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Subcommand;

/// `omnifuzz ekf`.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the estimator on a measurement CSV (t,u,v,valid — as `sim` writes it) with a
    /// scenario's camera and filter settings; write the estimates as CSV.
    Replay {
        /// Scenario name or path (its camera, filter settings and rate are used).
        #[arg(long)]
        scenario: String,
        /// The measurements.
        measurements: PathBuf,
        /// Output CSV [default: stdout].
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// Runs the command.
pub fn run(c: Command) -> anyhow::Result<ExitCode> {
    let Command::Replay { scenario, measurements, out } = c;
    let s = omnifuzz_launcher::catalog::load_scenario(&scenario, None)?;
    let rows = match out {
        Some(p) => {
            let f = std::fs::File::create(&p)
                .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", p.display()))?;
            crate::replay::replay(&s, &measurements, &mut std::io::BufWriter::new(f))?
        }
        None => crate::replay::replay(&s, &measurements, &mut std::io::stdout().lock())?,
    };
    omnifuzz_launcher::note!("replayed {rows} frames");
    Ok(ExitCode::SUCCESS)
}
