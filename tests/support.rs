//! Shared helpers of the cross-crate tests.

use ff_forces::SparkSet;
use ff_sim::Simulation;

/// FNV-1a over little-endian bytes: a stable hash for golden values (no dependency whose
/// output could change with an upgrade).
#[derive(Debug, Clone, Copy)]
pub struct Fnv(pub u64);

impl Default for Fnv {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    /// Mixes bytes in.
    pub fn bytes(&mut self, data: &[u8]) {
        for &b in data {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x100_0000_01b3);
        }
    }

    /// Mixes the bits of floats in.
    pub fn floats(&mut self, data: &[f32]) {
        for x in data {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
}

/// Hash of every spark column.
#[must_use]
pub fn hash_sparks(s: &SparkSet) -> u64 {
    let mut h = Fnv::default();
    for &id in s.ids() {
        h.bytes(&id.to_le_bytes());
    }
    for v in s.positions().iter().chain(s.velocities()) {
        h.floats(&[v.x, v.y]);
    }
    h.floats(s.radii());
    h.floats(s.temperatures());
    h.floats(s.etas());
    h.floats(s.ages());
    h.bytes(&s.kinds().iter().map(|&k| k as u8).collect::<Vec<_>>());
    h.0
}

/// Hash of the flame's fields and the sparks.
#[must_use]
pub fn hash_state(sim: &Simulation) -> u64 {
    let mut h = Fnv::default();
    let f = sim.fluid();
    h.floats(f.velocity().u.as_slice());
    h.floats(f.velocity().v.as_slice());
    h.floats(f.temperature().as_slice());
    h.bytes(&hash_sparks(sim.sparks()).to_le_bytes());
    h.0
}

/// Runs `f` inside a rayon pool of `threads` threads.
pub fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool").install(f)
}
