//! The launcher's random fault mix replayed in one process (`omnifuzz sim --chaos
//! --chaos-stall`): what kills and stalls do to the *robot*, in simulated time, in
//! seconds instead of a soak's minutes, and the same on every run of a seed. What the
//! *processes* do under them (restarts, shared memory, logs) only `run --chaos` shows.
//!
//! The schedule is drawn as the launcher's is ([`FaultSchedule`], seeded by the scenario's
//! seed), on simulated time instead of wall time, so it is the same fault mix, not the
//! same faults at the same instants. Each fault does to the nodes what it does to the
//! processes in a loop:
//!
//! * a **kill** (or SIGTERM) of the controller or the estimator silences it for
//!   [`RESTART_S`], the time a supervised restart takes, then a fresh node takes over (a
//!   new process remembers nothing);
//! * a kill of the **plant** restarts it with `--resume`: the world waits, and the new
//!   run's epoch resets the estimator's track and the controller;
//! * a **stall** of the controller or the estimator silences it for the stall, and the
//!   same node goes on after it; a stall of the plant is periods it skips (the world moves
//!   on, the watchdog counts them).
//!
//! Not modelled: what queues during a real stall (a resumed node here sees only what comes
//! after it), and a restarted plant's fresh watchdog.
//!
//! ```
//! use omnifuzz::sim_faults::{FaultMix, Injector};
//! let mix = FaultMix { kill_every_s: Some(4.0), stall_every_s: None };
//! let mut faults = Injector::new(mix, 7, 1000.0);
//! let kills = (0..60_000u64).filter(|&k| faults.at(k).killed.is_some()).count();
//! assert!((10..=20).contains(&kills), "about one kill every 4 s: {kills}");
//! ```

use omnifuzz_common::mode::Role;

use omnifuzz_launcher::{FaultSchedule, Injection, Kill, Stall};

/// How long a killed process is silent before its supervised restart answers again, s:
/// the degraded stretches a kill leaves in the paper plan's realtime runs (68–72 cycles at
/// 1 kHz).
pub const RESTART_S: f64 = 0.07;

/// The random faults to replay: the launcher's `--chaos` and `--chaos-stall`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultMix {
    /// A kill of a random role about every this many seconds.
    pub kill_every_s: Option<f64>,
    /// A stall (10 ms – 2 s) of a random role about every this many seconds.
    pub stall_every_s: Option<f64>,
}

/// What the faults of one cycle do.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleFaults {
    /// The role killed this cycle, if any (the last, if two came due at once).
    pub killed: Option<Role>,
    /// Periods the plant skips before this cycle's frame (a plant stall).
    pub plant_skips: u64,
    /// The plant was restarted: the estimator and the controller start over.
    pub plant_restarted: bool,
    /// A fresh controller node takes over from this cycle.
    pub fresh_controller: bool,
    /// A fresh estimator node takes over from this cycle.
    pub fresh_estimator: bool,
    /// The controller runs this cycle.
    pub controller_up: bool,
    /// The estimator runs this cycle.
    pub estimator_up: bool,
}

/// A silenced node: silent before cycle `until`, then fresh (killed) or the same (stalled).
#[derive(Debug, Clone, Copy, Default)]
struct Silence {
    until: u64,
    fresh: bool,
}

impl Silence {
    fn kill(&mut self, k: u64, cycles: u64) {
        self.until = self.until.max(k + cycles);
        self.fresh = true;
    }

    fn stall(&mut self, k: u64, cycles: u64) {
        self.until = self.until.max(k + cycles);
    }

    /// Whether the node runs at cycle `k`, and whether it is a fresh one from now.
    fn at(&mut self, k: u64) -> (bool, bool) {
        let up = k >= self.until;
        let fresh = up && std::mem::take(&mut self.fresh);
        (up, fresh)
    }
}

/// The faults of a run, cycle by cycle (see the module docs).
#[derive(Debug, Clone)]
pub struct Injector {
    schedule: FaultSchedule,
    rate_hz: f64,
    controller: Silence,
    estimator: Silence,
    kills: u64,
    stalls: u64,
}

impl Injector {
    /// The faults of `mix` for a loop at `rate_hz`, seeded by `seed` as the launcher's are.
    pub fn new(mix: FaultMix, seed: u64, rate_hz: f64) -> Injector {
        Injector {
            schedule: FaultSchedule::new(Vec::new(), Vec::new(), mix.kill_every_s, mix.stall_every_s, seed),
            rate_hz,
            controller: Silence::default(),
            estimator: Silence::default(),
            kills: 0,
            stalls: 0,
        }
    }

    fn cycles(&self, s: f64) -> u64 {
        (s * self.rate_hz).round() as u64
    }

    /// The faults at cycle `k` (call once per cycle, in order).
    pub fn at(&mut self, k: u64) -> CycleFaults {
        let mut f = CycleFaults::default();
        for i in self.schedule.due(k as f64 / self.rate_hz) {
            match i {
                Injection::Kill(Kill { role, .. }) | Injection::Term(Kill { role, .. }) => {
                    self.kills += 1;
                    f.killed = Some(role);
                    let restart = self.cycles(RESTART_S);
                    match role {
                        Role::Plant => f.plant_restarted = true,
                        Role::Estimator => self.estimator.kill(k, restart),
                        Role::Controller => self.controller.kill(k, restart),
                    }
                }
                Injection::Stall(Stall { role, for_s, .. }) => {
                    self.stalls += 1;
                    let n = self.cycles(for_s);
                    match role {
                        Role::Plant => f.plant_skips += n,
                        Role::Estimator => self.estimator.stall(k, n),
                        Role::Controller => self.controller.stall(k, n),
                    }
                }
            }
        }
        (f.controller_up, f.fresh_controller) = self.controller.at(k);
        (f.estimator_up, f.fresh_estimator) = self.estimator.at(k);
        f
    }

