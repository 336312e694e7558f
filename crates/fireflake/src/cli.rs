//! The command line: `run`, `compare`, `trace`, `view`, `wedge`, `scenes`, `validate`.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};
use ff_sim::Method;

use crate::compare::{ComparePlan, compare};
use crate::error::{CliError, CliResult};
use crate::output::{FolderLock, Policy};
use crate::render::{ColorBy, RenderSettings};
use crate::resume;
use crate::run::{Outputs, RunPlan, run};
use crate::scene_file;
use crate::scenes::{self, BUILTINS};
use crate::session::{self, Overrides, slug};
use crate::trace::{TracePlan, run_trace};
use crate::view::{ViewPlan, view};
use crate::wedge::{self, Engine, WedgePlan};

/// The exit codes, as `--help` shows them.
pub const EXIT_CODES: &str = "\
Exit codes:
  0  success
  2  usage error: unknown command or flag, bad flag value
  3  invalid scene: TOML syntax, unknown key, wrong type, a value out of range
  4  I/O error: scene file missing, unreadable, not a regular file or over 1 MiB; output folder
     refused, in use by another run, or not writable; no display for `view`
  5  the simulation diverged (the frames before it are kept)
  6  `wedge`: some runs failed (each named, with its log)
  130  stopped by Ctrl-C after a whole frame (continue with `run --resume DIR`)";

const ABOUT: &str = "Fire sparks over a simulated flame (Kim 2023, \"Chaotic Advection and Varying Buoyant \
Flows for Dispersed Fire-Flake Simulations\").";

const LONG_ABOUT: &str =
    "Fire sparks over a simulated flame (Kim 2023, \"Chaotic Advection and Varying Buoyant \
Flows for Dispersed Fire-Flake Simulations\").

With no command, runs the paper's rising flame (256 x 256, dt 0.1, the `paper` method, 300 frames) into \
out/rising-flame. One frame is one step of the scene's dt. A SCENE is a TOML file or the name of a \
built-in scene (`fireflake scenes` lists them; `fireflake scenes --print NAME` prints one to start \
from). Same scene and seed give the same frames and exports, at any --threads.";

/// The largest `--size`: 4096 cells across, the widest square grid `ff-grid` accepts
/// ([`ff_grid::MAX_CELLS`] is 4096^2).
pub const MAX_SIZE_FLAG: i64 = 4096;

/// The most `--threads`: far above any machine this runs on; the bound keeps a typo from
/// spawning thousands of threads.
pub const MAX_THREADS: i64 = 1024;

/// The largest `--scale` (pixels per grid cell); frames are also bounded by
/// [`MAX_FRAME_PIXELS`].
pub const MAX_SCALE: i64 = 8;

/// The most steps `fireflake trace` follows a spark for, and the most warm-up steps
/// before its release.
pub const MAX_TRACE_STEPS: i64 = 100_000;

/// `fireflake`.
#[derive(Debug, Parser)]
#[command(name = "fireflake", version, about = ABOUT, long_about = LONG_ABOUT, after_help = EXIT_CODES)]
pub struct Cli {
    /// What to do (default: `run` with its defaults).
    #[command(subcommand)]
    pub command: Option<Command>,
    /// Worker threads for the simulation and rendering (default: one per core).
    #[arg(long, global = true, value_name = "N", value_parser = clap::value_parser!(u16).range(1..=MAX_THREADS))]
    pub threads: Option<u16>,
    /// Print nothing but errors.
    #[arg(long, short, global = true)]
    pub quiet: bool,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scene: frames, run.json, and optional particle and field exports.
    #[command(after_help = RUN_HELP)]
    Run(RunArgs),
    /// The same flame and seed under `paper` and `kim2017`: side-by-side frames (paper
    /// left, kim2017 right) and a metrics table.
    #[command(after_help = COMPARE_HELP)]
    Compare(CompareArgs),
    /// Release one spark at the flame's base and follow it (the paper's Fig. 2).
    #[command(after_help = TRACE_HELP)]
    Trace(TraceArgs),
    /// Many runs of one scene (axes of scene values times seeds), on this machine or as a
    /// Slurm job array; `wedge collect DIR` gathers them.
    #[command(after_help = WEDGE_HELP, args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Wedge(WedgeArgs),
    /// Watch and steer a scene live in a window (keys: `h` in the window, or below).
    #[command(after_help = VIEW_HELP)]
    View(ViewArgs),
    /// List the built-in scenes, or print one as TOML.
    #[command(after_help = EXIT_CODES)]
    Scenes(ScenesArgs),
    /// Check scene files and name every problem.
    #[command(after_help = EXIT_CODES)]
    Validate(ValidateArgs),
}

