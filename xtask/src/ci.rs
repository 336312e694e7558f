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
    (&["cargo", "doc", "--workspace", "--no-deps"], &[("RUSTDOCFLAGS", "-D warnings")]),
    (&["cargo", "bench", "--workspace", "--no-run"], &[]),
];

pub(crate) fn run() -> Result<()> {
    for (argv, env) in STEPS {
        let line = argv.join(" ");
        eprintln!("==> {line}");
        let status = Command::new(argv[0])
            .args(&argv[1..])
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
