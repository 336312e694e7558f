//! `fireflake run`: one scene, frames and exports.

use std::path::PathBuf;
use std::time::Instant;

use ff_sim::{D2, D3, Dim, Diverged, RunMetrics, Simulation};
use image::RgbImage;
use serde::Serialize;

use crate::error::{CliError, CliResult};
use crate::frames::{Frame, FrameCopy, FrameRenderer};
use crate::output::{FolderLock, OutDir, Policy};
use crate::preview::Preview;
use crate::render::{RenderSettings, encode_png};
use crate::resume::{self, RunState};
use crate::scene_file::{self, LoadedScene, SceneSource};
use crate::session::{self, FrameStats, Totals, VERSION, secs};
use ff_sim::Scene;

/// What `run` does.
#[derive(Debug, Clone)]
pub struct RunPlan {
    /// The validated scene (overrides applied).
    pub scene: LoadedScene,
    /// The output folder.
    pub out: PathBuf,
    /// How an existing folder is treated.
    pub policy: Policy,
    /// Frames to write.
    pub frames: usize,
    /// Rendering settings; `None` renders nothing.
    pub render: Option<RenderSettings>,
    /// The files written besides `run.json` and the checkpoint.
    pub outputs: Outputs,
    /// Write `preview.gif`.
    pub gif: bool,
    /// Print nothing but errors.
    pub quiet: bool,
    /// Write a checkpoint every this many frames (and at the last frame).
    pub checkpoint_every: Option<usize>,
    /// The checkpoint this run continues from.
    pub resume: Option<Resume>,
}

/// The files a run writes besides `run.json` and its checkpoint: `--export` and
/// `--no-png`. Frames (PNG, EXR) are written only when the run renders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(default)]
pub struct Outputs {
    /// `frames/frame_NNNNN.png` (off with `--no-png`).
    pub png: bool,
    /// `particles/frame_NNNNN.csv` and `.ply` (`--export particles`).
    pub particles: bool,
    /// `fields/frame_NNNNN_{u,v,w,T}.npy` (`--export fields`).
    pub fields: bool,
    /// `sparks.usda` and its per-frame layers `usd/` (`--export usd`).
    pub usd: bool,
    /// `fields/frame_NNNNN.vdb` (`--export vdb`).
    pub vdb: bool,
    /// `frames/frame_NNNNN.exr` (`--export exr`).
    pub exr: bool,
}

impl Default for Outputs {
    /// PNG frames only.
    fn default() -> Self {
        Self { png: true, particles: false, fields: false, usd: false, vdb: false, exr: false }
    }
}

impl Outputs {
    /// The `--export` names in `run.json`, in a fixed order.
    #[must_use]
    pub fn export_names(&self) -> Vec<&'static str> {
        [
            (self.particles, "particles"),
            (self.fields, "fields"),
            (self.usd, "usd"),
            (self.vdb, "vdb"),
            (self.exr, "exr"),
        ]
        .into_iter()
        .filter_map(|(on, name)| on.then_some(name))
        .collect()
    }
}

/// A checkpoint read back for `run --resume`.
#[derive(Debug, Clone)]
pub struct Resume {
    /// The run's state at the checkpoint.
    pub state: RunState,
    /// The simulation's checkpoint.
    pub sim: Vec<u8>,
}

/// `run.json`. Written when the run starts (`completed: false`), rewritten after each
/// checkpoint and at the end, each time whole (temporary name, then rename), so a run
/// that was killed leaves one that says so and names the checkpoint to resume from.
#[derive(Debug, Serialize)]
struct RunJson<'a> {
    tool: &'static str,
    version: &'static str,
    command: &'static str,
    completed: bool,
    interrupted: bool,
    diverged: Option<DivergedJson>,
    checkpoint: Option<CheckpointJson>,
    resume_from: Option<ResumeFromJson>,
    resumed_from: Option<usize>,
    scene_source: String,
    method: String,
    seed: u64,
    frames_requested: usize,
    frames_done: usize,
    render: Option<RenderJson>,
    exports: Vec<&'static str>,
    totals: TotalsJson,
    metrics: RunMetrics,
    timings: Totals,
    scene: &'a Scene,
    frames: &'a [FrameStats],
}

