//! The chaotic-advection term of eq. 13 (Kim 2023), applied to a batch of sparks.

use ff_grid::{D2, Dim, Real, StepContext};

use crate::{ChaosConfig, ChaosError, IrwinHall, StepStreams};

/// The chaotic-advection term of eq. 13 (Kim 2023),
/// `s = phi (1 - T) v + delta g`, for one spark of normalised temperature `T`, velocity
/// `v` and Gaussian offset `g` (eq. 14, in domain units).
///
/// `T` is clamped to `[0, 1]` first (a guard the paper does not need, since its `T` is
/// normalised): a spark hotter than the normalisation keeps `s = delta g`, it does not
/// get a term against its motion. A NaN `T` propagates. Pure and allocation-free.
#[inline]
#[must_use]
pub fn chaos_term<D: Dim>(phi: Real, temperature: Real, velocity: D, delta: Real, g: D) -> D {
    let t = temperature.clamp(0.0, 1.0);
    velocity * (phi * (1.0 - t)) + g * delta
}

/// The spark attributes [`ChaoticAdvection::apply`] reads and writes, as parallel slices
/// indexed by spark (structure of arrays). All five must have the same length.
#[derive(Debug)]
pub struct ChaosSparks<'a, D: Dim = D2> {
    /// A stable id per spark, the key of its random draws (see [`SparkStream`](crate::SparkStream)).
    pub ids: &'a [u64],
    /// Normalised temperature `T_i` of eq. 13 (Kim 2023), nominally in `[0, 1]`.
    pub temperature: &'a [Real],
    /// This step's acceleration `a_i`, whose magnitude selects `delta` (eq. 13).
    pub accel: &'a [D],
    /// Velocity `v_i`, already updated by this step's forces; `s_i` is added in place.
    pub velocity: &'a mut [D],
    /// Set to whether the spark was dispersed this step: `|s_i| > |v_i|`.
    pub dispersed: &'a mut [bool],
}

/// The stochastic chaotic-advection solver of Kim 2023 (eqs. 13-16): for every spark,
/// `v_i += phi (1 - T_i) v_i + delta g_i`, with `g_i` two bounded Gaussian draws per
/// spark per step from the spark's own random stream.
///
/// The solver holds only the parameters; each call is told the step by a
/// [`StepContext`]: its `seed` and `index` key every spark's stream, and the grid width
/// `shape.nx()` scales the offset of eq. 14.
///
/// ```
/// use ff_chaos::{ChaosConfig, ChaoticAdvection, GridShape, StepContext, Vector};
///
/// let chaos = ChaoticAdvection::new(ChaosConfig::default())?;
/// let ctx = StepContext::new(GridShape::new(128, 128)?, 0.1, 42).at(7);
/// // A cool, fast spark: it keeps phi = 25 % of its velocity again plus a bounded kick.
/// let v = Vector::new(0.5, 0.0);
/// let s = chaos.spark_term(&ctx, 3, 0.0, Vector::ZERO, v);
/// let bound = chaos.distribution().bound() / 127.0 * 50.0;
/// assert!((s - 0.25 * v).abs().max_element() <= bound);
/// // The same spark at the same step always gets the same term.
/// assert_eq!(s, chaos.spark_term(&ctx, 3, 0.0, Vector::ZERO, v));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChaoticAdvection {
    config: ChaosConfig,
    dist: IrwinHall,
}

/// What every spark of one step shares: the solver, the step's stream key and the scale
/// of eq. 14, computed once per batch ([`ChaoticAdvection::at_step`]); the term of one
/// spark is then [`ChaosStep::term`], the same bits as [`ChaoticAdvection::spark_term`].
#[derive(Debug, Clone, Copy)]
pub struct ChaosStep {
    chaos: ChaoticAdvection,
    streams: StepStreams,
    inv: Real,
}

impl ChaosStep {
    /// The offset `g` of eq. 14 for spark `spark_id` (as [`ChaoticAdvection::offset`]).
    #[inline]
    #[must_use]
    pub fn offset<D: Dim>(&self, spark_id: u64) -> D {
        let mut stream = self.streams.spark(spark_id);
        // x, then y (then z): the draws in axis order.
        D::from_fn(|_| self.chaos.dist.sample(|| stream.next_u32())) * self.inv
    }

    /// The term `s_i` of eq. 13 for one spark (as [`ChaoticAdvection::spark_term`]).
    #[inline(always)]
    #[must_use]
    pub fn term<D: Dim>(&self, spark_id: u64, temperature: Real, accel: D, velocity: D) -> D {
        let c = &self.chaos.config;
        let delta = c.delta(velocity.length(), accel.length());
        let g = if delta == 0.0 { D::ZERO } else { self.offset(spark_id) };
        chaos_term(c.phi, temperature, velocity, delta, g)
    }
}

impl ChaoticAdvection {
    /// A solver for `config`.
    ///
    /// # Errors
    ///
    /// [`ChaosError::InvalidConfig`] naming every bad field, if
    /// [`ChaosConfig::validate`] fails.
    pub fn new(config: ChaosConfig) -> Result<Self, ChaosError> {
        config.validate().map_err(ChaosError::InvalidConfig)?;
        let dist = IrwinHall::new(config.zeta, config.nu)?;
        Ok(Self { config, dist })
    }

