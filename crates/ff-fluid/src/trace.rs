//! Semi-Lagrangian advection with one back-trace per cell, shared by every field.
//!
//! [`Substepping::Trace`](crate::Substepping::Trace) advects `u`, `v` (`w`) and `T` over
//! the whole step in one pass: each cell centre is traced back once, in as many RK2 pieces
//! as the trace's length needs ([`crate::FluidConfig::trace_length`]), through the
//! velocity averaged to the cell centres (one trilinear read of a 2- or 3-vector per
//! velocity sample, instead of one per face lattice). The trace gives each centre's foot
//! as a displacement; the foot of a face is its position plus the mean displacement of the
//! two centres beside it (the one centre beside a face on the edge of the box), which is
//! the displacement map's linear interpolant there. Each field is then read once, at the
//! foot of each of its values.
//!
//! Per cell and step that is `2 n - 1` vector reads for an `n`-piece trace plus one
//! scalar read per field: a quarter of the reads of a separate RK2 trace per lattice
//! (three reads per point and field) and a fraction of the work of splitting the whole
//! step into CFL substeps.
//!
//! Every value is computed from inputs that nothing else in the pass writes, sixteen
//! points at a time through [`Sampler::sample_lanes`] / [`Sampler::sample3_lanes`] (the
//! last block of a row repeats its last point), so the bits do not depend on the thread
//! count.

use ff_grid::sample::{LANES, Lanes, Sampler};
use ff_grid::{Field, GridShape, Lattice, MacGrid, Real};

use crate::advect::{field_rows, field_rows2};
use crate::par::{for_slabs, for_slabs3};

/// The shared trace's scratch: the centre velocity and each centre's foot displacement, in
/// cells (the `z` fields only in 3D).
#[derive(Debug, Clone)]
pub(crate) struct TraceScratch {
    cu: Field,
    cv: Field,
    cw: Option<Field>,
    dx: Field,
    dy: Field,
    dz: Option<Field>,
}

impl TraceScratch {
    pub(crate) fn new(shape: GridShape) -> Self {
        let f = || Field::zeros(shape, Lattice::Centre);
        let z = shape.is_3d();
        Self { cu: f(), cv: f(), cw: z.then(f), dx: f(), dy: f(), dz: z.then(f) }
    }

    /// Bytes of its fields.
    pub(crate) fn bytes(&self) -> u64 {
        let n = self.cu.as_slice().len() as u64 * std::mem::size_of::<Real>() as u64;
        n * if self.cw.is_some() { 6 } else { 4 }
    }
}

/// Positions of a block of up to [`LANES`] points `first..first + count` along x (the rest
/// repeat the last point): `x = i + ox`.
#[inline(always)]
fn xs(first: usize, count: usize, ox: Real) -> Lanes {
    let mut x = [0.0; LANES];
    for (k, v) in x.iter_mut().enumerate() {
        *v = (first + k.min(count - 1)) as Real + ox;
    }
    x
}

/// `src[base + i]` for the block's points `i0 + k` (the last point repeated past `count`).
#[inline(always)]
fn load(src: &[Real], base: usize, count: usize) -> Lanes {
    let mut out = [0.0; LANES];
    if count == LANES {
        out.copy_from_slice(&src[base..base + LANES]);
    } else {
        for (k, o) in out.iter_mut().enumerate() {
            *o = src[base + k.min(count - 1)];
        }
    }
    out
}

/// For the block of face points `i0..i0 + count` along a row of `n` centres starting at
/// `base`, the mean of `src` at the centres on either side (`i - 1` and `i`, clamped to the
/// row): the displacement of each face.
#[inline(always)]
fn faces(src: &[Real], base: usize, i0: usize, count: usize, n: usize) -> Lanes {
    let mut out = [0.0; LANES];
    if count == LANES && i0 >= 1 && i0 + LANES <= n {
        let (l, r) = (&src[base + i0 - 1..base + i0 - 1 + LANES], &src[base + i0..base + i0 + LANES]);
        for k in 0..LANES {
            out[k] = 0.5 * (l[k] + r[k]);
        }
    } else {
        for (k, o) in out.iter_mut().enumerate() {
            let i = i0 + k.min(count - 1);
            *o = 0.5 * (src[base + i.saturating_sub(1)] + src[base + i.min(n - 1)]);
        }
    }
    out
}

