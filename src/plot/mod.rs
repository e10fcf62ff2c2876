//! PNG plots, drawn with `plotters` on its pure-Rust bitmap backend.
//!
//! Text is rendered with `ab_glyph` from a font bundled in the binary (DejaVu Sans, see
//! `assets/fonts/`), so plotting needs no fontconfig or freetype on the machine: a fresh
//! checkout builds and plots with nothing but cargo.

pub mod fis;
pub mod latency;
pub mod run;
pub mod timeline;

use std::path::Path;
use std::sync::Once;

use anyhow::Context;
use plotters::prelude::*;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
/// The family name every chart asks for; it maps to the bundled font.
pub const FONT_FAMILY: &str = "sans-serif";

/// Registers the bundled font with plotters (once per process).
pub fn ensure_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bundled file is a valid TrueType font; failure here is a build defect.
        plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT)
            .unwrap_or_else(|_| panic!("bundled font failed to load"));
    });
}

/// Colours for successive series, readable on white.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// One named curve of a line chart.
pub struct Series<'a> {
    /// Its legend entry.
    pub name: &'a str,
    /// Its points.
    pub points: Vec<(f64, f64)>,
    /// Its colour.
    pub color: RGBColor,
    /// Draw dots instead of a line (for noisy measurements, say).
    pub dots: bool,
}

/// Axis labels and title of a chart.
pub struct Labels<'a> {
    /// The chart's title.
    pub title: &'a str,
    /// The x axis.
    pub x: &'a str,
    /// The y axis.
    pub y: &'a str,
}

