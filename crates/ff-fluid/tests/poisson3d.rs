//! Laws of the 3D pressure Poisson solve: the padded layout, second-order accuracy,
//! MGPCG's flat iteration counts, `A x = b` on random grids, solids and faces, agreement of
//! the two solvers, and the same bits at any thread count.

use ff_fluid::{
    Boundary, CellKind, Face, FluidConfig, Jacobi, MIN_TOLERANCE, Mgpcg, PoissonProblem, PressureSolver,
};
use proptest::prelude::*;

/// A tiny deterministic generator for test inputs (independent of the crates under test).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f64 / (1u64 << 24) as f64) * 2.0 - 1.0
    }
}

fn cells(p: &PoissonProblem) -> impl Iterator<Item = (usize, usize, usize)> + use<> {
    let (nx, ny, nz) = (p.nx(), p.ny(), p.nz());
    (0..nz).flat_map(move |k| (0..ny).flat_map(move |j| (0..nx).map(move |i| (i, j, k))))
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// A right-hand side at the unknowns: a smooth field plus `noise` of rough content.
fn rhs(p: &PoissonProblem, seed: u64, noise: f64) -> Vec<f64> {
    let mut rng = Lcg(seed);
    let h = 1.0 / p.nx() as f64;
    let mut b = vec![0.0; p.len()];
    for (i, j, k) in cells(p) {
        let c = p.index3(i, j, k);
        let (x, y, z) = ((i as f64 + 0.5) * h, (j as f64 + 0.5) * h, (k as f64 + 0.5) * h);
        let v = (6.0 * x).sin() * (4.0 * y).cos() * (5.0 * z).cos() + noise * rng.next();
        if p.is_unknown(c) {
            b[c] = v;
        }
    }
    b
}

fn boundary(faces: [bool; 6]) -> Boundary {
    let f = |open: bool| if open { Face::Open } else { Face::Wall };
    Boundary {
        left: f(faces[0]),
        right: f(faces[1]),
        bottom: f(faces[2]),
        top: f(faces[3]),
        front: f(faces[4]),
        back: f(faces[5]),
    }
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| ff_grid::par::in_pool(f))
}

/// The padded layout is the documented one: ghost layers on all six faces, x fastest,
/// `index3(i, j, 0) == index(i, j)`, z neighbours `plane()` apart.
#[test]
fn padded_layout_is_the_documented_one() {
    let (nx, ny, nz) = (5, 4, 3);
    let p = PoissonProblem::new_3d(nx, ny, nz, &[], Boundary::default());
    assert!(p.is_3d());
    assert_eq!((p.nx(), p.ny(), p.nz()), (nx, ny, nz));
    assert_eq!(p.stride(), nx + 2);
    assert_eq!(p.plane(), (nx + 2) * (ny + 2));
    assert_eq!(p.len(), (nx + 2) * (ny + 2) * (nz + 2));
    for (i, j, k) in cells(&p) {
        let c = p.index3(i, j, k);
        assert_eq!(c, ((k + 1) * (ny + 2) + j + 1) * (nx + 2) + i + 1);
        assert!(p.is_unknown(c));
        assert_eq!(p.kind3(i, j, k), CellKind::Fluid);
    }
    assert_eq!(p.index3(2, 3, 0), p.index(2, 3));
    assert_eq!(p.index3(1, 1, 2) - p.index3(1, 1, 1), p.plane());
    // Every other entry is a ghost, and not an unknown.
    let unknowns = (0..p.len()).filter(|&c| p.is_unknown(c)).count();
    assert_eq!(unknowns, nx * ny * nz);
    // A 2D problem has the same accessors, one plane and no z ghosts.
    let q = PoissonProblem::new(nx, ny, &[], Boundary::default());
    assert!(!q.is_3d());
    assert_eq!((q.nz(), q.len()), (1, (nx + 2) * (ny + 2)));
    assert_eq!(q.index3(2, 3, 0), q.index(2, 3));
}

