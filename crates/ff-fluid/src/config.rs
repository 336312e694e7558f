//! Configuration of a flame: grid, time step, coefficients, sources, solver.

use ff_grid::problem::{Problem, check_coefficient, check_non_negative, check_positive, check_range};
use ff_grid::{GridShape, MAX_COEFFICIENT, Real, Vector};

/// Where an inlet injects heat and upward velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(tag = "shape", rename_all = "kebab-case", deny_unknown_fields)
)]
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
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(deny_unknown_fields))]
pub struct Source {
    /// Region of the inlet.
    pub region: SourceShape,
    /// Temperature held inside the inlet (scene units; ambient is 0).
    #[cfg_attr(feature = "serde", serde(default = "default_source_temperature"))]
    pub temperature: Real,
    /// Injected velocity `[x, y]`, domain units per second.
    #[cfg_attr(feature = "serde", serde(default = "default_source_velocity"))]
    pub velocity: [Real; 2],
    /// Relative strength of the seeded flicker (0 = steady inlet): the injected velocity
    /// varies in space and time by about this fraction, and sideways by half of it.
    #[cfg_attr(feature = "serde", serde(default = "default_turbulence"))]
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

/// What a face of the domain's box is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "kebab-case"))]
pub enum Face {
    /// No flow through it: the normal velocity is zero (Neumann pressure).
    Wall,
    /// Gas flows freely through it: the pressure is zero on the face (Dirichlet), and the
    /// normal velocity is whatever the projection leaves.
    Open,
}

/// Which faces of the domain's box are walls and which are open. The default is the
/// paper's: walls left, right and bottom, open top (and, in 3D, walls front and back). A
/// crosswind needs open sides to blow through the box.
///
/// `front` and `back` bound the z axis of a 3D grid; a 2D grid has no such faces, so
/// they must stay walls there ([`FluidConfig::validate`] refuses them open). They are
/// left out of a serialized boundary while they are walls, so 2D scene files read and
/// write exactly as before.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct Boundary {
    /// The face at `x = 0`.
    pub left: Face,
    /// The face at `x = 1`.
    pub right: Face,
    /// The face at `y = 0`.
    pub bottom: Face,
    /// The face at the top of the domain.
    pub top: Face,
    /// The face at `z = 0` (3D grids only; a wall by default).
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "is_wall"))]
    pub front: Face,
    /// The face at the far end of the depth, `z = nz h` (3D grids only; a wall by default).
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "is_wall"))]
    pub back: Face,
}

impl Default for Boundary {
    fn default() -> Self {
        Self {
            left: Face::Wall,
            right: Face::Wall,
            bottom: Face::Wall,
            top: Face::Open,
            front: Face::Wall,
            back: Face::Wall,
        }
    }
}

impl Boundary {
    /// Pushes a problem for each of `front` and `back` that is open on a 2D grid (which has
    /// no z faces).
    fn check_depth_faces(&self, out: &mut Vec<Problem>, is_3d: bool) {
        for (path, face) in [("boundary.front", self.front), ("boundary.back", self.back)] {
            if face == Face::Open && !is_3d {
                out.push(Problem::new(path, "must be `wall` on a 2D grid (it has no z faces)"));
            }
        }
    }
}

/// Whether `face` is a wall (serde leaves such `front` and `back` faces out).
#[cfg(feature = "serde")]
fn is_wall(face: &Face) -> bool {
    *face == Face::Wall
}

/// How `u`, `v` and `T` are carried by the flow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "kebab-case"))]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "kebab-case"))]
pub enum SolverKind {
    /// Multigrid-preconditioned conjugate gradient ([`crate::Mgpcg`]).
    #[default]
    Mgpcg,
    /// Jacobi iteration ([`crate::Jacobi`]), the classic baseline.
    Jacobi,
}

/// Every setting of a flame simulation. `Default` is the paper's rising-flame scene:
/// 256 x 256 cells, `dt = 0.1`.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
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
    /// Inlets.
    pub sources: Vec<Source>,
    /// Which faces of the box are walls and which are open.
    pub boundary: Boundary,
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
            sources: vec![Source::rising_flame()],
            boundary: Boundary::default(),
        }
    }
}

/// Smallest accepted [`FluidConfig::tolerance`]. The solve runs in `f64`, whose rounding
/// leaves a relative residual of about `1e-15` on the grids fireflake allows; a smaller
/// tolerance could never be met, and every solve would run to its iteration limit.
pub const MIN_TOLERANCE: f64 = 1e-12;

/// Largest accepted [`FluidConfig::dt`], seconds.
pub const MAX_DT: Real = 100.0;

