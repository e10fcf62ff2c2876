//! The estimator: an extended Kalman filter tracking the obstacle from camera pixels.
//!
//! Paper Table 1 on the constant-velocity state of eq. 8, `X = (x, ẋ, y, ẏ)`, with the
//! model of eq. 9–10 and the pin-hole camera of eq. 11 as `h(X)`. Fixed-size nalgebra
//! matrices throughout: no heap, and a shape error is a compile error. See [`ekf`].

pub mod ekf;
pub mod process;

pub use ekf::{Ekf, ObstacleEstimate, TrackStatus};
