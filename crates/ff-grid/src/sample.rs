//! The one bilinear (2D) and trilinear (3D) sampler of the workspace.
//!
//! [`Sampler`] reads one lattice of stored values at a position in *lattice units*
//! (a world position divided by `h`): [`Field::sample`](crate::Field::sample) and the
//! gradient samplers go through it, and so do the fluid's advection kernels, which work
//! in cell units and sample sixteen points at a time with [`Sampler::sample_lanes`] (the
//! same arithmetic, so the same bits).
//!
//! Clamping: a coordinate is clamped to the lattice's extent (`max` returns the other
//! operand for NaN, so a NaN coordinate reads as 0, the left or bottom edge); every index
//! is then in range, whatever the input.

use crate::field::Field;
use crate::math::Real;

/// Points sampled together by [`Sampler::sample_lanes`]: the index and weight
/// arithmetic of a block runs in SIMD registers; only the reads of the stencils are
/// scalar.
pub const LANES: usize = 16;

/// A block of [`LANES`] values.
pub type Lanes = [Real; LANES];

/// The bilinear stencil of one sample: the index of its lower-left value and the
/// fractional weights along x and y.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stencil {
    /// Index of the lower-left value in the field's row-major data.
    pub idx: usize,
    /// Weight of the right column, in `[0, 1]`.
    pub fx: Real,
    /// Weight of the upper row, in `[0, 1]`.
    pub fy: Real,
}

/// The trilinear stencil of one 3D sample: the index of its lower-left-front value and the
/// fractional weights along x, y and z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stencil3 {
    /// Index of the lower-left-front value in the field's data.
    pub idx: usize,
    /// Weight of the right column, in `[0, 1]`.
    pub fx: Real,
    /// Weight of the upper row, in `[0, 1]`.
    pub fy: Real,
    /// Weight of the back slice, in `[0, 1]`.
    pub fz: Real,
}

/// One lattice of stored values, read bilinearly (2D) or trilinearly (3D) at positions in
/// lattice units.
#[derive(Debug, Clone, Copy)]
pub struct Sampler<'a> {
    data: &'a [Real],
    width: usize,
    /// Values per z slice (`width * height`).
    plane: usize,
    /// Offset of value `(0, 0, 0)` in cell units.
    ox: Real,
    oy: Real,
    oz: Real,
    /// Largest coordinate along each axis in lattice units (`width - 1`, `height - 1`,
    /// `depth - 1`).
    max_x: Real,
    max_y: Real,
    max_z: Real,
    /// Largest lower-left index along each axis (`width - 2`, `height - 2`, `depth - 2`).
    last_i: i32,
    last_j: i32,
    last_k: i32,
}

impl<'a> Sampler<'a> {
    /// The sampler of `field`.
    #[inline]
    #[must_use]
    pub fn new(field: &'a Field) -> Self {
        let (ox, oy) = field.lattice().offset();
        let (w, h, d) = (field.width(), field.height(), field.depth());
        // A grid axis is at most `MAX_CELLS_PER_AXIS` (2^16) cells: the casts are exact.
        // A 2D field has depth 1: its z bounds are never read (only the 3D methods do).
        let d = d.max(2);
        Self {
            data: field.as_slice(),
            width: w,
            plane: w * h,
            ox,
            oy,
            oz: field.lattice().offset_z(),
            max_x: (w - 1) as Real,
            max_y: (h - 1) as Real,
            max_z: (d - 1) as Real,
            last_i: (w - 2) as i32,
            last_j: (h - 2) as i32,
            last_k: (d - 2) as i32,
        }
    }

