//! Keeping the pool's other worker awake through a short serial section.
//!
//! A rayon worker that finds no work spins briefly and then sleeps; on this project's 2-core
//! VM waking it again for the next `rayon::join` costs tens of microseconds, more than the
//! short serial sections between a step's parallel ones take. [`serial_awake`] runs such a
//! section while offering the other worker a job that spins until the section ends, so that
//! it is still awake for the next join. Measured on the skin bench's arm (two bodies stepped
//! alternately in one process, with and without): the geometric constraint's mean
//! 1.088 → 1.019 ms and the step's 4.354 → 4.252 ms (docs/benchmarks.md, session 14).
//!
//! Only for short sections: a worker that takes the spinning job is held until the section
//! ends, and in the coupled runner the pool's other thread may be the one that would run
//! the cloth's next piece of work.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Sets the flag when dropped (also when the section panics, so the spinner ends and the
/// join passes the panic on).
struct SetOnDrop<'a>(&'a AtomicBool);

impl Drop for SetOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
    }
}

/// Runs `f` (on the calling thread, inside a pool) while another worker of the current rayon
/// pool, if one is idle, spins until `f` returns (see the module docs), and returns `f`'s
/// result. If no worker takes the spinning job, the thread that ran `f` finds it after `f`
/// and it returns at once; it also returns at once if that thread picks it up while `f`
/// itself waits inside rayon (a nested `install` or `join`), which would otherwise wait for
/// itself.
pub fn serial_awake<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    let done = AtomicBool::new(false);
    let owner = AtomicUsize::new(usize::MAX);
    let (r, ()) = rayon::join(
        || {
            owner.store(
                rayon::current_thread_index().unwrap_or(usize::MAX - 1),
                Ordering::Relaxed,
            );
            let _set = SetOnDrop(&done);
            f()
        },
        || {
            let me = rayon::current_thread_index().unwrap_or(usize::MAX - 1);
            while !done.load(Ordering::Acquire) {
                if owner.load(Ordering::Relaxed) == me {
                    return;
                }
                std::hint::spin_loop();
            }
        },
    );
    r
}

/// [`serial_awake`] when `parallel` (parallel work follows the section), else just `f`.
pub fn serial_awake_if<R: Send>(parallel: bool, f: impl FnOnce() -> R + Send) -> R {
    if parallel { serial_awake(f) } else { f() }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
    }

    /// `f`'s result, or a test failure if it has not returned within 20 s (a hang fails the
    /// test instead of stalling the suite).
    fn within_20s<R: Send + 'static>(f: impl FnOnce() -> R + Send + 'static) -> R {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let _ = tx.send(f());
        });
        rx.recv_timeout(std::time::Duration::from_secs(20))
            .expect("serial_awake hung")
    }

    /// The section's result comes back on one thread and on two, in and outside the pool.
    #[test]
    fn returns_the_sections_result() {
        for threads in [1, 2] {
            let sum = pool(threads).install(|| serial_awake(|| (1..=100u64).sum::<u64>()));
            assert_eq!(sum, 5050);
        }
        assert_eq!(serial_awake(|| 7), 7);
        assert_eq!(serial_awake_if(false, || 8), 8);
    }

    /// A section that itself waits inside rayon (a nested join and an `install` into another
    /// pool) while its own spinner may be popped by the same thread: it ends.
    #[test]
    fn a_section_that_uses_rayon_does_not_wait_for_itself() {
        for threads in [1, 2] {
            let r = within_20s(move || {
                let other = pool(1);
                pool(threads).install(|| {
                    serial_awake(|| {
                        let (a, b) = rayon::join(|| 1, || 2);
                        a + b + other.install(|| 3)
                    })
                })
            });
            assert_eq!(r, 6);
        }
    }

    /// A section that panics ends the spinner: the panic reaches the caller instead of the
    /// join waiting forever.
    #[test]
    fn a_panicking_section_does_not_hang() {
        for threads in [1, 2] {
            let r = within_20s(move || {
                pool(threads).install(|| {
                    std::panic::catch_unwind(|| serial_awake(|| -> u32 { panic!("section") }))
                        .is_err()
                })
            });
            assert!(r);
        }
    }
}
