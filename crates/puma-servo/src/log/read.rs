//! Reading tick logs back from MCAP: every message of the tick topic, decoded with the schema
//! stored in the file (so a file written before a field was added still reads), as a table of
//! columns named as the CSV's. For tests, `puma log export-csv` and tools.

use std::path::{Path, PathBuf};

use super::columns::{Cell, Layout};
use super::mcap_out::{series, TOPIC};

/// Decoded tick messages.
#[derive(Debug, Clone, PartialEq)]
pub struct LogTable {
    /// Column names (`tick`, `t_s`, ..., `q_des1`, ...).
    pub columns: Vec<String>,
    /// One row per message, in file order.
    pub rows: Vec<Vec<Cell>>,
}

impl LogTable {
    /// The index of a column, or an error naming it.
    pub fn column(&self, name: &str) -> std::io::Result<usize> {
        self.columns.iter().position(|c| c == name).ok_or_else(|| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("the log has no column {name:?}"),
            )
        })
    }
}

fn invalid(path: &Path, what: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidData,
        format!("{}: {what}", path.display()),
    )
}

/// Reads the tick messages of one MCAP file.
pub fn read_mcap(path: &Path) -> std::io::Result<LogTable> {
    let bytes = std::fs::read(path)
        .map_err(|e| std::io::Error::new(e.kind(), format!("reading {}: {e}", path.display())))?;
    let mut layout: Option<(u64, Layout)> = None;
    let mut table = LogTable {
        columns: Vec::new(),
        rows: Vec::new(),
    };
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| invalid(path, e))?;
    for (n, message) in stream.enumerate() {
        let message = message.map_err(|e| invalid(path, format!("message {n}: {e}")))?;
        if message.channel.topic != TOPIC {
            continue;
        }
        let schema = message
            .channel
            .schema
            .as_ref()
            .ok_or_else(|| invalid(path, "tick channel without a schema"))?;
        if schema.encoding != "ros2msg" || message.channel.message_encoding != "cdr" {
            return Err(invalid(
                path,
                format!(
                    "tick messages are {} with a {} schema; this reader decodes cdr with ros2msg",
                    message.channel.message_encoding, schema.encoding
                ),
            ));
        }
        if layout.as_ref().map(|(id, _)| *id) != Some(schema.id.into()) {
            let text = std::str::from_utf8(&schema.data)
                .map_err(|_| invalid(path, "schema is not UTF-8 text"))?;
            let l = Layout::from_ros2msg(text).map_err(|e| invalid(path, e))?;
            let columns = l.column_names();
            if !table.columns.is_empty() && table.columns != columns {
                return Err(invalid(path, "tick schema changes within the file"));
            }
            table.columns = columns;
            layout = Some((schema.id.into(), l));
        }
        let (_, l) = layout.as_ref().expect("set above");
        let row = l
            .decode_cdr(&message.data)
            .map_err(|e| invalid(path, format!("message {n}: {e}")))?;
        table.rows.push(row);
    }
    Ok(table)
}

/// The log files a path stands for: a `.mcap` file itself, or every `run-NNNNNN.mcap` (oldest
/// first) and then `run.mcap` in a folder.
pub fn log_files(path: &Path) -> std::io::Result<Vec<PathBuf>> {
    if !path.is_dir() {
        return Ok(vec![path.to_path_buf()]);
    }
    let base = path.join("run.mcap");
    let mut files: Vec<PathBuf> = series(&base)
        .map_err(|e| std::io::Error::new(e.kind(), format!("listing {}: {e}", path.display())))?
        .into_iter()
        .map(|(_, p)| p)
        .collect();
    if base.exists() {
        files.push(base);
    }
    if files.is_empty() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::NotFound,
            format!("{}: no run-NNNNNN.mcap or run.mcap in it", path.display()),
        ));
    }
    Ok(files)
}

