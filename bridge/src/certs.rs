//! The link's certificates: an authority of the rig's own and, for each end of a link, a
//! key and a certificate whose common name is that end's name — what mutual TLS
//! ([`omnifuzz_common::link_security`]) checks at both ends. `omnifuzz certs` writes a
//! directory of them; `omnifuzz run --remote` makes a set for one run, and never writes
//! that authority's key, so nothing outside the run can be signed by it.
//!
//! ```
//! use omnifuzz_bridge::certs::Authority;
//! let (ca, _ca_key) = Authority::new(30)?;
//! let near = ca.issue("near", 30)?;
//! assert!(near.cert_pem.starts_with("-----BEGIN CERTIFICATE-----"));
//! assert!(near.key_pem.contains("PRIVATE KEY"));
//! # Ok::<(), omnifuzz_bridge::certs::CertError>(())
//! ```

use std::io::Write;
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

use omnifuzz_common::link_security::{CA_FILE, SecurityError, check_name};
use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer,
    KeyPair, KeyUsagePurpose,
};

/// The authority's private key in a directory `omnifuzz certs` wrote.
pub const CA_KEY_FILE: &str = "ca.key";

/// Why certificates could not be made or written.
#[derive(Debug, thiserror::Error)]
pub enum CertError {
    /// A name refused.
    #[error(transparent)]
    Name(#[from] SecurityError),
    /// The signing library refused.
    #[error("cannot make the certificate: {0}")]
    Rcgen(#[from] rcgen::Error),
    /// A file that would be overwritten.
    #[error(
        "{0} exists: certs never overwrites a key or a certificate (remove it, or pick another directory or name)"
    )]
    Exists(PathBuf),
    /// A file that could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A directory with an authority's certificate but not its key.
    #[error(
        "{0} holds an authority's certificate but not its key ({CA_KEY_FILE}): new names cannot be signed by it"
    )]
    NoAuthorityKey(PathBuf),
    /// A name the authority's own files take.
    #[error("'{0}' names the authority's own files (ca.pem, ca.key): pick another name")]
    Reserved(String),
    /// A validity of zero days, or one past what a certificate can say.
    #[error("a validity of {0} days: use 1–36500")]
    Validity(u32),
}

/// An authority that signs the link's certificates.
pub struct Authority {
    issuer: Issuer<'static, KeyPair>,
    cert_pem: String,
}

/// A certificate and its private key, PEM.
pub struct Issued {
    /// The certificate.
    pub cert_pem: String,
    /// Its private key.
    pub key_pem: String,
}

fn validity(params: &mut CertificateParams, days: u32) -> Result<(), CertError> {
    if !(1..=36_500).contains(&days) {
        return Err(CertError::Validity(days));
    }
    let now = time::OffsetDateTime::from(std::time::SystemTime::now());
    // An hour back: a peer whose clock is a little behind still accepts it.
    params.not_before = now - time::Duration::hours(1);
    params.not_after = now + time::Duration::days(days.into());
    Ok(())
}

fn named(name: &str) -> DistinguishedName {
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, name);
    dn
}

impl Authority {
    /// A new authority valid for `days`, and its private key (PEM).
    pub fn new(days: u32) -> Result<(Authority, String), CertError> {
        let key = KeyPair::generate()?;
        let mut params = CertificateParams::default();
        params.distinguished_name = named("omnifuzz link authority");
        // It signs end certificates only, never another authority.
        params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
        params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        validity(&mut params, days)?;
        let cert_pem = params.self_signed(&key)?.pem();
        let key_pem = key.serialize_pem();
        Ok((Authority { issuer: Issuer::new(params, key), cert_pem }, key_pem))
    }

    /// The authority of a certificate and its key, both PEM.
    pub fn load(cert_pem: &str, key_pem: &str) -> Result<Authority, CertError> {
        let key = KeyPair::from_pem(key_pem)?;
        Ok(Authority { issuer: Issuer::from_ca_cert_pem(cert_pem, key)?, cert_pem: cert_pem.to_string() })
    }

    /// Its certificate, PEM.
    pub fn cert_pem(&self) -> &str {
        &self.cert_pem
    }

    /// A certificate for the end `name`, valid for `days`: `name` its common name (what
    /// the other end checks) and its one subject name, good to serve and to connect.
    pub fn issue(&self, name: &str, days: u32) -> Result<Issued, CertError> {
        check_name(name)?;
        let key = KeyPair::generate()?;
        let mut params = CertificateParams::new(vec![name.to_string()])?;
        params.distinguished_name = named(name);
        params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        params.extended_key_usages =
            vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        validity(&mut params, days)?;
        let cert = params.signed_by(&key, &self.issuer)?;
        Ok(Issued { cert_pem: cert.pem(), key_pem: key.serialize_pem() })
    }
}

fn read(path: &Path) -> Result<String, CertError> {
    std::fs::read_to_string(path).map_err(|source| CertError::Io { path: path.to_path_buf(), source })
}

