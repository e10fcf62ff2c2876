//! A rig: the one description of a loop run — the scenario, the mode and rate, which
//! process fills each role, CPUs and scheduling, injected faults, network conditions and
//! what the run writes. `omnifuzz run rig.toml` runs one; every `run` flag overrides one of
//! its fields; every run writes its effective rig (`rig.toml`, the scenario inline) beside
//! its logs, so `omnifuzz run runs/X/rig.toml` repeats it. The format is docs/rig.md, its
//! JSON Schema docs/rig.schema.json ([`schema`]).
//!
//! ```
//! use omnifuzz_launcher::rig::{Rig, RoleSpec};
//! let rig = Rig::from_toml_str(r#"
//!     scenario = "case-a"
//!     mode = "lockstep"
//!     duration_s = 2.0
//!     [roles]
//!     controller = { command = ["python3", "my_controller.py"] }
//!     [faults]
//!     kill = "controller@1.0"
//! "#, "example")?;
//! assert_eq!(rig.roles.controller, RoleSpec::Command(vec!["python3".into(), "my_controller.py".into()]));
//! // The one translation into what the launcher runs, and back.
//! let o = rig.options()?;
//! assert_eq!((o.kills.len(), o.external.controller.is_some()), (1, true));
//! assert_eq!(Rig::from(&o), rig);
//! // A field it does not know is refused, on its line.
//! let err = Rig::from_toml_str("scenario = \"case-a\"\nmdoe = \"lockstep\"\n", "typo").unwrap_err();
//! assert!(err.to_string().contains("line 2") && err.to_string().contains("mdoe"), "{err}");
//! # Ok::<(), anyhow::Error>(())
//! ```
//!
//! One concern per file: this one the types and reading a file; [`text`] the values
//! written as the flags take them (`controller@2.0`, `0-1`, `3:2`); [`translate`] the
//! translation into [`crate::options::RunOptions`] and back; [`merge`] a rig under overrides given
//! as TOML (a test plan's case); [`schema`] the JSON Schema.

pub mod merge;
pub mod schema;
pub mod text;
pub mod translate;

use std::path::{Path, PathBuf};

use omnifuzz_common::mode::{Mode, Role};
use omnifuzz_common::scenario::ControllerKind;
use serde::{Deserialize, Serialize};

use crate::catalog::ScenarioSource;
use crate::faults::{Kill, Stall};
use crate::network::{Loss, Partition};

/// The port the plant's side of a split run listens on, unless the rig says otherwise.
pub const DEFAULT_PORT: u16 = 7447;

/// What goes wrong reading a rig.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// The file cannot be read.
    #[error("cannot read rig file {path}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not TOML, or a field unknown, mistyped or out of range (with its line).
    #[error("{source_name}: {message}")]
    Syntax {
        /// What the text is called.
        source_name: String,
        /// The parser's words, with the line and column.
        message: String,
    },
    /// Fields that do not go together.
    #[error("{source_name}: {message}")]
    Conflict {
        /// What the text is called.
        source_name: String,
        /// What and why.
        message: String,
    },
}

