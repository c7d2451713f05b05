//! The MCAP side of the log: compressed chunks of CDR messages on topic `/puma/servo/tick`
//! with the record's ROS 2 message definition as schema (Foxglove Studio decodes `ros2msg` +
//! `cdr` without plugins), a chunk index and a summary so readers can seek. With rotation the
//! files are `<stem>-000001.mcap`, `<stem>-000002.mcap`, ... (numbers continue after the
//! highest already in the folder, so a restarted program never overwrites), a file is closed
//! at the first chunk boundary past the size limit and the next record opens the next file, and
//! the oldest files are deleted beyond the retention limits. Each file also carries the ROS 2
//! topics of [`super::ros_topics`] (`/robot_description`, `/joint_states`, `/tf`).

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use serde::Serialize;

use super::columns::{encode_cdr, Layout};
use super::record::TickRecord;
use super::ros_topics::{RosChannels, RosTopics};

/// Topic of the tick messages.
pub const TOPIC: &str = "/puma/servo/tick";
/// Schema name of the tick messages (a ROS 2 type name, as Foxglove expects for `ros2msg`).
pub const SCHEMA_NAME: &str = "puma_msgs/msg/ServoTick";

/// Chunk compression.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    /// Uncompressed chunks.
    None,
    /// LZ4 frames: faster, larger.
    Lz4,
    /// Zstandard: the default; it makes the tick log about half the size of LZ4's
    /// (see the README's log figures).
    #[default]
    Zstd,
}

impl std::str::FromStr for Compression {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(Compression::None),
            "lz4" => Ok(Compression::Lz4),
            "zstd" => Ok(Compression::Zstd),
            other => Err(format!("{other:?}: expected zstd, lz4 or none")),
        }
    }
}

impl Compression {
    fn to_mcap(self) -> Option<mcap::Compression> {
        match self {
            Compression::None => None,
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::Zstd => Some(mcap::Compression::Zstd),
        }
    }
}

/// When to start a new file and which old ones to delete.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Rotation {
    /// A file is closed at the first chunk boundary at or past this size (bytes).
    pub max_file_bytes: u64,
    /// The oldest files are deleted while all the log files in the folder (this run's and
    /// earlier runs') together exceed this (bytes). The file being written is never deleted.
    pub max_total_bytes: u64,
    /// ... or while there are more files than this.
    pub max_files: usize,
}

impl Default for Rotation {
    /// 64 MiB files (a few minutes of ticks at 1 kHz: Foxglove opens one at once, and a crash
    /// loses at most the open file's summary), 2 GiB in all (hours at 1 kHz), 1000 files.
    fn default() -> Self {
        Self {
            max_file_bytes: 64 << 20,
            max_total_bytes: 2 << 30,
            max_files: 1000,
        }
    }
}

impl Rotation {
    /// Checks the limits, naming the one that is wrong.
    pub fn validate(&self) -> Result<(), String> {
        if self.max_file_bytes < 4096 {
            return Err(format!(
                "log file size limit {} bytes: must be at least 4096",
                self.max_file_bytes
            ));
        }
        if self.max_total_bytes < self.max_file_bytes {
            return Err(format!(
                "log total size limit {} bytes: must be at least the file size limit ({} bytes)",
                self.max_total_bytes, self.max_file_bytes
            ));
        }
        if self.max_files < 1 {
            return Err("log file count limit 0: must be at least 1".into());
        }
        Ok(())
    }
}

/// Uncompressed bytes per chunk: 1 MiB (about 2 s of ticks at 1 kHz) compresses within a few
/// per cent of larger chunks, keeps what a crash loses small, and lets Foxglove seek finely.
/// Small size limits (tests) get smaller chunks so a file holds several.
fn chunk_bytes(rotation: Option<&Rotation>) -> u64 {
    let full = 1 << 20;
    match rotation {
        Some(r) => (r.max_file_bytes / 8).clamp(1024, full),
        None => full,
    }
}

/// The file under the MCAP writer: counts the bytes that reach it (its length, for the size
/// limit) and keeps the first I/O error instead of passing it up. After an error it discards
/// everything: the mcap crate's writer can be left in a state that panics when an error
/// reaches it mid-chunk, so it never sees one; `McapOut` checks `failed` after each call.
struct Counted {
    inner: BufWriter<File>,
    pos: u64,
    len: Arc<AtomicU64>,
    failed: Arc<Mutex<Option<std::io::Error>>>,
}

