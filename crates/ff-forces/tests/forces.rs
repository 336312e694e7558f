//! Laws, contracts and determinism of the spark forces, the neighbour search and the
//! spark store.

use fireflake_tests::alloc::CountingAlloc;

use ff_forces::{
    Airflow, Buoyancy, Drag, FluidView, ForceContext, ForceSet, Lift, MassModel, NO_NEIGHBOUR, NeighbourGrid,
    NewSpark, PairMember, ReorderScratch, SparkForce, SparkSet, SparkStateMut, SparkVorticity,
    VaryingBuoyancy, Vector, sphere_volume,
};
use ff_grid::{Field, GridShape, Lattice, MacGrid, StepContext};
use proptest::prelude::*;

// ---------------------------------------------------------------------------------------
// Helpers

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// Allocations made on the current thread so far, to prove a warm step allocates nothing.
fn allocations_on_this_thread() -> u64 {
    fireflake_tests::alloc::counters().allocations
}

/// Test data from the workspace's one SplitMix64, mapped to floats.
struct Rng(ff_grid::seed::SplitMix64);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(ff_grid::seed::SplitMix64::new(seed))
    }

    /// Uniform in [lo, hi).
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.0.next_unit()
    }

    fn vector(&mut self, lo: f32, hi: f32) -> Vector {
        Vector::new(self.range(lo, hi), self.range(lo, hi))
    }
}

/// A grid with random face velocities and cell temperatures.
struct Flame {
    velocity: MacGrid,
    temperature: Field,
    t_max: f32,
}

impl Flame {
    /// A smooth swirling plume, hot at the bottom.
    fn plume(shape: GridShape) -> Self {
        let velocity = MacGrid::from_fn(shape, |p| {
            let q = p - Vector::splat(0.5);
            Vector::new(-q.y, q.x) * 2.0 + Vector::new(0.0, 0.6) * (1.0 - 4.0 * q.x * q.x)
        });
        let temperature = Field::from_fn(shape, Lattice::Centre, |p| 6.0 * (1.0 - p.y) - 0.5);
        Self { velocity, temperature, t_max: 5.0 }
    }

    /// Random values on every face and cell.
    fn random(shape: GridShape, rng: &mut Rng, speed: f32) -> Self {
        let mut velocity = MacGrid::zeros(shape);
        for x in velocity.u.as_mut_slice().iter_mut().chain(velocity.v.as_mut_slice()) {
            *x = rng.range(-speed, speed);
        }
        let mut temperature = Field::zeros(shape, Lattice::Centre);
        for x in temperature.as_mut_slice() {
            *x = rng.range(-2.0, 10.0);
        }
        Self { velocity, temperature, t_max: rng.range(0.5, 10.0) }
    }

    fn view(&self) -> FluidView<'_> {
        FluidView { velocity: &self.velocity, temperature: &self.temperature, t_max: self.t_max }
    }
}

fn random_sparks(rng: &mut Rng, n: usize, lo: f32, hi: f32, speed: f32) -> SparkSet {
    let mut sparks = SparkSet::with_capacity(n);
    for id in 0..n as u64 {
        sparks.push(NewSpark {
            id,
            position: rng.vector(lo, hi),
            velocity: rng.vector(-speed, speed),
            radius: rng.range(0.002, 0.006),
            eta: rng.range(0.0, 2.0),
        });
    }
    sparks
}

fn all_forces() -> ForceSet {
    ForceSet::new()
        .with(Airflow::default())
        .with(Drag::default())
        .with(Lift::default())
        .with(Buoyancy::default())
        .with(VaryingBuoyancy::default())
        .with(SparkVorticity::default())
}

/// Each built-in force on its own, named.
fn each_force() -> Vec<Box<dyn SparkForce>> {
    vec![
        Box::new(Airflow::default()),
        Box::new(Drag::default()),
        Box::new(Lift::default()),
        Box::new(Buoyancy::default()),
        Box::new(VaryingBuoyancy::default()),
        Box::new(SparkVorticity::default()),
    ]
}

fn brute_force_nearest(positions: &[Vector], radius: f32) -> Vec<u32> {
    let r2 = radius * radius;
    (0..positions.len())
        .map(|i| {
            let mut best = (f32::INFINITY, NO_NEIGHBOUR);
            if !(radius > 0.0 && radius.is_finite() && positions[i].is_finite()) {
                return NO_NEIGHBOUR;
            }
            for (j, q) in positions.iter().enumerate() {
                if j == i || !q.is_finite() {
                    continue;
                }
                let d2 = (*q - positions[i]).length_squared();
                if d2 <= r2 && (d2, j as u32) < best {
                    best = (d2, j as u32);
                }
            }
            best.1
        })
        .collect()
}

fn bits(v: &[Vector]) -> Vec<(u32, u32)> {
    v.iter().map(|a| (a.x.to_bits(), a.y.to_bits())).collect()
}

fn log_uniform(lo: f32, hi: f32) -> impl Strategy<Value = f32> {
    (lo.ln()..hi.ln()).prop_map(f32::exp)
}

fn vec_in(lo: f32, hi: f32) -> impl Strategy<Value = Vector> {
    (lo..hi, lo..hi).prop_map(|(x, y)| Vector::new(x, y))
}

