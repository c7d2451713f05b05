//! `--cpu N` as a user gives it: the loop's thread on that CPU, the log drain at normal priority
//! (SCHED_OTHER) off it, read back from /proc while `puma servo-stats` runs; an impossible CPU
//! refused with a message naming it. Every child has an overall time limit and is killed.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The process's CPUs, from its own affinity (`Cpus_allowed_list`, e.g. `0-1`).
fn allowed_cpus(status: &str) -> Vec<usize> {
    let list = status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .expect("Cpus_allowed_list in /proc status")
        .trim();
    let mut cpus = Vec::new();
    for part in list.split(',') {
        match part.split_once('-') {
            Some((a, b)) => cpus.extend(a.parse::<usize>().unwrap()..=b.parse::<usize>().unwrap()),
            None => cpus.push(part.parse().unwrap()),
        }
    }
    cpus
}

/// (name, policy, CPUs) of each thread of `pid`. Policy is field 41 of the thread's stat line.
fn threads(pid: u32) -> Vec<(String, u32, Vec<usize>)> {
    let Ok(dir) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return Vec::new();
    };
    dir.flatten()
        .filter_map(|e| {
            let comm = std::fs::read_to_string(e.path().join("comm")).ok()?;
            let stat = std::fs::read_to_string(e.path().join("stat")).ok()?;
            let status = std::fs::read_to_string(e.path().join("status")).ok()?;
            // Fields after the parenthesised name start at field 3.
            let rest = &stat[stat.rfind(')')? + 2..];
            let policy = rest.split_whitespace().nth(41 - 3)?.parse().ok()?;
            Some((comm.trim_end().to_string(), policy, allowed_cpus(&status)))
        })
        .collect()
}

/// Kills the child when the test ends, whichever way.
struct Killed(Child);
impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn servo_stats_puts_the_loop_on_the_cpu_asked_for_and_the_log_drain_off_it() {
    let mine = allowed_cpus(&std::fs::read_to_string("/proc/self/status").unwrap());
    let cpu = *mine.last().unwrap();
    let dir = std::env::temp_dir().join(format!("puma-cpu-affinity-{}", std::process::id()));
    let child = Command::new(env!("CARGO_BIN_EXE_puma"))
        .args([
            "servo-stats",
            "--realtime",
            "--seconds",
            "6",
            "--json",
            "--cpu",
        ])
        .arg(cpu.to_string())
        .arg("--log")
        .arg(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("puma runs");
    let pid = child.id();
    let mut child = Killed(child);
    // Calibration runs paced to the wall clock first (about 2 s); look while the loop runs.
    let started = Instant::now();
    let seen = loop {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "waited 60 s for the loop thread on CPU {cpu} and a log thread"
        );
        if let Ok(Some(status)) = child.0.try_wait() {
            panic!("puma servo-stats ended ({status}) before its threads were seen");
        }
        let t = threads(pid);
        let main_pinned = t.iter().any(|(n, _, c)| n == "puma" && c == &vec![cpu]);
        if main_pinned && t.iter().any(|(n, _, _)| n == "puma-log") {
            break t;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let (_, log_policy, log_cpus) = seen.iter().find(|(n, _, _)| n == "puma-log").unwrap();
    assert_eq!(*log_policy, 0, "the log drain runs SCHED_OTHER: {seen:?}");
    if mine.len() > 1 {
        assert!(
            !log_cpus.contains(&cpu),
            "the log drain is off CPU {cpu}: {seen:?}"
        );
    }
    // Wait for the end, bounded; then the report names the CPU.
    let out = loop {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "puma servo-stats did not end within 120 s"
        );
        if child.0.try_wait().unwrap().is_some() {
            break std::mem::replace(
                &mut child.0,
                Command::new("true").spawn().expect("true runs"),
            )
            .wait_with_output()
            .unwrap();
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["cpu"].as_u64(), Some(cpu as u64), "{v}");
    assert_eq!(v["log_dropped"].as_u64(), Some(0), "{v}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_cpu_the_machine_does_not_have_is_refused_by_name() {
    let child = Command::new(env!("CARGO_BIN_EXE_puma"))
        .args(["servo-stats", "--seconds", "1", "--cpu", "99999"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("puma runs");
    let mut child = Killed(child);
    let started = Instant::now();
    while child.0.try_wait().unwrap().is_none() {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "puma servo-stats --cpu 99999 did not end within 60 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = std::mem::replace(&mut child.0, Command::new("true").spawn().unwrap())
        .wait_with_output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--cpu 99999") && err.contains("allowed"),
        "{err}"
    );
}
