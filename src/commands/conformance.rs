//! `omnifuzz conformance`: a candidate process through the fixed battery.

use std::process::ExitCode;

use anyhow::bail;
use omnifuzz_common::mode::Role;

/// `omnifuzz conformance`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The role the candidate plays.
    #[arg(long, value_parser = ["controller", "estimator"])]
    pub role: String,
    /// The scenario of every run (built-in name or TOML path).
    #[arg(long, default_value = "case-a")]
    pub scenario: String,
    /// Every run's loop rate, Hz, the patrol's included [default: each scenario's own,
    /// 1000 for case-a]: for a candidate that cannot keep up with 1 kHz (a controller on
    /// an emulated target, docs/pil.md), the deadline is judged at
    /// this rate.
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Where the runs go [default: runs/conformance-<role>].
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    /// The closed-loop check's least clearance to the obstacle, m.
    #[arg(long, default_value_t = 0.1)]
    pub min_clearance: f64,
    /// The deadline check's most missed ticks, % (the timer floor of a VM without
    /// PREEMPT_RT is a few hundredths of a percent).
    #[arg(long, default_value_t = 1.0)]
    pub max_miss_pct: f64,
    /// The candidate's command line, after `--`: `-- python3 controller.py --gain 2`.
    #[arg(last = true, required = true, value_name = "COMMAND")]
    pub command: Vec<String>,
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let role: Role = a.role.parse().map_err(|e| anyhow::anyhow!("--role: {e}"))?;
    if !(a.min_clearance.is_finite() && a.max_miss_pct >= 0.0 && a.max_miss_pct <= 100.0) {
        bail!("--min-clearance must be a number of metres and --max-miss-pct a percentage");
    }
    let mut o = crate::conformance::ConformanceOptions::new(role, a.command);
    o.scenario = a.scenario;
    o.min_clearance_m = a.min_clearance;
    o.max_miss_pct = a.max_miss_pct;
    // Checked with each run's other fields (between 1 Hz and 100 kHz).
    o.rate_hz = a.rate;
    if let Some(out) = a.out {
        o.out = out;
    }
    let n = crate::conformance::Trial::ALL.len();
    let mut k = 0;
    // An earlier battery's verdicts must not outlive this one's start.
    let path = o.out.join("conformance.json");
    omnifuzz_launcher::output::remove_earlier(&path, "battery")?;
    let battery = crate::conformance::run(&o, |t, again| match again {
        None => {
            k += 1;
            omnifuzz_launcher::note!("[{k}/{n}] {} run", t.name());
        }
        Some(why) => omnifuzz_launcher::note!("[{k}/{n}] {} run again: {why}", t.name()),
    })?;
    let checks = &battery.checks;
    std::fs::create_dir_all(&o.out)?;
    // A stopped battery names what it never judged: a short list that all passed is not a
    // pass.
    let never: Vec<&str> = crate::conformance::CHECKS
        .iter()
        .copied()
        .filter(|n| battery.interrupted_by.is_some() && !checks.iter().any(|c| c.name == *n))
        .collect();
    let json = serde_json::json!({
        "interrupted": battery.interrupted_by.is_some(),
        "interrupted_by": battery.interrupted_by,
        "interrupted_why": battery.interrupted_why,
        "never_judged": never,
        "role": role,
        "command": o.command,
        "scenario": o.scenario,
        "checks": checks,
    });
    omnifuzz_launcher::output::write_whole(&path, (serde_json::to_string_pretty(&json)? + "\n").as_bytes())?;
    let mut text = String::new();
    if let Some(why) = &battery.interrupted_why {
        text += &format!("INTERRUPTED: {why}\n");
    }
    text += &crate::conformance::report_text(role, &o.command, checks);
    if !never.is_empty() {
        text += &format!(
            "  INTERRUPTED: {} checks never judged ({}): no verdict\n",
            never.len(),
            never.join(", ")
        );
    }
    text += &format!("  wrote {}\n", path.display());
    omnifuzz_launcher::output::print(&text)?;
    if battery.interrupted_by.is_some() {
        return Ok(ExitCode::from(omnifuzz_common::signals::Termination::exit_code(battery.interrupted_by)));
    }
    Ok(ExitCode::from(crate::conformance::exit_code(checks)))
}