// ---------------------------------------------------------------------------------------
// Force laws

proptest! {
    #[test]
    fn drag_opposes_and_never_overshoots(
        d in vec_in(-20.0, 20.0),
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
        let tol = 1e-5 * d.length_squared();
        prop_assert!(after.length() <= d.length() * (1.0 + 1e-6), "|{after}| > |{d}|");
        prop_assert!(after.dot(d) >= -tol, "reversed: {after} vs {d}");
        // And it is the exact solution of dd/dt = -c |d| d over the step.
        let c = f64::from(drag.k_drag) * f64::from(radius).powi(2) * f64::from(inv_mass);
        let exact = 1.0 / (1.0 + c * f64::from(d.length()) * f64::from(dt));
        let expect = d * exact as f32;
        prop_assert!((after - expect).length() <= 1e-4 * d.length() + 1e-6);
    }

    #[test]
    fn lift_is_perpendicular_with_eq6_magnitude(
        d in vec_in(-10.0, 10.0),
        w in -100.0f32..100.0,
        radius in 1e-3f32..0.05,
        t in 0.0f32..=1.0,
        inv_mass in log_uniform(1e-2, 1e2),
        k_lift in log_uniform(1.0, 1e7),
    ) {
        let lift = Lift { k_lift };
        let a = lift.acceleration(d, w, radius, t, inv_mass);
        prop_assert!(a.is_finite());
        prop_assert!(a.dot(d).abs() <= 1e-5 * a.length() * d.length() + 1e-30);
        let expect = k_lift * sphere_volume(radius) * t * d.length() * w.abs() * inv_mass;
        prop_assert!((a.length() - expect).abs() <= 1e-4 * expect + 1e-30);
        // The sign of eq. 6: a = -k V T (d x w), with d x w = w (d_y, -d_x).
        let dxw = Vector::new(w * d.y, -w * d.x);
        prop_assert!(a.dot(dxw) <= 0.0);
    }

    #[test]
    fn buoyancy_is_vertical_and_proportional_to_t(
        t in 0.0f32..=1.0,
        eta in 0.0f32..4.0,
        inv_mass in log_uniform(1e-2, 1e2),
        k_buoy in -5.0f32..5.0,
    ) {
        for (a, a0, unit) in [
            (Buoyancy { k_buoy }.acceleration::<Vector>(t, inv_mass),
             Buoyancy { k_buoy }.acceleration::<Vector>(0.0, inv_mass),
             Buoyancy { k_buoy }.acceleration::<Vector>(1.0, inv_mass)),
            (VaryingBuoyancy { k_buoy, ..Default::default() }.acceleration::<Vector>(t, eta, inv_mass),
             VaryingBuoyancy { k_buoy, ..Default::default() }.acceleration::<Vector>(0.0, eta, inv_mass),
             VaryingBuoyancy { k_buoy, ..Default::default() }.acceleration::<Vector>(1.0, eta, inv_mass)),
        ] {
            prop_assert_eq!(a.x, 0.0);
            prop_assert_eq!(a0, Vector::ZERO);
            prop_assert!((a.y - unit.y * t).abs() <= 1e-6 * unit.y.abs());
        }
        let plain = Buoyancy { k_buoy }.acceleration::<Vector>(t, inv_mass);
        prop_assert!((plain.y - k_buoy * t * inv_mass).abs() <= 1e-6 * plain.y.abs());
    }

    #[test]
    fn eta_stays_in_range(
        eta in prop_oneof![any::<f32>(), -10.0f32..10.0],
        speed in prop_oneof![any::<f32>(), 0.0f32..5.0],
        dt in prop_oneof![any::<f32>(), 0.0f32..1.0],
        eps_life in prop_oneof![any::<f32>(), 0.0f32..1.0],
        eta_max in prop_oneof![any::<f32>(), 0.0f32..5.0],
    ) {
        let vb = VaryingBuoyancy { k_buoy: 0.5, eps_life, eta_max };
        let e = vb.updated_eta(eta, speed, dt);
        let hi = if eta_max >= 0.0 { eta_max } else { 0.0 };
        prop_assert!((0.0..=hi).contains(&e), "eta {e} outside [0, {hi}]");
        // The rate law itself, where nothing is clamped or degenerate.
        let literal = eta + dt * (speed - eps_life);
        if [eta, speed, dt, eps_life, eta_max, literal].iter().all(|x| x.is_finite())
            && dt > 0.0 && (0.0..=eta_max).contains(&literal)
        {
            prop_assert_eq!(e, literal);
        }
    }

    #[test]
    fn vorticity_is_perpendicular_to_the_pair_and_bounded(
        p_i in vec_in(0.0, 1.0),
        offset in vec_in(-0.01, 0.01),
        v_i in vec_in(-2.0, 2.0),
        v_j in vec_in(-2.0, 2.0),
        inv_i in log_uniform(1e-2, 1e2),
        inv_j in log_uniform(1e-2, 1e2),
        eta in 0.0f32..2.0,
        t in 0.0f32..=1.0,
        eps_vort in 0.0f32..5.0,
        rho in 0.0f32..3.0,
    ) {
        prop_assume!(offset != Vector::ZERO);
        let f = SparkVorticity { eps_vort, rho, ..Default::default() };
        let me = PairMember { position: p_i, velocity: v_i, inv_mass: inv_i };
        let other = PairMember { position: p_i + offset, velocity: v_j, inv_mass: inv_j };
        let a = f.acceleration(me, other, eta, t);
        prop_assert!(a.is_finite());
        let dp = other.position - me.position;
        let n = dp.normalize_or_zero();
        let bound = eps_vort * rho * eta * t * inv_i;
        prop_assert!(a.dot(n).abs() <= 1e-5 * a.length() + 1e-30);
        prop_assert!(a.length() <= bound * (1.0 + 1e-5) + 1e-30);
        let w = ff_grid::math::cross(dp, v_j - v_i);
        if w != 0.0 && n != Vector::ZERO {
            // Full strength, turning in the sense of N x (w/|w|) z_hat = sign(w) (N_y, -N_x).
            prop_assert!((a.length() - bound).abs() <= 1e-5 * bound + 1e-30);
            prop_assert!((a - Vector::new(n.y, -n.x) * w.signum() * bound).length()
                <= 1e-5 * bound + 1e-30);
        } else {
            prop_assert_eq!(a, Vector::ZERO);
        }
    }

    #[test]
    fn laws_keep_finite_input_finite(
        d in vec_in(-1e3, 1e3),
        u in vec_in(-1e3, 1e3),
        p in vec_in(-10.0, 10.0),
        q in vec_in(-10.0, 10.0),
        w in -1e4f32..1e4,
        radius in 0.0f32..1.0,
        t in 0.0f32..=1.0,
        eta in 0.0f32..10.0,
        inv_mass in 0.0f32..1e6,
        k in 0.0f32..1e6,
        dt in log_uniform(1e-6, 10.0),
    ) {
        let (air, drag) = (Airflow { k_air: k }, Drag { k_drag: k });
        let (lift, buoy) = (Lift { k_lift: k }, Buoyancy { k_buoy: k });
        prop_assert!(air.acceleration(u, inv_mass).is_finite());
        prop_assert!(drag.acceleration(d, radius, inv_mass, dt).is_finite());
        prop_assert!(lift.acceleration(d, w, radius, t, inv_mass).is_finite());
        prop_assert!(buoy.acceleration::<Vector>(t, inv_mass).is_finite());
        let vb = VaryingBuoyancy { k_buoy: k, ..Default::default() };
        prop_assert!(vb.acceleration::<Vector>(t, eta, inv_mass).is_finite());
        prop_assert!(vb.updated_eta(eta, d.length(), dt).is_finite());
        let sv = SparkVorticity { eps_vort: k, ..Default::default() };
        let me = PairMember { position: p, velocity: u, inv_mass };
        let other = PairMember { position: q, velocity: d, inv_mass: 1.0 };
        prop_assert!(sv.acceleration(me, other, eta, t).is_finite());
    }

    /// Every force through a ForceSet, on random states and fluids (both mass models).
    #[test]
    fn forces_keep_finite_input_finite(seed in any::<u64>(), physical in any::<bool>(),
                                       dt in log_uniform(1e-4, 1.0)) {
        let mut rng = Rng::new(seed);
        let shape = GridShape::new(8, 8).unwrap();
        let flame = Flame::random(shape, &mut rng, 50.0);
        let mut sparks = random_sparks(&mut rng, 64, -1.0, 2.0, 50.0);
        // Some coincident and some near pairs.
        {
            let c = sparks.columns_mut();
            c.position[1] = c.position[0];
            c.position[3] = c.position[2] + Vector::new(0.01, 0.0);
            c.radius[5] = 0.0;
        }
        for force in each_force() {
            let mut set = ForceSet::new();
            if physical {
                set.set_mass_model(MassModel::Physical { density: rng.range(0.0, 1e3) });
            }
            set.push(force);
            let a = set.compute(&StepContext::new(*flame.view().shape(), dt, 0).at(0), flame.view(), &mut sparks);
            prop_assert!(a.iter().all(|a| a.is_finite()));
            prop_assert!(sparks.etas().iter().all(|e| e.is_finite()));
            prop_assert!(sparks.temperatures().iter().all(|t| (0.0..=1.0).contains(t)));
        }
    }
}

