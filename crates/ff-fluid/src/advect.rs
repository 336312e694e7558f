//! Semi-Lagrangian and MacCormack advection of one field by a MAC velocity.

use ff_grid::{Field, MacGrid, Real, Vector};
use rayon::prelude::*;

use crate::par::parallel;

/// Calls `f(j, row)` for every row of a field, in parallel for large fields.
pub(crate) fn field_rows(field: &mut Field, f: impl Fn(usize, &mut [Real]) + Sync + Send) {
    let w = field.width();
    let data = field.as_mut_slice();
    if !parallel(data.len()) {
        data.chunks_mut(w).enumerate().for_each(|(j, row)| f(j, row));
    } else {
        data.par_chunks_mut(w).enumerate().with_min_len(4).for_each(|(j, row)| f(j, row));
    }
}

/// Where the fluid at `p` was `dt` seconds ago: an RK2 (midpoint) back-trace.
#[inline]
pub(crate) fn trace_back(vel: &MacGrid, p: Vector, dt: Real) -> Vector {
    let v1 = vel.sample(p);
    let v2 = vel.sample(p - 0.5 * dt * v1);
    p - dt * v2
}

/// `out(x) = src(trace_back(x))` at every lattice point of `out` (same lattice as `src`).
pub(crate) fn semi_lagrangian(vel: &MacGrid, src: &Field, out: &mut Field, dt: Real) {
    let h = src.shape().h();
    let (ox, oy) = src.lattice().offset();
    field_rows(out, |j, row| {
        let y = (j as Real + oy) * h;
        for (i, o) in row.iter_mut().enumerate() {
            let p = Vector::new((i as Real + ox) * h, y);
            *o = src.sample(trace_back(vel, p, dt));
        }
    });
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
    let h = src.shape().h();
    let (ox, oy) = src.lattice().offset();
    let (w, ht) = (src.width(), src.height());
    let (s, f, b) = (src.as_slice(), fwd.as_slice(), back.as_slice());
    field_rows(out, |j, row| {
        let y = (j as Real + oy) * h;
        for (i, o) in row.iter_mut().enumerate() {
            let p = Vector::new((i as Real + ox) * h, y);
            let q = trace_back(vel, p, dt);
            // The same clamped cell the bilinear sample used.
            let gx = (q.x / h - ox).max(0.0).min((w - 1) as Real);
            let gy = (q.y / h - oy).max(0.0).min((ht - 1) as Real);
            let i0 = (gx as usize).min(w - 2);
            let j0 = (gy as usize).min(ht - 2);
            let c = j0 * w + i0;
            let (a, bb, cc, d) = (s[c], s[c + 1], s[c + w], s[c + w + 1]);
            let lo = a.min(bb).min(cc.min(d));
            let hi = a.max(bb).max(cc.max(d));
            let k = j * w + i;
            // `max`/`min` rather than `clamp`, which panics on NaN bounds.
            *o = (f[k] + 0.5 * (s[k] - b[k])).max(lo).min(hi);
        }
    });
}
