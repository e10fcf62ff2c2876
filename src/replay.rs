//! `omnifuzz ekf replay`: runs the estimator alone on a measurement CSV, so the filter can
//! be compared with another EKF on exactly the same data.

use std::io::{BufRead, Write};
use std::path::Path;

use anyhow::{Context, bail};
use omnifuzz_common::scenario::Scenario;
use omnifuzz_estimator::{Ekf, TrackEstimate};

use omnifuzz_common::record::MEASUREMENTS_HEADER;

/// The output's header: `t,x,y,vx,vy`, the 16 entries of P row by row (state order x, ẋ,
/// y, ẏ), `nis` (empty if no test), `status` (`docs/logs.md` has the table).
pub fn header() -> String {
    let mut header = String::from("t,x,y,vx,vy");
    for i in 0..4 {
        for j in 0..4 {
            header += &format!(",p{i}{j}");
        }
    }
    header + ",nis,status"
}

/// Reads `meas` (columns `t,u,v,valid`) and writes the estimates to `out` under
/// [`header`]. Returns the number of rows.
pub fn replay(s: &Scenario, meas: &Path, out: &mut dyn Write) -> anyhow::Result<u64> {
    writeln!(out, "{}", header())?;
    let mut failed = None;
    let rows = for_each_estimate(s, meas, |t, e| {
        if failed.is_some() {
            return;
        }
        let mut row = format!("{t},{},{},{},{}", e.state[0], e.state[2], e.state[1], e.state[3]);
        for i in 0..4 {
            for j in 0..4 {
                row += &format!(",{}", e.covariance[(i, j)]);
            }
        }
        let nis = if e.nis.is_finite() { e.nis.to_string() } else { String::new() };
        if let Err(err) = writeln!(out, "{row},{nis},{}", e.status.name()) {
            failed = Some(err);
        }
    })?;
    if let Some(e) = failed {
        return Err(e.into());
    }
    out.flush()?;
    Ok(rows)
}

/// Runs the scenario's EKF over `meas` and calls `each` with each frame's time and
/// estimate. Returns the number of frames.
pub fn for_each_estimate(
    s: &Scenario,
    meas: &Path,
    mut each: impl FnMut(f64, &TrackEstimate),
) -> anyhow::Result<u64> {
    let mut r = Replayer::open(s, meas)?;
    let mut rows = 0;
    while let Some((t, e)) = r.next_estimate()? {
        each(t, &e);
        rows += 1;
    }
    if rows == 0 {
        bail!(
            "{}: no measurements (expected the header '{MEASUREMENTS_HEADER}' and one row per period)",
            meas.display()
        );
    }
    Ok(rows)
}

/// The EKF stepping through a measurement file a frame at a time, for readers that walk
/// another log alongside (the MCAP export pairs each trajectory row with its covariance).
pub struct Replayer {
    lines: std::io::Lines<std::io::BufReader<std::fs::File>>,
    ekf: Ekf,
    path: std::path::PathBuf,
    period: f64,
    prev_t: Option<f64>,
    n: usize,
}

impl Replayer {
    /// Opens `meas` for the scenario's camera, filter and period, header checked.
    pub fn open(s: &Scenario, meas: &Path) -> anyhow::Result<Replayer> {
        let file = std::fs::File::open(meas).with_context(|| format!("cannot open {}", meas.display()))?;
        let camera = s.camera.model().context("scenario camera")?;
        let mut lines = std::io::BufReader::new(file).lines();
        let header =
            lines.next().transpose().with_context(|| format!("{}:1: cannot read", meas.display()))?;
        // An empty file is "no measurements" (the caller says so), not a wrong header.
        if let Some(header) = header
            && header.trim() != MEASUREMENTS_HEADER
        {
            bail!(
                "{}:1: expected the header '{MEASUREMENTS_HEADER}', got '{}'",
                meas.display(),
                header.trim()
            );
        }
        Ok(Replayer {
            lines,
            ekf: Ekf::new(camera, s.estimator, s.period_s()),
            path: meas.to_path_buf(),
            period: s.period_s(),
            prev_t: None,
            n: 1,
        })
    }

    /// The next frame's time and estimate; None at the end of the file.
    pub fn next_estimate(&mut self) -> anyhow::Result<Option<(f64, TrackEstimate)>> {
        let Replayer { lines, ekf, path, period, prev_t, n } = self;
        let meas = path.as_path();
        loop {
            let Some(line) = lines.next() else { return Ok(None) };
            *n += 1;
            let n = *n;
            let line = line.with_context(|| format!("{}:{n}: cannot read", meas.display()))?;
            if line.trim().is_empty() {
                continue;
            }
            let f: Vec<&str> = line.split(',').map(str::trim).collect();
            if f.len() != 4 {
                bail!("{}:{n}: expected 4 columns (t,u,v,valid), got {}", meas.display(), f.len());
            }
            let num = |k: usize, what: &str| -> anyhow::Result<f64> {
                f[k].parse::<f64>()
                    .map_err(|_| anyhow::anyhow!("{}:{n}: {what} '{}' is not a number", meas.display(), f[k]))
            };
            let t = num(0, "t")?;
            if !t.is_finite() || t < 0.0 {
                bail!("{}:{n}: t must be a non-negative time, got {t}", meas.display());
            }
            // One row per period, as sim and the plant write them: the filter steps by the
            // scenario's period, so rows at another spacing would be filtered wrongly.
            let period = *period;
            if let Some(p) = *prev_t
                && ((t - p) - period).abs() > 1e-6 * period
            {
                bail!(
                    "{}:{n}: t steps from {p} to {t} (Δt = {} s), but the scenario's period is {period} s: \
                     one row per period, in order",
                    meas.display(),
                    t - p
                );
            }
            *prev_t = Some(t);
            let valid = match f[3] {
                "1" | "true" => true,
                "0" | "false" => false,
                other => bail!("{}:{n}: valid must be 0 or 1, got '{other}'", meas.display()),
            };
            let z = if valid {
                let (u, v) = (num(1, "u")?, num(2, "v")?);
                if !u.is_finite() || !v.is_finite() {
                    bail!("{}:{n}: a valid frame needs finite u and v", meas.display());
                }
                Some((u, v))
            } else {
                None
            };
            return Ok(Some((t, ekf.step(z))));
        }
    }
}
