//! The loop split across a network link, as it would be deployed: the plant and the
//! estimator in one network namespace, the controller in another, joined by a veth pair
//! the launcher makes (`--remote controller --netns`), the two sides bridged over zenoh.
//! Each test has its own namespaces, iceoryx2 prefix and addresses, and leaves none behind.
//!
//! They need root and `ip` (iproute2), the loss test `nft` (nftables) too: without them a
//! test says `skipped: …` and does nothing, unless `OMNIFUZZ_REQUIRE` asks for them (as
//! `.ci/run` does, which installs them), then it fails.

use std::path::Path;

use crate::common::*;

/// What a split loop needs: namespaces and a veth pair.
const SPLIT: [Need; 2] = [Need::Root, Need::Ip];

/// The launcher's network namespaces (named `omnifuzz-<pid>-…`) still present.
fn our_netns_left(stderr: &str) -> Vec<String> {
    let listed = std::process::Command::new("ip").args(["netns", "list"]).output().unwrap();
    let listed = String::from_utf8_lossy(&listed.stdout).to_string();
    listed
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|n| stderr.contains(n))
        .map(str::to_string)
        .collect()
}

/// Column `name` of every row of a trajectory.
fn column(out: &Path, name: &str) -> Vec<String> {
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let i = lines.next().unwrap().split(',').position(|c| c == name).unwrap();
    lines.map(|l| l.split(',').nth(i).unwrap().to_string()).collect()
}

fn assert_split_clean(ns: &str, stderr: &str) {
    assert_clean(ns);
    assert_clean(&format!("{ns}-far"));
    assert!(our_netns_left(stderr).is_empty(), "network namespaces left: {:?}", our_netns_left(stderr));
}

/// The three split loops, one after another in one test: two would judge each other's
/// load, and as separate tests they would hold the harness's threads idle while they wait
/// their turn. Each says `skipped: …` on its own when the machine lacks what it needs.
#[test]
fn the_loop_split_across_a_network_link() {
    let _turn = crate::common::serial::SPLIT_LOOPS.one_at_a_time();
    the_controller_across_a_namespace_link_reaches_the_target_and_lockstep_is_still_sim();
    our_controller_on_zenoh_itself_reaches_the_target_is_sim_in_lockstep_and_comes_back_from_a_kill();
    a_partition_and_packet_loss_are_survived_and_reported();
    third_peers_on_the_link_change_nothing_and_over_plain_tcp_one_is_caught();
    a_sigkilled_launcher_s_namespaces_go_with_the_next_launcher_and_a_stranger_s_never();
}

