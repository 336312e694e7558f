//! `fireflake view`, end to end.
//!
//! The tests without a display run everywhere. The window tests are `#[ignore]`d under a
//! plain `cargo test`: they need an X server, `xdotool` for keys and `import`
//! (ImageMagick) for screenshots, which `.ci/view-tests` installs and starts (Xvfb) before
//! it runs them with `--ignored`. Run there, a missing display or tool fails them.

#![cfg(feature = "view")]

use std::path::PathBuf;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{TempDir, assert_ok, fireflake, stderr, stdout};

const NO_DISPLAY: &str = "no display: set DISPLAY or WAYLAND_DISPLAY, or use fireflake run to write frames";

/// The window tests' scene: the rising flame at 64 cells, quick to simulate and draw.
const SIZE: &str = "64";

fn without_display(args: &[&str], display: Option<&str>) -> Output {
    let dir = TempDir::new("view-nodisplay");
    let mut c = Command::new(env!("CARGO_BIN_EXE_fireflake"));
    c.args(args).current_dir(dir.path()).env_remove("WAYLAND_DISPLAY").env_remove("WAYLAND_SOCKET");
    match display {
        Some(d) => c.env("DISPLAY", d),
        None => c.env_remove("DISPLAY"),
    };
    let o = c.output().expect("the binary runs");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing written");
    o
}

