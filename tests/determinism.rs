//! Same scene and seed, same bits: across runs, thread counts, and against a committed
//! golden hash.

use ff_sim::{Method, Scene, Simulation};
use fireflake_tests::{hash_state, in_pool};

/// A scene large enough that every parallel path runs (192^2 = 36k cells > the fluid's
/// 32k threshold; over 8192 sparks > the spark passes' threshold).
fn scene(method: Method) -> Scene {
    let mut s = Scene { method, seed: 7, ..Scene::default() };
    s.fluid.nx = 192;
    s.fluid.ny = 192;
    s.emission.probability = 1.0;
    s.emission.budget_per_step = 1500;
    s.emission.max_live = 40_000;
    s
}

fn run(method: Method, steps: usize) -> (u64, usize) {
    let mut sim = Simulation::new(scene(method)).unwrap();
    for _ in 0..steps {
        sim.step().unwrap();
    }
    (hash_state(&sim), sim.sparks().len())
}

/// Committed hashes after 30 steps of [`scene`]. They change only when the numerics change
/// on purpose: rerun with `FF_UPDATE_GOLDEN=1` to see the new values, then commit them.
const GOLDEN: [(Method, u64); 2] =
    [(Method::Paper, 0x49e2_a0d8_34c5_0d34), (Method::Kim2017, 0x4875_72c5_555e_c0a9)];

#[test]
fn bit_identical_across_runs_and_thread_counts_and_golden() {
    for (method, golden) in GOLDEN {
        let (one, n) = in_pool(1, || run(method, 30));
        let (two, _) = in_pool(2, || run(method, 30));
        let (again, _) = run(method, 30);
        assert!(n > 8192, "{method}: only {n} sparks, the parallel spark path did not run");
        assert_eq!(one, two, "{method}: 1 and 2 threads differ");
        assert_eq!(one, again, "{method}: two runs differ");
        if std::env::var_os("FF_UPDATE_GOLDEN").is_some() {
            eprintln!("{method}: {one:#018x}");
        } else {
            assert_eq!(one, golden, "{method}: golden hash changed, new value {one:#018x}");
        }
    }
}

#[test]
fn a_different_seed_changes_the_run() {
    let mut a = Simulation::new(scene(Method::Paper)).unwrap();
    let mut b = Simulation::new(Scene { seed: 8, ..scene(Method::Paper) }).unwrap();
    for _ in 0..10 {
        a.step().unwrap();
        b.step().unwrap();
    }
    assert_ne!(hash_state(&a), hash_state(&b));
}

/// A 3D flame of 40^3 cells (64 000 > the fluid's 32k threshold), every candidate spawning.
fn scene_3d(method: Method) -> Scene {
    let mut s = Scene { method, seed: 7, ..Scene::default() };
    (s.fluid.nx, s.fluid.ny, s.fluid.nz) = (40, 40, Some(40));
    s.fluid.sources = vec![ff_fluid::Source::rising_flame_3d()];
    s.emission.probability = 1.0;
    s.emission.budget_per_step = 1500;
    s.emission.max_live = 40_000;
    s
}

fn run_3d(method: Method, steps: usize) -> u64 {
    let mut sim = ff_sim::Simulation3::from_scene(scene_3d(method)).unwrap();
    for _ in 0..steps {
        sim.step().unwrap();
    }
    hash_state(&sim)
}

/// Committed hashes after 20 steps of [`scene_3d`], for the parallel and the sequential
/// builds alike (CI runs this file with `--no-default-features` too).
const GOLDEN_3D: [(Method, u64); 2] =
    [(Method::Paper, 0xb7b6_4c97_4859_3b72), (Method::Kim2017, 0x4049_97c8_e5fc_ff74)];

#[test]
fn three_d_is_bit_identical_across_runs_and_thread_counts_and_golden() {
    for (method, golden) in GOLDEN_3D {
        let one = in_pool(1, || run_3d(method, 20));
        let two = in_pool(2, || run_3d(method, 20));
        assert_eq!(one, two, "{method}: 1 and 2 threads differ in 3D");
        if std::env::var_os("FF_UPDATE_GOLDEN").is_some() {
            eprintln!("3d {method}: {one:#018x}");
        } else {
            assert_eq!(one, golden, "{method}: 3D golden hash changed, new value {one:#018x}");
        }
    }
}
