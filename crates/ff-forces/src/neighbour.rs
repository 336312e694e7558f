//! Uniform-cell nearest-neighbour search, shared by every force that asks for it.

use std::fmt;
use std::ops::Range;
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

use ff_grid::{D2, Dim, GridShape, Real, Vector};

use crate::neighbour3::SpaceGrid;

use ff_grid::par::{CHUNK, for_each_chunk, for_each_chunk_strided, for_each_item, runs_parallel};

/// Marks "no neighbour" in the output of [`NeighbourGrid::find_nearest`].
pub const NO_NEIGHBOUR: u32 = u32::MAX;

/// Most cells along one axis of a [`NeighbourGrid`].
pub(crate) const MAX_CELLS_PER_AXIS: usize = 4096;

/// Relative margin by which a cell is wider than the search radius when the radius
/// bounds the cell size, so that a query's 3 x 3 block then covers the whole radius.
const CELL_MARGIN: f64 = 1e-3;

/// Sparks per cell the cell size aims at, at the density a typical spark sees.
const SPARKS_PER_CELL: f64 = 2.0;

/// Cells per radius at most: bounds the rings of cells a query may search.
const CELLS_PER_RADIUS: f64 = 16.0;

/// Coarse cells per axis over which [`crowding`] counts its sample.
const SAMPLE_CELLS: usize = 64;

/// Sparks [`crowding`] samples, at most.
const SAMPLE_SIZE: usize = 1 << 13;

/// Sparks per band of bins, about, in the build's two-level counting sort.
const BAND_SPARKS: usize = 4096;

/// Most bands of bins in the build's two-level counting sort.
const MAX_BANDS: usize = 256;

/// The relative slack by which a bound on the distance from a query to a group of cells
/// undercuts the exact bound: it covers the rounding of the bound itself (see
/// [`RingBounds`] and [`RowBounds`]) and that of a computed `f32` squared distance (a few
/// units in 2^-24: sparks in different cells are never so close that it underflows),
/// with room to spare.
const RING_SLACK: f64 = 1e-5;

/// [`pair_key`]s below this are at distance 0.
const ZERO_KEYS: u64 = 1 << 32;

/// A uniform grid of cells over the domain that finds, for every spark, the nearest other
/// spark within a radius, in O(n), in 2D (`NeighbourGrid<D2>`, the default) or 3D
/// (`NeighbourGrid<D3>`).
///
/// # Algorithm in 2D
///
/// The domain `[0, 1] x [0, ny h]` of a [`GridShape`] is cut into square-ish cells sized
/// for about two sparks each at the density a typical spark sees (the mean density over
/// the domain times a crowding factor, estimated from a strided sample of the sparks
/// binned into 64 x 64 coarse cells), but no smaller than `radius / 16` and no larger
/// than the radius (with a relative margin of 1e-3). The number of cells is capped at 4096
/// per axis and at `4 n` in total (cells then grow), so that a tiny radius cannot
/// allocate without bound.
///
/// Spark indices are sorted by cell with a two-level counting sort that also copies the
/// positions into cell order: the bins are cut into bands of about 4096 sparks; sparks
/// are first partitioned by band (per-chunk counts, one prefix sum, a stable scatter),
/// then each band is counting-sorted into its cells on its own (its cells and slots fit
/// in cache). Both levels
/// run in parallel over fixed pieces, and each piece writes only its own slots, so the
/// order is the same on any number of threads.
///
/// A query scans its own cell's row of the 3 x 3 block around it, then the rows below
/// and above unless the best so far is already nearer than they can be, all contiguous
/// runs of memory as a row's cells are adjacent. If the best is not nearer than every
/// cell outside the block can be, it goes on ring by ring (the cells at Chebyshev
/// distance 2, 3, ...) until it is, or until the rings pass the radius. These bounds are
/// exact lower bounds on the `f32` squared distance of every spark they skip, with the
/// rounding of the cell index and of the bound itself accounted for, so the answer is
/// exactly the brute-force one. Queries run in cell order and the answers are gathered
/// back into spark order.
///
/// Cost: O(n + cells) to build, and per query the sparks in the cells around it out to
/// its nearest neighbour (a few cells at the density the cells are sized for): O(n)
/// overall for any bounded spark density. The worst case (thousands of distinct sparks
/// packed within one cell: of side `radius / 16`, or larger where the `4 n` cap binds as
/// the sparks crowd into a small part of the domain) is quadratic in that local count,
/// never in `n` across the domain; coincident sparks end their query as soon as they
/// find one another.
///
/// # In 3D
///
/// Cells are cubes sized for about one spark each at the density a typical spark sees
/// (the mean density times a crowding factor from a strided sample, as in 2D), no smaller
/// than `radius / 8`, at most 1024 per axis and `4 n` in total; sparks are
/// counting-sorted into them. A query scans its own cell, then ring after ring of cells
/// (Chebyshev distance 1, 2, ...) until a lower bound on the distance to every unsearched
/// cell, rounding accounted for, exceeds the best found so far or the radius: at the
/// density the cells are sized for, one ring of 26 cells settles it for 98.5% of queries, and the
/// answer is exactly the brute-force one there too.
///
/// # Semantics (both dimensions)
///
/// - A neighbour `j` of `i` is any other spark with `|x_j - x_i|^2 <= radius^2` (inclusive,
///   computed as `(x_j - x_i).length_squared()` in `f32`). The nearest wins; among equally
///   near ones, the smaller index.
/// - Positions outside the domain clamp into the edge cells (the distance test is still
///   exact). Non-finite positions have no neighbour and are nobody's neighbour.
/// - A radius that is not a positive finite number gives no neighbour to anyone.
/// - The build and the query run in parallel over fixed pieces (as [`for_each_item`]);
///   each result depends only on the positions, so it is the same on any number of
///   threads.
///
/// All buffers are reused: once warm at a given spark count, a search allocates nothing.
#[derive(Debug, Clone)]
pub struct NeighbourGrid<D: Dim = D2> {
    plane: PlaneGrid,
    space: SpaceGrid,
    _dim: std::marker::PhantomData<D>,
}

