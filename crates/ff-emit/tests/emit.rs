//! Behaviour of the emitter through its public API: the criterion of eqs. 8-9, the
//! bounds, ids, determinism, and (property-based) the invariants of every spawn.

use std::collections::{HashSet, VecDeque};

use ff_emit::{EmitError, EmitStats, Emitter, EmitterConfig, Spawn};
use ff_grid::{Field, GridShape, Lattice, MacGrid, Real, StepContext, Vector};
use proptest::prelude::*;

const DT: Real = 0.1;

/// Every candidate accepted, no budget, no cap, no velocity jitter.
fn open_config() -> EmitterConfig {
    EmitterConfig {
        probability: 1.0,
        budget_per_step: usize::MAX,
        max_live: ff_emit::MAX_LIVE,
        velocity_jitter: 0.0,
        ..EmitterConfig::default()
    }
}

fn shape(nx: usize, ny: usize) -> GridShape {
    GridShape::new(nx, ny).unwrap()
}

/// Runs `emit` on a fresh output vector.
fn step(
    em: &mut Emitter,
    vel: &MacGrid,
    temp: &Field,
    k: u64,
    seed: u64,
    n_live: usize,
) -> (EmitStats, Vec<Spawn>) {
    let mut out: Vec<Spawn> = Vec::new();
    let st = em.emit(&StepContext::new(*em.shape(), DT, seed).at(k), vel, temp, n_live, &mut out);
    assert_eq!(st.emitted, out.len());
    assert_eq!(st.accepted, st.emitted + st.dropped_budget + st.dropped_cap, "{st:?}");
    (st, out)
}

/// The candidate cells of eq. 9, computed here independently of the crate (cell-centre
/// velocity = mean of the two faces on each axis).
fn expected_candidates(
    cfg: &EmitterConfig,
    v0: &MacGrid,
    t0: &Field,
    v1: &MacGrid,
    t1: &Field,
    dt: Real,
) -> HashSet<(usize, usize)> {
    let s = *t0.shape();
    let energy = |v: &MacGrid, t: &Field, i: usize, j: usize| {
        let uc = 0.5 * (v.u.get(i, j) + v.u.get(i + 1, j));
        let vc = 0.5 * (v.v.get(i, j) + v.v.get(i, j + 1));
        cfg.c_t * t.get(i, j) + 0.5 * cfg.rho * (uc * uc + vc * vc)
    };
    let mut set = HashSet::new();
    for j in 0..s.ny() {
        for i in 0..s.nx() {
            let rate = (energy(v1, t1, i, j) - energy(v0, t0, i, j)) / dt;
            if rate > cfg.k_e && cfg.c_t * t1.get(i, j) > cfg.k_t {
                set.insert((i, j));
            }
        }
    }
    set
}

/// A hot disc of temperature 5 and radius `r` about `c`.
fn disc(s: GridShape, c: Vector, r: Real) -> Field {
    Field::from_fn(s, Lattice::Centre, |p| if (p - c).length() < r { 5.0 } else { 0.0 })
}

#[test]
fn cold_cells_never_emit_even_when_the_gas_speeds_up() {
    let s = shape(16, 16);
    let cfg = open_config();
    let below = cfg.k_t / cfg.c_t * 0.95;
    let cold = Field::filled(s, Lattice::Centre, below);
    let still = MacGrid::zeros(s);
    let gust = MacGrid::from_fn(s, |p| Vector::new(3.0 + p.y, -2.0 * p.x));
    let mut em = Emitter::new(s, cfg).unwrap();
    step(&mut em, &still, &cold, 0, 1, 0);
    for k in 1..6 {
        let vel = if k % 2 == 1 { &gust } else { &still };
        let (st, out) = step(&mut em, vel, &cold, k, 1, 0);
        assert_eq!(st.candidates, 0, "step {k}");
        assert!(out.is_empty());
    }

    // Control: the same gust over gas just above k_t emits everywhere, from the kinetic
    // term of eq. 8 alone.
    let warm = Field::filled(s, Lattice::Centre, cfg.k_t / cfg.c_t * 1.05);
    let mut em = Emitter::new(s, cfg).unwrap();
    step(&mut em, &still, &warm, 0, 1, 0);
    let (st, _) = step(&mut em, &gust, &warm, 1, 1, 0);
    assert_eq!(st.candidates, s.n_cells());
}

