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
//!
//! # In three dimensions
//!
//! A 3D problem ([`PoissonProblem::new_3d`]) pads every axis the same way: a padded vector
//! holds `(nx + 2) x (ny + 2) x (nz + 2)` values, x fastest, then y, then z, and cell
//! `(i, j, k)` sits at
//!
//! `index3(i, j, k) = ((k + 1) (ny + 2) + j + 1) (nx + 2) + i + 1`
//!
//! so its x neighbours are `±1` away, its y neighbours `±(nx + 2)` ([`PoissonProblem::stride`])
//! and its z neighbours `±(nx + 2)(ny + 2)` ([`PoissonProblem::plane`]). The ghost layers on
//! all six faces are zero, as in 2D, and the operator is the 7-point
//!
//! `(A x)_c = m_c (d_c x_c - x_left - x_right - x_down - x_up - x_front - x_back)`
//!
//! with the same readings of walls, solids, open faces (now also `front` at `z = 0` and
//! `back` at `z = nz h`) and pinned cells. In 2D, `index3(i, j, 0) == index(i, j)`.

use crate::config::{Boundary, Face};
use crate::par::{blocks, blocks2, dot_row, for_rows, max_abs_row, max_rows};

mod seven;
mod spectral;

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

/// How the row helpers of [`crate::par`] walk a padded vector: rows `1..=count` of
/// `nx + 2` values. In 2D those are exactly the interior rows; in 3D they are every row but
/// the first and the last, and [`Rows::interior`] tells the ghost rows (the first and last
/// row of each plane, and the two ghost planes) apart, which the kernels leave alone.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Rows {
    /// Rows the helpers visit, `1..=count`.
    pub(crate) count: usize,
    /// Rows per plane, `ny + 2` (3D).
    per_plane: usize,
    ny: usize,
    nz: usize,
    three_d: bool,
}

impl Rows {
    fn new(ny: usize, nz: usize, three_d: bool) -> Self {
        let count = if three_d { (ny + 2) * (nz + 2) - 2 } else { ny };
        Self { count, per_plane: ny + 2, ny, nz, three_d }
    }

    /// Whether padded row `r` (as the helpers number it) holds cells.
    #[inline]
    pub(crate) fn interior(&self, r: usize) -> bool {
        if !self.three_d {
            return true;
        }
        let (k, j) = (r / self.per_plane, r % self.per_plane);
        (1..=self.nz).contains(&k) && (1..=self.ny).contains(&j)
    }
}

