//! Deterministic data-parallel helpers over the rows of padded grid vectors.
//!
//! Every kernel of the fluid step writes each output value from inputs that no other task
//! writes, so running its rows in any order, on any number of threads, gives the same bits.
//! Reductions are the one place order matters: they sum fixed blocks of rows (the block
//! size never depends on the thread count) and then add the block sums in order.

use rayon::prelude::*;

/// Grids with fewer cells than this run their kernels on the calling thread; the work is
/// too small to pay for task hand-off.
pub(crate) const PAR_MIN_CELLS: usize = 32 * 1024;

/// Whether a kernel over `cells` values should fan out to the thread pool. Sequential
/// below [`PAR_MIN_CELLS`] and on a one-thread pool (no hand-off cost); both paths
/// compute exactly the same values.
#[inline]
pub(crate) fn parallel(cells: usize) -> bool {
    cells >= PAR_MIN_CELLS && rayon::current_num_threads() > 1
}

/// Rows per reduction block. Fixed, so the order of floating-point additions is too.
pub(crate) const ROWS_PER_BLOCK: usize = 8;

/// Calls `f(j, row)` for every interior row `j` in `1..=ny` of a padded vector of `ny + 2`
/// rows of `stride` values. Ghost rows 0 and `ny + 1` are left alone.
pub(crate) fn for_rows<T: Send>(
    dst: &mut [T],
    stride: usize,
    ny: usize,
    f: impl Fn(usize, &mut [T]) + Sync + Send,
) {
    let interior = &mut dst[stride..stride * (ny + 1)];
    if !parallel(stride * ny) {
        interior.chunks_mut(stride).enumerate().for_each(|(k, row)| f(k + 1, row));
    } else {
        interior.par_chunks_mut(stride).enumerate().with_min_len(4).for_each(|(k, row)| f(k + 1, row));
    }
}

/// Sums `f(j)` over interior rows `j` in `1..=ny`, in fixed blocks of rows, block sums added
/// in order: bit-identical at any thread count. `partials` is reused scratch.
pub(crate) fn sum_rows(
    ny: usize,
    stride: usize,
    partials: &mut Vec<f64>,
    f: impl Fn(usize) -> f64 + Sync + Send,
) -> f64 {
    let n_blocks = ny.div_ceil(ROWS_PER_BLOCK);
    partials.resize(n_blocks, 0.0);
    let block = |(b, out): (usize, &mut f64)| {
        let start = 1 + b * ROWS_PER_BLOCK;
        let end = (start + ROWS_PER_BLOCK).min(ny + 1);
        let mut s = 0.0;
        for j in start..end {
            s += f(j);
        }
        *out = s;
    };
    if !parallel(stride * ny) {
        partials.iter_mut().enumerate().for_each(block);
    } else {
        partials.par_iter_mut().enumerate().for_each(block);
    }
    partials.iter().sum()
}

/// Largest `f(j)` over interior rows (max is exact, so any order gives the same result).
pub(crate) fn max_rows(ny: usize, stride: usize, f: impl Fn(usize) -> f64 + Sync + Send) -> f64 {
    if !parallel(stride * ny) {
        (1..=ny).map(f).fold(0.0, f64::max)
    } else {
        (1..=ny).into_par_iter().map(f).reduce(|| 0.0, f64::max)
    }
}
