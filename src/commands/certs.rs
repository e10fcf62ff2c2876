//! `omnifuzz certs`: the certificates of a zenoh link.

use std::path::PathBuf;
use std::process::ExitCode;

/// `omnifuzz certs`.
#[derive(Debug, clap::Args)]
pub struct Args {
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

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    body(a).map(|()| ExitCode::SUCCESS)
}

fn body(a: Args) -> anyhow::Result<()> {
    let w = omnifuzz_bridge::certs::write_set(&a.out, &a.names, a.days, true)?;
    omnifuzz_launcher::note!(
        "wrote {} in {} (valid {} days), signed by {}:",
        a.names.join(", "),
        a.out.display(),
        a.days,
        if w.new_authority { "a new authority" } else { "the directory's authority" }
    );
    for f in &w.files {
        omnifuzz_launcher::note!("  {}", f.display());
    }
    omnifuzz_launcher::note!(
        "each host needs ca.pem and its own NAME.pem and NAME.key; ca.key signs new names (omnifuzz certs --out {} NAME): keep it off the hosts",
        a.out.display()
    );
    Ok(())
}