#[test]
fn laws_are_zero_where_eq_says() {
    // Zero relative velocity: no drag, no lift.
    assert_eq!(Drag::default().acceleration(Vector::ZERO, 0.004, 1.0, 0.1), Vector::ZERO);
    assert_eq!(Lift::default().acceleration(Vector::ZERO, 7.0, 0.004, 1.0, 1.0), Vector::ZERO);
    // Zero curl: no lift.
    assert_eq!(Lift::default().acceleration(Vector::new(0.3, -0.2), 0.0, 0.004, 1.0, 1.0), Vector::ZERO);
    // Cold: no buoyancy; no lift.
    assert_eq!(Buoyancy::default().acceleration::<Vector>(0.0, 1.0), Vector::ZERO);
    assert_eq!(VaryingBuoyancy::default().acceleration::<Vector>(0.0, 1.5, 1.0), Vector::ZERO);
    assert_eq!(Lift::default().acceleration(Vector::ONE, 3.0, 0.004, 0.0, 1.0), Vector::ZERO);
    // Drag with a degenerate step adds nothing.
    for dt in [0.0, -0.1, f32::NAN, f32::INFINITY] {
        assert_eq!(Drag::default().acceleration(Vector::ONE, 0.004, 1.0, dt), Vector::ZERO);
    }
    // Vorticity: coincident positions, or a pair that does not rotate.
    let f = SparkVorticity::default();
    let me = PairMember { position: Vector::splat(0.5), velocity: Vector::new(0.1, 0.0), inv_mass: 1.0 };
    let twin = PairMember { velocity: Vector::new(0.0, 0.3), ..me };
    assert_eq!(f.acceleration(me, twin, 1.0, 1.0), Vector::ZERO);
    let along = PairMember {
        position: me.position + Vector::new(0.004, 0.0),
        velocity: Vector::new(0.5, 0.0),
        inv_mass: 1.0,
    };
    assert_eq!(f.acceleration(me, along, 1.0, 1.0), Vector::ZERO);
}

