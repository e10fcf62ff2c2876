//! One module per `omnifuzz` command: each owns its clap arguments (`Args`, or a
//! `Command` for a command with subcommands) and its `run`, and turns the one into the
//! library's options. `cli` only lists them and dispatches.

pub mod bench;
#[cfg(feature = "zenoh")]
pub mod bridge;
#[cfg(feature = "zenoh")]
pub mod certs;
pub mod child;
pub mod conformance;
pub mod echo;
pub mod ekf;
pub mod export;
pub mod fis;
pub mod hz;
#[cfg(feature = "zenoh")]
pub mod intruder;
pub mod list;
#[cfg(feature = "zenoh")]
pub mod ping_pong;
pub mod raw_hop;
pub mod rig;
pub mod run;
pub mod shim;
pub mod sim;
pub mod sweep;
pub mod test;
pub mod view;
