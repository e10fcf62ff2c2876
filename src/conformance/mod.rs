//! `omnifuzz conformance`: does a process of someone else's speak the protocol? It runs the
//! candidate as one role (`--role controller` or `estimator`) beside our other two, through
//! a fixed battery of loop runs, and judges each run against what docs/protocol.md asks:
//! each check has a name, a verdict and a reason.
//!
//! The runs ([`Trial`]) and the judgements ([`judge`]) are apart: a judgement is a pure
//! function of a run's facts ([`judge::RunFacts`], from its `summary.json` data; for the
//! forged-traffic check, also two runs' trajectories), so each rule is unit-tested with
//! facts made by hand, and lives in one place.
//!
//! ```
//! use omnifuzz::conformance::{Trial, ConformanceOptions};
//! use omnifuzz_common::mode::{Mode, Role};
//! let o = ConformanceOptions::new(Role::Controller, vec!["python3".into(), "controller.py".into()]);
//! let run = Trial::Forged.options(&o)?;
//! assert!(run.rogue && run.mode == Mode::Lockstep);
//! assert_eq!(run.external.controller, Some(o.command.clone()));
//! # Ok::<(), anyhow::Error>(())
//! ```

pub mod judge;

use std::path::{Path, PathBuf};

use anyhow::bail;
use omnifuzz_common::mode::{Mode, Role};
use serde::Serialize;

use omnifuzz_launcher::rig::{FaultSpec, OutputSpec, Rig, RoleSpec};
use omnifuzz_launcher::{Kill, RunOptions};

/// A check's outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// The candidate did what the protocol asks.
    Pass,
    /// It did not (the reason says what it did instead).
    Fail,
    /// It could not be judged: a timing check whose every run the machine disturbed
    /// (the reason gives each run's numbers and what disturbed it). Not a pass.
    Inconclusive,
}

/// One named check and its verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    /// Its name (stable: scripts may grep for it).
    pub name: &'static str,
    /// Pass or fail.
    pub verdict: Verdict,
    /// Why, with the numbers.
    pub reason: String,
    /// A fail on time alone — how long the candidate took, how many ticks it missed —
    /// which a busy machine causes as well as a slow candidate: a run the machine
    /// disturbed is run again, and disturbed to the last it is no verdict
    /// ([`judge::attempt`]). What the candidate did (its exit code, its answers) is never
    /// timed.
    #[serde(skip)]
    pub timed: bool,
}

impl Check {
    /// A passed check.
    pub fn pass(name: &'static str, reason: impl Into<String>) -> Check {
        Check { name, verdict: Verdict::Pass, reason: reason.into(), timed: false }
    }

    /// A failed check.
    pub fn fail(name: &'static str, reason: impl Into<String>) -> Check {
        Check { name, verdict: Verdict::Fail, reason: reason.into(), timed: false }
    }

    /// Pass if `ok`, else fail, with the same reason.
    pub fn of(name: &'static str, ok: bool, reason: impl Into<String>) -> Check {
        if ok { Check::pass(name, reason) } else { Check::fail(name, reason) }
    }

    /// Pass if `in_time`, else a [`timed`](Check::timed) fail, with the same reason.
    pub fn in_time(name: &'static str, in_time: bool, reason: impl Into<String>) -> Check {
        Check { timed: !in_time, ..Check::of(name, in_time, reason) }
    }
}

/// What to check and how.
#[derive(Debug, Clone)]
pub struct ConformanceOptions {
    /// The role the candidate plays.
    pub role: Role,
    /// Its command line.
    pub command: Vec<String>,
    /// The scenario of every run.
    pub scenario: String,
    /// Where the runs' directories go.
    pub out: PathBuf,
    /// Service-name prefix of the runs (each run adds its own suffix).
    pub namespace: String,
    /// The closed-loop check's least clearance, m.
    pub min_clearance_m: f64,
    /// The deadline check's most deadline misses, % of ticks.
    pub max_miss_pct: f64,
    /// Every run's loop rate, Hz (the scenarios' own if `None`).
    pub rate_hz: Option<f64>,
}

