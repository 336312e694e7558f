//! The 3D form of the nearest-neighbour search: cubic cells sized for about one spark
//! each, a counting sort into them, and a query that searches rings of cells around each
//! spark until nothing unsearched can be nearer than the best found (or within the
//! radius).

use ff_grid::par::{CHUNK, for_each_chunk, for_each_item};
use ff_grid::{GridShape, Real, Vector3};

use crate::neighbour::{NO_NEIGHBOUR, pair_key};

/// Most cells along one axis of the 3D grid.
const MAX_CELLS_PER_AXIS: usize = 1024;

/// Sparks per cell the cell size aims at, at the density a typical spark sees: one ring
/// of 26 cells then almost always holds the nearest neighbour (beyond one cell side with
/// probability `exp(-4 pi / 3)`, 1.5%).
const SPARKS_PER_CELL: f64 = 1.0;

/// Cells per radius at most: bounds the rings of cells a query may search.
const CELLS_PER_RADIUS: f64 = 8.0;

/// Coarse cells per axis over which [`crowding`] counts its sample.
const SAMPLE_CELLS: usize = 16;

/// Sparks [`crowding`] samples, at most.
const SAMPLE_SIZE: usize = 1 << 13;

/// The relative slack by which a ring's bound on the squared distance undercuts the exact
/// bound: it covers the rounding of the bound and of a computed `f32` squared distance,
/// with room to spare (as in the 2D search).
const RING_SLACK: f64 = 1e-5;

/// [`pair_key`]s below this are at distance 0.
const ZERO_KEYS: u64 = 1 << 32;

/// The 3D search: see [`NeighbourGrid`](crate::NeighbourGrid) for the semantics, which
/// are the same in both dimensions (inclusive radius, nearest wins, ties to the smaller
/// index, non-finite positions have no neighbour and are nobody's).
///
/// Cells are cubes of about [`SPARKS_PER_CELL`] spark's worth of volume at the density a
/// typical spark sees (the mean density times a crowding factor estimated from a strided
/// sample), no smaller than `radius / 8`, at most 1024 per axis and `4 n` in total.
/// Sparks are counting-sorted into cells (positions copied into cell order for a
/// contiguous scan). A query searches its own cell, then ring after ring of cells (the
/// cells at Chebyshev distance 1, 2, ... from its own) until a lower bound on the distance
/// to every unsearched cell exceeds the best found so far, which starts at the radius:
/// the bound accounts for the rounding of the cell index and of the squared distance, so
/// the answer is exactly the brute-force one. Queries run in slot order over fixed chunks,
/// each answer depending only on the positions.
#[derive(Debug, Clone, Default)]
pub(crate) struct SpaceGrid {
    cells: [usize; 3],
    inv_cell: Vector3,
    radius: Real,
    /// Per spark: its bin while building, then its slot.
    rank: Vec<u32>,
    /// `bin_start[b]..bin_start[b + 1]` are the slots of bin `b`; the last bin holds the
    /// non-finite positions.
    bin_start: Vec<u32>,
    /// Spark indices by slot.
    sorted: Vec<u32>,
    /// Positions by slot.
    sorted_pos: Vec<Vector3>,
    /// Query answers by slot.
    found: Vec<u32>,
    /// Sample counts per coarse cell, for [`crowding`].
    sample: Vec<u32>,
}

impl SpaceGrid {
    pub(crate) fn build(&mut self, shape: &GridShape, positions: &[Vector3], radius: Real) {
        let n = positions.len();
        assert!(n < u32::MAX as usize, "NeighbourGrid holds fewer than u32::MAX sparks");
        self.radius = radius;
        let extent = shape.extent3();
        let crowding = crowding(extent, positions, &mut self.sample);
        self.cells = cell_counts(extent, radius, n, crowding);
        let [cx, cy, cz] = self.cells;
        self.inv_cell = Vector3::new(cx as Real / extent.x, cy as Real / extent.y, cz as Real / extent.z);
        let binner = Binner::new(self.inv_cell, self.cells);
        let n_bins = cx * cy * cz + 1;

        self.rank.resize(n, 0);
        for_each_item(&mut self.rank, |i, b| *b = binner.bin(positions[i]));
        self.bin_start.clear();
        self.bin_start.resize(n_bins + 1, 0);
        for &b in &self.rank {
            self.bin_start[b as usize + 1] += 1;
        }
        for b in 0..n_bins {
            self.bin_start[b + 1] += self.bin_start[b];
        }
        self.sorted.resize(n, 0);
        self.sorted_pos.resize(n, Vector3::ZERO);
        // Scatter with bin_start[b] as the cursor of bin b; afterwards it is the end of
        // bin b, so shift back by one to restore the starts.
        for (i, r) in self.rank.iter_mut().enumerate() {
            let slot = &mut self.bin_start[*r as usize];
            self.sorted[*slot as usize] = i as u32;
            self.sorted_pos[*slot as usize] = positions[i];
            *r = *slot;
            *slot += 1;
        }
        self.bin_start.copy_within(..n_bins, 1);
        self.bin_start[0] = 0;
    }

