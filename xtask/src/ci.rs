//! `cargo xtask ci`: the checks of `.ci/run`, in the same order.

use std::process::Command;

use anyhow::{Context, Result, bail};

/// A program and its arguments, plus extra environment variables.
type Step = (&'static [&'static str], &'static [(&'static str, &'static str)]);

/// The steps, in order.
const STEPS: &[Step] = &[
    (&["cargo", "fmt", "--all", "--", "--check"], &[]),
    (&["cargo", "clippy", "--workspace", "--all-targets", "--", "-D", "warnings"], &[]),
    (&["cargo", "test", "--workspace"], &[]),
    // `fireflake wedge` under a real single-node Slurm, against the same wedge run locally
    // (installs slurm-wlm and munge when missing), with the binary the tests just built.
    (&[".ci/slurm-test.sh"], &[("FIREFLAKE", "target/debug/fireflake")]),
    (&["cargo", "doc", "--workspace", "--no-deps"], &[("RUSTDOCFLAGS", "-D warnings")]),
    (&["cargo", "bench", "--workspace", "--no-run"], &[]),
    // Each library crate alone, as a single-crate user builds it: `cargo test
    // --workspace` unifies features and would hide a build that only works with them.
    (&["cargo", "check", "-p", "ff-grid", "--no-default-features"], &[]),
    (&["cargo", "check", "-p", "ff-grid", "--all-features", "--all-targets"], &[]),
    (&["cargo", "check", "-p", "ff-fluid", "--no-default-features"], &[]),
    (&["cargo", "check", "-p", "ff-fluid", "--all-features", "--all-targets"], &[]),
    (&["cargo", "check", "-p", "ff-forces", "--no-default-features"], &[]),
    (&["cargo", "check", "-p", "ff-forces", "--all-features", "--all-targets"], &[]),
    (&["cargo", "check", "-p", "ff-chaos", "--no-default-features"], &[]),
    (&["cargo", "check", "-p", "ff-chaos", "--all-features", "--all-targets"], &[]),
    (&["cargo", "check", "-p", "ff-emit", "--no-default-features"], &[]),
    (&["cargo", "check", "-p", "ff-emit", "--all-features", "--all-targets"], &[]),
    (&["cargo", "check", "-p", "ff-sim", "--no-default-features"], &[]),
    (&["cargo", "check", "-p", "ff-sim", "--all-features", "--all-targets"], &[]),
    (&["cargo", "check", "-p", "ff-export", "--no-default-features"], &[]),
    (&["cargo", "check", "-p", "ff-export", "--all-features", "--all-targets"], &[]),
    // Without `parallel`, the same golden hashes: sequential results are the same bits.
    (&["cargo", "test", "-p", "ff-fluid", "--no-default-features", "--test", "fluid"], &[]),
    (&["cargo", "test", "-p", "fireflake-tests", "--no-default-features", "--test", "determinism"], &[]),
    // `fireflake view` in a window on Xvfb (installs xvfb, xdotool, ImageMagick when missing).
    (&["bash", ".ci/view-tests"], &[]),
    // The exports read back by usd-core, OpenVDB and OpenEXR (installs them when missing).
    (&["cargo", "xtask", "interop"], &[]),
];

pub(crate) fn run() -> Result<()> {
    // Every step from the workspace's root (the scripts' paths are relative to it).
    let root =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().context("xtask lives in the workspace")?;
    for (argv, env) in STEPS {
        let line = argv.join(" ");
        eprintln!("==> {line}");
        let status = Command::new(argv[0])
            .args(&argv[1..])
            .current_dir(root)
            .envs(env.iter().copied())
            .status()
            .with_context(|| format!("could not start `{line}`"))?;
        if !status.success() {
            bail!("`{line}` failed ({status}); fix it and rerun `cargo xtask ci`");
        }
    }
    eprintln!("==> all checks passed");
    Ok(())
}
