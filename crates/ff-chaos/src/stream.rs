//! Counter-based draws: every random word of a spark at a step is a hash of
//! (scene seed, spark id, step, word index).

use ff_grid::seed::{GAMMA, SplitMix64, mix64};

/// The random draws of spark `spark_id` at step `step` of the scene seeded with `seed`:
/// the source of the Irwin-Hall draws of eq. 14 (Kim 2023) for that spark and step.
///
/// Word `k` of the stream is `mix64(key + (k + 1) GAMMA)`, with the workspace's one
/// SplitMix64 mixer ([`ff_grid::seed`]): the outputs of a [`SplitMix64`] generator started
/// at the spark's `key`, each a pure function of `(seed, spark_id, step, k)`, so a spark's
/// draws never depend on thread count, on iteration order or on which other sparks
/// exist, and no generator state is seeded per spark. The key absorbs the three numbers
/// one at a time through the finaliser, seed first, then step (once per batch: see
/// [`StepStreams`]), then the spark's id; for any two of them fixed, the key is a
/// bijection of the third, so distinct steps (or ids, or seeds) never share a key, and
/// unrelated triples collide with probability about `2^-64`.
///
/// Each 64-bit word gives two 32-bit draws, its high half first
/// ([`SparkStream::next_u32`]).
///
/// The paper seeds one global generator; this per-spark, per-step hashing is the
/// deterministic-parallel reading of it.
///
/// ```
/// use ff_chaos::SparkStream;
///
/// let mut s = SparkStream::new(42, 7, 3);
/// let first = s.next_u32();
/// let second = s.next_u32();
/// // The two halves of word 0, high first; the same triple always gives the same draws.
/// let mut again = SparkStream::new(42, 7, 3);
/// assert_eq!((again.next_u32(), again.next_u32()), (first, second));
/// assert_ne!(SparkStream::new(42, 7, 4).next_u32(), first);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SparkStream {
    words: SplitMix64,
    /// The low half of the last word, not drawn yet.
    low: Option<u32>,
}

impl SparkStream {
    /// The stream of spark `spark_id` at step `step` of the scene seeded `seed`.
    #[must_use]
    pub fn new(seed: u64, spark_id: u64, step: u64) -> Self {
        StepStreams::new(seed, step).spark(spark_id)
    }

    /// The next 32-bit draw: the high half of the next word, then its low half.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        match self.low.take() {
            Some(low) => low,
            None => {
                let w = self.words.next_u64();
                self.low = Some(w as u32);
                (w >> 32) as u32
            }
        }
    }
}

/// What the streams of every spark of one step share: the key of `(seed, step)`,
/// computed once per batch; [`StepStreams::spark`] adds the spark's id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepStreams {
    key: u64,
}

impl StepStreams {
    /// The streams of step `step` of the scene seeded `seed`.
    #[must_use]
    pub const fn new(seed: u64, step: u64) -> Self {
        let seed_key = mix64(seed.wrapping_add(GAMMA));
        Self { key: mix64(seed_key.wrapping_add(GAMMA) ^ step) }
    }

    /// The stream of spark `spark_id` (the same as [`SparkStream::new`]).
    #[inline]
    #[must_use]
    pub fn spark(&self, spark_id: u64) -> SparkStream {
        SparkStream { words: SplitMix64::new(mix64(self.key.wrapping_add(GAMMA) ^ spark_id)), low: None }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn first(seed: u64, id: u64, step: u64) -> u32 {
        SparkStream::new(seed, id, step).next_u32()
    }

    #[test]
    fn each_coordinate_changes_the_stream() {
        let base = first(1, 2, 3);
        assert_ne!(first(0, 2, 3), base);
        assert_ne!(first(1, 0, 3), base);
        assert_ne!(first(1, 2, 0), base);
        // Swapping coordinates is not a symmetry.
        assert_ne!(first(2, 1, 3), base);
        assert_ne!(first(1, 3, 2), base);
        assert_eq!(first(1, 2, 3), base);
    }

    /// Word `k` is `mix64(key + (k + 1) GAMMA)` of the spark's key, high half first: the
    /// definition, spelled out.
    #[test]
    fn words_are_the_hash_of_their_index() {
        let key =
            mix64(mix64(mix64(9u64.wrapping_add(GAMMA)).wrapping_add(GAMMA) ^ 5).wrapping_add(GAMMA) ^ 11);
        let mut s = SparkStream::new(9, 11, 5);
        for k in 1..=4u64 {
            let w = mix64(key.wrapping_add(GAMMA.wrapping_mul(k)));
            assert_eq!(s.next_u32(), (w >> 32) as u32, "word {k}");
            assert_eq!(s.next_u32(), w as u32, "word {k}");
        }
    }

    /// Pinned: these words are what every golden hash of the chaos term rests on.
    #[test]
    fn pinned_draws() {
        let mut s = SparkStream::new(42, 11, 5);
        let draws: Vec<u32> = (0..4).map(|_| s.next_u32()).collect();
        assert_eq!(draws, PINNED);
    }

    const PINNED: [u32; 4] = [0xb3d5_f22e, 0xc831_1e37, 0xfd31_b456, 0x36f5_1e31];
}
