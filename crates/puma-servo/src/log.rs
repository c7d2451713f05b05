//! Every tick's record goes into a bounded lock-free single-producer/single-consumer ring
//! (`rtrb`); a non-real-time thread drains it to an MCAP file (Foxglove Studio opens it:
//! JSON-encoded messages with a JSON schema on topic `/puma/servo/tick`) and optionally CSV.
//! When the ring is full the record is dropped and counted: the count is in every summary,
//! never silent.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use puma_hw::N_JOINTS;
use serde::Serialize;

/// One tick, as logged. Plain data: pushing it never allocates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TickRecord {
    /// Tick number since the loop started.
    pub tick: u64,
    /// Arm clock time (s).
    pub t_s: f64,
    /// Servo state name.
    pub state: &'static str,
    /// Controller name.
    pub controller: &'static str,
    /// Desired joint angles (rad).
    pub q_des: [f64; N_JOINTS],
    /// Desired joint velocities (rad/s).
    pub qd_des: [f64; N_JOINTS],
    /// Desired joint accelerations (rad/s^2).
    pub qdd_des: [f64; N_JOINTS],
    /// Measured joint angles (rad).
    pub q: [f64; N_JOINTS],
    /// Measured joint velocities (rad/s).
    pub qd: [f64; N_JOINTS],
    /// Measured joint accelerations: the filtered velocity differenced over the tick (rad/s^2).
    pub qdd: [f64; N_JOINTS],
    /// Tracking error q_des - q (rad).
    pub error: [f64; N_JOINTS],
    /// Commanded joint torque after the supervisor's clipping (N m).
    pub tau: [f64; N_JOINTS],
    /// DAC codes written.
    pub dac: [i16; N_JOINTS],
    /// External joint torque estimated by the momentum observer (N m).
    pub external_nm: [f64; N_JOINTS],
    /// Start lateness of this tick (us).
    pub lateness_us: f64,
    /// Compute time of the previous tick (us).
    pub compute_us: f64,
    /// Fault reason when in a fault or stopping for one, else empty.
    pub fault: &'static str,
}

/// The real-time side: pushes records, counting those that do not fit.
pub struct LogProducer {
    ring: rtrb::Producer<TickRecord>,
    dropped: Arc<AtomicU64>,
    pushed: u64,
}

impl LogProducer {
    /// Pushes a record; never blocks or allocates. A full ring drops it and counts it.
    #[inline]
    pub fn push(&mut self, record: TickRecord) {
        if self.ring.push(record).is_ok() {
            self.pushed += 1;
        } else {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Records dropped so far because the ring was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Records accepted so far.
    pub fn pushed(&self) -> u64 {
        self.pushed
    }
}

/// What a drained log holds.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct LogSummary {
    /// Records written to the files.
    pub written: u64,
    /// Records dropped because the ring was full.
    pub dropped: u64,
    /// The MCAP file.
    pub mcap: Option<PathBuf>,
    /// The CSV file.
    pub csv: Option<PathBuf>,
}

/// The non-real-time side: a thread draining the ring into files.
pub struct LogDrain {
    handle: Option<JoinHandle<std::io::Result<u64>>>,
    stop: Arc<AtomicBool>,
    dropped: Arc<AtomicU64>,
    mcap: Option<PathBuf>,
    csv: Option<PathBuf>,
}

/// Where to write.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LogFiles {
    /// MCAP path.
    pub mcap: Option<PathBuf>,
    /// CSV path.
    pub csv: Option<PathBuf>,
}

impl LogFiles {
    /// Both files in `dir`: `run.mcap` and `run.csv`.
    pub fn in_dir(dir: &Path) -> Self {
        Self {
            mcap: Some(dir.join("run.mcap")),
            csv: Some(dir.join("run.csv")),
        }
    }
}

const SCHEMA: &str = r#"{"type":"object","title":"puma servo tick","properties":{
"tick":{"type":"integer"},"t_s":{"type":"number"},"state":{"type":"string"},
"controller":{"type":"string"},"q_des":{"type":"array","items":{"type":"number"}},
"qd_des":{"type":"array","items":{"type":"number"}},"qdd_des":{"type":"array","items":{"type":"number"}},
"q":{"type":"array","items":{"type":"number"}},"qd":{"type":"array","items":{"type":"number"}},
"qdd":{"type":"array","items":{"type":"number"}},
"error":{"type":"array","items":{"type":"number"}},"tau":{"type":"array","items":{"type":"number"}},
"dac":{"type":"array","items":{"type":"integer"}},"external_nm":{"type":"array","items":{"type":"number"}},"lateness_us":{"type":"number"},
"compute_us":{"type":"number"},"fault":{"type":"string"}}}"#;

