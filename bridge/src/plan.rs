//! What a bridge carries, from which roles live on the other host: the one rule both ends
//! apply, so that a pair of bridges given complementary role sets moves every message the
//! loop needs across, and nothing else.
//!
//! A topic is *sent* (local iceoryx2 → zenoh) when its producer is here and one of its
//! consumers is remote; it is *proxied* (zenoh → local iceoryx2) when its producer is
//! remote. A proxied topic's producer role is claimed here by the bridge, so the local
//! receivers believe the bridge's publisher as they would the real process.
//!
//! ```
//! use omnifuzz_bridge::plan::{Plan, RoleSet, TopicKind};
//! use omnifuzz_common::mode::Role;
//! // The plant's host, the controller elsewhere:
//! let near = Plan::new(RoleSet::of(&[Role::Controller]))?;
//! assert_eq!(near.sent(), [TopicKind::Sensor, TopicKind::Estimate]);
//! assert_eq!(near.proxied(), [TopicKind::Command]);
//! // The controller's host:
//! let far = Plan::new(near.remote().complement())?;
//! assert_eq!(far.sent(), [TopicKind::Command]);
//! assert_eq!(far.proxied(), [TopicKind::Sensor, TopicKind::Estimate]);
//! # Ok::<(), omnifuzz_bridge::plan::PlanError>(())
//! ```

use omnifuzz_common::mode::Role;

/// A set of roles, a bit each (as a hello carries it on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct RoleSet(pub u8);

impl RoleSet {
    fn bit(r: Role) -> u8 {
        match r {
            Role::Plant => 1,
            Role::Estimator => 2,
            Role::Controller => 4,
        }
    }

    /// The set of `roles`.
    pub fn of(roles: &[Role]) -> RoleSet {
        RoleSet(roles.iter().fold(0, |b, &r| b | RoleSet::bit(r)))
    }

    /// Whether `r` is in it.
    pub fn contains(self, r: Role) -> bool {
        self.0 & RoleSet::bit(r) != 0
    }

    /// Whether every role of `other` is in it.
    pub fn includes(self, other: RoleSet) -> bool {
        self.0 & other.0 == other.0
    }

    /// The roles not in it.
    pub fn complement(self) -> RoleSet {
        RoleSet(!self.0 & 7)
    }

    /// Its roles, in loop order.
    pub fn roles(self) -> impl Iterator<Item = Role> {
        Role::ALL.into_iter().filter(move |&r| self.contains(r))
    }

    /// "controller", "plant+estimator", or "none".
    pub fn describe(self) -> String {
        let names: Vec<&str> = self.roles().map(Role::name).collect();
        if names.is_empty() { "none".into() } else { names.join("+") }
    }
}

/// One of the loop's three streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TopicKind {
    /// Frames: plant → estimator, controller.
    Sensor,
    /// Estimates: estimator → controller.
    Estimate,
    /// Commands: controller → plant.
    Command,
}

impl TopicKind {
    /// All three, in loop order.
    pub const ALL: [TopicKind; 3] = [TopicKind::Sensor, TopicKind::Estimate, TopicKind::Command];

    /// The role that publishes it.
    pub fn producer(self) -> Role {
        match self {
            TopicKind::Sensor => Role::Plant,
            TopicKind::Estimate => Role::Estimator,
            TopicKind::Command => Role::Controller,
        }
    }

    /// The roles that read it.
    pub fn consumers(self) -> RoleSet {
        match self {
            TopicKind::Sensor => RoleSet::of(&[Role::Estimator, Role::Controller]),
            TopicKind::Estimate => RoleSet::of(&[Role::Controller]),
            TopicKind::Command => RoleSet::of(&[Role::Plant]),
        }
    }

    /// Its service suffix (and zenoh key suffix): "sensor", "estimate", "command".
    pub fn name(self) -> &'static str {
        match self {
            TopicKind::Sensor => "sensor",
            TopicKind::Estimate => "estimate",
            TopicKind::Command => "command",
        }
    }
}

/// Why a set of remote roles makes no bridge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    /// Nothing is remote, or everything is: nothing would cross.
    #[error(
        "remote roles '{0}': name one or two of plant, estimator, controller (the rest run on this host)"
    )]
    NothingCrosses(&'static str),
}

/// What one bridge does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Plan {
    remote: RoleSet,
}

impl Plan {
    /// The bridge of a host where every role but `remote` runs.
    pub fn new(remote: RoleSet) -> Result<Plan, PlanError> {
        match remote.0 {
            0 => Err(PlanError::NothingCrosses("none")),
            7 => Err(PlanError::NothingCrosses("all")),
            _ => Ok(Plan { remote }),
        }
    }

    /// The roles on the other host.
    pub fn remote(&self) -> RoleSet {
        self.remote
    }

    /// The roles on this host.
    pub fn local(&self) -> RoleSet {
        self.remote.complement()
    }

    /// Topics read here from iceoryx2 and sent over zenoh.
    pub fn sent(&self) -> Vec<TopicKind> {
        TopicKind::ALL
            .into_iter()
            .filter(|t| !self.remote.contains(t.producer()) && t.consumers().0 & self.remote.0 != 0)
            .collect()
    }

    /// Topics received from zenoh and published here, under a claim of their producer.
    pub fn proxied(&self) -> Vec<TopicKind> {
        TopicKind::ALL
            .into_iter()
            .filter(|t| self.remote.contains(t.producer()) && t.consumers().0 & self.local().0 != 0)
            .collect()
    }

    /// The roles the bridge claims here: the producers of the proxied topics (a remote
    /// role nobody here listens to is not claimed).
    pub fn claimed(&self) -> RoleSet {
        RoleSet::of(&self.proxied().iter().map(|t| t.producer()).collect::<Vec<_>>())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn complementary_plans_carry_each_needed_stream_once() {
        for bits in 1..7u8 {
            let near = Plan::new(RoleSet(bits)).unwrap();
            let far = Plan::new(near.local()).unwrap();
            for t in TopicKind::ALL {
                let producer_here = near.local().contains(t.producer());
                let needed_there = t.consumers().0 & near.remote().0 != 0;
                let needed_here = t.consumers().0 & near.local().0 != 0;
                // Crossing from here to there, or from there to here, exactly when needed.
                assert_eq!(near.sent().contains(&t), producer_here && needed_there, "{bits} {t:?}");
                assert_eq!(far.proxied().contains(&t), producer_here && needed_there, "{bits} {t:?}");
                assert_eq!(near.proxied().contains(&t), !producer_here && needed_here, "{bits} {t:?}");
                assert_eq!(far.sent().contains(&t), near.proxied().contains(&t), "{bits} {t:?}");
            }
        }
    }

    #[test]
    fn the_estimator_elsewhere() {
        let near = Plan::new(RoleSet::of(&[Role::Estimator])).unwrap();
        assert_eq!(near.sent(), [TopicKind::Sensor]);
        assert_eq!(near.proxied(), [TopicKind::Estimate]);
        assert_eq!(near.claimed(), RoleSet::of(&[Role::Estimator]));
        let far = Plan::new(near.local()).unwrap();
        // The controller stays with the plant: commands never cross.
        assert_eq!(far.sent(), [TopicKind::Estimate]);
        assert_eq!(far.proxied(), [TopicKind::Sensor]);
        assert_eq!(far.claimed(), RoleSet::of(&[Role::Plant]));
    }

    #[test]
    fn nothing_or_everything_remote_is_refused() {
        assert!(Plan::new(RoleSet(0)).is_err());
        assert!(Plan::new(RoleSet(7)).is_err());
    }
}
