//! `omnifuzz zenoh-ping-pong` (hidden): one side of zenoh's own ping-pong.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};

use crate::args::*;

/// `omnifuzz zenoh-ping-pong` (hidden).
#[derive(Debug, clap::Args)]
pub struct Args {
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

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    body(a).map(|()| ExitCode::SUCCESS)
}

fn body(a: Args) -> anyhow::Result<()> {
    use omnifuzz_bridge::pingpong;
    let stop = omnifuzz_common::signals::Termination::install()?;
    omnifuzz_launcher::child::follow_parent(a.parent, "zenoh ping-pong")?;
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
