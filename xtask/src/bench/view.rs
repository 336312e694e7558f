//! The `view` section: `fireflake view --quit-after N` on the default 2D scene, under a
//! virtual X server (Xvfb) this section starts and stops, for the frames per second a
//! person watching the live window gets.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde_json::json;

use super::report::{Entry, Target};

/// Frames shown per second the default 2D scene must reach in the window.
pub(super) const TARGET_VIEW_FPS: f64 = 60.0;
/// Frames `fireflake view --quit-after` runs (and under `--quick`).
const FRAMES: u64 = 300;
const QUICK_FRAMES: u64 = 120;

/// What the section found.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum ViewRun {
    /// Measured: frames, their mean rate and mean step time, as `--quit-after` prints them.
    Measured { frames: u64, fps: f64, step_ms: f64, line: String },
    /// Not measured, and why (no virtual X server here).
    NotMeasured(String),
}

/// An X server this section started, stopped when dropped.
struct Xvfb(Child);

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `program` on `PATH`, if it is there.
fn on_path(program: &str) -> Option<PathBuf> {
    std::env::split_paths(&std::env::var_os("PATH")?).map(|d| d.join(program)).find(|p| p.is_file())
}

/// Starts Xvfb on the first free display from `:91`; returns it and its name.
fn start_xvfb(xvfb: &Path) -> Result<(Xvfb, String)> {
    let n = (91..140)
        .find(|n| {
            !Path::new(&format!("/tmp/.X{n}-lock")).exists()
                && !Path::new(&format!("/tmp/.X11-unix/X{n}")).exists()
        })
        .context("no free X display number in :91 to :139")?;
    let display = format!(":{n}");
    let child = Command::new(xvfb)
        .args([display.as_str(), "-screen", "0", "1280x1024x24", "-nolisten", "tcp"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .with_context(|| format!("could not start {}", xvfb.display()))?;
    let server = Xvfb(child);
    let socket = PathBuf::from(format!("/tmp/.X11-unix/X{n}"));
    let deadline = Instant::now() + Duration::from_secs(15);
    while !socket.exists() {
        if Instant::now() > deadline {
            bail!("Xvfb {display} did not start within 15 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok((server, display))
}

/// Parses `frames N, mean fps X, mean step ms Y`.
pub(super) fn parse_line(line: &str) -> Option<(u64, f64, f64)> {
    let rest = line.trim().strip_prefix("frames ")?;
    let (frames, rest) = rest.split_once(", mean fps ")?;
    let (fps, step) = rest.split_once(", mean step ms ")?;
    Some((frames.parse().ok()?, fps.parse().ok()?, step.parse().ok()?))
}

/// Runs the release `fireflake` (`bin`) in a window on a fresh Xvfb; not measured when
/// there is no Xvfb on `PATH`.
pub(super) fn measure(bin: &Path, quick: bool) -> Result<ViewRun> {
    let Some(xvfb) = on_path("Xvfb") else {
        return Ok(ViewRun::NotMeasured(
            "no Xvfb on PATH to open the window in (Debian: apt-get install xvfb)".into(),
        ));
    };
    let (server, display) = start_xvfb(&xvfb)?;
    let frames = if quick { QUICK_FRAMES } else { FRAMES };
    eprintln!("==> fireflake view --quit-after {frames} (Xvfb {display})");
    let out = Command::new(bin)
        .args(["view", "--quiet", "--quit-after", &frames.to_string()])
        .env("DISPLAY", &display)
        .env_remove("WAYLAND_DISPLAY")
        .current_dir(std::env::temp_dir())
        .stdin(Stdio::null())
        .output()
        .context("could not start fireflake view")?;
    drop(server);
    if !out.status.success() {
        bail!("fireflake view failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr).trim());
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().rev().find(|l| l.starts_with("frames ")).context("view printed no rate")?;
    let (frames, fps, step_ms) = parse_line(line).with_context(|| format!("cannot read `{line}`"))?;
    eprintln!("    {line}");
    Ok(ViewRun::Measured { frames, fps, step_ms, line: line.to_owned() })
}

/// The `view_fps_2d` entry.
pub(super) fn entries(run: Option<&ViewRun>, threads: usize, out: &mut Vec<Entry>) {
    match run {
        Some(ViewRun::Measured { frames, fps, step_ms, line }) => out.push(
            Entry::new("view_fps_2d", *fps, "fps")
                .target(Target::at_least(TARGET_VIEW_FPS))
                .note(format!(
                    "fireflake view --quit-after {frames} on the default 2D scene under Xvfb, {threads} threads: \
                     each frame simulated, drawn and put in the window (`{line}`)"
                ))
                .extra("frames", json!(frames))
                .extra("mean_step_ms", json!(step_ms)),
        ),
        Some(ViewRun::NotMeasured(why)) => {
            let mut target = Target::at_least(TARGET_VIEW_FPS);
            target.judged = false;
            out.push(Entry {
                value: None,
                note: format!("not measured: {why}"),
                ..Entry::new("view_fps_2d", 0.0, "fps").target(target)
            });
        }
        None => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_quit_after_line() {
        assert_eq!(parse_line("frames 300, mean fps 171.2, mean step ms 3.10\n"), Some((300, 171.2, 3.1)));
        assert_eq!(parse_line("frames 3, mean fps x, mean step ms 1"), None);
    }

    #[test]
    fn an_unmeasured_entry_says_why_and_is_not_judged() {
        let mut out = Vec::new();
        entries(Some(&ViewRun::NotMeasured("no Xvfb".into())), 2, &mut out);
        assert_eq!((out[0].value, out[0].pass()), (None, None));
        assert!(out[0].note.contains("no Xvfb"));
        let mut out = Vec::new();
        let run = ViewRun::Measured { frames: 300, fps: 59.0, step_ms: 4.0, line: String::new() };
        entries(Some(&run), 2, &mut out);
        assert_eq!(out[0].pass(), Some(false));
    }
}