impl<D: Dim> Default for NeighbourGrid<D> {
    fn default() -> Self {
        Self { plane: PlaneGrid::default(), space: SpaceGrid::default(), _dim: std::marker::PhantomData }
    }
}

impl<D: Dim> NeighbourGrid<D> {
    /// An empty search structure; its buffers grow on first use.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Sorts `positions` into cells over `shape`'s domain, sized for `radius` and for the
    /// sparks' density (see the type's docs).
    ///
    /// # Panics
    ///
    /// When there are `u32::MAX` positions or more (indices are stored as `u32`).
    pub fn build(&mut self, shape: &GridShape, positions: &[D], radius: Real) {
        if let Some(p) = D::as_2d(positions) {
            self.plane.build(shape, p, radius);
        } else if let Some(p) = D::as_3d(positions) {
            self.space.build(shape, p, radius);
        }
    }

    /// For every spark, the index of the nearest other spark within `radius`, or
    /// [`NO_NEIGHBOUR`]; `out` is resized to `positions.len()`. Builds the grid first
    /// (see [`NeighbourGrid::build`]).
    ///
    /// # Panics
    ///
    /// As [`NeighbourGrid::build`].
    pub fn find_nearest(&mut self, shape: &GridShape, positions: &[D], radius: Real, out: &mut Vec<u32>) {
        if let Some(p) = D::as_2d(positions) {
            self.plane.find_nearest(shape, p, radius, out);
        } else if let Some(p) = D::as_3d(positions) {
            self.space.find_nearest(shape, p, radius, out);
        }
    }

    /// Cells along x, y and z of the last build (z is 1 in 2D).
    #[must_use]
    pub fn cells(&self) -> [usize; 3] {
        if D::DIM == 2 {
            let (x, y) = (self.plane.cells_x, self.plane.cells_y);
            [x, y, 1]
        } else {
            self.space.cells()
        }
    }

    /// Side of a cell along each axis in domain units, for the last build: in 2D at least
    /// `radius / 16` and at most the radius (with a small margin) unless the cell caps made
    /// it larger; in 3D at least `radius / 8`.
    #[must_use]
    pub fn cell_size(&self) -> D {
        if D::DIM == 2 {
            let s = self.plane.inv_cell.recip();
            D::from_fn(|a| s[a])
        } else {
            let s = self.space.cell_size();
            D::from_fn(|a| s[a])
        }
    }

    /// The radius of the last build.
    #[must_use]
    pub fn radius(&self) -> Real {
        if D::DIM == 2 { self.plane.radius } else { self.space.radius() }
    }

    /// Spark indices of the last build, sorted by cell (x fastest, then y, then z),
    /// ascending within a cell, sparks with non-finite positions last: a permutation of
    /// `0..n`, ready for [`SparkSet::reorder`](crate::SparkSet::reorder).
    #[must_use]
    pub fn sorted_indices(&self) -> &[u32] {
        if D::DIM == 2 { &self.plane.sorted } else { self.space.sorted_indices() }
    }
}

