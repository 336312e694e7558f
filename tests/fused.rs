//! The fused spark pass of a force set of built-in laws gives exactly the bits of the
//! force-by-force path (one batch call per force, then `v += dt a`, chaos, the speed
//! limit and the cull as separate passes), in 2D and 3D, under both methods, with wind
//! and with physical masses, at one and two threads.

use ff_sim::{D3, Dim, Method, Scene, Simulation, StepReport};
use fireflake_tests::{hash_state, in_pool};

/// A scene with over 8192 sparks (the parallel spark passes run) after a few steps.
fn scene(method: Method, three_d: bool) -> Scene {
    let mut s = Scene { method, seed: 11, ..Scene::default() };
    if three_d {
        (s.fluid.nx, s.fluid.ny, s.fluid.nz) = (32, 32, Some(32));
        s.fluid.sources = vec![ff_fluid::Source::rising_flame_3d()];
    } else {
        (s.fluid.nx, s.fluid.ny) = (96, 96);
    }
    s.emission.probability = 1.0;
    s.emission.budget_per_step = 3000;
    s.emission.max_live = 40_000;
    s
}

/// Hash and reports (times zeroed) of `steps` steps of `scene`, fused or not: the
/// force-by-force path is forced by a user force that adds nothing (`()`).
fn run<D: Dim>(scene: &Scene, steps: usize, fused: bool) -> (u64, Vec<StepReport>, usize) {
    let builder = Simulation::<D>::builder_for(scene.clone());
    let builder = if fused { builder } else { builder.force(()) };
    let mut sim = builder.build().unwrap();
    // 40 000 sparks by hand over the lower part of the domain, moving every way: the
    // parallel passes run from the first step, and sparks leave, cool and pair.
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let extent = D::extent(sim.fluid().shape());
    for _ in 0..40_000 {
        let p = D::from_fn(|a| extent.axis(a) * if a == 1 { 0.6 * next() } else { next() });
        let v = D::from_fn(|_| next() - 0.5);
        sim.spawn(p, v, 0.002 + 0.004 * next());
    }
    assert_eq!(sim.forces().builtin_laws().is_some(), fused);
    let mut reports = Vec::new();
    for _ in 0..steps {
        let mut r = sim.step().unwrap();
        assert_eq!(r.times.fused > 0.0, fused, "the fused phase is timed exactly on the fused path");
        r.times = Default::default();
        reports.push(r);
    }
    (hash_state(&sim), reports, sim.sparks().len())
}

fn check<D: Dim>(scene: Scene, steps: usize) {
    let (h_fused, r_fused, n) = in_pool(2, || run::<D>(&scene, steps, true));
    assert!(n > 8192, "only {n} sparks: the parallel pass did not run");
    let (h_force, r_force, _) = in_pool(2, || run::<D>(&scene, steps, false));
    assert_eq!(r_fused, r_force, "{} {:?}: the reports differ", D::NAME, scene.method);
    assert_eq!(h_fused, h_force, "{} {:?}: the states differ", D::NAME, scene.method);
    let (h_one, _, _) = in_pool(1, || run::<D>(&scene, steps, true));
    assert_eq!(h_one, h_fused, "{} {:?}: 1 and 2 threads differ", D::NAME, scene.method);
}

#[test]
fn fused_pass_is_the_force_by_force_path_2d() {
    for method in [Method::Paper, Method::Kim2017] {
        check::<ff_sim::D2>(scene(method, false), 12);
    }
}

#[test]
fn fused_pass_is_the_force_by_force_path_3d() {
    for method in [Method::Paper, Method::Kim2017] {
        check::<D3>(scene(method, true), 8);
    }
}

/// Wind, physical masses and a speed limit that binds: every law and branch of the pass.
#[test]
fn fused_pass_is_the_force_by_force_path_with_wind_mass_and_limit() {
    let mut s = scene(Method::Paper, false);
    s.wind = Some(ff_forces::Wind { velocity: [0.3, 0.05, 0.0], strength: 2.0 });
    s.sparks.mass_density = 2.0e3;
    s.sparks.speed_limit = 0.4;
    check::<ff_sim::D2>(s, 12);
}
