//! The simulation step: flame, emission, forces, chaos, integration, culling.

use std::time::{Duration, Instant};

use ff_chaos::{ChaosError, ChaosSparks, ChaoticAdvection};
use ff_emit::{EmitError, EmitStats, Emitter, Spawn};
use ff_fluid::{FluidError, FluidSim, StepStats};
use ff_forces::{
    Airflow, BuiltinPass, Buoyancy, Drag, FluidView, ForceSet, Gathered, Lift, MassModel, NewSpark,
    ReorderScratch, SparkForce, SparkKind, SparkSet, SparkVorticity, VaryingBuoyancy, Wind,
};
use ff_grid::par::{CHUNK, for_each_chunk, map_chunks};
use ff_grid::{D2, Dim, Problem, Real, StepContext};

use crate::metrics::{
    COOL_SPREAD_TEMPERATURE, CoolTiles, REVERSAL_DEADBAND, RunMetrics, SpreadBins, StepMetrics,
};
use crate::scene::{Method, Scene};

/// Sparks are re-sorted by grid cell every this many steps, so that sparks near each other
/// in space are near each other in memory (the gather, the forces and the neighbour search
/// then read the grid and each other's columns mostly from cache). Newborn sparks are
/// appended at the end between sorts.
pub const SORT_EVERY: u64 = 8;

/// Errors of building a [`Simulation`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The scene has problems; every one is listed.
    #[error("invalid scene: {}", ff_grid::problem::join(.0))]
    InvalidScene(Vec<Problem>),
    /// The flame could not be built.
    #[error(transparent)]
    Fluid(#[from] FluidError),
    /// The emitter could not be built.
    #[error(transparent)]
    Emit(#[from] EmitError),
    /// The chaos solver could not be built.
    #[error(transparent)]
    Chaos(#[from] ChaosError),
    /// The scene's grid is of the other dimension than the simulation's type
    /// (`fluid.nz` set for a `Simulation<D2>`, or absent for a `Simulation<D3>`).
    #[error("fluid.nz: the scene is {scene}D, the simulation {sim}D (set `fluid.nz` for a 3D scene)")]
    Dimension {
        /// The scene's dimension.
        scene: usize,
        /// The simulation's dimension.
        sim: usize,
    },
}

/// The simulation blew up: a field stopped being finite.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("simulation diverged at step {step}: the {field} field is no longer finite")]
pub struct Diverged {
    /// The step (0-based) that produced the non-finite value.
    pub step: u64,
    /// Which field: `velocity` or `temperature`.
    pub field: &'static str,
}

/// Sparks removed in one step, by reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Removed {
    /// Position outside the domain.
    pub left_domain: u64,
    /// Older than `sparks.max_age`.
    pub too_old: u64,
    /// Cooler than `sparks.glow_threshold`.
    pub cooled: u64,
    /// A non-finite position, velocity or state (never drawn, never exported).
    pub non_finite: u64,
}

impl Removed {
    /// All removals.
    #[must_use]
    pub fn total(&self) -> u64 {
        self.left_domain + self.too_old + self.cooled + self.non_finite
    }

    fn add(&mut self, o: &Removed) {
        self.left_domain += o.left_domain;
        self.too_old += o.too_old;
        self.cooled += o.cooled;
        self.non_finite += o.non_finite;
    }
}

/// Wall-clock seconds per phase of one step (not part of any deterministic output).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PhaseTimes {
    /// The flame step.
    pub fluid: f64,
    /// Emission.
    pub emission: f64,
    /// Sorting the sparks by cell (every [`SORT_EVERY`] steps).
    pub sort: f64,
    /// The gather of the flame at the sparks.
    pub gather: f64,
    /// The shared neighbour search.
    pub neighbours: f64,
    /// All forces' `update_state` and `add_accelerations` (the force-by-force path).
    pub forces: f64,
    /// The fused pass of a force set of built-in laws only: the gather, every law, `v +=
    /// dt a`, chaos, the speed limit, the motion and the cull test in one pass over the
    /// sparks. Zero on the force-by-force path (a user force in the set), where
    /// `gather`, `forces`, `chaos`, `integrate` and `cull` time those parts instead; on
    /// the fused path they are zero but for `cull` (the compaction and the metrics).
    pub fused: f64,
    /// Chaotic advection.
    pub chaos: f64,
    /// Velocity and position integration.
    pub integrate: f64,
    /// Culling and metrics.
    pub cull: f64,
}