#[test]
fn a_steady_hot_flame_never_emits() {
    let s = shape(24, 24);
    let temp = disc(s, Vector::new(0.5, 0.4), 0.3);
    let c = s.extent() * 0.5;
    let vel = MacGrid::from_fn(s, |p| Vector::new(-(p.y - c.y), p.x - c.x) * 2.0);
    let mut em = Emitter::new(s, open_config()).unwrap();
    for k in 0..5 {
        let (st, out) = step(&mut em, &vel, &temp, k, 3, 0);
        assert_eq!(st, EmitStats::default(), "step {k}");
        assert!(out.is_empty());
    }
}

#[test]
fn the_rate_threshold_divides_by_dt() {
    // E rises by 0.05 or 0.07 over dt = 0.1: rates 0.5 and 0.7 against k_e = 0.6.
    let s = shape(4, 4);
    let vel = MacGrid::zeros(s);
    for (rise, emits) in [(0.05, false), (0.07, true)] {
        let mut em = Emitter::new(s, open_config()).unwrap();
        step(&mut em, &vel, &Field::filled(s, Lattice::Centre, 3.0), 0, 1, 0);
        let (st, _) = step(&mut em, &vel, &Field::filled(s, Lattice::Centre, 3.0 + rise), 1, 1, 0);
        assert_eq!(st.candidates > 0, emits, "rise {rise}: {st:?}");
    }
}

#[test]
fn a_growing_front_emits_from_the_cells_it_reached() {
    let s = shape(32, 32);
    let cfg = EmitterConfig { velocity_jitter: 0.02, ..open_config() };
    let centre = Vector::new(0.45, 0.35);
    let v0 = MacGrid::from_fn(s, |p| Vector::new(0.3 * (p.x - 0.5), 0.6));
    let v1 = MacGrid::from_fn(s, |p| Vector::new(0.3 * (p.x - 0.5), 0.7));
    let t0 = disc(s, centre, 0.12);
    let t1 = disc(s, centre + Vector::new(0.0, 0.03), 0.18);
    let expected = expected_candidates(&cfg, &v0, &t0, &v1, &t1, DT);
    assert!(expected.len() > 20, "the scene must have a front");

    let mut em = Emitter::new(s, cfg).unwrap();
    step(&mut em, &v0, &t0, 0, 5, 0);
    let (st, out) = step(&mut em, &v1, &t1, 1, 5, 0);
    assert_eq!(st.candidates, expected.len());
    assert_eq!(out.len(), expected.len());

    let h = s.h();
    let tol = 0.5 * h * cfg.position_jitter * (1.0 + 1e-4);
    let mut cells = HashSet::new();
    for sp in &out {
        assert!(s.contains(sp.position), "{sp:?}");
        let (i, j) = s.cell_of(sp.position);
        // The cell it was born in, allowing for rounding at a cell edge.
        let home = expected
            .iter()
            .copied()
            .find(|&(ci, cj)| {
                let d = (sp.position - s.cell_centre(ci, cj)).abs();
                d.x <= tol && d.y <= tol && ci.abs_diff(i) <= 1 && cj.abs_diff(j) <= 1
            })
            .unwrap_or_else(|| panic!("{sp:?} is not in a candidate cell"));
        assert!(cells.insert(home), "two spawns from cell {home:?}");
        let gas = v1.sample(sp.position);
        assert!((sp.velocity - gas).length() <= cfg.velocity_jitter * (1.0 + 1e-4) + 1e-6);
        assert!((cfg.radius_min..=cfg.radius_max).contains(&sp.radius));
        assert_eq!(sp.eta, cfg.eta_init);
    }
    assert_eq!(cells, expected);
}

#[test]
fn zero_position_jitter_spawns_at_cell_centres() {
    let s = shape(8, 8);
    let cfg = EmitterConfig { position_jitter: 0.0, ..open_config() };
    let vel = MacGrid::zeros(s);
    let mut em = Emitter::new(s, cfg).unwrap();
    step(&mut em, &vel, &disc(s, Vector::new(0.5, 0.5), 0.2), 0, 1, 0);
    let (_, out) = step(&mut em, &vel, &disc(s, Vector::new(0.5, 0.5), 0.4), 1, 1, 0);
    assert!(!out.is_empty());
    for sp in &out {
        let (i, j) = s.cell_of(sp.position);
        assert!((sp.position - s.cell_centre(i, j)).length() < 1e-6);
    }
}

