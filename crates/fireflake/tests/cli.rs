//! The `fireflake` binary, end to end: runs, bad input, output folders, determinism,
//! scenes, compare and trace.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{TempDir, assert_ok, fireflake, stderr, stdout};

#[track_caller]
fn assert_fails(o: &Output, code: i32, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(code), "stderr:\n{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "stderr lacks `{n}`:\n{err}");
    }
}

/// Every file under `root` and its bytes.
fn snapshot(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = fs::read_dir(&d) else { continue };
        for e in entries {
            let p = e.unwrap().path();
            if p.is_dir() {
                out.insert(p.strip_prefix(root).unwrap().join(""), Vec::new());
                stack.push(p);
            } else {
                out.insert(p.strip_prefix(root).unwrap().to_path_buf(), fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// A small, quick scene.
const TINY: &str = "version = 1\nname = \"tiny\"\nframes = 12\n[fluid]\nnx = 48\nny = 48\n";

fn decode(path: &Path) -> image::RgbImage {
    image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgb8()
}

struct CsvSpark {
    id: u64,
    x: f32,
    y: f32,
    vx: f32,
    vy: f32,
    t: f32,
    eta: f32,
    r: f32,
    age: f32,
    kind: u8,
}

fn read_csv(path: &Path) -> Vec<CsvSpark> {
    let text = fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("id,x,y,vx,vy,temperature,eta,radius,age,kind"), "{header}");
    lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            let f = |k: usize| c[k].parse::<f32>().unwrap();
            let kind = match c[9] {
                "near" => 0,
                "dispersed" => 1,
                other => panic!("kind `{other}`"),
            };
            CsvSpark {
                id: c[0].parse().unwrap(),
                x: f(1),
                y: f(2),
                vx: f(3),
                vy: f(4),
                t: f(5),
                eta: f(6),
                r: f(7),
                age: f(8),
                kind,
            }
        })
        .collect()
}

/// A binary little-endian PLY of the layout `sparks_ply` writes, as CSV-like rows.
fn read_ply(path: &Path) -> Vec<CsvSpark> {
    let bytes = fs::read(path).unwrap();
    let end = bytes.windows(11).position(|w| w == b"end_header\n").expect("a PLY header") + 11;
    let header = std::str::from_utf8(&bytes[..end]).unwrap();
    assert!(header.starts_with("ply\nformat binary_little_endian 1.0\n"), "{header}");
    let n: usize = header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .expect("an element vertex line")
        .parse()
        .unwrap();
    let props: Vec<&str> = header.lines().filter(|l| l.starts_with("property ")).collect();
    assert_eq!(
        props,
        [
            "property float x",
            "property float y",
            "property float z",
            "property float vx",
            "property float vy",
            "property float temperature",
            "property float eta",
            "property float radius",
            "property float age",
            "property uint id",
            "property uchar kind"
        ]
    );
    let body = &bytes[end..];
    let stride = 9 * 4 + 4 + 1;
    assert_eq!(body.len(), n * stride);
    body.chunks_exact(stride)
        .map(|r| {
            let f = |k: usize| f32::from_le_bytes(r[4 * k..4 * k + 4].try_into().unwrap());
            assert_eq!(f(2), 0.0, "z is 0");
            CsvSpark {
                x: f(0),
                y: f(1),
                vx: f(3),
                vy: f(4),
                t: f(5),
                eta: f(6),
                r: f(7),
                age: f(8),
                id: u64::from(u32::from_le_bytes(r[36..40].try_into().unwrap())),
                kind: r[40],
            }
        })
        .collect()
}

#[test]
fn run_30_frames_of_the_default_scene() {
    let dir = TempDir::new("e2e");
    let out = dir.join("run");
    let o = fireflake(
        &["run", "--frames", "30", "--export", "particles,fields", "--out", out.to_str().unwrap()],
        dir.path(),
    );
    assert_ok(&o);
    let frames = out.join("frames");
    for k in 1..=30 {
        assert!(frames.join(format!("frame_{k:05}.png")).is_file(), "frame {k}");
    }
    assert_eq!(fs::read_dir(&frames).unwrap().count(), 30, "exactly 30 frames, no temporary files");

    // run.json: the resolved scene, per-frame stats, metrics, completion.
    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(json["completed"], true);
    assert_eq!(json["method"], "paper");
    assert_eq!(json["version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(json["scene"]["fluid"]["nx"], 256);
    assert_eq!(json["frames"].as_array().unwrap().len(), 30);
    let last = &json["frames"][29];
    for key in ["live", "emitted", "removed", "pressure_iterations", "max_divergence", "metrics", "times"] {
        assert!(!last[key].is_null(), "frame stats have `{key}`: {last}");
    }
    assert!(json["metrics"]["coverage"].as_f64().unwrap() > 0.0);
    let cool_spread = json["metrics"]["cool_spread"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&cool_spread), "cool spread {cool_spread}");
    let live = last["live"].as_u64().unwrap() as usize;
    assert!(live > 50, "sparks are alive at frame 30: {live}");

    // The last frame: a visible flame (bright, warm pixels) and sparks (bright pixels
    // where the flame is cold).
    let img = decode(&frames.join("frame_00030.png"));
    assert_eq!(img.dimensions(), (256, 256));
    let warm = img.pixels().filter(|p| p.0[0] > 200 && p.0[0] >= p.0[1] && p.0[1] >= p.0[2]).count();
    assert!(warm > 300, "a bright, warm flame: {warm} pixels");
    let t = ff_grid::npy::read_npy(fs::File::open(out.join("fields/frame_00030_T.npy")).unwrap()).unwrap();
    assert_eq!((t.height, t.width), (256, 256));
    // The same flame drawn without sparks: the pixels that differ are the sparks'.
    let shape = ff_grid::GridShape::new(256, 256).unwrap();
    let field = t.into_field(shape, ff_grid::Lattice::Centre).unwrap();
    let none: ff_forces::SparkSet = ff_forces::SparkSet::new();
    let input = fireflake::render::FrameInput {
        temperature: &field,
        sparks: fireflake::render::SparkView::of(&none),
        t_max: 5.0,
        dt: 0.1,
        max_age: 8.0,
    };
    let bare =
        fireflake::render::Renderer::new(shape, fireflake::render::RenderSettings::default()).render(&input);
    let differ = img.pixels().zip(bare.pixels()).filter(|(a, b)| a != b).count();
    let brighter =
        img.pixels().zip(bare.pixels()).filter(|(a, b)| a.0[0] as i32 > b.0[0] as i32 + 40).count();
    assert!(
        differ > 500 && brighter > 100,
        "sparks add light: {differ} pixels differ, {brighter} much brighter"
    );
    assert!(differ < 256 * 256 / 2, "and the flame is drawn as it is: {differ} pixels differ");

    // The exports read back to the same sparks.
    let csv = read_csv(&out.join("particles/frame_00030.csv"));
    let ply = read_ply(&out.join("particles/frame_00030.ply"));
    assert_eq!(csv.len(), live);
    assert_eq!(csv.len(), ply.len());
    for (a, b) in csv.iter().zip(&ply) {
        assert_eq!(
            (a.id, a.x, a.y, a.vx, a.vy, a.t, a.eta, a.r, a.age, a.kind),
            (b.id, b.x, b.y, b.vx, b.vy, b.t, b.eta, b.r, b.age, b.kind)
        );
        assert!((0.0..=1.0).contains(&a.x) && (0.0..=1.0).contains(&a.y));
    }
    let u = ff_grid::npy::read_npy(fs::File::open(out.join("fields/frame_00001_u.npy")).unwrap()).unwrap();
    let v = ff_grid::npy::read_npy(fs::File::open(out.join("fields/frame_00001_v.npy")).unwrap()).unwrap();
    assert_eq!((u.height, u.width), (256, 257));
    assert_eq!((v.height, v.width), (257, 256));
}

#[test]
fn kind_colours_show_pink_and_blue_sparks() {
    let dir = TempDir::new("kind");
    let out = dir.join("k");
    let o = fireflake(
        &["run", "--frames", "25", "--color-by", "kind", "--out", out.to_str().unwrap(), "-q"],
        dir.path(),
    );
    assert_ok(&o);
    assert!(stderr(&o).is_empty() || !stderr(&o).contains("fireflake:"), "--quiet prints no summary");
    let img = decode(&out.join("frames/frame_00025.png"));
    // The flame's colours have red >= green >= blue; spark colours do not.
    let rgb = |p: &image::Rgb<u8>| p.0.map(i32::from);
    let pink = img.pixels().map(rgb).filter(|[r, g, b]| *r > 120 && *b > g + 40).count();
    let blue = img.pixels().map(rgb).filter(|[r, _, b]| *b > 120 && *b > r + 40).count();
    assert!(pink > 20, "dispersed (pink) sparks: {pink} pixels");
    assert!(blue > 5, "near-flame (blue) sparks: {blue} pixels");
}

/// `(name, scene text, what stderr must name)`: each must exit 3.
const BAD: &[(&str, &str, &[&str])] = &[
    ("malformed", "version = 1\n[fluid\nnx = 64\n", &["bad.toml:2:", "fluid"]),
    (
        "unknown key",
        "version = 1\n[fluid]\nnx = 64\ncolour = 3\n",
        &["bad.toml:4:1", "fluid.colour", "unknown field"],
    ),
    ("wrong type", "version = 1\n[fluid]\ndt = \"fast\"\n", &["bad.toml:3:6", "fluid.dt", "invalid type"]),
    ("negative grid", "version = 1\n[fluid]\nnx = -64\n", &["bad.toml:3:6", "fluid.nx", "-64"]),
    (
        "absurd grid",
        "version = 1\n[fluid]\nnx = 1000000\nny = 1000000\n",
        &["bad.toml:3:1", "fluid.nx", "1000000"],
    ),
    ("large grid", "version = 1\n[fluid]\nnx = 8192\nny = 8192\n", &["bad.toml:3:1", "fluid.nx", "16777216"]),
    (
        "nan coefficient",
        "version = 1\n[fluid]\ncooling = nan\n",
        &["bad.toml:3:1", "fluid.cooling", "finite"],
    ),
    (
        "negative coefficient",
        "version = 1\n[forces.drag]\nk_drag = -2.0\n",
        &["bad.toml:3:1", "forces.drag.k_drag", "-2"],
    ),
    ("zero dt", "version = 1\n[fluid]\ndt = 0.0\n", &["bad.toml:3:1", "fluid.dt", "> 0"]),
    ("negative dt", "version = 1\n[fluid]\ndt = -0.1\n", &["fluid.dt", "-0.1"]),
    ("missing version", "[fluid]\nnx = 64\n", &["bad.toml:1:1", "version", "missing"]),
    ("wrong version", "version = 7\n", &["bad.toml:1:1", "version", "7"]),
    ("bad wind", "version = 1\n[wind]\nvelocity = [inf, 0.0]\n", &["wind.velocity[0]"]),
];

#[test]
fn bad_scenes_exit_3_naming_the_problem_and_write_nothing() {
    let dir = TempDir::new("bad");
    for (what, text, needles) in BAD {
        fs::write(dir.join("bad.toml"), text).unwrap();
        let before = snapshot(dir.path());
        for cmd in ["run", "validate", "compare", "trace"] {
            let mut args = vec![cmd, "bad.toml"];
            if cmd != "validate" {
                args.extend(["--out", "out-here"]);
            }
            let o = fireflake(&args, dir.path());
            assert_fails(&o, 3, needles);
            assert!(stderr(&o).len() < 2000, "{what}: a short message");
            assert_eq!(snapshot(dir.path()), before, "{what}: `{cmd}` leaves the folder as it was");
        }
    }
}

#[test]
fn validate_names_every_problem() {
    let dir = TempDir::new("validate");
    let text = "version = 1\n[fluid]\ndt = -1.0\ncooling = nan\nvorticity = -3.0\n\
                [[fluid.sources]]\nregion = { shape = \"circle\", centre = [0.5, 0.1], radius = -0.1 }\n\
                [emission]\nprobability = 2.0\n[sparks]\nmax_age = -1.0\n[chaos]\nzeta = 0\n";
    fs::write(dir.join("many.toml"), text).unwrap();
    let o = fireflake(&["validate", "many.toml"], dir.path());
    assert_fails(
        &o,
        3,
        &[
            "7 problems",
            "many.toml:3:1: fluid.dt",
            "many.toml:4:1: fluid.cooling",
            "many.toml:5:1: fluid.vorticity",
            "fluid.sources[0].region.radius",
            "emission.probability",
            "sparks.max_age",
            "chaos.zeta",
        ],
    );
    fs::write(dir.join("good.toml"), TINY).unwrap();
    let o = fireflake(&["validate", "good.toml", "campfire"], dir.path());
    assert_ok(&o);
    assert!(stdout(&o).contains("good.toml: ok") && stdout(&o).contains("campfire: ok"), "{}", stdout(&o));
}

#[test]
fn io_problems_exit_4_and_change_nothing() {
    let dir = TempDir::new("io");
    fs::write(dir.join("scene.toml"), TINY).unwrap();
    fs::write(dir.join("a-file"), "not a folder").unwrap();
    let before = snapshot(dir.path());
    let o = fireflake(&["run", "missing.toml", "--out", "o"], dir.path());
    assert_fails(&o, 4, &["missing.toml", "not found"]);
    for out in ["a-file/run", "a-file"] {
        for cmd in ["run", "compare", "trace"] {
            let o = fireflake(&[cmd, "scene.toml", "--out", out], dir.path());
            assert_fails(&o, 4, &[out]);
        }
    }
    assert_eq!(snapshot(dir.path()), before);
}

#[test]
fn usage_errors_exit_2_and_help_lists_exit_codes() {
    let dir = TempDir::new("usage");
    for args in [
        &["run", "--frames", "0"][..],
        &["run", "--color-by", "pink"],
        &["bogus"],
        &["run", "--nope"],
        &["scenes", "--print", "nowhere"],
    ] {
        let o = fireflake(args, dir.path());
        assert_fails(&o, 2, &[]);
    }
    assert!(snapshot(dir.path()).is_empty());
    for args in [
        &["--help"][..],
        &["run", "--help"],
        &["compare", "--help"],
        &["trace", "--help"],
        &["validate", "--help"],
    ] {
        let o = fireflake(args, dir.path());
        assert_ok(&o);
        let text = stdout(&o);
        assert!(
            text.contains("Exit codes") && text.contains("diverged") && text.contains("3"),
            "{args:?}:\n{text}"
        );
    }
}

#[test]
fn output_folders_with_other_files_are_refused_unless_forced() {
    let dir = TempDir::new("folders");
    fs::write(dir.join("tiny.toml"), TINY).unwrap();
    let out = dir.join("o");
    fs::create_dir_all(&out).unwrap();
    fs::write(out.join("notes.txt"), "mine").unwrap();
    let before = snapshot(&out);
    let o = fireflake(&["run", "tiny.toml", "--frames", "3", "--out", "o"], dir.path());
    assert_fails(&o, 4, &["notes.txt", "--force"]);
    assert_eq!(snapshot(&out), before);

    let o = fireflake(&["run", "tiny.toml", "--frames", "3", "--out", "o", "--force", "-q"], dir.path());
    assert_ok(&o);
    assert_eq!(fs::read_to_string(out.join("notes.txt")).unwrap(), "mine");
    assert!(out.join("frames/frame_00003.png").is_file());

    // An earlier run: refused without --force; --force replaces it (fewer frames: the
    // earlier run's extra frames go) and still leaves the foreign file alone.
    let o = fireflake(&["run", "tiny.toml", "--frames", "2", "--out", "o"], dir.path());
    assert_fails(&o, 4, &["--force"]);
    let o = fireflake(&["run", "tiny.toml", "--frames", "2", "--out", "o", "--force", "-q"], dir.path());
    assert_ok(&o);
    assert!(out.join("frames/frame_00002.png").is_file());
    assert!(!out.join("frames/frame_00003.png").exists());
    assert_eq!(fs::read_to_string(out.join("notes.txt")).unwrap(), "mine");

    // A foreign file where an output goes is never overwritten, even with --force.
    let clash = dir.join("clash");
    fs::create_dir_all(clash.join("frames")).unwrap();
    fs::write(clash.join("frames/frame_00001.png"), "not a frame").unwrap();
    let before = snapshot(&clash);
    let o = fireflake(&["run", "tiny.toml", "--frames", "2", "--out", "clash", "--force"], dir.path());
    assert_fails(&o, 4, &["frame_00001.png"]);
    assert_eq!(snapshot(&clash), before);

    // The default folder (out/NAME) is reused when it holds only an earlier run.
    for _ in 0..2 {
        assert_ok(&fireflake(&["run", "tiny.toml", "--frames", "2", "-q"], dir.path()));
    }
    assert!(dir.join("out/tiny/frames/frame_00002.png").is_file());
    fs::write(dir.join("out/tiny/keep.txt"), "x").unwrap();
    assert_fails(&fireflake(&["run", "tiny.toml", "--frames", "2"], dir.path()), 4, &["keep.txt"]);
}

fn run_files(dir: &TempDir, name: &str, extra: &[&str]) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut args = vec!["run", "tiny.toml", "--frames", "20", "--export", "particles", "--out", name, "-q"];
    args.extend(extra);
    assert_ok(&fireflake(&args, dir.path()));
    snapshot(&dir.join(name))
        .into_iter()
        .filter(|(p, _)| {
            let p = p.to_string_lossy();
            p.ends_with(".csv") || p.ends_with(".png") || p.ends_with(".ply")
        })
        .collect()
}

#[test]
fn same_seed_same_bytes_at_any_thread_count() {
    let dir = TempDir::new("determinism");
    fs::write(dir.join("tiny.toml"), TINY).unwrap();
    let a = run_files(&dir, "a", &["--threads", "2"]);
    let b = run_files(&dir, "b", &["--threads", "2"]);
    let c = run_files(&dir, "c", &["--threads", "1"]);
    assert_eq!(a.len(), 60);
    let csv_a: Vec<_> = a.iter().filter(|(p, _)| p.to_string_lossy().ends_with(".csv")).collect();
    let csv_b: Vec<_> = b.iter().filter(|(p, _)| p.to_string_lossy().ends_with(".csv")).collect();
    assert_eq!(csv_a, csv_b, "two runs, same CSV bytes");
    assert!(a == c, "--threads 1 and 2 give the same CSV, PLY and PNG bytes");
    assert!(read_csv(&dir.join("a/particles/frame_00020.csv")).len() > 5);
    let d = run_files(&dir, "d", &["--seed", "99"]);
    assert_ne!(a, d, "another seed, other sparks");
}

#[test]
fn built_in_scenes_print_and_parse_back() {
    let dir = TempDir::new("scenes");
    let o = fireflake(&["scenes"], dir.path());
    assert_ok(&o);
    for b in fireflake::scenes::BUILTINS {
        assert!(stdout(&o).contains(b.name));
        let o = fireflake(&["scenes", "--print", b.name], dir.path());
        assert_ok(&o);
        let text = stdout(&o);
        let back = fireflake::scene_file::parse(&text).unwrap_or_else(|e| panic!("{}: {e:?}", b.name));
        assert_eq!(back, (b.build)(), "{} round-trips", b.name);
        let file = dir.join(&format!("{}.toml", b.name));
        fs::write(&file, &text).unwrap();
        assert_ok(&fireflake(&["validate", file.to_str().unwrap()], dir.path()));
    }
    assert!(fireflake::scenes::builtin("torch-in-crosswind").unwrap().wind.is_some());
    assert_eq!(fireflake::scenes::builtin("rising-flame").unwrap(), ff_sim::Scene::default());
}

#[test]
fn compare_writes_side_by_side_frames_and_a_metrics_table() {
    let dir = TempDir::new("compare");
    fs::write(dir.join("tiny.toml"), TINY).unwrap();
    let o = fireflake(&["compare", "tiny.toml", "--frames", "15", "--out", "c"], dir.path());
    assert_ok(&o);
    let table = stdout(&o);
    for m in [
        "cool_spread",
        "cool_fraction",
        "speed_spread",
        "reversals_per_rise",
        "dispersed_fraction",
        "dispersed_cool_fraction",
        "coverage",
    ] {
        assert!(table.contains(m), "{table}");
    }
    assert_eq!(fs::read_to_string(dir.join("c/metrics.md")).unwrap().trim(), table.trim());
    let row = |name: &str| table.lines().find(|l| l.starts_with(&format!("| {name} |"))).unwrap().to_owned();
    assert!(row("cool_spread").contains("| paper > kim2017 |"), "{table}");
    assert!(row("cool_fraction").ends_with("| none (information only) | - |"), "{table}");
    let img = decode(&dir.join("c/frames/frame_00015.png"));
    assert_eq!(img.dimensions(), (96, 48), "paper | kim2017");
    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.join("c/compare.json")).unwrap()).unwrap();
    assert_eq!(json["completed"], true);
    assert_eq!(json["frames"]["paper"].as_array().unwrap().len(), 15);
    assert_eq!(json["frames"]["kim2017"].as_array().unwrap().len(), 15);
    assert_eq!(json["metrics"]["kim2017"]["dispersed_fraction"], 0.0);
    for m in ["paper", "kim2017"] {
        assert!(json["metrics"][m]["cool_spread"].is_f64(), "{m}: compare.json has the cool spread");
    }
}

