//! Sampling at the edges of the domain and beyond: exactly on the last lattice point,
//! one ulp inside and outside, at NaN, at infinities and at +-1e30, on grids whose top
//! edge is not at 1.0. Never a panic, never an out-of-range value.

use ff_grid::{Field, GridShape, Lattice, MacGrid, Vector};

const LATTICES: [Lattice; 4] = [Lattice::Centre, Lattice::FaceX, Lattice::FaceY, Lattice::Node];

/// Grids of every aspect, from the smallest accepted to long thin ones.
const SHAPES: [(usize, usize); 6] = [(2, 2), (3, 7), (7, 3), (64, 16), (1000, 2), (2, 1000)];

/// Coordinates that probe an axis whose far edge is at `extent`.
fn specials(extent: f32, h: f32) -> Vec<f32> {
    vec![
        f32::NAN,
        -f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        1e30,
        -1e30,
        f32::MAX,
        f32::MIN,
        f32::MIN_POSITIVE,
        -f32::MIN_POSITIVE,
        -0.0,
        0.0,
        0.5 * h,
        h,
        extent - 0.5 * h,
        extent.next_down(),
        extent,
        extent.next_up(),
        extent + h,
        1.0,
    ]
}

/// A field of small integers (so every bilinear blend of lattice values is exact).
fn integer_field(shape: GridShape, lattice: Lattice) -> Field {
    let (w, h) = lattice.dims(&shape);
    let data = (0..w * h).map(|k| ((k * 7919) % 23) as f32 - 11.0).collect();
    Field::from_vec(shape, lattice, data).unwrap()
}

#[test]
fn every_sampler_is_finite_and_in_range_at_every_edge_and_beyond() {
    for (nx, ny) in SHAPES {
        let shape = GridShape::new(nx, ny).unwrap();
        let (ex, ey) = (shape.extent().x, shape.extent().y);
        let xs = specials(ex, shape.h());
        let ys = specials(ey, shape.h());
        let fields: Vec<Field> = LATTICES.iter().map(|&l| integer_field(shape, l)).collect();
        let mut vel = MacGrid::zeros(shape);
        vel.u = fields[1].clone();
        vel.v = fields[2].clone();
        for &x in &xs {
            for &y in &ys {
                let p = Vector::new(x, y);
                for f in &fields {
                    let (lo, hi) = f.min_max();
                    let s = f.sample(p);
                    let (sg, g) = f.sample_with_gradient(p);
                    let at = format!("{nx}x{ny} {:?} at ({x}, {y})", f.lattice());
                    assert!(s >= lo && s <= hi, "{at}: {s} outside [{lo}, {hi}]");
                    assert_eq!(s.to_bits(), sg.to_bits(), "{at}: sample and sample_with_gradient differ");
                    assert!(g.is_finite(), "{at}: gradient {g}");
                    assert_eq!(f.sample_gradient(p), g, "{at}");
                }
                let u = vel.sample(p);
                let (u2, w) = vel.sample_with_curl(p);
                assert!(u.is_finite() && w.is_finite(), "{nx}x{ny} at ({x}, {y}): {u} {w}");
                assert_eq!(u, u2);
                assert_eq!(w.to_bits(), vel.curl(p).to_bits());
                let (i, j) = shape.cell_of(p);
                assert!(i < nx && j < ny, "{nx}x{ny}: cell_of({x}, {y}) = ({i}, {j})");
                let inside = x >= 0.0 && y >= 0.0 && x <= ex && y <= ey;
                assert_eq!(shape.contains(p), inside, "{nx}x{ny}: contains({x}, {y})");
            }
        }
    }
}

/// Sampling at a lattice point returns its stored value, including the points on the far
/// edges (where the stencil's lower-left index is clamped one short) and the corners:
/// exactly where `h` is a power of two (the point's position is then exact), to rounding
/// of the position otherwise.
#[test]
fn lattice_points_on_the_edges_sample_to_their_stored_values() {
    for (nx, ny) in SHAPES {
        let shape = GridShape::new(nx, ny).unwrap();
        for lattice in LATTICES {
            let f = integer_field(shape, lattice);
            let (w, h) = (f.width(), f.height());
            // A position off by a few ulps is off by a few `EPSILON * width` cells, and
            // neighbouring values differ by at most 22.
            let tol = if nx.is_power_of_two() { 0.0 } else { 22.0 * 4.0 * f32::EPSILON * w.max(h) as f32 };
            let edge_i = [0, 1, w / 2, w - 2, w - 1];
            let edge_j = [0, 1, h / 2, h - 2, h - 1];
            for &i in &edge_i {
                for &j in &edge_j {
                    let p = f.position(i, j);
                    let (got, want) = (f.sample(p), f.get(i, j));
                    assert!(
                        (got - want).abs() <= tol,
                        "{nx}x{ny} {lattice:?} ({i}, {j}) at {p}: {got} != {want}"
                    );
                }
            }
            // Beyond the far corner the sample clamps to the corner's value.
            let far = f.position(w - 1, h - 1) + Vector::splat(5.0 * shape.h());
            assert_eq!(f.sample(far), f.get(w - 1, h - 1), "{nx}x{ny} {lattice:?}");
            assert_eq!(f.sample(Vector::splat(f32::INFINITY)), f.get(w - 1, h - 1));
            // Before the first point (and at NaN, which reads as 0) the first value.
            assert_eq!(f.sample(Vector::splat(-1e30)), f.get(0, 0), "{nx}x{ny} {lattice:?}");
            assert_eq!(f.sample(Vector::splat(f32::NAN)), f.get(0, 0), "{nx}x{ny} {lattice:?}");
        }
    }
}

/// The largest grids the shape accepts sample without reading out of bounds at their far
/// edges (index arithmetic at `MAX_CELLS`, where an `f32` cell coordinate is no longer
/// exact).
#[test]
fn the_largest_accepted_grids_sample_at_their_far_edges() {
    for (nx, ny) in
        [(ff_grid::MAX_CELLS_PER_AXIS, ff_grid::MAX_CELLS / ff_grid::MAX_CELLS_PER_AXIS), (1 << 12, 1 << 12)]
    {
        let shape = GridShape::new(nx, ny).unwrap();
        let f = Field::filled(shape, Lattice::Centre, 1.0);
        let e = shape.extent();
        for p in
            [e, Vector::new(e.x.next_down(), e.y.next_down()), Vector::new(e.x, 0.0), Vector::new(0.0, e.y)]
        {
            assert_eq!(f.sample(p), 1.0, "{nx}x{ny} at {p}");
            assert_eq!(f.sample_gradient(p), Vector::ZERO, "{nx}x{ny} at {p}");
        }
        let (i, j) = shape.cell_of(e);
        assert_eq!((i, j), (nx - 1, ny - 1));
    }
}
