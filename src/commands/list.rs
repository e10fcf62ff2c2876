//! `omnifuzz list`: the loops running on this host.

use std::process::ExitCode;

/// `omnifuzz list`: every namespace with loop services in shared memory on this host, its
/// services and the processes attached (pid and node name) — what `echo`, `view` and `hz`
/// take as --namespace. Opens nothing, so it disturbs no loop.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print JSON (one object per namespace, one per line) instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let found = omnifuzz_common::ipc::census();
    let mut text = String::new();
    for c in &found {
        if a.json {
            let processes: Vec<_> = c
                .processes
                .iter()
                .map(|(pid, node)| serde_json::json!({ "pid": pid, "node": node }))
                .collect();
            let v = serde_json::json!({ "namespace": c.namespace, "services": c.services, "processes": processes });
            text += &format!("{v}\n");
        } else {
            text += &format!("{}\n  services  {}\n", c.namespace, c.services.join(", "));
            for (pid, node) in &c.processes {
                text += &format!("  pid {pid:<8} {node}\n");
            }
        }
    }
    if found.is_empty() && !a.json {
        text += "no loop runs on this host (omnifuzz run starts one)\n";
    }
    omnifuzz_launcher::output::print(&text)?;
    Ok(ExitCode::SUCCESS)
}
