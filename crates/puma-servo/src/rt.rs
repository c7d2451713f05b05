//! Real-time set-up: the loop thread gets memory locking, SCHED_FIFO, minimum timer slack, an
//! optional CPU of its own and a prefaulted stack and heap; every other thread of the process
//! (the log drain, status and network helpers) runs at normal priority (SCHED_OTHER) off that
//! CPU, set explicitly when it starts rather than inherited from whoever spawned it.
//!
//! Privileges (root or CAP_SYS_NICE / CAP_IPC_LOCK, or rtprio/memlock limits) decide what is
//! granted; when something is refused, the report says so and the loop runs anyway, measuring
//! what it gets. A CPU that does not exist or is not allowed to the process is an error.
//!
//! Why each step (measured with `bench/trace_late.sh`, see the README's timing section):
//! * a helper thread spawned by the loop thread after SCHED_FIFO inherits FIFO at the loop's
//!   priority and competes with it for the CPU (the log drain did); SCHED_RESET_ON_FORK on the
//!   loop and [`non_realtime_thread`] in each helper stop that;
//! * on a CPU shared with other work, the loop's wake-ups wait behind whatever holds that CPU
//!   (and, on a virtual machine, behind the host descheduling a busy virtual CPU); a CPU of its
//!   own ([`reserve_cpu`], `--cpu N`) keeps at least this process's other threads away;
//! * the first touch of a stack or heap page is a page fault inside a tick; with `mlockall`
//!   they stay resident once touched, so they are touched before the loop starts;
//! * an idle CPU that halts wakes up later than one that polls (on this project's VMs a halted
//!   virtual CPU is woken by the host): a zero `/dev/cpu_dma_latency` request, as cyclictest
//!   makes by default, keeps idle CPUs in their polling state while the process runs.

use std::sync::atomic::{AtomicI64, Ordering};

use serde::Serialize;
use thiserror::Error;

/// Bytes of stack touched before the loop starts: far more than a tick uses (the deepest tick,
/// computed torque with the collision observer, needs a few kB), small next to the 2 MiB of a
/// spawned thread and the 8 MiB of the main thread.
pub const PREFAULT_STACK_BYTES: usize = 256 * 1024;

/// Bytes of heap allocated, touched and freed before the loop starts, and kept by the allocator
/// (glibc: no trimming, no mmap for large blocks) so that later allocations outside the tick
/// reuse resident pages.
pub const PREFAULT_HEAP_BYTES: usize = 8 * 1024 * 1024;

/// What is asked for the loop thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LoopThreadOptions {
    /// SCHED_FIFO at this priority (1..=99); `None` leaves the scheduling policy alone.
    pub fifo_priority: Option<i32>,
    /// Run the loop on this CPU only, and keep this process's other threads off it.
    pub cpu: Option<usize>,
}

