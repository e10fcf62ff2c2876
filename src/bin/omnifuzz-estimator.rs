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
            let rt = a.common.realtime("estimator")?;
            let stop = omnifuzz_common::signals::Termination::install()?;
            let s = a.common.scenario()?;
            let options =
                omnifuzz_estimator::process::ReceiverOptions { realtime: rt.request, wait: rt.wait };
            omnifuzz_estimator::process::run(
                &s,
                &a.common.namespace,
                a.common.report.clone(),
                options,
                &stop,
            )?;
            Ok(())
        })(),
    )
}
