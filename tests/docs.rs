//! `docs/logs.md` documents every column of every CSV the project writes; these tests hold
//! each table to the header the code actually writes, so a column added, removed or
//! reordered in the code fails here until the docs say so.

use omnifuzz_common::record::{MEASUREMENTS_HEADER, TIMING_HEADER, TRAJECTORY_HEADER};

/// The backticked names in the first cell of each row of the first table under the
/// heading that starts with `heading`, in order.
fn documented_columns(heading: &str) -> Vec<String> {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/logs.md")).unwrap();
    let section = text
        .split("\n## ")
        .find(|s| s.starts_with(heading))
        .unwrap_or_else(|| panic!("docs/logs.md has no section '## {heading}'"));
    let rows: Vec<&str> = section
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .skip(2) // the header row and the |---| row
        .collect();
    assert!(!rows.is_empty(), "no table under '## {heading}'");
    rows.iter()
        .flat_map(|row| {
            let first = row.split('|').nth(1).unwrap_or("");
            first.split('`').skip(1).step_by(2).map(str::to_string).collect::<Vec<_>>()
        })
        .collect()
}

fn columns(header: &str) -> Vec<String> {
    header.split(',').map(str::to_string).collect()
}

#[test]
fn every_trajectory_column_is_documented_in_order() {
    assert_eq!(documented_columns("`trajectory.csv`"), columns(TRAJECTORY_HEADER));
}

#[test]
fn every_measurement_column_is_documented_in_order() {
    assert_eq!(documented_columns("`measurements.csv`"), columns(MEASUREMENTS_HEADER));
}

#[test]
fn every_replay_column_is_documented_in_order() {
    assert_eq!(documented_columns("`omnifuzz ekf replay` output"), columns(&omnifuzz::replay::header()));
}

#[test]
fn every_timing_column_is_documented_in_order() {
    assert_eq!(documented_columns("`timing.csv`"), columns(TIMING_HEADER));
}

#[test]
fn every_sweep_column_is_documented_in_order() {
    assert_eq!(documented_columns("`omnifuzz sweep`"), columns(omnifuzz::sweep::report::CSV_HEADER));
}
