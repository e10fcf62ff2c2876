//! The conformance rules: each check's verdict from the facts of a run ([`RunFacts`]),
//! nothing else — so each rule is tested here with facts made by hand.
//!
//! Whose view counts: a candidate controller is judged by what our plant took and
//! refused of its commands; a candidate estimator by what our controller took and refused
//! of its estimates (the plant's frames are ours and valid, so what the controller refuses
//! is the candidate's).

use omnifuzz_common::counts::ReceiverCounts;
use omnifuzz_common::mode::{Mode, Role};
use omnifuzz_common::record::Outcome;

use super::Check;
use omnifuzz_launcher::{DegradedStretch, Exit, FaultKind, LoopSummary, PerRole};

/// The checks' names (stable: scripts may look for them).
pub const ANSWERS_ONCE: &str = "answers-every-frame-once";
/// See [`valid_messages`].
pub const VALID_MESSAGES: &str = "valid-messages";
/// See [`exits_at_end_of_run`].
pub const EXITS_AT_END: &str = "exits-at-end-of-run";
/// See [`closed_loop`].
pub const CLOSED_LOOP: &str = "closed-loop-outcome";
/// See [`follows_route`].
pub const FOLLOWS_ROUTE: &str = "follows-the-route";
/// See [`ignores_forged`].
pub const IGNORES_FORGED: &str = "ignores-forged-traffic";
/// See [`meets_deadline`].
pub const MEETS_DEADLINE: &str = "meets-the-deadline";
/// See [`follows_plant_restart`].
pub const FOLLOWS_RESTART: &str = "follows-plant-restart";
/// See [`exits_on_sigterm`].
pub const EXITS_ON_SIGTERM: &str = "exits-on-sigterm";
/// See [`restarts_after_sigkill`].
pub const RESTARTS_AFTER_SIGKILL: &str = "restarts-after-sigkill";

/// How a clean end of run reads in `exits` (the launcher's words for exit code 0).
fn clean_exit() -> String {
    Exit::Code(0).to_string()
}

/// How long a process may take to exit after SIGTERM, s (the launcher's own grace).
pub const SIGTERM_GRACE_S: f64 = 3.0;
/// The most deadline misses a followed plant restart may cost, % of ticks.
pub const RESTART_MISS_PCT: f64 = 10.0;
/// How long a stretch the end of the run cuts off may have lasted and still not count as
/// unrecovered, s ([`DegradedStretch::outlasted`]): a missed last tick, or the last few
/// lost to a stall of the machine, are deadline misses; a loop silent for longer at the
/// end is not given the benefit. Every fault the battery injects is far more than this
/// before the end of its run.
pub const CUT_OFF_ALLOWANCE_S: f64 = 0.1;

/// What the checks read of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunFacts {
    /// How it ended.
    pub outcome: Outcome,
    /// Least clearance, m.
    pub min_clearance_m: f64,
    /// Plant ticks.
    pub ticks: u64,
    /// Ticks without their command.
    pub deadline_misses: u64,
    /// Commands after their deadline (or, in lockstep, a second answer to a frame).
    pub late_commands: u64,
    /// What each process counted of its input (None: not reported).
    pub counts: PerRole<Option<ReceiverCounts>>,
    /// How each process's last incarnation ended.
    pub exits: PerRole<String>,
    /// The launcher's record: when (s), whom, what, detail.
    pub events: Vec<(f64, Role, FaultKind, String)>,
    /// Degraded stretches the loop never recovered from: still degraded when the run
    /// ended, after more than [`CUT_OFF_ALLOWANCE_S`].
    pub unrecovered: usize,
    /// Messages a rogue forged.
    pub forged: u64,
    /// Per role, the p50 and p99 of its own hop, µs (the plant's: the return hop).
    pub hop_us: PerRole<(f64, f64)>,
    /// Legs of the route reached.
    pub legs_reached: u64,
    /// Whole periods our plant's clock lost to the OS (it woke a period or more late).
    pub skipped_periods: u64,
    /// Why the machine was busy during the run, by `bench`'s measure (empty: it was not,
    /// or not measured).
    pub machine_busy: Vec<String>,
}

/// A stretch the run ended in, longer than [`CUT_OFF_ALLOWANCE_S`] at `rate_hz` (in
/// lockstep, any).
fn unrecovered(d: &DegradedStretch, rate_hz: f64, mode: Mode) -> bool {
    !d.recovered && d.outlasted((CUT_OFF_ALLOWANCE_S * rate_hz).round() as u64, mode)
}

