//! Writers of fireflake runs for the tools a shot is finished in.
//!
//! | Format | Module | Opens in |
//! |---|---|---|
//! | USD points, time-sampled, with a volume prim | [`usd`] | Houdini (Solaris, File SOP), Blender 4.4+, usdview |
//! | OpenVDB volumes (`temperature`, `vel`) | [`vdb`] | Houdini, Blender, any OpenVDB 10 reader |
//! | Multi-layer half-float OpenEXR | [`exr`] | Nuke, Houdini COPs, Blender's compositor |
//! | CSV and binary PLY point clouds | [`points`] | spreadsheets, pandas, Houdini, MeshLab |
//! | NumPy `.npy` fields | [`npy`] | NumPy |
//!
//! # Design
//!
//! Every writer is a pure function from simulation state to the bytes of one file: no
//! writer opens a file, so the caller decides where bytes go and how a file appears on
//! disk (the `fireflake` command writes each one under a temporary name and renames it
//! into place, so a full disk never leaves half a file under a final name). The writers
//! depend on ff-grid and ff-forces only: a program that drives [`ff_sim`]-style crates
//! without the command writes the same files. Each format is written by fireflake
//! itself, with no C++ library: the OpenVDB and USD files follow the published formats and
//! are checked, in the test suite, with the libraries those tools use (OpenVDB, usd-core,
//! OpenEXR).
//!
//! The same sparks and fields always give the same bytes: floats are written with Rust's
//! shortest round-trip formatting (text) or as their exact bits (binary), and nothing
//! depends on hash order or the thread count.
//!
//! [`ff_sim`]: https://docs.rs/ff-sim
//!
//! # Example
//!
//! ```
//! use ff_export::points::{CSV_HEADER, sparks_csv};
//! use ff_forces::{NewSpark, SparkSet};
//! use ff_grid::Vector;
//!
//! let mut sparks = SparkSet::new();
//! sparks.push(NewSpark {
//!     id: 7,
//!     position: Vector::new(0.5, 0.25),
//!     velocity: Vector::new(0.0, 1.0),
//!     radius: 0.004,
//!     eta: 1.0,
//! });
//! let csv = sparks_csv(&sparks);
//! assert!(csv.starts_with(CSV_HEADER));
//! assert!(csv.lines().nth(1).unwrap().starts_with("7,0.5,0.25,0,1,"));
//! ```

pub mod exr;
pub mod npy;
pub mod points;
pub mod usd;
pub mod vdb;
