//! zenoh's own round trip, measured as the bridge uses zenoh (a peer over TCP, express
//! publishers at real-time priority, callback subscribers, a 224-byte payload — a
//! command's size), so `omnifuzz bench` can set the bridged hop beside what zenoh itself
//! costs between the same two network namespaces.
//!
//! The pinger sends one ping per period (on absolute deadlines, as the plant ticks) and
//! records half of each round trip — the one-way time, on its own clock; the ponger
//! answers each ping from zenoh's callback.

use std::sync::mpsc;
use std::time::Duration;

use hdrhistogram::Histogram;
use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::signals::Termination;
use zenoh::Wait;

use crate::process::{BridgeOptions, key, zenoh_config, zenoh_error};

/// A payload the size of a command.
const PAYLOAD: usize = 224;

/// Pings sent before recording starts (connection set-up, first-use costs).
const WARM_UP: u64 = 100;

fn session(link: &str, listen: &[String], connect: &[String]) -> anyhow::Result<zenoh::Session> {
    let o = BridgeOptions {
        namespace: String::new(),
        link: link.to_string(),
        remote: Vec::new(),
        listen: listen.to_vec(),
        connect: connect.to_vec(),
        pin: None,
    };
    zenoh::open(zenoh_config(&o)?).wait().map_err(zenoh_error("open the session"))
}

fn express(s: &zenoh::Session, k: String) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    s.declare_publisher(k)
        .express(true)
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .priority(zenoh::qos::Priority::RealTime)
        .wait()
        .map_err(zenoh_error("declare a publisher"))
}

/// Answers pings on `link` until a stop request.
pub fn pong(link: &str, listen: &[String], connect: &[String], stop: &Termination) -> anyhow::Result<u64> {
    let s = session(link, listen, connect)?;
    let publisher = std::sync::Arc::new(express(&s, key(link, "pong"))?);
    let answered = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let (p, n) = (publisher.clone(), answered.clone());
    let _sub = s
        .declare_subscriber(key(link, "ping"))
        .callback(move |sample| {
            if p.put(sample.payload().clone()).wait().is_ok() {
                n.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
        })
        .wait()
        .map_err(zenoh_error("declare the subscriber"))?;
    while !stop.requested() {
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(answered.load(std::sync::atomic::Ordering::Relaxed))
}

/// Pings at `rate_hz` for `duration_s` once the ponger answers; returns the one-way
/// times (half round trips), ns, and how many pings went unanswered within a period.
pub fn ping(
    link: &str,
    listen: &[String],
    connect: &[String],
    rate_hz: f64,
    duration_s: f64,
    stop: &Termination,
) -> anyhow::Result<(Histogram<u64>, u64)> {
    let s = session(link, listen, connect)?;
    let publisher = express(&s, key(link, "ping"))?;
    let (tx, rx) = mpsc::sync_channel::<u64>(1024);
    let _sub = s
        .declare_subscriber(key(link, "pong"))
        .callback(move |sample| {
            let now = monotonic_ns();
            let b = sample.payload().to_bytes();
            if b.len() >= 8 {
                let sent = u64::from_le_bytes(b[..8].try_into().expect("8 bytes"));
                let _ = tx.try_send(now.saturating_sub(sent));
            }
        })
        .wait()
        .map_err(zenoh_error("declare the subscriber"))?;
    let period = (1e9 / rate_hz) as u64;
    let mut one_way = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3).expect("static bounds");
    let mut payload = vec![0u8; PAYLOAD];
    // Until the ponger answers (it may start after us), once per period, for up to 30 s.
    let since = monotonic_ns();
    loop {
        payload[..8].copy_from_slice(&monotonic_ns().to_le_bytes());
        let _ = publisher.put(payload.clone()).wait();
        if rx.recv_timeout(Duration::from_nanos(period.max(10_000_000))).is_ok() {
            break;
        }
        if stop.requested() || monotonic_ns() - since > 30_000_000_000 {
            anyhow::bail!("no answer from a ponger on link '{link}' within 30 s");
        }
    }
    let pings = WARM_UP + (duration_s * rate_hz) as u64;
    let mut unanswered = 0;
    let mut next = monotonic_ns();
    for i in 0..pings {
        if stop.requested() {
            break;
        }
        next += period;
        payload[..8].copy_from_slice(&monotonic_ns().to_le_bytes());
        let _ = publisher.put(payload.clone()).wait();
        // An answer comes within the period or counts as lost; a late one is drained next.
        let deadline = Duration::from_nanos(next.saturating_sub(monotonic_ns()));
        match rx.recv_timeout(deadline) {
            Ok(rt) if i >= WARM_UP => {
                let _ = one_way.record((rt / 2).max(1));
            }
            Ok(_) => {}
            Err(_) => unanswered += u64::from(i >= WARM_UP),
        }
        while rx.try_recv().is_ok() {}
        let left = next.saturating_sub(monotonic_ns());
        if left > 0 {
            // Pacing to the next period's deadline, as the plant's ticker does.
            std::thread::sleep(Duration::from_nanos(left));
        }
    }
    Ok((one_way, unanswered))
}
