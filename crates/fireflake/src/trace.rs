//! `fireflake trace`: one spark released at the flame's base, followed step by step
//! (the paper's Fig. 2).

use std::fmt::Write as _;
use std::path::PathBuf;

use ff_fluid::SourceShape;
use ff_grid::{Dim, Field, GridShape, Lattice, Real, Vector3};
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
    /// Position (0 in 2D).
    pub z: Real,
    /// Velocity.
    pub vx: Real,
    /// Velocity.
    pub vy: Real,
    /// Velocity (0 in 2D).
    pub vz: Real,
}

impl TracePoint {
    fn new(step: usize, p: Vector3, v: Vector3) -> Self {
        Self { step, x: p.x, y: p.y, z: p.z, vx: v.x, vy: v.y, vz: v.z }
    }
}

/// A traced spark's path and the flame it rose through.
#[derive(Debug, Clone)]
pub struct Trace {
    /// The method that moved it.
    pub method: Method,
    /// 2 or 3.
    pub dim: usize,
    /// Its states, from the release on.
    pub points: Vec<TracePoint>,
    /// Why the trace ended: `left the domain`, `too old`, `cooled`, `non-finite` or
    /// `steps` (the step limit).
    pub end: &'static str,
    /// The flame's temperature at the release (in 3D, its largest value along z: the
    /// x-y projection the picture shows).
    pub temperature: Field,
    /// `sparks.t_max`, for the colour map.
    pub t_max: Real,
    /// Sideways velocity reversals along the path.
    pub reversals: usize,
    /// Upward distance travelled.
    pub rise: f64,
}

/// The release point: just above the top edge of the first source, at its centre (in 3D,
/// at the middle of the depth when the scene has no source).
#[must_use]
pub fn release_point(doc: &Scene) -> Vector3 {
    let h = 1.0 / doc.fluid.nx as Real;
    let mid_z = 0.5 * h * doc.fluid.nz.unwrap_or(0) as Real;
    match doc.fluid.sources.first().map(|s| s.region) {
        Some(SourceShape::Rect { centre, size }) => {
            Vector3::new(centre[0], centre[1] + 0.5 * size[1] + h, 0.0)
        }
        Some(SourceShape::Circle { centre, radius }) => Vector3::new(centre[0], centre[1] + radius + h, 0.0),
        Some(SourceShape::Box { centre, size }) => {
            Vector3::new(centre[0], centre[1] + 0.5 * size[1] + h, centre[2])
        }
        Some(SourceShape::Sphere { centre, radius }) => {
            Vector3::new(centre[0], centre[1] + radius + h, centre[2])
        }
        None => Vector3::new(0.5, 2.0 * h, mid_z),
    }
}

/// Warms the flame up for `warmup` steps with emission off, releases one spark at the
/// flame's base and follows it for at most `steps` steps.
pub fn trace(doc: &Scene, steps: usize, warmup: usize) -> CliResult<Trace> {
    if doc.dim() == 3 {
        trace_in::<ff_sim::D3>(doc, steps, warmup)
    } else {
        trace_in::<ff_sim::D2>(doc, steps, warmup)
    }
}

/// `temperature` as the picture shows it: itself in 2D, its largest value along z in 3D.
fn projected(temperature: &Field) -> Field {
    let shape = *temperature.shape();
    if !shape.is_3d() {
        return temperature.clone();
    }
    let (nx, ny) = (shape.nx(), shape.ny());
    let plane = GridShape::new(nx, ny).expect("the x-y plane of a valid 3D grid is a valid grid");
    let mut out = Field::filled(plane, Lattice::Centre, Real::NEG_INFINITY);
    for k in 0..shape.nz() {
        for j in 0..ny {
            for i in 0..nx {
                let m = out.get(i, j).max(temperature.get3(i, j, k));
                out.set(i, j, m);
            }
        }
    }
    out
}

fn trace_in<D: Dim>(doc: &Scene, steps: usize, warmup: usize) -> CliResult<Trace> {
    let mut sim = session::build_sim::<D>(doc, false)?;
    let what = format!("{} ({})", doc.name, doc.method);
    for _ in 0..warmup {
        sim.step().map_err(|d| session::diverged_error(&d, &what))?;
    }
    let p = D::from_vec3(release_point(doc));
    let v = D::velocity(sim.fluid().velocity(), p);
    let e = &doc.emission;
    let id = sim.spawn(p, v, 0.5 * (e.radius_min + e.radius_max));
    let temperature = projected(sim.fluid().temperature());
    let mut points = vec![TracePoint::new(0, p.to_vec3(), v.to_vec3())];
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
        points.push(TracePoint::new(k, s.positions()[i].to_vec3(), s.velocities()[i].to_vec3()));
    }
    // A sideways reversal: v_x (or, in 3D, v_z) changes sign.
    let deadband = ff_sim::REVERSAL_DEADBAND;
    let flips = |a: Real, b: Real| a.abs() > deadband && b.abs() > deadband && (a > 0.0) != (b > 0.0);
    let reversals = points
        .windows(2)
        .filter(|w| flips(w[0].vx, w[1].vx) || (D::DIM == 3 && flips(w[0].vz, w[1].vz)))
        .count();
    let rise = points.windows(2).map(|w| f64::from((w[1].y - w[0].y).max(0.0))).sum();
    Ok(Trace {
        method: doc.method,
        dim: D::DIM,
        points,
        end,
        temperature,
        t_max: doc.sparks.t_max,
        reversals,
        rise,
    })
}

/// The path as CSV: `step,x,y,vx,vy` (`step,x,y,z,vx,vy,vz` in 3D).
#[must_use]
pub fn trace_csv(t: &Trace) -> String {
    if t.dim == 3 {
        let mut s = String::from("step,x,y,z,vx,vy,vz\n");
        for p in &t.points {
            let _ = writeln!(s, "{},{},{},{},{},{},{}", p.step, p.x, p.y, p.z, p.vx, p.vy, p.vz);
        }
        return s;
    }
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
    release: Vec<Real>,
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
        release: if t.dim == 3 { vec![first.x, first.y, first.z] } else { vec![first.x, first.y] },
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
