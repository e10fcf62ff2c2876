//! The command line: every argument definition of `omnifuzz` (and of the per-process
//! shims), and the dispatch from parsed arguments to the library. Arguments become the
//! library's option types here, once; nothing below this module parses a flag.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use omnifuzz_common::ipc::WaitMode;
use omnifuzz_common::mode::{Mode, Role};
use omnifuzz_common::process::ProcessOptions;
use omnifuzz_common::realtime::{RealtimeRequest, parse_cpu_list};
use omnifuzz_common::scenario::ControllerKind;
use omnifuzz_plant::process::PlantOptions;

use crate::child::{ChildOptions, RoleOptions};
use crate::launcher::{Placement, RealtimeOptions, RunOptions};

/// omnifuzz — a hardware-in-the-loop stand-in and timing benchmark for a fuzzy-controlled
/// omnidirectional robot that dodges a moving obstacle (Asadi et al., "Fuzzy Control of a
/// Mobile Robot in a Dynamic Environment").
#[derive(Debug, Parser)]
#[command(version, about, long_about = None)]
pub struct Cli {
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Inspect, evaluate and plot Mamdani fuzzy systems stored as MATLAB .fis files.
    #[command(subcommand)]
    Fis(FisCommand),
    /// Run a scenario in one process (plant → estimator → controller, cycle by cycle) and
    /// write summary.json, trajectory.csv, measurements.csv and the paper's figures.
    Sim(SimArgs),
    /// Run the three-process loop (plant, estimator, controller over iceoryx2) and report
    /// like `sim` plus per-hop latencies, jitter (how late each tick woke, as percentiles)
    /// and deadline misses.
    Run(Box<RunArgs>),
    /// Extended Kalman filter tools.
    #[command(subcommand)]
    Ekf(EkfCommand),
    /// Convert a run directory's logs for other tools.
    #[command(subcommand)]
    Export(ExportCommand),
    /// Print a running loop's messages as they pass, one JSON object per line, without
    /// disturbing it (a passive subscriber: no claim, and a slow reader never blocks the
    /// loop). Ends at the plant's end of run, after --count messages, or when nothing
    /// arrives for --timeout seconds.
    Echo(EchoArgs),
    /// Serve a running loop to Foxglove over its WebSocket protocol (foxglove.websocket.v1):
    /// in Foxglove, "Open connection" → "Foxglove WebSocket" → ws://HOST:PORT. A passive
    /// subscriber like `echo`; the loop never waits for it.
    View(ViewArgs),
    /// Timing benchmark: at each rate, the OS timer floor, a raw iceoryx2 hop, a raw ring
    /// of three processes and the real loop, side by side; tables, ratios, .hgrm files,
    /// bench.json and plots.
    ///
    /// Per rate the phases run one after the other, each for --duration seconds, with the
    /// same placement, scheduling and memory locking. Deadline misses are judged against
    /// the timer floor's own late wake-ups (on a kernel without PREEMPT_RT even an idle
    /// periodic thread sometimes wakes a whole period late) and beside the raw ring's (three
    /// processes passing bare messages round the loop's path, doing nothing else).
    Bench(BenchArgs),
    /// Navigation quality: many scenarios × several controllers, simulated in one process
    /// on every core, with success rates, clearances and times compared.
    ///
    /// Cases come from scenario files (or directories of them) and from randomized
    /// families (--count): an obstacle timed to meet the robot on its straight path
    /// (constant velocity, a circle, random acceleration) and controls the straight line
    /// clearly misses, starts and targets anywhere in the camera's view, each with a camera
    /// drop rate. Writes sweep.csv (a row per run), sweep.json (per controller and group:
    /// success rate with a 95% interval, collisions, clearance p5/median, time to goal),
    /// speed.json, sweep.png, and failures/ (the cases some controller did not reach, as
    /// scenario files for `omnifuzz sim`). The same seed gives the same sweep.csv whatever
    /// --threads is.
    Sweep(SweepArgs),
    /// Check a process of your own against the protocol: run it as the controller or the
    /// estimator beside our other two, through a fixed battery of runs, and judge each.
    ///
    /// The checks: answers every frame exactly once (right epoch and cycle); only valid
    /// messages (version, finite, in range); exits 0 after the end of run; the closed-loop
    /// outcome on the scenario (reached, clearance); ignores forged traffic (a lockstep run
    /// with a rogue publisher equals the clean one row by row); meets the deadline at the
    /// scenario's rate (with its hop's p50/p99); follows a plant restart; exits 128 + 15 on
    /// SIGTERM; comes back after SIGKILL. About 25 s. Writes conformance.json and each
    /// run's directory; exits 1 if a check fails, 3 if none failed but one could not be
    /// judged (the deadline, when the machine was disturbed in each of its three
    /// realtime runs: other tenants' steal, say). The candidate gets the environment of
    /// docs/protocol.md, "Writing your own process".
    Conformance(ConformanceArgs),
    /// Run a test plan: a list of loop runs (scenario × mode × injected faults — kills,
    /// stalls, SIGTERMs, forged messages — × your own processes) each with pass criteria
    /// (outcome, min clearance, recovery cycles, deadline misses), one after the other.
    ///
    /// Writes each case's run directory under --out and, with --junit, JUnit XML for CI.
    /// Exits 1 if a case fails. The format: docs/testing.md; the shipped plan:
    /// plans/paper.toml.
    Test(TestArgs),
    /// Carry a loop between two hosts over zenoh: run one bridge on each host, each told
    /// which roles run on the other one (`--remote`), one listening and one connecting.
    /// On each host the bridge claims the other host's roles, so the processes there see
    /// a whole loop; or, on the controller's host, `--as-controller` runs our controller
    /// on zenoh itself. Exits 0 once the run's end has crossed (docs/distributed.md).
    #[cfg(feature = "zenoh")]
    Bridge(BridgeArgs),
    /// Make the certificates of a zenoh link: an authority (ca.pem, and ca.key to sign more
    /// names later) and, for each end, NAME.pem and NAME.key. Copy ca.pem and one end's
    /// pair to each host, keep ca.key off them; `bridge --tls DIR` then lets in only the
    /// peer whose certificate this authority signed with the expected name
    /// (docs/distributed.md, "Who is on the link").
    #[cfg(feature = "zenoh")]
    Certs(CertsArgs),
    /// One side of zenoh's own ping-pong that `bench --phases link` measures.
    #[cfg(feature = "zenoh")]
    #[command(hide = true)]
    ZenohPingPong(PingPongArgs),
    /// A third peer on a split run's link (started by `run --intruder`).
    #[cfg(feature = "zenoh")]
    #[command(hide = true)]
    ZenohIntruder(IntruderArgs),
    /// One side of the raw iceoryx2 hop `bench` measures (started by `bench`).
    #[command(hide = true)]
    RawHop(RawHopArgs),
    /// One loop process, as `omnifuzz run` starts it.
    #[command(hide = true)]
    Child(ChildArgs),
}

/// `omnifuzz test`.
#[derive(Debug, clap::Args)]
pub struct TestArgs {
    /// The plan (TOML).
    pub plan: std::path::PathBuf,
    /// Write JUnit XML here.
    #[arg(long, value_name = "FILE")]
    pub junit: Option<std::path::PathBuf>,
    /// Where the cases' run directories go [default: runs/test-<plan name>].
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
}

/// `omnifuzz conformance`.
#[derive(Debug, clap::Args)]
pub struct ConformanceArgs {
    /// The role the candidate plays.
    #[arg(long, value_parser = ["controller", "estimator"])]
    pub role: String,
    /// The scenario of every run (built-in name or TOML path).
    #[arg(long, default_value = "case-a")]
    pub scenario: String,
    /// Where the runs go [default: runs/conformance-<role>].
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    /// The closed-loop check's least clearance to the obstacle, m.
    #[arg(long, default_value_t = 0.1)]
    pub min_clearance: f64,
    /// The deadline check's most missed ticks, % (the timer floor of a VM without
    /// PREEMPT_RT is a few hundredths of a percent).
    #[arg(long, default_value_t = 1.0)]
    pub max_miss_pct: f64,
    /// The candidate's command line, after `--`: `-- python3 controller.py --gain 2`.
    #[arg(last = true, required = true, value_name = "COMMAND")]
    pub command: Vec<String>,
}

