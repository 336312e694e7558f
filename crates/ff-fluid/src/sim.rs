//! The flame simulation: one Stable Fluids step and its statistics.

use ff_grid::sample::Sampler;
use ff_grid::{Field, GridShape, Lattice, MacGrid, Real, Vector, Vector3};

use crate::advect::{field_rows, field_rows2, maccormack, semi_lagrangian, semi_lagrangian_with};
use crate::config::{Advection, Boundary, Face, FluidConfig, SolverKind, Substepping};
use crate::par::{for_slabs, for_slabs3, for_slabs4, max_abs_f32, max_over};
use crate::poisson::{Jacobi, Mgpcg, PoissonProblem, PressureSolver};
use crate::trace::TraceScratch;
use ff_grid::Problem;

/// Errors of building or configuring a [`FluidSim`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FluidError {
    /// The configuration has problems; every one is listed.
    #[error("invalid fluid configuration: {}", ff_grid::problem::join(.0))]
    Invalid(Vec<Problem>),
    /// A solid mask or state of the wrong size.
    #[error("{what} has {got} values, the grid needs {expected}")]
    BadLength {
        /// What was being set.
        what: &'static str,
        /// Values needed.
        expected: usize,
        /// Values given.
        got: usize,
    },
}

/// What one [`FluidSim::step`] did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StepStats {
    /// Pressure-solver iterations, summed over substeps.
    pub pressure_iterations: usize,
    /// Relative residual of the last pressure solve.
    pub residual: f64,
    /// Whether every pressure solve reached the tolerance.
    pub converged: bool,
    /// Largest `|div u|` (1/s) after the last projection.
    pub max_divergence: Real,
    /// Largest face speed times `dt / h` at the start of the step, in cells.
    pub max_cfl: Real,
    /// Substeps the step was split into (1 when the CFL limit held, and always under
    /// [`Substepping::Trace`]).
    pub substeps: usize,
    /// RK2 pieces of each back-trace under [`Substepping::Trace`]; 0 under
    /// [`Substepping::Split`], whose traces are one piece per substep.
    #[cfg_attr(feature = "serde", serde(default))]
    pub trace_pieces: usize,
}

/// Smooth seeded noise for the inlet flicker: a sum of travelling sine modes.
#[derive(Debug, Clone)]
struct Flicker {
    /// (wavenumber, angular frequency, phase) per mode.
    modes: Vec<(Real, Real, Real)>,
    /// Per mode, the direction of its wave fronts in the x-z plane of a 3D inlet, as
    /// `(k cos a, k sin a)` (the wavenumber `k` split along x and z).
    waves_xz: Vec<(Real, Real)>,
}

impl Flicker {
    fn new(seed: u64, salt: u64) -> Self {
        let mut rng = ff_grid::seed::SplitMix64::new(seed ^ salt.wrapping_mul(ff_grid::seed::GAMMA));
        let mut next = || rng.next_unit();
        let modes: Vec<(Real, Real, Real)> = (0..6)
            .map(|k| {
                let wavenumber = std::f32::consts::TAU * (4.0 + 10.0 * k as Real + 8.0 * next());
                let freq = std::f32::consts::TAU * (0.4 + 1.6 * next());
                (wavenumber, freq, std::f32::consts::TAU * next())
            })
            .collect();
        // Drawn after the 2D modes, so a 2D flicker is what it always was.
        let waves_xz = modes
            .iter()
            .map(|&(k, _, _)| {
                let a = std::f32::consts::TAU * next();
                (k * a.cos(), k * a.sin())
            })
            .collect();
        Self { modes, waves_xz }
    }

    /// Roughly unit-RMS noise at position `x`, time `t`.
    fn at(&self, x: Real, t: Real) -> Real {
        let s: Real = self.modes.iter().map(|&(k, w, ph)| (k * x + w * t + ph).sin()).sum();
        s * (2.0 / self.modes.len() as Real).sqrt()
    }

    /// Roughly unit-RMS noise over the x-z plane of a 3D inlet: the same modes, each
    /// travelling along its own direction in that plane.
    fn at_xz(&self, x: Real, z: Real, t: Real) -> Real {
        let s: Real = self
            .modes
            .iter()
            .zip(&self.waves_xz)
            .map(|(&(_, w, ph), &(kx, kz))| (kx * x + kz * z + w * t + ph).sin())
            .sum();
        s * (2.0 / self.modes.len() as Real).sqrt()
    }
}

/// The flickers of one inlet: sideways along x, along the inlet velocity, and (3D)
/// sideways along z.
#[derive(Debug, Clone)]
struct InletFlicker {
    side_x: Flicker,
    along: Flicker,
    side_z: Flicker,
}

/// Salt of the z flicker of inlet `k` (the 2D flickers take `2k` and `2k + 1`).
const SIDE_Z_SALT: u64 = 1 << 40;

/// The 2D flame's vorticity-confinement scratch at cell centres: the vorticity and the
/// force's two components (which first hold the cell-centred velocity). A 3D flame keeps
/// its curl and force in the advection's output fields instead, which are free until
/// advection runs.
#[derive(Debug, Clone)]
struct Confinement2 {
    vort: Field,
    conf_x: Field,
    conf_y: Field,
}

/// Forward and backward intermediates of MacCormack advection for `u`, `v`, `w` and `T`.
#[derive(Debug, Clone)]
struct MacCormackScratch {
    u: (Field, Field),
    v: (Field, Field),
    /// Empty in 2D.
    w: (Field, Field),
    t: (Field, Field),
}

/// A 2D or 3D Stable Fluids flame: velocity on a MAC grid, temperature at cell centres.
///
/// One [`step`](FluidSim::step) is: sources, forces (Boussinesq buoyancy, an optional
/// steady wind ([`FluidSim::set_wind`]), vorticity confinement), advection of `u`, `v`
/// (and `w` in 3D), `T`, cooling, optional implicit viscosity, projection. Each face of the
/// box is a wall or open ([`FluidConfig::boundary`]; by default walls left, right and
/// bottom (front and back in 3D) and an open top); optional solid cells.
///
/// The flame is 3D when [`FluidConfig::nz`] is set: the same step on `nx x ny x nz` cubes,
/// with every accessor working alike ([`FluidSim::velocity`]'s `w` is then filled, and
/// [`FluidSim::temperature`] is a 3D centre field).
pub struct FluidSim {
    config: FluidConfig,
    shape: GridShape,
    vel: MacGrid,
    vel_next: MacGrid,
    temp: Field,
    temp_next: Field,
    /// MacCormack intermediates (allocated only for that scheme).
    aux: Option<Box<MacCormackScratch>>,
    /// Right-hand side of the viscosity solve (allocated only when viscosity > 0).
    visc_rhs: Option<MacGrid>,
    /// Vorticity-confinement scratch of a 2D flame (`None` in 3D).
    conf: Option<Box<Confinement2>>,
    /// The shared back-trace's scratch ([`Substepping::Trace`] with semi-Lagrangian
    /// advection only).
    trace: Option<Box<TraceScratch>>,
    solid: Vec<bool>,
    problem: PoissonProblem,
    solver: Box<dyn PressureSolver>,
    pressure: Vec<f64>,
    correction: Vec<f64>,
    rhs: Vec<f64>,
    flicker: Vec<InletFlicker>,
    /// A steady wind the gas relaxes toward: its velocity (z = 0 in 2D) and rate (per
    /// second).
    wind: Option<(Vector3, Real)>,
    time: f64,
    steps: u64,
}

impl std::fmt::Debug for FluidSim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FluidSim")
            .field("shape", &self.shape)
            .field("solver", &self.solver.name())
            .field("steps", &self.steps)
            .finish_non_exhaustive()
    }
}

impl FluidSim {
    /// A flame at rest (zero velocity, ambient temperature) for `config`, its inlet
    /// flicker keyed by `seed` (a scene's one seed).
    ///
    /// Fails with [`FluidError::Invalid`] listing every problem of `config`
    /// ([`FluidConfig::validate`]).
    ///
    /// ```
    /// use ff_fluid::{FluidConfig, FluidSim};
    ///
    /// let config = FluidConfig { nx: 48, ny: 48, ..FluidConfig::default() };
    /// let mut flame = FluidSim::new(config, 7)?;
    /// let stats = flame.step();
    /// assert!(stats.converged);
    /// assert!(flame.temperature().min_max().1 > 0.0, "the inlet heats the gas");
    /// # Ok::<(), ff_fluid::FluidError>(())
    /// ```
    pub fn new(config: FluidConfig, seed: u64) -> Result<Self, FluidError> {
        config.validate().map_err(FluidError::Invalid)?;
        // `validate` has checked the grid: this cannot fail.
        let path = if config.is_3d() { "nx, ny, nz" } else { "nx, ny" };
        let shape =
            config.shape().map_err(|e| FluidError::Invalid(vec![Problem::new(path, e.to_string())]))?;
        let solver: Box<dyn PressureSolver> = match config.solver {
            SolverKind::Mgpcg => Box::new(Mgpcg::new()),
            SolverKind::Jacobi => Box::new(Jacobi::new()),
        };
        let problem = PoissonProblem::from_shape(&shape, &[], config.boundary);
        let centre = |v: Real| Field::filled(shape, Lattice::Centre, v);
        let pair = |l: Lattice| (Field::zeros(shape, l), Field::zeros(shape, l));
        let aux = (config.advection == Advection::MacCormack).then(|| {
            Box::new(MacCormackScratch {
                u: pair(Lattice::FaceX),
                v: pair(Lattice::FaceY),
                w: pair(Lattice::FaceZ),
                t: pair(Lattice::Centre),
            })
        });
        let visc_rhs = (config.viscosity > 0.0).then(|| MacGrid::zeros(shape));
        let flicker = (0..config.sources.len() as u64)
            .map(|k| InletFlicker {
                side_x: Flicker::new(seed, 2 * k),
                along: Flicker::new(seed, 2 * k + 1),
                side_z: Flicker::new(seed, SIDE_Z_SALT + k),
            })
            .collect();
        let conf = (!shape.is_3d())
            .then(|| Box::new(Confinement2 { vort: centre(0.0), conf_x: centre(0.0), conf_y: centre(0.0) }));
        let trace = traces_once(&config).then(|| Box::new(TraceScratch::new(shape)));
        Ok(Self {
            shape,
            trace,
            vel: MacGrid::zeros(shape),
            vel_next: MacGrid::zeros(shape),
            temp: centre(config.ambient_temperature),
            temp_next: centre(config.ambient_temperature),
            aux,
            visc_rhs,
            conf,
            solid: Vec::new(),
            pressure: vec![0.0; problem.len()],
            correction: Vec::new(),
            rhs: vec![0.0; problem.len()],
            problem,
            solver,
            flicker,
            wind: None,
            time: 0.0,
            steps: 0,
            config,
        })
    }