/// Where a run diverged.
#[derive(Debug, Clone, Serialize)]
pub struct DivergedJson {
    /// The step (from 0).
    pub step: u64,
    /// The field that stopped being finite.
    pub field: &'static str,
}

impl From<&Diverged> for DivergedJson {
    fn from(d: &Diverged) -> Self {
        Self { step: d.step, field: d.field }
    }
}

/// The latest checkpoint in the folder.
#[derive(Debug, Serialize)]
struct CheckpointJson {
    file: &'static str,
    frame: usize,
    every: Option<usize>,
}

/// The checkpoint `run --resume DIR` goes on from.
#[derive(Debug, Serialize)]
struct ResumeFromJson {
    /// Its path, relative to the run's folder.
    checkpoint: &'static str,
    /// The frame it is the state after.
    frame: usize,
}

/// Where a run stands when its `run.json` is written.
#[derive(Debug, Clone, Copy)]
struct Status<'a> {
    completed: bool,
    interrupted: bool,
    diverged: Option<&'a Diverged>,
    /// The frame of the latest checkpoint in the folder.
    checkpoint: Option<usize>,
}

impl Status<'_> {
    /// A run still going, with its latest checkpoint.
    fn running(checkpoint: Option<usize>) -> Self {
        Self { completed: false, interrupted: false, diverged: None, checkpoint }
    }
}

#[derive(Debug, Serialize)]
struct RenderJson {
    settings: RenderSettings,
    width: u32,
    height: u32,
}

#[derive(Debug, Serialize)]
struct TotalsJson {
    emitted: u64,
    removed: ff_sim::Removed,
    live_at_end: usize,
}

/// The relative paths of frame `k`'s files.
#[must_use]
pub fn frame_png(k: usize) -> String {
    format!("frames/frame_{k:05}.png")
}

fn planned(plan: &RunPlan) -> Vec<String> {
    let mut v = vec!["run.json".to_owned(), resume::CHECKPOINT_FILE.to_owned()];
    let o = &plan.outputs;
    for k in 1..=plan.frames {
        if plan.render.is_some() && o.png {
            v.push(frame_png(k));
        }
        if plan.render.is_some() && o.exr {
            v.push(ff_export::exr::frame_path(k));
        }
        if o.particles {
            v.push(format!("particles/frame_{k:05}.csv"));
            v.push(format!("particles/frame_{k:05}.ply"));
        }
        if o.usd {
            v.push(ff_export::usd::frame_path(k));
        }
        if o.vdb {
            v.push(ff_export::vdb::frame_path(k));
        }
        if o.fields {
            let three_d = plan.scene.doc.dim() == 3;
            for c in ["u", "v", "w", "T"].into_iter().filter(|&c| c != "w" || three_d) {
                v.push(format!("fields/frame_{k:05}_{c}.npy"));
            }
        }
    }
    if plan.gif && plan.render.is_some() {
        v.push("preview.gif".into());
    }
    if o.usd {
        v.push(ff_export::usd::STAGE_PATH.into());
        v.push(ff_export::usd::MANIFEST_PATH.into());
    }
    v
}

/// What a run's exports keep from frame to frame: the USD stage's description and the
/// buffer of the `.vdb` bytes.
struct Exporter {
    /// The stage, its end frame the last frame written (`--export usd`).
    usd: Option<ff_export::usd::StageInfo>,
    /// Whether this process has written the USD manifest yet.
    manifest_written: bool,
    vdb: Vec<u8>,
}

