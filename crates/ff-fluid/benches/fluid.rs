//! Full fluid step and projection alone, for both pressure solvers, at several sizes.
//!
//! `fluid_step/<solver>/<n>`: one `FluidSim::step` of the rising flame at `n x n`, warm
//! (pressure warm-started from the previous step, as in a run).
//! `projection/<solver>/<n>`: one projection of the same divergent velocity from a zero
//! starting pressure, to the same relative residual (1e-6).
//! `fluid_step_split/<n>` (n = 256, 1024), `fluid_step_3d_128_split`: the same steps from
//! the same warm states under the previous policy, `Substepping::Split` with every solve
//! by the multigrid-preconditioned CG (`Mgpcg::iterative`): the before of the policy and
//! solver change, measured in the same run.
//! `fluid_step_3d_128`: one `FluidSim::step` of the 3D rising flame at 128^3 (MGPCG, warm,
//! 40 steps old; `fixtures/flame3d.rs`). Its setup prints the flame's bytes per cell.
//! `poisson_3d_128/mgpcg_{cold,warm}`: one 3D pressure solve on `128^3` cells (walls, open
//! top) to a relative residual of 1e-6, from zero and from the previous step's solution:
//! a plume-like right-hand side (a rising column of divergence with seeded rough content)
//! one step on, as a flame's would be.
//!
//! MGPCG runs at 128, 256, 512 and 1024; Jacobi needs ~n^2 sweeps (several seconds per
//! solve at 128^2, minutes at 256^2), so it runs at 128 only. `cargo xtask bench`
//! measures Jacobi's iteration counts and estimates the larger sizes.
//!
//! The flame is 40 steps old. Up to 256^2 it is simulated at its own size; larger grids
//! start from the 256^2 flame resampled bilinearly, projected, and stepped 5 times at
//! their own size, so that the setup stays short. Jacobi starts from the same flame and
//! pressure as MGPCG. Each size is simulated once, when its first benchmark runs, and
//! restored for the others, so a filter (`cargo bench -p ff-fluid -- mgpcg/256`) skips
//! the others' setup.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use ff_fluid::{
    Boundary, FluidConfig, FluidSim, Jacobi, Mgpcg, PoissonProblem, PressureSolver, SolverKind, Substepping,
};
use ff_grid::MacGrid;

#[path = "fixtures/flame.rs"]
mod fixture;
use fixture::{BASE, Warm};

#[path = "fixtures/flame3d.rs"]
mod fixture3d;

/// Each size's warm flame, simulated once, and the 256^2 flame larger ones start from.
struct Flames {
    warm: Vec<(usize, Warm)>,
    base: Option<Warm>,
}

/// The warm state at `n x n` (each size simulated once, then restored).
fn warm(n: usize) -> Warm {
    static FLAMES: Mutex<Flames> = Mutex::new(Flames { warm: Vec::new(), base: None });
    let mut flames = FLAMES.lock().expect("no benchmark panicked");
    let Flames { warm, base } = &mut *flames;
    if !warm.iter().any(|(k, _)| *k == n) {
        let w = Warm::at(n, base);
        warm.push((n, w));
    }
    warm.iter().find(|(k, _)| *k == n).map(|(_, w)| w.clone()).expect("cached above")
}

/// The warm flame at `n x n` for `solver`.
fn flame(n: usize, solver: SolverKind) -> FluidSim {
    let mut sim = warm(n).build();
    if solver == SolverKind::Jacobi {
        sim.set_solver(Box::new(Jacobi::new()));
    }
    sim
}

/// Sizes each solver is benched at.
fn sizes(solver: SolverKind) -> &'static [usize] {
    match solver {
        SolverKind::Mgpcg => &[128, 256, 512, 1024],
        SolverKind::Jacobi => &[128],
    }
}

fn name(solver: SolverKind) -> String {
    format!("{solver:?}").to_lowercase()
}

fn bench_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("fluid_step");
    for solver in [SolverKind::Mgpcg, SolverKind::Jacobi] {
        for &n in sizes(solver) {
            // Twenty samples where a step is short, criterion's least (ten) where it is not.
            g.sample_size(if solver == SolverKind::Mgpcg && n <= BASE { 20 } else { 10 });
            let mut sim = None;
            g.bench_function(BenchmarkId::new(name(solver), n), |b| {
                let sim = sim.get_or_insert_with(|| flame(n, solver));
                b.iter(|| sim.step());
            });
        }
    }
    g.finish();
}

/// The previous policy: whole-step CFL substeps, every solve by the CG.
fn split(mut config: FluidConfig) -> FluidConfig {
    config.substepping = Substepping::Split;
    config
}

fn bench_step_split(c: &mut Criterion) {
    let mut g = c.benchmark_group("fluid_step_split");
    g.sample_size(10);
    for n in [256usize, 1024] {
        let mut sim = None;
        g.bench_function(BenchmarkId::from_parameter(n), |b| {
            let sim = sim.get_or_insert_with(|| {
                let warm = warm(n);
                let mut sim = warm.build_with(split(fixture::config(n)));
                sim.set_solver(Box::new(Mgpcg::iterative()));
                sim
            });
            b.iter(|| sim.step());
        });
    }
    g.finish();
}

