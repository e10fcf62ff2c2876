//! The loop's iceoryx2 services: names, limits, typed ports, the role claims, and an
//! event-driven wait with a nanosecond deadline.
//!
//! Every service name starts with the loop's namespace, so several loops (and tests) run
//! side by side. Each message type has one [`Topic`]: a publish–subscribe service
//! (`<ns>/sensor`, `<ns>/estimate`, `<ns>/command`) and the event service that wakes its
//! receiver (`<ns>/sensor.event`, …). A process gets its ports as an [`Outbox`] (publish,
//! then notify: the only way to send, so no sender forgets the wake-up) or an [`Inbox`]
//! (receive with the sender's id, and the listener to sleep on).
//!
//! Each process first claims its [`Role`] ([`Loop::claim`]): it holds the one publisher of
//! the claim service `<ns>/<role>.claim`. A second plant is refused; and receivers learn
//! from the claim which publisher is the real plant ([`ClaimWatch`]: the one its node
//! created), so a forged frame from any other publisher can be told apart.
//!
//! Waiting: `WaitSet` timeouts go through epoll and are rounded up to whole milliseconds,
//! and a listener's own timed wait uses a socket receive timeout (jiffies). Neither can
//! hold a sub-millisecond deadline, so [`wait`] polls the listeners' file descriptors with
//! `ppoll`, whose timeout is a high-resolution timer.
//!
//! ```
//! use omnifuzz_common::ipc::{Loop, WaitMode, wait};
//! use omnifuzz_common::messages::SensorFrame;
//! use omnifuzz_common::mode::Role;
//! let lp = Loop::open(&format!("doc-ipc-{}", std::process::id()), "demo")?;
//! let frames = lp.sensor.outbox()?;
//! let inbox = lp.sensor.inbox()?;
//! let claim = lp.claim(Role::Plant)?;
//! frames.send(SensorFrame { cycle: 7, ..Default::default() })?;
//! assert!(wait(WaitMode::Event, &[&inbox], u64::MAX)?);
//! let got = inbox.receive()?.expect("the frame just sent");
//! assert_eq!((got.message.cycle, got.origin), (7, frames.id()));
//! // The plant's claim names the publisher to believe.
//! assert_eq!(lp.watch(Role::Plant)?.owner(&lp.sensor), Some(frames.id()));
//! # drop((claim, inbox, frames, lp));
//! # Ok::<(), omnifuzz_common::ipc::IpcError>(())
//! ```

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::{EventCreateError, EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::{event as ev, publish_subscribe as ps};

use crate::intake::Origin;
use crate::messages::{LoopMessage, ObstacleEstimate, SensorFrame, VERSION, WheelCommand};
use crate::mode::Role;
use crate::roster::Trust;

mod trust;

use trust::RosterView;
pub use trust::{Contesters, RosterBoard, parent_of};

/// The iceoryx2 service flavour of the loop (inter-process, shared memory).
pub type Service = ipc::Service;

/// The same services with thread-safe ports, for a process that publishes from another
/// thread than the one that made the port (the bridge, from zenoh's callbacks). It differs
/// from [`Service`] only in how a port guards its own reference counts, so the two meet in
/// the same shared memory.
pub type ThreadsafeService = ipc_threadsafe::Service;

/// What [`Topic`], [`Outbox`], [`Inbox`] and [`Loop`] are generic over: an iceoryx2
/// inter-process service flavour ([`Service`] by default).
pub trait Flavour: iceoryx2::service::Service {}
impl Flavour for Service {}
impl Flavour for ThreadsafeService {}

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
const TAP_PORT: &str = "tap";

/// How a process reaches a service: the launcher creates the services of its namespace
/// (and refuses one that exists), the processes it starts open them (and fail if they do
/// not exist), a process started by hand opens or creates them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Access {
    Create,
    Open,
    OpenOrCreate,
}