/// `omnifuzz sweep`.
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// Scenario files or directories of them (their *.toml), run besides the generated cases.
    pub scenarios: Vec<PathBuf>,
    /// Generated cases, at most 1 000 000 [default: 200 without scenario files, else 0].
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=1_000_000))]
    pub count: Option<u32>,
    /// Seed of the generated cases (case i is a function of the seed and i alone).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The families the generated cases take turns in: constant-velocity, circular,
    /// random-acceleration (obstacles timed to meet the robot; 80%) and control (a straight
    /// line misses by 1.5 m or more; 20%).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "constant-velocity,circular,random-acceleration,control"
    )]
    pub families: Vec<crate::sweep::families::Family>,
    /// Camera drop rates each generated case draws one of.
    #[arg(long, value_delimiter = ',', default_values_t = [0.0, 0.2, 0.5])]
    pub drop_rates: Vec<f64>,
    /// Controllers to compare: fuzzy (the default reading), fuzzy-paper (the paper's inputs
    /// and Table 3 read literally), potential-field (Ge & Cui 2002), or a TOML file of
    /// [controller] fields (fis/ablation/ has the steps from one to the other);
    /// append :truth to feed one the true obstacle state instead of the EKF's estimate.
    #[arg(long, value_delimiter = ',', default_value = "fuzzy,fuzzy-paper,potential-field")]
    pub controllers: Vec<String>,
    /// Worker threads, 1 to 1024 (no more are used than there are runs) [default: one per
    /// CPU].
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=1024))]
    pub threads: Option<u16>,
    /// Output directory.
    #[arg(long, default_value = "runs/sweep")]
    pub out: PathBuf,
    /// Skip the plot.
    #[arg(long)]
    pub no_plots: bool,
}

/// `omnifuzz bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Loop rates to measure, Hz.
    #[arg(long, value_delimiter = ',', default_value = "1000,2000,5000,10000")]
    pub rates: Vec<f64>,
    /// Seconds each phase runs at each rate (the whole run takes about rates × phases × this;
    /// the link phase counts three: zenoh's ping-pong, the bridged and the direct loop).
    #[arg(long, default_value_t = 30.0)]
    pub duration: f64,
    /// Output directory.
    #[arg(long, default_value = "runs/bench")]
    pub out: PathBuf,
    /// The loop's scenario; `bench` keeps the robot moving for a day.
    #[arg(long, default_value = "bench")]
    pub scenario: String,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Which phases to run at each rate.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [crate::bench::Phase::TimerFloor, crate::bench::Phase::RawHop, crate::bench::Phase::RawRing, crate::bench::Phase::Loop])]
    pub phases: Vec<crate::bench::Phase>,
    /// same-core: every process (and the timer floor) on one CPU; spread: left to the OS.
    #[arg(long, value_enum, default_value_t = PlacementArg::SameCore)]
    pub placement: PlacementArg,
    /// Prefix of the iceoryx2 service names [default: omnifuzz-bench-<pid>].
    #[arg(long)]
    pub namespace: Option<String>,
    /// Skip the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Real-time settings.
    #[command(flatten)]
    pub realtime: RealtimeArgs,
}

/// `omnifuzz raw-hop` (hidden).
#[derive(Debug, clap::Args)]
pub struct RawHopArgs {
    /// Which side.
    #[arg(long, value_enum)]
    pub side: crate::bench::raw_hop::Side,
    /// The services' namespace.
    #[arg(long)]
    pub namespace: String,
    /// Frames per second.
    #[arg(long)]
    pub rate: f64,
    /// How long, s.
    #[arg(long)]
    pub duration: f64,
    /// Where the report goes.
    #[arg(long)]
    pub out: PathBuf,
    /// The bench that started this side: it stops when the bench dies.
    #[arg(long)]
    pub parent: Option<u32>,
    /// Real-time settings.
    #[command(flatten)]
    pub realtime: ProcessRealtimeArgs,
}

/// `omnifuzz bridge`.
#[cfg(feature = "zenoh")]
#[derive(Debug, clap::Args)]
pub struct BridgeArgs {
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

/// How a zenoh link authenticates its peer: the argument group of every command that opens
/// one (`bridge`, the plant's `--zenoh-listen`, `zenoh-ping-pong`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LinkSecurityArgs {
    /// Mutual TLS with the certificates in DIR, as `omnifuzz certs` writes them: DIR/ca.pem
    /// (the authority), this end's DIR/<name>.pem and DIR/<name>.key. Endpoints are
    /// quic/<host>:<port> (TLS 1.3 is QUIC's handshake); only a peer whose certificate the authority signed, with the
    /// name --tls-peer, is let in.
    #[arg(long, value_name = "DIR", conflicts_with = "insecure_tcp")]
    pub tls: Option<PathBuf>,
    /// This end's name on the link, its certificate's common name [default: near on the
    /// plant's host, far on the other].
    #[arg(long, value_name = "NAME", requires = "tls", conflicts_with = "insecure_tcp")]
    pub tls_name: Option<String>,
    /// The name the peer's certificate must carry [default: far on the plant's host, near
    /// on the other].
    #[arg(long, value_name = "NAME", requires = "tls", conflicts_with = "insecure_tcp")]
    pub tls_peer: Option<String>,
    /// Plain TCP (tcp/<host>:<port>), nobody authenticated: anyone who reaches the port can
    /// join the link and drive the robot. For a network you trust, or to measure what TLS
    /// costs; prints a warning.
    #[arg(long)]
    pub insecure_tcp: bool,
}

impl LinkSecurityArgs {
    /// The security of this end of a link (`plant_here`: the plant's host's end).
    pub fn resolve(&self, plant_here: bool) -> anyhow::Result<omnifuzz_common::link_security::LinkSecurity> {
        use omnifuzz_common::link_security::{FAR, LinkSecurity, NEAR, TlsIdentity};
        if self.insecure_tcp {
            return Ok(LinkSecurity::InsecureTcp);
        }
        let Some(dir) = &self.tls else {
            bail!(
                "the link needs --tls DIR (mutual TLS; `omnifuzz certs --out DIR` makes the certificates) or --insecure-tcp"
            )
        };
        let (me, peer) = if plant_here { (NEAR, FAR) } else { (FAR, NEAR) };
        let me = self.tls_name.as_deref().unwrap_or(me);
        let peer = self.tls_peer.as_deref().unwrap_or(if me == NEAR {
            FAR
        } else if me == FAR {
            NEAR
        } else {
            peer
        });
        Ok(LinkSecurity::Tls(TlsIdentity::in_dir(dir, me, peer)?))
    }
}

/// `omnifuzz certs`.
#[cfg(feature = "zenoh")]
#[derive(Debug, clap::Args)]
pub struct CertsArgs {
    /// The directory to write to (made, owner-only, if absent). If it already holds an
    /// authority (ca.pem and ca.key), that one signs the new names.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The names of the link's ends, one certificate each (letters, digits, '-', '_', '.').
    #[arg(value_name = "NAME", default_values_t = [omnifuzz_common::link_security::NEAR.to_string(), omnifuzz_common::link_security::FAR.to_string()])]
    pub names: Vec<String>,
    /// How long the certificates are valid, days (1–36500).
    #[arg(long, default_value_t = 365)]
    pub days: u32,
}