const RUN_HELP: &str = "\
Output (DIR, default out/SCENE-NAME):
  run.json                        resolved scene, method, seed, version, per-frame stats, metrics
  frames/frame_NNNNN.png          one per frame, from 00001 (not with --no-png)
  frames/frame_NNNNN.exr          with --export exr: linear half-float beauty, flame, sparks (3D: depth.Z)
  particles/frame_NNNNN.csv|.ply  with --export particles
  fields/frame_NNNNN_{u,v,T}.npy  with --export fields (_w too in 3D)
  fields/frame_NNNNN.vdb          with --export vdb: OpenVDB grids temperature and vel
  sparks.usda, usd/               with --export usd: USD points, one layer per frame (usd/frame_NNNNN.usda)
  preview.gif                     with --gif
  .fireflake-manifest             the files fireflake wrote here
  .fireflake-lock                 locked by the run writing the folder: one run per folder
Files are written whole (temporary name, then rename). A folder holding anything is refused unless \
--force, or unless it is the default folder and holds only an earlier run; --force replaces an earlier \
run's files and never touches files fireflake did not write. A folder another run is writing is refused \
(exit 4), --force or not. run.json is there from the start, marked \"completed\": false until the end, and \
names the checkpoint to resume from.

Checkpoints: DIR/checkpoint.ffc holds the scene, the options, the frames done and the whole simulation \
state (fields, sparks, emitter memory, step counter; random draws are keyed by seed, spark id and step). \
`run --resume DIR` continues from it bit for bit: the frames it writes are the bytes a straight run writes.

Exit codes:
  0 success, 2 usage, 3 invalid scene, 4 I/O, 5 simulation diverged, 130 interrupted (Ctrl-C)";

const COMPARE_HELP: &str = "\
Output (DIR, default out/SCENE-NAME-compare):
  frames/frame_NNNNN.png   paper on the left half, kim2017 on the right half, each labelled
  metrics.md               the metrics table (also printed)
  compare.json             scene, both methods' per-frame stats and run metrics

Exit codes:
  0 success, 2 usage, 3 invalid scene, 4 I/O, 5 simulation diverged";

const TRACE_HELP: &str = "\
Output (DIR, default out/SCENE-NAME-trace-METHOD):
  trace.csv    step,x,y,vx,vy from the release on
  trace.png    the path over the flame, axes in domain units
  trace.json   release point, steps, why the trace ended, sideways reversals

Exit codes:
  0 success, 2 usage, 3 invalid scene, 4 I/O, 5 simulation diverged";

const WEDGE_HELP: &str = "\
A SPEC (TOML; `fireflake wedge --print-example` prints one; docs/wedge.md) names a base scene, the run \
options and axes: dotted scene keys with lists of values or { from, to, steps }, plus seeds. The runs are \
the product of the axes (zip = true pairs them), each under every seed; every run is validated before any \
starts.

Output (DIR):
  runs/NNNN/         run NNNN's `run` outputs (run.json, frames/, exports) and its scene.toml
  plan.json          each run's axis values and seed
  logs/              NNNN.log (local), slurm-JOB_TASK.log (Slurm)
  wedge.sbatch       with --engine slurm: the job array
  wedge.csv, wedge.md, wedge.json, contact.png, plots/METRIC-vs-AXIS.png   (wedge collect)
`--index N` runs run N alone: the command each local child, each Slurm task and any farm manager runs. \
It is idempotent: a finished run is skipped, an interrupted one resumes from its checkpoint.

