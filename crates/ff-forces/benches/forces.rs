//! Each built-in force, the gather and the neighbour search at 100k sparks on the paper's
//! 256 x 256 scene, and the neighbour search at 1M sparks (global rayon pool).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use ff_forces::{
    Airflow, Buoyancy, Drag, FluidView, ForceContext, ForceSet, Lift, NeighbourGrid, NewSpark, SparkForce,
    SparkSet, SparkStateMut, SparkVorticity, StateColumns, VaryingBuoyancy, Vector,
};
use ff_grid::{Field, GridShape, Lattice, MacGrid, StepContext};

const N: usize = 100_000;

/// Test data: uniform on [0, 1) from the workspace's one SplitMix64.
struct Rng(ff_grid::seed::SplitMix64);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(ff_grid::seed::SplitMix64::new(seed))
    }

    fn next(&mut self) -> f32 {
        self.0.next_unit()
    }
}

struct Flame {
    shape: GridShape,
    velocity: MacGrid,
    temperature: Field,
}

impl Flame {
    /// The flame and `N` random sparks over it.
    fn new() -> (Self, SparkSet) {
        let shape = GridShape::new(256, 256).expect("valid grid");
        let velocity = MacGrid::from_fn(shape, |p| {
            let q = p - Vector::splat(0.5);
            Vector::new(-q.y, q.x) + Vector::new(0.0, 0.5) * (1.0 - 4.0 * q.x * q.x)
        });
        let temperature = Field::from_fn(shape, Lattice::Centre, |p| 5.0 * (1.0 - p.y));
        let mut rng = Rng::new(42);
        let mut sparks = SparkSet::with_capacity(N);
        for id in 0..N as u64 {
            sparks.push(NewSpark {
                id,
                position: Vector::new(rng.next(), rng.next()),
                velocity: Vector::new(rng.next() - 0.5, rng.next()),
                radius: 0.002 + 0.004 * rng.next(),
                eta: 2.0 * rng.next(),
            });
        }
        let flame = Self { shape, velocity, temperature };
        (flame, sparks)
    }

    fn fluid(&self) -> FluidView<'_> {
        FluidView { velocity: &self.velocity, temperature: &self.temperature, t_max: 5.0 }
    }
}

fn forces(c: &mut Criterion) {
    let (scene, mut sparks) = Flame::new();
    // Gathered inputs, as a ForceSet would hand them to each force.
    let _ = ForceSet::new().compute(
        &StepContext::new(*scene.fluid().shape(), 0.1, 0).at(0),
        scene.fluid(),
        &mut sparks,
    );
    let (air, curl): (Vec<Vector>, Vec<f32>) =
        sparks.positions().iter().map(|&p| scene.velocity.sample_with_curl(p)).unzip();
    let inv_mass = vec![1.0; N];
    let mut grid = NeighbourGrid::new();
    let mut nearest = Vec::new();
    let radius = 2.0 * scene.shape.h();
    grid.find_nearest(&scene.shape, sparks.positions(), radius, &mut nearest);

    let mut group = c.benchmark_group("forces");
    group.bench_function("neighbour_search_2h", |b| {
        b.iter(|| {
            grid.find_nearest(&scene.shape, black_box(sparks.positions()), radius, &mut nearest);
        });
    });
    group.bench_function("neighbour_build_2h", |b| {
        b.iter(|| grid.build(&scene.shape, black_box(sparks.positions()), radius));
    });
    group.bench_function("gather", |b| {
        let mut set = ForceSet::new();
        b.iter(|| {
            black_box(set.compute(
                &StepContext::new(*scene.fluid().shape(), 0.1, 0).at(0),
                scene.fluid(),
                &mut sparks,
            ));
        });
    });

    let ctx = ForceContext {
        fluid: scene.fluid(),
        step: StepContext::new(*scene.fluid().shape(), 0.1, 0),
        sparks: &sparks,
        air_velocity: &air,
        curl: &curl,
        inv_mass: &inv_mass,
        nearest: &nearest,
    };
    let builtins: [(&str, Box<dyn SparkForce>); 6] = [
        ("airflow", Box::new(Airflow::default())),
        ("drag", Box::new(Drag::default())),
        ("lift", Box::new(Lift::default())),
        ("buoyancy", Box::new(Buoyancy::default())),
        ("varying_buoyancy", Box::new(VaryingBuoyancy::default())),
        ("spark_vorticity", Box::new(SparkVorticity::default())),
    ];
    let mut accel = vec![Vector::ZERO; N];
    let mut eta = sparks.etas().to_vec();
    for (name, force) in &builtins {
        group.bench_function(*name, |b| {
            b.iter(|| {
                force
                    .update_state(&ctx, &mut SparkStateMut { eta: &mut eta, columns: StateColumns::empty() });
                force.add_accelerations(&ctx, black_box(&mut accel));
            });
        });
    }

    group.bench_function("compute_paper", |b| {
        let mut set = ForceSet::new()
            .with(Airflow::default())
            .with(Drag::default())
            .with(Lift::default())
            .with(VaryingBuoyancy::default())
            .with(SparkVorticity::default());
        let mut sparks = sparks.clone();
        b.iter(|| {
            black_box(set.compute(
                &StepContext::new(*scene.fluid().shape(), 0.1, 0).at(0),
                scene.fluid(),
                &mut sparks,
            ));
        });
    });
    group.finish();
}

/// The neighbour search at 1M sparks over a 1.0 x 0.65 part of the domain, in random
/// order (the worst case for the sort: positions arrive unsorted).
fn neighbours_1m(c: &mut Criterion) {
    let shape = GridShape::new(256, 256).expect("valid grid");
    let mut rng = Rng::new(7);
    let positions: Vec<Vector> = (0..1_000_000).map(|_| Vector::new(rng.next(), 0.65 * rng.next())).collect();
    let radius = 2.0 * shape.h();
    let mut grid = NeighbourGrid::new();
    let mut nearest = Vec::new();
    grid.find_nearest(&shape, &positions, radius, &mut nearest);

    let mut group = c.benchmark_group("forces");
    group.sample_size(10);
    group.bench_function("neighbour_search_2h_1m", |b| {
        b.iter(|| grid.find_nearest(&shape, black_box(&positions), radius, &mut nearest));
    });
    group.finish();
}

criterion_group!(benches, forces, neighbours_1m);
criterion_main!(benches);
