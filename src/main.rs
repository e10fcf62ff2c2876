//! `omnifuzz`: the launcher and tool CLI. Parses arguments, runs the command, reports errors.

use clap::Parser;

fn main() -> std::process::ExitCode {
    omnifuzz::init_process();
    let cli = omnifuzz::cli::Cli::parse();
    match omnifuzz::cli::run(cli) {
        Ok(code) => code,
        Err(e) => {
            omnifuzz_launcher::note!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
