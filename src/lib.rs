//! The `omnifuzz` launcher: command-line front end over the workspace's libraries.
//!
//! Each subcommand lives in a module of its own; `main` only parses arguments and reports
//! errors, so everything here is callable (and tested) in-process.

pub mod bench;
pub mod cli;
pub mod fis_cmd;
pub mod launcher;
pub mod output;
pub mod plot;
pub mod process_args;
pub mod replay;
pub mod sim;

/// Logs go to stderr, filtered by `RUST_LOG` (default `info`), so stdout stays machine
/// readable for commands like `fis eval`.
pub fn init_tracing() {
    // iceoryx2's own logger would warn about the absent config file on every start.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
}
