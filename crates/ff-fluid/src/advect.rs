//! Semi-Lagrangian and MacCormack advection by a MAC velocity.
//!
//! The kernels work in *cell units* (a position divided by `h`), so a lattice point is
//! `(i + ox, j + oy)` exactly and a back-trace moves by `dt / h` times the velocity. The
//! RK2 (midpoint) back-trace needs the velocity at the lattice point itself, which on a MAC
//! grid is an average of two or four stored faces (the bilinear interpolant there), and two
//! general bilinear samples afterwards: the velocity at the midpoint and the advected field
//! at the foot of the trace. Every sample clamps to the edge of its lattice as
//! [`ff_grid::Field::sample`] does (NaN reads as the left or bottom edge), so no index is
//! ever out of range.
//!
//! A 3D grid runs the same scheme with a third axis (the `*3` kernels): the velocity at a
//! lattice point is the mean of the two or four faces around it of each component, the
//! midpoint and foot samples are trilinear ([`Sampler::sample3_lanes`]), and the work
//! splits over z slabs.

use ff_grid::sample::{LANES, Lanes, Sampler};
use ff_grid::{Field, Lattice, MacGrid, Real};
#[cfg(feature = "parallel")]
use rayon::prelude::*;

use crate::par::{for_slabs, par_branch, parallel};

/// Calls `f(j, row)` for every row of a field, in parallel for large fields.
pub(crate) fn field_rows(field: &mut Field, f: impl Fn(usize, &mut [Real]) + Sync + Send) {
    let w = field.width();
    let data = field.as_mut_slice();
    if !parallel(data.len()) {
        data.chunks_mut(w).enumerate().for_each(|(j, row)| f(j, row));
    } else {
        par_branch!(data.par_chunks_mut(w).enumerate().with_min_len(4).for_each(|(j, row)| f(j, row)));
    }
}

/// Calls `f(j, row_a, row_b)` for every row of two fields of the same lattice, in parallel
/// for large fields.
pub(crate) fn field_rows2(
    a: &mut Field,
    b: &mut Field,
    f: impl Fn(usize, &mut [Real], &mut [Real]) + Sync + Send,
) {
    assert_eq!(a.width(), b.width(), "field_rows2 over different lattices");
    let w = a.width();
    let (da, db) = (a.as_mut_slice(), b.as_mut_slice());
    if !parallel(da.len()) {
        da.chunks_mut(w).zip(db.chunks_mut(w)).enumerate().for_each(|(j, (ra, rb))| f(j, ra, rb));
    } else {
        par_branch!(
            da.par_chunks_mut(w)
                .zip(db.par_chunks_mut(w))
                .enumerate()
                .with_min_len(4)
                .for_each(|(j, (ra, rb))| f(j, ra, rb))
        );
    }
}

/// The advecting velocity: `u` on x faces, `v` on y faces.
#[derive(Clone, Copy)]
struct Velocity<'a> {
    u: Sampler<'a>,
    v: Sampler<'a>,
    nx: usize,
    ny: usize,
}

impl<'a> Velocity<'a> {
    fn new(vel: &'a MacGrid) -> Self {
        Self { u: Sampler::new(&vel.u), v: Sampler::new(&vel.v), nx: vel.shape().nx(), ny: vel.shape().ny() }
    }

    /// Velocity at cell-unit position `(x, y)`.
    #[inline(always)]
    fn sample(&self, x: Real, y: Real) -> (Real, Real) {
        (self.u.sample(x, y), self.v.sample(x, y))
    }

    /// Follows the RK2 back-trace from cell-unit point `(x, y)`, whose velocity is
    /// `(u1, v1)`, over `c` cells per unit of velocity: the foot of the trace.
    #[inline(always)]
    fn trace(&self, x: Real, y: Real, u1: Real, v1: Real, c: Real) -> (Real, Real) {
        let half = 0.5 * c;
        let (u2, v2) = self.sample(x - half * u1, y - half * v1);
        (x - c * u2, y - c * v2)
    }

