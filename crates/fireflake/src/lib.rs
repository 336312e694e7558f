//! The `fireflake` command-line tool, as a library: scenes, runs, frames, exports.
//!
//! The binary is a thin shell over [`cli::execute`]. The modules here are what it is made
//! of and what the project's figure task and tests drive directly: scene files
//! ([`scene_file`]), the built-in scenes ([`scenes`]), the output folder rules
//! ([`output`]), frame rendering ([`render`]; [`render3d`] for 3D grids), and the `run`,
//! `compare`, `trace`, `view` and `wedge` ([`wedge`]: many runs of one scene) commands. The export formats are written by the `ff-export`
//! crate; this crate decides which files a run writes and puts them on disk.
//!
//! # Design
//!
//! The simulation (`ff-sim`) knows nothing of files; everything that touches the disk
//! lives here. Outputs are deterministic where they describe the simulation (frames,
//! CSV, PLY, `.npy`: same scene and seed, same bytes, at any thread count) and carry
//! timings only in `run.json`. A file is written whole or not at all, and a file this
//! tool did not write is never overwritten or removed ([`output`]).
//!
//! A scene file is the library's `ff_sim::Scene` as TOML: this crate adds only the
//! reading (the `version` check, errors located by line and column) and the built-in
//! scenes. The `[wind]` table is `ff_sim::Scene::wind` (the force `ff_forces::Wind`,
//! which the library applies to the sparks and to the flame's gas); the tool has no
//! scene type or wind of its own.
//!
//! What is deliberately absent: a scripting layer or plugin loading. A custom force
//! joins through `ff_sim::SimulationBuilder::force` in Rust.
//!
//! # Features
//!
//! - `view` (default): `fireflake view`, the live window (winit and softbuffer, drawn
//!   on the CPU). Without it, [`view::view`] refuses with exit 2.
//!
//! It turns on `serde` of every library crate, and `parallel` of each that has it.
//!
//! # Example
//!
//! ```
//! use ff_sim::Scene;
//! use fireflake::scene_file::parse;
//!
//! let doc = parse("version = 1\n[fluid]\nnx = 64\nny = 64\n").unwrap();
//! assert_eq!(doc.fluid.nx, 64);
//! // A missing key takes the paper's value.
//! assert_eq!(doc.fluid.dt, Scene::default().fluid.dt);
//! // Unknown keys are errors that name the field, line and column.
//! let err = parse("version = 1\n[fluid]\ndtt = 0.1\n").unwrap_err();
//! assert_eq!(err[0].field, "fluid.dtt");
//! assert_eq!(err[0].at, Some((3, 1)));
//! ```

pub mod cli;
pub mod compare;
mod deposit;
pub mod error;
pub mod figure;
pub mod font;
pub mod frames;
pub mod output;
pub mod plot;
mod preview;
pub mod render;
pub mod render3d;
pub mod resume;
pub mod run;
pub mod scene_file;
pub mod scenes;
mod session;
pub mod trace;
pub mod view;
pub mod wedge;

pub use session::{FrameStats, FrameTimes, Overrides, Totals, VERSION};
