//! The paper's claims in 3D (MODEL.md, "In three dimensions"): the paper's method against
//! Kim et al. 2017 on the same 3D flame and seed, by the same metrics as in 2D, on 3D
//! positions (cool-spread tiles are cubes of 1/32 of the width; a sideways reversal is a
//! sign change of `v_x` or of `v_z`).

use ff_fluid::Source;
use ff_sim::{D3, Method, RunMetrics, Scene, Simulation};

/// Frames compared (6 s).
const FRAMES: usize = 60;

/// The 3D rising flame (its square floor inlet) in an 80^3 box, every candidate cell
/// spawning up to 300 sparks a step: enough sparks that the cube tiles of the cool-spread
/// measure (32^3 of them) are a question of where sparks go, not only of how many there
/// are.
fn scene(method: Method, seed: u64) -> Scene {
    let mut s = Scene { method, seed, ..Scene::default() };
    s.fluid.nx = 80;
    s.fluid.ny = 80;
    s.fluid.nz = Some(80);
    s.fluid.sources = vec![Source::rising_flame_3d()];
    s.emission.probability = 1.0;
    s.emission.budget_per_step = 300;
    s.emission.max_live = 100_000;
    s
}

fn run(method: Method, seed: u64) -> (RunMetrics, usize) {
    let mut sim = Simulation::<D3>::from_scene(scene(method, seed)).expect("valid 3D scene");
    let mut live = 0;
    for _ in 0..FRAMES {
        live = sim.step().expect("the 3D flame stays finite").live;
    }
    (*sim.run_metrics(), live)
}

/// Figs. 2, 3 and 5 in 3D.
///
/// Measured here (seed 1): speed spread 0.469 vs 0.351 (1.34x), reversals per unit rise
/// 22.9 vs 2.03 (11x), cool spread 0.085 vs 0.055 of the tiles (1.55x), coverage 0.86
/// vs 0.25 (3.5x). The asserted margins (1.15x, 3x, 1.25x, 1.5x) are about half the
/// measured excess, as in the 2D test. As in 2D, `paper` keeps fewer sparks alive (5.6k vs
/// 17k here): the chaos term speeds up the sparks in cool air, which leave the box sooner;
/// they still cover more of it.
#[test]
fn paper_disperses_more_than_kim2017_on_the_same_3d_flame() {
    let (paper, paper_live) = run(Method::Paper, 1);
    let (kim, kim_live) = run(Method::Kim2017, 1);
    eprintln!("paper   ({paper_live} live): {paper:?}");
    eprintln!("kim2017 ({kim_live} live): {kim:?}");
    assert!(paper_live > 1000 && kim_live > 1000, "{paper_live} and {kim_live} live");
    assert!(
        paper.speed_spread >= 1.15 * kim.speed_spread,
        "speed spread: paper {} vs kim2017 {}",
        paper.speed_spread,
        kim.speed_spread
    );
    assert!(
        paper.reversals_per_rise >= 3.0 * kim.reversals_per_rise,
        "reversals per unit rise: paper {} vs kim2017 {}",
        paper.reversals_per_rise,
        kim.reversals_per_rise
    );
    assert!(
        paper.dispersed_cool_fraction >= 0.2,
        "paper dispersed-in-cool-air {}",
        paper.dispersed_cool_fraction
    );
    assert_eq!(kim.dispersed_cool_fraction, 0.0);
    assert!(
        paper.coverage >= 1.5 * kim.coverage,
        "coverage: paper {} vs kim2017 {}",
        paper.coverage,
        kim.coverage
    );
    assert!(
        paper.cool_spread >= 1.25 * kim.cool_spread,
        "cool spread: paper {} vs kim2017 {}",
        paper.cool_spread,
        kim.cool_spread
    );
}
