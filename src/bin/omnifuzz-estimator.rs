//! `omnifuzz-estimator`: the estimator process of an omnifuzz loop (see `omnifuzz_estimator::process`).

use clap::Parser;

/// The estimator process of an omnifuzz loop. Runs until the plant ends the run or it gets
/// SIGINT/SIGTERM.
#[derive(Debug, Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    common: omnifuzz::process_args::LoopArgs,
}

fn main() -> std::process::ExitCode {
    omnifuzz::init_tracing();
    let a = Args::parse();
    omnifuzz::process_args::exit_with(
        "estimator",
        (|| {
            let stop = omnifuzz_common::signals::Termination::install()?;
            let s = a.common.scenario()?;
            omnifuzz_estimator::process::run(&s, &a.common.namespace, a.common.report.clone(), &stop)?;
            Ok(())
        })(),
    )
}