Exit codes:
  0 success, 2 usage (--index out of range), 3 invalid spec or run scene, 4 I/O (sbatch missing with \
--submit, a run folder of another scene), 5 run N diverged (--index), 6 some runs failed, 130 interrupted";

/// `fireflake wedge`.
#[derive(Debug, Clone, Args)]
pub struct WedgeArgs {
    /// `collect DIR`.
    #[command(subcommand)]
    action: Option<WedgeAction>,
    /// The wedge spec (TOML).
    #[arg(value_name = "SPEC", required_unless_present = "print_example")]
    spec: Option<PathBuf>,
    /// The wedge's folder.
    #[arg(long, short, value_name = "DIR", required_unless_present = "print_example")]
    out: Option<PathBuf>,
    /// Where the runs run: on this machine, or as a Slurm job array.
    #[arg(long, value_enum, default_value_t = Engine::Local, value_name = "E")]
    engine: Engine,
    /// Runs at a time [default: local, the cores over the spec's `threads`; slurm, the
    /// spec's `slurm.max_parallel`, else no limit].
    #[arg(long, short, value_name = "K", value_parser = clap::value_parser!(u32).range(1..=10_000))]
    jobs: Option<u32>,
    /// With --engine slurm: submit DIR/wedge.sbatch with `sbatch`.
    #[arg(long)]
    submit: bool,
    /// With --submit: wait for the array to end, then collect; exit 6 naming the runs
    /// that failed.
    #[arg(long, requires = "submit")]
    wait: bool,
    /// Run only run N (from 0) into DIR/runs/NNNN: what each local child and each Slurm
    /// task runs, and what another farm manager calls.
    #[arg(long, value_name = "N", conflicts_with_all = ["engine", "jobs", "submit", "wait"])]
    index: Option<u64>,
    /// Print a commented spec to start from (six short runs of the default scene).
    #[arg(long, exclusive = true)]
    print_example: bool,
}

/// The actions of `fireflake wedge`.
#[derive(Debug, Clone, Subcommand)]
pub enum WedgeAction {
    /// Gather a wedge's runs: wedge.csv, wedge.md, wedge.json, contact.png, plots/.
    Collect {
        /// The wedge's folder (the --out of `fireflake wedge`).
        #[arg(value_name = "DIR")]
        dir: PathBuf,
    },
}
const VIEW_HELP: &str = "\
Keys and mouse:
  space        pause or resume
  .            one step (pauses)
  m            switch method (paper, kim2017), from the current state
  b            both methods side by side (paper left), from the current state
  c            next colour mode (glow, kind, speed)
  left drag    move the flame source (3D: across the floor)
  right drag   orbit the camera (3D); the wheel zooms
  r            restart from an empty flame with the current values
  s            save the frame as view_NNNNN.png in the working folder (never replacing a file;
               without the overlay: the picture `run` writes for that frame)
  + -          chaos phi up, down (by 0.05)
  [ ]          emission k_e down, up (by 0.1)
  h            show or hide the keys
  q, Esc       close

The overlay shows frames per second, the step time, live sparks, the frame, and the values the keys \
change. Needs a display (X11 or Wayland); drawn on the CPU.

Exit codes:
  0 success (window closed, or --quit-after frames shown), 2 usage (or a build without the `view` \
feature), 3 invalid scene, 4 no display";

/// Scene selection and overrides, shared by `run`, `compare` and `trace`.
#[derive(Debug, Clone, Args)]
#[command(next_help_heading = "Scene")]
pub struct SceneArgs {
    /// A scene TOML file or a built-in scene's name [default: rising-flame].
    #[arg(value_name = "SCENE")]
    pub scene: Option<String>,
    /// Seed of every random choice: emission, chaos, inlet flicker [default: the scene's].
    #[arg(long, value_name = "S")]
    pub seed: Option<u64>,
    /// Grid cells across (the height keeps the scene's aspect ratio); for quick looks.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(8..=MAX_SIZE_FLAG))]
    pub size: Option<u16>,
}