    pub(crate) fn find_nearest(
        &mut self,
        shape: &GridShape,
        positions: &[Vector3],
        radius: Real,
        out: &mut Vec<u32>,
    ) {
        self.build(shape, positions, radius);
        let n = positions.len();
        out.clear();
        out.resize(n, NO_NEIGHBOUR);
        if !(radius > 0.0 && radius.is_finite()) {
            return;
        }
        let r2 = radius * radius;
        let mut found = std::mem::take(&mut self.found);
        found.clear();
        found.resize(n, NO_NEIGHBOUR);
        let this = &*self;
        let finite_end = this.bin_start[this.bin_start.len() - 2] as usize;
        let binner = Binner::new(this.inv_cell, this.cells);
        // Queries in slot order (neighbouring queries read neighbouring memory); each
        // reads only the sorted positions: the same answer on any number of threads.
        for_each_chunk(&mut found[..], |c, chunk| {
            let base = c * CHUNK;
            for (s, o) in (base..).zip(chunk.iter_mut()) {
                if s >= finite_end {
                    break; // non-finite positions: the last bin
                }
                let p = this.sorted_pos[s];
                *o = this.nearest_of_slot(s, p, binner.bin(p) as usize, r2);
            }
        });
        let (rank, found_ref) = (&self.rank, &found);
        for_each_item(out, |i, o| *o = found_ref[rank[i] as usize]);
        self.found = found;
    }

    /// The nearest other spark within `sqrt(r2)` of the spark in slot `slot` at `p`, in
    /// bin `bin`.
    #[inline]
    fn nearest_of_slot(&self, slot: usize, p: Vector3, bin: usize, r2: Real) -> u32 {
        let [cx, cy, cz] = self.cells;
        let (ci, cj, ck) = (bin % cx, (bin / cx) % cy, bin / (cx * cy));
        // Nothing found yet: the radius itself, with an index above any spark's, so that
        // a candidate beats it exactly when it lies within the radius.
        let mut best = pair_key(r2, NO_NEIGHBOUR);
        // The own cell. A spark at distance 0 shares the cell (equal coordinates), and a
        // cell lists its sparks by ascending index, so the first one found cannot be
        // beaten.
        let (lo, hi) = (self.bin_start[bin] as usize, self.bin_start[bin + 1] as usize);
        for s in lo..hi {
            if s != slot {
                let key = pair_key((self.sorted_pos[s] - p).length_squared(), self.sorted[s]);
                if key < ZERO_KEYS {
                    return self.sorted[s];
                }
                best = best.min(key);
            }
        }
        let bounds = RingBounds::new(p, self.inv_cell, [ci, cj, ck], self.cells);
        let scan = |row: usize, first: usize, last: usize| {
            let lo = self.bin_start[row * cx + first] as usize;
            let hi = self.bin_start[row * cx + last + 1] as usize;
            nearest_in(&self.sorted_pos[lo..hi], &self.sorted[lo..hi], p)
        };
        for ring in 1.. {
            let Some(gap2) = bounds.gap2(ring) else {
                break; // every cell searched
            };
            if f64::from(Real::from_bits((best >> 32) as u32)) < gap2 {
                break; // nothing unsearched can be as near
            }
            let x0 = ci.saturating_sub(ring);
            let x1 = (ci + ring).min(cx - 1);
            for kk in ck.saturating_sub(ring)..=(ck + ring).min(cz - 1) {
                let z_face = kk.abs_diff(ck) == ring;
                for jj in cj.saturating_sub(ring)..=(cj + ring).min(cy - 1) {
                    let row = kk * cy + jj;
                    if z_face || jj.abs_diff(cj) == ring {
                        best = best.min(scan(row, x0, x1));
                    } else {
                        if ci >= ring {
                            best = best.min(scan(row, ci - ring, ci - ring));
                        }
                        if ci + ring < cx {
                            best = best.min(scan(row, ci + ring, ci + ring));
                        }
                    }
                }
            }
        }
        // The low half is the index, or NO_NEIGHBOUR when nothing was found.
        best as u32
    }

    pub(crate) fn cells(&self) -> [usize; 3] {
        self.cells
    }

    pub(crate) fn cell_size(&self) -> Vector3 {
        self.inv_cell.recip()
    }

    pub(crate) fn radius(&self) -> Real {
        self.radius
    }

    pub(crate) fn sorted_indices(&self) -> &[u32] {
        &self.sorted
    }
}

