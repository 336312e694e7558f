//! The force laws of Kim 2023 (eqs. 4-7, 10-12), one type per law.
//!
//! Each type has a per-spark `acceleration` (the law for one spark, pure) and implements
//! [`SparkForce`] by looping that law over all sparks with [`for_each_item`]. Defaults
//! are tuned for the paper's scene: a 256 x 256 grid one domain unit wide, `dt = 0.1 s`,
//! flame speeds of 0.1-1 domain units per second and spark radii of 0.002-0.006, under
//! the default unit mass.

use ff_grid::problem::{check_coefficient, check_non_negative, check_positive, check_range, into_result};
use ff_grid::{D2, Dim, GridShape, MAX_COEFFICIENT, Problem, Real};

use crate::force::{ForceContext, SparkForce, SparkStateMut, sphere_volume};
use crate::fused::BuiltinLaw;
use crate::neighbour::NO_NEIGHBOUR;
use crate::spark::StateColumn;
use ff_grid::par::for_each_item;

/// The largest accepted [`SparkVorticity::radius_cells`]: the pair search reads the
/// 3 x 3 block of neighbour cells around each spark, whose cells grow with the radius, so
/// a radius of many grid cells would make the search quadratic in crowded regions.
pub const MAX_PAIR_RADIUS_CELLS: Real = 64.0;

/// Adds `a` unless it is not finite (a degenerate input then contributes nothing rather
/// than poisoning the sum).
#[inline]
pub(crate) fn add_finite<D: Dim>(acc: &mut D, a: D) {
    if a.is_finite() {
        *acc += a;
    }
}

/// Eq. 4 of Kim 2023: airflow, `a = k_air u_i / m_i`, with `u_i` the air velocity at the
/// spark.
///
/// The paper writes `v_i` for the interpolated grid velocity in eq. 4; it is `u_i` in the
/// notation of eqs. 5-6, and that is what this force uses.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct Airflow {
    /// Gain in 1/s (under unit mass). Default 0.5: a spark at rest in air moving at `u`
    /// gains half of `u` of velocity per second, the flame's own time scale;
    /// [`Drag`] then bounds how far the spark runs ahead of the air.
    pub k_air: Real,
}

impl Default for Airflow {
    fn default() -> Self {
        Self { k_air: 0.5 }
    }
}

impl Airflow {
    /// The law for one spark: air velocity `u` at the spark, inverse mass `inv_mass`.
    #[inline]
    #[must_use]
    pub fn acceleration<D: Dim>(&self, u: D, inv_mass: Real) -> D {
        u * (self.k_air * inv_mass)
    }
}

impl Airflow {
    /// Every problem of this force's parameters, each naming its field (the same as
    /// [`SparkForce::validate`], without naming a dimension).
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut p = Vec::new();
        check_coefficient(&mut p, "k_air", self.k_air);
        into_result(p)
    }
}

impl<D: Dim> SparkForce<D> for Airflow {
    fn validate(&self) -> Result<(), Vec<Problem>> {
        Airflow::validate(self)
    }

    fn builtin_law(&self) -> Option<BuiltinLaw> {
        Some(BuiltinLaw::Airflow(*self))
    }

    fn add_accelerations(&self, ctx: &ForceContext<'_, D>, accel: &mut [D]) {
        for_each_item(accel, |i, a| {
            add_finite(a, self.acceleration(ctx.air_velocity[i], ctx.inv_mass[i]));
        });
    }
}

/// Eq. 5 of Kim 2023: drag, `a = -k_drag r^2 |d| d / m_i`, with `d = v_i - u_i` the
/// spark's velocity relative to the air.
///
/// Integrated exactly over the step rather than evaluated at its start, so that a step
/// never reverses the relative velocity whatever `k_drag * dt`: with `c = k_drag r^2 / m`,
/// `dd/dt = -c |d| d` has the solution `d(dt) = d0 / (1 + c |d0| dt)`, and the force adds
/// `(d(dt) - d0) / dt = -d0 c |d0| / (1 + c |d0| dt)`. For small `c |d0| dt` this is the
/// literal law; for large it relaxes `d` toward 0 in one step, never past it. With
/// `dt <= 0` or a non-finite `dt` the force adds nothing. A negative coefficient acts as
/// 0.
///
/// Under unit mass the law makes larger sparks follow the air more closely (`r^2`);
/// under [`MassModel::Physical`](crate::MassModel::Physical) the `r^2 / r^3` makes
/// smaller ones do.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct Drag {
    /// Coefficient in 1/(domain unit)^3 (under unit mass). Default `2e6`: at `r = 0.004`,
    /// `c = k_drag r^2 = 32` per domain unit, so a spark 0.3 units/s off the air relaxes
    /// with a time of `1 / (c |d|) = 0.1 s` (one paper step); at `r = 0.002`, 0.4 s. Drag
    /// this strong is what holds the chaos term of eq. 13 (which adds `phi = 25 %` of a
    /// cool spark's velocity every step) to speeds of the flame's order, and its `r^2`
    /// spreads those speeds by spark size.
    pub k_drag: Real,
}