    /// Kills and stalls so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.kills, self.stalls)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_killed_node_is_silent_for_the_restart_then_fresh_and_a_stalled_one_comes_back_as_it_was() {
        let mut c = Silence::default();
        c.kill(100, 70);
        assert_eq!(c.at(100), (false, false));
        assert_eq!(c.at(169), (false, false));
        assert_eq!(c.at(170), (true, true), "fresh once");
        assert_eq!(c.at(171), (true, false));
        c.stall(200, 500);
        assert_eq!(c.at(699), (false, false));
        assert_eq!(c.at(700), (true, false), "the same node");
        // A stall of a killed node's successor-to-be extends the silence, still fresh after.
        c.kill(800, 70);
        c.stall(850, 100);
        assert_eq!(c.at(900), (false, false));
        assert_eq!(c.at(950), (true, true));
    }

    #[test]
    fn the_mix_is_the_launchers_schedule_and_repeats_with_its_seed() {
        let mix = FaultMix { kill_every_s: Some(4.0), stall_every_s: Some(7.0) };
        let run = |seed| {
            let mut f = Injector::new(mix, seed, 1000.0);
            let v: Vec<_> = (0..600_000u64)
                .map(|k| f.at(k))
                .filter(|c| {
                    *c != CycleFaults { controller_up: true, estimator_up: true, ..Default::default() }
                })
                .collect();
            (v, f.counts())
        };
        let (a, counts) = run(4);
        assert_eq!(run(4).0, a);
        assert_ne!(run(5).0, a);
        // About 150 kills and 86 stalls in 10 minutes, as `run --chaos 4 --chaos-stall 7`.
        assert!((120..=180).contains(&counts.0) && (65..=110).contains(&counts.1), "{counts:?}");
        let plant = a.iter().filter(|c| c.plant_restarted).count();
        let skips: u64 = a.iter().map(|c| c.plant_skips).sum();
        assert!(plant > 20 && skips > 1000, "{plant} {skips}");
        // Every kill of the controller or estimator ends in exactly one fresh node.
        let fresh = a.iter().filter(|c| c.fresh_controller || c.fresh_estimator).count();
        let killed =
            a.iter().filter(|c| matches!(c.killed, Some(Role::Controller | Role::Estimator))).count();
        assert!(fresh <= killed && fresh + 5 >= killed, "{fresh} of {killed}");
    }
}

#[cfg(test)]
mod soak_tests {
    use std::ops::ControlFlow;

    use omnifuzz_common::record::Outcome;

    use super::*;
    use crate::sim::{SimOptions, run_into};
    use omnifuzz_launcher::summary::{Summary, SummaryBuilder};

    /// The soak's faults of docs/running.md (`--chaos 4 --chaos-stall 7`) on the built-in `soak` for
    /// its 10 minutes, in this process.
    fn soak(guarded: bool, seed: u64) -> Summary {
        let mut s = omnifuzz_launcher::catalog::load_scenario("soak", Some(seed)).unwrap();
        if !guarded {
            // The fuzzy law alone (ablation step 7) and a safe stop that brakes.
            let c = &mut s.controller;
            (c.guard, c.clear_route_m, c.remember_lost_s, s.watchdog.evade) =
                (None, f64::INFINITY, 0.0, false);
        }
        let mix = FaultMix { kill_every_s: Some(4.0), stall_every_s: Some(7.0) };
        let o = SimOptions { duration_s: Some(600.0), faults: Some(mix), ..Default::default() };
        let mut summary = SummaryBuilder::new(&s);
        let outcome = run_into(&s, o, &mut summary, |_| ControlFlow::Continue(())).unwrap();
        assert_eq!(outcome, Outcome::Stopped);
        summary.finish(outcome)
    }

    #[test]
    fn the_soak_meets_the_sentry_a_hundred_times_under_faults_and_never_touches_it() {
        let runs = [(4, soak(true, 4)), (5, soak(true, 5))];
        for (seed, run) in &runs {
            assert_eq!(run.collisions, 0, "seed {seed}: min clearance {}", run.min_clearance_m);
            assert!(run.encounters >= 100, "seed {seed}: {} encounters", run.encounters);
            assert!(run.legs.len() >= 15, "seed {seed}: the patrol goes on: {} legs", run.legs.len());
        }
        // The same faults with the paper's law alone and a braking safe stop: hit.
        let plain = soak(false, 4);
        assert!(
            plain.collisions > 0,
            "{} encounters, min clearance {}",
            plain.encounters,
            plain.min_clearance_m
        );
        // Faults replayed are the same faults: the run repeats exactly.
        assert_eq!(
            serde_json::to_string(&soak(true, 4)).unwrap(),
            serde_json::to_string(&runs[0].1).unwrap()
        );
    }
}
