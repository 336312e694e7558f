//! The ordered list of forces and the per-step pipeline that evaluates it.

use std::fmt;
use std::mem::size_of;
use std::time::{Duration, Instant};

use ff_grid::{D2, Dim, Problem, Real, StepContext};

use crate::force::{FluidView, ForceContext, MassModel, SparkForce, SparkStateMut};
use crate::fused::{BuiltinLaw, gather_spark, inv_t_max};
use crate::neighbour::NeighbourGrid;
use crate::spark::{SparkSet, StateColumns};

/// Wall-clock time of one force in the last [`ForceSet::compute`].
#[derive(Debug, Clone, PartialEq)]
pub struct ForceTiming {
    /// [`SparkForce::name`], taken when the force was added.
    pub name: String,
    /// Time in [`SparkForce::update_state`].
    pub update_state: Duration,
    /// Time in [`SparkForce::add_accelerations`].
    pub accelerations: Duration,
}

/// Where the last [`ForceSet::compute`] spent its time.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ForceTimings {
    /// Sparks in that step.
    pub n_sparks: usize,
    /// The per-spark gather of `T_i`, `u_i`, `w_i` and `1/m_i`.
    pub gather: Duration,
    /// The neighbour search (zero when no force asked for one).
    pub neighbours: Duration,
    /// The radius of that search, when there was one.
    pub neighbour_radius: Option<Real>,
    /// Each force, in the order of [`ForceSet::forces`].
    pub forces: Vec<ForceTiming>,
    /// The whole call.
    pub total: Duration,
}

/// An ordered list of [`SparkForce`]s and the scratch to evaluate them every step.
///
/// [`ForceSet::compute`] runs one step's pipeline:
///
/// 1. **Gather**, once per spark for all forces: `T_i = clamp(T(x_i) / T_max, 0, 1)`
///    (NaN reads as 0) written into the sparks' temperature column; `u_i` and `w_i` from
///    [`Dim::velocity_and_curl`] (bilinear in 2D, trilinear in 3D); `1 / m_i` from
///    the [`MassModel`].
/// 2. **Neighbours**: one [`NeighbourGrid`] search at the largest
///    [`SparkForce::neighbour_radius`] any force asks for, if any does.
/// 3. **State**: [`SparkForce::update_state`] of every force, in order.
/// 4. **Accelerations**: zero the output, then [`SparkForce::add_accelerations`] of every
///    force, in order.
///
/// Every per-spark pass is split into fixed chunks of [`CHUNK`](ff_grid::par::CHUNK) sparks over
/// rayon (sequential below two chunks) and each result
/// depends only on its own spark's inputs, so the output is bit-identical on any number
/// of threads. Once the buffers have grown to the spark count, a step allocates nothing.
pub struct ForceSet<D: Dim = D2> {
    forces: Vec<Box<dyn SparkForce<D>>>,
    /// The forces' built-in laws, in order, while every force is one.
    laws: Option<Vec<BuiltinLaw>>,
    mass: MassModel,
    air_velocity: Vec<D>,
    curl: Vec<D::Curl>,
    inv_mass: Vec<Real>,
    accel: Vec<D>,
    eta_state: Vec<Real>,
    nearest: Vec<u32>,
    neighbours: NeighbourGrid<D>,
    timings: ForceTimings,
}

impl<D: Dim> Default for ForceSet<D> {
    fn default() -> Self {
        Self {
            forces: Vec::new(),
            laws: Some(Vec::new()),
            mass: MassModel::default(),
            air_velocity: Vec::new(),
            curl: Vec::new(),
            inv_mass: Vec::new(),
            accel: Vec::new(),
            eta_state: Vec::new(),
            nearest: Vec::new(),
            neighbours: NeighbourGrid::default(),
            timings: ForceTimings::default(),
        }
    }
}

impl<D: Dim> fmt::Debug for ForceSet<D> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ForceSet")
            .field("forces", &self.forces.iter().map(|x| x.name()).collect::<Vec<_>>())
            .field("mass", &self.mass)
            .finish_non_exhaustive()
    }
}

