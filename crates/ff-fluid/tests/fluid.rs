//! Laws of the flame solver: projection, Poisson accuracy, advection, solver scaling,
//! determinism.

use ff_fluid::{
    Advection, Boundary, FluidConfig, FluidSim, Jacobi, MAX_ITERATIONS, MIN_TOLERANCE, Mgpcg, PoissonProblem,
    PressureSolver, SolverKind, Substepping,
};
use ff_grid::{Field, Lattice, MacGrid, Vector};
use proptest::prelude::*;

/// A tiny deterministic generator for test inputs (independent of the crates under test).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

fn quiet(nx: usize, ny: usize) -> FluidConfig {
    FluidConfig {
        nx,
        ny,
        sources: vec![],
        buoyancy: 0.0,
        vorticity: 0.0,
        cooling: 0.0,
        ..FluidConfig::default()
    }
}

fn random_velocity(sim: &mut FluidSim, seed: u64) {
    let mut rng = Lcg(seed);
    let vel = sim.velocity_mut();
    for x in vel.u.as_mut_slice() {
        *x = rng.next();
    }
    for x in vel.v.as_mut_slice() {
        *x = rng.next();
    }
}

fn l2_diff(a: &MacGrid, b: &MacGrid) -> f64 {
    let d = |x: &Field, y: &Field| {
        x.as_slice().iter().zip(y.as_slice()).map(|(p, q)| f64::from(p - q).powi(2)).sum::<f64>()
    };
    (d(&a.u, &b.u) + d(&a.v, &b.v)).sqrt()
}

fn l2(a: &MacGrid) -> f64 {
    let s = |x: &Field| x.as_slice().iter().map(|&p| f64::from(p).powi(2)).sum::<f64>();
    (s(&a.u) + s(&a.v)).sqrt()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// After projection `max|div u| h / max|u| <= 1e-5` on random grids and solids, and a
    /// second projection changes the field by no more than the solver's tolerance allows.
    #[test]
    fn projection_is_divergence_free_and_idempotent(
        nx in 3usize..70,
        ny in 3usize..70,
        seed in any::<u64>(),
        solid_fraction in prop_oneof![Just(0.0f32), 0.0f32..0.35],
    ) {
        let mut sim = FluidSim::new(quiet(nx, ny), 1).unwrap();
        let mut rng = Lcg(seed ^ 0xABCD);
        let mask: Vec<bool> = (0..nx * ny).map(|_| rng.next() * 0.5 + 0.5 < solid_fraction).collect();
        sim.set_solid_mask(&mask).unwrap();
        random_velocity(&mut sim, seed);
        let input_max = sim.velocity().max_abs();
        let stats = sim.project();
        prop_assert!(stats.converged, "{stats:?}");
        let h = sim.shape().h();
        // Where the geometry admits no divergence-free flow the answer is zero, reached to
        // f32 working precision of the input: that is the floor of the relative measure.
        let umax = sim.velocity().max_abs().max(f32::EPSILON * input_max);
        let rel = sim.max_divergence() * h / umax;
        prop_assert!(rel <= 1e-5, "max|div| h / max|u| = {rel:e}");
        let once = sim.velocity().clone();
        sim.reset_pressure();
        sim.project();
        // The projection is orthogonal in the discrete L2 norm (the norm of kinetic
        // energy), so that is where the change is measured, against the same relative
        // tolerance as the divergence above (1e-5). A solve stopped at 1e-6 relative residual
        // leaves an error whose gradient the second projection removes; on thin channels of
        // random solids that reaches a few 1e-6.
        let change = l2_diff(&once, sim.velocity()) / l2(&once).max(f64::from(f32::EPSILON * input_max));
        prop_assert!(change <= 1e-5, "second projection changed the field by {change:e} (relative L2)");
    }
}

/// Manufactured solution `p = cos(pi x) cos(pi y / 2L)` on `[0,1] x [0,L]`: Neumann on the
/// walls, zero on the open top; the discrete solve converges at second order.
#[test]
fn poisson_manufactured_solution_converges_at_second_order() {
    let mut errors = Vec::new();
    for n in [16usize, 32, 64, 128] {
        let (nx, ny) = (n, n / 2 * 3);
        let problem = PoissonProblem::new(nx, ny, &[], Boundary::default());
        let h = 1.0 / nx as f64;
        let l = ny as f64 * h;
        let (kx, ky) = (std::f64::consts::PI, std::f64::consts::PI / (2.0 * l));
        let exact = |i: usize, j: usize| {
            let (x, y) = ((i as f64 + 0.5) * h, (j as f64 + 0.5) * h);
            (kx * x).cos() * (ky * y).cos()
        };
        let mut b = vec![0.0; problem.len()];
        for j in 0..ny {
            for i in 0..nx {
                b[problem.index(i, j)] = h * h * (kx * kx + ky * ky) * exact(i, j);
            }
        }
        let mut x = vec![0.0; problem.len()];
        let stats = Mgpcg::iterative().solve(&problem, &b, &mut x, 1e-10, 500);
        assert!(stats.converged, "{stats:?}");
        let mut err: f64 = 0.0;
        for j in 0..ny {
            for i in 0..nx {
                err = err.max((x[problem.index(i, j)] - exact(i, j)).abs());
            }
        }
        errors.push(err);
    }
    let orders: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    eprintln!("max errors at 16..128: {errors:?}, observed orders {orders:?}");
    for (k, &p) in orders.iter().enumerate() {
        assert!(p >= 1.8, "observed order {p:.3} between levels {k} and {} (errors {errors:?})", k + 1);
    }
}

