//! Data-parallel loops that run on rayon with the `parallel` feature and serially without it.
//!
//! Every parallel loop in snug is per element (or per fixed chunk) and deterministic, so the
//! serial loop over the same elements gives the same bits. A loop is written once, against
//! rayon's method names, with this module's prelude in scope:
//!
//! ```
//! use snug_numerics::par::prelude::*;
//!
//! let x = vec![1.0_f64, 2.0, 3.0, 4.0];
//! let mut y = vec![0.0; 4];
//! y.par_iter_mut()
//!     .zip(x.par_iter())
//!     .with_min_len(2)
//!     .for_each(|(y, x)| *y = 2.0 * x);
//! assert_eq!(y, [2.0, 4.0, 6.0, 8.0]);
//! let squares: Vec<usize> = (0..4_usize).into_par_iter().map(|i| i * i).collect();
//! assert_eq!(squares, [0, 1, 4, 9]);
//! ```
//!
//! With `parallel` the prelude is `rayon::prelude`; without it, the same names
//! (`par_iter`, `par_iter_mut`, `par_chunks`, `par_chunks_mut`, `into_par_iter`,
//! `with_min_len`, `with_max_len`) return the standard library's sequential iterators. Only
//! the adaptors both have with the same meaning (`zip`, `enumerate`, `map`, `for_each`,
//! `collect`, ...) belong in such a loop; reductions whose result depends on the grouping
//! (a rayon float `sum`) do not. [`join`] and [`in_pool`] stand for `rayon::join` and
//! `rayon::scope` and run their closures in order on the calling thread without the feature.

/// The iterator traits: rayon's with the `parallel` feature, sequential stand-ins without.
pub mod prelude {
    #[cfg(feature = "parallel")]
    pub use rayon::prelude::*;

    #[cfg(not(feature = "parallel"))]
    pub use super::serial::{IntoParallelIterator, ParallelIterator, ParallelSlice};
}

/// Runs `a` and `b`, in parallel with the `parallel` feature (`rayon::join`), else `a` then
/// `b` on the calling thread.
pub fn join<A, B, RA, RB>(a: A, b: B) -> (RA, RB)
where
    A: FnOnce() -> RA + Send,
    B: FnOnce() -> RB + Send,
    RA: Send,
    RB: Send,
{
    #[cfg(feature = "parallel")]
    {
        rayon::join(a, b)
    }
    #[cfg(not(feature = "parallel"))]
    {
        (a(), b())
    }
}

/// Runs `f` on a thread of rayon's pool, the caller waiting for it (`rayon::scope`), so that
/// the parallel loops inside `f` fork and join within the pool; without the `parallel`
/// feature, a plain call.
pub fn in_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    #[cfg(feature = "parallel")]
    {
        rayon::scope(|_| f())
    }
    #[cfg(not(feature = "parallel"))]
    {
        f()
    }
}

/// The number of threads the loops run on: rayon's current thread count with the `parallel`
/// feature, else 1.
#[must_use]
pub fn current_num_threads() -> usize {
    #[cfg(feature = "parallel")]
    {
        rayon::current_num_threads()
    }
    #[cfg(not(feature = "parallel"))]
    {
        1
    }
}

/// Sequential stand-ins for the rayon traits, with rayon's method names.
#[cfg(not(feature = "parallel"))]
mod serial {
    use std::slice::{Chunks, ChunksMut, Iter, IterMut};

    /// `par_iter`, `par_iter_mut`, `par_chunks` and `par_chunks_mut` on slices (and, through
    /// auto-deref, on `Vec`s) as the slice's sequential iterators.
    pub trait ParallelSlice<T> {
        /// [`slice::iter`].
        fn par_iter(&self) -> Iter<'_, T>;
        /// [`slice::iter_mut`].
        fn par_iter_mut(&mut self) -> IterMut<'_, T>;
        /// [`slice::chunks`].
        fn par_chunks(&self, size: usize) -> Chunks<'_, T>;
        /// [`slice::chunks_mut`].
        fn par_chunks_mut(&mut self, size: usize) -> ChunksMut<'_, T>;
    }

    impl<T> ParallelSlice<T> for [T] {
        fn par_iter(&self) -> Iter<'_, T> {
            self.iter()
        }
        fn par_iter_mut(&mut self) -> IterMut<'_, T> {
            self.iter_mut()
        }
        fn par_chunks(&self, size: usize) -> Chunks<'_, T> {
            self.chunks(size)
        }
        fn par_chunks_mut(&mut self, size: usize) -> ChunksMut<'_, T> {
            self.chunks_mut(size)
        }
    }

    /// `into_par_iter` as [`IntoIterator::into_iter`].
    pub trait IntoParallelIterator: IntoIterator + Sized {
        /// [`IntoIterator::into_iter`].
        fn into_par_iter(self) -> Self::IntoIter {
            self.into_iter()
        }
    }

    impl<I: IntoIterator> IntoParallelIterator for I {}

    /// rayon's splitting hints, which a sequential iterator ignores, and the rayon adaptors
    /// whose names the standard library spells differently.
    pub trait ParallelIterator: Iterator + Sized {
        /// [`Iterator::position`]: the index of the first item that satisfies `predicate`.
        fn position_first(mut self, predicate: impl FnMut(Self::Item) -> bool) -> Option<usize> {
            self.position(predicate)
        }
        /// [`Iterator::find`]: the first item that satisfies `predicate`.
        fn find_first(mut self, predicate: impl FnMut(&Self::Item) -> bool) -> Option<Self::Item> {
            self.find(predicate)
        }
        /// [`Iterator::for_each`] with one scratch value from `init` shared by all items
        /// (rayon makes one per task).
        fn for_each_init<T>(
            self,
            init: impl FnOnce() -> T,
            mut op: impl FnMut(&mut T, Self::Item),
        ) {
            let mut scratch = init();
            self.for_each(|item| op(&mut scratch, item));
        }
        /// No effect: rayon's minimum number of items per task.
        #[must_use]
        fn with_min_len(self, _min: usize) -> Self {
            self
        }
        /// No effect: rayon's maximum number of items per task.
        #[must_use]
        fn with_max_len(self, _max: usize) -> Self {
            self
        }
    }

    impl<I: Iterator> ParallelIterator for I {}
}

#[cfg(test)]
mod tests {
    use super::prelude::*;

    /// The loop forms the engines use give the same elements in the same places with and
    /// without the feature (this test runs in both builds).
    #[test]
    fn loops_visit_every_element_in_place() {
        let x: Vec<u64> = (0..1000).collect();
        let mut y = vec![0_u64; 1000];
        y.par_chunks_mut(64)
            .zip(x.par_chunks(64))
            .enumerate()
            .with_min_len(2)
            .for_each(|(c, (ys, xs))| {
                for (o, (y, x)) in ys.iter_mut().zip(xs).enumerate() {
                    *y = x * 3 + (c * 64 + o) as u64;
                }
            });
        assert!(y.iter().enumerate().all(|(i, &v)| v == 4 * i as u64));
        let collected: Vec<u64> = (0..1000_u64).into_par_iter().map(|i| i + 1).collect();
        assert_eq!(collected, (1..=1000).collect::<Vec<_>>());
        let (a, b) = super::join(|| x.par_iter().map(|v| v * 2).collect::<Vec<_>>(), || 7);
        assert_eq!((a[999], b), (1998, 7));
        assert_eq!(super::in_pool(|| 5), 5);
        assert!(super::current_num_threads() >= 1);
    }
}