    /// Sets a steady wind of velocity `wind` (domain units per second) that the gas
    /// relaxes toward at `strength` per second along the wind's direction:
    /// `du/dt = strength ((w - u) . w_hat) w_hat`, applied exactly over each substep
    /// (the factor `1 - exp(-strength dt)`). Across the wind nothing changes, so buoyancy
    /// still lifts the flame while the wind leans it. `None`, a zero wind or a strength
    /// that is not positive and finite: still air. For the wind to blow through the box,
    /// open the faces it enters and leaves by ([`FluidConfig::boundary`]); against walls
    /// the projection turns it into a recirculation.
    ///
    /// The wind is a 3D vector; a 2D flame takes its x and y and ignores z (a wind along z
    /// alone is still air there).
    pub fn set_wind(&mut self, wind: Option<Vector3>, strength: Real) {
        let is_3d = self.shape.is_3d();
        self.wind = wind
            .map(|w| if is_3d { w } else { w.truncate().extend(0.0) })
            .filter(|w| w.is_finite() && w.length() > 0.0)
            .filter(|_| strength.is_finite() && strength > 0.0)
            .map(|w| (w, strength));
    }

    /// The wind the gas relaxes toward and its rate, if any ([`FluidSim::set_wind`]; z is
    /// 0 in 2D).
    #[must_use]
    pub fn wind(&self) -> Option<(Vector3, Real)> {
        self.wind
    }

    /// Replaces the pressure solver (e.g. a user implementation of [`PressureSolver`]).
    pub fn set_solver(&mut self, solver: Box<dyn PressureSolver>) {
        self.solver = solver;
    }

