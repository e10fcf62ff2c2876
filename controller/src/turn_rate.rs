//! The obstacle's turn rate, read from the heading of its estimated velocity: what the
//! [guard](crate::guard) needs to predict an obstacle on a curve, which the EKF's
//! constant-velocity model (eq. 9) does not carry.
//!
//! Each estimate's heading change over the cycles since the one before is a rate; the
//! EKF's velocity is noisy from cycle to cycle, so the rates are smoothed over
//! `window_s` (an exponential average, whose sum of increments telescopes: in effect the
//! heading change over the window, divided by it). Below [`MIN_SPEED`] a heading means
//! nothing and the rate decays to 0; a new run, a gap longer than the window, or a track
//! whose velocity is not yet known to [`TRUSTED_SIGMA`] (a restarted estimator's, which
//! swings round as it converges) starts it over.
//!
//! ```
//! use omnifuzz_controller::turn_rate::TurnRate;
//! let mut w = TurnRate::new(0.25);
//! // On a circle at 0.77 rad/s, one estimate a millisecond.
//! for k in 0..2000u64 {
//!     let a = 0.77 * k as f64 * 1e-3;
//!     w.observe(1, k, 1e-3, (-1.2 * a.sin(), 1.2 * a.cos()), 0.05);
//! }
//! assert!((w.rate() - 0.77).abs() < 1e-3);
//! ```

use omnifuzz_common::math;

/// Slower than this (m/s), the velocity's direction is noise.
pub const MIN_SPEED: f64 = 0.05;

/// A velocity estimate less certain than this (m/s, one standard deviation) says nothing
/// of the heading.
pub const TRUSTED_SIGMA: f64 = 0.2;

/// Turn rates beyond this (rad/s) are clamped: a full turn a second is more than any
/// obstacle the camera can follow at these ranges.
pub const MAX_RATE: f64 = core::f64::consts::TAU;

/// The smoothed turn rate of one track (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TurnRate {
    window_s: f64,
    /// The last estimate's `(epoch, cycle)` and velocity.
    last: Option<(u64, u64, (f64, f64))>,
    rate: f64,
}

impl TurnRate {
    /// A tracker smoothing over `window_s` seconds.
    pub fn new(window_s: f64) -> TurnRate {
        TurnRate { window_s, last: None, rate: 0.0 }
    }

    /// The rate now, rad/s (counter-clockwise positive).
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// Takes the estimate of `(epoch, cycle)` with velocity `v` (known to `sigma` m/s), in
    /// a loop of period `period_s`.
    pub fn observe(&mut self, epoch: u64, cycle: u64, period_s: f64, v: (f64, f64), sigma: f64) {
        // NaN is no more trusted than a large sigma.
        if sigma.is_nan() || sigma > TRUSTED_SIGMA {
            (self.rate, self.last) = (0.0, None);
            return;
        }
        let moving = math::hypot(v.0, v.1) >= MIN_SPEED;
        let Some((e, c, before)) = self.last.filter(|&(e, c, _)| e == epoch && c < cycle) else {
            // A new run, or an estimate out of order (a restart of the estimator within
            // the run): start over.
            self.rate = 0.0;
            self.last = moving.then_some((epoch, cycle, v));
            return;
        };
        debug_assert_eq!(e, epoch);
        let dt = (cycle - c) as f64 * period_s;
        if dt > self.window_s {
            // Silent longer than the window: what it turned meanwhile is no rate.
            (self.rate, self.last) = (0.0, moving.then_some((epoch, cycle, v)));
            return;
        }
        let weight = (dt / self.window_s).min(1.0);
        if moving && math::hypot(before.0, before.1) >= MIN_SPEED {
            let turn = math::atan2(before.0 * v.1 - before.1 * v.0, before.0 * v.0 + before.1 * v.1);
            self.rate += weight * (turn / dt - self.rate);
            self.rate = self.rate.clamp(-MAX_RATE, MAX_RATE);
        } else {
            self.rate -= weight * self.rate;
        }
        self.last = Some((epoch, cycle, v));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_straight_track_does_not_turn_and_either_sense_is_read() {
        let mut w = TurnRate::new(0.25);
        for k in 0..1000 {
            w.observe(1, k, 1e-3, (1.0, 0.5), 0.05);
        }
        assert_eq!(w.rate(), 0.0);
        let mut cw = TurnRate::new(0.25);
        for k in 0..3000u64 {
            let a = -0.5 * k as f64 * 1e-3;
            cw.observe(1, k, 1e-3, (a.cos(), a.sin()), 0.05);
        }
        assert!((cw.rate() + 0.5).abs() < 1e-3, "{}", cw.rate());
    }

    #[test]
    fn noise_is_smoothed_over_the_window() {
        // Heading noise of 0.05 rad on every estimate: the rate's noise is about
        // 0.05 / window, not 0.05 / period (50 rad/s).
        let mut w = TurnRate::new(0.25);
        let mut state = 1u64;
        let mut worst: f64 = 0.0;
        for k in 0..5000u64 {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let noise = ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.1;
            let a = 0.77 * k as f64 * 1e-3 + noise;
            w.observe(1, k, 1e-3, (a.cos(), a.sin()), 0.05);
            if k > 1000 {
                worst = worst.max((w.rate() - 0.77).abs());
            }
        }
        assert!(worst < 0.4, "{worst}");
    }

    #[test]
    fn a_new_run_a_gap_or_a_standstill_forgets_the_turn() {
        let mut w = TurnRate::new(0.25);
        let turn = |w: &mut TurnRate, epoch, from: u64| {
            for k in from..from + 1000 {
                let a = 1.0 * k as f64 * 1e-3;
                w.observe(epoch, k, 1e-3, (a.cos(), a.sin()), 0.05);
            }
        };
        turn(&mut w, 1, 0);
        assert!(w.rate() > 0.9);
        w.observe(2, 0, 1e-3, (1.0, 0.0), 0.05);
        assert_eq!(w.rate(), 0.0, "a new run");
        turn(&mut w, 2, 1);
        w.observe(2, 1_500, 1e-3, (1.0, 0.0), 0.05);
        assert_eq!(w.rate(), 0.0, "a gap longer than the window");
        turn(&mut w, 2, 2000);
        // At rest for a second: it decays as the window says (e⁻⁴ of it left).
        for k in 3000..4000 {
            w.observe(2, k, 1e-3, (0.0, 0.0), 0.05);
        }
        assert!(w.rate().abs() < 0.03, "at rest: {}", w.rate());
        turn(&mut w, 2, 4000);
        assert!(w.rate() > 0.9);
        w.observe(2, 5000, 1e-3, (1.0, 0.0), TRUSTED_SIGMA * 2.0);
        assert_eq!(w.rate(), 0.0, "a track not yet converged");
    }
}
