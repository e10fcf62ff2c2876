//! The `omnifuzz` command and the tools over the workspace's libraries; the launcher of a
//! loop run is its own crate, `omnifuzz_launcher`, which this one hands its drawing to
//! ([`products`]).
//!
//! `main` only parses arguments and reports errors, so everything here is callable (and
//! tested) in-process:
//!
//! * [`cli`] — the list of commands and the dispatch; [`commands`] — one module per
//!   command, owning its arguments and its `run`; [`args`] — the argument groups they
//!   share (a rig's fields as flags among them);
//! * [`sim`] — the loop in one process (the three nodes, on simulated time), and
//!   [`sim_faults`] — the launcher's random faults replayed there;
//! * [`bench`] — the timing benchmark; [`sweep`] — many scenarios × controllers;
//!   [`plan`] — test plans; [`conformance`] — a candidate process's battery;
//! * [`plot`], [`html`], [`mcap`], [`products`] — a run's figures, page and MCAP file;
//!   [`tap`], [`view`] — a running loop, passively; [`replay`], [`fis_cmd`] — the EKF
//!   and FIS tools.
//!
//! ```
//! // The paper's case A, in one process, from the built-in scenario:
//! let s = omnifuzz_launcher::catalog::load_scenario("case-a", None)?;
//! let summary = omnifuzz::sim::run(&s, |_| {})?.summary();
//! assert!(summary.min_clearance_m > 0.0);
//! # Ok::<(), anyhow::Error>(())
//! ```

#![forbid(unsafe_code)]

pub mod args;
pub mod bench;
pub mod cli;
pub mod commands;
pub mod conformance;
pub mod fis_cmd;
pub mod foxglove;
pub mod html;
pub mod mcap;
pub mod plan;
pub mod plot;
pub mod products;
pub mod replay;
pub mod sim;
pub mod sim_faults;
pub mod sweep;
pub mod tap;
pub mod view;

/// What every `omnifuzz` process sets up first: logs to stderr, filtered by `RUST_LOG`
/// (default `info`), so stdout stays machine readable for commands like `fis eval`; and
/// writes past a file-size limit reported as errors rather than killing the process.
pub fn init_process() {
    // Started from `/proc/<pid>/exe` (the launcher's own image, see `ThisExecutable`), a
    // child would be called "exe" by `ps` and `top`.
    if std::fs::read("/proc/self/comm").is_ok_and(|c| c == b"exe\n") {
        let _ = rustix::thread::set_name(c"omnifuzz");
    }
    if let Err(e) = omnifuzz_common::signals::Termination::survive_file_size_limit() {
        omnifuzz_launcher::note!(
            "warning: cannot catch SIGXFSZ ({e}): a file-size limit will kill this process"
        );
    }
    // iceoryx2's own logger would warn about the absent config file on every start.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // Colours only for a terminal: a child's stderr is its log file.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(ansi)
        .with_writer(std::io::stderr)
        .try_init();
}
