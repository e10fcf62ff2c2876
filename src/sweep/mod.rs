//! `omnifuzz sweep`: many scenarios × several controllers, simulated in one process on
//! every core — the navigation-quality measurement. Cases come from scenario files and
//! from the randomized [`families`]; controllers from [`controllers`]. Each run is an
//! `omnifuzz sim` run (the same nodes, on simulated time, reduced to its summary as it
//! goes, so memory stays flat), and results are kept in case order: the same seed gives
//! the same `sweep.csv` whatever the thread count.
//!
//! ```
//! use omnifuzz::sweep::{SweepOptions, families::Family, controllers::parse_list};
//! let mut o = SweepOptions::new(std::env::temp_dir().join("omnifuzz-sweep-doc"));
//! o.count = 2;
//! o.families = vec![Family::ConstantVelocity];
//! o.controllers = parse_list(&["potential-field".into()])?;
//! let cases = omnifuzz::sweep::cases(&o)?;
//! let records = omnifuzz::sweep::run_cases(&cases, &o.controllers, 1, |_, _| {})?;
//! assert_eq!(records.len(), 2);
//! assert!(records.iter().all(|r| r.controller == "potential-field"));
//! # Ok::<(), anyhow::Error>(())
//! ```

pub mod controllers;
pub mod failures;
pub mod families;
pub mod merge;
pub mod plots;
pub mod report;
pub mod shard;

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use omnifuzz_common::record::Outcome;
use omnifuzz_common::scenario::Scenario;

use crate::sim::{ObstacleSource, SimOptions};
use controllers::ControllerSpec;
use families::{Case, Family};
use omnifuzz_launcher::summary::SummaryBuilder;
use report::Record;

/// What a sweep runs and where it writes.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// Scenario files, or directories of them (their `*.toml`, in name order).
    pub files: Vec<PathBuf>,
    /// Generated cases.
    pub count: usize,
    /// Their seed.
    pub seed: u64,
    /// The families they are drawn from.
    pub families: Vec<Family>,
    /// The camera drop rates they draw from.
    pub drop_rates: Vec<f64>,
    /// The controllers every case runs with.
    pub controllers: Vec<ControllerSpec>,
    /// Worker threads.
    pub threads: usize,
    /// Output directory.
    pub out: PathBuf,
    /// Draw the comparison plot.
    pub plots: bool,
    /// Run only this shard's cases and write a shard directory ([`shard`]).
    pub shard: Option<shard::Shard>,
}

impl SweepOptions {
    /// No cases, the three built-in controllers, one thread per CPU, writing to `out`.
    pub fn new(out: PathBuf) -> SweepOptions {
        SweepOptions {
            files: Vec::new(),
            count: 0,
            seed: 1,
            families: Family::ALL.to_vec(),
            drop_rates: vec![0.0, 0.2, 0.5],
            controllers: controllers::BUILTIN
                .iter()
                .map(|n| ControllerSpec::parse(n))
                .collect::<anyhow::Result<_>>()
                .unwrap_or_default(),
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            out,
            plots: true,
            shard: None,
        }
    }

    /// Which sweep this is ([`shard::SweepIdentity`]), the bytes of the files it reads
    /// included.
    pub fn identity(&self) -> anyhow::Result<shard::SweepIdentity> {
        let mut inputs: Vec<Vec<u8>> = Vec::new();
        let mut fis = Vec::new();
        for path in scenario_files(&self.files)? {
            inputs.push(std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?);
            let s = Scenario::from_file(&path)?;
            for r in [&s.controller.force_fis, &s.controller.angle_fis] {
                if let omnifuzz_common::scenario::FisRef::File(p) = s.resolve(r) {
                    fis.push(p);
                }
            }
        }
        for c in &self.controllers {
            let file = Path::new(c.name.trim_end_matches(":truth"));
            if file.is_file() {
                inputs.push(std::fs::read(file).with_context(|| format!("cannot read {}", file.display()))?);
            }
            fis.extend(c.fis_files());
        }
        // A FIS file by the absolute path failures/ names it with, and its bytes.
        for f in fis {
            let f = std::path::absolute(&f).unwrap_or(f);
            inputs.push(f.display().to_string().into_bytes());
            inputs.push(std::fs::read(&f).with_context(|| format!("cannot read {}", f.display()))?);
        }
        let meta = omnifuzz_launcher::meta::RunMeta::now();
        Ok(shard::SweepIdentity {
            seed: self.seed,
            count: self.count,
            files: self.files.clone(),
            families: self.families.iter().map(|f| f.name().to_string()).collect(),
            drop_rates: self.drop_rates.clone(),
            controllers: self.controllers.iter().map(|c| c.name.clone()).collect(),
            inputs_digest: shard::digest(inputs.iter().map(Vec::as_slice)),
            version: meta.version.clone(),
            commit: meta.commit.clone().unwrap_or_else(|| "unknown".to_string()),
            executable: shard::executable()?,
        })
    }
}

