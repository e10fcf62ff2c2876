//! The launcher's three child processes: how each is started (its own executable, the
//! hidden `child` subcommand, the effective scenario, its options — or, for a role run by
//! someone else's program, that command line with the [`ExternalEnv`] contract), signalled
//! and stopped — only ever by the pid it was given.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use omnifuzz_common::mode::Role;

use crate::capped_log::CappedLog;
use crate::child::ChildOptions;
use crate::roles::PerRole;
use crate::supervise::Exit;

/// How long a child may take to exit after SIGTERM before it is SIGKILLed.
const STOP_GRACE: Duration = Duration::from_secs(3);

/// This process's own executable, as its children are started from it.
///
/// `program` is the image this process runs (`/proc/<pid>/exe`), not the path it was
/// started from: a rebuild while a battery, plan or sweep of runs goes on replaces the
/// file at that path (cargo writes a new one), and every later child would fail to start
/// ("… (deleted)") or run another version than its launcher. The pid, not `self`, because
/// a wrapper (`ip netns exec`, a `--prefix`) execs it from another process; the launcher
/// outlives its children. `shown` is the path people know, for `argv[0]` and messages.
#[derive(Debug, Clone)]
pub struct ThisExecutable {
    /// What to exec.
    pub program: PathBuf,
    /// The path this executable was started from (" (deleted)" cut once it is replaced).
    pub shown: PathBuf,
}

impl ThisExecutable {
    /// This process's.
    pub fn get() -> anyhow::Result<ThisExecutable> {
        let shown = std::env::current_exe().context("cannot find the running executable")?;
        let shown = match shown.to_str().and_then(|s| s.strip_suffix(" (deleted)")) {
            Some(path) => PathBuf::from(path),
            None => shown,
        };
        let program = PathBuf::from(format!("/proc/{}/exe", std::process::id()));
        Ok(ThisExecutable { program: if program.exists() { program } else { shown.clone() }, shown })
    }

    /// A command that runs this executable, `argv[0]` its path.
    pub fn command(&self) -> Command {
        use std::os::unix::process::CommandExt as _;
        let mut c = Command::new(&self.program);
        c.arg0(&self.shown);
        c
    }
}

/// What every start of a child needs.
pub struct Spawner {
    exe: ThisExecutable,
    scenario: PathBuf,
    out: PathBuf,
    /// Per role, what its command line starts with (e.g. `ip netns exec <ns>`).
    prefix: PerRole<Vec<String>>,
    /// Per role, a command line of someone else's to run instead of ours.
    external: PerRole<Option<Vec<String>>>,
    /// Per role run by someone else's program, the capped logs of its starts not yet
    /// finished.
    logs: std::sync::Mutex<PerRole<Vec<CappedLog>>>,
}

/// The environment a role run by another program is started with: everything our own
/// processes get as options, as variables (docs/protocol.md, "Writing your own process").
pub struct ExternalEnv;

impl ExternalEnv {
    /// The role (`plant`, `estimator`, `controller`).
    pub const ROLE: &'static str = "OMNIFUZZ_ROLE";
    /// The service-name prefix.
    pub const NAMESPACE: &'static str = "OMNIFUZZ_NAMESPACE";
    /// The effective scenario (TOML, every override applied).
    pub const SCENARIO: &'static str = "OMNIFUZZ_SCENARIO";
    /// `realtime` or `lockstep`.
    pub const MODE: &'static str = "OMNIFUZZ_MODE";
    /// The launcher's pid: exit when it is gone.
    pub const LAUNCHER_PID: &'static str = "OMNIFUZZ_LAUNCHER_PID";
    /// `1` when this start is a restart (the role died and is started again), else `0`.
    pub const RESTART: &'static str = "OMNIFUZZ_RESTART";
    /// The run directory (its log is `<role>.log` there).
    pub const RUN_DIR: &'static str = "OMNIFUZZ_RUN_DIR";
    /// The CPUs it was confined to (`taskset -c` syntax), empty for anywhere.
    pub const CPUS: &'static str = "OMNIFUZZ_CPUS";
    /// The SCHED_FIFO priority `--fifo` asked for its cycle loop, empty for none (the
    /// program applies it itself, as ours do).
    pub const FIFO_PRIORITY: &'static str = "OMNIFUZZ_FIFO_PRIORITY";
    /// `event` (sleep on the wake-up events) or `spin` (`--spin`: busy-poll).
    pub const WAIT: &'static str = "OMNIFUZZ_WAIT";
    /// Whom to believe: `roster` (the launcher's roster on `<ns>/roster`, which `omnifuzz
    /// run` always publishes) or `first-claim` (each role's first claimant, the rule of a
    /// process started by hand).
    pub const TRUST: &'static str = "OMNIFUZZ_TRUST";
}

