//! Grid shape, lattices and fields stored on them, with bilinear sampling.

use crate::math::{Real, Vector};
use crate::sample::Sampler;

/// The largest number of cells along one axis that a [`GridShape`] accepts.
///
/// Far above anything a 2D spark scene needs (a 65536 x 65536 grid of `f32` is 16 GiB
/// per field); it exists so that a typo in a scene file is an error, not an OOM kill.
pub const MAX_CELLS_PER_AXIS: usize = 1 << 16;

/// The largest total cell count a [`GridShape`] accepts: `2^24` (a 4096 x 4096 grid,
/// 64 MiB per `f32` field; a flame holds about twenty such fields). Larger grids are
/// refused before anything is allocated, so a typo in a scene file is an error, not an
/// out-of-memory kill.
pub const MAX_CELLS: usize = 1 << 24;

/// Errors raised when building grids or fields.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// A grid axis was zero, or too large.
    #[error("grid size {nx} x {ny} is invalid: each axis must be in 2..={max} and nx*ny <= {max_cells}", max = MAX_CELLS_PER_AXIS, max_cells = MAX_CELLS)]
    BadSize {
        /// Cells along x.
        nx: usize,
        /// Cells along y.
        ny: usize,
    },
    /// Data handed to a field did not have the lattice's length.
    #[error("field data has {got} values, the {lattice:?} lattice of this grid needs {expected}")]
    BadLength {
        /// The lattice the data was meant for.
        lattice: Lattice,
        /// Values needed.
        expected: usize,
        /// Values given.
        got: usize,
    },
}

/// The size of a 2D grid: `nx x ny` square cells of side `h = 1 / nx`.
///
/// The domain is `[0, 1] x [0, ny * h]`: its width is always 1.0 domain unit, whatever the
/// resolution, so that coefficients given in domain units mean the same at any `nx`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridShape {
    nx: usize,
    ny: usize,
    h: Real,
    inv_h: Real,
}

impl GridShape {
    /// A grid of `nx x ny` cells. Both axes must be at least 2 and at most
    /// [`MAX_CELLS_PER_AXIS`], and `nx * ny` at most [`MAX_CELLS`]; checked before any
    /// allocation, without overflow.
    pub fn new(nx: usize, ny: usize) -> Result<Self, GridError> {
        let axis_ok = |n: usize| (2..=MAX_CELLS_PER_AXIS).contains(&n);
        let total_ok = nx.checked_mul(ny).is_some_and(|c| c <= MAX_CELLS);
        if !(axis_ok(nx) && axis_ok(ny) && total_ok) {
            return Err(GridError::BadSize { nx, ny });
        }
        Ok(Self { nx, ny, h: 1.0 / nx as Real, inv_h: nx as Real })
    }

    /// Cells along x.
    #[inline]
    #[must_use]
    pub fn nx(&self) -> usize {
        self.nx
    }

    /// Cells along y.
    #[inline]
    #[must_use]
    pub fn ny(&self) -> usize {
        self.ny
    }

    /// Cell side, `1 / nx`.
    #[inline]
    #[must_use]
    pub fn h(&self) -> Real {
        self.h
    }

    /// Cells per domain unit, `1 / h = nx`.
    #[inline]
    #[must_use]
    pub fn inv_h(&self) -> Real {
        self.inv_h
    }

    /// Total number of cells.
    #[inline]
    #[must_use]
    pub fn n_cells(&self) -> usize {
        self.nx * self.ny
    }

    /// Domain size in domain units: `(1.0, ny * h)`.
    #[inline]
    #[must_use]
    pub fn extent(&self) -> Vector {
        Vector::new(self.nx as Real * self.h, self.ny as Real * self.h)
    }

    /// Whether `p` lies inside the closed domain rectangle. `false` for non-finite `p`.
    #[inline]
    #[must_use]
    pub fn contains(&self, p: Vector) -> bool {
        let e = self.extent();
        p.x >= 0.0 && p.y >= 0.0 && p.x <= e.x && p.y <= e.y
    }