    /// The stored values, row-major.
    #[inline]
    #[must_use]
    pub fn data(&self) -> &'a [Real] {
        self.data
    }

    /// Values per row.
    #[inline]
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// The clamped stencil at cell-unit position `(x, y)`.
    #[inline(always)]
    #[must_use]
    pub fn stencil(&self, x: Real, y: Real) -> Stencil {
        let gx = (x - self.ox).max(0.0).min(self.max_x);
        let gy = (y - self.oy).max(0.0).min(self.max_y);
        // In range for `i32` (a lattice is far narrower than 2^31 values): 32-bit
        // conversions are the cheap ones.
        let i = (gx as i32).min(self.last_i);
        let j = (gy as i32).min(self.last_j);
        Stencil { idx: j as usize * self.width + i as usize, fx: gx - i as Real, fy: gy - j as Real }
    }

    /// The four values of a stencil: lower-left, lower-right, upper-left, upper-right.
    #[inline(always)]
    #[must_use]
    pub fn corners(&self, s: &Stencil) -> [Real; 4] {
        let w = self.width;
        let d = &self.data[s.idx..s.idx + w + 2];
        [d[0], d[1], d[w], d[w + 1]]
    }

    /// Bilinear sample at cell-unit position `(x, y)`, clamped to the lattice.
    #[inline(always)]
    #[must_use]
    pub fn sample(&self, x: Real, y: Real) -> Real {
        let s = self.stencil(x, y);
        let [f00, f10, f01, f11] = self.corners(&s);
        let a = f00 + (f10 - f00) * s.fx;
        let b = f01 + (f11 - f01) * s.fx;
        a + (b - a) * s.fy
    }

    /// The clamped trilinear stencil at cell-unit position `(x, y, z)` (3D fields).
    #[inline(always)]
    #[must_use]
    pub fn stencil3(&self, x: Real, y: Real, z: Real) -> Stencil3 {
        let gx = (x - self.ox).max(0.0).min(self.max_x);
        let gy = (y - self.oy).max(0.0).min(self.max_y);
        let gz = (z - self.oz).max(0.0).min(self.max_z);
        let i = (gx as i32).min(self.last_i);
        let j = (gy as i32).min(self.last_j);
        let k = (gz as i32).min(self.last_k);
        Stencil3 {
            idx: k as usize * self.plane + j as usize * self.width + i as usize,
            fx: gx - i as Real,
            fy: gy - j as Real,
            fz: gz - k as Real,
        }
    }

    /// The eight values of a 3D stencil, x fastest: `(i, j, k)`, `(i+1, j, k)`,
    /// `(i, j+1, k)`, `(i+1, j+1, k)`, then the same at `k + 1`.
    #[inline(always)]
    #[must_use]
    pub fn corners3(&self, s: &Stencil3) -> [Real; 8] {
        let (w, p) = (self.width, self.plane);
        let d = &self.data[s.idx..s.idx + p + w + 2];
        [d[0], d[1], d[w], d[w + 1], d[p], d[p + 1], d[p + w], d[p + w + 1]]
    }

    /// Trilinear sample at cell-unit position `(x, y, z)`, clamped to the lattice (3D
    /// fields).
    #[inline(always)]
    #[must_use]
    pub fn sample3(&self, x: Real, y: Real, z: Real) -> Real {
        let s = self.stencil3(x, y, z);
        let c = self.corners3(&s);
        trilinear(&c, s.fx, s.fy, s.fz)
    }

    /// [`Sampler::sample3`] at [`LANES`] points: the same arithmetic, so the same bits.
    /// Only for samplers where [`Sampler::lanes_apply`] holds.
    #[inline(always)]
    #[must_use]
    pub fn sample3_lanes(&self, x: &Lanes, y: &Lanes, z: &Lanes) -> Lanes {
        let (w, p) = (self.width, self.plane);
        // The index in 32-bit arithmetic, which vectorises where 64-bit multiplies do not
        // (no lattice of a grid holds 2^32 values, see `lanes_apply`).
        let (w32, p32) = (w as u32, p as u32);
        let mut idx = [0u32; LANES];
        let (mut fx, mut fy, mut fz) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
        for k in 0..LANES {
            let gx = (x[k] - self.ox).max(0.0).min(self.max_x);
            let gy = (y[k] - self.oy).max(0.0).min(self.max_y);
            let gz = (z[k] - self.oz).max(0.0).min(self.max_z);
            let i = floor_small(gx).min(self.last_i);
            let j = floor_small(gy).min(self.last_j);
            let l = floor_small(gz).min(self.last_k);
            fx[k] = gx - i as Real;
            fy[k] = gy - j as Real;
            fz[k] = gz - l as Real;
            idx[k] = l as u32 * p32 + j as u32 * w32 + i as u32;
        }
        let mut out = [0.0; LANES];
        for k in 0..LANES {
            let at = idx[k] as usize;
            let d = &self.data[at..at + p + w + 2];
            let c = [d[0], d[1], d[w], d[w + 1], d[p], d[p + 1], d[p + w], d[p + w + 1]];
            out[k] = trilinear(&c, fx[k], fy[k], fz[k]);
        }
        out
    }

    /// Whether [`Sampler::sample_lanes`] and [`Sampler::sample3_lanes`] apply: every
    /// clamped coordinate is below `2^22` and the lattice holds fewer than `2^32` values
    /// (always so for grids [`GridShape`](crate::GridShape) accepts).
    #[inline]
    #[must_use]
    pub fn lanes_apply(&self) -> bool {
        self.max_x < FLOOR_SMALL_LIMIT
            && self.max_y < FLOOR_SMALL_LIMIT
            && self.max_z < FLOOR_SMALL_LIMIT
            && u32::try_from(self.data.len()).is_ok()
    }

    /// [`Sampler::sample`] at [`LANES`] points: the same arithmetic, so the same bits.
    /// Only for samplers where [`Sampler::lanes_apply`] holds.
    #[inline(always)]
    #[must_use]
    pub fn sample_lanes(&self, x: &Lanes, y: &Lanes) -> Lanes {
        let w = self.width;
        // The index in 32-bit arithmetic, which vectorises where 64-bit multiplies do not
        // (no lattice of a grid holds 2^32 values, see `lanes_apply`).
        let w32 = w as u32;
        let mut idx = [0u32; LANES];
        let (mut fx, mut fy) = ([0.0; LANES], [0.0; LANES]);
        for k in 0..LANES {
            let gx = (x[k] - self.ox).max(0.0).min(self.max_x);
            let gy = (y[k] - self.oy).max(0.0).min(self.max_y);
            let i = floor_small(gx).min(self.last_i);
            let j = floor_small(gy).min(self.last_j);
            fx[k] = gx - i as Real;
            fy[k] = gy - j as Real;
            idx[k] = j as u32 * w32 + i as u32;
        }
        // The reads are scalar (no gathers in the baseline instruction set); the blend is
        // done as each stencil arrives.
        let mut out = [0.0; LANES];
        for k in 0..LANES {
            let at = idx[k] as usize;
            let d = &self.data[at..at + w + 2];
            let a = d[0] + (d[1] - d[0]) * fx[k];
            let b = d[w] + (d[w + 1] - d[w]) * fx[k];
            out[k] = a + (b - a) * fy[k];
        }
        out
    }
}