impl PhaseTimes {
    /// Sum of the phases (every field, as [`PhaseTimes::accumulate`] adds them).
    #[must_use]
    pub fn total(&self) -> f64 {
        self.fluid
            + self.emission
            + self.sort
            + self.gather
            + self.neighbours
            + self.forces
            + self.fused
            + self.chaos
            + self.integrate
            + self.cull
    }

    /// Adds another step's times.
    pub fn accumulate(&mut self, o: &PhaseTimes) {
        self.fluid += o.fluid;
        self.emission += o.emission;
        self.sort += o.sort;
        self.gather += o.gather;
        self.neighbours += o.neighbours;
        self.forces += o.forces;
        self.fused += o.fused;
        self.chaos += o.chaos;
        self.integrate += o.integrate;
        self.cull += o.cull;
    }
}

/// What one [`Simulation::step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StepReport {
    /// The step index (0-based).
    pub step: u64,
    /// Simulated time after the step, seconds.
    pub time: f64,
    /// The flame step's statistics.
    pub fluid: StepStats,
    /// Emission statistics.
    pub emission: EmitStats,
    /// Live sparks after the step.
    pub live: usize,
    /// Sparks removed this step, by reason.
    pub removed: Removed,
    /// Paper-claim metrics of this step.
    pub metrics: StepMetrics,
    /// Wall-clock time per phase.
    pub times: PhaseTimes,
}

/// Builds a [`Simulation`]: the scene's preset forces plus any user forces.
pub struct SimulationBuilder<D: Dim = D2> {
    scene: Scene,
    extra: Vec<Box<dyn SparkForce<D>>>,
    emission: bool,
}

impl<D: Dim> SimulationBuilder<D> {
    /// Adds a user force after the preset's forces.
    #[must_use]
    pub fn force(mut self, force: impl SparkForce<D> + 'static) -> Self {
        self.extra.push(Box::new(force));
        self
    }

    /// Adds a boxed user force.
    #[must_use]
    pub fn boxed_force(mut self, force: Box<dyn SparkForce<D>>) -> Self {
        self.extra.push(force);
        self
    }

    /// Turns emission on (default) or off (for sparks placed by hand with
    /// [`Simulation::spawn`]).
    #[must_use]
    pub fn emission(mut self, on: bool) -> Self {
        self.emission = on;
        self
    }

    /// Validates the scene and builds the simulation.
    pub fn build(self) -> Result<Simulation<D>, SimError> {
        let scene = self.scene;
        scene.validate().map_err(SimError::InvalidScene)?;
        if scene.dim() != D::DIM {
            return Err(SimError::Dimension { scene: scene.dim(), sim: D::DIM });
        }
        let mut fluid = FluidSim::new(scene.fluid.clone(), scene.seed)?;
        if let Some(w) = scene.wind.filter(Wind::is_active) {
            fluid.set_wind(w.direction::<ff_grid::Vector3>().map(|(dir, along)| dir * along), w.strength);
        }
        let emitter = Emitter::new(*fluid.shape(), scene.emission)?;
        let mut forces = preset_forces(&scene);
        for f in self.extra {
            forces.push(f);
        }
        forces.validate().map_err(SimError::InvalidScene)?;
        let mut sparks = SparkSet::new();
        forces.prepare(&mut sparks);
        if scene.sparks.mass_density > 0.0 {
            forces.set_mass_model(MassModel::Physical { density: scene.sparks.mass_density });
        }
        let chaos = match scene.method {
            Method::Paper => Some(ChaoticAdvection::new(scene.chaos)?),
            Method::Kim2017 => None,
        };
        Ok(Simulation {
            ctx: StepContext::new(*fluid.shape(), scene.fluid.dt, scene.seed),
            fluid,
            emitter,
            forces,
            chaos,
            sparks,
            emission: self.emission,
            spawns: Vec::new(),
            keep: Vec::new(),
            removed_parts: Vec::new(),
            dispersed: Vec::new(),
            v_old: Vec::new(),
            partials: Vec::new(),
            fused_parts: Vec::new(),
            next_pos: Vec::new(),
            next_vel: Vec::new(),
            bins: SpreadBins::default(),
            cool_tiles: CoolTiles::default(),
            order: Vec::new(),
            cell_starts: Vec::new(),
            reorder: ReorderScratch::new(),
            step: 0,
            removed_total: Removed::default(),
            emitted_total: 0,
            run_metrics: RunMetrics::default(),
            scene,
        })
    }
}

