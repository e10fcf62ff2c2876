//! What the loop's iceoryx2 services can refuse, in words that say what to do.

use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::{EventCreateError, EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};

use super::flavour::{Flavour, Service};
use crate::messages::VERSION;
use crate::mode::Role;
use iceoryx2::identifiers::UniqueNodeId;

/// iceoryx2 opens a service whose limits are at least the ones asked for: a service made
/// with other limits (say, eight publishers where the loop admits two) is not ours to join.
pub(super) fn exact(service: &str, same: bool, found: impl FnOnce() -> String) -> Result<(), IpcError> {
    if same {
        Ok(())
    } else {
        Err(IpcError::Mismatch { service: service.to_string(), detail: found(), version: VERSION })
    }
}

/// Why the loop's services could not be used.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// The namespace cannot prefix a service name.
    #[error("invalid namespace '{0}': use letters, digits, '-', '_' (at most 64)")]
    Namespace(String),
    /// A service exists with another payload type or settings.
    #[error(
        "service '{service}' exists with another message layout or settings ({detail}): \
         it was made by another omnifuzz version (the processes of one loop must be built from the same one, layout v{version}), \
         or by some other process with settings of its own"
    )]
    Mismatch {
        /// The service.
        service: String,
        /// iceoryx2's reason.
        detail: String,
        /// This build's layout version.
        version: u32,
    },
    /// The launcher found the namespace in use before it started anything: a service of it
    /// exists, or a live node is named in it.
    #[error(
        "namespace '{namespace}' is already in use ({what}); held by {holders}: \
         a launched run creates every service of its namespace itself — stop that process or choose another --namespace"
    )]
    Occupied {
        /// The namespace.
        namespace: String,
        /// What was found ("service x/command exists").
        what: String,
        /// Who holds it: pid and node name of each live node found.
        holders: String,
    },
    /// A launched process found a service of its namespace missing: the launcher makes them
    /// all before it starts anyone.
    #[error("service '{service}' does not exist: the launcher that started this process creates it first")]
    Missing {
        /// The service.
        service: String,
    },
    /// Another process holds the role.
    #[error("another {role} is already running in namespace '{namespace}': one loop has one {role}")]
    RoleTaken {
        /// The role.
        role: Role,
        /// The namespace.
        namespace: String,
    },
    /// Every tap slot of a service is taken.
    #[error(
        "service '{service}' already has {limit} taps (omnifuzz echo, omnifuzz view): a loop admits {limit} at once, beside its own ports; stop one"
    )]
    TapsFull {
        /// The service.
        service: String,
        /// Taps admitted.
        limit: usize,
    },
    /// A port limit of a service is reached: something else holds the slots.
    #[error(
        "{what}: no room left ({detail}): a loop's services admit a fixed number of ports, and other processes hold them — a leftover or hand-started process of this namespace, or a squatter; stop it or choose another --namespace"
    )]
    Full {
        /// What was being done.
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// iceoryx2 refused an operation.
    #[error("iceoryx2: {what}: {detail}")]
    Iceoryx {
        /// What was being done ("node", "service x/sensor", "send").
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// A signal ended a wait on the loop's ports: one of iceoryx2's own (its retry sleeps,
    /// on a service another process is creating, say, are not restarted after a signal
    /// handler), or a driver's wait for its peers. A SIGTERM during start-up surfaces
    /// here: a driver that was asked to stop reads it as the stop
    /// ([`IpcError::is_interrupted`]), not as a failure.
    #[error("{what}: interrupted by a signal ({detail})")]
    Interrupted {
        /// What was being done.
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// Waiting on the listeners failed.
    #[error("poll: {0}")]
    Poll(rustix::io::Errno),
}

impl IpcError {
    /// Whether a signal ended the operation (see [`IpcError::Interrupted`]).
    pub fn is_interrupted(&self) -> bool {
        matches!(self, IpcError::Interrupted { .. })
    }
}

pub(super) fn ice<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> IpcError {
    let what = what.into();
    move |e| {
        let detail = format!("{e:?}");
        // iceoryx2 has one error enum per operation, each with its own variant for this
        // (`Interrupt`, `InterruptSignal`, `InterruptedBySignal`), nested in the enum of
        // the operation around it: the name is what they share.
        if detail.contains("Interrupt") {
            IpcError::Interrupted { what, detail }
        } else if detail.contains("ExceedsMax") {
            // `ExceedsMaxSupportedSubscribers`, `ExceedsMaxNumberOfNodes`, … likewise.
            IpcError::Full { what, detail }
        } else {
            IpcError::Iceoryx { what, detail }
        }
    }
}

pub(super) fn pubsub_error(service: &str, e: PublishSubscribeOpenOrCreateError) -> IpcError {
    use PublishSubscribeOpenError as O;
    match e {
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
            o @ (O::IncompatibleTypes
            | O::IncompatibleMessagingPattern
            | O::IncompatibleAttributes
            | O::IncompatibleOverflowBehavior
            | O::DoesNotSupportRequestedMinBufferSize
            | O::DoesNotSupportRequestedMinHistorySize
            | O::DoesNotSupportRequestedMinSubscriberBorrowedSamples
            | O::DoesNotSupportRequestedAmountOfPublishers
            | O::DoesNotSupportRequestedAmountOfSubscribers
            | O::VersionMismatch),
        ) => IpcError::Mismatch { service: service.to_string(), detail: format!("{o:?}"), version: VERSION },
        other => ice(format!("service {service}"))(other),
    }
}

pub(super) fn pubsub_open_error(service: &str, e: PublishSubscribeOpenError) -> IpcError {
    match e {
        PublishSubscribeOpenError::DoesNotExist => IpcError::Missing { service: service.to_string() },
        o => pubsub_error(service, PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(o)),
    }
}

pub(super) fn pubsub_create_error(
    namespace: &str,
    service: &str,
    e: PublishSubscribeCreateError,
) -> IpcError {
    match e {
        PublishSubscribeCreateError::AlreadyExists
        | PublishSubscribeCreateError::IsBeingCreatedByAnotherInstance => {
            occupied(namespace, format!("service {service} exists"))
        }
        other => ice(format!("service {service}"))(other),
    }
}

pub(super) fn event_open_error(service: &str, e: EventOpenError) -> IpcError {
    match e {
        EventOpenError::DoesNotExist => IpcError::Missing { service: service.to_string() },
        o => event_error(service, EventOpenOrCreateError::EventOpenError(o)),
    }
}

pub(super) fn event_create_error(namespace: &str, service: &str, e: EventCreateError) -> IpcError {
    match e {
        EventCreateError::AlreadyExists | EventCreateError::IsBeingCreatedByAnotherInstance => {
            occupied(namespace, format!("service {service} exists"))
        }
        other => ice(format!("service {service}"))(other),
    }
}

pub(super) fn event_error(service: &str, e: EventOpenOrCreateError) -> IpcError {
    use EventOpenError as O;
    match e {
        EventOpenOrCreateError::EventOpenError(
            o @ (O::IncompatibleMessagingPattern
            | O::IncompatibleAttributes
            | O::DoesNotSupportRequestedAmountOfNotifiers
            | O::DoesNotSupportRequestedAmountOfListeners),
        ) => IpcError::Mismatch { service: service.to_string(), detail: format!("{o:?}"), version: VERSION },
        other => ice(format!("service {service}"))(other),
    }
}

/// The pid of the process that created a node, as iceoryx2 recorded it in the node's id.
pub(super) fn node_pid<S: Flavour>(id: &UniqueNodeId) -> Option<u32> {
    id.pid::<S>().ok().and_then(|p| u32::try_from(p.value()).ok())
}

/// Who is in `namespace` now: every live node named in it or attached to one of its
/// services, as "pid P (node N)", for an error that names them.
pub(super) fn holders(namespace: &str) -> Vec<String> {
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
