//! The plant's log writer: rows leave the cycle loop through a bounded channel and are
//! written by a thread of their own, so nothing on the loop's path formats or touches a
//! file. A full channel drops the row and counts it (it must stay 0 in every normal run).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use omnifuzz_common::record::{CycleRow, MEASUREMENTS_HEADER, RowSink, TRAJECTORY_HEADER};

/// Rows the channel holds: 6.5 s at 10 kHz, far more than one batch.
const CHANNEL_ROWS: usize = 1 << 16;

/// How often the writer drains the channel: 100 batches a second, each far smaller than
/// the channel.
const POLL: Duration = Duration::from_millis(10);

/// The loop's end of the channel.
pub struct ChannelSink {
    tx: crossbeam_channel::Sender<CycleRow>,
    dropped: u64,
}

impl RowSink for ChannelSink {
    fn push_row(&mut self, row: CycleRow) {
        if self.tx.try_send(row).is_err() {
            self.dropped += 1;
        }
    }
}

impl ChannelSink {
    /// Rows dropped because the channel was full.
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
        let traj = open("trajectory.csv")?;
        let meas = open("measurements.csv")?;
        let (tx, rx) = crossbeam_channel::bounded::<CycleRow>(CHANNEL_ROWS);
        let thread = std::thread::spawn(move || write_rows(rx, traj, meas, append));
        Ok((LogWriter { thread }, ChannelSink { tx, dropped: 0 }))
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

fn write_rows(
    rx: crossbeam_channel::Receiver<CycleRow>,
    mut traj: Log,
    mut meas: Log,
    append: bool,
) -> anyhow::Result<u64> {
    let fail = |p: &Path| format!("cannot write {}", p.display());
    if !append {
        writeln!(traj.1, "{TRAJECTORY_HEADER}").with_context(|| fail(&traj.0))?;
        writeln!(meas.1, "{MEASUREMENTS_HEADER}").with_context(|| fail(&meas.0))?;
    }
    off_the_loop_cpus();
    let mut line = String::with_capacity(512);
    let mut rows = 0;
    // Polled in batches, never woken per row: a blocking receive would make every cycle's
    // send a futex wake of this thread — a context switch on the loop's CPU, right in the
    // middle of a hop (measured: the return hop doubled at 5 kHz).
    'run: loop {
        loop {
            match rx.try_recv() {
                Ok(row) => {
                    line.clear();
                    row.write_csv(&mut line);
                    line.push('\n');
                    traj.1.write_all(line.as_bytes()).with_context(|| fail(&traj.0))?;
                    line.clear();
                    row.write_measurement_csv(&mut line);
                    line.push('\n');
                    meas.1.write_all(line.as_bytes()).with_context(|| fail(&meas.0))?;
                    rows += 1;
                }
                Err(crossbeam_channel::TryRecvError::Empty) => break,
                Err(crossbeam_channel::TryRecvError::Disconnected) => break 'run,
            }
        }
        std::thread::sleep(POLL);
    }
    traj.1.flush().with_context(|| fail(&traj.0))?;
    meas.1.flush().with_context(|| fail(&meas.0))?;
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