impl Default for Drag {
    fn default() -> Self {
        Self { k_drag: 2.0e6 }
    }
}

impl Drag {
    /// The law for one spark, integrated over `dt` (see the type's docs): relative
    /// velocity `d = v - u`, radius, inverse mass.
    #[inline]
    #[must_use]
    pub fn acceleration<D: Dim>(&self, d: D, radius: Real, inv_mass: Real, dt: Real) -> D {
        if !(dt > 0.0 && dt.is_finite()) {
            return D::ZERO;
        }
        // `max` maps a NaN coefficient to 0.
        let c = (self.k_drag * radius * radius * inv_mass).max(0.0);
        let x = c * d.length() * dt;
        // Fraction of d removed this step, in [0, 1].
        let frac = if x.is_finite() { x / (1.0 + x) } else { 1.0 };
        -d * (frac / dt)
    }
}

impl Drag {
    /// Every problem of this force's parameters, each naming its field (the same as
    /// [`SparkForce::validate`], without naming a dimension).
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut p = Vec::new();
        check_non_negative(&mut p, "k_drag", self.k_drag);
        into_result(p)
    }
}

impl<D: Dim> SparkForce<D> for Drag {
    fn validate(&self) -> Result<(), Vec<Problem>> {
        Drag::validate(self)
    }

    fn builtin_law(&self) -> Option<BuiltinLaw> {
        Some(BuiltinLaw::Drag(*self))
    }

    fn add_accelerations(&self, ctx: &ForceContext<'_, D>, accel: &mut [D]) {
        let (v, r) = (ctx.sparks.velocities(), ctx.sparks.radii());
        for_each_item(accel, |i, a| {
            let d = v[i] - ctx.air_velocity[i];
            add_finite(a, self.acceleration(d, r[i], ctx.inv_mass[i], ctx.step.dt));
        });
    }
}

/// Eq. 6 of Kim 2023: lift, `a = -k_lift V_i T_i (d x w_i) / m_i`, with `V_i = 4/3 pi r^3`
/// the spark volume, `d = v_i - u_i` and `w_i` the air's curl at the spark.
///
/// In 2D, `d x (w_z z_hat) = w_z (d_y, -d_x)` ([`Dim::cross_curl`](ff_grid::Dim::cross_curl)): the force is
/// perpendicular to the relative velocity, of magnitude `k_lift V_i T_i |d| |w_i| / m_i`,
/// and turns `d` at the rate `k_lift V_i T_i w_i`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct Lift {
    /// Coefficient in 1/(domain unit)^3 (under unit mass). Default `4e5`: at `r = 0.004`,
    /// `V = 2.7e-7` and `k_lift V = 0.11`, so a hot spark's relative velocity turns at
    /// about a tenth of the local vorticity (1 rad/s in a flame eddy with `w ~ 10/s`).
    pub k_lift: Real,
}

impl Default for Lift {
    fn default() -> Self {
        Self { k_lift: 4.0e5 }
    }
}

impl Lift {
    /// The law for one spark: relative velocity `d = v - u`, curl `w`, radius, normalised
    /// temperature `t`, inverse mass.
    #[inline]
    #[must_use]
    pub fn acceleration<D: Dim>(&self, d: D, w: D::Curl, radius: Real, t: Real, inv_mass: Real) -> D {
        D::cross_curl(d, w) * (-self.k_lift * sphere_volume(radius) * t * inv_mass)
    }
}

impl Lift {
    /// Every problem of this force's parameters, each naming its field (the same as
    /// [`SparkForce::validate`], without naming a dimension).
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut p = Vec::new();
        check_coefficient(&mut p, "k_lift", self.k_lift);
        into_result(p)
    }
}

