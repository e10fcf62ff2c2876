//! The `link` phase of `omnifuzz bench`: the loop split across a network link, beside what
//! zenoh itself costs on that link. In two network namespaces joined by a veth pair (as
//! `omnifuzz run --remote controller --netns` makes them), first zenoh's own ping-pong at
//! the loop's rate (one-way = half a round trip, the bridge's zenoh settings and payload
//! size), then the real loop with the controller behind the bridges, then the same loop
//! with our controller and our plant on zenoh themselves (`--direct`). The bridged hop to
//! judge is the return hop: command published on the far side → taken by the plant, i.e.
//! an iceoryx2 hop into the far bridge, zenoh, an iceoryx2 hop out of the near one;
//! direct, zenoh alone and the plant's thread woken by zenoh's.
//!
//! Both over mutual TLS, as a split run's link is by default; the ping-pong and the
//! bridged loop then run again over plain TCP (`--insecure-tcp`), so what authenticating
//! the peer costs is measured side by side.
//!
//! One machine, so CLOCK_MONOTONIC is shared by both namespaces and one-way times are
//! sound here; between real hosts only round trips are (docs/distributed.md).

use std::path::Path;
use std::process::Command;

use anyhow::{Context, bail};
use omnifuzz_common::latency::LatencyStats;
use omnifuzz_common::signals::Termination;
use serde::Serialize;

use omnifuzz_bridge::process::{RoundTrip, Stages};

use omnifuzz_launcher::network::NetnsPair;
use omnifuzz_launcher::{Placement, RealtimeOptions};

/// The TCP port the phase's zenoh sessions meet on (inside its own namespaces).
const PORT: u16 = 7447;

/// What the link phase measured at one rate.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LinkResult {
    /// zenoh's own one-way time: half its ping-pong round trip, the answer taken by the
    /// pinger's application thread, as zenoh's `z_ping` takes it.
    pub zenoh_one_way: LatencyStats,
    /// The same round trips timed in zenoh's callback, before the pinger's thread wakes:
    /// the transport alone (a floor no application reaches).
    pub zenoh_one_way_callback: LatencyStats,
    /// Pings not answered within their period.
    pub unanswered_pings: u64,
    /// The split loop's return hop: the bridged hop.
    pub bridged_return_hop: LatencyStats,
    /// The split loop's controller hop (estimate over the link, the controller's step,
    /// its command published on the far side).
    pub bridged_controller_hop: LatencyStats,
    /// The split loop, frame published to command taken.
    pub bridged_loop: LatencyStats,
    /// Its ticks and deadline misses.
    pub ticks: u64,
    /// Deadline misses of the split loop.
    pub deadline_misses: u64,
    /// Its outcome.
    pub outcome: String,
    /// The bridged return hop taken apart: the far bridge's take and send of each
    /// command, its transit and the near bridge's publish (`None` if a bridge's report
    /// could not be read).
    pub return_stages: Option<ReturnStages>,
    /// The same loop with our controller on zenoh itself (`run --direct`).
    pub direct: DirectLoop,
    /// The ping-pong and the bridged loop again over plain TCP (`--insecure-tcp`): beside
    /// the fields above (mutual TLS, a split run's default), what authenticating the peer
    /// costs.
    pub insecure_tcp: InsecureTcp,
}

/// The link phase's measures over plain TCP.
#[derive(Debug, Clone, Default, Serialize)]
pub struct InsecureTcp {
    /// zenoh's own one-way time, as [`LinkResult::zenoh_one_way`].
    pub zenoh_one_way: LatencyStats,
    /// Pings not answered within their period.
    pub unanswered_pings: u64,
    /// The bridged loop's return hop.
    pub bridged_return_hop: LatencyStats,
    /// Its deadline misses.
    pub deadline_misses: u64,
}