    /// The cell holding `p`, clamped into the grid (NaN coordinates map to 0).
    #[inline]
    #[must_use]
    pub fn cell_of(&self, p: Vector) -> (usize, usize) {
        let inv_h = self.inv_h;
        // `as usize` saturates (NaN -> 0, negatives -> 0); `min` keeps the index in range.
        let i = ((p.x * inv_h) as usize).min(self.nx - 1);
        let j = ((p.y * inv_h) as usize).min(self.ny - 1);
        (i, j)
    }

    /// World position of the centre of cell `(i, j)`.
    #[inline]
    #[must_use]
    pub fn cell_centre(&self, i: usize, j: usize) -> Vector {
        Vector::new((i as Real + 0.5) * self.h, (j as Real + 0.5) * self.h)
    }
}

/// Where the values of a field sit within each cell of a [`GridShape`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Lattice {
    /// Cell centres: `nx x ny` values (temperature, pressure, divergence).
    Centre,
    /// Vertical faces, the x velocity `u`: `(nx + 1) x ny` values.
    FaceX,
    /// Horizontal faces, the y velocity `v`: `nx x (ny + 1)` values.
    FaceY,
    /// Cell corners: `(nx + 1) x (ny + 1)` values (vorticity of a MAC field).
    Node,
}

impl Lattice {
    /// Stored values along x and y for this lattice on `shape`.
    #[inline]
    #[must_use]
    pub fn dims(self, shape: &GridShape) -> (usize, usize) {
        let (nx, ny) = (shape.nx(), shape.ny());
        match self {
            Lattice::Centre => (nx, ny),
            Lattice::FaceX => (nx + 1, ny),
            Lattice::FaceY => (nx, ny + 1),
            Lattice::Node => (nx + 1, ny + 1),
        }
    }

    /// Position of the value `(0, 0)` in cell units: `(0.5, 0.5)` for centres, etc.
    #[inline]
    #[must_use]
    pub fn offset(self) -> (Real, Real) {
        match self {
            Lattice::Centre => (0.5, 0.5),
            Lattice::FaceX => (0.0, 0.5),
            Lattice::FaceY => (0.5, 0.0),
            Lattice::Node => (0.0, 0.0),
        }
    }
}

/// Values on one [`Lattice`] of a grid: `f32`, row-major, row 0 at the bottom (`y` up),
/// index `j * width + i`.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    lattice: Lattice,
    shape: GridShape,
    width: usize,
    height: usize,
    data: Vec<Real>,
}

impl Field {
    /// A field of zeros on `lattice`.
    #[must_use]
    pub fn zeros(shape: GridShape, lattice: Lattice) -> Self {
        Self::filled(shape, lattice, 0.0)
    }

    /// A field with every value set to `value`.
    #[must_use]
    pub fn filled(shape: GridShape, lattice: Lattice, value: Real) -> Self {
        let (width, height) = lattice.dims(&shape);
        Self { lattice, shape, width, height, data: vec![value; width * height] }
    }

    /// A field from row-major data (row 0 at the bottom).
    pub fn from_vec(shape: GridShape, lattice: Lattice, data: Vec<Real>) -> Result<Self, GridError> {
        let (width, height) = lattice.dims(&shape);
        if data.len() != width * height {
            return Err(GridError::BadLength { lattice, expected: width * height, got: data.len() });
        }
        Ok(Self { lattice, shape, width, height, data })
    }

    /// A field whose value at each lattice point is `f(world position)`.
    #[must_use]
    pub fn from_fn(shape: GridShape, lattice: Lattice, mut f: impl FnMut(Vector) -> Real) -> Self {
        let mut field = Self::zeros(shape, lattice);
        for j in 0..field.height {
            for i in 0..field.width {
                let p = field.position(i, j);
                field.data[j * field.width + i] = f(p);
            }
        }
        field
    }

    /// The lattice the values sit on.
    #[inline]
    #[must_use]
    pub fn lattice(&self) -> Lattice {
        self.lattice
    }

    /// The grid this field belongs to.
    #[inline]
    #[must_use]
    pub fn shape(&self) -> &GridShape {
        &self.shape
    }

    /// Values along x.
    #[inline]
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Values along y (rows).
    #[inline]
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row-major values, row 0 at the bottom.
    #[inline]
    #[must_use]
    pub fn as_slice(&self) -> &[Real] {
        &self.data
    }