impl<D: Dim> SparkForce<D> for Lift {
    fn validate(&self) -> Result<(), Vec<Problem>> {
        Lift::validate(self)
    }

    fn builtin_law(&self) -> Option<BuiltinLaw> {
        Some(BuiltinLaw::Lift(*self))
    }

    fn add_accelerations(&self, ctx: &ForceContext<'_, D>, accel: &mut [D]) {
        let (v, r, t) = (ctx.sparks.velocities(), ctx.sparks.radii(), ctx.sparks.temperatures());
        for_each_item(accel, |i, a| {
            let d = v[i] - ctx.air_velocity[i];
            add_finite(a, self.acceleration(d, ctx.curl[i], r[i], t[i], ctx.inv_mass[i]));
        });
    }
}

/// Eq. 7 of Kim 2023: static buoyancy, `a = k_buoy T_i y_hat / m_i`, with `T_i` the
/// normalised temperature at the spark. The `kim2017` method's buoyancy.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct Buoyancy {
    /// Upward acceleration at `T_i = 1`, domain units/s^2 (under unit mass). Default 0.3:
    /// a spark in the hottest gas gains 0.3 domain units per second of rise speed per
    /// second, comparable to flame speeds, so buoyancy and airflow are of one order.
    pub k_buoy: Real,
}

impl Default for Buoyancy {
    fn default() -> Self {
        Self { k_buoy: 0.3 }
    }
}

impl Buoyancy {
    /// The law for one spark: normalised temperature `t`, inverse mass.
    #[inline]
    #[must_use]
    pub fn acceleration<D: Dim>(&self, t: Real, inv_mass: Real) -> D {
        D::UP * (self.k_buoy * t * inv_mass)
    }
}

impl Buoyancy {
    /// Every problem of this force's parameters, each naming its field (the same as
    /// [`SparkForce::validate`], without naming a dimension).
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut p = Vec::new();
        check_coefficient(&mut p, "k_buoy", self.k_buoy);
        into_result(p)
    }
}

impl<D: Dim> SparkForce<D> for Buoyancy {
    fn validate(&self) -> Result<(), Vec<Problem>> {
        Buoyancy::validate(self)
    }

    fn builtin_law(&self) -> Option<BuiltinLaw> {
        Some(BuiltinLaw::Buoyancy(*self))
    }

    fn add_accelerations(&self, ctx: &ForceContext<'_, D>, accel: &mut [D]) {
        let t = ctx.sparks.temperatures();
        for_each_item(accel, |i, a| add_finite(a, self.acceleration(t[i], ctx.inv_mass[i])));
    }
}

/// Eqs. 10-11 of Kim 2023: varying buoyancy, `a = k_buoy T_i eta_i y_hat / m_i`, where
/// each spark's lifetime `eta_i` evolves as `d eta/dt = |v_i| - eps_life`, clamped to
/// `[0, eta_max]`.
///
/// Fast sparks gain lifetime (and lift), slow ones lose it and stop rising. The paper
/// writes the update per step, `eta += |v| - eps`; this type reads it as a rate,
/// `eta += dt (|v| - eps_life)`, which is the paper's form at `dt = 1`. To reproduce the
/// literal per-step law at a step `dt` exactly, measure `eta` in steps: keep
/// `eps_life = eps`, and set `eta_max = dt * eta_max_paper`,
/// `k_buoy = k_buoy_paper / dt` and each new spark's `eta = dt * eta_paper`. The defaults
/// are rates, so they mean the same at any `dt`.
///
/// The update runs in [`SparkForce::update_state`]: a NaN lifetime becomes 0, and the
/// result always lies in `[0, eta_max]` (a negative or NaN `eta_max` acts as 0). A new
/// spark with `eta = 1` feels exactly [`Buoyancy`] with the same `k_buoy`.
///
/// The paper uses one symbol `eps` in eqs. 11 and 12; here they are two parameters,
/// `eps_life` and [`SparkVorticity::eps_vort`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct VaryingBuoyancy {
    /// Upward acceleration at `T_i = 1`, `eta_i = 1`, domain units/s^2 (under unit mass).
    /// Default 0.3, as [`Buoyancy`].
    pub k_buoy: Real,
    /// The speed (domain units/s) at which a spark's lifetime holds steady. Default 0.2:
    /// in the lower range of flame speeds, so sparks carried by the flame gain lifetime
    /// and sparks that drift in still air lose it.
    pub eps_life: Real,
    /// Largest lifetime. Default 2.0: a fast spark rises on at most twice the static
    /// buoyancy; at 0.5 units/s it gets from 1 to 2 in about 3 s.
    pub eta_max: Real,
}

