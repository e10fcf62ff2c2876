//! The launcher's loop over its children while the run lasts: faults due, exits judged by
//! the supervision rule, restarts, a stop forwarded.

use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use omnifuzz_common::mode::Role;
use omnifuzz_common::signals::Termination;
use rustix::process::Signal;

use crate::boards;
use crate::child::ChildOptions;
use crate::children::{Helpers, Running, Spawner, signal};
use crate::faults::FaultSchedule;
use crate::faults::Injection;
use crate::faults::{FaultEvent, FaultKind, Kill};
use crate::network::{LinkAction, LinkSchedule, NetnsPair};
use crate::options::RunOptions;
use crate::progress::{Progress, tail};
use crate::roles::PerRole;
use crate::split::{BridgePair, forget_end_of_run};
use crate::supervise::{Exit, Supervisor, Verdict};

/// The network side of a split run, as the supervision loop acts on it.
pub(crate) struct Network<'a> {
    pub(crate) netns: Option<&'a NetnsPair>,
    pub(crate) link: &'a mut LinkSchedule,
    /// The role the faults are recorded against (the one behind the link).
    pub(crate) behind: Role,
    pub(crate) bridges: &'a BridgePair,
    pub(crate) helpers: &'a mut Helpers,
}

/// What the supervision loop ends with.
pub(crate) struct Supervised {
    /// How the (last) plant exited.
    pub(crate) plant_exit: Exit,
    /// Whether the launcher SIGKILLed each process's last incarnation.
    pub(crate) killed: PerRole<bool>,
    /// Every kill, stall, death and restart.
    pub(crate) events: Vec<FaultEvent>,
    /// The kills injected.
    pub(crate) injected: Vec<Kill>,
    /// How each process's last incarnation ended, so far.
    pub(crate) exits: PerRole<String>,
}

/// The plant's log as it stands (size and modification time; `None`: there is none), to
/// tell whether a plant wrote it since.
pub(crate) fn log_stamp(out: &std::path::Path) -> Option<(u64, std::time::SystemTime)> {
    let m = std::fs::metadata(out.join("trajectory.csv")).ok()?;
    Some((m.len(), m.modified().ok()?))
}

/// The size of the plant's log, to tell whether a plant ran a cycle.
pub(crate) fn log_size(out: &std::path::Path) -> u64 {
    std::fs::metadata(out.join("trajectory.csv")).map_or(0, |m| m.len())
}

/// Why a run over its time limit of `limit` s was stopped, the plant's log having last
/// grown `since_log_grew` s before: slow (it grew a moment ago) or stuck.
fn over_time_limit(limit: f64, since_log_grew: f64) -> String {
    let how = if since_log_grew < 5.0 {
        format!("still running, slowly: the plant wrote its log {since_log_grew:.1} s ago")
    } else {
        format!(
            "stuck: the plant has not written its log for {since_log_grew:.1} s (a process that stopped answering?)"
        )
    };
    format!("the run did not end within its time limit of {limit} s: {how}")
}

