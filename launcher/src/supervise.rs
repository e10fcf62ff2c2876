//! The supervision rule: what the launcher does when one of its processes exits. It is
//! driven by events (an exit, its status, the time, whether the launcher killed it, whether
//! the plant made progress) and answers with a verdict, so a unit test can walk it through
//! any sequence of deaths.
//!
//! A process's exit code says how it ended ([`Exit`]): 0 only when the run ended — the
//! plant reached the scenario's end, or a receiver saw the plant's end of run; `128 +
//! signal` when a signal stopped it first; anything else is an error.
//!
//! * The plant's exit 0 ends the run. A receiver's exit 0 means it saw the end of the run:
//!   it is done, and is started again only if the plant turns out not to be done.
//! * Without `--supervise`: any other exit ends the run with an error naming the process —
//!   unless the launcher killed it on purpose (`--kill`), which is the experiment.
//! * With `--supervise`: any other exit — an error, a crash, a signal from anyone — is a
//!   death, and the process is restarted: at most [`MAX_RESTARTS`] times per
//!   [`RESTART_WINDOW_S`], and never sooner than [`MIN_RESTART_INTERVAL_S`] after its last
//!   restart (a second death that soon is restarted a little later, not given up on). A
//!   restarted plant brings back the receivers that had finished with its predecessor. A
//!   plant that dies [`MAX_IDLE_PLANT_RESTARTS`] times in a row without running a cycle is
//!   given up on.
//!
//! ```
//! use omnifuzz_launcher::{Exit, Supervisor, Verdict};
//! use omnifuzz_common::mode::Role;
//! let mut s = Supervisor::new(true);
//! assert_eq!(s.on_exit(Role::Controller, &Exit::Signal(9), 2.0, true, true, true), Verdict::Restart { at_s: 2.0 });
//! assert_eq!(s.on_exit(Role::Controller, &Exit::Code(143), 2.1, false, true, true), Verdict::Restart { at_s: 2.5 });
//! assert_eq!(s.on_exit(Role::Estimator, &Exit::Code(0), 9.0, false, true, true), Verdict::Finished);
//! assert_eq!(s.on_exit(Role::Plant, &Exit::Code(0), 9.0, false, true, true), Verdict::RunOver);
//! ```

use omnifuzz_common::mode::Role;

use crate::roles::PerRole;

/// At most this many restarts of one process within [`RESTART_WINDOW_S`].
pub const MAX_RESTARTS: usize = 20;
/// The window of [`MAX_RESTARTS`], s.
pub const RESTART_WINDOW_S: f64 = 60.0;
/// Never two restarts of one process closer than this, s.
pub const MIN_RESTART_INTERVAL_S: f64 = 0.5;
/// A plant that dies this many times in a row without running a cycle is given up on.
pub const MAX_IDLE_PLANT_RESTARTS: u32 = 3;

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

    /// Exit code 0: the process finished its run.
    pub fn success(&self) -> bool {
        *self == Exit::Code(0)
    }
}

impl std::fmt::Display for Exit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Exit::Code(c) if *c > 128 => write!(f, "stopped by signal {}", c - 128),
            Exit::Code(c) => write!(f, "exit code {c}"),
            Exit::Signal(s) => write!(f, "killed by signal {s}"),
        }
    }
}

/// What to do about an exit.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// The run is over: stop the others and collect.
    RunOver,
    /// Start the process again at `at_s` (now, or once the minimum interval has passed).
    Restart {
        /// When, s since the processes started.
        at_s: f64,
    },
    /// A receiver that saw the end of the run: done, unless the plant restarts.
    Finished,
    /// Nothing: a process the launcher killed on purpose in an unsupervised run.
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
    /// When a restart asked for at `t` may happen, if the limit allows one at all; records it.
    fn schedule(&mut self, t: f64) -> Option<f64> {
        self.history.retain(|&r| t - r < RESTART_WINDOW_S);
        if self.history.len() >= MAX_RESTARTS {
            return None;
        }
        let at = self.history.last().map_or(t, |&r| t.max(r + MIN_RESTART_INTERVAL_S));
        self.history.push(at);
        Some(at)
    }
}

/// The supervision rule, with each process's restart history.
#[derive(Debug, Clone)]
pub struct Supervisor {
    supervise: bool,
    limits: PerRole<RestartLimiter>,
    idle_plant_restarts: u32,
}

impl Supervisor {
    /// A supervisor that restarts dead processes if `supervise`.
    pub fn new(supervise: bool) -> Supervisor {
        Supervisor { supervise, limits: PerRole::default(), idle_plant_restarts: 0 }
    }