#[test]
fn trace_follows_one_spark() {
    let dir = TempDir::new("trace");
    fs::write(dir.join("tiny.toml"), TINY).unwrap();
    for m in ["paper", "kim2017"] {
        let out = format!("t-{m}");
        let o = fireflake(
            &["trace", "tiny.toml", "--method", m, "--warmup", "15", "--steps", "40", "--out", &out],
            dir.path(),
        );
        assert_ok(&o);
        let csv = fs::read_to_string(dir.join(&format!("{out}/trace.csv"))).unwrap();
        let mut lines = csv.lines();
        assert_eq!(lines.next(), Some("step,x,y,vx,vy"));
        let rows: Vec<Vec<f32>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
        assert!(rows.len() >= 3, "{m}: {} rows", rows.len());
        assert!(rows.iter().enumerate().all(|(k, r)| r[0] as usize == k));
        assert!(rows.last().unwrap()[2] > rows[0][2], "{m}: the spark rises");
        let img = decode(&dir.join(&format!("{out}/trace.png")));
        assert!(img.width() > 96 && img.height() > 96);
    }
}

#[test]
fn gif_preview_and_no_render() {
    let dir = TempDir::new("gif");
    fs::write(dir.join("tiny.toml"), TINY).unwrap();
    assert_ok(&fireflake(&["run", "tiny.toml", "--gif", "--out", "g", "-q"], dir.path()));
    let gif = fs::read(dir.join("g/preview.gif")).unwrap();
    assert!(gif.starts_with(b"GIF89a"));
    assert_eq!(fs::read_dir(dir.join("g/frames")).unwrap().count(), 12, "the scene's own frame count");
    assert_ok(&fireflake(
        &["run", "tiny.toml", "--no-render", "--export", "fields", "--out", "n", "-q"],
        dir.path(),
    ));
    assert!(!dir.join("n/frames").exists());
    assert!(dir.join("n/fields/frame_00012_T.npy").is_file());
}

#[test]
fn the_scene_docs_examples_are_the_built_in_scenes() {
    let md = fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/scenes.md")).unwrap();
    let blocks: Vec<&str> = md.split("```toml\n").skip(1).map(|b| b.split("```").next().unwrap()).collect();
    assert_eq!(blocks.len(), 4);
    for b in blocks {
        let doc = fireflake::scene_file::parse(b).unwrap_or_else(|e| panic!("{e:?}\n{b}"));
        assert_eq!(
            Some(&doc),
            fireflake::scenes::builtin(&doc.name).as_ref(),
            "docs/scenes.md shows `{}` as it is",
            doc.name
        );
    }
}
