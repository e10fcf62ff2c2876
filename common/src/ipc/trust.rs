//! The roster on iceoryx2 ([`crate::roster`] has the rule): its service, and a receiver's
//! [`RosterView`], which believes a roster only from the launcher's own process. The
//! launcher's side is `board`, the outsiders a run notes `contest`.

use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe as ps;

use super::error::{IpcError, exact, ice, node_pid};
use super::flavour::Flavour;
use super::service::{Access, service_name};
use crate::mode::Role;
use crate::roster::Roster;

/// The roster's service, `<ns>/roster`.
pub(super) const ROSTER: &str = "roster";

/// Subscribers the roster admits: every watch of every process of a run, and taps.
pub(super) const ROSTER_SUBSCRIBERS: usize = 16;

/// A process's parent, from `/proc/<pid>/stat` (`None` if it is gone).
pub fn parent_of(pid: u32) -> Option<u32> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // "pid (comm) state ppid …": the name may hold spaces and parentheses.
    stat.rsplit_once(')')?.1.split_whitespace().nth(1)?.parse().ok()
}

pub(super) fn roster_service<S: Flavour>(
    node: &Node<S>,
    namespace: &str,
    access: Access,
) -> Result<ps::PortFactory<S, Roster, ()>, IpcError> {
    let name = format!("{namespace}/{ROSTER}");
    let builder = node
        .service_builder(&service_name(&name)?)
        .publish_subscribe::<Roster>()
        .max_publishers(1)
        .max_subscribers(ROSTER_SUBSCRIBERS)
        .history_size(1)
        .subscriber_max_buffer_size(2);
    let service = match access {
        Access::Create => builder.create().map_err(|e| super::pubsub_create_error(namespace, &name, e))?,
        Access::Open => builder.open().map_err(|e| super::pubsub_open_error(&name, e))?,
        Access::OpenOrCreate => builder.open_or_create().map_err(|e| super::pubsub_error(&name, e))?,
    };
    let c = service.static_config();
    exact(&name, c.max_publishers() == 1 && c.max_subscribers() == ROSTER_SUBSCRIBERS, || {
        format!("{} publishers, {} subscribers", c.max_publishers(), c.max_subscribers())
    })?;
    Ok(service)
}

/// A receiver's reading of the roster: the newest one published by the launcher's process.
pub(super) struct RosterView<S: Flavour> {
    pub(super) subscriber: Subscriber<S, Roster, ()>,
    pub(super) service: ps::PortFactory<S, Roster, ()>,
    pub(super) launcher: u32,
    pub(super) current: std::sync::Mutex<Option<Roster>>,
}

impl<S: Flavour> RosterView<S> {
    pub(super) fn open(node: &Node<S>, namespace: &str, launcher: u32) -> Result<RosterView<S>, IpcError> {
        let service = roster_service(node, namespace, Access::Open)?;
        let subscriber =
            service.subscriber_builder().create().map_err(ice(format!("{namespace}/{ROSTER} subscriber")))?;
        Ok(RosterView { subscriber, service, launcher, current: std::sync::Mutex::new(None) })
    }

    /// The newest roster, if the launcher's process publishes the roster service.
    pub(super) fn current(&self) -> Option<Roster> {
        // The one publisher the service admits must be the launcher's: a roster service
        // someone else made and publishes on is believed by nobody.
        let mut launchers = true;
        self.service.dynamic_config().list_publishers(|p| {
            launchers = node_pid::<S>(&p.node_id) == Some(self.launcher);
            CallbackProgression::Continue
        });
        if !launchers {
            return None;
        }
        let mut current = self.current.lock().unwrap_or_else(|e| e.into_inner());
        while let Ok(Some(sample)) = self.subscriber.receive() {
            let r = *sample;
            if r.launcher == self.launcher && current.is_none_or(|c| r.generation > c.generation) {
                *current = Some(r);
            }
        }
        *current
    }

    /// Whether a node may speak for `role`: the roster admits the process that created it.
    pub(super) fn admits(&self, role: Role, node: &UniqueNodeId) -> bool {
        match (self.current(), node_pid::<S>(node)) {
            (Some(r), Some(pid)) => r.admits(role, pid, parent_of),
            _ => false,
        }
    }
}

/// The name of a live node, by its id.
pub(super) fn node_name<S: Flavour>(id: &UniqueNodeId) -> Option<String> {
    use iceoryx2::node::NodeView;
    let mut name = None;
    let _ = Node::<S>::list(iceoryx2::config::Config::global_config(), |state| {
        if let NodeState::Alive(v) = &state
            && v.id() == id
        {
            name = v.details().as_ref().map(|d| d.name().to_string());
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    name
}
