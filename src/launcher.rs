//! `omnifuzz run`: the three-process loop — start the plant, estimator and controller
//! binaries, wait for the run, stop them cleanly, and report like `sim` plus the timing.
//!
//! The children are the `omnifuzz-plant`, `omnifuzz-estimator` and `omnifuzz-controller`
//! binaries beside this executable (`cargo run` builds them). Each child's stderr goes to
//! `<out>/<role>.log`; if one fails to start or exits early, the others are stopped (by
//! pid) and the error names it and quotes its log. Ctrl-C (SIGINT) or SIGTERM stops the
//! run cleanly: the plant writes what it collected and every process releases its shared
//! memory.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use omnifuzz_common::latency::LatencyStats;
use omnifuzz_common::record::Outcome;
use omnifuzz_common::signals::Termination;
use omnifuzz_estimator::process::ReceiverReport;
use omnifuzz_plant::process::{HOPS, Mode, PlantReport, Timing};

use crate::sim::Summary;

/// Options of one loop run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub scenario: String,
    pub mode: Mode,
    pub rate: Option<f64>,
    pub duration: Option<f64>,
    pub out: Option<PathBuf>,
    pub seed: Option<u64>,
    pub namespace: Option<String>,
    pub plots: bool,
    pub placement: Placement,
    /// SIGKILLs to inject.
    pub kills: Vec<Kill>,
    /// Restart a process that dies.
    pub supervise: bool,
    /// A restarted plant starts from the last logged robot state (else from the start).
    pub resume: bool,
    /// Soak testing: SIGKILL a random process about every this many seconds (uniform in
    /// [½, 1½]× it), seeded by the scenario seed.
    pub chaos_s: Option<f64>,
    /// Real-time settings of the three processes.
    pub realtime: RealtimeOptions,
}

/// SCHED_FIFO, CPU pinning, memory locking and busy-polling for the three processes.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RealtimeOptions {
    /// SCHED_FIFO priority of every process's cycle loop.
    pub fifo: Option<u8>,
    /// CPUs the processes are confined to; overrides the placement.
    pub pin: Option<Vec<usize>>,
    /// Busy-poll instead of sleeping on events.
    pub spin: bool,
    /// Do not mlockall.
    pub no_mlock: bool,
}

/// The CPUs each process is confined to (None: anywhere), in [`ROLES`] order.
pub type CpuAssignment = [Option<Vec<usize>>; 3];

/// Decides where each process runs. Spinning processes get a CPU each when there are
/// enough; under SCHED_FIFO a spinning process sharing a CPU would starve the others, so
/// that is refused. Returns the assignment and warnings to print.
pub fn assign_cpus(
    placement: Placement,
    rt: &RealtimeOptions,
) -> anyhow::Result<(CpuAssignment, Vec<String>)> {
    use omnifuzz_common::realtime::{allowed_cpus, format_cpu_list};
    let allowed = allowed_cpus();
    let mut warnings = Vec::new();
    let set: Option<Vec<usize>> = match (&rt.pin, placement) {
        (Some(pin), _) => {
            if pin.is_empty() {
                bail!("--pin: the CPU list is empty");
            }
            if let Some(c) = pin.iter().find(|c| !allowed.is_empty() && !allowed.contains(c)) {
                bail!(
                    "--pin: CPU {c} is not available here (this process may use CPUs {})",
                    format_cpu_list(&allowed)
                );
            }
            Some(pin.clone())
        }
        (None, Placement::SameCore(asked)) => same_core_cpu(asked).map(|c| vec![c]),
        (None, Placement::Spread) => None,
    };
    if !rt.spin {
        return Ok((std::array::from_fn(|_| set.clone()), warnings));
    }
    let pool = set.clone().unwrap_or_else(|| allowed.clone());
    if pool.len() >= ROLES.len() {
        // One CPU each: plant first, then estimator, then controller.
        let cpu = |role: &str| {
            let i = match role {
                "plant" => 0,
                "estimator" => 1,
                _ => 2,
            };
            Some(vec![pool[i]])
        };
        return Ok((std::array::from_fn(|i| cpu(ROLES[i])), warnings));
    }
    if rt.fifo.is_some() {
        bail!(
            "--spin with --fifo needs a CPU for each of the three processes, but only CPUs {} are available: \
             a busy-polling SCHED_FIFO process never yields its CPU and would starve the others",
            format_cpu_list(&pool)
        );
    }
    warnings.push(format!(
        "--spin: three processes share CPUs {}; the spinning ones take CPU time from the others \
         (measure with it, do not deploy it)",
        format_cpu_list(&pool)
    ));
    Ok((std::array::from_fn(|_| set.clone()), warnings))
}