    /// Mutable row-major values.
    #[inline]
    pub fn as_mut_slice(&mut self) -> &mut [Real] {
        &mut self.data
    }

    /// Index of value `(i, j)` in [`Field::as_slice`].
    #[inline]
    #[must_use]
    pub fn idx(&self, i: usize, j: usize) -> usize {
        debug_assert!(i < self.width && j < self.height);
        j * self.width + i
    }

    /// Value `(i, j)`. Panics when out of range.
    #[inline]
    #[must_use]
    pub fn get(&self, i: usize, j: usize) -> Real {
        self.data[j * self.width + i]
    }

    /// Sets value `(i, j)`. Panics when out of range.
    #[inline]
    pub fn set(&mut self, i: usize, j: usize, value: Real) {
        self.data[j * self.width + i] = value;
    }

    /// Sets every value.
    pub fn fill(&mut self, value: Real) {
        self.data.fill(value);
    }

    /// Copies the values of `other`, which must be on the same lattice and grid.
    pub fn copy_from(&mut self, other: &Field) {
        assert_eq!(
            (self.lattice, self.width, self.height),
            (other.lattice, other.width, other.height),
            "copy_from between different lattices"
        );
        self.data.copy_from_slice(&other.data);
    }

    /// World position of value `(i, j)`.
    #[inline]
    #[must_use]
    pub fn position(&self, i: usize, j: usize) -> Vector {
        let (ox, oy) = self.lattice.offset();
        let h = self.shape.h();
        Vector::new((i as Real + ox) * h, (j as Real + oy) * h)
    }

    /// Largest absolute value (0 for an empty or all-zero field; NaN is skipped).
    #[must_use]
    pub fn max_abs(&self) -> Real {
        self.data.iter().fold(0.0, |m: Real, &x| m.max(x.abs()))
    }

    /// Smallest and largest value (NaN is skipped).
    #[must_use]
    pub fn min_max(&self) -> (Real, Real) {
        self.data.iter().fold((Real::INFINITY, Real::NEG_INFINITY), |(lo, hi), &x| (lo.min(x), hi.max(x)))
    }

    /// The [`Sampler`] of this field (bilinear reads in lattice units).
    #[inline]
    #[must_use]
    pub fn sampler(&self) -> Sampler<'_> {
        Sampler::new(self)
    }

    /// Bilinear sample at world position `p`.
    ///
    /// Positions outside the domain clamp to the edge of the lattice (the value at the
    /// nearest lattice point beyond which no data exists). Infinite coordinates clamp the
    /// same way; a NaN coordinate is treated as 0 (the left or bottom edge), so a sample
    /// is always finite when the field is. Never panics, never reads out of bounds.
    #[inline]
    #[must_use]
    pub fn sample(&self, p: Vector) -> Real {
        let inv_h = self.shape.inv_h();
        self.sampler().sample(p.x * inv_h, p.y * inv_h)
    }

    /// Bilinear sample and the gradient of the bilinear interpolant at `p`, in world
    /// units. Exact for fields linear in `x` and `y`. Clamping as in [`Field::sample`];
    /// where `p` is clamped along an axis the gradient is that of the edge cell.
    #[inline]
    #[must_use]
    pub fn sample_with_gradient(&self, p: Vector) -> (Real, Vector) {
        let inv_h = self.shape.inv_h();
        let sampler = self.sampler();
        let s = sampler.stencil(p.x * inv_h, p.y * inv_h);
        let [f00, f10, f01, f11] = sampler.corners(&s);
        let a = f00 + (f10 - f00) * s.fx;
        let b = f01 + (f11 - f01) * s.fx;
        let dx0 = f10 - f00;
        let dx1 = f11 - f01;
        let gx = (dx0 + (dx1 - dx0) * s.fy) * inv_h;
        let gy = (b - a) * inv_h;
        (a + (b - a) * s.fy, Vector::new(gx, gy))
    }

    /// Gradient of the bilinear interpolant at `p` (see [`Field::sample_with_gradient`]).
    #[inline]
    #[must_use]
    pub fn sample_gradient(&self, p: Vector) -> Vector {
        self.sample_with_gradient(p).1
    }
}
