//! `fireflake wedge` end to end through the binary: the local engine, `--index`, its
//! idempotence and resume, `collect`, the Slurm script, and bad input refused before
//! anything starts. (A real Slurm runs the same wedge in `.ci/slurm-test.sh`.)

use std::fs;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{TempDir, assert_ok, files, fireflake, run_json, stderr, stdout};

/// Four short runs: two values of `chaos.phi` times two seeds on a small grid.
const SPEC: &str = r#"version = 1
scene = "rising-flame"
frames = 6
size = 32
export = ["particles"]
seeds = [3, 4]
[axes]
"chaos.phi" = [0.0, 0.5]
[slurm]
partition = "debug"
mem = "500M"
time = "00:10:00"
"#;

fn write_spec(t: &TempDir, name: &str, text: &str) -> String {
    fs::write(t.join(name), text).unwrap();
    name.to_owned()
}

#[test]
fn the_example_prints_and_parses_as_six_runs() {
    let t = TempDir::new("wedge-example");
    let o = fireflake(&["wedge", "--print-example"], t.path());
    assert_ok(&o);
    let spec = stdout(&o);
    assert!(spec.contains("\"chaos.phi\" = [0.0, 0.25, 0.5]") && spec.contains("seeds = [1, 2]"), "{spec}");
    write_spec(&t, "example.toml", &spec);
    // Out of range: the message says how many runs there are.
    let o = fireflake(&["wedge", "example.toml", "--out", "w", "--index", "6"], t.path());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("holds 6 runs (0..=5)"), "{}", stderr(&o));
    assert!(!t.join("w").exists(), "nothing written");
}

