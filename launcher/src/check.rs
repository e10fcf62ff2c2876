//! Everything a run asks, checked before anything starts or is written — the scenario, the
//! rate and duration, the CPUs, the namespace, the link, the programs, the disk — by the
//! launcher before a run, and by `omnifuzz rig check` and a test plan before any run: a
//! rig the check passes is one the launcher starts.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use omnifuzz_common::mode::Role;
use omnifuzz_common::scenario::Scenario;

use crate::options::{MAX_RATE_HZ, RunOptions};
use crate::placement::{CpuAssignment, assign_cpus};

/// The longest wait for the other processes at start a rig may ask, s (a day; 0 waits
/// for ever).
pub const MAX_CONNECT_TIMEOUT_S: f64 = 86_400.0;

/// What a checked run starts with.
#[derive(Debug)]
pub struct Checked {
    /// The scenario as it will run (overrides applied).
    pub scenario: Scenario,
    /// Each process's CPUs.
    pub cpus: CpuAssignment,
    /// What the placement could not do as asked, to be said before the run.
    pub warnings: Vec<String>,
    /// The namespace (the default one made).
    pub namespace: String,
    /// The run directory (the default one made).
    pub out: PathBuf,
}

/// Checks `o` as the launcher would start it, starting nothing.
pub fn check(o: &RunOptions) -> anyhow::Result<Checked> {
    let mut s = o.scenario.load(o.seed)?;
    if let Some(r) = o.rate {
        if !(1.0..=MAX_RATE_HZ).contains(&r) {
            bail!("rate_hz (--rate) {r}: must be between 1 and {MAX_RATE_HZ} Hz");
        }
        s.rate_hz = r;
    }
    if let Some(k) = o.controller {
        s.controller.kind = k;
    }
    crate::budget::check_duration(o.duration, s.rate_hz)?;
    if o.time_limit_s.is_some_and(|d| !(d > 0.0 && d.is_finite())) {
        bail!("time_limit_s (--time-limit) must be a positive number of seconds");
    }
    // What a child would fail on at start, refused here with the same words.
    omnifuzz_controller::Controller::from_scenario(&s).context("the controller cannot start")?;
    let (cpus, warnings) = assign_cpus(o.placement, &o.realtime)?;
    let namespace = o.namespace.clone().unwrap_or_else(|| format!("omnifuzz-{}", std::process::id()));
    omnifuzz_common::ipc::check_namespace(&namespace)?;
    let far_namespace = format!("{namespace}-far");
    let netns = o.remote.as_ref().is_some_and(|r| r.netns);
    if !netns && (!o.partitions.is_empty() || !o.losses.is_empty()) {
        bail!(
            "network.partition and network.loss (--partition, --loss) act on the link between two network namespaces: they need a remote role on host = \"netns\" (--remote … --netns)"
        );
    }
    // A loss phase needs nftables: say so now, not when the phase comes due mid-run.
    if !o.losses.is_empty() {
        crate::network::check_nft()?;
    }
    if let Some(r) = &o.remote {
        if !cfg!(feature = "zenoh") {
            bail!(
                "--remote needs omnifuzz built with zenoh: cargo run --release --features zenoh -- run … (docs/distributed.md)"
            );
        }
        if r.roles.is_empty() || r.roles.contains(&Role::Plant) {
            bail!(
                "--remote: name the controller and/or the estimator (the plant is the loop's clock and runs with the launcher)"
            );
        }
        omnifuzz_common::ipc::check_namespace(&far_namespace)?;
        #[cfg(feature = "zenoh")]
        for (i, c) in o.intruders.iter().enumerate() {
            c.parse::<omnifuzz_bridge::intruder::Credentials>()
                .map_err(|e| anyhow::anyhow!("--intruder {e}"))?;
            if o.intruders[..i].contains(c) {
                bail!("--intruder {c} is given twice (each kind of intruder runs once)");
            }
        }
        if r.direct && r.roles != [Role::Controller] {
            bail!("--direct runs our controller on zenoh itself: use it with --remote controller alone");
        }
        if r.direct && o.external.controller.is_some() {
            bail!(
                "--direct runs our controller on zenoh itself, not a program of your own (--controller-cmd)"
            );
        }
    }
    if o.external.plant.is_some() {
        bail!(
            "a plant of your own cannot run yet: a run's results are our plant's logs (run the estimator or the controller as your own)"
        );
    }
    for (role, command) in o.external.iter() {
        if let Some(c) = command {
            program(role, c)?;
        }
    }
    if o.connect_timeout_s.is_some_and(|t| !(0.0..=MAX_CONNECT_TIMEOUT_S).contains(&t)) {
        bail!(
            "connect_timeout_s must be a number of seconds from 0 (wait for ever) to {MAX_CONNECT_TIMEOUT_S}"
        );
    }
    if o.max_log_mb == Some(0) {
        bail!("output.max_log_mb (--max-log-mb) must be at least 1");
    }
    if o.out.as_ref().is_some_and(|d| d.as_os_str().is_empty()) {
        bail!("output.dir (--out) must not be empty (give \".\" for the current directory)");
    }
    if o.remote.as_ref().is_some_and(|r| r.port == 0) {
        bail!("network.port (--zenoh-port) must be a port, 1 to 65535");
    }
    let out = o.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{}", s.name, o.mode)));
    crate::budget::Budget {
        rate_hz: s.rate_hz,
        seconds: o.duration.map_or(s.timeout_s, |d| d.min(s.timeout_s)),
        max_log_mb: o.max_log_mb,
    }
    .check(&out)?;
    Ok(Checked { scenario: s, cpus, warnings, namespace, out })
}

