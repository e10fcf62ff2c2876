//! The plant process: the world and the loop's clock, over iceoryx2.
//!
//! Each tick `k`: take the command answering frame `k−1` (it must have arrived by now:
//! otherwise a deadline miss, and the last command is held), log cycle `k−1`, step the
//! world with the command of frame `k−2` (the timing rule of the crate docs), publish frame
//! `k` and notify the estimator. In **realtime** mode tick `k` is at `t0 + k·T`
//! (clock_nanosleep-grade deadlines through `ppoll`, no drift); while waiting for the tick
//! the plant wakes on every command event, so "command taken" is when it arrived. In
//! **lockstep** mode the tick is the command's arrival: deterministic, and equal to
//! `omnifuzz sim` byte for byte.
//!
//! Nothing on the per-cycle path allocates, locks or writes: rows go through a bounded
//! crossbeam channel to a writer thread (a full channel drops the row and counts it), and
//! the histograms are pre-sized.

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use hdrhistogram::Histogram;
use omnifuzz_common::clock::{Ticker, monotonic_ns, sleep_until};
use omnifuzz_common::ipc::{Loop, WaitMode, has_samples, publish, wait_for_event, wait_until};
use omnifuzz_common::latency::{self, LatencyStats};
use omnifuzz_common::messages::{
    COMMAND_COASTING, COMMAND_SATURATED, COMMAND_STOPPING, ESTIMATE_FUSED, FRAME_AFTER_SKIP,
    FRAME_END_OF_RUN, FRAME_MEASUREMENT_VALID, SensorFrame, WheelCommand,
};
use omnifuzz_common::realtime::{RealtimeRequest, RealtimeStatus};
use omnifuzz_common::record::{
    CycleRow, MEASUREMENTS_HEADER, Outcome, PLANT_HOLDING, PLANT_NORMAL, PLANT_OVERRUN, PLANT_SAFE_STOP,
    TRAJECTORY_HEADER, judge,
};
use omnifuzz_common::rusage::ProcessUsage;
use omnifuzz_common::scenario::Scenario;
use omnifuzz_common::signals::Termination;
use serde::{Deserialize, Serialize};

use crate::{Observation, Plant, zero_torque};

/// How the loop is clocked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    Realtime,
    Lockstep,
}

/// What the plant process is asked to do.
pub struct PlantOptions {
    pub scenario: Scenario,
    pub namespace: String,
    pub mode: Mode,
    /// Stop after this much simulated time (before the scenario's own timeout).
    pub duration_s: Option<f64>,
    pub out_dir: PathBuf,
    /// How long to wait for the estimator and controller to attach.
    pub connect_timeout: Duration,
    /// Lockstep: how long a missing command may take before the run is abandoned.
    pub answer_timeout: Duration,
    /// Continue the log in `out_dir` (a restart): start at the cycle after the last
    /// logged one, appending; a torn last record is cut off first.
    pub continue_log: bool,
    /// With `continue_log`: start from the last logged robot state instead of the
    /// scenario's start.
    pub resume: bool,
    /// SCHED_FIFO and mlockall for the cycle loop (the log writer stays time-shared).
    pub realtime: RealtimeRequest,
    /// How to wait for the command between publishing a frame and the next tick.
    pub wait: WaitMode,
}

/// Where a continued log leaves off: the next cycle, the last logged robot state.
fn continue_point(
    out: &std::path::Path,
) -> anyhow::Result<Option<(u64, omnifuzz_common::robot::RobotState)>> {
    let traj = out.join("trajectory.csv");
    let meas = out.join("measurements.csv");
    let Ok(text) = std::fs::read_to_string(&traj) else { return Ok(None) };
    let (rows, torn, _) = omnifuzz_common::record::parse_trajectory(&text)
        .map_err(|e| anyhow::anyhow!("{}:{e}", traj.display()))?;
    if torn {
        tracing::warn!("{}: cutting off a torn final record", traj.display());
    }
    // The two logs are flushed independently: keep the cycles both have whole, so they
    // stay line for line aligned.
    let m = std::fs::read_to_string(&meas).unwrap_or_default();
    let meas_rows = m.matches('\n').count().saturating_sub(1);
    let n = rows.len().min(meas_rows);
    let prefix = |t: &str, lines: usize| -> u64 {
        t.split_inclusive('\n').take(lines).map(str::len).sum::<usize>() as u64
    };
    std::fs::OpenOptions::new().write(true).open(&traj)?.set_len(prefix(&text, n + 1))?;
    std::fs::OpenOptions::new().write(true).open(&meas)?.set_len(prefix(&m, n + 1))?;
    Ok(n.checked_sub(1).map(|i| (rows[i].cycle + 1, rows[i].robot)))
}

