//! The benchmark's plots: per rate, the latency percentile curves of the loop against
//! its floors (HdrHistogram style: the x axis counts nines, so the tail gets the room);
//! over all rates, deadline misses against the timer floor's late wake-ups.

use std::path::Path;

use anyhow::Context;
use plotters::prelude::*;

use super::RateResult;
use crate::plot::latency::{Curve, hgrm_points, percentile_chart};
use crate::plot::{FONT_FAMILY, PALETTE, draw_legend, ensure_font};

/// The distributions drawn, in legend order, with their `.hgrm` names.
const CURVES: [(&str, &str); 8] = [
    ("timer_floor", "timer floor"),
    ("raw_hop", "raw hop"),
    ("raw_ring", "raw ring"),
    ("estimator_hop", "estimator hop"),
    ("controller_hop", "controller hop"),
    ("return_hop", "return hop"),
    ("loop", "loop"),
    ("tick_lateness", "tick lateness"),
];

/// Draws `<dir>/percentiles.png` from the `.hgrm` files in `dir`, with the period line.
pub fn percentiles(dir: &Path, rate: f64) -> anyhow::Result<()> {
    let curves: Vec<Curve> = CURVES
        .iter()
        .filter_map(|(file, label)| {
            let text = std::fs::read_to_string(dir.join(format!("{file}.hgrm"))).ok()?;
            let pts = hgrm_points(&text);
            (!pts.is_empty()).then_some((*label, pts))
        })
        .collect();
    let title = format!("{rate} Hz: latency by percentile");
    percentile_chart(&dir.join("percentiles.png"), &title, &curves, Some(1e6 / rate))
}

/// A log axis's tick label: only the 1-2-5 values (1000, 2000, 5000, 10000…), so the
/// labels between them don't run into each other.
fn round_label(x: f64) -> String {
    if x <= 0.0 {
        return String::new();
    }
    let mag = 10f64.powf(x.log10().floor());
    let lead = x / mag;
    if [1.0, 2.0, 5.0].iter().any(|d| (lead - d).abs() < 1e-6) { format!("{x:.0}") } else { String::new() }
}

/// Draws `<out>/misses.png`: the loop's and the raw ring's deadline-miss rates and the
/// timer floor's rate of wake-ups a period or more late, against the loop rate, with the
/// 0.1% line.
pub fn misses(out: &Path, rates: &[RateResult]) -> anyhow::Result<()> {
    ensure_font();
    let pct = |f: fn(&RateResult) -> Option<f64>| -> Vec<(f64, f64)> {
        rates.iter().filter_map(|r| f(r).map(|v| (r.rate_hz, 100.0 * v))).collect()
    };
    let loop_pts = pct(|r| (r.loop_ticks > 0).then_some(r.miss_rate));
    let floor_pts = pct(|r| (r.timer_floor_ticks > 0).then_some(r.timer_floor_late_rate));
    let ring_pts = pct(|r| (r.raw_ring_ticks > 0).then_some(r.raw_ring_miss_rate));
    let x_lo = rates.iter().map(|r| r.rate_hz).fold(f64::INFINITY, f64::min);
    let x_hi = rates.iter().map(|r| r.rate_hz).fold(0.0, f64::max);
    let (x_lo, x_hi) = if x_hi > x_lo { (x_lo / 1.3, x_hi * 1.3) } else { (x_lo / 2.0, x_lo * 2.0) };
    let y_hi = loop_pts.iter().chain(&floor_pts).chain(&ring_pts).map(|p| p.1).fold(0.15, f64::max) * 1.15;
    let path = out.join("misses.png");
    let root = BitMapBackend::new(&path, (800, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption("deadline misses against rate", (FONT_FAMILY, 22))
        .margin(14)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d((x_lo..x_hi).log_scale(), 0.0..y_hi)?;
    chart
        .configure_mesh()
        .x_desc("loop rate (Hz, log scale)")
        .y_desc("% of periods")
        .x_label_formatter(&|x| round_label(*x))
        .label_style((FONT_FAMILY, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    chart
        .draw_series(LineSeries::new([(x_lo, 0.1), (x_hi, 0.1)], RGBColor(90, 90, 90).stroke_width(2)))?
        .label("0.1% of periods")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(90, 90, 90).stroke_width(2)));
    // The legend where no point is (on the log axis as drawn): over the raw ring's point
    // at the lowest rate, the upper left hid it.
    let log = |p: &(f64, f64)| (p.0.log10(), p.1);
    let corner = crate::plot::emptiest_corner(
        loop_pts
            .iter()
            .chain(&floor_pts)
            .chain(&ring_pts)
            .map(log)
            .chain([(x_lo.log10(), 0.1), (x_hi.log10(), 0.1)]),
        (x_lo.log10(), x_hi.log10()),
        (0.0, y_hi),
    );
    // The loop drawn last, as a filled dot inside the others' rings: at one rate the three
    // often coincide, and a dot drawn over the loop's hid it.
    for (label, pts, color, size, filled) in [
        ("raw ring: deadline misses", ring_pts, PALETTE[2], 11, false),
        ("timer floor: wake-ups ≥ 1 period late", floor_pts, PALETTE[0], 8, false),
        ("loop: deadline misses", loop_pts, PALETTE[1], 5, true),
    ] {
        let style = if filled { color.filled() } else { color.stroke_width(2) };
        chart.draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?;
        chart
            .draw_series(pts.into_iter().map(|p| Circle::new(p, size, style)))?
            .label(label)
            .legend(move |(x, y)| Circle::new((x + 10, y), size.min(6), style));
    }
    draw_legend(&mut chart, corner)?;
    root.present().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn log_axis_labels_only_the_1_2_5_values() {
        assert_eq!(super::round_label(2000.0), "2000");
        assert_eq!(super::round_label(10000.0), "10000");
        assert_eq!(super::round_label(7000.0), "");
    }
}
