//! `omnifuzz sweep merge`: the shards of one sweep put back together — checked complete
//! (every shard once, every case once, none interrupted) and of one sweep (the same
//! [`SweepIdentity`](super::shard::SweepIdentity)) — into what the unsharded sweep writes:
//! `sweep.csv`, `sweep.json`, `sweep.png` and `failures/` the same, byte for byte;
//! `speed.json` says what each shard cost and what the merge did.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};

use super::report::Record;
use super::shard::{self, Manifest};

/// Merges the shard directories `dirs` into `out`.
pub fn merge(dirs: &[PathBuf], out: &Path, plots: bool) -> anyhow::Result<()> {
    let started = Instant::now();
    // The merge writes over its --out and its failures/: never into a shard it reads.
    let (o, of) = (resolved(out), resolved(&out.join(super::failures::DIR)));
    for d in dirs {
        let d_at = resolved(d);
        if o == d_at || of.starts_with(&d_at) || d_at.starts_with(&of) {
            bail!(
                "--out {} overlaps the shard directory {} (the merge would write into it): merge into a directory of its own",
                out.display(),
                d.display()
            );
        }
    }
    let (manifests, records, failure_files) = gather(dirs)?;
    let first = &manifests[0].1;
    // The records become sweep.csv and sweep.json by this executable's code: the one
    // that ran the shards.
    let ours = shard::executable()?;
    if first.sweep.executable != ours {
        bail!(
            "the shards were run by another omnifuzz executable ({}) than this one ({ours}): merge with the one that ran them",
            first.sweep.executable
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    for name in super::OUTPUTS {
        omnifuzz_launcher::output::remove_earlier(&out.join(name), "sweep")?;
    }
    let failures = write_failures(out, &failure_files, &records, first.sweep.controllers.len())?;
    let cycles: u64 = manifests.iter().map(|(_, m)| m.simulated_cycles).sum();
    let longest = manifests.iter().map(|(_, m)| m.wall_s).fold(0.0, f64::max);
    let shard_s: f64 = manifests.iter().map(|(_, m)| m.wall_s).sum();
    let per_shard: Vec<serde_json::Value> = manifests
        .iter()
        .map(|(dir, m)| {
            serde_json::json!({
                "shard": m.shard.to_string(),
                "dir": dir,
                "runs": m.runs,
                "threads": m.threads,
                "wall_s": m.wall_s,
                "simulated_cycles": m.simulated_cycles,
                "cycles_per_s": m.simulated_cycles as f64 / m.wall_s.max(1e-9),
            })
        })
        .collect();
    let merge_s = started.elapsed().as_secs_f64();
    let speed = serde_json::json!({
        "interrupted": false,
        "interrupted_why": null,
        "shards": per_shard,
        "simulated_cycles": cycles,
        "longest_shard_wall_s": longest,
        "shards_wall_s": shard_s,
        "merge_read_s": merge_s,
        "machine": omnifuzz_launcher::machine::Machine::probe(),
    });
    let speed_line = format!(
        "{} runs, {cycles} simulated cycles in {} shards: {shard_s:.1} s of shard time, the longest {longest:.1} s; read and checked in {merge_s:.1} s\n",
        records.len(),
        manifests.len(),
    );
    let results = super::Results {
        out,
        plots,
        identity: &first.sweep,
        cases: first.sweep_cases,
        records: &records,
        why: None,
        interrupted_by: None,
        failures,
    };
    results.publish(speed, &speed_line)
}

/// `p` absolute, with every link of the part of it that exists followed.
fn resolved(p: &Path) -> PathBuf {
    let p = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let mut rest = Vec::new();
    let mut at = p.as_path();
    loop {
        if let Ok(c) = at.canonicalize() {
            return rest.iter().rev().fold(c, |acc, part| acc.join(part));
        }
        match (at.parent(), at.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_os_string());
                at = parent;
            }
            _ => return p,
        }
    }
}

/// A shard directory and its manifest.
type Shard = (PathBuf, Manifest);

/// The failure files of all shards, by name.
type FailureFiles = std::collections::BTreeMap<String, PathBuf>;

