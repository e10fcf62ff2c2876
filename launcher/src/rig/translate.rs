//! The one translation from a rig to what the launcher runs ([`RunOptions`]), checking the
//! fields that go together, and back ([`Rig::from`]), which loses nothing: a run's
//! effective `rig.toml` is written from the options it ran.
//!
//! ```
//! use omnifuzz_launcher::rig::Rig;
//! let rig = Rig { resume: true, ..Rig::default() };
//! let err = rig.options().unwrap_err().to_string();
//! assert!(err.contains("resume") && err.contains("supervise"), "{err}");
//! ```

use anyhow::bail;
use omnifuzz_common::mode::Role;

use super::{
    CpuPlacement, FaultSpec, NetworkSpec, OutputSpec, PlacementSpec, RemoteHost, RemoteSpec, Rig, RoleSpec,
    Roles,
};
use crate::network::Remote;
use crate::options::RunOptions;
use crate::placement::Placement;
use crate::placement::RealtimeOptions;
use crate::roles::PerRole;

/// The shortest mean time between random faults, s: a restart takes ~70 ms, and a
/// schedule denser than this would be faults piling on faults (and, near 0, a schedule
/// that never ends drawing them).
pub const CHAOS_MIN_S: f64 = 0.1;

/// Refuses a `chaos_s` or `chaos_stall_s` (`--chaos`, `--chaos-stall`) that is no number of
/// seconds, or under [`CHAOS_MIN_S`]: the one rule for `run`, `sim` and a rig.
pub fn check_chaos(chaos: Option<f64>, stall: Option<f64>) -> anyhow::Result<()> {
    for (flag, v) in [("--chaos", chaos), ("--chaos-stall", stall)] {
        if v.is_some_and(|c| !(c >= CHAOS_MIN_S && c.is_finite())) {
            bail!("{flag} must be a number of seconds, at least {CHAOS_MIN_S}");
        }
    }
    Ok(())
}

/// The roles run by someone else's program, from their command lines (`--estimator-cmd`,
/// `--controller-cmd`: `flags` names them), each split as a POSIX shell would.
pub fn external_commands(
    estimator: Option<&str>,
    controller: Option<&str>,
    flags: [&str; 2],
) -> anyhow::Result<PerRole<Option<Vec<String>>>> {
    Ok(PerRole {
        plant: None,
        estimator: estimator.map(|c| split_command(flags[0], c)).transpose()?,
        controller: controller.map(|c| split_command(flags[1], c)).transpose()?,
    })
}

/// A command line given as one argument, split as a POSIX shell would (quotes kept
/// together, no expansion).
pub fn split_command(flag: &str, line: &str) -> anyhow::Result<Vec<String>> {
    match shlex::split(line) {
        Some(words) if !words.is_empty() => Ok(words),
        Some(_) => bail!("{flag}: the command line is empty"),
        None => bail!("{flag} {line:?}: unbalanced quotes"),
    }
}

