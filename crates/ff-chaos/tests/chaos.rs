//! Integration tests of the chaotic-advection solver: distribution moments, pinned
//! streams, determinism across thread counts and spark orders, and properties of eq. 13.

use std::collections::HashSet;

use ff_chaos::{ChaosConfig, ChaosSparks, ChaoticAdvection, IrwinHall, SparkStream, chaos_term};
use ff_grid::{GridShape, Real, StepContext, Vector};

/// A solver and the seed of its scene: the calls below name the step and the grid width
/// the way the tests read best, and build the [`StepContext`] the solver takes.
struct Chaos {
    solver: ChaoticAdvection,
    seed: u64,
}

impl Chaos {
    fn new(config: ChaosConfig, seed: u64) -> Result<Self, ff_chaos::ChaosError> {
        Ok(Self { solver: ChaoticAdvection::new(config)?, seed })
    }
    fn ctx(&self, step: u64, n_grid: usize) -> StepContext {
        StepContext::new(GridShape::new(n_grid, 2).unwrap(), 0.1, self.seed).at(step)
    }
    fn offset(&self, id: u64, step: u64, n_grid: usize) -> Vector {
        self.solver.offset(&self.ctx(step, n_grid), id)
    }
    fn spark_term(&self, step: u64, n_grid: usize, id: u64, t: Real, a: Vector, v: Vector) -> Vector {
        self.solver.spark_term(&self.ctx(step, n_grid), id, t, a, v)
    }
    fn apply(&self, step: u64, n_grid: usize, sparks: ChaosSparks<'_>) {
        self.solver.apply(&self.ctx(step, n_grid), sparks);
    }
}
use proptest::prelude::*;

const DRAWS: usize = 1_000_000;

/// Running sums of the first, second, fourth and eighth powers, in f64.
#[derive(Default)]
struct Moments {
    n: f64,
    s1: f64,
    s2: f64,
    s4: f64,
    s8: f64,
}

impl Moments {
    fn push(&mut self, x: Real) {
        let x = f64::from(x);
        let x2 = x * x;
        let x4 = x2 * x2;
        self.n += 1.0;
        self.s1 += x;
        self.s2 += x2;
        self.s4 += x4;
        self.s8 += x4 * x4;
    }

    fn mean(&self) -> f64 {
        self.s1 / self.n
    }

    fn variance(&self) -> f64 {
        self.s2 / self.n - self.mean().powi(2)
    }

    /// The fourth raw moment and its standard error, estimated from the data.
    fn fourth(&self) -> (f64, f64) {
        let m4 = self.s4 / self.n;
        let var4 = self.s8 / self.n - m4 * m4;
        (m4, (var4 / self.n).sqrt())
    }
}

/// Checks mean 0, variance 1, the fourth moment of the standardised Irwin-Hall law
/// (`3 - 6 / (5 zeta)`) and the hard bound, for `DRAWS` samples.
///
/// Tolerances are 5 standard errors, so a correct sampler fails with probability below
/// about 1e-6 per check, while a wrong one (e.g. `zeta + 1` terms: mean `g_add / zeta`,
/// at least 0.43, some 400 standard errors away) fails every time:
/// - mean: SE = sigma / sqrt(n) = 1e-3;
/// - variance: SE of the sample variance = sqrt((mu4 - sigma^4) / n), with
///   mu4 = 3 - 6 / (5 zeta), i.e. 0.89e-3 (zeta = 1) to 1.4e-3 (zeta -> infinity);
/// - fourth moment: SE estimated from the eighth sample moment.
fn check_moments(zeta: u32, m: &Moments, what: &str) {
    let n = m.n;
    let mean_tol = 5.0 / n.sqrt();
    let mu4 = 3.0 - 6.0 / (5.0 * f64::from(zeta));
    let var_tol = 5.0 * ((mu4 - 1.0) / n).sqrt();
    assert!(m.mean().abs() < mean_tol, "{what}, zeta {zeta}: mean {} exceeds {mean_tol}", m.mean());
    assert!(
        (m.variance() - 1.0).abs() < var_tol,
        "{what}, zeta {zeta}: variance {} not within {var_tol} of 1",
        m.variance()
    );
    let (m4, se4) = m.fourth();
    assert!(
        (m4 - mu4).abs() < 5.0 * se4,
        "{what}, zeta {zeta}: fourth moment {m4} not within {} of {mu4}",
        5.0 * se4
    );
}

