//! The dynamics compiled twice, for any x86-64 processor and for one with AVX2, chosen when
//! called.
//!
//! The routines are short chains of 3-vector arithmetic. Compiled for the x86-64 baseline
//! (SSE2), every operation takes two-operand instructions and register copies; with AVX's
//! three-operand encoding and wider registers the same code takes 0.8-0.9 of the time here
//! (criterion, the two builds alternated: RNEA 0.88, inertia matrix 0.93, gravity 0.78,
//! articulated-body algorithm 0.80). Building the whole project with
//! `-C target-cpu=native` would give that too, but the binary would then fault on any older
//! processor it is copied to. So the hot routines run through [`fastest`]: compiled once as
//! is and once with AVX2 enabled, the second taken when the processor reports AVX2.
//!
//! FMA is deliberately not enabled: Rust never fuses a multiply and an add on its own, and
//! keeping every product rounded makes both versions give the same bits (tested), so a
//! simulation replays identically on any machine.

/// `fastest!(expression)`: the expression evaluated by code compiled for AVX2 when this
/// processor has it. The expression becomes a closure inlined into both versions, so whatever
/// it calls `#[inline(always)]` is compiled into each.
macro_rules! fastest {
    ($routine:expr) => {
        $crate::isa::run_fastest(
            #[inline(always)]
            || $routine,
        )
    };
}
pub(crate) use fastest;

/// `routine()`, compiled for AVX2 when this processor has it.
#[inline(always)]
pub(crate) fn run_fastest<R>(routine: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has just reported AVX2, the only feature enabled.
            return unsafe { with_avx2(routine) };
        }
    }
    routine()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn with_avx2<R>(routine: impl FnOnce() -> R) -> R {
    routine()
}

/// `routine()` compiled for the baseline only, for the tests that compare the two.
#[cfg(test)]
pub(crate) fn run_baseline<R>(routine: impl FnOnce() -> R) -> R {
    routine()
}
