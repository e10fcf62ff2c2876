//! Who may drive the loop (docs/protocol.md, "Who may fill a role"): in a launched run the
//! launcher is the root of trust. An outsider that made the namespace's services first is
//! refused before anything starts, by pid; one that joins later — named like our own
//! processes, holding a claim, racing a restart — is no process the launcher started, so
//! nothing it sends is believed.

use omnifuzz_common::ipc::{Loop, WaitMode, wait};
use omnifuzz_common::messages::WheelCommand;
use omnifuzz_common::mode::Role;

use crate::common::*;

#[test]
fn a_namespace_squatted_before_the_run_is_refused_naming_the_squatter() {
    // The squat of the hostile tester: every role's claim service made first, admitting
    // eight claimants, the first claim of each held.
    let ns = namespace("squat");
    let out = tmp("squat");
    let squatter = Loop::open(&ns, "x").unwrap();
    let claims: Vec<_> = Role::ALL.into_iter().map(|r| squatter.claim(r).unwrap()).collect();
    for flags in [&[][..], &["--supervise"][..]] {
        let o = run_loop("case-a", "realtime", &ns, &out, &[flags, &["--duration", "3"]].concat());
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "a squatted namespace was run ({flags:?}):\n{stderr}");
        assert!(stderr.contains("already in use"), "{stderr}");
        assert!(stderr.contains(&format!("pid {}", std::process::id())), "the squatter is named: {stderr}");
        assert!(!out.join("trajectory.csv").exists(), "nothing may run in it");
    }
    drop((claims, squatter));
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_thief_in_the_restart_window_drives_nothing() {
    // The controller is killed at 2 s and restarted; the moment it is gone an outsider
    // cleans up after it, takes the controller's claim under our controller's node name
    // and answers every frame with full torque — what won the restart window on main.
    let ns = namespace("thief");
    let out = tmp("thief");
    let mut run = Launched::start(loop_command(
        "case-a",
        "realtime",
        &ns,
        &out,
        &["--duration", "5", "--supervise", "--kill", "controller@2"],
    ));
    let controller = run.pids[2];
    let since = omnifuzz_common::clock::monotonic_ns();
    while alive(controller) {
        assert!(omnifuzz_common::clock::monotonic_ns() - since < 20_000_000_000, "never killed");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    omnifuzz_common::ipc::cleanup_dead_nodes();
    let thief = Loop::open(&ns, "controller").unwrap();
    let claim = thief.claim(Role::Controller);
    let frames = thief.sensor.inbox().unwrap();
    let commands = thief.command.outbox().unwrap();
    let mut forged = 0u64;
    while run.launcher.0.try_wait().unwrap().is_none() {
        wait(WaitMode::Event, &[&frames], omnifuzz_common::clock::monotonic_ns() + 50_000_000).unwrap();
        while let Some(f) = frames.receive().unwrap() {
            let c = WheelCommand {
                epoch: f.message.epoch,
                cycle: f.message.cycle,
                t_sensor_ns: f.message.t_sensor_ns,
                torques: [1000.0; 3],
                ..Default::default()
            };
            commands.send(c).unwrap();
            forged += 1;
        }
    }
    drop((claim, commands, frames, thief));
    // Contested: nothing the thief sent was believed, and the run says so and fails.
    let status = run.wait(30);
    let said: Vec<String> = run.stderr.iter().collect();
    assert!(!status.success(), "a contested run exited 0: {said:?}");
    assert!(forged > 100, "the thief answered {forged} frames");
    let s = summary(&out);
    let me = format!("pid {}", std::process::id());
    let contested = s["contested_by"].as_array().unwrap();
    assert!(contested.iter().any(|c| c.as_str().unwrap().contains(&me)), "the thief is named: {contested:?}");
    assert!(said.iter().any(|l| l.contains("contested") && l.contains(&me)), "{said:?}");
    assert!(s["foreign_messages"].as_u64().unwrap() >= forged / 2, "its commands counted as foreign: {s}");
    // Not one of its torques was applied: its command, saturated, is the same positive
    // torque on all three wheels (a spin on the spot), which our controller never asks.
    let rows = omnifuzz_launcher::output::read_trajectory(&out.join("trajectory.csv")).unwrap();
    let spins =
        rows.iter().filter(|r| r.applied[0] > 0.0 && r.applied.iter().all(|u| *u == r.applied[0])).count();
    assert_eq!(spins, 0, "the thief's torque was applied in {spins} cycles");
    let events: Vec<&str> =
        s["faults"]["events"].as_array().unwrap().iter().map(|e| e["event"].as_str().unwrap()).collect();
    assert!(events.contains(&"restarted") && events.contains(&"contested"), "{events:?}");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn the_python_example_follows_the_restarted_plant_not_a_forger_named_like_it() {
    // What the Python example did on main: it believed "the live node named <ns>.plant on
    // the plant's claim" and kept believing it, so after a plant restart a forger of that
    // name was followed and the real plant ignored. Here the forger (`--rogue`) has a node
    // per role named as ours, holds the plant's claim before anyone starts and takes it
    // again when the plant dies; in lockstep, a controller that followed it would leave
    // the restarted plant without commands and the run would fail.
    use crate::common::need::python_with_iceoryx2;
    if !has_for("trust::the_python_example_follows_the_restarted_plant…", &[Need::Python]) {
        return;
    }
    let py = python_with_iceoryx2().expect("checked just now");
    let script =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples/python-controller/controller.py");
    let cmd = format!("{} {}", py.display(), script.display());
    let ns = namespace("py-restart");
    let out = tmp("py-restart");
    let o = run_loop(
        "case-a",
        "lockstep",
        &ns,
        &out,
        &["--controller-cmd", &cmd, "--rogue", "--supervise", "--kill", "plant@1.5", "--time-limit", "120"],
    );
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{stderr}");
    let s = summary(&out);
    assert_eq!(s["outcome"], "reached", "{stderr}");
    let events: Vec<&str> =
        s["faults"]["events"].as_array().unwrap().iter().map(|e| e["event"].as_str().unwrap()).collect();
    assert!(events.contains(&"killed") && events.contains(&"restarted"), "{events:?}");
    let forged = &s["forged"];
    assert!(forged["frames"].as_u64().unwrap() > 10, "the forger was at it: {forged}");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}
