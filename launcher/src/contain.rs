//! Containment: everything a command starts lives in a tree it can end whole.
//!
//! A process the launcher (or `bench`, or a conformance battery through the launcher)
//! starts is a *tree*: the process it spawned, and whatever that forks — a wrapper script's
//! children, a candidate's helpers, a daemon it meant to leave behind. Stopping only the
//! spawned pid leaves the rest running. So every spawn here:
//!
//! - leads a **process group of its own** (`setpgid(0, 0)`), so one signal reaches every
//!   process of the tree that did not leave it;
//! - carries a **mark** in its environment ([`MARK`]), inherited by everything it starts,
//!   which finds the processes that did leave the group (`setsid`, a double fork);
//! - has this process as its **subreaper** (`PR_SET_CHILD_SUBREAPER`), so a grandchild
//!   whose parent dies comes back to us and is reaped, not adopted by init.
//!
//! Ending a tree ([`end_tree`]) SIGKILLs every process that is in its group, carries its mark, or descends
//! from one that does, until none is left, reaping those that became our children. Which
//! processes belong to a tree is a pure function of a snapshot of `/proc` ([`members`]),
//! so the rule is unit-tested on made-up process tables.
//!
//! What it does not catch (docs/protocol.md says so): a process that leaves the group
//! *and* clears its environment *and* outlives every member it descended from. Only a
//! cgroup would; omnifuzz does not create one (on cgroup-v1 machines, such as the one it
//! is developed on, a writable hierarchy is rarely available).
//!
//! ```no_run
//! use omnifuzz_launcher::contain;
//! let mut child = contain::spawn(std::process::Command::new("sh").args(["-c", "sleep 60 & sleep 60"]))?;
//! contain::signal_tree(child.id(), rustix::process::Signal::TERM);
//! let _ = child.wait();
//! contain::end_tree(child.id()); // the backgrounded `sleep` too
//! # Ok::<(), std::io::Error>(())
//! ```

use std::collections::{BTreeMap, HashSet};
use std::os::unix::process::CommandExt;
use std::process::{Child, Command};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use rustix::process::{Pid, Signal};

/// The environment variable that marks a tree's processes: a `:`-separated list of marks,
/// one per containment the process is nested in (a conformance battery started by a
/// launcher started by a test…), each `<containment>/<tree>`.
pub const MARK: &str = "OMNIFUZZ_CONTAINED";

/// How long ending a tree keeps killing before it gives up on a process that will not die
/// (one in uninterruptible sleep).
const END_LIMIT: Duration = Duration::from_secs(5);

/// One process of a snapshot of `/proc`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Proc {
    /// Its pid.
    pub pid: u32,
    /// Its parent's pid.
    pub ppid: u32,
    /// Its process group.
    pub pgid: u32,
    /// Exited, not yet reaped.
    pub zombie: bool,
    /// When it started (clock ticks since boot): with the pid, who it is.
    pub start: u64,
    /// The marks in its environment ([`MARK`]).
    pub marks: Vec<String>,
}

/// The processes of `procs` that belong to the tree marked `mark` whose spawned process
/// (and group leader) is `leader`: those in its group, those carrying its mark (or, when
/// `mark` ends with `/`, any mark that starts with it), and every descendant of one.
pub fn members(procs: &[Proc], mark: &str, leader: Option<u32>) -> Vec<u32> {
    let carries = |p: &Proc| {
        !mark.is_empty()
            && p.marks.iter().any(|m| if mark.ends_with('/') { m.starts_with(mark) } else { m == mark })
    };
    // By group, not by the leader's pid: once the leader is reaped its pid may be another
    // process's, but a group id is not reused while a member is left.
    let mut found: HashSet<u32> =
        procs.iter().filter(|p| Some(p.pgid) == leader || carries(p)).map(|p| p.pid).collect();
    // Descendants, to a fixed point: a process table is small and this runs only to stop.
    loop {
        let before = found.len();
        for p in procs {
            if found.contains(&p.ppid) {
                found.insert(p.pid);
            }
        }
        if found.len() == before {
            break;
        }
    }
    let mut v: Vec<u32> = found.into_iter().collect();
    v.sort_unstable();
    v
}