/// `omnifuzz zenoh-intruder` (hidden).
#[cfg(feature = "zenoh")]
#[derive(Debug, clap::Args)]
pub struct IntruderArgs {
    /// The link's name (its zenoh keys).
    #[arg(long)]
    pub link: String,
    /// The plant's end, host:port.
    #[arg(long)]
    pub target: String,
    /// What it tries to get in with.
    #[arg(long)]
    pub credentials: omnifuzz_bridge::intruder::Credentials,
    /// The link's authority certificate (public), for no-certificate.
    #[arg(long)]
    pub ca: Option<PathBuf>,
    /// Where it makes an authority of its own (other-authority).
    #[arg(long)]
    pub work: PathBuf,
    /// Its report (JSON), written when it stops.
    #[arg(long)]
    pub report: PathBuf,
    /// The launcher's pid: stop when it dies.
    #[arg(long)]
    pub parent: Option<u32>,
}

/// `omnifuzz zenoh-ping-pong` (hidden).
#[cfg(feature = "zenoh")]
#[derive(Debug, clap::Args)]
pub struct PingPongArgs {
    /// ping (measures, writes --out) or pong (answers until stopped).
    #[arg(long)]
    pub side: String,
    /// The zenoh key prefix.
    #[arg(long)]
    pub link: String,
    /// Endpoints to listen on.
    #[arg(long)]
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    #[arg(long)]
    pub connect: Vec<String>,
    /// How the link authenticates its peer.
    #[command(flatten)]
    pub security: LinkSecurityArgs,
    /// Pings per second.
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Seconds of pinging.
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// The ping's one-way histogram (.hgrm; a .json beside it has the percentiles).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The bench that started this end: it stops when the bench dies.
    #[arg(long)]
    pub parent: Option<u32>,
}

/// `omnifuzz child` (hidden): what the launcher starts.
#[derive(Debug, clap::Args)]
pub struct ChildArgs {
    /// plant, estimator or controller.
    pub role: Role,
    /// The effective scenario file the launcher wrote.
    #[arg(long)]
    pub scenario: PathBuf,
    /// The process's options (JSON, as `ChildOptions` serializes).
    #[arg(long)]
    pub options: String,
}

/// `omnifuzz sim`.
#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// A built-in scenario (case-a, case-b, case-c, patrol, soak, bench) or a TOML path.
    #[arg(long, default_value = "case-a")]
    pub scenario: String,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output directory [default: runs/<scenario>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Use this angle FIS instead of the scenario's: a .fis path, or a built-in system
    /// (angle, angle-paper, angle-swapped).
    #[arg(long)]
    pub angle_fis: Option<PathBuf>,
    /// Stop after this many simulated seconds (before the scenario's own timeout).
    #[arg(long)]
    pub duration: Option<f64>,
    /// The control law: fuzzy (the paper's) or potential-field (Ge & Cui's, the baseline)
    /// [default: the scenario's `controller.kind`, fuzzy].
    #[arg(long)]
    pub controller: Option<ControllerKind>,
    /// Feed the controller the obstacle's true state instead of the EKF's estimate, to
    /// separate what sensing costs from what control costs.
    #[arg(long)]
    pub truth: bool,
    /// Skip the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Also write run.mcap (robot pose, 3D scene, every cycle) for Foxglove.
    #[arg(long)]
    pub mcap: bool,
    /// Replay `run --chaos SECONDS` in this one process: kill a random role about every
    /// SECONDS of simulated time (a killed controller or estimator is silent 70 ms, then
    /// starts over; a killed plant resumes, and its new run resets the other two). Seeded
    /// by the scenario's seed: the same faults on every run. What the faults do to the
    /// robot, in seconds; how the processes survive them is `run --chaos`'s to show.
    #[arg(long, value_name = "SECONDS")]
    pub chaos: Option<f64>,
    /// Replay `run --chaos-stall SECONDS` likewise: a random role silent for 10 ms – 2 s
    /// about every SECONDS (a stalled plant skips those periods).
    #[arg(long, value_name = "SECONDS")]
    pub chaos_stall: Option<f64>,
    /// The cap on the logs.
    #[command(flatten)]
    pub budget: LogBudgetArgs,
}

/// The cap on what a run's or a sim's logs may take (`run`, `sim`).
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct LogBudgetArgs {
    /// Refuse to start when the logs would take more than this, MB (estimated from rate ×
    /// duration, ~700 bytes a cycle; the disk's free space is checked too) [default: 4000].
    #[arg(long, value_name = "MB", value_parser = clap::value_parser!(u64).range(1..))]
    pub max_log_mb: Option<u64>,
}

/// `omnifuzz run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// A built-in scenario (case-a, case-b, case-c, patrol, soak, bench) or a TOML path.
    #[arg(long, default_value = "case-a")]
    pub scenario: String,
    /// realtime: the plant ticks on absolute deadlines and a late command is a deadline
    /// miss; lockstep: the plant waits for every command (deterministic, equals `sim`).
    #[arg(long, default_value_t = Mode::Realtime)]
    pub mode: Mode,
    /// Loop rate, Hz [default: the scenario's, 1000].
    #[arg(long)]
    pub rate: Option<f64>,
    /// Stop after this many simulated seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// The control law: fuzzy (the paper's) or potential-field (Ge & Cui's, the baseline)
    /// [default: the scenario's `controller.kind`, fuzzy].
    #[arg(long)]
    pub controller: Option<ControllerKind>,
    /// Output directory [default: runs/<scenario>-<mode>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Prefix of the iceoryx2 service names [default: omnifuzz-<pid>].
    #[arg(long)]
    pub namespace: Option<String>,
    /// Skip the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Also write run.mcap (robot pose, 3D scene, every cycle and tick) for Foxglove.
    #[arg(long)]
    pub mcap: bool,
    /// same-core: pin all three processes to one CPU (measured fastest here, see the
    /// README); spread: let the OS place them.
    #[arg(long, value_enum, default_value_t = PlacementArg::SameCore)]
    pub placement: PlacementArg,
    /// The CPU for --placement same-core [default: the last one available].
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Inject SIGKILLs: PROCESS@SECONDS[,...] counted from the start of the processes, e.g.
    /// `controller@2.0,estimator@4.5` (PROCESS: plant, estimator, controller).
    #[arg(long)]
    pub kill: Option<String>,
    /// Restart a process that dies (at most 20 times a minute each, 0.5 s apart). A restarted
    /// plant continues the log with a new epoch; the others follow it.
    #[arg(long)]
    pub supervise: bool,
    /// With --supervise: a restarted plant starts from its last logged state instead of
    /// the scenario's start.
    #[arg(long, requires = "supervise")]
    pub resume: bool,
    /// Inject stalls: PROCESS@SECONDS:DURATION[,...] — SIGSTOP the process, SIGCONT it
    /// DURATION seconds later (alive but silent, as a starved or debugged process is).
    #[arg(long)]
    pub stall: Option<String>,
    /// Inject SIGTERMs: PROCESS@SECONDS[,...] — the polite stop, which a process must
    /// honour by exiting 128 + 15 promptly (with --supervise it is then restarted).
    #[arg(long)]
    pub term: Option<String>,
    /// Give up after this many seconds of wall time: stop every process and fail (so a
    /// loop that hangs, e.g. a lockstep plant waiting for a command that never comes, ends).
    #[arg(long, value_name = "SECONDS")]
    pub time_limit: Option<f64>,
    /// Soak test: SIGKILL a random process about every SECONDS (needs --supervise).
    #[arg(long, value_name = "SECONDS", requires = "supervise")]
    pub chaos: Option<f64>,
    /// Soak test: stall a random process about every SECONDS, for 10 ms to 2 s.
    #[arg(long, value_name = "SECONDS")]
    pub chaos_stall: Option<f64>,
    /// Forge messages from a rogue publisher in the namespace while the loop runs: ends of
    /// run, jumps of epoch and cycle, teleports, ghost obstacles, full-torque commands. Only
    /// each role's claimed publisher is believed, so all must be rejected (counted in
    /// summary.json's foreign_messages).
    #[arg(long)]
    pub rogue: bool,
    /// Run these roles (controller, estimator, or both, comma-separated) as if on another
    /// host: in their own namespace, behind a pair of zenoh bridges (needs the `zenoh`
    /// feature; see docs/distributed.md).
    #[arg(long, value_delimiter = ',', value_name = "ROLES")]
    pub remote: Vec<Role>,
    /// With --remote: put each side in a network namespace of its own, joined by a veth
    /// pair (root; removed after the run), instead of bridging over loopback.
    #[arg(long, requires = "remote")]
    pub netns: bool,
    /// Run your own controller instead of ours: a command line, quoted as one argument
    /// ("python3 my_controller.py --gain 2"). It is started (and restarted, under
    /// --supervise) with OMNIFUZZ_NAMESPACE, OMNIFUZZ_SCENARIO and the rest of the
    /// contract of docs/protocol.md "Writing your own process"; its output goes to
    /// controller.log. `omnifuzz conformance` checks it first.
    #[arg(long, value_name = "COMMAND")]
    pub controller_cmd: Option<String>,
    /// Run your own estimator instead of ours (as --controller-cmd).
    #[arg(long, value_name = "COMMAND")]
    pub estimator_cmd: Option<String>,
    /// With --remote controller: run our controller on zenoh itself (`omnifuzz bridge
    /// --as-controller`), one process on its side instead of a bridge and an iceoryx2
    /// controller, and the plant on zenoh itself too: frames and commands cross with no
    /// iceoryx2 hop, estimates with one (the estimator → a relay thread in the plant).
    /// Not with --controller-cmd; --fifo applies to the controller (and the plant's own
    /// thread), --spin to the plant's wait for commands.
    #[arg(long, requires = "remote", conflicts_with = "controller_cmd")]
    pub direct: bool,
    /// With --remote: the port the plant's side listens on for the other end (UDP for QUIC, TCP with --insecure-tcp).
    #[arg(long, default_value_t = 7447, requires = "remote", value_parser = clap::value_parser!(u16).range(1..))]
    pub zenoh_port: u16,
    /// With --remote: plain TCP instead of mutual TLS. The launcher otherwise makes an
    /// authority for the run alone (its key never written) and a certificate for each
    /// end, so only the processes it starts can join the link; over plain TCP anyone who
    /// reaches the port can, and drive the robot. To measure what TLS costs; warns.
    #[arg(long, requires = "remote")]
    pub insecure_tcp: bool,
    /// With --remote: start a third peer on the far side of the link for each of these
    /// credentials (no-certificate, other-authority, insecure-tcp), forging hellos,
    /// commands and ends of run from every session id it overhears. Its report is
    /// intruder-<credentials>.json; a run it got into (or that has no report of it) is
    /// contested, over any security.
    #[arg(long, requires = "remote", value_delimiter = ',', hide = true)]
    pub intruder: Vec<String>,
    /// With --netns: take the link down at START for DURATION seconds: START:DURATION[,...].
    #[arg(long, requires = "netns")]
    pub partition: Option<String>,
    /// With --netns: drop PERCENT of the packets each way from START for DURATION seconds:
    /// START:DURATION:PERCENT[,...].
    #[arg(long, requires = "netns")]
    pub loss: Option<String>,
    /// Real-time settings.
    #[command(flatten)]
    pub realtime: RealtimeArgs,
    /// The cap on the logs.
    #[command(flatten)]
    pub budget: LogBudgetArgs,
}

