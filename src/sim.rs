//! `omnifuzz sim`: plant → estimator → controller in one process, one cycle after another,
//! with the command-timing rule of `omnifuzz_plant` (command k drives step k+1 → k+2).

use std::path::{Path, PathBuf};

use anyhow::Context;
use omnifuzz_common::robot::WheelTorques;
use omnifuzz_common::scenario::Scenario;
use omnifuzz_controller::ControlOutput;
use omnifuzz_controller::Controller;
use omnifuzz_estimator::{Ekf, ObstacleEstimate};
use omnifuzz_plant::{Observation, Plant, zero_torque};

pub use omnifuzz_common::record::{CycleRow, Outcome, judge};

/// A finished run.
pub struct SimRun {
    pub scenario: Scenario,
    pub rows: Vec<CycleRow>,
    pub outcome: Outcome,
    pub fis_files: [PathBuf; 2],
    pub gated: u64,
}

/// The logged row of one cycle, from what the plant showed, the estimator and the
/// controller answered, and the torques the plant applied over the step.
pub fn cycle_row(
    obs: &Observation,
    estimate: &ObstacleEstimate,
    control: &ControlOutput,
    applied: &WheelTorques,
    clearance: f64,
) -> CycleRow {
    let e = &estimate.state;
    let i = &control.inputs;
    CycleRow {
        cycle: obs.cycle,
        t: obs.t,
        robot: obs.robot,
        obstacle: [obs.obstacle.x, obs.obstacle.y],
        estimate: [e[0], e[2], e[1], e[3]],
        trace_p: estimate.covariance.trace(),
        est_status: estimate.status as u32,
        nis: estimate.nis,
        fused: estimate.fused,
        fuzzy: [i.r2, i.theta1, i.theta2, i.r12],
        force: control.force,
        alpha: control.alpha,
        applied: [applied[0], applied[1], applied[2]],
        clearance,
        saturated: control.saturated,
        missed: false,
        plant_mode: omnifuzz_common::record::PLANT_NORMAL,
        controller_mode: omnifuzz_common::record::CONTROLLER_NORMAL,
        pixel: [obs.measurement.u, obs.measurement.v],
        pixel_valid: obs.measurement.valid,
    }
}

/// Runs a scenario to its end; `progress` is called about once per simulated second.
pub fn run(s: &Scenario, mut progress: impl FnMut(f64)) -> anyhow::Result<SimRun> {
    let mut plant = Plant::new(s).context("camera")?;
    let mut ekf = Ekf::new(*plant.camera(), s.estimator, s.period_s());
    let controller = Controller::new(s)?;
    let mut prev = zero_torque();
    let max = s.max_cycles();
    let mut rows = Vec::with_capacity(max.min(10_000_000) as usize + 1);
    let mut outcome = Outcome::Timeout;
    let per_second = s.rate_hz.round().max(1.0) as u64;
    loop {
        let obs = plant.sense();
        let clearance = plant.clearance(s.obstacle.radius_m);
        let m = obs.measurement;
        let estimate = ekf.step(m.valid.then_some((m.u, m.v)));
        let e = &estimate.state;
        let seen = estimate.status.has_estimate().then_some([e[0], e[2], e[1], e[3]]);
        let control = controller.step(&obs.robot, seen);
        rows.push(cycle_row(&obs, &estimate, &control, &prev, clearance));
        if let Some(o) = judge(s, &obs.robot, clearance) {
            outcome = o;
            break;
        }
        if obs.cycle >= max {
            break;
        }
        plant.advance(&prev);
        prev = control.torques;
        if obs.cycle % per_second == 0 {
            progress(obs.t);
        }
    }
    let fis_files = [s.resolve(&s.controller.force_fis), s.resolve(&s.controller.angle_fis)];
    Ok(SimRun { scenario: s.clone(), rows, outcome, fis_files, gated: ekf.gated_total() })
}

/// Finds a scenario by name (`case-a` → `scenarios/case-a.toml`) or path.
pub fn locate(name: &str) -> anyhow::Result<PathBuf> {
    let p = Path::new(name);
    if p.is_file() {
        return Ok(p.to_path_buf());
    }
    if name.contains(std::path::MAIN_SEPARATOR) {
        anyhow::bail!("no scenario file {name}");
    }
    let file = if name.ends_with(".toml") { name.to_string() } else { format!("{name}.toml") };
    for dir in [PathBuf::from("scenarios"), Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios")] {
        let c = dir.join(&file);
        if c.is_file() {
            return Ok(c);
        }
    }
    anyhow::bail!("no scenario '{name}': not a file, and no scenarios/{file} (try case-a, case-b, case-c)")
}

/// Summary figures of a run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    pub scenario: String,
    pub outcome: Outcome,
    pub time_to_goal_s: Option<f64>,
    pub duration_s: f64,
    pub min_clearance_m: f64,
    pub min_clearance_t_s: f64,
    pub path_length_m: f64,
    pub ekf_rmse_m: f64,
    pub ekf_nis_mean: f64,
    pub ekf_gated: u64,
    pub cycles: u64,
    pub saturated_cycles: u64,
    pub seed: u64,
    pub rate_hz: f64,
    pub force_fis: String,
    pub angle_fis: String,
}

/// Summary figures of a run's rows.
pub fn summarize(
    s: &Scenario,
    rows: &[CycleRow],
    outcome: Outcome,
    fis_files: &[PathBuf; 2],
    gated: u64,
) -> Summary {
    let last = rows.last().copied().unwrap_or_default();
    let (mut min_c, mut min_t) = (f64::INFINITY, 0.0);
    let mut path = 0.0;
    let (mut se, mut n_est) = (0.0, 0usize);
    let (mut nis, mut n_nis) = (0.0, 0usize);
    for (i, c) in rows.iter().enumerate() {
        if c.clearance < min_c {
            min_c = c.clearance;
            min_t = c.t;
        }
        if i > 0 {
            let p = &rows[i - 1].robot;
            path += (c.robot.x - p.x).hypot(c.robot.y - p.y);
        }
        if c.est_status != 0 && !c.missed {
            se += (c.estimate[0] - c.obstacle[0]).powi(2) + (c.estimate[1] - c.obstacle[1]).powi(2);
            n_est += 1;
        }
        if c.fused && c.nis.is_finite() {
            nis += c.nis;
            n_nis += 1;
        }
    }
    Summary {
        scenario: s.name.clone(),
        outcome,
        time_to_goal_s: (outcome == Outcome::Reached).then_some(last.t),
        duration_s: last.t,
        min_clearance_m: min_c,
        min_clearance_t_s: min_t,
        path_length_m: path,
        ekf_rmse_m: if n_est > 0 { (se / n_est as f64).sqrt() } else { f64::NAN },
        ekf_nis_mean: if n_nis > 0 { nis / n_nis as f64 } else { f64::NAN },
        ekf_gated: gated,
        cycles: rows.len() as u64,
        saturated_cycles: rows.iter().filter(|c| c.saturated).count() as u64,
        seed: s.seed,
        rate_hz: s.rate_hz,
        force_fis: fis_files[0].display().to_string(),
        angle_fis: fis_files[1].display().to_string(),
    }
}

impl SimRun {
    pub fn summary(&self) -> Summary {
        summarize(&self.scenario, &self.rows, self.outcome, &self.fis_files, self.gated)
    }
}
