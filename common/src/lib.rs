//! The shared vocabulary of the omnifuzz processes: what every crate of the loop must agree
//! on, and — with the `ipc` feature, on by default — the transport and OS set-up they run
//! on.
//!
//! Without `ipc` the crate is pure: the bearing convention, the robot's dynamic model (the
//! plant integrates it, the controller inverts it), the camera model (the plant renders
//! it, the estimator inverts it), the obstacle state, the scenario files, the messages and
//! their [`intake`] rule, the log rows and the latency statistics. That is all a
//! transport-free node needs, and all a foreign process implements. With `ipc` come the
//! iceoryx2 services ([`ipc`]), the clock and ticker, real-time set-up, getrusage and the
//! termination signals.
//!
//! ```
//! use omnifuzz_common::intake::{Admission, Intake, Origin, Sequence};
//! use omnifuzz_common::messages::SensorFrame;
//! // What a receiving node does with every frame, before it looks at it:
//! let mut frames = Intake::default();
//! let plant = Origin(7); // the publisher that holds the plant's claim
//! frames.follow(plant);
//! let f = SensorFrame { epoch: 3, cycle: 0, ..Default::default() };
//! assert_eq!(frames.admit(&f, plant), Admission::Accepted(Sequence::Restart));
//! ```

// Without `std` (a microcontroller's controller, processor-in-the-loop): the modules the
// controller needs, which neither allocate nor need an OS.
#![cfg_attr(not(feature = "std"), no_std)]

pub mod bearing;
pub mod counts;
pub mod guard;
pub mod intake;
pub mod math;
pub mod messages;
pub mod obstacle;
pub mod robot;
pub mod scenario;
pub mod wire;

#[cfg(feature = "std")]
pub mod camera;
#[cfg(feature = "std")]
pub mod latency;
#[cfg(feature = "std")]
pub mod link_security;
#[cfg(feature = "std")]
pub mod mode;
#[cfg(feature = "std")]
pub mod record;
#[cfg(feature = "std")]
pub mod roster;
#[cfg(feature = "std")]
pub mod route;

#[cfg(feature = "ipc")]
pub mod clock;
#[cfg(feature = "ipc")]
pub mod ipc;
#[cfg(feature = "ipc")]
pub mod lockfile;
#[cfg(feature = "ipc")]
pub mod process;
#[cfg(feature = "ipc")]
pub mod realtime;
#[cfg(feature = "ipc")]
pub mod rusage;
#[cfg(feature = "ipc")]
pub mod signals;
