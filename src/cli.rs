//! The command line of `omnifuzz`: the list of commands and the dispatch to each one's
//! module ([`crate::commands`], where each command owns its arguments and its `run`).
//! Arguments become the library's option types there, once; no library module imports an
//! argument type.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::commands;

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
    Fis(commands::fis::Command),
    /// Run a scenario in one process (plant → estimator → controller, cycle by cycle) and
    /// write summary.json, trajectory.csv, measurements.csv and the paper's figures.
    Sim(commands::sim::Args),
    /// Run the three-process loop (plant, estimator, controller over iceoryx2) and report
    /// like `sim` plus per-hop latencies, jitter (how late each tick woke, as percentiles)
    /// and deadline misses.
    Run(Box<commands::run::Args>),
    /// Rig files (docs/rig.md): the one description of a run that `run RIG` takes —
    /// check them, show the effective rig after flags, print their JSON Schema.
    #[command(subcommand)]
    Rig(commands::rig::Command),
    /// Extended Kalman filter tools.
    #[command(subcommand)]
    Ekf(commands::ekf::Command),
    /// Convert a run directory's logs for other tools.
    #[command(subcommand)]
    Export(commands::export::Command),
    /// Print a running loop's messages as they pass, one JSON object per line, without
    /// disturbing it (a passive subscriber: no claim, and a slow reader never blocks the
    /// loop). Ends at the plant's end of run, after --count messages, or when nothing
    /// arrives for --timeout seconds.
    Echo(commands::echo::Args),
    /// Serve a running loop to Foxglove over its WebSocket protocol (foxglove.websocket.v1):
    /// in Foxglove, "Open connection" → "Foxglove WebSocket" → ws://HOST:PORT. A passive
    /// subscriber like `echo`; the loop never waits for it.
    View(commands::view::Args),
    /// The rate and jitter of a running loop's topics, like `ros2 topic hz`, from the
    /// stamps the messages carry (when each was published). A passive subscriber.
    Hz(commands::hz::Args),
    /// The loops running on this host: each namespace, its services and the processes on
    /// them (what echo, view and hz take as --namespace).
    List(commands::list::Args),
    /// Timing benchmark: at each rate, the OS timer floor, a raw iceoryx2 hop, a raw ring
    /// of three processes and the real loop, side by side; tables, ratios, .hgrm files,
    /// bench.json and plots.
    ///
    /// Per rate the phases run one after the other, each for --duration seconds, with the
    /// same placement, scheduling and memory locking. Deadline misses are judged against
    /// the timer floor's own late wake-ups (on a kernel without PREEMPT_RT even an idle
    /// periodic thread sometimes wakes a whole period late) and beside the raw ring's (three
    /// processes passing bare messages round the loop's path, doing nothing else).
    Bench(commands::bench::Args),
    /// Navigation quality: many scenarios × several controllers, simulated in one process
    /// on every core, with success rates, clearances and times compared.
    ///
    /// Cases come from scenario files (or directories of them) and from randomized
    /// families (--count): an obstacle timed to meet the robot on its straight path
    /// (constant velocity, a circle, random acceleration), the hard situations (parked near
    /// the target, seen late, faster than the robot, escorting it, from behind, the camera
    /// blind in bursts, long trips) and controls the straight line clearly misses, starts
    /// and targets anywhere in the camera's view, each with a camera drop rate; a target a
    /// parked obstacle leaves no room at is reported apart (tight, unreachable). Writes
    /// sweep.csv (a row per run), sweep.json (per controller and group:
    /// success rate with a 95% interval, collisions, clearance p5/median, time to goal),
    /// speed.json, sweep.png, and failures/ (the cases some controller did not reach, as
    /// scenario files for `omnifuzz sim`). The same seed gives the same sweep.csv whatever
    /// --threads is.
    Sweep(commands::sweep::Args),
    /// Check a process of your own against the protocol: run it as the controller or the
    /// estimator beside our other two, through a fixed battery of runs, and judge each.
    ///
    /// The ten checks: answers every frame exactly once (right epoch and cycle); only valid
    /// messages (version, finite, in range); exits 0 after the end of run; the closed-loop
    /// outcome on the scenario (reached, clearance); follows a route of waypoints (the
    /// built-in patrol); ignores forged traffic (a lockstep run
    /// with a rogue publisher equals the clean one row by row); meets the deadline at the
    /// scenario's rate (with its hop's p50/p99); follows a plant restart; exits 128 + 15 on
    /// SIGTERM; comes back after SIGKILL. About 50 s on two cores (a candidate that is slow
    /// to start takes longer). Writes conformance.json and each
    /// run's directory; exits 1 if a check fails, 3 if none failed but one could not be
    /// judged (the deadline, when the machine was disturbed in each of its three
    /// realtime runs: other tenants' steal, say). The candidate gets the environment of
    /// docs/protocol.md, "Writing your own process".
    Conformance(commands::conformance::Args),
    /// Run a test plan: a list of loop runs (scenario × mode × injected faults — kills,
    /// stalls, SIGTERMs, forged messages — × your own processes) each with pass criteria
    /// (outcome, min clearance, recovery cycles, deadline misses), one after the other.
    ///
    /// Writes each case's run directory under --out and, with --junit, JUnit XML for CI.
    /// Exits 1 if a case fails. The format: docs/testing.md; the shipped plan:
    /// plans/paper.toml.
    Test(commands::test::Args),
    /// Carry a loop between two hosts over zenoh: run one bridge on each host, each told
    /// which roles run on the other one (`--remote`), one listening and one connecting.
    /// On each host the bridge claims the other host's roles, so the processes there see
    /// a whole loop; or, on the controller's host, `--as-controller` runs our controller
    /// on zenoh itself. Exits 0 once the run's end has crossed (docs/distributed.md).
    #[cfg(feature = "zenoh")]
    Bridge(commands::bridge::Args),
    /// Make the certificates of a zenoh link: an authority (ca.pem, and ca.key to sign more
    /// names later) and, for each end, NAME.pem and NAME.key. Copy ca.pem and one end's
    /// pair to each host, keep ca.key off them; `bridge --tls DIR` then lets in only the
    /// peer whose certificate this authority signed with the expected name
    /// (docs/distributed.md, "Who is on the link").
    #[cfg(feature = "zenoh")]
    Certs(commands::certs::Args),
    /// One side of zenoh's own ping-pong that `bench --phases link` measures.
    #[cfg(feature = "zenoh")]
    #[command(hide = true)]
    ZenohPingPong(commands::ping_pong::Args),
    /// A third peer on a split run's link (started by `run --intruder`).
    #[cfg(feature = "zenoh")]
    #[command(hide = true)]
    ZenohIntruder(commands::intruder::Args),
    /// One side of the raw iceoryx2 hop `bench` measures (started by `bench`).
    #[command(hide = true)]
    RawHop(commands::raw_hop::Args),
    /// One loop process, as `omnifuzz run` starts it.
    #[command(hide = true)]
    Child(commands::child::Args),
}

