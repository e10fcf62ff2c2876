//! Scenario files: everything one run needs — start, target, obstacle motion, camera,
//! filter and controller settings, seed — in TOML, with unknown fields rejected and every
//! value range-checked (errors name the file and the field).
//!
//! ```
//! use omnifuzz_common::scenario::Scenario;
//! let s = Scenario::from_toml_str(r#"
//!     name = "demo"
//!     seed = 7
//!     [robot]
//!     start = [6.0, 10.0]
//!     [target]
//!     position = [7.2, 0.8]
//!     [obstacle.motion]
//!     kind = "constant-velocity"
//!     start = [4.0, 5.0]
//!     velocity = [0.2, 0.0]
//! "#, "demo.toml").unwrap();
//! assert_eq!(s.rate_hz, 1000.0);
//! let err = Scenario::from_toml_str("name = 'x'\nseed = 1\nspeed = 3\n", "bad.toml").unwrap_err();
//! assert!(err.to_string().contains("bad.toml") && err.to_string().contains("speed"));
//! ```

// What the controller needs builds without the standard library (for the microcontroller
// of processor-in-the-loop); the file, its parser and its paths need it.
pub mod control;
#[cfg(feature = "std")]
mod file;
pub mod fis_ref;
#[cfg(feature = "std")]
pub mod world;

pub use control::{
    ControllerConfig, ControllerKind, EstimatorConfig, GuardConfig, PotentialFieldConfig, WatchdogConfig,
};
#[cfg(feature = "std")]
pub use file::*;
pub use fis_ref::FisRef;
#[cfg(feature = "std")]
pub use world::{Bounds, Motion, ObstacleConfig, RobotConfig, TargetConfig};
