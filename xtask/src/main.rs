//! Project tasks, run as `cargo xtask <task>`. With no task, lists the tasks.

mod bench;
mod ci;
mod figures;
mod interop;

use anyhow::{Result, bail};

const TASKS: &[(&str, &str)] = &[
    ("ci", "run every check CI runs: fmt, clippy, tests, docs, benches compile"),
    ("bench", "measure fireflake on this machine: one table, target/bench/report.{md,json} (--help)"),
    ("figures", "regenerate docs/figures/ (the paper's Figs. 2-5) from the built-in scenes"),
    (
        "interop",
        "read the USD, OpenVDB and EXR exports back with usd-core, OpenVDB and OpenEXR (installs them)",
    ),
];

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("ci") => ci::run(),
        Some("bench") => bench::run(&args[1..]),
        Some("figures") => figures::run(),
        Some("interop") => interop::run(&args[1..]),
        None | Some("help" | "--help" | "-h") => {
            print_tasks();
            Ok(())
        }
        Some(other) => {
            print_tasks();
            bail!("unknown task `{other}`; run one of the tasks above, e.g. `cargo xtask ci`")
        }
    }
}

fn print_tasks() {
    println!("cargo xtask <task>\n\ntasks:");
    for (name, what) in TASKS {
        println!("  {name:<10} {what}");
    }
}
