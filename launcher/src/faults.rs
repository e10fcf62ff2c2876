//! Injected faults: the scripted kills (`--kill`) and stalls (`--stall`), the random ones of
//! `--chaos` and `--chaos-stall`, and the record of every kill, stall, death and restart the
//! launcher saw.
//!
//! A stall is SIGSTOP, then SIGCONT after its duration: the process is alive but silent,
//! which iceoryx2 cannot tell from slow — exactly what the loop's timing policies must
//! handle on their own.
//!
//! ```
//! use omnifuzz_launcher::{Kill, Stall, parse_kills, parse_stalls};
//! use omnifuzz_common::mode::Role;
//! assert_eq!(parse_kills("controller@2,plant@3.5")?, vec![Kill { role: Role::Controller, at_s: 2.0 }, Kill { role: Role::Plant, at_s: 3.5 }]);
//! assert_eq!(parse_stalls("estimator@1:0.5")?, vec![Stall { role: Role::Estimator, at_s: 1.0, for_s: 0.5 }]);
//! assert!(parse_kills("rover@1").is_err() && parse_kills("plant@-1").is_err() && parse_stalls("plant@1").is_err());
//! # Ok::<(), anyhow::Error>(())
//! ```

use anyhow::bail;
use omnifuzz_common::mode::Role;

/// A scripted fault: SIGKILL `role` this many seconds after the processes start.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Kill {
    /// The process.
    pub role: Role,
    /// When, s.
    pub at_s: f64,
}

/// A scripted stall: SIGSTOP `role` at `at_s`, SIGCONT `for_s` later.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Stall {
    /// The process.
    pub role: Role,
    /// When, s.
    pub at_s: f64,
    /// How long, s.
    pub for_s: f64,
}

fn seconds(flag: &str, item: &str, what: &str, text: &str) -> anyhow::Result<f64> {
    let v: f64 =
        text.parse().map_err(|_| anyhow::anyhow!("{flag} '{item}': '{text}' is not a number of seconds"))?;
    if !(v >= 0.0 && v.is_finite()) {
        bail!("{flag} '{item}': the {what} must be a non-negative number of seconds");
    }
    Ok(v)
}

fn role_at<'a>(flag: &str, item: &'a str, example: &str) -> anyhow::Result<(Role, &'a str)> {
    let (role, at) =
        item.trim().split_once('@').ok_or_else(|| anyhow::anyhow!("{flag} '{item}': expected {example}"))?;
    let role: Role = role.parse().map_err(|e| anyhow::anyhow!("{flag} '{item}': {e}"))?;
    Ok((role, at))
}

/// Parses `--kill controller@2.0,estimator@4.5`.
pub fn parse_kills(spec: &str) -> anyhow::Result<Vec<Kill>> {
    parse_signals("--kill", spec)
}

/// Parses `--term` (SIGTERMs), as `--kill`.
pub fn parse_terms(spec: &str) -> anyhow::Result<Vec<Kill>> {
    parse_signals("--term", spec)
}

fn parse_signals(flag: &str, spec: &str) -> anyhow::Result<Vec<Kill>> {
    spec.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let (role, at) = role_at(flag, p, "PROCESS@SECONDS, e.g. controller@2.0")?;
            Ok(Kill { role, at_s: seconds(flag, p, "time", at)? })
        })
        .collect()
}

/// Parses `--stall plant@2:1.5,controller@5:0.2` (PROCESS@START:DURATION).
pub fn parse_stalls(spec: &str) -> anyhow::Result<Vec<Stall>> {
    spec.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let example = "PROCESS@SECONDS:DURATION, e.g. plant@2:1.5";
            let (role, rest) = role_at("--stall", p, example)?;
            let (at, dur) =
                rest.split_once(':').ok_or_else(|| anyhow::anyhow!("--stall '{p}': expected {example}"))?;
            let for_s = seconds("--stall", p, "duration", dur)?;
            if for_s <= 0.0 {
                bail!("--stall '{p}': the duration must be positive");
            }
            Ok(Stall { role, at_s: seconds("--stall", p, "time", at)?, for_s })
        })
        .collect()
}