    /// [`Velocity::trace`] for the [`LANES`] points `(x0 + k, y)`, `k < LANES`, whose
    /// velocities are `(u1[k], v1[k])`: the same arithmetic, so the same bits.
    #[inline(always)]
    fn trace_lanes(&self, x0: Real, y: Real, u1: &Lanes, v1: &Lanes, c: Real) -> (Lanes, Lanes) {
        let half = 0.5 * c;
        let (mut x, mut mx, mut my) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
        for k in 0..LANES {
            x[k] = x0 + k as Real;
            mx[k] = x[k] - half * u1[k];
            my[k] = y - half * v1[k];
        }
        let (u2, v2) = (self.u.sample_lanes(&mx, &my), self.v.sample_lanes(&mx, &my));
        let (mut px, mut py) = ([0.0; LANES], [0.0; LANES]);
        for k in 0..LANES {
            px[k] = x[k] - c * u2[k];
            py[k] = y - c * v2[k];
        }
        (px, py)
    }

    /// The velocity at [`LANES`] lattice points `i0..i0 + LANES` of row `j` of lattice `L`
    /// (interior points only for [`LATTICE_FACE_X`]: `1 <= i0`, `i0 + LANES <= nx`).
    #[inline(always)]
    fn at_lanes<const L: u8>(&self, j: usize, i0: usize) -> (Lanes, Lanes) {
        let (nx, ny) = (self.nx, self.ny);
        let (u, v) = (self.u.data(), self.v.data());
        let wu = nx + 1;
        let (mut u1, mut v1) = ([0.0; LANES], [0.0; LANES]);
        match L {
            LATTICE_CENTRE => {
                let ur = &u[j * wu + i0..j * wu + i0 + LANES + 1];
                let v0 = &v[j * nx + i0..j * nx + i0 + LANES];
                let vp = &v[(j + 1) * nx + i0..(j + 1) * nx + i0 + LANES];
                for k in 0..LANES {
                    u1[k] = 0.5 * (ur[k] + ur[k + 1]);
                    v1[k] = 0.5 * (v0[k] + vp[k]);
                }
            }
            LATTICE_FACE_X => {
                let ur = &u[j * wu + i0..j * wu + i0 + LANES];
                let v0 = &v[j * nx + i0 - 1..j * nx + i0 + LANES];
                let vp = &v[(j + 1) * nx + i0 - 1..(j + 1) * nx + i0 + LANES];
                for k in 0..LANES {
                    u1[k] = ur[k];
                    v1[k] = 0.25 * ((v0[k] + v0[k + 1]) + (vp[k] + vp[k + 1]));
                }
            }
            _ => {
                let (jd, ju) = (j.saturating_sub(1), j.min(ny - 1));
                let u0 = &u[jd * wu + i0..jd * wu + i0 + LANES + 1];
                let up = &u[ju * wu + i0..ju * wu + i0 + LANES + 1];
                let vr = &v[j * nx + i0..j * nx + i0 + LANES];
                for k in 0..LANES {
                    u1[k] = 0.25 * ((u0[k] + u0[k + 1]) + (up[k] + up[k + 1]));
                    v1[k] = vr[k];
                }
            }
        }
        (u1, v1)
    }