impl Exporter {
    /// The exports of `plan` for `sim`; a scene whose sparks cannot be exported (a named
    /// column that is not a USD name) is refused before the run starts.
    fn new<D: Dim>(plan: &RunPlan, sim: &Simulation<D>) -> CliResult<Self> {
        let doc = &plan.scene.doc;
        let usd = match plan.outputs.usd {
            true => {
                let fps = ff_export::usd::frames_per_second(doc.fluid.dt);
                let mut info = ff_export::usd::StageInfo::new(fps, f64::from(doc.meters_per_unit()))
                    .with_columns_of(sim.sparks());
                info.volume = plan.outputs.vdb;
                info.validate().map_err(|e| CliError::scene(format!("--export usd: {e}")))?;
                Some(info)
            }
            false => None,
        };
        Ok(Self { usd, manifest_written: false, vdb: Vec::new() })
    }
}

/// The plan of `run --resume DIR` for the folder `lock` holds: everything from its
/// checkpoint but `frames` (default: the count the run was started with),
/// `checkpoint_every` (default: the run's) and `quiet`. Exit 4 when the checkpoint is
/// missing or damaged, 3 when its scene is invalid.
pub fn resume_plan(
    lock: &FolderLock,
    frames: Option<usize>,
    checkpoint_every: Option<usize>,
    quiet: bool,
) -> CliResult<RunPlan> {
    let dir = lock.root().to_path_buf();
    let (state, sim) = resume::read(&dir)?;
    let file = dir.join(resume::CHECKPOINT_FILE);
    let doc = scene_file::parse(&state.scene_toml)
        .map_err(|p| scene_file::scene_error(&format!("{} (its scene)", file.display()), &p))?;
    if doc.fingerprint() != state.scene_fingerprint {
        return Err(CliError::io(format!(
            "`{}`: the scene does not read back exactly as it was written; the checkpoint cannot \
             continue the run bit for bit",
            file.display()
        )));
    }
    let problems = scene_file::problems(&doc, Some(&state.scene_toml));
    if !problems.is_empty() {
        return Err(scene_file::scene_error(&format!("{} (its scene)", file.display()), &problems));
    }
    let frames = frames.unwrap_or(state.frames_requested);
    if frames < state.frame {
        return Err(CliError::usage(format!(
            "the checkpoint in `{}` is at frame {}; --frames must be at least that",
            dir.display(),
            state.frame
        )));
    }
    let plan = RunPlan {
        scene: LoadedScene { doc, source: SceneSource::Checkpoint(state.scene_source.clone()), text: None },
        out: dir,
        policy: Policy::Resume,
        frames,
        render: state.render,
        outputs: state.outputs,
        gif: state.gif,
        quiet,
        checkpoint_every: checkpoint_every.or(state.checkpoint_every),
        resume: Some(Resume { state, sim }),
    };
    Ok(plan)
}

/// Runs the plan: exit 0, or the error (exit 4 on I/O, 5 on divergence, 130 when
/// interrupted). `lock` is the output folder's lock when it was taken already (`--resume`
/// takes it before reading the checkpoint); otherwise the run takes it.
pub fn run(plan: &RunPlan, lock: Option<FolderLock>) -> CliResult<()> {
    if plan.scene.doc.dim() == 3 { run_in::<D3>(plan, lock) } else { run_in::<D2>(plan, lock) }
}

