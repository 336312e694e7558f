//! The paper's method against its previous method (Kim et al. 2017) on the same flame and
//! seed: the claims of Figs. 2-5, as numbers.

use ff_grid::Vector;
use ff_sim::{Method, RunMetrics, Scene, Simulation};

/// The frames compared. The paper's Fig. 3 is taken at frame 37; 100 frames (10 s) covers
/// that moment and the flame's settled state.
const FRAMES: usize = 100;

fn run(method: Method) -> (RunMetrics, usize) {
    let mut sim = Simulation::new(Scene { method, ..Scene::default() }).expect("default scene is valid");
    let mut live = 0;
    for _ in 0..FRAMES {
        live = sim.step().expect("the default flame stays finite").live;
    }
    (*sim.run_metrics(), live)
}

/// Figs. 3-5 on the default rising flame (256^2, dt 0.1, seed 1).
///
/// Margins: measured ratios paper / kim2017 here are 2.9x for the speed spread (0.62 vs
/// 0.22), 6.3x for reversals per unit rise (13.8 vs 2.2) and 1.5x for coverage (0.73 vs
/// 0.48); the asserted margins (1.5x, 3x, 1.2x) are about half the measured excess, so
/// the test fails when a method stops doing what the figure shows, not on noise.
///
/// Fig. 3 is read as *spread* (docs/model.md): the sparks in cool air (`T_i < 0.1`) cover
/// clearly more of the domain's tiles of 1/32 of the width under `paper`. Measured mean
/// cool spread here 0.496 vs 0.309 of the 1024 tiles (1.60x); with seeds 2-4, 0.494 vs
/// 0.298, 0.503 vs 0.280 and 0.497 vs 0.304 (1.66x, 1.80x, 1.63x). The `paper` forces
/// with the chaos term switched off (`phi` and both `delta`s 0) reach only 1.05x-1.07x
/// of kim2017 on seeds 1-4, so the asserted 1.3x (about half the measured excess) holds
/// because of chaotic advection, not because of the other forces.
///
/// The plain fraction of sparks in cool air does *not* separate the methods on this flame
/// (0.59 vs 0.64): the chaos term speeds up exactly the sparks in cool air, which then
/// leave the domain sooner. It is not the claim and is not asserted.
#[test]
fn paper_disperses_more_than_kim2017_on_the_same_flame() {
    let (paper, paper_live) = run(Method::Paper);
    let (kim, kim_live) = run(Method::Kim2017);
    eprintln!("paper   ({paper_live} live): {paper:?}");
    eprintln!("kim2017 ({kim_live} live): {kim:?}");
    assert!(paper_live > 0 && kim_live > 0);

    // Fig. 5: neighbours move at widely different speeds under `paper`.
    assert!(
        paper.speed_spread >= 1.5 * kim.speed_spread,
        "speed spread: paper {} vs kim2017 {}",
        paper.speed_spread,
        kim.speed_spread
    );
    // Fig. 2: the chaos term makes sparks zigzag: many more horizontal reversals per rise.
    assert!(
        paper.reversals_per_rise >= 3.0 * kim.reversals_per_rise,
        "reversals per unit rise: paper {} vs kim2017 {}",
        paper.reversals_per_rise,
        kim.reversals_per_rise
    );
    // Fig. 3: `paper` keeps dispersed sparks in the cool air around the flame; `kim2017`
    // has none (its sparks only follow the flame's flow)...
    assert!(
        paper.dispersed_cool_fraction >= 0.2,
        "paper dispersed-in-cool-air {}",
        paper.dispersed_cool_fraction
    );
    assert_eq!(kim.dispersed_cool_fraction, 0.0);
    // ...and they spread over more of the air around it.
    assert!(
        paper.coverage >= 1.2 * kim.coverage,
        "coverage: paper {} vs kim2017 {}",
        paper.coverage,
        kim.coverage
    );
    // The Fig. 3 claim: the sparks in cool air occupy clearly more of the domain.
    assert!(
        paper.cool_spread >= 1.3 * kim.cool_spread,
        "cool spread: paper {} vs kim2017 {}",
        paper.cool_spread,
        kim.cool_spread
    );
}

/// Reversals and steps alive of one spark released at the flame's base after the flame
/// has warmed up (Fig. 2).
fn trace(method: Method, seed: u64) -> (u64, u64, f64) {
    let scene = Scene { method, seed, ..Scene::default() };
    let mut sim = Simulation::builder(scene).emission(false).build().expect("valid scene");
    for _ in 0..30 {
        sim.step().expect("finite");
    }
    sim.spawn(Vector::new(0.5, 0.1), Vector::ZERO, 0.004);
    let (mut steps, mut reversals, mut rise) = (0u64, 0u64, 0.0);
    while !sim.sparks().is_empty() && steps < 200 {
        let r = sim.step().expect("finite");
        reversals += r.metrics.reversals;
        rise += r.metrics.rise;
        steps += 1;
    }
    (reversals, steps, rise)
}

/// A lone buoyant spark zigzags under `paper` and does not under `kim2017`.
///
/// Over seeds 1-3 the paper's spark reversed its horizontal direction 8, 19 and 20 times in
/// 49, 81 and 68 steps; the previous method's 3, 0 and 1 times in 81 steps each. Asserted:
/// at least 15 reversals over the three releases under `paper`, and at least 2.5x the
/// previous method's reversals per step (measured: about 13x).
#[test]
fn lone_spark_zigzags_under_paper_only() {
    let (mut paper, mut kim) = ((0, 0, 0.0), (0, 0, 0.0));
    for seed in 1..=3 {
        let p = trace(Method::Paper, seed);
        let k = trace(Method::Kim2017, seed);
        eprintln!("seed {seed}: paper {p:?}, kim2017 {k:?} (reversals, steps, rise)");
        paper = (paper.0 + p.0, paper.1 + p.1, paper.2 + p.2);
        kim = (kim.0 + k.0, kim.1 + k.1, kim.2 + k.2);
    }
    assert!(paper.2 > 0.0 && kim.2 > 0.0, "both sparks rise");
    let rate = |(r, s, _): (u64, u64, f64)| r as f64 / s.max(1) as f64;
    assert!(paper.0 >= 15, "paper's spark reversed only {} times", paper.0);
    assert!(
        rate(paper) >= 2.5 * rate(kim),
        "reversals per step: paper {} vs kim2017 {}",
        rate(paper),
        rate(kim)
    );
}
