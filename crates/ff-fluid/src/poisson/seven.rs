//! The 3D forms of the Poisson kernels, beside the 2D ones of the parent module: the
//! 7-point operator in `f64` (the problem's and the Jacobi solver's), the `f32` multigrid
//! levels (smoothers, fused residual and restriction, coarsening by 2 per axis,
//! prolongation) and the mixed-precision conjugate-gradient iteration
//! ([`Mgpcg::solve3`]).
//!
//! Rows are walked through the parent's [`Rows`]: every padded row but the first and the
//! last, skipping the ghost rows of each plane and the ghost planes, which stay zero. Each
//! kernel writes each value from inputs nobody else writes, and reductions sum fixed
//! blocks of rows in order, so the bits do not depend on the thread count.

use super::{CellKind, Level, Mgpcg, Operator, Rows, SolveStats};
use crate::config::{Boundary, Face};
use crate::par::{blocks, blocks2, for_rows, max_abs_row};

/// The interior of padded row `r` and of its six neighbour rows, `nx` values each:
/// `[centre, x-, x+, y-, y+, z-, z+]`.
#[inline(always)]
fn star<T>(v: &[T], r: usize, nx: usize, stride: usize, plane: usize) -> [&[T]; 7] {
    let c = r * stride + 1;
    [
        &v[c..c + nx],
        &v[c - 1..c - 1 + nx],
        &v[c + 1..c + 1 + nx],
        &v[c - stride..c - stride + nx],
        &v[c + stride..c + stride + nx],
        &v[c - plane..c - plane + nx],
        &v[c + plane..c + plane + nx],
    ]
}

/// The interior of padded row `r`, `nx` values.
#[inline(always)]
fn interior<T>(v: &[T], r: usize, nx: usize, stride: usize) -> &[T] {
    &v[r * stride + 1..r * stride + 1 + nx]
}

/// The six neighbours' sum at `i`, in one fixed order.
macro_rules! neighbours {
    ($xm:ident, $xp:ident, $ym:ident, $yp:ident, $zm:ident, $zp:ident, $i:expr) => {
        (($xm[$i] + $xp[$i]) + ($ym[$i] + $yp[$i])) + ($zm[$i] + $zp[$i])
    };
}

