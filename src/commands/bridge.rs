//! `omnifuzz bridge`: one host's side of a loop split over zenoh.

use omnifuzz_common::signals::Termination;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use omnifuzz_common::mode::{Mode, Role};

use crate::args::*;

/// `omnifuzz bridge`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// This host's loop namespace (the `--namespace` of its processes).
    #[arg(long, required_unless_present = "as_controller")]
    pub namespace: Option<String>,
    /// The name both bridges of the pair share: their zenoh keys are `omnifuzz/<link>/…`
    /// [default: the namespace].
    #[arg(long, required_unless_present = "namespace")]
    pub link: Option<String>,
    /// Be the controller instead of a bridge to one: run our controller in this process
    /// on what the plant's bridge sends and answer over zenoh itself — no iceoryx2 on this
    /// host, one hop fewer each way. With `--remote plant,estimator`, `--link` and
    /// `--scenario` (the plant's).
    #[arg(long, requires = "scenario", conflicts_with = "namespace")]
    pub as_controller: bool,
    /// With --as-controller: the scenario, a built-in name or a TOML path, as the plant runs it.
    #[arg(long, requires = "as_controller")]
    pub scenario: Option<String>,
    /// How the plant clocks the loop: in lockstep every message is awaited, so a congested
    /// link holds a message back instead of dropping it (realtime drops: the newest state
    /// matters, not a backlog). Both bridges of a pair, and --as-controller, take the plant's.
    #[arg(long, default_value_t = Mode::Realtime)]
    pub mode: Mode,
    /// With --as-controller: the loop's rate, Hz, as the plant runs it [default: the
    /// scenario's]. The controller's coasting and stopping count in its periods.
    #[arg(long, requires = "as_controller")]
    pub rate: Option<f64>,
    /// With --as-controller: SCHED_FIFO at this priority (1–99) for the thread the
    /// controller runs on (zenoh's receive thread).
    #[arg(long, value_name = "PRIORITY", value_parser = clap::value_parser!(u8).range(1..=99), requires = "as_controller")]
    pub fifo: Option<u8>,
    /// The roles that run on the other host, comma-separated (e.g. `controller` on the
    /// plant's host, `plant,estimator` on the controller's).
    #[arg(long, value_delimiter = ',', required = true)]
    pub remote: Vec<Role>,
    /// A zenoh endpoint to listen on, e.g. quic/0.0.0.0:7447 (repeatable).
    #[arg(long)]
    pub listen: Vec<String>,
    /// A zenoh endpoint to connect to, e.g. quic/192.168.1.10:7447 (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// How the link authenticates its peer.
    #[command(flatten, next_help_heading = "Link security")]
    pub security: LinkSecurityArgs,
    /// Write what the bridge carried (counts, rejections, the link's round trip) here as
    /// JSON when it exits.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Pin the bridge's own thread (the one waiting on iceoryx2) to these CPUs, e.g. the
    /// CPU of the processes on this host; zenoh's threads stay where the OS puts them.
    #[arg(long, value_name = "CPUS")]
    pub pin: Option<String>,
    /// The launcher's pid (set by `omnifuzz run`): stop when it dies.
    #[arg(long, hide = true)]
    pub parent: Option<u32>,
    /// Believe the roster of the launcher (--parent), which names this bridge for the other
    /// host's roles, instead of each role's first claimant (set by `omnifuzz run`).
    #[arg(long, hide = true)]
    pub trust_roster: bool,
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let stop = Termination::install()?;
    omnifuzz_launcher::child::follow_parent(a.parent, if a.as_controller { "controller" } else { "bridge" })?;
    omnifuzz_launcher::child::ended(bridge_body(a, &stop), &stop).map(ExitCode::from)
}

fn bridge_body(a: Args, stop: &Termination) -> anyhow::Result<()> {
    let security = a.security.resolve(!a.as_controller && !a.remote.contains(&Role::Plant))?;
    let o = omnifuzz_bridge::process::BridgeOptions {
        // clap asks for one of the two.
        link: a.link.or_else(|| a.namespace.clone()).unwrap_or_default(),
        namespace: a.namespace.unwrap_or_default(),
        remote: a.remote,
        security,
        listen: a.listen,
        connect: a.connect,
        lockstep: a.mode == omnifuzz_common::mode::Mode::Lockstep,
        trust: match (a.trust_roster, a.parent) {
            (true, Some(launcher)) => omnifuzz_common::roster::Trust::Roster { launcher },
            (true, None) => bail!("--trust-roster needs --parent (the launcher's pid)"),
            (false, _) => omnifuzz_common::roster::Trust::FirstClaim,
        },
        pin: a
            .pin
            .as_deref()
            .map(omnifuzz_common::realtime::parse_cpu_list)
            .transpose()
            .map_err(|e| anyhow::anyhow!("--pin: {e}"))?,
    };
    if a.as_controller {
        let mut s =
            omnifuzz_launcher::catalog::load_scenario(a.scenario.as_deref().unwrap_or_default(), None)?;
        if let Some(r) = a.rate {
            let max = omnifuzz_launcher::MAX_RATE_HZ;
            if !(1.0..=max).contains(&r) {
                bail!("--rate {r}: must be between 1 and {max} Hz");
            }
            s.rate_hz = r;
        }
        let controller =
            omnifuzz_controller::Controller::from_scenario(&s).context("the controller cannot start")?;
        let node = omnifuzz_controller::ControllerNode::new(controller, s.rate_hz);
        let report = omnifuzz_bridge::direct::run(&o, node, o.lockstep, a.fifo, stop)?;
        omnifuzz_launcher::child::write_report(&a.report, &report)
    } else {
        omnifuzz_launcher::child::write_report(&a.report, &omnifuzz_bridge::process::run(&o, stop)?)
    }
}