impl Spawner {
    /// Children of this executable, on the effective scenario at `scenario`, logging to
    /// `<out>/<role>.log`.
    pub fn new(scenario: &Path, out: &Path) -> anyhow::Result<Spawner> {
        let exe = ThisExecutable::get()?;
        Ok(Spawner {
            exe,
            scenario: scenario.to_path_buf(),
            out: out.to_path_buf(),
            prefix: PerRole::default(),
            external: PerRole::default(),
            logs: std::sync::Mutex::new(PerRole::from_fn(|_| Vec::new())),
        })
    }

    /// Runs `role` as `command` (a program and its arguments) instead of ours.
    pub fn with_external(mut self, role: Role, command: Option<Vec<String>>) -> Spawner {
        self.external[role] = command;
        self
    }

    /// Whether `role` runs someone else's program.
    pub fn is_external(&self, role: Role) -> bool {
        self.external[role].is_some()
    }

    /// Starts `role`'s command line with `prefix` (a wrapper that execs the rest).
    pub fn with_prefix(mut self, role: Role, prefix: Vec<String>) -> Spawner {
        self.prefix[role] = prefix;
        self
    }

    /// The command that starts this executable with `args`, under `prefix`.
    fn command(&self, prefix: &[String]) -> Command {
        match prefix {
            [] => self.exe.command(),
            _ => command_under(prefix, self.exe.program.as_os_str()),
        }
    }

    /// Starts a helper process (`omnifuzz <args>`, e.g. a bridge) under `prefix`, its
    /// stderr to `<out>/<name>.log`.
    pub fn spawn_helper(&self, name: &str, prefix: &[String], args: &[String]) -> anyhow::Result<Child> {
        let log = self.out.join(format!("{name}.log"));
        let log_file =
            std::fs::File::create(&log).with_context(|| format!("cannot create {}", log.display()))?;
        crate::contain::spawn(
            self.command(prefix).args(args).stdin(Stdio::null()).stdout(Stdio::null()).stderr(log_file),
        )
        .with_context(|| format!("cannot start the {name} ({})", self.exe.shown.display()))
    }

    /// The run directory.
    pub fn out(&self) -> &Path {
        &self.out
    }

    /// A child's log file.
    pub fn log(&self, role: Role) -> PathBuf {
        self.out.join(format!("{role}.log"))
    }

    /// Waits (bounded) until the log of `role`'s last start is whole: for a program of
    /// someone else's, its pipe drained and the capped log's tail written. Call it once
    /// the role's tree has ended, before reading the log.
    pub fn finish_log(&self, role: Role) {
        let logs = std::mem::take(&mut self.logs.lock().unwrap_or_else(|p| p.into_inner())[role]);
        let until = Instant::now() + Duration::from_secs(2);
        for log in logs {
            log.finish(until.saturating_duration_since(Instant::now()));
        }
    }

    /// Starts `role` with `options`; a restart (`append`) continues its log.
    pub fn spawn(&self, options: &ChildOptions, append: bool) -> anyhow::Result<Child> {
        let role = options.role.role();
        let log_file = self.open_log(role, append)?;
        if let Some(cmd) = &self.external[role] {
            return self.spawn_external(role, cmd, options, append, log_file);
        }
        crate::contain::spawn(
            self.command(&self.prefix[role])
                .args(["child", role.name(), "--scenario"])
                .arg(&self.scenario)
                .args(["--options", &options.to_arg()])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(log_file),
        )
        .with_context(|| format!("cannot start the {role} ({})", self.exe.shown.display()))
    }

    /// The role's log, continued by a restart (`append`), else new.
    fn open_log(&self, role: Role, append: bool) -> anyhow::Result<std::fs::File> {
        let log = self.log(role);
        if !append {
            std::fs::File::create(&log).with_context(|| format!("cannot create {}", log.display()))?;
        }
        // Always appending: a restart's writers and the capped log of the start before it,
        // still draining, each add to the end and never write over the other.
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .with_context(|| format!("cannot create {}", log.display()))
    }