/// The split loop with a direct controller and plant: no bridge, no iceoryx2 hop on the
/// link's way.
#[derive(Debug, Clone, Default, Serialize)]
pub struct DirectLoop {
    /// Command stamped as it is handed to zenoh → taken by the plant: zenoh, and the
    /// wake-up of the plant's thread by zenoh's.
    pub return_hop: LatencyStats,
    /// Estimate published → command handed to zenoh (zenoh the other way, the step).
    pub controller_hop: LatencyStats,
    /// Frame published → command taken.
    pub whole_loop: LatencyStats,
    /// Its ticks.
    pub ticks: u64,
    /// Its deadline misses.
    pub deadline_misses: u64,
    /// Its outcome.
    pub outcome: String,
}

/// The stages of a command's way from the far controller to the plant, as the bridges
/// time them; the plant's own wake-up is what the return hop leaves over.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct ReturnStages {
    /// The controller's publish → the far bridge took the command (the controller's
    /// send and notification, the bridge's wake-up).
    pub far_take: RoundTrip,
    /// Taken → handed to zenoh.
    pub far_send: RoundTrip,
    /// zenoh: the far bridge's put → the near bridge's callback.
    pub transit: RoundTrip,
    /// The callback → published to the plant.
    pub near_publish: RoundTrip,
}

impl ReturnStages {
    /// Read from a split run's `summary.json` `network` section. A bridge's stages cover
    /// every topic it carries: with the controller alone remote (as this phase runs it),
    /// the far bridge sends and the near one receives commands only, so these are the
    /// commands' stages.
    fn of(network: &serde_json::Value) -> Option<ReturnStages> {
        let stages = |bridge: &str| -> Option<Stages> {
            serde_json::from_value(network.get(bridge)?.get("stages")?.clone()).ok()
        };
        let (far, near) = (stages("bridge_far")?, stages("bridge_near")?);
        Some(ReturnStages {
            far_take: far.take,
            far_send: far.send,
            transit: near.transit,
            near_publish: near.publish,
        })
    }
}

