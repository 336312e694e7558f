//! Counter-based seeding: one independent random stream per (scene seed, spark, step).

use rand::SeedableRng;
use rand_xoshiro::Xoshiro128PlusPlus;

use ff_grid::seed::{GAMMA, mix64};

/// The random stream of spark `spark_id` at step `step` of the scene seeded with `seed`:
/// the source of the two Irwin-Hall draws of eq. 14 (Kim 2023) for that spark and step.
///
/// The generator's state is a pure function of the triple, so a spark's draws never
/// depend on thread count, on iteration order or on which other sparks exist. The three
/// numbers are absorbed one at a time into a 64-bit key through the SplitMix64
/// finalizer; for any two of them fixed, the key is a bijection of the third, so
/// distinct steps (or ids, or seeds) never share a key, and unrelated triples collide
/// with probability about `2^-64`. Two further SplitMix64 outputs of the key fill the
/// 128-bit xoshiro128++ state (little-endian, through
/// [`SeedableRng::from_seed`]; the all-zero state is unreachable in practice and
/// remapped by `rand_xoshiro` anyway).
///
/// The paper seeds one global generator; this per-spark, per-step seeding is the
/// deterministic-parallel reading of it.
#[must_use]
pub fn spark_rng(seed: u64, spark_id: u64, step: u64) -> Xoshiro128PlusPlus {
    spark_rng_from_key(seed_key(seed), spark_id, step)
}

/// The first absorption of [`spark_rng`]: the key of the scene seed alone, the same for
/// every spark and step (computed once per batch).
#[inline]
#[must_use]
pub(crate) const fn seed_key(seed: u64) -> u64 {
    mix64(seed.wrapping_add(GAMMA))
}

/// [`spark_rng`] from a precomputed [`seed_key`]: the same stream, bit for bit.
#[inline]
#[must_use]
pub(crate) fn spark_rng_from_key(seed_key: u64, spark_id: u64, step: u64) -> Xoshiro128PlusPlus {
    let mut key = mix64(seed_key.wrapping_add(GAMMA) ^ spark_id);
    key = mix64(key.wrapping_add(GAMMA) ^ step);
    let lo = mix64(key.wrapping_add(GAMMA));
    let hi = mix64(key.wrapping_add(GAMMA.wrapping_mul(2)));
    let mut bytes = [0u8; 16];
    bytes[..8].copy_from_slice(&lo.to_le_bytes());
    bytes[8..].copy_from_slice(&hi.to_le_bytes());
    Xoshiro128PlusPlus::from_seed(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn each_coordinate_changes_the_stream() {
        let base = spark_rng(1, 2, 3).next_u64();
        assert_ne!(spark_rng(0, 2, 3).next_u64(), base);
        assert_ne!(spark_rng(1, 0, 3).next_u64(), base);
        assert_ne!(spark_rng(1, 2, 0).next_u64(), base);
        // Swapping coordinates is not a symmetry.
        assert_ne!(spark_rng(2, 1, 3).next_u64(), base);
        assert_ne!(spark_rng(1, 3, 2).next_u64(), base);
        assert_eq!(spark_rng(1, 2, 3).next_u64(), base);
    }
}
