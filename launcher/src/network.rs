//! The loop split across a network: which roles run behind zenoh (`--remote`), the two
//! network namespaces a run can put the sides in (joined by a veth pair, as two hosts on
//! one cable), and the network faults injected on that cable — a partition (the link
//! down, then up) and random packet loss (an nftables `numgen random` drop rule on both
//! directions).
//!
//! The fault schedule is plain data a test drives with time; the namespaces and rules are
//! made with `ip` and `nft` (root), each only on names this run made, and removed when the
//! [`NetnsPair`] is dropped.
//!
//! ```
//! use omnifuzz_launcher::network::{LinkAction, LinkSchedule, parse_losses, parse_partitions};
//! let mut s = LinkSchedule::new(&parse_partitions("3:2")?, &parse_losses("8:4:5")?);
//! assert!(s.due(2.9).is_empty());
//! assert_eq!(s.due(5.0), vec![(3.0, LinkAction::Down), (5.0, LinkAction::Up)]);
//! assert_eq!(s.due(20.0), vec![(8.0, LinkAction::Loss(5)), (12.0, LinkAction::Clean)]);
//! assert!(parse_losses("1:2:150").is_err() && parse_partitions("1").is_err());
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::process::Command;

use anyhow::{Context, bail};
use omnifuzz_common::mode::Role;

/// Where the remote roles run.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Remote {
    /// The roles behind zenoh (the controller, the estimator, or both).
    pub roles: Vec<Role>,
    /// Put each side in a network namespace of its own, joined by a veth pair (root);
    /// otherwise the bridges meet over loopback.
    pub netns: bool,
    /// The zenoh port the plant's side listens on.
    pub port: u16,
    /// Our controller on zenoh itself (`bridge --as-controller`) instead of a far bridge
    /// and an iceoryx2 controller, and the plant on zenoh itself instead of its bridge.
    pub direct: bool,
    /// Plain TCP instead of mutual TLS with the run's own certificates ([`LinkCerts`]).
    pub insecure_tcp: bool,
}

impl Remote {
    /// The endpoint scheme of the link.
    pub fn scheme(&self) -> &'static str {
        if self.insecure_tcp { "tcp" } else { "quic" }
    }
}

/// Who contested a split run's link, from its `network` summary: over `--insecure-tcp`,
/// each end that counted samples from another bridge than its peer names them. Over
/// mutual TLS nobody can: every sample that reaches an end came on a transport
/// authenticated as its peer, so a second sender is one of the run's own ends — a
/// restarted one, heard while the lock still held the old (`foreign_link` counts it all
/// the same). Over plain TCP the two cannot be told apart, so a restart there contests
/// the run too: the link cannot vouch for it.
pub fn link_contesters(network: &serde_json::Value) -> Vec<String> {
    if network.get("security").and_then(|s| s.as_str()) != Some("insecure-tcp") {
        return Vec::new();
    }
    ["bridge_near", "bridge_far"]
        .into_iter()
        .filter_map(|end| {
            let n = network.get(end)?.get("foreign_link")?.as_u64().filter(|&n| n > 0)?;
            Some(format!(
                "a second peer on the link ({n} samples from another bridge than the peer, seen by {})",
                end.replace('_', "-")
            ))
        })
        .collect()
}

/// Who contested the link among the run's own intruders (`--intruder`): one that got a
/// transport or heard a sample got onto the link, whatever the link's security; one that
/// wrote no report cannot show it was kept out. Either way the run is no evidence.
pub fn intruders_in(network: &serde_json::Value) -> Vec<String> {
    let Some(intruders) = network.get("intruders").and_then(|v| v.as_array()) else { return Vec::new() };
    intruders
        .iter()
        .filter_map(|i| {
            if i.is_null() {
                return Some("an intruder that wrote no report (it cannot show it was kept out)".to_string());
            }
            let (peers, heard) = (i["connected_peers"].as_u64().unwrap_or(0), i["heard"].as_u64().unwrap_or(0));
            (peers > 0 || heard > 0).then(|| {
                format!(
                    "a third peer on the link ({} credentials: connected to {peers} peers, heard {heard} samples)",
                    i["credentials"].as_str().unwrap_or("?")
                )
            })
        })
        .collect()
}

