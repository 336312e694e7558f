//! Emitter parameters and their validation.

use ff_grid::{MAX_COEFFICIENT, Problem, Real};

/// Parameters of spark emission: the energy criterion of eqs. 8-9 of Kim 2023, and the
/// bounds this crate adds where the paper defers to Kim et al. 2017's generation
/// conditions (see the crate documentation).
///
/// `Default` gives the paper's thresholds and the project's defaults for the rest.
/// Check a hand-built configuration with [`EmitterConfig::validate`];
/// [`Emitter::new`](crate::Emitter::new) does so and refuses an invalid one.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct EmitterConfig {
    /// Heat-capacity factor of eq. 8b, `E_t = c_t T`. The paper names it `k_t` as well,
    /// the same symbol as the threshold of eq. 9; here the two are distinct. Default 1.0,
    /// so `E_t` is the grid temperature itself. Finite, `>= 0`.
    pub c_t: Real,
    /// Gas density of eq. 8c, `E_k = 1/2 rho |u|^2`. Default 1.0. Finite, `>= 0`.
    pub rho: Real,
    /// Thermal-energy threshold of eq. 9: a cell is a candidate only where `E_t > k_t`.
    /// Default 2.0 (the paper's value). Finite, `>= 0`.
    pub k_t: Real,
    /// Energy-rate threshold of eq. 9: a cell is a candidate only where `dE/dt > k_e`.
    /// Default 0.6 (the paper's value), in energy units per second. Finite, `>= 0`.
    pub k_e: Real,
    /// Chance that a candidate cell spawns one spark in a step. Not in the paper.
    /// Default 0.05: a flame front of a few hundred candidate cells then asks for about
    /// ten sparks a step, under the default budget. In `[0, 1]`.
    pub probability: Real,
    /// Most sparks spawned in one step. Not in the paper. Default 64 (640 sparks per
    /// second at the paper's `dt = 0.1`). `0` disables emission.
    pub budget_per_step: usize,
    /// Hard cap on live sparks: a step spawns at most `max_live - n_live`. Not in the
    /// paper. Default 20 000, which bounds the spark store's memory whatever the scene.
    /// At most [`MAX_LIVE`].
    pub max_live: usize,
    /// Spread of spawn positions about the cell centre, as a fraction of the cell side:
    /// `0` spawns at the centre, `1` anywhere in the cell. Default 1.0. In `[0, 1]`.
    pub position_jitter: Real,
    /// Largest magnitude of the random part added to the gas velocity at the spawn
    /// point, in domain units per second (uniform over the disc of that radius).
    /// Default 0.05, small against flame speeds of order 1. Finite, `>= 0`.
    pub velocity_jitter: Real,
    /// Smallest spawn radius, in domain units. Default 0.002 (half a cell at 256 cells).
    /// Finite, `> 0` (a spark's mass, where used, is proportional to `r^3`).
    pub radius_min: Real,
    /// Largest spawn radius, in domain units; radii are uniform on
    /// `[radius_min, radius_max]`. Default 0.006. Finite, `>= radius_min`.
    pub radius_max: Real,
    /// Initial lifetime `eta` of eq. 11 (the factor of the varying buoyancy of eq. 10).
    /// Default 1.0, so a new spark starts with the static buoyancy of eq. 7.
    /// Finite, `>= 0`.
    pub eta_init: Real,
}

impl Default for EmitterConfig {
    fn default() -> Self {
        Self {
            c_t: 1.0,
            rho: 1.0,
            k_t: 2.0,
            k_e: 0.6,
            probability: 0.05,
            budget_per_step: 64,
            max_live: 20_000,
            position_jitter: 1.0,
            velocity_jitter: 0.05,
            radius_min: 0.002,
            radius_max: 0.006,
            eta_init: 1.0,
        }
    }
}

/// The largest accepted [`EmitterConfig::max_live`]: five million sparks, about 0.5 GB
/// of spark columns and per-step scratch. A larger cap is refused before anything is
/// allocated (spark indices are `u32` throughout the step, far above this).
pub const MAX_LIVE: usize = 5_000_000;

/// Pushes a problem unless `value` is finite and at least `min`.
fn check_min(problems: &mut Vec<Problem>, field: &'static str, value: Real, min: Real) {
    if !value.is_finite() {
        problems.push(Problem::new(field, format!("must be finite, got {value}")));
    } else if value < min {
        let bound = if min == 0.0 { "non-negative".to_owned() } else { format!(">= {min}") };
        problems.push(Problem::new(field, format!("must be {bound}, got {value}")));
    } else if value > MAX_COEFFICIENT {
        problems.push(Problem::new(field, format!("must be at most {MAX_COEFFICIENT:e}, got {value}")));
    }
}

/// Pushes a problem unless `value` lies in `[0, 1]`.
fn check_unit(problems: &mut Vec<Problem>, field: &'static str, value: Real) {
    if !(0.0..=1.0).contains(&value) {
        problems.push(Problem::new(field, format!("must be in [0, 1], got {value}")));
    }
}

