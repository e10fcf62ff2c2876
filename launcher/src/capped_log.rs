//! A candidate's log, capped: a program of someone else's (`--controller-cmd`, a
//! conformance candidate) writes through a pipe, and what reaches the disk is its first
//! [`HEAD_BYTES`] and its last [`TAIL_BYTES`], with a line between them saying how much was
//! cut. A candidate printing in a loop cannot fill the run's disk (and then have the
//! failure blamed on whatever wrote next), and its last words — usually why it failed —
//! are kept.
//!
//! What is kept is decided by [`HeadTail`], a pure buffer the tests drive with bytes; the
//! pipe's reader thread only moves bytes into it and the head onto the disk.
//!
//! ```
//! use omnifuzz_launcher::capped_log::HeadTail;
//! let mut k = HeadTail::new(4, 3);
//! assert_eq!(k.push(b"abcdefgh"), b"abcd"); // the head goes to the file at once
//! assert_eq!(k.finish(), (1, b"fgh".to_vec())); // 1 byte cut, the tail kept
//! ```

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::path::Path;
use std::sync::mpsc;
use std::time::Duration;

/// Bytes of a candidate's log kept from its start.
pub const HEAD_BYTES: u64 = 8 << 20;
/// Bytes of a candidate's log kept from its end.
pub const TAIL_BYTES: usize = 2 << 20;

/// What of a stream is kept: its first `head` bytes as they come, its last `tail` bytes
/// when it ends.
#[derive(Debug)]
pub struct HeadTail {
    head: u64,
    tail: usize,
    seen: u64,
    last: VecDeque<u8>,
}

impl HeadTail {
    /// Keeps `head` bytes from the start and `tail` from the end.
    pub fn new(head: u64, tail: usize) -> HeadTail {
        HeadTail { head, tail, seen: 0, last: VecDeque::new() }
    }

    /// Takes `bytes`; returns the part that belongs to the head (to be written now).
    pub fn push<'a>(&mut self, bytes: &'a [u8]) -> &'a [u8] {
        let room = self.head.saturating_sub(self.seen).min(bytes.len() as u64) as usize;
        self.seen += bytes.len() as u64;
        let (now, later) = bytes.split_at(room);
        // Only the last `tail` bytes of what is past the head are ever needed.
        let later = &later[later.len().saturating_sub(self.tail)..];
        self.last.extend(later);
        let over = self.last.len().saturating_sub(self.tail);
        self.last.drain(..over);
        now
    }

    /// The stream ended: how many bytes were cut between head and tail, and the tail.
    pub fn finish(self) -> (u64, Vec<u8>) {
        let cut = self.seen.saturating_sub(self.head).saturating_sub(self.last.len() as u64);
        (cut, self.last.into())
    }
}

/// A pipe's reader writing into a capped log; [`CappedLog::finish`] waits (bounded) until
/// the stream ended and the tail is written.
pub struct CappedLog {
    done: mpsc::Receiver<()>,
}

impl CappedLog {
    /// Copies `from` into `file` (already open, appending or new), capped; the thread ends
    /// when every writer of the pipe has closed it.
    pub fn start(mut from: impl Read + Send + 'static, mut file: std::fs::File, path: &Path) -> CappedLog {
        let (tx, done) = mpsc::channel();
        let shown = path.display().to_string();
        std::thread::spawn(move || {
            let mut keep = HeadTail::new(HEAD_BYTES, TAIL_BYTES);
            let mut buf = vec![0u8; 64 << 10];
            let mut writable = true;
            loop {
                match from.read(&mut buf) {
                    Ok(0) => break,
                    Ok(n) => {
                        let now = keep.push(&buf[..n]);
                        if writable && !now.is_empty() && file.write_all(now).is_err() {
                            // A full disk: the candidate's output is read on (it must not
                            // block on a full pipe) and dropped.
                            writable = false;
                            tracing::warn!("cannot write {shown}: the rest of it is dropped");
                        }
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(_) => break,
                }
            }
            let (cut, tail) = keep.finish();
            if writable && cut > 0 {
                let _ = writeln!(
                    file,
                    "\n[omnifuzz: {cut} bytes of this log cut here: a candidate's log keeps its first {} MiB and its last {} MiB]",
                    HEAD_BYTES >> 20,
                    TAIL_BYTES >> 20
                );
            }
            if writable {
                let _ = file.write_all(&tail);
            }
            let _ = tx.send(());
        });
        CappedLog { done }
    }

    /// Waits up to `limit` for the stream's end (its writers gone) and the tail written.
    pub fn finish(&self, limit: Duration) {
        let _ = self.done.recv_timeout(limit);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_head_goes_at_once_the_tail_at_the_end_and_the_cut_is_counted() {
        let mut k = HeadTail::new(5, 4);
        assert_eq!(k.push(b"012"), b"012");
        assert_eq!(k.push(b"3456"), b"34");
        assert_eq!(k.push(b"789"), b"");
        assert_eq!(k.push(b"abcdefghij"), b"");
        assert_eq!(k.finish(), (20 - 5 - 4, b"ghij".to_vec()));
        // Shorter than the head: all of it, nothing cut.
        let mut k = HeadTail::new(100, 4);
        assert_eq!(k.push(b"short"), b"short");
        assert_eq!(k.finish(), (0, Vec::new()));
        // Past the head by less than the tail: nothing cut either.
        let mut k = HeadTail::new(3, 10);
        assert_eq!(k.push(b"abcdef"), b"abc");
        assert_eq!(k.finish(), (0, b"def".to_vec()));
    }

    #[test]
    fn a_stream_far_beyond_the_cap_costs_the_cap_on_disk() {
        let (r, w) = std::io::pipe().unwrap();
        let path = std::env::temp_dir().join(format!("omnifuzz-capped-{}.log", std::process::id()));
        let file = std::fs::File::create(&path).unwrap();
        let log = CappedLog::start(r, file, &path);
        let writer = std::thread::spawn(move || {
            let mut w = w;
            let line = [b'x'; 1023];
            for i in 0..(HEAD_BYTES as usize + TAIL_BYTES) / 1024 * 3 {
                w.write_all(&line).unwrap();
                w.write_all(if i % 2 == 0 { b"\n" } else { b"." }).unwrap();
            }
            w.write_all(b"the last words\n").unwrap();
        });
        writer.join().unwrap();
        log.finish(Duration::from_secs(10));
        let text = std::fs::read(&path).unwrap();
        assert!(text.len() as u64 <= HEAD_BYTES + TAIL_BYTES as u64 + 200, "{} bytes", text.len());
        assert!(text.ends_with(b"the last words\n"));
        let s = String::from_utf8_lossy(&text);
        assert!(s.contains("bytes of this log cut here"), "the cut is said");
        let _ = std::fs::remove_file(&path);
    }
}
