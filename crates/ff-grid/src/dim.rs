//! The dimension as a type: [`D2`] and [`D3`], and the few operations that differ.
//!
//! Grids carry their dimension as data ([`GridShape::is_3d`]): a field is an array either
//! way, and each grid kernel picks its 2D or 3D stencil once per pass. Sparks are
//! different: they are millions of small vectors, touched many times per step, so their
//! store and every law that reads them is generic over `D: Dim`, where the dimension *is*
//! the vector type: [`D2`] is `glam::Vec2`, [`D3`] is `glam::Vec3`. The 2D code keeps its
//! 8-byte vectors and its exact arithmetic; the 3D code is the same source,
//! monomorphised. What truly depends on the dimension (the curl's type, the cross
//! products, the MAC sampling) is in this trait, once.
//!
//! ```
//! use ff_grid::{D2, D3, Dim, SpaceVector};
//!
//! // A law written once: a push along `UP`, scaled by the speed, for both dimensions.
//! fn push<D: Dim>(v: D) -> D {
//!     D::UP * v.length()
//! }
//! assert_eq!(push::<D2>(glam::Vec2::new(3.0, 4.0)), glam::Vec2::new(0.0, 5.0));
//! assert_eq!(push::<D3>(glam::Vec3::new(0.0, 3.0, 4.0)), glam::Vec3::new(0.0, 5.0, 0.0));
//! ```

use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

use crate::field::{Field, GridShape};
use crate::mac::MacGrid;
use crate::math::{self, Real, Vector, Vector3};

/// A 2D or 3D vector of [`Real`]: the operations every [`Dim`] has. Implemented for `glam::Vec2`
/// and `glam::Vec3`; every method is glam's own, so generic code gives the same bits as
/// code written against the concrete type.
pub trait SpaceVector:
    Copy
    + Default
    + Debug
    + PartialEq
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Neg<Output = Self>
    + Mul<Real, Output = Self>
    + Mul<Self, Output = Self>
    + Div<Real, Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign<Real>
{
    /// Number of components.
    const DIM: usize;
    /// All components zero.
    const ZERO: Self;
    /// The unit vector along x.
    const X: Self;
    /// The unit vector along y (up).
    const Y: Self;
    /// Dot product.
    fn dot(self, other: Self) -> Real;
    /// Euclidean length.
    fn length(self) -> Real;
    /// Squared length.
    fn length_squared(self) -> Real;
    /// `self / |self|`, or zero when that is not finite.
    fn normalize_or_zero(self) -> Self;
    /// Whether every component is finite.
    fn is_finite(self) -> bool;
    /// Every component `v`.
    fn splat(v: Real) -> Self;
    /// Component-wise minimum.
    fn min(self, other: Self) -> Self;
    /// Component-wise maximum.
    fn max(self, other: Self) -> Self;
    /// Component `axis` (0 = x, 1 = y, 2 = z). Panics when `axis >= DIM`.
    fn axis(self, axis: usize) -> Real;
    /// A vector from its components, `f(0)`, `f(1)` (, `f(2)`).
    fn from_fn(f: impl FnMut(usize) -> Real) -> Self;
    /// The vector in 3D (`z = 0` for a 2D vector).
    fn to_vec3(self) -> Vector3;
    /// The vector from a 3D one (a 2D vector drops `z`).
    fn from_vec3(v: Vector3) -> Self;
}

