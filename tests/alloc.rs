//! No allocation inside a step once the simulation is warm (a counting global allocator).

use ff_sim::{Method, Scene, Simulation};
use fireflake_tests::alloc::{CountingAlloc, measure};

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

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
            // The one pool thread runs the whole step (and this closure): its counters see
            // every allocation of the step.
            let ((), n, _) = measure(|| {
                for _ in 0..20 {
                    sim.step().unwrap();
                }
            });
            assert_eq!(n, 0, "{method}: {n} allocations in 20 warm steps");
            // The counter does see an allocation on this thread.
            let (v, probe, largest) = measure(|| vec![0u8; 4096]);
            assert!(probe >= 1 && largest >= 4096 && v.len() == 4096);
        });
    }
}