/// Writes `text` to a new file `path` (refusing one that exists), readable by its owner
/// only when it is `secret`.
fn write_new(path: &Path, text: &str, secret: bool) -> Result<(), CertError> {
    let io = |source| CertError::Io { path: path.to_path_buf(), source };
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(if secret { 0o600 } else { 0o644 })
        .open(path)
        .map_err(|e| {
            if e.kind() == std::io::ErrorKind::AlreadyExists { CertError::Exists(path.into()) } else { io(e) }
        })?;
    f.write_all(text.as_bytes()).and_then(|()| f.sync_all()).map_err(io)
}

/// What [`write_set`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Written {
    /// Whether the authority is new (otherwise the directory's own signed the names).
    pub new_authority: bool,
    /// The files written, in order.
    pub files: Vec<PathBuf>,
}

/// Writes the certificates of `names` into `dir` (made, owner-only, if absent): each
/// `<name>.pem` and `<name>.key`, signed by the directory's authority if it has one
/// (`ca.pem` and `ca.key`), by a new one otherwise — written as `ca.pem`, and as `ca.key`
/// if `keep_authority_key` (to sign more names later; the one-run authority keeps none).
/// Refuses to overwrite anything, and checks every name before it writes a file.
pub fn write_set(
    dir: &Path,
    names: &[String],
    days: u32,
    keep_authority_key: bool,
) -> Result<Written, CertError> {
    for n in names {
        check_name(n)?;
        if n == "ca" {
            return Err(CertError::Reserved(n.clone()));
        }
    }
    if !(1..=36_500).contains(&days) {
        return Err(CertError::Validity(days));
    }
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .map_err(|source| CertError::Io { path: dir.into(), source })?;
    let (ca_pem, ca_key) = (dir.join(CA_FILE), dir.join(CA_KEY_FILE));
    for n in names {
        for f in [dir.join(format!("{n}.pem")), dir.join(format!("{n}.key"))] {
            if f.exists() {
                return Err(CertError::Exists(f));
            }
        }
    }
    let mut files = Vec::new();
    let (authority, new_authority) = if ca_pem.exists() {
        if !ca_key.exists() {
            return Err(CertError::NoAuthorityKey(dir.into()));
        }
        (Authority::load(&read(&ca_pem)?, &read(&ca_key)?)?, false)
    } else {
        let (a, key) = Authority::new(days)?;
        write_new(&ca_pem, a.cert_pem(), false)?;
        files.push(ca_pem);
        if keep_authority_key {
            write_new(&ca_key, &key, true)?;
            files.push(ca_key);
        }
        (a, true)
    };
    for n in names {
        let issued = authority.issue(n, days)?;
        let (pem, key) = (dir.join(format!("{n}.pem")), dir.join(format!("{n}.key")));
        write_new(&pem, &issued.cert_pem, false)?;
        write_new(&key, &issued.key_pem, true)?;
        files.extend([pem, key]);
    }
    Ok(Written { new_authority, files })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("omnifuzz-certs-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_set_is_written_owner_only_and_never_overwritten_and_grows_with_its_authority() {
        use std::os::unix::fs::PermissionsExt;
        let d = tmp("set");
        let w = write_set(&d, &["near".into(), "far".into()], 30, true).unwrap();
        assert!(w.new_authority);
        let names: Vec<_> = w.files.iter().map(|f| f.file_name().unwrap().to_str().unwrap()).collect();
        assert_eq!(names, ["ca.pem", "ca.key", "near.pem", "near.key", "far.pem", "far.key"]);
        let mode = |f: &str| std::fs::metadata(d.join(f)).unwrap().permissions().mode() & 0o777;
        assert_eq!((mode("ca.key"), mode("near.key"), mode("near.pem")), (0o600, 0o600, 0o644));
        assert_eq!(std::fs::metadata(&d).unwrap().permissions().mode() & 0o777, 0o700);
        // Again: refused before anything is written.
        let before = std::fs::read(d.join("near.key")).unwrap();
        assert!(matches!(
            write_set(&d, &["third".into(), "near".into()], 30, true),
            Err(CertError::Exists(_))
        ));
        assert!(!d.join("third.pem").exists());
        assert_eq!(std::fs::read(d.join("near.key")).unwrap(), before);
        // A new name, signed by the directory's authority.
        let w = write_set(&d, &["third".into()], 30, true).unwrap();
        assert!(!w.new_authority && w.files.len() == 2);
        // Without the authority's key, no new name.
        std::fs::remove_file(d.join("ca.key")).unwrap();
        assert!(matches!(write_set(&d, &["fourth".into()], 30, true), Err(CertError::NoAuthorityKey(_))));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn bad_names_and_validities_are_refused_before_anything_is_written() {
        let d = tmp("bad");
        for names in [vec!["../x".to_string()], vec!["ok".into(), "a b".into()]] {
            assert!(matches!(write_set(&d, &names, 30, true), Err(CertError::Name(_))), "{names:?}");
        }
        assert!(matches!(write_set(&d, &["ca".into()], 30, true), Err(CertError::Reserved(_))));
        assert!(matches!(write_set(&d, &["ok".into()], 0, true), Err(CertError::Validity(0))));
        assert!(!d.exists());
    }
}