/// [`run`] in dimension `D`.
fn run_in<D: Dim>(plan: &RunPlan, lock: Option<FolderLock>) -> CliResult<()> {
    let started = Instant::now();
    let doc = &plan.scene.doc;
    let mut sim = session::build_sim::<D>(doc, true)?;
    let (start, mut frames, mut totals) = match &plan.resume {
        Some(r) => {
            sim.restore_checkpoint(&r.sim).map_err(|e| {
                CliError::io(format!("`{}`: {e}", plan.out.join(resume::CHECKPOINT_FILE).display()))
            })?;
            (r.state.frame, r.state.frames.clone(), r.state.totals)
        }
        None => (0, Vec::new(), Totals::default()),
    };
    let prior_wall = totals.wall;
    let lock = match lock {
        Some(l) => l,
        None => FolderLock::take(&plan.out)?,
    };
    let mut exporter = Exporter::new(plan, &sim)?;
    let mut out = OutDir::prepare_locked(lock, planned(plan), plan.policy)?;
    // Frames are drawn for what shows them: PNG or EXR files, or the GIF.
    let draws = plan.outputs.png || plan.outputs.exr || plan.gif;
    let mut renderer = plan.render.filter(|_| draws).map(|s| FrameRenderer::of(&sim, s));
    // The EXR frames' linear layers, drawn in the same pass as the picture.
    let mut layers = (plan.outputs.exr && renderer.is_some()).then(|| ff_export::exr::Layers::new(0, 0));
    let mut preview = (plan.gif && plan.render.is_some()).then(|| Preview::new(plan.frames));
    if let Some(p) = preview.as_mut() {
        reload_preview(p, &plan.out, start);
    }
    resume::install_interrupt_handler(plan.quiet);
    let bar = session::progress((plan.frames - start) as u64, plan.quiet, "simulating");
    let mut diverged = None;
    let mut interrupted = false;
    let mut checkpoint_frame = plan.resume.as_ref().map(|r| r.state.frame);
    // run.json from the start: a run killed from here on leaves one marked incomplete.
    let mut now = totals;
    now.wall = prior_wall + secs(started.elapsed());
    now.peak_rss_bytes = session::peak_rss_bytes();
    if let Err(e) = write_run_json(
        plan,
        &sim,
        renderer.as_ref(),
        &frames,
        now,
        Status::running(checkpoint_frame),
        &mut out,
    ) {
        let _ = out.finish();
        return Err(e);
    }
    // The picture of frame k is drawn while frame k + 1 is simulated (from a copy of what
    // it shows), so both cores have work: `pending` is the frame simulated but not drawn.
    let mut pending: Option<Pending<D>> = None;
    for k in start + 1..=plan.frames {
        let (stepped, drawn) = rayon::join(
            || {
                let t0 = Instant::now();
                let report = sim.step();
                (report, secs(t0.elapsed()))
            },
            || match (renderer.as_mut(), pending.as_ref()) {
                (Some(r), Some(p)) => Some(draw(r, layers.as_mut(), p, &plan.outputs)),
                _ => None,
            },
        );
        if let (Some(p), Some(d)) = (pending.take(), drawn)
            && let Err(e) = finish_frame(p, d, &mut out, preview.as_mut(), &mut totals, &mut frames, &bar)
        {
            bar.finish_and_clear();
            let _ = out.finish();
            return Err(e);
        }
        let (result, step_s) = stepped;
        let report = match result {
            Ok(r) => r,
            Err(d) => {
                diverged = Some(d);
                break;
            }
        };
        let mut stats = FrameStats::new(k, &report, step_s);
        if let Err(e) = write_exports(&sim, k, plan, &mut exporter, &mut out, &mut stats) {
            bar.finish_and_clear();
            let _ = out.finish();
            return Err(e);
        }
        if renderer.is_some() {
            pending = Some(Pending::new(&sim, k, stats));
        } else {
            totals.add(&stats.times);
            frames.push(stats);
            bar.inc(1);
        }
        interrupted = resume::interrupted() && k < plan.frames;
        let due = plan.checkpoint_every.is_some_and(|e| k % e == 0 || k == plan.frames);
        // Frame k is drawn and written before anything counts it as done.
        if (due || interrupted || k == plan.frames)
            && let (Some(r), Some(p)) = (renderer.as_mut(), pending.take())
        {
            let d = draw(r, layers.as_mut(), &p, &plan.outputs);
            if let Err(e) = finish_frame(p, d, &mut out, preview.as_mut(), &mut totals, &mut frames, &bar) {
                bar.finish_and_clear();
                let _ = out.finish();
                return Err(e);
            }
        }
        if due || interrupted {
            totals.wall = prior_wall + secs(started.elapsed());
            if let Err(e) = write_checkpoint(plan, &sim, &frames, &totals, &mut out) {
                bar.finish_and_clear();
                let _ = out.finish();
                return Err(e);
            }
            checkpoint_frame = Some(k);
            // The run goes on: run.json names the new checkpoint (at the end of the run,
            // the final run.json below does).
            if !interrupted && k < plan.frames {
                let mut now = totals;
                now.peak_rss_bytes = session::peak_rss_bytes();
                let status = Status::running(checkpoint_frame);
                if let Err(e) = write_run_json(plan, &sim, renderer.as_ref(), &frames, now, status, &mut out)
                {
                    bar.finish_and_clear();
                    let _ = out.finish();
                    return Err(e);
                }
            }
        }
        if interrupted {
            break;
        }
    }
    bar.finish_and_clear();
    let complete = diverged.is_none() && !interrupted;
    if let Some(p) = preview.take().filter(|_| complete) {
        let t0 = Instant::now();
        out.write("preview.gif", &p.encode())?;
        totals.write += secs(t0.elapsed());
    }
    totals.wall = prior_wall + secs(started.elapsed());
    totals.peak_rss_bytes = session::peak_rss_bytes();
    let status = Status {
        completed: complete,
        interrupted,
        diverged: diverged.as_ref(),
        checkpoint: checkpoint_frame,
    };
    write_run_json(plan, &sim, renderer.as_ref(), &frames, totals, status, &mut out)?;
    out.finish()?;
    let what = format!("{} ({})", doc.name, doc.method);
    if let Some(d) = diverged {
        return Err(session::diverged_error(&d, &what));
    }
    if interrupted {
        return Err(CliError::interrupted(format!(
            "{what}: interrupted after frame {} of {}; every frame written is whole and run.json is \
             marked incomplete; continue with `fireflake run --resume {}`",
            frames.len(),
            plan.frames,
            plan.out.display()
        )));
    }
    if !plan.quiet {
        eprintln!("{}", summary(plan, &sim, &totals, &out, renderer.as_ref()));
    }
    Ok(())
}

