//! The outsiders of a launched run: who sent on a role's topic without being the process
//! the roster names ([`Contesters`]).

use iceoryx2::prelude::*;

use super::claim::{ClaimWatch, Rule};
use super::error::node_pid;
use super::flavour::Flavour;
use super::topic::Topic;
use super::trust::{node_name, parent_of};

/// The outsiders that sent on a role's topic in a launched run: live processes the
/// launcher did not start for any role, each named once ("pid P (node N)"). The launcher's
/// own process is no outsider (its `--rogue` forger is part of the run), nor is a dead one
/// (a killed process's last samples, still queued).
#[derive(Debug, Default)]
pub struct Contesters {
    seen: heapless::Vec<crate::intake::Origin, 16>,
    named: Vec<String>,
}

impl Contesters {
    /// Notes a message from `origin` on `topic` that `watch` did not believe. Cheap for an
    /// origin already seen; the first time, the publisher's node is looked up.
    pub fn note<T: crate::messages::LoopMessage + ZeroCopySend, S: Flavour>(
        &mut self,
        watch: &ClaimWatch<S>,
        topic: &Topic<T, S>,
        origin: crate::intake::Origin,
    ) {
        if self.seen.contains(&origin) {
            return;
        }
        let Rule::Roster(view) = &watch.rule else { return };
        let Some(roster) = view.current() else { return };
        let mut node = None;
        topic.data.dynamic_config().list_publishers(|p| {
            if p.publisher_id.value() == origin.0 {
                node = Some(p.node_id);
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        });
        // Not found: its publisher is gone already (a dead process's leftover). Seen again
        // later it is looked up again, until the table is full.
        let Some(node) = node else { return };
        let _ = self.seen.push(origin);
        let Some(pid) = node_pid::<S>(&node) else { return };
        let ours = pid == roster.launcher || roster.role_of(pid, parent_of).is_some();
        if ours || parent_of(pid).is_none() {
            return;
        }
        let who =
            format!("pid {pid} (node '{}') on {}", node_name::<S>(&node).unwrap_or_default(), topic.name);
        if !self.named.contains(&who) {
            self.named.push(who);
        }
    }

    /// Every outsider noted, in the order they were first seen.
    pub fn named(&self) -> &[String] {
        &self.named
    }
}
