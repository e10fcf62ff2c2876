//! The in-process simulation as a user runs it: the paper's cases reach the target, the
//! same seed gives the same bytes, and the measurements it writes replay to the same
//! estimates.

use std::path::{Path, PathBuf};

use omnifuzz::sim::run;
use omnifuzz_common::record::Outcome;
use omnifuzz_launcher::catalog::load_scenario;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("omnifuzz-sim-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn scenario(name: &str) -> omnifuzz_common::scenario::Scenario {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
    load_scenario(p.to_str().unwrap(), None).unwrap()
}

#[test]
fn the_three_cases_reach_the_target_without_collision() {
    for case in ["case-a", "case-b", "case-c"] {
        let s = scenario(case);
        let r = run(&s, |_| {}).unwrap();
        let sum = r.summary();
        assert_eq!(sum.outcome, Outcome::Reached, "{case}: {sum:?}");
        assert!(sum.min_clearance_m > 0.0, "{case}");
        let last = r.rows.last().unwrap();
        let [tx, ty] = s.target.first();
        let d = (last.robot.x - tx).hypot(last.robot.y - ty);
        assert!(
            d < s.target.tolerance_m && last.robot.speed() < s.target.speed_tolerance,
            "{case}: at rest on target"
        );
        assert!(sum.ekf_rmse_m < 0.05, "{case}: EKF RMSE {}", sum.ekf_rmse_m);
    }
}

#[test]
fn the_robot_stops_at_the_target_instead_of_circling_it() {
    // Without the damping term the paper's force law alone leaves a frictionless double
    // integrator: it speeds up without bound (here into the obstacle, 2.8 s in) or
    // overshoots, and never comes to rest on the target within the time limit.
    let mut s = scenario("case-a");
    s.controller.damping = 0.0;
    s.timeout_s = 40.0;
    let outcome = run(&s, |_| {}).unwrap().outcome;
    assert!(matches!(outcome, Outcome::Timeout | Outcome::Collision), "{outcome:?}");
}

#[test]
fn the_same_seed_gives_the_same_trajectory_bytes_and_another_seed_does_not() {
    let s = scenario("case-c");
    let dir = tmp("seed");
    let write = |seed: u64, file: &str| {
        let mut s = s.clone();
        s.seed = seed;
        let r = run(&s, |_| {}).unwrap();
        let p = dir.join(file);
        omnifuzz_launcher::output::write_trajectory(&r.rows, &p).unwrap();
        std::fs::read(p).unwrap()
    };
    let (a, b, c) = (write(5, "a.csv"), write(5, "b.csv"), write(6, "c.csv"));
    assert_eq!(a, b);
    assert_ne!(a, c);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn replaying_the_written_measurements_reproduces_the_estimates() {
    let s = scenario("case-c");
    let r = run(&s, |_| {}).unwrap();
    let dir = tmp("replay");
    let meas = dir.join("measurements.csv");
    omnifuzz_launcher::output::write_measurements(&r.rows, &meas).unwrap();
    let mut out = Vec::new();
    let rows = omnifuzz::replay::replay(&s, &meas, &mut out).unwrap();
    assert_eq!(rows as usize, r.rows.len());
    let text = String::from_utf8(out).unwrap();
    for (line, rec) in text.lines().skip(1).zip(&r.rows) {
        let f: Vec<&str> = line.split(',').collect();
        let x: f64 = f[1].parse().unwrap();
        let y: f64 = f[2].parse().unwrap();
        assert_eq!(x.to_bits(), rec.estimate.x.to_bits());
        assert_eq!(y.to_bits(), rec.estimate.y.to_bits());
        assert_eq!(f[22], rec.est_status.name());
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_bad_scenario_names_the_file_and_field() {
    let dir = tmp("bad");
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/case-a.toml")).unwrap();
    let cases = [
        (text.replace("rate_hz = 1000.0", "rate_hz = -5.0"), "rate_hz"),
        (text.replace("radius_m = 0.3", "radius_m = 0.3\ncolour = 'red'"), "colour"),
        (text.replace("[target]", "[target]\ntolerance_m = 0.0"), "target.tolerance_m"),
        (text.replace("kind = \"circular\"", "kind = \"teleport\""), "teleport"),
    ];
    for (i, (t, field)) in cases.iter().enumerate() {
        let p = dir.join(format!("bad{i}.toml"));
        std::fs::write(&p, t).unwrap();
        let e = load_scenario(p.to_str().unwrap(), None).unwrap_err().to_string();
        assert!(e.contains(&format!("bad{i}.toml")) && e.contains(field), "{e}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_torn_final_record_is_dropped_never_misread() {
    let s = scenario("case-a");
    let r = run(&s, |_| {}).unwrap();
    let dir = tmp("torn");
    let p = dir.join("trajectory.csv");
    omnifuzz_launcher::output::write_trajectory(&r.rows[..500], &p).unwrap();
    let full = std::fs::read(&p).unwrap();
    // Cut the file at every point inside the last record: the first 499 rows survive.
    let last_start = full[..full.len() - 1].iter().rposition(|&b| b == b'\n').unwrap() + 1;
    for cut in (last_start + 1..full.len()).step_by(7) {
        std::fs::write(&p, &full[..cut]).unwrap();
        let (rows, torn) = omnifuzz_launcher::output::read_trajectory_tolerant(&p).unwrap();
        assert!(torn, "cut at {cut}");
        assert_eq!(rows.len(), 499);
        assert_eq!(rows[498], {
            let mut want = r.rows[498];
            want.pixel = [0.0; 2];
            want.pixel_valid = false;
            want
        });
    }
    // A whole file reads back whole.
    std::fs::write(&p, &full).unwrap();
    let (rows, torn) = omnifuzz_launcher::output::read_trajectory_tolerant(&p).unwrap();
    assert!(!torn);
    assert_eq!(rows.len(), 500);
    // Damage in the middle is an error, not silently skipped.
    let mut bad = full.clone();
    let mid = bad.len() / 2;
    bad[mid] = b'x';
    bad[mid + 1] = b',';
    std::fs::write(&p, &bad).unwrap();
    assert!(omnifuzz_launcher::output::read_trajectory_tolerant(&p).is_err());
    std::fs::remove_dir_all(dir).unwrap();
}