/// Output folder options.
#[derive(Debug, Clone, Args)]
#[command(next_help_heading = "Output")]
pub struct OutArgs {
    /// Output folder.
    #[arg(long, short, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Write into a folder that holds other files (they are kept as they are) or an
    /// earlier run (its files are replaced).
    #[arg(long)]
    pub force: bool,
}

/// Frame options.
#[derive(Debug, Clone, Args)]
#[command(next_help_heading = "Frames")]
pub struct RenderArgs {
    /// Spark colours: glow (by temperature), kind (dispersed pink, near-flame blue), speed
    /// (blue slow to red fast).
    #[arg(long, value_enum, default_value_t = ColorBy::Glow, value_name = "MODE")]
    pub color_by: ColorBy,
    /// Pixels per grid cell.
    #[arg(long, default_value_t = 1, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=MAX_SCALE))]
    pub scale: u32,
    /// Motion-blur streak as a fraction of one step's motion (0 = points).
    #[arg(long, default_value_t = 0.5, value_name = "F", value_parser = unit_interval)]
    pub shutter: f32,
    /// Speed drawn fully red under --color-by speed, domain units per second.
    #[arg(long, default_value_t = 0.6, value_name = "V", value_parser = positive)]
    pub speed_max: f32,
}

impl RenderArgs {
    fn settings(&self) -> RenderSettings {
        RenderSettings {
            scale: self.scale,
            color_by: self.color_by,
            shutter: self.shutter,
            speed_max: self.speed_max,
            ..RenderSettings::default()
        }
    }
}

fn unit_interval(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if (0.0..=1.0).contains(&v) { Ok(v) } else { Err(format!("must be in [0, 1], got {s}")) }
}

fn positive(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 { Ok(v) } else { Err(format!("must be a positive number, got {s}")) }
}

/// What `--export` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Export {
    /// particles/frame_NNNNN.csv and .ply.
    Particles,
    /// fields/frame_NNNNN_{u,v,T}.npy (and _w in 3D).
    Fields,
    /// sparks.usda: USD points, one layer per frame in usd/ (Houdini, Blender, usdview).
    Usd,
    /// fields/frame_NNNNN.vdb: OpenVDB `temperature` and `vel` grids.
    Vdb,
    /// frames/frame_NNNNN.exr: linear half-float layers beauty, flame, sparks (and depth
    /// in 3D), next to the PNG frames (Nuke).
    Exr,
}

/// `fireflake run`.
#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Spark method [default: the scene's].
    #[arg(long, value_parser = parse_method, value_name = "M")]
    method: Option<Method>,
    /// Frames to write [default: the scene's `frames`, 300 for the built-ins].
    #[arg(long, short = 'n', value_name = "N", value_parser = clap::value_parser!(u64).range(1..=ff_sim::Scene::MAX_FRAMES as u64))]
    frames: Option<u64>,
    #[command(flatten)]
    out: OutArgs,
    #[command(flatten)]
    render: RenderArgs,
    /// Also write these, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', value_name = "WHAT", help_heading = "Output")]
    export: Vec<Export>,
    /// Draw no frames (statistics and exports only).
    #[arg(long)]
    no_render: bool,
    /// Write no PNG frames (with --export exr: EXR frames only).
    #[arg(long, help_heading = "Output")]
    no_png: bool,
    /// Also write preview.gif (every few frames, at most 256 pixels across).
    #[arg(long, conflicts_with = "no_render")]
    gif: bool,
    /// Write DIR/checkpoint.ffc every K frames and at the last frame (it is always written
    /// when Ctrl-C stops a run), to continue from with --resume.
    #[arg(long, value_name = "K", help_heading = "Checkpoints",
          value_parser = clap::value_parser!(u64).range(1..=ff_sim::Scene::MAX_FRAMES as u64))]
    checkpoint_every: Option<u64>,
    /// Continue the run in DIR from its checkpoint, writing into DIR, up to --frames
    /// [default: the frame count it was started with]. The scene and every output option
    /// come from the checkpoint.
    #[arg(long, value_name = "DIR", help_heading = "Checkpoints",
          conflicts_with_all = ["scene", "seed", "size", "method", "out", "force", "export", "no_render", "no_png",
                                "gif", "color_by", "scale", "shutter", "speed_max"])]
    resume: Option<PathBuf>,
}

