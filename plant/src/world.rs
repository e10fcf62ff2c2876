//! The simulated world: the robot (paper eq. 14, via [`omnifuzz_common::robot`]) integrated
//! with fixed-step RK4, the obstacle on its true motion, and what the camera sees (eq. 11).
//! All state is explicit in [`Plant`]; one [`Plant::sense`] and one [`Plant::advance`] per
//! cycle, so a node can own it unchanged.
//!
//! ```
//! use omnifuzz_common::scenario::Scenario;
//! use omnifuzz_plant::Plant;
//! let s = Scenario::from_toml_str(r#"
//!     name = "demo"
//!     seed = 1
//!     [robot]
//!     start = [6.0, 10.0]
//!     [target]
//!     position = [7.2, 0.8]
//!     [obstacle.motion]
//!     kind = "constant-velocity"
//!     start = [4.0, 5.0]
//!     velocity = [0.2, 0.0]
//! "#, "demo.toml")?;
//! let mut plant = Plant::new(&s)?;
//! let frame = plant.sense();
//! assert_eq!(frame.cycle, 0);
//! plant.advance(&nalgebra::Vector3::zeros());
//! assert_eq!(plant.cycle(), 1);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use nalgebra::Vector3;
use omnifuzz_common::camera::{CameraError, PinholeCamera};
use omnifuzz_common::obstacle::ObstacleState;
use omnifuzz_common::robot::{Dynamics, RobotParams, RobotState, WheelTorques};
use omnifuzz_common::scenario::Scenario;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::blind::Blind;
use crate::obstacle::Obstacle;
use crate::rk4;

/// What the plant knows and shows at one tick: robot truth, obstacle truth, camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// The cycle `k`.
    pub cycle: u64,
    /// Simulated time `k·T`, s.
    pub t: f64,
    /// The robot's true state.
    pub robot: RobotState,
    /// The obstacle's true state.
    pub obstacle: ObstacleState,
    /// The camera frame.
    pub measurement: Measurement,
}

/// One camera frame: the obstacle's pixel coordinates, or nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Column, px.
    pub u: f64,
    /// Row, px.
    pub v: f64,
    /// False when the obstacle is out of view or the frame was dropped.
    pub valid: bool,
}

/// Independent random streams, one per source, so that changing (say) the drop rate does
/// not change the pixel noise of the frames that survive.
const STREAM_NOISE: u64 = 1;
const STREAM_DROP: u64 = 2;
const STREAM_OBSTACLE: u64 = 3;
const STREAM_BLIND: u64 = 4;

/// The simulated world.
#[derive(Debug, Clone)]
pub struct Plant {
    params: RobotParams,
    /// `params`' dynamics, their constants worked out once.
    dynamics: Dynamics,
    robot: RobotState,
    obstacle: Obstacle,
    camera: PinholeCamera,
    period: f64,
    cycle: u64,
    noise: ChaCha8Rng,
    drops: ChaCha8Rng,
    pixel_noise: f64,
    drop_rate: f64,
    /// The camera's blind stretches.
    blind: Blind,
}

fn stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

impl Plant {
    /// The scenario's obstacle at cycle 0, on the plant's own random stream: stepped
    /// alone, it moves exactly as the obstacle of a [`Plant`] of `s` does (nothing the
    /// robot does moves it). For those who need the obstacle without the world, such as
    /// a sweep judging the straight line.
    pub fn obstacle_of(s: &Scenario) -> Obstacle {
        Obstacle::new(&s.obstacle.motion, s.period_s(), stream(s.seed, STREAM_OBSTACLE))
    }