/// Every shard's manifest (in shard order, with its directory), all records in case
/// order, and all failure files, after every check.
fn gather(dirs: &[PathBuf]) -> anyhow::Result<(Vec<Shard>, Vec<Record>, FailureFiles)> {
    let Some(first_dir) = dirs.first() else { bail!("no shard directories to merge") };
    let mut manifests: Vec<Shard> = Vec::with_capacity(dirs.len());
    for dir in dirs {
        let m = shard::read_manifest(dir)?;
        if !m.complete {
            bail!(
                "{}: shard {} is not complete ({}): run it again, then merge",
                dir.display(),
                m.shard,
                m.interrupted_why.as_deref().unwrap_or("no reason given")
            );
        }
        manifests.push((dir.clone(), m));
    }
    let base = manifests[0].1.clone();
    for (dir, m) in &manifests[1..] {
        if let Some(d) = base.sweep.difference(&m.sweep) {
            bail!(
                "{} (shard {}) is of another sweep than {} (shard {}): {d}",
                dir.display(),
                m.shard,
                first_dir.display(),
                base.shard
            );
        }
        if m.shard.count != base.shard.count {
            bail!(
                "{} is shard {} but {} is shard {}: the same sweep split two ways",
                dir.display(),
                m.shard,
                first_dir.display(),
                base.shard
            );
        }
    }
    let n = base.shard.count;
    let mut by_index: Vec<Option<usize>> = vec![None; n];
    for (k, (dir, m)) in manifests.iter().enumerate() {
        if let Some(j) = by_index[m.shard.index] {
            bail!("shard {} is given twice: {} and {}", m.shard, manifests[j].0.display(), dir.display());
        }
        by_index[m.shard.index] = Some(k);
    }
    let missing: Vec<String> =
        (0..n).filter(|&k| by_index[k].is_none()).map(|k| format!("{k}/{n}")).collect();
    if !missing.is_empty() {
        bail!(
            "shard{} {} of this sweep {} missing: merge takes every one of its {n} shards",
            if missing.len() == 1 { "" } else { "s" },
            missing.join(", "),
            if missing.len() == 1 { "is" } else { "are" }
        );
    }
    let manifests: Vec<Shard> = by_index.into_iter().flatten().map(|k| manifests[k].clone()).collect();
    // Every run of the sweep once: each shard's records are exactly its cases × the
    // controllers, in order.
    let controllers = &base.sweep.controllers;
    let names = super::failures::FileNames::of_names(controllers);
    let mut shards: Vec<Vec<Record>> = Vec::with_capacity(n);
    let mut failure_files = FailureFiles::new();
    for (dir, m) in &manifests {
        let path = dir.join(shard::RECORDS);
        let (records, digest) = shard::read_records(&path)?;
        if m.records_digest.as_ref() != Some(&digest) {
            bail!(
                "{}: not the records shard {} wrote (their digest is not the one {} gives): run the shard again",
                path.display(),
                m.shard,
                shard::MANIFEST
            );
        }
        let mut expected = (0..base.sweep_cases)
            .filter(|&c| m.shard.owns(c))
            .flat_map(|c| controllers.iter().map(move |name| (c, name)));
        for (line, r) in records.iter().enumerate() {
            match expected.next() {
                Some((c, name)) if r.case == c && &r.controller == name => {}
                Some((c, name)) => bail!(
                    "{}:{}: case {} with {}, where shard {} has case {c} with {name}: not this shard's records",
                    path.display(),
                    line + 1,
                    r.case,
                    r.controller,
                    m.shard
                ),
                None => {
                    bail!("{}:{}: more records than shard {} has runs", path.display(), line + 1, m.shard)
                }
            }
        }
        if let Some((c, name)) = expected.next() {
            bail!(
                "{}: shard {}'s case {c} with {name} is missing (records cut short)",
                path.display(),
                m.shard
            );
        }
        // failures/: exactly the files the records call for, with the bytes vouched for.
        let files = super::failures::list(dir)?;
        let want: std::collections::BTreeSet<String> = names.expected(&records)?.into_iter().collect();
        let stray = files.keys().find(|f| !want.contains(*f));
        let absent = want.iter().find(|f| !files.contains_key(*f));
        if let Some(f) = stray {
            bail!(
                "{}: {f} is no failed run of shard {}'s records",
                dir.join(super::failures::DIR).display(),
                m.shard
            );
        }
        if let Some(f) = absent {
            bail!(
                "{}: {f} is missing (shard {}'s records have that run failing): copy the whole shard directory",
                dir.join(super::failures::DIR).display(),
                m.shard
            );
        }
        if m.failures_digest.as_deref() != Some(super::failures::digest_of(&files)?.as_str()) {
            bail!(
                "{}: not the files shard {} wrote (their digest is not the one {} gives)",
                dir.join(super::failures::DIR).display(),
                m.shard,
                shard::MANIFEST
            );
        }
        failure_files.extend(files);
        shards.push(records);
    }
    // Case order: case c is shard c mod n's (c / n)-th.
    let mut iters: Vec<std::vec::IntoIter<Record>> = shards.into_iter().map(Vec::into_iter).collect();
    let mut records = Vec::with_capacity(base.sweep_cases * controllers.len());
    for c in 0..base.sweep_cases {
        for _ in controllers {
            records.push(iters[c % n].next().context("a shard's records ran out")?);
        }
    }
    // Two shards' cases whose files would share a name: refused as the unsharded sweep
    // refuses them.
    names.expected(&records)?;
    Ok((manifests, records, failure_files))
}

/// The shards' failure files into `out/failures/` (only theirs: stale ones are removed);
/// returns how many cases some controller did not reach, as the records say.
fn write_failures(
    out: &Path,
    files: &FailureFiles,
    records: &[Record],
    controllers: usize,
) -> anyhow::Result<usize> {
    let dir = super::failures::fresh(out)?;
    if !files.is_empty() {
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    for (name, from) in files {
        let to = dir.join(name);
        std::fs::copy(from, &to)
            .with_context(|| format!("cannot copy {} to {}", from.display(), to.display()))?;
    }
    Ok(records.chunks(controllers.max(1)).filter(|runs| runs.iter().any(|r| !r.reached())).count())
}