/// The plant's account of a run (`timing.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlantReport {
    pub outcome: Outcome,
    pub mode: Mode,
    pub rate_hz: f64,
    pub epoch: u64,
    /// Ticks the plant ran, and the monotonic time from the first to the last, s.
    pub ticks: u64,
    pub elapsed_s: f64,
    pub deadline_misses: u64,
    /// Commands that arrived after their deadline (each is also a miss).
    pub late_commands: u64,
    /// Cycles spent holding the last command, and braking on the plant's own (safe stop).
    pub holding_cycles: u64,
    pub safe_stop_cycles: u64,
    /// Times the plant entered the safe stop.
    pub safe_stops: u64,
    /// Ticks the OS woke a period or more late (what the timer floor's late wake-ups
    /// count), and the periods skipped after them (logged as overrun cycles).
    #[serde(default)]
    pub tick_overruns: u64,
    #[serde(default)]
    pub skipped_periods: u64,
    pub rejected_messages: u64,
    pub dropped_log_records: u64,
    pub timing: Timing,
    /// Compute time inside the estimator and controller, as reported in the messages.
    pub estimator_compute: LatencyStats,
    pub controller_compute: LatencyStats,
    /// What the OS granted, and what the process cost over the cycle loop.
    #[serde(default)]
    pub realtime: RealtimeStatus,
    #[serde(default)]
    pub usage: ProcessUsage,
}

/// The per-hop distributions (`summary.json`'s `timing`).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct Timing {
    pub estimator_hop: LatencyStats,
    pub controller_hop: LatencyStats,
    pub return_hop: LatencyStats,
    #[serde(rename = "loop")]
    pub whole_loop: LatencyStats,
    pub tick_lateness: LatencyStats,
}

/// Hop names, in `Timing`'s order, as the `.hgrm` files are named.
pub const HOPS: [&str; 5] = ["estimator_hop", "controller_hop", "return_hop", "loop", "tick_lateness"];

struct Histograms {
    hops: [Histogram<u64>; 5],
    est_compute: Histogram<u64>,
    ctl_compute: Histogram<u64>,
}

/// How often the log writer drains the row channel: 100 batches a second, each far
/// smaller than the channel (65536 rows = 6.5 s at 10 kHz).
const WRITER_POLL: Duration = Duration::from_millis(10);

/// Moves the calling (writer) thread off the CPUs the loop is pinned to, when the machine
/// has others: its bursts of formatting and writing then never delay a tick or a hop.
fn off_the_loop_cpus() {
    use omnifuzz_common::realtime::{allowed_cpus, parse_cpu_list, pin_current_thread};
    let loop_cpus = allowed_cpus();
    let online = std::fs::read_to_string("/sys/devices/system/cpu/online").unwrap_or_default();
    let Ok(online) = parse_cpu_list(online.trim()) else { return };
    let others: Vec<usize> = online.into_iter().filter(|c| !loop_cpus.contains(c)).collect();
    if !others.is_empty() && pin_current_thread(&others).is_err() {
        tracing::debug!("the log writer stays on the loop's CPUs");
    }
}

