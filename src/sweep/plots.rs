//! `sweep.png`: the controllers side by side — success rate per family with its 95 %
//! interval, and over the conflicts the distributions (empirical CDFs) of the minimum
//! clearance and of the time to goal.

use std::path::{Path, PathBuf};

use anyhow::Context;
use plotters::prelude::*;

use super::report::{Aggregates, Record};
use crate::plot::{FONT_FAMILY, PALETTE, draw_legend, ensure_font};

/// Draws `sweep.png` into `dir`; returns its path.
pub fn plot_sweep(
    dir: &Path,
    a: &Aggregates,
    records: &[Record],
    controllers: &[String],
) -> anyhow::Result<PathBuf> {
    ensure_font();
    let path = dir.join("sweep.png");
    let of = |f: fn(&Record) -> Option<f64>| -> Vec<Vec<f64>> {
        let conflict = |r: &&Record, c: &String| &r.controller == c && r.family != "control";
        controllers
            .iter()
            .map(|c| records.iter().filter(|r| conflict(r, c)).filter_map(f).collect())
            .collect()
    };
    {
        let root = BitMapBackend::new(&path, (1500, 520)).into_drawing_area();
        root.fill(&WHITE)?;
        let panels = root.split_evenly((1, 3));
        success_panel(&panels[0], a, controllers)?;
        let clearance = of(|r| Some(r.min_clearance_m));
        cdf_panel(
            &panels[1],
            "Minimum clearance, conflicts",
            "clearance (m)",
            controllers,
            &clearance,
            Some((-0.1, 2.0)),
        )?;
        let times = of(|r| r.time_to_goal_s);
        cdf_panel(&panels[2], "Time to goal, conflicts reached", "time (s)", controllers, &times, None)?;
        root.present().with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(path)
}

fn success_panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    a: &Aggregates,
    controllers: &[String],
) -> anyhow::Result<()> {
    let mut groups: Vec<String> = Vec::new();
    for g in a.groups.iter().filter(|g| g.group.starts_with("family:")) {
        if !groups.contains(&g.group) {
            groups.push(g.group.clone());
        }
    }
    let floor = a
        .groups
        .iter()
        .filter(|g| groups.contains(&g.group))
        .map(|g| g.success_ci95.0)
        .filter(|x| x.is_finite())
        .fold(1.0f64, f64::min);
    // Zoom in on what differs: from a round figure below the lowest interval to 100 %.
    let lo = ((floor * 100.0 - 5.0) / 10.0).floor().clamp(0.0, 9.0) * 10.0;
    let n = groups.len().max(1) as f64;
    // Bars fill the plot from its floor: the legend goes in a band of headroom above 100 %,
    // where no bar or interval is (its axis unlabelled).
    let top = 100.5 + 0.32 * (100.5 - lo);
    let mut chart = ChartBuilder::on(area)
        .caption("Success rate per family (95% CI)", (FONT_FAMILY, 18))
        .margin(12)
        .x_label_area_size(120)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..n, lo..top)?;
    let names = groups.clone();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(groups.len().max(1) * 2 + 1)
        .x_label_formatter(&move |x| {
            let i = x.floor() as usize;
            if (x - x.floor() - 0.5).abs() < 0.01 && i < names.len() {
                // Stood on end, a label is centred on its tick: as many spaces before it
                // as it has letters put it wholly below the axis.
                let name = names[i].trim_start_matches("family:");
                format!("{}{name}", " ".repeat(name.chars().count() + 4))
            } else {
                String::new()
            }
        })
        .y_desc("reached (%)")
        .y_label_formatter(&|y| if *y <= 100.5 { crate::plot::tick(*y, top - lo) } else { String::new() })
        .label_style((FONT_FAMILY, 13))
        // A dozen family names side by side run into each other: stood on end.
        .x_label_style(TextStyle::from((FONT_FAMILY, 12)).transform(FontTransform::Rotate90))
        .draw()?;
    let width = 0.8 / controllers.len().max(1) as f64;
    for (ci, c) in controllers.iter().enumerate() {
        let color = PALETTE[ci % PALETTE.len()];
        let bars: Vec<(f64, f64, (f64, f64))> = groups
            .iter()
            .enumerate()
            .filter_map(|(gi, g)| {
                let s = a.groups.iter().find(|s| &s.controller == c && &s.group == g)?;
                Some((gi as f64 + 0.1 + width * ci as f64, 100.0 * s.success_rate, s.success_ci95))
            })
            .collect();
        chart
            .draw_series(
                bars.iter()
                    .map(|(x, y, _)| Rectangle::new([(*x, lo), (*x + width * 0.9, *y)], color.filled())),
            )?
            .label(c.as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled()));
        chart.draw_series(bars.iter().map(|(x, _, (l, h))| {
            let mid = x + width * 0.45;
            PathElement::new(vec![(mid, 100.0 * l), (mid, 100.0 * h)], BLACK.stroke_width(2))
        }))?;
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight)
}

fn cdf_panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    title: &str,
    x_desc: &str,
    controllers: &[String],
    values: &[Vec<f64>],
    x_range: Option<(f64, f64)>,
) -> anyhow::Result<()> {
    let all = values.iter().flatten().copied().filter(|v| v.is_finite());
    let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = x_range.unwrap_or(if lo < hi { (lo, hi) } else { (0.0, 1.0) });
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT_FAMILY, 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(lo..hi, 0.0..1.0)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("fraction of runs")
        .label_style((FONT_FAMILY, 13))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for (ci, (c, v)) in controllers.iter().zip(values).enumerate() {
        let color = PALETTE[ci % PALETTE.len()];
        let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        let n = v.len().max(1) as f64;
        let points = v.iter().enumerate().map(|(i, x)| (x.clamp(lo, hi), (i + 1) as f64 / n));
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(2)))?
            .label(c.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    draw_legend(&mut chart, SeriesLabelPosition::LowerRight)
}
