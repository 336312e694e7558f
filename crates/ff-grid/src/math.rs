//! Scalar and vector types of the whole workspace, and what differs by dimension.
//!
//! The 2D kernels are written against [`Real`] and [`Vector`], the 3D kernels against
//! [`Vector3`]; code written once for both dimensions is generic over
//! [`Dim`](crate::Dim) and uses `D::Vector` and `D::Curl`.

/// The floating-point type of every stored field and spark attribute.
pub type Real = f32;

/// A position, velocity or acceleration in the 2D simulation plane.
pub type Vector = glam::Vec2;

/// A position, velocity or acceleration in 3D.
pub type Vector3 = glam::Vec3;

/// The curl of a 2D velocity field: the scalar `w_z`. In 3D the curl is a [`Vector3`]
/// (`D::Curl` in code written for both dimensions).
pub type Curl = Real;

/// Number of spatial dimensions of the 2D kernels ([`SpaceVector::DIM`](crate::SpaceVector::DIM) in
/// generic code).
pub const DIM: usize = 2;

/// The unit vector pointing up (against gravity), `y_hat` in the paper's equations.
pub const UP: Vector = Vector::Y;

/// Cross product of a planar vector with a curl (`d x (w_z z_hat)` in 3D notation):
/// `w_z (d_y, -d_x)`. Perpendicular to `d`, with magnitude `|d| |w_z|`.
#[inline]
#[must_use]
pub fn cross_curl(d: Vector, w: Curl) -> Vector {
    Vector::new(w * d.y, -w * d.x)
}

/// The scalar 2D cross product `a x b = a_x b_y - a_y b_x` (the z component of the 3D
/// cross product of two in-plane vectors).
#[inline]
#[must_use]
pub fn cross(a: Vector, b: Vector) -> Curl {
    a.x * b.y - a.y * b.x
}
