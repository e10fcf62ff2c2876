//! The controllers a sweep compares, as `--controllers` names them: a built-in name
//! (`fuzzy`, `fuzzy-paper`, `potential-field`) or a TOML file holding a `[controller]`
//! table's fields (for ablations: every knob of `ControllerConfig`), each optionally
//! suffixed `:truth` to feed it the obstacle's true state instead of the EKF's estimate.
//!
//! ```
//! use omnifuzz::sweep::controllers::ControllerSpec;
//! use omnifuzz::sim::ObstacleSource;
//! use omnifuzz_common::scenario::ControllerKind;
//! let pf = ControllerSpec::parse("potential-field:truth")?;
//! assert_eq!((pf.name.as_str(), pf.obstacle), ("potential-field:truth", ObstacleSource::Truth));
//! let s = omnifuzz_launcher::catalog::load_scenario("case-a", None)?;
//! assert_eq!(pf.apply(&s).controller.kind, ControllerKind::PotentialField);
//! assert!(ControllerSpec::parse("fuzzy:lies").is_err());
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::path::Path;

use anyhow::{Context, bail};
use omnifuzz_common::scenario::{ControllerConfig, ControllerKind, FisRef, Scenario};

use crate::sim::ObstacleSource;

/// The built-in controller names.
pub const BUILTIN: [&str; 3] = ["fuzzy", "fuzzy-paper", "potential-field"];

/// One controller of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerSpec {
    /// Its name in reports: the argument as given.
    pub name: String,
    law: Law,
    /// What it is told about the obstacle.
    pub obstacle: ObstacleSource,
}

#[derive(Debug, Clone, PartialEq)]
enum Law {
    /// The scenario's fuzzy controller as configured (the project's defaults).
    Fuzzy,
    /// The paper's inputs and Table 3 read literally: `builtin:angle-paper`, R12 = R1 − R2,
    /// θ1 of the obstacle where it is now, and the first reading of Table 2
    /// (`builtin:force-v1`; the paper gives no membership functions). The damping, heading
    /// hold and feedback linearization stay the scenario's, so only the fuzzy part differs.
    FuzzyPaper,
    /// Ge & Cui's potential field on the scenario's settings.
    PotentialField,
    /// A whole `[controller]` table from a file.
    File(Box<ControllerConfig>),
}

impl ControllerSpec {
    /// Parses one `--controllers` entry.
    pub fn parse(spec: &str) -> anyhow::Result<ControllerSpec> {
        let (base, obstacle) = match spec.rsplit_once(':') {
            Some((b, "truth")) => (b, ObstacleSource::Truth),
            Some((_, other)) if !Path::new(spec).is_file() => {
                bail!("controller '{spec}': unknown suffix ':{other}' (the one there is: ':truth')")
            }
            _ => (spec, ObstacleSource::Estimate),
        };
        let law = match base {
            "fuzzy" => Law::Fuzzy,
            "fuzzy-paper" => Law::FuzzyPaper,
            "potential-field" => Law::PotentialField,
            path if Path::new(path).is_file() => Law::File(Box::new(load(Path::new(path))?)),
            other => {
                bail!("no controller '{other}': not a built-in one ({}) and not a file", BUILTIN.join(", "))
            }
        };
        Ok(ControllerSpec { name: spec.to_string(), law, obstacle })
    }

    /// The FIS files its `[controller]` file names (absolute), if it is one.
    pub fn fis_files(&self) -> Vec<std::path::PathBuf> {
        match &self.law {
            Law::File(c) => [&c.force_fis, &c.angle_fis]
                .into_iter()
                .filter_map(|f| match f {
                    FisRef::File(p) => Some(p.clone()),
                    FisRef::Builtin(_) => None,
                })
                .collect(),
            _ => Vec::new(),
        }
    }

    /// `s` with this controller.
    pub fn apply(&self, s: &Scenario) -> Scenario {
        let mut s = s.clone();
        match &self.law {
            Law::Fuzzy => s.controller.kind = ControllerKind::Fuzzy,
            Law::FuzzyPaper => {
                s.controller.kind = ControllerKind::Fuzzy;
                let c = &mut s.controller;
                c.angle_fis = FisRef::Builtin("angle-paper".into());
                c.force_fis = FisRef::Builtin("force-v1".into());
                c.target_horizon_m = f64::INFINITY;
                c.receding_discount_s = 0.0;
                c.lookahead_s = 0.0;
                // None of our additions, whatever the defaults become.
                (c.guard, c.clear_route_m, c.remember_lost_s) = (None, f64::INFINITY, 0.0);
            }
            Law::PotentialField => s.controller.kind = ControllerKind::PotentialField,
            Law::File(c) => s.controller = (**c).clone(),
        }
        s
    }
}