impl Operator {
    /// The 7-point operator of an `nx x ny x nz` grid whose cells are `kinds` (index
    /// `(k * ny + j) * nx + i`). `nz` may be 1 on a coarse level.
    pub(super) fn new_3d(nx: usize, ny: usize, nz: usize, kinds: Vec<CellKind>, boundary: Boundary) -> Self {
        // An open face is Dirichlet zero on the face itself (a ghost of `-x_c`): 2 in `d_c`.
        let face = |f: Face| if f == Face::Open { 2u8 } else { 0 };
        let stride = nx + 2;
        let plane = stride * (ny + 2);
        let mut code = vec![0u8; plane * (nz + 2)];
        let kind = |i: usize, j: usize, k: usize| kinds[(k * ny + j) * nx + i];
        let open = |c: CellKind| u8::from(c != CellKind::Solid);
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    if kind(i, j, k) != CellKind::Fluid {
                        continue;
                    }
                    let mut d = 0;
                    d += if i > 0 { open(kind(i - 1, j, k)) } else { face(boundary.left) };
                    d += if i + 1 < nx { open(kind(i + 1, j, k)) } else { face(boundary.right) };
                    d += if j > 0 { open(kind(i, j - 1, k)) } else { face(boundary.bottom) };
                    d += if j + 1 < ny { open(kind(i, j + 1, k)) } else { face(boundary.top) };
                    d += if k > 0 { open(kind(i, j, k - 1)) } else { face(boundary.front) };
                    d += if k + 1 < nz { open(kind(i, j, k + 1)) } else { face(boundary.back) };
                    code[(k + 1) * plane + (j + 1) * stride + i + 1] = d;
                }
            }
        }
        Self {
            nx,
            ny,
            nz,
            stride,
            rows: Rows::new(ny, nz, true),
            mask: Vec::new(),
            diag: Vec::new(),
            inv_diag: Vec::new(),
            code,
            kinds,
            boundary,
        }
    }

    fn plane(&self) -> usize {
        self.stride * (self.ny + 2)
    }

    /// `out = A x`, 7-point.
    pub(super) fn apply3(&self, x: &[f64], out: &mut [f64]) {
        let (rows, nx, s, pl) = (self.rows, self.nx, self.stride, self.plane());
        let code = &self.code;
        for_rows(out, s, rows.count, |r, row| {
            if !rows.interior(r) {
                return;
            }
            let [c, xm, xp, ym, yp, zm, zp] = star(x, r, nx, s, pl);
            let d = interior(code, r, nx, s);
            let out = &mut row[1..=nx];
            for i in 0..nx {
                let lap = f64::from(d[i]) * c[i] - neighbours!(xm, xp, ym, yp, zm, zp, i);
                out[i] = if d[i] == 0 { 0.0 } else { lap };
            }
        });
    }

    /// `out = b - A x`, 7-point.
    pub(super) fn residual3(&self, b: &[f64], x: &[f64], out: &mut [f64]) {
        let (rows, nx, s, pl) = (self.rows, self.nx, self.stride, self.plane());
        let code = &self.code;
        for_rows(out, s, rows.count, |r, row| {
            if !rows.interior(r) {
                return;
            }
            let [c, xm, xp, ym, yp, zm, zp] = star(x, r, nx, s, pl);
            let (d, bb) = (interior(code, r, nx, s), interior(b, r, nx, s));
            let out = &mut row[1..=nx];
            for i in 0..nx {
                // The mask multiplies (zero of either sign off the unknowns): vectorised.
                let lap = f64::from(d[i]) * c[i] - neighbours!(xm, xp, ym, yp, zm, zp, i);
                out[i] = f64::from(d[i].min(1)) * (bb[i] - lap);
            }
        });
    }

    /// One damped-Jacobi sweep `out = x + w D^-1 (b - A x)`, 7-point.
    pub(super) fn jacobi3(&self, b: &[f64], x: &[f64], out: &mut [f64], w: f64) {
        let (rows, nx, s, pl) = (self.rows, self.nx, self.stride, self.plane());
        let code = &self.code;
        for_rows(out, s, rows.count, |r, row| {
            if !rows.interior(r) {
                return;
            }
            let [c, xm, xp, ym, yp, zm, zp] = star(x, r, nx, s, pl);
            let (d, bb) = (interior(code, r, nx, s), interior(b, r, nx, s));
            let out = &mut row[1..=nx];
            for i in 0..nx {
                let sum = bb[i] + neighbours!(xm, xp, ym, yp, zm, zp, i);
                let new = (1.0 - w) * c[i] + w / f64::from(d[i]) * sum;
                out[i] = if d[i] == 0 { 0.0 } else { new };
            }
        });
    }
}

impl Level {
    fn plane(&self) -> usize {
        self.stride * (self.ny + 2)
    }

    /// The operator of the next coarser level: `ceil(n / 2)` cells per axis; a coarse cell
    /// is fluid when any of its eight children is, else pinned when any child is, else
    /// solid. Faces keep their kind.
    pub(super) fn coarsen3(&self) -> Operator {
        let (nx, ny, nz) = (self.nx.div_ceil(2), self.ny.div_ceil(2), self.nz.div_ceil(2));
        let mut kinds = vec![CellKind::Solid; nx * ny * nz];
        for kc in 0..nz {
            for jc in 0..ny {
                for ic in 0..nx {
                    let mut kind = CellKind::Solid;
                    for child in 0..8 {
                        let (i, j, k) =
                            (2 * ic + (child & 1), 2 * jc + (child >> 1 & 1), 2 * kc + (child >> 2));
                        if i < self.nx && j < self.ny && k < self.nz {
                            match self.kinds[(k * self.ny + j) * self.nx + i] {
                                CellKind::Fluid => kind = CellKind::Fluid,
                                CellKind::Pinned if kind == CellKind::Solid => kind = CellKind::Pinned,
                                _ => {}
                            }
                        }
                    }
                    kinds[(kc * ny + jc) * nx + ic] = kind;
                }
            }
        }
        Operator::new_3d(nx, ny, nz, kinds, self.boundary)
    }

