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
    #[error("cannot make the certificate")]
    Rcgen(#[from] rcgen::Error),
    /// A file that would be overwritten.
    #[error(
        "{0} exists: certs never overwrites a key or a certificate (remove it, or pick another directory or name)"
    )]
    Exists(PathBuf),
    /// A file that could not be read or written.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        error: std::io::Error,
    },
    /// A file that is not what it must be: an authority that cannot sign, a certificate
    /// and a key that do not belong together, one the authority did not sign.
    #[error("{path}: {why}")]
    Bad {
        /// The file.
        path: PathBuf,
        /// What is wrong with it, and what to do.
        why: String,
    },
    /// The same name twice in one call.
    #[error("'{0}' is named twice")]
    Twice(String),
    /// A directory with an authority's certificate but not its key.
    #[error(
        "{0} holds an authority's certificate but not its key ({CA_KEY_FILE}): new names cannot be signed by it"
    )]
    NoAuthorityKey(PathBuf),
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
    std::fs::read_to_string(path).map_err(|error| CertError::Io { path: path.to_path_buf(), error })
}

/// Writes `text` to a new file `path` (refusing one that exists), readable by its owner
/// only when it is `secret`.
fn write_new(path: &Path, text: &str, secret: bool) -> Result<(), CertError> {
    let io = |error| CertError::Io { path: path.to_path_buf(), error };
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

/// Whether anything is at `path`, a dangling symbolic link included.
fn present(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok()
}

fn bad(path: &Path, why: impl Into<String>) -> CertError {
    CertError::Bad { path: path.to_path_buf(), why: why.into() }
}

/// The first certificate of the PEM file at `path`, parsed.
fn parse_cert(path: &Path) -> Result<Vec<u8>, CertError> {
    let bytes = std::fs::read(path).map_err(|error| CertError::Io { path: path.into(), error })?;
    let (_, pem) =
        x509_parser::pem::parse_x509_pem(&bytes).map_err(|_| bad(path, "not a PEM certificate"))?;
    Ok(pem.contents)
}

fn x509<'a>(path: &Path, der: &'a [u8]) -> Result<x509_parser::certificate::X509Certificate<'a>, CertError> {
    x509_parser::parse_x509_certificate(der)
        .map(|(_, c)| c)
        .map_err(|_| bad(path, "not an X.509 certificate"))
}

fn validity_of(path: &Path, c: &x509_parser::certificate::X509Certificate<'_>) -> Result<(), CertError> {
    if c.validity().is_valid() {
        Ok(())
    } else {
        Err(bad(
            path,
            format!("valid from {} to {}, not now", c.validity().not_before, c.validity().not_after),
        ))
    }
}

/// Whether `key` (PEM at `key_path`) is the private key of `c`.
fn key_of(
    key_path: &Path,
    key_pem: &str,
    c: &x509_parser::certificate::X509Certificate<'_>,
) -> Result<KeyPair, CertError> {
    let key = KeyPair::from_pem(key_pem)
        .map_err(|_| bad(key_path, "not a PEM private key rcgen can read (unencrypted PKCS#8, EC or RSA)"))?;
    if key.public_key_raw() != c.public_key().subject_public_key.data.as_ref() {
        return Err(bad(key_path, "is not the key of the certificate beside it"));
    }
    Ok(key)
}

/// The authority of a directory (its `ca.pem` and `ca.key`), checked: an authority's
/// certificate (CA:TRUE), valid now, and its key.
fn load_authority(ca_pem: &Path, ca_key: &Path) -> Result<Authority, CertError> {
    let der = parse_cert(ca_pem)?;
    let c = x509(ca_pem, &der)?;
    if !c.is_ca() {
        return Err(bad(ca_pem, "is not an authority's certificate (no CA:TRUE): it cannot sign"));
    }
    validity_of(ca_pem, &c)?;
    let key_pem = read(ca_key)?;
    key_of(ca_key, &key_pem, &c)?;
    Authority::load(&read(ca_pem)?, &key_pem)
}

