//! `cargo xtask interop`: the files fireflake writes for other tools, read back by those
//! tools' own libraries.
//!
//! 1. Installs the readers, once: Debian's `python3-openvdb` (OpenVDB 10, the library
//!    Houdini and Blender read VDBs with) and `python3-venv` with `apt-get` when they are
//!    missing, then a venv in `target/interop/venv` made from Debian's Python (so it sees
//!    `pyopenvdb`) with the pinned `usd-core` and `OpenEXR` from PyPI. A failed install
//!    stops the task with the command that failed; nothing is skipped.
//! 2. Builds `fireflake` (the `test` profile: the binary `cargo test` already built) and
//!    runs small 2D and 3D scenes with every export.
//! 3. Runs `xtask/interop/check_{usd,vdb,exr}.py` on each run folder: USD through
//!    `pxr.Usd` (points at each time code equal that frame's CSV), VDB through
//!    `pyopenvdb` (grids, voxel size, values equal the `.npy`), EXR through `OpenEXR`
//!    (layers, half floats, HDR values).

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

/// The PyPI packages of the check scripts, pinned.
const PIP_PACKAGES: &[&str] = &["usd-core==26.11", "OpenEXR==3.5.3"];
/// The Debian packages: OpenVDB's Python module (with NumPy) and venv for Debian's Python.
const APT_PACKAGES: &[&str] = &["python3-openvdb", "python3-numpy", "python3-venv"];
/// Debian's Python, the one `python3-openvdb` is built for.
const SYSTEM_PYTHON: &str = "/usr/bin/python3";

/// One run of the check: a scene and the flags that make it small.
struct Case {
    name: &'static str,
    args: &'static [&'static str],
}

const CASES: &[Case] = &[
    Case { name: "2d", args: &["xtask/interop/scene2d.toml"] },
    Case { name: "3d", args: &["xtask/interop/scene3d.toml"] },
];

pub(crate) fn run(args: &[String]) -> Result<()> {
    if let Some(a) = args.first() {
        bail!("`cargo xtask interop` takes no arguments, got `{a}`");
    }
    let root = workspace_root()?;
    let work = root.join("target/interop");
    std::fs::create_dir_all(&work).with_context(|| format!("cannot create {}", work.display()))?;
    let python = install(&work)?;
    eprintln!("==> cargo build -p fireflake --profile test");
    let status = Command::new("cargo")
        .args(["build", "--quiet", "-p", "fireflake", "--profile", "test"])
        .current_dir(&root)
        .status()
        .context("cannot start cargo")?;
    if !status.success() {
        bail!("building fireflake failed ({status})");
    }
    let exe = root.join("target/debug/fireflake");
    for case in CASES {
        let out = work.join(case.name);
        let mut argv: Vec<String> = vec!["run".into()];
        argv.extend(case.args.iter().map(|s| (*s).to_owned()));
        argv.extend(
            ["--export", "particles,fields,usd,vdb,exr", "--force", "--quiet", "--out"].map(String::from),
        );
        argv.push(out.display().to_string());
        step(Command::new(&exe).args(&argv).current_dir(&root), &format!("fireflake {}", argv.join(" ")))?;
        for check in ["check_usd.py", "check_vdb.py", "check_exr.py"] {
            let script = root.join("xtask/interop").join(check);
            step(
                Command::new(&python).arg(&script).arg(&out).current_dir(&root),
                &format!("{} {} {}", python.display(), script.display(), out.display()),
            )?;
        }
    }
    eprintln!("==> interop: every file read back by usd-core, OpenVDB and OpenEXR");
    Ok(())
}

/// Installs the readers (see the module documentation); returns the venv's Python.
fn install(work: &Path) -> Result<PathBuf> {
    let has_system = |module: &str| {
        Command::new(SYSTEM_PYTHON)
            .args(["-c", &format!("import {module}")])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    let venv_ok = Command::new(SYSTEM_PYTHON)
        .args(["-c", "import ensurepip, venv"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_system("pyopenvdb") || !has_system("numpy") || !venv_ok {
        eprintln!("==> apt-get install {}", APT_PACKAGES.join(" "));
        let root = Command::new("id").arg("-u").output().is_ok_and(|o| o.stdout.starts_with(b"0\n"));
        if !root {
            bail!(
                "OpenVDB's Python module is missing and installing it needs root: run `sudo apt-get \
                 install {}` (Debian 12), then `cargo xtask interop` again",
                APT_PACKAGES.join(" ")
            );
        }
        let mut update = Command::new("apt-get");
        update.args(["update", "-q"]).env("DEBIAN_FRONTEND", "noninteractive");
        step(&mut update, "apt-get update")?;
        let mut apt = Command::new("apt-get");
        apt.args(["install", "-y", "-q", "--no-install-recommends"])
            .args(APT_PACKAGES)
            .env("DEBIAN_FRONTEND", "noninteractive");
        step(&mut apt, &format!("apt-get install {}", APT_PACKAGES.join(" ")))?;
        if !has_system("pyopenvdb") {
            bail!("{SYSTEM_PYTHON} cannot import pyopenvdb after installing python3-openvdb");
        }
    }
    let venv = work.join("venv");
    let python = venv.join("bin/python");
    let stamp = venv.join("fireflake-packages.txt");
    let wanted = PIP_PACKAGES.join("\n");
    if std::fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str()) && python.exists() {
        return Ok(python);
    }
    eprintln!("==> {SYSTEM_PYTHON} -m venv --system-site-packages {}", venv.display());
    let _ = std::fs::remove_dir_all(&venv);
    step(
        Command::new(SYSTEM_PYTHON).args(["-m", "venv", "--system-site-packages"]).arg(&venv),
        "python3 -m venv",
    )?;
    eprintln!("==> pip install {}", PIP_PACKAGES.join(" "));
    step(
        Command::new(&python)
            .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check"])
            .args(PIP_PACKAGES),
        &format!("pip install {}", PIP_PACKAGES.join(" ")),
    )?;
    step(
        Command::new(&python).args(["-c", "import pxr.Usd, OpenEXR, pyopenvdb, numpy"]),
        "importing pxr, OpenEXR, pyopenvdb and numpy in the venv",
    )?;
    std::fs::write(&stamp, wanted).with_context(|| format!("cannot write {}", stamp.display()))?;
    Ok(python)
}

/// Runs `cmd`; an error names `what` when it cannot start or fails.
fn step(cmd: &mut Command, what: &str) -> Result<()> {
    let status = cmd.status().with_context(|| format!("cannot start `{what}`"))?;
    if !status.success() {
        bail!("`{what}` failed ({status})");
    }
    Ok(())
}

fn workspace_root() -> Result<PathBuf> {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    manifest.parent().map(Path::to_path_buf).context("xtask has no parent folder")
}
