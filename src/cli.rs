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
    /// Run a scenario in one process (plant → estimator → controller, cycle by cycle) and
    /// write summary.json, trajectory.csv, measurements.csv and the paper's figures.
    Sim(SimArgs),
    /// Run the three-process loop (plant, estimator, controller over iceoryx2) and report
    /// like `sim` plus per-hop latencies, jitter and deadline misses.
    Run(RunArgs),
    /// Extended Kalman filter tools.
    #[command(subcommand)]
    Ekf(EkfCommand),
    /// Timing benchmark: at each rate, the OS timer floor, a raw iceoryx2 hop and the real
    /// loop, side by side; tables, ratios, .hgrm files, bench.json and plots.
    ///
    /// Per rate the three phases run one after the other, each for --duration seconds, with
    /// the same placement, scheduling and memory locking. Deadline misses are judged against
    /// the timer floor's own late wake-ups: on a kernel without PREEMPT_RT even an idle
    /// periodic thread sometimes wakes a whole period late.
    Bench(BenchArgs),
    /// One side of the raw iceoryx2 hop `bench` measures (started by `bench`).
    #[command(hide = true)]
    RawHop(RawHopArgs),
}

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Loop rates to measure, Hz.
    #[arg(long, value_delimiter = ',', default_values_t = [1000.0, 2000.0, 5000.0, 10000.0])]
    pub rates: Vec<f64>,
    /// Seconds each phase runs at each rate (the whole run takes about rates × phases × this).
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
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [crate::bench::Phase::TimerFloor, crate::bench::Phase::RawHop, crate::bench::Phase::Loop])]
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
    #[command(flatten)]
    pub realtime: RealtimeArgs,
}

#[derive(Debug, clap::Args)]
pub struct RawHopArgs {
    #[arg(long, value_enum)]
    pub role: crate::bench::raw_hop::Role,
    #[arg(long)]
    pub namespace: String,
    #[arg(long)]
    pub rate: f64,
    #[arg(long)]
    pub duration: f64,
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub realtime: crate::process_args::ProcessRealtimeArgs,
}

#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// A scenario name (case-a, case-b, case-c: files under scenarios/) or a TOML path.
    #[arg(long, default_value = "case-a")]
    pub scenario: String,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output directory [default: runs/<scenario>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Use this angle FIS instead of the scenario's (e.g. fis/angle-paper.fis).
    #[arg(long)]
    pub angle_fis: Option<PathBuf>,
    /// Skip the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
}

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// A scenario name (case-a, case-b, case-c) or a TOML path.
    #[arg(long, default_value = "case-a")]
    pub scenario: String,
    /// realtime: the plant ticks on absolute deadlines and a late command is a deadline
    /// miss; lockstep: the plant waits for every command (deterministic, equals `sim`).
    #[arg(long, value_enum, default_value_t = ModeArg::Realtime)]
    pub mode: ModeArg,
    /// Loop rate, Hz [default: the scenario's, 1000].
    #[arg(long)]
    pub rate: Option<f64>,
    /// Stop after this many simulated seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Output directory [default: runs/<scenario>-<mode>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Prefix of the iceoryx2 service names [default: omnifuzz-<pid>].
    #[arg(long)]
    pub namespace: Option<String>,
    /// Skip the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
    /// same-core: pin all three processes to one CPU (measured fastest here, see the
    /// README); spread: let the OS place them.
    #[arg(long, value_enum, default_value_t = PlacementArg::SameCore)]
    pub placement: PlacementArg,
    /// The CPU for --placement same-core [default: the last one available].
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Inject SIGKILLs: PROCESS@SECONDS[,...] counted from the start of the processes, e.g.
    /// `controller@2.0,estimator@4.5` (PROCESS: plant, estimator, controller).
    #[arg(long)]
    pub kill: Option<String>,
    /// Restart a process that dies (at most 20 times a minute each, 0.5 s apart). A restarted
    /// plant continues the log with a new epoch; the others follow it.
    #[arg(long)]
    pub supervise: bool,
    /// With --supervise: a restarted plant starts from its last logged state instead of
    /// the scenario's start.
    #[arg(long, requires = "supervise")]
    pub resume: bool,
    /// Soak test: SIGKILL a random process about every SECONDS (needs --supervise).
    #[arg(long, value_name = "SECONDS", requires = "supervise")]
    pub chaos: Option<f64>,
    #[command(flatten)]
    pub realtime: RealtimeArgs,
}