    /// The world at cycle 0 of a scenario.
    pub fn new(s: &Scenario) -> Result<Plant, CameraError> {
        Ok(Plant {
            params: s.robot.params,
            dynamics: s.robot.params.dynamics(),
            robot: RobotState {
                x: s.robot.start[0],
                y: s.robot.start[1],
                theta: s.robot.theta,
                ..Default::default()
            },
            obstacle: Plant::obstacle_of(s),
            camera: s.camera.model()?,
            period: s.period_s(),
            cycle: 0,
            noise: stream(s.seed, STREAM_NOISE),
            drops: stream(s.seed, STREAM_DROP),
            pixel_noise: s.camera.pixel_noise_px,
            drop_rate: s.camera.drop_rate,
            blind: Blind::new(s.camera.bursts, s.period_s(), stream(s.seed, STREAM_BLIND)),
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
            let _ = self.blind.frame();
            self.obstacle.advance();
            self.cycle += 1;
        }
    }

    /// Puts the robot in a given state (a resumed run).
    pub fn set_robot(&mut self, robot: RobotState) {
        self.robot = robot;
    }

    /// The cycle the world is at.
    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.cycle as f64 * self.period
    }

    /// The robot's true state.
    pub fn robot(&self) -> &RobotState {
        &self.robot
    }

    /// The robot's parameters.
    pub fn params(&self) -> &RobotParams {
        &self.params
    }

    /// The obstacle's true state.
    pub fn obstacle(&self) -> ObstacleState {
        self.obstacle.state()
    }

    /// The camera.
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
        let dropped = self.blind.frame() | dropped;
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
        self.robot = rk4::step(&self.dynamics, &self.robot, &u, self.period);
        self.obstacle.advance();
        self.cycle += 1;
        saturated
    }

    /// Distance between the robot's and the obstacle's edges (negative = collision).
    pub fn clearance(&self, obstacle_radius: f64) -> f64 {
        let o = self.obstacle.state();
        omnifuzz_common::bearing::length(o.x - self.robot.x, o.y - self.robot.y)
            - obstacle_radius
            - self.params.radius_m
    }
}

/// Zero torque: what the wheels get before the first command.
pub fn zero_torque() -> WheelTorques {
    Vector3::zeros()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn watched(bursts: &str) -> Scenario {
        let text = format!(
            "name = 'b'\nseed = 3\n[robot]\nstart = [6.0, 10.0]\n[target]\nposition = [7.0, 1.0]\n\
             [obstacle.motion]\nkind = 'constant-velocity'\nstart = [6.0, 6.0]\nvelocity = [0.0, 0.0]\n\
             [camera]\n{bursts}\n"
        );
        Scenario::from_toml_str(&text, "b.toml").unwrap()
    }

    #[test]
    fn a_burst_blinds_the_camera_for_whole_stretches_and_a_fast_forward_sees_the_same_ones() {
        let s = watched("bursts = { every_s = 2.0, length_s = [0.2, 1.0] }");
        // Whether each of `n` frames was valid, the robot left at rest.
        let valid = |plant: &mut Plant, n: usize| -> Vec<bool> {
            (0..n)
                .map(|_| {
                    let valid = plant.sense().measurement.valid;
                    plant.advance(&zero_torque());
                    valid
                })
                .collect()
        };
        let frames = valid(&mut Plant::new(&s).unwrap(), 20_000);
        // The obstacle stands in the middle of the view: every dropped frame is a burst's,
        // and bursts are at least 0.2 s (200 frames at the default 1 kHz).
        let mut run = 0;
        let mut stretches = vec![];
        for &valid in &frames {
            if valid && run > 0 {
                stretches.push(run);
            }
            run = if valid { 0 } else { run + 1 };
        }
        assert!(stretches.len() >= 3 && stretches.iter().all(|&n| n >= 200), "{stretches:?}");
        // A plant restarted at cycle 7 000 fast-forwards and drops exactly what the one
        // that ran on dropped.
        let mut resumed = Plant::new(&s).unwrap();
        resumed.fast_forward(7_000);
        assert_eq!(valid(&mut resumed, 13_000), frames[7_000..]);
        // Without bursts nothing here is dropped, and the pixel noise is the same: the
        // bursts draw from a stream of their own.
        let mut clear = Plant::new(&watched("")).unwrap();
        let mut blinded = Plant::new(&s).unwrap();
        for _ in 0..2_000 {
            let (a, b) = (clear.sense().measurement, blinded.sense().measurement);
            assert!(a.valid && (a.u, a.v) == (b.u, b.v));
            clear.advance(&zero_torque());
            blinded.advance(&zero_torque());
        }
    }
}
