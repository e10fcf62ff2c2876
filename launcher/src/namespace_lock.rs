//! One launcher per namespace.

use anyhow::{Context, bail};

/// The launcher's hold on its namespace: an exclusive lock on a file named after it, held
/// for the run and released by the OS however the launcher ends. A second `omnifuzz run`
/// in the same namespace is refused at once, instead of both losing a role claim each.
///
/// The file is removed when the lock is dropped (a launcher killed outright leaves it,
/// unlocked, for the next run of that namespace to take and remove), so runs with fresh
/// namespaces do not pile files up in `/tmp`. Removing it is safe because
/// a lock only counts on the file the path names: one taken on a file removed meanwhile is
/// let go and taken again on the new one.
///
/// ```
/// use omnifuzz_launcher::NamespaceLock;
/// let ns = format!("doc-lock-{}", std::process::id());
/// let lock = NamespaceLock::take(&ns)?;
/// assert!(NamespaceLock::take(&ns).is_err(), "a second run of the namespace is refused");
/// let path = lock.path().to_path_buf();
/// drop(lock);
/// assert!(!path.exists(), "the file went with the lock");
/// drop(NamespaceLock::take(&ns)?);
/// # Ok::<(), anyhow::Error>(())
/// ```
pub struct NamespaceLock(omnifuzz_common::lockfile::LockFile);

impl NamespaceLock {
    /// The lock file of `namespace`: in `/tmp` itself, never `$TMPDIR`. A namespace's
    /// services are global to the machine (iceoryx2's shared memory), so its lock must be
    /// too: two launchers with different `TMPDIR`s in one namespace would each take a lock
    /// of their own, then both fail on the other's services.
    pub fn path_of(namespace: &str) -> std::path::PathBuf {
        std::path::Path::new("/tmp").join(format!("omnifuzz-{namespace}.lock"))
    }

    /// Takes the lock of `namespace`, or says who has it.
    pub fn take(namespace: &str) -> anyhow::Result<NamespaceLock> {
        let path = Self::path_of(namespace);
        match omnifuzz_common::lockfile::LockFile::take(&path, false)
            .with_context(|| format!("cannot lock {}", path.display()))?
        {
            Some(lock) => Ok(NamespaceLock(lock)),
            None => bail!(
                "another omnifuzz run is using namespace '{namespace}' (it holds {}): give this one its own --namespace",
                path.display()
            ),
        }
    }

    /// The lock file.
    pub fn path(&self) -> &std::path::Path {
        self.0.path()
    }
}
