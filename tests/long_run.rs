//! Long runs of both presets stay finite and bounded.

use ff_sim::{Method, Scene, Simulation};

/// 2000 steps (200 s of simulated time) of each preset on a 128^2 version of the rising
/// flame: every field and spark stays finite, and the live count never exceeds the cap.
/// (128^2 rather than 256^2 keeps the test to seconds; the physics per step is the same.)
#[test]
fn two_thousand_steps_of_each_preset_stay_finite_under_the_cap() {
    std::thread::scope(|s| {
        for method in [Method::Paper, Method::Kim2017] {
            s.spawn(move || {
                let mut scene = Scene { method, ..Scene::default() };
                scene.fluid.nx = 128;
                scene.fluid.ny = 128;
                let cap = scene.emission.max_live;
                let limit = scene.sparks.speed_limit;
                let mut sim = Simulation::new(scene).unwrap();
                let mut peak = 0;
                for step in 0..2000 {
                    let r = sim.step().unwrap_or_else(|e| panic!("{method}: {e}"));
                    assert!(r.live <= cap, "{method} step {step}: {} live > cap {cap}", r.live);
                    assert_eq!(r.removed.non_finite, 0, "{method} step {step}: a spark went non-finite");
                    assert!(r.fluid.converged, "{method} step {step}: pressure solve did not converge");
                    peak = peak.max(r.live);
                }
                let s = sim.sparks();
                assert!(s.positions().iter().chain(s.velocities()).all(|v| v.is_finite()));
                assert!(s.velocities().iter().all(|v| v.length() <= limit * (1.0 + 1e-5)));
                assert!(sim.fluid().temperature().as_slice().iter().all(|t| t.is_finite()));
                assert!(peak > 0, "{method}: no sparks were ever alive");
                eprintln!("{method}: peak {peak} live, removed {:?}", sim.removed_total());
            });
        }
    });
}
