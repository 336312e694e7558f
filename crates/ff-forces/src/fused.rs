//! The built-in force laws evaluated together, one spark at a time: what a simulation's
//! fused spark pass calls when its force set holds built-in forces only.

use ff_grid::{Dim, GridShape, Real};

use crate::builtin::{
    Airflow, Buoyancy, Drag, Lift, PairMember, SparkVorticity, VaryingBuoyancy, add_finite,
};
use crate::force::{FluidView, MassModel};
use crate::neighbour::NO_NEIGHBOUR;
use crate::wind::Wind;

/// A built-in force law with its coefficients: what
/// [`SparkForce::builtin_law`](crate::SparkForce::builtin_law) reports, so that a set of
/// built-in forces can be evaluated in one pass ([`BuiltinPass`]) with exactly the
/// arithmetic of their [`SparkForce`](crate::SparkForce) implementations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BuiltinLaw {
    /// [`Airflow`] (eq. 4).
    Airflow(Airflow),
    /// [`Drag`] (eq. 5).
    Drag(Drag),
    /// [`Lift`] (eq. 6).
    Lift(Lift),
    /// [`Buoyancy`] (eq. 7).
    Buoyancy(Buoyancy),
    /// [`VaryingBuoyancy`] (eqs. 10-11), with its lifetime update.
    VaryingBuoyancy(VaryingBuoyancy),
    /// [`SparkVorticity`] (eq. 12).
    SparkVorticity(SparkVorticity),
    /// [`Wind`].
    Wind(Wind),
}

/// What the gather samples at one spark: [`gather_spark`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Gathered<D: Dim> {
    /// `T_i = clamp(T(x_i) / T_max, 0, 1)`, NaN read as 0.
    pub temperature: Real,
    /// `u_i`, the air velocity at the spark.
    pub air_velocity: D,
    /// `w_i`, its curl.
    pub curl: D::Curl,
    /// `1 / m_i`.
    pub inv_mass: Real,
}

/// `1 / t_max`, or 0 when `t_max` is not a positive finite number (every `T_i` is then
/// 0).
#[inline]
#[must_use]
pub fn inv_t_max(t_max: Real) -> Real {
    if t_max > 0.0 && t_max.is_finite() { 1.0 / t_max } else { 0.0 }
}

/// The per-spark gather of [`ForceSet::compute`](crate::ForceSet::compute) for a spark at
/// `position` of radius `radius`: one place for both the force set and a fused pass.
/// `inv_t_max` is [`inv_t_max`]`(fluid.t_max)`.
#[inline]
#[must_use]
pub fn gather_spark<D: Dim>(
    fluid: &FluidView<'_>,
    mass: MassModel,
    inv_t_max: Real,
    position: D,
    radius: Real,
) -> Gathered<D> {
    let t = D::sample(fluid.temperature, position) * inv_t_max;
    let (air_velocity, curl) = D::velocity_and_curl(fluid.velocity, position);
    Gathered {
        temperature: if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) },
        air_velocity,
        curl,
        inv_mass: mass.inv_mass(radius),
    }
}

/// One step of a list of built-in laws over a set of sparks, evaluated one spark at a
/// time ([`BuiltinPass::spark`]): the gather, every law's state update and every law's
/// acceleration, bit for bit what [`ForceSet::compute`](crate::ForceSet::compute) gives
/// for the same forces (the laws are summed in list order, each through the same
/// function, skipped when not finite as the forces skip it).
///
/// It reads only the sparks' columns as they were at the start of the step, so a caller
/// may write the spark's new position and velocity into other buffers as it goes.
#[derive(Debug, Clone, Copy)]
pub struct BuiltinPass<'a, D: Dim> {
    /// The laws, in the force set's order.
    pub laws: &'a [BuiltinLaw],
    /// The flame.
    pub fluid: FluidView<'a>,
    /// How forces become accelerations.
    pub mass: MassModel,
    /// The step, seconds.
    pub dt: Real,
    /// Positions at the start of the step.
    pub positions: &'a [D],
    /// Velocities at the start of the step.
    pub velocities: &'a [D],
    /// Radii.
    pub radii: &'a [Real],
    /// Each spark's nearest neighbour within the search radius, or
    /// [`NO_NEIGHBOUR`]; empty when no law asked for neighbours.
    pub nearest: &'a [u32],
}

