//! `omnifuzz raw-hop` (hidden): one side of the raw iceoryx2 hop `bench` measures.

use std::path::PathBuf;
use std::process::ExitCode;

use crate::args::*;

/// `omnifuzz raw-hop` (hidden).
#[derive(Debug, clap::Args)]
pub struct Args {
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

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let (realtime, wait, pin) = a.realtime.parts()?;
    if let Some(cpus) = &pin
        && let Err(e) = omnifuzz_common::realtime::pin_current_thread(cpus)
    {
        tracing::warn!("the raw-hop side cannot be pinned ({e}); it runs where the OS puts it");
    }
    omnifuzz_common::ipc::check_namespace(&a.namespace)?;
    let stop = omnifuzz_common::signals::Termination::install()?;
    omnifuzz_launcher::child::follow_parent(a.parent, "raw-hop side")?;
    crate::bench::side::run_side(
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