/// A flame filling the grid whose temperature rises every step: every cell a candidate,
/// every step.
fn rising(s: GridShape, k: u64) -> Field {
    Field::filled(s, Lattice::Centre, 3.0 + k as Real)
}

#[test]
fn the_live_cap_holds_near_the_limit() {
    let s = shape(32, 32);
    let cfg = EmitterConfig { max_live: 500, ..open_config() };
    let vel = MacGrid::zeros(s);
    for n_live in [0, 1, 497, 499, 500, 501, 10_000] {
        let mut em = Emitter::new(s, cfg).unwrap();
        step(&mut em, &vel, &rising(s, 0), 0, 9, n_live);
        let (st, _) = step(&mut em, &vel, &rising(s, 1), 1, 9, n_live);
        assert_eq!(st.candidates, s.n_cells());
        let headroom = cfg.max_live.saturating_sub(n_live);
        assert_eq!(st.emitted, headroom.min(s.n_cells()), "n_live {n_live}");
        assert_eq!(st.dropped_cap, s.n_cells() - st.emitted);
    }
}

#[test]
fn budget_and_cap_hold_over_a_long_run() {
    let s = shape(24, 24);
    let cfg =
        EmitterConfig { probability: 0.3, budget_per_step: 40, max_live: 200, ..EmitterConfig::default() };
    let vel = MacGrid::from_fn(s, |p| Vector::new(0.2 * p.y, 0.5));
    let mut em = Emitter::new(s, cfg).unwrap();
    // A flickering flame: each cell's temperature oscillates with its own phase, so a
    // shifting half of the flame is heating up at any step.
    let flicker = |k: u64| {
        Field::from_fn(s, Lattice::Centre, |p| 5.0 + 2.0 * (0.9 * k as Real + 13.0 * p.x + 7.0 * p.y).sin())
    };
    // Simulated store: (id, step of death); lifetimes of 3..=12 steps.
    let mut live: VecDeque<(u64, u64)> = VecDeque::new();
    let (mut total, mut hit_cap, mut hit_budget) = (0, false, false);
    let mut out: Vec<Spawn> = Vec::new();
    for k in 0..300u64 {
        live.retain(|&(_, death)| death > k);
        let n_live = live.len();
        out.clear();
        let st = em.emit(&StepContext::new(*em.shape(), DT, 77).at(k), &vel, &flicker(k), n_live, &mut out);
        assert!(st.emitted <= cfg.budget_per_step, "step {k}: {st:?}");
        assert!(n_live + st.emitted <= cfg.max_live, "step {k}: {n_live} + {st:?}");
        hit_cap |= st.dropped_cap > 0;
        hit_budget |= st.dropped_budget > 0;
        for sp in &out {
            live.push_back((sp.id, k + 3 + sp.id % 10));
        }
        total += out.len();
        assert!(live.len() <= cfg.max_live);
    }
    assert!(total > 1000, "the flame must emit: {total}");
    assert!(hit_cap && hit_budget, "both bounds must bind: cap {hit_cap}, budget {hit_budget}");
}

#[test]
fn ids_are_unique_and_increasing_with_hand_placed_sparks() {
    let s = shape(16, 16);
    let cfg = EmitterConfig { probability: 0.4, budget_per_step: 30, ..EmitterConfig::default() };
    let vel = MacGrid::zeros(s);
    let mut em = Emitter::new(s, cfg).unwrap();
    let mut ids = Vec::new();
    for k in 0..60u64 {
        if k % 7 == 3 {
            let before = em.next_id();
            let id = em.allocate_id();
            assert_eq!(id, before);
            assert_eq!(em.next_id(), before + 1);
            ids.push(id);
        }
        let before = em.next_id();
        let (_, out) = step(&mut em, &vel, &rising(s, k), k, 11, 0);
        for (n, sp) in out.iter().enumerate() {
            assert_eq!(sp.id, before + n as u64, "ids are consecutive within a step");
        }
        ids.extend(out.iter().map(|sp| sp.id));
        assert_eq!(em.next_id(), before + out.len() as u64);
    }
    assert!(ids.len() > 500);
    assert!(ids.windows(2).all(|w| w[0] < w[1]), "strictly increasing");
    let unique: HashSet<_> = ids.iter().collect();
    assert_eq!(unique.len(), ids.len());
}