/// Writes `run.json` (replacing the previous one atomically): the run as it stands, with
/// the frames done so far.
fn write_run_json<D: Dim>(
    plan: &RunPlan,
    sim: &Simulation<D>,
    renderer: Option<&FrameRenderer>,
    frames: &[FrameStats],
    timings: Totals,
    status: Status<'_>,
    out: &mut OutDir,
) -> CliResult<()> {
    let doc = &plan.scene.doc;
    let exports = plan.outputs.export_names();
    let json = RunJson {
        tool: "fireflake",
        version: VERSION,
        command: "run",
        completed: status.completed,
        interrupted: status.interrupted,
        diverged: status.diverged.map(DivergedJson::from),
        checkpoint: status.checkpoint.map(|frame| CheckpointJson {
            file: resume::CHECKPOINT_FILE,
            frame,
            every: plan.checkpoint_every,
        }),
        resume_from: status
            .checkpoint
            .map(|frame| ResumeFromJson { checkpoint: resume::CHECKPOINT_FILE, frame }),
        resumed_from: plan.resume.as_ref().map(|r| r.state.frame),
        scene_source: plan.scene.source.to_string(),
        method: doc.method.to_string(),
        seed: doc.seed,
        frames_requested: plan.frames,
        frames_done: frames.len(),
        render: renderer.map(|r| RenderJson {
            settings: *r.settings(),
            width: r.size().0,
            height: r.size().1,
        }),
        exports,
        totals: TotalsJson {
            emitted: sim.emitted_total(),
            removed: sim.removed_total(),
            live_at_end: sim.sparks().len(),
        },
        metrics: *sim.run_metrics(),
        timings,
        scene: doc,
        frames,
    };
    let text = serde_json::to_string_pretty(&json)
        .map_err(|e| CliError::io(format!("cannot format run.json: {e}")))?;
    out.write("run.json", text.as_bytes())
}

