//! Grid shape, lattices and fields stored on them, with bilinear sampling.

use crate::math::{Real, Vector, Vector3};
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
    #[error("grid size {} is invalid: each axis must be in 2..={max} and {} <= {max_cells}", size_text(*nx, *ny, *nz), if *nz == 1 { "nx*ny" } else { "nx*ny*nz" }, max = MAX_CELLS_PER_AXIS, max_cells = MAX_CELLS)]
    BadSize {
        /// Cells along x.
        nx: usize,
        /// Cells along y.
        ny: usize,
        /// Cells along z (1 for a 2D grid).
        nz: usize,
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

fn size_text(nx: usize, ny: usize, nz: usize) -> String {
    if nz == 1 { format!("{nx} x {ny}") } else { format!("{nx} x {ny} x {nz}") }
}

/// The size of a grid: `nx x ny` square cells (2D) or `nx x ny x nz` cubes (3D) of side
/// `h = 1 / nx`.
///
/// The domain is `[0, 1] x [0, ny * h]` (x `[0, nz * h]` in 3D): its width is always 1.0
/// domain unit, whatever the resolution, so that coefficients given in domain units mean
/// the same at any `nx`. `y` is up in both dimensions. A 2D grid has `nz() == 1` and
/// [`GridShape::is_3d`] false; a 3D grid has at least 2 cells along every axis, so the
/// two can never be confused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridShape {
    nx: usize,
    ny: usize,
    nz: usize,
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
            return Err(GridError::BadSize { nx, ny, nz: 1 });
        }
        Ok(Self { nx, ny, nz: 1, h: 1.0 / nx as Real, inv_h: nx as Real })
    }

    /// A 3D grid of `nx x ny x nz` cubes. Every axis must be in `2..=`[`MAX_CELLS_PER_AXIS`]
    /// and `nx * ny * nz` at most [`MAX_CELLS`]; checked before any allocation, without
    /// overflow.
    ///
    /// ```
    /// let s = ff_grid::GridShape::new_3d(32, 48, 16)?;
    /// assert!(s.is_3d());
    /// assert_eq!((s.n_cells(), s.h()), (32 * 48 * 16, 1.0 / 32.0));
    /// assert!(ff_grid::GridShape::new_3d(32, 48, 1).is_err()); // 2D is `GridShape::new`
    /// # Ok::<(), ff_grid::GridError>(())
    /// ```
    pub fn new_3d(nx: usize, ny: usize, nz: usize) -> Result<Self, GridError> {
        let axis_ok = |n: usize| (2..=MAX_CELLS_PER_AXIS).contains(&n);
        let total_ok = nx.checked_mul(ny).and_then(|c| c.checked_mul(nz)).is_some_and(|c| c <= MAX_CELLS);
        if !(axis_ok(nx) && axis_ok(ny) && axis_ok(nz) && total_ok) {
            return Err(GridError::BadSize { nx, ny, nz });
        }
        Ok(Self { nx, ny, nz, h: 1.0 / nx as Real, inv_h: nx as Real })
    }

    /// Cells along z: 1 for a 2D grid.
    #[inline]
    #[must_use]
    pub fn nz(&self) -> usize {
        self.nz
    }

    /// Whether this is a 3D grid (made by [`GridShape::new_3d`]).
    #[inline]
    #[must_use]
    pub fn is_3d(&self) -> bool {
        self.nz > 1
    }

    /// The number of spatial dimensions, 2 or 3.
    #[inline]
    #[must_use]
    pub fn dim(&self) -> usize {
        if self.is_3d() { 3 } else { 2 }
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

    /// Total number of cells (`nx * ny`, times `nz` in 3D).
    #[inline]
    #[must_use]
    pub fn n_cells(&self) -> usize {
        self.nx * self.ny * self.nz
    }

    /// Domain size in domain units: `(1.0, ny * h, nz * h)` in 3D; `z = 0` in 2D.
    #[inline]
    #[must_use]
    pub fn extent3(&self) -> Vector3 {
        let z = if self.is_3d() { self.nz as Real * self.h } else { 0.0 };
        Vector3::new(self.nx as Real * self.h, self.ny as Real * self.h, z)
    }

    /// Whether `p` lies inside the closed domain box (3D grids). `false` for non-finite `p`.
    #[inline]
    #[must_use]
    pub fn contains3(&self, p: Vector3) -> bool {
        let e = self.extent3();
        p.x >= 0.0 && p.y >= 0.0 && p.z >= 0.0 && p.x <= e.x && p.y <= e.y && p.z <= e.z
    }

    /// The cell holding `p` in a 3D grid, clamped into the grid (NaN coordinates map to 0).
    #[inline]
    #[must_use]
    pub fn cell_of3(&self, p: Vector3) -> (usize, usize, usize) {
        let inv_h = self.inv_h;
        let i = ((p.x * inv_h) as usize).min(self.nx - 1);
        let j = ((p.y * inv_h) as usize).min(self.ny - 1);
        let k = ((p.z * inv_h) as usize).min(self.nz - 1);
        (i, j, k)
    }

    /// World position of the centre of cell `(i, j, k)`.
    #[inline]
    #[must_use]
    pub fn cell_centre3(&self, i: usize, j: usize, k: usize) -> Vector3 {
        let h = self.h;
        Vector3::new((i as Real + 0.5) * h, (j as Real + 0.5) * h, (k as Real + 0.5) * h)
    }

    /// Domain size in the x-y plane: `(1.0, ny * h)`.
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
///
/// Counts below are for a 2D grid; a 3D grid adds a factor `nz` (`nz + 1` for
/// [`Lattice::FaceZ`] and [`Lattice::Node`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Lattice {
    /// Cell centres: `nx x ny` values (temperature, pressure, divergence).
    Centre,
    /// Faces normal to x, the x velocity `u`: `(nx + 1) x ny` values.
    FaceX,
    /// Faces normal to y, the y velocity `v`: `nx x (ny + 1)` values.
    FaceY,
    /// Faces normal to z, the z velocity `w`: `nx x ny x (nz + 1)` values in 3D, none in 2D.
    FaceZ,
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
            Lattice::FaceZ => (nx, ny),
            Lattice::Node => (nx + 1, ny + 1),
        }
    }

    /// Stored values along x, y and z for this lattice on `shape`. In 2D the depth is 1
    /// (0 for [`Lattice::FaceZ`], which has no values there).
    #[inline]
    #[must_use]
    pub fn dims3(self, shape: &GridShape) -> (usize, usize, usize) {
        let (w, h) = self.dims(shape);
        let nz = shape.nz();
        let d = match (shape.is_3d(), self) {
            (false, Lattice::FaceZ) => 0,
            (false, _) => 1,
            (true, Lattice::FaceZ | Lattice::Node) => nz + 1,
            (true, _) => nz,
        };
        (w, h, d)
    }

    /// Position of value `(0, 0, 0)` along z in cell units (0.5 except for z faces and
    /// corners).
    #[inline]
    #[must_use]
    pub fn offset_z(self) -> Real {
        match self {
            Lattice::FaceZ | Lattice::Node => 0.0,
            _ => 0.5,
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
            Lattice::FaceZ => (0.5, 0.5),
            Lattice::Node => (0.0, 0.0),
        }
    }
}

