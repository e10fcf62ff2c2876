//! Scenarios by name or path: the built-in ones ship inside the binary, so `omnifuzz run
//! --scenario case-a` works from any directory and from an installed binary; a path to a
//! TOML file always wins.
//!
//! The same rule finds a fuzzy system given on the command line (`--angle-fis`): a file if
//! one exists at the path, else a built-in system by name (`angle-paper`, or
//! `fis/angle-paper.fis` as the repository names it).
//!
//! ```
//! let s = omnifuzz::catalog::load_scenario("case-a", None)?;
//! assert_eq!((s.name.as_str(), s.base_dir.is_none()), ("case-a", true));
//! let err = omnifuzz::catalog::load_scenario("case-z", None).unwrap_err().to_string();
//! assert!(err.contains("case-a, case-b, case-c"), "{err}");
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::path::Path;

use anyhow::bail;
use omnifuzz_common::scenario::{FisRef, Scenario};

/// The built-in scenarios: name and TOML text.
pub const SCENARIOS: [(&str, &str); 6] = [
    ("case-a", include_str!("../scenarios/case-a.toml")),
    ("case-b", include_str!("../scenarios/case-b.toml")),
    ("case-c", include_str!("../scenarios/case-c.toml")),
    ("patrol", include_str!("../scenarios/patrol.toml")),
    ("soak", include_str!("../scenarios/soak.toml")),
    ("bench", include_str!("../scenarios/bench.toml")),
];

/// The names of the built-in scenarios, for messages.
pub fn scenario_names() -> String {
    SCENARIOS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
}

/// Loads a scenario: the TOML file at `name` if there is one, else the built-in scenario
/// of that name (`case-a`, or `case-a.toml`); then the seed override.
pub fn load_scenario(name: &str, seed: Option<u64>) -> anyhow::Result<Scenario> {
    let path = Path::new(name);
    let mut s = if path.is_file() {
        Scenario::from_file(path)?
    } else {
        let stem = name.strip_suffix(".toml").unwrap_or(name);
        let stem = stem.strip_prefix("scenarios/").unwrap_or(stem);
        match SCENARIOS.iter().find(|(n, _)| *n == stem) {
            Some((n, text)) => Scenario::from_toml_str(text, &format!("built-in scenario {n}"))?,
            None if name.contains(std::path::MAIN_SEPARATOR) || name.ends_with(".toml") => {
                bail!("no scenario file {name}")
            }
            None => bail!("no scenario '{name}': not a file, and not a built-in one ({})", scenario_names()),
        }
    };
    if let Some(seed) = seed {
        s.seed = seed;
    }
    Ok(s)
}

/// A fuzzy system named on the command line: the file at `arg` if there is one (made
/// absolute, so a child process in another directory finds it), else the built-in system
/// its file name names.
pub fn fis_arg(arg: &Path) -> anyhow::Result<FisRef> {
    if arg.is_file() {
        return Ok(FisRef::File(std::path::absolute(arg)?));
    }
    let name = arg.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    let name = name.strip_suffix(".fis").unwrap_or(name);
    if omnifuzz_controller::systems::builtin(name).is_some() {
        return Ok(FisRef::Builtin(name.to_string()));
    }
    bail!(
        "no fuzzy system {}: not a file, and not a built-in one ({})",
        arg.display(),
        omnifuzz_controller::systems::builtin_names()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_scenario_loads_and_equals_its_file() {
        for (name, _) in SCENARIOS {
            let builtin = load_scenario(name, None).unwrap();
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
            let file = Scenario::from_file(&path).unwrap();
            assert_eq!(Scenario { base_dir: None, ..file }, builtin, "{name}");
        }
    }

    #[test]
    fn a_builtin_fis_is_found_by_name_or_by_its_repository_path() {
        for arg in ["angle-paper", "angle-paper.fis", "/nowhere/fis/angle-paper.fis"] {
            assert_eq!(fis_arg(Path::new(arg)).unwrap(), FisRef::Builtin("angle-paper".into()), "{arg}");
        }
        // A file that exists is the file.
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("fis/angle-paper.fis");
        assert_eq!(fis_arg(&file).unwrap(), FisRef::File(file));
        assert!(fis_arg(Path::new("nope.fis")).is_err());
    }
}