/// The certificates of one split run's link: an authority made for the run, whose key is
/// never written (nothing outside the run can be signed by it), and a certificate and key
/// for each end (`near`, the plant's host's, and `far`), in `<out>/link-certs`, readable
/// by their owner only. Removed when dropped, after every process of the run has stopped.
#[derive(Debug)]
pub struct LinkCerts {
    dir: std::path::PathBuf,
}

impl LinkCerts {
    /// Makes them in `out` (a set a killed run left there is replaced: its authority died
    /// with that run).
    #[cfg(feature = "zenoh")]
    pub fn make(out: &std::path::Path) -> anyhow::Result<LinkCerts> {
        use omnifuzz_common::link_security::{FAR, NEAR};
        let dir = out.join("link-certs");
        if dir.exists() {
            std::fs::remove_dir_all(&dir).with_context(|| format!("cannot remove {}", dir.display()))?;
        }
        // Valid for a month: a soak outlasts a day, and a restarted end must still pass its
        // own check; the authority's key dies with the run, so the length gives nobody more.
        omnifuzz_bridge::certs::write_set(&dir, &[NEAR.into(), FAR.into()], 30, false)
            .context("cannot make the link's certificates")?;
        Ok(LinkCerts { dir })
    }

    /// Without zenoh there is no link to secure.
    #[cfg(not(feature = "zenoh"))]
    pub fn make(_: &std::path::Path) -> anyhow::Result<LinkCerts> {
        bail!("a link needs omnifuzz built with zenoh")
    }

    /// Where they are.
    pub fn dir(&self) -> &std::path::Path {
        &self.dir
    }
}

/// How the end `me` of a link is told, on its command line, to authenticate `peer`: with
/// the run's `certs`, or (none: `--insecure-tcp`) not at all.
pub fn end_args(certs: Option<&LinkCerts>, me: &str, peer: &str) -> Vec<String> {
    match certs {
        Some(c) => ["--tls", &c.dir.display().to_string(), "--tls-name", me, "--tls-peer", peer]
            .map(String::from)
            .into(),
        None => vec!["--insecure-tcp".to_string()],
    }
}

/// The same for an end given its options in-process (the plant on zenoh).
pub fn end_security(
    certs: Option<&LinkCerts>,
    me: &str,
    peer: &str,
) -> omnifuzz_common::link_security::LinkSecurity {
    use omnifuzz_common::link_security::{LinkSecurity, TlsIdentity};
    match certs {
        Some(c) => {
            LinkSecurity::Tls(TlsIdentity::in_dir(&c.dir, me, peer).expect("the launcher's own names"))
        }
        None => LinkSecurity::InsecureTcp,
    }
}

impl Drop for LinkCerts {
    fn drop(&mut self) {
        if let Err(e) = std::fs::remove_dir_all(&self.dir) {
            tracing::warn!("cannot remove the link's certificates {}: {e}", self.dir.display());
        }
    }
}

/// A partition: the link down at `at_s`, up `for_s` later.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Partition {
    /// When, s after the processes start.
    pub at_s: f64,
    /// How long, s.
    pub for_s: f64,
}

/// Packet loss: `percent` of the packets each way dropped from `at_s` for `for_s`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Loss {
    /// When, s.
    pub at_s: f64,
    /// How long, s.
    pub for_s: f64,
    /// Share of packets dropped, %.
    pub percent: u8,
}

fn number(flag: &str, item: &str, text: &str) -> anyhow::Result<f64> {
    let v: f64 =
        text.trim().parse().map_err(|_| anyhow::anyhow!("{flag} '{item}': '{text}' is not a number"))?;
    if !(v >= 0.0 && v.is_finite()) {
        bail!("{flag} '{item}': '{text}' must be a non-negative number");
    }
    Ok(v)
}

