//! `omnifuzz.Cycle` and `omnifuzz.Tick`: a cycle's row and a tick's timing as JSON, every
//! field of one type (a number is a number: Foxglove's parser takes no `["number","null"]`),
//! a value the loop did not have left out.

use omnifuzz_common::messages::{SensorFrame, WheelCommand};
use omnifuzz_common::obstacle::ObstacleState;
use omnifuzz_common::record::{CycleRow, TickRecord};
use omnifuzz_common::robot::RobotState;
use serde_json::{Value, json};

use super::Fields;

/// The `omnifuzz.Cycle` of a row of `trajectory.csv`. `recorded`: the row is the plant's
/// (the obstacle's truth, the torques applied, the clearance, the plant's mode are known);
/// a live row ([`live_row`]) has only what crossed the loop.
pub fn cycle(row: &CycleRow, recorded: bool) -> Value {
    let r = &row.robot;
    let e = &row.estimate;
    let robot = Fields::default()
        .num("x", r.x)
        .num("y", r.y)
        .num("theta", r.theta)
        .num("vx", r.vx)
        .num("vy", r.vy)
        .num("omega", r.omega)
        .done();
    let estimate = Fields::default()
        .num("x", e.x)
        .num("y", e.y)
        .num("vx", e.vx)
        .num("vy", e.vy)
        .num("trace_p", row.trace_p)
        .some("status", (!row.missed).then(|| row.est_status.name()))
        .num("nis", row.nis)
        .some("fused", (!row.missed).then_some(row.fused))
        .done();
    let [r2, theta1, theta2, r12] = row.fuzzy;
    let fuzzy = Fields::default()
        .num("r2", r2)
        .num("theta1", theta1)
        .num("theta2", theta2)
        .num("r12", r12)
        .num("force", row.force)
        .num("alpha", row.alpha)
        .done();
    let mut f = Fields::default()
        .with("cycle", row.cycle)
        .num("t", row.t)
        .with("robot", robot)
        .with("estimate", estimate)
        .with("fuzzy", fuzzy)
        .nums("ustar", &row.desired_accel)
        .with("saturated", row.saturated)
        .with("missed", row.missed)
        .with("controller_mode", row.controller_mode.name());
    if recorded {
        f = f
            .with("obstacle", Fields::default().num("x", row.obstacle[0]).num("y", row.obstacle[1]).done())
            .nums("torques", &row.applied)
            .num("clearance", row.clearance)
            .with("skipped", row.skipped)
            .with("plant_mode", row.plant_mode.name());
    }
    f.done()
}

/// A cycle as the loop's messages show it: the plant's frame and the command that answered
/// it (none: a miss, as the plant logs it). The obstacle's truth never crosses the loop — the
/// plant keeps it from the estimator — so a live row has none.
pub fn live_row(frame: &SensorFrame, cmd: Option<&WheelCommand>) -> CycleRow {
    let nan = f64::NAN;
    let mut row = CycleRow {
        cycle: frame.cycle,
        t: frame.sim_time,
        robot: RobotState::from_array(frame.robot),
        obstacle: [nan; 2],
        estimate: ObstacleState::NAN,
        applied: [nan; 3],
        clearance: nan,
        leg: frame.leg,
        ..Default::default()
    };
    row.echo_command(cmd);
    row
}

/// The `omnifuzz.Tick` of a row of `timing.csv`.
pub fn tick(k: &TickRecord) -> Value {
    let mut f =
        Fields::default().with("cycle", k.cycle).with("tick_ns", k.tick_ns).some("tick_late_ns", k.late_ns);
    if let Some([est, ctl, ret, whole]) = k.hops_ns {
        f = f
            .with("estimator_hop_ns", est)
            .with("controller_hop_ns", ctl)
            .with("return_hop_ns", ret)
            .with("loop_ns", whole);
    }
    f.done()
}

fn object(title: &str, description: &str, properties: Value) -> String {
    json!({ "title": title, "description": description, "type": "object", "properties": properties })
        .to_string()
}

fn group(fields: &[(&str, &str)]) -> Value {
    let properties: serde_json::Map<String, Value> = fields
        .iter()
        .map(|(name, what)| (name.to_string(), json!({ "type": "number", "description": what })))
        .collect();
    json!({ "type": "object", "properties": properties })
}