#[test]
fn a_local_wedge_runs_every_run_collects_and_is_idempotent() {
    let t = TempDir::new("wedge-local");
    write_spec(&t, "w.toml", SPEC);
    let o = fireflake(&["wedge", "w.toml", "--out", "out", "--jobs", "2"], t.path());
    assert_ok(&o);
    for (i, (phi, seed)) in [(0.0, 3), (0.0, 4), (0.5, 3), (0.5, 4)].into_iter().enumerate() {
        let r = t.join(&format!("out/runs/{i:04}"));
        let j = run_json(&r);
        assert_eq!(j["completed"], true, "run {i}");
        assert_eq!(j["seed"], seed);
        assert_eq!(j["scene"]["chaos"]["phi"], phi);
        assert_eq!(j["scene"]["fluid"]["nx"], 32);
        assert!(r.join("frames/frame_00006.png").is_file() && r.join("particles/frame_00006.csv").is_file());
        let scene = fs::read_to_string(r.join("scene.toml")).unwrap();
        assert!(scene.contains(&format!("seed = {seed}")), "{scene}");
        assert!(t.join(&format!("out/logs/{i:04}.log")).is_file());
    }
    let csv = fs::read_to_string(t.join("out/wedge.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(lines[0].starts_with("index,chaos.phi,seed,status,frames_done,wall_s,cool_spread"), "{csv}");
    assert_eq!(lines.len(), 5, "{csv}");
    assert!(lines[3].starts_with("2,0.5,3,done,6,"), "{csv}");
    assert!(fs::read_to_string(t.join("out/wedge.md")).unwrap().contains("| 0003 | 0.5 | 4 | done | 6/6 |"));
    let wj: serde_json::Value = serde_json::from_slice(&fs::read(t.join("out/wedge.json")).unwrap()).unwrap();
    assert_eq!(wj["runs"][1]["values"]["chaos.phi"], "0.0");
    assert!(wj["runs"][1]["metrics"]["coverage"].is_number());
    let contact = image::open(t.join("out/contact.png")).unwrap();
    // 2 x 2 thumbnails, each 32-pixel frame drawn 64 pixels wide (room for its label).
    assert_eq!(contact.width(), 4 + 2 * (64 + 4));
    assert!(t.join("out/plots/cool_spread-vs-chaos-phi.png").is_file());
    assert!(t.join("out/plots/reversals_per_rise-vs-chaos-phi.png").is_file());

    // Again: every run is done, none runs again (run.json, with its timings, stays).
    let before = fs::read(t.join("out/runs/0002/run.json")).unwrap();
    let o = fireflake(&["wedge", "w.toml", "--out", "out"], t.path());
    assert_ok(&o);
    assert!(stderr(&o).contains("4 of 4 runs are done already"), "{}", stderr(&o));
    assert_eq!(fs::read(t.join("out/runs/0002/run.json")).unwrap(), before);
    let o = fireflake(&["wedge", "w.toml", "--out", "out", "--index", "2"], t.path());
    assert_ok(&o);
    assert!(stderr(&o).contains("run 2 (chaos.phi = 0.5, seed = 3) is done already"), "{}", stderr(&o));

    // `--index` alone writes the same bytes as the local engine's child did.
    let o = fireflake(&["wedge", "w.toml", "--out", "solo", "--index", "1", "--threads", "1"], t.path());
    assert_ok(&o);
    let (a, b) = (t.join("out/runs/0001"), t.join("solo/runs/0001"));
    assert_eq!(files(&a), files(&b));
    for f in files(&a).iter().filter(|f| f.as_str() != "run.json") {
        assert_eq!(fs::read(a.join(f)).unwrap(), fs::read(b.join(f)).unwrap(), "{f}");
    }
    // collect alone rewrites the tables from the folders.
    fs::remove_file(t.join("out/wedge.csv")).unwrap();
    let o = fireflake(&["wedge", "collect", "out"], t.path());
    assert_ok(&o);
    assert_eq!(fs::read_to_string(t.join("out/wedge.csv")).unwrap().lines().count(), 5);
    let o = fireflake(&["wedge", "collect", "."], t.path());
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(stderr(&o).contains("no plan.json"), "{}", stderr(&o));
}

#[test]
fn a_failing_run_is_named_and_the_others_finish() {
    let t = TempDir::new("wedge-fail");
    write_spec(&t, "w.toml", SPEC);
    // Something in the way of run 1's frames: that run is refused (exit 4), the wedge
    // exits 6 naming it, and the other runs are done.
    fs::create_dir_all(t.join("out/runs/0001")).unwrap();
    fs::write(t.join("out/runs/0001/frames"), b"mine").unwrap();
    let o = fireflake(&["wedge", "w.toml", "--out", "out"], t.path());
    assert_eq!(o.status.code(), Some(6), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("1 of 4 runs failed") && stderr(&o).contains("run 0001: exit 4"),
        "{}",
        stderr(&o)
    );
    assert_eq!(fs::read(t.join("out/runs/0001/frames")).unwrap(), b"mine", "never touched");
    let csv = fs::read_to_string(t.join("out/wedge.csv")).unwrap();
    assert!(csv.contains("\n1,0.0,4,missing,") && csv.contains("\n3,0.5,4,done,"), "{csv}");
    let log = fs::read_to_string(t.join("out/logs/0001.log")).unwrap();
    assert!(log.contains("in the way"), "{log}");
}

#[test]
fn a_folder_of_another_scene_is_refused_before_anything_starts() {
    let t = TempDir::new("wedge-other");
    write_spec(&t, "w.toml", SPEC);
    fs::create_dir_all(t.join("out/runs/0003")).unwrap();
    fs::write(t.join("out/runs/0003/scene.toml"), "version = 1\n").unwrap();
    let o = fireflake(&["wedge", "w.toml", "--out", "out"], t.path());
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(stderr(&o).contains("runs/0003") && stderr(&o).contains("another scene"), "{}", stderr(&o));
    assert!(!t.join("out/runs/0000").exists() && !t.join("out/plan.json").exists(), "nothing started");
}

#[test]
fn bad_specs_are_refused_naming_the_key_and_nothing_starts() {
    let t = TempDir::new("wedge-bad");
    for (text, code, needles) in [
        ("version = 1\nseeds = [1]\nframez = 3\n", 3, &["framez"][..]),
        ("version = 1\n[axes]\n\"chaos.phii\" = [0.1]\n", 3, &["chaos.phii", "unknown field"][..]),
        ("version = 1\n[axes]\n\"chaos.phi\" = []\n", 3, &["chaos.phi", "no values"][..]),
        (
            "version = 1\nseeds = [1, 2]\n[axes]\n\"chaos.phi\" = [0.5, -1.0]\n",
            3,
            &[
                "run 2 (chaos.phi = -1.0, seed = 1): chaos.phi",
                "run 3 (chaos.phi = -1.0, seed = 2): chaos.phi",
            ][..],
        ),
        (
            "version = 1\nseeds = { from = 1, to = 101 }\n[axes]\n\"chaos.phi\" = { from = 0.0, to = 1.0, steps = 100 }\n",
            3,
            &["10100 runs", "at most 10000"][..],
        ),
        ("version = 1\nseeds = [1]\nexport = [\"exr\"]\nno_render = true\n", 3, &["exr"][..]),
    ] {
        write_spec(&t, "bad.toml", text);
        let o = fireflake(&["wedge", "bad.toml", "--out", "out"], t.path());
        assert_eq!(o.status.code(), Some(code), "{text}: {}", stderr(&o));
        for n in needles {
            assert!(stderr(&o).contains(n), "{text}: `{n}` not in {}", stderr(&o));
        }
        assert!(!stderr(&o).contains("panicked"));
        assert!(!t.join("out").exists(), "{text}: nothing written");
    }
    let o = fireflake(&["wedge", "missing.toml", "--out", "out"], t.path());
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    let o = fireflake(&["wedge", "bad.toml", "--out", "out", "--submit"], t.path());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn slurm_writes_the_array_script_and_needs_sbatch_to_submit() {
    let t = TempDir::new("wedge-slurm");
    write_spec(&t, "w.toml", SPEC);
    // No sbatch on PATH: a clear error, exit 4, nothing written.
    let o = Command::new(env!("CARGO_BIN_EXE_fireflake"))
        .args(["wedge", "w.toml", "--out", "out", "--engine", "slurm", "--submit"])
        .current_dir(t.path())
        .env("PATH", t.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(stderr(&o).contains("sbatch") && stderr(&o).contains("not on PATH"), "{}", stderr(&o));
    assert!(!t.join("out").exists(), "nothing written");
    // Without --submit: the script, nothing run.
    let o = fireflake(&["wedge", "w.toml", "--out", "out", "--engine", "slurm", "--jobs", "3"], t.path());
    assert_ok(&o);
    let script = fs::read_to_string(t.join("out/wedge.sbatch")).unwrap();
    let dir = fs::canonicalize(t.join("out")).unwrap();
    let spec = fs::canonicalize(t.join("w.toml")).unwrap();
    for line in [
        "#SBATCH --array=0-3%3".to_owned(),
        "#SBATCH --cpus-per-task=1".to_owned(),
        "#SBATCH --mem=500M".to_owned(),
        "#SBATCH --time=00:10:00".to_owned(),
        "#SBATCH --partition=debug".to_owned(),
        format!("#SBATCH --output={}/logs/slurm-%A_%a.log", dir.display()),
        format!(
            "exec '{}' '--threads' '1' 'wedge' '{}' '--out' '{}' '--index' \"$SLURM_ARRAY_TASK_ID\"",
            fs::canonicalize(env!("CARGO_BIN_EXE_fireflake")).unwrap().display(),
            spec.display(),
            dir.display()
        ),
    ] {
        assert!(script.lines().any(|l| l == line), "`{line}` not in:\n{script}");
    }
    assert!(!t.join("out/runs").exists(), "nothing ran");
    // --threads sets each run's threads and the tasks' CPUs.
    let o = fireflake(&["--threads", "2", "wedge", "w.toml", "--out", "out2", "--engine", "slurm"], t.path());
    assert_ok(&o);
    let s2 = fs::read_to_string(t.join("out2/wedge.sbatch")).unwrap();
    assert!(s2.contains("#SBATCH --cpus-per-task=2\n") && s2.contains("'--threads' '2'"), "{s2}");
    assert!(s2.contains("#SBATCH --array=0-3\n"), "no limit without --jobs: {s2}");
    assert!(t.join("out/plan.json").is_file());
    // The task line, run as a task would run it, is run 3.
    let o = Command::new("bash")
        .arg("out/wedge.sbatch")
        .env("SLURM_ARRAY_TASK_ID", "3")
        .current_dir(t.path())
        .output()
        .unwrap();
    assert_ok(&o);
    assert_eq!(run_json(&t.join("out/runs/0003"))["seed"], 4);
}

/// A run stopped by SIGINT resumes from its checkpoint when the wedge runs again, and
/// ends with the bytes of a run that never stopped.
#[cfg(unix)]
#[test]
fn an_interrupted_run_resumes_to_the_same_bytes() {
    let t = TempDir::new("wedge-resume");
    let spec = "version = 1\nframes = 40\nsize = 48\ncheckpoint_every = 5\nseeds = [7]\n";
    write_spec(&t, "w.toml", spec);
    let child = Command::new(env!("CARGO_BIN_EXE_fireflake"))
        .args(["wedge", "w.toml", "--out", "a", "--index", "0", "--quiet"])
        .current_dir(t.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    while !t.join("a/runs/0000/frames/frame_00003.png").exists() {
        assert!(Instant::now() < deadline, "no frame 3 within 120 s");
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", stderr(&out));
    let j = run_json(&t.join("a/runs/0000"));
    assert_eq!((j["completed"].as_bool(), j["interrupted"].as_bool()), (Some(false), Some(true)));
    let stopped_at = j["frames_done"].as_u64().unwrap();
    assert!(stopped_at < 40);
    let o = fireflake(&["wedge", "w.toml", "--out", "a", "--index", "0"], t.path());
    assert_ok(&o);
    assert!(stderr(&o).contains("resumes from its checkpoint"), "{}", stderr(&o));
    assert_eq!(run_json(&t.join("a/runs/0000"))["resumed_from"], stopped_at);
    let o = fireflake(&["wedge", "w.toml", "--out", "b"], t.path());
    assert_ok(&o);
    let (a, b) = (t.join("a/runs/0000"), t.join("b/runs/0000"));
    for k in 1..=40 {
        let f = format!("frames/frame_{k:05}.png");
        assert_eq!(fs::read(a.join(&f)).unwrap(), fs::read(b.join(&f)).unwrap(), "{f}");
    }
    assert_eq!(fs::read(a.join("scene.toml")).unwrap(), fs::read(b.join("scene.toml")).unwrap());
}

#[test]
fn a_base_scene_file_is_found_beside_the_spec() {
    let t = TempDir::new("wedge-base");
    let o = fireflake(&["scenes", "--print", "campfire"], t.path());
    assert_ok(&o);
    fs::create_dir_all(t.join("specs")).unwrap();
    fs::write(t.join("specs/base.toml"), stdout(&o)).unwrap();
    write_spec(
        &t,
        "specs/w.toml",
        "version = 1\nscene = \"base.toml\"\nframes = 2\nsize = 16\nno_render = true\nseeds = [5]\n",
    );
    // Run from another folder: the scene is the spec's neighbour, not the working folder's.
    let o = fireflake(&["wedge", "specs/w.toml", "--out", "out", "--index", "0"], t.path());
    assert_ok(&o);
    let j = run_json(&t.join("out/runs/0000"));
    assert_eq!((j["scene"]["name"].as_str(), j["seed"].as_u64()), (Some("campfire"), Some(5)));
    assert!(j["scene_source"].as_str().unwrap().ends_with("specs/base.toml"), "{}", j["scene_source"]);
    assert!(!t.join("out/runs/0000/frames").exists(), "no_render draws no frames");
    write_spec(&t, "specs/w.toml", "version = 1\nscene = \"nope.toml\"\nseeds = [5]\n");
    let o = fireflake(&["wedge", "specs/w.toml", "--out", "out2"], t.path());
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(stderr(&o).contains("nope.toml") && !t.join("out2").exists(), "{}", stderr(&o));
}

#[test]
fn index_refuses_a_folder_of_another_scene_and_keeps_the_plan() {
    let t = TempDir::new("wedge-index-other");
    write_spec(&t, "w.toml", SPEC);
    let o = fireflake(&["wedge", "w.toml", "--out", "out", "--index", "0"], t.path());
    assert_ok(&o);
    let plan = fs::read(t.join("out/plan.json")).unwrap();
    // The same folder under a spec whose run 0 is another scene: refused, nothing changed.
    write_spec(&t, "w.toml", &SPEC.replace("frames = 6", "frames = 5"));
    let o = fireflake(&["wedge", "w.toml", "--out", "out", "--index", "0"], t.path());
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(stderr(&o).contains("another scene"), "{}", stderr(&o));
    assert_eq!(fs::read(t.join("out/plan.json")).unwrap(), plan);
    assert_eq!(run_json(&t.join("out/runs/0000"))["frames_done"], 6);
}