impl RunFacts {
    /// The facts of a finished run.
    pub fn of(s: &LoopSummary) -> RunFacts {
        let us = |l: &omnifuzz_common::latency::LatencyStats| (l.p50_ns as f64 / 1e3, l.p99_ns as f64 / 1e3);
        RunFacts {
            outcome: s.sim.outcome,
            min_clearance_m: s.sim.min_clearance_m,
            ticks: s.ticks,
            deadline_misses: s.deadline_misses,
            late_commands: s.late_commands,
            counts: s.counts.clone(),
            exits: s.exits.clone(),
            events: s.faults.events.iter().map(|e| (e.t_s, e.role, e.event, e.detail.clone())).collect(),
            unrecovered: s.faults.stretches.iter().filter(|d| unrecovered(d, s.sim.rate_hz, s.mode)).count(),
            forged: s.forged.map_or(0, |f| f.frames + f.estimates + f.commands),
            legs_reached: s.sim.legs.iter().filter(|l| l.reached_s.is_some()).count() as u64,
            skipped_periods: s.skipped_periods,
            machine_busy: s.conditions.as_ref().map_or_else(Vec::new, |c| c.notes.clone()),
            hop_us: PerRole {
                plant: us(&s.timing.return_hop),
                estimator: us(&s.timing.estimator_hop),
                controller: us(&s.timing.controller_hop),
            },
        }
    }

    fn miss_pct(&self) -> f64 {
        if self.ticks == 0 { 100.0 } else { 100.0 * self.deadline_misses as f64 / self.ticks as f64 }
    }

    /// The first `kind` event of `role` at or after `after_s`.
    fn event(&self, role: Role, kind: FaultKind, after_s: f64) -> Option<&(f64, Role, FaultKind, String)> {
        self.events.iter().find(|e| e.1 == role && e.2 == kind && e.0 >= after_s)
    }
}

/// Who receives what `role` sends.
fn receiver_of(role: Role) -> Role {
    match role {
        Role::Controller => Role::Plant,
        Role::Estimator => Role::Controller,
        Role::Plant => Role::Estimator,
    }
}

/// What the receiver of the candidate's messages counted.
fn receiver_counts(role: Role, f: &RunFacts) -> Result<ReceiverCounts, String> {
    let r = receiver_of(role);
    f.counts[r].ok_or_else(|| format!("the {r} reported no counts (did it die?)"))
}

/// Answers each frame exactly once, for its epoch and cycle (lockstep run).
pub fn answers_once(role: Role, f: &RunFacts) -> Check {
    let name = ANSWERS_ONCE;
    let c = match receiver_counts(role, f) {
        Ok(c) => c,
        Err(why) => return Check::fail(name, why),
    };
    // Rejected for their place in the stream: a repeated or old cycle, another epoch.
    let misplaced = c.rejected.saturating_sub(c.foreign + c.malformed);
    let r = receiver_of(role);
    let mut wrong = Vec::new();
    if misplaced > 0 {
        wrong.push(format!(
            "the {r} refused {misplaced} for their epoch or cycle (repeated, old or of another run)"
        ));
    }
    if role == Role::Controller && f.late_commands > 0 {
        wrong.push(format!("{} came after the frame was answered", f.late_commands));
    }
    if role == Role::Controller && f.deadline_misses > 0 {
        wrong.push(format!("{} frames got no answer", f.deadline_misses));
    }
    if role == Role::Estimator && c.degraded > 0 {
        wrong.push(format!("{} frames got no estimate (the controller answered them without)", c.degraded));
    }
    if wrong.is_empty() {
        Check::pass(name, format!("{} frames, each answered once", f.ticks))
    } else {
        Check::fail(name, format!("of {} frames: {}", f.ticks, wrong.join("; ")))
    }
}

/// Sends only well-formed messages: the version, finite values, magnitudes in range.
/// Judged over `runs` (each run's receiver counts).
pub fn valid_messages<'a>(role: Role, runs: impl IntoIterator<Item = &'a RunFacts>) -> Check {
    let name = VALID_MESSAGES;
    let (mut malformed, mut misstamped) = (0, 0);
    for f in runs {
        match receiver_counts(role, f) {
            Ok(c) => malformed += c.malformed,
            Err(why) => return Check::fail(name, why),
        }
        // The battery runs on one host: every stamp is of one clock, and the other roles
        // are ours, so a command whose stamps are out of order carries the candidate's.
        misstamped += f.counts.plant.map_or(0, |c| c.misstamped);
    }
    Check::of(
        name,
        malformed == 0 && misstamped == 0,
        format!(
            "the {} refused {malformed} as malformed (wrong version, NaN or infinite, beyond 1e6); {misstamped} commands reached the plant with a timestamp 0 or out of order (docs/protocol.md, WheelCommand)",
            receiver_of(role)
        ),
    )
}

/// Exits 0 by itself after the plant's end of run.
pub fn exits_at_end_of_run(role: Role, f: &RunFacts) -> Check {
    let exit = &f.exits[role];
    Check::of(EXITS_AT_END, *exit == clean_exit(), format!("after the end of run: {exit}"))
}

