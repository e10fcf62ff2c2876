//! The three-process loop, as a user runs it: the real binaries over iceoryx2, each test
//! in its own namespace, and no shared memory of that namespace left afterwards.

use std::path::Path;
use std::process::{Command, Stdio};

use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::ipc::{Loop, WaitMode, leftovers, wait};
use omnifuzz_common::messages::{FrameFlags, SensorFrame};
use omnifuzz_common::mode::Role;
use omnifuzz_common::record::{ControllerMode, PlantMode};

use crate::common::*;

#[test]
fn lockstep_reproduces_sim_byte_for_byte_three_loops_side_by_side() {
    // All three cases at once, each in its own namespace: equality with the in-process
    // simulation also proves the loops did not hear each other.
    let cases = ["case-a", "case-b", "case-c"];
    let handles: Vec<_> = cases
        .iter()
        .map(|&case| {
            std::thread::spawn(move || {
                let ns = namespace(&format!("ls-{case}"));
                let out = tmp(&format!("ls-{case}"));
                // Throughput does not matter here: let the OS spread three loops' worth
                // of processes over both cores.
                let o = run_loop(case, "lockstep", &ns, &out, &["--placement", "spread"]);
                (case, ns, out, o)
            })
        })
        .collect();
    for h in handles {
        let (case, ns, out, o) = h.join().unwrap();
        assert!(o.status.success(), "{case}: {}", String::from_utf8_lossy(&o.stderr));
        // The report says how it was clocked, in the words the CLI takes, and claims no
        // fault where none was injected.
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(stdout.contains("lockstep (each step waits for its command)"), "{stdout}");
        assert!(!stdout.contains("faults:") && !stdout.contains("Lockstep"), "{stdout}");
        // Lockstep ticks have no deadline, so no lateness: "n/a", not zeros.
        let lateness = stdout.lines().find(|l| l.contains("tick lateness")).unwrap_or_default();
        assert!(lateness.contains("n/a") && !lateness.contains("0.0"), "{stdout}");
        let a = std::fs::read(out.join("trajectory.csv")).unwrap();
        let b = sim_trajectory(&scenario(case), &out);
        assert!(
            a == b,
            "{case}: lockstep trajectory ({} bytes) differs from sim ({} bytes)",
            a.len(),
            b.len()
        );
        let sum = summary(&out);
        assert_eq!(sum["outcome"], "reached", "{case}");
        assert_eq!(sum["deadline_misses"], 0);
        assert_eq!(sum["dropped_log_records"], 0);
        assert_clean(&ns);
        std::fs::remove_dir_all(&out).unwrap();
    }
}

