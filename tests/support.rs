//! Shared helpers of the cross-crate tests.

use ff_forces::SparkSet;
use ff_sim::{Dim, Simulation};

/// FNV-1a over little-endian bytes: a stable hash for golden values (no dependency whose
/// output could change with an upgrade).
#[derive(Debug, Clone, Copy)]
pub struct Fnv(pub u64);

impl Default for Fnv {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    /// Mixes bytes in.
    pub fn bytes(&mut self, data: &[u8]) {
        for &b in data {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x100_0000_01b3);
        }
    }

    /// Mixes the bits of floats in.
    pub fn floats(&mut self, data: &[f32]) {
        for x in data {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
}

/// Hash of every spark column.
#[must_use]
pub fn hash_sparks<D: Dim>(s: &SparkSet<D>) -> u64 {
    let mut h = Fnv::default();
    for &id in s.ids() {
        h.bytes(&id.to_le_bytes());
    }
    for v in s.positions().iter().chain(s.velocities()) {
        for k in 0..D::DIM {
            h.floats(&[v.axis(k)]);
        }
    }
    h.floats(s.radii());
    h.floats(s.temperatures());
    h.floats(s.etas());
    h.floats(s.ages());
    h.bytes(&s.kinds().iter().map(|&k| k as u8).collect::<Vec<_>>());
    h.0
}

/// Hash of the flame's fields and the sparks.
#[must_use]
pub fn hash_state<D: Dim>(sim: &Simulation<D>) -> u64 {
    let mut h = Fnv::default();
    let f = sim.fluid();
    h.floats(f.velocity().u.as_slice());
    h.floats(f.velocity().v.as_slice());
    // Empty in 2D: the 2D hashes are those of the fields they always had.
    h.floats(f.velocity().w.as_slice());
    h.floats(f.temperature().as_slice());
    h.bytes(&hash_sparks(sim.sparks()).to_le_bytes());
    h.0
}

/// Runs `f` inside a rayon pool of `threads` threads.
pub fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool").install(f)
}

/// The one counting allocator of the workspace's tests: a global allocator that forwards
/// to the system allocator and keeps, per thread, the number of allocations, the bytes
/// live and the largest single request. A test binary installs it with
/// `#[global_allocator] static GLOBAL: CountingAlloc = CountingAlloc;` and reads the
/// counters of the thread that did the work (inside `ThreadPool::install` for work on a
/// pool thread).
pub mod alloc {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    /// The counting allocator (see the module docs).
    pub struct CountingAlloc;

    thread_local! {
        static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
        static LIVE_BYTES: Cell<isize> = const { Cell::new(0) };
        static LARGEST: Cell<usize> = const { Cell::new(0) };
    }

    /// What this thread has allocated: a snapshot of its counters.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct Counters {
        /// Allocations and reallocations so far.
        pub allocations: u64,
        /// Bytes allocated and not yet freed (freed memory of another thread's
        /// allocations counts against this thread).
        pub live_bytes: isize,
        /// The largest single request since [`reset_largest`].
        pub largest: usize,
    }

    /// This thread's counters now.
    #[must_use]
    pub fn counters() -> Counters {
        Counters {
            allocations: ALLOCATIONS.with(Cell::get),
            live_bytes: LIVE_BYTES.with(Cell::get),
            largest: LARGEST.with(Cell::get),
        }
    }

    /// Forgets the largest request so far on this thread.
    pub fn reset_largest() {
        LARGEST.with(|l| l.set(0));
    }

    /// Runs `f` and returns its value with this thread's allocations meanwhile and its
    /// largest single request.
    pub fn measure<T>(f: impl FnOnce() -> T) -> (T, u64, usize) {
        reset_largest();
        let before = counters().allocations;
        let t = f();
        let after = counters();
        (t, after.allocations - before, after.largest)
    }

    fn note(new: usize, freed: usize) {
        // `try_with`: a thread being torn down has no cells left, and must not panic.
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        let _ = LIVE_BYTES.try_with(|c| c.set(c.get() + new as isize - freed as isize));
        let _ = LARGEST.try_with(|c| c.set(c.get().max(new)));
    }

    #[expect(
        unsafe_code,
        reason = "a global allocator is an unsafe trait; this one only counts and forwards"
    )]
    // SAFETY: every call forwards to the system allocator with the caller's arguments;
    // the thread-local cells neither allocate nor lock.
    unsafe impl GlobalAlloc for CountingAlloc {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            note(layout.size(), 0);
            // SAFETY: forwarded unchanged.
            unsafe { System.alloc(layout) }
        }

        unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
            note(layout.size(), 0);
            // SAFETY: forwarded unchanged.
            unsafe { System.alloc_zeroed(layout) }
        }

        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            let _ = LIVE_BYTES.try_with(|c| c.set(c.get() - layout.size() as isize));
            // SAFETY: forwarded unchanged.
            unsafe { System.dealloc(ptr, layout) }
        }

        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            note(new_size, layout.size());
            // SAFETY: forwarded unchanged.
            unsafe { System.realloc(ptr, layout, new_size) }
        }
    }
}
