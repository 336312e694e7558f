//! The pressure Poisson problem and the solvers behind [`PressureSolver`].
//!
//! Unknowns live in *padded* vectors of `(nx + 2) x (ny + 2)` values: the ring of ghost
//! cells around the grid is always zero, as is every value at a cell that is not an
//! unknown (solid, or pinned to zero). That makes the 5-point operator branch-free:
//!
//! `(A x)_c = m_c (d_c x_c - x_left - x_right - x_down - x_up)`
//!
//! with `m_c = 1` at unknowns and `d_c` the number of neighbours that are not walls or
//! solids. It is `h^2` times the negative Laplacian: Neumann at walls and solids
//! (the neighbour is left out of `d_c`), Dirichlet `x = 0` at pinned cells (counted in
//! `d_c`, their value is zero) and on every open *face* of the box (the ghost beyond an
//! open face mirrors `-x_c`, which adds 2 to `d_c`: second-order accurate; by default only
//! the top is open, [`Boundary`]). The matrix is symmetric positive definite because every
//! connected region of fluid reaches a Dirichlet cell: regions closed off from every open
//! face get one *pinned* cell (see [`PoissonProblem::new`]).

use crate::config::{Boundary, Face};
use crate::par::{blocks, blocks2, dot_row, for_rows, max_abs_row, max_rows};

/// What a cell is for the pressure solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellKind {
    /// An unknown.
    Fluid,
    /// Solid: Neumann boundary, no unknown.
    Solid,
    /// Held at zero: the one cell of an enclosed fluid region that fixes its free constant.
    Pinned,
}

/// The operator of one grid level, in padded layout.
#[derive(Debug, Clone)]
pub(crate) struct Operator {
    pub(crate) nx: usize,
    pub(crate) ny: usize,
    pub(crate) stride: usize,
    /// 1.0 at unknowns, 0.0 elsewhere (ghosts included).
    pub(crate) mask: Vec<f64>,
    /// `d_c` at unknowns, 0.0 elsewhere.
    pub(crate) diag: Vec<f64>,
    /// `1 / d_c` at unknowns, 0.0 elsewhere.
    pub(crate) inv_diag: Vec<f64>,
    pub(crate) kinds: Vec<CellKind>,
    /// Which faces of the box are open (Dirichlet `p = 0` on the face).
    pub(crate) boundary: Boundary,
}

impl Operator {
    fn new(nx: usize, ny: usize, kinds: Vec<CellKind>, boundary: Boundary) -> Self {
        // An open face is Dirichlet zero on the face itself: a ghost value of `-x_c`, which
        // puts the boundary exactly on the face (second order) and adds 2 to `d_c`.
        let face = |f: Face| if f == Face::Open { 2.0 } else { 0.0 };
        let (left, right, bottom, top) =
            (face(boundary.left), face(boundary.right), face(boundary.bottom), face(boundary.top));
        let stride = nx + 2;
        let len = stride * (ny + 2);
        let mut mask = vec![0.0; len];
        let mut diag = vec![0.0; len];
        let mut inv_diag = vec![0.0; len];
        let kind = |i: usize, j: usize| kinds[j * nx + i];
        for j in 0..ny {
            for i in 0..nx {
                if kind(i, j) != CellKind::Fluid {
                    continue;
                }
                let open = |k: CellKind| (k != CellKind::Solid) as u8 as f64;
                let mut d = 0.0;
                d += if i > 0 { open(kind(i - 1, j)) } else { left };
                d += if i + 1 < nx { open(kind(i + 1, j)) } else { right };
                d += if j > 0 { open(kind(i, j - 1)) } else { bottom };
                d += if j + 1 < ny { open(kind(i, j + 1)) } else { top };
                let c = (j + 1) * stride + i + 1;
                if d > 0.0 {
                    mask[c] = 1.0;
                    diag[c] = d;
                    inv_diag[c] = 1.0 / d;
                }
            }
        }
        Self { nx, ny, stride, mask, diag, inv_diag, kinds, boundary }
    }

