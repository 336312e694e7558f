//! The simulation step: culling, kinds, user forces, scene validation.

use ff_forces::{ForceContext, SparkForce, SparkKind};
use ff_grid::Vector;
use ff_sim::{Method, Scene, Simulation};

fn small(method: Method) -> Scene {
    let mut s = Scene { method, ..Scene::default() };
    s.fluid.nx = 64;
    s.fluid.ny = 64;
    s
}

#[test]
fn non_finite_and_escaped_sparks_are_removed_and_counted() {
    let mut sim = Simulation::builder(small(Method::Paper)).emission(false).build().unwrap();
    sim.spawn(Vector::new(0.5, 0.5), Vector::new(f32::NAN, 0.0), 0.004);
    sim.spawn(Vector::new(0.5, 0.5), Vector::new(f32::INFINITY, 0.0), 0.004);
    sim.spawn(Vector::new(0.999, 0.5), Vector::new(1.4, 0.0), 0.004);
    sim.spawn(Vector::new(0.5, 0.5), Vector::ZERO, 0.004);
    let r = sim.step().unwrap();
    assert_eq!(r.removed.non_finite, 2, "{:?}", r.removed);
    assert_eq!(r.removed.left_domain, 1, "{:?}", r.removed);
    assert_eq!(r.live, 1);
    assert!(sim.sparks().positions().iter().all(|p| p.is_finite()));
    assert_eq!(sim.removed_total().total(), 3);
}

#[test]
fn old_sparks_die_at_max_age() {
    let mut scene = small(Method::Kim2017);
    scene.sparks.max_age = 0.25;
    let mut sim = Simulation::builder(scene).emission(false).build().unwrap();
    sim.spawn(Vector::new(0.5, 0.5), Vector::ZERO, 0.004);
    let mut removed = 0;
    for _ in 0..4 {
        removed += sim.step().unwrap().removed.too_old;
    }
    assert_eq!(removed, 1);
    assert!(sim.sparks().is_empty());
}

#[test]
fn kim2017_never_disperses_and_paper_does() {
    for method in [Method::Paper, Method::Kim2017] {
        let mut sim = Simulation::new(small(method)).unwrap();
        for _ in 0..40 {
            sim.step().unwrap();
        }
        let dispersed = sim.sparks().kinds().iter().filter(|&&k| k == SparkKind::Dispersed).count();
        match method {
            Method::Paper => assert!(dispersed > 0, "no dispersed sparks under paper"),
            Method::Kim2017 => assert_eq!(dispersed, 0),
        }
    }
}

#[test]
fn speed_limit_holds() {
    let mut scene = small(Method::Paper);
    scene.sparks.speed_limit = 0.2;
    let mut sim = Simulation::new(scene).unwrap();
    for _ in 0..30 {
        sim.step().unwrap();
    }
    assert!(!sim.sparks().is_empty());
    assert!(sim.sparks().velocities().iter().all(|v| v.length() <= 0.2 * (1.0 + 1e-6)));
}

/// A constant push to the right, to see a user force act through the builder.
struct Push(f32);

impl SparkForce for Push {
    fn add_accelerations(&self, _: &ForceContext<'_>, accel: &mut [Vector]) {
        for a in accel {
            a.x += self.0;
        }
    }
}

#[test]
fn user_forces_run_after_the_preset() {
    let run = |push: f32| {
        let mut sim =
            Simulation::builder(small(Method::Kim2017)).emission(false).force(Push(push)).build().unwrap();
        sim.spawn(Vector::new(0.3, 0.5), Vector::ZERO, 0.004);
        for _ in 0..5 {
            sim.step().unwrap();
        }
        let names: Vec<String> = sim.forces().forces().iter().map(|f| f.name().to_string()).collect();
        (sim.sparks().positions()[0].x, names)
    };
    let (x0, names) = run(0.0);
    let (x1, _) = run(2.0);
    assert_eq!(names, ["Airflow", "Drag", "Lift", "Buoyancy", "Push"]);
    assert!(x1 > x0 + 0.01, "the push moved the spark from {x0} only to {x1}");
}

#[test]
fn every_scene_problem_is_named() {
    let mut scene = Scene { version: 9, ..Scene::default() };
    scene.fluid.dt = -0.1;
    scene.fluid.nx = 1_000_000;
    scene.forces.drag.k_drag = f32::NAN;
    scene.sparks.speed_limit = -1.0;
    scene.emission.probability = 2.0;
    scene.chaos.phi = f32::NAN;
    let err = Simulation::new(scene).unwrap_err().to_string();
    for field in [
        "version",
        "fluid.dt",
        "fluid.nx",
        "forces.drag.k_drag",
        "sparks.speed_limit",
        "emission.probability",
        "chaos.phi",
    ] {
        assert!(err.contains(field), "`{field}` missing from: {err}");
    }
    assert!(Scene::default().validate().is_ok());
}

