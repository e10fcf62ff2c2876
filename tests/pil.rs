//! Processor in the loop: the controller's node built for a Cortex-M4F (`firmware/`), run
//! by QEMU's MPS2-AN386, in the loop through its emulated UART (`--controller-pil qemu`).
//!
//! Needs Debian's bare-metal toolchain and QEMU ([`Need::Pil`]); without them each test
//! says `skipped: …`, and fails instead under `OMNIFUZZ_REQUIRE_PIL=1` (or
//! `OMNIFUZZ_REQUIRE=all`, as `.ci/run` sets both). The firmware is built once per test
//! binary, by `scripts/build-firmware` as a user builds it.
//!
//! The loops run slowly: every call crosses QEMU's UART a byte at a time (~40 µs a byte
//! on the test machine; docs in docs/pil.md), some 400 bytes a
//! cycle, so the realtime runs are slow and lockstep's at 100 Hz, one at a time and never
//! beside a battery or a split loop ([`serial::emulated_target_turn`]). The run that must
//! reach is at 5 Hz: a cycle's calls take 25–35 ms on an idle machine, but 73 ms at the
//! median with other tests using half the loop's CPU (QEMU then gets less of it), and at
//! 10 Hz that run missed 66 of 114 ticks, braked into the obstacle's path and was hit.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use omnifuzz_common::mode::Role;

use crate::common::*;

/// The firmware, built once for the whole binary, or why it could not be.
fn firmware() -> &'static Result<PathBuf, String> {
    static BUILT: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    BUILT.get_or_init(|| {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/build-firmware");
        let out = std::process::Command::new(&script)
            .output()
            .map_err(|e| format!("cannot run {}: {e}", script.display()))?;
        if !out.status.success() {
            return Err(format!("scripts/build-firmware failed: {}", String::from_utf8_lossy(&out.stderr)));
        }
        let text = String::from_utf8_lossy(&out.stdout);
        let path = PathBuf::from(text.lines().last().unwrap_or("").trim());
        if path.is_file() {
            Ok(path)
        } else {
            Err(format!("scripts/build-firmware printed no firmware: {text}"))
        }
    })
}

/// The firmware if the machine can build and run it, else `None` after the skip line.
pub fn ready(test: &str) -> Option<PathBuf> {
    if !has_for(test, &[Need::Pil]) {
        return None;
    }
    match firmware() {
        Ok(f) => Some(f.clone()),
        Err(why) => panic!("{test}: {why}"),
    }
}

/// case-a at `rate_hz`, as a scenario file of the test's own.
pub fn case_a_at(rate_hz: f64, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scenario("case-a")).unwrap();
    assert!(text.contains("rate_hz = 1000.0"), "case-a.toml's rate line moved");
    let path = dir.join(format!("case-a-{rate_hz}hz.toml"));
    std::fs::write(&path, text.replace("rate_hz = 1000.0", &format!("rate_hz = {rate_hz:.1}"))).unwrap();
    path
}

/// A run of case A at `rate_hz` in `mode` with the controller's node on the target, as
/// test `tag`'s: its namespace, its run directory, and the command that starts it.
fn pil_loop(tag: &str, rate_hz: f64, mode: &str, fw: &Path, extra: &[&str]) -> (String, PathBuf, Command) {
    let (ns, dir) = (namespace(tag), tmp(tag));
    let scenario = case_a_at(rate_hz, &dir);
    let out = dir.join("run");
    let fw = fw.display().to_string();
    let args: Vec<&str> =
        ["--controller-pil", "qemu", "--firmware", &fw].into_iter().chain(extra.iter().copied()).collect();
    let cmd = loop_command_of(&scenario, mode, &ns, &out, &args);
    (ns, out, cmd)
}

/// Runs `cmd` to its end: it must succeed and reach the target, with the node on the
/// target (its log says so). Returns the summary and the controller's log.
fn reached(mut cmd: Command, out: &Path) -> (serde_json::Value, String) {
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(out);
    assert_eq!(s["outcome"], "reached", "{s}");
    let log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(log.contains("runs on the emulated Cortex-M4F"), "the node was not on the target: {log}");
    (s, log)
}

/// The QEMU running under the controller process `controller` (its child).
fn qemu_under(controller: u32) -> Option<u32> {
    std::fs::read_dir("/proc").ok()?.filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok()).find(
        |pid| {
            let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
            let (comm, rest) = (stat.split(')').next().unwrap_or(""), stat.rsplit(')').next().unwrap_or(""));
            let ppid = rest.split_whitespace().nth(1).and_then(|p| p.parse::<u32>().ok());
            comm.ends_with("qemu-system-arm") && ppid == Some(controller)
        },
    )
}