impl Counted {
    fn fail(&self, e: std::io::Error) {
        let mut slot = self.failed.lock().unwrap_or_else(|p| p.into_inner());
        slot.get_or_insert(e);
    }
    fn has_failed(&self) -> bool {
        self.failed
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .is_some()
    }
}

impl Write for Counted {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if !self.has_failed() {
            if let Err(e) = self.inner.write_all(buf) {
                self.fail(e);
            }
        }
        // After a failure the position still moves as if the bytes were written: the mcap
        // writer checks its positions.
        self.pos += buf.len() as u64;
        self.len.fetch_max(self.pos, Ordering::Relaxed);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        if !self.has_failed() {
            if let Err(e) = self.inner.flush() {
                self.fail(e);
            }
        }
        Ok(())
    }
}

impl Seek for Counted {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        let len = self.len.load(Ordering::Relaxed);
        let target = match to {
            SeekFrom::Start(p) => Some(p),
            SeekFrom::Current(d) => self.pos.checked_add_signed(d),
            SeekFrom::End(d) => len.checked_add_signed(d),
        };
        let Some(target) = target else {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "seek before the start of the file",
            ));
        };
        if !self.has_failed() {
            if let Err(e) = self.inner.seek(SeekFrom::Start(target)) {
                self.fail(e);
            }
        }
        self.pos = target;
        self.len.fetch_max(target, Ordering::Relaxed);
        Ok(target)
    }
}

/// One open MCAP file.
struct OpenFile {
    writer: mcap::Writer<Counted>,
    channel: u16,
    ros: Option<RosChannels>,
    path: PathBuf,
    len: Arc<AtomicU64>,
    failed: Arc<Mutex<Option<std::io::Error>>>,
    records: u64,
}

impl OpenFile {
    /// The first I/O error the file met, if any (taken).
    fn take_error(&self) -> Option<std::io::Error> {
        self.failed.lock().unwrap_or_else(|p| p.into_inner()).take()
    }
}

/// What became of a closed file.
pub struct Closed {
    /// Its path.
    pub path: PathBuf,
    /// Records in it.
    pub records: u64,
    /// Its size (bytes).
    pub bytes: u64,
}

/// Writes the tick log to one MCAP file or a rotating series.
pub struct McapOut {
    base: PathBuf,
    rotation: Option<Rotation>,
    compression: Compression,
    schema: String,
    ros: Option<RosTopics>,
    open: Option<OpenFile>,
    next_index: u64,
    sequence: u32,
    buf: Vec<u8>,
    deleted: Vec<PathBuf>,
    retention_errors: Vec<std::io::Error>,
}

/// A write that failed.
#[derive(Debug)]
pub struct Failure {
    /// What went wrong, with the path.
    pub error: std::io::Error,
    /// Records lost with the file (including the one being written).
    pub lost: u64,
}

impl McapOut {
    /// Prepares the output (creating the folder); the first file opens with the first record.
    /// Errors name the path.
    pub fn new(
        base: &Path,
        rotation: Option<Rotation>,
        compression: Compression,
        layout: &Layout,
        ros: Option<RosTopics>,
    ) -> std::io::Result<McapOut> {
        if let Some(r) = &rotation {
            r.validate()
                .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
        }
        let dir = parent_dir(base);
        std::fs::create_dir_all(&dir).map_err(|e| with_path(e, "creating the log folder", &dir))?;
        let next_index = match &rotation {
            Some(_) => {
                series(base)
                    .map_err(|e| with_path(e, "listing the log folder", &dir))?
                    .last()
                    .map_or(0, |(n, _)| *n)
                    + 1
            }
            None => 0,
        };
        Ok(McapOut {
            base: base.to_path_buf(),
            rotation,
            compression,
            schema: layout.ros2msg(),
            ros,
            open: None,
            next_index,
            sequence: 0,
            buf: Vec::with_capacity(1024),
            deleted: Vec::new(),
            retention_errors: Vec::new(),
        })
    }

    /// The path the next file will have.
    pub fn next_path(&self) -> PathBuf {
        match self.rotation {
            Some(_) => numbered(&self.base, self.next_index),
            None => self.base.clone(),
        }
    }

    /// Whether this output can open another file after an error (a rotating series can; a
    /// single file would be overwritten).
    pub fn rotating(&self) -> bool {
        self.rotation.is_some()
    }

    /// The open file's path.
    pub fn open_path(&self) -> Option<&Path> {
        self.open.as_ref().map(|f| f.path.as_path())
    }

    /// Records written to the open file so far.
    pub fn open_records(&self) -> u64 {
        self.open.as_ref().map_or(0, |f| f.records)
    }