fn the_controller_across_a_namespace_link_reaches_the_target_and_lockstep_is_still_sim() {
    if !has_for("across_hosts::the_controller_across_a_namespace_link_reaches_the_target…", &SPLIT) {
        return;
    }
    // Realtime at 250 Hz: a zenoh hop each way costs ~0.2–0.3 ms here (two of them per
    // cycle, with the controller's wake-ups), so a 4 ms period leaves room for the OS.
    let ns = namespace("net-rt");
    let out = tmp("net-rt");
    let o =
        run_loop("case-a", "realtime", &ns, &out, &["--rate", "250", "--remote", "controller", "--netns"]);
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("behind zenoh bridges") && stderr.contains("network namespaces"), "{stderr}");
    let sum = summary(&out);
    assert_eq!(sum["outcome"], "reached", "{stderr}");
    assert_eq!(sum["dropped_log_records"], 0);
    let ticks = sum["ticks"].as_u64().unwrap();
    let misses = sum["deadline_misses"].as_u64().unwrap();
    // A deadline bound is evidence only on a quiet machine: with other tenants stealing
    // the CPU (bench's measure, in `conditions`) the misses are the machine's; they are
    // then printed, not judged — seen in CI: 9 % steal, 133 misses in 5589 ticks. What
    // follows is asserted either way.
    let conditions = &sum["conditions"];
    if conditions["clean"] == true {
        assert!(misses * 100 < ticks, "{misses} misses in {ticks} ticks on a quiet machine: {conditions}");
    } else {
        println!("misses not judged, the machine was busy: {misses} in {ticks} ticks; {conditions}");
    }
    let net = &sum["network"];
    assert_eq!(net["remote"], serde_json::json!(["controller"]));
    assert_eq!(net["netns"], true);
    let (near, far) = (&net["bridge_near"], &net["bridge_far"]);
    // What crossed: the bridges put with congestion control *drop* (the loop wants the
    // newest state, not a backlog), so a sample zenoh could not queue while its threads
    // were starved is gone — seen once in CI with both network tests on 2 CPUs: one
    // estimate of 5593. Each such loss leaves a frame unanswered, which the plant counts
    // as a deadline miss: nothing may go missing without one.
    let n = |b: &serde_json::Value, dir: &str, t: &str| b[dir][t].as_u64().unwrap();
    let mut lost = 0;
    for (from, to, t) in [(near, far, "sensor"), (near, far, "estimate"), (far, near, "command")] {
        assert!(n(to, "proxied", t) <= n(from, "sent", t), "{t}: {from} {to}");
        lost += n(from, "sent", t) - n(to, "proxied", t);
    }
    assert!(lost <= misses, "{lost} messages lost on the link, {misses} misses: {near} {far}");
    // Every tick had its command, or counted a miss.
    assert!(near["proxied"]["command"].as_u64().unwrap() + 5 + misses >= ticks, "{near}");
    for b in [near, far] {
        assert_eq!(b["peer_changes"], 1, "{b}");
        for k in ["rejected_local", "invalid", "undecodable", "foreign_link"] {
            assert_eq!(b[k], 0, "{k}: {b}");
        }
        assert!(b["round_trip"]["count"].as_u64().unwrap() > 10, "{b}");
    }
    // Every carried message is timed in each stage of its way: taken and sent on one
    // side, in transit and published on the other.
    let stage = |b: &serde_json::Value, s: &str, k: &str| b["stages"][s][k].as_f64().unwrap();
    let total = |b: &serde_json::Value, dir: &str| {
        b[dir].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum::<u64>()
    };
    for b in [near, far] {
        for s in ["take", "send"] {
            assert_eq!(stage(b, s, "count") as u64, total(b, "sent"), "{s}: {b}");
        }
        for s in ["transit", "publish"] {
            assert_eq!(stage(b, s, "count") as u64, total(b, "proxied"), "{s}: {b}");
        }
    }
    // The command's stages are parts of its return hop: their medians add up to less
    // than the hop's 99th percentile.
    let parts = stage(far, "take", "p50_us")
        + stage(far, "send", "p50_us")
        + stage(near, "transit", "p50_us")
        + stage(near, "publish", "p50_us");
    let hop_p99 = sum["timing"]["return_hop"]["p99_ns"].as_f64().unwrap() / 1e3;
    assert!(parts > 0.0 && parts < hop_p99, "stages {parts} µs, return hop p99 {hop_p99} µs");
    assert_split_clean(&ns, &stderr);
    std::fs::remove_dir_all(&out).unwrap();

    // The same messages and rules across the link: lockstep is still the simulation, bit
    // for bit.
    let ns = namespace("net-ls");
    let out = tmp("net-ls");
    let o = run_loop("case-a", "lockstep", &ns, &out, &["--remote", "controller", "--netns"]);
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{stderr}");
    assert!(
        std::fs::read(out.join("trajectory.csv")).unwrap() == sim_trajectory(&scenario("case-a"), &out),
        "lockstep across the link differs from sim"
    );
    assert_split_clean(&ns, &stderr);
    std::fs::remove_dir_all(&out).unwrap();
}

