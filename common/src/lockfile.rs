//! An exclusive lock on a file of its own, removed when let go — the one way omnifuzz
//! keeps "one at a time" across processes (a namespace's launcher, its taps' admission).
//!
//! The lock only counts on the file the path names: the holder before may remove the file
//! between another process's open and its lock, and a lock taken on a removed file is let
//! go and taken again on the new one. The holder removes the file while still holding it,
//! and only if the path still names it.
//!
//! ```
//! use omnifuzz_common::lockfile::LockFile;
//! let path = std::env::temp_dir().join(format!("omnifuzz-lockfile-doc-{}", std::process::id()));
//! let held = LockFile::take(&path, false)?.expect("free");
//! assert!(LockFile::take(&path, false)?.is_none(), "held by another");
//! drop(held);
//! assert!(!path.exists(), "removed with the lock");
//! # Ok::<(), std::io::Error>(())
//! ```

use std::path::{Path, PathBuf};

/// A held lock; the file goes when it is dropped.
#[derive(Debug)]
pub struct LockFile {
    file: std::fs::File,
    path: PathBuf,
}

impl LockFile {
    /// Takes the lock of `path`: waiting for its holder if `wait`, else `None` while it is
    /// held.
    pub fn take(path: &Path, wait: bool) -> std::io::Result<Option<LockFile>> {
        use rustix::fs::FlockOperation::{LockExclusive, NonBlockingLockExclusive};
        loop {
            let file = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(path)?;
            let locked =
                match rustix::fs::flock(&file, if wait { LockExclusive } else { NonBlockingLockExclusive }) {
                    Ok(()) => true,
                    Err(rustix::io::Errno::WOULDBLOCK) => false,
                    Err(e) => return Err(e.into()),
                };
            // Our lock, or its refusal, is about a file no one else will find: again.
            if !names(path, &file)? {
                continue;
            }
            return Ok(locked.then(|| LockFile { file, path: path.to_path_buf() }));
        }
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Whether `path` names `file` now.
fn names(path: &Path, file: &std::fs::File) -> std::io::Result<bool> {
    let held = rustix::fs::fstat(file)?;
    match rustix::fs::stat(path) {
        Ok(named) => Ok((named.st_dev, named.st_ino) == (held.st_dev, held.st_ino)),
        Err(rustix::io::Errno::NOENT) => Ok(false),
        Err(e) => Err(e.into()),
    }
}

impl Drop for LockFile {
    fn drop(&mut self) {
        // Removed while still locked (the file closes after this), so no one can have
        // taken it in between; and only if the path still names it.
        if names(&self.path, &self.file).unwrap_or(false) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}