/// Real-time settings of the three loop processes.
#[derive(Debug, Clone, clap::Args)]
pub struct RealtimeArgs {
    /// Run each process's cycle loop under SCHED_FIFO at this priority (1–99). Needs root
    /// or CAP_SYS_NICE; if the OS refuses, each process says so and carries on time-shared.
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(u8).range(1..=99))]
    pub fifo: Option<u8>,
    /// Confine the three processes to these CPUs (as `taskset -c` takes them: 1, 0-1, 0,2);
    /// overrides --placement. With --spin and three or more CPUs, each process gets one.
    #[arg(long, value_name = "CPUS")]
    pub pin: Option<String>,
    /// Busy-poll the message queues instead of sleeping on events. Only worth it with a
    /// CPU per process; refused with --fifo when CPUs would be shared.
    #[arg(long)]
    pub spin: bool,
    /// Do not mlockall (by default each process locks and pre-faults its memory before
    /// its loop, so the loop takes no page faults).
    #[arg(long)]
    pub no_mlock: bool,
}

impl RealtimeArgs {
    /// The launcher's real-time options.
    pub fn options(&self) -> anyhow::Result<RealtimeOptions> {
        Ok(RealtimeOptions {
            fifo: self.fifo,
            pin: self.pin.as_deref().map(cpu_list).transpose()?,
            spin: self.spin,
            no_mlock: self.no_mlock,
        })
    }
}

/// The roles run by someone else's program, from their command lines (`--estimator-cmd`,
/// `--controller-cmd`, or a plan's `estimator_cmd`, `controller_cmd`: `flags` names them).
pub fn external_commands(
    estimator: Option<&str>,
    controller: Option<&str>,
    flags: [&str; 2],
) -> anyhow::Result<crate::launcher::PerRole<Option<Vec<String>>>> {
    Ok(crate::launcher::PerRole {
        plant: None,
        estimator: estimator.map(|c| split_command(flags[0], c)).transpose()?,
        controller: controller.map(|c| split_command(flags[1], c)).transpose()?,
    })
}

/// A command line given as one argument, split as a POSIX shell would (quotes kept
/// together, no expansion).
pub fn split_command(flag: &str, line: &str) -> anyhow::Result<Vec<String>> {
    match shlex::split(line) {
        Some(words) if !words.is_empty() => Ok(words),
        Some(_) => bail!("{flag}: the command line is empty"),
        None => bail!("{flag} {line:?}: unbalanced quotes"),
    }
}

fn cpu_list(spec: &str) -> anyhow::Result<Vec<usize>> {
    parse_cpu_list(spec).map_err(|e| anyhow::anyhow!("--pin {spec}: {e}"))
}

/// The real-time arguments of one measured process (a loop process run by hand, a
/// raw-hop side).
#[derive(Debug, Clone, clap::Args)]
pub struct ProcessRealtimeArgs {
    /// Run the cycle loop under SCHED_FIFO at this priority (1–99). If the OS refuses,
    /// the process says so in its log and report and carries on time-shared.
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(u8).range(1..=99))]
    pub fifo: Option<u8>,
    /// Do not mlockall (by default all memory is locked and pre-faulted before the loop).
    #[arg(long)]
    pub no_mlock: bool,
    /// Confine the process to these CPUs (a list as `taskset -c` takes it: 1, 0-1, 0,2).
    #[arg(long, value_name = "CPUS")]
    pub pin: Option<String>,
    /// Busy-poll the input queues instead of sleeping on events (needs a CPU of its own).
    #[arg(long)]
    pub spin: bool,
}

impl ProcessRealtimeArgs {
    /// The request, wait mode and CPUs these arguments ask for.
    pub fn parts(&self) -> anyhow::Result<(RealtimeRequest, WaitMode, Option<Vec<usize>>)> {
        Ok((
            RealtimeRequest { fifo_priority: self.fifo, lock_memory: !self.no_mlock },
            if self.spin { WaitMode::Spin } else { WaitMode::Event },
            self.pin.as_deref().map(cpu_list).transpose()?,
        ))
    }
}

/// Where the three processes run.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum PlacementArg {
    /// All on one CPU.
    SameCore,
    /// Left to the OS.
    Spread,
}

impl PlacementArg {
    fn placement(self, cpu: Option<usize>) -> Placement {
        match self {
            PlacementArg::SameCore => Placement::SameCore(cpu),
            PlacementArg::Spread => Placement::Spread,
        }
    }
}

