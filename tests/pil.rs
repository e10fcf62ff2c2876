//! Processor in the loop: the controller's node built for a Cortex-M4F (`firmware/`), run
//! by QEMU's MPS2-AN386, in the loop through its emulated UART (`--controller-pil qemu`).
//!
//! Needs Debian's bare-metal toolchain and QEMU ([`Need::Pil`]); without them each test
//! says `skipped: …`, and fails instead under `OMNIFUZZ_REQUIRE_PIL=1` (or
//! `OMNIFUZZ_REQUIRE=all`, as `.ci/run` sets both). The firmware is built once per test
//! binary, by `scripts/build-firmware` as a user builds it.
//!
//! The loops run slowly: every call crosses QEMU's UART a byte at a time (~40 µs a byte
//! on the test machine; docs in the README, "Processor in the loop"), some 400 bytes a
//! cycle, so the realtime runs are at 10 Hz and lockstep's at 100 Hz, one at a time
//! ([`EMULATED_TARGETS`]).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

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

fn pil_args(firmware: &Path) -> Vec<String> {
    vec!["--controller-pil".into(), "qemu".into(), "--firmware".into(), firmware.display().to_string()]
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
    let _turn = EMULATED_TARGETS.one_at_a_time();
    let ns = namespace("pil-lockstep");
    let dir = tmp("pil-lockstep");
    let scenario = case_a_at(100.0, &dir);
    let out = dir.join("run");
    let args = pil_args(&fw);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = loop_command_of(&scenario, "lockstep", &ns, &out, &args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["outcome"], "reached", "{s}");
    let log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(log.contains("runs on the emulated Cortex-M4F"), "the node was not on the target: {log}");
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
    let _turn = EMULATED_TARGETS.one_at_a_time();
    let ns = namespace("pil-realtime");
    let dir = tmp("pil-realtime");
    let scenario = case_a_at(10.0, &dir);
    let out = dir.join("run");
    let args = pil_args(&fw);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = loop_command_of(&scenario, "realtime", &ns, &out, &args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["outcome"], "reached", "{s}");
    // Every frame the node on the target answered: no process died, none restarted.
    assert_eq!(s["faults"]["events"].as_array().map(Vec::len), Some(0), "{s}");
    let log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(log.contains("runs on the emulated Cortex-M4F") && log.contains("refused=0"), "{log}");
    assert_clean(&ns);
}

#[test]
fn qemu_killed_mid_run_is_restarted_under_supervise_and_the_watchdog_bridges_the_gap() {
    let test = "pil kill";
    let Some(fw) = ready(test) else { return };
    let _turn = EMULATED_TARGETS.one_at_a_time();
    let ns = namespace("pil-kill");
    let dir = tmp("pil-kill");
    let scenario = case_a_at(10.0, &dir);
    let out = dir.join("run");
    let mut args = pil_args(&fw);
    args.push("--supervise".into());
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut run = Launched::start(loop_command_of(&scenario, "realtime", &ns, &out, &args));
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
    let events: Vec<(String, String)> = s["faults"]["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| (e["role"].as_str().unwrap().to_string(), e["event"].as_str().unwrap().to_string()))
        .collect();
    let c = |e: &str| ("controller".to_string(), e.to_string());
    assert_eq!(events, [c("died"), c("restarted")], "{s}");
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

// `omnifuzz conformance` of the PIL controller is one of conformance's batteries
// (`conformance::the_batteries_…`): batteries take turns.