    /// The first two damped-Jacobi sweeps from a zero guess in one pass (see the 2D form):
    /// `y = w D^-1 b`, then `x = (1 - w) y + w D^-1 (b + sum of the neighbours' y)`.
    pub(super) fn smooth_twice_from_zero3(&mut self, w1: f32, w: f32) {
        let (rows, nx, s, pl) = (self.rows, self.nx, self.stride, self.plane());
        let (b, inv) = (&self.b, &self.inv_diag);
        for_rows(&mut self.x, s, rows.count, |r, row| {
            if !rows.interior(r) {
                return;
            }
            let [b0, bxm, bxp, bym, byp, bzm, bzp] = star(b, r, nx, s, pl);
            let [i0, ixm, ixp, iym, iyp, izm, izp] = star(inv, r, nx, s, pl);
            let out = &mut row[1..=nx];
            for i in 0..nx {
                let y = |bb: &[f32], ii: &[f32]| w1 * ii[i] * bb[i];
                let nb =
                    ((y(bxm, ixm) + y(bxp, ixp)) + (y(bym, iym) + y(byp, iyp))) + (y(bzm, izm) + y(bzp, izp));
                out[i] = (1.0 - w) * y(b0, i0) + w * i0[i] * (b0[i] + nb);
            }
        });
    }

    /// One damped-Jacobi sweep `t = x + w D^-1 (b - A x)`, then `x <-> t`.
    pub(super) fn sweep3(&mut self, w: f32) {
        let (rows, nx, s, pl) = (self.rows, self.nx, self.stride, self.plane());
        let (x, b, inv) = (&self.x, &self.b, &self.inv_diag);
        for_rows(&mut self.t, s, rows.count, |r, row| {
            if !rows.interior(r) {
                return;
            }
            let [c, xm, xp, ym, yp, zm, zp] = star(x, r, nx, s, pl);
            let (ii, bb) = (interior(inv, r, nx, s), interior(b, r, nx, s));
            let out = &mut row[1..=nx];
            for i in 0..nx {
                let sum = bb[i] + neighbours!(xm, xp, ym, yp, zm, zp, i);
                out[i] = (1.0 - w) * c[i] + w * ii[i] * sum;
            }
        });
        std::mem::swap(&mut self.x, &mut self.t);
    }

    /// [`Level::sweep3`] that also returns `b . x` of the new `x`, reduced in fixed blocks
    /// of rows. On the finest level `b` is the CG residual narrowed to `f32`, whose rounding
    /// (`1e-7` relative) only perturbs the CG coefficients, never `x` against `r`.
    pub(super) fn sweep_dot3(&mut self, w: f32, partials: &mut Vec<f64>) -> f64 {
        let (rows, nx, s, pl) = (self.rows, self.nx, self.stride, self.plane());
        let (x, b, inv) = (&self.x, &self.b, &self.inv_diag);
        let dot = blocks(
            &mut self.t,
            s,
            rows.count,
            partials,
            |a, b| a + b,
            |j, row| {
                if !rows.interior(j) {
                    return 0.0;
                }
                let [c, xm, xp, ym, yp, zm, zp] = star(x, j, nx, s, pl);
                let (ii, bb) = (interior(inv, j, nx, s), interior(b, j, nx, s));
                let out = &mut row[1..=nx];
                for i in 0..nx {
                    let sum = bb[i] + neighbours!(xm, xp, ym, yp, zm, zp, i);
                    out[i] = (1.0 - w) * c[i] + w * ii[i] * sum;
                }
                dot32(out, bb)
            },
        );
        std::mem::swap(&mut self.x, &mut self.t);
        dot
    }
}

