//! The one parallel loop shape every per-spark pass uses.

use rayon::prelude::*;

/// Sparks per parallel work item. Fixed, so that the split of the work never depends on
/// the number of threads.
pub const CHUNK: usize = 4096;

/// Below this many sparks a pass runs sequentially on the calling thread (spawning rayon
/// work costs more than it saves).
pub const PAR_THRESHOLD: usize = 2 * CHUNK;

/// Calls `f(i, &mut out[i])` for every `i`, in parallel over fixed chunks of [`CHUNK`]
/// sparks once `out` has at least [`PAR_THRESHOLD`] elements.
///
/// Each call sees only its own output element, so a pass written with it gives the same
/// bits on any number of threads. Runs on the current rayon pool (use
/// `ThreadPool::install` to choose one). The built-in forces use it; custom forces may.
pub fn for_each_spark<T, F>(out: &mut [T], f: F)
where
    T: Send,
    F: Fn(usize, &mut T) + Sync,
{
    if out.len() < PAR_THRESHOLD {
        for (i, o) in out.iter_mut().enumerate() {
            f(i, o);
        }
    } else {
        out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, chunk)| {
            let base = c * CHUNK;
            for (k, o) in chunk.iter_mut().enumerate() {
                f(base + k, o);
            }
        });
    }
}
