//! Uniform-cell nearest-neighbour search, shared by every force that asks for it.

use ff_grid::{GridShape, Real, Vector};

use crate::par::for_each_spark;

/// Marks "no neighbour" in the output of [`NeighbourGrid::find_nearest`].
pub const NO_NEIGHBOUR: u32 = u32::MAX;

/// Most cells along one axis of a [`NeighbourGrid`].
pub const MAX_CELLS_PER_AXIS: usize = 4096;

/// Relative margin by which a cell is wider than the search radius, so that float
/// rounding in the cell index can never put two sparks closer than the radius more than
/// one cell apart.
const CELL_MARGIN: f64 = 1e-3;

/// A uniform grid of cells over the domain that finds, for every spark, the nearest other
/// spark within a radius, in O(n).
///
/// # Algorithm
///
/// The domain `[0, 1] x [0, ny h]` of a [`GridShape`] is cut into cells whose side is at
/// least the radius (slightly more, by a relative 1e-3, to absorb rounding), so that any
/// two sparks within the radius lie in the same or in adjacent cells. The number of
/// cells is capped at [`MAX_CELLS_PER_AXIS`] per axis and at `4 n` in total (cells then
/// grow), so that a tiny radius cannot allocate without bound. Spark indices are sorted
/// by cell with a counting sort (one histogram, one prefix sum, one stable scatter) that
/// also copies the positions into cell order, and each spark then scans its own cell and
/// the eight around it: three contiguous runs of memory, as a row's cells are adjacent.
/// Queries run in cell order and the answers are gathered back into spark order.
///
/// Cost: O(n + cells) to build, and per query the number of sparks in the 3 x 3 block
/// around it: O(n) overall for any bounded spark density. The worst case (thousands of
/// distinct sparks packed within one radius) is quadratic in that local count, never in
/// `n` across the domain; coincident sparks end their query as soon as they find one
/// another.
///
/// # Semantics
///
/// - A neighbour `j` of `i` is any other spark with `|x_j - x_i|^2 <= radius^2` (inclusive,
///   computed as `(x_j - x_i).length_squared()` in `f32`). The nearest wins; among equally
///   near ones, the smaller index.
/// - Positions outside the domain clamp into the edge cells (the distance test is still
///   exact). Non-finite positions have no neighbour and are nobody's neighbour.
/// - A radius that is not a positive finite number gives no neighbour to anyone.
/// - The query runs in parallel (see [`for_each_spark`]); each result depends only on the
///   positions, so it is the same on any number of threads.
///
/// All buffers are reused: once warm at a given spark count, a search allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct NeighbourGrid {
    cells_x: usize,
    cells_y: usize,
    inv_cell: Vector,
    radius: Real,
    /// Per spark: its bin while building, then its rank (its slot in `sorted`).
    rank: Vec<u32>,
    /// `bin_start[b]..bin_start[b + 1]` are the slots of bin `b`; bin `cells_x * cells_y`
    /// (the last) holds the non-finite positions.
    bin_start: Vec<u32>,
    /// Spark indices by slot: sorted by bin, ascending within each bin.
    sorted: Vec<u32>,
    /// Positions by slot, so that a query reads its 3 x 3 block contiguously.
    sorted_pos: Vec<Vector>,
    /// Query results by slot (queries run in slot order, for locality).
    found: Vec<u32>,
}

impl NeighbourGrid {
    /// An empty search structure; its buffers grow on first use.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Sorts `positions` into cells of side at least `radius` over `shape`'s domain.
    ///
    /// # Panics
    ///
    /// When there are `u32::MAX` positions or more (indices are stored as `u32`).
    pub fn build(&mut self, shape: &GridShape, positions: &[Vector], radius: Real) {
        let n = positions.len();
        assert!(n < u32::MAX as usize, "NeighbourGrid holds fewer than u32::MAX sparks");
        self.radius = radius;
        let extent = shape.extent();
        let (cx, cy) = cell_counts(extent, radius, n);
        self.cells_x = cx;
        self.cells_y = cy;
        self.inv_cell = Vector::new(cx as Real / extent.x, cy as Real / extent.y);
        let n_cells = cx * cy;

        // Bin of every spark (parallel: independent per spark).
        self.rank.resize(n, 0);
        let (inv_cell, last_x, last_y) = (self.inv_cell, cx - 1, cy - 1);
        for_each_spark(&mut self.rank, |i, b| {
            *b = bin_of(positions[i], inv_cell, last_x, last_y, n_cells as u32);
        });

        // Counting sort: histogram into bin_start[b + 1], prefix sum, stable scatter.
        let n_bins = n_cells + 1;
        self.bin_start.clear();
        self.bin_start.resize(n_bins + 1, 0);
        for &b in &self.rank {
            self.bin_start[b as usize + 1] += 1;
        }
        for b in 0..n_bins {
            self.bin_start[b + 1] += self.bin_start[b];
        }
        self.sorted.resize(n, 0);
        self.sorted_pos.resize(n, Vector::ZERO);
        // Scatter using bin_start[b] as the cursor of bin b; afterwards bin_start[b] is the
        // end of bin b, so shift back by one to restore the starts.
        for (i, slot) in self.rank.iter_mut().enumerate() {
            let cursor = &mut self.bin_start[*slot as usize];
            let k = *cursor as usize;
            self.sorted[k] = i as u32;
            self.sorted_pos[k] = positions[i];
            *slot = k as u32;
            *cursor += 1;
        }
        self.bin_start.copy_within(0..n_bins, 1);
        self.bin_start[0] = 0;
    }

