//! `fireflake wedge`: many runs of one scene, on this machine or as a Slurm job array.
//!
//! A wedge spec ([`spec`]) expands into runs; run `N` of a wedge in `DIR` is what
//! `fireflake wedge SPEC --out DIR --index N` does: the normal `run` outputs in
//! `DIR/runs/NNNN/` beside the run's resolved scene (`scene.toml`). That command is the
//! one contract of every engine: the local engine ([`engine`]) starts it as a child
//! process K at a time, a Slurm array task ([`slurm`]) runs it with
//! `$SLURM_ARRAY_TASK_ID`, and any other farm manager can call it. It is idempotent: a
//! finished run is left as it is, an interrupted one resumes from its checkpoint, a
//! folder holding another scene's run is refused. [`collect`] gathers the runs into
//! tables, a contact sheet and plots.
//!
//! `DIR` holds `plan.json` (the runs' axis values and seeds, which `collect` reads),
//! `runs/`, `logs/`, and with `--engine slurm` `wedge.sbatch`.

pub mod collect;
pub mod engine;
pub mod slurm;
pub mod spec;

use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{CliError, CliResult};
use crate::session::VERSION;
pub use spec::{EXAMPLE, MAX_RUNS, ResolvedRun, Spec};

/// The wedge's plan in `DIR`.
pub const PLAN_FILE: &str = "plan.json";
/// A run's resolved scene, in its folder.
pub const SCENE_FILE: &str = "scene.toml";

/// Where the engines run a wedge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Engine {
    /// On this machine, K runs at a time.
    Local,
    /// As a Slurm job array (`DIR/wedge.sbatch`; `--submit` runs `sbatch`).
    Slurm,
}

/// What `fireflake wedge` was asked to do.
#[derive(Debug, Clone)]
pub struct WedgePlan {
    /// The spec file.
    pub spec: PathBuf,
    /// The wedge's folder.
    pub out: PathBuf,
    /// Where the runs run.
    pub engine: Engine,
    /// Runs at a time (`--jobs`).
    pub jobs: Option<u32>,
    /// Run `sbatch`.
    pub submit: bool,
    /// Wait for the array, then collect.
    pub wait: bool,
    /// Run only this run.
    pub index: Option<u64>,
    /// `--threads`: each run's worker threads, over the spec's `threads`.
    pub threads: Option<u16>,
    /// Print nothing but errors.
    pub quiet: bool,
}

/// Runs `fireflake wedge`.
pub fn execute(plan: &WedgePlan) -> CliResult<()> {
    if plan.submit && plan.engine != Engine::Slurm {
        return Err(CliError::usage("--submit hands the wedge to Slurm: it goes with --engine slurm"));
    }
    let mut spec = Spec::load(&plan.spec)?;
    if let Some(t) = plan.threads {
        spec.threads = t;
    }
    if let Some(index) = plan.index {
        let n = spec.runs();
        if index >= n as u64 {
            return Err(CliError::usage(format!(
                "--index {index} is out of range: `{}` holds {n} runs (0..={})",
                plan.spec.display(),
                n - 1
            )));
        }
        if plan.threads.is_none() {
            // One pool for the process; a second call (tests) keeps the first.
            let _ = rayon::ThreadPoolBuilder::new().num_threads(usize::from(spec.threads)).build_global();
        }
        return engine::run_index(&spec, &plan.out, index as usize, plan.quiet);
    }
    // Every run is resolved and validated before any starts.
    let runs = spec.resolve_all()?;
    match plan.engine {
        Engine::Local => engine::run_local(&spec, &runs, &plan.out, plan.jobs, plan.quiet),
        Engine::Slurm => slurm::run_slurm(&spec, &runs, &plan.out, plan, plan.quiet),
    }
}

/// Run `index`'s folder in the wedge folder `dir`.
#[must_use]
pub fn run_dir(dir: &Path, index: usize) -> PathBuf {
    dir.join("runs").join(format!("{index:04}"))
}

/// `plan.json`: each run's axis values and seed.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlanJson {
    /// `fireflake`.
    pub tool: String,
    /// The version that wrote it.
    pub version: String,
    /// The spec file.
    pub spec: String,
    /// The axes' keys, in order.
    pub axes: Vec<String>,
    /// Whether each axis is numeric.
    pub numeric: Vec<bool>,
    /// Whether the spec lists seeds.
    pub seeds: bool,
    /// Every run.
    pub runs: Vec<PlanRun>,
}

/// One run in `plan.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlanRun {
    /// Its index.
    pub index: usize,
    /// Each axis's value, as text.
    pub values: Vec<String>,
    /// Each axis's value as a number, where it is one.
    pub numbers: Vec<Option<f64>>,
    /// The seed the run uses.
    pub seed: u64,
}