/// One loop run, as a file describes it (unknown fields are refused).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rig {
    /// The scenario: a built-in name (`case-a`), a TOML path (relative to the rig file's
    /// directory), or the scenario itself as a table.
    #[serde(default)]
    pub scenario: ScenarioSource,
    /// `realtime` (the plant ticks on deadlines) or `lockstep` (it waits for every command;
    /// equals `sim`).
    #[serde(default)]
    pub mode: Mode,
    /// The loop rate, Hz [default: the scenario's].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// Stop after this many simulated seconds [default: the scenario's timeout].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    /// The scenario's seed, overridden.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// The control law, overridden: `fuzzy` or `potential-field`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<ControllerKind>,
    /// Prefix of the iceoryx2 service names [default: `omnifuzz-<pid>`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub namespace: Option<String>,
    /// Give up (stop every process, fail) after this much wall time, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_limit_s: Option<f64>,
    /// How long the processes wait for each other at start, s [default: 60].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub connect_timeout_s: Option<f64>,
    /// Restart a process that dies (at most 20 times a minute each).
    #[serde(default, skip_serializing_if = "is_false")]
    pub supervise: bool,
    /// With `supervise`: a restarted plant starts from its last logged state.
    #[serde(default, skip_serializing_if = "is_false")]
    pub resume: bool,
    /// Which process fills each role.
    #[serde(default, skip_serializing_if = "Roles::is_builtin")]
    pub roles: Roles,
    /// CPUs and scheduling of the three processes.
    #[serde(default, skip_serializing_if = "is_default")]
    pub placement: PlacementSpec,
    /// Faults injected while the loop runs.
    #[serde(default, skip_serializing_if = "is_default")]
    pub faults: FaultSpec,
    /// The link of a split run (roles with `remote`).
    #[serde(default, skip_serializing_if = "is_default")]
    pub network: NetworkSpec,
    /// What the run writes, and where.
    #[serde(default, skip_serializing_if = "is_default")]
    pub output: OutputSpec,
}

/// Which process fills each role.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Roles {
    /// The plant: ours (`builtin`) only, for now — a run's results are our plant's logs.
    #[serde(default)]
    pub plant: RoleSpec,
    /// The estimator.
    #[serde(default)]
    pub estimator: RoleSpec,
    /// The controller.
    #[serde(default)]
    pub controller: RoleSpec,
}

impl Roles {
    /// Each role's spec, in loop order.
    pub fn iter(&self) -> impl Iterator<Item = (Role, &RoleSpec)> {
        [(Role::Plant, &self.plant), (Role::Estimator, &self.estimator), (Role::Controller, &self.controller)]
            .into_iter()
    }

    /// The spec of `role`.
    pub fn get_mut(&mut self, role: Role) -> &mut RoleSpec {
        match role {
            Role::Plant => &mut self.plant,
            Role::Estimator => &mut self.estimator,
            Role::Controller => &mut self.controller,
        }
    }

    fn is_builtin(&self) -> bool {
        self.iter().all(|(_, r)| *r == RoleSpec::Builtin)
    }
}

/// What fills one role.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum RoleSpec {
    /// Our process (`"builtin"`).
    #[default]
    Builtin,
    /// A program of your own: its command line, one word per element, run with the
    /// environment of docs/protocol.md, "Writing your own process".
    Command(Vec<String>),
    /// Behind a pair of zenoh bridges, as if on another host.
    Remote(RemoteSpec),
    /// The controller only: our node on an emulated microcontroller (processor in the
    /// loop), our process relaying to it over its serial port.
    Pil(PilSpec),
}

/// A controller whose node runs on an emulated microcontroller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PilSpec {
    /// The emulator: `qemu` (QEMU's MPS2-AN386, a Cortex-M4F).
    pub emulator: PilEmulator,
    /// The firmware ELF [default: the project's build of `firmware/`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub firmware: Option<std::path::PathBuf>,
    /// The emulator's program [default: `qemu-system-arm` on PATH].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub qemu: Option<std::path::PathBuf>,
}

/// The emulators a processor-in-the-loop controller runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PilEmulator {
    /// `qemu-system-arm -machine mps2-an386`.
    Qemu,
}

impl RoleSpec {
    /// The program of someone else's this role runs, if any.
    pub fn command(&self) -> Option<&[String]> {
        match self {
            RoleSpec::Builtin => None,
            RoleSpec::Command(c) => Some(c),
            RoleSpec::Remote(r) => r.command.as_deref(),
            RoleSpec::Pil(_) => None,
        }
    }
}

/// A role on the far side of a zenoh link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RemoteSpec {
    /// Where the far side runs: `loopback` (its own iceoryx2 namespace, bridged over
    /// 127.0.0.1) or `netns` (a network namespace of its own, joined by a veth pair; root).
    pub host: RemoteHost,
    /// A program of your own there instead of ours.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command: Option<Vec<String>>,
    /// The controller only: ours on zenoh itself (no iceoryx2 hop on its side).
    #[serde(default, skip_serializing_if = "is_false")]
    pub direct: bool,
}

