//! What a long-running command shows while it works: a heartbeat every 10 s, and the tail
//! of a child's log when it fails.
//!
//! ```
//! let dir = std::env::temp_dir().join(format!("omnifuzz-tail-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! std::fs::write(dir.join("x.log"), "a\nb\nc\n")?;
//! assert_eq!(omnifuzz_launcher::progress::tail(&dir.join("x.log"), 2), "b\nc");
//! # std::fs::remove_dir_all(dir)?;
//! # Ok::<(), std::io::Error>(())
//! ```

use std::io::Write as _;
use std::path::Path;
use std::time::Instant;

/// Writes a line of progress or warning to stderr, like `eprintln!` but never panicking:
/// a terminal that went away (SIGHUP) must not abort a run that is writing its results.
pub fn note(line: std::fmt::Arguments<'_>) {
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

/// [`note`] with `format!` arguments.
#[macro_export]
macro_rules! note {
    ($($t:tt)*) => {
        $crate::progress::note(format_args!($($t)*))
    };
}

/// The last `lines` lines of a child's log, without iceoryx2's config-file notice.
pub fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let v: Vec<&str> = text.lines().filter(|l| !l.contains("No config file was loaded")).collect();
    v[v.len().saturating_sub(lines)..].join("\n")
}

/// Prints "N s…" every 10 s of a long wait, so a user sees the run is alive.
pub struct Progress {
    started: Instant,
    last: u64,
    indent: &'static str,
}

impl Progress {
    /// A heartbeat indented by `indent`, counting from now.
    pub fn new(indent: &'static str) -> Progress {
        Progress { started: Instant::now(), last: 0, indent }
    }

    /// Prints the heartbeat if 10 s have passed since the last one.
    pub fn tick(&mut self) {
        let secs = self.started.elapsed().as_secs();
        if secs >= self.last + 10 {
            self.last = secs;
            if secs > 0 {
                note(format_args!("{}{secs} s…", self.indent));
            }
        }
    }
}
