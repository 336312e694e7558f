//! Large time steps, blow-ups and huge accelerations: what the step promises when the
//! scene pushes it hard.

use ff_fluid::{Advection, FluidConfig, FluidSim, SolverKind, Substepping};
use ff_forces::{ForceContext, SparkForce};
use ff_grid::Vector;
use ff_sim::{Method, Scene, Simulation};

fn all_finite(values: &[f32]) -> bool {
    values.iter().all(|x| x.is_finite())
}

/// The substeps and trace pieces a step of `cfl` cells must take. Under `Split` (and with
/// MacCormack): `ceil(cfl / max_cfl)` substeps, no pieces. Under `Trace`: one substep and
/// `ceil(cfl h / trace_length)` pieces. Each at least 1 and at most `max_substeps`.
fn expected_substeps(cfl: f32, config: &FluidConfig) -> (usize, usize) {
    let clamp = |x: f32| (x.ceil().max(1.0) as usize).min(config.max_substeps);
    if config.substepping == Substepping::Split || config.advection == Advection::MacCormack {
        (clamp(cfl / config.max_cfl), 0)
    } else {
        (1, clamp(cfl / config.nx as f32 / config.trace_length))
    }
}

/// The gas speed a stable flame of the default scene stays under at any `dt`: the inlet
/// blows at 0.25 units/s, and buoyancy (`alpha T = 0.03 x 5 = 0.15` units/s^2 at the
/// source) adds about 0.5 over the height of the domain. The one step that is not split
/// is the first (its CFL is measured on the gas at rest), where buoyancy adds
/// `dt alpha T = 1.5` at `dt = 10`. A blow-up would go far beyond.
const MAX_GAS_SPEED: f32 = 5.0;

/// Up to 100 x the default `dt` (10 s a step), the flame alone stays finite and bounded
/// under both policies: the step is split (or its trace cut) as asked, up to
/// `max_substeps` (16) beyond which each piece moves further than its bound, which the
/// semi-Lagrangian and (clamped) MacCormack schemes take in their stride.
#[test]
fn the_flame_is_stable_at_100_times_the_default_dt() {
    let policies = [
        (Advection::SemiLagrangian, Substepping::Trace),
        (Advection::SemiLagrangian, Substepping::Split),
        (Advection::MacCormack, Substepping::Trace),
    ];
    for (advection, substepping) in policies {
        let default = FluidConfig::default();
        let config =
            FluidConfig { nx: 64, ny: 64, dt: 100.0 * default.dt, advection, substepping, ..default };
        let mut sim = FluidSim::new(config.clone(), 1).unwrap();
        let mut capped = 0;
        for step in 0..100 {
            let cfl = sim.cfl();
            let stats = sim.step();
            let at = format!("{advection:?} {substepping:?} step {step}");
            assert_eq!(
                (stats.substeps, stats.trace_pieces),
                expected_substeps(cfl, &config),
                "{at}: cfl {cfl}"
            );
            capped += usize::from(stats.substeps.max(stats.trace_pieces) == config.max_substeps);
            assert!(stats.converged, "{at}: the pressure solve did not converge");
            let v = sim.velocity();
            assert!(all_finite(v.u.as_slice()) && all_finite(v.v.as_slice()), "{at}: velocity");
            assert!(all_finite(sim.temperature().as_slice()), "{at}: temperature");
            assert!(v.max_abs() <= MAX_GAS_SPEED, "{at}: gas at {} units/s", v.max_abs());
        }
        assert!(capped > 50, "{advection:?} {substepping:?}: only {capped} steps needed all 16");
    }
}

