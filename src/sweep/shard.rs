//! A sweep split across machines: shard `K/N` runs the cases whose index is `K` modulo `N`
//! (every controller on each), and writes them as a shard directory that says which shard
//! of which sweep it is; `omnifuzz sweep merge` puts `N` of them back together into what
//! one unsharded sweep writes, byte for byte.
//!
//! Round robin rather than contiguous blocks: the families take turns by index, and a
//! family's runs cost more or less (a long trip simulates four times the cycles of a
//! near target), so blocks would give shards unequal work and a shard's ETA would not
//! hold; every round-robin shard is a sample of every family. Merging interleaves by case
//! index, which the records carry.
//!
//! ```
//! use omnifuzz::sweep::shard::Shard;
//! let s: Shard = "1/3".parse()?;
//! assert!(s.owns(4) && !s.owns(3));
//! // A Slurm array task, as its job script sees it (`--array=0-2`).
//! let env = |k: &str| match k {
//!     "SLURM_ARRAY_TASK_ID" => Some("2".to_string()),
//!     "SLURM_ARRAY_TASK_COUNT" => Some("3".to_string()),
//!     "SLURM_ARRAY_TASK_MIN" => Some("0".to_string()),
//!     _ => None,
//! };
//! assert_eq!(Shard::from_env(env, None)?, "2/3".parse()?);
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::fmt;
use std::path::Path;

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};

use super::report::Record;

/// Shard `index` of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// K: which one, from 0.
    pub index: usize,
    /// N: how many.
    pub count: usize,
}

/// The most shards a sweep is split into (as many as a sweep has cases at most).
pub const MAX_SHARDS: usize = 1_000_000;

impl Shard {
    /// Whether case `case` is this shard's.
    pub fn owns(self, case: usize) -> bool {
        case % self.count == self.index
    }

    /// How many of a sweep's `cases` cases are this shard's.
    pub fn cases_of(self, cases: usize) -> usize {
        cases / self.count + usize::from(cases % self.count > self.index)
    }

    /// The shard a scheduler's task is, from its environment (`var` reads one variable):
    /// a Slurm job array's `SLURM_ARRAY_TASK_ID` as the index of `count` shards, or
    /// without `count` of `SLURM_ARRAY_TASK_COUNT` (offset by `SLURM_ARRAY_TASK_MIN`, so
    /// `--array=1-4` works too); or a Kubernetes Indexed Job's `JOB_COMPLETION_INDEX` with
    /// `count` (its `completions`, which the pod is not told).
    pub fn from_env(var: impl Fn(&str) -> Option<String>, count: Option<usize>) -> anyhow::Result<Shard> {
        let number = |name: &str| -> anyhow::Result<Option<usize>> {
            match var(name) {
                None => Ok(None),
                Some(v) => v
                    .trim()
                    .parse::<usize>()
                    .map(Some)
                    .with_context(|| format!("{name}={v:?} is not a whole number")),
            }
        };
        if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            // With --shard-count the task ID is the shard's index as it is: an array of
            // some of the shards (a rerun of one, `--array=2`) is still those shards.
            if let Some(n) = count {
                return Shard::new(id, n).with_context(|| {
                    format!("SLURM_ARRAY_TASK_ID={id} with --shard-count {n}: the array's task IDs are the shards' indices, 0 to {}", n.saturating_sub(1))
                });
            }
            let Some(n) = number("SLURM_ARRAY_TASK_COUNT")? else {
                bail!("SLURM_ARRAY_TASK_ID is set but not SLURM_ARRAY_TASK_COUNT: give --shard-count N")
            };
            if number("SLURM_ARRAY_TASK_STEP")?.is_some_and(|s| s != 1) {
                bail!(
                    "a sharded sweep's array must be consecutive (--array=0-{}, no step), or give --shard-count N",
                    n.saturating_sub(1)
                );
            }
            let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            if n == 1 && min > 0 {
                bail!(
                    "an array of the one task {id}: a rerun of one task of a bigger array, which Slurm does not say the size of; give --shard-count N (the whole array's size)"
                );
            }
            let index = id
                .checked_sub(min)
                .with_context(|| format!("SLURM_ARRAY_TASK_ID={id} is below SLURM_ARRAY_TASK_MIN={min}"))?;
            return Shard::new(index, n).context("from Slurm's array variables");
        }
        if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let Some(n) = count else {
                bail!(
                    "JOB_COMPLETION_INDEX is set, but a pod is not told its Job's completions: give --shard-count N (the Job's .spec.completions)"
                )
            };
            return Shard::new(index, n).context("from JOB_COMPLETION_INDEX");
        }
        bail!(
            "--shard-from-env: neither SLURM_ARRAY_TASK_ID (a Slurm job array) nor JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) is set"
        )
    }

    /// Shard `index` of `count`, checked.
    pub fn new(index: usize, count: usize) -> anyhow::Result<Shard> {
        if count == 0 || count > MAX_SHARDS {
            bail!("a sweep splits into 1 to {MAX_SHARDS} shards, not {count}");
        }
        if index >= count {
            bail!("shard {index} of {count}: shards are numbered 0 to {}", count - 1);
        }
        Ok(Shard { index, count })
    }
}

