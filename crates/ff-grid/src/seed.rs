//! The one seed mixer of the workspace: SplitMix64 (Steele, Lea & Flood 2014).
//!
//! Every seeded random choice in fireflake (the inlet flicker, emission, the chaos
//! streams) derives its generator state from the scene seed and a counter (a step, a
//! spark id, a source index) through these two functions, so streams are pure functions
//! of their keys: independent of thread count and iteration order.
//!
//! ```
//! use ff_grid::seed::{mix64, splitmix64, SplitMix64, GAMMA};
//!
//! // The published first output of SplitMix64 from state 0.
//! assert_eq!(splitmix64(0), 0xe220_a839_7b1d_cdaf);
//! assert_eq!(splitmix64(7), mix64(7u64.wrapping_add(GAMMA)));
//! let mut g = SplitMix64::new(0);
//! assert_eq!(g.next_u64(), splitmix64(0));
//! ```

/// The golden-ratio increment of SplitMix64, `2^64 / phi`.
pub const GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// The SplitMix64 finaliser: a bijection on `u64` in which every input bit flips each
/// output bit with probability close to 1/2.
#[inline]
#[must_use]
pub const fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// One SplitMix64 step from `state`: `mix64(state + GAMMA)`, the generator's output
/// after one increment. Nesting it (`splitmix64(splitmix64(a) ^ b)`) keys a stream by
/// several numbers, each a bijection of the key when the others are fixed.
#[inline]
#[must_use]
pub const fn splitmix64(state: u64) -> u64 {
    mix64(state.wrapping_add(GAMMA))
}

/// The SplitMix64 generator: `state += GAMMA`, output `mix64(state)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator at `state`.
    #[must_use]
    pub const fn new(state: u64) -> Self {
        Self { state }
    }

    /// The next 64-bit output.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GAMMA);
        mix64(self.state)
    }

    /// Uniform on `[0, 1)` from the top 24 bits of the next output (every value an exact
    /// `f32`).
    #[inline]
    pub fn next_unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
}
