//! A steady wind: the scene's `[wind]` table, acting on sparks (here) and on the gas
//! (in the flame, through the same rate).

use ff_grid::problem::{check_range, into_result};
use ff_grid::{Problem, Real, Vector};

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
/// use ff_forces::{SparkForce, Wind};
///
/// let wind = Wind { velocity: [0.3, 0.0], strength: 0.8 };
/// assert!(wind.is_active() && wind.validate().is_ok());
/// // Per step of 0.1 s, 1 - exp(-0.08) of the gap to the wind speed closes.
/// assert!((wind.rate(0.1) * 0.1 - (1.0 - (-0.08f32).exp())).abs() < 1e-6);
/// let bad = Wind { velocity: [f32::NAN, 0.0], strength: -1.0 };
/// assert_eq!(bad.validate().unwrap_err().len(), 2);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct Wind {
    /// Wind velocity `[x, y]`, domain units per second.
    pub velocity: [Real; 2],
    /// Relaxation rate toward the wind speed, per second (0 disables the wind).
    pub strength: Real,
}

impl Default for Wind {
    fn default() -> Self {
        Self { velocity: [0.2, 0.0], strength: 1.0 }
    }
}

impl Wind {
    /// Whether the wind does anything.
    #[must_use]
    pub fn is_active(&self) -> bool {
        self.strength > 0.0 && Vector::from(self.velocity).length() > 0.0
    }

    /// The relaxation rate over a step of `dt`, `(1 - exp(-strength dt)) / dt`, per
    /// second (0 for a step that is not positive and finite).
    #[must_use]
    pub fn rate(&self, dt: Real) -> Real {
        if dt > 0.0 && dt.is_finite() { (1.0 - (-self.strength * dt).exp()) / dt } else { 0.0 }
    }

    /// The wind's direction and speed along it, or `None` for a calm wind.
    #[must_use]
    pub fn direction(&self) -> Option<(Vector, Real)> {
        let w = Vector::from(self.velocity);
        w.try_normalize().map(|dir| (dir, w.dot(dir)))
    }
}

impl SparkForce for Wind {
    fn name(&self) -> &str {
        "wind"
    }

    fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut out = Vec::new();
        for (k, &v) in self.velocity.iter().enumerate() {
            check_range(&mut out, format!("velocity[{k}]"), v, -MAX_WIND_SPEED, MAX_WIND_SPEED);
        }
        check_range(&mut out, "strength", self.strength, 0.0, MAX_WIND_STRENGTH);
        into_result(out)
    }

    fn add_accelerations(&self, ctx: &ForceContext<'_>, accel: &mut [Vector]) {
        let Some((dir, along)) = self.direction() else { return };
        let rate = self.rate(ctx.step.dt);
        let v = ctx.sparks.velocities();
        ff_grid::par::for_each_item(accel, |i, a| *a += dir * (rate * (along - v[i].dot(dir))));
    }
}
