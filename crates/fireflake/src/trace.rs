//! `fireflake trace`: one spark released at the flame's base, followed step by step
//! (the paper's Fig. 2).

use std::fmt::Write as _;
use std::path::PathBuf;

use ff_fluid::SourceShape;
use ff_grid::{Field, Real, Vector};
use ff_sim::Method;
use serde::Serialize;

use crate::error::{CliError, CliResult};
use crate::output::{OutDir, Policy};
use crate::plot;
use crate::render::encode_png;
use crate::scene_file::LoadedScene;
use crate::session::{self, VERSION};
use ff_sim::Scene;

/// What `trace` does.
#[derive(Debug, Clone)]
pub struct TracePlan {
    /// The validated scene (its `method` is the traced method).
    pub scene: LoadedScene,
    /// The output folder.
    pub out: PathBuf,
    /// How an existing folder is treated.
    pub policy: Policy,
    /// Most steps to follow the spark.
    pub steps: usize,
    /// Steps of flame before the spark is released.
    pub warmup: usize,
    /// Print nothing but errors.
    pub quiet: bool,
}

/// One step of the traced spark.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TracePoint {
    /// Steps since release (0 = the release).
    pub step: usize,
    /// Position.
    pub x: Real,
    /// Position.
    pub y: Real,
    /// Velocity.
    pub vx: Real,
    /// Velocity.
    pub vy: Real,
}

/// A traced spark's path and the flame it rose through.
#[derive(Debug, Clone)]
pub struct Trace {
    /// The method that moved it.
    pub method: Method,
    /// Its states, from the release on.
    pub points: Vec<TracePoint>,
    /// Why the trace ended: `left the domain`, `too old`, `cooled`, `non-finite` or
    /// `steps` (the step limit).
    pub end: &'static str,
    /// The flame's temperature at the release.
    pub temperature: Field,
    /// `sparks.t_max`, for the colour map.
    pub t_max: Real,
    /// Sideways velocity reversals along the path.
    pub reversals: usize,
    /// Upward distance travelled.
    pub rise: f64,
}

/// The release point: just above the top edge of the first source, at its centre.
#[must_use]
pub fn release_point(doc: &Scene) -> Vector {
    let h = 1.0 / doc.fluid.nx as Real;
    match doc.fluid.sources.first().map(|s| s.region) {
        Some(SourceShape::Rect { centre, size }) => Vector::new(centre[0], centre[1] + 0.5 * size[1] + h),
        Some(SourceShape::Circle { centre, radius }) => Vector::new(centre[0], centre[1] + radius + h),
        // The 3D shapes (a 3D scene), by their cross-section through the centre.
        Some(SourceShape::Box { centre, size }) => Vector::new(centre[0], centre[1] + 0.5 * size[1] + h),
        Some(SourceShape::Sphere { centre, radius }) => Vector::new(centre[0], centre[1] + radius + h),
        None => Vector::new(0.5, 2.0 * h),
    }
}

/// Warms the flame up for `warmup` steps with emission off, releases one spark at the
/// flame's base and follows it for at most `steps` steps.
pub fn trace(doc: &Scene, steps: usize, warmup: usize) -> CliResult<Trace> {
    let mut sim = session::build_sim(doc, false)?;
    let what = format!("{} ({})", doc.name, doc.method);
    for _ in 0..warmup {
        sim.step().map_err(|d| session::diverged_error(&d, &what))?;
    }
    let p = release_point(doc);
    let v = sim.fluid().velocity().sample(p);
    let e = &doc.emission;
    let id = sim.spawn(p, v, 0.5 * (e.radius_min + e.radius_max));
    let temperature = sim.fluid().temperature().clone();
    let mut points = vec![TracePoint { step: 0, x: p.x, y: p.y, vx: v.x, vy: v.y }];
    let mut end = "steps";
    for k in 1..=steps {
        let report = sim.step().map_err(|d| session::diverged_error(&d, &what))?;
        let s = sim.sparks();
        let Some(i) = s.ids().iter().position(|&x| x == id) else {
            let r = report.removed;
            end = if r.left_domain > 0 {
                "left the domain"
            } else if r.too_old > 0 {
                "too old"
            } else if r.cooled > 0 {
                "cooled"
            } else {
                "non-finite"
            };
            break;
        };
        let (p, v) = (s.positions()[i], s.velocities()[i]);
        points.push(TracePoint { step: k, x: p.x, y: p.y, vx: v.x, vy: v.y });
    }
    let deadband = ff_sim::REVERSAL_DEADBAND;
    let reversals = points
        .windows(2)
        .filter(|w| {
            w[0].vx.abs() > deadband && w[1].vx.abs() > deadband && (w[0].vx > 0.0) != (w[1].vx > 0.0)
        })
        .count();
    let rise = points.windows(2).map(|w| f64::from((w[1].y - w[0].y).max(0.0))).sum();
    Ok(Trace { method: doc.method, points, end, temperature, t_max: doc.sparks.t_max, reversals, rise })
}

/// The path as CSV: `step,x,y,vx,vy`.
#[must_use]
pub fn trace_csv(t: &Trace) -> String {
    let mut s = String::from("step,x,y,vx,vy\n");
    for p in &t.points {
        let _ = writeln!(s, "{},{},{},{},{}", p.step, p.x, p.y, p.vx, p.vy);
    }
    s
}

#[derive(Debug, Serialize)]
struct TraceJson<'a> {
    tool: &'static str,
    version: &'static str,
    command: &'static str,
    method: String,
    seed: u64,
    warmup_steps: usize,
    max_steps: usize,
    steps_followed: usize,
    end: &'static str,
    release: [Real; 2],
    reversals: usize,
    rise: f64,
    reversals_per_rise: f64,
    scene_source: String,
    scene: &'a Scene,
}

/// Runs the plan: `trace.csv`, `trace.png` and `trace.json`.
pub fn run_trace(plan: &TracePlan) -> CliResult<()> {
    let doc = &plan.scene.doc;
    let planned = ["trace.csv", "trace.png", "trace.json"].map(str::to_owned);
    let mut out = OutDir::prepare(&plan.out, planned, plan.policy)?;
    let t = trace(doc, plan.steps, plan.warmup).inspect_err(|_| {
        let _ = out.finish();
    })?;
    out.write("trace.csv", trace_csv(&t).as_bytes())?;
    let img = plot::trace_plot(&t, 2);
    out.write("trace.png", &encode_png(&img, true))?;
    let first = t.points[0];
    let json = TraceJson {
        tool: "fireflake",
        version: VERSION,
        command: "trace",
        method: t.method.to_string(),
        seed: doc.seed,
        warmup_steps: plan.warmup,
        max_steps: plan.steps,
        steps_followed: t.points.len() - 1,
        end: t.end,
        release: [first.x, first.y],
        reversals: t.reversals,
        rise: t.rise,
        reversals_per_rise: if t.rise > 0.0 { t.reversals as f64 / t.rise } else { 0.0 },
        scene_source: plan.scene.source.to_string(),
        scene: doc,
    };
    let text = serde_json::to_string_pretty(&json)
        .map_err(|e| CliError::io(format!("cannot format trace.json: {e}")))?;
    out.write("trace.json", text.as_bytes())?;
    out.finish()?;
    if !plan.quiet {
        eprintln!(
            "fireflake: traced one spark of {} under {}: {} steps ({}), {} sideways reversals over a rise of {:.3} -> {}",
            doc.name,
            t.method,
            t.points.len() - 1,
            t.end,
            t.reversals,
            t.rise,
            out.root().display()
        );
    }
    Ok(())
}
