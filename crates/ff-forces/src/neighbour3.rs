//! The 3D form of the nearest-neighbour search: cells at least as wide as the radius, a
//! counting sort into them, and a query over the 3 x 3 x 3 cells around each spark.

use ff_grid::par::{CHUNK, for_each_chunk, for_each_item};
use ff_grid::{GridShape, Real, Vector3};

use crate::neighbour::{NO_NEIGHBOUR, pair_key};

/// Most cells along one axis of the 3D grid.
const MAX_CELLS_PER_AXIS: usize = 512;

/// Relative margin by which a cell is wider than the radius, so that the 27 cells around
/// a spark cover its whole search ball despite the rounding of the cell index.
const CELL_MARGIN: f64 = 1e-3;

/// Sparks per cell the cell size aims at, at the domain's mean density.
const SPARKS_PER_CELL: f64 = 2.0;

/// The 3D search: see [`NeighbourGrid`](crate::NeighbourGrid) for the semantics, which
/// are the same in both dimensions (inclusive radius, nearest wins, ties to the smaller
/// index, non-finite positions have no neighbour and are nobody's).
///
/// Cells are cubes no smaller than the radius (with margin; larger where sparks are few,
/// about two per cell at the mean density, and capped at 512 per axis and `4 n` in
/// total), so every spark within the radius of a query lies in the 27 cells around the
/// query's cell. Sparks are counting-sorted into cells (positions copied into cell order
/// for a contiguous scan); queries run in parallel over fixed chunks, each answer
/// depending only on the positions.
#[derive(Debug, Clone, Default)]
pub(crate) struct SpaceGrid {
    cells: [usize; 3],
    inv_cell: Vector3,
    radius: Real,
    /// Per spark: its bin.
    bin: Vec<u32>,
    /// `bin_start[b]..bin_start[b + 1]` are the slots of bin `b`; the last bin holds the
    /// non-finite positions.
    bin_start: Vec<u32>,
    /// Spark indices by slot.
    sorted: Vec<u32>,
    /// Positions by slot.
    sorted_pos: Vec<Vector3>,
    /// Write cursors of the scatter.
    cursor: Vec<u32>,
}

impl SpaceGrid {
    pub(crate) fn build(&mut self, shape: &GridShape, positions: &[Vector3], radius: Real) {
        let n = positions.len();
        assert!(n < u32::MAX as usize, "NeighbourGrid holds fewer than u32::MAX sparks");
        self.radius = radius;
        let extent = shape.extent3();
        self.cells = cell_counts(extent, radius, n);
        let [cx, cy, cz] = self.cells;
        self.inv_cell = Vector3::new(cx as Real / extent.x, cy as Real / extent.y, cz as Real / extent.z);
        let binner = Binner::new(self.inv_cell, self.cells);
        let n_bins = cx * cy * cz + 1;

        self.bin.resize(n, 0);
        for_each_item(&mut self.bin, |i, b| *b = binner.bin(positions[i]));
        self.bin_start.clear();
        self.bin_start.resize(n_bins + 1, 0);
        for &b in &self.bin {
            self.bin_start[b as usize + 1] += 1;
        }
        for b in 0..n_bins {
            self.bin_start[b + 1] += self.bin_start[b];
        }
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.bin_start[..n_bins]);
        self.sorted.resize(n, 0);
        self.sorted_pos.resize(n, Vector3::ZERO);
        for (i, &b) in self.bin.iter().enumerate() {
            let slot = &mut self.cursor[b as usize];
            self.sorted[*slot as usize] = i as u32;
            self.sorted_pos[*slot as usize] = positions[i];
            *slot += 1;
        }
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
        let [cx, cy, cz] = self.cells;
        let this = &*self;
        // Each spark's query reads only the sorted positions: the same answer on any
        // number of threads.
        for_each_chunk(&mut out[..], |c, chunk| {
            for (k, o) in chunk.iter_mut().enumerate() {
                let i = c * CHUNK + k;
                let b = this.bin[i] as usize;
                if b == cx * cy * cz {
                    continue; // non-finite
                }
                let p = positions[i];
                let (ci, cj, ck) = (b % cx, (b / cx) % cy, b / (cx * cy));
                let mut best = u64::MAX;
                for kk in ck.saturating_sub(1)..=(ck + 1).min(cz - 1) {
                    for jj in cj.saturating_sub(1)..=(cj + 1).min(cy - 1) {
                        let row = (kk * cy + jj) * cx;
                        let lo = this.bin_start[row + ci.saturating_sub(1)] as usize;
                        let hi = this.bin_start[row + (ci + 1).min(cx - 1) + 1] as usize;
                        for s in lo..hi {
                            let j = this.sorted[s];
                            if j as usize != i {
                                best = best.min(pair_key((this.sorted_pos[s] - p).length_squared(), j));
                            }
                        }
                    }
                }
                let d2 = Real::from_bits((best >> 32) as u32);
                if best != u64::MAX && d2 <= r2 {
                    *o = best as u32;
                }
            }
        });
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

/// Cells per axis: cubes of side about [`SPARKS_PER_CELL`] sparks' worth of volume at the
/// mean density, but no less than the radius (with margin); at most
/// [`MAX_CELLS_PER_AXIS`] per axis and `4 n` in total (cells then grow, still covering
/// the radius).
fn cell_counts(extent: Vector3, radius: Real, n: usize) -> [usize; 3] {
    if !(radius > 0.0 && radius.is_finite()) {
        return [1, 1, 1];
    }
    let r = f64::from(radius);
    let volume = f64::from(extent.x) * f64::from(extent.y) * f64::from(extent.z);
    let spacing = (SPARKS_PER_CELL * volume / n.max(1) as f64).cbrt();
    let side = spacing.max(r * (1.0 + CELL_MARGIN));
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
            assert!(
                g.cell_size().min_element() >= radius.min(e.min_element()) * 0.999 || g.cells() == [1, 1, 1]
            );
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
