//! What the flame's memory counts say is what the allocator hands out: the bytes a
//! built, stepped flame holds match `FluidSim::bytes` (and stay within
//! `FluidConfig::estimated_bytes`, which `validate` holds to `MAX_FLUID_BYTES`), and
//! warm steps, 2D or 3D, allocate nothing.

use ff_fluid::{Advection, FluidConfig, FluidSim, Source, SourceShape};
use fireflake_tests::alloc::{CountingAlloc, counters};

// The workspace's one counting allocator.
#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

fn live() -> i64 {
    counters().live_bytes as i64
}

fn allocations() -> u64 {
    counters().allocations
}

/// Builds and steps the flame of `config` on this thread and returns it with the bytes it
/// holds by the allocator's count.
fn held(config: FluidConfig, solid: bool) -> (FluidSim, i64) {
    let before = live();
    let mut sim = FluidSim::new(config, 1).unwrap();
    if solid {
        let n = sim.shape().n_cells();
        sim.set_solid_mask(&(0..n).map(|c| c % 7 == 3).collect::<Vec<_>>()).unwrap();
    }
    for _ in 0..3 {
        sim.step();
    }
    let bytes = live() - before;
    (sim, bytes)
}

/// On one thread (so the allocator's counters see every allocation of the steps): the
/// flame's own count matches the allocator's to within the small bookkeeping neither
/// counts (the solver's level list, the sources, the per-mode flicker tables), for 2D
/// and 3D, both schemes, with and without viscosity and solids; the estimate bounds it;
/// and then 20 warm steps allocate nothing.
#[test]
fn the_memory_counts_match_the_allocator_and_warm_steps_allocate_nothing() {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    pool.install(|| {
        let flame3 = FluidConfig {
            nx: 24,
            ny: 20,
            nz: Some(16),
            sources: vec![Source {
                region: SourceShape::Box { centre: [0.5, 0.1, 0.33], size: [0.3, 0.1, 0.3] },
                ..Source::rising_flame_3d()
            }],
            ..FluidConfig::default()
        };
        let flame2 = FluidConfig { nx: 48, ny: 40, ..FluidConfig::default() };
        for base in [flame2, flame3] {
            for (advection, viscosity, solid) in
                [(Advection::SemiLagrangian, 0.0, false), (Advection::MacCormack, 1e-4, true)]
            {
                let config = FluidConfig { advection, viscosity, ..base.clone() };
                let estimate = config.estimated_bytes().unwrap();
                let (mut sim, bytes) = held(config, solid);
                let counted = sim.bytes() as i64;
                let slack = 4 * 1024;
                assert!(
                    (bytes - counted).abs() <= slack,
                    "{:?} {advection:?}: the allocator holds {bytes} bytes, FluidSim::bytes says {counted}",
                    sim.shape()
                );
                assert!(counted as u64 <= estimate, "{counted} > estimate {estimate}");
                let before = allocations();
                for _ in 0..20 {
                    sim.step();
                }
                let n = allocations() - before;
                assert_eq!(n, 0, "{:?} {advection:?}: {n} allocations in 20 warm steps", sim.shape());
            }
        }
    });
}

/// The target: the default 3D flame at 128^3 needs at most 120 bytes per cell, pressure
/// solve included, by the estimate (which counts every optional buffer of the
/// configuration, so the built flame holds no more).
#[test]
fn the_3d_flame_needs_at_most_120_bytes_per_cell() {
    let config = FluidConfig {
        nx: 128,
        ny: 128,
        nz: Some(128),
        sources: vec![Source::rising_flame_3d()],
        ..FluidConfig::default()
    };
    let per_cell = config.estimated_bytes().unwrap() as f64 / (128.0 * 128.0 * 128.0);
    assert!(per_cell <= 120.0, "{per_cell} bytes per cell");
}
