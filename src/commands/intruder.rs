//! `omnifuzz zenoh-intruder` (hidden): a third peer on a split run's link.

use std::path::PathBuf;
use std::process::ExitCode;

/// `omnifuzz zenoh-intruder` (hidden).
#[derive(Debug, clap::Args)]
pub struct Args {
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

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    body(a).map(|()| ExitCode::SUCCESS)
}

fn body(a: Args) -> anyhow::Result<()> {
    let stop = omnifuzz_common::signals::Termination::install()?;
    omnifuzz_launcher::child::follow_parent(a.parent, "intruder")?;
    let r = omnifuzz_bridge::intruder::run(
        &a.link,
        &a.target,
        a.credentials,
        a.ca.as_deref(),
        &a.work,
        f64::INFINITY,
        &stop,
    )?;
    omnifuzz_launcher::child::write_report(&Some(a.report), &r)
}
