//! The flags of `run` (and `rig show`): each overrides one field of a rig — a rig file's,
//! or the default rig's when none is given (so `omnifuzz run --scenario case-b` is an
//! implicit rig). A flag left out leaves its field as the rig has it.

use std::path::PathBuf;

use omnifuzz_common::mode::{Mode, Role};
use omnifuzz_common::scenario::ControllerKind;
use omnifuzz_launcher::rig::{CpuPlacement, RemoteHost, RemoteSpec, Rig, RoleSpec};

use super::{LogBudgetArgs, PlacementArg};

/// The fields of a rig, as flags.
#[derive(Debug, clap::Args)]
pub struct RigArgs {
    /// A built-in scenario (case-a, case-b, case-c, patrol, soak, bench) or a TOML path
    /// [default: the rig's, case-a].
    #[arg(long)]
    pub scenario: Option<String>,
    /// realtime: the plant ticks on absolute deadlines and a late command is a deadline
    /// miss; lockstep: the plant waits for every command (deterministic, equals `sim`)
    /// [default: the rig's, realtime].
    #[arg(long)]
    pub mode: Option<Mode>,
    /// Loop rate, Hz [default: the scenario's, 1000].
    #[arg(long)]
    pub rate: Option<f64>,
    /// Stop after this many simulated seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// The control law: fuzzy (the paper's) or potential-field (Ge & Cui's, the baseline)
    /// [default: the scenario's `controller.kind`, fuzzy].
    #[arg(long)]
    pub controller: Option<ControllerKind>,
    /// Output directory [default: runs/<scenario>-<mode>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the scenario's seed (0 to 2^63 − 1: what a TOML file holds, so the run's
    /// rig.toml reads back).
    #[arg(long, value_parser = clap::value_parser!(u64).range(0..=i64::MAX as u64))]
    pub seed: Option<u64>,
    /// Prefix of the iceoryx2 service names [default: omnifuzz-<pid>].
    #[arg(long)]
    pub namespace: Option<String>,
    /// Skip the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Also write run.mcap (robot pose, 3D scene, every cycle and tick) for Foxglove.
    #[arg(long)]
    pub mcap: bool,
    /// same-core: pin all three processes to one CPU (measured fastest here, see
    /// docs/benchmarks.md); spread: let the OS place them [default: same-core].
    #[arg(long, value_enum)]
    pub placement: Option<PlacementArg>,
    /// The CPU for --placement same-core [default: the last one available].
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Inject SIGKILLs: PROCESS@SECONDS[,...] counted from the start of the processes, e.g.
    /// `controller@2.0,estimator@4.5` (PROCESS: plant, estimator, controller).
    #[arg(long)]
    pub kill: Option<String>,
    /// Restart a process that dies (at most 20 times a minute each, 0.5 s apart). A restarted
    /// plant continues the log with a new epoch; the others follow it.
    #[arg(long)]
    pub supervise: bool,
    /// With --supervise: a restarted plant starts from its last logged state instead of
    /// the scenario's start.
    #[arg(long)]
    pub resume: bool,
    /// Inject stalls: PROCESS@SECONDS:DURATION[,...] — SIGSTOP the process, SIGCONT it
    /// DURATION seconds later (alive but silent, as a starved or debugged process is).
    #[arg(long)]
    pub stall: Option<String>,
    /// Inject SIGTERMs: PROCESS@SECONDS[,...] — the polite stop, which a process must
    /// honour by exiting 128 + 15 promptly (with --supervise it is then restarted).
    #[arg(long)]
    pub term: Option<String>,
    /// Give up after this many seconds of wall time: stop every process and fail (so a
    /// loop that hangs, e.g. a lockstep plant waiting for a command that never comes, ends).
    #[arg(long, value_name = "SECONDS")]
    pub time_limit: Option<f64>,
    /// Soak test: SIGKILL a random process about every SECONDS (needs --supervise).
    #[arg(long, value_name = "SECONDS")]
    pub chaos: Option<f64>,
    /// Soak test: stall a random process about every SECONDS, for 10 ms to 2 s.
    #[arg(long, value_name = "SECONDS")]
    pub chaos_stall: Option<f64>,
    /// Forge messages from a rogue publisher in the namespace while the loop runs: ends of
    /// run, jumps of epoch and cycle, teleports, ghost obstacles, full-torque commands. Only
    /// each role's claimed publisher is believed, so all must be rejected (counted in
    /// summary.json's foreign_messages).
    #[arg(long)]
    pub rogue: bool,
    /// Run these roles (controller, estimator, or both, comma-separated) as if on another
    /// host: in their own namespace, behind a pair of zenoh bridges (needs the `zenoh`
    /// feature; see docs/distributed.md).
    #[arg(long, value_delimiter = ',', value_name = "ROLES")]
    pub remote: Vec<Role>,
    /// With --remote: put each side in a network namespace of its own, joined by a veth
    /// pair (root; removed after the run), instead of bridging over loopback.
    #[arg(long)]
    pub netns: bool,
    /// Run your own controller instead of ours: a command line, quoted as one argument
    /// ("python3 my_controller.py --gain 2"). It is started (and restarted, under
    /// --supervise) with OMNIFUZZ_NAMESPACE, OMNIFUZZ_SCENARIO and the rest of the
    /// contract of docs/protocol.md "Writing your own process"; its output goes to
    /// controller.log. `omnifuzz conformance` checks it first.
    #[arg(long, value_name = "COMMAND")]
    pub controller_cmd: Option<String>,
    /// Run our controller's node on an emulated microcontroller (processor in the loop):
    /// `qemu`, QEMU's MPS2-AN386 (a Cortex-M4F) running firmware/, its UART relayed to
    /// the loop by the controller's process (docs/pil.md).
    #[arg(long, value_name = "EMULATOR", value_parser = ["qemu"], conflicts_with_all = ["controller_cmd", "direct"])]
    pub controller_pil: Option<String>,
    /// With --controller-pil: the firmware ELF [default: the project's build of firmware/].
    #[arg(long, value_name = "ELF", requires = "controller_pil")]
    pub firmware: Option<PathBuf>,
    /// With --controller-pil qemu: the emulator [default: qemu-system-arm on PATH].
    #[arg(long, value_name = "PROGRAM", requires = "controller_pil")]
    pub qemu: Option<PathBuf>,
    /// Run your own estimator instead of ours (as --controller-cmd).
    #[arg(long, value_name = "COMMAND")]
    pub estimator_cmd: Option<String>,
    /// With --remote controller: run our controller on zenoh itself (`omnifuzz bridge
    /// --as-controller`), one process on its side instead of a bridge and an iceoryx2
    /// controller, and the plant on zenoh itself too: frames and commands cross with no
    /// iceoryx2 hop, estimates with one (the estimator → a relay thread in the plant).
    /// Not with --controller-cmd; --fifo applies to the controller (and the plant's own
    /// thread), --spin to the plant's wait for commands.
    #[arg(long, conflicts_with = "controller_cmd")]
    pub direct: bool,
    /// With --remote: the port the plant's side listens on for the other end (UDP for
    /// QUIC, TCP with --insecure-tcp) [default: 7447].
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    pub zenoh_port: Option<u16>,
    /// With --remote: plain TCP instead of mutual TLS. The launcher otherwise makes an
    /// authority for the run alone (its key never written) and a certificate for each
    /// end, so only the processes it starts can join the link; over plain TCP anyone who
    /// reaches the port can, and drive the robot. To measure what TLS costs; warns.
    #[arg(long)]
    pub insecure_tcp: bool,
    /// With --remote: start a third peer on the far side of the link for each of these
    /// credentials (no-certificate, other-authority, insecure-tcp), forging hellos,
    /// commands and ends of run from every session id it overhears. Its report is
    /// intruder-<credentials>.json; a run it got into (or that has no report of it) is
    /// contested, over any security.
    #[arg(long, value_delimiter = ',', hide = true)]
    pub intruder: Vec<String>,
    /// With --netns: take the link down at START for DURATION seconds: START:DURATION[,...].
    #[arg(long)]
    pub partition: Option<String>,
    /// With --netns: drop PERCENT of the packets each way from START for DURATION seconds:
    /// START:DURATION:PERCENT[,...].
    #[arg(long)]
    pub loss: Option<String>,
    /// Real-time settings.
    #[command(flatten)]
    pub realtime: super::RealtimeArgs,
    /// The cap on the logs.
    #[command(flatten)]
    pub budget: LogBudgetArgs,
}

