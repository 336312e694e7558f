//! The spark update (gather, every force, neighbour search, chaos, integration, culling,
//! metrics) at 10k, 100k and 1M sparks, for both presets, over a warmed-up 256^2 flame
//! that is held still (`Simulation::advance_sparks`), so the fluid step is not timed.
//!
//! The sparks start sorted by cell, as a running simulation keeps them; every eighth
//! iteration includes the periodic re-sort.
//!
//! Throughput is reported in spark-steps per second (criterion's elements/s). Each
//! method's flame and each spark set are built when their first benchmark runs, so a
//! filter (`cargo bench -p ff-sim -- paper/1000000`) skips the others' setup.

use criterion::{BatchSize, BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use ff_forces::{NewSpark, SparkSet};
use ff_grid::Vector;
use ff_sim::{Method, Scene, Simulation};

/// `n` sparks spread over the lower two thirds of the domain (where the flame is),
/// with small random velocities: a deterministic LCG, independent of the crates' RNGs.
fn sparks(n: usize) -> SparkSet {
    let mut s = SparkSet::with_capacity(n);
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    for id in 0..n as u64 {
        let position = Vector::new(0.05 + 0.9 * next(), 0.02 + 0.65 * next());
        let velocity = Vector::new(next() - 0.5, next()) * 0.3;
        s.push(NewSpark { id, position, velocity, radius: 0.002 + 0.004 * next(), eta: 1.0 });
    }
    s
}

/// The simulation of `method` over a 30-step-old flame, emission off.
fn held_flame(method: Method) -> Simulation {
    let scene = Scene { method, ..Scene::default() };
    let mut sim = Simulation::builder(scene).emission(false).build().expect("valid scene");
    for _ in 0..30 {
        sim.step().expect("flame stays finite");
    }
    sim
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("spark_update");
    g.sample_size(10);
    for method in [Method::Paper, Method::Kim2017] {
        // Built when the first benchmark of this method runs, so a filter skips the setup.
        let mut sim = None;
        for n in [10_000usize, 100_000, 1_000_000] {
            g.throughput(Throughput::Elements(n as u64));
            let mut initial = None;
            g.bench_function(BenchmarkId::new(method.as_str(), n), |b| {
                let sim = sim.get_or_insert_with(|| held_flame(method));
                // Sorted by cell once, as a running simulation keeps them (every 8 steps).
                let initial = initial.get_or_insert_with(|| {
                    sim.replace_sparks(sparks(n));
                    sim.sort_sparks();
                    sim.replace_sparks(SparkSet::new())
                });
                b.iter_batched(
                    || initial.clone(),
                    |set| {
                        sim.replace_sparks(set);
                        sim.advance_sparks()
                    },
                    BatchSize::LargeInput,
                );
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
