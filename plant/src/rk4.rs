//! Fixed-step classical Runge–Kutta for the robot, with the wheel torques held constant
//! over the step (zero-order hold, as a digital controller applies them).

use omnifuzz_common::robot::{BodyDrive, Dynamics, RobotState, WheelTorques};

type S = [f64; 6];

fn deriv(p: &Dynamics, s: &S, drive: &BodyDrive) -> S {
    let a = p.acceleration_with(&RobotState::from_array(*s), drive);
    [s[3], s[4], s[5], a[0], a[1], a[2]]
}

fn axpy(s: &S, h: f64, k: &S) -> S {
    std::array::from_fn(|i| s[i] + h * k[i])
}

/// One RK4 step of length `h`.
pub fn step(p: &Dynamics, st: &RobotState, u: &WheelTorques, h: f64) -> RobotState {
    let s = st.to_array();
    // `u` is held over the step: its body-frame push is the same at every stage.
    let drive = p.body_drive(u);
    let k1 = deriv(p, &s, &drive);
    let k2 = deriv(p, &axpy(&s, h / 2.0, &k1), &drive);
    let k3 = deriv(p, &axpy(&s, h / 2.0, &k2), &drive);
    let k4 = deriv(p, &axpy(&s, h, &k3), &drive);
    let n: S = std::array::from_fn(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    RobotState::from_array(n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use omnifuzz_common::robot::RobotParams;

    fn run(h: f64, t_end: f64) -> RobotState {
        // Friction and a spinning body couple the axes (A(x) depends on θ̇), so the
        // trajectory is genuinely non-linear.
        let p = RobotParams { wheel_friction: 0.02, ..Default::default() };
        let u = Vector3::new(0.3, -0.1, 0.25);
        let mut s = RobotState { vx: 0.5, omega: 1.0, ..Default::default() };
        let n = (t_end / h).round() as usize;
        for _ in 0..n {
            s = step(&p.dynamics(), &s, &u, h);
        }
        s
    }

    #[test]
    fn halving_the_step_cuts_the_error_sixteen_fold() {
        let reference = run(1e-4, 2.0);
        let err = |h| {
            let s = run(h, 2.0);
            ((s.x - reference.x).powi(2) + (s.y - reference.y).powi(2) + (s.theta - reference.theta).powi(2))
                .sqrt()
        };
        let (e1, e2) = (err(0.04), err(0.02));
        let ratio = e1 / e2;
        assert!((12.0..20.0).contains(&ratio), "error ratio {ratio} ({e1} / {e2})");
    }
}
