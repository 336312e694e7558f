//! The extension point: what a force sees, what it may change, and the trait itself.

use ff_grid::{D2, Dim, Field, GridShape, MacGrid, Problem, Real, StepContext};

use crate::spark::{SparkSet, StateColumn, StateColumns};

/// The flame as forces see it: the grid fields, read only through `ff-grid` sampling.
#[derive(Debug, Clone, Copy)]
pub struct FluidView<'a> {
    /// Air velocity, domain units per second.
    pub velocity: &'a MacGrid,
    /// Grid temperature in the scene's units (ambient 0), on cell centres.
    pub temperature: &'a Field,
    /// The temperature that normalises to `T_i = 1` (default: the source temperature).
    /// Must be positive and finite; otherwise every `T_i` is 0.
    pub t_max: Real,
}

impl FluidView<'_> {
    /// The grid both fields live on (that of the velocity).
    #[must_use]
    pub fn shape(&self) -> &GridShape {
        self.velocity.shape()
    }
}

/// How forces relate to accelerations.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum MassModel {
    /// Unit mass: every force law is an acceleration, as the paper integrates them.
    #[default]
    Unit,
    /// `m_i = density * 4/3 pi r_i^3` divides every force. `density` is in mass units per
    /// cubic domain unit (the coefficients' units follow). A spark whose mass is not a
    /// positive finite number (zero radius, zero or negative density) gets
    /// `inv_mass = 0`: no force moves it.
    Physical {
        /// Spark material density.
        density: Real,
    },
}

impl MassModel {
    /// `1 / m` for a spark of radius `radius` (1 under [`MassModel::Unit`]; see
    /// [`MassModel::Physical`] for degenerate masses).
    #[inline]
    #[must_use]
    pub fn inv_mass(self, radius: Real) -> Real {
        match self {
            MassModel::Unit => 1.0,
            MassModel::Physical { density } => {
                let inv = 1.0 / (density * sphere_volume(radius));
                if inv.is_finite() && inv > 0.0 { inv } else { 0.0 }
            }
        }
    }
}

/// Volume of a sphere of radius `r`, `4/3 pi r^3` (the `V_i` of eq. 6).
#[inline]
#[must_use]
pub fn sphere_volume(r: Real) -> Real {
    (4.0 / 3.0) * std::f32::consts::PI * r * r * r
}

/// Everything a force may read in one step: the fluid, the sparks, and per-spark values
/// gathered once per step for all forces.
///
/// Every slice has one entry per spark, indexed like the columns of `sparks`, except
/// `nearest`, which is empty when no force asked for neighbours.
#[derive(Debug)]
pub struct ForceContext<'a, D: Dim = D2> {
    /// The flame.
    pub fluid: FluidView<'a>,
    /// The step: grid, time step `dt`, the scene's seed, the step's `index`.
    pub step: StepContext,
    /// The sparks. Their temperature column already holds this step's `T_i`. During
    /// [`SparkForce::update_state`] the lifetime column is the one from the start of the
    /// step (the live values are in [`SparkStateMut::eta`]); during
    /// [`SparkForce::add_accelerations`] it holds the updated lifetimes.
    pub sparks: &'a SparkSet<D>,
    /// `u_i`: air velocity sampled at each spark.
    pub air_velocity: &'a [D],
    /// `w_i`: curl of the air velocity at each spark.
    pub curl: &'a [D::Curl],
    /// `1 / m_i` per spark: all 1.0 under [`MassModel::Unit`].
    pub inv_mass: &'a [Real],
    /// Index of each spark's nearest other spark within the largest
    /// [`SparkForce::neighbour_radius`] any force asked for, or
    /// [`NO_NEIGHBOUR`](crate::NO_NEIGHBOUR). Empty when no force asked. A force that
    /// asked for a smaller radius than the largest must check the distance itself.
    pub nearest: &'a [u32],
}

impl<D: Dim> Clone for ForceContext<'_, D> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<D: Dim> Copy for ForceContext<'_, D> {}

impl<D: Dim> ForceContext<'_, D> {
    /// Number of sparks.
    #[inline]
    #[must_use]
    pub fn n_sparks(&self) -> usize {
        self.sparks.len()
    }

    /// The grid of the fluid.
    #[inline]
    #[must_use]
    pub fn shape(&self) -> &GridShape {
        self.fluid.shape()
    }
}

/// The per-spark state a force may own and change in [`SparkForce::update_state`].
#[derive(Debug)]
pub struct SparkStateMut<'a> {
    /// Lifetimes `eta` (eq. 11), one per spark, as updated so far this step by the forces
    /// before this one.
    pub eta: &'a mut [Real],
    /// The named columns forces declared ([`SparkForce::state_columns`]), as updated so
    /// far this step. (While `update_state` runs they are here, not in
    /// [`ForceContext::sparks`].)
    pub columns: StateColumns<'a>,
}