/// Reaches the target of the scenario without coming nearer the obstacle than `min_m` —
/// and, for a candidate estimator, by its estimates (`tracking`): our controller dodges
/// even an estimator that never tracks, by its own caution, so the outcome alone would
/// pass one that says "uninitialized" for ever.
pub fn closed_loop(f: &RunFacts, min_m: f64, tracking: Option<&Tracking>) -> Check {
    let reached = f.outcome == Outcome::Reached && f.min_clearance_m >= min_m;
    let mut why =
        format!("{}, min clearance {:.3} m (at least {min_m} m asked)", f.outcome.name(), f.min_clearance_m);
    let tracked = tracking.is_none_or(|t| {
        why += &format!("; {}", t.describe());
        t.passes()
    });
    Check::of(CLOSED_LOOP, reached && tracked, why)
}

/// How an estimator tracked the obstacle over a run, from its log: the share of cycles it
/// had a track (tracking or coasting), and how far its estimate was from the true obstacle
/// while it was tracking.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tracking {
    /// Cycles logged.
    pub cycles: u64,
    /// Cycles with a track (tracking or coasting).
    pub tracked: u64,
    /// Cycles tracking (the measurement fused).
    pub fused: u64,
    /// The 95th percentile of the position error while it had a track, m (NaN without).
    pub p95_error_m: f64,
}

impl Tracking {
    /// The least share of cycles with a track (ours: all but the first few on case A).
    pub const MIN_TRACKED: f64 = 0.5;
    /// The least share of cycles tracking, the measurement fused (ours: 99.9 % on case A).
    pub const MIN_FUSED: f64 = 0.25;
    /// The largest 95th-percentile position error while tracking, m (ours: about 0.01 m
    /// on case A).
    pub const MAX_P95_ERROR_M: f64 = 0.3;

    /// From the rows of a run's `trajectory.csv`.
    pub fn of(rows: impl IntoIterator<Item = omnifuzz_common::record::CycleRow>) -> Tracking {
        use omnifuzz_common::messages::TrackStatus;
        let (mut cycles, mut tracked, mut fused, mut errors) = (0, 0, 0, Vec::new());
        for r in rows {
            cycles += 1;
            if r.est_status == TrackStatus::Tracking {
                fused += 1;
            }
            // Coasting is judged as tracking is: an estimator saying "coasting" with any
            // numbers must not pass where one saying "tracking" would not.
            if matches!(r.est_status, TrackStatus::Tracking | TrackStatus::Coasting) {
                tracked += 1;
                let e = (r.estimate.x - r.obstacle[0]).hypot(r.estimate.y - r.obstacle[1]);
                // A NaN estimate while "tracking" is as far off as can be.
                errors.push(if e.is_nan() { f64::INFINITY } else { e });
            }
        }
        errors.sort_by(f64::total_cmp);
        let p95_error_m = match errors.len() {
            0 => f64::NAN,
            n => errors[(n * 95 / 100).min(n - 1)],
        };
        Tracking { cycles, tracked, fused, p95_error_m }
    }

    fn share(&self) -> f64 {
        self.tracked as f64 / self.cycles.max(1) as f64
    }

    /// Whether the estimator tracked well enough for its closed loop to count as its own.
    pub fn passes(&self) -> bool {
        self.share() >= Self::MIN_TRACKED
            && self.fused as f64 >= Self::MIN_FUSED * self.cycles as f64
            && self.p95_error_m <= Self::MAX_P95_ERROR_M
    }

    fn describe(&self) -> String {
        format!(
            "a track in {:.0} % of the cycles, fused in {:.0} % (at least {:.0} % and {:.0} % asked), 95 % of its estimates within {:.3} m of the obstacle (at most {} m asked)",
            100.0 * self.share(),
            100.0 * self.fused as f64 / self.cycles.max(1) as f64,
            100.0 * Self::MIN_TRACKED,
            100.0 * Self::MIN_FUSED,
            self.p95_error_m,
            Self::MAX_P95_ERROR_M
        )
    }
}

/// Drives a route of `legs` legs to its end: each frame names its waypoint, and a
/// controller that steers to the scenario's target instead never gets past the first.
pub fn follows_route(f: &RunFacts, legs: u64) -> Check {
    Check::of(
        FOLLOWS_ROUTE,
        f.outcome == Outcome::Reached && f.legs_reached == legs,
        format!("{} of {legs} waypoints reached, {}", f.legs_reached, f.outcome.name()),
    )
}

/// The run with a rogue forging every kind of message is the clean run, row by row: the
/// candidate believed none of it. `clean_rows`, `forged_rows`: each run's [`super::trajectory`].
pub fn ignores_forged(
    clean: &RunFacts,
    forged: &RunFacts,
    clean_rows: &[[f64; 6]],
    forged_rows: &[[f64; 6]],
) -> Check {
    let name = IGNORES_FORGED;
    if forged.forged == 0 {
        return Check::fail(name, "the rogue forged nothing: the check did not run");
    }
    let first_difference = clean_rows.iter().zip(forged_rows).position(|(a, b)| a != b);
    match first_difference {
        None if clean_rows.len() == forged_rows.len() && clean.outcome == forged.outcome => Check::pass(
            name,
            format!(
                "{} forged messages; the run is the clean one, all {} rows",
                forged.forged,
                clean_rows.len()
            ),
        ),
        None => Check::fail(
            name,
            format!(
                "with {} forged messages the run ended otherwise: {} after {} rows, clean: {} after {}",
                forged.forged,
                forged.outcome.name(),
                forged_rows.len(),
                clean.outcome.name(),
                clean_rows.len()
            ),
        ),
        Some(k) => Check::fail(
            name,
            format!("with {} forged messages the run departs from the clean one at cycle {k}", forged.forged),
        ),
    }
}