/// The mean of `src` over the same block of two rows starting at `a` and `b`.
#[inline(always)]
fn between(src: &[Real], a: usize, b: usize, count: usize) -> Lanes {
    let (x, y) = (load(src, a, count), load(src, b, count));
    let mut out = [0.0; LANES];
    for k in 0..LANES {
        out[k] = 0.5 * (x[k] + y[k]);
    }
    out
}

/// Pieces of a trace: cells moved per unit of velocity per piece, and the count.
#[derive(Debug, Clone, Copy)]
struct Pieces {
    c: Real,
    n: usize,
}

/// Advects `vel` into `next` and `temp` into `temp_next` (with `post` applied to each new
/// temperature) over `dt`, the trace in `pieces` RK2 pieces.
pub(crate) fn advect(
    vel: &MacGrid,
    next: &mut MacGrid,
    temp: &Field,
    temp_next: &mut Field,
    s: &mut TraceScratch,
    (dt, pieces): (Real, usize),
    post: impl Fn(Real) -> Real + Sync + Send,
) {
    let shape = *temp.shape();
    let n = pieces.max(1);
    let p = Pieces { c: dt * shape.inv_h() / n as Real, n };
    if shape.is_3d() {
        advect3(vel, next, temp, temp_next, s, p, &post);
    } else {
        advect2(vel, next, temp, temp_next, s, p, &post);
    }
}

fn advect2(
    vel: &MacGrid,
    next: &mut MacGrid,
    temp: &Field,
    temp_next: &mut Field,
    s: &mut TraceScratch,
    p: Pieces,
    post: &(impl Fn(Real) -> Real + Sync + Send),
) {
    let shape = *temp.shape();
    let (nx, ny) = (shape.nx(), shape.ny());
    let (u, v) = (vel.u.as_slice(), vel.v.as_slice());
    let wu = nx + 1;
    // The velocity at the centres: the mean of the two faces along each axis.
    field_rows2(&mut s.cu, &mut s.cv, |j, cu, cv| {
        let (ur, v0, v1) =
            (&u[j * wu..(j + 1) * wu], &v[j * nx..(j + 1) * nx], &v[(j + 1) * nx..(j + 2) * nx]);
        for i in 0..nx {
            cu[i] = 0.5 * (ur[i] + ur[i + 1]);
            cv[i] = 0.5 * (v0[i] + v1[i]);
        }
    });
    // The trace from every centre.
    {
        let (su, sv) = (Sampler::new(&s.cu), Sampler::new(&s.cv));
        let (cu, cv) = (s.cu.as_slice(), s.cv.as_slice());
        field_rows2(&mut s.dx, &mut s.dy, |j, dx, dy| {
            let y0 = j as Real + 0.5;
            for i0 in (0..nx).step_by(LANES) {
                let count = LANES.min(nx - i0);
                let x0 = xs(i0, count, 0.5);
                let (mut x, mut y) = (x0, [y0; LANES]);
                let (mut pu, mut pv) = (load(cu, j * nx + i0, count), load(cv, j * nx + i0, count));
                for piece in 0..p.n {
                    let (mut mx, mut my) = ([0.0; LANES], [0.0; LANES]);
                    for k in 0..LANES {
                        mx[k] = x[k] - 0.5 * p.c * pu[k];
                        my[k] = y[k] - 0.5 * p.c * pv[k];
                    }
                    let (mu, mv) = (su.sample_lanes(&mx, &my), sv.sample_lanes(&mx, &my));
                    for k in 0..LANES {
                        x[k] -= p.c * mu[k];
                        y[k] -= p.c * mv[k];
                    }
                    if piece + 1 < p.n {
                        (pu, pv) = (su.sample_lanes(&x, &y), sv.sample_lanes(&x, &y));
                    }
                }
                for k in 0..count {
                    dx[i0 + k] = x[k] - x0[k];
                    dy[i0 + k] = y[k] - y0;
                }
            }
        });
    }
    let (dx, dy) = (s.dx.as_slice(), s.dy.as_slice());
    // Each field at the feet of its values: a centre's own displacement, a face's the mean
    // of the two centres beside it.
    at_feet2(temp, temp_next, (0.5, 0.5), post, |j, i0, count| {
        (load(dx, j * nx + i0, count), load(dy, j * nx + i0, count))
    });
    at_feet2(&vel.u, &mut next.u, (0.0, 0.5), &|v| v, |j, i0, count| {
        (faces(dx, j * nx, i0, count, nx), faces(dy, j * nx, i0, count, nx))
    });
    at_feet2(&vel.v, &mut next.v, (0.5, 0.0), &|v| v, |j, i0, count| {
        let (a, b) = (j.saturating_sub(1) * nx + i0, j.min(ny - 1) * nx + i0);
        (between(dx, a, b, count), between(dy, a, b, count))
    });
}

