//! `omnifuzz run`: the three-process loop — start the plant, estimator and controller,
//! supervise them, stop them cleanly, and report like `sim` plus the timing.
//!
//! The children are this executable's hidden `child` subcommand, so a run needs nothing
//! but `omnifuzz` itself. The launcher writes the effective scenario (overrides applied,
//! paths absolute) once into the run directory and hands each child that file plus its
//! options ([`crate::child::ChildOptions`]). Each child's stderr goes to
//! `<out>/<role>.log`; if one fails, the others are stopped (by pid) and the error names it
//! and quotes its log. Ctrl-C (SIGINT) or SIGTERM stops the run cleanly: the plant writes
//! what it collected and every process releases its shared memory.
//!
//! One concern per file: [`options`] (what a run is asked), [`placement`] (CPUs),
//! [`children`] (starting and stopping processes), [`faults`] (injected kills and stalls),
//! [`rogue`] (forged messages), [`supervise`] (the restart rule), [`collect`] (reports into
//! `summary.json`), [`report`] (the terminal). One launcher per namespace: a second one is
//! refused at once ([`NamespaceLock`]).

pub mod boards;
pub mod capped_log;
pub mod children;
pub mod collect;
pub mod faults;
pub mod hlog;
pub mod network;
pub mod options;
pub mod placement;
pub mod report;
pub mod rogue;
pub mod roles;
pub mod supervise;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use omnifuzz_common::link_security::{FAR, NEAR};
use omnifuzz_common::mode::Role;
use omnifuzz_common::process::ProcessOptions;
use omnifuzz_common::realtime::RealtimeRequest;
use omnifuzz_common::signals::Termination;
use omnifuzz_plant::process::PlantOptions;

pub use children::{Helpers, Spawner};
pub use collect::{DegradedStretch, Faults, LoopSummary, ProcessInfo, degraded_stretches};
pub use faults::{FaultEvent, FaultKind, FaultSchedule, Injection, Kill, Stall, parse_kills, parse_stalls};
pub use options::{RealtimeOptions, RunOptions};
pub use placement::{CpuAssignment, Placement, assign_cpus, describe_cpus};
pub use report::report_text;
pub use roles::PerRole;
pub use supervise::{Exit, Supervisor, Verdict};

use crate::child::{ChildOptions, RoleOptions};
use crate::progress::{Progress, tail};
use children::{Running, signal};
use network::{LinkAction, LinkSchedule, NetnsPair};
use rustix::process::Signal;

/// The fastest loop a run may ask for, Hz (the scenario files' limit).
pub const MAX_RATE_HZ: f64 = 100_000.0;