/// What happened to a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FaultKind {
    /// The launcher SIGKILLed it (`--kill`, `--chaos`).
    Killed,
    /// The launcher sent it SIGTERM (`--term`).
    Terminated,
    /// The launcher SIGSTOPped it (`--stall`, `--chaos-stall`).
    Stalled,
    /// The launcher SIGCONTed it after a stall.
    Resumed,
    /// It exited before the run was over.
    Died,
    /// The supervisor started it again.
    Restarted,
    /// The network link to it went down (`--partition`).
    #[serde(rename = "link-down")]
    LinkDown,
    /// The link came back up.
    #[serde(rename = "link-up")]
    LinkUp,
    /// The link began to drop packets (`--loss`).
    Loss,
    /// The link stopped dropping packets.
    #[serde(rename = "loss-end")]
    LossEnd,
    /// An outsider sent on its topic (a launched run: nobody the launcher started).
    Contested,
}

impl FaultKind {
    /// Its name in reports.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Killed => "killed",
            FaultKind::Terminated => "terminated",
            FaultKind::Stalled => "stalled",
            FaultKind::Resumed => "resumed",
            FaultKind::Died => "died",
            FaultKind::Restarted => "restarted",
            FaultKind::LinkDown => "link-down",
            FaultKind::LinkUp => "link-up",
            FaultKind::Loss => "loss",
            FaultKind::LossEnd => "loss-end",
            FaultKind::Contested => "contested",
        }
    }
}

/// A death, kill, stall or restart seen by the launcher.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FaultEvent {
    /// Seconds since the processes were started.
    pub t_s: f64,
    /// The process.
    pub role: Role,
    /// What happened.
    pub event: FaultKind,
    /// Signal or exit code, the stall's length, or the new pid.
    pub detail: String,
}

/// One fault to inject now.
#[derive(Debug, Clone, PartialEq)]
pub enum Injection {
    /// SIGKILL.
    Kill(Kill),
    /// SIGSTOP, SIGCONT later.
    Stall(Stall),
    /// SIGTERM: the polite stop a process must honour by exiting `128 + 15` promptly.
    Term(Kill),
}

/// A random fault stream: about every `mean_s` (uniform in [½, 1½]× it).
#[derive(Debug, Clone, Copy)]
struct Chaos {
    mean_s: f64,
    next_s: f64,
}

/// The faults still to come: the scripted ones, and with chaos random ones from a
/// generator seeded by the scenario seed, so a soak is repeatable.
#[derive(Debug, Clone)]
pub struct FaultSchedule {
    pending: Vec<Injection>,
    kills: Option<Chaos>,
    stalls: Option<Chaos>,
    state: u64,
}

/// The shortest and longest random stall, s: from a hiccup to well past every timeout the
/// loop's policies have (the hold, the coast, the stop).
const STALL_RANGE_S: (f64, f64) = (0.01, 2.0);

fn at(i: &Injection) -> f64 {
    match i {
        Injection::Kill(k) | Injection::Term(k) => k.at_s,
        Injection::Stall(s) => s.at_s,
    }
}

impl FaultSchedule {
    /// The schedule of `kills` and `stalls`, plus random kills about every `chaos_kill_s`
    /// and random stalls about every `chaos_stall_s`, seeded by `seed`.
    pub fn new(
        kills: Vec<Kill>,
        stalls: Vec<Stall>,
        chaos_kill_s: Option<f64>,
        chaos_stall_s: Option<f64>,
        seed: u64,
    ) -> FaultSchedule {
        let pending =
            kills.into_iter().map(Injection::Kill).chain(stalls.into_iter().map(Injection::Stall)).collect();
        let mut s = FaultSchedule { pending, kills: None, stalls: None, state: seed ^ 0x9e37_79b9_7f4a_7c15 };
        s.kills = chaos_kill_s.map(|mean_s| Chaos { mean_s, next_s: mean_s * (0.5 + s.uniform()) });
        s.stalls = chaos_stall_s.map(|mean_s| Chaos { mean_s, next_s: mean_s * (0.5 + s.uniform()) });
        s
    }

