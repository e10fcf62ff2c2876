//! Bad input and a hostile environment get a clear error naming what is wrong — never a
//! panic, never a silent run of something the loop would reject.

use std::process::{Command, Stdio};

use crate::common::*;

fn omnifuzz(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_omnifuzz")).args(args).output().unwrap()
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn no_panic(o: &std::process::Output) {
    let e = stderr(o);
    assert!(!e.contains("panicked") && o.status.code() != Some(101), "{e}");
}

/// case-a with `from` replaced by `to`, written to `dir`.
fn edited_case_a(dir: &std::path::Path, from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(scenario("case-a")).unwrap();
    assert!(text.contains(from), "{from}");
    let p = dir.join("edited.toml");
    std::fs::write(&p, text.replace(from, to)).unwrap();
    p.display().to_string()
}

#[test]
fn a_scenario_the_loop_would_reject_is_refused_before_anything_runs() {
    let dir = tmp("far");
    let ns = namespace("far");
    for (from, to, field) in [
        // Positions beyond what a message carries: every frame would be rejected.
        ("start = [6.0, 10.0]", "start = [2e6, 10.0]", "robot.start"),
        // A heading of 1e300 rad: finite, and meaningless.
        ("[robot]", "[robot]\ntheta = 1e300", "robot.theta"),
        ("position = [7.2, 0.8]", "position = [7.2, 1e9]", "target.position"),
        // A route whose second waypoint is its first: reached as the leg starts.
        ("position = [7.2, 0.8]", "waypoints = [[7.2, 0.8], [7.2, 0.8]]", "target.waypoints[1]"),
        ("position = [7.2, 0.8]", "position = [7.2, 0.8]\nwaypoints = [[1.0, 1.0]]", "not both"),
        ("position = [7.2, 0.8]", "waypoints = [[7.2, 0.8], [1.0, nan]]", "target.waypoints[1]"),
    ] {
        let p = edited_case_a(&dir, from, to);
        for cmd in
            [vec!["sim", "--scenario", &p, "--no-plots"], vec!["run", "--scenario", &p, "--namespace", &ns]]
        {
            let o = crate::common::tagged(Command::new(env!("CARGO_BIN_EXE_omnifuzz")), &ns)
                .args(&cmd)
                .current_dir(&dir)
                .output()
                .unwrap();
            assert!(!o.status.success(), "{cmd:?} accepted {to}");
            let e = stderr(&o);
            assert!(e.contains(field) && e.contains("edited.toml"), "{cmd:?}: {e}");
            no_panic(&o);
        }
    }
    assert_clean(&ns);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_copied_scenario_s_relative_fis_path_is_named_as_relative_to_the_file() {
    let dir = tmp("copied-scenario");
    let text = std::fs::read_to_string(scenario("case-a")).unwrap();
    let p = dir.join("copy.toml");
    std::fs::write(&p, format!("{text}\n[controller]\nforce_fis = \"../fis/force.fis\"\n")).unwrap();
    let o = omnifuzz(&["sim", "--scenario", p.to_str().unwrap(), "--out", dir.join("out").to_str().unwrap()]);
    no_panic(&o);
    let e = stderr(&o);
    assert!(!o.status.success());
    assert!(
        e.contains(
            "controller.force_fis = \"../fis/force.fis\" is relative to the scenario file's directory"
        ),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_cpu_that_does_not_exist_is_refused() {
    let o = omnifuzz(&["run", "--scenario", "case-a", "--cpu", "99"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("CPU 99 is not available"), "{}", stderr(&o));
    let o = omnifuzz(&["run", "--scenario", "case-a", "--pin", "99"]);
    assert!(stderr(&o).contains("CPU 99 is not available"), "{}", stderr(&o));
}

#[test]
fn sim_stops_at_its_duration_and_streams_a_day_long_scenario() {
    let dir = tmp("sim-duration");
    let o = omnifuzz(&[
        "sim",
        "--scenario",
        "bench",
        "--duration",
        "5",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&dir);
    assert_eq!(s["outcome"], "stopped");
    assert_eq!(s["cycles"], 5001);
    assert_eq!(std::fs::read_to_string(dir.join("trajectory.csv")).unwrap().lines().count(), 5002);
    let o = omnifuzz(&["sim", "--scenario", "case-a", "--duration=-1"]);
    assert!(!o.status.success() && stderr(&o).contains("--duration"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_fault_mix_too_dense_to_mean_anything_is_refused_by_sim_and_run_alike() {
    // A mean of 1 ns would draw faults forever before the first cycle.
    for cmd in ["sim", "run"] {
        for (flag, v) in
            [("--chaos", "1e-9"), ("--chaos-stall", "0"), ("--chaos", "nan"), ("--chaos-stall", "inf")]
        {
            let mut args = vec![cmd, "--scenario", "case-a", flag, v];
            if cmd == "run" && flag == "--chaos" {
                args.push("--supervise");
            }
            let o = omnifuzz(&args);
            no_panic(&o);
            assert!(
                !o.status.success() && stderr(&o).contains(&format!("{flag} must be")),
                "{args:?}: {}",
                stderr(&o)
            );
        }
    }
}

/// `omnifuzz ARGS` with writes limited to 500 KiB (a full disk, without root): room for
/// the loop's shared-memory segments (files too, under the same limit), not for a log of
/// more than a second or two.
fn with_small_disk(args: &str) -> std::process::Output {
    let exe = env!("CARGO_BIN_EXE_omnifuzz");
    Command::new("sh").arg("-c").arg(format!("ulimit -f 1000; exec {exe} {args}")).output().unwrap()
}

#[test]
fn a_log_that_cannot_be_written_ends_the_run_at_once_naming_the_file() {
    let dir = tmp("full");
    let o = with_small_disk(&format!("sim --scenario case-a --no-plots --out {}", dir.join("sim").display()));
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("cannot write") && stderr(&o).contains("sim/trajectory.csv"),
        "{}",
        stderr(&o)
    );
    no_panic(&o);
    let ns = namespace("full");
    let o = with_small_disk(&format!(
        "run --scenario case-a --no-plots --namespace {ns} --out {}",
        dir.join("run").display()
    ));
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("the plant failed") && e.contains("run/trajectory.csv") && e.contains("File too large"),
        "{e}"
    );
    no_panic(&o);
    assert_clean(&ns);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn output_to_a_closed_pipe_or_a_full_device_is_no_panic() {
    let fis = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fis/angle.fis");
    let fis = fis.to_str().unwrap();
    let dir = tmp("pipes");
    let plot_out = dir.join("plot");
    let plot = ["fis", "plot", fis, "--resolution", "8", "--out", plot_out.to_str().unwrap()];
    for args in [vec!["fis", "show", fis], plot.to_vec()] {
        // A reader that has gone away: the command ends quietly.
        let mut child = Command::new(env!("CARGO_BIN_EXE_omnifuzz"))
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let o = child.wait_with_output().unwrap();
        no_panic(&o);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        // A full device: an error that says so.
        let full = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_omnifuzz")).args(&args).stdout(full).output().unwrap();
        no_panic(&o);
        assert!(
            !o.status.success() && stderr(&o).contains("cannot write to standard output"),
            "{}",
            stderr(&o)
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn ekf_replay_refuses_an_empty_file_and_times_out_of_step() {
    let dir = tmp("replay");
    let empty = dir.join("empty.csv");
    std::fs::write(&empty, "").unwrap();
    let o = omnifuzz(&["ekf", "replay", "--scenario", "case-a", empty.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("no measurements"), "{}", stderr(&o));
    let header_only = dir.join("header.csv");
    std::fs::write(&header_only, "t,u,v,valid\n").unwrap();
    let o = omnifuzz(&["ekf", "replay", "--scenario", "case-a", header_only.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("no measurements"), "{}", stderr(&o));
    for (rows, why) in [
        ("0,320,240,1\n0.5,320,240,1\n", "steps from 0 to 0.5"),
        ("0,320,240,1\n0.001,320,240,1\n0.001,320,240,1\n", "steps from 0.001 to 0.001"),
        ("0,320,240,1\n-0.001,320,240,1\n", "non-negative time"),
        ("inf,320,240,1\n", "non-negative time"),
    ] {
        let p = dir.join("bad.csv");
        std::fs::write(&p, format!("t,u,v,valid\n{rows}")).unwrap();
        let o = omnifuzz(&["ekf", "replay", "--scenario", "case-a", p.to_str().unwrap()]);
        assert!(!o.status.success(), "{rows:?} accepted");
        assert!(stderr(&o).contains(why) && stderr(&o).contains("bad.csv:"), "{rows:?}: {}", stderr(&o));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_run_or_sim_whose_logs_would_not_fit_is_refused_before_it_writes_a_byte() {
    // On main `sim --scenario bench` wrote 28 GB in 90 s (about 60 GB in all), and `run` a
    // day's 62 GB, with no warning; `--duration 1e-9` reported a billion cycles a second.
    let dir = tmp("budget");
    let out = dir.join("out");
    let ns = namespace("budget");
    for cmd in [
        vec!["sim", "--scenario", "bench", "--no-plots", "--out", out.to_str().unwrap()],
        vec!["run", "--scenario", "bench", "--no-plots", "--namespace", &ns, "--out", out.to_str().unwrap()],
        vec![
            "sim",
            "--scenario",
            "case-a",
            "--duration",
            "30",
            "--max-log-mb",
            "5",
            "--out",
            out.to_str().unwrap(),
        ],
    ] {
        let o = omnifuzz(&cmd);
        let e = stderr(&o);
        assert!(!o.status.success(), "{cmd:?} ran");
        assert!(e.contains("refused before it starts") && e.contains("--duration"), "{cmd:?}: {e}");
        no_panic(&o);
        assert!(!out.exists(), "{cmd:?} wrote {}", out.display());
    }
    // The cap it names lets it through.
    let o = omnifuzz(&[
        "sim",
        "--scenario",
        "case-a",
        "--duration",
        "1",
        "--max-log-mb",
        "1",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for cmd in [["sim", "--duration", "1e-9"], ["run", "--duration", "1e-9"]] {
        let o = omnifuzz(&cmd);
        assert!(
            !o.status.success() && stderr(&o).contains("shorter than one cycle"),
            "{cmd:?}: {}",
            stderr(&o)
        );
    }
    assert_clean(&ns);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_junit_file_that_cannot_be_written_is_refused_before_the_first_case() {
    // On main an unwritable --junit was found only after every case had run, and the
    // results table was lost with it.
    let plan = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("plans/paper.toml");
    let dir = tmp("junit-early");
    for junit in ["/dev/full".to_string(), dir.display().to_string()] {
        let o = omnifuzz(&[
            "test",
            plan.to_str().unwrap(),
            "--junit",
            &junit,
            "--out",
            dir.join("out").to_str().unwrap(),
        ]);
        let e = stderr(&o);
        assert!(!o.status.success() && e.contains("--junit"), "{junit}: {e}");
        assert!(!e.contains("[1/"), "{junit}: a case ran before the refusal: {e}");
        no_panic(&o);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
