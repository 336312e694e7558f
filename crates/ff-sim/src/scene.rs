//! The scene: every setting of a run, with the paper's values as defaults.

use ff_chaos::ChaosConfig;
use ff_emit::EmitterConfig;
use ff_fluid::{FluidConfig, check_positive, check_range as check};
use ff_forces::{Airflow, Buoyancy, Drag, Lift, SparkVorticity, VaryingBuoyancy};
use ff_grid::Real;
use serde::{Deserialize, Serialize};

/// The scene format version this build reads and writes.
pub const SCENE_VERSION: u32 = 1;

/// Which method drives the sparks (docs/model.md, "Two methods, one engine").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Kim 2023: airflow, drag, lift, varying buoyancy (eqs. 10-11), spark vorticity
    /// (eq. 12) and chaotic advection (eqs. 13-16).
    #[default]
    Paper,
    /// Kim et al. 2017, the paper's "previous method": airflow, drag, lift and static
    /// buoyancy (eq. 7); no varying buoyancy, no spark vorticity, no chaos.
    Kim2017,
}

impl Method {
    /// The scene-file spelling (`paper`, `kim2017`).
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Paper => "paper",
            Method::Kim2017 => "kim2017",
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "paper" => Ok(Method::Paper),
            "kim2017" => Ok(Method::Kim2017),
            other => Err(format!("unknown method `{other}` (expected `paper` or `kim2017`)")),
        }
    }
}

/// Spark life and integration settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SparkParams {
    /// Grid temperature that maps to a normalised spark temperature of 1
    /// (`T_i = clamp(T / t_max, 0, 1)`); the source temperature by default.
    pub t_max: Real,
    /// Sparks older than this (seconds) die.
    pub max_age: Real,
    /// Sparks whose normalised temperature is below this die (0 disables; sparks in cool
    /// air are what the paper is about, so it is off by default).
    pub glow_threshold: Real,
    /// Speed limit (domain units per second) guarding eq. 13 against blow-up.
    pub speed_limit: Real,
    /// Spark material density; `0` uses unit mass (forces are accelerations, as the paper
    /// integrates them), a positive value divides forces by `density 4/3 pi r^3`.
    pub mass_density: Real,
    /// Normalised temperature below which a spark counts as "in cool air" in the metrics.
    pub cool_threshold: Real,
}

impl Default for SparkParams {
    fn default() -> Self {
        Self {
            t_max: 5.0,
            max_age: 8.0,
            glow_threshold: 0.0,
            speed_limit: 1.5,
            mass_density: 0.0,
            cool_threshold: 0.05,
        }
    }
}

/// The coefficients of every built-in force (each type documents its equation).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceParams {
    /// Eq. 4.
    pub airflow: Airflow,
    /// Eq. 5.
    pub drag: Drag,
    /// Eq. 6.
    pub lift: Lift,
    /// Eq. 7 (the `kim2017` method).
    pub buoyancy: Buoyancy,
    /// Eqs. 10-11 (the `paper` method).
    pub varying_buoyancy: VaryingBuoyancy,
    /// Eq. 12 (the `paper` method).
    pub vorticity: SparkVorticity,
}

/// Every setting of a run. `Default` is the paper's rising flame: 256 x 256, `dt = 0.1`,
/// the `paper` method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    /// Format version; must be [`SCENE_VERSION`].
    pub version: u32,
    /// A name for logs and file headers.
    pub name: String,
    /// Spark method.
    pub method: Method,
    /// Seed of every random choice: emission, chaos and the inlet flicker (the flame's
    /// `fluid.seed` is set from it).
    pub seed: u64,
    /// Frames a run writes by default (one frame is one step of `fluid.dt`).
    pub frames: usize,
    /// The flame: grid, time step, sources, solver.
    pub fluid: FluidConfig,
    /// Spark life and integration.
    pub sparks: SparkParams,
    /// Emission (eqs. 8-9) and its bounds.
    pub emission: EmitterConfig,
    /// Force coefficients.
    pub forces: ForceParams,
    /// Chaotic advection (eqs. 13-16); used by the `paper` method.
    pub chaos: ChaosConfig,
}

