//! `omnifuzz view`: a running loop served live to Foxglove over its WebSocket protocol
//! (`foxglove.websocket.v1`), from a [`crate::tap::Tap`] — a passive subscriber the loop
//! never waits for.
//!
//! One thread reads the tap, turns its messages into the recording's channels by the rule
//! of [`crate::foxglove::live`] (so one Foxglove layout serves a file and a live loop), and
//! hands each to every client's bounded queue; a client that falls behind loses messages
//! (counted in the log) rather than slowing the tap, and the tap could not slow the loop
//! anyway. Each client gets the server's info (with the `time` capability: the stream's
//! clock is the frames' wall-clock stamp) and the channel list with their full schemas, then
//! what it subscribes to. The protocol subset is the one Foxglove's own servers start with:
//! `serverInfo`, `advertise`, `subscribe`/`unsubscribe`, message data (opcode 1) and time
//! (opcode 2). A client that does not offer the subprotocol is refused at the handshake.

use std::collections::HashMap;
use std::net::{TcpListener, TcpStream};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Context;
use crossbeam_channel::{Receiver, Sender, TrySendError, bounded};
use serde_json::{Value, json};
use tungstenite::Message;
use tungstenite::handshake::server::{ErrorResponse, Request, Response};

use crate::foxglove::Geometry;
use crate::foxglove::live::{CHANNELS, Live, Out};
use crate::tap::Tap;

/// The WebSocket subprotocol Foxglove speaks.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// Messages a client may queue before it starts losing them (~1 s at 1 kHz, 4 channels).
const CLIENT_QUEUE: usize = 4096;

/// Clients served at once: one more is turned away (each costs a thread and its queue).
pub const MAX_CLIENTS: usize = 16;

/// How long a connection may take to finish its WebSocket handshake, and to write or read
/// any one frame after: an idle socket must not hold a thread for ever.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);

/// One frame for the clients: a channel's message (channel id, timestamp ns, JSON bytes),
/// or the stream's time (channel [`TIME`]).
type Outgoing = (u32, u64, Arc<Vec<u8>>);

/// The channel id that stands for a `time` message in a client's queue (no channel has it).
const TIME: u32 = 0;

/// Serves the loop in `namespace` on `listen` until SIGINT/SIGTERM (or, `once`, until the
/// first run's end), drawing the scene at `geometry`'s sizes.
pub fn serve(namespace: &str, listen: &str, geometry: Geometry, once: bool) -> anyhow::Result<()> {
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
            if !omnifuzz_common::ipc::loop_exists(&ns) {
                omnifuzz_launcher::note!(
                    "view: no loop in namespace '{ns}' yet: waiting for one (Ctrl-C to stop)"
                );
            }
            let tap = match Tap::open(&ns, Duration::MAX, &|| tap_stop.requested()) {
                Ok(t) => t,
                Err(_) if tap_stop.requested() => break,
                Err(e) => return Err(e),
            };
            let mut live = Live::new(geometry);
            while !tap_stop.requested() {
                let got = tap.next(100_000_000)?;
                let ended = got.iter().any(|m| m.is_end_of_run());
                for (channel, ts, bytes) in live.on_batch(got, wall_ns()).into_iter().map(outgoing) {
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
                if ended {
                    drop(tap);
                    if once {
                        omnifuzz_launcher::note!("view: the run in namespace '{ns}' ended (--once): exiting");
                        break 'loops;
                    }
                    omnifuzz_launcher::note!(
                        "view: the run in namespace '{ns}' ended; serving the next one there (--once exits at a run's end)"
                    );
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

fn wall_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// A client queue's entry for what the stream sends.
fn outgoing(o: Out) -> (u32, u64, Vec<u8>) {
    match o {
        Out::Message { channel, ns, json } => {
            (channel as u32 + 1, ns, serde_json::to_vec(&json).unwrap_or_default())
        }
        Out::Time(ns) => (TIME, ns, Vec::new()),
    }
}

/// The `advertise` message: every channel of [`CHANNELS`] (id = index + 1), JSON with the
/// recording's full JSON schema.
fn advertise() -> Value {
    let channels: Vec<Value> = CHANNELS
        .iter()
        .enumerate()
        .map(|(i, c)| {
            json!({
                "id": i + 1, "topic": c.topic, "encoding": "json", "schemaName": c.schema_name,
                "schema": c.schema(), "schemaEncoding": "jsonschema",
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
        if !offered.split(',').any(|p| p.trim() == SUBPROTOCOL) {
            // A client that speaks something else would read our frames as garbage.
            let mut refused = ErrorResponse::new(Some(format!("this server speaks only {SUBPROTOCOL}\n")));
            *refused.status_mut() = tungstenite::http::StatusCode::BAD_REQUEST;
            return Err(refused);
        }
        resp.headers_mut()
            .insert("Sec-WebSocket-Protocol", SUBPROTOCOL.parse().expect("a valid header value"));
        Ok(resp)
    })
    .map_err(|e| anyhow::anyhow!("handshake: {e}"))?;
    let info = json!({
        "op": "serverInfo", "name": "omnifuzz view", "capabilities": ["time"], "supportedEncodings": [],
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
            if channel == TIME {
                ws.write(Message::binary(time_frame(ts)))?;
                sent = true;
            } else if let Some(sub) = subscribed.get(&channel) {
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
                // Ids are u32 on the wire: a larger one is no id (not one cut to 32 bits).
                let id = s["id"].as_u64().and_then(|v| u32::try_from(v).ok());
                let ch = s["channelId"].as_u64().and_then(|v| u32::try_from(v).ok());
                if let (Some(id), Some(ch)) = (id, ch) {
                    subscribed.insert(ch, id);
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

/// A binary time frame: opcode 2, timestamp (u64 LE).
pub fn time_frame(timestamp_ns: u64) -> Vec<u8> {
    let mut f = Vec::with_capacity(9);
    f.push(2);
    f.extend_from_slice(&timestamp_ns.to_le_bytes());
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
        on_request(
            r#"{"op":"subscribe","subscriptions":[{"id":4294967296,"channelId":4294967298}]}"#,
            &mut s,
        );
        assert_eq!(s.len(), 1, "ids beyond u32 are refused, not truncated");
        let f = frame(8, 0x0102, b"{}");
        assert_eq!(&f[..], &[1, 8, 0, 0, 0, 2, 1, 0, 0, 0, 0, 0, 0, b'{', b'}']);
        assert_eq!(time_frame(0x0102), [2, 2, 1, 0, 0, 0, 0, 0, 0]);
        let channels = advertise()["channels"].as_array().unwrap().clone();
        assert_eq!(channels.len(), CHANNELS.len());
        for c in channels {
            let schema: Value = serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
            assert!(schema["properties"].is_object(), "{} advertises its full schema", c["topic"]);
        }
    }
}
