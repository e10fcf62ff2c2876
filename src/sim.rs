//! `omnifuzz sim`: plant → estimator → controller in one process, one cycle after another,
//! with the command-timing rule of `omnifuzz_plant` (command k drives step k+1 → k+2).

use std::path::{Path, PathBuf};

use anyhow::Context;
use omnifuzz_common::robot::WheelTorques;
use omnifuzz_common::scenario::Scenario;
use omnifuzz_controller::Controller;
use omnifuzz_estimator::{Ekf, ObstacleEstimate, TrackStatus};
use omnifuzz_plant::{Observation, Plant, zero_torque};

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    Reached,
    Collision,
    Timeout,
}

impl Outcome {
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Reached => "reached",
            Outcome::Collision => "collision",
            Outcome::Timeout => "timeout",
        }
    }
}

/// Everything recorded about one cycle.
#[derive(Debug, Clone, Copy)]
pub struct CycleRecord {
    pub obs: Observation,
    pub estimate: ObstacleEstimate,
    pub control: omnifuzz_controller::ControlOutput,
    /// The torques the plant applied over this cycle's step (the previous command).
    pub applied: WheelTorques,
    pub clearance: f64,
}

/// A finished run.
pub struct SimRun {
    pub scenario: Scenario,
    pub records: Vec<CycleRecord>,
    pub outcome: Outcome,
    pub fis_files: [PathBuf; 2],
    pub gated: u64,
}

/// Checks the end conditions on the frame of a cycle.
pub fn judge(s: &Scenario, obs: &Observation, clearance: f64) -> Option<Outcome> {
    if clearance < 0.0 {
        return Some(Outcome::Collision);
    }
    let r2 = (s.target.position[0] - obs.robot.x).hypot(s.target.position[1] - obs.robot.y);
    (r2 < s.target.tolerance_m && obs.robot.speed() < s.target.speed_tolerance).then_some(Outcome::Reached)
}

/// Runs a scenario to its end; `progress` is called about once per simulated second.
pub fn run(s: &Scenario, mut progress: impl FnMut(f64)) -> anyhow::Result<SimRun> {
    let mut plant = Plant::new(s).context("camera")?;
    let mut ekf = Ekf::new(*plant.camera(), s.estimator, s.period_s());
    let controller = Controller::new(s)?;
    let mut prev = zero_torque();
    let max = s.max_cycles();
    let mut records = Vec::with_capacity(max.min(10_000_000) as usize + 1);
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
        records.push(CycleRecord { obs, estimate, control, applied: prev, clearance });
        if let Some(o) = judge(s, &obs, clearance) {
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
    Ok(SimRun { scenario: s.clone(), records, outcome, fis_files, gated: ekf.gated_total() })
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

impl SimRun {
    pub fn summary(&self) -> Summary {
        let r = &self.records;
        let last = r.last().expect("a run has at least one cycle");
        let (mut min_c, mut min_t) = (f64::INFINITY, 0.0);
        let mut path = 0.0;
        let (mut se, mut n_est) = (0.0, 0usize);
        let (mut nis, mut n_nis) = (0.0, 0usize);
        for (i, c) in r.iter().enumerate() {
            if c.clearance < min_c {
                min_c = c.clearance;
                min_t = c.obs.t;
            }
            if i > 0 {
                let p = &r[i - 1].obs.robot;
                path += (c.obs.robot.x - p.x).hypot(c.obs.robot.y - p.y);
            }
            if c.estimate.status != TrackStatus::Uninitialized {
                se += (c.estimate.state[0] - c.obs.obstacle.x).powi(2)
                    + (c.estimate.state[2] - c.obs.obstacle.y).powi(2);
                n_est += 1;
            }
            if c.estimate.fused && c.estimate.nis.is_finite() {
                nis += c.estimate.nis;
                n_nis += 1;
            }
        }
        Summary {
            scenario: self.scenario.name.clone(),
            outcome: self.outcome,
            time_to_goal_s: (self.outcome == Outcome::Reached).then_some(last.obs.t),
            duration_s: last.obs.t,
            min_clearance_m: min_c,
            min_clearance_t_s: min_t,
            path_length_m: path,
            ekf_rmse_m: if n_est > 0 { (se / n_est as f64).sqrt() } else { f64::NAN },
            ekf_nis_mean: if n_nis > 0 { nis / n_nis as f64 } else { f64::NAN },
            ekf_gated: self.gated,
            cycles: r.len() as u64,
            saturated_cycles: r.iter().filter(|c| c.control.saturated).count() as u64,
            seed: self.scenario.seed,
            rate_hz: self.scenario.rate_hz,
            force_fis: self.fis_files[0].display().to_string(),
            angle_fis: self.fis_files[1].display().to_string(),
        }
    }
}
