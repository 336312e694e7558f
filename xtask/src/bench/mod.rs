//! `cargo xtask bench`: what fireflake does on this machine, in one table.
//!
//! Runs the criterion benches (`limits`, `fluid`, `sparks`), the measurements criterion
//! cannot make (`bench-probe`, a release binary of this package), the default scene end
//! to end, and the same for the 3D flame, sparks and scene, then writes `<target>/bench/report.md` and `<target>/bench/report.json`.
//! docs/bench.md describes every entry.

mod analysis;
mod report;
mod view;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::mem::size_of;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Instant, SystemTime};

use anyhow::{Context, Result, bail};
use serde_json::{Value, json};

use analysis::{
    count_label, fit_exponent, human_duration, median, median_seconds, scale_iterations, snake_case,
};
use report::{Entry, Target, VsLimit};

const HELP: &str = "\
cargo xtask bench [--quick] [--only SECTIONS] [--verbose]

Measures fireflake on this machine and prints one table; writes it as
<target>/bench/report.md and <target>/bench/report.json (docs/bench.md explains
every entry).

Sections (all by default):
  limits   machine limits: five-point stencil sweep, three-field bilinear gather
  fluid    fluid step and projection, MGPCG and Jacobi, 128^2 to 1024^2
  sparks   spark update at 10k, 100k, 1M sparks for paper and kim2017, phase shares,
           bytes per spark
  scene    the default 300-frame scene end to end, with and without frames, and one
           256^2 frame of 50,000 sparks drawn
  3d       the 128^3 fluid step and its bytes per cell, the paper spark update at 1M
           3D sparks, and rising-flame-3d (240 frames) end to end with frames
  export   the default scene with --export usd, vdb and exr against the same run
           without: the cost of each export on the run's wall clock
  view     frames per second of `fireflake view` on the default scene, in a window on
           a virtual X server (Xvfb, started and stopped here; not measured without it)

Options:
  --quick          a shorter run (under two minutes of measuring on two cores without
                   3d, about 1.5 more with it): short criterion sampling, no 1024^2
                   grid, Jacobi measured at 128^2 only, a 60-frame scene and a
                   24-frame 3D scene (neither judged against its full-length target)
  --only LIST      comma-separated sections, e.g. --only fluid,limits or --only 3d
  --verbose        show the output of every bench and run as it happens
  -h, --help       this text

The 256^2 fluid step, the 1M paper spark update and the default scene (2D) also run
on one thread (RAYON_NUM_THREADS=1, --threads 1), for the speed-up of all threads.
Timings are wall clock on a machine that may be doing other work: rerun for steadier
numbers. A full run takes about six minutes on two cores without 3d, half of it Jacobi
at 256^2; 3d adds about three.";

/// Criterion benchmark ids (`group/function/parameter`).
fn id(group: &str, function: &str, param: impl std::fmt::Display) -> String {
    format!("{group}/{function}/{param}")
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Sections {
    limits: bool,
    fluid: bool,
    sparks: bool,
    scene: bool,
    /// `3d`: the 3D flame, sparks and scene.
    d3: bool,
    /// `export`: the default scene with each export format.
    export: bool,
    /// `view`: the live window's frame rate.
    view: bool,
}

impl Sections {
    const ALL: Self =
        Self { limits: true, fluid: true, sparks: true, scene: true, d3: true, export: true, view: true };
    const NONE: Self = Self {
        limits: false,
        fluid: false,
        sparks: false,
        scene: false,
        d3: false,
        export: false,
        view: false,
    };

    fn parse(list: &str) -> Result<Self> {
        let mut s = Self::NONE;
        for part in list.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            match part {
                "limits" => s.limits = true,
                "fluid" => s.fluid = true,
                "sparks" => s.sparks = true,
                "scene" => s.scene = true,
                "3d" => s.d3 = true,
                "export" => s.export = true,
                "view" => s.view = true,
                other => {
                    bail!(
                        "unknown section `{other}` (expected limits, fluid, sparks, scene, 3d, export, view)"
                    )
                }
            }
        }
        if s == Self::NONE {
            bail!("--only needs at least one section (limits, fluid, sparks, scene, 3d, export, view)");
        }
        Ok(s)
    }
}

/// What one invocation measures.
#[derive(Debug, Clone)]
struct Plan {
    quick: bool,
    sections: Sections,
    verbose: bool,
    /// MGPCG sizes (criterion and probe).
    fluid_sizes: Vec<usize>,
    /// Sizes where Jacobi is run (single solves in the probe); the rest are estimated.
    jacobi_sizes: Vec<usize>,
    spark_sizes: Vec<usize>,
    /// Steps the probe accumulates phase times over.
    spark_steps: usize,
    /// Frames of the default scene; `None` runs the scene's own 300.
    frames: Option<usize>,
    /// Frames of the 3D scene; `None` runs the scene's own 240.
    frames_3d: Option<usize>,
}

impl Plan {
    fn parse(args: &[String]) -> Result<Option<Self>> {
        let mut quick = false;
        let mut verbose = false;
        let mut sections = Sections::ALL;
        let mut it = args.iter();
        while let Some(a) = it.next() {
            match a.as_str() {
                "--quick" => quick = true,
                "--verbose" | "-v" => verbose = true,
                "--only" => {
                    let list = it.next().context("--only needs a list, e.g. --only fluid,sparks")?;
                    sections = Sections::parse(list)?;
                }
                s if s.starts_with("--only=") => sections = Sections::parse(&s["--only=".len()..])?,
                "-h" | "--help" | "help" => return Ok(None),
                other => bail!("unknown option `{other}`; see `cargo xtask bench --help`"),
            }
        }
        Ok(Some(Self::new(quick, sections, verbose)))
    }

    fn new(quick: bool, sections: Sections, verbose: bool) -> Self {
        Self {
            quick,
            sections,
            verbose,
            fluid_sizes: if quick { vec![128, 256, 512] } else { vec![128, 256, 512, 1024] },
            jacobi_sizes: if quick { vec![128] } else { vec![128, 256] },
            spark_sizes: vec![10_000, 100_000, 1_000_000],
            spark_steps: if quick { 8 } else { 24 },
            frames: quick.then_some(60),
            frames_3d: quick.then_some(QUICK_FRAMES_3D),
        }
    }

    /// Criterion's timing options.
    fn criterion_args(&self) -> Vec<&'static str> {
        if self.quick {
            vec!["--warm-up-time", "0.3", "--measurement-time", "1", "--noplot"]
        } else {
            vec!["--warm-up-time", "1", "--measurement-time", "3", "--noplot"]
        }
    }

    fn frames_label(&self) -> usize {
        self.frames.unwrap_or(DEFAULT_FRAMES)
    }

    fn frames_3d_label(&self) -> usize {
        self.frames_3d.unwrap_or(DEFAULT_FRAMES_3D)
    }
}

/// Frames of the default scene.
const DEFAULT_FRAMES: usize = 300;
/// The built-in 3D scene `cargo xtask bench` runs.
const SCENE_3D: &str = "rising-flame-3d";
/// Frames of [`SCENE_3D`].
const DEFAULT_FRAMES_3D: usize = 240;
/// Frames of [`SCENE_3D`] under `--quick`.
const QUICK_FRAMES_3D: usize = 24;
/// Grid cells along each axis of the 3D fluid step (`fluid_step_3d_128`).
const FLUID_3D_N: usize = 128;
/// 3D sparks of the `spark_update_3d` bench.
const SPARKS_3D_N: usize = 1_000_000;
/// Criterion id of the 2D frame of 50,000 sparks in `crates/fireflake/benches/render.rs`.
const RENDER_50K_ID: &str = "render/frame_256px_50k_sparks";
/// Criterion id of the 3D fluid step in `crates/ff-fluid/benches/fluid.rs`.
const FLUID_STEP_3D_ID: &str = "fluid_step_3d_128";

/// Criterion id of the 3D spark update in `crates/ff-sim/benches/sparks.rs`.
fn spark_3d_id() -> String {
    id("spark_update_3d", "paper", SPARKS_3D_N)
}

/// One run of the default scene.
#[derive(Debug, Clone)]
struct SceneRun {
    /// Wall clock of the whole `fireflake run` process.
    wall_s: f64,
    frames: usize,
    threads: Option<usize>,
    /// The run's `run.json`.
    run_json: Value,
}

/// Everything measured, keyed as it came.
#[derive(Debug, Default)]
struct Measured {
    /// Threads of rayon's pool in the probe (the count every "all threads" result used).
    threads: Option<usize>,
    /// Criterion medians in seconds, all threads.
    crit: BTreeMap<String, f64>,
    /// Criterion medians in seconds, one thread.
    crit_1t: BTreeMap<String, f64>,
    fluid: Option<Value>,
    /// `bench-probe substeps`: the policies' errors against four times the substeps.
    substeps: Option<Value>,
    sparks: Option<Value>,
    memory: Option<Value>,
    scene: Option<SceneRun>,
    scene_no_render: Option<SceneRun>,
    scene_1t: Option<SceneRun>,
    /// `bench-probe fluid3d`: the warm 3D flame's iterations and bytes.
    fluid_3d: Option<Value>,
    /// `bench-probe sparks3d`: the 3D spark update's phases.
    sparks_3d: Option<Value>,
    scene_3d: Option<SceneRun>,
    /// `export`: the default scene without exports, then with each format (name, run).
    export_base: Option<SceneRun>,
    exports: Vec<(&'static str, SceneRun)>,
    /// `view`: the window's frame rate, or why it was not measured.
    view: Option<view::ViewRun>,
    build_s: f64,
    measure_s: f64,
}

/// One criterion bench run: the bench, a filter, the ids it must produce.
#[derive(Clone, Copy)]
struct CriterionRun<'a> {
    package: &'a str,
    bench: &'a str,
    filter: &'a str,
    ids: &'a [String],
    one_thread: bool,
}

/// Paths and the cargo to run.
struct Ctx {
    root: PathBuf,
    target: PathBuf,
    out: PathBuf,
    cargo: String,
    verbose: bool,
    step: usize,
}

