//! The setup the host sends the target: what its node is built from.

use omnifuzz_common::robot::RobotParams;
use omnifuzz_common::scenario::ControllerConfig;
use serde::{Deserialize, Serialize};

use crate::Controller;
use crate::fuzzy::{Fis, FisSpec};
use crate::node::ControllerNode;

/// Everything the target's controller is built from: what `Controller::from_scenario`
/// reads of a scenario, with the systems already parsed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Setup {
    /// The force system (Table 2).
    pub force: FisSpec,
    /// The angle system (Table 3).
    pub angle: FisSpec,
    /// The robot.
    pub robot: RobotParams,
    /// The law's settings.
    pub config: ControllerConfig,
    /// The builder's target (the node steers to each frame's), m.
    pub target: [f64; 2],
    /// The heading to hold, rad.
    pub heading: f64,
    /// The obstacle's radius, m.
    pub obstacle_radius_m: f64,
    /// The loop's rate, Hz.
    pub rate_hz: f64,
    /// Lockstep (the node's `set_lockstep`).
    pub lockstep: bool,
}

impl Setup {
    /// What [`Controller::from_scenario`] builds from `s`, with the systems parsed here:
    /// the target's node, built from it, is the node this host would run.
    #[cfg(feature = "std")]
    pub fn of(
        s: &omnifuzz_common::scenario::Scenario,
        lockstep: bool,
    ) -> Result<Setup, crate::ControllerError> {
        let (force, angle) = Controller::systems_of(s)?;
        Ok(Setup {
            force: force.spec().clone(),
            angle: angle.spec().clone(),
            robot: s.robot.params,
            config: s.controller.clone(),
            target: s.target.first(),
            heading: s.robot.theta,
            obstacle_radius_m: s.obstacle.radius_m,
            rate_hz: s.rate_hz,
            lockstep,
        })
    }

    /// The node it describes, or why it cannot be built.
    pub fn build(&self) -> Result<ControllerNode, &'static str> {
        let force = Fis::compile(self.force.clone()).map_err(|_| "the force system does not compile")?;
        let angle = Fis::compile(self.angle.clone()).map_err(|_| "the angle system does not compile")?;
        let controller = Controller::builder(force, angle)
            .robot(self.robot)
            .config(self.config.clone())
            .target(self.target)
            .heading(self.heading)
            .obstacle_radius(self.obstacle_radius_m)
            .build()
            .map_err(|_| "the systems do not have the shapes their roles need")?;
        let mut node = ControllerNode::new(controller, self.rate_hz);
        node.set_lockstep(self.lockstep);
        Ok(node)
    }
}
