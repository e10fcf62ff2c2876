//! What the process-level tests share: a directory and a namespace of their own per test,
//! the real `omnifuzz` binary, bounded waits, and the check that a namespace is left clean.
#![allow(dead_code)]

pub mod need;
pub mod serial;
pub mod slurm;

pub use need::{Need, has_for};
pub use serial::BATTERIES;

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::ipc::leftovers;

/// A fresh directory for one test.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("omnifuzz-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Stops a child this test started (by its pid) if the test fails before it exits.
pub struct KillOnDrop(pub std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// Waits (bounded, 30 s) until a plant has logged more than `rows` cycles: its loop runs.
/// The file is the only sign of progress a running plant gives, so it is polled.
pub fn wait_for_logged_rows(trajectory: &Path, rows: usize) {
    let since = monotonic_ns();
    loop {
        let lines = std::fs::read_to_string(trajectory).map(|t| t.lines().count()).unwrap_or(0);
        if lines > rows {
            return;
        }
        assert!(
            monotonic_ns() - since < 30_000_000_000,
            "{} never reached {rows} rows",
            trajectory.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// A namespace no other test uses.
pub fn namespace(test: &str) -> String {
    format!("t{}-{test}", std::process::id())
}

/// A scenario of the repository, by path (the launcher also knows them by name).
pub fn scenario(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml")).display().to_string()
}

/// The variable every process a test starts carries (its value: the test's namespace),
/// inherited by whatever those processes start in turn, so what a test leaves running is
/// found by [`assert_clean`] — a grandchild that double-forked away included.
pub const TEST_TAG: &str = "OMNIFUZZ_TEST_TAG";

/// The `omnifuzz` binary as a command, tagged as test `ns`'s ([`TEST_TAG`]).
pub fn omnifuzz(ns: &str) -> Command {
    tagged(Command::new(env!("CARGO_BIN_EXE_omnifuzz")), ns)
}

/// `cmd`, tagged as test `ns`'s ([`TEST_TAG`]).
pub fn tagged(mut cmd: Command, ns: &str) -> Command {
    cmd.env(TEST_TAG, ns);
    cmd
}

/// The processes still running that test `ns` started (those carrying its tag), with
/// their command lines.
pub fn processes_of(ns: &str) -> Vec<(u32, String)> {
    let want = format!("{TEST_TAG}={ns}");
    let Ok(dir) = std::fs::read_dir("/proc") else { return Vec::new() };
    dir.filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|&pid| alive(pid))
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/environ"))
                .is_ok_and(|env| env.split(|&b| b == 0).any(|kv| kv == want.as_bytes()))
        })
        .map(|pid| {
            let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            (pid, String::from_utf8_lossy(&cmd).replace('\0', " ").trim().to_string())
        })
        .collect()
}

/// Nothing of test `ns` is left: no process it started (by [`TEST_TAG`]; one that is
/// exiting gets a bounded moment) and nothing of namespace `ns` in shared memory.
pub fn assert_clean(ns: &str) {
    let since = monotonic_ns();
    loop {
        let running = processes_of(ns);
        if running.is_empty() {
            break;
        }
        assert!(monotonic_ns() - since < 10_000_000_000, "left running by test {ns}: {running:?}");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let left = leftovers(ns);
    assert!(left.is_empty(), "left behind in namespace {ns}: {left:?}");
}

/// `omnifuzz run` of a case, waited for.
pub fn run_loop(case: &str, mode: &str, ns: &str, out: &Path, extra: &[&str]) -> std::process::Output {
    loop_command(case, mode, ns, out, extra).output().unwrap()
}

/// The command line of `omnifuzz run` of a case.
pub fn loop_command(case: &str, mode: &str, ns: &str, out: &Path, extra: &[&str]) -> Command {
    loop_command_of(Path::new(&scenario(case)), mode, ns, out, extra)
}

/// The same for a scenario file of the test's own.
pub fn loop_command_of(scenario: &Path, mode: &str, ns: &str, out: &Path, extra: &[&str]) -> Command {
    let mut c = omnifuzz(ns);
    c.args(["run", "--scenario"])
        .arg(scenario)
        .args(["--mode", mode, "--namespace", ns, "--no-plots", "--out"])
        .arg(out)
        .args(extra);
    c
}

/// The trajectory.csv `omnifuzz sim` writes for `scenario` (a name or a path), byte for
/// byte, to set beside a lockstep run's own (written as `<out>/sim-trajectory.csv`).
pub fn sim_trajectory(scenario: &str, out: &Path) -> Vec<u8> {
    sim_trajectory_for(scenario, None, out).1
}

/// The same for `duration_s` of simulated time (the scenario's own end if `None`), with
/// the rows.
pub fn sim_trajectory_for(
    scenario: &str,
    duration_s: Option<f64>,
    out: &Path,
) -> (Vec<omnifuzz_common::record::CycleRow>, Vec<u8>) {
    let s = omnifuzz_launcher::catalog::load_scenario(scenario, None).unwrap();
    let mut rows = Vec::new();
    let o = omnifuzz::sim::SimOptions { duration_s, ..Default::default() };
    omnifuzz::sim::run_into(&s, o, &mut rows, |_| std::ops::ControlFlow::Continue(())).unwrap();
    let sim_csv = out.join("sim-trajectory.csv");
    omnifuzz_launcher::output::write_trajectory(&rows, &sim_csv).unwrap();
    let csv = std::fs::read(&sim_csv).unwrap();
    (rows, csv)
}

/// The fault events of a run's summary, as `(role, event)`: `("controller", "died")`, …
pub fn fault_events(summary: &serde_json::Value) -> Vec<(String, String)> {
    summary["faults"]["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| (e["role"].as_str().unwrap().to_string(), e["event"].as_str().unwrap().to_string()))
        .collect()
}

/// `summary.json` of a run.
pub fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// A launcher running in the background, in a process group of its own, with the pids of
/// its three children (read from its "running … plant pid P, estimator E, controller C"
/// line) and the rest of its stderr.
pub struct Launched {
    /// The launcher.
    pub launcher: KillOnDrop,
    /// Plant, estimator, controller.
    pub pids: [u32; 3],
    /// The stderr lines after the "running" one, as they come.
    pub stderr: std::sync::mpsc::Receiver<String>,
}

impl Launched {
    /// Starts `cmd` and waits (bounded) for its "running" line.
    pub fn start(mut cmd: Command) -> Launched {
        use std::os::unix::process::CommandExt;
        let mut child = cmd.stdout(Stdio::null()).stderr(Stdio::piped()).process_group(0).spawn().unwrap();
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(stderr).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let since = monotonic_ns();
        let line = loop {
            let l =
                rx.recv_timeout(std::time::Duration::from_secs(30)).expect("the launcher never said it runs");
            if l.starts_with("running ") {
                break l;
            }
            assert!(monotonic_ns() - since < 30_000_000_000, "no running line");
        };
        let pid = |key: &str| -> u32 {
            let rest = &line[line.find(key).unwrap_or_else(|| panic!("{key} in {line}")) + key.len()..];
            rest.trim_start().split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap()
        };
        Launched {
            launcher: KillOnDrop(child),
            pids: [pid("plant pid"), pid("estimator"), pid("controller")],
            stderr: rx,
        }
    }

    /// Sends `sig` to one of the children, by pid.
    pub fn signal(&self, which: usize, sig: rustix::process::Signal) {
        let pid = rustix::process::Pid::from_raw(self.pids[which] as i32).unwrap();
        rustix::process::kill_process(pid, sig).unwrap();
    }

    /// Waits (bounded, `secs`) for the launcher to exit.
    pub fn wait(&mut self, secs: u64) -> std::process::ExitStatus {
        let since = monotonic_ns();
        loop {
            if let Some(st) = self.launcher.0.try_wait().unwrap() {
                return st;
            }
            assert!(
                monotonic_ns() - since < secs * 1_000_000_000,
                "the launcher did not finish within {secs} s"
            );
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }
}

/// Whether a process exists (a zombie counts as gone).
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => !s.rsplit(')').next().unwrap_or("").trim_start().starts_with('Z'),
        Err(_) => false,
    }
}

/// Waits (bounded, `secs`) until none of `pids` is alive.
pub fn wait_gone(pids: &[u32], secs: u64) {
    let since = monotonic_ns();
    while pids.iter().any(|&p| alive(p)) {
        assert!(
            monotonic_ns() - since < secs * 1_000_000_000,
            "processes {pids:?} still running after {secs} s"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// Starts `omnifuzz view` on `ns` at any free loopback port; returns it and its ws:// URL.
pub fn start_view(ns: &str) -> (KillOnDrop, String) {
    let mut view = KillOnDrop(
        omnifuzz(ns)
            .args(["view", "--namespace", ns, "--listen", "127.0.0.1:0"])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut err = std::io::BufReader::new(view.0.stderr.take().unwrap());
    let addr = loop {
        let mut l = String::new();
        assert!(err.read_line(&mut l).unwrap() > 0, "view ended before serving");
        if let Some(i) = l.find("ws://") {
            break l[i..].split_whitespace().next().unwrap().to_string();
        }
    };
    // Its later lines go on being read, so a full pipe never blocks it.
    std::thread::spawn(move || for _ in err.lines() {});
    (view, addr)
}

/// Stops a view (by its pid, SIGTERM) and checks it stopped cleanly.
pub fn stop_view(view: &mut KillOnDrop) {
    rustix::process::kill_process(
        rustix::process::Pid::from_raw(view.0.id() as i32).unwrap(),
        rustix::process::Signal::TERM,
    )
    .unwrap();
    assert!(view.0.wait().unwrap().success(), "view stops cleanly on SIGTERM");
}
