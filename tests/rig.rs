//! Rig files end to end: the README's main job from `rigs/case-a.toml` (flags over it), a
//! run's own `rig.toml` repeating it byte for byte, and `omnifuzz rig` checking and showing
//! rigs as `run` reads them.

use std::path::Path;

use crate::common::*;

fn repo(path: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path).display().to_string()
}

#[test]
fn a_rig_file_runs_the_main_job_and_a_runs_own_rig_repeats_it_byte_for_byte() {
    let ns = namespace("rig-main");
    let out = tmp("rig-main");
    // The main job's rig, in lockstep (a flag over its field) so that it can be compared.
    let o = omnifuzz(&ns)
        .args([
            "run",
            &repo("rigs/case-a.toml"),
            "--mode",
            "lockstep",
            "--no-plots",
            "--namespace",
            &ns,
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let first = std::fs::read(out.join("trajectory.csv")).unwrap();
    assert!(
        first == sim_trajectory("case-a", &out),
        "the rig's run is not case A (lockstep differs from sim)"
    );
    assert_eq!(summary(&out)["outcome"], "reached");
    // Its effective rig: the scenario inline, every override applied.
    let rig = std::fs::read_to_string(out.join("rig.toml")).unwrap();
    for line in ["mode = \"lockstep\"", "[scenario]", "name = \"case-a\"", "plots = false"] {
        assert!(rig.contains(line), "{line} not in rig.toml:\n{rig}");
    }
    assert_clean(&ns);

    // Repeated from that file alone, elsewhere: the same trajectory, byte for byte.
    let ns2 = namespace("rig-again");
    let again = tmp("rig-again");
    let o = omnifuzz(&ns2)
        .arg("run")
        .arg(out.join("rig.toml"))
        .args(["--namespace", &ns2, "--out"])
        .arg(&again)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(again.join("trajectory.csv")).unwrap() == first, "the repeat differs");
    // And its own rig says the same run (but for where it went).
    let rig2 = std::fs::read_to_string(again.join("rig.toml")).unwrap();
    let strip =
        |r: &str, dir: &Path, ns: &str| r.replace(&dir.display().to_string(), "OUT").replace(ns, "NS");
    assert_eq!(strip(&rig2, &again, &ns2), strip(&rig, &out, &ns));
    assert_clean(&ns2);
    std::fs::remove_dir_all(&out).unwrap();
    std::fs::remove_dir_all(&again).unwrap();
}

#[test]
fn rig_check_and_show_read_rigs_as_run_does() {
    let ns = namespace("rig-cli");
    let shipped: Vec<String> =
        ["rigs/case-a.toml", "rigs/split-netns.toml"].iter().map(|p| repo(p)).collect();
    let o = omnifuzz(&ns).args(["rig", "check"]).args(&shipped).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    if crate::common::need::on_path("nft").is_some() {
        assert!(o.status.success(), "{stdout}{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(stdout.matches(": ok (").count(), 2, "{stdout}");
    } else {
        // A machine without nftables cannot inject the split rig's loss: check says so, and
        // how to get it, before anything would start.
        assert_eq!(o.status.code(), Some(1), "{stdout}");
        assert!(
            stdout.contains("split-netns.toml: --loss") && stdout.contains("install the nftables package"),
            "{stdout}"
        );
        assert_eq!(stdout.matches(": ok (").count(), 1, "{stdout}");
    }
    // A mistake is named with its line; the good file beside it still passes; exit 1.
    let dir = tmp("rig-cli");
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "scenario = \"case-a\"\n\n[faults]\nkill = \"rover@1\"\n").unwrap();
    let conflict = dir.join("conflict.toml");
    std::fs::write(&conflict, "resume = true\n").unwrap();
    let o = omnifuzz(&ns).args(["rig", "check", &shipped[0]]).arg(&bad).arg(&conflict).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{stdout}");
    assert!(stdout.contains("line 4") && stdout.contains("rover"), "{stdout}");
    assert!(stdout.contains("resume") && stdout.contains("supervise"), "{stdout}");
    assert_eq!(stdout.matches(": ok (").count(), 1, "{stdout}");
    // show: the effective rig, flags over the file, readable back as a rig.
    let o = omnifuzz(&ns)
        .args(["rig", "show", &shipped[0], "--kill", "controller@1.5", "--supervise", "--rate", "500"])
        .output()
        .unwrap();
    let shown = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{shown}");
    for line in ["rate_hz = 500.0", "supervise = true", "kill = \"controller@1.5\"", "scenario = \"case-a\""]
    {
        assert!(shown.contains(line), "{line} not shown:\n{shown}");
    }
    std::fs::write(dir.join("shown.toml"), &shown).unwrap();
    let o = omnifuzz(&ns).args(["rig", "check"]).arg(dir.join("shown.toml")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    // A flag that does not go with the rig is refused before anything starts.
    let o = omnifuzz(&ns)
        .args(["run", &shipped[0], "--resume", "--out"])
        .arg(dir.join("never"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("needs supervise"));
    assert!(!dir.join("never").exists(), "a refused run made its directory");
    assert_clean(&ns);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_run_whose_fault_never_came_is_no_pass() {
    // Lockstep: a simulated second passes in a few wall-clock hundredths, long before the
    // kill is due. The run ends, and says the kill never happened, with a non-zero exit.
    let ns = namespace("rig-unfired");
    let out = tmp("rig-unfired");
    let o = run_loop(
        "case-a",
        "lockstep",
        &ns,
        &out,
        &["--duration", "1", "--supervise", "--kill", "controller@30"],
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{stderr}");
    assert!(stderr.contains("SIGKILL of the controller due at 30 s never happened"), "{stderr}");
    assert_eq!(summary(&out)["outcome"], "stopped", "the run itself ran");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}
