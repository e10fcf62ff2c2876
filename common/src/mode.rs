//! How the loop is clocked, and which process plays which part: the two words every
//! process, the launcher and the reports share.
//!
//! ```
//! use omnifuzz_common::mode::{Mode, Role};
//! assert_eq!("lockstep".parse::<Mode>().unwrap(), Mode::Lockstep);
//! assert_eq!(Role::Plant.to_string(), "plant");
//! assert!("rover".parse::<Role>().unwrap_err().contains("plant, estimator, controller"));
//! ```

use serde::{Deserialize, Serialize};

/// How the plant clocks the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Ticks on absolute deadlines `t0 + k·T`; a command that misses the next tick is a
    /// deadline miss.
    #[default]
    Realtime,
    /// Waits for every command before the next step: deterministic, equal to `sim`.
    Lockstep,
}

impl Mode {
    /// Both modes.
    pub const ALL: [Mode; 2] = [Mode::Realtime, Mode::Lockstep];

    /// "realtime" or "lockstep".
    pub fn name(self) -> &'static str {
        match self {
            Mode::Realtime => "realtime",
            Mode::Lockstep => "lockstep",
        }
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Mode, String> {
        Mode::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("'{s}': use realtime or lockstep"))
    }
}

/// One of the loop's three processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The world and the clock.
    Plant,
    /// The EKF.
    Estimator,
    /// The fuzzy controller.
    Controller,
}

impl Role {
    /// The three roles, in the order the loop passes a cycle along.
    pub const ALL: [Role; 3] = [Role::Plant, Role::Estimator, Role::Controller];

    /// "plant", "estimator" or "controller".
    pub fn name(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Estimator => "estimator",
            Role::Controller => "controller",
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

impl std::str::FromStr for Role {
    type Err = String;
    fn from_str(s: &str) -> Result<Role, String> {
        Role::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| format!("'{s}' is not a process: use plant, estimator, controller"))
    }
}