/// `omnifuzz ekf`.
#[derive(Debug, Subcommand)]
pub enum EkfCommand {
    /// Run the estimator on a measurement CSV (t,u,v,valid — as `sim` writes it) with a
    /// scenario's camera and filter settings; write the estimates as CSV.
    Replay {
        /// Scenario name or path (its camera, filter settings and rate are used).
        #[arg(long)]
        scenario: String,
        /// The measurements.
        measurements: PathBuf,
        /// Output CSV [default: stdout].
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// `omnifuzz echo`.
#[derive(Debug, clap::Args)]
pub struct EchoArgs {
    /// The loop's namespace (`run --namespace`, or the `omnifuzz-<pid>` it printed).
    #[arg(long)]
    pub namespace: String,
    /// Topics to print: sensor, estimate, command.
    #[arg(long, value_delimiter = ',', default_value = "sensor,estimate,command")]
    pub topics: Vec<String>,
    /// Stop after this many messages.
    #[arg(long)]
    pub count: Option<u64>,
    /// Give up when nothing arrives for this long, s.
    #[arg(long, default_value_t = 10.0)]
    pub timeout: f64,
}

/// `omnifuzz view`.
#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    /// The loop's namespace.
    #[arg(long)]
    pub namespace: String,
    /// Address to listen on (port 0: any free port; the one chosen is printed).
    #[arg(long, default_value = "127.0.0.1:8765")]
    pub listen: String,
}

/// `omnifuzz export`.
#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// Write a run directory's logs as MCAP for Foxglove (docs/mcap.md): the robot's pose,
    /// a 3D scene, every cycle's record and, for `run`, every tick's timing.
    Mcap {
        /// A directory `sim` or `run` wrote (trajectory.csv, scenario.toml).
        dir: PathBuf,
        /// Output file [default: DIR/run.mcap].
        #[arg(long)]
        out: Option<PathBuf>,
        /// The scenario the run used [default: DIR/scenario.toml].
        #[arg(long)]
        scenario: Option<String>,
    },
}

/// `omnifuzz fis`.
#[derive(Debug, Subcommand)]
pub enum FisCommand {
    /// Evaluate a FIS on rows read from stdin.
    ///
    /// Each line holds the input values, whitespace separated, in the file's input order;
    /// each answer line holds the output values in shortest round-trip precision. Blank
    /// lines are skipped. Inputs outside a variable's range are clamped to it. A row where
    /// no rule fires gets the output range's midpoint (as MATLAB does) and a warning on
    /// stderr naming the line.
    Eval {
        /// The .fis file.
        file: PathBuf,
    },
    /// Print a readable summary: methods, variables, terms and the rules in words.
    Show {
        /// The .fis file.
        file: PathBuf,
    },
    /// Draw the membership functions of every variable and the output surface as PNGs.
    Plot {
        /// The .fis file.
        file: PathBuf,
        /// Directory for the PNG files (created if missing).
        #[arg(long, default_value = "runs/fis-plot")]
        out: PathBuf,
        /// The two inputs (1-based) the surface is drawn over, for systems with two or
        /// more inputs.
        #[arg(long, value_delimiter = ',', num_args = 1..=2, default_values_t = [1, 2])]
        inputs: Vec<usize>,
        /// Values of all inputs, in order; those not on the surface's axes are held at
        /// these. Default: each range's midpoint.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        at: Option<Vec<f64>>,
        /// Grid points per axis of the surface.
        #[arg(long, default_value_t = 121, value_parser = clap::value_parser!(u32).range(2..=2000))]
        resolution: u32,
    },
}

/// Refuses a given flag that is not a positive, finite number of seconds.
fn positive_seconds(flags: &[(&str, Option<f64>)]) -> anyhow::Result<()> {
    for &(flag, v) in flags {
        if v.is_some_and(|c| !(c > 0.0 && c.is_finite())) {
            bail!("{flag} must be a positive number of seconds");
        }
    }
    Ok(())
}

/// The shortest mean time between random faults, s: a restart takes ~70 ms, and a
/// schedule denser than this would be faults piling on faults (and, near 0, a schedule
/// that never ends drawing them).
const CHAOS_MIN_S: f64 = 0.1;

/// Refuses a `--chaos` or `--chaos-stall` that is no number of seconds, or under
/// [`CHAOS_MIN_S`].
fn chaos_seconds(chaos: Option<f64>, stall: Option<f64>) -> anyhow::Result<()> {
    for (flag, v) in [("--chaos", chaos), ("--chaos-stall", stall)] {
        if v.is_some_and(|c| !(c >= CHAOS_MIN_S && c.is_finite())) {
            bail!("{flag} must be a number of seconds, at least {CHAOS_MIN_S}");
        }
    }
    Ok(())
}

fn sim(a: SimArgs) -> anyhow::Result<()> {
    let mut s = crate::catalog::load_scenario(&a.scenario, a.seed)?;
    if let Some(f) = &a.angle_fis {
        s.controller.angle_fis = crate::catalog::fis_arg(f)?;
    }
    if let Some(k) = a.controller {
        s.controller.kind = k;
    }
    crate::budget::check_duration(a.duration, s.rate_hz)?;
    chaos_seconds(a.chaos, a.chaos_stall)?;
    let faults = (a.chaos.is_some() || a.chaos_stall.is_some())
        .then_some(crate::sim_faults::FaultMix { kill_every_s: a.chaos, stall_every_s: a.chaos_stall });
    let out = a.out.unwrap_or_else(|| PathBuf::from("runs").join(&s.name));
    let limit = a.duration.map_or(s.timeout_s, |d| d.min(s.timeout_s));
    crate::budget::Budget { rate_hz: s.rate_hz, seconds: limit, max_log_mb: a.budget.max_log_mb }
        .check(&out)?;
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    // An earlier run's plots or run.mcap must not sit beside this run's summary.
    crate::output::clear_products(&out, &[])?;
    let started = std::time::Instant::now();
    // Rows stream to the files, the summary and the plots' sample: a day-long scenario
    // runs in bounded memory, and a log that cannot be written stops the run at once.
    let mut logs = crate::output::LogFiles::create(&out)?;
    // As `run` does: the exact scenario beside its logs, so `export` and a replay need
    // nothing else.
    let scenario_path = out.join("scenario.toml");
    std::fs::write(&scenario_path, s.to_effective_toml()?)
        .with_context(|| format!("cannot write {}", scenario_path.display()))?;
    let mut summary = crate::summary::SummaryBuilder::new(&s);
    let mut plot = crate::plot::run::PlotRows::default();
    let o = crate::sim::SimOptions {
        duration_s: a.duration,
        obstacle: if a.truth {
            crate::sim::ObstacleSource::Truth
        } else {
            crate::sim::ObstacleSource::Estimate
        },
        faults,
    };
    let outcome = crate::sim::run_into(&s, o, &mut (&mut logs, (&mut summary, &mut plot)), |t| {
        if (t.round() as u64).is_multiple_of(10) {
            crate::note!("  simulated {t:.0} s of at most {limit:.0} s");
        }
        std::ops::ControlFlow::Continue(())
    })?;
    logs.finish()?;
    let wall = started.elapsed().as_secs_f64();
    let summary = summary.finish(outcome);
    crate::output::write_summary(&summary, &out.join("summary.json"))?;
    let rows = plot.into_rows();
    let plots = if a.no_plots || rows.is_empty() {
        Vec::new()
    } else {
        crate::plot::run::plot_run(&s, &rows, outcome, &out)?
    };
    let mcap = if a.mcap { Some(crate::mcap::export(&out, &s, &out.join("run.mcap"))?) } else { None };
    let mut text = summary.text();
    if let Some(f) = faults {
        let every = |v: Option<f64>| v.map_or("none".to_string(), |s| format!("every ~{s} s"));
        text += &format!(
            "  faults            replayed in this process (seed {}): kills {}, stalls {}\n",
            s.seed,
            every(f.kill_every_s),
            every(f.stall_every_s)
        );
    }
    text += &format!(
        "  cycles            {} ({:.0} cycles/s of wall time)\n",
        summary.cycles,
        summary.cycles as f64 / wall.max(1e-9)
    );
    text += &format!(
        "  wrote {} (summary.json, trajectory.csv, measurements.csv{})\n",
        out.display(),
        match plots.len() {
            0 => String::new(),
            n => format!(", {n} plots"),
        }
    );
    if let Some(w) = &mcap {
        text += &format!("  {}", mcap_line(&out.join("run.mcap"), w));
    }
    let page = crate::html::Page {
        title: &s.name,
        text: &text,
        summary: &serde_json::to_value(&summary)?,
        images: &plots,
    };
    text += &format!("  wrote {}\n", page.write(&out)?.display());
    crate::output::print(&text)
}

