//! The per-step random stream and the few draws emission needs.

use ff_grid::seed::splitmix64;
use ff_grid::{Dim, Real, Vector, Vector3};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The generator of one emission step.
pub(crate) type StepRng = Xoshiro256PlusPlus;

/// Domain separation, so that the emission stream of `(seed, step)` differs from any
/// other crate's stream built by mixing the same two numbers.
const EMIT_STREAM: u64 = 0x656D_6974_5F66_6631; // "emit_ff1"

/// A 64-bit key for `(seed, step)`: nested SplitMix64, so neighbouring seeds and steps
/// give unrelated keys and `(a, b)` and `(b, a)` differ.
#[inline]
#[must_use]
pub(crate) const fn mix(seed: u64, step: u64) -> u64 {
    splitmix64(splitmix64(seed ^ EMIT_STREAM) ^ step)
}

/// The generator for emission step `step` of a scene seeded with `seed`.
#[must_use]
pub(crate) fn step_rng(seed: u64, step: u64) -> StepRng {
    // `seed_from_u64` expands the key through SplitMix64 into the 256-bit state.
    StepRng::seed_from_u64(mix(seed, step))
}

/// Uniform on `[0, 1)`, from the top 24 bits of one 32-bit draw (every value is an
/// exact `f32`, and 1.0 is never returned).
#[inline]
pub(crate) fn unit(rng: &mut StepRng) -> Real {
    const SCALE: Real = 1.0 / (1u32 << 24) as Real;
    (rng.next_u32() >> 8) as Real * SCALE
}

/// Uniform on `[-1/2, 1/2)`.
#[inline]
pub(crate) fn centred(rng: &mut StepRng) -> Real {
    unit(rng) - 0.5
}

/// Uniform index in `lo..hi` (`lo < hi`), by Lemire's multiply-shift on a 64-bit draw.
/// The bias is below `(hi - lo) / 2^64`, far beneath anything a spark budget can see.
#[inline]
pub(crate) fn index(rng: &mut StepRng, lo: usize, hi: usize) -> usize {
    debug_assert!(lo < hi);
    let span = (hi - lo) as u128;
    lo + ((u128::from(rng.next_u64()) * span) >> 64) as usize
}

/// Uniform on the disc of radius `r` about the origin (magnitude at most `r`, up to one
/// rounding).
#[inline]
pub(crate) fn in_disc(rng: &mut StepRng, r: Real) -> Vector {
    let angle = unit(rng) * std::f32::consts::TAU;
    let mag = r * unit(rng).sqrt();
    let (s, c) = angle.sin_cos();
    Vector::new(mag * c, mag * s)
}

/// A point uniform in the ball of radius `r` (three draws: height, angle, radius).
#[inline]
pub(crate) fn in_ball(rng: &mut StepRng, r: Real) -> Vector3 {
    let z = 2.0 * unit(rng) - 1.0;
    let angle = unit(rng) * std::f32::consts::TAU;
    let mag = r * unit(rng).cbrt();
    let ring = (1.0 - z * z).max(0.0).sqrt();
    let (s, c) = angle.sin_cos();
    Vector3::new(ring * c, ring * s, z) * mag
}

/// The random part of a spawn velocity: uniform in the disc (2D) or ball (3D) of radius `r`.
#[inline]
pub(crate) fn kick<D: Dim>(rng: &mut StepRng, r: Real) -> D {
    if D::DIM == 2 { D::from_vec3(in_disc(rng, r).extend(0.0)) } else { D::from_vec3(in_ball(rng, r)) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mix_separates_neighbours_and_orders() {
        let base = mix(7, 100);
        assert_ne!(base, mix(8, 100));
        assert_ne!(base, mix(7, 101));
        assert_ne!(mix(3, 5), mix(5, 3));
        // Neighbouring keys differ in about half their bits.
        let d = (mix(0, 0) ^ mix(0, 1)).count_ones();
        assert!((16..=48).contains(&d), "{d} bits differ");
    }

    #[test]
    fn draws_stay_in_range() {
        let mut rng = step_rng(1, 2);
        for _ in 0..10_000 {
            let u = unit(&mut rng);
            assert!((0.0..1.0).contains(&u));
            let c = centred(&mut rng);
            assert!((-0.5..0.5).contains(&c));
            let i = index(&mut rng, 3, 10);
            assert!((3..10).contains(&i));
            let v = in_disc(&mut rng, 0.25);
            assert!(v.length() <= 0.25 * (1.0 + 1e-6), "{v}");
        }
    }

    #[test]
    fn index_covers_its_range_evenly() {
        let mut rng = step_rng(9, 9);
        let mut counts = [0usize; 5];
        let n = 50_000;
        for _ in 0..n {
            counts[index(&mut rng, 0, 5)] += 1;
        }
        for c in counts {
            let expected = n / 5;
            assert!(c.abs_diff(expected) < expected / 20, "{counts:?}");
        }
    }
}
