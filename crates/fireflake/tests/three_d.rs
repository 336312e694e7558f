//! The `fireflake` binary on 3D scenes: `run` writes frames, 3D particle files and 3D
//! fields; `--resume`, `compare` and `trace` work in 3D; the same scene and seed give
//! the same bytes at any `--threads`.

use std::fs;
use std::path::Path;

mod common;
use common::{TempDir, assert_ok, fireflake, stderr};

/// A small 3D scene: 24 x 32 x 20 cells, a square inlet on the floor.
const SMALL_3D: &str = "version = 1\nname = \"small-3d\"\nframes = 6\n[fluid]\nnx = 24\nny = 32\nnz = 20\n\
[[fluid.sources]]\nregion = { shape = \"box\", centre = [0.5, 0.08, 0.4], size = [0.3, 0.06, 0.3] }\n\
[emission]\nprobability = 1.0\n";

fn npy_shape(path: &Path) -> String {
    let bytes = fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = String::from_utf8_lossy(&bytes[..128.min(bytes.len())]).into_owned();
    let start = header.find("'shape': (").expect("a shape") + "'shape': ".len();
    header[start..start + header[start..].find(')').unwrap() + 1].to_owned()
}

#[test]
fn run_writes_3d_frames_particles_and_fields() {
    let dir = TempDir::new("three-d-run");
    fs::write(dir.path().join("s.toml"), SMALL_3D).unwrap();
    let out = dir.path().join("out");
    let o = fireflake(
        &["run", "s.toml", "--export", "particles,fields", "--out", out.to_str().unwrap(), "-q"],
        dir.path(),
    );
    assert_ok(&o);
    let frame = image::open(out.join("frames/frame_00006.png")).unwrap().to_rgb8();
    assert!(frame.width() >= 384, "3D frames are at least 384 px across: {}", frame.width());
    let csv = fs::read_to_string(out.join("particles/frame_00006.csv")).unwrap();
    let mut rows = csv.lines();
    assert_eq!(rows.next(), Some("id,x,y,z,vx,vy,vz,temperature,eta,radius,age,kind"));
    let zs: Vec<f32> = rows.map(|r| r.split(',').nth(3).unwrap().parse().unwrap()).collect();
    assert!(!zs.is_empty(), "sparks are alive at frame 6");
    let depth = 20.0 / 24.0;
    assert!(zs.iter().all(|z| (0.0..=depth).contains(z)), "z inside the box");
    assert!(zs.iter().any(|&z| (z - zs[0]).abs() > 1e-3), "sparks spread in z");
    for (name, shape) in
        [("u", "(20, 32, 25)"), ("v", "(20, 33, 24)"), ("w", "(21, 32, 24)"), ("T", "(20, 32, 24)")]
    {
        assert_eq!(npy_shape(&out.join(format!("fields/frame_00006_{name}.npy"))), shape, "{name}");
    }
    let ply = fs::read(out.join("particles/frame_00006.ply")).unwrap();
    let header = String::from_utf8_lossy(&ply[..600.min(ply.len())]).into_owned();
    assert!(header.contains("property float vy\nproperty float vz\n"), "{header}");
    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(json["completed"], true);
    assert_eq!(json["scene"]["fluid"]["nz"], 20);
}

#[test]
fn a_3d_run_is_the_same_bytes_at_one_and_two_threads_and_resumes_bit_for_bit() {
    let dir = TempDir::new("three-d-threads");
    fs::write(dir.path().join("s.toml"), SMALL_3D).unwrap();
    let run = |name: &str, threads: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec!["run", "s.toml", "--export", "particles", "--threads", threads, "-q", "--out"];
        args.push(out.to_str().unwrap());
        args.extend_from_slice(extra);
        let o = fireflake(&args, dir.path());
        assert_ok(&o);
        out
    };
    let one = run("one", "1", &[]);
    let two = run("two", "2", &[]);
    for f in ["frames/frame_00006.png", "particles/frame_00006.csv", "particles/frame_00006.ply"] {
        assert!(
            fs::read(one.join(f)).unwrap() == fs::read(two.join(f)).unwrap(),
            "{f} differs at 1 and 2 threads"
        );
    }
    // Three frames, a checkpoint, then --resume to six: the same files as straight through.
    let part = run("part", "2", &["--frames", "3", "--checkpoint-every", "3"]);
    let o = fireflake(&["run", "--resume", part.to_str().unwrap(), "--frames", "6", "-q"], dir.path());
    assert_ok(&o);
    for f in ["frames/frame_00006.png", "particles/frame_00006.csv"] {
        assert!(
            fs::read(one.join(f)).unwrap() == fs::read(part.join(f)).unwrap(),
            "{f} differs after --resume"
        );
    }
}

#[test]
fn compare_and_trace_run_in_3d() {
    let dir = TempDir::new("three-d-compare");
    fs::write(dir.path().join("s.toml"), SMALL_3D).unwrap();
    let out = dir.path().join("cmp");
    let o =
        fireflake(&["compare", "s.toml", "--frames", "4", "--out", out.to_str().unwrap(), "-q"], dir.path());
    assert_ok(&o);
    assert!(out.join("metrics.md").is_file() && out.join("frames/frame_00004.png").is_file());
    let out = dir.path().join("trace");
    let o = fireflake(
        &["trace", "s.toml", "--warmup", "5", "--steps", "20", "--out", out.to_str().unwrap(), "-q"],
        dir.path(),
    );
    assert_ok(&o);
    let csv = fs::read_to_string(out.join("trace.csv")).unwrap();
    assert!(csv.starts_with("step,x,y,z,vx,vy,vz\n"), "{csv}");
    assert!(csv.lines().count() > 2, "the spark was followed");
    assert!(out.join("trace.png").is_file());
}

#[test]
fn a_3d_scene_too_large_for_memory_is_refused_naming_the_field() {
    let dir = TempDir::new("three-d-large");
    // MAX_CELLS cells on a thin grid: within the cell cap, beyond the flame's memory cap.
    let text = "version = 1\n[fluid]\nnx = 2\nny = 128\nnz = 65536\n\
[[fluid.sources]]\nregion = { shape = \"sphere\", centre = [0.5, 0.1, 0.5], radius = 0.05 }\n";
    fs::write(dir.path().join("big.toml"), text).unwrap();
    let o = fireflake(&["validate", "big.toml"], dir.path());
    assert_eq!(o.status.code(), Some(3), "stderr:\n{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("fluid.nz") && err.contains("bytes"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