    /// Calls `out(i, x, y)` with the foot `(x, y)` of the back-trace from every lattice
    /// point `i` of row `j` of lattice `L` (one of the `LATTICE_*` constants), except the
    /// points in `skip`.
    ///
    /// The velocity at a lattice point is the exact bilinear value there: a stored face, or
    /// the mean of the two or four faces around the point (edge columns and rows clamp as
    /// the sampler does).
    #[inline(always)]
    fn trace_row<const L: u8>(
        &self,
        j: usize,
        c: Real,
        skip: std::ops::Range<usize>,
        mut out: impl FnMut(usize, Real, Real),
    ) {
        let (nx, ny) = (self.nx, self.ny);
        let (u, v) = (self.u.data(), self.v.data());
        let wu = nx + 1;
        match L {
            LATTICE_CENTRE => {
                let y = j as Real + 0.5;
                let ur = &u[j * wu..(j + 1) * wu];
                let (v0, v1) = (&v[j * nx..(j + 1) * nx], &v[(j + 1) * nx..(j + 2) * nx]);
                for (i, ((uu, vd), vu)) in ur.windows(2).zip(v0).zip(v1).enumerate() {
                    if skip.contains(&i) {
                        continue;
                    }
                    let x = i as Real + 0.5;
                    let (px, py) = self.trace(x, y, 0.5 * (uu[0] + uu[1]), 0.5 * (vd + vu), c);
                    out(i, px, py);
                }
            }
            LATTICE_FACE_X => {
                let y = j as Real + 0.5;
                let ur = &u[j * wu..(j + 1) * wu];
                let (v0, v1) = (&v[j * nx..(j + 1) * nx], &v[(j + 1) * nx..(j + 2) * nx]);
                for (i, &uu) in ur.iter().enumerate() {
                    if skip.contains(&i) {
                        continue;
                    }
                    // Columns `i - 1` and `i` of `v`, clamped: at the walls both are the
                    // edge column and the mean is exactly that column's.
                    let (il, ir) = (i.saturating_sub(1), i.min(nx - 1));
                    let vv = 0.25 * ((v0[il] + v0[ir]) + (v1[il] + v1[ir]));
                    let (px, py) = self.trace(i as Real, y, uu, vv, c);
                    out(i, px, py);
                }
            }
            LATTICE_FACE_Y => {
                let y = j as Real;
                let vr = &v[j * nx..(j + 1) * nx];
                // Rows `j - 1` and `j` of `u`, clamped (the same row twice at the edges).
                let (jd, ju) = (j.saturating_sub(1), j.min(ny - 1));
                let (u0, u1) = (&u[jd * wu..(jd + 1) * wu], &u[ju * wu..(ju + 1) * wu]);
                for (i, ((a, b), &vv)) in u0.windows(2).zip(u1.windows(2)).zip(vr).enumerate() {
                    if skip.contains(&i) {
                        continue;
                    }
                    let uu = 0.25 * ((a[0] + a[1]) + (b[0] + b[1]));
                    let (px, py) = self.trace(i as Real + 0.5, y, uu, vv, c);
                    out(i, px, py);
                }
            }
            _ => {
                let y = j as Real;
                for i in (0..=nx).filter(|i| !skip.contains(i)) {
                    let x = i as Real;
                    let (u1, v1) = self.sample(x, y);
                    let (px, py) = self.trace(x, y, u1, v1, c);
                    out(i, px, py);
                }
            }
        }
    }
}

const LATTICE_CENTRE: u8 = 0;
const LATTICE_FACE_X: u8 = 1;
const LATTICE_FACE_Y: u8 = 2;
const LATTICE_NODE: u8 = 3;
const LATTICE_FACE_Z: u8 = 4;

/// Calls `kernel::<L>()` with `L` the `LATTICE_*` constant of `lattice`, so that each
/// lattice gets its own specialised loop.
macro_rules! by_lattice {
    ($lattice:expr, $kernel:ident ( $($arg:expr),* )) => {
        match $lattice {
            Lattice::Centre => $kernel::<LATTICE_CENTRE>($($arg),*),
            Lattice::FaceX => $kernel::<LATTICE_FACE_X>($($arg),*),
            Lattice::FaceY => $kernel::<LATTICE_FACE_Y>($($arg),*),
            Lattice::Node => $kernel::<LATTICE_NODE>($($arg),*),
            // The z faces of a 2D grid hold no values: nothing to advect.
            Lattice::FaceZ => {}
        }
    };
}

/// Calls `kernel::<L>()` for the lattice of a 3D field.
macro_rules! by_lattice3 {
    ($lattice:expr, $kernel:ident ( $($arg:expr),* )) => {
        match $lattice {
            Lattice::Centre => $kernel::<LATTICE_CENTRE>($($arg),*),
            Lattice::FaceX => $kernel::<LATTICE_FACE_X>($($arg),*),
            Lattice::FaceY => $kernel::<LATTICE_FACE_Y>($($arg),*),
            Lattice::FaceZ => $kernel::<LATTICE_FACE_Z>($($arg),*),
            Lattice::Node => $kernel::<LATTICE_NODE>($($arg),*),
        }
    };
}

