//! Shared vocabulary of the omnifuzz processes: the conventions and models every crate
//! must agree on.
//!
//! The bearing convention, the robot's dynamic model (used by the plant to integrate and
//! by the controller to invert), the camera model (rendered by the plant, inverted by the
//! estimator) and the scenario files live here, because they are the interface a foreign
//! process implements.

pub mod bearing;
pub mod camera;
pub mod clock;
pub mod ipc;
pub mod latency;
pub mod messages;
pub mod realtime;
pub mod record;
pub mod robot;
pub mod rusage;
pub mod scenario;
pub mod signals;