    pub(crate) fn len(&self) -> usize {
        self.stride * (self.ny + 2)
    }

    /// `out = A x` (every non-unknown entry of `out` is left at zero).
    pub(crate) fn apply(&self, x: &[f64], out: &mut [f64]) {
        let s = self.stride;
        for_rows(out, s, self.ny, |j, row| {
            let (xm, x0, xp) = (&x[(j - 1) * s..j * s], &x[j * s..(j + 1) * s], &x[(j + 1) * s..(j + 2) * s]);
            let (m, d) = (&self.mask[j * s..(j + 1) * s], &self.diag[j * s..(j + 1) * s]);
            for i in 1..=self.nx {
                row[i] = m[i] * (d[i] * x0[i] - x0[i - 1] - x0[i + 1] - xm[i] - xp[i]);
            }
        });
    }

    /// `out = b - A x`.
    pub(crate) fn residual(&self, b: &[f64], x: &[f64], out: &mut [f64]) {
        let s = self.stride;
        for_rows(out, s, self.ny, |j, row| {
            let (xm, x0, xp) = (&x[(j - 1) * s..j * s], &x[j * s..(j + 1) * s], &x[(j + 1) * s..(j + 2) * s]);
            let (m, d, bb) =
                (&self.mask[j * s..(j + 1) * s], &self.diag[j * s..(j + 1) * s], &b[j * s..(j + 1) * s]);
            for i in 1..=self.nx {
                row[i] = m[i] * (bb[i] - (d[i] * x0[i] - x0[i - 1] - x0[i + 1] - xm[i] - xp[i]));
            }
        });
    }

    /// One damped-Jacobi sweep `out = x + w D^-1 (b - A x)`.
    pub(crate) fn jacobi(&self, b: &[f64], x: &[f64], out: &mut [f64], w: f64) {
        let s = self.stride;
        for_rows(out, s, self.ny, |j, row| {
            let (xm, x0, xp) = (&x[(j - 1) * s..j * s], &x[j * s..(j + 1) * s], &x[(j + 1) * s..(j + 2) * s]);
            let (inv, bb) = (&self.inv_diag[j * s..(j + 1) * s], &b[j * s..(j + 1) * s]);
            for i in 1..=self.nx {
                let sum = bb[i] + x0[i - 1] + x0[i + 1] + xm[i] + xp[i];
                row[i] = (1.0 - w) * x0[i] + w * inv[i] * sum;
            }
        });
    }
}

/// The Poisson problem of one grid and solid mask: what a [`PressureSolver`] solves.
#[derive(Debug, Clone)]
pub struct PoissonProblem {
    pub(crate) op: Operator,
    generation: u64,
}

