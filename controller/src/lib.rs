//! The controller of omnifuzz: the paper's two Mamdani fuzzy systems (section 4) and the
//! glue that turns their force and angle into wheel torques by input feedback
//! linearization (eq. 16–17).
//!
//! Three layers, as every omnifuzz process has them:
//!
//! * the algorithm: [`fuzzy`] (a Mamdani engine reading MATLAB `.fis` files), the paper's
//!   systems built in ([`systems`]), and [`control`] (inputs, eq. 17, eq. 16);
//! * [`node`]: the process's behaviour without a transport — frames and estimates in, one
//!   command per frame out, with the degraded modes (coast, stop);
//! * `process` (feature `process`, on by default): the iceoryx2 driver. Without it the
//!   crate needs no IPC, OS or CLI crate.
//!
//! ```
//! use omnifuzz_common::obstacle::ObstacleState;
//! use omnifuzz_common::robot::RobotState;
//! use omnifuzz_controller::Controller;
//! use omnifuzz_controller::fuzzy::Fis;
//! // Two .fis texts (here the paper's, as shipped) and a target: no scenario file.
//! let force = Fis::from_fis_str(omnifuzz_controller::systems::builtin("force").unwrap(), "force.fis")?;
//! let angle = Fis::from_fis_str(omnifuzz_controller::systems::builtin("angle").unwrap(), "angle.fis")?;
//! let controller = Controller::builder(force, angle).target([7.2, 0.8]).build()?;
//! let robot = RobotState { x: 6.0, y: 10.0, ..Default::default() };
//! let obstacle = ObstacleState { x: 6.6, y: 5.5, vx: 0.2, vy: 0.0 };
//! let out = controller.step(&robot, Some(obstacle));
//! assert!(out.force > 0.0 && out.torques.iter().all(|u| u.is_finite()));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

// No unsafe code, but the one `pre_exec` hook that ties QEMU's life to its relay's (`qemu`).
#![cfg_attr(not(feature = "pil-host"), forbid(unsafe_code))]
#![cfg_attr(feature = "pil-host", deny(unsafe_code))]
// Without `std` the engine, the systems' texts, the law and the node build for a
// microcontroller (firmware/, processor-in-the-loop); parsing `.fis` text needs `std`.
#![cfg_attr(not(feature = "std"), no_std)]

pub mod control;
pub mod fuzzy;
pub mod node;
#[cfg(feature = "pil")]
pub mod pil;
pub mod potential;
#[cfg(feature = "process")]
pub mod process;
#[cfg(feature = "pil-host")]
pub mod qemu;
#[cfg(all(feature = "pil", feature = "std"))]
pub mod remote;
pub mod systems;
pub mod turn_rate;

pub use control::{ControlOutput, Controller, ControllerBuilder, ControllerError, FuzzyInputs};
pub use node::{ControllerNode, FrameIntake, WakePlan};
