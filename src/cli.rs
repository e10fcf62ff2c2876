//! Argument definitions of the `omnifuzz` command and their dispatch.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// omnifuzz — a hardware-in-the-loop stand-in and timing benchmark for a fuzzy-controlled
/// omnidirectional robot that dodges a moving obstacle (Asadi et al., "Fuzzy Control of a
/// Mobile Robot in a Dynamic Environment").
#[derive(Debug, Parser)]
#[command(version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Inspect, evaluate and plot Mamdani fuzzy systems stored as MATLAB .fis files.
    #[command(subcommand)]
    Fis(FisCommand),
}

#[derive(Debug, Subcommand)]
pub enum FisCommand {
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
        #[arg(long, value_delimiter = ',', num_args = 2, default_values_t = [1, 2])]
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

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Fis(FisCommand::Eval { file }) => {
            let stdin = std::io::stdin();
            let stdout = std::io::stdout();
            crate::fis_cmd::eval(&file, stdin.lock(), stdout.lock())
        }
        Command::Fis(FisCommand::Show { file }) => {
            let fis = crate::fis_cmd::load(&file)?;
            print!("{}", crate::fis_cmd::describe(&fis));
            Ok(())
        }
        Command::Fis(FisCommand::Plot { file, out, inputs, at, resolution }) => {
            let fis = crate::fis_cmd::load(&file)?;
            let written = crate::plot::fis::plot_all(
                &fis,
                &out,
                (inputs[0], inputs[1]),
                at.as_deref(),
                resolution as usize,
            )?;
            for p in written {
                println!("{}", p.display());
            }
            Ok(())
        }
    }
}
