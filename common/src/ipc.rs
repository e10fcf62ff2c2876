//! The loop's iceoryx2 services: names, limits, and an event-driven wait with a
//! nanosecond deadline.
//!
//! Every service name starts with the loop's namespace, so several loops (and tests) run
//! side by side: `<ns>/sensor`, `<ns>/estimate`, `<ns>/command` carry the messages of
//! [`crate::messages`] (publish–subscribe), and `<ns>/sensor.event`, `<ns>/estimate.event`,
//! `<ns>/command.event` wake the receiver of each hop (event services).
//!
//! Waiting: `WaitSet` timeouts go through epoll and are rounded up to whole milliseconds,
//! and a listener's own timed wait uses a socket receive timeout (jiffies). Neither can
//! hold a sub-millisecond deadline, so [`wait_for_event`] polls the listener's file
//! descriptor with `ppoll`, whose timeout is a high-resolution timer.
//!
//! ```no_run
//! use omnifuzz_common::ipc::Loop;
//! let lp = Loop::open("demo", "estimator").unwrap();
//! let sensor = lp.sensor_subscriber().unwrap();
//! ```

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event as ev, publish_subscribe as ps};

use crate::messages::{ObstacleEstimate, SensorFrame, WheelCommand};

pub type Service = ipc::Service;

/// How many unread messages a subscriber keeps. A receiver that falls this far behind
/// loses the oldest: the loop is about the newest state, and a lockstep receiver never
/// has more than one waiting.
pub const SUBSCRIBER_BUFFER: usize = 64;

/// Why the loop's services could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    #[error("invalid namespace '{0}': use letters, digits, '-', '_' (at most 64)")]
    Namespace(String),
    #[error("iceoryx2: {0}")]
    Iceoryx(String),
    #[error(
        "service '{service}' exists with another message layout or settings ({detail}): \
         the processes of one loop must be built from the same omnifuzz version (layout v{version})"
    )]
    Mismatch { service: String, detail: String, version: u32 },
    #[error("another {role} is already running in namespace '{namespace}': one loop has one {role}")]
    RoleTaken { role: String, namespace: String },
}

/// Proof that this process is the only one of its role in the namespace; held for the
/// process's life (the OS releases it if the process dies, and the next start cleans it).
pub struct RoleClaim {
    _publisher: Publisher<Service, u64, ()>,
    _service: ps::PortFactory<Service, u64, ()>,
}

fn ice<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> IpcError {
    move |e| IpcError::Iceoryx(format!("{what}: {e:?}"))
}

/// An opening error, made explicit when it is a layout or settings mismatch (a binary of
/// another version on the same namespace).
fn mismatch(service: &str, detail: String) -> IpcError {
    if detail.contains("Incompatible") || detail.contains("DoesNotSupport") {
        IpcError::Mismatch { service: service.to_string(), detail, version: crate::messages::VERSION }
    } else {
        IpcError::Iceoryx(format!("service {service}: {detail}"))
    }
}

/// One process's view of a loop: its node and the services of the namespace.
pub struct Loop {
    pub namespace: String,
    pub node: Node<Service>,
    sensor: ps::PortFactory<Service, SensorFrame, ()>,
    estimate: ps::PortFactory<Service, ObstacleEstimate, ()>,
    command: ps::PortFactory<Service, WheelCommand, ()>,
    sensor_ev: ev::PortFactory<Service>,
    estimate_ev: ev::PortFactory<Service>,
    command_ev: ev::PortFactory<Service>,
}

/// Checks a namespace for use as a service-name prefix.
pub fn check_namespace(ns: &str) -> Result<(), IpcError> {
    let ok = !ns.is_empty()
        && ns.len() <= 64
        && ns.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok { Ok(()) } else { Err(IpcError::Namespace(ns.to_string())) }
}