fn spawn_writer(
    out: PathBuf,
    rx: crossbeam_channel::Receiver<CycleRow>,
    append: bool,
) -> std::thread::JoinHandle<anyhow::Result<u64>> {
    std::thread::spawn(move || {
        let open = |name: &str| -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
            let p = out.join(name);
            let f = std::fs::OpenOptions::new()
                .create(true)
                .write(true)
                .append(append)
                .truncate(!append)
                .open(&p)
                .with_context(|| format!("cannot create {}", p.display()))?;
            Ok(std::io::BufWriter::new(f))
        };
        let (mut traj, mut meas) = (open("trajectory.csv")?, open("measurements.csv")?);
        if !append {
            writeln!(traj, "{TRAJECTORY_HEADER}")?;
            writeln!(meas, "{MEASUREMENTS_HEADER}")?;
        }
        off_the_loop_cpus();
        let mut line = String::with_capacity(512);
        let mut rows = 0;
        // Polled in batches, never woken per row: a blocking receive would make every
        // cycle's send a futex wake of this thread — a context switch on the loop's CPU,
        // right in the middle of a hop (measured: the return hop doubled at 5 kHz).
        'run: loop {
            loop {
                match rx.try_recv() {
                    Ok(row) => {
                        line.clear();
                        row.write_csv(&mut line);
                        line.push('\n');
                        traj.write_all(line.as_bytes())?;
                        line.clear();
                        row.write_measurement_csv(&mut line);
                        line.push('\n');
                        meas.write_all(line.as_bytes())?;
                        rows += 1;
                    }
                    Err(crossbeam_channel::TryRecvError::Empty) => break,
                    Err(crossbeam_channel::TryRecvError::Disconnected) => break 'run,
                }
            }
            std::thread::sleep(WRITER_POLL);
        }
        traj.flush()?;
        meas.flush()?;
        Ok(rows)
    })
}

fn row_from(obs: &Observation, clearance: f64, applied: [f64; 3], cmd: Option<&WheelCommand>) -> CycleRow {
    let mut row = CycleRow {
        cycle: obs.cycle,
        t: obs.t,
        robot: obs.robot,
        obstacle: [obs.obstacle.x, obs.obstacle.y],
        applied,
        clearance,
        pixel: [obs.measurement.u, obs.measurement.v],
        pixel_valid: obs.measurement.valid,
        ..Default::default()
    };
    match cmd {
        Some(c) => {
            let e = &c.estimate;
            row.estimate = [e[0], e[2], e[1], e[3]];
            row.trace_p = c.estimate_trace;
            row.est_status = c.estimate_status;
            row.nis = c.estimate_nis;
            row.fused = c.estimate_flags & ESTIMATE_FUSED != 0;
            row.fuzzy = [c.fuzzy_inputs[0], c.fuzzy_inputs[1], c.fuzzy_inputs[2], c.fuzzy_inputs[3]];
            row.force = c.force;
            row.alpha = c.alpha;
            row.saturated = c.flags & COMMAND_SATURATED != 0;
            row.controller_mode = if c.flags & COMMAND_STOPPING != 0 {
                omnifuzz_common::record::CONTROLLER_STOPPING
            } else if c.flags & COMMAND_COASTING != 0 {
                omnifuzz_common::record::CONTROLLER_COASTING
            } else {
                omnifuzz_common::record::CONTROLLER_NORMAL
            };
        }
        None => {
            let nan = f64::NAN;
            row.estimate = [nan; 4];
            row.trace_p = nan;
            row.nis = nan;
            row.fuzzy = [nan; 4];
            row.force = nan;
            row.alpha = nan;
            row.missed = true;
        }
    }
    row
}

struct EndOfRun<'a> {
    frames: &'a iceoryx2::port::publisher::Publisher<omnifuzz_common::ipc::Service, SensorFrame, ()>,
    event: &'a iceoryx2::port::notifier::Notifier<omnifuzz_common::ipc::Service>,
    epoch: u64,
}

impl Drop for EndOfRun<'_> {
    fn drop(&mut self) {
        let end = SensorFrame {
            flags: FRAME_END_OF_RUN,
            epoch: self.epoch,
            t_sensor_ns: monotonic_ns(),
            ..Default::default()
        };
        let _ = publish(self.frames, end);
        let _ = self.event.notify();
    }
}

