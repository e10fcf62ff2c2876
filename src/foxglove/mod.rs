//! What omnifuzz shows Foxglove, recorded (`run.mcap`) and live (`omnifuzz view`): one list
//! of channels, one schema each, one way to build each message — so one Foxglove layout
//! (`docs/foxglove-layout.json`) serves a file and a running loop alike.
//!
//! Foxglove turns a channel's JSON schema into datatypes before it shows a message, and
//! drops the channel when it cannot: its parser takes `type` as one string and wants
//! `properties` on every object. So the `foxglove.*` schemas are the official text of
//! `@foxglove/schemas` ([`official`]), and the `omnifuzz.*` ones give every field one type;
//! a value the loop does not have (a missed cycle's command, a track not yet started) is
//! left out of its message, never `null` (JSON has no NaN).
//!
//! Timestamps are wall-clock nanoseconds since the Unix epoch: the run's start plus the
//! frame's simulated time ([`Clock`]), so Foxglove's timeline shows when the run was, and a
//! cycle's messages on every channel carry the same stamp.
//!
//! ```
//! use omnifuzz::foxglove::{Channel, Clock};
//! let clock = Clock::starting_at(1_766_000_000_000_000_000);
//! let pose = omnifuzz::foxglove::pose(clock.at(0.5), [1.0, 2.0, 0.0]);
//! assert_eq!(pose["timestamp"]["nsec"], 500_000_000);
//! assert!(Channel::CYCLE.schema().contains("\"omnifuzz.Cycle\""));
//! ```

pub mod live;
pub mod official;
mod records;
mod scene;

pub use records::{cycle, live_row, tick};
pub use scene::{Ellipse, Geometry, Scene};

use serde_json::{Map, Value, json};

/// The frame every pose and entity is in: the arena's, x right, y up, metres.
pub const FRAME: &str = "world";

/// One channel: its topic, schema name and schema.
#[derive(Debug, Clone, Copy)]
pub struct Channel {
    /// Topic, as Foxglove lists it.
    pub topic: &'static str,
    /// Schema name (Foxglove recognises its own `foxglove.*` by name).
    pub schema_name: &'static str,
    schema: fn() -> String,
}

impl Channel {
    /// The robot's pose, `foxglove.PoseInFrame`: one per cycle.
    pub const POSE: Channel = Channel {
        topic: "/robot/pose",
        schema_name: "foxglove.PoseInFrame",
        schema: official::pose_in_frame,
    };
    /// The 3D scene, `foxglove.SceneUpdate`: one per cycle (entities in [`Scene`]).
    pub const SCENE: Channel =
        Channel { topic: "/scene", schema_name: "foxglove.SceneUpdate", schema: official::scene_update };
    /// Every cycle's record, `omnifuzz.Cycle` (the columns of `trajectory.csv`).
    pub const CYCLE: Channel =
        Channel { topic: "/omnifuzz/cycle", schema_name: "omnifuzz.Cycle", schema: records::cycle_schema };
    /// Every tick's timing, `omnifuzz.Tick` (`timing.csv`: a run's, recorded only).
    pub const TICK: Channel =
        Channel { topic: "/omnifuzz/tick", schema_name: "omnifuzz.Tick", schema: records::tick_schema };

    /// The schema's JSON text.
    pub fn schema(&self) -> String {
        (self.schema)()
    }
}

/// Wall-clock time of a run: its start, plus simulated time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Clock {
    start_ns: u64,
}

impl Clock {
    /// A run that started `start_ns` after the Unix epoch.
    pub fn starting_at(start_ns: u64) -> Clock {
        Clock { start_ns }
    }

    /// A run starting now, at simulated time `sim_time` (what a live view sees first).
    pub fn now_at(sim_time: f64) -> Clock {
        let now =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        Clock { start_ns: (now as u64).saturating_sub(sim_ns(sim_time)) }
    }

