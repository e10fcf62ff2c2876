//! The pin-hole camera of paper eq. 11, `Z = C(X) + μ`: the measurement model shared by the
//! plant (which renders noisy pixels with it) and the estimator (whose h(X) it is).
//!
//! Frames: the world is right-handed with `z` up; the obstacle's tracked point moves in the
//! plane `z = point_height_m`. The camera sits at `position` and looks at `look_at`; its
//! axes are `z_c` forward, `x_c = z_c × ẑ` (image right), `y_c = z_c × x_c` (image down),
//! so `R = [x_cᵀ; y_cᵀ; z_cᵀ]` maps world offsets into the camera frame. A point `P`
//! projects to `u = fx·X_c/Z_c + cx`, `v = fy·Y_c/Z_c + cy` with `(X_c, Y_c, Z_c) =
//! R (P − position)`. Because the camera looks down at a slant, `Z_c` varies with the
//! obstacle's position and h(X) is a genuine perspective (non-linear) map.
//!
//! ```
//! use omnifuzz_common::camera::CameraConfig;
//! let cam = CameraConfig::default().model().unwrap();
//! let (u, v) = cam.project(6.0, 6.0).unwrap(); // the look-at point is the image centre
//! assert!((u - 320.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9);
//! let (x, y) = cam.back_project(u + 10.0, v - 5.0).unwrap();
//! let (u2, v2) = cam.project(x, y).unwrap();
//! assert!((u2 - u - 10.0).abs() < 1e-9 && (v2 - v + 5.0).abs() < 1e-9);
//! ```

use nalgebra::{Matrix2, Matrix2x4, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Camera intrinsics, pose and noise, as a scenario states them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Camera centre in the world, m.
    pub position: [f64; 3],
    /// The world point on the optical axis, m.
    pub look_at: [f64; 3],
    /// Focal length along the image's columns, px.
    pub fx: f64,
    /// Focal length along its rows, px.
    pub fy: f64,
    /// Principal point, column, px.
    pub cx: f64,
    /// Principal point, row, px.
    pub cy: f64,
    /// Image width, px; a projection outside the image is not seen.
    pub width: f64,
    /// Image height, px.
    pub height: f64,
    /// Height of the tracked point (the obstacle's centre) above the floor, m.
    pub point_height_m: f64,
    /// Standard deviation of the Gaussian pixel noise μ, px.
    pub pixel_noise_px: f64,
    /// Fraction of frames dropped at random (marked invalid), in [0, 1).
    pub drop_rate: f64,
    /// Stretches of dropped frames besides `drop_rate`'s single ones: the camera blind
    /// for a while (someone walking past, glare, a driver that stalls). None: no bursts.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bursts: Option<Bursts>,
}

/// The camera's blind stretches: one begins at a frame with probability `period / every_s`
/// (so on average every `every_s` of seeing), and lasts a time drawn uniformly from
/// `length_s`, every frame of it dropped.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bursts {
    /// Mean time between the starts of two bursts, s.
    pub every_s: f64,
    /// Shortest and longest burst, s.
    pub length_s: [f64; 2],
}

impl Default for CameraConfig {
    /// A 640×480 camera 8 m up, 6 m behind the arena's edge, looking at its middle:
    /// tilted ~34° down, it sees the whole 12 × 14 m arena of the paper's cases.
    fn default() -> Self {
        CameraConfig {
            position: [6.0, -6.0, 8.0],
            look_at: [6.0, 6.0, 0.0],
            fx: 450.0,
            fy: 450.0,
            cx: 320.0,
            cy: 240.0,
            width: 640.0,
            height: 480.0,
            point_height_m: 0.0,
            pixel_noise_px: 1.0,
            drop_rate: 0.0,
            bursts: None,
        }
    }
}

/// Why a camera pose or intrinsics cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// The optical axis is vertical: the image's axes are undefined.
    #[error("camera looks straight up or down (position and look_at differ only in z); tilt it")]
    Vertical,
    /// There is no optical axis.
    #[error("camera position equals look_at")]
    NoDirection,
}