/// Runs the loop and writes the results; returns the summary.
pub fn run(o: &RunOptions) -> anyhow::Result<LoopSummary> {
    let mut s = crate::catalog::load_scenario(&o.scenario, o.seed)?;
    if let Some(r) = o.rate {
        if !(1.0..=MAX_RATE_HZ).contains(&r) {
            bail!("--rate {r}: must be between 1 and {MAX_RATE_HZ} Hz");
        }
        s.rate_hz = r;
    }
    if let Some(k) = o.controller {
        s.controller.kind = k;
    }
    crate::budget::check_duration(o.duration, s.rate_hz)?;
    if o.time_limit_s.is_some_and(|d| !(d > 0.0 && d.is_finite())) {
        bail!("--time-limit must be a positive number of seconds");
    }
    // What a child would fail on at start, refused here with the same words.
    omnifuzz_controller::Controller::from_scenario(&s).context("the controller cannot start")?;
    let (cpus, warnings) = assign_cpus(o.placement, &o.realtime)?;
    let namespace = o.namespace.clone().unwrap_or_else(|| format!("omnifuzz-{}", std::process::id()));
    omnifuzz_common::ipc::check_namespace(&namespace)?;
    let namespace_lock = NamespaceLock::take(&namespace)?;
    let far_namespace = format!("{namespace}-far");
    let remote_roles: Vec<Role> = o.remote.as_ref().map(|r| r.roles.clone()).unwrap_or_default();
    let direct = o.remote.as_ref().is_some_and(|r| r.direct);
    let mut link = LinkSchedule::new(&o.partitions, &o.losses);
    if !link.is_empty() && !o.remote.as_ref().is_some_and(|r| r.netns) {
        bail!(
            "--partition and --loss act on the link between two network namespaces: they need --remote … --netns"
        );
    }
    // A loss phase needs nftables: say so now, not when the phase comes due mid-run.
    if !o.losses.is_empty() {
        crate::launcher::network::check_nft()?;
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
    if let Some((role, _)) = o.external.iter().find(|(_, c)| c.as_ref().is_some_and(|c| c.is_empty())) {
        bail!("--{role}-cmd: the command line is empty");
    }
    let out = o.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{}", s.name, o.mode)));
    crate::budget::Budget {
        rate_hz: s.rate_hz,
        seconds: o.duration.map_or(s.timeout_s, |d| d.min(s.timeout_s)),
        max_log_mb: o.max_log_mb,
    }
    .check(&out)?;
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    for w in &warnings {
        crate::note!("warning: {w}");
    }
    let stop = Termination::install()?;
    let context = crate::meta::RunMeta::now();
    let before = crate::bench::machine::Snapshot::take();
    let scenario_path = out.join("scenario.toml");
    let effective = s.to_effective_toml()?;

    // Made before anything is started in them, removed (on drop) after all has stopped.
    let netns = match &o.remote {
        Some(r) if r.netns => Some(NetnsPair::create(std::process::id())?),
        _ => None,
    };
    // A split run's link admits only the ends this launcher starts (removed on drop, after
    // every process has stopped: declared before them).
    let link_certs = match &o.remote {
        Some(r) if !r.insecure_tcp => Some(network::LinkCerts::make(&out)?),
        Some(r) => {
            crate::note!(
                "warning: --insecure-tcp: the link authenticates nobody; anyone who reaches port {} can join it and drive the robot",
                r.port
            );
            None
        }
        None => None,
    };
    // The root of trust: every service of each namespace made here, before any child
    // starts (a namespace in use is refused, naming who holds it), and the roster of who
    // fills each role there — across hosts, the bridges stand in for the other side's.
    let mut boards = boards::Boards::establish(
        &namespace,
        (o.remote.is_some() && !direct).then_some(far_namespace.as_str()),
        &remote_roles,
        direct,
    )?;
    // Nothing is refused from here on: an earlier run's files in --out go (its plots, its
    // run.mcap would otherwise sit beside this run's summary as if they were this run's).
    crate::output::clear_products(&out, &[])?;
    std::fs::write(&scenario_path, effective)
        .with_context(|| format!("cannot write {}", scenario_path.display()))?;
    // Whether this run's plant wrote a log is told by the log's changing.
    let stale_log = log_stamp(&out);
    let trust = omnifuzz_common::roster::Trust::Roster { launcher: std::process::id() };
    let options = |role: Role, restart: bool| -> ChildOptions {
        let process = ProcessOptions {
            namespace: if remote_roles.contains(&role) { far_namespace.clone() } else { namespace.clone() },
            mode: o.mode,
            realtime: RealtimeRequest { fifo_priority: o.realtime.fifo, lock_memory: !o.realtime.no_mlock },
            wait: if o.realtime.spin {
                omnifuzz_common::ipc::WaitMode::Spin
            } else {
                omnifuzz_common::ipc::WaitMode::Event
            },
            // A direct controller's work runs on zenoh's threads, which are left to the OS
            // as a bridge's are; its own thread is pinned by its --pin.
            pin: if direct && role == Role::Controller { None } else { cpus[role].clone() },
            // A restarted receiver may wait for a plant that is itself being restarted.
            connect_timeout_s: o.connect_timeout_s.unwrap_or(60.0),
            trust,
        };
        let (report, role) = match role {
            Role::Plant => (
                out.join("timing.json"),
                RoleOptions::Plant(PlantOptions {
                    duration_s: o.duration,
                    continue_log: restart,
                    resume: restart && o.resume,
                    ..PlantOptions::new(out.clone())
                }),
            ),
            Role::Estimator => (out.join("estimator.json"), RoleOptions::Estimator),
            Role::Controller => (out.join("controller.json"), RoleOptions::Controller),
        };
        // With a direct controller the plant speaks zenoh itself: no bridge on either side.
        let link = o.remote.as_ref().filter(|r| r.direct && role.role() == Role::Plant).map(|r| {
            crate::child::PlantLink {
                link: namespace.clone(),
                listen: vec![endpoint(r, netns.as_ref())],
                connect: Vec::new(),
                security: network::end_security(link_certs.as_ref(), NEAR, FAR),
                report: out.join("bridge-near.json"),
            }
        });
        ChildOptions { process, report: Some(report), parent: Some(std::process::id()), role, link }
    };
    let mut spawner = Spawner::new(&scenario_path, &out)?;
    for role in Role::ALL {
        spawner = spawner.with_external(role, o.external[role].clone());
    }
    if let Some(r) = o.remote.as_ref().filter(|r| r.direct) {
        let split = SplitLink { remote: r, netns: netns.as_ref(), certs: link_certs.as_ref() };
        let command = direct_controller(&split, &namespace, &scenario_path, o, &out, &cpus)?;
        spawner = spawner.with_external(Role::Controller, Some(command));
    }
    if let Some(pair) = &netns {
        for role in Role::ALL {
            let ns = if remote_roles.contains(&role) { &pair.far } else { &pair.near };
            spawner = spawner.with_prefix(role, NetnsPair::exec_prefix(ns));
        }
    }
    let bridges = o
        .remote
        .as_ref()
        .map(|r| {
            let split = SplitLink { remote: r, netns: netns.as_ref(), certs: link_certs.as_ref() };
            BridgePair::new(&split, &namespace, &far_namespace, &out, &cpus, o.mode)
        })
        .unwrap_or_default();
    let mut helpers = Helpers::default();
    for (name, prefix, args) in &bridges.0 {
        let child = spawner.spawn_helper(name, prefix, args)?;
        boards.bridge(BridgePair::seat(name), child.id())?;
        helpers.0.push((name.clone(), child));
    }
    // Third peers on the controller's side of the link, with what credentials they have
    // (the link's authority certificate is public; nothing else of the run's is theirs).
    let mut intruders = Helpers::default();
    if let Some(r) = &o.remote {
        let host = netns.as_ref().map_or("127.0.0.1".to_string(), |p| p.near_addr.clone());
        let prefix = netns.as_ref().map_or_else(Vec::new, |p| NetnsPair::exec_prefix(&p.far));
        for credentials in &o.intruders {
            let name = format!("intruder-{credentials}");
            let mut args: Vec<String> = ["zenoh-intruder", "--link", &namespace, "--target"]
                .map(String::from)
                .into_iter()
                .chain([format!("{host}:{}", r.port), "--credentials".into(), credentials.clone()])
                .chain(["--report".into(), out.join(format!("{name}.json")).display().to_string()])
                .chain([
                    "--work".into(),
                    out.display().to_string(),
                    "--parent".into(),
                    std::process::id().to_string(),
                ])
                .collect();
            if let Some(c) = &link_certs {
                args.extend([
                    "--ca".into(),
                    c.dir().join(omnifuzz_common::link_security::CA_FILE).display().to_string(),
                ]);
            }
            intruders.0.push((name.clone(), spawner.spawn_helper(&name, &prefix, &args)?));
        }
    }
    let rogue = o.rogue.then(|| rogue::Rogue::start(&namespace, true));
    let mut running = Running(PerRole::from_fn(|_| None));
    forget_end_of_run(&out)?;
    for role in [Role::Estimator, Role::Controller, Role::Plant] {
        let child = spawner.spawn(&options(role, false), false)?;
        boards.role(role, child.id())?;
        running.0[role] = Some(child);
    }
    let pid = |r: Role| running.0[r].as_ref().map_or(0, |c| c.id());
    if let Some(r) = &o.remote {
        crate::note!(
            "  {} {} ({} port {}, {})",
            r.roles.iter().map(|r| r.name()).collect::<Vec<_>>().join(" and "),
            if r.direct {
                "on zenoh itself (--direct), as the plant is: no bridge".to_string()
            } else {
                format!("in namespace '{far_namespace}' behind zenoh bridges")
            },
            if r.insecure_tcp { "plain tcp" } else { "mutual-TLS quic" },
            r.port,
            match &netns {
                Some(p) =>
                    format!("network namespaces {} ({}) and {} ({})", p.near, p.near_addr, p.far, p.far_addr),
                None => "over loopback".into(),
            }
        );
    }
    crate::note!(
        "running {} ({}, {} Hz, {}) in namespace '{namespace}': plant pid {}, estimator {}, controller {}",
        s.name,
        o.mode,
        s.rate_hz,
        describe_cpus(&cpus),
        pid(Role::Plant),
        pid(Role::Estimator),
        pid(Role::Controller)
    );
    let mut rogue = rogue;
    let network = Network {
        netns: netns.as_ref(),
        link: &mut link,
        behind: remote_roles.first().copied().unwrap_or(Role::Controller),
        bridges: &bridges,
        helpers: &mut helpers,
    };
    let supervised = supervise_loop(o, &s, &spawner, &options, &mut running, &stop, network, &mut boards);
    let forged = rogue.take().map(rogue::Rogue::finish).transpose();
    // The intruders write what they managed when stopped.
    intruders.stop_all();
    let Supervised { plant_exit, killed, events, injected, mut exits } = supervised?;
    let forged = forged?;
    // The receivers exit on the plant's end-of-run frame; give them a moment.
    let grace = Duration::from_secs(3);
    let waited = running.wait_all(grace);
    for role in Role::ALL {
        if let Some(e) = &waited[role] {
            exits[role] = e.to_string();
        } else if running.0[role].is_some() {
            exits[role] =
                format!("still running {} s after the run: stopped by the launcher", grace.as_secs());
        }
    }
    running.stop_all();
    drop(running);
    for role in Role::ALL {
        spawner.finish_log(role);
    }
    // The bridges exit once the end of the run has crossed.
    helpers.wait_all(Duration::from_secs(2));
    helpers.stop_all();
    drop(netns);
    // Every child is reaped now, so what a killed one left in shared memory can go.
    omnifuzz_common::ipc::cleanup_dead_nodes();
    // A plant a stop request ended (128 + signal) has written what it had: that is a
    // clean end too. So is one the stop signal itself ended before its handler was in
    // place (it had opened nothing), which the next check reports.
    let stopped_cleanly = stop.requested()
        && (matches!(plant_exit, Exit::Code(c) if c > 128)
            || matches!(plant_exit, Exit::Signal(s) if [1, 2, 15].contains(&s)));
    if !(plant_exit.success() || stopped_cleanly) {
        let log = spawner.log(Role::Plant);
        bail!("the plant failed ({plant_exit}); its log ({}):\n{}", log.display(), tail(&log, 15));
    }
    // Stopped while the processes were still attaching: the plant had no log to write.
    if stopped_cleanly && log_stamp(&out) == stale_log {
        bail!("interrupted (SIGINT or SIGTERM) before the loop started: nothing was run");
    }
    // A killed process took its report with it; someone else's program writes none.
    let dead: Vec<Role> = Role::ALL.into_iter().filter(|&r| killed[r] || spawner.is_external(r)).collect();
    let collected = collect::collect(&out, &s, &dead)?;
    let (mut summary, plot_rows) = collect::summarize(
        collected,
        collect::RunContext {
            namespace: &namespace,
            placement: o.placement,
            cpus: &cpus,
            kills: injected,
            events,
            forged,
            out: &out,
            exits,
        },
    );
    summary.context = Some(context);
    summary.interrupted = stop.requested();
    if let Some(r) = &o.remote {
        let read = |name: &str| -> serde_json::Value {
            std::fs::read_to_string(out.join(format!("{name}.json")))
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok())
                .unwrap_or(serde_json::Value::Null)
        };
        summary.network = Some(serde_json::json!({
            "remote": r.roles,
            "direct": r.direct,
            "namespace": far_namespace,
            "netns": r.netns,
            "port": r.port,
            "partitions": o.partitions,
            "losses": o.losses,
            "bridge_near": read("bridge-near"),
            "bridge_far": read("bridge-far"),
            "security": if r.insecure_tcp { "insecure-tcp" } else { "mutual-tls" },
            "intruders": o.intruders.iter().map(|c| read(&format!("intruder-{c}"))).collect::<Vec<_>>(),
        }));
        // A second bridge heard on the link contested the far roles, as an outsider on
        // iceoryx2 does a role: the run is no evidence, and says so.
        if let Some(net) = &summary.network {
            for who in network::link_contesters(net).into_iter().chain(network::intruders_in(net)) {
                summary.faults.events.push(FaultEvent {
                    t_s: summary.elapsed_s,
                    role: remote_roles.first().copied().unwrap_or(Role::Controller),
                    event: FaultKind::Contested,
                    detail: if r.insecure_tcp {
                        format!("{who}: over --insecure-tcp the link cannot tell it from the peer")
                    } else {
                        format!("{who}: the link was not the run's alone")
                    },
                });
                summary.contested_by.push(who);
            }
        }
    }
    summary.conditions = Some(crate::bench::machine::Snapshot::take().conditions_since(&before, "run"));
    crate::output::write_summary(&summary, &out.join("summary.json"))?;
    // Read; not a result of the run.
    forget_end_of_run(&out)?;
    if o.plots && !plot_rows.is_empty() {
        crate::plot::run::plot_run(&s, &plot_rows, summary.sim.outcome, &out)?;
        crate::plot::latency::plot_latency(
            &out,
            &s.name,
            o.mode.name(),
            (o.mode == omnifuzz_common::mode::Mode::Realtime).then_some(s.rate_hz),
        )?;
        summary.plotted = true;
    }
    if o.mcap {
        crate::mcap::export(&out, &s, &out.join("run.mcap"))?;
        summary.mcap = true;
    }
    drop(namespace_lock);
    Ok(summary)
}

