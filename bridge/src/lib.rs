//! The loop across hosts. Inside a host the three processes keep talking over iceoryx2;
//! between hosts a **bridge** process on each side carries the streams the other side
//! needs over zenoh (the Eclipse engine ROS 2 uses as `rmw_zenoh`), with the same
//! messages and the same rules: what crosses is validated on both ends, each bridge
//! believes only its role's claimed publisher on iceoryx2 and only its peer bridge on
//! zenoh, and on each host the bridge claims the roles that run on the other one, so the
//! local processes see a complete loop and do not know it is split.
//!
//! [`plan`] decides what a bridge carries, [`link`] what travels between bridges and whom
//! to believe there, [`process`] is the driver. A bridge rather than a zenoh driver in each
//! node: the three processes (and anyone's replacement for one of them) stay exactly as
//! they are, and zenoh is in one binary, behind one cargo feature of the launcher.
//!
//! [`direct`] and [`direct_plant`] are the exception, for speed: our controller and our
//! plant speaking zenoh themselves, each the other half of a pair to the other side (a
//! bridge or each other), with no iceoryx2 hop on the link's way.
//!
//! ```
//! use omnifuzz_bridge::plan::{Plan, RoleSet};
//! use omnifuzz_common::mode::Role;
//! let near = Plan::new(RoleSet::of(&[Role::Controller]))?;
//! assert_eq!(near.claimed(), RoleSet::of(&[Role::Controller]));
//! assert_eq!(Plan::new(near.local())?.claimed(), RoleSet::of(&[Role::Plant, Role::Estimator]));
//! # Ok::<(), omnifuzz_bridge::plan::PlanError>(())
//! ```

pub mod certs;
pub mod direct;
pub mod direct_plant;
pub mod intruder;
pub mod link;
pub mod pingpong;
pub mod plan;
pub mod process;
