//! The non-real-time side of the log: the thread that drains the ring into the outputs, and the
//! accounting that makes every record end up counted: written, dropped (ring full) or
//! unwritten (a write error). A write error (disk full, permission, a vanished folder) is
//! printed on standard error when it happens and kept for the summary; the thread keeps
//! draining so the loop never notices, and a rotating MCAP output tries a new file once a
//! second. Rotation closes one file and opens the next between two records, so none is lost
//! or written twice.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::Serialize;

use super::csv_out::CsvOut;
use super::mcap_out::McapOut;
use super::ring::LogCounters;
use super::TickRecord;

/// How many error messages a summary keeps (the count is always complete).
const KEPT_ERRORS: usize = 10;
/// How long a rotating output waits after an error before it tries a new file.
const RETRY_AFTER: Duration = Duration::from_secs(1);
/// How long the thread sleeps when the ring is empty: at 10 kHz the default 65 536-record
/// ring holds 6.5 s, so 2 ms naps never let it fill.
const IDLE_NAP: Duration = Duration::from_millis(2);

/// What a drained log holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LogSummary {
    /// Records written to every requested file (records taken from the ring less `unwritten`).
    pub written: u64,
    /// Records dropped because the ring was full.
    pub dropped: u64,
    /// Records taken from the ring but missing from some file because of a write error (the
    /// largest loss of any one output).
    pub unwritten: u64,
    /// Write errors met (each printed on standard error when it happened).
    pub write_errors: u64,
    /// The first error messages.
    pub errors: Vec<String>,
    /// The MCAP file (the first of this run's series when rotating).
    pub mcap: Option<PathBuf>,
    /// This run's MCAP files still on disk, in order.
    pub mcap_files: Vec<PathBuf>,
    /// Files deleted by the retention limits during this run.
    pub deleted: Vec<PathBuf>,
    /// The CSV file.
    pub csv: Option<PathBuf>,
    /// Bytes on disk of this run's files (MCAP and CSV) at the end.
    pub bytes: u64,
    /// Time the drain thread spent encoding and writing (s), for its throughput.
    pub drain_busy_s: f64,
}

impl LogSummary {
    /// Records the drain thread handles per second of its busy time.
    pub fn drain_records_per_s(&self) -> f64 {
        let handled = self.written + self.unwritten;
        if self.drain_busy_s > 0.0 {
            handled as f64 / self.drain_busy_s
        } else {
            0.0
        }
    }
}

/// The drain's state: outputs and the accounting.
pub(super) struct Drain {
    pub(super) mcap: Option<McapOut>,
    pub(super) csv: Option<CsvOut>,
    pub(super) csv_path: Option<PathBuf>,
    pub(super) counters: Arc<LogCounters>,
    /// Records taken from the ring.
    taken: u64,
    lost_mcap: u64,
    lost_csv: u64,
    csv_failed: bool,
    mcap_dead: bool,
    retry_at: Option<Instant>,
    first_mcap: Option<PathBuf>,
    files: Vec<PathBuf>,
    deleted: Vec<PathBuf>,
    errors: Vec<String>,
    busy: Duration,
}

impl Drain {
    pub(super) fn new(
        mcap: Option<McapOut>,
        csv: Option<CsvOut>,
        counters: Arc<LogCounters>,
    ) -> Drain {
        Drain {
            first_mcap: mcap.as_ref().map(|m| m.next_path()),
            csv_path: csv.as_ref().map(|c| c.path().to_path_buf()),
            mcap,
            csv,
            counters,
            taken: 0,
            lost_mcap: 0,
            lost_csv: 0,
            csv_failed: false,
            mcap_dead: false,
            retry_at: None,
            files: Vec::new(),
            deleted: Vec::new(),
            errors: Vec::new(),
            busy: Duration::ZERO,
        }
    }

    /// Drains the ring until `stop` is set and the ring is empty, then closes the files.
    pub(super) fn run(
        mut self,
        mut ring: rtrb::Consumer<TickRecord>,
        stop: Arc<AtomicBool>,
    ) -> LogSummary {
        loop {
            // A producer that is gone pushes nothing more: drain what is left and end.
            let stopping = stop.load(Ordering::Acquire) || ring.is_abandoned();
            if ring.is_empty() {
                if stopping {
                    break;
                }
                std::thread::sleep(IDLE_NAP);
                continue;
            }
            let started = Instant::now();
            while let Ok(record) = ring.pop() {
                self.handle(&record);
            }
            self.busy += started.elapsed();
        }
        self.finish()
    }

