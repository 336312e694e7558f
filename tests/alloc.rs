//! No allocation inside a step once the simulation is warm (a counting global allocator).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use ff_sim::{Method, Scene, Simulation};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

#[expect(unsafe_code, reason = "a global allocator is an unsafe trait; this one only counts and forwards")]
// SAFETY: every call forwards to the system allocator with the caller's arguments.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Steps of a warm simulation allocate nothing: the fluid's scratch, the solver's
/// hierarchy, the force set's buffers, the emitter's candidates and the sparks' columns
/// have all reached their size. The emission cap is lowered so the live count (and with
/// it every per-spark buffer) stops growing during warm-up; one thread, so no worker
/// thread's bookkeeping is counted.
#[test]
fn warm_steps_do_not_allocate() {
    for method in [Method::Paper, Method::Kim2017] {
        let mut scene = Scene { method, ..Scene::default() };
        scene.fluid.nx = 96;
        scene.fluid.ny = 96;
        scene.emission.max_live = 300;
        scene.emission.probability = 1.0;
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        pool.install(|| {
            let mut sim = Simulation::new(scene).unwrap();
            for _ in 0..200 {
                sim.step().unwrap();
            }
            assert!(sim.sparks().len() >= 250, "{method}: the cap was not reached");
            ALLOCATIONS.store(0, Ordering::Relaxed);
            COUNTING.store(true, Ordering::Relaxed);
            for _ in 0..20 {
                sim.step().unwrap();
            }
            COUNTING.store(false, Ordering::Relaxed);
            let n = ALLOCATIONS.load(Ordering::Relaxed);
            assert_eq!(n, 0, "{method}: {n} allocations in 20 warm steps");
        });
    }
}
