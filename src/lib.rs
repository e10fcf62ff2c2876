//! The `omnifuzz` command: the launcher and tools over the workspace's libraries.
//!
//! Each subcommand lives in a module of its own and `main` only parses arguments and
//! reports errors, so everything here is callable (and tested) in-process:
//!
//! * [`sim`] — the loop in one process (the three nodes, on simulated time);
//! * [`launcher`] — `omnifuzz run`: the three processes over iceoryx2, supervised, and
//!   [`child`], what each of them runs;
//! * [`bench`] — the timing benchmark;
//! * [`catalog`] — the built-in scenarios; [`summary`] and [`output`] — what a run
//!   writes; [`plot`] — its figures; [`replay`], [`fis_cmd`] — the EKF and FIS tools;
//! * [`cli`] — every argument definition, and the dispatch.
//!
//! ```
//! // The paper's case A, in one process, from the built-in scenario:
//! let s = omnifuzz::catalog::load_scenario("case-a", None)?;
//! let summary = omnifuzz::sim::run(&s, |_| {})?.summary();
//! assert!(summary.min_clearance_m > 0.0);
//! # Ok::<(), anyhow::Error>(())
//! ```

#![forbid(unsafe_code)]

pub mod bench;
pub mod budget;
pub mod catalog;
pub mod child;
pub mod cli;
pub mod conformance;
pub mod contain;
pub mod fis_cmd;
pub mod html;
pub mod launcher;
pub mod mcap;
pub mod meta;
pub mod output;
pub mod plan;
pub mod plot;
pub mod progress;
pub mod replay;
pub mod sim;
pub mod sim_faults;
pub mod summary;
pub mod sweep;
pub mod tap;
pub mod view;

/// What every `omnifuzz` process sets up first: logs to stderr, filtered by `RUST_LOG`
/// (default `info`), so stdout stays machine readable for commands like `fis eval`; and
/// writes past a file-size limit reported as errors rather than killing the process.
pub fn init_process() {
    if let Err(e) = omnifuzz_common::signals::Termination::survive_file_size_limit() {
        note!("warning: cannot catch SIGXFSZ ({e}): a file-size limit will kill this process");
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
