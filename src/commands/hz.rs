//! `omnifuzz hz`: the rate and jitter of a running loop's topics, like `ros2 topic hz`.
//!
//! Each topic's rate is taken from the stamps its messages carry — when the plant
//! published the frame, the estimator its estimate, the controller its command — so what is
//! measured is the publisher's timing, not how promptly this tool woke ([`RateMeter`]).

use std::process::ExitCode;

use anyhow::bail;

use crate::tap::{TOPICS, Tapped};

/// `omnifuzz hz`: prints, once a second, each topic's rate and the spread of its periods
/// over the last --window messages, from the stamps the messages carry (when each was
/// published, CLOCK_MONOTONIC). A passive subscriber like `echo`; ends at the plant's end
/// of run, after --duration seconds, or when nothing arrives for --timeout seconds.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The loop and which of its topics to measure.
    #[command(flatten)]
    pub tap: crate::args::TapArgs,
    /// Messages each line's statistics cover (the most recent).
    #[arg(long, default_value_t = 1000)]
    pub window: usize,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Where this tool runs (--cpu).
    #[command(flatten)]
    pub cpu: crate::args::CpuArgs,
}

/// Periods between a topic's last messages.
#[derive(Debug, Clone)]
pub struct RateMeter {
    window: usize,
    last_ns: Option<u64>,
    periods_ns: std::collections::VecDeque<u64>,
    /// Messages seen in all.
    pub count: u64,
}

/// What a [`RateMeter`] says of its window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rate {
    /// Messages per second.
    pub hz: f64,
    /// Mean, shortest, longest period and its standard deviation, ns.
    pub mean_ns: f64,
    /// Shortest period, ns.
    pub min_ns: u64,
    /// Longest period, ns.
    pub max_ns: u64,
    /// Standard deviation of the period, ns.
    pub std_ns: f64,
    /// Periods the window holds.
    pub periods: usize,
}

impl RateMeter {
    /// A meter over the last `window` periods (at least 1).
    pub fn new(window: usize) -> RateMeter {
        RateMeter { window: window.max(1), last_ns: None, periods_ns: Default::default(), count: 0 }
    }

    /// A message stamped `ns`. A stamp that goes back (a restarted publisher's new clock
    /// epoch, a forged message) starts the period over instead of counting a negative one.
    pub fn push(&mut self, ns: u64) {
        self.count += 1;
        if let Some(last) = self.last_ns
            && ns > last
        {
            if self.periods_ns.len() == self.window {
                self.periods_ns.pop_front();
            }
            self.periods_ns.push_back(ns - last);
        }
        self.last_ns = Some(ns);
    }

    /// The window's statistics (none before two messages).
    pub fn rate(&self) -> Option<Rate> {
        let n = self.periods_ns.len();
        if n == 0 {
            return None;
        }
        let mean = self.periods_ns.iter().sum::<u64>() as f64 / n as f64;
        let var = self.periods_ns.iter().map(|&p| (p as f64 - mean).powi(2)).sum::<f64>() / n as f64;
        Some(Rate {
            hz: 1e9 / mean,
            mean_ns: mean,
            min_ns: *self.periods_ns.iter().min().expect("n > 0"),
            max_ns: *self.periods_ns.iter().max().expect("n > 0"),
            std_ns: var.sqrt(),
            periods: n,
        })
    }
}

impl Rate {
    /// One line of the report.
    pub fn line(&self, topic: &str) -> String {
        let ms = |ns: f64| ns / 1e6;
        format!(
            "{topic:<9} {:>9.2} Hz   period mean {:.3} ms  min {:.3}  max {:.3}  std {:.1} µs  (window {})",
            self.hz,
            ms(self.mean_ns),
            ms(self.min_ns as f64),
            ms(self.max_ns as f64),
            self.std_ns / 1e3,
            self.periods
        )
    }
}

/// The stamp a message was published with.
fn published_ns(m: &Tapped) -> (&'static str, u64) {
    match m {
        Tapped::Frame(f) => ("sensor", f.t_sensor_ns),
        Tapped::Estimate(e) => ("estimate", e.t_estimate_ns),
        Tapped::Command(c) => ("command", c.t_command_ns),
    }
}

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let timeout = a.tap.check()?;
    let duration = match a.duration.map(std::time::Duration::try_from_secs_f64) {
        None => None,
        Some(Ok(d)) if !d.is_zero() => Some(d),
        Some(_) => bail!("--duration must be a number of seconds above 0"),
    };
    if a.window < 2 {
        bail!("--window must be at least 2 messages");
    }
    a.cpu.apply()?;
    let (tap, stop) = match a.tap.open("hz: measuring")? {
        Ok(t) => t,
        Err(stopped) => return Ok(stopped),
    };
    let ns = &a.tap.namespace;
    let mut meters: Vec<(&str, RateMeter)> =
        TOPICS.iter().filter(|t| a.tap.wants(t)).map(|t| (*t, RateMeter::new(a.window))).collect();
    let started = std::time::Instant::now();
    let (mut quiet_since, mut shown) = (std::time::Instant::now(), std::time::Instant::now());
    let report = |meters: &[(&str, RateMeter)]| {
        let mut text = String::new();
        for (t, m) in meters {
            match m.rate() {
                Some(r) => text += &format!("{}\n", r.line(t)),
                None => text += &format!("{t:<9} {} messages: no rate yet\n", m.count),
            }
        }
        omnifuzz_launcher::output::print(&text)
    };
    while !stop.requested() && duration.is_none_or(|d| started.elapsed() < d) {
        let got = tap.next(100_000_000)?;
        if got.is_empty() {
            if quiet_since.elapsed() > timeout {
                bail!("no message on namespace '{ns}' for {} s: is a loop running there?", a.tap.timeout);
            }
            continue;
        }
        quiet_since = std::time::Instant::now();
        let ended = got.iter().any(Tapped::is_end_of_run);
        for m in got.iter().filter(|m| !m.is_end_of_run()) {
            let (topic, ns) = published_ns(m);
            if let Some((_, meter)) = meters.iter_mut().find(|(t, _)| *t == topic) {
                meter.push(ns);
            }
        }
        if ended {
            report(&meters)?;
            omnifuzz_launcher::note!("hz: the plant ended its run");
            return Ok(ExitCode::SUCCESS);
        }
        if shown.elapsed().as_secs_f64() >= 1.0 {
            shown = std::time::Instant::now();
            report(&meters)?;
        }
    }
    report(&meters)?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_is_the_publishers_and_a_stamp_going_back_starts_over() {
        let mut m = RateMeter::new(3);
        assert!(m.rate().is_none());
        for ns in [0, 1_000_000, 2_000_000, 3_500_000, 4_500_000] {
            m.push(ns);
        }
        // The window holds the last three periods: 1, 1.5, 1 ms.
        let r = m.rate().unwrap();
        assert_eq!((r.periods, r.min_ns, r.max_ns), (3, 1_000_000, 1_500_000));
        assert!((r.mean_ns - 3.5e6 / 3.0).abs() < 1.0 && (r.hz - 857.142).abs() < 0.01, "{r:?}");
        m.push(100);
        m.push(1_000_100);
        assert_eq!(m.rate().unwrap().max_ns, 1_500_000, "no negative period was counted");
        assert_eq!(m.count, 7);
        assert!(r.line("sensor").starts_with("sensor       857.14 Hz"), "{}", r.line("sensor"));
    }
}