/// A force on sparks, evaluated for all sparks at once.
///
/// A [`ForceSet`](crate::ForceSet) holds forces as `Box<dyn SparkForce>` and makes exactly
/// one virtual call per force per step to each method; the loop over sparks lives inside
/// the force. Only [`SparkForce::add_accelerations`] is required.
///
/// # Contract
///
/// - **Add, never overwrite.** `accel[i]` already holds the sum of the forces before this
///   one: `accel[i] += ...`.
/// - **Accelerations.** Add accelerations in domain units per second squared, already
///   divided by the mass: multiply each force law by `ctx.inv_mass[i]` (1.0 under the
///   default [`MassModel::Unit`]).
/// - **Deterministic per spark.** The value added for spark `i` must depend only on the
///   inputs, never on thread count or scheduling: no cross-thread float reductions,
///   no shared mutable state. [`for_each_item`](ff_grid::par::for_each_item) is a loop with
///   that property.
/// - **Order.** In a step, [`SparkForce::update_state`] runs for every force (in order)
///   before any [`SparkForce::add_accelerations`]. Both run after the per-spark
///   gather (`T_i`, `u_i`, `w_i`, `1/m_i`) and the neighbour search.
/// - Keep outputs finite for finite inputs; the built-in forces skip a spark whose
///   contribution would not be finite.
///
/// # Examples
///
/// A constant push, twice in one [`ForceSet`](crate::ForceSet): the set sums what each
/// force adds.
///
/// ```
/// use ff_forces::{Field, FluidView, ForceContext, ForceSet, GridShape, Lattice, MacGrid};
/// use ff_forces::{NewSpark, SparkForce, SparkSet, StepContext, Vector};
///
/// /// A steady push of `accel` (domain units/s^2 on a unit mass).
/// struct Push {
///     accel: Vector,
/// }
///
/// impl SparkForce for Push {
///     fn add_accelerations(&self, ctx: &ForceContext<'_>, accel: &mut [Vector]) {
///         for (a, inv_m) in accel.iter_mut().zip(ctx.inv_mass) {
///             *a += self.accel * *inv_m; // add, never overwrite
///         }
///     }
/// }
///
/// // Still, cold air on a 32 x 32 grid, and one spark in it.
/// let shape = GridShape::new(32, 32)?;
/// let velocity = MacGrid::zeros(shape);
/// let temperature = Field::zeros(shape, Lattice::Centre);
/// let fluid = FluidView { velocity: &velocity, temperature: &temperature, t_max: 5.0 };
/// let mut sparks = SparkSet::new();
/// let position = Vector::splat(0.5);
/// sparks.push(NewSpark { id: 0, position, velocity: Vector::ZERO, radius: 0.004, eta: 1.0 });
///
/// let mut forces = ForceSet::new()
///     .with(Push { accel: Vector::new(0.2, 0.0) })
///     .with(Push { accel: Vector::new(0.0, 1.0) });
/// let accel = forces.compute(&StepContext::new(shape, 0.1, 0), fluid, &mut sparks);
/// assert_eq!(accel, &[Vector::new(0.2, 1.0)]);
/// // The default name is the type's, without its module path.
/// assert_eq!(forces.forces()[0].name(), "Push");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// A force that keeps per-spark state declares a named column
/// ([`SparkForce::state_columns`]) and updates it in [`SparkForce::update_state`]; the
/// column then travels with the sparks ([`SparkSet::column`]):
///
/// ```
/// use ff_forces::{Field, FluidView, ForceContext, ForceSet, GridShape, Lattice, MacGrid};
/// use ff_forces::{NewSpark, SparkForce, SparkSet, SparkStateMut, StateColumn, StepContext, Vector};
///
/// /// Counts the steps each spark has been through; adds no acceleration.
/// struct StepCounter;
///
/// const COLUMNS: [StateColumn; 1] = [StateColumn { name: "steps_seen", initial: 0.0 }];
///
/// impl SparkForce for StepCounter {
///     fn state_columns(&self) -> &[StateColumn] {
///         &COLUMNS
///     }
///     fn update_state(&self, _ctx: &ForceContext<'_>, state: &mut SparkStateMut<'_>) {
///         if let Some(n) = state.columns.get_mut("steps_seen") {
///             n.iter_mut().for_each(|n| *n += 1.0);
///         }
///     }
///     fn add_accelerations(&self, _ctx: &ForceContext<'_>, _accel: &mut [Vector]) {}
/// }
///
/// let shape = GridShape::new(32, 32)?;
/// let (velocity, temperature) = (MacGrid::zeros(shape), Field::zeros(shape, Lattice::Centre));
/// let fluid = FluidView { velocity: &velocity, temperature: &temperature, t_max: 5.0 };
/// let mut sparks = SparkSet::new();
/// let mut forces = ForceSet::new().with(StepCounter);
/// forces.prepare(&mut sparks); // adds the declared column
/// let spark = |id| NewSpark { id, position: Vector::splat(0.5), velocity: Vector::ZERO, radius: 0.004, eta: 1.0 };
/// sparks.push(spark(0));
/// let ctx = StepContext::new(shape, 0.1, 0);
/// forces.compute(&ctx.at(0), fluid, &mut sparks);
/// sparks.push(spark(1)); // starts at the column's initial value
/// forces.compute(&ctx.at(1), fluid, &mut sparks);
/// assert_eq!(sparks.column("steps_seen"), Some(&[2.0, 1.0][..]));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub trait SparkForce<D: Dim = D2>: Send + Sync {
    /// A short name for timings and logs; the type's name without its module path by
    /// default.
    fn name(&self) -> &str {
        short_type_name(std::any::type_name::<Self>())
    }

    /// The radius (domain units) within which this force needs each spark's nearest
    /// neighbour, or `None` (the default) when it needs none. The set runs one search at
    /// the largest radius asked for.
    fn neighbour_radius(&self, _shape: &GridShape) -> Option<Real> {
        None
    }

    /// Every problem of this force's parameters (the default: none). A
    /// [`ForceSet`](crate::ForceSet) validates each force as it is added
    /// ([`ForceSet::validate`](crate::ForceSet::validate)), and a scene nests the
    /// problems under the force's key.
    fn validate(&self) -> Result<(), Vec<Problem>> {
        Ok(())
    }

    /// The per-spark `f32` columns this force owns (the default: none). A
    /// [`ForceSet`](crate::ForceSet) adds them to the sparks before the first step; they
    /// then travel with the sparks through sorting, culling and compaction, reach the
    /// exports and the checkpoints, and this force reads and writes them in
    /// [`SparkForce::update_state`] through [`SparkStateMut::columns`]. Names are shared:
    /// two forces that declare the same name share one column.
    fn state_columns(&self) -> &[StateColumn] {
        &[]
    }

    /// Which built-in law this force is, if it is one (the default: `None`). A
    /// [`ForceSet`](crate::ForceSet) whose forces are all built-in laws offers them as
    /// one list ([`ForceSet::builtin_laws`](crate::ForceSet::builtin_laws)), which a
    /// simulation evaluates in one fused pass ([`BuiltinPass`](crate::BuiltinPass)) with
    /// the same results; every other force keeps the batch calls below. A force that
    /// returns `Some` here must compute exactly that law.
    fn builtin_law(&self) -> Option<crate::BuiltinLaw> {
        None
    }

    /// Updates per-spark state this force owns (the default does nothing).
    fn update_state(&self, _ctx: &ForceContext<'_, D>, _state: &mut SparkStateMut<'_>) {}

    /// Adds this force's acceleration of every spark to `accel` (`accel.len()` is the
    /// spark count).
    fn add_accelerations(&self, ctx: &ForceContext<'_, D>, accel: &mut [D]);
}