/// A sweep's results in case order, with what it cost.
#[derive(Debug, Clone)]
pub struct SweepResult {
    /// One record per run: case-major, controllers in the order given.
    pub records: Vec<Record>,
    /// Wall time of the runs (not the generation), s.
    pub wall_s: f64,
    /// Simulated cycles, all runs.
    pub cycles: u64,
    /// Threads used.
    pub threads: usize,
    /// What else the machine did meanwhile.
    pub conditions: omnifuzz_launcher::machine::Conditions,
    /// The signal that stopped the sweep before every run was done, if one did: then
    /// `records` holds the runs that finished.
    pub interrupted_by: Option<i32>,
    /// How its inputs changed while it ran, if they did (a `.fis` file edited, say): its
    /// runs then mix two versions, and it is no result.
    pub inputs_changed: Option<String>,
}

impl SweepResult {
    /// Why the sweep is not complete, if it is not.
    pub fn interrupted_why(&self, total: usize) -> Option<String> {
        if let Some(d) = &self.inputs_changed {
            return Some(format!(
                "its inputs changed while it ran ({d}): its runs mix two versions of them; run it again"
            ));
        }
        self.interrupted_by.map(|s| {
            format!(
                "interrupted by signal {s} after {:.1} s: {} of {total} runs were done, and what is here is only those",
                self.wall_s,
                self.records.len()
            )
        })
    }
}

/// The sweep's cases: the files' scenarios, then `count` generated ones.
pub fn cases(o: &SweepOptions) -> anyhow::Result<Vec<Case>> {
    // Each family once: a repeated one would silently take more of the turns.
    for (k, f) in o.families.iter().enumerate() {
        if o.families[..k].contains(f) {
            bail!("--families: '{}' is listed twice", f.name());
        }
    }
    // A shard's cases only: case i of the sweep is a function of the seed and i alone.
    let mine = |i: usize| o.shard.is_none_or(|s| s.owns(i));
    let mut out = Vec::new();
    let files = scenario_files(&o.files)?;
    // Every file is read (a shard's included), for names its failures would share.
    let scenarios: Vec<(PathBuf, Scenario)> =
        files.iter().map(|p| Ok((p.clone(), Scenario::from_file(p)?))).collect::<anyhow::Result<_>>()?;
    failures::check_names(&scenarios)?;
    for (index, (_, scenario)) in scenarios.into_iter().enumerate().filter(|(i, _)| mine(*i)) {
        let label = families::label_of(&scenario)?;
        out.push(Case { index, scenario, label });
    }
    if o.drop_rates.iter().any(|d| !(0.0..1.0).contains(d)) {
        bail!("--drop-rates: each must be in [0, 1)");
    }
    let generated: Vec<usize> = (0..o.count).filter(|i| mine(files.len() + i)).collect();
    let made = parallel_map(
        generated.len(),
        o.threads,
        |k| families::generate(o.seed, generated[k], &o.families, &o.drop_rates),
        |_, _| {},
    );
    for c in made {
        let mut c = c?;
        c.index += files.len();
        out.push(c);
    }
    Ok(out)
}

/// The scenario files named: files as given, directories' `*.toml` in name order.
fn scenario_files(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("cannot read {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.extension().is_some_and(|x| x == "toml") && f.is_file())
                .collect();
            if v.is_empty() {
                bail!("{}: no .toml scenario files in it", p.display());
            }
            v.sort();
            out.extend(v);
        } else if p.is_file() {
            out.push(p.clone());
        } else {
            bail!("no scenario file or directory {}", p.display());
        }
    }
    Ok(out)
}

/// Runs every case with every controller on `threads` threads; `progress(done, total)` is
/// called from this thread about twice a second. Records come back in case order.
pub fn run_cases(
    cases: &[Case],
    controllers: &[ControllerSpec],
    threads: usize,
    progress: impl FnMut(usize, usize),
) -> anyhow::Result<Vec<Record>> {
    let records = run_cases_until(cases, controllers, threads, progress, &|| false)?;
    Ok(records.into_iter().map(|r| r.unwrap_or_else(|| unreachable!("never stopped"))).collect())
}

