//! The contract between a launcher and a loop process: what a process is told at start
//! ([`ProcessOptions`], serialized as it is handed over) and what a receiving process
//! reports at exit ([`ReceiverReport`]).
//!
//! The launcher writes the effective scenario once and passes its path plus these options;
//! a process parses them with this same type, so the two cannot drift apart.
//!
//! ```
//! use omnifuzz_common::process::ProcessOptions;
//! let o = ProcessOptions { pin: Some(vec![1]), ..ProcessOptions::new("demo") };
//! let text = toml::to_string(&o).unwrap();
//! assert_eq!(toml::from_str::<ProcessOptions>(&text).unwrap(), o);
//! ```

use serde::{Deserialize, Serialize};

/// How a receiver waits for the plant's first frame: saying so, and not for ever.
#[derive(Debug, Clone)]
pub struct ConnectWait {
    namespace: String,
    started_ns: u64,
    timeout_ns: Option<u64>,
    said_ns: u64,
}

/// No plant came.
#[derive(Debug, Clone, thiserror::Error)]
#[error("no frame from a plant in namespace '{namespace}' within {waited:?}: is the plant running?")]
pub struct NoPlant {
    /// The namespace.
    pub namespace: String,
    /// How long it waited.
    pub waited: std::time::Duration,
}

impl ConnectWait {
    /// How often a waiting process says it is still waiting, ns.
    const REMIND_NS: u64 = 10_000_000_000;

    /// Starts waiting in `namespace` at `now_ns` for at most `timeout_s` (0: for ever).
    pub fn new(namespace: &str, now_ns: u64, timeout_s: f64) -> ConnectWait {
        let timeout_ns = (timeout_s > 0.0).then_some((timeout_s * 1e9) as u64);
        ConnectWait { namespace: namespace.to_string(), started_ns: now_ns, timeout_ns, said_ns: now_ns }
    }

    /// At `now_ns`, without a frame yet: `Err` if the wait is over, else whether to say
    /// again that the process is waiting.
    pub fn check(&mut self, now_ns: u64) -> Result<bool, NoPlant> {
        let waited = now_ns.saturating_sub(self.started_ns);
        if let Some(t) = self.timeout_ns
            && waited > t
        {
            return Err(NoPlant {
                namespace: self.namespace.clone(),
                waited: std::time::Duration::from_nanos(t),
            });
        }
        let remind = now_ns.saturating_sub(self.said_ns) >= Self::REMIND_NS;
        if remind {
            self.said_ns = now_ns;
        }
        Ok(remind)
    }
}

use crate::counts::ReceiverCounts;
use crate::ipc::WaitMode;
use crate::mode::Mode;
use crate::realtime::{RealtimeRequest, RealtimeStatus};
use crate::roster::Trust;
use crate::rusage::ProcessUsage;

/// How one loop process runs: where, clocked how, with what real-time set-up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessOptions {
    /// Prefix of every iceoryx2 service name.
    pub namespace: String,
    /// How the loop is clocked (the receivers' degraded modes depend on it).
    pub mode: Mode,
    /// SCHED_FIFO and mlockall for the cycle loop.
    pub realtime: RealtimeRequest,
    /// How to wait for input.
    pub wait: WaitMode,
    /// The CPUs to confine the process to (None: anywhere).
    pub pin: Option<Vec<usize>>,
    /// How long to wait for the rest of the loop at start, s: the plant for its
    /// estimator and controller to attach, a receiver for the plant's first frame. 0 waits
    /// for ever.
    pub connect_timeout_s: f64,
    /// Who to believe in each role: a launcher's roster, or (started by hand) the first
    /// claimant.
    #[serde(default)]
    pub trust: Trust,
}

impl ProcessOptions {
    /// Realtime mode, memory locked, sleeping on events, anywhere, 20 s to connect.
    pub fn new(namespace: &str) -> ProcessOptions {
        ProcessOptions {
            namespace: namespace.to_string(),
            mode: Mode::Realtime,
            realtime: RealtimeRequest { fifo_priority: None, lock_memory: true },
            wait: WaitMode::Event,
            pin: None,
            connect_timeout_s: 20.0,
            trust: Trust::FirstClaim,
        }
    }
}

/// What a receiving process (estimator, controller) tells the launcher at exit.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ReceiverReport {
    /// Its node's counts.
    #[serde(flatten)]
    pub counts: ReceiverCounts,
    /// What the OS granted.
    #[serde(default)]
    pub realtime: RealtimeStatus,
    /// What the process cost from its first message to its exit.
    #[serde(default)]
    pub usage: ProcessUsage,
    /// Outsiders that sent on the topics it receives, in a launched run
    /// ([`crate::ipc::Contesters`]).
    #[serde(default)]
    pub contested_by: Vec<String>,
}