/// The whole simulation (sparks included) at 1, 10, 30 and 100 x the default `dt`:
/// every step succeeds, fields and sparks stay finite, no spark goes non-finite, the gas
/// stays under [`MAX_GAS_SPEED`] and the sparks under the speed limit.
#[test]
fn the_simulation_is_stable_up_to_100_times_the_default_dt() {
    for factor in [1.0, 10.0, 30.0, 100.0] {
        let mut scene = Scene { method: Method::Paper, ..Scene::default() };
        scene.fluid.nx = 64;
        scene.fluid.ny = 64;
        scene.fluid.dt *= factor;
        let (limit, config) = (scene.sparks.speed_limit, scene.fluid.clone());
        let mut sim = Simulation::new(scene).unwrap();
        let (mut max_substeps, mut max_gas, mut max_live) = (0, 0.0f32, 0);
        for step in 0..100 {
            // At large dt the emission criterion (a rate, dE/dt) rarely fires: sparks are
            // also placed by hand in the inlet, three a step.
            for k in 0..3 {
                sim.spawn(Vector::new(0.46 + 0.04 * k as f32, 0.07), Vector::ZERO, 0.004);
            }
            let cfl = sim.fluid().cfl();
            let r = sim.step().unwrap_or_else(|e| panic!("{factor} x dt: {e}"));
            let at = format!("{factor} x dt, step {step}");
            assert_eq!((r.fluid.substeps, r.fluid.trace_pieces), expected_substeps(cfl, &config), "{at}");
            assert_eq!(r.removed.non_finite, 0, "{at}: {:?}", r.removed);
            let v = sim.fluid().velocity();
            assert!(all_finite(v.u.as_slice()) && all_finite(v.v.as_slice()), "{at}: velocity");
            assert!(all_finite(sim.fluid().temperature().as_slice()), "{at}: temperature");
            max_gas = max_gas.max(v.max_abs());
            max_substeps = max_substeps.max(r.fluid.substeps.max(r.fluid.trace_pieces));
            max_live = max_live.max(r.live);
            let s = sim.sparks();
            assert!(s.positions().iter().chain(s.velocities()).all(|p| p.is_finite()), "{at}");
            assert!(s.velocities().iter().all(|v| v.length() <= limit * (1.0 + 1e-6)), "{at}");
        }
        assert!(max_gas <= MAX_GAS_SPEED, "{factor} x dt: gas at {max_gas} units/s");
        // Every spark is alive or was removed for a counted reason, none as non-finite.
        // At 1 x dt sparks live for seconds; from 10 x on, one step carries a spark at the
        // speed limit (1.5 units/s) a domain width or more, or past `max_age` (8 s).
        let removed = sim.removed_total();
        assert_eq!(removed.non_finite, 0, "{factor} x dt: {removed:?}");
        let placed = 300 + sim.emitted_total();
        assert_eq!(removed.total() + sim.sparks().len() as u64, placed, "{factor} x dt: {removed:?}");
        if factor == 1.0 {
            assert!(max_live > 0, "no sparks lived through a step");
        }
        if factor >= 10.0 {
            assert!(max_substeps > 1, "{factor} x dt: the traces were never cut");
        }
    }
}

/// A valid scene that blows up in about 20 steps (the one `fireflake`'s divergence test
/// runs): the pressure solve is cut to one Jacobi sweep, so the velocity is never made
/// divergence-free, and nothing then holds back vorticity confinement at `eps = 10^6`
/// (it multiplies the swirl by about `1 + eps dt` a step) or the implicit viscosity at
/// `nu dt / h^2 = 10^11`; the velocity overflows `f32`.
fn blow_up() -> Scene {
    let mut scene = Scene::default();
    scene.fluid.nx = 32;
    scene.fluid.ny = 32;
    scene.fluid.dt = 100.0;
    scene.fluid.substepping = Substepping::Split;
    scene.fluid.max_substeps = 1;
    scene.fluid.vorticity = 1e6;
    scene.fluid.viscosity = 1e6;
    scene.fluid.solver = SolverKind::Jacobi;
    scene.fluid.max_iterations = 1;
    scene
}

/// A valid scene whose velocity turns NaN in its second step without any face passing
/// through infinity first: the same one-sweep pressure solve, an inlet at `T = 10^6`
/// blowing at `10^6` units/s under buoyancy `10^6`, and every step split into 1024
/// substeps.
fn nan_blow_up() -> Scene {
    let mut scene = Scene::default();
    scene.fluid.nx = 32;
    scene.fluid.ny = 32;
    scene.fluid.buoyancy = 1e6;
    scene.fluid.substepping = Substepping::Split;
    scene.fluid.max_cfl = 0.01;
    scene.fluid.max_substeps = 1024;
    scene.fluid.solver = SolverKind::Jacobi;
    scene.fluid.max_iterations = 1;
    scene.fluid.sources[0].temperature = 1e6;
    scene.fluid.sources[0].velocity = [1e6, 1e6];
    scene
}