impl Level {
    /// `x . b`, reduced in fixed blocks of rows.
    pub(super) fn dot_x_b3(&mut self, partials: &mut Vec<f64>) -> f64 {
        let (rows, nx, s) = (self.rows, self.nx, self.stride);
        let (x, b) = (&self.x, &self.b);
        blocks(
            &mut self.t,
            s,
            rows.count,
            partials,
            |a, b| a + b,
            |r, _| {
                if rows.interior(r) { dot32(interior(x, r, nx, s), interior(b, r, nx, s)) } else { 0.0 }
            },
        )
    }
}

/// `out = b - A x` at the `out.len()` cells from padded index `base` on (one row's span),
/// zero (of either sign) where `d = 0`. The mask multiplies rather than selects: that keeps
/// the loop vectorised.
#[inline(always)]
fn residual_span(out: &mut [f32], x: &[f32], b: &[f32], code: &[u8], base: usize, s: usize, pl: usize) {
    let n = out.len();
    let span = |o: usize| &x[o..o + n];
    let (c, xm, xp, ym, yp) = (span(base), span(base - 1), span(base + 1), span(base - s), span(base + s));
    let (zm, zp) = (span(base - pl), span(base + pl));
    let (d, bb) = (&code[base..base + n], &b[base..base + n]);
    for i in 0..n {
        let lap = f32::from(d[i]) * c[i] - neighbours!(xm, xp, ym, yp, zm, zp, i);
        out[i] = f32::from(d[i].min(1)) * (bb[i] - lap);
    }
}

/// `out = A x` at the `out.len()` cells from padded index `base` on, as [`residual_span`].
#[inline(always)]
fn ap_span(out: &mut [f32], x: &[f32], code: &[u8], base: usize, s: usize, pl: usize) {
    let n = out.len();
    let span = |o: usize| &x[o..o + n];
    let (c, xm, xp, ym, yp) = (span(base), span(base - 1), span(base + 1), span(base - s), span(base + s));
    let (zm, zp) = (span(base - pl), span(base + pl));
    let d = &code[base..base + n];
    for i in 0..n {
        let lap = f32::from(d[i]) * c[i] - neighbours!(xm, xp, ym, yp, zm, zp, i);
        out[i] = f32::from(d[i].min(1)) * lap;
    }
}

/// Coarse cells per tile of the fused restriction: the fine residuals of one tile of
/// children live on the stack.
const TILE: usize = 64;

/// Coarse right-hand side = half the sum of the eight children's residuals `b - A x` of
/// `fine`, computed on the fly (fine residuals are never stored): `P^T / 2`, the scaling
/// that makes the re-discretised coarse operator (`(2h)^2` times the Laplacian where the
/// fine one is `h^2` times it) consistent with the fine residual, as the plain sum of four
/// is in 2D. Children beyond the fine grid (odd sizes) count as zero.
pub(super) fn restrict_residual3(fine: &Level, coarse: &mut Level) {
    let (x, b, code) = (&fine.x, &fine.b, &fine.code);
    let (fny, fnz, fs, fpl) = (fine.ny, fine.nz, fine.stride, fine.plane());
    let (rows, cs, cpr, nx) = (coarse.rows, coarse.stride, coarse.ny + 2, coarse.nx);
    let mask = &coarse.code;
    for_rows(&mut coarse.b, cs, rows.count, |rc, row| {
        if !rows.interior(rc) {
            return;
        }
        let (kc, jc) = (rc / cpr, rc % cpr);
        // The four fine rows under this coarse row (y children `2jc - 1, 2jc`, z likewise),
        // in a fixed order; a child row beyond the grid holds no cells.
        let child = |q: usize| {
            let (jf, kf) = (2 * jc - 1 + (q & 1), 2 * kc - 1 + (q >> 1));
            (jf <= fny && kf <= fnz).then_some(kf * (fny + 2) + jf)
        };
        let children = [child(0), child(1), child(2), child(3)];
        let m = &mask[rc * cs..(rc + 1) * cs];
        let mut first = 1;
        while first <= nx {
            let n = TILE.min(nx + 1 - first);
            let mut sum = [0.0f32; TILE];
            let mut res = [0.0f32; 2 * TILE];
            for rf in children.into_iter().flatten() {
                // Fine columns `2 first - 1 ..`; the last may be the ghost column (d = 0).
                residual_span(&mut res[..2 * n], x, b, code, rf * fs + 2 * first - 1, fs, fpl);
                for (acc, pair) in sum[..n].iter_mut().zip(res.chunks_exact(2)) {
                    *acc += pair[0] + pair[1];
                }
            }
            let out = &mut row[first..first + n];
            for ((o, &acc), &d) in out.iter_mut().zip(&sum[..n]).zip(&m[first..first + n]) {
                *o = f32::from(d.min(1)) * (0.5 * acc);
            }
            first += n;
        }
    });
}

