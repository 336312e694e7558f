//! A run folder of USD sparks, written frame by frame from a running simulation, as the
//! `fireflake` command writes one: after each step, frame k's layer
//! `usd/frame.0000k.usda` and its CSV `particles/frame_0000k.csv`, then the stage
//! `sparks.usda` again with the new end frame; the clip manifest once, before the first
//! frame. Every file is written under a temporary name and renamed into place, so a run
//! killed at any point leaves a stage that opens and reads every frame it lists.
//!
//! ```text
//! cargo run --release -p ff-export --example usd_points -- [--3d] [--frames N] [--out DIR]
//!     [--meters-per-unit M] [--volume]
//! /tmp/iv2/bin/python xtask/interop/check_usd.py DIR --meters-per-unit M
//! ```
//!
//! The scene is small (64 x 64, or 24 x 32 x 24 in 3D, emitting ten times as often as
//! the paper's) with `ember_cooling` on, so every
//! spark carries a named column, `ember_temperature`, exported as a primvar of that name.
//! `--volume` adds the `/Flame` volume prim, naming `fields/frame_NNNNN.vdb`; this example
//! writes no `.vdb` files (the OpenVDB writer does, in a run of the command).

use std::path::{Path, PathBuf};
use std::time::Instant;

use ff_export::points::sparks_csv;
use ff_export::usd::{self, StageInfo};
use ff_sim::{D2, D3, Dim, Scene, Simulation};

/// The command line.
struct Args {
    three_d: bool,
    frames: usize,
    out: PathBuf,
    meters_per_unit: f64,
    volume: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        three_d: false,
        frames: 24,
        out: PathBuf::from("target/usd-points"),
        meters_per_unit: 1.0,
        volume: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
        match a.as_str() {
            "--3d" => args.three_d = true,
            "--volume" => args.volume = true,
            "--frames" => {
                args.frames = value("--frames")?.parse().map_err(|e| format!("--frames: {e}"))?;
                if args.frames == 0 {
                    return Err("--frames: at least 1".into());
                }
            }
            "--out" => args.out = PathBuf::from(value("--out")?),
            "--meters-per-unit" => {
                args.meters_per_unit =
                    value("--meters-per-unit")?.parse().map_err(|e| format!("--meters-per-unit: {e}"))?;
            }
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    Ok(args)
}

/// Writes `bytes` to `dir/rel` whole: under a temporary name first, then renamed.
fn write_file(dir: &Path, rel: &str, bytes: &[u8]) -> std::io::Result<()> {
    let path = dir.join(rel);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)?;
    }
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, &path)
}

/// Runs `scene` for `args.frames` steps, writing the run folder.
fn run<D: Dim>(scene: Scene, args: &Args) -> Result<(), Box<dyn std::error::Error>> {
    let mut sim = Simulation::<D>::from_scene(scene)?;
    let mut info = StageInfo::new(usd::frames_per_second(sim.scene().fluid.dt), args.meters_per_unit)
        .with_columns_of(sim.sparks());
    info.volume = args.volume;
    let out = &args.out;
    write_file(out, usd::MANIFEST_PATH, usd::manifest_usda(&info)?.as_bytes())?;
    let mut usd_time = 0.0;
    for frame in 1..=args.frames {
        sim.step()?;
        let sparks = sim.sparks();
        let t = Instant::now();
        let layer = usd::frame_usda(sparks, frame, &info)?;
        usd_time += t.elapsed().as_secs_f64();
        // The frame's layer before the stage that reads it.
        write_file(out, &usd::frame_path(frame), layer.as_bytes())?;
        write_file(out, &format!("particles/frame_{frame:05}.csv"), sparks_csv(sparks).as_bytes())?;
        info.end_frame = frame;
        write_file(out, usd::STAGE_PATH, usd::stage_usda(&info)?.as_bytes())?;
        if frame % 8 == 0 || frame == args.frames {
            println!("{} frame {frame:>4}: {:>5} sparks", D::NAME, sparks.len());
        }
    }
    println!(
        "{}: {} frames at {} frames/s in {} ({:.2} ms a frame for the USD text)",
        D::NAME,
        args.frames,
        info.frames_per_second,
        out.join(usd::STAGE_PATH).display(),
        1e3 * usd_time / args.frames as f64
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = parse_args().inspect_err(|_| {
        eprintln!("usage: usd_points [--3d] [--frames N] [--out DIR] [--meters-per-unit M] [--volume]");
    })?;
    let mut scene = Scene::default();
    scene.forces.ember_cooling = Some(ff_sim::EmberCooling::default());
    scene.emission.probability = 0.5;
    if args.three_d {
        (scene.fluid.nx, scene.fluid.ny, scene.fluid.nz) = (24, 32, Some(24));
        scene.fluid.sources = vec![ff_sim::ff_fluid::Source::rising_flame_3d()];
        run::<D3>(scene, &args)
    } else {
        (scene.fluid.nx, scene.fluid.ny) = (64, 64);
        run::<D2>(scene, &args)
    }
}
