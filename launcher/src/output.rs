//! The files a run writes and reads back: `trajectory.csv`, `measurements.csv`,
//! `timing.csv`, `summary.json`, and what the terminal shows.
//!
//! Numbers are written in Rust's shortest round-trip form, so the same seed gives the
//! same bytes and a reader gets back exactly the values the run used. Logs are written and
//! read a row at a time ([`LogFiles`], [`for_each_row`]): a day-long run never has to fit
//! in memory. A final line without its newline is a record torn by a crash mid-write (a
//! SIGKILLed plant): it is left out, never misread.
//!
//! ```
//! use omnifuzz_common::record::{CycleRow, RowSink};
//! let dir = std::env::temp_dir().join(format!("omnifuzz-output-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! let mut logs = omnifuzz_launcher::output::LogFiles::create(&dir)?;
//! logs.push_row(CycleRow { cycle: 0, ..Default::default() });
//! logs.finish()?;
//! let mut cycles = Vec::new();
//! omnifuzz_launcher::output::for_each_row(&dir.join("trajectory.csv"), |r| cycles.push(r.cycle))?;
//! assert_eq!(cycles, [0]);
//! # std::fs::remove_dir_all(dir)?;
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use omnifuzz_common::record::{
    CycleRow, MEASUREMENTS_HEADER, RowSink, TIMING_HEADER, TRAJECTORY_HEADER, TickRecord,
};

/// Checks, before any work, that `path` can take a file the command writes whole (`what`
/// names the option in the error): nothing there yet, or a regular file — never a device,
/// a directory, or a symbolic link (writing aside and renaming into place would replace
/// `/dev/full` or `/dev/stdout` with a regular file, or the link with the file) — in an
/// existing directory where a file can be made.
pub fn check_file_target(path: &Path, what: &str) -> anyhow::Result<()> {
    let shown = path.display();
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => {
            bail!("{what} {shown} is a symbolic link: give the path of the file itself")
        }
        Ok(m) if m.is_dir() => bail!("{what} {shown} is a directory: give a file's path"),
        Ok(m) if !m.is_file() => {
            bail!("{what} {shown} is not a regular file (a device, a pipe or a socket): give a file's path")
        }
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e).with_context(|| format!("{what} {shown}: cannot look at it")),
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    anyhow::ensure!(dir.is_dir(), "{what} {shown}: its directory {} does not exist", dir.display());
    // The file is written beside its target and renamed: what needs to work is making a
    // file in that directory.
    let probe = aside(path, "probe");
    create_aside(&probe).with_context(|| format!("{what} {shown}: cannot write in {}", dir.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Creates the file `aside` names, new: never through a link or over a file someone put
/// there (a name in a shared directory is guessable). One left by an earlier process of
/// this pid is unlinked first — the name itself, not what a link points to.
pub fn create_aside(aside: &Path) -> std::io::Result<std::fs::File> {
    let new = || std::fs::OpenOptions::new().write(true).create_new(true).open(aside);
    match new() {
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            std::fs::remove_file(aside)?;
            new()
        }
        r => r,
    }
}

/// Where a file `path` is written before it is renamed into place: beside it, hidden,
/// named by this process.
pub fn aside(path: &Path, why: &str) -> PathBuf {
    path.with_file_name(format!(
        ".{}.{why}-{}",
        path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        std::process::id()
    ))
}

/// Writes `bytes` to `path` whole or not at all: aside, then renamed into place.
pub fn write_whole(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let partial = aside(path, "partial");
    let written = create_aside(&partial)
        .and_then(|mut f| std::io::Write::write_all(&mut f, bytes))
        .and_then(|()| std::fs::rename(&partial, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    written.with_context(|| format!("cannot write {}", path.display()))
}

/// Removes `path`, a file an earlier command (`whose`: "run", "sweep", "battery") wrote
/// that this one is about to write again, so it never reads as this one's if this one is
/// stopped before it writes its own. Nothing there is no error.
pub fn remove_earlier(path: &Path, whose: &str) -> anyhow::Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("cannot remove {} (an earlier {whose}'s)", path.display()))
        }
        _ => Ok(()),
    }
}