    /// Starts someone else's program as `role`: its stdout and stderr to the role's log,
    /// what our processes get as options in [`ExternalEnv`], confined to the role's CPUs.
    fn spawn_external(
        &self,
        role: Role,
        cmd: &[String],
        options: &ChildOptions,
        append: bool,
        log_file: std::fs::File,
    ) -> anyhow::Result<Child> {
        let Some((program, args)) = cmd.split_first() else {
            anyhow::bail!("the {role}'s command line is empty");
        };
        let p = &options.process;
        let cpus = p.pin.as_deref().map(omnifuzz_common::realtime::format_cpu_list).unwrap_or_default();
        let mut command = command_under(&self.prefix[role], program.as_ref());
        command
            .args(args)
            .env(ExternalEnv::ROLE, role.name())
            .env(ExternalEnv::NAMESPACE, &p.namespace)
            .env(ExternalEnv::SCENARIO, &self.scenario)
            .env(ExternalEnv::MODE, p.mode.name())
            .env(ExternalEnv::LAUNCHER_PID, options.parent.unwrap_or(0).to_string())
            .env(
                ExternalEnv::TRUST,
                match p.trust {
                    omnifuzz_common::roster::Trust::Roster { .. } => "roster",
                    omnifuzz_common::roster::Trust::FirstClaim => "first-claim",
                },
            )
            .env(ExternalEnv::RESTART, if append { "1" } else { "0" })
            .env(ExternalEnv::RUN_DIR, &self.out)
            .env(ExternalEnv::CPUS, &cpus)
            .env(
                ExternalEnv::FIFO_PRIORITY,
                p.realtime.fifo_priority.map(|f| f.to_string()).unwrap_or_default(),
            )
            .env(
                ExternalEnv::WAIT,
                if p.wait == omnifuzz_common::ipc::WaitMode::Spin { "spin" } else { "event" },
            )
            .stdin(Stdio::null());
        // Through a pipe, capped (`capped_log`): a candidate printing in a loop must not
        // fill the disk. The command holds the pipe's writing end until it is dropped.
        let (reader, writer) = std::io::pipe().context("cannot make a pipe for the log")?;
        command.stdout(writer.try_clone().context("cannot share the log's pipe")?).stderr(writer);
        let log = self.log(role);
        // The last start's log drains on its own (a process that escaped its tree may hold
        // its pipe open): a restart never waits for it, both append.
        let capped = |child: std::io::Result<Child>, command: Command| {
            drop(command);
            let child = child?;
            let mut logs = self.logs.lock().unwrap_or_else(|p| p.into_inner());
            logs[role].push(CappedLog::start(reader, log_file, &log));
            Ok::<Child, std::io::Error>(child)
        };
        // Spawned while this (the supervising) thread is confined to the role's CPUs: the
        // child inherits the mask from its first instruction, so even threads a runtime
        // starts before `main` (a JVM's, Go's) are confined, with no unsafe pre-exec hook.
        // Not from a helper thread: PR_SET_PDEATHSIG fires when the parent *thread* exits,
        // so a child that asked for it would be sent SIGTERM as that thread ended.
        let Some(pin) = &p.pin else {
            let child = crate::contain::spawn(&mut command);
            return capped(child, command)
                .with_context(|| format!("cannot start the {role} as `{}`", cmd.join(" ")));
        };
        let ours = omnifuzz_common::realtime::allowed_cpus();
        if let Err(e) = omnifuzz_common::realtime::pin_current_thread(pin) {
            crate::note!("  warning: cannot confine the {role} to CPUs {cpus}: {e}");
        }
        let spawned = crate::contain::spawn(&mut command);
        if !ours.is_empty() {
            let _ = omnifuzz_common::realtime::pin_current_thread(&ours);
        }
        capped(spawned, command).with_context(|| format!("cannot start the {role} as `{}`", cmd.join(" ")))
    }
}

impl Drop for Spawner {
    fn drop(&mut self) {
        // On every path out of a run, error ones included: a candidate's last words are
        // written before the run directory is left to its reader.
        for role in Role::ALL {
            self.finish_log(role);
        }
    }
}

/// `program` under `prefix` (a wrapper that execs the rest, e.g. `ip netns exec <ns>`).
fn command_under(prefix: &[String], program: &std::ffi::OsStr) -> Command {
    match prefix.split_first() {
        Some((first, rest)) => {
            let mut c = Command::new(first);
            c.args(rest).arg(program);
            c
        }
        None => Command::new(program),
    }
}

/// Sends `sig` to `child`'s whole tree (its process group: a wrapper script and what it
/// forked are signalled with it, so a stall stalls the program it wraps).
pub fn signal(child: &Child, sig: rustix::process::Signal) {
    crate::contain::signal_tree(child.id(), sig);
}

