//! The live stream's rule: what the loop's messages, as a tap sees them, become on the
//! channels of a recording — pose and scene on each frame, a cycle's record once its
//! command came (or the next frame showed it never would), a tick's hops from the command's
//! stamps — all stamped with one wall clock. Driven by messages and time alone, so a unit
//! test can hold it to the recording's semantics; `omnifuzz view` only carries its output.

use omnifuzz_common::messages::{FrameFlags, ObstacleEstimate, SensorFrame, WheelCommand};
use serde_json::Value;

use super::{Channel, Clock, Ellipse, Fields, Geometry, Scene, cycle, live_row, pose, sim_ns};
use crate::tap::Tapped;

/// The channels of the live stream, in their advertised order (id = index + 1): the
/// recording's, with the same schemas.
pub const CHANNELS: [Channel; 4] = [Channel::POSE, Channel::SCENE, Channel::CYCLE, Channel::TICK];

/// The live scene's period, s: a viewer draws a few tens of frames a second, and a
/// `SceneUpdate` for each of a kilohertz loop's cycles kept Foxglove too busy to draw any
/// (recorded, every cycle has its scene: a player reads a file at its own pace).
pub const SCENE_PERIOD_S: f64 = 0.02;

/// What the stream sends next.
#[derive(Debug, Clone, PartialEq)]
pub enum Out {
    /// A message on `CHANNELS[channel]`, stamped `ns`.
    Message {
        /// Index into [`CHANNELS`].
        channel: usize,
        /// Wall-clock ns since the epoch.
        ns: u64,
        /// The message.
        json: Value,
    },
    /// The stream's time moved on to `ns` (Foxglove's `time` capability).
    Time(u64),
}

/// A loop's messages so far: the clock, the frame awaiting its command, the last estimate.
#[derive(Debug)]
pub struct Live {
    geometry: Geometry,
    clock: Option<(u64, Clock)>,
    pending: Option<SensorFrame>,
    estimate: Option<ObstacleEstimate>,
    /// When the last scene went out, s of simulated time.
    last_scene: Option<f64>,
}

impl Live {
    /// A stream drawing things at `geometry`'s sizes.
    pub fn new(geometry: Geometry) -> Live {
        Live { geometry, clock: None, pending: None, estimate: None, last_scene: None }
    }

    /// What a batch a tap read at once, seen at wall-clock `now_ns`, sends. A tap returns a
    /// batch by topic — every frame, then every estimate, then every command — so frame k+1
    /// can come before command k; taken in cycle order, frame → estimate → command, the batch
    /// is what the loop did (out of order, an answered cycle read as missed).
    pub fn on_batch(&mut self, mut batch: Vec<Tapped>, now_ns: u64) -> Vec<Out> {
        let key = |m: &Tapped| match m {
            Tapped::Frame(f) => (f.epoch, f.cycle, 0),
            Tapped::Estimate(e) => (e.epoch, e.cycle, 1),
            Tapped::Command(c) => (c.epoch, c.cycle, 2),
        };
        batch.sort_by_key(key);
        batch.iter().flat_map(|m| self.on(m, now_ns)).collect()
    }