impl std::str::FromStr for Shard {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> anyhow::Result<Shard> {
        let Some((k, n)) = s.split_once('/') else {
            bail!("'{s}': a shard is K/N, as 0/4 (the first of four)")
        };
        let k = k.trim().parse().with_context(|| format!("'{s}': K is not a shard number (0 to N − 1)"))?;
        let n = n
            .trim()
            .parse()
            .with_context(|| format!("'{s}': N is not a count of shards (1 to {MAX_SHARDS})"))?;
        Shard::new(k, n)
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Which sweep a shard is of: everything its cases and runs are a function of. Two shards
/// merge only if theirs are equal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepIdentity {
    /// The generated cases' seed.
    pub seed: u64,
    /// How many were generated.
    pub count: usize,
    /// The scenario files, as given.
    pub files: Vec<std::path::PathBuf>,
    /// The families, by name, in order.
    pub families: Vec<String>,
    /// The camera drop rates.
    pub drop_rates: Vec<f64>,
    /// The controllers, by name, in order.
    pub controllers: Vec<String>,
    /// A digest of the bytes of every file the sweep read (scenario files, controller
    /// files, the FIS files either names, with the absolute paths those are written into
    /// failures with): the same paths with other contents are another sweep.
    pub inputs_digest: String,
    /// The omnifuzz that ran it: the version and the commit it was built from.
    pub version: String,
    /// (See `version`.)
    pub commit: String,
    /// Its executable's and C library's bytes ([`executable`]): a rebuild of the same
    /// commit with other code, or another C library's math, is another sweep.
    pub executable: String,
}

impl SweepIdentity {
    /// The first field in which `other` differs, as "field: ours ≠ theirs".
    pub fn difference(&self, other: &SweepIdentity) -> Option<String> {
        let as_map = |i: &SweepIdentity| match serde_json::to_value(i) {
            Ok(serde_json::Value::Object(m)) => Some(m),
            _ => None,
        };
        let (Some(a), Some(b)) = (as_map(self), as_map(other)) else {
            // Not comparable field by field: only equal if equal.
            return (self != other).then(|| "an identity that cannot be compared".to_string());
        };
        let field = a.iter().find(|(k, v)| b.get(*k) != Some(v)).map(|(k, v)| {
            let theirs = b.get(k).map_or("nothing".to_string(), |x| x.to_string());
            format!("{k} {theirs} ≠ {v}")
        });
        // NaN drop rates compare unequal as values but equal as JSON (null).
        field.or_else(|| (self != other).then(|| "a drop rate that is not a number".to_string()))
    }
}

/// A 64-bit FNV-1a digest of `parts` (each length-prefixed), as hex: enough to tell two
/// inputs apart by mistake, which is all it is for.
pub fn digest<'a>(parts: impl IntoIterator<Item = &'a [u8]>) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |b: u8| {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    };
    for p in parts {
        for b in (p.len() as u64).to_le_bytes() {
            eat(b);
        }
        for &b in p {
            eat(b);
        }
    }
    format!("{h:016x}")
}

/// The running program's digest: CRC-32 and length of the bytes of its executable and of
/// the C library it runs with (`libc`, `libm`: the plant's trigonometry is theirs), as
/// `crc32:<hex>:<bytes>:<the CPU's math features>`. Read once a process: ~0.1 s for a debug-info build. Only those
/// two libraries, always mapped from the start: one a process loads later (an NSS module
/// for a user name, say) would make two runs of one program differ.
pub fn executable() -> anyhow::Result<String> {
    static DIGEST: std::sync::OnceLock<Result<String, String>> = std::sync::OnceLock::new();
    let d = DIGEST.get_or_init(|| {
        let mut h = crc32fast::Hasher::new();
        let mut len = 0usize;
        // /proc/self/exe: this process's image even if its file was replaced since.
        let exe = std::fs::read("/proc/self/exe").map_err(|e| format!("cannot read this executable: {e}"))?;
        let me = std::fs::read_link("/proc/self/exe").ok();
        let maps = std::fs::read_to_string("/proc/self/maps").unwrap_or_default();
        let mut libraries: Vec<&str> = maps
            .lines()
            .filter(|l| l.split_whitespace().nth(1).is_some_and(|perms| perms.contains('x')))
            .filter_map(|l| l.split_whitespace().nth(5))
            .filter(|p| p.starts_with('/') && me.as_deref() != Some(Path::new(p)))
            .filter(|p| {
                let name = Path::new(p).file_name().and_then(|n| n.to_str()).unwrap_or("");
                ["libc.", "libc-", "libm.", "libm-"].iter().any(|c| name.starts_with(c))
            })
            .collect();
        libraries.sort_unstable();
        libraries.dedup();
        for part in std::iter::once(Ok(exe)).chain(libraries.iter().map(std::fs::read)) {
            let bytes = part.map_err(|e| format!("cannot read a library this executable runs with: {e}"))?;
            h.update(&(bytes.len() as u64).to_le_bytes());
            h.update(&bytes);
            len += bytes.len();
        }
        Ok(format!("crc32:{:08x}:{len}:{}", h.finalize(), math_features()))
    });
    d.clone().map_err(anyhow::Error::msg)
}