/// [`run_cases`], until `stopped()` says to stop: a run not started by then is `None`.
pub fn run_cases_until(
    cases: &[Case],
    controllers: &[ControllerSpec],
    threads: usize,
    progress: impl FnMut(usize, usize),
    stopped: &(dyn Fn() -> bool + Sync),
) -> anyhow::Result<Vec<Option<Record>>> {
    // A controller that cannot be built fails the sweep before it starts, not per run.
    if let Some(c) = cases.first() {
        for spec in controllers {
            omnifuzz_controller::Controller::from_scenario(&spec.apply(&c.scenario))
                .with_context(|| format!("controller {}", spec.name))?;
        }
    }
    let n = controllers.len();
    let records = parallel_map_until(
        cases.len() * n,
        threads,
        |j| run_one(&cases[j / n], &controllers[j % n]),
        progress,
        stopped,
    );
    records.into_iter().map(Option::transpose).collect()
}

/// One run, reduced to its record.
fn run_one(case: &Case, spec: &ControllerSpec) -> anyhow::Result<Record> {
    let s = spec.apply(&case.scenario);
    let mut b = SummaryBuilder::new(&s);
    let o = SimOptions { duration_s: None, obstacle: spec.obstacle, faults: None };
    let outcome = match crate::sim::run_into(&s, o, &mut b, |_| ControlFlow::Continue(())) {
        Ok(outcome) => Ok(outcome),
        // A diverged plant is a result (the controller drove the model out of its
        // range), not a reason to lose the sweep.
        Err(e) if e.downcast_ref::<omnifuzz_plant::Divergence>().is_some() => Err(()),
        Err(e) => return Err(e.context(format!("{} with {}", s.name, spec.name))),
    };
    let summary = b.finish(outcome.unwrap_or(Outcome::Stopped));
    Ok(Record::new(case.index, case, spec, &summary, outcome.is_err()))
}

/// `f(0..n)` on `threads` threads, in index order; `progress(done, n)` on this thread.
fn parallel_map<T: Send>(
    n: usize,
    threads: usize,
    f: impl Fn(usize) -> T + Sync,
    progress: impl FnMut(usize, usize),
) -> Vec<T> {
    let out = parallel_map_until(n, threads, f, progress, &|| false);
    // Never stopped: every index below n was computed.
    out.into_iter().map(|v| v.unwrap_or_else(|| unreachable!("every index is computed"))).collect()
}

