//! One run per output folder, end to end with real processes: a second run into a folder
//! another run is writing (with or without `--force`) exits 4 naming the first and
//! touches nothing, and a lock left by a killed run blocks nothing.
#![cfg(unix)]

use std::collections::BTreeSet;
use std::fs;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{TempDir, assert_ok, files, fireflake, run_json, stderr};

const LOCK: &str = ".fireflake-lock";
const MANIFEST: &str = ".fireflake-manifest";

/// `run` of a small scene into `o`: 500 frames take a second or two, long enough for a
/// second run started with it (or once it has written a frame) to find it still going.
fn run_args(frames: usize, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> =
        ["run", "campfire", "--size", "96", "--frames", &frames.to_string(), "--out", "o", "--quiet"]
            .map(str::to_owned)
            .to_vec();
    v.extend(extra.iter().map(|s| (*s).to_owned()));
    v
}

fn spawn(cwd: &Path, args: &[String]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_fireflake"))
        .args(args)
        .current_dir(cwd)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts")
}

/// Waits until `cond` holds, failing after two minutes.
#[track_caller]
fn wait_for(what: &str, mut cond: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(120);
    while !cond() {
        assert!(Instant::now() < deadline, "{what}: not within 120 s");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The files of a finished `run_args(frames)` run: its frames, run.json, the manifest and
/// the lock file, nothing else.
#[track_caller]
fn assert_holds_exactly_a_run_of(dir: &Path, frames: usize) {
    let mut want: BTreeSet<String> = (1..=frames).map(|k| format!("frames/frame_{k:05}.png")).collect();
    want.extend(["run.json", MANIFEST, LOCK].map(str::to_owned));
    let have = files(dir);
    assert!(
        have == want,
        "the folder holds other files than one run of {frames} frames: {:?}",
        have.symmetric_difference(&want).collect::<Vec<_>>()
    );
    let j = run_json(dir);
    assert_eq!(j["completed"], true);
    assert_eq!(j["frames_requested"], frames);
    assert_eq!(j["frames_done"], frames);
    assert_eq!(j["frames"].as_array().map(Vec::len), Some(frames));
    let manifest = fs::read_to_string(dir.join(MANIFEST)).unwrap();
    let listed: BTreeSet<String> =
        manifest.lines().filter(|l| !l.starts_with('#')).map(str::to_owned).collect();
    want.remove(MANIFEST);
    want.remove(LOCK);
    assert_eq!(listed, want, "the manifest lists the run's files (not the lock file)");
}

#[track_caller]
fn assert_refused_naming(o: &Output, pid: u32) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(4), "stderr:\n{err}");
    assert!(err.contains("in use by another fireflake run"), "{err}");
    assert!(err.contains(&format!("pid {pid}")), "the message names the holder's pid {pid}: {err}");
    assert!(err.contains("fireflake run campfire"), "and its command: {err}");
}

/// Two runs started together into one folder: one wins and writes its run whole, the
/// other exits 4 naming it and writes nothing.
#[test]
fn two_runs_started_together_one_wins_the_other_exits_4() {
    let t = TempDir::new("together");
    // Different frame counts, so the folder shows whose files it holds.
    let (na, nb) = (500, 501);
    let a = spawn(t.path(), &run_args(na, &[]));
    let b = spawn(t.path(), &run_args(nb, &[]));
    let (pa, pb) = (a.id(), b.id());
    let (oa, ob) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let (winner, n, loser, loser_out) = match (oa.status.success(), ob.status.success()) {
        (true, false) => (pa, na, pb, &ob),
        (false, true) => (pb, nb, pa, &oa),
        _ => panic!(
            "exactly one run succeeds: exits {:?} and {:?}\n{}\n{}",
            oa.status.code(),
            ob.status.code(),
            stderr(&oa),
            stderr(&ob)
        ),
    };
    assert_ne!(winner, loser);
    assert_refused_naming(loser_out, winner);
    assert_holds_exactly_a_run_of(&t.join("o"), n);
}

/// `--force` does not take a folder from a run still writing it: refused before it
/// removes or writes anything.
#[test]
fn force_into_a_folder_another_run_is_writing_is_refused() {
    let t = TempDir::new("force");
    let n = 500;
    let mut a = spawn(t.path(), &run_args(n, &[]));
    wait_for("the first run's second frame", || t.join("o/frames/frame_00002.png").is_file());
    assert!(a.try_wait().unwrap().is_none(), "the first run is still going");
    let o = fireflake(&run_args(20, &["--force"]).iter().map(String::as_str).collect::<Vec<_>>(), t.path());
    assert_refused_naming(&o, a.id());
    let oa = a.wait_with_output().unwrap();
    assert_ok(&oa);
    assert_holds_exactly_a_run_of(&t.join("o"), n);
    // Once the first run is over, --force replaces its run.
    assert_ok(&fireflake(
        &run_args(3, &["--force"]).iter().map(String::as_str).collect::<Vec<_>>(),
        t.path(),
    ));
    assert_holds_exactly_a_run_of(&t.join("o"), 3);
}

