//! The estimator: an extended Kalman filter tracking the obstacle from camera pixels.
//!
//! Three layers, as every omnifuzz process has them:
//!
//! * [`ekf`]: paper Table 1 on the constant-velocity state of eq. 8, `X = (x, ẋ, y, ẏ)`,
//!   with the model of eq. 9–10 and the pin-hole camera of eq. 11 as `h(X)`. Fixed-size
//!   nalgebra matrices throughout: no heap, and a shape error is a compile error.
//! * [`node`]: the process's behaviour without a transport — a frame in, an estimate out,
//!   with the intake, restarts and gaps.
//! * `process` (feature `process`, on by default): the iceoryx2 driver. Without it the
//!   crate needs no IPC, OS or CLI crate: embed the filter with `default-features = false`.
//!
//! ```
//! use omnifuzz_common::camera::CameraConfig;
//! use omnifuzz_common::scenario::EstimatorConfig;
//! use omnifuzz_estimator::Ekf;
//! // No scenario file needed: a camera, the filter settings, the frame period.
//! let camera = CameraConfig::default().model()?;
//! let mut ekf = Ekf::new(camera, EstimatorConfig::default(), 0.01);
//! for k in 0..100 {
//!     let t = k as f64 * 0.01;
//!     let z = camera.project(5.0 + 0.3 * t, 7.0).expect("in view");
//!     ekf.step(Some(z));
//! }
//! let o = ekf.step(None).obstacle();
//! assert!((o.vx - 0.3).abs() < 0.05, "learnt the velocity: {o:?}");
//! # Ok::<(), omnifuzz_common::camera::CameraError>(())
//! ```

#![forbid(unsafe_code)]

pub mod ekf;
pub mod node;
#[cfg(feature = "process")]
pub mod process;

pub use ekf::{Ekf, TrackEstimate, TrackStatus};
pub use node::{EstimatorNode, EstimatorStep};