/// The stand-in for another host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RemoteHost {
    /// This host's loopback, another iceoryx2 namespace.
    Loopback,
    /// A network namespace of its own.
    Netns,
}

impl RemoteHost {
    /// As a rig file writes it.
    pub fn name(self) -> &'static str {
        match self {
            RemoteHost::Loopback => "\"loopback\"",
            RemoteHost::Netns => "\"netns\"",
        }
    }
}

/// Where the three processes run and how they are scheduled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlacementSpec {
    /// `same-core` (all on one CPU, `cpu` or the last one) or `spread` (left to the OS).
    #[serde(default)]
    pub cpus: CpuPlacement,
    /// With `same-core`: the CPU.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu: Option<usize>,
    /// Confine the processes to these CPUs, as `taskset -c` takes them (`"0-1"`);
    /// overrides `cpus`.
    #[serde(default, with = "text::cpu_list", skip_serializing_if = "Option::is_none")]
    pub pin: Option<Vec<usize>>,
    /// SCHED_FIFO priority of each process's cycle loop (1–99).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fifo: Option<u8>,
    /// Busy-poll the queues instead of sleeping on events.
    #[serde(default, skip_serializing_if = "is_false")]
    pub spin: bool,
    /// Lock and pre-fault each process's memory before its loop.
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub mlock: bool,
}

impl Default for PlacementSpec {
    fn default() -> Self {
        PlacementSpec {
            cpus: CpuPlacement::SameCore,
            cpu: None,
            pin: None,
            fifo: None,
            spin: false,
            mlock: true,
        }
    }
}

/// Where the processes go when not pinned.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CpuPlacement {
    /// All on one CPU (measured fastest on two vCPUs).
    #[default]
    SameCore,
    /// Left to the OS.
    Spread,
}

/// Faults injected while the loop runs (times in s from the processes' start).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// SIGKILLs: `"controller@2.0,estimator@4.5"`.
    #[serde(default, with = "text::kills", skip_serializing_if = "Vec::is_empty")]
    pub kill: Vec<Kill>,
    /// SIGSTOP stalls: `"plant@2:1.5"` (PROCESS@START:DURATION).
    #[serde(default, with = "text::stalls", skip_serializing_if = "Vec::is_empty")]
    pub stall: Vec<Stall>,
    /// SIGTERMs: `"controller@3"`.
    #[serde(default, with = "text::terms", skip_serializing_if = "Vec::is_empty")]
    pub term: Vec<Kill>,
    /// SIGKILL a random process about every this many seconds (needs `supervise`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chaos_s: Option<f64>,
    /// Stall a random process about every this many seconds, for 10 ms to 2 s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chaos_stall_s: Option<f64>,
    /// Forge messages from a rogue publisher in the namespace.
    #[serde(default, skip_serializing_if = "is_false")]
    pub rogue: bool,
}

/// The link of a split run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkSpec {
    /// The port the plant's side listens on.
    #[serde(default = "default_port", skip_serializing_if = "is_default_port")]
    pub port: u16,
    /// Plain TCP instead of mutual TLS (anyone who reaches the port can join: warns).
    #[serde(default, skip_serializing_if = "is_false")]
    pub insecure_tcp: bool,
    /// With `host = "netns"`: the link down at START for DURATION s, `"3:2,20:1"`.
    #[serde(default, with = "text::partitions", skip_serializing_if = "Vec::is_empty")]
    pub partition: Vec<Partition>,
    /// With `host = "netns"`: PERCENT of the packets dropped each way, `"8:4:5"`
    /// (START:DURATION:PERCENT).
    #[serde(default, with = "text::losses", skip_serializing_if = "Vec::is_empty")]
    pub loss: Vec<Loss>,
    /// Third peers started on the far side to forge traffic (`no-certificate`,
    /// `other-authority`, `insecure-tcp`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub intruder: Vec<String>,
}

