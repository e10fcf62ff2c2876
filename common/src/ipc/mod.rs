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
//! Each process first claims its [`crate::mode::Role`] ([`Loop::claim`]): it holds the one publisher of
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

mod board;
mod census;
mod claim;
mod contest;
mod error;
mod flavour;
mod loops;
mod service;
mod topic;
mod trust;
mod wait;

pub use board::RosterBoard;
pub use census::{NamespaceCensus, census};
pub use claim::*;
pub use contest::Contesters;
pub use error::*;
pub use flavour::*;
pub use loops::*;
pub use service::*;
pub use topic::*;
pub use trust::parent_of;
pub use wait::*;

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::service::builder::event::{EventCreateError, EventOpenOrCreateError};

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