/// Answers within the deadline at the scenario's rate (realtime run): at most `max_pct`
/// of the ticks missed; the candidate's own hop reported.
pub fn meets_deadline(role: Role, f: &RunFacts, max_pct: f64) -> Check {
    let (p50, p99) = f.hop_us[role];
    Check::in_time(
        MEETS_DEADLINE,
        f.ticks > 0 && f.miss_pct() <= max_pct,
        format!(
            "{} of {} ticks missed ({:.3} %, at most {max_pct} %); {role} hop p50 {p50:.1} µs, p99 {p99:.1} µs",
            f.deadline_misses,
            f.ticks,
            f.miss_pct()
        ),
    )
}

/// How many runs a trial may take: one in which a check failed on time alone
/// ([`Check::timed`]) while the machine disturbed it ([`disturbed_by_machine`]) is run
/// again, up to this many in all ([`attempt`]).
pub const ATTEMPTS: usize = 3;

/// Why a realtime run cannot judge time (a deadline, a recovery, an exit), if it cannot: the machine was busy by
/// `bench`'s measure (other processes' CPU, steal), or our own plant — a few hundred ns of
/// work a tick — lost more whole periods to the OS than the candidate may miss ticks. On
/// a shared VM either happens for seconds at a time; a deadline measured then judges the
/// machine, not the candidate. A candidate that starves the plant itself (it shares its
/// CPU) disturbs every attempt, and still fails on the last.
pub fn disturbed_by_machine(f: &RunFacts, max_pct: f64) -> Option<String> {
    machine_disturbance(&f.machine_busy, f.ticks, f.skipped_periods, max_pct)
}

/// [`disturbed_by_machine`] on the numbers: `busy` is `bench`'s notes on the run, and a
/// run of `ticks` whose plant skipped `skipped` periods allows `max_pct` % of misses. The
/// one rule `omnifuzz conformance` and test plans judge a miss rate's evidence by.
pub fn machine_disturbance(busy: &[String], ticks: u64, skipped: u64, max_pct: f64) -> Option<String> {
    let mut why = busy.to_vec();
    let lost_pct = 100.0 * skipped as f64 / (ticks + skipped).max(1) as f64;
    if lost_pct > max_pct {
        why.push(format!(
            "our plant lost {skipped} whole periods to the OS ({lost_pct:.2} %, more than the {max_pct} % a candidate may miss)"
        ));
    }
    (!why.is_empty()).then(|| why.join("; "))
}

/// The checks of attempt `attempt` (from 1) at `trial`, or, when one failed on time alone
/// ([`Check::timed`]) on a run the machine disturbed and attempts remain, why the trial
/// must be run again. `earlier` are the reasons the attempts before were run again: every
/// check of the trial names them. Disturbed to the last attempt, a timed fail is
/// [`Inconclusive`](super::Verdict::Inconclusive): no evidence either way, and not a pass.
/// A fail on what the candidate did stands on any run.
pub fn attempt(
    trial: &str,
    mut checks: Vec<Check>,
    f: &RunFacts,
    max_pct: f64,
    attempt: usize,
    earlier: &[String],
) -> Result<Vec<Check>, String> {
    use super::Verdict::{Fail, Inconclusive};
    let late: Vec<&Check> = checks.iter().filter(|c| c.verdict == Fail && c.timed).collect();
    let disturbed = if late.is_empty() { None } else { disturbed_by_machine(f, max_pct) };
    if let Some(why) = &disturbed
        && attempt < ATTEMPTS
    {
        let what: Vec<String> = match late[..] {
            [one] => vec![one.reason.clone()],
            _ => late.iter().map(|c| format!("{}: {}", c.name, c.reason)).collect(),
        };
        return Err(format!("{}; the machine disturbed the run: {why}", what.join("; ")));
    }
    for c in &mut checks {
        for (k, e) in earlier.iter().enumerate() {
            c.reason += &format!("\n({trial} run {} of {ATTEMPTS} was run again: {e})", k + 1);
        }
        if c.verdict == Fail
            && c.timed
            && let Some(why) = &disturbed
        {
            c.verdict = Inconclusive;
            c.reason += &format!("\n(this run too was disturbed: {why})");
        }
    }
    Ok(checks)
}

