//! The exact pressure solve of a box without solids, by fast cosine and sine transforms.
//!
//! Without solids the operator of [`super::PoissonProblem`] is a sum of one 1D operator
//! per axis, each fixed by the axis's two faces: a wall leaves its neighbour out of `d_c`
//! (Neumann), an open face adds 2 (Dirichlet on the face). The eigenvectors of each 1D
//! operator are sampled cosines or sines at the cell centres `i + 1/2`:
//!
//! | faces (low, high) | eigenvector `k` | eigenvalue | forward, inverse |
//! |---|---|---|---|
//! | wall, wall | `cos(pi k (i + 1/2) / n)` | `2 - 2 cos(pi k / n)` | DCT-II, DCT-III |
//! | open, open | `sin(pi (k + 1) (i + 1/2) / n)` | `2 - 2 cos(pi (k + 1) / n)` | DST-II, DST-III |
//! | wall, open | `cos(pi (k + 1/2) (i + 1/2) / n)` | `2 - 2 cos(pi (k + 1/2) / n)` | DCT-IV, DCT-IV |
//! | open, wall | `sin(pi (k + 1/2) (i + 1/2) / n)` | `2 - 2 cos(pi (k + 1/2) / n)` | DST-IV, DST-IV |
//!
//! (each inverse is the transform's partner scaled by `2 / n`). The solve transforms the
//! right-hand side along x (and z in 3D), which leaves one tridiagonal system along y per
//! mode, `(lambda + 2) p_j - p_(j-1) - p_(j+1) = b_j` with the y faces at its ends, solved
//! exactly by the Thomas algorithm, and transforms back. The cost is `O(n log n)` per row,
//! a few stencil sweeps' worth, with no iteration: the residual it leaves is rounding
//! (about `1e-13` relative in `f64`).
//!
//! It applies when there are no solids and at least one face of the box is open (then no
//! cell is pinned and the system is not singular); [`super::Mgpcg`] uses it for exactly
//! those problems and the multigrid-preconditioned CG for the others.
//!
//! The work runs in four passes that each write only their own contiguous block, so the
//! result is the same bits on any number of threads: (1) per y-plane, the x and z
//! transforms of `b` into `a` (laid out plane by plane: `[j][k][i]`); (2) per z-slab, the
//! Thomas solves of every x mode at once (lanes over `i`) from `a` into `t`
//! (`[k][j][i]`); (3) per y-plane, the inverse transforms from `t` back into `a`;
//! (4) per padded row, `a` scaled into the solution.

use std::sync::Arc;

use rustdct::{DctPlanner, TransformType2And3, TransformType4};

use super::{CellKind, PoissonProblem};
use crate::config::{Boundary, Face};
use crate::par::{par_branch, parallel};
#[cfg(feature = "parallel")]
use rayon::prelude::*;

/// Whether the exact solve applies to `problem`: no solid, no pinned cell (so at least one
/// face of the box is open).
pub(crate) fn applies(problem: &PoissonProblem) -> bool {
    problem.op.kinds.iter().all(|&k| k == CellKind::Fluid)
}

/// What [`Spectral::storage_bytes`] and [`Mgpcg`](super::Mgpcg)'s residual check hold
/// for an `nx x ny x nz` problem (`nz = 1` in 2D) with faces `boundary` (the transforms'
/// scratch depends on them; their twiddle tables are counted as two complex values per
/// point of each axis, about what the FFT and the transform around it keep).
pub(crate) fn bytes(nx: usize, ny: usize, nz: usize, is_3d: bool, boundary: Boundary) -> u64 {
    let mut planner = DctPlanner::new();
    let x = Axis::new(&mut planner, nx, boundary.left, boundary.right);
    let z = is_3d.then(|| Axis::new(&mut planner, nz, boundary.front, boundary.back));
    let scratch = x.scratch.max(z.as_ref().map_or(0, |z| z.scratch));
    let cells = (nx * ny * nz) as u64;
    let padded = ((nx + 2) * (ny + 2) * if is_3d { nz + 2 } else { 1 }) as u64;
    let pivots = (nz.min(TASKS) * nx * ny) as u64;
    let planes = (ny.min(TASKS) * (nz + scratch)) as u64;
    let axes = (nx + if is_3d { nz } else { 0 }) as u64;
    8 * (2 * cells + padded + pivots + planes + axes) + 32 * axes
}

