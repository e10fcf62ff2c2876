//! The extended Kalman filter of paper Table 1.
//!
//! * Predict: `X⁻ = A X`, `P⁻ = A P Aᵀ + B Q Bᵀ` with `A`, `B` of eq. 10 for the sample
//!   time `t`, and `Q = (q / t) I₂`: white acceleration of spectral density `q`, held
//!   constant over a step (exactly how the truth moves in the random-acceleration case).
//! * Update: `H = ∂h/∂X` analytically at `X⁻`; innovation `y = z − h(X⁻)`,
//!   `S = H P⁻ Hᵀ + R` with `R = σ_px² I₂`; NIS `= yᵀ S⁻¹ y`. A measurement whose NIS
//!   exceeds the gate is not fused (and is counted). Otherwise `K = P⁻ Hᵀ S⁻¹`,
//!   `X = X⁻ + K y`, and the covariance takes the Joseph form
//!   `P = (I − KH) P⁻ (I − KH)ᵀ + K R Kᵀ` (Table 1 prints the short form
//!   `P⁻ − K H P⁻`, which loses symmetry and definiteness to rounding).
//! * Initialization: from the first valid frame, the pixel is back-projected onto the
//!   tracking plane; the position prior is the pixel noise mapped through the inverse
//!   Jacobian (`J⁻¹ R J⁻ᵀ`), the velocity prior `N(0, σ_v² I)`.
//! * Status: `Tracking` after a fused frame; `Coasting` while frames are invalid or gated
//!   out (predict only); `Lost` after coasting longer than `lost_after_s`, upon which the
//!   next valid frame re-initializes the track.
//!
//! * Lost: the estimate is **held**, not predicted (the state and P stay where the track
//!   was lost, `status = Lost`), until a valid frame re-initializes it; a consumer should
//!   treat a lost track as "somewhere, no longer known" rather than as a position. The
//!   controller does: it avoids only a tracking or coasting track
//!   (`TrackStatus::is_current`), and drives as if the arena were empty while the track
//!   is lost.
//!
//! ```
//! use omnifuzz_common::{camera::CameraConfig, scenario::EstimatorConfig};
//! use omnifuzz_estimator::{Ekf, TrackStatus};
//! let cam = CameraConfig::default().model()?;
//! let mut ekf = Ekf::new(cam, EstimatorConfig::default(), 0.001);
//! let (u, v) = cam.project(5.0, 7.0).expect("in front of the camera");
//! let e = ekf.step(Some((u, v)));
//! assert_eq!(e.status, TrackStatus::Tracking);
//! let o = e.obstacle();
//! assert!((o.x - 5.0).abs() < 1e-9 && (o.y - 7.0).abs() < 1e-9);
//! # Ok::<(), omnifuzz_common::camera::CameraError>(())
//! ```

use nalgebra::{Matrix2, Matrix4, Matrix4x2, Vector2, Vector4};
use omnifuzz_common::camera::PinholeCamera;
use omnifuzz_common::obstacle::ObstacleState;
use omnifuzz_common::scenario::EstimatorConfig;

pub use omnifuzz_common::messages::TrackStatus;

/// The filter's state vector, eq. 8's `X = (x, ẋ, y, ẏ)`.
pub type StateVector = Vector4<f64>;
/// Its covariance.
pub type Covariance = Matrix4<f64>;

/// The filter's output for one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackEstimate {
    /// `X` after this frame.
    pub state: StateVector,
    /// `P` after this frame.
    pub covariance: Covariance,
    /// NIS of this frame's innovation; NaN if there was no measurement to test.
    pub nis: f64,
    /// What the filter knows now.
    pub status: TrackStatus,
    /// This frame's measurement was fused.
    pub fused: bool,
    /// This frame's measurement was refused by the gate.
    pub gated: bool,
}

impl TrackEstimate {
    /// The state as the obstacle's position and velocity.
    pub fn obstacle(&self) -> ObstacleState {
        ObstacleState::from_vector(&self.state)
    }
}

/// The extended Kalman filter, with all its state explicit.
#[derive(Debug, Clone)]
pub struct Ekf {
    camera: PinholeCamera,
    config: EstimatorConfig,
    /// The sample time `t` of eq. 10's `A`, which [`Ekf::predict`] applies by its
    /// structure rather than as a matrix.
    dt: f64,
    bqb: Matrix4<f64>,
    /// `R = σ_px² I₂`; [`Ekf::update`] uses its one variance, `pixel_variance`.
    r: Matrix2<f64>,
    pixel_variance: f64,
    x: StateVector,
    p: Covariance,
    status: TrackStatus,
    coasting_steps: u64,
    lost_after_steps: u64,
    gated_total: u64,
    fused_total: u64,
}