/// `fireflake compare`.
#[derive(Debug, Clone, Args)]
pub struct CompareArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Frames to write [default: the scene's `frames`].
    #[arg(long, short = 'n', value_name = "N", value_parser = clap::value_parser!(u64).range(1..=ff_sim::Scene::MAX_FRAMES as u64))]
    frames: Option<u64>,
    #[command(flatten)]
    out: OutArgs,
    #[command(flatten)]
    render: RenderArgs,
    /// Draw no frames (metrics only).
    #[arg(long)]
    no_render: bool,
}

/// `fireflake trace`.
#[derive(Debug, Clone, Args)]
pub struct TraceArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Spark method [default: the scene's].
    #[arg(long, value_parser = parse_method, value_name = "M")]
    method: Option<Method>,
    /// Most steps to follow the spark.
    #[arg(long, help_heading = "Trace", default_value_t = 200, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=MAX_TRACE_STEPS as u64))]
    steps: u64,
    /// Steps of flame before the release, so there is buoyant gas to rise in.
    #[arg(long, help_heading = "Trace", default_value_t = 40, value_name = "N", value_parser = clap::value_parser!(u64).range(0..=MAX_TRACE_STEPS as u64))]
    warmup: u64,
    #[command(flatten)]
    out: OutArgs,
}

/// `fireflake view`.
#[derive(Debug, Clone, Args)]
pub struct ViewArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Spark method at the start [default: the scene's].
    #[arg(long, value_parser = parse_method, value_name = "M")]
    method: Option<Method>,
    #[command(flatten)]
    render: RenderArgs,
    /// Close after N simulated frames and print `frames N, mean fps X, mean step ms Y`.
    #[arg(long, value_name = "N", help_heading = "View", value_parser = clap::value_parser!(u64).range(1..=ff_sim::Scene::MAX_FRAMES as u64))]
    quit_after: Option<u64>,
    /// Start paused, on the flame before its first step (`.` steps, space runs).
    #[arg(long, help_heading = "View")]
    paused: bool,
}

/// `fireflake scenes`.
#[derive(Debug, Clone, Args)]
pub struct ScenesArgs {
    /// Print this built-in scene as TOML.
    #[arg(long, value_name = "NAME", value_parser = clap::builder::PossibleValuesParser::new(BUILTINS.iter().map(|b| b.name)))]
    print: Option<String>,
}

/// `fireflake validate`.
#[derive(Debug, Clone, Args)]
pub struct ValidateArgs {
    /// Scene files (or built-in names) to check.
    #[arg(required = true, value_name = "SCENE")]
    scenes: Vec<String>,
}

/// Most pixels in one frame (4096 x 4096): the renderer holds 12 bytes per pixel.
pub const MAX_FRAME_PIXELS: u64 = 4096 * 4096;

/// Refuses (exit 2) a `--scale` that would make frames of more than
/// [`MAX_FRAME_PIXELS`] for this grid, before anything is allocated; `panels` frames sit
/// side by side (2 under `compare`).
pub(crate) fn check_frame_size(
    doc: &ff_sim::Scene,
    render: Option<&RenderSettings>,
    panels: u64,
) -> CliResult<()> {
    let Some(r) = render else { return Ok(()) };
    let (w, h) = match doc.fluid.shape() {
        Ok(shape) if shape.is_3d() => {
            let e = shape.extent3();
            let camera = doc.camera.unwrap_or_else(|| ff_sim::Camera::framing([e.x, e.y, e.z]));
            let (w, h) = crate::render3d::Renderer3::frame_size(shape, &camera, r.scale);
            (u64::from(w) * panels, u64::from(h))
        }
        _ => (doc.fluid.nx as u64 * u64::from(r.scale) * panels, doc.fluid.ny as u64 * u64::from(r.scale)),
    };
    if w.saturating_mul(h) > MAX_FRAME_PIXELS {
        return Err(CliError::usage(format!(
            "--scale {} makes {w} x {h} pixel frames of this {} x {} grid; frames are at most {MAX_FRAME_PIXELS} \
             pixels (4096 x 4096): choose a smaller --scale or --size",
            r.scale, doc.fluid.nx, doc.fluid.ny
        )));
    }
    Ok(())
}