impl Default for NetworkSpec {
    fn default() -> Self {
        NetworkSpec {
            port: DEFAULT_PORT,
            insecure_tcp: false,
            partition: Vec::new(),
            loss: Vec::new(),
            intruder: Vec::new(),
        }
    }
}

/// What the run writes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// The run directory, relative to the current one [default: `runs/<scenario>-<mode>`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dir: Option<PathBuf>,
    /// Draw the PNG plots [default: yes for `run`, no for a test plan's case].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plots: Option<bool>,
    /// Also write `run.mcap` for Foxglove.
    #[serde(default, skip_serializing_if = "is_false")]
    pub mcap: bool,
    /// Refuse to start when the logs would take more than this, MB [default: 4000].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_log_mb: Option<u64>,
}

impl Default for Rig {
    fn default() -> Self {
        Rig {
            scenario: ScenarioSource::default(),
            mode: Mode::Realtime,
            rate_hz: None,
            duration_s: None,
            seed: None,
            controller: None,
            namespace: None,
            time_limit_s: None,
            connect_timeout_s: None,
            supervise: false,
            resume: false,
            roles: Roles::default(),
            placement: PlacementSpec::default(),
            faults: FaultSpec::default(),
            network: NetworkSpec::default(),
            output: OutputSpec::default(),
        }
    }
}

impl Rig {
    /// Parses rig text; `source_name` is what errors call it. A field unknown, mistyped or
    /// out of range is refused with its line; fields that do not go together are refused
    /// by [`Rig::options`].
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Rig, RigError> {
        let syntax = |message: String| RigError::Syntax { source_name: source_name.to_string(), message };
        let rig: Rig = toml::from_str(text).map_err(|e| syntax(e.to_string().trim_end().to_string()))?;
        // serde would fill a table from an array by position (`placement = ["spread"]`): a
        // section is a table or nothing.
        let table: toml::Table = toml::from_str(text).map_err(|e| syntax(e.to_string()))?;
        let sections = ["roles", "placement", "faults", "network", "output"];
        if let Some(key) = sections.iter().find(|k| table.get(**k).is_some_and(|v| !v.is_table())) {
            return Err(syntax(format!("`{key}` must be a table ([{key}] or {key} = {{ … }})")));
        }
        if let Some(roles) = table.get("roles").and_then(toml::Value::as_table) {
            for (role, v) in roles {
                let remote = v.get("remote");
                if v.is_array() || remote.is_some_and(|r| !r.is_table()) {
                    return Err(syntax(format!(
                        "roles.{role} must be \"builtin\", {{ command = [...] }} or {{ remote = {{ host = ... }} }}"
                    )));
                }
            }
        }
        Ok(rig)
    }

    /// The most a rig file may hold, bytes: a rig is a page, and a file past this is no rig.
    pub const MAX_FILE_BYTES: u64 = 16 << 20;

    /// Reads a rig file: a scenario path in it is relative to the file's directory.
    pub fn from_file(path: &Path) -> Result<Rig, RigError> {
        let io = |source| RigError::Io { path: path.display().to_string(), source };
        let meta = std::fs::metadata(path).map_err(io)?;
        // A directory, a FIFO, /dev/zero: none is a rig, and reading one could hang.
        if !meta.is_file() || meta.len() > Rig::MAX_FILE_BYTES {
            return Err(RigError::Syntax {
                source_name: path.display().to_string(),
                message: format!(
                    "not a rig file (a regular file of at most {} MiB)",
                    Rig::MAX_FILE_BYTES >> 20
                ),
            });
        }
        let text = std::fs::read_to_string(path).map_err(io)?;
        let mut rig = Rig::from_toml_str(&text, &path.display().to_string())?;
        rig.scenario = rig.scenario.relative_to(path.parent().unwrap_or(Path::new("")));
        Ok(rig)
    }