impl ConformanceOptions {
    /// Checks `command` as `role` on case A, in `runs/conformance-<role>`, asking 0.1 m of
    /// clearance and at most 1 % of the ticks missed.
    pub fn new(role: Role, command: Vec<String>) -> ConformanceOptions {
        ConformanceOptions {
            role,
            command,
            scenario: "case-a".into(),
            out: PathBuf::from("runs").join(format!("conformance-{role}")),
            namespace: format!("omnifuzz-conf-{}", std::process::id()),
            min_clearance_m: 0.1,
            max_miss_pct: 1.0,
            rate_hz: None,
        }
    }
}

/// One loop run of the battery and the checks judged on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trial {
    /// Lockstep, the whole scenario: every frame answered once, a clean exit at the end of
    /// run, the closed-loop outcome.
    Lockstep,
    /// Lockstep, the built-in three-leg `patrol`: the candidate steers to each frame's
    /// waypoint, not to the scenario's first.
    Patrol,
    /// The same with a rogue forging every kind of message: the run must not change.
    Forged,
    /// Realtime, 5 s: valid messages (here and in the lockstep run), the deadline, and the
    /// candidate's hop.
    Realtime,
    /// Realtime, the plant SIGKILLed and restarted: the candidate follows the new epoch.
    PlantRestart,
    /// Realtime, the candidate sent SIGTERM, then SIGKILLed, restarted each time.
    Signals,
}

impl Trial {
    /// Every trial, in the order they run.
    pub const ALL: [Trial; 6] =
        [Trial::Lockstep, Trial::Patrol, Trial::Forged, Trial::Realtime, Trial::PlantRestart, Trial::Signals];

    /// Its name (and its run directory's).
    pub fn name(self) -> &'static str {
        match self {
            Trial::Lockstep => "lockstep",
            Trial::Patrol => "patrol",
            Trial::Forged => "forged",
            Trial::Realtime => "realtime",
            Trial::PlantRestart => "plant-restart",
            Trial::Signals => "signals",
        }
    }

    /// The run it is, for a candidate in `o`, as a rig (what `omnifuzz rig show` would print
    /// of it).
    pub fn rig(self, o: &ConformanceOptions) -> Rig {
        let role = o.role;
        let mut base = Rig {
            scenario: (&o.scenario).into(),
            rate_hz: o.rate_hz,
            namespace: Some(format!("{}-{}", o.namespace, self.name())),
            // A candidate that stops answering a lockstep plant would hang the run, and one
            // that never connects is told so in 20 s, not a minute per run.
            time_limit_s: Some(180.0),
            connect_timeout_s: Some(20.0),
            output: OutputSpec {
                dir: Some(o.out.join(self.name())),
                plots: Some(false),
                ..OutputSpec::default()
            },
            ..Rig::default()
        };
        *base.roles.get_mut(role) = RoleSpec::Command(o.command.clone());
        let faults = |kill: Vec<Kill>, term: Vec<Kill>| FaultSpec { kill, term, ..FaultSpec::default() };
        match self {
            Trial::Lockstep => Rig { mode: Mode::Lockstep, ..base },
            Trial::Patrol => Rig { mode: Mode::Lockstep, scenario: PATROL.into(), ..base },
            Trial::Forged => Rig {
                mode: Mode::Lockstep,
                faults: FaultSpec { rogue: true, ..FaultSpec::default() },
                ..base
            },
            Trial::Realtime => Rig { duration_s: Some(5.0), ..base },
            Trial::PlantRestart => Rig {
                duration_s: Some(4.0),
                supervise: true,
                faults: faults(vec![Kill { role: Role::Plant, at_s: 1.5 }], Vec::new()),
                ..base
            },
            Trial::Signals => Rig {
                // The SIGKILL comes after the SIGTERM's whole grace.
                duration_s: Some(10.0),
                supervise: true,
                faults: faults(
                    vec![Kill { role, at_s: 1.5 + judge::SIGTERM_GRACE_S + 1.0 }],
                    vec![Kill { role, at_s: 1.5 }],
                ),
                ..base
            },
        }
    }

    /// The launcher's options of [`Trial::rig`].
    pub fn options(self, o: &ConformanceOptions) -> anyhow::Result<RunOptions> {
        self.rig(o).options()
    }
}

/// The built-in route the patrol trial drives (whatever scenario the battery was given).
const PATROL: &str = "patrol";

