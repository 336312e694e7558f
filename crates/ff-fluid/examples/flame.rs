//! The paper's rising-flame setup (256 x 256, dt 0.1): runs the flame and writes the last
//! step's `u.npy`, `v.npy`, `T.npy` (and `w.npy` in 3D), then prints the last step's stats,
//! the mean wall time of a step and the flame's bytes per cell as one JSON line.
//!
//! ```text
//! cargo run --release -p ff-fluid --features serde --example flame -- --size 256 --steps 200 --out DIR
//! cargo run --release -p ff-fluid --features serde --example flame -- --size 64 --depth 64 --steps 60
//! ```
//!
//! Every argument is optional (defaults: `--size 256 --steps 200 --out out/flame`, 2D).
//! `--depth N` runs the 3D flame on `size x size x N` cells, its inlet the square box of
//! `Source::rising_flame_3d` (centred in depth when `N` is not `size`).

use std::fs::{self, File};
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use ff_fluid::{FluidConfig, FluidSim, Source, SourceShape};
use ff_grid::Field;

struct Args {
    size: usize,
    depth: Option<usize>,
    steps: usize,
    out: PathBuf,
}

fn parse() -> Result<Args, String> {
    let mut args = Args { size: 256, depth: None, steps: 200, out: PathBuf::from("out/flame") };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
        match flag.as_str() {
            "--size" => {
                let v = value("--size")?;
                args.size = v.parse().map_err(|_| format!("--size: `{v}` is not a whole number"))?;
            }
            "--depth" => {
                let v = value("--depth")?;
                args.depth = Some(v.parse().map_err(|_| format!("--depth: `{v}` is not a whole number"))?);
            }
            "--steps" => {
                let v = value("--steps")?;
                args.steps = v.parse().map_err(|_| format!("--steps: `{v}` is not a whole number"))?;
            }
            "--out" => args.out = PathBuf::from(value("--out")?),
            "-h" | "--help" => {
                println!("flame [--size N] [--depth N] [--steps N] [--out DIR]");
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument `{other}` (try --help)")),
        }
    }
    Ok(args)
}

/// Writes `field` to `dir/name` through a temporary file, so a file is whole or absent.
fn write_field(dir: &Path, name: &str, field: &Field) -> Result<(), String> {
    let path = dir.join(name);
    let tmp = dir.join(format!(".{name}.tmp"));
    let file = File::create(&tmp).map_err(|e| format!("cannot create {}: {e}", tmp.display()))?;
    ff_grid::npy::write_npy(BufWriter::new(file), field)
        .map_err(|e| format!("cannot write {}: {e}", tmp.display()))?;
    fs::rename(&tmp, &path).map_err(|e| format!("cannot rename to {}: {e}", path.display()))
}

fn run() -> Result<(), String> {
    let args = parse()?;
    let mut config = FluidConfig { nx: args.size, ny: args.size, nz: args.depth, ..FluidConfig::default() };
    if let Some(depth) = args.depth {
        let mut inlet = Source::rising_flame_3d();
        if let SourceShape::Box { centre, .. } = &mut inlet.region {
            centre[2] = 0.5 * depth as f32 / args.size as f32;
        }
        config.sources = vec![inlet];
    }
    let mut sim = FluidSim::new(config, 1).map_err(|e| e.to_string())?;
    fs::create_dir_all(&args.out).map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let mut stats = None;
    let start = Instant::now();
    for _ in 0..args.steps {
        stats = Some(sim.step());
    }
    let step_ms = start.elapsed().as_secs_f64() * 1e3 / args.steps.max(1) as f64;
    write_field(&args.out, "u.npy", &sim.velocity().u)?;
    write_field(&args.out, "v.npy", &sim.velocity().v)?;
    if args.depth.is_some() {
        write_field(&args.out, "w.npy", &sim.velocity().w)?;
    }
    write_field(&args.out, "T.npy", sim.temperature())?;
    let json = serde_json::json!({
        "size": args.size,
        "depth": args.depth,
        "steps": args.steps,
        "mean_step_ms": step_ms,
        "bytes_per_cell": sim.bytes_per_cell(),
        "time": sim.time(),
        "last_step": stats,
        "out": args.out.display().to_string(),
    });
    println!("{json}");
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("flame: {e}");
            ExitCode::from(2)
        }
    }
}