/// A cavity sealed by solids and walls is pinned at its first cell (in `(k, j, i)` order);
/// the open region around it is not, and `A x = b` holds everywhere.
#[test]
fn enclosed_regions_are_pinned_in_3d() {
    let (nx, ny, nz) = (8, 8, 8);
    // A hollow solid cube, cells 2..=5 on every axis, with its inside (3..=4) fluid.
    let inside = |v: usize| (3..=4).contains(&v);
    let shell = |v: usize| (2..=5).contains(&v);
    let solid: Vec<bool> = (0..nx * ny * nz)
        .map(|c| {
            let (i, j, k) = (c % nx, c / nx % ny, c / (nx * ny));
            shell(i) && shell(j) && shell(k) && !(inside(i) && inside(j) && inside(k))
        })
        .collect();
    let p = PoissonProblem::new_3d(nx, ny, nz, &solid, Boundary::default());
    assert_eq!(p.kind3(3, 3, 3), CellKind::Pinned);
    assert_eq!(p.kind3(4, 3, 3), CellKind::Fluid);
    assert_eq!(p.kind3(2, 2, 2), CellKind::Solid);
    assert_eq!(p.kind3(0, 0, 0), CellKind::Fluid);
    let pinned = cells(&p).filter(|&(i, j, k)| p.kind3(i, j, k) == CellKind::Pinned).count();
    assert_eq!(pinned, 1);
    // With every face a wall the outside is enclosed as well: its first cell is pinned.
    let closed = PoissonProblem::new_3d(nx, ny, nz, &solid, boundary([false; 6]));
    assert_eq!(closed.kind3(0, 0, 0), CellKind::Pinned);
    assert_eq!(closed.kind3(3, 3, 3), CellKind::Pinned);
    // An open front face alone reaches the outside.
    let front =
        PoissonProblem::new_3d(nx, ny, nz, &solid, boundary([false, false, false, false, true, false]));
    assert_eq!(front.kind3(0, 0, 0), CellKind::Fluid);
    for q in [&p, &closed, &front] {
        let b = rhs(q, 5, 0.5);
        let mut x = vec![0.0; q.len()];
        let stats = Mgpcg::iterative().solve(q, &b, &mut x, 1e-10, 200);
        assert!(stats.converged, "{stats:?}");
        let mut scratch = vec![0.0; q.len()];
        assert!(q.residual_max(&b, &x, &mut scratch) <= 1e-10 * max_abs(&b));
    }
}

/// The discrete solution's max error against an exact one, on `nx x 3nx/2 x nx/2` cells.
fn manufactured_error(nx: usize, all_open: bool) -> f64 {
    let (ny, nz) = (nx / 2 * 3, nx / 2);
    let pb = if all_open { boundary([true; 6]) } else { Boundary::default() };
    let p = PoissonProblem::new_3d(nx, ny, nz, &[], pb);
    let h = 1.0 / nx as f64;
    let (ly, lz) = (ny as f64 * h, nz as f64 * h);
    let pi = std::f64::consts::PI;
    // Walls (Neumann) with an open top: cosines, zero at the top. All open: sines.
    let (kx, ky, kz) = if all_open { (pi, pi / ly, pi / lz) } else { (pi, pi / (2.0 * ly), pi / lz) };
    let exact = |i: usize, j: usize, k: usize| {
        let (x, y, z) = ((i as f64 + 0.5) * h, (j as f64 + 0.5) * h, (k as f64 + 0.5) * h);
        if all_open {
            (kx * x).sin() * (ky * y).sin() * (kz * z).sin()
        } else {
            (kx * x).cos() * (ky * y).cos() * (kz * z).cos()
        }
    };
    let mut b = vec![0.0; p.len()];
    for (i, j, k) in cells(&p) {
        b[p.index3(i, j, k)] = h * h * (kx * kx + ky * ky + kz * kz) * exact(i, j, k);
    }
    let mut x = vec![0.0; p.len()];
    let stats = Mgpcg::iterative().solve(&p, &b, &mut x, 1e-10, 200);
    assert!(stats.converged, "{nx}: {stats:?}");
    cells(&p).map(|(i, j, k)| (x[p.index3(i, j, k)] - exact(i, j, k)).abs()).fold(0.0, f64::max)
}

