//! The bounded Irwin-Hall approximation of a unit Gaussian (eqs. 15-16 of Kim 2023).

use ff_grid::Real;

use crate::ChaosError;

/// `2^-24`: turns the top 24 bits of a `u32` into an `f32` on `[0, 1)` exactly.
const U24_TO_UNIT: Real = 1.0 / 16_777_216.0;

/// A uniform draw on `[0, 1)` from the top 24 bits of one `u32` (every value exactly
/// representable in `f32`, so the result is never rounded up to 1).
#[inline]
pub(crate) fn unit_uniform(bits: u32) -> Real {
    (bits >> 8) as Real * U24_TO_UNIT
}

/// The Irwin-Hall Gaussian of eqs. 15-16 of Kim 2023: a sum of `zeta` uniform draws,
/// shifted and scaled to mean 0 and variance 1.
///
/// With `g_add = sqrt(3 zeta)` (eq. 15) and `g_frac = 2 g_add / (zeta nu)` (eq. 15),
/// one sample is (eq. 16)
///
/// ```text
/// g_rand = g_frac * sum_{k=1..zeta} rand() - g_add,   rand() uniform on [0, nu).
/// ```
///
/// **Deviation from the paper's literal text:** the paper writes the sum as
/// `i = 0..zeta`, which is `zeta + 1` terms; its mean would then be
/// `g_add / zeta`, not 0, and its bound not `g_add`. This type sums exactly `zeta` terms,
/// which is what `g_add` and `g_frac` are built for: mean 0, variance 1 and
/// `|g_rand| <= g_add` (see [`IrwinHall::bound`]). Note that `nu` cancels out of the
/// result (`g_frac` divides by it); it is kept because the paper names it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IrwinHall {
    zeta: u32,
    nu: Real,
    g_add: Real,
    g_frac: Real,
}

/// Most uniform draws per sample. Every spark draws `2 zeta` per step, so the bound keeps
/// a step's cost bounded (the paper uses 4; beyond a few dozen the sum is already as
/// close to Gaussian as `f32` shows).
pub const MAX_ZETA: u32 = 1024;

impl IrwinHall {
    /// The distribution of eqs. 15-16 (Kim 2023) with `zeta` uniform draws on `[0, nu)`.
    ///
    /// # Errors
    ///
    /// [`ChaosError::InvalidZeta`] unless `1 <= zeta <= MAX_ZETA`; [`ChaosError::InvalidNu`]
    /// if `nu` is not finite and positive.
    pub fn new(zeta: u32, nu: Real) -> Result<Self, ChaosError> {
        if zeta == 0 || zeta > MAX_ZETA {
            return Err(ChaosError::InvalidZeta(zeta));
        }
        if !(nu.is_finite() && nu > 0.0) {
            return Err(ChaosError::InvalidNu(nu));
        }
        // f64 for the constants, so they are the correctly rounded f32 of the exact value.
        let g_add = (3.0 * f64::from(zeta)).sqrt();
        let g_frac = 2.0 * g_add / (f64::from(zeta) * f64::from(nu));
        let g_frac = g_frac as Real;
        // A very small `nu` can push `g_frac` to infinity; reject it rather than produce NaN.
        if !g_frac.is_finite() {
            return Err(ChaosError::InvalidNu(nu));
        }
        Ok(Self { zeta, nu, g_add: g_add as Real, g_frac })
    }

    /// The number of uniform draws per sample, `zeta` in eqs. 15-16 (Kim 2023).
    #[must_use]
    pub fn zeta(&self) -> u32 {
        self.zeta
    }

    /// The upper end of each uniform draw, `nu` in eq. 16 (Kim 2023).
    #[must_use]
    pub fn nu(&self) -> Real {
        self.nu
    }

    /// The scale `g_frac = 2 g_add / (zeta nu)` of eq. 15 (Kim 2023).
    #[must_use]
    pub fn g_frac(&self) -> Real {
        self.g_frac
    }

    /// The bound `g_add = sqrt(3 zeta)` of eq. 15 (Kim 2023): every sample lies in
    /// `[-g_add, g_add]`.
    #[must_use]
    pub fn bound(&self) -> Real {
        self.g_add
    }