/// The force list of a scene's method (docs/model.md, "Two methods, one engine").
#[must_use]
pub fn preset_forces<D: Dim>(scene: &Scene) -> ForceSet<D> {
    let f = &scene.forces;
    let set = ForceSet::new().with(Airflow { ..f.airflow }).with(Drag { ..f.drag }).with(Lift { ..f.lift });
    let set = match scene.method {
        Method::Paper => {
            set.with(VaryingBuoyancy { ..f.varying_buoyancy }).with(SparkVorticity { ..f.vorticity })
        }
        Method::Kim2017 => set.with(Buoyancy { ..f.buoyancy }),
    };
    let set = match scene.wind.filter(Wind::is_active) {
        Some(w) => set.with(w),
        None => set,
    };
    match f.ember_cooling {
        Some(e) => set.with(e),
        None => set,
    }
}

/// Flame, emitter, forces and chaos composed into one step (the order of docs/model.md):
///
/// 1. the flame advances one `dt` (Stable Fluids);
/// 2. the emitter spawns sparks where eq. 9 holds (bounded by its probability, budget
///    and cap);
/// 3. every force adds its acceleration (one batch call per force) and `v += dt a`;
/// 4. under `paper`, the chaos term `s_i` (eq. 13) is computed from the updated `v` and
///    added to it; a spark whose `|s_i|` exceeds its pre-chaos speed becomes *dispersed*
///    (Fig. 4) and stays so;
/// 5. the speed limit clamps `|v|`; explicit Euler `x += dt v`; age grows;
/// 6. sparks that left the domain, grew too old, cooled below the glow threshold or hold
///    a non-finite value are removed and counted by reason.
///
/// When every force is a built-in law ([`ForceSet::builtin_laws`]; both presets), steps
/// 3 to 6 but the compaction run as one fused pass over the sparks after the neighbour
/// search ([`PhaseTimes::fused`]), with exactly the bits of the pass-by-pass form that
/// a set with a user force runs.
pub struct Simulation<D: Dim = D2> {
    scene: Scene,
    /// Grid, `dt` and seed, fixed for the simulation's life; each step hands
    /// `ctx.at(step)` to the emitter, the forces and the chaos solver.
    ctx: StepContext,
    fluid: FluidSim,
    emitter: Emitter,
    forces: ForceSet<D>,
    chaos: Option<ChaoticAdvection>,
    sparks: SparkSet<D>,
    emission: bool,
    spawns: Vec<Spawn<D>>,
    keep: Vec<bool>,
    removed_parts: Vec<Removed>,
    dispersed: Vec<bool>,
    v_old: Vec<D>,
    partials: Vec<(u64, f64)>,
    fused_parts: Vec<FusedPart>,
    /// The fused pass's new positions and velocities (swapped with the sparks' columns).
    next_pos: Vec<D>,
    next_vel: Vec<D>,
    bins: SpreadBins,
    cool_tiles: CoolTiles,
    order: Vec<u32>,
    cell_starts: Vec<u32>,
    reorder: ReorderScratch<D>,
    step: u64,
    removed_total: Removed,
    emitted_total: u64,
    run_metrics: RunMetrics,
}

impl<D: Dim> std::fmt::Debug for Simulation<D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Simulation")
            .field("dim", &D::NAME)
            .field("method", &self.scene.method)
            .field("step", &self.step)
            .field("live", &self.sparks.len())
            .finish_non_exhaustive()
    }
}

/// A 2D simulation (the paper's setting).
pub type Simulation2 = Simulation<ff_grid::D2>;

/// A 3D simulation (`fluid.nz` set in the scene).
pub type Simulation3 = Simulation<ff_grid::D3>;

impl Simulation {
    /// A builder for `scene`: the scene's preset forces ([`preset_forces`]), then any user
    /// forces ([`SimulationBuilder::force`]); [`SimulationBuilder::build`] validates the
    /// scene and every force.
    ///
    /// # Examples
    ///
    /// One spark placed by hand, pushed sideways by a user force under the `kim2017`
    /// preset (no chaos term, so the push is all that moves it across the still air):
    ///
    /// ```
    /// use ff_forces::ForceContext;
    /// use ff_sim::{Method, Scene, Simulation, SparkForce, Vector};
    ///
    /// struct Push;
    ///
    /// impl SparkForce for Push {
    ///     fn add_accelerations(&self, _ctx: &ForceContext<'_>, accel: &mut [Vector]) {
    ///         for a in accel.iter_mut() {
    ///             a.x += 1.0;
    ///         }
    ///     }
    /// }
    ///
    /// let mut scene = Scene { method: Method::Kim2017, ..Scene::default() };
    /// (scene.fluid.nx, scene.fluid.ny) = (32, 32);
    /// let mut sim = Simulation::builder(scene).force(Push).emission(false).build()?;
    /// let names: Vec<&str> = sim.forces().forces().iter().map(|f| f.name()).collect();
    /// assert_eq!(names, ["Airflow", "Drag", "Lift", "Buoyancy", "Push"]);
    ///
    /// let id = sim.spawn(Vector::new(0.2, 0.5), Vector::ZERO, 0.004);
    /// for _ in 0..3 {
    ///     sim.step()?;
    /// }
    /// assert_eq!((sim.sparks().ids(), sim.emitted_total()), (&[id][..], 0));
    /// assert!(sim.sparks().positions()[0].x > 0.2 + 0.01);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[must_use]
    pub fn builder(scene: Scene) -> SimulationBuilder {
        Self::builder_for(scene)
    }

