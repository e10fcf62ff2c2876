//! Every malformed `.fis` gives an error naming the source, the line and the reason — and
//! no input, however mangled, makes the reader or the engine panic.

use crate::common::*;
use omnifuzz_controller::fuzzy::{Fis, FisParseError};
use rand::RngExt;

fn err(text: &str) -> FisParseError {
    Fis::from_fis_str(text, "bad.fis").expect_err("must be refused")
}

/// The shipped force system with line `line` (1-based) replaced by `with` (or removed).
fn edit(line: usize, with: Option<&str>) -> String {
    let text = shipped_text("force-v1.fis");
    let mut lines: Vec<&str> = text.lines().collect();
    match with {
        Some(w) => lines[line - 1] = w,
        None => {
            lines.remove(line - 1);
        }
    }
    lines.join("\n") + "\n"
}

fn line_of(text: &str, starts: &str) -> usize {
    text.lines().position(|l| l.starts_with(starts)).unwrap() + 1
}

#[test]
fn a_missing_section_names_the_line_that_promised_it() {
    let text = shipped_text("force-v1.fis");
    let cut: String = text.split("[Output1]").next().unwrap().to_string();
    let e = err(&cut);
    assert_eq!(e.line, line_of(&text, "NumOutputs="));
    assert!(e.reason.contains("[Output1]"), "{e}");
    assert!(e.to_string().starts_with("bad.fis:"));

    let no_rules: String = text.split("[Rules]").next().unwrap().to_string();
    assert!(err(&no_rules).reason.contains("[Rules]"));
    assert!(err("Name='x'\n").reason.contains("[System]"));
}

#[test]
fn a_range_or_parameter_so_wide_that_arithmetic_overflows_is_refused_on_its_line() {
    // Each bound is finite, but max − min is not: the engine would compute NaN, `sim` would
    // drive the robot state to NaN and `fis plot` would never finish.
    let text = shipped_text("force-v1.fis");
    let l = line_of(&text, "Range=");
    let e = err(&edit(l, Some("Range=[-1e308 1e308]")));
    assert_eq!(e.line, l);
    assert!(e.reason.contains("overflows"), "{e}");
    let l = line_of(&text, "MF2='VC'");
    let e = err(&edit(l, Some("MF2='VC':'trimf',[-1e300 0 1e300]")));
    assert_eq!(e.line, l);
    assert!(e.reason.contains("1e100"), "{e}");
}

#[test]
fn an_unknown_membership_type_is_refused_on_its_line() {
    let text = shipped_text("force-v1.fis");
    let l = line_of(&text, "MF2='VC'");
    let e = err(&edit(l, Some("MF2='VC':'wiggle',[0 0.5 1.5]")));
    assert_eq!(e.line, l);
    assert!(e.reason.contains("wiggle"), "{e}");
}

#[test]
fn a_wrong_parameter_count_is_refused_on_its_line() {
    let text = shipped_text("force-v1.fis");
    let l = line_of(&text, "MF2='VC'");
    let e = err(&edit(l, Some("MF2='VC':'trimf',[0 0.5]")));
    assert_eq!(e.line, l);
    assert!(e.reason.contains("3 parameters, got 2"), "{e}");
}

#[test]
fn an_empty_or_inverted_range_is_refused() {
    let text = shipped_text("force-v1.fis");
    let l = line_of(&text, "Range=[0 10]");
    for bad in ["Range=[10 0]", "Range=[3 3]"] {
        let e = err(&edit(l, Some(bad)));
        assert_eq!(e.line, l, "{bad}");
        assert!(e.reason.contains("min must be less than max"), "{e}");
    }
    assert_eq!(err(&edit(l, Some("Range=[0 nan]"))).line, l);
    assert_eq!(err(&edit(l, Some("Range=[0]"))).line, l);
}

#[test]
fn a_rule_naming_a_missing_term_or_variable_is_refused() {
    let text = shipped_text("force-v1.fis");
    let l = line_of(&text, "4, 4 (1) : 1");
    let e = err(&edit(l, Some("5, 4 (1) : 1")));
    assert_eq!(e.line, l);
    assert!(e.reason.contains("no term 5"), "{e}");
    let e = err(&edit(l, Some("4 1, 4 (1) : 1")));
    assert_eq!(e.line, l);
    assert!(e.reason.contains("2 input indices"), "{e}");
    let e = err(&edit(l, Some("4, -7 (1) : 1")));
    assert!(e.reason.contains("no term -7"), "{e}");
    let e = err(&edit(l, Some("4, 4 (1.5) : 1")));
    assert!(e.reason.contains("outside [0, 1]"), "{e}");
    let e = err(&edit(l, Some("4, 4 (1) : 3")));
    assert!(e.reason.contains("connective"), "{e}");
    let e = err(&edit(l, Some("0, 4 (1) : 1")));
    assert!(e.reason.contains("no condition"), "{e}");
}

