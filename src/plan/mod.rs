//! `omnifuzz test PLAN.toml`: a list of loop runs — rigs (docs/rig.md) × pass criteria —
//! run one after the other, judged, and reported as JUnit XML (the format every CI system
//! reads) beside the usual run directories.
//!
//! A plan file (unknown fields are refused): each case names a rig file (`rig = "…"`) or
//! takes the default rig, and sets fields of it in the rig's own shape.
//!
//! ```
//! let plan = omnifuzz::plan::Plan::from_toml_str(r#"
//!     name = "smoke"
//!     [[case]]
//!     name = "case A, controller killed"
//!     scenario = "case-a"
//!     duration_s = 4.0
//!     supervise = true
//!     faults = { kill = "controller@1.5" }
//!     [case.expect]
//!     outcome = "stopped"
//!     max_recovery_cycles = 300
//! "#)?;
//! let case = &plan.cases[0];
//! assert_eq!(case.expect.max_recovery_cycles, Some(300));
//! assert_eq!(case.rig.faults.kill.len(), 1);
//! # Ok::<(), anyhow::Error>(())
//! ```
//!
//! The criteria are judged by [`Expect::judge`] from a run's [`LoopSummary`] alone, and the
//! XML is written by [`junit`]: both are tested without running a loop.

pub mod junit;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use omnifuzz_common::mode::Mode;
use omnifuzz_common::record::Outcome;
use serde::Deserialize;

use omnifuzz_launcher::rig::Rig;
use omnifuzz_launcher::{DegradedStretch, LoopSummary, RunOptions};

/// A test plan.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Its name (the JUnit test suite's).
    pub name: String,
    /// Its cases, run in order.
    pub cases: Vec<Case>,
}

/// One loop run and what it must show: a rig × criteria.
#[derive(Debug, Clone)]
pub struct Case {
    /// Its name (unique in the plan).
    pub name: String,
    /// The run: the case's `rig` file (relative to the plan's directory), or the default
    /// rig, with the case's other fields laid over it in the rig's own shape
    /// (docs/rig.md). A case's run directory is the plan's to give, and its namespace is
    /// suffixed with the case's number.
    pub rig: Rig,
    /// The pass criteria.
    pub expect: Expect,
}

/// A plan file as written: the cases as tables, to lay over their rigs.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanFile {
    name: String,
    #[serde(rename = "case", default)]
    cases: Vec<toml::Table>,
}

/// A case's own fields (the rest of its table are the rig's).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CaseFields {
    name: String,
    rig: Option<PathBuf>,
    #[serde(default)]
    expect: Expect,
}

/// The most wall time a case takes unless its rig says, s: a case that hangs ends.
pub const DEFAULT_TIME_LIMIT_S: f64 = 300.0;

/// What a run must show; every criterion given must hold.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expect {
    /// How it ends (`reached`, `collision`, `timeout`, `stopped`: a `duration_s` ends as
    /// stopped).
    pub outcome: Option<Outcome>,
    /// The least clearance to the obstacle, m.
    pub min_clearance_m: Option<f64>,
    /// The longest degraded stretch (the recovery from a fault), cycles. A stretch the
    /// end of the run cuts off counts by its cycles so far; a realtime case whose fault
    /// leaves less than this to the end of `duration_s` is refused, as it could not show
    /// a recovery.
    pub max_recovery_cycles: Option<u64>,
    /// The most deadline misses, % of ticks.
    pub max_miss_pct: Option<f64>,
}

impl Expect {
    /// The criteria a run failed, each said with its numbers (empty: it passed).
    pub fn judge(&self, s: &LoopSummary) -> Vec<String> {
        let mut failed = Vec::new();
        // Whatever else is expected: a run someone else sent in is no evidence.
        if !s.contested_by.is_empty() {
            failed.push(format!("the roles were contested by {}", s.contested_by.join("; ")));
        }
        if let Some(want) = self.outcome
            && s.sim.outcome != want
        {
            failed.push(format!("outcome {}, expected {}", s.sim.outcome.name(), want.name()));
        }
        if let Some(m) = self.min_clearance_m
            && s.sim.min_clearance_m.partial_cmp(&m).is_none_or(|o| o.is_lt())
        {
            failed.push(format!("min clearance {:.3} m, expected at least {m} m", s.sim.min_clearance_m));
        }
        if let Some(why) =
            self.max_recovery_cycles.and_then(|n| recovery_overrun(&s.faults.stretches, n, s.mode))
        {
            failed.push(why);
        }
        if let Some(p) = self.max_miss_pct
            && let MissRate::Failed(why) = miss_rate(s, p)
        {
            failed.push(why);
        }
        failed
    }