/// Two steps of a moving front with probabilistic acceptance and a binding budget.
fn run_front(seed: u64, k0: u64) -> Vec<Spawn> {
    let s = shape(32, 32);
    let cfg = EmitterConfig { probability: 0.6, budget_per_step: 25, ..EmitterConfig::default() };
    let vel = MacGrid::from_fn(s, |p| Vector::new((5.0 * p.y).sin(), 0.8));
    let mut em = Emitter::new(s, cfg).unwrap();
    let c = Vector::new(0.5, 0.3);
    let mut out: Vec<Spawn> = Vec::new();
    em.emit(&StepContext::new(*em.shape(), DT, seed).at(k0), &vel, &disc(s, c, 0.1), 0, &mut out);
    em.emit(&StepContext::new(*em.shape(), DT, seed).at(k0 + 1), &vel, &disc(s, c, 0.25), 0, &mut out);
    out
}

#[test]
fn same_inputs_same_spawns_other_seed_other_spawns() {
    let a = run_front(2024, 10);
    assert_eq!(a.len(), 25, "the budget binds");
    assert_eq!(a, run_front(2024, 10));
    let b = run_front(2025, 10);
    let c = run_front(2024, 11);
    assert_ne!(a, b, "another seed");
    assert_ne!(a, c, "another step");
    let pos =
        |v: &[Spawn]| v.iter().map(|s| (s.position.x.to_bits(), s.position.y.to_bits())).collect::<Vec<_>>();
    assert_ne!(pos(&a), pos(&b));
}

#[test]
fn the_budget_takes_an_unbiased_subset() {
    // Every cell of a 16 x 16 grid is a candidate every step; the budget keeps 16. Over
    // many steps the mean row of the kept cells must be the mean row of the grid, and the
    // top row must be reached as often as the bottom one.
    let s = shape(16, 16);
    let cfg = EmitterConfig { budget_per_step: 16, ..open_config() };
    let vel = MacGrid::zeros(s);
    let mut em = Emitter::new(s, cfg).unwrap();
    step(&mut em, &vel, &rising(s, 0), 0, 5, 0);
    let mut rows = vec![0usize; s.ny()];
    let mut cols = vec![0usize; s.nx()];
    let steps = 400;
    for k in 1..=steps {
        let (st, out) = step(&mut em, &vel, &rising(s, k), k, 5, 0);
        assert_eq!(st.emitted, 16);
        assert_eq!(st.dropped_budget, s.n_cells() - 16);
        for sp in &out {
            let (i, j) = s.cell_of(sp.position);
            rows[j] += 1;
            cols[i] += 1;
        }
    }
    let n = (steps * 16) as f64;
    let mean_row = rows.iter().enumerate().map(|(j, &c)| j as f64 * c as f64).sum::<f64>() / n;
    let mean_col = cols.iter().enumerate().map(|(i, &c)| i as f64 * c as f64).sum::<f64>() / n;
    assert!((mean_row - 7.5).abs() < 0.4, "mean row {mean_row}: {rows:?}");
    assert!((mean_col - 7.5).abs() < 0.4, "mean column {mean_col}: {cols:?}");
    // Each row expects 400; a binomial spread is about 19.
    for &c in rows.iter().chain(&cols) {
        assert!((300..=500).contains(&c), "rows {rows:?} cols {cols:?}");
    }
}

#[test]
fn validation_reports_every_problem_by_field() {
    let s = shape(4, 4);
    let cfg = EmitterConfig {
        k_e: Real::NAN,
        probability: -0.5,
        radius_min: 0.01,
        radius_max: 0.001,
        ..EmitterConfig::default()
    };
    let problems = cfg.validate().unwrap_err();
    let names: Vec<_> = problems.iter().map(|p| p.path.as_str()).collect();
    assert_eq!(names, ["k_e", "probability", "radius_max"]);
    match Emitter::new(s, cfg) {
        Err(EmitError::InvalidConfig(p)) => assert_eq!(p, problems),
        other => panic!("expected InvalidConfig, got {other:?}"),
    }
}

/// Random scene: grid, two temperature and velocity fields, a config, a live count.
#[derive(Debug, Clone)]
struct Scene {
    nx: usize,
    ny: usize,
    t0: Vec<Real>,
    t1: Vec<Real>,
    u0: Vec<Real>,
    v0: Vec<Real>,
    u1: Vec<Real>,
    v1: Vec<Real>,
    cfg: EmitterConfig,
    dt: Real,
    n_live: usize,
    seed: u64,
}