impl Default for VaryingBuoyancy {
    fn default() -> Self {
        Self { k_buoy: 0.3, eps_life: 0.2, eta_max: 2.0 }
    }
}

impl VaryingBuoyancy {
    /// The law for one spark: normalised temperature `t`, lifetime `eta`, inverse mass.
    #[inline]
    #[must_use]
    pub fn acceleration<D: Dim>(&self, t: Real, eta: Real, inv_mass: Real) -> D {
        D::UP * (self.k_buoy * t * eta * inv_mass)
    }

    /// Eq. 11 for one spark over `dt`: the new lifetime from the current one and the
    /// spark's speed, always in `[0, eta_max]`. With `dt <= 0` or non-finite the lifetime
    /// is only clamped.
    #[inline]
    #[must_use]
    pub fn updated_eta(&self, eta: Real, speed: Real, dt: Real) -> Real {
        let hi = if self.eta_max >= 0.0 { self.eta_max } else { 0.0 };
        let rate = if dt > 0.0 && dt.is_finite() { dt * (speed - self.eps_life) } else { 0.0 };
        let e = if eta.is_nan() { 0.0 } else { eta } + rate;
        if e.is_nan() { 0.0 } else { e.clamp(0.0, hi) }
    }
}

impl VaryingBuoyancy {
    /// Every problem of this force's parameters, each naming its field (the same as
    /// [`SparkForce::validate`], without naming a dimension).
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut p = Vec::new();
        check_coefficient(&mut p, "k_buoy", self.k_buoy);
        check_non_negative(&mut p, "eps_life", self.eps_life);
        check_non_negative(&mut p, "eta_max", self.eta_max);
        into_result(p)
    }
}

impl<D: Dim> SparkForce<D> for VaryingBuoyancy {
    fn validate(&self) -> Result<(), Vec<Problem>> {
        VaryingBuoyancy::validate(self)
    }

    fn builtin_law(&self) -> Option<BuiltinLaw> {
        Some(BuiltinLaw::VaryingBuoyancy(*self))
    }

    fn update_state(&self, ctx: &ForceContext<'_, D>, state: &mut SparkStateMut<'_>) {
        let v = ctx.sparks.velocities();
        for_each_item(state.eta, |i, e| *e = self.updated_eta(*e, v[i].length(), ctx.step.dt));
    }

    fn add_accelerations(&self, ctx: &ForceContext<'_, D>, accel: &mut [D]) {
        let (t, eta) = (ctx.sparks.temperatures(), ctx.sparks.etas());
        for_each_item(accel, |i, a| {
            add_finite(a, self.acceleration(t[i], eta[i], ctx.inv_mass[i]));
        });
    }
}

/// One spark of a pair, as [`SparkVorticity::acceleration`] reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairMember<D: Dim = D2> {
    /// Position `p`, domain units.
    pub position: D,
    /// Velocity `v`, domain units per second.
    pub velocity: D,
    /// `1 / m`.
    pub inv_mass: Real,
}

/// Eq. 12 of Kim 2023: spark-spark vorticity. For spark `i` and its nearest neighbour `j`
/// within `R_v`,
/// `a = eps_vort (N x w/|w|) rho_i eta_i T_i / m_i = eps_vort sign(w) (N_y, -N_x) rho_i eta_i T_i / m_i`,
/// with `c = (m_i p_i + m_j p_j) / (m_i + m_j)` the pair's centre of mass,
/// `N = normalize(c - p_i)` and `w = ((p_j - p_i) x (v_j - v_i)) / |p_j - p_i|^2` the
/// pair's rotation (the curl estimate at the pair's centre: a vector in 3D, whose unit
/// direction enters `N x w/|w|`; in 2D its sign).
///
/// The force is perpendicular to `N` and at most `eps_vort rho_i eta_i T_i / m_i`: it
/// makes nearby sparks swirl about one another in the sense they already rotate. As `c`
/// lies between `p_i` and `p_j`, `N` points from `i` toward `j` whatever the masses
/// (unless `m_i` is infinite). Zero without a neighbour within `R_v` (inclusive), for
/// coincident positions, or when the pair does not rotate (`w = 0`).
///
/// The paper uses one symbol `eps` in eqs. 11 and 12; here they are two parameters,
/// `eps_vort` and [`VaryingBuoyancy::eps_life`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct SparkVorticity {
    /// Strength, domain units/s^2 (under unit mass). Default 0.5: as [`Buoyancy`]'s
    /// default, so at `eta = T = 1` swirl and rise are of one order.
    pub eps_vort: Real,
    /// `R_v`, the neighbour radius in grid cells (`h = 1 / nx`). Default 2.0: a pair within two cells swirls.
    pub radius_cells: Real,
    /// `rho_i`, a dimensionless density factor shared by all sparks. Default 1.0.
    pub rho: Real,
}

