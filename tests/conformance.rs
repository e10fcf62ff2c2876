//! `omnifuzz conformance` against known candidates: our own controller and estimator pass
//! every check; the Python example controller passes every check; the deliberately broken
//! one fails exactly the checks it breaks. The Python cases need iceoryx2's binding: they
//! use `$OMNIFUZZ_PYTHON`, else `target/pyenv/bin/python` (what `.ci/run` makes), and say
//! "skipped" without one.

use std::path::PathBuf;
use std::process::Command;
use std::sync::Mutex;

use omnifuzz::conformance::{ConformanceOptions, run};
use omnifuzz_common::mode::Role;

/// One battery at a time: two realtime loops at once on two cores would judge the
/// machine, not the candidate.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Runs `omnifuzz conformance` (the binary: the launcher starts its children from its own
/// executable) and reads back conformance.json: per check, its name, verdict and reason.
fn battery(role: Role, command: Vec<String>, tag: &str) -> Vec<(String, String, String)> {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = std::env::temp_dir().join(format!("omnifuzz-conformance-test-{}-{tag}", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_omnifuzz"))
        .args(["conformance", "--role", role.name(), "--out"])
        .arg(&dir)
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
    let _ = std::fs::remove_dir_all(&dir);
    checks
}

fn failed(checks: &[(String, String, String)]) -> Vec<&str> {
    checks.iter().filter(|c| c.1 == "fail").map(|c| c.0.as_str()).collect()
}

fn python() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("OMNIFUZZ_PYTHON") {
        // Asked for (CI sets it): a missing interpreter is a failure, not a skip.
        let p = PathBuf::from(p);
        assert!(p.exists(), "OMNIFUZZ_PYTHON={} does not exist", p.display());
        return Some(p);
    }
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/pyenv/bin/python");
    p.exists().then_some(p)
}

fn example(script: &str) -> Option<Vec<String>> {
    let Some(py) = python() else {
        println!("skipped: no Python with iceoryx2 (set OMNIFUZZ_PYTHON or run .ci/run's set-up)");
        return None;
    };
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples/python-controller").join(script);
    Some(vec![py.display().to_string(), path.display().to_string()])
}

#[test]
fn our_own_controller_passes_every_check() {
    let checks = battery(Role::Controller, vec![env!("CARGO_BIN_EXE_omnifuzz-controller").into()], "ctl");
    assert_eq!(checks.len(), 10);
    assert!(failed(&checks).is_empty(), "{checks:#?}");
}

#[test]
fn our_own_estimator_passes_every_check() {
    let checks = battery(Role::Estimator, vec![env!("CARGO_BIN_EXE_omnifuzz-estimator").into()], "est");
    assert!(failed(&checks).is_empty(), "{checks:#?}");
}

#[test]
fn the_python_example_controller_passes_every_check() {
    let Some(cmd) = example("controller.py") else { return };
    let checks = battery(Role::Controller, cmd, "py");
    assert!(failed(&checks).is_empty(), "{checks:#?}");
}

#[test]
fn the_broken_controller_fails_exactly_the_checks_it_breaks() {
    let Some(cmd) = example("broken_controller.py") else { return };
    let checks = battery(Role::Controller, cmd, "broken");
    assert_eq!(
        failed(&checks),
        ["answers-every-frame-once", "follows-the-route", "exits-on-sigterm"],
        "{checks:#?}"
    );
}

#[test]
fn a_plant_of_ones_own_and_an_empty_command_are_refused_up_front() {
    let plant = run(&ConformanceOptions::new(Role::Plant, vec!["true".into()]), |_, _| {});
    assert!(plant.unwrap_err().to_string().contains("plant"));
    let empty = run(&ConformanceOptions::new(Role::Controller, vec![]), |_, _| {});
    assert!(empty.unwrap_err().to_string().contains("no candidate"));
}
