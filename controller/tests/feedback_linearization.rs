//! Without saturation, the controller's torques give the plant exactly the acceleration
//! the controller asked for (eq. 16: ẋ = u*).

use omnifuzz_common::obstacle::ObstacleState;
use omnifuzz_common::robot::RobotState;
use omnifuzz_common::scenario::Scenario;
use omnifuzz_controller::Controller;

#[test]
fn unsaturated_torques_produce_the_desired_acceleration() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/case-a.toml");
    let s = Scenario::from_file(&path).unwrap();
    let c = Controller::from_scenario(&s).unwrap();
    let mut checked = 0;
    for k in 0..200 {
        let t = k as f64 * 0.1;
        let robot = RobotState {
            x: 1.0 + (t * 0.7).sin() * 5.0,
            y: 6.0 + (t * 0.3).cos() * 5.0,
            theta: 0.1 * (t * 1.1).sin(),
            vx: 0.6 * (t * 0.9).cos(),
            vy: 0.5 * (t * 1.7).sin(),
            omega: 0.05 * (t * 2.3).cos(),
        };
        let obstacle = Some(ObstacleState { x: 6.0 + t.sin(), y: 5.0, vx: 0.2, vy: -0.1 });
        let out = c.step(&robot, obstacle);
        if out.saturated {
            continue;
        }
        let got = s.robot.params.acceleration(&robot, &out.torques);
        assert!((got - out.desired_accel).amax() < 1e-9, "{got} vs {}", out.desired_accel);
        checked += 1;
    }
    assert!(checked > 100, "only {checked} unsaturated cases");
}