impl Default for Scene {
    fn default() -> Self {
        Self {
            version: SCENE_VERSION,
            name: "rising-flame".into(),
            method: Method::Paper,
            seed: 1,
            frames: 300,
            fluid: FluidConfig::default(),
            sparks: SparkParams::default(),
            emission: EmitterConfig::default(),
            forces: ForceParams::default(),
            chaos: ChaosConfig::default(),
        }
    }
}

/// One problem of a scene: the dotted path of the field (e.g. `fluid.dt`,
/// `forces.drag.k_drag`, `fluid.sources[0].region.radius`) and what is wrong with it.
pub type SceneProblem = ff_fluid::ConfigProblem;

impl Scene {
    /// The largest `emission.max_live` a simulation accepts, `u32::MAX - 1`: the step
    /// indexes sparks with `u32` (the sort by cell, the neighbour search) and keeps
    /// `u32::MAX` for "none", so a larger cap could never be held; refusing it up front
    /// keeps a typo an error instead of a panic far into a run.
    pub const MAX_LIVE: usize = u32::MAX as usize - 1;

    /// Every problem of the scene, each naming its field. Empty when the scene is valid.
    #[must_use]
    pub fn problems(&self) -> Vec<SceneProblem> {
        let mut out = Vec::new();
        if self.version != SCENE_VERSION {
            out.push(SceneProblem {
                field: "version".into(),
                problem: format!("this build reads version {SCENE_VERSION}, got {}", self.version),
            });
        }
        if self.frames > 10_000_000 {
            out.push(SceneProblem {
                field: "frames".into(),
                problem: format!("must be at most 10000000, got {}", self.frames),
            });
        }
        for p in self.fluid.problems() {
            out.push(SceneProblem { field: format!("fluid.{}", p.field), problem: p.problem });
        }
        if let Err(problems) = self.emission.validate() {
            for p in problems {
                out.push(SceneProblem { field: format!("emission.{}", p.field), problem: p.problem });
            }
        }
        if self.emission.max_live > Self::MAX_LIVE {
            out.push(SceneProblem {
                field: "emission.max_live".into(),
                problem: format!("must be at most {}, got {}", Self::MAX_LIVE, self.emission.max_live),
            });
        }
        if let Err(problems) = self.chaos.validate() {
            for (field, problem) in problems {
                out.push(SceneProblem { field: format!("chaos.{field}"), problem });
            }
        }
        let big = 1e12;
        let s = &self.sparks;
        check_positive(&mut out, "sparks.t_max", s.t_max, big);
        check(&mut out, "sparks.max_age", s.max_age, 0.0, big);
        check(&mut out, "sparks.glow_threshold", s.glow_threshold, 0.0, 1.0);
        check_positive(&mut out, "sparks.speed_limit", s.speed_limit, big);
        check(&mut out, "sparks.mass_density", s.mass_density, 0.0, big);
        check(&mut out, "sparks.cool_threshold", s.cool_threshold, 0.0, 1.0);
        let f = &self.forces;
        check(&mut out, "forces.airflow.k_air", f.airflow.k_air, -big, big);
        check(&mut out, "forces.drag.k_drag", f.drag.k_drag, 0.0, big);
        check(&mut out, "forces.lift.k_lift", f.lift.k_lift, -big, big);
        check(&mut out, "forces.buoyancy.k_buoy", f.buoyancy.k_buoy, -big, big);
        check(&mut out, "forces.varying_buoyancy.k_buoy", f.varying_buoyancy.k_buoy, -big, big);
        check(&mut out, "forces.varying_buoyancy.eps_life", f.varying_buoyancy.eps_life, 0.0, big);
        check(&mut out, "forces.varying_buoyancy.eta_max", f.varying_buoyancy.eta_max, 0.0, big);
        check(&mut out, "forces.vorticity.eps_vort", f.vorticity.eps_vort, -big, big);
        check(&mut out, "forces.vorticity.radius_cells", f.vorticity.radius_cells, 0.0, 64.0);
        check(&mut out, "forces.vorticity.rho", f.vorticity.rho, 0.0, big);
        out
    }

    /// `Ok` when the scene has no problems, else every problem.
    pub fn validate(&self) -> Result<(), Vec<SceneProblem>> {
        let p = self.problems();
        if p.is_empty() { Ok(()) } else { Err(p) }
    }
}
