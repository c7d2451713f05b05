//! The CSV side of the log: one row per record, header from the record's layout (`q_des1` ...
//! `q_des6`, ...), values in Rust's shortest round-trip format. Plain and uncompressed, for
//! short runs and scripts (`puma servo-stats --log`, `puma experiment`); long runs keep the
//! MCAP and export CSV from it when needed (`puma log export-csv`).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::columns::{write_csv_row, Layout};

/// An open CSV log.
pub struct CsvOut {
    path: PathBuf,
    w: BufWriter<File>,
    /// Rows written so far.
    pub records: u64,
}

impl CsvOut {
    /// Creates the file (and its folder) and writes the header. Errors name the path.
    pub fn create(path: &Path, layout: &Layout) -> std::io::Result<CsvOut> {
        let named = |e: std::io::Error, doing: &str, p: &Path| {
            std::io::Error::new(e.kind(), format!("{doing} {}: {e}", p.display()))
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| named(e, "creating the log folder", dir))?;
        }
        let file = File::create(path).map_err(|e| named(e, "creating", path))?;
        let mut out = CsvOut {
            path: path.to_path_buf(),
            w: BufWriter::with_capacity(256 << 10, file),
            records: 0,
        };
        writeln!(out.w, "{}", layout.column_names().join(","))
            .map_err(|e| named(e, "writing", path))?;
        Ok(out)
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes one row.
    pub fn write<T: Serialize>(&mut self, record: &T) -> std::io::Result<()> {
        write_csv_row(&mut self.w, record).map_err(|e| self.named(e))?;
        self.records += 1;
        Ok(())
    }

    /// Flushes and syncs the file.
    pub fn close(mut self) -> std::io::Result<u64> {
        self.w.flush().map_err(|e| self.named(e))?;
        self.w.get_ref().sync_data().map_err(|e| self.named(e))?;
        Ok(self.records)
    }

    fn named(&self, e: std::io::Error) -> std::io::Error {
        std::io::Error::new(e.kind(), format!("writing {}: {e}", self.path.display()))
    }
}

/// Reads a CSV log back (tests and tools): one row per record, header first.
pub fn read_csv_rows(path: &Path) -> std::io::Result<Vec<Vec<String>>> {
    let text = std::fs::read_to_string(path)?;
    Ok(text
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect())
}