/// Checks one end's credentials before a link uses them, with what is wrong in words:
/// `ca` is an authority's certificate; `cert` carries the name `me` (not the peer's),
/// was signed by `ca` and is valid now; `key` is its key.
pub fn check_end(ca: &Path, cert: &Path, key: &Path, me: &str, peer: &str) -> Result<(), CertError> {
    let ca_der = parse_cert(ca)?;
    let authority = x509(ca, &ca_der)?;
    if !authority.is_ca() {
        return Err(bad(ca, "is not an authority's certificate (no CA:TRUE)"));
    }
    validity_of(ca, &authority)?;
    let der = parse_cert(cert)?;
    let c = x509(cert, &der)?;
    let cn = c.subject().iter_common_name().next().and_then(|n| n.as_str().ok()).unwrap_or("");
    if cn == peer {
        return Err(bad(cert, format!("is the certificate of '{peer}', the peer: this end needs its own")));
    }
    if cn != me {
        return Err(bad(cert, format!("is the certificate of '{cn}', not of '{me}' (--tls-name)")));
    }
    if c.verify_signature(Some(authority.public_key())).is_err() {
        return Err(bad(cert, format!("was not signed by the authority in {}", ca.display())));
    }
    validity_of(cert, &c)?;
    // Each end may listen or connect: its certificate must serve both (no extended key
    // usage at all allows both).
    match c.extended_key_usage() {
        Ok(None) => {}
        Ok(Some(eku)) if eku.value.any || (eku.value.server_auth && eku.value.client_auth) => {}
        _ => {
            return Err(bad(
                cert,
                "allows only one of TLS server and client authentication: an end needs both (extendedKeyUsage=serverAuth,clientAuth)",
            ));
        }
    }
    key_of(key, &read(key)?, &c)?;
    Ok(())
}

