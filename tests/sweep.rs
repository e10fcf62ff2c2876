//! `omnifuzz sweep` as a user runs it: the real binary, its files, its errors.

use std::path::Path;
use std::process::{Command, Output};

fn sweep(out: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_omnifuzz"))
        .arg("sweep")
        .args(extra)
        .arg("--out")
        .arg(out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("omnifuzz runs")
}

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "sweep failed:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn the_same_seed_gives_the_same_csv_whatever_the_threads() {
    let dir = crate::common::tmp("sweep-threads");
    let args = ["--count", "15", "--seed", "9", "--controllers", "fuzzy,potential-field:truth", "--no-plots"];
    let one = dir.join("one");
    let two = dir.join("two");
    ok(&sweep(&one, &[&args[..], &["--threads", "1"]].concat()));
    let text = ok(&sweep(&two, &[&args[..], &["--threads", "3"]].concat()));
    let a = std::fs::read_to_string(one.join("sweep.csv")).unwrap();
    let b = std::fs::read_to_string(two.join("sweep.csv")).unwrap();
    assert_eq!(a, b, "thread count changed the results");
    // A row per case and controller, in case order, with every family represented.
    let rows: Vec<&str> = a.lines().skip(1).collect();
    assert_eq!(rows.len(), 30);
    assert!(rows[0].starts_with("0,") && rows[1].starts_with("0,") && rows[29].starts_with("14,"));
    for family in ["constant-velocity", "circular", "random-acceleration", "control"] {
        assert!(rows.iter().any(|r| r.split(',').nth(2) == Some(family)), "no {family} case");
    }
    assert!(
        rows.iter().all(|r| r.contains(",potential-field:truth,truth,") || r.contains(",fuzzy,estimate,"))
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(two.join("sweep.json")).unwrap()).unwrap();
    let groups = json["groups"].as_array().unwrap();
    let all = groups.iter().find(|g| g["controller"] == "fuzzy" && g["group"] == "all").unwrap();
    assert_eq!(all["runs"], 15);
    let ci = all["success_ci95"].as_array().unwrap();
    let rate = all["success_rate"].as_f64().unwrap();
    assert!(ci[0].as_f64().unwrap() <= rate && rate <= ci[1].as_f64().unwrap());
    assert!(text.contains("conflicts") && text.contains("controls"), "{text}");
    let speed: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(two.join("speed.json")).unwrap()).unwrap();
    assert_eq!(speed["threads"], 3);
    assert!(speed["simulated_cycles"].as_u64().unwrap() > 15 * 1000);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn scenario_files_run_beside_generated_cases_and_failures_replay() {
    let dir = crate::common::tmp("sweep-files");
    let out = dir.join("out");
    // The literal Table 3 collides in case B: its failure must be written as a scenario
    // that `sim` replays to the same end.
    ok(&sweep(&out, &["scenarios/case-b.toml", "--controllers", "fuzzy-paper,fuzzy"]));
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 2);
    assert!(rows.iter().all(|r| r.contains(",case-b,file,constant-velocity,")), "{csv}");
    let paper = rows.iter().find(|r| r.contains(",fuzzy-paper,")).unwrap();
    assert_eq!(paper.split(',').nth(9), Some("collision"), "{paper}");
    assert!(out.join("sweep.png").is_file());
    // Only the failed run is written, with its controller in it.
    let failures: Vec<_> =
        std::fs::read_dir(out.join("failures")).unwrap().flatten().map(|e| e.file_name()).collect();
    assert_eq!(failures, ["case-b--fuzzy-paper.toml"]);
    let failure = out.join("failures/case-b--fuzzy-paper.toml");
    let text = std::fs::read_to_string(&failure).unwrap();
    assert!(text.starts_with("# omnifuzz sweep: case-b with fuzzy-paper: collision"), "{text}");
    let replay = Command::new(env!("CARGO_BIN_EXE_omnifuzz"))
        .args(["sim", "--no-plots", "--scenario"])
        .arg(&failure)
        .arg("--out")
        .arg(dir.join("replay"))
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&replay.stdout).contains("case-b: collision"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_arguments_are_refused_with_reasons() {
    let dir = crate::common::tmp("sweep-bad");
    let cases: [(&[&str], &str); 11] = [
        (&["--count", "0"], "nothing to run"),
        // On main: a failed 80 GB allocation and a backtrace.
        (&["--count", "100000000"], "1000000"),
        // On main: reported as used.
        (&["--count", "2", "--threads", "100000"], "1..=1024"),
        (&["--count", "2", "--threads", "0"], "1..=1024"),
        (&["--count", "2", "--controllers", "pid"], "no controller 'pid'"),
        (&["--count", "2", "--controllers", "fuzzy,fuzzy"], "listed twice"),
        (&["--count", "2", "--controllers", "fuzzy:lies"], "unknown suffix"),
        (&["--count", "2", "--families", "spiral"], "no family 'spiral'"),
        // Accepted, and it took two turns in three.
        (&["--count", "2", "--families", "circular,circular,late-seen"], "'circular' is listed twice"),
        (&["--count", "2", "--drop-rates", "1.5"], "[0, 1)"),
        (&["/nowhere/x.toml"], "no scenario file or directory"),
    ];
    for (args, expect) in cases {
        let out = sweep(&dir.join("o"), args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(expect), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    // Two scenario files of one name: their failures would be one file, so refused before
    // any run (it kept whichever came last).
    let dup = dir.join("dup");
    std::fs::create_dir_all(&dup).unwrap();
    let case_b =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/case-b.toml")).unwrap();
    for f in ["one.toml", "two.toml"] {
        std::fs::write(dup.join(f), &case_b).unwrap();
    }
    let out = sweep(&dir.join("o"), &[dup.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("both name their scenario 'case-b'"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_stopped_sweep_into_a_used_out_marks_its_partial_results_and_keeps_none_of_the_old() {
    // On main, a SIGTERM mid-sweep into a used --out left the previous sweep's results
    // there, unmarked, and exited as if it had finished.
    use std::io::BufRead;
    let dir = crate::common::tmp("sweep-stopped");
    let out = dir.join("o");
    ok(&sweep(&out, &["--count", "2", "--controllers", "potential-field", "--no-plots"]));
    let mut child = crate::common::KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_omnifuzz"))
            .args(["sweep", "--count", "2000", "--threads", "1", "--no-plots", "--out"])
            .arg(&out)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut lines = std::io::BufReader::new(child.0.stderr.take().unwrap()).lines().map_while(Result::ok);
    assert!(lines.any(|l| l.contains("runs on 1 thread")), "the runs never started");
    let pid = rustix::process::Pid::from_raw(child.0.id() as i32).unwrap();
    rustix::process::kill_process(pid, rustix::process::Signal::TERM).unwrap();
    let said: Vec<String> = lines.collect();
    assert_eq!(child.0.wait().unwrap().code(), Some(128 + 15), "{said:?}");
    let marker = std::fs::read_to_string(out.join("INTERRUPTED")).unwrap();
    assert!(marker.contains("interrupted by signal 15"), "{marker}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(json["interrupted"], true);
    let runs = json["runs"].as_u64().unwrap();
    assert!(runs < 6_000, "{runs} runs: not the whole sweep");
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!(
        csv.lines().count() as u64,
        runs + 1,
        "sweep.csv holds this sweep's runs, not the earlier one's"
    );
    // The next complete sweep there removes the marker.
    ok(&sweep(&out, &["--count", "2", "--controllers", "potential-field", "--no-plots"]));
    assert!(!out.join("INTERRUPTED").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

fn merge(out: &Path, dirs: &[&Path]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_omnifuzz"))
        .args(["sweep", "merge"])
        .args(dirs)
        .arg("--out")
        .arg(out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("omnifuzz runs")
}

fn refused(o: &Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "not refused:\n{err}");
    err
}

#[test]
fn three_shards_in_separate_processes_merge_into_the_unsharded_sweep_byte_for_byte() {
    let dir = crate::common::tmp("sweep-shards");
    // A scenario file beside the generated cases (it is case 0, shard 0's), a failing
    // controller (so failures/ has files), 3 shards of 17 cases: uneven shares.
    let args =
        ["scenarios/case-b.toml", "--count", "16", "--seed", "5", "--controllers", "fuzzy,fuzzy-paper"];
    let whole = dir.join("whole");
    ok(&sweep(&whole, &args));
    let shards: Vec<std::path::PathBuf> = (0..3).map(|k| dir.join(format!("shard-{k}"))).collect();
    // In separate processes, one at a time and in another order than 0, 1, 2.
    for k in [2, 0, 1] {
        let text = ok(&sweep(&shards[k], &[&args[..], &["--shard", &format!("{k}/3")]].concat()));
        assert!(text.contains(&format!("sweep shard {k}/3")), "{text}");
        assert!(!shards[k].join("sweep.csv").exists(), "a shard writes no sweep.csv of its own");
    }
    let merged = dir.join("merged");
    let text = ok(&merge(&merged, &[&shards[1], &shards[2], &shards[0]]));
    assert!(text.contains("17 cases") || text.contains("34 runs"), "{text}");
    for file in ["sweep.csv", "sweep.json", "sweep.png"] {
        let (a, b) = (std::fs::read(whole.join(file)).unwrap(), std::fs::read(merged.join(file)).unwrap());
        assert!(a == b, "{file} differs between the unsharded sweep and the merged shards");
    }
    let names = |d: &Path| -> Vec<(String, Vec<u8>)> {
        let mut v: Vec<_> = std::fs::read_dir(d.join("failures"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap()))
            .collect();
        v.sort();
        v
    };
    let failures = names(&whole);
    assert!(!failures.is_empty(), "fuzzy-paper fails some case: the test needs failures to compare");
    assert_eq!(failures, names(&merged), "failures/ differs");
    let speed: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(merged.join("speed.json")).unwrap()).unwrap();
    assert_eq!(speed["shards"].as_array().unwrap().len(), 3);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn merge_refuses_a_missing_a_duplicated_an_interrupted_shard_and_one_of_another_sweep() {
    let dir = crate::common::tmp("sweep-shard-refusals");
    let args = ["--count", "6", "--controllers", "potential-field", "--no-plots"];
    let shard = |name: &str, k: usize, seed: &str| {
        let d = dir.join(name);
        ok(&sweep(&d, &[&args[..], &["--seed", seed, "--shard", &format!("{k}/3")]].concat()));
        d
    };
    let (s0, s1, s2) = (shard("s0", 0, "5"), shard("s1", 1, "5"), shard("s2", 2, "5"));
    let out = dir.join("out");
    let err = refused(&merge(&out, &[&s0, &s2]));
    assert!(err.contains("shard 1/3") && err.contains("missing"), "{err}");
    let err = refused(&merge(&out, &[&s0, &s1, &s2, &s1]));
    assert!(err.contains("shard 1/3 is given twice") && err.contains("s1"), "{err}");
    let other_seed = shard("other-seed", 1, "6");
    let err = refused(&merge(&out, &[&s0, &other_seed, &s2]));
    assert!(err.contains("another sweep") && err.contains("seed") && err.contains("other-seed"), "{err}");
    let other_split = dir.join("split-two-ways");
    ok(&sweep(&other_split, &[&args[..], &["--seed", "5", "--shard", "1/2"]].concat()));
    let err = refused(&merge(&out, &[&s0, &other_split, &s2]));
    assert!(err.contains("two ways"), "{err}");
    // A shard that did not finish (its manifest says so from its start: here, as a
    // killed one leaves it) is refused, and so are records that are not the shard's.
    let manifest = s1.join("shard.json");
    let whole = std::fs::read_to_string(&manifest).unwrap();
    std::fs::write(&manifest, whole.replace("\"complete\": true", "\"complete\": false")).unwrap();
    let err = refused(&merge(&out, &[&s0, &s1, &s2]));
    assert!(err.contains("shard 1/3 is not complete"), "{err}");
    std::fs::write(&manifest, &whole).unwrap();
    let records = s1.join("records.tsv");
    let text = std::fs::read_to_string(&records).unwrap();
    let cut: String = text.lines().skip(1).map(|l| format!("{l}\n")).collect();
    std::fs::write(&records, cut).unwrap();
    let err = refused(&merge(&out, &[&s0, &s1, &s2]));
    assert!(err.contains("records.tsv"), "{err}");
    std::fs::write(&records, &text).unwrap();
    let err = refused(&merge(&out, &[&s0, &dir.join("nowhere"), &s2]));
    assert!(err.contains("not a shard directory"), "{err}");
    // Not what the shard wrote: a number edited in its records, its failures/ lost on
    // the way (shard 0 has the one failed run, case 3), a stray file in it.
    let edited = text.replacen(".", "9.", 1);
    assert_ne!(edited, text);
    std::fs::write(&records, &edited).unwrap();
    let err = refused(&merge(&out, &[&s0, &s1, &s2]));
    assert!(err.contains("not the records shard 1/3 wrote"), "{err}");
    std::fs::write(&records, &text).unwrap();
    let (failures, lost) = (s0.join("failures"), dir.join("lost"));
    std::fs::rename(&failures, &lost).unwrap();
    let err = refused(&merge(&out, &[&s0, &s1, &s2]));
    assert!(err.contains("s5-00003-parked-near-target--potential-field.toml is missing"), "{err}");
    std::fs::rename(&lost, &failures).unwrap();
    std::fs::write(failures.join("stale--potential-field.toml"), "name = \"stale\"\n").unwrap();
    let err = refused(&merge(&out, &[&s0, &s1, &s2]));
    assert!(err.contains("stale--potential-field.toml is no failed run"), "{err}");
    std::fs::remove_file(failures.join("stale--potential-field.toml")).unwrap();
    // Shards of another executable (as their manifests would say) are not merged by this
    // one; and a merge never writes into one of its shards.
    let manifests: Vec<_> = [&s0, &s1, &s2].iter().map(|d| d.join("shard.json")).collect();
    let originals: Vec<String> = manifests.iter().map(|m| std::fs::read_to_string(m).unwrap()).collect();
    for (m, t) in manifests.iter().zip(&originals) {
        let i = t.find("\"executable\": \"").unwrap() + 15;
        let end = i + t[i..].find('"').unwrap();
        std::fs::write(m, format!("{}crc32:00000000:1{}", &t[..i], &t[end..])).unwrap();
    }
    let err = refused(&merge(&out, &[&s0, &s1, &s2]));
    assert!(err.contains("another omnifuzz executable"), "{err}");
    for (m, t) in manifests.iter().zip(&originals) {
        std::fs::write(m, t).unwrap();
    }
    let err = refused(&merge(&s1, &[&s0, &s1, &s2]));
    assert!(err.contains("overlaps the shard directory"), "{err}");
    // Nor through its failures/: a link into a shard's (whose files it would remove).
    let linked = dir.join("linked");
    std::fs::create_dir_all(&linked).unwrap();
    std::os::unix::fs::symlink(&failures, linked.join("failures")).unwrap();
    let err = refused(&merge(&linked, &[&s0, &s1, &s2]));
    assert!(err.contains("overlaps the shard directory") && err.contains("s0"), "{err}");
    assert!(failures.join("s5-00003-parked-near-target--potential-field.toml").is_file());
    // Whole again: it merges, and nothing of the refusals was written.
    ok(&merge(&out, &[&s2, &s1, &s0]));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The fenced blocks of `docs/cluster.md`'s section `heading`, in order.
fn cluster_doc_blocks(heading: &str) -> Vec<String> {
    let doc = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/cluster.md")).unwrap();
    let section =
        doc.split("\n## ").find(|s| s.starts_with(heading)).expect("the section is in docs/cluster.md");
    let section = section.split("\n## ").next().unwrap();
    section.split("```").skip(1).step_by(2).map(|b| b.split_once('\n').unwrap().1.to_string()).collect()
}

#[test]
fn the_documented_slurm_array_of_three_tasks_and_its_merge_job_give_the_unsharded_sweep() {
    use crate::common::{Need, assert_clean, has_for, namespace, slurm::Cluster, tmp};
    if !has_for("sweep: a Slurm job array", &[Need::Slurm, Need::Root]) {
        return;
    }
    let (dir, ns) = (tmp("sweep-slurm"), namespace("sweep-slurm"));
    // docs/cluster.md's job script and its submission, as a user copies them: only the
    // campaign made small (the array and CPUs are given on the command line, which
    // overrides the script's #SBATCH lines, as a user trying it out would).
    let blocks = cluster_doc_blocks("Slurm: a job array");
    let (script, submit) = (&blocks[0], &blocks[1]);
    let (big, small) = ("--count 100000 --seed 81", "--count 12 --seed 7");
    assert!(script.contains(big) && script.contains("--shard-from-env --shard-count 4"), "{script}");
    let script = script.replace(big, small).replace("--shard-count 4", "--shard-count 3");
    let merge_cmd =
        submit.split("--wrap '").nth(1).and_then(|r| r.split('\'').next()).expect("a --wrap merge");
    assert!(submit.contains("sbatch --parsable sweep.sbatch") && submit.contains("--dependency=afterok:"));
    let work = dir.join("work");
    std::fs::create_dir_all(&work).unwrap();
    std::fs::write(work.join("sweep.sbatch"), &script).unwrap();
    let whole = dir.join("whole");
    let args: Vec<&str> = small.split(' ').chain(["--no-plots"]).collect();
    ok(&sweep(&whole, &args));
    {
        let cluster = Cluster::start(&dir.join("cluster"), &ns);
        let exe_dir = Path::new(env!("CARGO_BIN_EXE_omnifuzz")).parent().unwrap().to_path_buf();
        let path = format!("{}:{}", exe_dir.display(), std::env::var("PATH").unwrap_or_default());
        let sbatch = |args: &[&str]| {
            let mut cmd = cluster.client("sbatch");
            cmd.env("PATH", &path).current_dir(&work).args(args);
            cmd
        };
        // Tasks 0 and 2, then task 1 alone, as a rerun of a failed one is submitted: each
        // array tells its tasks another size, the shards are still k/3.
        let submit = |tasks: &str| {
            let o = sbatch(&["--parsable", tasks, "--cpus-per-task=1", "sweep.sbatch"]).output().unwrap();
            assert!(o.status.success(), "sbatch {tasks}: {}", String::from_utf8_lossy(&o.stderr));
            String::from_utf8_lossy(&o.stdout).trim().to_string()
        };
        let (job, rerun) = (submit("--array=0,2"), submit("--array=1"));
        // The merge job runs once every task succeeded: waiting for it waits for them.
        let after = format!("--dependency=afterok:{job}:{rerun}");
        let mut merge_job = sbatch(&["--parsable", "--wait", &after, "--wrap", merge_cmd]);
        let merged = cluster.wait_for(&mut merge_job, 600);
        let merge_id =
            String::from_utf8_lossy(&merged.stdout).lines().next().unwrap_or("").trim().to_string();
        let logs: Vec<String> = [(&job, 0), (&rerun, 1), (&job, 2)]
            .iter()
            .map(|(j, k)| {
                std::fs::read_to_string(work.join(format!("slurm-{j}_{k}.out"))).unwrap_or_default()
            })
            .collect();
        // What Slurm says of each job, not sbatch's exit code: a job cancelled before it
        // ran (its dependency failed) leaves `sbatch --wait` exiting 0.
        let tasks = [cluster.job_states(&job), cluster.job_states(&rerun)].concat();
        let merge_state = cluster.job_states(&merge_id);
        let done = ["JobState=COMPLETED".to_string(), "ExitCode=0:0".to_string()];
        assert!(
            merged.status.success()
                && tasks.len() == 3
                && tasks.iter().chain(&merge_state).all(|t| t[1..] == done),
            "the array's tasks {tasks:?} and the merge job {merge_state:?} did not all complete: {}\ntasks:\n{}",
            String::from_utf8_lossy(&merged.stderr),
            logs.join("\n---\n")
        );
        let mut ran: Vec<&str> = tasks.iter().map(|t| t[0].as_str()).collect();
        ran.sort();
        assert_eq!(ran, ["ArrayTaskId=0", "ArrayTaskId=1", "ArrayTaskId=2"]);
        for (k, log) in logs.iter().enumerate() {
            assert!(log.contains(&format!("sweep shard {k}/3")), "task {k} did not run shard {k}/3:\n{log}");
        }
    }
    assert_clean(&ns);
    for file in ["sweep.csv", "sweep.json"] {
        let a = std::fs::read(whole.join(file)).unwrap();
        let b = std::fs::read(work.join("runs/campaign").join(file)).unwrap();
        assert!(a == b, "{file} differs between the unsharded sweep and the Slurm job's merge");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
