//! The logs panel: the runs the servo log wrote into its directory (`run-NNNNNN.mcap`,
//! `run.mcap`, `run.csv`), each MCAP file with its summary read back from the file
//! ([`puma_servo::log::LogTable::info`], as `puma log info` gives it), and the files for
//! download, an MCAP file's ticks also as CSV (as `puma log export-csv` writes them).

use std::path::Path;

use puma_servo::log::{read_mcap, LogInfo};
use puma_tasks::TaskError;
use serde::Serialize;

/// One file of the log directory.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LogRun {
    /// The file's name.
    pub file: String,
    /// Its size (bytes).
    pub bytes: u64,
    /// When it was last written (s since the Unix epoch).
    pub modified_unix_s: f64,
    /// An MCAP file's summary (none for a CSV, or a file being written that does not read
    /// yet: then `error` says why).
    pub info: Option<LogInfo>,
    /// Why the summary is missing.
    pub error: Option<String>,
}

/// Whether `name` is a file the servo log writes.
fn is_log_name(name: &str) -> bool {
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    name == "run.mcap"
        || name == "run.csv"
        || name
            .strip_prefix("run-")
            .and_then(|r| r.strip_suffix(".mcap"))
            .is_some_and(digits)
}

/// The log files in `dir`, newest first, with their summaries.
pub fn list(dir: &Path) -> std::io::Result<Vec<LogRun>> {
    let mut runs = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if !is_log_name(&name) || !entry.file_type()?.is_file() {
            continue;
        }
        let meta = entry.metadata()?;
        let modified_unix_s = meta
            .modified()
            .ok()
            .and_then(|m| m.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0.0, |d| d.as_secs_f64());
        let (info, error) = if name.ends_with(".mcap") {
            match read_mcap(&entry.path()).and_then(|t| t.info()) {
                Ok(info) => (Some(info), None),
                Err(e) => (None, Some(e.to_string())),
            }
        } else {
            (None, None)
        };
        runs.push(LogRun {
            file: name,
            bytes: meta.len(),
            modified_unix_s,
            info,
            error,
        });
    }
    runs.sort_by(|a, b| b.file.cmp(&a.file));
    Ok(runs)
}

/// A log file's bytes (an MCAP file's ticks as CSV if `as_csv`), its media type and the name
/// to save it under. Only the servo log's own file names are served.
pub fn read(
    dir: &Path,
    name: &str,
    as_csv: bool,
) -> Result<(Vec<u8>, &'static str, String), TaskError> {
    if !is_log_name(name) {
        return Err(TaskError::invalid(
            "file",
            format!("{name:?}: not a log file (run-NNNNNN.mcap, run.mcap or run.csv)"),
        ));
    }
    let path = dir.join(name);
    let unreadable = |e: std::io::Error| TaskError::invalid("file", format!("{name}: {e}"));
    if as_csv {
        let Some(stem) = name.strip_suffix(".mcap") else {
            return Err(TaskError::invalid(
                "format",
                format!("{name} is not an MCAP file: csv is for MCAP files"),
            ));
        };
        let table = read_mcap(&path).map_err(unreadable)?;
        let mut bytes = Vec::new();
        table.write_csv(&mut bytes).map_err(unreadable)?;
        return Ok((bytes, "text/csv", format!("{stem}.csv")));
    }
    let bytes = std::fs::read(&path).map_err(unreadable)?;
    let content_type = if name.ends_with(".csv") {
        "text/csv"
    } else {
        "application/octet-stream"
    };
    Ok((bytes, content_type, name.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_logs_own_names_are_served() {
        for good in ["run.mcap", "run.csv", "run-000001.mcap"] {
            assert!(is_log_name(good), "{good}");
        }
        for bad in [
            "../run.mcap",
            "run-.mcap",
            "run-01a.mcap",
            "secret.txt",
            "/etc/passwd",
        ] {
            assert!(!is_log_name(bad), "{bad}");
            let e = read(Path::new("."), bad, false).unwrap_err();
            assert_eq!(e.code, "invalid");
        }
    }
}
