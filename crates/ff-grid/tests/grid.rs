//! Laws of grid sampling.

use ff_grid::{Field, GridShape, Lattice, MacGrid, Vector};
use proptest::prelude::*;

fn lattice() -> impl Strategy<Value = Lattice> {
    prop_oneof![Just(Lattice::Centre), Just(Lattice::FaceX), Just(Lattice::FaceY), Just(Lattice::Node)]
}

fn coordinate() -> impl Strategy<Value = f32> {
    prop_oneof![
        -0.5f32..1.5,
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(1e30),
        Just(-1e30),
        Just(0.0),
        Just(1.0),
    ]
}

proptest! {
    /// Bilinear sampling is a convex combination: any position, even non-finite, gives a
    /// value within the field's range, and never panics.
    #[test]
    fn samples_stay_within_the_field_range(
        nx in 2usize..40, ny in 2usize..40, lattice in lattice(),
        seed in any::<u32>(), x in coordinate(), y in coordinate(),
    ) {
        let shape = GridShape::new(nx, ny).unwrap();
        let mut k = seed;
        let f = Field::from_fn(shape, lattice, |_| {
            k = k.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (k >> 8) as f32 / (1 << 24) as f32 - 0.5
        });
        let (lo, hi) = f.min_max();
        let (v, g) = f.sample_with_gradient(Vector::new(x, y));
        prop_assert!(v >= lo && v <= hi, "{v} outside [{lo}, {hi}]");
        prop_assert!(g.is_finite());
    }

    /// Linear fields are reproduced exactly (to rounding), with their exact gradient,
    /// anywhere inside the lattice's hull.
    #[test]
    fn linear_fields_and_gradients_are_exact(
        nx in 2usize..30, ny in 2usize..30, lattice in lattice(),
        a in -2.0f32..2.0, b in -2.0f32..2.0, c in -1.0f32..1.0,
        fx in 0.0f32..1.0, fy in 0.0f32..1.0,
    ) {
        let shape = GridShape::new(nx, ny).unwrap();
        let f = Field::from_fn(shape, lattice, |p| a * p.x + b * p.y + c);
        let (w, h) = (f.width(), f.height());
        let p0 = f.position(0, 0);
        let p1 = f.position(w - 1, h - 1);
        let p = p0 + (p1 - p0) * Vector::new(fx, fy);
        let (v, g) = f.sample_with_gradient(p);
        prop_assert!((v - (a * p.x + b * p.y + c)).abs() <= 1e-4);
        prop_assert!((g - Vector::new(a, b)).length() <= 1e-2 * (1.0 + a.abs() + b.abs()));
    }
}

#[test]
fn velocity_components_come_from_their_own_lattices() {
    let shape = GridShape::new(8, 6).unwrap();
    let mut vel = MacGrid::zeros(shape);
    vel.u.set(3, 2, 1.0);
    // u(3, 2) sits at (3h, 2.5h): sampling exactly there gives the face value, and v is 0.
    let h = shape.h();
    let at = vel.sample(Vector::new(3.0 * h, 2.5 * h));
    assert_eq!(at, Vector::new(1.0, 0.0));
    // Half a cell up-right, bilinear weight 1/4 in both directions from that face.
    let mid = vel.sample(Vector::new(3.5 * h, 3.0 * h));
    assert!((mid.x - 0.25).abs() < 1e-6);
}

#[test]
fn curl_of_rotation_and_shear() {
    let shape = GridShape::new(32, 32).unwrap();
    let rot = MacGrid::from_fn(shape, |p| Vector::new(-(p.y - 0.5), p.x - 0.5) * 3.0);
    let shear = MacGrid::from_fn(shape, |p| Vector::new(p.y, 0.0));
    for p in [Vector::new(0.3, 0.4), Vector::new(0.71, 0.12), Vector::new(0.5, 0.5)] {
        assert!((rot.curl(p) - 6.0).abs() < 1e-3);
        assert!((shear.curl(p) + 1.0).abs() < 1e-3);
        let (u, w) = rot.sample_with_curl(p);
        assert_eq!(u, rot.sample(p));
        assert_eq!(w, rot.curl(p));
    }
}

#[test]
fn oversized_and_degenerate_grids_are_rejected_before_allocating() {
    assert!(GridShape::new(0, 10).is_err());
    assert!(GridShape::new(1, 10).is_err());
    assert!(GridShape::new(1_000_000, 1_000_000).is_err());
    assert!(GridShape::new(usize::MAX, 2).is_err());
    assert!(GridShape::new(256, 256).is_ok());
}

#[test]
fn domain_is_one_unit_wide() {
    let s = GridShape::new(128, 64).unwrap();
    assert_eq!(s.extent(), Vector::new(1.0, 0.5));
    assert_eq!(s.cell_of(Vector::new(f32::NAN, 2.0)), (0, 63));
    assert_eq!(s.cell_of(Vector::new(0.999, 0.0)), (127, 0));
}