/// What the operating system granted.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RealtimeReport {
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` succeeded.
    pub memory_locked: bool,
    /// SCHED_FIFO was set at this priority.
    pub fifo_priority: Option<i32>,
    /// The loop thread runs on this CPU only.
    pub cpu: Option<usize>,
    /// The timer slack of the loop thread was set to 1 ns.
    pub timer_slack_min: bool,
    /// A zero `/dev/cpu_dma_latency` request is held until the process exits.
    pub cpu_dma_latency_zero: bool,
    /// Stack bytes touched before the loop.
    pub stack_prefaulted_bytes: usize,
    /// Heap bytes touched (and kept by the allocator) before the loop.
    pub heap_prefaulted_bytes: usize,
    /// Human-readable explanations of refusals.
    pub messages: Vec<String>,
}

/// A request the set-up cannot honour.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum RtError {
    /// The CPU does not exist or the process may not run on it.
    #[error("--cpu {cpu}: not a CPU this process may run on (allowed: {allowed})")]
    CpuNotAllowed {
        /// The CPU asked for.
        cpu: usize,
        /// The CPUs the process may use, as a list (e.g. `0-1`).
        allowed: String,
    },
    /// The kernel refused to change the thread's affinity.
    #[error("setting the CPU affinity to {cpus} failed: {reason}")]
    Affinity {
        /// The CPUs asked for.
        cpus: String,
        /// The operating system's reason.
        reason: String,
    },
}

/// The CPU reserved for the loop in this process, or -1.
static RESERVED_CPU: AtomicI64 = AtomicI64::new(-1);

/// The CPUs the process could use before this module changed any affinity (read at the first
/// call into it, which comes before any change).
fn process_cpus() -> &'static [usize] {
    static CPUS: std::sync::OnceLock<Vec<usize>> = std::sync::OnceLock::new();
    CPUS.get_or_init(thread_affinity)
}

/// The CPU reserved for the loop by [`reserve_cpu`], if any.
pub fn reserved_cpu() -> Option<usize> {
    let c = RESERVED_CPU.load(Ordering::Acquire);
    (c >= 0).then_some(c as usize)
}

/// The CPUs the calling thread may run on, ascending.
pub fn thread_affinity() -> Vec<usize> {
    affinity_of(0)
}

/// The CPUs thread `tid` (0: the calling thread) may run on, ascending; empty if it does not
/// exist.
pub fn affinity_of(tid: i32) -> Vec<usize> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: an all-zero cpu_set_t is a valid empty set; the kernel writes at most its size.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        // SAFETY: `set` is valid and writable for size_of::<cpu_set_t>() bytes.
        let rc = unsafe {
            libc::sched_getaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &mut set)
        };
        if rc != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            // SAFETY: `i` < CPU_SETSIZE, inside the set.
            .filter(|&i| unsafe { libc::CPU_ISSET(i, &set) })
            .collect()
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = tid;
        (0..std::thread::available_parallelism().map_or(1, |n| n.get())).collect()
    }
}

/// The calling thread's scheduling policy (`libc::SCHED_OTHER`, `libc::SCHED_FIFO`, ...; the
/// reset-on-fork flag removed).
pub fn thread_policy() -> i32 {
    policy_of(0)
}

/// Thread `tid`'s scheduling policy (0: the calling thread), the reset-on-fork flag removed;
/// -1 if it does not exist.
pub fn policy_of(tid: i32) -> i32 {
    // SAFETY: no pointers.
    let p = unsafe { libc::sched_getscheduler(tid) };
    if p < 0 {
        p
    } else {
        p & !libc::SCHED_RESET_ON_FORK
    }
}

/// Checks that `cpu` is one the process may run on.
pub fn check_cpu(cpu: usize) -> Result<(), RtError> {
    let allowed = process_cpus();
    if allowed.contains(&cpu) {
        Ok(())
    } else {
        Err(RtError::CpuNotAllowed {
            cpu,
            allowed: cpu_list(allowed),
        })
    }
}

/// The process's CPUs without the one reserved for the loop (all of them when none is, or when
/// the loop's is the only one).
fn helper_cpus() -> Vec<usize> {
    let all = process_cpus();
    match reserved_cpu() {
        Some(r) if all.len() > 1 => all.iter().copied().filter(|&c| c != r).collect(),
        _ => all.to_vec(),
    }
}

/// Reserves `cpu` for the loop: records it for [`non_realtime_thread`] and moves every thread
/// the process has now onto its other CPUs (threads spawned later inherit that from their
/// parent). The loop thread then takes the CPU with [`setup_loop_thread`]. With a single
/// allowed CPU nothing moves.
pub fn reserve_cpu(cpu: usize) -> Result<(), RtError> {
    check_cpu(cpu)?;
    RESERVED_CPU.store(cpu as i64, Ordering::Release);
    let others = helper_cpus();
    set_affinity(0, &others)?;
    // The threads already running (a log drain, a network runtime): every one of them, by id.
    // One that exits meanwhile is no error.
    if let Ok(tasks) = std::fs::read_dir("/proc/self/task") {
        for entry in tasks.flatten() {
            if let Some(tid) = entry.file_name().to_str().and_then(|t| t.parse().ok()) {
                let _ = set_affinity(tid, &others);
            }
        }
    }
    Ok(())
}

/// The first call of every thread that is not the loop: SCHED_OTHER at nice 0, set explicitly
/// (a thread spawned by the real-time loop thread would otherwise inherit SCHED_FIFO at the
/// loop's priority), and off the CPU reserved for the loop. Never fails the caller: what could
/// not be set is returned as a message.
pub fn non_realtime_thread() -> Option<String> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` is valid for the call; pid 0 is the calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
    if rc != 0 {
        return Some(format!(
            "could not set SCHED_OTHER on a helper thread: {}",
            std::io::Error::last_os_error()
        ));
    }
    // A thread spawned by the pinned loop thread inherits the loop's single CPU: it moves to
    // the process's other CPUs.
    if reserved_cpu().is_some() {
        if let Err(e) = set_affinity(0, &helper_cpus()) {
            return Some(e.to_string());
        }
    }
    None
}