/// The trilinear blend of the eight corners of [`Sampler::corners3`]: along x, then y,
/// then z (the order every 3D read uses, so that all give the same bits).
#[inline(always)]
fn trilinear(c: &[Real; 8], fx: Real, fy: Real, fz: Real) -> Real {
    let e00 = c[0] + (c[1] - c[0]) * fx;
    let e10 = c[2] + (c[3] - c[2]) * fx;
    let e01 = c[4] + (c[5] - c[4]) * fx;
    let e11 = c[6] + (c[7] - c[6]) * fx;
    let f0 = e00 + (e10 - e00) * fy;
    let f1 = e01 + (e11 - e01) * fy;
    f0 + (f1 - f0) * fz
}

/// `x as i32` for `0 <= x < 2^22`, in operations that vectorise (the saturating `as`
/// conversion does not): adding `2^23` rounds `x` to the nearest integer in the low
/// mantissa bits, and one comparison turns the rounding into truncation.
const FLOOR_SMALL_LIMIT: Real = 4_194_304.0; // 2^22

#[inline(always)]
fn floor_small(x: Real) -> i32 {
    const MAGIC: Real = 8_388_608.0; // 2^23
    let rounded = ((x + MAGIC).to_bits() as i32).wrapping_sub(MAGIC.to_bits() as i32);
    rounded - i32::from(rounded as Real > x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{GridShape, Lattice};

    #[test]
    fn floor_small_is_truncation() {
        for x in [0.0, 0.25, 0.5, 0.999_999, 1.0, 1.5, 2.5, 1023.75, 4_194_303.0] {
            assert_eq!(floor_small(x), x as i32, "{x}");
        }
    }

    #[test]
    fn lanes3_match_single_samples_bit_for_bit() {
        let shape = GridShape::new_3d(9, 7, 5).unwrap();
        let f = Field::from_fn3(shape, Lattice::FaceZ, |p| (7.0 * p.x).sin() + p.y * p.z);
        let s = Sampler::new(&f);
        assert!(s.lanes_apply());
        let xs: Lanes = std::array::from_fn(|k| -1.0 + 0.75 * k as Real);
        let ys: Lanes = std::array::from_fn(|k| 8.0 - 0.61 * k as Real);
        let zs: Lanes = std::array::from_fn(|k| 0.37 * k as Real - 0.5);
        let lanes = s.sample3_lanes(&xs, &ys, &zs);
        for k in 0..LANES {
            assert_eq!(lanes[k].to_bits(), s.sample3(xs[k], ys[k], zs[k]).to_bits(), "lane {k}");
        }
    }

    #[test]
    fn trilinear_is_exact_for_linear_fields_and_matches_lattice_values() {
        let shape = GridShape::new_3d(6, 5, 4).unwrap();
        for lattice in [Lattice::Centre, Lattice::FaceX, Lattice::FaceY, Lattice::FaceZ, Lattice::Node] {
            let f = Field::from_fn3(shape, lattice, |p| 1.0 + 2.0 * p.x - 3.0 * p.y + 0.5 * p.z);
            let p = glam::Vec3::new(0.41, 0.37, 0.29);
            let (v, g) = f.sample_with_gradient3(p);
            assert!((v - (1.0 + 2.0 * p.x - 3.0 * p.y + 0.5 * p.z)).abs() < 1e-5, "{lattice:?}");
            assert!((g - glam::Vec3::new(2.0, -3.0, 0.5)).length() < 1e-4, "{lattice:?} {g}");
            assert_eq!(v.to_bits(), f.sample3(p).to_bits(), "{lattice:?}");
            // At a lattice point the sample is that value (up to the rounding of p / h).
            assert!((f.sample3(f.position3(2, 3, 1)) - f.get3(2, 3, 1)).abs() < 1e-6, "{lattice:?}");
        }
    }

    #[test]
    fn lanes_match_single_samples_bit_for_bit() {
        let shape = GridShape::new(13, 7).unwrap();
        let f = Field::from_fn(shape, Lattice::FaceX, |p| (7.0 * p.x).sin() + p.y * p.y);
        let s = Sampler::new(&f);
        assert!(s.lanes_apply());
        let xs: Lanes = std::array::from_fn(|k| -1.0 + 1.05 * k as Real);
        let ys: Lanes = std::array::from_fn(|k| 8.0 - 0.61 * k as Real);
        let lanes = s.sample_lanes(&xs, &ys);
        for k in 0..LANES {
            assert_eq!(lanes[k].to_bits(), s.sample(xs[k], ys[k]).to_bits(), "lane {k}");
        }
    }
}