fn echo(a: EchoArgs) -> anyhow::Result<()> {
    use std::io::Write;
    for t in &a.topics {
        if !crate::tap::TOPICS.contains(&t.as_str()) {
            bail!("--topics: no topic '{t}' (topics: {})", crate::tap::TOPICS.join(", "));
        }
    }
    if !(a.timeout > 0.0 && a.timeout.is_finite()) {
        bail!("--timeout must be a positive number of seconds");
    }
    if a.count == Some(0) {
        bail!("--count must be at least 1 (leave it out to print until the end of the run)");
    }
    omnifuzz_common::ipc::check_namespace(&a.namespace)?;
    let stop = omnifuzz_common::signals::Termination::install()?;
    let tap = crate::tap::Tap::open(&a.namespace, std::time::Duration::from_secs_f64(a.timeout), &|| {
        stop.requested()
    })?;
    crate::note!("echo: listening on namespace '{}' ({})", a.namespace, a.topics.join(", "));
    let (mut printed, mut quiet_since) = (0u64, std::time::Instant::now());
    let mut out = std::io::stdout().lock();
    while !stop.requested() {
        let got = tap.next(100_000_000)?;
        if got.is_empty() {
            if quiet_since.elapsed().as_secs_f64() > a.timeout {
                bail!(
                    "no message on namespace '{}' for {} s: is a loop running there? (omnifuzz run --namespace {})",
                    a.namespace,
                    a.timeout,
                    a.namespace
                );
            }
            continue;
        }
        quiet_since = std::time::Instant::now();
        for m in got {
            let (topic, mut v) = m.to_json();
            if a.topics.iter().any(|t| t == topic) {
                v["topic"] = serde_json::json!(topic);
                match writeln!(out, "{v}").and_then(|()| out.flush()) {
                    Ok(()) => {}
                    // A closed pipe (`| head`) ends the echo; any other failure is an error.
                    Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
                    Err(e) => return Err(e).context("cannot write to standard output"),
                }
                printed += 1;
                if a.count.is_some_and(|n| printed >= n) {
                    return Ok(());
                }
            }
            if m.is_end_of_run() {
                crate::note!("echo: the plant ended its run");
                return Ok(());
            }
        }
    }
    Ok(())
}

/// "wrote run.mcap (…)" with its size and messages per topic.
fn mcap_line(path: &std::path::Path, w: &crate::mcap::Written) -> String {
    let topics: Vec<String> = w.messages.iter().map(|(t, n)| format!("{t} {n}")).collect();
    format!("wrote {} ({:.1} MB: {})\n", path.display(), w.bytes as f64 / 1e6, topics.join(", "))
}

fn sweep(a: SweepArgs) -> anyhow::Result<ExitCode> {
    let mut o = crate::sweep::SweepOptions::new(a.out);
    o.count = a.count.map_or(if a.scenarios.is_empty() { 200 } else { 0 }, |c| c as usize);
    o.files = a.scenarios;
    o.seed = a.seed;
    o.families = a.families;
    o.drop_rates = a.drop_rates;
    o.controllers = crate::sweep::controllers::parse_list(&a.controllers)?;
    if let Some(t) = a.threads {
        o.threads = t as usize;
    }
    o.plots = !a.no_plots;
    let r = crate::sweep::run(&o)?;
    Ok(ExitCode::from(omnifuzz_common::signals::Termination::exit_code(r.interrupted_by)))
}

#[cfg(feature = "zenoh")]
fn certs(a: CertsArgs) -> anyhow::Result<()> {
    let w = omnifuzz_bridge::certs::write_set(&a.out, &a.names, a.days, true)?;
    crate::note!(
        "wrote {} in {} (valid {} days), signed by {}:",
        a.names.join(", "),
        a.out.display(),
        a.days,
        if w.new_authority { "a new authority" } else { "the directory's authority" }
    );
    for f in &w.files {
        crate::note!("  {}", f.display());
    }
    crate::note!(
        "each host needs ca.pem and its own NAME.pem and NAME.key; ca.key signs new names (omnifuzz certs --out {} NAME): keep it off the hosts",
        a.out.display()
    );
    Ok(())
}

#[cfg(feature = "zenoh")]
fn intruder(a: IntruderArgs) -> anyhow::Result<()> {
    let stop = omnifuzz_common::signals::Termination::install()?;
    crate::child::follow_parent(a.parent, "intruder")?;
    let r = omnifuzz_bridge::intruder::run(
        &a.link,
        &a.target,
        a.credentials,
        a.ca.as_deref(),
        &a.work,
        f64::INFINITY,
        &stop,
    )?;
    crate::child::write_report(&Some(a.report), &r)
}

#[cfg(feature = "zenoh")]
fn ping_pong(a: PingPongArgs) -> anyhow::Result<()> {
    use omnifuzz_bridge::pingpong;
    let stop = omnifuzz_common::signals::Termination::install()?;
    crate::child::follow_parent(a.parent, "zenoh ping-pong")?;
    let o = omnifuzz_bridge::process::BridgeOptions {
        namespace: String::new(),
        link: a.link.clone(),
        remote: Vec::new(),
        listen: a.listen.clone(),
        connect: a.connect.clone(),
        pin: None,
        lockstep: false,
        trust: omnifuzz_common::roster::Trust::FirstClaim,
        // The ping is the listening end, `near`, as the bench starts it.
        security: a.security.resolve(a.side == "ping")?,
    };
    match a.side.as_str() {
        "pong" => pingpong::pong(&o, &stop).map(|_| ()),
        "ping" => {
            let r = pingpong::ping(&o, a.rate, a.duration, &stop)?;
            if let Some(out) = &a.out {
                std::fs::write(out, omnifuzz_common::latency::to_hgrm(&r.one_way))
                    .with_context(|| format!("cannot write {}", out.display()))?;
                let stats = omnifuzz_common::latency::LatencyStats::of;
                let json = serde_json::json!({
                    "one_way": stats(&r.one_way),
                    "one_way_callback": stats(&r.one_way_callback),
                    "unanswered": r.unanswered,
                });
                let j = out.with_extension("json");
                std::fs::write(&j, serde_json::to_string_pretty(&json)?)
                    .with_context(|| format!("cannot write {}", j.display()))?;
            }
            Ok(())
        }
        other => bail!("--side {other}: use ping or pong"),
    }
}

