//! `omnifuzz view`: a running loop served live to Foxglove over its WebSocket protocol
//! (`foxglove.websocket.v1`), from a [`crate::tap::Tap`] — a passive subscriber the loop
//! never waits for.
//!
//! One thread reads the tap and hands every message to each client's bounded queue; a
//! client that falls behind loses messages (counted in the log) rather than slowing the
//! tap, and the tap could not slow the loop anyway. Each client gets the server's info and
//! the channel list, then what it subscribes to: the three loop topics as JSON and the
//! robot's pose as `foxglove.PoseInFrame`, stamped with the frame's simulated time (as in
//! `run.mcap`). The protocol subset is the one Foxglove's own servers start with:
//! `serverInfo`, `advertise`, `subscribe`/`unsubscribe`, binary message data (opcode 1).

use std::collections::HashMap;
use std::net::{TcpListener, TcpStream};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Context;
use crossbeam_channel::{Receiver, Sender, TrySendError, bounded};
use serde_json::{Value, json};
use tungstenite::Message;
use tungstenite::handshake::server::{Request, Response};

use crate::tap::{Tap, Tapped};

/// The WebSocket subprotocol Foxglove speaks.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// The channels served: id, topic, schema name.
pub const CHANNELS: [(u32, &str, &str); 4] = [
    (1, "/omnifuzz/sensor", "omnifuzz.SensorFrame"),
    (2, "/omnifuzz/estimate", "omnifuzz.ObstacleEstimate"),
    (3, "/omnifuzz/command", "omnifuzz.WheelCommand"),
    (4, "/robot/pose", "foxglove.PoseInFrame"),
];

/// Messages a client may queue before it starts losing them (~1 s at 1 kHz, 4 channels).
const CLIENT_QUEUE: usize = 4096;

/// Clients served at once: one more is turned away (each costs a thread and its queue).
pub const MAX_CLIENTS: usize = 16;

/// How long a connection may take to finish its WebSocket handshake, and to write or read
/// any one frame after: an idle socket must not hold a thread for ever.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);

/// One message for the clients: channel, timestamp (ns), JSON bytes.
type Outgoing = (u32, u64, Arc<Vec<u8>>);