/// A run killed with SIGKILL leaves its lock file, which blocks neither `--resume` nor
/// `--force`.
#[test]
fn a_killed_runs_lock_blocks_nothing() {
    let t = TempDir::new("killed");
    let dir = t.join("o");
    for next in ["--resume", "--force"] {
        let _ = fs::remove_dir_all(&dir);
        let mut a = spawn(t.path(), &run_args(1_000_000, &["--checkpoint-every", "3"]));
        wait_for("a checkpoint named in run.json", || {
            fs::read(dir.join("run.json"))
                .ok()
                .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
                .is_some_and(|j| j["resume_from"]["frame"].as_u64().is_some_and(|f| f >= 3))
        });
        a.kill().unwrap();
        a.wait().unwrap();
        let lock = fs::read_to_string(dir.join(LOCK)).expect("the lock file is left");
        assert!(lock.contains(&format!("pid {}", a.id())), "it names the killed run: {lock}");
        if next == "--resume" {
            let from = run_json(&dir)["resume_from"]["frame"].as_u64().unwrap() as usize;
            let n = (from + 4).to_string();
            assert_ok(&fireflake(&["run", "--resume", "o", "--frames", &n, "--quiet"], t.path()));
            let j = run_json(&dir);
            assert_eq!(j["completed"], true);
            assert_eq!(j["frames_done"], from + 4);
        } else {
            let args = run_args(4, &["--force"]);
            assert_ok(&fireflake(&args.iter().map(String::as_str).collect::<Vec<_>>(), t.path()));
            assert_holds_exactly_a_run_of(&dir, 4);
        }
        assert_eq!(fs::read_to_string(dir.join(LOCK)).unwrap(), "", "a run that ended holds nothing");
    }
}

/// Every command that writes a folder takes its lock first: with the lock held (here by
/// the test itself), `run` (with and without `--force`), `run --resume`, `compare` and
/// `trace` exit 4 naming the holder, and the folder stays as it was.
#[test]
fn every_writing_command_respects_the_lock() {
    let t = TempDir::new("held");
    assert_ok(&fireflake(
        &run_args(3, &["--checkpoint-every", "3"]).iter().map(String::as_str).collect::<Vec<_>>(),
        t.path(),
    ));
    let dir = t.join("o");
    let before: Vec<(String, Vec<u8>)> =
        files(&dir).into_iter().map(|f| (f.clone(), fs::read(dir.join(&f)).unwrap())).collect();
    let holder = fs::OpenOptions::new().read(true).write(true).open(dir.join(LOCK)).unwrap();
    holder.try_lock().expect("no run holds the folder");
    fs::write(dir.join(LOCK), "pid 4242\ncommand fireflake run campfire --out o\n").unwrap();
    let before_lock_text = fs::read(dir.join(LOCK)).unwrap();
    let commands: [&[&str]; 5] = [
        &["run", "campfire", "--size", "48", "--frames", "2", "--out", "o"],
        &["run", "campfire", "--size", "48", "--frames", "2", "--out", "o", "--force"],
        &["run", "--resume", "o", "--frames", "5"],
        &["compare", "campfire", "--size", "48", "--frames", "2", "--out", "o", "--force"],
        &["trace", "campfire", "--size", "48", "--steps", "5", "--out", "o", "--force"],
    ];
    for args in commands {
        let o = fireflake(args, t.path());
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(4), "{args:?}: {err}");
        assert!(
            err.contains("pid 4242") && err.contains("fireflake run campfire --out o"),
            "{args:?}: {err}"
        );
        let now: Vec<(String, Vec<u8>)> = files(&dir)
            .into_iter()
            .filter(|f| f != LOCK)
            .map(|f| (f.clone(), fs::read(dir.join(&f)).unwrap()))
            .collect();
        let want: Vec<_> = before.iter().filter(|(f, _)| f != LOCK).cloned().collect();
        assert!(now == want, "{args:?} changed the folder");
        assert_eq!(
            fs::read(dir.join(LOCK)).unwrap(),
            before_lock_text,
            "{args:?} left the holder's text alone"
        );
    }
    drop(holder);
    assert_ok(&fireflake(&["run", "--resume", "o", "--frames", "5", "--quiet"], t.path()));
    assert_eq!(run_json(&dir)["frames_done"], 5);
}