impl Loop {
    /// Creates this process's node (named `role`) and opens (or creates) the services.
    /// Stale resources of dead nodes are cleaned first, so a restart after a crash needs
    /// no manual cleanup.
    pub fn open(namespace: &str, role: &str) -> Result<Loop, IpcError> {
        check_namespace(namespace)?;
        cleanup_dead_nodes();
        let name: NodeName = format!("{namespace}.{role}").as_str().try_into().map_err(ice("node name"))?;
        let node = NodeBuilder::new()
            .name(&name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Service>()
            .map_err(ice("node"))?;
        let svc = |suffix: &str| -> Result<ServiceName, IpcError> {
            format!("{namespace}/{suffix}").as_str().try_into().map_err(ice("service name"))
        };
        macro_rules! pubsub {
            ($t:ty, $name:expr) => {
                node.service_builder(&svc($name)?)
                    .publish_subscribe::<$t>()
                    .max_publishers(2)
                    .max_subscribers(4)
                    .history_size(0)
                    .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
                    .enable_safe_overflow(true)
                    .open_or_create()
                    .map_err(|e| mismatch(&format!("{namespace}/{}", $name), format!("{e:?}")))?
            };
        }
        macro_rules! event {
            ($name:expr) => {
                node.service_builder(&svc($name)?)
                    .event()
                    .max_notifiers(4)
                    .max_listeners(4)
                    .open_or_create()
                    .map_err(ice(concat!("service ", $name)))?
            };
        }
        Ok(Loop {
            namespace: namespace.to_string(),
            sensor: pubsub!(SensorFrame, "sensor"),
            estimate: pubsub!(ObstacleEstimate, "estimate"),
            command: pubsub!(WheelCommand, "command"),
            sensor_ev: event!("sensor.event"),
            estimate_ev: event!("estimate.event"),
            command_ev: event!("command.event"),
            node,
        })
    }

    /// Claims `role` in this namespace: a single-publisher service `<ns>/<role>.claim`,
    /// so a second plant (or estimator, or controller) is refused with a clear error
    /// instead of driving the same loop.
    pub fn claim_role(&self, role: &str) -> Result<RoleClaim, IpcError> {
        let name: ServiceName =
            format!("{}/{role}.claim", self.namespace).as_str().try_into().map_err(ice("service name"))?;
        let service = self
            .node
            .service_builder(&name)
            .publish_subscribe::<u64>()
            .max_publishers(1)
            .max_subscribers(1)
            .open_or_create()
            .map_err(ice("claim service"))?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|_| IpcError::RoleTaken { role: role.to_string(), namespace: self.namespace.clone() })?;
        Ok(RoleClaim { _publisher: publisher, _service: service })
    }

    /// Whether some process holds the claim on `role` (without claiming it).
    pub fn role_claimed(&self, role: &str) -> bool {
        let name: Result<ServiceName, _> = format!("{}/{role}.claim", self.namespace).as_str().try_into();
        let Ok(name) = name else { return false };
        self.node
            .service_builder(&name)
            .publish_subscribe::<u64>()
            .max_publishers(1)
            .max_subscribers(1)
            .open_or_create()
            .is_ok_and(|s| s.dynamic_config().number_of_publishers() > 0)
    }

    pub fn sensor_publisher(&self) -> Result<Publisher<Service, SensorFrame, ()>, IpcError> {
        self.sensor.publisher_builder().create().map_err(ice("sensor publisher"))
    }
    pub fn sensor_subscriber(&self) -> Result<Subscriber<Service, SensorFrame, ()>, IpcError> {
        self.sensor.subscriber_builder().create().map_err(ice("sensor subscriber"))
    }
    pub fn estimate_publisher(&self) -> Result<Publisher<Service, ObstacleEstimate, ()>, IpcError> {
        self.estimate.publisher_builder().create().map_err(ice("estimate publisher"))
    }
    pub fn estimate_subscriber(&self) -> Result<Subscriber<Service, ObstacleEstimate, ()>, IpcError> {
        self.estimate.subscriber_builder().create().map_err(ice("estimate subscriber"))
    }
    pub fn command_publisher(&self) -> Result<Publisher<Service, WheelCommand, ()>, IpcError> {
        self.command.publisher_builder().create().map_err(ice("command publisher"))
    }
    pub fn command_subscriber(&self) -> Result<Subscriber<Service, WheelCommand, ()>, IpcError> {
        self.command.subscriber_builder().create().map_err(ice("command subscriber"))
    }
    pub fn sensor_notifier(&self) -> Result<Notifier<Service>, IpcError> {
        self.sensor_ev.notifier_builder().create().map_err(ice("sensor notifier"))
    }
    pub fn sensor_listener(&self) -> Result<Listener<Service>, IpcError> {
        self.sensor_ev.listener_builder().create().map_err(ice("sensor listener"))
    }
    pub fn estimate_notifier(&self) -> Result<Notifier<Service>, IpcError> {
        self.estimate_ev.notifier_builder().create().map_err(ice("estimate notifier"))
    }
    pub fn estimate_listener(&self) -> Result<Listener<Service>, IpcError> {
        self.estimate_ev.listener_builder().create().map_err(ice("estimate listener"))
    }
    pub fn command_notifier(&self) -> Result<Notifier<Service>, IpcError> {
        self.command_ev.notifier_builder().create().map_err(ice("command notifier"))
    }
    pub fn command_listener(&self) -> Result<Listener<Service>, IpcError> {
        self.command_ev.listener_builder().create().map_err(ice("command listener"))
    }

