//! `omnifuzz sim`: the loop in one process, on simulated time.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use omnifuzz_common::scenario::ControllerKind;

use crate::args::*;

/// `omnifuzz sim`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A built-in scenario (case-a, case-b, case-c, patrol, soak, bench) or a TOML path.
    #[arg(long, default_value = "case-a")]
    pub scenario: String,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output directory [default: runs/<scenario>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Use this angle FIS instead of the scenario's: a .fis path, or a built-in system
    /// (angle, angle-paper, angle-swapped).
    #[arg(long)]
    pub angle_fis: Option<PathBuf>,
    /// Stop after this many simulated seconds (before the scenario's own timeout).
    #[arg(long)]
    pub duration: Option<f64>,
    /// The control law: fuzzy (the paper's) or potential-field (Ge & Cui's, the baseline)
    /// [default: the scenario's `controller.kind`, fuzzy].
    #[arg(long)]
    pub controller: Option<ControllerKind>,
    /// Feed the controller the obstacle's true state instead of the EKF's estimate, to
    /// separate what sensing costs from what control costs.
    #[arg(long)]
    pub truth: bool,
    /// Skip the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Also write run.mcap (robot pose, 3D scene, every cycle) for Foxglove.
    #[arg(long)]
    pub mcap: bool,
    /// Replay `run --chaos SECONDS` in this one process: kill a random role about every
    /// SECONDS of simulated time (a killed controller or estimator is silent 70 ms, then
    /// starts over; a killed plant resumes, and its new run resets the other two). Seeded
    /// by the scenario's seed: the same faults on every run. What the faults do to the
    /// robot, in seconds; how the processes survive them is `run --chaos`'s to show.
    #[arg(long, value_name = "SECONDS")]
    pub chaos: Option<f64>,
    /// Replay `run --chaos-stall SECONDS` likewise: a random role silent for 10 ms – 2 s
    /// about every SECONDS (a stalled plant skips those periods).
    #[arg(long, value_name = "SECONDS")]
    pub chaos_stall: Option<f64>,
    /// The cap on the logs.
    #[command(flatten)]
    pub budget: LogBudgetArgs,
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    body(a).map(|()| ExitCode::SUCCESS)
}

fn body(a: Args) -> anyhow::Result<()> {
    let mut s = omnifuzz_launcher::catalog::load_scenario(&a.scenario, a.seed)?;
    if let Some(f) = &a.angle_fis {
        s.controller.angle_fis = omnifuzz_launcher::catalog::fis_arg(f)?;
    }
    if let Some(k) = a.controller {
        s.controller.kind = k;
    }
    omnifuzz_launcher::budget::check_duration(a.duration, s.rate_hz)?;
    omnifuzz_launcher::rig::translate::check_chaos(a.chaos, a.chaos_stall)?;
    let faults = (a.chaos.is_some() || a.chaos_stall.is_some())
        .then_some(crate::sim_faults::FaultMix { kill_every_s: a.chaos, stall_every_s: a.chaos_stall });
    let out = a.out.unwrap_or_else(|| PathBuf::from("runs").join(&s.name));
    let limit = a.duration.map_or(s.timeout_s, |d| d.min(s.timeout_s));
    omnifuzz_launcher::budget::Budget { rate_hz: s.rate_hz, seconds: limit, max_log_mb: a.budget.max_log_mb }
        .check(&out)?;
    if out.join("summary.json").exists() {
        omnifuzz_launcher::note!(
            "replacing the earlier run in {} (give --out DIR to keep it)",
            out.display()
        );
    }
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    // An earlier run's plots or run.mcap must not sit beside this run's summary.
    omnifuzz_launcher::output::clear_products(&out, &[])?;
    let started = std::time::Instant::now();
    // Rows stream to the files, the summary and the plots' sample: a day-long scenario
    // runs in bounded memory, and a log that cannot be written stops the run at once.
    let mut logs = omnifuzz_launcher::output::LogFiles::create(&out)?;
    // As `run` does: the exact scenario beside its logs, so `export` and a replay need
    // nothing else.
    let scenario_path = out.join("scenario.toml");
    std::fs::write(&scenario_path, s.to_effective_toml()?)
        .with_context(|| format!("cannot write {}", scenario_path.display()))?;
    let mut summary = omnifuzz_launcher::summary::SummaryBuilder::new(&s);
    let mut plot = omnifuzz_launcher::sample::PlotRows::default();
    let o = crate::sim::SimOptions {
        duration_s: a.duration,
        obstacle: if a.truth {
            crate::sim::ObstacleSource::Truth
        } else {
            crate::sim::ObstacleSource::Estimate
        },
        faults,
    };
    let outcome = crate::sim::run_into(&s, o, &mut (&mut logs, (&mut summary, &mut plot)), |t| {
        if (t.round() as u64).is_multiple_of(10) {
            omnifuzz_launcher::note!("  simulated {t:.0} s of at most {limit:.0} s");
        }
        std::ops::ControlFlow::Continue(())
    })?;
    logs.finish()?;
    let wall = started.elapsed().as_secs_f64();
    let summary = summary.finish(outcome);
    omnifuzz_launcher::output::write_summary(&summary, &out.join("summary.json"))?;
    let rows = plot.into_rows();
    let mut plots = if a.no_plots || rows.is_empty() {
        Vec::new()
    } else {
        crate::plot::run::plot_run(&s, &rows, outcome, &out)?
    };
    crate::html::in_report_order(&mut plots);
    let mcap = if a.mcap { Some(crate::mcap::export(&out, &s, &out.join("run.mcap"))?) } else { None };
    let mut text = summary.text();
    if a.truth {
        // The controller saw the obstacle's truth in place of the estimate: an error of 0
        // would read as a perfect filter.
        text = text
            .lines()
            .map(|l| match l.starts_with("  EKF position RMSE") {
                true => "  obstacle          its true state (--truth): the EKF's estimate was not used"
                    .to_string(),
                false => l.to_string(),
            })
            .collect::<Vec<_>>()
            .join("\n")
            + "\n";
    }
    if let Some(f) = faults {
        let every = |v: Option<f64>| v.map_or("none".to_string(), |s| format!("every ~{s} s"));
        text += &format!(
            "  faults            replayed in this process (seed {}): kills {}, stalls {}\n",
            s.seed,
            every(f.kill_every_s),
            every(f.stall_every_s)
        );
    }
    text += &format!(
        "  cycles            {} ({:.0} cycles/s of wall time)\n",
        summary.cycles,
        summary.cycles as f64 / wall.max(1e-9)
    );
    text += &format!(
        "  wrote {} (summary.json, trajectory.csv, measurements.csv{})\n",
        out.display(),
        match plots.len() {
            0 => String::new(),
            n => format!(", {n} plots"),
        }
    );
    if let Some(w) = &mcap {
        text += &format!("  {}", w.line(&out.join("run.mcap")));
    }
    // The page says what ran it (summary.json of a sim stays a pure function of the
    // scenario, so two sims compare byte for byte).
    let mut doc = serde_json::to_value(&summary)?;
    doc["context"] = serde_json::to_value(omnifuzz_launcher::meta::RunMeta::now())?;
    let page = crate::html::Page { title: &s.name, text: &text, summary: &doc, images: &plots };
    text += &format!("  wrote {}\n", page.write(&out)?.display());
    omnifuzz_launcher::output::print(&text)
}