/// Runs a parsed command line; the exit code is success unless a loop process was
/// stopped by a signal (`128 + signal`, see `omnifuzz_launcher::child::run_role`).
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Fis(c) => commands::fis::run(c),
        Command::Sim(a) => commands::sim::run(a),
        Command::Run(a) => commands::run::run(*a),
        Command::Rig(c) => commands::rig::run(c),
        Command::Ekf(c) => commands::ekf::run(c),
        Command::Export(c) => commands::export::run(c),
        Command::Echo(a) => commands::echo::run(a),
        Command::View(a) => commands::view::run(a),
        Command::Hz(a) => commands::hz::run(a),
        Command::List(a) => commands::list::run(a),
        Command::Bench(a) => commands::bench::run(a),
        Command::Sweep(a) => commands::sweep::run(a),
        Command::Conformance(a) => commands::conformance::run(a),
        Command::Test(a) => commands::test::run(a),
        #[cfg(feature = "zenoh")]
        Command::Bridge(a) => commands::bridge::run(a),
        #[cfg(feature = "zenoh")]
        Command::Certs(a) => commands::certs::run(a),
        #[cfg(feature = "zenoh")]
        Command::ZenohPingPong(a) => commands::ping_pong::run(a),
        #[cfg(feature = "zenoh")]
        Command::ZenohIntruder(a) => commands::intruder::run(a),
        Command::RawHop(a) => commands::raw_hop::run(a),
        Command::Child(a) => commands::child::run(a),
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    use super::*;

    #[test]
    fn the_command_line_is_sound() {
        Cli::command().debug_assert();
    }

    #[test]
    fn every_command_is_reached_by_its_name() {
        for (line, name) in [
            ("omnifuzz sim", "sim"),
            ("omnifuzz run", "run"),
            ("omnifuzz rig check rig.toml", "rig"),
            ("omnifuzz fis show fis/angle.fis", "fis"),
            ("omnifuzz bench --rates 1000", "bench"),
            ("omnifuzz sweep --count 3", "sweep"),
            ("omnifuzz test plans/paper.toml", "test"),
            ("omnifuzz conformance --role controller -- python3 c.py", "conformance"),
            ("omnifuzz echo --namespace n", "echo"),
            ("omnifuzz view --namespace n", "view"),
            ("omnifuzz export mcap runs/x", "export"),
            ("omnifuzz ekf replay --scenario case-a m.csv", "ekf"),
        ] {
            let cli = Cli::try_parse_from(line.split(' ')).unwrap_or_else(|e| panic!("{line}: {e}"));
            let got = format!("{:?}", cli.command).to_lowercase();
            assert!(got.starts_with(name), "{line} parsed as {got}");
        }
    }
}
