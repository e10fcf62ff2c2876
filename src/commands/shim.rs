//! The per-process binaries (`omnifuzz-plant`, `omnifuzz-estimator`, `omnifuzz-controller`):
//! one loop process run by hand.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::bail;
use clap::Parser;
use omnifuzz_common::mode::{Mode, Role};
use omnifuzz_common::process::ProcessOptions;
use omnifuzz_launcher::child::{ChildOptions, RoleOptions};
use omnifuzz_plant::process::PlantOptions;

use crate::args::*;

/// One loop process run by hand (`omnifuzz-plant`, `omnifuzz-estimator`,
/// `omnifuzz-controller`): until the plant ends the run, or SIGINT/SIGTERM.
#[derive(Debug, Parser)]
#[command(version)]
pub struct ShimArgs {
    /// A built-in scenario (case-a, …) or a TOML path; all three processes must get the
    /// same one. (Started by `omnifuzz run --controller-cmd` or `conformance`, the
    /// environment gives it, and the namespace and the mode.)
    #[arg(long, env = "OMNIFUZZ_SCENARIO")]
    pub scenario: String,
    /// Prefix of every iceoryx2 service name: loops in different namespaces are
    /// independent.
    #[arg(long, env = "OMNIFUZZ_NAMESPACE")]
    pub namespace: String,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the scenario's loop rate, Hz.
    #[arg(long)]
    pub rate: Option<f64>,
    /// realtime or lockstep (the plant clocks the loop; the others adapt their
    /// degraded modes to it).
    #[arg(long, default_value_t = Mode::Realtime, env = "OMNIFUZZ_MODE")]
    pub mode: Mode,
    /// Stop (as on SIGTERM) when this process is gone, and refuse to start without it:
    /// set by a launcher that starts this one as someone else's program.
    #[arg(long, env = "OMNIFUZZ_LAUNCHER_PID", hide = true)]
    pub parent: Option<u32>,
    /// Whom to believe, as the launcher that started this one says: `roster` (its roster)
    /// or `first-claim` (each role's first claimant; also without a launcher).
    #[arg(long, env = "OMNIFUZZ_TRUST", hide = true, value_parser = ["roster", "first-claim"])]
    pub trust: Option<String>,
    /// Write a JSON report (message counts, what the OS granted) here at exit [default:
    /// timing.json in --out for the plant, none for the others].
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Plant: directory for the logs (created if missing).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Plant: stop after this many simulated seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Plant: continue the log in --out (a restart after a crash) with a new epoch.
    #[arg(long = "continue")]
    pub continue_log: bool,
    /// Plant: with --continue, start from the last logged robot state.
    #[arg(long, requires = "continue_log")]
    pub resume: bool,
    /// Seconds to wait for the rest of the loop at start (the plant for the estimator and
    /// controller to attach; the others for the plant's first frame); 0 waits for ever.
    #[arg(long, default_value_t = 20.0)]
    pub connect_timeout: f64,
    /// Plant: answer a controller on another host that speaks zenoh itself (`omnifuzz
    /// bridge --as-controller --connect` to this endpoint), with no bridge here: listen on
    /// this zenoh endpoint, `quic/<address>:<port>` (needs the `zenoh` build). The link's
    /// report goes to bridge-near.json in --out.
    #[arg(long, value_name = "ENDPOINT")]
    pub zenoh_listen: Option<String>,
    /// Plant, with --zenoh-listen: the link's name, which the controller's --link must
    /// match [default: the namespace].
    #[arg(long, requires = "zenoh_listen")]
    pub link: Option<String>,
    /// Plant, with --zenoh-listen: how the link authenticates the controller.
    #[command(flatten, next_help_heading = "Link security (the plant's --zenoh-listen)")]
    pub security: LinkSecurityArgs,
    /// Controller: run the node on an emulated Cortex-M4F (processor in the loop), this
    /// process relaying frames, estimates and commands over its serial port (docs/pil.md).
    #[arg(long, value_name = "EMULATOR", value_parser = ["qemu"])]
    pub pil: Option<String>,
    /// Controller, with --pil: the firmware ELF [default: the project's build of firmware/].
    #[arg(long, value_name = "ELF")]
    pub firmware: Option<PathBuf>,
    /// Controller, with --pil qemu: the emulator [default: qemu-system-arm on PATH].
    #[arg(long, value_name = "PROGRAM")]
    pub qemu: Option<PathBuf>,
    /// Real-time settings.
    #[command(flatten)]
    pub realtime: ProcessRealtimeArgs,
}