/// The 2D search (see [`NeighbourGrid`]).
#[derive(Debug, Clone, Default)]
pub(crate) struct PlaneGrid {
    cells_x: usize,
    cells_y: usize,
    inv_cell: Vector,
    radius: Real,
    binner: Binner,
    near: RowBounds,
    /// A [`pair_key`] below which a query's best within its 3 x 3 block of cells is final:
    /// a lower bound on the squared distance to any spark outside the block.
    block_key: u64,
    /// Per spark: its bin while building, then its rank (its slot in `sorted`).
    rank: Atomics,
    /// `bin_start[b]..bin_start[b + 1]` are the slots of bin `b`; bin `cells_x * cells_y`
    /// (the last) holds the non-finite positions.
    bin_start: Vec<u32>,
    /// Spark indices by slot: sorted by bin, ascending within each bin.
    sorted: Vec<u32>,
    /// Positions by slot, so that a query reads its 3 x 3 block contiguously.
    sorted_pos: Vec<Vector>,
    /// Spark indices partitioned by band while building, then query results by slot
    /// (queries run in slot order, for locality).
    found: Atomics,
    /// Per chunk of sparks and band: a count, then the chunk's first slot in the band.
    band_counts: Vec<u32>,
    /// `band_start[b]..band_start[b + 1]` are the slots of band `b`.
    band_start: Vec<u32>,
    /// Sample counts per coarse cell, for [`crowding`].
    sample: Vec<u32>,
}

impl PlaneGrid {
    /// Sorts `positions` into cells over `shape`'s domain, sized for `radius` and for the
    /// sparks' density (see the type's docs).
    ///
    /// # Panics
    ///
    /// When there are `u32::MAX` positions or more (indices are stored as `u32`).
    pub(crate) fn build(&mut self, shape: &GridShape, positions: &[Vector], radius: Real) {
        let n = positions.len();
        assert!(n < u32::MAX as usize, "NeighbourGrid holds fewer than u32::MAX sparks");
        self.radius = radius;
        let extent = shape.extent();
        let crowding = crowding(extent, positions, &mut self.sample);
        let (cx, cy) = cell_counts(extent, radius, n, crowding);
        self.cells_x = cx;
        self.cells_y = cy;
        self.inv_cell = Vector::new(cx as Real / extent.x, cy as Real / extent.y);
        self.binner = Binner::new(self.inv_cell, cx, cy);
        self.near = RowBounds::new(self.inv_cell, cy);
        self.block_key = block_key(self.inv_cell, cx, cy);
        let par = runs_parallel(n);

        // Bands: runs of 2^shift consecutive bins (the last bin holds the non-finite
        // positions), about BAND_SPARKS sparks each on average.
        let n_bins = cx * cy + 1;
        let band_bins = n_bins.div_ceil((n / BAND_SPARKS).clamp(1, MAX_BANDS));
        let shift = band_bins.next_power_of_two().trailing_zeros();
        let bands = ((n_bins - 1) >> shift) + 1;
        let chunks = n.div_ceil(CHUNK).max(1);

        // 1. The bin of every spark, and per chunk of sparks the count in every band.
        self.rank.resize(n);
        self.band_counts.clear();
        self.band_counts.resize(chunks * bands, 0);
        let binner = self.binner;
        let count = |c: usize, rank: &mut [AtomicU32], counts: &mut [u32]| {
            for (p, r) in positions[c * CHUNK..].iter().zip(rank) {
                let bin = binner.bin(*p);
                *r.get_mut() = bin;
                counts[(bin >> shift) as usize] += 1;
            }
        };
        if n == 0 {
            // No chunk of sparks: the one (empty) row of band counts stays zero.
        } else {
            for_each_chunk_strided(&mut self.rank.0[..], &mut self.band_counts[..], bands, count);
        }

        // 2. Prefix sum, band-major: each chunk's first slot in each band.
        self.band_start.clear();
        self.band_start.resize(bands + 1, 0);
        let mut total = 0;
        for (b, start) in self.band_start[..bands].iter_mut().enumerate() {
            *start = total;
            for count in self.band_counts[b..].iter_mut().step_by(bands) {
                (*count, total) = (total, total + *count);
            }
        }
        self.band_start[bands] = total;

        // 3. Stable partition of the spark indices by band (into `found`, for now).
        self.found.resize(n);
        let (rank, found) = (&self.rank.0, &self.found.0);
        let partition = |c: usize, ranks: &[AtomicU32], cursors: &mut [u32]| {
            for (i, r) in (c * CHUNK..).zip(ranks) {
                let cursor = &mut cursors[(r.load(Relaxed) >> shift) as usize];
                found[*cursor as usize].store(i as u32, Relaxed);
                *cursor += 1;
            }
        };
        if n > 0 {
            for_each_chunk_strided(&rank[..], &mut self.band_counts[..], bands, partition);
        }

        // 4. Each band, counting-sorted into its bins on its own.
        self.bin_start.clear();
        self.bin_start.resize(n_bins + 1, 0);
        self.sorted.resize(n, 0);
        self.sorted_pos.resize(n, Vector::ZERO);
        let sort = BandSort { positions, rank, found, band_start: &self.band_start, shift, par };
        sort.bands(0..bands, &mut self.bin_start[..n_bins], &mut self.sorted, &mut self.sorted_pos);
        self.bin_start[n_bins] = n as u32;
    }