/// `out(x) = post(src(trace_back(x)))` at every lattice point of `out` (same lattice as
/// `src`), with the RK2 back-trace over `dt` seconds.
pub(crate) fn semi_lagrangian_with(
    vel: &MacGrid,
    src: &Field,
    out: &mut Field,
    dt: Real,
    post: impl Fn(Real) -> Real + Sync + Send,
) {
    if src.shape().is_3d() {
        by_lattice3!(src.lattice(), sl_kernel3(vel, src, out, dt, &post));
    } else {
        by_lattice!(src.lattice(), sl_kernel(vel, src, out, dt, &post));
    }
}

fn sl_kernel<const L: u8>(
    vel: &MacGrid,
    src: &Field,
    out: &mut Field,
    dt: Real,
    post: &(impl Fn(Real) -> Real + Sync + Send),
) {
    let velocity = Velocity::new(vel);
    let grid = Sampler::new(src);
    // Cells moved per unit of velocity.
    let c = dt * src.shape().inv_h();
    let nx = velocity.nx;
    field_rows(out, |j, row| {
        // Whole blocks of lattice points through the blocked kernels, the rest (and the
        // wall columns of `u`, whose velocity clamps) one by one, with the same arithmetic.
        let (ox, oy) = match L {
            LATTICE_CENTRE => (0.5, 0.5),
            LATTICE_FACE_X => (0.0, 0.5),
            LATTICE_FACE_Y => (0.5, 0.0),
            _ => (0.0, 0.0),
        };
        let y = j as Real + oy;
        let (first, end) = match L {
            LATTICE_CENTRE | LATTICE_FACE_Y => (0, nx),
            _ => (1, nx),
        };
        let lanes =
            L != LATTICE_NODE && grid.lanes_apply() && velocity.u.lanes_apply() && velocity.v.lanes_apply();
        let blocked = if lanes { (end - first) / LANES * LANES } else { 0 };
        for i0 in (first..first + blocked).step_by(LANES) {
            let (u1, v1) = velocity.at_lanes::<L>(j, i0);
            let (px, py) = velocity.trace_lanes(i0 as Real + ox, y, &u1, &v1, c);
            let s = grid.sample_lanes(&px, &py);
            for (o, &v) in row[i0..i0 + LANES].iter_mut().zip(&s) {
                *o = post(v);
            }
        }
        velocity.trace_row::<L>(j, c, first..first + blocked, |i, x, y| row[i] = post(grid.sample(x, y)));
    });
}

/// `out(x) = src(trace_back(x))` at every lattice point of `out` (same lattice as `src`).
pub(crate) fn semi_lagrangian(vel: &MacGrid, src: &Field, out: &mut Field, dt: Real) {
    semi_lagrangian_with(vel, src, out, dt, |s| s);
}

/// MacCormack: `fwd = SL(src, dt)`, `back = SL(fwd, -dt)`,
/// `out = fwd + (src - back) / 2`, clamped to the range of the four values of `src` that
/// the forward sample blended (so no new extrema appear).
pub(crate) fn maccormack(
    vel: &MacGrid,
    src: &Field,
    out: &mut Field,
    fwd: &mut Field,
    back: &mut Field,
    dt: Real,
) {
    semi_lagrangian(vel, src, fwd, dt);
    semi_lagrangian(vel, fwd, back, -dt);
    if src.shape().is_3d() {
        by_lattice3!(src.lattice(), maccormack_kernel3(vel, src, out, fwd, back, dt));
    } else {
        by_lattice!(src.lattice(), maccormack_kernel(vel, src, out, fwd, back, dt));
    }
}

fn maccormack_kernel<const L: u8>(
    vel: &MacGrid,
    src: &Field,
    out: &mut Field,
    fwd: &Field,
    back: &Field,
    dt: Real,
) {
    let velocity = Velocity::new(vel);
    let grid = Sampler::new(src);
    let c = dt * src.shape().inv_h();
    let w = src.width();
    let (s, f, b) = (src.as_slice(), fwd.as_slice(), back.as_slice());
    field_rows(out, |j, row| {
        velocity.trace_row::<L>(j, c, 0..0, |i, qx, qy| {
            // The same clamped cell the bilinear sample used.
            let c0 = grid.stencil(qx, qy).idx;
            let (a, bb, cc, d) = (s[c0], s[c0 + 1], s[c0 + w], s[c0 + w + 1]);
            let lo = a.min(bb).min(cc.min(d));
            let hi = a.max(bb).max(cc.max(d));
            let k = j * w + i;
            // `max`/`min` rather than `clamp`, which panics on NaN bounds.
            row[i] = (f[k] + 0.5 * (s[k] - b[k])).max(lo).min(hi);
        });
    });
}