    /// The criteria a run could not judge, each with its numbers and what disturbed it:
    /// a miss rate over its limit on a run the machine disturbed (see [`miss_rate`]).
    pub fn unjudged(&self, s: &LoopSummary) -> Vec<String> {
        match self.max_miss_pct.map(|p| miss_rate(s, p)) {
            Some(MissRate::NotJudged(why)) => vec![why],
            _ => Vec::new(),
        }
    }
}

/// The recovery criterion: the longest stretch that outlasted `allowance` cycles, said
/// (None: none did). One the end of the run cut off counts by its cycles so far
/// ([`DegradedStretch::outlasted`]): a last tick missed is not a loop that never came back.
fn recovery_overrun(stretches: &[DegradedStretch], allowance: u64, mode: Mode) -> Option<String> {
    let d = stretches.iter().filter(|d| d.outlasted(allowance, mode)).max_by_key(|d| d.cycles)?;
    Some(if d.recovered {
        format!(
            "a degraded stretch of {} cycles from cycle {}, expected at most {allowance}",
            d.cycles, d.first_cycle
        )
    } else {
        format!(
            "the degraded stretch from cycle {} never recovered: still degraded when the run ended, {} cycles in, expected at most {allowance}",
            d.first_cycle, d.cycles
        )
    })
}

/// The miss-rate criterion on one run.
#[derive(Debug, Clone, PartialEq)]
enum MissRate {
    /// Within the limit.
    Held,
    /// Over it, on a quiet machine: the numbers.
    Failed(String),
    /// Over it, on a disturbed machine: the numbers and what disturbed it.
    NotJudged(String),
}

/// The miss-rate criterion on a run.
fn miss_rate(s: &LoopSummary, max_pct: f64) -> MissRate {
    let notes = s.conditions.as_ref().map_or(&[][..], |c| &c.notes[..]);
    miss_rate_of(s.deadline_misses, s.ticks, s.skipped_periods, notes, max_pct)
}

/// [`miss_rate`] on the numbers. A rate over the limit is no evidence when the machine
/// was busy by `bench`'s measure (`busy`: other processes, steal) or our plant lost more
/// whole periods to the OS than the case allows misses: the rule `omnifuzz conformance`
/// judges its deadline by.
fn miss_rate_of(misses: u64, ticks: u64, skipped: u64, busy: &[String], max_pct: f64) -> MissRate {
    let pct = if ticks == 0 { 100.0 } else { 100.0 * misses as f64 / ticks as f64 };
    if pct <= max_pct {
        return MissRate::Held;
    }
    let said = format!("{misses} of {ticks} ticks missed ({pct:.3} %), expected at most {max_pct} %");
    match crate::conformance::judge::machine_disturbance(busy, ticks, skipped, max_pct) {
        None => MissRate::Failed(said),
        Some(why) => MissRate::NotJudged(format!("{said}, on a disturbed machine: {why}")),
    }
}

/// How one case went.
#[derive(Debug, Clone)]
pub struct CaseResult {
    /// The case's name.
    pub name: String,
    /// Wall time, s.
    pub time_s: f64,
    /// Its run directory.
    pub out: PathBuf,
    /// What happened.
    pub verdict: CaseVerdict,
}

/// A case's verdict, in JUnit's terms.
#[derive(Debug, Clone, PartialEq)]
pub enum CaseVerdict {
    /// Every criterion held; the one-line digest of the run.
    Passed(String),
    /// Criteria that did not hold.
    Failed(Vec<String>),
    /// Every other criterion held; these could not be judged: the miss rate, on a run the
    /// machine disturbed ([`Expect::unjudged`]). Not a pass.
    NotJudged(Vec<String>),
    /// The run itself failed (a process crashed, the time limit passed, bad options).
    Error(String),
}

impl Plan {
    /// Parses a plan whose rig files and scenario paths are relative to the current
    /// directory.
    pub fn from_toml_str(text: &str) -> anyhow::Result<Plan> {
        Plan::parse(text, Path::new(""))
    }