/// Follows a restarted plant (a new epoch, a new publisher) and keeps answering.
pub fn follows_plant_restart(role: Role, f: &RunFacts) -> Check {
    let name = FOLLOWS_RESTART;
    let Some(killed) = f.event(Role::Plant, FaultKind::Killed, 0.0) else {
        return Check::fail(name, "the plant was not killed: the check did not run");
    };
    if f.event(Role::Plant, FaultKind::Restarted, killed.0).is_none() {
        return Check::fail(name, "the plant was not restarted");
    }
    if let Some(d) = f.event(role, FaultKind::Died, 0.0) {
        return Check::fail(name, format!("the {role} died at {:.2} s ({})", d.0, d.3));
    }
    // One that exited 0 with the dead plant and was brought back did not follow it.
    if let Some(r) = f.event(role, FaultKind::Restarted, 0.0) {
        return Check::fail(name, format!("the {role} had to be started again at {:.2} s", r.0));
    }
    Check::in_time(
        name,
        f.miss_pct() <= RESTART_MISS_PCT && f.unrecovered == 0,
        format!(
            "{:.2} % of {} ticks missed across the restart (at most {RESTART_MISS_PCT} %), {} degraded stretch(es) not recovered",
            f.miss_pct(),
            f.ticks,
            f.unrecovered
        ),
    )
}

/// Exits 128 + 15 within [`SIGTERM_GRACE_S`] of a SIGTERM.
pub fn exits_on_sigterm(role: Role, f: &RunFacts) -> Check {
    let name = EXITS_ON_SIGTERM;
    let Some(term) = f.event(role, FaultKind::Terminated, 0.0) else {
        return Check::fail(name, "no SIGTERM was sent: the check did not run");
    };
    match f.event(role, FaultKind::Died, term.0) {
        Some(d) => {
            let took = d.0 - term.0;
            let reason =
                format!("{} {:.2} s after SIGTERM (128 + 15 within {SIGTERM_GRACE_S} s asked)", d.3, took);
            // Killed by the SIGKILL a second after the grace is no slow exit but none.
            if d.3 == Exit::Code(128 + 15).to_string() {
                Check::in_time(name, took <= SIGTERM_GRACE_S, reason)
            } else {
                Check::fail(name, reason)
            }
        }
        None => Check::fail(name, "it did not exit after SIGTERM"),
    }
}

/// Comes back after a SIGKILL (a restart cleans up what the dead one left) and the loop
/// recovers; it ends cleanly at the end of run.
pub fn restarts_after_sigkill(role: Role, f: &RunFacts) -> Check {
    let name = RESTARTS_AFTER_SIGKILL;
    let Some(kill) = f.event(role, FaultKind::Killed, 0.0) else {
        return Check::fail(name, "it was not killed: the check did not run");
    };
    let restarted = f.event(role, FaultKind::Restarted, kill.0).is_some();
    let ended = f.exits[role] == clean_exit();
    // Restarted and ended cleanly, the recovery is a matter of time: a restart's start-up
    // is what a busy machine slows most.
    let reason = format!(
        "{}; {} degraded stretch(es) not recovered; its last start ended: {}",
        if restarted { "restarted after the SIGKILL" } else { "not restarted after the SIGKILL" },
        f.unrecovered,
        f.exits[role]
    );
    if restarted && ended {
        Check::in_time(name, f.unrecovered == 0, reason)
    } else {
        Check::fail(name, reason)
    }
}

#[cfg(test)]
mod tests {
    use super::super::Verdict;
    use super::*;

    #[test]
    fn an_estimator_that_never_tracks_fails_the_closed_loop_though_the_robot_got_through() {
        use omnifuzz_common::messages::TrackStatus;
        use omnifuzz_common::record::CycleRow;
        let row = |status, err: f64| {
            let mut r = CycleRow { est_status: status, obstacle: [5.0, 5.0], ..Default::default() };
            (r.estimate.x, r.estimate.y) = (5.0 + err, 5.0);
            r
        };
        let f = clean();
        let ours = Tracking::of(
            (0..1000)
                .map(|i| row(if i < 5 { TrackStatus::Uninitialized } else { TrackStatus::Tracking }, 0.01)),
        );
        assert_eq!(closed_loop(&f, 0.5, Some(&ours)).verdict, Verdict::Pass);
        // On main: passed, 0.76 m clearance on case A, never a track.
        let never = Tracking::of((0..1000).map(|_| row(TrackStatus::Uninitialized, f64::NAN)));
        let c = closed_loop(&f, 0.5, Some(&never));
        assert_eq!(c.verdict, Verdict::Fail, "{}", c.reason);
        let wrong = Tracking::of((0..1000).map(|_| row(TrackStatus::Tracking, 2.0)));
        assert_eq!(closed_loop(&f, 0.5, Some(&wrong)).verdict, Verdict::Fail);
        // "Coasting" with any numbers, "tracking" now and then where it is easy.
        let coasting = Tracking::of((0..1000).map(|i| {
            if i % 10 == 0 {
                row(TrackStatus::Tracking, 0.01)
            } else {
                row(TrackStatus::Coasting, 0.01 * (i % 7) as f64)
            }
        }));
        assert_eq!(closed_loop(&f, 0.5, Some(&coasting)).verdict, Verdict::Fail, "fused in 10 % only");
        let far = Tracking::of((0..1000).map(|i| {
            row(
                if i % 2 == 0 { TrackStatus::Tracking } else { TrackStatus::Coasting },
                if i % 2 == 0 { 0.01 } else { 3.0 },
            )
        }));
        assert_eq!(closed_loop(&f, 0.5, Some(&far)).verdict, Verdict::Fail, "coasting far off");
        assert_eq!(
            closed_loop(&f, 0.5, None).verdict,
            Verdict::Pass,
            "a controller is judged by the outcome"
        );
    }

