//! The flame simulation: one Stable Fluids step and its statistics.

use ff_grid::{Field, GridShape, Lattice, MacGrid, Real, Vector};

use crate::advect::{field_rows, field_rows2, maccormack, semi_lagrangian, semi_lagrangian_with};
use crate::config::{Advection, Face, FluidConfig, SolverKind};
use crate::poisson::{Jacobi, Mgpcg, PoissonProblem, PressureSolver};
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
    /// Substeps the step was split into (1 when the CFL limit held).
    pub substeps: usize,
}

/// Smooth seeded noise for the inlet flicker: a sum of travelling sine modes.
#[derive(Debug, Clone)]
struct Flicker {
    /// (wavenumber, angular frequency, phase) per mode.
    modes: Vec<(Real, Real, Real)>,
}

impl Flicker {
    fn new(seed: u64, salt: u64) -> Self {
        let mut rng = ff_grid::seed::SplitMix64::new(seed ^ salt.wrapping_mul(ff_grid::seed::GAMMA));
        let mut next = || rng.next_unit();
        let modes = (0..6)
            .map(|k| {
                let wavenumber = std::f32::consts::TAU * (4.0 + 10.0 * k as Real + 8.0 * next());
                let freq = std::f32::consts::TAU * (0.4 + 1.6 * next());
                (wavenumber, freq, std::f32::consts::TAU * next())
            })
            .collect();
        Self { modes }
    }

    /// Roughly unit-RMS noise at position `x`, time `t`.
    fn at(&self, x: Real, t: Real) -> Real {
        let s: Real = self.modes.iter().map(|&(k, w, ph)| (k * x + w * t + ph).sin()).sum();
        s * (2.0 / self.modes.len() as Real).sqrt()
    }
}

/// Forward and backward intermediates of MacCormack advection for `u`, `v` and `T`.
#[derive(Debug, Clone)]
struct MacCormackScratch {
    u: (Field, Field),
    v: (Field, Field),
    t: (Field, Field),
}

