//! A steady wind: the scene's `[wind]` table, acting on sparks (here) and on the gas
//! (in the flame, through the same rate).

use ff_grid::problem::{check_range, into_result};
use ff_grid::{Dim, Problem, Real};

use crate::force::{ForceContext, SparkForce};

/// The largest accepted wind speed component, domain units per second (a hundred domain
/// widths a second).
pub const MAX_WIND_SPEED: Real = 100.0;

/// The largest accepted [`Wind::strength`], per second.
pub const MAX_WIND_STRENGTH: Real = 1000.0;

/// A steady wind that carries sparks and gas along its direction.
///
/// Along the wind's direction `w_hat`, a velocity relaxes toward the wind's speed at
/// `strength` per second, `dv/dt = strength ((w - v) . w_hat) w_hat`, applied exactly over
/// a step (the factor `(1 - exp(-strength dt)) / dt`, [`Wind::rate`], stable at any
/// strength). Across it (for a horizontal wind: the rise) nothing changes, so buoyancy
/// still lifts the sparks while the wind drifts them. As a [`SparkForce`] it acts on the
/// sparks; a simulation also hands it to the flame, whose gas relaxes the same way, so a
/// torch in a crosswind leans because of the wind.
///
/// ```
/// use ff_forces::{D2, SparkForce, Wind};
///
/// let wind = Wind { velocity: [0.3, 0.0, 0.0], strength: 0.8 };
/// assert!(wind.is_active() && SparkForce::<D2>::validate(&wind).is_ok());
/// // Per step of 0.1 s, 1 - exp(-0.08) of the gap to the wind speed closes.
/// assert!((wind.rate(0.1) * 0.1 - (1.0 - (-0.08f32).exp())).abs() < 1e-6);
/// let bad = Wind { velocity: [f32::NAN, 0.0, 0.0], strength: -1.0 };
/// assert_eq!(SparkForce::<D2>::validate(&bad).unwrap_err().len(), 2);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct Wind {
    /// Wind velocity `[x, y, z]`, domain units per second (a scene file may give `[x, y]`;
    /// a 2D scene has no z).
    #[cfg_attr(feature = "serde", serde(with = "ff_grid::xyz"))]
    pub velocity: [Real; 3],
    /// Relaxation rate toward the wind speed, per second (0 disables the wind).
    pub strength: Real,
}

impl Default for Wind {
    fn default() -> Self {
        Self { velocity: [0.2, 0.0, 0.0], strength: 1.0 }
    }
}

impl Wind {
    /// Whether the wind does anything.
    #[must_use]
    pub fn is_active(&self) -> bool {
        self.strength > 0.0 && self.velocity.iter().any(|&v| v != 0.0)
    }

    /// The relaxation rate over a step of `dt`, `(1 - exp(-strength dt)) / dt`, per
    /// second (0 for a step that is not positive and finite).
    #[must_use]
    pub fn rate(&self, dt: Real) -> Real {
        if dt > 0.0 && dt.is_finite() { (1.0 - (-self.strength * dt).exp()) / dt } else { 0.0 }
    }

    /// The wind's direction and speed along it, or `None` for a calm wind.
    #[must_use]
    pub fn direction<D: Dim>(&self) -> Option<(D, Real)> {
        let w = D::from_fn(|a| self.velocity[a]);
        let dir = w.normalize_or_zero();
        (dir != D::ZERO).then(|| (dir, w.dot(dir)))
    }
}

impl Wind {
    /// Every problem of this force's parameters, each naming its field (the same as
    /// [`SparkForce::validate`], without naming a dimension).
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut out = Vec::new();
        for (k, &v) in self.velocity.iter().enumerate() {
            check_range(&mut out, format!("velocity[{k}]"), v, -MAX_WIND_SPEED, MAX_WIND_SPEED);
        }
        check_range(&mut out, "strength", self.strength, 0.0, MAX_WIND_STRENGTH);
        into_result(out)
    }
}

impl<D: Dim> SparkForce<D> for Wind {
    fn name(&self) -> &str {
        "wind"
    }

    fn validate(&self) -> Result<(), Vec<Problem>> {
        Wind::validate(self)
    }

    fn builtin_law(&self) -> Option<crate::BuiltinLaw> {
        Some(crate::BuiltinLaw::Wind(*self))
    }

    fn add_accelerations(&self, ctx: &ForceContext<'_, D>, accel: &mut [D]) {
        let Some((dir, along)) = self.direction::<D>() else { return };
        let rate = self.rate(ctx.step.dt);
        let v = ctx.sparks.velocities();
        ff_grid::par::for_each_item(accel, |i, a| *a += dir * (rate * (along - v[i].dot(dir))));
    }
}