/// `out = post(src(p + d))` at every point `p = (i + ox, j + oy)` of `out`'s lattice (the
/// same as `src`'s), the displacements `d` of each block of points `i0..i0 + count` of row
/// `j` given by `feet(j, i0, count)`.
fn at_feet2(
    src: &Field,
    out: &mut Field,
    (ox, oy): (Real, Real),
    post: &(impl Fn(Real) -> Real + Sync + Send),
    feet: impl Fn(usize, usize, usize) -> (Lanes, Lanes) + Sync + Send,
) {
    let sampler = Sampler::new(src);
    let w = out.width();
    field_rows(out, |j, row| {
        let y0 = j as Real + oy;
        for i0 in (0..w).step_by(LANES) {
            let count = LANES.min(w - i0);
            let (mut x, mut y) = (xs(i0, count, ox), [0.0; LANES]);
            let (fx, fy) = feet(j, i0, count);
            for k in 0..LANES {
                x[k] += fx[k];
                y[k] = y0 + fy[k];
            }
            let v = sampler.sample_lanes(&x, &y);
            for (o, &v) in row[i0..i0 + count].iter_mut().zip(&v) {
                *o = post(v);
            }
        }
    });
}

fn advect3(
    vel: &MacGrid,
    next: &mut MacGrid,
    temp: &Field,
    temp_next: &mut Field,
    s: &mut TraceScratch,
    p: Pieces,
    post: &(impl Fn(Real) -> Real + Sync + Send),
) {
    let shape = *temp.shape();
    let (nx, ny, nz) = (shape.nx(), shape.ny(), shape.nz());
    let (u, v, w) = (vel.u.as_slice(), vel.v.as_slice(), vel.w.as_slice());
    let (wu, pu, pv) = (nx + 1, (nx + 1) * ny, nx * (ny + 1));
    let pc = nx * ny;
    let (cw, dz) = (s.cw.as_mut().expect("3D scratch"), s.dz.as_mut().expect("3D scratch"));
    // The velocity at the centres.
    for_slabs3(s.cu.as_mut_slice(), s.cv.as_mut_slice(), cw.as_mut_slice(), pc, |k, cu, cv, cw| {
        for j in 0..ny {
            let ur = &u[k * pu + j * wu..k * pu + (j + 1) * wu];
            let (v0, v1) = (&v[k * pv + j * nx..][..nx], &v[k * pv + (j + 1) * nx..][..nx]);
            let (w0, w1) = (&w[k * pc + j * nx..][..nx], &w[(k + 1) * pc + j * nx..][..nx]);
            let o = j * nx;
            for i in 0..nx {
                cu[o + i] = 0.5 * (ur[i] + ur[i + 1]);
                cv[o + i] = 0.5 * (v0[i] + v1[i]);
                cw[o + i] = 0.5 * (w0[i] + w1[i]);
            }
        }
    });
    // The trace from every centre.
    {
        let cwf = s.cw.as_ref().expect("3D scratch");
        let (su, sv, sw) = (Sampler::new(&s.cu), Sampler::new(&s.cv), Sampler::new(cwf));
        let (cu, cv, cwv) = (s.cu.as_slice(), s.cv.as_slice(), cwf.as_slice());
        for_slabs3(s.dx.as_mut_slice(), s.dy.as_mut_slice(), dz.as_mut_slice(), pc, |k, dx, dy, dz| {
            let z0 = k as Real + 0.5;
            for j in 0..ny {
                let y0 = j as Real + 0.5;
                for i0 in (0..nx).step_by(LANES) {
                    let count = LANES.min(nx - i0);
                    let x0 = xs(i0, count, 0.5);
                    let (mut x, mut y, mut z) = (x0, [y0; LANES], [z0; LANES]);
                    let c = k * pc + j * nx + i0;
                    let (mut qu, mut qv, mut qw) =
                        (load(cu, c, count), load(cv, c, count), load(cwv, c, count));
                    for piece in 0..p.n {
                        let (mut mx, mut my, mut mz) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
                        for l in 0..LANES {
                            mx[l] = x[l] - 0.5 * p.c * qu[l];
                            my[l] = y[l] - 0.5 * p.c * qv[l];
                            mz[l] = z[l] - 0.5 * p.c * qw[l];
                        }
                        let mu = su.sample3_lanes(&mx, &my, &mz);
                        let mv = sv.sample3_lanes(&mx, &my, &mz);
                        let mw = sw.sample3_lanes(&mx, &my, &mz);
                        for l in 0..LANES {
                            x[l] -= p.c * mu[l];
                            y[l] -= p.c * mv[l];
                            z[l] -= p.c * mw[l];
                        }
                        if piece + 1 < p.n {
                            qu = su.sample3_lanes(&x, &y, &z);
                            qv = sv.sample3_lanes(&x, &y, &z);
                            qw = sw.sample3_lanes(&x, &y, &z);
                        }
                    }
                    let o = j * nx + i0;
                    for l in 0..count {
                        dx[o + l] = x[l] - x0[l];
                        dy[o + l] = y[l] - y0;
                        dz[o + l] = z[l] - z0;
                    }
                }
            }
        });
    }
    let (dx, dy, dz) = (s.dx.as_slice(), s.dy.as_slice(), s.dz.as_ref().expect("3D scratch").as_slice());
    // Each field at the feet of its values: a centre's own displacement, a face's the mean
    // of the two centres beside it.
    let between3 = |a: usize, b: usize, count: usize| {
        (between(dx, a, b, count), between(dy, a, b, count), between(dz, a, b, count))
    };
    at_feet3(temp, temp_next, (0.5, 0.5, 0.5), post, |k, j, i0, count| {
        let c = k * pc + j * nx + i0;
        (load(dx, c, count), load(dy, c, count), load(dz, c, count))
    });
    at_feet3(&vel.u, &mut next.u, (0.0, 0.5, 0.5), &|v| v, |k, j, i0, count| {
        let base = k * pc + j * nx;
        (faces(dx, base, i0, count, nx), faces(dy, base, i0, count, nx), faces(dz, base, i0, count, nx))
    });
    at_feet3(&vel.v, &mut next.v, (0.5, 0.0, 0.5), &|v| v, |k, j, i0, count| {
        between3(k * pc + j.saturating_sub(1) * nx + i0, k * pc + j.min(ny - 1) * nx + i0, count)
    });
    at_feet3(&vel.w, &mut next.w, (0.5, 0.5, 0.0), &|v| v, |k, j, i0, count| {
        between3(k.saturating_sub(1) * pc + j * nx + i0, k.min(nz - 1) * pc + j * nx + i0, count)
    });
}

