//! A run's MCAP, read back with the Rust `mcap` reader: the channels and schemas
//! docs/mcap.md promises, one message per cycle (and per tick) on each, in time order.

use std::collections::BTreeMap;
use std::process::Command;

use crate::common::*;

/// Per topic: schema name, message count, whether log times never decrease.
fn read(path: &std::path::Path) -> BTreeMap<String, (String, u64, bool)> {
    let bytes = std::fs::read(path).unwrap();
    let mut out: BTreeMap<String, (String, u64, bool)> = BTreeMap::new();
    let mut last: BTreeMap<String, u64> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.clone();
        let schema = m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
        assert_eq!(m.channel.message_encoding, "json");
        serde_json::from_slice::<serde_json::Value>(&m.data).unwrap_or_else(|e| panic!("{topic}: {e}"));
        let e = out.entry(topic.clone()).or_insert((schema, 0, true));
        e.1 += 1;
        let prev = last.insert(topic, m.log_time).unwrap_or(0);
        e.2 &= m.log_time >= prev;
    }
    out
}

#[test]
fn a_case_a_run_exports_every_cycle_and_tick_as_documented() {
    let ns = namespace("mcap");
    let out = tmp("mcap");
    let o = run_loop("case-a", "lockstep", &ns, &out, &["--mcap"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("run.mcap"));
    let rows = omnifuzz_launcher::output::read_trajectory(&out.join("trajectory.csv")).unwrap().len() as u64;
    let mut ticks = 0;
    omnifuzz_launcher::output::for_each_tick(&out.join("timing.csv"), |_| ticks += 1).unwrap();
    let got = read(&out.join("run.mcap"));
    let want = [
        ("/omnifuzz/cycle", "omnifuzz.Cycle", rows),
        ("/omnifuzz/tick", "omnifuzz.Tick", ticks),
        ("/robot/pose", "foxglove.PoseInFrame", rows),
        ("/scene", "foxglove.SceneUpdate", rows),
    ];
    assert_eq!(got.len(), want.len(), "{got:?}");
    for (topic, schema, n) in want {
        assert_eq!(got[topic], (schema.to_string(), n, true), "{topic}");
    }
    assert!(rows > 20_000, "case A runs 22 s at 1 kHz: {rows} rows");

    // `export mcap` of the same directory writes the same messages.
    let again = out.join("again.mcap");
    let e = crate::common::tagged(Command::new(env!("CARGO_BIN_EXE_omnifuzz")), &ns)
        .args(["export", "mcap", out.to_str().unwrap(), "--out", again.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(e.status.success(), "{}", String::from_utf8_lossy(&e.stderr));
    assert_eq!(read(&again), got);
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn export_says_what_is_missing() {
    let dir = tmp("mcap-empty");
    let e = Command::new(env!("CARGO_BIN_EXE_omnifuzz"))
        .args(["export", "mcap", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!e.status.success());
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(err.contains("no scenario.toml") && err.contains("--scenario"), "{err}");
    let e = Command::new(env!("CARGO_BIN_EXE_omnifuzz"))
        .args(["export", "mcap", dir.to_str().unwrap(), "--scenario", "case-a"])
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&e.stderr).contains("no trajectory.csv"),
        "{}",
        String::from_utf8_lossy(&e.stderr)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_export_never_destroys_its_input_nor_leaves_a_short_file() {
    let dir = tmp("mcap-safe");
    let exe = env!("CARGO_BIN_EXE_omnifuzz");
    let run = |args: &[&str]| Command::new(exe).args(args).output().unwrap();
    let d = dir.to_str().unwrap();
    assert!(
        run(&["sim", "--scenario", "case-a", "--duration", "1", "--no-plots", "--mcap", "--out", d])
            .status
            .success()
    );
    let traj = dir.join("trajectory.csv");
    let before = std::fs::read(&traj).unwrap();
    // --out naming an input, directly or through a symlink, is refused and the input kept.
    std::os::unix::fs::symlink(&traj, dir.join("link.mcap")).unwrap();
    for out in [traj.to_str().unwrap().to_string(), format!("{d}/./scenario.toml"), format!("{d}/link.mcap")]
    {
        let e = run(&["export", "mcap", d, "--out", &out]);
        assert!(
            !e.status.success() && String::from_utf8_lossy(&e.stderr).contains("is the run's own"),
            "{out}"
        );
    }
    assert_eq!(std::fs::read(&traj).unwrap(), before);
    // A device, a directory, a link to one: refused before anything is written. On main,
    // as root, `--out /dev/full` replaced the machine's /dev/full with a regular file.
    std::os::unix::fs::symlink("/dev/null", dir.join("null.mcap")).unwrap();
    for (out, says) in [
        ("/dev/full".to_string(), "not a regular file"),
        ("/dev/stdout".to_string(), "symbolic link"),
        (format!("{d}/null.mcap"), "symbolic link"),
        (d.to_string(), "directory"),
    ] {
        let e = run(&["export", "mcap", d, "--out", &out]);
        let stderr = String::from_utf8_lossy(&e.stderr);
        assert!(!e.status.success() && stderr.contains(says), "{out}: {stderr}");
    }
    let full = std::fs::symlink_metadata("/dev/full").unwrap();
    assert!(std::os::unix::fs::FileTypeExt::is_char_device(&full.file_type()), "/dev/full is still a device");
    // A log broken half-way: an error, and the good run.mcap stays as it was.
    let good = std::fs::read(dir.join("run.mcap")).unwrap();
    let text = String::from_utf8(before).unwrap();
    let broken: String = text
        .lines()
        .enumerate()
        .map(|(i, l)| if i == 500 { "zz\n".to_string() } else { format!("{l}\n") })
        .collect();
    std::fs::write(&traj, broken).unwrap();
    let e = run(&["export", "mcap", d]);
    assert!(!e.status.success());
    assert_eq!(std::fs::read(dir.join("run.mcap")).unwrap(), good, "a failed export replaced run.mcap");
    assert!(
        std::fs::read_dir(&dir).unwrap().all(|f| !f
            .unwrap()
            .file_name()
            .to_string_lossy()
            .contains("partial"))
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