/// What every end of a split run's link is started with: where the far roles run, the
/// network namespaces (if any) and the run's certificates (none over `--insecure-tcp`).
#[derive(Clone, Copy)]
struct SplitLink<'a> {
    remote: &'a network::Remote,
    netns: Option<&'a NetnsPair>,
    certs: Option<&'a network::LinkCerts>,
}

/// The two bridges of a split loop: per bridge, its name (and log), command prefix and
/// arguments.
#[derive(Debug, Default)]
struct BridgePair(Vec<(String, Vec<String>, Vec<String>)>);

impl BridgePair {
    /// The side a bridge (by its name) serves.
    fn seat(name: &str) -> boards::Seat {
        if name == "bridge-near" { boards::Seat::Near } else { boards::Seat::Far }
    }

    fn new(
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
fn forget_end_of_run(out: &std::path::Path) -> anyhow::Result<()> {
    let f = out.join(omnifuzz_plant::process::END_OF_RUN_FILE);
    match std::fs::remove_file(&f) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("cannot remove {}", f.display()))
        }
        _ => Ok(()),
    }
}

/// The zenoh endpoint the plant's bridge listens on.
fn endpoint(r: &network::Remote, netns: Option<&NetnsPair>) -> String {
    let host = netns.map_or("127.0.0.1".to_string(), |p| p.near_addr.clone());
    format!("{}/{host}:{}", r.scheme(), r.port)
}