fn our_controller_on_zenoh_itself_reaches_the_target_is_sim_in_lockstep_and_comes_back_from_a_kill() {
    if !has_for("across_hosts::our_controller_on_zenoh_itself…", &SPLIT) {
        return;
    }
    // `--direct`: no far bridge and no iceoryx2 over there; the controller process is
    // `omnifuzz bridge --as-controller`, the other half of the plant's bridge.
    let ns = namespace("net-direct");
    let out = tmp("net-direct");
    let flags = ["--rate", "250", "--remote", "controller", "--netns", "--direct"];
    let o = run_loop("case-a", "realtime", &ns, &out, &flags);
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{stderr}");
    let sum = summary(&out);
    assert_eq!(sum["outcome"], "reached", "{stderr}");
    assert_eq!(sum["exits"]["controller"], "exit code 0", "{}", sum["exits"]);
    let (ticks, misses) = (sum["ticks"].as_u64().unwrap(), sum["deadline_misses"].as_u64().unwrap());
    if sum["conditions"]["clean"] == true {
        assert!(misses * 100 < ticks, "{misses} misses in {ticks} ticks on a quiet machine");
    }
    let net = &sum["network"];
    let (near, far) = (&net["bridge_near"], &net["bridge_far"]);
    let n = |b: &serde_json::Value, dir: &str, t: &str| b[dir][t].as_u64().unwrap();
    // What the plant's bridge sent reached the node, and every command the node answered
    // reached the plant, but for what zenoh dropped, each of which is a miss.
    let mut lost = 0;
    for (from, to, t) in [(near, far, "sensor"), (near, far, "estimate"), (far, near, "command")] {
        assert!(n(to, "proxied", t) <= n(from, "sent", t), "{t}: {from} {to}");
        lost += n(from, "sent", t) - n(to, "proxied", t);
    }
    assert!(lost <= misses, "{lost} lost, {misses} misses: {near} {far}");
    // The node answered every frame once, from its estimate, and refused nothing but
    // an estimate whose frame zenoh dropped (a miss, again).
    let counts = &far["counts"];
    assert!(counts["processed"].as_u64().unwrap() + 5 + misses >= ticks, "{far}");
    assert!(counts["rejected"].as_u64().unwrap() <= misses, "{far}");
    assert_eq!(far["peer_changes"], 1, "{far}");
    assert!(far["compute"]["count"].as_u64().unwrap() >= n(far, "sent", "command"), "{far}");
    assert!(!out.join("controller.json").exists(), "no iceoryx2 controller ran");
    assert_split_clean(&ns, &stderr);
    std::fs::remove_dir_all(&out).unwrap();

    // Lockstep through it is still the simulation, bit for bit.
    let ns = namespace("net-direct-ls");
    let out = tmp("net-direct-ls");
    let o = run_loop("case-a", "lockstep", &ns, &out, &["--remote", "controller", "--netns", "--direct"]);
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{stderr}");
    assert!(
        std::fs::read(out.join("trajectory.csv")).unwrap() == sim_trajectory(&scenario("case-a"), &out),
        "lockstep with a direct controller differs from sim"
    );
    assert_split_clean(&ns, &stderr);
    std::fs::remove_dir_all(&out).unwrap();

    // Killed and restarted as the controller: the plant's end takes the new one as its
    // peer once the old one has been silent for a second, and the loop recovers. Two
    // third peers hammer the plant's end all along, hello first in the restart window:
    // without the run's certificate neither gets in, so the new peer is the restarted
    // controller.
    let ns = namespace("net-direct-kill");
    let out = tmp("net-direct-kill");
    let o = run_loop(
        "case-a",
        "realtime",
        &ns,
        &out,
        &[
            &flags[..],
            &["--duration", "8", "--supervise", "--kill", "controller@2.5"],
            &["--intruder", "no-certificate,other-authority"],
        ]
        .concat(),
    );
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{stderr}");
    let sum = summary(&out);
    let events: Vec<&str> =
        sum["faults"]["events"].as_array().unwrap().iter().map(|e| e["event"].as_str().unwrap()).collect();
    assert!(events.contains(&"killed") && events.contains(&"restarted"), "{events:?}");
    assert_eq!(sum["exits"]["controller"], "exit code 0", "{}", sum["exits"]);
    let near = &sum["network"]["bridge_near"];
    // Two peers in turn: the controller and its restarted self (whose hellos, while the
    // lock still held the dead one, count as foreign_link — the same certificate, so no
    // contest); an intruder that had taken the lock would be a third.
    assert_eq!(near["peer_changes"], 2, "{near}");
    for i in sum["network"]["intruders"].as_array().unwrap() {
        assert_eq!((i["connected_peers"].as_u64(), i["heard"].as_u64()), (Some(0), Some(0)), "{i}");
    }
    assert_eq!(sum["contested_by"], serde_json::json!([]));
    let stretches = sum["faults"]["stretches"].as_array().unwrap();
    let kill = stretches.iter().max_by_key(|d| d["cycles"].as_u64().unwrap()).unwrap();
    assert!(kill["recovered"] == true && kill["safe_stop"].as_u64().unwrap() > 0, "{kill}");
    assert_split_clean(&ns, &stderr);
    std::fs::remove_dir_all(&out).unwrap();
}