impl PoissonProblem {
    /// The problem for an `nx x ny` grid whose cells are solid where `solid[j * nx + i]`
    /// (an empty slice: no solids), each face of the box open or a wall as `boundary` says
    /// (by default walls left, right and bottom, open top).
    ///
    /// Every connected region of fluid cells that does not reach an open face would make
    /// the system singular (its pressure is defined up to a constant); its first cell in
    /// row-major order is pinned to zero instead. Because no fluid can cross a wall, the
    /// divergence of such a region sums to zero, so the pinned cell's equation holds as
    /// soon as all the others do.
    #[must_use]
    pub fn new(nx: usize, ny: usize, solid: &[bool], boundary: Boundary) -> Self {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
        assert!(solid.is_empty() || solid.len() == nx * ny, "solid mask has the wrong length");
        let is_solid = |c: usize| !solid.is_empty() && solid[c];
        let mut kinds: Vec<CellKind> =
            (0..nx * ny).map(|c| if is_solid(c) { CellKind::Solid } else { CellKind::Fluid }).collect();
        // Flood-fill from the open faces; anything unreached belongs to an enclosed region.
        let mut reached = vec![false; nx * ny];
        let mut stack: Vec<usize> = Vec::new();
        let open = |f: Face| f == Face::Open;
        let mut seed = |c: usize, stack: &mut Vec<usize>| {
            if !is_solid(c) && !reached[c] {
                reached[c] = true;
                stack.push(c);
            }
        };
        if open(boundary.top) {
            (0..nx).for_each(|i| seed((ny - 1) * nx + i, &mut stack));
        }
        if open(boundary.bottom) {
            (0..nx).for_each(|i| seed(i, &mut stack));
        }
        if open(boundary.left) {
            (0..ny).for_each(|j| seed(j * nx, &mut stack));
        }
        if open(boundary.right) {
            (0..ny).for_each(|j| seed(j * nx + nx - 1, &mut stack));
        }
        let flood = |stack: &mut Vec<usize>, reached: &mut Vec<bool>| {
            while let Some(c) = stack.pop() {
                let (i, j) = (c % nx, c / nx);
                let mut visit = |n: usize| {
                    if !is_solid(n) && !reached[n] {
                        reached[n] = true;
                        stack.push(n);
                    }
                };
                if i > 0 {
                    visit(c - 1);
                }
                if i + 1 < nx {
                    visit(c + 1);
                }
                if j > 0 {
                    visit(c - nx);
                }
                if j + 1 < ny {
                    visit(c + nx);
                }
            }
        };
        flood(&mut stack, &mut reached);
        for c in 0..nx * ny {
            if !is_solid(c) && !reached[c] {
                kinds[c] = CellKind::Pinned;
                reached[c] = true;
                stack.push(c);
                flood(&mut stack, &mut reached);
            }
        }
        Self {
            op: Operator::new(nx, ny, kinds, boundary),
            generation: NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        }
    }

    /// Cells along x.
    #[must_use]
    pub fn nx(&self) -> usize {
        self.op.nx
    }

    /// Which faces of the box are open.
    #[must_use]
    pub fn boundary(&self) -> Boundary {
        self.op.boundary
    }

    /// Cells along y.
    #[must_use]
    pub fn ny(&self) -> usize {
        self.op.ny
    }

    /// Row length of the padded vectors, `nx + 2`.
    #[must_use]
    pub fn stride(&self) -> usize {
        self.op.stride
    }

    /// Length of a padded vector, `(nx + 2) (ny + 2)`.
    #[must_use]
    pub fn len(&self) -> usize {
        self.op.len()
    }

    /// Always false: a grid has at least 2 x 2 cells.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Padded index of cell `(i, j)`.
    #[inline]
    #[must_use]
    pub fn index(&self, i: usize, j: usize) -> usize {
        (j + 1) * self.op.stride + i + 1
    }

    /// The kind of cell `(i, j)`.
    #[must_use]
    pub fn kind(&self, i: usize, j: usize) -> CellKind {
        self.op.kinds[j * self.op.nx + i]
    }

    /// Whether the padded entry `c` is an unknown.
    #[inline]
    #[must_use]
    pub fn is_unknown(&self, c: usize) -> bool {
        self.op.mask[c] != 0.0
    }

    /// A number unique to this problem's structure; solvers cache work keyed on it.
    #[must_use]
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// `out = A x`.
    pub fn apply(&self, x: &[f64], out: &mut [f64]) {
        self.op.apply(x, out);
    }

    /// Largest `|b - A x|` over the unknowns.
    #[must_use]
    pub fn residual_max(&self, b: &[f64], x: &[f64], scratch: &mut [f64]) -> f64 {
        self.op.residual(b, x, scratch);
        max_abs(scratch, self.op.stride, self.op.ny)
    }
}

/// Largest absolute interior value of a padded vector.
pub(crate) fn max_abs(v: &[f64], stride: usize, ny: usize) -> f64 {
    max_rows(ny, stride, |j| max_abs_row(&v[j * stride..(j + 1) * stride]))
}

/// What one solve did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SolveStats {
    /// Iterations taken.
    pub iterations: usize,
    /// Final relative residual `max|b - A x| / max|b|` (0 when `b = 0`).
    pub relative_residual: f64,
    /// Whether the tolerance was reached within the iteration limit.
    pub converged: bool,
}