    /// What `m`, seen at wall-clock `now_ns`, sends.
    pub fn on(&mut self, m: &Tapped, now_ns: u64) -> Vec<Out> {
        let mut out = Vec::new();
        match m {
            // The end of a run is no frame of the robot: nothing is drawn from it (it once
            // showed the robot jumping to the origin), and the next run starts afresh.
            Tapped::Frame(f) if f.flags.contains(FrameFlags::END_OF_RUN) => {
                self.flush_missed(&mut out);
                *self = Live::new(self.geometry);
            }
            Tapped::Frame(f) => {
                self.flush_missed(&mut out);
                // One clock per plant epoch: a restarted plant may start its time over, and
                // the stream's time must not go back.
                let clock = match self.clock {
                    Some((epoch, c)) if epoch == f.epoch => c,
                    _ => {
                        let c = Clock::starting_at(now_ns.saturating_sub(sim_ns(f.sim_time)));
                        let c = match self.clock {
                            Some((_, old)) if c.at(f.sim_time) < old.at(f.sim_time) => old,
                            _ => c,
                        };
                        self.clock = Some((f.epoch, c));
                        c
                    }
                };
                let ns = clock.at(f.sim_time);
                let robot = [f.robot[0], f.robot[1], f.robot[2]];
                let e = self.estimate.filter(|e| e.epoch == f.epoch);
                let scene = Scene {
                    ns,
                    robot,
                    obstacle: None,
                    estimate: e.filter(ObstacleEstimate::has_estimate).map(|e| [e.state[0], e.state[2]]),
                    ellipse: e
                        .filter(ObstacleEstimate::is_current)
                        .and_then(|e| Ellipse::of_rows([e.state[0], e.state[2]], &e.covariance)),
                    target: f.target.iter().all(|x| x.is_finite()).then_some(f.target),
                };
                out.push(Out::Message { channel: 0, ns, json: pose(ns, robot) });
                // A new epoch may start time over: a scene then, whatever the last one's time.
                let due = self
                    .last_scene
                    .is_none_or(|last| f.sim_time - last >= SCENE_PERIOD_S - 1e-9 || f.sim_time < last);
                if due {
                    self.last_scene = Some(f.sim_time);
                    out.push(Out::Message { channel: 1, ns, json: self.geometry.update(&scene) });
                }
                out.push(Out::Time(ns));
                self.pending = Some(*f);
            }
            Tapped::Estimate(e) => self.estimate = Some(*e),
            Tapped::Command(c) => {
                if let Some(f) = self.pending.filter(|f| f.cycle == c.cycle && f.epoch == c.epoch) {
                    self.pending = None;
                    let ns = self.stamp(&f);
                    out.push(Out::Message { channel: 2, ns, json: cycle(&live_row(&f, Some(c)), false) });
                    out.push(Out::Message { channel: 3, ns, json: tick(c) });
                }
            }
        }
        out
    }

    /// The frame still waiting when the next came, or the run ended: no command answered
    /// it — a miss, as the plant logs it.
    fn flush_missed(&mut self, out: &mut Vec<Out>) {
        if let Some(f) = self.pending.take() {
            let ns = self.stamp(&f);
            out.push(Out::Message { channel: 2, ns, json: cycle(&live_row(&f, None), false) });
        }
    }

    fn stamp(&self, f: &SensorFrame) -> u64 {
        self.clock.map_or(0, |(_, c)| c.at(f.sim_time))
    }
}

/// The live `omnifuzz.Tick` of a command: the hops its stamps show (the return hop and the
/// tick's lateness are the plant's to know, and absent).
fn tick(c: &WheelCommand) -> Value {
    let ordered = c.t_sensor_ns != 0 && c.t_sensor_ns <= c.t_estimate_ns && c.t_estimate_ns <= c.t_command_ns;
    let mut f = Fields::default().with("cycle", c.cycle).with("tick_ns", c.t_sensor_ns);
    if ordered {
        f = f
            .with("estimator_hop_ns", c.t_estimate_ns - c.t_sensor_ns)
            .with("controller_hop_ns", c.t_command_ns - c.t_estimate_ns);
    }
    f.done()
}

#[cfg(test)]
mod tests {
    use super::*;

    const GEOMETRY: Geometry = Geometry { robot_radius: 0.2, obstacle_radius: 0.3 };
    const NOW: u64 = 1_766_000_000_000_000_000;

    fn frame(cycle: u64) -> SensorFrame {
        SensorFrame {
            epoch: 1,
            cycle,
            sim_time: cycle as f64 * 1e-3,
            robot: [1.0, 2.0, 0.0, 0.0, 0.0, 0.0],
            target: [5.0, 5.0],
            t_sensor_ns: 100,
            ..Default::default()
        }
    }

    /// The command that answers `frame(cycle)`, stamped 50 µs and 25 µs after it.
    fn command(cycle: u64) -> WheelCommand {
        WheelCommand {
            epoch: 1,
            cycle,
            t_sensor_ns: 100,
            t_estimate_ns: 150,
            t_command_ns: 175,
            ..Default::default()
        }
    }

    fn channels(out: &[Out]) -> Vec<(usize, u64)> {
        out.iter()
            .filter_map(|o| match o {
                Out::Message { channel, ns, .. } => Some((*channel, *ns)),
                Out::Time(_) => None,
            })
            .collect()
    }

