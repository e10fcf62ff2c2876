//! The rigs bench runs its loop phases from: the bench's scenario, seed, placement and
//! scheduling at one rate, realtime, no plots — and, for the link phase, the controller
//! behind zenoh in a network namespace of its own. Each run writes its rig beside its logs
//! (`<phase dir>/rig.toml`), so a phase can be repeated alone with `omnifuzz run`.
//!
//! ```
//! use omnifuzz::bench::rig::{LoopPhase, loop_rig};
//! let phase = LoopPhase { scenario: "bench", seed: None, placement: omnifuzz_launcher::Placement::Spread,
//!     realtime: &Default::default(), rate_hz: 2000.0, duration_s: 5.0 };
//! let o = loop_rig(&phase, "runs/bench/2000/loop".into(), "b-loop".into()).options()?;
//! assert_eq!((o.rate, o.duration, o.plots), (Some(2000.0), Some(5.0), false));
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::path::PathBuf;

use omnifuzz_common::mode::Mode;
use omnifuzz_launcher::rig::{OutputSpec, RemoteHost, RemoteSpec, Rig, RoleSpec};
use omnifuzz_launcher::{Placement, RealtimeOptions, RunOptions};

/// What every loop phase of one rate shares.
#[derive(Debug, Clone, Copy)]
pub struct LoopPhase<'a> {
    /// The scenario (built-in name or path).
    pub scenario: &'a str,
    /// Its seed, overridden.
    pub seed: Option<u64>,
    /// Where the processes run.
    pub placement: Placement,
    /// Their scheduling.
    pub realtime: &'a RealtimeOptions,
    /// The rate, Hz.
    pub rate_hz: f64,
    /// How long, s.
    pub duration_s: f64,
}

/// The loop phase's rig, writing into `out` in `namespace`.
pub fn loop_rig(p: &LoopPhase<'_>, out: PathBuf, namespace: String) -> Rig {
    // Placement and scheduling in the rig's terms, by the one translation back.
    let placed = Rig::from(&RunOptions {
        placement: p.placement,
        realtime: p.realtime.clone(),
        ..RunOptions::new(p.scenario)
    });
    Rig {
        mode: Mode::Realtime,
        rate_hz: Some(p.rate_hz),
        duration_s: Some(p.duration_s),
        seed: p.seed,
        namespace: Some(namespace),
        output: OutputSpec { dir: Some(out), plots: Some(false), ..OutputSpec::default() },
        ..placed
    }
}

/// `rig` with the controller behind zenoh in a network namespace (ours, or `direct`: on
/// zenoh itself), the plant's side listening on `port`, over mutual TLS or plain TCP.
pub fn split_rig(mut rig: Rig, port: u16, direct: bool, insecure_tcp: bool) -> Rig {
    rig.roles.controller = RoleSpec::Remote(RemoteSpec { host: RemoteHost::Netns, command: None, direct });
    rig.network.port = port;
    rig.network.insecure_tcp = insecure_tcp;
    rig
}
