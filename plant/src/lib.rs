//! The plant: the simulated world and the loop's clock.
//!
//! It integrates the robot (paper eq. 14, via [`omnifuzz_common::robot`]) with fixed-step
//! RK4, moves the obstacle along its true motion, and renders what the camera sees
//! (eq. 11). All state is explicit in [`Plant`]; one [`Plant::sense`] and one
//! [`Plant::advance`] per cycle, so a process can own it unchanged.
//!
//! **When a command takes effect** (the one rule shared by `sim`, lockstep and realtime):
//! the command answering frame `k` drives the step from `t_{k+1}` to `t_{k+2}`. Frame `k`
//! is published at `t_k`, the answer arrives during `[t_k, t_{k+1})`, and is applied from
//! the next tick on — the one-sample delay of any digital controller. Before the first
//! answer the wheels get zero torque.
//!
//! ```
//! use omnifuzz_common::scenario::Scenario;
//! use omnifuzz_plant::Plant;
//! let s = Scenario::from_file(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/case-a.toml"))).unwrap();
//! let mut plant = Plant::new(&s).unwrap();
//! let frame = plant.sense();
//! assert_eq!(frame.cycle, 0);
//! plant.advance(&nalgebra::Vector3::zeros());
//! assert_eq!(plant.cycle(), 1);
//! ```

pub mod obstacle;
pub mod process;
pub mod rk4;

use nalgebra::Vector3;
use omnifuzz_common::camera::{CameraError, PinholeCamera};
use omnifuzz_common::robot::{RobotParams, RobotState, WheelTorques};
use omnifuzz_common::scenario::Scenario;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

pub use obstacle::{Obstacle, ObstacleState};

/// What the plant knows and shows at one tick: robot truth, obstacle truth, camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub cycle: u64,
    pub t: f64,
    pub robot: RobotState,
    pub obstacle: ObstacleState,
    pub measurement: Measurement,
}

/// One camera frame: the obstacle's pixel coordinates, or nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub u: f64,
    pub v: f64,
    /// False when the obstacle is out of view or the frame was dropped.
    pub valid: bool,
}

/// Independent random streams, one per source, so that changing (say) the drop rate does
/// not change the pixel noise of the frames that survive.
const STREAM_NOISE: u64 = 1;
const STREAM_DROP: u64 = 2;
const STREAM_OBSTACLE: u64 = 3;

/// The simulated world.
pub struct Plant {
    params: RobotParams,
    robot: RobotState,
    obstacle: Obstacle,
    camera: PinholeCamera,
    period: f64,
    cycle: u64,
    noise: ChaCha8Rng,
    drops: ChaCha8Rng,
    pixel_noise: f64,
    drop_rate: f64,
}

fn stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

impl Plant {
    /// The world at cycle 0 of a scenario.
    pub fn new(s: &Scenario) -> Result<Plant, CameraError> {
        Ok(Plant {
            params: s.robot.params,
            robot: RobotState {
                x: s.robot.start[0],
                y: s.robot.start[1],
                theta: s.robot.theta,
                ..Default::default()
            },
            obstacle: Obstacle::new(&s.obstacle.motion, s.period_s(), stream(s.seed, STREAM_OBSTACLE)),
            camera: s.camera.model()?,
            period: s.period_s(),
            cycle: 0,
            noise: stream(s.seed, STREAM_NOISE),
            drops: stream(s.seed, STREAM_DROP),
            pixel_noise: s.camera.pixel_noise_px,
            drop_rate: s.camera.drop_rate,
        })
    }

    /// Moves the world on by `cycles` without the robot: the obstacle follows its motion
    /// and every random stream draws what `sense` would have, so a plant restarted at a
    /// later cycle sees the same obstacle and noise as an uninterrupted one.
    pub fn fast_forward(&mut self, cycles: u64) {
        for _ in 0..cycles {
            let _: f64 = self.noise.sample(StandardNormal);
            let _: f64 = self.noise.sample(StandardNormal);
            let _ = self.drops.random::<f64>();
            self.obstacle.advance();
            self.cycle += 1;
        }
    }

    /// Puts the robot in a given state (a resumed run).
    pub fn set_robot(&mut self, robot: RobotState) {
        self.robot = robot;
    }

    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    pub fn time(&self) -> f64 {
        self.cycle as f64 * self.period
    }

    pub fn robot(&self) -> &RobotState {
        &self.robot
    }

    pub fn obstacle(&self) -> ObstacleState {
        self.obstacle.state()
    }

    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// Renders the camera frame of the current tick. Draws from the noise streams, so call
    /// it exactly once per cycle.
    pub fn sense(&mut self) -> Observation {
        let o = self.obstacle.state();
        // Draw both noises and the drop every cycle, whatever happens, to keep the streams
        // aligned with the cycle number.
        let nu: f64 = self.noise.sample(StandardNormal);
        let nv: f64 = self.noise.sample(StandardNormal);
        let dropped = self.drops.random::<f64>() < self.drop_rate;
        let measurement = match self.camera.project(o.x, o.y) {
            Some((u, v)) => {
                let (u, v) = (u + self.pixel_noise * nu, v + self.pixel_noise * nv);
                Measurement { u, v, valid: !dropped && self.camera.in_image(u, v) }
            }
            None => Measurement { u: f64::NAN, v: f64::NAN, valid: false },
        };
        Observation { cycle: self.cycle, t: self.time(), robot: self.robot, obstacle: o, measurement }
    }

    /// Integrates one period with `u` held (saturated to the actuator limit) and moves the
    /// obstacle; returns whether `u` had to be saturated.
    pub fn advance(&mut self, u: &WheelTorques) -> bool {
        let (u, saturated) = self.params.saturate(u);
        self.robot = rk4::step(&self.params, &self.robot, &u, self.period);
        self.obstacle.advance();
        self.cycle += 1;
        saturated
    }

    /// Distance between the robot's and the obstacle's edges (negative = collision).
    pub fn clearance(&self, obstacle_radius: f64) -> f64 {
        let o = self.obstacle.state();
        (o.x - self.robot.x).hypot(o.y - self.robot.y) - obstacle_radius - self.params.radius_m
    }
}

/// Zero torque: what the wheels get before the first command.
pub fn zero_torque() -> WheelTorques {
    Vector3::zeros()
}