    /// Marks cells solid where `solid[j * nx + i]` (in 3D `solid[(k * ny + j) * nx + i]`;
    /// an empty slice clears all solids). Solid cells hold zero velocity on their faces.
    pub fn set_solid_mask(&mut self, solid: &[bool]) -> Result<(), FluidError> {
        if !solid.is_empty() && solid.len() != self.shape.n_cells() {
            return Err(FluidError::BadLength {
                what: "solid mask",
                expected: self.shape.n_cells(),
                got: solid.len(),
            });
        }
        self.solid = solid.to_vec();
        self.problem = PoissonProblem::from_shape(&self.shape, &self.solid, self.config.boundary);
        self.pressure.fill(0.0);
        self.enforce_boundaries();
        Ok(())
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &FluidConfig {
        &self.config
    }

    /// The grid.
    #[must_use]
    pub fn shape(&self) -> &GridShape {
        &self.shape
    }

    /// Velocity field (its `w` holds values in 3D only).
    #[must_use]
    pub fn velocity(&self) -> &MacGrid {
        &self.vel
    }

    /// Mutable velocity (to set an initial state; call [`FluidSim::project`] after to make
    /// it divergence-free).
    pub fn velocity_mut(&mut self) -> &mut MacGrid {
        &mut self.vel
    }

    /// Temperature at cell centres (a 3D field in 3D).
    #[must_use]
    pub fn temperature(&self) -> &Field {
        &self.temp
    }

    /// Mutable temperature.
    pub fn temperature_mut(&mut self) -> &mut Field {
        &mut self.temp
    }

    /// The Poisson problem of the current grid and solids.
    #[must_use]
    pub fn poisson(&self) -> &PoissonProblem {
        &self.problem
    }

    /// The last pressure solution (padded layout of [`PoissonProblem`]), used as the
    /// starting guess of the next solve. Part of the state a checkpoint must keep.
    #[must_use]
    pub fn pressure(&self) -> &[f64] {
        &self.pressure
    }

    /// Forgets the last pressure solution, so the next solve starts from zero.
    pub fn reset_pressure(&mut self) {
        self.pressure.fill(0.0);
    }

    /// Simulated time, seconds.
    #[must_use]
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Steps taken.
    #[must_use]
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Restores a state saved from [`FluidSim::velocity`], [`FluidSim::temperature`],
    /// [`FluidSim::pressure`], [`FluidSim::time`] and [`FluidSim::steps`].
    pub fn restore(
        &mut self,
        velocity: MacGrid,
        temperature: Field,
        pressure: Vec<f64>,
        time: f64,
        steps: u64,
    ) -> Result<(), FluidError> {
        let check = |what, expected: usize, got: usize| {
            if expected == got { Ok(()) } else { Err(FluidError::BadLength { what, expected, got }) }
        };
        check("velocity u", self.vel.u.as_slice().len(), velocity.u.as_slice().len())?;
        check("velocity v", self.vel.v.as_slice().len(), velocity.v.as_slice().len())?;
        check("velocity w", self.vel.w.as_slice().len(), velocity.w.as_slice().len())?;
        check("temperature", self.temp.as_slice().len(), temperature.as_slice().len())?;
        check("pressure", self.pressure.len(), pressure.len())?;
        if velocity.shape() != &self.shape || temperature.shape() != &self.shape {
            return Err(FluidError::BadLength {
                what: "grid shape",
                expected: self.shape.n_cells(),
                got: temperature.shape().n_cells(),
            });
        }
        self.vel = velocity;
        self.temp = temperature;
        self.pressure = pressure;
        self.time = time;
        self.steps = steps;
        Ok(())
    }

    /// Largest face speed times `dt / h`: how many cells the fastest flow moves in a step.
    #[must_use]
    pub fn cfl(&self) -> Real {
        self.vel_max_abs() * self.config.dt / self.shape.h()
    }

    /// The bytes this flame holds: its fields and their scratch, the pressure and the
    /// right-hand side, a solid mask if set, and the pressure solve's structures (those
    /// of the configured solver's layout; a solver set with [`FluidSim::set_solver`] is
    /// counted as the configured one). Buffers that are only allocated on first use (the
    /// projection's refinement, the solver's hierarchy before the first solve) count once
    /// allocated, except the solver's, which always count. [`FluidConfig::estimated_bytes`]
    /// is the same count before anything is allocated, with every optional buffer.
    ///
    /// ```
    /// use ff_fluid::{FluidConfig, FluidSim, Source};
    ///
    /// let sources = vec![Source::rising_flame_3d()];
    /// let config = FluidConfig { nx: 32, ny: 32, nz: Some(32), sources, ..Default::default() };
    /// let flame = FluidSim::new(config.clone(), 1)?;
    /// assert!(flame.bytes() <= config.estimated_bytes().unwrap());
    /// // Padding of the pressure vectors weighs more on a small grid (100 a cell at 128^3).
    /// assert!(flame.bytes_per_cell() < 120.0);
    /// # Ok::<(), ff_fluid::FluidError>(())
    /// ```
    #[must_use]
    pub fn bytes(&self) -> u64 {
        let f = |x: &Field| x.as_slice().len() as u64 * 4;
        let mac = |m: &MacGrid| f(&m.u) + f(&m.v) + f(&m.w);
        let mut bytes = mac(&self.vel) + mac(&self.vel_next) + f(&self.temp) + f(&self.temp_next);
        if let Some(c) = &self.conf {
            bytes += f(&c.vort) + f(&c.conf_x) + f(&c.conf_y);
        }
        if let Some(a) = &self.aux {
            bytes +=
                f(&a.u.0) + f(&a.u.1) + f(&a.v.0) + f(&a.v.1) + f(&a.w.0) + f(&a.w.1) + f(&a.t.0) + f(&a.t.1);
        }
        if let Some(r) = &self.visc_rhs {
            bytes += mac(r);
        }
        if let Some(t) = &self.trace {
            bytes += t.bytes();
        }
        let vec64 = |v: &Vec<f64>| v.capacity() as u64 * 8;
        bytes += vec64(&self.pressure) + vec64(&self.rhs) + vec64(&self.correction);
        bytes += self.solid.capacity() as u64;
        let exact = (self.config.solver == SolverKind::Mgpcg && crate::poisson::exact_applies(&self.problem))
            .then_some(self.config.boundary);
        bytes + solver_bytes(&self.shape, self.config.solver, exact)
    }

    /// [`FluidSim::bytes`] per cell of the grid.
    #[must_use]
    pub fn bytes_per_cell(&self) -> f64 {
        self.bytes() as f64 / self.shape.n_cells() as f64
    }

    /// Advances one time step of `config.dt`, split into substeps when the CFL limit
    /// requires it.
    ///
    /// Runs on a worker of the current rayon pool ([`ff_grid::par::in_pool`]), so that its
    /// many short parallel kernels hand work to the other threads cheaply.
    ///
    /// # Examples
    ///
    /// ```
    /// use ff_fluid::{FluidConfig, FluidSim};
    ///
    /// let config = FluidConfig { nx: 32, ny: 32, ..FluidConfig::default() };
    /// let mut a = FluidSim::new(config.clone(), 3)?;
    /// let mut b = FluidSim::new(config, 3)?;
    /// for _ in 0..10 {
    ///     let stats = a.step();
    ///     // Every pressure solve met its relative tolerance.
    ///     assert!(stats.converged && stats.residual <= 1e-6 && stats.substeps >= 1);
    ///     b.step();
    /// }
    /// assert_eq!(a.steps(), 10);
    /// assert!((a.time() - 1.0).abs() < 1e-6); // ten steps of dt = 0.1
    /// // The same configuration and seed give the same bits.
    /// assert_eq!(a.velocity(), b.velocity());
    /// assert_eq!(a.temperature(), b.temperature());
    /// # Ok::<(), ff_fluid::FluidError>(())
    /// ```
    pub fn step(&mut self) -> StepStats {
        ff_grid::par::in_pool(|| self.step_in_pool())
    }

    fn step_in_pool(&mut self) -> StepStats {
        let cfl = self.cfl();
        let wanted = if cfl.is_finite() {
            (cfl / self.config.max_cfl).ceil().max(1.0) as usize
        } else {
            self.config.max_substeps
        };
        let once = self.trace.is_some();
        let substeps = if once { 1 } else { wanted.clamp(1, self.config.max_substeps) };
        let pieces = if once { trace_pieces(&self.config, &self.shape, cfl) } else { 0 };
        let dt = self.config.dt / substeps as Real;
        let mut stats = StepStats {
            max_cfl: cfl,
            substeps,
            trace_pieces: pieces,
            converged: true,
            ..StepStats::default()
        };
        let is_3d = self.shape.is_3d();
        let mut measured = None;
        for _ in 0..substeps {
            if is_3d {
                self.apply_sources_3d(dt);
                self.apply_buoyancy_3d(dt);
                self.apply_wind_3d(dt);
                self.apply_vorticity_confinement_3d(dt);
            } else {
                self.apply_sources(dt);
                self.apply_buoyancy(dt);
                self.apply_wind(dt);
                self.apply_vorticity_confinement(dt);
            }
            self.enforce_boundaries();
            self.advect_and_cool(dt, pieces);
            if self.config.viscosity > 0.0 {
                self.diffuse(dt);
            }
            let (solve, divergence) = self.project_measured();
            measured = divergence;
            stats.pressure_iterations += solve.iterations;
            stats.residual = solve.relative_residual;
            stats.converged &= solve.converged;
            self.time += f64::from(dt);
        }
        stats.max_divergence = measured.unwrap_or_else(|| self.max_divergence());
        self.steps += 1;
        stats
    }

    /// Largest `|div u|` over fluid cells.
    #[must_use]
    pub fn max_divergence(&self) -> Real {
        if self.shape.is_3d() {
            return self.max_divergence_3d();
        }
        let (nx, ny) = (self.shape.nx(), self.shape.ny());
        let mut m: Real = 0.0;
        for j in 0..ny {
            for i in 0..nx {
                if !self.is_solid(i, j) {
                    m = m.max(self.vel.divergence(i, j).abs());
                }
            }
        }
        m
    }

    fn is_solid(&self, i: usize, j: usize) -> bool {
        !self.solid.is_empty() && self.solid[j * self.shape.nx() + i]
    }

    fn apply_sources(&mut self, dt: Real) {
        let t = self.time as Real + dt;
        let h = self.shape.h();
        for (src, InletFlicker { side_x: fx, along: fy, .. }) in self.config.sources.iter().zip(&self.flicker)
        {
            let (lo, hi) = src.region.bounds();
            let cells = |a: Real, n: usize| ((a / h).floor().max(0.0) as usize).min(n);
            let (i0, i1) = (cells(lo.x, self.shape.nx()), cells(hi.x, self.shape.nx() - 1) + 1);
            let (j0, j1) = (cells(lo.y, self.shape.ny()), cells(hi.y, self.shape.ny() - 1) + 1);
            let base = Vector::from(src.velocity);
            let speed = base.length();
            for j in j0..j1 {
                for i in i0..i1 {
                    let c = self.shape.cell_centre(i, j);
                    if !src.region.contains(c) || self.is_solid(i, j) {
                        continue;
                    }
                    self.temp.set(i, j, src.temperature);
                    let along = base.y * (1.0 + src.turbulence * fy.at(c.x, t));
                    let side = base.x + 0.5 * src.turbulence * speed * fx.at(c.x, t);
                    self.vel.v.set(i, j + 1, along);
                    self.vel.v.set(i, j, along);
                    self.vel.u.set(i, j, side);
                    self.vel.u.set(i + 1, j, side);
                }
            }
        }
    }

    /// Relaxes every face velocity toward the wind along its direction (see
    /// [`FluidSim::set_wind`]); the cross component at a face is the bilinear sample of
    /// the other lattice there, read from the velocity before this pass.
    fn apply_wind(&mut self, dt: Real) {
        let Some((w, strength)) = self.wind else { return };
        let w = w.truncate();
        let dir = w.normalize();
        let along = w.dot(dir);
        let f = 1.0 - (-strength * dt).exp();
        let shape = self.shape;
        let h = shape.h();
        self.vel_next.u.copy_from(&self.vel.u);
        self.vel_next.v.copy_from(&self.vel.v);
        let (u0, v0) = (&self.vel_next.u, &self.vel_next.v);
        field_rows(&mut self.vel.u, |j, row| {
            let y = (j as Real + 0.5) * h;
            for (i, u) in row.iter_mut().enumerate() {
                let v = v0.sample(Vector::new(i as Real * h, y));
                let gap = along - Vector::new(*u, v).dot(dir);
                *u += f * gap * dir.x;
            }
        });
        if dir.y != 0.0 {
            field_rows(&mut self.vel.v, |j, row| {
                let y = j as Real * h;
                for (i, v) in row.iter_mut().enumerate() {
                    let u = u0.sample(Vector::new((i as Real + 0.5) * h, y));
                    let gap = along - Vector::new(u, *v).dot(dir);
                    *v += f * gap * dir.y;
                }
            });
        }
    }

    /// Boussinesq buoyancy on the `v` faces, from the temperature averaged to the face.
    fn apply_buoyancy(&mut self, dt: Real) {
        let (alpha, amb) = (self.config.buoyancy, self.config.ambient_temperature);
        if alpha == 0.0 {
            return;
        }
        let (nx, ny) = (self.shape.nx(), self.shape.ny());
        let temp = self.temp.as_slice();
        let scale = dt * alpha;
        field_rows(&mut self.vel.v, |j, row| {
            // The temperature of the cells below and above the face (the edge row twice at
            // the bottom and top).
            let (jb, ja) = (j.saturating_sub(1), j.min(ny - 1));
            let (below, above) = (&temp[jb * nx..(jb + 1) * nx], &temp[ja * nx..(ja + 1) * nx]);
            for ((v, b), a) in row.iter_mut().zip(below).zip(above) {
                *v += scale * (0.5 * (b + a) - amb);
            }
        });
    }

    /// Vorticity confinement `f = eps h (N x w)`, `N = grad|w| / |grad|w||`, computed at
    /// cell centres and averaged onto the faces. One-sided differences at the walls.
    fn apply_vorticity_confinement(&mut self, dt: Real) {
        let eps = self.config.vorticity;
        if eps == 0.0 {
            return;
        }
        let (nx, ny, h) = (self.shape.nx(), self.shape.ny(), self.shape.h());
        let wu = nx + 1;
        let Confinement2 { vort, conf_x, conf_y } =
            &mut **self.conf.as_mut().expect("a 2D flame has its scratch");
        // Cell-centred velocity components, in the force fields (overwritten below).
        let (u, v) = (self.vel.u.as_slice(), self.vel.v.as_slice());
        field_rows2(conf_x, conf_y, |j, uc, vc| {
            let (ur, v0, v1) =
                (&u[j * wu..(j + 1) * wu], &v[j * nx..(j + 1) * nx], &v[(j + 1) * nx..(j + 2) * nx]);
            for (i, (a, b)) in uc.iter_mut().zip(vc.iter_mut()).enumerate() {
                *a = 0.5 * (ur[i] + ur[i + 1]);
                *b = 0.5 * (v0[i] + v1[i]);
            }
        });
        let inv2h = 0.5 / h;
        let (uc, vc) = (conf_x.as_slice(), conf_y.as_slice());
        field_rows(vort, |j, row| {
            let (jd, ju) = (j.saturating_sub(1), (j + 1).min(ny - 1));
            let (vr, ud, uu) =
                (&vc[j * nx..(j + 1) * nx], &uc[jd * nx..(jd + 1) * nx], &uc[ju * nx..(ju + 1) * nx]);
            let dy = 2.0 / (ju - jd) as Real;
            let at = |i: usize, il: usize, ir: usize| {
                let dvdx = (vr[ir] - vr[il]) * inv2h * 2.0 / (ir - il) as Real;
                let dudy = (uu[i] - ud[i]) * inv2h * dy;
                dvdx - dudy
            };
            // The interior columns (central differences, `ir - il = 2`) in a loop without
            // index arithmetic, which vectorises; the same operations, so the same bits.
            if nx >= 3 {
                let cols = vr.windows(3).zip(&ud[1..nx - 1]).zip(&uu[1..nx - 1]);
                for (w, ((v3, d), u)) in row[1..nx - 1].iter_mut().zip(cols) {
                    let dvdx = (v3[2] - v3[0]) * inv2h * 2.0 / 2.0;
                    let dudy = (u - d) * inv2h * dy;
                    *w = dvdx - dudy;
                }
                row[0] = at(0, 0, 1);
                row[nx - 1] = at(nx - 1, nx - 2, nx - 1);
            } else {
                for (i, w) in row.iter_mut().enumerate() {
                    *w = at(i, i.saturating_sub(1), (i + 1).min(nx - 1));
                }
            }
        });
        let vort = vort.as_slice();
        let scale = eps * h;
        field_rows2(conf_x, conf_y, |j, fx, fy| {
            let (jd, ju) = (j.saturating_sub(1), (j + 1).min(ny - 1));
            let (wr, wd, wu) =
                (&vort[j * nx..(j + 1) * nx], &vort[jd * nx..(jd + 1) * nx], &vort[ju * nx..(ju + 1) * nx]);
            let hy = (ju - jd) as Real * h;
            let force = |gx: Real, i: usize| {
                let gy = (wu[i].abs() - wd[i].abs()) / hy;
                let s = 1.0 / ((gx * gx + gy * gy).sqrt() + 1e-20);
                let w = wr[i];
                (scale * ((gy * s) * w), scale * (-(gx * s) * w))
            };
            let edge = |i: usize, il: usize, ir: usize| {
                force((wr[ir].abs() - wr[il].abs()) / ((ir - il) as Real * h), i)
            };
            // Interior columns as above: `ir - il = 2`, the same operations.
            if nx >= 3 {
                let h2 = 2.0 * h;
                let cols = wr.windows(3).zip(&wd[1..nx - 1]).zip(&wu[1..nx - 1]);
                let out = fx[1..nx - 1].iter_mut().zip(fy[1..nx - 1].iter_mut());
                for ((a, b), ((w3, d), u)) in out.zip(cols) {
                    let gx = (w3[2].abs() - w3[0].abs()) / h2;
                    let gy = (u.abs() - d.abs()) / hy;
                    let s = 1.0 / ((gx * gx + gy * gy).sqrt() + 1e-20);
                    let w = w3[1];
                    (*a, *b) = (scale * ((gy * s) * w), scale * (-(gx * s) * w));
                }
                (fx[0], fy[0]) = edge(0, 0, 1);
                (fx[nx - 1], fy[nx - 1]) = edge(nx - 1, nx - 2, nx - 1);
            } else {
                for (i, (a, b)) in fx.iter_mut().zip(fy.iter_mut()).enumerate() {
                    (*a, *b) = edge(i, i.saturating_sub(1), (i + 1).min(nx - 1));
                }
            }
        });
        let (fx, fy) = (conf_x.as_slice(), conf_y.as_slice());
        let half_dt = dt * 0.5;
        field_rows(&mut self.vel.u, |j, row| {
            let f = &fx[j * nx..(j + 1) * nx];
            for (u, pair) in row[1..nx].iter_mut().zip(f.windows(2)) {
                *u += half_dt * (pair[0] + pair[1]);
            }
        });
        field_rows(&mut self.vel.v, |j, row| {
            if j == 0 || j == ny {
                return;
            }
            let (fd, fu) = (&fy[(j - 1) * nx..j * nx], &fy[j * nx..(j + 1) * nx]);
            for ((v, a), b) in row.iter_mut().zip(fd).zip(fu) {
                *v += half_dt * (a + b);
            }
        });
    }

    /// Zero normal velocity on the faces of the box that are walls
    /// ([`FluidConfig::boundary`]) and on solid faces.
    fn enforce_boundaries(&mut self) {
        if self.shape.is_3d() {
            self.enforce_boundaries_3d();
            return;
        }
        let (nx, ny) = (self.shape.nx(), self.shape.ny());
        let b = self.config.boundary;
        for j in 0..ny {
            if b.left == Face::Wall {
                self.vel.u.set(0, j, 0.0);
            }
            if b.right == Face::Wall {
                self.vel.u.set(nx, j, 0.0);
            }
        }
        for i in 0..nx {
            if b.bottom == Face::Wall {
                self.vel.v.set(i, 0, 0.0);
            }
            if b.top == Face::Wall {
                self.vel.v.set(i, ny, 0.0);
            }
        }
        if self.solid.is_empty() {
            return;
        }
        for j in 0..ny {
            for i in 0..nx {
                if self.is_solid(i, j) {
                    self.vel.u.set(i, j, 0.0);
                    self.vel.u.set(i + 1, j, 0.0);
                    self.vel.v.set(i, j, 0.0);
                    self.vel.v.set(i, j + 1, 0.0);
                }
            }
        }
    }

    /// Advects `u`, `v` (and `w` in 3D) and `T`, then cools `T` (exactly, `exp(-k dt)`); the semi-Lagrangian
    /// scheme cools each advected value as it is written.
    fn advect_and_cool(&mut self, dt: Real, pieces: usize) {
        let amb = self.config.ambient_temperature;
        let decay = (-self.config.cooling * dt).exp();
        let cool = move |t: Real| amb + (t - amb) * decay;
        let vel = &self.vel;
        let next = &mut self.vel_next;
        if let Some(scratch) = self.trace.as_deref_mut() {
            crate::trace::advect(vel, next, &self.temp, &mut self.temp_next, scratch, (dt, pieces), cool);
            std::mem::swap(&mut self.vel, &mut self.vel_next);
            std::mem::swap(&mut self.temp, &mut self.temp_next);
            return;
        }
        match self.aux.as_deref_mut() {
            Some(MacCormackScratch { u, v, w, t }) => {
                maccormack(vel, &vel.u, &mut next.u, &mut u.0, &mut u.1, dt);
                maccormack(vel, &vel.v, &mut next.v, &mut v.0, &mut v.1, dt);
                if self.shape.is_3d() {
                    maccormack(vel, &vel.w, &mut next.w, &mut w.0, &mut w.1, dt);
                }
                maccormack(vel, &self.temp, &mut self.temp_next, &mut t.0, &mut t.1, dt);
                for t in self.temp_next.as_mut_slice() {
                    *t = cool(*t);
                }
            }
            None => {
                semi_lagrangian(vel, &vel.u, &mut next.u, dt);
                semi_lagrangian(vel, &vel.v, &mut next.v, dt);
                if self.shape.is_3d() {
                    semi_lagrangian(vel, &vel.w, &mut next.w, dt);
                }
                semi_lagrangian_with(vel, &self.temp, &mut self.temp_next, dt, cool);
            }
        }
        std::mem::swap(&mut self.vel, &mut self.vel_next);
        std::mem::swap(&mut self.temp, &mut self.temp_next);
    }

    /// Implicit viscosity `(I - nu dt lap) u = u*`, by Jacobi sweeps (the system is
    /// strongly diagonally dominant, so a few dozen sweeps converge). Values beyond the
    /// edge of a lattice repeat the edge value (no flux through the boundary); the walls
    /// are re-imposed afterwards.
    fn diffuse(&mut self, dt: Real) {
        if self.shape.is_3d() {
            self.diffuse_3d(dt);
            return;
        }
        const SWEEPS: usize = 40;
        let a = self.config.viscosity * dt / (self.shape.h() * self.shape.h());
        let rhs = self.visc_rhs.get_or_insert_with(|| MacGrid::zeros(self.shape));
        rhs.u.copy_from(&self.vel.u);
        rhs.v.copy_from(&self.vel.v);
        let pairs = [
            (&mut self.vel.u, &mut self.vel_next.u, &rhs.u),
            (&mut self.vel.v, &mut self.vel_next.v, &rhs.v),
        ];
        for (cur, tmp, rhs) in pairs {
            let (w, ht) = (cur.width(), cur.height());
            for _ in 0..SWEEPS {
                let c = &*cur;
                field_rows(tmp, |j, row| {
                    let (jd, ju) = (j.saturating_sub(1), (j + 1).min(ht - 1));
                    for (i, o) in row.iter_mut().enumerate() {
                        let (il, ir) = (i.saturating_sub(1), (i + 1).min(w - 1));
                        let nb = c.get(il, j) + c.get(ir, j) + c.get(i, jd) + c.get(i, ju);
                        *o = (rhs.get(i, j) + a * nb) / (1.0 + 4.0 * a);
                    }
                });
                std::mem::swap(cur, tmp);
            }
        }
        self.enforce_boundaries();
    }

    /// Makes the velocity divergence-free: solves `A p = -h^2 div u` and subtracts the
    /// pressure gradient from every face between two non-solid cells. Returns what the
    /// solver did.
    ///
    /// The solve stops on a relative residual of the *right-hand side*; when the projected
    /// field is much weaker than the input (most of it was gradient), that can leave
    /// `max|div u| h / max|u|` above `10 tol`. Such a projection is refined by solving
    /// again for the remaining divergence (at most twice), so the guarantee
    /// `max|div u| h <= 10 tol max|u|` holds whenever the solver converges (with `max|u|`
    /// floored at `f32::EPSILON` times the input's, where the projected field is zero to
    /// working precision).
    pub fn project(&mut self) -> crate::SolveStats {
        self.project_measured().0
    }

    /// [`FluidSim::project`], and `max|div u|` of the result where the refinement check
    /// measured it (it does unless the last refinement ran).
    fn project_measured(&mut self) -> (crate::SolveStats, Option<Real>) {
        const REFINEMENTS: usize = 2;
        self.enforce_boundaries();
        // Below this the projected field is zero to f32 working precision.
        let floor = Real::EPSILON * self.vel_max_abs();
        self.build_rhs();
        let mut stats = self.solver.solve(
            &self.problem,
            &self.rhs,
            &mut self.pressure,
            self.config.tolerance,
            self.config.max_iterations,
        );
        self.subtract_gradient(false);
        let mut measured = None;
        for _ in 0..REFINEMENTS {
            let h = f64::from(self.shape.h());
            let limit = 10.0 * self.config.tolerance * f64::from(self.vel_max_abs().max(floor));
            let divergence = self.max_divergence();
            if f64::from(divergence) * h <= limit {
                measured = Some(divergence);
                break;
            }
            self.build_rhs();
            // The correction starts from zero; it is added to the stored pressure so the
            // next step's warm start stays the total.
            let mut correction = std::mem::take(&mut self.correction);
            correction.clear();
            correction.resize(self.problem.len(), 0.0);
            let more = self.solver.solve(
                &self.problem,
                &self.rhs,
                &mut correction,
                self.config.tolerance,
                self.config.max_iterations,
            );
            self.correction = correction;
            self.subtract_gradient(true);
            for (p, c) in self.pressure.iter_mut().zip(&self.correction) {
                *p += c;
            }
            stats.iterations += more.iterations;
            stats.relative_residual = more.relative_residual;
            stats.converged &= more.converged;
        }
        (stats, measured)
    }

    /// `u -= grad p` of the stored pressure, or of the refinement's correction.
    fn subtract_gradient(&mut self, correction: bool) {
        let p = if correction { &self.correction } else { &self.pressure };
        if self.shape.is_3d() {
            subtract_gradient_3d(&mut self.vel, p, &self.problem, &self.solid);
        } else {
            subtract_gradient(&mut self.vel, p, &self.problem, &self.solid);
        }
    }

    /// `rhs = -h (net outflow of each unknown cell)`, zero elsewhere.
    fn build_rhs(&mut self) {
        if self.shape.is_3d() {
            self.build_rhs_3d();
            return;
        }
        let (nx, ny) = (self.shape.nx(), self.shape.ny());
        let (hf, s) = (f64::from(self.shape.h()), self.problem.stride());
        let (u, v) = (self.vel.u.as_slice(), self.vel.v.as_slice());
        let mask = &self.problem.op.mask;
        let wu = nx + 1;
        crate::par::for_rows(&mut self.rhs, s, ny, |jp, row| {
            let j = jp - 1;
            let (ur, v0, v1) =
                (&u[j * wu..(j + 1) * wu], &v[j * nx..(j + 1) * nx], &v[(j + 1) * nx..(j + 2) * nx]);
            let m = &mask[jp * s + 1..jp * s + 1 + nx];
            let cells = row[1..=nx].iter_mut().zip(m).zip(ur.windows(2)).zip(v0.iter().zip(v1));
            for (((o, &m), uu), (&vd, &vu)) in cells {
                let flux = f64::from(uu[1]) - f64::from(uu[0]) + f64::from(vu) - f64::from(vd);
                *o = if m != 0.0 { -hf * flux } else { 0.0 };
            }
        });
    }
}

/// Whether `config` advects with one shared back-trace per step ([`Substepping::Trace`]
/// and semi-Lagrangian advection; MacCormack's forward and backward traces assume steps
/// short enough to invert each other, so it always splits).
fn traces_once(config: &FluidConfig) -> bool {
    config.substepping == Substepping::Trace && config.advection == Advection::SemiLagrangian
}

/// Pieces of a [`Substepping::Trace`] back-trace for a step of `cfl` cells: the path (at
/// most `cfl h` long) cut into pieces no longer than [`FluidConfig::trace_length`], at least
/// 1 and at most [`FluidConfig::max_substeps`].
fn trace_pieces(config: &FluidConfig, shape: &GridShape, cfl: Real) -> usize {
    let length = cfl * shape.h();
    if !length.is_finite() {
        return config.max_substeps;
    }
    ((length / config.trace_length).ceil().max(1.0) as usize).clamp(1, config.max_substeps)
}

/// What [`FluidConfig::estimated_bytes`] counts: every buffer a flame of `config` on
/// `shape` allocates, in bytes, with the optional ones (MacCormack's intermediates, the
/// viscosity's right-hand side, a solid mask, the projection's refinement) counted where
/// the configuration can need them. [`FluidSim::bytes`] counts the same buffers as they
/// stand. The pressure solve's part mirrors the layout of `poisson.rs` (`tests/memory.rs`
/// holds both counts to what the allocator really hands out).
pub(crate) fn estimated_bytes(config: &FluidConfig, shape: &GridShape) -> u64 {
    let l = Layout::of(shape);
    let mut bytes = l.fluid_fields(shape.is_3d());
    if config.advection == Advection::MacCormack {
        bytes += 2 * (l.faces + l.cells) * 4;
    }
    if config.viscosity > 0.0 {
        bytes += l.faces * 4;
    }
    if traces_once(config) {
        bytes += l.cells * 4 * if shape.is_3d() { 6 } else { 4 };
    }
    // A solid mask, and the refinement's correction (allocated the first time a
    // projection refines).
    bytes += l.cells + l.padded * 8;
    // The exact solve replaces the multigrid solver in a box with an open face until a
    // solid mask is set: the larger of the two.
    let b = &config.boundary;
    let open = [b.left, b.right, b.bottom, b.top, b.front, b.back].contains(&Face::Open);
    let solver = solver_bytes(shape, config.solver, None);
    let exact = if open { solver_bytes(shape, config.solver, Some(*b)) } else { 0 };
    bytes + solver.max(exact)
}

/// Value counts of a grid's buffers.
#[derive(Debug, Clone, Copy)]
struct Layout {
    cells: u64,
    /// `u`, `v` and `w` values together.
    faces: u64,
    /// Values of a padded pressure vector.
    padded: u64,
}

impl Layout {
    fn of(shape: &GridShape) -> Self {
        let (nx, ny, nz) = (shape.nx() as u64, shape.ny() as u64, shape.nz() as u64);
        let (faces, padded) = if shape.is_3d() {
            ((nx + 1) * ny * nz + nx * (ny + 1) * nz + nx * ny * (nz + 1), (nx + 2) * (ny + 2) * (nz + 2))
        } else {
            ((nx + 1) * ny + nx * (ny + 1), (nx + 2) * (ny + 2))
        };
        Self { cells: nx * ny * nz, faces, padded }
    }

