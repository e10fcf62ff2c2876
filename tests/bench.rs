//! `omnifuzz bench` as a user runs it: the real binaries, a short run at two rates, and
//! everything it promises on disk — tables, bench.json, .hgrm files, plots — with no
//! shared memory left behind.

use std::path::PathBuf;
use std::process::Command;

use omnifuzz_common::ipc::leftovers;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("omnifuzz-bench-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn bench(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_omnifuzz")).arg("bench").args(args).output().unwrap()
}

const DISTRIBUTIONS: [&str; 8] = [
    "timer_floor",
    "raw_hop",
    "raw_ring",
    "loop",
    "estimator_hop",
    "controller_hop",
    "return_hop",
    "tick_lateness",
];

#[test]
fn a_short_bench_writes_tables_json_histograms_and_plots() {
    // Beside other tests: it checks what a bench writes, not how fast the machine is.
    omnifuzz::init_process();
    let out = tmp("short");
    let ns = format!("t{}-bench", std::process::id());
    let o = bench(&[
        "--rates",
        "500,1000",
        "--duration",
        "1.5",
        "--out",
        out.to_str().unwrap(),
        "--namespace",
        &ns,
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}\n{}", stdout, String::from_utf8_lossy(&o.stderr));
    for want in
        ["500 Hz", "1000 Hz", "timer floor", "raw hop", "raw ring deadline misses:", "estimator_hop/raw_hop"]
    {
        assert!(stdout.contains(want), "no '{want}' in:\n{stdout}");
    }
    assert!(stdout.contains("kernel") && stdout.contains("PREEMPT_RT"), "machine line missing:\n{stdout}");

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    let rates = json["rates"].as_array().unwrap();
    assert_eq!(rates.len(), 2);
    for (r, hz) in rates.iter().zip([500.0, 1000.0]) {
        assert_eq!(r["rate_hz"], hz);
        assert!(r["deadline_misses"].is_u64() && r["timer_floor_late_periods"].is_u64(), "{r}");
        let periods = (1.5 * hz) as u64;
        let floor =
            r["timer_floor_ticks"].as_u64().unwrap() + r["timer_floor_skipped_periods"].as_u64().unwrap();
        assert_eq!(floor, periods, "every period of the floor is woken or skipped");
        for d in DISTRIBUTIONS {
            let s = &r[d];
            for k in ["p50_ns", "p90_ns", "p99_ns", "p999_ns", "p9999_ns", "max_ns", "samples"] {
                assert!(s[k].is_u64(), "{hz} Hz {d}.{k} missing: {s}");
            }
            // Every distribution is measured: most periods carry a sample (start-up, misses
            // and a loaded CI machine lose some; speed is for the benchmark, not this test).
            assert!(s["samples"].as_u64().unwrap() as f64 > 0.5 * periods as f64, "{hz} Hz {d}: {s}");
            assert!(
                s["p50_ns"].as_u64() <= s["p99_ns"].as_u64() && s["p99_ns"].as_u64() <= s["max_ns"].as_u64()
            );
            let hgrm = std::fs::read_to_string(out.join(format!("{hz}hz/{d}.hgrm"))).unwrap();
            assert!(omnifuzz_common::latency::parse_hgrm(&hgrm).len() > 10, "{d}.hgrm");
        }
        for q in ["estimator_hop/raw_hop", "loop/raw_ring"] {
            let ratio = &r["ratios"][q]["p50"];
            assert!(ratio.as_f64().is_some_and(|x| x > 0.0), "{q}: {ratio}");
        }
        // The ring ticks like the loop: every period is a tick or a skipped one, and each
        // frame but the last is judged at the next tick: answered in time (a sample) or
        // missed, never both.
        let ring = |k: &str| r[k].as_u64().unwrap();
        assert_eq!(ring("raw_ring_ticks") + ring("raw_ring_skipped_periods"), periods, "{hz} Hz: {r}");
        assert_eq!(
            r["raw_ring"]["samples"].as_u64().unwrap() + ring("raw_ring_misses"),
            ring("raw_ring_ticks") - 1,
            "{hz} Hz: {r}"
        );
        for p in [
            "plant",
            "estimator",
            "controller",
            "rawhop_sender",
            "rawhop_receiver",
            "rawring_plant",
            "rawring_estimator",
            "rawring_controller",
            "timer_floor",
        ] {
            assert!(
                r["processes"][p]["realtime"]["mlockall"]["requested"] == true,
                "{p}: {}",
                r["processes"]
            );
        }
        assert!(r["processes"]["plant"]["usage"]["window"]["user_cpu_s"].is_f64());
        assert_eq!(r["conditions"].as_array().unwrap().len(), 4);
        assert!(out.join(format!("{hz}hz/percentiles.png")).metadata().unwrap().len() > 10_000);
    }
    assert!(json["machine"]["kernel"].as_str().is_some_and(|k| !k.is_empty()));
    assert!(json["machine"]["preempt_rt"].is_boolean());
    assert!(out.join("misses.png").is_file() && out.join("bench.txt").is_file());
    for suffix in ["rawhop-500", "rawhop-1000", "rawring-500", "rawring-1000", "loop-500", "loop-1000"] {
        let left = leftovers(&format!("{ns}-{suffix}"));
        assert!(left.is_empty(), "left behind: {left:?}");
    }
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn bad_arguments_are_refused_before_anything_runs() {
    let out = tmp("bad");
    let o = bench(&["--rates", "0", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("outside 1–100000 Hz"));
    let o = bench(&["--duration", "-1", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    // Busy-polling under SCHED_FIFO on fewer CPUs than processes would starve the others.
    let o = bench(&["--spin", "--fifo", "50", "--pin", "0", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--spin with --fifo"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!out.join("bench.json").exists(), "nothing measured, nothing written");
}

/// The namespace (and test tag) of `phase` of a bench at 1 000 Hz in namespace `ns`.
fn phase_namespace(ns: &str, phase: &str) -> String {
    // The bench's own rule, so the check looks where the phase ran.
    omnifuzz::bench::phase_namespace(ns, &phase.replace('-', ""), 1000.0)
}

/// A bench of one phase at 1 000 Hz lasting "10¹² s", started in namespace `ns` (tagged
/// with the phase's), read until the phase says it started.
fn bench_of_one_endless_phase(
    phase: &str,
    ns: &str,
    out: &std::path::Path,
) -> (crate::common::KillOnDrop, std::io::Lines<std::io::BufReader<std::process::ChildStderr>>) {
    use std::io::BufRead;
    let mut child = crate::common::KillOnDrop(
        crate::common::omnifuzz(&phase_namespace(ns, phase))
            .args(["bench", "--phases", phase, "--rates", "1000", "--duration", "1e12", "--no-plots"])
            .args(["--namespace", ns, "--out"])
            .arg(out)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut lines = std::io::BufReader::new(child.0.stderr.take().unwrap()).lines();
    let label = phase.replace('-', " ");
    assert!(
        lines.by_ref().map_while(Result::ok).any(|l| l.contains(&label)),
        "the {phase} phase never started"
    );
    (child, lines)
}

#[test]
fn an_interrupted_bench_says_so_and_exits_as_stopped() {
    // A phase of "10¹² s", stopped by SIGTERM once it runs: what it measured is kept, but
    // the report says it is not the benchmark that was asked for, and so does the exit code
    // — also for a phase that runs in processes of its own (on main the raw hop's ended
    // the bench with an error and no report).
    for phase in ["timer-floor", "raw-hop"] {
        let out = tmp(&format!("interrupted-{phase}"));
        let ns = format!("t{}-bench-int", std::process::id());
        let (mut child, lines) = bench_of_one_endless_phase(phase, &ns, &out);
        let pid = rustix::process::Pid::from_raw(child.0.id() as i32).unwrap();
        rustix::process::kill_process(pid, rustix::process::Signal::TERM).unwrap();
        let said: Vec<String> = lines.map_while(Result::ok).collect();
        let status = child.0.wait().unwrap();
        assert_eq!(status.code(), Some(128 + 15), "{phase}: {said:?}");
        assert!(said.iter().any(|l| l.contains("interrupted by signal 15")), "{phase}: {said:?}");
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
        assert_eq!(
            (report["interrupted"].as_bool(), report["interrupted_by"].as_i64()),
            (Some(true), Some(15)),
            "{phase}"
        );
        assert!(std::fs::read_to_string(out.join("bench.txt")).unwrap().contains("INTERRUPTED"));
        crate::common::assert_clean(&phase_namespace(&ns, phase));
        std::fs::remove_dir_all(&out).unwrap();
    }
}

#[test]
fn a_sigkilled_bench_leaves_no_helper_process_and_no_shared_memory() {
    // On main, a bench SIGKILLed in its raw-hop or raw-ring phase left its 2–3 helpers
    // running (and holding shared memory) until the phase's duration ended: here, 10¹² s.
    for phase in ["raw-hop", "raw-ring"] {
        let out = tmp(&format!("killed-{phase}"));
        let ns = format!("t{}-bench-kill", std::process::id());
        let (mut child, _lines) = bench_of_one_endless_phase(phase, &ns, &out);
        // The helpers have started once they log; wait (bounded) for every side's log.
        let sides = if phase == "raw-hop" { 2 } else { 3 };
        let since = std::time::Instant::now();
        while crate::common::processes_of(&phase_namespace(&ns, phase)).len() < sides + 1 {
            assert!(since.elapsed().as_secs() < 30, "the {phase} helpers never started");
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        child.0.kill().unwrap();
        child.0.wait().unwrap();
        crate::common::assert_clean(&phase_namespace(&ns, phase));
        std::fs::remove_dir_all(&out).unwrap();
    }
}