    /// A 2D simulation of `scene` with its preset forces (for either dimension:
    /// [`Simulation::from_scene`]).
    pub fn new(scene: Scene) -> Result<Self, SimError> {
        Self::builder(scene).build()
    }
}

impl<D: Dim> Simulation<D> {
    /// A builder for `scene` in dimension `D`, as [`Simulation::builder`] is for 2D:
    /// `Simulation::<D3>::builder_for(scene)` (the scene must set `fluid.nz`).
    #[must_use]
    pub fn builder_for(scene: Scene) -> SimulationBuilder<D> {
        SimulationBuilder { scene, extra: Vec::new(), emission: true }
    }

    /// A simulation of `scene` in dimension `D` with its preset forces:
    /// `Simulation3::from_scene(scene)` for a 3D scene ([`SimError::Dimension`] when the
    /// scene is of the other dimension).
    pub fn from_scene(scene: Scene) -> Result<Self, SimError> {
        Self::builder_for(scene).build()
    }

    /// The (validated) scene.
    #[must_use]
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The flame.
    #[must_use]
    pub fn fluid(&self) -> &FluidSim {
        &self.fluid
    }

    /// The live sparks.
    #[must_use]
    pub fn sparks(&self) -> &SparkSet<D> {
        &self.sparks
    }

    /// The forces, in the order they run.
    #[must_use]
    pub fn forces(&self) -> &ForceSet<D> {
        &self.forces
    }

    /// The emitter (its id counter and energy memory).
    #[must_use]
    pub fn emitter(&self) -> &Emitter {
        &self.emitter
    }

    /// Steps taken.
    #[must_use]
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// Sparks removed so far, by reason.
    #[must_use]
    pub fn removed_total(&self) -> Removed {
        self.removed_total
    }

    /// Sparks emitted so far (not counting [`Simulation::spawn`]).
    #[must_use]
    pub fn emitted_total(&self) -> u64 {
        self.emitted_total
    }

    /// The paper-claim metrics accumulated over the run.
    #[must_use]
    pub fn run_metrics(&self) -> &RunMetrics {
        &self.run_metrics
    }

