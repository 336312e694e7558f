//! Wedge specs: the TOML file of `fireflake wedge`, its expansion into runs, and each
//! run's resolved scene.
//!
//! A spec names a base scene, the run options (as `fireflake run`'s flags) and axes:
//! dotted scene keys (`chaos.phi`, `fluid.sources[0].region.radius`) with lists of
//! values or `{ from, to, steps }`, plus `seeds`. The runs are the product of the axes
//! (the first axis varies slowest), each under every seed (the seeds vary fastest); with
//! `zip = true` the axes are paired instead (all of one length), still under every seed.
//! A run's scene is the base scene with the run options and then its axis values
//! applied, read back through the scene file's own parser (so an unknown key or a wrong
//! type is the error `fireflake run` gives) and validated as `run` validates.

use std::path::{Path, PathBuf};

use ff_sim::{Method, Scene};
use serde::Deserialize;
use toml::Value;

use crate::cli::{MAX_SCALE, MAX_SIZE_FLAG, MAX_THREADS};
use crate::error::{CliError, CliResult};
use crate::render::{ColorBy, RenderSettings};
use crate::run::Outputs;
use crate::scene_file::{self, LoadedScene, Located, SceneSource};
use crate::session::Overrides;

/// The spec format this build reads (the spec's `version`).
pub const SPEC_VERSION: u32 = 1;

/// Most runs one wedge may hold.
pub const MAX_RUNS: usize = 10_000;

/// Most values one `{ from, to, steps }` axis may hold.
pub const MAX_STEPS: i64 = MAX_RUNS as i64;

/// The commented spec `fireflake wedge --print-example` prints: six short runs of the
/// default scene, three values of `chaos.phi` times two seeds, 20 frames each.
pub const EXAMPLE: &str = r#"# A fireflake wedge: many runs of one scene. `fireflake wedge THIS.toml --out DIR`
# runs them on this machine; `--engine slurm --submit` hands them to Slurm as a job array.
# docs/wedge.md describes every key.
version = 1

# The base scene: a built-in scene's name or a scene file (relative to this file).
scene = "rising-flame"

# The options of every run, as `fireflake run`'s flags (all optional).
frames = 20
# method = "paper"          # or "kim2017"
# size = 128                # cells across (the height keeps the aspect ratio)
# export = ["particles"]    # particles, fields, usd, vdb, exr
# no_render = false         # true: statistics and exports only
# no_png = false
# gif = false
# color_by = "glow"         # glow, kind, speed
# scale = 1
# shutter = 0.5
# speed_max = 0.6
# checkpoint_every = 10     # frames between checkpoints (an interrupted run resumes)
# threads = 1               # worker threads per run (Slurm: --cpus-per-task)

# The runs: every combination of the axes' values, each under every seed.
# zip = true pairs the axes instead (all of one length).
seeds = [1, 2]

[axes]
# A dotted scene key and its values: a list, or { from = A, to = B, steps = N }.
"chaos.phi" = [0.0, 0.25, 0.5]
# "forces.buoyancy.k_buoy" = { from = 0.1, to = 0.4, steps = 4 }

[slurm]
# The job array of `--engine slurm` (all optional).
# partition = "debug"
# cpus_per_task = 1         # default: threads
# mem = "1G"                # per task
# time = "00:10:00"         # per task
# max_parallel = 8          # tasks at a time: the %K of --array (or --jobs K)
# job_name = "fireflake-wedge"
# options = ["--account=myproject"]
"#;

/// The spec file as written (every key but `version` optional; unknown keys refused).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    version: u32,
    scene: Option<String>,
    frames: Option<u64>,
    method: Option<Method>,
    size: Option<i64>,
    seeds: Option<Value>,
    #[serde(default)]
    zip: bool,
    threads: Option<i64>,
    #[serde(default)]
    export: Vec<String>,
    #[serde(default)]
    no_render: bool,
    #[serde(default)]
    no_png: bool,
    #[serde(default)]
    gif: bool,
    color_by: Option<String>,
    scale: Option<i64>,
    shutter: Option<f64>,
    speed_max: Option<f64>,
    checkpoint_every: Option<i64>,
    #[serde(default)]
    axes: toml::Table,
    #[serde(default)]
    slurm: SlurmSpec,
}

/// The `[slurm]` table: the job array's resources.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlurmSpec {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--cpus-per-task` (default: the spec's `threads`).
    pub cpus_per_task: Option<u16>,
    /// `--mem`, per task (`512M`, `2G`).
    pub mem: Option<String>,
    /// `--time`, per task (`MM`, `HH:MM:SS`, `D-HH`).
    pub time: Option<String>,
    /// Tasks at a time: the `%K` of `--array` (`--jobs K` overrides it).
    pub max_parallel: Option<u32>,
    /// `--job-name` (default `fireflake-wedge`).
    pub job_name: Option<String>,
    /// More `#SBATCH` options, each starting with `--`.
    #[serde(default)]
    pub options: Vec<String>,
}

