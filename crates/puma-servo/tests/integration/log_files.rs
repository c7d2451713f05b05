//! The tick log's files: compressed MCAP read back with the mcap crate field by field, its index
//! and schema, rotation at the size limit without losing or repeating a record, retention of
//! the newest files, drop counting and write errors reported. Records are made here, not by a
//! loop, so every value is known; no wall-clock deadlines.

use std::path::{Path, PathBuf};

use puma_servo::log::{
    log_files, log_ring, mcap_out, read_mcap, read_mcaps, Compression, Rotation, TickRecord,
};
use puma_servo::LogFiles;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("puma-log-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const STATES: [&str; 3] = ["holding", "tracking", "stopping"];

/// A record whose every field depends on `k`, like a moving arm's (smooth, with noise).
fn record(k: u64) -> TickRecord {
    let t = k as f64 * 1e-3;
    let mut r = TickRecord {
        tick: k,
        t_s: 2.0 + t,
        state: STATES[(k / 700) as usize % 3],
        controller: if k % 2000 < 1000 { "pd" } else { "ct-full" },
        lateness_us: ((k * 7919) % 97) as f64 * 0.37,
        compute_us: 2.0 + ((k * 104729) % 13) as f64 * 0.11,
        fault: if k % 5000 == 4999 { "watchdog" } else { "" },
        ..TickRecord::default()
    };
    for j in 0..6 {
        let w = 0.5 + j as f64 * 0.1;
        let noise = (((k * 2654435761 + j as u64 * 40503) % 1000) as f64 - 500.0) * 1e-7;
        r.q_des[j] = (w * t).sin();
        r.qd_des[j] = w * (w * t).cos();
        r.qdd_des[j] = -w * w * (w * t).sin();
        r.q[j] = r.q_des[j] + noise;
        r.qd[j] = r.qd_des[j] + noise * 30.0;
        r.qdd[j] = r.qdd_des[j] + noise * 900.0;
        r.error[j] = r.q_des[j] - r.q[j];
        r.tau[j] = 10.0 * (w * t).cos() + noise * 1e3;
        r.dac[j] = (r.tau[j] * 20.0) as i16 - j as i16;
        r.external_nm[j] = noise * 5e3;
    }
    r
}

/// `v` as the MCAP stores it: `float32` (all floats but the arm time).
fn f32_of(v: f64) -> f64 {
    v as f32 as f64
}

/// Checks a decoded row against the record, field by field, from the column names.
fn assert_row(table: &puma_servo::log::LogTable, row: usize, r: &TickRecord) {
    let cell = |name: &str| table.rows[row][table.column(name).unwrap()].clone();
    let num = |name: &str| cell(name).as_f64().unwrap();
    assert_eq!(num("tick"), r.tick as f64, "row {row}");
    assert_eq!(num("t_s"), r.t_s, "the arm time is kept exactly");
    assert_eq!(cell("state").to_string(), r.state);
    assert_eq!(cell("controller").to_string(), r.controller);
    assert_eq!(cell("fault").to_string(), r.fault);
    assert_eq!(num("lateness_us"), f32_of(r.lateness_us));
    assert_eq!(num("compute_us"), f32_of(r.compute_us));
    for j in 0..6 {
        let n = j + 1;
        assert_eq!(num(&format!("q_des{n}")), f32_of(r.q_des[j]));
        assert_eq!(num(&format!("qd_des{n}")), f32_of(r.qd_des[j]));
        assert_eq!(num(&format!("qdd_des{n}")), f32_of(r.qdd_des[j]));
        assert_eq!(num(&format!("q{n}")), f32_of(r.q[j]));
        assert_eq!(num(&format!("qd{n}")), f32_of(r.qd[j]));
        assert_eq!(num(&format!("qdd{n}")), f32_of(r.qdd[j]));
        assert_eq!(num(&format!("error{n}")), f32_of(r.error[j]));
        assert_eq!(num(&format!("tau{n}")), f32_of(r.tau[j]));
        assert_eq!(num(&format!("dac{n}")), r.dac[j] as f64);
        assert_eq!(num(&format!("external_nm{n}")), f32_of(r.external_nm[j]));
    }
}

/// Pushes `n` records through a ring into `files` (waiting for room: the ring is small and the
/// test must not drop) and returns the summary.
fn log_records(files: LogFiles, n: u64) -> puma_servo::LogSummary {
    let (mut producer, drain) = log_ring(1 << 14, files, None).unwrap();
    for k in 0..n {
        // A test is not the servo tick: it may wait for the drain thread to make room.
        let mut waited = 0;
        while producer.room() == 0 {
            // A drain thread that stopped would make this wait forever.
            waited += 1;
            assert!(waited < 60_000, "the drain thread stopped taking records");
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        producer.push(record(k));
    }
    assert_eq!(producer.dropped(), 0);
    drop(producer);
    drain.finish().unwrap()
}

#[test]
fn a_compressed_mcap_reads_back_record_by_record_with_the_mcap_crate() {
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let dir = temp_dir(&format!("read-{compression:?}"));
        let files = LogFiles {
            mcap: Some(dir.join("run.mcap")),
            compression,
            ..LogFiles::default()
        };
        let n = 5000;
        let summary = log_records(files, n);
        assert_eq!(
            (summary.written, summary.dropped, summary.unwritten),
            (n, 0, 0)
        );
        assert_eq!(summary.write_errors, 0);
        let path = dir.join("run.mcap");
        assert_eq!(summary.mcap_files, vec![path.clone()]);
        assert_eq!(summary.bytes, std::fs::metadata(&path).unwrap().len());

        // The mcap crate's own view: an index (chunk indexes), chunks compressed as asked,
        // the schema in the file, every message on the tick channel.
        let bytes = std::fs::read(&path).unwrap();
        let index = mcap::Summary::read(&bytes)
            .unwrap()
            .expect("a summary section");
        assert!(index.chunk_indexes.len() >= 2, "several chunks");
        let expected = match compression {
            Compression::Zstd => "zstd",
            Compression::Lz4 => "lz4",
            Compression::None => "",
        };
        assert!(index
            .chunk_indexes
            .iter()
            .all(|c| c.compression == expected));
        let stats = index.stats.as_ref().expect("statistics");
        assert_eq!(stats.message_count, n);
        let channel = index.channels.values().next().unwrap();
        assert_eq!(channel.topic, "/puma/servo/tick");
        assert_eq!(channel.message_encoding, "cdr");
        let schema = channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "ros2msg");
        assert_eq!(schema.name, "puma_msgs/msg/ServoTick");
        assert!(std::str::from_utf8(&schema.data)
            .unwrap()
            .contains("float32[6] external_nm\n"));
        let mut count = 0u64;
        for (k, m) in mcap::MessageStream::new(&bytes).unwrap().enumerate() {
            let m = m.unwrap();
            assert_eq!(m.sequence as usize, k);
            assert_eq!(m.log_time, (record(k as u64).t_s * 1e9) as u64);
            count += 1;
        }
        assert_eq!(count, n);

        // Decoded with the file's schema: every field of every record.
        let table = read_mcap(&path).unwrap();
        assert_eq!(table.rows.len() as u64, n);
        for k in 0..n {
            assert_row(&table, k as usize, &record(k));
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}

fn rotation(file: u64, total: u64, files: usize) -> Rotation {
    Rotation {
        max_file_bytes: file,
        max_total_bytes: total,
        max_files: files,
    }
}

#[test]
fn rotation_at_the_size_limit_loses_and_repeats_no_record() {
    let dir = temp_dir("rotate");
    let limit = 64 << 10;
    let files = LogFiles::rotating(&dir, rotation(limit, 1 << 30, 1000));
    let n = 20_000;
    let summary = log_records(files, n);
    assert_eq!(
        (summary.written, summary.dropped, summary.unwritten),
        (n, 0, 0)
    );
    let on_disk = log_files(&dir).unwrap();
    assert!(on_disk.len() >= 5, "{} files", on_disk.len());
    assert_eq!(summary.mcap_files, on_disk);
    assert_eq!(on_disk[0], dir.join("run-000001.mcap"));
    assert_eq!(on_disk[1], dir.join("run-000002.mcap"));
    // Each file closes at the first chunk after the limit: never far past it.
    for f in &on_disk {
        let len = std::fs::metadata(f).unwrap().len();
        assert!(len < limit + limit / 2, "{}: {len} bytes", f.display());
    }
    // Each file is complete on its own (summary and index) and the series is every record
    // once, in order.
    let mut k = 0u64;
    for f in &on_disk {
        let bytes = std::fs::read(f).unwrap();
        assert!(mcap::Summary::read(&bytes).unwrap().is_some());
        let table = read_mcap(f).unwrap();
        assert!(!table.rows.is_empty());
        for row in 0..table.rows.len() {
            assert_row(&table, row, &record(k));
            k += 1;
        }
    }
    assert_eq!(k, n);
    // A second run in the same folder continues the numbering instead of overwriting.
    let first_count = on_disk.len();
    let again = log_records(
        LogFiles::rotating(&dir, rotation(limit, 1 << 30, 1000)),
        100,
    );
    assert_eq!(
        again.mcap_files,
        vec![mcap_out::numbered(
            &dir.join("run.mcap"),
            first_count as u64 + 1
        )]
    );
    std::fs::remove_dir_all(&dir).ok();
}

fn sizes(files: &[PathBuf]) -> u64 {
    files
        .iter()
        .map(|f| std::fs::metadata(f).unwrap().len())
        .sum()
}

fn numbers(files: &[PathBuf]) -> Vec<u64> {
    files
        .iter()
        .map(|f| {
            let name = f.file_name().unwrap().to_str().unwrap();
            name["run-".len()..name.len() - ".mcap".len()]
                .parse()
                .unwrap()
        })
        .collect()
}

#[test]
fn retention_deletes_the_oldest_files_by_count_and_by_total_size() {
    let limit = 32 << 10;
    let n = 30_000;
    // By count: the newest 3 files stay.
    let dir = temp_dir("retain-count");
    let summary = log_records(LogFiles::rotating(&dir, rotation(limit, 1 << 30, 3)), n);
    let kept = log_files(&dir).unwrap();
    assert_eq!(kept.len(), 3);
    assert!(!summary.deleted.is_empty());
    let all = numbers(&summary.deleted)
        .into_iter()
        .chain(numbers(&kept))
        .collect::<Vec<_>>();
    assert_eq!(
        all,
        (1..=all.len() as u64).collect::<Vec<_>>(),
        "oldest deleted first"
    );
    // What is kept is the end of the run, intact.
    let table = read_mcaps(&kept).unwrap();
    let tick = table.column("tick").unwrap();
    let last = table.rows.last().unwrap()[tick].as_f64().unwrap();
    assert_eq!(last, (n - 1) as f64);
    let first = table.rows[0][tick].as_f64().unwrap() as u64;
    for (i, _) in table.rows.iter().enumerate() {
        assert_row(&table, i, &record(first + i as u64));
    }
    std::fs::remove_dir_all(&dir).ok();

    // By total size: the folder stays within the limit (plus the last chunk's overshoot).
    let dir = temp_dir("retain-size");
    let total = 4 * limit;
    let summary = log_records(LogFiles::rotating(&dir, rotation(limit, total, 1000)), n);
    let kept = log_files(&dir).unwrap();
    assert!(!summary.deleted.is_empty());
    assert!(
        sizes(&kept) <= total + limit / 2,
        "{} bytes kept",
        sizes(&kept)
    );
    assert_eq!(summary.mcap_files, kept);
    assert_eq!(numbers(&summary.deleted)[0], 1);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_full_ring_counts_every_record_it_drops() {
    // A ring of 8 records and a burst of 10 000 pushes: the drain thread cannot keep up.
    let dir = temp_dir("drop");
    let files = LogFiles {
        mcap: Some(dir.join("run.mcap")),
        ..LogFiles::default()
    };
    let (mut producer, drain) = log_ring(8, files, None).unwrap();
    for k in 0..10_000 {
        producer.push(record(k));
    }
    let dropped = producer.dropped();
    assert_eq!(producer.pushed() + dropped, 10_000);
    drop(producer);
    let summary = drain.finish().unwrap();
    assert!(summary.dropped > 0);
    assert_eq!(summary.dropped, dropped);
    assert_eq!(summary.written + summary.dropped, 10_000);
    assert_eq!(
        read_mcap(&dir.join("run.mcap")).unwrap().rows.len() as u64,
        summary.written
    );
    std::fs::remove_dir_all(&dir).ok();
}

fn dev_full() -> Option<&'static Path> {
    let p = Path::new("/dev/full");
    p.exists().then_some(p)
}

#[test]
fn a_write_error_is_reported_and_counted_and_the_drain_keeps_going() {
    let Some(full) = dev_full() else {
        eprintln!("no /dev/full on this machine: the disk-full case is not tested here");
        return;
    };
    // The MCAP goes to a "disk" that is always full; the CSV to a real file. The CSV must get
    // every record although the MCAP fails, and the summary must say what the MCAP lost.
    let dir = temp_dir("full");
    let files = LogFiles {
        mcap: Some(full.to_path_buf()),
        csv: Some(dir.join("run.csv")),
        ..LogFiles::default()
    };
    let n = 20_000;
    let summary = log_records(files, n);
    assert!(summary.write_errors >= 1, "{summary:?}");
    assert!(
        summary.errors[0].contains("/dev/full") && summary.errors[0].contains("No space"),
        "{:?}",
        summary.errors
    );
    assert_eq!(summary.unwritten, n, "nothing reached the full disk");
    assert_eq!(summary.written + summary.unwritten + summary.dropped, n);
    let rows = puma_servo::log::read_csv_rows(&dir.join("run.csv")).unwrap();
    assert_eq!(rows.len() as u64, n + 1, "the CSV kept going");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_rotating_log_resumes_in_a_new_file_after_a_write_error() {
    // The folder is moved away under the running log: the next file cannot be created. Records
    // meanwhile are counted as unwritten; once the folder is back, logging resumes.
    let dir = temp_dir("vanish");
    let (mut producer, drain) = log_ring(
        1 << 16,
        LogFiles::rotating(&dir, rotation(16 << 10, 1 << 30, 1000)),
        None,
    )
    .unwrap();
    let mut k = 0u64;
    let mut push = |count: u64, producer: &mut puma_servo::log::LogProducer| {
        for _ in 0..count {
            producer.push(record(k));
            k += 1;
        }
    };
    push(5000, &mut producer);
    // Wait until the drain has taken them (it works in batches every few ms).
    let wait_idle = |p: &puma_servo::log::LogProducer| {
        for _ in 0..500 {
            std::thread::sleep(std::time::Duration::from_millis(10));
            if p.counters()
                .write_errors
                .load(std::sync::atomic::Ordering::Relaxed)
                > 0
            {
                return;
            }
        }
    };
    std::thread::sleep(std::time::Duration::from_millis(200));
    let gone = dir.with_extension("gone");
    let _ = std::fs::remove_dir_all(&gone);
    std::fs::rename(&dir, &gone).unwrap();
    push(5000, &mut producer);
    wait_idle(&producer);
    assert!(producer.unwritten() > 0, "the vanished folder was noticed");
    std::fs::create_dir_all(&dir).unwrap();
    // The retry waits 1 s after the error; records keep coming meanwhile.
    std::thread::sleep(std::time::Duration::from_millis(1300));
    push(5000, &mut producer);
    drop(producer);
    let summary = drain.finish().unwrap();
    assert!(summary.write_errors >= 1);
    assert!(
        summary.errors[0].contains(dir.to_str().unwrap()),
        "{:?}",
        summary.errors
    );
    assert_eq!(summary.written + summary.unwritten, 15_000);
    // What was closed before the move is in the moved folder, the rest in the new one. The
    // file open during the move was closed there intact but is counted as lost (its path had
    // gone): so at least every record counted written is there, at most those plus the lost.
    let mut files = log_files(&gone).unwrap();
    files.extend(log_files(&dir).unwrap());
    let table = read_mcaps(&files).unwrap();
    let read = table.rows.len() as u64;
    assert!(
        read >= summary.written,
        "{read} read, {} counted written",
        summary.written
    );
    assert!(read <= summary.written + summary.unwritten);
    let tick = table.column("tick").unwrap();
    let ticks: Vec<u64> = table
        .rows
        .iter()
        .map(|r| r[tick].as_f64().unwrap() as u64)
        .collect();
    assert!(
        ticks.windows(2).all(|w| w[0] < w[1]),
        "in order, none twice"
    );
    assert_eq!(
        *ticks.last().unwrap(),
        14_999,
        "logging resumed after the error"
    );
    // After the resumption nothing is missing: the new folder's ticks are consecutive.
    let resumed = read_mcaps(&log_files(&dir).unwrap()).unwrap();
    let resumed: Vec<u64> = resumed
        .rows
        .iter()
        .map(|r| r[tick].as_f64().unwrap() as u64)
        .collect();
    assert!(resumed.len() >= 5000);
    assert!(resumed.windows(2).all(|w| w[1] == w[0] + 1));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::remove_dir_all(&gone).ok();
}

/// A loop dropped on an error path drops its drain without `finish`: the records pushed so far
/// are still written and the file closed (readable, complete), and the thread ends.
#[test]
fn a_drain_dropped_without_finish_still_writes_every_record() {
    let dir = temp_dir("dropped");
    let path = dir.join("run.mcap");
    let (mut producer, drain) = log_ring(
        1 << 12,
        LogFiles {
            mcap: Some(path.clone()),
            ..LogFiles::default()
        },
        None,
    )
    .unwrap();
    let n = 3000;
    for k in 0..n {
        producer.push(record(k));
    }
    assert_eq!(producer.dropped(), 0);
    // The producer first (as a loop drops its fields), then the drain: the drop joins the
    // thread, so the file is closed when it returns.
    drop(producer);
    drop(drain);
    let table = read_mcap(&path).unwrap();
    assert_eq!(table.rows.len(), n as usize);
    assert_row(&table, n as usize - 1, &record(n - 1));
}