#[test]
fn duplicate_names_are_refused() {
    let text = shipped_text("force-v1.fis");
    let l = line_of(&text, "MF2='VC'");
    let e = err(&edit(l, Some("MF2='Z':'trimf',[0 0.5 1.5]")));
    assert_eq!(e.line, l);
    assert!(e.reason.contains("duplicate term name 'Z'"), "{e}");
    let l = line_of(&text, "Name='F'");
    let e = err(&edit(l, Some("Name='R2'")));
    assert_eq!(e.line, l);
    assert!(e.reason.contains("duplicate variable name"), "{e}");
}

#[test]
fn counts_keys_and_methods_are_checked() {
    let text = shipped_text("force-v1.fis");
    let l = line_of(&text, "NumRules=");
    let e = err(&edit(l, Some("NumRules=5")));
    assert_eq!(e.line, l);
    let l = line_of(&text, "NumMFs=4");
    let e = err(&edit(l, Some("NumMFs=5")));
    assert_eq!(e.line, l);
    assert!(e.reason.contains("MF5"), "{e}");
    let l = line_of(&text, "AggMethod=");
    let e = err(&edit(l, Some("AggMethod='mean'")));
    assert_eq!(e.line, l);
    assert!(e.reason.contains("max, sum, probor"), "{e}");
    let l = line_of(&text, "Type=");
    assert!(err(&edit(l, Some("Type='sugeno'"))).reason.contains("Mamdani"));
    let e = err(&edit(l, Some("Colour='blue'")));
    assert!(e.reason.contains("unknown key Colour"), "{e}");
    let l = line_of(&text, "Name='force_v1'");
    let e = err(&edit(l + 1, Some("Name='again'")));
    assert_eq!(e.line, l + 1);
    assert!(e.reason.contains("repeated"), "{e}");
    let e = err(&edit(l, None));
    assert!(e.reason.contains("no Name="), "{e}");
}

#[test]
fn file_errors_name_the_path() {
    let e = Fis::from_file("/nonexistent/x.fis").unwrap_err();
    assert!(e.to_string().contains("/nonexistent/x.fis"));
}

fn no_panic(text: &str, r: &mut rand_chacha::ChaCha8Rng) {
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        if let Ok(fis) = Fis::from_fis_str(text, "mutant") {
            let mut y = vec![0.0; fis.num_outputs()];
            for _ in 0..5 {
                let x = random_inputs(&fis, r);
                fis.evaluate(&x, &mut y).unwrap();
                assert!(y.iter().all(|v| v.is_finite()), "non-finite output from\n{text}");
            }
        }
    }));
    assert!(outcome.is_ok(), "panic on input:\n{text}");
}

#[test]
fn truncated_and_mutated_files_never_panic() {
    let mut r = rng(7);
    let pieces = [
        "[",
        "]",
        "=",
        "'",
        ",",
        ":",
        "(",
        ")",
        "[Input9]",
        "-",
        "0",
        "1e308",
        "-1e308",
        "nan",
        "inf",
        "NumMFs=",
        "MF0=",
        "MF99=",
        "\n",
        "  ",
        "é",
        "[Rules]",
        "'trimf',[",
        "999",
        "-128",
        "4294967296",
    ];
    for name in SHIPPED {
        let text = shipped_text(name);
        // Every prefix, at every character boundary for the small file, sampled for the others.
        let bounds: Vec<usize> = text.char_indices().map(|(i, _)| i).collect();
        let step = if text.len() < 1500 { 1 } else { 7 };
        for &b in bounds.iter().step_by(step) {
            no_panic(&text[..b], &mut r);
        }
        for _ in 0..1500 {
            let mut t: Vec<char> = text.chars().collect();
            for _ in 0..r.random_range(1..4) {
                let at = r.random_range(0..t.len());
                match r.random_range(0..4) {
                    0 => {
                        t.remove(at);
                    }
                    1 => t[at] = char::from(r.random_range(32u8..127)),
                    2 => {
                        let p = pieces[r.random_range(0..pieces.len())];
                        for (k, c) in p.chars().enumerate() {
                            t.insert(at + k, c);
                        }
                    }
                    _ => {
                        // Swap two lines.
                        let s: String = t.iter().collect();
                        let mut lines: Vec<&str> = s.lines().collect();
                        let (i, j) = (r.random_range(0..lines.len()), r.random_range(0..lines.len()));
                        lines.swap(i, j);
                        t = lines.join("\n").chars().collect();
                    }
                }
                if t.is_empty() {
                    break;
                }
            }
            no_panic(&t.iter().collect::<String>(), &mut r);
        }
    }
}
