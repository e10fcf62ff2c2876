//! One loop process, as the launcher starts it: the contract between the two
//! ([`ChildOptions`]) and the one entry point every role runs through ([`run_role`]).
//!
//! The launcher writes the effective scenario once into the run directory and starts
//! `omnifuzz child <role> --scenario <that file> --options <json>` — its own executable, so
//! nothing but `omnifuzz` needs to be built or installed. The options are this module's
//! type, serialized; the child parses them with the same type (a round-trip test keeps
//! them honest) and never re-applies an override. The `omnifuzz-plant`,
//! `omnifuzz-estimator` and `omnifuzz-controller` binaries are shims over the same entry
//! point for people who run (or replace) one process by hand.
//!
//! ```
//! use omnifuzz_launcher::child::{ChildOptions, RoleOptions};
//! use omnifuzz_common::process::ProcessOptions;
//! let o = ChildOptions {
//!     process: ProcessOptions::new("demo"),
//!     report: Some("runs/x/estimator.json".into()),
//!     parent: Some(4242),
//!     role: RoleOptions::Estimator,
//!     link: None,
//!     pil: None,
//! };
//! assert_eq!(ChildOptions::from_arg(&o.to_arg())?, o);
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use omnifuzz_common::latency::{Hop, to_hgrm};
use omnifuzz_common::mode::Role;
use omnifuzz_common::process::ProcessOptions;
use omnifuzz_common::scenario::Scenario;
use omnifuzz_common::signals::Termination;
use omnifuzz_plant::process::PlantOptions;
use serde::{Deserialize, Serialize};

/// What one process is told to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChildOptions {
    /// Namespace, mode, real-time set-up, placement.
    pub process: ProcessOptions,
    /// Where the process writes its report (JSON) when it exits, if anywhere.
    pub report: Option<PathBuf>,
    /// The launcher's pid: the process stops (cleanly, as on SIGTERM) when the launcher
    /// dies, and refuses to start if it is already gone. None for a process run by hand.
    #[serde(default)]
    pub parent: Option<u32>,
    /// The role, with what only that role needs.
    pub role: RoleOptions,
    /// The plant only: its controller runs on another host and speaks zenoh itself
    /// (`run --remote controller --direct`), so the plant does too, with no bridge.
    #[serde(default)]
    pub link: Option<PlantLink>,
    /// The controller only: its node runs on an emulated microcontroller
    /// (processor-in-the-loop), this process relaying to it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pil: Option<omnifuzz_controller::qemu::QemuTarget>,
}

/// The zenoh link of a plant whose controller is on another host.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantLink {
    /// The zenoh key prefix of the loop (`omnifuzz/<link>/…`).
    pub link: String,
    /// zenoh endpoints to listen on (`quic/<host>:<port>`).
    pub listen: Vec<String>,
    /// zenoh endpoints to connect to.
    pub connect: Vec<String>,
    /// How the link authenticates its peer.
    pub security: omnifuzz_common::link_security::LinkSecurity,
    /// Where the link's account goes (`bridge-near.json`: it does the plant's bridge's
    /// work).
    pub report: PathBuf,
}

/// The role of a process, with its own options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum RoleOptions {
    /// The plant: where it logs, when it stops, whether it continues a run.
    Plant(PlantOptions),
    /// The estimator.
    Estimator,
    /// The controller.
    Controller,
}

impl RoleOptions {
    /// Which role.
    pub fn role(&self) -> Role {
        match self {
            RoleOptions::Plant(_) => Role::Plant,
            RoleOptions::Estimator => Role::Estimator,
            RoleOptions::Controller => Role::Controller,
        }
    }
}

impl ChildOptions {
    /// The options as one command-line argument.
    pub fn to_arg(&self) -> String {
        serde_json::to_string(self).expect("plain data serializes")
    }

    /// Parses [`ChildOptions::to_arg`]'s form.
    pub fn from_arg(arg: &str) -> anyhow::Result<ChildOptions> {
        serde_json::from_str(arg).context("--options is not a valid omnifuzz child options object")
    }
}