impl Rig {
    /// What the launcher runs: the rig's fields checked together (a `resume` without
    /// `supervise`, `cpu` with `pin`, two far hosts, … are refused here, with the fields
    /// named). What the launcher itself refuses is [`Rig::check`]'s.
    pub fn options(&self) -> anyhow::Result<RunOptions> {
        let Rig { roles, placement: p, faults: f, network: n, output: out, .. } = self;
        for (role, spec) in roles.iter() {
            if matches!(spec, RoleSpec::Pil(_)) && role != Role::Controller {
                bail!("roles.{role}: only the controller runs on an emulated target (pil)");
            }
        }
        let pil = match &roles.controller {
            RoleSpec::Pil(p) => Some(omnifuzz_controller::qemu::QemuTarget::resolve(
                p.firmware.as_deref(),
                p.qemu.as_deref(),
            )?),
            _ => None,
        };
        if self.resume && !self.supervise {
            bail!("resume (--resume) restarts a plant from its last state: it needs supervise (--supervise)");
        }
        if f.chaos_s.is_some() && !self.supervise {
            bail!(
                "faults.chaos_s (--chaos) kills processes at random: it needs supervise (--supervise) to restart them"
            );
        }
        check_chaos(f.chaos_s, f.chaos_stall_s)?;
        if p.cpu.is_some() && p.pin.is_some() {
            bail!(
                "placement.cpu (--cpu) and placement.pin (--pin) both choose CPUs: give one (pin N is cpu N for all three)"
            );
        }
        if p.cpu.is_some() && p.cpus == CpuPlacement::Spread {
            bail!(
                "placement.cpu (--cpu) is the CPU of cpus = \"same-core\" (--placement same-core), not of spread"
            );
        }
        if p.fifo.is_some_and(|f| !(1..=99).contains(&f)) {
            bail!("placement.fifo (--fifo) is a SCHED_FIFO priority, 1 to 99");
        }
        let remote = self.remote()?;
        if remote.is_none() && *n != NetworkSpec::default() {
            bail!(
                "network (--zenoh-port, --insecure-tcp, --partition, --loss, --intruder) is the link of a split run: give a role `remote = {{ host = … }}` (--remote)"
            );
        }
        Ok(RunOptions {
            scenario: self.scenario.clone(),
            mode: self.mode,
            rate: self.rate_hz,
            controller: self.controller,
            duration: self.duration_s,
            max_log_mb: out.max_log_mb,
            out: out.dir.clone(),
            seed: self.seed,
            namespace: self.namespace.clone(),
            plots: out.plots.unwrap_or(true),
            mcap: out.mcap,
            placement: match p.cpus {
                CpuPlacement::SameCore => Placement::SameCore(p.cpu),
                CpuPlacement::Spread => Placement::Spread,
            },
            kills: f.kill.clone(),
            terms: f.term.clone(),
            time_limit_s: self.time_limit_s,
            connect_timeout_s: self.connect_timeout_s,
            stalls: f.stall.clone(),
            supervise: self.supervise,
            resume: self.resume,
            chaos_s: f.chaos_s,
            chaos_stall_s: f.chaos_stall_s,
            rogue: f.rogue,
            realtime: RealtimeOptions { fifo: p.fifo, pin: p.pin.clone(), spin: p.spin, no_mlock: !p.mlock },
            remote,
            intruders: n.intruder.clone(),
            partitions: n.partition.clone(),
            losses: n.loss.clone(),
            external: PerRole {
                plant: roles.plant.command().map(<[String]>::to_vec),
                estimator: roles.estimator.command().map(<[String]>::to_vec),
                controller: roles.controller.command().map(<[String]>::to_vec),
            },
            pil,
        })
    }

    /// Checks the rig as the launcher would start it, starting nothing: its fields
    /// together ([`Rig::options`]), then everything the launcher refuses
    /// ([`crate::check::check`]) — a rig this passes is one `run` starts.
    pub fn check(&self) -> anyhow::Result<crate::check::Checked> {
        crate::check::check(&self.options()?)
    }

    /// The far side of a split run, from the roles marked `remote` (one host for all).
    fn remote(&self) -> anyhow::Result<Option<Remote>> {
        let far: Vec<(Role, &RemoteSpec)> = self
            .roles
            .iter()
            .filter_map(|(role, r)| match r {
                RoleSpec::Remote(spec) => Some((role, spec)),
                _ => None,
            })
            .collect();
        let Some((_, first)) = far.first() else { return Ok(None) };
        if let Some((role, other)) = far.iter().find(|(_, r)| r.host != first.host) {
            bail!(
                "roles.{role}: its remote host is {}, another role's {}: the far roles share one far side (--netns moves them all)",
                other.host.name(),
                first.host.name()
            );
        }
        let direct = far.iter().any(|(_, r)| r.direct);
        Ok(Some(Remote {
            roles: far.iter().map(|(role, _)| *role).collect(),
            netns: first.host == RemoteHost::Netns,
            port: self.network.port,
            direct,
            insecure_tcp: self.network.insecure_tcp,
        }))
    }
}

