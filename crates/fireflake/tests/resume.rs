//! Checkpoints, `run --resume` and Ctrl-C, end to end through the binary: a resumed run
//! writes the same bytes as a straight one, an interrupted run leaves whole frames and a
//! valid run.json, and bad resumes are refused with the right exit code.

use std::fs;
use std::path::Path;
use std::process::{Command, Stdio};

mod common;
use common::{TempDir, assert_ok, fireflake, run_json, stderr};
use std::time::{Duration, Instant};

fn frame_count(dir: &Path) -> usize {
    fs::read_dir(dir.join("frames")).map_or(0, |d| {
        d.filter_map(Result::ok).filter(|e| e.file_name().to_string_lossy().ends_with(".png")).count()
    })
}

/// Every frame and export file of frames `1..=n` is byte-identical in `a` and `b`, and so
/// are the USD stage and its manifest.
#[track_caller]
fn assert_same_frames(a: &Path, b: &Path, n: usize) {
    let whole_run = ["sparks.usda".to_owned(), "usd/manifest.usda".to_owned()];
    for k in 1..=n {
        let frame = [
            format!("frames/frame_{k:05}.png"),
            format!("frames/frame_{k:05}.exr"),
            format!("particles/frame_{k:05}.csv"),
            format!("particles/frame_{k:05}.ply"),
            format!("usd/frame.{k:05}.usda"),
            format!("fields/frame_{k:05}.vdb"),
        ];
        let once = if k == n { &whole_run[..] } else { &[] };
        for rel in frame.iter().chain(once) {
            let x = fs::read(a.join(rel)).unwrap_or_else(|e| panic!("{rel} in {}: {e}", a.display()));
            let y = fs::read(b.join(rel)).unwrap_or_else(|e| panic!("{rel} in {}: {e}", b.display()));
            assert!(x == y, "{rel} differs between the straight and the resumed run");
        }
    }
}

const SCENE: &[&str] = &["campfire", "--size", "48", "--export", "particles,usd,vdb,exr"];