#[test]
fn realtime_case_a_reaches_the_target_at_the_requested_rate() {
    let ns = namespace("rt");
    let out = tmp("rt");
    let o = run_loop("case-a", "realtime", &ns, &out, &["--rate", "1000"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("reached") && stdout.contains("whole loop"), "{stdout}");
    assert!(stdout.contains("realtime at 1000 Hz") && !stdout.contains("faults:"), "{stdout}");
    let s = summary(&out);
    assert_eq!(s["outcome"], "reached");
    assert_eq!(s["mode"], "realtime");
    // The context a reader needs later: the command, the build, when, where, how busy.
    let c = &s["context"];
    assert!(c["command"].as_array().unwrap().iter().any(|a| a == "--rate"), "{c}");
    assert_eq!(c["version"], env!("CARGO_PKG_VERSION"));
    assert!(
        c["started_utc"].as_str().unwrap().ends_with('Z') && c["machine"]["clocksource"].is_string(),
        "{c}"
    );
    assert!(s["conditions"]["clean"].is_boolean(), "{}", s["conditions"]);
    // Coordinated omission: the corrected view holds every plain sample and those the
    // late wake-ups swallowed, so it is never smaller.
    let (plain, fixed) = (&s["timing"]["tick_lateness"], &s["tick_lateness_corrected"]);
    assert!(fixed["samples"].as_u64() >= plain["samples"].as_u64(), "{plain} {fixed}");
    assert!(fixed["p99_ns"].as_u64() >= plain["p99_ns"].as_u64(), "{plain} {fixed}");
    let l = &s["timing"]["loop"];
    assert!(l["min_ns"].as_u64() <= l["p50_ns"].as_u64() && l["mean_ns"].as_f64().unwrap() > 0.0, "{l}");
    assert_eq!(s["rate_hz"], 1000.0);
    assert_eq!(s["dropped_log_records"], 0);
    // Absolute deadlines: the ticks, with the periods skipped after late wake-ups, match
    // rate × elapsed time within 0.1%.
    let ticks = (s["ticks"].as_u64().unwrap() + s["skipped_periods"].as_u64().unwrap()) as f64;
    let elapsed = s["elapsed_s"].as_f64().unwrap();
    let want = elapsed * 1000.0 + 1.0;
    assert!((ticks - want).abs() <= 0.001 * want, "{ticks} ticks in {elapsed} s");
    for hop in ["estimator_hop", "controller_hop", "return_hop", "loop", "tick_lateness"] {
        let h = &s["timing"][hop];
        for k in ["p50_ns", "p90_ns", "p99_ns", "p999_ns", "p9999_ns", "max_ns", "samples"] {
            assert!(h[k].is_u64(), "timing.{hop}.{k} missing: {h}");
        }
        assert!(h["samples"].as_u64().unwrap() > 1000, "{hop}");
        assert!(h["p50_ns"].as_u64().unwrap() <= h["p99_ns"].as_u64().unwrap());
    }
    for f in ["latency-loop.hgrm", "latency-tick_lateness.hgrm", "trajectory.csv", "measurements.csv"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn the_estimator_believes_only_the_claimed_plant_and_counts_what_it_ignores() {
    let ns = namespace("rogue");
    let out = tmp("rogue");
    let report = out.join("estimator.json");
    let mut est = KillOnDrop(
        crate::common::tagged(
            Command::new(Path::new(env!("CARGO_BIN_EXE_omnifuzz")).with_file_name("omnifuzz-estimator")),
            &ns,
        )
        .args(["--scenario", &scenario("case-a"), "--namespace", &ns, "--report"])
        .arg(&report)
        .stderr(Stdio::null())
        .spawn()
        .unwrap(),
    );
    {
        // This test is the plant: it holds the plant's claim, so its node's publisher is
        // the one to believe. The rogue is another node's publisher on the same service.
        let lp = Loop::open(&ns, "test-plant").unwrap();
        let frames = lp.sensor.outbox().unwrap();
        let _claim = lp.claim(Role::Plant).unwrap();
        let estimates = lp.estimate.inbox().unwrap();
        let rogue_loop = Loop::open(&ns, "rogue").unwrap();
        let rogue = rogue_loop.sensor.outbox().unwrap();
        let since = monotonic_ns();
        while lp.sensor.subscribers() < 1 {
            assert!(monotonic_ns() - since < 20_000_000_000, "estimator never attached");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let good = |cycle: u64, epoch: u64| SensorFrame {
            flags: FrameFlags::MEASUREMENT_VALID,
            epoch,
            cycle,
            robot: [6.0, 10.0, 0.0, 0.0, 0.0, 0.0],
            pixel: [320.0, 200.0],
            ..Default::default()
        };
        let mut nan = good(1, 100);
        nan.robot[3] = f64::NAN;
        let mut huge = good(1, 100);
        huge.pixel[0] = 1e300;
        let wrong_version = SensorFrame { version: 99, ..good(1, 100) };
        let forged_end =
            SensorFrame { flags: FrameFlags::END_OF_RUN, epoch: 100, cycle: 1, ..Default::default() };
        let sent = [
            (&frames, good(0, 100)),
            // Well-formed forgeries: each would derail the filter if believed.
            (&rogue, forged_end),
            (&rogue, good(0, u64::MAX)),
            (&rogue, good(u64::MAX, 100)),
            (&rogue, good(1, 100)),
            // The plant's own bad frames.
            (&frames, nan),
            (&frames, huge),
            (&frames, wrong_version),
            (&frames, good(0, 100)), // repeated cycle
            (&frames, good(7, 50)),  // an older epoch
            (&frames, good(1, 100)),
        ];
        let mut answers = Vec::new();
        for (from, f) in sent {
            from.send(f).unwrap();
            // Give each frame its chance to be answered before the next, so a wrongly
            // accepted one would show up as an extra estimate.
            let deadline = monotonic_ns() + 300_000_000;
            while monotonic_ns() < deadline {
                wait(WaitMode::Event, &[&estimates], deadline).unwrap();
                while let Some(e) = estimates.receive().unwrap() {
                    answers.push((e.message.epoch, e.message.cycle));
                }
                if answers.len() >= 2 || (answers.len() == 1 && f.cycle == 0 && f.epoch == 100) {
                    break;
                }
            }
            assert!(matches!(est.0.try_wait(), Ok(None)), "the estimator obeyed a forged frame: {f:?}");
        }
        assert_eq!(answers, vec![(100, 0), (100, 1)], "only the plant's two good frames may be answered");
        let end = SensorFrame { flags: FrameFlags::END_OF_RUN, epoch: 100, cycle: 2, ..Default::default() };
        frames.send(end).unwrap();
        let status = est.0.wait().unwrap();
        assert!(status.success(), "the plant's own end of run is a clean exit: {status}");
    }
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["processed"], 2);
    assert_eq!(r["rejected"], 9);
    assert_eq!(r["foreign"], 4);
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn ports_alone_do_not_start_the_plant_only_the_claimed_roles_do() {
    // What `--rogue` holds (two sensor subscribers, every publisher) meets every port count
    // the plant waits for; it must still wait for the estimator's and controller's claims,
    // or frame 0 goes out before the real estimator subscribes.
    let ns = namespace("ports-alone");
    {
        let intruder = Loop::open(&ns, "intruder").unwrap();
        let plant = Loop::open(&ns, "plant").unwrap();
        let _ports = (
            intruder.sensor.inbox().unwrap(),
            intruder.sensor.inbox().unwrap(),
            intruder.estimate.inbox().unwrap(),
            intruder.estimate.outbox().unwrap(),
            intruder.command.outbox().unwrap(),
        );
        assert!(!plant.peers_connected(), "ports without claims started the plant");
        let estimator = Loop::open(&ns, "estimator").unwrap();
        let _e = estimator.claim(Role::Estimator).unwrap();
        assert!(!plant.peers_connected(), "the controller has not claimed yet");
        let controller = Loop::open(&ns, "controller").unwrap();
        let _c = controller.claim(Role::Controller).unwrap();
        assert!(plant.peers_connected());
    }
    assert_clean(&ns);
}

#[test]
fn a_three_leg_patrol_in_lockstep_reaches_each_waypoint_in_turn_and_equals_sim() {
    let ns = namespace("patrol");
    let out = tmp("patrol");
    let o = run_loop("patrol", "lockstep", &ns, &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        std::fs::read(out.join("trajectory.csv")).unwrap() == sim_trajectory(&scenario("patrol"), &out),
        "the patrol's lockstep trajectory differs from sim"
    );
    let sum = summary(&out);
    assert_eq!(sum["outcome"], "reached", "{sum}");
    assert_eq!(sum["collisions"], 0);
    let legs = sum["legs"].as_array().unwrap();
    let s = omnifuzz_launcher::catalog::load_scenario(&scenario("patrol"), None).unwrap();
    assert_eq!(legs.len(), 3, "{legs:?}");
    let mut start = 0.0;
    for (k, leg) in legs.iter().enumerate() {
        assert_eq!(leg["leg"], k as u64);
        let w = s.target.waypoints()[k];
        assert_eq!((leg["waypoint"][0].as_f64(), leg["waypoint"][1].as_f64()), (Some(w[0]), Some(w[1])));
        // Each leg starts where the one before was reached, and is reached after it starts.
        assert_eq!(leg["start_s"].as_f64().unwrap(), start, "{leg}");
        let reached = leg["reached_s"].as_f64().unwrap();
        assert!(reached > start, "{leg}");
        start = reached;
    }
    assert_eq!(sum["time_to_goal_s"].as_f64(), Some(start), "the last leg's end is the run's");
    // Where each leg was reached, the robot was at its waypoint and slow: the rows say so.
    let rows = omnifuzz_launcher::output::read_trajectory(&out.join("trajectory.csv")).unwrap();
    for (k, w) in s.target.waypoints().iter().enumerate().take(2) {
        let i = rows.iter().position(|r| r.leg == k as u64 + 1).unwrap();
        let at = &rows[i].robot;
        assert!(s.target.reached(*w, at), "leg {k} moved on at {at:?}, not at {w:?}");
        assert!(rows[..i].iter().all(|r| r.leg <= k as u64), "legs only go forward");
    }
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn the_guard_and_its_turn_rate_state_keep_lockstep_equal_to_sim_on_the_soak() {
    // The soak's controller carries state from estimate to estimate (the turn rate) and its
    // guard steps in when the sentry comes near: neither may make the processes differ.
    let ns = namespace("soak-lockstep");
    let out = tmp("soak-lockstep");
    let o = run_loop("soak", "lockstep", &ns, &out, &["--duration", "40"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = omnifuzz_launcher::catalog::load_scenario(&scenario("soak"), None).unwrap();
    assert!(s.controller.guard.is_some() && s.watchdog.evade);
    let (rows, sim_csv) = sim_trajectory_for(&scenario("soak"), Some(40.0), &out);
    assert!(
        std::fs::read(out.join("trajectory.csv")).unwrap() == sim_csv,
        "the soak's lockstep trajectory differs from sim"
    );
    // The sentry was met, and the guard had to act: some cycle's force is the guard's
    // full force (the force system's top, which the fuzzy law never reaches).
    let sum = summary(&out);
    assert!(sum["encounters"].as_u64().unwrap() >= 3 && sum["collisions"] == 0, "{sum}");
    assert!(rows.iter().any(|r| r.force == 20.0), "the guard never stepped in");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_rogue_publisher_forging_every_message_changes_nothing_lockstep_still_equals_sim() {
    let ns = namespace("rogue-loop");
    let out = tmp("rogue-loop");
    let o = run_loop("case-a", "lockstep", &ns, &out, &["--rogue"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        std::fs::read(out.join("trajectory.csv")).unwrap() == sim_trajectory("case-a", &out),
        "forged messages changed the lockstep trajectory"
    );
    let sum = summary(&out);
    let forged = &sum["forged"];
    let sent = forged["frames"].as_u64().unwrap()
        + forged["estimates"].as_u64().unwrap()
        + forged["commands"].as_u64().unwrap();
    assert!(sent >= 7, "the rogue sent every kind of forgery at least once: {forged}");
    // Each forged frame reaches two receivers; everything forged was rejected as foreign
    // (the last few may still have been in flight when the run ended).
    let reached_receivers = 2 * forged["frames"].as_u64().unwrap()
        + forged["estimates"].as_u64().unwrap()
        + forged["commands"].as_u64().unwrap();
    let foreign = sum["foreign_messages"].as_u64().unwrap();
    assert!(
        foreign <= reached_receivers && foreign + 8 >= reached_receivers,
        "{foreign} foreign vs {forged}"
    );
    assert_eq!(sum["deadline_misses"], 0);
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_child_that_fails_is_named_with_its_error() {
    let ns = namespace("fail");
    let out = tmp("fail");
    // A scenario whose FIS file does not exist: the controller fails at start.
    let text = std::fs::read_to_string(scenario("case-a")).unwrap()
        + &format!(
            "\n[controller]\nforce_fis = \"{}/fis/force.fis\"\nangle_fis = \"/nonexistent/angle.fis\"\n",
            env!("CARGO_MANIFEST_DIR")
        );
    let bad = out.join("bad.toml");
    std::fs::write(&bad, text).unwrap();
    let o = crate::common::tagged(Command::new(env!("CARGO_BIN_EXE_omnifuzz")), &ns)
        .args(["run", "--scenario", bad.to_str().unwrap(), "--namespace", &ns, "--no-plots", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("controller") && err.contains("/nonexistent/angle.fis"), "{err}");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn sigint_stops_the_loop_cleanly_and_keeps_what_was_collected() {
    let ns = namespace("sigint");
    let out = tmp("sigint");
    let mut launcher = KillOnDrop(
        crate::common::tagged(Command::new(env!("CARGO_BIN_EXE_omnifuzz")), &ns)
            .args(["run", "--scenario", &scenario("case-a"), "--namespace", &ns, "--no-plots", "--out"])
            .arg(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    wait_for_logged_rows(&out.join("trajectory.csv"), 200);
    let pid = rustix::process::Pid::from_raw(launcher.0.id() as i32).unwrap();
    rustix::process::kill_process(pid, rustix::process::Signal::INT).unwrap();
    let status = launcher.0.wait().unwrap();
    // Stopped, not finished: 128 + SIGINT, with what was collected kept.
    assert_eq!(status.code(), Some(128 + 2));
    let s = summary(&out);
    assert_eq!(s["outcome"], "stopped");
    assert!(s["cycles"].as_u64().unwrap() > 200);
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_killed_controller_makes_the_plant_hold_then_brake_to_rest() {
    let ns = namespace("kill-ctl");
    let out = tmp("kill-ctl");
    let o = run_loop("case-a", "realtime", &ns, &out, &["--duration", "5", "--kill", "controller@2.5"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = omnifuzz_launcher::output::read_trajectory(&out.join("trajectory.csv")).unwrap();
    // The log is complete: every cycle the plant ran, once, in order.
    assert!(rows.iter().enumerate().all(|(i, r)| r.cycle == i as u64));
    let hold = 5;
    // After the kill: `hold` periods held, then the safe stop until the end — periods the
    // plant skipped after a late wake-up of the OS count like missed ones. (A stall of the
    // VM can cause a short safe stop earlier; the one after the kill never ends.)
    let silent = |r: &omnifuzz_common::record::CycleRow| r.missed || r.skipped;
    let first_stop = rows.iter().rposition(|r| r.plant_mode != PlantMode::SafeStop).unwrap() + 1;
    assert!(first_stop < rows.len() - 1000, "the safe stop must last from the kill to the end");
    assert!(
        rows[first_stop - hold..first_stop].iter().all(|r| silent(r) && r.plant_mode == PlantMode::Holding),
        "hold before braking"
    );
    assert!(
        rows[first_stop..].iter().all(|r| silent(r) && r.plant_mode == PlantMode::SafeStop),
        "no command after the kill"
    );
    let last = rows.last().unwrap();
    assert!(last.robot.speed() < 1e-3, "the robot must come to rest: {:?}", last.robot);
    assert!(rows.iter().all(|r| r.clearance > 0.0), "no collision");
    let s = summary(&out);
    assert!(s["safe_stops"].as_u64().unwrap() >= 1);
    assert_eq!(s["kills"][0]["role"], "controller");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_killed_estimator_makes_the_controller_coast_then_stop() {
    let ns = namespace("kill-est");
    let out = tmp("kill-est");
    let o = run_loop("case-a", "realtime", &ns, &out, &["--duration", "6", "--kill", "estimator@2.5"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = omnifuzz_launcher::output::read_trajectory(&out.join("trajectory.csv")).unwrap();
    assert!(rows.iter().enumerate().all(|(i, r)| r.cycle == i as u64), "the log is complete");
    // After the kill: coasting for stop_after_s = 1 s, then stopping to the end. (Under
    // load a stalled estimator can cause a short coast earlier; that one ends in normal.)
    let answered_rows: Vec<_> = rows.iter().filter(|r| !r.missed && !r.skipped).collect();
    let answered: Vec<ControllerMode> = answered_rows.iter().map(|r| r.controller_mode).collect();
    let first_stop = answered.iter().position(|&m| m == ControllerMode::Stopping).expect("never stopped");
    let first_coast =
        answered[..first_stop].iter().rposition(|&m| m != ControllerMode::Coasting).map_or(0, |i| i + 1);
    assert!(
        first_coast > 0 && answered[first_coast - 1] == ControllerMode::Normal,
        "normal before the final coast"
    );
    assert!(answered[first_stop..].iter().all(|&m| m == ControllerMode::Stopping));
    // Measured in cycles (the estimate's age), which periods the OS made the plant skip
    // count in too.
    let coasting = answered_rows[first_stop].cycle - answered_rows[first_coast].cycle;
    assert!((950..=1050).contains(&coasting), "coasted {coasting} cycles, want ~1000 (1 s at 1 kHz)");
    let last = rows.last().unwrap();
    assert!(last.robot.speed() < 1e-2, "the robot must come to rest: {:?}", last.robot);
    assert!(rows.iter().all(|r| r.clearance > 0.0), "no collision");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn supervised_loop_survives_killing_controller_and_estimator_and_reaches_the_target() {
    let ns = namespace("supervise");
    let out = tmp("supervise");
    let o = run_loop("case-a", "realtime", &ns, &out, &["--supervise", "--kill", "controller@2,estimator@4"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["outcome"], "reached");
    let events = fault_events(&s);
    for role in ["controller", "estimator"] {
        for ev in ["killed", "died", "restarted"] {
            assert!(events.contains(&(role.to_string(), ev.to_string())), "{role} {ev} missing: {events:?}");
        }
    }
    // The controller's death made the plant hold (and brake); the estimator's made the
    // controller coast.
    let stretches = s["faults"]["stretches"].as_array().unwrap();
    assert!(
        stretches.iter().any(|d| d["holding"].as_u64().unwrap() > 0 && d["cycles"].as_u64().unwrap() > 5)
    );
    assert!(stretches.iter().any(|d| d["coasting"].as_u64().unwrap() > 0));
    // Every degraded stretch ended: the loop came back to normal after each restart. The
    // one exception is a stretch the run ends in, long after the last restart: a late
    // wake-up on a loaded machine in the final cycles, which nothing can recover from
    // before the robot arrives.
    let rows = omnifuzz_launcher::output::read_trajectory(&out.join("trajectory.csv")).unwrap();
    let last_restart_cycle = s["faults"]["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"] == "restarted")
        .map(|e| (e["t_s"].as_f64().unwrap() * 1000.0) as u64)
        .max()
        .unwrap();
    for d in s["faults"]["stretches"].as_array().unwrap() {
        assert!(d["cycles"].as_u64().unwrap() < 2000, "recovery took {d}");
        if d["recovered"] != true {
            let (first, cycles) = (d["first_cycle"].as_u64().unwrap(), d["cycles"].as_u64().unwrap());
            assert!(
                first > last_restart_cycle + 2000 && first + cycles >= rows.len() as u64,
                "not recovered: {d} (last restart at cycle {last_restart_cycle}, {} rows)",
                rows.len()
            );
        }
    }
    assert!(rows.iter().enumerate().all(|(i, r)| r.cycle == i as u64), "the log is complete");
    assert!(rows.iter().all(|r| r.clearance > 0.0), "no collision");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_second_plant_in_the_same_namespace_is_refused() {
    let ns = namespace("dup");
    let out = tmp("dup");
    let plant_bin = Path::new(env!("CARGO_BIN_EXE_omnifuzz")).with_file_name("omnifuzz-plant");
    let plant = |dir: &str| {
        crate::common::tagged(Command::new(&plant_bin), &ns)
            .args(["--scenario", &scenario("case-a"), "--namespace", &ns, "--connect-timeout", "60", "--out"])
            .arg(out.join(dir))
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let mut first = KillOnDrop(plant("first"));
    // Wait (bounded) until the first plant holds its claim.
    {
        let lp = Loop::open(&ns, "probe").unwrap();
        let since = monotonic_ns();
        while !lp.role_claimed(Role::Plant) {
            assert!(monotonic_ns() - since < 20_000_000_000, "the first plant never claimed its role");
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }
    let second = plant("second").wait_with_output().unwrap();
    assert!(!second.status.success());
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(err.contains("another plant is already running"), "{err}");
    let pid = rustix::process::Pid::from_raw(first.0.id() as i32).unwrap();
    rustix::process::kill_process(pid, rustix::process::Signal::TERM).unwrap();
    first.0.wait().unwrap();
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_sigterm_at_any_moment_of_start_up_stops_a_process_as_stopped_not_failed() {
    // iceoryx2's own retry sleeps (a port another process is creating) end on a signal:
    // a SIGTERM landing there once made a process exit 1, "failed", instead of 128 + 15.
    // The window is a few milliseconds of start-up, so the signal is swept over the
    // first 60 ms, for each role in turn, with all three starting together.
    let bin =
        |role: &str| Path::new(env!("CARGO_BIN_EXE_omnifuzz")).with_file_name(format!("omnifuzz-{role}"));
    let out = tmp("term-start");
    for (i, target) in ["estimator", "controller", "plant"].iter().cycle().take(45).enumerate() {
        let ns = namespace(&format!("term-start-{i}"));
        let mut procs: Vec<(&str, KillOnDrop)> = ["plant", "estimator", "controller"]
            .iter()
            .map(|&r| {
                let mut c = crate::common::tagged(Command::new(bin(r)), &ns);
                c.args(["--scenario", &scenario("case-a"), "--namespace", &ns]);
                if r == "plant" {
                    c.arg("--out").arg(out.join(i.to_string()));
                }
                (r, KillOnDrop(c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap()))
            })
            .collect();
        // The moment of the fault, not a wait for anything.
        std::thread::sleep(std::time::Duration::from_millis(4 * (i as u64 / 3)));
        let term = |p: &KillOnDrop| {
            let pid = rustix::process::Pid::from_raw(p.0.id() as i32).unwrap();
            let _ = rustix::process::kill_process(pid, rustix::process::Signal::TERM);
        };
        let signalled = procs.iter().position(|(r, _)| r == target).unwrap();
        term(&procs[signalled].1);
        let (_, mut p) = procs.remove(signalled);
        let status = p.0.wait().unwrap();
        let mut err = String::new();
        std::io::Read::read_to_string(p.0.stderr.as_mut().unwrap(), &mut err).unwrap();
        // Before its handler is in place (the first moments) the signal's default action
        // ends it, which is a stop too: it had opened nothing yet.
        let stopped =
            status.code() == Some(143) || std::os::unix::process::ExitStatusExt::signal(&status) == Some(15);
        assert!(stopped, "the {target} SIGTERMed {} ms into start-up: {status}, {err}", 4 * (i / 3));
        for (_, p) in &mut procs {
            term(p);
            p.0.wait().unwrap();
        }
        assert_clean(&ns);
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn after_sigkilling_every_process_a_fresh_loop_in_the_same_namespace_runs() {
    let ns = namespace("killall");
    let out = tmp("killall");
    let bin =
        |role: &str| Path::new(env!("CARGO_BIN_EXE_omnifuzz")).with_file_name(format!("omnifuzz-{role}"));
    let common = ["--scenario".to_string(), scenario("case-a"), "--namespace".to_string(), ns.clone()];
    let mut procs: Vec<KillOnDrop> = ["estimator", "controller"]
        .iter()
        .map(|r| {
            KillOnDrop(
                crate::common::tagged(Command::new(bin(r)), &ns)
                    .args(&common)
                    .stderr(Stdio::null())
                    .spawn()
                    .unwrap(),
            )
        })
        .collect();
    procs.push(KillOnDrop(
        crate::common::tagged(Command::new(bin("plant")), &ns)
            .args(&common)
            .arg("--out")
            .arg(out.join("first"))
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    ));
    wait_for_logged_rows(&out.join("first/trajectory.csv"), 100);
    for p in &mut procs {
        p.0.kill().unwrap(); // SIGKILL, by pid
        p.0.wait().unwrap();
    }
    assert!(!leftovers(&ns).is_empty(), "SIGKILL should leave the dead nodes' resources behind");
    // No manual cleanup: the new processes clean up the dead nodes themselves.
    let o = run_loop("case-a", "lockstep", &ns, &out.join("second"), &["--duration", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(summary(&out.join("second"))["cycles"], 1001);
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_killed_plant_is_restarted_with_a_new_epoch_and_the_log_stays_whole() {
    let ns = namespace("kill-plant");
    let out = tmp("kill-plant");
    let o = run_loop("case-a", "realtime", &ns, &out, &["--supervise", "--resume", "--kill", "plant@2.5"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["outcome"], "reached");
    let events: Vec<String> = s["faults"]["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| format!("{} {}", e["role"].as_str().unwrap(), e["event"].as_str().unwrap()))
        .collect();
    assert!(events.contains(&"plant restarted".to_string()), "{events:?}");
    // One timeline: every cycle once, in order, and the two logs line for line.
    let rows = omnifuzz_launcher::output::read_trajectory(&out.join("trajectory.csv")).unwrap();
    assert!(rows.iter().enumerate().all(|(i, r)| r.cycle == i as u64), "gap or duplicate in the log");
    let meas_lines = std::fs::read_to_string(out.join("measurements.csv")).unwrap().lines().count();
    assert_eq!(meas_lines, rows.len() + 1);
    assert!(rows.iter().all(|r| r.clearance > 0.0), "no collision");
    // The receivers followed the new epoch (a reset each; a stall that overflows a buffer
    // can add one).
    let est: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("estimator.json")).unwrap()).unwrap();
    assert!(est["resets"].as_u64().unwrap() >= 2, "{est}");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_process_of_another_layout_version_fails_at_connect_time_with_a_clear_error() {
    use iceoryx2::prelude::{NodeBuilder, ServiceName, ipc};
    let ns = namespace("layout");
    // A foreign "v0" sensor service: same name, another payload type.
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let name: ServiceName = format!("{ns}/sensor").as_str().try_into().unwrap();
    let foreign = node.service_builder(&name).publish_subscribe::<[u64; 3]>().open_or_create().unwrap();
    let o = crate::common::tagged(
        Command::new(Path::new(env!("CARGO_BIN_EXE_omnifuzz")).with_file_name("omnifuzz-estimator")),
        &ns,
    )
    .args(["--scenario", &scenario("case-a"), "--namespace", &ns])
    .output()
    .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("another message layout") && err.contains(&format!("{ns}/sensor")), "{err}");
    drop(foreign);
    drop(node);
    assert_clean(&ns);
}

#[test]
fn the_launcher_needs_nothing_but_its_own_executable_and_finds_builtin_scenarios_anywhere() {
    let ns = namespace("alone");
    let dir = tmp("alone");
    // The executable alone, in a directory of its own; run from another (no scenarios/,
    // no fis/, no sibling binaries, no checkout).
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let exe = bin.join("omnifuzz");
    std::fs::copy(env!("CARGO_BIN_EXE_omnifuzz"), &exe).unwrap();
    let cwd = dir.join("elsewhere");
    std::fs::create_dir_all(&cwd).unwrap();
    let o = crate::common::tagged(Command::new(&exe), &ns)
        .current_dir(&cwd)
        .args([
            "run",
            "--scenario",
            "case-a",
            "--mode",
            "lockstep",
            "--namespace",
            &ns,
            "--no-plots",
            "--out",
            "out",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = cwd.join("out");
    assert_eq!(summary(&out)["outcome"], "reached");
    assert_eq!(summary(&out)["force_fis"], "builtin:force");
    // The children got the effective scenario the launcher wrote, and nothing else.
    assert!(out.join("scenario.toml").is_file());
    assert_eq!(std::fs::read_dir(&bin).unwrap().count(), 1);
    assert_clean(&ns);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_launcher_whose_executable_is_replaced_mid_run_still_starts_and_restarts_its_children() {
    // What a rebuild beside a battery does: cargo replaces the file the launcher was
    // started from. Its children (and a restart, well after the file is gone) are started
    // from the image it runs, and are the same version as the launcher.
    let ns = namespace("replaced-exe");
    let out = tmp("replaced-exe");
    let copy = out.join("omnifuzz");
    std::fs::copy(env!("CARGO_BIN_EXE_omnifuzz"), &copy).unwrap();
    let mut c = tagged(Command::new(&copy), &ns);
    c.args(["run", "--scenario"])
        .arg(scenario("case-a"))
        .args(["--mode", "realtime", "--rate", "100", "--duration", "4", "--namespace", &ns, "--no-plots"])
        .args(["--supervise", "--kill", "controller@1.5", "--out"])
        .arg(out.join("run"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    // `spawn` returns once the program is exec'd: the file can go at once, and is gone
    // long before the controller's restart at 1.5 s.
    let child = c.spawn().unwrap();
    std::fs::remove_file(&copy).unwrap();
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(!stderr.contains("deleted"), "{stderr}");
    let events = fault_events(&summary(&out.join("run")));
    assert!(events.contains(&("controller".to_string(), "restarted".to_string())), "{events:?}\n{stderr}");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}