/// The force that does nothing.
impl<D: Dim> SparkForce<D> for () {
    fn name(&self) -> &str {
        "none"
    }

    fn add_accelerations(&self, _ctx: &ForceContext<'_, D>, _accel: &mut [D]) {}
}

/// `a::b::Name<c::D>` -> `Name<c::D>`: the last path segment before any generics.
fn short_type_name(full: &str) -> &str {
    let head = full.find('<').map_or(full, |k| &full[..k]);
    match head.rfind("::") {
        Some(k) => &full[k + 2..],
        None => full,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ff_grid::Vector;

    struct Local;
    impl SparkForce for Local {
        fn add_accelerations(&self, _ctx: &ForceContext<'_>, _accel: &mut [Vector]) {}
    }

    #[test]
    fn default_names_are_short() {
        assert_eq!(Local.name(), "Local");
        assert_eq!(short_type_name("a::b::Gen<c::D>"), "Gen<c::D>");
        assert_eq!(short_type_name("Plain"), "Plain");
        assert_eq!(SparkForce::<D2>::name(&()), "none");
    }

    #[test]
    fn inv_mass_models() {
        assert_eq!(MassModel::Unit.inv_mass(0.0), 1.0);
        let m = MassModel::Physical { density: 2.0 };
        let r = 0.5;
        let expect = 1.0 / (2.0 * sphere_volume(r));
        assert!((m.inv_mass(r) - expect).abs() <= 1e-6 * expect);
        assert_eq!(m.inv_mass(0.0), 0.0);
        assert_eq!(MassModel::Physical { density: -1.0 }.inv_mass(0.1), 0.0);
        assert_eq!(MassModel::Physical { density: Real::NAN }.inv_mass(0.1), 0.0);
    }
}