    #[test]
    fn a_command_whose_stamps_are_out_of_order_is_not_a_valid_message() {
        let mut f = clean();
        assert_eq!(valid_messages(Role::Controller, [&f]).verdict, Verdict::Pass);
        f.counts.plant = Some(ReceiverCounts { misstamped: 3, ..f.counts.plant.unwrap() });
        for role in [Role::Controller, Role::Estimator] {
            let c = valid_messages(role, [&f]);
            assert_eq!(c.verdict, Verdict::Fail, "{role}: {}", c.reason);
        }
    }

    fn clean() -> RunFacts {
        let counts = ReceiverCounts { processed: 1000, ..Default::default() };
        RunFacts {
            outcome: Outcome::Reached,
            min_clearance_m: 0.8,
            ticks: 1000,
            deadline_misses: 0,
            late_commands: 0,
            counts: PerRole::from_fn(|_| Some(counts)),
            exits: PerRole::from_fn(|_| "exit code 0".to_string()),
            events: Vec::new(),
            unrecovered: 0,
            forged: 0,
            hop_us: PerRole::from_fn(|_| (20.0, 60.0)),
            legs_reached: 1,
            skipped_periods: 0,
            machine_busy: Vec::new(),
        }
    }

    #[test]
    fn a_stretch_the_run_ends_in_is_unrecovered_only_past_the_cut_off_allowance() {
        let d = |cycles, recovered| DegradedStretch::held(7000, cycles, recovered);
        let rt = Mode::Realtime;
        // A missed last tick at 1 kHz; the loop dead for the last 2.5 s; a slow recovery.
        assert!(!unrecovered(&d(1, false), 1000.0, rt));
        assert!(unrecovered(&d(2500, false), 1000.0, rt));
        assert!(!unrecovered(&d(2500, true), 1000.0, rt));
        // The allowance is time: 30 cycles are 0.12 s at 250 Hz.
        assert!(unrecovered(&d(30, false), 250.0, rt));
        assert!(!unrecovered(&d(25, false), 250.0, rt));
        // In lockstep nothing misses a deadline: no allowance.
        assert!(unrecovered(&d(1, false), 1000.0, Mode::Lockstep));
    }

    /// [`attempt`] of the realtime trial's deadline alone.
    fn deadline(f: &RunFacts, attempt_no: usize, earlier: &[String]) -> Result<Check, String> {
        let checks = vec![meets_deadline(Role::Controller, f, 1.0)];
        attempt("realtime", checks, f, 1.0, attempt_no, earlier).map(|mut c| c.remove(0))
    }

    #[test]
    fn a_deadline_missed_on_a_disturbed_run_is_run_again_and_only_then() {
        let slow = RunFacts { deadline_misses: 30, ..clean() };
        // Missed on a quiet machine: the candidate's own doing, judged at once.
        let judged = deadline(&slow, 1, &[]).unwrap();
        assert_eq!(judged.verdict, Verdict::Fail);
        // Our plant lost 2 % of its periods: the run judges the machine, run it again.
        let stalled = RunFacts { skipped_periods: 21, ..slow.clone() };
        let why = deadline(&stalled, 1, &[]).unwrap_err();
        assert!(why.contains("30 of 1000 ticks missed") && why.contains("lost 21 whole periods"), "{why}");
        // So is one the machine's other tenants were busy in.
        let busy =
            RunFacts { machine_busy: vec!["the hypervisor stole 9% of the CPU time".into()], ..slow.clone() };
        assert!(deadline(&busy, 2, &[]).unwrap_err().contains("stole 9%"));
        // Disturbed to the last run: no verdict, and the reason says why, run by run.
        let earlier = [why.clone(), why];
        let last = deadline(&stalled, ATTEMPTS, &earlier).unwrap();
        assert_eq!(last.verdict, Verdict::Inconclusive);
        assert!(
            last.reason.contains("realtime run 2 of 3 was run again") && last.reason.contains("this run too")
        );
        // A last run on a quiet machine is judged, whatever came before.
        let quiet = deadline(&slow, ATTEMPTS, &earlier).unwrap();
        assert_eq!(quiet.verdict, Verdict::Fail);
        assert!(
            quiet.reason.contains("realtime run 1 of 3 was run again")
                && !quiet.reason.contains("this run too")
        );
        // A disturbed run that met the deadline anyway passes: nothing to run again.
        let met = RunFacts { deadline_misses: 5, ..stalled };
        assert_eq!(deadline(&met, 1, &[]).unwrap().verdict, Verdict::Pass);
        // Periods lost within the allowance are no disturbance.
        assert_eq!(disturbed_by_machine(&RunFacts { skipped_periods: 10, ..clean() }, 1.0), None);
    }

