//! The controller role with its node on an emulated Cortex-M4F: QEMU's MPS2-AN386 running
//! `firmware/`, its UART0 on a Unix socket this process listens on, and the iceoryx2
//! driver of [`crate::process`] calling the node through a [`RemoteNode`].
//!
//! QEMU is this process's child, in its process group: a supervisor that ends the role
//! ends the target with it, and a target that ends (killed, crashed) closes the link, so
//! the driver fails at once with QEMU's exit status and the supervisor restarts both —
//! the plant's watchdog holds and brakes meanwhile, as for any controller that dies.

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use omnifuzz_common::counts::ReceiverCounts;
use omnifuzz_common::intake::Origin;
use omnifuzz_common::messages::{ObstacleEstimate, SensorFrame, WheelCommand};
use omnifuzz_common::mode::Mode;
use omnifuzz_common::process::{ProcessOptions, ReceiverReport};
use omnifuzz_common::scenario::Scenario;
use omnifuzz_common::signals::Termination;

use crate::pil::Setup;
use crate::process::{DrivenNode, drive};
use crate::remote::RemoteNode;
use crate::{FrameIntake, WakePlan};

/// How long the target may take to answer one call before the link counts as dead. QEMU
/// answers in milliseconds; this only bounds a target that hangs (or is stopped).
pub const ANSWER_TIMEOUT: Duration = Duration::from_secs(5);

/// How long QEMU may take to start and connect its serial port.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);

/// Which emulator runs which firmware.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QemuTarget {
    /// `qemu-system-arm`, or a path to it.
    pub qemu: PathBuf,
    /// The firmware ELF (`firmware/`, built for `thumbv7em-none-eabihf`).
    pub firmware: PathBuf,
}

/// Where `firmware/`'s build leaves the firmware, under the project directory.
pub const FIRMWARE_IN_PROJECT: &str = "firmware/target/thumbv7em-none-eabihf/release/omnifuzz-firmware";

impl QemuTarget {
    /// The target of `--firmware` and `--qemu`, made absolute (the role's process may run
    /// elsewhere): the firmware given, else the project's build of it — under the current
    /// directory, or the project this executable was built in (`<project>/target/<profile>/`).
    pub fn resolve(firmware: Option<&Path>, qemu: Option<&Path>) -> anyhow::Result<QemuTarget> {
        let cwd = std::env::current_dir().context("cannot read the current directory")?;
        let firmware = match firmware {
            Some(f) => cwd.join(f),
            None => {
                let exe_project = std::env::current_exe()
                    .ok()
                    .and_then(|e| Some(e.parent()?.parent()?.parent()?.to_path_buf()));
                let candidates: Vec<PathBuf> = [Some(cwd.clone()), exe_project]
                    .into_iter()
                    .flatten()
                    .map(|d| d.join(FIRMWARE_IN_PROJECT))
                    .collect();
                match candidates.iter().find(|c| c.is_file()) {
                    Some(found) => found.clone(),
                    None => bail!(
                        "no firmware at {}: build it with scripts/build-firmware, or give --firmware (docs/pil.md)",
                        candidates.iter().map(|c| c.display().to_string()).collect::<Vec<_>>().join(" or ")
                    ),
                }
            }
        };
        if !firmware.is_file() {
            bail!("--firmware {}: no such file", firmware.display());
        }
        Ok(QemuTarget {
            qemu: qemu.map_or_else(|| PathBuf::from("qemu-system-arm"), Path::to_path_buf),
            firmware,
        })
    }
}

/// A running QEMU, ended when dropped.
pub struct Qemu {
    child: Child,
    socket: PathBuf,
}

impl Qemu {
    /// Starts `target` and waits until its UART0 is connected to the returned stream.
    pub fn start(target: &QemuTarget) -> anyhow::Result<(Qemu, UnixStream)> {
        if !target.firmware.is_file() {
            bail!(
                "no firmware at {}: build it with scripts/build-firmware (docs/pil.md)",
                target.firmware.display()
            );
        }
        // A path of our own (pid-unique; a Unix socket's path must stay under 108 bytes,
        // which a run directory may not).
        let socket = std::env::temp_dir().join(format!("omnifuzz-pil-{}.sock", std::process::id()));
        let _ = std::fs::remove_file(&socket);
        let listener =
            UnixListener::bind(&socket).with_context(|| format!("cannot listen on {}", socket.display()))?;
        listener.set_nonblocking(true).context("cannot make the serial socket non-blocking")?;
        let mut command = Command::new(&target.qemu);
        // A process group of its own: a SIGTERM or SIGSTOP for the role (sent to its
        // group) is this relay's to answer — it stops, then ends QEMU itself — not QEMU's,
        // whose death would look to the relay like the target failing. A supervisor that
        // ends the role's tree still finds QEMU (its mark, its parent).
        command.process_group(0);
        // SAFETY: the hook runs in the forked child before exec and makes one system call
        // (prctl), which is async-signal-safe: QEMU is killed when this relay dies, even
        // by SIGKILL, rather than left running with nobody on its serial port.
        #[allow(unsafe_code)]
        unsafe {
            command.pre_exec(|| {
                rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::KILL))
                    .map_err(std::io::Error::from)
            });
        }
        let child = command
            .args(["-machine", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-monitor", "none"])
            // One instruction per nanosecond of the guest's clock: SysTick, at the board's
            // 25 MHz, then counts one tick per 40 instructions, and the firmware's
            // calibration says so (`pil::Cost`).
            .args(["-icount", "shift=0"])
            .args(["-chardev"])
            .arg(format!("socket,id=link,path={}", socket.display()))
            .args(["-serial", "chardev:link", "-kernel"])
            .arg(&target.firmware)
            .stdin(Stdio::null())
            .spawn()
            .with_context(|| {
                format!("cannot start {} (install qemu-system-arm: docs/pil.md)", target.qemu.display())
            })?;
        let mut qemu = Qemu { child, socket };
        let stream = qemu.accept(&listener)?;
        Ok((qemu, stream))
    }

    /// QEMU's pid.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// QEMU's exit status if it has ended.
    pub fn ended(&mut self) -> Option<std::process::ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    fn accept(&mut self, listener: &UnixListener) -> anyhow::Result<UnixStream> {
        use rustix::event::{PollFd, PollFlags, poll};
        let until = Instant::now() + CONNECT_TIMEOUT;
        loop {
            match listener.accept() {
                Ok((stream, _)) => {
                    stream.set_nonblocking(false)?;
                    stream.set_read_timeout(Some(ANSWER_TIMEOUT))?;
                    return Ok(stream);
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                Err(e) => return Err(e).context("cannot accept QEMU's serial connection"),
            }
            if let Some(st) = self.ended() {
                bail!("QEMU exited ({st}) before connecting its serial port");
            }
            if Instant::now() >= until {
                bail!("QEMU did not connect its serial port within {} s", CONNECT_TIMEOUT.as_secs());
            }
            // Woken by the connection; the bound only lets us look whether QEMU died.
            let mut fds = [PollFd::new(listener, PollFlags::IN)];
            let timeout = rustix::event::Timespec { tv_sec: 0, tv_nsec: 100_000_000 };
            let _ = poll(&mut fds, Some(&timeout));
        }
    }
}

impl Drop for Qemu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.socket);
    }
}