/// One axis: a dotted scene key and its values.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The dotted scene key.
    pub key: String,
    /// Its values, in order.
    pub values: Vec<Value>,
}

impl Axis {
    /// Whether every value is a number (the axis gets plots).
    #[must_use]
    pub fn is_numeric(&self) -> bool {
        self.values.iter().all(|v| number(v).is_some())
    }
}

/// A value as a number, when it is one.
#[must_use]
pub fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Integer(i) => Some(*i as f64),
        Value::Float(f) => Some(*f),
        _ => None,
    }
}

/// A value as tables and file names show it: strings bare, the rest as TOML.
#[must_use]
pub fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// One run of a wedge: which value of each axis, and its seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// The run's index, from 0.
    pub index: usize,
    /// The index into each axis's values, in axis order.
    pub picks: Vec<usize>,
    /// The seed (`None`: the scene's own).
    pub seed: Option<u64>,
}

/// A parsed spec: everything but the runs' scenes.
#[derive(Debug, Clone)]
pub struct Spec {
    /// The spec file (absolute).
    pub path: PathBuf,
    /// The base scene with the run options applied (not yet validated).
    pub base: LoadedScene,
    /// The axes, in file order.
    pub axes: Vec<Axis>,
    /// The seeds (empty: the scene's own).
    pub seeds: Vec<u64>,
    /// Pair the axes instead of crossing them.
    pub zip: bool,
    /// Rendering settings; `None` with `no_render`.
    pub render: Option<RenderSettings>,
    /// The files each run writes.
    pub outputs: Outputs,
    /// `gif`.
    pub gif: bool,
    /// `checkpoint_every`.
    pub checkpoint_every: Option<usize>,
    /// Worker threads per run.
    pub threads: u16,
    /// The `[slurm]` table.
    pub slurm: SlurmSpec,
}

/// One run, resolved: its point, its scene (validated) and that scene as TOML.
#[derive(Debug, Clone)]
pub struct ResolvedRun {
    /// Which run.
    pub point: Point,
    /// The scene it runs.
    pub scene: LoadedScene,
    /// [`scene_file::to_toml`] of the scene: the run's `scene.toml`.
    pub toml: String,
}

fn spec_error(path: &Path, lines: &[String]) -> CliError {
    let head = if lines.len() == 1 {
        format!("invalid wedge spec `{}`:", path.display())
    } else {
        format!("invalid wedge spec `{}` ({} problems):", path.display(), lines.len())
    };
    CliError::scene(format!(
        "{head}\n{}",
        lines.iter().map(|l| format!("  {l}")).collect::<Vec<_>>().join("\n")
    ))
}

