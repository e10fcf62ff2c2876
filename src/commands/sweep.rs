//! `omnifuzz sweep`: many scenarios × controllers, simulated on every core.

use std::path::PathBuf;
use std::process::ExitCode;

/// `omnifuzz sweep`.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    /// `merge`: put a sharded sweep's shards back together.
    #[command(subcommand)]
    pub command: Option<Command>,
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
    /// Run only shard K of N: the cases whose index is K modulo N (every controller on
    /// each), written to --out as a shard directory (shard.json, records.tsv, failures/)
    /// that `omnifuzz sweep merge` puts together with the others. Give every shard the
    /// same other options.
    #[arg(long, value_name = "K/N", conflicts_with = "shard_from_env")]
    pub shard: Option<crate::sweep::shard::Shard>,
    /// Which shard, from the scheduler: a Slurm job array's SLURM_ARRAY_TASK_ID and
    /// SLURM_ARRAY_TASK_COUNT, or a Kubernetes Indexed Job's JOB_COMPLETION_INDEX with
    /// --shard-count (docs/cluster.md).
    #[arg(long)]
    pub shard_from_env: bool,
    /// How many shards, with --shard-from-env: needed where the scheduler does not say
    /// (Kubernetes: the Job's completions); with Slurm, the array's task IDs are then the
    /// shards' indices as they are, so an array of some of them (a rerun: --array=2) runs
    /// those shards.
    #[arg(long, value_name = "N", requires = "shard_from_env", conflicts_with = "shard")]
    pub shard_count: Option<usize>,
}

/// `omnifuzz sweep <command>`.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Merge the shard directories of one sharded sweep into what the unsharded sweep
    /// writes (sweep.csv, sweep.json, sweep.png, failures/, byte for byte; speed.json says
    /// what each shard cost). Refuses a missing, duplicated or interrupted shard, and one
    /// of another sweep (seed, count, families, controllers, drop rates, inputs, version),
    /// naming it.
    Merge {
        /// The shard directories (each --out of a `sweep --shard K/N`), in any order.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "runs/sweep")]
        out: PathBuf,
        /// Skip the plot.
        #[arg(long)]
        no_plots: bool,
    },
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    if let Some(Command::Merge { dirs, out, no_plots }) = a.command {
        crate::sweep::merge::merge(&dirs, &out, !no_plots)?;
        return Ok(ExitCode::SUCCESS);
    }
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
    o.shard = match (a.shard, a.shard_from_env) {
        (Some(s), _) => Some(s),
        (None, true) => {
            let s = crate::sweep::shard::Shard::from_env(|k| std::env::var(k).ok(), a.shard_count)?;
            if s.count == 1 {
                omnifuzz_launcher::note!(
                    "note: a one-task array is shard 0/1, the whole sweep; to rerun one task of a bigger array give --shard-count N"
                );
            }
            Some(s)
        }
        (None, false) => None,
    };
    let r = crate::sweep::run(&o)?;
    if r.inputs_changed.is_some() {
        return Ok(ExitCode::FAILURE);
    }
    Ok(ExitCode::from(omnifuzz_common::signals::Termination::exit_code(r.interrupted_by)))
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use crate::cli::{Cli, Command as Top};

    fn sweep(line: &str) -> Result<super::Args, clap::Error> {
        let cli = Cli::try_parse_from(line.split(' '))?;
        match cli.command {
            Top::Sweep(a) => Ok(a),
            other => panic!("{line} parsed as {other:?}"),
        }
    }

    #[test]
    fn shards_and_merge_parse_and_bad_ones_are_refused() {
        let a = sweep("omnifuzz sweep --count 9 --shard 2/3 --out s2").unwrap();
        assert_eq!(a.shard.map(|s| (s.index, s.count)), Some((2, 3)));
        assert!(sweep("omnifuzz sweep --count 9 --shard-from-env --shard-count 4").unwrap().shard_from_env);
        for bad in [
            "omnifuzz sweep --shard 3/3",
            "omnifuzz sweep --shard 1",
            "omnifuzz sweep --shard 0/2 --shard-from-env",
            "omnifuzz sweep --shard-count 4",
            "omnifuzz sweep --shard 0/3 --shard-count 5",
            "omnifuzz sweep merge",
            "omnifuzz sweep merge a --count 3",
        ] {
            assert!(sweep(bad).is_err(), "{bad}");
        }
        let m = sweep("omnifuzz sweep merge s0 s1 s2 --out all").unwrap();
        match m.command {
            Some(super::Command::Merge { dirs, out, no_plots }) => {
                assert_eq!((dirs.len(), out.to_str(), no_plots), (3, Some("all"), false));
            }
            None => panic!("merge not parsed"),
        }
        // A scenario directory is still a positional argument.
        assert_eq!(sweep("omnifuzz sweep scenarios").unwrap().scenarios.len(), 1);
    }
}
