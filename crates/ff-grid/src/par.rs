//! The one way a per-item pass runs in parallel or in sequence: fixed chunks.
//!
//! A pass over sparks (or any per-item columns) is split into chunks of [`CHUNK`] items,
//! a constant, so that the split never depends on the thread count. Each chunk is handed
//! to the closure with its index; a chunk's result depends only on its own items, and
//! per-chunk partial results ([`map_chunks`]) are combined by the caller in chunk order.
//! A pass written this way gives the same bits on one thread or sixty-four, with the
//! `parallel` feature or without it.
//!
//! With the `parallel` feature (on by default) chunks run on the current rayon pool once
//! there are at least two chunks of items and the pool has more than one thread;
//! otherwise, and always without the feature, they run in order on the calling thread.
//!
//! ```
//! use ff_grid::par::{CHUNK, for_each_chunk, map_chunks};
//!
//! let mut x = vec![1.0_f32; 3 * CHUNK + 5];
//! let mut y = vec![0.0_f32; x.len()];
//! // Several columns split together: a tuple of mutable slices.
//! for_each_chunk((&mut x[..], &mut y[..]), |_k, (x, y)| {
//!     for (x, y) in x.iter_mut().zip(y.iter_mut()) {
//!         *y = 2.0 * *x;
//!         *x += 1.0;
//!     }
//! });
//! assert!(y.iter().all(|&y| y == 2.0) && x.iter().all(|&x| x == 2.0));
//!
//! // Partial sums per chunk, added in chunk order: the same bits at any thread count.
//! let mut partials = Vec::new();
//! map_chunks(&mut y[..], &mut partials, |_k, y| y.iter().map(|&v| f64::from(v)).sum::<f64>());
//! assert_eq!(partials.len(), 4);
//! assert_eq!(partials.iter().sum::<f64>(), 2.0 * (3 * CHUNK + 5) as f64);
//! ```

/// Items per chunk. Fixed, so that the split of the work never depends on the number of
/// threads.
pub const CHUNK: usize = 4096;

/// Below this many items a pass runs on the calling thread: handing the work to other
/// threads costs more than it saves.
#[cfg(feature = "parallel")]
pub(crate) const PAR_THRESHOLD: usize = 2 * CHUNK;

/// Columns that split together at an item index: a mutable slice, or a tuple of up to
/// four of them (all of the same length).
pub trait Columns: Send + Sized {
    /// Items in each column.
    fn len(&self) -> usize;
    /// Whether the columns hold no items.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The first `mid` items of every column, and the rest.
    fn split_at(self, mid: usize) -> (Self, Self);
}

impl<T: Send> Columns for &mut [T] {
    #[inline]
    fn len(&self) -> usize {
        <[T]>::len(self)
    }
    #[inline]
    fn split_at(self, mid: usize) -> (Self, Self) {
        self.split_at_mut(mid)
    }
}

impl<T: Sync> Columns for &[T] {
    #[inline]
    fn len(&self) -> usize {
        <[T]>::len(self)
    }
    #[inline]
    fn split_at(self, mid: usize) -> (Self, Self) {
        <[T]>::split_at(self, mid)
    }
}

macro_rules! tuple_columns {
    ($($name:ident $var:ident $idx:tt),+) => {
        impl<$($name: Columns),+> Columns for ($($name,)+) {
            #[inline]
            fn len(&self) -> usize {
                self.0.len()
            }
            #[inline]
            fn split_at(self, mid: usize) -> (Self, Self) {
                $(let $var = self.$idx.split_at(mid);)+
                (($($var.0,)+), ($($var.1,)+))
            }
        }
    };
}
tuple_columns!(A a 0, B b 1);
tuple_columns!(A a 0, B b 1, C c 2);
tuple_columns!(A a 0, B b 1, C c 2, D d 3);
tuple_columns!(A a 0, B b 1, C c 2, D d 3, E e 4);

/// Number of chunks a pass over `n` items makes.
#[inline]
#[must_use]
pub const fn n_chunks(n: usize) -> usize {
    n.div_ceil(CHUNK)
}

/// Whether a pass over `n` items fans out to the thread pool (see the module docs).
#[inline]
#[must_use]
pub fn runs_parallel(n: usize) -> bool {
    #[cfg(feature = "parallel")]
    {
        n >= PAR_THRESHOLD && rayon::current_num_threads() > 1
    }
    #[cfg(not(feature = "parallel"))]
    {
        let _ = n;
        false
    }
}