/// Removes from a run directory `dir` what an earlier `run` or `sim` there wrote that this
/// one may not write again (its plots, `run.mcap`, its processes' reports and logs), so a
/// reused `--out` never shows an earlier run's file beside this run's summary — and
/// symbolic links of those names, which the run would write through. Only files of
/// omnifuzz's own names, in `dir` itself; `keep` is spared. Returns how many went.
pub fn clear_products(dir: &Path, keep: &[&str]) -> anyhow::Result<usize> {
    const NAMES: [&str; 14] = [
        "summary.json",
        "report.html",
        "run.mcap",
        "trajectory.csv",
        "measurements.csv",
        "timing.csv",
        "timing.json",
        "estimator.json",
        "controller.json",
        "latency.hlog",
        "scenario.toml",
        "end-of-run",
        "sim-trajectory.csv",
        "interrupted",
    ];
    const SUFFIXES: [&str; 2] = [".png", ".hgrm"];
    // The processes' own files: `<process>.log`, and the link's ends' reports.
    const LOGS: [&str; 6] = ["plant", "estimator", "controller", "bridge-", "intruder-", "zenoh-"];
    let ours = |name: &str| {
        NAMES.contains(&name)
            || SUFFIXES.iter().any(|x| name.ends_with(x))
            || (LOGS.iter().any(|p| name.starts_with(p)) && name.ends_with(".log"))
            || (LOGS[3..5].iter().any(|p| name.starts_with(p)) && name.ends_with(".json"))
    };
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(0) };
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        // A link of one of these names goes too (the link, not what it points to): the
        // run would otherwise write through it, outside --out or into a device.
        if !ours(name) || keep.contains(&name) || !e.file_type().is_ok_and(|t| t.is_file() || t.is_symlink())
        {
            continue;
        }
        remove_earlier(&e.path(), "run")?;
        removed += 1;
    }
    Ok(removed)
}

fn create(path: &Path) -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
    Ok(std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?,
    ))
}

/// `trajectory.csv` and `measurements.csv` written as rows come (a `RowSink`). A write
/// that fails is kept and reported by [`LogFiles::finish`], naming the file (and the sink
/// says it `failed`, so the run stops).
pub struct LogFiles {
    traj: (PathBuf, std::io::BufWriter<std::fs::File>),
    meas: (PathBuf, std::io::BufWriter<std::fs::File>),
    line: String,
    error: Option<anyhow::Error>,
}

impl LogFiles {
    /// Creates both files in `dir`, with their headers.
    pub fn create(dir: &Path) -> anyhow::Result<LogFiles> {
        let open =
            |name: &str, header: &str| -> anyhow::Result<(PathBuf, std::io::BufWriter<std::fs::File>)> {
                let p = dir.join(name);
                let mut w = create(&p)?;
                writeln!(w, "{header}").with_context(|| format!("cannot write {}", p.display()))?;
                Ok((p, w))
            };
        Ok(LogFiles {
            traj: open("trajectory.csv", TRAJECTORY_HEADER)?,
            meas: open("measurements.csv", MEASUREMENTS_HEADER)?,
            line: String::with_capacity(512),
            error: None,
        })
    }

    /// Flushes both files; the first write error, if any.
    pub fn finish(mut self) -> anyhow::Result<()> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        for (p, w) in [&mut self.traj, &mut self.meas] {
            w.flush().with_context(|| format!("cannot write {}", p.display()))?;
        }
        Ok(())
    }
}

impl RowSink for LogFiles {
    fn failed(&self) -> bool {
        self.error.is_some()
    }

    fn push_row(&mut self, row: CycleRow) {
        if self.error.is_some() {
            return;
        }
        let write = |(p, w): &mut (PathBuf, std::io::BufWriter<std::fs::File>), line: &str| {
            w.write_all(line.as_bytes()).with_context(|| format!("cannot write {}", p.display()))
        };
        self.line.clear();
        row.write_csv(&mut self.line);
        self.line.push('\n');
        if let Err(e) = write(&mut self.traj, &self.line) {
            self.error = Some(e);
            return;
        }
        self.line.clear();
        row.write_measurement_csv(&mut self.line);
        self.line.push('\n');
        if let Err(e) = write(&mut self.meas, &self.line) {
            self.error = Some(e);
        }
    }
}

/// Writes `trajectory.csv` from rows in memory.
pub fn write_trajectory(rows: &[CycleRow], path: &Path) -> anyhow::Result<()> {
    let mut w = create(path)?;
    writeln!(w, "{TRAJECTORY_HEADER}")?;
    let mut line = String::with_capacity(512);
    for r in rows {
        line.clear();
        r.write_csv(&mut line);
        writeln!(w, "{line}").with_context(|| format!("cannot write {}", path.display()))?;
    }
    w.flush().with_context(|| format!("cannot write {}", path.display()))
}

/// Writes `measurements.csv` from rows in memory.
pub fn write_measurements(rows: &[CycleRow], path: &Path) -> anyhow::Result<()> {
    let mut w = create(path)?;
    writeln!(w, "{MEASUREMENTS_HEADER}")?;
    let mut line = String::with_capacity(128);
    for r in rows {
        line.clear();
        r.write_measurement_csv(&mut line);
        writeln!(w, "{line}").with_context(|| format!("cannot write {}", path.display()))?;
    }
    w.flush().with_context(|| format!("cannot write {}", path.display()))
}