/// The machine's processes now (those that vanish while being read are left out).
pub fn snapshot() -> Vec<Proc> {
    let Ok(dir) = std::fs::read_dir("/proc") else { return Vec::new() };
    dir.filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok()).filter_map(read_proc).collect()
}

/// A process's start time (clock ticks since boot): with its pid, who it is — a later
/// process given the same pid starts later. `None` if it is gone.
pub fn start_time(pid: u32) -> Option<u64> {
    read_proc(pid).map(|p| p.start)
}

/// One process's entry, from `/proc/<pid>/stat` and `/proc/<pid>/environ`.
fn read_proc(pid: u32) -> Option<Proc> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (in parentheses) may hold spaces: the fields follow its last `)`.
    let mut f = stat.rsplit_once(')')?.1.split_whitespace();
    let zombie = f.next()? == "Z";
    let ppid = f.next()?.parse().ok()?;
    let pgid = f.next()?.parse().ok()?;
    // Field 22, `starttime`: the 19th after the group.
    let start = f.nth(16)?.parse().ok()?;
    let environ = std::fs::read(format!("/proc/{pid}/environ")).unwrap_or_default();
    let marks = environ
        .split(|&b| b == 0)
        .find_map(|kv| kv.strip_prefix(MARK.as_bytes())?.strip_prefix(b"="))
        .map(|v| String::from_utf8_lossy(v).split(':').filter(|m| !m.is_empty()).map(str::to_owned).collect())
        .unwrap_or_default();
    Some(Proc { pid, ppid, pgid, zombie, start, marks })
}

/// Spawned process (group leader) → its tree's mark, for every tree of this process.
static TREES: Mutex<BTreeMap<u32, String>> = Mutex::new(BTreeMap::new());

fn trees() -> std::sync::MutexGuard<'static, BTreeMap<u32, String>> {
    TREES.lock().unwrap_or_else(|p| p.into_inner())
}

/// Spawns `cmd` as a tree: a process group of its own, its mark in its environment (after
/// the marks this process carries), this process its subreaper. Whoever holds the `Child`
/// ends the tree with [`end_tree`] once it has reaped it.
pub fn spawn(cmd: &mut Command) -> std::io::Result<Child> {
    static SUBREAPER: std::sync::Once = std::sync::Once::new();
    SUBREAPER.call_once(|| {
        // Refused only by a kernel older than 3.4; trees are still ended by group and mark,
        // just not an orphan that left both.
        if let Err(e) = rustix::process::set_child_subreaper(Some(rustix::process::getpid())) {
            tracing::warn!("cannot become the subreaper of the processes this starts: {e}");
        }
    });
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let mark = format!("{}/{}", std::process::id(), NEXT.fetch_add(1, Ordering::Relaxed));
    let marks = match std::env::var(MARK) {
        Ok(outer) if !outer.is_empty() => format!("{outer}:{mark}"),
        _ => mark.clone(),
    };
    let child = cmd.process_group(0).env(MARK, marks).spawn()?;
    trees().insert(child.id(), mark);
    Ok(child)
}

/// Sends `sig` to the tree `leader` leads: its process group, which outlives the leader
/// while a member is left — and whose id the kernel gives no new process meanwhile, so a
/// reaped leader's reused pid is never signalled by it. (Nothing is sent once the group is
/// empty: never `kill(leader)`, which after the reaping could be anyone's.)
pub fn signal_tree(leader: u32, sig: Signal) {
    if let Some(pid) = Pid::from_raw(leader as i32) {
        let _ = rustix::process::kill_process_group(pid, sig);
    }
}

/// Ends the tree `leader` was spawned as (see the module's doc): returns how many of its
/// processes it killed. Call it once the leader's `Child` was reaped, or to kill the
/// leader too; the leader itself is never reaped here — its `Child` does that.
pub fn end_tree(leader: u32) -> usize {
    let mark = trees().remove(&leader);
    signal_tree(leader, Signal::KILL);
    match mark {
        Some(mark) => end(&mark, leader),
        // Not spawned here: its group and descendants only.
        None => end("", leader),
    }
}

