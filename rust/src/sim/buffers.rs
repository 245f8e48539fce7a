//! Buffers of kept samples, reused from one run to the next.
//!
//! ```text
//!   a run keeping count samples of width w writes count·w values:   take(count·w) → buffer
//!   the caller is done with the samples (NumPy let go of the array): give(buffer)
//! ```
//!
//! A run that keeps every sample fills a few buffers of megabytes, and a fresh buffer of
//! that size is fresh pages: glibc serves it from a new mapping (or from heap it trimmed
//! back), and the first touch of every 4 KiB page is a page fault. The paper's 16-state open
//! loop at 10⁵ steps keeps 12.8 MB of samples: its stepping takes 3.6 ms, the whole run
//! 15–22 ms in fresh buffers and 6–8 ms in buffers already mapped (measured on a 2-core
//! KVM guest, `benches/bench_sim.py --goals`). A study runs the same loop over and over,
//! so the buffers of a run whose results were dropped are kept here, at most
//! [`MAX_POOLED_VALUES`] values in all (the oldest go first), and a later run of a size they
//! fit writes into memory that is already mapped. Buffers below [`MIN_POOLED_VALUES`] are
//! left to the allocator, which reuses them anyway. What a buffer held is never read again:
//! a buffer is taken empty (length 0) and only the values a run writes become its contents.

use std::sync::Mutex;

/// Buffers of fewer values (256 KiB) are not pooled.
pub const MIN_POOLED_VALUES: usize = 1 << 15;
/// The pool of kept samples holds at most this many values (64 MiB) in all.
pub const MAX_POOLED_VALUES: usize = 1 << 23;

/// The process's pool of kept-sample buffers.
static SAMPLES: Pool = Pool::new(MAX_POOLED_VALUES);

/// An empty buffer with room for `count` values from the process's pool ([`Pool::take`]).
pub fn take(count: usize) -> Option<Vec<f64>> {
    SAMPLES.take(count)
}

/// Hands `buffer` back to the process's pool ([`Pool::give`]).
pub fn give(buffer: Vec<f64>) {
    SAMPLES.give(buffer);
}

/// Buffers kept for reuse, oldest first, at most `max` values in all.
pub struct Pool {
    buffers: Mutex<Vec<Vec<f64>>>,
    max: usize,
}

impl Pool {
    /// An empty pool of at most `max` values.
    pub const fn new(max: usize) -> Self {
        Pool { buffers: Mutex::new(Vec::new()), max }
    }

    /// An empty buffer with room for `count` values: the smallest kept one that fits and
    /// holds at most twice `count` (so that a small run does not pin a large buffer), or
    /// `None` (then the caller allocates) when there is none or `count` is below
    /// [`MIN_POOLED_VALUES`].
    pub fn take(&self, count: usize) -> Option<Vec<f64>> {
        if count < MIN_POOLED_VALUES {
            return None;
        }
        let mut buffers = self.buffers.lock().ok()?;
        let fits = |b: &Vec<f64>| b.capacity() >= count && b.capacity() / 2 <= count;
        let (best, _) = buffers.iter().enumerate().filter(|(_, b)| fits(b)).min_by_key(|(_, b)| b.capacity())?;
        Some(buffers.remove(best))
    }

    /// Keeps `buffer` (emptied) for a later run; the oldest buffers leave to make room, and
    /// a buffer below [`MIN_POOLED_VALUES`] or above the pool's bound is freed at once.
    pub fn give(&self, mut buffer: Vec<f64>) {
        let size = buffer.capacity();
        if !(MIN_POOLED_VALUES..=self.max).contains(&size) {
            return;
        }
        buffer.clear();
        let Ok(mut buffers) = self.buffers.lock() else { return };
        let mut held: usize = buffers.iter().map(Vec::capacity).sum();
        while held + size > self.max {
            held -= buffers.remove(0).capacity();
        }
        buffers.push(buffer);
    }

    /// The addresses of the kept buffers, oldest first (for tests).
    #[cfg(test)]
    fn addresses(&self) -> Vec<*const f64> {
        self.buffers.lock().unwrap().iter().map(|b| b.as_ptr()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_buffer_given_back_is_taken_again_empty() {
        let pool = Pool::new(MAX_POOLED_VALUES);
        let mut buffer = Vec::with_capacity(MIN_POOLED_VALUES * 3 / 2);
        buffer.extend((0..1000).map(f64::from));
        let address = buffer.as_ptr();
        pool.give(buffer);
        assert!(pool.take(MIN_POOLED_VALUES / 2).is_none(), "below the pooled size");
        assert!(pool.take(MIN_POOLED_VALUES * 4).is_none(), "does not fit");
        let again = pool.take(MIN_POOLED_VALUES).expect("fits");
        assert_eq!((again.as_ptr(), again.len()), (address, 0));
        assert!(pool.take(MIN_POOLED_VALUES).is_none(), "taken once");
    }

    #[test]
    fn a_small_run_does_not_take_a_large_buffer() {
        let pool = Pool::new(MAX_POOLED_VALUES);
        pool.give(Vec::with_capacity(4 * MIN_POOLED_VALUES));
        assert!(pool.take(MIN_POOLED_VALUES).is_none());
        assert!(pool.take(2 * MIN_POOLED_VALUES).is_some());
    }

    #[test]
    fn the_pool_is_bounded_and_the_oldest_leave_first() {
        let max = 8 * MIN_POOLED_VALUES;
        let pool = Pool::new(max);
        let buffers: Vec<Vec<f64>> = (0..6).map(|_| Vec::with_capacity(max / 4)).collect();
        let addresses: Vec<*const f64> = buffers.iter().map(|b| b.as_ptr()).collect();
        for buffer in buffers {
            pool.give(buffer);
        }
        assert_eq!(pool.addresses(), addresses[2..]);
        pool.give(Vec::with_capacity(MIN_POOLED_VALUES - 1));
        pool.give(Vec::with_capacity(max + 1));
        assert_eq!(pool.addresses().len(), 4);
    }
}
