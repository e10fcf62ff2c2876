//! The raw ring: the loop's shape with nothing in it. Three processes pass bare messages
//! round plant → estimator → controller → plant through the loop's own services, with
//! the loop's placement and scheduling; the plant's side ticks and counts its deadline
//! misses exactly as the plant does (a tick at which the last frame's command has not
//! come back). No validation, no model, no log: what a loop of three processes misses on
//! this machine before it does any work. It is to the loop's misses what the
//! [`super::raw_hop`] is to each hop and the [`super::timer_floor`] to the tick: when
//! the loop misses about as often as the ring, the rate is the platform's limit, not the
//! loop's.
//!
//! The estimator side waits on frames, the controller side on estimates alone (as the
//! controller does while estimates flow), each answering with the received message's
//! epoch, cycle and sensor stamp, freshly stamped itself; the plant side records each
//! command's time from its frame's stamp to the command in its hands (the loop's
//! `loop` distribution).

use anyhow::Context;
use omnifuzz_common::clock::{Ticker, monotonic_ns, sleep_until};
use omnifuzz_common::ipc::{Loop, wait};
use omnifuzz_common::latency::{self, LatencyStats};
use omnifuzz_common::messages::{FrameFlags, LoopMessage, ObstacleEstimate, SensorFrame, WheelCommand};
use omnifuzz_common::rusage::Window;
use omnifuzz_common::signals::Termination;

use super::raw_hop::{
    ATTACH_TIMEOUT, HopOptions, HopReport, Side, SideOptions, bare_frame, run_sides, wait_attached,
};

/// The ring measured: the three sides' reports, the plant's first.
#[derive(Debug, Clone)]
pub struct RingResult {
    /// The ticking side: `latency` is frame stamped → command in hand, `misses` and
    /// `late_ticks` as the loop's plant counts them, `frames` the ticks it ran.
    pub plant: HopReport,
    /// The side in the estimator's place.
    pub estimator: HopReport,
    /// The side in the controller's place.
    pub controller: HopReport,
}

/// Runs the ring: the plant side on `o.sender_cpus`, the estimator side on
/// `o.receiver_cpus`, the controller side on `controller_cpus`.
pub fn measure(
    o: &HopOptions,
    controller_cpus: Option<Vec<usize>>,
    stop: &Termination,
) -> anyhow::Result<RingResult> {
    let sides = [
        (Side::RingController, controller_cpus),
        (Side::RingEstimator, o.receiver_cpus.clone()),
        (Side::RingPlant, o.sender_cpus.clone()),
    ];
    let [controller, estimator, plant] = run_sides(o, &sides, "the raw ring", stop)?;
    Ok(RingResult { plant, estimator, controller })
}

/// The plant's side: tick, send frame `k`, wait for command `k` until the next deadline.
pub(super) fn plant(lp: &Loop, o: &SideOptions, stop: &Termination) -> anyhow::Result<HopReport> {
    let frames = lp.sensor.outbox()?;
    let commands = lp.command.inbox()?;
    // Both other sides attached in full: each subscribes to frames (the controller's side
    // to watch for the end), and each creates its outbox after its inboxes. Frames are
    // not kept for late subscribers, so one sent earlier would be a miss of the ring's
    // making.
    wait_attached(o, stop, "the raw ring's other sides", || {
        lp.sensor.subscribers() >= 2
            && lp.sensor.listeners() >= 2
            && lp.estimate.publishers() >= 1
            && lp.estimate.listeners() >= 1
            && lp.command.publishers() >= 1
    })?;
    let realtime = o.realtime.apply();
    let mut window: Option<Window> = None;
    let period = (1e9 / o.rate_hz).round().max(1.0) as u64;
    let n = (o.duration_s * o.rate_hz).round() as u64;
    let (mut ring, mut lateness) = (latency::histogram(), latency::histogram());
    let epoch = monotonic_ns();
    let mut ticker = Ticker::new(monotonic_ns() + 2 * period.max(1_000_000), period);
    let (mut ticks, mut misses, mut late_ticks, mut skipped) = (0u64, 0u64, 0u64, 0u64);
    let mut awaited: Option<u64> = None;
    // Commands in hand now: the awaited one ends the wait, any other is late and dropped.
    // The usage window opens at the first answer taken, as the plant's does.
    let mut take = |awaited: &mut Option<u64>, window: &mut Option<Window>| -> anyhow::Result<()> {
        while let Some(d) = commands.receive()? {
            if *awaited == Some(d.message.cycle) {
                latency::record(&mut ring, monotonic_ns().saturating_sub(d.message.t_sensor_ns));
                *awaited = None;
                window.get_or_insert_with(Window::open);
            }
        }
        Ok(())
    };
    // As the plant's realtime loop: wait for the answer until the deadline, sleep out
    // the rest, complete the tick, judge the last frame's answer, send the next frame.
    while ticker.index() < n && !stop.requested() {
        let deadline = ticker.deadline();
        while awaited.is_some() && monotonic_ns() < deadline && !stop.requested() {
            if wait(o.wait, &[&commands], deadline)? {
                take(&mut awaited, &mut window)?;
            }
        }
        sleep_until(deadline);
        let tick = ticker.complete(monotonic_ns());
        take(&mut awaited, &mut window)?;
        latency::record(&mut lateness, tick.late_ns);
        late_ticks += u64::from(tick.skipped > 0);
        // Deadlines past the run's last are not the run's.
        skipped += tick.skipped.min(n - 1 - tick.index);
        if awaited.is_some() {
            misses += 1;
        }
        ticks += 1;
        frames.send(bare_frame(epoch, tick.index))?;
        awaited = Some(tick.index);
    }
    let usage = window.map(|w| w.close()).unwrap_or_default();
    frames.send(SensorFrame { flags: FrameFlags::END_OF_RUN, epoch, ..Default::default() })?;
    let p = o.out.join("raw_ring.hgrm");
    std::fs::write(&p, latency::to_hgrm(&ring)).with_context(|| format!("cannot write {}", p.display()))?;
    Ok(HopReport {
        frames: ticks,
        latency: LatencyStats::of(&ring),
        tick_lateness: LatencyStats::of(&lateness),
        misses,
        late_ticks,
        skipped_periods: skipped,
        realtime,
        usage,
    })
}

