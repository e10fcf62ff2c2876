//! `omnifuzz sweep`: many scenarios × controllers, simulated on every core.

use std::path::PathBuf;
use std::process::ExitCode;

/// `omnifuzz sweep`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario files or directories of them (their *.toml), run besides the generated cases.
    pub scenarios: Vec<PathBuf>,
    /// Generated cases, at most 1 000 000 [default: 200 without scenario files, else 0].
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=1_000_000))]
    pub count: Option<u32>,
    /// Seed of the generated cases (case i is a function of the seed and i alone).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The families the generated cases take turns in (80 %; docs/navigation.md):
    /// constant-velocity, circular, random-acceleration (timed to meet the robot),
    /// parked-near-target,
    /// late-seen (a crosser in view < 2 s before the meeting), fast-crosser, escort,
    /// from-behind, burst-drops (the camera blind 0.2–1 s at a time), long-trip (15–25 m);
    /// and control (a straight line misses by 1.5 m or more; 20 %). The first sweeps had
    /// constant-velocity,circular,random-acceleration,control.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "constant-velocity,circular,random-acceleration,parked-near-target,late-seen,fast-crosser,escort,from-behind,burst-drops,long-trip,control"
    )]
    pub families: Vec<crate::sweep::families::Family>,
    /// Camera drop rates each generated case draws one of.
    #[arg(long, value_delimiter = ',', default_values_t = [0.0, 0.2, 0.5])]
    pub drop_rates: Vec<f64>,
    /// Controllers to compare: fuzzy (the default reading), fuzzy-paper (the paper's inputs
    /// and Table 3 read literally), potential-field (Ge & Cui 2002), or a TOML file of
    /// [controller] fields (fis/ablation/ has the steps from one to the other);
    /// append :truth to feed one the true obstacle state instead of the EKF's estimate.
    #[arg(long, value_delimiter = ',', default_value = "fuzzy,fuzzy-paper,potential-field")]
    pub controllers: Vec<String>,
    /// Worker threads, 1 to 1024 (no more are used than there are runs) [default: one per
    /// CPU].
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=1024))]
    pub threads: Option<u16>,
    /// Output directory.
    #[arg(long, default_value = "runs/sweep")]
    pub out: PathBuf,
    /// Skip the plot.
    #[arg(long)]
    pub no_plots: bool,
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let mut o = crate::sweep::SweepOptions::new(a.out);
    o.count = a.count.map_or(if a.scenarios.is_empty() { 200 } else { 0 }, |c| c as usize);
    o.files = a.scenarios;
    o.seed = a.seed;
    o.families = a.families;
    o.drop_rates = a.drop_rates;
    o.controllers = crate::sweep::controllers::parse_list(&a.controllers)?;
    if let Some(t) = a.threads {
        o.threads = t as usize;
    }
    o.plots = !a.no_plots;
    let r = crate::sweep::run(&o)?;
    Ok(ExitCode::from(omnifuzz_common::signals::Termination::exit_code(r.interrupted_by)))
}