#[test]
fn no_display_exits_4_with_the_message() {
    for display in [None, Some(""), Some(":9917")] {
        let o = without_display(&["view", "--size", SIZE], display);
        assert_eq!(o.status.code(), Some(4), "DISPLAY {display:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(NO_DISPLAY), "{}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    }
}

#[test]
fn a_bad_scene_fails_as_run_fails_it() {
    let dir = TempDir::new("view-bad-scene");
    std::fs::write(dir.join("bad.toml"), "version = 1\n[fluid]\nnx = 64\nny = 64\ndt = -1\n").unwrap();
    let view = fireflake(&["view", "bad.toml"], dir.path());
    let run = fireflake(&["run", "bad.toml", "-o", "out"], dir.path());
    assert_eq!((view.status.code(), run.status.code()), (Some(3), Some(3)));
    assert_eq!(stderr(&view), stderr(&run));
    let missing = fireflake(&["view", "missing.toml"], dir.path());
    assert_eq!(missing.status.code(), Some(4), "{}", stderr(&missing));
    let usage = fireflake(&["view", "--quit-after", "0"], dir.path());
    assert_eq!(usage.status.code(), Some(2), "{}", stderr(&usage));
}

/// The X display the window tests use: they fail without one.
fn display() -> String {
    match std::env::var("DISPLAY") {
        Ok(d) if !d.is_empty() => d,
        _ => panic!("the window tests need an X server in DISPLAY (.ci/view-tests starts Xvfb)"),
    }
}

/// Runs a tool of the window tests; fails naming it when it is missing or fails.
fn tool(program: &str, args: &[&str]) -> String {
    let o = Command::new(program)
        .args(args)
        .env("DISPLAY", display())
        .output()
        .unwrap_or_else(|e| panic!("`{program}` cannot run ({e}); .ci/view-tests installs it"));
    assert!(
        o.status.success(),
        "`{program} {}` failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A `fireflake view` window, closed (killed) when dropped.
struct Window {
    child: Child,
    id: String,
    dir: TempDir,
}

impl Window {
    /// Opens `fireflake view --size 64 ARGS` in a fresh working folder and waits for its
    /// window.
    fn open(args: &[&str]) -> Self {
        let dir = TempDir::new("view-window");
        let child = Command::new(env!("CARGO_BIN_EXE_fireflake"))
            .args(["view", "--size", SIZE])
            .args(args)
            .current_dir(dir.path())
            .env("DISPLAY", display())
            .env_remove("WAYLAND_DISPLAY")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the binary runs");
        let pid = child.id().to_string();
        let deadline = Instant::now() + Duration::from_secs(30);
        let id = loop {
            let o = Command::new("xdotool")
                .args(["search", "--onlyvisible", "--pid", &pid])
                .env("DISPLAY", display())
                .output()
                .expect("`xdotool` runs (.ci/view-tests installs it)");
            if let Some(id) = String::from_utf8_lossy(&o.stdout).lines().next_back() {
                break id.to_owned();
            }
            assert!(Instant::now() < deadline, "no window of pid {pid} within 30 s");
            std::thread::sleep(Duration::from_millis(100));
        };
        // Give the first frame time to be drawn, and the window its keyboard focus.
        std::thread::sleep(Duration::from_millis(500));
        tool("xdotool", &["windowfocus", "--sync", &id]);
        std::thread::sleep(Duration::from_millis(300));
        Self { child, id, dir }
    }

    /// Presses keys (xdotool names), each after the window took the previous one.
    fn keys(&self, keys: &[&str]) {
        for k in keys {
            tool("xdotool", &["key", "--delay", "30", k]);
        }
    }

    /// The window's picture now.
    fn shot(&self, name: &str) -> image::RgbImage {
        let path = self.dir.join(&format!("{name}.png"));
        tool("import", &["-window", &self.id, path.to_str().unwrap()]);
        let img = image::open(&path).unwrap().to_rgb8();
        std::fs::remove_file(&path).unwrap();
        img
    }

    /// Waits for `view_NNNNN.png` and reads it.
    fn saved(&self, k: u32) -> image::RgbImage {
        let path = self.dir.join(&format!("view_{k:05}.png"));
        let deadline = Instant::now() + Duration::from_secs(30);
        while !path.exists() {
            assert!(Instant::now() < deadline, "{} not written within 30 s", path.display());
            std::thread::sleep(Duration::from_millis(50));
        }
        image::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgb8()
    }

    /// Closes the window (`q`) and returns how the program ended.
    fn close(mut self) -> Output {
        self.keys(&["q"]);
        let deadline = Instant::now() + Duration::from_secs(20);
        while self.child.try_wait().unwrap().is_none() {
            assert!(Instant::now() < deadline, "view did not close within 20 s");
            std::thread::sleep(Duration::from_millis(50));
        }
        let child = std::mem::replace(&mut self.child, Command::new("true").spawn().unwrap());
        child.wait_with_output().unwrap()
    }
}

impl Drop for Window {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `fireflake run --size 64 -n FRAMES ARGS` and its frame `k`.
fn run_frame(frames: u32, k: u32, args: &[&str]) -> image::RgbImage {
    let dir = TempDir::new("view-run");
    let n = frames.to_string();
    let mut all = vec!["run", "--size", SIZE, "-n", &n, "-o", "out"];
    all.extend_from_slice(args);
    assert_ok(&fireflake(&all, dir.path()));
    let path: PathBuf = dir.join(&format!("out/frames/frame_{k:05}.png"));
    image::open(&path).unwrap().to_rgb8()
}

/// Pixels that read as flame: bright, red over green over blue.
fn flame_pixels(img: &image::RgbImage) -> usize {
    img.pixels().filter(|p| p.0[0] > 120 && p.0[0] > p.0[1] && p.0[1] > p.0[2]).count()
}

fn differing(a: &image::RgbImage, b: &image::RgbImage) -> usize {
    assert_eq!(a.dimensions(), b.dimensions());
    a.pixels().zip(b.pixels()).filter(|(p, q)| p != q).count()
}

#[test]
#[ignore = "needs an X server, xdotool and ImageMagick: run by .ci/view-tests"]
fn the_window_shows_the_flame_and_pause_freezes_it() {
    let w = Window::open(&[]);
    std::thread::sleep(Duration::from_secs(2));
    let running = w.shot("running");
    let total = (running.width() * running.height()) as usize;
    assert!(flame_pixels(&running) * 50 > total, "{} flame pixels of {total}", flame_pixels(&running));
    w.keys(&["space"]);
    std::thread::sleep(Duration::from_millis(500));
    let a = w.shot("paused-a");
    std::thread::sleep(Duration::from_millis(700));
    let b = w.shot("paused-b");
    assert_eq!(differing(&a, &b), 0, "a paused window does not change");
    w.keys(&["space"]);
    std::thread::sleep(Duration::from_millis(700));
    let c = w.shot("resumed");
    assert!(differing(&b, &c) > 100, "running again, the picture moves");
    let o = w.close();
    assert_ok(&o);
}

#[test]
#[ignore = "needs an X server, xdotool and ImageMagick: run by .ci/view-tests"]
fn s_saves_what_run_draws_and_c_changes_the_colours() {
    let w = Window::open(&["--paused"]);
    w.keys(&["period", "period", "period", "period", "period", "period", "s"]);
    let saved = w.saved(1);
    assert_eq!(saved, run_frame(6, 6, &[]), "view_00001.png is run's frame 6");
    let before = w.shot("glow");
    w.keys(&["c", "s"]);
    let kind = w.saved(2);
    assert_eq!(kind, run_frame(6, 6, &["--color-by", "kind"]), "after c: run's frame 6 coloured by kind");
    assert!(differing(&saved, &kind) > 0);
    std::thread::sleep(Duration::from_millis(300));
    let after = w.shot("kind");
    assert!(differing(&before, &after) > 0, "c changes the window's picture");
    let o = w.close();
    assert_ok(&o);
    assert!(stderr(&o).contains("saved ./view_00002.png"), "{}", stderr(&o));
}

#[test]
#[ignore = "needs an X server, xdotool and ImageMagick: run by .ci/view-tests"]
fn m_switches_the_method_from_the_current_state() {
    let w = Window::open(&["--paused"]);
    w.keys(&["period", "period", "period", "period", "period", "period", "period", "period"]);
    let before = w.shot("paper");
    w.keys(&["m"]);
    std::thread::sleep(Duration::from_millis(300));
    let switched = w.shot("kim2017");
    assert!(differing(&before, &switched) > 0, "m changes the picture (the overlay names the method)");
    w.keys(&["period", "period", "period", "period", "s"]);
    let after = w.saved(1);
    let paper = run_frame(12, 12, &[]);
    assert!(differing(&after, &paper) > 0, "the sparks moved under kim2017 from frame 8 on");
    // The same flame: frame 12 under kim2017 from frame 8 is neither paper's nor kim2017's
    // from the start, but its flame is the same gas (the method moves sparks only).
    let kim = run_frame(12, 12, &["--method", "kim2017"]);
    assert!(differing(&after, &kim) > 0);
    assert_ok(&w.close());
}

#[test]
#[ignore = "needs an X server, xdotool and ImageMagick: run by .ci/view-tests"]
fn b_shows_both_methods_from_the_same_state() {
    let w = Window::open(&["--paused"]);
    w.keys(&["period", "period", "period", "b", "period", "period", "s"]);
    let both = w.saved(1);
    let paper = run_frame(5, 5, &[]);
    assert_eq!(both.dimensions(), (2 * paper.width(), paper.height()), "side by side");
    // The left half is paper's frame 5 (below the label); the right half went on under
    // kim2017 from frame 3.
    let rows = 16..paper.height();
    let left_differs = rows.clone().flat_map(|y| (0..paper.width()).map(move |x| (x, y)));
    assert!(left_differs.clone().all(|(x, y)| both.get_pixel(x, y) == paper.get_pixel(x, y)));
    assert!(left_differs.clone().any(|(x, y)| both.get_pixel(x + paper.width(), y) != paper.get_pixel(x, y)));
    let before = w.shot("both");
    w.keys(&["plus", "plus", "bracketright", "h"]);
    std::thread::sleep(Duration::from_millis(300));
    assert!(differing(&before, &w.shot("tuned")) > 0, "the overlay shows the new values and the keys");
    assert_ok(&w.close());
}

/// The mean column of the bright pixels in the bottom quarter of `img`, as a fraction of
/// its width: where the flame's base is.
fn base_column(img: &image::RgbImage) -> f64 {
    let (w, h) = img.dimensions();
    let (mut sum, mut n) = (0.0, 0.0);
    for y in 3 * h / 4..h {
        for x in 0..w {
            let p = img.get_pixel(x, y).0;
            if u32::from(p[0]) + u32::from(p[1]) > 300 {
                sum += f64::from(x) + 0.5;
                n += 1.0;
            }
        }
    }
    assert!(n > 0.0, "no bright pixels at the bottom");
    sum / n / f64::from(w)
}

#[test]
#[ignore = "needs an X server, xdotool and ImageMagick: run by .ci/view-tests"]
fn a_left_drag_moves_the_flame_source() {
    let w = Window::open(&["--paused"]);
    let geometry = tool("xdotool", &["getwindowgeometry", &w.id]);
    let size = geometry.lines().find_map(|l| l.trim().strip_prefix("Geometry: ")).unwrap().to_owned();
    let (ww, wh) = size.split_once('x').unwrap();
    let (ww, wh): (u32, u32) = (ww.parse().unwrap(), wh.parse().unwrap());
    let (x0, x1, y) = ((ww / 2).to_string(), (ww / 5).to_string(), (wh * 15 / 16).to_string());
    tool("xdotool", &["mousemove", "--window", &w.id, &x0, &y]);
    tool("xdotool", &["mousedown", "1"]);
    tool("xdotool", &["mousemove", "--window", &w.id, &x1, &y]);
    tool("xdotool", &["mouseup", "1"]);
    w.keys(&["period"; 12]);
    w.keys(&["s"]);
    let moved = w.saved(1);
    let still = run_frame(12, 12, &[]);
    let (a, b) = (base_column(&moved), base_column(&still));
    assert!((b - 0.5).abs() < 0.1, "run's flame stands in the middle: {b}");
    assert!(a < 0.35, "the dragged flame stands left: {a}");
    assert_ok(&w.close());
}

#[test]
#[ignore = "needs an X server, xdotool and ImageMagick: run by .ci/view-tests"]
fn in_3d_the_right_drag_orbits_and_the_wheel_zooms() {
    let w = Window::open(&["rising-flame-3d", "--paused"]);
    w.keys(&["period"; 6]);
    std::thread::sleep(Duration::from_millis(500));
    let start = w.shot("start");
    tool("xdotool", &["mousemove", "--window", &w.id, "100", "100"]);
    tool("xdotool", &["mousedown", "3"]);
    tool("xdotool", &["mousemove", "--window", &w.id, "200", "80"]);
    tool("xdotool", &["mouseup", "3"]);
    std::thread::sleep(Duration::from_millis(800));
    let orbited = w.shot("orbited");
    assert!(differing(&start, &orbited) > 100, "the camera turned");
    tool("xdotool", &["click", "4", "click", "4"]);
    std::thread::sleep(Duration::from_millis(800));
    let zoomed = w.shot("zoomed");
    assert!(differing(&orbited, &zoomed) > 100, "the camera moved in");
    assert!(flame_pixels(&zoomed) > 0);
    // Closed while it runs (mid-step, most likely): exit 0 at once.
    w.keys(&["space"]);
    std::thread::sleep(Duration::from_millis(300));
    let t0 = Instant::now();
    assert_ok(&w.close());
    assert!(t0.elapsed() < Duration::from_secs(5), "closing took {:?}", t0.elapsed());
}

#[test]
#[ignore = "needs an X server, xdotool and ImageMagick: run by .ci/view-tests"]
fn quit_after_closes_and_prints_the_rate() {
    display();
    let dir = TempDir::new("view-quit");
    let o = Command::new(env!("CARGO_BIN_EXE_fireflake"))
        .args(["view", "--size", SIZE, "--quit-after", "40"])
        .current_dir(dir.path())
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    assert_ok(&o);
    let line = stdout(&o);
    let line = line.trim();
    assert!(line.starts_with("frames 40, mean fps "), "{line}");
    let fields: Vec<f64> =
        line.split(", ").skip(1).map(|f| f.rsplit(' ').next().unwrap().parse().unwrap()).collect();
    assert!(fields[0] > 0.0 && fields[1] > 0.0, "{line}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing written");
}
