//! Sparks and the forces that move them: the spark store, the force laws of Kim 2023
//! (eqs. 4-7, 10-12), and the [`SparkForce`] trait through which a scene adds its own.
//!
//! # Design
//!
//! **A batch trait.** A force is a [`SparkForce`]: one required method,
//! [`SparkForce::add_accelerations`], that *adds* the force's acceleration of every spark
//! to a slice. A [`ForceSet`] stores forces as `Box<dyn SparkForce>` and makes exactly one
//! virtual call per force per step; the per-spark loop lives inside the force, where the
//! compiler can inline and vectorise it. Everything a force reads comes in one
//! [`ForceContext`]; the optional methods (a name, a neighbour radius, validation,
//! per-spark state) have defaults, and `()` is the force that does nothing.
//!
//! **Structure of arrays.** A [`SparkSet`] keeps one column per attribute, so that a
//! force reads only the bytes it needs and a parallel pass splits each column into
//! contiguous chunks. Memory: [`SparkSet::BYTES_PER_SPARK`] = 41 bytes per live spark
//! (4 more per named column, below), plus [`ForceSet::SCRATCH_BYTES_PER_SPARK`] = 52 bytes
//! of per-step scratch in the force set.
//!
//! **Force-owned state in named columns.** A force that keeps something per spark (an
//! ember's own temperature) declares named `f32` columns
//! ([`SparkForce::state_columns`]) and updates them in [`SparkForce::update_state`]. The
//! set adds them to the sparks ([`ForceSet::prepare`]); they are kept through pushing,
//! culling, compaction and sorting like the built-in columns, readable by name
//! ([`SparkSet::column`]), and the simulation's checkpoints and the tool's CSV and PLY
//! exports carry them.
//!
//! **Gather once.** Before any force runs, the set samples the flame once per spark:
//! the normalised temperature `T_i` (stored in the sparks), the air velocity `u_i`
//! and its curl `w_i` (eight grid reads for both), and `1 / m_i`. Forces see the fluid
//! through those and through `ff-grid` sampling only.
//!
//! **One shared neighbour search.** A force that needs neighbours names a radius; the
//! set runs one O(n) uniform-cell search ([`NeighbourGrid`]) at the largest radius asked
//! for and hands every force each spark's nearest neighbour.
//!
//! **One fused pass for the built-in laws.** Each built-in force reports its law
//! ([`SparkForce::builtin_law`]); a set of nothing else offers them as one list
//! ([`ForceSet::builtin_laws`]) that a simulation evaluates spark by spark in one pass
//! ([`BuiltinPass`]: the gather, every law's state and acceleration), with the same
//! arithmetic and so the same bits as [`ForceSet::compute`]. A user force keeps the
//! batch calls.
//!
//! **Same bits on any thread count.** Every per-spark pass runs over fixed chunks with
//! rayon ([`for_each_item`]) and writes only its own spark's result: there is no float
//! reduction across sparks, so a step gives identical bits on 1 or 64 threads.
//!
//! The built-in forces are the paper's (eqs. 4-7, 10-12: [`Airflow`], [`Drag`], [`Lift`],
//! [`Buoyancy`], [`VaryingBuoyancy`], [`SparkVorticity`]) and two beyond it: [`Wind`], a
//! steady wind that a simulation also hands to the flame's gas, and [`EmberCooling`],
//! each spark's own temperature in the named column [`EMBER_TEMPERATURE`].
//!
//! What is deliberately absent: per-spark trait objects or callbacks (a virtual call per
//! spark per force would dominate the step), any O(n^2) pass over pairs of sparks, a
//! stored vorticity field (the curl comes from the same bilinear stencil as the
//! velocity), and allocation in a step once the buffers have grown.
//!
//! # Features
//!
//! - `parallel` (default): run the per-spark passes, the neighbour search and the
//!   compaction on the rayon thread pool (the same bits as without).
//! - `serde`: `Serialize`/`Deserialize` for the built-in forces' coefficients (unknown
//!   keys rejected, missing keys take their defaults), [`Wind`], [`MassModel`] and
//!   [`SparkKind`].
//!
//! # Example: a custom force
//!
//! A gusting cross-wind, added to a set beside built-in forces:
//!
//! ```
//! use ff_forces::{Airflow, Buoyancy, Drag, FluidView, ForceContext, ForceSet, NewSpark};
//! use ff_forces::{SparkForce, SparkSet, Vector};
//! use ff_grid::{Field, GridShape, Lattice, MacGrid, StepContext};
//!
//! /// A sideways push that blows in gusts: `strength * max(0, sin(2 pi t / period))`.
//! struct Gust {
//!     strength: f32,
//!     period: f32,
//! }
//!
//! impl SparkForce for Gust {
//!     fn add_accelerations(&self, ctx: &ForceContext<'_>, accel: &mut [Vector]) {
//!         let t = ctx.step.time() as f32;
//!         let push = self.strength * (std::f32::consts::TAU * t / self.period).sin().max(0.0);
//!         for (a, inv_m) in accel.iter_mut().zip(ctx.inv_mass) {
//!             a.x += push * inv_m; // add, never overwrite
//!         }
//!     }
//! }
//!
//! // A 32 x 32 flame rising at 0.5 units/s, at the normalising temperature everywhere.
//! let shape = GridShape::new(32, 32)?;
//! let velocity = MacGrid::from_fn(shape, |_| Vector::new(0.0, 0.5));
//! let temperature = Field::filled(shape, Lattice::Centre, 5.0);
//! let fluid = FluidView { velocity: &velocity, temperature: &temperature, t_max: 5.0 };
//!
//! let mut sparks = SparkSet::new();
//! for id in 0..3 {
//!     let position = Vector::new(0.25 + 0.25 * id as f32, 0.5);
//!     sparks.push(NewSpark { id, position, velocity: Vector::ZERO, radius: 0.004, eta: 1.0 });
//! }
//!
//! let mut forces = ForceSet::new()
//!     .with(Airflow::default())
//!     .with(Drag::default())
//!     .with(Buoyancy::default())
//!     .with(Gust { strength: 0.3, period: 2.0 });
//! let accel = forces.compute(&StepContext::new(*fluid.shape(), 0.1, 0).at(2), fluid, &mut sparks);
//!
//! // Only the gust pushes sideways; airflow and buoyancy lift.
//! assert!(accel.iter().all(|a| a.x > 0.0 && a.y > 0.0));
//! assert_eq!(sparks.temperatures(), &[1.0; 3]);
//! assert_eq!(forces.timings().forces[3].name, "Gust");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod builtin;
mod force;
mod fused;
mod neighbour;
mod neighbour3;
mod set;
mod spark;
mod wind;

pub use builtin::{
    Airflow, Buoyancy, Drag, EMBER_TEMPERATURE, EmberCooling, Lift, MAX_PAIR_RADIUS_CELLS, PairMember,
    SparkVorticity, VaryingBuoyancy,
};
pub use ff_grid::par::{self, for_each_item};
pub use ff_grid::{
    self, Curl, D2, D3, Dim, Field, GridShape, Lattice, MacGrid, Problem, Real, SpaceVector, StepContext,
    Vector, Vector3,
};
pub use force::{FluidView, ForceContext, MassModel, SparkForce, SparkStateMut, sphere_volume};
pub use fused::{BuiltinLaw, BuiltinPass, BuiltinSpark, Gathered, gather_spark, inv_t_max};
pub use neighbour::{NO_NEIGHBOUR, NeighbourGrid};
pub use set::{ForceSet, ForceTiming, ForceTimings};
pub use spark::{NewSpark, ReorderScratch, SparkColumnsMut, SparkKind, SparkSet, StateColumn, StateColumns};
pub use wind::{MAX_WIND_SPEED, MAX_WIND_STRENGTH, Wind};