/// The transform of one axis.
#[derive(Clone)]
enum Transform {
    /// DCT-II forward, DCT-III back (wall, wall).
    Cos(Arc<dyn TransformType2And3<f64>>),
    /// DST-II forward, DST-III back (open, open).
    Sin(Arc<dyn TransformType2And3<f64>>),
    /// DCT-IV both ways (wall, open).
    Cos4(Arc<dyn TransformType4<f64>>),
    /// DST-IV both ways (open, wall).
    Sin4(Arc<dyn TransformType4<f64>>),
}

/// One transformed axis: its transform, eigenvalues and scratch length.
#[derive(Clone)]
struct Axis {
    n: usize,
    transform: Transform,
    lambda: Vec<f64>,
    scratch: usize,
}

impl Axis {
    fn new(planner: &mut DctPlanner<f64>, n: usize, low: Face, high: Face) -> Self {
        use std::f64::consts::PI;
        let (transform, shift) = match (low, high) {
            (Face::Wall, Face::Wall) => (Transform::Cos(planner.plan_dct2(n)), 0.0),
            (Face::Open, Face::Open) => (Transform::Sin(planner.plan_dct2(n)), 1.0),
            (Face::Wall, Face::Open) => (Transform::Cos4(planner.plan_dct4(n)), 0.5),
            (Face::Open, Face::Wall) => (Transform::Sin4(planner.plan_dct4(n)), 0.5),
        };
        let lambda = (0..n).map(|k| 2.0 - 2.0 * (PI * (k as f64 + shift) / n as f64).cos()).collect();
        let scratch = match &transform {
            Transform::Cos(t) | Transform::Sin(t) => t.get_scratch_len(),
            Transform::Cos4(t) | Transform::Sin4(t) => t.get_scratch_len(),
        };
        Self { n, transform, lambda, scratch }
    }

    fn forward(&self, buf: &mut [f64], scratch: &mut [f64]) {
        let scratch = &mut scratch[..self.scratch];
        match &self.transform {
            Transform::Cos(t) => t.process_dct2_with_scratch(buf, scratch),
            Transform::Sin(t) => t.process_dst2_with_scratch(buf, scratch),
            Transform::Cos4(t) => t.process_dct4_with_scratch(buf, scratch),
            Transform::Sin4(t) => t.process_dst4_with_scratch(buf, scratch),
        }
    }

    /// The inverse without its factor `2 / n` (applied once, in the last pass).
    fn inverse(&self, buf: &mut [f64], scratch: &mut [f64]) {
        let scratch = &mut scratch[..self.scratch];
        match &self.transform {
            Transform::Cos(t) => t.process_dct3_with_scratch(buf, scratch),
            Transform::Sin(t) => t.process_dst3_with_scratch(buf, scratch),
            Transform::Cos4(t) => t.process_dct4_with_scratch(buf, scratch),
            Transform::Sin4(t) => t.process_dst4_with_scratch(buf, scratch),
        }
    }
}

/// Per-task scratch of the transform passes.
#[derive(Debug, Clone, Default)]
struct PlaneScratch {
    /// The transform's own scratch.
    fft: Vec<f64>,
    /// One z column.
    column: Vec<f64>,
}

/// Planes (or slabs) per task: fixed, so the partition never depends on the thread count
/// (each value is computed alone anyway, so neither do the bits).
const TASKS: usize = 16;

/// The exact solver of one solid-free problem shape.
#[derive(Clone)]
pub(crate) struct Spectral {
    nx: usize,
    ny: usize,
    nz: usize,
    x: Axis,
    /// `None` in 2D.
    z: Option<Axis>,
    /// `d_c`'s share of the y faces at the first and last row: 0 (wall) or 2 (open).
    y_low: f64,
    y_high: f64,
    /// Transformed right-hand side, then the inverse's output: `[j][k][i]`.
    a: Vec<f64>,
    /// The Thomas solves' output: `[k][j][i]`.
    t: Vec<f64>,
    /// Per slab task of the Thomas pass: `1 / pivot` per row and mode, `ny x nx`.
    pivots: Vec<Vec<f64>>,
    planes: Vec<PlaneScratch>,
}

impl std::fmt::Debug for Spectral {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Spectral").field("nx", &self.nx).field("ny", &self.ny).field("nz", &self.nz).finish()
    }
}

