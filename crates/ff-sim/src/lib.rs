//! The fireflake simulation: a Stable Fluids flame, spark emission, the spark forces,
//! the paper's chaotic advection and the measurements of its figures, composed into one
//! step.
//!
//! # Design
//!
//! [`Simulation`] is the only place in the workspace that knows the whole step order
//! (see its docs); every other crate does one job and knows nothing of the rest. The two
//! methods the paper compares are *presets* over the same engine ([`Method`]): `paper`
//! (Kim 2023) runs airflow, drag, lift, varying buoyancy, spark vorticity and chaotic
//! advection; `kim2017` (the paper's previous method) runs airflow, drag, lift and static
//! buoyancy. Both share the flame, the emission and the integrator, so a comparison with
//! the same [`Scene`] and seed isolates the method.
//!
//! A [`Scene`] holds every setting (serde: unknown keys rejected, missing keys take the
//! paper's values) and validates once ([`Scene::validate`]), naming every problem with its
//! field path ([`Problem`]). Two optional parts go beyond the paper: a steady [`Wind`]
//! (`Scene::wind`), which acts on the sparks as a force and on the flame's gas (for it to
//! blow through the box, open the faces it crosses, `fluid.boundary`), and
//! `forces.ember_cooling`, each spark's own temperature in a named per-spark column.
//! [`Simulation::step`] then fails only if the simulation diverges ([`Diverged`]).
//! User forces join through [`SimulationBuilder::force`]: they implement
//! [`ff_forces::SparkForce`] and run after the preset's forces, one batch call per step.
//!
//! Each step reports what the figures of the paper claim, as numbers ([`StepMetrics`]):
//! how far the sparks in cool air have spread over the domain (Fig. 3, the tiles of
//! [`COOL_SPREAD_TILES`] per width holding a spark below [`COOL_SPREAD_TEMPERATURE`]), the
//! spread of speeds among neighbours (Fig. 5), horizontal reversals per unit rise
//! (Fig. 2) and the dispersed fraction (Fig. 4); and, for information, the plain fraction
//! of sparks in cool air.
//!
//! Same scene and seed give bit-identical sparks and fields at any thread count: every
//! random draw is keyed by (seed, spark id, step) or (seed, step), every parallel pass
//! writes disjoint outputs, and every sum runs over fixed chunks in order.
//!
//! What is deliberately absent: two-way coupling (the flame never feels the sparks, as in
//! the paper), and any I/O; files are the command-line tool's job.
//!
//! # Features
//!
//! - `parallel` (default): run every pass of a step on the rayon thread pool (the same
//!   bits as without).
//! - `serde` (default): `Serialize`/`Deserialize` for [`Scene`] (the scene file format),
//!   the step reports and the metrics; and the `checkpoint` module
//!   (`Simulation::checkpoint`), whose scene fingerprint hashes the serialised scene.
//!
//! # Example
//!
//! A user force (a gusting cross-wind) added to the `paper` preset:
//!
//! ```
//! use ff_forces::{ForceContext, SparkForce};
//! use ff_grid::Vector;
//! use ff_sim::{Scene, Simulation};
//!
//! struct Gust { strength: f32, period: f32 }
//!
//! impl SparkForce for Gust {
//!     fn name(&self) -> &str { "gust" }
//!     fn add_accelerations(&self, ctx: &ForceContext<'_>, accel: &mut [Vector]) {
//!         let t = ctx.step.time() as f32;
//!         let push = self.strength * (std::f32::consts::TAU * t / self.period).sin().max(0.0);
//!         for a in accel.iter_mut() {
//!             a.x += push;
//!         }
//!     }
//! }
//!
//! let mut scene = Scene::default();
//! scene.fluid.nx = 64;
//! scene.fluid.ny = 64;
//! let mut sim = Simulation::builder(scene).force(Gust { strength: 0.5, period: 2.0 }).build()?;
//! for _ in 0..40 {
//!     sim.step()?;
//! }
//! assert!(sim.forces().forces().iter().any(|f| f.name() == "gust"));
//! assert!(sim.emitted_total() > 0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#[cfg(feature = "serde")]
pub mod checkpoint;
mod metrics;
mod scene;
mod sim;

#[cfg(feature = "serde")]
pub use checkpoint::{CHECKPOINT_FORMAT, CheckpointError};
pub use ff_forces::{
    self, EmberCooling, FluidView, ForceContext, SparkForce, SparkSet, SparkStateMut, StateColumn, Wind,
};
pub use ff_grid::{
    self, D2, D3, Dim, Field, GridShape, MacGrid, Problem, Real, SpaceVector, StepContext, Vector, Vector3,
};
pub use metrics::{
    COOL_SPREAD_TEMPERATURE, COOL_SPREAD_TILES, MIN_NEIGHBOURS, NEIGHBOURHOOD_CELLS, REVERSAL_DEADBAND,
    RunMetrics, StepMetrics,
};
pub use scene::{Camera, ForceParams, Method, SCENE_VERSION, Scene, SparkParams};
pub use sim::{
    Diverged, PhaseTimes, Removed, SORT_EVERY, SimError, Simulation, Simulation2, Simulation3,
    SimulationBuilder, StepReport, preset_forces,
};
pub use {ff_chaos, ff_emit, ff_fluid};