/// The CPU features glibc's `libm` picks its `sin`, `cos`, `atan`… by at load time (its
/// IFUNC variants: SSE2, AVX, AVX2 with FMA), so two CPUs that differ there are other
/// sweeps.
fn math_features() -> String {
    #[cfg(target_arch = "x86_64")]
    {
        let has = [
            ("avx", std::arch::is_x86_feature_detected!("avx")),
            ("avx2", std::arch::is_x86_feature_detected!("avx2")),
            ("fma", std::arch::is_x86_feature_detected!("fma")),
        ];
        let names: Vec<&str> = has.iter().filter(|(_, y)| *y).map(|(n, _)| *n).collect();
        if names.is_empty() { "sse2".to_string() } else { names.join("+") }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        std::env::consts::ARCH.to_string()
    }
}

/// `shard.json`: what a shard directory is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Which sweep.
    pub sweep: SweepIdentity,
    /// Which shard of it.
    pub shard: Shard,
    /// The sweep's cases, all shards together.
    pub sweep_cases: usize,
    /// This shard's runs (its cases × the controllers), as `records.tsv` holds them when
    /// complete.
    pub runs: usize,
    /// Whether every run of the shard is in `records.tsv`.
    pub complete: bool,
    /// Why not, if not.
    pub interrupted_why: Option<String>,
    /// Wall time of its runs, s.
    pub wall_s: f64,
    /// Threads.
    pub threads: usize,
    /// Simulated cycles.
    pub simulated_cycles: u64,
    /// A digest of `records.tsv`'s bytes, when complete.
    pub records_digest: Option<String>,
    /// A digest of `failures/` (names and bytes, as the failures module takes it), when
    /// complete.
    pub failures_digest: Option<String>,
}

impl Manifest {
    /// A shard's manifest as it starts: not complete until it is rewritten at its end, so a
    /// shard killed before then is refused as unfinished.
    pub fn started(sweep: SweepIdentity, shard: Shard, sweep_cases: usize, controllers: usize) -> Manifest {
        Manifest {
            sweep,
            shard,
            sweep_cases,
            runs: shard.cases_of(sweep_cases) * controllers,
            complete: false,
            interrupted_why: Some("it was still running (or was killed before it finished)".to_string()),
            wall_s: 0.0,
            threads: 0,
            simulated_cycles: 0,
            records_digest: None,
            failures_digest: None,
        }
    }

    /// Writes it as `<dir>/shard.json`, whole or not at all.
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        let text = serde_json::to_string_pretty(self)? + "\n";
        omnifuzz_launcher::output::write_whole(&dir.join(MANIFEST), text.as_bytes())
    }
}

/// The file names of a shard directory.
pub const MANIFEST: &str = "shard.json";
/// (See [`MANIFEST`].)
pub const RECORDS: &str = "records.tsv";

/// Writes a shard's records, exactly (every number as Rust's shortest round-trip form,
/// `NaN` and `inf` included), one per line; returns the digest of what it wrote.
pub fn write_records(path: &Path, records: &[Record]) -> anyhow::Result<String> {
    let mut s = String::with_capacity(220 * (records.len() + 1));
    for r in records {
        s += &r.to_exact_line();
        s.push('\n');
    }
    omnifuzz_launcher::output::write_whole(path, s.as_bytes())?;
    Ok(digest([s.as_bytes()]))
}

/// Reads what [`write_records`] wrote.
pub fn read_records(path: &Path) -> anyhow::Result<(Vec<Record>, String)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let records = text
        .lines()
        .enumerate()
        .map(|(i, l)| Record::from_exact_line(l).with_context(|| format!("{}:{}", path.display(), i + 1)))
        .collect::<anyhow::Result<_>>()?;
    Ok((records, digest([text.as_bytes()])))
}