/// Largest accepted [`FluidConfig::max_substeps`]: a runaway velocity can make a step
/// at most this many substeps long.
pub const MAX_SUBSTEPS: usize = 1024;

/// Largest accepted [`Source::turbulence`]: ten times the inlet velocity.
pub const MAX_TURBULENCE: Real = 10.0;

/// Largest accepted [`FluidConfig::max_iterations`]. Enough for Jacobi to converge on a
/// 1024^2 grid (about `10^7` sweeps to `1e-6`); MGPCG needs tens. The bound keeps a typo
/// from turning a step into hours.
pub const MAX_ITERATIONS: usize = 20_000_000;

impl FluidConfig {
    /// Checks every field and returns every problem found, each naming its field by its
    /// dotted path (`dt`, `sources[1].region.radius`).
    ///
    /// Coefficients must be finite and at most [`MAX_COEFFICIENT`] in magnitude (rates
    /// and viscosity non-negative); `dt` in `(0, `[`MAX_DT`]`]`; the solver bounds are
    /// [`MIN_TOLERANCE`], [`MAX_ITERATIONS`] and [`MAX_SUBSTEPS`]; source turbulence in
    /// `[0, `[`MAX_TURBULENCE`]`]`; `boundary.front` and `boundary.back` walls on a 2D grid.
    ///
    /// ```
    /// let mut config = ff_fluid::FluidConfig { dt: -1.0, ..Default::default() };
    /// config.sources[0].turbulence = f32::NAN;
    /// let problems = config.validate().unwrap_err();
    /// let paths: Vec<&str> = problems.iter().map(|p| p.path.as_str()).collect();
    /// assert_eq!(paths, ["dt", "sources[0].turbulence"]);
    /// ```
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut out = Vec::new();
        if let Err(e) = GridShape::new(self.nx, self.ny) {
            out.push(Problem::new("nx, ny", e.to_string()));
        }
        check_positive(&mut out, "dt", self.dt, MAX_DT);
        check_coefficient(&mut out, "buoyancy", self.buoyancy);
        check_coefficient(&mut out, "ambient_temperature", self.ambient_temperature);
        check_non_negative(&mut out, "vorticity", self.vorticity);
        check_non_negative(&mut out, "cooling", self.cooling);
        check_non_negative(&mut out, "viscosity", self.viscosity);
        if !(self.tolerance.is_finite() && self.tolerance >= MIN_TOLERANCE && self.tolerance < 1.0) {
            out.push(Problem::new(
                "tolerance",
                format!(
                    "must be in [{MIN_TOLERANCE:e}, 1) (below that, rounding keeps the solve from ever \
                     converging), got {}",
                    self.tolerance
                ),
            ));
        }
        if !(1..=MAX_ITERATIONS).contains(&self.max_iterations) {
            out.push(Problem::new(
                "max_iterations",
                format!("must be in 1..={MAX_ITERATIONS}, got {}", self.max_iterations),
            ));
        }
        check_positive(&mut out, "max_cfl", self.max_cfl, MAX_COEFFICIENT);
        if !(1..=MAX_SUBSTEPS).contains(&self.max_substeps) {
            out.push(Problem::new(
                "max_substeps",
                format!("must be in 1..={MAX_SUBSTEPS}, got {}", self.max_substeps),
            ));
        }
        // The grid of a `FluidConfig` is 2D (`nx x ny`).
        self.boundary.check_depth_faces(&mut out, false);
        for (k, s) in self.sources.iter().enumerate() {
            let f = |name: &str| format!("sources[{k}].{name}");
            check_coefficient(&mut out, f("temperature"), s.temperature);
            check_coefficient(&mut out, f("velocity[0]"), s.velocity[0]);
            check_coefficient(&mut out, f("velocity[1]"), s.velocity[1]);
            check_range(&mut out, f("turbulence"), s.turbulence, 0.0, MAX_TURBULENCE);
            match s.region {
                SourceShape::Rect { centre, size } => {
                    check_coefficient(&mut out, f("region.centre[0]"), centre[0]);
                    check_coefficient(&mut out, f("region.centre[1]"), centre[1]);
                    check_non_negative(&mut out, f("region.size[0]"), size[0]);
                    check_non_negative(&mut out, f("region.size[1]"), size[1]);
                }
                SourceShape::Circle { centre, radius } => {
                    check_coefficient(&mut out, f("region.centre[0]"), centre[0]);
                    check_coefficient(&mut out, f("region.centre[1]"), centre[1]);
                    check_non_negative(&mut out, f("region.radius"), radius);
                }
            }
        }
        ff_grid::problem::into_result(out)
    }
}