/// Runs the plant until the scenario ends, the duration is up, or a signal arrives.
pub fn run(opt: PlantOptions, stop: &Termination) -> anyhow::Result<PlantReport> {
    let s = &opt.scenario;
    let lp = Loop::open(&opt.namespace, "plant")?;
    let _claim = lp.claim_role("plant")?;
    let frames = lp.sensor_publisher()?;
    let frame_event = lp.sensor_notifier()?;
    let commands = lp.command_subscriber()?;
    let command_event = lp.command_listener()?;

    let waited = monotonic_ns();
    while !lp.peers_connected() {
        if stop.requested() {
            bail!("interrupted while waiting for the estimator and controller");
        }
        if monotonic_ns() - waited > opt.connect_timeout.as_nanos() as u64 {
            bail!(
                "the estimator and controller did not attach to namespace '{}' within {:?}",
                opt.namespace,
                opt.connect_timeout
            );
        }
        // Start-up only: the services have no "peer attached" event to wait on.
        std::thread::sleep(Duration::from_millis(1));
    }
    tracing::info!(namespace = %opt.namespace, mode = ?opt.mode, rate = s.rate_hz, "peers attached, starting");

    let mut plant = Plant::new(s).context("camera")?;
    let resumed = if opt.continue_log { continue_point(&opt.out_dir)? } else { None };
    let start_cycle = resumed.map_or(0, |(c, _)| c);
    if let Some((cycle, robot)) = resumed {
        plant.fast_forward(cycle);
        if opt.resume {
            plant.set_robot(omnifuzz_common::robot::RobotState { omega: 0.0, ..robot });
        }
        tracing::info!(cycle, resume = opt.resume, "continuing the log of an earlier plant");
    }
    // Strictly later for a restarted plant, which is how the receivers know to follow it.
    let epoch = monotonic_ns().max(1);
    // However the run ends (done, signal, error), tell the receivers it is over.
    let _end = EndOfRun { frames: &frames, event: &frame_event, epoch };
    let period_ns = (1e9 / s.rate_hz).round() as u64;
    let max_cycle = match opt.duration_s {
        Some(d) => s.max_cycles().min((d * s.rate_hz).round() as u64),
        None => s.max_cycles(),
    };
    let stopped_by_duration =
        opt.duration_s.is_some_and(|d| (d * s.rate_hz).round() as u64 <= s.max_cycles());

    let (tx, rx) = crossbeam_channel::bounded::<CycleRow>(1 << 16);
    let writer = spawn_writer(opt.out_dir.clone(), rx, resumed.is_some());
    let mut h = Histograms {
        hops: std::array::from_fn(|_| latency::histogram()),
        est_compute: latency::histogram(),
        ctl_compute: latency::histogram(),
    };
    let (mut misses, mut late, mut rejected, mut dropped) = (0u64, 0u64, 0u64, 0u64);
    let (mut consecutive_misses, mut holding, mut braking, mut safe_stops) = (0u32, 0u64, 0u64, 0u64);
    let (mut overruns, mut skipped) = (0u64, 0u64);
    let hold = s.watchdog.hold_cycles;
    let mut prev = zero_torque();
    let mut last: Option<(Observation, f64)> = None;
    let outcome;
    let answer_timeout = opt.answer_timeout.as_nanos() as u64;

    // Everything the loop touches exists now: lock it in and go real-time.
    let realtime = opt.realtime.apply();
    tracing::info!(fifo = %realtime.fifo.describe(), mlockall = %realtime.mlockall.describe(), "real-time set-up");
    // Opened at the first answered cycle: iceoryx2 maps a connection's memory on first
    // use, and that belongs to start-up.
    let mut window: Option<omnifuzz_common::rusage::Window> = None;
    // Give the first tick a little slack after set-up. Realtime ticks are the ticker's
    // (its index stays `k − start_cycle`); lockstep ignores it.
    let mut ticker = Ticker::new(monotonic_ns() + 2 * period_ns.max(1_000_000), period_ns);
    let mut ticks = 0u64;
    let mut first_tick = 0u64;
    let mut last_tick = 0u64;
    let mut k = start_cycle;
    loop {
        let mut pending: Option<(WheelCommand, u64)> = None;
        let mut drain = |pending: &mut Option<(WheelCommand, u64)>| -> anyhow::Result<()> {
            while let Some(sample) = commands.receive().map_err(|e| anyhow::anyhow!("receive: {e:?}"))? {
                let c = *sample;
                let taken = monotonic_ns();
                if c.validate().is_err() || c.epoch != epoch {
                    rejected += 1;
                } else if k > start_cycle && c.cycle == k - 1 && pending.is_none() {
                    *pending = Some((c, taken));
                } else if k > 0 && c.cycle < k - 1 {
                    late += 1;
                } else {
                    rejected += 1;
                }
            }
            Ok(())
        };
        let deadline = ticker.deadline();
        match opt.mode {
            Mode::Realtime => {
                // Wake on commands until this cycle's is in, then sleep to the tick on
                // clock_nanosleep (TIMER_ABSTIME): exactly the timer floor `omnifuzz
                // bench` measures, so tick lateness compares like with like.
                while pending.is_none() && monotonic_ns() < deadline && !stop.requested() {
                    if wait_until(opt.wait, &[&command_event], || has_samples(&commands), deadline)? {
                        drain(&mut pending)?;
                    }
                }
                sleep_until(deadline);
            }
            Mode::Lockstep if k > start_cycle => {
                let since = monotonic_ns();
                while pending.is_none() && !stop.requested() {
                    wait_for_event(&command_event, monotonic_ns() + 100_000_000)?;
                    drain(&mut pending)?;
                    if pending.is_none() && monotonic_ns() - since > answer_timeout {
                        bail!(
                            "no command for cycle {} within {:?}: is the controller alive?",
                            k - 1,
                            opt.answer_timeout
                        );
                    }
                }
            }
            Mode::Lockstep => {}
        }
        let now = monotonic_ns();
        // Woken a period or more late (the OS's doing: see `clock::Ticker`), the deadlines
        // since are gone: `overrun` of them, handled after this tick's log row.
        let overrun = match opt.mode {
            Mode::Realtime => {
                let tick = ticker.complete(now);
                latency::record(&mut h.hops[4], tick.late_ns);
                tick.skipped
            }
            Mode::Lockstep => 0,
        };
        drain(&mut pending)?;
        if stop.requested() {
            outcome = Outcome::Stopped;
            break;
        }
        ticks += 1;
        if k == start_cycle {
            first_tick = now;
        }
        last_tick = now;

        if let Some((obs, clearance)) = last.take() {
            let cmd = pending.as_ref().map(|(c, _)| c);
            match &pending {
                Some((c, taken)) => {
                    window.get_or_insert_with(omnifuzz_common::rusage::Window::open);
                    latency::record(&mut h.hops[0], c.t_estimate_ns.saturating_sub(c.t_sensor_ns));
                    latency::record(&mut h.hops[1], c.t_command_ns.saturating_sub(c.t_estimate_ns));
                    latency::record(&mut h.hops[2], taken.saturating_sub(c.t_command_ns));
                    latency::record(&mut h.hops[3], taken.saturating_sub(c.t_sensor_ns));
                    latency::record(&mut h.ctl_compute, c.compute_ns);
                    latency::record(&mut h.est_compute, c.estimate_compute_ns);
                }
                None => misses += 1,
            }
            let mode = if cmd.is_some() {
                if consecutive_misses > hold {
                    tracing::warn!(cycle = obs.cycle, "commands are back: leaving the safe stop");
                }
                consecutive_misses = 0;
                PLANT_NORMAL
            } else {
                consecutive_misses = consecutive_misses.saturating_add(1);
                if consecutive_misses <= hold {
                    holding += 1;
                    PLANT_HOLDING
                } else {
                    if consecutive_misses == hold + 1 {
                        safe_stops += 1;
                        tracing::warn!(cycle = obs.cycle, hold, "no command for the hold time: safe stop");
                    }
                    braking += 1;
                    PLANT_SAFE_STOP
                }
            };
            let mut row = row_from(&obs, clearance, [prev[0], prev[1], prev[2]], cmd);
            row.plant_mode = mode;
            if tx.try_send(row).is_err() {
                dropped += 1;
            }
            if let Some(o) = judge(s, &obs.robot, clearance) {
                outcome = o;
                break;
            }
            if obs.cycle >= max_cycle {
                outcome = if stopped_by_duration { Outcome::Stopped } else { Outcome::Timeout };
                break;
            }
            plant.advance(&prev);
            match (pending, mode) {
                (Some((c, _)), _) => prev = nalgebra::Vector3::from(c.torques),
                (None, PLANT_SAFE_STOP) => {
                    prev = s.robot.params.brake(plant.robot(), s.watchdog.brake_decel, 1.0 / s.rate_hz)
                }
                _ => {}
            }
        }

        // The skipped periods: the world advances through them on the held command — a
        // physical plant would not wait — logged as overrun cycles with no frame, and the
        // next frame is the present. One late wake-up is one late tick, not a burst of
        // ticks that could only miss.
        overruns += (overrun > 0) as u64;
        let mut ended = None;
        for _ in 0..overrun {
            let obs = plant.sense();
            let clearance = plant.clearance(s.obstacle.radius_m);
            let mut row = row_from(&obs, clearance, [prev[0], prev[1], prev[2]], None);
            (row.missed, row.plant_mode) = (false, PLANT_OVERRUN);
            if tx.try_send(row).is_err() {
                dropped += 1;
            }
            skipped += 1;
            ended = judge(s, &obs.robot, clearance).or_else(|| {
                (obs.cycle >= max_cycle).then_some(if stopped_by_duration {
                    Outcome::Stopped
                } else {
                    Outcome::Timeout
                })
            });
            if ended.is_some() {
                break;
            }
            if consecutive_misses > hold {
                prev = s.robot.params.brake(plant.robot(), s.watchdog.brake_decel, 1.0 / s.rate_hz);
            }
            plant.advance(&prev);
            k += 1;
        }
        if let Some(o) = ended {
            outcome = o;
            break;
        }

        let obs = plant.sense();
        let clearance = plant.clearance(s.obstacle.radius_m);
        let m = obs.measurement;
        let r = &obs.robot;
        let frame = SensorFrame {
            flags: if m.valid { FRAME_MEASUREMENT_VALID } else { 0 }
                | if overrun > 0 { FRAME_AFTER_SKIP } else { 0 },
            epoch,
            cycle: obs.cycle,
            t_sensor_ns: monotonic_ns(),
            sim_time: obs.t,
            robot: [r.x, r.y, r.theta, r.vx, r.vy, r.omega],
            pixel: [m.u, m.v],
            ..Default::default()
        };
        publish(&frames, frame)?;
        frame_event.notify().map_err(|e| anyhow::anyhow!("notify: {e:?}"))?;
        last = Some((obs, clearance));
        k += 1;
    }

    // Tell the others the run is over.
    let end = SensorFrame {
        flags: FRAME_END_OF_RUN,
        epoch,
        cycle: k,
        t_sensor_ns: monotonic_ns(),
        ..Default::default()
    };
    let _ = publish(&frames, end);
    let _ = frame_event.notify();
    let usage = window.map(|w| w.close()).unwrap_or_default();
    drop(tx);
    writer.join().map_err(|_| anyhow::anyhow!("log writer panicked"))??;

    let stats: Vec<LatencyStats> = h.hops.iter().map(LatencyStats::of).collect();
    for (name, hist) in HOPS.iter().zip(&h.hops) {
        let p = opt.out_dir.join(format!("latency-{name}.hgrm"));
        std::fs::write(&p, latency::to_hgrm(hist))
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    let report = PlantReport {
        outcome,
        mode: opt.mode,
        rate_hz: s.rate_hz,
        epoch,
        ticks,
        elapsed_s: (last_tick - first_tick) as f64 * 1e-9,
        deadline_misses: misses,
        late_commands: late,
        holding_cycles: holding,
        safe_stop_cycles: braking,
        safe_stops,
        tick_overruns: overruns,
        skipped_periods: skipped,
        rejected_messages: rejected,
        dropped_log_records: dropped,
        timing: Timing {
            estimator_hop: stats[0],
            controller_hop: stats[1],
            return_hop: stats[2],
            whole_loop: stats[3],
            tick_lateness: stats[4],
        },
        estimator_compute: LatencyStats::of(&h.est_compute),
        controller_compute: LatencyStats::of(&h.ctl_compute),
        realtime,
        usage,
    };
    let p = opt.out_dir.join("timing.json");
    std::fs::write(&p, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("cannot write {}", p.display()))?;
    Ok(report)
}
