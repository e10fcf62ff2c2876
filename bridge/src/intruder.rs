//! A third peer on a split run's link, as a hostile host on the same network would be one:
//! it connects to the plant's end with the credentials it has ([`Credentials`]), listens
//! for the link's samples to learn both ends' session ids and the run's epoch and cycle,
//! and then, every [`EVERY`], forges in every form that would do harm if believed: a hello
//! from each learned id and from one of its own (to take the peer lock), a full-torque
//! command answering the current cycle from each id, and an end of run of the current
//! epoch. `omnifuzz run --intruder` starts it on the controller's side of the link; what
//! it managed is its [`IntruderReport`].
//!
//! Over mutual TLS it has no certificate the plant's end accepts, so it never connects and
//! hears nothing; over `--insecure-tcp` it connects, hears the hellos, and is believed.

use std::time::Duration;

use omnifuzz_common::clock::monotonic_ns;
use omnifuzz_common::link_security::{FAR, LinkSecurity, NEAR, TlsIdentity};
use omnifuzz_common::messages::{FrameFlags, SensorFrame, WheelCommand};
use omnifuzz_common::signals::Termination;
use omnifuzz_common::wire::Wire;
use serde::{Deserialize, Serialize};
use zenoh::Wait;

use crate::link::{BridgeId, Envelope, Hello, Kind};
use crate::plan::{RoleSet, TopicKind};
use crate::process::{BridgeOptions, key, zenoh_config, zenoh_error};

/// How often a round of forgeries goes out.
pub const EVERY: Duration = Duration::from_millis(10);

/// What the intruder has to get in with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Credentials {
    /// TLS with the link's authority certificate (public: it is on every host) but no
    /// certificate of its own.
    NoCertificate,
    /// A certificate with the far end's very name, from an authority of its own.
    OtherAuthority,
    /// Plain TCP, as an `--insecure-tcp` link speaks.
    InsecureTcp,
}

impl std::str::FromStr for Credentials {
    type Err = String;

    fn from_str(s: &str) -> Result<Credentials, String> {
        Credentials::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| format!("'{s}': use {}", Credentials::ALL.map(Credentials::name).join(", ")))
    }
}

impl Credentials {
    /// Every kind, in order.
    pub const ALL: [Credentials; 3] =
        [Credentials::NoCertificate, Credentials::OtherAuthority, Credentials::InsecureTcp];

    /// Its name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Credentials::NoCertificate => "no-certificate",
            Credentials::OtherAuthority => "other-authority",
            Credentials::InsecureTcp => "insecure-tcp",
        }
    }
}

/// What the intruder managed, written as JSON when it stops.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct IntruderReport {
    /// What it tried with.
    pub credentials: String,
    /// The most peers its session was connected to at once.
    pub connected_peers: u64,
    /// The link's samples it heard.
    pub heard: u64,
    /// Distinct session ids it learned from them.
    pub learned_ids: u64,
    /// Whether it learned the run's epoch and cycle (heard a frame).
    pub learned_cycle: bool,
    /// Forged samples put (put is fire-and-forget: whether any arrived is the run's to say).
    pub forged: u64,
}

/// What the subscriber learned.
#[derive(Default)]
struct Learned {
    heard: u64,
    ids: Vec<BridgeId>,
    frame: Option<SensorFrame>,
}