/// Sets up the calling thread to run the loop: memory locked, SCHED_FIFO at the priority asked
/// (with reset-on-fork, so threads it spawns start at normal priority), minimum timer slack,
/// the CPU asked for (every other thread of the process moved off it, as [`reserve_cpu`]),
/// stack and heap prefaulted. Call it after the helper threads exist where possible: a thread
/// spawned later by this one starts on its single CPU and, while the loop never sleeps (a
/// simulation running as fast as it can), cannot get there to move itself away. Refusals of privileges are reported, not
/// errors; a CPU that cannot be used is an error (checked before anything changes).
pub fn setup_loop_thread(options: &LoopThreadOptions) -> Result<RealtimeReport, RtError> {
    if let Some(cpu) = options.cpu {
        check_cpu(cpu)?;
    }
    let mut report = RealtimeReport {
        memory_locked: false,
        fifo_priority: None,
        cpu: None,
        timer_slack_min: false,
        cpu_dma_latency_zero: false,
        stack_prefaulted_bytes: 0,
        heap_prefaulted_bytes: 0,
        messages: Vec::new(),
    };
    if let Some(cpu) = options.cpu {
        // Every thread the process has now (a log drain, a network runtime) off the CPU, then
        // this one onto it.
        reserve_cpu(cpu)?;
        set_affinity(0, &[cpu])?;
        report.cpu = Some(cpu);
    }
    // SAFETY: mlockall has no memory-safety preconditions; it only changes paging.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        report.memory_locked = true;
    } else {
        report.messages.push(format!(
            "memory locking refused ({}); page faults may delay ticks (run as root or raise `ulimit -l`)",
            std::io::Error::last_os_error()
        ));
    }
    // Timer slack: a sleeping SCHED_OTHER thread may be woken up to 50 us late by default (the
    // kernel ignores slack for real-time threads, but the loop may run without SCHED_FIFO).
    // SAFETY: PR_SET_TIMERSLACK takes an integer argument and has no memory effects.
    report.timer_slack_min =
        unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) } == 0;
    if let Some(priority) = options.fifo_priority {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: `param` is a valid sched_param for the duration of the call; pid 0 is this
        // thread.
        let rc = unsafe {
            libc::sched_setscheduler(0, libc::SCHED_FIFO | libc::SCHED_RESET_ON_FORK, &param)
        };
        if rc == 0 {
            report.fifo_priority = Some(priority);
        } else {
            report.messages.push(format!(
                "SCHED_FIFO priority {priority} refused ({}); running at normal priority (run as root or grant CAP_SYS_NICE)",
                std::io::Error::last_os_error()
            ));
        }
    }
    if options.fifo_priority.is_some() {
        match hold_zero_cpu_dma_latency() {
            Ok(()) => report.cpu_dma_latency_zero = true,
            Err(e) => report.messages.push(format!(
                "/dev/cpu_dma_latency refused ({e}); idle CPUs may halt and wake up late"
            )),
        }
    }
    report.heap_prefaulted_bytes = prefault_heap(PREFAULT_HEAP_BYTES);
    report.stack_prefaulted_bytes = prefault_stack();
    Ok(report)
}

/// Locks memory and asks for SCHED_FIFO at `priority` (1..=99) for the calling thread, with
/// timer slack and prefaulting as [`setup_loop_thread`], no CPU affinity.
pub fn try_realtime(priority: i32) -> RealtimeReport {
    setup_loop_thread(&LoopThreadOptions {
        fifo_priority: Some(priority),
        cpu: None,
    })
    .expect("no CPU asked for, so nothing to refuse")
}

