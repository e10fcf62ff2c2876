//! One run, start to end: check what it asks, start the children, watch them, collect.

use std::time::Duration;

use anyhow::{Context, bail};
use omnifuzz_common::link_security::{FAR, NEAR};
use omnifuzz_common::mode::Role;
use omnifuzz_common::process::ProcessOptions;
use omnifuzz_common::realtime::RealtimeRequest;
use omnifuzz_common::signals::Termination;
use omnifuzz_plant::process::PlantOptions;

use crate::boards;
use crate::check::Checked;
use crate::child::{ChildOptions, RoleOptions};
use crate::children::{Helpers, Running, Spawner};
use crate::collect;
use crate::collect::LoopSummary;
use crate::faults::{FaultEvent, FaultKind};
use crate::namespace_lock::NamespaceLock;
use crate::network::{self, LinkSchedule, NetnsPair};
use crate::options::RunOptions;
use crate::placement::describe_cpus;
use crate::progress::tail;
use crate::rogue;
use crate::roles::PerRole;
use crate::split::{BridgePair, SplitLink, direct_controller, endpoint, forget_end_of_run};
use crate::supervise::Exit;
use crate::watch::{Network, Supervised, log_stamp, supervise_loop};

/// What a run leaves for its [`Products`]: how it was asked, the effective scenario, a
/// sample of its rows, its directory.
pub struct Collected<'a> {
    /// What the run was asked.
    pub options: &'a RunOptions,
    /// The scenario as it ran (overrides applied).
    pub scenario: &'a omnifuzz_common::scenario::Scenario,
    /// The rows the figures are drawn from ([`crate::sample::PlotRows`]).
    pub rows: Vec<omnifuzz_common::record::CycleRow>,
    /// The run directory.
    pub out: &'a std::path::Path,
}

/// What is made of a run once its logs are collected and `summary.json` written: the
/// figures and the MCAP file of the `omnifuzz` crate. The launcher itself draws nothing, so
/// it depends on no plotting or MCAP library.
pub trait Products {
    /// Writes what `run.options` asks for (plots, `run.mcap`) into `run.out`, and marks it
    /// in `summary`.
    fn write(&self, run: &Collected<'_>, summary: &mut LoopSummary) -> anyhow::Result<()>;
}

/// No products: the logs and `summary.json` alone (what a test plan's case or a
/// conformance run needs).
pub struct NoProducts;

impl Products for NoProducts {
    fn write(&self, _: &Collected<'_>, _: &mut LoopSummary) -> anyhow::Result<()> {
        Ok(())
    }
}

/// Runs the loop and writes the results, then `products`; returns the summary.
pub fn run(o: &RunOptions, products: &dyn Products) -> anyhow::Result<LoopSummary> {
    let Checked { scenario: s, cpus, warnings, namespace, out } = crate::check::check(o)?;
    let namespace_lock = NamespaceLock::take(&namespace)?;
    let far_namespace = format!("{namespace}-far");
    let remote_roles: Vec<Role> = o.remote.as_ref().map(|r| r.roles.clone()).unwrap_or_default();
    let direct = o.remote.as_ref().is_some_and(|r| r.direct);
    let mut link = LinkSchedule::new(&o.partitions, &o.losses);
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    for w in &warnings {
        crate::note!("warning: {w}");
    }
    let stop = Termination::install()?;
    let context = crate::meta::RunMeta::now();
    let before = crate::machine::Snapshot::take();
    let scenario_path = out.join("scenario.toml");
    let effective = s.to_effective_toml()?;
    // The run as it is to be repeated: `omnifuzz run <out>/rig.toml` (the scenario inline,
    // so the file means the same from anywhere).
    let rig_path = out.join("rig.toml");
    let rig_text = crate::rig::Rig {
        scenario: crate::catalog::ScenarioSource::Inline(Box::new(
            omnifuzz_common::scenario::Scenario::from_toml_str(&effective, "the effective scenario")?,
        )),
        output: crate::rig::OutputSpec { dir: Some(out.clone()), ..crate::rig::Rig::from(o).output },
        ..crate::rig::Rig::from(o)
    }
    .to_toml()?;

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
    crate::output::write_whole(&rig_path, rig_text.as_bytes())?;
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
        let pil = o.pil.clone().filter(|_| role.role() == Role::Controller);
        ChildOptions { process, report: Some(report), parent: Some(std::process::id()), role, link, pil }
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
    summary.interrupted_by = stop.signal();
    summary.faults.never_injected = collect::unfired(o, &summary.faults.events, summary.elapsed_s);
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
    // Judged where the loop ran too: a neighbour pinned there disturbs it unseen machine-wide.
    let loop_cpus = crate::placement::confined_to(&cpus);
    summary.conditions =
        Some(crate::machine::Snapshot::take().conditions_on(&before, "run", loop_cpus.as_deref()));
    crate::output::write_summary(&summary, &out.join("summary.json"))?;
    // Read; not a result of the run.
    forget_end_of_run(&out)?;
    products.write(&Collected { options: o, scenario: &s, rows: plot_rows, out: &out }, &mut summary)?;
    drop(namespace_lock);
    Ok(summary)
}
