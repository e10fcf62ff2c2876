//! The rosters of a run: the launcher's word, in each iceoryx2 namespace its processes
//! share, on which process fills each role (docs/protocol.md, "Who may fill a role").
//!
//! A run on one host has one namespace and one roster. A run across hosts has one per side
//! (`<ns>` for the plant's, `<ns>-far` for the other), and on each side the bridge fills
//! the roles of the other: the near roster names the far roles' bridge, the far roster
//! names the near roles'. With `--direct` the far side has no iceoryx2 at all, and the
//! controller role of the near side is nobody's: the plant takes its commands from zenoh.
//! Where each role is seated is [`Seat::of`], a rule a test drives without processes.
//!
//! ```
//! use omnifuzz_launcher::boards::Seat;
//! use omnifuzz_common::mode::Role;
//! let remote = [Role::Controller];
//! // The controller runs far: the far roster names it, the near one names the near bridge.
//! assert_eq!(Seat::of(Role::Controller, &remote, false), (Some(Seat::Far), Some(Seat::Near)));
//! // The plant runs near: the near roster names it, the far one names the far bridge.
//! assert_eq!(Seat::of(Role::Plant, &remote, false), (Some(Seat::Near), Some(Seat::Far)));
//! // --direct: no far namespace; nobody fills the controller role on the near one.
//! assert_eq!(Seat::of(Role::Controller, &remote, true), (None, None));
//! ```

use anyhow::Context;
use omnifuzz_common::ipc::RosterBoard;
use omnifuzz_common::mode::Role;

/// A side of a split run: the plant's host (`near`) or the other (`far`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seat {
    /// The plant's namespace.
    Near,
    /// `<ns>-far`.
    Far,
}

impl Seat {
    /// Where `role` is seated: `(the roster that names its process, the roster that names
    /// the bridge standing in for it)`, given the `remote` roles and whether the run is
    /// `direct`. A run on one host has `remote` empty: every role near, no bridge.
    pub fn of(role: Role, remote: &[Role], direct: bool) -> (Option<Seat>, Option<Seat>) {
        let far = remote.contains(&role);
        match (far, direct) {
            // A direct controller speaks zenoh only; the plant, near, takes its commands there.
            (true, true) => (None, None),
            (true, false) => (Some(Seat::Far), Some(Seat::Near)),
            (false, true) => (Some(Seat::Near), None),
            (false, false) if remote.is_empty() => (Some(Seat::Near), None),
            (false, false) => (Some(Seat::Near), Some(Seat::Far)),
        }
    }
}

/// The run's rosters, one per namespace it made.
pub struct Boards {
    near: RosterBoard,
    far: Option<RosterBoard>,
    remote: Vec<Role>,
    direct: bool,
}

impl Boards {
    /// Takes `namespace` (and `far_namespace`, for a run across hosts that has one): every
    /// service made here before any child starts; a namespace in use is refused, naming
    /// who holds it.
    pub fn establish(
        namespace: &str,
        far_namespace: Option<&str>,
        remote: &[Role],
        direct: bool,
    ) -> anyhow::Result<Boards> {
        let take = |ns: &str| {
            RosterBoard::establish(ns).with_context(|| format!("cannot take namespace '{ns}' for the run"))
        };
        let near = take(namespace)?;
        let far = far_namespace.map(take).transpose()?;
        Ok(Boards { near, far, remote: remote.to_vec(), direct })
    }

    fn board(&mut self, seat: Seat) -> Option<&mut RosterBoard> {
        match seat {
            Seat::Near => Some(&mut self.near),
            Seat::Far => self.far.as_mut(),
        }
    }

    /// `role`'s process is now `pid` (0: gone, the role vacant until a restart fills it).
    pub fn role(&mut self, role: Role, pid: u32) -> anyhow::Result<()> {
        if let (Some(seat), _) = Seat::of(role, &self.remote, self.direct)
            && let Some(b) = self.board(seat)
        {
            b.assign(role, pid).context("cannot publish the roster")?;
        }
        Ok(())
    }

    /// The bridge of `seat` is now `pid` (0: gone): it fills, there, the roles of the
    /// other side.
    pub fn bridge(&mut self, seat: Seat, pid: u32) -> anyhow::Result<()> {
        for role in Role::ALL {
            if Seat::of(role, &self.remote, self.direct).1 == Some(seat)
                && let Some(b) = self.board(seat)
            {
                b.assign(role, pid).context("cannot publish the roster")?;
            }
        }
        Ok(())
    }

    /// Hands the rosters to processes that subscribed since the last call.
    pub fn refresh(&self) {
        self.near.refresh();
        if let Some(f) = &self.far {
            f.refresh();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_role_has_one_process_and_at_most_one_stand_in() {
        for remote in [&[][..], &[Role::Controller], &[Role::Estimator], &[Role::Controller, Role::Estimator]]
        {
            for direct in [false, true] {
                if direct && remote != [Role::Controller] {
                    continue;
                }
                for role in Role::ALL {
                    let (process, bridge) = Seat::of(role, remote, direct);
                    // A process and its stand-in are never on the same side.
                    assert!(process.is_none() || process != bridge, "{role} {remote:?} {direct}");
                    // A run on one host has no stand-ins; a bridged one has one for each role.
                    match (remote.is_empty(), direct) {
                        (true, _) => assert_eq!((process, bridge), (Some(Seat::Near), None)),
                        (false, false) => assert!(process.is_some() && bridge.is_some()),
                        (false, true) => assert_eq!(bridge, None),
                    }
                }
            }
        }
    }
}
