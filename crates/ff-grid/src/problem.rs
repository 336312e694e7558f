//! The one shape of a validation problem in the workspace, and the checks that make one.
//!
//! Every configuration of every fireflake crate validates with
//! `validate(&self) -> Result<(), Vec<Problem>>`: each [`Problem`] names the offending
//! field by its dotted path (`dt`, `sources[0].region.radius`) and says what is wrong.
//! A configuration nested in another is validated by its own `validate` and its problems
//! are [`Problem::under`] the parent's key, so a scene reports `fluid.dt` and
//! `forces.drag.k_drag` without any crate knowing where it is nested.
//!
//! ```
//! use ff_grid::problem::{Problem, check_range};
//!
//! let mut problems = Vec::new();
//! check_range(&mut problems, "dt", f32::NAN, 0.0, 1.0);
//! let problems: Vec<Problem> = problems.into_iter().map(|p| p.under("fluid")).collect();
//! assert_eq!(problems[0].path, "fluid.dt");
//! assert_eq!(problems[0].to_string(), "fluid.dt: must be a finite number, got NaN");
//! ```

use std::fmt;

use crate::math::Real;

/// The largest magnitude any coefficient of a scene may take (rates, gains, densities,
/// temperatures, velocities), `1e12`.
///
/// Far beyond any physical value in the domain's units (the default drag coefficient is
/// `2e6`): the bound exists so that a typo is a named error rather than an overflow far
/// into a run. Settings with a tighter natural range (a probability, `dt`, a radius in
/// cells) state their own.
pub const MAX_COEFFICIENT: Real = 1e12;

/// One problem of a configuration: the dotted path of the field and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Problem {
    /// Dotted path of the offending field, e.g. `fluid.sources[1].region.radius`.
    pub path: String,
    /// What is wrong with its value.
    pub message: String,
}

impl Problem {
    /// A problem of the field at `path`.
    #[must_use]
    pub fn new(path: impl Into<String>, message: impl Into<String>) -> Self {
        Self { path: path.into(), message: message.into() }
    }

    /// The same problem seen from the table `parent` that holds the field:
    /// `dt` under `fluid` is `fluid.dt`.
    #[must_use]
    pub fn under(mut self, parent: &str) -> Self {
        self.path = if self.path.is_empty() { parent.to_owned() } else { format!("{parent}.{}", self.path) };
        self
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path, self.message)
    }
}

/// `Ok` when `problems` is empty, else `Err(problems)`: the tail of every `validate`.
pub fn into_result(problems: Vec<Problem>) -> Result<(), Vec<Problem>> {
    if problems.is_empty() { Ok(()) } else { Err(problems) }
}

/// Adds the problems of a part of a configuration to `out`, each [`Problem::under`] the
/// part's key: how a parent validates its nested parts.
///
/// ```
/// use ff_grid::problem::{Problem, nest};
///
/// let mut out = Vec::new();
/// nest(&mut out, "drag", Err(vec![Problem::new("k_drag", "is negative")]));
/// nest(&mut out, "lift", Ok(()));
/// assert_eq!(out, [Problem::new("drag.k_drag", "is negative")]);
/// ```
pub fn nest(out: &mut Vec<Problem>, key: &str, part: Result<(), Vec<Problem>>) {
    if let Err(problems) = part {
        out.extend(problems.into_iter().map(|p| p.under(key)));
    }
}

/// Problems joined by `; `, for an error message.
#[must_use]
pub fn join(problems: &[Problem]) -> String {
    problems.iter().map(ToString::to_string).collect::<Vec<_>>().join("; ")
}

/// Records a problem for `path` unless `x` is finite and within `[lo, hi]`.
pub fn check_range(out: &mut Vec<Problem>, path: impl Into<String>, x: Real, lo: Real, hi: Real) {
    if !x.is_finite() {
        out.push(Problem::new(path, format!("must be a finite number, got {x}")));
    } else if x < lo || x > hi {
        out.push(Problem::new(path, format!("must be in [{lo}, {hi}], got {x}")));
    }
}

/// Records a problem for `path` unless `x` is finite, `> 0` and at most `hi`.
pub fn check_positive(out: &mut Vec<Problem>, path: impl Into<String>, x: Real, hi: Real) {
    if x.is_finite() && x > 0.0 {
        check_range(out, path, x, 0.0, hi);
    } else {
        out.push(Problem::new(path, format!("must be a finite number > 0, got {x}")));
    }
}

/// Records a problem for `path` unless `x` is a finite coefficient of magnitude at most
/// [`MAX_COEFFICIENT`] (any sign).
pub fn check_coefficient(out: &mut Vec<Problem>, path: impl Into<String>, x: Real) {
    check_range(out, path, x, -MAX_COEFFICIENT, MAX_COEFFICIENT);
}

/// Records a problem for `path` unless `x` is finite, `>= 0` and at most
/// [`MAX_COEFFICIENT`].
pub fn check_non_negative(out: &mut Vec<Problem>, path: impl Into<String>, x: Real) {
    check_range(out, path, x, 0.0, MAX_COEFFICIENT);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_name_the_path_and_the_value() {
        let mut p = Vec::new();
        check_range(&mut p, "a", 2.0, 0.0, 1.0);
        check_positive(&mut p, "b", 0.0, 1.0);
        check_coefficient(&mut p, "c", 1e13);
        check_non_negative(&mut p, "d", -1.0);
        check_range(&mut p, "ok", 0.5, 0.0, 1.0);
        check_coefficient(&mut p, "ok", -MAX_COEFFICIENT);
        let paths: Vec<&str> = p.iter().map(|p| p.path.as_str()).collect();
        assert_eq!(paths, ["a", "b", "c", "d"]);
        assert!(p[0].message.contains('2'), "{}", p[0]);
        assert_eq!(p[1].to_string(), "b: must be a finite number > 0, got 0");
        assert_eq!(into_result(Vec::new()), Ok(()));
        assert_eq!(join(&p[..2]), "a: must be in [0, 1], got 2; b: must be a finite number > 0, got 0");
    }

    #[test]
    fn under_prefixes_the_parent() {
        let p = Problem::new("sources[0].radius", "x").under("fluid").under("scene");
        assert_eq!(p.path, "scene.fluid.sources[0].radius");
        assert_eq!(Problem::new("", "x").under("wind").path, "wind");
    }
}
