//! The paper's figures for one run: the obstacle estimate against the truth (Figs 2–4)
//! and the paths of robot, obstacle and target (Figs 5–13), each as x–y, x–t and y–t.

use std::path::{Path, PathBuf};

use plotters::style::RGBColor;

use super::{Labels, PALETTE, Series, line_chart};
use omnifuzz_common::record::{CycleRow, Outcome, RowSink};
use omnifuzz_common::scenario::Scenario;

/// The rows a run's figures are drawn from, kept as the rows stream by: every n-th (n
/// doubling whenever more than [`PlotRows::CAPACITY`] are kept), plus the closest approach,
/// so a day-long run plots in bounded memory and the marked closest approach is the true
/// one.
#[derive(Debug, Clone)]
pub struct PlotRows {
    rows: Vec<CycleRow>,
    stride: u64,
    seen: u64,
    closest: Option<CycleRow>,
}

impl Default for PlotRows {
    fn default() -> Self {
        PlotRows { rows: Vec::new(), stride: 1, seen: 0, closest: None }
    }
}

impl PlotRows {
    /// The most rows kept.
    pub const CAPACITY: usize = 20_000;

    /// The rows kept, in order, the closest approach among them.
    pub fn into_rows(self) -> Vec<CycleRow> {
        let mut rows = self.rows;
        if let Some(c) = self.closest
            && let Err(at) = rows.binary_search_by_key(&c.cycle, |r| r.cycle)
        {
            rows.insert(at, c);
        }
        rows
    }
}

impl RowSink for PlotRows {
    fn push_row(&mut self, row: CycleRow) {
        if row.clearance.is_finite() && self.closest.is_none_or(|c| row.clearance < c.clearance) {
            self.closest = Some(row);
        }
        if self.seen.is_multiple_of(self.stride) {
            self.rows.push(row);
            if self.rows.len() > Self::CAPACITY {
                let mut i = 0;
                self.rows.retain(|_| {
                    i += 1;
                    i % 2 == 1
                });
                self.stride *= 2;
            }
        }
        self.seen += 1;
    }
}

/// A figure: file stem, axis labels, and how to read the truth and the estimate off a cycle.
type Figure = (&'static str, &'static str, &'static str, Box<Accessor>, Box<Accessor>);
type Accessor = dyn Fn(&CycleRow) -> (f64, f64);

/// Keeps every n-th point, so a 60 000-cycle run draws quickly.
fn thin<T: Copy>(v: &[T], max: usize) -> Vec<T> {
    let step = v.len().div_ceil(max).max(1);
    v.iter().step_by(step).copied().collect()
}

/// Writes the PNGs into `dir`; returns their paths.
pub fn plot_run(
    scenario: &Scenario,
    rows: &[CycleRow],
    outcome: Outcome,
    dir: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    let r = thin(rows, 4000);
    let name = &scenario.name;
    let tgt = scenario.target.position;
    let closest = rows
        .iter()
        .filter(|c| c.clearance.is_finite())
        .min_by(|a, b| a.clearance.total_cmp(&b.clearance))
        .expect("non-empty run");
    let est: Vec<_> = r.iter().filter(|c| c.est_status.is_current() && !c.missed).copied().collect();
    let pick = |f: &dyn Fn(&CycleRow) -> (f64, f64), v: &[CycleRow]| -> Vec<(f64, f64)> {
        v.iter().map(f).collect()
    };
    let mut out = Vec::new();
    let black = RGBColor(0, 0, 0);

    // Figs 2–4: estimate vs truth.
    let figs: [Figure; 3] = [
        (
            "estimate-xy",
            "x (m)",
            "y (m)",
            Box::new(|c| (c.obstacle[0], c.obstacle[1])),
            Box::new(|c| (c.estimate.x, c.estimate.y)),
        ),
        (
            "estimate-xt",
            "t (s)",
            "x (m)",
            Box::new(|c| (c.t, c.obstacle[0])),
            Box::new(|c| (c.t, c.estimate.x)),
        ),
        (
            "estimate-yt",
            "t (s)",
            "y (m)",
            Box::new(|c| (c.t, c.obstacle[1])),
            Box::new(|c| (c.t, c.estimate.y)),
        ),
    ];
    for (file, xl, yl, truth, estimate) in &figs {
        let p = dir.join(format!("{file}.png"));
        let title = format!("{name}: obstacle estimate vs truth");
        let s = [
            Series { name: "truth", points: pick(truth.as_ref(), &r), color: PALETTE[0], dots: false },
            Series {
                name: "EKF estimate",
                points: pick(estimate.as_ref(), &est),
                color: PALETTE[1],
                dots: false,
            },
        ];
        line_chart(&p, &Labels { title: &title, x: xl, y: yl }, &s, None, None, *file == "estimate-xy")?;
        out.push(p);
    }

    // Figs 5–13: robot, obstacle, target.
    let (t0, t1) = (r[0].t, r.last().map(|c| c.t).unwrap_or(1.0).max(1e-3));
    let ct = closest.t;
    let xy = dir.join("path-xy.png");
    let title = format!(
        "{name}: {} (closest approach {:.2} m at t = {:.2} s)",
        outcome.name(),
        closest.clearance,
        ct
    );
    let s = [
        Series {
            name: "robot",
            points: pick(&|c| (c.robot.x, c.robot.y), &r),
            color: PALETTE[0],
            dots: false,
        },
        Series {
            name: "obstacle",
            points: pick(&|c| (c.obstacle[0], c.obstacle[1]), &r),
            color: PALETTE[1],
            dots: false,
        },
        Series { name: "target", points: vec![(tgt[0], tgt[1])], color: PALETTE[2], dots: true },
        Series {
            name: "closest approach",
            points: vec![(closest.robot.x, closest.robot.y), (closest.obstacle[0], closest.obstacle[1])],
            color: black,
            dots: true,
        },
    ];
    line_chart(&xy, &Labels { title: &title, x: "x (m)", y: "y (m)" }, &s, None, None, true)?;
    out.push(xy);
    for (axis, file) in [(0usize, "path-xt"), (1, "path-yt")] {
        let p = dir.join(format!("{file}.png"));
        let coord = move |c: &CycleRow, robot: bool| {
            let (rx, ry, ox, oy) = (c.robot.x, c.robot.y, c.obstacle[0], c.obstacle[1]);
            match (axis, robot) {
                (0, true) => rx,
                (0, false) => ox,
                (_, true) => ry,
                (_, false) => oy,
            }
        };
        let label = if axis == 0 { "x (m)" } else { "y (m)" };
        let title = format!("{name}: {label} over time (closest approach at t = {ct:.2} s)");
        let s = [
            Series {
                name: "robot",
                points: r.iter().map(|c| (c.t, coord(c, true))).collect(),
                color: PALETTE[0],
                dots: false,
            },
            Series {
                name: "obstacle",
                points: r.iter().map(|c| (c.t, coord(c, false))).collect(),
                color: PALETTE[1],
                dots: false,
            },
            Series {
                name: "target",
                points: vec![(t0, tgt[axis]), (t1, tgt[axis])],
                color: PALETTE[2],
                dots: false,
            },
            Series {
                name: "closest approach",
                points: vec![(ct, coord(closest, true)), (ct, coord(closest, false))],
                color: black,
                dots: true,
            },
        ];
        line_chart(&p, &Labels { title: &title, x: "t (s)", y: label }, &s, None, None, false)?;
        out.push(p);
    }
    Ok(out)
}
