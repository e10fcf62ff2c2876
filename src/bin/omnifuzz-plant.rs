//! `omnifuzz-plant`: the simulated world and the loop's clock (see `omnifuzz_plant::process`).

use std::path::PathBuf;
use std::time::Duration;

use clap::Parser;
use omnifuzz_plant::process::{Mode, PlantOptions, run};

/// The plant process of an omnifuzz loop: simulates the robot, the obstacle and the
/// camera, publishes a SensorFrame per tick and applies the WheelCommands it gets back.
/// Writes trajectory.csv, measurements.csv, timing.json and latency-*.hgrm to --out.
#[derive(Debug, Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    common: omnifuzz::process_args::LoopArgs,
    /// realtime: tick on absolute deadlines; lockstep: wait for each command.
    #[arg(long, value_enum, default_value = "realtime")]
    mode: ModeArg,
    /// Stop after this many simulated seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// Directory for the logs (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Continue the log in --out (a restart after a crash): start at the cycle after the
    /// last logged one, with a new epoch.
    #[arg(long = "continue")]
    continue_log: bool,
    /// With --continue: start from the last logged robot state, not the scenario's start.
    #[arg(long, requires = "continue_log")]
    resume: bool,
    /// Seconds to wait for the estimator and controller to attach.
    #[arg(long, default_value_t = 20.0)]
    connect_timeout: f64,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum ModeArg {
    Realtime,
    Lockstep,
}

fn main() -> std::process::ExitCode {
    omnifuzz::init_tracing();
    let a = Args::parse();
    omnifuzz::process_args::exit_with(
        "plant",
        (|| {
            let rt = a.common.realtime("plant")?;
            let stop = omnifuzz_common::signals::Termination::install()?;
            if a.duration.is_some_and(|d| !(d > 0.0 && d.is_finite())) {
                anyhow::bail!("--duration must be a positive number of seconds");
            }
            std::fs::create_dir_all(&a.out)?;
            let opt = PlantOptions {
                scenario: a.common.scenario()?,
                namespace: a.common.namespace.clone(),
                mode: match a.mode {
                    ModeArg::Realtime => Mode::Realtime,
                    ModeArg::Lockstep => Mode::Lockstep,
                },
                duration_s: a.duration,
                out_dir: a.out.clone(),
                connect_timeout: Duration::from_secs_f64(a.connect_timeout.max(0.0)),
                answer_timeout: Duration::from_secs(10),
                continue_log: a.continue_log,
                resume: a.resume,
                realtime: rt.request,
                wait: rt.wait,
            };
            run(opt, &stop)?;
            Ok(())
        })(),
    )
}
