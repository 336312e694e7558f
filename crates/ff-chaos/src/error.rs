//! The error type of this crate.

use ff_grid::Real;

/// Why a chaotic-advection parameter set was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChaosError {
    /// The Irwin-Hall sum of eq. 16 (Kim 2023) needs at least one uniform draw, and at
    /// most [`MAX_ZETA`](crate::MAX_ZETA).
    #[error(
        "zeta = {0} is invalid: the Irwin-Hall sum needs at least one uniform draw and at most {max}",
        max = crate::MAX_ZETA
    )]
    InvalidZeta(u32),
    /// The upper end `nu` of the uniform draws of eq. 16 (Kim 2023) must be finite and
    /// positive.
    #[error("nu = {0} is invalid: the uniform draws need a finite, positive upper end")]
    InvalidNu(Real),
    /// One or more fields of a [`ChaosConfig`](crate::ChaosConfig) are out of range; each
    /// entry names the field and says what is wrong with it.
    #[error("invalid chaos configuration: {}", ff_grid::problem::join(.0))]
    InvalidConfig(Vec<ff_grid::Problem>),
}
