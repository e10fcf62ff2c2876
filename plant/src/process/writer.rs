//! The plant's log writer: rows (`trajectory.csv`, `measurements.csv`) and tick timings
//! (`timing.csv`) leave the cycle loop through a bounded channel and are written by a
//! thread of their own, so nothing on the loop's path formats or touches a file. A full
//! channel drops the record and counts it (it must stay 0 in every normal run). A write
//! that fails (a full disk, a file-size limit) stops the writer, and the loop sees it at
//! its next tick ([`ChannelSink::failed`]), so the run ends at once with the file named.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use omnifuzz_common::record::{
    CycleRow, MEASUREMENTS_HEADER, RowSink, TIMING_HEADER, TRAJECTORY_HEADER, TickRecord,
};

/// What goes through the channel.
// By value: boxing the row would allocate on the loop's path, once per cycle.
#[allow(clippy::large_enum_variant)]
enum Record {
    Row(CycleRow),
    Tick(TickRecord),
}

/// Records the channel holds (a row and a tick per cycle): 3.2 s at 10 kHz, far more
/// than one batch.
const CHANNEL_ROWS: usize = 1 << 16;

/// How often the writer drains the channel: 100 batches a second, each far smaller than
/// the channel.
const POLL: Duration = Duration::from_millis(10);

/// The loop's end of the channel.
pub struct ChannelSink {
    tx: crossbeam_channel::Sender<Record>,
    dropped: u64,
    failed: Arc<AtomicBool>,
}

impl RowSink for ChannelSink {
    fn push_row(&mut self, row: CycleRow) {
        if self.tx.try_send(Record::Row(row)).is_err() {
            self.dropped += 1;
        }
    }

    fn push_tick(&mut self, tick: TickRecord) {
        if self.tx.try_send(Record::Tick(tick)).is_err() {
            self.dropped += 1;
        }
    }

    /// Whether the writer has stopped on an error ([`LogWriter::finish`] says which).
    fn failed(&self) -> bool {
        self.failed.load(Ordering::Relaxed)
    }
}

impl ChannelSink {
    /// Records dropped because the channel was full.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// The writer thread; [`LogWriter::finish`] closes the channel and waits for the last row.
pub struct LogWriter {
    thread: std::thread::JoinHandle<anyhow::Result<u64>>,
}

impl LogWriter {
    /// Starts the writer of `trajectory.csv` and `measurements.csv` in `out` (appending to
    /// them if `append`), and returns it with the loop's end of its channel.
    pub fn start(out: &Path, append: bool) -> anyhow::Result<(LogWriter, ChannelSink)> {
        let open = |name: &str| -> anyhow::Result<(PathBuf, std::io::BufWriter<std::fs::File>)> {
            let p = out.join(name);
            let f = std::fs::OpenOptions::new()
                .create(true)
                .write(true)
                .append(append)
                .truncate(!append)
                .open(&p)
                .with_context(|| format!("cannot create {}", p.display()))?;
            Ok((p, std::io::BufWriter::new(f)))
        };
        // Opened here, so a directory that cannot be written fails the start, not the end.
        let logs = Logs {
            traj: open("trajectory.csv")?,
            meas: open("measurements.csv")?,
            timing: open("timing.csv")?,
        };
        let (tx, rx) = crossbeam_channel::bounded::<Record>(CHANNEL_ROWS);
        let failed = Arc::new(AtomicBool::new(false));
        let flag = failed.clone();
        let thread = std::thread::spawn(move || {
            let r = write_records(rx, logs, append);
            flag.store(r.is_err(), Ordering::Relaxed);
            r
        });
        Ok((LogWriter { thread }, ChannelSink { tx, dropped: 0, failed }))
    }

    /// Closes the channel (by taking the sink), writes what is left, and returns the rows
    /// written and the rows the sink dropped.
    pub fn finish(self, sink: ChannelSink) -> anyhow::Result<(u64, u64)> {
        let dropped = sink.dropped;
        drop(sink);
        let written = self.thread.join().map_err(|_| anyhow::anyhow!("the log writer panicked"))??;
        Ok((written, dropped))
    }
}

type Log = (PathBuf, std::io::BufWriter<std::fs::File>);

/// The three files.
struct Logs {
    traj: Log,
    meas: Log,
    timing: Log,
}

fn put(log: &mut Log, text: &str) -> anyhow::Result<()> {
    log.1.write_all(text.as_bytes()).with_context(|| format!("cannot write {}", log.0.display()))
}

fn write_records(
    rx: crossbeam_channel::Receiver<Record>,
    mut logs: Logs,
    append: bool,
) -> anyhow::Result<u64> {
    if !append {
        put(&mut logs.traj, &format!("{TRAJECTORY_HEADER}\n"))?;
        put(&mut logs.meas, &format!("{MEASUREMENTS_HEADER}\n"))?;
        put(&mut logs.timing, &format!("{TIMING_HEADER}\n"))?;
    }
    off_the_loop_cpus();
    let mut line = String::with_capacity(512);
    let mut rows = 0;
    // Polled in batches, never woken per row: a blocking receive would make every cycle's
    // send a futex wake of this thread — a context switch on the loop's CPU, right in the
    // middle of a hop (measured: the return hop doubled at 5 kHz).
    'run: loop {
        loop {
            line.clear();
            match rx.try_recv() {
                Ok(Record::Row(row)) => {
                    row.write_csv(&mut line);
                    line.push('\n');
                    put(&mut logs.traj, &line)?;
                    line.clear();
                    row.write_measurement_csv(&mut line);
                    line.push('\n');
                    put(&mut logs.meas, &line)?;
                    rows += 1;
                }
                Ok(Record::Tick(tick)) => {
                    tick.write_csv(&mut line);
                    line.push('\n');
                    put(&mut logs.timing, &line)?;
                }
                Err(crossbeam_channel::TryRecvError::Empty) => break,
                Err(crossbeam_channel::TryRecvError::Disconnected) => break 'run,
            }
        }
        std::thread::sleep(POLL);
    }
    for log in [&mut logs.traj, &mut logs.meas, &mut logs.timing] {
        log.1.flush().with_context(|| format!("cannot write {}", log.0.display()))?;
    }
    Ok(rows)
}

/// Moves the calling (writer) thread off the CPUs the loop is pinned to, when the machine
/// has others: its bursts of formatting and writing then never delay a tick or a hop.
fn off_the_loop_cpus() {
    use omnifuzz_common::realtime::{allowed_cpus, parse_cpu_list, pin_current_thread};
    let loop_cpus = allowed_cpus();
    let online = std::fs::read_to_string("/sys/devices/system/cpu/online").unwrap_or_default();
    let Ok(online) = parse_cpu_list(online.trim()) else { return };
    let others: Vec<usize> = online.into_iter().filter(|c| !loop_cpus.contains(c)).collect();
    if !others.is_empty() && pin_current_thread(&others).is_err() {
        tracing::debug!("the log writer stays on the loop's CPUs");
    }
}