/// Runs one loop process to its end and writes its report (and, for the plant, the
/// `latency-<hop>.hgrm` files): what the hidden `omnifuzz child` subcommand and the shims
/// run. Returns the exit code: 0 when the run ended (the plant's end, or a receiver that
/// saw it), `128 + signal` when a signal stopped the process first — so whoever started
/// it can tell a finished process from a stopped one.
pub fn run_role(s: &Scenario, o: &ChildOptions) -> anyhow::Result<u8> {
    let stop = Termination::install()?;
    // The launcher's death is this process's SIGTERM: it stops cleanly and writes what it has.
    follow_parent(o.parent, o.role.role().name())?;
    ended(run_body(s, o, &stop), &stop)
}

/// The exit code of a process whose run returned `run`: the one rule for every loop
/// process. A stop that came while iceoryx2 waited (opening a port another process is
/// creating: its sleeps end on a signal) makes that wait fail; the process was asked to
/// stop, so it exits as stopped, not as failed.
pub fn ended(run: anyhow::Result<()>, stop: &Termination) -> anyhow::Result<u8> {
    match run {
        Err(e) if stop.explains(e.chain()) => tracing::info!("stopped by a signal: {e:#}"),
        r => r?,
    }
    Ok(Termination::exit_code(stop.signal()))
}

fn run_body(s: &Scenario, o: &ChildOptions, stop: &Termination) -> anyhow::Result<()> {
    // What the process was given, for the threads that are not the loop's (zenoh's).
    let inherited = omnifuzz_common::realtime::allowed_cpus();
    // First thing, so every thread the process starts inherits the set.
    if let Some(cpus) = &o.process.pin
        && let Err(e) = omnifuzz_common::realtime::pin_current_thread(cpus)
    {
        tracing::warn!(
            "the {} cannot be pinned to CPUs {} ({e}); it runs where the OS puts it",
            o.role.role(),
            omnifuzz_common::realtime::format_cpu_list(cpus)
        );
    }
    match &o.role {
        RoleOptions::Plant(p) => {
            std::fs::create_dir_all(&p.out_dir)
                .with_context(|| format!("cannot create {}", p.out_dir.display()))?;
            let run = match &o.link {
                None => omnifuzz_plant::process::run(s, &o.process, p, stop)?,
                Some(link) => plant_on_zenoh(s, o, p, link, &inherited, stop)?,
            };
            for hop in Hop::ALL {
                let path = p.out_dir.join(format!("latency-{}.hgrm", hop.name()));
                std::fs::write(&path, to_hgrm(run.hops.get(hop)))
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            write_report(&o.report, &run.report)
        }
        RoleOptions::Estimator => {
            write_report(&o.report, &omnifuzz_estimator::process::run(s, &o.process, stop)?)
        }
        RoleOptions::Controller => {
            let report = match &o.pil {
                None => omnifuzz_controller::process::run(s, &o.process, stop)?,
                Some(target) => omnifuzz_controller::qemu::run(s, &o.process, target, stop)?,
            };
            write_report(&o.report, &report)
        }
    }
}

/// The plant with its controller on zenoh itself: the link's report beside its own.
#[cfg(feature = "zenoh")]
fn plant_on_zenoh(
    s: &Scenario,
    o: &ChildOptions,
    p: &PlantOptions,
    link: &PlantLink,
    free_cpus: &[usize],
    stop: &Termination,
) -> anyhow::Result<omnifuzz_plant::process::PlantRun> {
    let b = omnifuzz_bridge::process::BridgeOptions {
        namespace: o.process.namespace.clone(),
        link: link.link.clone(),
        remote: vec![Role::Controller],
        listen: link.listen.clone(),
        connect: link.connect.clone(),
        pin: None,
        lockstep: o.process.mode == omnifuzz_common::mode::Mode::Lockstep,
        security: link.security.clone(),
        trust: o.process.trust,
    };
    let (run, report) = omnifuzz_bridge::direct_plant::run(s, &o.process, p, &b, free_cpus, stop)?;
    write_report(&Some(link.report.clone()), &report)?;
    Ok(run)
}

#[cfg(not(feature = "zenoh"))]
fn plant_on_zenoh(
    _: &Scenario,
    _: &ChildOptions,
    _: &PlantOptions,
    _: &PlantLink,
    _: &[usize],
    _: &Termination,
) -> anyhow::Result<omnifuzz_plant::process::PlantRun> {
    bail!("a plant on zenoh needs omnifuzz built with zenoh (cargo build --release --features zenoh)")
}

/// Writes a process's report, if it was asked for one: the one place reports are written.
pub fn write_report<T: Serialize>(path: &Option<PathBuf>, report: &T) -> anyhow::Result<()> {
    let Some(path) = path else { return Ok(()) };
    let text = serde_json::to_string_pretty(report)? + "\n";
    // Whole or not at all: a full disk must not leave a 0-byte report that reads as one.
    crate::output::write_whole(path, text.as_bytes())
}

/// Stops a process started by the launcher `parent` when the launcher dies (SIGTERM, the
/// parent-death signal); refuses to start if it is already gone.
pub fn follow_parent(parent: Option<u32>, what: &str) -> anyhow::Result<()> {
    let Some(parent) = parent else { return Ok(()) };
    // Set before looking, so a launcher that dies in between is still noticed.
    rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::TERM))
        .context("cannot ask for the parent-death signal")?;
    // The launcher, or an ancestor of ours: a wrapper script (or `timeout`, `taskset`…)
    // between it and this process is no reason to refuse.
    let ppid = rustix::process::getppid().map_or(0, |p| p.as_raw_nonzero().get() as u32);
    if ppid == parent || omnifuzz_common::roster::descends_from(ppid, parent, omnifuzz_common::ipc::parent_of)
    {
        return Ok(());
    }
    bail!(
        "the launcher (pid {parent}) is not among this process's ancestors (it is gone, or this was not started by it): not starting the {what}"
    )
}