impl Spectral {
    /// The solver of `problem`'s shape and faces (call only where [`applies`] holds).
    pub(crate) fn new(problem: &PoissonProblem) -> Self {
        let op = &problem.op;
        let (nx, ny, nz) = (op.nx, op.ny, op.nz);
        let Boundary { left, right, bottom, top, front, back } = op.boundary;
        let mut planner = DctPlanner::new();
        let x = Axis::new(&mut planner, nx, left, right);
        let z = op.is_3d().then(|| Axis::new(&mut planner, nz, front, back));
        let scratch = x.scratch.max(z.as_ref().map_or(0, |z| z.scratch));
        let open = |f: Face| if f == Face::Open { 2.0 } else { 0.0 };
        let slab_tasks = nz.min(TASKS);
        let plane_tasks = ny.min(TASKS);
        Self {
            nx,
            ny,
            nz,
            x,
            z,
            y_low: open(bottom),
            y_high: open(top),
            a: vec![0.0; nx * ny * nz],
            t: vec![0.0; nx * ny * nz],
            pivots: vec![vec![0.0; nx * ny]; slab_tasks],
            planes: vec![PlaneScratch { fft: vec![0.0; scratch], column: vec![0.0; nz] }; plane_tasks],
        }
    }

    /// Bytes of the vectors this solver holds.
    pub(crate) fn storage_bytes(&self) -> usize {
        let plane: usize = self.planes.iter().map(|p| p.fft.len() + p.column.len()).sum();
        let piv: usize = self.pivots.iter().map(Vec::len).sum();
        8 * (self.a.len() + self.t.len() + plane + piv + self.x.lambda.len())
            + 8 * self.z.as_ref().map_or(0, |z| z.lambda.len())
    }

    /// Sets `x = A^-1 b` (padded vectors of `problem`, whose shape this solver was made for).
    pub(crate) fn solve(&mut self, problem: &PoissonProblem, b: &[f64], x: &mut [f64]) {
        let (nx, ny, nz) = (self.nx, self.ny, self.nz);
        let stride = problem.stride();
        let plane_len = nx * nz;
        let per_task = ny.div_ceil(self.planes.len());
        let cells = nx * ny * nz;

        // (1) Forward transforms, a y-plane at a time.
        {
            let (xa, za) = (&self.x, self.z.as_ref());
            let work = |j0: usize, block: &mut [f64], s: &mut PlaneScratch| {
                for (dj, pl) in block.chunks_mut(plane_len).enumerate() {
                    let j = j0 + dj;
                    for (k, row) in pl.chunks_mut(nx).enumerate() {
                        let src = problem.index3(0, j, k);
                        row.copy_from_slice(&b[src..src + nx]);
                        xa.forward(row, &mut s.fft);
                    }
                    if let Some(za) = za {
                        along_z(pl, nx, nz, s, |col, fft| za.forward(col, fft));
                    }
                }
            };
            for_blocks(&mut self.a, per_task * plane_len, &mut self.planes, parallel(cells), |n, blk, s| {
                work(n * per_task, blk, s);
            });
        }

        // (2) Thomas along y, a z-slab at a time, every x mode of the slab as a lane.
        {
            let per_slab = nz.div_ceil(self.pivots.len());
            let (a, lx) = (&self.a, &self.x.lambda);
            let lz = self.z.as_ref().map(|z| z.lambda.as_slice());
            let (y_low, y_high) = (self.y_low, self.y_high);
            let work = |k0: usize, slabs: &mut [f64], piv: &mut [f64]| {
                for (dk, out) in slabs.chunks_mut(nx * ny).enumerate() {
                    let k = k0 + dk;
                    let lam_z = lz.map_or(0.0, |l| l[k]);
                    thomas(a, out, piv, lx, lam_z, (nx, ny, nz, k), (y_low, y_high));
                }
            };
            for_blocks(&mut self.t, per_slab * nx * ny, &mut self.pivots, parallel(cells), |n, s, p| {
                work(n * per_slab, s, p.as_mut_slice());
            });
        }

        // (3) Inverse transforms, a y-plane at a time.
        {
            let (xa, za, t) = (&self.x, self.z.as_ref(), &self.t);
            let work = |j0: usize, block: &mut [f64], s: &mut PlaneScratch| {
                for (dj, pl) in block.chunks_mut(plane_len).enumerate() {
                    let j = j0 + dj;
                    for (k, row) in pl.chunks_mut(nx).enumerate() {
                        let src = (k * ny + j) * nx;
                        row.copy_from_slice(&t[src..src + nx]);
                    }
                    if let Some(za) = za {
                        along_z(pl, nx, nz, s, |col, fft| za.inverse(col, fft));
                    }
                    for row in pl.chunks_mut(nx) {
                        xa.inverse(row, &mut s.fft);
                    }
                }
            };
            for_blocks(&mut self.a, per_task * plane_len, &mut self.planes, parallel(cells), |n, blk, s| {
                work(n * per_task, blk, s);
            });
        }

        // (4) Scaled into the padded solution, a padded row at a time.
        let scale = 2.0 / nx as f64 * self.z.as_ref().map_or(1.0, |z| 2.0 / z.n as f64);
        let a = &self.a;
        let rows = problem.op.rows;
        crate::par::for_rows(x, stride, rows.count, |r, row| {
            if !rows.interior(r) {
                return;
            }
            let (k, j) = if problem.is_3d() { (r / (ny + 2) - 1, r % (ny + 2) - 1) } else { (0, r - 1) };
            let src = (j * nz + k) * nx;
            for (o, &v) in row[1..=nx].iter_mut().zip(&a[src..src + nx]) {
                *o = scale * v;
            }
        });
    }
}

