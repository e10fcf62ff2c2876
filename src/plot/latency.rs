//! Latency distributions as HdrHistogram-style percentile curves, for `run`'s
//! `latency.png` and the bench's `percentiles.png` alike: the x axis counts nines
//! (labelled 90%, 99%, 99.9%…) so the tail gets the room, the latency axis is logarithmic so
//! one 80 ms outlier cannot flatten tens of microseconds onto zero, and a line marks the
//! period, the budget every hop shares.
//!
//! ```
//! assert_eq!(omnifuzz::plot::latency::nines_label(3.0), "99.9%");
//! ```

use std::path::Path;

use anyhow::Context;
use plotters::prelude::*;

use super::{FONT_FAMILY, PALETTE, draw_legend, ensure_font};

/// "90%", "99.9%"… for a number of nines.
pub fn nines_label(x: f64) -> String {
    if x < 0.5 {
        return "0%".into();
    }
    let q = 100.0 * (1.0 - 10f64.powf(-x));
    let digits = (x.round() as usize).saturating_sub(2);
    format!("{q:.digits$}%")
}

/// The points of a `.hgrm` file as (nines, µs), the 100th percentile and zeros left out
/// (neither has a place on these axes).
pub fn hgrm_points(text: &str) -> Vec<(f64, f64)> {
    omnifuzz_common::latency::parse_hgrm(text)
        .into_iter()
        .filter(|(v, q)| *q < 1.0 && *v > 0.0)
        .map(|(v, q)| (-(1.0 - q).log10(), v))
        .collect()
}

/// One curve: its legend entry and its (nines, µs) points.
pub type Curve<'a> = (&'a str, Vec<(f64, f64)>);

