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