impl Ekf {
    /// A filter for frames `dt` seconds apart.
    pub fn new(camera: PinholeCamera, config: EstimatorConfig, dt: f64) -> Ekf {
        let mut b = Matrix4x2::zeros();
        b[(0, 0)] = 0.5 * dt * dt;
        b[(1, 0)] = dt;
        b[(2, 1)] = 0.5 * dt * dt;
        b[(3, 1)] = dt;
        let q = Matrix2::identity() * (config.accel_psd / dt);
        let sigma = camera.config.pixel_noise_px;
        Ekf {
            camera,
            config,
            dt,
            bqb: b * q * b.transpose(),
            r: Matrix2::identity() * (sigma * sigma),
            pixel_variance: sigma * sigma,
            x: StateVector::zeros(),
            p: Covariance::identity(),
            status: TrackStatus::Uninitialized,
            coasting_steps: 0,
            lost_after_steps: (config.lost_after_s / dt).ceil() as u64,
            gated_total: 0,
            fused_total: 0,
        }
    }

    /// Forgets the track (a new epoch or a gap in frames).
    pub fn reset(&mut self) {
        self.status = TrackStatus::Uninitialized;
        self.coasting_steps = 0;
    }

    /// The track's status now.
    pub fn status(&self) -> TrackStatus {
        self.status
    }

    /// Measurements refused by the gate so far.
    pub fn gated_total(&self) -> u64 {
        self.gated_total
    }

    /// Measurements fused so far.
    pub fn fused_total(&self) -> u64 {
        self.fused_total
    }

    fn initialize(&mut self, u: f64, v: f64) -> bool {
        let Some((x, y)) = self.camera.back_project(u, v) else { return false };
        let Some(h) = self.camera.jacobian(x, y) else { return false };
        let j = Matrix2::new(h[(0, 0)], h[(0, 2)], h[(1, 0)], h[(1, 2)]);
        let Some(ji) = j.try_inverse() else { return false };
        let pos = ji * self.r * ji.transpose();
        let sv = self.config.init_velocity_sigma.powi(2);
        self.x = ObstacleState { x, y, vx: 0.0, vy: 0.0 }.to_vector();
        self.p = Covariance::zeros();
        self.p[(0, 0)] = pos[(0, 0)];
        self.p[(0, 2)] = pos[(0, 1)];
        self.p[(2, 0)] = pos[(1, 0)];
        self.p[(2, 2)] = pos[(1, 1)];
        self.p[(1, 1)] = sv;
        self.p[(3, 3)] = sv;
        self.status = TrackStatus::Tracking;
        self.coasting_steps = 0;
        true
    }

    fn output(&self, nis: f64, fused: bool, gated: bool) -> TrackEstimate {
        TrackEstimate { state: self.x, covariance: self.p, nis, status: self.status, fused, gated }
    }

    /// `n` frames that never came (periods the plant skipped): predict through them, as a
    /// coasting step each, so the next frame is fused at the right time. Costs `n`
    /// predictions; a gap long enough to lose the track just loses it.
    pub fn skip(&mut self, n: u64) {
        if matches!(self.status, TrackStatus::Uninitialized | TrackStatus::Lost) || n == 0 {
            return;
        }
        if self.coasting_steps + n > self.lost_after_steps {
            self.coasting_steps += n;
            self.status = TrackStatus::Lost;
            return;
        }
        for _ in 0..n {
            self.predict();
        }
        self.coasting_steps += n;
        self.status = TrackStatus::Coasting;
    }

    /// One frame: predict, then fuse `z = (u, v)` if there is one and it passes the gate.
    pub fn step(&mut self, z: Option<(f64, f64)>) -> TrackEstimate {
        let z = z.filter(|(u, v)| u.is_finite() && v.is_finite());
        if matches!(self.status, TrackStatus::Uninitialized | TrackStatus::Lost) {
            if let Some((u, v)) = z
                && self.initialize(u, v)
            {
                self.fused_total += 1;
                return self.output(f64::NAN, true, false);
            }
            return self.output(f64::NAN, false, false);
        }
        self.predict();

        let mut nis = f64::NAN;
        let mut fused = false;
        let mut gated = false;
        if let Some((u, v)) = z
            && let Some(((pu, pv), j)) = self.camera.project_with_jacobian(self.x[0], self.x[2])
        {
            let y = Vector2::new(u - pu, v - pv);
            // H's velocity columns are zero (the camera sees positions only), so with J
            // its position columns, H P Hᵀ = J P[pos, pos] Jᵀ.
            let s = j * self.position_block() * j.transpose() + self.r;
            if let Some(si) = s.try_inverse() {
                nis = (y.transpose() * si * y)[(0, 0)];
                if nis <= self.config.gate_chi2 {
                    self.update(&j, &si, &y);
                    fused = true;
                } else {
                    gated = true;
                    self.gated_total += 1;
                }
            }
        }
        if fused {
            self.fused_total += 1;
            self.status = TrackStatus::Tracking;
            self.coasting_steps = 0;
        } else {
            self.coasting_steps += 1;
            self.status = if self.coasting_steps > self.lost_after_steps {
                TrackStatus::Lost
            } else {
                TrackStatus::Coasting
            };
        }
        self.output(nis, fused, gated)
    }