/// The command line of a direct controller (`bridge --as-controller`): the controller
/// role's process, supervised, killed and restarted as the controller; it reports where
/// the far bridge would (`bridge-far.json`).
fn direct_controller(
    link: &SplitLink<'_>,
    namespace: &str,
    scenario: &std::path::Path,
    o: &RunOptions,
    out: &std::path::Path,
    cpus: &CpuAssignment,
) -> anyhow::Result<Vec<String>> {
    let SplitLink { remote: r, netns, certs } = *link;
    let exe =
        std::env::current_exe().context("cannot find this executable to start the direct controller")?;
    let mut args: Vec<String> = [exe.display().to_string(), "bridge".into(), "--as-controller".into()]
        .into_iter()
        .chain(["--link", namespace, "--remote", "plant,estimator"].map(String::from))
        .chain(["--connect".into(), endpoint(r, netns)])
        .chain(["--scenario".into(), scenario.display().to_string(), "--mode".into(), o.mode.name().into()])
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

/// The network side of a split run, as the supervision loop acts on it.
struct Network<'a> {
    netns: Option<&'a NetnsPair>,
    link: &'a mut LinkSchedule,
    /// The role the faults are recorded against (the one behind the link).
    behind: Role,
    bridges: &'a BridgePair,
    helpers: &'a mut Helpers,
}