    /// The parameters (eq. 13 of Kim 2023).
    #[must_use]
    pub fn config(&self) -> &ChaosConfig {
        &self.config
    }

    /// The Irwin-Hall distribution of the draws (eqs. 15-16 of Kim 2023).
    #[must_use]
    pub fn distribution(&self) -> &IrwinHall {
        &self.dist
    }

    /// What every spark of the step of `ctx` shares, for [`ChaosStep::term`].
    #[must_use]
    pub fn at_step(&self, ctx: &StepContext) -> ChaosStep {
        ChaosStep {
            chaos: *self,
            streams: StepStreams::new(ctx.seed, ctx.index),
            inv: inv_spacing(ctx.shape.nx()),
        }
    }

    /// The offset `g = (g_rand_x, g_rand_y) / (n_grid - 1)` of eq. 14 (Kim 2023) for spark
    /// `spark_id` at step `ctx.index`: two independent draws (x first, then y; in 3D then
    /// z) of eq. 16, each from the next `zeta` draws of
    /// [`SparkStream::new`](crate::SparkStream::new)`(ctx.seed, spark_id, ctx.index)`.
    /// `n_grid = ctx.shape.nx()` is the grid width in cells, so `g` is in domain units
    /// (the domain is one unit wide) and each component is bounded by
    /// `g_add / (n_grid - 1)`.
    #[must_use]
    pub fn offset<D: Dim>(&self, ctx: &StepContext, spark_id: u64) -> D {
        self.at_step(ctx).offset(spark_id)
    }

    /// The term `s_i` of eq. 13 (Kim 2023) for one spark, exactly as
    /// [`apply`](Self::apply) computes it: `delta` from `|velocity|` and `|accel|`
    /// ([`ChaosConfig::delta`]), `g` from [`offset`](Self::offset), then [`chaos_term`].
    /// When `delta` is 0 the draws are skipped (`g` is taken as zero): since `g` is
    /// bounded, `0 * g` is zero anyway, so this changes no value (at most the sign of a
    /// zero component).
    #[must_use]
    pub fn spark_term<D: Dim>(
        &self,
        ctx: &StepContext,
        spark_id: u64,
        temperature: Real,
        accel: D,
        velocity: D,
    ) -> D {
        self.at_step(ctx).term(spark_id, temperature, accel, velocity)
    }

    /// Applies eq. 13 (Kim 2023) to every spark for the step of `ctx`:
    /// `dispersed[i] = |s_i| > |v_i|` (the dispersal rule of the paper's Fig. 4, against
    /// the velocity before the term), then `velocity[i] = v_i + s_i`.
    ///
    /// Runs over fixed chunks of sparks ([`ff_grid::par::for_each_chunk`]) and allocates
    /// nothing itself. Each spark's result depends only on its own attributes and on
    /// `(seed, ids[i], step)`, so it is bit-identical at any thread count and in any
    /// spark order.
    ///
    /// # Panics
    ///
    /// If the five slices of `sparks` differ in length.
    pub fn apply<D: Dim>(&self, ctx: &StepContext, sparks: ChaosSparks<'_, D>) {
        let ChaosSparks { ids, temperature, accel, velocity, dispersed } = sparks;
        let n = ids.len();
        assert!(
            temperature.len() == n && accel.len() == n && velocity.len() == n && dispersed.len() == n,
            "ChaosSparks slices differ in length: ids {n}, temperature {}, accel {}, velocity {}, dispersed {}",
            temperature.len(),
            accel.len(),
            velocity.len(),
            dispersed.len()
        );
        let key = self.at_step(ctx);
        ff_grid::par::for_each_chunk(
            (ids, temperature, accel, velocity, dispersed),
            |_, (ids, temperature, accel, vel, disp)| {
                let spark_in = ids.iter().zip(temperature).zip(accel);
                for (((&id, &t), &a), (v, d)) in spark_in.zip(vel.iter_mut().zip(disp.iter_mut())) {
                    let s = key.term(id, t, a, *v);
                    *d = s.length() > v.length();
                    *v += s;
                }
            },
        );
    }
}