/// The operator of one grid level, in padded layout.
#[derive(Debug, Clone)]
pub(crate) struct Operator {
    pub(crate) nx: usize,
    pub(crate) ny: usize,
    /// Cells along z: 1 in 2D (and possibly on the coarsest levels of a 3D problem).
    pub(crate) nz: usize,
    pub(crate) stride: usize,
    pub(crate) rows: Rows,
    /// 2D: 1.0 at unknowns, 0.0 elsewhere (ghosts included). Empty in 3D (see `code`).
    pub(crate) mask: Vec<f64>,
    /// 2D: `d_c` at unknowns, 0.0 elsewhere. Empty in 3D.
    pub(crate) diag: Vec<f64>,
    /// 2D: `1 / d_c` at unknowns, 0.0 elsewhere. Empty in 3D.
    pub(crate) inv_diag: Vec<f64>,
    /// 3D: `d_c` at unknowns, 0 elsewhere (ghosts included), one byte a cell. Empty in 2D.
    pub(crate) code: Vec<u8>,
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
        let rows = Rows::new(ny, 1, false);
        Self { nx, ny, nz: 1, stride, rows, mask, diag, inv_diag, code: Vec::new(), kinds, boundary }
    }

    pub(crate) fn is_3d(&self) -> bool {
        self.rows.three_d
    }

    pub(crate) fn len(&self) -> usize {
        self.stride * (self.ny + 2) * if self.is_3d() { self.nz + 2 } else { 1 }
    }

    /// Whether the padded entry `c` is an unknown.
    #[inline]
    pub(crate) fn is_unknown(&self, c: usize) -> bool {
        if self.is_3d() { self.code[c] != 0 } else { self.mask[c] != 0.0 }
    }

    /// Largest absolute value of the rows that hold cells (ghost columns included).
    pub(crate) fn max_abs(&self, v: &[f64]) -> f64 {
        if !self.is_3d() {
            return max_abs(v, self.stride, self.ny);
        }
        let (rows, s) = (self.rows, self.stride);
        max_rows(rows.count, s, |r| if rows.interior(r) { max_abs_row(&v[r * s..(r + 1) * s]) } else { 0.0 })
    }

    /// `out = A x` (every non-unknown entry of `out` is left at zero).
    pub(crate) fn apply(&self, x: &[f64], out: &mut [f64]) {
        if self.is_3d() {
            return self.apply3(x, out);
        }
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
        if self.is_3d() {
            return self.residual3(b, x, out);
        }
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
        if self.is_3d() {
            return self.jacobi3(b, x, out, w);
        }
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

/// Whether [`Mgpcg`] solves `problem` exactly (no solid, an open face).
pub(crate) fn exact_applies(problem: &PoissonProblem) -> bool {
    spectral::applies(problem)
}

/// Bytes [`Mgpcg`] holds for the exact solve of a solid-free problem on `shape` (its
/// vectors and the residual check's; not the transforms' small plans).
pub(crate) fn exact_bytes(shape: &ff_grid::GridShape, boundary: Boundary) -> u64 {
    let nz = if shape.is_3d() { shape.nz() } else { 1 };
    spectral::bytes(shape.nx(), shape.ny(), nz, shape.is_3d(), boundary)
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
    /// (by default walls left, right and bottom, open top; `front` and `back` do not exist
    /// in 2D and are not read).
    ///
    /// Every connected region of fluid cells that does not reach an open face would make
    /// the system singular (its pressure is defined up to a constant); its first cell in
    /// row-major order is pinned to zero instead. Because no fluid can cross a wall, the
    /// divergence of such a region sums to zero, so the pinned cell's equation holds as
    /// soon as all the others do.
    ///
    /// # Panics
    ///
    /// When `solid` is neither empty nor `nx * ny` long.
    #[must_use]
    pub fn new(nx: usize, ny: usize, solid: &[bool], boundary: Boundary) -> Self {
        assert!(solid.is_empty() || solid.len() == nx * ny, "solid mask has the wrong length");
        let kinds = classify(nx, ny, 1, solid, boundary);
        Self::with_operator(Operator::new(nx, ny, kinds, boundary))
    }

    /// The problem for an `nx x ny x nz` grid (the 7-point operator), solid where
    /// `solid[(k * ny + j) * nx + i]` (an empty slice: no solids), each of the six faces of
    /// the box open or a wall as `boundary` says (`front` is `z = 0`, `back` is `z = nz h`).
    /// Enclosed regions are pinned as in [`PoissonProblem::new`] (their first cell in
    /// `(k, j, i)` order). Vectors are padded on all six faces; see [`PoissonProblem::index3`]
    /// and the module docs for the layout.
    ///
    /// ```
    /// use ff_fluid::{Boundary, Face, Mgpcg, PoissonProblem, PressureSolver};
    ///
    /// // 16 x 24 x 8 cells, walls everywhere but an open top, a solid block in the middle.
    /// let (nx, ny, nz) = (16, 24, 8);
    /// let solid: Vec<bool> = (0..nx * ny * nz)
    ///     .map(|c| {
    ///         let (i, j, k) = (c % nx, c / nx % ny, c / (nx * ny));
    ///         (6..10).contains(&i) && (8..12).contains(&j) && (2..6).contains(&k)
    ///     })
    ///     .collect();
    /// let problem = PoissonProblem::new_3d(nx, ny, nz, &solid, Boundary::default());
    /// assert_eq!(problem.len(), (nx + 2) * (ny + 2) * (nz + 2));
    ///
    /// // A right-hand side at the unknowns (zero at solids and ghosts), solved from zero.
    /// let mut b = vec![0.0; problem.len()];
    /// for k in 0..nz {
    ///     for j in 0..ny {
    ///         for i in 0..nx {
    ///             let c = problem.index3(i, j, k);
    ///             if problem.is_unknown(c) {
    ///                 b[c] = ((i + 2 * j + 3 * k) % 7) as f64 - 3.0;
    ///             }
    ///         }
    ///     }
    /// }
    /// let mut x = vec![0.0; problem.len()];
    /// let stats = Mgpcg::new().solve(&problem, &b, &mut x, 1e-8, 100);
    /// assert!(stats.converged && stats.relative_residual <= 1e-8);
    /// let mut scratch = vec![0.0; problem.len()];
    /// let b_max = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    /// assert!(problem.residual_max(&b, &x, &mut scratch) <= 1e-8 * b_max);
    /// // Walls and the solid are Neumann; only the open top holds the pressure down.
    /// assert_eq!(problem.boundary().top, Face::Open);
    /// ```
    ///
    /// # Panics
    ///
    /// When `nz < 2` (a 2D grid is [`PoissonProblem::new`]), or `solid` is neither empty
    /// nor `nx * ny * nz` long.
    #[must_use]
    pub fn new_3d(nx: usize, ny: usize, nz: usize, solid: &[bool], boundary: Boundary) -> Self {
        assert!(nz >= 2, "a 3D grid has at least 2 cells along z");
        assert!(solid.is_empty() || solid.len() == nx * ny * nz, "solid mask has the wrong length");
        let kinds = classify(nx, ny, nz, solid, boundary);
        Self::with_operator(Operator::new_3d(nx, ny, nz, kinds, boundary))
    }

    /// The problem of `shape`: [`PoissonProblem::new`] for a 2D grid,
    /// [`PoissonProblem::new_3d`] for a 3D one (`solid` indexed as that constructor says).
    ///
    /// # Panics
    ///
    /// When `solid` is neither empty nor `shape.n_cells()` long.
    #[must_use]
    pub fn from_shape(shape: &ff_grid::GridShape, solid: &[bool], boundary: Boundary) -> Self {
        if shape.is_3d() {
            Self::new_3d(shape.nx(), shape.ny(), shape.nz(), solid, boundary)
        } else {
            Self::new(shape.nx(), shape.ny(), solid, boundary)
        }
    }

    fn with_operator(op: Operator) -> Self {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
        Self { op, generation: NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed) }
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

    /// Cells along z: 1 in 2D.
    #[must_use]
    pub fn nz(&self) -> usize {
        self.op.nz
    }

    /// Whether this is a 3D problem ([`PoissonProblem::new_3d`]).
    #[must_use]
    pub fn is_3d(&self) -> bool {
        self.op.is_3d()
    }

    /// Row length of the padded vectors, `nx + 2`: the distance between the padded
    /// entries of `y` neighbours.
    #[must_use]
    pub fn stride(&self) -> usize {
        self.op.stride
    }

    /// The distance between the padded entries of `z` neighbours, `(nx + 2) (ny + 2)`
    /// (in 2D, the length of the one plane there is).
    #[must_use]
    pub fn plane(&self) -> usize {
        self.op.stride * (self.op.ny + 2)
    }

    /// Length of a padded vector: `(nx + 2) (ny + 2)` in 2D, `(nx + 2) (ny + 2) (nz + 2)`
    /// in 3D.
    #[must_use]
    pub fn len(&self) -> usize {
        self.op.len()
    }

    /// Always false: a grid has at least 2 x 2 cells.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Padded index of cell `(i, j)` (in 3D, of cell `(i, j, 0)`).
    #[inline]
    #[must_use]
    pub fn index(&self, i: usize, j: usize) -> usize {
        self.index3(i, j, 0)
    }

    /// Padded index of cell `(i, j, k)`: `((k + 1) (ny + 2) + j + 1) (nx + 2) + i + 1` in 3D;
    /// in 2D `k` must be 0 and this is [`PoissonProblem::index`].
    #[inline]
    #[must_use]
    pub fn index3(&self, i: usize, j: usize, k: usize) -> usize {
        let planes = if self.op.is_3d() { k + 1 } else { k };
        (planes * (self.op.ny + 2) + j + 1) * self.op.stride + i + 1
    }

    /// The kind of cell `(i, j)` (in 3D, of cell `(i, j, 0)`).
    #[must_use]
    pub fn kind(&self, i: usize, j: usize) -> CellKind {
        self.kind3(i, j, 0)
    }

    /// The kind of cell `(i, j, k)` (in 2D `k` must be 0).
    #[must_use]
    pub fn kind3(&self, i: usize, j: usize, k: usize) -> CellKind {
        self.op.kinds[(k * self.op.ny + j) * self.op.nx + i]
    }

    /// Whether the padded entry `c` is an unknown.
    #[inline]
    #[must_use]
    pub fn is_unknown(&self, c: usize) -> bool {
        self.op.is_unknown(c)
    }

    /// Bytes of the vectors this problem holds (its cell kinds and operator).
    #[must_use]
    pub fn storage_bytes(&self) -> usize {
        let op = &self.op;
        8 * (op.mask.len() + op.diag.len() + op.inv_diag.len())
            + op.code.len()
            + op.kinds.len() * std::mem::size_of::<CellKind>()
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
        self.op.max_abs(scratch)
    }
}

/// The kind of every cell of an `nx x ny x nz` grid (`nz = 1`: 2D, whose `front` and
/// `back` are not read), cell `(k * ny + j) * nx + i`: solid where `solid` says, else fluid,
/// except that the first cell (in index order) of every connected region of fluid that
/// reaches no open face is pinned.
fn classify(nx: usize, ny: usize, nz: usize, solid: &[bool], boundary: Boundary) -> Vec<CellKind> {
    let n = nx * ny * nz;
    let is_solid = |c: usize| !solid.is_empty() && solid[c];
    let mut kinds: Vec<CellKind> =
        (0..n).map(|c| if is_solid(c) { CellKind::Solid } else { CellKind::Fluid }).collect();
    // Flood-fill from the open faces; anything unreached belongs to an enclosed region.
    let mut reached = vec![false; n];
    let mut stack: Vec<usize> = Vec::new();
    let open = |f: Face| f == Face::Open;
    let (three_d, plane) = (nz > 1, nx * ny);
    for (c, reached) in reached.iter_mut().enumerate() {
        let (i, j, k) = (c % nx, c / nx % ny, c / plane);
        let on_open_face = (open(boundary.left) && i == 0)
            || (open(boundary.right) && i + 1 == nx)
            || (open(boundary.bottom) && j == 0)
            || (open(boundary.top) && j + 1 == ny)
            || (three_d && open(boundary.front) && k == 0)
            || (three_d && open(boundary.back) && k + 1 == nz);
        if on_open_face && !is_solid(c) {
            *reached = true;
            stack.push(c);
        }
    }
    let flood = |stack: &mut Vec<usize>, reached: &mut Vec<bool>| {
        while let Some(c) = stack.pop() {
            let (i, j, k) = (c % nx, c / nx % ny, c / plane);
            let mut visit = |m: usize| {
                if !is_solid(m) && !reached[m] {
                    reached[m] = true;
                    stack.push(m);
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
            if k > 0 {
                visit(c - plane);
            }
            if k + 1 < nz {
                visit(c + plane);
            }
        }
    };
    flood(&mut stack, &mut reached);
    for c in 0..n {
        if !is_solid(c) && !reached[c] {
            kinds[c] = CellKind::Pinned;
            reached[c] = true;
            stack.push(c);
            flood(&mut stack, &mut reached);
        }
    }
    kinds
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
    /// 1 in 2D.
    nz: usize,
    stride: usize,
    rows: Rows,
    kinds: Vec<CellKind>,
    boundary: Boundary,
    /// 2D: 1 at unknowns, 0 elsewhere. Empty in 3D (see `code`).
    mask: Vec<f32>,
    /// 2D: `d_c` at unknowns, 0 elsewhere. Empty in 3D.
    diag: Vec<f32>,
    /// `1 / d_c` at unknowns, 0 elsewhere.
    inv_diag: Vec<f32>,
    /// 3D: `d_c` at unknowns, 0 elsewhere. Empty in 2D.
    code: Vec<u8>,
    x: Vec<f32>,
    b: Vec<f32>,
    t: Vec<f32>,
}

impl Level {
    fn new(op: &Operator) -> Self {
        let len = op.len();
        let narrow = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        let inv_diag = if op.is_3d() {
            op.code.iter().map(|&d| if d == 0 { 0.0 } else { 1.0 / f32::from(d) }).collect()
        } else {
            narrow(&op.inv_diag)
        };
        Self {
            nx: op.nx,
            ny: op.ny,
            nz: op.nz,
            stride: op.stride,
            rows: op.rows,
            kinds: op.kinds.clone(),
            boundary: op.boundary,
            mask: narrow(&op.mask),
            diag: narrow(&op.diag),
            inv_diag,
            code: op.code.clone(),
            x: vec![0.0; len],
            b: vec![0.0; len],
            t: vec![0.0; len],
        }
    }

    fn cells(&self) -> usize {
        self.nx * self.ny * self.nz
    }

    fn is_3d(&self) -> bool {
        self.rows.three_d
    }

    /// The operator of the next coarser level: `ceil(n / 2)` cells per axis; a coarse cell
    /// is fluid when any of its children is, else pinned when any child is, else solid.
    fn coarsen(&self) -> Operator {
        if self.is_3d() {
            return self.coarsen3();
        }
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
    fn smooth_twice_from_zero(&mut self, w: f32, w2: f32) {
        if self.is_3d() {
            return self.smooth_twice_from_zero3(w, w2);
        }
        debug_assert_eq!(w, w2, "2D smooths with one damping");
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
        if self.is_3d() {
            return self.sweep3(w);
        }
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
        if self.is_3d() {
            return self.sweep_dot3(w, partials);
        }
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

/// Conjugate gradient preconditioned with one multigrid cycle: the default solver.
///
/// The cycle coarsens by two per axis down to at most 64 cells, restricts by summing the
/// children (the transpose of piecewise-constant prolongation), re-discretises the operator
/// on every level and smooths with `pre_smooth` damped-Jacobi sweeps before and as many
/// after the coarse correction, so the preconditioner is symmetric and CG applies. The
/// cycle runs in `f32`: it only approximates the inverse, and CG, in `f64`, reaches the
/// tolerance whatever it leaves (the preconditioner's rounding, about `1e-7` relative, is
/// far below what it approximates). The iteration count to a relative residual stays
/// nearly flat as the grid grows (measured in the crate's tests), which plain Jacobi or
/// unpreconditioned CG cannot offer.
///
/// # In three dimensions
///
/// The same design with three changes, each measured (iterations to `1e-6` from zero on
/// `32^3 .. 128^3`, walls and an open top: 10, 11, 13 for the plain 3D V-cycle; 7, 7, 7
/// with all three):
///
/// - *Restriction* is half the sum of the eight children: piecewise-constant transfers
///   with the re-discretised coarse operator then over-correct by the same factor 2 as in
///   2D (where the plain sum of four is the consistent scaling).
/// - *Smoothing*: the `pre_smooth` sweeps of each smoothing take the weights of the
///   Chebyshev polynomial of that degree on `[0.4, 2]` of the spectrum of `D^-1 A` instead
///   of one damping (for two sweeps, `0.57` and `1.58`): at the same cost per sweep, it
///   damps the modes the coarse levels cannot see (eigenvalues in `[1/3, 2]`) by at most
///   `0.39` per two sweeps instead of `0.51`. The sweeps before and after a coarse correction are the same polynomial, so the
///   preconditioner stays symmetric. The coarsest level takes `coarse_sweeps` Jacobi sweeps
///   damped by `6/7`.
/// - Every coarse level is visited [`Mgpcg::cycle_index_3d`] times, a *W-cycle* by default:
///   a coarse level has an eighth of its parent's cells, so the extra visits cost about a
///   third of the finest level's work.
///
/// The 3D iteration is bound by memory traffic, so it keeps its vectors lean: the search
/// direction `p` and the residual `r` live in `f32` (`r` is the finest level's right-hand
/// side itself), `A p` is recomputed rather than stored (in `f64`, where it is exact for
/// `f32` values of `p`), and only `x` is `f64`. `x` and `r` are updated with the same `p`
/// and `A p`, so they drift apart only by the rounding of `r`, at most `2^-24` times the
/// sum of the residuals so far (about `1e-7` of the one a run starts from); a run stops
/// when its residual plus that bound meets the tolerance, and the true residual `b - A x`,
/// formed in `f64`, decides (below a tolerance of about `1e-7` CG restarts from it, down to
/// the smallest one the configuration accepts). Each kernel walks the rows of the padded
/// vectors and reduces in fixed blocks of rows, so the bits are the same at any thread
/// count. Storage per cell of a 3D problem ([`Mgpcg::storage_bytes`]): `p` (4 bytes); on
/// the finest level `x`, `b`, `t` and `1 / d` in `f32` and `d` in a byte (17); the coarser
/// levels add an eighth of that each (about 2.4): about 23.5 bytes a cell (25 with the
/// ghost layers at `128^3`), besides the caller's `x` and `b` (16) and the problem's
/// ([`PoissonProblem::storage_bytes`], 2).
#[derive(Debug, Clone)]
pub struct Mgpcg {
    /// Damped-Jacobi sweeps before (and after) each coarse correction.
    pub pre_smooth: usize,
    /// Jacobi damping factor of the 2D smoother (4/5 smooths the 5-point Laplacian best).
    /// In 3D each smoothing is a Chebyshev polynomial instead (see the type's docs).
    pub omega: f64,
    /// Jacobi sweeps on the coarsest level.
    pub coarse_sweeps: usize,
    /// Coarse-grid corrections per level in 3D: 1 is a V-cycle, 2 (the default) a W-cycle.
    /// (2D always runs a V-cycle.)
    pub cycle_index_3d: usize,
    /// Solve boxes without solids exactly by fast cosine and sine transforms (one pass,
    /// no iteration; see [`Mgpcg`]'s docs), and only the others by multigrid-preconditioned
    /// CG. On by default; off, every problem runs the CG.
    pub exact: bool,
    /// The exact solver of the last solid-free problem, and that problem's generation.
    spectral: Option<(Box<spectral::Spectral>, u64)>,
    /// `b - A x` after an exact solve.
    check: Vec<f64>,
    levels: Vec<Level>,
    generation: u64,
    r: Vec<f64>,
    /// The search direction: 2D.
    p: Vec<f64>,
    /// `A p`: 2D.
    q: Vec<f64>,
    /// The search direction: 3D.
    p32: Vec<f32>,
    partials: Vec<f64>,
}

impl Default for Mgpcg {
    fn default() -> Self {
        Self {
            pre_smooth: 2,
            omega: 0.8,
            coarse_sweeps: 48,
            cycle_index_3d: 2,
            exact: true,
            spectral: None,
            check: Vec::new(),
            levels: Vec::new(),
            generation: 0,
            r: Vec::new(),
            p: Vec::new(),
            q: Vec::new(),
            p32: Vec::new(),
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

    /// The multigrid-preconditioned CG for every problem, solid-free boxes included
    /// ([`Mgpcg::exact`] off): what the exact solve is checked against, and the choice for
    /// measuring the iteration.
    ///
    /// ```
    /// use ff_fluid::{Boundary, Mgpcg, PoissonProblem, PressureSolver};
    ///
    /// let problem = PoissonProblem::new(32, 32, &[], Boundary::default());
    /// let mut b = vec![0.0; problem.len()];
    /// b[problem.index(5, 7)] = 1.0;
    /// let (mut exact, mut cg) = (vec![0.0; problem.len()], vec![0.0; problem.len()]);
    /// assert_eq!(Mgpcg::new().solve(&problem, &b, &mut exact, 1e-10, 100).iterations, 1);
    /// assert!(Mgpcg::iterative().solve(&problem, &b, &mut cg, 1e-10, 100).iterations > 1);
    /// let diff = exact.iter().zip(&cg).fold(0.0f64, |m, (a, c)| m.max((a - c).abs()));
    /// assert!(diff < 1e-8);
    /// ```
    #[must_use]
    pub fn iterative() -> Self {
        Self { exact: false, ..Self::default() }
    }

    /// Bytes of the vectors this solver holds (its multigrid levels and CG vectors, sized
    /// for the last problem it solved; the caller's `x` and `b` are not counted).
    #[must_use]
    pub fn storage_bytes(&self) -> usize {
        let levels: usize = self
            .levels
            .iter()
            .map(|l| {
                let f32s = l.mask.len() + l.diag.len() + l.inv_diag.len() + l.x.len() + l.b.len() + l.t.len();
                4 * f32s + l.code.len() + l.kinds.len() * std::mem::size_of::<CellKind>()
            })
            .sum();
        let exact = self.spectral.as_ref().map_or(0, |(s, _)| s.storage_bytes()) + 8 * self.check.len();
        levels + 8 * (self.r.len() + self.p.len() + self.q.len()) + 4 * self.p32.len() + exact
    }

    /// The exact solve of a solid-free box: `Some(stats)` when it applies and reaches
    /// `tol`, `None` otherwise (then `x` holds its result, a start for the CG).
    fn solve_exact(
        &mut self,
        problem: &PoissonProblem,
        b: &[f64],
        x: &mut [f64],
        tol: f64,
    ) -> Option<SolveStats> {
        if !self.exact || !spectral::applies(problem) {
            return None;
        }
        let generation = problem.generation();
        if self.spectral.as_ref().is_none_or(|(_, g)| *g != generation) {
            self.spectral = Some((Box::new(spectral::Spectral::new(problem)), generation));
            self.check = vec![0.0; problem.len()];
            // The CG's vectors are not needed while the exact solve does the work.
            self.levels.clear();
            (self.r, self.p, self.q, self.p32) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        }
        let b_max = problem.op.max_abs(b);
        if b_max == 0.0 {
            x.fill(0.0);
            return Some(SolveStats { iterations: 0, relative_residual: 0.0, converged: true });
        }
        let (solver, _) = self.spectral.as_mut().expect("built above");
        solver.solve(problem, b, x);
        let rel = problem.residual_max(b, x, &mut self.check) / b_max;
        (rel <= tol).then_some(SolveStats { iterations: 1, relative_residual: rel, converged: true })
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
        // Only coarsening reads a level's kinds.
        for level in &mut self.levels {
            level.kinds = Vec::new();
        }
        let len = problem.len();
        if problem.is_3d() {
            // The 3D iteration keeps `r` in `levels[0].b` and recomputes `A p`.
            (self.r, self.p, self.q) = (Vec::new(), Vec::new(), Vec::new());
            self.p32.clear();
            self.p32.resize(len, 0.0);
        } else {
            for v in [&mut self.r, &mut self.p, &mut self.q] {
                v.clear();
                v.resize(len, 0.0);
            }
            self.p32 = Vec::new();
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

    /// `z = M r` by one cycle from a zero guess, with `levels[0].b` already holding `r`
    /// in `f32`. `z` is left in `levels[0].x`; returns `r . z` (in 3D with the `f32` `r`
    /// of `levels[0].b`; `r` is then not read).
    fn precondition(&mut self, r: &[f64]) -> f64 {
        let three_d = self.levels[0].is_3d();
        let omega = if three_d { OMEGA_COARSEST_3D } else { self.omega };
        let gamma = if three_d { self.cycle_index_3d.max(1) } else { 1 };
        let nu = self.pre_smooth;
        let visits =
            Visits { nu, coarse_sweeps: self.coarse_sweeps, gamma, w: omega as f32, chebyshev: three_d };
        cycle(&mut self.levels, visits, true, true);
        if self.levels.len() > 1 && nu > 0 {
            // The last sweep of the finest level computes `r . z` as it goes.
            return self.levels[0].sweep_dot(visits.weight(nu - 1), r, &mut self.partials);
        }
        if three_d {
            return self.levels[0].dot_x_b3(&mut self.partials);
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

    /// `p . A p`; in 2D `q = A p` is kept for [`Mgpcg::update_residual`], in 3D that pass
    /// recomputes it (one vector less to store and stream).
    fn p_dot_ap(&mut self) -> f64 {
        let (s, ny) = (self.levels[0].stride, self.levels[0].ny);
        let p = &self.p;
        let (mask, diag) = (&self.levels[0].mask, &self.levels[0].diag);
        blocks(
            &mut self.q,
            s,
            ny,
            &mut self.partials,
            |a, b| a + b,
            |j, row| {
                let (pm, p0, pp) =
                    (&p[(j - 1) * s..j * s], &p[j * s..(j + 1) * s], &p[(j + 1) * s..(j + 2) * s]);
                let (m, d) = (&mask[j * s..(j + 1) * s], &diag[j * s..(j + 1) * s]);
                for i in 1..s - 1 {
                    let lap = f64::from(d[i]) * p0[i] - p0[i - 1] - p0[i + 1] - pm[i] - pp[i];
                    row[i] = f64::from(m[i]) * lap;
                }
                dot_row(&p0[1..s - 1], &row[1..s - 1])
            },
        )
    }

    /// `r -= alpha A p`, `levels[0].b = r` narrowed, and `max |r|`, in one pass.
    fn update_residual(&mut self, alpha: f64) -> f64 {
        let (s, ny) = (self.levels[0].stride, self.levels[0].ny);
        let q = &self.q;
        blocks2(&mut self.r, &mut self.levels[0].b, s, ny, &mut self.partials, f64::max, |j, rr, br| {
            let qr = &q[j * s..(j + 1) * s];
            for i in 1..s - 1 {
                rr[i] -= alpha * qr[i];
                br[i] = rr[i] as f32;
            }
            max_abs_row(&rr[1..s - 1])
        })
    }

    /// `levels[0].b = r`, narrowed.
    fn narrow_residual(&mut self) {
        for (o, &r) in self.levels[0].b.iter_mut().zip(&self.r) {
            *o = r as f32;
        }
    }

    /// `p = z` (the first search direction).
    fn start_direction(&mut self) {
        for (p, &z) in self.p.iter_mut().zip(&self.levels[0].x) {
            *p = f64::from(z);
        }
    }

    /// `x += alpha p`.
    fn add_direction(&self, x: &mut [f64], alpha: f64) {
        let (s, ny) = (self.levels[0].stride, self.levels[0].ny);
        let p = &self.p;
        for_rows(x, s, ny, |j, row| {
            let pr = &p[j * s..(j + 1) * s];
            for i in 1..s - 1 {
                row[i] += alpha * pr[i];
            }
        });
    }

    /// `x += alpha p`, then `p = z + beta p`, in one pass.
    fn advance(&mut self, x: &mut [f64], alpha: f64, beta: f64) {
        let (s, ny) = (self.levels[0].stride, self.levels[0].ny);
        let z = &self.levels[0].x;
        blocks2(
            x,
            &mut self.p,
            s,
            ny,
            &mut self.partials,
            |a, b| a + b,
            |j, xr, pr| {
                let zr = &z[j * s..(j + 1) * s];
                for i in 1..s - 1 {
                    xr[i] += alpha * pr[i];
                    pr[i] = f64::from(zr[i]) + beta * pr[i];
                }
                0.0
            },
        );
    }
}

/// How a cycle visits each level.
#[derive(Debug, Clone, Copy)]
struct Visits {
    /// Sweeps before and after each coarse correction.
    nu: usize,
    /// Sweeps on the coarsest level.
    coarse_sweeps: usize,
    /// Coarse corrections per level (1: V-cycle, 2: W-cycle).
    gamma: usize,
    /// Damping of the coarsest level's sweeps, and in 2D of every sweep.
    w: f32,
    /// Whether the smoothing sweeps take the Chebyshev weights (3D).
    chebyshev: bool,
}

impl Visits {
    /// The damping of smoothing sweep `k` (of `nu`).
    fn weight(&self, k: usize) -> f32 {
        if !self.chebyshev {
            return self.w;
        }
        // `1 / lambda_k` at the roots of the degree-`nu` Chebyshev polynomial on
        // `[CHEBYSHEV_LOW, 2]`, the high-frequency part of the spectrum of `D^-1 A`.
        let (lo, hi) = (CHEBYSHEV_LOW, 2.0);
        let angle = (2 * k + 1) as f64 * std::f64::consts::PI / (2 * self.nu) as f64;
        (1.0 / (0.5 * (hi + lo) + 0.5 * (hi - lo) * angle.cos())) as f32
    }
}

/// The lower end of the part of the spectrum of `D^-1 A` (which lies in `(0, 2]`) that
/// the 3D smoothing polynomials damp. The modes that a coarser level cannot represent have
/// eigenvalues of at least `1/3` for the 7-point Laplacian; the coarse corrections of
/// piecewise-constant transfers leave a little below that too, and `0.4` measured best
/// (fewest iterations to `1e-6` from `32^3` to `128^3`).
const CHEBYSHEV_LOW: f64 = 0.4;

/// The damping of the coarsest level's Jacobi sweeps in 3D (`6/7` smooths the 7-point
/// Laplacian best).
const OMEGA_COARSEST_3D: f64 = 6.0 / 7.0;

/// `sweeps` damped-Jacobi sweeps of `lvl`, from a zero guess when `from_zero` (the first
/// two of those in one pass), else from `lvl.x`.
fn smooth(lvl: &mut Level, sweeps: usize, w: impl Fn(usize) -> f32, from_zero: bool) {
    if from_zero && sweeps >= 2 {
        lvl.smooth_twice_from_zero(w(0), w(1));
        for k in 2..sweeps {
            lvl.sweep(w(k));
        }
    } else {
        if from_zero {
            lvl.x.fill(0.0);
        }
        for k in 0..sweeps {
            lvl.sweep(w(k));
        }
    }
}

/// One multigrid cycle on `levels[0]` for the right-hand side in `levels[0].b`, from a zero
/// guess when `from_zero` (else from `levels[0].x`). On the finest level the last
/// post-smoothing sweep is left to the caller, which computes `r . z` in it.
fn cycle(levels: &mut [Level], v: Visits, from_zero: bool, finest: bool) {
    let (lvl, rest) = levels.split_first_mut().expect("at least one level");
    if rest.is_empty() {
        smooth(lvl, v.coarse_sweeps, |_| v.w, from_zero);
        return;
    }
    smooth(lvl, v.nu, |k| v.weight(k), from_zero);
    restrict_residual(lvl, &mut rest[0]);
    for visit in 0..v.gamma {
        cycle(rest, v, visit == 0, false);
    }
    prolong_add(&rest[0], lvl);
    let post = if finest { v.nu.saturating_sub(1) } else { v.nu };
    for k in 0..post {
        lvl.sweep(v.weight(k));
    }
}

/// The coarse right-hand side from the fine residual `b - A x`: in 2D [`Level::residual`]
/// then [`restrict`], in 3D both in one pass ([`seven::restrict_residual3`]).
fn restrict_residual(fine: &mut Level, coarse: &mut Level) {
    if fine.is_3d() {
        return seven::restrict_residual3(fine, coarse);
    }
    fine.residual();
    restrict(fine, coarse);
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
    if fine.is_3d() {
        return seven::prolong_add3(coarse, fine);
    }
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
        if let Some(done) = self.solve_exact(problem, b, x, tol) {
            return done;
        }
        self.prepare(problem);
        if problem.is_3d() {
            return self.solve3(problem.op.max_abs(b), b, x, tol, max_iters);
        }
        let (b_max, mut rel) = match start(problem, b, x, &mut self.r, tol) {
            Ok(started) => started,
            Err(done) => return done,
        };
        self.narrow_residual();
        let mut rz = self.precondition_r();
        self.start_direction();
        for it in 1..=max_iters {
            let pq = self.p_dot_ap();
            if !(pq > 0.0 && rz.is_finite()) {
                return SolveStats { iterations: it, relative_residual: rel, converged: false };
            }
            let alpha = rz / pq;
            let r_max = self.update_residual(alpha);
            rel = r_max / b_max;
            if rel <= tol {
                self.add_direction(x, alpha);
                return SolveStats { iterations: it, relative_residual: rel, converged: true };
            }
            let rz_new = self.precondition_r();
            let beta = rz_new / rz;
            rz = rz_new;
            self.advance(x, alpha, beta);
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
    let b_max = problem.op.max_abs(b);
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
