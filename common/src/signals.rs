//! SIGINT, SIGTERM and SIGHUP as a flag: a process's loop checks it between waits (a signal
//! also ends a `ppoll` early), finishes its cycle, and shuts down cleanly, so its iceoryx2
//! ports are released and no shared memory is left behind — also when its terminal closes
//! (SIGHUP) or its launcher dies (the parent-death signal is SIGTERM).
//!
//! The flag remembers which signal came, so a process can exit as the shell convention
//! says (`128 + signal`): a process stopped by a signal has not finished its run, and a
//! supervisor must be able to tell the two apart.
//!
//! ```
//! use omnifuzz_common::signals::Termination;
//! let t = Termination::install()?;
//! assert!(!t.requested() && t.signal().is_none());
//! assert_eq!(Termination::exit_code(None), 0);
//! assert_eq!(Termination::exit_code(Some(15)), 143);
//! # Ok::<(), std::io::Error>(())
//! ```

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::ipc::IpcError;

/// The signals that ask a process to stop.
const STOP_SIGNALS: [i32; 3] =
    [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM, signal_hook::consts::SIGHUP];

/// A flag that is set (to the signal's number) on SIGINT, SIGTERM or SIGHUP.
#[derive(Clone)]
pub struct Termination(Arc<AtomicUsize>);

impl Termination {
    /// Installs the handlers.
    pub fn install() -> std::io::Result<Termination> {
        let flag = Arc::new(AtomicUsize::new(0));
        for sig in STOP_SIGNALS {
            signal_hook::flag::register_usize(sig, flag.clone(), sig as usize)?;
        }
        Ok(Termination(flag))
    }

    /// Whether a stop was asked for.
    pub fn requested(&self) -> bool {
        self.0.load(Ordering::Relaxed) != 0
    }

    /// The signal that asked for it, if one did.
    pub fn signal(&self) -> Option<i32> {
        match self.0.load(Ordering::Relaxed) {
            0 => None,
            s => Some(s as i32),
        }
    }

    /// Whether the error whose causes `chain` lists is this stop, not a failure: a stop was
    /// asked for, and its signal ended one of iceoryx2's waits on the way
    /// ([`IpcError::Interrupted`]) — a SIGTERM while the ports are being opened, say. A
    /// driver then exits as stopped (`128 + signal`), as it would have a moment later.
    ///
    /// ```
    /// # use omnifuzz_common::signals::Termination;
    /// let e = anyhow::anyhow!("a refusal");
    /// assert!(!Termination::asked(15).explains(e.chain()), "not an interrupted wait");
    /// ```
    pub fn explains<'a>(
        &self,
        mut chain: impl Iterator<Item = &'a (dyn std::error::Error + 'static)>,
    ) -> bool {
        self.requested() && chain.any(|e| e.downcast_ref::<IpcError>().is_some_and(IpcError::is_interrupted))
    }

    /// A flag already set by `signal` (a signal number, > 0), with no handler behind it: a
    /// stop asked for by other means than a signal (and a test's).
    pub fn asked(signal: i32) -> Termination {
        Termination(Arc::new(AtomicUsize::new(signal.max(1) as usize)))
    }

    /// Lets writes past a file-size limit (`ulimit -f`) fail with an error instead of
    /// killing the process with SIGXFSZ: a log that cannot grow is reported, naming the
    /// file, like a full disk.
    pub fn survive_file_size_limit() -> std::io::Result<()> {
        let ignored = Arc::new(AtomicUsize::new(0));
        signal_hook::flag::register_usize(signal_hook::consts::SIGXFSZ, ignored, 1).map(|_| ())
    }

    /// The exit code of a process that finished (`None`: 0) or was stopped by a signal
    /// (`128 + signal`).
    pub fn exit_code(signal: Option<i32>) -> u8 {
        signal.map_or(0, |s| (128 + s).clamp(0, 255) as u8)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn interrupted() -> anyhow::Error {
        let e = IpcError::Interrupted { what: "service x/plant.claim".into(), detail: "Interrupt".into() };
        anyhow::Error::new(e).context("the estimator cannot open its ports")
    }

    #[test]
    fn an_interrupted_wait_is_the_stop_only_when_a_stop_was_asked_for() {
        assert!(Termination::asked(15).explains(interrupted().chain()), "found beneath the context");
        let not_asked = Termination(Arc::new(AtomicUsize::new(0)));
        assert!(!not_asked.explains(interrupted().chain()), "a signal we do not stop on: a failure");
        let refused = IpcError::Iceoryx { what: "node".into(), detail: "InsufficientPermissions".into() };
        assert!(!Termination::asked(15).explains(anyhow::Error::new(refused).chain()), "a failure");
        assert_eq!(Termination::exit_code(Termination::asked(15).signal()), 143);
    }
}