/// The advecting velocity of a 3D grid: `u`, `v`, `w` on their face lattices.
#[derive(Clone, Copy)]
struct Velocity3<'a> {
    u: Sampler<'a>,
    v: Sampler<'a>,
    w: Sampler<'a>,
    nx: usize,
    ny: usize,
    nz: usize,
}

/// Cell-unit position of value `(0, 0, 0)` of lattice `L`.
const fn offsets<const L: u8>() -> (Real, Real, Real) {
    match L {
        LATTICE_CENTRE => (0.5, 0.5, 0.5),
        LATTICE_FACE_X => (0.0, 0.5, 0.5),
        LATTICE_FACE_Y => (0.5, 0.0, 0.5),
        LATTICE_FACE_Z => (0.5, 0.5, 0.0),
        _ => (0.0, 0.0, 0.0),
    }
}

impl<'a> Velocity3<'a> {
    fn new(vel: &'a MacGrid) -> Self {
        let s = vel.shape();
        Self {
            u: Sampler::new(&vel.u),
            v: Sampler::new(&vel.v),
            w: Sampler::new(&vel.w),
            nx: s.nx(),
            ny: s.ny(),
            nz: s.nz(),
        }
    }

    fn lanes_apply(&self) -> bool {
        self.u.lanes_apply() && self.v.lanes_apply() && self.w.lanes_apply()
    }