    #[test]
    fn a_cycle_is_recorded_once_its_command_comes_or_as_missed_when_the_next_frame_does() {
        let mut live = Live::new(GEOMETRY);
        let first = live.on(&Tapped::Frame(frame(0)), NOW);
        assert_eq!(channels(&first), [(0, NOW), (1, NOW)], "pose and scene, stamped now");
        assert_eq!(first[2], Out::Time(NOW));
        let c = command(0);
        let answered = live.on(&Tapped::Command(c), NOW + 5);
        assert_eq!(channels(&answered), [(2, NOW), (3, NOW)]);
        let Out::Message { json: tick, .. } = &answered[1] else { panic!() };
        assert_eq!(
            (tick["estimator_hop_ns"].as_u64(), tick["controller_hop_ns"].as_u64()),
            (Some(50), Some(25))
        );
        // Frame 1 gets no command: frame 2 shows it as missed, a millisecond on.
        live.on(&Tapped::Frame(frame(1)), NOW + 1_000_000);
        let next = live.on(&Tapped::Frame(frame(2)), NOW + 2_000_000);
        assert_eq!(
            channels(&next),
            [(2, NOW + 1_000_000), (0, NOW + 2_000_000)],
            "no scene 2 ms after the last"
        );
        let later = live.on(&Tapped::Frame(frame(20)), NOW + 20_000_000);
        assert_eq!(
            channels(&later)[1..],
            [(0, NOW + 20_000_000), (1, NOW + 20_000_000)],
            "a scene every 20 ms"
        );
        let Out::Message { json: missed, .. } = &next[0] else { panic!() };
        assert_eq!(missed["missed"], true);
        // A late command for a cycle already judged sends nothing.
        assert!(live.on(&Tapped::Command(command(1)), NOW).is_empty());
    }

    #[test]
    fn a_batch_read_topic_by_topic_is_taken_in_the_loops_order() {
        // Frames 0 and 1, then command 0: as a tap returns them. Cycle 0 was answered.
        let mut live = Live::new(GEOMETRY);
        let c = command(0);
        let out =
            live.on_batch(vec![Tapped::Frame(frame(0)), Tapped::Frame(frame(1)), Tapped::Command(c)], NOW);
        let cycles: Vec<&Value> = out
            .iter()
            .filter_map(|o| match o {
                Out::Message { channel: 2, json, .. } => Some(json),
                _ => None,
            })
            .collect();
        assert_eq!(cycles.len(), 1, "{out:?}");
        assert_eq!((cycles[0]["cycle"].as_u64(), &cycles[0]["missed"]), (Some(0), &Value::Bool(false)));
    }

    #[test]
    fn the_end_of_run_draws_nothing_and_a_restarted_plant_never_sends_time_back() {
        let mut live = Live::new(GEOMETRY);
        live.on(&Tapped::Frame(frame(500)), NOW);
        let end = SensorFrame { flags: FrameFlags::END_OF_RUN, robot: [0.0; 6], ..frame(501) };
        let out = live.on(&Tapped::Frame(end), NOW + 1_000_000);
        assert!(out.iter().all(|o| matches!(o, Out::Message { channel: 2, .. })), "{out:?}");
        // A plant restarted in epoch 2 from time 0, seen a moment later: its stamps go on.
        let mut live = Live::new(GEOMETRY);
        live.on(&Tapped::Frame(frame(500)), NOW);
        let restarted = SensorFrame { epoch: 2, ..frame(0) };
        let out = live.on(&Tapped::Frame(restarted), NOW + 1_000);
        assert_eq!(channels(&out)[1..], [(0, NOW + 1_000), (1, NOW + 1_000)]);
    }

    #[test]
    fn the_scene_shows_the_estimate_and_its_ellipse_while_the_track_is_current() {
        let mut live = Live::new(GEOMETRY);
        let mut e = ObstacleEstimate { epoch: 1, state: [3.0, 0.0, 4.0, 0.0], ..Default::default() };
        e.status = omnifuzz_common::messages::TrackStatus::Tracking.to_wire();
        e.covariance[0] = 1e-2;
        e.covariance[10] = 1e-2;
        live.on(&Tapped::Estimate(e), NOW);
        let out = live.on(&Tapped::Frame(frame(3)), NOW);
        let Out::Message { json: scene, .. } = &out[1] else { panic!() };
        let by_id = |id: &str| {
            scene["entities"].as_array().unwrap().iter().find(|x| x["id"] == id).unwrap()["cylinders"]
                .as_array()
                .unwrap()
                .len()
        };
        assert_eq!(
            [by_id("robot"), by_id("estimate"), by_id("estimate_2sigma"), by_id("obstacle")],
            [1, 1, 1, 0]
        );
    }
}