    #[test]
    fn on_a_disturbed_run_only_what_took_too_long_is_judged_again_never_what_was_done() {
        let c = Role::Controller;
        let signals = |f: &RunFacts, k| {
            let checks = vec![exits_on_sigterm(c, f), restarts_after_sigkill(c, f)];
            attempt("signals", checks, f, 1.0, k, &[])
        };
        let mut f = RunFacts { skipped_periods: 50, ..clean() };
        f.events.push((1.5, c, FaultKind::Terminated, "SIGTERM".into()));
        f.events.push((5.5, c, FaultKind::Died, "killed by signal 9".into()));
        f.events.push((5.5, c, FaultKind::Killed, "SIGKILL".into()));
        f.events.push((6.0, c, FaultKind::Restarted, "pid 8".into()));
        // SIGTERM ignored (the SIGKILL ended it), the restart recovered: a fail on a
        // disturbed run as on a quiet one, at the first attempt.
        let v = |r: Result<Vec<Check>, String>| r.unwrap().iter().map(|c| c.verdict).collect::<Vec<_>>();
        assert_eq!(v(signals(&f, 1)), [Verdict::Fail, Verdict::Pass]);
        // The restart not recovered by the end of a disturbed run: its start-up, slowed,
        // is judged again, and at the last attempt is no verdict; the ignored SIGTERM
        // still fails.
        let slow = RunFacts { unrecovered: 1, ..f.clone() };
        assert!(signals(&slow, 1).unwrap_err().contains("not recovered"));
        assert_eq!(v(signals(&slow, ATTEMPTS)), [Verdict::Fail, Verdict::Inconclusive]);
        // On a quiet machine it fails.
        let quiet = RunFacts { skipped_periods: 0, ..slow.clone() };
        assert_eq!(v(signals(&quiet, 1)), [Verdict::Fail, Verdict::Fail]);
        // A restart that never ended cleanly fails whatever the machine did.
        let mut hung = slow;
        hung.exits.controller = "still running 3 s after the run: stopped by the launcher".into();
        assert_eq!(v(signals(&hung, ATTEMPTS)), [Verdict::Fail, Verdict::Fail]);
        // 128 + 15, but late, on a disturbed run: run again.
        f.events[1] = (4.6, c, FaultKind::Died, "stopped by signal 15".into());
        assert!(signals(&f, 2).unwrap_err().contains("3.10 s after SIGTERM"));
    }

    #[test]
    fn the_route_is_followed_only_when_every_waypoint_is_reached() {
        let all = RunFacts { legs_reached: 3, ..clean() };
        assert_eq!(follows_route(&all, 3).verdict, Verdict::Pass);
        // Stuck at the first waypoint (steering to the scenario's target): a timeout.
        let stuck = RunFacts { legs_reached: 1, outcome: Outcome::Timeout, ..clean() };
        let c = follows_route(&stuck, 3);
        assert_eq!(c.verdict, Verdict::Fail);
        assert!(c.reason.contains("1 of 3"), "{}", c.reason);
    }

    fn verdicts(f: &RunFacts) -> Vec<Verdict> {
        [Role::Controller, Role::Estimator]
            .into_iter()
            .flat_map(|r| [answers_once(r, f).verdict, valid_messages(r, [f]).verdict])
            .collect()
    }

    #[test]
    fn a_repeated_answer_fails_only_the_once_check_and_a_malformed_one_only_validity() {
        use Verdict::{Fail, Pass};
        assert_eq!(verdicts(&clean()), [Pass; 4]);
        // Each frame answered twice, in lockstep: the second comes after the first was taken.
        let twice = RunFacts { late_commands: 1000, ..clean() };
        assert_eq!(verdicts(&twice), [Fail, Pass, Pass, Pass]);
        // ... in realtime: refused for its cycle.
        let mut refused = clean();
        refused.counts.plant = Some(ReceiverCounts { rejected: 1000, ..refused.counts.plant.unwrap() });
        assert_eq!(verdicts(&refused), [Fail, Pass, Pass, Pass]);
        // NaN torques: malformed, and those frames go unanswered.
        let mut nan = clean();
        nan.counts.plant = Some(ReceiverCounts { rejected: 5, malformed: 5, ..nan.counts.plant.unwrap() });
        assert_eq!(verdicts(&nan), [Pass, Fail, Pass, Pass]);
        // What the rogue sent is not the candidate's fault.
        let mut rogue = clean();
        rogue.counts.controller =
            Some(ReceiverCounts { rejected: 40, foreign: 40, ..rogue.counts.plant.unwrap() });
        assert_eq!(verdicts(&rogue), [Pass; 4]);
        // An estimator that skips frames leaves the controller without estimates.
        let mut silent = clean();
        silent.counts.controller = Some(ReceiverCounts { degraded: 12, ..silent.counts.plant.unwrap() });
        assert_eq!(verdicts(&silent), [Pass, Pass, Fail, Pass]);
    }