macro_rules! space_vector {
    ($t:ty, $n:expr, [$($c:ident),+]) => {
        impl SpaceVector for $t {
            const DIM: usize = $n;
            const ZERO: Self = <$t>::ZERO;
            const X: Self = <$t>::X;
            const Y: Self = <$t>::Y;
            #[inline(always)]
            fn dot(self, other: Self) -> Real {
                <$t>::dot(self, other)
            }
            #[inline(always)]
            fn length(self) -> Real {
                <$t>::length(self)
            }
            #[inline(always)]
            fn length_squared(self) -> Real {
                <$t>::length_squared(self)
            }
            #[inline(always)]
            fn normalize_or_zero(self) -> Self {
                <$t>::normalize_or_zero(self)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
            #[inline(always)]
            fn splat(v: Real) -> Self {
                <$t>::splat(v)
            }
            #[inline(always)]
            fn min(self, other: Self) -> Self {
                <$t>::min(self, other)
            }
            #[inline(always)]
            fn max(self, other: Self) -> Self {
                <$t>::max(self, other)
            }
            #[inline(always)]
            fn axis(self, axis: usize) -> Real {
                self[axis]
            }
            #[inline(always)]
            fn from_fn(mut f: impl FnMut(usize) -> Real) -> Self {
                let mut i = 0;
                $( let $c = f(i); i += 1; )+
                let _ = i;
                <$t>::new($($c),+)
            }
            #[inline(always)]
            fn to_vec3(self) -> Vector3 {
                space_vector!(@to3 self, $($c),+)
            }
            #[inline(always)]
            fn from_vec3(v: Vector3) -> Self {
                <$t>::new($(v.$c),+)
            }
        }
    };
    (@to3 $s:ident, x, y) => { Vector3::new($s.x, $s.y, 0.0) };
    (@to3 $s:ident, x, y, z) => { $s };
}

space_vector!(glam::Vec2, 2, [x, y]);
space_vector!(glam::Vec3, 3, [x, y, z]);

mod sealed {
    pub trait Sealed {}
    impl Sealed for glam::Vec2 {}
    impl Sealed for glam::Vec3 {}
}

/// A spatial dimension, named by its vector type: [`D2`] (`glam::Vec2`) or [`D3`]
/// (`glam::Vec3`). Sealed: the two implementations are all there is.
///
/// Naming a dimension by its vector type lets the compiler infer it from the data: a
/// spark pushed with a `Vec3` position makes a 3D spark set, with no annotation.
pub trait Dim: sealed::Sealed + SpaceVector {
    /// `"2d"` or `"3d"`, as scenes and reports name it.
    const NAME: &'static str;
    /// The curl of a velocity field: a scalar `w_z` in 2D, a vector in 3D.
    type Curl: Copy + Default + Debug + PartialEq + Send + Sync + 'static;
    /// Up (against gravity), `y_hat` in both dimensions.
    const UP: Self;

    /// Whether `shape` is a grid of this dimension.
    #[inline]
    #[must_use]
    fn matches(shape: &GridShape) -> bool {
        shape.dim() == Self::DIM
    }
    /// The domain's size in domain units.
    fn extent(shape: &GridShape) -> Self;
    /// Whether `p` lies inside the closed domain. `false` for non-finite `p`.
    fn contains(shape: &GridShape, p: Self) -> bool;
    /// The linear index (`(k ny + j) nx + i`) of the cell holding `p`, clamped into the
    /// grid (NaN coordinates map to 0).
    fn cell_index(shape: &GridShape, p: Self) -> usize;
    /// The centre of the cell with linear index `cell`.
    fn cell_centre(shape: &GridShape, cell: usize) -> Self;
    /// Bilinear (2D) or trilinear (3D) sample of `field` at `p`.
    fn sample(field: &Field, p: Self) -> Real;
    /// The MAC velocity at `p`.
    fn velocity(mac: &MacGrid, p: Self) -> Self;
    /// The MAC velocity and its curl at `p`, from the gradients of the interpolants.
    fn velocity_and_curl(mac: &MacGrid, p: Self) -> (Self, Self::Curl);
    /// The curl `a x b` of two vectors (the scalar `a_x b_y - a_y b_x` in 2D).
    fn cross(a: Self, b: Self) -> Self::Curl;
    /// `d x w` of a vector with a curl: `w_z (d_y, -d_x)` in 2D.
    fn cross_curl(d: Self, w: Self::Curl) -> Self;
    /// `|w|`.
    fn curl_length(w: Self::Curl) -> Real;
    /// `n x (w / |w|)`: perpendicular to `n` and to `w`; zero when `|w|` is 0 or NaN.
    /// In 2D `sign(w_z) (n_y, -n_x)`.
    fn cross_unit_curl(n: Self, w: Self::Curl) -> Self;
    /// A curl as three components (`(0, 0, w_z)` in 2D).
    fn curl_to_vec3(w: Self::Curl) -> Vector3;
    /// `s` as 2D vectors, when this is [`D2`]: how a generic caller reaches a kernel
    /// written for one dimension (a neighbour search, a renderer) without a copy.
    fn as_2d(s: &[Self]) -> Option<&[Vector]>;
    /// `s` as 3D vectors, when this is [`D3`].
    fn as_3d(s: &[Self]) -> Option<&[Vector3]>;
}

/// Two dimensions: `Vec2` vectors, scalar curl, bilinear sampling.
pub type D2 = glam::Vec2;

/// Three dimensions: `Vec3` vectors and curls, trilinear sampling.
pub type D3 = glam::Vec3;

impl Dim for D2 {
    const NAME: &'static str = "2d";
    type Curl = Real;
    const UP: Vector = math::UP;

    #[inline]
    fn extent(shape: &GridShape) -> Vector {
        shape.extent()
    }
    #[inline]
    fn contains(shape: &GridShape, p: Vector) -> bool {
        shape.contains(p)
    }
    #[inline]
    fn cell_index(shape: &GridShape, p: Vector) -> usize {
        let (i, j) = shape.cell_of(p);
        j * shape.nx() + i
    }
    #[inline]
    fn cell_centre(shape: &GridShape, cell: usize) -> Vector {
        shape.cell_centre(cell % shape.nx(), cell / shape.nx())
    }
    #[inline]
    fn sample(field: &Field, p: Vector) -> Real {
        field.sample(p)
    }
    #[inline]
    fn velocity(mac: &MacGrid, p: Vector) -> Vector {
        mac.sample(p)
    }
    #[inline]
    fn velocity_and_curl(mac: &MacGrid, p: Vector) -> (Vector, Real) {
        mac.sample_with_curl(p)
    }
    #[inline]
    fn cross(a: Vector, b: Vector) -> Real {
        math::cross(a, b)
    }
    #[inline]
    fn cross_curl(d: Vector, w: Real) -> Vector {
        math::cross_curl(d, w)
    }
    #[inline]
    fn curl_length(w: Real) -> Real {
        w.abs()
    }
    #[inline]
    fn cross_unit_curl(n: Vector, w: Real) -> Vector {
        if w == 0.0 || w.is_nan() {
            return Vector::ZERO;
        }
        Vector::new(n.y, -n.x) * w.signum()
    }
    #[inline]
    fn curl_to_vec3(w: Real) -> Vector3 {
        Vector3::new(0.0, 0.0, w)
    }
    #[inline]
    fn as_2d(s: &[Self]) -> Option<&[Vector]> {
        Some(s)
    }
    #[inline]
    fn as_3d(_: &[Self]) -> Option<&[Vector3]> {
        None
    }
}

impl Dim for D3 {
    const NAME: &'static str = "3d";
    type Curl = Vector3;
    const UP: Vector3 = Vector3::Y;

    #[inline]
    fn extent(shape: &GridShape) -> Vector3 {
        shape.extent3()
    }
    #[inline]
    fn contains(shape: &GridShape, p: Vector3) -> bool {
        shape.contains3(p)
    }
    #[inline]
    fn cell_index(shape: &GridShape, p: Vector3) -> usize {
        let (i, j, k) = shape.cell_of3(p);
        (k * shape.ny() + j) * shape.nx() + i
    }
    #[inline]
    fn cell_centre(shape: &GridShape, cell: usize) -> Vector3 {
        let (nx, ny) = (shape.nx(), shape.ny());
        shape.cell_centre3(cell % nx, (cell / nx) % ny, cell / (nx * ny))
    }
    #[inline]
    fn sample(field: &Field, p: Vector3) -> Real {
        field.sample3(p)
    }
    #[inline]
    fn velocity(mac: &MacGrid, p: Vector3) -> Vector3 {
        mac.sample3(p)
    }
    #[inline]
    fn velocity_and_curl(mac: &MacGrid, p: Vector3) -> (Vector3, Vector3) {
        mac.sample_with_curl3(p)
    }
    #[inline]
    fn cross(a: Vector3, b: Vector3) -> Vector3 {
        a.cross(b)
    }
    #[inline]
    fn cross_curl(d: Vector3, w: Vector3) -> Vector3 {
        d.cross(w)
    }
    #[inline]
    fn curl_length(w: Vector3) -> Real {
        w.length()
    }
    #[inline]
    fn cross_unit_curl(n: Vector3, w: Vector3) -> Vector3 {
        let len = w.length();
        if len == 0.0 || len.is_nan() {
            return Vector3::ZERO;
        }
        n.cross(w / len)
    }
    #[inline]
    fn curl_to_vec3(w: Vector3) -> Vector3 {
        w
    }
    #[inline]
    fn as_2d(_: &[Self]) -> Option<&[Vector]> {
        None
    }
    #[inline]
    fn as_3d(s: &[Self]) -> Option<&[Vector3]> {
        Some(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_2d_forms_are_the_3d_forms_in_the_plane() {
        let (d, w) = (Vector::new(0.3, -1.2), 0.7);
        let c3 = D3::cross_curl(d.to_vec3(), D2::curl_to_vec3(w));
        assert_eq!(D2::cross_curl(d, w).to_vec3(), c3);
        let (a, b) = (Vector::new(1.5, 0.25), Vector::new(-0.5, 2.0));
        assert_eq!(D2::curl_to_vec3(D2::cross(a, b)), D3::cross(a.to_vec3(), b.to_vec3()));
        let n = Vector::new(0.6, 0.8);
        let u3 = D3::cross_unit_curl(n.to_vec3(), D2::curl_to_vec3(-3.0));
        assert_eq!(D2::cross_unit_curl(n, -3.0).to_vec3(), u3);
        assert_eq!(D3::cross_unit_curl(n.to_vec3(), Vector3::ZERO), Vector3::ZERO);
    }

    #[test]
    fn cell_index_and_centre_round_trip() {
        let s3 = GridShape::new_3d(5, 4, 3).unwrap();
        for cell in 0..s3.n_cells() {
            assert_eq!(D3::cell_index(&s3, D3::cell_centre(&s3, cell)), cell);
        }
        let s2 = GridShape::new(5, 4).unwrap();
        for cell in 0..s2.n_cells() {
            assert_eq!(D2::cell_index(&s2, D2::cell_centre(&s2, cell)), cell);
        }
        assert!(D3::matches(&s3) && D2::matches(&s2) && !D2::matches(&s3));
    }
}
