//! The argument groups several commands flatten (real-time settings, placement, the log
//! budget, link security, and [`rig`]: the fields of a rig as flags).

pub mod rig;

use std::path::PathBuf;

use anyhow::bail;
use omnifuzz_common::ipc::WaitMode;
use omnifuzz_common::realtime::{RealtimeRequest, parse_cpu_list};
use omnifuzz_launcher::{Placement, RealtimeOptions};

/// What a looking tool (`echo`, `hz`) reads: a running loop's namespace, some of its
/// topics, and how long to wait for messages.
#[derive(Debug, Clone, clap::Args)]
pub struct TapArgs {
    /// The loop's namespace (`run --namespace`, or the `omnifuzz-<pid>` it printed;
    /// `omnifuzz list` shows the running ones).
    #[arg(long)]
    pub namespace: String,
    /// Topics: sensor, estimate, command.
    #[arg(long, value_delimiter = ',', default_value = "sensor,estimate,command")]
    pub topics: Vec<String>,
    /// Give up when nothing arrives for this long, s (at most a day).
    #[arg(long, default_value_t = 10.0)]
    pub timeout: f64,
}

impl TapArgs {
    /// Checks the arguments; returns the timeout.
    pub fn check(&self) -> anyhow::Result<std::time::Duration> {
        for t in &self.topics {
            if !crate::tap::TOPICS.contains(&t.as_str()) {
                bail!("--topics: no topic '{t}' (topics: {})", crate::tap::TOPICS.join(", "));
            }
        }
        omnifuzz_common::ipc::check_namespace(&self.namespace)?;
        match std::time::Duration::try_from_secs_f64(self.timeout) {
            Ok(d) if !d.is_zero() && d.as_secs() <= 86_400 => Ok(d),
            _ => bail!("--timeout must be a number of seconds above 0, at most a day (86400)"),
        }
    }

    /// Whether `topic` was asked for.
    pub fn wants(&self, topic: &str) -> bool {
        self.topics.iter().any(|t| t == topic)
    }

    /// Attaches to the loop (saying `says` and the namespace once attached: "echo:
    /// listening on namespace 'NS' (topics)"), waiting up to the timeout for it to
    /// start, with the stop flag it then watches. Stopped by a signal meanwhile: the exit
    /// code a stopped command has (128 + the signal).
    pub fn open(
        &self,
        says: &str,
    ) -> anyhow::Result<
        Result<(crate::tap::Tap, omnifuzz_common::signals::Termination), std::process::ExitCode>,
    > {
        let wait = self.check()?;
        let stop = omnifuzz_common::signals::Termination::install()?;
        match crate::tap::Tap::open(&self.namespace, wait, &|| stop.requested()) {
            Ok(t) => {
                omnifuzz_launcher::note!(
                    "{says} namespace '{}' ({})",
                    self.namespace,
                    self.topics.join(", ")
                );
                Ok(Ok((t, stop)))
            }
            Err(e) if e.is::<crate::tap::Stopped>() => {
                omnifuzz_launcher::note!("{e}");
                Ok(Err(stopped_code(&stop)))
            }
            Err(e) => Err(e),
        }
    }
}

/// 128 + the signal that stopped this process (130 if none is known).
pub fn stopped_code(stop: &omnifuzz_common::signals::Termination) -> std::process::ExitCode {
    std::process::ExitCode::from(u8::try_from(128 + stop.signal().unwrap_or(2)).unwrap_or(130))
}

/// Where a looking tool runs (`view`, `echo`, `hz`): on these 2-vCPU machines an unpinned
/// viewer lands on the loop's CPU half the time, and every wake-up of it delays the loop.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct CpuArgs {
    /// Run on these CPUs only (`taskset -c` syntax: `1`, `0,2`, `0-3`): pick ones the
    /// loop does not use (`run` prints its placement).
    #[arg(long, value_name = "LIST")]
    pub cpu: Option<String>,
}

impl CpuArgs {
    /// Confines this process (and the threads it starts after) to `--cpu`, if given.
    pub fn apply(&self) -> anyhow::Result<()> {
        let Some(spec) = &self.cpu else { return Ok(()) };
        let cpus = parse_cpu_list(spec).map_err(|e| anyhow::anyhow!("--cpu {spec}: {e}"))?;
        let allowed = omnifuzz_common::realtime::allowed_cpus();
        if let Some(c) = cpus.iter().find(|c| !allowed.contains(c)) {
            bail!("--cpu {spec}: CPU {c} is not one this process may run on ({allowed:?})");
        }
        omnifuzz_common::realtime::pin_current_thread(&cpus).map_err(|e| anyhow::anyhow!("--cpu {spec}: {e}"))
    }
}

/// How a zenoh link authenticates its peer: the argument group of every command that opens
/// one (`bridge`, the plant's `--zenoh-listen`, `zenoh-ping-pong`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LinkSecurityArgs {
    /// Mutual TLS with the certificates in DIR, as `omnifuzz certs` writes them: DIR/ca.pem
    /// (the authority), this end's DIR/<name>.pem and DIR/<name>.key. Endpoints are
    /// quic/<host>:<port> (TLS 1.3 is QUIC's handshake); only a peer whose certificate the authority signed, with the
    /// name --tls-peer, is let in.
    #[arg(long, value_name = "DIR", conflicts_with = "insecure_tcp")]
    pub tls: Option<PathBuf>,
    /// This end's name on the link, its certificate's common name [default: near on the
    /// plant's host, far on the other].
    #[arg(long, value_name = "NAME", requires = "tls", conflicts_with = "insecure_tcp")]
    pub tls_name: Option<String>,
    /// The name the peer's certificate must carry [default: far on the plant's host, near
    /// on the other].
    #[arg(long, value_name = "NAME", requires = "tls", conflicts_with = "insecure_tcp")]
    pub tls_peer: Option<String>,
    /// Plain TCP (tcp/<host>:<port>), nobody authenticated: anyone who reaches the port can
    /// join the link and drive the robot. For a network you trust, or to measure what TLS
    /// costs; prints a warning.
    #[arg(long)]
    pub insecure_tcp: bool,
}