    /// Parses a plan whose rig files and scenario paths are relative to `base`; every
    /// case's rig is read and checked here, before any case runs.
    pub fn parse(text: &str, base: &Path) -> anyhow::Result<Plan> {
        let file: PlanFile = toml::from_str(text)?;
        if file.cases.is_empty() {
            anyhow::bail!("the plan has no [[case]]");
        }
        let mut cases = Vec::new();
        for mut table in file.cases {
            let own: toml::Table = ["name", "rig", "expect"]
                .iter()
                .filter_map(|k| table.remove(*k).map(|v| (k.to_string(), v)))
                .collect();
            let named = own.get("name").and_then(|n| n.as_str()).map(str::to_string);
            let own: CaseFields = own.try_into().map_err(|e: toml::de::Error| match &named {
                Some(n) => anyhow::anyhow!("case '{n}': {}", e.message()),
                None => anyhow::anyhow!("a [[case]] without a name: {}", e.message()),
            })?;
            let rig = Case::rig_of(own.rig.as_deref(), table, base)
                .with_context(|| format!("case '{}'", own.name))?;
            cases.push(Case { name: own.name, rig, expect: own.expect });
        }
        let plan = Plan { name: file.name, cases };
        // Each case has a directory of its own, named after it.
        let mut slugs: Vec<(String, &str)> =
            plan.cases.iter().map(|c| (slug(&c.name), c.name.as_str())).collect();
        if let Some((_, name)) = slugs.iter().find(|(s, _)| s.is_empty()) {
            anyhow::bail!("case '{name}': a name needs a letter or a digit (it names the case's directory)");
        }
        slugs.sort_unstable();
        if let Some(w) = slugs.windows(2).find(|w| w[0].0 == w[1].0) {
            anyhow::bail!(
                "two cases are called '{}' and '{}' (one directory, {}): name them apart",
                w[0].1,
                w[1].1,
                w[0].0
            );
        }
        for c in &plan.cases {
            let e = &c.expect;
            let bad = |v: Option<f64>, ok: fn(f64) -> bool| v.is_some_and(|v| !ok(v));
            if bad(e.min_clearance_m, f64::is_finite) || bad(e.max_miss_pct, |p| (0.0..=100.0).contains(&p)) {
                anyhow::bail!(
                    "case '{}': min_clearance_m must be a number and max_miss_pct a percentage",
                    c.name
                );
            }
        }
        for (i, c) in plan.cases.iter().enumerate() {
            // Everything the launcher would refuse, refused now rather than when the case
            // comes up (in the namespace it will run in).
            c.options(Path::new("runs"), &c.namespace(i))
                .and_then(|o| omnifuzz_launcher::check::check(&o).map(|_| o))
                .and_then(|o| c.leaves_time_to_recover(&o))
                .with_context(|| format!("case '{}'", c.name))?;
        }
        Ok(plan)
    }

    /// Reads a plan file.
    pub fn from_file(path: &Path) -> anyhow::Result<Plan> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        let base = path.parent().unwrap_or(Path::new(""));
        Plan::parse(&text, base).with_context(|| format!("{} is not a valid plan", path.display()))
    }
}

/// A case's directory name: its name in lowercase letters, digits and dashes.
pub fn slug(name: &str) -> String {
    let s: String =
        name.chars().map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '-' }).collect();
    s.split('-').filter(|p| !p.is_empty()).collect::<Vec<_>>().join("-")
}

impl Case {
    /// The rig of a case: its rig file's (or the default), `set` laid over it; a scenario
    /// path is relative to the file that names it.
    fn rig_of(file: Option<&Path>, set: toml::Table, base: &Path) -> anyhow::Result<Rig> {
        let (table, dir) = match file {
            Some(f) => {
                let path = base.join(f);
                let text = std::fs::read_to_string(&path)
                    .with_context(|| format!("cannot read its rig {}", path.display()))?;
                // The file alone first, so that its own mistakes are named with its lines.
                omnifuzz_launcher::rig::Rig::from_toml_str(&text, &path.display().to_string())?;
                let table: toml::Table =
                    toml::from_str(&text).with_context(|| format!("its rig {}", path.display()))?;
                (table, path.parent().map(Path::to_path_buf).unwrap_or_default())
            }
            None => (toml::Table::new(), base.to_path_buf()),
        };
        let scenario_dir = if set.contains_key("scenario") { base.to_path_buf() } else { dir };
        let mut rig = omnifuzz_launcher::rig::merge::rig(table, set, "its fields over its rig")?;
        rig.scenario = rig.scenario.relative_to(&scenario_dir);
        if rig.time_limit_s.is_none() {
            rig.time_limit_s = Some(DEFAULT_TIME_LIMIT_S);
        }
        if rig.output.plots.is_none() {
            rig.output.plots = Some(false);
        }
        Ok(rig)
    }

