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

use crate::counts::ReceiverCounts;
use crate::ipc::WaitMode;
use crate::mode::Mode;
use crate::realtime::{RealtimeRequest, RealtimeStatus};
use crate::rusage::ProcessUsage;

/// How one loop process runs: where, clocked how, with what real-time set-up.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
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
}

impl ProcessOptions {
    /// Realtime mode, memory locked, sleeping on events, anywhere.
    pub fn new(namespace: &str) -> ProcessOptions {
        ProcessOptions {
            namespace: namespace.to_string(),
            mode: Mode::Realtime,
            realtime: RealtimeRequest { fifo_priority: None, lock_memory: true },
            wait: WaitMode::Event,
            pin: None,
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
}