/// The compiled camera: rotation and intrinsics ready for projection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    /// What it was compiled from.
    pub config: CameraConfig,
    rotation: Matrix3<f64>,
    centre: Vector3<f64>,
}

impl CameraConfig {
    /// Builds the projection model.
    pub fn model(&self) -> Result<PinholeCamera, CameraError> {
        let centre = Vector3::from(self.position);
        let forward = Vector3::from(self.look_at) - centre;
        if forward.norm() < 1e-9 {
            return Err(CameraError::NoDirection);
        }
        let forward = forward.normalize();
        let right = forward.cross(&Vector3::z());
        if right.norm() < 1e-6 {
            return Err(CameraError::Vertical);
        }
        let right = right.normalize();
        let down = forward.cross(&right);
        let rotation = Matrix3::from_rows(&[right.transpose(), down.transpose(), forward.transpose()]);
        Ok(PinholeCamera { config: *self, rotation, centre })
    }
}

impl PinholeCamera {
    #[inline]
    fn camera_frame(&self, x: f64, y: f64) -> Vector3<f64> {
        self.rotation * (Vector3::new(x, y, self.config.point_height_m) - self.centre)
    }

    /// h(X): pixel coordinates of the point at `(x, y)`; `None` if it is behind the camera.
    #[inline]
    pub fn project(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let p = self.camera_frame(x, y);
        if p.z <= 1e-6 {
            return None;
        }
        Some(self.pixel(&p))
    }

    /// The pixel of a point in the camera frame, in front of the camera.
    #[inline]
    fn pixel(&self, p: &Vector3<f64>) -> (f64, f64) {
        (self.config.fx * p.x / p.z + self.config.cx, self.config.fy * p.y / p.z + self.config.cy)
    }

    /// Whether a pixel lies on the image.
    #[inline]
    pub fn in_image(&self, u: f64, v: f64) -> bool {
        (0.0..self.config.width).contains(&u) && (0.0..self.config.height).contains(&v)
    }

    /// H = ∂h/∂X at `(x, y)`, for the state order of eq. 8 `(x, ẋ, y, ẏ)` (the velocity
    /// columns are zero). `None` behind the camera.
    #[inline]
    pub fn jacobian(&self, x: f64, y: f64) -> Option<Matrix2x4<f64>> {
        let j = self.position_jacobian(&self.camera_frame(x, y))?;
        let mut h = Matrix2x4::zeros();
        h[(0, 0)] = j[(0, 0)];
        h[(0, 2)] = j[(0, 1)];
        h[(1, 0)] = j[(1, 0)];
        h[(1, 2)] = j[(1, 1)];
        Some(h)
    }

    /// h(X) and `J = ∂(u, v)/∂(x, y)` (H's position columns) from one transform into the
    /// camera frame: what an EKF update needs, each exactly as [`PinholeCamera::project`]
    /// and [`PinholeCamera::jacobian`] give it. `None` behind the camera.
    #[inline]
    pub fn project_with_jacobian(&self, x: f64, y: f64) -> Option<((f64, f64), Matrix2<f64>)> {
        let p = self.camera_frame(x, y);
        let j = self.position_jacobian(&p)?;
        Some((self.pixel(&p), j))
    }

    #[inline]
    fn position_jacobian(&self, p: &Vector3<f64>) -> Option<Matrix2<f64>> {
        if p.z <= 1e-6 {
            return None;
        }
        let (fx, fy) = (self.config.fx, self.config.fy);
        let iz = 1.0 / p.z;
        // ∂(u, v)/∂P_c, then ∂P_c/∂(x, y) = first two columns of R.
        let du = Vector3::new(fx * iz, 0.0, -fx * p.x * iz * iz);
        let dv = Vector3::new(0.0, fy * iz, -fy * p.y * iz * iz);
        let (cx, cy) = (self.rotation.column(0), self.rotation.column(1));
        Some(Matrix2::new(du.dot(&cx), du.dot(&cy), dv.dot(&cx), dv.dot(&cy)))
    }