    /// The namespace of the plan's `i`-th case: its rig's, told apart by the case's number,
    /// or the plan's own.
    pub fn namespace(&self, i: usize) -> String {
        match &self.rig.namespace {
            Some(ns) => format!("{ns}-{i}"),
            None => format!("omnifuzz-test-{}-{i}", std::process::id()),
        }
    }

    /// The run it is, in `out` and `namespace` (whatever its rig says of them).
    pub fn options(&self, out: &Path, namespace: &str) -> anyhow::Result<RunOptions> {
        let mut rig = self.rig.clone();
        rig.output.dir = Some(out.to_path_buf());
        rig.namespace = Some(namespace.to_string());
        rig.options()
    }
}

impl Case {
    /// Refuses a realtime case whose fault the run ends too soon after to judge
    /// `max_recovery_cycles`: a stretch the end cuts off counts only by its cycles so far
    /// ([`DegradedStretch::outlasted`]), so such a case would pass a loop that never came
    /// back. (Fault times are wall-clock; in lockstep they bear no relation to the
    /// simulated `duration_s`.)
    fn leaves_time_to_recover(&self, o: &RunOptions) -> anyhow::Result<()> {
        let (Some(n), Mode::Realtime) = (self.expect.max_recovery_cycles, o.mode) else {
            return Ok(());
        };
        let s = o.scenario.load(o.seed)?;
        // Without a duration the run ends at the scenario's timeout, if not sooner.
        let (rate, end) = (o.rate.unwrap_or(s.rate_hz), o.duration.unwrap_or(s.timeout_s));
        if !(rate > 0.0 && rate.is_finite() && end > 0.0 && end.is_finite()) {
            // Not a run the launcher takes: it refuses it in its own words.
            return Ok(());
        }
        let allowance_s = n as f64 / rate;
        let faults = (o.kills.iter().map(|k| (k.role, k.at_s, "SIGKILL")))
            .chain(o.terms.iter().map(|k| (k.role, k.at_s, "SIGTERM")))
            .chain(o.stalls.iter().map(|s| (s.role, s.at_s + s.for_s, "stall (its end)")));
        for (role, at_s, what) in faults {
            if at_s + allowance_s >= end {
                anyhow::bail!(
                    "the {role}'s {what} at {at_s} s leaves {:.2} s of the {end} s run, less than max_recovery_cycles = {n} \
                     ({allowance_s:.2} s at {rate} Hz): a loop that never recovered would pass; fault earlier or run longer",
                    (end - at_s).max(0.0)
                );
            }
        }
        Ok(())
    }
}