fn padded(lo: f64, hi: f64) -> (f64, f64) {
    let (lo, hi) = if lo.is_finite() && hi.is_finite() { (lo, hi) } else { (0.0, 1.0) };
    let span = (hi - lo).abs().max(1e-9);
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// Draws an x–y line chart with a legend to `path` (800×600 PNG). `x_range`/`y_range`
/// default to the data's extent.
pub fn line_chart(
    path: &Path,
    labels: &Labels,
    series: &[Series],
    x_range: Option<(f64, f64)>,
    y_range: Option<(f64, f64)>,
    equal_aspect: bool,
) -> anyhow::Result<()> {
    ensure_font();
    let ext = |f: fn(&(f64, f64)) -> f64| {
        let vals = series.iter().flat_map(|s| s.points.iter().map(f)).filter(|v| v.is_finite());
        vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)))
    };
    let (mut xr, mut yr) = (
        x_range.unwrap_or_else(|| {
            let (a, b) = ext(|p| p.0);
            padded(a, b)
        }),
        y_range.unwrap_or_else(|| {
            let (a, b) = ext(|p| p.1);
            padded(a, b)
        }),
    );
    let (w, h) = (800u32, 600u32);
    if equal_aspect {
        // Same metres per pixel on both axes, so a circle looks like one.
        let (pw, ph) = (w as f64 - 90.0, h as f64 - 100.0);
        let scale = ((xr.1 - xr.0) / pw).max((yr.1 - yr.0) / ph);
        let (cx, cy) = (0.5 * (xr.0 + xr.1), 0.5 * (yr.0 + yr.1));
        xr = (cx - 0.5 * scale * pw, cx + 0.5 * scale * pw);
        yr = (cy - 0.5 * scale * ph, cy + 0.5 * scale * ph);
    }
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(labels.title, (FONT_FAMILY, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
    chart
        .configure_mesh()
        .x_desc(labels.x)
        .y_desc(labels.y)
        .label_style((FONT_FAMILY, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .x_label_formatter(&|v| tick(*v, xr.1 - xr.0))
        .y_label_formatter(&|v| tick(*v, yr.1 - yr.0))
        .draw()?;
    for s in series {
        draw_curve(&mut chart, s, if s.points.len() < 10 { 5 } else { 1 }, 2)?;
    }
    let points = series.iter().flat_map(|s| s.points.iter().copied());
    draw_legend(&mut chart, emptiest_corner(points, xr, yr))?;
    root.present().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// A shaded band between two curves sampled at the same x (a ±2σ envelope, say).
pub struct Band<'a> {
    /// Its legend entry.
    pub name: &'a str,
    /// (x, lower, upper) points.
    pub points: Vec<(f64, f64, f64)>,
    /// Its colour (drawn translucent).
    pub color: RGBColor,
}

/// A dashed horizontal reference line (a bound, a limit).
pub struct Level<'a> {
    /// Its legend entry (shared by lines of the same name: only the first is listed).
    pub name: &'a str,
    /// Where it is.
    pub y: f64,
    /// Its colour.
    pub color: RGBColor,
}

/// Draws bands, then series, then reference levels over a time axis to `path` (1000×500
/// PNG): what the estimate-error, NIS and control plots share.
pub fn band_chart(
    path: &Path,
    labels: &Labels,
    series: &[Series],
    bands: &[Band],
    levels: &[Level],
) -> anyhow::Result<()> {
    ensure_font();
    let xs = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .chain(bands.iter().flat_map(|b| b.points.iter().map(|p| p.0)))
        .filter(|v| v.is_finite());
    let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let ys = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .chain(bands.iter().flat_map(|b| b.points.iter().flat_map(|p| [p.1, p.2])))
        .chain(levels.iter().map(|l| l.y))
        .filter(|v| v.is_finite());
    let (y0, y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (xr, mut yr) = (padded(x0, x1), padded(y0, y1));
    // The legend in the corner with the fewest points; where every corner has some (a
    // cloud of NIS values), in headroom above them instead.
    let points = || {
        series
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .chain(bands.iter().flat_map(|b| b.points.iter().flat_map(|p| [(p.0, p.1), (p.0, p.2)])))
            // A level line crosses both corners of its height.
            .chain(levels.iter().flat_map(|l| [(xr.0, l.y), (xr.1, l.y)]))
    };
    let legend = match emptiest_corner_counted(points(), xr, yr) {
        (corner, 0) => corner,
        _ => {
            yr.1 += 0.3 * (yr.1 - yr.0);
            SeriesLabelPosition::UpperRight
        }
    };
    let root = BitMapBackend::new(path, (1000, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(labels.title, (FONT_FAMILY, 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
    chart
        .configure_mesh()
        .x_desc(labels.x)
        .y_desc(labels.y)
        .label_style((FONT_FAMILY, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .x_label_formatter(&|v| tick(*v, xr.1 - xr.0))
        .y_label_formatter(&|v| tick(*v, yr.1 - yr.0))
        .draw()?;
    for b in bands {
        let color = b.color;
        let fine = |p: &&(f64, f64, f64)| p.0.is_finite() && p.1.is_finite() && p.2.is_finite();
        let upper = b.points.iter().filter(fine).map(|p| (p.0, p.2));
        let lower: Vec<(f64, f64)> = b.points.iter().filter(fine).map(|p| (p.0, p.1)).collect();
        let outline: Vec<(f64, f64)> = upper.chain(lower.into_iter().rev()).collect();
        chart
            .draw_series(std::iter::once(Polygon::new(outline, color.mix(0.25).filled())))?
            .label(b.name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], color.mix(0.25).filled()));
    }
    for s in series {
        draw_curve(&mut chart, s, 1, 1)?;
    }
    let mut named: Vec<&str> = Vec::new();
    for l in levels {
        let color = l.color;
        let drawn = chart.draw_series(DashedLineSeries::new(
            vec![(xr.0, l.y), (xr.1, l.y)],
            8,
            5,
            color.stroke_width(1),
        ))?;
        if !named.contains(&l.name) {
            named.push(l.name);
            drawn
                .label(l.name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(1)));
        }
    }
    draw_legend(&mut chart, legend)?;
    root.present().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// An axis tick's label on an axis `span` long: the value to six significant places,
/// shortest form, and never "-0" (a tick at zero that came out as -0.0, or as -3e-17 of
/// rounding on an axis metres long).
pub fn tick(v: f64, span: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    let v = if v.abs() <= span.abs() * 1e-9 { 0.0 } else { v };
    let r: f64 = format!("{v:.6e}").parse().unwrap_or(v);
    if r == 0.0 { "0".to_string() } else { format!("{r}") }
}

/// The corner of the plot area (each 40 % wide, 30 % high) with the fewest of `points` in
/// it, where the legend hides the least data; the upper right on a tie.
pub fn emptiest_corner(
    points: impl Iterator<Item = (f64, f64)>,
    x: (f64, f64),
    y: (f64, f64),
) -> SeriesLabelPosition {
    emptiest_corner_counted(points, x, y).0
}

/// [`emptiest_corner`], and how many of the points are in it.
fn emptiest_corner_counted(
    points: impl Iterator<Item = (f64, f64)>,
    x: (f64, f64),
    y: (f64, f64),
) -> (SeriesLabelPosition, usize) {
    use SeriesLabelPosition::{LowerLeft, LowerRight, UpperLeft, UpperRight};
    let mut count = [0usize; 4];
    let (w, h) = (x.1 - x.0, y.1 - y.0);
    for (px, py) in points.filter(|p| p.0.is_finite() && p.1.is_finite()) {
        let (fx, fy) = ((px - x.0) / w, (py - y.0) / h);
        let (left, right, top, bottom) = (fx < 0.4, fx > 0.6, fy > 0.7, fy < 0.3);
        for (k, inside) in [(0, top && right), (1, top && left), (2, bottom && right), (3, bottom && left)] {
            count[k] += inside as usize;
        }
    }
    let best = (0..4).min_by_key(|&k| (count[k], k)).unwrap_or(0);
    ([UpperRight, UpperLeft, LowerRight, LowerLeft][best].clone(), count[best])
}

/// Draws one series (its finite points) with its legend entry: dots of radius `dot`, or a
/// line `width` pixels wide.
fn draw_curve(
    chart: &mut ChartContext<
        '_,
        BitMapBackend<'_>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    s: &Series,
    dot: u32,
    width: u32,
) -> anyhow::Result<()> {
    let color = s.color;
    let pts = s.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite());
    if s.dots {
        chart
            .draw_series(pts.map(|p| Circle::new(p, dot, color.filled())))?
            .label(s.name)
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, color.filled()));
    } else {
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(width)))?
            .label(s.name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    Ok(())
}

/// The legend every chart here uses: the series labels in a framed, translucent box.
pub fn draw_legend<'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, CT>,
    position: SeriesLabelPosition,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .label_font((FONT_FAMILY, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(position)
        .draw()?;
    Ok(())
}

/// Draws `value(x, y)` over a grid as a colour map with a colour bar (800×650 PNG).
pub fn heatmap(
    path: &Path,
    labels: &Labels,
    x_range: (f64, f64),
    y_range: (f64, f64),
    resolution: usize,
    value_label: &str,
    mut value: impl FnMut(f64, f64) -> anyhow::Result<f64>,
) -> anyhow::Result<()> {
    use plotters::style::colors::colormaps::ViridisRGB;
    ensure_font();
    let n = resolution.max(2);
    let step = |r: (f64, f64), i: usize| r.0 + (r.1 - r.0) * i as f64 / (n - 1) as f64;
    let mut grid = vec![0.0; n * n];
    for j in 0..n {
        for i in 0..n {
            grid[j * n + i] = value(step(x_range, i), step(y_range, j))?;
        }
    }
    let (lo, hi) = grid.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let hi = if hi > lo { hi } else { lo + 1.0 };
    let root = BitMapBackend::new(path, (800, 650)).into_drawing_area();
    root.fill(&WHITE)?;
    let (main, bar) = root.split_horizontally(690);
    let mut chart = ChartBuilder::on(&main)
        .caption(labels.title, (FONT_FAMILY, 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)?;
    chart
        .configure_mesh()
        .x_desc(labels.x)
        .y_desc(labels.y)
        .label_style((FONT_FAMILY, 14))
        .disable_mesh()
        .draw()?;
    let (dx, dy) = ((x_range.1 - x_range.0) / (n - 1) as f64, (y_range.1 - y_range.0) / (n - 1) as f64);
    chart.draw_series((0..n * n).map(|k| {
        let (i, j) = (k % n, k / n);
        let (x, y) = (step(x_range, i), step(y_range, j));
        let c = ViridisRGB.get_color_normalized(grid[k] as f32, lo as f32, hi as f32);
        Rectangle::new([(x - dx / 2.0, y - dy / 2.0), (x + dx / 2.0, y + dy / 2.0)], c.filled())
    }))?;
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(50)
        .margin_bottom(52)
        .margin_right(10)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..1.0, lo..hi)?;
    cb.configure_mesh()
        .disable_x_axis()
        .disable_mesh()
        .y_desc(value_label)
        .label_style((FONT_FAMILY, 12))
        .draw()?;
    let m = 200;
    cb.draw_series((0..m).map(|k| {
        let (a, b) = (lo + (hi - lo) * k as f64 / m as f64, lo + (hi - lo) * (k + 1) as f64 / m as f64);
        let c = ViridisRGB.get_color_normalized(a as f32, lo as f32, hi as f32);
        Rectangle::new([(0.0, a), (1.0, b)], c.filled())
    }))?;
    root.present().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tick_at_zero_is_zero_never_minus_zero_and_others_keep_their_value() {
        assert_eq!(tick(-0.0, 2.0), "0");
        assert_eq!(tick(-2.7755575615628914e-17, 2.0), "0");
        assert_eq!(tick(-0.25, 2.0), "-0.25");
        assert_eq!(tick(0.1 + 0.2, 2.0), "0.3");
        assert_eq!(tick(1500.0, 3000.0), "1500");
        assert_eq!(tick(2e-12, 1e-11), "0.000000000002");
    }

    #[test]
    fn the_legend_goes_where_the_points_are_not() {
        let top_right: Vec<(f64, f64)> = (0..50).map(|i| (9.0 + i as f64 * 0.01, 9.5)).collect();
        let c = emptiest_corner(top_right.iter().copied(), (0.0, 10.0), (0.0, 10.0));
        assert!(matches!(c, SeriesLabelPosition::UpperLeft), "{c:?}");
        let c = emptiest_corner(std::iter::empty(), (0.0, 10.0), (0.0, 10.0));
        assert!(matches!(c, SeriesLabelPosition::UpperRight), "{c:?}");
    }
}
