//! `omnifuzz fis`: inspect, evaluate and plot Mamdani systems.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::bail;
use clap::Subcommand;

/// `omnifuzz fis`.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Evaluate a FIS on rows read from stdin.
    ///
    /// Each line holds the input values, whitespace separated, in the file's input order;
    /// each answer line holds the output values in shortest round-trip precision. Blank
    /// lines are skipped. Inputs outside a variable's range are clamped to it. A row where
    /// no rule fires gets the output range's midpoint (as MATLAB does) and a warning on
    /// stderr naming the line.
    Eval {
        /// The .fis file.
        file: PathBuf,
    },
    /// Print a readable summary: methods, variables, terms and the rules in words.
    Show {
        /// The .fis file.
        file: PathBuf,
    },
    /// Draw the membership functions of every variable and the output surface as PNGs.
    Plot {
        /// The .fis file.
        file: PathBuf,
        /// Directory for the PNG files (created if missing).
        #[arg(long, default_value = "runs/fis-plot")]
        out: PathBuf,
        /// The two inputs (1-based) the surface is drawn over, for systems with two or
        /// more inputs.
        #[arg(long, value_delimiter = ',', num_args = 1..=2, default_values_t = [1, 2])]
        inputs: Vec<usize>,
        /// Values of all inputs, in order; those not on the surface's axes are held at
        /// these. Default: each range's midpoint.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        at: Option<Vec<f64>>,
        /// Grid points per axis of the surface.
        #[arg(long, default_value_t = 121, value_parser = clap::value_parser!(u32).range(2..=2000))]
        resolution: u32,
    },
}

/// Runs the command.
pub fn run(c: Command) -> anyhow::Result<ExitCode> {
    match c {
        Command::Eval { file } => {
            crate::fis_cmd::eval(&file, std::io::stdin().lock(), std::io::stdout().lock())?;
        }
        Command::Show { file } => {
            let fis = crate::fis_cmd::load(&file)?;
            omnifuzz_launcher::output::print(&crate::fis_cmd::describe(&fis))?;
        }
        Command::Plot { file, out, inputs, at, resolution } => {
            // `--inputs 1,2` and `--inputs 1 2` alike.
            if inputs.len() != 2 {
                bail!("--inputs takes two input numbers, as 1,2 or 1 2; got {inputs:?}");
            }
            let fis = crate::fis_cmd::load(&file)?;
            let written = crate::plot::fis::plot_all(
                &fis,
                &out,
                (inputs[0], inputs[1]),
                at.as_deref(),
                resolution as usize,
            )?;
            let list: String = written.iter().map(|p| format!("{}\n", p.display())).collect();
            omnifuzz_launcher::output::print(&list)?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