impl LinkSecurityArgs {
    /// The security of this end of a link (`plant_here`: the plant's host's end).
    pub fn resolve(&self, plant_here: bool) -> anyhow::Result<omnifuzz_common::link_security::LinkSecurity> {
        use omnifuzz_common::link_security::{FAR, LinkSecurity, NEAR, TlsIdentity};
        if self.insecure_tcp {
            return Ok(LinkSecurity::InsecureTcp);
        }
        let Some(dir) = &self.tls else {
            bail!(
                "the link needs --tls DIR (mutual TLS; `omnifuzz certs --out DIR` makes the certificates) or --insecure-tcp"
            )
        };
        let (me, peer) = if plant_here { (NEAR, FAR) } else { (FAR, NEAR) };
        let me = self.tls_name.as_deref().unwrap_or(me);
        let peer = self.tls_peer.as_deref().unwrap_or(if me == NEAR {
            FAR
        } else if me == FAR {
            NEAR
        } else {
            peer
        });
        Ok(LinkSecurity::Tls(TlsIdentity::in_dir(dir, me, peer)?))
    }
}

/// The cap on what a run's or a sim's logs may take (`run`, `sim`).
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct LogBudgetArgs {
    /// Refuse to start when the logs would take more than this, MB (estimated from rate ×
    /// duration, ~700 bytes a cycle; the disk's free space is checked too) [default: 4000].
    #[arg(long, value_name = "MB", value_parser = clap::value_parser!(u64).range(1..))]
    pub max_log_mb: Option<u64>,
}

/// Real-time settings of the three loop processes.
#[derive(Debug, Clone, clap::Args)]
pub struct RealtimeArgs {
    /// Run each process's cycle loop under SCHED_FIFO at this priority (1–99). Needs root
    /// or CAP_SYS_NICE; if the OS refuses, each process says so and carries on time-shared.
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(u8).range(1..=99))]
    pub fifo: Option<u8>,
    /// Confine the three processes to these CPUs (as `taskset -c` takes them: 1, 0-1, 0,2);
    /// overrides --placement. With --spin and three or more CPUs, each process gets one.
    #[arg(long, value_name = "CPUS")]
    pub pin: Option<String>,
    /// Busy-poll the message queues instead of sleeping on events. Only worth it with a
    /// CPU per process; refused with --fifo when CPUs would be shared.
    #[arg(long)]
    pub spin: bool,
    /// Do not mlockall (by default each process locks and pre-faults its memory before
    /// its loop, so the loop takes no page faults).
    #[arg(long)]
    pub no_mlock: bool,
}

impl RealtimeArgs {
    /// The launcher's real-time options.
    pub fn options(&self) -> anyhow::Result<RealtimeOptions> {
        Ok(RealtimeOptions {
            fifo: self.fifo,
            pin: self.pin.as_deref().map(cpu_list).transpose()?,
            spin: self.spin,
            no_mlock: self.no_mlock,
        })
    }
}

pub(crate) fn cpu_list(spec: &str) -> anyhow::Result<Vec<usize>> {
    parse_cpu_list(spec).map_err(|e| anyhow::anyhow!("--pin {spec}: {e}"))
}

/// The real-time arguments of one measured process (a loop process run by hand, a
/// raw-hop side).
#[derive(Debug, Clone, clap::Args)]
pub struct ProcessRealtimeArgs {
    /// Run the cycle loop under SCHED_FIFO at this priority (1–99). If the OS refuses,
    /// the process says so in its log and report and carries on time-shared.
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(u8).range(1..=99))]
    pub fifo: Option<u8>,
    /// Do not mlockall (by default all memory is locked and pre-faulted before the loop).
    #[arg(long)]
    pub no_mlock: bool,
    /// Confine the process to these CPUs (a list as `taskset -c` takes it: 1, 0-1, 0,2).
    #[arg(long, value_name = "CPUS")]
    pub pin: Option<String>,
    /// Busy-poll the input queues instead of sleeping on events (needs a CPU of its own).
    #[arg(long)]
    pub spin: bool,
}

impl ProcessRealtimeArgs {
    /// The request, wait mode and CPUs these arguments ask for.
    pub fn parts(&self) -> anyhow::Result<(RealtimeRequest, WaitMode, Option<Vec<usize>>)> {
        Ok((
            RealtimeRequest { fifo_priority: self.fifo, lock_memory: !self.no_mlock },
            if self.spin { WaitMode::Spin } else { WaitMode::Event },
            self.pin.as_deref().map(cpu_list).transpose()?,
        ))
    }
}

/// Where the three processes run.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum PlacementArg {
    /// All on one CPU.
    SameCore,
    /// Left to the OS.
    Spread,
}

impl PlacementArg {
    /// The launcher's placement.
    pub fn placement(self, cpu: Option<usize>) -> Placement {
        match self {
            PlacementArg::SameCore => Placement::SameCore(cpu),
            PlacementArg::Spread => Placement::Spread,
        }
    }
}
