//! Injected faults: the scripted kills of `--kill`, the random ones of `--chaos`, and the
//! record of every kill, death and restart the launcher saw.
//!
//! ```
//! use omnifuzz::launcher::{Kill, parse_kills};
//! use omnifuzz_common::mode::Role;
//! assert_eq!(parse_kills("controller@2,plant@3.5")?, vec![Kill { role: Role::Controller, at_s: 2.0 }, Kill { role: Role::Plant, at_s: 3.5 }]);
//! assert!(parse_kills("rover@1").is_err() && parse_kills("plant@-1").is_err());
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

/// Parses `--kill controller@2.0,estimator@4.5`.
pub fn parse_kills(spec: &str) -> anyhow::Result<Vec<Kill>> {
    spec.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let (role, at) = p.trim().split_once('@').ok_or_else(|| {
                anyhow::anyhow!("--kill '{p}': expected PROCESS@SECONDS, e.g. controller@2.0")
            })?;
            let role: Role = role.parse().map_err(|e| anyhow::anyhow!("--kill '{p}': {e}"))?;
            let at_s: f64 =
                at.parse().map_err(|_| anyhow::anyhow!("--kill '{p}': '{at}' is not a number of seconds"))?;
            if !(at_s >= 0.0 && at_s.is_finite()) {
                bail!("--kill '{p}': the time must be a non-negative number of seconds");
            }
            Ok(Kill { role, at_s })
        })
        .collect()
}

/// What happened to a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FaultKind {
    /// The launcher SIGKILLed it (`--kill`, `--chaos`).
    Killed,
    /// It exited before the run was over.
    Died,
    /// The supervisor started it again.
    Restarted,
}

impl FaultKind {
    /// "killed", "died" or "restarted".
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Killed => "killed",
            FaultKind::Died => "died",
            FaultKind::Restarted => "restarted",
        }
    }
}

/// A death, kill or restart seen by the launcher.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FaultEvent {
    /// Seconds since the processes were started.
    pub t_s: f64,
    /// The process.
    pub role: Role,
    /// What happened.
    pub event: FaultKind,
    /// Signal or exit code, or the new pid.
    pub detail: String,
}

/// The kills still to come: the scripted ones, and with `--chaos` a random one about
/// every `mean_s` (uniform in [½, 1½]× it, from a generator seeded by the scenario seed,
/// so a soak is repeatable).
#[derive(Debug, Clone)]
pub struct KillSchedule {
    pending: Vec<Kill>,
    chaos: Option<(f64, f64)>,
    state: u64,
}

impl KillSchedule {
    /// The schedule of `kills` plus chaos every `chaos_s`, seeded by `seed`.
    pub fn new(mut kills: Vec<Kill>, chaos_s: Option<f64>, seed: u64) -> KillSchedule {
        kills.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        let mut s = KillSchedule { pending: kills, chaos: None, state: seed ^ 0x9e37_79b9_7f4a_7c15 };
        s.chaos = chaos_s.map(|mean| (mean, mean * (0.5 + s.uniform())));
        s
    }

    /// splitmix64, as a uniform number in [0, 1).
    fn uniform(&mut self) -> f64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        (z ^ (z >> 31)) as f64 / (u64::MAX as f64 + 1.0)
    }

    /// The kills due by `t_s`, in order.
    pub fn due(&mut self, t_s: f64) -> Vec<Kill> {
        while let Some((mean, at)) = self.chaos
            && at <= t_s
        {
            let role = Role::ALL[((self.uniform() * 3.0) as usize).min(2)];
            self.pending.push(Kill { role, at_s: at });
            self.chaos = Some((mean, at + mean * (0.5 + self.uniform())));
        }
        self.pending.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        let n = self.pending.iter().take_while(|k| k.at_s <= t_s).count();
        self.pending.drain(..n).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripted_kills_come_due_in_order_and_chaos_is_repeatable() {
        let mut s = KillSchedule::new(parse_kills("plant@2,controller@1").unwrap(), None, 1);
        assert!(s.due(0.5).is_empty());
        assert_eq!(s.due(1.5), vec![Kill { role: Role::Controller, at_s: 1.0 }]);
        assert_eq!(s.due(9.0), vec![Kill { role: Role::Plant, at_s: 2.0 }]);
        let chaos = |seed| {
            let mut s = KillSchedule::new(Vec::new(), Some(4.0), seed);
            (1..=150).flat_map(|t| s.due(t as f64)).collect::<Vec<_>>()
        };
        let (a, b) = (chaos(7), chaos(7));
        assert_eq!(a, b);
        assert!((25..=50).contains(&a.len()), "about one kill every 4 s: {}", a.len());
        assert!(a.windows(2).all(|w| w[1].at_s - w[0].at_s >= 2.0 && w[1].at_s - w[0].at_s <= 6.0));
        assert!(Role::ALL.iter().all(|r| a.iter().any(|k| k.role == *r)));
        assert_ne!(chaos(8), a);
    }
}