    /// Whether the other two processes are attached: the sensor stream has its two
    /// subscribers, and estimate and command have their publishers.
    pub fn peers_connected(&self) -> bool {
        self.sensor.dynamic_config().number_of_subscribers() >= 2
            && self.estimate.dynamic_config().number_of_publishers() >= 1
            && self.estimate.dynamic_config().number_of_subscribers() >= 1
            && self.command.dynamic_config().number_of_publishers() >= 1
            && self.sensor_ev.dynamic_config().number_of_listeners() >= 1
            && self.estimate_ev.dynamic_config().number_of_listeners() >= 1
    }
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

/// Publishes one message: loan a slot, write the payload, send (zero-copy).
pub fn publish<T: Copy + std::fmt::Debug + ZeroCopySend>(
    publisher: &Publisher<Service, T, ()>,
    value: T,
) -> Result<(), IpcError> {
    let sample = publisher.loan_uninit().map_err(ice("loan"))?;
    sample.write_payload(value).send().map_err(ice("send"))?;
    Ok(())
}

/// Waits until `listener` has an event or CLOCK_MONOTONIC reaches `deadline_ns`; drains
/// the events and returns true if there were any. A signal ends the wait early (false).
pub fn wait_for_event(listener: &Listener<Service>, deadline_ns: u64) -> Result<bool, IpcError> {
    wait_for_any(&[listener], deadline_ns)
}

/// Like [`wait_for_event`] for several listeners: wakes on the first event of any.
pub fn wait_for_any(listeners: &[&Listener<Service>], deadline_ns: u64) -> Result<bool, IpcError> {
    use rustix::event::{PollFd, PollFlags, poll};
    const MAX: usize = 4;
    let now = crate::clock::monotonic_ns();
    if now < deadline_ns {
        // SAFETY: each descriptor belongs to its listener, which outlives this borrow;
        // poll only reads them.
        let fds: heapless::Vec<std::os::fd::BorrowedFd<'_>, MAX> = listeners
            .iter()
            .take(MAX)
            .map(|l| unsafe { std::os::fd::BorrowedFd::borrow_raw(l.file_descriptor().native_handle()) })
            .collect();
        let mut polls: heapless::Vec<PollFd<'_>, MAX> =
            fds.iter().map(|fd| PollFd::new(fd, PollFlags::IN)).collect();
        let timeout = crate::clock::timespec(deadline_ns - now);
        match poll(&mut polls, Some(&timeout)) {
            Ok(_) | Err(rustix::io::Errno::INTR) => {}
            Err(e) => return Err(IpcError::Iceoryx(format!("poll: {e}"))),
        }
    }
    let mut any = false;
    for l in listeners {
        l.try_wait(|_| any = true).map_err(ice("listener"))?;
    }
    Ok(any)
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

/// Waits, in `mode`, until `ready()` (a subscriber has a message: `has_samples`), an
/// event arrives on one of `listeners`, or CLOCK_MONOTONIC reaches `deadline_ns`.
///
/// Spinning leaves the listeners undrained: iceoryx2 sends a listener one wake-up
/// datagram per drain and skips the send while one is pending, so an undrained listener
/// costs its notifiers nothing (and a full socket is not an error).
pub fn wait_until(
    mode: WaitMode,
    listeners: &[&Listener<Service>],
    ready: impl Fn() -> bool,
    deadline_ns: u64,
) -> Result<bool, IpcError> {
    match mode {
        WaitMode::Event => wait_for_any(listeners, deadline_ns),
        WaitMode::Spin => {
            let _ = listeners;
            while !ready() && crate::clock::monotonic_ns() < deadline_ns {
                std::hint::spin_loop();
            }
            Ok(ready())
        }
    }
}

/// Whether a subscriber has a message waiting (a lost connection counts as "look").
pub fn has_samples<T: std::fmt::Debug + ZeroCopySend>(s: &Subscriber<Service, T, ()>) -> bool {
    s.has_samples().unwrap_or(true)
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

impl Loop {
    /// Subscribers currently attached to the sensor stream (for start-up checks).
    pub fn sensor_subscribers(&self) -> usize {
        self.sensor.dynamic_config().number_of_subscribers()
    }

    /// Listeners currently attached to the sensor event.
    pub fn sensor_listeners(&self) -> usize {
        self.sensor_ev.dynamic_config().number_of_listeners()
    }
}