    /// For every spark, the index of the nearest other spark within `radius`, or
    /// [`NO_NEIGHBOUR`]; `out` is resized to `positions.len()`. Builds the grid first
    /// (see [`NeighbourGrid::build`]).
    ///
    /// # Panics
    ///
    /// As [`NeighbourGrid::build`].
    pub(crate) fn find_nearest(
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
        let this = &*self;
        for_each_run(&mut found.0, |base, run| this.query_run(base, run, r2));
        let (rank, found_ref) = (&self.rank.0, &found.0);
        for_each_item(out, |i, o| *o = found_ref[rank[i].load(Relaxed) as usize].load(Relaxed));
        self.found = found;
    }

    /// Answers the queries of slots `base..base + out.len()`, cell by cell.
    fn query_run(&self, base: usize, out: &mut [AtomicU32], r2: Real) {
        let (cx, cy) = (self.cells_x, self.cells_y);
        let end = base + out.len();
        let finite_end = (self.bin_start[cx * cy] as usize).min(end);
        let mut k = base;
        if k < finite_end {
            let mut bin = self.binner.bin(self.sorted_pos[k]) as usize;
            let (mut ci, mut cj) = (bin % cx, bin / cx);
            while k < finite_end {
                // The next non-empty bin (bins are in slot order).
                while self.bin_start[bin + 1] as usize <= k {
                    bin += 1;
                    ci += 1;
                    if ci == cx {
                        (ci, cj) = (0, cj + 1);
                    }
                }
                let block = Block::new(self, bin, ci, cj);
                let stop = block.own_end.min(end);
                for (slot, o) in (k..stop).zip(&mut out[k - base..stop - base]) {
                    *o.get_mut() = self.nearest_of_slot(slot, &block, r2);
                }
                k = stop;
            }
        }
        for o in &mut out[k - base..] {
            *o.get_mut() = NO_NEIGHBOUR; // non-finite positions: the last bin
        }
    }

    /// The nearest other spark within `sqrt(r2)` of the spark in slot `k`, whose cell's
    /// 3 x 3 block is `block`.
    #[inline]
    fn nearest_of_slot(&self, k: usize, block: &Block<'_>, r2: Real) -> u32 {
        let p = self.sorted_pos[k];
        // Nothing found yet: the radius itself, with an index above any spark's, so that
        // a candidate beats it exactly when it lies within the radius.
        let mut best = pair_key(r2, NO_NEIGHBOUR);

        // The own row first. A spark at distance 0 always shares the cell (the two have
        // equal coordinates, or coordinates too small to leave the first column or row),
        // and a cell lists its sparks by ascending index, so the first one found cannot
        // be beaten.
        let (pos, idx) = block.rows[0];
        let me = k - block.row_start;
        for (t, (q, &j)) in pos.iter().zip(idx).enumerate() {
            if t != me {
                let key = pair_key((*q - p).length_squared(), j);
                if key < ZERO_KEYS {
                    return j;
                }
                best = best.min(key);
            }
        }
        // The rows below and above, unless the best so far is nearer than they can be.
        let gaps = self.near.gaps(p, block.cell.1);
        for (&(pos, idx), gap2) in block.rows[1..].iter().zip(gaps) {
            if f32::from_bits((best >> 32) as u32) >= gap2 {
                best = best.min(nearest_in(pos, idx, p));
            }
        }
        if best < self.block_key {
            return best as u32; // nothing beyond the block can be as near
        }
        self.beyond_block(p, block.cell, best)
    }