/// Asks the kernel for zero wake-up latency from idle (PM QoS) and holds the request until the
/// process exits: the file must stay open, so it is kept in a process-wide static.
fn hold_zero_cpu_dma_latency() -> std::io::Result<()> {
    use std::io::Write;
    static HELD: std::sync::OnceLock<std::fs::File> = std::sync::OnceLock::new();
    if HELD.get().is_some() {
        return Ok(());
    }
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")?;
    // The request is a binary 32-bit value in microseconds.
    f.write_all(&0i32.to_ne_bytes())?;
    let _ = HELD.set(f);
    Ok(())
}

/// Touches [`PREFAULT_STACK_BYTES`] of the calling thread's stack below this frame.
#[inline(never)]
fn prefault_stack() -> usize {
    let mut block = [0u8; PREFAULT_STACK_BYTES];
    // One write per 4 kB page is enough to fault it in; black_box keeps the writes.
    for i in (0..PREFAULT_STACK_BYTES).step_by(4096) {
        block[i] = 1;
    }
    std::hint::black_box(&mut block);
    PREFAULT_STACK_BYTES
}

/// Allocates, touches and frees `bytes` of heap after telling glibc's allocator to keep freed
/// memory and serve large blocks from the heap rather than fresh mmaps, so that allocations
/// outside the tick (commands, trajectories) reuse pages that are already resident and locked.
fn prefault_heap(bytes: usize) -> usize {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes the allocator's tuning parameters.
    unsafe {
        libc::mallopt(libc::M_TRIM_THRESHOLD, -1);
        libc::mallopt(libc::M_MMAP_MAX, 0);
    }
    let mut block = vec![0u8; bytes];
    for i in (0..bytes).step_by(4096) {
        block[i] = 1;
    }
    std::hint::black_box(&mut block);
    drop(block);
    bytes
}

/// Sets the affinity of thread `tid` (0: the calling thread).
fn set_affinity(tid: libc::pid_t, cpus: &[usize]) -> Result<(), RtError> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: an all-zero cpu_set_t is a valid empty set.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        for &c in cpus {
            if c < libc::CPU_SETSIZE as usize {
                // SAFETY: `c` < CPU_SETSIZE, inside the set.
                unsafe { libc::CPU_SET(c, &mut set) };
            }
        }
        // SAFETY: `set` is a valid cpu_set_t of the size passed.
        let rc =
            unsafe { libc::sched_setaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &set) };
        if rc != 0 {
            return Err(RtError::Affinity {
                cpus: cpu_list(cpus),
                reason: std::io::Error::last_os_error().to_string(),
            });
        }
        Ok(())
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = (tid, cpus);
        Ok(())
    }
}

/// `[0, 1, 2, 5]` as `0-2,5`.
fn cpu_list(cpus: &[usize]) -> String {
    let mut out = Vec::new();
    let mut i = 0;
    while i < cpus.len() {
        let start = cpus[i];
        let mut end = start;
        while i + 1 < cpus.len() && cpus[i + 1] == end + 1 {
            i += 1;
            end = cpus[i];
        }
        out.push(if start == end {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        i += 1;
    }
    if out.is_empty() {
        "none".into()
    } else {
        out.join(",")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists_are_compact() {
        assert_eq!(cpu_list(&[0, 1, 2, 5]), "0-2,5");
        assert_eq!(cpu_list(&[3]), "3");
        assert_eq!(cpu_list(&[]), "none");
        assert_eq!(cpu_list(&[0, 2, 4, 5]), "0,2,4-5");
    }

    #[test]
    fn a_cpu_the_process_may_not_use_is_refused_with_the_allowed_list() {
        let allowed = thread_affinity();
        assert!(!allowed.is_empty());
        let bad = libc::CPU_SETSIZE as usize + 3;
        let e = check_cpu(bad).unwrap_err();
        let text = e.to_string();
        assert!(text.contains(&format!("--cpu {bad}")), "{text}");
        assert!(text.contains(&cpu_list(&allowed)), "{text}");
        assert!(check_cpu(allowed[0]).is_ok());
    }
}