/// Solves the pressure Poisson problem `A x = b` (see [`PoissonProblem`]).
///
/// Implementations must be deterministic: the same problem, `b` and starting `x` give the
/// same bits at any thread count.
pub trait PressureSolver: Send + Sync {
    /// A short name for logs and benchmarks.
    fn name(&self) -> &str;

    /// Solves `A x = b` until `max|b - A x| <= tol * max|b|`, or `max_iters` iterations.
    /// `x` holds the starting guess (the previous step's pressure, usually) and receives the
    /// solution; its ghost and non-unknown entries must be zero and stay zero.
    fn solve(
        &mut self,
        problem: &PoissonProblem,
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iters: usize,
    ) -> SolveStats;
}

/// One level of the multigrid hierarchy: its operator and work vectors, in `f32`.
///
/// The V-cycle only has to approximate `A^-1` (CG in `f64` corrects whatever it leaves), so
/// it runs in single precision: half the memory traffic and twice the SIMD width.
#[derive(Debug, Clone)]
struct Level {
    nx: usize,
    ny: usize,
    stride: usize,
    kinds: Vec<CellKind>,
    boundary: Boundary,
    /// 1 at unknowns, 0 elsewhere.
    mask: Vec<f32>,
    /// `d_c` at unknowns, 0 elsewhere.
    diag: Vec<f32>,
    /// `1 / d_c` at unknowns, 0 elsewhere.
    inv_diag: Vec<f32>,
    x: Vec<f32>,
    b: Vec<f32>,
    t: Vec<f32>,
}

impl Level {
    fn new(op: &Operator) -> Self {
        let len = op.len();
        let narrow = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        Self {
            nx: op.nx,
            ny: op.ny,
            stride: op.stride,
            kinds: op.kinds.clone(),
            boundary: op.boundary,
            mask: narrow(&op.mask),
            diag: narrow(&op.diag),
            inv_diag: narrow(&op.inv_diag),
            x: vec![0.0; len],
            b: vec![0.0; len],
            t: vec![0.0; len],
        }
    }

    fn cells(&self) -> usize {
        self.nx * self.ny
    }

