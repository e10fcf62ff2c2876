//! `omnifuzz run`: the three-process loop, from a rig file and flags.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::bail;

/// `omnifuzz run`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A rig file (docs/rig.md): the run's description, which the flags override field by
    /// field [default: the default rig — case-a, realtime, our three processes]. A run's
    /// own `rig.toml` repeats it.
    #[arg(value_name = "RIG")]
    pub rig: Option<PathBuf>,
    /// The rig's fields.
    #[command(flatten)]
    pub set: crate::args::rig::RigArgs,
}

impl Args {
    /// The effective rig: the file's (or the default), the flags laid over it.
    pub fn rig(&self) -> anyhow::Result<omnifuzz_launcher::rig::Rig> {
        let mut rig = match &self.rig {
            Some(path) => read_rig(path)?,
            None => omnifuzz_launcher::rig::Rig::default(),
        };
        self.set.apply(&mut rig)?;
        Ok(rig)
    }
}

/// Reads a rig file, saying what was meant when the file is something else: a built-in
/// scenario's name, a scenario file, a test plan.
pub fn read_rig(path: &std::path::Path) -> anyhow::Result<omnifuzz_launcher::rig::Rig> {
    let name = path.display().to_string();
    let builtin =
        omnifuzz_launcher::catalog::SCENARIOS.iter().any(|(n, _)| *n == name.trim_end_matches(".toml"));
    if !path.exists() && builtin {
        bail!("no rig file {name}: to run the built-in scenario, give --scenario {name}");
    }
    omnifuzz_launcher::rig::Rig::from_file(path).map_err(|e| {
        let said = format!("{e:#}");
        let hint = if ["`robot`", "`obstacle`", "`target`", "`seed`", "`name`", "`description`"].iter().any(|k| said.contains(&format!("unknown field {k}"))) {
            format!(" (this looks like a scenario file: give it as --scenario {name}, or as scenario = \"{name}\" in a rig)")
        } else if said.contains("unknown field `case`") {
            format!(" (this looks like a test plan: omnifuzz test {name})")
        } else {
            String::new()
        };
        anyhow::Error::new(e).context(format!("{name} is not a rig file{hint}"))
    })
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let o = a.rig()?.options()?;
    if let Some(note) = o.unsupervised_kills() {
        omnifuzz_launcher::note!("note: {note}");
    }
    let summary = omnifuzz_launcher::run(&o, &crate::products::Standard)?;
    let mut text = omnifuzz_launcher::report_text(&summary);
    let images = if summary.plotted { crate::html::pngs_in(&summary.out_dir) } else { Vec::new() };
    let page = crate::html::Page {
        title: &summary.sim.scenario,
        text: &text,
        summary: &serde_json::to_value(&summary)?,
        images: &images,
    };
    text += &format!("  wrote {}\n", page.write(&summary.out_dir)?.display());
    omnifuzz_launcher::output::print(&text)?;
    // A fault asked for that never came (fault times are wall time: a lockstep run is often
    // over first) leaves a run that shows nothing of it: not a pass.
    let unfired = &summary.faults.never_injected;
    if !summary.interrupted && !unfired.is_empty() {
        bail!(
            "{}: the run shows nothing of what it was asked to survive (fault times are seconds of wall time from the processes' start; a lockstep run is often over first)",
            unfired.join("; ")
        );
    }
    if !summary.contested_by.is_empty() {
        bail!(
            "the run's roles were contested by {}: the namespace or the link was not the run's alone, so this run is no evidence (faults.events in {} says what each did)",
            summary.contested_by.join("; "),
            summary.out_dir.join("summary.json").display()
        );
    }
    // Stopped by a signal, the run is not the one asked for: 128 + the signal, as the
    // shell convention says, never 0 (summary.json and report.html say interrupted too).
    if summary.interrupted {
        let code = 128 + summary.interrupted_by.unwrap_or(2); // (2: SIGINT)
        return Ok(ExitCode::from(u8::try_from(code).unwrap_or(130)));
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    #[test]
    fn a_rig_file_and_flags_parse() {
        let cli =
            crate::cli::Cli::try_parse_from(["omnifuzz", "run", "rig.toml", "--mode", "lockstep"]).unwrap();
        let crate::cli::Command::Run(a) = cli.command else { panic!("not run") };
        assert_eq!(a.rig.as_deref(), Some(std::path::Path::new("rig.toml")));
        assert_eq!(a.set.mode, Some(omnifuzz_common::mode::Mode::Lockstep));
    }
}
