//! What a test needs of the machine beyond a Rust toolchain, and the one rule for a missing
//! piece: the test says `skipped: <what is missing and how to get it>` on a line of its own
//! and passes — unless `OMNIFUZZ_REQUIRE` asks for that piece (`.ci/run` sets it to `all`),
//! then the missing piece fails the test.
//!
//! The line is written to the process's stderr directly, not through `eprintln!`, which
//! the test harness captures and shows only for a failing test: a skip must be visible in
//! the plain output of `cargo test`.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Something a test needs that a fresh machine with only a Rust toolchain may lack.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Need {
    /// Root: network namespaces, veth pairs and nftables rules need it, and a Slurm node.
    Root,
    /// `ip` (iproute2) on `PATH`: the launcher makes namespaces and links with it.
    Ip,
    /// `nft` (nftables) on `PATH`: `--loss` injects packet loss with it.
    Nft,
    /// A Python with iceoryx2's binding (the example controller's venv).
    Python,
    /// Node.js with the Foxglove checks' packages (`npm ci --prefix tests/foxglove`).
    Node,
    /// Chromium, for the pages rendered headless (Debian's `chromium`).
    Chromium,
    /// Java with HdrHistogram's jar (Debian's `libhdrhistogram-java`).
    Java,
    /// Processor in the loop: Debian's bare-metal Rust toolchain and QEMU (`rustc-web
    /// cargo-web rust-web-src lld-22 qemu-system-arm`).
    Pil,
    /// A Slurm cluster of one node, started by the test: Debian's `slurmctld slurmd
    /// slurm-client munge`.
    Slurm,
}

impl Need {
    /// The name `OMNIFUZZ_REQUIRE` lists it by.
    pub fn name(self) -> &'static str {
        match self {
            Need::Root => "root",
            Need::Ip => "ip",
            Need::Nft => "nft",
            Need::Python => "python",
            Need::Node => "node",
            Need::Chromium => "chromium",
            Need::Java => "java",
            Need::Pil => "pil",
            Need::Slurm => "slurm",
        }
    }

    /// What is missing and how to get it, or `None` if the machine has it.
    fn missing(self) -> Option<String> {
        match self {
            Need::Root => (!rustix::process::geteuid().is_root())
                .then(|| "it needs root (run the tests as root, as CI does)".to_string()),
            Need::Ip => on_path("ip")
                .is_none()
                .then(|| "`ip` is not on PATH (install the iproute2 package)".to_string()),
            Need::Nft => on_path("nft")
                .is_none()
                .then(|| "`nft` is not on PATH (install the nftables package)".to_string()),
            Need::Python => python_with_iceoryx2().err(),
            Need::Node => {
                let installed = foxglove_checks().join("node_modules/@foxglove/studio-base/package.json");
                if on_path("node").is_none() {
                    Some("`node` is not on PATH (install Node.js 20)".to_string())
                } else if !installed.is_file() {
                    Some(
                        "the Foxglove checks' packages are not installed (npm ci --prefix tests/foxglove)"
                            .to_string(),
                    )
                } else {
                    None
                }
            }
            Need::Chromium => (!Path::new(&chromium()).is_file()).then(|| {
                format!("no Chromium at {} (install Debian's chromium, or set CHROMIUM)", chromium())
            }),
            Need::Pil => {
                let toolchain = ["/usr/bin/rustc", "/usr/bin/cargo", "/usr/bin/rust-lld", PIL_CORE_SOURCE];
                match toolchain.iter().find(|p| !Path::new(p).exists()) {
                    Some(p) => Some(format!(
                        "no {p}: the firmware needs Debian's bare-metal toolchain (apt-get install rustc-web cargo-web rust-web-src lld-22 qemu-system-arm)"
                    )),
                    None => on_path("qemu-system-arm").is_none().then(|| {
                        "`qemu-system-arm` is not on PATH (apt-get install qemu-system-arm)".to_string()
                    }),
                }
            }
            Need::Slurm => super::slurm::PROGRAMS.iter().find(|p| on_path(p).is_none()).map(|p| {
                format!("`{p}` is not on PATH (apt-get install slurmctld slurmd slurm-client munge)")
            }),
            Need::Java => {
                if on_path("java").is_none() {
                    Some("`java` is not on PATH (install a JRE)".to_string())
                } else if !Path::new(HDRHISTOGRAM_JAR).is_file() {
                    Some(format!("no {HDRHISTOGRAM_JAR} (install Debian's libhdrhistogram-java)"))
                } else {
                    None
                }
            }
        }
    }
}

