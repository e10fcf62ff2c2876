//! The launcher of `omnifuzz run`: the three-process loop — start the plant, estimator and
//! controller, supervise them, stop them cleanly, and collect what they wrote into
//! `summary.json`. It draws nothing and serves nothing: plots, MCAP and the live view are
//! the `omnifuzz` crate's, handed in as [`run::Products`].
//!
//! The children are the `omnifuzz` executable's hidden `child` subcommand, so a run needs
//! nothing but `omnifuzz` itself. The launcher writes the effective scenario (overrides
//! applied, paths absolute) and the effective rig ([`rig`]) once into the run directory and
//! hands each child that file plus its options ([`child::ChildOptions`]). Each child's
//! stderr goes to `<out>/<role>.log`; if one fails, the others are stopped (by pid) and the
//! error names it and quotes its log. Ctrl-C (SIGINT) or SIGTERM stops the run cleanly: the
//! plant writes what it collected and every process releases its shared memory.
//!
//! One concern per file:
//! * what a run is: [`rig`] (the file, its overrides, its one translation into
//!   [`options::RunOptions`]), [`catalog`] (scenarios by name), [`budget`] (the disk), [`check`] (all of it, before anything starts);
//! * starting it: [`placement`] (CPUs), [`contain`] and [`children`] (process trees),
//!   [`capped_log`], [`network`] and [`split`] (the zenoh link), [`boards`] (the roster);
//! * while it runs: [`watch`] (the loop over the children), [`faults`] (kills, stalls),
//!   [`rogue`] (forged messages), [`supervise`] (the restart rule), [`progress`];
//! * after it: [`collect`] and [`summary`] (`summary.json`), [`hlog`], [`sample`] (rows
//!   for the plots), [`report`] (the terminal), [`output`], [`meta`] and [`machine`];
//! * in each child: [`child`].
//!
//! One launcher per namespace: a second one is refused at once ([`NamespaceLock`]).

pub mod boards;
pub mod budget;
pub mod capped_log;
pub mod catalog;
pub mod check;
pub mod child;
pub mod children;
pub mod collect;
pub mod contain;
pub mod faults;
pub mod hlog;
pub mod machine;
pub mod meta;
pub mod namespace_lock;
pub mod network;
pub mod options;
pub mod output;
pub mod placement;
pub mod progress;
pub mod report;

pub mod rig;
pub mod rogue;
pub mod roles;
pub mod run;
pub mod sample;
pub mod split;
pub mod summary;
pub mod supervise;
pub mod watch;

pub use children::{Helpers, Spawner, ThisExecutable};
pub use collect::{DegradedStretch, Faults, LoopSummary, ProcessInfo, degraded_stretches};
pub use faults::{FaultEvent, FaultKind, FaultSchedule, Injection, Kill, Stall, parse_kills, parse_stalls};
pub use namespace_lock::NamespaceLock;
pub use options::{MAX_RATE_HZ, RunOptions};
pub use placement::{CpuAssignment, Placement, RealtimeOptions, assign_cpus, describe_cpus};
pub use report::report_text;
pub use roles::PerRole;
pub use run::{NoProducts, Products, run};
pub use supervise::{Exit, Supervisor, Verdict};