    /// The fields every flame holds: velocity and its advected copy, temperature and its
    /// copy, the 2D confinement scratch, and the pressure and right-hand side.
    fn fluid_fields(&self, is_3d: bool) -> u64 {
        let conf = if is_3d { 0 } else { 3 * self.cells * 4 };
        2 * self.faces * 4 + 2 * self.cells * 4 + conf + 2 * self.padded * 8
    }
}

/// Bytes of the pressure solve on `shape`: the problem's operator, and the solver's
/// vectors and (MGPCG) multigrid levels, coarsened by two per axis down to at most 64
/// cells.
fn solver_bytes(shape: &GridShape, kind: SolverKind, exact: Option<Boundary>) -> u64 {
    let is_3d = shape.is_3d();
    let (nx, ny, nz) = (shape.nx() as u64, shape.ny() as u64, shape.nz() as u64);
    let padded = |nx: u64, ny: u64, nz: u64| (nx + 2) * (ny + 2) * if is_3d { nz + 2 } else { 1 };
    let p = padded(nx, ny, nz);
    // The problem's operator: a kind per cell, and per padded value three `f64` (2D) or
    // one byte (3D).
    let problem = nx * ny * nz + p * if is_3d { 1 } else { 24 };
    let solver = match kind {
        SolverKind::Jacobi => 2 * p * 8,
        SolverKind::Mgpcg if exact.is_some() => crate::poisson::exact_bytes(shape, exact.unwrap_or_default()),
        SolverKind::Mgpcg => {
            // `r`, `p` and `q = A p` in `f64` (2D), or `p` alone in `f32` (3D, whose `r`
            // lives in the finest level's `b`); then per level `x`, `b`, `t` and the
            // operator in `f32` (2D: mask, diagonal and inverse; 3D: the inverse and the
            // one-byte code).
            let mut bytes = if is_3d { p * 4 } else { 3 * p * 8 };
            let (mut a, mut b, mut c) = (nx, ny, nz);
            loop {
                bytes += padded(a, b, c) * if is_3d { 12 + 4 + 1 } else { 12 + 12 };
                if a * b * c <= 64 {
                    break;
                }
                (a, b) = (a.div_ceil(2), b.div_ceil(2));
                if is_3d {
                    c = c.div_ceil(2);
                }
            }
            bytes
        }
    };
    problem + solver
}

/// `out = d(row)/dx` for a row of cell values, `inv2h = 1 / 2h`: central differences
/// `(row[i + 1] - row[i - 1]) inv2h` inside and one-sided ones `(row[1] - row[0]) inv2h 2`
/// at the two edge cells, the arithmetic of the 2D vorticity (which scales by `2 / span`).
fn x_derivative(row: &[Real], out: &mut [Real], inv2h: Real) {
    let n = row.len();
    for (o, w) in out[1..n - 1].iter_mut().zip(row.windows(3)) {
        *o = (w[2] - w[0]) * inv2h * 1.0;
    }
    out[0] = (row[1] - row[0]) * inv2h * 2.0;
    out[n - 1] = (row[n - 1] - row[n - 2]) * inv2h * 2.0;
}

/// The 3D forms of the step's passes (the 2D ones above, with a third axis): each kernel
/// runs over z slabs in parallel, writing only its own slab.
impl FluidSim {
    /// [`MacGrid::max_abs`] of the velocity; in 3D in parallel blocks that vectorise (the
    /// same value).
    fn vel_max_abs(&self) -> Real {
        if !self.shape.is_3d() {
            return self.vel.max_abs();
        }
        let v = &self.vel;
        max_abs_f32(v.u.as_slice()).max(max_abs_f32(v.v.as_slice())).max(max_abs_f32(v.w.as_slice()))
    }