/// `fine.x += P coarse.x` (piecewise constant), at the fine unknowns only.
pub(super) fn prolong_add3(coarse: &Level, fine: &mut Level) {
    let (rows, fs, cs, cpl) = (fine.rows, fine.stride, coarse.stride, coarse.plane());
    let xc = &coarse.x;
    let code = &fine.code;
    let (nx, fpr) = (fine.nx, fine.ny + 2);
    for_rows(&mut fine.x, fs, rows.count, |r, row| {
        if !rows.interior(r) {
            return;
        }
        let (k, j) = (r / fpr, r % fpr);
        let start = k.div_ceil(2) * cpl + j.div_ceil(2) * cs + 1;
        let c = &xc[start..start + nx.div_ceil(2)];
        let (out, m) = (&mut row[1..=nx], &code[r * fs + 1..r * fs + 1 + nx]);
        // Fine cells `2 ic - 1` and `2 ic` (1-based) share coarse cell `ic`.
        let (pairs, tail) = (out.chunks_exact_mut(2), m.chunks_exact(2));
        let (mt, ct) = (tail.remainder(), &c[nx / 2..]);
        for ((o, mm), &v) in pairs.zip(tail).zip(c) {
            o[0] += f32::from(mm[0].min(1)) * v;
            o[1] += f32::from(mm[1].min(1)) * v;
        }
        if let (Some(&d), Some(&v)) = (mt.first(), ct.first()) {
            out[nx - 1] += f32::from(d.min(1)) * v;
        }
    });
}

impl Mgpcg {
    /// `p = z`, the first search direction.
    pub(super) fn start_direction3(&mut self) {
        let lvl = &self.levels[0];
        let (rows, s, z) = (lvl.rows, lvl.stride, &lvl.x);
        for_rows(&mut self.p32, s, rows.count, |j, row| {
            if rows.interior(j) {
                row.copy_from_slice(&z[j * s..(j + 1) * s]);
            }
        });
    }

    /// `p . A p` (7-point), without storing `A p`. `A p` is formed in `f32` here: it only
    /// sets the step length, whose rounding at `1e-7` CG does not feel;
    /// [`Mgpcg::update_residual3`], which must match `x`, forms it in `f64`.
    pub(super) fn p_dot_ap3(&mut self) -> f64 {
        let lvl = &mut self.levels[0];
        let (rows, nx, s, pl) = (lvl.rows, lvl.nx, lvl.stride, lvl.plane());
        let (p, code) = (&self.p32, &lvl.code);
        // `t` is only the row walker's template here: nothing is written to it.
        blocks(
            &mut lvl.t,
            s,
            rows.count,
            &mut self.partials,
            |a, b| a + b,
            |r, _| {
                if !rows.interior(r) {
                    return 0.0;
                }
                let mut sum = 0.0;
                let mut first = 0;
                while first < nx {
                    let n = (2 * TILE).min(nx - first);
                    let mut ap = [0.0f32; 2 * TILE];
                    let base = r * s + 1 + first;
                    ap_span(&mut ap[..n], p, code, base, s, pl);
                    sum += dot32(&p[base..base + n], &ap[..n]);
                    first += n;
                }
                sum
            },
        )
    }

