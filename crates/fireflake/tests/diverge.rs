//! `fireflake run` of a scene that blows up: exit 5 naming the step and the field, every
//! frame before the divergence intact, and a `run.json` that says what happened.

use std::fs;

mod common;
use common::{TempDir, fireflake, stderr};

/// A valid scene that blows up in about 20 steps: the pressure solve is cut to one Jacobi
/// sweep, so the velocity is never made divergence-free, and nothing then holds back
/// vorticity confinement at `eps = 10^6` (it multiplies the swirl by about `1 + eps dt`
/// a step) or the implicit viscosity at `nu dt / h^2 = 10^11`: the velocity overflows
/// `f32`.
const BLOW_UP: &str = "\
version = 1
name = \"blow-up\"
frames = 40
[fluid]
nx = 32
ny = 32
dt = 100.0
substepping = \"split\"
max_substeps = 1
vorticity = 1e6
viscosity = 1e6
solver = \"jacobi\"
max_iterations = 1
";

/// A valid scene whose velocity turns NaN in its second step without a face passing
/// through infinity first: the same one-sweep pressure solve, an inlet at `T = 10^6`
/// blowing at `10^6` units/s under buoyancy `10^6`, every step split into 1024 substeps.
const NAN_BLOW_UP: &str = "\
version = 1
name = \"nan-blow-up\"
frames = 40
[fluid]
nx = 32
ny = 32
buoyancy = 1e6
substepping = \"split\"
max_cfl = 0.01
max_substeps = 1024
solver = \"jacobi\"
max_iterations = 1
[[fluid.sources]]
region = { shape = \"rect\", centre = [0.5, 0.06], size = [0.16, 0.04] }
temperature = 1e6
velocity = [1e6, 1e6]
";

/// The number after `step ` in `text`.
fn step_named_in(text: &str) -> Option<u64> {
    let at = text.find("step ")? + 5;
    let digits: String = text[at..].chars().take_while(char::is_ascii_digit).collect();
    digits.parse().ok()
}

#[test]
fn the_blow_up_scenes_are_valid() {
    let dir = TempDir::new("valid");
    fs::write(dir.join("blow-up.toml"), BLOW_UP).unwrap();
    fs::write(dir.join("nan-blow-up.toml"), NAN_BLOW_UP).unwrap();
    let o = fireflake(&["validate", "blow-up.toml", "nan-blow-up.toml"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
}

/// What a run of `scene` into `out` must leave: exit 5, the step and field named,
/// `step` intact frames (frames 1..=step are steps 0..step-1), exports of those frames
/// only and all finite, and `run.json` with `completed = false` and `diverged` set.
/// Returns the step and the frames' bytes.
fn run_and_check(dir: &TempDir, scene: &str, out: &str, threads: &str) -> (u64, Vec<Vec<u8>>) {
    let o = fireflake(
        &["run", scene, "--out", out, "--threads", threads, "--export", "particles,fields"],
        dir.path(),
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(5), "stderr:\n{err}");
    assert!(!err.contains("panicked"), "{err}");
    let step = step_named_in(&err).unwrap_or_else(|| panic!("no step named in:\n{err}"));
    let field = ["velocity", "temperature"].into_iter().find(|f| err.contains(f));
    let field = field.unwrap_or_else(|| panic!("no field named in:\n{err}"));
    assert!(err.contains(&format!("frame {}", step + 1)), "{err}");
    assert!((1..40).contains(&step), "diverged at step {step}: the test needs frames before it");

    let out = dir.join(out);
    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("run.json")).unwrap()).expect("run.json is JSON");
    assert_eq!(json["completed"], false, "{json}");
    assert_eq!(json["diverged"]["step"], step, "{}", json["diverged"]);
    assert_eq!(json["diverged"]["field"], field, "{}", json["diverged"]);
    assert_eq!(json["frames_requested"], 40);
    assert_eq!(json["frames_done"], step);
    assert_eq!(json["frames"].as_array().unwrap().len() as u64, step);

    let mut names: Vec<String> = fs::read_dir(out.join("frames"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    let expected: Vec<String> = (1..=step).map(|k| format!("frame_{k:05}.png")).collect();
    assert_eq!(names, expected, "exactly the frames before the divergence, no temporary files");
    let mut frames = Vec::new();
    for name in &names {
        let bytes = fs::read(out.join("frames").join(name)).unwrap();
        let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!((img.width(), img.height()), (32, 32), "{name}");
        frames.push(bytes);
    }
    let count = |sub: &str, ext: &str| {
        fs::read_dir(out.join(sub))
            .unwrap()
            .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == ext))
            .count()
    };
    assert_eq!(count("particles", "csv") as u64, step);
    assert_eq!(count("particles", "ply") as u64, step);
    assert_eq!(count("fields", "npy") as u64, 3 * step);
    for k in 1..=step {
        let csv = fs::read_to_string(out.join(format!("particles/frame_{k:05}.csv"))).unwrap();
        let lower = csv.to_ascii_lowercase();
        assert!(!lower.contains("nan") && !lower.contains("inf"), "frame {k}: {csv}");
        for c in ["u", "v", "T"] {
            let path = out.join(format!("fields/frame_{k:05}_{c}.npy"));
            let npy = ff_grid::npy::read_npy(fs::File::open(&path).unwrap()).unwrap();
            assert!(npy.data.iter().all(|x| x.is_finite()), "frame {k}: {c} holds a non-finite value");
        }
    }
    (step, frames)
}

/// Two runs of `text` at 1 and 2 threads: each checked by [`run_and_check`], and both
/// diverged at the same step with the same frames.
fn diverges_the_same_at_1_and_2_threads(tag: &str, text: &str) {
    let dir = TempDir::new(tag);
    fs::write(dir.join("scene.toml"), text).unwrap();
    let (step, frames) = run_and_check(&dir, "scene.toml", "one", "1");
    let (step2, frames2) = run_and_check(&dir, "scene.toml", "two", "2");
    assert_eq!(step, step2, "the divergence moved with the thread count");
    assert!(frames == frames2, "the frames differ between 1 and 2 threads");
}

#[test]
fn a_diverging_run_exits_5_keeping_the_frames_before_it() {
    diverges_the_same_at_1_and_2_threads("inf", BLOW_UP);
}

#[test]
fn a_run_diverging_to_nan_exits_5_keeping_the_frames_before_it() {
    diverges_the_same_at_1_and_2_threads("nan", NAN_BLOW_UP);
}