    /// Restores the flame and the emitter (for [`Simulation::restore_checkpoint`]).
    #[cfg(feature = "serde")]
    #[expect(
        clippy::too_many_arguments,
        reason = "one argument per piece of restored state, in checkpoint order"
    )]
    pub(crate) fn restore_parts(
        &mut self,
        velocity: ff_grid::MacGrid,
        temperature: ff_grid::Field,
        pressure: Vec<f64>,
        time: f64,
        fluid_steps: u64,
        energy: Option<ff_grid::Field>,
        next_id: u64,
    ) -> Result<(), String> {
        self.fluid.restore(velocity, temperature, pressure, time, fluid_steps).map_err(|e| e.to_string())?;
        self.emitter.restore_state(energy, next_id).map_err(|e| e.to_string())
    }

    /// Restores the counters and the sparks (for [`Simulation::restore_checkpoint`]).
    #[cfg(feature = "serde")]
    pub(crate) fn restore_counters(
        &mut self,
        step: u64,
        emitted: u64,
        removed: Removed,
        metrics: RunMetrics,
        sparks: SparkSet<D>,
    ) {
        self.step = step;
        self.emitted_total = emitted;
        self.removed_total = removed;
        self.run_metrics = metrics;
        self.sparks = sparks;
    }

    /// Replaces the live sparks (e.g. a restored checkpoint, or a benchmark's fixed set),
    /// returning the previous ones. Ids must be unique and below
    /// [`Emitter::next_id`](ff_emit::Emitter::next_id) for new ids to stay unique.
    pub fn replace_sparks(&mut self, sparks: SparkSet<D>) -> SparkSet<D> {
        std::mem::replace(&mut self.sparks, sparks)
    }

    /// Places one spark by hand (e.g. the traced spark of Fig. 2); returns its id.
    pub fn spawn(&mut self, position: D, velocity: D, radius: Real) -> u64 {
        let id = self.emitter.allocate_id();
        self.sparks.push(NewSpark { id, position, velocity, radius, eta: self.scene.emission.eta_init });
        id
    }

    /// Advances one step of `fluid.dt`: the flame, then the sparks.
    ///
    /// Runs on a worker of the current rayon pool ([`ff_grid::par::in_pool`]): a caller
    /// outside the pool hands the step over once, not each of its parallel passes.
    pub fn step(&mut self) -> Result<StepReport, Diverged> {
        ff_grid::par::in_pool(|| self.step_in_pool())
    }

    fn step_in_pool(&mut self) -> Result<StepReport, Diverged> {
        let step = self.step;
        let t0 = Instant::now();
        let fluid_stats = self.fluid.step();
        let vel = self.fluid.velocity();
        // Every face, not a maximum: `max` skips NaN, so a NaN face would pass a test of
        // the largest magnitude.
        let finite = |f: &ff_grid::Field| f.as_slice().iter().all(|x| x.is_finite());
        if !(fluid_stats.max_divergence.is_finite() && finite(&vel.u) && finite(&vel.v) && finite(&vel.w)) {
            return Err(Diverged { step, field: "velocity" });
        }
        if !self.fluid.temperature().as_slice().iter().all(|t| t.is_finite()) {
            return Err(Diverged { step, field: "temperature" });
        }
        let fluid_time = secs(t0.elapsed());
        let mut report = self.advance_sparks_in_pool();
        report.fluid = fluid_stats;
        report.times.fluid = fluid_time;
        Ok(report)
    }

    /// Runs the spark phases of a step (emission, forces, chaos, integration, culling)
    /// over the current flame without advancing it. [`Simulation::step`] is the flame's
    /// step followed by this; on its own it serves frozen-flame studies and benchmarks.
    /// Runs on a worker of the current rayon pool, as [`Simulation::step`] does.
    pub fn advance_sparks(&mut self) -> StepReport {
        ff_grid::par::in_pool(|| self.advance_sparks_in_pool())
    }

    fn advance_sparks_in_pool(&mut self) -> StepReport {
        let step = self.step;
        let ctx = self.ctx.at(step);
        let mut times = PhaseTimes::default();
        if step.is_multiple_of(SORT_EVERY) {
            let t0 = Instant::now();
            self.sort_sparks();
            times.sort = secs(t0.elapsed());
        }
        let vel = self.fluid.velocity();
        let temp = self.fluid.temperature();

        let t0 = Instant::now();
        self.spawns.clear();
        let emission = if self.emission {
            self.emitter.emit(&ctx, vel, temp, self.sparks.len(), &mut self.spawns)
        } else {
            EmitStats::default()
        };
        for s in &self.spawns {
            self.sparks.push(NewSpark {
                id: s.id,
                position: s.position,
                velocity: s.velocity,
                radius: s.radius,
                eta: s.eta,
            });
        }
        self.emitted_total += emission.emitted as u64;
        times.emission = secs(t0.elapsed());

        let (reversals, rise, removed, cull_start) = if self.forces.builtin_laws().is_some() {
            self.fused_step(&ctx, &mut times)
        } else {
            self.step_by_force(&ctx, &mut times)
        };

        let metrics = self.measure(reversals, rise);
        times.cull = secs(cull_start.elapsed());

        self.step += 1;
        self.removed_total.add(&removed);
        StepReport {
            step,
            time: self.fluid.time(),
            fluid: StepStats::default(),
            emission,
            live: self.sparks.len(),
            removed,
            metrics,
            times,
        }
    }

    /// The force-by-force step ([`ForceSet::compute`]: the gather, the neighbours, one
    /// batch call per force), then `v += dt a`, the chaos term over all sparks, the speed
    /// limit and the motion, and the cull: the path of any force set with a user force.
    fn step_by_force(&mut self, ctx: &StepContext, times: &mut PhaseTimes) -> (u64, f64, Removed, Instant) {
        let dt = self.scene.fluid.dt;
        let (velocity, temperature) = (self.fluid.velocity(), self.fluid.temperature());
        let fluid_view = FluidView { velocity, temperature, t_max: self.scene.sparks.t_max };
        self.forces.compute(ctx, fluid_view, &mut self.sparks);
        let ft = self.forces.timings();
        times.gather = secs(ft.gather);
        times.neighbours = secs(ft.neighbours);
        times.forces = secs(ft.total.saturating_sub(ft.gather + ft.neighbours));

        let n = self.sparks.len();
        let accel = self.forces.accelerations();
        self.v_old.clear();
        self.v_old.extend_from_slice(self.sparks.velocities());
        let t0 = Instant::now();
        {
            let cols = self.sparks.columns_mut();
            for_each_chunk((cols.velocity, accel), |_, (vel, accel)| {
                for (v, a) in vel.iter_mut().zip(accel) {
                    *v += *a * dt;
                }
            });
        }
        let integrate_a = t0.elapsed();

        let t0 = Instant::now();
        if let Some(chaos) = &self.chaos {
            self.dispersed.clear();
            self.dispersed.resize(n, false);
            let cols = self.sparks.columns_mut();
            chaos.apply(
                ctx,
                ChaosSparks {
                    ids: cols.ids,
                    temperature: cols.temperature,
                    accel,
                    velocity: cols.velocity,
                    dispersed: &mut self.dispersed,
                },
            );
            for (k, &d) in cols.kind.iter_mut().zip(&self.dispersed) {
                if d {
                    *k = SparkKind::Dispersed;
                }
            }
        }
        times.chaos = secs(t0.elapsed());

        let t0 = Instant::now();
        let limit = self.scene.sparks.speed_limit;
        let cols = self.sparks.columns_mut();
        let v_old = &self.v_old;
        map_chunks(
            (cols.position, cols.velocity, cols.age, &v_old[..]),
            &mut self.partials,
            |_, (pos, vel, age, old)| {
                let (mut rev, mut rise) = (0u64, 0.0f64);
                for (((p, v), a), o) in pos.iter_mut().zip(vel.iter_mut()).zip(age.iter_mut()).zip(old) {
                    let (flip, dy) = finish_spark(p, v, a, *o, dt, limit);
                    rev += u64::from(flip);
                    rise += dy;
                }
                (rev, rise)
            },
        );
        let (reversals, rise) = self.partials.iter().fold((0u64, 0.0f64), |(r, s), &(a, b)| (r + a, s + b));
        times.integrate = secs(integrate_a + t0.elapsed());

        let t0 = Instant::now();
        let removed = self.cull();
        (reversals, rise, removed, t0)
    }

    /// The fused pass of a force set of built-in laws only: the neighbour search, then
    /// one parallel pass over the sparks that gathers the flame, runs every law's state
    /// update and acceleration ([`BuiltinPass`]), integrates `v += dt a`, adds the chaos
    /// term, clamps the speed, moves the spark and tests it for culling, reading the
    /// columns as they were at the start of the step and writing the new positions and
    /// velocities into other buffers. The same bits as the force-by-force path
    /// ([`Simulation::step_by_force`]); the compaction of the culled sparks follows.
    fn fused_step(&mut self, ctx: &StepContext, times: &mut PhaseTimes) -> (u64, f64, Removed, Instant) {
        let dt = self.scene.fluid.dt;
        let (velocity, temperature) = (self.fluid.velocity(), self.fluid.temperature());
        let fluid = FluidView { velocity, temperature, t_max: self.scene.sparks.t_max };
        let shape = *self.fluid.shape();
        self.forces.find_neighbours(&shape, self.sparks.positions());
        times.neighbours = secs(self.forces.timings().neighbours);

        let t0 = Instant::now();
        let n = self.sparks.len();
        let limit = self.scene.sparks.speed_limit;
        let (max_age, glow) = (self.scene.sparks.max_age, self.scene.sparks.glow_threshold);
        let chaos = self.chaos.as_ref().map(|c| c.at_step(ctx));
        self.next_pos.resize(n, D::ZERO);
        self.next_vel.resize(n, D::ZERO);
        self.keep.clear();
        self.keep.resize(n, false);
        let Some(laws) = self.forces.builtin_laws() else {
            unreachable!("fused_step runs only for built-in laws")
        };
        let cols = self.sparks.columns_mut();
        let (ids, radius) = (cols.ids, &*cols.radius);
        let pass = BuiltinPass {
            laws,
            fluid,
            mass: self.forces.mass_model(),
            dt,
            positions: &*cols.position,
            velocities: &*cols.velocity,
            radii: radius,
            nearest: self.forces.nearest(),
        };
        map_chunks(
            (
                (cols.temperature, cols.eta, cols.age, cols.kind),
                (&mut self.next_pos[..], &mut self.next_vel[..], &mut self.keep[..]),
            ),
            &mut self.fused_parts,
            |k, ((temp, eta, age, kind), (next_p, next_v, keep))| {
                let mut part = FusedPart::default();
                let base = k * CHUNK;
                // The gather a block at a time first: its grid reads are independent, so
                // they overlap; the laws, chaos and motion of the block follow.
                let mut block = [Gathered::<D>::default(); GATHER_BLOCK];
                for (off, t) in temp.iter_mut().enumerate() {
                    let i = base + off;
                    let b = off % GATHER_BLOCK;
                    if b == 0 {
                        let end = (off + GATHER_BLOCK).min(eta.len());
                        for (g, j) in block.iter_mut().zip(base + off..base + end) {
                            *g = pass.gather(j);
                        }
                    }
                    let s = pass.laws_at(i, &block[b], eta[off]);
                    (*t, eta[off]) = (s.temperature, s.eta);
                    let v0 = pass.velocities[i];
                    let mut v = v0 + s.accel * dt;
                    if let Some(chaos) = &chaos {
                        let term = chaos.term(ids[i], s.temperature, s.accel, v);
                        if term.length() > v.length() {
                            kind[off] = SparkKind::Dispersed;
                        }
                        v += term;
                    }
                    let mut p = pass.positions[i];
                    let (flip, dy) = finish_spark(&mut p, &mut v, &mut age[off], v0, dt, limit);
                    part.reversals += u64::from(flip);
                    part.rise += dy;
                    (next_p[off], next_v[off]) = (p, v);
                    let state = [s.temperature, s.eta, age[off], radius[i]];
                    keep[off] = cull_test(&shape, max_age, glow, p, v, state, &mut part.removed);
                }
                part
            },
        );
        self.sparks.swap_motion(&mut self.next_pos, &mut self.next_vel);
        let mut total = FusedPart::default();
        for part in &self.fused_parts {
            total.reversals += part.reversals;
            total.rise += part.rise;
            total.removed.add(&part.removed);
        }
        times.fused = secs(t0.elapsed());

        let t0 = Instant::now();
        self.sparks.retain_mask(&self.keep);
        (total.reversals, total.rise, total.removed, t0)
    }

    /// Sorts the sparks by the grid cell they are in (row-major; stable, so sparks in one
    /// cell keep their order). [`Simulation::advance_sparks`] does this every
    /// [`SORT_EVERY`] steps; the order of sparks never changes any spark's result beyond
    /// which of two exactly equidistant neighbours eq. 12 pairs it with.
    pub fn sort_sparks(&mut self) {
        let n = self.sparks.len();
        if n < 2 {
            return;
        }
        let shape = *self.fluid.shape();
        let starts = &mut self.cell_starts;
        starts.clear();
        starts.resize(shape.n_cells() + 1, 0);
        let cell = |p: D| D::cell_index(&shape, p);
        for &p in self.sparks.positions() {
            starts[cell(p) + 1] += 1;
        }
        for c in 1..starts.len() {
            starts[c] += starts[c - 1];
        }
        self.order.clear();
        self.order.resize(n, 0);
        for (k, &p) in self.sparks.positions().iter().enumerate() {
            let c = cell(p);
            self.order[starts[c] as usize] = k as u32;
            starts[c] += 1;
        }
        self.sparks.reorder(&self.order, &mut self.reorder);
    }

    /// Removes dead sparks, counting why. The test ([`cull_test`]) runs in parallel over
    /// fixed chunks (integer counts: the order of adding them does not matter); the
    /// compaction after it is one ordered pass.
    fn cull(&mut self) -> Removed {
        let shape = *self.fluid.shape();
        let (max_age, glow) = (self.scene.sparks.max_age, self.scene.sparks.glow_threshold);
        let s = &self.sparks;
        let n = s.len();
        self.keep.clear();
        self.keep.resize(n, false);
        map_chunks(&mut self.keep[..], &mut self.removed_parts, |k, keep| {
            let mut removed = Removed::default();
            let base = k * CHUNK;
            for (i, keep) in (base..base + keep.len()).zip(keep.iter_mut()) {
                let state = [s.temperatures()[i], s.etas()[i], s.ages()[i], s.radii()[i]];
                *keep = cull_test(
                    &shape,
                    max_age,
                    glow,
                    s.positions()[i],
                    s.velocities()[i],
                    state,
                    &mut removed,
                );
            }
            removed
        });
        let mut removed = Removed::default();
        for r in &self.removed_parts {
            removed.add(r);
        }
        self.sparks.retain_mask(&self.keep);
        removed
    }

    fn measure(&mut self, reversals: u64, rise: f64) -> StepMetrics {
        let s = &self.sparks;
        let n = s.len();
        let cool = self.scene.sparks.cool_threshold;
        let (mut n_cool, mut n_disp, mut n_disp_cool) = (0usize, 0usize, 0usize);
        self.cool_tiles.clear(self.fluid.shape());
        for ((&k, &t), &p) in s.kinds().iter().zip(s.temperatures()).zip(s.positions()) {
            let (c, d) = (usize::from(t < cool), usize::from(k == SparkKind::Dispersed));
            n_cool += c;
            n_disp += d;
            n_disp_cool += c & d;
            if t < COOL_SPREAD_TEMPERATURE {
                self.cool_tiles.mark(p);
            }
        }
        let frac = |c: usize| if n > 0 { c as f64 / n as f64 } else { 0.0 };
        let (spread, coverage) =
            self.bins.spread(self.fluid.shape(), s.positions(), s.velocities().iter().map(|v| v.length()));
        let m = StepMetrics {
            cool_fraction: frac(n_cool),
            speed_spread: spread.unwrap_or(0.0),
            reversals,
            rise,
            dispersed_fraction: frac(n_disp),
            dispersed_cool_fraction: frac(n_disp_cool),
            coverage,
            cool_spread: self.cool_tiles.fraction(),
        };
        self.run_metrics.add(&m, n, spread.is_some());
        m
    }
}