    /// The run's start, ns since the epoch.
    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// Simulated time `t_s` as wall-clock ns since the epoch.
    pub fn at(&self, t_s: f64) -> u64 {
        self.start_ns.saturating_add(sim_ns(t_s))
    }
}

/// Simulated seconds as nanoseconds (a negative or NaN time, which no log holds, is 0).
pub fn sim_ns(t_s: f64) -> u64 {
    (t_s * 1e9).round().max(0.0) as u64
}

/// `{sec, nsec}` of a timestamp, as Foxglove's `time`.
pub fn stamp(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

/// A yaw as a unit quaternion about z.
pub(crate) fn yaw(theta: f64) -> Value {
    json!({ "x": 0.0, "y": 0.0, "z": (theta / 2.0).sin(), "w": (theta / 2.0).cos() })
}

/// A `foxglove.PoseInFrame` of a planar pose `[x, y, θ]`.
pub fn pose(ns: u64, robot: [f64; 3]) -> Value {
    let [x, y, theta] = robot;
    json!({
        "timestamp": stamp(ns),
        "frame_id": FRAME,
        "pose": { "position": { "x": x, "y": y, "z": 0.0 }, "orientation": yaw(theta) },
    })
}

/// A JSON object whose absent values stay out: a non-finite number is not written.
#[derive(Debug, Default)]
pub(crate) struct Fields(Map<String, Value>);

impl Fields {
    pub(crate) fn num(mut self, name: &str, x: f64) -> Fields {
        if x.is_finite() {
            self.0.insert(name.into(), json!(x));
        }
        self
    }

    /// An array of numbers, written only when every one is there.
    pub(crate) fn nums(mut self, name: &str, xs: &[f64]) -> Fields {
        if xs.iter().all(|x| x.is_finite()) {
            self.0.insert(name.into(), json!(xs));
        }
        self
    }

    pub(crate) fn some(mut self, name: &str, v: Option<impl Into<Value>>) -> Fields {
        if let Some(v) = v {
            self.0.insert(name.into(), v.into());
        }
        self
    }

    pub(crate) fn with(mut self, name: &str, v: impl Into<Value>) -> Fields {
        self.0.insert(name.into(), v.into());
        self
    }

    pub(crate) fn done(self) -> Value {
        Value::Object(self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absent_values_stay_out_and_times_are_wall_clock() {
        let v = Fields::default().num("a", 1.0).num("b", f64::NAN).nums("c", &[1.0, f64::NAN]).done();
        assert_eq!(v, json!({ "a": 1.0 }));
        let c = Clock::starting_at(1_000);
        assert_eq!((c.at(0.0), c.at(1e-6), c.at(f64::NAN)), (1_000, 2_000, 1_000));
        assert_eq!(stamp(3_000_000_007), json!({ "sec": 3, "nsec": 7 }));
        let now = Clock::now_at(2.0);
        assert!(now.start_ns() > 1_700_000_000_000_000_000, "a live clock starts in this century");
    }

    #[test]
    fn every_schema_is_json_whose_objects_all_have_properties_and_one_type() {
        // What Foxglove's parser needs (the node test runs the parser itself).
        fn walk(v: &Value, at: &str) {
            match v.get("type") {
                Some(Value::String(t)) if t == "object" => {
                    let props = v["properties"].as_object().unwrap_or_else(|| panic!("{at}: no properties"));
                    for (k, p) in props {
                        walk(p, &format!("{at}.{k}"));
                    }
                }
                Some(Value::String(t)) if t == "array" => walk(&v["items"], &format!("{at}[]")),
                Some(Value::String(_)) => {}
                None if v.get("oneOf").is_some() => {}
                other => panic!("{at}: type {other:?}"),
            }
        }
        for c in [Channel::POSE, Channel::SCENE, Channel::CYCLE, Channel::TICK] {
            let v: Value = serde_json::from_str(&c.schema()).unwrap();
            assert_eq!(v["title"], c.schema_name);
            walk(&v, c.topic);
        }
    }
}