/// Runs every case of `plan` (read from `base`) into `out/<case>`; `progress` hears of
/// each case as it starts. A Ctrl-C ends the plan: the case it cut short is an error, and
/// the cases after it are not run.
pub fn run(plan: &Plan, out: &Path, mut progress: impl FnMut(usize, &Case)) -> PlanRun {
    // A Ctrl-C between two runs (or one a run ended in an error) ends the plan too.
    let stop = omnifuzz_common::signals::Termination::install().ok();
    let mut results = Vec::new();
    for (i, case) in plan.cases.iter().enumerate() {
        if let Some(signal) = stop.as_ref().and_then(|s| s.signal()) {
            // Every case is in the results: one never run is an error, not a missing line
            // (a JUnit file of fewer cases would read as a complete, smaller plan).
            for case in &plan.cases[i..] {
                results.push(CaseResult {
                    name: case.name.clone(),
                    time_s: 0.0,
                    out: out.join(slug(&case.name)),
                    verdict: CaseVerdict::Error(format!(
                        "not run: the plan was interrupted by signal {signal}"
                    )),
                });
            }
            return PlanRun { results, interrupted_by: Some(signal) };
        }
        progress(i, case);
        let dir = out.join(slug(&case.name));
        let namespace = case.namespace(i);
        let t = Instant::now();
        let options =
            case.options(&dir, &namespace).and_then(|o| case.leaves_time_to_recover(&o).map(|()| o));
        let result =
            options.and_then(|o| omnifuzz_launcher::run(&o, &crate::products::Standard).map(|s| (o, s)));
        let interrupted = result.as_ref().is_ok_and(|(_, s)| s.interrupted);
        let verdict = match result {
            // Not the run that was asked for, whatever it shows.
            Ok(_) if interrupted => CaseVerdict::Error("interrupted (SIGINT or SIGTERM)".into()),
            Ok((_, s)) => {
                let mut failed = s.faults.never_injected.clone();
                failed.extend(case.expect.judge(&s));
                let unjudged = case.expect.unjudged(&s);
                if !failed.is_empty() {
                    CaseVerdict::Failed(failed)
                } else if !unjudged.is_empty() {
                    CaseVerdict::NotJudged(unjudged)
                } else {
                    CaseVerdict::Passed(digest(&s))
                }
            }
            Err(e) => CaseVerdict::Error(format!("{e:#}")),
        };
        results.push(CaseResult {
            name: case.name.clone(),
            time_s: t.elapsed().as_secs_f64(),
            out: dir,
            verdict,
        });
        if interrupted && stop.is_none() {
            // No handler of its own to ask: the run's word is the stop.
            return PlanRun { results, interrupted_by: Some(15) };
        }
    }
    // A stop during the last case is a stop of the plan too.
    PlanRun { results, interrupted_by: stop.as_ref().and_then(|s| s.signal()) }
}

/// What a plan's run gave: a result per case, and the signal that stopped it, if one did
/// (the case it cut short is an error, the cases after it errors that say they never ran).
#[derive(Debug, Clone)]
pub struct PlanRun {
    /// Every case of the plan, in order.
    pub results: Vec<CaseResult>,
    /// The signal that stopped the plan before its last case was done.
    pub interrupted_by: Option<i32>,
}

