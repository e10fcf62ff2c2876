//! Who fills a role: the claim a process holds, and the watch that tells receivers whom to
//! believe ([`ClaimWatch`]).

use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe as ps;

use super::flavour::{Flavour, Service};
use super::topic::*;
use super::trust::RosterView;
use crate::intake::Origin;
use crate::messages::LoopMessage;
use crate::mode::Role;

/// The claim service's payload type (nothing is sent: holding its one publisher is the
/// claim, and the publisher's node identifies the claimant).
pub(super) type ClaimRecord = u64;

/// Proof that this process is the only one of its role in the namespace; held for the
/// process's life (the OS releases it if the process dies, and the next start cleans it).
/// In a launched run the launcher's roster is that proof, and the claim may hold nothing.
pub struct RoleClaim<S: Flavour = Service> {
    pub(super) _held: Option<HeldClaim<S>>,
}

/// The claim publisher and its service, held together.
pub(super) type HeldClaim<S> = (Publisher<S, ClaimRecord, ()>, ps::PortFactory<S, ClaimRecord, ()>);

/// Follows who fills a role, and so which publisher of the role's topic to believe: in a
/// launched run, a publisher whose node the process the launcher started for the role
/// created ([`crate::roster`]); in a run started by hand, the one created by the node that
/// holds the role's claim.
pub struct ClaimWatch<S: Flavour = Service> {
    pub(super) role: Role,
    pub(super) namespace: String,
    pub(super) rule: Rule<S>,
}

pub(super) enum Rule<S: Flavour> {
    Roster(std::sync::Arc<RosterView<S>>),
    FirstClaim(ps::PortFactory<S, ClaimRecord, ()>),
}

impl<S: Flavour> ClaimWatch<S> {
    /// Whether some process fills the role now: it holds the claim, or (launched) the
    /// roster names a process for it.
    pub fn held(&self) -> bool {
        match &self.rule {
            Rule::Roster(view) => view.current().is_some_and(|r| r.pid(self.role).is_some()),
            Rule::FirstClaim(service) => service.dynamic_config().number_of_publishers() > 0,
        }
    }

    /// Whether a live process fills the role (a dead one's node lingers until someone
    /// cleans up; a stalled one is alive): launched, a live node the roster admits; by
    /// hand, a live node named `<ns>.<role>`.
    pub fn alive(&self) -> bool {
        use iceoryx2::node::NodeView;
        let name = format!("{}.{}", self.namespace, self.role);
        let mut alive = false;
        let _ = Node::<S>::list(iceoryx2::config::Config::global_config(), |state| {
            if let NodeState::Alive(v) = &state {
                let fills = match &self.rule {
                    Rule::Roster(view) => view.admits(self.role, v.id()),
                    Rule::FirstClaim(_) => v.details().as_ref().is_some_and(|d| d.name().to_string() == name),
                };
                if fills {
                    alive = true;
                    return CallbackProgression::Stop;
                }
            }
            CallbackProgression::Continue
        });
        alive
    }

    /// Whether a node (its id) may speak for the role now.
    fn admits(
        &self,
        node: &iceoryx2::identifiers::UniqueNodeId,
        claimant: Option<&iceoryx2::identifiers::UniqueNodeId>,
    ) -> bool {
        match &self.rule {
            Rule::Roster(view) => view.admits(self.role, node),
            Rule::FirstClaim(_) => claimant == Some(node),
        }
    }

    /// The node holding the claim now, if any (the rule of a run started by hand).
    fn claimant(&self) -> Option<iceoryx2::identifiers::UniqueNodeId> {
        let Rule::FirstClaim(service) = &self.rule else { return None };
        let mut node = None;
        service.dynamic_config().list_publishers(|p| {
            node = Some(p.node_id);
            CallbackProgression::Stop
        });
        node
    }

    /// The role's publisher on `topic`: the owner, to believe.
    pub fn owner<T: LoopMessage + ZeroCopySend>(&self, topic: &Topic<T, S>) -> Option<Origin> {
        let claimant = self.claimant();
        if matches!(self.rule, Rule::FirstClaim(_)) && claimant.is_none() {
            return None;
        }
        let mut owner = None;
        topic.data.dynamic_config().list_publishers(|p| {
            if self.admits(&p.node_id, claimant.as_ref()) {
                owner = Some(Origin(p.publisher_id.value()));
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        });
        owner
    }

    /// Whether the role's process has attached a subscriber to `topic` and a listener to
    /// its wake-up event (what a plant waits for before its first frame).
    pub fn listens<T: LoopMessage + ZeroCopySend>(&self, topic: &Topic<T, S>) -> bool {
        let claimant = self.claimant();
        let mut subscribed = false;
        topic.data.dynamic_config().list_subscribers(|p| {
            subscribed = self.admits(&p.node_id, claimant.as_ref());
            if subscribed { CallbackProgression::Stop } else { CallbackProgression::Continue }
        });
        let mut listening = false;
        topic.event.dynamic_config().list_listeners(|p| {
            listening = self.admits(&p.node_id, claimant.as_ref());
            if listening { CallbackProgression::Stop } else { CallbackProgression::Continue }
        });
        subscribed && listening
    }

    /// The owner to believe before judging `message` from `origin`: the claim is looked at
    /// when the message is not from the owner `believed` (a restarted role claims anew),
    /// and before an end of run (which must not be believed from an owner already
    /// replaced). `None` means "no change to make".
    pub fn changed_owner<T: LoopMessage + ZeroCopySend>(
        &self,
        topic: &Topic<T, S>,
        believed: Option<Origin>,
        origin: Origin,
        message: &T,
    ) -> Option<Origin> {
        if believed == Some(origin) && !message.end_of_run() {
            return None;
        }
        self.owner(topic).filter(|o| believed != Some(*o))
    }
}
