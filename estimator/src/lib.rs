//! The estimator: an extended Kalman filter tracking the obstacle.
//!
//! Not implemented yet. It will hold the EKF of paper Table 1 on the constant-velocity
//! model of eq. 8–10, with the pin-hole camera of eq. 11 as its measurement model.