    /// The rig as a file (what `rig show` prints and a run writes as `rig.toml`).
    pub fn to_toml(&self) -> Result<String, RigError> {
        toml::to_string(self).map_err(|e| RigError::Syntax {
            source_name: "rig".into(),
            message: format!("cannot be written as TOML: {e}"),
        })
    }
}

fn is_false(b: &bool) -> bool {
    !*b
}

fn is_true(b: &bool) -> bool {
    *b
}

fn yes() -> bool {
    true
}

fn default_port() -> u16 {
    DEFAULT_PORT
}

fn is_default_port(p: &u16) -> bool {
    *p == DEFAULT_PORT
}

fn is_default<T: Default + PartialEq>(t: &T) -> bool {
    *t == T::default()
}

#[cfg(test)]
/// A rig with every field away from its default.
pub(crate) fn everything() -> Rig {
    Rig::from_toml_str(
        r#"
        scenario = "case-b"
        mode = "lockstep"
        rate_hz = 500.0
        duration_s = 3.5
        seed = 9
        controller = "potential-field"
        namespace = "rig-test"
        time_limit_s = 30.0
        connect_timeout_s = 5.0
        supervise = true
        resume = true
        [roles]
        estimator = { command = ["./est", "--x"] }
        controller = { remote = { host = "netns", command = ["python3", "c.py"] } }
        [placement]
        cpus = "same-core"
        cpu = 1
        fifo = 80
        spin = true
        mlock = false
        [faults]
        kill = "controller@2,estimator@4.5"
        stall = "plant@1:0.25"
        term = "estimator@3"
        chaos_s = 2.0
        chaos_stall_s = 3.0
        rogue = true
        [network]
        port = 9000
        insecure_tcp = true
        partition = "3:2"
        loss = "1:2:30"
        intruder = ["no-certificate"]
        [output]
        dir = "runs/x"
        plots = false
        mcap = true
        max_log_mb = 10
        "#,
        "everything",
    )
    .unwrap()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_rig_is_the_readmes_default_run() {
        let rig = Rig::from_toml_str("", "empty").unwrap();
        assert_eq!(rig, Rig::default());
        assert_eq!(rig.scenario, ScenarioSource::Named("case-a".into()));
        assert_eq!(rig.to_toml().unwrap().trim(), "scenario = \"case-a\"\nmode = \"realtime\"");
    }

    #[test]
    fn each_kind_of_role_reads() {
        let rig = Rig::from_toml_str(
            r#"
            [roles]
            plant = "builtin"
            estimator = { command = ["./est", "--fast"] }
            controller = { remote = { host = "netns", direct = true } }
            "#,
            "roles",
        )
        .unwrap();
        assert_eq!(rig.roles.estimator.command(), Some(&["./est".to_string(), "--fast".to_string()][..]));
        assert_eq!(
            rig.roles.controller,
            RoleSpec::Remote(RemoteSpec { host: RemoteHost::Netns, command: None, direct: true })
        );
    }

    #[test]
    fn mistakes_are_refused_on_their_line() {
        for (text, line, words) in [
            ("mode = \"fast\"\n", 1, "unknown variant `fast`"),
            ("\n[faults]\nkill = \"controller@soon\"\n", 3, "not a number of seconds"),
            ("\n\n[placement]\npin = \"0-\"\n", 4, "pin"),
            ("[roles]\ncontroller = { remote = { host = \"mars\" } }\n", 2, "mars"),
            ("[network]\nloss = \"1:2:300\"\n", 2, "whole number from 1 to 100"),
            ("[output]\nplot = true\n", 2, "unknown field `plot`"),
            ("rate_hz = \"fast\"\n", 1, "rate_hz"),
        ] {
            let err = Rig::from_toml_str(text, "t").unwrap_err().to_string();
            assert!(err.contains(&format!("line {line}")), "{text:?}: {err}");
            assert!(err.contains(words), "{text:?}: {err}");
        }
    }
}
