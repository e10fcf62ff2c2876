//! What a run's figures are drawn from: a bounded sample of its rows, taken as they stream
//! by (the plotting itself is the `omnifuzz` crate's).
//!
//! ```
//! use omnifuzz_common::record::RowSink;
//! let mut sample = omnifuzz_launcher::sample::PlotRows::default();
//! let mut row = omnifuzz_common::record::CycleRow::default();
//! for cycle in 0..50_000 {
//!     row.cycle = cycle;
//!     row.clearance = if cycle == 12_345 { 0.1 } else { 1.0 };
//!     sample.push_row(row);
//! }
//! let rows = sample.into_rows();
//! assert!(rows.len() <= omnifuzz_launcher::sample::PlotRows::CAPACITY + 1);
//! assert!(rows.iter().any(|r| r.cycle == 12_345), "the closest approach is kept");
//! ```

use omnifuzz_common::record::{CycleRow, RowSink};

/// The rows a run's figures are drawn from, kept as the rows stream by: every n-th (n
/// doubling whenever more than [`PlotRows::CAPACITY`] are kept), plus the closest approach,
/// so a day-long run plots in bounded memory and the marked closest approach is the true
/// one.
#[derive(Debug, Clone)]
pub struct PlotRows {
    rows: Vec<CycleRow>,
    stride: u64,
    seen: u64,
    closest: Option<CycleRow>,
}

impl Default for PlotRows {
    fn default() -> Self {
        PlotRows { rows: Vec::new(), stride: 1, seen: 0, closest: None }
    }
}

impl PlotRows {
    /// The most rows kept.
    pub const CAPACITY: usize = 20_000;

    /// The rows kept, in order, the closest approach among them.
    pub fn into_rows(self) -> Vec<CycleRow> {
        let mut rows = self.rows;
        if let Some(c) = self.closest
            && let Err(at) = rows.binary_search_by_key(&c.cycle, |r| r.cycle)
        {
            rows.insert(at, c);
        }
        rows
    }
}

impl RowSink for PlotRows {
    fn push_row(&mut self, row: CycleRow) {
        if row.clearance.is_finite() && self.closest.is_none_or(|c| row.clearance < c.clearance) {
            self.closest = Some(row);
        }
        if self.seen.is_multiple_of(self.stride) {
            self.rows.push(row);
            if self.rows.len() > Self::CAPACITY {
                let mut i = 0;
                self.rows.retain(|_| {
                    i += 1;
                    i % 2 == 1
                });
                self.stride *= 2;
            }
        }
        self.seen += 1;
    }
}
