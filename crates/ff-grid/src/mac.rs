//! The staggered velocity field.

use crate::field::{Field, GridShape, Lattice};
use crate::math::{Curl, Real, Vector, Vector3};

/// A staggered (MAC) velocity field: `u` on vertical faces (`ny x (nx + 1)`), `v` on
/// horizontal faces (`(ny + 1) x nx`), and in 3D `w` on the z faces, in domain units per
/// second. A 2D grid's `w` holds no values.
///
/// Each component is sampled bilinearly from its own lattice, which is what keeps
/// semi-Lagrangian advection on a MAC grid free of the checkerboard of collocated grids.
#[derive(Debug, Clone, PartialEq)]
pub struct MacGrid {
    shape: GridShape,
    /// x velocity on vertical faces; `u(i, j)` sits at `(i h, (j + 1/2) h)`.
    pub u: Field,
    /// y velocity on horizontal faces; `v(i, j)` sits at `((i + 1/2) h, j h)`.
    pub v: Field,
    /// z velocity on the z faces (3D only; empty in 2D); `w(i, j, k)` sits at
    /// `((i + 1/2) h, (j + 1/2) h, k h)`.
    pub w: Field,
}

impl MacGrid {
    /// A velocity field at rest.
    #[must_use]
    pub fn zeros(shape: GridShape) -> Self {
        Self {
            shape,
            u: Field::zeros(shape, Lattice::FaceX),
            v: Field::zeros(shape, Lattice::FaceY),
            w: Field::zeros(shape, Lattice::FaceZ),
        }
    }

    /// A velocity field sampled from `f(world position)` at each face.
    #[must_use]
    pub fn from_fn(shape: GridShape, f: impl Fn(Vector) -> Vector) -> Self {
        Self {
            shape,
            u: Field::from_fn(shape, Lattice::FaceX, |p| f(p).x),
            v: Field::from_fn(shape, Lattice::FaceY, |p| f(p).y),
            w: Field::zeros(shape, Lattice::FaceZ),
        }
    }

    /// A 3D velocity field sampled from `f(world position)` at each face (on a 2D grid,
    /// `u` and `v` at `z = h / 2` and no `w`).
    #[must_use]
    pub fn from_fn3(shape: GridShape, f: impl Fn(Vector3) -> Vector3) -> Self {
        Self {
            shape,
            u: Field::from_fn3(shape, Lattice::FaceX, |p| f(p).x),
            v: Field::from_fn3(shape, Lattice::FaceY, |p| f(p).y),
            w: Field::from_fn3(shape, Lattice::FaceZ, |p| f(p).z),
        }
    }

    /// The grid.
    #[inline]
    #[must_use]
    pub fn shape(&self) -> &GridShape {
        &self.shape
    }

    /// Velocity at world position `p`, each component bilinear on its own lattice.
    /// Clamping and non-finite positions as in [`Field::sample`].
    #[inline]
    #[must_use]
    pub fn sample(&self, p: Vector) -> Vector {
        Vector::new(self.u.sample(p), self.v.sample(p))
    }

    /// Curl `w_z = dv/dx - du/dy` at `p`, from the gradients of the two bilinear
    /// interpolants (8 reads, no stored vorticity field needed).
    #[inline]
    #[must_use]
    pub fn curl(&self, p: Vector) -> Curl {
        self.v.sample_gradient(p).x - self.u.sample_gradient(p).y
    }

    /// Velocity and curl at `p` in one pass (the same 8 reads as [`MacGrid::curl`]).
    #[inline]
    #[must_use]
    pub fn sample_with_curl(&self, p: Vector) -> (Vector, Curl) {
        let (u, gu) = self.u.sample_with_gradient(p);
        let (v, gv) = self.v.sample_with_gradient(p);
        (Vector::new(u, v), gv.x - gu.y)
    }

    /// Velocity at world position `p` of a 3D grid, each component trilinear on its own
    /// lattice. Clamping and non-finite positions as in [`Field::sample`]. On a 2D grid it
    /// is the 2D velocity with `z = 0`.
    #[inline]
    #[must_use]
    pub fn sample3(&self, p: Vector3) -> Vector3 {
        if !self.shape.is_3d() {
            let v = self.sample(p.truncate());
            return v.extend(0.0);
        }
        Vector3::new(self.u.sample3(p), self.v.sample3(p), self.w.sample3(p))
    }

