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

/// The `omnifuzz …` command lines of the fenced blocks of README.md, docs/*.md and the
/// examples' READMEs (after `cargo run --release [--features …] --` too; `\` continued,
/// comments, pipes, redirections and `&&` cut), each with the file and line it is on.
fn documented_command_lines() -> Vec<(String, Vec<String>)> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![root.join("README.md")];
    for dir in ["docs", "examples/python-controller"] {
        for e in std::fs::read_dir(root.join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "md") {
                files.push(p);
            }
        }
    }
    let mut lines = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let (mut fenced, mut in_block, mut joined, mut at) = (false, false, String::new(), 0);
        for (i, line) in text.lines().enumerate() {
            if let Some(info) = line.trim_start().strip_prefix("```") {
                // Shell blocks (untagged ones too); a `text` or `toml` block is no command.
                in_block = !in_block;
                fenced = in_block && ["", "sh", "bash", "console", "shell"].contains(&info.trim());
                continue;
            }
            if !fenced {
                continue;
            }
            if joined.is_empty() {
                at = i + 1;
            }
            if let Some(head) = line.strip_suffix('\\') {
                joined += head;
                continue;
            }
            joined += line;
            let full = std::mem::take(&mut joined);
            // Up to a comment, a pipe, a redirection or the next command.
            let full = full.trim_end().strip_suffix(" &").unwrap_or(full.trim_end()).to_string();
            let cut = ["  #", " | ", " > ", " < ", " 2>", " && ", " & "]
                .iter()
                .filter_map(|c| full.find(c))
                .min()
                .unwrap_or(full.len());
            let Some(words) = shlex::split(&full[..cut]) else { continue };
            let words: Vec<String> =
                words.into_iter().skip_while(|w| w.contains('=') || w == "sudo").collect();
            let args: Vec<String> = match words.first().map(String::as_str) {
                Some("omnifuzz" | "omnifuzz-plant" | "omnifuzz-estimator" | "omnifuzz-controller") => words,
                Some("cargo") if words.get(1).map(String::as_str) == Some("run") => {
                    match words.iter().position(|w| w == "--") {
                        Some(dash) if !words[..dash].iter().any(|w| w == "--bin" || w == "--example") => {
                            std::iter::once("omnifuzz".to_string())
                                .chain(words[dash + 1..].iter().cloned())
                                .collect()
                        }
                        _ => continue,
                    }
                }
                _ => continue,
            };
            lines.push((format!("{}:{at}", f.strip_prefix(root).unwrap().display()), args));
        }
    }
    lines
}

#[test]
fn every_command_line_the_docs_show_parses() {
    use clap::Parser;
    let lines = documented_command_lines();
    assert!(lines.len() > 40, "only {} command lines found", lines.len());
    let failed: Vec<String> = lines
        .iter()
        .filter_map(|(at, args)| {
            let e = match args[0].as_str() {
                "omnifuzz" => omnifuzz::cli::Cli::try_parse_from(args).err()?,
                _ => omnifuzz::commands::shim::ShimArgs::try_parse_from(args).err()?,
            };
            use clap::error::ErrorKind::{DisplayHelp, DisplayVersion};
            if matches!(e.kind(), DisplayHelp | DisplayVersion) {
                return None;
            }
            let first = e.to_string().lines().next().unwrap_or_default().to_string();
            Some(format!("{at}: `{}`: {first}", args.join(" ")))
        })
        .collect();
    assert!(failed.is_empty(), "command lines in the docs that do not parse:\n{}", failed.join("\n"));
}
