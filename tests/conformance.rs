//! `omnifuzz conformance` against known candidates: our own controller and estimator pass
//! every check; the Python example controller passes every check; the deliberately broken
//! one fails exactly the checks it breaks. The Python cases need iceoryx2's binding: they
//! use `$OMNIFUZZ_PYTHON`, else `target/pyenv/bin/python` (what `.ci/run` makes), and say
//! "skipped" without one (`common::need`).

use std::path::PathBuf;

use omnifuzz::conformance::{ConformanceOptions, run};
use omnifuzz_common::mode::Role;

/// Runs `omnifuzz conformance` (the binary: the launcher starts its children from its own
/// executable) and reads back conformance.json: per check, its name, verdict and reason.
fn battery(role: Role, command: Vec<String>, tag: &str) -> Vec<(String, String, String)> {
    battery_on(role, command, tag, &[])
}

/// [`battery`] with more of conformance's options (`--scenario …`).
pub(crate) fn battery_on(
    role: Role,
    command: Vec<String>,
    tag: &str,
    options: &[&str],
) -> Vec<(String, String, String)> {
    // Beside other tests (never beside another battery), the deadline check counts their
    // CPU time as the machine's disturbance and runs again or says inconclusive, never
    // passes on it (`common::serial`).
    let dir = std::env::temp_dir().join(format!("omnifuzz-conformance-test-{}-{tag}", std::process::id()));
    let out = crate::common::omnifuzz(&format!("conformance-{tag}"))
        .args(["conformance", "--role", role.name(), "--out"])
        .arg(&dir)
        .args(options)
        .arg("--")
        .args(&command)
        .output()
        .expect("omnifuzz runs");
    let json = std::fs::read_to_string(dir.join("conformance.json"))
        .unwrap_or_else(|e| panic!("no conformance.json ({e}): {}", String::from_utf8_lossy(&out.stderr)));
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let checks: Vec<(String, String, String)> = v["checks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let s = |k: &str| c[k].as_str().unwrap().to_string();
            (s("name"), s("verdict"), s("reason"))
        })
        .collect();
    // 0: every check passed; 1: one failed; 3: none failed, one could not be judged (the
    // deadline, when the machine was disturbed in each of its runs: a shared VM's other
    // tenants can steal 10 % of the CPU for minutes).
    let has = |v: &str| checks.iter().any(|c| c.1 == v);
    let expected = if has("fail") {
        1
    } else if has("inconclusive") {
        3
    } else {
        0
    };
    assert_eq!(out.status.code(), Some(expected), "the exit status sums up the verdicts: {checks:#?}");
    for c in checks.iter().filter(|c| c.1 == "inconclusive") {
        println!("not judged on this machine now: {}: {}", c.0, c.2);
    }
    // What the battery started (a candidate's own children too) ended with it.
    let left = crate::common::processes_of(&format!("conformance-{tag}"));
    assert!(left.is_empty(), "the battery of {command:?} left {left:?} running");
    let _ = std::fs::remove_dir_all(&dir);
    checks
}

fn failed(checks: &[(String, String, String)]) -> Vec<&str> {
    checks.iter().filter(|c| c.1 == "fail").map(|c| c.0.as_str()).collect()
}

fn example(script: &str) -> Option<Vec<String>> {
    use crate::common::{Need, has_for, need::python_with_iceoryx2};
    if !has_for(&format!("conformance::the_batteries…: the battery of {script}"), &[Need::Python]) {
        return None;
    }
    let py = python_with_iceoryx2().expect("checked just now");
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples/python-controller").join(script);
    Some(vec![py.display().to_string(), path.display().to_string()])
}

/// The four batteries, one after another in one test: batteries must not overlap (each
/// would judge the other's load), and as separate tests they would hold the harness's
/// threads idle while they wait their turn.
#[test]
fn the_batteries_pass_our_candidates_and_fail_the_broken_one_on_exactly_what_it_breaks() {
    let _turn = crate::common::BATTERIES.one_at_a_time();
    our_own_controller_passes_every_check();
    our_own_estimator_passes_every_check();
    the_python_example_controller_passes_every_check();
    the_broken_controller_fails_exactly_the_checks_it_breaks();
}

fn our_own_controller_passes_every_check() {
    let checks = battery(Role::Controller, vec![env!("CARGO_BIN_EXE_omnifuzz-controller").into()], "ctl");
    assert_eq!(checks.len(), 10);
    assert!(failed(&checks).is_empty(), "our controller: {checks:#?}");
}

fn our_own_estimator_passes_every_check() {
    let checks = battery(Role::Estimator, vec![env!("CARGO_BIN_EXE_omnifuzz-estimator").into()], "est");
    assert!(failed(&checks).is_empty(), "our estimator: {checks:#?}");
}

fn the_python_example_controller_passes_every_check() {
    let Some(cmd) = example("controller.py") else { return };
    let checks = battery(Role::Controller, cmd, "py");
    assert!(failed(&checks).is_empty(), "the Python example: {checks:#?}");
}

fn the_broken_controller_fails_exactly_the_checks_it_breaks() {
    let Some(cmd) = example("broken_controller.py") else { return };
    let checks = battery(Role::Controller, cmd, "broken");
    assert_eq!(
        failed(&checks),
        ["answers-every-frame-once", "follows-the-route", "ignores-forged-traffic", "exits-on-sigterm"],
        "the broken controller: {checks:#?}"
    );
}

#[test]
fn a_plant_of_ones_own_and_an_empty_command_are_refused_up_front() {
    let plant = run(&ConformanceOptions::new(Role::Plant, vec!["true".into()]), |_, _| {});
    assert!(plant.unwrap_err().to_string().contains("plant"));
    let empty = run(&ConformanceOptions::new(Role::Controller, vec![]), |_, _| {});
    assert!(empty.unwrap_err().to_string().contains("no candidate"));
}