#[test]
fn irwin_hall_has_unit_moments_and_a_hard_bound() {
    for zeta in [1, 2, 4, 12] {
        let dist = IrwinHall::new(zeta, 1.0).unwrap();
        let bound = dist.bound();
        assert_eq!(bound, (3.0 * zeta as Real).sqrt());
        let mut rng = SparkStream::new(2023, u64::from(zeta), 0);
        let mut m = Moments::default();
        for _ in 0..DRAWS {
            let g = dist.sample(|| rng.next_u32());
            assert!((-bound..=bound).contains(&g), "zeta {zeta}: {g} outside ±{bound}");
            m.push(g);
        }
        check_moments(zeta, &m, "one long stream");
    }
}

/// The same law holds across streams: the first draw of a million distinct
/// (seed, id, step) streams, as `apply` uses them.
#[test]
fn first_draws_of_distinct_streams_have_unit_moments() {
    let dist = IrwinHall::new(4, 1.0).unwrap();
    let mut m = Moments::default();
    for id in 0..DRAWS as u64 {
        m.push({
            let mut r = SparkStream::new(5, id, 17);
            dist.sample(|| r.next_u32())
        });
    }
    check_moments(4, &m, "first draws over ids");
    let mut m = Moments::default();
    for step in 0..DRAWS as u64 {
        m.push({
            let mut r = SparkStream::new(5, 17, step);
            dist.sample(|| r.next_u32())
        });
    }
    check_moments(4, &m, "first draws over steps");
}

/// The exact output of the default distribution from a fixed stream. Any change in the
/// key, the hash, the float conversion or the Irwin-Hall arithmetic breaks it.
#[test]
fn pinned_irwin_hall_sequence() {
    let dist = IrwinHall::new(4, 1.0).unwrap();
    let mut rng = SparkStream::new(42, 7, 3);
    let got: [Real; 8] = std::array::from_fn(|_| dist.sample(|| rng.next_u32()));
    let expected: [Real; 8] = [
        0.870_477_44,
        -0.768_452_4,
        2.235_368_5,
        0.050_274_61,
        -1.834_314_1,
        -0.596_234_8,
        -0.615_309_5,
        -0.623_140_1,
    ];
    assert_eq!(got, expected);
    let bits = [
        0x3f5e_d79c_u32,
        0xbf44_b94c,
        0x400f_1047,
        0x3d4d_ecc0,
        0xbfea_cace,
        0xbf18_a2d8,
        0xbf1d_84ec,
        0xbf1f_861c,
    ];
    assert_eq!(got.map(Real::to_bits), bits);
}

/// The first 64 bits of a stream (its first word).
fn first_word(seed: u64, id: u64, step: u64) -> u64 {
    let mut s = SparkStream::new(seed, id, step);
    (u64::from(s.next_u32()) << 32) | u64::from(s.next_u32())
}

#[test]
fn pinned_raw_stream_outputs() {
    assert_eq!(SparkStream::new(42, 7, 3).next_u32(), 0x3a65_ba50);
    assert_eq!(first_word(42, 7, 3), 0x3a65_ba50_cc08_a13a);
    assert_eq!(SparkStream::new(0, 0, 0).next_u32(), 0x2130_748a);
}

#[test]
fn distinct_triples_give_distinct_streams() {
    let mut seen = HashSet::new();
    for seed in 0..8_u64 {
        for id in 0..64_u64 {
            for step in 0..64_u64 {
                let first = first_word(seed, id, step);
                assert!(seen.insert(first), "({seed}, {id}, {step}) repeats a stream");
            }
        }
    }
    // Large and adjacent values too.
    let edge = [0, 1, u64::MAX - 1, u64::MAX];
    let mut seen = HashSet::new();
    for &a in &edge {
        for &b in &edge {
            for &c in &edge {
                assert!(seen.insert(first_word(a, b, c)));
            }
        }
    }
}