/// Manufactured solutions on `[0,1] x [0,3/2] x [0,1/2]`: a product of cosines with
/// Neumann walls and the open top at zero, and a product of sines with all six faces
/// open. The discrete solve converges at second order in `h` (error ratio ~4 per halving).
#[test]
fn manufactured_solutions_converge_at_second_order_in_3d() {
    for all_open in [false, true] {
        let errors: Vec<f64> = [16, 32, 64].iter().map(|&n| manufactured_error(n, all_open)).collect();
        let orders: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        eprintln!("all open {all_open}: max errors at 16, 32, 64: {errors:?}, orders {orders:?}");
        for &p in &orders {
            assert!(p >= 1.8, "all open {all_open}: observed order {p:.3} (errors {errors:?})");
        }
    }
}

/// MGPCG iterations to a relative residual of 1e-6 from zero on `n^3` grids (walls, open
/// top; a smooth right-hand side with rough content) stay at most 10 and grow by at most 2
/// from 32^3 to 128^3.
#[test]
fn mgpcg_iterations_are_flat_from_32_to_128_cubed() {
    let mut its = Vec::new();
    for n in [32usize, 64, 128] {
        let p = PoissonProblem::new_3d(n, n, n, &[], Boundary::default());
        let b = rhs(&p, n as u64, 0.3);
        let mut x = vec![0.0; p.len()];
        let stats = Mgpcg::iterative().solve(&p, &b, &mut x, 1e-6, 200);
        assert!(stats.converged, "{n}: {stats:?}");
        let mut scratch = vec![0.0; p.len()];
        assert!(p.residual_max(&b, &x, &mut scratch) <= 1e-6 * max_abs(&b), "{n}: {stats:?}");
        its.push(stats.iterations);
    }
    eprintln!("MGPCG iterations to 1e-6 at 32^3, 64^3, 128^3: {its:?}");
    assert!(its.iter().all(|&k| k <= 10), "MGPCG iterations {its:?} exceed 10");
    assert!(its[2] <= its[0] + 2, "MGPCG iterations {its:?} grow with the grid");
}

/// MGPCG reaches the smallest accepted tolerance in 3D on a rough right-hand side within
/// the default iteration limit.
#[test]
fn mgpcg_reaches_the_smallest_tolerance_in_3d() {
    let p = PoissonProblem::new_3d(40, 36, 28, &[], boundary([true, false, false, true, false, true]));
    let mut rng = Lcg(11);
    let b: Vec<f64> = (0..p.len()).map(|c| if p.is_unknown(c) { rng.next() } else { 0.0 }).collect();
    let mut x = vec![0.0; p.len()];
    let stats =
        Mgpcg::iterative().solve(&p, &b, &mut x, MIN_TOLERANCE, FluidConfig::default().max_iterations);
    eprintln!("{stats:?}");
    assert!(stats.converged && stats.relative_residual <= MIN_TOLERANCE, "{stats:?}");
    let mut scratch = vec![0.0; p.len()];
    let true_rel = p.residual_max(&b, &x, &mut scratch) / max_abs(&b);
    assert!(true_rel <= 2.0 * MIN_TOLERANCE, "true relative residual {true_rel:e}");
}