    /// One sample of eq. 16 (Kim 2023), from `zeta` consecutive 32-bit draws of
    /// `next_u32` (each uniform is the top 24 bits of one draw, on `[0, nu)`); the
    /// simulation draws from a [`SparkStream`](crate::SparkStream).
    ///
    /// The result is clamped to `[-g_add, g_add]`; the exact sum never leaves that range,
    /// the clamp only removes a possible one-ulp rounding excess so the bound holds in
    /// floating point too.
    #[inline]
    pub fn sample(&self, mut next_u32: impl FnMut() -> u32) -> Real {
        let mut sum: Real = 0.0;
        for _ in 0..self.zeta {
            sum += self.nu * unit_uniform(next_u32());
        }
        (self.g_frac * sum - self.g_add).clamp(-self.g_add, self.g_add)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SparkStream;

    #[test]
    fn rejects_bad_parameters() {
        assert_eq!(IrwinHall::new(0, 1.0), Err(ChaosError::InvalidZeta(0)));
        assert_eq!(IrwinHall::new(MAX_ZETA + 1, 1.0), Err(ChaosError::InvalidZeta(MAX_ZETA + 1)));
        assert_eq!(IrwinHall::new(u32::MAX, 1.0), Err(ChaosError::InvalidZeta(u32::MAX)));
        assert!(IrwinHall::new(MAX_ZETA, 1.0).is_ok());
        for nu in [0.0, -1.0, Real::INFINITY, Real::NEG_INFINITY] {
            assert_eq!(IrwinHall::new(4, nu), Err(ChaosError::InvalidNu(nu)));
        }
        assert!(matches!(IrwinHall::new(4, Real::NAN), Err(ChaosError::InvalidNu(_))));
        assert!(matches!(IrwinHall::new(4, 1e-45), Err(ChaosError::InvalidNu(_))));
    }

    #[test]
    fn constants_match_eq_15() {
        let d = IrwinHall::new(4, 2.0).unwrap();
        assert_eq!(d.zeta(), 4);
        assert_eq!(d.nu(), 2.0);
        assert!((d.bound() - 12.0_f32.sqrt()).abs() < 1e-6);
        assert!((d.g_frac() - 2.0 * 12.0_f32.sqrt() / 8.0).abs() < 1e-6);
    }

    /// The extremes of the uniform draws map to the extremes of the bound.
    #[test]
    fn extremes_reach_the_bound() {
        for zeta in [1, 2, 4, 12] {
            for nu in [0.5, 1.0, 3.0] {
                let d = IrwinHall::new(zeta, nu).unwrap();
                assert_eq!(d.sample(|| 0), -d.bound());
                let top = d.sample(|| u32::MAX);
                assert!(top <= d.bound());
                assert!(d.bound() - top < 1e-5 * d.bound(), "zeta {zeta} nu {nu}: {top}");
            }
        }
    }

    /// `nu` cancels: the same stream gives (nearly) the same samples at any `nu`.
    #[test]
    fn nu_cancels() {
        let a = IrwinHall::new(4, 1.0).unwrap();
        let b = IrwinHall::new(4, 7.5).unwrap();
        let mut ra = SparkStream::new(1, 2, 3);
        let mut rb = ra;
        for _ in 0..1000 {
            let (x, y) = (a.sample(|| ra.next_u32()), b.sample(|| rb.next_u32()));
            assert!((x - y).abs() < 1e-5, "{x} vs {y}");
        }
    }

    #[test]
    fn uses_zeta_words_per_sample() {
        let d = IrwinHall::new(5, 1.0).unwrap();
        let mut r = SparkStream::new(9, 1, 2);
        let mut reference = r;
        let _ = d.sample(|| r.next_u32());
        for _ in 0..5 {
            let _ = reference.next_u32();
        }
        assert_eq!(r, reference);
    }

    #[test]
    fn unit_uniform_is_half_open() {
        let u = unit_uniform(u32::MAX);
        assert!(u < 1.0);
        assert_eq!(u, 1.0 - U24_TO_UNIT);
    }
}
