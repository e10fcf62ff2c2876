//! The loop's iceoryx2 flavour, its limits, and names: a namespace checked, a service
//! named, a node made, and what a namespace leaves in `/dev/shm`.

use iceoryx2::prelude::*;

use super::error::*;
use super::flavour::{Flavour, Service};

/// How many unread messages a subscriber keeps. A receiver that falls this far behind
/// loses the oldest: the loop is about the newest state, and a lockstep receiver never
/// has more than one waiting.
pub const SUBSCRIBER_BUFFER: usize = 64;

/// Publishers a data service admits: the role's own, and one more, so that a foreign or
/// forged one (a test, a tool, a hostile process) reaches the receivers and is shown to be
/// ignored rather than silently locked out.
pub const MAX_PUBLISHERS: usize = 2;

/// Subscribers a data service keeps for the loop's own processes (its receivers, a
/// bridge, a rogue's reader).
pub const LOOP_SUBSCRIBERS: usize = 4;

/// Taps (`omnifuzz echo`, `omnifuzz view`) a loop admits at once, in slots of their own:
/// a tap never takes one of the loop's, and one beyond these is refused
/// ([`IpcError::TapsFull`]).
pub const MAX_TAPS: usize = 4;

/// Subscribers a data service admits: the loop's own and the taps'.
pub const MAX_SUBSCRIBERS: usize = LOOP_SUBSCRIBERS + MAX_TAPS;

/// Notifiers a wake-up event admits.
pub const MAX_NOTIFIERS: usize = 4;

/// Listeners a wake-up event admits: the loop's own four and the taps'.
pub const MAX_LISTENERS: usize = 4 + MAX_TAPS;

/// The port name a tap's subscribers and listeners carry: how taps are counted.
pub(super) const TAP_PORT: &str = "tap";

/// How a process reaches a service: the launcher creates the services of its namespace
/// (and refuses one that exists), the processes it starts open them (and fail if they do
/// not exist), a process started by hand opens or creates them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Access {
    Create,
    Open,
    OpenOrCreate,
}
/// Checks a namespace for use as a service-name prefix.
pub fn check_namespace(ns: &str) -> Result<(), IpcError> {
    let ok = !ns.is_empty()
        && ns.len() <= 64
        && ns.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok { Ok(()) } else { Err(IpcError::Namespace(ns.to_string())) }
}

pub(super) fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    name.try_into().map_err(ice(format!("service name {name}")))
}
/// This process's node in `namespace`, named `<ns>.<name>` (iceoryx2's own signal
/// handling off: the processes handle their signals themselves).
pub(super) fn node_of<S: Flavour>(namespace: &str, name: &str) -> Result<Node<S>, IpcError> {
    let node_name: NodeName = format!("{namespace}.{name}").as_str().try_into().map_err(ice("node name"))?;
    NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(ice("node"))
}

/// Removes what dead nodes (a SIGKILLed process) left behind in shared memory.
pub fn cleanup_dead_nodes() {
    let config = iceoryx2::config::Config::global_config();
    let _ = Node::<Service>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
}
/// Services and nodes of `namespace` that still exist: after a clean shutdown, none.
pub fn leftovers(namespace: &str) -> Vec<String> {
    use iceoryx2::node::NodeView;
    let config = iceoryx2::config::Config::global_config();
    let mut found = Vec::new();
    let prefix = format!("{namespace}/");
    let _ = <Service as iceoryx2::service::Service>::list(config, |s| {
        let name = s.static_details.name().to_string();
        if name.starts_with(&prefix) {
            found.push(format!("service {name}"));
        }
        CallbackProgression::Continue
    });
    let node_prefix = format!("{namespace}.");
    let _ = Node::<Service>::list(config, |state| {
        let name = match &state {
            NodeState::Alive(v) => v.details().as_ref().map(|d| d.name().to_string()),
            NodeState::Dead(v) => v.details().as_ref().map(|d| d.name().to_string()),
            _ => None,
        };
        if let Some(n) = name
            && n.starts_with(&node_prefix)
        {
            found.push(format!("node {n}"));
        }
        CallbackProgression::Continue
    });
    found
}
