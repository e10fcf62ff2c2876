//! The supervision rule: what the launcher does when one of its processes exits. It is
//! driven by events (an exit, its status, the time, whether the launcher killed it) and
//! answers with a verdict, so a unit test can walk it through any sequence of deaths.
//!
//! * The plant's clean exit ends the run (it saw the scenario's end and told the others).
//! * Without `--supervise`: a process that dies ends the run with an error naming it —
//!   unless the launcher killed it on purpose (`--kill`), which is the experiment.
//! * With `--supervise`: a process that dies is restarted, at most
//!   [`MAX_RESTARTS`] times per [`RESTART_WINDOW_S`] and never twice within
//!   [`MIN_RESTART_INTERVAL_S`]; one that dies faster is given up on.
//! * A receiver's clean exit is "it saw the end of the run".
//!
//! ```
//! use omnifuzz::launcher::{Exit, Supervisor, Verdict};
//! use omnifuzz_common::mode::Role;
//! let mut s = Supervisor::new(true);
//! assert_eq!(s.on_exit(Role::Controller, &Exit::Signal(9), 2.0, true), Verdict::Restart);
//! assert_eq!(s.on_exit(Role::Plant, &Exit::Code(0), 9.0, false), Verdict::RunOver);
//! ```

use omnifuzz_common::mode::Role;

use super::PerRole;

/// At most this many restarts of one process within [`RESTART_WINDOW_S`].
pub const MAX_RESTARTS: usize = 20;
/// The window of [`MAX_RESTARTS`], s.
pub const RESTART_WINDOW_S: f64 = 60.0;
/// Never two restarts of one process closer than this, s.
pub const MIN_RESTART_INTERVAL_S: f64 = 0.5;

/// How a process exited.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// With this exit code.
    Code(i32),
    /// Killed by this signal.
    Signal(i32),
}

impl Exit {
    /// From the OS's status.
    pub fn of(status: &std::process::ExitStatus) -> Exit {
        use std::os::unix::process::ExitStatusExt;
        match (status.code(), status.signal()) {
            (Some(c), _) => Exit::Code(c),
            (_, Some(s)) => Exit::Signal(s),
            _ => Exit::Code(-1),
        }
    }

    /// Exit code 0.
    pub fn success(&self) -> bool {
        *self == Exit::Code(0)
    }
}

impl std::fmt::Display for Exit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Exit::Code(c) => write!(f, "exit code {c}"),
            Exit::Signal(s) => write!(f, "signal {s}"),
        }
    }
}

/// What to do about an exit.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// The run is over: stop the others and collect.
    RunOver,
    /// Start the process again.
    Restart,
    /// Nothing: the process is done (a receiver that saw the end, or a process the launcher
    /// killed on purpose in an unsupervised run).
    Ignore,
    /// End the run with this error.
    Fail(String),
}

/// The restart rate limit of one process.
#[derive(Debug, Clone, Default)]
struct RestartLimiter {
    history: Vec<f64>,
}

impl RestartLimiter {
    /// Records a restart at `t` if the limit allows it.
    fn allow(&mut self, t: f64) -> bool {
        self.history.retain(|&r| t - r < RESTART_WINDOW_S);
        if self.history.len() >= MAX_RESTARTS
            || self.history.last().is_some_and(|&r| t - r < MIN_RESTART_INTERVAL_S)
        {
            return false;
        }
        self.history.push(t);
        true
    }
}

/// The supervision rule, with each process's restart history.
#[derive(Debug, Clone)]
pub struct Supervisor {
    supervise: bool,
    limits: PerRole<RestartLimiter>,
}

impl Supervisor {
    /// A supervisor that restarts dead processes if `supervise`.
    pub fn new(supervise: bool) -> Supervisor {
        Supervisor { supervise, limits: PerRole::default() }
    }

    /// `role` exited with `exit` at `t_s`; `killed` if the launcher had SIGKILLed it.
    pub fn on_exit(&mut self, role: Role, exit: &Exit, t_s: f64, killed: bool) -> Verdict {
        if exit.success() {
            return if role == Role::Plant { Verdict::RunOver } else { Verdict::Ignore };
        }
        if !self.supervise {
            return match (role, killed) {
                (Role::Plant, _) => Verdict::RunOver,
                (_, true) => Verdict::Ignore,
                (_, false) => Verdict::Fail(format!("the {role} exited early ({exit})")),
            };
        }
        if self.limits[role].allow(t_s) {
            Verdict::Restart
        } else {
            Verdict::Fail(format!(
                "the {role} keeps dying (restart limit: {MAX_RESTARTS} per {RESTART_WINDOW_S} s, \
                 {MIN_RESTART_INTERVAL_S} s apart): giving up"
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KILL: Exit = Exit::Signal(9);

    #[test]
    fn a_supervised_process_is_restarted_within_the_rate_limit() {
        let mut s = Supervisor::new(true);
        for i in 0..MAX_RESTARTS {
            assert_eq!(s.on_exit(Role::Estimator, &KILL, i as f64, true), Verdict::Restart, "restart {i}");
        }
        assert!(matches!(s.on_exit(Role::Estimator, &KILL, 20.0, true), Verdict::Fail(_)));
        // Another process has its own budget; the window slides.
        assert_eq!(s.on_exit(Role::Controller, &KILL, 20.0, true), Verdict::Restart);
        assert_eq!(s.on_exit(Role::Estimator, &KILL, 70.5, true), Verdict::Restart);
    }

    #[test]
    fn unsupervised_deaths_end_the_run_unless_they_were_the_experiment() {
        let mut s = Supervisor::new(false);
        assert_eq!(s.on_exit(Role::Controller, &KILL, 1.0, true), Verdict::Ignore);
        assert!(
            matches!(s.on_exit(Role::Controller, &Exit::Code(1), 1.0, false), Verdict::Fail(m) if m.contains("controller"))
        );
        assert_eq!(s.on_exit(Role::Plant, &Exit::Code(1), 1.0, false), Verdict::RunOver);
    }
}