/// The estimator's side: each frame answered with a bare estimate of its cycle.
pub(super) fn estimator(lp: &Loop, o: &SideOptions, stop: &Termination) -> anyhow::Result<HopReport> {
    let frames = lp.sensor.inbox()?;
    let estimates = lp.estimate.outbox()?;
    let answer = |f: &SensorFrame| {
        if f.end_of_run() {
            return Ok(false);
        }
        let e = ObstacleEstimate {
            epoch: f.epoch,
            cycle: f.cycle,
            t_sensor_ns: f.t_sensor_ns,
            ..Default::default()
        };
        estimates.send(e)?;
        Ok(true)
    };
    relay(o, stop, &frames, answer, || Ok(false))
}

/// The controller's side: each estimate answered with a bare command of its cycle. The
/// frames are drained at each wake-up before the estimates, as the controller drains
/// them, without waking on them (while estimates flow, frames wake nobody): the end of
/// the run is the plant's end-of-run frame, seen at the next estimate or idle look.
pub(super) fn controller(lp: &Loop, o: &SideOptions, stop: &Termination) -> anyhow::Result<HopReport> {
    let estimates = lp.estimate.inbox()?;
    let frames = lp.sensor.inbox()?;
    let commands = lp.command.outbox()?;
    let ended = || -> anyhow::Result<bool> {
        let mut ended = false;
        while let Some(f) = frames.receive()? {
            ended |= f.message.end_of_run();
        }
        Ok(ended)
    };
    let answer = |e: &ObstacleEstimate| {
        let c = WheelCommand {
            epoch: e.epoch,
            cycle: e.cycle,
            t_sensor_ns: e.t_sensor_ns,
            t_estimate_ns: e.t_estimate_ns,
            ..Default::default()
        };
        commands.send(c)?;
        Ok(true)
    };
    relay(o, stop, &estimates, answer, ended)
}

/// Waits on `inbox`, asks `ended` at each wake-up, then hands each message to `answer`,
/// until either says the run is over (`ended` true, `answer` false), a signal, or the
/// run's length and then some without the end.
fn relay<T: LoopMessage + iceoryx2::prelude::ZeroCopySend>(
    o: &SideOptions,
    stop: &Termination,
    inbox: &omnifuzz_common::ipc::Inbox<T>,
    mut answer: impl FnMut(&T) -> anyhow::Result<bool>,
    mut ended: impl FnMut() -> anyhow::Result<bool>,
) -> anyhow::Result<HopReport> {
    let realtime = o.realtime.apply();
    let mut window: Option<Window> = None;
    let mut answered = 0;
    let started = std::time::Instant::now();
    let limit = std::time::Duration::from_secs_f64(o.duration_s + ATTACH_TIMEOUT.as_secs_f64());
    'run: while !stop.requested() && started.elapsed() < limit {
        wait(o.wait, &[inbox], monotonic_ns() + 100_000_000)?;
        if ended()? {
            break;
        }
        while let Some(d) = inbox.receive()? {
            if !answer(&d.message)? {
                break 'run;
            }
            answered += 1;
            window.get_or_insert_with(Window::open);
        }
    }
    Ok(HopReport {
        frames: answered,
        realtime,
        usage: window.map(|w| w.close()).unwrap_or_default(),
        ..Default::default()
    })
}
