//! A split run's link: the two bridges, or the direct controller, and their command lines.

use anyhow::Context;
use omnifuzz_common::link_security::{FAR, NEAR};
use omnifuzz_common::mode::Role;

use crate::boards;
use crate::network::{self, NetnsPair};
use crate::options::RunOptions;
use crate::placement::CpuAssignment;

/// What every end of a split run's link is started with: where the far roles run, the
/// network namespaces (if any) and the run's certificates (none over `--insecure-tcp`).
#[derive(Clone, Copy)]
pub(crate) struct SplitLink<'a> {
    pub(crate) remote: &'a network::Remote,
    pub(crate) netns: Option<&'a NetnsPair>,
    pub(crate) certs: Option<&'a network::LinkCerts>,
}

/// The two bridges of a split loop: per bridge, its name (and log), command prefix and
/// arguments.
#[derive(Debug, Default)]
pub(crate) struct BridgePair(pub(crate) Vec<(String, Vec<String>, Vec<String>)>);

impl BridgePair {
    /// The side a bridge (by its name) serves.
    pub(crate) fn seat(name: &str) -> boards::Seat {
        if name == "bridge-near" { boards::Seat::Near } else { boards::Seat::Far }
    }

    pub(crate) fn new(
        link: &SplitLink<'_>,
        namespace: &str,
        far_namespace: &str,
        out: &std::path::Path,
        cpus: &CpuAssignment,
        mode: omnifuzz_common::mode::Mode,
    ) -> BridgePair {
        let SplitLink { remote: r, netns, certs } = *link;
        let roles = |rs: &[Role]| rs.iter().map(|r| r.name()).collect::<Vec<_>>().join(",");
        let far_roles: Vec<Role> = Role::ALL.into_iter().filter(|x| !r.roles.contains(x)).collect();
        let endpoint = endpoint(r, netns);
        let parent = std::process::id().to_string();
        let side = |name: &str, ns: &str, remote: String, flag: &str| {
            // The bridge's own thread goes where its side's processes run (a wake-up on the
            // same vCPU costs ~1 µs, across vCPUs tens); zenoh's threads are left to the
            // OS: pinned beside the loop they competed for its CPU (bridged return hop at
            // 1 kHz: 172 µs with every thread pinned, 143 µs with none).
            let side_role = if ns == namespace { Role::Plant } else { r.roles[0] };
            let pin = cpus[side_role].as_ref().map(|c| omnifuzz_common::realtime::format_cpu_list(c));
            let prefix = netns.map_or_else(Vec::new, |p| {
                NetnsPair::exec_prefix(if ns == namespace { &p.near } else { &p.far })
            });
            let report = out.join(format!("{name}.json")).display().to_string();
            let args =
                ["bridge", "--namespace", ns, "--link", namespace, "--remote", &remote, flag, &endpoint]
                    .iter()
                    .map(|s| s.to_string())
                    .chain([
                        "--report".into(),
                        report,
                        "--parent".into(),
                        parent.clone(),
                        "--trust-roster".into(),
                    ])
                    .chain(["--mode".into(), mode.name().into()])
                    .chain(pin.into_iter().flat_map(|p| ["--pin".to_string(), p]))
                    .chain(if ns == namespace {
                        network::end_args(certs, NEAR, FAR)
                    } else {
                        network::end_args(certs, FAR, NEAR)
                    })
                    .collect();
            (name.to_string(), prefix, args)
        };
        // --direct: the plant and the controller speak zenoh themselves.
        if r.direct {
            return BridgePair(Vec::new());
        }
        BridgePair(vec![
            side("bridge-near", namespace, roles(&r.roles), "--listen"),
            side("bridge-far", far_namespace, roles(&far_roles), "--connect"),
        ])
    }
}

/// Removes the plant's word that the run has ended ([`omnifuzz_plant::process::END_OF_RUN_FILE`]):
/// before a plant starts (a new one has told nothing yet) and once the run is collected.
pub(crate) fn forget_end_of_run(out: &std::path::Path) -> anyhow::Result<()> {
    let f = out.join(omnifuzz_plant::process::END_OF_RUN_FILE);
    match std::fs::remove_file(&f) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("cannot remove {}", f.display()))
        }
        _ => Ok(()),
    }
}

/// The zenoh endpoint the plant's bridge listens on.
pub(crate) fn endpoint(r: &network::Remote, netns: Option<&NetnsPair>) -> String {
    let host = netns.map_or("127.0.0.1".to_string(), |p| p.near_addr.clone());
    format!("{}/{host}:{}", r.scheme(), r.port)
}

/// The command line of a direct controller (`bridge --as-controller`): the controller
/// role's process, supervised, killed and restarted as the controller; it reports where
/// the far bridge would (`bridge-far.json`).
pub(crate) fn direct_controller(
    link: &SplitLink<'_>,
    namespace: &str,
    scenario: &std::path::Path,
    o: &RunOptions,
    out: &std::path::Path,
    cpus: &CpuAssignment,
) -> anyhow::Result<Vec<String>> {
    let SplitLink { remote: r, netns, certs } = *link;
    let exe = crate::ThisExecutable::get()?;
    let mut args: Vec<String> =
        [exe.program.display().to_string(), "bridge".into(), "--as-controller".into()]
            .into_iter()
            .chain(["--link", namespace, "--remote", "plant,estimator"].map(String::from))
            .chain(["--connect".into(), endpoint(r, netns)])
            .chain([
                "--scenario".into(),
                scenario.display().to_string(),
                "--mode".into(),
                o.mode.name().into(),
            ])
            .chain(["--report".into(), out.join("bridge-far.json").display().to_string()])
            .chain(["--parent".into(), std::process::id().to_string()])
            .chain(network::end_args(certs, FAR, NEAR))
            .collect();
    if let Some(c) = &cpus[Role::Controller] {
        args.extend(["--pin".into(), omnifuzz_common::realtime::format_cpu_list(c)]);
    }
    if let Some(p) = o.realtime.fifo {
        args.extend(["--fifo".into(), p.to_string()]);
    }
    Ok(args)
}