/// Sparks the fused pass gathers at a time before running their laws.
const GATHER_BLOCK: usize = 64;

/// What one chunk of the fused pass adds up: sideways reversals, rise, removals.
#[derive(Debug, Clone, Copy, Default)]
struct FusedPart {
    reversals: u64,
    rise: f64,
    removed: Removed,
}

/// The end of a spark's step, shared by both paths: the speed limit on `v`, then
/// `p += dt v` and `age += dt`. Returns whether the spark reversed sideways against its
/// velocity `old` at the start of the step (`v_x`, or in 3D `v_z`, changed sign beyond
/// the dead band) and its rise `dt v_y` where positive.
#[inline]
fn finish_spark<D: Dim>(p: &mut D, v: &mut D, age: &mut Real, old: D, dt: Real, limit: Real) -> (bool, f64) {
    let s = v.length();
    if s > limit {
        if s.is_finite() || !v.is_finite() {
            *v *= limit / s;
        } else {
            // |v|^2 overflowed f32: scale down first, keeping the direction.
            let largest = (0..D::DIM).fold(0.0, |m: Real, k| m.max(v.axis(k).abs()));
            let d = *v / largest;
            *v = d * (limit / d.length());
        }
    }
    let dy = dt * v.axis(1);
    *p += *v * dt;
    *age += dt;
    // A sideways reversal: v_x (or, in 3D, v_z) changes sign.
    let flips = |k: usize| {
        let (o, v) = (old.axis(k), v.axis(k));
        o.abs() > REVERSAL_DEADBAND && v.abs() > REVERSAL_DEADBAND && (o > 0.0) != (v > 0.0)
    };
    let flip = flips(0) || (D::DIM == 3 && flips(2));
    (flip, if dy > 0.0 { f64::from(dy) } else { 0.0 })
}