/// Parses `--partition 3:2,20:1` (START:DURATION, s).
pub fn parse_partitions(spec: &str) -> anyhow::Result<Vec<Partition>> {
    spec.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let parts: Vec<&str> = p.split(':').collect();
            let [at, dur] = parts[..] else { bail!("--partition '{p}': expected START:DURATION, e.g. 3:2") };
            let for_s = number("--partition", p, dur)?;
            if for_s <= 0.0 {
                bail!("--partition '{p}': the duration must be positive");
            }
            Ok(Partition { at_s: number("--partition", p, at)?, for_s })
        })
        .collect()
}

/// Parses `--loss 8:4:5` (START:DURATION:PERCENT).
pub fn parse_losses(spec: &str) -> anyhow::Result<Vec<Loss>> {
    spec.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let parts: Vec<&str> = p.split(':').collect();
            let [at, dur, pct] = parts[..] else {
                bail!("--loss '{p}': expected START:DURATION:PERCENT, e.g. 8:4:5")
            };
            let for_s = number("--loss", p, dur)?;
            let percent = number("--loss", p, pct)?;
            if for_s <= 0.0 || !(1.0..=100.0).contains(&percent) || percent.fract() != 0.0 {
                bail!("--loss '{p}': the duration must be positive and the percentage a whole number from 1 to 100");
            }
            Ok(Loss { at_s: number("--loss", p, at)?, for_s, percent: percent as u8 })
        })
        .collect()
}

/// One change to the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkAction {
    /// Take the link down (a partition starts).
    Down,
    /// Bring it back up.
    Up,
    /// Start dropping this percentage of the packets each way.
    Loss(u8),
    /// Stop dropping.
    Clean,
}

/// The link changes still to come, in time order.
#[derive(Debug, Clone, Default)]
pub struct LinkSchedule {
    pending: Vec<(f64, LinkAction)>,
}

impl LinkSchedule {
    /// The changes of `partitions` and `losses`.
    pub fn new(partitions: &[Partition], losses: &[Loss]) -> LinkSchedule {
        let mut pending: Vec<(f64, LinkAction)> =
            partitions
                .iter()
                .flat_map(|p| [(p.at_s, LinkAction::Down), (p.at_s + p.for_s, LinkAction::Up)])
                .chain(losses.iter().flat_map(|l| {
                    [(l.at_s, LinkAction::Loss(l.percent)), (l.at_s + l.for_s, LinkAction::Clean)]
                }))
                .collect();
        pending.sort_by(|a, b| a.0.total_cmp(&b.0));
        LinkSchedule { pending }
    }

    /// Whether there is anything to do at all.
    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }

    /// The changes due by `t_s`, with when each was due.
    pub fn due(&mut self, t_s: f64) -> Vec<(f64, LinkAction)> {
        let n = self.pending.iter().take_while(|(at, _)| *at <= t_s).count();
        self.pending.drain(..n).collect()
    }
}

/// Two network namespaces joined by a veth pair: the plant's side ("near") and the remote
/// roles' side ("far"), each with its own address on a /30 of 10.231.0.0/16 picked from the
/// launcher's pid, so concurrent runs do not collide. Removed on drop.
#[derive(Debug)]
pub struct NetnsPair {
    /// The plant's side's namespace.
    pub near: String,
    /// The remote side's namespace.
    pub far: String,
    veth_near: String,
    /// The near side's address.
    pub near_addr: String,
    /// The far side's address.
    pub far_addr: String,
    /// The namespaces this launcher made, on disk for a later one if it dies.
    record: NetnsRecord,
}