    /// The operator of the next coarser level: `ceil(n / 2)` cells per axis; a coarse cell
    /// is fluid when any of its children is, else pinned when any child is, else solid.
    fn coarsen(&self) -> Operator {
        let (nx, ny) = (self.nx.div_ceil(2), self.ny.div_ceil(2));
        let mut kinds = vec![CellKind::Solid; nx * ny];
        for jc in 0..ny {
            for ic in 0..nx {
                let mut k = CellKind::Solid;
                for (di, dj) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let (i, j) = (2 * ic + di, 2 * jc + dj);
                    if i < self.nx && j < self.ny {
                        match self.kinds[j * self.nx + i] {
                            CellKind::Fluid => k = CellKind::Fluid,
                            CellKind::Pinned if k == CellKind::Solid => k = CellKind::Pinned,
                            _ => {}
                        }
                    }
                }
                kinds[jc * nx + ic] = k;
            }
        }
        Operator::new(nx, ny, kinds, self.boundary)
    }

    /// The first two damped-Jacobi sweeps from a zero guess, in one pass: the first sweep
    /// gives `y = w D^-1 b` (zero at every non-unknown, where `D^-1` is 0), the second
    /// `x = (1 - w) y + w D^-1 (b + sum of the neighbours' y)`.
    fn smooth_twice_from_zero(&mut self, w: f32) {
        let s = self.stride;
        let (b, inv) = (&self.b, &self.inv_diag);
        let nx = self.nx;
        for_rows(&mut self.x, s, self.ny, |j, row| {
            let r = |k: usize| (&b[k * s..(k + 1) * s], &inv[k * s..(k + 1) * s]);
            let ((bm, im), (b0, i0), (bp, ip)) = (r(j - 1), r(j), r(j + 1));
            let row = &mut row[1..=nx];
            for (k, o) in row.iter_mut().enumerate() {
                let i = k + 1;
                let y = |bb: &[f32], ii: &[f32], c: usize| w * ii[c] * bb[c];
                let nb = y(b0, i0, i - 1) + y(b0, i0, i + 1) + y(bm, im, i) + y(bp, ip, i);
                *o = (1.0 - w) * y(b0, i0, i) + w * i0[i] * (b0[i] + nb);
            }
        });
    }

    /// One damped-Jacobi sweep `t = x + w D^-1 (b - A x)`, then `x <-> t`.
    fn sweep(&mut self, w: f32) {
        let s = self.stride;
        let (x, b, inv) = (&self.x, &self.b, &self.inv_diag);
        let nx = self.nx;
        for_rows(&mut self.t, s, self.ny, |j, row| {
            let (xm, x0, xp) = (&x[(j - 1) * s..j * s], &x[j * s..(j + 1) * s], &x[(j + 1) * s..(j + 2) * s]);
            let (ii, bb) = (&inv[j * s..(j + 1) * s], &b[j * s..(j + 1) * s]);
            let row = &mut row[1..=nx];
            for (k, o) in row.iter_mut().enumerate() {
                let i = k + 1;
                let sum = bb[i] + x0[i - 1] + x0[i + 1] + xm[i] + xp[i];
                *o = (1.0 - w) * x0[i] + w * ii[i] * sum;
            }
        });
        std::mem::swap(&mut self.x, &mut self.t);
    }

    /// [`Level::sweep`] that also returns `r . x` of the new `x` (`r` in padded layout),
    /// reduced in fixed blocks of rows.
    fn sweep_dot(&mut self, w: f32, r: &[f64], partials: &mut Vec<f64>) -> f64 {
        let s = self.stride;
        let (x, b, inv) = (&self.x, &self.b, &self.inv_diag);
        let nx = self.nx;
        let dot = blocks(
            &mut self.t,
            s,
            self.ny,
            partials,
            |a, b| a + b,
            |j, row| {
                let (xm, x0, xp) =
                    (&x[(j - 1) * s..j * s], &x[j * s..(j + 1) * s], &x[(j + 1) * s..(j + 2) * s]);
                let (ii, bb) = (&inv[j * s..(j + 1) * s], &b[j * s..(j + 1) * s]);
                let out = &mut row[1..=nx];
                for (k, o) in out.iter_mut().enumerate() {
                    let i = k + 1;
                    let sum = bb[i] + x0[i - 1] + x0[i + 1] + xm[i] + xp[i];
                    *o = (1.0 - w) * x0[i] + w * ii[i] * sum;
                }
                dot_row(&row[1..=nx], &r[j * s + 1..j * s + 1 + nx])
            },
        );
        std::mem::swap(&mut self.x, &mut self.t);
        dot
    }

    /// `t = b - A x`.
    fn residual(&mut self) {
        let s = self.stride;
        let (x, b, m, d) = (&self.x, &self.b, &self.mask, &self.diag);
        let nx = self.nx;
        for_rows(&mut self.t, s, self.ny, |j, row| {
            let (xm, x0, xp) = (&x[(j - 1) * s..j * s], &x[j * s..(j + 1) * s], &x[(j + 1) * s..(j + 2) * s]);
            let r = j * s..(j + 1) * s;
            let (mm, dd, bb) = (&m[r.clone()], &d[r.clone()], &b[r]);
            let row = &mut row[1..=nx];
            for (k, o) in row.iter_mut().enumerate() {
                let i = k + 1;
                *o = mm[i] * (bb[i] - (dd[i] * x0[i] - x0[i - 1] - x0[i + 1] - xm[i] - xp[i]));
            }
        });
    }
}

