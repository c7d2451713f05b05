//! Processes started by the tests, each with an overall time limit: nothing a test starts can
//! hang it. A child runs in a process group of its own; on expiry the whole group is killed
//! and the test panics saying what it was waiting for, with the output so far. A test that
//! starts long-running processes also holds a [`TestLimit`]: past it, every process group the
//! test binary still has is killed and the binary exits with a message, so not even a wait
//! without a limit elsewhere can hang the run.

#![allow(dead_code)]

use std::io::Read;
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{mpsc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Process groups started and not yet reaped.
static LIVE_GROUPS: Mutex<Vec<i32>> = Mutex::new(Vec::new());

fn live_groups() -> std::sync::MutexGuard<'static, Vec<i32>> {
    LIVE_GROUPS.lock().unwrap_or_else(|e| e.into_inner())
}

/// An overall limit for one test: if the guard is still alive after `limit`, every live
/// process group is killed and the test binary exits (status 101, as a failed test) saying
/// which test overran.
pub struct TestLimit {
    done: Option<mpsc::Sender<()>>,
    watcher: Option<JoinHandle<()>>,
}

impl TestLimit {
    pub fn new(what: &str, limit: Duration) -> Self {
        let (done, rx) = mpsc::channel::<()>();
        let what = what.to_string();
        let watcher = std::thread::spawn(move || {
            if let Err(mpsc::RecvTimeoutError::Timeout) = rx.recv_timeout(limit) {
                let groups = live_groups().clone();
                eprintln!(
                    "{what}: still running after its overall limit of {:.0} s; killing process groups {groups:?} and exiting",
                    limit.as_secs_f64()
                );
                for g in groups {
                    // SAFETY: signals to process groups this binary started.
                    unsafe { libc_kill(-g, SIGKILL) };
                }
                std::process::exit(101);
            }
        });
        Self {
            done: Some(done),
            watcher: Some(watcher),
        }
    }
}

impl Drop for TestLimit {
    fn drop(&mut self) {
        // Dropping the sender ends the watcher at once (Disconnected).
        self.done.take();
        if let Some(w) = self.watcher.take() {
            let _ = w.join();
        }
    }
}

extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

pub const SIGKILL: i32 = 9;
pub const SIGTERM: i32 = 15;

/// What a finished process left.
#[derive(Debug)]
pub struct Finished {
    pub status: ExitStatus,
    pub stdout: String,
    pub stderr: String,
}

impl Finished {
    /// The exit code (-1 if killed by a signal).
    pub fn code(&self) -> i32 {
        self.status.code().unwrap_or(-1)
    }
}

/// A child process in its own process group, killed (the whole group) when dropped. Its
/// standard output and error are read on threads of their own, so a full pipe never blocks it.
pub struct Limited {
    child: Child,
    what: String,
    stdout: Option<JoinHandle<String>>,
    stderr: Option<JoinHandle<String>>,
}

fn reader(pipe: Option<impl Read + Send + 'static>) -> Option<JoinHandle<String>> {
    pipe.map(|mut p| {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            let _ = p.read_to_end(&mut bytes);
            String::from_utf8_lossy(&bytes).into_owned()
        })
    })
}

impl Limited {
    /// Starts `command` (stdout and stderr captured; stdin as the command says, else null).
    /// `what` names it in messages.
    pub fn spawn(command: &mut Command, what: impl Into<String>) -> Self {
        let what = what.into();
        let mut child = command
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .unwrap_or_else(|e| panic!("{what}: cannot start: {e}"));
        live_groups().push(child.id() as i32);
        let stdout = reader(child.stdout.take());
        let stderr = reader(child.stderr.take());
        Self {
            child,
            what,
            stdout,
            stderr,
        }
    }

    /// The child, e.g. for its stdin or id.
    pub fn child(&mut self) -> &mut Child {
        &mut self.child
    }

    /// Sends `signal` to the child's process group.
    pub fn signal(&self, signal: i32) {
        // SAFETY: a signal to the process group of our own child (its id is the group's).
        unsafe { libc_kill(-(self.child.id() as i32), signal) };
    }

    fn collect(&mut self, status: ExitStatus) -> Finished {
        let id = self.child.id() as i32;
        live_groups().retain(|g| *g != id);
        let take = |h: Option<JoinHandle<String>>| h.map(|h| h.join().unwrap_or_default());
        Finished {
            status,
            stdout: take(self.stdout.take()).unwrap_or_default(),
            stderr: take(self.stderr.take()).unwrap_or_default(),
        }
    }

    /// Waits up to `limit` for the child to exit. On expiry kills its process group and
    /// panics saying what it was waiting for.
    pub fn wait(mut self, limit: Duration) -> Finished {
        let deadline = Instant::now() + limit;
        loop {
            match self.child.try_wait() {
                Ok(Some(status)) => return self.collect(status),
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(20))
                }
                Ok(None) => {
                    self.signal(SIGKILL);
                    let status = self.child.wait().expect("reaping the killed child");
                    let f = self.collect(status);
                    panic!(
                        "{} did not exit within {:.0} s: killed.\nstdout:\n{}\nstderr:\n{}",
                        self.what,
                        limit.as_secs_f64(),
                        f.stdout,
                        f.stderr
                    );
                }
                Err(e) => panic!("{}: waiting: {e}", self.what),
            }
        }
    }

    /// SIGTERM, then waits up to `limit` as [`Limited::wait`].
    pub fn terminate(self, limit: Duration) -> Finished {
        self.signal(SIGTERM);
        self.wait(limit)
    }

    /// Kills the process group now and reaps the child.
    pub fn kill(mut self) -> Finished {
        self.signal(SIGKILL);
        let status = self.child.wait().expect("reaping the killed child");
        self.collect(status)
    }
}

impl Drop for Limited {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.signal(SIGKILL);
            let _ = self.child.wait();
            if let Some(h) = self.stderr.take() {
                let err = h.join().unwrap_or_default();
                eprintln!("{} (killed) stderr:\n{err}", self.what);
            }
        }
        let id = self.child.id() as i32;
        live_groups().retain(|g| *g != id);
    }
}

/// Runs `command` to its end within `limit` (see [`Limited::wait`]).
pub fn run(command: &mut Command, limit: Duration, what: impl Into<String>) -> Finished {
    Limited::spawn(command.stdin(Stdio::null()), what).wait(limit)
}
