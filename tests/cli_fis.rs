//! The `omnifuzz fis` commands as a user runs them: the real binary, stdin and stdout.

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn omnifuzz(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_omnifuzz"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("omnifuzz runs");
    // A command that fails before reading stdin closes it early: that is not our error.
    let _ = child.stdin.take().unwrap().write_all(stdin.as_bytes());
    child.wait_with_output().unwrap()
}

fn numbers(out: &Output) -> Vec<f64> {
    String::from_utf8_lossy(&out.stdout).lines().map(|l| l.trim().parse().unwrap()).collect()
}

#[test]
fn force_eval_starts_at_zero_and_never_decreases() {
    // R2 with the obstacle far (R12 = 10).
    let out = omnifuzz(&["fis", "eval", "fis/force.fis"], "0 10\n0.5 10\n3 10\n100 10\n");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let f = numbers(&out);
    assert_eq!(f.len(), 4);
    assert_eq!(f[0], 0.0);
    assert!(f.windows(2).all(|w| w[0] <= w[1]), "{f:?}");
}

#[test]
fn angle_eval_answers_a_thousand_rows() {
    let mut rows = String::new();
    let mut s = 12345u64;
    let mut next = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..1000 {
        let (a, b, c) = (next() * 8.0 - 4.0, next() * 8.0 - 4.0, next() * 30.0 - 15.0);
        rows += &format!("{a} {b} {c}\n");
    }
    let out = omnifuzz(&["fis", "eval", "fis/angle.fis"], &rows);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let alpha = numbers(&out);
    assert_eq!(alpha.len(), 1000);
    assert!(alpha.iter().all(|a| a.abs() <= 3.0 * std::f64::consts::FRAC_PI_4));
}

#[test]
fn a_bad_row_is_an_error_naming_its_line() {
    let out = omnifuzz(&["fis", "eval", "fis/angle.fis"], "0 0 0\n\n1 2\n");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("stdin line 3") && err.contains("3 inputs"), "{err}");
    let out = omnifuzz(&["fis", "eval", "fis/force.fis"], "x\n");
    assert!(String::from_utf8_lossy(&out.stderr).contains("stdin line 1: 'x' is not a number"));
}

#[test]
fn a_bad_file_is_an_error_naming_file_and_line() {
    let dir = std::env::temp_dir().join(format!("omnifuzz-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.fis");
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/fis/force-v1.fis")).unwrap();
    std::fs::write(&bad, text.replace("'trimf',[0 0.5 1.5]", "'trimf',[0 0.5]")).unwrap();
    let out = omnifuzz(&["fis", "eval", bad.to_str().unwrap()], "1\n");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.fis:19:") && err.contains("3 parameters"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn show_states_the_rules_in_words() {
    let out = omnifuzz(&["fis", "show", "fis/force.fis"], "");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("IF R2 is FA AND R12 is FA THEN F is FS"), "{text}");
    assert!(text.contains("IF R2 is Z AND R12 is N THEN F is VSL"), "{text}");
    assert!(text.contains("rules (8)"));
    assert!(text.contains("evaluation: the closed-form kernel"), "{text}");
    // A system the kernel does not take says which way it is evaluated, and why.
    let dir = std::env::temp_dir().join(format!("omnifuzz-fis-show-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let sum = dir.join("sum.fis");
    let text =
        std::fs::read_to_string("fis/force.fis").unwrap().replace("AggMethod='max'", "AggMethod='sum'");
    std::fs::write(&sum, text).unwrap();
    let out = omnifuzz(&["fis", "show", sum.to_str().unwrap()], "");
    let shown = String::from_utf8_lossy(&out.stdout).into_owned();
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(shown.contains("evaluation: the general path (its methods are not AND=min"), "{shown}");
}

#[test]
fn plot_writes_a_png_per_variable_and_the_surface() {
    let dir = std::env::temp_dir().join(format!("omnifuzz-plot-{}", std::process::id()));
    let out =
        omnifuzz(&["fis", "plot", "fis/angle.fis", "--out", dir.to_str().unwrap(), "--resolution", "20"], "");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in [
        "input-theta1.png",
        "input-theta2.png",
        "input-R12.png",
        "output-alpha.png",
        "surface-alpha-theta1-theta2.png",
    ] {
        let bytes = std::fs::read(dir.join(f)).unwrap_or_else(|_| panic!("{f} missing"));
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f} is not a PNG");
    }
    // The documented comma form and the space form choose the same surface.
    for inputs in [&["1,3"][..], &["1", "3"][..]] {
        let mut args = vec![
            "fis",
            "plot",
            "fis/angle.fis",
            "--out",
            dir.to_str().unwrap(),
            "--resolution",
            "5",
            "--inputs",
        ];
        args.extend_from_slice(inputs);
        let out = omnifuzz(&args, "");
        assert!(out.status.success(), "{inputs:?}: {}", String::from_utf8_lossy(&out.stderr));
        assert!(dir.join("surface-alpha-theta1-R12.png").is_file());
    }
    let out =
        omnifuzz(&["fis", "plot", "fis/angle.fis", "--out", dir.to_str().unwrap(), "--inputs", "1"], "");
    assert!(String::from_utf8_lossy(&out.stderr).contains("two input numbers"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn outside_a_clone_the_built_in_systems_are_shown_by_name_and_by_the_docs_paths() {
    // The systems travel inside the binary: in a directory with no fis/ at all, every
    // README example still works, and shows what the clone's file does.
    let in_clone = omnifuzz(&["fis", "show", "fis/angle.fis"], "");
    assert!(in_clone.status.success(), "{}", String::from_utf8_lossy(&in_clone.stderr));
    let elsewhere = std::env::temp_dir();
    for name in ["angle", "builtin:angle", "fis/angle.fis", "builtin:angle.fis"] {
        let o = Command::new(env!("CARGO_BIN_EXE_omnifuzz"))
            .args(["fis", "show", name])
            .current_dir(&elsewhere)
            .output()
            .unwrap();
        assert!(o.status.success(), "fis show {name}: {}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(o.stdout, in_clone.stdout, "fis show {name}");
    }
    let o = Command::new(env!("CARGO_BIN_EXE_omnifuzz"))
        .args(["fis", "show", "nosuch"])
        .current_dir(&elsewhere)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("no fuzzy system nosuch") && err.contains("angle-paper"), "{err}");
}
