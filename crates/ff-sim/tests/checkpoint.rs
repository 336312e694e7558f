//! Checkpoints: a restored simulation continues bit for bit; damaged or foreign
//! checkpoints are refused without changing anything.

use ff_forces::{EMBER_TEMPERATURE, EmberCooling};
use ff_sim::{CheckpointError, Method, Scene, Simulation};
use proptest::prelude::*;

fn scene(method: Method) -> Scene {
    let mut s = Scene { method, seed: 11, ..Scene::default() };
    s.fluid.nx = 48;
    s.fluid.ny = 64;
    s
}

fn run(sim: &mut Simulation, steps: usize) {
    for _ in 0..steps {
        sim.step().expect("the flame stays finite");
    }
}

#[test]
fn restored_simulation_continues_bit_for_bit() {
    for method in [Method::Paper, Method::Kim2017] {
        // Straight: 60 steps. Split: 37 steps, checkpoint, a fresh simulation restores
        // it and runs 23 more. 37 is not a multiple of the re-sort period on purpose.
        let mut straight = Simulation::new(scene(method)).unwrap();
        run(&mut straight, 60);
        let mut first = Simulation::new(scene(method)).unwrap();
        run(&mut first, 37);
        let saved = first.checkpoint();
        drop(first);
        let mut resumed = Simulation::new(scene(method)).unwrap();
        resumed.restore_checkpoint(&saved).unwrap();
        assert_eq!(resumed.steps(), 37);
        assert!(resumed.sparks().len() > 10, "{method}: the checkpoint holds live sparks");
        run(&mut resumed, 23);
        assert_eq!(resumed.steps(), 60);
        assert_eq!(resumed.sparks().ids(), straight.sparks().ids(), "{method}");
        assert_eq!(resumed.run_metrics(), straight.run_metrics(), "{method}");
        assert_eq!(resumed.removed_total(), straight.removed_total(), "{method}");
        assert!(resumed.checkpoint() == straight.checkpoint(), "{method}: the whole state is identical");
    }
}

/// A 3D simulation too: its `w` face velocities and its sparks' `z` and `vz` go through the
/// checkpoint, and a 2D simulation refuses a 3D checkpoint (another scene).
#[test]
fn a_3d_simulation_is_checkpointed_and_resumed_bit_for_bit() {
    let scene3 = || {
        let mut s = scene(Method::Paper);
        (s.fluid.nx, s.fluid.ny, s.fluid.nz) = (24, 32, Some(20));
        s.fluid.sources = vec![ff_fluid::Source::rising_flame_3d()];
        s.emission.probability = 1.0;
        s
    };
    let mut straight = ff_sim::Simulation3::from_scene(scene3()).unwrap();
    run_in(&mut straight, 40);
    let mut first = ff_sim::Simulation3::from_scene(scene3()).unwrap();
    run_in(&mut first, 27);
    let saved = first.checkpoint();
    assert!(first.sparks().len() > 10, "the checkpoint holds live sparks");
    assert!(first.fluid().velocity().w.max_abs() > 0.0, "and a moving w");
    let mut resumed = ff_sim::Simulation3::from_scene(scene3()).unwrap();
    resumed.restore_checkpoint(&saved).unwrap();
    run_in(&mut resumed, 13);
    assert!(resumed.checkpoint() == straight.checkpoint(), "the whole 3D state is identical");
    let mut flat = Simulation::new(scene(Method::Paper)).unwrap();
    assert!(matches!(flat.restore_checkpoint(&saved), Err(CheckpointError::SceneMismatch { .. })));
}

fn run_in<D: ff_sim::Dim>(sim: &mut Simulation<D>, steps: usize) {
    for _ in 0..steps {
        sim.step().expect("the flame stays finite");
    }
}

