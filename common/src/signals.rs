//! SIGINT/SIGTERM as a flag: a process's loop checks it between waits (a signal also ends
//! a `ppoll` early), finishes its cycle, and shuts down cleanly, so its iceoryx2 ports are
//! released and no shared memory is left behind.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A flag that turns true on SIGINT or SIGTERM.
#[derive(Clone)]
pub struct Termination(Arc<AtomicBool>);

impl Termination {
    /// Installs the handlers (idempotent per flag).
    pub fn install() -> std::io::Result<Termination> {
        let flag = Arc::new(AtomicBool::new(false));
        signal_hook::flag::register(signal_hook::consts::SIGINT, flag.clone())?;
        signal_hook::flag::register(signal_hook::consts::SIGTERM, flag.clone())?;
        Ok(Termination(flag))
    }

    /// Whether a stop was asked for.
    pub fn requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}
