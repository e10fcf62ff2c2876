//! What the terminal says is true: no plots claimed that were not drawn, defaults shown in
//! the form the option takes, counts in the right number.

use std::process::Command;

use crate::common::*;

fn omnifuzz(args: &[&str]) -> (String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_omnifuzz")).args(args).output().unwrap();
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn a_short_sim_without_plots_claims_neither_plots_nor_progress_it_did_not_make() {
    let out = tmp("report-sim");
    let (stdout, stderr) = omnifuzz(&[
        "sim",
        "--scenario",
        "case-a",
        "--duration",
        "0.1",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(stdout.contains("wrote") && !stdout.contains("plots"), "{stdout}");
    assert!(!stderr.contains("simulated 10 s"), "{stderr}");
    std::fs::remove_dir_all(out).unwrap();
}

#[test]
fn a_sim_s_report_html_is_self_contained_with_every_plot() {
    let out = tmp("report-html");
    let (stdout, _) =
        omnifuzz(&["sim", "--scenario", "case-a", "--duration", "2", "--out", out.to_str().unwrap()]);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let pngs = std::fs::read_dir(&out)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "png"))
        .count();
    assert!(pngs >= 10, "{stdout}");
    assert_eq!(html.matches("<img ").count(), pngs);
    assert_eq!(
        html.matches("src=\"data:image/png;base64,iVBORw0KGgo").count(),
        pngs,
        "every image inlined as a PNG"
    );
    assert!(!html.contains("http://") && !html.contains("https://"), "no network needed");
    assert!(html.contains("<td>outcome</td>") && stdout.contains("report.html"));
    std::fs::remove_dir_all(out).unwrap();
}

#[test]
fn bench_help_shows_the_default_rates_as_the_option_takes_them() {
    let (stdout, _) = omnifuzz(&["bench", "--help"]);
    assert!(stdout.contains("[default: 1000,2000,5000,10000]"), "{stdout}");
}

#[test]
fn a_one_thread_sweep_says_one_thread() {
    let out = tmp("report-sweep");
    let (stdout, stderr) = omnifuzz(&[
        "sweep",
        "--count",
        "2",
        "--controllers",
        "fuzzy",
        "--threads",
        "1",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(stdout.contains("on 1 thread:") && stderr.contains("on 1 thread ("), "{stdout}{stderr}");
    std::fs::remove_dir_all(out).unwrap();
}

#[test]
fn bad_arguments_are_refused_before_anything_is_written_or_waited_for() {
    let exe = env!("CARGO_BIN_EXE_omnifuzz");
    let e = Command::new(exe).args(["echo", "--namespace", "nobody-here", "--count", "0"]).output().unwrap();
    assert!(!e.status.success() && String::from_utf8_lossy(&e.stderr).contains("--count must be at least 1"));
    let out = tmp("report-fisplot");
    let dir = out.join("plots");
    for inputs in ["0,1", "1,1", "9,9"] {
        let e = Command::new(exe)
            .args(["fis", "plot", "fis/angle.fis", "--out", dir.to_str().unwrap(), "--inputs", inputs])
            .output()
            .unwrap();
        assert!(!e.status.success(), "{inputs}");
        assert!(!dir.exists(), "{inputs}: files written before the arguments were checked");
    }
    std::fs::remove_dir_all(out).unwrap();
}

#[test]
fn a_reused_out_holds_only_the_new_run_s_files() {
    // On main, a sim with --mcap and plots, then one without both into the same --out,
    // left the first one's PNGs and run.mcap beside the second's summary.
    let dir = tmp("reused-out");
    let d = dir.to_str().unwrap();
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    omnifuzz(&["sim", "--scenario", "case-a", "--duration", "1", "--mcap", "--out", d]);
    let pngs = |dir: &std::path::Path| {
        std::fs::read_dir(dir)
            .unwrap()
            .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "png"))
            .count()
    };
    assert!(pngs(&dir) > 0 && dir.join("run.mcap").exists(), "the first sim drew and exported");
    omnifuzz(&["sim", "--scenario", "case-a", "--duration", "1", "--no-plots", "--out", d]);
    assert_eq!(pngs(&dir), 0, "an earlier run's plots");
    assert!(!dir.join("run.mcap").exists(), "an earlier run's run.mcap");
    assert_eq!(
        std::fs::read_to_string(dir.join("notes.txt")).unwrap(),
        "mine",
        "a file of the user's is kept"
    );
    // A link named as a product is not written through (on main, the summary overwrote
    // the file it pointed to, outside --out).
    let outside = tmp("reused-out-outside").join("afile");
    std::fs::write(&outside, "hello").unwrap();
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    std::os::unix::fs::symlink(&outside, dir.join("summary.json")).unwrap();
    omnifuzz(&["sim", "--scenario", "case-a", "--duration", "1", "--no-plots", "--out", d]);
    assert_eq!(std::fs::read_to_string(&outside).unwrap(), "hello", "written through a link");
    assert!(!std::fs::symlink_metadata(dir.join("summary.json")).unwrap().file_type().is_symlink());
    std::fs::remove_dir_all(outside.parent().unwrap()).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}
