//! The history database: rows read back as written and filtered, the schema migrated from an
//! empty file and from version 1, files it cannot use refused saying why, the coordinator's
//! automata kept, and a writer killed with SIGKILL mid-stream losing nothing it committed.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use puma_coordinator::LearningAutomaton;
use puma_history::{Filter, History, HistoryError, TaskRecord, SCHEMA_VERSION};
use serde_json::json;

/// A fresh directory for one test's files.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("puma-history-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn record(task_id: u64, task: &str, controller: &str, ok: bool, started: f64) -> TaskRecord {
    TaskRecord {
        id: 0,
        task_id,
        task: task.into(),
        started_unix_s: started,
        finished_unix_s: started + 2.5,
        ok,
        controller: Some(controller.into()),
        gains: Some(json!({"kp": [400.0, 400.0, 400.0, 100.0, 100.0, 100.0]})),
        request: json!({"version": 1, "joint_rad": [0.1, 0.2, 0.3, 0.0, 0.0, 0.0]}),
        outcome: json!({"version": 1, "task_id": task_id, "task": task, "ok": ok}),
        evaluation: Some(json!({"final_position_error_m": 0.000_412_5, "duration_s": 2.5})),
        plan: None,
        params: "puma560".into(),
        plant: json!({"seed": 1, "inertia_scale": 1.1, "payload_kg": 1.0, "scene": "table"}),
        choice: None,
    }
}