    /// Writes one record to every output, accounting for failures.
    pub(super) fn handle(&mut self, record: &TickRecord) {
        self.taken += 1;
        if let Some(mcap) = self.mcap.as_mut() {
            let waiting = self.retry_at.is_some_and(|t| Instant::now() < t);
            if self.mcap_dead || waiting {
                self.lost_mcap += 1;
            } else {
                self.retry_at = None;
                let opening = mcap.open_path().is_none();
                let path = mcap.next_path();
                // Arm time in ns: MCAP's log time, so Foxglove's timeline is the arm's clock.
                let time_ns = (record.t_s * 1e9).max(0.0) as u64;
                let result = mcap.write(record, time_ns);
                let rotating = mcap.rotating();
                if opening {
                    let (deleted, errors) = mcap.take_retention();
                    self.files.retain(|f| !deleted.contains(f));
                    self.deleted.extend(deleted);
                    for e in errors {
                        self.error(format!("retention: {e}"));
                    }
                }
                match result {
                    Ok(_) => {
                        if opening {
                            self.files.push(path);
                        }
                    }
                    Err(failure) => {
                        if opening && failure.lost > 1 {
                            self.files.push(path);
                        }
                        self.lost_mcap += failure.lost;
                        let next = if rotating {
                            "a new file is tried in 1 s"
                        } else {
                            "the MCAP log stops here"
                        };
                        self.error(format!(
                            "{}: {} records of this file are lost; {next}",
                            failure.error, failure.lost
                        ));
                        if rotating {
                            self.retry_at = Some(Instant::now() + RETRY_AFTER);
                        } else {
                            self.mcap_dead = true;
                        }
                    }
                }
            }
        }
        if let Some(csv) = self.csv.as_mut() {
            if let Err(e) = csv.write(record) {
                let lost = csv.records + 1;
                self.lost_csv += lost;
                self.csv = None;
                self.csv_failed = true;
                self.error(format!(
                    "{e}: the CSV log stops here ({lost} rows not sure to be on disk)"
                ));
            }
        } else if self.csv_failed {
            self.lost_csv += 1;
        }
        self.counters
            .unwritten
            .store(self.lost_mcap.max(self.lost_csv), Ordering::Relaxed);
    }

    fn error(&mut self, message: String) {
        eprintln!("puma-log: {message}");
        self.counters.write_errors.fetch_add(1, Ordering::Relaxed);
        if self.errors.len() < KEPT_ERRORS {
            self.errors.push(message);
        }
    }

    /// Closes the outputs and reports.
    pub(super) fn finish(mut self) -> LogSummary {
        let started = Instant::now();
        if let Some(mut mcap) = self.mcap.take() {
            if let Err(failure) = mcap.close() {
                self.lost_mcap += failure.lost;
                self.error(format!(
                    "{}: {} records of this file are lost",
                    failure.error, failure.lost
                ));
            }
        }
        if let Some(csv) = self.csv.take() {
            let rows = csv.records;
            if let Err(e) = csv.close() {
                self.lost_csv += rows;
                self.error(format!("{e}: {rows} rows not sure to be on disk"));
            }
        }
        self.busy += started.elapsed();
        let unwritten = self.lost_mcap.max(self.lost_csv);
        self.counters.unwritten.store(unwritten, Ordering::Relaxed);
        // Files removed by someone else meanwhile are not this run's files any more.
        self.files.retain(|f| f.exists());
        let size = |p: &PathBuf| std::fs::metadata(p).map_or(0, |m| m.len());
        let bytes =
            self.files.iter().map(size).sum::<u64>() + self.csv_path.iter().map(size).sum::<u64>();
        LogSummary {
            written: self.taken - unwritten,
            dropped: self.counters.dropped.load(Ordering::Relaxed),
            unwritten,
            write_errors: self.counters.write_errors.load(Ordering::Relaxed),
            errors: self.errors,
            mcap: self.first_mcap,
            mcap_files: self.files,
            deleted: self.deleted,
            csv: self.csv_path,
            bytes,
            drain_busy_s: self.busy.as_secs_f64(),
        }
    }
}
