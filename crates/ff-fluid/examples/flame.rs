//! The paper's rising-flame setup (256 x 256, dt 0.1): runs the flame and writes the last
//! step's `u.npy`, `v.npy`, `T.npy`, then prints the last step's stats as one JSON line.
//!
//! ```text
//! cargo run --release -p ff-fluid --features serde --example flame -- --size 256 --steps 200 --out DIR
//! ```
//!
//! Every argument is optional (defaults: `--size 256 --steps 200 --out out/flame`).

use std::fs::{self, File};
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use ff_fluid::{FluidConfig, FluidSim};
use ff_grid::Field;

struct Args {
    size: usize,
    steps: usize,
    out: PathBuf,
}

fn parse() -> Result<Args, String> {
    let mut args = Args { size: 256, steps: 200, out: PathBuf::from("out/flame") };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
        match flag.as_str() {
            "--size" => {
                let v = value("--size")?;
                args.size = v.parse().map_err(|_| format!("--size: `{v}` is not a whole number"))?;
            }
            "--steps" => {
                let v = value("--steps")?;
                args.steps = v.parse().map_err(|_| format!("--steps: `{v}` is not a whole number"))?;
            }
            "--out" => args.out = PathBuf::from(value("--out")?),
            "-h" | "--help" => {
                println!("flame [--size N] [--steps N] [--out DIR]");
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
    let config = FluidConfig { nx: args.size, ny: args.size, ..FluidConfig::default() };
    let mut sim = FluidSim::new(config, 1).map_err(|e| e.to_string())?;
    fs::create_dir_all(&args.out).map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let mut stats = None;
    for _ in 0..args.steps {
        stats = Some(sim.step());
    }
    write_field(&args.out, "u.npy", &sim.velocity().u)?;
    write_field(&args.out, "v.npy", &sim.velocity().v)?;
    write_field(&args.out, "T.npy", sim.temperature())?;
    let json = serde_json::json!({
        "size": args.size,
        "steps": args.steps,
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