#[test]
fn a_lockstep_run_with_the_node_on_the_emulated_cortex_m4_equals_sim_byte_for_byte() {
    let test = "pil lockstep";
    let Some(fw) = ready(test) else { return };
    let _turn = serial::emulated_target_turn();
    let (ns, out, cmd) = pil_loop("pil-lockstep", 100.0, "lockstep", &fw, &[]);
    let (_, log) = reached(cmd, &out);
    assert!(log.contains("instructions_per_step="), "the target measured no step: {log}");
    // The run's own effective scenario, simulated in one process with the host's node.
    let run = std::fs::read(out.join("trajectory.csv")).unwrap();
    let sim = sim_trajectory(&out.join("scenario.toml").display().to_string(), &out);
    assert!(run.len() > 100_000, "a whole run, not a stub: {} bytes", run.len());
    assert!(run == sim, "the emulated target's run differs from sim's (see {})", out.display());
    assert_clean(&ns);
}

#[test]
fn a_realtime_run_with_the_node_on_the_emulated_cortex_m4_reaches_the_target() {
    let test = "pil realtime";
    let Some(fw) = ready(test) else { return };
    let _turn = serial::emulated_target_turn();
    let (ns, out, cmd) = pil_loop("pil-realtime", 5.0, "realtime", &fw, &[]);
    let (s, log) = reached(cmd, &out);
    // Every frame the node on the target answered: no process died, none restarted.
    assert!(fault_events(&s).is_empty(), "{s}");
    assert!(log.contains("refused=0"), "the link refused frames: {log}");
    assert_clean(&ns);
}

#[test]
fn qemu_killed_mid_run_is_restarted_under_supervise_and_the_watchdog_bridges_the_gap() {
    let test = "pil kill";
    let Some(fw) = ready(test) else { return };
    let _turn = serial::emulated_target_turn();
    let (ns, out, cmd) = pil_loop("pil-kill", 10.0, "realtime", &fw, &["--supervise"]);
    let mut run = Launched::start(cmd);
    // 5 s into the run (50 cycles at 10 Hz), the target is killed, not the process
    // relaying to it.
    wait_for_logged_rows(&out.join("trajectory.csv"), 50);
    let controller = run.pids[2];
    let qemu =
        qemu_under(controller).unwrap_or_else(|| panic!("no QEMU under the controller (pid {controller})"));
    rustix::process::kill_process(
        rustix::process::Pid::from_raw(qemu as i32).unwrap(),
        rustix::process::Signal::KILL,
    )
    .unwrap();
    let st = run.wait(300);
    assert!(st.success(), "the supervised run failed: {st}");
    let s = summary(&out);
    assert_eq!(s["outcome"], "reached", "{s}");
    let c = |e: &str| ("controller".to_string(), e.to_string());
    assert_eq!(fault_events(&s), [c("died"), c("restarted")], "{s}");
    let log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(log.contains(&format!("QEMU (pid {qemu})")), "the relay did not say its target ended: {log}");
    assert_eq!(
        log.matches("runs on the emulated Cortex-M4F").count(),
        2,
        "a second target was not started: {log}"
    );
    // The plant's watchdog held the last command, then braked, and the loop recovered.
    let stretches = s["faults"]["stretches"].as_array().unwrap();
    assert!(!stretches.is_empty(), "{s}");
    assert!(stretches.iter().all(|d| d["recovered"] == true), "{s}");
    assert!(stretches.iter().any(|d| d["holding"].as_u64() > Some(0)), "{s}");
    assert!(!alive(qemu));
    assert_clean(&ns);
}

/// Processor in the loop in `omnifuzz conformance`: our controller's node on QEMU's
/// Cortex-M4F, the relay given as the candidate's command, at a rate QEMU's UART sustains.
#[test]
fn conformance_passes_the_controller_on_the_emulated_cortex_m4() {
    let Some(fw) = ready("pil conformance") else { return };
    let _turn = serial::emulated_target_turn();
    let controller = env!("CARGO_BIN_EXE_omnifuzz-controller");
    let command =
        [controller, "--pil", "qemu", "--firmware", &fw.display().to_string()].map(String::from).to_vec();
    let checks = crate::conformance::battery_on(Role::Controller, command, "pil", &["--rate", "10"]);
    assert_eq!(checks.len(), 10);
    assert!(checks.iter().all(|c| c.1 != "fail"), "our controller on the emulated target: {checks:#?}");
}