/// The restart rate limit: at most this many restarts of one process within the window,
/// and never two closer than the interval. A process that dies faster is given up on.
const MAX_RESTARTS: usize = 20;
const RESTART_WINDOW_S: f64 = 60.0;
const MIN_RESTART_INTERVAL_S: f64 = 0.5;

/// Records a restart at `t` if the rate limit allows it.
fn restart_allowed(history: &mut Vec<f64>, t: f64) -> bool {
    history.retain(|&r| t - r < RESTART_WINDOW_S);
    if history.len() >= MAX_RESTARTS || history.last().is_some_and(|&r| t - r < MIN_RESTART_INTERVAL_S) {
        return false;
    }
    history.push(t);
    true
}

/// A death, kill or restart seen by the supervisor.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FaultEvent {
    /// Seconds since the processes were started.
    pub t_s: f64,
    pub role: String,
    /// "killed" (injected), "died", "restarted".
    pub event: String,
    /// Signal or exit code, or the new pid.
    pub detail: String,
}

/// A stretch of consecutive cycles the loop spent outside normal operation.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DegradedStretch {
    pub first_cycle: u64,
    /// Cycles until the first normal one (the recovery time).
    pub cycles: u64,
    pub holding: u64,
    pub safe_stop: u64,
    pub coasting: u64,
    pub stopping: u64,
    /// False if the run ended before the loop was normal again.
    pub recovered: bool,
}

/// The `faults` object of `summary.json`.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Faults {
    pub events: Vec<FaultEvent>,
    pub stretches: Vec<DegradedStretch>,
    pub holding_cycles: u64,
    pub safe_stop_cycles: u64,
    pub coasting_cycles: u64,
    pub stopping_cycles: u64,
}

/// Finds the degraded stretches of a run's rows (isolated single misses included).
pub fn degraded_stretches(rows: &[omnifuzz_common::record::CycleRow]) -> Vec<DegradedStretch> {
    use omnifuzz_common::record::{CONTROLLER_COASTING, CONTROLLER_STOPPING, PLANT_HOLDING, PLANT_SAFE_STOP};
    let mut out: Vec<DegradedStretch> = Vec::new();
    let mut cur: Option<DegradedStretch> = None;
    for r in rows {
        // Overrun cycles are the OS's late wake-ups, counted on their own, not a fault.
        let bad = (r.plant_mode != 0 && r.plant_mode != omnifuzz_common::record::PLANT_OVERRUN)
            || r.controller_mode != 0;
        match (&mut cur, bad) {
            (None, true) => {
                cur = Some(DegradedStretch {
                    first_cycle: r.cycle,
                    cycles: 0,
                    holding: 0,
                    safe_stop: 0,
                    coasting: 0,
                    stopping: 0,
                    recovered: false,
                })
            }
            (Some(c), false) => {
                c.recovered = true;
                out.push(cur.take().expect("present"));
                continue;
            }
            _ => {}
        }
        if let Some(c) = &mut cur {
            c.cycles += 1;
            c.holding += (r.plant_mode == PLANT_HOLDING) as u64;
            c.safe_stop += (r.plant_mode == PLANT_SAFE_STOP) as u64;
            c.coasting += (r.controller_mode == CONTROLLER_COASTING) as u64;
            c.stopping += (r.controller_mode == CONTROLLER_STOPPING) as u64;
        }
    }
    out.extend(cur);
    out
}

