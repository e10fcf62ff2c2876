//! One value per loop process, indexed by [`Role`]: the CPUs each runs on, each one's
//! child process, each one's report — never a positional array whose order a comment has
//! to explain.
//!
//! ```
//! use omnifuzz_launcher::PerRole;
//! use omnifuzz_common::mode::Role;
//! let mut pids = PerRole::from_fn(|_| 0);
//! pids[Role::Controller] = 42;
//! assert_eq!(pids.iter().map(|(r, p)| format!("{r}={p}")).collect::<Vec<_>>(), ["plant=0", "estimator=0", "controller=42"]);
//! ```

use omnifuzz_common::mode::Role;
use serde::{Deserialize, Serialize};

/// A `T` for each of the plant, the estimator and the controller.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PerRole<T> {
    /// The plant's.
    pub plant: T,
    /// The estimator's.
    pub estimator: T,
    /// The controller's.
    pub controller: T,
}

impl<T> PerRole<T> {
    /// Each role's value from `f`.
    pub fn from_fn(mut f: impl FnMut(Role) -> T) -> PerRole<T> {
        PerRole { plant: f(Role::Plant), estimator: f(Role::Estimator), controller: f(Role::Controller) }
    }

    /// The values with their roles, in [`Role::ALL`] order.
    pub fn iter(&self) -> impl Iterator<Item = (Role, &T)> {
        Role::ALL.into_iter().map(move |r| (r, &self[r]))
    }

    /// Each value mapped.
    pub fn map<U>(&self, mut f: impl FnMut(Role, &T) -> U) -> PerRole<U> {
        PerRole::from_fn(|r| f(r, &self[r]))
    }
}

impl<T> std::ops::Index<Role> for PerRole<T> {
    type Output = T;
    fn index(&self, r: Role) -> &T {
        match r {
            Role::Plant => &self.plant,
            Role::Estimator => &self.estimator,
            Role::Controller => &self.controller,
        }
    }
}

impl<T> std::ops::IndexMut<Role> for PerRole<T> {
    fn index_mut(&mut self, r: Role) -> &mut T {
        match r {
            Role::Plant => &mut self.plant,
            Role::Estimator => &mut self.estimator,
            Role::Controller => &mut self.controller,
        }
    }
}