    /// `role` exited with `exit` at `t_s`; `killed` if the launcher had SIGKILLed it;
    /// `progressed` if (for the plant) it logged a cycle since it was started; `ended` if
    /// the plant had told the end of the run by then. A receiver's clean exit is its
    /// finish only after that end: before it — a program of someone else's that simply
    /// stops, a wrapper that exits 0 — it is a death like any other, by the same rule.
    pub fn on_exit(
        &mut self,
        role: Role,
        exit: &Exit,
        t_s: f64,
        killed: bool,
        progressed: bool,
        ended: bool,
    ) -> Verdict {
        match (exit.success(), role) {
            (true, Role::Plant) => return Verdict::RunOver,
            (true, _) if ended => return Verdict::Finished,
            (true, _) if !self.supervise => {
                return Verdict::Fail(format!("the {role} exited before the end of the run ({exit})"));
            }
            _ => {}
        }
        if !self.supervise {
            return match (role, killed) {
                (Role::Plant, _) => Verdict::RunOver,
                (_, true) => Verdict::Ignore,
                (_, false) => Verdict::Fail(format!("the {role} exited early ({exit})")),
            };
        }
        if role == Role::Plant {
            self.idle_plant_restarts = if progressed { 0 } else { self.idle_plant_restarts + 1 };
            if self.idle_plant_restarts >= MAX_IDLE_PLANT_RESTARTS {
                return Verdict::Fail(format!(
                    "the plant died {MAX_IDLE_PLANT_RESTARTS} times in a row without running a cycle ({exit}): giving up"
                ));
            }
        }
        match self.limits[role].schedule(t_s) {
            Some(at_s) => Verdict::Restart { at_s },
            None => Verdict::Fail(format!(
                "the {role} keeps dying ({exit}; restart limit: {MAX_RESTARTS} per {RESTART_WINDOW_S} s): giving up"
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KILL: Exit = Exit::Signal(9);

    #[test]
    fn a_clean_exit_before_the_end_of_the_run_is_a_death() {
        let ok = Exit::Code(0);
        // After the plant told the end: finished, supervised or not.
        assert_eq!(
            Supervisor::new(true).on_exit(Role::Controller, &ok, 3.0, false, true, true),
            Verdict::Finished
        );
        assert_eq!(
            Supervisor::new(false).on_exit(Role::Controller, &ok, 3.0, false, true, true),
            Verdict::Finished
        );
        // Before it: restarted under supervision, a failure of the run without.
        assert_eq!(
            Supervisor::new(true).on_exit(Role::Controller, &ok, 3.0, false, true, false),
            Verdict::Restart { at_s: 3.0 }
        );
        assert!(matches!(
            Supervisor::new(false).on_exit(Role::Estimator, &ok, 3.0, false, true, false),
            Verdict::Fail(m) if m.contains("exited before the end of the run")
        ));
        // The plant's own clean exit is the end, whatever was told.
        assert_eq!(
            Supervisor::new(true).on_exit(Role::Plant, &ok, 3.0, false, true, false),
            Verdict::RunOver
        );
    }

    #[test]
    fn a_supervised_process_is_restarted_within_the_rate_limit() {
        let mut s = Supervisor::new(true);
        for i in 0..MAX_RESTARTS {
            let t = i as f64;
            assert_eq!(
                s.on_exit(Role::Estimator, &KILL, t, true, true, true),
                Verdict::Restart { at_s: t },
                "restart {i}"
            );
        }
        assert!(
            matches!(s.on_exit(Role::Estimator, &KILL, 20.0, true, true, true), Verdict::Fail(m) if m.contains("restart limit"))
        );
        // Another process has its own budget; the window slides.
        assert_eq!(
            s.on_exit(Role::Controller, &KILL, 20.0, true, true, true),
            Verdict::Restart { at_s: 20.0 }
        );
        assert_eq!(
            s.on_exit(Role::Estimator, &KILL, 70.5, true, true, true),
            Verdict::Restart { at_s: 70.5 }
        );
    }

    #[test]
    fn two_deaths_within_the_interval_delay_the_second_restart_instead_of_giving_up() {
        let mut s = Supervisor::new(true);
        assert_eq!(s.on_exit(Role::Plant, &KILL, 2.0, true, true, true), Verdict::Restart { at_s: 2.0 });
        assert_eq!(s.on_exit(Role::Plant, &KILL, 2.3, true, true, true), Verdict::Restart { at_s: 2.5 });
    }

    #[test]
    fn any_exit_but_zero_is_a_death_even_a_clean_one_by_signal() {
        let mut s = Supervisor::new(true);
        // SIGTERM from someone else: the process stops cleanly (143) — still a death.
        assert!(matches!(
            s.on_exit(Role::Controller, &Exit::Code(143), 2.0, false, true, true),
            Verdict::Restart { .. }
        ));
        assert!(matches!(
            s.on_exit(Role::Plant, &Exit::Code(143), 2.0, false, true, true),
            Verdict::Restart { .. }
        ));
        assert!(matches!(
            s.on_exit(Role::Estimator, &Exit::Code(1), 2.0, false, true, true),
            Verdict::Restart { .. }
        ));
        assert_eq!(s.on_exit(Role::Estimator, &Exit::Code(0), 3.0, false, true, true), Verdict::Finished);
    }

    #[test]
    fn a_plant_that_never_runs_a_cycle_is_given_up_on() {
        let mut s = Supervisor::new(true);
        let fail = Exit::Code(1);
        assert!(matches!(s.on_exit(Role::Plant, &fail, 1.0, false, false, true), Verdict::Restart { .. }));
        assert!(matches!(s.on_exit(Role::Plant, &fail, 21.0, false, false, true), Verdict::Restart { .. }));
        assert!(
            matches!(s.on_exit(Role::Plant, &fail, 41.0, false, false, true), Verdict::Fail(m) if m.contains("without running a cycle"))
        );
    }

    #[test]
    fn unsupervised_deaths_end_the_run_unless_they_were_the_experiment() {
        let mut s = Supervisor::new(false);
        assert_eq!(s.on_exit(Role::Controller, &KILL, 1.0, true, true, true), Verdict::Ignore);
        assert!(
            matches!(s.on_exit(Role::Controller, &Exit::Code(143), 1.0, false, true, true), Verdict::Fail(m) if m.contains("controller"))
        );
        assert_eq!(s.on_exit(Role::Plant, &Exit::Code(1), 1.0, false, true, true), Verdict::RunOver);
    }
}