    /// The search beyond the 3 x 3 block around cell `(ci, cj)` for the query at `p`,
    /// given the `best` [`pair_key`] within it: rings of cells, until nothing unsearched
    /// can be nearer than the best so far (or within the radius). Rarely needed at the
    /// density the cells are sized for.
    #[cold]
    fn beyond_block(&self, p: Vector, (ci, cj): (usize, usize), mut best: u64) -> u32 {
        let (cx, cy) = (self.cells_x, self.cells_y);
        let scan = |row: usize, first: usize, last: usize| {
            let lo = self.bin_start[row * cx + first] as usize;
            let hi = self.bin_start[row * cx + last + 1] as usize;
            nearest_in(&self.sorted_pos[lo..hi], &self.sorted[lo..hi], p)
        };
        let bounds = RingBounds::new(p, self.inv_cell, (ci, cj), (cx, cy));
        for ring in 2.. {
            let Some(gap2) = bounds.gap2(ring) else {
                break; // every cell searched
            };
            if f64::from(f32::from_bits((best >> 32) as u32)) < gap2 {
                break;
            }
            // Ring `ring`: its bottom and top rows (contiguous bins), then the cells at
            // the two ends of each row between.
            let x0 = ci.saturating_sub(ring);
            let x1 = (ci + ring).min(cx - 1);
            if cj >= ring {
                best = best.min(scan(cj - ring, x0, x1));
            }
            if cj + ring < cy {
                best = best.min(scan(cj + ring, x0, x1));
            }
            for row in (cj + 1).saturating_sub(ring)..=(cj + ring - 1).min(cy - 1) {
                if ci >= ring {
                    best = best.min(scan(row, ci - ring, ci - ring));
                }
                if ci + ring < cx {
                    best = best.min(scan(row, ci + ring, ci + ring));
                }
            }
        }
        // The low half is the index, or NO_NEIGHBOUR when nothing was found.
        best as u32
    }
}

/// A buffer of `u32`s that pieces of a parallel pass may write at scattered places (each
/// place by one piece only); relaxed atomics compile to plain loads and stores.
#[derive(Default)]
struct Atomics(Vec<AtomicU32>);

impl Atomics {
    fn resize(&mut self, n: usize) {
        self.0.resize_with(n, AtomicU32::default);
    }
}

impl Clone for Atomics {
    fn clone(&self) -> Self {
        Self(self.0.iter().map(|a| AtomicU32::new(a.load(Relaxed))).collect())
    }
}

impl fmt::Debug for Atomics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "[{} u32]", self.0.len())
    }
}

/// The second level of the build's counting sort: every band of bins sorted on its own,
/// in parallel by halving the bands (the pieces of the outputs are disjoint).
struct BandSort<'a> {
    positions: &'a [Vector],
    /// Bins in, ranks out.
    rank: &'a [AtomicU32],
    /// Spark indices, partitioned by band.
    found: &'a [AtomicU32],
    band_start: &'a [u32],
    /// Bins per band, as a power of two.
    shift: u32,
    par: bool,
}

impl BandSort<'_> {
    /// Sorts `bands`, whose bins' starts are `bin_start` and whose slots are `sorted` and
    /// `sorted_pos`.
    fn bands(
        &self,
        bands: Range<usize>,
        bin_start: &mut [u32],
        sorted: &mut [u32],
        sorted_pos: &mut [Vector],
    ) {
        if bands.len() == 1 {
            self.band(bands.start, bin_start, sorted, sorted_pos);
            return;
        }
        let mid = bands.start + bands.len() / 2;
        let slots = (self.band_start[mid] - self.band_start[bands.start]) as usize;
        let (bins_lo, bins_hi) = bin_start.split_at_mut((mid - bands.start) << self.shift);
        let (sorted_lo, sorted_hi) = sorted.split_at_mut(slots);
        let (pos_lo, pos_hi) = sorted_pos.split_at_mut(slots);
        let mut lo = || self.bands(bands.start..mid, bins_lo, sorted_lo, pos_lo);
        let mut hi = || self.bands(mid..bands.end, bins_hi, sorted_hi, pos_hi);
        if self.par {
            ff_grid::par::join(lo, hi);
        } else {
            lo();
            hi();
        }
    }

    /// A stable counting sort of band `b`'s sparks into its bins.
    fn band(&self, b: usize, bin_start: &mut [u32], sorted: &mut [u32], sorted_pos: &mut [Vector]) {
        let first_bin = (b as u32) << self.shift;
        let first_slot = self.band_start[b];
        let sparks = &self.found[first_slot as usize..self.band_start[b + 1] as usize];
        for i in sparks {
            bin_start[(self.rank[i.load(Relaxed) as usize].load(Relaxed) - first_bin) as usize] += 1;
        }
        let mut start = first_slot;
        for s in bin_start.iter_mut() {
            (*s, start) = (start, start + *s);
        }
        // Scatter with bin_start[x] as the cursor of bin x; afterwards it is the end of bin
        // x, so shift back by one to restore the starts.
        for i in sparks {
            let i = i.load(Relaxed) as usize;
            let cursor = &mut bin_start[(self.rank[i].load(Relaxed) - first_bin) as usize];
            let k = (*cursor - first_slot) as usize;
            sorted[k] = i as u32;
            sorted_pos[k] = self.positions[i];
            self.rank[i].store(*cursor, Relaxed);
            *cursor += 1;
        }
        bin_start.copy_within(..bin_start.len() - 1, 1);
        bin_start[0] = first_slot;
    }
}

