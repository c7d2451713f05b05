//! The real-time side of the log: a bounded lock-free single-producer/single-consumer ring
//! (`rtrb`) the servo tick pushes into. Pushing never blocks or allocates; a full ring drops
//! the record and counts it, and the count is in every summary.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use super::TickRecord;

/// Counters the ring's two sides share (and anyone holding a clone, e.g. a status reader).
#[derive(Debug, Default)]
pub struct LogCounters {
    /// Records dropped because the ring was full.
    pub dropped: AtomicU64,
    /// Records the drain thread took but could not keep in some output (write errors).
    pub unwritten: AtomicU64,
    /// Write errors met so far.
    pub write_errors: AtomicU64,
}

/// The real-time side: pushes records, counting those that do not fit.
pub struct LogProducer {
    pub(super) ring: rtrb::Producer<TickRecord>,
    pub(super) counters: Arc<LogCounters>,
    pub(super) pushed: u64,
}

impl LogProducer {
    /// Pushes a record; never blocks or allocates. A full ring drops it and counts it.
    #[inline]
    pub fn push(&mut self, record: TickRecord) {
        if self.ring.push(record).is_ok() {
            self.pushed += 1;
        } else {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Records dropped so far because the ring was full.
    pub fn dropped(&self) -> u64 {
        self.counters.dropped.load(Ordering::Relaxed)
    }

    /// Free slots in the ring now.
    pub fn room(&self) -> usize {
        self.ring.slots()
    }

    /// Records accepted so far.
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    /// Records lost to write errors so far (also in the final summary).
    pub fn unwritten(&self) -> u64 {
        self.counters.unwritten.load(Ordering::Relaxed)
    }

    /// The shared counters, for a status reader on another thread.
    pub fn counters(&self) -> Arc<LogCounters> {
        self.counters.clone()
    }
}
