//! A categorical timeline: one lane per state, a bar wherever the run was in it — how
//! `modes.png` shows the plant's and the controller's modes. A mode is a category, not a
//! number: drawn on a 0–2 axis it made a barcode of spikes; as lanes, each stretch shows
//! where it starts and how long it lasts, and a clean run shows empty lanes saying so.
//!
//! ```
//! use omnifuzz::plot::timeline::spans;
//! // Cycles at 0.0, 0.1, … in state "on" at 0.1 and 0.2, and at the last one.
//! let at = [(0.0, false), (0.1, true), (0.2, true), (0.3, false), (0.4, true)];
//! assert_eq!(spans(&at, 0.1), vec![(0.1, 0.3), (0.4, 0.5)]);
//! ```

use std::path::Path;

use anyhow::Context;
use plotters::prelude::*;

use super::{FONT_FAMILY, ensure_font};

/// One lane: its name, colour, and the `(from, to)` spans of time it was on.
pub struct Lane<'a> {
    /// Shown at its left.
    pub name: &'a str,
    /// Its bars' colour.
    pub color: RGBColor,
    /// When it was on, s.
    pub spans: Vec<(f64, f64)>,
}

/// The spans where `on` held, from `(t, on)` samples a step `dt` apart (each sample
/// covers its step).
pub fn spans(samples: &[(f64, bool)], dt: f64) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    let mut open: Option<f64> = None;
    let mut last = 0.0;
    for &(t, on) in samples {
        match (on, open) {
            (true, None) => open = Some(t),
            (false, Some(from)) => {
                out.push((from, t));
                open = None;
            }
            _ => {}
        }
        last = t;
    }
    if let Some(from) = open {
        out.push((from, last + dt));
    }
    out
}

/// Draws the lanes over `[0, t_end]` to `path` (900 px wide, 60 px a lane).
pub fn timeline_chart(path: &Path, title: &str, lanes: &[Lane], t_end: f64) -> anyhow::Result<()> {
    ensure_font();
    let height = 110 + 60 * lanes.len() as u32;
    let root = BitMapBackend::new(path, (900, height)).into_drawing_area();
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        root.fill(&WHITE)?;
        let n = lanes.len() as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FONT_FAMILY, 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(170)
            .build_cartesian_2d(0.0..t_end.max(1e-9), 0.0..n)?;
        let names: Vec<String> = lanes.iter().rev().map(|l| l.name.to_string()).collect();
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_labels(lanes.len() * 2 + 1)
            .y_label_formatter(&|y| {
                // Labels at the lanes' middles only.
                let i = (y - 0.5).round();
                if (y - 0.5 - i).abs() < 1e-6 && i >= 0.0 {
                    names.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .disable_y_mesh()
            .light_line_style(WHITE)
            .label_style((FONT_FAMILY, 13))
            .draw()?;
        // A stretch of one cycle is a thousandth of a 1 kHz run: at least a pixel and a half
        // wide, or it would vanish.
        let min_w = t_end / 600.0;
        for (k, lane) in lanes.iter().enumerate() {
            let row = n - 1.0 - k as f64;
            chart.draw_series(lane.spans.iter().map(|&(a, b)| {
                Rectangle::new([(a, row + 0.2), (b.max(a + min_w), row + 0.8)], lane.color.filled())
            }))?;
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| anyhow::anyhow!("{e}")).with_context(|| format!("cannot draw {}", path.display()))
}