/// A scripted fault: SIGKILL `role` this many seconds after the loop starts.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Kill {
    pub role: String,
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
            if !ROLES.contains(&role) {
                bail!("--kill '{p}': process must be one of {}", ROLES.join(", "));
            }
            let at_s: f64 =
                at.parse().map_err(|_| anyhow::anyhow!("--kill '{p}': '{at}' is not a number of seconds"))?;
            if !(at_s >= 0.0 && at_s.is_finite()) {
                bail!("--kill '{p}': the time must be a non-negative number of seconds");
            }
            Ok(Kill { role: role.to_string(), at_s })
        })
        .collect()
}

/// Where the three processes run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Placement {
    /// All three pinned to one CPU (this one, or the last the launcher may use). The loop
    /// is a chain — only one process works at a time — and on these VMs waking a process
    /// on another vCPU costs tens of µs against ~1 µs on the same one: measured, one core
    /// halves the loop latency (see the README).
    SameCore(Option<usize>),
    /// Left to the scheduler.
    Spread,
}

/// The CPU a same-core placement uses: the one asked for, else the highest the launcher
/// may run on.
fn same_core_cpu(asked: Option<usize>) -> Option<usize> {
    if asked.is_some() {
        return asked;
    }
    let set = rustix::thread::sched_getaffinity(None).ok()?;
    (0..rustix::thread::CpuSet::MAX_CPU).rev().find(|&c| set.is_set(c))
}

/// `summary.json` of a loop run: the simulation summary plus the timing.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LoopSummary {
    #[serde(flatten)]
    pub sim: Summary,
    pub mode: Mode,
    pub namespace: String,
    pub placement: Placement,
    pub ticks: u64,
    pub elapsed_s: f64,
    pub deadline_misses: u64,
    pub late_commands: u64,
    /// Ticks the OS woke a period or more late, and the periods skipped after them.
    pub tick_overruns: u64,
    pub skipped_periods: u64,
    pub holding_cycles: u64,
    pub safe_stop_cycles: u64,
    pub safe_stops: u64,
    /// SIGKILLs the launcher injected (`--kill`): process and time after start, s.
    pub kills: Vec<Kill>,
    pub faults: Faults,
    pub rejected_messages: u64,
    pub dropped_log_records: u64,
    pub timing: Timing,
    pub estimator_compute: LatencyStats,
    pub controller_compute: LatencyStats,
    /// Per process: where it ran, what the OS granted, what it cost.
    pub processes: Processes,
    /// Where the results were written.
    #[serde(skip)]
    pub out_dir: PathBuf,
}

/// One process's real-time status and resource usage.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct ProcessInfo {
    /// The CPUs it was confined to ("" if anywhere).
    pub cpus: String,
    pub realtime: omnifuzz_common::realtime::RealtimeStatus,
    pub usage: omnifuzz_common::rusage::ProcessUsage,
}

impl ProcessInfo {
    /// The CPUs it actually ran on, noting a pin the OS refused ("1", "any", "0-1 (asked 1)").
    pub fn cpus_ran(&self) -> String {
        let ran = omnifuzz_common::realtime::format_cpu_list(&self.realtime.cpus);
        match (self.cpus.is_empty(), ran.is_empty()) {
            (true, _) => "any".into(),
            (false, true) => self.cpus.clone(),
            (false, false) if ran == self.cpus => ran,
            (false, false) => format!("{ran} (asked {})", self.cpus),
        }
    }
}

/// The `processes` object of `summary.json` (the last incarnation of each).
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct Processes {
    pub plant: ProcessInfo,
    pub estimator: ProcessInfo,
    pub controller: ProcessInfo,
}

pub const ROLES: [&str; 3] = ["estimator", "controller", "plant"];

fn binary(role: &str) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot find the running executable")?;
    let dir = exe.parent().context("executable has no directory")?;
    let p = dir.join(format!("omnifuzz-{role}"));
    if !p.is_file() {
        bail!(
            "{} not found: build all binaries with `cargo build --release` (or use `cargo run --release -- run`)",
            p.display()
        );
    }
    Ok(p)
}