/// A 2D Stable Fluids flame: velocity on a MAC grid, temperature at cell centres.
///
/// One [`step`](FluidSim::step) is: sources, forces (Boussinesq buoyancy, an optional
/// steady wind ([`FluidSim::set_wind`]), vorticity confinement), advection of `u`, `v`,
/// `T`, cooling, optional implicit viscosity, projection. Each face of the box is a wall
/// or open ([`FluidConfig::boundary`]; by default walls left, right and bottom and an
/// open top); optional solid cells.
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
    vort: Field,
    conf_x: Field,
    conf_y: Field,
    solid: Vec<bool>,
    problem: PoissonProblem,
    solver: Box<dyn PressureSolver>,
    pressure: Vec<f64>,
    correction: Vec<f64>,
    rhs: Vec<f64>,
    flicker: Vec<(Flicker, Flicker)>,
    /// A steady wind the gas relaxes toward: its velocity and rate (per second).
    wind: Option<(Vector, Real)>,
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
        let shape = GridShape::new(config.nx, config.ny)
            .map_err(|e| FluidError::Invalid(vec![Problem::new("nx, ny", e.to_string())]))?;
        let solver: Box<dyn PressureSolver> = match config.solver {
            SolverKind::Mgpcg => Box::new(Mgpcg::new()),
            SolverKind::Jacobi => Box::new(Jacobi::new()),
        };
        let problem = PoissonProblem::new(shape.nx(), shape.ny(), &[], config.boundary);
        let centre = |v: Real| Field::filled(shape, Lattice::Centre, v);
        let pair = |l: Lattice| (Field::zeros(shape, l), Field::zeros(shape, l));
        let aux = (config.advection == Advection::MacCormack).then(|| {
            Box::new(MacCormackScratch {
                u: pair(Lattice::FaceX),
                v: pair(Lattice::FaceY),
                t: pair(Lattice::Centre),
            })
        });
        let visc_rhs = (config.viscosity > 0.0).then(|| MacGrid::zeros(shape));
        let flicker = (0..config.sources.len() as u64)
            .map(|k| (Flicker::new(seed, 2 * k), Flicker::new(seed, 2 * k + 1)))
            .collect();
        Ok(Self {
            shape,
            vel: MacGrid::zeros(shape),
            vel_next: MacGrid::zeros(shape),
            temp: centre(config.ambient_temperature),
            temp_next: centre(config.ambient_temperature),
            aux,
            visc_rhs,
            vort: centre(0.0),
            conf_x: centre(0.0),
            conf_y: centre(0.0),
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
    pub fn set_wind(&mut self, wind: Option<Vector>, strength: Real) {
        self.wind = wind
            .filter(|w| w.is_finite() && w.length() > 0.0)
            .filter(|_| strength.is_finite() && strength > 0.0)
            .map(|w| (w, strength));
    }

    /// The wind the gas relaxes toward and its rate, if any ([`FluidSim::set_wind`]).
    #[must_use]
    pub fn wind(&self) -> Option<(Vector, Real)> {
        self.wind
    }

    /// Replaces the pressure solver (e.g. a user implementation of [`PressureSolver`]).
    pub fn set_solver(&mut self, solver: Box<dyn PressureSolver>) {
        self.solver = solver;
    }

    /// Marks cells solid where `solid[j * nx + i]` (an empty slice clears all solids).
    /// Solid cells hold zero velocity on their faces.
    pub fn set_solid_mask(&mut self, solid: &[bool]) -> Result<(), FluidError> {
        if !solid.is_empty() && solid.len() != self.shape.n_cells() {
            return Err(FluidError::BadLength {
                what: "solid mask",
                expected: self.shape.n_cells(),
                got: solid.len(),
            });
        }
        self.solid = solid.to_vec();
        self.problem =
            PoissonProblem::new(self.shape.nx(), self.shape.ny(), &self.solid, self.config.boundary);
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

    /// Velocity field.
    #[must_use]
    pub fn velocity(&self) -> &MacGrid {
        &self.vel
    }

    /// Mutable velocity (to set an initial state; call [`FluidSim::project`] after to make
    /// it divergence-free).
    pub fn velocity_mut(&mut self) -> &mut MacGrid {
        &mut self.vel
    }

    /// Temperature at cell centres.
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
        self.vel.max_abs() * self.config.dt / self.shape.h()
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
        let substeps = wanted.clamp(1, self.config.max_substeps);
        let dt = self.config.dt / substeps as Real;
        let mut stats = StepStats { max_cfl: cfl, substeps, converged: true, ..StepStats::default() };
        for _ in 0..substeps {
            self.apply_sources(dt);
            self.apply_buoyancy(dt);
            self.apply_wind(dt);
            self.apply_vorticity_confinement(dt);
            self.enforce_boundaries();
            self.advect_and_cool(dt);
            if self.config.viscosity > 0.0 {
                self.diffuse(dt);
            }
            let solve = self.project();
            stats.pressure_iterations += solve.iterations;
            stats.residual = solve.relative_residual;
            stats.converged &= solve.converged;
            self.time += f64::from(dt);
        }
        stats.max_divergence = self.max_divergence();
        self.steps += 1;
        stats
    }

    /// Largest `|div u|` over fluid cells.
    #[must_use]
    pub fn max_divergence(&self) -> Real {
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
        for (src, (fx, fy)) in self.config.sources.iter().zip(&self.flicker) {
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
        // Cell-centred velocity components, in the force fields (overwritten below).
        let (u, v) = (self.vel.u.as_slice(), self.vel.v.as_slice());
        field_rows2(&mut self.conf_x, &mut self.conf_y, |j, uc, vc| {
            let (ur, v0, v1) =
                (&u[j * wu..(j + 1) * wu], &v[j * nx..(j + 1) * nx], &v[(j + 1) * nx..(j + 2) * nx]);
            for (i, (a, b)) in uc.iter_mut().zip(vc.iter_mut()).enumerate() {
                *a = 0.5 * (ur[i] + ur[i + 1]);
                *b = 0.5 * (v0[i] + v1[i]);
            }
        });
        let inv2h = 0.5 / h;
        let (uc, vc) = (self.conf_x.as_slice(), self.conf_y.as_slice());
        field_rows(&mut self.vort, |j, row| {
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
        let vort = self.vort.as_slice();
        let scale = eps * h;
        field_rows2(&mut self.conf_x, &mut self.conf_y, |j, fx, fy| {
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
        let (fx, fy) = (self.conf_x.as_slice(), self.conf_y.as_slice());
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

    /// Advects `u`, `v` and `T`, then cools `T` (exactly, `exp(-k dt)`); the semi-Lagrangian
    /// scheme cools each advected value as it is written.
    fn advect_and_cool(&mut self, dt: Real) {
        let amb = self.config.ambient_temperature;
        let decay = (-self.config.cooling * dt).exp();
        let cool = move |t: Real| amb + (t - amb) * decay;
        let vel = &self.vel;
        let next = &mut self.vel_next;
        match self.aux.as_deref_mut() {
            Some(MacCormackScratch { u, v, t }) => {
                maccormack(vel, &vel.u, &mut next.u, &mut u.0, &mut u.1, dt);
                maccormack(vel, &vel.v, &mut next.v, &mut v.0, &mut v.1, dt);
                maccormack(vel, &self.temp, &mut self.temp_next, &mut t.0, &mut t.1, dt);
                for t in self.temp_next.as_mut_slice() {
                    *t = cool(*t);
                }
            }
            None => {
                semi_lagrangian(vel, &vel.u, &mut next.u, dt);
                semi_lagrangian(vel, &vel.v, &mut next.v, dt);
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
        const REFINEMENTS: usize = 2;
        self.enforce_boundaries();
        // Below this the projected field is zero to f32 working precision.
        let floor = Real::EPSILON * self.vel.max_abs();
        self.build_rhs();
        let mut stats = self.solver.solve(
            &self.problem,
            &self.rhs,
            &mut self.pressure,
            self.config.tolerance,
            self.config.max_iterations,
        );
        subtract_gradient(&mut self.vel, &self.pressure, &self.problem, &self.solid);
        for _ in 0..REFINEMENTS {
            let h = f64::from(self.shape.h());
            let limit = 10.0 * self.config.tolerance * f64::from(self.vel.max_abs().max(floor));
            if f64::from(self.max_divergence()) * h <= limit {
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
            subtract_gradient(&mut self.vel, &correction, &self.problem, &self.solid);
            for (p, c) in self.pressure.iter_mut().zip(&correction) {
                *p += c;
            }
            self.correction = correction;
            stats.iterations += more.iterations;
            stats.relative_residual = more.relative_residual;
            stats.converged &= more.converged;
        }
        stats
    }

    /// `rhs = -h (net outflow of each unknown cell)`, zero elsewhere.
    fn build_rhs(&mut self) {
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