    /// Writes one record (opening a file if none is open), and the ROS 2 topics it brings.
    /// When the file reaches its size limit it is closed and returned; the next record opens
    /// the next file. On an error the open file is abandoned and the failure says how many
    /// records it took with it.
    pub fn write(&mut self, record: &TickRecord, time_ns: u64) -> Result<Option<Closed>, Failure> {
        if self.open.is_none() {
            let file = self
                .open_next()
                .map_err(|error| Failure { error, lost: 1 })?;
            self.open = Some(file);
        }
        let file = self.open.as_mut().expect("opened above");
        // CDR with the 4-byte little-endian encapsulation header ROS 2 and Foxglove expect.
        // (Our encoder, not the cdr-encoding crate's, because it narrows floats by field name;
        // a unit test checks the two agree byte for byte without narrowing.)
        self.buf.clear();
        self.buf.extend_from_slice(&[0, 1, 0, 0]);
        let written = encode_cdr(record, true, &mut self.buf)
            .map_err(std::io::Error::other)
            .and_then(|()| {
                file.writer
                    .write_to_known_channel(
                        &mcap::records::MessageHeader {
                            channel_id: file.channel,
                            sequence: self.sequence,
                            log_time: time_ns,
                            publish_time: time_ns,
                        },
                        &self.buf,
                    )
                    .map_err(|e| mcap_error(e, &file.path))
            });
        let written = written.and_then(|()| {
            let (Some(topics), Some(channels)) = (&self.ros, file.ros.as_mut()) else {
                return Ok(());
            };
            let writer = &mut file.writer;
            let path = &file.path;
            let sequence = self.sequence;
            topics.messages(channels, record, &mut self.buf, |m| {
                writer
                    .write_to_known_channel(
                        &mcap::records::MessageHeader {
                            channel_id: m.channel,
                            sequence,
                            log_time: time_ns,
                            publish_time: time_ns,
                        },
                        m.bytes,
                    )
                    .map_err(|e| mcap_error(e, path))
            })
        });
        let written = written.and_then(|()| match file.take_error() {
            Some(e) => Err(with_path(e, "writing", &file.path)),
            None => Ok(()),
        });
        if let Err(error) = written {
            let lost = self.abandon().map_or(0, |(_, n)| n) + 1;
            return Err(Failure { error, lost });
        }
        self.sequence = self.sequence.wrapping_add(1);
        file.records += 1;
        let full = self
            .rotation
            .is_some_and(|r| file.len.load(Ordering::Relaxed) >= r.max_file_bytes);
        if full {
            return self.close().map(Some);
        }
        Ok(None)
    }