    /// `r -= alpha A p` for the `f32` residual `r` in `levels[0].b` (7-point, `A p` in
    /// `f64`, exact for the `f32` values of `p` in any common range, each new `r` rounded
    /// once), and `max |r|`, in one pass.
    pub(super) fn update_residual3(&mut self, alpha: f64) -> f64 {
        let lvl = &mut self.levels[0];
        let (rows, nx, s, pl) = (lvl.rows, lvl.nx, lvl.stride, lvl.plane());
        let (p, code) = (&self.p32, &lvl.code);
        blocks(&mut lvl.b, s, rows.count, &mut self.partials, f64::max, |r, br| {
            if !rows.interior(r) {
                return 0.0;
            }
            let [c, xm, xp, ym, yp, zm, zp] = star(p, r, nx, s, pl);
            let d = interior(code, r, nx, s);
            let br = &mut br[1..=nx];
            for i in 0..nx {
                let w = |v: &[f32]| f64::from(v[i]);
                let nb = ((w(xm) + w(xp)) + (w(ym) + w(yp))) + (w(zm) + w(zp));
                let ap = f64::from(d[i].min(1)) * (f64::from(d[i]) * w(c) - nb);
                br[i] = (f64::from(br[i]) - alpha * ap) as f32;
            }
            f64::from(max_abs32(br))
        })
    }

    /// The true residual `r = b - A x` (in `f64`, from the `f64` `x`) into `levels[0].b`,
    /// narrowed; returns `max |r|` (of the `f64` values).
    fn true_residual3(&mut self, b: &[f64], x: &[f64]) -> f64 {
        let lvl = &mut self.levels[0];
        let (rows, nx, s, pl) = (lvl.rows, lvl.nx, lvl.stride, lvl.plane());
        let code = &lvl.code;
        blocks(&mut lvl.b, s, rows.count, &mut self.partials, f64::max, |r, row| {
            if !rows.interior(r) {
                return 0.0;
            }
            let mut max = 0.0;
            let mut first = 0;
            while first < nx {
                let n = (2 * TILE).min(nx - first);
                let base = r * s + 1 + first;
                let span = |o: usize| &x[o..o + n];
                let (c, xm, xp, ym, yp) =
                    (span(base), span(base - 1), span(base + 1), span(base - s), span(base + s));
                let (zm, zp) = (span(base - pl), span(base + pl));
                let (d, bb) = (&code[base..base + n], &b[base..base + n]);
                let mut res = [0.0f64; 2 * TILE];
                for i in 0..n {
                    let lap = f64::from(d[i]) * c[i] - neighbours!(xm, xp, ym, yp, zm, zp, i);
                    res[i] = f64::from(d[i].min(1)) * (bb[i] - lap);
                }
                for (o, &v) in row[1 + first..1 + first + n].iter_mut().zip(&res[..n]) {
                    *o = v as f32;
                }
                max = f64::max(max, max_abs_row(&res[..n]));
                first += n;
            }
            max
        })
    }

    /// `x += alpha p`.
    fn add_direction3(&self, x: &mut [f64], alpha: f64) {
        let lvl = &self.levels[0];
        let (rows, s, p) = (lvl.rows, lvl.stride, &self.p32);
        for_rows(x, s, rows.count, |j, row| {
            if rows.interior(j) {
                for (x, &p) in row[1..s - 1].iter_mut().zip(&p[j * s + 1..(j + 1) * s - 1]) {
                    *x += alpha * f64::from(p);
                }
            }
        });
    }

    /// `x += alpha p`, then `p = z + beta p` (rounded to `f32`), in one pass.
    fn advance3(&mut self, x: &mut [f64], alpha: f64, beta: f64) {
        let lvl = &self.levels[0];
        let (rows, s, z) = (lvl.rows, lvl.stride, &lvl.x);
        blocks2(
            x,
            &mut self.p32,
            s,
            rows.count,
            &mut self.partials,
            |a, b| a + b,
            |j, xr, pr| {
                if rows.interior(j) {
                    let zr = &z[j * s..(j + 1) * s];
                    for i in 1..s - 1 {
                        xr[i] += alpha * f64::from(pr[i]);
                        pr[i] = (f64::from(zr[i]) + beta * f64::from(pr[i])) as f32;
                    }
                }
                0.0
            },
        );
    }

