//! What `run`, `compare` and `trace` share: building the simulation, per-frame
//! statistics, timings, the progress bar and the summary.

use std::io::IsTerminal;
use std::time::Duration;

use ff_sim::{
    Diverged, Method, PhaseTimes, Removed, RunMetrics, SimError, Simulation, StepMetrics, StepReport,
};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::error::{CliError, CliResult};
use crate::scene_file::{self, LoadedScene, SceneSource};
use ff_sim::Scene;

/// The crate version, recorded in every output.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Overrides of a scene from the command line.
#[derive(Debug, Clone, Copy, Default)]
pub struct Overrides {
    /// `--method`.
    pub method: Option<Method>,
    /// `--seed`: the scene's `seed`.
    pub seed: Option<u64>,
    /// `--frames`.
    pub frames: Option<usize>,
    /// `--size`: cells across, `ny` (and in 3D `nz`) scaled to keep the aspect ratio.
    pub size: Option<usize>,
}

impl Overrides {
    /// Applies the overrides to `doc`.
    pub fn apply(&self, doc: &mut Scene) {
        if let Some(m) = self.method {
            doc.method = m;
        }
        if let Some(s) = self.seed {
            doc.seed = s;
        }
        if let Some(f) = self.frames {
            doc.frames = f;
        }
        if let Some(n) = self.size {
            let (nx, ny) = (doc.fluid.nx.max(1), doc.fluid.ny);
            let scaled = |m: usize| ((m as f64 * n as f64 / nx as f64).round() as usize).max(2);
            doc.fluid.nz = doc.fluid.nz.map(scaled);
            doc.fluid.ny = scaled(ny);
            doc.fluid.nx = n;
        }
    }
}

/// Loads a scene, applies `overrides` and validates it: exit 3 naming every problem.
pub(crate) fn load_valid(arg: Option<&str>, overrides: &Overrides) -> CliResult<LoadedScene> {
    let mut loaded = scene_file::load(arg)?;
    overrides.apply(&mut loaded.doc);
    let problems = scene_file::problems(&loaded.doc, loaded.text.as_deref());
    if !problems.is_empty() {
        return Err(scene_file::scene_error(&source_label(&loaded.source), &problems));
    }
    Ok(loaded)
}

/// The file name or built-in name, as errors show it.
#[must_use]
pub(crate) fn source_label(s: &SceneSource) -> String {
    match s {
        SceneSource::File(p) => p.display().to_string(),
        SceneSource::Builtin(n) => (*n).to_owned(),
        SceneSource::Checkpoint(s) => s.clone(),
    }
}

/// Builds the simulation of a validated scene.
pub(crate) fn build_sim<D: ff_sim::Dim>(doc: &Scene, emission: bool) -> CliResult<Simulation<D>> {
    Simulation::<D>::builder_for(doc.clone()).emission(emission).build().map_err(|e| match e {
        SimError::InvalidScene(p) => CliError::scene(format!(
            "invalid scene: {}",
            p.iter().map(ToString::to_string).collect::<Vec<_>>().join("; ")
        )),
        other => CliError::scene(format!("the scene cannot be simulated: {other}")),
    })
}

/// A grid's size as the summaries print it: `256 x 256` or `128 x 192 x 128`.
#[must_use]
pub(crate) fn grid_text(shape: &ff_sim::GridShape) -> String {
    if shape.is_3d() {
        format!("{} x {} x {}", shape.nx(), shape.ny(), shape.nz())
    } else {
        format!("{} x {}", shape.nx(), shape.ny())
    }
}

/// The exit-5 error of a diverged simulation.
#[must_use]
pub(crate) fn diverged_error(d: &Diverged, what: &str) -> CliError {
    CliError::diverged(format!(
        "{what}: {d} (frame {}); try a smaller fluid.dt, a lower fluid.max_cfl or weaker forces; \
         the frames before it are kept",
        d.step + 1
    ))
}

/// Wall-clock seconds of one frame beyond the simulation's phases.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct FrameTimes {
    /// The simulation step, per phase.
    pub phases: PhaseTimes,
    /// The whole step.
    pub step: f64,
    /// Drawing and PNG encoding.
    pub render: f64,
    /// Formatting exports and writing files.
    pub write: f64,
}

/// One frame's statistics in `run.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FrameStats {
    /// Frame number, from 1 (the file number).
    pub frame: usize,
    /// Simulation step (from 0).
    pub step: u64,
    /// Simulated time after the step, seconds.
    pub time: f64,
    /// Live sparks after the step.
    pub live: usize,
    /// Sparks emitted this step.
    pub emitted: usize,
    /// Cells meeting the emission criterion.
    pub candidates: usize,
    /// Accepted cells dropped by the step budget or the live cap.
    pub dropped: usize,
    /// Sparks removed this step, by reason.
    pub removed: Removed,
    /// Pressure-solver iterations.
    pub pressure_iterations: usize,
    /// Whether every pressure solve converged.
    pub pressure_converged: bool,
    /// Largest `|div u|` after projection.
    pub max_divergence: f32,
    /// Fluid substeps.
    pub substeps: usize,
    /// Paper-claim metrics.
    pub metrics: StepMetrics,
    /// Timings.
    pub times: FrameTimes,
}