/// Reads a shard directory's manifest.
pub fn read_manifest(dir: &Path) -> anyhow::Result<Manifest> {
    let path = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "{}: not a shard directory (no {MANIFEST}; `omnifuzz sweep --shard K/N` makes one)",
            dir.display()
        )
    })?;
    let m: Manifest =
        serde_json::from_str(&text).with_context(|| format!("{}: not a shard manifest", path.display()))?;
    // What the merge indexes by and allocates for, checked before it does.
    Shard::new(m.shard.index, m.shard.count).with_context(|| format!("{}: not a shard", path.display()))?;
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_cases_round_robin() {
        for n in 1..6 {
            let shards: Vec<Shard> = (0..n).map(|k| Shard::new(k, n).unwrap()).collect();
            for case in 0..50 {
                assert_eq!(shards.iter().filter(|s| s.owns(case)).count(), 1);
            }
            for cases in 0..20 {
                let total: usize = shards.iter().map(|s| s.cases_of(cases)).sum();
                assert_eq!(total, cases);
                for s in &shards {
                    assert_eq!(s.cases_of(cases), (0..cases).filter(|&c| s.owns(c)).count());
                }
            }
        }
    }

    #[test]
    fn a_shard_is_read_as_k_of_n_and_a_bad_one_is_refused_with_the_form() {
        assert_eq!("0/1".parse::<Shard>().unwrap(), Shard { index: 0, count: 1 });
        assert_eq!(" 3 / 4 ".parse::<Shard>().unwrap().to_string(), "3/4");
        for bad in ["4/4", "1/0", "-1/3", "x/3", "3", "1/2/3", "", "0/2000000"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        assert!("3".parse::<Shard>().unwrap_err().to_string().contains("K/N"));
    }

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| vars.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
    }

    #[test]
    fn the_schedulers_variables_say_which_shard() {
        let slurm =
            [("SLURM_ARRAY_TASK_ID", "4"), ("SLURM_ARRAY_TASK_COUNT", "4"), ("SLURM_ARRAY_TASK_MIN", "1")];
        assert_eq!(Shard::from_env(env(&slurm), None).unwrap(), Shard { index: 3, count: 4 });
        let k8s = [("JOB_COMPLETION_INDEX", "2")];
        assert_eq!(Shard::from_env(env(&k8s), Some(3)).unwrap(), Shard { index: 2, count: 3 });
        // What is missing or wrong is said.
        let e = Shard::from_env(env(&k8s), None).unwrap_err().to_string();
        assert!(e.contains("--shard-count"), "{e}");
        let e = Shard::from_env(env(&[]), None).unwrap_err().to_string();
        assert!(e.contains("SLURM_ARRAY_TASK_ID") && e.contains("JOB_COMPLETION_INDEX"), "{e}");
        let stepped =
            [("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_COUNT", "2"), ("SLURM_ARRAY_TASK_STEP", "2")];
        assert!(Shard::from_env(env(&stepped), None).is_err());
        let beyond = [("JOB_COMPLETION_INDEX", "3")];
        assert!(Shard::from_env(env(&beyond), Some(3)).is_err());
        let garbled = [("JOB_COMPLETION_INDEX", "two")];
        assert!(format!("{:#}", Shard::from_env(env(&garbled), Some(3)).unwrap_err()).contains("two"));
        // A rerun of one task of a 4-task array (`sbatch --array=2`): Slurm says an array
        // of one; with --shard-count the task ID is the shard's index, without it refused.
        let rerun =
            [("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_COUNT", "1"), ("SLURM_ARRAY_TASK_MIN", "2")];
        assert_eq!(Shard::from_env(env(&rerun), Some(4)).unwrap(), Shard { index: 2, count: 4 });
        let e = Shard::from_env(env(&rerun), None).unwrap_err().to_string();
        assert!(e.contains("--shard-count"), "{e}");
        // With --shard-count the IDs are indices: an array from 1 does not fit.
        let from_one =
            [("SLURM_ARRAY_TASK_ID", "4"), ("SLURM_ARRAY_TASK_COUNT", "4"), ("SLURM_ARRAY_TASK_MIN", "1")];
        assert!(format!("{:#}", Shard::from_env(env(&from_one), Some(4)).unwrap_err()).contains("0 to 3"));
    }

    #[test]
    fn a_digest_tells_inputs_apart_and_is_stable() {
        assert_eq!(digest([b"ab".as_slice(), b"c"]), digest([b"ab".as_slice(), b"c"]));
        assert_ne!(digest([b"ab".as_slice(), b"c"]), digest([b"a".as_slice(), b"bc"]));
    }
}