/// SIGKILLs the members of a tree until none is alive (bounded), reaping the zombies that
/// are our children, except the leader (its `Child` reaps it).
fn end(mark: &str, leader: u32) -> usize {
    let me = std::process::id();
    let started = Instant::now();
    let mut killed = HashSet::new();
    loop {
        let procs = snapshot();
        let of_tree = members(&procs, mark, Some(leader));
        let mut alive = 0;
        // A zombie's environment is gone: one killed in an earlier round is still ours.
        let ours: Vec<&Proc> = procs
            .iter()
            .filter(|p| {
                p.pid != me && (of_tree.binary_search(&p.pid).is_ok() || killed.contains(&(p.pid, p.start)))
            })
            .collect();
        for p in ours {
            if p.zombie {
                if p.ppid == me && p.pid != leader {
                    let _ = rustix::process::waitpid(
                        Pid::from_raw(p.pid as i32),
                        rustix::process::WaitOptions::NOHANG,
                    );
                }
            } else {
                alive += 1;
                killed.insert((p.pid, p.start));
                if let Some(pid) = Pid::from_raw(p.pid as i32) {
                    let _ = rustix::process::kill_process(pid, Signal::KILL);
                }
            }
        }
        if alive == 0 || started.elapsed() > END_LIMIT {
            return killed.len();
        }
        // Off any measured path: a killed process takes a moment to become a zombie.
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(pid: u32, ppid: u32, pgid: u32, marks: &[&str]) -> Proc {
        Proc {
            pid,
            ppid,
            pgid,
            zombie: false,
            start: 0,
            marks: marks.iter().map(|m| m.to_string()).collect(),
        }
    }

    #[test]
    fn a_tree_is_its_group_its_mark_and_their_descendants() {
        let procs = [
            p(1, 0, 1, &[]),
            p(100, 1, 100, &[]),             // the launcher
            p(200, 100, 200, &["9.0/0"]),    // a spawned role, leader of group 200
            p(201, 200, 200, &[]),           // its child, environment cleared, same group
            p(202, 1, 202, &["9.0/0"]),      // a daemon: own session, adopted by init, marked
            p(203, 202, 203, &[]),           // the daemon's child, unmarked, own group
            p(300, 100, 300, &["9.0/1"]),    // another role's tree
            p(301, 1, 301, &["x", "9.0/1"]), // nested in another containment
            p(400, 1, 400, &["9.01/0"]),     // another containment whose id merely shares a prefix
        ];
        assert_eq!(members(&procs, "9.0/0", Some(200)), vec![200, 201, 202, 203]);
        assert_eq!(members(&procs, "9.0/1", Some(300)), vec![300, 301]);
        assert_eq!(members(&procs, "9.0/", None), vec![200, 201, 202, 203, 300, 301]);
        assert!(members(&procs, "9.0/7", Some(999)).is_empty(), "a tree that left nothing");
    }

    #[test]
    fn the_proc_entry_of_this_process_is_read() {
        let me = read_proc(std::process::id()).unwrap();
        assert_eq!(me.pid, std::process::id());
        assert!(!me.zombie);
        assert_eq!(me.ppid, rustix::process::getppid().map_or(0, |p| p.as_raw_nonzero().get() as u32));
    }

    #[test]
    fn ending_a_tree_ends_a_grandchild_that_ignores_sigterm_and_left_the_group() {
        let dir = std::env::temp_dir().join(format!("omnifuzz-contain-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let pidfile = dir.join("grandchild.pid");
        // The grandchild leaves the process group (setsid) and ignores SIGTERM; its parent
        // writes its pid and exits, so it is reparented (to us, the subreaper).
        let script = format!(
            "setsid sh -c 'trap \"\" TERM; echo $$ > {p}.tmp; mv {p}.tmp {p}; exec sleep 120' & wait_for() {{ while [ ! -e {p} ]; do sleep 0.01; done; }}; wait_for",
            p = pidfile.display()
        );
        let mut child = spawn(Command::new("sh").args(["-c", &script])).unwrap();
        assert!(child.wait().unwrap().success());
        let grandchild: u32 = std::fs::read_to_string(&pidfile).unwrap().trim().parse().unwrap();
        let alive = |pid: u32| read_proc(pid).is_some_and(|p| !p.zombie);
        assert!(alive(grandchild), "the grandchild runs on after its parent");
        assert!(end_tree(child.id()) >= 1);
        assert!(!alive(grandchild), "ended with its tree");
        // Reaped by us (its subreaper), not left as a zombie.
        assert!(read_proc(grandchild).is_none_or(|p| p.ppid != std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