/// How a file's columns map onto those this version writes (`header`): by name, so a file
/// with more columns (a later version's, or one a user added) or in another order still
/// reads; a column added since ([`ADDED_COLUMNS`]) takes its default, and only another
/// missing column is an error.
struct ColumnMap {
    /// For each of `header`'s columns, where its value comes from; None when the file's
    /// header is `header` itself.
    picks: Option<Vec<Pick>>,
    width: usize,
}

/// Where one column's value comes from.
#[derive(Debug, Clone, Copy)]
enum Pick {
    /// The file's column of this index.
    Column(usize),
    /// A column the file predates: this value.
    Default(&'static str),
}

/// Columns an older file may lack, with their defaults (the row parser's own list).
const ADDED_COLUMNS: &[(&str, &str)] = omnifuzz_common::record::TRAJECTORY_ADDED_COLUMNS;

impl ColumnMap {
    fn new(path: &Path, found: &str, header: &str) -> anyhow::Result<ColumnMap> {
        let found: Vec<&str> = found.split(',').map(str::trim).collect();
        if found.join(",") == header {
            return Ok(ColumnMap { picks: None, width: found.len() });
        }
        let (mut picks, mut missing) = (Vec::new(), Vec::new());
        for want in header.split(',') {
            match found.iter().position(|f| *f == want) {
                Some(i) => picks.push(Pick::Column(i)),
                None => match ADDED_COLUMNS.iter().find(|(name, _)| *name == want) {
                    Some(&(_, default)) => picks.push(Pick::Default(default)),
                    None => missing.push(want),
                },
            }
        }
        if !missing.is_empty() {
            bail!("{}:1: no column {} (this version reads {header})", path.display(), missing.join(", "));
        }
        Ok(ColumnMap { picks: Some(picks), width: found.len() })
    }

    /// The line with this version's columns, in its order.
    fn apply<'a>(&self, line: &'a str) -> Result<std::borrow::Cow<'a, str>, String> {
        let Some(picks) = &self.picks else { return Ok(line.into()) };
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != self.width {
            return Err(format!("expected {} columns as in the header, got {}", self.width, fields.len()));
        }
        let value = |p: &Pick| match *p {
            Pick::Column(i) => fields[i],
            Pick::Default(v) => v,
        };
        Ok(picks.iter().map(value).collect::<Vec<_>>().join(",").into())
    }
}

/// Calls `f` with every whole line of a CSV file after its header and the line's 1-based
/// number, the line's columns those of `header` by name ([`ColumnMap`]); a torn last line
/// is left out and reported.
fn for_each_line(
    path: &Path,
    header: &str,
    mut f: impl FnMut(&str, usize) -> Result<(), String>,
) -> anyhow::Result<bool> {
    let file = std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut r = std::io::BufReader::new(file);
    let mut line = String::new();
    let mut n = 0;
    let mut columns: Option<ColumnMap> = None;
    loop {
        line.clear();
        if r.read_line(&mut line).with_context(|| format!("cannot read {}", path.display()))? == 0 {
            return Ok(false);
        }
        n += 1;
        if !line.ends_with('\n') {
            return Ok(true);
        }
        let l = line.trim_end_matches(['\n', '\r']);
        if n == 1 {
            columns = Some(ColumnMap::new(path, l, header)?);
            continue;
        }
        if l.is_empty() {
            continue;
        }
        let map = columns.as_ref().expect("set at line 1");
        map.apply(l).and_then(|l| f(&l, n)).map_err(|e| anyhow::anyhow!("{}:{n}: {e}", path.display()))?;
    }
}

/// Calls `f` with every row of a `trajectory.csv`, in order; a torn last record is
/// dropped with a warning, any other malformed line is an error naming it.
pub fn for_each_row(path: &Path, mut f: impl FnMut(CycleRow)) -> anyhow::Result<()> {
    let torn = for_each_line(path, TRAJECTORY_HEADER, |l, _| CycleRow::parse_csv(l).map(&mut f))?;
    if torn {
        tracing::warn!("{}: dropped a torn final record", path.display());
    }
    Ok(())
}

/// Calls `f` with every record of a `timing.csv`, in order (a torn last one dropped).
pub fn for_each_tick(path: &Path, mut f: impl FnMut(TickRecord)) -> anyhow::Result<()> {
    for_each_line(path, TIMING_HEADER, |l, _| TickRecord::parse_csv(l).map(&mut f)).map(|_| ())
}

/// Reads `trajectory.csv` back whole, and whether a torn last record was dropped.
pub fn read_trajectory_tolerant(path: &Path) -> anyhow::Result<(Vec<CycleRow>, bool)> {
    let mut rows = Vec::new();
    let torn = for_each_line(path, TRAJECTORY_HEADER, |l, _| CycleRow::parse_csv(l).map(|r| rows.push(r)))?;
    Ok((rows, torn))
}