/// The hidden `omnifuzz child <role>`: the effective scenario file and the options, as
/// the launcher hands them over.
pub fn run_from_launcher(role: Role, scenario: &Path, options: &str) -> anyhow::Result<u8> {
    let o = ChildOptions::from_arg(options)?;
    if o.role.role() != role {
        bail!("the options are for the {}, not the {role}", o.role.role());
    }
    let s = Scenario::from_file(scenario)?;
    run_role(&s, &o)
}

#[cfg(test)]
mod tests {
    use super::*;
    use omnifuzz_common::ipc::WaitMode;
    use omnifuzz_common::mode::Mode;

    #[test]
    fn options_round_trip_through_their_argument_for_every_role() {
        let mut process = ProcessOptions::new("ns-1");
        process.mode = Mode::Lockstep;
        process.pin = Some(vec![0, 1]);
        process.wait = WaitMode::Spin;
        process.realtime.fifo_priority = Some(80);
        let plant = PlantOptions {
            duration_s: Some(2.5),
            continue_log: true,
            resume: true,
            ..PlantOptions::new("runs/x".into())
        };
        for role in [RoleOptions::Plant(plant), RoleOptions::Estimator, RoleOptions::Controller] {
            let o = ChildOptions {
                process: process.clone(),
                report: Some("r.json".into()),
                parent: Some(1),
                pil: (role == RoleOptions::Controller).then(|| omnifuzz_controller::qemu::QemuTarget {
                    qemu: "qemu-system-arm".into(),
                    firmware: "/fw.elf".into(),
                }),
                role,
                link: None,
            };
            assert_eq!(ChildOptions::from_arg(&o.to_arg()).unwrap(), o);
        }
        let err = ChildOptions::from_arg(r#"{"process":{},"bogus":1}"#).unwrap_err();
        assert!(format!("{err:#}").contains("child options"), "{err:#}");
    }
}