#[test]
fn vorticity_needs_a_neighbour_within_its_radius() {
    let shape = GridShape::new(64, 64).unwrap();
    let flame = Flame::plume(shape);
    let h = shape.h();
    let mut sparks = SparkSet::new();
    let mut push = |id, x: f32, y: f32, vx: f32| {
        sparks.push(NewSpark {
            id,
            position: Vector::new(x, y),
            velocity: Vector::new(vx, 0.0),
            radius: 0.004,
            eta: 1.0,
        });
    };
    // A rotating pair 1.5 cells apart, and a loner 10 cells from anyone.
    push(0, 0.3, 0.2, 0.0);
    push(1, 0.3, 0.2 + 1.5 * h, 0.4);
    push(2, 0.7, 0.2, 0.4);
    let mut set = ForceSet::new().with(SparkVorticity::default());
    let a = set
        .compute(&StepContext::new(*flame.view().shape(), 0.1, 0).at(0), flame.view(), &mut sparks)
        .to_vec();
    assert_eq!(set.timings().neighbour_radius, Some(2.0 * h));
    assert!(a[0].length() > 0.0 && a[1].length() > 0.0);
    assert!(a[0].dot(Vector::Y).abs() <= 1e-6 * a[0].length());
    assert_eq!(a[2], Vector::ZERO);

    // A neighbour found only because another force asked for a larger radius is ignored.
    struct Wide;
    impl SparkForce for Wide {
        fn neighbour_radius(&self, shape: &GridShape) -> Option<f32> {
            Some(20.0 * shape.h())
        }
        fn add_accelerations(&self, _: &ForceContext<'_>, _: &mut [Vector]) {}
    }
    let mut sparks2 = SparkSet::new();
    for (id, x) in [(0, 0.3), (1, 0.3 + 5.0 * h)] {
        sparks2.push(NewSpark {
            id,
            position: Vector::new(x, 0.2),
            velocity: Vector::new(0.0, x),
            radius: 0.004,
            eta: 1.0,
        });
    }
    let mut set = ForceSet::new().with(SparkVorticity::default()).with(Wide);
    let a = set.compute(&StepContext::new(*flame.view().shape(), 0.1, 0).at(0), flame.view(), &mut sparks2);
    assert_eq!(a, &[Vector::ZERO; 2]);
    assert_eq!(set.timings().neighbour_radius, Some(20.0 * h));
}

// ---------------------------------------------------------------------------------------
// The SparkForce contract, through ForceSet

/// Builds a context by hand around `sparks` and calls `f` with it.
fn with_context<R>(flame: &Flame, sparks: &SparkSet, f: impl FnOnce(&ForceContext<'_>) -> R) -> R {
    let shape = *flame.velocity.shape();
    let (air, curl): (Vec<Vector>, Vec<f32>) =
        sparks.positions().iter().map(|&p| flame.velocity.sample_with_curl(p)).unzip();
    let inv_mass = vec![1.0; sparks.len()];
    let mut nearest = Vec::new();
    NeighbourGrid::new().find_nearest(&shape, sparks.positions(), 2.0 * shape.h(), &mut nearest);
    let ctx = ForceContext {
        fluid: flame.view(),
        step: StepContext::new(shape, 0.1, 0).at(3),
        sparks,
        air_velocity: &air,
        curl: &curl,
        inv_mass: &inv_mass,
        nearest: &nearest,
    };
    f(&ctx)
}

#[test]
fn forces_add_and_never_overwrite() {
    let shape = GridShape::new(32, 32).unwrap();
    let flame = Flame::plume(shape);
    let mut rng = Rng::new(7);
    let mut sparks = random_sparks(&mut rng, 500, 0.0, 1.0, 1.0);
    // Give the sparks their T_i.
    let _ = ForceSet::new().compute(
        &StepContext::new(*flame.view().shape(), 0.1, 0).at(0),
        flame.view(),
        &mut sparks,
    );
    let preload: Vec<Vector> = (0..sparks.len()).map(|_| rng.vector(-1.0, 1.0)).collect();
    for force in each_force() {
        with_context(&flame, &sparks, |ctx| {
            let mut alone = vec![Vector::ZERO; sparks.len()];
            force.add_accelerations(ctx, &mut alone);
            assert!(alone.iter().any(|a| *a != Vector::ZERO), "{} is zero", force.name());
            let mut acc = preload.clone();
            force.add_accelerations(ctx, &mut acc);
            for ((a, b), c) in acc.iter().zip(&preload).zip(&alone) {
                assert_eq!(*a, *b + *c, "{} overwrote", force.name());
            }
        });
    }
    // Two identical stateless forces in a set give exactly twice the acceleration.
    let doubled: [(ForceSet, ForceSet); 5] = [
        (
            ForceSet::new().with(Airflow::default()),
            ForceSet::new().with(Airflow::default()).with(Airflow::default()),
        ),
        (ForceSet::new().with(Drag::default()), ForceSet::new().with(Drag::default()).with(Drag::default())),
        (ForceSet::new().with(Lift::default()), ForceSet::new().with(Lift::default()).with(Lift::default())),
        (
            ForceSet::new().with(Buoyancy::default()),
            ForceSet::new().with(Buoyancy::default()).with(Buoyancy::default()),
        ),
        (
            ForceSet::new().with(SparkVorticity::default()),
            ForceSet::new().with(SparkVorticity::default()).with(SparkVorticity::default()),
        ),
    ];
    for (mut one, mut two) in doubled {
        let a1 = one
            .compute(
                &StepContext::new(*flame.view().shape(), 0.1, 0).at(0),
                flame.view(),
                &mut sparks.clone(),
            )
            .to_vec();
        let a2 = two
            .compute(
                &StepContext::new(*flame.view().shape(), 0.1, 0).at(0),
                flame.view(),
                &mut sparks.clone(),
            )
            .to_vec();
        assert!(a1.iter().any(|a| *a != Vector::ZERO));
        for (x, y) in a1.iter().zip(&a2) {
            assert_eq!(*x * 2.0, *y);
        }
    }
}

#[test]
fn update_state_runs_for_every_force_before_any_acceleration() {
    /// Adds the lifetime it sees to `a.x`.
    struct ReadsEta;
    impl SparkForce for ReadsEta {
        fn add_accelerations(&self, ctx: &ForceContext<'_>, accel: &mut [Vector]) {
            for (a, e) in accel.iter_mut().zip(ctx.sparks.etas()) {
                a.x += e;
            }
        }
    }
    /// Sets every lifetime to 7, checking that it sees the start-of-step column.
    struct SetsEta;
    impl SparkForce for SetsEta {
        fn update_state(&self, ctx: &ForceContext<'_>, state: &mut SparkStateMut<'_>) {
            assert_eq!(ctx.sparks.etas(), &state.eta[..]);
            state.eta.fill(7.0);
        }
        fn add_accelerations(&self, _: &ForceContext<'_>, _: &mut [Vector]) {}
    }
    let shape = GridShape::new(16, 16).unwrap();
    let flame = Flame::plume(shape);
    let mut sparks = random_sparks(&mut Rng::new(1), 10, 0.0, 1.0, 1.0);
    let mut set = ForceSet::new().with(ReadsEta).with(SetsEta);
    let a = set.compute(&StepContext::new(*flame.view().shape(), 0.1, 0).at(0), flame.view(), &mut sparks);
    assert!(a.iter().all(|a| a.x == 7.0 && a.y == 0.0));
    assert_eq!(sparks.etas(), &[7.0; 10]);
    let names: Vec<&str> = set.timings().forces.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, ["ReadsEta", "SetsEta"]);
}

#[test]
fn varying_buoyancy_updates_eta_as_a_rate() {
    let shape = GridShape::new(16, 16).unwrap();
    let flame = Flame::plume(shape);
    let mut sparks = SparkSet::new();
    for (id, speed) in [(0, 0.0), (1, 0.5), (2, 0.2), (3, 100.0)] {
        sparks.push(NewSpark {
            id,
            position: Vector::new(0.5, 0.1),
            velocity: Vector::new(0.0, speed),
            radius: 0.004,
            eta: 1.0,
        });
    }
    let vb = VaryingBuoyancy::default();
    let mut set = ForceSet::new().with(vb);
    let a = set
        .compute(&StepContext::new(*flame.view().shape(), 0.1, 0).at(0), flame.view(), &mut sparks)
        .to_vec();
    let eta = sparks.etas();
    assert!((eta[0] - (1.0 - 0.1 * 0.2)).abs() < 1e-6);
    assert!((eta[1] - (1.0 + 0.1 * 0.3)).abs() < 1e-6);
    assert_eq!(eta[2], 1.0);
    assert_eq!(eta[3], vb.eta_max);
    // The acceleration uses the updated lifetime.
    for i in 0..4 {
        let t = sparks.temperatures()[i];
        assert!(t > 0.0);
        assert_eq!(a[i], vb.acceleration(t, eta[i], 1.0));
    }
}

#[test]
fn physical_mass_divides_every_force() {
    let shape = GridShape::new(32, 32).unwrap();
    let flame = Flame::plume(shape);
    let mut sparks = random_sparks(&mut Rng::new(3), 300, 0.0, 1.0, 1.0);
    let mass = MassModel::Physical { density: 2.0e5 };
    // Forces linear in 1/m (all but drag, whose exact step is not) scale exactly.
    let linear: [fn() -> ForceSet; 4] = [
        || ForceSet::new().with(Airflow::default()),
        || ForceSet::new().with(Lift::default()),
        || ForceSet::new().with(Buoyancy::default()),
        || ForceSet::new().with(SparkVorticity::default()),
    ];
    for make in linear {
        let unit = make()
            .compute(
                &StepContext::new(*flame.view().shape(), 0.1, 0).at(0),
                flame.view(),
                &mut sparks.clone(),
            )
            .to_vec();
        let mut set = make();
        set.set_mass_model(mass);
        let phys = set
            .compute(&StepContext::new(*flame.view().shape(), 0.1, 0).at(0), flame.view(), &mut sparks)
            .to_vec();
        for ((u, p), r) in unit.iter().zip(&phys).zip(sparks.radii()) {
            let expect = *u * mass.inv_mass(*r);
            assert!((*p - expect).length() <= 1e-5 * expect.length() + 1e-12);
        }
    }
}

// ---------------------------------------------------------------------------------------
// Determinism, allocation

#[test]
fn compute_is_bit_identical_on_1_and_2_threads() {
    let shape = GridShape::new(256, 256).unwrap();
    let flame = Flame::plume(shape);
    let sparks = random_sparks(&mut Rng::new(2023), 20_000, 0.0, 1.0, 1.0);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut sparks = sparks.clone();
            let mut set = all_forces();
            let mut out = Vec::new();
            for step in 0..3 {
                let a = set.compute(
                    &StepContext::new(*flame.view().shape(), 0.1, 0).at(step),
                    flame.view(),
                    &mut sparks,
                );
                out.extend(bits(a));
                // Move the sparks, so later steps see new neighbours and lifetimes.
                let a = a.to_vec();
                let c = sparks.columns_mut();
                for ((p, v), a) in c.position.iter_mut().zip(c.velocity.iter_mut()).zip(&a) {
                    *v += *a * 0.1;
                    *p += *v * 0.1;
                }
            }
            let eta: Vec<u32> = sparks.etas().iter().map(|e| e.to_bits()).collect();
            let t: Vec<u32> = sparks.temperatures().iter().map(|e| e.to_bits()).collect();
            (out, eta, t)
        })
    };
    let one = run(1);
    let two = run(2);
    assert!(one.0.iter().any(|&(x, y)| x != 0 || y != 0));
    assert!(one == two, "accelerations or state differ between 1 and 2 threads");
}