impl Default for SparkVorticity {
    fn default() -> Self {
        Self { eps_vort: 0.5, radius_cells: 2.0, rho: 1.0 }
    }
}

impl SparkVorticity {
    /// The law for spark `me` and its neighbour `other`, with `me`'s lifetime `eta` and
    /// normalised temperature `t`. Does not check the distance (the neighbour search
    /// did).
    #[inline]
    #[must_use]
    pub fn acceleration<D: Dim>(&self, me: PairMember<D>, other: PairMember<D>, eta: Real, t: Real) -> D {
        let dp = other.position - me.position;
        // Only the sign of w matters; |dp|^2 > 0 does not change it.
        let rot = D::cross(dp, other.velocity - me.velocity);
        let rot_len = D::curl_length(rot);
        if rot_len == 0.0 || rot_len.is_nan() || dp == D::ZERO {
            return D::ZERO;
        }
        // c - p_i = (p_j - p_i) m_j / (m_i + m_j) = (p_j - p_i) inv_i / (inv_i + inv_j).
        let total = me.inv_mass + other.inv_mass;
        if total.is_nan() || total <= 0.0 {
            return D::ZERO;
        }
        let n = (dp * (me.inv_mass / total)).normalize_or_zero();
        if n == D::ZERO {
            return D::ZERO;
        }
        let perp = D::cross_unit_curl(n, rot);
        perp * (self.eps_vort * self.rho * eta * t * me.inv_mass)
    }

    /// `R_v` in domain units on `shape`, when it is a positive finite number.
    #[must_use]
    pub fn radius(&self, shape: &GridShape) -> Option<Real> {
        let r = self.radius_cells * shape.h();
        (r > 0.0 && r.is_finite()).then_some(r)
    }
}

impl SparkVorticity {
    /// Every problem of this force's parameters, each naming its field (the same as
    /// [`SparkForce::validate`], without naming a dimension).
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut p = Vec::new();
        check_coefficient(&mut p, "eps_vort", self.eps_vort);
        check_range(&mut p, "radius_cells", self.radius_cells, 0.0, MAX_PAIR_RADIUS_CELLS);
        check_non_negative(&mut p, "rho", self.rho);
        into_result(p)
    }
}

impl<D: Dim> SparkForce<D> for SparkVorticity {
    fn validate(&self) -> Result<(), Vec<Problem>> {
        SparkVorticity::validate(self)
    }

    fn builtin_law(&self) -> Option<BuiltinLaw> {
        Some(BuiltinLaw::SparkVorticity(*self))
    }

    fn neighbour_radius(&self, shape: &GridShape) -> Option<Real> {
        self.radius(shape)
    }

    fn add_accelerations(&self, ctx: &ForceContext<'_, D>, accel: &mut [D]) {
        let Some(radius) = self.radius(ctx.shape()) else {
            return;
        };
        if ctx.nearest.len() != accel.len() {
            return;
        }
        let r2 = radius * radius;
        let s = ctx.sparks;
        let (p, v, eta, t) = (s.positions(), s.velocities(), s.etas(), s.temperatures());
        for_each_item(accel, |i, a| {
            let j = ctx.nearest[i];
            if j == NO_NEIGHBOUR {
                return;
            }
            let j = j as usize;
            // The search may have used a larger radius for another force.
            if (p[j] - p[i]).length_squared() > r2 {
                return;
            }
            let me = PairMember { position: p[i], velocity: v[i], inv_mass: ctx.inv_mass[i] };
            let other = PairMember { position: p[j], velocity: v[j], inv_mass: ctx.inv_mass[j] };
            add_finite(a, self.acceleration(me, other, eta[i], t[i]));
        });
    }
}
/// The name of [`EmberCooling`]'s per-spark column: each spark's own normalised
/// temperature.
pub const EMBER_TEMPERATURE: &str = "ember_temperature";

