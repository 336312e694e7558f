//! The parameters of the chaotic-advection term (eq. 13 of Kim 2023 and the `delta`
//! rules that go with it).

use ff_grid::{MAX_COEFFICIENT, Problem, Real};

use crate::{IrwinHall, MAX_ZETA};

/// The parameters of the chaotic-advection term `s_i = phi (1 - T_i) v_i + delta g_i`
/// (eq. 13 of Kim 2023). [`Default`] gives the paper's values.
///
/// `delta` follows the paper's rule (see [`ChaosConfig::delta`]): [`delta_fast`] for a
/// spark faster than [`speed_threshold`], else [`delta_slow`] for one accelerating harder
/// than [`accel_threshold`], else 0.
///
/// [`delta_fast`]: ChaosConfig::delta_fast
/// [`delta_slow`]: ChaosConfig::delta_slow
/// [`speed_threshold`]: ChaosConfig::speed_threshold
/// [`accel_threshold`]: ChaosConfig::accel_threshold
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct ChaosConfig {
    /// `phi` of eq. 13 (Kim 2023): how much of its own velocity a cool spark adds again.
    /// Paper value 0.25.
    pub phi: Real,
    /// `zeta` of eqs. 15-16 (Kim 2023): uniform draws per Irwin-Hall sample. Paper value 4.
    pub zeta: u32,
    /// `nu` of eq. 16 (Kim 2023): the upper end of each uniform draw. Paper value 1. It
    /// cancels out of the samples (see [`IrwinHall`]).
    pub nu: Real,
    /// `delta` of eq. 13 (Kim 2023) for a spark with `|v| > speed_threshold`. Paper value 50.
    pub delta_fast: Real,
    /// The speed above which [`delta_fast`](ChaosConfig::delta_fast) applies, in domain
    /// units per second. Paper value 0.1.
    pub speed_threshold: Real,
    /// `delta` of eq. 13 (Kim 2023) for a spark that is not fast but has
    /// `|a| > accel_threshold`. Paper value 5.
    pub delta_slow: Real,
    /// The acceleration above which [`delta_slow`](ChaosConfig::delta_slow) applies, in
    /// domain units per second squared. Paper value 0.2.
    pub accel_threshold: Real,
}

impl Default for ChaosConfig {
    /// The values of Kim 2023 (eqs. 13-16 and the text around them).
    fn default() -> Self {
        Self {
            phi: 0.25,
            zeta: 4,
            nu: 1.0,
            delta_fast: 50.0,
            speed_threshold: 0.1,
            delta_slow: 5.0,
            accel_threshold: 0.2,
        }
    }
}

impl ChaosConfig {
    /// The `delta` of eq. 13 (Kim 2023) for a spark of speed `|v|` and acceleration
    /// magnitude `|a|` (this step's): `delta_fast` if `speed > speed_threshold`, else
    /// `delta_slow` if `accel > accel_threshold`, else 0. Both comparisons are strict, and
    /// a NaN input fails them.
    #[inline]
    #[must_use]
    pub fn delta(&self, speed: Real, accel: Real) -> Real {
        if speed > self.speed_threshold {
            self.delta_fast
        } else if accel > self.accel_threshold {
            self.delta_slow
        } else {
            0.0
        }
    }

    /// Checks every field; on failure, returns each bad field's name with what is wrong.
    ///
    /// `phi`, the two `delta`s and the two thresholds must be finite and non-negative;
    /// `zeta` and `nu` must make a valid [`IrwinHall`] (eqs. 15-16 of Kim 2023):
    /// `1 <= zeta <=` [`MAX_ZETA`], `nu` finite and positive.
    ///
    /// # Errors
    ///
    /// Every bad field, in field order, each a [`Problem`] naming it.
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut problems = Vec::new();
        let mut non_negative = |name: &'static str, value: Real| {
            if !value.is_finite() {
                problems.push(Problem::new(name, format!("{value} is not finite")));
            } else if value < 0.0 {
                problems.push(Problem::new(name, format!("{value} is negative")));
            } else if value > MAX_COEFFICIENT {
                problems
                    .push(Problem::new(name, format!("must be at most {MAX_COEFFICIENT:e}, got {value}")));
            }
        };
        non_negative("phi", self.phi);
        non_negative("delta_fast", self.delta_fast);
        non_negative("speed_threshold", self.speed_threshold);
        non_negative("delta_slow", self.delta_slow);
        non_negative("accel_threshold", self.accel_threshold);
        if self.zeta == 0 || self.zeta > MAX_ZETA {
            problems.push(Problem::new("zeta", format!("must be in 1..={MAX_ZETA}, got {}", self.zeta)));
        }
        if IrwinHall::new(self.zeta.clamp(1, MAX_ZETA), self.nu).is_err() {
            problems.push(Problem::new(
                "nu",
                format!("{} is not a finite, positive (and not tiny) number", self.nu),
            ));
        }
        ff_grid::problem::into_result(problems)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_the_paper_and_valid() {
        let c = ChaosConfig::default();
        assert_eq!(c.phi, 0.25);
        assert_eq!(c.zeta, 4);
        assert_eq!(c.nu, 1.0);
        assert_eq!((c.delta_fast, c.speed_threshold), (50.0, 0.1));
        assert_eq!((c.delta_slow, c.accel_threshold), (5.0, 0.2));
        assert_eq!(c.validate(), Ok(()));
    }

    #[test]
    fn delta_rules() {
        let c = ChaosConfig::default();
        assert_eq!(c.delta(0.5, 0.0), 50.0);
        assert_eq!(c.delta(0.5, 10.0), 50.0);
        assert_eq!(c.delta(0.05, 0.3), 5.0);
        assert_eq!(c.delta(0.05, 0.1), 0.0);
        // Strict thresholds.
        assert_eq!(c.delta(0.1, 0.2), 0.0);
        assert_eq!(c.delta(0.1, 0.3), 5.0);
        assert_eq!(c.delta(Real::NAN, Real::NAN), 0.0);
    }

    #[test]
    fn validate_names_every_bad_field() {
        let c = ChaosConfig {
            phi: Real::NAN,
            zeta: 0,
            nu: -1.0,
            delta_fast: -50.0,
            speed_threshold: Real::INFINITY,
            delta_slow: 5.0,
            accel_threshold: -0.2,
        };
        let names: Vec<_> = c.validate().unwrap_err().into_iter().map(|p| p.path).collect();
        assert_eq!(names, ["phi", "delta_fast", "speed_threshold", "accel_threshold", "zeta", "nu"]);
    }

    #[test]
    fn validate_bounds_zeta() {
        let with = |zeta| ChaosConfig { zeta, ..ChaosConfig::default() }.validate();
        assert_eq!(with(MAX_ZETA), Ok(()));
        for zeta in [MAX_ZETA + 1, u32::MAX] {
            let problems = with(zeta).unwrap_err();
            assert_eq!(problems.len(), 1, "{problems:?}");
            assert_eq!(problems[0].path, "zeta");
            assert!(problems[0].message.contains(&zeta.to_string()), "{problems:?}");
        }
    }

    #[test]
    fn validate_accepts_zero_terms() {
        let c = ChaosConfig {
            phi: 0.0,
            delta_fast: 0.0,
            delta_slow: 0.0,
            speed_threshold: 0.0,
            accel_threshold: 0.0,
            ..ChaosConfig::default()
        };
        assert_eq!(c.validate(), Ok(()));
    }
}
