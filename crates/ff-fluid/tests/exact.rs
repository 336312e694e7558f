//! The exact pressure solve of a box without solids (fast cosine and sine transforms):
//! `A x = b` to rounding for every combination of open and wall faces in 2D and 3D, the
//! same solution as the multigrid-preconditioned CG, the CG where it does not apply, and
//! the same bits at any thread count.

use ff_fluid::{Boundary, Face, Mgpcg, PoissonProblem, PressureSolver};

/// A tiny deterministic generator for test inputs (independent of the crates under test).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f64 / (1u64 << 24) as f64) * 2.0 - 1.0
    }
}

fn rhs(p: &PoissonProblem, seed: u64) -> Vec<f64> {
    let mut rng = Lcg(seed);
    let mut b = vec![0.0; p.len()];
    for k in 0..p.nz() {
        for j in 0..p.ny() {
            for i in 0..p.nx() {
                b[p.index3(i, j, k)] = rng.next();
            }
        }
    }
    b
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

fn face(open: bool) -> Face {
    if open { Face::Open } else { Face::Wall }
}

/// Every boundary with at least one open face, over `faces` faces (4 in 2D, 6 in 3D).
fn boundaries(faces: u32) -> impl Iterator<Item = Boundary> {
    (1u32..1 << faces).map(move |m| {
        let o = |bit: u32| face(m & (1 << bit) != 0);
        Boundary {
            left: o(0),
            right: o(1),
            bottom: o(2),
            top: o(3),
            front: if faces > 4 { o(4) } else { Face::Wall },
            back: if faces > 4 { o(5) } else { Face::Wall },
        }
    })
}

/// Solves with the exact path and with the CG alone; checks the residual and agreement.
fn check(p: &PoissonProblem, seed: u64) {
    let b = rhs(p, seed);
    let (mut exact, mut cg) = (vec![0.0; p.len()], vec![0.0; p.len()]);
    let stats = Mgpcg::new().solve(p, &b, &mut exact, 1e-6, 200);
    assert!(stats.converged, "{:?}: {stats:?}", p.boundary());
    assert_eq!(stats.iterations, 1, "{:?}: a solid-free box is one exact solve", p.boundary());
    let mut r = vec![0.0; p.len()];
    let rel = p.residual_max(&b, &exact, &mut r) / max_abs(&b);
    assert!(rel <= 1e-11, "{:?}: relative residual {rel:e}", p.boundary());
    assert!(stats.relative_residual <= 1e-11, "{stats:?}");
    let reference = Mgpcg::iterative().solve(p, &b, &mut cg, 1e-12, 1000);
    assert!(reference.converged && reference.iterations > 1, "{reference:?}");
    let scale = max_abs(&cg);
    let diff = exact.iter().zip(&cg).fold(0.0f64, |m, (a, c)| m.max((a - c).abs()));
    assert!(diff <= 1e-8 * scale, "{:?}: solutions differ by {diff:e} (scale {scale:e})", p.boundary());
    // Ghost and non-unknown entries stay zero.
    for (c, v) in exact.iter().enumerate() {
        if !p.is_unknown(c) {
            assert_eq!(*v, 0.0, "entry {c} is not an unknown");
        }
    }
}

#[test]
fn every_face_combination_in_2d_is_solved_to_rounding() {
    for (n, boundary) in boundaries(4).enumerate() {
        // Odd and even sizes, not square.
        check(&PoissonProblem::new(23, 18, &[], boundary), n as u64);
        check(&PoissonProblem::new(16, 31, &[], boundary), 100 + n as u64);
    }
}

#[test]
fn every_face_combination_in_3d_is_solved_to_rounding() {
    for (n, boundary) in boundaries(6).enumerate() {
        check(&PoissonProblem::new_3d(9, 7, 6, &[], boundary), n as u64);
    }
}

#[test]
fn solids_and_closed_boxes_run_the_cg() {
    let mut solid = vec![false; 20 * 16];
    solid[8 * 20 + 10] = true;
    let with_solid = PoissonProblem::new(20, 16, &solid, Boundary::default());
    let closed = Boundary { top: Face::Wall, ..Boundary::default() };
    for p in
        [with_solid, PoissonProblem::new(20, 16, &[], closed), PoissonProblem::new_3d(8, 8, 8, &[], closed)]
    {
        let b = rhs(&p, 5);
        // A closed box's right-hand side must sum to zero over each region.
        let b = if p.boundary() == closed {
            let mean = b.iter().sum::<f64>() / (p.nx() * p.ny() * p.nz()) as f64;
            (0..p.len()).map(|c| if p.is_unknown(c) { b[c] - mean } else { 0.0 }).collect()
        } else {
            b
        };
        let mut x = vec![0.0; p.len()];
        let stats = Mgpcg::new().solve(&p, &b, &mut x, 1e-6, 200);
        assert!(stats.converged && stats.iterations > 1, "{stats:?}");
    }
}

#[test]
fn the_exact_solve_is_bit_identical_at_one_and_two_threads() {
    let solve = |p: &PoissonProblem, threads: usize| {
        let b = rhs(p, 9);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut x = vec![0.0; p.len()];
            Mgpcg::new().solve(p, &b, &mut x, 1e-6, 200);
            x.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        })
    };
    let open_sides = Boundary { left: Face::Open, right: Face::Open, ..Boundary::default() };
    for p in [
        PoissonProblem::new(256, 160, &[], Boundary::default()),
        PoissonProblem::new_3d(40, 48, 36, &[], open_sides),
    ] {
        assert_eq!(solve(&p, 1), solve(&p, 2), "{}x{}x{}", p.nx(), p.ny(), p.nz());
    }
}