fn a_partition_and_packet_loss_are_survived_and_reported() {
    if !has_for(
        "across_hosts::a_partition_and_packet_loss_are_survived_and_reported",
        &[Need::Root, Need::Ip, Need::Nft],
    ) {
        return;
    }
    // The partition before the encounter (the robot stops in open floor), the loss phase
    // after it, both while the run goes on; through the bridges, then with the plant and
    // the controller on zenoh themselves. The plant's safe stop evades (`watchdog.evade`,
    // as the soak's does): on a busy CI machine the bridged link also drops what the loss
    // phase does not, the robot braked to rest again and again beside the circling
    // obstacle, and a braking safe stop in a moving world is hit (at 13.8 s, before the loss
    // phase, at stop 44; the robot goes round either side after the partition, reaching at
    // 20–30 s). That is the safe stop's known limit, not what this test is about.
    for placement in ["bridged", "direct"] {
        faults_survived(placement);
    }
}

/// The split run with a partition and a loss phase: bridged, as a test plan's case that
/// names a rig file and sets fields of it (what a CI job would run); direct, from flags.
fn faults_survived(placement: &str) {
    let base = tmp(&format!("net-faults-{placement}"));
    let case_a = std::fs::read_to_string(scenario("case-a")).unwrap();
    assert!(!case_a.contains("[watchdog]"), "case A sets its own watchdog now: merge, do not append");
    let evading = base.join("case-a-evading.toml");
    std::fs::write(&evading, format!("{case_a}\n[watchdog]\nevade = true\n")).unwrap();
    let (ns, out, o) = if placement == "bridged" {
        let ns = namespace("net-faults-plan");
        std::fs::create_dir_all(base.join("rigs")).unwrap();
        std::fs::write(
            base.join("rigs/split.toml"),
            "scenario = \"../case-a-evading.toml\"\nrate_hz = 250.0\n[roles]\ncontroller = { remote = { host = \"netns\" } }\n\
             [network]\npartition = \"2:2\"\n",
        )
        .unwrap();
        std::fs::write(
            base.join("plan.toml"),
            format!(
                "name = \"split\"\n[[case]]\nname = \"partition and loss\"\nrig = \"rigs/split.toml\"\n\
                 namespace = \"{ns}\"\nnetwork = {{ loss = \"15:4:5\" }}\n[case.expect]\noutcome = \"reached\"\n"
            ),
        )
        .unwrap();
        let o = omnifuzz(&ns)
            .arg("test")
            .arg(base.join("plan.toml"))
            .arg("--out")
            .arg(base.join("runs"))
            .output()
            .unwrap();
        // A case's namespace is its rig's, told apart by the case's number.
        (format!("{ns}-0"), base.join("runs/partition-and-loss"), o)
    } else {
        let ns = namespace(&format!("net-faults-{placement}"));
        let flags = [
            "--rate",
            "250",
            "--remote",
            "controller",
            "--netns",
            "--partition",
            "2:2",
            "--loss",
            "15:4:5",
            "--direct",
        ];
        let o = loop_command_of(&evading, "realtime", &ns, &base, &flags).output().unwrap();
        (ns, base.clone(), o)
    };
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{stdout}{stderr}");
    let sum = summary(&out);
    let faults = &sum["faults"];
    let kinds: Vec<&str> =
        faults["events"].as_array().unwrap().iter().map(|e| e["event"].as_str().unwrap()).collect();
    assert_eq!(kinds, ["link-down", "link-up", "loss", "loss-end"], "{faults}");
    // The partition: the plant held the last command, then braked to a safe stop, and the
    // loop came back when the link did; every stretch is bounded and recovered (but for
    // one the end of the run cut off within conformance's allowance: a missed last tick,
    // as DegradedStretch::outlasted has it).
    let cut_off = (omnifuzz::conformance::judge::CUT_OFF_ALLOWANCE_S * 250.0) as u64;
    let stretches = faults["stretches"].as_array().unwrap();
    assert!(!stretches.is_empty(), "{faults}");
    assert!(
        stretches.iter().all(|d| d["recovered"] == true || d["cycles"].as_u64().unwrap() <= cut_off),
        "{faults}"
    );
    let partition = stretches.iter().max_by_key(|d| d["cycles"].as_u64().unwrap()).unwrap();
    assert!(
        partition["holding"].as_u64().unwrap() > 0 && partition["safe_stop"].as_u64().unwrap() > 0,
        "{partition}"
    );
    // 2 s at 250 Hz, give or take the hold and zenoh's reconnection.
    let cycles = partition["cycles"].as_u64().unwrap();
    assert!((400..=1500).contains(&cycles), "{partition}");
    assert!(sum["safe_stops"].as_u64().unwrap() >= 1);
    assert_eq!(sum["outcome"], "reached", "{stderr}");
    // Nothing lost from the log: every cycle once, in order.
    assert_eq!(sum["dropped_log_records"], 0);
    let logged: Vec<u64> = column(&out, "cycle").iter().map(|c| c.parse().unwrap()).collect();
    assert!(logged.windows(2).all(|w| w[1] == w[0] + 1), "the log skips or repeats a cycle");
    // A row per tick, and per period a late wake-up skipped (logged, with no frame).
    let periods = sum["ticks"].as_u64().unwrap() + sum["skipped_periods"].as_u64().unwrap();
    assert_eq!(logged.len() as u64, periods);
    assert_split_clean(&ns, &stderr);
    std::fs::remove_dir_all(&base).unwrap();
}