/// Reads `trajectory.csv` back whole (see [`read_trajectory_tolerant`]; a torn last
/// record is dropped with a warning).
pub fn read_trajectory(path: &Path) -> anyhow::Result<Vec<CycleRow>> {
    let (rows, torn) = read_trajectory_tolerant(path)?;
    if torn {
        tracing::warn!("{}: dropped a torn final record", path.display());
    }
    Ok(rows)
}

/// Writes `summary.json`.
pub fn write_summary<T: serde::Serialize>(summary: &T, path: &Path) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(summary)?;
    std::fs::write(path, text + "\n").with_context(|| format!("cannot write {}", path.display()))
}

/// Writes `text` to stdout. A reader that went away (`| head`) ends the output quietly;
/// any other failure (a full disk behind `>`) is an error that says so — never a panic.
pub fn print(text: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(e).context("cannot write to standard output"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reused_run_directory_loses_only_the_earlier_run_s_own_files() {
        let d = std::env::temp_dir().join(format!("omnifuzz-products-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("sub")).unwrap();
        for f in [
            "path-xy.png",
            "run.mcap",
            "summary.json",
            "plant.log",
            "bridge-near.json",
            "latency-loop.hgrm",
            "scenario.toml",
            "notes.txt",
            "mine.json",
            "sub/x.png",
        ] {
            std::fs::write(d.join(f), "x").unwrap();
        }
        // A link named as a product, to a file of the user's: the link goes, the file stays.
        std::os::unix::fs::symlink(d.join("notes.txt"), d.join("trajectory.csv")).unwrap();
        assert_eq!(clear_products(&d, &["scenario.toml"]).unwrap(), 7);
        let mut left: Vec<String> =
            std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        left.sort();
        assert_eq!(left, ["mine.json", "notes.txt", "scenario.toml", "sub"]);
        assert_eq!(std::fs::read_to_string(d.join("notes.txt")).unwrap(), "x");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn an_output_file_is_a_regular_file_or_nothing_yet_never_a_device_a_directory_or_a_link() {
        let d = std::env::temp_dir().join(format!("omnifuzz-target-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("old.mcap"), "x").unwrap();
        std::os::unix::fs::symlink("/dev/full", d.join("full")).unwrap();
        std::os::unix::fs::symlink(d.join("old.mcap"), d.join("link.mcap")).unwrap();
        assert!(check_file_target(&d.join("new.mcap"), "--out").is_ok());
        assert!(check_file_target(&d.join("old.mcap"), "--out").is_ok());
        for (p, says) in [
            (PathBuf::from("/dev/full"), "not a regular file"),
            (PathBuf::from("/dev/stdout"), "symbolic link"),
            (d.join("full"), "symbolic link"),
            (d.join("link.mcap"), "symbolic link"),
            (d.clone(), "directory"),
            (d.join("nowhere/x.mcap"), "does not exist"),
        ] {
            let e = check_file_target(&p, "--out").unwrap_err().to_string();
            assert!(e.contains(says), "{}: {e}", p.display());
        }
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 3, "the probe left nothing");
        write_whole(&d.join("new.mcap"), b"whole").unwrap();
        assert_eq!(std::fs::read(d.join("new.mcap")).unwrap(), b"whole");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_log_is_read_by_column_name_not_position() {
        let dir = std::env::temp_dir().join(format!("omnifuzz-columns-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let rows: Vec<CycleRow> = (0..3)
            .map(|k| CycleRow {
                cycle: k,
                t: k as f64 * 1e-3,
                clearance: 1.5 - k as f64,
                ..Default::default()
            })
            .collect();
        let plain = dir.join("plain.csv");
        write_trajectory(&rows, &plain).unwrap();
        // The same file with a column a user added in front and `t` moved to the end.
        let text = std::fs::read_to_string(&plain).unwrap();
        let moved: String = text
            .lines()
            .enumerate()
            .map(|(i, l)| {
                let mut f: Vec<&str> = l.split(',').collect();
                let t = f.remove(1);
                f.push(t);
                format!("{},{}\n", if i == 0 { "note" } else { "x" }, f.join(","))
            })
            .collect();
        let edited = dir.join("edited.csv");
        std::fs::write(&edited, moved).unwrap();
        assert_eq!(read_trajectory(&edited).unwrap(), read_trajectory(&plain).unwrap());
        // A log from before routes (no `leg`) reads as one leg, leg 0.
        let cut: String = text.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string() + "\n").collect();
        std::fs::write(&edited, &cut).unwrap();
        assert_eq!(read_trajectory(&edited).unwrap(), read_trajectory(&plain).unwrap());
        // Any other column that is gone is named.
        let cut: String = cut.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string() + "\n").collect();
        std::fs::write(&edited, cut).unwrap();
        let err = format!("{:#}", read_trajectory(&edited).unwrap_err());
        assert!(err.contains(":1: no column skipped"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