/// Starts `fireflake args` in `t`, sends it SIGINT once `file` exists, and waits for it.
#[cfg(unix)]
fn interrupt_once_written(t: &TempDir, args: &[&str], file: &str) -> std::process::Output {
    let child = Command::new(env!("CARGO_BIN_EXE_fireflake"))
        .args(args)
        .current_dir(t.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts");
    let deadline = Instant::now() + Duration::from_secs(120);
    while !t.join(file).exists() {
        assert!(Instant::now() < deadline, "`{file}` was not written within 120 s");
        std::thread::sleep(Duration::from_millis(20));
    }
    let kill = Command::new("kill").args(["-INT", &child.id().to_string()]).status().expect("kill runs");
    assert!(kill.success());
    child.wait_with_output().expect("the process ends")
}

#[test]
fn k_frames_restart_then_the_rest_equals_a_straight_run() {
    let t = TempDir::new("split");
    let (n, k) = (30usize, 13usize);
    let mut straight = vec!["run"];
    straight.extend_from_slice(SCENE);
    let n_s = n.to_string();
    let k_s = k.to_string();
    straight.extend_from_slice(&["--frames", &n_s, "--out", "straight", "--quiet"]);
    assert_ok(&fireflake(&straight, t.path()));

    // K frames with a checkpoint every 5 (so the latest is at K, the last frame), then
    // the rest from the checkpoint.
    let mut first = vec!["run"];
    first.extend_from_slice(SCENE);
    first.extend_from_slice(&["--frames", &k_s, "--checkpoint-every", "5", "--out", "split", "--quiet"]);
    assert_ok(&fireflake(&first, t.path()));
    let j = run_json(&t.join("split"));
    assert_eq!(j["completed"], true);
    assert_eq!(j["checkpoint"]["frame"], k);
    assert!(t.join("split/checkpoint.ffc").is_file());

    let resumed = fireflake(&["run", "--resume", "split", "--frames", &n_s, "--quiet"], t.path());
    assert_ok(&resumed);
    assert_same_frames(&t.join("straight"), &t.join("split"), n);
    let j = run_json(&t.join("split"));
    assert_eq!(j["completed"], true);
    assert_eq!(j["resumed_from"], k);
    assert_eq!(j["frames_done"], n);
    assert_eq!(j["frames"].as_array().map(Vec::len), Some(n), "run.json lists every frame of the run");
    let straight_json = run_json(&t.join("straight"));
    assert_eq!(j["totals"], straight_json["totals"], "emitted, removed and live counts agree");
    assert_eq!(j["metrics"], straight_json["metrics"], "the run's metrics agree");
}

#[test]
fn resume_from_a_mid_run_checkpoint_rewrites_the_later_frames_identically() {
    // A run that wrote frames past its last checkpoint (as after a crash): resuming
    // goes back to the checkpoint and rewrites those frames with the same bytes.
    let t = TempDir::new("mid");
    let mut full = vec!["run"];
    full.extend_from_slice(SCENE);
    full.extend_from_slice(&["--frames", "22", "--checkpoint-every", "8", "--out", "a", "--quiet"]);
    assert_ok(&fireflake(&full, t.path()));
    // The run's last checkpoint is at frame 22; put back the one of frame 16 by running
    // 16 frames elsewhere and copying its checkpoint over.
    let mut part = vec!["run"];
    part.extend_from_slice(SCENE);
    part.extend_from_slice(&["--frames", "16", "--checkpoint-every", "8", "--out", "b", "--quiet"]);
    assert_ok(&fireflake(&part, t.path()));
    let before = fs::read(t.join("a/frames/frame_00020.png")).unwrap();
    fs::copy(t.join("b/checkpoint.ffc"), t.join("a/checkpoint.ffc")).unwrap();
    let o = fireflake(&["run", "--resume", "a", "--frames", "22", "--quiet"], t.path());
    assert_ok(&o);
    assert_eq!(fs::read(t.join("a/frames/frame_00020.png")).unwrap(), before);
    assert_eq!(run_json(&t.join("a"))["resumed_from"], 16);
}

#[cfg(unix)]
#[test]
fn ctrl_c_stops_after_a_whole_frame_and_resume_finishes_the_run() {
    let t = TempDir::new("sigint");
    let mut args = vec!["run"];
    args.extend_from_slice(SCENE);
    args.extend_from_slice(&["--frames", "1000000", "--checkpoint-every", "50", "--out", "run", "--quiet"]);
    let out = interrupt_once_written(&t, &args, "run/frames/frame_00012.png");
    assert_eq!(out.status.code(), Some(130), "stderr:\n{}", stderr(&out));
    assert!(stderr(&out).contains("--resume"), "the message says how to continue: {}", stderr(&out));
    assert!(
        !stderr(&out).contains("stopping after this frame"),
        "--quiet silences the notice: {}",
        stderr(&out)
    );

    let dir = t.join("run");
    let j = run_json(&dir);
    assert_eq!(j["completed"], false);
    assert_eq!(j["interrupted"], true);
    let done = j["frames_done"].as_u64().unwrap() as usize;
    assert!((12..1_000_000).contains(&done));
    assert_eq!(j["checkpoint"]["frame"], done, "the interrupt writes a checkpoint of the last frame");
    assert_eq!(frame_count(&dir), done, "one whole PNG per frame done, no partial frame");
    for k in 1..=done {
        let img = image::open(dir.join(format!("frames/frame_{k:05}.png")))
            .unwrap_or_else(|e| panic!("frame {k} does not decode: {e}"));
        assert_eq!((img.width(), img.height()), (48, 32), "campfire at 48 cells across is 48 x 32");
    }
    let leftovers: Vec<_> = fs::read_dir(dir.join("frames"))
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().contains("tmp"))
        .collect();
    assert!(leftovers.is_empty(), "no temporary files left: {leftovers:?}");

    // Resume a few frames further and compare with a straight run of that length.
    let n = done + 6;
    let n_s = n.to_string();
    assert_ok(&fireflake(&["run", "--resume", "run", "--frames", &n_s, "--quiet"], t.path()));
    let mut straight = vec!["run"];
    straight.extend_from_slice(SCENE);
    straight.extend_from_slice(&["--frames", &n_s, "--out", "straight", "--quiet"]);
    assert_ok(&fireflake(&straight, t.path()));
    assert_same_frames(&t.join("straight"), &dir, n);
    assert_eq!(run_json(&dir)["completed"], true);
}