/// Whether a spark stays, counting why in `removed` when it does not: a non-finite
/// position, velocity, temperature, lifetime, age or radius (`state` is
/// `[temperature, eta, age, radius]`), then outside the domain, older than `max_age`,
/// cooler than `glow`, in that order.
#[inline]
fn cull_test<D: Dim>(
    shape: &ff_grid::GridShape,
    max_age: Real,
    glow: Real,
    p: D,
    v: D,
    state: [Real; 4],
    removed: &mut Removed,
) -> bool {
    let [t, eta, age, r] = state;
    let finite = p.is_finite()
        && v.is_finite()
        && t.is_finite()
        && eta.is_finite()
        && age.is_finite()
        && r.is_finite();
    if !finite {
        removed.non_finite += 1;
        false
    } else if !D::contains(shape, p) {
        removed.left_domain += 1;
        false
    } else if age > max_age {
        removed.too_old += 1;
        false
    } else if t < glow {
        removed.cooled += 1;
        false
    } else {
        true
    }
}

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `total` is the sum of every phase `accumulate` adds, `sort` included.
    #[test]
    fn phase_total_counts_every_phase_accumulate_adds() {
        let one = PhaseTimes {
            fluid: 1.0,
            emission: 2.0,
            sort: 4.0,
            gather: 8.0,
            neighbours: 16.0,
            forces: 32.0,
            fused: 512.0,
            chaos: 64.0,
            integrate: 128.0,
            cull: 256.0,
        };
        assert_eq!(one.total(), 1023.0);
        let mut sum = PhaseTimes::default();
        sum.accumulate(&one);
        sum.accumulate(&one);
        assert_eq!(sum, PhaseTimes { sort: 8.0, ..sum });
        assert_eq!(sum.total(), 2.0 * one.total());
        assert_eq!(PhaseTimes { sort: 0.5, ..PhaseTimes::default() }.total(), 0.5);
    }
}
