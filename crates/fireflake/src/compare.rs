//! `fireflake compare`: one flame and seed under `paper` and `kim2017`, side by side.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use ff_sim::{Method, RunMetrics};
use image::RgbImage;
use serde::Serialize;

use crate::error::{CliError, CliResult};
use crate::font;
use crate::frames::{Frame, FrameRenderer};
use crate::output::{OutDir, Policy};
use crate::render::{RenderSettings, encode_png};
use crate::resume;
use crate::run::{DivergedJson, frame_png};
use crate::scene_file::LoadedScene;
use crate::session::{self, FrameStats, Totals, VERSION, secs};
use ff_sim::Scene;

/// What `compare` does.
#[derive(Debug, Clone)]
pub struct ComparePlan {
    /// The validated scene (its `method` is ignored).
    pub scene: LoadedScene,
    /// The output folder.
    pub out: PathBuf,
    /// How an existing folder is treated.
    pub policy: Policy,
    /// Frames to write.
    pub frames: usize,
    /// Rendering settings (each half); `None` writes only the metrics.
    pub render: Option<RenderSettings>,
    /// Print nothing but errors.
    pub quiet: bool,
}

/// The two methods, left then right.
pub const METHODS: [Method; 2] = [Method::Paper, Method::Kim2017];

/// How the paper's claim compares the two methods.
#[derive(Debug, Clone, Copy)]
enum Claim {
    /// `paper` above `kim2017`.
    Higher,
    /// `paper` above 0, `kim2017` exactly 0 (structurally: no chaos term).
    OnlyPaper,
    /// No claim: reported for information, never marked as holding or not.
    Info,
}

/// Each metric: its name in `RunMetrics`, what it measures, and the paper's claim.
const ROWS: &[(&str, &str, Claim)] = &[
    (
        "cool_spread",
        "Fig. 3: share of the domain's tiles (1/32 of the width) holding a spark in cool air (T_i < 0.1)",
        Claim::Higher,
    ),
    ("speed_spread", "Fig. 5: spread of speeds among neighbours (std / mean)", Claim::Higher),
    ("reversals_per_rise", "Fig. 2: sideways velocity reversals per unit of rise", Claim::Higher),
    ("dispersed_fraction", "Fig. 4: fraction of dispersed (pink) sparks", Claim::OnlyPaper),
    ("dispersed_cool_fraction", "Fig. 3: fraction dispersed and in cool air", Claim::OnlyPaper),
    ("coverage", "Fig. 3: share of the domain's 16-cell tiles holding a spark", Claim::Higher),
    ("cool_fraction", "fraction of sparks in cool air (T_i < sparks.cool_threshold)", Claim::Info),
];

/// The paper's metrics: each one's name in `RunMetrics` (and `run.json`) and what it
/// measures, in the table's order.
pub(crate) fn metric_rows() -> impl Iterator<Item = (&'static str, &'static str)> {
    ROWS.iter().map(|(name, what, _)| (*name, *what))
}

fn metric(m: &RunMetrics, name: &str) -> f64 {
    match name {
        "cool_spread" => m.cool_spread,
        "cool_fraction" => m.cool_fraction,
        "speed_spread" => m.speed_spread,
        "reversals_per_rise" => m.reversals_per_rise,
        "dispersed_fraction" => m.dispersed_fraction,
        "dispersed_cool_fraction" => m.dispersed_cool_fraction,
        _ => m.coverage,
    }
}

/// The metrics table as Markdown: each metric under both methods, the paper's claim
/// and whether this run bears it out (`-` for a metric reported for information only).
#[must_use]
pub fn metrics_table(doc: &Scene, frames: usize, paper: &RunMetrics, kim: &RunMetrics) -> String {
    let mut s = format!(
        "# {}: paper vs kim2017\n\nSame flame and seed ({}), {frames} frames of {} x {} cells, dt {}. \
         Each value is the run's mean over frames (reversals: over the whole run).\n\n\
         | metric | paper | kim2017 | what it measures | the paper claims | holds |\n|---|---:|---:|---|---|---|\n",
        doc.name, doc.seed, doc.fluid.nx, doc.fluid.ny, doc.fluid.dt
    );
    for (name, what, claim) in ROWS {
        let (p, k) = (metric(paper, name), metric(kim, name));
        let (text, holds) = match claim {
            Claim::Higher => ("paper > kim2017", Some(p > k)),
            Claim::OnlyPaper => ("paper > 0 = kim2017", Some(p > 0.0 && k == 0.0)),
            Claim::Info => ("none (information only)", None),
        };
        let holds = match holds {
            Some(true) => "yes",
            Some(false) => "no",
            None => "-",
        };
        let _ = writeln!(s, "| {name} | {p:.4} | {k:.4} | {what} | {text} | {holds} |");
    }
    s
}

#[derive(Debug, Serialize)]
struct CompareJson<'a> {
    tool: &'static str,
    version: &'static str,
    command: &'static str,
    completed: bool,
    interrupted: bool,
    diverged: Option<(String, DivergedJson)>,
    scene_source: String,
    seed: u64,
    frames_requested: usize,
    frames_done: usize,
    layout: &'static str,
    metrics: Metrics,
    timings: Totals,
    scene: &'a Scene,
    frames: PerMethod<'a>,
}

#[derive(Debug, Serialize)]
struct Metrics {
    paper: RunMetrics,
    kim2017: RunMetrics,
}

#[derive(Debug, Serialize)]
struct PerMethod<'a> {
    paper: &'a [FrameStats],
    kim2017: &'a [FrameStats],
}

