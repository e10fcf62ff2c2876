//! `omnifuzz test PLAN.toml`: run a test plan's cases and judge them.

use std::process::ExitCode;

use anyhow::Context;

/// `omnifuzz test`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The plan (TOML).
    pub plan: std::path::PathBuf,
    /// Write JUnit XML here.
    #[arg(long, value_name = "FILE")]
    pub junit: Option<std::path::PathBuf>,
    /// Where the cases' run directories go [default: runs/test-<plan name>].
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    use crate::plan::CaseVerdict;
    let plan = crate::plan::Plan::from_file(&a.plan)?;
    let out = a.out.unwrap_or_else(|| {
        std::path::PathBuf::from("runs").join(format!("test-{}", crate::plan::slug(&plan.name)))
    });
    // Found before the first case runs, not after the last.
    if let Some(path) = &a.junit {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("--junit: cannot create {}", dir.display()))?;
        }
        omnifuzz_launcher::output::check_file_target(path, "--junit")?;
        // An earlier run's file must not read as this run's if this one is killed.
        omnifuzz_launcher::output::remove_earlier(path, "run")?;
    }
    let n = plan.cases.len();
    // An earlier run's account must not outlive this one's start.
    let account = out.join("test.json");
    omnifuzz_launcher::output::remove_earlier(&account, "run")?;
    let ran = crate::plan::run(&plan, &out, |i, c| omnifuzz_launcher::note!("[{}/{n}] {}", i + 1, c.name));
    let results = &ran.results;
    let interrupted_why = ran.interrupted_by.map(|sig| {
        let done = results.iter().filter(|r| !matches!(&r.verdict, CaseVerdict::Error(e) if e.starts_with("not run"))).count();
        format!("interrupted by signal {sig}: {done} of {n} cases ran (the last of them cut short), the rest never did")
    });
    let mut text = format!("plan {}: {n} cases\n", plan.name);
    if let Some(why) = &interrupted_why {
        text += &format!("INTERRUPTED: {why}\n");
    }
    for r in results {
        let (v, why) = match &r.verdict {
            CaseVerdict::Passed(d) => ("pass ", d.clone()),
            CaseVerdict::Failed(f) => ("FAIL ", f.join("; ")),
            CaseVerdict::NotJudged(w) => ("n/a  ", format!("not judged: {}", w.join("; "))),
            CaseVerdict::Error(e) => ("ERROR", e.lines().next().unwrap_or("").to_string()),
        };
        text += &format!("  {v} {:<40} {:6.1} s  {why}\n", r.name, r.time_s);
    }
    let passed = results.iter().filter(|r| matches!(r.verdict, CaseVerdict::Passed(_))).count();
    let unjudged = results.iter().filter(|r| matches!(r.verdict, CaseVerdict::NotJudged(_))).count();
    text += &format!("{passed} of {n} cases passed; runs in {}\n", out.display());
    let cases: Vec<serde_json::Value> = results
        .iter()
        .map(|r| {
            let (verdict, why) = match &r.verdict {
                CaseVerdict::Passed(d) => ("pass", vec![d.clone()]),
                CaseVerdict::Failed(f) => ("fail", f.clone()),
                CaseVerdict::NotJudged(w) => ("not-judged", w.clone()),
                CaseVerdict::Error(e) => ("error", vec![e.clone()]),
            };
            serde_json::json!({"name": r.name, "verdict": verdict, "why": why, "time_s": r.time_s, "out": r.out})
        })
        .collect();
    let doc = serde_json::json!({
        "interrupted": ran.interrupted_by.is_some(),
        "interrupted_by": ran.interrupted_by,
        "interrupted_why": interrupted_why,
        "plan": plan.name,
        "cases": cases,
        "passed": passed,
    });
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    omnifuzz_launcher::output::write_whole(
        &account,
        (serde_json::to_string_pretty(&doc)? + "\n").as_bytes(),
    )?;
    text += &format!("  wrote {}\n", account.display());
    if unjudged > 0 {
        text += &format!(
            "  {unjudged} could not be judged: the machine was disturbed (run again on a quieter machine)\n"
        );
    }
    // The table first: a JUnit file that cannot be written after all loses nothing else.
    let junit = a.junit.as_ref().map(|path| {
        omnifuzz_launcher::output::write_whole(
            path,
            crate::plan::junit::render(&plan.name, results).as_bytes(),
        )
        .map(|()| path)
    });
    match &junit {
        Some(Ok(path)) => text += &format!("  wrote {}\n", path.display()),
        Some(Err(e)) => text += &format!("  JUNIT NOT WRITTEN: {e:#}\n"),
        None => {}
    }
    omnifuzz_launcher::output::print(&text)?;
    if let Some(Err(e)) = junit {
        return Err(e);
    }
    if ran.interrupted_by.is_some() {
        return Ok(ExitCode::from(omnifuzz_common::signals::Termination::exit_code(ran.interrupted_by)));
    }
    // As `conformance`: 1 when a case failed, 3 when none did but one was not judged.
    Ok(if passed == n {
        ExitCode::SUCCESS
    } else if passed + unjudged == n {
        ExitCode::from(3)
    } else {
        ExitCode::FAILURE
    })
}