#[cfg(unix)]
#[test]
fn ctrl_c_stops_compare_after_a_whole_frame_with_its_results_so_far() {
    let t = TempDir::new("sigint-compare");
    let args = ["compare", "campfire", "--size", "48", "--frames", "1000000", "--out", "cmp", "--quiet"];
    let out = interrupt_once_written(&t, &args, "cmp/frames/frame_00006.png");
    assert_eq!(out.status.code(), Some(130), "stderr:\n{}", stderr(&out));
    assert!(stderr(&out).contains("interrupted after frame"), "{}", stderr(&out));
    assert!(
        !stderr(&out).contains("stopping after this frame"),
        "--quiet silences the notice: {}",
        stderr(&out)
    );

    let dir = t.join("cmp");
    let j: serde_json::Value =
        serde_json::from_slice(&fs::read(dir.join("compare.json")).expect("compare.json exists")).unwrap();
    assert_eq!(j["completed"], false);
    assert_eq!(j["interrupted"], true);
    let done = j["frames_done"].as_u64().unwrap() as usize;
    assert!((6..1_000_000).contains(&done), "{done}");
    assert_eq!(j["frames"]["paper"].as_array().unwrap().len(), done);
    assert_eq!(j["frames"]["kim2017"].as_array().unwrap().len(), done);
    assert_eq!(frame_count(&dir), done, "one whole PNG per frame done");
    for k in [1, done] {
        image::open(dir.join(format!("frames/frame_{k:05}.png")))
            .unwrap_or_else(|e| panic!("frame {k}: {e}"));
    }
    assert!(fs::read_to_string(dir.join("metrics.md")).unwrap().contains(&format!("{done} frames")));
}