/// Neighbouring ids and neighbouring steps give uncorrelated offsets: the correlation
/// coefficient of 200,000 pairs is within 5 standard errors (5 / sqrt(n)) of 0.
#[test]
fn neighbouring_streams_are_uncorrelated() {
    let chaos = Chaos::new(ChaosConfig::default(), 99).unwrap();
    let n = 200_000_u64;
    let tol = 5.0 / (n as f64).sqrt();
    let var = f64::from(1.0 / 100.0_f32.powi(2)); // unit variance scaled by 1 / (n_grid - 1)
    let (mut id_xy, mut step_xy, mut within) = (0.0, 0.0, 0.0);
    for k in 0..n {
        let g = chaos.offset(k, 4, 101);
        let next_id = chaos.offset(k + 1, 4, 101);
        let next_step = chaos.offset(k, 5, 101);
        id_xy += f64::from(g.x) * f64::from(next_id.x);
        step_xy += f64::from(g.y) * f64::from(next_step.y);
        within += f64::from(g.x) * f64::from(g.y);
    }
    for (what, sum) in [("ids", id_xy), ("steps", step_xy), ("x and y", within)] {
        let r = sum / n as f64 / var;
        assert!(r.abs() < tol, "correlation across {what}: {r}");
    }
}

/// The 3D offset of eq. 14: three draws per spark and step, each with mean 0 and variance
/// 1 (before the `1 / (N - 1)` scale), pairwise uncorrelated; and its first two components
/// are the 2D offset's (the draws come in axis order from one stream).
#[test]
fn three_d_offsets_have_three_independent_unit_components() {
    let chaos = Chaos::new(ChaosConfig::default(), 5).unwrap();
    let n_grid = 65;
    let ctx3 = StepContext::new(GridShape::new_3d(n_grid, 8, 8).unwrap(), 0.1, 5).at(3);
    let scale = (n_grid - 1) as Real;
    let n = 300_000_u64;
    let mut m: [Moments; 3] = Default::default();
    let (mut xy, mut yz, mut xz) = (0.0, 0.0, 0.0);
    for id in 0..n {
        let g: ff_grid::Vector3 = chaos.solver.offset::<ff_grid::Vector3>(&ctx3, id) * scale;
        for (k, mk) in m.iter_mut().enumerate() {
            mk.push(g[k]);
        }
        let (x, y, z) = (f64::from(g.x), f64::from(g.y), f64::from(g.z));
        (xy, yz, xz) = (xy + x * y, yz + y * z, xz + x * z);
        if id < 1000 {
            let g2: Vector = chaos.offset(id, 3, n_grid) * scale;
            assert_eq!((g2.x, g2.y), (g.x, g.y), "spark {id}: the 3D draws begin with the 2D ones");
        }
    }
    for (k, mk) in m.iter().enumerate() {
        check_moments(4, mk, &format!("component {k}"));
    }
    let tol = 5.0 / (n as f64).sqrt();
    for (what, sum) in [("x and y", xy), ("y and z", yz), ("x and z", xz)] {
        let r = sum / n as f64;
        assert!(r.abs() < tol, "correlation of {what}: {r}");
    }
}

/// A reproducible mix of fast, accelerated and quiet sparks.
struct Batch {
    ids: Vec<u64>,
    temperature: Vec<Real>,
    accel: Vec<Vector>,
    velocity: Vec<Vector>,
    dispersed: Vec<bool>,
}

impl Batch {
    fn new(n: usize) -> Self {
        let mut rng = SparkStream::new(1, 2, 3);
        let mut unit = move || (rng.next_u32() >> 8) as Real / 16_777_216.0;
        let mut b = Batch {
            ids: Vec::with_capacity(n),
            temperature: Vec::with_capacity(n),
            accel: Vec::with_capacity(n),
            velocity: Vec::with_capacity(n),
            dispersed: vec![false; n],
        };
        for i in 0..n {
            b.ids.push(1_000 + 7 * i as u64);
            b.temperature.push(unit());
            b.accel.push(Vector::new(unit() - 0.5, unit() - 0.5) * 0.6);
            b.velocity.push(Vector::new(unit() - 0.5, unit() - 0.5) * 0.3);
        }
        b
    }

    fn apply(&mut self, chaos: &Chaos, step: u64) {
        chaos.apply(
            step,
            256,
            ChaosSparks {
                ids: &self.ids,
                temperature: &self.temperature,
                accel: &self.accel,
                velocity: &mut self.velocity,
                dispersed: &mut self.dispersed,
            },
        );
    }

    fn permute(&mut self, perm: &[usize]) {
        self.ids = perm.iter().map(|&i| self.ids[i]).collect();
        self.temperature = perm.iter().map(|&i| self.temperature[i]).collect();
        self.accel = perm.iter().map(|&i| self.accel[i]).collect();
        self.velocity = perm.iter().map(|&i| self.velocity[i]).collect();
        self.dispersed = perm.iter().map(|&i| self.dispersed[i]).collect();
    }
}