/// Writes the certificates of `names` into `dir` (made, owner-only, if absent): each
/// `<name>.pem` and `<name>.key`, signed by the directory's authority if it has one
/// (`ca.pem` and `ca.key`, checked), by a new one otherwise — written as `ca.pem`, and as
/// `ca.key` if `keep_authority_key` (to sign more names later; the one-run authority keeps
/// none). Refuses to overwrite anything and checks everything before it writes a file;
/// if a write fails, what this call wrote is removed.
pub fn write_set(
    dir: &Path,
    names: &[String],
    days: u32,
    keep_authority_key: bool,
) -> Result<Written, CertError> {
    for (i, n) in names.iter().enumerate() {
        check_name(n)?;
        if names[..i].contains(n) {
            return Err(CertError::Twice(n.clone()));
        }
    }
    if !(1..=36_500).contains(&days) {
        return Err(CertError::Validity(days));
    }
    if present(dir) && !dir.is_dir() {
        return Err(bad(dir, "is not a directory"));
    }
    let (ca_pem, ca_key) = (dir.join(CA_FILE), dir.join(CA_KEY_FILE));
    for n in names {
        for f in [dir.join(format!("{n}.pem")), dir.join(format!("{n}.key"))] {
            if present(&f) {
                return Err(CertError::Exists(f));
            }
        }
    }
    // Everything made in memory first.
    let (authority, new_key) = if present(&ca_pem) {
        if !present(&ca_key) {
            return Err(CertError::NoAuthorityKey(dir.into()));
        }
        (load_authority(&ca_pem, &ca_key)?, None)
    } else {
        if present(&ca_key) {
            return Err(CertError::Exists(ca_key));
        }
        let (a, key) = Authority::new(days)?;
        (a, Some(key))
    };
    let mut writes: Vec<(PathBuf, String, bool)> = Vec::new();
    if let Some(key) = &new_key {
        writes.push((ca_pem, authority.cert_pem().to_string(), false));
        if keep_authority_key {
            writes.push((ca_key, key.clone(), true));
        }
    }
    for n in names {
        let issued = authority.issue(n, days)?;
        writes.push((dir.join(format!("{n}.pem")), issued.cert_pem, false));
        writes.push((dir.join(format!("{n}.key")), issued.key_pem, true));
    }
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .map_err(|error| CertError::Io { path: dir.into(), error })?;
    let mut files = Vec::new();
    for (path, text, secret) in writes {
        if let Err(e) = write_new(&path, &text, secret) {
            for f in &files {
                let _ = std::fs::remove_file(f);
            }
            return Err(e);
        }
        files.push(path);
    }
    Ok(Written { new_authority: new_key.is_some(), files })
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
        // An authority whose key is not its own, or that is no authority, signs nothing.
        let key = std::fs::read(d.join("ca.key")).unwrap();
        std::fs::copy(d.join("near.key"), d.join("ca.key")).unwrap();
        let e = write_set(&d, &["fifth".into()], 30, true).unwrap_err().to_string();
        assert!(e.contains("is not the key of the certificate"), "{e}");
        std::fs::write(d.join("ca.key"), &key).unwrap();
        let ca = std::fs::read(d.join("ca.pem")).unwrap();
        std::fs::copy(d.join("near.pem"), d.join("ca.pem")).unwrap();
        let e = write_set(&d, &["fifth".into()], 30, true).unwrap_err().to_string();
        assert!(e.contains("not an authority's certificate"), "{e}");
        std::fs::write(d.join("ca.pem"), &ca).unwrap();
        assert!(!d.join("fifth.pem").exists());
        // A dangling link where a key would go is something there: refused, nothing written.
        std::os::unix::fs::symlink(d.join("nowhere"), d.join("sixth.key")).unwrap();
        assert!(matches!(write_set(&d, &["sixth".into()], 30, true), Err(CertError::Exists(_))));
        assert!(!d.join("sixth.pem").exists());
        // Without the authority's key, no new name.
        std::fs::remove_file(d.join("ca.key")).unwrap();
        assert!(matches!(write_set(&d, &["fourth".into()], 30, true), Err(CertError::NoAuthorityKey(_))));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn an_end_whose_certificate_serves_only_one_side_of_a_handshake_is_refused() {
        let d = tmp("eku");
        write_set(&d, &["near".into(), "far".into()], 30, true).unwrap();
        assert!(
            check_end(&d.join("ca.pem"), &d.join("near.pem"), &d.join("near.key"), "near", "far").is_ok()
        );
        // Signed by the same authority, the right name, but for servers only.
        let authority = load_authority(&d.join("ca.pem"), &d.join("ca.key")).unwrap();
        let key = KeyPair::generate().unwrap();
        let mut params = CertificateParams::new(vec!["near".to_string()]).unwrap();
        params.distinguished_name = named("near");
        params.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth];
        validity(&mut params, 30).unwrap();
        let cert = params.signed_by(&key, &authority.issuer).unwrap();
        std::fs::write(d.join("server-only.pem"), cert.pem()).unwrap();
        std::fs::write(d.join("server-only.key"), key.serialize_pem()).unwrap();
        let e = check_end(
            &d.join("ca.pem"),
            &d.join("server-only.pem"),
            &d.join("server-only.key"),
            "near",
            "far",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("serverAuth,clientAuth"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn bad_names_and_validities_are_refused_before_anything_is_written() {
        let d = tmp("bad");
        for names in [vec!["../x".to_string()], vec!["ok".into(), "a b".into()], vec!["ca".into()]] {
            assert!(matches!(write_set(&d, &names, 30, true), Err(CertError::Name(_))), "{names:?}");
        }
        assert!(matches!(write_set(&d, &["a".into(), "a".into()], 30, true), Err(CertError::Twice(_))));
        assert!(matches!(write_set(&d, &["ok".into()], 0, true), Err(CertError::Validity(0))));
        assert!(!d.exists());
    }
}