/// The names of the checks, in the order they are reported (trial by trial).
pub const CHECKS: [&str; 10] = [
    judge::ANSWERS_ONCE,
    judge::EXITS_AT_END,
    judge::CLOSED_LOOP,
    judge::FOLLOWS_ROUTE,
    judge::IGNORES_FORGED,
    judge::VALID_MESSAGES,
    judge::MEETS_DEADLINE,
    judge::FOLLOWS_RESTART,
    judge::EXITS_ON_SIGTERM,
    judge::RESTARTS_AFTER_SIGKILL,
];

impl Trial {
    /// The checks judged on its run. (Validity is judged in real time: a lockstep plant
    /// waits for a valid answer, so there one malformed command ends the run.)
    pub fn checks(self) -> &'static [&'static str] {
        match self {
            Trial::Lockstep => &CHECKS[..3],
            Trial::Patrol => &CHECKS[3..4],
            Trial::Forged => &CHECKS[4..5],
            Trial::Realtime => &CHECKS[5..7],
            Trial::PlantRestart => &CHECKS[7..8],
            Trial::Signals => &CHECKS[8..],
        }
    }
}

/// Runs the battery; `progress` hears of each trial as it starts, and of each run of a
/// trial again, with why ([`judge::attempt`]). A trial whose run fails
/// fails every check judged on it, with the run's error as the reason; a Ctrl-C ends the
/// battery with an error.
pub fn run(o: &ConformanceOptions, mut progress: impl FnMut(Trial, Option<&str>)) -> anyhow::Result<Battery> {
    if o.role == Role::Plant {
        bail!(
            "--role plant: a plant of your own cannot be checked yet (the checks read our plant's logs); check a controller or an estimator"
        );
    }
    if o.command.is_empty() {
        bail!("no candidate: give its command line after --, e.g. -- python3 controller.py");
    }
    // A scenario that cannot load is the caller's mistake, not nine failures of the candidate.
    omnifuzz_launcher::catalog::load_scenario(&o.scenario, None)?;
    let role = o.role;
    let mut checks = Vec::new();
    let mut clean: Option<(judge::RunFacts, PathBuf)> = None;
    // A Ctrl-C between two runs (or one a run ended in an error) ends the battery too.
    let stop = omnifuzz_common::signals::Termination::install()?;
    // Why each run of the current trial before this one was run again.
    let mut rerun: Vec<String> = Vec::new();
    let mut realtime: Vec<judge::RunFacts> = Vec::new();
    let mut trials = std::collections::VecDeque::from(Trial::ALL);
    while let Some(trial) = trials.pop_front() {
        if stop.requested() {
            return Ok(Battery::interrupted(checks, &stop, format!("before the {} run", trial.name())));
        }
        // A trial run again is run next, so reasons left are this trial's.
        let again = rerun.last();
        progress(trial, again.map(String::as_str));
        let mut options = trial.options(o)?;
        if again.is_some() {
            // Each run of the trial keeps its own directory and services.
            let k = rerun.len() + 1;
            options.out = options.out.map(|d| d.with_file_name(format!("{}-{k}", trial.name())));
            options.namespace = options.namespace.map(|n| format!("{n}-{k}"));
        }
        let s = match omnifuzz_launcher::run(&options, &omnifuzz_launcher::NoProducts) {
            Ok(s) if s.interrupted => {
                return Ok(Battery::interrupted(checks, &stop, format!("during the {} run", trial.name())));
            }
            // A run that a stop request ended in an error is the stop, not the candidate's
            // failure.
            Err(_) if stop.requested() => {
                return Ok(Battery::interrupted(checks, &stop, format!("during the {} run", trial.name())));
            }
            Ok(s) => s,
            Err(e) => {
                let why = format!("the {} run failed: {e:#}", trial.name());
                checks.extend(trial.checks().iter().map(|n| Check::fail(n, why.clone())));
                rerun.clear();
                continue;
            }
        };
        let f = judge::RunFacts::of(&s);
        let before = checks.len();
        match trial {
            Trial::Lockstep => {
                checks.push(judge::answers_once(role, &f));
                checks.push(judge::exits_at_end_of_run(role, &f));
                let tracking = match role {
                    Role::Estimator => {
                        let mut rows = Vec::new();
                        match omnifuzz_launcher::output::for_each_row(
                            &s.out_dir.join("trajectory.csv"),
                            |r| rows.push(r),
                        ) {
                            Ok(()) => Some(judge::Tracking::of(rows)),
                            Err(e) => {
                                checks.push(Check::fail(
                                    judge::CLOSED_LOOP,
                                    format!("cannot read the trajectory: {e:#}"),
                                ));
                                None
                            }
                        }
                    }
                    _ => None,
                };
                if role != Role::Estimator || tracking.is_some() {
                    checks.push(judge::closed_loop(&f, o.min_clearance_m, tracking.as_ref()));
                }
                clean = Some((f.clone(), s.out_dir));
            }
            Trial::Patrol => {
                let legs =
                    omnifuzz_launcher::catalog::load_scenario(PATROL, None)?.target.legs().unwrap_or(0);
                checks.push(judge::follows_route(&f, legs));
            }
            Trial::Forged => checks.push(match &clean {
                Some((clean, dir)) => match (trajectory(dir), trajectory(&s.out_dir)) {
                    (Ok(a), Ok(b)) => judge::ignores_forged(clean, &f, &a, &b),
                    (Err(e), _) | (_, Err(e)) => {
                        Check::fail(judge::IGNORES_FORGED, format!("cannot read a trajectory: {e:#}"))
                    }
                },
                None => {
                    Check::fail(judge::IGNORES_FORGED, "no clean lockstep run to compare with (it failed)")
                }
            }),
            Trial::Realtime => {
                realtime.push(f.clone());
                // Malformed answers in the lockstep run and in every realtime run count (a
                // run again is no second chance for them).
                let lockstep = clean.as_ref().map(|(c, _)| c);
                checks.push(judge::valid_messages(role, lockstep.into_iter().chain(&realtime)));
                checks.push(judge::meets_deadline(role, &f, o.max_miss_pct));
            }
            Trial::PlantRestart => checks.push(judge::follows_plant_restart(role, &f)),
            Trial::Signals => {
                checks.push(judge::exits_on_sigterm(role, &f));
                checks.push(judge::restarts_after_sigkill(role, &f));
            }
        }
        let judged = checks.split_off(before);
        match judge::attempt(trial.name(), judged, &f, o.max_miss_pct, rerun.len() + 1, &rerun) {
            Err(why) => {
                rerun.push(why);
                trials.push_front(trial);
            }
            Ok(judged) => {
                checks.extend(judged);
                rerun.clear();
            }
        }
    }
    Ok(Battery { checks, interrupted_by: None, interrupted_why: None })
}