/// A cell's 3 x 3 block of cells: bins of one row are contiguous slots, so each row of
/// the block is one run of positions and indices.
struct Block<'a> {
    /// Column and row of the cell.
    cell: (usize, usize),
    /// The end of the cell's own slots.
    own_end: usize,
    /// The first slot of the block's own row.
    row_start: usize,
    /// The block's own row, the row below and the row above (empty where the grid ends).
    rows: [(&'a [Vector], &'a [u32]); 3],
}

impl<'a> Block<'a> {
    #[inline]
    fn new(grid: &'a PlaneGrid, bin: usize, ci: usize, cj: usize) -> Self {
        let (cx, cy) = (grid.cells_x, grid.cells_y);
        let x0 = ci.saturating_sub(1);
        let x1 = (ci + 1).min(cx - 1);
        let start = |b: usize| grid.bin_start[b] as usize;
        let run = |(lo, hi): (usize, usize)| (&grid.sorted_pos[lo..hi], &grid.sorted[lo..hi]);
        let row = |r: usize| (start(r * cx + x0), start(r * cx + x1 + 1));
        let below = if cj > 0 { row(cj - 1) } else { (0, 0) };
        let above = if cj + 1 < cy { row(cj + 1) } else { (0, 0) };
        let own = row(cj);
        Self {
            cell: (ci, cj),
            own_end: start(bin + 1),
            row_start: own.0,
            rows: [run(own), run(below), run(above)],
        }
    }
}

/// Calls `f(base, &mut out[base..base + CHUNK])` for the fixed chunks of
/// [`for_each_chunk`], a chunk at a time.
fn for_each_run<T: Send>(out: &mut [T], f: impl Fn(usize, &mut [T]) + Sync + Send) {
    for_each_chunk(out, |c, chunk: &mut [T]| f(c * CHUNK, chunk));
}

/// Lower bounds, in `f32`, on the squared distance from a query to the sparks of the rows
/// of cells below and above its own.
///
/// The query's offset within its cell, `v - cj` in cells for `v = y inv_y`, is computed
/// to within `(cj + 1) 2^-24` cells (one rounding of `v`, then an exact subtraction); a
/// spark in a row below has `v < cj`, one in a row above `v >= (cj + 1)(1 - 2^-24)` (see
/// [`RingBounds`]). Subtracting `2^-21 cy` cells covers both and the rounding of the
/// subtraction, and [`RING_SLACK`] the rest.
#[derive(Debug, Clone, Copy, Default)]
struct RowBounds {
    inv_y: Real,
    /// The cell side along y (rounded to nearest).
    side_y: Real,
    /// `2^-21 cy`, in cells.
    slack: Real,
}

impl RowBounds {
    fn new(inv_cell: Vector, cy: usize) -> Self {
        Self { inv_y: inv_cell.y, side_y: 1.0 / inv_cell.y, slack: cy as Real * (2.0 as Real).powi(-21) }
    }

    /// The bounds for the rows below and above the query at `p` in row `cj`.
    #[inline]
    fn gaps(&self, p: Vector, cj: usize) -> [Real; 2] {
        let off = p.y * self.inv_y - cj as Real;
        let below = (off - self.slack).max(0.0) * self.side_y;
        let above = (1.0 - off - self.slack).max(0.0) * self.side_y;
        let k = (1.0 - RING_SLACK) as Real;
        [below * below * k, above * above * k]
    }
}

/// The `PlaneGrid::block_key` of a grid: every spark outside a query's 3 x 3 block
/// is at least `1 - 2^-23 max(cx, cy)` cells from it along x or y (see [`RingBounds`]).
fn block_key(inv_cell: Vector, cx: usize, cy: usize) -> u64 {
    let cells = 1.0 - cx.max(cy) as f64 * 2f64.powi(-23);
    let side = (1.0 / f64::from(inv_cell.x)).min(1.0 / f64::from(inv_cell.y));
    let bound2 = (cells * side).powi(2) * (1.0 - RING_SLACK);
    // Rounded to f32 from below (the extra factor exceeds the rounding).
    pair_key((bound2 * (1.0 - 1e-6)) as Real, 0)
}

