//! zenoh's own round trip, measured as the bridge uses zenoh (a peer over mutual TLS or plain TCP, express
//! publishers at real-time priority, callback subscribers, a 224-byte payload — a
//! command's size), so `omnifuzz bench` can set the bridged hop beside what zenoh itself
//! costs between the same two network namespaces.
//!
//! The pinger sends one ping per period (on absolute deadlines, as the plant ticks) and
//! records half of each round trip — the one-way time, on its own clock; the ponger
//! answers each ping from zenoh's callback.
//!
//! Each round trip is timed twice. **As zenoh's `z_ping` times it**: the answer taken by
//! the pinger's application thread, which zenoh's receive thread has to wake (`z_ping`
//! blocks in its subscriber's `recv()`; ours in a channel its callback feeds). That is
//! zenoh's own ping-pong, and what `omnifuzz bench` holds the bridged hop against: a
//! bridge, like any zenoh application, has its answer delivered to a thread of its own.
//! **In the callback**: the same answer timestamped on zenoh's receive thread, before
//! any application wake-up — the transport alone, the floor no application reaches.

use std::sync::mpsc;
use std::time::Duration;

use hdrhistogram::Histogram;
use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::latency::{histogram, record};
use omnifuzz_common::signals::Termination;
use zenoh::Wait;

use crate::process::{BridgeOptions, key, zenoh_error};

/// A payload the size of a command.
const PAYLOAD: usize = 224;

/// Pings sent before recording starts (connection set-up, first-use costs).
const WARM_UP: u64 = 100;

fn session(o: &BridgeOptions) -> anyhow::Result<crate::process::LinkSession> {
    crate::process::LinkSession::open(o)
}

/// With the bridge's settings, as a realtime loop has them.
fn express(s: &zenoh::Session, k: String) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    crate::process::express(s, k, false)
}

/// What a ping run measured: one-way times (half round trips), ns.
#[derive(Debug)]
pub struct PingReport {
    /// As `z_ping` measures: until the pinger's application thread has the answer.
    pub one_way: Histogram<u64>,
    /// Until zenoh's receive thread ran the subscriber's callback with it.
    pub one_way_callback: Histogram<u64>,
    /// Pings not answered within their period.
    pub unanswered: u64,
}

/// Answers pings on `link` until a stop request.
pub fn pong(o: &BridgeOptions, stop: &Termination) -> anyhow::Result<u64> {
    let s = session(o)?;
    let link = o.link.as_str();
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

/// Pings at `rate_hz` for `duration_s` once the ponger answers.
pub fn ping(
    o: &BridgeOptions,
    rate_hz: f64,
    duration_s: f64,
    stop: &Termination,
) -> anyhow::Result<PingReport> {
    let s = session(o)?;
    let link = o.link.as_str();
    let publisher = express(&s, key(link, "ping"))?;
    // (when sent, when the callback ran), both on this process's clock.
    let (tx, rx) = mpsc::sync_channel::<(u64, u64)>(1024);
    let _sub = s
        .declare_subscriber(key(link, "pong"))
        .callback(move |sample| {
            let now = monotonic_ns();
            let b = sample.payload().to_bytes();
            if b.len() >= 8 {
                let sent = u64::from_le_bytes(b[..8].try_into().expect("8 bytes"));
                let _ = tx.try_send((sent, now));
            }
        })
        .wait()
        .map_err(zenoh_error("declare the subscriber"))?;
    let period = (1e9 / rate_hz) as u64;
    let (mut one_way, mut one_way_callback) = (histogram(), histogram());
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
        let sent = monotonic_ns();
        payload[..8].copy_from_slice(&sent.to_le_bytes());
        let _ = publisher.put(payload.clone()).wait();
        // This ping's own answer, within the period, or it counts as lost.
        match own_answer(&rx, sent, next) {
            Some((called, taken)) if i >= WARM_UP => {
                record(&mut one_way, taken.saturating_sub(sent) / 2);
                record(&mut one_way_callback, called.saturating_sub(sent) / 2);
            }
            Some(_) => {}
            None => unanswered += u64::from(i >= WARM_UP),
        }
        let left = next.saturating_sub(monotonic_ns());
        if left > 0 {
            // Pacing to the next period's deadline, as the plant's ticker does.
            std::thread::sleep(Duration::from_nanos(left));
        }
    }
    Ok(PingReport { one_way, one_way_callback, unanswered })
}

/// Waits until `deadline_ns` for the answer to the ping sent at `sent` (an answer carries
/// its ping's send time, and the time its callback ran); returns that callback time and
/// when this thread took the answer. An earlier ping's late answer is skipped, not taken
/// for this one's: read as this one's, it would put every later answer a period late
/// (each ping finding its predecessor's answer waiting), and the one-way time would read
/// half a period.
fn own_answer(rx: &mpsc::Receiver<(u64, u64)>, sent: u64, deadline_ns: u64) -> Option<(u64, u64)> {
    loop {
        match rx.recv_timeout(Duration::from_nanos(deadline_ns.saturating_sub(monotonic_ns()))) {
            Ok((s, called)) if s == sent => return Some((called, monotonic_ns())),
            Ok(_) => continue,
            Err(_) => return None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_late_answer_is_not_taken_for_the_next_pings() {
        let (tx, rx) = mpsc::sync_channel(8);
        // Ping 1's answer came late, after ping 2 went; ping 2's follows.
        tx.send((1, 10)).unwrap();
        tx.send((2, 20)).unwrap();
        let before = monotonic_ns();
        let (called, taken) = own_answer(&rx, 2, before + 60_000_000_000).unwrap();
        assert_eq!(called, 20);
        assert!(taken >= before);
        // Only a stale answer waiting, and the period over: ping 3 is unanswered.
        tx.send((2, 30)).unwrap();
        assert_eq!(own_answer(&rx, 3, monotonic_ns()), None);
        assert!(rx.try_recv().is_err(), "the stale answer was consumed");
    }
}
