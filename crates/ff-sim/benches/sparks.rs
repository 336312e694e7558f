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
use ff_forces::SparkSet;
use ff_sim::Method;

#[path = "fixtures/sparks.rs"]
mod fixture;
use fixture::{held_flame, sparks};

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