    /// `X⁻ = A X`, `P⁻ = A P Aᵀ + B Q Bᵀ`.
    ///
    /// `A = I + t·N`, N moving each velocity into its position (eq. 10), so `A M` adds `t`
    /// times rows 1 and 3 to rows 0 and 2, and `M Aᵀ` does the same with columns: 13
    /// multiply-adds where two dense 4×4 products take 128, most of them by 0 or 1. Only
    /// the upper triangle is computed and mirrored, so P stays exactly symmetric without
    /// being averaged with its transpose (which cost as much as the products).
    fn predict(&mut self) {
        let t = self.dt;
        self.x[0] += t * self.x[1];
        self.x[2] += t * self.x[3];
        let p = &self.p;
        // Positions are rows and columns 0 and 2, each followed by its velocity.
        let position = |i: usize| i == 0 || i == 2;
        let ap = |i: usize, j: usize| if position(i) { p[(i, j)] + t * p[(i + 1, j)] } else { p[(i, j)] };
        let apa = |i: usize, j: usize| if position(j) { ap(i, j) + t * ap(i, j + 1) } else { ap(i, j) };
        self.p = symmetric_from_upper(|i, j| apa(i, j) + self.bqb[(i, j)]);
    }

    /// `P[pos, pos]`: the covariance of the position (x, y), rows and columns 0 and 2.
    fn position_block(&self) -> Matrix2<f64> {
        Matrix2::new(self.p[(0, 0)], self.p[(0, 2)], self.p[(2, 0)], self.p[(2, 2)])
    }

    /// Table 1's update in the Joseph form, with `H = [J 0]` in the state's order (its
    /// velocity columns zero) worked into the products rather than multiplied by: `P Hᵀ =
    /// P[:, pos] Jᵀ`, and with `M = K H` (zero but in the position columns, where it is
    /// `K J`), `(I − M) P (I − M)ᵀ = A − A[:, pos] (K J)ᵀ` for `A = P − (K J) P[pos, :]`.
    /// The same matrices as the dense form to rounding (a test holds them to 1e-12), at
    /// about a third of its multiplications: the EKF runs every cycle of every sweep.
    ///
    /// The result is symmetric, so only its upper triangle is computed (and mirrored), and
    /// `R = σ² I` makes `K R Kᵀ = σ² K Kᵀ`.
    fn update(&mut self, j: &Matrix2<f64>, s_inv: &Matrix2<f64>, y: &Vector2<f64>) {
        let p = &self.p;
        let pos_columns = Matrix4x2::from_columns(&[p.column(0).into_owned(), p.column(2).into_owned()]);
        let k: Matrix4x2<f64> = pos_columns * j.transpose() * s_inv;
        let kj: Matrix4x2<f64> = k * j;
        // A = P − (K J) P[pos, :], of which the upper triangle and the position columns
        // are needed.
        let a = |r: usize, c: usize| p[(r, c)] - kj[(r, 0)] * p[(0, c)] - kj[(r, 1)] * p[(2, c)];
        let a_pos: [[f64; 2]; 4] = std::array::from_fn(|r| [a(r, 0), a(r, 2)]);
        let r = self.pixel_variance;
        let next = symmetric_from_upper(|row, col| {
            a(row, col) - a_pos[row][0] * kj[(col, 0)] - a_pos[row][1] * kj[(col, 1)]
                + r * (k[(row, 0)] * k[(col, 0)] + k[(row, 1)] * k[(col, 1)])
        });
        self.x += k * y;
        self.p = next;
    }
}