impl RigArgs {
    /// `rig` with every flag given laid over it.
    pub fn apply(&self, rig: &mut Rig) -> anyhow::Result<()> {
        fn set<T: Clone>(field: &mut Option<T>, flag: &Option<T>) {
            if flag.is_some() {
                field.clone_from(flag);
            }
        }
        if let Some(s) = &self.scenario {
            rig.scenario = s.into();
        }
        if let Some(m) = self.mode {
            rig.mode = m;
        }
        set(&mut rig.rate_hz, &self.rate);
        set(&mut rig.duration_s, &self.duration);
        set(&mut rig.controller, &self.controller);
        set(&mut rig.seed, &self.seed);
        set(&mut rig.namespace, &self.namespace);
        set(&mut rig.time_limit_s, &self.time_limit);
        rig.supervise |= self.supervise;
        rig.resume |= self.resume;
        let out = &mut rig.output;
        set(&mut out.dir, &self.out);
        if self.no_plots {
            out.plots = Some(false);
        }
        out.mcap |= self.mcap;
        set(&mut out.max_log_mb, &self.budget.max_log_mb);
        let p = &mut rig.placement;
        if let Some(pl) = self.placement {
            p.cpus = match pl {
                PlacementArg::SameCore => CpuPlacement::SameCore,
                PlacementArg::Spread => CpuPlacement::Spread,
            };
        }
        set(&mut p.cpu, &self.cpu);
        let rt = &self.realtime;
        if let Some(pin) = &rt.pin {
            p.pin = Some(super::cpu_list(pin)?);
        }
        set(&mut p.fifo, &rt.fifo);
        p.spin |= rt.spin;
        p.mlock &= !rt.no_mlock;
        let f = &mut rig.faults;
        if let Some(k) = &self.kill {
            f.kill = omnifuzz_launcher::parse_kills(k)?;
        }
        if let Some(s) = &self.stall {
            f.stall = omnifuzz_launcher::parse_stalls(s)?;
        }
        if let Some(t) = &self.term {
            f.term = omnifuzz_launcher::faults::parse_terms(t)?;
        }
        set(&mut f.chaos_s, &self.chaos);
        set(&mut f.chaos_stall_s, &self.chaos_stall);
        f.rogue |= self.rogue;
        let n = &mut rig.network;
        if let Some(port) = self.zenoh_port {
            n.port = port;
        }
        n.insecure_tcp |= self.insecure_tcp;
        if let Some(p) = &self.partition {
            n.partition = omnifuzz_launcher::network::parse_partitions(p)?;
        }
        if let Some(l) = &self.loss {
            n.loss = omnifuzz_launcher::network::parse_losses(l)?;
        }
        if !self.intruder.is_empty() {
            n.intruder.clone_from(&self.intruder);
        }
        self.apply_roles(rig)
    }