/// Conjugate gradient preconditioned with one multigrid V-cycle: the default solver.
///
/// The V-cycle coarsens by two per axis down to at most 64 cells, restricts by summing the
/// four children (the transpose of piecewise-constant prolongation), re-discretises the
/// operator on every level and smooths with `pre_smooth` damped-Jacobi sweeps before and as
/// many after the coarse correction, so the preconditioner is symmetric and CG applies.
/// The V-cycle runs in `f32`: it only approximates the inverse, and CG, in `f64`, reaches
/// the tolerance whatever it leaves (the preconditioner's rounding, about `1e-7` relative,
/// is far below what it approximates). The iteration count to a
/// relative residual stays nearly flat as the grid grows (measured in the crate's tests),
/// which plain Jacobi or unpreconditioned CG cannot offer.
#[derive(Debug, Clone)]
pub struct Mgpcg {
    /// Damped-Jacobi sweeps before (and after) each coarse correction.
    pub pre_smooth: usize,
    /// Jacobi damping factor (4/5 smooths the 5-point Laplacian best).
    pub omega: f64,
    /// Jacobi sweeps on the coarsest level.
    pub coarse_sweeps: usize,
    levels: Vec<Level>,
    generation: u64,
    r: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
    partials: Vec<f64>,
}

impl Default for Mgpcg {
    fn default() -> Self {
        Self {
            pre_smooth: 2,
            omega: 0.8,
            coarse_sweeps: 48,
            levels: Vec::new(),
            generation: 0,
            r: Vec::new(),
            p: Vec::new(),
            q: Vec::new(),
            partials: Vec::new(),
        }
    }
}

impl Mgpcg {
    /// The default configuration.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    fn prepare(&mut self, problem: &PoissonProblem) {
        if self.generation == problem.generation() && !self.levels.is_empty() {
            return;
        }
        self.levels.clear();
        let mut level = Level::new(&problem.op);
        loop {
            let coarse = (level.cells() > 64).then(|| Level::new(&level.coarsen()));
            self.levels.push(level);
            match coarse {
                Some(c) => level = c,
                None => break,
            }
        }
        let len = problem.len();
        for v in [&mut self.r, &mut self.p, &mut self.q] {
            v.clear();
            v.resize(len, 0.0);
        }
        self.generation = problem.generation();
    }

    /// [`Mgpcg::precondition`] of `self.r` (moved out and back: no allocation).
    fn precondition_r(&mut self) -> f64 {
        let r = std::mem::take(&mut self.r);
        let rz = self.precondition(&r);
        self.r = r;
        rz
    }

    /// `z = M r` by one V-cycle from a zero guess, with `levels[0].b` already holding `r`
    /// in `f32`. `z` is left in `levels[0].x`; returns `r . z`.
    fn precondition(&mut self, r: &[f64]) -> f64 {
        let n = self.levels.len();
        let (nu, w) = (self.pre_smooth, self.omega as f32);
        for k in 0..n {
            let lvl = &mut self.levels[k];
            let sweeps = if k + 1 == n { self.coarse_sweeps } else { nu };
            if sweeps >= 2 {
                lvl.smooth_twice_from_zero(w);
                for _ in 2..sweeps {
                    lvl.sweep(w);
                }
            } else {
                lvl.x.fill(0.0);
                for _ in 0..sweeps {
                    lvl.sweep(w);
                }
            }
            if k + 1 == n {
                break;
            }
            lvl.residual();
            let (fine, coarse) = self.levels.split_at_mut(k + 1);
            restrict(&fine[k], &mut coarse[0]);
        }
        for k in (0..n - 1).rev() {
            let (fine, coarse) = self.levels.split_at_mut(k + 1);
            prolong_add(&coarse[0], &mut fine[k]);
            let last = if k == 0 { nu.saturating_sub(1) } else { nu };
            for _ in 0..last {
                fine[k].sweep(w);
            }
            if k == 0 && nu > 0 {
                // The last sweep of the finest level computes `r . z` as it goes.
                return fine[0].sweep_dot(w, r, &mut self.partials);
            }
        }
        let lvl = &mut self.levels[0];
        let (s, ny, x) = (lvl.stride, lvl.ny, &lvl.x);
        blocks(
            &mut lvl.t,
            s,
            ny,
            &mut self.partials,
            |a, b| a + b,
            |j, _| dot_row(&x[j * s + 1..(j + 1) * s - 1], &r[j * s + 1..(j + 1) * s - 1]),
        )
    }
}