impl Ctx {
    fn new(verbose: bool) -> Result<Self> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .context("xtask lives in the workspace")?
            .to_path_buf();
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let target = target_dir(&cargo, &root)?;
        let out = target.join("bench");
        std::fs::create_dir_all(out.join("logs"))
            .with_context(|| format!("could not create {}", out.display()))?;
        Ok(Self { root, target, out, cargo, verbose, step: 0 })
    }

    /// Runs `cmd` with its output in a log file (on the terminal too with --verbose);
    /// returns its stdout when `capture_stdout` (stdout is then kept out of the log).
    fn run(&mut self, what: &str, cmd: &mut Command, capture_stdout: bool) -> Result<String> {
        self.step += 1;
        let log = self.out.join("logs").join(format!("{:02}-{}.log", self.step, slug(what)));
        eprintln!("==> {what}");
        let t0 = Instant::now();
        cmd.current_dir(&self.root);
        let file =
            std::fs::File::create(&log).with_context(|| format!("could not create {}", log.display()))?;
        if self.verbose {
            cmd.stderr(Stdio::inherit());
        } else {
            cmd.stderr(file.try_clone().context("could not share the log file")?);
        }
        if capture_stdout {
            cmd.stdout(Stdio::piped());
        } else if self.verbose {
            cmd.stdout(Stdio::inherit());
        } else {
            cmd.stdout(file);
        }
        let output = cmd.output().with_context(|| format!("could not start {what}"))?;
        if !output.status.success() {
            let text = std::fs::read_to_string(&log).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(25).collect();
            let tail: Vec<&str> = tail.into_iter().rev().collect();
            bail!("{what} failed ({}); log: {}\n{}", output.status, log.display(), tail.join("\n"));
        }
        eprintln!("    {:.1} s", t0.elapsed().as_secs_f64());
        Ok(String::from_utf8_lossy(&output.stdout).into_owned())
    }

    fn cargo(&self, args: &[&str]) -> Command {
        let mut c = Command::new(&self.cargo);
        c.args(args);
        c
    }

    fn criterion_home(&self, one_thread: bool) -> PathBuf {
        self.target.join(if one_thread { "criterion-1t" } else { "criterion" })
    }

    /// Runs one criterion bench and reads the median of each of its ids.
    fn criterion(
        &mut self,
        plan: &Plan,
        run: &CriterionRun<'_>,
        into: &mut BTreeMap<String, f64>,
    ) -> Result<()> {
        let CriterionRun { package, bench, filter, ids, one_thread } = *run;
        let home = self.criterion_home(one_thread);
        let started = SystemTime::now();
        let mut args = vec!["bench", "--quiet", "-p", package, "--bench", bench, "--"];
        args.extend(plan.criterion_args());
        args.push(filter);
        let mut cmd = self.cargo(&args);
        cmd.env("CRITERION_HOME", &home);
        if one_thread {
            cmd.env("RAYON_NUM_THREADS", "1");
        }
        let what = format!("criterion {bench}{}: {filter}", if one_thread { " (1 thread)" } else { "" });
        self.run(&what, &mut cmd, false)?;
        for id in ids {
            let path = home.join(id).join("new").join("estimates.json");
            let meta =
                std::fs::metadata(&path).with_context(|| format!("criterion wrote no {}", path.display()))?;
            let fresh = meta.modified().ok().is_none_or(|m| m >= started - std::time::Duration::from_secs(2));
            if !fresh {
                bail!("{} is from an earlier run: criterion did not run `{id}`", path.display());
            }
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("could not read {}", path.display()))?;
            into.insert(id.clone(), median_seconds(&text).with_context(|| path.display().to_string())?);
        }
        Ok(())
    }

    fn probe(&mut self, what: &str, args: &[String], one_thread: bool) -> Result<Value> {
        let mut cmd = Command::new(
            self.target.join("release").join(format!("bench-probe{}", std::env::consts::EXE_SUFFIX)),
        );
        cmd.args(args);
        if one_thread {
            cmd.env("RAYON_NUM_THREADS", "1");
        }
        let out = self.run(what, &mut cmd, true)?;
        let line = out.lines().rev().find(|l| l.starts_with('{')).context("bench-probe printed no JSON")?;
        serde_json::from_str(line).context("bench-probe printed bad JSON")
    }

    /// `fireflake run` with `extra` into `work/<name>`, for `frames` (`None`: the scene's
    /// own `own_frames`).
    fn scene(
        &mut self,
        name: &str,
        extra: &[&str],
        (frames, own_frames): (Option<usize>, usize),
        threads: Option<usize>,
    ) -> Result<SceneRun> {
        let dir = self.out.join("work").join(name);
        if dir.exists() {
            std::fs::remove_dir_all(&dir).with_context(|| format!("could not clear {}", dir.display()))?;
        }
        let bin = self.target.join("release").join(format!("fireflake{}", std::env::consts::EXE_SUFFIX));
        let mut cmd = Command::new(&bin);
        cmd.args(["run", "--quiet", "--force", "--out"]).arg(&dir).args(extra);
        if let Some(f) = frames {
            cmd.args(["--frames", &f.to_string()]);
        }
        let frames = frames.unwrap_or(own_frames);
        if let Some(t) = threads {
            cmd.args(["--threads", &t.to_string()]);
        }
        let t0 = Instant::now();
        let scene = extra.first().filter(|a| !a.starts_with('-')).copied().unwrap_or("default scene");
        self.run(&format!("fireflake run {scene}: {name} ({frames} frames)"), &mut cmd, false)?;
        let wall_s = t0.elapsed().as_secs_f64();
        let path = dir.join("run.json");
        let text =
            std::fs::read_to_string(&path).with_context(|| format!("could not read {}", path.display()))?;
        let run_json: Value =
            serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
        // The frames are not needed once timed.
        let _ = std::fs::remove_dir_all(&dir);
        Ok(SceneRun { wall_s, frames, threads, run_json })
    }
}

fn slug(s: &str) -> String {
    let mut out = String::new();
    for c in s.chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c.to_ascii_lowercase());
        } else if !out.ends_with('-') {
            out.push('-');
        }
    }
    out.trim_matches('-').chars().take(60).collect()
}

/// The workspace's target directory, as cargo sees it (CARGO_TARGET_DIR, config, or
/// `<workspace>/target`).
fn target_dir(cargo: &str, root: &Path) -> Result<PathBuf> {
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--no-deps"])
        .current_dir(root)
        .stderr(Stdio::inherit())
        .output()
        .context("could not run `cargo metadata`")?;
    if !out.status.success() {
        bail!("`cargo metadata` failed ({})", out.status);
    }
    let v: Value = serde_json::from_slice(&out.stdout).context("`cargo metadata` printed bad JSON")?;
    let dir = v["target_directory"].as_str().context("`cargo metadata` names no target directory")?;
    Ok(PathBuf::from(dir))
}