/// Values on one [`Lattice`] of a grid: `f32`, row-major, row 0 at the bottom (`y` up),
/// index `j * width + i` in 2D and `(k * height + j) * width + i` in 3D (z slowest).
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    lattice: Lattice,
    shape: GridShape,
    width: usize,
    height: usize,
    depth: usize,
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
        let (width, height, depth) = lattice.dims3(&shape);
        Self { lattice, shape, width, height, depth, data: vec![value; width * height * depth] }
    }

    /// A field from row-major data (row 0 at the bottom; in 3D, slice 0 first).
    pub fn from_vec(shape: GridShape, lattice: Lattice, data: Vec<Real>) -> Result<Self, GridError> {
        let (width, height, depth) = lattice.dims3(&shape);
        if data.len() != width * height * depth {
            return Err(GridError::BadLength { lattice, expected: width * height * depth, got: data.len() });
        }
        Ok(Self { lattice, shape, width, height, depth, data })
    }

    /// A field whose value at each lattice point is `f(world position)` in the x-y plane
    /// (in 3D, every z slice gets the same values: the field is extruded along z).
    #[must_use]
    pub fn from_fn(shape: GridShape, lattice: Lattice, mut f: impl FnMut(Vector) -> Real) -> Self {
        let mut field = Self::zeros(shape, lattice);
        let plane = field.width * field.height;
        for j in 0..field.height {
            for i in 0..field.width {
                let p = field.position(i, j);
                field.data[j * field.width + i] = f(p);
            }
        }
        for k in 1..field.depth {
            field.data.copy_within(0..plane, k * plane);
        }
        field
    }

    /// A field whose value at each lattice point of a 3D grid is `f(world position)`.
    /// On a 2D grid `f` is called with `z = h / 2` (the plane of the cell centres).
    #[must_use]
    pub fn from_fn3(shape: GridShape, lattice: Lattice, mut f: impl FnMut(Vector3) -> Real) -> Self {
        let mut field = Self::zeros(shape, lattice);
        for k in 0..field.depth {
            for j in 0..field.height {
                for i in 0..field.width {
                    let p = field.position3(i, j, k);
                    let idx = field.idx3(i, j, k);
                    field.data[idx] = f(p);
                }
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

    /// Values along z (slices): 1 in 2D (0 for the empty [`Lattice::FaceZ`] of a 2D grid).
    #[inline]
    #[must_use]
    pub fn depth(&self) -> usize {
        self.depth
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

    /// Index of value `(i, j)` in [`Field::as_slice`] (slice 0 of a 3D field).
    #[inline]
    #[must_use]
    pub fn idx(&self, i: usize, j: usize) -> usize {
        debug_assert!(i < self.width && j < self.height);
        j * self.width + i
    }

    /// Index of value `(i, j, k)` in [`Field::as_slice`].
    #[inline]
    #[must_use]
    pub fn idx3(&self, i: usize, j: usize, k: usize) -> usize {
        debug_assert!(i < self.width && j < self.height && k < self.depth);
        (k * self.height + j) * self.width + i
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

    /// Value `(i, j, k)`. Panics when out of range.
    #[inline]
    #[must_use]
    pub fn get3(&self, i: usize, j: usize, k: usize) -> Real {
        self.data[(k * self.height + j) * self.width + i]
    }

    /// Sets value `(i, j, k)`. Panics when out of range.
    #[inline]
    pub fn set3(&mut self, i: usize, j: usize, k: usize, value: Real) {
        self.data[(k * self.height + j) * self.width + i] = value;
    }

    /// Sets every value.
    pub fn fill(&mut self, value: Real) {
        self.data.fill(value);
    }

    /// Copies the values of `other`, which must be on the same lattice and grid.
    pub fn copy_from(&mut self, other: &Field) {
        assert_eq!(
            (self.lattice, self.width, self.height, self.depth),
            (other.lattice, other.width, other.height, other.depth),
            "copy_from between different lattices"
        );
        self.data.copy_from_slice(&other.data);
    }

    /// World position of value `(i, j)` in the x-y plane.
    #[inline]
    #[must_use]
    pub fn position(&self, i: usize, j: usize) -> Vector {
        let (ox, oy) = self.lattice.offset();
        let h = self.shape.h();
        Vector::new((i as Real + ox) * h, (j as Real + oy) * h)
    }

    /// World position of value `(i, j, k)`.
    #[inline]
    #[must_use]
    pub fn position3(&self, i: usize, j: usize, k: usize) -> Vector3 {
        let (ox, oy) = self.lattice.offset();
        let oz = self.lattice.offset_z();
        let h = self.shape.h();
        Vector3::new((i as Real + ox) * h, (j as Real + oy) * h, (k as Real + oz) * h)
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

    /// The [`Sampler`] of this field (bilinear or trilinear reads in lattice units).
    #[inline]
    #[must_use]
    pub fn sampler(&self) -> Sampler<'_> {
        Sampler::new(self)
    }

    /// Bilinear sample at world position `p` (slice 0 of a 3D field).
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

    /// Trilinear sample of a 3D field at world position `p`, clamped as
    /// [`Field::sample`]. On a 2D field it is the bilinear sample at `(p.x, p.y)`.
    #[inline]
    #[must_use]
    pub fn sample3(&self, p: Vector3) -> Real {
        let inv_h = self.shape.inv_h();
        if !self.shape.is_3d() {
            return self.sampler().sample(p.x * inv_h, p.y * inv_h);
        }
        self.sampler().sample3(p.x * inv_h, p.y * inv_h, p.z * inv_h)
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

    /// Trilinear sample of a 3D field and the gradient of the trilinear interpolant at
    /// `p`, in world units. Exact for fields linear in `x`, `y` and `z`; clamping as in
    /// [`Field::sample3`]. Only for 3D fields.
    #[inline]
    #[must_use]
    pub fn sample_with_gradient3(&self, p: Vector3) -> (Real, Vector3) {
        debug_assert!(self.shape.is_3d(), "sample_with_gradient3 on a 2D field");
        let inv_h = self.shape.inv_h();
        let sampler = self.sampler();
        let s = sampler.stencil3(p.x * inv_h, p.y * inv_h, p.z * inv_h);
        let c = sampler.corners3(&s);
        let (fx, fy, fz) = (s.fx, s.fy, s.fz);
        // Along x on the four edges (y, z) = 00, 10, 01, 11.
        let e = |a: Real, b: Real| a + (b - a) * fx;
        let (e00, e10, e01, e11) = (e(c[0], c[1]), e(c[2], c[3]), e(c[4], c[5]), e(c[6], c[7]));
        let (d00, d10, d01, d11) = (c[1] - c[0], c[3] - c[2], c[5] - c[4], c[7] - c[6]);
        // Along y on the two faces z = 0, 1.
        let f0 = e00 + (e10 - e00) * fy;
        let f1 = e01 + (e11 - e01) * fy;
        let gx0 = d00 + (d10 - d00) * fy;
        let gx1 = d01 + (d11 - d01) * fy;
        let gy0 = e10 - e00;
        let gy1 = e11 - e01;
        let value = f0 + (f1 - f0) * fz;
        let gx = (gx0 + (gx1 - gx0) * fz) * inv_h;
        let gy = (gy0 + (gy1 - gy0) * fz) * inv_h;
        let gz = (f1 - f0) * inv_h;
        (value, Vector3::new(gx, gy, gz))
    }

    /// Gradient of the bilinear interpolant at `p` (see [`Field::sample_with_gradient`]).
    #[inline]
    #[must_use]
    pub fn sample_gradient(&self, p: Vector) -> Vector {
        self.sample_with_gradient(p).1
    }
}