    /// Velocity and curl `(dw/dy - dv/dz, du/dz - dw/dx, dv/dx - du/dy)` at `p` of a 3D
    /// grid, from the gradients of the three trilinear interpolants (24 reads).
    #[inline]
    #[must_use]
    pub fn sample_with_curl3(&self, p: Vector3) -> (Vector3, Vector3) {
        debug_assert!(self.shape.is_3d(), "sample_with_curl3 on a 2D grid");
        let (u, gu) = self.u.sample_with_gradient3(p);
        let (v, gv) = self.v.sample_with_gradient3(p);
        let (w, gw) = self.w.sample_with_gradient3(p);
        (Vector3::new(u, v, w), Vector3::new(gw.y - gv.z, gu.z - gw.x, gv.x - gu.y))
    }

    /// Discrete divergence of cell `(i, j, k)` of a 3D grid: net outflow through its six
    /// faces over `h`.
    #[inline]
    #[must_use]
    pub fn divergence3(&self, i: usize, j: usize, k: usize) -> Real {
        let inv_h = self.shape.inv_h();
        ((self.u.get3(i + 1, j, k) - self.u.get3(i, j, k))
            + (self.v.get3(i, j + 1, k) - self.v.get3(i, j, k))
            + (self.w.get3(i, j, k + 1) - self.w.get3(i, j, k)))
            * inv_h
    }

    /// Discrete divergence of cell `(i, j)`: net outflow through its four faces over `h`.
    #[inline]
    #[must_use]
    pub fn divergence(&self, i: usize, j: usize) -> Real {
        let inv_h = self.shape.inv_h();
        ((self.u.get(i + 1, j) - self.u.get(i, j)) + (self.v.get(i, j + 1) - self.v.get(i, j))) * inv_h
    }

    /// Divergence of every cell into `out` (a centre field of the same grid).
    pub fn divergence_into(&self, out: &mut Field) {
        assert_eq!(out.lattice(), Lattice::Centre, "divergence goes to cell centres");
        let (nx, ny, nz) = (self.shape.nx(), self.shape.ny(), self.shape.nz());
        if self.shape.is_3d() {
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        out.set3(i, j, k, self.divergence3(i, j, k));
                    }
                }
            }
            return;
        }
        for j in 0..ny {
            for i in 0..nx {
                out.set(i, j, self.divergence(i, j));
            }
        }
    }

    /// Largest `|div u|` over all cells.
    #[must_use]
    pub fn max_abs_divergence(&self) -> Real {
        let (nx, ny, nz) = (self.shape.nx(), self.shape.ny(), self.shape.nz());
        let mut m: Real = 0.0;
        if self.shape.is_3d() {
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        m = m.max(self.divergence3(i, j, k).abs());
                    }
                }
            }
            return m;
        }
        for j in 0..ny {
            for i in 0..nx {
                m = m.max(self.divergence(i, j).abs());
            }
        }
        m
    }

    /// Largest face speed, `max(|u|, |v|, |w|)` over all faces.
    #[must_use]
    pub fn max_abs(&self) -> Real {
        self.u.max_abs().max(self.v.max_abs()).max(self.w.max_abs())
    }

    /// Kinetic energy `1/2 sum(u^2 + v^2) h^2` over faces (each face carries one cell
    /// area); in 3D `1/2 sum(u^2 + v^2 + w^2) h^3` (one cell volume).
    #[must_use]
    pub fn kinetic_energy(&self) -> f64 {
        let h = f64::from(self.shape.h());
        let sq = |f: &Field| f.as_slice().iter().map(|&x| f64::from(x) * f64::from(x)).sum::<f64>();
        if self.shape.is_3d() {
            return 0.5 * (sq(&self.u) + sq(&self.v) + sq(&self.w)) * h * h * h;
        }
        0.5 * (sq(&self.u) + sq(&self.v)) * (h * h)
    }
}
