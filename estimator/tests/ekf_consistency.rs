//! The filter against truth that follows its own model: consistent (NEES), numerically
//! healthy (P symmetric positive definite over 10⁵ steps), and honest about its gate.

use nalgebra::Vector4;
use omnifuzz_common::camera::CameraConfig;
use omnifuzz_common::scenario::{EstimatorConfig, Motion};
use omnifuzz_estimator::{Ekf, TrackStatus};
use omnifuzz_plant::Obstacle;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const DT: f64 = 0.01;

fn setup(seed: u64, psd: f64) -> (Ekf, Obstacle, omnifuzz_common::camera::PinholeCamera, ChaCha8Rng) {
    let cam = CameraConfig::default().model().unwrap();
    let cfg = EstimatorConfig { accel_psd: psd, ..Default::default() };
    let motion =
        Motion::RandomAcceleration { start: [6.0, 7.0], velocity: [0.2, -0.1], accel_psd: psd, bounds: None };
    let obstacle = Obstacle::new(&motion, DT, ChaCha8Rng::seed_from_u64(seed));
    (Ekf::new(cam, cfg, DT), obstacle, cam, ChaCha8Rng::seed_from_u64(seed + 1000))
}

fn measure(
    cam: &omnifuzz_common::camera::PinholeCamera,
    o: &omnifuzz_plant::ObstacleState,
    r: &mut ChaCha8Rng,
) -> Option<(f64, f64)> {
    let (u, v) = cam.project(o.x, o.y)?;
    let s = cam.config.pixel_noise_px;
    let nu: f64 = StandardNormal.sample(r);
    let nv: f64 = StandardNormal.sample(r);
    Some((u + s * nu, v + s * nv))
}

#[test]
fn average_nees_lies_within_the_95_percent_chi_square_bounds() {
    // NEES samples of one run are strongly correlated in time (the filter remembers for
    // seconds), so a time average over 1000 consecutive steps does not follow χ²(4000).
    // Independent samples do: 1000 seeded runs of the truth-follows-model case, the NEES
    // of each taken after 500 steps (5 s, long after the initial prior is forgotten). Their
    // sum is χ²(4000) for a consistent filter; its 95% interval is [3826, 4177].
    let runs = 1000;
    let mut sum = 0.0;
    let mut gated = 0;
    for run in 0..runs {
        let (mut ekf, mut obstacle, cam, mut r) = setup(10_000 + run, 0.05);
        let mut e = ekf.step(measure(&cam, &obstacle.state(), &mut r));
        for _ in 0..500 {
            obstacle.advance();
            e = ekf.step(measure(&cam, &obstacle.state(), &mut r));
        }
        assert_ne!(e.status, TrackStatus::Lost);
        gated += ekf.gated_total();
        let o = obstacle.state();
        let err = e.state - Vector4::new(o.x, o.vx, o.y, o.vy);
        sum += (err.transpose() * e.covariance.try_inverse().unwrap() * err)[(0, 0)];
    }
    let mean = sum / runs as f64;
    assert!((3.826..=4.177).contains(&mean), "average NEES {mean}");
    // A 99.9% gate refuses about one honest frame in a thousand (here ~500 of 500 000).
    assert!(gated < 1000, "gate refused {gated} frames");
}

#[test]
fn covariance_stays_symmetric_positive_definite_for_100k_steps() {
    let (mut ekf, mut obstacle, cam, mut r) = setup(12, 0.02);
    let mut drop = ChaCha8Rng::seed_from_u64(99);
    for k in 0..100_000u64 {
        // Every tenth frame missing and long blackouts now and then: the filter must coast.
        let gap = (k / 5000) % 4 == 3 && k % 5000 < 500;
        let u: f64 = rand::RngExt::random(&mut drop);
        let z = if gap || u < 0.1 { None } else { measure(&cam, &obstacle.state(), &mut r) };
        let e = ekf.step(z);
        let p = e.covariance;
        assert!((p - p.transpose()).amax() == 0.0, "asymmetric at {k}");
        assert!(p.cholesky().is_some(), "not positive definite at {k}: {p}");
        obstacle.advance();
        // Keep the random walk in view of the camera.
        if (obstacle.state().x - 6.0).abs() > 5.0 || (obstacle.state().y - 7.0).abs() > 6.0 {
            let (e, o, _, _) = setup(12 + k, 0.02);
            let _ = e;
            obstacle = o;
        }
    }
}

#[test]
fn an_outlier_is_gated_and_coasting_turns_into_lost_then_reinitializes() {
    let (mut ekf, obstacle, cam, mut r) = setup(13, 0.05);
    for _ in 0..100 {
        ekf.step(measure(&cam, &obstacle.state(), &mut r));
    }
    let (u, v) = cam.project(obstacle.state().x, obstacle.state().y).unwrap();
    let e = ekf.step(Some((u + 80.0, v - 60.0)));
    assert!(e.gated && !e.fused && e.nis > 13.8);
    assert_eq!(e.status, TrackStatus::Coasting);
    assert_eq!(ekf.gated_total(), 1);
    // lost_after_s = 1 s = 100 frames at 100 Hz.
    let mut last = e;
    for _ in 0..101 {
        last = ekf.step(None);
    }
    assert_eq!(last.status, TrackStatus::Lost);
    let e = ekf.step(Some((u, v)));
    assert_eq!(e.status, TrackStatus::Tracking);
    assert!(e.fused);
}
