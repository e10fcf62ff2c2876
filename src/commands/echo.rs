//! `omnifuzz echo`: a running loop's messages as JSON lines.

use std::process::ExitCode;

use anyhow::{Context, bail};

/// `omnifuzz echo`.
#[derive(Debug, clap::Args)]
pub struct Args {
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
    /// Where this tool runs (--cpu).
    #[command(flatten)]
    pub cpu: crate::args::CpuArgs,
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    body(a).map(|()| ExitCode::SUCCESS)
}

fn body(a: Args) -> anyhow::Result<()> {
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
    a.cpu.apply()?;
    let stop = omnifuzz_common::signals::Termination::install()?;
    let tap = crate::tap::Tap::open(&a.namespace, std::time::Duration::from_secs_f64(a.timeout), &|| {
        stop.requested()
    })?;
    omnifuzz_launcher::note!("echo: listening on namespace '{}' ({})", a.namespace, a.topics.join(", "));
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
                omnifuzz_launcher::note!("echo: the plant ended its run");
                return Ok(());
            }
        }
    }
    Ok(())
}