/// Refuses a command line whose program is not there: an empty word, a path to no file, a
/// name on no directory of `PATH` — before the other processes start, not after.
fn program(role: Role, command: &[String]) -> anyhow::Result<()> {
    let Some(first) = command.first() else {
        bail!("roles.{role} (--{role}-cmd): the command line is empty")
    };
    if first.is_empty() {
        bail!("roles.{role} (--{role}-cmd): the program's name is empty");
    }
    let found = if first.contains('/') {
        Path::new(first).is_file()
    } else {
        std::env::var_os("PATH")
            .is_some_and(|path| std::env::split_paths(&path).any(|d| d.join(first).is_file()))
    };
    if !found {
        bail!("roles.{role} (--{role}-cmd): no program {first:?} (not a file, and not on PATH)");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_the_launcher_would_refuse_is_refused_before_anything_starts() {
        let base = || RunOptions { out: Some("/tmp/never-made".into()), ..RunOptions::new("case-a") };
        for (o, words) in [
            (RunOptions { rate: Some(0.0), ..base() }, "rate_hz"),
            (RunOptions { duration: Some(-1.0), ..base() }, "duration"),
            (RunOptions { namespace: Some("a/b".into()), ..base() }, "namespace"),
            (RunOptions { connect_timeout_s: Some(f64::INFINITY), ..base() }, "connect_timeout_s"),
            (RunOptions { max_log_mb: Some(0), ..base() }, "max_log_mb"),
            (RunOptions { out: Some("".into()), ..base() }, "output.dir"),
            (RunOptions { scenario: "case-z".into(), ..base() }, "case-z"),
            (
                RunOptions {
                    partitions: vec![crate::network::Partition { at_s: 1.0, for_s: 1.0 }],
                    ..base()
                },
                "netns",
            ),
        ] {
            let err = format!("{:#}", check(&o).unwrap_err());
            assert!(err.contains(words), "{words}: {err}");
        }
        assert!(!Path::new("/tmp/never-made").exists());
    }

    #[test]
    fn a_program_that_is_not_there_is_named() {
        assert!(program(Role::Controller, &["sh".into(), "-c".into(), "true".into()]).is_ok());
        for (c, words) in
            [(vec![], "empty"), (vec!["".into()], "empty"), (vec!["/no/such/ctl".into()], "/no/such/ctl")]
        {
            let err = program(Role::Controller, &c).unwrap_err().to_string();
            assert!(err.contains(words) && err.contains("roles.controller"), "{err}");
        }
    }
}