/// Watches the children until the run is over: injects the faults, applies the
/// supervision rule to every exit, forwards a stop.
// The run's parts as the launcher holds them; a struct of them would be read once, here.
#[allow(clippy::too_many_arguments)]
pub(crate) fn supervise_loop(
    o: &RunOptions,
    s: &omnifuzz_common::scenario::Scenario,
    spawner: &Spawner,
    options: &dyn Fn(Role, bool) -> ChildOptions,
    running: &mut Running,
    stop: &Termination,
    network: Network<'_>,
    boards: &mut boards::Boards,
) -> anyhow::Result<Supervised> {
    let out = spawner.out();
    let started = Instant::now();
    let mut schedule =
        FaultSchedule::new(o.kills.clone(), o.stalls.clone(), o.chaos_s, o.chaos_stall_s, s.seed)
            .with_terms(o.terms.clone());
    let mut supervisor = Supervisor::new(o.supervise);
    let mut killed = PerRole::from_fn(|_| false);
    let mut terminated = PerRole::from_fn(|_| false);
    let mut finished = PerRole::from_fn(|_| false);
    let mut restart_at: PerRole<Option<f64>> = PerRole::from_fn(|_| None);
    let mut plant_log_at_start = log_size(out);
    // Stalled processes to resume: when, which, which pid.
    let mut resumes: Vec<(f64, Role, u32)> = Vec::new();
    let mut events: Vec<FaultEvent> = Vec::new();
    let mut injected = Vec::new();
    let mut exits = PerRole::from_fn(|_| "running".to_string());
    let mut progress = Progress::new("  ");
    let mut forwarded = false;
    // When the plant's log last grew (s into the run) and to what size: a run over its time
    // limit is told apart as slow (it still grew a moment ago) or stuck (not for seconds).
    let mut log_grew = (0.0, plant_log_at_start);
    let event = |role, event, detail: String| FaultEvent {
        t_s: started.elapsed().as_secs_f64(),
        role,
        event,
        detail,
    };
    loop {
        boards.refresh();
        let t = started.elapsed().as_secs_f64();
        let size = log_size(out);
        if size != log_grew.1 {
            log_grew = (t, size);
        }
        if let Some(limit) = o.time_limit_s
            && t > limit
            && !stop.requested()
        {
            running.stop_all();
            bail!("{}", over_time_limit(limit, t - log_grew.0));
        }
        for i in schedule.due(t) {
            let term = matches!(i, Injection::Term(_));
            match i {
                Injection::Kill(k) | Injection::Term(k) => {
                    let (sig, kind, name, done) = if term {
                        (Signal::TERM, FaultKind::Terminated, "SIGTERM", "sent SIGTERM to")
                    } else {
                        (Signal::KILL, FaultKind::Killed, "SIGKILL", "killed")
                    };
                    if let Some(c) = &running.0[k.role] {
                        signal(c, sig);
                        crate::note!("  {done} the {} (pid {}) at {t:.2} s", k.role, c.id());
                        events.push(event(k.role, kind, name.into()));
                        // The launcher ended it: its exit is not the process failing. After
                        // a SIGTERM how it exited is recorded, whatever it was.
                        killed[k.role] = true;
                        terminated[k.role] = term;
                    }
                    if !term {
                        injected.push(k);
                    }
                }
                Injection::Stall(st) => {
                    if let Some(c) = &running.0[st.role] {
                        signal(c, Signal::STOP);
                        events.push(event(
                            st.role,
                            FaultKind::Stalled,
                            format!("SIGSTOP for {:.3} s", st.for_s),
                        ));
                        resumes.push((t + st.for_s, st.role, c.id()));
                    }
                }
            }
        }
        for (_, action) in network.link.due(t) {
            if let Some(pair) = network.netns {
                pair.apply(action).with_context(|| format!("injecting {action:?} on the link"))?;
                let (kind, detail) = match action {
                    LinkAction::Down => (FaultKind::LinkDown, "link down".to_string()),
                    LinkAction::Up => (FaultKind::LinkUp, "link up".to_string()),
                    LinkAction::Loss(p) => (FaultKind::Loss, format!("{p} % of packets dropped each way")),
                    LinkAction::Clean => (FaultKind::LossEnd, "no packet dropped".to_string()),
                };
                crate::note!("  {detail} at {t:.2} s");
                events.push(event(network.behind, kind, detail));
            }
        }
        // A bridge that exits before the run is over is a fault of the link: restarted
        // under --supervise, else the run fails.
        // A clean exit before the plant told the end of the run is one too: no bridge has
        // reason to leave a running loop.
        if !stop.requested()
            && let Some((name, status)) = network.helpers.exited()
            && (!status.success() || !out.join(omnifuzz_plant::process::END_OF_RUN_FILE).exists())
        {
            boards.bridge(BridgePair::seat(&name), 0)?;
            events.push(event(network.behind, FaultKind::Died, format!("{name}: {status}")));
            if !o.supervise {
                let log = out.join(format!("{name}.log"));
                bail!("the {name} failed ({status}); its log ({}):\n{}", log.display(), tail(&log, 15));
            }
            if let Some((_, prefix, args)) = network.bridges.0.iter().find(|b| b.0 == name) {
                let child = spawner.spawn_helper(&name, prefix, args)?;
                boards.bridge(BridgePair::seat(&name), child.id())?;
                crate::note!("  restarted the {name} (pid {}) at {t:.2} s", child.id());
                events.push(event(
                    network.behind,
                    FaultKind::Restarted,
                    format!("{name}: pid {}", child.id()),
                ));
                network.helpers.0.retain(|(n, _)| *n != name);
                network.helpers.0.push((name, child));
            }
        }
        resumes.retain(|&(at, role, pid)| {
            if at > t {
                return true;
            }
            if let Some(c) = running.0[role].as_ref().filter(|c| c.id() == pid) {
                signal(c, Signal::CONT);
                events.push(event(role, FaultKind::Resumed, "SIGCONT".into()));
            }
            false
        });
        for role in Role::ALL {
            if let Some(at) = restart_at[role]
                && at <= t
                && !stop.requested()
            {
                if role == Role::Plant {
                    forget_end_of_run(out)?;
                }
                let child = spawner
                    .spawn(&options(role, true), true)
                    .with_context(|| format!("restarting the {role}"))?;
                boards.role(role, child.id())?;
                crate::note!("  restarted the {role} (pid {}) at {t:.2} s", child.id());
                events.push(event(role, FaultKind::Restarted, format!("pid {}", child.id())));
                running.0[role] = Some(child);
                exits[role] = "running".into();
                (restart_at[role], killed[role], finished[role]) = (None, false, false);
                if role == Role::Plant {
                    plant_log_at_start = log_size(out);
                }
            }
        }
        for role in Role::ALL {
            let Some(exit) = running.try_exit(role)? else { continue };
            // Vacant until a restart fills it: nobody who joins meanwhile is believed.
            boards.role(role, 0)?;
            exits[role] = exit.to_string();
            if stop.requested() {
                if role == Role::Plant {
                    return Ok(Supervised { plant_exit: exit, killed, events, injected, exits });
                }
                continue;
            }
            // Taken on every exit, not only when the first test fails: a SIGTERM answers for
            // the exit of the process it was sent to, never for a later incarnation's.
            let after_term = std::mem::take(&mut terminated[role]);
            // A receiver's clean exit before the plant told the end is a death too.
            let ended = out.join(omnifuzz_plant::process::END_OF_RUN_FILE).exists();
            let quit_early = exit.success() && !ended && role != Role::Plant;
            if (!exit.success() && o.supervise) || after_term || quit_early {
                events.push(event(role, FaultKind::Died, exit.to_string()));
            }
            let progressed = role != Role::Plant || log_size(out) > plant_log_at_start;
            match supervisor.on_exit(role, &exit, t, killed[role], progressed, ended) {
                Verdict::RunOver => {
                    return Ok(Supervised { plant_exit: exit, killed, events, injected, exits });
                }
                Verdict::Finished => finished[role] = true,
                Verdict::Ignore => {}
                Verdict::Restart { at_s } => {
                    restart_at[role] = Some(at_s);
                    if role == Role::Plant {
                        // Receivers that saw the dead plant's end of run come back with
                        // the new one (it does not count against their restart limit).
                        for r in [Role::Estimator, Role::Controller] {
                            if running.0[r].is_none() && restart_at[r].is_none() {
                                restart_at[r] = Some(at_s);
                            }
                        }
                    }
                }
                Verdict::Fail(why) => {
                    running.stop_all();
                    spawner.finish_log(role);
                    let log = spawner.log(role);
                    bail!("{why}; its log ({}):\n{}", log.display(), tail(&log, 15));
                }
            }
        }
        if stop.requested() && running.0[Role::Plant].is_none() {
            // The plant had died and awaited its restart, which a stop cancels: nobody is
            // left to end the run.
            running.stop_all();
            bail!(
                "stopped while the plant was down (dead, awaiting its restart): the run has no end to collect"
            );
        }
        if stop.requested() && !forwarded {
            // Each child leads a group of its own, out of the terminal's: a stop reaches
            // them (and what they forked) only forwarded.
            running.signal_all(Signal::INT);
            running.signal_all(Signal::CONT);
            forwarded = true;
        }
        progress.tick();
        // The launcher is off the loop's path: a coarse poll of its children is enough.
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[cfg(test)]
mod tests {
    use super::over_time_limit;

    #[test]
    fn a_run_over_its_time_limit_is_called_slow_or_stuck_by_its_log() {
        assert!(
            over_time_limit(120.0, 0.2).ends_with("still running, slowly: the plant wrote its log 0.2 s ago")
        );
        let stuck = over_time_limit(120.0, 42.0);
        assert!(stuck.contains("time limit of 120 s: stuck") && stuck.contains("for 42.0 s"), "{stuck}");
    }
}
