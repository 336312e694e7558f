//! A steady cross-wind on the sparks: the scene file's `[wind]` table.

use ff_forces::{ForceContext, SparkForce};
use ff_grid::{Real, Vector};
use serde::{Deserialize, Serialize};

/// A steady wind that carries the sparks sideways.
///
/// Along the wind's direction `w_hat`, a spark's velocity relaxes toward the wind's
/// speed at `strength` per second, `dv/dt = strength ((w - v) . w_hat) w_hat`, applied
/// exactly over a step (the factor `(1 - exp(-strength dt)) / dt`, stable at any
/// strength). Across it
/// (for a horizontal wind: the rise) nothing changes, so buoyancy still lifts the
/// sparks while the wind drifts them. The flame's gas does not feel this wind; a scene
/// leans its flame with a sideways source velocity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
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

    /// Every problem of the settings: `(field, problem)`.
    #[must_use]
    pub fn problems(&self) -> Vec<(String, String)> {
        let mut out = Vec::new();
        for (k, v) in self.velocity.iter().enumerate() {
            if !(v.is_finite() && v.abs() <= 100.0) {
                out.push((
                    format!("velocity[{k}]"),
                    format!("must be a finite number in [-100, 100], got {v}"),
                ));
            }
        }
        if !(self.strength.is_finite() && (0.0..=1000.0).contains(&self.strength)) {
            out.push(("strength".into(), format!("must be in [0, 1000], got {}", self.strength)));
        }
        out
    }
}

impl SparkForce for Wind {
    fn name(&self) -> &str {
        "wind"
    }

    fn add_accelerations(&self, ctx: &ForceContext<'_>, accel: &mut [Vector]) {
        let w = Vector::from(self.velocity);
        let Some(dir) = w.try_normalize() else { return };
        let along = w.dot(dir);
        let rate = if ctx.dt > 0.0 { (1.0 - (-self.strength * ctx.dt).exp()) / ctx.dt } else { 0.0 };
        for (a, v) in accel.iter_mut().zip(ctx.sparks.velocities()) {
            *a += dir * (rate * (along - v.dot(dir)));
        }
    }
}
