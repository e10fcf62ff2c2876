//! Sleeping on the loop's inputs with a nanosecond deadline ([`wait`]).

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;

use super::error::*;
use super::flavour::Service;

/// Something a process can sleep on: a listener, and a cheap test for pending input.
pub trait Wakeable {
    /// The event listener that wakes it.
    fn listener(&self) -> &Listener<Service>;
    /// Whether input is waiting (a lost connection counts as "look").
    fn ready(&self) -> bool;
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
pub(super) const MAX_WAIT: usize = 4;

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

pub(super) fn wait_for_events(inputs: &[&dyn Wakeable], deadline_ns: u64) -> Result<bool, IpcError> {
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
