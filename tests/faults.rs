//! The faults the loop must survive, each as a hostile tester causes it — with real
//! processes where the fault is about processes (exits, stalls, signals, the launcher's
//! death), and what the reports must say about it.

use std::process::Command;

use crate::common::*;
use omnifuzz_common::record::{ControllerMode, CycleRow, PlantMode};
use rustix::process::Signal;

fn rows(out: &std::path::Path) -> Vec<CycleRow> {
    omnifuzz_launcher::output::read_trajectory(&out.join("trajectory.csv")).unwrap()
}

fn events(s: &serde_json::Value) -> Vec<(String, String)> {
    s["faults"]["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| (e["role"].as_str().unwrap().to_string(), e["event"].as_str().unwrap().to_string()))
        .collect()
}

fn complete(rows: &[CycleRow]) {
    assert!(rows.iter().enumerate().all(|(i, r)| r.cycle == i as u64), "a gap or a duplicate in the log");
}

#[test]
fn a_process_stopped_by_someone_else_s_sigterm_is_a_death_and_is_restarted() {
    let ns = namespace("sigterm");
    let out = tmp("sigterm");
    let mut l = Launched::start(loop_command("case-a", "realtime", &ns, &out, &["--supervise"]));
    wait_for_logged_rows(&out.join("trajectory.csv"), 2000);
    // Not the launcher's doing: a clean exit by signal, mid-run.
    l.signal(2, Signal::TERM);
    let st = l.wait(120);
    assert!(st.success(), "{st}");
    let s = summary(&out);
    assert_eq!(s["outcome"], "reached");
    let ev = events(&s);
    for want in ["died", "restarted"] {
        assert!(ev.contains(&("controller".into(), want.into())), "controller {want} missing: {ev:?}");
    }
    let died =
        s["faults"]["events"].as_array().unwrap().iter().find(|e| e["event"] == "died").unwrap().clone();
    assert!(died["detail"].as_str().unwrap().contains("signal 15"), "{died}");
    // Every stretch recovered, but for one the end of the run cut off within conformance's
    // allowance: a missed last tick (DegradedStretch::outlasted), not the SIGTERM.
    let cut_off = (omnifuzz::conformance::judge::CUT_OFF_ALLOWANCE_S * 1000.0) as u64;
    for d in s["faults"]["stretches"].as_array().unwrap() {
        assert!(d["recovered"] == true || d["cycles"].as_u64().unwrap() <= cut_off, "{d}");
    }
    complete(&rows(&out));
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_launcher_s_sigterm_is_one_exit_not_a_death_of_the_restarted_process_too() {
    // `--term controller@1 --supervise`: the controller exits 143 and is restarted; the
    // restarted one exits 0 at the end of the run, as every receiver does. On main the
    // SIGTERM was still held against the role then: a second, false "died exit code 0" —
    // seen when the launcher notices the controller's exit before the plant's (in 1 of 2
    // runs here; lockstep, where the receivers end before the plant has written its logs).
    let ns = namespace("term-once");
    let out = tmp("term-once");
    let o = run_loop(
        "case-a",
        "realtime",
        &ns,
        &out,
        &["--supervise", "--term", "controller@1", "--duration", "3"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    let controller: Vec<(String, String)> = s["faults"]["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["role"] == "controller")
        .map(|e| (e["event"].as_str().unwrap().to_string(), e["detail"].as_str().unwrap().to_string()))
        .collect();
    let died: Vec<_> = controller.iter().filter(|(e, _)| e == "died").collect();
    assert_eq!(died.len(), 1, "one exit after the SIGTERM, nothing more: {controller:?}");
    assert!(!died[0].1.contains("exit code 0"), "{controller:?}");
    assert!(controller.iter().any(|(e, _)| e == "restarted"), "{controller:?}");
    assert_eq!(s["exits"]["controller"], "exit code 0");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_supervised_lockstep_run_with_a_long_stalled_controller_ends_instead_of_hanging() {
    // The plant gives up on the silent controller after 10 s and fails; the estimator sees
    // its end of run and finishes. The supervisor must restart the plant *and* the
    // estimator, and the controller, resumed, must follow the new plant — not the dead
    // plant's end of run still in its queue.
    let ns = namespace("hang");
    let out = tmp("hang");
    let mut l = Launched::start(loop_command(
        "case-a",
        "lockstep",
        &ns,
        &out,
        &["--supervise", "--resume", "--stall", "controller@0.3:11"],
    ));
    let st = l.wait(120);
    assert!(st.success(), "{st}");
    let s = summary(&out);
    assert_eq!(s["outcome"], "reached");
    let ev = events(&s);
    assert!(ev.contains(&("plant".into(), "restarted".into())), "{ev:?}");
    assert!(ev.contains(&("estimator".into(), "restarted".into())), "{ev:?}");
    complete(&rows(&out));
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_stalled_plant_brakes_through_the_periods_it_skipped() {
    let ns = namespace("plant-stall");
    let out = tmp("plant-stall");
    let o = run_loop("case-a", "realtime", &ns, &out, &["--stall", "plant@3:2", "--duration", "8"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = rows(&out);
    complete(&rows);
    // The longest run of skipped periods is the stall.
    let (mut best, mut at, mut run) = (0, 0, 0);
    for (i, r) in rows.iter().enumerate() {
        run = if r.skipped { run + 1 } else { 0 };
        if run > best {
            (best, at) = (run, i + 1 - run);
        }
    }
    assert!(best > 1500, "the 2 s stall must show as skipped periods: {best}");
    let stall = &rows[at..at + best];
    // The hold counts from the last command, which on a busy machine may have missed a
    // period or two just before the stall: the degraded stretch begins there.
    let hold = 5;
    let mut start = at;
    while start > 0 && rows[start - 1].plant_mode != PlantMode::Normal {
        start -= 1;
    }
    assert!(
        at - start < hold,
        "the stretch begins with the stall, give or take a late command: {start} {at}"
    );
    let stretch = &rows[start..at + best];
    assert!(stretch[..hold].iter().all(|r| r.plant_mode == PlantMode::Holding), "held first");
    assert!(stretch[hold..].iter().all(|r| r.plant_mode == PlantMode::SafeStop), "then braked");
    // Moving at ~0.7 m/s when it stalled, the robot braked to rest instead of driving on
    // open-loop for 2 s (1.4 m).
    let (first, last) = (&stall[0], stall.last().unwrap());
    let travelled = (last.robot.x - first.robot.x).hypot(last.robot.y - first.robot.y);
    assert!(first.robot.speed() > 0.3, "moving when it stalled: {:?}", first.robot);
    assert!(
        travelled < 0.5 && last.robot.speed() < 0.01,
        "travelled {travelled} m, ends at {:?}",
        last.robot
    );
    let s = summary(&out);
    assert!(s["safe_stops"].as_u64().unwrap() >= 1);
    assert!(
        s["faults"]["stretches"].as_array().unwrap().iter().any(|d| d["safe_stop"].as_u64().unwrap() > 1000)
    );
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn the_launcher_s_death_stops_its_children_cleanly() {
    let ns = namespace("orphans");
    let out = tmp("orphans");
    let mut l = Launched::start(loop_command("bench", "realtime", &ns, &out, &["--duration", "600"]));
    wait_for_logged_rows(&out.join("trajectory.csv"), 500);
    l.launcher.0.kill().unwrap(); // SIGKILL, by pid
    l.launcher.0.wait().unwrap();
    // Each child gets SIGTERM from the kernel, stops and writes what it has.
    wait_gone(&l.pids, 20);
    let (rows, torn) =
        omnifuzz_launcher::output::read_trajectory_tolerant(&out.join("trajectory.csv")).unwrap();
    assert!(!torn && rows.len() > 500, "the plant flushed its whole log");
    assert!(out.join("timing.json").is_file() && out.join("estimator.json").is_file());
    assert_clean(&ns);
    // A launcher killed outright cannot remove its namespace's lock file; it is left
    // unlocked (a new run takes it at once) and this test's to clear.
    let lock = omnifuzz_launcher::NamespaceLock::path_of(&ns);
    assert!(omnifuzz_launcher::NamespaceLock::take(&ns).is_ok(), "the dead launcher's lock was released");
    assert!(!lock.exists(), "and the run that took it removed it");
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_hangup_stops_everything_cleanly_and_keeps_what_was_collected() {
    let ns = namespace("hup");
    let out = tmp("hup");
    let mut l = Launched::start(loop_command("bench", "realtime", &ns, &out, &["--duration", "600"]));
    wait_for_logged_rows(&out.join("trajectory.csv"), 500);
    // Closing the terminal: SIGHUP to the whole (foreground) process group.
    let group = rustix::process::Pid::from_raw(l.launcher.0.id() as i32).unwrap();
    rustix::process::kill_process_group(group, Signal::HUP).unwrap();
    let st = l.wait(30);
    assert!(st.code().is_some(), "ended by the signal instead of handling it: {st}");
    wait_gone(&l.pids, 10);
    assert_eq!(summary(&out)["outcome"], "stopped");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_second_run_in_the_same_namespace_is_refused_and_the_first_goes_on() {
    let ns = namespace("twice");
    let (a, b) = (tmp("twice-a"), tmp("twice-b"));
    let mut first = Launched::start(loop_command("case-a", "realtime", &ns, &a, &["--duration", "3"]));
    // Also with another TMPDIR: on main its lock was another file, both launchers went on,
    // and both failed on each other's services.
    let other_tmp = tmp("twice-tmpdir");
    for tmpdir in [std::env::temp_dir(), other_tmp.clone()] {
        let second = loop_command("case-a", "realtime", &ns, &b, &["--duration", "3"])
            .env("TMPDIR", &tmpdir)
            .output()
            .unwrap();
        assert!(!second.status.success());
        let err = String::from_utf8_lossy(&second.stderr);
        assert!(
            err.contains("another omnifuzz run is using namespace"),
            "TMPDIR={}: {err}",
            tmpdir.display()
        );
    }
    std::fs::remove_dir_all(&other_tmp).unwrap();
    assert!(first.wait(60).success());
    assert_eq!(summary(&a)["outcome"], "stopped");
    assert_clean(&ns);
    std::fs::remove_dir_all(&a).unwrap();
    std::fs::remove_dir_all(&b).unwrap();
}

#[test]
fn two_kills_of_one_process_within_the_restart_interval_are_both_survived() {
    let ns = namespace("kill-twice");
    let out = tmp("kill-twice");
    let o = run_loop(
        "case-a",
        "realtime",
        &ns,
        &out,
        &["--supervise", "--resume", "--kill", "plant@2,plant@2.3"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["outcome"], "reached");
    complete(&rows(&out));
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_lockstep_run_is_deterministic_whatever_stalls_its_estimator() {
    let ns = namespace("lockstep-stall");
    let out = tmp("lockstep-stall");
    let o = run_loop("case-a", "lockstep", &ns, &out, &["--stall", "estimator@0.2:2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        std::fs::read(out.join("trajectory.csv")).unwrap() == sim_trajectory("case-a", &out),
        "a 2 s stall of the estimator changed the lockstep trajectory"
    );
    assert!(events(&summary(&out)).contains(&("estimator".into(), "stalled".into())));
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_resumed_plant_neither_freezes_nor_jumps() {
    let ns = namespace("resume");
    let out = tmp("resume");
    let o =
        run_loop("case-a", "realtime", &ns, &out, &["--supervise", "--resume", "--kill", "plant@3,plant@6"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = rows(&out);
    complete(&rows);
    // A moving robot moves every period: no row repeats its predecessor's position, and
    // no step is longer than its speed allows.
    for w in rows.windows(2) {
        let d = (w[1].robot.x - w[0].robot.x).hypot(w[1].robot.y - w[0].robot.y);
        let dt = w[1].t - w[0].t;
        if w[0].robot.speed() > 0.05 {
            assert!(d > 0.0, "frozen at cycle {}: {:?}", w[1].cycle, w[1].robot);
        }
        assert!(
            d <= 2.0 * w[0].robot.speed().max(w[1].robot.speed()) * dt + 1e-9,
            "jump at cycle {}",
            w[1].cycle
        );
    }
    assert_eq!(summary(&out)["outcome"], "reached");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

/// Counts the faults from `trajectory.csv` with nothing of the launcher's code.
fn recount(rows: &[CycleRow]) -> serde_json::Value {
    let degraded = |r: &CycleRow| {
        matches!(r.plant_mode, PlantMode::Holding | PlantMode::SafeStop)
            || r.controller_mode != ControllerMode::Normal
    };
    let mut stretches = Vec::new();
    let mut closest = Vec::new();
    let mut i = 0;
    while i < rows.len() {
        if !degraded(&rows[i]) {
            i += 1;
            continue;
        }
        let start = i;
        while i < rows.len() && degraded(&rows[i]) {
            i += 1;
        }
        let part = &rows[start..i];
        let n = |f: &dyn Fn(&CycleRow) -> bool| part.iter().filter(|r| f(r)).count() as u64;
        let recovered = i < rows.len();
        if part.len() > 2 || !recovered {
            stretches.push(serde_json::json!({
                "first_cycle": rows[start].cycle,
                "cycles": part.len(),
                "holding": n(&|r| r.plant_mode == PlantMode::Holding),
                "safe_stop": n(&|r| r.plant_mode == PlantMode::SafeStop),
                "coasting": n(&|r| r.controller_mode == ControllerMode::Coasting),
                "stopping": n(&|r| r.controller_mode == ControllerMode::Stopping),
                "recovered": recovered,
            }));
            closest.push(part.iter().map(|r| r.clearance).fold(f64::INFINITY, f64::min));
        }
    }
    let count = |f: &dyn Fn(&CycleRow) -> bool| rows.iter().filter(|r| f(r)).count() as u64;
    let starts = |f: &dyn Fn(&CycleRow) -> bool| {
        rows.iter().enumerate().filter(|(i, r)| f(r) && (*i == 0 || !f(&rows[i - 1]))).count() as u64
    };
    serde_json::json!({
        "stretches": stretches,
        "closest": closest,
        "holding_cycles": count(&|r| r.plant_mode == PlantMode::Holding),
        "safe_stop_cycles": count(&|r| r.plant_mode == PlantMode::SafeStop),
        "coasting_cycles": count(&|r| r.controller_mode == ControllerMode::Coasting),
        "stopping_cycles": count(&|r| r.controller_mode == ControllerMode::Stopping),
        "safe_stops": starts(&|r| r.plant_mode == PlantMode::SafeStop),
        "deadline_misses": count(&|r| r.missed),
        "skipped_periods": count(&|r| r.skipped),
        "tick_overruns": starts(&|r| r.skipped),
    })
}

#[test]
fn the_summary_s_fault_accounting_equals_a_recount_from_the_log_across_restarts() {
    let ns = namespace("recount");
    let out = tmp("recount");
    let o = run_loop(
        "case-a",
        "realtime",
        &ns,
        &out,
        &[
            "--supervise",
            "--resume",
            "--kill",
            "plant@2.5,estimator@5",
            "--stall",
            "plant@8:0.4,controller@11:0.3",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = rows(&out);
    complete(&rows);
    let s = summary(&out);
    let want = recount(&rows);
    let mut faults = s["faults"].clone();
    // Each stretch's closest approach, to the rounding of the log's text.
    let stretches = faults["stretches"].as_array_mut().unwrap();
    assert_eq!(stretches.len(), want["closest"].as_array().unwrap().len());
    for (d, c) in stretches.iter_mut().zip(want["closest"].as_array().unwrap()) {
        let got = d.as_object_mut().unwrap().remove("min_clearance_m").unwrap().as_f64().unwrap();
        assert!((got - c.as_f64().unwrap()).abs() < 1e-9, "a stretch's min clearance {got} vs {c}");
    }
    for key in ["holding_cycles", "safe_stop_cycles", "coasting_cycles", "stopping_cycles", "stretches"] {
        assert_eq!(faults[key], want[key], "faults.{key}");
    }
    for key in [
        "holding_cycles",
        "safe_stop_cycles",
        "safe_stops",
        "deadline_misses",
        "skipped_periods",
        "tick_overruns",
    ] {
        assert_eq!(s[key], want[key], "{key}");
    }
    // One denominator across the plant's restarts: every tick of every plant is counted,
    // and the loop's samples are the ticks that were answered.
    let ticks = s["ticks"].as_u64().unwrap();
    let judged = rows.iter().filter(|r| !r.skipped).count() as u64;
    assert!(ticks + 3 >= judged && ticks <= judged + 3, "{ticks} ticks for {judged} judged cycles");
    let answered = rows.iter().filter(|r| !r.skipped && !r.missed).count() as u64;
    let samples = s["timing"]["loop"]["samples"].as_u64().unwrap();
    assert!(
        samples + 3 >= answered && samples <= answered + 3,
        "{samples} loop samples for {answered} answered cycles"
    );
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_lone_receiver_says_it_waits_for_a_plant_and_gives_up() {
    let ns = namespace("lone");
    let o = crate::common::tagged(
        Command::new(
            std::path::Path::new(env!("CARGO_BIN_EXE_omnifuzz")).with_file_name("omnifuzz-controller"),
        ),
        &ns,
    )
    .args(["--scenario", "case-a", "--namespace", &ns, "--connect-timeout", "1"])
    .output()
    .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("waiting for the plant"), "{err}");
    assert!(err.contains("no frame from a plant") && err.contains(&ns), "{err}");
    assert_clean(&ns);
}

#[test]
fn a_program_of_ones_own_that_exits_cleanly_mid_run_died() {
    // A wrapper that runs our controller for 2 s, then exits 0: on main it was taken as
    // finished — no restart, no event, the plant braking for the rest of the run, exit 0.
    let wrapper = format!("sh -c 'timeout -s TERM 2 {}; exit 0'", env!("CARGO_BIN_EXE_omnifuzz-controller"));
    let ns = namespace("clean-exit");
    let out = tmp("clean-exit");
    let o = run_loop("case-a", "realtime", &ns, &out, &["--controller-cmd", &wrapper, "--duration", "5"]);
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success(), "a controller that quit mid-run passed: {stderr}");
    assert!(stderr.contains("the controller exited before the end of the run (exit code 0)"), "{stderr}");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
    // Supervised, the same exit is a death, restarted like any other.
    let ns = namespace("clean-exit-sv");
    let out = tmp("clean-exit-sv");
    let o = run_loop(
        "case-a",
        "realtime",
        &ns,
        &out,
        &["--controller-cmd", &wrapper, "--duration", "5", "--supervise"],
    );
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{stderr}");
    let s = summary(&out);
    let ev = events(&s);
    for want in ["died", "restarted"] {
        assert!(ev.contains(&("controller".into(), want.into())), "controller {want} missing: {ev:?}");
    }
    assert!(!out.join(omnifuzz_plant::process::END_OF_RUN_FILE).exists(), "the plant's word is not a result");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_program_s_grandchildren_end_with_it_even_one_that_ignores_sigterm_or_left_its_group() {
    // The hostile tester's fork.sh: it forks a child that ignores SIGTERM, and one that
    // also leaves the process group (setsid), then execs our controller. On main the
    // launcher stopped only the pid it spawned, and both children ran on after the run.
    let dir = tmp("fork");
    let script = dir.join("fork.sh");
    std::fs::write(
        &script,
        format!(
            "#!/bin/sh\n( trap '' TERM; exec sleep 600 ) &\nsetsid sh -c \"trap '' TERM; exec sleep 600\" &\nexec {}\n",
            env!("CARGO_BIN_EXE_omnifuzz-controller")
        ),
    )
    .unwrap();
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    // Killed once mid-run and restarted: the first instance's tree must go with it, the
    // second's at the end.
    let ns = namespace("fork");
    let out = dir.join("run");
    let o = run_loop(
        "case-a",
        "realtime",
        &ns,
        &out,
        &[
            "--controller-cmd",
            &script.display().to_string(),
            "--duration",
            "4",
            "--supervise",
            "--kill",
            "controller@1.5",
        ],
    );
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{stderr}");
    let ev = events(&summary(&out));
    assert!(ev.contains(&("controller".into(), "restarted".into())), "{ev:?}");
    assert_clean(&ns);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_candidate_printing_without_end_fills_its_capped_log_not_the_disk() {
    // On main a candidate printing in a loop filled a 64 MB output directory in under a
    // second, and the error then blamed the estimator ("cannot write estimator.json").
    let ns = namespace("chatty");
    let out = tmp("chatty");
    let cmd =
        format!("sh -c 'yes omnifuzz-test-chatter & exec {}'", env!("CARGO_BIN_EXE_omnifuzz-controller"));
    let o = run_loop("case-a", "realtime", &ns, &out, &["--controller-cmd", &cmd, "--duration", "3"]);
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{stderr}");
    use omnifuzz_launcher::capped_log::{HEAD_BYTES, TAIL_BYTES};
    let log = std::fs::read(out.join("controller.log")).unwrap();
    assert!(log.len() as u64 <= HEAD_BYTES + TAIL_BYTES as u64 + 1024, "{} bytes of log", log.len());
    assert!(String::from_utf8_lossy(&log).contains("bytes of this log cut here"), "the cut is said");
    for report in ["estimator.json", "timing.json", "summary.json"] {
        assert!(std::fs::metadata(out.join(report)).unwrap().len() > 0, "{report} is whole");
    }
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

/// Starts `args` (an `omnifuzz` command) tagged as test `ns`'s, reads its stderr until a
/// line contains `started`, then SIGTERMs it: its exit status and what it said after.
fn interrupt_once(
    ns: &str,
    args: &[&str],
    started: &str,
    ready: impl FnOnce(),
) -> (std::process::ExitStatus, Vec<String>) {
    use std::io::BufRead;
    let mut child = KillOnDrop(
        omnifuzz(ns)
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let stdout = child.0.stdout.take().unwrap();
    let printed = std::thread::spawn(move || std::io::read_to_string(stdout).unwrap_or_default());
    let mut lines = std::io::BufReader::new(child.0.stderr.take().unwrap()).lines().map_while(Result::ok);
    assert!(lines.any(|l| l.contains(started)), "{args:?} never said {started:?}");
    ready();
    let pid = rustix::process::Pid::from_raw(child.0.id() as i32).unwrap();
    rustix::process::kill_process(pid, Signal::TERM).unwrap();
    let mut said: Vec<String> = lines.collect();
    let status = child.0.wait().unwrap();
    said.extend(printed.join().unwrap().lines().map(str::to_string));
    (status, said)
}

#[test]
fn an_interrupted_run_exits_as_stopped_and_its_report_says_so_first() {
    // A hostile tester's find: a run stopped by a signal exited 0, like one that finished.
    let ns = namespace("run-stop");
    let out = tmp("run-stop");
    let o = out.to_str().unwrap();
    let trajectory = out.join("trajectory.csv");
    let (status, _) = interrupt_once(
        &ns,
        &["run", "--scenario", &scenario("case-a"), "--namespace", &ns, "--no-plots", "--out", o],
        "running case-a",
        || wait_for_logged_rows(&trajectory, 200),
    );
    assert_eq!(status.code(), Some(128 + 15), "a run stopped by SIGTERM exits 128 + 15");
    let s = summary(&out);
    assert_eq!((s["interrupted"].as_bool(), s["interrupted_by"].as_i64()), (Some(true), Some(15)), "{s}");
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let banner = html.find("interrupted: this report covers only").expect("report.html says interrupted");
    assert!(banner < html.find("Report").unwrap(), "the banner leads the page");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn an_interrupted_plan_or_battery_says_so_everywhere_and_exits_as_stopped() {
    // On main, a stopped plan exited 1 like a failed one, its JUnit file listing only the
    // cases that ran (a complete-looking, smaller plan); a stopped battery wrote nothing,
    // leaving an earlier conformance.json in place.
    let ns = namespace("plan-stop");
    let dir = tmp("plan-stop");
    let plan = dir.join("plan.toml");
    let mut text = String::from("name = \"three\"\n");
    for name in ["first", "second", "third"] {
        text += &format!(
            "[[case]]\nname = \"{name}\"\nscenario = \"case-a\"\nmode = \"realtime\"\nduration_s = 20\n[case.expect]\noutcome = \"stopped\"\n"
        );
    }
    std::fs::write(&plan, text).unwrap();
    let junit = dir.join("junit.xml");
    let out = dir.join("out");
    let trajectory = out.join("first").join("trajectory.csv");
    let (status, said) = interrupt_once(
        &ns,
        &["test", plan.to_str().unwrap(), "--out", out.to_str().unwrap(), "--junit", junit.to_str().unwrap()],
        "[1/3] first",
        || wait_for_logged_rows(&trajectory, 200),
    );
    assert_eq!(status.code(), Some(128 + 15), "{said:?}");
    assert!(said.iter().any(|l| l.starts_with("INTERRUPTED")), "{said:?}");
    let account: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("test.json")).unwrap()).unwrap();
    assert_eq!(
        (account["interrupted"].as_bool(), account["interrupted_by"].as_i64()),
        (Some(true), Some(15))
    );
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert!(xml.contains("tests=\"3\"") && xml.matches("<error message=\"not run").count() == 2, "{xml}");
    assert_clean(&ns);
    // Stopped in its last (here, only) case, by SIGTERM: interrupted all the same.
    let ns = namespace("plan-stop-last");
    let one = dir.join("one.toml");
    std::fs::write(&one, "name = \"one\"\n[[case]]\nname = \"only\"\nscenario = \"case-a\"\nmode = \"realtime\"\nduration_s = 20\n").unwrap();
    let out = dir.join("out-one");
    let trajectory = out.join("only").join("trajectory.csv");
    let (status, said) = interrupt_once(
        &ns,
        &["test", one.to_str().unwrap(), "--out", out.to_str().unwrap()],
        "[1/1] only",
        || wait_for_logged_rows(&trajectory, 200),
    );
    assert_eq!(status.code(), Some(128 + 15), "{said:?}");
    let account: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("test.json")).unwrap()).unwrap();
    assert_eq!(account["interrupted"], true, "{account}");
    assert_clean(&ns);
    // A battery: an earlier conformance.json is gone, the new one says it is no verdict.
    let ns = namespace("battery-stop");
    let cout = dir.join("conformance");
    std::fs::create_dir_all(&cout).unwrap();
    std::fs::write(cout.join("conformance.json"), "{\"checks\": \"an earlier battery's\"}").unwrap();
    let (status, said) = interrupt_once(
        &ns,
        &[
            "conformance",
            "--role",
            "controller",
            "--out",
            cout.to_str().unwrap(),
            "--",
            env!("CARGO_BIN_EXE_omnifuzz-controller"),
        ],
        "[1/",
        || {},
    );
    assert_eq!(status.code(), Some(128 + 15), "{said:?}");
    let account: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cout.join("conformance.json")).unwrap()).unwrap();
    assert_eq!(account["interrupted"], true, "{account}");
    assert!(said.iter().any(|l| l.starts_with("INTERRUPTED")), "{said:?}");
    assert_clean(&ns);
    std::fs::remove_dir_all(&dir).unwrap();
}