#[test]
fn warm_compute_allocates_nothing() {
    // Below the parallel threshold, everything runs on this thread and is counted.
    let shape = GridShape::new(64, 64).unwrap();
    let flame = Flame::plume(shape);
    let mut sparks = random_sparks(&mut Rng::new(9), 2000, 0.0, 1.0, 1.0);
    let mut set = all_forces();
    for step in 0..2 {
        let _ =
            set.compute(&StepContext::new(*flame.view().shape(), 0.1, 0).at(step), flame.view(), &mut sparks);
    }
    let mut keep: Vec<bool> = (0..sparks.len()).map(|i| i % 7 != 0).collect();
    let mut scratch = ReorderScratch::new();
    let mut grid = NeighbourGrid::new();
    let mut nearest = Vec::new();
    grid.find_nearest(&shape, sparks.positions(), 0.01, &mut nearest);
    let order = grid.sorted_indices().to_vec();
    sparks.reorder(&order, &mut scratch);

    // The counter sees this thread's allocations.
    let probe = allocations_on_this_thread();
    let boxed = std::hint::black_box(Box::new(1u64));
    assert!(allocations_on_this_thread() > probe);
    drop(boxed);

    let before = allocations_on_this_thread();
    let _ = set.compute(&StepContext::new(*flame.view().shape(), 0.1, 0).at(2), flame.view(), &mut sparks);
    grid.find_nearest(&shape, sparks.positions(), 0.01, &mut nearest);
    sparks.reorder(&order, &mut scratch);
    keep.truncate(sparks.len());
    let removed = sparks.retain_mask(&keep);
    let _ = set.compute(&StepContext::new(*flame.view().shape(), 0.1, 0).at(3), flame.view(), &mut sparks);
    let after = allocations_on_this_thread();
    assert!(removed > 0);
    assert_eq!(after - before, 0, "a warm step allocated");
}

