//! Software prefetch: a hint to the cache, with no effect on any result.
//!
//! The SSOR sweeps read each row's blocks through a slot list, one row after another along a
//! chain of dependencies, and on this project's 2-core VM a single-thread profile put half of
//! the backward sweep's samples on its first block load (the blocks come from L3 or memory).
//! Asking for a row's blocks a few rows ahead hides that latency where memory is contended
//! (criterion, alternated, in the VM's slow phases: arm step 5–27 % and torso 10–20 % faster);
//! on a quiet machine the hardware prefetchers already follow the nearly sequential reads and
//! nine alternated rounds showed no difference (docs/benchmarks.md, session 13). The
//! instruction comes from `pulp`'s safe wrapper of `_mm_prefetch` (SSE, on every x86-64); on
//! other targets [`Prefetch::range`] does nothing.

/// How many rows ahead of the row being swept the sweeps prefetch (on the torso bench 2, 4 and
/// 8 measured alike, 16 a little worse).
pub(crate) const ROWS_AHEAD: usize = 4;

/// `_MM_HINT_T0`: into all cache levels.
#[cfg(any(target_arch = "x86_64", target_arch = "x86"))]
const HINT_T0: i32 = 3;

/// A cache-hint token: [`Prefetch::range`] prefetches the cache lines of a run of elements.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Prefetch {
    #[cfg(any(target_arch = "x86_64", target_arch = "x86"))]
    sse: Option<pulp::x86::V1>,
}

impl Prefetch {
    /// The token for this CPU (a no-op where the instruction is missing).
    #[must_use]
    pub(crate) fn new() -> Self {
        Self {
            #[cfg(any(target_arch = "x86_64", target_arch = "x86"))]
            sse: pulp::x86::V1::try_new(),
        }
    }

    /// Asks for the cache lines from the start of the lower of `first` and `last` to the end
    /// of the higher (two elements of one slice, in either order).
    #[inline(always)]
    pub(crate) fn range<T>(self, first: &T, last: &T) {
        #[cfg(any(target_arch = "x86_64", target_arch = "x86"))]
        if let Some(v1) = self.sse {
            let (a, b) = (first as *const T as usize, last as *const T as usize);
            let (lo, hi) = (a.min(b), a.max(b) + std::mem::size_of::<T>());
            let mut line = lo & !63;
            while line < hi {
                v1.sse._mm_prefetch::<HINT_T0>(line as *const i8);
                line += 64;
            }
        }
        #[cfg(not(any(target_arch = "x86_64", target_arch = "x86")))]
        let _ = (first, last);
    }
}