/// Calls `f(k, chunk)` for every chunk `k` of [`CHUNK`] items of `cols` (the last one
/// shorter), in parallel when [`runs_parallel`].
pub fn for_each_chunk<C: Columns>(cols: C, f: impl Fn(usize, C) + Sync + Send) {
    // One zero-sized slot per chunk: the strided walk without data beside the columns
    // (a `Vec` of `()` never allocates).
    let mut none = vec![(); n_chunks(cols.len())];
    for_each_chunk_strided(cols, &mut none, 1, |k, c, _| f(k, c));
}

/// Calls `f(i, &mut out[i])` for every item, over chunks as [`for_each_chunk`] does.
/// Each call sees only its own output, so a pass written with it gives the same bits on
/// any number of threads.
pub fn for_each_item<T: Send>(out: &mut [T], f: impl Fn(usize, &mut T) + Sync + Send) {
    for_each_chunk(out, |k, chunk: &mut [T]| {
        let base = k * CHUNK;
        for (i, o) in chunk.iter_mut().enumerate() {
            f(base + i, o);
        }
    });
}

/// [`for_each_chunk`] whose calls return a value each: `partials` is resized to the
/// number of chunks and `partials[k]` holds chunk `k`'s value, for the caller to combine
/// in order. `partials` is reused scratch (no allocation once it has held that many).
pub fn map_chunks<C: Columns, P: Send + Default>(
    cols: C,
    partials: &mut Vec<P>,
    f: impl Fn(usize, C) -> P + Sync + Send,
) {
    let n = n_chunks(cols.len());
    partials.clear();
    partials.resize_with(n, P::default);
    // The partials split with the items: one slot per chunk.
    for_each_chunk_with(cols, &mut partials[..], |k, c, slot| *slot = f(k, c));
}

/// Chunks of `cols` paired with one slot of `slots` each (`slots.len()` is the number of
/// chunks).
fn for_each_chunk_with<C: Columns, P: Send>(
    cols: C,
    slots: &mut [P],
    f: impl Fn(usize, C, &mut P) + Sync + Send,
) {
    for_each_chunk_strided(cols, slots, 1, |k, c, s| f(k, c, &mut s[0]));
}

/// [`for_each_chunk`] with `per_chunk` values of `slots` handed to each chunk: chunk `k`
/// gets `slots[k * per_chunk..(k + 1) * per_chunk]` (per-chunk histograms, cursors).
///
/// # Panics
///
/// When `slots.len()` is not `per_chunk` times the number of chunks.
pub fn for_each_chunk_strided<C: Columns, P: Send>(
    cols: C,
    slots: &mut [P],
    per_chunk: usize,
    f: impl Fn(usize, C, &mut [P]) + Sync + Send,
) {
    assert_eq!(slots.len(), per_chunk * n_chunks(cols.len()), "one run of slots per chunk");
    let g = |k: usize, (c, s): (C, &mut [P])| f(k, c, s);
    if runs_parallel(cols.len()) {
        split_with(cols, slots, per_chunk, 0, &g);
    } else {
        let (mut rest, mut slots) = (cols, slots);
        let mut k = 0;
        while !rest.is_empty() {
            let take = rest.len().min(CHUNK);
            let (head, tail) = rest.split_at(take);
            let (s, st) = slots.split_at_mut(per_chunk);
            g(k, (head, s));
            rest = tail;
            slots = st;
            k += 1;
        }
    }
}

/// Runs `a` and `b`, in parallel with the `parallel` feature (`rayon::join`), one after
/// the other without it; for divide-and-conquer passes whose halves write disjoint data.
pub fn join<RA: Send, RB: Send>(a: impl FnOnce() -> RA + Send, b: impl FnOnce() -> RB + Send) -> (RA, RB) {
    #[cfg(feature = "parallel")]
    {
        rayon::join(a, b)
    }
    #[cfg(not(feature = "parallel"))]
    {
        (a(), b())
    }
}

/// Runs `f` over the chunks of `cols` (the first being chunk `first`) each with its
/// `per_chunk` slots, by halving at chunk boundaries with `rayon::join`.
#[cfg(feature = "parallel")]
fn split_with<C: Columns, P: Send>(
    cols: C,
    slots: &mut [P],
    per_chunk: usize,
    first: usize,
    f: &(impl Fn(usize, (C, &mut [P])) + Sync),
) {
    let chunks = n_chunks(cols.len());
    if chunks <= 1 {
        if !cols.is_empty() {
            f(first, (cols, slots));
        }
        return;
    }
    let half = chunks / 2;
    let (a, b) = cols.split_at(half * CHUNK);
    let (sa, sb) = slots.split_at_mut(half * per_chunk);
    rayon::join(|| split_with(a, sa, per_chunk, first, f), || split_with(b, sb, per_chunk, first + half, f));
}

