//! How a zenoh link between two hosts proves who is at its other end: what a bridge, a
//! plant on zenoh and a direct controller are told, before any of them opens a session.
//!
//! **Mutual TLS** ([`LinkSecurity::Tls`]) is the default, over QUIC (`quic/<host>:<port>`:
//! TLS 1.3 is QUIC's own handshake; zenoh's `tls/` transport shares one TLS session between
//! its reading and writing tasks, which rustls does not support — eclipse-zenoh/zenoh#2557 —
//! and here broke a lockstep link within seconds). Both ends hold a certificate of
//! the rig's own authority (`omnifuzz certs`, or the one-run authority `omnifuzz run
//! --remote` makes), and each end lets through only what arrives on a transport whose peer
//! certificate carries the name it expects ([`TlsIdentity::peer`]): the TLS handshake
//! refuses a peer with no certificate or one of another authority, and zenoh's access
//! control, keyed on the certificate's common name, refuses another holder of the same
//! authority. Who sent a sample is therefore decided by the authenticated transport, never
//! by bytes inside the sample.
//!
//! **Plain TCP** ([`LinkSecurity::InsecureTcp`]) authenticates nothing: anyone who reaches
//! the port can say hello and, by copying a session id it overhears, be believed. It takes
//! a flag whose name says so, and every end that uses it warns.
//!
//! ```
//! use omnifuzz_common::link_security::{LinkSecurity, TlsIdentity};
//! let tls = LinkSecurity::Tls(TlsIdentity::in_dir("certs".as_ref(), "near", "far")?);
//! assert!(tls.check_endpoint("quic/10.0.0.1:7447").is_ok());
//! // An endpoint of the other scheme is refused, with what to use instead.
//! let e = tls.check_endpoint("tcp/10.0.0.1:7447").unwrap_err().to_string();
//! assert!(e.contains("quic/10.0.0.1:7447") && e.contains("--insecure-tcp"), "{e}");
//! assert!(LinkSecurity::InsecureTcp.check_endpoint("tcp/10.0.0.1:7447").is_ok());
//! # Ok::<(), omnifuzz_common::link_security::SecurityError>(())
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The name of the plant's host's end of a link, by default (the launcher's `bridge-near`).
pub const NEAR: &str = "near";
/// The name of the other host's end, by default (`bridge-far`, or the direct controller).
pub const FAR: &str = "far";

/// The authority's certificate in a directory `omnifuzz certs` wrote.
pub const CA_FILE: &str = "ca.pem";

/// How a link authenticates its peer.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum LinkSecurity {
    /// Mutual TLS over QUIC: `quic/<host>:<port>` endpoints.
    Tls(TlsIdentity),
    /// Plain TCP, nobody authenticated: `tcp/<host>:<port>` endpoints.
    InsecureTcp,
}

/// One end's credentials and whom it expects at the other end.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsIdentity {
    /// This end's name on the link: its certificate's common name.
    pub name: String,
    /// The authority both ends' certificates are signed by (PEM).
    pub ca: PathBuf,
    /// This end's certificate (PEM), its common name this end's name on the link.
    pub cert: PathBuf,
    /// This end's private key (PEM).
    pub key: PathBuf,
    /// The common name the peer's certificate must carry.
    pub peer: String,
}

/// Why a link's security settings are refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SecurityError {
    /// A name that is not a certificate name of ours.
    #[error(
        "'{0}' is not a name for a link's end: use 1–64 letters, digits, '-', '_' or '.', not first '.' or '-', and not 'ca' (the authority's files)"
    )]
    Name(String),
    /// The two ends would carry the same name.
    #[error("this end and its peer are both named '{0}': each end of a link needs its own name")]
    SameName(String),
    /// An endpoint of the wrong scheme, or not `<scheme>/<host>:<port>`.
    #[error("endpoint '{endpoint}': {why}")]
    Endpoint {
        /// The endpoint as given.
        endpoint: String,
        /// What to write instead.
        why: String,
    },
}

/// Whether `name` can name a link's end (a certificate's common name, a file name in a
/// certificate directory).
pub fn check_name(name: &str) -> Result<(), SecurityError> {
    let ok = (1..=64).contains(&name.len())
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || b"-_.".contains(&b))
        && !name.starts_with(['.', '-'])
        // Not the authority's own files, whatever the file system's case.
        && !name.eq_ignore_ascii_case("ca")
        && !name.to_ascii_lowercase().starts_with("ca.");
    if ok { Ok(()) } else { Err(SecurityError::Name(name.to_string())) }
}

impl TlsIdentity {
    /// The end `me` of a directory `omnifuzz certs` wrote (`ca.pem`, `<me>.pem`,
    /// `<me>.key`), expecting `peer` at the other end.
    pub fn in_dir(dir: &Path, me: &str, peer: &str) -> Result<TlsIdentity, SecurityError> {
        check_name(me)?;
        check_name(peer)?;
        if me == peer {
            return Err(SecurityError::SameName(me.to_string()));
        }
        Ok(TlsIdentity {
            name: me.to_string(),
            ca: dir.join(CA_FILE),
            cert: dir.join(format!("{me}.pem")),
            key: dir.join(format!("{me}.key")),
            peer: peer.to_string(),
        })
    }
}

