//! Scene paths that are not regular files, or too large: refused with exit 4 at once,
//! without reading them (a device or a FIFO would otherwise be read forever, or block),
//! by every command that loads a scene.
#![cfg(unix)]

use std::fs;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{TempDir, assert_ok, fireflake, stderr};

/// A regression must fail, not hang: the child is killed after this long.
const KILL_AFTER: Duration = Duration::from_secs(30);

/// Runs `fireflake args` in `cwd` with stdin closed, killing it after [`KILL_AFTER`];
/// returns its output and wall time.
fn run_bounded(args: &[&str], cwd: &Path) -> (Output, Duration) {
    let t0 = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_fireflake"))
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts");
    loop {
        if child.try_wait().expect("the child can be waited for").is_some() {
            break;
        }
        if t0.elapsed() > KILL_AFTER {
            let _ = child.kill();
            let _ = child.wait();
            panic!("`fireflake {}` still ran after {KILL_AFTER:?} and was killed", args.join(" "));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let out = child.wait_with_output().expect("the output is read");
    (out, t0.elapsed())
}

/// `validate PATH` and `run PATH --out o` (and `compare`, `trace`) both exit 4 within
/// `limit`, naming the path and `what`, and `run` creates no output folder.
#[track_caller]
fn assert_refused(cwd: &Path, path: &str, what: &str, limit: Duration) {
    let commands: [&[&str]; 4] = [
        &["validate", path],
        &["run", path, "--out", "o"],
        &["compare", path, "--out", "o"],
        &["trace", path, "--out", "o"],
    ];
    for args in commands {
        let (o, wall) = run_bounded(args, cwd);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(4), "`{}`: stderr:\n{err}", args.join(" "));
        assert!(!err.contains("panicked"), "{err}");
        assert!(
            err.contains(path) && err.contains(what),
            "`{}` names the path and `{what}`: {err}",
            args.join(" ")
        );
        assert!(wall < limit, "`{}` took {wall:?} (at most {limit:?})", args.join(" "));
        assert!(!cwd.join("o").exists(), "`{}` wrote no output folder", args.join(" "));
    }
}

#[test]
fn dev_zero_is_refused_at_once() {
    let t = TempDir::new("devzero");
    assert_refused(t.path(), "/dev/zero", "character device", Duration::from_secs(2));
}

#[test]
fn a_fifo_without_a_writer_is_refused_without_blocking() {
    let t = TempDir::new("fifo");
    let made = Command::new("mkfifo").arg(t.join("scene.toml")).status().expect("mkfifo runs");
    assert!(made.success());
    assert_refused(t.path(), "scene.toml", "FIFO", Duration::from_secs(2));
}

#[test]
fn a_unix_socket_is_refused() {
    let t = TempDir::new("socket");
    let _listener = std::os::unix::net::UnixListener::bind(t.join("scene.toml")).expect("the socket binds");
    assert_refused(t.path(), "scene.toml", "socket", Duration::from_secs(2));
}

#[test]
fn a_folder_is_refused() {
    let t = TempDir::new("folder");
    fs::create_dir(t.join("scene.toml")).unwrap();
    assert_refused(t.path(), "scene.toml", "folder", Duration::from_secs(2));
}

/// A file of 1 MiB + 1 byte is refused; one of exactly 1 MiB is read (and here is a valid
/// scene); a symlink to a regular file is followed.
#[test]
fn files_over_one_mib_are_refused_and_one_mib_is_read() {
    let t = TempDir::new("size");
    let limit = fireflake::scene_file::MAX_FILE_BYTES as usize;
    assert_eq!(limit, 1 << 20);
    let head = "version = 1\n[fluid]\nnx = 16\nny = 16\n# ";
    let exactly = format!("{head}{}\n", "x".repeat(limit - head.len() - 1));
    assert_eq!(exactly.len(), limit);
    fs::write(t.join("exact.toml"), &exactly).unwrap();
    fs::write(t.join("over.toml"), format!("{exactly} ")).unwrap();
    assert_refused(t.path(), "over.toml", "too large", Duration::from_secs(2));

    let (o, _) = run_bounded(&["validate", "exact.toml"], t.path());
    assert_ok(&o);
    std::os::unix::fs::symlink("exact.toml", t.join("link.toml")).unwrap();
    let (o, _) = run_bounded(&["validate", "link.toml"], t.path());
    assert_ok(&o);
    let o = fireflake(&["run", "link.toml", "--frames", "2", "--no-render", "--out", "o", "-q"], t.path());
    assert_ok(&o);
}

/// A symlink to a device is judged by what it points to.
#[test]
fn a_symlink_to_a_device_is_refused() {
    let t = TempDir::new("link-dev");
    std::os::unix::fs::symlink("/dev/zero", t.join("scene.toml")).unwrap();
    assert_refused(t.path(), "scene.toml", "character device", Duration::from_secs(2));
}