impl<D: Dim> ForceSet<D> {
    /// Scratch bytes per spark held between steps: `u_i` (8), `w_i` (4), `1/m_i` (4), the
    /// acceleration (8), a lifetime copy (4), the nearest neighbour (4), and the neighbour
    /// search's rank, sorted index, sorted position and per-slot result (4 + 4 + 8 + 4):
    /// 52 in 2D; 72 in 3D, whose vectors and curls are 12 bytes.
    pub const SCRATCH_BYTES_PER_SPARK: usize =
        3 * size_of::<D>() + size_of::<D::Curl>() + 2 * size_of::<Real>() + 4 * size_of::<u32>();

    /// An empty set (unit mass).
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends `force` (builder form of [`ForceSet::push`]).
    #[must_use]
    pub fn with(mut self, force: impl SparkForce<D> + 'static) -> Self {
        self.push(Box::new(force));
        self
    }

    /// Appends `force`; it is evaluated after those already in the set.
    pub fn push(&mut self, force: Box<dyn SparkForce<D>>) {
        self.timings.forces.push(ForceTiming {
            name: force.name().to_owned(),
            update_state: Duration::ZERO,
            accelerations: Duration::ZERO,
        });
        self.laws = match (self.laws.take(), force.builtin_law()) {
            (Some(mut laws), Some(law)) if force.state_columns().is_empty() => {
                laws.push(law);
                Some(laws)
            }
            _ => None,
        };
        self.forces.push(force);
    }

    /// The forces as built-in laws, in order, when every force of the set is one
    /// ([`SparkForce::builtin_law`]) and declares no named column; `None` when any is a
    /// user force. A simulation then evaluates them in one fused pass
    /// ([`BuiltinPass`](crate::BuiltinPass)), which gives the same bits as
    /// [`ForceSet::compute`].
    #[must_use]
    pub fn builtin_laws(&self) -> Option<&[BuiltinLaw]> {
        self.laws.as_deref()
    }

    /// The shared neighbour search of [`ForceSet::compute`] on its own: each spark's
    /// nearest other spark within the largest [`SparkForce::neighbour_radius`] any force
    /// asks for (empty when none asks). Records its time and radius in
    /// [`ForceSet::timings`] (`neighbours`, `neighbour_radius`).
    pub fn find_neighbours(&mut self, shape: &ff_grid::GridShape, positions: &[D]) -> &[u32] {
        let t0 = Instant::now();
        let radius = self
            .forces
            .iter()
            .filter_map(|f| f.neighbour_radius(shape))
            .filter(|r| *r > 0.0 && r.is_finite())
            .reduce(Real::max);
        self.timings.neighbour_radius = radius;
        match radius {
            Some(r) => self.neighbours.find_nearest(shape, positions, r, &mut self.nearest),
            None => self.nearest.clear(),
        }
        self.timings.neighbours = t0.elapsed();
        &self.nearest
    }