    /// For every spark, the index of the nearest other spark within `radius`, or
    /// [`NO_NEIGHBOUR`]; `out` is resized to `positions.len()`. Builds the grid first
    /// (see [`NeighbourGrid::build`]).
    ///
    /// # Panics
    ///
    /// As [`NeighbourGrid::build`].
    pub fn find_nearest(
        &mut self,
        shape: &GridShape,
        positions: &[Vector],
        radius: Real,
        out: &mut Vec<u32>,
    ) {
        self.build(shape, positions, radius);
        out.clear();
        out.resize(positions.len(), NO_NEIGHBOUR);
        if !(radius > 0.0 && radius.is_finite()) {
            return;
        }
        let r2 = radius * radius;
        // Query in slot order (neighbouring queries read neighbouring memory), then
        // gather the answers back into spark order.
        let mut found = std::mem::take(&mut self.found);
        found.resize(positions.len(), NO_NEIGHBOUR);
        let this = &*self;
        for_each_spark(&mut found, |k, o| *o = this.nearest_of_slot(k, r2));
        let rank = &self.rank;
        for_each_spark(out, |i, o| *o = found[rank[i] as usize]);
        self.found = found;
    }

    /// Cells along x and y of the last build.
    #[must_use]
    pub fn cells(&self) -> (usize, usize) {
        (self.cells_x, self.cells_y)
    }

    /// Side of a cell along x and y in domain units, for the last build (at least the
    /// radius unless the cell cap made it larger still).
    #[must_use]
    pub fn cell_size(&self) -> Vector {
        self.inv_cell.recip()
    }

    /// The radius of the last build.
    #[must_use]
    pub fn radius(&self) -> Real {
        self.radius
    }

    /// Spark indices of the last build, sorted by cell (row-major, row 0 at the bottom),
    /// ascending within a cell, sparks with non-finite positions last: a permutation of
    /// `0..n`, ready for [`SparkSet::reorder`](crate::SparkSet::reorder).
    #[must_use]
    pub fn sorted_indices(&self) -> &[u32] {
        &self.sorted
    }

    /// The nearest other spark within `sqrt(r2)` of the spark in slot `k`.
    fn nearest_of_slot(&self, k: usize, r2: Real) -> u32 {
        let n_cells = self.cells_x * self.cells_y;
        if k >= self.bin_start[n_cells] as usize {
            return NO_NEIGHBOUR; // non-finite position: the last bin
        }
        let p = self.sorted_pos[k];
        let bin = bin_of(p, self.inv_cell, self.cells_x - 1, self.cells_y - 1, n_cells as u32);
        let bin = bin as usize;
        let mut best = u64::MAX;

        // Own cell first. A spark at distance 0 always shares the cell, and a cell lists
        // its sparks by ascending index, so the first one found there cannot be beaten.
        let (lo, hi) = (self.bin_start[bin] as usize, self.bin_start[bin + 1] as usize);
        let own = self.sorted_pos[lo..hi].iter().zip(&self.sorted[lo..hi]);
        for (slot, (q, &j)) in (lo..).zip(own) {
            let d2 = (*q - p).length_squared();
            if slot != k {
                if d2 == 0.0 {
                    return j;
                }
                best = best.min(pair_key(d2, j, r2));
            }
        }

        // The other eight cells: bins of one row are contiguous slots, so each row of the
        // 3 x 3 block is one range (the own row split around the own cell).
        let (ci, cj) = (bin % self.cells_x, bin / self.cells_x);
        let x0 = ci.saturating_sub(1);
        let x1 = (ci + 1).min(self.cells_x - 1);
        let scan = |first_bin: usize, last_bin: usize| {
            let lo = self.bin_start[first_bin] as usize;
            let hi = self.bin_start[last_bin + 1] as usize;
            nearest_in(&self.sorted_pos[lo..hi], &self.sorted[lo..hi], p, r2)
        };
        for row in cj.saturating_sub(1)..=(cj + 1).min(self.cells_y - 1) {
            let base = row * self.cells_x;
            if row == cj {
                if x0 < ci {
                    best = best.min(scan(base + x0, bin - 1));
                }
                if x1 > ci {
                    best = best.min(scan(bin + 1, base + x1));
                }
            } else {
                best = best.min(scan(base + x0, base + x1));
            }
        }
        // The low half is the index, or u32::MAX = NO_NEIGHBOUR when nothing was found.
        best as u32
    }
}

