//! Staggered 2D grids for fireflake: the storage and the sampling every other crate
//! reads the flame through.
//!
//! # Design
//!
//! A [`GridShape`] is `nx x ny` square cells of side `h = 1 / nx`: the domain is always
//! one unit wide, so every coefficient in domain units means the same at any resolution.
//! Values live on one of four [`Lattice`]s (cell centres, x faces, y faces, corners) in a
//! [`Field`]: `f32`, row-major, row 0 at the bottom. A [`MacGrid`] pairs a `u` field on the
//! x faces with a `v` field on the y faces (the Harlow-Welch staggering that Stable Fluids
//! projects exactly).
//!
//! One sampling routine serves every lattice: bilinear, clamped to the edge, with the
//! analytic gradient of the same interpolant alongside, so the velocity *and* its curl at
//! a spark cost eight reads ([`MacGrid::sample_with_curl`]). Sampling never panics and
//! never reads out of bounds, whatever the position: infinities clamp to the edge and a
//! NaN coordinate reads as 0.
//!
//! What is deliberately absent: generics over the scalar type and a trait per lattice.
//! The scalar and vector types are aliases in [`math`] ([`Real`], [`Vector`], [`Curl`]),
//! the one place a 3D variant would change; the code around them stays concrete and fast.
//!
//! # What every crate shares
//!
//! Besides the grids, this crate holds the few pieces every other crate uses, so that
//! each exists once:
//!
//! - [`sample::Sampler`]: the one bilinear sampler, behind [`Field::sample`] and the
//!   fluid's advection kernels (the same arithmetic, so the same bits).
//! - [`StepContext`]: what every stage of a step is told (grid, `dt`, seed, step index).
//! - [`seed`]: the one seed mixer (SplitMix64), from which every random stream of the
//!   workspace is keyed.
//! - [`Problem`]: the one validation problem (a dotted path and a message); every
//!   configuration's `validate()` returns `Result<(), Vec<Problem>>`.
//! - [`par`]: the one chunked loop ([`par::for_each_chunk`], [`par::map_chunks`],
//!   [`par::for_each_item`] over fixed chunks of [`par::CHUNK`] items), so a per-item pass
//!   gives the same bits at any thread count, and [`par::in_pool`].
//!
//! # Features
//!
//! - `parallel` (default): run the per-item passes of [`par`] and [`par::in_pool`] on the
//!   rayon thread pool. Without it every pass runs on the calling thread; results are the
//!   same bits either way.
//! - `serde`: `Serialize`/`Deserialize` for [`Problem`].
//!
//! # Example
//!
//! ```
//! use ff_grid::{Field, GridShape, Lattice, MacGrid, Vector};
//!
//! let shape = GridShape::new(64, 32)?; // 64 x 32 cells, h = 1/64, domain 1.0 x 0.5
//! // A solid-body rotation about the domain centre: curl is 2 everywhere.
//! let c = shape.extent() * 0.5;
//! let vel = MacGrid::from_fn(shape, |p| Vector::new(-(p.y - c.y), p.x - c.x));
//! let (u, w) = vel.sample_with_curl(Vector::new(0.3, 0.2));
//! assert!((u - Vector::new(0.05, -0.2)).length() < 1e-5);
//! assert!((w - 2.0).abs() < 1e-4);
//!
//! // Fields round-trip through numpy's .npy format.
//! let t = Field::from_fn(shape, Lattice::Centre, |p| p.y);
//! let mut bytes = Vec::new();
//! ff_grid::npy::write_npy(&mut bytes, &t)?;
//! let back = ff_grid::npy::read_npy(&bytes[..])?.into_field(shape, Lattice::Centre)?;
//! assert_eq!(back, t);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod context;
mod dim;
mod field;
mod mac;
pub mod math;
pub mod npy;
pub mod par;
pub mod problem;
pub mod sample;
pub mod seed;
#[cfg(feature = "serde")]
pub mod xyz;

pub use context::StepContext;
pub use dim::{D2, D3, Dim, SpaceVector};
pub use field::{Field, GridError, GridShape, Lattice, MAX_CELLS, MAX_CELLS_PER_AXIS};
pub use mac::MacGrid;
pub use math::{Curl, Real, Vector, Vector3};
pub use problem::{MAX_COEFFICIENT, Problem};