    fn is_solid3(&self, i: usize, j: usize, k: usize) -> bool {
        !self.solid.is_empty() && self.solid[(k * self.shape.ny() + j) * self.shape.nx() + i]
    }

    /// The inlets of a 3D flame: every cell whose centre is inside a source's shape takes
    /// its temperature, and the six faces of the cell its velocity, with the flicker
    /// varying over x and z.
    fn apply_sources_3d(&mut self, dt: Real) {
        let t = self.time as Real + dt;
        let h = self.shape.h();
        let (nx, ny, nz) = (self.shape.nx(), self.shape.ny(), self.shape.nz());
        for (src, fl) in self.config.sources.iter().zip(&self.flicker) {
            let (lo, hi) = src.region.bounds3();
            let cells = |a: Real, n: usize| ((a / h).floor().max(0.0) as usize).min(n);
            let (i0, i1) = (cells(lo.x, nx), cells(hi.x, nx - 1) + 1);
            let (j0, j1) = (cells(lo.y, ny), cells(hi.y, ny - 1) + 1);
            let (k0, k1) = (cells(lo.z, nz), cells(hi.z, nz - 1) + 1);
            let base = src.velocity3();
            let speed = base.length();
            for k in k0..k1 {
                for j in j0..j1 {
                    for i in i0..i1 {
                        let c = self.shape.cell_centre3(i, j, k);
                        if !src.region.contains3(c) || self.is_solid3(i, j, k) {
                            continue;
                        }
                        self.temp.set3(i, j, k, src.temperature);
                        let along = base.y * (1.0 + src.turbulence * fl.along.at_xz(c.x, c.z, t));
                        let side_x = base.x + 0.5 * src.turbulence * speed * fl.side_x.at_xz(c.x, c.z, t);
                        let side_z = base.z + 0.5 * src.turbulence * speed * fl.side_z.at_xz(c.x, c.z, t);
                        self.vel.v.set3(i, j + 1, k, along);
                        self.vel.v.set3(i, j, k, along);
                        self.vel.u.set3(i, j, k, side_x);
                        self.vel.u.set3(i + 1, j, k, side_x);
                        self.vel.w.set3(i, j, k, side_z);
                        self.vel.w.set3(i, j, k + 1, side_z);
                    }
                }
            }
        }
    }

