//! The tick log. Every tick's record goes into a bounded lock-free ring (`ring`); a
//! non-real-time thread drains it (`drain`) to MCAP (`mcap_out`: zstd-compressed chunks of CDR
//! messages (floats as `float32` but the arm time) with their ROS 2 message definition as
//! schema, which Foxglove Studio decodes without plugins, beside the ROS 2 topics a player
//! shows the arm with (`ros_topics`); optionally rotating by size with retention limits) and
//! optionally CSV
//! (`csv_out`). The record's layout is derived once from `TickRecord` (`columns`); `read`
//! brings logs back. Every record is accounted for: written, dropped when the ring is full, or
//! unwritten after a write error, and the counts are in every summary, never silent.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::thread::JoinHandle;

pub mod columns;
mod csv_out;
mod drain;
pub mod mcap_out;
pub mod read;
mod record;
mod ring;
pub mod ros_topics;

pub use csv_out::read_csv_rows;
pub use drain::LogSummary;
pub use mcap_out::{Compression, Rotation};
pub use read::{log_files, read_mcap, read_mcaps, LogInfo, LogTable};
pub use record::TickRecord;
pub use ring::{LogCounters, LogProducer};
pub use ros_topics::RosTopics;

use columns::Layout;
use csv_out::CsvOut;
use drain::Drain;
use mcap_out::McapOut;

/// Where and how to write.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LogFiles {
    /// MCAP path; with `rotation`, the series `<stem>-000001.mcap`, ... beside it.
    pub mcap: Option<PathBuf>,
    /// CSV path.
    pub csv: Option<PathBuf>,
    /// Size-based rotation and retention of the MCAP files (`None`: one file at `mcap`).
    pub rotation: Option<Rotation>,
    /// MCAP chunk compression.
    pub compression: Compression,
}

impl LogFiles {
    /// Both files in `dir`: `run.mcap` and `run.csv`, one file each, for bounded runs.
    pub fn in_dir(dir: &Path) -> Self {
        Self {
            mcap: Some(dir.join("run.mcap")),
            csv: Some(dir.join("run.csv")),
            ..Self::default()
        }
    }

    /// A rotating MCAP series in `dir` (`run-000001.mcap`, ...) and no CSV, for long runs.
    pub fn rotating(dir: &Path, rotation: Rotation) -> Self {
        Self {
            mcap: Some(dir.join("run.mcap")),
            rotation: Some(rotation),
            ..Self::default()
        }
    }
}

/// The non-real-time side: the thread draining the ring into files.
pub struct LogDrain {
    handle: Option<JoinHandle<LogSummary>>,
    stop: Arc<AtomicBool>,
}

/// Creates the ring (capacity in records) and the drain thread; the MCAP files carry the ROS 2
/// topics `ros` describes, if given. Files and folders that cannot be created are an error
/// here, before the loop starts; later write errors are reported by the thread and in the
/// summary.
pub fn log_ring(
    capacity: usize,
    files: LogFiles,
    ros: Option<RosTopics>,
) -> std::io::Result<(LogProducer, LogDrain)> {
    let layout = Layout::of(&TickRecord::default()).map_err(std::io::Error::other)?;
    let stored = Layout::stored(&TickRecord::default()).map_err(std::io::Error::other)?;
    let mcap = match &files.mcap {
        Some(path) => Some(McapOut::new(
            path,
            files.rotation,
            files.compression,
            &stored,
            ros,
        )?),
        None => None,
    };
    let csv = match &files.csv {
        Some(path) => Some(CsvOut::create(path, &layout)?),
        None => None,
    };
    let (producer, consumer) = rtrb::RingBuffer::<TickRecord>::new(capacity);
    let counters = Arc::new(LogCounters::default());
    let stop = Arc::new(AtomicBool::new(false));
    let drain = Drain::new(mcap, csv, counters.clone());
    let stop_flag = stop.clone();
    let handle = std::thread::Builder::new()
        .name("puma-log".into())
        .spawn(move || {
            // Normal priority and off the loop's CPU, whoever spawned this thread; before it
            // touches the ring.
            if let Some(m) = crate::rt::non_realtime_thread() {
                eprintln!("puma-log: {m}");
            }
            drain.run(consumer, stop_flag)
        })?;
    Ok((
        LogProducer {
            ring: producer,
            counters,
            pushed: 0,
        },
        LogDrain {
            handle: Some(handle),
            stop,
        },
    ))
}

impl LogDrain {
    /// Waits until everything pushed so far is written, closes the files, and reports. Call
    /// after the producer is done (or dropped). Write errors do not make this fail: they are in
    /// the summary (`write_errors`, `errors`, `unwritten`).
    pub fn finish(mut self) -> std::io::Result<LogSummary> {
        self.stop.store(true, std::sync::atomic::Ordering::Release);
        match self.handle.take() {
            Some(h) => h
                .join()
                .map_err(|_| std::io::Error::other("the log thread panicked")),
            None => Err(std::io::Error::other("the log was already finished")),
        }
    }
}

/// A drain dropped without [`LogDrain::finish`] (a loop dropped on an error path, or one that
/// never wrote files) still writes what the ring holds and closes its files, and its thread
/// ends: without this the thread would nap forever and keep the ring's memory alive.
impl Drop for LogDrain {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Release);
        if let Some(h) = self.handle.take() {
            if h.join().is_err() {
                eprintln!("puma-log: the log thread panicked; its files may be incomplete");
            }
        }
    }
}
