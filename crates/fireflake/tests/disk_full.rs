//! A disk that fills up mid-run: exit 4 naming the file that did not fit, every file
//! under a final name whole, no temporary file left behind.
//!
//! The run writes into a small tmpfs mounted in a private mount namespace (`unshare
//! --user --map-root-user --mount`, util-linux), so the test needs no root and touches
//! no real mount. The folder is copied out before the namespace ends, then checked file
//! by file with the formats' readers.

mod common;

use std::fs;
use std::path::Path;
use std::process::Command;

use common::TempDir;

/// Exports of every format, so that each writer meets the full disk.
const EXPORTS: &str = "particles,fields,usd,vdb,exr";

#[test]
fn a_full_disk_stops_the_run_with_exit_4_and_leaves_only_whole_files() {
    let t = TempDir::new("disk-full");
    let mnt = t.join("mnt");
    let copy = t.join("copy");
    fs::create_dir_all(&mnt).unwrap();
    let exe = env!("CARGO_BIN_EXE_fireflake");
    // 600 KiB: the run gets a few frames in before the disk is full.
    let script = format!(
        "set -e; mount -t tmpfs -o size=600k tmpfs '{mnt}'; \
         set +e; '{exe}' run --size 64 --frames 400 --export {EXPORTS} --quiet --out '{mnt}/run' \
         2> '{dir}/stderr.txt'; echo $? > '{dir}/exit.txt'; \
         df -k '{mnt}' > '{dir}/df.txt'; cp -a '{mnt}/run' '{copy}'",
        mnt = mnt.display(),
        copy = copy.display(),
        dir = t.path().display(),
    );
    let status = Command::new("unshare")
        .args(["--user", "--map-root-user", "--mount", "sh", "-c", &script])
        .status()
        .expect("this test needs util-linux `unshare` (a private mount namespace for a small tmpfs)");
    assert!(
        status.success(),
        "could not mount a tmpfs in a private namespace (`unshare --user --map-root-user --mount`): \
         this test needs unprivileged user namespaces or root"
    );
    let code = fs::read_to_string(t.join("exit.txt")).unwrap();
    let err = fs::read_to_string(t.join("stderr.txt")).unwrap();
    assert_eq!(code.trim(), "4", "a full disk is an I/O error (exit 4); stderr:\n{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains("No space left on device") || err.contains("disk full"), "{err}");
    // The message names the file that did not fit, under the output folder.
    let named = err.split('`').nth(1).unwrap_or_default().to_owned();
    assert!(named.starts_with(&format!("{}/run/", mnt.display())), "no file named in:\n{err}");

    let mut checked = 0;
    let mut frames = 0;
    for path in files(&copy) {
        let rel = path.strip_prefix(&copy).unwrap().display().to_string();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        assert!(!name.ends_with(".fireflake-tmp"), "a temporary file was left behind: {rel}");
        let bytes = fs::read(&path).unwrap();
        match path.extension().and_then(|e| e.to_str()).unwrap_or("") {
            "png" => {
                let img = image::load_from_memory(&bytes).unwrap_or_else(|e| panic!("{rel}: {e}"));
                assert_eq!((img.width(), img.height()), (64, 64), "{rel}");
                frames += 1;
            }
            "csv" => check_csv(&rel, &bytes),
            "ply" => check_ply(&rel, &bytes),
            "npy" => {
                ff_grid::npy::read_npy(bytes.as_slice()).unwrap_or_else(|e| panic!("{rel}: {e}"));
            }
            "json" => {
                serde_json::from_slice::<serde_json::Value>(&bytes).unwrap_or_else(|e| panic!("{rel}: {e}"));
            }
            "usda" => check_usda(&rel, &bytes),
            "vdb" => check_vdb(&rel, &bytes),
            "exr" => check_exr(&rel, &bytes),
            _ => {}
        }
        checked += 1;
    }
    assert!(frames >= 2, "the disk filled before two frames: make the tmpfs larger ({frames} frames)");
    assert!(checked > 10, "only {checked} files");
}

/// Every file under `root`, sorted.
fn files(root: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() { stack.push(p) } else { out.push(p) }
        }
    }
    out.sort();
    out
}

/// A whole CSV: a newline at the end, every row as many fields as the header, numbers
/// that parse.
fn check_csv(rel: &str, bytes: &[u8]) {
    let text = std::str::from_utf8(bytes).unwrap();
    assert!(text.ends_with('\n'), "{rel} ends mid-row");
    let mut lines = text.lines();
    let n = lines.next().unwrap().split(',').count();
    for row in lines {
        let fields: Vec<&str> = row.split(',').collect();
        assert_eq!(fields.len(), n, "{rel}: {row}");
        assert!(fields[1].parse::<f32>().is_ok(), "{rel}: {row}");
    }
}

/// A whole PLY: the header's vertex count times the record size is the body's length.
fn check_ply(rel: &str, bytes: &[u8]) {
    let end = bytes.windows(11).position(|w| w == b"end_header\n").expect("a PLY header") + 11;
    let header = std::str::from_utf8(&bytes[..end]).unwrap();
    let n: usize = header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{rel}: no vertex count"));
    let record: usize = header
        .lines()
        .filter_map(|l| l.strip_prefix("property "))
        .map(|p| match p.split(' ').next() {
            Some("float" | "uint") => 4,
            Some("uchar") => 1,
            other => panic!("{rel}: property type {other:?}"),
        })
        .sum();
    assert_eq!(bytes.len() - end, n * record, "{rel}: truncated");
}

/// A whole `.usda`: the text header, balanced brackets, a newline at the end.
fn check_usda(rel: &str, bytes: &[u8]) {
    let text = std::str::from_utf8(bytes).unwrap();
    assert!(text.starts_with("#usda 1.0"), "{rel}");
    assert!(text.ends_with('\n'), "{rel}");
    let depth = text.chars().fold(0i64, |d, c| match c {
        '{' | '[' | '(' => d + 1,
        '}' | ']' | ')' => d - 1,
        _ => d,
    });
    assert_eq!(depth, 0, "{rel}: unbalanced brackets (cut short?)");
}

/// A `.vdb`: the magic number and the file format version. (A file is renamed into place
/// only once written whole, which the other formats' readers prove; OpenVDB itself reads
/// the files in `cargo xtask interop`.)
fn check_vdb(rel: &str, bytes: &[u8]) {
    assert!(bytes.len() > 12 && bytes[..8] == 0x5644_4220_u64.to_le_bytes(), "{rel}: not a VDB");
    assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), ff_export::vdb::FILE_FORMAT_VERSION);
}

/// A whole `.exr`: the exr crate reads every pixel of it, of the frame's size.
fn check_exr(rel: &str, bytes: &[u8]) {
    let frame = ff_export::exr::read_frame_exr(bytes).unwrap_or_else(|e| panic!("{rel}: {e}"));
    assert_eq!((frame.layers.width, frame.layers.height), (64, 64), "{rel}");
    assert_eq!(frame.beauty.len(), 64 * 64, "{rel}");
}