impl PlanJson {
    /// The plan of `spec` (whose runs resolve: the seed is each run's scene's).
    #[must_use]
    pub fn of(spec: &Spec) -> Self {
        let runs = (0..spec.runs())
            .map(|i| {
                let p = spec.point(i);
                let vals: Vec<&toml::Value> =
                    spec.axes.iter().zip(&p.picks).map(|(a, &k)| &a.values[k]).collect();
                PlanRun {
                    index: i,
                    values: vals.iter().map(|v| spec::value_text(v)).collect(),
                    numbers: vals.iter().map(|v| spec::number(v)).collect(),
                    seed: p.seed.unwrap_or(spec.base.doc.seed),
                }
            })
            .collect();
        Self {
            tool: "fireflake".into(),
            version: VERSION.into(),
            spec: spec.path.display().to_string(),
            axes: spec.axes.iter().map(|a| a.key.clone()).collect(),
            numeric: spec.axes.iter().map(spec::Axis::is_numeric).collect(),
            seeds: !spec.seeds.is_empty(),
            runs,
        }
    }
}

/// Writes `DIR/plan.json`, unless it holds these bytes already. Any number of runs of
/// the wedge may write it at once: each writes a temporary file of its own (named by
/// its process) and renames it into place, and all write the same bytes.
pub fn write_plan(spec: &Spec, dir: &Path) -> CliResult<()> {
    let text = serde_json::to_string_pretty(&PlanJson::of(spec))
        .map_err(|e| CliError::io(format!("cannot format {PLAN_FILE}: {e}")))?;
    let path = dir.join(PLAN_FILE);
    if std::fs::read(&path).is_ok_and(|b| b == text.as_bytes()) {
        return Ok(());
    }
    std::fs::create_dir_all(dir).map_err(|e| CliError::io_at("cannot create wedge folder", dir, &e))?;
    let tmp = dir.join(format!(".{PLAN_FILE}.{}.fireflake-tmp", std::process::id()));
    let result = std::fs::File::create(&tmp)
        .and_then(|mut f| f.write_all(text.as_bytes()))
        .and_then(|()| std::fs::rename(&tmp, &path));
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        CliError::io_at("cannot write", &path, &e)
    })
}

/// Where a run's folder stands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunStatus {
    /// No `run.json`.
    Missing,
    /// Finished: `run.json` marked completed.
    Done,
    /// Stopped by a divergence (`run.json` says where); running it again does the same.
    Diverged(String),
    /// Interrupted or killed: `run.json` marked incomplete.
    Incomplete {
        /// Stopped by Ctrl-C or SIGINT (rather than killed).
        interrupted: bool,
    },
}

impl RunStatus {
    /// The status as tables show it.
    #[must_use]
    pub fn word(&self) -> &'static str {
        match self {
            RunStatus::Missing => "missing",
            RunStatus::Done => "done",
            RunStatus::Diverged(_) => "diverged",
            RunStatus::Incomplete { interrupted: true } => "interrupted",
            RunStatus::Incomplete { interrupted: false } => "incomplete",
        }
    }
}

/// A run's `run.json`, when it reads.
#[must_use]
pub fn read_run_json(rdir: &Path) -> Option<serde_json::Value> {
    let bytes = std::fs::read(rdir.join("run.json")).ok()?;
    serde_json::from_slice(&bytes).ok()
}

/// What `run.json` says of a run.
#[must_use]
pub fn status_of(json: Option<&serde_json::Value>) -> RunStatus {
    let Some(j) = json else { return RunStatus::Missing };
    if j["completed"].as_bool() == Some(true) {
        return RunStatus::Done;
    }
    if let Some(d) = j["diverged"].as_object() {
        return RunStatus::Diverged(format!(
            "step {}, {}",
            d.get("step").and_then(serde_json::Value::as_u64).unwrap_or(0),
            d.get("field").and_then(serde_json::Value::as_str).unwrap_or("?")
        ));
    }
    RunStatus::Incomplete { interrupted: j["interrupted"].as_bool() == Some(true) }
}

/// Run `index`'s folder as it stands, for a run of the scene `scene_toml`: exit 4 when
/// the folder holds a run of another scene (its `scene.toml` differs).
pub fn folder_status(dir: &Path, index: usize, scene_toml: &str) -> CliResult<RunStatus> {
    let rdir = run_dir(dir, index);
    match std::fs::read(rdir.join(SCENE_FILE)) {
        Ok(b) if b != scene_toml.as_bytes() => {
            return Err(CliError::io(format!(
                "`{}` holds a run of another scene than run {index} of this spec (its {SCENE_FILE} \
                 differs: the spec or the base scene changed since); choose another --out, or \
                 remove that folder to run it again",
                rdir.display()
            )));
        }
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(RunStatus::Missing),
        Err(e) => return Err(CliError::io_at("cannot read", &rdir.join(SCENE_FILE), &e)),
    }
    Ok(status_of(read_run_json(&rdir).as_ref()))
}
