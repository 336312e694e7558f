//! What every stage of a step is told: the grid, the time step, the seed, the step.

use crate::field::GridShape;
use crate::math::Real;

/// The inputs every stage of a simulation step shares: the grid, the time step, the
/// scene's seed and the index of the step being computed.
///
/// A simulation builds one context when it is built ([`StepContext::new`]: grid, `dt`
/// and seed are fixed for its life) and hands [`StepContext::at`] its step index to the
/// emitter, the chaos solver and the forces, so the three see the same values in the
/// same way. Every random stream of a step is keyed by `seed` and `index` (and a spark
/// id), never by thread or order.
///
/// ```
/// use ff_grid::{GridShape, StepContext};
///
/// let base = StepContext::new(GridShape::new(64, 32)?, 0.1, 42);
/// let ctx = base.at(10);
/// assert_eq!((ctx.index, ctx.seed, ctx.shape.nx()), (10, 42, 64));
/// // `dt` is an `f32`, so the time is ten of its exact value, a little over 1.0.
/// assert_eq!(ctx.time(), 10.0 * f64::from(0.1_f32));
/// assert!((ctx.time() - 1.0).abs() < 1e-6);
/// # Ok::<(), ff_grid::GridError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepContext {
    /// The grid of the flame.
    pub shape: GridShape,
    /// Time step, seconds.
    pub dt: Real,
    /// The scene's seed: the key of every random choice.
    pub seed: u64,
    /// Index of the step being computed (0 for the first).
    pub index: u64,
}

impl StepContext {
    /// The context of step 0.
    #[must_use]
    pub const fn new(shape: GridShape, dt: Real, seed: u64) -> Self {
        Self { shape, dt, seed, index: 0 }
    }

    /// The same context at step `index`.
    #[inline]
    #[must_use]
    pub const fn at(self, index: u64) -> Self {
        Self { index, ..self }
    }

    /// Simulated time at the start of this step, `index * dt` seconds.
    #[inline]
    #[must_use]
    pub fn time(&self) -> f64 {
        self.index as f64 * f64::from(self.dt)
    }
}