    #[test]
    fn sigterm_needs_128_plus_15_in_time_and_a_kill_a_restart_and_a_clean_end() {
        let mut f = clean();
        let c = Role::Controller;
        assert_eq!(exits_on_sigterm(c, &f).verdict, Verdict::Fail, "no SIGTERM sent: not a pass");
        f.events.push((1.5, c, FaultKind::Terminated, "SIGTERM".into()));
        assert_eq!(exits_on_sigterm(c, &f).verdict, Verdict::Fail, "ignored it");
        f.events.push((1.6, c, FaultKind::Died, "killed by signal 15".into()));
        assert_eq!(exits_on_sigterm(c, &f).verdict, Verdict::Fail, "died of it: no clean stop");
        f.events[1].3 = "stopped by signal 15".into();
        assert_eq!(exits_on_sigterm(c, &f).verdict, Verdict::Pass);
        f.events[1].0 = 1.5 + SIGTERM_GRACE_S + 0.1;
        assert_eq!(exits_on_sigterm(c, &f).verdict, Verdict::Fail, "too slow");

        let mut k = clean();
        k.events.push((4.0, c, FaultKind::Killed, "SIGKILL".into()));
        assert_eq!(restarts_after_sigkill(c, &k).verdict, Verdict::Fail, "not restarted");
        k.events.push((4.5, c, FaultKind::Restarted, "pid 7".into()));
        assert_eq!(restarts_after_sigkill(c, &k).verdict, Verdict::Pass);
        k.exits.controller = "still running 3 s after the run: stopped by the launcher".into();
        assert_eq!(restarts_after_sigkill(c, &k).verdict, Verdict::Fail, "never saw the end of run");
    }

    #[test]
    fn a_plant_restart_is_followed_when_the_loop_recovers_without_the_candidate_dying() {
        let c = Role::Estimator;
        let mut f = clean();
        assert_eq!(follows_plant_restart(c, &f).verdict, Verdict::Fail, "no restart: not a pass");
        f.events.push((1.5, Role::Plant, FaultKind::Killed, "SIGKILL".into()));
        f.events.push((2.0, Role::Plant, FaultKind::Restarted, "pid 9".into()));
        assert_eq!(follows_plant_restart(c, &f).verdict, Verdict::Pass);
        // Stuck on the dead plant's epoch: every later frame missed.
        let stuck = RunFacts { deadline_misses: 600, ..f.clone() };
        assert_eq!(follows_plant_restart(c, &stuck).verdict, Verdict::Fail);
        let mut died = f.clone();
        died.events.push((2.1, c, FaultKind::Died, "exit code 1".into()));
        assert_eq!(follows_plant_restart(c, &died).verdict, Verdict::Fail);
        // Exited 0 with the dead plant and was started again by the launcher.
        let mut restarted = f.clone();
        restarted.events.push((2.0, c, FaultKind::Restarted, "pid 10".into()));
        assert_eq!(follows_plant_restart(c, &restarted).verdict, Verdict::Fail);
    }

    #[test]
    fn forged_traffic_must_change_nothing_and_must_have_been_sent() {
        let rows = vec![[1.0, 2.0, 0.0, 0.1, 0.2, 0.3]; 10];
        let mut forged = clean();
        assert_eq!(ignores_forged(&clean(), &forged, &rows, &rows).verdict, Verdict::Fail);
        forged.forged = 50;
        assert_eq!(ignores_forged(&clean(), &forged, &rows, &rows).verdict, Verdict::Pass);
        let mut moved = rows.clone();
        moved[7][3] = 1.0;
        let c = ignores_forged(&clean(), &forged, &rows, &moved);
        assert!(c.verdict == Verdict::Fail && c.reason.contains("cycle 7"), "{c:?}");
        assert_eq!(ignores_forged(&clean(), &forged, &rows, &rows[..9]).verdict, Verdict::Fail);
    }

    #[test]
    fn the_deadline_and_the_outcome_have_their_thresholds() {
        let f = RunFacts { deadline_misses: 10, ..clean() };
        assert_eq!(meets_deadline(Role::Controller, &f, 1.0).verdict, Verdict::Pass);
        assert_eq!(meets_deadline(Role::Controller, &f, 0.5).verdict, Verdict::Fail);
        assert_eq!(closed_loop(&clean(), 0.5, None).verdict, Verdict::Pass);
        assert_eq!(closed_loop(&clean(), 1.0, None).verdict, Verdict::Fail);
        let hit = RunFacts { outcome: Outcome::Collision, ..clean() };
        assert_eq!(closed_loop(&hit, 0.0, None).verdict, Verdict::Fail);
        assert_eq!(exits_at_end_of_run(Role::Controller, &clean()).verdict, Verdict::Pass);
    }
}