/// The last `lines` lines of a child's log, without iceoryx2's config-file notice.
pub(crate) fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let v: Vec<&str> = text.lines().filter(|l| !l.contains("No config file was loaded")).collect();
    v[v.len().saturating_sub(lines)..].join("\n")
}

/// Prints "N s…" every 10 s of a long wait, so a user sees the run is alive.
pub(crate) struct Progress {
    started: Instant,
    last: u64,
    indent: &'static str,
}

impl Progress {
    pub(crate) fn new(indent: &'static str) -> Progress {
        Progress { started: Instant::now(), last: 0, indent }
    }

    pub(crate) fn tick(&mut self) {
        let secs = self.started.elapsed().as_secs();
        if secs >= self.last + 10 {
            self.last = secs;
            if secs > 0 {
                eprintln!("{}{secs} s…", self.indent);
            }
        }
    }
}

fn signal(child: &Child, sig: rustix::process::Signal) {
    if let Some(pid) = rustix::process::Pid::from_raw(child.id() as i32) {
        let _ = rustix::process::kill_process(pid, sig);
    }
}

fn describe(status: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (_, Some(s)) => format!("signal {s}"),
        _ => "unknown status".into(),
    }
}

/// "all on CPU 1", "plant on 0, estimator on 1, …", or "placement left to the OS".
pub fn describe_cpus(cpus: &CpuAssignment) -> String {
    use omnifuzz_common::realtime::format_cpu_list;
    match cpus {
        [None, None, None] => "placement left to the OS".into(),
        [Some(a), Some(b), Some(c)] if a == b && b == c => {
            format!("all on CPU{} {}", if a.len() > 1 { "s" } else { "" }, format_cpu_list(a))
        }
        _ => ROLES
            .iter()
            .zip(cpus)
            .map(|(r, c)| match c {
                Some(c) => format!("{r} on CPU {}", format_cpu_list(c)),
                None => format!("{r} anywhere"),
            })
            .collect::<Vec<_>>()
            .join(", "),
    }
}

