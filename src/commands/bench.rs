//! `omnifuzz bench`: the timing benchmark.

use std::path::PathBuf;
use std::process::ExitCode;

use crate::args::*;

/// `omnifuzz bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Loop rates to measure, Hz.
    #[arg(long, value_delimiter = ',', default_value = "1000,2000,5000,10000")]
    pub rates: Vec<f64>,
    /// Seconds each phase runs at each rate (the whole run takes about rates × phases × this;
    /// the link phase counts three: zenoh's ping-pong, the bridged and the direct loop).
    #[arg(long, default_value_t = 30.0)]
    pub duration: f64,
    /// Output directory.
    #[arg(long, default_value = "runs/bench")]
    pub out: PathBuf,
    /// The loop's scenario; `bench` keeps the robot moving for a day.
    #[arg(long, default_value = "bench")]
    pub scenario: String,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Which phases to run at each rate.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [crate::bench::Phase::TimerFloor, crate::bench::Phase::RawHop, crate::bench::Phase::RawRing, crate::bench::Phase::Loop])]
    pub phases: Vec<crate::bench::Phase>,
    /// same-core: every process (and the timer floor) on one CPU; spread: left to the OS.
    #[arg(long, value_enum, default_value_t = PlacementArg::SameCore)]
    pub placement: PlacementArg,
    /// Prefix of the iceoryx2 service names [default: omnifuzz-bench-<pid>].
    #[arg(long)]
    pub namespace: Option<String>,
    /// Skip the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Real-time settings.
    #[command(flatten)]
    pub realtime: RealtimeArgs,
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let o = crate::bench::BenchOptions {
        rates: a.rates,
        duration_s: a.duration,
        out: a.out,
        scenario: a.scenario,
        seed: a.seed,
        placement: a.placement.placement(None),
        realtime: a.realtime.options()?,
        phases: a.phases,
        namespace: a.namespace,
        plots: !a.no_plots,
    };
    let report = crate::bench::run(&o)?;
    Ok(ExitCode::from(omnifuzz_common::signals::Termination::exit_code(report.interrupted_by)))
}