/// A hostile host on the controller's network: a third zenoh peer that overhears what it
/// can, then forges hellos, full-torque commands and ends of run from every session id it
/// learned. Over the run's mutual TLS, one with no certificate and one with a certificate
/// of another authority (with the far end's very name) never connect: lockstep equals
/// `sim` byte for byte. Over `--insecure-tcp` the same intruder gets in, hears the hellos,
/// and the run is contested: non-zero, naming the end that saw it — so the intruder is real
/// and the TLS run's cleanliness is TLS's doing. (Realtime for 4 s there: in lockstep its
/// forged end of run stops the far side, and the plant waits for its commands for ever.)
fn third_peers_on_the_link_change_nothing_and_over_plain_tcp_one_is_caught() {
    if !has_for("across_hosts::third_peers_on_the_link_change_nothing…", &SPLIT) {
        return;
    }
    let ns = namespace("net-tls");
    let out = tmp("net-tls");
    let o = run_loop(
        "case-a",
        "lockstep",
        &ns,
        &out,
        &[
            "--remote",
            "controller",
            "--netns",
            "--intruder",
            "no-certificate,other-authority",
            // A guard against a hang, not a bound on speed: 31 s on a quiet machine, and
            // over 120 s on a busy CI machine (lockstep at 1 kHz over zenoh, every cycle a
            // round trip); the error says whether the run was stuck or only slow.
            "--time-limit",
            "600",
        ],
    );
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{stderr}");
    assert!(
        std::fs::read(out.join("trajectory.csv")).unwrap() == sim_trajectory(&scenario("case-a"), &out),
        "intruders changed the lockstep trajectory"
    );
    let sum = summary(&out);
    let net = &sum["network"];
    assert_eq!(net["security"], "mutual-tls");
    let intruders = net["intruders"].as_array().unwrap();
    assert_eq!(intruders.len(), 2, "{net}");
    for i in intruders {
        assert_eq!((i["connected_peers"].as_u64(), i["heard"].as_u64()), (Some(0), Some(0)), "{i}");
        assert!(i["forged"].as_u64().unwrap() > 0, "it did try: {i}");
    }
    for b in [&net["bridge_near"], &net["bridge_far"]] {
        assert_eq!((b["foreign_link"].as_u64(), b["peer_changes"].as_u64()), (Some(0), Some(1)), "{b}");
    }
    assert_eq!(sum["contested_by"], serde_json::json!([]));
    // The run's one-run keys are gone with it.
    assert!(!out.join("link-certs").exists());
    assert_split_clean(&ns, &stderr);
    std::fs::remove_dir_all(&out).unwrap();

    let ns = namespace("net-tcp");
    let out = tmp("net-tcp");
    let o = run_loop(
        "case-a",
        "realtime",
        &ns,
        &out,
        &[
            &["--rate", "250", "--duration", "4", "--remote", "controller", "--netns", "--insecure-tcp"][..],
            &["--intruder", "insecure-tcp", "--time-limit", "600"],
        ]
        .concat(),
    );
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(
        stderr.contains("warning: --insecure-tcp: the link authenticates nobody"),
        "no warning: {stderr}"
    );
    assert!(!o.status.success(), "an intruder on a plain TCP link went unnoticed: {stderr}");
    let sum = summary(&out);
    let i = &sum["network"]["intruders"][0];
    assert!(i["connected_peers"].as_u64() >= Some(1) && i["learned_ids"].as_u64() >= Some(1), "{i}");
    let contested = sum["contested_by"].to_string();
    assert!(contested.contains("a second peer on the link"), "{contested}");
    assert!(
        sum["faults"]["events"].as_array().unwrap().iter().any(|e| e["event"] == "contested"),
        "{}",
        sum["faults"]
    );
    assert_split_clean(&ns, &stderr);
    std::fs::remove_dir_all(&out).unwrap();
}