/// Coarse right-hand side = the sum of the four children's residuals (held in `fine.t`).
fn restrict(fine: &Level, coarse: &mut Level) {
    let (fs, cs) = (fine.stride, coarse.stride);
    let r = &fine.t;
    let mask = &coarse.mask;
    let nx = coarse.nx;
    for_rows(&mut coarse.b, cs, coarse.ny, |jc, row| {
        let (j0, j1) = (2 * jc - 1, 2 * jc);
        let (r0, r1) = (&r[j0 * fs..(j0 + 1) * fs], &r[j1 * fs..(j1 + 1) * fs]);
        let m = &mask[jc * cs..(jc + 1) * cs];
        for ic in 1..=nx {
            let (i0, i1) = (2 * ic - 1, 2 * ic);
            row[ic] = m[ic] * ((r0[i0] + r0[i1]) + (r1[i0] + r1[i1]));
        }
    });
}

/// `fine.x += P coarse.x` (piecewise constant), at the fine unknowns only.
fn prolong_add(coarse: &Level, fine: &mut Level) {
    let (fs, cs) = (fine.stride, coarse.stride);
    let xc = &coarse.x;
    let mask = &fine.mask;
    let nx = fine.nx;
    for_rows(&mut fine.x, fs, fine.ny, |j, row| {
        let jc = j.div_ceil(2);
        let (c, m) = (&xc[jc * cs..(jc + 1) * cs], &mask[j * fs..(j + 1) * fs]);
        for i in 1..=nx {
            row[i] += m[i] * c[i.div_ceil(2)];
        }
    });
}

impl PressureSolver for Mgpcg {
    fn name(&self) -> &str {
        "mgpcg"
    }

    fn solve(
        &mut self,
        problem: &PoissonProblem,
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iters: usize,
    ) -> SolveStats {
        self.prepare(problem);
        let (s, ny) = (problem.stride(), problem.ny());
        let (b_max, mut rel) = match start(problem, b, x, &mut self.r, tol) {
            Ok(started) => started,
            Err(done) => return done,
        };
        // levels[0].b = r, narrowed.
        for (o, &r) in self.levels[0].b.iter_mut().zip(&self.r) {
            *o = r as f32;
        }
        let mut rz = self.precondition_r();
        for (p, &z) in self.p.iter_mut().zip(&self.levels[0].x) {
            *p = f64::from(z);
        }
        let add = |a: f64, b: f64| a + b;
        for it in 1..=max_iters {
            // q = A p and p . q in one pass.
            let p = &self.p;
            let (mask, diag) = (&self.levels[0].mask, &self.levels[0].diag);
            let pq = blocks(&mut self.q, s, ny, &mut self.partials, add, |j, row| {
                let (pm, p0, pp) =
                    (&p[(j - 1) * s..j * s], &p[j * s..(j + 1) * s], &p[(j + 1) * s..(j + 2) * s]);
                let (m, d) = (&mask[j * s..(j + 1) * s], &diag[j * s..(j + 1) * s]);
                for i in 1..s - 1 {
                    let lap = f64::from(d[i]) * p0[i] - p0[i - 1] - p0[i + 1] - pm[i] - pp[i];
                    row[i] = f64::from(m[i]) * lap;
                }
                dot_row(&p0[1..s - 1], &row[1..s - 1])
            });
            if !(pq > 0.0 && rz.is_finite()) {
                return SolveStats { iterations: it, relative_residual: rel, converged: false };
            }
            let alpha = rz / pq;
            // r -= alpha q, levels[0].b = r narrowed, and max |r|, in one pass.
            let q = &self.q;
            let r_max = blocks2(
                &mut self.r,
                &mut self.levels[0].b,
                s,
                ny,
                &mut self.partials,
                f64::max,
                |j, rr, br| {
                    let qr = &q[j * s..(j + 1) * s];
                    for i in 1..s - 1 {
                        rr[i] -= alpha * qr[i];
                        br[i] = rr[i] as f32;
                    }
                    max_abs_row(&rr[1..s - 1])
                },
            );
            rel = r_max / b_max;
            if rel <= tol {
                for_rows(x, s, ny, |j, row| {
                    let pr = &p[j * s..(j + 1) * s];
                    for i in 1..s - 1 {
                        row[i] += alpha * pr[i];
                    }
                });
                return SolveStats { iterations: it, relative_residual: rel, converged: true };
            }
            let rz_new = self.precondition_r();
            let beta = rz_new / rz;
            rz = rz_new;
            // x += alpha p, then p = z + beta p, in one pass.
            let z = &self.levels[0].x;
            blocks2(x, &mut self.p, s, ny, &mut self.partials, add, |j, xr, pr| {
                let zr = &z[j * s..(j + 1) * s];
                for i in 1..s - 1 {
                    xr[i] += alpha * pr[i];
                    pr[i] = f64::from(zr[i]) + beta * pr[i];
                }
                0.0
            });
        }
        SolveStats { iterations: max_iters, relative_residual: rel, converged: false }
    }
}

