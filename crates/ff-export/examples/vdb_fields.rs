//! Runs a small flame and writes its fields as OpenVDB files, with the `.npy` arrays of
//! the same frames beside them: the library use of `ff_export::vdb` without the
//! `fireflake` command.
//!
//! ```text
//! cargo run --release -p ff-export --example vdb_fields -- OUT_DIR [--3d] [--frames N] [--velocity-threshold V]
//! ```
//!
//! writes, for frames 1 to N (default 12, one step of `dt` each), with the default
//! [`VdbOptions`] (or `vel` also active where the speed is above V),
//! `OUT_DIR/fields/frame_NNNNN.vdb` (grids `temperature` and `vel`) and
//! `OUT_DIR/fields/frame_NNNNN_T.npy`, `_u.npy`, `_v.npy` (and `_w.npy` in 3D).
//! `xtask/interop/check_vdb.py OUT_DIR` then checks every `.vdb` against its `.npy`
//! files with OpenVDB's own reader (given the same `--velocity-threshold V`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use ff_export::npy::field_npy;
use ff_export::vdb::{VdbOptions, fields_vdb, frame_path};
use ff_sim::{Dim, Scene, Simulation};

const USAGE: &str = "usage: vdb_fields OUT_DIR [--3d] [--frames N] [--velocity-threshold V]";

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("vdb_fields: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), String> {
    let mut out: Option<PathBuf> = None;
    let (mut three_d, mut frames) = (false, 12usize);
    let mut options = VdbOptions::default();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--3d" => three_d = true,
            "--frames" => {
                let n = args.next().ok_or("--frames needs a number")?;
                frames = n.parse().map_err(|_| format!("--frames: not a count: {n}"))?;
            }
            "--velocity-threshold" => {
                let v = args.next().ok_or("--velocity-threshold needs a speed")?;
                options.velocity_threshold =
                    v.parse().map_err(|_| format!("--velocity-threshold: not a number: {v}"))?;
            }
            "-h" | "--help" => {
                println!("{USAGE}");
                return Ok(());
            }
            _ if out.is_none() && !a.starts_with('-') => out = Some(a.into()),
            _ => return Err(format!("unexpected argument {a:?} ({USAGE})")),
        }
    }
    let out = out.ok_or(USAGE)?;
    std::fs::create_dir_all(out.join("fields")).map_err(|e| format!("{}: {e}", out.display()))?;

    // The default rising flame on a small grid: 48 x 64 in 2D, 32 x 40 x 32 in 3D.
    let mut scene = Scene { name: "vdb-example".into(), ..Scene::default() };
    if three_d {
        (scene.fluid.nx, scene.fluid.ny, scene.fluid.nz) = (32, 40, Some(32));
        scene.fluid.sources = vec![ff_sim::ff_fluid::Source::rising_flame_3d()];
        let sim = Simulation::<ff_sim::D3>::from_scene(scene).map_err(|e| e.to_string())?;
        write_frames(sim, frames, &options, &out)
    } else {
        (scene.fluid.nx, scene.fluid.ny) = (48, 64);
        let sim = Simulation::new(scene).map_err(|e| e.to_string())?;
        write_frames(sim, frames, &options, &out)
    }
}

/// Steps `sim` `frames` times, writing each frame's `.vdb` (with `options`) and `.npy` files.
fn write_frames<D: Dim>(
    mut sim: Simulation<D>,
    frames: usize,
    options: &VdbOptions,
    out: &Path,
) -> Result<(), String> {
    for k in 1..=frames {
        sim.step().map_err(|e| format!("frame {k}: {e}"))?;
        let fluid = sim.fluid();
        let (t, vel) = (fluid.temperature(), fluid.velocity());
        let mut files = vec![
            (frame_path(k), fields_vdb(t, vel, options)),
            (format!("fields/frame_{k:05}_T.npy"), field_npy(t)),
            (format!("fields/frame_{k:05}_u.npy"), field_npy(&vel.u)),
            (format!("fields/frame_{k:05}_v.npy"), field_npy(&vel.v)),
        ];
        if fluid.shape().is_3d() {
            files.push((format!("fields/frame_{k:05}_w.npy"), field_npy(&vel.w)));
        }
        for (name, bytes) in files {
            let path = out.join(&name);
            std::fs::write(&path, bytes).map_err(|e| format!("{}: {e}", path.display()))?;
        }
        println!(
            "{}: {} bytes",
            frame_path(k),
            std::fs::metadata(out.join(frame_path(k))).map_or(0, |m| m.len())
        );
    }
    Ok(())
}