/// What [`BuiltinPass::spark`] computes for one spark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BuiltinSpark<D: Dim> {
    /// The gathered `T_i` (the temperature column's new value).
    pub temperature: Real,
    /// The updated lifetime.
    pub eta: Real,
    /// The sum of the laws' accelerations.
    pub accel: D,
}

impl<D: Dim> BuiltinPass<'_, D> {
    /// Gather, state and acceleration of spark `i`, whose lifetime at the start of the
    /// step is `eta`.
    #[inline]
    #[must_use]
    pub fn spark(&self, i: usize, eta: Real) -> BuiltinSpark<D> {
        self.laws_at(i, &self.gather(i), eta)
    }

    /// The gather of spark `i` alone ([`gather_spark`]): a caller may gather a block of
    /// sparks first (their grid reads then overlap) and run [`BuiltinPass::laws_at`] over
    /// the block after; [`BuiltinPass::spark`] is the two in one.
    #[inline]
    #[must_use]
    pub fn gather(&self, i: usize) -> Gathered<D> {
        gather_spark(&self.fluid, self.mass, inv_t_max(self.fluid.t_max), self.positions[i], self.radii[i])
    }

    /// State and acceleration of spark `i` from its gather `g` and its lifetime at the
    /// start of the step `eta`.
    #[inline(always)]
    #[must_use]
    pub fn laws_at(&self, i: usize, g: &Gathered<D>, eta: Real) -> BuiltinSpark<D> {
        let (p, v, r) = (self.positions[i], self.velocities[i], self.radii[i]);
        let shape: &GridShape = self.fluid.shape();
        let (t, m, dt) = (g.temperature, g.inv_mass, self.dt);
        let mut eta = eta;
        for law in self.laws {
            if let BuiltinLaw::VaryingBuoyancy(b) = law {
                eta = b.updated_eta(eta, v.length(), dt);
            }
        }
        let mut a = D::ZERO;
        for law in self.laws {
            match law {
                BuiltinLaw::Airflow(f) => add_finite(&mut a, f.acceleration(g.air_velocity, m)),
                BuiltinLaw::Drag(f) => add_finite(&mut a, f.acceleration(v - g.air_velocity, r, m, dt)),
                BuiltinLaw::Lift(f) => {
                    add_finite(&mut a, f.acceleration(v - g.air_velocity, g.curl, r, t, m))
                }
                BuiltinLaw::Buoyancy(f) => add_finite(&mut a, f.acceleration(t, m)),
                BuiltinLaw::VaryingBuoyancy(f) => add_finite(&mut a, f.acceleration(t, eta, m)),
                BuiltinLaw::SparkVorticity(f) => {
                    let Some(radius) = f.radius(shape) else { continue };
                    if self.nearest.len() != self.positions.len() {
                        continue;
                    }
                    let j = self.nearest[i];
                    if j == NO_NEIGHBOUR {
                        continue;
                    }
                    let j = j as usize;
                    let q = self.positions[j];
                    // The search may have used a larger radius for another law.
                    if (q - p).length_squared() > radius * radius {
                        continue;
                    }
                    let me = PairMember { position: p, velocity: v, inv_mass: m };
                    let other = PairMember {
                        position: q,
                        velocity: self.velocities[j],
                        inv_mass: self.mass.inv_mass(self.radii[j]),
                    };
                    add_finite(&mut a, f.acceleration(me, other, eta, t));
                }
                BuiltinLaw::Wind(w) => {
                    if let Some((dir, along)) = w.direction::<D>() {
                        a += dir * (w.rate(dt) * (along - v.dot(dir)));
                    }
                }
            }
        }
        BuiltinSpark { temperature: t, eta, accel: a }
    }
}