    /// Index of `u(i, j, k)`, `v(i, j, k)`, `w(i, j, k)` in their fields' data.
    #[inline(always)]
    fn iu(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.ny + j) * (self.nx + 1) + i
    }
    #[inline(always)]
    fn iv(&self, i: usize, j: usize, k: usize) -> usize {
        (k * (self.ny + 1) + j) * self.nx + i
    }
    #[inline(always)]
    fn iw(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.ny + j) * self.nx + i
    }

    /// The velocity at lattice point `(i, j, k)` of lattice `L`: the exact trilinear value
    /// there, a stored face or the mean of the two or four faces of each other component
    /// around the point (at the edges the clamped rows, columns or slices, as the sampler
    /// clamps). Node points (no kernel uses them in 3D) are sampled.
    #[inline(always)]
    fn at<const L: u8>(&self, i: usize, j: usize, k: usize) -> (Real, Real, Real) {
        let (u, v, w) = (self.u.data(), self.v.data(), self.w.data());
        match L {
            LATTICE_CENTRE => (
                0.5 * (u[self.iu(i, j, k)] + u[self.iu(i + 1, j, k)]),
                0.5 * (v[self.iv(i, j, k)] + v[self.iv(i, j + 1, k)]),
                0.5 * (w[self.iw(i, j, k)] + w[self.iw(i, j, k + 1)]),
            ),
            LATTICE_FACE_X => {
                let (il, ir) = (i.saturating_sub(1), i.min(self.nx - 1));
                let vv = 0.25
                    * ((v[self.iv(il, j, k)] + v[self.iv(ir, j, k)])
                        + (v[self.iv(il, j + 1, k)] + v[self.iv(ir, j + 1, k)]));
                let ww = 0.25
                    * ((w[self.iw(il, j, k)] + w[self.iw(ir, j, k)])
                        + (w[self.iw(il, j, k + 1)] + w[self.iw(ir, j, k + 1)]));
                (u[self.iu(i, j, k)], vv, ww)
            }
            LATTICE_FACE_Y => {
                let (jd, ju) = (j.saturating_sub(1), j.min(self.ny - 1));
                let uu = 0.25
                    * ((u[self.iu(i, jd, k)] + u[self.iu(i + 1, jd, k)])
                        + (u[self.iu(i, ju, k)] + u[self.iu(i + 1, ju, k)]));
                let ww = 0.25
                    * ((w[self.iw(i, jd, k)] + w[self.iw(i, jd, k + 1)])
                        + (w[self.iw(i, ju, k)] + w[self.iw(i, ju, k + 1)]));
                (uu, v[self.iv(i, j, k)], ww)
            }
            LATTICE_FACE_Z => {
                let (kd, ku) = (k.saturating_sub(1), k.min(self.nz - 1));
                let uu = 0.25
                    * ((u[self.iu(i, j, kd)] + u[self.iu(i + 1, j, kd)])
                        + (u[self.iu(i, j, ku)] + u[self.iu(i + 1, j, ku)]));
                let vv = 0.25
                    * ((v[self.iv(i, j, kd)] + v[self.iv(i, j + 1, kd)])
                        + (v[self.iv(i, j, ku)] + v[self.iv(i, j + 1, ku)]));
                (uu, vv, w[self.iw(i, j, k)])
            }
            _ => {
                let (x, y, z) = (i as Real, j as Real, k as Real);
                (self.u.sample3(x, y, z), self.v.sample3(x, y, z), self.w.sample3(x, y, z))
            }
        }
    }

    /// [`Velocity3::at`] for the [`LANES`] points `i0..i0 + LANES` of row `j`, slab `k`
    /// of lattice `L` (not `Node`; for `FaceX` interior points only: `1 <= i0`,
    /// `i0 + LANES <= nx`): the same arithmetic, so the same bits.
    #[inline(always)]
    fn at_lanes<const L: u8>(&self, i0: usize, j: usize, k: usize) -> (Lanes, Lanes, Lanes) {
        let (u, v, w) = (self.u.data(), self.v.data(), self.w.data());
        let (mut u1, mut v1, mut w1) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
        match L {
            LATTICE_CENTRE => {
                let ur = &u[self.iu(i0, j, k)..][..LANES + 1];
                let (v0, vp) = (&v[self.iv(i0, j, k)..][..LANES], &v[self.iv(i0, j + 1, k)..][..LANES]);
                let (w0, wp) = (&w[self.iw(i0, j, k)..][..LANES], &w[self.iw(i0, j, k + 1)..][..LANES]);
                for l in 0..LANES {
                    u1[l] = 0.5 * (ur[l] + ur[l + 1]);
                    v1[l] = 0.5 * (v0[l] + vp[l]);
                    w1[l] = 0.5 * (w0[l] + wp[l]);
                }
            }
            LATTICE_FACE_X => {
                let ur = &u[self.iu(i0, j, k)..][..LANES];
                let (v0, vp) =
                    (&v[self.iv(i0 - 1, j, k)..][..LANES + 1], &v[self.iv(i0 - 1, j + 1, k)..][..LANES + 1]);
                let (w0, wp) =
                    (&w[self.iw(i0 - 1, j, k)..][..LANES + 1], &w[self.iw(i0 - 1, j, k + 1)..][..LANES + 1]);
                for l in 0..LANES {
                    u1[l] = ur[l];
                    v1[l] = 0.25 * ((v0[l] + v0[l + 1]) + (vp[l] + vp[l + 1]));
                    w1[l] = 0.25 * ((w0[l] + w0[l + 1]) + (wp[l] + wp[l + 1]));
                }
            }
            LATTICE_FACE_Y => {
                let (jd, ju) = (j.saturating_sub(1), j.min(self.ny - 1));
                let (u0, up) = (&u[self.iu(i0, jd, k)..][..LANES + 1], &u[self.iu(i0, ju, k)..][..LANES + 1]);
                let vr = &v[self.iv(i0, j, k)..][..LANES];
                let (w00, w01) = (&w[self.iw(i0, jd, k)..][..LANES], &w[self.iw(i0, jd, k + 1)..][..LANES]);
                let (w10, w11) = (&w[self.iw(i0, ju, k)..][..LANES], &w[self.iw(i0, ju, k + 1)..][..LANES]);
                for l in 0..LANES {
                    u1[l] = 0.25 * ((u0[l] + u0[l + 1]) + (up[l] + up[l + 1]));
                    v1[l] = vr[l];
                    w1[l] = 0.25 * ((w00[l] + w01[l]) + (w10[l] + w11[l]));
                }
            }
            _ => {
                let (kd, ku) = (k.saturating_sub(1), k.min(self.nz - 1));
                let (u0, up) = (&u[self.iu(i0, j, kd)..][..LANES + 1], &u[self.iu(i0, j, ku)..][..LANES + 1]);
                let (v00, v01) = (&v[self.iv(i0, j, kd)..][..LANES], &v[self.iv(i0, j + 1, kd)..][..LANES]);
                let (v10, v11) = (&v[self.iv(i0, j, ku)..][..LANES], &v[self.iv(i0, j + 1, ku)..][..LANES]);
                let wr = &w[self.iw(i0, j, k)..][..LANES];
                for l in 0..LANES {
                    u1[l] = 0.25 * ((u0[l] + u0[l + 1]) + (up[l] + up[l + 1]));
                    v1[l] = 0.25 * ((v00[l] + v01[l]) + (v10[l] + v11[l]));
                    w1[l] = wr[l];
                }
            }
        }
        (u1, v1, w1)
    }

    /// Follows the RK2 back-trace from cell-unit point `(x, y, z)`, whose velocity is
    /// `(u1, v1, w1)`, over `c` cells per unit of velocity: the foot of the trace.
    #[inline(always)]
    #[allow(clippy::too_many_arguments, reason = "a point, its velocity and the step: all scalars")]
    fn trace(&self, x: Real, y: Real, z: Real, u1: Real, v1: Real, w1: Real, c: Real) -> (Real, Real, Real) {
        let half = 0.5 * c;
        let (mx, my, mz) = (x - half * u1, y - half * v1, z - half * w1);
        let (u2, v2, w2) =
            (self.u.sample3(mx, my, mz), self.v.sample3(mx, my, mz), self.w.sample3(mx, my, mz));
        (x - c * u2, y - c * v2, z - c * w2)
    }

    /// [`Velocity3::trace`] for the [`LANES`] points `(x0 + l, y, z)`, `l < LANES`, whose
    /// velocities are `(u1[l], v1[l], w1[l])`: the same arithmetic, so the same bits.
    #[inline(always)]
    #[allow(clippy::too_many_arguments, reason = "a block of points, its velocity and the step")]
    fn trace_lanes(
        &self,
        x0: Real,
        y: Real,
        z: Real,
        u1: &Lanes,
        v1: &Lanes,
        w1: &Lanes,
        c: Real,
    ) -> (Lanes, Lanes, Lanes) {
        let half = 0.5 * c;
        let (mut x, mut mx, mut my, mut mz) = ([0.0; LANES], [0.0; LANES], [0.0; LANES], [0.0; LANES]);
        for l in 0..LANES {
            x[l] = x0 + l as Real;
            mx[l] = x[l] - half * u1[l];
            my[l] = y - half * v1[l];
            mz[l] = z - half * w1[l];
        }
        let u2 = self.u.sample3_lanes(&mx, &my, &mz);
        let v2 = self.v.sample3_lanes(&mx, &my, &mz);
        let w2 = self.w.sample3_lanes(&mx, &my, &mz);
        let (mut px, mut py, mut pz) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
        for l in 0..LANES {
            px[l] = x[l] - c * u2[l];
            py[l] = y - c * v2[l];
            pz[l] = z - c * w2[l];
        }
        (px, py, pz)
    }

    /// Writes `row`, row `j` of slab `k` of lattice `L`, from the feet of the back-traces
    /// of its points: `block(row, i0, feet)` for blocks of [`LANES`] points `i0..i0 +
    /// LANES` where the row allows (a row's last block may overlap the one before it, which
    /// then recomputes the same values), `one(row, i, x, y, z)` for single points.
    #[inline(always)]
    #[allow(clippy::too_many_arguments, reason = "the row, its place, the step and two writers")]
    fn trace_row<const L: u8>(
        &self,
        row: &mut [Real],
        j: usize,
        k: usize,
        c: Real,
        lanes: bool,
        block: impl Fn(&mut [Real], usize, &(Lanes, Lanes, Lanes)),
        one: impl Fn(&mut [Real], usize, Real, Real, Real),
    ) {
        let width = row.len();
        let (ox, oy, oz) = offsets::<L>();
        let (y, z) = (j as Real + oy, k as Real + oz);
        let point = |row: &mut [Real], i: usize| {
            let (u1, v1, w1) = self.at::<L>(i, j, k);
            let (px, py, pz) = self.trace(i as Real + ox, y, z, u1, v1, w1, c);
            one(row, i, px, py, pz);
        };
        // Points whose velocity needs no clamping along x (the wall columns of `u` do).
        let (first, end) = if L == LATTICE_FACE_X { (1, width - 1) } else { (0, width) };
        if L == LATTICE_NODE || !lanes || end - first < LANES {
            for i in 0..width {
                point(row, i);
            }
            return;
        }
        if L == LATTICE_FACE_X {
            point(row, 0);
            point(row, width - 1);
        }
        let mut i0 = first;
        loop {
            let start = i0.min(end - LANES);
            let (u1, v1, w1) = self.at_lanes::<L>(start, j, k);
            let feet = self.trace_lanes(start as Real + ox, y, z, &u1, &v1, &w1, c);
            block(row, start, &feet);
            if start + LANES >= end {
                break;
            }
            i0 = start + LANES;
        }
    }
}

