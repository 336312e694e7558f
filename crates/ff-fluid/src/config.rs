//! Configuration of a flame: grid, time step, coefficients, sources, solver.

use ff_grid::{GridShape, Real, Vector};
use serde::{Deserialize, Serialize};

/// Where an inlet injects heat and upward velocity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "kebab-case", deny_unknown_fields)]
pub enum SourceShape {
    /// An axis-aligned rectangle, `centre` and full `size`, in domain units.
    Rect {
        /// Centre `[x, y]`.
        centre: [Real; 2],
        /// Width and height.
        size: [Real; 2],
    },
    /// A disc.
    Circle {
        /// Centre `[x, y]`.
        centre: [Real; 2],
        /// Radius.
        radius: Real,
    },
}

impl SourceShape {
    /// Whether `p` is inside the shape.
    #[must_use]
    pub fn contains(&self, p: Vector) -> bool {
        match *self {
            SourceShape::Rect { centre, size } => {
                (p.x - centre[0]).abs() <= 0.5 * size[0] && (p.y - centre[1]).abs() <= 0.5 * size[1]
            }
            SourceShape::Circle { centre, radius } => {
                Vector::from(centre).distance_squared(p) <= radius * radius
            }
        }
    }

    /// Bounding box `(min, max)`.
    #[must_use]
    pub fn bounds(&self) -> (Vector, Vector) {
        match *self {
            SourceShape::Rect { centre, size } => {
                let (c, s) = (Vector::from(centre), Vector::from(size) * 0.5);
                (c - s, c + s)
            }
            SourceShape::Circle { centre, radius } => {
                let c = Vector::from(centre);
                (c - Vector::splat(radius), c + Vector::splat(radius))
            }
        }
    }
}

/// A flame inlet: sets the temperature and injects velocity inside its shape every step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Source {
    /// Region of the inlet.
    pub region: SourceShape,
    /// Temperature held inside the inlet (scene units; ambient is 0).
    #[serde(default = "default_source_temperature")]
    pub temperature: Real,
    /// Injected velocity `[x, y]`, domain units per second.
    #[serde(default = "default_source_velocity")]
    pub velocity: [Real; 2],
    /// Relative strength of the seeded flicker (0 = steady inlet): the injected velocity
    /// varies in space and time by about this fraction, and sideways by half of it.
    #[serde(default = "default_turbulence")]
    pub turbulence: Real,
}

fn default_source_temperature() -> Real {
    5.0
}
fn default_source_velocity() -> [Real; 2] {
    [0.0, 0.25]
}
fn default_turbulence() -> Real {
    0.6
}

impl Source {
    /// The paper's rising flame: a wide inlet at the bottom centre.
    #[must_use]
    pub fn rising_flame() -> Self {
        Self {
            region: SourceShape::Rect { centre: [0.5, 0.06], size: [0.16, 0.04] },
            temperature: default_source_temperature(),
            velocity: default_source_velocity(),
            turbulence: default_turbulence(),
        }
    }
}

/// How `u`, `v` and `T` are carried by the flow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Advection {
    /// Semi-Lagrangian with an RK2 (midpoint) back-trace and bilinear sampling:
    /// unconditionally stable, creates no new extrema, somewhat diffusive.
    #[default]
    SemiLagrangian,
    /// MacCormack (forward, backward, error correction) on top of the semi-Lagrangian step,
    /// clamped to the extrema of the sampled stencil: sharper, still bounded.
    MacCormack,
}

/// Which [`crate::PressureSolver`] projects the velocity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SolverKind {
    /// Multigrid-preconditioned conjugate gradient ([`crate::Mgpcg`]).
    #[default]
    Mgpcg,
    /// Jacobi iteration ([`crate::Jacobi`]), the classic baseline.
    Jacobi,
}

/// Every setting of a flame simulation. `Default` is the paper's rising-flame scene:
/// 256 x 256 cells, `dt = 0.1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FluidConfig {
    /// Cells along x (the domain is one unit wide).
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Time step, seconds.
    pub dt: Real,
    /// Boussinesq buoyancy `alpha` in `f = alpha (T - T_amb) y_hat`, domain units/s^2 per
    /// unit of temperature.
    pub buoyancy: Real,
    /// Ambient temperature `T_amb`.
    pub ambient_temperature: Real,
    /// Vorticity confinement strength `eps` (Fedkiw et al. 2001), dimensionless.
    pub vorticity: Real,
    /// Cooling rate `k` in `dT/dt = -k (T - T_amb)`, per second (applied exactly, as
    /// `exp(-k dt)`).
    pub cooling: Real,
    /// Kinematic viscosity, domain units^2/s; 0 disables the implicit diffusion solve.
    pub viscosity: Real,
    /// Advection scheme.
    pub advection: Advection,
    /// Pressure solver.
    pub solver: SolverKind,
    /// Relative residual at which the pressure solve stops.
    pub tolerance: f64,
    /// Iteration limit of the pressure solve.
    pub max_iterations: usize,
    /// A step whose fastest face would move more than this many cells is split into equal
    /// substeps that each move at most this many.
    pub max_cfl: Real,
    /// Upper bound on substeps per step (a runaway velocity cannot stall the run).
    pub max_substeps: usize,
    /// Seed of the inlet flicker. Not read from or written to scene files: a scene's own
    /// seed drives it, so that one seed fixes a whole run.
    #[serde(skip)]
    pub seed: u64,
    /// Inlets.
    pub sources: Vec<Source>,
}