fn sh(args: &[&str]) -> anyhow::Result<()> {
    let out = Command::new(args[0])
        .args(&args[1..])
        .output()
        .with_context(|| format!("cannot run {} (is it installed?)", args[0]))?;
    if !out.status.success() {
        bail!("`{}` failed: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim());
    }
    Ok(())
}

fn sh_input(args: &[&str], input: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut child = Command::new(args[0])
        .args(&args[1..])
        .stdin(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot run {} (is it installed?)", args[0]))?;
    child.stdin.take().expect("piped").write_all(input.as_bytes())?;
    let out = child.wait_with_output()?;
    if !out.status.success() {
        bail!("`{}` failed: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim());
    }
    Ok(())
}

/// Whether `nft` can be run, which a loss phase needs; an error saying what to install if
/// not.
pub fn check_nft() -> anyhow::Result<()> {
    match Command::new("nft").arg("--version").stdout(std::process::Stdio::null()).status() {
        Ok(s) if s.success() => Ok(()),
        Ok(s) => bail!("--loss injects packet loss with nftables, but `nft --version` failed ({s})"),
        Err(e) => bail!(
            "--loss injects packet loss with nftables, but `nft` cannot be run ({e}): install the nftables package"
        ),
    }
}

/// The nftables table a loss phase adds (and deletes) in the near namespace.
const LOSS_TABLE: &str = "omnifuzz_loss";

impl NetnsPair {
    /// Makes the pair for the launcher with this pid (root only). Debris of launchers that
    /// died without removing theirs (SIGKILLed) is removed first, by their records; a
    /// namespace of the same name that this launcher did not make is refused, never reused
    /// nor deleted.
    pub fn create(pid: u32) -> anyhow::Result<NetnsPair> {
        if !rustix::process::geteuid().is_root() {
            bail!(
                "--netns makes network namespaces and needs root (run without --netns to bridge over loopback)"
            );
        }
        // One launcher at a time cleans and makes: another's fresh pair (of a pid a dead
        // launcher had) is never taken for the dead one's.
        let dir = NetnsRecord::dir();
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let turn =
            std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(dir.join(".lock"))?;
        rustix::fs::flock(&turn, rustix::fs::FlockOperation::LockExclusive)
            .context("cannot lock the netns records")?;
        for (record, names) in NetnsRecord::stale(&dir) {
            for name in &names {
                if netns_exists(name) {
                    crate::note!("  removing network namespace {name}, left by a launcher that died");
                    let _ = sh(&["ip", "netns", "del", name]);
                }
            }
            let _ = std::fs::remove_file(record);
        }
        let n = pid % 16_384;
        let (hi, lo) = (n / 64, (n % 64) * 4);
        let mut pair = NetnsPair {
            near: format!("omnifuzz-{pid}-near"),
            far: format!("omnifuzz-{pid}-far"),
            veth_near: format!("ofz{pid}n"),
            near_addr: format!("10.231.{hi}.{}", lo + 1),
            far_addr: format!("10.231.{hi}.{}", lo + 2),
            record: NetnsRecord::new(&NetnsRecord::dir())?,
        };
        let veth_far = format!("ofz{pid}f");
        // Each namespace is recorded before it is made (a SIGKILL in between leaves a
        // record a later launcher cleans up by), and dropped from the record if making it
        // failed: from here on, drop removes what was made, and only that.
        for ns in [pair.near.clone(), pair.far.clone()] {
            if netns_exists(&ns) {
                bail!(
                    "a network namespace named {ns} exists and this launcher did not make it: remove it (`ip netns del {ns}`) if nothing uses it"
                );
            }
            pair.record.add(&ns)?;
            if let Err(e) = sh(&["ip", "netns", "add", &ns]) {
                pair.record.remove(&ns);
                return Err(e);
            }
        }
        sh(&[
            "ip",
            "link",
            "add",
            &pair.veth_near,
            "netns",
            &pair.near,
            "type",
            "veth",
            "peer",
            "name",
            &veth_far,
            "netns",
            &pair.far,
        ])?;
        for (ns, dev, addr) in
            [(&pair.near, &pair.veth_near, &pair.near_addr), (&pair.far, &veth_far, &pair.far_addr)]
        {
            sh(&["ip", "-n", ns, "addr", "add", &format!("{addr}/30"), "dev", dev])?;
            sh(&["ip", "-n", ns, "link", "set", dev, "up"])?;
            sh(&["ip", "-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(pair)
    }

    /// The command prefix that runs a program in `ns`.
    pub fn exec_prefix(ns: &str) -> Vec<String> {
        ["ip", "netns", "exec", ns].iter().map(|s| s.to_string()).collect()
    }

    /// Applies one change to the link.
    pub fn apply(&self, a: LinkAction) -> anyhow::Result<()> {
        let dev = self.veth_near.as_str();
        match a {
            LinkAction::Down => sh(&["ip", "-n", &self.near, "link", "set", dev, "down"]),
            LinkAction::Up => sh(&["ip", "-n", &self.near, "link", "set", dev, "up"]),
            LinkAction::Loss(p) => sh_input(
                &["ip", "netns", "exec", &self.near, "nft", "-f", "-"],
                &format!(
                    "table inet {LOSS_TABLE} {{\n\
                     chain input {{ type filter hook input priority 0; iifname \"{dev}\" numgen random mod 100 < {p} drop; }}\n\
                     chain output {{ type filter hook output priority 0; oifname \"{dev}\" numgen random mod 100 < {p} drop; }}\n\
                     }}\n"
                ),
            ),
            LinkAction::Clean => {
                sh(&["ip", "netns", "exec", &self.near, "nft", "delete", "table", "inet", LOSS_TABLE])
            }
        }
    }
}

impl Drop for NetnsPair {
    fn drop(&mut self) {
        // The veth pair goes with its namespaces; only those this launcher made.
        for ns in self.record.names.clone() {
            let _ = sh(&["ip", "netns", "del", &ns]);
            self.record.remove(&ns);
        }
        let _ = std::fs::remove_file(&self.record.path);
    }
}

/// Whether network namespace `name` exists (`ip netns` keeps one as a file of that name).
fn netns_exists(name: &str) -> bool {
    std::path::Path::new("/run/netns").join(name).exists()
}

/// Which network namespaces a launcher made: a file per launcher, named by its pid and
/// start time (so a later process with the same pid is not taken for it), listing them.
/// A record whose launcher is gone is debris: its namespaces are removed by the next
/// launcher that makes a pair.
#[derive(Debug)]
pub struct NetnsRecord {
    path: std::path::PathBuf,
    names: Vec<String>,
}

impl NetnsRecord {
    /// Where the records are: beside the namespaces' own files, root's.
    pub fn dir() -> std::path::PathBuf {
        std::path::PathBuf::from("/run/omnifuzz/netns")
    }

    /// This process's record, in `dir`.
    fn new(dir: &std::path::Path) -> anyhow::Result<NetnsRecord> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let me = std::process::id();
        let start = crate::contain::start_time(me).context("cannot read this process's start time")?;
        Ok(NetnsRecord { path: dir.join(format!("{me}-{start}")), names: Vec::new() })
    }

    fn add(&mut self, name: &str) -> anyhow::Result<()> {
        self.names.push(name.to_string());
        self.write()
            .with_context(|| format!("cannot record network namespace {name} in {}", self.path.display()))
    }

    fn remove(&mut self, name: &str) {
        self.names.retain(|n| n != name);
        let _ = self.write();
    }

    fn write(&self) -> std::io::Result<()> {
        let tmp = self.path.with_extension("tmp");
        std::fs::write(&tmp, self.names.join("\n") + "\n")?;
        std::fs::rename(&tmp, &self.path)
    }

    /// The records in `dir` whose launcher is gone, with the namespaces each lists.
    pub fn stale(dir: &std::path::Path) -> Vec<(std::path::PathBuf, Vec<String>)> {
        let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
        entries
            .filter_map(|e| {
                let path = e.ok()?.path();
                // A record being written when its launcher was killed is one too.
                let name = path.file_name()?.to_str()?;
                let (pid, start) = name.strip_suffix(".tmp").unwrap_or(name).split_once('-')?;
                let (pid, start): (u32, u64) = (pid.parse().ok()?, start.parse().ok()?);
                if crate::contain::start_time(pid) == Some(start) {
                    return None;
                }
                let text = std::fs::read_to_string(&path).ok()?;
                let names = text.lines().filter(|l| is_ours(l)).map(str::to_string).collect();
                Some((path, names))
            })
            .collect()
    }
}

/// Whether `name` is a namespace name a launcher makes (`omnifuzz-<pid>-near|far`): a
/// record is never taken to name anything else.
fn is_ours(name: &str) -> bool {
    name.strip_prefix("omnifuzz-")
        .and_then(|r| r.strip_suffix("-near").or_else(|| r.strip_suffix("-far")))
        .is_some_and(|pid| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_is_stale_only_when_its_launcher_is_gone_and_names_only_launchers_namespaces() {
        let dir = std::env::temp_dir().join(format!("omnifuzz-netns-records-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut mine = NetnsRecord::new(&dir).unwrap();
        mine.add("omnifuzz-7-near").unwrap();
        let me = std::process::id();
        let start = crate::contain::start_time(me).unwrap();
        // The same pid with another start time: a launcher that died, its pid reused.
        std::fs::write(
            dir.join(format!("{me}-{}", start + 1)),
            "omnifuzz-9-near\nomnifuzz-9-far\nprod\nomnifuzz--far\n",
        )
        .unwrap();
        // A pid no process has.
        std::fs::write(dir.join(format!("{}-5", u32::MAX - 1)), "omnifuzz-11-far\n").unwrap();
        std::fs::write(dir.join("not-a-record"), "omnifuzz-12-far\n").unwrap();
        let mut names: Vec<Vec<String>> = NetnsRecord::stale(&dir).into_iter().map(|(_, n)| n).collect();
        names.sort();
        assert_eq!(
            names,
            vec![
                vec!["omnifuzz-11-far".to_string()],
                vec!["omnifuzz-9-near".into(), "omnifuzz-9-far".into()]
            ]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_plain_tcp_link_is_contested_by_what_either_end_counted_as_foreign() {
        let link = |security: &str, near: u64, far: u64| {
            serde_json::json!({
                "security": security,
                "bridge_near": {"foreign_link": near},
                "bridge_far": {"foreign_link": far},
            })
        };
        assert!(link_contesters(&link("insecure-tcp", 0, 0)).is_empty());
        assert_eq!(
            link_contesters(&link("insecure-tcp", 0, 7)),
            ["a second peer on the link (7 samples from another bridge than the peer, seen by bridge-far)"]
        );
        // Over mutual TLS a second sender is a restarted end of the run's own.
        assert!(link_contesters(&link("mutual-tls", 5, 7)).is_empty());
        // An intruder that got in, or left no report, contests the run over any security.
        let net = serde_json::json!({"intruders": [
            {"credentials": "no-certificate", "connected_peers": 0, "heard": 0},
            {"credentials": "insecure-tcp", "connected_peers": 1, "heard": 0},
            null,
        ]});
        let found = intruders_in(&net);
        assert_eq!(found.len(), 2, "{found:?}");
        assert!(found[0].contains("insecure-tcp credentials") && found[1].contains("no report"), "{found:?}");
        // An end whose report is missing contests nothing (its absence fails the run elsewhere).
        assert!(
            link_contesters(&serde_json::json!({"security": "insecure-tcp", "bridge_near": null})).is_empty()
        );
    }

    #[test]
    fn overlapping_faults_come_due_in_time_order() {
        let mut s =
            LinkSchedule::new(&parse_partitions("5:1,1:2").unwrap(), &parse_losses("2:10:5").unwrap());
        let all = s.due(100.0);
        let times: Vec<f64> = all.iter().map(|a| a.0).collect();
        assert_eq!(times, [1.0, 2.0, 3.0, 5.0, 6.0, 12.0]);
        assert_eq!(all[1].1, LinkAction::Loss(5));
        assert!(s.is_empty() && s.due(200.0).is_empty());
    }

    #[test]
    fn bad_specs_say_what_was_expected() {
        for (spec, want) in
            [("3", "START:DURATION"), ("a:2", "not a number"), ("3:0", "positive"), ("-1:2", "non-negative")]
        {
            let e = parse_partitions(spec).unwrap_err().to_string();
            assert!(e.contains(want), "{spec}: {e}");
        }
        for (spec, want) in
            [("1:2", "PERCENT"), ("1:2:0", "1 to 100"), ("1:2:2.5", "whole"), ("1:2:x", "not a number")]
        {
            let e = parse_losses(spec).unwrap_err().to_string();
            assert!(e.contains(want), "{spec}: {e}");
        }
    }
}