// ---------------------------------------------------------------------------------------
// Neighbour search

fn point_set() -> impl Strategy<Value = (Vec<Vector>, f32)> {
    let uniform = vec_in(-0.3, 1.3).boxed();
    let cluster = (0usize..3, vec_in(-0.002, 0.002))
        .prop_map(|(c, d)| Vector::new(0.2 + 0.3 * c as f32, 0.1 + 0.05 * c as f32) + d)
        .boxed();
    let duplicate = Just(Vector::new(0.5, 0.25)).boxed();
    let edge = prop_oneof![Just(0.0f32), Just(1.0f32), Just(0.5f32), -5.0f32..-1.0, 1.0f32..9.0]
        .prop_flat_map(|x| (Just(x), -1.0f32..2.0))
        .prop_map(|(x, y)| Vector::new(x, y))
        .boxed();
    let bad = prop_oneof![
        Just(Vector::new(f32::NAN, 0.3)),
        Just(Vector::new(0.3, f32::INFINITY)),
        Just(Vector::new(f32::NEG_INFINITY, f32::NAN)),
    ]
    .boxed();
    let point = prop_oneof![4 => uniform, 4 => cluster, 1 => duplicate, 1 => edge, 1 => bad];
    (
        prop::collection::vec(point, 0..300),
        prop_oneof![log_uniform(1e-4, 2.0), Just(0.01), Just(0.0), Just(f32::NAN)],
    )
}

