//! Scalar and vector types of the whole workspace, and what differs by dimension.
//!
//! Every crate writes its code against [`Real`] and [`Vector`], so that a 3D variant can
//! later swap these aliases (and the few items below that truly depend on the dimension)
//! without touching the numerics around them.

/// The floating-point type of every stored field and spark attribute.
pub type Real = f32;

/// A position, velocity or acceleration in the simulation plane.
pub type Vector = glam::Vec2;

/// The curl of a velocity field. In 2D the curl is the scalar `w_z`; in 3D it would be a
/// vector. This alias is the one place that difference lives.
pub type Curl = Real;

/// Number of spatial dimensions.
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
