//! The obstacle's true motion: constant velocity, a circle (the paper's "moving arm"), or
//! the EKF's own random-acceleration model (eq. 9–10); the first and the last optionally
//! bouncing inside a box, so that an obstacle crosses a patrol route again and again.

use omnifuzz_common::obstacle::ObstacleState;
use omnifuzz_common::scenario::{Bounds, Motion};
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
            Motion::ConstantVelocity { start, velocity, bounds } => bounced(
                ObstacleState {
                    x: start[0] + velocity[0] * t,
                    y: start[1] + velocity[1] * t,
                    vx: velocity[0],
                    vy: velocity[1],
                },
                bounds,
            ),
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
            Motion::RandomAcceleration { accel_psd, bounds, .. } => {
                // Eq. 9: X_k = A X_{k-1} + B w, with w the (constant over the step)
                // acceleration of variance q / t per axis.
                let sigma = (accel_psd / t).sqrt();
                let ax: f64 = sigma * self.rng.sample::<f64, _>(StandardNormal);
                let ay: f64 = sigma * self.rng.sample::<f64, _>(StandardNormal);
                let s = self.state;
                bounced(
                    ObstacleState {
                        x: s.x + t * s.vx + 0.5 * t * t * ax,
                        y: s.y + t * s.vy + 0.5 * t * t * ay,
                        vx: s.vx + t * ax,
                        vy: s.vy + t * ay,
                    },
                    bounds,
                )
            }
            _ => self.closed_form(self.step as f64 * t),
        };
    }
}

/// The state of a point that moved freely to `free`, folded back into `bounds` by mirror
/// reflections off its walls: each reflection flips the velocity across that wall. Exact
/// for straight motion however far it went (so constant velocity stays in closed form,
/// with no drift over a long run), and per step for the random walk.
fn bounced(free: ObstacleState, bounds: Option<Bounds>) -> ObstacleState {
    let Some(b) = bounds else { return free };
    let fold = |p: f64, v: f64, lo: f64, hi: f64| {
        let width = hi - lo;
        let q = (p - lo).rem_euclid(2.0 * width);
        if q <= width { (lo + q, v) } else { (lo + 2.0 * width - q, -v) }
    };
    let (x, vx) = fold(free.x, free.vx, b.min[0], b.max[0]);
    let (y, vy) = fold(free.y, free.vy, b.min[1], b.max[1]);
    ObstacleState { x, y, vx, vy }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn run(motion: &Motion, steps: u64) -> Vec<ObstacleState> {
        let mut o = Obstacle::new(motion, 0.01, ChaCha8Rng::seed_from_u64(1));
        (0..steps)
            .map(|_| {
                o.advance();
                o.state()
            })
            .collect()
    }

    #[test]
    fn a_bouncing_obstacle_stays_in_its_box_keeps_its_speed_and_turns_at_the_walls() {
        let b = Bounds { min: [0.0, 0.0], max: [4.0, 2.0] };
        let motion = Motion::ConstantVelocity { start: [1.0, 1.0], velocity: [0.7, 0.3], bounds: Some(b) };
        let path = run(&motion, 100_000);
        assert!(path.iter().all(|s| b.contains([s.x, s.y])));
        assert!(path.iter().all(|s| (s.vx.abs(), s.vy.abs()) == (0.7, 0.3)));
        // In 1000 s: a turn on x at 3/0.7 s and every 4/0.7 s after (175), on y at 1/0.3 s and
        // every 2/0.3 s after (150).
        let turns = |f: fn(&ObstacleState) -> f64| path.windows(2).filter(|w| f(&w[0]) != f(&w[1])).count();
        assert_eq!((turns(|s| s.vx), turns(|s| s.vy)), (175, 150));
        // The closed form after one crossing: 1.0 + 0.7·5 = 4.5, reflected to 3.5.
        let at5 = path[499];
        assert!((at5.x - 3.5).abs() < 1e-12 && at5.vx == -0.7, "{at5:?}");
    }

    #[test]
    fn a_bounded_random_walk_never_leaves_its_box() {
        let b = Bounds { min: [2.0, 3.0], max: [3.0, 3.5] };
        let walk = |bounds| Motion::RandomAcceleration {
            start: [2.5, 3.2],
            velocity: [1.0, 0.0],
            accel_psd: 0.5,
            bounds,
        };
        let path = run(&walk(Some(b)), 50_000);
        assert!(path.iter().all(|s| b.contains([s.x, s.y])));
        let free = run(&walk(None), 50_000);
        assert!(free.iter().any(|s| !b.contains([s.x, s.y])), "the same walk unbounded leaves it");
    }
}