/// A random 3D problem: dimensions, solids, faces and right-hand side from `seed`.
fn random_problem(
    dims: (usize, usize, usize),
    solid_fraction: f64,
    faces: [bool; 6],
    seed: u64,
) -> (PoissonProblem, Vec<f64>) {
    let (nx, ny, nz) = dims;
    let mut rng = Lcg(seed);
    let solid: Vec<bool> = (0..nx * ny * nz).map(|_| rng.next() * 0.5 + 0.5 < solid_fraction).collect();
    let p = PoissonProblem::new_3d(nx, ny, nz, &solid, boundary(faces));
    let b: Vec<f64> = (0..p.len()).map(|c| if p.is_unknown(c) { rng.next() } else { 0.0 }).collect();
    (p, b)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    /// On random non-cubic grids, with and without random solids and with random open or
    /// wall faces, MGPCG solves `A x = b` to the tolerance (checked on the true residual),
    /// leaves every non-unknown entry of `x` at zero, and Jacobi, where it converges, finds
    /// the same solution.
    #[test]
    fn random_3d_problems_are_solved_and_the_solvers_agree(
        nx in 2usize..=12,
        ny in 2usize..=12,
        nz in 2usize..=12,
        solid_fraction in prop_oneof![Just(0.0f64), 0.0f64..0.4],
        faces in any::<[bool; 6]>(),
        seed in any::<u64>(),
    ) {
        let (p, b) = random_problem((nx, ny, nz), solid_fraction, faces, seed);
        let b_max = max_abs(&b);
        let tol = 1e-9;
        let mut x = vec![0.0; p.len()];
        let stats = Mgpcg::iterative().solve(&p, &b, &mut x, tol, 200);
        prop_assert!(stats.converged, "{stats:?}");
        let mut scratch = vec![0.0; p.len()];
        let res = p.residual_max(&b, &x, &mut scratch);
        prop_assert!(res <= tol * b_max, "max|b - A x| = {res:e}, max|b| = {b_max:e}");
        prop_assert!((0..p.len()).all(|c| p.is_unknown(c) || x[c] == 0.0));

        let mut xj = vec![0.0; p.len()];
        let js = Jacobi::new().solve(&p, &b, &mut xj, tol, 400_000);
        if js.converged {
            let scale = max_abs(&x).max(f64::MIN_POSITIVE);
            let diff = x.iter().zip(&xj).fold(0.0f64, |m, (a, c)| m.max((a - c).abs()));
            // Both residuals are below `tol max|b|`; the errors they allow differ by at most
            // `||A^-1|| tol max|b|`, a few hundred times that on these grids.
            prop_assert!(diff <= 1e-5 * scale, "solutions differ by {diff:e} (scale {scale:e})");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 8, ..ProptestConfig::default() })]

    /// On random grids large enough that the finest level's kernels take their parallel
    /// path (at least `34^3` cells), with random solids and faces, MGPCG gives the same bits
    /// at 1 and 2 threads.
    #[test]
    fn random_3d_solves_are_bit_identical_at_one_and_two_threads(
        nx in 34usize..=48,
        ny in 34usize..=48,
        nz in 34usize..=48,
        solid_fraction in prop_oneof![Just(0.0f64), 0.0f64..0.25],
        faces in any::<[bool; 6]>(),
        seed in any::<u64>(),
    ) {
        let run = || {
            let (p, b) = random_problem((nx, ny, nz), solid_fraction, faces, seed);
            let mut x = vec![0.0; p.len()];
            let stats = Mgpcg::iterative().solve(&p, &b, &mut x, 1e-7, 200);
            (x.iter().map(|v| v.to_bits()).collect::<Vec<u64>>(), stats)
        };
        let (one, two) = (in_pool(1, run), in_pool(2, run));
        prop_assert!(one.1.converged, "{:?}", one.1);
        prop_assert_eq!(one.1, two.1);
        prop_assert!(one.0 == two.0, "solutions differ between 1 and 2 threads");
    }
}

/// The same problem gives the same bits at 1 and 2 threads, warm or cold, on grids large
/// enough that every kernel takes its parallel path, with solids and open faces.
#[test]
fn mgpcg_and_jacobi_are_bit_identical_at_one_and_two_threads_in_3d() {
    for (dims, fraction, faces, seed) in [
        ((48, 40, 36), 0.0, [false, false, false, true, false, false], 1),
        ((50, 33, 41), 0.2, [true, false, true, true, false, true], 2),
        ((64, 24, 30), 0.05, [false; 6], 3),
    ] {
        let run = || {
            let (p, b) = random_problem(dims, fraction, faces, seed);
            let mut solver = Mgpcg::iterative();
            let mut x = vec![0.0; p.len()];
            let cold = solver.solve(&p, &b, &mut x, 1e-8, 200);
            // A warm start from the first solution, for a changed right-hand side.
            let b2: Vec<f64> = b.iter().map(|v| 1.1 * v).collect();
            let warm = solver.solve(&p, &b2, &mut x, 1e-8, 200);
            let mut xj = vec![0.0; p.len()];
            let jacobi = Jacobi::new().solve(&p, &b, &mut xj, 1e-3, 300);
            (x, cold, warm, xj, jacobi)
        };
        let one = in_pool(1, run);
        let two = in_pool(2, run);
        assert!(one.1.converged && one.2.converged, "{dims:?}: {:?} {:?}", one.1, one.2);
        assert_eq!(one.1, two.1, "{dims:?}: cold stats differ");
        assert_eq!(one.2, two.2, "{dims:?}: warm stats differ");
        assert_eq!(one.4, two.4, "{dims:?}: Jacobi stats differ");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
        assert!(bits(&one.0) == bits(&two.0), "{dims:?}: MGPCG solutions differ between 1 and 2 threads");
        assert!(bits(&one.3) == bits(&two.3), "{dims:?}: Jacobi iterates differ between 1 and 2 threads");
    }
}