/// Real-time settings of the three loop processes.
#[derive(Debug, Clone, clap::Args)]
pub struct RealtimeArgs {
    /// Run each process's cycle loop under SCHED_FIFO at this priority (1–99). Needs root
    /// or CAP_SYS_NICE; if the OS refuses, each process says so and carries on time-shared.
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(u8).range(1..=99))]
    pub fifo: Option<u8>,
    /// Confine the three processes to these CPUs (as `taskset -c` takes them: 1, 0-1, 0,2);
    /// overrides --placement. With --spin and three or more CPUs, each process gets one.
    #[arg(long, value_name = "CPUS")]
    pub pin: Option<String>,
    /// Busy-poll the message queues instead of sleeping on events. Only worth it with a
    /// CPU per process; refused with --fifo when CPUs would be shared.
    #[arg(long)]
    pub spin: bool,
    /// Do not mlockall (by default each process locks and pre-faults its memory before
    /// its loop, so the loop takes no page faults).
    #[arg(long)]
    pub no_mlock: bool,
}

impl RealtimeArgs {
    pub fn options(&self) -> anyhow::Result<crate::launcher::RealtimeOptions> {
        Ok(crate::launcher::RealtimeOptions {
            fifo: self.fifo,
            pin: match &self.pin {
                Some(p) => Some(
                    omnifuzz_common::realtime::parse_cpu_list(p)
                        .map_err(|e| anyhow::anyhow!("--pin {p}: {e}"))?,
                ),
                None => None,
            },
            spin: self.spin,
            no_mlock: self.no_mlock,
        })
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum PlacementArg {
    SameCore,
    Spread,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ModeArg {
    Realtime,
    Lockstep,
}

#[derive(Debug, Subcommand)]
pub enum EkfCommand {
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

/// Loads a scenario by name or path, with an optional seed override.
pub fn load_scenario(name: &str, seed: Option<u64>) -> anyhow::Result<omnifuzz_common::scenario::Scenario> {
    let path = crate::sim::locate(name)?;
    let mut s = omnifuzz_common::scenario::Scenario::from_file(&path)?;
    if let Some(seed) = seed {
        s.seed = seed;
    }
    Ok(s)
}

fn sim(a: SimArgs) -> anyhow::Result<()> {
    let mut s = load_scenario(&a.scenario, a.seed)?;
    if let Some(f) = a.angle_fis {
        s.controller.angle_fis = std::env::current_dir()?.join(f);
    }
    let out = a.out.unwrap_or_else(|| PathBuf::from("runs").join(&s.name));
    std::fs::create_dir_all(&out).map_err(|e| anyhow::anyhow!("cannot create {}: {e}", out.display()))?;
    let timeout = s.timeout_s;
    let started = std::time::Instant::now();
    let run = crate::sim::run(&s, |t| {
        if t > 0.0 && (t as u64) % 10 == 0 {
            eprintln!("  simulated {t:.0} s of at most {timeout:.0} s");
        }
    })?;
    let wall = started.elapsed().as_secs_f64();
    let summary = run.summary();
    crate::output::write_trajectory(&run.rows, &out.join("trajectory.csv"))?;
    crate::output::write_measurements(&run.rows, &out.join("measurements.csv"))?;
    crate::output::write_summary(&summary, &out.join("summary.json"))?;
    let plots = if a.no_plots {
        Vec::new()
    } else {
        crate::plot::run::plot_run(&run.scenario, &run.rows, run.outcome, &out)?
    };
    println!("{}: {}", s.name, summary.outcome.name());
    match summary.time_to_goal_s {
        Some(t) => println!("  time to goal      {t:.3} s"),
        None => println!("  ran for           {:.3} s", summary.duration_s),
    }
    println!("  min clearance     {:.3} m (t = {:.2} s)", summary.min_clearance_m, summary.min_clearance_t_s);
    println!("  path length       {:.3} m", summary.path_length_m);
    println!(
        "  EKF position RMSE {:.4} m, mean NIS {:.3}, gated {}",
        summary.ekf_rmse_m, summary.ekf_nis_mean, summary.ekf_gated
    );
    println!(
        "  cycles            {} ({:.0} cycles/s of wall time)",
        summary.cycles,
        summary.cycles as f64 / wall.max(1e-9)
    );
    println!(
        "  wrote {} (summary.json, trajectory.csv, measurements.csv, {} plots)",
        out.display(),
        plots.len()
    );
    Ok(())
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Sim(a) => sim(a),
        Command::Run(a) => {
            if a.duration.is_some_and(|d| !(d > 0.0 && d.is_finite())) {
                anyhow::bail!("--duration must be a positive number of seconds");
            }
            let o = crate::launcher::RunOptions {
                scenario: a.scenario,
                mode: match a.mode {
                    ModeArg::Realtime => omnifuzz_plant::process::Mode::Realtime,
                    ModeArg::Lockstep => omnifuzz_plant::process::Mode::Lockstep,
                },
                rate: a.rate,
                duration: a.duration,
                out: a.out,
                seed: a.seed,
                namespace: a.namespace,
                plots: !a.no_plots,
                supervise: a.supervise,
                resume: a.resume,
                chaos_s: match a.chaos {
                    Some(c) if !(c > 0.0 && c.is_finite()) => {
                        anyhow::bail!("--chaos must be a positive number of seconds")
                    }
                    c => c,
                },
                kills: match &a.kill {
                    Some(k) => crate::launcher::parse_kills(k)?,
                    None => Vec::new(),
                },
                placement: match a.placement {
                    PlacementArg::SameCore => crate::launcher::Placement::SameCore(a.cpu),
                    PlacementArg::Spread => crate::launcher::Placement::Spread,
                },
                realtime: a.realtime.options()?,
            };
            if a.cpu.is_some() && o.realtime.pin.is_some() {
                anyhow::bail!(
                    "--cpu and --pin both choose CPUs: give one (--pin N is --cpu N for all three)"
                );
            }
            let summary = crate::launcher::run(&o)?;
            crate::launcher::print_report(&summary);
            Ok(())
        }
        Command::Bench(a) => {
            let o = crate::bench::BenchOptions {
                rates: a.rates,
                duration_s: a.duration,
                out: a.out,
                scenario: a.scenario,
                seed: a.seed,
                placement: match a.placement {
                    PlacementArg::SameCore => crate::launcher::Placement::SameCore(None),
                    PlacementArg::Spread => crate::launcher::Placement::Spread,
                },
                realtime: a.realtime.options()?,
                phases: a.phases,
                namespace: a.namespace,
                plots: !a.no_plots,
            };
            crate::bench::run(&o)?;
            Ok(())
        }
        Command::RawHop(a) => {
            let rt = a.realtime.setup("raw-hop side")?;
            omnifuzz_common::ipc::check_namespace(&a.namespace)?;
            let stop = omnifuzz_common::signals::Termination::install()?;
            crate::bench::raw_hop::run_side(
                &crate::bench::raw_hop::SideOptions {
                    role: a.role,
                    namespace: a.namespace,
                    rate_hz: a.rate,
                    duration_s: a.duration,
                    realtime: rt.request,
                    wait: rt.wait,
                    out: a.out,
                },
                &stop,
            )?;
            Ok(())
        }
        Command::Ekf(EkfCommand::Replay { scenario, measurements, out }) => {
            let s = load_scenario(&scenario, None)?;
            let rows = match out {
                Some(p) => {
                    let f = std::fs::File::create(&p)
                        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", p.display()))?;
                    crate::replay::replay(&s, &measurements, &mut std::io::BufWriter::new(f))?
                }
                None => crate::replay::replay(&s, &measurements, &mut std::io::stdout().lock())?,
            };
            eprintln!("replayed {rows} frames");
            Ok(())
        }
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