/// Writes `checkpoint.ffc` (replacing the previous one atomically).
fn write_checkpoint<D: Dim>(
    plan: &RunPlan,
    sim: &Simulation<D>,
    frames: &[FrameStats],
    totals: &Totals,
    out: &mut OutDir,
) -> CliResult<()> {
    let doc = &plan.scene.doc;
    let state = RunState {
        version: VERSION.to_owned(),
        frame: frames.len(),
        frames_requested: plan.frames,
        scene_toml: scene_file::to_toml(doc),
        scene_source: plan.scene.source.to_string(),
        scene_fingerprint: doc.fingerprint(),
        render: plan.render,
        outputs: plan.outputs,
        gif: plan.gif,
        checkpoint_every: plan.checkpoint_every,
        frames: frames.to_vec(),
        totals: *totals,
    };
    let bytes = resume::encode(&state, &sim.checkpoint())?;
    // The frames first: a checkpoint on the disk implies every frame it counts is.
    out.sync_written()?;
    out.write_durable(resume::CHECKPOINT_FILE, &bytes)?;
    Ok(())
}

/// Puts frames `1..=upto` already on disk into the preview (a resumed run's GIF covers
/// the whole run). A frame that cannot be read is left out of the preview.
fn reload_preview(preview: &mut Preview, root: &std::path::Path, upto: usize) {
    for k in 1..=upto {
        if let Ok(img) = image::open(root.join(frame_png(k))) {
            preview.add(k, &img.to_rgb8());
        }
    }
}

/// A frame simulated but not yet drawn: its statistics and a copy of what its picture
/// shows, so that the simulation can go on while it is drawn.
struct Pending<D: Dim> {
    k: usize,
    stats: FrameStats,
    copy: FrameCopy<D>,
}

impl<D: Dim> Pending<D> {
    fn new(sim: &Simulation<D>, k: usize, stats: FrameStats) -> Self {
        Self { k, stats, copy: FrameCopy::of(sim) }
    }

    fn frame(&self) -> Frame<'_, D> {
        self.copy.frame()
    }
}

/// A drawn frame: the picture, its PNG bytes (unless `--no-png`), its EXR bytes (with
/// `--export exr`), and the seconds it all took.
struct Drawn {
    image: RgbImage,
    png: Option<Vec<u8>>,
    exr: Option<Result<Vec<u8>, ff_export::exr::ExrError>>,
    secs: f64,
}

/// Draws frame `p`, with its EXR layers into `layers` when given, and encodes its files.
fn draw<D: Dim>(
    renderer: &mut FrameRenderer,
    layers: Option<&mut ff_export::exr::Layers>,
    p: &Pending<D>,
    outputs: &Outputs,
) -> Drawn {
    let t0 = Instant::now();
    let (image, exr) = match layers {
        Some(layers) => {
            let image = renderer.render_with_layers(&p.frame(), layers);
            (image, Some(ff_export::exr::frame_exr(layers)))
        }
        None => (renderer.render(&p.frame()), None),
    };
    let png = outputs.png.then(|| encode_png(&image, false));
    Drawn { image, png, exr, secs: secs(t0.elapsed()) }
}

/// Writes a drawn frame's PNG, adds it to the preview, and records the frame as done.
fn finish_frame<D: Dim>(
    p: Pending<D>,
    d: Drawn,
    out: &mut OutDir,
    preview: Option<&mut Preview>,
    totals: &mut Totals,
    frames: &mut Vec<FrameStats>,
    bar: &indicatif::ProgressBar,
) -> CliResult<()> {
    let mut stats = p.stats;
    stats.times.render = d.secs;
    let t0 = Instant::now();
    if let Some(png) = &d.png {
        out.write(&frame_png(p.k), png)?;
    }
    if let Some(exr) = d.exr {
        let exr = exr.map_err(|e| CliError::io(format!("frame {}: cannot encode its EXR: {e}", p.k)))?;
        out.write(&ff_export::exr::frame_path(p.k), &exr)?;
    }
    if let Some(preview) = preview {
        preview.add(p.k, &d.image);
    }
    stats.times.write += secs(t0.elapsed());
    totals.add(&stats.times);
    frames.push(stats);
    bar.inc(1);
    Ok(())
}