/// Whether `OMNIFUZZ_REQUIRE` (`all`, or names separated by commas) asks for `need`, or
/// `OMNIFUZZ_REQUIRE_<NAME>=1` does (`OMNIFUZZ_REQUIRE_PIL=1`).
pub fn required(need: Need) -> bool {
    let own = format!("OMNIFUZZ_REQUIRE_{}", need.name().to_uppercase());
    std::env::var("OMNIFUZZ_REQUIRE").is_ok_and(|list| asks(&list, need))
        || std::env::var(own).is_ok_and(|v| v.trim() == "1")
}

/// Debian's source of `core`, which the firmware's build compiles for the target.
pub const PIL_CORE_SOURCE: &str = "/usr/lib/rustlib/src/rust/library/core/Cargo.toml";

/// Whether a requirement list (`all`, or names separated by commas) names `need`.
fn asks(list: &str, need: Need) -> bool {
    list.split(',').map(str::trim).any(|w| w == "all" || w == need.name())
}

/// Whether the machine has every one of `needs` for `test` (a test, or the part of one,
/// named in the line): if not, says `skipped: <test>: <why>` and returns false, or fails
/// the test if `OMNIFUZZ_REQUIRE` asks for the missing one.
pub fn has_for(test: &str, needs: &[Need]) -> bool {
    for &need in needs {
        if let Some(why) = need.missing() {
            assert!(!required(need), "{test}: OMNIFUZZ_REQUIRE asks for {}, but {why}", need.name());
            let _ = writeln!(std::io::stderr(), "skipped: {test}: {why}");
            return false;
        }
    }
    true
}

/// HdrHistogram's own Java library, as Debian installs it.
pub const HDRHISTOGRAM_JAR: &str = "/usr/share/java/hdrhistogram.jar";

/// The Chromium the page checks drive: `CHROMIUM`, or Debian's.
pub fn chromium() -> String {
    std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".to_string())
}

/// The node package of the Foxglove checks (`tests/foxglove`).
pub fn foxglove_checks() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/foxglove")
}

/// The first executable named `name` on `PATH`.
pub fn on_path(name: &str) -> Option<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0))
}

/// The Python to run the example controller with: `OMNIFUZZ_PYTHON`, or the project's venv
/// in `target/pyenv`, checked to import iceoryx2.
pub fn python_with_iceoryx2() -> Result<PathBuf, String> {
    const HOW: &str = "python3 -m venv target/pyenv && target/pyenv/bin/pip install -r \
                       examples/python-controller/requirements.txt, or set OMNIFUZZ_PYTHON";
    let py = match std::env::var_os("OMNIFUZZ_PYTHON") {
        Some(p) => PathBuf::from(p),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("target/pyenv/bin/python"),
    };
    if !py.exists() {
        return Err(format!("no Python with iceoryx2 at {} ({HOW})", py.display()));
    }
    let import = std::process::Command::new(&py).args(["-c", "import iceoryx2"]).output();
    match import {
        Ok(o) if o.status.success() => Ok(py),
        Ok(o) => Err(format!(
            "{} cannot import iceoryx2: {} ({HOW})",
            py.display(),
            String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("")
        )),
        Err(e) => Err(format!("cannot run {}: {e} ({HOW})", py.display())),
    }
}

#[test]
fn a_requirement_is_read_from_a_list_or_all() {
    // The parsing alone; the variable of this process is left as the harness got it.
    assert!(asks("all", Need::Nft) && asks("root, nft", Need::Nft) && !asks("root,ip", Need::Nft));
    assert!(on_path("sh").is_some() && on_path("no-such-program-anywhere").is_none());
}
