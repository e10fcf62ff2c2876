//! A namespace's loop: every topic and claim service of it, opened or created ([`Loop`]),
//! and the taps' admission ([`TapLock`]).

use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe as ps;

use super::flavour::{Flavour, Service};
use super::trust::RosterView;
use super::{claim::*, error::*, service::*, topic::*};
use crate::messages::{ObstacleEstimate, SensorFrame, WheelCommand};
use crate::mode::Role;
use crate::roster::Trust;

/// One process's view of a loop: its node and the three topics of the namespace.
pub struct Loop<S: Flavour = Service> {
    /// The namespace every service name starts with.
    pub namespace: String,
    pub(super) node: Node<S>,
    pub(super) trust: Trust,
    // One reading of the roster per process (launched), shared by every watch: a new
    // subscriber gets the roster only once the launcher next looks at its connections.
    pub(super) roster: Option<std::sync::Arc<RosterView<S>>>,
    /// Plant → estimator and controller.
    pub sensor: Topic<SensorFrame, S>,
    /// Estimator → controller.
    pub estimate: Topic<ObstacleEstimate, S>,
    /// Controller → plant.
    pub command: Topic<WheelCommand, S>,
}

impl Loop {
    /// Creates this process's node (named `<ns>.<name>`) and opens (or creates) the
    /// services, for a process started by hand ([`Trust::FirstClaim`]). Stale resources of
    /// dead nodes are cleaned first, so a restart after a crash needs no manual cleanup.
    pub fn open(namespace: &str, name: &str) -> Result<Loop, IpcError> {
        Loop::open_as(namespace, name, Trust::FirstClaim)
    }
}

impl<S: Flavour> Loop<S> {
    /// [`Loop::open`] in any service flavour (e.g. [`super::flavour::ThreadsafeService`]) under `trust`: a
    /// process a launcher started opens the services the launcher made (a missing one is
    /// an error) and believes the launcher's roster.
    pub fn open_as(namespace: &str, name: &str, trust: Trust) -> Result<Loop<S>, IpcError> {
        check_namespace(namespace)?;
        cleanup_dead_nodes();
        let node = node_of(namespace, name)?;
        let access = match trust {
            Trust::Roster { .. } => Access::Open,
            Trust::FirstClaim => Access::OpenOrCreate,
        };
        Loop::on_node(node, namespace, trust, access)
    }

    pub(super) fn on_node(
        node: Node<S>,
        namespace: &str,
        trust: Trust,
        access: Access,
    ) -> Result<Loop<S>, IpcError> {
        let roster = match (trust, access) {
            (Trust::Roster { launcher }, Access::Open) => {
                Some(std::sync::Arc::new(RosterView::open(&node, namespace, launcher)?))
            }
            _ => None,
        };
        Ok(Loop {
            roster,
            namespace: namespace.to_string(),
            sensor: Topic::open(&node, namespace, "sensor", access)?,
            estimate: Topic::open(&node, namespace, "estimate", access)?,
            command: Topic::open(&node, namespace, "command", access)?,
            trust,
            node,
        })
    }

    fn claim_service(&self, role: Role) -> Result<ps::PortFactory<S, ClaimRecord, ()>, IpcError> {
        let name = format!("{}/{role}.claim", self.namespace);
        let service = self
            .node
            .service_builder(&service_name(&name)?)
            .publish_subscribe::<ClaimRecord>()
            .max_publishers(1)
            .max_subscribers(1)
            .history_size(0)
            .open_or_create()
            .map_err(|e| pubsub_error(&name, e))?;
        // A claim service made to admit more than one publisher would admit a second
        // claimant: iceoryx2 opens it all the same (its limits are minimums).
        let c = service.static_config();
        exact(&name, c.max_publishers() == 1 && c.max_subscribers() == 1, || {
            format!("{} publishers, {} subscribers", c.max_publishers(), c.max_subscribers())
        })?;
        Ok(service)
    }

    /// Claims `role` in this namespace for this process's node: a second plant (or
    /// estimator, or controller) is refused with [`IpcError::RoleTaken`], and receivers
    /// that [`watch`](Loop::watch) the role by the claims believe the publishers this node
    /// creates. In a launched run the launcher's roster, not the claim, says who fills the
    /// role: the claim is still taken for programs that read claims (the Python example),
    /// and one an outsider took first changes nothing here.
    pub fn claim(&self, role: Role) -> Result<RoleClaim<S>, IpcError> {
        let taken = self.claim_service(role).and_then(|service| {
            let claimant = service
                .publisher_builder()
                .create()
                .map_err(|_| IpcError::RoleTaken { role, namespace: self.namespace.clone() })?;
            Ok((claimant, service))
        });
        match (taken, self.trust) {
            (Ok(held), _) => Ok(RoleClaim { _held: Some(held) }),
            (Err(_), Trust::Roster { .. }) => Ok(RoleClaim { _held: None }),
            (Err(e), Trust::FirstClaim) => Err(e),
        }
    }