/// iceoryx2 opens a service whose limits are at least the ones asked for: a service made
/// with other limits (say, eight publishers where the loop admits two) is not ours to join.
fn exact(service: &str, same: bool, found: impl FnOnce() -> String) -> Result<(), IpcError> {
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

fn ice<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> IpcError {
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

fn pubsub_error(service: &str, e: PublishSubscribeOpenOrCreateError) -> IpcError {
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

fn pubsub_open_error(service: &str, e: PublishSubscribeOpenError) -> IpcError {
    match e {
        PublishSubscribeOpenError::DoesNotExist => IpcError::Missing { service: service.to_string() },
        o => pubsub_error(service, PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(o)),
    }
}

fn pubsub_create_error(namespace: &str, service: &str, e: PublishSubscribeCreateError) -> IpcError {
    match e {
        PublishSubscribeCreateError::AlreadyExists
        | PublishSubscribeCreateError::IsBeingCreatedByAnotherInstance => {
            trust::occupied(namespace, format!("service {service} exists"))
        }
        other => ice(format!("service {service}"))(other),
    }
}

fn event_open_error(service: &str, e: EventOpenError) -> IpcError {
    match e {
        EventOpenError::DoesNotExist => IpcError::Missing { service: service.to_string() },
        o => event_error(service, EventOpenOrCreateError::EventOpenError(o)),
    }
}

fn event_create_error(namespace: &str, service: &str, e: EventCreateError) -> IpcError {
    match e {
        EventCreateError::AlreadyExists | EventCreateError::IsBeingCreatedByAnotherInstance => {
            trust::occupied(namespace, format!("service {service} exists"))
        }
        other => ice(format!("service {service}"))(other),
    }
}

fn event_error(service: &str, e: EventOpenOrCreateError) -> IpcError {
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

/// Checks a namespace for use as a service-name prefix.
pub fn check_namespace(ns: &str) -> Result<(), IpcError> {
    let ok = !ns.is_empty()
        && ns.len() <= 64
        && ns.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok { Ok(()) } else { Err(IpcError::Namespace(ns.to_string())) }
}

fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    name.try_into().map_err(ice(format!("service name {name}")))
}

/// One message type's services: its publish–subscribe stream and its wake-up event.
pub struct Topic<T: LoopMessage + ZeroCopySend, S: Flavour = Service> {
    name: String,
    data: ps::PortFactory<S, T, ()>,
    event: ev::PortFactory<S>,
}

impl<T: LoopMessage + ZeroCopySend, S: Flavour> Topic<T, S> {
    fn open(node: &Node<S>, namespace: &str, suffix: &str, access: Access) -> Result<Topic<T, S>, IpcError> {
        let name = format!("{namespace}/{suffix}");
        let data = node
            .service_builder(&service_name(&name)?)
            .publish_subscribe::<T>()
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .history_size(0)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .enable_safe_overflow(true);
        let data = match access {
            Access::OpenOrCreate => data.open_or_create().map_err(|e| pubsub_error(&name, e))?,
            Access::Open => data.open().map_err(|e| pubsub_open_error(&name, e))?,
            Access::Create => data.create().map_err(|e| pubsub_create_error(namespace, &name, e))?,
        };
        let c = data.static_config();
        exact(
            &name,
            c.max_publishers() == MAX_PUBLISHERS
                && c.max_subscribers() == MAX_SUBSCRIBERS
                && c.history_size() == 0
                && c.subscriber_max_buffer_size() == SUBSCRIBER_BUFFER,
            || {
                format!(
                    "{} publishers, {} subscribers, history {}, buffer {}",
                    c.max_publishers(),
                    c.max_subscribers(),
                    c.history_size(),
                    c.subscriber_max_buffer_size()
                )
            },
        )?;
        let event_name = format!("{name}.event");
        let event = node
            .service_builder(&service_name(&event_name)?)
            .event()
            .max_notifiers(MAX_NOTIFIERS)
            .max_listeners(MAX_LISTENERS);
        let event = match access {
            Access::OpenOrCreate => event.open_or_create().map_err(|e| event_error(&event_name, e))?,
            Access::Open => event.open().map_err(|e| event_open_error(&event_name, e))?,
            Access::Create => event.create().map_err(|e| event_create_error(namespace, &event_name, e))?,
        };
        let c = event.static_config();
        exact(&event_name, c.max_notifiers() == MAX_NOTIFIERS && c.max_listeners() == MAX_LISTENERS, || {
            format!("{} notifiers, {} listeners", c.max_notifiers(), c.max_listeners())
        })?;
        Ok(Topic { name, data, event })
    }

    /// A sending port.
    pub fn outbox(&self) -> Result<Outbox<T, S>, IpcError> {
        Ok(Outbox {
            publisher: self
                .data
                .publisher_builder()
                .create()
                .map_err(ice(format!("{} publisher", self.name)))?,
            notifier: self
                .event
                .notifier_builder()
                .create()
                .map_err(ice(format!("{} notifier", self.name)))?,
        })
    }

    /// A receiving port.
    pub fn inbox(&self) -> Result<Inbox<T, S>, IpcError> {
        Ok(Inbox {
            subscriber: self
                .data
                .subscriber_builder()
                .create()
                .map_err(ice(format!("{} subscriber", self.name)))?,
            listener: self
                .event
                .listener_builder()
                .create()
                .map_err(ice(format!("{} listener", self.name)))?,
        })
    }

    /// A tap's receiving port, in one of the [`MAX_TAPS`] slots kept for taps (its
    /// subscriber and listener named [`TAP_PORT`], which is how taps are counted): refused
    /// when they are all taken, so a tap never takes a slot of the loop's own. Taps that
    /// may start at once count under one lock ([`TapLock`]).
    pub fn tap_inbox(&self) -> Result<Inbox<T, S>, IpcError> {
        let port = PortName::new(TAP_PORT).map_err(ice("port name"))?;
        let mut taps = 0;
        self.data.dynamic_config().list_subscribers(|d| {
            taps += (d.subscriber_name == port) as usize;
            CallbackProgression::Continue
        });
        if taps >= MAX_TAPS {
            return Err(IpcError::TapsFull { service: self.name.clone(), limit: MAX_TAPS });
        }
        Ok(Inbox {
            subscriber: self
                .data
                .subscriber_builder()
                .name(&port)
                .create()
                .map_err(ice(format!("{} tap subscriber", self.name)))?,
            listener: self
                .event
                .listener_builder()
                .name(&port)
                .create()
                .map_err(ice(format!("{} tap listener", self.name)))?,
        })
    }

    /// Publishers attached now.
    pub fn publishers(&self) -> usize {
        self.data.dynamic_config().number_of_publishers()
    }

    /// Subscribers attached now.
    pub fn subscribers(&self) -> usize {
        self.data.dynamic_config().number_of_subscribers()
    }

    /// Listeners attached to the wake-up event now.
    pub fn listeners(&self) -> usize {
        self.event.dynamic_config().number_of_listeners()
    }
}

/// A sending port: a message is stamped, published zero-copy, then its receivers are
/// notified — in that order, always (a receiver woken by the event finds the message).
pub struct Outbox<T: LoopMessage + ZeroCopySend, S: Flavour = Service> {
    publisher: Publisher<S, T, ()>,
    notifier: Notifier<S>,
}

impl<T: LoopMessage + ZeroCopySend, S: Flavour> Outbox<T, S> {
    /// Stamps `message` with CLOCK_MONOTONIC (its `LoopMessage::stamp` field), publishes
    /// it and notifies.
    pub fn send(&self, mut message: T) -> Result<(), IpcError> {
        message.stamp(crate::clock::monotonic_ns());
        self.send_as_is(message)
    }

    /// Publishes and notifies without touching the stamp (a test forging a message).
    pub fn send_as_is(&self, message: T) -> Result<(), IpcError> {
        let sample = self.publisher.loan_uninit().map_err(ice("loan"))?;
        sample.write_payload(message).send().map_err(ice("send"))?;
        self.notifier.notify().map_err(ice("notify"))?;
        Ok(())
    }

    /// This publisher's system-wide id: what its samples carry as their origin.
    pub fn id(&self) -> Origin {
        Origin(self.publisher.id().value())
    }
}

/// One received message and the publisher it came from.
#[derive(Debug, Clone, Copy)]
pub struct Delivery<T> {
    /// The message, copied out of shared memory.
    pub message: T,
    /// Its publisher's id.
    pub origin: Origin,
}

/// A receiving port.
pub struct Inbox<T: LoopMessage + ZeroCopySend, S: Flavour = Service> {
    subscriber: Subscriber<S, T, ()>,
    listener: Listener<S>,
}

impl<T: LoopMessage + ZeroCopySend, S: Flavour> Inbox<T, S> {
    /// The oldest unread message, if any.
    pub fn receive(&self) -> Result<Option<Delivery<T>>, IpcError> {
        Ok(self
            .subscriber
            .receive()
            .map_err(ice("receive"))?
            .map(|s| Delivery { message: *s, origin: Origin(s.header().publisher_id().value()) }))
    }
}

/// Something a process can sleep on: a listener, and a cheap test for pending input.
pub trait Wakeable {
    /// The event listener that wakes it.
    fn listener(&self) -> &Listener<Service>;
    /// Whether input is waiting (a lost connection counts as "look").
    fn ready(&self) -> bool;
}

impl<T: LoopMessage + ZeroCopySend> Wakeable for Inbox<T> {
    fn listener(&self) -> &Listener<Service> {
        &self.listener
    }
    fn ready(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(true)
    }
}

/// The claim service's payload type (nothing is sent: holding its one publisher is the
/// claim, and the publisher's node identifies the claimant).
type ClaimRecord = u64;

/// Proof that this process is the only one of its role in the namespace; held for the
/// process's life (the OS releases it if the process dies, and the next start cleans it).
/// In a launched run the launcher's roster is that proof, and the claim may hold nothing.
pub struct RoleClaim<S: Flavour = Service> {
    _held: Option<HeldClaim<S>>,
}

/// The claim publisher and its service, held together.
type HeldClaim<S> = (Publisher<S, ClaimRecord, ()>, ps::PortFactory<S, ClaimRecord, ()>);

/// Follows who fills a role, and so which publisher of the role's topic to believe: in a
/// launched run, a publisher whose node the process the launcher started for the role
/// created ([`crate::roster`]); in a run started by hand, the one created by the node that
/// holds the role's claim.
pub struct ClaimWatch<S: Flavour = Service> {
    role: Role,
    namespace: String,
    rule: Rule<S>,
}

enum Rule<S: Flavour> {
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

/// One process's view of a loop: its node and the three topics of the namespace.
pub struct Loop<S: Flavour = Service> {
    /// The namespace every service name starts with.
    pub namespace: String,
    node: Node<S>,
    trust: Trust,
    // One reading of the roster per process (launched), shared by every watch: a new
    // subscriber gets the roster only once the launcher next looks at its connections.
    roster: Option<std::sync::Arc<RosterView<S>>>,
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
    /// [`Loop::open`] in any service flavour (e.g. [`ThreadsafeService`]) under `trust`: a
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

    fn on_node(node: Node<S>, namespace: &str, trust: Trust, access: Access) -> Result<Loop<S>, IpcError> {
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

/// This process's node in `namespace`, named `<ns>.<name>` (iceoryx2's own signal
/// handling off: the processes handle their signals themselves).
fn node_of<S: Flavour>(namespace: &str, name: &str) -> Result<Node<S>, IpcError> {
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

/// How a receiver waits for its next message.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WaitMode {
    /// Sleep on the event services (ppoll on the listeners): costs a wake-up per hop
    /// (~1 µs on the same CPU, tens of µs across vCPUs here), leaves the CPU free.
    #[default]
    Event,
    /// Busy-poll the subscribers' queues: a hop costs a cache-line transfer (~0.2 µs
    /// across CPUs), and the CPU is burnt. Only for a process with a CPU of its own, and
    /// never under SCHED_FIFO on a shared CPU (it would starve the others).
    Spin,
}

/// The most inputs one [`wait`] watches.
const MAX_WAIT: usize = 4;

/// Waits, in `mode`, until one of `inputs` has input or CLOCK_MONOTONIC reaches
/// `deadline_ns`; returns whether any had. Events drain their listeners; a signal ends
/// the wait early (false).
///
/// Spinning leaves the listeners undrained: iceoryx2 sends a listener one wake-up
/// datagram per drain and skips the send while one is pending, so an undrained listener
/// costs its notifiers nothing (and a full socket is not an error).
pub fn wait(mode: WaitMode, inputs: &[&dyn Wakeable], deadline_ns: u64) -> Result<bool, IpcError> {
    match mode {
        WaitMode::Event => wait_for_events(inputs, deadline_ns),
        WaitMode::Spin => {
            let ready = || inputs.iter().any(|i| i.ready());
            while !ready() && crate::clock::monotonic_ns() < deadline_ns {
                std::hint::spin_loop();
            }
            Ok(ready())
        }
    }
}

fn wait_for_events(inputs: &[&dyn Wakeable], deadline_ns: u64) -> Result<bool, IpcError> {
    use rustix::event::{PollFd, PollFlags, poll};
    let now = crate::clock::monotonic_ns();
    if now < deadline_ns {
        // SAFETY: each descriptor belongs to its listener, which outlives this borrow;
        // poll only reads them.
        let fds: heapless::Vec<std::os::fd::BorrowedFd<'_>, MAX_WAIT> = inputs
            .iter()
            .take(MAX_WAIT)
            .map(|i| unsafe {
                std::os::fd::BorrowedFd::borrow_raw(i.listener().file_descriptor().native_handle())
            })
            .collect();
        let mut polls: heapless::Vec<PollFd<'_>, MAX_WAIT> =
            fds.iter().map(|fd| PollFd::new(fd, PollFlags::IN)).collect();
        let timeout = crate::clock::timespec(deadline_ns - now);
        match poll(&mut polls, Some(&timeout)) {
            Ok(_) | Err(rustix::io::Errno::INTR) => {}
            Err(e) => return Err(IpcError::Poll(e)),
        }
    }
    let mut any = false;
    for i in inputs {
        i.listener().try_wait(|_| any = true).map_err(ice("listener"))?;
    }
    Ok(any)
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

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::service::builder::event::EventCreateError;

    #[test]
    fn a_wait_a_signal_ended_is_told_from_a_refusal() {
        let interrupted = event_error(
            "x/command.event",
            EventOpenOrCreateError::EventCreateError(EventCreateError::Interrupt),
        );
        assert!(interrupted.is_interrupted(), "{interrupted}");
        assert!(interrupted.to_string().contains("x/command.event"), "{interrupted}");
        let refused = event_error(
            "x/command.event",
            EventOpenOrCreateError::EventCreateError(EventCreateError::InsufficientPermissions),
        );
        assert!(!refused.is_interrupted(), "{refused}");
    }
}