/// Creates the ring (capacity in records) and, if any file is asked for, the drain thread.
pub fn log_ring(capacity: usize, files: LogFiles) -> std::io::Result<(LogProducer, LogDrain)> {
    let (producer, mut consumer) = rtrb::RingBuffer::<TickRecord>::new(capacity);
    let dropped = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let mut mcap_writer = match &files.mcap {
        Some(path) => {
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir)?;
            }
            let mut w = mcap::Writer::new(BufWriter::new(File::create(path)?))
                .map_err(std::io::Error::other)?;
            let schema = w
                .add_schema("puma.ServoTick", "jsonschema", SCHEMA.as_bytes())
                .map_err(std::io::Error::other)?;
            let channel = w
                .add_channel(schema, "/puma/servo/tick", "json", &Default::default())
                .map_err(std::io::Error::other)?;
            Some((w, channel))
        }
        None => None,
    };
    let mut csv_writer = match &files.csv {
        Some(path) => {
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir)?;
            }
            let mut w = BufWriter::new(File::create(path)?);
            write_csv_header(&mut w)?;
            Some(w)
        }
        None => None,
    };
    let stop_flag = stop.clone();
    let handle = std::thread::Builder::new().name("puma-log".into()).spawn(
        move || -> std::io::Result<u64> {
            // Normal priority and off the loop's CPU, whoever spawned this thread.
            if let Some(m) = crate::rt::non_realtime_thread() {
                eprintln!("puma-log: {m}");
            }
            let mut written = 0u64;
            let mut sequence = 0u32;
            loop {
                let stopping = stop_flag.load(Ordering::Acquire);
                let mut any = false;
                while let Ok(record) = consumer.pop() {
                    any = true;
                    if let Some((w, channel)) = mcap_writer.as_mut() {
                        let data = serde_json::to_vec(&record).map_err(std::io::Error::other)?;
                        let time = (record.t_s * 1e9).max(0.0) as u64;
                        w.write_to_known_channel(
                            &mcap::records::MessageHeader {
                                channel_id: *channel,
                                sequence,
                                log_time: time,
                                publish_time: time,
                            },
                            &data,
                        )
                        .map_err(std::io::Error::other)?;
                        sequence = sequence.wrapping_add(1);
                    }
                    if let Some(w) = csv_writer.as_mut() {
                        write_csv_row(w, &record)?;
                    }
                    written += 1;
                }
                if stopping && consumer.is_empty() {
                    break;
                }
                if !any {
                    std::thread::sleep(std::time::Duration::from_millis(2));
                }
            }
            if let Some((mut w, _)) = mcap_writer {
                w.finish().map_err(std::io::Error::other)?;
            }
            if let Some(mut w) = csv_writer {
                w.flush()?;
            }
            Ok(written)
        },
    )?;
    Ok((
        LogProducer {
            ring: producer,
            dropped: dropped.clone(),
            pushed: 0,
        },
        LogDrain {
            handle: Some(handle),
            stop,
            dropped,
            mcap: files.mcap,
            csv: files.csv,
        },
    ))
}

impl LogDrain {
    /// Waits until everything pushed so far is written, closes the files, and reports. Call
    /// after the producer is done (or dropped).
    pub fn finish(mut self) -> std::io::Result<LogSummary> {
        self.stop.store(true, Ordering::Release);
        let written = match self.handle.take() {
            Some(h) => h
                .join()
                .map_err(|_| std::io::Error::other("log thread panicked"))??,
            None => 0,
        };
        Ok(LogSummary {
            written,
            dropped: self.dropped.load(Ordering::Relaxed),
            mcap: self.mcap.clone(),
            csv: self.csv.clone(),
        })
    }
}

fn write_csv_header(w: &mut impl Write) -> std::io::Result<()> {
    write!(w, "tick,t_s,state,controller")?;
    for name in [
        "q_des",
        "qd_des",
        "qdd_des",
        "q",
        "qd",
        "qdd",
        "error",
        "tau",
        "dac",
        "external_nm",
    ] {
        for j in 1..=N_JOINTS {
            write!(w, ",{name}{j}")?;
        }
    }
    writeln!(w, ",lateness_us,compute_us,fault")
}

fn write_csv_row(w: &mut impl Write, r: &TickRecord) -> std::io::Result<()> {
    write!(w, "{},{},{},{}", r.tick, r.t_s, r.state, r.controller)?;
    for a in [
        &r.q_des, &r.qd_des, &r.qdd_des, &r.q, &r.qd, &r.qdd, &r.error, &r.tau,
    ] {
        for v in a.iter() {
            write!(w, ",{v}")?;
        }
    }
    for v in r.dac.iter() {
        write!(w, ",{v}")?;
    }
    for v in r.external_nm.iter() {
        write!(w, ",{v}")?;
    }
    writeln!(w, ",{},{},{}", r.lateness_us, r.compute_us, r.fault)
}

/// Reads a CSV log back (tests and tools): one row per record, header first.
pub fn read_csv_rows(path: &Path) -> std::io::Result<Vec<Vec<String>>> {
    let text = std::fs::read_to_string(path)?;
    Ok(text
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect())
}
