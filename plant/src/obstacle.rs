//! The obstacle's true motion: constant velocity, a circle (the paper's "moving arm"), or
//! the EKF's own random-acceleration model (eq. 9–10).

use omnifuzz_common::obstacle::ObstacleState;
use omnifuzz_common::scenario::Motion;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// The obstacle's true motion, stepped one period at a time.
#[derive(Debug, Clone)]
pub struct Obstacle {
    motion: Motion,
    period: f64,
    step: u64,
    state: ObstacleState,
    rng: ChaCha8Rng,
}

impl Obstacle {
    /// The obstacle at t = 0, moving per `motion`, stepped by `period` s; `rng` draws the
    /// random acceleration.
    pub fn new(motion: &Motion, period: f64, rng: ChaCha8Rng) -> Obstacle {
        let mut o =
            Obstacle { motion: motion.clone(), period, step: 0, state: ObstacleState::default(), rng };
        o.state = match *motion {
            Motion::RandomAcceleration { start, velocity, .. } => {
                ObstacleState { x: start[0], y: start[1], vx: velocity[0], vy: velocity[1] }
            }
            _ => o.closed_form(0.0),
        };
        o
    }

    fn closed_form(&self, t: f64) -> ObstacleState {
        match self.motion {
            Motion::ConstantVelocity { start, velocity } => ObstacleState {
                x: start[0] + velocity[0] * t,
                y: start[1] + velocity[1] * t,
                vx: velocity[0],
                vy: velocity[1],
            },
            Motion::Circular { center, radius_m, angular_speed, phase } => {
                let a = phase + angular_speed * t;
                ObstacleState {
                    x: center[0] + radius_m * a.cos(),
                    y: center[1] + radius_m * a.sin(),
                    vx: -radius_m * angular_speed * a.sin(),
                    vy: radius_m * angular_speed * a.cos(),
                }
            }
            Motion::RandomAcceleration { .. } => self.state,
        }
    }

    /// Its state now.
    pub fn state(&self) -> ObstacleState {
        self.state
    }

    /// Moves one period on.
    pub fn advance(&mut self) {
        self.step += 1;
        let t = self.period;
        self.state = match self.motion {
            Motion::RandomAcceleration { accel_psd, .. } => {
                // Eq. 9: X_k = A X_{k-1} + B w, with w the (constant over the step)
                // acceleration of variance q / t per axis.
                let sigma = (accel_psd / t).sqrt();
                let ax: f64 = sigma * self.rng.sample::<f64, _>(StandardNormal);
                let ay: f64 = sigma * self.rng.sample::<f64, _>(StandardNormal);
                let s = self.state;
                ObstacleState {
                    x: s.x + t * s.vx + 0.5 * t * t * ax,
                    y: s.y + t * s.vy + 0.5 * t * t * ay,
                    vx: s.vx + t * ax,
                    vy: s.vy + t * ay,
                }
            }
            _ => self.closed_form(self.step as f64 * t),
        };
    }
}