fn test_plan(a: TestArgs) -> anyhow::Result<ExitCode> {
    use crate::plan::CaseVerdict;
    let plan = crate::plan::Plan::from_file(&a.plan)?;
    let base = a.plan.parent().map(std::path::Path::to_path_buf).unwrap_or_default();
    let out = a.out.unwrap_or_else(|| {
        std::path::PathBuf::from("runs").join(format!("test-{}", crate::plan::slug(&plan.name)))
    });
    // Found before the first case runs, not after the last.
    if let Some(path) = &a.junit {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("--junit: cannot create {}", dir.display()))?;
        }
        crate::output::check_file_target(path, "--junit")?;
        // An earlier run's file must not read as this run's if this one is killed.
        crate::output::remove_earlier(path, "run")?;
    }
    let n = plan.cases.len();
    // An earlier run's account must not outlive this one's start.
    let account = out.join("test.json");
    crate::output::remove_earlier(&account, "run")?;
    let ran = crate::plan::run(&plan, &base, &out, |i, c| crate::note!("[{}/{n}] {}", i + 1, c.name));
    let results = &ran.results;
    let interrupted_why = ran.interrupted_by.map(|sig| {
        let done = results.iter().filter(|r| !matches!(&r.verdict, CaseVerdict::Error(e) if e.starts_with("not run"))).count();
        format!("interrupted by signal {sig}: {done} of {n} cases ran (the last of them cut short), the rest never did")
    });
    let mut text = format!("plan {}: {n} cases\n", plan.name);
    if let Some(why) = &interrupted_why {
        text += &format!("INTERRUPTED: {why}\n");
    }
    for r in results {
        let (v, why) = match &r.verdict {
            CaseVerdict::Passed(d) => ("pass ", d.clone()),
            CaseVerdict::Failed(f) => ("FAIL ", f.join("; ")),
            CaseVerdict::NotJudged(w) => ("n/a  ", format!("not judged: {}", w.join("; "))),
            CaseVerdict::Error(e) => ("ERROR", e.lines().next().unwrap_or("").to_string()),
        };
        text += &format!("  {v} {:<40} {:6.1} s  {why}\n", r.name, r.time_s);
    }
    let passed = results.iter().filter(|r| matches!(r.verdict, CaseVerdict::Passed(_))).count();
    let unjudged = results.iter().filter(|r| matches!(r.verdict, CaseVerdict::NotJudged(_))).count();
    text += &format!("{passed} of {n} cases passed; runs in {}\n", out.display());
    let cases: Vec<serde_json::Value> = results
        .iter()
        .map(|r| {
            let (verdict, why) = match &r.verdict {
                CaseVerdict::Passed(d) => ("pass", vec![d.clone()]),
                CaseVerdict::Failed(f) => ("fail", f.clone()),
                CaseVerdict::NotJudged(w) => ("not-judged", w.clone()),
                CaseVerdict::Error(e) => ("error", vec![e.clone()]),
            };
            serde_json::json!({"name": r.name, "verdict": verdict, "why": why, "time_s": r.time_s, "out": r.out})
        })
        .collect();
    let doc = serde_json::json!({
        "interrupted": ran.interrupted_by.is_some(),
        "interrupted_by": ran.interrupted_by,
        "interrupted_why": interrupted_why,
        "plan": plan.name,
        "cases": cases,
        "passed": passed,
    });
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    crate::output::write_whole(&account, (serde_json::to_string_pretty(&doc)? + "\n").as_bytes())?;
    text += &format!("  wrote {}\n", account.display());
    if unjudged > 0 {
        text += &format!(
            "  {unjudged} could not be judged: the machine was disturbed (run again on a quieter machine)\n"
        );
    }
    // The table first: a JUnit file that cannot be written after all loses nothing else.
    let junit = a.junit.as_ref().map(|path| {
        crate::output::write_whole(path, crate::plan::junit::render(&plan.name, results).as_bytes())
            .map(|()| path)
    });
    match &junit {
        Some(Ok(path)) => text += &format!("  wrote {}\n", path.display()),
        Some(Err(e)) => text += &format!("  JUNIT NOT WRITTEN: {e:#}\n"),
        None => {}
    }
    crate::output::print(&text)?;
    if let Some(Err(e)) = junit {
        return Err(e);
    }
    if ran.interrupted_by.is_some() {
        return Ok(ExitCode::from(omnifuzz_common::signals::Termination::exit_code(ran.interrupted_by)));
    }
    // As `conformance`: 1 when a case failed, 3 when none did but one was not judged.
    Ok(if passed == n {
        ExitCode::SUCCESS
    } else if passed + unjudged == n {
        ExitCode::from(3)
    } else {
        ExitCode::FAILURE
    })
}

fn conformance(a: ConformanceArgs) -> anyhow::Result<ExitCode> {
    let role: Role = a.role.parse().map_err(|e| anyhow::anyhow!("--role: {e}"))?;
    if !(a.min_clearance.is_finite() && a.max_miss_pct >= 0.0 && a.max_miss_pct <= 100.0) {
        bail!("--min-clearance must be a number of metres and --max-miss-pct a percentage");
    }
    let mut o = crate::conformance::ConformanceOptions::new(role, a.command);
    o.scenario = a.scenario;
    o.min_clearance_m = a.min_clearance;
    o.max_miss_pct = a.max_miss_pct;
    if let Some(out) = a.out {
        o.out = out;
    }
    let n = crate::conformance::Trial::ALL.len();
    let mut k = 0;
    // An earlier battery's verdicts must not outlive this one's start.
    let path = o.out.join("conformance.json");
    crate::output::remove_earlier(&path, "battery")?;
    let battery = crate::conformance::run(&o, |t, again| match again {
        None => {
            k += 1;
            crate::note!("[{k}/{n}] {} run", t.name());
        }
        Some(why) => crate::note!("[{k}/{n}] {} run again: {why}", t.name()),
    })?;
    let checks = &battery.checks;
    std::fs::create_dir_all(&o.out)?;
    // A stopped battery names what it never judged: a short list that all passed is not a
    // pass.
    let never: Vec<&str> = crate::conformance::CHECKS
        .iter()
        .copied()
        .filter(|n| battery.interrupted_by.is_some() && !checks.iter().any(|c| c.name == *n))
        .collect();
    let json = serde_json::json!({
        "interrupted": battery.interrupted_by.is_some(),
        "interrupted_by": battery.interrupted_by,
        "interrupted_why": battery.interrupted_why,
        "never_judged": never,
        "role": role,
        "command": o.command,
        "scenario": o.scenario,
        "checks": checks,
    });
    crate::output::write_whole(&path, (serde_json::to_string_pretty(&json)? + "\n").as_bytes())?;
    let mut text = String::new();
    if let Some(why) = &battery.interrupted_why {
        text += &format!("INTERRUPTED: {why}\n");
    }
    text += &crate::conformance::report_text(role, &o.command, checks);
    if !never.is_empty() {
        text += &format!(
            "  INTERRUPTED: {} checks never judged ({}): no verdict\n",
            never.len(),
            never.join(", ")
        );
    }
    text += &format!("  wrote {}\n", path.display());
    crate::output::print(&text)?;
    if battery.interrupted_by.is_some() {
        return Ok(ExitCode::from(omnifuzz_common::signals::Termination::exit_code(battery.interrupted_by)));
    }
    Ok(ExitCode::from(crate::conformance::exit_code(checks)))
}

fn run_loop(a: RunArgs) -> anyhow::Result<()> {
    let realtime = a.realtime.options()?;
    if a.cpu.is_some() && realtime.pin.is_some() {
        bail!("--cpu and --pin both choose CPUs: give one (--pin N is --cpu N for all three)");
    }
    positive_seconds(&[("--time-limit", a.time_limit)])?;
    chaos_seconds(a.chaos, a.chaos_stall)?;
    let o = RunOptions {
        mode: a.mode,
        rate: a.rate,
        controller: a.controller,
        duration: a.duration,
        max_log_mb: a.budget.max_log_mb,
        out: a.out,
        seed: a.seed,
        namespace: a.namespace,
        plots: !a.no_plots,
        mcap: a.mcap,
        placement: a.placement.placement(a.cpu),
        kills: a.kill.as_deref().map(crate::launcher::parse_kills).transpose()?.unwrap_or_default(),
        stalls: a.stall.as_deref().map(crate::launcher::parse_stalls).transpose()?.unwrap_or_default(),
        terms: a.term.as_deref().map(crate::launcher::faults::parse_terms).transpose()?.unwrap_or_default(),
        time_limit_s: a.time_limit,
        chaos_stall_s: a.chaos_stall,
        rogue: a.rogue,
        supervise: a.supervise,
        resume: a.resume,
        chaos_s: a.chaos,
        realtime,
        remote: (!a.remote.is_empty()).then_some(crate::launcher::network::Remote {
            roles: a.remote,
            netns: a.netns,
            port: a.zenoh_port,
            direct: a.direct,
            insecure_tcp: a.insecure_tcp,
        }),
        intruders: a.intruder,
        partitions: a
            .partition
            .as_deref()
            .map(crate::launcher::network::parse_partitions)
            .transpose()?
            .unwrap_or_default(),
        losses: a
            .loss
            .as_deref()
            .map(crate::launcher::network::parse_losses)
            .transpose()?
            .unwrap_or_default(),
        external: external_commands(
            a.estimator_cmd.as_deref(),
            a.controller_cmd.as_deref(),
            ["--estimator-cmd", "--controller-cmd"],
        )?,
        ..RunOptions::new(&a.scenario)
    };
    let summary = crate::launcher::run(&o)?;
    let mut text = crate::launcher::report_text(&summary);
    let images = if summary.plotted { crate::html::pngs_in(&summary.out_dir) } else { Vec::new() };
    let page = crate::html::Page {
        title: &summary.sim.scenario,
        text: &text,
        summary: &serde_json::to_value(&summary)?,
        images: &images,
    };
    text += &format!("  wrote {}\n", page.write(&summary.out_dir)?.display());
    crate::output::print(&text)?;
    if !summary.contested_by.is_empty() {
        bail!(
            "the run's roles were contested by {}: the namespace or the link was not the run's alone, so this run is no evidence (faults.events in {} says what each did)",
            summary.contested_by.join("; "),
            summary.out_dir.join("summary.json").display()
        );
    }
    Ok(())
}