/// Serves the loop in `namespace` on `listen` until SIGINT/SIGTERM.
pub fn serve(namespace: &str, listen: &str) -> anyhow::Result<()> {
    omnifuzz_common::ipc::check_namespace(namespace)?;
    let stop = omnifuzz_common::signals::Termination::install()?;
    let listener = TcpListener::bind(listen).with_context(|| format!("cannot listen on {listen}"))?;
    let addr = listener.local_addr()?;
    if !addr.ip().is_loopback() {
        omnifuzz_launcher::note!(
            "warning: view listens on {addr}, beyond this host's loopback: anyone who reaches it can read the loop's data (the server has no authentication); --listen 127.0.0.1:{} keeps it local",
            addr.port()
        );
    }
    let active = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    listener.set_nonblocking(true)?;
    let clients: Arc<Mutex<Vec<Sender<Outgoing>>>> = Arc::default();
    let tap_clients = Arc::clone(&clients);
    let tap_stop = stop.clone();
    let ns = namespace.to_string();
    // iceoryx2 ports stay on the thread that made them: the tap is opened there, and says
    // whether it could be.
    let (opened_tx, opened) = bounded::<anyhow::Result<()>>(1);
    let reader = std::thread::spawn(move || -> anyhow::Result<()> {
        let mut lost = 0u64;
        // Serving starts at once; the tap waits for a loop below (an error there ends the
        // view with it).
        let _ = opened_tx.send(Ok(()));
        // One loop after another: a tap is let go at each end of run (holding the
        // services would make the next run find its namespace in use), then waits for the
        // next loop.
        'loops: while !tap_stop.requested() {
            let tap = match Tap::open(&ns, Duration::MAX, &|| tap_stop.requested()) {
                Ok(t) => t,
                Err(_) if tap_stop.requested() => break,
                Err(e) => return Err(e),
            };
            while !tap_stop.requested() {
                let got = tap.next(100_000_000)?;
                let ended = got.iter().any(|m| m.is_end_of_run());
                for m in got {
                    for (channel, ts, bytes) in outgoing(&m) {
                        let bytes = Arc::new(bytes);
                        let mut list = tap_clients.lock().expect("no panics hold this lock");
                        list.retain(|c| match c.try_send((channel, ts, Arc::clone(&bytes))) {
                            Ok(()) => true,
                            Err(TrySendError::Full(_)) => {
                                lost += 1;
                                true
                            }
                            Err(TrySendError::Disconnected(_)) => false,
                        });
                    }
                }
                if ended {
                    drop(tap);
                    // Let go until the loop's services are gone, then wait for the next:
                    // to open them again now would keep them alive, and the next run
                    // would find its namespace in use.
                    while omnifuzz_common::ipc::loop_exists(&ns) && !tap_stop.requested() {
                        std::thread::sleep(Duration::from_millis(100));
                    }
                    continue 'loops;
                }
            }
        }
        if lost > 0 {
            tracing::warn!("view: {lost} messages dropped for clients that fell behind");
        }
        Ok(())
    });
    opened.recv().context("the tap thread ended before opening")??;
    omnifuzz_launcher::note!(
        "view: serving namespace '{namespace}' on ws://{addr} (Foxglove: Open connection → Foxglove WebSocket)"
    );
    while !stop.requested() && !reader.is_finished() {
        match listener.accept() {
            Ok((stream, peer)) => {
                use std::sync::atomic::Ordering;
                if active.fetch_add(1, Ordering::AcqRel) >= MAX_CLIENTS {
                    active.fetch_sub(1, Ordering::AcqRel);
                    tracing::warn!("view: {peer} turned away: {MAX_CLIENTS} clients are served already");
                    drop(stream);
                    continue;
                }
                let (tx, rx) = bounded(CLIENT_QUEUE);
                clients.lock().expect("no panics hold this lock").push(tx);
                let stop = stop.clone();
                let active = Arc::clone(&active);
                std::thread::spawn(move || {
                    if let Err(e) = client(stream, rx, &stop) {
                        tracing::info!("view: client {peer} left: {e:#}");
                    }
                    active.fetch_sub(1, Ordering::AcqRel);
                });
            }
            // Start-up and idle only: the listener has no readiness event to wait on here.
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20))
            }
            Err(e) => return Err(e).context("accept"),
        }
    }
    match reader.join() {
        Ok(r) => r,
        Err(_) => anyhow::bail!("the tap thread panicked"),
    }
}

/// A client's socket with a deadline on its reads (the handshake's): each read waits at
/// most until then, and one after it fails as timed out.
struct Deadline {
    stream: TcpStream,
    until: Option<std::time::Instant>,
}

impl std::io::Read for Deadline {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if let Some(until) = self.until {
            let left = until.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Err(std::io::Error::new(std::io::ErrorKind::TimedOut, "the handshake took too long"));
            }
            self.stream.set_read_timeout(Some(left))?;
        }
        self.stream.read(buf)
    }
}

impl std::io::Write for Deadline {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.stream.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.stream.flush()
    }
}

/// The frames a tapped message becomes (the robot's pose besides a frame).
fn outgoing(m: &Tapped) -> Vec<(u32, u64, Vec<u8>)> {
    let (topic, v) = m.to_json();
    let channel = match topic {
        "sensor" => 1,
        "estimate" => 2,
        _ => 3,
    };
    let mut out = Vec::with_capacity(2);
    let ts = match m {
        Tapped::Frame(f) => crate::mcap::log_time(f.sim_time),
        _ => 0,
    };
    out.push((channel, ts, serde_json::to_vec(&v).unwrap_or_default()));
    if let Tapped::Frame(f) = m {
        let [x, y, theta, ..] = f.robot;
        let pose = crate::mcap::pose_in_frame(f.sim_time.max(0.0), x, y, theta);
        out.push((4, ts, serde_json::to_vec(&pose).unwrap_or_default()));
    }
    out
}

/// The `advertise` message: every channel, JSON with a permissive JSON schema.
fn advertise() -> Value {
    let channels: Vec<Value> = CHANNELS
        .iter()
        .map(|(id, topic, schema)| {
            json!({
                "id": id, "topic": topic, "encoding": "json", "schemaName": schema,
                "schema": json!({ "type": "object", "title": schema }).to_string(), "schemaEncoding": "jsonschema",
            })
        })
        .collect();
    json!({ "op": "advertise", "channels": channels })
}