#[test]
fn scenes_round_trip_through_serde_and_reject_unknown_keys() {
    let scene = small(Method::Kim2017);
    let json = serde_json::to_string(&scene).unwrap();
    let back: Scene = serde_json::from_str(&json).unwrap();
    assert_eq!(back, scene);
    let partial: Scene = serde_json::from_str(r#"{"version": 1, "method": "kim2017"}"#).unwrap();
    assert_eq!(partial, Scene { method: Method::Kim2017, ..Scene::default() });
    let unknown =
        serde_json::from_str::<Scene>(r#"{"version": 1, "forces": {"drag": {"k_drag": 1, "typo": 2}}}"#);
    assert!(unknown.unwrap_err().to_string().contains("typo"));
}

#[test]
fn emission_respects_the_cap_over_a_long_run() {
    let mut scene = small(Method::Paper);
    scene.emission.max_live = 150;
    scene.emission.probability = 1.0;
    scene.emission.budget_per_step = 1000;
    let mut sim = Simulation::new(scene).unwrap();
    let mut peak = 0;
    for _ in 0..200 {
        peak = peak.max(sim.step().unwrap().live);
    }
    assert!(peak <= 150, "peak {peak}");
    assert!(peak >= 100, "the cap was never approached (peak {peak}), so the test shows nothing");
    // Sparks are kept sorted by cell, not by id; ids are still unique and below the
    // emitter's next id.
    let mut ids = sim.sparks().ids().to_vec();
    ids.sort_unstable();
    assert!(ids.windows(2).all(|w| w[0] < w[1]), "duplicate spark ids");
    assert!(ids.last().is_some_and(|&m| m < sim.emitter().next_id()));
}

/// `ember_cooling` gives every spark its own temperature, set to the gas temperature at
/// its first step and then relaxing toward the gas around it, faster in cool air: sparks
/// that have flown into cool air are cooler than the gas they were born in, never hotter
/// than 1, and the method's motion is unchanged (the force adds no acceleration).
#[test]
fn embers_cool_as_they_fly_into_cool_air() {
    let mut scene = small(Method::Paper);
    (scene.fluid.nx, scene.fluid.ny) = (96, 96);
    scene.emission.probability = 0.3;
    scene.forces.ember_cooling = Some(ff_forces::EmberCooling::default());
    let mut with = Simulation::new(scene.clone()).unwrap();
    scene.forces.ember_cooling = None;
    let mut without = Simulation::new(scene).unwrap();
    for _ in 0..80 {
        with.step().unwrap();
        without.step().unwrap();
    }
    let s = with.sparks();
    assert_eq!(s.positions(), without.sparks().positions(), "no acceleration, same motion");
    assert!(without.sparks().column(ff_forces::EMBER_TEMPERATURE).is_none());
    let ember = s.column(ff_forces::EMBER_TEMPERATURE).unwrap();
    assert!(ember.iter().all(|t| (0.0..=1.0).contains(t)), "finite and in [0, 1]");
    // Old sparks in cool gas (`T_i < 0.1`): their embers have cooled well below the
    // flame's 1.0, toward the gas.
    let old_cool: Vec<usize> =
        (0..s.len()).filter(|&i| s.ages()[i] > 1.5 && s.temperatures()[i] < 0.1).collect();
    assert!(old_cool.len() > 10, "{} old sparks in cool air", old_cool.len());
    let mean = old_cool.iter().map(|&i| ember[i]).sum::<f32>() / old_cool.len() as f32;
    assert!(mean < 0.2, "old embers in cool air have dimmed: mean {mean}");
    // They relax toward the gas, so they lag it: still warmer than the cool air around.
    let gas = old_cool.iter().map(|&i| s.temperatures()[i]).sum::<f32>() / old_cool.len() as f32;
    assert!(mean > gas, "embers {mean} lag the gas {gas}");
    // Young sparks are still near the temperature they were born at.
    let young: Vec<usize> = (0..s.len()).filter(|&i| s.ages()[i] <= 0.35).collect();
    assert!(!young.is_empty());
    let young_mean = young.iter().map(|&i| ember[i]).sum::<f32>() / young.len() as f32;
    assert!(young_mean > 2.0 * mean, "young {young_mean} vs old {mean}");
}
