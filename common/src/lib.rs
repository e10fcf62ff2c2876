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

pub mod bearing;
pub mod camera;
pub mod counts;
pub mod guard;
pub mod intake;
pub mod latency;
pub mod link_security;
pub mod messages;
pub mod mode;
pub mod obstacle;
pub mod record;
pub mod robot;
pub mod roster;
pub mod route;
pub mod scenario;
pub mod wire;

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