    /// Boussinesq buoyancy on the `v` faces of a 3D grid, from the temperature averaged to
    /// the face (the edge row twice at the bottom and top, as in 2D).
    fn apply_buoyancy_3d(&mut self, dt: Real) {
        let (alpha, amb) = (self.config.buoyancy, self.config.ambient_temperature);
        if alpha == 0.0 {
            return;
        }
        let (nx, ny) = (self.shape.nx(), self.shape.ny());
        let temp = self.temp.as_slice();
        let scale = dt * alpha;
        for_slabs(self.vel.v.as_mut_slice(), nx * (ny + 1), |k, slab| {
            let t = &temp[k * nx * ny..(k + 1) * nx * ny];
            for (j, row) in slab.chunks_mut(nx).enumerate() {
                let (jb, ja) = (j.saturating_sub(1), j.min(ny - 1));
                let (below, above) = (&t[jb * nx..(jb + 1) * nx], &t[ja * nx..(ja + 1) * nx]);
                for ((v, b), a) in row.iter_mut().zip(below).zip(above) {
                    *v += scale * (0.5 * (b + a) - amb);
                }
            }
        });
    }

    /// The wind of a 3D flame: every face relaxes toward it along its direction, the other
    /// two components at the face sampled trilinearly from the velocity before this pass.
    fn apply_wind_3d(&mut self, dt: Real) {
        let Some((w, strength)) = self.wind else { return };
        let dir = w.normalize();
        let along = w.dot(dir);
        let f = 1.0 - (-strength * dt).exp();
        let (nx, ny) = (self.shape.nx(), self.shape.ny());
        self.vel_next.u.copy_from(&self.vel.u);
        self.vel_next.v.copy_from(&self.vel.v);
        self.vel_next.w.copy_from(&self.vel.w);
        let (su, sv, sw) =
            (Sampler::new(&self.vel_next.u), Sampler::new(&self.vel_next.v), Sampler::new(&self.vel_next.w));
        // Each face at its cell-unit position: `x` faces at `(i, j + 1/2, k + 1/2)`, etc.
        let relax = |face: &mut Field, width: usize, height: usize, axis: usize| {
            let (ox, oy, oz) = match axis {
                0 => (0.0, 0.5, 0.5),
                1 => (0.5, 0.0, 0.5),
                _ => (0.5, 0.5, 0.0),
            };
            let d = dir.to_array()[axis];
            for_slabs(face.as_mut_slice(), width * height, |k, slab| {
                let z = k as Real + oz;
                for (j, row) in slab.chunks_mut(width).enumerate() {
                    let y = j as Real + oy;
                    for (i, q) in row.iter_mut().enumerate() {
                        let x = i as Real + ox;
                        let mut vel =
                            Vector3::new(su.sample3(x, y, z), sv.sample3(x, y, z), sw.sample3(x, y, z));
                        vel[axis] = *q;
                        let gap = along - vel.dot(dir);
                        *q += f * gap * d;
                    }
                }
            });
        };
        relax(&mut self.vel.u, nx + 1, ny, 0);
        if dir.y != 0.0 {
            relax(&mut self.vel.v, nx, ny + 1, 1);
        }
        if dir.z != 0.0 {
            relax(&mut self.vel.w, nx, ny, 2);
        }
    }