/// Runs the phase; `dir` gets `zenoh_one_way.hgrm`, the ping-pong logs and the loops' run
/// directories `link-loop/` (bridged) and `direct-loop/`.
#[allow(clippy::too_many_arguments)]
pub fn measure(
    rate: f64,
    duration_s: f64,
    dir: &Path,
    scenario: &str,
    seed: Option<u64>,
    namespace: &str,
    placement: Placement,
    realtime: &RealtimeOptions,
    stop: &Termination,
) -> anyhow::Result<LinkResult> {
    // Each part of the phase is waited for whole: a stop between (or during) them ends it.
    let go_on = || if stop.requested() { bail!("interrupted") } else { Ok(()) };
    let exe = omnifuzz_launcher::ThisExecutable::get()?;
    // Left to the OS, as the bridges are.
    let pin: Vec<String> = Vec::new();
    // zenoh's own ping-pong over mutual TLS (as a split run's link is by default), then
    // over plain TCP: what authenticating the peer costs, side by side.
    let ping_pong = |tls: bool| -> anyhow::Result<(LatencyStats, LatencyStats, u64)> {
        let pair = NetnsPair::create(std::process::id())?;
        let certs = if tls { Some(omnifuzz_launcher::network::LinkCerts::make(dir)?) } else { None };
        let scheme = if tls { "quic" } else { "tcp" };
        let endpoint = format!("{scheme}/{}:{PORT}", pair.near_addr);
        let link = format!("{namespace}-pingpong");
        let tag = if tls { "" } else { "-tcp" };
        let spawn =
            |side: &str, ns: &str, flag: &str| -> anyhow::Result<omnifuzz_launcher::children::KillOnDrop> {
                let log = dir.join(format!("zenoh-{side}{tag}.log"));
                let log_file = std::fs::File::create(&log)
                    .with_context(|| format!("cannot create {}", log.display()))?;
                let (me, peer) = if side == "ping" { ("near", "far") } else { ("far", "near") };
                let security = omnifuzz_launcher::network::end_args(certs.as_ref(), me, peer);
                let mut c = Command::new("ip");
                c.args(["netns", "exec", ns])
                    .args(&pin)
                    .arg(&exe.program)
                    .args(["zenoh-ping-pong", "--side", side, "--link", &link, flag, &endpoint])
                    .args(&security)
                    .args(["--rate", &rate.to_string(), "--duration", &duration_s.to_string()])
                    .arg("--out")
                    .arg(dir.join(format!("zenoh_one_way{tag}.hgrm")))
                    .args(["--parent", &std::process::id().to_string()])
                    .stdin(std::process::Stdio::null())
                    .stderr(log_file);
                Ok(omnifuzz_launcher::children::KillOnDrop(
                    omnifuzz_launcher::contain::spawn(&mut c).context("cannot start zenoh-ping-pong")?,
                ))
            };
        let pong = spawn("pong", &pair.far, "--connect")?;
        let mut ping = spawn("ping", &pair.near, "--listen")?;
        let status = loop {
            if let Some(status) = ping.0.try_wait()? {
                break status;
            }
            go_on()?;
            // Off the measured path (the ping times itself): a coarse poll is enough.
            std::thread::sleep(std::time::Duration::from_millis(20));
        };
        drop(pong);
        if !status.success() {
            let log = dir.join(format!("zenoh-ping{tag}.log"));
            bail!("the zenoh ping failed ({status}): {}", omnifuzz_launcher::progress::tail(&log, 10));
        }
        let report = dir.join(format!("zenoh_one_way{tag}.json"));
        let text = std::fs::read_to_string(&report).context("the ping's report")?;
        let v: serde_json::Value = serde_json::from_str(&text)?;
        let stats = |k: &str| {
            serde_json::from_value::<LatencyStats>(v[k].clone()).with_context(|| format!("the ping's {k}"))
        };
        Ok((stats("one_way")?, stats("one_way_callback")?, v["unanswered"].as_u64().unwrap_or(0)))
    };
    let (one_way, one_way_callback, unanswered) = ping_pong(true)?;
    go_on()?;
    let (one_way_tcp, _, unanswered_tcp) = ping_pong(false)?;
    go_on()?;
    let split = |direct: bool, insecure_tcp: bool| {
        let name = match (direct, insecure_tcp) {
            (true, _) => "direct",
            (false, false) => "link",
            (false, true) => "link-tcp",
        };
        let phase = super::rig::LoopPhase { scenario, seed, placement, realtime, rate_hz: rate, duration_s };
        let namespace = format!("{namespace}-{name}-{}", super::rate_label(rate).replace('.', "_"));
        let rig = super::rig::loop_rig(&phase, dir.join(format!("{name}-loop")), namespace);
        let rig = super::rig::split_rig(rig, PORT, direct, insecure_tcp);
        omnifuzz_launcher::run(&rig.options()?, &omnifuzz_launcher::NoProducts)
    };
    let summary = split(false, false)?;
    go_on()?;
    let tcp = split(false, true)?;
    go_on()?;
    let d = split(true, false)?;
    go_on()?;
    let direct = DirectLoop {
        return_hop: d.timing.return_hop,
        controller_hop: d.timing.controller_hop,
        whole_loop: d.timing.whole_loop,
        ticks: d.ticks,
        deadline_misses: d.deadline_misses,
        outcome: d.sim.outcome.name().to_string(),
    };
    let t = &summary.timing;
    Ok(LinkResult {
        zenoh_one_way: one_way,
        zenoh_one_way_callback: one_way_callback,
        unanswered_pings: unanswered,
        insecure_tcp: InsecureTcp {
            zenoh_one_way: one_way_tcp,
            unanswered_pings: unanswered_tcp,
            bridged_return_hop: tcp.timing.return_hop,
            deadline_misses: tcp.deadline_misses,
        },
        bridged_return_hop: t.return_hop,
        bridged_controller_hop: t.controller_hop,
        bridged_loop: t.whole_loop,
        ticks: summary.ticks,
        deadline_misses: summary.deadline_misses,
        outcome: summary.sim.outcome.name().to_string(),
        return_stages: summary.network.as_ref().and_then(ReturnStages::of),
        direct,
    })
}