/// One client: handshake, info, channels, then its subscriptions until it leaves.
fn client(
    stream: TcpStream,
    rx: Receiver<Outgoing>,
    stop: &omnifuzz_common::signals::Termination,
) -> anyhow::Result<()> {
    stream.set_nonblocking(false)?;
    // A connection that does not finish its handshake within the deadline — however it
    // trickles its bytes — is let go; so is a client that stops reading what it is sent.
    stream.set_write_timeout(Some(HANDSHAKE_TIMEOUT))?;
    let stream = Deadline { stream, until: Some(std::time::Instant::now() + HANDSHAKE_TIMEOUT) };
    let mut ws = tungstenite::accept_hdr(stream, |req: &Request, mut resp: Response| {
        let offered = req.headers().get("Sec-WebSocket-Protocol").and_then(|v| v.to_str().ok()).unwrap_or("");
        if offered.split(',').any(|p| p.trim() == SUBPROTOCOL) {
            resp.headers_mut()
                .insert("Sec-WebSocket-Protocol", SUBPROTOCOL.parse().expect("a valid header value"));
        }
        Ok(resp)
    })
    .map_err(|e| anyhow::anyhow!("handshake: {e}"))?;
    let info = json!({
        "op": "serverInfo", "name": "omnifuzz view", "capabilities": [], "supportedEncodings": [],
        "metadata": {}, "sessionId": format!("{}", std::process::id()),
    });
    ws.send(Message::text(info.to_string()))?;
    ws.send(Message::text(advertise().to_string()))?;
    ws.get_mut().until = None;
    ws.get_ref().stream.set_read_timeout(Some(Duration::from_millis(10)))?;
    // channel → subscription id
    let mut subscribed: HashMap<u32, u32> = HashMap::new();
    while !stop.requested() {
        match ws.read() {
            Ok(Message::Text(t)) => on_request(&t, &mut subscribed),
            Ok(Message::Close(_)) => return Ok(()),
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(e) => return Err(e.into()),
        }
        let mut sent = false;
        for (channel, ts, bytes) in rx.try_iter().take(1024) {
            if let Some(sub) = subscribed.get(&channel) {
                ws.write(Message::binary(frame(*sub, ts, &bytes)))?;
                sent = true;
            }
        }
        if sent {
            ws.flush()?;
        }
    }
    let _ = ws.close(None);
    Ok(())
}

/// Applies a client's `subscribe`/`unsubscribe` (anything else is ignored, as the
/// protocol allows for capabilities a server does not have).
fn on_request(text: &str, subscribed: &mut HashMap<u32, u32>) {
    let Ok(v) = serde_json::from_str::<Value>(text) else { return };
    match v["op"].as_str() {
        Some("subscribe") => {
            for s in v["subscriptions"].as_array().into_iter().flatten() {
                if let (Some(id), Some(ch)) = (s["id"].as_u64(), s["channelId"].as_u64()) {
                    subscribed.insert(ch as u32, id as u32);
                }
            }
        }
        Some("unsubscribe") => {
            let ids: Vec<u64> =
                v["subscriptionIds"].as_array().into_iter().flatten().filter_map(Value::as_u64).collect();
            subscribed.retain(|_, sub| !ids.contains(&u64::from(*sub)));
        }
        _ => {}
    }
}

/// A binary message-data frame: opcode 1, subscription id (u32 LE), timestamp (u64 LE),
/// payload.
pub fn frame(subscription: u32, timestamp_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut f = Vec::with_capacity(13 + payload.len());
    f.push(1);
    f.extend_from_slice(&subscription.to_le_bytes());
    f.extend_from_slice(&timestamp_ns.to_le_bytes());
    f.extend_from_slice(payload);
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subscriptions_follow_the_client_and_frames_have_the_protocol_layout() {
        let mut s = HashMap::new();
        on_request(
            r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":4},{"id":8,"channelId":1}]}"#,
            &mut s,
        );
        assert_eq!((s.get(&4), s.get(&1)), (Some(&7), Some(&8)));
        on_request(r#"{"op":"unsubscribe","subscriptionIds":[7]}"#, &mut s);
        assert_eq!(s.len(), 1);
        on_request("not json", &mut s);
        let f = frame(8, 0x0102, b"{}");
        assert_eq!(&f[..], &[1, 8, 0, 0, 0, 2, 1, 0, 0, 0, 0, 0, 0, b'{', b'}']);
    }
}
