//! Deterministic data-parallel helpers over the rows of padded grid vectors.
//!
//! Every kernel of the fluid step writes each output value from inputs that no other task
//! writes, so running its rows in any order, on any number of threads, gives the same bits.
//! Reductions are the one place order matters: they sum fixed blocks of rows (the block
//! size never depends on the thread count) and then add the block sums in order.

#[cfg(feature = "parallel")]
use rayon::prelude::*;

/// Grids with fewer cells than this run their kernels on the calling thread; the work is
/// too small to pay for task hand-off.
#[cfg(feature = "parallel")]
pub(crate) const PAR_MIN_CELLS: usize = 32 * 1024;

/// Whether a kernel over `cells` values should fan out to the thread pool. Sequential
/// below [`PAR_MIN_CELLS`] and on a one-thread pool (no hand-off cost); both paths
/// compute exactly the same values.
#[inline]
pub(crate) fn parallel(cells: usize) -> bool {
    #[cfg(feature = "parallel")]
    {
        cells >= PAR_MIN_CELLS && rayon::current_num_threads() > 1
    }
    #[cfg(not(feature = "parallel"))]
    {
        let _ = cells;
        false
    }
}

/// The parallel branch of a kernel: compiled with the `parallel` feature; without it
/// [`parallel`] is always false and the branch is never taken.
macro_rules! par_branch {
    ($($body:tt)*) => {{
        #[cfg(feature = "parallel")]
        {
            $($body)*
        }
        #[cfg(not(feature = "parallel"))]
        {
            unreachable!("`parallel` is false without the `parallel` feature")
        }
    }};
}
pub(crate) use par_branch;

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
        par_branch!(
            interior.par_chunks_mut(stride).enumerate().with_min_len(4).for_each(|(k, row)| f(k + 1, row))
        );
    }
}

/// Largest `f(j)` over interior rows (max is exact, so any order gives the same result).
pub(crate) fn max_rows(ny: usize, stride: usize, f: impl Fn(usize) -> f64 + Sync + Send) -> f64 {
    if !parallel(stride * ny) {
        (1..=ny).map(f).fold(0.0, f64::max)
    } else {
        par_branch!((1..=ny).into_par_iter().map(f).reduce(|| 0.0, f64::max))
    }
}

/// Calls `f(j, row)` for every interior row `j` in `1..=ny` of a padded vector (`stride`
/// values per row, `ny + 2` rows, ghost rows left alone) and folds the values it returns
/// with `combine`, in fixed blocks of [`ROWS_PER_BLOCK`] rows (rows in order within a block,
/// then the block values in order): bit-identical at any thread count. `partials` is reused
/// scratch.
pub(crate) fn blocks<A: Send, T: Copy + Default + Send>(
    a: &mut [A],
    stride: usize,
    ny: usize,
    partials: &mut Vec<T>,
    combine: impl Fn(T, T) -> T + Sync + Send,
    f: impl Fn(usize, &mut [A]) -> T + Sync + Send,
) -> T {
    let block = |(k, (ca, out)): (usize, (&mut [A], &mut T))| {
        let first = 1 + k * ROWS_PER_BLOCK;
        let mut rows = ca.chunks_mut(stride).enumerate();
        let mut acc = rows.next().map_or_else(T::default, |(_, r)| f(first, r));
        for (r, row) in rows {
            acc = combine(acc, f(first + r, row));
        }
        *out = acc;
    };
    let n_blocks = ny.div_ceil(ROWS_PER_BLOCK);
    partials.resize(n_blocks, T::default());
    let chunks = stride * ROWS_PER_BLOCK;
    let interior = &mut a[stride..stride * (ny + 1)];
    if !parallel(stride * ny) {
        interior.chunks_mut(chunks).zip(partials.iter_mut()).enumerate().for_each(block);
    } else {
        par_branch!(interior.par_chunks_mut(chunks).zip(partials.par_iter_mut()).enumerate().for_each(block));
    }
    partials.iter().copied().reduce(&combine).unwrap_or_default()
}

/// [`blocks`] over the same rows of two padded vectors of the same layout.
pub(crate) fn blocks2<A: Send, B: Send, T: Copy + Default + Send>(
    a: &mut [A],
    b: &mut [B],
    stride: usize,
    ny: usize,
    partials: &mut Vec<T>,
    combine: impl Fn(T, T) -> T + Sync + Send,
    f: impl Fn(usize, &mut [A], &mut [B]) -> T + Sync + Send,
) -> T {
    let block = |k: usize, ca: &mut [A], cb: &mut [B], out: &mut T| {
        let first = 1 + k * ROWS_PER_BLOCK;
        let mut rows = ca.chunks_mut(stride).zip(cb.chunks_mut(stride)).enumerate();
        let mut acc = rows.next().map_or_else(T::default, |(_, (ra, rb))| f(first, ra, rb));
        for (r, (ra, rb)) in rows {
            acc = combine(acc, f(first + r, ra, rb));
        }
        *out = acc;
    };
    let n_blocks = ny.div_ceil(ROWS_PER_BLOCK);
    partials.resize(n_blocks, T::default());
    let chunks = stride * ROWS_PER_BLOCK;
    let ia = &mut a[stride..stride * (ny + 1)];
    let ib = &mut b[stride..stride * (ny + 1)];
    if !parallel(stride * ny) {
        ia.chunks_mut(chunks)
            .zip(ib.chunks_mut(chunks))
            .zip(partials.iter_mut())
            .enumerate()
            .for_each(|(k, ((ca, cb), out))| block(k, ca, cb, out));
    } else {
        par_branch!(
            ia.par_chunks_mut(chunks)
                .zip(ib.par_chunks_mut(chunks))
                .zip(partials.par_iter_mut())
                .enumerate()
                .for_each(|(k, ((ca, cb), out))| block(k, ca, cb, out))
        );
    }
    partials.iter().copied().reduce(&combine).unwrap_or_default()
}

