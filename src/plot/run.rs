//! The paper's figures for one run: the obstacle estimate against the truth (Figs 2–4)
//! and the paths of robot, obstacle and target (Figs 5–13), each as x–y, x–t and y–t.

use std::path::{Path, PathBuf};

use plotters::style::RGBColor;

use super::{Band, Labels, Level, PALETTE, Series, band_chart, line_chart};
use omnifuzz_common::record::{CycleRow, Outcome};
use omnifuzz_common::scenario::Scenario;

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
    let route = &scenario.target;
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
        let what = match *file {
            "estimate-xy" => "obstacle path",
            "estimate-xt" => "obstacle x over time",
            _ => "obstacle y over time",
        };
        let title = format!("{name}: {what}, EKF estimate vs truth");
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
        Series {
            name: if route.waypoints().len() > 1 { "waypoints" } else { "target" },
            points: route.waypoints().iter().map(|w| (w[0], w[1])).collect(),
            color: PALETTE[2],
            dots: true,
        },
        Series {
            name: "closest approach",
            points: vec![(closest.robot.x, closest.robot.y), (closest.obstacle[0], closest.obstacle[1])],
            color: black,
            dots: true,
        },
        // The bodies at the closest approach, to scale: the clearance is the gap between
        // these two circles, and two crossing centre lines are not a collision.
        Series {
            name: "robot footprint there",
            points: circle(closest.robot.x, closest.robot.y, scenario.robot.params.radius_m),
            color: PALETTE[0],
            dots: false,
        },
        Series {
            name: "obstacle disc there",
            points: circle(closest.obstacle[0], closest.obstacle[1], scenario.obstacle.radius_m),
            color: PALETTE[1],
            dots: false,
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
                // The waypoint of each row's leg: a step at every leg reached.
                points: r.iter().map(|c| (c.t, route.waypoint(c.leg)[axis])).collect(),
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
    out.extend(estimator_plots(scenario, rows, &r, dir)?);
    out.extend(control_plots(scenario, rows, dir)?);
    Ok(out)
}

/// A circle as a closed polyline.
fn circle(x: f64, y: f64, radius: f64) -> Vec<(f64, f64)> {
    (0..=64)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 64.0;
            (x + radius * a.cos(), y + radius * a.sin())
        })
        .collect()
}

/// χ²(2) quantiles bounding 95 % of a consistent filter's NIS: `−2 ln(1 − p)` at p =
/// 0.025 and 0.975.
const NIS_95: (f64, f64) = (0.050636, 7.377759);

/// What an estimation engineer looks at: the position error over time inside the filter's
/// own ±2σ (`estimate-error.png`), and the NIS against its χ² bounds (`nis.png`).
///
/// σ comes from replaying `measurements.csv` through the scenario's EKF: `trajectory.csv`
/// carries trace(P) only. The replay is the live filter exactly for `sim` and lockstep; after
/// an estimator restart in a realtime run it is the filter that was never killed.
fn estimator_plots(
    scenario: &Scenario,
    rows: &[CycleRow],
    drawn: &[CycleRow],
    dir: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let name = &scenario.name;
    let meas = dir.join("measurements.csv");
    if meas.is_file() {
        let period = scenario.period_s();
        let mut next = drawn.iter().peekable();
        let mut err = (Vec::new(), Vec::new());
        let mut band = (Vec::new(), Vec::new());
        let (mut inside, mut total) = (0u64, 0u64);
        crate::replay::for_each_estimate(scenario, &meas, |t, e| {
            let cycle = (t / period).round() as u64;
            while next.peek().is_some_and(|r| r.cycle < cycle) {
                next.next();
            }
            let Some(r) = next.peek().filter(|r| r.cycle == cycle) else { return };
            if !e.status.is_current() {
                return;
            }
            let (ex, ey) = (e.state[0] - r.obstacle[0], e.state[2] - r.obstacle[1]);
            let (sx, sy) = (2.0 * e.covariance[(0, 0)].sqrt(), 2.0 * e.covariance[(2, 2)].sqrt());
            err.0.push((t, ex));
            err.1.push((t, ey));
            band.0.push((t, -sx, sx));
            band.1.push((t, -sy, sy));
            inside += (ex.abs() <= sx) as u64 + (ey.abs() <= sy) as u64;
            total += 2;
        })?;
        if total > 0 {
            let p = dir.join("estimate-error.png");
            let title = format!(
                "{name}: EKF position error and its own ±2σ ({:.1} % inside; ~95 % if consistent)",
                100.0 * inside as f64 / total as f64
            );
            let series = [
                Series { name: "x error", points: err.0, color: PALETTE[0], dots: false },
                Series { name: "y error", points: err.1, color: PALETTE[1], dots: false },
            ];
            let bands = [
                Band { name: "x ±2σ", points: band.0, color: PALETTE[0] },
                Band { name: "y ±2σ", points: band.1, color: PALETTE[1] },
            ];
            band_chart(
                &p,
                &Labels { title: &title, x: "t (s)", y: "estimate − truth (m)" },
                &series,
                &bands,
                &[],
            )?;
            out.push(p);
        }
    }
    let nis: Vec<(f64, f64)> =
        rows.iter().filter(|r| r.fused && r.nis.is_finite()).map(|r| (r.t, r.nis)).collect();
    if !nis.is_empty() {
        let within = nis.iter().filter(|p| p.1 >= NIS_95.0 && p.1 <= NIS_95.1).count();
        let mean = nis.iter().map(|p| p.1).sum::<f64>() / nis.len() as f64;
        let p = dir.join("nis.png");
        let title = format!(
            "{name}: NIS of fused frames (mean {mean:.2}, expect ~2; {:.1} % within the 95 % bounds)",
            100.0 * within as f64 / nis.len() as f64
        );
        let grey = RGBColor(90, 90, 90);
        let levels = [
            Level { name: "χ²(2) 2.5 % / 97.5 %", y: NIS_95.0, color: grey },
            Level { name: "χ²(2) 2.5 % / 97.5 %", y: NIS_95.1, color: grey },
            Level { name: "gate", y: scenario.estimator.gate_chi2, color: PALETTE[3] },
        ];
        let series = [Series { name: "NIS", points: nis, color: PALETTE[0], dots: true }];
        band_chart(&p, &Labels { title: &title, x: "t (s)", y: "NIS" }, &series, &[], &levels)?;
        out.push(p);
    }
    Ok(out)
}