/// What a battery judged: every check, or — when a stop request cut it short — the checks
/// of the runs that finished, and why it is not complete.
#[derive(Debug, Clone)]
pub struct Battery {
    /// The checks, in the order of the runs.
    pub checks: Vec<Check>,
    /// The signal that stopped the battery before its last run, if one did.
    pub interrupted_by: Option<i32>,
    /// What it stopped in, if it did.
    pub interrupted_why: Option<String>,
}

impl Battery {
    fn interrupted(
        checks: Vec<Check>,
        stop: &omnifuzz_common::signals::Termination,
        when: String,
    ) -> Battery {
        let signal = stop.signal().unwrap_or(15);
        let why = format!(
            "interrupted by signal {signal} {when}: {} checks were judged, the rest never were (this is no verdict on the candidate)",
            checks.len()
        );
        Battery { checks, interrupted_by: Some(signal), interrupted_why: Some(why) }
    }
}

/// What a trajectory says of the robot and the commands, row by row: what the forged
/// traffic must not change.
pub fn trajectory(dir: &Path) -> anyhow::Result<Vec<[f64; 6]>> {
    let mut rows = Vec::new();
    omnifuzz_launcher::output::for_each_row(&dir.join("trajectory.csv"), |r| {
        rows.push([r.robot.x, r.robot.y, r.robot.theta, r.applied[0], r.applied[1], r.applied[2]])
    })?;
    Ok(rows)
}