/// Side by side: `left | right`, each labelled in its top-left corner.
#[must_use]
pub fn side_by_side(left: &RgbImage, right: &RgbImage, labels: [&str; 2]) -> RgbImage {
    let (w, h) = (left.width(), left.height().max(right.height()));
    let mut img = RgbImage::new(w + right.width(), h);
    image::imageops::replace(&mut img, left, 0, 0);
    image::imageops::replace(&mut img, right, i64::from(w), 0);
    let scale = (w / 220).max(1);
    let pad = i64::from(4 * scale);
    font::draw_text(&mut img, pad, pad, labels[0], scale, [235, 235, 235]);
    font::draw_text(&mut img, i64::from(w) + pad, pad, labels[1], scale, [235, 235, 235]);
    img
}

/// Runs the comparison.
pub fn compare(plan: &ComparePlan) -> CliResult<()> {
    if plan.scene.doc.dim() == 3 { compare_in::<ff_sim::D3>(plan) } else { compare_in::<ff_sim::D2>(plan) }
}

/// [`compare`] in dimension `D`.
fn compare_in<D: ff_sim::Dim>(plan: &ComparePlan) -> CliResult<()> {
    let started = Instant::now();
    let doc = &plan.scene.doc;
    let mut sims = Vec::new();
    for m in METHODS {
        let mut d = doc.clone();
        d.method = m;
        sims.push(session::build_sim::<D>(&d, true)?);
    }
    let mut planned = vec!["compare.json".to_owned(), "metrics.md".to_owned()];
    if plan.render.is_some() {
        planned.extend((1..=plan.frames).map(frame_png));
    }
    let mut out = OutDir::prepare(&plan.out, planned, plan.policy)?;
    let mut renderers: Vec<FrameRenderer> = plan
        .render
        .map(|s| vec![FrameRenderer::of(&sims[0], s), FrameRenderer::of(&sims[1], s)])
        .unwrap_or_default();
    let bar = session::progress(plan.frames as u64, plan.quiet, "comparing");
    let mut stats: [Vec<FrameStats>; 2] = [Vec::new(), Vec::new()];
    let mut totals = Totals::default();
    let mut diverged = None;
    let mut interrupted = false;
    resume::install_interrupt_handler(plan.quiet);
    'frames: for k in 1..=plan.frames {
        let t0 = Instant::now();
        let (a, b) = sims.split_at_mut(1);
        let (ra, rb) = rayon::join(|| a[0].step(), || b[0].step());
        let step_secs = secs(t0.elapsed());
        for (i, r) in [ra, rb].into_iter().enumerate() {
            match r {
                Ok(r) => stats[i].push(FrameStats::new(k, &r, step_secs)),
                Err(d) => {
                    diverged = Some((METHODS[i], d));
                    stats[1 - i].truncate(k - 1);
                    break 'frames;
                }
            }
        }
        totals.simulate += step_secs;
        for s in &stats {
            totals.phases.accumulate(&s[k - 1].times.phases);
        }
        if let [ra, rb] = renderers.as_mut_slice() {
            let t0 = Instant::now();
            let (ia, ib) =
                rayon::join(|| ra.render(&Frame::of(&sims[0])), || rb.render(&Frame::of(&sims[1])));
            let img = side_by_side(&ia, &ib, ["paper", "kim2017"]);
            let png = encode_png(&img, false);
            totals.render += secs(t0.elapsed());
            let t0 = Instant::now();
            if let Err(e) = out.write(&frame_png(k), &png) {
                bar.finish_and_clear();
                let _ = out.finish();
                return Err(e);
            }
            totals.write += secs(t0.elapsed());
        }
        bar.inc(1);
        // Ctrl-C: stop after this whole frame, and write the results so far.
        if resume::interrupted() && k < plan.frames {
            interrupted = true;
            break;
        }
    }
    bar.finish_and_clear();
    totals.wall = secs(started.elapsed());
    let done = stats[0].len().min(stats[1].len());
    let (mp, mk) = (*sims[0].run_metrics(), *sims[1].run_metrics());
    let table = metrics_table(doc, done, &mp, &mk);
    let json = CompareJson {
        tool: "fireflake",
        version: VERSION,
        command: "compare",
        completed: diverged.is_none() && !interrupted,
        interrupted,
        diverged: diverged.as_ref().map(|(m, d)| (m.to_string(), DivergedJson::from(d))),
        scene_source: plan.scene.source.to_string(),
        seed: doc.seed,
        frames_requested: plan.frames,
        frames_done: done,
        layout: "each frame: paper on the left half, kim2017 on the right half",
        metrics: Metrics { paper: mp, kim2017: mk },
        timings: totals,
        scene: doc,
        frames: PerMethod { paper: &stats[0], kim2017: &stats[1] },
    };
    let text = serde_json::to_string_pretty(&json)
        .map_err(|e| CliError::io(format!("cannot format compare.json: {e}")))?;
    out.write("compare.json", text.as_bytes())?;
    out.write("metrics.md", table.as_bytes())?;
    out.finish()?;
    if let Some((m, d)) = diverged {
        return Err(session::diverged_error(&d, &format!("{} ({m})", doc.name)));
    }
    if interrupted {
        return Err(CliError::interrupted(format!(
            "{}: comparison interrupted after frame {done} of {}; every frame written is whole, and \
             compare.json and metrics.md cover the frames done (compare has no --resume: run it again)",
            doc.name, plan.frames
        )));
    }
    if !plan.quiet {
        println!("{table}");
        eprintln!(
            "fireflake: compared {} under paper and kim2017 (seed {}): {done} frames -> {}\n{}",
            doc.name,
            doc.seed,
            out.root().display(),
            session::timing_lines(&totals, " (phases summed over both methods)")
        );
    }
    Ok(())
}
