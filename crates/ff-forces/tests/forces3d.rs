//! The force laws in 3D (MODEL.md, "In three dimensions"): the same bounds as in 2D, with
//! the literal cross products, and the 3D force pipeline (gather, neighbours, forces).

use ff_forces::{
    D3, Drag, FluidView, ForceSet, Lift, NeighbourGrid, NewSpark, PairMember, SparkForce, SparkSet,
    SparkVorticity, Vector3, sphere_volume,
};
use ff_grid::{Field, GridShape, Lattice, MacGrid, StepContext};
use proptest::prelude::*;

fn log_uniform(lo: f32, hi: f32) -> impl Strategy<Value = f32> {
    (lo.ln()..hi.ln()).prop_map(f32::exp)
}

fn vec3_in(lo: f32, hi: f32) -> impl Strategy<Value = Vector3> {
    (lo..hi, lo..hi, lo..hi).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

proptest! {
    #[test]
    fn drag_opposes_and_never_reverses_in_3d(
        d in vec3_in(-20.0, 20.0),
        radius in log_uniform(1e-4, 0.1),
        inv_mass in log_uniform(1e-3, 1e3),
        k_dt in log_uniform(1e-6, 1e6),
        dt in log_uniform(1e-3, 1.0),
    ) {
        let drag = Drag { k_drag: k_dt / dt };
        let a = drag.acceleration(d, radius, inv_mass, dt);
        prop_assert!(a.is_finite());
        prop_assert!(a.dot(d) <= 0.0, "a = {a}, d = {d}");
        let after = d + a * dt;
        prop_assert!(after.length() <= d.length() * (1.0 + 1e-6), "|{after}| > |{d}|");
        prop_assert!(after.dot(d) >= -1e-5 * d.length_squared(), "reversed: {after} vs {d}");
        // Along d only: drag never turns the relative velocity.
        prop_assert!(a.cross(d).length() <= 1e-5 * a.length() * d.length() + 1e-30);
    }

    #[test]
    fn lift_is_the_literal_cross_product_perpendicular_to_the_relative_velocity(
        d in vec3_in(-10.0, 10.0),
        w in vec3_in(-100.0, 100.0),
        radius in 1e-3f32..0.05,
        t in 0.0f32..=1.0,
        inv_mass in log_uniform(1e-2, 1e2),
        k_lift in log_uniform(1.0, 1e7),
    ) {
        let a = Lift { k_lift }.acceleration(d, w, radius, t, inv_mass);
        prop_assert!(a.is_finite());
        let scale = a.length() * d.length() + 1e-30;
        prop_assert!(a.dot(d).abs() <= 1e-4 * scale, "not perpendicular to d: {a} . {d}");
        prop_assert!(a.dot(w).abs() <= 1e-4 * (a.length() * w.length() + 1e-30));
        // a = -k V T (d x w) / m, bounded by |d| |w| k V T / m.
        let k = k_lift * sphere_volume(radius) * t * inv_mass;
        let expect = -d.cross(w) * k;
        prop_assert!((a - expect).length() <= 1e-4 * expect.length() + 1e-30);
        prop_assert!(a.length() <= k * d.length() * w.length() * (1.0 + 1e-4) + 1e-30);
    }

    #[test]
    fn spark_vorticity_is_perpendicular_to_n_and_bounded_in_3d(
        p_i in vec3_in(0.0, 1.0),
        offset in vec3_in(-0.01, 0.01),
        v_i in vec3_in(-2.0, 2.0),
        v_j in vec3_in(-2.0, 2.0),
        inv_i in log_uniform(1e-2, 1e2),
        inv_j in log_uniform(1e-2, 1e2),
        eta in 0.0f32..2.0,
        t in 0.0f32..=1.0,
        eps_vort in 0.0f32..5.0,
        rho in 0.0f32..3.0,
    ) {
        prop_assume!(offset != Vector3::ZERO);
        let f = SparkVorticity { eps_vort, rho, ..Default::default() };
        let me = PairMember { position: p_i, velocity: v_i, inv_mass: inv_i };
        let other = PairMember { position: p_i + offset, velocity: v_j, inv_mass: inv_j };
        let a = f.acceleration(me, other, eta, t);
        prop_assert!(a.is_finite());
        let dp = other.position - me.position;
        let n = dp.normalize_or_zero();
        let w = dp.cross(v_j - v_i);
        let bound = eps_vort * rho * eta * t * inv_i;
        prop_assert!(a.dot(n).abs() <= 1e-5 * a.length() + 1e-30, "not perpendicular to N");
        prop_assert!(a.length() <= bound * (1.0 + 1e-5) + 1e-30);
        if w.length() > 0.0 && n != Vector3::ZERO {
            // w is perpendicular to dp, so N x w/|w| has unit length: full strength.
            let expect = n.cross(w / w.length()) * bound;
            prop_assert!((a - expect).length() <= 1e-4 * bound + 1e-30, "{a} vs {expect}");
        } else {
            prop_assert_eq!(a, Vector3::ZERO);
        }
    }
}

/// A 3D spark in a solid-body rotation about the z axis: the gathered velocity and curl are
/// the field's, and the built-in forces move it as in the plane (no z component appears).
#[test]
fn the_3d_pipeline_gathers_velocity_and_curl_and_stays_in_plane_for_planar_flow() {
    let shape = GridShape::new_3d(24, 24, 12).unwrap();
    let c = Vector3::new(0.5, 0.5, 0.25);
    let velocity = MacGrid::from_fn3(shape, |p| Vector3::new(-(p.y - c.y), p.x - c.x, 0.0));
    let temperature = Field::from_fn3(shape, Lattice::Centre, |p| 5.0 * (1.0 - p.y));
    let fluid = FluidView { velocity: &velocity, temperature: &temperature, t_max: 5.0 };
    let mut sparks: SparkSet<D3> = SparkSet::new();
    for (id, x) in [(0, 0.3), (1, 0.31), (2, 0.7)] {
        sparks.push(NewSpark {
            id,
            position: Vector3::new(x, 0.4, 0.25),
            velocity: Vector3::new(0.0, 0.1, 0.0),
            radius: 0.004,
            eta: 1.0,
        });
    }
    let mut forces = ff_sim_free_preset();
    let accel = forces.compute(&StepContext::new(shape, 0.1, 7), fluid, &mut sparks).to_vec();
    for (i, a) in accel.iter().enumerate() {
        assert!(a.is_finite(), "spark {i}: {a}");
        assert!(a.z.abs() <= 1e-6 * a.length().max(1e-6), "spark {i} left the plane: {a}");
    }
    assert!((sparks.temperatures()[0] - 0.6).abs() < 1e-4, "{:?}", sparks.temperatures());
}

/// The built-in forces of the `paper` preset, in 3D.
fn ff_sim_free_preset() -> ForceSet<D3> {
    let forces: Vec<Box<dyn SparkForce<D3>>> = vec![
        Box::new(ff_forces::Airflow::default()),
        Box::new(Drag::default()),
        Box::new(Lift::default()),
        Box::new(ff_forces::VaryingBuoyancy::default()),
        Box::new(SparkVorticity::default()),
    ];
    let mut set = ForceSet::new();
    for f in forces {
        set.push(f);
    }
    set
}

/// The nearest other spark within `radius` by brute force, with the search's semantics.
fn brute_force_nearest_3d(positions: &[Vector3], radius: f32) -> Vec<u32> {
    let r2 = radius * radius;
    (0..positions.len())
        .map(|i| {
            let p = positions[i];
            let mut best: Option<(f32, u32)> = None;
            if p.is_finite() {
                for (j, q) in positions.iter().enumerate() {
                    if j == i || !q.is_finite() {
                        continue;
                    }
                    let d2 = (*q - p).length_squared();
                    if d2 <= r2 && best.is_none_or(|(b, _)| d2 < b) {
                        best = Some((d2, j as u32));
                    }
                }
            }
            best.map_or(ff_forces::NO_NEIGHBOUR, |(_, j)| j)
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// The ring search finds exactly the brute-force nearest neighbour: sparse and
    /// clustered sets, sparks beyond the box, duplicates and radii from a fraction of a
    /// cell to beyond the box.
    #[test]
    fn neighbour_grid_3d_matches_brute_force(
        n in 0usize..400,
        seed in any::<u64>(),
        cluster in 0.02f32..1.0,
        radius in prop_oneof![1e-4f32..0.02, 0.02f32..0.3, 0.3f32..3.0],
        dims in (2usize..20, 2usize..20, 2usize..20),
    ) {
        let shape = GridShape::new_3d(dims.0, dims.1, dims.2).unwrap();
        let e = shape.extent3();
        let mut state = seed;
        let mut next = || {
            state = ff_grid::seed::splitmix64(state);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut positions: Vec<Vector3> = (0..n)
            .map(|_| Vector3::new(next() * e.x, next() * e.y, next() * e.z) * cluster)
            .collect();
        if n > 3 {
            positions[1] = positions[0]; // a duplicate
            positions[2] = Vector3::new(-0.1, e.y * 1.2, 0.5 * e.z); // beyond the box
            positions[3] += Vector3::splat(radius); // about the radius off its own spot
        }
        let mut grid = NeighbourGrid::<D3>::new();
        let mut out = Vec::new();
        grid.find_nearest(&shape, &positions, radius, &mut out);
        prop_assert_eq!(&out, &brute_force_nearest_3d(&positions, radius));
    }
}

/// A million-spark-like density at a smaller scale: many cells, many rings.
#[test]
fn neighbour_grid_3d_matches_brute_force_when_dense() {
    let shape = GridShape::new_3d(32, 32, 32).unwrap();
    let mut state = 7u64;
    let mut next = || {
        state = ff_grid::seed::splitmix64(state);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let positions: Vec<Vector3> =
        (0..6000).map(|_| Vector3::new(next(), 0.6 * next(), next() * next())).collect();
    for radius in [0.005, 1.0 / 32.0, 0.2] {
        let mut grid = NeighbourGrid::<D3>::new();
        let mut out = Vec::new();
        grid.find_nearest(&shape, &positions, radius, &mut out);
        assert_eq!(out, brute_force_nearest_3d(&positions, radius), "radius {radius}");
    }
}