/// Runs a parsed command line; the exit code is success unless a loop process was
/// stopped by a signal (`128 + signal`, see `child::run_role`).
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Sim(a) => sim(a).map(|()| ExitCode::SUCCESS),
        Command::Sweep(a) => sweep(a),
        Command::Run(a) => run_loop(*a).map(|()| ExitCode::SUCCESS),
        Command::Conformance(a) => conformance(a),
        Command::Test(a) => test_plan(a),
        Command::Bench(a) => {
            let o = crate::bench::BenchOptions {
                rates: a.rates,
                duration_s: a.duration,
                out: a.out,
                scenario: a.scenario,
                seed: a.seed,
                placement: a.placement.placement(None),
                realtime: a.realtime.options()?,
                phases: a.phases,
                namespace: a.namespace,
                plots: !a.no_plots,
            };
            let report = crate::bench::run(&o)?;
            Ok(ExitCode::from(omnifuzz_common::signals::Termination::exit_code(report.interrupted_by)))
        }
        Command::RawHop(a) => {
            let (realtime, wait, pin) = a.realtime.parts()?;
            if let Some(cpus) = &pin
                && let Err(e) = omnifuzz_common::realtime::pin_current_thread(cpus)
            {
                tracing::warn!("the raw-hop side cannot be pinned ({e}); it runs where the OS puts it");
            }
            omnifuzz_common::ipc::check_namespace(&a.namespace)?;
            let stop = omnifuzz_common::signals::Termination::install()?;
            crate::child::follow_parent(a.parent, "raw-hop side")?;
            crate::bench::raw_hop::run_side(
                &crate::bench::raw_hop::SideOptions {
                    side: a.side,
                    namespace: a.namespace,
                    rate_hz: a.rate,
                    duration_s: a.duration,
                    realtime,
                    wait,
                    out: a.out,
                },
                &stop,
            )?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Child(a) => {
            crate::child::run_from_launcher(a.role, &a.scenario, &a.options).map(ExitCode::from)
        }
        Command::Echo(a) => echo(a).map(|()| ExitCode::SUCCESS),
        #[cfg(feature = "zenoh")]
        Command::Bridge(a) => crate::child::run_bridge(a).map(ExitCode::from),
        #[cfg(feature = "zenoh")]
        Command::Certs(a) => certs(a).map(|()| ExitCode::SUCCESS),
        #[cfg(feature = "zenoh")]
        Command::ZenohPingPong(a) => ping_pong(a).map(|()| ExitCode::SUCCESS),
        #[cfg(feature = "zenoh")]
        Command::ZenohIntruder(a) => intruder(a).map(|()| ExitCode::SUCCESS),
        Command::View(a) => crate::view::serve(&a.namespace, &a.listen).map(|()| ExitCode::SUCCESS),
        Command::Export(ExportCommand::Mcap { dir, out, scenario }) => {
            anyhow::ensure!(dir.is_dir(), "{}: no such run directory", dir.display());
            let s = match scenario {
                Some(name) => crate::catalog::load_scenario(&name, None)?,
                None => {
                    let p = dir.join("scenario.toml");
                    anyhow::ensure!(
                        p.is_file(),
                        "{}: no scenario.toml (written by sim and run); name the run's scenario with --scenario",
                        dir.display()
                    );
                    omnifuzz_common::scenario::Scenario::from_file(&p)?
                }
            };
            let out = out.unwrap_or_else(|| dir.join("run.mcap"));
            let w = crate::mcap::export(&dir, &s, &out)?;
            crate::output::print(&mcap_line(&out, &w)).map(|()| ExitCode::SUCCESS)
        }
        Command::Ekf(EkfCommand::Replay { scenario, measurements, out }) => {
            let s = crate::catalog::load_scenario(&scenario, None)?;
            let rows = match out {
                Some(p) => {
                    let f = std::fs::File::create(&p)
                        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", p.display()))?;
                    crate::replay::replay(&s, &measurements, &mut std::io::BufWriter::new(f))?
                }
                None => crate::replay::replay(&s, &measurements, &mut std::io::stdout().lock())?,
            };
            crate::note!("replayed {rows} frames");
            Ok(ExitCode::SUCCESS)
        }
        Command::Fis(FisCommand::Eval { file }) => {
            crate::fis_cmd::eval(&file, std::io::stdin().lock(), std::io::stdout().lock())?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Fis(FisCommand::Show { file }) => {
            let fis = crate::fis_cmd::load(&file)?;
            crate::output::print(&crate::fis_cmd::describe(&fis))?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Fis(FisCommand::Plot { file, out, inputs, at, resolution }) => {
            // `--inputs 1,2` and `--inputs 1 2` alike.
            if inputs.len() != 2 {
                bail!("--inputs takes two input numbers, as 1,2 or 1 2; got {inputs:?}");
            }
            let fis = crate::fis_cmd::load(&file)?;
            let written = crate::plot::fis::plot_all(
                &fis,
                &out,
                (inputs[0], inputs[1]),
                at.as_deref(),
                resolution as usize,
            )?;
            let list: String = written.iter().map(|p| format!("{}\n", p.display())).collect();
            crate::output::print(&list)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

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
                crate::note!(
                    "started by a launcher that publishes no roster: the first process to claim each role in namespace '{}' is believed",
                    self.namespace
                );
                Ok(Trust::FirstClaim)
            }
            (_, None) => {
                crate::note!(
                    "started by hand: the first process to claim each role in namespace '{}' is believed (a launched run trusts only the processes its launcher started; docs/protocol.md, \"Who may fill a role\")",
                    self.namespace
                );
                Ok(Trust::FirstClaim)
            }
        }
    }

    /// The scenario (overrides applied) and the options of `role`.
    pub fn resolve(&self, role: Role) -> anyhow::Result<(omnifuzz_common::scenario::Scenario, ChildOptions)> {
        let mut s = crate::catalog::load_scenario(&self.scenario, self.seed)?;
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
            (Some(e), RoleOptions::Plant(p)) => Some(crate::child::PlantLink {
                link: self.link.clone().unwrap_or_else(|| self.namespace.clone()),
                listen: vec![e.clone()],
                connect: Vec::new(),
                security: self.security.resolve(true)?,
                report: p.out_dir.join("bridge-near.json"),
            }),
            _ => None,
        };
        Ok((s, ChildOptions { process, report, parent, role, link }))
    }
}

/// The `main` of the three per-process binaries.
pub fn shim_main(role: Role) -> ExitCode {
    crate::init_process();
    let args = ShimArgs::parse();
    match args.resolve(role).and_then(|(s, o)| crate::child::run_role(&s, &o)) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            crate::note!("omnifuzz-{role}: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