/// [`at_feet2`] in 3D: `out = post(src(p + d))` at every point `p = (i + ox, j + oy, k +
/// oz)`, the displacements of each block given by `feet(k, j, i0, count)`; z slabs in
/// parallel.
fn at_feet3(
    src: &Field,
    out: &mut Field,
    (ox, oy, oz): (Real, Real, Real),
    post: &(impl Fn(Real) -> Real + Sync + Send),
    feet: impl Fn(usize, usize, usize, usize) -> (Lanes, Lanes, Lanes) + Sync + Send,
) {
    let sampler = Sampler::new(src);
    let (w, h) = (out.width(), out.height());
    for_slabs(out.as_mut_slice(), w * h, |k, slab| {
        let z0 = k as Real + oz;
        for j in 0..h {
            let y0 = j as Real + oy;
            for i0 in (0..w).step_by(LANES) {
                let count = LANES.min(w - i0);
                let (mut x, mut y, mut z) = (xs(i0, count, ox), [0.0; LANES], [0.0; LANES]);
                let (fx, fy, fz) = feet(k, j, i0, count);
                for l in 0..LANES {
                    x[l] += fx[l];
                    y[l] = y0 + fy[l];
                    z[l] = z0 + fz[l];
                }
                let v = sampler.sample3_lanes(&x, &y, &z);
                for (o, &v) in slab[j * w + i0..j * w + i0 + count].iter_mut().zip(&v) {
                    *o = post(v);
                }
            }
        }
    });
}