impl ShimArgs {
    /// Whom this process believes: the roster of the launcher that started it and says so,
    /// else each role's first claimant — the weaker rule, said on the first line.
    fn trust_rule(&self) -> anyhow::Result<omnifuzz_common::roster::Trust> {
        use omnifuzz_common::roster::Trust;
        let launcher = self.parent.filter(|&p| p != 0);
        match (self.trust.as_deref(), launcher) {
            (Some("roster"), Some(launcher)) => Ok(Trust::Roster { launcher }),
            (Some("roster"), None) => {
                bail!("OMNIFUZZ_TRUST=roster needs the launcher's pid (OMNIFUZZ_LAUNCHER_PID)")
            }
            (_, Some(_)) => {
                omnifuzz_launcher::note!(
                    "started by a launcher that publishes no roster: the first process to claim each role in namespace '{}' is believed",
                    self.namespace
                );
                Ok(Trust::FirstClaim)
            }
            (_, None) => {
                omnifuzz_launcher::note!(
                    "started by hand: the first process to claim each role in namespace '{}' is believed (a launched run trusts only the processes its launcher started; docs/protocol.md, \"Who may fill a role\")",
                    self.namespace
                );
                Ok(Trust::FirstClaim)
            }
        }
    }

    /// The scenario (overrides applied) and the options of `role`.
    pub fn resolve(&self, role: Role) -> anyhow::Result<(omnifuzz_common::scenario::Scenario, ChildOptions)> {
        let mut s = omnifuzz_launcher::catalog::load_scenario(&self.scenario, self.seed)?;
        if let Some(r) = self.rate {
            if !(1.0..=100_000.0).contains(&r) {
                bail!("--rate {r}: must be between 1 and 100000 Hz");
            }
            s.rate_hz = r;
        }
        omnifuzz_common::ipc::check_namespace(&self.namespace)?;
        if self.duration.is_some_and(|d| !(d > 0.0 && d.is_finite())) {
            bail!("--duration must be a positive number of seconds");
        }
        if !(self.connect_timeout >= 0.0 && self.connect_timeout.is_finite()) {
            bail!("--connect-timeout must be a non-negative number of seconds");
        }
        let secured = self.security.tls.is_some() || self.security.insecure_tcp;
        let plant_only = self.out.is_some()
            || self.duration.is_some()
            || self.continue_log
            || self.zenoh_listen.is_some()
            || secured;
        if role != Role::Plant && plant_only {
            bail!(
                "--out, --duration, --continue, --zenoh-listen and its --tls or --insecure-tcp are the plant's"
            );
        }
        if secured && self.zenoh_listen.is_none() {
            bail!(
                "--tls and --insecure-tcp secure the plant's --zenoh-listen link: give that too, or neither"
            );
        }
        let (realtime, wait, pin) = self.realtime.parts()?;
        let process = ProcessOptions {
            namespace: self.namespace.clone(),
            mode: self.mode,
            realtime,
            wait,
            pin,
            connect_timeout_s: self.connect_timeout,
            trust: self.trust_rule()?,
        };
        let (report, role) = match role {
            Role::Plant => {
                let Some(out) = self.out.clone() else { bail!("the plant needs --out DIR for its logs") };
                let p = PlantOptions {
                    duration_s: self.duration,
                    continue_log: self.continue_log,
                    resume: self.resume,
                    ..PlantOptions::new(out.clone())
                };
                (Some(self.report.clone().unwrap_or_else(|| out.join("timing.json"))), RoleOptions::Plant(p))
            }
            Role::Estimator => (self.report.clone(), RoleOptions::Estimator),
            Role::Controller => (self.report.clone(), RoleOptions::Controller),
        };
        let parent = self.parent.filter(|&p| p != 0);
        let link = match (&self.zenoh_listen, &role) {
            (Some(e), RoleOptions::Plant(p)) => Some(omnifuzz_launcher::child::PlantLink {
                link: self.link.clone().unwrap_or_else(|| self.namespace.clone()),
                listen: vec![e.clone()],
                connect: Vec::new(),
                security: self.security.resolve(true)?,
                report: p.out_dir.join("bridge-near.json"),
            }),
            _ => None,
        };
        let pil = match (&self.pil, role.role()) {
            (None, _) => None,
            (Some(_), Role::Controller) => Some(omnifuzz_controller::qemu::QemuTarget::resolve(
                self.firmware.as_deref(),
                self.qemu.as_deref(),
            )?),
            (Some(_), other) => bail!("--pil runs the controller's node on a target: the {other} has none"),
        };
        if pil.is_none() && (self.firmware.is_some() || self.qemu.is_some()) {
            bail!("--firmware and --qemu go with --pil qemu");
        }
        Ok((s, ChildOptions { process, report, parent, role, link, pil }))
    }
}

/// The `main` of the three per-process binaries.
pub fn shim_main(role: Role) -> ExitCode {
    crate::init_process();
    let args = ShimArgs::parse();
    match args.resolve(role).and_then(|(s, o)| omnifuzz_launcher::child::run_role(&s, &o)) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            omnifuzz_launcher::note!("omnifuzz-{role}: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
