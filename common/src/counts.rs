//! What a receiving node (the estimator's, the controller's) counts, as its process
//! reports it at exit.
//!
//! ```
//! use omnifuzz_common::counts::ReceiverCounts;
//! let c = ReceiverCounts { processed: 10, rejected: 1, ..Default::default() };
//! assert_eq!(c.foreign, 0);
//! ```

use serde::{Deserialize, Serialize};

/// A receiving node's counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ReceiverCounts {
    /// Inputs answered (frames estimated; frames commanded from a fresh estimate).
    pub processed: u64,
    /// Inputs rejected: by the intake (foreign ones included), or that can never be
    /// answered.
    pub rejected: u64,
    /// Inputs rejected because another publisher than the role's owner sent them.
    #[serde(default)]
    pub foreign: u64,
    /// Inputs rejected as malformed (a wrong version, NaN, out of range).
    #[serde(default)]
    pub malformed: u64,
    /// Times the node reset its state (a new epoch; for the estimator, an unannounced gap).
    pub resets: u64,
    /// Frames the controller answered without a fresh estimate (coasting or stopping).
    #[serde(default)]
    pub degraded: u64,
    /// The plant only: commands whose timestamps are out of order (`t_sensor ≤
    /// t_estimate ≤ t_command ≤` taken fails: a stamp left 0, or another clock's), whose
    /// hops are therefore not measured. Meaningful on one host, where every process reads
    /// the same CLOCK_MONOTONIC.
    #[serde(default)]
    pub misstamped: u64,
}