/// `1 / (n_grid - 1)` of eq. 14 (Kim 2023).
#[inline]
fn inv_spacing(n_grid: usize) -> Real {
    assert!(n_grid >= 2, "eq. 14 needs a grid at least 2 cells wide, got {n_grid}");
    1.0 / (n_grid - 1) as Real
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SparkStream;
    use ff_grid::Vector;

    fn solver() -> ChaoticAdvection {
        ChaoticAdvection::new(ChaosConfig::default()).unwrap()
    }

    /// Step `step` of a scene seeded 42 on an `n x n` grid.
    fn cx(step: u64, n: usize) -> StepContext {
        StepContext::new(ff_grid::GridShape::new(n, 2).unwrap(), 0.1, 42).at(step)
    }

    #[test]
    fn new_rejects_a_bad_config() {
        let bad = ChaosConfig { phi: -1.0, zeta: 0, ..ChaosConfig::default() };
        let err = ChaoticAdvection::new(bad).unwrap_err();
        let ChaosError::InvalidConfig(problems) = &err else {
            panic!("unexpected error {err:?}");
        };
        assert_eq!(problems.len(), 2);
        let text = err.to_string();
        assert!(text.contains("phi") && text.contains("zeta"), "{text}");
    }

    #[test]
    fn chaos_term_is_eq_13() {
        let v = Vector::new(2.0, -4.0);
        let g = Vector::new(0.5, 0.25);
        let s = chaos_term(0.25, 0.5, v, 10.0, g);
        assert_eq!(s, Vector::new(0.25 * 0.5 * 2.0 + 5.0, 0.25 * 0.5 * -4.0 + 2.5));
        // Hot spark, no randomness: nothing.
        assert_eq!(chaos_term(0.25, 1.0, v, 0.0, g), Vector::ZERO);
        // Cold spark: phi v.
        assert_eq!(chaos_term(0.25, 0.0, v, 0.0, g), 0.25 * v);
        // Out-of-range temperatures clamp.
        assert_eq!(chaos_term(0.25, 1.5, v, 1.0, g), g);
        assert_eq!(chaos_term(0.25, -3.0, v, 0.0, g), 0.25 * v);
    }

    #[test]
    fn offset_is_eq_14() {
        let c = solver();
        let mut rng = SparkStream::new(42, 11, 5);
        let gx = c.distribution().sample(|| rng.next_u32());
        let gy = c.distribution().sample(|| rng.next_u32());
        assert_eq!(c.offset::<Vector>(&cx(5, 65), 11), Vector::new(gx, gy) / 64.0);
        assert_ne!(gx, gy);
    }

    #[test]
    fn spark_term_matches_its_parts() {
        let c = solver();
        let (v, a) = (Vector::new(0.3, 0.4), Vector::new(0.0, 1.0));
        let s = c.spark_term(&cx(8, 128), 3, 0.2, a, v);
        let expect = chaos_term(0.25, 0.2, v, 50.0, c.offset::<Vector>(&cx(8, 128), 3));
        assert_eq!(s, expect);
        // Slow spark, strong acceleration: delta_slow.
        let v = Vector::new(0.01, 0.0);
        let s = c.spark_term(&cx(8, 128), 3, 0.2, a, v);
        assert_eq!(s, chaos_term(0.25, 0.2, v, 5.0, c.offset::<Vector>(&cx(8, 128), 3)));
        // Slow and unaccelerated: no randomness at all.
        let s = c.spark_term(&cx(8, 128), 3, 0.2, Vector::ZERO, v);
        assert_eq!(s, 0.25 * 0.8 * v);
    }

    #[test]
    fn apply_matches_spark_term_and_sets_dispersed() {
        let c = solver();
        let n = ff_grid::par::CHUNK + 37; // more than one chunk, a ragged last one
        let ids: Vec<u64> = (0..n as u64).map(|i| i * 3 + 1).collect();
        let temperature: Vec<Real> = (0..n).map(|i| (i % 11) as Real / 10.0).collect();
        let accel: Vec<Vector> = (0..n).map(|i| Vector::new(0.0, (i % 3) as Real * 0.15)).collect();
        let v0: Vec<Vector> = (0..n).map(|i| Vector::new(((i % 7) as Real - 3.0) * 0.04, 0.05)).collect();
        let mut velocity = v0.clone();
        let mut dispersed = vec![false; n];
        c.apply(
            &cx(9, 64),
            ChaosSparks {
                ids: &ids,
                temperature: &temperature,
                accel: &accel,
                velocity: &mut velocity,
                dispersed: &mut dispersed,
            },
        );
        let mut n_dispersed = 0;
        for i in 0..n {
            let s = c.spark_term(&cx(9, 64), ids[i], temperature[i], accel[i], v0[i]);
            assert_eq!(velocity[i], v0[i] + s, "spark {i}");
            assert_eq!(dispersed[i], s.length() > v0[i].length(), "spark {i}");
            n_dispersed += usize::from(dispersed[i]);
        }
        // The mix above has fast, accelerated and quiet sparks: both outcomes occur.
        assert!(n_dispersed > 0 && n_dispersed < n, "{n_dispersed} of {n}");
    }

    #[test]
    fn apply_on_nothing_is_fine() {
        solver().apply(
            &cx(0, 2),
            ChaosSparks::<Vector> {
                ids: &[],
                temperature: &[],
                accel: &[],
                velocity: &mut [],
                dispersed: &mut [],
            },
        );
    }

    #[test]
    #[should_panic(expected = "differ in length")]
    fn apply_panics_on_unequal_lengths() {
        let mut v = [Vector::ZERO; 2];
        let mut d = [false; 2];
        solver().apply(
            &cx(0, 64),
            ChaosSparks {
                ids: &[1, 2],
                temperature: &[0.0],
                accel: &[Vector::ZERO; 2],
                velocity: &mut v,
                dispersed: &mut d,
            },
        );
    }
}