/// The symmetric matrix whose upper triangle (`i ≤ j`) is `f(i, j)`, mirrored below: a
/// covariance computed this way is exactly symmetric, with no averaging against rounding.
fn symmetric_from_upper(f: impl Fn(usize, usize) -> f64) -> Covariance {
    let mut m = Covariance::zeros();
    for i in 0..4 {
        for j in i..4 {
            let v = f(i, j);
            m[(i, j)] = v;
            m[(j, i)] = v;
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use omnifuzz_common::camera::CameraConfig;

    #[test]
    fn the_structured_predict_is_eq_10_s_dense_one() {
        let cam = CameraConfig::default().model().unwrap();
        let dt = 0.004;
        let mut ekf = Ekf::new(cam, EstimatorConfig::default(), dt);
        // A full, symmetric, positive-definite P and a moving state.
        let l = Matrix4::from_fn(|i, j| if j <= i { 1.0 + (i * 4 + j) as f64 * 0.37 } else { 0.0 });
        ekf.p = l * l.transpose();
        ekf.x = StateVector::new(1.0, -0.4, 2.5, 0.3);
        let a1 = Matrix2::new(1.0, dt, 0.0, 1.0);
        let mut a = Matrix4::zeros();
        a.fixed_view_mut::<2, 2>(0, 0).copy_from(&a1);
        a.fixed_view_mut::<2, 2>(2, 2).copy_from(&a1);
        let (x, p) = (a * ekf.x, a * ekf.p * a.transpose() + ekf.bqb);
        ekf.predict();
        assert!((ekf.x - x).abs().max() < 1e-15, "{} vs {x}", ekf.x);
        assert!((ekf.p - p).abs().max() < 1e-12 * p.abs().max(), "{} vs {p}", ekf.p);
        assert_eq!(ekf.p, ekf.p.transpose());
    }

    /// The structured update against Table 1's dense one, `S = H P Hᵀ + R`, `K = P Hᵀ
    /// S⁻¹`, `P = (I − KH) P (I − KH)ᵀ + K R Kᵀ`, on covariances from nearly diagonal
    /// to strongly correlated and obstacles across the view.
    #[test]
    fn the_structured_update_is_the_dense_joseph_form() {
        let cam = CameraConfig::default().model().unwrap();
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut checked = 0;
        for _ in 0..2000 {
            let mut ekf = Ekf::new(cam, EstimatorConfig::default(), 0.001);
            let scale = [1e-6, 1e-2, 1.0][(next() * 3.0) as usize];
            let l =
                Matrix4::from_fn(
                    |i, j| if j <= i { scale * (next() - 0.5 + (i == j) as u8 as f64) } else { 0.0 },
                );
            ekf.p = l * l.transpose() + Matrix4::identity() * 1e-9;
            let (ox, oy) = (2.0 + 8.0 * next(), 2.0 + 8.0 * next());
            ekf.x = StateVector::new(ox, next() - 0.5, oy, next() - 0.5);
            let (Some(h), Some(_)) = (cam.jacobian(ox, oy), cam.project(ox, oy)) else { continue };
            let y = Vector2::new(3.0 * (next() - 0.5), 3.0 * (next() - 0.5));
            let (p0, x0) = (ekf.p, ekf.x);
            let s = h * p0 * h.transpose() + ekf.r;
            let j = Matrix2::new(h[(0, 0)], h[(0, 2)], h[(1, 0)], h[(1, 2)]);
            let s_structured = j * ekf.position_block() * j.transpose() + ekf.r;
            assert!((s - s_structured).abs().max() <= 1e-12 * s.abs().max(), "{s} vs {s_structured}");
            let si = s.try_inverse().unwrap();
            let k = p0 * h.transpose() * si;
            let ikh = Matrix4::identity() - k * h;
            let p = ikh * p0 * ikh.transpose() + k * ekf.r * k.transpose();
            let (x, p) = (x0 + k * y, 0.5 * (p + p.transpose()));
            ekf.update(&j, &si, &y);
            assert!((ekf.x - x).abs().max() <= 1e-12 * x.abs().max(), "{} vs {x}", ekf.x);
            assert!((ekf.p - p).abs().max() <= 1e-12 * p.abs().max(), "{} vs {p}", ekf.p);
            assert_eq!(ekf.p, ekf.p.transpose());
            checked += 1;
        }
        assert!(checked > 1500, "only {checked} obstacles in view");
    }

    #[test]
    fn skipping_frames_predicts_through_them_as_missing_frames_would() {
        let cam = CameraConfig::default().model().unwrap();
        let mut a = Ekf::new(cam, EstimatorConfig::default(), 0.001);
        let track = |t: f64| cam.project(5.0 + 0.4 * t, 7.0 - 0.2 * t).unwrap();
        for k in 0..200 {
            a.step(Some(track(k as f64 * 0.001)));
        }
        let mut b = a.clone();
        for _ in 0..7 {
            a.step(None);
        }
        b.skip(7);
        let z = Some(track(0.207));
        let (ea, eb) = (a.step(z), b.step(z));
        assert_eq!(ea.status, TrackStatus::Tracking);
        assert!((ea.state - eb.state).abs().max() < 1e-12, "{} vs {}", ea.state, eb.state);
        assert!((ea.covariance - eb.covariance).abs().max() < 1e-15);
        // A gap longer than the track survives coasting loses it.
        b.skip(10_000);
        assert_eq!(b.status(), TrackStatus::Lost);
    }
}