proptest! {
    #[test]
    fn neighbour_grid_matches_brute_force((positions, radius) in point_set(), ny in 2usize..40) {
        let shape = GridShape::new(20, ny).unwrap();
        let mut grid = NeighbourGrid::new();
        let mut out = vec![42; 3];
        grid.find_nearest(&shape, &positions, radius, &mut out);
        prop_assert_eq!(&out, &brute_force_nearest(&positions, radius));
        // The sort is a permutation of all sparks.
        let mut sorted = grid.sorted_indices().to_vec();
        sorted.sort_unstable();
        prop_assert_eq!(sorted, (0..positions.len() as u32).collect::<Vec<_>>());
        let [cx, cy, _] = grid.cells();
        prop_assert!(cx * cy <= (4 * positions.len()).max(1));
        if radius > 0.0 && radius.is_finite() && cx > 1 && cy > 1 {
            // Cells follow the density, but never shrink below radius / 16.
            prop_assert!(grid.cell_size().min_element() >= radius / 16.0 * 0.999);
        }
    }

    /// Crowded sets: cells shrink towards radius / 16, so queries search rings of cells
    /// beyond their 3 x 3 block (sparse sparks beside a dense cluster), and dense cells
    /// hold many candidates each.
    #[test]
    fn neighbour_grid_matches_brute_force_when_crowded(
        n_dense in 0usize..300,
        n_sparse in 0usize..60,
        spread in log_uniform(1e-5, 1e-2),
        centre in vec_in(-0.05, 1.05),
        radius in log_uniform(1e-3, 0.3),
        seed in any::<u64>(),
    ) {
        let shape = GridShape::new(32, 32).unwrap();
        let mut rng = Rng::new(seed);
        let mut positions: Vec<Vector> =
            (0..n_dense).map(|_| centre + rng.vector(-spread, spread)).collect();
        positions.extend((0..n_sparse).map(|_| centre + rng.vector(-2.0 * radius, 2.0 * radius)));
        // A few exact duplicates and a non-finite one among them.
        if n_dense > 3 {
            positions[1] = positions[0];
            positions[n_dense - 1] = positions[0];
            positions[2] = Vector::new(f32::NAN, 0.5);
        }
        let mut grid = NeighbourGrid::new();
        let mut out = Vec::new();
        grid.find_nearest(&shape, &positions, radius, &mut out);
        prop_assert_eq!(&out, &brute_force_nearest(&positions, radius));
    }
}

#[test]
fn neighbour_grid_matches_brute_force_when_dense() {
    // A dense core (cells shrink to radius / 16 and hold hundreds of sparks each) inside
    // a sparse halo (whose queries search rings of cells beyond their block), spilling
    // over the bottom edge of the domain (clamped into the edge cells), with duplicates
    // and lattice ties.
    let shape = GridShape::new(256, 256).unwrap();
    let radius = 16.0 * shape.h();
    let mut rng = Rng::new(5);
    let mut positions: Vec<Vector> =
        (0..20_000).map(|_| Vector::new(rng.range(0.4, 0.42), rng.range(0.0, 0.02))).collect();
    positions.extend((0..2000).map(|_| Vector::new(rng.range(0.3, 0.52), rng.range(-0.05, 0.1))));
    positions.extend((0..200).map(|_| Vector::new(rng.range(0.4, 0.42), rng.range(-0.01, 0.0))));
    positions.extend(std::iter::repeat_n(positions[7], 50));
    // A lattice at exactly a quarter of the radius (exact binary fractions): ties.
    positions.extend(
        (0..20 * 20).map(|k| Vector::new(0.625 + (k % 20) as f32 / 64.0, 0.5 + (k / 20) as f32 / 64.0)),
    );
    let mut grid = NeighbourGrid::new();
    let mut out = Vec::new();
    grid.find_nearest(&shape, &positions, radius, &mut out);
    assert!(grid.cell_size().max_element() < radius / 8.0, "cells {:?}", grid.cell_size());
    assert_eq!(out, brute_force_nearest(&positions, radius));
    let lattice = positions.len() - 400;
    assert_eq!(out[lattice + 21], lattice as u32 + 1); // below beats left, right, above
}