fn parse_method(s: &str) -> Result<Method, String> {
    s.parse()
}

fn policy(out: &OutArgs) -> Policy {
    if out.force {
        Policy::Force
    } else if out.out.is_none() {
        Policy::ReplaceEarlierRun
    } else {
        Policy::EmptyOnly
    }
}

fn overrides(s: &SceneArgs, method: Option<Method>, frames: Option<u64>) -> Overrides {
    Overrides { method, seed: s.seed, frames: frames.map(|f| f as usize), size: s.size.map(usize::from) }
}

/// Runs a parsed command line.
pub fn execute(cli: Cli) -> CliResult<()> {
    if let Some(n) = cli.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(usize::from(n))
            .build_global()
            .map_err(|e| CliError::usage(format!("cannot start {n} threads: {e}")))?;
    }
    let quiet = cli.quiet;
    let Some(command) = cli.command else {
        return Err(CliError::usage("no command"));
    };
    match command {
        Command::Run(a) if a.resume.is_some() => {
            let (plan, lock) = resume_plan(&a, quiet)?;
            run(&plan, Some(lock))
        }
        Command::Run(a) => {
            let scene =
                session::load_valid(a.scene.scene.as_deref(), &overrides(&a.scene, a.method, a.frames))?;
            let out = a.out.out.clone().unwrap_or_else(|| PathBuf::from("out").join(slug(&scene.doc.name)));
            let plan = RunPlan {
                frames: scene.doc.frames,
                scene,
                out,
                policy: policy(&a.out),
                render: (!a.no_render).then(|| a.render.settings()),
                outputs: Outputs {
                    png: !a.no_png,
                    particles: a.export.contains(&Export::Particles),
                    fields: a.export.contains(&Export::Fields),
                    usd: a.export.contains(&Export::Usd),
                    vdb: a.export.contains(&Export::Vdb),
                    exr: a.export.contains(&Export::Exr),
                },
                gif: a.gif,
                quiet,
                checkpoint_every: a.checkpoint_every.map(|k| k as usize),
                resume: None,
            };
            if plan.outputs.exr && plan.render.is_none() {
                return Err(CliError::usage(
                    "--export exr writes rendered frames: it cannot go with --no-render",
                ));
            }
            check_frame_size(&plan.scene.doc, plan.render.as_ref(), 1)?;
            run(&plan, None)
        }
        Command::Compare(a) => {
            let scene = session::load_valid(a.scene.scene.as_deref(), &overrides(&a.scene, None, a.frames))?;
            let out =
                a.out.out.clone().unwrap_or_else(|| {
                    PathBuf::from("out").join(format!("{}-compare", slug(&scene.doc.name)))
                });
            let plan = ComparePlan {
                frames: scene.doc.frames,
                scene,
                out,
                policy: policy(&a.out),
                render: (!a.no_render).then(|| a.render.settings()),
                quiet,
            };
            check_frame_size(&plan.scene.doc, plan.render.as_ref(), 2)?;
            compare(&plan)
        }
        Command::Trace(a) => {
            let scene = session::load_valid(a.scene.scene.as_deref(), &overrides(&a.scene, a.method, None))?;
            let out = a.out.out.clone().unwrap_or_else(|| {
                PathBuf::from("out").join(format!("{}-trace-{}", slug(&scene.doc.name), scene.doc.method))
            });
            let plan = TracePlan {
                scene,
                out,
                policy: policy(&a.out),
                steps: a.steps as usize,
                warmup: a.warmup as usize,
                quiet,
            };
            run_trace(&plan)
        }
        Command::View(a) => {
            let scene = session::load_valid(a.scene.scene.as_deref(), &overrides(&a.scene, a.method, None))?;
            let plan = ViewPlan {
                scene,
                render: a.render.settings(),
                quit_after: a.quit_after,
                paused: a.paused,
                save_dir: PathBuf::from("."),
                quiet,
            };
            check_frame_size(&plan.scene.doc, Some(&plan.render), 1)?;
            view(&plan)
        }
        Command::Scenes(a) => {
            match a.print {
                Some(name) => {
                    let doc = scenes::builtin(&name)
                        .ok_or_else(|| CliError::usage(format!("no built-in scene `{name}`")))?;
                    print!("{}", scene_file::to_toml(&doc));
                }
                None => {
                    if !quiet {
                        println!(
                            "Built-in scenes (use the name as SCENE, or `fireflake scenes --print NAME`):"
                        );
                    }
                    for b in BUILTINS {
                        let d = (b.build)();
                        println!("  {:<20} {} x {}  {}", b.name, d.fluid.nx, d.fluid.ny, b.about);
                    }
                }
            }
            Ok(())
        }
        Command::Validate(a) => validate(&a.scenes, quiet),
        Command::Wedge(a) => match a.action {
            Some(WedgeAction::Collect { dir }) => wedge::collect::collect(&dir, quiet).map(|_| ()),
            None if a.print_example => {
                print!("{}", wedge::EXAMPLE);
                Ok(())
            }
            None => wedge::execute(&WedgePlan {
                spec: a.spec.unwrap_or_default(),
                out: a.out.unwrap_or_default(),
                engine: a.engine,
                jobs: a.jobs,
                submit: a.submit,
                wait: a.wait,
                index: a.index,
                threads: cli.threads,
                quiet,
            }),
        },
    }
}