/// `sum a_i b_i` over two equal-length slices in a fixed order that vectorises: four
/// interleaved partial sums (lane `k` takes every element `i = k mod 4`), combined
/// pairwise, then the tail in order. The order depends only on the length. `a` may be
/// `f64` or `f32` (widened exactly to `f64`).
#[inline]
pub(crate) fn dot_row<A: Copy + Into<f64>>(a: &[A], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ta, tb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k].into() * y[k];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ta.iter().zip(tb) {
        s += (*x).into() * y;
    }
    s
}

/// Largest `|x|` of a slice (0 for an empty one), in a form that vectorises. NaN is skipped.
#[inline]
pub(crate) fn max_abs_row(a: &[f64]) -> f64 {
    // Eight independent lanes (max is exact, so the grouping cannot change the result).
    let mut m = [0.0f64; 8];
    let chunks = a.chunks_exact(8);
    let tail = chunks.remainder();
    for c in chunks {
        for k in 0..8 {
            let x = c[k].abs();
            m[k] = if x > m[k] { x } else { m[k] };
        }
    }
    let lanes = m.iter().fold(0.0, |acc: f64, &x| if x > acc { x } else { acc });
    tail.iter().fold(lanes, |acc, &x| if x.abs() > acc { x.abs() } else { acc })
}

/// Calls `f(k, slab)` for every run `k` of `len` values of `data` (a 3D field's z slices:
/// `len` values per slice; a trailing shorter run too), in parallel for large data. Every
/// call writes only its own slab, so any split gives the same bits.
pub(crate) fn for_slabs<T: Send>(data: &mut [T], len: usize, f: impl Fn(usize, &mut [T]) + Sync + Send) {
    if !parallel(data.len()) {
        data.chunks_mut(len).enumerate().for_each(|(k, s)| f(k, s));
    } else {
        par_branch!(data.par_chunks_mut(len).enumerate().for_each(|(k, s)| f(k, s)));
    }
}

/// [`for_slabs`] over the same runs of three slices of `len`-value slabs.
pub(crate) fn for_slabs3<T: Send>(
    a: &mut [T],
    b: &mut [T],
    c: &mut [T],
    len: usize,
    f: impl Fn(usize, &mut [T], &mut [T], &mut [T]) + Sync + Send,
) {
    if !parallel(a.len()) {
        a.chunks_mut(len)
            .zip(b.chunks_mut(len))
            .zip(c.chunks_mut(len))
            .enumerate()
            .for_each(|(k, ((sa, sb), sc))| f(k, sa, sb, sc));
    } else {
        par_branch!(
            a.par_chunks_mut(len)
                .zip(b.par_chunks_mut(len))
                .zip(c.par_chunks_mut(len))
                .enumerate()
                .for_each(|(k, ((sa, sb), sc))| f(k, sa, sb, sc))
        );
    }
}

/// [`for_slabs`] over the same runs of four slices of `len`-value slabs.
pub(crate) fn for_slabs4<T: Send>(
    a: &mut [T],
    b: &mut [T],
    c: &mut [T],
    d: &mut [T],
    len: usize,
    f: impl Fn(usize, &mut [T], &mut [T], &mut [T], &mut [T]) + Sync + Send,
) {
    if !parallel(a.len()) {
        a.chunks_mut(len)
            .zip(b.chunks_mut(len))
            .zip(c.chunks_mut(len))
            .zip(d.chunks_mut(len))
            .enumerate()
            .for_each(|(k, (((sa, sb), sc), sd))| f(k, sa, sb, sc, sd));
    } else {
        par_branch!(
            a.par_chunks_mut(len)
                .zip(b.par_chunks_mut(len))
                .zip(c.par_chunks_mut(len))
                .zip(d.par_chunks_mut(len))
                .enumerate()
                .for_each(|(k, (((sa, sb), sc), sd))| f(k, sa, sb, sc, sd))
        );
    }
}

/// Largest `f(k)` over `k in 0..n` (max is exact, so any order gives the same result);
/// `cells` sizes the work, for the choice of running in parallel.
pub(crate) fn max_over(n: usize, cells: usize, f: impl Fn(usize) -> f32 + Sync + Send) -> f32 {
    if !parallel(cells) {
        (0..n).map(f).fold(0.0, f32::max)
    } else {
        par_branch!((0..n).into_par_iter().map(f).reduce(|| 0.0, f32::max))
    }
}

/// Largest `|x|` of `f32` values, NaN skipped, 0 for none: the value of
/// [`ff_grid::Field::max_abs`] (max is exact, so the grouping cannot change it), in
/// parallel blocks for large data and in a form that vectorises.
pub(crate) fn max_abs_f32(a: &[f32]) -> f32 {
    const BLOCK: usize = 1 << 15;
    let block = |c: &[f32]| {
        let mut m = [0.0f32; 16];
        let chunks = c.chunks_exact(16);
        let tail = chunks.remainder();
        for c in chunks {
            for k in 0..16 {
                let x = c[k].abs();
                m[k] = if x > m[k] { x } else { m[k] };
            }
        }
        let lanes = m.iter().fold(0.0f32, |acc, &x| if x > acc { x } else { acc });
        tail.iter().fold(lanes, |acc, &x| if x.abs() > acc { x.abs() } else { acc })
    };
    let larger = |a: f32, b: f32| if b > a { b } else { a };
    if !parallel(a.len()) {
        a.chunks(BLOCK).map(block).fold(0.0, larger)
    } else {
        par_branch!(a.par_chunks(BLOCK).map(block).reduce(|| 0.0, larger))
    }
}
