//! The end-to-end tests of the `omnifuzz` package, as one test binary with a module per
//! concern (as ripgrep keeps its own): on a 2-core machine every test binary is a link of
//! iceoryx2, zenoh, plotters and mcap, and thirteen of them cost more than their runs.
//!
//! Tests of one binary run side by side; `common::serial` says which must not overlap.

mod common;

// The loop split across hosts, first: its one test is the longest chain of runs, and the
// harness starts tests in the order of their names.
#[cfg(feature = "zenoh")]
mod across_hosts;
mod bad_input;
mod bench;
mod cli_fis;
mod closed_loop;
mod conformance;
mod docs;
mod faults;
mod foreign_tools;
mod house;
mod live;
mod mcap;
mod pil;
mod reports;
mod rig;
mod sim;
mod sweep;
mod trust;
