//! `cargo xtask figures`: regenerates `docs/figures/` from the built-in scenes with the
//! release build of `fireflake`.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};
use fireflake::figure::{RgbImage, hstack, load_png, save_png};

/// Frames before the figures of the rising flame are taken.
const FRAMES: &str = "150";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask lives in the workspace").to_path_buf()
}

fn cargo(args: &[&str]) -> Result<()> {
    let line = format!("cargo {}", args.join(" "));
    eprintln!("==> {line}");
    let status = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .args(args)
        .current_dir(root())
        .status()
        .with_context(|| format!("could not start `{line}`"))?;
    if !status.success() {
        bail!("`{line}` failed ({status})");
    }
    Ok(())
}

fn fireflake(bin: &Path, args: &[&str]) -> Result<()> {
    let line = format!("fireflake {}", args.join(" "));
    eprintln!("==> {line}");
    let status = Command::new(bin)
        .args(args)
        .arg("--quiet")
        .current_dir(root())
        .status()
        .with_context(|| format!("could not start `{}`", bin.display()))?;
    if !status.success() {
        bail!("`{line}` failed ({status})");
    }
    Ok(())
}

pub(crate) fn run() -> Result<()> {
    let root = root();
    cargo(&["build", "--release", "-p", "fireflake"])?;
    let target = std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| root.join("target"), PathBuf::from);
    let bin = target.join("release").join("fireflake");
    let work = target.join("figures-work");
    if work.exists() {
        std::fs::remove_dir_all(&work).with_context(|| format!("could not clear {}", work.display()))?;
    }
    let figures = root.join("docs").join("figures");
    std::fs::create_dir_all(&figures).with_context(|| format!("could not create {}", figures.display()))?;
    let w = |name: &str| work.join(name).to_string_lossy().into_owned();
    let frame = |dir: &str| {
        work.join(dir).join("frames").join(format!("frame_{:05}.png", FRAMES.parse::<usize>().unwrap()))
    };
    let save = |name: &str, img: &RgbImage| -> Result<()> {
        let path = figures.join(name);
        save_png(&path, img).map_err(|e| anyhow::anyhow!("{e}"))?;
        let kb = std::fs::metadata(&path).map(|m| m.len() / 1024).unwrap_or(0);
        eprintln!("    wrote docs/figures/{name} ({kb} KB)");
        Ok(())
    };
    let load = |p: &Path| load_png(p).map_err(|e| anyhow::anyhow!("{e}"));

    // Fig. 2: one spark's path, paper next to kim2017.
    let mut traces = Vec::new();
    for m in ["paper", "kim2017"] {
        let dir = w(&format!("trace-{m}"));
        fireflake(&bin, &["trace", "--method", m, "--out", &dir])?;
        traces.push(load(&work.join(format!("trace-{m}")).join("trace.png"))?);
    }
    save("fig2_trace.png", &hstack(&traces, 0, [18, 18, 22]))?;

    // Fig. 3-5: the rising flame under both methods at the same frame, in each colouring.
    for (name, color) in
        [("fig3_rising_flame.png", "glow"), ("fig4_kind.png", "kind"), ("fig5_speed.png", "speed")]
    {
        let dir = format!("compare-{color}");
        fireflake(
            &bin,
            &["compare", "--frames", FRAMES, "--color-by", color, "--scale", "2", "--out", &w(&dir)],
        )?;
        save(name, &load(&frame(&dir))?)?;
    }

    // The other built-in scenes.
    for (name, scene) in [("campfire.png", "campfire"), ("torch_in_crosswind.png", "torch-in-crosswind")] {
        fireflake(&bin, &["run", scene, "--frames", FRAMES, "--scale", "2", "--out", &w(scene)])?;
        save(name, &load(&frame(scene))?)?;
    }
    eprintln!("==> docs/figures/ regenerated");
    Ok(())
}
