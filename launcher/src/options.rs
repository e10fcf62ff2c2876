//! What one `omnifuzz run` is asked to do.
//!
//! ```
//! use omnifuzz_launcher::RunOptions;
//! use omnifuzz_common::mode::Mode;
//! let o = RunOptions { mode: Mode::Lockstep, duration: Some(1.0), ..RunOptions::new("case-a") };
//! assert!(o.plots && !o.supervise);
//! ```

use std::path::PathBuf;

use omnifuzz_common::mode::Mode;
use omnifuzz_common::scenario::ControllerKind;

use crate::catalog::ScenarioSource;

use crate::faults::{Kill, Stall};
use crate::network::{Loss, Partition, Remote};
use crate::placement::{Placement, RealtimeOptions};
use crate::roles::PerRole;

/// Options of one loop run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The scenario: a built-in name, a TOML path, or inline.
    pub scenario: ScenarioSource,
    /// How the plant clocks the loop.
    pub mode: Mode,
    /// Override the scenario's rate, Hz.
    pub rate: Option<f64>,
    /// Override the scenario's control law.
    pub controller: Option<ControllerKind>,
    /// Stop after this much simulated time, s.
    pub duration: Option<f64>,
    /// The cap on the run's logs, MB [default: [`crate::budget::DEFAULT_MAX_LOG_MB`]].
    pub max_log_mb: Option<u64>,
    /// Output directory [default: `runs/<scenario>-<mode>`].
    pub out: Option<PathBuf>,
    /// Override the scenario's seed.
    pub seed: Option<u64>,
    /// Prefix of the service names [default: `omnifuzz-<pid>`].
    pub namespace: Option<String>,
    /// Draw the PNG plots.
    pub plots: bool,
    /// Export the run as `run.mcap` (see [`crate::mcap`]).
    pub mcap: bool,
    /// Where the processes run.
    pub placement: Placement,
    /// SIGKILLs to inject.
    pub kills: Vec<Kill>,
    /// SIGTERMs to inject (the polite stop: the process must exit `128 + 15` promptly).
    pub terms: Vec<Kill>,
    /// Give up (stop every process, fail the run) after this much wall time, s.
    pub time_limit_s: Option<f64>,
    /// How long the processes wait for each other at start, s [default: 60, which a
    /// restarted receiver may need while the plant is itself being restarted].
    pub connect_timeout_s: Option<f64>,
    /// SIGSTOP/SIGCONT stalls to inject.
    pub stalls: Vec<Stall>,
    /// Restart a process that dies.
    pub supervise: bool,
    /// A restarted plant starts from the last logged robot state (else from the start).
    pub resume: bool,
    /// Soak testing: SIGKILL a random process about every this many seconds (uniform in
    /// [½, 1½]× it), seeded by the scenario seed.
    pub chaos_s: Option<f64>,
    /// Soak testing: SIGSTOP a random process about every this many seconds, for 10 ms to
    /// 2 s (log-uniform), then SIGCONT it.
    pub chaos_stall_s: Option<f64>,
    /// Forge messages from a rogue publisher while the loop runs (see [`crate::rogue`]).
    pub rogue: bool,
    /// Real-time settings of the three processes.
    pub realtime: RealtimeOptions,
    /// Run some roles behind zenoh bridges (see [`crate::network`]).
    pub remote: Option<Remote>,
    /// Third peers to start on the far side of the link, each with these credentials (see
    /// `omnifuzz_bridge::intruder`): their forgeries must change nothing.
    pub intruders: Vec<String>,
    /// Network partitions to inject (needs `remote` with `netns`).
    pub partitions: Vec<Partition>,
    /// Packet-loss phases to inject (needs `remote` with `netns`).
    pub losses: Vec<Loss>,
    /// Per role, a program of someone else's (and its arguments) to run as that role
    /// instead of ours (see [`crate::children::ExternalEnv`] for what it is told).
    pub external: PerRole<Option<Vec<String>>>,
    /// The controller's node on an emulated microcontroller instead of in its process
    /// (processor in the loop).
    pub pil: Option<omnifuzz_controller::qemu::QemuTarget>,
}

impl RunOptions {
    /// A realtime run of `scenario` with every default.
    pub fn new(scenario: impl Into<ScenarioSource>) -> RunOptions {
        RunOptions {
            scenario: scenario.into(),
            mode: Mode::Realtime,
            rate: None,
            controller: None,
            duration: None,
            max_log_mb: None,
            out: None,
            seed: None,
            namespace: None,
            plots: true,
            mcap: false,
            placement: Placement::SameCore(None),
            kills: Vec::new(),
            stalls: Vec::new(),
            terms: Vec::new(),
            time_limit_s: None,
            connect_timeout_s: None,
            supervise: false,
            resume: false,
            chaos_s: None,
            chaos_stall_s: None,
            rogue: false,
            realtime: RealtimeOptions::default(),
            remote: None,
            intruders: Vec::new(),
            partitions: Vec::new(),
            losses: Vec::new(),
            external: PerRole::default(),
            pil: None,
        }
    }

    /// What a user should be told before a run that kills a process nobody will restart
    /// (`--kill` or `--chaos` without `--supervise`): the loop then holds and brakes to
    /// rest, and runs on braked to its timeout, which looks like a hang.
    pub fn unsupervised_kills(&self) -> Option<String> {
        if self.supervise || (self.kills.is_empty() && self.chaos_s.is_none()) {
            return None;
        }
        let what = match self.kills.first() {
            Some(k) => format!("the {} killed at {} s", k.role, k.at_s),
            None => "a process --chaos kills".to_string(),
        };
        Some(format!(
            "{what} is not restarted without --supervise: the plant holds, then brakes to rest, and the run goes on braked to its timeout (add --supervise to see the loop recover)"
        ))
    }
}

/// The fastest loop a run may ask for, Hz (the scenario files' limit).
pub const MAX_RATE_HZ: f64 = 100_000.0;

#[cfg(test)]
mod tests {
    use omnifuzz_common::mode::Role;

    use super::*;

    #[test]
    fn a_kill_nobody_restarts_is_pointed_out_and_a_supervised_one_is_not() {
        let mut o = RunOptions::new("case-a");
        assert_eq!(o.unsupervised_kills(), None);
        o.kills.push(Kill { role: Role::Controller, at_s: 2.0 });
        let note = o.unsupervised_kills().unwrap();
        assert!(note.starts_with("the controller killed at 2 s") && note.contains("--supervise"), "{note}");
        o.supervise = true;
        assert_eq!(o.unsupervised_kills(), None);
        let chaos = RunOptions { chaos_s: Some(4.0), ..RunOptions::new("case-a") };
        assert!(chaos.unsupervised_kills().unwrap().contains("--chaos"));
    }
}