/// Writes frame `k`'s particle and field exports, as the simulation holds them now.
fn write_exports<D: Dim>(
    sim: &Simulation<D>,
    k: usize,
    plan: &RunPlan,
    exporter: &mut Exporter,
    out: &mut OutDir,
    stats: &mut FrameStats,
) -> CliResult<()> {
    let t0 = Instant::now();
    if let Some(info) = exporter.usd.as_mut() {
        use ff_export::usd;
        let usd_error = |e: usd::UsdError| CliError::io(format!("--export usd, frame {k}: {e}"));
        if !exporter.manifest_written {
            out.write(usd::MANIFEST_PATH, usd::manifest_usda(info).map_err(usd_error)?.as_bytes())?;
            exporter.manifest_written = true;
        }
        out.write(
            &usd::frame_path(k),
            usd::frame_usda(sim.sparks(), k, info).map_err(usd_error)?.as_bytes(),
        )?;
        // The stage after its newest frame: it never names a layer that is not there.
        info.end_frame = k;
        out.write(usd::STAGE_PATH, usd::stage_usda(info).map_err(usd_error)?.as_bytes())?;
    }
    if plan.outputs.vdb {
        let f = sim.fluid();
        let options = ff_export::vdb::VdbOptions::default();
        ff_export::vdb::fields_vdb_into(&mut exporter.vdb, f.temperature(), f.velocity(), &options);
        out.write(&ff_export::vdb::frame_path(k), &exporter.vdb)?;
    }
    if plan.outputs.particles {
        let s = sim.sparks();
        out.write(&format!("particles/frame_{k:05}.csv"), ff_export::points::sparks_csv(s).as_bytes())?;
        let comment =
            format!("fireflake {VERSION} scene {} frame {k} time {}", sim.scene().name, sim.fluid().time());
        out.write(&format!("particles/frame_{k:05}.ply"), &ff_export::points::sparks_ply(s, &comment))?;
    }
    if plan.outputs.fields {
        let f = sim.fluid();
        out.write(&format!("fields/frame_{k:05}_u.npy"), &ff_export::npy::field_npy(&f.velocity().u))?;
        out.write(&format!("fields/frame_{k:05}_v.npy"), &ff_export::npy::field_npy(&f.velocity().v))?;
        if f.shape().is_3d() {
            out.write(&format!("fields/frame_{k:05}_w.npy"), &ff_export::npy::field_npy(&f.velocity().w))?;
        }
        out.write(&format!("fields/frame_{k:05}_T.npy"), &ff_export::npy::field_npy(f.temperature()))?;
    }
    stats.times.write += secs(t0.elapsed());
    Ok(())
}

/// Renders the current state of `sim` (for figures and tests).
#[must_use]
pub fn render_now<D: Dim>(sim: &Simulation<D>, settings: RenderSettings) -> RgbImage {
    FrameRenderer::of(sim, settings).render(&Frame::of(sim))
}

fn summary<D: Dim>(
    plan: &RunPlan,
    sim: &Simulation<D>,
    totals: &Totals,
    out: &OutDir,
    r: Option<&FrameRenderer>,
) -> String {
    let doc = &plan.scene.doc;
    let size = match r {
        Some(r) => format!(", {} x {} px", r.size().0, r.size().1),
        None => ", no frames drawn".into(),
    };
    let (replaced, kept) = out.replaced_and_kept();
    let mut folder = format!("  output   {} files, {:.1} MB", out.files_written(), out.bytes() as f64 / 1e6);
    if replaced > 0 {
        folder.push_str(&format!("; replaced an earlier run's {replaced} files"));
    }
    if kept > 0 {
        folder.push_str(&format!("; left {kept} other files as they were"));
    }
    format!(
        "fireflake: {} ({}, seed {}): {} frames of {} cells{size} -> {}\n  sparks   {} emitted, {} live \
         at the end, removed {}\n{}\n{}\n{folder}",
        doc.name,
        doc.method,
        doc.seed,
        plan.frames,
        session::grid_text(sim.fluid().shape()),
        out.root().display(),
        sim.emitted_total(),
        sim.sparks().len(),
        session::removed_line(&sim.removed_total()),
        session::timing_lines(totals, ""),
        session::metrics_line(sim.run_metrics()),
    )
}
