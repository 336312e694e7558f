//! Full fluid step and projection alone, for both pressure solvers, at several sizes.
//!
//! `fluid_step/<solver>/<n>`: one `FluidSim::step` of the rising flame at `n x n`, warm
//! (pressure warm-started from the previous step, as in a run).
//! `projection/<solver>/<n>`: one projection of the same divergent velocity from a zero
//! starting pressure, to the same relative residual (1e-6).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use ff_fluid::{FluidConfig, FluidSim, SolverKind};

fn flame(n: usize, solver: SolverKind) -> FluidSim {
    let config = FluidConfig { nx: n, ny: n, solver, max_iterations: 2_000_000, ..FluidConfig::default() };
    let mut sim = FluidSim::new(config).expect("valid config");
    for _ in 0..40 {
        sim.step();
    }
    sim
}

/// Sizes each solver is benched at. Jacobi needs ~n^2 sweeps: at 512^2 one projection to
/// 1e-6 takes minutes, so it stops at 256^2.
fn sizes(solver: SolverKind) -> &'static [usize] {
    match solver {
        SolverKind::Mgpcg => &[128, 256, 512],
        SolverKind::Jacobi => &[128, 256],
    }
}

fn bench_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("fluid_step");
    g.sample_size(20);
    for solver in [SolverKind::Mgpcg, SolverKind::Jacobi] {
        for &n in sizes(solver) {
            if solver == SolverKind::Jacobi && n > 128 {
                continue;
            }
            let mut sim = flame(n, solver);
            g.bench_function(BenchmarkId::new(format!("{solver:?}").to_lowercase(), n), |b| {
                b.iter(|| sim.step());
            });
        }
    }
    g.finish();
}

fn bench_projection(c: &mut Criterion) {
    let mut g = c.benchmark_group("projection");
    g.sample_size(10);
    for solver in [SolverKind::Mgpcg, SolverKind::Jacobi] {
        for &n in sizes(solver) {
            let mut sim = flame(n, solver);
            // A divergent input: the flame's velocity plus one step's buoyancy impulse.
            let dt = sim.config().dt * sim.config().buoyancy;
            let mut input = sim.velocity().clone();
            for j in 1..sim.shape().ny() {
                for i in 0..sim.shape().nx() {
                    let t = 0.5 * (sim.temperature().get(i, j - 1) + sim.temperature().get(i, j));
                    let v = input.v.get(i, j);
                    input.v.set(i, j, v + dt * t);
                }
            }
            g.bench_function(BenchmarkId::new(format!("{solver:?}").to_lowercase(), n), |b| {
                b.iter(|| {
                    sim.velocity_mut().u.copy_from(&input.u);
                    sim.velocity_mut().v.copy_from(&input.v);
                    sim.reset_pressure();
                    sim.project()
                });
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench_step, bench_projection);
criterion_main!(benches);
