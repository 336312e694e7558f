//! Chaotic advection for fireflake: the stochastic term of Kim 2023 (eqs. 13-16) that
//! scatters sparks off the smooth flow.
//!
//! # What it does
//!
//! Once per step, after the forces have updated each spark's velocity `v_i`, the solver
//! adds (eq. 13)
//!
//! ```text
//! s_i = phi (1 - T_i) v_i + delta g_i
//! ```
//!
//! to it, where `T_i` is the spark's normalised temperature, `delta` is 50, 5 or 0 by the
//! spark's speed and acceleration ([`ChaosConfig::delta`]), and `g_i` is an offset of
//! two (in 3D three) independent bounded Gaussian draws, in axis order, divided by the
//! grid width minus one (eq. 14, so `g_i` is in domain units). Each draw is an Irwin-Hall sum of `zeta = 4` uniforms (eqs. 15-16,
//! [`IrwinHall`]). A spark whose term outweighs the velocity it had is flagged as
//! *dispersed* (`|s_i| > |v_i|`, the rule of the paper's Fig. 4). Cool sparks thus keep
//! a share of their own motion and fast ones jitter, which is what makes the flakes
//! spread.
//!
//! # Design
//!
//! - **Counter-based random draws.** Every 64-bit word a spark draws at a step is a hash
//!   of `(scene seed, spark id, step, word index)` through the workspace's one SplitMix64
//!   mixer ([`ff_grid::seed`]; [`SparkStream`]): no generator is seeded per spark, and
//!   none is shared or advanced across sparks, so [`ChaoticAdvection::apply`] runs in
//!   parallel with rayon and is bit-identical at any thread count, in any spark order,
//!   and with any set of other sparks alive.
//! - **Irwin-Hall, not Box-Muller.** The paper specifies the Irwin-Hall sum, and it is
//!   bounded: `|g| <= sqrt(3 zeta)` exactly, so one draw can never fling a spark across
//!   the domain. The sum has `zeta` terms, not the `zeta + 1` the paper's index range
//!   literally gives, so that it has mean 0 and variance 1 (see [`IrwinHall`]).
//! - **Own float conversion.** Uniforms are built from the top 24 bits of each 32-bit
//!   half of a word, so results depend only on the hash; tests pin exact values.
//!
//! What is deliberately absent: the forces, the position update and any speed limit (the
//! caller's step does those, before and after this term); a global or thread-local
//! generator; other noise distributions. Both dimensions are the same code, generic over
//! [`Dim`] (`ChaosSparks<D2>` or `ChaosSparks<D3>`); a 3D spark's first two draws are the
//! 2D spark's.
//!
//! # Features
//!
//! - `parallel` (default): run the per-spark pass on the rayon thread pool, over
//!   ff-grid's fixed chunks (the same bits as without).
//! - `serde`: `Serialize`/`Deserialize` for [`ChaosConfig`] (unknown keys rejected,
//!   missing keys take their defaults).
//!
//! # Example
//!
//! ```
//! use ff_chaos::{ChaosConfig, ChaosSparks, ChaoticAdvection, GridShape, StepContext, Vector};
//!
//! let chaos = ChaoticAdvection::new(ChaosConfig::default())?;
//! // Step 7 of a scene seeded 42 on a grid 128 cells wide (dt is not used here).
//! let ctx = StepContext::new(GridShape::new(128, 128)?, 0.1, 42).at(7);
//! let ids = [0_u64, 1, 2];
//! let temperature = [1.0, 0.5, 0.0];
//! let accel = [Vector::ZERO, Vector::new(0.0, 1.0), Vector::ZERO];
//! let before = [Vector::new(0.0, 0.05), Vector::new(0.0, 0.05), Vector::new(0.5, 0.0)];
//! let mut velocity = before;
//! let mut dispersed = [false; 3];
//! chaos.apply(
//!     &ctx,
//!     ChaosSparks {
//!         ids: &ids,
//!         temperature: &temperature,
//!         accel: &accel,
//!         velocity: &mut velocity,
//!         dispersed: &mut dispersed,
//!     },
//! );
//! // A hot, slow, unaccelerated spark is untouched.
//! assert_eq!(velocity[0], before[0]);
//! // Every other spark got exactly the term `spark_term` reports for it.
//! for i in 1..3 {
//!     let s = chaos.spark_term(&ctx, ids[i], temperature[i], accel[i], before[i]);
//!     assert_eq!(velocity[i], before[i] + s);
//!     assert_eq!(dispersed[i], s.length() > before[i].length());
//! }
//! // The cold, fast spark keeps phi * v of its own motion plus a bounded kick.
//! let bound = chaos.distribution().bound() / 127.0 * 50.0;
//! let kick = velocity[2] - before[2] * 1.25;
//! assert!(kick.x.abs() <= bound && kick.y.abs() <= bound);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod config;
mod error;
mod irwin_hall;
mod solver;
mod stream;

pub use config::ChaosConfig;
pub use error::ChaosError;
pub use ff_grid::{self, D2, D3, Dim, GridShape, Problem, Real, StepContext, Vector, Vector3};
pub use irwin_hall::{IrwinHall, MAX_ZETA};
pub use solver::{ChaosSparks, ChaosStep, ChaoticAdvection, chaos_term};
pub use stream::{SparkStream, StepStreams};
