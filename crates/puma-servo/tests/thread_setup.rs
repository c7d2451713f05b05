//! The loop thread's real-time set-up and the other threads' scheduling, read back from the
//! kernel (`sched_getscheduler`, `sched_getaffinity` on each thread): the loop at SCHED_FIFO on
//! the CPU asked for, the log drain at SCHED_OTHER off that CPU even when the real-time loop
//! thread spawned it. One test, because the CPU reservation is process-wide.

mod common;

use common::*;
use puma_servo::rt::{self, LoopThreadOptions};
use puma_servo::{LogFiles, ServoConfig, ServoThread, ThreadOptions};

/// Thread ids of this process's threads called `name`.
fn tids_named(name: &str) -> Vec<i32> {
    std::fs::read_dir("/proc/self/task")
        .unwrap()
        .flatten()
        .filter(|e| {
            std::fs::read_to_string(e.path().join("comm")).is_ok_and(|c| c.trim_end() == name)
        })
        .filter_map(|e| e.file_name().to_str()?.parse().ok())
        .collect()
}

fn logging_config(dir: &std::path::Path) -> ServoConfig {
    ServoConfig {
        log: LogFiles {
            mcap: Some(dir.join("run.mcap")),
            csv: None,
            ..Default::default()
        },
        ..ServoConfig::default()
    }
}

/// Whether this process may use SCHED_FIFO (root or CAP_SYS_NICE): probed on a throwaway thread.
fn fifo_allowed() -> bool {
    std::thread::spawn(|| {
        let param = libc::sched_param { sched_priority: 1 };
        // SAFETY: `param` is valid for the call; pid 0 is this throwaway thread.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
    })
    .join()
    .unwrap()
}

#[test]
fn the_loop_runs_fifo_on_its_cpu_and_every_other_thread_at_normal_priority_off_it() {
    let allowed = rt::thread_affinity();
    assert!(!allowed.is_empty());
    let cpu = *allowed.last().unwrap();
    let others: Vec<usize> = allowed.iter().copied().filter(|&c| c != cpu).collect();
    let fifo = fifo_allowed();
    if !fifo {
        eprintln!("SCHED_FIFO is refused here: only the affinity and SCHED_OTHER are checked");
    }
    let dir = std::env::temp_dir().join(format!("puma-thread-setup-{}", std::process::id()));

    // 1. The loop on its own thread (as `puma serve`): the log drain already runs when the loop
    //    thread starts.
    let s = calibrated(31, &[], logging_config(&dir.join("a")));
    let options = ThreadOptions {
        realtime_priority: Some(80),
        cpu: Some(cpu),
    };
    let (thread, _handle, mut status) = ServoThread::spawn(s, options).unwrap();
    // 200 ticks on the thread (the first status is the one before it starts); bounded, so
    // that a loop thread that died cannot hang the test.
    let start_ticks = status.read().ticks;
    let waiting = std::time::Instant::now();
    while status.read().ticks < start_ticks + 200 {
        assert!(
            waiting.elapsed().as_secs() < 60 && thread.is_running(),
            "the loop thread did not run 200 ticks"
        );
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    let servo = tids_named("puma-servo");
    assert_eq!(servo.len(), 1, "one loop thread: {servo:?}");
    assert_eq!(rt::affinity_of(servo[0]), vec![cpu]);
    if fifo {
        assert_eq!(rt::policy_of(servo[0]), libc::SCHED_FIFO);
    }
    let log = tids_named("puma-log");
    // The drain and the compressor's worker threads it starts (which take its name).
    assert!(!log.is_empty(), "a log thread");
    for &tid in &log {
        assert_eq!(rt::policy_of(tid), libc::SCHED_OTHER, "log thread {tid}");
    }
    if !others.is_empty() {
        for &tid in &log {
            assert_eq!(
                rt::affinity_of(tid),
                others,
                "the log drain (thread {tid}) is off the loop's CPU"
            );
        }
        // The spawning thread, and so what it spawns later, moved off the CPU too.
        assert_eq!(rt::thread_affinity(), others);
    }
    assert_eq!(rt::reserved_cpu(), Some(cpu));
    thread.shutdown().unwrap();

    // 2. The loop on the calling thread (as `puma servo-stats`). A helper spawned by the
    //    real-time thread starts at normal priority; the log drain, started before the thread
    //    takes its CPU, is moved off it.
    let dir_b = dir.join("b");
    let checked = std::thread::spawn(move || {
        let report = rt::setup_loop_thread(&LoopThreadOptions {
            fifo_priority: Some(80),
            cpu: None,
        })
        .unwrap();
        assert_eq!(report.stack_prefaulted_bytes, rt::PREFAULT_STACK_BYTES);
        assert_eq!(report.heap_prefaulted_bytes, rt::PREFAULT_HEAP_BYTES);
        assert_eq!(
            report.fifo_priority.is_some(),
            fifo,
            "{:?}",
            report.messages
        );
        if fifo {
            assert_eq!(rt::thread_policy(), libc::SCHED_FIFO);
        }
        // Spawned by the FIFO thread: the log drain runs at SCHED_OTHER.
        let mut s = calibrated(32, &[], logging_config(&dir_b));
        let waiting = std::time::Instant::now();
        while tids_named("puma-log").is_empty() {
            assert!(waiting.elapsed().as_secs() < 60, "no log thread");
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        // The drain and the compressor's worker threads it starts (which take its name).
        let log = tids_named("puma-log");
        let policy = rt::policy_of(log[0]);
        assert!(log.iter().all(|&t| rt::policy_of(t) == policy), "{log:?}");
        let report = rt::setup_loop_thread(&LoopThreadOptions {
            fifo_priority: Some(80),
            cpu: Some(cpu),
        })
        .unwrap();
        assert_eq!(report.cpu, Some(cpu));
        assert_eq!(rt::thread_affinity(), vec![cpu]);
        s.run_ticks(100);
        let affinity = rt::affinity_of(log[0]);
        assert!(
            log.iter().all(|&t| rt::affinity_of(t) == affinity),
            "{log:?}"
        );
        let (_, summary, _) = s.finish().unwrap();
        assert!(summary.written >= 100, "{summary:?}");
        (policy, affinity)
    })
    .join()
    .unwrap();
    assert_eq!(checked.0, libc::SCHED_OTHER);
    if !others.is_empty() {
        assert_eq!(checked.1, others);
    } else {
        assert_eq!(checked.1, vec![cpu]);
    }

    // 3. A CPU the process may not use is refused before anything changes, naming it.
    let bad = libc::CPU_SETSIZE as usize + 1;
    let s = calibrated(33, &[], ServoConfig::default());
    let err = ServoThread::spawn(
        s,
        ThreadOptions {
            realtime_priority: None,
            cpu: Some(bad),
        },
    )
    .err()
    .expect("an impossible CPU is an error");
    assert_eq!(err.kind(), std::io::ErrorKind::InvalidInput);
    assert!(err.to_string().contains(&format!("--cpu {bad}")), "{err}");
    assert_eq!(
        rt::reserved_cpu(),
        Some(cpu),
        "a refused CPU reserves nothing"
    );
    std::fs::remove_dir_all(&dir).ok();
}
