//! One step of each per-cycle computation: the plant (RK4 + obstacle + camera frame), the
//! EKF (predict + update), and the whole controller (both FIS + feedback linearization);
//! and the loop they make, simulated in one process as a sweep runs it (`sim_cycles`: its
//! throughput is simulated cycles per second, one thread, summary only — no CSV, no plot).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use omnifuzz_common::scenario::Scenario;
use omnifuzz_controller::Controller;
use omnifuzz_estimator::Ekf;
use omnifuzz_plant::Plant;

fn case_a() -> Scenario {
    omnifuzz_launcher::catalog::load_scenario("case-a", None).unwrap()
}

fn bench_models(c: &mut Criterion) {
    let s = case_a();
    let mut plant = Plant::new(&s).unwrap();
    let u = nalgebra::Vector3::new(0.2, -0.1, 0.05);
    c.bench_function("plant_step", |b| {
        b.iter(|| {
            let o = plant.sense();
            plant.advance(black_box(&u));
            black_box(o.measurement.u)
        })
    });

    let mut plant = Plant::new(&s).unwrap();
    let frames: Vec<(f64, f64)> = (0..4096)
        .map(|_| {
            let m = plant.sense().measurement;
            plant.advance(&u);
            (m.u, m.v)
        })
        .collect();
    let mut ekf = Ekf::new(*plant.camera(), s.estimator, s.period_s());
    let mut i = 0;
    c.bench_function("ekf_step", |b| {
        b.iter(|| {
            i = (i + 1) & 4095;
            black_box(ekf.step(black_box(Some(frames[i]))).state)
        })
    });

    let ctl = Controller::from_scenario(&s).unwrap();
    let mut plant = Plant::new(&s).unwrap();
    let states: Vec<_> = (0..4096)
        .map(|k| {
            let o = plant.sense();
            plant.advance(&nalgebra::Vector3::new(0.3, -0.2, (k as f64 * 0.01).sin() * 0.1));
            (o.robot, o.obstacle)
        })
        .collect();
    let mut j = 0;
    c.bench_function("controller_step", |b| {
        b.iter(|| {
            j = (j + 1) & 4095;
            let (r, ob) = &states[j];
            black_box(ctl.step(black_box(r), Some(*ob)).torques)
        })
    });
    // The fuzzy law without our additions (fis/ablation/7-near-force.toml), beside the
    // default: what the guard's prediction, the detour and the clear route cost a step.
    let mut plain = s.clone();
    (plain.controller.guard, plain.controller.clear_route_m, plain.controller.remember_lost_s) =
        (None, f64::INFINITY, 0.0);
    let ctl = Controller::from_scenario(&plain).unwrap();
    c.bench_function("controller_step_law_alone", |b| {
        b.iter(|| {
            j = (j + 1) & 4095;
            let (r, ob) = &states[j];
            black_box(ctl.step(black_box(r), Some(*ob)).torques)
        })
    });
}

fn bench_sim(c: &mut Criterion) {
    use omnifuzz::sim::{SimOptions, run_into};
    use std::ops::ControlFlow;
    let mut group = c.benchmark_group("sim_cycles");
    for (name, kind) in [
        ("fuzzy", omnifuzz_common::scenario::ControllerKind::Fuzzy),
        ("potential-field", omnifuzz_common::scenario::ControllerKind::PotentialField),
    ] {
        let mut s = case_a();
        s.controller.kind = kind;
        // 5 s of simulated time: the robot is on its way and the obstacle near.
        let o = SimOptions { duration_s: Some(5.0), ..Default::default() };
        let cycles = (5.0 * s.rate_hz).round() as u64;
        group.throughput(criterion::Throughput::Elements(cycles));
        group.sample_size(20);
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut sink = omnifuzz_launcher::summary::SummaryBuilder::new(&s);
                let outcome = run_into(&s, o, &mut sink, |_| ControlFlow::Continue(())).unwrap();
                black_box(sink.finish(outcome).min_clearance_m)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_models, bench_sim);
criterion_main!(benches);
