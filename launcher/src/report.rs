//! The terminal report of a loop run: what `sim` prints, then the timing, the faults and
//! what each process was granted and cost.

use std::fmt::Write as _;

use omnifuzz_common::latency::Hop;
use omnifuzz_common::mode::Mode;

use crate::collect::LoopSummary;

/// A run's results as `omnifuzz run` shows them.
pub fn report_text(x: &LoopSummary) -> String {
    let mut out = x.sim.text();
    let clock = match x.mode {
        Mode::Realtime => format!("at {} Hz", x.sim.rate_hz),
        Mode::Lockstep => "(each step waits for its command)".to_string(),
    };
    let _ = writeln!(
        out,
        "  {} {clock}: {} ticks in {:.3} s ({:.0} cycles/s)",
        x.mode,
        x.ticks,
        x.elapsed_s,
        x.ticks as f64 / x.elapsed_s.max(1e-9)
    );
    let miss_rate = x.deadline_misses as f64 / x.ticks.max(1) as f64 * 100.0;
    let _ = writeln!(
        out,
        "  deadline misses   {} ({miss_rate:.3}%), late commands {}",
        x.deadline_misses, x.late_commands
    );
    let _ = writeln!(
        out,
        "  tick overruns     {} (woken a period or more late; {} periods skipped)",
        x.tick_overruns, x.skipped_periods
    );
    let _ = writeln!(
        out,
        "  rejected messages {} ({} from foreign publishers), dropped log records {}",
        x.rejected_messages, x.foreign_messages, x.dropped_log_records
    );
    if let Some(f) = &x.forged {
        let _ = writeln!(
            out,
            "  rogue publisher   forged {} frames, {} estimates, {} commands",
            f.frames, f.estimates, f.commands
        );
    }
    for (role, info) in x.processes.iter() {
        let Some(info) = info else {
            let _ = writeln!(
                out,
                "  {role:<10} no report (killed and not restarted, or not our program): {}",
                x.exits[role]
            );
            continue;
        };
        let rt = &info.realtime;
        let w = &info.usage.window;
        let _ = writeln!(
            out,
            "  {role:<10} CPUs {:<4} SCHED_FIFO {}, mlockall {}; over its loop {:.3} s CPU, {} minor / {} major faults",
            info.cpus_ran(),
            rt.fifo.describe(),
            rt.mlockall.describe(),
            w.cpu_s(),
            w.minor_faults,
            w.major_faults
        );
    }
    for e in &x.faults.events {
        let _ = writeln!(
            out,
            "  fault: {:>7.2} s  {:<10} {:<9} {}",
            e.t_s,
            e.role.name(),
            e.event.name(),
            e.detail
        );
    }
    degraded_stretches(&mut out, &x.faults.stretches);
    // "faults" only for what was injected; holding and safe stops also follow a late
    // wake-up or a slow process, which is degradation, not a fault.
    if !x.kills.is_empty() {
        let _ = writeln!(out, "  faults: {} kill(s)", x.kills.len());
    }
    if x.holding_cycles + x.safe_stop_cycles > 0 {
        let _ = writeln!(
            out,
            "  degraded: held the last command {} cycles; safe stop {} time(s), {} cycles",
            x.holding_cycles, x.safe_stops, x.safe_stop_cycles
        );
    }
    // The period, to judge the tail against: a loop slower than it missed its deadline.
    let period = match x.mode {
        Mode::Realtime => format!("the period is {:.0} µs", 1e6 / x.sim.rate_hz),
        Mode::Lockstep => "lockstep: no deadline".to_string(),
    };
    let _ = writeln!(
        out,
        "  latency (µs)           p50      p90      p99    p99.9      max  samples  ({period})"
    );
    for hop in Hop::ALL {
        let v = x.timing[hop];
        if v.samples == 0 {
            let _ = writeln!(
                out,
                "  {:<16} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}  {}",
                hop.label(),
                "n/a",
                "n/a",
                "n/a",
                "n/a",
                "n/a",
                0,
                hop.meaning()
            );
            continue;
        }
        let us = |n: u64| n as f64 / 1000.0;
        let _ = writeln!(
            out,
            "  {:<16} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8}  {}",
            hop.label(),
            us(v.p50_ns),
            us(v.p90_ns),
            us(v.p99_ns),
            us(v.p999_ns),
            us(v.max_ns),
            v.samples,
            hop.meaning()
        );
    }
    let c = x.tick_lateness_corrected;
    if c.samples > x.timing.tick_lateness.samples {
        let us = |n: u64| n as f64 / 1000.0;
        let _ = writeln!(
            out,
            "  {:<16} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8}  (for coordinated omission)",
            "  corrected",
            us(c.p50_ns),
            us(c.p90_ns),
            us(c.p99_ns),
            us(c.p999_ns),
            us(c.max_ns),
            c.samples
        );
    }
    if let Some(k) = x.conditions.as_ref().filter(|k| !k.clean) {
        let _ = writeln!(out, "  warning: the machine was busy during the run: {}", k.notes.join("; "));
    }
    let _ = writeln!(
        out,
        "  wrote {} (summary.json, trajectory.csv, latency-*.hgrm{}{})",
        x.out_dir.display(),
        if x.plotted { ", plots" } else { "" },
        if x.mcap { ", run.mcap" } else { "" }
    );
    out
}

/// The stretches of cycles the loop ran degraded: each on its line when there are few (a
/// fault's own), one line of totals when there are many — on a busy machine each OS hiccup
/// makes one, and a hundred such lines bury the result (`report.html` lists them all).
fn degraded_stretches(out: &mut String, stretches: &[crate::collect::DegradedStretch]) {
    const LISTED: usize = 5;
    let line = |d: &crate::collect::DegradedStretch| {
        format!(
            "from cycle {}: {} cycles ({} holding, {} safe stop, {} coasting, {} stopping; closest {:.3} m){}",
            d.first_cycle,
            d.cycles,
            d.holding,
            d.safe_stop,
            d.coasting,
            d.stopping,
            d.min_clearance_m,
            if d.recovered { ", then normal again" } else { ", not recovered by the end" }
        )
    };
    if stretches.len() <= LISTED {
        for d in stretches {
            let _ = writeln!(out, "  degraded {}", line(d));
        }
        return;
    }
    let cycles: u64 = stretches.iter().map(|d| d.cycles).sum();
    let closest = stretches.iter().map(|d| d.min_clearance_m).fold(f64::INFINITY, f64::min);
    let longest = stretches.iter().max_by_key(|d| d.cycles).expect("more than LISTED stretches");
    let _ = writeln!(
        out,
        "  degraded {} times, {cycles} cycles in all (closest approach while degraded {closest:.3} m); longest {}",
        stretches.len(),
        line(longest)
    );
    let _ = writeln!(out, "    (every stretch: report.html, summary.json faults.stretches)");
}