    /// The same schedule with SIGTERMs at `terms` too.
    pub fn with_terms(mut self, terms: Vec<Kill>) -> FaultSchedule {
        self.pending.extend(terms.into_iter().map(Injection::Term));
        self
    }

    /// splitmix64, as a uniform number in [0, 1).
    fn uniform(&mut self) -> f64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        (z ^ (z >> 31)) as f64 / (u64::MAX as f64 + 1.0)
    }

    fn any_role(&mut self) -> Role {
        Role::ALL[((self.uniform() * 3.0) as usize).min(2)]
    }

    /// The faults due by `t_s`, in order.
    pub fn due(&mut self, t_s: f64) -> Vec<Injection> {
        while let Some(c) = self.kills
            && c.next_s <= t_s
        {
            let role = self.any_role();
            self.pending.push(Injection::Kill(Kill { role, at_s: c.next_s }));
            self.kills = Some(Chaos { next_s: c.next_s + c.mean_s * (0.5 + self.uniform()), ..c });
        }
        while let Some(c) = self.stalls
            && c.next_s <= t_s
        {
            let role = self.any_role();
            // Log-uniform: as many hiccups of milliseconds as stalls of seconds.
            let (lo, hi) = STALL_RANGE_S;
            let for_s = lo * (hi / lo).powf(self.uniform());
            self.pending.push(Injection::Stall(Stall { role, at_s: c.next_s, for_s }));
            self.stalls = Some(Chaos { next_s: c.next_s + c.mean_s * (0.5 + self.uniform()), ..c });
        }
        self.pending.sort_by(|a, b| at(a).total_cmp(&at(b)));
        let n = self.pending.iter().take_while(|i| at(i) <= t_s).count();
        self.pending.drain(..n).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kills_of(v: Vec<Injection>) -> Vec<Kill> {
        v.into_iter()
            .filter_map(|i| match i {
                Injection::Kill(k) => Some(k),
                Injection::Stall(_) | Injection::Term(_) => None,
            })
            .collect()
    }

    #[test]
    fn scripted_faults_come_due_in_order_and_chaos_is_repeatable() {
        let stalls = parse_stalls("plant@1.2:0.3").unwrap();
        let mut s = FaultSchedule::new(parse_kills("plant@2,controller@1").unwrap(), stalls, None, None, 1);
        assert!(s.due(0.5).is_empty());
        let first = s.due(1.5);
        assert_eq!(first.len(), 2);
        assert_eq!(first[0], Injection::Kill(Kill { role: Role::Controller, at_s: 1.0 }));
        assert!(matches!(first[1], Injection::Stall(Stall { role: Role::Plant, .. })));
        assert_eq!(s.due(9.0), vec![Injection::Kill(Kill { role: Role::Plant, at_s: 2.0 })]);
        let chaos = |seed| {
            let mut s = FaultSchedule::new(Vec::new(), Vec::new(), Some(4.0), Some(3.0), seed);
            (1..=150).flat_map(|t| s.due(t as f64)).collect::<Vec<_>>()
        };
        let (a, b) = (chaos(7), chaos(7));
        assert_eq!(a, b);
        let kills = kills_of(a.clone());
        assert!((25..=50).contains(&kills.len()), "about one kill every 4 s: {}", kills.len());
        assert!(kills.windows(2).all(|w| w[1].at_s - w[0].at_s >= 2.0 && w[1].at_s - w[0].at_s <= 6.0));
        assert!(Role::ALL.iter().all(|r| kills.iter().any(|k| k.role == *r)));
        let stalls: Vec<_> = a
            .iter()
            .filter_map(|i| match i {
                Injection::Stall(s) => Some(s.for_s),
                Injection::Kill(_) | Injection::Term(_) => None,
            })
            .collect();
        assert!((35..=65).contains(&stalls.len()), "about one stall every 3 s: {}", stalls.len());
        assert!(stalls.iter().all(|d| (0.01..=2.0).contains(d)));
        assert!(stalls.iter().any(|d| *d < 0.1) && stalls.iter().any(|d| *d > 0.5));
        assert_ne!(kills_of(chaos(8)), kills);
    }
}