/// Draws the curves to `path` (900×620 PNG), with the period line at `period_us` if given.
/// Draws nothing for no curves.
pub fn percentile_chart(
    path: &Path,
    title: &str,
    curves: &[Curve],
    period_us: Option<f64>,
) -> anyhow::Result<()> {
    ensure_font();
    let all = curves.iter().flat_map(|c| c.1.iter());
    let (x_max, lo, hi) =
        all.fold((1.0f64, f64::INFINITY, 0.0f64), |(x, lo, hi), p| (x.max(p.0), lo.min(p.1), hi.max(p.1)));
    if !lo.is_finite() {
        return Ok(());
    }
    let (lo, hi) = match period_us {
        Some(p) => (lo.min(p), hi.max(p)),
        None => (lo, hi),
    };
    let (y_lo, y_hi) = (lo.max(0.01) / 1.5, hi.max(lo * 2.0) * 1.5);
    let x_hi = x_max.ceil().max(1.0);
    let root = BitMapBackend::new(path, (900, 620)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT_FAMILY, 22))
        .margin(14)
        .margin_right(40)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..x_hi, (y_lo..y_hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("percentile")
        .y_desc("latency (µs, log scale)")
        .x_labels(x_hi as usize + 1)
        .x_label_formatter(&|x| nines_label(*x))
        .y_label_formatter(&|y| format!("{y}"))
        .label_style((FONT_FAMILY, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for (k, (label, pts)) in curves.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))?
            .label(*label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    if let Some(p) = period_us {
        let grey = RGBColor(90, 90, 90);
        chart
            .draw_series(DashedLineSeries::new(vec![(0.0, p), (x_hi, p)], 8, 5, grey.stroke_width(1)))?
            .label(format!("period ({p} µs)"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(1)));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    root.present().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Draws `latency.png` from the `latency-*.hgrm` files `run` wrote in `dir`; the period
/// line only for a clocked run (`rate_hz`: a lockstep run has no period to meet).
pub fn plot_latency(dir: &Path, name: &str, mode: &str, rate_hz: Option<f64>) -> anyhow::Result<()> {
    let curves: Vec<Curve> = omnifuzz_common::latency::Hop::ALL
        .iter()
        .filter_map(|hop| {
            let text = std::fs::read_to_string(dir.join(format!("latency-{}.hgrm", hop.name()))).ok()?;
            let pts = hgrm_points(&text);
            (!pts.is_empty()).then_some((hop.label(), pts))
        })
        .collect();
    let title = match rate_hz {
        Some(r) => format!("{name} ({mode}, {r} Hz): latency by percentile"),
        None => format!("{name} ({mode}): latency by percentile"),
    };
    percentile_chart(&dir.join("latency.png"), &title, &curves, rate_hz.map(|r| 1e6 / r))
}

/// Draws `latency-over-time.png` from the run's `latency.hlog`: a panel per hop, its
/// per-second median, p99 and maximum against the run's time, so a stall shows when it
/// happened (the percentile curves say only that it did). Nothing without a log.
pub fn plot_latency_over_time(
    dir: &Path,
    name: &str,
    mode: &str,
    rate_hz: Option<f64>,
) -> anyhow::Result<()> {
    let log = dir.join("latency.hlog");
    if !log.is_file() {
        return Ok(());
    }
    let intervals = omnifuzz_launcher::hlog::read_intervals(&log)?;
    let hops: Vec<(&str, Vec<&omnifuzz_launcher::hlog::Interval>)> = omnifuzz_common::latency::Hop::ALL
        .iter()
        .map(|h| {
            (h.label(), intervals.iter().filter(|i| i.hop == h.name() && i.count > 0).collect::<Vec<_>>())
        })
        .filter(|(_, v)| !v.is_empty())
        .collect();
    if hops.is_empty() {
        return Ok(());
    }
    ensure_font();
    let path = dir.join("latency-over-time.png");
    let t_end = intervals.iter().map(|i| i.start_s + 1.0).fold(1.0, f64::max);
    let period_us = rate_hz.map(|r| 1e6 / r);
    let root = BitMapBackend::new(&path, (900, 60 + 190 * hops.len() as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let title = match rate_hz {
        Some(r) => format!("{name} ({mode}, {r} Hz): latency per second — median, p99, max"),
        None => format!("{name} ({mode}): latency per second — median, p99, max"),
    };
    let (top, rest) = root.split_vertically(44);
    top.titled(&title, (FONT_FAMILY, 20))?;
    let panels = rest.split_evenly((hops.len(), 1));
    let us = |ns: u64| (ns as f64 / 1e3).max(0.01);
    for (panel, (label, iv)) in panels.iter().zip(&hops) {
        let hi = iv.iter().map(|i| us(i.max_ns)).fold(period_us.unwrap_or(1.0), f64::max) * 1.5;
        let lo = iv
            .iter()
            .map(|i| us(i.p50_ns))
            .fold(f64::INFINITY, f64::min)
            .min(period_us.unwrap_or(f64::INFINITY))
            / 1.5;
        let mut chart = ChartBuilder::on(panel)
            .margin(8)
            .margin_right(40)
            .x_label_area_size(30)
            .y_label_area_size(64)
            .caption(*label, (FONT_FAMILY, 15))
            .build_cartesian_2d(0.0..t_end, (lo.max(0.01)..hi).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("t (s since the first tick)")
            .y_desc("µs (log)")
            .y_label_formatter(&|y| format!("{y}"))
            .label_style((FONT_FAMILY, 12))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        let series = |f: fn(&omnifuzz_launcher::hlog::Interval) -> u64| -> Vec<(f64, f64)> {
            iv.iter().map(|i| (i.start_s + 0.5, us(f(i)))).collect()
        };
        for (k, (what, pts)) in
            [("median", series(|i| i.p50_ns)), ("p99", series(|i| i.p99_ns)), ("max", series(|i| i.max_ns))]
                .into_iter()
                .enumerate()
        {
            let color = PALETTE[k % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))?
                .label(what)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 2, color.filled())))?;
        }
        if let Some(p) = period_us {
            let grey = RGBColor(90, 90, 90);
            chart
                .draw_series(DashedLineSeries::new(vec![(0.0, p), (t_end, p)], 8, 5, grey.stroke_width(1)))?
                .label("period")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(1)));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    root.present().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn nines_read_as_percentiles() {
        assert_eq!(super::nines_label(0.0), "0%");
        assert_eq!(super::nines_label(1.0), "90%");
        assert_eq!(super::nines_label(2.0), "99%");
        assert_eq!(super::nines_label(3.0), "99.9%");
        assert_eq!(super::nines_label(5.0), "99.999%");
    }
}