#[cfg(not(feature = "parallel"))]
fn split_with<C: Columns, P: Send>(
    _cols: C,
    _slots: &mut [P],
    _per_chunk: usize,
    _first: usize,
    _f: &(impl Fn(usize, (C, &mut [P])) + Sync),
) {
    unreachable!("runs_parallel is false without the `parallel` feature")
}

/// Runs `f` on a worker thread of the current rayon pool, and returns what it returns
/// (without the `parallel` feature: on the calling thread).
///
/// A simulation step runs many short parallel kernels (a 256^2 fluid step has over a
/// hundred). Started from a thread outside the pool, each kernel is injected into the
/// pool and its caller sleeps until it ends: two thread wake-ups per kernel, about 15-25
/// µs on a virtualised two-core machine, longer than a light 256^2 pass takes on one
/// core. Started from a worker, a kernel's pieces go to that worker's own queue and the
/// other workers steal them, at a few µs. `FluidSim::step` and `Simulation::step` wrap
/// themselves in this, so a caller on the main thread pays the hand-off once per step.
///
/// Runs `f` directly when the calling thread already is a worker of a pool (for example
/// inside `ThreadPool::install`) or when the pool has one thread. Which thread runs `f`
/// never changes what it computes.
///
/// ```
/// let seven = ff_grid::par::in_pool(|| 7);
/// assert_eq!(seven, 7);
/// ```
pub fn in_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    #[cfg(feature = "parallel")]
    {
        if rayon::current_thread_index().is_some() || rayon::current_num_threads() == 1 {
            f()
        } else {
            rayon::scope(|_| f())
        }
    }
    #[cfg(not(feature = "parallel"))]
    {
        f()
    }
}

#[cfg(all(test, feature = "parallel"))]
mod tests {
    use super::*;

    #[test]
    fn runs_on_a_worker_of_a_multi_thread_pool_and_returns_the_value() {
        // The test harness's threads are not rayon workers.
        assert!(rayon::current_thread_index().is_none());
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        // Inside `install` the caller already is a worker: `f` runs right there.
        let (index, value) = pool.install(|| in_pool(|| (rayon::current_thread_index(), 7)));
        assert!(index.is_some());
        assert_eq!(value, 7);
        // From outside, with the global pool: a worker whenever there is more than one thread.
        let index = in_pool(rayon::current_thread_index);
        assert_eq!(index.is_some(), rayon::current_num_threads() > 1);
        // A one-thread pool runs `f` on the caller.
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let caller = std::thread::current().id();
        let same = one.install(|| in_pool(|| std::thread::current().id()));
        assert_ne!(same, caller, "install itself moves to the pool's thread");
        assert_eq!(one.install(|| in_pool(rayon::current_num_threads)), 1);
    }

    /// Every chunk is visited once with its own index and items, at one and two threads,
    /// and partials come back in chunk order.
    #[test]
    fn chunks_are_the_same_at_any_thread_count() {
        for n in [0, 1, CHUNK, PAR_THRESHOLD, 5 * CHUNK + 3] {
            for threads in [1, 2, 3] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let mut ids: Vec<usize> = (0..n).collect();
                let mut seen = vec![usize::MAX; n];
                pool.install(|| {
                    for_each_chunk((&mut ids[..], &mut seen[..]), |k, (ids, seen)| {
                        for (i, s) in ids.iter().zip(seen.iter_mut()) {
                            assert_eq!(*i / CHUNK, k);
                            *s = k;
                        }
                    });
                });
                assert!(seen.iter().enumerate().all(|(i, &k)| k == i / CHUNK), "n {n}, {threads} threads");
                let mut partials: Vec<(usize, usize)> = Vec::new();
                pool.install(|| map_chunks(&ids[..], &mut partials, |k, c| (k, c.len())));
                assert_eq!(partials.len(), n_chunks(n));
                for (k, &(kk, len)) in partials.iter().enumerate() {
                    assert_eq!(kk, k);
                    assert_eq!(len, CHUNK.min(n - k * CHUNK));
                }
                let mut out = vec![0usize; n];
                pool.install(|| for_each_item(&mut out, |i, o| *o = i));
                assert!(out.iter().enumerate().all(|(i, &o)| o == i));
            }
        }
    }
}
