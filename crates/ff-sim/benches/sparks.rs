//! The spark update (gather, every force, neighbour search, chaos, integration, culling,
//! metrics) at 10k, 100k and 1M sparks, for both presets, over a warmed-up 256^2 flame
//! that is held still (`Simulation::advance_sparks`), so the fluid step is not timed.
//!
//! `spark_update_3d/paper/1000000`: the `paper` update of one million 3D sparks (spread
//! over the lower two thirds of the box) over a held 64^3 rising flame, 30 steps old.
//!
//! The sparks start sorted by cell, as a running simulation keeps them; every eighth
//! iteration includes the periodic re-sort.
//!
//! Throughput is reported in spark-steps per second (criterion's elements/s). Each
//! method's flame and each spark set are built when their first benchmark runs, so a
//! filter (`cargo bench -p ff-sim -- paper/1000000`) skips the others' setup.

use criterion::{BatchSize, BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use ff_forces::SparkSet;
use ff_sim::{Dim, Method, Simulation};

#[path = "fixtures/sparks.rs"]
mod fixture;
use fixture::{held_flame, held_flame_3d, sparks, sparks_3d};

/// `set` sorted by cell once in `sim`, as a running simulation keeps its sparks (every 8
/// steps), and taken back out.
fn sorted<D: Dim>(sim: &mut Simulation<D>, set: SparkSet<D>) -> SparkSet<D> {
    sim.replace_sparks(set);
    sim.sort_sparks();
    sim.replace_sparks(SparkSet::new())
}

/// One iteration: `initial` put back into `sim` and advanced one spark step.
fn bench_update<D: Dim>(b: &mut criterion::Bencher<'_>, sim: &mut Simulation<D>, initial: &SparkSet<D>) {
    b.iter_batched(
        || initial.clone(),
        |set| {
            sim.replace_sparks(set);
            sim.advance_sparks()
        },
        BatchSize::LargeInput,
    );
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
                let initial = initial.get_or_insert_with(|| sorted(sim, sparks(n)));
                bench_update(b, sim, initial);
            });
        }
    }
    g.finish();
}

fn bench_3d(c: &mut Criterion) {
    let mut g = c.benchmark_group("spark_update_3d");
    g.sample_size(10);
    let n = 1_000_000usize;
    g.throughput(Throughput::Elements(n as u64));
    let mut state = None;
    g.bench_function(BenchmarkId::new(Method::Paper.as_str(), n), |b| {
        let (sim, initial) = state.get_or_insert_with(|| {
            let mut sim = held_flame_3d(Method::Paper);
            let initial = sorted(&mut sim, sparks_3d(n));
            (sim, initial)
        });
        bench_update(b, sim, initial);
    });
    g.finish();
}

criterion_group!(benches, bench, bench_3d);
criterion_main!(benches);