/// The smallest [`pair_key`] among `positions` (with their `indices`) around `p`:
/// branch-free, so the compiler may vectorise it.
#[inline]
fn nearest_in(positions: &[Vector3], indices: &[u32], p: Vector3) -> u64 {
    positions
        .iter()
        .zip(indices)
        .fold(u64::MAX, |best, (q, &j)| best.min(pair_key((*q - p).length_squared(), j)))
}

/// Lower bounds on the distance from a query to the sparks outside the cube of cells it
/// has searched (the 3D form of the 2D search's ring bounds).
///
/// In cell units `u = x inv_x` (an exact product in `f64`), a spark binned into column
/// `a` has `fl(u) >= a`, so `u >= a (1 - 2^-24)`, and, unless `a` is the last column
/// (which also takes the positions clamped in from beyond), `fl(u) < a + 1`, so
/// `u < a + 1`; the same along y and z. A query in column `ci` that has searched columns
/// `ci - m ..= ci + m` is therefore more than `u - (ci - m)` cells from any spark below
/// them and at least `(ci + m + 1)(1 - 2^-24) - u` cells from any spark above them;
/// beyond the grid's faces there are no sparks.
struct RingBounds {
    /// Gap in cells, less the ring number, towards each side: -x, +x, -y, +y, -z, +z.
    gap: [f64; 6],
    /// Cells beyond the query's cell on each side.
    room: [usize; 6],
    /// Cell sides in domain units, along x, y and z.
    side: [f64; 3],
}

impl RingBounds {
    fn new(p: Vector3, inv_cell: Vector3, c: [usize; 3], cells: [usize; 3]) -> Self {
        let (mut gap, mut room, mut side) = ([0.0; 6], [0; 6], [0.0; 3]);
        for a in 0..3 {
            let inv = f64::from(inv_cell[a]);
            let du = f64::from(p[a]) * inv - c[a] as f64;
            // `(c + m + 1) 2^-24 <= cells 2^-23`: the far faces' rounding, in cells.
            let e = cells[a] as f64 * 2f64.powi(-23);
            gap[2 * a] = du - 1.0;
            gap[2 * a + 1] = -du - e;
            room[2 * a] = c[a];
            room[2 * a + 1] = cells[a] - 1 - c[a];
            side[a] = 1.0 / inv;
        }
        Self { gap, room, side }
    }

    /// A lower bound on the squared distance, as an `f32` squared distance computes it,
    /// from the query to any spark outside rings `0..ring` (the cube of Chebyshev radius
    /// `ring - 1` cells around its own cell), or `None` when that cube covers the grid.
    #[inline]
    fn gap2(&self, ring: usize) -> Option<f64> {
        let mut g = f64::INFINITY;
        for d in 0..6 {
            if self.room[d] >= ring {
                g = g.min((self.gap[d] + ring as f64).max(0.0) * self.side[d / 2]);
            }
        }
        (g < f64::INFINITY).then_some(g * g * (1.0 - RING_SLACK))
    }
}

/// How much more crowded than an even spread over the domain the sparks are, as seen
/// from a typical spark (at least 1): from an evenly strided sample binned into
/// [`SAMPLE_CELLS`]^3 coarse cells, the chance that two sampled sparks share a coarse cell
/// times the number of coarse cells. It only sizes the cells, so it need not be exact; it
/// is deterministic.
fn crowding(extent: Vector3, positions: &[Vector3], counts: &mut Vec<u32>) -> f64 {
    const CELLS: usize = SAMPLE_CELLS * SAMPLE_CELLS * SAMPLE_CELLS;
    counts.clear();
    counts.resize(CELLS + 1, 0);
    let s = SAMPLE_CELLS as Real;
    let binner = Binner::new(Vector3::new(s / extent.x, s / extent.y, s / extent.z), [SAMPLE_CELLS; 3]);
    let (mut sampled, mut pairs) = (0u64, 0u64);
    for &p in positions.iter().step_by((positions.len() / SAMPLE_SIZE).max(1)) {
        let b = binner.bin(p) as usize;
        if b < CELLS {
            pairs += u64::from(counts[b]);
            counts[b] += 1;
            sampled += 1;
        }
    }
    if sampled < 2 {
        return 1.0;
    }
    let shared = 2.0 * pairs as f64 / (sampled * (sampled - 1)) as f64;
    (shared * CELLS as f64).max(1.0)
}

