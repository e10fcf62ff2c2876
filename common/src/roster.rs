//! Who may fill each role of a launched run: the roster, and the one rule that reads it.
//!
//! In a run the launcher started, the launcher is the root of trust. It creates every
//! service of the namespace itself before any child starts, and publishes a [`Roster`] on
//! a service only it may publish on: per role, the pid of the process it started for that
//! role (`0` while the role is vacant — between a death and the restart). A receiver
//! believes a publisher of a role's topic only if the publisher's iceoryx2 node was created
//! by that process or by one of its descendants (a user's wrapper script that forks its
//! program), and believes the roster only from a publisher whose node the launcher's own
//! process created (the pid it was given at start, [`Trust::Roster`]).
//!
//! A squatter present before the run is refused by the launcher (the services exist); a
//! squatter or thief that joins later is no process the launcher started, so nothing it
//! publishes is believed — a claim it takes, a node named like ours, a publisher made in
//! the restart window: none of them is in the roster.
//!
//! Processes started by hand have no launcher; they follow the weaker rule of
//! [`Trust::FirstClaim`] (the first process to hold the role's claim service is believed)
//! and say so on their first line.
//!
//! ```
//! use omnifuzz_common::mode::Role;
//! use omnifuzz_common::roster::Roster;
//! let roster = Roster::new(100).with(Role::Controller, 200);
//! // Process 201 is the child of 200 (a wrapper that forked the real controller).
//! let parent = |pid: u32| match pid { 201 => Some(200), 200 => Some(100), _ => Some(1) };
//! assert!(roster.admits(Role::Controller, 200, parent));
//! assert!(roster.admits(Role::Controller, 201, parent));
//! assert!(!roster.admits(Role::Controller, 300, parent));
//! assert!(!roster.admits(Role::Plant, 200, parent), "a vacant role admits nobody");
//! ```

use crate::mode::Role;

#[cfg(feature = "ipc")]
use iceoryx2::prelude::ZeroCopySend;

/// Layout version of the [`Roster`].
pub const ROSTER_VERSION: u32 = 1;

/// How deep a descendant may be below the process the launcher started (a wrapper, its
/// shell, the program): enough for any wrapper, and a bound on the walk.
const MAX_DEPTH: usize = 16;

/// The launcher's word on who fills each role (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("omnifuzz.Roster.v1"))]
#[repr(C)]
pub struct Roster {
    /// [`ROSTER_VERSION`].
    pub version: u32,
    /// The launcher's pid.
    pub launcher: u32,
    /// Incremented by every change: a receiver keeps the newest.
    pub generation: u64,
    /// Per role in [`Role::ALL`] order, the pid of the process started for it; 0: vacant.
    pub pids: [u32; 3],
    /// Zero.
    pub reserved: u32,
}

/// Which rule a process uses to tell a role's owner from anyone else.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Trust {
    /// Started by a launcher (its pid): believe the roster it publishes, and only it.
    Roster {
        /// The launcher's pid.
        launcher: u32,
    },
    /// Started by hand: believe the first holder of the role's claim (weaker: anyone who
    /// takes the claim first is believed; documented in docs/protocol.md).
    #[default]
    FirstClaim,
}

fn index(role: Role) -> usize {
    Role::ALL.iter().position(|r| *r == role).expect("every role is in Role::ALL")
}

impl Roster {
    /// A roster of `launcher` with every role vacant.
    pub fn new(launcher: u32) -> Roster {
        Roster { version: ROSTER_VERSION, launcher, ..Default::default() }
    }

    /// The same with `role` filled by `pid` (0: vacant), one generation later.
    #[must_use]
    pub fn with(mut self, role: Role, pid: u32) -> Roster {
        self.pids[index(role)] = pid;
        self.generation += 1;
        self
    }

    /// The process started for `role`, if the role is filled.
    pub fn pid(&self, role: Role) -> Option<u32> {
        Some(self.pids[index(role)]).filter(|p| *p != 0)
    }

    /// Whether a node created by process `pid` may speak for `role`: it is the process
    /// started for the role or descends from it (`parent_of` gives a process's parent).
    pub fn admits(&self, role: Role, pid: u32, parent_of: impl Fn(u32) -> Option<u32>) -> bool {
        self.version == ROSTER_VERSION
            && self.pid(role).is_some_and(|root| descends_from(pid, root, parent_of))
    }

    /// The role `pid` speaks for, if any.
    pub fn role_of(&self, pid: u32, parent_of: impl Fn(u32) -> Option<u32> + Copy) -> Option<Role> {
        Role::ALL.into_iter().find(|r| self.admits(*r, pid, parent_of))
    }
}

/// Whether `pid` is `root` or one of its descendants, by parent links (at most
/// [`MAX_DEPTH`] levels; init and unknown processes end the walk).
pub fn descends_from(pid: u32, root: u32, parent_of: impl Fn(u32) -> Option<u32>) -> bool {
    let mut p = pid;
    for _ in 0..MAX_DEPTH {
        if p == root {
            return true;
        }
        match parent_of(p) {
            Some(q) if q > 1 && q != p => p = q,
            _ => return false,
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tree(pid: u32) -> Option<u32> {
        // 10 → 11 → 12 → 13; 20 alone; 1 is init.
        match pid {
            11 => Some(10),
            12 => Some(11),
            13 => Some(12),
            10 | 20 => Some(1),
            _ => None,
        }
    }

    #[test]
    fn a_role_admits_its_process_and_its_descendants_only() {
        let r = Roster::new(5).with(Role::Estimator, 11);
        assert!(r.admits(Role::Estimator, 11, tree));
        assert!(r.admits(Role::Estimator, 13, tree), "a grandchild of the started process");
        assert!(!r.admits(Role::Estimator, 10, tree), "its parent is not it");
        assert!(!r.admits(Role::Estimator, 20, tree));
        assert!(!r.admits(Role::Controller, 11, tree), "another role's process");
        assert_eq!(r.role_of(13, tree), Some(Role::Estimator));
        assert_eq!(r.role_of(20, tree), None);
    }

    #[test]
    fn a_vacated_role_admits_nobody_and_every_change_is_a_new_generation() {
        let r = Roster::new(5).with(Role::Plant, 11);
        let vacated = r.with(Role::Plant, 0);
        assert!(!vacated.admits(Role::Plant, 11, tree));
        assert!(vacated.generation > r.generation);
    }

    #[test]
    fn another_layout_admits_nobody() {
        let mut r = Roster::new(5).with(Role::Plant, 11);
        r.version = 99;
        assert!(!r.admits(Role::Plant, 11, tree));
    }

    #[test]
    fn a_cycle_or_a_deep_chain_ends_the_walk() {
        assert!(!descends_from(7, 3, Some), "a process its own parent");
        assert!(!descends_from(1000, 3, |p| Some(p - 1)), "deeper than any wrapper");
    }
}