impl From<&RunOptions> for Rig {
    /// The rig a run was given, from what the launcher ran: [`Rig::options`] undone.
    fn from(o: &RunOptions) -> Rig {
        let role = |role: Role| {
            let command = o.external[role].clone();
            match &o.remote {
                Some(r) if r.roles.contains(&role) => RoleSpec::Remote(RemoteSpec {
                    host: if r.netns { RemoteHost::Netns } else { RemoteHost::Loopback },
                    command,
                    direct: r.direct && role == Role::Controller,
                }),
                _ => match (&o.pil, command) {
                    (Some(t), None) if role == Role::Controller => RoleSpec::Pil(super::PilSpec {
                        emulator: super::PilEmulator::Qemu,
                        firmware: Some(t.firmware.clone()),
                        qemu: Some(t.qemu.clone()),
                    }),
                    (_, command) => command.map_or(RoleSpec::Builtin, RoleSpec::Command),
                },
            }
        };
        let (cpus, cpu) = match o.placement {
            Placement::SameCore(cpu) => (CpuPlacement::SameCore, cpu),
            Placement::Spread => (CpuPlacement::Spread, None),
        };
        Rig {
            scenario: o.scenario.clone(),
            mode: o.mode,
            rate_hz: o.rate,
            duration_s: o.duration,
            seed: o.seed,
            controller: o.controller,
            namespace: o.namespace.clone(),
            time_limit_s: o.time_limit_s,
            connect_timeout_s: o.connect_timeout_s,
            supervise: o.supervise,
            resume: o.resume,
            roles: Roles {
                plant: role(Role::Plant),
                estimator: role(Role::Estimator),
                controller: role(Role::Controller),
            },
            placement: PlacementSpec {
                cpus,
                cpu,
                pin: o.realtime.pin.clone(),
                fifo: o.realtime.fifo,
                spin: o.realtime.spin,
                mlock: !o.realtime.no_mlock,
            },
            faults: FaultSpec {
                kill: o.kills.clone(),
                stall: o.stalls.clone(),
                term: o.terms.clone(),
                chaos_s: o.chaos_s,
                chaos_stall_s: o.chaos_stall_s,
                rogue: o.rogue,
            },
            network: NetworkSpec {
                port: o.remote.as_ref().map_or(super::DEFAULT_PORT, |r| r.port),
                insecure_tcp: o.remote.as_ref().is_some_and(|r| r.insecure_tcp),
                partition: o.partitions.clone(),
                loss: o.losses.clone(),
                intruder: o.intruders.clone(),
            },
            output: OutputSpec {
                dir: o.out.clone(),
                plots: (!o.plots).then_some(false),
                mcap: o.mcap,
                max_log_mb: o.max_log_mb,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rig_goes_to_options_and_back_unchanged() {
        for rig in [Rig::default(), crate::rig::everything()] {
            let o = rig.options().unwrap();
            let back = Rig::from(&o);
            assert_eq!(back, rig);
            // And through its file, as a run writes it and `run rig.toml` reads it.
            let reread = Rig::from_toml_str(&back.to_toml().unwrap(), "written").unwrap();
            assert_eq!(reread, rig);
            assert_eq!(format!("{:?}", reread.options().unwrap()), format!("{o:?}"));
        }
    }

    #[test]
    fn fields_that_do_not_go_together_are_named() {
        let base = Rig { supervise: true, ..Rig::default() };
        let remote = |host| RoleSpec::Remote(RemoteSpec { host, command: None, direct: false });
        for (rig, words) in [
            (
                Rig { faults: FaultSpec { chaos_s: Some(1.0), ..FaultSpec::default() }, ..Rig::default() },
                "needs supervise",
            ),
            (
                Rig { faults: FaultSpec { chaos_s: Some(0.01), ..FaultSpec::default() }, ..base.clone() },
                "at least 0.1",
            ),
            (
                Rig {
                    placement: PlacementSpec { cpu: Some(0), pin: Some(vec![1]), ..PlacementSpec::default() },
                    ..base.clone()
                },
                "both choose CPUs",
            ),
            (Rig { network: NetworkSpec { port: 1, ..NetworkSpec::default() }, ..base.clone() }, "split run"),
            (
                Rig {
                    roles: Roles {
                        controller: remote(RemoteHost::Loopback),
                        estimator: remote(RemoteHost::Netns),
                        ..Roles::default()
                    },
                    ..base.clone()
                },
                "share one far side",
            ),
            (
                Rig {
                    roles: Roles { controller: RoleSpec::Command(vec![]), ..Roles::default() },
                    ..base.clone()
                },
                "empty",
            ),
        ] {
            // The rig's own rules, then the launcher's (`check`), as `rig check` judges.
            let err = rig.check().unwrap_err().to_string();
            assert!(err.contains(words), "{rig:?}: {err}");
        }
    }
}