/// run.json exists from the start, rewritten whole after each checkpoint: a run killed
/// with SIGKILL (no chance to write anything) leaves one that says it is incomplete and
/// names a checkpoint that is there, and `--resume` from it finishes the run.
#[cfg(unix)]
#[test]
fn a_killed_run_leaves_run_json_naming_the_checkpoint_to_resume_from() {
    let t = TempDir::new("sigkill");
    let dir = t.join("run");
    let mut args = vec!["run"];
    args.extend_from_slice(SCENE);
    args.extend_from_slice(&["--frames", "1000000", "--checkpoint-every", "4", "--out", "run", "--quiet"]);
    let mut child = Command::new(env!("CARGO_BIN_EXE_fireflake"))
        .args(&args)
        .current_dir(t.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the binary starts");
    // From the start: incomplete, no checkpoint yet (or already one).
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut first = None;
    let mut seen_checkpoints = 0;
    loop {
        assert!(Instant::now() < deadline, "run.json did not name two checkpoints within 120 s");
        // A reader never sees half a run.json: it is renamed into place whole.
        if let Ok(bytes) = fs::read(dir.join("run.json")) {
            let j: serde_json::Value = serde_json::from_slice(&bytes).expect("run.json is always whole JSON");
            assert_eq!(j["completed"], false, "{j}");
            first.get_or_insert_with(|| j.clone());
            if let Some(f) = j["resume_from"]["frame"].as_u64() {
                seen_checkpoints = seen_checkpoints.max(f / 4);
            }
        }
        if seen_checkpoints >= 2 {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().expect("SIGKILL is sent");
    child.wait().unwrap();
    let first = first.unwrap();
    assert_eq!(first["frames_requested"], 1_000_000);

    let j = run_json(&dir);
    assert_eq!(j["completed"], false);
    assert_eq!(j["interrupted"], false);
    assert!(j["diverged"].is_null());
    let from = &j["resume_from"];
    let checkpoint = from["checkpoint"].as_str().expect("resume_from names a checkpoint");
    assert!(dir.join(checkpoint).is_file(), "`{checkpoint}` is there");
    let k = from["frame"].as_u64().unwrap() as usize;
    assert!(k >= 8 && k.is_multiple_of(4), "{k}");
    assert_eq!(j["checkpoint"]["frame"], k);
    assert_eq!(j["frames_done"], k, "run.json counts the frames of its checkpoint");
    assert_eq!(j["frames"].as_array().map(Vec::len), Some(k));
    assert!(frame_count(&dir) >= k, "every frame it counts is on disk");
    let manifest = fs::read_to_string(dir.join(".fireflake-manifest")).unwrap();
    assert!(manifest.lines().any(|l| l == "run.json"), "run.json is listed in the manifest");

    let n = k + 5;
    let n_s = n.to_string();
    assert_ok(&fireflake(&["run", "--resume", "run", "--frames", &n_s, "--quiet"], t.path()));
    let j = run_json(&dir);
    assert_eq!(j["completed"], true);
    assert_eq!(j["frames_done"], n);
    // The checkpoint on disk may be newer than the run.json that named it (killed between
    // the two); the resume goes on from the checkpoint.
    assert!(j["resumed_from"].as_u64().is_some_and(|r| r as usize >= k), "{}", j["resumed_from"]);
    let mut straight = vec!["run"];
    straight.extend_from_slice(SCENE);
    straight.extend_from_slice(&["--frames", &n_s, "--out", "straight", "--quiet"]);
    assert_ok(&fireflake(&straight, t.path()));
    assert_same_frames(&t.join("straight"), &dir, n);
}

#[test]
fn bad_resumes_are_refused_with_the_reason() {
    let t = TempDir::new("bad");
    fs::create_dir_all(t.join("empty")).unwrap();
    let o = fireflake(&["run", "--resume", "empty"], t.path());
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(stderr(&o).contains("holds no checkpoint"), "{}", stderr(&o));

    let mut args = vec!["run"];
    args.extend_from_slice(SCENE);
    args.extend_from_slice(&["--frames", "6", "--checkpoint-every", "3", "--out", "r", "--quiet"]);
    assert_ok(&fireflake(&args, t.path()));

    // Fewer frames than the checkpoint holds: a usage error.
    let o = fireflake(&["run", "--resume", "r", "--frames", "4"], t.path());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("at frame 6"), "{}", stderr(&o));
    // Scene options with --resume: the scene comes from the checkpoint.
    let o = fireflake(&["run", "--resume", "r", "--seed", "5"], t.path());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));

    // A damaged checkpoint is named, and nothing in the folder changes.
    let path = t.join("r/checkpoint.ffc");
    let mut bytes = fs::read(&path).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x55;
    fs::write(&path, &bytes).unwrap();
    let frame = fs::read(t.join("r/frames/frame_00006.png")).unwrap();
    let o = fireflake(&["run", "--resume", "r", "--frames", "9"], t.path());
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(stderr(&o).contains("damaged"), "{}", stderr(&o));
    assert_eq!(fs::read(t.join("r/frames/frame_00006.png")).unwrap(), frame);
    assert!(!t.join("r/frames/frame_00007.png").exists());

    // A checkpoint of an earlier format (format 1 hashed the scene's Debug text): "made by
    // another version", exit 4, nothing changed.
    let mut old = bytes.clone();
    old[mid] ^= 0x55; // undamaged again
    old[8..12].copy_from_slice(&1u32.to_le_bytes());
    fs::write(&path, &old).unwrap();
    let o = fireflake(&["run", "--resume", "r", "--frames", "9"], t.path());
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(stderr(&o).contains("made by another version of fireflake"), "{}", stderr(&o));
    assert_eq!(fs::read(t.join("r/frames/frame_00006.png")).unwrap(), frame);
    assert!(!t.join("r/frames/frame_00007.png").exists());
}