#[test]
fn the_blow_up_scenes_are_valid() {
    assert_eq!(blow_up().validate(), Ok(()));
    assert_eq!(nan_blow_up().validate(), Ok(()));
}

/// Steps `scene` until it fails: the step that first leaves a non-finite value in the
/// flame returns `Diverged { step, field }` naming itself, and every step before it left
/// the fields finite.
fn assert_diverges(scene: Scene, within: u64) {
    let mut sim = Simulation::new(scene).unwrap();
    for step in 0..within {
        match sim.step() {
            Ok(_) => {
                let f = sim.fluid();
                let v = f.velocity();
                let finite = all_finite(v.u.as_slice())
                    && all_finite(v.v.as_slice())
                    && all_finite(f.temperature().as_slice());
                assert!(finite, "step {step} returned Ok with a non-finite field");
            }
            Err(d) => {
                assert_eq!(d.step, step);
                assert!(d.field == "velocity" || d.field == "temperature", "{d:?}");
                assert!(d.to_string().contains(&format!("step {step}")), "{d}");
                return;
            }
        }
    }
    panic!("the scene did not blow up in {within} steps");
}

#[test]
fn a_blow_up_is_reported_as_diverged_at_its_step() {
    assert_diverges(blow_up(), 60);
}

#[test]
fn a_blow_up_to_nan_is_reported_as_diverged_at_its_step() {
    assert_diverges(nan_blow_up(), 10);
}

/// The live cap is bounded (far below the step's `u32` spark indices): `MAX_LIVE` is
/// accepted, one more is a problem naming `emission.max_live` (and `Simulation::new`
/// refuses it).
#[test]
fn the_live_cap_is_bounded() {
    let scene = |max_live| {
        let mut s = Scene::default();
        s.emission.max_live = max_live;
        s
    };
    assert_eq!(scene(ff_emit::MAX_LIVE).validate(), Ok(()));
    for max_live in [ff_emit::MAX_LIVE + 1, u32::MAX as usize, usize::MAX] {
        let p = scene(max_live).validate().unwrap_err();
        assert_eq!(p.len(), 1, "{max_live}: {p:?}");
        assert_eq!(p[0].path, "emission.max_live");
        assert!(p[0].message.contains(&max_live.to_string()), "{}", p[0]);
        assert!(Simulation::new(scene(max_live)).is_err());
    }
}

/// The same acceleration on every spark.
struct Constant(Vector);

impl SparkForce for Constant {
    fn add_accelerations(&self, _: &ForceContext<'_>, accel: &mut [Vector]) {
        accel.fill(self.0);
    }
}

/// A huge but finite acceleration leaves a spark at the speed limit, moving the way it
/// was pushed.
#[test]
fn a_huge_acceleration_leaves_the_spark_at_the_speed_limit() {
    for push in [1e10, 1e19, 1e20, 1e30, 3e38] {
        for method in [Method::Paper, Method::Kim2017] {
            let mut scene = Scene { method, ..Scene::default() };
            scene.fluid.nx = 32;
            scene.fluid.ny = 32;
            let limit = scene.sparks.speed_limit;
            let mut sim = Simulation::builder(scene)
                .emission(false)
                .force(Constant(Vector::new(push, -push)))
                .build()
                .unwrap();
            sim.spawn(Vector::new(0.5, 0.5), Vector::ZERO, 0.004);
            let r = sim.step().unwrap();
            assert_eq!(r.live, 1, "{method} {push}: {:?}", r.removed);
            let v = sim.sparks().velocities()[0];
            assert!((v.length() - limit).abs() <= 1e-5 * limit, "{method} {push}: {v}");
            assert!(v.x > 0.0 && v.y < 0.0, "{method} {push}: {v}");
        }
    }
}