/// Runs the loop and writes the results; returns the summary.
pub fn run(o: &RunOptions) -> anyhow::Result<LoopSummary> {
    let scenario_path = crate::sim::locate(&o.scenario)?;
    let scenario_path = std::fs::canonicalize(&scenario_path).unwrap_or(scenario_path);
    let mut s =
        crate::cli::load_scenario(scenario_path.to_str().context("scenario path is not UTF-8")?, o.seed)?;
    if let Some(r) = o.rate {
        if !(1.0..=100_000.0).contains(&r) {
            bail!("--rate {r}: must be between 1 and 100000 Hz");
        }
        s.rate_hz = r;
    }
    let mode_name = match o.mode {
        Mode::Realtime => "realtime",
        Mode::Lockstep => "lockstep",
    };
    let out = o.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{mode_name}", s.name)));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let namespace = o.namespace.clone().unwrap_or_else(|| format!("omnifuzz-{}", std::process::id()));
    omnifuzz_common::ipc::check_namespace(&namespace)?;
    let stop = Termination::install()?;

    let common: Vec<String> = vec![
        "--scenario".into(),
        scenario_path.display().to_string(),
        "--namespace".into(),
        namespace.clone(),
        "--seed".into(),
        s.seed.to_string(),
        "--rate".into(),
        s.rate_hz.to_string(),
    ];
    let (cpus, warnings) = assign_cpus(o.placement, &o.realtime)?;
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    let cpus_of = |role: &str| cpus[ROLES.iter().position(|r| *r == role).expect("a role")].clone();
    let mut children: Vec<(&str, Child)> = Vec::new();
    let stop_all = |children: &mut Vec<(&str, Child)>| {
        for (_, c) in children.iter() {
            signal(c, rustix::process::Signal::TERM);
        }
        let t = Instant::now();
        for (_, c) in children.iter_mut() {
            while matches!(c.try_wait(), Ok(None)) && t.elapsed() < Duration::from_secs(3) {
                std::thread::sleep(Duration::from_millis(10));
            }
            if matches!(c.try_wait(), Ok(None)) {
                let _ = c.kill();
            }
            let _ = c.wait();
        }
    };
    let spawn = |role: &str, append: bool| -> anyhow::Result<Child> {
        // A restarted plant continues the log where the dead one stopped.
        let restart_plant = role == "plant" && append;
        let log = out.join(format!("{role}.log"));
        let log_file = std::fs::OpenOptions::new()
            .create(true)
            .append(append)
            .write(true)
            .truncate(!append)
            .open(&log)
            .with_context(|| format!("cannot create {}", log.display()))?;
        let mut args = common.clone();
        let rt = &o.realtime;
        if let Some(c) = cpus_of(role) {
            args.extend(["--pin".into(), omnifuzz_common::realtime::format_cpu_list(&c)]);
        }
        if let Some(p) = rt.fifo {
            args.extend(["--fifo".into(), p.to_string()]);
        }
        if rt.no_mlock {
            args.push("--no-mlock".into());
        }
        if rt.spin {
            args.push("--spin".into());
        }
        if role == "plant" {
            args.extend(["--mode".into(), mode_name.into(), "--out".into(), out.display().to_string()]);
            if let Some(d) = o.duration {
                args.extend(["--duration".into(), d.to_string()]);
            }
            if restart_plant {
                args.push("--continue".into());
                if o.resume {
                    args.push("--resume".into());
                }
            }
        } else {
            args.extend(["--report".into(), out.join(format!("{role}.json")).display().to_string()]);
        }
        let bin = binary(role)?;
        let c = Command::new(&bin)
            .args(&args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log_file)
            .spawn()
            .with_context(|| format!("cannot start {}", bin.display()))?;
        Ok(c)
    };
    for role in ROLES {
        match spawn(role, false) {
            Ok(c) => children.push((role, c)),
            Err(e) => {
                stop_all(&mut children);
                return Err(e);
            }
        }
    }
    eprintln!(
        "running {} ({mode_name}, {} Hz, {}) in namespace '{namespace}': plant pid {}, estimator {}, controller {}",
        s.name,
        s.rate_hz,
        describe_cpus(&cpus),
        children[2].1.id(),
        children[0].1.id(),
        children[1].1.id()
    );

    // Wait for the plant; a receiver that exits first is a failure (unless we killed it).
    let started = Instant::now();
    let mut pending_kills = o.kills.clone();
    // Chaos: a small deterministic generator (splitmix64) seeded by the scenario seed.
    let mut chaos_state = s.seed ^ 0x9e37_79b9_7f4a_7c15;
    let mut chaos_next = || {
        chaos_state = chaos_state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = chaos_state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        (z ^ (z >> 31)) as f64 / u64::MAX as f64
    };
    let mut chaos_at = o.chaos_s.map(|m| m * (0.5 + chaos_next()));
    pending_kills.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
    let mut done_kills = Vec::new();
    let mut killed: Vec<&str> = Vec::new();
    let mut faults: Vec<FaultEvent> = Vec::new();
    let mut restarts: std::collections::HashMap<&str, Vec<f64>> = std::collections::HashMap::new();
    let mut progress = Progress::new("  ");
    let mut forwarded = false;
    let plant_status = loop {
        if let Some(st) = children[2].1.try_wait()? {
            if st.success() || !o.supervise || stop.requested() {
                break st;
            }
            let t = started.elapsed().as_secs_f64();
            faults.push(FaultEvent {
                t_s: t,
                role: "plant".into(),
                event: "died".into(),
                detail: describe(&st),
            });
            if !restart_allowed(restarts.entry("plant").or_default(), t) {
                stop_all(&mut children);
                bail!(
                    "the plant keeps dying (restart limit: {MAX_RESTARTS} per {RESTART_WINDOW_S} s): giving up"
                );
            }
            match spawn("plant", true) {
                Ok(c) => {
                    eprintln!("  restarted the plant (pid {}) at {t:.2} s", c.id());
                    faults.push(FaultEvent {
                        t_s: started.elapsed().as_secs_f64(),
                        role: "plant".into(),
                        event: "restarted".into(),
                        detail: format!("pid {}", c.id()),
                    });
                    children[2].1 = c;
                }
                Err(e) => {
                    stop_all(&mut children);
                    return Err(e.context("restarting the plant"));
                }
            }
            continue;
        }
        if let (Some(at), Some(mean)) = (chaos_at, o.chaos_s)
            && started.elapsed().as_secs_f64() >= at
        {
            let role = ROLES[((chaos_next() * 3.0) as usize).min(2)];
            pending_kills.insert(0, Kill { role: role.to_string(), at_s: at });
            chaos_at = Some(at + mean * (0.5 + chaos_next()));
        }
        while let Some(k) = pending_kills.first() {
            if started.elapsed().as_secs_f64() < k.at_s {
                break;
            }
            let k = pending_kills.remove(0);
            killed.retain(|r| *r != k.role);
            if let Some((role, c)) = children.iter().find(|(r, _)| *r == k.role) {
                signal(c, rustix::process::Signal::KILL);
                let t = started.elapsed().as_secs_f64();
                eprintln!("  killed the {role} (pid {}) at {t:.2} s", c.id());
                faults.push(FaultEvent {
                    t_s: t,
                    role: role.to_string(),
                    event: "killed".into(),
                    detail: "SIGKILL".into(),
                });
                killed.push(role);
            }
            done_kills.push(k);
        }
        for i in 0..2 {
            let role = children[i].0;
            let Some(st) = children[i].1.try_wait()? else { continue };
            // A clean exit is a receiver that saw the end-of-run frame.
            if st.success() {
                continue;
            }
            let t = started.elapsed().as_secs_f64();
            if o.supervise && !stop.requested() {
                faults.push(FaultEvent {
                    t_s: t,
                    role: role.into(),
                    event: "died".into(),
                    detail: describe(&st),
                });
                if !restart_allowed(restarts.entry(role).or_default(), t) {
                    stop_all(&mut children);
                    bail!(
                        "the {role} keeps dying (restart limit: {MAX_RESTARTS} per {RESTART_WINDOW_S} s): giving up"
                    );
                }
                match spawn(role, true) {
                    Ok(c) => {
                        eprintln!("  restarted the {role} (pid {}) at {t:.2} s", c.id());
                        faults.push(FaultEvent {
                            t_s: started.elapsed().as_secs_f64(),
                            role: role.into(),
                            event: "restarted".into(),
                            detail: format!("pid {}", c.id()),
                        });
                        children[i].1 = c;
                    }
                    Err(e) => {
                        stop_all(&mut children);
                        return Err(e.context(format!("restarting the {role}")));
                    }
                }
            } else if !killed.contains(&role) {
                stop_all(&mut children);
                bail!(
                    "the {role} exited early ({}); its log ({}):\n{}",
                    describe(&st),
                    out.join(format!("{role}.log")).display(),
                    tail(&out.join(format!("{role}.log")), 15)
                );
            }
        }
        if stop.requested() && !forwarded {
            // Children of a terminal got the same SIGINT; others need it forwarded.
            for (_, c) in &children {
                signal(c, rustix::process::Signal::INT);
            }
            forwarded = true;
        }
        progress.tick();
        // The launcher is off the loop's path: a coarse poll of its children is enough.
        std::thread::sleep(Duration::from_millis(20));
    };
    // The receivers exit on the plant's end-of-run frame; give them a moment.
    let t = Instant::now();
    for (_, child) in children.iter_mut().take(2) {
        while matches!(child.try_wait(), Ok(None)) && t.elapsed() < Duration::from_secs(3) {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    stop_all(&mut children);
    // Every child is reaped now, so what a killed one left in shared memory can go.
    omnifuzz_common::ipc::cleanup_dead_nodes();
    if !plant_status.success() {
        bail!(
            "the plant failed ({}); its log ({}):\n{}",
            describe(&plant_status),
            out.join("plant.log").display(),
            tail(&out.join("plant.log"), 15)
        );
    }

    let report: PlantReport = serde_json::from_str(
        &std::fs::read_to_string(out.join("timing.json")).context("the plant wrote no timing.json")?,
    )?;
    let rows = crate::output::read_trajectory(&out.join("trajectory.csv"))?;
    let receiver = |role: &str| -> ReceiverReport {
        std::fs::read_to_string(out.join(format!("{role}.json")))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default()
    };
    let (est, ctl) = (receiver("estimator"), receiver("controller"));
    let info = |role: &str, realtime: &omnifuzz_common::realtime::RealtimeStatus, usage| ProcessInfo {
        cpus: cpus_of(role).map(|c| omnifuzz_common::realtime::format_cpu_list(&c)).unwrap_or_default(),
        realtime: realtime.clone(),
        usage,
    };
    let processes = Processes {
        plant: info("plant", &report.realtime, report.usage),
        estimator: info("estimator", &est.realtime, est.usage),
        controller: info("controller", &ctl.realtime, ctl.usage),
    };
    let fis = [s.resolve(&s.controller.force_fis), s.resolve(&s.controller.angle_fis)];
    let gated = rows.iter().filter(|r| !r.missed && !r.fused && r.nis.is_finite()).count() as u64;
    let sim = crate::sim::summarize(&s, &rows, report.outcome, &fis, gated);
    let summary = LoopSummary {
        sim,
        mode: report.mode,
        namespace,
        placement: o.placement,
        ticks: report.ticks,
        elapsed_s: report.elapsed_s,
        // From the log, so a run with plant restarts counts every incarnation (timing.json
        // is the last plant's alone).
        deadline_misses: rows.iter().filter(|r| r.missed).count() as u64,
        late_commands: report.late_commands,
        tick_overruns: rows
            .windows(2)
            .filter(|w| {
                w[0].plant_mode != omnifuzz_common::record::PLANT_OVERRUN
                    && w[1].plant_mode == omnifuzz_common::record::PLANT_OVERRUN
            })
            .count() as u64,
        skipped_periods: rows
            .iter()
            .filter(|r| r.plant_mode == omnifuzz_common::record::PLANT_OVERRUN)
            .count() as u64,
        holding_cycles: rows.iter().filter(|r| r.plant_mode == omnifuzz_common::record::PLANT_HOLDING).count()
            as u64,
        safe_stop_cycles: rows
            .iter()
            .filter(|r| r.plant_mode == omnifuzz_common::record::PLANT_SAFE_STOP)
            .count() as u64,
        safe_stops: rows
            .windows(2)
            .filter(|w| {
                w[0].plant_mode != omnifuzz_common::record::PLANT_SAFE_STOP
                    && w[1].plant_mode == omnifuzz_common::record::PLANT_SAFE_STOP
            })
            .count() as u64,
        kills: done_kills,
        faults: {
            let stretches = degraded_stretches(&rows);
            let sum = |f: fn(&DegradedStretch) -> u64| stretches.iter().map(f).sum();
            Faults {
                holding_cycles: sum(|d| d.holding),
                safe_stop_cycles: sum(|d| d.safe_stop),
                coasting_cycles: sum(|d| d.coasting),
                stopping_cycles: sum(|d| d.stopping),
                // Isolated deadline misses (a stretch of one or two cycles) are counted above, not listed.
                stretches: stretches.into_iter().filter(|d| d.cycles > 2 || !d.recovered).collect(),
                events: faults,
            }
        },
        rejected_messages: report.rejected_messages + est.rejected + ctl.rejected,
        dropped_log_records: report.dropped_log_records,
        timing: report.timing,
        estimator_compute: report.estimator_compute,
        controller_compute: report.controller_compute,
        processes,
        out_dir: out.clone(),
    };
    crate::output::write_summary(&summary, &out.join("summary.json"))?;
    if o.plots && !rows.is_empty() {
        crate::plot::run::plot_run(&s, &rows, report.outcome, &out)?;
        crate::plot::latency::plot_latency(&out, &s.name, mode_name)?;
    }
    Ok(summary)
}

/// Prints a run's results (what `omnifuzz run` shows).
pub fn print_report(x: &LoopSummary) {
    let out = &x.out_dir;
    let s = &x.sim;
    println!("{}: {}", s.scenario, s.outcome.name());
    match s.time_to_goal_s {
        Some(t) => println!("  time to goal      {t:.3} s"),
        None => println!("  ran for           {:.3} s", s.duration_s),
    }
    println!("  min clearance     {:.3} m (t = {:.2} s)", s.min_clearance_m, s.min_clearance_t_s);
    println!("  EKF position RMSE {:.4} m", s.ekf_rmse_m);
    println!(
        "  {:?} at {} Hz: {} ticks in {:.3} s ({:.0} cycles/s)",
        x.mode,
        s.rate_hz,
        x.ticks,
        x.elapsed_s,
        x.ticks as f64 / x.elapsed_s.max(1e-9)
    );
    let miss_rate = x.deadline_misses as f64 / x.ticks.max(1) as f64 * 100.0;
    println!(
        "  deadline misses   {} ({miss_rate:.3}%), late commands {}",
        x.deadline_misses, x.late_commands
    );
    println!(
        "  tick overruns     {} (woken a period or more late; {} periods skipped)",
        x.tick_overruns, x.skipped_periods
    );
    println!("  rejected messages {}, dropped log records {}", x.rejected_messages, x.dropped_log_records);
    let p = &x.processes;
    for (role, info) in [("plant", &p.plant), ("estimator", &p.estimator), ("controller", &p.controller)] {
        let rt = &info.realtime;
        let w = &info.usage.window;
        println!(
            "  {role:<10} CPUs {:<4} SCHED_FIFO {}, mlockall {}; over its loop {:.3} s CPU, {} minor / {} major faults",
            info.cpus_ran(),
            rt.fifo.describe(),
            rt.mlockall.describe(),
            w.cpu_s(),
            w.minor_faults,
            w.major_faults
        );
    }
    for e in &x.faults.events {
        println!("  fault: {:>7.2} s  {:<10} {:<9} {}", e.t_s, e.role, e.event, e.detail);
    }
    for d in &x.faults.stretches {
        println!(
            "  degraded from cycle {}: {} cycles ({} holding, {} safe stop, {} coasting, {} stopping){}",
            d.first_cycle,
            d.cycles,
            d.holding,
            d.safe_stop,
            d.coasting,
            d.stopping,
            if d.recovered { ", then normal again" } else { ", not recovered by the end" }
        );
    }
    if x.holding_cycles + x.safe_stop_cycles > 0 || !x.kills.is_empty() {
        println!(
            "  faults: {} kill(s); held the last command {} cycles; safe stop {} time(s), {} cycles",
            x.kills.len(),
            x.holding_cycles,
            x.safe_stops,
            x.safe_stop_cycles
        );
    }
    println!("  latency (µs)           p50      p90      p99    p99.9      max  samples");
    let t = &x.timing;
    for (name, v) in [
        ("estimator hop", t.estimator_hop),
        ("controller hop", t.controller_hop),
        ("return hop", t.return_hop),
        ("whole loop", t.whole_loop),
        ("tick lateness", t.tick_lateness),
    ] {
        let us = |n: u64| n as f64 / 1000.0;
        println!(
            "  {name:<16} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8}",
            us(v.p50_ns),
            us(v.p90_ns),
            us(v.p99_ns),
            us(v.p999_ns),
            us(v.max_ns),
            v.samples
        );
    }
    println!("  wrote {} (summary.json, trajectory.csv, latency-*.hgrm, plots)", out.display());
    let _ = HOPS;
}

/// Whether a run reached its target (for tests and scripts).
pub fn reached(x: &LoopSummary) -> bool {
    x.sim.outcome == Outcome::Reached
}