/// Kills and reaps `child` (by its pid), then ends whatever of its tree is left.
fn end(mut child: Child) {
    let _ = child.kill();
    let _ = child.wait();
    crate::contain::end_tree(child.id());
}

/// The children still running, by role.
pub struct Running(pub PerRole<Option<Child>>);

impl Running {
    /// An exited child's status, reaping it.
    pub fn try_exit(&mut self, role: Role) -> anyhow::Result<Option<Exit>> {
        let Some(c) = &mut self.0[role] else { return Ok(None) };
        Ok(match c.try_wait().with_context(|| format!("cannot wait for the {role}"))? {
            Some(st) => {
                // Whatever it forked goes with it: a restart must not meet its leftovers.
                crate::contain::end_tree(c.id());
                self.0[role] = None;
                Some(Exit::of(&st))
            }
            None => None,
        })
    }

    /// Signals every running child.
    pub fn signal_all(&self, sig: rustix::process::Signal) {
        for (_, c) in self.0.iter() {
            if let Some(c) = c {
                signal(c, sig);
            }
        }
    }

    /// Waits up to `limit` for every child to exit on its own; how each that did exited.
    pub fn wait_all(&mut self, limit: Duration) -> PerRole<Option<Exit>> {
        let t = Instant::now();
        let mut exits = PerRole::from_fn(|_| None);
        for role in Role::ALL {
            while self.0[role].is_some() && t.elapsed() < limit {
                match self.try_exit(role) {
                    Ok(None) => std::thread::sleep(Duration::from_millis(10)),
                    Ok(Some(e)) => exits[role] = Some(e),
                    Err(_) => break,
                }
            }
        }
        exits
    }

    /// Stops every child: SIGTERM (and SIGCONT, for one a stall left stopped), then
    /// SIGKILL after a grace period; all reaped.
    pub fn stop_all(&mut self) {
        self.signal_all(rustix::process::Signal::TERM);
        self.signal_all(rustix::process::Signal::CONT);
        self.wait_all(STOP_GRACE);
        for role in Role::ALL {
            if let Some(c) = self.0[role].take() {
                end(c);
            }
        }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        // An error path must not leave a child behind.
        self.stop_all();
    }
}

/// Helper processes of a run (the bridges): started before the loop, stopped after it —
/// by their pids, SIGTERM then SIGKILL after the grace period — also on an error path.
#[derive(Default)]
pub struct Helpers(pub Vec<(String, Child)>);

impl Helpers {
    /// Waits up to `limit` for every helper to exit on its own; returns who did not.
    pub fn wait_all(&mut self, limit: Duration) -> Vec<String> {
        let t = Instant::now();
        let mut left = Vec::new();
        for (name, c) in &mut self.0 {
            while matches!(c.try_wait(), Ok(None)) && t.elapsed() < limit {
                std::thread::sleep(Duration::from_millis(10));
            }
            if matches!(c.try_wait(), Ok(None)) {
                left.push(name.clone());
            }
        }
        left
    }

    /// The first helper that exited, with its status, if any did.
    pub fn exited(&mut self) -> Option<(String, std::process::ExitStatus)> {
        // Taken off the list once reaped (its tree ended), so each exit is told once.
        let i = self.0.iter_mut().position(|(_, c)| matches!(c.try_wait(), Ok(Some(_))))?;
        let (name, mut c) = self.0.remove(i);
        let status = c.wait().ok()?;
        crate::contain::end_tree(c.id());
        Some((name, status))
    }

    /// Stops every helper still running.
    pub fn stop_all(&mut self) {
        for (_, c) in &self.0 {
            signal(c, rustix::process::Signal::TERM);
        }
        self.wait_all(STOP_GRACE);
        for (_, c) in self.0.drain(..) {
            end(c);
        }
    }
}

impl Drop for Helpers {
    fn drop(&mut self) {
        self.stop_all();
    }
}

/// A child whose tree is ended when it is dropped: SIGTERM to the tree if the child still
/// runs, SIGKILL after the grace period, reaped, then whatever of its tree is left.
pub struct KillOnDrop(pub Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            signal(&self.0, rustix::process::Signal::TERM);
            let t = Instant::now();
            while matches!(self.0.try_wait(), Ok(None)) && t.elapsed() < STOP_GRACE {
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
        crate::contain::end_tree(self.0.id());
    }
}