/// One line of what a run did.
fn digest(s: &LoopSummary) -> String {
    let longest = s.faults.stretches.iter().map(|d| d.cycles).max().unwrap_or(0);
    format!(
        "{}, min clearance {:.3} m, {} of {} ticks missed, longest degraded stretch {longest} cycles",
        s.sim.outcome.name(),
        s.sim.min_clearance_m,
        s.deadline_misses,
        s.ticks
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_miss_rate_over_its_limit_fails_unless_the_machine_was_disturbed() {
        assert_eq!(miss_rate_of(10, 1000, 0, &[], 1.0), MissRate::Held);
        let MissRate::Failed(failed) = miss_rate_of(20, 1000, 3, &[], 1.0) else { panic!("not a failure") };
        assert!(failed.contains("20 of 1000 ticks missed (2.000 %)"), "{failed}");
        // Steal, by bench's measure: no evidence, and said so with the numbers.
        let steal = ["the hypervisor stole 9.1% of the CPU time".to_string()];
        let MissRate::NotJudged(busy) = miss_rate_of(20, 1000, 3, &steal, 1.0) else { panic!("judged") };
        assert!(busy.contains("20 of 1000") && busy.contains("stole 9.1%"), "{busy}");
        // Our plant losing more periods than the case allows misses: the same.
        let MissRate::NotJudged(lost) = miss_rate_of(20, 1000, 50, &[], 1.0) else { panic!("judged") };
        assert!(lost.contains("lost 50 whole periods"), "{lost}");
        // A disturbed run within the limit simply holds.
        assert_eq!(miss_rate_of(5, 1000, 50, &steal, 1.0), MissRate::Held);
    }

    #[test]
    fn a_plan_refuses_unknown_fields_duplicate_names_and_no_cases() {
        let case =
            |extra: &str| format!("name = \"p\"\n[[case]]\nname = \"a\"\nscenario = \"case-a\"\n{extra}");
        assert!(Plan::from_toml_str(&case("")).is_ok());
        assert!(Plan::from_toml_str(&case("kil = \"plant@1\"")).is_err(), "a typo is not ignored");
        assert!(Plan::from_toml_str(&case("[case.expect]\nmin_clearence_m = 1.0")).is_err());
        let twice = format!("{}[[case]]\nname = \"a\"\nscenario = \"case-b\"\n", case(""));
        assert!(Plan::from_toml_str(&twice).unwrap_err().to_string().contains("two cases"));
        let same_dir = format!("{}[[case]]\nname = \"A\"\nscenario = \"case-b\"\n", case(""));
        assert!(Plan::from_toml_str(&same_dir).unwrap_err().to_string().contains("one directory"));
        assert!(Plan::from_toml_str(&case("[case.expect]\nmax_miss_pct = nan")).is_err());
        assert!(Plan::from_toml_str(&case("time_limit_s = -1.0")).is_err());
        assert!(Plan::from_toml_str("name = \"p\"\ncase = []").is_err());
        assert_eq!(slug("Case A, controller killed!"), "case-a-controller-killed");
    }

    fn stretch(first_cycle: u64, cycles: u64, recovered: bool) -> DegradedStretch {
        DegradedStretch::held(first_cycle, cycles, recovered)
    }

    #[test]
    fn a_stretch_the_run_ends_in_fails_the_recovery_only_once_past_the_allowance() {
        // The CI flake this rule ends: the last tick of a 6000-cycle run missed.
        let rt = Mode::Realtime;
        assert_eq!(recovery_overrun(&[stretch(2000, 60, true), stretch(6000, 1, false)], 1500, rt), None);
        assert_eq!(recovery_overrun(&[stretch(5990, 1500, false)], 1500, rt), None);
        // A loop that never came back after its fault has outlasted the allowance.
        let dead = recovery_overrun(&[stretch(2000, 4001, false)], 1500, rt).unwrap();
        assert!(
            dead.contains("from cycle 2000 never recovered") && dead.contains("4001 cycles in"),
            "{dead}"
        );
        // Lockstep misses no deadline: a stretch it ended in is a loop that never came back.
        let ls = recovery_overrun(&[stretch(6000, 1, false)], 1500, Mode::Lockstep).unwrap();
        assert!(ls.contains("never recovered"), "{ls}");
        // A recovery too slow, the longest said.
        let slow = recovery_overrun(&[stretch(10, 1600, true), stretch(3000, 1800, true)], 1500, rt).unwrap();
        assert!(slow.contains("1800 cycles from cycle 3000"), "{slow}");
    }

    #[test]
    fn a_realtime_case_faulted_too_near_its_end_to_show_a_recovery_is_refused() {
        let case = |faults: &str, mode: &str| {
            let text = format!(
                "name = \"p\"\n[[case]]\nname = \"a\"\nscenario = \"case-a\"\nmode = \"{mode}\"\n\
                 duration_s = 6.0\nfaults = {{ {faults} }}\n[case.expect]\nmax_recovery_cycles = 1500\n"
            );
            Plan::from_toml_str(&text).map(|_| ()).map_err(|e| anyhow::anyhow!("{e:#}"))
        };
        // case-a runs at 1 kHz: 1500 cycles are 1.5 s.
        assert!(case("kill = \"controller@4.4\"", "realtime").is_ok());
        // At the boundary a dead loop would have exactly the allowance: refused.
        assert!(case("kill = \"controller@4.5\"", "realtime").is_err());
        let late = case("kill = \"controller@2.0,estimator@4.6\"", "realtime").unwrap_err().to_string();
        assert!(late.contains("estimator's SIGKILL at 4.6 s leaves 1.40 s"), "{late}");
        assert!(case("term = \"plant@5\"", "realtime").is_err());
        let stall = case("stall = \"controller@4.0:0.6\"", "realtime").unwrap_err().to_string();
        assert!(stall.contains("stall (its end) at 4.6 s"), "{stall}");
        // In lockstep, wall-clock fault times say nothing of the simulated duration.
        assert!(case("kill = \"controller@5.9\"", "lockstep").is_ok());
    }

    #[test]
    fn a_bad_fault_spec_is_refused_with_its_case_before_any_runs() {
        let e = Plan::from_toml_str(
            "name = \"p\"\n[[case]]\nname = \"a\"\nscenario = \"case-a\"\nfaults = { kill = \"rover@1\" }\n",
        )
        .unwrap_err();
        assert!(format!("{e:#}").contains("rover") && format!("{e:#}").contains("case 'a'"), "{e:#}");
    }
}
