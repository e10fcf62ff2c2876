//! `omnifuzz view`: a running loop served to Foxglove.

use std::process::ExitCode;

/// `omnifuzz view`: serves a running loop to Foxglove over its WebSocket protocol, on the
/// channels of `run.mcap` (`/robot/pose`, `/scene`, `/omnifuzz/cycle`, `/omnifuzz/tick`), so
/// one layout (docs/foxglove-layout.json) shows both. In Foxglove: Open connection →
/// Foxglove WebSocket → ws://127.0.0.1:8765. It serves one run after another in the
/// namespace (saying when it waits for one) until Ctrl-C, or with --once until the first
/// run's end.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The loop's namespace.
    #[arg(long)]
    pub namespace: String,
    /// Address to listen on (port 0: any free port; the one chosen is printed).
    #[arg(long, default_value = "127.0.0.1:8765")]
    pub listen: String,
    /// The scenario the loop runs (a built-in name or a .toml path), for the sizes the
    /// scene draws the robot and the obstacle at: the loop's messages do not carry them.
    #[arg(long, default_value = "case-a")]
    pub scenario: String,
    /// Exit once the run being watched has ended (its end-of-run frame), instead of
    /// waiting for the next run in the namespace.
    #[arg(long)]
    pub once: bool,
    /// Where this tool runs (--cpu).
    #[command(flatten)]
    pub cpu: crate::args::CpuArgs,
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    a.cpu.apply()?;
    let s = omnifuzz_launcher::catalog::load_scenario(&a.scenario, None)?;
    let geometry = crate::foxglove::Geometry {
        robot_radius: s.robot.params.radius_m,
        obstacle_radius: s.obstacle.radius_m,
    };
    crate::view::serve(&a.namespace, &a.listen, geometry, a.once).map(|()| ExitCode::SUCCESS)
}