/// The control side over time: the torques applied against the actuator limit with the
/// saturated cycles marked (`control.png`), and the plant's and controller's modes
/// (`modes.png`).
fn control_plots(scenario: &Scenario, rows: &[CycleRow], dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let name = &scenario.name;
    let limit = scenario.robot.params.torque_limit;
    let torque = |k: usize| -> Vec<(f64, f64)> { rows.iter().map(|r| (r.t, r.applied[k])).collect() };
    let saturated: Vec<(f64, f64)> =
        rows.iter().filter(|r| r.saturated).map(|r| (r.t, 1.05 * limit)).collect();
    let share = 100.0 * saturated.len() as f64 / rows.len().max(1) as f64;
    let p = dir.join("control.png");
    let title = format!("{name}: wheel torques applied ({share:.1} % of cycles saturated)");
    let mut series = vec![
        Series { name: "u1", points: torque(0), color: PALETTE[0], dots: false },
        Series { name: "u2", points: torque(1), color: PALETTE[1], dots: false },
        Series { name: "u3", points: torque(2), color: PALETTE[2], dots: false },
    ];
    if !saturated.is_empty() {
        series.push(Series { name: "saturated", points: saturated, color: RGBColor(0, 0, 0), dots: true });
    }
    let grey = RGBColor(90, 90, 90);
    let levels = [
        Level { name: "actuator limit", y: limit, color: grey },
        Level { name: "actuator limit", y: -limit, color: grey },
    ];
    band_chart(&p, &Labels { title: &title, x: "t (s)", y: "torque (N·m)" }, &series, &[], &levels)?;
    let q = dir.join("modes.png");
    let degraded = rows.iter().filter(|r| r.plant_mode.is_degraded() || r.controller_mode.code() > 0).count();
    // The rows are the plotted sample (a long run's are thinned): the count is of them.
    let title = if degraded == 0 {
        format!("{name}: modes — every plotted cycle normal")
    } else {
        format!("{name}: modes — {degraded} of the {} plotted cycles degraded", rows.len())
    };
    let dt = scenario.period_s();
    let lane = |name, color, on: &dyn Fn(&CycleRow) -> bool| super::timeline::Lane {
        name,
        color,
        spans: super::timeline::spans(&rows.iter().map(|r| (r.t, on(r))).collect::<Vec<_>>(), dt),
    };
    use omnifuzz_common::record::{ControllerMode, PlantMode};
    let lanes = [
        lane("plant: holding", RGBColor(230, 159, 0), &|r| r.plant_mode == PlantMode::Holding),
        lane("plant: safe stop", RGBColor(213, 94, 0), &|r| r.plant_mode == PlantMode::SafeStop),
        lane("plant: skipped", RGBColor(120, 120, 120), &|r| r.skipped),
        lane("controller: coasting", RGBColor(86, 180, 233), &|r| {
            r.controller_mode == ControllerMode::Coasting
        }),
        lane("controller: stopping", RGBColor(0, 114, 178), &|r| {
            r.controller_mode == ControllerMode::Stopping
        }),
    ];
    let t_end = rows.last().map_or(0.0, |r| r.t + dt);
    super::timeline::timeline_chart(&q, &title, &lanes, t_end)?;
    Ok(vec![p, q])
}
