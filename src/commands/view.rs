//! `omnifuzz view`: a running loop served to Foxglove.

use std::process::ExitCode;

/// `omnifuzz view`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The loop's namespace.
    #[arg(long)]
    pub namespace: String,
    /// Address to listen on (port 0: any free port; the one chosen is printed).
    #[arg(long, default_value = "127.0.0.1:8765")]
    pub listen: String,
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    crate::view::serve(&a.namespace, &a.listen).map(|()| ExitCode::SUCCESS)
}