/// The start every solver shares: `r = b - A x` and `Ok((max|b|, relative residual))`, or
/// `Err(stats)` when there is nothing to iterate: `b = 0` (then `x` is set to 0) or the
/// starting `x` already meets `tol`.
fn start(
    problem: &PoissonProblem,
    b: &[f64],
    x: &mut [f64],
    r: &mut [f64],
    tol: f64,
) -> Result<(f64, f64), SolveStats> {
    let (s, ny) = (problem.stride(), problem.ny());
    let b_max = max_abs(b, s, ny);
    if b_max == 0.0 {
        x.fill(0.0);
        return Err(SolveStats { iterations: 0, relative_residual: 0.0, converged: true });
    }
    let rel = problem.residual_max(b, x, r) / b_max;
    if rel <= tol {
        return Err(SolveStats { iterations: 0, relative_residual: rel, converged: true });
    }
    Ok((b_max, rel))
}

/// Plain Jacobi iteration: the baseline of the classic Stable Fluids codes.
///
/// Checks the residual every `check_every` sweeps. It needs on the order of `n^2` sweeps on
/// an `n x n` grid to reach a small relative residual, which is why it is not the default.
#[derive(Debug, Clone)]
pub struct Jacobi {
    /// Damping factor (1.0 = plain Jacobi).
    pub omega: f64,
    /// Sweeps between residual checks.
    pub check_every: usize,
    t: Vec<f64>,
    r: Vec<f64>,
}

impl Default for Jacobi {
    fn default() -> Self {
        Self { omega: 1.0, check_every: 10, t: Vec::new(), r: Vec::new() }
    }
}

impl Jacobi {
    /// The default configuration.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }
}

impl PressureSolver for Jacobi {
    fn name(&self) -> &str {
        "jacobi"
    }

    fn solve(
        &mut self,
        problem: &PoissonProblem,
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iters: usize,
    ) -> SolveStats {
        self.t.resize(problem.len(), 0.0);
        self.r.resize(problem.len(), 0.0);
        self.t.fill(0.0);
        let (b_max, mut rel) = match start(problem, b, x, &mut self.r, tol) {
            Ok(started) => started,
            Err(done) => return done,
        };
        let mut it = 0;
        while rel > tol && it < max_iters {
            let n = self.check_every.max(1).min(max_iters - it);
            for _ in 0..n {
                problem.op.jacobi(b, x, &mut self.t, self.omega);
                x.copy_from_slice(&self.t);
            }
            it += n;
            rel = problem.residual_max(b, x, &mut self.r) / b_max;
        }
        SolveStats { iterations: it, relative_residual: rel, converged: rel <= tol }
    }
}