fn a_sigkilled_launcher_s_namespaces_go_with_the_next_launcher_and_a_stranger_s_never() {
    if !has_for("across_hosts::a_sigkilled_launcher_s_namespaces_go_with_the_next…", &SPLIT) {
        return;
    }
    use omnifuzz_launcher::network::NetnsPair;
    let netns_exists = |n: &str| Path::new("/run/netns").join(n).exists();
    // A namespace named as a launcher's, made by someone else: refused, and kept. On main,
    // the launcher whose pid it carried failed on it, then deleted it.
    let stranger = u32::MAX - 7;
    let theirs = format!("omnifuzz-{stranger}-far");
    assert!(std::process::Command::new("ip").args(["netns", "add", &theirs]).status().unwrap().success());
    let e = NetnsPair::create(stranger).expect_err("a namespace of the same name exists");
    assert!(e.to_string().contains("did not make it"), "{e}");
    assert!(netns_exists(&theirs), "a stranger's namespace was deleted");
    assert!(!netns_exists(&format!("omnifuzz-{stranger}-near")), "what it made is removed");
    assert!(std::process::Command::new("ip").args(["netns", "del", &theirs]).status().unwrap().success());
    // A launcher SIGKILLed mid-run leaves its pair (nothing can run after SIGKILL)…
    let ns = namespace("net-sigkill");
    let out = tmp("net-sigkill");
    let mut l = Launched::start(loop_command(
        "case-a",
        "realtime",
        &ns,
        &out,
        &["--remote", "controller", "--netns", "--duration", "60"],
    ));
    let pid = l.launcher.0.id();
    let pair = [format!("omnifuzz-{pid}-near"), format!("omnifuzz-{pid}-far")];
    assert!(pair.iter().all(|n| netns_exists(n)), "the run made its pair");
    l.launcher.0.kill().unwrap();
    l.launcher.0.wait().unwrap();
    wait_gone(&l.pids, 20);
    assert!(pair.iter().all(|n| netns_exists(n)), "debris, as expected of a SIGKILL");
    // …and the next launcher that makes a pair removes it, by the dead one's record.
    let next = NetnsPair::create(u32::MAX - 8).unwrap();
    assert!(pair.iter().all(|n| !netns_exists(n)), "the dead launcher's pair is gone");
    drop(next);
    assert!(!netns_exists(&format!("omnifuzz-{}-near", u32::MAX - 8)));
    // What the killed launcher's own node held in shared memory is cleaned, as the next
    // process of the loop would (every one cleans dead nodes as it starts).
    omnifuzz_common::ipc::cleanup_dead_nodes();
    // Its namespace's lock file too, unlocked, as the next run there would.
    drop(omnifuzz_launcher::NamespaceLock::take(&ns).unwrap());
    assert_clean(&ns);
    assert_clean(&format!("{ns}-far"));
    std::fs::remove_dir_all(&out).unwrap();
}