/// [`parallel_map`] until `stopped()`: an index no thread had started by then is `None`
/// (one started is finished).
fn parallel_map_until<T: Send>(
    n: usize,
    threads: usize,
    f: impl Fn(usize) -> T + Sync,
    mut progress: impl FnMut(usize, usize),
    stopped: &(dyn Fn() -> bool + Sync),
) -> Vec<Option<T>> {
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let (tx, rx) = crossbeam_channel::unbounded::<(usize, T)>();
    let mut out: Vec<Option<T>> = (0..n).map(|_| None).collect();
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, n.max(1)) {
            let tx = tx.clone();
            let (next, stop, f) = (&next, &stop, &f);
            scope.spawn(move || {
                while !stop.load(Ordering::Relaxed) && !stopped() {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n || tx.send((i, f(i))).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        let mut done = 0;
        let mut last = Instant::now();
        loop {
            match rx.recv_timeout(Duration::from_millis(500)) {
                Ok((i, v)) => {
                    out[i] = Some(v);
                    done += 1;
                }
                Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
                Err(crossbeam_channel::RecvTimeoutError::Disconnected) => break,
            }
            if last.elapsed() >= Duration::from_millis(500) || done == n {
                last = Instant::now();
                progress(done, n);
            }
        }
        stop.store(true, Ordering::Relaxed);
    });
    out
}

/// What a sweep writes into its `--out`: removed when a sweep starts there, so an earlier
/// sweep's results never look like this one's (a stopped sweep's are marked as such).
const OUTPUTS: [&str; 8] = [
    "sweep.csv",
    "sweep.json",
    "speed.json",
    "sweep.png",
    "report.html",
    INTERRUPTED_FILE,
    shard::MANIFEST,
    shard::RECORDS,
];

/// The marker beside an interrupted sweep's partial results: what stopped it.
pub const INTERRUPTED_FILE: &str = "INTERRUPTED";

/// Runs a whole sweep: cases, runs, `sweep.csv`, `sweep.json`, `speed.json`, the failing
/// cases' scenario files and the plot; prints the table.
pub fn run(o: &SweepOptions) -> anyhow::Result<SweepResult> {
    let r = run_to_outputs(o);
    if let (Err(e), Some(_)) = (&r, o.shard) {
        // A shard that failed says so where `merge` looks, not "still running". (Any
        // manifest there is this run's: an earlier one was removed first.)
        if let Ok(mut m) = shard::read_manifest(&o.out)
            && !m.complete
        {
            m.interrupted_why = Some(format!("it failed: {e:#}"));
            let _ = m.write(&o.out);
        }
    }
    r
}

fn run_to_outputs(o: &SweepOptions) -> anyhow::Result<SweepResult> {
    if o.files.is_empty() && o.count == 0 {
        bail!("nothing to run: give scenario files or directories, or --count N generated cases");
    }
    std::fs::create_dir_all(&o.out).with_context(|| format!("cannot create {}", o.out.display()))?;
    for name in OUTPUTS {
        omnifuzz_launcher::output::remove_earlier(&o.out.join(name), "sweep")?;
    }
    let stop = omnifuzz_common::signals::Termination::install()?;
    let generation = Instant::now();
    let identity = o.identity()?;
    let sweep_cases = scenario_files(&o.files)?.len() + o.count;
    let who = match o.shard {
        Some(s) => {
            // Marked unfinished from the start: a shard killed before its end is refused
            // by `merge` as such, not mistaken for another kind of directory.
            shard::Manifest::started(identity.clone(), s, sweep_cases, o.controllers.len()).write(&o.out)?;
            omnifuzz_launcher::note!(
                "sweep shard {s}: generating its {} of the {sweep_cases} cases (seed {}) …",
                s.cases_of(sweep_cases),
                o.seed
            );
            format!("sweep shard {s}")
        }
        None => {
            omnifuzz_launcher::note!("sweep: generating {} cases (seed {}) …", o.count, o.seed);
            "sweep".to_string()
        }
    };
    let cases = cases(o)?;
    if let Some(s) = o.shard.filter(|_| cases.is_empty()) {
        omnifuzz_launcher::note!(
            "warning: shard {s} has none of the sweep's {sweep_cases} cases (more shards than cases); it is still one of the {} that merge takes",
            s.count
        );
    }
    let total = cases.len() * o.controllers.len();
    // No more threads than runs: the count reported is the count that ran.
    let threads = o.threads.clamp(1, total.max(1));
    omnifuzz_launcher::note!(
        "{who}: {} cases × {} controllers = {total} runs on {threads} thread{} ({:.1} s to generate)",
        cases.len(),
        o.controllers.len(),
        if threads == 1 { "" } else { "s" },
        generation.elapsed().as_secs_f64()
    );
    let started = Instant::now();
    let before = omnifuzz_launcher::machine::Snapshot::take();
    let mut shown = 0;
    let records = run_cases_until(
        &cases,
        &o.controllers,
        threads,
        |done, n| {
            // A line every 5 % (and at the end): a log, not a terminal animation.
            if done * 20 / n.max(1) > shown || done == n {
                shown = done * 20 / n.max(1);
                let t = started.elapsed().as_secs_f64();
                let left = if done > 0 { t * (n - done) as f64 / done as f64 } else { f64::NAN };
                omnifuzz_launcher::note!(
                    "  {who}: {done}/{n} runs ({:.0} %), {t:.0} s, ~{left:.0} s left",
                    100.0 * done as f64 / n as f64
                );
            }
        },
        &|| stop.requested(),
    )?;
    // A stop keeps the runs that finished, and says so in every file it writes.
    let interrupted_by = stop.signal();
    let records: Vec<Record> = records.into_iter().flatten().collect();
    let wall_s = started.elapsed().as_secs_f64();
    let conditions = omnifuzz_launcher::machine::Snapshot::take().conditions_since(&before, "sweep");
    for n in &conditions.notes {
        omnifuzz_launcher::note!("warning: while the sweep ran, {n}: its speed is not a clean measurement");
    }
    let cycles = records.iter().map(|r| r.cycles).sum();
    // Files are read again by every run: the same files as at the start, or no result.
    let inputs_changed = identity.difference(&o.identity()?);
    let result = SweepResult { records, wall_s, cycles, threads, conditions, interrupted_by, inputs_changed };
    match o.shard {
        Some(s) => write_shard(o, &identity, s, sweep_cases, &cases, &result)?,
        None => write_outputs(o, &identity, &cases, &result)?,
    }
    Ok(result)
}

/// A shard's directory: its records exactly, its failures, and last its manifest (so a
/// manifest that says complete comes after everything it vouches for).
fn write_shard(
    o: &SweepOptions,
    identity: &shard::SweepIdentity,
    s: shard::Shard,
    sweep_cases: usize,
    cases: &[Case],
    r: &SweepResult,
) -> anyhow::Result<()> {
    let why = r.interrupted_why(cases.len() * o.controllers.len());
    if let Some(why) = &why {
        omnifuzz_launcher::note!("{why}");
        omnifuzz_launcher::output::write_whole(&o.out.join(INTERRUPTED_FILE), format!("{why}\n").as_bytes())?;
    }
    let records_digest = shard::write_records(&o.out.join(shard::RECORDS), &r.records)?;
    let failures = failures::write(&o.out, cases, &r.records, &o.controllers)?;
    let manifest = shard::Manifest {
        complete: why.is_none(),
        interrupted_why: why.clone(),
        wall_s: r.wall_s,
        threads: r.threads,
        simulated_cycles: r.cycles,
        records_digest: Some(records_digest),
        failures_digest: Some(failures::digest_of(&failures::list(&o.out)?)?),
        ..shard::Manifest::started(identity.clone(), s, sweep_cases, o.controllers.len())
    };
    manifest.write(&o.out)?;
    let rate = r.cycles as f64 / r.wall_s.max(1e-9);
    let mut text = match &why {
        Some(why) => format!("INTERRUPTED: {why}\n"),
        None => String::new(),
    };
    text += &format!(
        "sweep shard {s}: {} runs ({} cases × {} controllers), {} simulated cycles in {:.1} s on {} thread{}: {rate:.0} cycles/s ({:.0} per thread); {failures} cases some controller did not reach\n",
        r.records.len(),
        cases.len(),
        o.controllers.len(),
        r.cycles,
        r.wall_s,
        r.threads,
        if r.threads == 1 { "" } else { "s" },
        rate / r.threads.max(1) as f64
    );
    text += &format!(
        "wrote {} ({}, {}{}): merge the {} shards with `omnifuzz sweep merge DIR… --out OUT`\n",
        o.out.display(),
        shard::MANIFEST,
        shard::RECORDS,
        if failures > 0 { ", failures/" } else { "" },
        s.count
    );
    omnifuzz_launcher::output::print(&text)
}

fn write_outputs(
    o: &SweepOptions,
    identity: &shard::SweepIdentity,
    cases: &[Case],
    r: &SweepResult,
) -> anyhow::Result<()> {
    let why = r.interrupted_why(cases.len() * o.controllers.len());
    if let Some(why) = &why {
        // Before anything else is written: a stopped sweep's files are never unmarked.
        omnifuzz_launcher::note!("{why}");
        omnifuzz_launcher::output::write_whole(&o.out.join(INTERRUPTED_FILE), format!("{why}\n").as_bytes())?;
    }
    let speed = serde_json::json!({
        "interrupted": why.is_some(),
        "interrupted_why": why,
        "threads": r.threads,
        "wall_s": r.wall_s,
        "simulated_cycles": r.cycles,
        "cycles_per_s": r.cycles as f64 / r.wall_s.max(1e-9),
        "cycles_per_s_per_thread": r.cycles as f64 / r.wall_s.max(1e-9) / r.threads.max(1) as f64,
        "machine": omnifuzz_launcher::machine::Machine::probe(),
        "conditions": r.conditions,
    });
    let failures = failures::write(&o.out, cases, &r.records, &o.controllers)?;
    let speed_line = format!(
        "{} runs, {} simulated cycles in {:.1} s on {} thread{}: {:.0} cycles/s ({:.0} per thread)\n",
        r.records.len(),
        r.cycles,
        r.wall_s,
        r.threads,
        if r.threads == 1 { "" } else { "s" },
        r.cycles as f64 / r.wall_s.max(1e-9),
        r.cycles as f64 / r.wall_s.max(1e-9) / r.threads.max(1) as f64
    );
    let results = Results {
        out: &o.out,
        plots: o.plots,
        identity,
        cases: cases.len(),
        records: &r.records,
        why: why.as_deref(),
        interrupted_by: r.interrupted_by,
        failures,
    };
    results.publish(speed, &speed_line)
}

/// What a sweep publishes, from one process or merged from shards: the same files from
/// the same records.
pub(crate) struct Results<'a> {
    pub out: &'a Path,
    pub plots: bool,
    pub identity: &'a shard::SweepIdentity,
    /// The sweep's cases.
    pub cases: usize,
    /// Its records, in case order.
    pub records: &'a [Record],
    /// Why it is not complete, if it is not.
    pub why: Option<&'a str>,
    pub interrupted_by: Option<i32>,
    /// Cases some controller did not reach (their files are in `failures/`).
    pub failures: usize,
}

