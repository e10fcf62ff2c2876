//! `failures/`: each run some controller did not reach, as a scenario file with that
//! controller in it (`<scenario>--<controller>.toml`), headed by how it failed, so
//! `omnifuzz sim --scenario failures/<file>` replays it. One file per failed run: two
//! cases whose files would share a name are refused, not written over each other (which
//! would keep whichever came last, and a merge of shards could keep another one).
//!
//! The names follow from the records alone ([`FileNames::of`]), so `sweep merge` checks
//! that a shard's `failures/` holds exactly the files its records call for, and their
//! bytes are the ones its manifest vouches for ([`digest_of`]).
//!
//! ```
//! use omnifuzz::sweep::{controllers::parse_list, failures::FileNames};
//! let names = FileNames::new(&parse_list(&["fuzzy".into(), "fis/ablation/2-force.toml:truth".into()])?);
//! assert_eq!(names.of("s1-00004-circular", "fuzzy"), "s1-00004-circular--fuzzy.toml");
//! assert_eq!(names.of("case b", "fis/ablation/2-force.toml:truth"), "case_b--2-force-truth.toml");
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use omnifuzz_common::scenario::Scenario;

use super::controllers::ControllerSpec;
use super::families::Case;
use super::report::Record;
use crate::sim::ObstacleSource;

/// The directory's name in a sweep's (or a shard's) `--out`.
pub const DIR: &str = "failures";

/// The file name of each failed run, by scenario and controller.
pub struct FileNames(HashMap<String, String>);

impl FileNames {
    /// The names for these controllers: a controller given as a file is named by its stem
    /// (`ablation/r12.toml` → `r12`), unless two share one.
    pub fn new(controllers: &[ControllerSpec]) -> FileNames {
        FileNames::of_names(&controllers.iter().map(|c| c.name.clone()).collect::<Vec<_>>())
    }

    /// (See [`FileNames::new`]; by the controllers' names, as a manifest lists them.)
    pub fn of_names(controllers: &[String]) -> FileNames {
        let stem = |name: &str| {
            let base = name.trim_end_matches(":truth");
            let stem = Path::new(base).file_stem().and_then(|s| s.to_str()).unwrap_or(base);
            if name.ends_with(":truth") { format!("{stem}-truth") } else { stem.to_string() }
        };
        let stems: Vec<String> = controllers.iter().map(|c| stem(c)).collect();
        FileNames(
            controllers
                .iter()
                .zip(&stems)
                .map(|(c, s)| {
                    let unique = stems.iter().filter(|x| *x == s).count() == 1;
                    (c.clone(), sanitize(if unique { s } else { c }))
                })
                .collect(),
        )
    }

    /// The file of scenario `scenario`'s run with `controller`.
    pub fn of(&self, scenario: &str, controller: &str) -> String {
        let c = self.0.get(controller).cloned().unwrap_or_else(|| sanitize(controller));
        format!("{}--{c}.toml", sanitize(scenario))
    }

    /// The files `records` call for (their failed runs'), in order, each once: two runs
    /// that would share a file are an error naming both cases.
    pub fn expected(&self, records: &[Record]) -> anyhow::Result<Vec<String>> {
        let mut seen: HashMap<String, usize> = HashMap::new();
        let mut out = Vec::new();
        for r in records.iter().filter(|r| !r.reached()) {
            let name = self.of(&r.scenario, &r.controller);
            if let Some(other) = seen.insert(name.clone(), r.case) {
                bail!(
                    "cases {other} and {} would both write {DIR}/{name} (their scenarios share the name '{}'): give each scenario file a name of its own",
                    r.case,
                    r.scenario
                );
            }
            out.push(name);
        }
        Ok(out)
    }
}

/// Refuses scenario files whose failures would share a file name (a generated case's
/// name holds its index, so those never do): found before any run, not after them all.
pub fn check_names(files: &[(PathBuf, Scenario)]) -> anyhow::Result<()> {
    let mut seen: HashMap<String, &Path> = HashMap::new();
    for (path, s) in files {
        if let Some(other) = seen.insert(sanitize(&s.name), path) {
            bail!(
                "{} and {} both name their scenario '{}' (as a file name: {}): each failed run is kept as {DIR}/<name>--<controller>.toml, so one would replace the other; give each its own name",
                other.display(),
                path.display(),
                s.name,
                sanitize(&s.name)
            );
        }
    }
    Ok(())
}