pub(super) fn cycle_schema() -> String {
    let n = |what: &str| json!({ "type": "number", "description": what });
    let b = |what: &str| json!({ "type": "boolean", "description": what });
    let s = |what: &str| json!({ "type": "string", "description": what });
    let three = |what: &str| json!({ "type": "array", "items": { "type": "number" }, "description": what });
    let mut estimate = group(&[
        ("x", "estimated obstacle x, m"),
        ("y", "estimated obstacle y, m"),
        ("vx", "estimated obstacle ẋ, m/s"),
        ("vy", "estimated obstacle ẏ, m/s"),
        ("trace_p", "trace of the filter's covariance P"),
        ("nis", "normalised innovation squared of the last update"),
    ]);
    estimate["properties"]["status"] = s("track status: none, tentative, current, coasting, lost");
    estimate["properties"]["fused"] = b("this cycle's measurement was fused");
    object(
        "omnifuzz.Cycle",
        "one cycle: a row of trajectory.csv (docs/logs.md); a value the loop did not have is absent",
        json!({
            "cycle": { "type": "integer", "description": "the cycle's index" },
            "t": n("simulated time, s"),
            "robot": group(&[
                ("x", "m"), ("y", "m"), ("theta", "heading, rad"),
                ("vx", "ẋ, m/s"), ("vy", "ẏ, m/s"), ("omega", "θ̇, rad/s"),
            ]),
            "obstacle": group(&[("x", "true obstacle x, m (recorded only)"), ("y", "true obstacle y, m (recorded only)")]),
            "estimate": estimate,
            "fuzzy": group(&[
                ("r2", "R2: distance robot–target, m (eq. 17)"),
                ("theta1", "θ1: bearing of the target, rad"),
                ("theta2", "θ2: bearing of the obstacle, rad"),
                ("r12", "R12: distance robot–obstacle, m"),
                ("force", "F: the force system's output"),
                ("alpha", "α: the angle system's output, rad"),
            ]),
            "ustar": three("u*: commanded acceleration (ẍ*, ÿ*, θ̈*) before the actuator limit"),
            "torques": three("torques applied over this cycle's step, N·m (recorded only)"),
            "clearance": n("distance between the robot's and the obstacle's edges, m (recorded only)"),
            "saturated": b("the command hit the actuator limit"),
            "missed": b("no command answered this cycle's frame in time"),
            "skipped": b("the plant skipped this cycle, overrun (recorded only)"),
            "plant_mode": s("normal, holding, braking (recorded only)"),
            "controller_mode": s("the controller's mode"),
        }),
    )
}

pub(super) fn tick_schema() -> String {
    let ns = |what: &str| json!({ "type": "integer", "description": what });
    object(
        "omnifuzz.Tick",
        "one tick: a row of timing.csv (docs/logs.md); the hops are absent for a miss",
        json!({
            "cycle": ns("the cycle judged at this tick"),
            "tick_ns": ns("CLOCK_MONOTONIC at the tick, ns"),
            "tick_late_ns": ns("how late the tick woke, ns (absent in lockstep)"),
            "estimator_hop_ns": ns("frame published → estimate published, ns"),
            "controller_hop_ns": ns("estimate published → command published, ns"),
            "return_hop_ns": ns("command published → received by the plant, ns"),
            "loop_ns": ns("frame published → command received, ns"),
        }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missed_cycle_leaves_out_what_no_command_said_and_live_rows_what_the_plant_keeps() {
        let mut row = CycleRow { cycle: 3, t: 0.003, ..Default::default() };
        row.echo_command(None);
        let v = cycle(&row, true);
        assert_eq!(v["missed"], true);
        assert!(v.get("ustar").is_none() && v["fuzzy"].as_object().unwrap().is_empty(), "{v}");
        assert!(v["estimate"].get("status").is_none());
        let frame = SensorFrame {
            cycle: 9,
            sim_time: 0.009,
            robot: [1.0, 2.0, 0.5, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        let cmd = WheelCommand { cycle: 9, force: 0.5, desired_accel: [0.1, 0.2, 0.3], ..Default::default() };
        let live = cycle(&live_row(&frame, Some(&cmd)), false);
        assert_eq!((live["cycle"].as_u64(), live["robot"]["y"].as_f64()), (Some(9), Some(2.0)));
        assert_eq!(live["fuzzy"]["force"], 0.5);
        assert!(
            live.get("obstacle").is_none()
                && live.get("clearance").is_none()
                && live.get("plant_mode").is_none()
        );
        let k = TickRecord { cycle: 1, tick_ns: 5, late_ns: None, hops_ns: None };
        assert_eq!(tick(&k), json!({ "cycle": 1, "tick_ns": 5 }));
    }
}