/// Reads and concatenates several files (their columns must agree).
pub fn read_mcaps(paths: &[PathBuf]) -> std::io::Result<LogTable> {
    let mut all = LogTable {
        columns: Vec::new(),
        rows: Vec::new(),
    };
    for path in paths {
        let t = read_mcap(path)?;
        if t.rows.is_empty() {
            continue;
        }
        if !all.columns.is_empty() && all.columns != t.columns {
            return Err(invalid(path, "its columns differ from the previous file's"));
        }
        all.columns = t.columns;
        all.rows.extend(t.rows);
    }
    Ok(all)
}

/// A log's summary: tick continuity (a tick number not one more than the previous is a gap of
/// missing ticks, or a repeat), its span of arm time, and per joint the tracking error
/// (`error` = q_des - q) and torque figures over every record.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LogInfo {
    /// Records read.
    pub records: usize,
    /// First tick number.
    pub first_tick: u64,
    /// Last tick number.
    pub last_tick: u64,
    /// Ticks missing between records.
    pub missing_ticks: u64,
    /// Records whose tick did not increase.
    pub repeated_ticks: u64,
    /// Arm time from the first record to the last (s).
    pub duration_s: f64,
    /// Per joint, the RMS tracking error (rad).
    pub rms_error_rad: [f64; 6],
    /// Per joint, the largest tracking error (rad).
    pub max_error_rad: [f64; 6],
    /// Per joint, the largest commanded torque (N m).
    pub peak_torque_nm: [f64; 6],
    /// Records in `fault` or `emergency-stop`.
    pub fault_records: usize,
}

impl LogTable {
    /// The summary of these records.
    pub fn info(&self) -> std::io::Result<LogInfo> {
        let tick = self.column("tick")?;
        let t = self.column("t_s")?;
        let state = self.column("state")?;
        let errors = (1..=6)
            .map(|j| self.column(&format!("error{j}")))
            .collect::<std::io::Result<Vec<_>>>()?;
        let torques = (1..=6)
            .map(|j| self.column(&format!("tau{j}")))
            .collect::<std::io::Result<Vec<_>>>()?;
        let value = |row: &Vec<Cell>, i: usize| {
            row[i].as_f64().ok_or_else(|| {
                std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!("column {} is not a number", self.columns[i]),
                )
            })
        };
        let mut out = LogInfo {
            records: self.rows.len(),
            first_tick: 0,
            last_tick: 0,
            missing_ticks: 0,
            repeated_ticks: 0,
            duration_s: 0.0,
            rms_error_rad: [0.0; 6],
            max_error_rad: [0.0; 6],
            peak_torque_nm: [0.0; 6],
            fault_records: 0,
        };
        let mut previous: Option<u64> = None;
        let mut sum_squares = [0.0; 6];
        for row in &self.rows {
            let k = value(row, tick)? as u64;
            match previous {
                None => out.first_tick = k,
                Some(p) if k > p => out.missing_ticks += k - p - 1,
                Some(_) => out.repeated_ticks += 1,
            }
            previous = Some(k);
            out.last_tick = k;
            for j in 0..6 {
                let e = value(row, errors[j])?;
                sum_squares[j] += e * e;
                out.max_error_rad[j] = out.max_error_rad[j].max(e.abs());
                out.peak_torque_nm[j] = out.peak_torque_nm[j].max(value(row, torques[j])?.abs());
            }
            if matches!(&row[state], Cell::Str(s) if s == "fault" || s == "emergency-stop") {
                out.fault_records += 1;
            }
        }
        if let (Some(first), Some(last)) = (self.rows.first(), self.rows.last()) {
            out.duration_s = value(last, t)? - value(first, t)?;
            for j in 0..6 {
                out.rms_error_rad[j] = (sum_squares[j] / self.rows.len() as f64).sqrt();
            }
        }
        Ok(out)
    }

    /// Writes the records as CSV, a header of the column names first (the columns of the
    /// loop's own `run.csv`).
    pub fn write_csv(&self, w: &mut impl std::io::Write) -> std::io::Result<()> {
        writeln!(w, "{}", self.columns.join(","))?;
        for row in &self.rows {
            for (i, cell) in row.iter().enumerate() {
                if i > 0 {
                    w.write_all(b",")?;
                }
                write!(w, "{cell}")?;
            }
            w.write_all(b"\n")?;
        }
        Ok(())
    }
}
