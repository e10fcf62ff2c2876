//! One message type's services — publish–subscribe and the event that wakes its
//! receiver — and the ports a process gets of them: [`Outbox`], [`Inbox`].

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event as ev, publish_subscribe as ps};

use super::flavour::{Flavour, Service};
use super::{error::*, service::*, wait::*};
use crate::intake::Origin;
use crate::messages::LoopMessage;

/// One message type's services: its publish–subscribe stream and its wake-up event.
pub struct Topic<T: LoopMessage + ZeroCopySend, S: Flavour = Service> {
    pub(super) name: String,
    pub(super) data: ps::PortFactory<S, T, ()>,
    pub(super) event: ev::PortFactory<S>,
}

impl<T: LoopMessage + ZeroCopySend, S: Flavour> Topic<T, S> {
    pub(super) fn open(
        node: &Node<S>,
        namespace: &str,
        suffix: &str,
        access: Access,
    ) -> Result<Topic<T, S>, IpcError> {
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
    /// may start at once count under one lock (`TapLock`).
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
    pub(super) publisher: Publisher<S, T, ()>,
    pub(super) notifier: Notifier<S>,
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
    pub(super) subscriber: Subscriber<S, T, ()>,
    pub(super) listener: Listener<S>,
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
impl<T: LoopMessage + ZeroCopySend> Wakeable for Inbox<T> {
    fn listener(&self) -> &Listener<Service> {
        &self.listener
    }
    fn ready(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(true)
    }
}