impl Spec {
    /// Reads and checks the spec at `path` (a regular file of at most 1 MiB), and its
    /// base scene: exit 4 when a file cannot be read, exit 3 naming every problem.
    pub fn load(path: &Path) -> CliResult<Self> {
        let shown = path.display().to_string();
        let bytes = scene_file::read_bounded("wedge spec", &shown, path)?;
        let text = String::from_utf8(bytes).map_err(|e| {
            CliError::scene(format!(
                "{shown}: not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ))
        })?;
        let abs =
            std::fs::canonicalize(path).map_err(|e| CliError::io_at("cannot read wedge spec", path, &e))?;
        Self::parse(&text, &abs)
    }

    /// [`Spec::load`] of spec text `text` read from `path` (absolute; a base scene file
    /// is found relative to its folder).
    pub fn parse(text: &str, path: &Path) -> CliResult<Self> {
        let file: SpecFile = toml::from_str(text).map_err(|e| {
            let at = e.span().map(|s| scene_file::line_col(text, s.start));
            let msg = e.message().trim().replace('\n', " ");
            let line = match at {
                Some((l, c)) => format!("{}:{l}:{c}: {msg}", path.display()),
                None => format!("{}: {msg}", path.display()),
            };
            spec_error(path, &[line])
        })?;
        let mut problems = Vec::new();
        if file.version != SPEC_VERSION {
            problems.push(format!(
                "version: {} is not a wedge spec version this build reads ({SPEC_VERSION})",
                file.version
            ));
        }
        let mut range = |key: &str, v: Option<i64>, lo: i64, hi: i64| -> Option<i64> {
            match v {
                Some(x) if !(lo..=hi).contains(&x) => {
                    problems.push(format!("{key}: must be in {lo}..={hi}, got {x}"));
                    None
                }
                other => other,
            }
        };
        let frames =
            range("frames", file.frames.map(|f| f.min(i64::MAX as u64) as i64), 1, Scene::MAX_FRAMES as i64);
        let size = range("size", file.size, 8, MAX_SIZE_FLAG);
        let threads = range("threads", file.threads, 1, MAX_THREADS).unwrap_or(1) as u16;
        let scale = range("scale", file.scale, 1, MAX_SCALE).unwrap_or(1) as u32;
        let checkpoint_every =
            range("checkpoint_every", file.checkpoint_every, 1, Scene::MAX_FRAMES as i64).map(|k| k as usize);
        let mut render = RenderSettings { scale, ..RenderSettings::default() };
        if let Some(s) = file.shutter {
            if (0.0..=1.0).contains(&s) {
                render.shutter = s as f32;
            } else {
                problems.push(format!("shutter: must be in [0, 1], got {s}"));
            }
        }
        if let Some(v) = file.speed_max {
            if v.is_finite() && v > 0.0 && v < f64::from(f32::MAX) {
                render.speed_max = v as f32;
            } else {
                problems.push(format!("speed_max: must be a positive number, got {v}"));
            }
        }
        if let Some(c) = &file.color_by {
            match <ColorBy as clap::ValueEnum>::from_str(c, false) {
                Ok(c) => render.color_by = c,
                Err(_) => problems.push(format!("color_by: `{c}` is not one of glow, kind, speed")),
            }
        }
        let mut outputs = Outputs { png: !file.no_png, ..Outputs::default() };
        for e in &file.export {
            match e.as_str() {
                "particles" => outputs.particles = true,
                "fields" => outputs.fields = true,
                "usd" => outputs.usd = true,
                "vdb" => outputs.vdb = true,
                "exr" => outputs.exr = true,
                other => {
                    problems.push(format!("export: `{other}` is not one of particles, fields, usd, vdb, exr"))
                }
            }
        }
        if outputs.exr && file.no_render {
            problems.push("export: `exr` writes rendered frames: it cannot go with no_render = true".into());
        }
        if file.gif && file.no_render {
            problems.push("gif: a preview needs frames: it cannot go with no_render = true".into());
        }
        check_slurm(&file.slurm, &mut problems);
        let axes = axes_in_file_order(text, &file.axes, &mut problems);
        let seeds = match &file.seeds {
            None => Vec::new(),
            Some(v) => match seed_values(v) {
                Ok(s) => s,
                Err(e) => {
                    problems.push(format!("seeds: {e}"));
                    Vec::new()
                }
            },
        };
        if axes.iter().any(|a| a.key == "seed") && file.seeds.is_some() {
            problems.push("axes.seed: the seeds are `seeds`; give them there only".into());
        }
        if axes.is_empty() && file.seeds.is_none() {
            problems.push("axes: a wedge varies something: give at least one axis or `seeds`".into());
        }
        if file.zip && axes.len() > 1 {
            let n = axes[0].values.len();
            for a in &axes[1..] {
                if a.values.len() != n {
                    problems.push(format!(
                        "zip: zipped axes must have one length: `{}` has {n} values, `{}` has {}",
                        axes[0].key,
                        a.key,
                        a.values.len()
                    ));
                }
            }
        }
        if problems.is_empty()
            && let Err(e) = run_count(&axes, seeds.len(), file.zip)
        {
            problems.push(e);
        }
        if !problems.is_empty() {
            return Err(spec_error(path, &problems));
        }
        let base_arg = file.scene.clone().map(|s| {
            let relative = path.parent().map(|d| d.join(&s));
            // A built-in name stays a name unless a file of that name is beside the spec.
            match relative {
                Some(p) if p.exists() || s.contains('/') || s.ends_with(".toml") => p.display().to_string(),
                _ => s,
            }
        });
        let mut base = scene_file::load(base_arg.as_deref())?;
        let overrides = Overrides {
            method: file.method,
            seed: None,
            frames: frames.map(|f| f as usize),
            size: size.map(|s| s as usize),
        };
        overrides.apply(&mut base.doc);
        let spec = Self {
            path: path.to_owned(),
            base,
            axes,
            seeds,
            zip: file.zip,
            render: (!file.no_render).then_some(render),
            outputs,
            gif: file.gif,
            checkpoint_every,
            threads,
            slurm: file.slurm,
        };
        spec.check_axes_keys()?;
        Ok(spec)
    }

    /// How many runs the wedge holds.
    #[must_use]
    pub fn runs(&self) -> usize {
        run_count(&self.axes, self.seeds.len(), self.zip).unwrap_or(0)
    }

    /// Run `index`'s point.
    #[must_use]
    pub fn point(&self, index: usize) -> Point {
        point(&self.axes, &self.seeds, self.zip, index)
    }

    /// Every axis key on its own (each with its first value): an unknown key or a value
    /// of the wrong type is reported once, naming the axis, before any run is resolved.
    fn check_axes_keys(&self) -> CliResult<()> {
        let mut lines = Vec::new();
        for a in &self.axes {
            for v in &a.values {
                // Only the key and the value's type: a value out of range is the runs' to
                // report, with their indices.
                if let Err(problems) = apply(&self.base.doc, &[(a.key.as_str(), v)], None)
                    && let Some(p) = problems.first()
                {
                    lines.push(format!("axes.\"{}\" = {}: {}: {}", a.key, v, p.field, p.problem));
                    break;
                }
            }
        }
        if lines.is_empty() { Ok(()) } else { Err(spec_error(&self.path, &lines)) }
    }

    /// Resolves run `index` (which must be below [`Spec::runs`]): its scene, validated
    /// as `run` validates it. The error names the run, its values and every problem.
    pub fn resolve(&self, index: usize) -> Result<ResolvedRun, Vec<String>> {
        let point = self.point(index);
        let sets: Vec<(&str, &Value)> =
            self.axes.iter().zip(&point.picks).map(|(a, &k)| (a.key.as_str(), &a.values[k])).collect();
        let label = self.label(&point);
        let doc = apply(&self.base.doc, &sets, point.seed).map_err(|problems| {
            problems
                .iter()
                .map(|p| format!("run {index} ({label}): {}: {}", p.field, p.problem))
                .collect::<Vec<_>>()
        })?;
        let mut problems: Vec<String> = scene_file::problems(&doc, None)
            .iter()
            .map(|p| format!("run {index} ({label}): {}: {}", p.field, p.problem))
            .collect();
        if let Err(e) = crate::cli::check_frame_size(&doc, self.render.as_ref(), 1) {
            problems.push(format!("run {index} ({label}): {}", e.message));
        }
        if !problems.is_empty() {
            return Err(problems);
        }
        let toml = scene_file::to_toml(&doc);
        Ok(ResolvedRun {
            point,
            scene: LoadedScene { doc, source: self.base.source.clone(), text: None },
            toml,
        })
    }

    /// Resolves every run: exit 3 naming each problem (the first 50) with its run.
    pub fn resolve_all(&self) -> CliResult<Vec<ResolvedRun>> {
        let mut runs = Vec::with_capacity(self.runs());
        let mut problems = Vec::new();
        for i in 0..self.runs() {
            match self.resolve(i) {
                Ok(r) => runs.push(r),
                Err(p) => problems.extend(p),
            }
        }
        if problems.is_empty() {
            return Ok(runs);
        }
        let n = problems.len();
        if n > 50 {
            problems.truncate(50);
            problems.push(format!("and {} more", n - 50));
        }
        Err(spec_error(&self.path, &problems))
    }

    /// `key = value` of each axis and the seed of a point, as messages and labels show
    /// them.
    #[must_use]
    pub fn label(&self, p: &Point) -> String {
        let mut parts: Vec<String> =
            self.axes.iter().zip(&p.picks).map(|(a, &k)| format!("{} = {}", a.key, a.values[k])).collect();
        if let Some(s) = p.seed {
            parts.push(format!("seed = {s}"));
        }
        parts.join(", ")
    }

    /// Where a base scene came from, as the runs' `run.json` name it.
    #[must_use]
    pub fn base_source(&self) -> &SceneSource {
        &self.base.source
    }
}

/// Checks the `[slurm]` strings: they go into `#SBATCH` lines, one each.
fn check_slurm(s: &SlurmSpec, problems: &mut Vec<String>) {
    let word = |key: &str, v: &Option<String>, ok: &dyn Fn(char) -> bool, problems: &mut Vec<String>| {
        if let Some(v) = v
            && (v.is_empty() || !v.chars().all(ok))
        {
            problems.push(format!("slurm.{key}: `{v}` is not a valid value"));
        }
    };
    word("partition", &s.partition, &|c| c.is_ascii_alphanumeric() || "_-.,".contains(c), problems);
    word("mem", &s.mem, &|c| c.is_ascii_alphanumeric(), problems);
    word("time", &s.time, &|c| c.is_ascii_digit() || ":-".contains(c), problems);
    word("job_name", &s.job_name, &|c| c.is_ascii_alphanumeric() || "_-.".contains(c), problems);
    if s.cpus_per_task == Some(0) {
        problems.push("slurm.cpus_per_task: must be at least 1".into());
    }
    if s.max_parallel == Some(0) {
        problems.push("slurm.max_parallel: must be at least 1".into());
    }
    for o in &s.options {
        if !o.starts_with("--") || o.chars().any(char::is_control) {
            problems.push(format!("slurm.options: `{o}` must be one option starting with `--`, on one line"));
        }
    }
}

/// The `[axes]` table's keys in the order the file writes them, each with its values.
fn axes_in_file_order(text: &str, table: &toml::Table, problems: &mut Vec<String>) -> Vec<Axis> {
    // The order of the file, from the keys' positions (whatever order the table keeps).
    let mut order: Vec<(usize, String)> = Vec::new();
    if let Ok(doc) = toml::de::DeTable::parse(text)
        && let Some(axes) = doc.get_ref().get("axes")
        && let toml::de::DeValue::Table(t) = axes.get_ref()
    {
        for (k, _) in t.iter() {
            order.push((k.span().start, k.get_ref().to_string()));
        }
    }
    order.sort();
    let mut keys: Vec<String> = order.into_iter().map(|o| o.1).filter(|k| table.contains_key(k)).collect();
    for k in table.keys() {
        if !keys.contains(k) {
            keys.push(k.clone());
        }
    }
    let mut axes = Vec::new();
    for key in keys {
        let v = &table[&key];
        if let Err(e) = parse_key(&key) {
            problems.push(format!("axes.\"{key}\": {e}"));
            continue;
        }
        if key == "version" || key == "name" {
            problems.push(format!("axes.\"{key}\": `{key}` cannot be varied"));
            continue;
        }
        match axis_values(v) {
            Ok(values) => axes.push(Axis { key, values }),
            Err(e) => problems.push(format!("axes.\"{key}\": {e}")),
        }
    }
    axes
}

/// An axis's values: a non-empty list, or `{ from, to, steps }`.
pub fn axis_values(v: &Value) -> Result<Vec<Value>, String> {
    match v {
        Value::Array(a) if a.is_empty() => Err("no values: an axis needs at least one".into()),
        Value::Array(a) if a.len() > MAX_RUNS => {
            Err(format!("{} values; a wedge holds at most {MAX_RUNS} runs", a.len()))
        }
        Value::Array(a) => Ok(a.clone()),
        Value::Table(t) => {
            for k in t.keys() {
                if !["from", "to", "steps"].contains(&k.as_str()) {
                    return Err(format!("unknown key `{k}`: a range is {{ from, to, steps }}"));
                }
            }
            let get = |k: &str| t.get(k).ok_or_else(|| format!("a range needs `{k}`: {{ from, to, steps }}"));
            let (from, to, steps) = (get("from")?, get("to")?, get("steps")?);
            let steps = match steps {
                Value::Integer(n) if (1..=MAX_STEPS).contains(n) => *n,
                other => return Err(format!("steps: must be an integer in 1..={MAX_STEPS}, got {other}")),
            };
            let (Some(a), Some(b)) = (number(from), number(to)) else {
                return Err("from and to must be numbers".into());
            };
            if !a.is_finite() || !b.is_finite() {
                return Err("from and to must be finite".into());
            }
            if steps == 1 {
                return Ok(vec![from.clone()]);
            }
            if let (Value::Integer(a), Value::Integer(b)) = (from, to)
                && (i128::from(*b) - i128::from(*a)) % i128::from(steps - 1) == 0
            {
                let step = (i128::from(*b) - i128::from(*a)) / i128::from(steps - 1);
                return Ok((0..steps)
                    .map(|k| Value::Integer((i128::from(*a) + step * i128::from(k)) as i64))
                    .collect());
            }
            let n = (steps - 1) as f64;
            Ok((0..steps)
                .map(|k| {
                    // The ends exactly as written; the points between to 12 significant
                    // digits (0.3, not 0.30000000000000004).
                    let x = if k == 0 {
                        a
                    } else if k == steps - 1 {
                        b
                    } else {
                        let x = a + (b - a) * (k as f64 / n);
                        format!("{x:.11e}").parse().unwrap_or(x)
                    };
                    Value::Float(x)
                })
                .collect())
        }
        other => Err(format!("must be a list of values or {{ from, to, steps }}, got {other}")),
    }
}

/// The seeds: a list of non-negative integers, or `{ from, to }` (both included).
pub fn seed_values(v: &Value) -> Result<Vec<u64>, String> {
    let one = |x: &Value| match x {
        Value::Integer(i) if *i >= 0 => Ok(*i as u64),
        other => Err(format!("a seed is a non-negative integer, got {other}")),
    };
    match v {
        Value::Array(a) if a.is_empty() => Err("no seeds: give at least one, or leave `seeds` out".into()),
        Value::Array(a) if a.len() > MAX_RUNS => {
            Err(format!("{} seeds; a wedge holds at most {MAX_RUNS} runs", a.len()))
        }
        Value::Array(a) => a.iter().map(one).collect(),
        Value::Table(t) => {
            for k in t.keys() {
                if !["from", "to"].contains(&k.as_str()) {
                    return Err(format!("unknown key `{k}`: a seed range is {{ from, to }}"));
                }
            }
            let get = |k: &str| t.get(k).ok_or_else(|| format!("a seed range needs `{k}`")).and_then(one);
            let (a, b) = (get("from")?, get("to")?);
            if b < a {
                return Err(format!("to ({b}) is below from ({a})"));
            }
            if b - a >= MAX_RUNS as u64 {
                return Err(format!(
                    "{} seeds; a wedge holds at most {MAX_RUNS} runs",
                    (b - a).saturating_add(1)
                ));
            }
            Ok((a..=b).collect())
        }
        other => Err(format!("must be a list of integers or {{ from, to }}, got {other}")),
    }
}

/// How many runs `axes` and `seeds` seeds make, or why they are too many. Zipped axes
/// must be of one length (checked by the caller).
pub fn run_count(axes: &[Axis], seeds: usize, zip: bool) -> Result<usize, String> {
    let combos = if zip {
        axes.first().map_or(1, |a| a.values.len())
    } else {
        axes.iter().try_fold(1usize, |n, a| n.checked_mul(a.values.len())).unwrap_or(usize::MAX)
    };
    let n = combos.saturating_mul(seeds.max(1));
    if n > MAX_RUNS {
        let shown = if n == usize::MAX { "more than that".to_owned() } else { n.to_string() };
        return Err(format!(
            "the axes and seeds make {shown} runs; a wedge holds at most {MAX_RUNS}: split it, or zip the axes"
        ));
    }
    Ok(n)
}

/// Run `index`'s point: the first axis varies slowest, the seeds fastest.
#[must_use]
pub fn point(axes: &[Axis], seeds: &[u64], zip: bool, index: usize) -> Point {
    let ns = seeds.len().max(1);
    let (mut combo, s) = (index / ns, index % ns);
    let picks = if zip {
        vec![combo; axes.len()]
    } else {
        let mut picks = vec![0; axes.len()];
        for (k, a) in axes.iter().enumerate().rev() {
            let n = a.values.len().max(1);
            picks[k] = combo % n;
            combo /= n;
        }
        picks
    };
    Point { index, picks, seed: seeds.get(s).copied() }
}

/// One segment of a dotted key: a table key or an array index.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Seg {
    Key(String),
    Index(usize),
}

/// `fluid.sources[0].region.radius` as segments.
fn parse_key(key: &str) -> Result<Vec<Seg>, String> {
    let mut segs = Vec::new();
    for part in key.split('.') {
        let (name, rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(format!(
                "`{key}` is not a dotted scene key (like `chaos.phi` or `fluid.sources[0].temperature`)"
            ));
        }
        segs.push(Seg::Key(name.to_owned()));
        let mut rest = rest;
        while !rest.is_empty() {
            let end = rest
                .find(']')
                .filter(|_| rest.starts_with('['))
                .ok_or_else(|| format!("`{key}`: unclosed `[`"))?;
            let i: usize =
                rest[1..end].parse().map_err(|_| format!("`{key}`: `{}` is not an index", &rest[1..end]))?;
            segs.push(Seg::Index(i));
            rest = &rest[end + 1..];
        }
    }
    Ok(segs)
}

/// Sets `key` to `value` in the scene's TOML.
fn set(root: &mut Value, key: &str, value: &Value) -> Result<(), String> {
    let segs = parse_key(key)?;
    let mut cur = root;
    let mut at = String::new();
    for (k, seg) in segs.iter().enumerate() {
        let last = k + 1 == segs.len();
        match seg {
            Seg::Key(name) => {
                let Value::Table(t) = cur else { return Err(format!("`{at}` is not a table")) };
                at = if at.is_empty() { name.clone() } else { format!("{at}.{name}") };
                if last {
                    t.insert(name.clone(), value.clone());
                    return Ok(());
                }
                cur = t.entry(name.clone()).or_insert_with(|| Value::Table(toml::Table::new()));
            }
            Seg::Index(i) => {
                let Value::Array(a) = cur else { return Err(format!("`{at}` is not a list")) };
                let n = a.len();
                let item = a.get_mut(*i).ok_or_else(|| {
                    format!("`{at}` has {n} {}; there is no [{i}]", if n == 1 { "entry" } else { "entries" })
                })?;
                at = format!("{at}[{i}]");
                if last {
                    *item = value.clone();
                    return Ok(());
                }
                cur = item;
            }
        }
    }
    Ok(())
}

/// `doc` with each `(key, value)` set and the seed, read back through the scene parser
/// (unknown keys and wrong types are its errors, naming the field). Not validated.
fn apply(doc: &Scene, sets: &[(&str, &Value)], seed: Option<u64>) -> Result<Scene, Vec<Located>> {
    let fail = |field: &str, problem: String| vec![Located { at: None, field: field.to_owned(), problem }];
    let mut v =
        Value::try_from(doc).map_err(|e| fail("(scene)", format!("cannot be written as TOML: {e}")))?;
    for (key, value) in sets {
        set(&mut v, key, value).map_err(|e| fail(key, e))?;
    }
    if let Some(s) = seed {
        let s = i64::try_from(s).map_err(|_| fail("seed", format!("{s} is too large for a scene file")))?;
        set(&mut v, "seed", &Value::Integer(s)).map_err(|e| fail("seed", e))?;
    }
    let text = toml::to_string(&v).map_err(|e| fail("(scene)", format!("cannot be written as TOML: {e}")))?;
    // Located in a text no one sees: the field names the problem.
    scene_file::parse(&text).map_err(|mut p| {
        for l in &mut p {
            l.at = None;
        }
        p
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn axis(key: &str, n: usize) -> Axis {
        Axis { key: key.into(), values: (0..n).map(|k| Value::Integer(k as i64)).collect() }
    }

    fn spec(text: &str) -> CliResult<Spec> {
        Spec::parse(text, Path::new("/nowhere/spec.toml"))
    }

    #[test]
    fn the_example_is_six_runs_of_phi_times_seeds() {
        let s = spec(EXAMPLE).unwrap();
        assert_eq!(s.runs(), 6);
        assert_eq!(s.axes[0].key, "chaos.phi");
        let runs = s.resolve_all().unwrap();
        let got: Vec<(f32, u64, usize)> =
            runs.iter().map(|r| (r.scene.doc.chaos.phi, r.scene.doc.seed, r.scene.doc.frames)).collect();
        assert_eq!(
            got,
            [(0.0, 1, 20), (0.0, 2, 20), (0.25, 1, 20), (0.25, 2, 20), (0.5, 1, 20), (0.5, 2, 20)]
        );
        // The resolved scene reads back as itself.
        assert_eq!(scene_file::parse(&runs[3].toml).unwrap(), runs[3].scene.doc);
    }

    #[test]
    fn product_first_axis_slowest_seeds_fastest() {
        let axes = [axis("a", 2), axis("b", 3)];
        let pts: Vec<(Vec<usize>, Option<u64>)> =
            (0..12).map(|i| point(&axes, &[7, 8], false, i)).map(|p| (p.picks, p.seed)).collect();
        assert_eq!(pts[0], (vec![0, 0], Some(7)));
        assert_eq!(pts[1], (vec![0, 0], Some(8)));
        assert_eq!(pts[2], (vec![0, 1], Some(7)));
        assert_eq!(pts[6], (vec![1, 0], Some(7)));
        assert_eq!(pts[11], (vec![1, 2], Some(8)));
        assert_eq!(run_count(&axes, 2, false), Ok(12));
    }

    #[test]
    fn zip_pairs_axes_and_needs_one_length() {
        let axes = [axis("a", 3), axis("b", 3)];
        assert_eq!(run_count(&axes, 0, true), Ok(3));
        assert_eq!(point(&axes, &[], true, 2).picks, [2, 2]);
        let e =
            spec("version = 1\nzip = true\n[axes]\n\"chaos.phi\" = [0.1, 0.2]\n\"chaos.nu\" = [1, 2, 3]\n")
                .unwrap_err();
        assert_eq!(e.kind.exit_code(), 3);
        assert!(e.message.contains("zip") && e.message.contains("chaos.nu"), "{}", e.message);
    }

    #[test]
    fn ranges_and_seeds() {
        let v: Value =
            toml::from_str::<toml::Table>("r = { from = 0.5, to = 2.0, steps = 4 }").unwrap()["r"].clone();
        assert_eq!(axis_values(&v).unwrap(), [0.5, 1.0, 1.5, 2.0].map(Value::Float));
        let v: Value =
            toml::from_str::<toml::Table>("r = { from = 0.1, to = 0.4, steps = 4 }").unwrap()["r"].clone();
        assert_eq!(axis_values(&v).unwrap(), [0.1, 0.2, 0.3, 0.4].map(Value::Float));
        let v: Value =
            toml::from_str::<toml::Table>("r = { from = 64, to = 256, steps = 4 }").unwrap()["r"].clone();
        assert_eq!(axis_values(&v).unwrap(), [64, 128, 192, 256].map(Value::Integer));
        let v: Value =
            toml::from_str::<toml::Table>("r = { from = 3, to = 3, steps = 1 }").unwrap()["r"].clone();
        assert_eq!(axis_values(&v).unwrap(), [Value::Integer(3)]);
        let v: Value =
            toml::from_str::<toml::Table>("r = { from = 1, to = 2, step = 3 }").unwrap()["r"].clone();
        assert!(axis_values(&v).unwrap_err().contains("step"));
        let v: Value = toml::from_str::<toml::Table>("r = { from = 1, to = 4 }").unwrap()["r"].clone();
        assert_eq!(seed_values(&v).unwrap(), [1, 2, 3, 4]);
        assert!(seed_values(&Value::Array(vec![Value::Integer(-1)])).is_err());
        assert!(seed_values(&Value::Array(vec![])).is_err());
    }

    #[test]
    fn bad_specs_name_the_key() {
        for (text, needle) in [
            ("version = 1\nseeds = [1]\nframez = 3\n", "framez"),
            ("version = 2\nseeds = [1]\n", "version"),
            ("version = 1\n[axes]\n\"chaos.phi\" = []\n", "no values"),
            ("version = 1\n", "at least one axis"),
            ("version = 1\nseeds = [1]\nframes = 0\n", "frames"),
            ("version = 1\nseeds = [1]\nexport = [\"obj\"]\n", "obj"),
            ("version = 1\nseeds = [1]\n[slurm]\nmem = \"2G\\n#SBATCH x\"\n", "slurm.mem"),
            ("version = 1\nseeds = [1]\n[slurm]\nqueue = \"a\"\n", "queue"),
            ("version = 1\n[axes]\n\"chaos.phii\" = [1.0]\n", "chaos.phii"),
            ("version = 1\n[axes]\n\"chaos.phi\" = [\"x\"]\n", "chaos.phi"),
            ("version = 1\n[axes]\n\"frames.x\" = [1]\n", "frames"),
            ("version = 1\n[axes]\n\"fluid.sources[9].temperature\" = [1.0]\n", "[9]"),
            (
                "version = 1\nseeds = { from = 0, to = 99 }\n[axes]\n\"chaos.phi\" = { from = 0.0, to = 1.0, steps = 101 }\n",
                "10000",
            ),
        ] {
            let e = spec(text).unwrap_err();
            assert_eq!(e.kind.exit_code(), 3, "{text}");
            assert!(e.message.contains(needle), "{text}: {}", e.message);
        }
    }

    #[test]
    fn values_failing_validation_name_run_and_key() {
        let s = spec("version = 1\nseeds = [1, 2]\n[axes]\n\"chaos.phi\" = [0.5, -1.0]\n").unwrap();
        let e = s.resolve_all().unwrap_err();
        assert_eq!(e.kind.exit_code(), 3);
        assert!(e.message.contains("run 2 (chaos.phi = -1.0, seed = 1): chaos.phi"), "{}", e.message);
        assert!(e.message.contains("run 3 ("), "{}", e.message);
        assert!(!e.message.contains("run 1 ("), "{}", e.message);
        assert!(s.resolve(0).is_ok());
    }

    proptest! {
        #[test]
        fn product_count_is_the_product_of_lengths(lens in proptest::collection::vec(1usize..6, 0..4), seeds in 0usize..4) {
            let axes: Vec<Axis> = lens.iter().enumerate().map(|(k, &n)| axis(&format!("a{k}"), n)).collect();
            let want = lens.iter().product::<usize>() * seeds.max(1);
            prop_assert_eq!(run_count(&axes, seeds, false), Ok(want));
            let seed_list: Vec<u64> = (0..seeds as u64).collect();
            // Every combination once: the points are distinct and each pick in range.
            let mut seen = std::collections::BTreeSet::new();
            for i in 0..want {
                let p = point(&axes, &seed_list, false, i);
                for (k, &pick) in p.picks.iter().enumerate() {
                    prop_assert!(pick < lens[k]);
                }
                prop_assert!(seen.insert((p.picks, p.seed)));
            }
        }

        #[test]
        fn zip_count_is_the_common_length(n in 1usize..8, k in 1usize..4, seeds in 0usize..3) {
            let axes: Vec<Axis> = (0..k).map(|j| axis(&format!("a{j}"), n)).collect();
            prop_assert_eq!(run_count(&axes, seeds, true), Ok(n * seeds.max(1)));
            for i in 0..n * seeds.max(1) {
                let p = point(&axes, &[], true, i);
                prop_assert!(p.picks.iter().all(|&x| x == p.picks[0]));
            }
        }

        #[test]
        fn any_axis_key_and_value_is_an_answer_not_a_panic(
            key in prop_oneof![
                Just("chaos.phi".to_owned()), Just("fluid.nx".to_owned()), Just("method".to_owned()),
                Just("fluid.sources[0].velocity".to_owned()), Just("fluid.sources[3].temperature".to_owned()),
                Just("frames".to_owned()), Just("wind.speed".to_owned()), Just("fluid".to_owned()),
                "[a-z_.\\[\\]0-9]{0,24}",
            ],
            value in prop_oneof![
                Just("[0.1, 0.2]".to_owned()), Just("[-1, 1e9]".to_owned()), Just("[\"kim2017\"]".to_owned()),
                Just("[[0.0, 0.5]]".to_owned()), Just("{ from = 0, to = 9, steps = 3 }".to_owned()),
                Just("[{ a = 1 }]".to_owned()), Just("[true]".to_owned()), Just("[nan, inf]".to_owned()),
                Just("{ from = 1.0, to = 2.0, steps = 0 }".to_owned()),
            ],
        ) {
            let text = format!("version = 1\nsize = 16\n[axes]\n\"{key}\" = {value}\n");
            if let Ok(spec) = spec(&text) {
                for i in 0..spec.runs() {
                    if let Err(p) = spec.resolve(i) {
                        prop_assert!(p.iter().all(|l| l.starts_with(&format!("run {i} ("))), "{p:?}");
                    }
                }
            }
        }

        #[test]
        fn ranges_have_steps_values_from_from_to_to(a in -100.0f64..100.0, b in -100.0f64..100.0, steps in 2i64..50) {
            let mut t = toml::Table::new();
            t.insert("from".into(), Value::Float(a));
            t.insert("to".into(), Value::Float(b));
            t.insert("steps".into(), Value::Integer(steps));
            let v = axis_values(&Value::Table(t)).unwrap();
            prop_assert_eq!(v.len() as i64, steps);
            prop_assert_eq!(number(&v[0]), Some(a));
            prop_assert_eq!(number(&v[v.len() - 1]), Some(b));
        }
    }
}