fn bits(v: &[Vector]) -> Vec<[u32; 2]> {
    v.iter().map(|v| [v.x.to_bits(), v.y.to_bits()]).collect()
}

#[test]
fn apply_is_bit_identical_at_any_thread_count() {
    let chaos = Chaos::new(ChaosConfig::default(), 42).unwrap();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut b = Batch::new(10_000);
        pool.install(|| {
            for step in 0..3 {
                b.apply(&chaos, step);
            }
        });
        (bits(&b.velocity), b.dispersed)
    };
    let (v1, d1) = run(1);
    let before = bits(&Batch::new(10_000).velocity);
    assert_ne!(v1, before, "apply changed nothing");
    assert!(d1.iter().any(|&d| d) && !d1.iter().all(|&d| d));
    for threads in [2, 4] {
        let (v, d) = run(threads);
        assert_eq!(v, v1, "{threads} threads");
        assert_eq!(d, d1, "{threads} threads");
    }
}

#[test]
fn apply_is_independent_of_spark_order() {
    let chaos = Chaos::new(ChaosConfig::default(), 7).unwrap();
    let n = 10_000;
    let mut reference = Batch::new(n);
    reference.apply(&chaos, 11);

    // A Fisher-Yates shuffle from a fixed stream.
    let mut perm: Vec<usize> = (0..n).collect();
    let mut rng = SparkStream::new(3, 3, 3);
    for i in (1..n).rev() {
        let j = (u64::from(rng.next_u32()) % (i as u64 + 1)) as usize;
        perm.swap(i, j);
    }
    let mut shuffled = Batch::new(n);
    shuffled.permute(&perm);
    shuffled.apply(&chaos, 11);

    for (k, &i) in perm.iter().enumerate() {
        assert_eq!(shuffled.ids[k], reference.ids[i]);
        assert_eq!(
            bits(&[shuffled.velocity[k]]),
            bits(&[reference.velocity[i]]),
            "spark id {}",
            reference.ids[i]
        );
        assert_eq!(shuffled.dispersed[k], reference.dispersed[i]);
    }

    // A sub-batch (other sparks gone) gives the same results for the sparks kept.
    let mut half = Batch::new(n);
    let keep: Vec<usize> = (0..n).step_by(2).collect();
    half.permute(&keep);
    half.apply(&chaos, 11);
    for (k, &i) in keep.iter().enumerate() {
        assert_eq!(half.velocity[k], reference.velocity[i]);
    }
}

#[test]
fn different_seeds_and_steps_give_different_results() {
    let a = Chaos::new(ChaosConfig::default(), 1).unwrap();
    let b = Chaos::new(ChaosConfig::default(), 2).unwrap();
    let mut x = Batch::new(1000);
    let mut y = Batch::new(1000);
    let mut z = Batch::new(1000);
    x.apply(&a, 0);
    y.apply(&b, 0);
    z.apply(&a, 1);
    assert_ne!(bits(&x.velocity), bits(&y.velocity));
    assert_ne!(bits(&x.velocity), bits(&z.velocity));
}

fn finite() -> impl Strategy<Value = Real> {
    prop::num::f32::NORMAL | prop::num::f32::ZERO | prop::num::f32::SUBNORMAL
}

