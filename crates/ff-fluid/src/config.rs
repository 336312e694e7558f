//! Configuration of a flame: grid, time step, coefficients, sources, solver.

use ff_grid::problem::{Problem, check_coefficient, check_non_negative, check_positive, check_range};
use ff_grid::{GridError, GridShape, MAX_COEFFICIENT, Real, Vector, Vector3};

/// Where an inlet injects heat and upward velocity.
///
/// `rect` and `circle` are the shapes of a 2D flame, `box` and `sphere` those of a 3D one
/// ([`FluidConfig::nz`] set); [`FluidConfig::validate`] refuses a shape of the other
/// dimension.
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
    /// An axis-aligned box of a 3D flame, `centre` and full `size`, in domain units.
    Box {
        /// Centre `[x, y, z]`.
        centre: [Real; 3],
        /// Width, height and depth.
        size: [Real; 3],
    },
    /// A ball of a 3D flame.
    Sphere {
        /// Centre `[x, y, z]`.
        centre: [Real; 3],
        /// Radius.
        radius: Real,
    },
}

impl SourceShape {
    /// Whether `p` is inside the shape. For a 3D shape: inside its cross-section by the
    /// plane through its centre normal to z.
    #[must_use]
    pub fn contains(&self, p: Vector) -> bool {
        match *self {
            SourceShape::Rect { centre, size } => {
                (p.x - centre[0]).abs() <= 0.5 * size[0] && (p.y - centre[1]).abs() <= 0.5 * size[1]
            }
            SourceShape::Circle { centre, radius } => {
                Vector::from(centre).distance_squared(p) <= radius * radius
            }
            SourceShape::Box { centre, size } => {
                (p.x - centre[0]).abs() <= 0.5 * size[0] && (p.y - centre[1]).abs() <= 0.5 * size[1]
            }
            SourceShape::Sphere { centre, radius } => {
                Vector::new(centre[0], centre[1]).distance_squared(p) <= radius * radius
            }
        }
    }

    /// Bounding box `(min, max)` in the x-y plane.
    #[must_use]
    pub fn bounds(&self) -> (Vector, Vector) {
        let (lo, hi) = self.bounds3();
        (lo.truncate(), hi.truncate())
    }

    /// Whether `p` is inside the shape in 3D. A 2D shape is the prism it sweeps along z
    /// (its extrusion): only `p.x` and `p.y` are tested.
    ///
    /// ```
    /// use ff_fluid::SourceShape;
    /// use ff_grid::Vector3;
    ///
    /// let ball = SourceShape::Sphere { centre: [0.5, 0.1, 0.5], radius: 0.05 };
    /// assert!(ball.contains3(Vector3::new(0.5, 0.1, 0.54)));
    /// assert!(!ball.contains3(Vector3::new(0.5, 0.1, 0.56)));
    /// let (lo, hi) = ball.bounds3();
    /// assert!((lo - Vector3::new(0.45, 0.05, 0.45)).abs().max_element() < 1e-6);
    /// assert!((hi - Vector3::new(0.55, 0.15, 0.55)).abs().max_element() < 1e-6);
    /// ```
    #[must_use]
    pub fn contains3(&self, p: Vector3) -> bool {
        match *self {
            SourceShape::Rect { .. } | SourceShape::Circle { .. } => self.contains(p.truncate()),
            SourceShape::Box { centre, size } => {
                (p.x - centre[0]).abs() <= 0.5 * size[0]
                    && (p.y - centre[1]).abs() <= 0.5 * size[1]
                    && (p.z - centre[2]).abs() <= 0.5 * size[2]
            }
            SourceShape::Sphere { centre, radius } => {
                Vector3::from(centre).distance_squared(p) <= radius * radius
            }
        }
    }