/// Lower bounds on the distance from a query to the sparks outside the square of cells
/// it has searched.
///
/// In cell units `u = x inv_x` (an exact product in `f64`), a spark binned into column
/// `a` has `fl(u) >= a`, so `u >= a (1 - 2^-24)`, and, unless `a` is the last column
/// (which also takes the positions clamped in from beyond), `fl(u) < a + 1`, so
/// `u < a + 1`; the same along y. A query in column `ci` that has searched columns
/// `ci - m ..= ci + m` is therefore more than `u - (ci - m)` cells from any spark left of
/// them and at least `(ci + m + 1)(1 - 2^-24) - u` cells from any spark right of them;
/// beyond the grid's edges there are no sparks.
struct RingBounds {
    /// Gap in cells, less the ring number, towards each side: left, right, below, above.
    gap: [f64; 4],
    /// Cells beyond the query's cell on each side.
    room: [usize; 4],
    /// Cell sides in domain units, along x and y.
    side: [f64; 2],
}

impl RingBounds {
    fn new(p: Vector, inv_cell: Vector, (ci, cj): (usize, usize), (cx, cy): (usize, usize)) -> Self {
        let du = f64::from(p.x) * f64::from(inv_cell.x) - ci as f64;
        let dv = f64::from(p.y) * f64::from(inv_cell.y) - cj as f64;
        // `(ci + m + 1) 2^-24 <= cx 2^-23`: the far edges' rounding, in cells.
        let (ex, ey) = (cx as f64 * 2f64.powi(-23), cy as f64 * 2f64.powi(-23));
        Self {
            gap: [du - 1.0, -du - ex, dv - 1.0, -dv - ey],
            room: [ci, cx - 1 - ci, cj, cy - 1 - cj],
            side: [1.0 / f64::from(inv_cell.x), 1.0 / f64::from(inv_cell.y)],
        }
    }

    /// A lower bound on the squared distance, as an `f32` squared distance computes it,
    /// from the query to any spark outside rings `0..ring` (the square of Chebyshev radius
    /// `ring - 1` cells around its own cell), or `None` when that square covers the grid.
    fn gap2(&self, ring: usize) -> Option<f64> {
        let mut g = f64::INFINITY;
        for d in 0..4 {
            if self.room[d] >= ring {
                g = g.min((self.gap[d] + ring as f64).max(0.0) * self.side[d / 2]);
            }
        }
        (g < f64::INFINITY).then_some(g * g * (1.0 - RING_SLACK))
    }
}

/// A candidate `(d2, j)` packed into one `u64`. A squared distance is a non-negative
/// float (`+inf` at worst, never NaN: positions here are finite), whose bits order as the
/// float does, so the lexicographic minimum of `(d2, j)` is the integer minimum of the
/// keys (branch-free).
#[inline(always)]
pub(crate) fn pair_key(d2: Real, j: u32) -> u64 {
    (u64::from(d2.to_bits()) << 32) | u64::from(j)
}

/// The smallest [`pair_key`] among `positions` (with their `indices`) around `p`.
#[inline]
fn nearest_in(positions: &[Vector], indices: &[u32], p: Vector) -> u64 {
    let mut best = u64::MAX;
    for (q, &j) in positions.iter().zip(indices) {
        best = best.min(pair_key((*q - p).length_squared(), j));
        // Unbeatable; and a loop with an exit stays scalar, which suits these short runs.
        if best == 0 {
            break;
        }
    }
    best
}

/// How much more crowded than an even spread over the domain the sparks are, as seen
/// from a typical spark: the density around a spark, averaged over sparks, over the
/// domain's mean density (at least 1). Estimated from an evenly strided sample binned
/// into [`SAMPLE_CELLS`]^2 coarse cells, as the chance that two sampled sparks share a
/// coarse cell times the number of coarse cells. It only sizes the cells, so it need not
/// be exact; it is deterministic.
fn crowding(extent: Vector, positions: &[Vector], counts: &mut Vec<u32>) -> f64 {
    const CELLS: usize = SAMPLE_CELLS * SAMPLE_CELLS;
    counts.clear();
    counts.resize(CELLS, 0);
    let inv = Vector::new(SAMPLE_CELLS as Real / extent.x, SAMPLE_CELLS as Real / extent.y);
    let binner = Binner::new(inv, SAMPLE_CELLS, SAMPLE_CELLS);
    let (mut sampled, mut pairs) = (0u64, 0u64);
    for &p in positions.iter().step_by((positions.len() / SAMPLE_SIZE).max(1)) {
        if let Some(c) = counts.get_mut(binner.bin(p) as usize) {
            pairs += u64::from(*c);
            *c += 1;
            sampled += 1;
        }
    }
    if sampled < 2 {
        return 1.0;
    }
    let shared = 2.0 * pairs as f64 / (sampled * (sampled - 1)) as f64;
    (shared * CELLS as f64).max(1.0)
}