/// The two solvers agree on the same problem.
#[test]
fn jacobi_and_mgpcg_reach_the_same_solution() {
    let problem = PoissonProblem::new(24, 20, &[], Boundary::default());
    let mut rng = Lcg(3);
    let mut b = vec![0.0; problem.len()];
    for j in 0..20 {
        for i in 0..24 {
            b[problem.index(i, j)] = f64::from(rng.next());
        }
    }
    let (mut x1, mut x2) = (vec![0.0; problem.len()], vec![0.0; problem.len()]);
    assert!(Mgpcg::iterative().solve(&problem, &b, &mut x1, 1e-9, 500).converged);
    assert!(Jacobi::new().solve(&problem, &b, &mut x2, 1e-9, 200_000).converged);
    let scale = x1.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = x1.iter().zip(&x2).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(diff <= 1e-6 * scale, "solutions differ by {diff:e} (scale {scale})");
}

/// MGPCG iterations to 1e-6 from a zero start stay within 16 from 32^2 to 512^2, and grow
/// by at most 8 across that range; Jacobi's grow with the grid.
#[test]
fn mgpcg_iterations_are_nearly_independent_of_grid_size() {
    let mut its = Vec::new();
    for n in [32usize, 64, 128, 256, 512] {
        let problem = PoissonProblem::new(n, n, &[], Boundary::default());
        let mut rng = Lcg(n as u64);
        let mut b = vec![0.0; problem.len()];
        for j in 0..n {
            for i in 0..n {
                // Smooth plus rough content, like a buoyancy impulse with noise.
                let (x, y) = ((i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64);
                b[problem.index(i, j)] = (6.0 * x).sin() * (4.0 * y).cos() + 0.3 * f64::from(rng.next());
            }
        }
        let mut x = vec![0.0; problem.len()];
        let stats = Mgpcg::iterative().solve(&problem, &b, &mut x, 1e-6, 200);
        assert!(stats.converged, "{n}: {stats:?}");
        its.push(stats.iterations);
    }
    eprintln!("MGPCG iterations to 1e-6 at 32^2, 64^2, 128^2, 256^2, 512^2: {its:?}");
    let (lo, hi) = (*its.iter().min().unwrap(), *its.iter().max().unwrap());
    assert!(hi <= 16, "MGPCG iterations {its:?} (32^2 .. 512^2) exceed 16");
    assert!(hi - lo <= 8, "MGPCG iterations {its:?} grow with the grid");
}

/// Constant fields stay exactly constant under advection, for both schemes.
#[test]
fn advection_keeps_constant_fields_exact() {
    for advection in [Advection::SemiLagrangian, Advection::MacCormack] {
        let mut sim = FluidSim::new(FluidConfig { advection, ..quiet(40, 30) }, 1).unwrap();
        random_velocity(&mut sim, 9);
        sim.project();
        sim.temperature_mut().fill(2.5);
        for _ in 0..5 {
            sim.step();
        }
        assert!(
            sim.temperature().as_slice().iter().all(|&t| t == 2.5),
            "{advection:?} changed a constant temperature"
        );
    }
}

/// Bilinear (semi-Lagrangian) and clamped MacCormack advection create no new extrema.
#[test]
fn advection_creates_no_new_extrema() {
    for advection in [Advection::SemiLagrangian, Advection::MacCormack] {
        let mut sim = FluidSim::new(FluidConfig { advection, ..quiet(48, 40) }, 1).unwrap();
        random_velocity(&mut sim, 5);
        sim.project();
        let mut rng = Lcg(77);
        for t in sim.temperature_mut().as_mut_slice() {
            *t = 3.0 * rng.next();
        }
        let (lo, hi) = sim.temperature().min_max();
        for _ in 0..10 {
            sim.step();
            let (a, b) = sim.temperature().min_max();
            assert!(a >= lo && b <= hi, "{advection:?}: range [{a}, {b}] left [{lo}, {hi}]");
        }
    }
}

/// With no forcing and no sources, kinetic energy never increases.
#[test]
fn kinetic_energy_never_increases_without_forcing() {
    let mut sim = FluidSim::new(quiet(64, 48), 1).unwrap();
    random_velocity(&mut sim, 21);
    sim.project();
    let mut ke = sim.velocity().kinetic_energy();
    assert!(ke > 0.0);
    for step in 0..40 {
        sim.step();
        let next = sim.velocity().kinetic_energy();
        assert!(next <= ke, "step {step}: kinetic energy rose from {ke} to {next}");
        ke = next;
    }
}

/// Under `Substepping::Split`, a step that would move the flow more than `max_cfl` cells is
/// split into substeps.
#[test]
fn large_steps_are_split_by_the_cfl_limit() {
    let config = FluidConfig { max_cfl: 2.0, dt: 1.0, substepping: Substepping::Split, ..quiet(32, 32) };
    let mut sim = FluidSim::new(config, 1).unwrap();
    let vel = sim.velocity_mut();
    *vel = MacGrid::from_fn(*vel.shape(), |p| Vector::new(-(p.y - 0.5), p.x - 0.5) * 0.4);
    sim.project();
    let expected = (sim.cfl() / 2.0).ceil() as usize;
    let stats = sim.step();
    assert!(expected > 1);
    assert_eq!(stats.substeps, expected.min(sim.config().max_substeps));
    assert!(stats.max_divergence.is_finite());
}

/// Under `Substepping::Trace` (the default) the same step is one substep whose back-trace
/// is cut into pieces no longer than `trace_length`: `ceil(cfl h / trace_length)` of them.
/// The pieces follow the curve: a warm blob carried by a solid-body vortex through 0.4 rad
/// ends nearer where a trace of 1024 pieces puts it when traced in pieces than in one
/// straight RK2 line.
#[test]
fn large_steps_trace_in_pieces_of_the_trace_length() {
    let vortex = |trace_length: f32| {
        let config = FluidConfig { trace_length, dt: 1.0, max_substeps: 1024, ..quiet(64, 64) };
        let mut sim = FluidSim::new(config, 1).unwrap();
        let vel = sim.velocity_mut();
        *vel = MacGrid::from_fn(*vel.shape(), |p| Vector::new(-(p.y - 0.5), p.x - 0.5) * 0.4);
        sim.project();
        let shape = *sim.shape();
        *sim.temperature_mut() = Field::from_fn(shape, Lattice::Centre, |p| {
            (-(p - Vector::new(0.8, 0.5)).length_squared() / 0.004).exp()
        });
        let (cfl, h) = (sim.cfl(), shape.h());
        let stats = sim.step();
        assert_eq!(stats.substeps, 1);
        assert!(stats.max_divergence.is_finite());
        // The blob's centre of mass.
        let (mut m, mut c) = (0.0f64, (0.0f64, 0.0f64));
        for j in 0..shape.ny() {
            for i in 0..shape.nx() {
                let (t, p) = (f64::from(sim.temperature().get(i, j)), shape.cell_centre(i, j));
                m += t;
                c = (c.0 + t * f64::from(p.x), c.1 + t * f64::from(p.y));
            }
        }
        (stats.trace_pieces, (cfl * h / trace_length).ceil() as usize, (c.0 / m, c.1 / m))
    };
    let (_, _, reference) = vortex(1e-4);
    let off = |c: (f64, f64)| ((c.0 - reference.0).powi(2) + (c.1 - reference.1).powi(2)).sqrt();
    let (pieces, expected, c_pieces) = vortex(0.02);
    assert!(expected > 1);
    assert_eq!(pieces, expected);
    let (one, _, c_one) = vortex(10.0);
    assert_eq!(one, 1);
    let (e_pieces, e_one) = (off(c_pieces), off(c_one));
    assert!(e_pieces < 0.25 * e_one, "off by {e_pieces} in {pieces} pieces, {e_one} in one");
}

fn fnv1a(hash: &mut u64, data: &[f32]) {
    for x in data {
        for b in x.to_bits().to_le_bytes() {
            *hash ^= u64::from(b);
            *hash = hash.wrapping_mul(0x100_0000_01b3);
        }
    }
}

fn flame_hash(solver: SolverKind) -> u64 {
    // Large enough (192 x 192) that every kernel takes its parallel path.
    let config = FluidConfig { nx: 192, ny: 192, solver, max_iterations: 50_000, ..FluidConfig::default() };
    let mut sim = FluidSim::new(config, 1).unwrap();
    for _ in 0..12 {
        sim.step();
    }
    let mut h = 0xcbf2_9ce4_8422_2325;
    fnv1a(&mut h, sim.velocity().u.as_slice());
    fnv1a(&mut h, sim.velocity().v.as_slice());
    fnv1a(&mut h, sim.temperature().as_slice());
    h
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(f)
}

/// The committed hash of the rising flame after 12 steps at 192^2. Changes only when the
/// numerics change on purpose; regenerate with `FF_UPDATE_GOLDEN=1` and commit the new
/// value printed by the failure.
const GOLDEN_FLAME_HASH: u64 = 0x0d83_0745_dcd7_13cb;

#[test]
fn flame_is_bit_identical_at_one_and_two_threads_and_matches_golden() {
    let one = in_pool(1, || flame_hash(SolverKind::Mgpcg));
    let two = in_pool(2, || flame_hash(SolverKind::Mgpcg));
    assert_eq!(one, two, "1 and 2 threads differ");
    let ambient = flame_hash(SolverKind::Mgpcg);
    assert_eq!(one, ambient, "the ambient pool (RAYON_NUM_THREADS) differs");
    if std::env::var_os("FF_UPDATE_GOLDEN").is_none() {
        assert_eq!(one, GOLDEN_FLAME_HASH, "golden flame hash changed: new value {one:#018x}");
    }
}

/// Fields are stored in the documented shapes and survive a .npy round trip.
#[test]
fn fields_keep_their_shapes_through_npy() {
    let sim = FluidSim::new(FluidConfig { nx: 20, ny: 12, ..FluidConfig::default() }, 1).unwrap();
    let check = |f: &Field, lattice: Lattice, w: usize, h: usize| {
        let mut buf = Vec::new();
        ff_grid::npy::write_npy(&mut buf, f).unwrap();
        let a = ff_grid::npy::read_npy(&buf[..]).unwrap();
        assert_eq!((a.height, a.width), (h, w));
        assert_eq!(f.lattice(), lattice);
    };
    check(&sim.velocity().u, Lattice::FaceX, 21, 12);
    check(&sim.velocity().v, Lattice::FaceY, 20, 13);
    check(sim.temperature(), Lattice::Centre, 20, 12);
}

/// Every invalid setting is reported with its field's name.
#[test]
fn invalid_configuration_names_every_problem() {
    let config = FluidConfig { nx: 0, dt: -1.0, cooling: f32::NAN, tolerance: 2.0, ..FluidConfig::default() };
    let err = FluidSim::new(config, 1).unwrap_err().to_string();
    for field in ["nx", "dt", "cooling", "tolerance"] {
        assert!(err.contains(field), "`{field}` missing from: {err}");
    }
}

/// The solve's settings are bounded so that no configuration can stall a step: a
/// tolerance below the `f64` rounding floor, or an iteration limit beyond any use, is
/// refused naming the field; the smallest accepted tolerance is one MGPCG really meets.
#[test]
fn solver_settings_are_bounded_and_the_smallest_tolerance_is_reachable() {
    let refused = |config: FluidConfig, field: &str| {
        let err = FluidSim::new(config, 1).unwrap_err().to_string();
        assert!(err.contains(field), "`{field}` missing from: {err}");
    };
    refused(FluidConfig { tolerance: MIN_TOLERANCE / 10.0, ..FluidConfig::default() }, "tolerance");
    refused(FluidConfig { tolerance: 0.0, ..FluidConfig::default() }, "tolerance");
    refused(FluidConfig { max_iterations: 0, ..FluidConfig::default() }, "max_iterations");
    refused(FluidConfig { max_iterations: MAX_ITERATIONS + 1, ..FluidConfig::default() }, "max_iterations");
    let edge =
        FluidConfig { tolerance: MIN_TOLERANCE, max_iterations: MAX_ITERATIONS, ..FluidConfig::default() };
    assert!(FluidSim::new(edge, 1).is_ok());

    // MGPCG reaches MIN_TOLERANCE on a rough right-hand side well within the default
    // iteration limit, on a small grid and a large one.
    for n in [64usize, 256] {
        let problem = PoissonProblem::new(n, n, &[], Boundary::default());
        let mut rng = Lcg(7 + n as u64);
        let b: Vec<f64> = (0..problem.len()).map(|_| f64::from(rng.next())).collect();
        let mut x = vec![0.0; problem.len()];
        let stats = Mgpcg::iterative().solve(
            &problem,
            &b,
            &mut x,
            MIN_TOLERANCE,
            FluidConfig::default().max_iterations,
        );
        assert!(stats.converged, "{n}^2: {stats:?}");
        assert!(stats.relative_residual <= MIN_TOLERANCE, "{n}^2: {stats:?}");
    }
}
