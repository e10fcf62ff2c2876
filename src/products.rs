//! What `omnifuzz` makes of a loop run once the launcher has collected it: the paper's
//! figures, the latency plots and `run.mcap` — the drawing the launcher crate leaves out.
//!
//! ```no_run
//! use omnifuzz_launcher::RunOptions;
//! let o = RunOptions { duration: Some(2.0), mcap: true, ..RunOptions::new("case-a") };
//! let summary = omnifuzz_launcher::run(&o, &omnifuzz::products::Standard)?;
//! assert!(summary.plotted && summary.mcap);
//! # Ok::<(), anyhow::Error>(())
//! ```

use omnifuzz_launcher::LoopSummary;
use omnifuzz_launcher::run::{Collected, Products};

/// The plots (when the run asks for them and has rows) and `run.mcap` (when asked).
pub struct Standard;

impl Products for Standard {
    fn write(&self, run: &Collected<'_>, summary: &mut LoopSummary) -> anyhow::Result<()> {
        let (o, s, out) = (run.options, run.scenario, run.out);
        if o.plots && !run.rows.is_empty() {
            crate::plot::run::plot_run(s, &run.rows, summary.sim.outcome, out)?;
            let clocked = (o.mode == omnifuzz_common::mode::Mode::Realtime).then_some(s.rate_hz);
            crate::plot::latency::plot_latency(out, &s.name, o.mode.name(), clocked)?;
            crate::plot::latency::plot_latency_over_time(out, &s.name, o.mode.name(), clocked)?;
            summary.plotted = true;
        }
        if o.mcap {
            crate::mcap::export(out, s, &out.join("run.mcap"))?;
            summary.mcap = true;
        }
        Ok(())
    }
}