/// Cells per axis: side about [`SPARKS_PER_CELL`] sparks' worth of area at the density
/// a typical spark sees (the domain's mean density times `crowding`), but no less than
/// `radius / `[`CELLS_PER_RADIUS`] and no more than `radius` (with margin); at most
/// [`MAX_CELLS_PER_AXIS`] per axis and `4 n` (at least 1) in total.
fn cell_counts(extent: Vector, radius: Real, n: usize, crowding: f64) -> (usize, usize) {
    if !(radius > 0.0 && radius.is_finite()) {
        return (1, 1);
    }
    let r = f64::from(radius);
    let area = f64::from(extent.x) * f64::from(extent.y);
    let spacing = (SPARKS_PER_CELL * area / (n.max(1) as f64 * crowding)).sqrt();
    let side = spacing.clamp(r / CELLS_PER_RADIUS, r * (1.0 + CELL_MARGIN));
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

/// Maps a position to its bin: the cell it lies in (clamped into the grid), row-major,
/// or the overflow bin `cells_x * cells_y` for a non-finite position.
#[derive(Debug, Clone, Copy, Default)]
struct Binner {
    inv_cell: Vector,
    /// The last column and row, as floats.
    last: Vector,
    cells_x: u32,
    overflow: u32,
}

impl Binner {
    fn new(inv_cell: Vector, cells_x: usize, cells_y: usize) -> Self {
        Self {
            inv_cell,
            last: Vector::new((cells_x - 1) as Real, (cells_y - 1) as Real),
            cells_x: cells_x as u32,
            overflow: (cells_x * cells_y) as u32,
        }
    }

    #[inline(always)]
    fn bin(&self, p: Vector) -> u32 {
        if !p.is_finite() {
            return self.overflow;
        }
        // Clamped in floating point (negatives -> 0, beyond -> the last cell), then
        // truncated: the same as truncating first and clamping the integer.
        let c = (p * self.inv_cell).max(Vector::ZERO).min(self.last);
        c.y as u32 * self.cells_x + c.x as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape() -> GridShape {
        GridShape::new(64, 32).unwrap()
    }

    #[test]
    fn cell_counts_respect_radius_density_and_caps() {
        let e = shape().extent();
        // Sparse: the radius bounds the cells.
        let (cx, cy) = cell_counts(e, 0.1, 10, 1.0);
        assert_eq!((cx, cy), (9, 4));
        assert!(e.x / cx as Real >= 0.1 && e.y / cy as Real >= 0.1);
        // Denser: about SPARKS_PER_CELL sparks per cell, more cells where crowded.
        let (cx, cy) = cell_counts(e, 0.1, 1000, 1.0);
        assert_eq!((cx, cy), (31, 15));
        let (cx, cy) = cell_counts(e, 0.1, 1000, 4.0);
        assert_eq!((cx, cy), (63, 31));
        // But cells no smaller than radius / CELLS_PER_RADIUS.
        let (cx, cy) = cell_counts(e, 0.125, 1_000_000, 1.0);
        assert_eq!((cx, cy), (128, 64));
        // A tiny radius is capped by 4 n cells.
        let (cx, cy) = cell_counts(e, 1e-9, 10, 1.0);
        assert!(cx * cy <= 40 && cx >= 1 && cy >= 1);
        // And by the per-axis cap.
        let (cx, cy) = cell_counts(e, 1e-9, 1 << 30, 1.0);
        assert!(cx <= MAX_CELLS_PER_AXIS && cy <= MAX_CELLS_PER_AXIS);
        // A radius wider than the domain: cells of radius / 16, or one cell when sparse.
        assert_eq!(cell_counts(e, 5.0, 100, 1.0), (3, 1));
        assert_eq!(cell_counts(e, 5.0, 2, 1.0), (1, 1));
        assert_eq!(cell_counts(e, Real::NAN, 100, 1.0), (1, 1));
    }

    #[test]
    fn crowding_sees_clusters() {
        let e = shape().extent();
        let mut counts = Vec::new();
        // An even lattice over the domain: about 1.
        let even: Vec<Vector> = (0..128 * 64)
            .map(|k| Vector::new((k % 128) as Real / 128.0, (k / 128) as Real / 128.0))
            .collect();
        let c = crowding(e, &even, &mut counts);
        assert!((1.0..1.1).contains(&c), "{c}");
        // All in one sixteenth of the domain: about 16.
        let packed: Vec<Vector> = even.iter().map(|p| *p * 0.25).collect();
        let c = crowding(e, &packed, &mut counts);
        assert!((15.0..17.0).contains(&c), "{c}");
        // Too few finite sparks to tell.
        assert_eq!(crowding(e, &[Vector::splat(Real::NAN), Vector::ZERO], &mut counts), 1.0);
        assert_eq!(crowding(e, &[], &mut counts), 1.0);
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
