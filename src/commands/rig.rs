//! `omnifuzz rig`: check a rig file, show the effective rig after flags, print the schema.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Subcommand;
use omnifuzz_launcher::rig::Rig;

/// `omnifuzz rig`.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Check rig files as `run` reads them: every field known and in range (a mistake is
    /// named with its line), the fields that go together, the scenario found and valid,
    /// the controller able to start. Exits 1 if one is not.
    Check {
        /// The rig files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
    /// Print the effective rig: the file's (or the default) with the flags laid over it,
    /// as `run` would run it (what dora calls expand). `--scenario-inline` writes the
    /// scenario itself in it, as a run's own rig.toml does.
    Show {
        /// The rig file [default: the default rig].
        #[arg(value_name = "RIG")]
        rig: Option<PathBuf>,
        /// Write the scenario inline, not by name.
        #[arg(long)]
        scenario_inline: bool,
        /// The fields, as `run` takes them.
        #[command(flatten)]
        set: Box<crate::args::rig::RigArgs>,
    },
    /// Print the JSON Schema of a rig file (docs/rig.schema.json), for editors.
    Schema,
}

/// Whether `rig` would start: its options, its scenario, its controller.
fn check(rig: &Rig) -> anyhow::Result<String> {
    // Everything `run` would refuse, starting nothing.
    let checked = rig.check()?;
    let (s, o) = (&checked.scenario, rig.options()?);
    let roles: Vec<String> = rig
        .roles
        .iter()
        .map(|(role, r)| match r {
            omnifuzz_launcher::rig::RoleSpec::Builtin => format!("{role} ours"),
            omnifuzz_launcher::rig::RoleSpec::Command(c) => format!("{role} `{}`", c.join(" ")),
            omnifuzz_launcher::rig::RoleSpec::Remote(r) => format!("{role} remote ({:?})", r.host),
            omnifuzz_launcher::rig::RoleSpec::Pil(p) => format!(
                "{role} ours on an emulated Cortex-M4F ({})",
                p.firmware.as_ref().map_or("the project's firmware".to_string(), |f| f.display().to_string())
            ),
        })
        .collect();
    let warnings: String = checked.warnings.iter().map(|w| format!("; warning: {w}")).collect();
    Ok(format!("scenario {}, {}, {}{warnings}", s.name, o.mode, roles.join(", ")))
}

/// Runs the command.
pub fn run(c: Command) -> anyhow::Result<ExitCode> {
    match c {
        Command::Check { files } => {
            let mut failed = 0;
            let mut text = String::new();
            for f in &files {
                match super::run::read_rig(f).and_then(|r| check(&r)) {
                    Ok(what) => text += &format!("{}: ok ({what})\n", f.display()),
                    Err(e) => {
                        failed += 1;
                        let said = format!("{e:#}");
                        // Prefixed with the file unless the error names it already.
                        let name = f.display().to_string();
                        text += &if said.starts_with(&name) {
                            format!("{said}\n")
                        } else {
                            format!("{name}: {said}\n")
                        };
                    }
                }
            }
            omnifuzz_launcher::output::print(&text)?;
            Ok(if failed == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE })
        }
        Command::Show { rig, scenario_inline, set } => {
            let mut r = match &rig {
                Some(path) => super::run::read_rig(path)?,
                None => Rig::default(),
            };
            set.apply(&mut r)?;
            check(&r)?;
            if scenario_inline {
                // As a run's own rig.toml has it: every fuzzy system's path absolute.
                let effective = r.scenario.load(None)?.to_effective_toml()?;
                r.scenario = omnifuzz_launcher::catalog::ScenarioSource::Inline(Box::new(
                    omnifuzz_common::scenario::Scenario::from_toml_str(&effective, "the effective scenario")?,
                ));
            }
            omnifuzz_launcher::output::print(&r.to_toml()?)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Schema => {
            omnifuzz_launcher::output::print(omnifuzz_launcher::rig::schema::SCHEMA)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    #[derive(Parser)]
    struct Rig {
        #[command(subcommand)]
        c: super::Command,
    }

    #[test]
    fn its_commands_parse() {
        for line in [
            "rig check a.toml b.toml",
            "rig show",
            "rig show a.toml --mode lockstep --kill controller@1",
            "rig schema",
        ] {
            Rig::try_parse_from(line.split(' ')).unwrap_or_else(|e| panic!("{line}: {e}"));
        }
        assert!(Rig::try_parse_from(["rig", "check"]).is_err(), "a file is needed");
    }
}
