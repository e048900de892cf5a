//! Parallel or sequential iteration, chosen by the `parallel` feature: [`par_iter!`] and
//! [`par_iter_mut!`] give rayon's parallel iterators with it and the standard ones without,
//! so each loop is written once. The results do not depend on the choice: every output is
//! computed by one task in a fixed order.

/// `$e.par_iter()` with the `parallel` feature, `$e.iter()` without.
macro_rules! par_iter {
    ($e:expr) => {{
        #[cfg(feature = "parallel")]
        let it = rayon::prelude::IntoParallelRefIterator::par_iter(&$e);
        #[cfg(not(feature = "parallel"))]
        let it = $e.iter();
        it
    }};
}

/// `$e.par_iter_mut()` with the `parallel` feature, `$e.iter_mut()` without.
macro_rules! par_iter_mut {
    ($e:expr) => {{
        #[cfg(feature = "parallel")]
        let it = rayon::prelude::IntoParallelRefMutIterator::par_iter_mut(&mut $e);
        #[cfg(not(feature = "parallel"))]
        let it = $e.iter_mut();
        it
    }};
}

pub(crate) use {par_iter, par_iter_mut};

#[cfg(feature = "parallel")]
pub(crate) use rayon::prelude::{IndexedParallelIterator, ParallelIterator};

/// The sequential stand-in for rayon's `with_min_len` (a no-op).
#[cfg(not(feature = "parallel"))]
pub(crate) trait IndexedParallelIterator: Sized {
    /// Returns `self`: a sequential iterator runs as one task.
    fn with_min_len(self, _min: usize) -> Self {
        self
    }
}

#[cfg(not(feature = "parallel"))]
impl<I: Iterator> IndexedParallelIterator for I {}

/// The smallest task for `len` items split into tasks of at least `chunk`: `chunk` when there
/// are two tasks' worth, else `len` (one task, run in order on the calling thread).
pub(crate) fn min_len(len: usize, chunk: usize) -> usize {
    if len >= 2 * chunk { chunk } else { len.max(1) }
}

/// Runs `f` inside rayon's pool (one entry per call, so the parallel loops in `f` fork and
/// join inside it) with the `parallel` feature; directly without.
pub(crate) fn in_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    #[cfg(feature = "parallel")]
    {
        rayon::scope(|_| f())
    }
    #[cfg(not(feature = "parallel"))]
    {
        f()
    }
}