#[test]
fn a_new_file_gets_the_whole_schema_and_rows_read_back_as_written() {
    let dir = scratch("rows");
    let path = dir.join("history.sqlite");
    let mut h = History::open(&path).unwrap();
    assert_eq!(h.schema_version().unwrap(), SCHEMA_VERSION);
    assert_eq!(SCHEMA_VERSION, 2);
    let mut written = Vec::new();
    for (i, (task, controller, ok)) in [
        ("move", "pd", true),
        ("move", "ct", false),
        ("follow", "ct", true),
        ("move", "ct-full", true),
    ]
    .into_iter()
    .enumerate()
    {
        let mut r = record(i as u64 + 1, task, controller, ok, 1000.0 + 10.0 * i as f64);
        r.choice = (controller == "ct-full").then(|| json!({"chosen": "ct-full@0.75"}));
        r.id = h.record(&r).unwrap();
        written.push(r);
    }
    drop(h);
    // Opened again: every value as it went in, JSON and floats to the bit.
    let h = History::open(&path).unwrap();
    assert_eq!(h.query(&Filter::default()).unwrap(), written);
    let only = |f: Filter| -> Vec<u64> { h.query(&f).unwrap().iter().map(|r| r.task_id).collect() };
    assert_eq!(
        only(Filter {
            task: Some("move".into()),
            ..Filter::default()
        }),
        [1, 2, 4]
    );
    assert_eq!(
        only(Filter {
            controller: Some("ct".into()),
            ..Filter::default()
        }),
        [2, 3]
    );
    assert_eq!(
        only(Filter {
            ok: Some(false),
            ..Filter::default()
        }),
        [2]
    );
    assert_eq!(
        only(Filter {
            since_unix_s: Some(1010.0),
            until_unix_s: Some(1030.0),
            ..Filter::default()
        }),
        [2, 3]
    );
    // The newest two, oldest first.
    assert_eq!(
        only(Filter {
            limit: Some(2),
            ..Filter::default()
        }),
        [3, 4]
    );
    assert_eq!(h.integrity_check().unwrap(), "ok");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_version_1_file_is_migrated_keeping_its_rows() {
    let dir = scratch("migrate");
    let path = dir.join("history.sqlite");
    {
        // A file as version 1 wrote it: its schema, one row, user_version 1.
        let conn = rusqlite::Connection::open(&path).unwrap();
        conn.execute_batch(
            "CREATE TABLE tasks (
                id INTEGER PRIMARY KEY, task_id INTEGER NOT NULL, task TEXT NOT NULL,
                started_unix_s REAL NOT NULL, finished_unix_s REAL NOT NULL, ok INTEGER NOT NULL,
                controller TEXT, gains TEXT, request TEXT NOT NULL, outcome TEXT NOT NULL,
                evaluation TEXT, plan TEXT, params TEXT NOT NULL, plant TEXT NOT NULL);
             CREATE INDEX tasks_by_task ON tasks (task, started_unix_s);
             CREATE INDEX tasks_by_time ON tasks (started_unix_s);
             INSERT INTO tasks (task_id, task, started_unix_s, finished_unix_s, ok, controller,
                request, outcome, params, plant)
             VALUES (7, 'home', 500.0, 503.0, 1, 'pd', '{\"version\":1}', '{\"ok\":true}',
                'puma560', '{\"seed\":1}');
             PRAGMA user_version = 1;",
        )
        .unwrap();
    }
    let mut h = History::open(&path).unwrap();
    assert_eq!(h.schema_version().unwrap(), 2);
    let rows = h.query(&Filter::default()).unwrap();
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0].task_id, 7);
    assert_eq!(rows[0].task, "home");
    assert_eq!(rows[0].choice, None);
    // Version 2's additions work on the migrated file.
    let a = LearningAutomaton::uniform(16, 0.05).unwrap();
    h.store_automaton("duration_s<=8", &a, 600.0).unwrap();
    assert_eq!(h.automaton("duration_s<=8").unwrap(), Some(a));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn files_it_cannot_use_are_refused_naming_the_file_and_why() {
    let dir = scratch("refused");
    let newer = dir.join("newer.sqlite");
    {
        let conn = rusqlite::Connection::open(&newer).unwrap();
        conn.execute_batch("PRAGMA user_version = 99;").unwrap();
    }
    let e = History::open(&newer).err().expect("a newer schema refused");
    assert!(
        matches!(e, HistoryError::NewerSchema { found: 99, .. }),
        "{e}"
    );
    let text = e.to_string();
    assert!(
        text.contains("newer.sqlite") && text.contains("99"),
        "{text}"
    );

    let not_a_database = dir.join("notes.txt");
    std::fs::write(
        &not_a_database,
        "these are my notes, not a database\n".repeat(200),
    )
    .unwrap();
    let e = History::open(&not_a_database)
        .err()
        .expect("not a database");
    assert!(e.to_string().contains("notes.txt"), "{e}");

    // A stored automaton that does not add up is named, not used.
    let path = dir.join("history.sqlite");
    let h = History::open(&path).unwrap();
    drop(h);
    {
        let conn = rusqlite::Connection::open(&path).unwrap();
        conn.execute(
            "INSERT INTO automata (context, state, updated_unix_s) VALUES ('k', ?1, 0)",
            [r#"{"step":0.05,"probabilities":[0.9,0.9],"trials":[0,0],"successes":[0,0],"cost_sum":[0,0]}"#],
        )
        .unwrap();
    }
    let h = History::open(&path).unwrap();
    let e = h
        .automaton("k")
        .expect_err("an inconsistent automaton refused");
    assert!(e.to_string().contains("add up to"), "{e}");
    assert_eq!(h.automaton("absent").unwrap(), None);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The writer the crash test kills: records tasks as fast as it can into the file named by
/// `PUMA_HISTORY_WRITER_DB`, printing each task id once `record` has returned. Runs only when
/// the crash test starts it.
#[test]
#[ignore = "the crash test's child process"]
fn writer_child() {
    let Ok(path) = std::env::var("PUMA_HISTORY_WRITER_DB") else {
        return;
    };
    let mut h = History::open(std::path::Path::new(&path)).unwrap();
    for task_id in 1u64.. {
        h.record(&record(task_id, "move", "ct", true, task_id as f64))
            .unwrap();
        println!("committed {task_id}");
    }
}

#[test]
fn a_writer_killed_mid_stream_loses_nothing_it_committed() {
    let dir = scratch("crash");
    let path = dir.join("history.sqlite");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "writer_child",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("PUMA_HISTORY_WRITER_DB", &path)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let mut last_committed = 0u64;
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    while last_committed < 300 {
        if started.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the writer committed only {last_committed} tasks in 120 s");
        }
        match lines.next() {
            Some(Ok(line)) => {
                if let Some(n) = line.strip_prefix("committed ") {
                    last_committed = n.trim().parse().unwrap();
                }
            }
            _ => break,
        }
    }
    // SIGKILL: no destructor, no checkpoint, whatever the writer was doing.
    // SAFETY: kill has no memory-safety preconditions; the pid is our own child's.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGKILL);
    }
    let _ = child.wait();
    assert!(
        last_committed >= 300,
        "the writer stopped at {last_committed}"
    );
    let h = History::open(&path).unwrap();
    assert_eq!(h.integrity_check().unwrap(), "ok");
    let ids: Vec<u64> = h
        .query(&Filter::default())
        .unwrap()
        .iter()
        .map(|r| r.task_id)
        .collect();
    // Every task it said was committed is there, in order, with nothing missing between; at
    // most the one it was writing when killed comes after.
    assert!(ids.len() as u64 >= last_committed, "{} rows", ids.len());
    for (i, id) in ids.iter().enumerate() {
        assert_eq!(*id, i as u64 + 1);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The coordinator's learning survives the process: an automaton reinforced through the
/// history, the file closed and opened again, goes on from where it was.
#[test]
fn the_coordinators_automata_are_kept_across_a_restart() {
    use puma_coordinator::{AlternativeSet, Coordinator, Outcome, Requirements};
    let dir = scratch("coordinator");
    let path = dir.join("history.sqlite");
    let r = Requirements {
        final_position_error_m: Some(0.001),
        ..Requirements::default()
    };
    let run = Outcome {
        completed: true,
        final_position_error_m: 0.0002,
        final_orientation_error_rad: 0.0,
        duration_s: 3.0,
        energy_j: 25.0,
    };
    let after = {
        let mut c = Coordinator::new(
            AlternativeSet::standard(),
            0.05,
            History::open(&path).unwrap(),
        );
        for u in [0.1, 0.1, 0.7] {
            let choice = c.choose(&r, u).unwrap();
            c.learn(&r, &choice, &run).unwrap();
        }
        c.choose(&r, 0.0).unwrap()
    };
    let mut again = Coordinator::new(
        AlternativeSet::standard(),
        0.05,
        History::open(&path).unwrap(),
    );
    let resumed = again.choose(&r, 0.0).unwrap();
    assert_eq!(resumed.trials_before, 3);
    assert_eq!(resumed.alternatives, after.alternatives);
    assert_eq!(resumed.entropy_bits, after.entropy_bits);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn connections_opening_a_new_file_at_once_create_its_schema_once() {
    // The task node's journal, its coordinator and a reader open the file together; each
    // reads the version and migrates under one write lock, so none finds the tables half made.
    for round in 0..5 {
        let dir = scratch(&format!("concurrent-open-{round}"));
        let path = dir.join("history.sqlite");
        let opened: Vec<Result<u32, String>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..8)
                .map(|_| {
                    scope.spawn(|| {
                        History::open(&path)
                            .and_then(|h| h.schema_version())
                            .map_err(|e| e.to_string())
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for result in opened {
            assert_eq!(result, Ok(SCHEMA_VERSION), "round {round}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
