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
