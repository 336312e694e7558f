//! A 2D or 3D Stable Fluids flame for fireflake: temperature, Boussinesq buoyancy,
//! vorticity confinement and an exact pressure projection on a MAC grid.
//!
//! # Design
//!
//! [`FluidSim::step`] follows Stam's splitting (Kim 2023, eqs. 1-2): sources, forces
//! (buoyancy `alpha (T - T_amb) y_hat` and vorticity confinement), semi-Lagrangian
//! advection of `u`, `v` and `T` with an RK2 back-trace (MacCormack optional), exponential
//! cooling, optional implicit viscosity, projection. Each face of the box is a wall or
//! open ([`Boundary`]; the paper's default: walls left, right and bottom, an open top);
//! optional solid cells; an optional steady wind the gas relaxes toward
//! ([`FluidSim::set_wind`], which needs the faces it blows through open).
//!
//! The key decision is the projection. It is solved to a *relative residual*
//! (`max|b - A p| <= tol max|b|`, default `1e-6`), not for a fixed number of sweeps, so a
//! step's divergence does not depend on the grid size or the flow. In a box without solids
//! (every built-in scene) the default [`Mgpcg`] solves it *exactly*: the operator is then a
//! sum of 1D operators whose eigenvectors are sampled cosines and sines, so fast cosine and
//! sine transforms along x (and z) leave one tridiagonal system per mode along y, solved by
//! the Thomas algorithm, a few stencil sweeps' worth of work with no iteration
//! ([`Mgpcg::exact`]). With solids, or in a closed box, it runs the conjugate gradient with
//! a multigrid V-cycle as preconditioner, a near-constant number of iterations at any
//! resolution ([`Mgpcg::iterative`] forces that path); [`Jacobi`] is the classic baseline,
//! kept behind the same [`PressureSolver`] trait for comparison. The solve runs in `f64`
//! over `f32` fields: pressure differences across a 256-cell domain lose too many digits in
//! `f32` to meet the tolerance. Only MGPCG's preconditioner (the V-cycle, which merely
//! approximates the inverse) runs in `f32`. The pressure problem and the solvers also work
//! in 3D ([`PoissonProblem::new_3d`]; there MGPCG keeps its residual in `f32` too and
//! checks the true residual in `f64` before it stops).
//!
//! # The step
//!
//! Semi-Lagrangian advection is stable at any CFL number; a step that moves the flow many
//! cells costs only the accuracy of its back-trace. The default [`Substepping::Trace`]
//! therefore takes one step of forces and one projection at the scene's `dt`, and traces
//! each cell centre back once, through the velocity averaged to the centres, in RK2
//! pieces of at most [`FluidConfig::trace_length`] (domain units: the flow's features
//! have a size in the domain, not in cells, so a finer grid does not multiply the pieces;
//! [`StepStats::trace_pieces`]). Every field reads that one trace: a face takes the mean
//! displacement of the two centres beside it. Per cell that is one vector sample per RK2
//! half piece and one sample per field, against three samples per point and field for a
//! separate trace of each lattice. [`Substepping::Split`] keeps the classic rule: a step
//! whose fastest face would cross more than `max_cfl` cells is split into equal substeps
//! of the whole step ([`StepStats::substeps`]), each field traced on its own lattice (the
//! velocity at a lattice point the exact mean of the faces around it); MacCormack always
//! splits.
//!
//! The samples go through ff-grid's one bilinear sampler ([`ff_grid::sample::Sampler`]),
//! sixteen points at a time with their index and weight arithmetic vectorised, the same
//! arithmetic as [`Field::sample`], so the flame and the sparks interpolate alike.
//!
//! Every kernel writes each value from inputs nobody else writes, and every reduction sums
//! fixed blocks of rows in order, so the same configuration gives bit-identical fields on
//! any number of threads.
//!
//! What is deliberately absent: a generic scalar type, adaptive grids, and any allocation
//! inside a step once the simulation is built.
//!
//! # In three dimensions
//!
//! Setting [`FluidConfig::nz`] makes the same flame 3D: `nx x ny x nz` cubes of side
//! `h = 1 / nx`, y up, `u`, `v`, `w` on the x-, y- and z-faces and `T` at cell centres
//! ([`FluidConfig::shape`] is the grid). The step is the 2D one with a third axis, and
//! every accessor works in both ([`FluidSim::velocity`]'s `w` is filled in 3D):
//!
//! - sources: [`SourceShape::Box`] and [`SourceShape::Sphere`] (the 2D `rect` and
//!   `circle` are refused in 3D, and the 3D shapes in 2D), with the z component of the
//!   inlet velocity in [`Source::velocity_z`] so that 2D files keep their `[x, y]`; the
//!   seeded flicker varies over x and z;
//! - buoyancy `alpha (T - T_amb) y_hat` on `v`; the wind ([`FluidSim::set_wind`]) a 3D
//!   vector (a 2D flame ignores its z);
//! - vorticity confinement `f = eps h (N x w)`, `N = grad|w| / |grad|w||`, with `w` the
//!   3D curl of the cell-centred velocity (central differences, one-sided at the walls),
//!   at cell centres, averaged onto the three face lattices, as in 2D;
//! - advection by the same RK2 back-trace, each sample trilinear through ff-grid's one
//!   sampler ([`ff_grid::sample::Sampler::sample3_lanes`], sixteen points at a time);
//! - the six faces of the box ([`Boundary`]'s `front` at `z = 0` and `back` at
//!   `z = nz h`, walls by default), solids indexed `(k ny + j) nx + i`, and the 7-point
//!   pressure problem ([`PoissonProblem::new_3d`]) under the same solvers.
//!
//! Every 3D kernel runs over z slabs in parallel, each writing only its own slab. The key
//! decision is memory: a 3D flame must fit where a 2D one of the same cells does, so the
//! curl and the confinement force live in the advection's output fields (free until
//! advection overwrites them) rather than in six fields of their own, and the default
//! flame holds about 76 bytes per cell at 128^3, pressure solve included
//! ([`FluidSim::bytes`]). [`FluidConfig::validate`] refuses a grid whose flame would need
//! more than [`MAX_FLUID_BYTES`] before anything is allocated.
//!
//! The 3D step restricted to a z-invariant flow is the 2D step: a 2D scene extruded along
//! z (an inlet through the whole depth, walls in front and behind) gives the 2D fields on
//! every slice to the pressure solve's tolerance (`tests/fluid3d.rs`).
//!
//! # Features
//!
//! - `parallel` (default): run the flame's kernels on the rayon thread pool (the same
//!   bits as without).
//! - `serde`: `Serialize`/`Deserialize` for [`FluidConfig`] and the step statistics
//!   (unknown keys rejected, missing keys take their defaults), for scene files.
//!
//! # Example
//!
//! ```
//! use ff_fluid::{FluidConfig, FluidSim};
//!
//! let config = FluidConfig { nx: 48, ny: 64, ..FluidConfig::default() };
//! let mut flame = FluidSim::new(config, 1)?;
//! let mut stats = flame.step();
//! for _ in 0..20 {
//!     stats = flame.step();
//! }
//! assert!(stats.converged && stats.residual <= 1e-6);
//! // The inlet heats the bottom centre and the hot gas rises.
//! let t = flame.temperature();
//! assert!(t.sample(ff_grid::Vector::new(0.5, 0.06)) > 1.0);
//! assert!(flame.velocity().sample(ff_grid::Vector::new(0.5, 0.3)).y > 0.0);
//! # Ok::<(), ff_fluid::FluidError>(())
//! ```
//!
//! The 3D flame (a small grid here; the inlet is the 2D one turned into a square box):
//!
//! ```
//! use ff_fluid::{FluidConfig, FluidSim, Source, Vector3};
//!
//! let config = FluidConfig {
//!     nx: 24,
//!     ny: 32,
//!     nz: Some(24),
//!     sources: vec![Source::rising_flame_3d()],
//!     ..FluidConfig::default()
//! };
//! let mut flame = FluidSim::new(config, 1)?;
//! for _ in 0..15 {
//!     assert!(flame.step().converged);
//! }
//! assert_eq!(flame.temperature().depth(), 24);
//! // The gas above the inlet is hot and rises.
//! assert!(flame.temperature().sample3(Vector3::new(0.5, 0.1, 0.5)) > 1.0);
//! assert!(flame.velocity().sample3(Vector3::new(0.5, 0.3, 0.5)).y > 0.0);
//! assert!(flame.bytes_per_cell() < 120.0);
//! # Ok::<(), ff_fluid::FluidError>(())
//! ```

mod advect;
mod config;
mod par;
mod poisson;
mod sim;
mod trace;

pub use config::{
    Advection, Boundary, Face, FluidConfig, MAX_DT, MAX_FLUID_BYTES, MAX_ITERATIONS, MAX_SUBSTEPS,
    MAX_TURBULENCE, MIN_TOLERANCE, SolverKind, Source, SourceShape, Substepping,
};
pub use ff_grid::{self, Field, GridShape, Lattice, MacGrid, Problem, Real, Vector, Vector3};
pub use poisson::{CellKind, Jacobi, Mgpcg, PoissonProblem, PressureSolver, SolveStats};
pub use sim::{FluidError, FluidSim, StepStats};