/// With `ember_cooling` on, every spark carries its own temperature in a named column: a
/// run checkpointed and resumed continues bit for bit, that column included.
#[test]
fn a_force_owned_column_is_checkpointed_and_resumed_bit_for_bit() {
    let with_embers = || Scene {
        forces: ff_sim::ForceParams { ember_cooling: Some(EmberCooling::default()), ..Default::default() },
        ..scene(Method::Paper)
    };
    let mut straight = Simulation::new(with_embers()).unwrap();
    run(&mut straight, 50);
    let mut first = Simulation::new(with_embers()).unwrap();
    run(&mut first, 29);
    let saved = first.checkpoint();
    let ember = |sim: &Simulation| sim.sparks().column(EMBER_TEMPERATURE).map(<[f32]>::to_vec);
    let before = ember(&first).expect("the column exists");
    assert!(before.len() > 10 && before.iter().all(|t| t.is_finite()), "set at every spark's first step");
    drop(first);
    let mut resumed = Simulation::new(with_embers()).unwrap();
    resumed.restore_checkpoint(&saved).unwrap();
    assert_eq!(ember(&resumed).unwrap(), before, "restored as saved");
    run(&mut resumed, 21);
    assert_eq!(resumed.sparks().ids(), straight.sparks().ids());
    let (a, b) = (ember(&resumed).unwrap(), ember(&straight).unwrap());
    assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "the ember temperatures");
    assert!(resumed.checkpoint() == straight.checkpoint(), "the whole state is identical");
}

#[test]
fn checkpoint_of_another_scene_is_refused() {
    let mut a = Simulation::new(scene(Method::Paper)).unwrap();
    run(&mut a, 5);
    let saved = a.checkpoint();
    let mut other = scene(Method::Paper);
    other.forces.drag.k_drag *= 1.5;
    let mut b = Simulation::new(other).unwrap();
    assert!(matches!(b.restore_checkpoint(&saved), Err(CheckpointError::SceneMismatch { .. })));
    let mut c = Simulation::new(scene(Method::Kim2017)).unwrap();
    assert!(matches!(c.restore_checkpoint(&saved), Err(CheckpointError::SceneMismatch { .. })));
    assert_eq!(c.steps(), 0, "a refused checkpoint changes nothing");
}

#[test]
fn damaged_checkpoints_are_named() {
    let mut a = Simulation::new(scene(Method::Paper)).unwrap();
    run(&mut a, 8);
    let saved = a.checkpoint();
    let mut b = Simulation::new(scene(Method::Paper)).unwrap();
    assert_eq!(b.restore_checkpoint(b"hello"), Err(CheckpointError::NotACheckpoint));
    let mut future = saved.clone();
    future[8] = 99;
    assert!(matches!(b.restore_checkpoint(&future), Err(CheckpointError::Format { found: 99, .. })));
    let truncated = &saved[..saved.len() - 100];
    assert!(matches!(b.restore_checkpoint(truncated), Err(CheckpointError::Damaged(_))));
    let mut flipped = saved.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x10;
    assert!(matches!(b.restore_checkpoint(&flipped), Err(CheckpointError::Damaged(_))));
    assert_eq!(b.steps(), 0);
    b.restore_checkpoint(&saved).unwrap();
    assert_eq!(b.steps(), 8);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    /// Any truncation or byte change is an error, never a panic, and leaves the
    /// simulation as it was.
    #[test]
    fn corrupt_bytes_never_panic(cut in 0usize..4096, at in 0usize..1_000_000, xor in 1u8..=255) {
        let mut a = Simulation::new(scene(Method::Kim2017)).unwrap();
        run(&mut a, 3);
        let saved = a.checkpoint();
        let mut b = Simulation::new(scene(Method::Kim2017)).unwrap();
        let short = &saved[..saved.len().saturating_sub(cut + 1)];
        prop_assert!(b.restore_checkpoint(short).is_err());
        let mut bad = saved.clone();
        let i = at % bad.len();
        bad[i] ^= xor;
        prop_assert!(b.restore_checkpoint(&bad).is_err());
        prop_assert_eq!(b.steps(), 0);
    }
}