    /// Bounding box `(min, max)` in 3D. A 2D shape is unbounded along z (`-inf..inf`).
    #[must_use]
    pub fn bounds3(&self) -> (Vector3, Vector3) {
        let flat = |(lo, hi): (Vector, Vector)| (lo.extend(Real::NEG_INFINITY), hi.extend(Real::INFINITY));
        match *self {
            SourceShape::Rect { centre, size } => {
                let (c, s) = (Vector::from(centre), Vector::from(size) * 0.5);
                flat((c - s, c + s))
            }
            SourceShape::Circle { centre, radius } => {
                let c = Vector::from(centre);
                flat((c - Vector::splat(radius), c + Vector::splat(radius)))
            }
            SourceShape::Box { centre, size } => {
                let (c, s) = (Vector3::from(centre), Vector3::from(size) * 0.5);
                (c - s, c + s)
            }
            SourceShape::Sphere { centre, radius } => {
                let c = Vector3::from(centre);
                (c - Vector3::splat(radius), c + Vector3::splat(radius))
            }
        }
    }

    /// Whether this is a shape of a 3D flame (`box`, `sphere`).
    #[must_use]
    pub fn is_3d(&self) -> bool {
        matches!(self, SourceShape::Box { .. } | SourceShape::Sphere { .. })
    }

    /// The shape's name in a scene file (`rect`, `circle`, `box`, `sphere`).
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            SourceShape::Rect { .. } => "rect",
            SourceShape::Circle { .. } => "circle",
            SourceShape::Box { .. } => "box",
            SourceShape::Sphere { .. } => "sphere",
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
    /// The z component of the injected velocity, domain units per second: 3D flames only
    /// (a 2D configuration must leave it 0). Kept apart from `velocity` so that a 2D file
    /// reads and writes exactly as before: absent means 0, and 0 is not written.
    #[cfg_attr(feature = "serde", serde(default, skip_serializing_if = "is_zero"))]
    pub velocity_z: Real,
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
#[cfg(feature = "serde")]
fn is_zero(x: &Real) -> bool {
    *x == 0.0
}

impl Source {
    /// The paper's rising flame: a wide inlet at the bottom centre.
    #[must_use]
    pub fn rising_flame() -> Self {
        Self {
            region: SourceShape::Rect { centre: [0.5, 0.06], size: [0.16, 0.04] },
            temperature: default_source_temperature(),
            velocity: default_source_velocity(),
            velocity_z: 0.0,
            turbulence: default_turbulence(),
        }
    }

    /// The rising flame of a 3D grid: the 2D inlet turned into a square box at the bottom
    /// centre of the floor (`[0.5, 0.06, 0.5]`, `0.16 x 0.04 x 0.16`), for a domain one
    /// unit deep (`nz = nx`).
    #[must_use]
    pub fn rising_flame_3d() -> Self {
        Self {
            region: SourceShape::Box { centre: [0.5, 0.06, 0.5], size: [0.16, 0.04, 0.16] },
            ..Self::rising_flame()
        }
    }

