//! The plant: the simulated world and the loop's clock.
//!
//! Three layers, as every omnifuzz process has them:
//!
//! * the world ([`world`]): the robot of paper eq. 12–15 integrated with RK4 ([`rk4`]),
//!   the obstacle on its true motion ([`obstacle`]), the noisy pin-hole camera and its
//!   blind stretches ([`blind`]);
//! * the node ([`node`]): the process's behaviour without a transport or a clock — the
//!   one command-timing rule, the [`watchdog`], the skipped periods, the log rows, the hop
//!   measurements. `omnifuzz sim`, lockstep and realtime all run it;
//! * `process` (feature `process`, on by default): the iceoryx2 driver, its clock and its
//!   log writer.
//!
//! ```
//! use omnifuzz_common::record::PlantMode;
//! use omnifuzz_plant::Watchdog;
//! // The fault policy alone: two silent periods held, the third brakes.
//! let mut w = Watchdog::new(2);
//! assert_eq!([w.period(false), w.period(false), w.period(false)], [PlantMode::Holding, PlantMode::Holding, PlantMode::SafeStop]);
//! ```

#![forbid(unsafe_code)]

pub mod blind;
pub mod node;
pub mod obstacle;
#[cfg(feature = "process")]
pub mod process;
pub mod rk4;
pub mod watchdog;
pub mod world;

pub use node::{Divergence, PlantNode, PlantStats, Start, Step, TickTime};
pub use obstacle::Obstacle;
pub use omnifuzz_common::obstacle::ObstacleState;
pub use watchdog::{Watchdog, WatchdogCounts};
pub use world::{Measurement, Observation, Plant, zero_torque};