/// A `[controller]` table from a file, its FIS paths made absolute (they are relative to
/// the file, as a scenario's are), checked by loading it into a scenario.
fn load(path: &Path) -> anyhow::Result<ControllerConfig> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut c: ControllerConfig =
        toml::from_str(&text).with_context(|| format!("{}: not a [controller] table", path.display()))?;
    let dir = std::path::absolute(path)?.parent().map(Path::to_path_buf).unwrap_or_default();
    for f in [&mut c.force_fis, &mut c.angle_fis] {
        if let FisRef::File(p) = f {
            *f = FisRef::File(dir.join(&*p));
        }
    }
    // Every range check and FIS load a scenario file would get.
    let mut s = omnifuzz_launcher::catalog::load_scenario("case-a", None)?;
    s.controller = c.clone();
    let s = omnifuzz_common::scenario::Scenario::from_toml_str(
        &s.to_effective_toml()?,
        &path.display().to_string(),
    )?;
    omnifuzz_controller::Controller::from_scenario(&s).with_context(|| format!("{}", path.display()))?;
    Ok(c)
}

/// Parses a comma-separated `--controllers` list (names must be unique).
pub fn parse_list(specs: &[String]) -> anyhow::Result<Vec<ControllerSpec>> {
    let mut out: Vec<ControllerSpec> = Vec::new();
    for spec in specs {
        let c = ControllerSpec::parse(spec.trim())?;
        if out.iter().any(|o| o.name == c.name) {
            bail!("controller '{}' is listed twice", c.name);
        }
        out.push(c);
    }
    if out.is_empty() {
        bail!("--controllers: name at least one ({})", BUILTIN.join(", "));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_controller_file_replaces_the_table_and_resolves_its_paths() {
        let dir = std::env::temp_dir().join(format!("omnifuzz-spec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::copy(concat!(env!("CARGO_MANIFEST_DIR"), "/fis/angle-swapped.fis"), dir.join("a.fis"))
            .unwrap();
        let file = dir.join("swapped.toml");
        std::fs::write(&file, "angle_fis = \"a.fis\"\ndamping = 15.0\n").unwrap();
        let spec = ControllerSpec::parse(file.to_str().unwrap()).unwrap();
        let s = spec.apply(&omnifuzz_launcher::catalog::load_scenario("case-a", None).unwrap());
        assert_eq!(s.controller.angle_fis, FisRef::File(dir.join("a.fis")));
        assert_eq!(s.controller.damping, 15.0);
        std::fs::write(&file, "dampng = 15.0\n").unwrap();
        let err = format!("{:#}", ControllerSpec::parse(file.to_str().unwrap()).unwrap_err());
        assert!(err.contains("dampng"), "{err}");
        std::fs::write(&file, "damping = -1.0\n").unwrap();
        assert!(ControllerSpec::parse(file.to_str().unwrap()).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_ablation_steps_load_and_the_last_is_the_default_controller() {
        // fis/README.md's ablation table is reproducible only while its files load; its
        // last row must be what `fuzzy` runs, and its first what the previous default was.
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fis/ablation");
        let mut steps: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        // In the order of their numbers (10 after 9, not after 1).
        let number = |p: &std::path::PathBuf| -> u32 {
            let name = p.file_name().unwrap().to_str().unwrap();
            name.split('-').next().unwrap().parse().unwrap()
        };
        steps.sort_by_key(number);
        assert_eq!(steps.iter().map(number).collect::<Vec<_>>(), (1..=11).collect::<Vec<_>>());
        let case_a = omnifuzz_launcher::catalog::load_scenario("case-a", None).unwrap();
        let configs: Vec<_> = steps
            .iter()
            .map(|p| ControllerSpec::parse(p.to_str().unwrap()).unwrap().apply(&case_a).controller)
            .collect();
        assert_eq!(configs.last().unwrap(), &ControllerConfig::default());
        assert_eq!(configs[0].angle_fis, FisRef::Builtin("angle-v1".into()));
        assert!(configs.windows(2).all(|w| w[0] != w[1]), "every step changes something");
    }

    #[test]
    fn names_must_be_known_and_unique() {
        assert!(parse_list(&["fuzzy".into(), "fuzzy".into()]).is_err());
        assert!(parse_list(&[]).is_err());
        let err = ControllerSpec::parse("pid").unwrap_err().to_string();
        assert!(err.contains("fuzzy, fuzzy-paper, potential-field"), "{err}");
        let l = parse_list(&["fuzzy".into(), "fuzzy:truth".into()]).unwrap();
        assert_eq!(l[1].obstacle, ObstacleSource::Truth);
    }
}