/// Cells per axis: cubes of about [`SPARKS_PER_CELL`] sparks' worth of volume at the
/// density a typical spark sees (the mean density times `crowding`), no smaller than
/// `radius / `[`CELLS_PER_RADIUS`]; at most [`MAX_CELLS_PER_AXIS`] per axis and `4 n` in
/// total (cells then grow).
fn cell_counts(extent: Vector3, radius: Real, n: usize, crowding: f64) -> [usize; 3] {
    if !(radius > 0.0 && radius.is_finite()) {
        return [1, 1, 1];
    }
    let r = f64::from(radius);
    let volume = f64::from(extent.x) * f64::from(extent.y) * f64::from(extent.z);
    let spacing = (SPARKS_PER_CELL * volume / (n.max(1) as f64 * crowding)).cbrt();
    let side = spacing.max(r / CELLS_PER_RADIUS);
    let axis = |e: Real| ((f64::from(e) / side).floor() as usize).clamp(1, MAX_CELLS_PER_AXIS);
    let mut c = [axis(extent.x), axis(extent.y), axis(extent.z)];
    let cap = n.saturating_mul(4).max(1);
    while c[0] * c[1] * c[2] > cap {
        // Halve the longest axis until the total fits: cells only grow.
        let a = (0..3).max_by_key(|&a| c[a]).unwrap_or(0);
        c[a] = (c[a] / 2).max(1);
    }
    c
}
/// Maps a position to its bin: the cell it lies in (clamped into the grid), x fastest,
/// or the overflow bin for a non-finite position.
#[derive(Debug, Clone, Copy)]
struct Binner {
    inv_cell: Vector3,
    last: Vector3,
    cells: [u32; 3],
}

impl Binner {
    fn new(inv_cell: Vector3, cells: [usize; 3]) -> Self {
        let [cx, cy, cz] = cells;
        Self {
            inv_cell,
            last: Vector3::new((cx - 1) as Real, (cy - 1) as Real, (cz - 1) as Real),
            cells: [cx as u32, cy as u32, cz as u32],
        }
    }

    #[inline(always)]
    fn bin(&self, p: Vector3) -> u32 {
        let [cx, cy, cz] = self.cells;
        if !p.is_finite() {
            return cx * cy * cz;
        }
        let c = (p * self.inv_cell).max(Vector3::ZERO).min(self.last);
        (c.z as u32 * cy + c.y as u32) * cx + c.x as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(positions: &[Vector3], radius: Real) -> Vec<u32> {
        let r2 = radius * radius;
        (0..positions.len())
            .map(|i| {
                let p = positions[i];
                if !p.is_finite() {
                    return NO_NEIGHBOUR;
                }
                let mut best = u64::MAX;
                for (j, q) in positions.iter().enumerate() {
                    if j != i && q.is_finite() {
                        best = best.min(pair_key((*q - p).length_squared(), j as u32));
                    }
                }
                if best != u64::MAX && Real::from_bits((best >> 32) as u32) <= r2 {
                    best as u32
                } else {
                    NO_NEIGHBOUR
                }
            })
            .collect()
    }

    #[test]
    fn matches_brute_force_including_edges_and_non_finite() {
        let shape = GridShape::new_3d(16, 24, 12).unwrap();
        let e = shape.extent3();
        let mut state = 12345u64;
        let mut next = || {
            state = ff_grid::seed::splitmix64(state);
            (state >> 40) as Real / (1u64 << 24) as Real
        };
        let mut pos: Vec<Vector3> =
            (0..3000).map(|_| Vector3::new(next() * e.x, next() * e.y, next() * e.z)).collect();
        pos.push(Vector3::new(Real::NAN, 0.1, 0.1));
        pos.push(Vector3::new(-0.5, 2.0, 9.0)); // outside: clamps into an edge cell
        pos.push(pos[7]); // a duplicate
        for radius in [0.01, 0.05, 0.2, 2.0] {
            let mut g = SpaceGrid::default();
            let mut out = Vec::new();
            g.find_nearest(&shape, &pos, radius, &mut out);
            assert_eq!(out, brute(&pos, radius), "radius {radius}");
            let mut sorted = g.sorted_indices().to_vec();
            sorted.sort_unstable();
            assert!(sorted.iter().enumerate().all(|(k, &i)| k as u32 == i));
            let side = g.cell_size().min_element();
            assert!(side >= (radius / 8.0).min(e.min_element()) * 0.999, "radius {radius}: cells of {side}");
        }
    }

    #[test]
    fn the_answer_is_the_same_at_one_and_two_threads() {
        let shape = GridShape::new_3d(32, 32, 32).unwrap();
        let pos: Vec<Vector3> = (0..20_000u32)
            .map(|k| {
                let f = |s: u32| {
                    (ff_grid::seed::splitmix64(u64::from(k * 3 + s)) >> 40) as Real / (1u64 << 24) as Real
                };
                Vector3::new(f(0), f(1), f(2))
            })
            .collect();
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut g = SpaceGrid::default();
                let mut out = Vec::new();
                g.find_nearest(&shape, &pos, 0.02, &mut out);
                out
            })
        };
        assert_eq!(run(1), run(2));
    }
}