/// A candidate `(d2, j)` packed into one `u64`, `u64::MAX` beyond the radius. A squared
/// distance is a non-negative float, whose bits order as the float does, so the
/// lexicographic minimum of `(d2, j)` is the integer minimum of the keys (branch-free).
#[inline(always)]
fn pair_key(d2: Real, j: u32, r2: Real) -> u64 {
    if d2 <= r2 { (u64::from(d2.to_bits()) << 32) | u64::from(j) } else { u64::MAX }
}

/// The smallest [`pair_key`] among `positions` (with their `indices`) around `p`.
#[inline]
fn nearest_in(positions: &[Vector], indices: &[u32], p: Vector, r2: Real) -> u64 {
    positions
        .iter()
        .zip(indices)
        .fold(u64::MAX, |best, (q, &j)| best.min(pair_key((*q - p).length_squared(), j, r2)))
}

/// Cells per axis: side at least `radius` (with margin), at most
/// [`MAX_CELLS_PER_AXIS`] per axis and `4 n` (at least 1) in total.
fn cell_counts(extent: Vector, radius: Real, n: usize) -> (usize, usize) {
    if !(radius > 0.0 && radius.is_finite()) {
        return (1, 1);
    }
    let side = f64::from(radius) * (1.0 + CELL_MARGIN);
    let axis = |e: Real| ((f64::from(e) / side).floor() as usize).clamp(1, MAX_CELLS_PER_AXIS);
    let (mut cx, mut cy) = (axis(extent.x), axis(extent.y));
    let cap = n.saturating_mul(4).max(1);
    if cx * cy > cap {
        let f = (cap as f64 / (cx * cy) as f64).sqrt();
        cy = ((cy as f64 * f).floor() as usize).max(1);
        cx = ((cx as f64 * f).floor() as usize).clamp(1, (cap / cy).max(1));
    }
    (cx, cy)
}

#[inline]
fn bin_of(p: Vector, inv_cell: Vector, last_x: usize, last_y: usize, overflow: u32) -> u32 {
    if !p.is_finite() {
        return overflow;
    }
    // `as usize` saturates (negatives -> 0); `min` clamps into the last cell.
    let x = ((p.x * inv_cell.x) as usize).min(last_x);
    let y = ((p.y * inv_cell.y) as usize).min(last_y);
    (y * (last_x + 1) + x) as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape() -> GridShape {
        GridShape::new(64, 32).unwrap()
    }

    #[test]
    fn cell_counts_respect_radius_and_caps() {
        let e = shape().extent();
        let (cx, cy) = cell_counts(e, 0.1, 1000);
        assert_eq!((cx, cy), (9, 4));
        assert!(e.x / cx as Real >= 0.1 && e.y / cy as Real >= 0.1);
        // A tiny radius is capped by 4 n cells.
        let (cx, cy) = cell_counts(e, 1e-9, 10);
        assert!(cx * cy <= 40 && cx >= 1 && cy >= 1);
        // And by the per-axis cap.
        let (cx, cy) = cell_counts(e, 1e-9, 1 << 30);
        assert!(cx <= MAX_CELLS_PER_AXIS && cy <= MAX_CELLS_PER_AXIS);
        // A radius wider than the domain gives one cell.
        assert_eq!(cell_counts(e, 5.0, 100), (1, 1));
        assert_eq!(cell_counts(e, Real::NAN, 100), (1, 1));
    }

    #[test]
    fn sorted_indices_are_a_permutation_by_cell() {
        let pos = [
            Vector::new(0.9, 0.4),
            Vector::new(Real::NAN, 0.0),
            Vector::new(0.05, 0.05),
            Vector::new(-0.01, 0.0),
            Vector::new(0.9, 0.41),
        ];
        let mut g = NeighbourGrid::new();
        let mut out = Vec::new();
        g.find_nearest(&shape(), &pos, 0.1, &mut out);
        assert_eq!(g.sorted_indices(), &[2, 3, 0, 4, 1]);
        assert_eq!(out, vec![4, NO_NEIGHBOUR, 3, 2, 0]);
    }

    #[test]
    fn inclusive_radius_and_index_ties() {
        let pos = [Vector::new(0.5, 0.25), Vector::new(0.75, 0.25), Vector::new(0.25, 0.25)];
        let mut g = NeighbourGrid::new();
        let mut out = Vec::new();
        g.find_nearest(&shape(), &pos, 0.25, &mut out);
        // Both at exactly 0.25 from spark 0: the smaller index wins.
        assert_eq!(out, vec![1, 0, 0]);
        g.find_nearest(&shape(), &pos, 0.2499, &mut out);
        assert_eq!(out, vec![NO_NEIGHBOUR; 3]);
    }

    #[test]
    fn duplicates_find_the_smallest_other_index() {
        let pos = vec![Vector::splat(0.3); 5];
        let mut g = NeighbourGrid::new();
        let mut out = Vec::new();
        g.find_nearest(&shape(), &pos, 0.01, &mut out);
        assert_eq!(out, vec![1, 0, 0, 0, 0]);
    }
}