    /// Vorticity confinement of a 3D flame: `f = eps h (N x w)`, `N = grad|w| /
    /// |grad|w||`, with `w` the curl of the cell-centred velocity (central differences,
    /// one-sided at the walls, as in 2D), computed at cell centres and averaged onto the
    /// faces. The curl and then the force live in the first `n` values of `vel_next`'s
    /// three fields and `|w|` in `temp_next`: scratch until advection overwrites them.
    fn apply_vorticity_confinement_3d(&mut self, dt: Real) {
        let eps = self.config.vorticity;
        if eps == 0.0 {
            return;
        }
        let (nx, ny, nz, h) = (self.shape.nx(), self.shape.ny(), self.shape.nz(), self.shape.h());
        let (n, plane) = (self.shape.n_cells(), nx * ny);
        let (u, v, w) = (self.vel.u.as_slice(), self.vel.v.as_slice(), self.vel.w.as_slice());
        let MacGrid { u: cx, v: cy, w: cz, .. } = &mut self.vel_next;
        let (cx, cy, cz) =
            (&mut cx.as_mut_slice()[..n], &mut cy.as_mut_slice()[..n], &mut cz.as_mut_slice()[..n]);
        let inv2h = 0.5 / h;
        let (wu, wv) = (nx + 1, nx);
        // Rows of the face fields: `u(., j, k)`, `v(., j, k)`, `w(., j, k)`.
        let u_row = |j: usize, k: usize| &u[(k * ny + j) * wu..][..wu];
        let v_row = |j: usize, k: usize| &v[(k * (ny + 1) + j) * wv..][..nx];
        let w_row = |j: usize, k: usize| &w[(k * ny + j) * nx..][..nx];
        // The curl of the cell-centred velocity and its magnitude, row by row. The four
        // output rows double as scratch: first the centred `v` and `w` of the row, then
        // their x derivatives, then the curl's components, in loops over equal slices.
        for_slabs4(cx, cy, cz, self.temp_next.as_mut_slice(), plane, |k, ox, oy, oz, om| {
            let (kd, ku) = (k.saturating_sub(1), (k + 1).min(nz - 1));
            let fz = 2.0 / (ku - kd) as Real;
            for j in 0..ny {
                let (jd, ju) = (j.saturating_sub(1), (j + 1).min(ny - 1));
                let fy = 2.0 / (ju - jd) as Real;
                let r = j * nx..(j + 1) * nx;
                let (ox, oy, oz, om) =
                    (&mut ox[r.clone()], &mut oy[r.clone()], &mut oz[r.clone()], &mut om[r]);
                // Centred `v` and `w` of this row.
                for ((o, a), b) in oz.iter_mut().zip(v_row(j, k)).zip(v_row(j + 1, k)) {
                    *o = 0.5 * (a + b);
                }
                for ((o, a), b) in om.iter_mut().zip(w_row(j, k)).zip(w_row(j, k + 1)) {
                    *o = 0.5 * (a + b);
                }
                // dv/dx into `ox`, dw/dx into `oy`: central differences inside, one-sided
                // at the two edge columns.
                x_derivative(oz, ox, inv2h);
                x_derivative(om, oy, inv2h);
                // w_z = dv/dx - du/dy.
                let (uu, ud) = (u_row(ju, k), u_row(jd, k));
                for (i, (o, d)) in oz.iter_mut().zip(ox.iter()).enumerate() {
                    let dudy = (0.5 * (uu[i] + uu[i + 1]) - 0.5 * (ud[i] + ud[i + 1])) * inv2h * fy;
                    *o = d - dudy;
                }
                // w_x = dw/dy - dv/dz.
                let (w0u, w1u, w0d, w1d) = (w_row(ju, k), w_row(ju, k + 1), w_row(jd, k), w_row(jd, k + 1));
                let (v0u, v1u, v0d, v1d) = (v_row(j, ku), v_row(j + 1, ku), v_row(j, kd), v_row(j + 1, kd));
                for (i, o) in ox.iter_mut().enumerate() {
                    let dwdy = (0.5 * (w0u[i] + w1u[i]) - 0.5 * (w0d[i] + w1d[i])) * inv2h * fy;
                    let dvdz = (0.5 * (v0u[i] + v1u[i]) - 0.5 * (v0d[i] + v1d[i])) * inv2h * fz;
                    *o = dwdy - dvdz;
                }
                // w_y = du/dz - dw/dx.
                let (uf, ub) = (u_row(j, ku), u_row(j, kd));
                for (i, o) in oy.iter_mut().enumerate() {
                    let dudz = (0.5 * (uf[i] + uf[i + 1]) - 0.5 * (ub[i] + ub[i + 1])) * inv2h * fz;
                    *o = dudz - *o;
                }
                for (((m, a), b), c) in om.iter_mut().zip(ox.iter()).zip(oy.iter()).zip(oz.iter()) {
                    *m = (a * a + b * b + c * c).sqrt();
                }
            }
        });
        // The force, in place of the curl: each cell reads its own curl and its
        // neighbours' `|w|`.
        let mag = &self.temp_next.as_slice()[..n];
        let scale = eps * h;
        let m_row = |j: usize, k: usize| &mag[(k * ny + j) * nx..][..nx];
        for_slabs3(cx, cy, cz, plane, |k, fx, fy, fz| {
            let (kd, ku) = (k.saturating_sub(1), (k + 1).min(nz - 1));
            let hz = (ku - kd) as Real * h;
            for j in 0..ny {
                let (jd, ju) = (j.saturating_sub(1), (j + 1).min(ny - 1));
                let hy = (ju - jd) as Real * h;
                let r = j * nx..(j + 1) * nx;
                let (fx, fy, fz) = (&mut fx[r.clone()], &mut fy[r.clone()], &mut fz[r]);
                let (m0, mu, md, mf, mb) =
                    (m_row(j, k), m_row(ju, k), m_row(jd, k), m_row(j, ku), m_row(j, kd));
                let force = |gx: Real, i: usize, (wx, wy, wz): (Real, Real, Real)| {
                    let gy = (mu[i] - md[i]) / hy;
                    let gz = (mf[i] - mb[i]) / hz;
                    let s = 1.0 / ((gx * gx + gy * gy + gz * gz).sqrt() + 1e-20);
                    let (nnx, nny, nnz) = (gx * s, gy * s, gz * s);
                    (
                        scale * (nny * wz - nnz * wy),
                        scale * (nnz * wx - nnx * wz),
                        scale * (nnx * wy - nny * wx),
                    )
                };
                // One-sided at the edge columns, central inside (`ir - il = 2`).
                for (i, il, ir) in [(0, 0, 1), (nx - 1, nx - 2, nx - 1)] {
                    let gx = (m0[ir] - m0[il]) / ((ir - il) as Real * h);
                    (fx[i], fy[i], fz[i]) = force(gx, i, (fx[i], fy[i], fz[i]));
                }
                let h2 = 2.0 * h;
                for i in 1..nx - 1 {
                    let gx = (m0[i + 1] - m0[i - 1]) / h2;
                    (fx[i], fy[i], fz[i]) = force(gx, i, (fx[i], fy[i], fz[i]));
                }
            }
        });
        let (fx, fy, fz) = (&*cx, &*cy, &*cz);
        let half_dt = dt * 0.5;
        for_slabs(self.vel.u.as_mut_slice(), (nx + 1) * ny, |k, slab| {
            for (j, row) in slab.chunks_mut(nx + 1).enumerate() {
                let f = &fx[(k * ny + j) * nx..][..nx];
                for (u, pair) in row[1..nx].iter_mut().zip(f.windows(2)) {
                    *u += half_dt * (pair[0] + pair[1]);
                }
            }
        });
        for_slabs(self.vel.v.as_mut_slice(), nx * (ny + 1), |k, slab| {
            for (j, row) in slab.chunks_mut(nx).enumerate().take(ny).skip(1) {
                let (fd, fu) = (&fy[(k * ny + j - 1) * nx..][..nx], &fy[(k * ny + j) * nx..][..nx]);
                for ((v, a), b) in row.iter_mut().zip(fd).zip(fu) {
                    *v += half_dt * (a + b);
                }
            }
        });
        for_slabs(self.vel.w.as_mut_slice(), plane, |k, slab| {
            if k == 0 || k == nz {
                return;
            }
            let (fb, ff) = (&fz[(k - 1) * plane..k * plane], &fz[k * plane..(k + 1) * plane]);
            for ((w, a), b) in slab.iter_mut().zip(fb).zip(ff) {
                *w += half_dt * (a + b);
            }
        });
    }

    /// Zero normal velocity on the faces of the 3D box that are walls and on the faces of
    /// solid cells.
    fn enforce_boundaries_3d(&mut self) {
        let (nx, ny, nz) = (self.shape.nx(), self.shape.ny(), self.shape.nz());
        let b = self.config.boundary;
        let (left, right) = (b.left == Face::Wall, b.right == Face::Wall);
        for_slabs(self.vel.u.as_mut_slice(), (nx + 1) * ny, |_, slab| {
            for row in slab.chunks_mut(nx + 1) {
                if left {
                    row[0] = 0.0;
                }
                if right {
                    row[nx] = 0.0;
                }
            }
        });
        let (bottom, top) = (b.bottom == Face::Wall, b.top == Face::Wall);
        for_slabs(self.vel.v.as_mut_slice(), nx * (ny + 1), |_, slab| {
            if bottom {
                slab[..nx].fill(0.0);
            }
            if top {
                slab[ny * nx..].fill(0.0);
            }
        });
        let w = self.vel.w.as_mut_slice();
        if b.front == Face::Wall {
            w[..nx * ny].fill(0.0);
        }
        if b.back == Face::Wall {
            w[nz * nx * ny..].fill(0.0);
        }
        if self.solid.is_empty() {
            return;
        }
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    if self.is_solid3(i, j, k) {
                        self.vel.u.set3(i, j, k, 0.0);
                        self.vel.u.set3(i + 1, j, k, 0.0);
                        self.vel.v.set3(i, j, k, 0.0);
                        self.vel.v.set3(i, j + 1, k, 0.0);
                        self.vel.w.set3(i, j, k, 0.0);
                        self.vel.w.set3(i, j, k + 1, 0.0);
                    }
                }
            }
        }
    }

    /// Implicit viscosity of a 3D flame: the 2D Jacobi sweeps with six neighbours.
    fn diffuse_3d(&mut self, dt: Real) {
        const SWEEPS: usize = 40;
        let a = self.config.viscosity * dt / (self.shape.h() * self.shape.h());
        let rhs = self.visc_rhs.get_or_insert_with(|| MacGrid::zeros(self.shape));
        rhs.u.copy_from(&self.vel.u);
        rhs.v.copy_from(&self.vel.v);
        rhs.w.copy_from(&self.vel.w);
        let triples = [
            (&mut self.vel.u, &mut self.vel_next.u, &rhs.u),
            (&mut self.vel.v, &mut self.vel_next.v, &rhs.v),
            (&mut self.vel.w, &mut self.vel_next.w, &rhs.w),
        ];
        for (cur, tmp, rhs) in triples {
            let (w, ht, d) = (cur.width(), cur.height(), cur.depth());
            let r = rhs.as_slice();
            for _ in 0..SWEEPS {
                let c = cur.as_slice();
                for_slabs(tmp.as_mut_slice(), w * ht, |k, slab| {
                    let (kb, kf) = (k.saturating_sub(1), (k + 1).min(d - 1));
                    for (j, row) in slab.chunks_mut(w).enumerate() {
                        let (jd, ju) = (j.saturating_sub(1), (j + 1).min(ht - 1));
                        let at = |i: usize, j: usize, k: usize| c[(k * ht + j) * w + i];
                        for (i, o) in row.iter_mut().enumerate() {
                            let (il, ir) = (i.saturating_sub(1), (i + 1).min(w - 1));
                            let nb = at(il, j, k)
                                + at(ir, j, k)
                                + at(i, jd, k)
                                + at(i, ju, k)
                                + at(i, j, kb)
                                + at(i, j, kf);
                            *o = (r[(k * ht + j) * w + i] + a * nb) / (1.0 + 6.0 * a);
                        }
                    }
                });
                std::mem::swap(cur, tmp);
            }
        }
        self.enforce_boundaries();
    }

    /// Largest `|div u|` over the fluid cells of a 3D grid: [`MacGrid::divergence3`]'s
    /// arithmetic, row by row.
    fn max_divergence_3d(&self) -> Real {
        let (nx, ny) = (self.shape.nx(), self.shape.ny());
        let inv_h = self.shape.inv_h();
        let (u, v, w) = (self.vel.u.as_slice(), self.vel.v.as_slice(), self.vel.w.as_slice());
        let solid = &self.solid;
        max_over(self.shape.nz(), self.shape.n_cells(), |k| {
            let mut m: Real = 0.0;
            for j in 0..ny {
                let c = (k * ny + j) * nx;
                let ur = &u[(k * ny + j) * (nx + 1)..][..nx + 1];
                let (v0, v1) = (&v[(k * (ny + 1) + j) * nx..][..nx], &v[(k * (ny + 1) + j + 1) * nx..][..nx]);
                let (w0, w1) = (&w[c..][..nx], &w[c + nx * ny..][..nx]);
                let cells = ur.windows(2).zip(v0.iter().zip(v1)).zip(w0.iter().zip(w1)).enumerate();
                for (i, ((uu, (a, b)), (d, e))) in cells {
                    let div = ((uu[1] - uu[0]) + (b - a) + (e - d)) * inv_h;
                    let fluid = solid.is_empty() || !solid[c + i];
                    let x = if fluid { div.abs() } else { 0.0 };
                    m = if x > m { x } else { m };
                }
            }
            m
        })
    }

    /// `rhs = -h (net outflow of each unknown cell)` of a 3D grid, zero elsewhere
    /// (ghosts included).
    fn build_rhs_3d(&mut self) {
        let (nx, ny, nz) = (self.shape.nx(), self.shape.ny(), self.shape.nz());
        let hf = f64::from(self.shape.h());
        let (u, v, w) = (self.vel.u.as_slice(), self.vel.v.as_slice(), self.vel.w.as_slice());
        let problem = &self.problem;
        let plane = problem.plane();
        let wu = nx + 1;
        // Padded slab `kp` holds the cells of slice `kp - 1`; the ghost slabs and the ghost
        // rows and columns of every slab stay zero.
        for_slabs(&mut self.rhs, plane, |kp, slab| {
            if kp == 0 || kp > nz {
                return;
            }
            let k = kp - 1;
            for j in 0..ny {
                let ur = &u[(k * ny + j) * wu..][..wu];
                let (v0, v1) = (&v[(k * (ny + 1) + j) * nx..][..nx], &v[(k * (ny + 1) + j + 1) * nx..][..nx]);
                let (w0, w1) = (&w[(k * ny + j) * nx..][..nx], &w[((k + 1) * ny + j) * nx..][..nx]);
                let base = problem.index3(0, j, k);
                let row = &mut slab[base - kp * plane..][..nx];
                let faces = ur.windows(2).zip(v0.iter().zip(v1)).zip(w0.iter().zip(w1));
                for (i, (o, ((uu, (vd, vu)), (wb, wf)))) in row.iter_mut().zip(faces).enumerate() {
                    let flux = f64::from(uu[1]) - f64::from(uu[0]) + f64::from(*vu) - f64::from(*vd)
                        + f64::from(*wf)
                        - f64::from(*wb);
                    *o = if problem.is_unknown(base + i) { -hf * flux } else { 0.0 };
                }
            }
        });
    }
}