/// An ember's own temperature (not in the paper, whose forces use the gas temperature
/// `T_i`): each spark carries a normalised temperature of its own, in the column
/// [`EMBER_TEMPERATURE`], that starts at the gas temperature where it is born and relaxes
/// toward the gas temperature around it,
///
/// `dT_e/dt = -(T_e - T_i) (1 + cool_air_boost (1 - T_i)) / time_constant`,
///
/// applied exactly over a step (`T_e = T_i + (T_e - T_i) exp(-rate dt)`): an ember in hot
/// gas keeps glowing, one thrown into cool air dims, the faster the cooler the air. It
/// adds no acceleration; the renderer's `glow` colouring reads the column when it exists,
/// so embers visibly dim as they fly away.
///
/// ```
/// use ff_forces::{D3, EMBER_TEMPERATURE, EmberCooling, SparkForce};
///
/// let cooling = EmberCooling::default();
/// // The same column in either dimension.
/// assert_eq!(SparkForce::<D3>::state_columns(&cooling)[0].name, EMBER_TEMPERATURE);
/// // Half a time constant in cold air (boost 3: four times the rate) from 1.0:
/// let t = cooling.cooled(1.0, 0.0, 0.5 * cooling.time_constant);
/// assert!((t - (-2.0f32).exp()).abs() < 1e-6);
/// // In gas at its own temperature nothing changes.
/// assert_eq!(cooling.cooled(0.7, 0.7, 1.0), 0.7);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct EmberCooling {
    /// Relaxation time toward the gas temperature in the hottest gas, seconds. Default
    /// 1.5. Finite, `> 0`.
    pub time_constant: Real,
    /// How much faster an ember cools in cool air: the rate is multiplied by
    /// `1 + cool_air_boost (1 - T_i)`. Default 3 (four times faster in ambient air).
    /// Finite, `>= 0`.
    pub cool_air_boost: Real,
}

impl Default for EmberCooling {
    fn default() -> Self {
        Self { time_constant: 1.5, cool_air_boost: 3.0 }
    }
}

impl EmberCooling {
    /// The ember temperature after `dt` seconds in gas of normalised temperature `gas`,
    /// from `ember` (see the type's docs).
    #[inline]
    #[must_use]
    pub fn cooled(&self, ember: Real, gas: Real, dt: Real) -> Real {
        let rate = (1.0 + self.cool_air_boost * (1.0 - gas)) / self.time_constant;
        gas + (ember - gas) * (-rate * dt).exp()
    }
}

const EMBER_COLUMNS: [StateColumn; 1] = [StateColumn { name: EMBER_TEMPERATURE, initial: Real::NAN }];

impl EmberCooling {
    /// Every problem of this force's parameters, each naming its field (the same as
    /// [`SparkForce::validate`], without naming a dimension).
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut p = Vec::new();
        check_positive(&mut p, "time_constant", self.time_constant, MAX_COEFFICIENT);
        check_non_negative(&mut p, "cool_air_boost", self.cool_air_boost);
        into_result(p)
    }
}

impl<D: Dim> SparkForce<D> for EmberCooling {
    fn name(&self) -> &str {
        "ember_cooling"
    }

    fn validate(&self) -> Result<(), Vec<Problem>> {
        EmberCooling::validate(self)
    }

    fn state_columns(&self) -> &[StateColumn] {
        &EMBER_COLUMNS
    }

    /// A spark whose ember temperature is not set yet (NaN: born this step) starts at the
    /// gas temperature around it; every other relaxes toward it over the step.
    fn update_state(&self, ctx: &ForceContext<'_, D>, state: &mut SparkStateMut<'_>) {
        let Some(ember) = state.columns.get_mut(EMBER_TEMPERATURE) else { return };
        let (gas, dt) = (ctx.sparks.temperatures(), ctx.step.dt);
        for_each_item(ember, |i, t| {
            *t = if t.is_nan() { gas[i] } else { self.cooled(*t, gas[i], dt) };
        });
    }

    fn add_accelerations(&self, _ctx: &ForceContext<'_, D>, _accel: &mut [D]) {}
}