/// The controller role with its node in QEMU, until the end-of-run frame or a signal.
pub fn run(
    s: &Scenario,
    o: &ProcessOptions,
    target: &QemuTarget,
    stop: &Termination,
) -> anyhow::Result<ReceiverReport> {
    let lockstep = o.mode == Mode::Lockstep;
    let setup = Setup::of(s, lockstep)?;
    let started = Instant::now();
    let (mut qemu, stream) = Qemu::start(target)?;
    let mut node = RemoteNode::new(stream, lockstep);
    node.start(&setup).context("the target did not take its setup")?;
    tracing::info!(
        qemu = qemu.pid(),
        firmware = %target.firmware.display(),
        ready_ms = started.elapsed().as_millis() as u64,
        "the controller's node runs on the emulated Cortex-M4F"
    );
    let ran = drive(&mut node, o, stop);
    if ran.is_ok() {
        match node.cost() {
            Ok(cost) => match cost.instructions_per_step() {
                Some((mean, max)) => tracing::info!(
                    steps = cost.steps,
                    mean_ticks = cost.ticks as f64 / cost.steps as f64,
                    calibration_ticks = cost.calibration_ticks,
                    instructions_per_step = mean.round(),
                    most_instructions = max.round(),
                    "the target's steps, by its SysTick"
                ),
                None => tracing::info!(steps = cost.steps, "the target measured no step"),
            },
            Err(e) => tracing::warn!("the target did not say what its steps cost: {e}"),
        }
    }
    for (call, n, mean_us) in node.round_trips() {
        tracing::info!(call, n, mean_us = format!("{mean_us:.1}"), "round trips to the target");
    }
    let link = node.link_counts();
    tracing::info!(
        calls = node.calls(),
        frames = link.frames,
        refused = link.rejected(),
        "the link to the target"
    );
    ran.map_err(|e| match qemu.ended() {
        Some(st) => e.context(format!("the target ended: QEMU (pid {}) {st}", qemu.pid())),
        None => e,
    })
}

impl<L: Read + Write> DrivenNode for RemoteNode<L> {
    fn wake_plan(&mut self, now_ns: u64) -> anyhow::Result<WakePlan> {
        Ok(RemoteNode::wake_plan(self, now_ns)?)
    }
    fn estimator_check_due(&mut self, now_ns: u64) -> anyhow::Result<bool> {
        Ok(RemoteNode::estimator_check_due(self, now_ns)?)
    }
    fn estimator_gone(&mut self, gone: bool) -> anyhow::Result<()> {
        Ok(RemoteNode::estimator_gone(self, gone)?)
    }
    fn owners(&self) -> (Option<Origin>, Option<Origin>) {
        RemoteNode::owners(self)
    }
    fn follow_plant(&mut self, plant: Origin) -> anyhow::Result<()> {
        Ok(RemoteNode::follow_plant(self, plant)?)
    }
    fn follow_estimator(&mut self, estimator: Origin) -> anyhow::Result<()> {
        Ok(RemoteNode::follow_estimator(self, estimator)?)
    }
    fn on_frame(&mut self, f: &SensorFrame, origin: Origin, now_ns: u64) -> anyhow::Result<FrameIntake> {
        Ok(RemoteNode::on_frame(self, f, origin, now_ns)?)
    }
    fn on_estimate(&mut self, e: &ObstacleEstimate, origin: Origin, now_ns: u64) -> anyhow::Result<()> {
        Ok(RemoteNode::on_estimate(self, e, origin, now_ns)?)
    }
    fn next_command(&mut self, now_ns: u64) -> anyhow::Result<Option<WheelCommand>> {
        Ok(RemoteNode::next_command(self, now_ns)?)
    }
    fn counts(&mut self) -> anyhow::Result<ReceiverCounts> {
        Ok(RemoteNode::counts(self)?)
    }
    fn drain_limit(&self) -> usize {
        // A call takes milliseconds over the UART: one message of each stream, then the
        // commands, then round again (nothing waits: the wait returns at once).
        1
    }
}