/// What the supervision loop ends with.
struct Supervised {
    /// How the (last) plant exited.
    plant_exit: Exit,
    /// Whether the launcher SIGKILLed each process's last incarnation.
    killed: PerRole<bool>,
    /// Every kill, stall, death and restart.
    events: Vec<FaultEvent>,
    /// The kills injected.
    injected: Vec<Kill>,
    /// How each process's last incarnation ended, so far.
    exits: PerRole<String>,
}

/// The plant's log as it stands (size and modification time; `None`: there is none), to
/// tell whether a plant wrote it since.
fn log_stamp(out: &std::path::Path) -> Option<(u64, std::time::SystemTime)> {
    let m = std::fs::metadata(out.join("trajectory.csv")).ok()?;
    Some((m.len(), m.modified().ok()?))
}

/// The size of the plant's log, to tell whether a plant ran a cycle.
fn log_size(out: &std::path::Path) -> u64 {
    std::fs::metadata(out.join("trajectory.csv")).map_or(0, |m| m.len())
}

/// Watches the children until the run is over: injects the faults, applies the
/// supervision rule to every exit, forwards a stop.
// The run's parts as the launcher holds them; a struct of them would be read once, here.
#[allow(clippy::too_many_arguments)]
fn supervise_loop(
    o: &RunOptions,
    s: &omnifuzz_common::scenario::Scenario,
    spawner: &Spawner,
    options: &dyn Fn(Role, bool) -> ChildOptions,
    running: &mut Running,
    stop: &Termination,
    network: Network<'_>,
    boards: &mut boards::Boards,
) -> anyhow::Result<Supervised> {
    let out = spawner.out();
    let started = Instant::now();
    let mut schedule =
        FaultSchedule::new(o.kills.clone(), o.stalls.clone(), o.chaos_s, o.chaos_stall_s, s.seed)
            .with_terms(o.terms.clone());
    let mut supervisor = Supervisor::new(o.supervise);
    let mut killed = PerRole::from_fn(|_| false);
    let mut terminated = PerRole::from_fn(|_| false);
    let mut finished = PerRole::from_fn(|_| false);
    let mut restart_at: PerRole<Option<f64>> = PerRole::from_fn(|_| None);
    let mut plant_log_at_start = log_size(out);
    // Stalled processes to resume: when, which, which pid.
    let mut resumes: Vec<(f64, Role, u32)> = Vec::new();
    let mut events: Vec<FaultEvent> = Vec::new();
    let mut injected = Vec::new();
    let mut exits = PerRole::from_fn(|_| "running".to_string());
    let mut progress = Progress::new("  ");
    let mut forwarded = false;
    let event = |role, event, detail: String| FaultEvent {
        t_s: started.elapsed().as_secs_f64(),
        role,
        event,
        detail,
    };
    loop {
        boards.refresh();
        let t = started.elapsed().as_secs_f64();
        if let Some(limit) = o.time_limit_s
            && t > limit
            && !stop.requested()
        {
            running.stop_all();
            bail!(
                "the run did not end within its time limit of {limit} s (a process that stopped answering?)"
            );
        }
        for i in schedule.due(t) {
            let term = matches!(i, Injection::Term(_));
            match i {
                Injection::Kill(k) | Injection::Term(k) => {
                    let (sig, kind, name, done) = if term {
                        (Signal::TERM, FaultKind::Terminated, "SIGTERM", "sent SIGTERM to")
                    } else {
                        (Signal::KILL, FaultKind::Killed, "SIGKILL", "killed")
                    };
                    if let Some(c) = &running.0[k.role] {
                        signal(c, sig);
                        crate::note!("  {done} the {} (pid {}) at {t:.2} s", k.role, c.id());
                        events.push(event(k.role, kind, name.into()));
                        // The launcher ended it: its exit is not the process failing. After
                        // a SIGTERM how it exited is recorded, whatever it was.
                        killed[k.role] = true;
                        terminated[k.role] = term;
                    }
                    if !term {
                        injected.push(k);
                    }
                }
                Injection::Stall(st) => {
                    if let Some(c) = &running.0[st.role] {
                        signal(c, Signal::STOP);
                        events.push(event(
                            st.role,
                            FaultKind::Stalled,
                            format!("SIGSTOP for {:.3} s", st.for_s),
                        ));
                        resumes.push((t + st.for_s, st.role, c.id()));
                    }
                }
            }
        }
        for (_, action) in network.link.due(t) {
            if let Some(pair) = network.netns {
                pair.apply(action).with_context(|| format!("injecting {action:?} on the link"))?;
                let (kind, detail) = match action {
                    LinkAction::Down => (FaultKind::LinkDown, "link down".to_string()),
                    LinkAction::Up => (FaultKind::LinkUp, "link up".to_string()),
                    LinkAction::Loss(p) => (FaultKind::Loss, format!("{p} % of packets dropped each way")),
                    LinkAction::Clean => (FaultKind::LossEnd, "no packet dropped".to_string()),
                };
                crate::note!("  {detail} at {t:.2} s");
                events.push(event(network.behind, kind, detail));
            }
        }
        // A bridge that exits before the run is over is a fault of the link: restarted
        // under --supervise, else the run fails.
        // A clean exit before the plant told the end of the run is one too: no bridge has
        // reason to leave a running loop.
        if !stop.requested()
            && let Some((name, status)) = network.helpers.exited()
            && (!status.success() || !out.join(omnifuzz_plant::process::END_OF_RUN_FILE).exists())
        {
            boards.bridge(BridgePair::seat(&name), 0)?;
            events.push(event(network.behind, FaultKind::Died, format!("{name}: {status}")));
            if !o.supervise {
                let log = out.join(format!("{name}.log"));
                bail!("the {name} failed ({status}); its log ({}):\n{}", log.display(), tail(&log, 15));
            }
            if let Some((_, prefix, args)) = network.bridges.0.iter().find(|b| b.0 == name) {
                let child = spawner.spawn_helper(&name, prefix, args)?;
                boards.bridge(BridgePair::seat(&name), child.id())?;
                crate::note!("  restarted the {name} (pid {}) at {t:.2} s", child.id());
                events.push(event(
                    network.behind,
                    FaultKind::Restarted,
                    format!("{name}: pid {}", child.id()),
                ));
                network.helpers.0.retain(|(n, _)| *n != name);
                network.helpers.0.push((name, child));
            }
        }
        resumes.retain(|&(at, role, pid)| {
            if at > t {
                return true;
            }
            if let Some(c) = running.0[role].as_ref().filter(|c| c.id() == pid) {
                signal(c, Signal::CONT);
                events.push(event(role, FaultKind::Resumed, "SIGCONT".into()));
            }
            false
        });
        for role in Role::ALL {
            if let Some(at) = restart_at[role]
                && at <= t
                && !stop.requested()
            {
                if role == Role::Plant {
                    forget_end_of_run(out)?;
                }
                let child = spawner
                    .spawn(&options(role, true), true)
                    .with_context(|| format!("restarting the {role}"))?;
                boards.role(role, child.id())?;
                crate::note!("  restarted the {role} (pid {}) at {t:.2} s", child.id());
                events.push(event(role, FaultKind::Restarted, format!("pid {}", child.id())));
                running.0[role] = Some(child);
                exits[role] = "running".into();
                (restart_at[role], killed[role], finished[role]) = (None, false, false);
                if role == Role::Plant {
                    plant_log_at_start = log_size(out);
                }
            }
        }
        for role in Role::ALL {
            let Some(exit) = running.try_exit(role)? else { continue };
            // Vacant until a restart fills it: nobody who joins meanwhile is believed.
            boards.role(role, 0)?;
            exits[role] = exit.to_string();
            if stop.requested() {
                if role == Role::Plant {
                    return Ok(Supervised { plant_exit: exit, killed, events, injected, exits });
                }
                continue;
            }
            // Taken on every exit, not only when the first test fails: a SIGTERM answers for
            // the exit of the process it was sent to, never for a later incarnation's.
            let after_term = std::mem::take(&mut terminated[role]);
            // A receiver's clean exit before the plant told the end is a death too.
            let ended = out.join(omnifuzz_plant::process::END_OF_RUN_FILE).exists();
            let quit_early = exit.success() && !ended && role != Role::Plant;
            if (!exit.success() && o.supervise) || after_term || quit_early {
                events.push(event(role, FaultKind::Died, exit.to_string()));
            }
            let progressed = role != Role::Plant || log_size(out) > plant_log_at_start;
            match supervisor.on_exit(role, &exit, t, killed[role], progressed, ended) {
                Verdict::RunOver => {
                    return Ok(Supervised { plant_exit: exit, killed, events, injected, exits });
                }
                Verdict::Finished => finished[role] = true,
                Verdict::Ignore => {}
                Verdict::Restart { at_s } => {
                    restart_at[role] = Some(at_s);
                    if role == Role::Plant {
                        // Receivers that saw the dead plant's end of run come back with
                        // the new one (it does not count against their restart limit).
                        for r in [Role::Estimator, Role::Controller] {
                            if running.0[r].is_none() && restart_at[r].is_none() {
                                restart_at[r] = Some(at_s);
                            }
                        }
                    }
                }
                Verdict::Fail(why) => {
                    running.stop_all();
                    spawner.finish_log(role);
                    let log = spawner.log(role);
                    bail!("{why}; its log ({}):\n{}", log.display(), tail(&log, 15));
                }
            }
        }
        if stop.requested() && running.0[Role::Plant].is_none() {
            // The plant had died and awaited its restart, which a stop cancels: nobody is
            // left to end the run.
            running.stop_all();
            bail!(
                "stopped while the plant was down (dead, awaiting its restart): the run has no end to collect"
            );
        }
        if stop.requested() && !forwarded {
            // Each child leads a group of its own, out of the terminal's: a stop reaches
            // them (and what they forked) only forwarded.
            running.signal_all(Signal::INT);
            running.signal_all(Signal::CONT);
            forwarded = true;
        }
        progress.tick();
        // The launcher is off the loop's path: a coarse poll of its children is enough.
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The launcher's hold on its namespace: an exclusive lock on a file named after it, held
/// for the run and released by the OS however the launcher ends. A second `omnifuzz run`
/// in the same namespace is refused at once, instead of both losing a role claim each.
///
/// The file is removed when the lock is dropped (a launcher killed outright leaves it,
/// unlocked, for the next run of that namespace to take and remove), so runs with fresh
/// namespaces do not pile files up in `/tmp`. Removing it is safe because
/// a lock only counts on the file the path names: one taken on a file removed meanwhile is
/// let go and taken again on the new one.
///
/// ```
/// use omnifuzz::launcher::NamespaceLock;
/// let ns = format!("doc-lock-{}", std::process::id());
/// let lock = NamespaceLock::take(&ns)?;
/// assert!(NamespaceLock::take(&ns).is_err(), "a second run of the namespace is refused");
/// let path = lock.path().to_path_buf();
/// drop(lock);
/// assert!(!path.exists(), "the file went with the lock");
/// drop(NamespaceLock::take(&ns)?);
/// # Ok::<(), anyhow::Error>(())
/// ```
pub struct NamespaceLock(omnifuzz_common::lockfile::LockFile);

impl NamespaceLock {
    /// The lock file of `namespace`: in `/tmp` itself, never `$TMPDIR`. A namespace's
    /// services are global to the machine (iceoryx2's shared memory), so its lock must be
    /// too: two launchers with different `TMPDIR`s in one namespace would each take a lock
    /// of their own, then both fail on the other's services.
    pub fn path_of(namespace: &str) -> std::path::PathBuf {
        std::path::Path::new("/tmp").join(format!("omnifuzz-{namespace}.lock"))
    }

    /// Takes the lock of `namespace`, or says who has it.
    pub fn take(namespace: &str) -> anyhow::Result<NamespaceLock> {
        let path = Self::path_of(namespace);
        match omnifuzz_common::lockfile::LockFile::take(&path, false)
            .with_context(|| format!("cannot lock {}", path.display()))?
        {
            Some(lock) => Ok(NamespaceLock(lock)),
            None => bail!(
                "another omnifuzz run is using namespace '{namespace}' (it holds {}): give this one its own --namespace",
                path.display()
            ),
        }
    }

    /// The lock file.
    pub fn path(&self) -> &std::path::Path {
        self.0.path()
    }
}