fn scene() -> impl Strategy<Value = Scene> {
    let cfg = (
        (0.0f32..=1.0, 0usize..40, 0usize..200),
        (0.0f32..=1.0, 0.0f32..2.0),
        (1e-4f32..0.02, 0.0f32..0.02),
        (0.0f32..3.0, 0.0f32..2.0),
    )
        .prop_map(|((probability, budget, max_live), (pj, vj), (rmin, rspan), (k_t, k_e))| {
            EmitterConfig {
                probability,
                budget_per_step: budget,
                max_live,
                position_jitter: pj,
                velocity_jitter: vj,
                radius_min: rmin,
                radius_max: rmin + rspan,
                k_t,
                k_e,
                ..EmitterConfig::default()
            }
        });
    (2usize..12, 2usize..12, cfg, 1e-3f32..1.0, 0usize..250, any::<u64>()).prop_flat_map(
        |(nx, ny, cfg, dt, n_live, seed)| {
            let c = nx * ny;
            let t = || prop::collection::vec(-1.0f32..10.0, c);
            let u = || prop::collection::vec(-4.0f32..4.0, (nx + 1) * ny);
            let v = || prop::collection::vec(-4.0f32..4.0, nx * (ny + 1));
            (t(), t(), u(), v(), u(), v()).prop_map(move |(t0, t1, u0, v0, u1, v1)| Scene {
                nx,
                ny,
                t0,
                t1,
                u0,
                v0,
                u1,
                v1,
                cfg,
                dt,
                n_live,
                seed,
            })
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn every_spawn_is_bounded_and_well_formed(sc in scene()) {
        let s = shape(sc.nx, sc.ny);
        let field = |lat, d: &Vec<Real>| Field::from_vec(s, lat, d.clone()).unwrap();
        let mac = |u: &Vec<Real>, v: &Vec<Real>| {
            let mut m = MacGrid::zeros(s);
            m.u = field(Lattice::FaceX, u);
            m.v = field(Lattice::FaceY, v);
            m
        };
        let (t0, t1) = (field(Lattice::Centre, &sc.t0), field(Lattice::Centre, &sc.t1));
        let (m0, m1) = (mac(&sc.u0, &sc.v0), mac(&sc.u1, &sc.v1));
        let cfg = sc.cfg;
        let mut em = Emitter::new(s, cfg).unwrap();
        let mut out: Vec<Spawn> = Vec::new();
        em.emit(&StepContext::new(*em.shape(), sc.dt, sc.seed).at(0), &m0, &t0, sc.n_live, &mut out);
        prop_assert!(out.is_empty());
        let first_id = em.next_id();
        let st = em.emit(&StepContext::new(*em.shape(), sc.dt, sc.seed).at(1), &m1, &t1, sc.n_live, &mut out);

        let expected = expected_candidates(&cfg, &m0, &t0, &m1, &t1, sc.dt);
        prop_assert_eq!(st.candidates, expected.len());
        prop_assert!(st.accepted <= st.candidates);
        prop_assert_eq!(st.accepted, st.emitted + st.dropped_budget + st.dropped_cap);
        prop_assert_eq!(out.len(), st.emitted);
        prop_assert!(out.len() <= cfg.budget_per_step);
        prop_assert!(out.len() <= cfg.max_live.saturating_sub(sc.n_live));
        prop_assert_eq!(st.emitted, st.accepted.min(cfg.budget_per_step).min(cfg.max_live.saturating_sub(sc.n_live)));
        let tol = 0.5 * s.h() * cfg.position_jitter * (1.0 + 1e-4) + 1e-6;
        for (n, sp) in out.iter().enumerate() {
            prop_assert_eq!(sp.id, first_id + n as u64);
            prop_assert!(sp.position.is_finite() && s.contains(sp.position), "{:?}", sp);
            prop_assert!(sp.velocity.is_finite(), "{:?}", sp);
            prop_assert!(sp.radius >= cfg.radius_min && sp.radius <= cfg.radius_max, "{:?}", sp);
            prop_assert_eq!(sp.eta, cfg.eta_init);
            let kick = (sp.velocity - m1.sample(sp.position)).length();
            prop_assert!(kick <= cfg.velocity_jitter * (1.0 + 1e-4) + 1e-5, "kick {}", kick);
            let born_in_candidate = expected.iter().any(|&(i, j)| {
                let d = (sp.position - s.cell_centre(i, j)).abs();
                d.x <= tol && d.y <= tol
            });
            prop_assert!(born_in_candidate, "{:?}", sp);
        }
        prop_assert_eq!(em.next_id(), first_id + out.len() as u64);
    }
}
