//! Scenarios by name or path: the built-in ones ship inside the binary, so `omnifuzz run
//! --scenario case-a` works from any directory and from an installed binary; a path to a
//! TOML file always wins.
//!
//! The same rule finds a fuzzy system given on the command line (`--angle-fis`): a file if
//! one exists at the path, else a built-in system by name (`angle-paper`, or
//! `fis/angle-paper.fis` as the repository names it).
//!
//! ```
//! let s = omnifuzz_launcher::catalog::load_scenario("case-a", None)?;
//! assert_eq!((s.name.as_str(), s.base_dir.is_none()), ("case-a", true));
//! let err = omnifuzz_launcher::catalog::load_scenario("case-z", None).unwrap_err().to_string();
//! assert!(err.contains("case-a, case-b, case-c"), "{err}");
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::path::Path;

use anyhow::bail;
use omnifuzz_common::scenario::{FisRef, Scenario};

/// The built-in scenarios: name and TOML text.
pub const SCENARIOS: [(&str, &str); 6] = [
    ("case-a", include_str!("../../scenarios/case-a.toml")),
    ("case-b", include_str!("../../scenarios/case-b.toml")),
    ("case-c", include_str!("../../scenarios/case-c.toml")),
    ("patrol", include_str!("../../scenarios/patrol.toml")),
    ("soak", include_str!("../../scenarios/soak.toml")),
    ("bench", include_str!("../../scenarios/bench.toml")),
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

/// Where a run's scenario comes from: a built-in name or a TOML path ([`load_scenario`]),
/// or the scenario itself (a rig's `[scenario]` table, as a run's effective `rig.toml`
/// carries it so that it means the same from anywhere).
#[derive(Debug, Clone, PartialEq)]
pub enum ScenarioSource {
    /// A built-in scenario's name or a TOML file's path.
    Named(String),
    /// The scenario, inline.
    Inline(Box<Scenario>),
}

impl Default for ScenarioSource {
    /// The paper's case A.
    fn default() -> Self {
        ScenarioSource::Named("case-a".into())
    }
}

impl From<&str> for ScenarioSource {
    fn from(name: &str) -> Self {
        ScenarioSource::Named(name.to_string())
    }
}

impl From<&String> for ScenarioSource {
    fn from(name: &String) -> Self {
        ScenarioSource::Named(name.clone())
    }
}

impl From<String> for ScenarioSource {
    fn from(name: String) -> Self {
        ScenarioSource::Named(name)
    }
}

impl ScenarioSource {
    /// The scenario, with the seed overridden.
    pub fn load(&self, seed: Option<u64>) -> anyhow::Result<Scenario> {
        match self {
            ScenarioSource::Named(name) => load_scenario(name, seed),
            ScenarioSource::Inline(s) => {
                let mut s = (**s).clone();
                if let Some(seed) = seed {
                    s.seed = seed;
                }
                Ok(s)
            }
        }
    }

    /// Read as the file in `dir` (the directory of the file that names it) says it: a
    /// relative path is relative to `dir` (and made absolute, so it means the same from any
    /// directory), a built-in name stays a name unless `dir` holds a file of that name, and
    /// an inline scenario's relative fuzzy-system paths are relative to `dir` too.
    pub fn relative_to(self, dir: &Path) -> ScenarioSource {
        match self {
            ScenarioSource::Named(name) if Path::new(&name).is_relative() => {
                let beside = dir.join(&name);
                let stem = name.strip_suffix(".toml").unwrap_or(&name);
                let builtin =
                    SCENARIOS.iter().any(|(n, _)| *n == stem.strip_prefix("scenarios/").unwrap_or(stem));
                if beside.is_file() || !builtin {
                    ScenarioSource::Named(
                        std::path::absolute(&beside).unwrap_or(beside).display().to_string(),
                    )
                } else {
                    ScenarioSource::Named(name)
                }
            }
            ScenarioSource::Inline(mut s) => {
                if s.base_dir.is_none() {
                    s.base_dir = Some(std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf()));
                }
                ScenarioSource::Inline(s)
            }
            other => other,
        }
    }

    /// What messages and default directories call it: the name as given, or the inline
    /// scenario's own name.
    pub fn label(&self) -> String {
        match self {
            ScenarioSource::Named(name) => name.clone(),
            ScenarioSource::Inline(s) => s.name.clone(),
        }
    }
}

impl serde::Serialize for ScenarioSource {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            ScenarioSource::Named(name) => s.serialize_str(name),
            ScenarioSource::Inline(scenario) => scenario.serialize(s),
        }
    }
}

impl<'de> serde::Deserialize<'de> for ScenarioSource {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = ScenarioSource;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a built-in scenario's name, a TOML path, or a scenario table")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<ScenarioSource, E> {
                Ok(ScenarioSource::Named(v.to_string()))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<ScenarioSource, A::Error> {
                use serde::Deserialize;
                // Read in place, so a mistake inside is named with its own line and field.
                let s = Scenario::deserialize(serde::de::value::MapAccessDeserializer::new(map))?;
                s.checked("the inline [scenario]")
                    .map(|s| ScenarioSource::Inline(Box::new(s)))
                    .map_err(serde::de::Error::custom)
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// A fuzzy system named on the command line: the file at `arg` if there is one (made
/// absolute, so a child process in another directory finds it), else the built-in system
/// its file name names (`fis/angle.fis` outside a clone, `angle`, `builtin:angle`).
pub fn fis_arg(arg: &Path) -> anyhow::Result<FisRef> {
    if arg.is_file() {
        return Ok(FisRef::File(std::path::absolute(arg)?));
    }
    let name = arg.to_str().and_then(|a| a.strip_prefix(FisRef::BUILTIN_PREFIX));
    let name = name.or_else(|| arg.file_name().and_then(|n| n.to_str())).unwrap_or_default();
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
            let path =
                Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(format!("{name}.toml"));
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
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fis/angle-paper.fis");
        assert_eq!(fis_arg(&file).unwrap(), FisRef::File(file));
        assert!(fis_arg(Path::new("nope.fis")).is_err());
    }
}
