//! The latency distributions of a loop run as HdrHistogram-style percentile curves: the
//! x axis counts "nines" (90% → 1, 99% → 2, 99.9% → 3), so the tail is readable.

use std::path::Path;

use super::{Labels, PALETTE, Series, line_chart};

/// Draws `latency.png` from the `latency-*.hgrm` files in `dir`.
pub fn plot_latency(dir: &Path, name: &str, mode: &str) -> anyhow::Result<()> {
    let mut series = Vec::new();
    for (k, hop) in omnifuzz_common::latency::Hop::ALL.iter().enumerate() {
        let Ok(text) = std::fs::read_to_string(dir.join(format!("latency-{}.hgrm", hop.name()))) else {
            continue;
        };
        let points: Vec<(f64, f64)> = omnifuzz_common::latency::parse_hgrm(&text)
            .into_iter()
            .filter(|(_, q)| *q < 1.0)
            .map(|(v, q)| (-(1.0 - q).log10(), v))
            .collect();
        if !points.is_empty() {
            series.push(Series { name: hop.label(), points, color: PALETTE[k % PALETTE.len()], dots: false });
        }
    }
    let title = format!("{name} ({mode}): latency by percentile");
    line_chart(
        &dir.join("latency.png"),
        &Labels {
            title: &title, x: "percentile, in nines (1 = 90%, 2 = 99%, 3 = 99.9%)", y: "latency (µs)"
        },
        &series,
        None,
        None,
        false,
    )
}
