//! The tick log's options on the commands that log (compression, rotation, retention), and
//! `puma log`: export a log's MCAP files to CSV, or summarise them (records, ticks missing or
//! repeated across files, bytes per tick).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use puma_servo::log::{log_files, read_mcaps, Compression, LogSummary, Rotation};

/// How the MCAP log is written (every command that logs takes these).
#[derive(Debug, Clone, clap::Args)]
pub struct LogOptions {
    /// MCAP chunk compression: zstd, lz4 or none.
    #[arg(long, value_name = "KIND", default_value = "zstd", value_parser = parse_compression)]
    pub log_compression: Compression,
    /// Start a new MCAP file (run-000001.mcap, run-000002.mcap, ...) when one reaches this
    /// size (MiB).
    #[arg(long, value_name = "MIB", default_value_t = 64.0)]
    pub log_file_mib: f64,
    /// Delete the oldest MCAP files of the folder beyond this total size (MiB).
    #[arg(long, value_name = "MIB", default_value_t = 2048.0)]
    pub log_total_mib: f64,
    /// Delete the oldest MCAP files of the folder beyond this many.
    #[arg(long, value_name = "N", default_value_t = 1000)]
    pub log_max_files: usize,
}

fn parse_compression(text: &str) -> Result<Compression, String> {
    text.parse()
}

impl LogOptions {
    /// The rotation these options ask for, checked.
    pub fn rotation(&self) -> anyhow::Result<Rotation> {
        let bytes = |flag: &str, mib: f64| -> anyhow::Result<u64> {
            if !(mib.is_finite() && mib > 0.0 && mib <= 1e7) {
                bail!("--{flag} {mib}: must be a size in MiB in (0, 1e7]");
            }
            Ok((mib * 1048576.0).round() as u64)
        };
        let rotation = Rotation {
            max_file_bytes: bytes("log-file-mib", self.log_file_mib)?,
            max_total_bytes: bytes("log-total-mib", self.log_total_mib)?,
            max_files: self.log_max_files,
        };
        rotation
            .validate()
            .map_err(|e| anyhow::anyhow!("--log-file-mib/--log-total-mib/--log-max-files: {e}"))?;
        Ok(rotation)
    }

    /// The files to write in `dir`: the rotating MCAP series, and `dir/run.csv` if `csv`.
    pub fn files(&self, dir: &Path, csv: bool) -> anyhow::Result<puma_servo::LogFiles> {
        let mut files = puma_servo::LogFiles::rotating(dir, self.rotation()?);
        files.compression = self.log_compression;
        if csv {
            files.csv = Some(dir.join("run.csv"));
        }
        Ok(files)
    }
}

/// One line saying where the log went and what it holds, if anything was logged.
pub fn describe(log: &LogSummary) -> Option<String> {
    let place = match (&log.mcap, &log.csv) {
        (Some(m), _) => m.parent().unwrap_or(m).display().to_string(),
        (None, Some(c)) => c.display().to_string(),
        (None, None) => return None,
    };
    let per_record = if log.written > 0 {
        log.bytes as f64 / log.written as f64
    } else {
        0.0
    };
    Some(format!(
        "log: {place} ({} records in {} MCAP file(s){}, {} bytes on disk = {per_record:.0} per record; {} dropped, {} unwritten; drain {:.0} records/s busy)",
        log.written,
        log.mcap_files.len(),
        if log.csv.is_some() { " and run.csv" } else { "" },
        log.bytes,
        log.dropped,
        log.unwritten,
        log.drain_records_per_s()
    ))
}

/// Warns on standard error about anything the log lost.
pub fn warn(log: &LogSummary) {
    if log.dropped > 0 {
        eprintln!(
            "puma: {} log records were dropped (the log thread did not keep up)",
            log.dropped
        );
    }
    if log.write_errors > 0 {
        eprintln!(
            "puma: {} log write error(s), {} records not written; first: {}",
            log.write_errors,
            log.unwritten,
            log.errors.first().map_or("?", String::as_str)
        );
    }
}

/// `puma log ...`.
#[derive(clap::Subcommand, Debug)]
pub enum LogCommand {
    /// Write a log's ticks as CSV (the columns of run.csv): PATH is an .mcap file or a folder
    /// (all its run-NNNNNN.mcap files, oldest first).
    ExportCsv {
        /// The .mcap files or folders.
        #[arg(required = true)]
        paths: Vec<PathBuf>,
        /// Write here instead of standard output.
        #[arg(long, short, value_name = "FILE")]
        out: Option<PathBuf>,
    },
    /// Summarise a log: files, records, ticks missing or repeated, bytes per tick.
    Info {
        /// The .mcap files or folders.
        #[arg(required = true)]
        paths: Vec<PathBuf>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

fn expand(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for p in paths {
        files.extend(log_files(p).with_context(|| format!("{}", p.display()))?);
    }
    Ok(files)
}

/// Runs `puma log ...`.
pub fn run(command: &LogCommand) -> anyhow::Result<()> {
    match command {
        LogCommand::ExportCsv { paths, out } => {
            let table = read_mcaps(&expand(paths)?)?;
            match out {
                Some(path) => {
                    let file = std::fs::File::create(path)
                        .with_context(|| format!("creating {}", path.display()))?;
                    let mut w = std::io::BufWriter::new(file);
                    table
                        .write_csv(&mut w)
                        .and_then(|()| w.flush())
                        .with_context(|| format!("writing {}", path.display()))?;
                }
                None => {
                    let stdout = std::io::stdout();
                    let mut w = std::io::BufWriter::new(stdout.lock());
                    table
                        .write_csv(&mut w)
                        .and_then(|()| w.flush())
                        .context("writing standard output")?;
                }
            }
        }
        LogCommand::Info { paths, json } => {
            let files = expand(paths)?;
            let table = read_mcaps(&files)?;
            let bytes: u64 = files
                .iter()
                .map(|f| std::fs::metadata(f).map(|m| m.len()))
                .sum::<std::io::Result<u64>>()?;
            let info = table.info()?;
            let per_record = if table.rows.is_empty() {
                0.0
            } else {
                bytes as f64 / table.rows.len() as f64
            };
            if *json {
                println!(
                    "{}",
                    serde_json::json!({
                        "files": files,
                        "records": table.rows.len(),
                        "first_tick": info.first_tick,
                        "last_tick": info.last_tick,
                        "missing_ticks": info.missing_ticks,
                        "repeated_ticks": info.repeated_ticks,
                        "duration_s": info.duration_s,
                        "rms_error_rad": info.rms_error_rad,
                        "max_error_rad": info.max_error_rad,
                        "peak_torque_nm": info.peak_torque_nm,
                        "fault_records": info.fault_records,
                        "bytes": bytes,
                        "bytes_per_record": per_record,
                    })
                );
            } else {
                println!("files:          {}", files.len());
                println!("records:        {}", table.rows.len());
                println!(
                    "ticks:          {} to {} ({} missing, {} repeated)",
                    info.first_tick, info.last_tick, info.missing_ticks, info.repeated_ticks
                );
                println!("arm time:       {:.3} s", info.duration_s);
                println!("bytes on disk:  {bytes} ({per_record:.1} per record)");
            }
        }
    }
    Ok(())
}
