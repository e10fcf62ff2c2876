//! Looking at a loop while it runs: `echo` prints its messages, `view` serves them to a
//! Foxglove WebSocket client; neither disturbs the loop, which still reaches its target.

use std::io::BufRead;
use std::process::Stdio;

use crate::common::*;

#[test]
fn echo_and_a_websocket_client_see_a_running_loop_which_runs_on_undisturbed() {
    let ns = namespace("live");
    let out = tmp("live");
    let mut run = Launched::start(loop_command("case-a", "realtime", &ns, &out, &[]));

    // echo: the next 30 frames and commands, as JSON lines, in cycle order per topic.
    let echo = omnifuzz(&ns)
        .args(["echo", "--namespace", &ns, "--count", "30", "--topics", "sensor,command"])
        .output()
        .unwrap();
    assert!(echo.status.success(), "{}", String::from_utf8_lossy(&echo.stderr));
    let lines: Vec<serde_json::Value> =
        String::from_utf8_lossy(&echo.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 30);
    for topic in ["sensor", "command"] {
        let cycles: Vec<u64> =
            lines.iter().filter(|v| v["topic"] == topic).map(|v| v["cycle"].as_u64().unwrap()).collect();
        assert!(!cycles.is_empty() && cycles.windows(2).all(|w| w[0] < w[1]), "{topic}: {cycles:?}");
    }

    // view: a client speaking foxglove.websocket.v1 subscribes and receives message data.
    let (mut view, addr) = start_view(&ns);
    let mut req = tungstenite::client::IntoClientRequest::into_client_request(addr.as_str()).unwrap();
    req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.websocket.v1".parse().unwrap());
    let (mut ws, resp) = tungstenite::connect(req).unwrap();
    assert_eq!(resp.headers()["Sec-WebSocket-Protocol"], "foxglove.websocket.v1");
    let text = |ws: &mut tungstenite::WebSocket<_>| -> serde_json::Value {
        match ws.read().unwrap() {
            tungstenite::Message::Text(t) => serde_json::from_str(&t).unwrap(),
            other => panic!("expected text, got {other:?}"),
        }
    };
    assert_eq!(text(&mut ws)["op"], "serverInfo");
    let adv = text(&mut ws);
    assert_eq!(adv["op"], "advertise");
    let pose = adv["channels"].as_array().unwrap().iter().find(|c| c["topic"] == "/robot/pose").unwrap();
    assert_eq!(pose["schemaName"], "foxglove.PoseInFrame");
    let sub =
        serde_json::json!({ "op": "subscribe", "subscriptions": [{ "id": 42, "channelId": pose["id"] }] });
    ws.send(tungstenite::Message::text(sub.to_string())).unwrap();
    // (Time frames, opcode 2, come to every client, subscribed or not.)
    let data = loop {
        if let tungstenite::Message::Binary(b) = ws.read().unwrap()
            && b[0] == 1
        {
            break b;
        }
    };
    assert_eq!(data[0], 1, "message data opcode");
    assert_eq!(u32::from_le_bytes(data[1..5].try_into().unwrap()), 42);
    let msg: serde_json::Value = serde_json::from_slice(&data[13..]).unwrap();
    assert_eq!(msg["frame_id"], "world");
    assert!(msg["pose"]["position"]["x"].is_number());
    drop(ws);
    stop_view(&mut view);

    assert!(run.wait(120).success());
    assert_eq!(summary(&out)["outcome"], "reached", "the loop ran on undisturbed");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn taps_started_before_a_run_cost_it_nothing_and_one_too_many_is_refused_by_name() {
    // On main three `echo`s started first made the run fail (ExceedsMaxSupportedSubscribers,
    // then, with the launcher's namespace check, "namespace in use").
    use omnifuzz_common::ipc::MAX_TAPS;
    let ns = namespace("taps");
    let out = tmp("taps");
    let echo = || {
        KillOnDrop(
            omnifuzz(&ns)
                .args(["echo", "--namespace", &ns, "--topics", "sensor", "--timeout", "60"])
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap(),
        )
    };
    let mut taps: Vec<KillOnDrop> = (0..MAX_TAPS).map(|_| echo()).collect();
    let mut run = Launched::start(loop_command("case-a", "realtime", &ns, &out, &["--duration", "4"]));
    for t in &mut taps {
        let mut err = std::io::BufReader::new(t.0.stderr.take().unwrap());
        let mut l = String::new();
        while !l.contains("listening") {
            l.clear();
            assert!(err.read_line(&mut l).unwrap() > 0, "a tap ended before it listened");
        }
    }
    let extra = omnifuzz(&ns).args(["echo", "--namespace", &ns, "--count", "1"]).output().unwrap();
    let said = String::from_utf8_lossy(&extra.stderr);
    assert!(!extra.status.success() && said.contains(&format!("already has {MAX_TAPS} taps")), "{said}");
    assert!(run.wait(60).success(), "the run with every tap slot taken");
    assert_eq!(summary(&out)["outcome"], "stopped");
    for mut t in taps {
        assert!(t.0.wait().unwrap().success(), "a tap ends with the run");
    }
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn view_turns_away_idle_and_surplus_connections_and_warns_beyond_loopback() {
    // On main 1 000 idle connections gave 1 002 threads held for ever, and --listen
    // 0.0.0.0 said nothing of who could now read the loop.
    use omnifuzz::view::{HANDSHAKE_TIMEOUT, MAX_CLIENTS};
    use std::io::Read;
    let ns = namespace("view-limits");
    let mut view = KillOnDrop(
        omnifuzz(&ns)
            .args(["view", "--namespace", &ns, "--listen", "0.0.0.0:0"])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut err = std::io::BufReader::new(view.0.stderr.take().unwrap());
    let (mut warned, mut addr) = (false, String::new());
    while addr.is_empty() {
        let mut l = String::new();
        assert!(err.read_line(&mut l).unwrap() > 0, "view ended before serving");
        warned |= l.contains("beyond this host's loopback");
        if let Some(i) = l.find("ws://") {
            addr = l[i + 5..].split_whitespace().next().unwrap().replace("0.0.0.0", "127.0.0.1");
        }
    }
    assert!(warned, "no warning for a listener beyond loopback");
    let idle: Vec<std::net::TcpStream> =
        (0..MAX_CLIENTS).map(|_| std::net::TcpStream::connect(&addr).unwrap()).collect();
    // The one too many is closed at once (or reset).
    let mut surplus = std::net::TcpStream::connect(&addr).unwrap();
    surplus.set_read_timeout(Some(HANDSHAKE_TIMEOUT)).unwrap();
    let r = surplus.read(&mut [0u8; 16]);
    assert!(
        matches!(r, Ok(0)) || r.as_ref().is_err_and(|e| e.kind() == std::io::ErrorKind::ConnectionReset),
        "a connection beyond the cap was served: {r:?}"
    );
    // The idle ones are let go after the handshake's deadline, and so is one that trickles
    // a byte now and then (each read alone would be within a per-read timeout).
    for mut s in idle {
        s.set_read_timeout(Some(HANDSHAKE_TIMEOUT * 3)).unwrap();
        let r = s.read(&mut [0u8; 16]);
        assert!(
            matches!(r, Ok(0)) || r.as_ref().is_err_and(|e| e.kind() == std::io::ErrorKind::ConnectionReset),
            "{r:?}"
        );
    }
    let mut trickle = std::net::TcpStream::connect(&addr).unwrap();
    trickle.set_read_timeout(Some(std::time::Duration::from_secs(1))).unwrap();
    let request = b"GET / HTTP/1.1\r\nHost: x\r\nUser-Agent: a-very-slow-client\r\n";
    let closed = request.iter().any(|b| {
        use std::io::Write;
        if trickle.write_all(&[*b]).is_err() {
            return true;
        }
        // A byte, then up to a second's look whether the server has hung up.
        match trickle.read(&mut [0u8; 16]) {
            Ok(0) => true,
            Err(e) => e.kind() == std::io::ErrorKind::ConnectionReset,
            Ok(_) => false,
        }
    });
    assert!(closed, "a handshake trickled over {} s was held open", request.len());
    stop_view(&mut view);
    assert_clean(&ns);
}

#[test]
fn a_view_left_running_lets_the_next_run_have_its_namespace() {
    // A view that re-attached to a loop as it ended kept its services alive: the next run
    // in that namespace found it "in use".
    let ns = namespace("view-two-runs");
    let mut view = KillOnDrop(
        omnifuzz(&ns)
            .args(["view", "--namespace", &ns, "--listen", "127.0.0.1:0"])
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    for i in 0..2 {
        let out = tmp(&format!("view-two-runs-{i}"));
        let o = run_loop("case-a", "realtime", &ns, &out, &["--duration", "2"]);
        assert!(o.status.success(), "run {i} beside a view: {}", String::from_utf8_lossy(&o.stderr));
        std::fs::remove_dir_all(&out).unwrap();
    }
    stop_view(&mut view);
    assert_clean(&ns);
}

#[test]
fn a_view_says_it_waits_for_a_loop_and_with_once_exits_when_the_run_ends() {
    let ns = namespace("view-once");
    let mut view = KillOnDrop(
        omnifuzz(&ns)
            .args(["view", "--once", "--namespace", &ns, "--listen", "127.0.0.1:0"])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let err = std::io::BufReader::new(view.0.stderr.take().unwrap());
    let (lines_tx, lines) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for l in err.lines() {
            let _ = lines_tx.send(l.unwrap());
        }
    });
    // Before any loop: it says it is waiting, not silence.
    let waiting = lines.recv_timeout(std::time::Duration::from_secs(60)).unwrap();
    let waiting = if waiting.contains("ws://") { lines.recv().unwrap() } else { waiting };
    assert!(waiting.contains(&format!("no loop in namespace '{ns}' yet")), "{waiting}");
    let out = tmp("view-once");
    let o = run_loop("case-a", "realtime", &ns, &out, &["--duration", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The run is over: the view ends by itself (bounded), 0, saying why.
    wait_gone(&[view.0.id()], 30);
    let status = view.0.wait().unwrap();
    assert!(status.success(), "{status}");
    let rest: Vec<String> = lines.iter().collect();
    assert!(rest.iter().any(|l| l.contains("ended (--once): exiting")), "{rest:?}");
    assert_clean(&ns);
    std::fs::remove_dir_all(&out).unwrap();
}