/// The flame and a divergent input: its velocity plus one step's buoyancy impulse.
fn projection_input(n: usize, solver: SolverKind) -> (FluidSim, MacGrid) {
    let sim = flame(n, solver);
    let input = fixture::projection_input(&sim);
    (sim, input)
}

fn bench_projection(c: &mut Criterion) {
    let mut g = c.benchmark_group("projection");
    g.sample_size(10);
    for solver in [SolverKind::Mgpcg, SolverKind::Jacobi] {
        for &n in sizes(solver) {
            let mut state = None;
            g.bench_function(BenchmarkId::new(name(solver), n), |b| {
                let (sim, input) = state.get_or_insert_with(|| projection_input(n, solver));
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

fn bench_step_3d(c: &mut Criterion) {
    let mut sim = None;
    c.bench_function("fluid_step_3d_128", |b| {
        let sim = sim.get_or_insert_with(|| {
            let sim = fixture3d::warm_3d(128);
            eprintln!(
                "fluid_step_3d_128: {:.1} bytes per cell ({} bytes), max cfl {:.2}",
                sim.bytes_per_cell(),
                sim.bytes(),
                sim.cfl()
            );
            sim
        });
        b.iter(|| sim.step());
    });
    let mut sim = None;
    c.bench_function("fluid_step_3d_128_split", |b| {
        let sim = sim.get_or_insert_with(|| {
            let warm = fixture3d::warm_3d(128);
            let mut sim = FluidSim::new(split(warm.config().clone()), 1).expect("valid config");
            let (vel, temp, p) =
                (warm.velocity().clone(), warm.temperature().clone(), warm.pressure().to_vec());
            sim.restore(vel, temp, p, warm.time(), warm.steps()).expect("same grid");
            sim.set_solver(Box::new(Mgpcg::iterative()));
            sim
        });
        b.iter(|| sim.step());
    });
}

/// The right-hand side of step `step` of a plume on `p`'s grid: a rising column of
/// divergence around the vertical centre line, moving up by a cell a step, plus seeded
/// rough content of a fifth of its size that changes every step.
fn plume_rhs(p: &PoissonProblem, step: u64) -> Vec<f64> {
    let (nx, ny, nz) = (p.nx(), p.ny(), p.nz());
    let h = 1.0 / nx as f64;
    let mut rng = ff_grid::seed::SplitMix64::new(step);
    let mut b = vec![0.0; p.len()];
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let (x, y, z) = ((i as f64 + 0.5) * h, (j as f64 + 0.5) * h, (k as f64 + 0.5) * h);
                let r2 = (x - 0.5).powi(2) + (z - 0.5 * nz as f64 * h).powi(2);
                let rise = y - step as f64 * h;
                let column = (-r2 / 0.02).exp() * (6.0 * std::f64::consts::PI * rise).sin();
                let noise = f64::from(rng.next_unit()) * 2.0 - 1.0;
                let c = p.index3(i, j, k);
                if p.is_unknown(c) {
                    b[c] = h * h * (column + 0.2 * noise);
                }
            }
        }
    }
    b
}

fn bench_poisson_3d(c: &mut Criterion) {
    let mut g = c.benchmark_group("poisson_3d_128");
    g.sample_size(10);
    let n = 128;
    let problem = PoissonProblem::new_3d(n, n, n, &[], Boundary::default());
    let (b0, b1) = (plume_rhs(&problem, 0), plume_rhs(&problem, 1));
    let mut solver = Mgpcg::new();
    // The previous step's pressure, and a first solve that sizes the solver's storage.
    let mut previous = vec![0.0; problem.len()];
    let stats = solver.solve(&problem, &b0, &mut previous, 1e-6, 200);
    assert!(stats.converged, "{stats:?}");
    let mut probe = previous.clone();
    let warm = solver.solve(&problem, &b1, &mut probe, 1e-6, 200);
    let mut probe = vec![0.0; problem.len()];
    let cold = solver.solve(&problem, &b1, &mut probe, 1e-6, 200);
    eprintln!("poisson_3d_128: {} iterations cold, {} warm", cold.iterations, warm.iterations);
    // One pressure vector throughout, as a simulation keeps one: the start (zero, or the
    // previous step's pressure) is written outside the timed solve.
    let mut x = vec![0.0; problem.len()];
    let mut timed = |start: &[f64], iters: u64| {
        let mut total = Duration::ZERO;
        for _ in 0..iters {
            x.copy_from_slice(start);
            let t = Instant::now();
            // On a worker of the pool, as `FluidSim::step` runs (see `ff_grid::par::in_pool`).
            ff_grid::par::in_pool(|| solver.solve(&problem, &b1, &mut x, 1e-6, 200));
            total += t.elapsed();
        }
        total
    };
    let zero = vec![0.0; problem.len()];
    g.bench_function("mgpcg_cold", |bench| bench.iter_custom(|iters| timed(&zero, iters)));
    g.bench_function("mgpcg_warm", |bench| bench.iter_custom(|iters| timed(&previous, iters)));
    g.finish();
}

criterion_group!(benches, bench_step, bench_step_split, bench_projection, bench_poisson_3d);
criterion_group! {
    name = benches_3d;
    config = Criterion::default().sample_size(10);
    targets = bench_step_3d
}
criterion_main!(benches, benches_3d);
