//! Full fluid step and projection alone, for both pressure solvers, at several sizes.
//!
//! `fluid_step/<solver>/<n>`: one `FluidSim::step` of the rising flame at `n x n`, warm
//! (pressure warm-started from the previous step, as in a run).
//! `projection/<solver>/<n>`: one projection of the same divergent velocity from a zero
//! starting pressure, to the same relative residual (1e-6).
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

use std::sync::{Mutex, OnceLock};

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use ff_fluid::{FluidConfig, FluidSim, Jacobi, SolverKind};
use ff_grid::{Field, MacGrid};

/// Steps of flame before measuring.
const WARM_STEPS: usize = 40;
/// Largest grid simulated from rest; larger ones start from it resampled.
const BASE: usize = 256;
/// Steps at its own size after resampling.
const SETTLE_STEPS: usize = 5;

fn config(n: usize) -> FluidConfig {
    FluidConfig { nx: n, ny: n, max_iterations: 2_000_000, ..FluidConfig::default() }
}

fn simulate(n: usize) -> FluidSim {
    let mut sim = FluidSim::new(config(n)).expect("valid config");
    for _ in 0..WARM_STEPS {
        sim.step();
    }
    sim
}

/// The 256^2 flame's velocity and temperature, simulated once.
fn base() -> &'static (MacGrid, Field) {
    static BASE_FLAME: OnceLock<(MacGrid, Field)> = OnceLock::new();
    BASE_FLAME.get_or_init(|| {
        let sim = simulate(BASE);
        (sim.velocity().clone(), sim.temperature().clone())
    })
}

fn resample(from: &Field, to: &mut Field) {
    for j in 0..to.height() {
        for i in 0..to.width() {
            to.set(i, j, from.sample(to.position(i, j)));
        }
    }
}

/// A warm flame's state, to rebuild the same flame for every benchmark that needs it.
#[derive(Clone)]
struct Warm {
    velocity: MacGrid,
    temperature: Field,
    pressure: Vec<f64>,
    time: f64,
    steps: u64,
}

fn warm_state(n: usize) -> Warm {
    let sim = if n <= BASE {
        simulate(n)
    } else {
        let (vel, temp) = base();
        let mut sim = FluidSim::new(config(n)).expect("valid config");
        resample(&vel.u, &mut sim.velocity_mut().u);
        resample(&vel.v, &mut sim.velocity_mut().v);
        resample(temp, sim.temperature_mut());
        sim.project();
        for _ in 0..SETTLE_STEPS {
            sim.step();
        }
        sim
    };
    Warm {
        velocity: sim.velocity().clone(),
        temperature: sim.temperature().clone(),
        pressure: sim.pressure().to_vec(),
        time: sim.time(),
        steps: sim.steps(),
    }
}

/// The warm flame at `n x n` for `solver` (each size simulated once, then restored).
fn flame(n: usize, solver: SolverKind) -> FluidSim {
    static WARM: Mutex<Vec<(usize, Warm)>> = Mutex::new(Vec::new());
    let mut cache = WARM.lock().expect("no benchmark panicked");
    let warm = match cache.iter().find(|(k, _)| *k == n) {
        Some((_, w)) => w.clone(),
        None => {
            let w = warm_state(n);
            cache.push((n, w.clone()));
            w
        }
    };
    let mut sim = FluidSim::new(config(n)).expect("valid config");
    sim.restore(warm.velocity, warm.temperature, warm.pressure, warm.time, warm.steps).expect("same grid");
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

/// The flame and a divergent input: its velocity plus one step's buoyancy impulse.
fn projection_input(n: usize, solver: SolverKind) -> (FluidSim, MacGrid) {
    let sim = flame(n, solver);
    let dt = sim.config().dt * sim.config().buoyancy;
    let mut input = sim.velocity().clone();
    for j in 1..sim.shape().ny() {
        for i in 0..sim.shape().nx() {
            let t = 0.5 * (sim.temperature().get(i, j - 1) + sim.temperature().get(i, j));
            let v = input.v.get(i, j);
            input.v.set(i, j, v + dt * t);
        }
    }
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

criterion_group!(benches, bench_step, bench_projection);
criterion_main!(benches);