#[test]
fn neighbour_grid_matches_brute_force_when_sparse() {
    // Few sparks and a large radius: cells sized by the density, far wider than
    // radius / 16, and queries whose rings reach the edges of the grid.
    let shape = GridShape::new(64, 48).unwrap();
    let mut rng = Rng::new(17);
    let mut grid = NeighbourGrid::new();
    let mut out = Vec::new();
    for n in [1, 2, 3, 7, 40, 150] {
        let mut positions: Vec<Vector> = (0..n).map(|_| rng.vector(-0.1, 1.1)).collect();
        positions.push(Vector::new(0.5, 0.5));
        positions.push(Vector::new(0.5, 0.5 + 1.0 / 32.0));
        for radius in [2.0, 0.7, 0.3, 1.0 / 32.0, 0.01] {
            grid.find_nearest(&shape, &positions, radius, &mut out);
            assert_eq!(out, brute_force_nearest(&positions, radius), "n {n} radius {radius}");
        }
    }
}

#[test]
fn neighbour_grid_is_the_same_on_any_thread_count() {
    let shape = GridShape::new(256, 256).unwrap();
    let mut rng = Rng::new(3);
    // Dense and sparse parts, so that bands and chunks differ in size.
    let mut positions: Vec<Vector> = (0..60_000).map(|_| rng.vector(0.0, 1.0)).collect();
    positions.extend((0..40_000).map(|_| rng.vector(0.3, 0.35)));
    positions[123] = Vector::new(f32::INFINITY, 0.0);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut grid = NeighbourGrid::new();
            let mut out = Vec::new();
            grid.find_nearest(&shape, &positions, 2.0 * shape.h(), &mut out);
            (out, grid.sorted_indices().to_vec())
        })
    };
    let one = run(1);
    assert!(one == run(2) && one == run(3), "the search differs between thread counts");
    assert_eq!(one.0[123], NO_NEIGHBOUR);
    assert_eq!(*one.1.last().unwrap(), 123);
}

#[test]
fn neighbour_grid_matches_brute_force_at_scale() {
    let shape = GridShape::new(256, 256).unwrap();
    let mut rng = Rng::new(11);
    let mut positions: Vec<Vector> = (0..6000).map(|_| rng.vector(0.0, 1.0)).collect();
    // Dense clusters near cell boundaries at the search radius.
    let h = shape.h();
    for k in 0..500 {
        positions.push(Vector::new(64.0 * h, 0.5) + rng.vector(-h, h) * (k % 3) as f32);
    }
    let mut grid = NeighbourGrid::new();
    let mut out = Vec::new();
    for radius in [2.0 * h, 0.5 * h, 0.1] {
        grid.find_nearest(&shape, &positions, radius, &mut out);
        assert_eq!(out, brute_force_nearest(&positions, radius));
    }

    // A lattice whose spacing is exactly the radius (all in exact binary fractions): every
    // neighbour sits on the inclusive boundary, four-way ties broken by index.
    let lattice: Vec<Vector> =
        (0..64 * 32).map(|k| Vector::new((k % 64) as f32 / 64.0, (k / 64) as f32 / 64.0)).collect();
    grid.find_nearest(&shape, &lattice, 1.0 / 64.0, &mut out);
    assert_eq!(out, brute_force_nearest(&lattice, 1.0 / 64.0));
    assert!(out.iter().all(|&j| j != NO_NEIGHBOUR));
    assert_eq!(out[64 + 1], 1); // below (index 1) beats left, right and above
}

// ---------------------------------------------------------------------------------------
// The spark store

proptest! {
    #[test]
    fn retain_and_reorder_keep_ids_with_their_data(
        n in 0usize..200,
        seed in any::<u64>(),
    ) {
        let mut rng = Rng::new(seed);
        let mut sparks = random_sparks(&mut rng, n, 0.0, 1.0, 1.0);
        {
            let c = sparks.columns_mut();
            for (i, (t, a)) in c.temperature.iter_mut().zip(c.age.iter_mut()).enumerate() {
                *t = i as f32 / 1000.0;
                *a = i as f32 * 2.0;
            }
        }
        let snapshot = sparks.clone();
        let row = |s: &SparkSet, i: usize| {
            (s.ids()[i], s.positions()[i], s.velocities()[i], s.radii()[i],
             s.temperatures()[i], s.etas()[i], s.ages()[i], s.kinds()[i])
        };
        let original = |id: u64| row(&snapshot, id as usize);

        // A random permutation (Fisher-Yates).
        let mut order: Vec<u32> = (0..n as u32).collect();
        for i in (1..n).rev() {
            order.swap(i, (rng.0.next_u64() % (i as u64 + 1)) as usize);
        }
        sparks.reorder(&order, &mut ReorderScratch::new());
        for (k, &from) in order.iter().enumerate() {
            prop_assert_eq!(sparks.ids()[k], u64::from(from));
            prop_assert_eq!(row(&sparks, k), original(sparks.ids()[k]));
        }

        let keep: Vec<bool> = (0..n).map(|_| !rng.0.next_u64().is_multiple_of(3)).collect();
        let kept_ids: Vec<u64> = sparks.ids().iter().zip(&keep).filter(|(_, k)| **k)
            .map(|(id, _)| *id).collect();
        let removed = sparks.retain_mask(&keep);
        prop_assert_eq!(removed, n - kept_ids.len());
        prop_assert_eq!(sparks.ids(), &kept_ids[..]);
        for k in 0..sparks.len() {
            prop_assert_eq!(row(&sparks, k), original(sparks.ids()[k]));
        }
    }
}