/// The 3D form of [`subtract_gradient`]: `u -= grad p` on every face between two
/// non-solid cells and on the open faces of the box (the ghost beyond an open face
/// mirrors `-p`, so `dp` there is twice the inside value); a face touching a solid gets 0;
/// wall faces are left alone. Row by row, in loops without solid tests where no solid
/// is set.
fn subtract_gradient_3d(vel: &mut MacGrid, p: &[f64], problem: &PoissonProblem, solid: &[bool]) {
    let shape = *vel.shape();
    let (nx, ny, nz) = (shape.nx(), shape.ny(), shape.nz());
    let b = problem.boundary();
    let inv_h = nx as f64;
    // The pressure and the solid flags of the cells of row `j`, slice `k`.
    let p_row = |j: usize, k: usize| &p[problem.index3(0, j, k)..][..nx];
    let solid_row = |j: usize, k: usize| (!solid.is_empty()).then(|| &solid[(k * ny + j) * nx..][..nx]);
    let step = |q: &mut Real, dp: f64| *q = (f64::from(*q) - dp * inv_h) as Real;
    // A face between cells whose pressures are `below` and `above` (rows of the lower and
    // upper neighbour along the face's axis).
    let between =
        |row: &mut [Real], below: &[f64], above: &[f64], sb: Option<&[bool]>, sa: Option<&[bool]>| match (
            sb, sa,
        ) {
            (None, None) => {
                for ((q, a), bb) in row.iter_mut().zip(above).zip(below) {
                    step(q, a - bb);
                }
            }
            _ => {
                for (i, q) in row.iter_mut().enumerate() {
                    if sb.is_some_and(|s| s[i]) || sa.is_some_and(|s| s[i]) {
                        *q = 0.0;
                    } else {
                        step(q, above[i] - below[i]);
                    }
                }
            }
        };
    // An open face of the box: `dp = sign 2 p` of the cell inside, 0 where it is solid.
    let open_face = |row: &mut [Real], inside: &[f64], s: Option<&[bool]>, sign: f64| {
        for (i, q) in row.iter_mut().enumerate() {
            if s.is_some_and(|s| s[i]) {
                *q = 0.0;
            } else {
                step(q, sign * 2.0 * inside[i]);
            }
        }
    };
    let (open_l, open_r) = (b.left == Face::Open, b.right == Face::Open);
    for_slabs(vel.u.as_mut_slice(), (nx + 1) * ny, |k, slab| {
        for (j, row) in slab.chunks_mut(nx + 1).enumerate() {
            let (pr, sr) = (p_row(j, k), solid_row(j, k));
            match sr {
                None => {
                    for (q, pp) in row[1..nx].iter_mut().zip(pr.windows(2)) {
                        step(q, pp[1] - pp[0]);
                    }
                }
                Some(s) => {
                    for i in 1..nx {
                        if s[i - 1] || s[i] {
                            row[i] = 0.0;
                        } else {
                            step(&mut row[i], pr[i] - pr[i - 1]);
                        }
                    }
                }
            }
            if open_l && !sr.is_some_and(|s| s[0]) {
                step(&mut row[0], 2.0 * pr[0]);
            }
            if open_r && !sr.is_some_and(|s| s[nx - 1]) {
                step(&mut row[nx], -2.0 * pr[nx - 1]);
            }
        }
    });
    let (open_b, open_t) = (b.bottom == Face::Open, b.top == Face::Open);
    for_slabs(vel.v.as_mut_slice(), nx * (ny + 1), |k, slab| {
        for (j, row) in slab.chunks_mut(nx).enumerate() {
            if j == 0 {
                if open_b {
                    open_face(row, p_row(0, k), solid_row(0, k), 1.0);
                }
            } else if j == ny {
                if open_t {
                    open_face(row, p_row(ny - 1, k), solid_row(ny - 1, k), -1.0);
                }
            } else {
                between(row, p_row(j - 1, k), p_row(j, k), solid_row(j - 1, k), solid_row(j, k));
            }
        }
    });
    let (open_f, open_k) = (b.front == Face::Open, b.back == Face::Open);
    for_slabs(vel.w.as_mut_slice(), nx * ny, |k, slab| {
        for (j, row) in slab.chunks_mut(nx).enumerate() {
            if k == 0 {
                if open_f {
                    open_face(row, p_row(j, 0), solid_row(j, 0), 1.0);
                }
            } else if k == nz {
                if open_k {
                    open_face(row, p_row(j, nz - 1), solid_row(j, nz - 1), -1.0);
                }
            } else {
                between(row, p_row(j, k - 1), p_row(j, k), solid_row(j, k - 1), solid_row(j, k));
            }
        }
    });
}

/// `u -= grad p` on every face between two non-solid cells and on the faces of the box
/// that are open; a face touching a solid gets 0. Beyond an open face the ghost mirrors
/// the cell inside (`-p`), so the pressure is zero exactly on that face (as in the
/// operator); a wall face is left alone (its velocity is zero).
fn subtract_gradient(vel: &mut MacGrid, p: &[f64], problem: &PoissonProblem, solid: &[bool]) {
    let (nx, ny) = (problem.nx(), problem.ny());
    let s = problem.stride();
    let b = problem.boundary();
    let is_solid = |i: usize, j: usize| !solid.is_empty() && solid[j * nx + i];
    let inv_h = nx as f64;
    let (open_l, open_r) = (b.left == Face::Open, b.right == Face::Open);
    let (open_b, open_t) = (b.bottom == Face::Open, b.top == Face::Open);
    field_rows(&mut vel.u, |j, row| {
        let at = |i: usize| p[(j + 1) * s + i + 1];
        for (i, u) in row.iter_mut().enumerate().take(nx).skip(1) {
            *u = if is_solid(i - 1, j) || is_solid(i, j) {
                0.0
            } else {
                let dp = at(i) - at(i - 1);
                (f64::from(*u) - dp * inv_h) as Real
            };
        }
        if open_l && !is_solid(0, j) {
            row[0] = (f64::from(row[0]) - 2.0 * at(0) * inv_h) as Real;
        }
        if open_r && !is_solid(nx - 1, j) {
            row[nx] = (f64::from(row[nx]) + 2.0 * at(nx - 1) * inv_h) as Real;
        }
    });
    field_rows(&mut vel.v, |j, row| {
        if (j == 0 && !open_b) || (j == ny && !open_t) {
            return;
        }
        for (i, v) in row.iter_mut().enumerate() {
            let below_solid = j > 0 && is_solid(i, j - 1);
            let above_solid = j < ny && is_solid(i, j);
            *v = if below_solid || above_solid {
                0.0
            } else {
                // Beyond an open bottom or top face the ghost mirrors the cell inside.
                let above = if j < ny { p[(j + 1) * s + i + 1] } else { -p[j * s + i + 1] };
                let below = if j > 0 { p[j * s + i + 1] } else { -p[(j + 1) * s + i + 1] };
                let dp = above - below;
                (f64::from(*v) - dp * inv_h) as Real
            };
        }
    });
}
