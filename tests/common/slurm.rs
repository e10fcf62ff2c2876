//! A Slurm cluster of one node on this machine, for one test: its own munge daemon (its own
//! key and socket), `slurmctld` and `slurmd` on loopback ports nobody else uses, their
//! state and spool in the test's directory, started as this test's children and stopped by
//! their pids. Nothing of a system-wide Slurm or munge is used or touched: every client
//! command is pointed at this cluster's `slurm.conf` (`SLURM_CONF`).
//!
//! Debian's `slurmctld slurmd slurm-client munge` (22.05) are what it is tested with; it
//! needs root, since `slurmd` starts the jobs (as the user who submitted them).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use omnifuzz_common::clock::monotonic_ns;

use super::{KillOnDrop, tagged};

/// The programs the cluster is made of.
pub const PROGRAMS: [&str; 8] =
    ["munged", "munge", "slurmctld", "slurmd", "sbatch", "sinfo", "scontrol", "scancel"];

/// A running single-node cluster; stopped (daemons by pid, jobs cancelled first) on drop.
pub struct Cluster {
    dir: PathBuf,
    ns: String,
    /// slurmd, slurmctld, munged: stopped in this order.
    daemons: Vec<(&'static str, KillOnDrop)>,
}

impl Cluster {
    /// Starts munged, slurmctld and slurmd in `dir` (which must exist), every process
    /// tagged as test `ns`'s, and waits (bounded) until the node takes jobs.
    pub fn start(dir: &Path, ns: &str) -> Cluster {
        let munge = dir.join("munge");
        let (state, spool) = (dir.join("state"), dir.join("spool"));
        for d in [&munge, &state, &spool] {
            std::fs::create_dir_all(d).unwrap();
        }
        // munged refuses a key or a socket directory others may read or write.
        set_mode(dir, 0o700);
        set_mode(&munge, 0o700);
        let mut key = [0u8; 1024];
        std::io::Read::read_exact(&mut std::fs::File::open("/dev/urandom").unwrap(), &mut key).unwrap();
        std::fs::write(munge.join("munge.key"), key).unwrap();
        set_mode(&munge.join("munge.key"), 0o600);
        let socket = munge.join("munge.socket");
        let mut cluster = Cluster { dir: dir.to_path_buf(), ns: ns.to_string(), daemons: Vec::new() };
        let mut munged = Command::new("munged");
        munged.arg("--foreground").arg("--force");
        for (flag, file) in [
            ("--socket", "munge.socket"),
            ("--key-file", "munge.key"),
            ("--pid-file", "munged.pid"),
            ("--seed-file", "munged.seed"),
            ("--log-file", "munged.log"),
        ] {
            munged.arg(format!("{flag}={}", munge.join(file).display()));
        }
        cluster.daemon("munged", munged);
        cluster.wait_until("munged answers", || {
            Command::new("munge")
                .arg("--socket")
                .arg(&socket)
                .arg("--no-input")
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success())
        });

        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let [ctld_port, slurmd_port] = free_ports();
        let conf = format!(
            "ClusterName=omnifuzztest\n\
             SlurmctldHost=localhost\n\
             SlurmctldPort={ctld_port}\n\
             SlurmdPort={slurmd_port}\n\
             SlurmUser=root\n\
             SlurmdUser=root\n\
             AuthType=auth/munge\n\
             AuthInfo=socket={socket}\n\
             CredType=cred/munge\n\
             StateSaveLocation={state}\n\
             SlurmdSpoolDir={spool}\n\
             SlurmctldPidFile={dir}/slurmctld.pid\n\
             SlurmdPidFile={dir}/slurmd.pid\n\
             ProctrackType=proctrack/linuxproc\n\
             TaskPlugin=task/none\n\
             SelectType=select/cons_tres\n\
             SelectTypeParameters=CR_CPU\n\
             MpiDefault=none\n\
             SwitchType=switch/none\n\
             ReturnToService=2\n\
             SchedulerType=sched/builtin\n\
             DependencyParameters=kill_invalid_depend\n\
             JobCompType=jobcomp/none\n\
             AccountingStorageType=accounting_storage/none\n\
             JobAcctGatherType=jobacct_gather/none\n\
             PlugStackConfig=/dev/null\n\
             NodeName=omnifuzztest NodeHostname=localhost NodeAddr=127.0.0.1 CPUs={cpus} State=UNKNOWN\n\
             PartitionName=all Nodes=omnifuzztest Default=YES MaxTime=INFINITE State=UP\n",
            socket = socket.display(),
            state = state.display(),
            spool = spool.display(),
            dir = dir.display(),
        );
        std::fs::write(cluster.conf(), conf).unwrap();
        let mut ctld = Command::new("slurmctld");
        ctld.arg("-D").arg("-f").arg(cluster.conf());
        cluster.daemon("slurmctld", ctld);
        let mut slurmd = Command::new("slurmd");
        slurmd.args(["-D", "-N", "omnifuzztest", "-f"]).arg(cluster.conf());
        cluster.daemon("slurmd", slurmd);
        // The node registers with the controller: only `sinfo` tells when it has.
        cluster.wait_until("the node is idle", || {
            cluster
                .client("sinfo")
                .args(["--noheader", "--format=%T"])
                .output()
                .is_ok_and(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).trim() == "idle")
        });
        cluster
    }

    /// The cluster's `slurm.conf`.
    pub fn conf(&self) -> PathBuf {
        self.dir.join("slurm.conf")
    }

    /// A client command (`sbatch`, `sinfo`, …) of this cluster, tagged as the test's.
    pub fn client(&self, program: &str) -> Command {
        let mut cmd = tagged(Command::new(program), &self.ns);
        cmd.env("SLURM_CONF", self.conf()).current_dir(&self.dir);
        cmd
    }

    /// Runs `cmd` (a client command, `sbatch --wait …` say) to its end, bounded (`secs`).
    pub fn wait_for(&self, cmd: &mut Command, secs: u64) -> Output {
        let mut child = KillOnDrop(cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap());
        let since = monotonic_ns();
        while child.0.try_wait().unwrap().is_none() {
            assert!(
                monotonic_ns() - since < secs * 1_000_000_000,
                "not ended within {secs} s: {cmd:?} (the cluster's logs are in {})",
                self.dir.display()
            );
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        let mut out = Output { status: child.0.wait().unwrap(), stdout: Vec::new(), stderr: Vec::new() };
        use std::io::Read;
        child.0.stdout.take().unwrap().read_to_end(&mut out.stdout).unwrap();
        child.0.stderr.take().unwrap().read_to_end(&mut out.stderr).unwrap();
        out
    }

    /// Each task of job `id` (one for a job that is not an array) as Slurm reports it:
    /// `[ArrayTaskId=…, JobState=…, ExitCode=…]` (the first `ArrayTaskId=N/A` if none).
    /// The controller keeps an ended job for `MinJobAge` (300 s).
    pub fn job_states(&self, id: &str) -> Vec<[String; 3]> {
        let out = self.client("scontrol").args(["show", "job", "--oneliner", id]).output().unwrap();
        let field = |line: &str, key: &str| {
            line.split_whitespace()
                .find(|f| f.starts_with(key))
                .map_or_else(|| format!("{key}N/A"), str::to_string)
        };
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter(|l| l.starts_with("JobId="))
            .map(|l| [field(l, "ArrayTaskId="), field(l, "JobState="), field(l, "ExitCode=")])
            .collect()
    }

    /// Starts a daemon in the foreground, its output in `<name>.log`.
    fn daemon(&mut self, name: &'static str, cmd: Command) {
        let log = std::fs::File::create(self.dir.join(format!("{name}.log"))).unwrap();
        let child = tagged(cmd, &self.ns)
            .env("SLURM_CONF", self.conf())
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        self.daemons.insert(0, (name, KillOnDrop(child)));
    }

    /// Polls `ready` (bounded, 60 s): a daemon's readiness is only seen by asking it.
    fn wait_until(&self, what: &str, mut ready: impl FnMut() -> bool) {
        let since = monotonic_ns();
        while !ready() {
            for (name, d) in &self.daemons {
                let pid = d.0.id();
                assert!(
                    super::alive(pid),
                    "{name} ended while waiting until {what}: {}",
                    std::fs::read_to_string(self.dir.join(format!("{name}.log"))).unwrap_or_default()
                );
            }
            assert!(
                monotonic_ns() - since < 60_000_000_000,
                "not within 60 s: {what} (logs in {})",
                self.dir.display()
            );
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // Jobs first (a failed test may leave one running), then the daemons, by pid.
        let _ = self.client("scancel").arg("--partition=all").status();
        for (_, d) in &mut self.daemons {
            if let Some(pid) = rustix::process::Pid::from_raw(d.0.id() as i32) {
                let _ = rustix::process::kill_process(pid, rustix::process::Signal::TERM);
            }
        }
        let since = monotonic_ns();
        for (_, d) in &mut self.daemons {
            while matches!(d.0.try_wait(), Ok(None)) && monotonic_ns() - since < 10_000_000_000 {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            // KillOnDrop kills what did not stop on SIGTERM.
        }
    }
}

fn set_mode(path: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

/// Two loopback ports free a moment ago (the daemons bind them next), held together while
/// chosen so they differ.
fn free_ports() -> [u16; 2] {
    let bind = || std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let (a, b) = (bind(), bind());
    [a.local_addr().unwrap().port(), b.local_addr().unwrap().port()]
}