/// `<out>/failures`, emptied of an earlier sweep's scenario files: only this sweep's
/// failures are there after it, a stale file would claim a failure that is gone.
pub(crate) fn fresh(out: &Path) -> anyhow::Result<PathBuf> {
    let dir = out.join(DIR);
    // Its files are removed: never through a link into somewhere else (a shard's).
    if std::fs::symlink_metadata(&dir).is_ok_and(|m| m.file_type().is_symlink()) {
        bail!("{} is a symbolic link: a sweep writes its own {DIR}/ there; remove the link", dir.display());
    }
    if dir.is_dir() {
        let list = std::fs::read_dir(&dir).with_context(|| format!("cannot read {}", dir.display()))?;
        for e in list.flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "toml") {
                std::fs::remove_file(&p)
                    .with_context(|| format!("cannot remove the earlier sweep's {}", p.display()))?;
            }
        }
    }
    Ok(dir)
}

/// Writes each failed run's file (with `--truth` said for a `:truth` controller). Returns
/// how many cases had a failure.
pub(crate) fn write(
    out: &Path,
    cases: &[Case],
    records: &[Record],
    controllers: &[ControllerSpec],
) -> anyhow::Result<usize> {
    let dir = fresh(out)?;
    let names = FileNames::new(controllers);
    names.expected(records)?;
    let mut n = 0;
    for (case, runs) in cases.iter().zip(records.chunks(controllers.len().max(1))) {
        let mut failed = false;
        for (r, spec) in runs.iter().zip(controllers).filter(|(r, _)| !r.reached()) {
            failed = true;
            std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
            let mut text = format!(
                "# omnifuzz sweep: {} with {}: {} (min clearance {:.3} m, straight-line miss {:.3} m)\n",
                case.scenario.name, r.controller, r.outcome, r.min_clearance_m, case.label.straight_miss_m
            );
            if spec.obstacle == ObstacleSource::Truth {
                text += "# the controller saw the true obstacle state: replay with `omnifuzz sim --truth`\n";
            }
            // Relative FIS paths resolve against the scenario file's directory, then are
            // written absolute: the file replays from anywhere.
            text += &spec.apply(&case.scenario).to_effective_toml()?;
            let path = dir.join(names.of(&case.scenario.name, &r.controller));
            std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
        }
        n += failed as usize;
    }
    Ok(n)
}

/// The `*.toml` files of `<dir>/failures`, by name (none if there is no such directory).
pub fn list(dir: &Path) -> anyhow::Result<BTreeMap<String, PathBuf>> {
    let from = dir.join(DIR);
    let mut files = BTreeMap::new();
    let entries = match std::fs::read_dir(&from) {
        Ok(l) => l,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(files),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", from.display())),
    };
    for e in entries {
        let p = e.with_context(|| format!("cannot read {}", from.display()))?.path();
        if p.extension().is_some_and(|x| x == "toml") {
            let name = p.file_name().and_then(|n| n.to_str()).map(str::to_string);
            files.insert(name.with_context(|| format!("{}: not a UTF-8 name", p.display()))?, p);
        }
    }
    Ok(files)
}

/// A digest of failure files, their names and bytes in name order, read one at a time
/// (a campaign's can be gigabytes).
pub fn digest_of(files: &BTreeMap<String, PathBuf>) -> anyhow::Result<String> {
    let mut parts: Vec<Vec<u8>> = Vec::with_capacity(2 * files.len());
    for (name, path) in files {
        let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        parts.push(name.clone().into_bytes());
        parts.push(super::shard::digest([bytes.as_slice()]).into_bytes());
    }
    Ok(super::shard::digest(parts.iter().map(Vec::as_slice)))
}

fn sanitize(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || "-_.".contains(c) { c } else { '_' }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(case: usize, scenario: &str, controller: &str, outcome: &str) -> Record {
        let mut r = super::super::report::tests::record(case, controller, "file", outcome, None, 0.5);
        r.scenario = scenario.into();
        r
    }

    #[test]
    fn the_files_follow_from_the_records_and_a_shared_name_is_refused() {
        let names = FileNames::of_names(&["fuzzy".into(), "a/x.toml".into(), "b/x.toml".into()]);
        let rs = [
            record(0, "one", "fuzzy", "reached"),
            record(0, "one", "a/x.toml", "collision"),
            record(1, "two", "b/x.toml", "timeout"),
        ];
        // Two controllers with one stem are named in full.
        assert_eq!(names.expected(&rs).unwrap(), ["one--a_x.toml.toml", "two--b_x.toml.toml"]);
        let clash = [record(0, "a b", "fuzzy", "collision"), record(3, "a_b", "fuzzy", "timeout")];
        let err = names.expected(&clash).unwrap_err().to_string();
        assert!(err.contains("cases 0 and 3") && err.contains("a_b--fuzzy.toml"), "{err}");
    }
}