/// `from_shape` builds the 2D or the 3D problem of a grid.
#[test]
fn from_shape_picks_the_dimension() {
    let s3 = ff_grid::GridShape::new_3d(6, 5, 4).unwrap();
    let p3 = PoissonProblem::from_shape(&s3, &[], Boundary::default());
    assert!(p3.is_3d() && p3.nz() == 4 && p3.len() == 8 * 7 * 6);
    let s2 = ff_grid::GridShape::new(6, 5).unwrap();
    let p2 = PoissonProblem::from_shape(&s2, &[], Boundary::default());
    assert!(!p2.is_3d() && p2.len() == 8 * 7);
}

/// A 2D flame refuses an open front or back face, naming it; walls there are the default.
#[test]
fn open_depth_faces_are_refused_on_a_2d_grid() {
    let mut config = FluidConfig::default();
    assert!(config.validate().is_ok());
    assert_eq!((config.boundary.front, config.boundary.back), (Face::Wall, Face::Wall));
    config.boundary.front = Face::Open;
    config.boundary.back = Face::Open;
    let problems = config.validate().unwrap_err();
    let paths: Vec<&str> = problems.iter().map(|p| p.path.as_str()).collect();
    assert_eq!(paths, ["boundary.front", "boundary.back"]);
}

/// Scene files stay as they were: wall `front` and `back` faces are left out of a
/// serialized boundary, read back as walls, and an open one round-trips.
#[cfg(feature = "serde")]
#[test]
fn depth_faces_serialize_only_when_open() {
    let text = serde_json::to_string(&Boundary::default()).unwrap();
    assert_eq!(text, r#"{"left":"wall","right":"wall","bottom":"wall","top":"open"}"#);
    let back: Boundary = serde_json::from_str(&text).unwrap();
    assert_eq!(back, Boundary::default());
    let open = Boundary { front: Face::Open, ..Boundary::default() };
    let text = serde_json::to_string(&open).unwrap();
    assert!(text.contains(r#""front":"open""#) && !text.contains("back"), "{text}");
    assert_eq!(serde_json::from_str::<Boundary>(&text).unwrap(), open);
}

/// The 3D solver stays lean: at most 27 bytes a cell of its own (`f32` levels and search
/// direction, no `f64` work vectors; the ghost layers add a tenth at `64^3`) and 2.2 for
/// the problem.
#[test]
fn the_3d_solver_stores_about_25_bytes_a_cell() {
    let n = 64;
    let p = PoissonProblem::new_3d(n, n, n, &[], Boundary::default());
    let b = rhs(&p, 3, 0.3);
    let mut x = vec![0.0; p.len()];
    let mut solver = Mgpcg::iterative();
    assert!(solver.solve(&p, &b, &mut x, 1e-6, 200).converged);
    let cells = (n * n * n) as f64;
    let (solver_bytes, problem_bytes) =
        (solver.storage_bytes() as f64 / cells, p.storage_bytes() as f64 / cells);
    eprintln!("bytes per cell at {n}^3: solver {solver_bytes:.2}, problem {problem_bytes:.2}");
    assert!(solver_bytes <= 27.0, "the solver holds {solver_bytes:.2} bytes a cell");
    assert!(problem_bytes <= 2.2, "the problem holds {problem_bytes:.2} bytes a cell");
}