impl Results<'_> {
    /// Writes `sweep.csv`, `sweep.json`, `speed.json` (`speed`), the plot and the page,
    /// and prints the table (`speed_line` under it).
    pub fn publish(&self, speed: serde_json::Value, speed_line: &str) -> anyhow::Result<()> {
        let (o, why) = (self.identity, self.why);
        let names = &o.controllers;
        let csv = self.out.join("sweep.csv");
        std::fs::write(&csv, report::csv(self.records))
            .with_context(|| format!("cannot write {}", csv.display()))?;
        let aggregates = report::aggregate(self.records, names);
        let doc = serde_json::json!({
            "interrupted": why.is_some(),
            "interrupted_by": self.interrupted_by,
            "interrupted_why": why,
            "seed": o.seed,
            "count": o.count,
            "files": o.files,
            "families": o.families,
            "drop_rates": o.drop_rates,
            "controllers": names,
            "cases": self.cases,
            "runs": self.records.len(),
            "groups": aggregates.groups,
            "comparisons": aggregates.comparisons,
        });
        write_json(&self.out.join("sweep.json"), &doc)?;
        write_json(&self.out.join("speed.json"), &speed)?;
        let plot = if self.plots {
            Some(plots::plot_sweep(self.out, &aggregates, self.records, names)?)
        } else {
            None
        };
        let mut text = String::new();
        if let Some(why) = why {
            text += &format!("INTERRUPTED: {why}\n\n");
        }
        text += &report::text(&aggregates, names);
        text += "\n";
        text += speed_line;
        let failures = self.failures;
        text += &format!("wrote {} (sweep.csv, sweep.json, speed.json", self.out.display());
        if failures > 0 {
            text += &format!(", failures/ with the {failures} cases some controller did not reach");
        }
        if let Some(p) = &plot {
            text += &format!(", {}", p.file_name().and_then(|n| n.to_str()).unwrap_or_default());
        }
        text += ", report.html)\n";
        // The page shows the aggregates and the speed, not a row per run (sweep.csv has those).
        let mut page_doc = doc.clone();
        page_doc["speed"] = speed;
        if page_doc.get("context").is_none() {
            page_doc["context"] = serde_json::to_value(omnifuzz_launcher::meta::RunMeta::now())?;
        }
        let images: Vec<_> = plot.into_iter().collect();
        crate::html::Page { title: "sweep", text: &text, summary: &page_doc, images: &images }
            .write(self.out)?;
        omnifuzz_launcher::output::print(&text)
    }
}