fn sl_kernel3<const L: u8>(
    vel: &MacGrid,
    src: &Field,
    out: &mut Field,
    dt: Real,
    post: &(impl Fn(Real) -> Real + Sync + Send),
) {
    let velocity = Velocity3::new(vel);
    let grid = Sampler::new(src);
    let c = dt * src.shape().inv_h();
    let (w, h) = (out.width(), out.height());
    let lanes = grid.lanes_apply() && velocity.lanes_apply();
    for_slabs(out.as_mut_slice(), w * h, |k, slab| {
        for (j, row) in slab.chunks_mut(w).enumerate() {
            velocity.trace_row::<L>(
                row,
                j,
                k,
                c,
                lanes,
                |row, start, (px, py, pz)| {
                    let s = grid.sample3_lanes(px, py, pz);
                    for (o, &v) in row[start..start + LANES].iter_mut().zip(&s) {
                        *o = post(v);
                    }
                },
                |row, i, x, y, z| row[i] = post(grid.sample3(x, y, z)),
            );
        }
    });
}

fn maccormack_kernel3<const L: u8>(
    vel: &MacGrid,
    src: &Field,
    out: &mut Field,
    fwd: &Field,
    back: &Field,
    dt: Real,
) {
    let velocity = Velocity3::new(vel);
    let grid = Sampler::new(src);
    let c = dt * src.shape().inv_h();
    let (w, h) = (src.width(), src.height());
    let (s, f, b) = (src.as_slice(), fwd.as_slice(), back.as_slice());
    let correct = |idx: usize, qx: Real, qy: Real, qz: Real| {
        // The same clamped cell the trilinear sample used.
        let corners = grid.corners3(&grid.stencil3(qx, qy, qz));
        let lo = corners.iter().copied().fold(Real::INFINITY, Real::min);
        let hi = corners.iter().copied().fold(Real::NEG_INFINITY, Real::max);
        // `max`/`min` rather than `clamp`, which panics on NaN bounds.
        (f[idx] + 0.5 * (s[idx] - b[idx])).max(lo).min(hi)
    };
    let lanes = grid.lanes_apply() && velocity.lanes_apply();
    for_slabs(out.as_mut_slice(), w * h, |k, slab| {
        for (j, row) in slab.chunks_mut(w).enumerate() {
            let base = (k * h + j) * w;
            velocity.trace_row::<L>(
                row,
                j,
                k,
                c,
                lanes,
                |row, start, (px, py, pz)| {
                    for l in 0..LANES {
                        row[start + l] = correct(base + start + l, px[l], py[l], pz[l]);
                    }
                },
                |row, i, x, y, z| row[i] = correct(base + i, x, y, z),
            );
        }
    });
}