impl FrameStats {
    /// The statistics of `report` as frame `frame`.
    #[must_use]
    pub fn new(frame: usize, r: &StepReport, step_secs: f64) -> Self {
        Self {
            frame,
            step: r.step,
            time: r.time,
            live: r.live,
            emitted: r.emission.emitted,
            candidates: r.emission.candidates,
            dropped: r.emission.dropped_budget + r.emission.dropped_cap,
            removed: r.removed,
            pressure_iterations: r.fluid.pressure_iterations,
            pressure_converged: r.fluid.converged,
            max_divergence: r.fluid.max_divergence,
            substeps: r.fluid.substeps,
            metrics: r.metrics,
            times: FrameTimes { phases: r.times, step: step_secs, ..FrameTimes::default() },
        }
    }
}

/// Totals over a run's frames.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct Totals {
    /// Per simulation phase.
    pub phases: PhaseTimes,
    /// All steps.
    pub simulate: f64,
    /// Drawing and encoding.
    pub render: f64,
    /// Exports and file writes.
    pub write: f64,
    /// The whole command.
    pub wall: f64,
    /// Peak resident memory of the process, bytes (Linux `VmHWM`; `null` elsewhere).
    pub peak_rss_bytes: Option<u64>,
}

impl Totals {
    /// Adds one frame.
    pub fn add(&mut self, t: &FrameTimes) {
        self.phases.accumulate(&t.phases);
        self.simulate += t.step;
        self.render += t.render;
        self.write += t.write;
    }
}

/// Peak resident memory of this process so far, bytes: `VmHWM` of `/proc/self/status`
/// (Linux only; `None` where that file does not exist).
#[must_use]
pub(crate) fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.trim_start_matches("VmHWM:").trim().trim_end_matches("kB").trim().parse().ok()?;
    Some(kb * 1024)
}

/// Seconds of a duration.
#[must_use]
pub(crate) fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

/// A progress bar on stderr when it is a terminal and the command is not quiet.
#[must_use]
pub(crate) fn progress(len: u64, quiet: bool, what: &str) -> ProgressBar {
    progress_of(len, quiet, what, "frames")
}

/// [`progress`] counting `unit` (`frames`, `runs`), with a message after the count.
#[must_use]
pub(crate) fn progress_of(len: u64, quiet: bool, what: &str, unit: &str) -> ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    let style = ProgressStyle::with_template(&format!(
        "{{prefix:>12.bold}} [{{bar:32}}] {{pos}}/{{len}} {unit}, {{eta}} left {{msg}}"
    ))
    .map(|s| s.progress_chars("=> "))
    .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar.set_prefix(what.to_owned());
    bar
}

/// The summary lines of a run's timings.
#[must_use]
pub(crate) fn timing_lines(t: &Totals, note: &str) -> String {
    let p = &t.phases;
    format!(
        "  time     {:.1} s: simulate {:.1} s (fluid {:.1}, emission {:.2}, sort {:.2}, gather {:.2}, neighbours {:.2}, \
         forces {:.2}, chaos {:.2}, integrate {:.2}, cull {:.2}{note}), render {:.1} s, write {:.1} s{}",
        t.wall,
        t.simulate,
        p.fluid,
        p.emission,
        p.sort,
        p.gather,
        p.neighbours,
        p.forces,
        p.chaos,
        p.integrate,
        p.cull,
        t.render,
        t.write,
        // `run` draws a frame while it simulates the next: the parts then overlap.
        if t.simulate + t.render + t.write > t.wall * 1.01 { " (drawing overlaps simulating)" } else { "" }
    )
}

/// One line of the run metrics.
#[must_use]
pub(crate) fn metrics_line(m: &RunMetrics) -> String {
    format!(
        "  metrics  cool spread {:.3}, cool {:.3}, speed spread {:.3}, reversals/rise {:.2}, \
         dispersed {:.3}, dispersed in cool air {:.3}, coverage {:.3}",
        m.cool_spread,
        m.cool_fraction,
        m.speed_spread,
        m.reversals_per_rise,
        m.dispersed_fraction,
        m.dispersed_cool_fraction,
        m.coverage
    )
}

/// One line of the removal reasons.
#[must_use]
pub(crate) fn removed_line(r: &Removed) -> String {
    format!(
        "{} (left the domain {}, too old {}, cooled {}, non-finite {})",
        r.total(),
        r.left_domain,
        r.too_old,
        r.cooled,
        r.non_finite
    )
}

/// A folder name from a scene name: lower-case letters, digits, `-` and `_`.
#[must_use]
pub(crate) fn slug(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c.to_ascii_lowercase() } else { '-' })
        .collect();
    if s.trim_matches('-').is_empty() { "scene".into() } else { s }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn divergence_exits_5_naming_the_step_and_field() {
        let e = diverged_error(&Diverged { step: 41, field: "velocity" }, "rising-flame (paper)");
        assert_eq!(e.kind.exit_code(), 5);
        assert!(
            e.message.contains("step 41") && e.message.contains("velocity") && e.message.contains("frame 42")
        );
    }

    #[test]
    fn size_override_keeps_the_aspect_ratio() {
        let mut doc = crate::scenes::builtin("campfire").unwrap();
        Overrides { size: Some(96), seed: Some(5), ..Overrides::default() }.apply(&mut doc);
        assert_eq!((doc.fluid.nx, doc.fluid.ny, doc.seed), (96, 64, 5));
    }

    #[test]
    fn slugs_are_folder_names() {
        assert_eq!(slug("Torch in Crosswind!"), "torch-in-crosswind-");
        assert_eq!(slug("../.."), "scene");
    }
}