    /// Follows who fills `role`.
    pub fn watch(&self, role: Role) -> Result<ClaimWatch<S>, IpcError> {
        let rule = match &self.roster {
            Some(view) => Rule::Roster(std::sync::Arc::clone(view)),
            None => Rule::FirstClaim(self.claim_service(role)?),
        };
        Ok(ClaimWatch { role, namespace: self.namespace.clone(), rule })
    }

    /// Whether some process fills `role` (without claiming it).
    pub fn role_claimed(&self, role: Role) -> bool {
        self.watch(role).is_ok_and(|w| w.held())
    }

    /// Whether a live process fills `role` in this namespace ([`ClaimWatch::alive`]).
    pub fn role_alive(&self, role: Role) -> bool {
        self.watch(role).is_ok_and(|w| w.alive())
    }

    /// Whether the other two processes are attached: the estimator and the controller
    /// fill their roles and have subscribed to what they receive and publish what they
    /// send. Port counts alone can be met by anyone — a `--rogue` publisher's ports made
    /// the plant start before the estimator subscribed, and frame 0 was lost — so the roles
    /// come first: by hand, the claims (each process claims once its ports exist); launched,
    /// the ports themselves must belong to the processes the roster names.
    pub fn peers_connected(&self) -> bool {
        let (Ok(estimator), Ok(controller)) = (self.watch(Role::Estimator), self.watch(Role::Controller))
        else {
            return false;
        };
        if !(estimator.held() && controller.held()) {
            return false;
        }
        match self.trust {
            Trust::Roster { .. } => {
                estimator.listens(&self.sensor)
                    && controller.listens(&self.sensor)
                    && controller.listens(&self.estimate)
                    && estimator.owner(&self.estimate).is_some()
                    && controller.owner(&self.command).is_some()
            }
            // A bridge subscribes with one node and claims with another: counts, then.
            Trust::FirstClaim => {
                self.sensor.subscribers() >= 2
                    && self.estimate.publishers() >= 1
                    && self.estimate.subscribers() >= 1
                    && self.command.publishers() >= 1
                    && self.sensor.listeners() >= 1
                    && self.estimate.listeners() >= 1
            }
        }
    }
}

impl Loop {
    /// A tap's view of the loop in `namespace`: the services the loop made, opened, never
    /// created ([`IpcError::Missing`] while there is no loop yet), on a node named outside
    /// the namespace (`tap-<pid>.<ns>`) — so a tap started before a run neither makes the
    /// launcher find the namespace in use nor holds services it would have to create.
    pub fn open_tap(namespace: &str) -> Result<Loop, IpcError> {
        check_namespace(namespace)?;
        cleanup_dead_nodes();
        let node_name: NodeName = format!("tap-{}.{namespace}", std::process::id())
            .as_str()
            .try_into()
            .map_err(ice("node name"))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Service>()
            .map_err(ice("node"))?;
        Loop::on_node(node, namespace, Trust::FirstClaim, Access::Open)
    }
}

/// Whether a loop's services exist in `namespace` now (its sensor stream), looked up
/// without opening anything: a tap that has let go of a loop waits on this for the
/// services to be gone before it waits for the next loop — reopening them meanwhile would
/// keep them alive and make the next run find its namespace in use.
pub fn loop_exists(namespace: &str) -> bool {
    let Ok(name) = service_name(&format!("{namespace}/sensor")) else { return false };
    <Service as iceoryx2::service::Service>::does_exist(
        &name,
        iceoryx2::config::Config::global_config(),
        iceoryx2::service::messaging_pattern::MessagingPattern::PublishSubscribe,
    )
    .unwrap_or(false)
}

/// Taps of one namespace counting their slots one at a time ([`Topic::tap_inbox`]): the
/// lock of `/tmp/omnifuzz-<ns>.taps.lock`, held while a tap takes its ports.
pub struct TapLock(#[allow(dead_code)] crate::lockfile::LockFile);

impl TapLock {
    /// Takes it (waiting for another tap that holds it).
    pub fn take(namespace: &str) -> std::io::Result<TapLock> {
        let path = std::path::PathBuf::from(format!("/tmp/omnifuzz-{namespace}.taps.lock"));
        let held = crate::lockfile::LockFile::take(&path, true)?;
        Ok(TapLock(held.expect("a blocking take returns the lock")))
    }
}
