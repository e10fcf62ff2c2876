//! The roster on iceoryx2 ([`crate::roster`] has the rule): the launcher's [`RosterBoard`],
//! which creates every service of its namespace and publishes who fills each role, and a
//! receiver's [`RosterView`], which believes a roster only from the launcher's own process.

use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe as ps;

use super::{
    Access, Flavour, IpcError, Loop, Service, check_namespace, cleanup_dead_nodes, exact, ice, service_name,
};
use crate::mode::Role;
use crate::roster::{Roster, Trust};

/// The roster's service, `<ns>/roster`.
const ROSTER: &str = "roster";

/// Subscribers the roster admits: every watch of every process of a run, and taps.
const ROSTER_SUBSCRIBERS: usize = 16;

/// The pid of the process that created a node, as iceoryx2 recorded it in the node's id.
fn node_pid<S: Flavour>(id: &UniqueNodeId) -> Option<u32> {
    id.pid::<S>().ok().and_then(|p| u32::try_from(p.value()).ok())
}

/// A process's parent, from `/proc/<pid>/stat` (`None` if it is gone).
pub fn parent_of(pid: u32) -> Option<u32> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // "pid (comm) state ppid …": the name may hold spaces and parentheses.
    stat.rsplit_once(')')?.1.split_whitespace().nth(1)?.parse().ok()
}

fn roster_service<S: Flavour>(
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

/// Who is in `namespace` now: every live node named in it or attached to one of its
/// services, as "pid P (node N)", for an error that names them.
fn holders(namespace: &str) -> Vec<String> {
    use iceoryx2::node::NodeView;
    let config = iceoryx2::config::Config::global_config();
    let mut found: Vec<String> = Vec::new();
    let mut note = |state: &NodeState<Service>| {
        if let NodeState::Alive(v) = state {
            let name = v.details().as_ref().map(|d| d.name().to_string()).unwrap_or_default();
            let pid = node_pid::<Service>(v.id()).map_or("?".into(), |p| p.to_string());
            let who = format!("pid {pid} (node '{name}')");
            if !found.contains(&who) {
                found.push(who);
            }
        }
    };
    let prefix = format!("{namespace}/");
    let _ = <Service as iceoryx2::service::Service>::list(config, |s| {
        if s.static_details.name().to_string().starts_with(&prefix)
            && let Some(d) = &s.dynamic_details
        {
            d.nodes.iter().for_each(&mut note);
        }
        CallbackProgression::Continue
    });
    let node_prefix = format!("{namespace}.");
    let _ = Node::<Service>::list(config, |state| {
        if let NodeState::Alive(v) = &state
            && v.details().as_ref().is_some_and(|d| d.name().to_string().starts_with(&node_prefix))
        {
            note(&state);
        }
        CallbackProgression::Continue
    });
    found
}

/// The error for a namespace found in use (`what`), naming who holds it.
pub(super) fn occupied(namespace: &str, what: String) -> IpcError {
    let h = holders(namespace);
    IpcError::Occupied {
        namespace: namespace.to_string(),
        what,
        holders: if h.is_empty() {
            "no live process (a dead one's, not yet cleaned)".into()
        } else {
            h.join(", ")
        },
    }
}

/// The launcher's hold on its namespace: every service of the loop, created by it before
/// any child starts (a namespace where any exists, or where a live node is named, is
/// refused), and the roster it alone publishes. Dropped at the end of the run.
pub struct RosterBoard {
    publisher: Publisher<Service, Roster, ()>,
    roster: Roster,
    _service: ps::PortFactory<Service, Roster, ()>,
    // Last: the services live while a node holds them.
    _loop: Loop<Service>,
}

impl RosterBoard {
    /// Creates `namespace`'s services for a run of this process, every role vacant.
    pub fn establish(namespace: &str) -> Result<RosterBoard, IpcError> {
        check_namespace(namespace)?;
        cleanup_dead_nodes();
        let launcher = std::process::id();
        let here = holders(namespace);
        if !here.is_empty() {
            return Err(IpcError::Occupied {
                namespace: namespace.to_string(),
                what: "live nodes are named in it".into(),
                holders: here.join(", "),
            });
        }
        let node = super::node_of::<Service>(namespace, "launcher")?;
        let service = roster_service(&node, namespace, Access::Create)?;
        let lp = Loop::on_node(node, namespace, Trust::Roster { launcher }, Access::Create)?;
        let publisher =
            service.publisher_builder().create().map_err(ice(format!("{namespace}/{ROSTER} publisher")))?;
        let board = RosterBoard { publisher, roster: Roster::new(launcher), _service: service, _loop: lp };
        board.publish()?;
        Ok(board)
    }

    /// Says that `pid` fills `role` (0: the role is vacant, between a death and a restart).
    pub fn assign(&mut self, role: Role, pid: u32) -> Result<(), IpcError> {
        self.roster = self.roster.with(role, pid);
        self.publish()
    }

    /// Hands the roster to processes that subscribed since the last call: iceoryx2's
    /// publisher delivers its history to a new subscriber only when it looks at its
    /// connections, so the launcher looks on every turn of its supervising loop.
    pub fn refresh(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        let _ = self.publisher.update_connections();
    }

    fn publish(&self) -> Result<(), IpcError> {
        let sample = self.publisher.loan_uninit().map_err(ice("loan"))?;
        sample.write_payload(self.roster).send().map_err(ice("send the roster"))?;
        Ok(())
    }
}

/// A receiver's reading of the roster: the newest one published by the launcher's process.
pub(super) struct RosterView<S: Flavour> {
    subscriber: Subscriber<S, Roster, ()>,
    service: ps::PortFactory<S, Roster, ()>,
    launcher: u32,
    current: std::sync::Mutex<Option<Roster>>,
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
        watch: &super::ClaimWatch<S>,
        topic: &super::Topic<T, S>,
        origin: crate::intake::Origin,
    ) {
        if self.seen.contains(&origin) {
            return;
        }
        let super::Rule::Roster(view) = &watch.rule else { return };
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

/// The name of a live node, by its id.
fn node_name<S: Flavour>(id: &UniqueNodeId) -> Option<String> {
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