    /// The injected velocity `[x, y, z]` (`z` is [`Source::velocity_z`]).
    #[must_use]
    pub fn velocity3(&self) -> Vector3 {
        Vector3::new(self.velocity[0], self.velocity[1], self.velocity_z)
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

/// How a step copes with flow that crosses many cells in one `dt`.
///
/// Semi-Lagrangian advection is stable at any CFL number; what a long step costs is the
/// accuracy of its back-trace, which follows a curved characteristic with straight pieces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "kebab-case"))]
pub enum Substepping {
    /// One step of forces and one projection at `dt`; the back-trace is cut into RK2
    /// pieces of at most [`FluidConfig::trace_length`], and traced once per cell for every
    /// field (`crate` docs: "The step"). MacCormack advection always splits.
    #[default]
    Trace,
    /// The whole step (forces, advection, projection) split into equal substeps that each
    /// move the fastest face at most [`FluidConfig::max_cfl`] cells, each field traced on
    /// its own lattice.
    Split,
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
///
/// Setting [`FluidConfig::nz`] makes the flame 3D (`nx x ny x nz` cubes, y up); its
/// sources then take the 3D shapes ([`SourceShape::Box`], [`SourceShape::Sphere`]).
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
    /// Cells along z: absent for a 2D flame, set for a 3D one (the domain is then
    /// `1 x ny h x nz h`). Absent from a file means 2D, and a 2D configuration writes no
    /// `nz`, so 2D files read and write exactly as before.
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub nz: Option<usize>,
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
    /// How a fast step is subdivided: [`Substepping::Trace`] (the back-trace only) or
    /// [`Substepping::Split`] (the whole step).
    pub substepping: Substepping,
    /// [`Substepping::Trace`]: the longest piece of a back-trace, in domain units (the
    /// box is one unit wide). The features a trace must follow (the plume, its eddies) have
    /// a size in the domain, not in cells, so the pieces do not multiply with the
    /// resolution. The default, 1/16, is 16 cells of the default 256-cell grid.
    pub trace_length: Real,
    /// [`Substepping::Split`]: a step whose fastest face would move more than this many
    /// cells is split into equal substeps that each move at most this many.
    pub max_cfl: Real,
    /// Upper bound on substeps (or on trace pieces) per step: a runaway velocity cannot
    /// stall the run.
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
            nz: None,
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
            substepping: Substepping::Trace,
            trace_length: 1.0 / 16.0,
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

/// Largest memory a flame may need, in bytes (2 GiB): [`FluidConfig::validate`] refuses a
/// grid whose flame would need more ([`FluidConfig::estimated_bytes`]) before anything is
/// allocated. A 3D flame of [`ff_grid::MAX_CELLS`] cells fits as a cube (256^3: about 84
/// bytes per cell, 116 with MacCormack), not when thin axes make its padded pressure
/// vectors dominate (2 x 128 x 65536: 140 bytes per cell); a 2D flame of that many cells
/// does not fit (4096^2: 142 bytes per cell); 2D flames up to 2048^2 fit with every option.
pub const MAX_FLUID_BYTES: u64 = 2 << 30;

impl FluidConfig {
    /// The grid: `nx x ny` in 2D, `nx x ny x nz` when [`FluidConfig::nz`] is set.
    ///
    /// ```
    /// let config = ff_fluid::FluidConfig { nx: 32, ny: 48, nz: Some(16), ..Default::default() };
    /// let shape = config.shape()?;
    /// assert!(shape.is_3d() && shape.n_cells() == 32 * 48 * 16);
    /// # Ok::<(), ff_grid::GridError>(())
    /// ```
    pub fn shape(&self) -> Result<GridShape, GridError> {
        match self.nz {
            None => GridShape::new(self.nx, self.ny),
            Some(nz) => GridShape::new_3d(self.nx, self.ny, nz),
        }
    }

    /// Whether this is a 3D flame ([`FluidConfig::nz`] set).
    #[must_use]
    pub fn is_3d(&self) -> bool {
        self.nz.is_some()
    }

    /// The bytes the flame of this configuration allocates (the fields, their scratch, the
    /// pressure solve's vectors and the default solver's hierarchy), or `None` when the
    /// grid itself is invalid. What [`FluidConfig::validate`] compares with
    /// [`MAX_FLUID_BYTES`]; a built flame reports its own count in
    /// [`crate::FluidSim::bytes`].
    #[must_use]
    pub fn estimated_bytes(&self) -> Option<u64> {
        self.shape().ok().map(|shape| crate::sim::estimated_bytes(self, &shape))
    }

    /// Checks every field and returns every problem found, each naming its field by its
    /// dotted path (`dt`, `sources[1].region.radius`).
    ///
    /// Coefficients must be finite and at most [`MAX_COEFFICIENT`] in magnitude (rates
    /// and viscosity non-negative); `dt` in `(0, `[`MAX_DT`]`]`; the solver bounds are
    /// [`MIN_TOLERANCE`], [`MAX_ITERATIONS`] and [`MAX_SUBSTEPS`]; source turbulence in
    /// `[0, `[`MAX_TURBULENCE`]`]`. The grid must be one [`GridShape`] accepts (at most
    /// [`ff_grid::MAX_CELLS`] cells, counted over all three axes in 3D) and its flame must
    /// fit in [`MAX_FLUID_BYTES`] (the problem names `nz`, or `nx` in 2D, and the bytes it
    /// would need). Sources take the shapes of the grid's dimension (`rect`, `circle` in
    /// 2D; `box`, `sphere` in 3D), and `velocity_z` is 0 in 2D.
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
        match (self.shape(), self.nz) {
            (Err(e), None) => out.push(Problem::new("nx, ny", e.to_string())),
            (Err(e), Some(_)) => out.push(Problem::new("nx, ny, nz", e.to_string())),
            (Ok(shape), _) => {
                let bytes = crate::sim::estimated_bytes(self, &shape);
                if bytes > MAX_FLUID_BYTES {
                    let (field, size) = match self.nz {
                        None => ("nx", format!("{} x {}", self.nx, self.ny)),
                        Some(nz) => ("nz", format!("{} x {} x {nz}", self.nx, self.ny)),
                    };
                    out.push(Problem::new(
                        field,
                        format!(
                            "a {size} flame would need {bytes} bytes ({:.1} per cell), more than the \
                             {MAX_FLUID_BYTES} bytes a flame may use (MAX_FLUID_BYTES)",
                            bytes as f64 / shape.n_cells() as f64
                        ),
                    ));
                }
            }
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
        check_positive(&mut out, "trace_length", self.trace_length, MAX_COEFFICIENT);
        if !(1..=MAX_SUBSTEPS).contains(&self.max_substeps) {
            out.push(Problem::new(
                "max_substeps",
                format!("must be in 1..={MAX_SUBSTEPS}, got {}", self.max_substeps),
            ));
        }
        self.boundary.check_depth_faces(&mut out, self.is_3d());
        for (k, s) in self.sources.iter().enumerate() {
            let f = |name: &str| format!("sources[{k}].{name}");
            check_coefficient(&mut out, f("temperature"), s.temperature);
            check_coefficient(&mut out, f("velocity[0]"), s.velocity[0]);
            check_coefficient(&mut out, f("velocity[1]"), s.velocity[1]);
            if self.is_3d() {
                check_coefficient(&mut out, f("velocity_z"), s.velocity_z);
            } else if s.velocity_z != 0.0 {
                out.push(Problem::new(
                    f("velocity_z"),
                    format!("a 2D flame has no z axis (set `nz` for 3D): must be 0, got {}", s.velocity_z),
                ));
            }
            check_range(&mut out, f("turbulence"), s.turbulence, 0.0, MAX_TURBULENCE);
            if s.region.is_3d() != self.is_3d() {
                let (this, other, takes) = if self.is_3d() {
                    ("2D", "a 3D flame (`nz` set)", "`box` or `sphere`")
                } else {
                    ("3D", "a 2D flame (no `nz`)", "`rect` or `circle`")
                };
                out.push(Problem::new(
                    f("region"),
                    format!("`{}` is a {this} shape; {other} takes {takes}", s.region.name()),
                ));
            }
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
                SourceShape::Box { centre, size } => {
                    for (a, &c) in centre.iter().enumerate() {
                        check_coefficient(&mut out, f(&format!("region.centre[{a}]")), c);
                    }
                    for (a, &s) in size.iter().enumerate() {
                        check_non_negative(&mut out, f(&format!("region.size[{a}]")), s);
                    }
                }
                SourceShape::Sphere { centre, radius } => {
                    for (a, &c) in centre.iter().enumerate() {
                        check_coefficient(&mut out, f(&format!("region.centre[{a}]")), c);
                    }
                    check_non_negative(&mut out, f("region.radius"), radius);
                }
            }
        }
        ff_grid::problem::into_result(out)
    }
}