pub(crate) fn write_json(path: &Path, v: &serde_json::Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(v)? + "\n";
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// What the controller is told, for reports.
pub fn source_name(o: ObstacleSource) -> &'static str {
    match o {
        ObstacleSource::Estimate => "estimate",
        ObstacleSource::Truth => "truth",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sweep_is_another_when_a_fis_file_its_controller_file_names_changes() {
        let dir = std::env::temp_dir().join(format!("omnifuzz-identity-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fis/ablation");
        for f in ["2-force.toml", "force-mfs.fis"] {
            std::fs::copy(root.join(f), dir.join(f)).unwrap();
        }
        let mut o = SweepOptions::new(dir.join("out"));
        o.count = 3;
        o.controllers = controllers::parse_list(&[dir.join("2-force.toml").display().to_string()]).unwrap();
        let before = o.identity().unwrap();
        assert_eq!(before, o.identity().unwrap(), "the identity is a function of the inputs");
        let fis = dir.join("force-mfs.fis");
        let text = std::fs::read_to_string(&fis).unwrap();
        std::fs::write(&fis, text + "\n").unwrap();
        let after = o.identity().unwrap();
        assert!(before.difference(&after).is_some_and(|d| d.starts_with("inputs_digest")));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn parallel_map_keeps_index_order_whatever_the_threads() {
        for threads in [1, 2, 7] {
            let v = parallel_map(50, threads, |i| i * i, |_, _| {});
            assert_eq!(v, (0..50).map(|i| i * i).collect::<Vec<_>>());
        }
        assert!(parallel_map(0, 3, |i| i, |_, _| {}).is_empty());
    }
}