/// Intrudes on `link` at `target` (`host:port`) with `credentials` until `stop`, or for
/// `duration_s`; `ca` is the link's authority certificate (for [`Credentials::NoCertificate`]),
/// `work` a directory for an authority of its own.
pub fn run(
    link: &str,
    target: &str,
    credentials: Credentials,
    ca: Option<&std::path::Path>,
    work: &std::path::Path,
    duration_s: f64,
    stop: &Termination,
) -> anyhow::Result<IntruderReport> {
    let scheme = if credentials == Credentials::InsecureTcp { "tcp" } else { "quic" };
    let mut o = BridgeOptions {
        namespace: String::new(),
        link: link.to_string(),
        remote: Vec::new(),
        listen: Vec::new(),
        connect: vec![format!("{scheme}/{target}")],
        pin: None,
        lockstep: false,
        security: LinkSecurity::InsecureTcp,
        trust: omnifuzz_common::roster::Trust::FirstClaim,
    };
    // Its own authority's files, removed when it stops (zenoh reads them at every attempt).
    let mut cert_dir = None;
    let config = match credentials {
        Credentials::InsecureTcp => zenoh_config(&o)?,
        Credentials::OtherAuthority => {
            let dir = work.join(format!("intruder-certs-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            crate::certs::write_set(&dir, &[FAR.into()], 1, false)?;
            o.security = LinkSecurity::Tls(TlsIdentity::in_dir(&dir, FAR, NEAR)?);
            cert_dir = Some(dir);
            zenoh_config(&o)?
        }
        Credentials::NoCertificate => {
            let ca =
                ca.ok_or_else(|| anyhow::anyhow!("no-certificate needs the link's authority certificate"))?;
            // The plain TCP configuration, then TLS with the authority alone: a client that
            // can check the server but has nothing to show it.
            let mut c = zenoh_config(&o)?;
            for (k, v) in [
                ("transport/link/tls/root_ca_certificate", format!("{:?}", ca.display().to_string())),
                ("transport/link/tls/verify_name_on_connect", "false".to_string()),
            ] {
                c.insert_json5(k, &v).map_err(|e| anyhow::anyhow!("zenoh configuration {k}: {e}"))?;
            }
            c
        }
    };
    // Closed within a bound: a refused intruder is reconnecting when it is stopped, and an
    // unbounded close would outlast the launcher's patience before the report is written.
    let session = crate::process::LinkSession::from_config(config)?;
    let learned = std::sync::Arc::new(std::sync::Mutex::new(Learned::default()));
    let l = learned.clone();
    let _sub = session
        .declare_subscriber(key(link, "**"))
        // What the link carries, not its own forgeries.
        .allowed_origin(zenoh::sample::Locality::Remote)
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let mut l = l.lock().unwrap_or_else(|p| p.into_inner());
            l.heard += 1;
            let Ok((env, body)) = Envelope::read(&bytes) else { return };
            if !l.ids.contains(&env.sender) {
                l.ids.push(env.sender);
            }
            if env.kind == Kind::Message(TopicKind::Sensor)
                && let Ok(f) = SensorFrame::decode(body)
                && !f.flags.contains(FrameFlags::END_OF_RUN)
            {
                l.frame = Some(f);
            }
        })
        .wait()
        .map_err(zenoh_error("declare the subscriber"))?;
    let put = |what: &str| {
        session.declare_publisher(key(link, what)).wait().map_err(zenoh_error("declare a publisher"))
    };
    let (hello, command, sensor) =
        (put("hello")?, put(TopicKind::Command.name())?, put(TopicKind::Sensor.name())?);
    let own: BridgeId = *b"intruder\0\0\0\0\0\0\0\0";
    let mut report = IntruderReport { credentials: credentials.name().into(), ..Default::default() };
    let mut buf = Vec::new();
    let end = monotonic_ns().saturating_add((duration_s * 1e9) as u64);
    while !stop.requested() && monotonic_ns() < end {
        std::thread::sleep(EVERY); // the forgeries' pace, not a synchronization
        let peers = session.info().peers_zid().wait().count() as u64;
        report.connected_peers = report.connected_peers.max(peers);
        let (ids, frame) = {
            let l = learned.lock().unwrap_or_else(|p| p.into_inner());
            (l.ids.clone(), l.frame)
        };
        let now = monotonic_ns();
        let forged_hello = Hello { present: RoleSet(7), ready: true, echo_t_ns: 0, held_ns: 0 };
        for id in ids.iter().chain([&own]) {
            Envelope { kind: Kind::Hello, sender: *id, t_send_ns: now }.write(&mut buf, &forged_hello.body());
            report.forged += hello.put(buf.clone()).wait().is_ok() as u64;
            let Some(f) = frame else { continue };
            let c = WheelCommand {
                epoch: f.epoch,
                cycle: f.cycle,
                torques: [1.0, -1.0, 1.0],
                ..Default::default()
            };
            let mut body = vec![0u8; WheelCommand::WIRE_SIZE];
            c.encode(&mut body);
            Envelope { kind: Kind::Message(TopicKind::Command), sender: *id, t_send_ns: now }
                .write(&mut buf, &body);
            report.forged += command.put(buf.clone()).wait().is_ok() as u64;
            let end_of_run = SensorFrame { flags: FrameFlags::END_OF_RUN, cycle: f.cycle + 1, ..f };
            let mut body = vec![0u8; SensorFrame::WIRE_SIZE];
            end_of_run.encode(&mut body);
            Envelope { kind: Kind::Message(TopicKind::Sensor), sender: *id, t_send_ns: now }
                .write(&mut buf, &body);
            report.forged += sensor.put(buf.clone()).wait().is_ok() as u64;
        }
    }
    if let Some(dir) = cert_dir {
        let _ = std::fs::remove_dir_all(dir);
    }
    let l = learned.lock().unwrap_or_else(|p| p.into_inner());
    report.heard = l.heard;
    report.learned_ids = l.ids.len() as u64;
    report.learned_cycle = l.frame.is_some();
    Ok(report)
}