/// Calls `f(n, block, scratch)` for every block `n` of `block` values of `data` with the
/// `n`-th scratch (there are at least as many scratches as blocks), on the pool when
/// `parallel`. Each call writes only its block and its scratch.
fn for_blocks<S: Send>(
    data: &mut [f64],
    block: usize,
    scratch: &mut [S],
    parallel: bool,
    f: impl Fn(usize, &mut [f64], &mut S) + Sync + Send,
) {
    if !parallel {
        data.chunks_mut(block).zip(scratch.iter_mut()).enumerate().for_each(|(n, (b, s))| f(n, b, s));
    } else {
        par_branch!(
            data.par_chunks_mut(block)
                .zip(scratch.par_iter_mut())
                .enumerate()
                .for_each(|(n, (b, s))| f(n, b, s))
        );
    }
}

/// Applies `f` to every z column (stride `nx`) of a `nz x nx` plane, through the column
/// buffer of `s`.
fn along_z(pl: &mut [f64], nx: usize, nz: usize, s: &mut PlaneScratch, f: impl Fn(&mut [f64], &mut [f64])) {
    let col = &mut s.column[..nz];
    for i in 0..nx {
        for (k, c) in col.iter_mut().enumerate() {
            *c = pl[k * nx + i];
        }
        f(col, &mut s.fft);
        for (k, &c) in col.iter().enumerate() {
            pl[k * nx + i] = c;
        }
    }
}

/// The tridiagonal solves of slab `k`: for every x mode `i` (a lane), rows `j` of
/// `(lambda + d_j) p_j - p_(j-1) - p_(j+1) = a[j][k][i]`, where `d_j` counts the y
/// neighbours (1 each) and the open y faces (2 each) of row `j`. Writes `out[j][i]`.
fn thomas(
    a: &[f64],
    out: &mut [f64],
    piv: &mut [f64],
    lx: &[f64],
    lam_z: f64,
    (nx, ny, nz, k): (usize, usize, usize, usize),
    (y_low, y_high): (f64, f64),
) {
    let d_y = |j: usize| {
        let low = if j > 0 { 1.0 } else { y_low };
        let high = if j + 1 < ny { 1.0 } else { y_high };
        low + high
    };
    let src = |j: usize| (j * nz + k) * nx;
    // Forward elimination: `c'_j = -1 / (b_j + c'_(j-1))`, `d'_j = (d_j + d'_(j-1)) / (...)`.
    for j in 0..ny {
        let (dj, rhs) = (d_y(j), &a[src(j)..src(j) + nx]);
        let (prev_rows, rest) = out.split_at_mut(j * nx);
        let row = &mut rest[..nx];
        let (prev_piv, rest_piv) = piv.split_at_mut(j * nx);
        let prow = &mut rest_piv[..nx];
        if j == 0 {
            for i in 0..nx {
                let inv = 1.0 / (lx[i] + lam_z + dj);
                prow[i] = inv;
                row[i] = rhs[i] * inv;
            }
        } else {
            let (pp, po) = (&prev_piv[(j - 1) * nx..], &prev_rows[(j - 1) * nx..]);
            for i in 0..nx {
                // c'_(j-1) = -pp[i]
                let inv = 1.0 / (lx[i] + lam_z + dj - pp[i]);
                prow[i] = inv;
                row[i] = (rhs[i] + po[i]) * inv;
            }
        }
    }
    // Back substitution: `p_j = d'_j - c'_j p_(j+1) = d'_j + inv_j p_(j+1)`.
    for j in (0..ny.saturating_sub(1)).rev() {
        let (head, tail) = out.split_at_mut((j + 1) * nx);
        let (row, next) = (&mut head[j * nx..], &tail[..nx]);
        let prow = &piv[j * nx..(j + 1) * nx];
        for i in 0..nx {
            row[i] += prow[i] * next[i];
        }
    }
}