impl EmitterConfig {
    /// Checks every field and returns every problem found, not only the first.
    ///
    /// Rules: `c_t`, `rho`, `k_t`, `k_e`, `velocity_jitter`, `eta_init` finite and
    /// non-negative; `probability` and `position_jitter` in `[0, 1]`; `radius_min` finite
    /// and positive; `radius_max` finite and `>= radius_min`; every real at most
    /// [`MAX_COEFFICIENT`]; `max_live` at most [`MAX_LIVE`] (`0` disables emission, as
    /// does a zero budget).
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut p = Vec::new();
        check_min(&mut p, "c_t", self.c_t, 0.0);
        check_min(&mut p, "rho", self.rho, 0.0);
        check_min(&mut p, "k_t", self.k_t, 0.0);
        check_min(&mut p, "k_e", self.k_e, 0.0);
        check_unit(&mut p, "probability", self.probability);
        check_unit(&mut p, "position_jitter", self.position_jitter);
        check_min(&mut p, "velocity_jitter", self.velocity_jitter, 0.0);
        if !self.radius_min.is_finite() {
            p.push(Problem::new("radius_min", format!("must be finite, got {}", self.radius_min)));
        } else if self.radius_min <= 0.0 {
            p.push(Problem::new("radius_min", format!("must be positive, got {}", self.radius_min)));
        }
        if !self.radius_max.is_finite() {
            p.push(Problem::new("radius_max", format!("must be finite, got {}", self.radius_max)));
        } else if self.radius_min.is_finite() && self.radius_max < self.radius_min {
            p.push(Problem::new(
                "radius_max",
                format!("must be >= radius_min ({}), got {}", self.radius_min, self.radius_max),
            ));
        }
        check_min(&mut p, "eta_init", self.eta_init, 0.0);
        if self.max_live > MAX_LIVE {
            p.push(Problem::new("max_live", format!("must be at most {MAX_LIVE}, got {}", self.max_live)));
        }
        ff_grid::problem::into_result(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fields(r: Result<(), Vec<Problem>>) -> Vec<String> {
        r.err().unwrap_or_default().into_iter().map(|p| p.path).collect()
    }

    #[test]
    fn default_is_valid() {
        assert_eq!(EmitterConfig::default().validate(), Ok(()));
    }

    #[test]
    fn reports_every_problem_with_its_field() {
        let c = EmitterConfig { k_e: Real::NAN, probability: -0.1, ..EmitterConfig::default() };
        let problems = c.validate().unwrap_err();
        let names: Vec<_> = problems.iter().map(|p| p.path.as_str()).collect();
        assert_eq!(names, ["k_e", "probability"]);
        assert!(problems[0].message.contains("finite"), "{}", problems[0]);
        assert!(problems[1].message.contains("[0, 1]"), "{}", problems[1]);
    }

    #[test]
    fn each_rule_names_its_field() {
        let d = EmitterConfig::default();
        let cases: [(EmitterConfig, &str); 14] = [
            (EmitterConfig { c_t: -1.0, ..d }, "c_t"),
            (EmitterConfig { rho: Real::INFINITY, ..d }, "rho"),
            (EmitterConfig { k_t: -0.5, ..d }, "k_t"),
            (EmitterConfig { k_e: -0.5, ..d }, "k_e"),
            (EmitterConfig { probability: 1.5, ..d }, "probability"),
            (EmitterConfig { probability: Real::NAN, ..d }, "probability"),
            (EmitterConfig { position_jitter: 2.0, ..d }, "position_jitter"),
            (EmitterConfig { velocity_jitter: -0.01, ..d }, "velocity_jitter"),
            (EmitterConfig { radius_min: 0.0, ..d }, "radius_min"),
            (EmitterConfig { radius_min: Real::NAN, ..d }, "radius_min"),
            (EmitterConfig { radius_max: Real::NAN, ..d }, "radius_max"),
            (EmitterConfig { radius_min: 0.01, radius_max: 0.005, ..d }, "radius_max"),
            (EmitterConfig { eta_init: -1.0, ..d }, "eta_init"),
            (EmitterConfig { eta_init: Real::NEG_INFINITY, ..d }, "eta_init"),
        ];
        for (c, name) in cases {
            assert_eq!(fields(c.validate()), [name], "{c:?}");
        }
    }

    #[test]
    fn many_problems_at_once() {
        let c = EmitterConfig {
            c_t: Real::NAN,
            rho: -1.0,
            k_t: Real::NAN,
            k_e: Real::NAN,
            probability: 2.0,
            position_jitter: -1.0,
            velocity_jitter: Real::NAN,
            radius_min: -1.0,
            radius_max: -2.0,
            eta_init: Real::NAN,
            ..EmitterConfig::default()
        };
        let names = fields(c.validate());
        assert_eq!(names.len(), 10, "{names:?}");
    }

    #[test]
    fn edge_values_are_accepted() {
        let c = EmitterConfig {
            c_t: 0.0,
            rho: 0.0,
            k_t: 0.0,
            k_e: 0.0,
            probability: 1.0,
            budget_per_step: 0,
            max_live: 0,
            position_jitter: 0.0,
            velocity_jitter: 0.0,
            radius_min: 0.01,
            radius_max: 0.01,
            eta_init: 0.0,
        };
        assert_eq!(c.validate(), Ok(()));
    }
}