impl LinkSecurity {
    /// The endpoint scheme this security speaks.
    pub fn scheme(&self) -> &'static str {
        match self {
            LinkSecurity::Tls(_) => "quic",
            LinkSecurity::InsecureTcp => "tcp",
        }
    }

    /// The endpoint `<scheme>/<host>:<port>` of this security.
    pub fn endpoint(&self, host: &str, port: u16) -> String {
        format!("{}/{host}:{port}", self.scheme())
    }

    /// Refuses an endpoint this security does not speak, or that is not
    /// `<scheme>/<host>:<port>`, saying what to write instead.
    pub fn check_endpoint(&self, e: &str) -> Result<(), SecurityError> {
        let bad = |why: String| Err(SecurityError::Endpoint { endpoint: e.to_string(), why });
        // Port 0 would listen anywhere the peer cannot know, or connect nowhere.
        let port_ok = |p: &str| p.parse::<u16>().is_ok_and(|p| p != 0);
        let Some((scheme, addr)) = e.split_once('/') else {
            return bad(format!(
                "use {}/<host>:<port>, e.g. {}",
                self.scheme(),
                self.endpoint("192.168.1.10", 7447)
            ));
        };
        let well_formed = addr
            .rsplit_once(':')
            .is_some_and(|(host, port)| !host.is_empty() && !host.contains('/') && port_ok(port));
        let example = self.endpoint("192.168.1.10", 7447);
        match (self, scheme) {
            (_, s) if s == self.scheme() && well_formed => Ok(()),
            (_, s) if s == self.scheme() => {
                bad(format!("use {s}/<host>:<port> with a port from 1 to 65535, e.g. {example}"))
            }
            (LinkSecurity::Tls(_), "tcp") => bad(format!(
                "the link is mutual TLS over QUIC: use quic/{addr}, or pass --insecure-tcp to accept anyone who reaches the port"
            )),
            (_, "tls") => bad(format!(
                "zenoh's tls/ transport shares one TLS session between two tasks, which rustls does not support (eclipse-zenoh/zenoh#2557): the link's mutual TLS runs over QUIC, use quic/{addr}"
            )),
            (LinkSecurity::InsecureTcp, "quic") => {
                bad("--insecure-tcp speaks plain TCP: use tcp/<host>:<port>, or drop --insecure-tcp for mutual TLS".into())
            }
            _ => bad(format!(
                "this build speaks quic/ (mutual TLS) and, with --insecure-tcp, tcp/: e.g. {example}"
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_refused_unless_they_are_plain_words() {
        for ok in ["near", "far", "lab-7.bench_2", "a"] {
            assert!(check_name(ok).is_ok(), "{ok}");
        }
        for bad in ["", ".hidden", "-x", "a/b", "../ca", "x y", "é", "ca", "CA", "ca.key", &"n".repeat(65)] {
            assert_eq!(check_name(bad), Err(SecurityError::Name(bad.to_string())), "{bad}");
        }
        assert_eq!(TlsIdentity::in_dir("d".as_ref(), "x", "x"), Err(SecurityError::SameName("x".into())));
    }

    #[test]
    fn each_security_takes_its_own_scheme_only() {
        let tls = LinkSecurity::Tls(TlsIdentity::in_dir("d".as_ref(), NEAR, FAR).unwrap());
        for ok in ["quic/127.0.0.1:7447", "quic/[::1]:1", "quic/plant.local:7447"] {
            assert!(tls.check_endpoint(ok).is_ok(), "{ok}");
        }
        for bad in [
            "tcp/127.0.0.1:7447",
            "quic/1.2.3.4",
            "quic/:80",
            "udp/1.2.3.4:5",
            "quic/h:99999",
            "quic/h:0",
            "quic//h:1",
            "bogus",
            "",
        ] {
            assert!(tls.check_endpoint(bad).is_err(), "{bad}");
        }
        // zenoh's tls/ is refused with the reason, on either security.
        for s in [&tls, &LinkSecurity::InsecureTcp] {
            assert!(s.check_endpoint("tls/h:1").unwrap_err().to_string().contains("zenoh#2557"));
        }
        assert!(LinkSecurity::InsecureTcp.check_endpoint("tcp/h:1").is_ok());
        let e = LinkSecurity::InsecureTcp.check_endpoint("quic/h:1").unwrap_err().to_string();
        assert!(e.contains("drop --insecure-tcp"), "{e}");
    }

    #[test]
    fn a_directory_names_the_files_certs_writes() {
        let t = TlsIdentity::in_dir("/c".as_ref(), "near", "far").unwrap();
        assert_eq!(
            (t.ca.to_str(), t.cert.to_str(), t.key.to_str()),
            (Some("/c/ca.pem"), Some("/c/near.pem"), Some("/c/near.key"))
        );
        assert_eq!(t.peer, "far");
    }
}