/// The plan of `run --resume DIR`, and DIR's lock, taken before the checkpoint is read
/// (so no other run can change it meanwhile).
fn resume_plan(a: &RunArgs, quiet: bool) -> CliResult<(RunPlan, FolderLock)> {
    let dir = a.resume.clone().unwrap_or_default();
    // A folder without a checkpoint is refused as it is (not even locked).
    if std::fs::symlink_metadata(dir.join(resume::CHECKPOINT_FILE))
        .is_err_and(|e| e.kind() == std::io::ErrorKind::NotFound)
    {
        return Err(resume::no_checkpoint(&dir));
    }
    let lock = FolderLock::take(&dir)?;
    let plan = crate::run::resume_plan(
        &lock,
        a.frames.map(|f| f as usize),
        a.checkpoint_every.map(|k| k as usize),
        quiet,
    )?;
    Ok((plan, lock))
}

fn validate(args: &[String], quiet: bool) -> CliResult<()> {
    let mut worst: Option<CliError> = None;
    for arg in args {
        let result = scene_file::load(Some(arg)).and_then(|loaded| {
            let problems = scene_file::problems(&loaded.doc, loaded.text.as_deref());
            if problems.is_empty() {
                Ok(loaded)
            } else {
                Err(scene_file::scene_error(&session::source_label(&loaded.source), &problems))
            }
        });
        match result {
            Ok(l) => {
                if !quiet {
                    let d = &l.doc;
                    println!(
                        "{arg}: ok ({}: {} x {} cells, dt {}, {}, {} source{}, {} frames{})",
                        d.name,
                        d.fluid.nx,
                        d.fluid.ny,
                        d.fluid.dt,
                        d.method,
                        d.fluid.sources.len(),
                        if d.fluid.sources.len() == 1 { "" } else { "s" },
                        d.frames,
                        if d.wind.is_some_and(|w| w.is_active()) { ", wind" } else { "" }
                    );
                }
            }
            Err(e) => {
                eprintln!("error: {e}");
                if worst.as_ref().is_none_or(|w| w.kind.exit_code() < e.kind.exit_code()) {
                    worst = Some(e);
                }
            }
        }
    }
    match worst {
        Some(mut e) => {
            e.message.clear();
            Err(e)
        }
        None => Ok(()),
    }
}