    /// The point of the tracking plane seen at pixel `(u, v)` (ray–plane intersection);
    /// `None` if that ray never reaches the plane in front of the camera.
    pub fn back_project(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        let ray_cam =
            Vector3::new((u - self.config.cx) / self.config.fx, (v - self.config.cy) / self.config.fy, 1.0);
        let ray = self.rotation.transpose() * ray_cam;
        if ray.z.abs() < 1e-12 {
            return None;
        }
        let s = (self.config.point_height_m - self.centre.z) / ray.z;
        if s <= 0.0 {
            return None;
        }
        let p = self.centre + s * ray;
        Some((p.x, p.y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobian_agrees_with_central_differences() {
        let cam = CameraConfig::default().model().unwrap();
        for &(x, y) in &[(6.0, 6.0), (1.0, 12.0), (11.0, 0.5), (3.3, 7.7)] {
            let h = cam.jacobian(x, y).unwrap();
            let e = 1e-6;
            let (up, vp) = cam.project(x + e, y).unwrap();
            let (um, vm) = cam.project(x - e, y).unwrap();
            let (uq, vq) = cam.project(x, y + e).unwrap();
            let (un, vn) = cam.project(x, y - e).unwrap();
            let fd =
                [(up - um) / (2.0 * e), (vp - vm) / (2.0 * e), (uq - un) / (2.0 * e), (vq - vn) / (2.0 * e)];
            let an = [h[(0, 0)], h[(1, 0)], h[(0, 2)], h[(1, 2)]];
            for (a, f) in an.iter().zip(fd) {
                // Relative to the entry's scale (hundreds of px/m).
                assert!((a - f).abs() <= 1e-6 * a.abs().max(1.0), "{a} vs {f} at ({x}, {y})");
            }
            assert_eq!(h[(0, 1)], 0.0);
            assert_eq!(h[(1, 3)], 0.0);
        }
    }

    #[test]
    fn the_fused_projection_and_jacobian_are_each_exactly_the_separate_ones() {
        let cam = CameraConfig::default().model().unwrap();
        for &(x, y) in &[(6.0, 6.0), (1.0, 12.0), (11.0, 0.5), (3.3, 7.7), (6.0, -5.9), (6.0, -12.0)] {
            match cam.project_with_jacobian(x, y) {
                Some((uv, j)) => {
                    let h = cam.jacobian(x, y).unwrap();
                    assert_eq!(Some(uv), cam.project(x, y));
                    assert_eq!(j, Matrix2::new(h[(0, 0)], h[(0, 2)], h[(1, 0)], h[(1, 2)]));
                }
                None => assert!(cam.project(x, y).is_none() && cam.jacobian(x, y).is_none()),
            }
        }
        // Behind the camera (at y = −6, looking down 34° towards +y): neither.
        assert!(cam.project_with_jacobian(6.0, -12.0).is_none());
    }

    #[test]
    fn projection_is_perspective_not_affine() {
        // Equal steps on the floor shrink in the image with distance from the camera.
        let cam = CameraConfig::default().model().unwrap();
        let v: Vec<f64> = (0..4).map(|k| cam.project(6.0, 2.0 + 4.0 * k as f64).unwrap().1).collect();
        let steps: Vec<f64> = v.windows(2).map(|w| (w[0] - w[1]).abs()).collect();
        assert!(steps[0] > 1.3 * steps[2], "{steps:?}");
    }

    #[test]
    fn default_camera_sees_the_paper_arena() {
        let cam = CameraConfig::default().model().unwrap();
        for x in [0.0, 6.0, 12.0] {
            for y in [0.0, 7.0, 14.0] {
                let (u, v) = cam.project(x, y).unwrap();
                assert!(cam.in_image(u, v), "({x}, {y}) -> ({u}, {v})");
            }
        }
    }
}