proptest! {
    /// Eq. 13-14 bound: the random part of `s` is `delta g` with each component of `g`
    /// at most `g_add / (n - 1)`, so its length is at most `delta g_add / (n - 1) sqrt(2)`.
    #[test]
    fn random_part_is_bounded(
        seed: u64, id: u64, step: u64,
        n_grid in 2_usize..4096,
        t in 0.0_f32..=1.0,
        vx in -10.0_f32..10.0, vy in -10.0_f32..10.0,
        ax in -1.0_f32..1.0, ay in -1.0_f32..1.0,
    ) {
        let cfg = ChaosConfig::default();
        let chaos = Chaos::new(cfg, seed).unwrap();
        let (v, a) = (Vector::new(vx, vy), Vector::new(ax, ay));
        let s = chaos.spark_term(step, n_grid, id, t, a, v);
        let delta = cfg.delta(v.length(), a.length());
        let random = s - cfg.phi * (1.0 - t) * v;
        let bound = delta * chaos.solver.distribution().bound() / (n_grid - 1) as Real
            * std::f32::consts::SQRT_2;
        // Slack for the rounding of the deterministic part (|v| <= 15).
        prop_assert!(random.length() <= bound * (1.0 + 1e-5) + 1e-5,
            "|random| = {} > {bound}", random.length());
        // And eq. 13 exactly, with the offset `apply` would draw.
        prop_assert_eq!(s, chaos_term(cfg.phi, t, v, delta, chaos.offset(id, step, n_grid)));
    }

    /// The delta rules of eq. 13, for any thresholds and speeds.
    #[test]
    fn delta_rules(
        speed in 0.0_f32..1.0, accel in 0.0_f32..1.0,
        speed_threshold in 0.0_f32..1.0, accel_threshold in 0.0_f32..1.0,
    ) {
        let cfg = ChaosConfig { speed_threshold, accel_threshold, ..ChaosConfig::default() };
        let d = cfg.delta(speed, accel);
        if speed > speed_threshold {
            prop_assert_eq!(d, 50.0);
        } else if accel > accel_threshold {
            prop_assert_eq!(d, 5.0);
        } else {
            prop_assert_eq!(d, 0.0);
        }
    }

    /// A spark that is at full temperature, slow and unaccelerated is not touched, and one
    /// that is merely slow and unaccelerated gets the deterministic part only.
    #[test]
    fn hot_and_quiet_means_no_term(
        seed: u64, id: u64, step: u64, n_grid in 2_usize..4096,
        angle in 0.0_f32..std::f32::consts::TAU, speed in 0.0_f32..=0.1,
        accel in 0.0_f32..=0.2, t in 0.0_f32..=1.0,
    ) {
        let chaos = Chaos::new(ChaosConfig::default(), seed).unwrap();
        let v = Vector::from_angle(angle) * speed * 0.999;
        let a = Vector::from_angle(angle + 1.0) * accel * 0.999;
        prop_assert_eq!(chaos.spark_term(step, n_grid, id, 1.0, a, v), Vector::ZERO);
        prop_assert_eq!(chaos.spark_term(step, n_grid, id, t, a, v), 0.25 * (1.0 - t) * v);
        prop_assert_eq!(chaos_term(0.25, 1.0, v, 0.0, Vector::new(3.0, -2.0)), Vector::ZERO);
    }

    /// Finite inputs of any magnitude (and temperatures outside [0, 1]) give a finite term.
    #[test]
    fn finite_in_finite_out(
        seed: u64, id: u64, step: u64, n_grid in 2_usize..=ff_grid::MAX_CELLS_PER_AXIS,
        t in finite(), vx in finite(), vy in finite(), ax in finite(), ay in finite(),
    ) {
        let chaos = Chaos::new(ChaosConfig::default(), seed).unwrap();
        let s = chaos.spark_term(step, n_grid, id, t, Vector::new(ax, ay), Vector::new(vx, vy));
        prop_assert!(s.is_finite(), "{s:?}");
    }

    /// `apply` on a small random batch agrees with `spark_term` spark by spark.
    #[test]
    fn apply_agrees_with_spark_term(
        seed: u64, step: u64, n_grid in 2_usize..1024,
        sparks in prop::collection::vec(
            (any::<u64>(), 0.0_f32..=1.0, -1.0_f32..1.0, -1.0_f32..1.0, -1.0_f32..1.0, -1.0_f32..1.0),
            0..64,
        ),
    ) {
        let chaos = Chaos::new(ChaosConfig::default(), seed).unwrap();
        let ids: Vec<u64> = sparks.iter().map(|s| s.0).collect();
        let temperature: Vec<Real> = sparks.iter().map(|s| s.1).collect();
        let accel: Vec<Vector> = sparks.iter().map(|s| Vector::new(s.2, s.3)).collect();
        let v0: Vec<Vector> = sparks.iter().map(|s| Vector::new(s.4, s.5)).collect();
        let mut velocity = v0.clone();
        let mut dispersed = vec![false; sparks.len()];
        chaos.apply(step, n_grid, ChaosSparks {
            ids: &ids, temperature: &temperature, accel: &accel,
            velocity: &mut velocity, dispersed: &mut dispersed,
        });
        for i in 0..sparks.len() {
            let s = chaos.spark_term(step, n_grid, ids[i], temperature[i], accel[i], v0[i]);
            prop_assert_eq!(velocity[i], v0[i] + s);
            prop_assert_eq!(dispersed[i], s.length() > v0[i].length());
        }
    }
}
