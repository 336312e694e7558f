//! Spark emission for fireflake: where and when sparks are born, from the energy
//! criterion of eqs. 8-9 of Kim 2023 on the grid.
//!
//! # The criterion (eqs. 8-9)
//!
//! At every cell centre the emitter forms the energy
//! `E = E_t + E_k = c_t T + 1/2 rho |u|^2` (eq. 8; `u` at the centre is the mean of the
//! cell's two faces on each axis) and keeps it for the next step. A cell is a
//! *candidate* where
//!
//! * `dE/dt > k_e`, the rate being the backward difference `(E - E_prev) / dt` over the
//!   last step, and
//! * `E_t = c_t T > k_t`,
//!
//! with the paper's `k_t = 2.0`, `k_e = 0.6` by default (eq. 9). Sparks are therefore
//! born where the flame is hot *and* its energy is rising: at an advancing front or a
//! gust, not in a steady hot core and never in cold air, however fast it moves. The
//! paper calls the heat-capacity factor of eq. 8b `k_t` as well; here it is `c_t`
//! (default 1.0), distinct from the threshold.
//!
//! # Design: bounded, unbiased, reproducible
//!
//! Having found the candidates, the paper applies the generation conditions of Kim et
//! al. 2017, which it does not spell out. This crate replaces them with explicit
//! bounds, all in [`EmitterConfig`]:
//!
//! * a spawn **probability** per candidate cell per step, so the spark rate scales with
//!   the size of the front rather than jumping from zero to one spark per cell;
//! * a per-step **budget** and a hard **cap on live sparks**, so the memory of the spark
//!   store is bounded whatever the scene (a flame front sweeping the whole grid makes
//!   every cell a candidate at once, and would otherwise grow the store without limit);
//! * when more cells are accepted than the bounds allow, a **uniformly random subset**
//!   (partial Fisher-Yates) is kept. Taking the first cells in row order instead would
//!   always favour the bottom rows, where the source sits, and starve the flame tips.
//!
//! Each spark is placed at a random point of its cell, starts with the local gas
//! velocity plus a small random part, a radius uniform in a range, and the initial
//! lifetime `eta` of eq. 11.
//!
//! Randomness is one Xoshiro256++ stream per step, keyed by a SplitMix64 mix
//! ([`ff_grid::seed`]) of the scene seed and the step number, drawn in a fixed row-major order: the same inputs give
//! the same sparks on every machine, whatever the thread count. Ids come from a counter
//! in the [`Emitter`]: unique, increasing, never reused; [`Emitter::allocate_id`] hands
//! one out for a spark placed by hand. [`Emitter::previous_energy`],
//! [`Emitter::next_id`] and [`Emitter::restore_state`] make a checkpoint exact.
//!
//! Once warm, a step allocates nothing: the two energy fields are swapped, and the
//! candidate list keeps its capacity.
//!
//! # What is absent
//!
//! * The spark store: [`Emitter::emit`] appends [`Spawn`] records and is told the live
//!   count; it does not depend on the crate that keeps sparks, and sparks' deaths are
//!   decided there.
//! * Kim et al. 2017's own generation rules (unspecified in the paper, see above).
//! * Emission from sources other than the grid (a scripted emitter, a traced spark):
//!   the caller places those, taking ids from [`Emitter::allocate_id`].
//! * Several sparks from one cell in a step: a cell spawns at most one.
//! * Parallelism: the pass is a few operations per cell, far below the cost of the
//!   fluid step that produced its input.
//!
//! # Features
//!
//! - `serde`: `Serialize`/`Deserialize` for [`EmitterConfig`] (unknown keys rejected,
//!   missing keys take their defaults) and [`EmitStats`].
//!
//! There is no `parallel` feature: emission always runs on the calling thread (above).
//!
//! # Example
//!
//! ```
//! use ff_emit::{Emitter, EmitterConfig, Field, GridShape, Lattice, MacGrid, StepContext, Vector};
//!
//! let shape = GridShape::new(32, 32)?;
//! let config = EmitterConfig { probability: 0.5, ..EmitterConfig::default() };
//! let mut emitter = Emitter::new(shape, config)?;
//!
//! // A hot disc (T = 5, above k_t = 2) whose radius grows from 0.15 to 0.2 between two
//! // steps, in gas rising at 0.5 units/s.
//! let disc = |r: f32| {
//!     Field::from_fn(shape, Lattice::Centre, move |p| {
//!         if (p - Vector::new(0.5, 0.3)).length() < r { 5.0 } else { 0.0 }
//!     })
//! };
//! let velocity = MacGrid::from_fn(shape, |_| Vector::new(0.0, 0.5));
//! let ctx = StepContext::new(shape, 0.1, 42); // grid, dt, seed
//! let mut spawns: Vec<ff_emit::Spawn> = Vec::new();
//!
//! // The first step only records the energy field.
//! let first = emitter.emit(&ctx.at(0), &velocity, &disc(0.15), 0, &mut spawns);
//! assert_eq!(first.emitted, 0);
//!
//! // The second emits from the ring the flame has just reached.
//! let stats = emitter.emit(&ctx.at(1), &velocity, &disc(0.2), 0, &mut spawns);
//! assert!(stats.candidates > 0 && stats.emitted > 0);
//! assert_eq!(stats.emitted, spawns.len());
//! for s in &spawns {
//!     let d = (s.position - Vector::new(0.5, 0.3)).length();
//!     assert!(d > 0.15 - 2.0 * shape.h() && d < 0.2 + 2.0 * shape.h());
//!     assert!((s.velocity - Vector::new(0.0, 0.5)).length() <= config.velocity_jitter * 1.0001);
//! }
//!
//! // The same step again finds a steady flame (dE/dt = 0): nothing new.
//! spawns.clear();
//! let steady = emitter.emit(&ctx.at(2), &velocity, &disc(0.2), spawns.len(), &mut spawns);
//! assert_eq!(steady.candidates, 0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod config;
mod emitter;
mod rng;

pub use config::{EmitterConfig, MAX_LIVE};
pub use emitter::{EmitError, EmitStats, Emitter, Spawn};
pub use ff_grid::{
    self, D2, D3, Dim, Field, GridShape, Lattice, MacGrid, Problem, Real, StepContext, Vector, Vector3,
};