    /// `--estimator-cmd`, `--controller-cmd`, then `--remote` (with `--netns`, `--direct`)
    /// around whatever fills the role by then.
    fn apply_roles(&self, rig: &mut Rig) -> anyhow::Result<()> {
        let commands = omnifuzz_launcher::rig::translate::external_commands(
            self.estimator_cmd.as_deref(),
            self.controller_cmd.as_deref(),
            ["--estimator-cmd", "--controller-cmd"],
        )?;
        if self.controller_pil.is_some() {
            rig.roles.controller = RoleSpec::Pil(omnifuzz_launcher::rig::PilSpec {
                emulator: omnifuzz_launcher::rig::PilEmulator::Qemu,
                firmware: self.firmware.clone(),
                qemu: self.qemu.clone(),
            });
        }
        for role in [Role::Estimator, Role::Controller] {
            if let Some(c) = &commands[role] {
                *rig.roles.get_mut(role) = match rig.roles.get_mut(role).clone() {
                    RoleSpec::Remote(r) => RoleSpec::Remote(RemoteSpec { command: Some(c.clone()), ..r }),
                    _ => RoleSpec::Command(c.clone()),
                };
            }
        }
        if self.remote.contains(&Role::Plant) {
            anyhow::bail!(
                "--remote: name the controller and/or the estimator (the plant is the loop's clock and runs with the launcher)"
            );
        }
        let already_far = rig.roles.iter().any(|(_, r)| matches!(r, RoleSpec::Remote(_)));
        if (self.netns || self.direct) && self.remote.is_empty() && !already_far {
            anyhow::bail!("--netns and --direct are of a split run: give --remote ROLES too");
        }
        // A role made remote joins the rig's far side, if it has one.
        let far_host = rig.roles.iter().find_map(|(_, r)| match r {
            RoleSpec::Remote(r) => Some(r.host),
            _ => None,
        });
        for role in Role::ALL {
            let spec = rig.roles.get_mut(role);
            let far = self.remote.contains(&role);
            *spec = match spec.clone() {
                RoleSpec::Remote(r) => RoleSpec::Remote(RemoteSpec {
                    host: if self.netns { RemoteHost::Netns } else { r.host },
                    direct: r.direct || (self.direct && role == Role::Controller),
                    ..r
                }),
                RoleSpec::Pil(_) if far => anyhow::bail!(
                    "--remote controller with a controller on an emulated target (pil): the target's link is a serial port on this host"
                ),
                other if far => RoleSpec::Remote(RemoteSpec {
                    host: if self.netns {
                        RemoteHost::Netns
                    } else {
                        far_host.unwrap_or(RemoteHost::Loopback)
                    },
                    command: other.command().map(<[String]>::to_vec),
                    direct: self.direct && role == Role::Controller,
                }),
                other => other,
            };
        }
        if self.direct && !matches!(rig.roles.controller, RoleSpec::Remote(_)) {
            anyhow::bail!(
                "--direct runs our controller on zenoh itself: the controller must be remote (--remote controller)"
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Parser)]
    struct Flags {
        #[command(flatten)]
        rig: RigArgs,
    }

    fn applied(base: &str, flags: &[&str]) -> Rig {
        let mut rig = Rig::from_toml_str(base, "base").unwrap();
        let f = Flags::try_parse_from(std::iter::once("run").chain(flags.iter().copied())).unwrap();
        f.rig.apply(&mut rig).unwrap();
        rig
    }

    #[test]
    fn no_flag_changes_nothing() {
        let base = "scenario = \"case-b\"\nmode = \"lockstep\"\nsupervise = true\n[placement]\ncpus = \"spread\"\n[network]\nport = 9\n[roles]\ncontroller = { remote = { host = \"netns\" } }\n";
        assert_eq!(applied(base, &[]), Rig::from_toml_str(base, "base").unwrap());
    }

    #[test]
    fn each_flag_sets_its_field() {
        let rig = applied(
            "",
            &[
                "--scenario",
                "case-c",
                "--mode",
                "lockstep",
                "--rate",
                "500",
                "--seed",
                "3",
                "--kill",
                "controller@1",
                "--pin",
                "0-1",
                "--no-mlock",
                "--no-plots",
                "--controller-cmd",
                "python3 'my controller.py'",
                "--remote",
                "controller",
                "--netns",
                "--loss",
                "1:2:3",
            ],
        );
        assert_eq!(rig.scenario, "case-c".into());
        assert_eq!((rig.mode, rig.rate_hz, rig.seed), (Mode::Lockstep, Some(500.0), Some(3)));
        assert_eq!((rig.faults.kill.len(), rig.placement.pin.clone()), (1, Some(vec![0, 1])));
        assert!(!rig.placement.mlock && rig.output.plots == Some(false));
        assert_eq!(
            rig.roles.controller,
            RoleSpec::Remote(RemoteSpec {
                host: RemoteHost::Netns,
                command: Some(vec!["python3".into(), "my controller.py".into()]),
                direct: false
            })
        );
        assert!(rig.options().is_ok());
    }

    #[test]
    fn the_controller_on_an_emulated_target_is_a_role_of_its_own() {
        let rig = applied("", &["--controller-pil", "qemu", "--firmware", "fw.elf", "--qemu", "/opt/qemu"]);
        assert_eq!(
            rig.roles.controller,
            RoleSpec::Pil(omnifuzz_launcher::rig::PilSpec {
                emulator: omnifuzz_launcher::rig::PilEmulator::Qemu,
                firmware: Some("fw.elf".into()),
                qemu: Some("/opt/qemu".into()),
            })
        );
        // The same in a rig file, and back out of one.
        let text = "[roles]\ncontroller = { pil = { emulator = \"qemu\", firmware = \"fw.elf\", qemu = \"/opt/qemu\" } }\n";
        assert_eq!(Rig::from_toml_str(text, "rig").unwrap(), rig);
        // A firmware that is not there is refused before anything starts.
        let err = rig.options().unwrap_err().to_string();
        assert!(err.contains("fw.elf"), "{err}");
        let parse =
            |flags: &[&str]| Flags::try_parse_from(std::iter::once("run").chain(flags.iter().copied()));
        for refused in [
            &["--firmware", "fw.elf"][..],
            &["--controller-pil", "qemu", "--controller-cmd", "./c"],
            &["--controller-pil", "renode"],
        ] {
            assert!(parse(refused).is_err(), "{refused:?}");
        }
        let far = parse(&["--controller-pil", "qemu", "--remote", "controller"]).unwrap();
        let err = far.rig.apply(&mut Rig::default()).unwrap_err().to_string();
        assert!(err.contains("serial port"), "{err}");
        let estimator =
            Rig::from_toml_str("[roles]\nestimator = { pil = { emulator = \"qemu\" } }\n", "rig").unwrap();
        assert!(estimator.options().unwrap_err().to_string().contains("only the controller"));
    }

    #[test]
    fn a_role_made_remote_joins_the_rigs_far_side() {
        let rig =
            applied("[roles]\ncontroller = { remote = { host = \"netns\" } }\n", &["--remote", "estimator"]);
        assert!(matches!(rig.roles.estimator, RoleSpec::Remote(RemoteSpec { host: RemoteHost::Netns, .. })));
        assert!(rig.options().is_ok());
    }

    #[test]
    fn netns_moves_a_rigs_far_side() {
        let rig = applied("[roles]\nestimator = { remote = { host = \"loopback\" } }\n", &["--netns"]);
        assert!(matches!(rig.roles.estimator, RoleSpec::Remote(RemoteSpec { host: RemoteHost::Netns, .. })));
    }
}