    /// Closes the open file (summary, index, flush, sync), if any.
    pub fn close(&mut self) -> Result<Closed, Failure> {
        let Some(mut file) = self.open.take() else {
            return Ok(Closed {
                path: self.next_path(),
                records: 0,
                bytes: 0,
            });
        };
        let lost = file.records;
        let path = file.path.clone();
        let fail = |error| Failure { error, lost };
        if let Err(e) = file.writer.finish() {
            return Err(fail(mcap_error(e, &path)));
        }
        let mut counted = file.writer.into_inner();
        if let Some(e) = file.failed.lock().unwrap_or_else(|p| p.into_inner()).take() {
            return Err(fail(with_path(e, "writing", &path)));
        }
        counted
            .inner
            .flush()
            .and_then(|()| counted.inner.get_ref().sync_data())
            .map_err(|e| fail(with_path(e, "writing", &path)))?;
        if !path.exists() {
            return Err(fail(std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!("{} was removed while it was written", path.display()),
            )));
        }
        Ok(Closed {
            bytes: file.len.load(Ordering::Relaxed),
            path,
            records: file.records,
        })
    }

    /// Forgets the open file after an error (its records are lost; it stays on disk as far as
    /// it was written).
    fn abandon(&mut self) -> Option<(PathBuf, u64)> {
        self.open.take().map(|f| {
            let records = f.records;
            let path = f.path.clone();
            // The writer sees no errors (`Counted` keeps them), so closing it is safe; the
            // failed file discards what it is given.
            drop(f.writer);
            (path, records)
        })
    }

    /// What retention did since the last call: files deleted, and errors deleting.
    pub fn take_retention(&mut self) -> (Vec<PathBuf>, Vec<std::io::Error>) {
        (
            std::mem::take(&mut self.deleted),
            std::mem::take(&mut self.retention_errors),
        )
    }

    /// Deletes the oldest files of the series until one more file of the size limit fits
    /// within the retention limits (so the limits hold with the file about to open). Returns
    /// the deleted paths.
    fn apply_retention(&self) -> std::io::Result<Vec<PathBuf>> {
        let Some(r) = self.rotation else {
            return Ok(Vec::new());
        };
        let dir = parent_dir(&self.base);
        let mut files = Vec::new();
        for (_, path) in series(&self.base).map_err(|e| with_path(e, "listing", &dir))? {
            let bytes = std::fs::metadata(&path)
                .map_err(|e| with_path(e, "reading the size of", &path))?
                .len();
            files.push((path, bytes));
        }
        let mut total: u64 = files.iter().map(|(_, b)| b).sum::<u64>() + r.max_file_bytes;
        let mut count = files.len() + 1;
        let mut deleted = Vec::new();
        for (path, bytes) in files {
            if total <= r.max_total_bytes && count <= r.max_files {
                break;
            }
            std::fs::remove_file(&path).map_err(|e| with_path(e, "deleting", &path))?;
            total -= bytes;
            count -= 1;
            deleted.push(path);
        }
        Ok(deleted)
    }

    fn open_next(&mut self) -> std::io::Result<OpenFile> {
        match self.apply_retention() {
            Ok(deleted) => self.deleted.extend(deleted),
            // Not a reason to stop logging: reported, and tried again at the next file.
            Err(e) => self.retention_errors.push(e),
        }
        let path = self.next_path();
        self.next_index += 1;
        let file = File::create(&path).map_err(|e| with_path(e, "creating", &path))?;
        let len = Arc::new(AtomicU64::new(0));
        let failed = Arc::new(Mutex::new(None));
        let counted = Counted {
            inner: BufWriter::with_capacity(256 << 10, file),
            pos: 0,
            len: len.clone(),
            failed: failed.clone(),
        };
        let mut writer = mcap::WriteOptions::new()
            .compression(self.compression.to_mcap())
            .chunk_size(Some(chunk_bytes(self.rotation.as_ref())))
            .library(concat!("openpuma ", env!("CARGO_PKG_VERSION")))
            .create(counted)
            .map_err(|e| mcap_error(e, &path))?;
        let schema = writer
            .add_schema(SCHEMA_NAME, "ros2msg", self.schema.as_bytes())
            .map_err(|e| mcap_error(e, &path))?;
        let channel = writer
            .add_channel(schema, TOPIC, "cdr", &Default::default())
            .map_err(|e| mcap_error(e, &path))?;
        let ros = match &self.ros {
            Some(topics) => Some(
                topics
                    .add_channels(&mut writer)
                    .map_err(|e| mcap_error(e, &path))?,
            ),
            None => None,
        };
        if let Some(e) = failed.lock().unwrap_or_else(|p| p.into_inner()).take() {
            return Err(with_path(e, "writing", &path));
        }
        Ok(OpenFile {
            writer,
            channel,
            ros,
            path,
            len,
            failed,
            records: 0,
        })
    }
}

/// `dir/stem-000042.mcap` for `dir/stem.mcap` and 42.
pub fn numbered(base: &Path, index: u64) -> PathBuf {
    let stem = base.file_stem().and_then(|s| s.to_str()).unwrap_or("run");
    parent_dir(base).join(format!("{stem}-{index:06}.mcap"))
}

/// The files of `base`'s series in the folder, oldest (lowest number) first.
pub fn series(base: &Path) -> std::io::Result<Vec<(u64, PathBuf)>> {
    let stem = base.file_stem().and_then(|s| s.to_str()).unwrap_or("run");
    let dir = parent_dir(base);
    let mut found = Vec::new();
    for entry in std::fs::read_dir(&dir)? {
        let path = entry?.path();
        let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
            continue;
        };
        let number = name
            .strip_prefix(stem)
            .and_then(|r| r.strip_prefix('-'))
            .and_then(|r| r.strip_suffix(".mcap"))
            .filter(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
            .and_then(|d| d.parse::<u64>().ok());
        if let Some(n) = number {
            found.push((n, path));
        }
    }
    found.sort();
    Ok(found)
}

fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

fn with_path(e: std::io::Error, doing: &str, path: &Path) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{doing} {}: {e}", path.display()))
}

fn mcap_error(e: mcap::McapError, path: &Path) -> std::io::Error {
    match e {
        mcap::McapError::Io(io) => with_path(io, "writing", path),
        other => std::io::Error::other(format!("writing {}: {other}", path.display())),
    }
}
