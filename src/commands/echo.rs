//! `omnifuzz echo`: a running loop's messages as JSON lines.

use std::process::ExitCode;

use anyhow::{Context, bail};

/// `omnifuzz echo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The loop and what of it to print.
    #[command(flatten)]
    pub tap: crate::args::TapArgs,
    /// Stop after this many messages.
    #[arg(long)]
    pub count: Option<u64>,
    /// Where this tool runs (--cpu).
    #[command(flatten)]
    pub cpu: crate::args::CpuArgs,
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    use std::io::Write;
    let timeout = a.tap.check()?;
    if a.count == Some(0) {
        bail!("--count must be at least 1 (leave it out to print until the end of the run)");
    }
    a.cpu.apply()?;
    let (tap, stop) = match a.tap.open("echo: listening on")? {
        Ok(t) => t,
        Err(stopped) => return Ok(stopped),
    };
    let ns = &a.tap.namespace;
    let (mut printed, mut quiet_since) = (0u64, std::time::Instant::now());
    let mut out = std::io::stdout().lock();
    while !stop.requested() {
        let got = tap.next(100_000_000)?;
        if got.is_empty() {
            if quiet_since.elapsed() > timeout {
                bail!(
                    "no message on namespace '{ns}' for {} s: is a loop running there? (omnifuzz run --namespace {ns})",
                    a.tap.timeout
                );
            }
            continue;
        }
        quiet_since = std::time::Instant::now();
        for m in got {
            let (topic, mut v) = m.to_json();
            if a.tap.wants(topic) {
                v["topic"] = serde_json::json!(topic);
                match writeln!(out, "{v}").and_then(|()| out.flush()) {
                    Ok(()) => {}
                    // A closed pipe (`| head`) ends the echo; any other failure is an error.
                    Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(ExitCode::SUCCESS),
                    Err(e) => return Err(e).context("cannot write to standard output"),
                }
                printed += 1;
                if a.count.is_some_and(|n| printed >= n) {
                    return Ok(ExitCode::SUCCESS);
                }
            }
            if m.is_end_of_run() {
                omnifuzz_launcher::note!("echo: the plant ended its run");
                return Ok(ExitCode::SUCCESS);
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