pub(crate) fn run(args: &[String]) -> Result<()> {
    let Some(plan) = Plan::parse(args)? else {
        println!("{HELP}");
        return Ok(());
    };
    let mut ctx = Ctx::new(plan.verbose)?;
    let mut m = Measured::default();
    let mut failures: Vec<String> = Vec::new();
    let s = plan.sections;

    // Build everything first, so the measuring phase times no compiler.
    let t0 = Instant::now();
    if s.scene || s.d3 || s.export || s.view {
        ctx.run(
            "build fireflake (release)",
            &mut ctx.cargo(&["build", "--release", "-p", "fireflake"]),
            false,
        )?;
    }
    if s.fluid || s.sparks || s.d3 {
        let mut c = ctx.cargo(&["build", "--release", "-p", "xtask", "--bin", "bench-probe"]);
        ctx.run("build bench-probe (release)", &mut c, false)?;
    }
    let mut benches = vec!["bench", "--no-run", "--quiet"];
    for (on, pkg, bench) in [
        (s.limits, "ff-grid", "limits"),
        (s.fluid || s.d3, "ff-fluid", "fluid"),
        (s.sparks || s.d3, "ff-sim", "sparks"),
        (s.scene, "fireflake", "render"),
    ] {
        if on {
            benches.extend(["-p", pkg, "--bench", bench]);
        }
    }
    if benches.len() > 3 {
        ctx.run("build benches", &mut ctx.cargo(&benches), false)?;
    }
    m.build_s = t0.elapsed().as_secs_f64();

    let t0 = Instant::now();
    let mut attempt = |what: &str, r: Result<()>| {
        if let Err(e) = r {
            eprintln!("warning: {what}: {e:#}");
            failures.push(format!("{what}: {e:#}"));
        }
    };
    if s.limits {
        let ids = vec![
            id("limits", "stencil_sweep", 1024),
            id("limits", "stencil_sweep", 2048),
            id("limits", "gather3", "random"),
            id("limits", "gather3", "sorted"),
        ];
        let run = CriterionRun {
            package: "ff-grid",
            bench: "limits",
            filter: "^limits/",
            ids: &ids,
            one_thread: false,
        };
        let r = ctx.criterion(&plan, &run, &mut m.crit);
        attempt("limits", r);
    }
    if s.fluid {
        let sizes = plan.fluid_sizes.iter().map(ToString::to_string).collect::<Vec<_>>().join("|");
        let split: Vec<usize> =
            SPLIT_SIZES.iter().copied().filter(|n| plan.fluid_sizes.contains(n)).collect();
        let split_sizes = split.iter().map(ToString::to_string).collect::<Vec<_>>().join("|");
        let filter = format!("^((fluid_step|projection)/mgpcg/({sizes})|fluid_step_split/({split_sizes}))$");
        let mut ids: Vec<String> = ["fluid_step", "projection"]
            .iter()
            .flat_map(|g| plan.fluid_sizes.iter().map(move |&n| id(g, "mgpcg", n)))
            .collect();
        ids.extend(split.iter().map(|n| format!("fluid_step_split/{n}")));
        let run = CriterionRun {
            package: "ff-fluid",
            bench: "fluid",
            filter: &filter,
            ids: &ids,
            one_thread: false,
        };
        let r = ctx.criterion(&plan, &run, &mut m.crit);
        attempt("fluid benches", r);
        let ids = [id("fluid_step", "mgpcg", 256)];
        let run = CriterionRun { filter: "^fluid_step/mgpcg/256$", ids: &ids, one_thread: true, ..run };
        let r = ctx.criterion(&plan, &run, &mut m.crit_1t);
        attempt("fluid bench, one thread", r);
        let join = |v: &[usize]| v.iter().map(ToString::to_string).collect::<Vec<_>>().join(",");
        let args = vec!["fluid".into(), join(&plan.fluid_sizes), join(&plan.jacobi_sizes), "1".into()];
        match ctx.probe("bench-probe fluid (iterations, Jacobi)", &args, false) {
            Ok(v) => {
                m.threads = v["threads"].as_u64().map(|t| t as usize);
                m.fluid = Some(v);
            }
            Err(e) => attempt("fluid probe", Err(e)),
        }
        let scene_steps = if plan.quick { 60 } else { 150 };
        let args = vec!["substeps".into(), "256".into(), POLICY_STEPS.to_string(), scene_steps.to_string()];
        match ctx.probe("bench-probe substeps (accuracy of the substepping policies)", &args, false) {
            Ok(v) => m.substeps = Some(v),
            Err(e) => attempt("substeps probe", Err(e)),
        }
    }
    if s.sparks {
        let ids: Vec<String> = ["paper", "kim2017"]
            .iter()
            .flat_map(|me| plan.spark_sizes.iter().map(move |&n| id("spark_update", me, n)))
            .collect();
        let run = CriterionRun {
            package: "ff-sim",
            bench: "sparks",
            filter: "^spark_update/",
            ids: &ids,
            one_thread: false,
        };
        let r = ctx.criterion(&plan, &run, &mut m.crit);
        attempt("spark benches", r);
        let ids = [id("spark_update", "paper", 1_000_000)];
        let run = CriterionRun { filter: "^spark_update/paper/1000000$", ids: &ids, one_thread: true, ..run };
        let r = ctx.criterion(&plan, &run, &mut m.crit_1t);
        attempt("spark bench, one thread", r);
        let sizes = plan.spark_sizes.iter().map(ToString::to_string).collect::<Vec<_>>().join(",");
        let args = vec!["sparks".into(), sizes, plan.spark_steps.to_string()];
        match ctx.probe("bench-probe sparks (phase shares)", &args, false) {
            Ok(v) => {
                m.threads = m.threads.or(v["threads"].as_u64().map(|t| t as usize));
                m.sparks = Some(v);
            }
            Err(e) => attempt("spark probe", Err(e)),
        }
        match ctx.probe("bench-probe memory (1M sparks)", &["memory".into(), "1000000".into()], false) {
            Ok(v) => m.memory = Some(v),
            Err(e) => attempt("memory probe", Err(e)),
        }
    }
    if s.scene {
        let ids = [RENDER_50K_ID.to_owned()];
        let filter = format!("^{RENDER_50K_ID}$");
        let run = CriterionRun {
            package: "fireflake",
            bench: "render",
            filter: &filter,
            ids: &ids,
            one_thread: false,
        };
        let r = ctx.criterion(&plan, &run, &mut m.crit);
        attempt("render bench", r);
        let frames = (plan.frames, DEFAULT_FRAMES);
        match ctx.scene("render", &[], frames, None) {
            Ok(r) => m.scene = Some(r),
            Err(e) => attempt("default scene", Err(e)),
        }
        match ctx.scene("no-render", &["--no-render"], frames, None) {
            Ok(r) => m.scene_no_render = Some(r),
            Err(e) => attempt("default scene without frames", Err(e)),
        }
        match ctx.scene("render-1t", &[], frames, Some(1)) {
            Ok(r) => m.scene_1t = Some(r),
            Err(e) => attempt("default scene, one thread", Err(e)),
        }
    }
    if s.d3 {
        let ids = [FLUID_STEP_3D_ID.to_owned(), format!("{FLUID_STEP_3D_ID}_split")];
        let filter = format!("^{FLUID_STEP_3D_ID}(_split)?$");
        let run = CriterionRun {
            package: "ff-fluid",
            bench: "fluid",
            filter: &filter,
            ids: &ids,
            one_thread: false,
        };
        let r = ctx.criterion(&plan, &run, &mut m.crit);
        attempt("3D fluid bench", r);
        let args = vec!["fluid3d".into(), FLUID_3D_N.to_string()];
        match ctx.probe("bench-probe fluid3d (iterations, bytes per cell)", &args, false) {
            Ok(v) => {
                m.threads = m.threads.or(v["threads"].as_u64().map(|t| t as usize));
                m.fluid_3d = Some(v);
            }
            Err(e) => attempt("3D fluid probe", Err(e)),
        }
        let ids = [spark_3d_id()];
        let filter = format!("^{}$", ids[0]);
        let run = CriterionRun {
            package: "ff-sim",
            bench: "sparks",
            filter: &filter,
            ids: &ids,
            one_thread: false,
        };
        let r = ctx.criterion(&plan, &run, &mut m.crit);
        attempt("3D spark bench", r);
        let args = vec!["sparks3d".into(), SPARKS_3D_N.to_string(), plan.spark_steps.to_string()];
        match ctx.probe("bench-probe sparks3d (phase shares)", &args, false) {
            Ok(v) => {
                m.threads = m.threads.or(v["threads"].as_u64().map(|t| t as usize));
                m.sparks_3d = Some(v);
            }
            Err(e) => attempt("3D spark probe", Err(e)),
        }
        match ctx.scene("render-3d", &[SCENE_3D], (plan.frames_3d, DEFAULT_FRAMES_3D), None) {
            Ok(r) => m.scene_3d = Some(r),
            Err(e) => attempt("3D scene", Err(e)),
        }
    }
    if s.export {
        // Rounds of the base run and each export, interleaved, so that every run of a
        // round sees the same machine; each entry compares medians over the rounds.
        let frames = (plan.frames, DEFAULT_FRAMES);
        let mut base = Vec::new();
        let mut with: Vec<Vec<SceneRun>> = vec![Vec::new(); EXPORT_FORMATS.len()];
        for round in 0..EXPORT_ROUNDS {
            match ctx.scene(&format!("export-base-{round}"), &[], frames, None) {
                Ok(r) => base.push(r),
                Err(e) => attempt("default scene, no export", Err(e)),
            }
            for (format, runs) in EXPORT_FORMATS.iter().zip(&mut with) {
                match ctx.scene(&format!("export-{format}-{round}"), &["--export", format], frames, None) {
                    Ok(r) => runs.push(r),
                    Err(e) => attempt(&format!("default scene, --export {format}"), Err(e)),
                }
            }
        }
        m.export_base = median_run(base);
        for (format, runs) in EXPORT_FORMATS.iter().zip(with) {
            if let Some(r) = median_run(runs) {
                m.exports.push((format, r));
            }
        }
    }
    if s.view {
        let bin = ctx.target.join("release").join(format!("fireflake{}", std::env::consts::EXE_SUFFIX));
        match view::measure(&bin, plan.quick) {
            Ok(r) => m.view = Some(r),
            Err(e) => attempt("view", Err(e)),
        }
    }
    m.measure_s = t0.elapsed().as_secs_f64();
    if m.threads.is_none() {
        m.threads = std::env::var("RAYON_NUM_THREADS")
            .ok()
            .and_then(|s| s.parse().ok())
            .filter(|&n: &usize| n > 0)
            .or_else(|| std::thread::available_parallelism().ok().map(usize::from));
    }

    let entries = entries(&plan, &m);
    let md = markdown(&plan, &m, &entries);
    println!("\n{md}");
    let md_path = ctx.out.join("report.md");
    let json_path = ctx.out.join("report.json");
    std::fs::write(&md_path, &md).with_context(|| format!("could not write {}", md_path.display()))?;
    std::fs::write(&json_path, report::to_json(&entries) + "\n")
        .with_context(|| format!("could not write {}", json_path.display()))?;
    eprintln!("==> wrote {} and {}", md_path.display(), json_path.display());
    eprintln!("    measuring took {:.0} s (building {:.0} s)", m.measure_s, m.build_s);
    if !failures.is_empty() {
        bail!("{} part(s) failed; the report leaves them out:\n  {}", failures.len(), failures.join("\n  "));
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// From measurements to entries.

/// The limits the pipeline is compared with.
struct Limits {
    /// Stencil cells per second out of cache (2048^2, else 1024^2).
    stencil: Option<f64>,
    /// Sorted three-field gather samples per second.
    gather_sorted: Option<f64>,
}

impl Limits {
    fn of(m: &Measured) -> Self {
        let stencil = [2048usize, 1024]
            .iter()
            .find_map(|&n| m.crit.get(&id("limits", "stencil_sweep", n)).map(|t| (n * n) as f64 / t));
        let gather_sorted = m.crit.get(&id("limits", "gather3", "sorted")).map(|t| GATHER_SAMPLES / t);
        Self { stencil, gather_sorted }
    }

    /// A time over `cells` as equivalent stencil sweeps.
    fn sweeps(&self, seconds: f64, cells: usize) -> Option<VsLimit> {
        self.stencil.map(|r| VsLimit::Sweeps(seconds * r / cells as f64))
    }

    fn of_gather(&self, rate: f64) -> Option<VsLimit> {
        self.gather_sorted.map(|g| VsLimit::Fraction { value: rate / g, what: "sorted gather" })
    }
}

/// Samples of one `limits/gather3` iteration.
const GATHER_SAMPLES: f64 = 1_000_000.0;

/// The fluid step at 256^2: at most this many ms.
const TARGET_STEP_256_MS: f64 = 2.0;
/// Sizes whose step is also timed under the previous policy (`fluid_step_split/<n>`).
const SPLIT_SIZES: [usize; 2] = [256, 1024];
/// Steps of flame after which `substep_policy_error` compares the policies.
const POLICY_STEPS: usize = 100;
/// The 1024^2 step: at most this many times the 256^2 one.
const TARGET_STEP_RATIO: f64 = 20.0;
/// `paper` at 1M sparks: at least this many spark-steps per second.
const TARGET_SPARK_RATE: f64 = 30e6;

/// The `paper` 3D spark update at 1M sparks, spark-steps per second (at least).
const TARGET_SPARK_RATE_3D: f64 = 15e6;
/// The default scene, 300 frames rendered: at most this many seconds.
const TARGET_SCENE_S: f64 = 3.0;
/// A 256^2 frame of 50,000 sparks: at most this many ms.
const TARGET_RENDER_50K_MS: f64 = 15.0;
/// The 128^3 fluid step: at most this many ms.
const TARGET_STEP_3D_128_MS: f64 = 100.0;
/// The 3D scene, 240 frames rendered: at most this many seconds.
const TARGET_SCENE_3D_S: f64 = 60.0;
/// The 128^3 flame: at most this many bytes per cell.
const TARGET_BYTES_PER_CELL_3D: f64 = 120.0;

/// Per-spark bytes `Simulation` keeps besides the spark columns and the force scratch:
/// the cull mask and dispersed flags (`bool`), the pre-force velocities (`Vector`), the
/// sort order (`u32`), the reorder scratch (one `u64`, `Vector`, `f32`, `SparkKind` and
/// `bool` buffer), and the fused pass's new positions and velocities (two `Vector`s).
const SIM_SCRATCH_BYTES_PER_SPARK: usize = 2 * size_of::<bool>()
    + 2 * size_of::<ff_grid::Vector>()
    + size_of::<ff_grid::Vector>()
    + size_of::<u32>()
    + size_of::<u64>()
    + size_of::<ff_grid::Vector>()
    + size_of::<f32>()
    + size_of::<ff_forces::SparkKind>()
    + size_of::<bool>();

fn probe_row(fluid: &Value, n: usize) -> Option<&Value> {
    fluid["sizes"].as_array()?.iter().find(|r| r["n"].as_u64() == Some(n as u64))
}

fn entries(plan: &Plan, m: &Measured) -> Vec<Entry> {
    let mut out = Vec::new();
    let limits = Limits::of(m);
    let threads = m.threads.unwrap_or(1);
    limit_entries(m, &mut out);
    fluid_entries(plan, m, &limits, threads, &mut out);
    spark_entries(plan, m, &limits, threads, &mut out);
    scene_entries(plan, m, threads, &mut out);
    entries_3d(plan, m, &limits, &mut out);
    export_entries(m, &mut out);
    view::entries(m.view.as_ref(), threads, &mut out);
    out.push(Entry {
        value: None,
        unit: "",
        note: "no allocation in a warm step: proven by tests/alloc.rs (cargo test -p fireflake-tests --test alloc)"
            .into(),
        ..Entry::new("no_alloc_warm_step", 0.0, "")
    });
    out.push(
        Entry::new("threads", threads as f64, "threads").note("rayon's pool in every all-threads result"),
    );
    out.push(
        Entry::new("bench_measure_s", m.measure_s, "s").note("this run's measuring, compilation excluded"),
    );
    out
}

fn limit_entries(m: &Measured, out: &mut Vec<Entry>) {
    for n in [1024usize, 2048] {
        if let Some(&t) = m.crit.get(&id("limits", "stencil_sweep", n)) {
            let rate = (n * n) as f64 / t;
            out.push(
                Entry::new(format!("limit_stencil_cells_per_s_{n}"), rate, "cells/s")
                    .note(format!("five-point stencil sweep, {n}^2 f32")),
            );
            out.push(
                Entry::new(format!("limit_stencil_gb_per_s_{n}"), rate * 8.0 / 1e9, "GB/s")
                    .note("4 B read + 4 B written per cell"),
            );
        }
    }
    for order in ["random", "sorted"] {
        if let Some(&t) = m.crit.get(&id("limits", "gather3", order)) {
            out.push(
                Entry::new(format!("limit_gather3_per_s_{order}"), GATHER_SAMPLES / t, "samples/s")
                    .note(format!("3 bilinear f32 fields of 256^2 per sample, {order} positions")),
            );
        }
    }
}

fn fluid_entries(plan: &Plan, m: &Measured, limits: &Limits, threads: usize, out: &mut Vec<Entry>) {
    let probe = m.fluid.as_ref();
    let row = |n: usize| probe.and_then(|p| probe_row(p, n));
    let mut step_pts = Vec::new();
    let mut proj_pts = Vec::new();
    for &n in &plan.fluid_sizes {
        let cells = n * n;
        let r = row(n);
        if let Some(&t) = m.crit.get(&id("fluid_step", "mgpcg", n)) {
            step_pts.push((cells as f64, t));
            let mut e = Entry::new(format!("fluid_step_ms_{n}"), t * 1e3, "ms").vs(limits.sweeps(t, cells));
            let mut note = format!("MGPCG step, warm, {n}^2");
            if let Some(r) = r {
                let it = r["mgpcg"]["step_iterations"].as_f64().unwrap_or(f64::NAN);
                let sub = r["mgpcg"]["step_substeps"].as_f64().unwrap_or(f64::NAN);
                let _ = write!(note, "; {it:.1} pressure iterations over {sub:.1} substeps");
            }
            e = e.note(note);
            if n == 256 {
                e = e.target(Target::at_most(TARGET_STEP_256_MS));
            }
            out.push(e);
        }
        if let Some(it) = r.and_then(|r| r["mgpcg"]["step_iterations"].as_f64()) {
            out.push(
                Entry::new(format!("fluid_step_iters_{n}"), it, "iterations").note("MGPCG, mean per step"),
            );
        }
        if let Some(&t) = m.crit.get(&id("projection", "mgpcg", n)) {
            proj_pts.push((cells as f64, t));
            out.push(
                Entry::new(format!("projection_ms_{n}"), t * 1e3, "ms")
                    .vs(limits.sweeps(t, cells))
                    .note(format!("MGPCG, from zero pressure to 1e-6, {n}^2")),
            );
        }
        if let Some(it) = r.and_then(|r| r["mgpcg"]["projection_iterations"].as_f64()) {
            out.push(Entry::new(format!("projection_iters_{n}"), it, "iterations").note("MGPCG, from zero"));
        }
    }

    // Jacobi: measured where it ran, estimated from the largest measured size elsewhere.
    let sweep_s = |n: usize| row(n).and_then(|r| r["jacobi_sweep_s"].as_f64());
    let measured: Vec<(usize, &Value)> = plan
        .jacobi_sizes
        .iter()
        .filter_map(|&n| row(n).and_then(|r| r.get("jacobi").map(|j| (n, j))))
        .collect();
    let mut jacobi_sizes: Vec<usize> = plan.fluid_sizes.iter().chain(&plan.jacobi_sizes).copied().collect();
    jacobi_sizes.sort_unstable();
    jacobi_sizes.dedup();
    let iter_exponent = |key: &str| {
        let pts: Vec<(f64, f64)> =
            measured.iter().filter_map(|(n, j)| j[key].as_f64().map(|i| (*n as f64, i))).collect();
        fit_exponent(&pts)
    };
    for &n in &jacobi_sizes {
        let cells = n * n;
        if let Some(s) = sweep_s(n) {
            out.push(
                Entry::new(format!("jacobi_sweep_ms_{n}"), s * 1e3, "ms")
                    .vs(limits.sweeps(s, cells))
                    .note(format!("one Jacobi sweep (f64) with its share of residual checks, {n}^2")),
            );
        }
        for (kind, prefix, what) in [
            ("step", "fluid_step_jacobi", "warm step"),
            ("projection", "projection_jacobi", "projection from zero"),
        ] {
            let iters_key = format!("{kind}_iterations");
            // (ms, iterations, the measured size it was estimated from, note)
            let (ms, iters, from, note) = if let Some((_, j)) = measured.iter().find(|(k, _)| *k == n) {
                let times: Vec<f64> = j[format!("{kind}_s")]
                    .as_array()
                    .map(|a| a.iter().filter_map(Value::as_f64).collect())
                    .unwrap_or_default();
                let (Some(t), Some(it)) = (median(&times), j[&iters_key].as_f64()) else { continue };
                let runs = if times.len() == 1 {
                    "one run".to_owned()
                } else {
                    format!("median of {} runs", times.len())
                };
                let mut note = format!("Jacobi {what}, {n}^2, {runs} (too slow for criterion's ten samples)");
                if let Some(s) = sweep_s(n) {
                    let _ = write!(note, "; iterations x sweep cost gives {:.0} ms", it * s * 1e3);
                }
                (t * 1e3, it, None, note)
            } else {
                let Some(&(r, j)) = measured.iter().rev().find(|(k, _)| *k < n) else { continue };
                let (Some(it_ref), Some(s)) = (j[&iters_key].as_f64(), sweep_s(n)) else { continue };
                let it = scale_iterations(it_ref, r, n);
                let note = format!(
                    "estimated ({}): {it_ref:.0} iterations at {r}^2 x ({n}/{r})^2, x {:.3} ms per sweep measured \
                     at {n}^2",
                    human_duration(it * s),
                    s * 1e3
                );
                (it * s * 1e3, it, Some(r), note)
            };
            let estimated = from.is_some();
            let mut e = Entry::new(format!("{prefix}_ms_{n}"), ms, "ms")
                .vs(limits.sweeps(ms * 1e-3, cells))
                .note(note);
            let mut ei = Entry::new(format!("{prefix}_iters_{n}"), iters, "iterations")
                .note(format!("Jacobi {what}, {n}^2, to 1e-6"));
            if let Some(r) = from {
                e = e.estimated();
                ei = ei.estimated().note(format!("estimated: measured at {r}^2, scaled by (n/{r})^2"));
                if let Some(p) = iter_exponent(&iters_key) {
                    ei = ei.extra("measured_iteration_exponent", json!(p));
                }
            }
            out.push(e);
            out.push(ei);
            if kind == "step"
                && let Some(&t) = m.crit.get(&id("fluid_step", "mgpcg", n))
            {
                let mut s = Entry::new(format!("mgpcg_speedup_step_{n}"), ms * 1e-3 / t, "x")
                    .note("Jacobi step time over MGPCG step time, same flame and residual");
                if estimated {
                    s = s.estimated();
                }
                out.push(s);
            }
        }
    }

    let planned =
        |n: usize| plan.fluid_sizes.contains(&n).then(|| m.crit.get(&id("fluid_step", "mgpcg", n))).flatten();
    if let (Some(&a), Some(&b)) = (planned(1024), planned(256)) {
        out.push(
            Entry::new("fluid_step_ratio_1024_256", a / b, "x")
                .target(Target::at_most(TARGET_STEP_RATIO))
                .note("1024^2 step over 256^2 step (16x the cells)"),
        );
        // The same ratio per substep: the CFL rule takes more substeps at the finer grid
        // for the same dt, and this separates that from the cost of one substep.
        let substeps =
            |n: usize| row(n).and_then(|r| r["mgpcg"]["step_substeps"].as_f64()).filter(|s| *s > 0.0);
        if let (Some(sa), Some(sb)) = (substeps(1024), substeps(256)) {
            out.push(Entry::new("fluid_substep_ratio_1024_256", (a / sa) / (b / sb), "x").note(format!(
                "1024^2 substep over 256^2 substep ({sa:.1} and {sb:.1} substeps per step at the same dt)"
            )));
        }
    }
    let sizes_note = |pts: &[(f64, f64)]| {
        let lo = pts.first().map_or(0.0, |p| p.0.sqrt());
        let hi = pts.last().map_or(0.0, |p| p.0.sqrt());
        format!("least-squares exponent of time against cells, {lo:.0}^2..{hi:.0}^2; 1.0 = linear")
    };
    if let Some(p) = fit_exponent(&step_pts) {
        out.push(Entry::new("scaling_exponent_fluid_step", p, "exponent").note(sizes_note(&step_pts)));
    }
    if let Some(p) = fit_exponent(&proj_pts) {
        out.push(Entry::new("scaling_exponent_projection", p, "exponent").note(sizes_note(&proj_pts)));
    }
    for n in SPLIT_SIZES {
        if let Some(&t) = m.crit.get(&format!("fluid_step_split/{n}")) {
            let mut e = Entry::new(format!("fluid_step_split_ms_{n}"), t * 1e3, "ms").note(format!(
                "the previous policy from the same warm {n}^2 flame: whole-step CFL substeps, every solve by the CG"
            ));
            if let Some(&new) = m.crit.get(&id("fluid_step", "mgpcg", n)) {
                e = e.extra("speedup", json!(t / new));
            }
            out.push(e);
        }
    }
    if let Some(p) = m.substeps.as_ref() {
        policy_entry(p, out);
    }
    let key = id("fluid_step", "mgpcg", 256);
    if let Some(&t1) = m.crit_1t.get(&key) {
        out.push(Entry::new("fluid_step_ms_256_1t", t1 * 1e3, "ms").note("MGPCG step, 256^2, one thread"));
        if let Some(&t) = m.crit.get(&key) {
            out.push(
                Entry::new("speedup_fluid_step_256", t1 / t, "x")
                    .note(format!("one thread over {threads} threads"))
                    .extra("threads", json!(threads)),
            );
        }
    }
}

/// `substep_policy_error`: the relative L2 error of `Trace` (the value: velocity after the
/// last step) and of `Split` against four times `Split`'s substeps, and both policies'
/// paper metrics.
fn policy_entry(p: &Value, out: &mut Vec<Entry>) {
    let at = |policy: &str, k: usize, field: &str| p[policy][k][field].as_f64().unwrap_or(f64::NAN);
    let last = p["split"].as_array().map_or(0, Vec::len).saturating_sub(1);
    let steps = p["steps"].as_u64().unwrap_or(0);
    let Some(v) = p["trace"][last]["velocity"].as_f64() else { return };
    let note = format!(
        "relative L2 error after {steps} steps of the 256^2 flame against the whole step split 4x as finely: \
         trace velocity {:.3}, temperature {:.3}; split {:.3}, {:.3} (after {} steps: trace {:.3}, {:.3}; \
         split {:.3}, {:.3})",
        v,
        at("trace", last, "temperature"),
        at("split", last, "velocity"),
        at("split", last, "temperature"),
        p["split"][0]["step"].as_u64().unwrap_or(0),
        at("trace", 0, "velocity"),
        at("trace", 0, "temperature"),
        at("split", 0, "velocity"),
        at("split", 0, "temperature"),
    );
    out.push(
        Entry::new("substep_policy_error", v, "relative L2")
            .note(note)
            .extra("trace", p["trace"].clone())
            .extra("split", p["split"].clone())
            .extra("metrics_trace", p["metrics_trace"].clone())
            .extra("metrics_split", p["metrics_split"].clone())
            .extra("scene_steps", p["scene_steps"].clone()),
    );
}

fn spark_entries(plan: &Plan, m: &Measured, limits: &Limits, threads: usize, out: &mut Vec<Entry>) {
    for method in ["paper", "kim2017"] {
        let mut pts = Vec::new();
        for &n in &plan.spark_sizes {
            let label = count_label(n);
            if let Some(&t) = m.crit.get(&id("spark_update", method, n)) {
                pts.push((n as f64, t));
                let rate = n as f64 / t;
                let mut e = Entry::new(format!("spark_steps_per_s_{method}_{label}"), rate, "spark-steps/s")
                    .vs(limits.of_gather(rate))
                    .note(format!("{method}, {n} sparks over the held 256^2 flame"))
                    .extra("step_ms", json!(t * 1e3));
                if method == "paper" && n == 1_000_000 {
                    e = e.target(Target::at_least(TARGET_SPARK_RATE));
                }
                out.push(e);
            }
        }
        if let Some(p) = fit_exponent(&pts) {
            out.push(
                Entry::new(format!("scaling_exponent_sparks_{method}"), p, "exponent")
                    .note("least-squares exponent of step time against sparks, 10k..1M; 1.0 = linear"),
            );
        }
    }
    let key = id("spark_update", "paper", 1_000_000);
    if let Some(&t1) = m.crit_1t.get(&key) {
        out.push(
            Entry::new("spark_steps_per_s_paper_1m_1t", 1e6 / t1, "spark-steps/s")
                .note("paper, 1M sparks, one thread"),
        );
        if let Some(&t) = m.crit.get(&key) {
            out.push(
                Entry::new("speedup_spark_paper_1m", t1 / t, "x")
                    .note(format!("one thread over {threads} threads"))
                    .extra("threads", json!(threads)),
            );
        }
    }

    if let Some(runs) = m.sparks.as_ref().and_then(|v| v["runs"].as_array()) {
        spark_shares(runs, "", Some(limits), out);
    }

    if plan.sections.sparks {
        let columns = ff_forces::SparkSet::<ff_forces::D2>::BYTES_PER_SPARK;
        let scratch = ff_forces::ForceSet::<ff_forces::D2>::SCRATCH_BYTES_PER_SPARK;
        let sim = SIM_SCRATCH_BYTES_PER_SPARK;
        out.push(
            Entry::new("bytes_per_spark", (columns + scratch + sim) as f64, "B")
                .note(format!(
                    "{columns} columns + {scratch} force scratch + {sim} simulation scratch (counted)"
                ))
                .extra("columns", json!(columns))
                .extra("force_scratch", json!(scratch))
                .extra("simulation_scratch", json!(sim)),
        );
    }
    if let Some(b) = m.memory.as_ref().and_then(|v| v["bytes_per_spark"].as_f64()) {
        out.push(
            Entry::new("bytes_per_spark_measured", b, "B")
                .note("resident memory growth of a paper run from 0 to 1M sparks, over 9 steps incl. a sort"),
        );
    }
}

/// The phase shares of the probe's spark runs, as `spark_share_<method><suffix>_<k>_<phase>`,
/// and the step's own gather rate at 1M sparks (against the sorted gather limit where
/// `limits` is given).
fn spark_shares(runs: &[Value], suffix: &str, limits: Option<&Limits>, out: &mut Vec<Entry>) {
    for r in runs {
        let (Some(method), Some(n), Some(wall)) =
            (r["method"].as_str(), r["n"].as_u64(), r["wall_s"].as_f64())
        else {
            continue;
        };
        let method = format!("{method}{suffix}");
        let label = count_label(n as usize);
        let steps = r["steps"].as_f64().unwrap_or(1.0);
        let ph = |k: &str| r["phases_s"][k].as_f64().unwrap_or(0.0);
        let mut shares: Vec<(String, f64)> = Vec::new();
        for k in ["emission", "sort", "gather", "neighbours", "fused"] {
            shares.push((k.to_owned(), ph(k)));
        }
        let mut per_force = 0.0;
        if let Some(forces) = r["forces_s"].as_object() {
            for (name, s) in forces {
                let s = s.as_f64().unwrap_or(0.0);
                per_force += s;
                shares.push((format!("force_{}", snake_case(name)), s));
            }
        }
        shares.push(("force_other".into(), (ph("forces") - per_force).max(0.0)));
        for k in ["chaos", "integrate", "cull"] {
            shares.push((k.to_owned(), ph(k)));
        }
        let timed: f64 = shares.iter().map(|(_, s)| s).sum();
        shares.push(("untimed".into(), (wall - timed).max(0.0)));
        for (phase, s) in &shares {
            out.push(
                Entry::new(format!("spark_share_{method}_{label}_{phase}"), s / wall, "fraction")
                    .extra("phase", json!(phase))
                    .extra("seconds_per_step", json!(s / steps)),
            );
        }
        if n == 1_000_000 && ph("gather") > 0.0 {
            let rate = n as f64 * steps / ph("gather");
            out.push(
                Entry::new(format!("spark_gather_per_s_{method}_1m"), rate, "sparks/s")
                    .vs(limits.and_then(|l| l.of_gather(rate)))
                    .note("the step's gather (T, u, curl, 1/m) at 1M sorted sparks"),
            );
        }
    }
}

/// The note of a scene run: frames, the command, and run.json's shares of the wall
/// clock (simulate, render, write) and of the steps (fluid, emission, the sparks).
fn scene_summary(r: &SceneRun) -> String {
    let t = &r.run_json["timings"];
    let wall = t["wall"].as_f64().unwrap_or(f64::NAN);
    let part = |k: &str| t[k].as_f64().map_or(String::new(), |v| format!(", {k} {:.0}%", 100.0 * v / wall));
    let parts: f64 = ["simulate", "render", "write"].iter().filter_map(|k| t[*k].as_f64()).sum();
    let overlap = if parts > wall * 1.01 { " (a frame is drawn while the next is simulated)" } else { "" };
    let mut note = format!(
        "{} frames, wall clock of `fireflake run{}`; run.json: wall {wall:.2} s{}{}{}{overlap}",
        r.frames,
        r.threads.map_or(String::new(), |t| format!(" --threads {t}")),
        part("simulate"),
        part("render"),
        part("write")
    );
    if let Some(phases) = t["phases"].as_object() {
        let total: f64 = phases.values().filter_map(Value::as_f64).sum();
        let of = |k: &str| phases.get(k).and_then(Value::as_f64).unwrap_or(0.0);
        let sparks = total - of("fluid") - of("emission");
        if total > 0.0 {
            let _ = write!(
                note,
                "; of the steps: fluid {:.0}%, emission {:.0}%, sparks {:.0}%",
                100.0 * of("fluid") / total,
                100.0 * of("emission") / total,
                100.0 * sparks / total
            );
        }
    }
    note
}

fn scene_entries(plan: &Plan, m: &Measured, threads: usize, out: &mut Vec<Entry>) {
    let frames = plan.frames_label();
    let full = frames == DEFAULT_FRAMES;
    let timings = |r: &SceneRun| r.run_json["timings"].clone();
    let summary = scene_summary;
    if let Some(&t) = m.crit.get(RENDER_50K_ID) {
        out.push(
            Entry::new("render_ms_50k_sparks", t * 1e3, "ms")
                .target(Target::at_most(TARGET_RENDER_50K_MS))
                .note(format!(
                    "one warm 256^2 frame of a synthetic plume and 50,000 sparks, streaks and glow \
                     (criterion {RENDER_50K_ID}, {threads} threads)"
                )),
        );
    }
    if let Some(r) = &m.scene {
        let mut target = Target::at_most(TARGET_SCENE_S);
        target.judged = full;
        let mut note = summary(r);
        if !full {
            note = format!("{note}; not judged: the target is for {DEFAULT_FRAMES} frames");
        }
        out.push(
            Entry::new("default_scene_s", r.wall_s, "s")
                .target(target)
                .note(note)
                .extra("frames", json!(r.frames))
                .extra("timings", timings(r)),
        );
        if let Some(b) = r.run_json["timings"]["peak_rss_bytes"].as_f64() {
            out.push(
                Entry::new("peak_rss_mb_default", b / 1e6, "MB")
                    .note("peak resident memory of the rendered run (run.json timings.peak_rss_bytes)"),
            );
        }
    }
    if let Some(r) = &m.scene_no_render {
        out.push(
            Entry::new("default_scene_no_render_s", r.wall_s, "s")
                .note(summary(r))
                .extra("frames", json!(r.frames))
                .extra("timings", timings(r)),
        );
    }
    if let Some(r1) = &m.scene_1t {
        out.push(
            Entry::new("default_scene_1t_s", r1.wall_s, "s")
                .note(summary(r1))
                .extra("frames", json!(r1.frames))
                .extra("timings", timings(r1)),
        );
        if let Some(r) = &m.scene {
            out.push(
                Entry::new("speedup_default_scene", r1.wall_s / r.wall_s, "x")
                    .note(format!("one thread over {threads} threads, rendered"))
                    .extra("threads", json!(threads)),
            );
        }
    }
}

/// The `3d` section: the 128^3 fluid step and its bytes per cell, the 1M 3D spark update
/// and its phases, and the 3D scene.
fn entries_3d(plan: &Plan, m: &Measured, limits: &Limits, out: &mut Vec<Entry>) {
    let n = FLUID_3D_N;
    let cells = n * n * n;
    let probe = m.fluid_3d.as_ref();
    if let Some(&t) = m.crit.get(FLUID_STEP_3D_ID) {
        let mut note = format!("MGPCG step of the 3D rising flame, warm, {n}^3, to 1e-6");
        if let Some(p) = probe {
            let it = p["step_iterations"].as_f64().unwrap_or(f64::NAN);
            let sub = p["step_substeps"].as_f64().unwrap_or(f64::NAN);
            let _ = write!(note, "; {it:.1} pressure iterations over {sub:.1} substeps");
        }
        out.push(
            Entry::new(format!("fluid_step_ms_3d_{n}"), t * 1e3, "ms")
                .target(Target::at_most(TARGET_STEP_3D_128_MS))
                .vs(limits.sweeps(t, cells))
                .note(note),
        );
    }
    if let Some(&t) = m.crit.get(&format!("{FLUID_STEP_3D_ID}_split")) {
        let mut e = Entry::new(format!("fluid_step_split_ms_3d_{n}"), t * 1e3, "ms").note(format!(
            "the previous policy from the same warm {n}^3 flame: whole-step CFL substeps, every solve by the CG"
        ));
        if let Some(&new) = m.crit.get(FLUID_STEP_3D_ID) {
            e = e.extra("speedup", json!(t / new));
        }
        out.push(e);
    }
    if let Some(p) = probe {
        if let Some(it) = p["step_iterations"].as_f64() {
            out.push(
                Entry::new(format!("fluid_step_iters_3d_{n}"), it, "iterations")
                    .note("MGPCG, mean per step of 3 warm steps")
                    .extra("substeps", p["step_substeps"].clone()),
            );
        }
        if let Some(b) = p["bytes_per_cell"].as_f64() {
            let mut note = format!("FluidSim::bytes / cells of the warm {n}^3 flame");
            if let Some(est) = p["estimated_bytes_per_cell"].as_f64() {
                let _ = write!(note, "; FluidConfig::estimated_bytes (every optional buffer): {est:.1}");
            }
            out.push(
                Entry::new("bytes_per_cell_3d", b, "B")
                    .target(Target::at_most(TARGET_BYTES_PER_CELL_3D))
                    .note(note)
                    .extra("bytes", p["bytes"].clone())
                    .extra("cells", p["cells"].clone())
                    .extra("estimated_bytes_per_cell", p["estimated_bytes_per_cell"].clone()),
            );
        }
    }
    if let Some(&t) = m.crit.get(&spark_3d_id()) {
        let k = SPARKS_3D_N;
        let held = m
            .sparks_3d
            .as_ref()
            .and_then(|v| v["runs"][0]["grid"].as_u64())
            .map_or(String::new(), |g| format!(" {g}^3"));
        out.push(
            Entry::new(
                format!("spark_steps_per_s_paper_3d_{}", count_label(k)),
                k as f64 / t,
                "spark-steps/s",
            )
            .note(format!("paper, {k} 3D sparks over the held{held} 3D flame"))
            .extra("step_ms", json!(t * 1e3))
            .target(Target::at_least(TARGET_SPARK_RATE_3D)),
        );
    }
    if let Some(runs) = m.sparks_3d.as_ref().and_then(|v| v["runs"].as_array()) {
        spark_shares(runs, "_3d", None, out);
    }
    if let Some(r) = &m.scene_3d {
        let full = plan.frames_3d_label() == DEFAULT_FRAMES_3D;
        let mut target = Target::at_most(TARGET_SCENE_3D_S);
        target.judged = full;
        let mut note = format!("{SCENE_3D}, {}", scene_summary(r));
        if !full {
            let _ = write!(note, "; not judged: the target is for {DEFAULT_FRAMES_3D} frames");
        }
        out.push(
            Entry::new("default_scene_3d_s", r.wall_s, "s")
                .target(target)
                .note(note)
                .extra("frames", json!(r.frames))
                .extra("timings", r.run_json["timings"].clone()),
        );
        if let Some(b) = r.run_json["timings"]["peak_rss_bytes"].as_f64() {
            out.push(
                Entry::new("peak_rss_mb_3d", b / 1e6, "MB")
                    .note("peak resident memory of the rendered 3D run (run.json timings.peak_rss_bytes)"),
            );
        }
    }
}

/// The export formats the `export` section times, as `--export` names them.
const EXPORT_FORMATS: [&str; 3] = ["usd", "vdb", "exr"];
/// Interleaved rounds of the `export` section's runs.
const EXPORT_ROUNDS: usize = 3;

/// The run of median wall clock among `runs` (the lower middle of an even count).
fn median_run(mut runs: Vec<SceneRun>) -> Option<SceneRun> {
    runs.sort_by(|a, b| a.wall_s.total_cmp(&b.wall_s));
    let mid = runs.len().checked_sub(1)? / 2;
    Some(runs.swap_remove(mid))
}

/// The most an export may add to the default scene's wall clock, as a fraction.
const TARGET_EXPORT_OVERHEAD: f64 = 0.25;

/// The `export` section: each format's cost on the default scene's wall clock, as a
/// fraction of the same run without it.
fn export_entries(m: &Measured, out: &mut Vec<Entry>) {
    let Some(base) = &m.export_base else { return };
    for (format, r) in &m.exports {
        let overhead = r.wall_s / base.wall_s - 1.0;
        let written = r.run_json["timings"]["write"].as_f64().unwrap_or(f64::NAN);
        out.push(
            Entry::new(format!("export_overhead_{format}"), overhead, "fraction")
                .target(Target::at_most(TARGET_EXPORT_OVERHEAD))
                .note(format!(
                    "median of {EXPORT_ROUNDS} interleaved runs: `fireflake run --export {format}` {:.2} s \
                     over the same run without it {:.2} s ({} frames, rendered); run.json's write \
                     time {written:.2} s",
                    r.wall_s, base.wall_s, r.frames
                ))
                .extra("wall_s", json!(r.wall_s))
                .extra("base_wall_s", json!(base.wall_s)),
        );
    }
}

fn cpu_name() -> Option<String> {
    let info = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("model name"))?;
    Some(line.split_once(':')?.1.trim().to_owned())
}

fn markdown(plan: &Plan, m: &Measured, entries: &[Entry]) -> String {
    let mut s = String::from("# fireflake benchmarks\n\n");
    let mode = if plan.quick {
        "quick (`--quick`: short sampling, no 1024^2, Jacobi measured at 128^2 only, 60-frame scene, \
         24-frame 3D scene)"
    } else {
        "full"
    };
    let _ = writeln!(s, "Mode: {mode}. Threads: {}.", m.threads.unwrap_or(0));
    if let Some(cpu) = cpu_name() {
        let _ = writeln!(s, "CPU: {cpu}.");
    }
    let _ = writeln!(s, "Measuring took {:.0} s (building {:.0} s).\n", m.measure_s, m.build_s);
    s += &report::entries_table(entries);
    s += "\n`by`: value / target for an upper bound, target / value for a lower bound; at most 1.00 passes. \
          `vs limit`: a rate as a fraction of this machine's limit measured in the same run, or a time as \
          the number of five-point stencil sweeps over the same cells that take as long. `~`: estimated.\n";
    let mut columns: Vec<(String, String)> = ["paper", "kim2017"]
        .iter()
        .flat_map(|me| plan.spark_sizes.iter().map(move |&n| ((*me).to_owned(), count_label(n))))
        .collect();
    columns.push(("paper_3d".to_owned(), count_label(SPARKS_3D_N)));
    // Only the columns this run measured.
    columns.retain(|(me, k)| {
        let prefix = format!("spark_share_{me}_{k}_");
        entries.iter().any(|e| e.name.starts_with(&prefix))
    });
    let missed: Vec<&Entry> = entries.iter().filter(|e| e.pass() == Some(false)).collect();
    if !missed.is_empty() {
        s += "\n## Missed targets\n\nEach is profiled, with the reason and what would close it, in \
              docs/bench.md, section \"Why a target is missed\", under the entry's name.\n\n";
        for e in missed {
            let by = match (&e.target, e.value) {
                (Some(t), Some(v)) => format!("{:.2}x", t.ratio(v)),
                _ => "-".into(),
            };
            let _ = writeln!(s, "- `{}`: missed by {by} (docs/bench.md#{})", e.name, e.name);
        }
    }
    if let Some(t) = report::shares_table(entries, &columns) {
        s += "\n## Where a spark step goes\n\nShare of the wall time of `Simulation::advance_sparks`, \
              accumulated over the probe's steps (`force_other`: the force set's own work around the \
              forces; `untimed`: outside every phase timer).\n\n";
        s += &t;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Synthetic measurements of a full run: every section present.
    fn measured() -> (Plan, Measured) {
        let plan = Plan::new(false, Sections::ALL, false);
        let mut m = Measured { threads: Some(2), ..Measured::default() };
        m.crit.insert(id("limits", "stencil_sweep", 2048), (2048.0 * 2048.0) / 1e9);
        m.crit.insert(id("limits", "gather3", "sorted"), 1e6 / 2e8);
        for &n in &plan.fluid_sizes {
            let cells = (n * n) as f64;
            m.crit.insert(id("fluid_step", "mgpcg", n), 1.5e-3 * cells / 65536.0);
            m.crit.insert(id("projection", "mgpcg", n), 1e-3 * cells / 65536.0);
        }
        m.crit_1t.insert(id("fluid_step", "mgpcg", 256), 3e-3);
        for method in ["paper", "kim2017"] {
            for &n in &plan.spark_sizes {
                m.crit.insert(id("spark_update", method, n), n as f64 / 40e6);
            }
        }
        m.crit_1t.insert(id("spark_update", "paper", 1_000_000), 1e6 / 20e6);
        let row = |n: usize, jacobi: Option<Value>| {
            let mut r = json!({
                "n": n,
                "mgpcg": {"step_iterations": 7.0, "step_substeps": 1.0, "projection_iterations": 8},
                "jacobi_sweep_s": 1e-9 * (n * n) as f64,
            });
            if let Some(j) = jacobi {
                r["jacobi"] = j;
            }
            r
        };
        m.fluid = Some(json!({"threads": 2, "sizes": [
            row(128, Some(json!({"step_iterations": 1000, "step_s": [0.02], "projection_iterations": 2000, "projection_s": [0.04]}))),
            row(256, Some(json!({"step_iterations": 4000, "step_s": [0.3], "projection_iterations": 8000, "projection_s": [0.5]}))),
            row(512, None),
            row(1024, None),
        ]}));
        m.sparks = Some(json!({"threads": 2, "runs": [{
            "method": "paper", "n": 1_000_000, "steps": 2, "wall_s": 0.1,
            "phases_s": {"emission": 0.0, "sort": 0.01, "gather": 0.02, "neighbours": 0.02, "forces": 0.03,
                          "chaos": 0.01, "integrate": 0.005, "cull": 0.005},
            "forces_s": {"airflow": 0.01, "drag": 0.01},
        }]}));
        m.memory = Some(json!({"bytes_per_spark": 140.0}));
        let run = |wall: f64| SceneRun {
            wall_s: wall,
            frames: 300,
            threads: None,
            run_json: json!({"timings": {"wall": wall - 0.1, "simulate": 1.6, "render": 0.4, "write": 0.2,
                                          "peak_rss_bytes": 150e6}}),
        };
        m.crit.insert(RENDER_50K_ID.to_owned(), 12e-3);
        m.scene = Some(run(2.4));
        m.scene_no_render = Some(run(1.8));
        m.scene_1t = Some(SceneRun { threads: Some(1), ..run(4.0) });
        measured_3d(&mut m);
        (plan, m)
    }

    /// Synthetic measurements of the `3d` section, every target met.
    fn measured_3d(m: &mut Measured) {
        m.crit.insert(FLUID_STEP_3D_ID.to_owned(), 0.08);
        m.crit.insert(spark_3d_id(), 1e6 / 10e6);
        m.fluid_3d = Some(json!({
            "threads": 2, "n": 128, "cells": 128 * 128 * 128, "bytes": 110 * 128 * 128 * 128,
            "bytes_per_cell": 110.0, "estimated_bytes_per_cell": 115.0,
            "step_iterations": 9.0, "step_substeps": 1.5,
        }));
        m.sparks_3d = Some(json!({"threads": 2, "runs": [{
            "method": "paper", "n": 1_000_000, "grid": 64, "steps": 2, "wall_s": 0.2,
            "phases_s": {"emission": 0.0, "sort": 0.01, "gather": 0.05, "neighbours": 0.06, "forces": 0.04,
                          "chaos": 0.02, "integrate": 0.01, "cull": 0.01},
            "forces_s": {"airflow": 0.01, "drag": 0.01},
        }]}));
        m.scene_3d = Some(SceneRun {
            wall_s: 50.0,
            frames: DEFAULT_FRAMES_3D,
            threads: None,
            run_json: json!({"timings": {"wall": 49.0, "simulate": 40.0, "render": 7.5, "write": 1.0,
                                          "peak_rss_bytes": 900e6,
                                          "phases": {"fluid": 60.0, "emission": 4.0, "sort": 1.0, "gather": 5.0,
                                                     "neighbours": 4.0, "forces": 3.0, "chaos": 1.0,
                                                     "integrate": 1.0, "cull": 1.0}}}),
        });
    }

    fn find<'a>(entries: &'a [Entry], name: &str) -> &'a Entry {
        entries.iter().find(|e| e.name == name).unwrap_or_else(|| panic!("no entry `{name}`"))
    }

    #[test]
    fn the_stable_names_are_all_there() {
        let (plan, m) = measured();
        let e = entries(&plan, &m);
        for name in [
            "fluid_step_ms_256",
            "fluid_step_ms_1024",
            "spark_steps_per_s_paper_1m",
            "spark_steps_per_s_kim2017_1m",
            "default_scene_s",
            "default_scene_no_render_s",
            "peak_rss_mb_default",
            "render_ms_50k_sparks",
            "fluid_step_ratio_1024_256",
            "scaling_exponent_fluid_step",
            "scaling_exponent_projection",
            "scaling_exponent_sparks_paper",
            "speedup_fluid_step_256",
            "speedup_spark_paper_1m",
            "speedup_default_scene",
            "bytes_per_spark",
            "bytes_per_spark_measured",
            "limit_stencil_cells_per_s_2048",
            "limit_gather3_per_s_sorted",
            "fluid_step_jacobi_ms_1024",
            "projection_jacobi_iters_512",
            "no_alloc_warm_step",
            "fluid_step_ms_3d_128",
            "fluid_step_iters_3d_128",
            "bytes_per_cell_3d",
            "spark_steps_per_s_paper_3d_1m",
            "spark_share_paper_3d_1m_gather",
            "spark_gather_per_s_paper_3d_1m",
            "default_scene_3d_s",
            "peak_rss_mb_3d",
        ] {
            find(&e, name);
        }
        let mut names: Vec<&str> = e.iter().map(|e| e.name.as_str()).collect();
        names.sort_unstable();
        let before = names.len();
        names.dedup();
        assert_eq!(before, names.len(), "entry names are unique");
    }

    #[test]
    fn values_come_from_the_measurements() {
        let (plan, m) = measured();
        let e = entries(&plan, &m);
        let v = |name: &str| find(&e, name).value.unwrap();
        assert!((v("fluid_step_ms_256") - 1.5).abs() < 1e-9);
        assert_eq!(find(&e, "fluid_step_ms_256").pass(), Some(true));
        assert!((v("spark_steps_per_s_paper_1m") - 40e6).abs() < 1.0);
        assert_eq!(find(&e, "spark_steps_per_s_paper_1m").pass(), Some(true));
        // Linear synthetic costs fit an exponent of 1.
        assert!((v("scaling_exponent_fluid_step") - 1.0).abs() < 1e-9);
        assert!((v("scaling_exponent_sparks_paper") - 1.0).abs() < 1e-9);
        assert!((v("fluid_step_ratio_1024_256") - 16.0).abs() < 1e-9);
        // One substep per step at both sizes in the synthetic data: the same ratio.
        assert!((v("fluid_substep_ratio_1024_256") - 16.0).abs() < 1e-9);
        assert!((v("speedup_fluid_step_256") - 2.0).abs() < 1e-9);
        assert!((v("speedup_spark_paper_1m") - 2.0).abs() < 1e-9);
        assert!((v("default_scene_s") - 2.4).abs() < 1e-12);
        assert!((v("render_ms_50k_sparks") - 12.0).abs() < 1e-9);
        assert_eq!(find(&e, "render_ms_50k_sparks").pass(), Some(true));
        assert_eq!(find(&e, "default_scene_s").pass(), Some(true));
        assert!((v("peak_rss_mb_default") - 150.0).abs() < 1e-9);
        // The stencil limit is 1e9 cells/s: a 256^2 step of 1.5 ms is 1.5e6 cells' worth.
        match find(&e, "fluid_step_ms_256").vs_limit {
            Some(VsLimit::Sweeps(s)) => assert!((s - 1.5e-3 * 1e9 / 65536.0).abs() < 1e-6),
            ref other => panic!("{other:?}"),
        }
        // 40 M spark-steps/s against a 200 M samples/s gather.
        match find(&e, "spark_steps_per_s_paper_1m").vs_limit {
            Some(VsLimit::Fraction { value, .. }) => assert!((value - 0.2).abs() < 1e-9),
            ref other => panic!("{other:?}"),
        }
    }

    #[test]
    fn the_3d_entries_come_from_their_measurements_and_targets() {
        let (plan, mut m) = measured();
        let e = entries(&plan, &m);
        let v = |e: &[Entry], name: &str| find(e, name).value.unwrap();
        assert!((v(&e, "fluid_step_ms_3d_128") - 80.0).abs() < 1e-9);
        assert_eq!(find(&e, "fluid_step_ms_3d_128").pass(), Some(true));
        assert!(find(&e, "fluid_step_ms_3d_128").note.contains("9.0 pressure iterations over 1.5 substeps"));
        // The stencil limit is 1e9 cells/s: 0.08 s is 80 M cells, 38.1 sweeps of 128^3.
        match find(&e, "fluid_step_ms_3d_128").vs_limit {
            Some(VsLimit::Sweeps(s)) => assert!((s - 0.08 * 1e9 / 2_097_152.0).abs() < 1e-9),
            ref other => panic!("{other:?}"),
        }
        assert!((v(&e, "bytes_per_cell_3d") - 110.0).abs() < 1e-12);
        assert_eq!(find(&e, "bytes_per_cell_3d").pass(), Some(true));
        assert_eq!(find(&e, "bytes_per_cell_3d").extra["estimated_bytes_per_cell"], 115.0);
        // The 3D spark rate's target: at least 15 M spark-steps/s (10 M here misses it).
        let sparks = find(&e, "spark_steps_per_s_paper_3d_1m");
        assert!((sparks.value.unwrap() - 10e6).abs() < 1e-3);
        assert_eq!(sparks.pass(), Some(false));
        assert!(sparks.note.contains("64^3"), "{}", sparks.note);
        assert!((sparks.extra["step_ms"].as_f64().unwrap() - 100.0).abs() < 1e-9);
        let scene = find(&e, "default_scene_3d_s");
        assert!((scene.value.unwrap() - 50.0).abs() < 1e-12);
        assert_eq!(scene.pass(), Some(true));
        assert_eq!(scene.extra["frames"], 240);
        assert_eq!(scene.extra["timings"]["phases"]["fluid"], 60.0);
        // 60 of the steps' 80 s are the fluid's.
        assert!(scene.note.contains("fluid 75%, emission 5%, sparks 20%"), "{}", scene.note);
        assert!((v(&e, "peak_rss_mb_3d") - 900.0).abs() < 1e-9);
        let shares: f64 = e
            .iter()
            .filter(|e| e.name.starts_with("spark_share_paper_3d_1m_"))
            .map(|e| e.value.unwrap())
            .sum();
        assert!((shares - 1.0).abs() < 1e-9, "{shares}");
        // The 3D gather is trilinear: not compared with the 2D gather limit.
        assert!(find(&e, "spark_gather_per_s_paper_3d_1m").vs_limit.is_none());

        // Missed: a 120 ms step (1.2x), 130 bytes per cell, a 75 s scene.
        m.crit.insert(FLUID_STEP_3D_ID.to_owned(), 0.12);
        m.fluid_3d.as_mut().unwrap()["bytes_per_cell"] = json!(130.0);
        m.scene_3d.as_mut().unwrap().wall_s = 75.0;
        let e = entries(&plan, &m);
        for name in ["fluid_step_ms_3d_128", "bytes_per_cell_3d", "default_scene_3d_s"] {
            assert_eq!(find(&e, name).pass(), Some(false), "{name}");
        }
        let md = markdown(&plan, &m, &e);
        assert!(
            md.contains("- `fluid_step_ms_3d_128`: missed by 1.20x (docs/bench.md#fluid_step_ms_3d_128)"),
            "{md}"
        );
        assert!(md.contains("- `default_scene_3d_s`: missed by 1.25x"), "{md}");
    }

    #[test]
    fn only_3d_reports_the_3d_entries_and_their_shares_column() {
        let plan = Plan::new(false, Sections::parse("3d").unwrap(), false);
        let mut m = Measured { threads: Some(2), ..Measured::default() };
        measured_3d(&mut m);
        let e = entries(&plan, &m);
        for name in [
            "fluid_step_ms_3d_128",
            "bytes_per_cell_3d",
            "spark_steps_per_s_paper_3d_1m",
            "default_scene_3d_s",
        ] {
            find(&e, name);
        }
        assert!(e.iter().all(|e| e.name != "default_scene_s" && e.name != "bytes_per_spark"));
        let md = markdown(&plan, &m, &e);
        assert!(md.contains(" | paper_3d 1m |\n"), "{md}");
        assert!(!md.contains("kim2017"), "no empty 2D columns: {md}");
    }

    #[test]
    fn export_overheads_are_fractions_of_the_same_run_without_exports() {
        let plan = Plan::new(false, Sections::parse("export").unwrap(), false);
        let run = |wall: f64| SceneRun {
            wall_s: wall,
            frames: 300,
            threads: None,
            run_json: json!({"timings": {"wall": wall, "write": 0.5}}),
        };
        let m = Measured {
            export_base: Some(run(8.0)),
            exports: vec![("usd", run(9.0)), ("vdb", run(8.4)), ("exr", run(10.4))],
            ..Measured::default()
        };
        let e = entries(&plan, &m);
        let usd = find(&e, "export_overhead_usd");
        assert!((usd.value.unwrap() - 0.125).abs() < 1e-12);
        assert_eq!(usd.pass(), Some(true));
        assert!((find(&e, "export_overhead_vdb").value.unwrap() - 0.05).abs() < 1e-12);
        // 30% over: missed.
        assert_eq!(find(&e, "export_overhead_exr").pass(), Some(false));
        assert!(e.iter().all(|e| e.name != "default_scene_s"));
    }

    #[test]
    fn jacobi_is_measured_where_it_ran_and_estimated_beyond() {
        let (plan, m) = measured();
        let e = entries(&plan, &m);
        let at256 = find(&e, "fluid_step_jacobi_ms_256");
        assert!(!at256.estimated);
        assert!((at256.value.unwrap() - 300.0).abs() < 1e-9);
        // 512^2: 4000 iterations at 256^2 x 4 = 16000, x 512^2 ns per sweep.
        let at512 = find(&e, "fluid_step_jacobi_ms_512");
        assert!(at512.estimated);
        assert!((find(&e, "fluid_step_jacobi_iters_512").value.unwrap() - 16_000.0).abs() < 1e-9);
        assert!((at512.value.unwrap() - 16_000.0 * 1e-9 * 262_144.0 * 1e3).abs() < 1e-6);
        assert!(at512.to_json()["note"].as_str().unwrap().starts_with("estimated"));
        let p1024 = find(&e, "projection_jacobi_iters_1024");
        assert!((p1024.value.unwrap() - 8000.0 * 16.0).abs() < 1e-9);
        // Measured 2000 -> 8000 from 128 to 256: the measured exponent is 2.
        assert!((p1024.extra["measured_iteration_exponent"].as_f64().unwrap() - 2.0).abs() < 1e-9);
    }

    #[test]
    fn shares_add_up_to_one() {
        let (plan, m) = measured();
        let e = entries(&plan, &m);
        let shares: Vec<&Entry> = e.iter().filter(|e| e.name.starts_with("spark_share_paper_1m_")).collect();
        let total: f64 = shares.iter().map(|e| e.value.unwrap()).sum();
        assert!((total - 1.0).abs() < 1e-9, "{total}");
        assert!((find(&e, "spark_share_paper_1m_force_airflow").value.unwrap() - 0.1).abs() < 1e-9);
        assert!((find(&e, "spark_share_paper_1m_force_other").value.unwrap() - 0.1).abs() < 1e-9);
        assert!((find(&e, "spark_share_paper_1m_untimed").value.unwrap() - 0.0).abs() < 1e-9);
    }

    #[test]
    fn quick_scene_is_not_judged() {
        let (_, mut m) = measured();
        let plan = Plan::new(true, Sections::ALL, false);
        if let Some(r) = m.scene.as_mut() {
            r.frames = 60;
        }
        let e = entries(&plan, &m);
        let s = find(&e, "default_scene_s");
        assert_eq!(s.pass(), None);
        assert!(s.note.contains("not judged"));
        assert!(!plan.fluid_sizes.contains(&1024));
        // The 3D scene is shortened too, and not judged either.
        assert_eq!(plan.frames_3d, Some(QUICK_FRAMES_3D));
        if let Some(r) = m.scene_3d.as_mut() {
            r.frames = QUICK_FRAMES_3D;
        }
        let e = entries(&plan, &m);
        let s3 = find(&e, "default_scene_3d_s");
        assert_eq!(s3.pass(), None);
        assert!(s3.note.contains("not judged: the target is for 240 frames"), "{}", s3.note);
        assert!(s3.note.contains("24 frames"), "{}", s3.note);
        assert!(e.iter().all(|e| e.name != "fluid_step_ratio_1024_256"));
    }

    #[test]
    fn the_policy_entries_come_from_their_measurements() {
        let (plan, mut m) = measured();
        m.crit.insert("fluid_step_split/256".to_owned(), 4.5e-3);
        m.substeps = Some(json!({
            "n": 256, "steps": 100, "scene_steps": 150,
            "split": [{"step": 20, "velocity": 0.5, "temperature": 0.4},
                      {"step": 100, "velocity": 1.3, "temperature": 0.6}],
            "trace": [{"step": 20, "velocity": 0.6, "temperature": 0.5},
                      {"step": 100, "velocity": 1.2, "temperature": 0.7}],
            "metrics_split": {"cool_spread": 0.3}, "metrics_trace": {"cool_spread": 0.31},
        }));
        let e = entries(&plan, &m);
        let split = find(&e, "fluid_step_split_ms_256");
        assert!((split.value.unwrap() - 4.5).abs() < 1e-9);
        // The synthetic new step is 1.5 ms: 3x.
        assert!((split.extra["speedup"].as_f64().unwrap() - 3.0).abs() < 1e-9);
        let p = find(&e, "substep_policy_error");
        assert!((p.value.unwrap() - 1.2).abs() < 1e-12);
        assert!(p.note.contains("trace velocity 1.200, temperature 0.700; split 1.300, 0.600"), "{}", p.note);
        assert!(p.note.contains("after 20 steps: trace 0.600, 0.500; split 0.500, 0.400"), "{}", p.note);
        assert_eq!(p.extra["metrics_trace"]["cool_spread"], 0.31);
    }

    #[test]
    fn missed_targets_are_listed_with_where_they_are_explained() {
        let (plan, mut m) = measured();
        // 20 M 3D spark-steps/s: above its 15 M target (the synthetic 10 M misses it).
        m.crit.insert(spark_3d_id(), 0.05);
        let md = markdown(&plan, &m, &entries(&plan, &m));
        assert!(!md.contains("## Missed targets"), "every synthetic target passes");
        // A 256^2 step of 19 ms: 9.5x over its 2 ms target.
        m.crit.insert(id("fluid_step", "mgpcg", 256), 0.019);
        let md = markdown(&plan, &m, &entries(&plan, &m));
        assert!(md.contains("## Missed targets"), "{md}");
        assert!(
            md.contains("- `fluid_step_ms_256`: missed by 9.50x (docs/bench.md#fluid_step_ms_256)"),
            "{md}"
        );
        assert!(!md.contains("- `spark_steps_per_s_paper_1m`"), "a passing target is not listed");
    }

    #[test]
    fn options() {
        assert!(Plan::parse(&["--help".into()]).unwrap().is_none());
        let p = Plan::parse(&["--quick".into(), "--only".into(), "fluid,limits".into()]).unwrap().unwrap();
        assert!(p.quick && p.sections.fluid && p.sections.limits && !p.sections.sparks && !p.sections.scene);
        assert!(Plan::parse(&["--only".into(), "gpu".into()]).is_err());
        assert!(Plan::parse(&["--frobnicate".into()]).is_err());
        assert!(Plan::parse(&["--only=scene".into()]).unwrap().unwrap().sections.scene);
        // 3d is in the default run, and alone under --only 3d.
        assert!(Plan::parse(&[]).unwrap().unwrap().sections.d3);
        let p = Plan::parse(&["--only".into(), "3d".into(), "--quick".into()]).unwrap().unwrap();
        assert_eq!(p.sections, Sections { d3: true, ..Sections::NONE });
        assert_eq!(p.frames_3d_label(), QUICK_FRAMES_3D);
        assert!(!Plan::parse(&["--only".into(), "fluid".into()]).unwrap().unwrap().sections.d3);
        assert_eq!(Plan::new(false, Sections::ALL, false).frames_3d_label(), DEFAULT_FRAMES_3D);
        assert!(Plan::parse(&["--only".into(), ",".into()]).is_err());
    }

    #[test]
    fn help_names_every_section_and_option() {
        for section in ["limits", "fluid", "sparks", "scene", "3d"] {
            assert!(Sections::parse(section).is_ok(), "{section}");
            assert!(HELP.contains(&format!("\n  {section} ")), "--help lists `{section}`");
        }
        for option in ["--quick", "--only", "--verbose", "--help"] {
            assert!(HELP.contains(option), "{option}");
        }
        assert!(HELP.contains(&format!("{DEFAULT_FRAMES_3D} frames")) && HELP.contains(SCENE_3D));
        assert!(HELP.contains(&format!("{QUICK_FRAMES_3D}-frame 3D scene")));
    }

    #[test]
    fn simulation_scratch_is_counted_from_its_types() {
        // keep + dispersed (1 + 1), the fused pass's positions and velocities (8 + 8), v_old (8),
        // order (4), reorder scratch (8 + 8 + 4 + 1 + 1).
        assert_eq!(SIM_SCRATCH_BYTES_PER_SPARK, 52);
    }
}