    /// MGPCG on a 3D problem (see [`Mgpcg`]): CG in mixed precision, whose residual lives
    /// in `f32` beside the `f64` `x`, checked against the true residual before it stops.
    ///
    /// Each update rounds every residual value once, by at most `2^-24` of the largest, and
    /// `x` follows the same `A p` exactly, so the true residual `b - A x` differs from the
    /// recursive one by at most `drift = 2^-24` times the sum of the maxima so far. A run
    /// stops once `max |r| + drift` meets the tolerance, or once `max |r|` is within a
    /// factor [`DRIFT_FACTOR`] of the drift (the recursion then no longer says much); the
    /// true residual, formed in `f64`, decides, and if it exceeds the tolerance (which
    /// only happens for tolerances near the drift, below about `1e-7`) CG restarts from it.
    pub(super) fn solve3(
        &mut self,
        b_max: f64,
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iters: usize,
    ) -> SolveStats {
        if b_max == 0.0 {
            x.fill(0.0);
            return SolveStats { iterations: 0, relative_residual: 0.0, converged: true };
        }
        let mut rel = self.true_residual3(b, x) / b_max;
        let mut iterations = 0;
        while rel > tol {
            if iterations == max_iters {
                return SolveStats { iterations, relative_residual: rel, converged: false };
            }
            let mut drift = 0.0;
            let mut rz = self.precondition(&[]);
            self.start_direction3();
            loop {
                iterations += 1;
                let pq = self.p_dot_ap3();
                if !(pq > 0.0 && rz.is_finite()) {
                    return SolveStats { iterations, relative_residual: rel, converged: false };
                }
                let alpha = rz / pq;
                let estimate = self.update_residual3(alpha) / b_max;
                drift += F32_ROUNDING * estimate;
                if estimate + drift <= tol || estimate <= DRIFT_FACTOR * drift || iterations == max_iters {
                    self.add_direction3(x, alpha);
                    break;
                }
                let rz_new = self.precondition(&[]);
                let beta = rz_new / rz;
                rz = rz_new;
                self.advance3(x, alpha, beta);
            }
            rel = self.true_residual3(b, x) / b_max;
        }
        SolveStats { iterations, relative_residual: rel, converged: true }
    }
}

/// The largest relative rounding error of an `f32` value, `2^-24`.
const F32_ROUNDING: f64 = 1.0 / (1u64 << 24) as f64;

/// A run of 3D CG whose recursive residual falls within this factor of its drift bound
/// restarts from the true residual rather than chase a residual the recursion can no
/// longer vouch for.
const DRIFT_FACTOR: f64 = 4.0;

/// Largest `|x|` of an `f32` slice (0 for an empty one), in eight lanes (max is exact).
#[inline]
fn max_abs32(a: &[f32]) -> f32 {
    let mut m = [0.0f32; 8];
    let chunks = a.chunks_exact(8);
    let tail = chunks.remainder();
    for c in chunks {
        for k in 0..8 {
            let x = c[k].abs();
            m[k] = if x > m[k] { x } else { m[k] };
        }
    }
    let lanes = m.iter().fold(0.0f32, |acc, &x| if x > acc { x } else { acc });
    tail.iter().fold(lanes, |acc, &x| if x.abs() > acc { x.abs() } else { acc })
}

/// `sum a_i b_i` in `f64` (each product exact) in the order of [`crate::par::dot_row`]: four
/// interleaved partial sums combined pairwise, then the tail in order.
#[inline(always)]
fn dot32(a: &[f32], b: &[f32]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ta, tb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += f64::from(x[k]) * f64::from(y[k]);
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ta.iter().zip(tb) {
        s += f64::from(*x) * f64::from(*y);
    }
    s
}