/// The checks as a table for the terminal.
pub fn report_text(role: Role, command: &[String], checks: &[Check]) -> String {
    let mut t = format!("conformance of `{}` as the {role}\n", command.join(" "));
    for c in checks {
        let v = match c.verdict {
            Verdict::Pass => "pass",
            Verdict::Fail => "FAIL",
            Verdict::Inconclusive => "????",
        };
        // The first line, and of a failed run's log (the rest, in conformance.json) its
        // last line: where a candidate could not start, that is why (a Python traceback
        // ends with its error). An unjudged check shows all of it: each run and what
        // disturbed it.
        let reason = match c.verdict {
            Verdict::Inconclusive => c.reason.replace('\n', "\n        "),
            _ => {
                let mut lines = c.reason.lines().filter(|l| !l.trim().is_empty());
                let first = lines.next().unwrap_or("").to_string();
                match lines.next_back() {
                    Some(last) => format!("{first}\n  {:<32} … {}", "", last.trim()),
                    None => first,
                }
            }
        };
        t += &format!("  {v}  {:<26} {reason}\n", c.name);
    }
    let count = |v: Verdict| checks.iter().filter(|c| c.verdict == v).count();
    t += &format!("{} of {} checks passed", count(Verdict::Pass), checks.len());
    match count(Verdict::Inconclusive) {
        0 => t += "\n",
        n => {
            t += &format!(
                ", {n} could not be judged: the machine was disturbed in every run (run it again on a quieter machine)\n"
            )
        }
    }
    t
}

/// The exit status the battery's checks give: 0 when every check passed, 1 when one
/// failed, else 3 when one could not be judged (2 is a usage error, as for every command).
pub fn exit_code(checks: &[Check]) -> u8 {
    if checks.iter().any(|c| c.verdict == Verdict::Fail) {
        1
    } else if checks.iter().any(|c| c.verdict == Verdict::Inconclusive) {
        3
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_fault_the_battery_injects_leaves_time_to_judge_the_recovery() {
        // Else a stretch the end cut off would pass as a deadline miss (judge::unrecovered).
        for role in [Role::Estimator, Role::Controller] {
            for t in Trial::ALL {
                let o = t.options(&ConformanceOptions::new(role, vec!["x".into()])).unwrap();
                for k in o.kills.iter().chain(&o.terms) {
                    let end = o.duration.expect("a faulted trial has a duration");
                    assert!(k.at_s + judge::CUT_OFF_ALLOWANCE_S < end, "{t:?}: {k:?} ends at {end} s");
                }
            }
        }
    }

    #[test]
    fn an_unjudged_check_is_no_pass_and_is_shown_whole() {
        let pass = Check::pass(judge::ANSWERS_ONCE, "ok");
        let unjudged = Check {
            verdict: Verdict::Inconclusive,
            timed: true,
            ..Check::fail(judge::MEETS_DEADLINE, "9 of 900 ticks missed\n(this run too was disturbed: steal)")
        };
        assert_eq!(exit_code(std::slice::from_ref(&pass)), 0);
        assert_eq!(exit_code(&[pass.clone(), unjudged.clone()]), 3);
        assert_eq!(exit_code(&[unjudged.clone(), Check::fail(judge::CLOSED_LOOP, "hit")]), 1);
        let text = report_text(Role::Controller, &["c".into()], &[pass, unjudged]);
        assert!(
            text.contains("????  meets-the-deadline") && text.contains("this run too was disturbed"),
            "{text}"
        );
        assert!(text.contains("1 of 2 checks passed, 1 could not be judged"), "{text}");
    }

    #[test]
    fn a_candidate_that_cannot_start_shows_why_on_each_failed_check_s_line() {
        let failed = Check::fail(
            judge::CLOSED_LOOP,
            "the controller exited early (exit code 1); its log (runs/x/controller.log):\n\
             Traceback (most recent call last):\n  File \"c.py\", line 3, in <module>\n\
             ModuleNotFoundError: No module named 'iceoryx2'\n\n",
        );
        let text = report_text(
            Role::Controller,
            &["c".into()],
            &[failed, Check::fail(judge::ANSWERS_ONCE, "twice")],
        );
        let lines: Vec<&str> = text.lines().collect();
        assert!(lines[1].contains("FAIL  closed-loop") && lines[1].contains("exited early"), "{text}");
        assert!(lines[2].ends_with("… ModuleNotFoundError: No module named 'iceoryx2'"), "{text}");
        assert!(lines[3].contains("FAIL  answers") && lines[3].ends_with("twice"), "{text}");
    }
}