impl Default for FluidConfig {
    fn default() -> Self {
        Self {
            nx: 256,
            ny: 256,
            dt: 0.1,
            buoyancy: 0.03,
            ambient_temperature: 0.0,
            vorticity: 0.2,
            cooling: 0.6,
            viscosity: 0.0,
            advection: Advection::SemiLagrangian,
            solver: SolverKind::Mgpcg,
            tolerance: 1e-6,
            max_iterations: 200,
            max_cfl: 8.0,
            max_substeps: 16,
            seed: 1,
            sources: vec![Source::rising_flame()],
        }
    }
}

/// One problem found by [`FluidConfig::problems`]: the field's name and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigProblem {
    /// Dotted path of the offending field, e.g. `sources[1].radius`.
    pub field: String,
    /// What is wrong with it.
    pub problem: String,
}

impl std::fmt::Display for ConfigProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.problem)
    }
}

/// Records a problem for `field` unless `x` is finite and within `[lo, hi]`. Shared by
/// every configuration that reports [`ConfigProblem`]s.
pub fn check_range(out: &mut Vec<ConfigProblem>, field: impl Into<String>, x: Real, lo: Real, hi: Real) {
    let problem = if !x.is_finite() {
        Some(format!("must be a finite number, got {x}"))
    } else if x < lo || x > hi {
        Some(format!("must be in [{lo}, {hi}], got {x}"))
    } else {
        None
    };
    if let Some(problem) = problem {
        out.push(ConfigProblem { field: field.into(), problem });
    }
}

/// Records a problem for `field` unless `x` is finite, `> 0` and at most `hi`.
pub fn check_positive(out: &mut Vec<ConfigProblem>, field: impl Into<String>, x: Real, hi: Real) {
    if x.is_finite() && x > 0.0 {
        check_range(out, field, x, 0.0, hi);
    } else {
        out.push(ConfigProblem {
            field: field.into(),
            problem: format!("must be a finite number > 0, got {x}"),
        });
    }
}

/// Smallest accepted [`FluidConfig::tolerance`]. The solve runs in `f64`, whose rounding
/// leaves a relative residual of about `1e-15` on the grids fireflake allows; a smaller
/// tolerance could never be met, and every solve would run to its iteration limit.
pub const MIN_TOLERANCE: f64 = 1e-12;

/// Largest accepted [`FluidConfig::max_iterations`]. Enough for Jacobi to converge on a
/// 1024^2 grid (about `10^7` sweeps to `1e-6`); MGPCG needs tens. The bound keeps a typo
/// from turning a step into hours.
pub const MAX_ITERATIONS: usize = 20_000_000;

impl FluidConfig {
    /// Every problem of this configuration, each naming its field. Empty when valid.
    #[must_use]
    pub fn problems(&self) -> Vec<ConfigProblem> {
        let mut out = Vec::new();
        if let Err(e) = GridShape::new(self.nx, self.ny) {
            out.push(ConfigProblem { field: "nx, ny".into(), problem: e.to_string() });
        }
        let big = 1e6;
        check_positive(&mut out, "dt", self.dt, 100.0);
        check_range(&mut out, "buoyancy", self.buoyancy, -big, big);
        check_range(&mut out, "ambient_temperature", self.ambient_temperature, -big, big);
        check_range(&mut out, "vorticity", self.vorticity, 0.0, big);
        check_range(&mut out, "cooling", self.cooling, 0.0, big);
        check_range(&mut out, "viscosity", self.viscosity, 0.0, big);
        if !(self.tolerance.is_finite() && self.tolerance >= MIN_TOLERANCE && self.tolerance < 1.0) {
            out.push(ConfigProblem {
                field: "tolerance".into(),
                problem: format!(
                    "must be in [{MIN_TOLERANCE:e}, 1) (below that, rounding keeps the solve from ever \
                     converging), got {}",
                    self.tolerance
                ),
            });
        }
        if !(1..=MAX_ITERATIONS).contains(&self.max_iterations) {
            out.push(ConfigProblem {
                field: "max_iterations".into(),
                problem: format!("must be in 1..={MAX_ITERATIONS}, got {}", self.max_iterations),
            });
        }
        check_positive(&mut out, "max_cfl", self.max_cfl, big);
        if self.max_substeps == 0 || self.max_substeps > 1024 {
            out.push(ConfigProblem {
                field: "max_substeps".into(),
                problem: format!("must be in 1..=1024, got {}", self.max_substeps),
            });
        }
        for (k, s) in self.sources.iter().enumerate() {
            let f = |name: &str| format!("sources[{k}].{name}");
            check_range(&mut out, f("temperature"), s.temperature, -big, big);
            check_range(&mut out, f("velocity[0]"), s.velocity[0], -big, big);
            check_range(&mut out, f("velocity[1]"), s.velocity[1], -big, big);
            check_range(&mut out, f("turbulence"), s.turbulence, 0.0, 10.0);
            match s.region {
                SourceShape::Rect { centre, size } => {
                    check_range(&mut out, f("region.centre[0]"), centre[0], -big, big);
                    check_range(&mut out, f("region.centre[1]"), centre[1], -big, big);
                    check_range(&mut out, f("region.size[0]"), size[0], 0.0, big);
                    check_range(&mut out, f("region.size[1]"), size[1], 0.0, big);
                }
                SourceShape::Circle { centre, radius } => {
                    check_range(&mut out, f("region.centre[0]"), centre[0], -big, big);
                    check_range(&mut out, f("region.centre[1]"), centre[1], -big, big);
                    check_range(&mut out, f("region.radius"), radius, 0.0, big);
                }
            }
        }
        out
    }
}
