//! The staggered velocity field.

use crate::field::{Field, GridShape, Lattice};
use crate::math::{Curl, Real, Vector};

/// A staggered (MAC) velocity field: `u` on vertical faces (`ny x (nx + 1)`), `v` on
/// horizontal faces (`(ny + 1) x nx`), in domain units per second.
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
}

impl MacGrid {
    /// A velocity field at rest.
    #[must_use]
    pub fn zeros(shape: GridShape) -> Self {
        Self { shape, u: Field::zeros(shape, Lattice::FaceX), v: Field::zeros(shape, Lattice::FaceY) }
    }

    /// A velocity field sampled from `f(world position)` at each face.
    #[must_use]
    pub fn from_fn(shape: GridShape, f: impl Fn(Vector) -> Vector) -> Self {
        Self {
            shape,
            u: Field::from_fn(shape, Lattice::FaceX, |p| f(p).x),
            v: Field::from_fn(shape, Lattice::FaceY, |p| f(p).y),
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
        let (nx, ny) = (self.shape.nx(), self.shape.ny());
        for j in 0..ny {
            for i in 0..nx {
                out.set(i, j, self.divergence(i, j));
            }
        }
    }

    /// Largest `|div u|` over all cells.
    #[must_use]
    pub fn max_abs_divergence(&self) -> Real {
        let (nx, ny) = (self.shape.nx(), self.shape.ny());
        let mut m: Real = 0.0;
        for j in 0..ny {
            for i in 0..nx {
                m = m.max(self.divergence(i, j).abs());
            }
        }
        m
    }

    /// Largest face speed, `max(|u|, |v|)` over all faces.
    #[must_use]
    pub fn max_abs(&self) -> Real {
        self.u.max_abs().max(self.v.max_abs())
    }

    /// Kinetic energy `1/2 sum(u^2 + v^2) h^2` over faces (each face carries one cell area).
    #[must_use]
    pub fn kinetic_energy(&self) -> f64 {
        let h2 = f64::from(self.shape.h()) * f64::from(self.shape.h());
        let sq = |f: &Field| f.as_slice().iter().map(|&x| f64::from(x) * f64::from(x)).sum::<f64>();
        0.5 * (sq(&self.u) + sq(&self.v)) * h2
    }
}