    /// Every problem of every force's parameters, each under the force's
    /// [`SparkForce::name`] (`Drag.k_drag` for the built-in drag, whose name is its
    /// type's; a scene reports the same problem as `forces.drag.k_drag`).
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut out = Vec::new();
        for f in &self.forces {
            ff_grid::problem::nest(&mut out, f.name(), f.validate());
        }
        ff_grid::problem::into_result(out)
    }

    /// Adds to `sparks` every named column the forces declare
    /// ([`SparkForce::state_columns`]) that it lacks. [`ForceSet::compute`] does this
    /// itself; a simulation calls it once when built, so the columns exist from the
    /// start (for exports and checkpoints).
    pub fn prepare(&self, sparks: &mut SparkSet<D>) {
        for f in &self.forces {
            for c in f.state_columns() {
                sparks.add_column(c.name, c.initial);
            }
        }
    }

    /// The forces, in evaluation order.
    #[must_use]
    pub fn forces(&self) -> &[Box<dyn SparkForce<D>>] {
        &self.forces
    }

    /// How forces become accelerations.
    #[must_use]
    pub fn mass_model(&self) -> MassModel {
        self.mass
    }

    /// Sets how forces become accelerations (from the next [`ForceSet::compute`]).
    pub fn set_mass_model(&mut self, mass: MassModel) {
        self.mass = mass;
    }

    /// Timings of the last [`ForceSet::compute`].
    #[must_use]
    pub fn timings(&self) -> &ForceTimings {
        &self.timings
    }

    /// The nearest neighbours of the last search ([`ForceSet::find_neighbours`] or
    /// [`ForceSet::compute`]), one per spark, or empty when no force asked for them.
    #[must_use]
    pub fn nearest(&self) -> &[u32] {
        &self.nearest
    }

    /// The total accelerations of the last [`ForceSet::compute`] (empty before the first).
    #[must_use]
    pub fn accelerations(&self) -> &[D] {
        &self.accel
    }

    /// One step's accelerations of every spark, domain units/s^2, indexed like `sparks`
    /// (see the type's docs for the pipeline).
    ///
    /// Writes the sparks' normalised temperatures, and their lifetimes through the forces'
    /// [`SparkForce::update_state`]; nothing else about them changes. `step` reaches the
    /// forces as [`ForceContext::step`].
    ///
    /// ```
    /// use ff_forces::{Airflow, FluidView, ForceSet, NewSpark, SparkSet, Vector};
    /// use ff_forces::{Field, GridShape, Lattice, MacGrid, StepContext};
    ///
    /// let shape = GridShape::new(16, 16)?;
    /// let velocity = MacGrid::from_fn(shape, |_| Vector::new(0.0, 1.0));
    /// let temperature = Field::zeros(shape, Lattice::Centre);
    /// let fluid = FluidView { velocity: &velocity, temperature: &temperature, t_max: 5.0 };
    /// let mut sparks = SparkSet::new();
    /// let spark = NewSpark { id: 0, position: Vector::splat(0.5), velocity: Vector::ZERO, radius: 0.004, eta: 1.0 };
    /// sparks.push(spark);
    ///
    /// let mut forces = ForceSet::new().with(Airflow { k_air: 0.5 });
    /// let step = StepContext::new(shape, 0.1, 1);
    /// let accel = forces.compute(&step, fluid, &mut sparks);
    /// assert!((accel[0] - Vector::new(0.0, 0.5)).length() < 1e-6); // k_air * u
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn compute(&mut self, step: &StepContext, fluid: FluidView<'_>, sparks: &mut SparkSet<D>) -> &[D] {
        let step = *step;
        let start = Instant::now();
        self.prepare(sparks);
        let n = sparks.len();
        self.timings.n_sparks = n;

        self.gather(fluid, sparks);
        let gathered = Instant::now();
        self.timings.gather = gathered - start;

        let shape = *fluid.shape();
        self.find_neighbours(&shape, sparks.positions());

        let Self { forces, air_velocity, curl, inv_mass, accel, eta_state, nearest, timings, .. } = self;

        // State: forces see the sparks as they were at the start of the step and update a
        // copy of the lifetimes, which then replaces the column, and the named columns,
        // moved out of the set for the while (no copy, no allocation).
        eta_state.clear();
        eta_state.extend_from_slice(sparks.etas());
        let mut extra = std::mem::take(&mut sparks.extra);
        {
            let ctx = ForceContext { fluid, step, sparks, air_velocity, curl, inv_mass, nearest };
            let mut state = SparkStateMut { eta: eta_state, columns: StateColumns(&mut extra) };
            for (force, timing) in forces.iter().zip(timings.forces.iter_mut()) {
                let t0 = Instant::now();
                force.update_state(&ctx, &mut state);
                timing.update_state = t0.elapsed();
            }
        }
        sparks.extra = extra;
        sparks.eta.copy_from_slice(eta_state);

        accel.clear();
        accel.resize(n, D::ZERO);
        let ctx = ForceContext { fluid, step, sparks, air_velocity, curl, inv_mass, nearest };
        for (force, timing) in forces.iter().zip(timings.forces.iter_mut()) {
            let t0 = Instant::now();
            force.add_accelerations(&ctx, accel);
            timing.accelerations = t0.elapsed();
        }
        timings.total = start.elapsed();
        accel
    }

    /// Step 1: `T_i` into the sparks, `u_i`, `w_i`, `1/m_i` into scratch.
    fn gather(&mut self, fluid: FluidView<'_>, sparks: &mut SparkSet<D>) {
        let n = sparks.len();
        self.air_velocity.resize(n, D::ZERO);
        self.curl.resize(n, D::Curl::default());
        self.inv_mass.resize(n, 1.0);
        let mass = self.mass;
        let inv_t_max = inv_t_max(fluid.t_max);
        let SparkSet { position, radius, temperature, .. } = sparks;
        let (position, radius) = (&position[..], &radius[..]);
        let one = |i: usize, t: &mut Real, u: &mut D, w: &mut D::Curl, m: &mut Real| {
            let g = gather_spark(&fluid, mass, inv_t_max, position[i], radius[i]);
            (*t, *u, *w, *m) = (g.temperature, g.air_velocity, g.curl, g.inv_mass);
        };
        let (t, u, w, m) =
            (&mut temperature[..], &mut self.air_velocity[..], &mut self.curl[..], &mut self.inv_mass[..]);
        ff_grid::par::for_each_chunk((t, u, w, m), |c, (t, u, w, m)| {
            let base = c * ff_grid::par::CHUNK;
            for k in 0..t.len() {
                one(base + k, &mut t[k], &mut u[k], &mut w[k], &mut m[k]);
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spark::NewSpark;
    use ff_grid::Vector;
    use ff_grid::{Field, GridShape, Lattice, MacGrid, StepContext};

    #[test]
    fn scratch_bytes_constant() {
        assert_eq!(ForceSet::<ff_grid::D2>::SCRATCH_BYTES_PER_SPARK, 52);
        assert_eq!(ForceSet::<ff_grid::D3>::SCRATCH_BYTES_PER_SPARK, 72);
    }

    #[test]
    fn gather_normalises_temperature_and_samples_velocity() {
        let shape = GridShape::new(16, 16).unwrap();
        let vel = MacGrid::from_fn(shape, |p| Vector::new(p.y, -p.x));
        let temp = Field::from_fn(shape, Lattice::Centre, |p| 10.0 * p.x - 2.0);
        let fluid = FluidView { velocity: &vel, temperature: &temp, t_max: 5.0 };
        let mut sparks = SparkSet::new();
        for x in [0.05, 0.4, 0.5, 0.9] {
            sparks.push(NewSpark {
                id: 0,
                position: Vector::new(x, 0.5),
                velocity: Vector::ZERO,
                radius: 0.01,
                eta: 1.0,
            });
        }
        let mut set = ForceSet::new().with(());
        let a = set.compute(&StepContext::new(*fluid.shape(), 0.1, 0).at(0), fluid, &mut sparks);
        assert_eq!(a, &[Vector::ZERO; 4]);
        let t = sparks.temperatures();
        assert_eq!(t[0], 0.0);
        assert!((t[1] - 0.4).abs() < 1e-5);
        assert!((t[2] - 0.6).abs() < 1e-5);
        assert_eq!(t[3], 1.0);
        assert!((set.air_velocity[1] - Vector::new(0.5, -0.4)).length() < 1e-5);
        assert!((set.curl[1] + 2.0).abs() < 1e-4);
        assert_eq!(set.inv_mass, vec![1.0; 4]);
        assert!(set.nearest.is_empty());
        assert_eq!(set.timings().forces.len(), 1);
        assert_eq!(set.timings().forces[0].name, "none");

        // A bad t_max gives T_i = 0 everywhere.
        let fluid = FluidView { t_max: 0.0, ..fluid };
        let _ = set.compute(&StepContext::new(*fluid.shape(), 0.1, 0).at(1), fluid, &mut sparks);
        assert_eq!(sparks.temperatures(), &[0.0; 4]);
    }

    #[test]
    fn physical_mass_is_gathered() {
        let shape = GridShape::new(8, 8).unwrap();
        let vel = MacGrid::zeros(shape);
        let temp = Field::zeros(shape, Lattice::Centre);
        let fluid = FluidView { velocity: &vel, temperature: &temp, t_max: 1.0 };
        let mut sparks = SparkSet::new();
        sparks.push(NewSpark {
            id: 1,
            position: Vector::splat(0.5),
            velocity: Vector::ZERO,
            radius: 0.1,
            eta: 1.0,
        });
        let mut set = ForceSet::new();
        let mass = MassModel::Physical { density: 3.0 };
        set.set_mass_model(mass);
        assert_eq!(set.mass_model(), mass);
        let _ = set.compute(&StepContext::new(*fluid.shape(), 0.1, 0).at(0), fluid, &mut sparks);
        assert_eq!(set.inv_mass, vec![mass.inv_mass(0.1)]);
    }
}
