//! The instruction set of the hot loops, chosen at run time.
//!
//! The crates are compiled for the baseline of their target (on x86-64: SSE2, two `f64`
//! lanes per instruction), so that one binary runs on every machine. The loops over
//! scenarios are written to vectorise; [`vectorized`] runs them recompiled for AVX2
//! (x86-64-v3: four lanes) when the CPU has it, detected once at run time (through
//! [`pulp`], so no `unsafe` appears in this workspace).
//!
//! **The results do not depend on the instruction set**, bit for bit: the loops use only
//! IEEE-754 operations that are correctly rounded lane by lane (`+ - * /`, `sqrt`,
//! compares and selects, integer bit operations), and rustc never fuses a multiply and
//! an add nor reorders a sum, so a wider instruction only runs more lanes at once. The
//! test `tests/simd.rs` checks it on every built-in utility, and `planner` checks it on
//! whole plans. [`set_baseline_only`] turns the wide path off, to check this on a
//! user's own machine or to measure what it gains.
//!
//! ```
//! use utility::simd::{self, InstructionSet};
//! let isa = simd::active();
//! assert!(matches!(isa, InstructionSet::Baseline | InstructionSet::Avx2));
//! // The closure runs with the active instruction set; its result is the same either way.
//! let s: f64 = simd::vectorized(#[inline(always)] || (1..=100).map(|i| (i as f64).sqrt()).sum());
//! assert!((s - 671.4629).abs() < 1e-4);
//! ```

use std::sync::atomic::{AtomicBool, Ordering};

/// An instruction set the hot loops can run with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum InstructionSet {
    /// The compilation target's baseline (on x86-64: SSE2).
    Baseline,
    /// x86-64-v3: AVX2 (with FMA, BMI and the others of the level; no fused
    /// multiply-add is ever emitted, see the module documentation).
    Avx2,
}

impl std::fmt::Display for InstructionSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Baseline => "baseline (SSE2 on x86-64)",
            Self::Avx2 => "AVX2 (x86-64-v3)",
        })
    }
}

static BASELINE_ONLY: AtomicBool = AtomicBool::new(false);

/// Restricts the hot loops to the baseline instruction set (`true`) or lets them use the
/// widest one the CPU has (`false`, the default), for the whole process and from the next
/// call on. Results are the same either way; this exists to check that, and to measure
/// the speed-up.
pub fn set_baseline_only(baseline_only: bool) {
    BASELINE_ONLY.store(baseline_only, Ordering::Relaxed);
}

/// The instruction set [`vectorized`] runs with now.
pub fn active() -> InstructionSet {
    #[cfg(target_arch = "x86_64")]
    if !BASELINE_ONLY.load(Ordering::Relaxed) && pulp::x86::V3::is_available() {
        return InstructionSet::Avx2;
    }
    InstructionSet::Baseline
}

/// Runs `f` compiled for the [`active`] instruction set.
///
/// Only code inlined into `f` is recompiled: mark the closure itself
/// `#[inline(always)]` (`vectorized(#[inline(always)] || ...)`), and the functions with the
/// hot loops it calls too; calls through a trait object or to an outlined function run at
/// the baseline. Nested calls are fine and cheap (one relaxed atomic load and a branch).
#[inline(always)]
pub fn vectorized<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if !BASELINE_ONLY.load(Ordering::Relaxed)
        && let Some(v3) = pulp::x86::V3::try_new()
    {
        return v3.vectorize(f);
    }
    f()
}
