//! The paper-claim metrics (docs/model.md, "What the figures claim, as numbers").

use ff_grid::{Dim, GridShape, Real};

/// Neighbourhoods for the speed spread: the domain is cut into cells of this many grid
/// cells per side (16 at 256^2: a 16 x 16 tiling).
pub const NEIGHBOURHOOD_CELLS: usize = 16;

/// A neighbourhood needs at least this many sparks to contribute a spread.
pub const MIN_NEIGHBOURS: u32 = 4;

/// A horizontal velocity below this (domain units per second) has no direction: sign
/// flips through it are not counted as reversals.
pub const REVERSAL_DEADBAND: Real = 1e-3;

/// A spark is in cool air for the Fig. 3 spread ([`StepMetrics::cool_spread`]) when its
/// normalised temperature `T_i` is below this (docs/model.md: `T_i < 0.1`). Fixed, unlike
/// `sparks.cool_threshold`, which only sets the plain [`StepMetrics::cool_fraction`].
pub const COOL_SPREAD_TEMPERATURE: Real = 0.1;

/// Tiles per domain width for the Fig. 3 spread: the domain (one unit wide, `ny h` high)
/// is cut into square tiles of side `1 / COOL_SPREAD_TILES`, `COOL_SPREAD_TILES` across and
/// `ceil(COOL_SPREAD_TILES * ny h)` up (8 x 8 cells each at 256 cells across). The tiling
/// follows the domain, not the grid, so the measure means the same at any resolution.
pub const COOL_SPREAD_TILES: usize = 32;

/// The metrics of one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StepMetrics {
    /// Fraction of live sparks whose normalised temperature is below
    /// `sparks.cool_threshold`. Reported for information, not a claim: Fig. 3 is about
    /// the *spread* of the cool sparks ([`StepMetrics::cool_spread`]); the chaos term
    /// speeds up exactly the sparks in cool air, so under `paper` they also leave sooner.
    pub cool_fraction: f64,
    /// Mean over neighbourhoods (weighted by spark count) of the coefficient of variation
    /// of speed, `std / mean` (Fig. 5: `paper` has widely different speeds side by side).
    pub speed_spread: f64,
    /// Sparks whose horizontal velocity changed sign this step (Fig. 2's zigzag).
    pub reversals: u64,
    /// Total upward distance the live sparks moved this step (domain units).
    pub rise: f64,
    /// Fraction of live sparks of the dispersed kind (Fig. 4).
    pub dispersed_fraction: f64,
    /// Fraction of live sparks that are dispersed *and* in cool air (Fig. 3's "dispersed
    /// sparks in cool air"; structurally 0 without the chaos term).
    pub dispersed_cool_fraction: f64,
    /// Fraction of the neighbourhoods (the [`NEIGHBOURHOOD_CELLS`] tiling) holding at
    /// least one spark: how far the sparks have spread into the air around the flame
    /// (Fig. 3: `kim2017` sparks stay on the flame's flow structures).
    pub coverage: f64,
    /// Fraction of the domain's tiles (the [`COOL_SPREAD_TILES`] tiling) holding at least
    /// one spark in cool air (`T_i <` [`COOL_SPREAD_TEMPERATURE`]): how far the cool sparks
    /// have spread (Fig. 3, read as spread: `paper` keeps cool sparks over clearly more of
    /// the domain than `kim2017`). In `[0, 1]`; 0 without live sparks.
    pub cool_spread: f64,
}

/// Run-level accumulation of [`StepMetrics`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RunMetrics {
    /// Steps accumulated.
    pub steps: u64,
    /// Mean of the per-step cool fraction over steps with live sparks.
    pub cool_fraction: f64,
    /// Mean of the per-step speed spread over steps with a measurable spread.
    pub speed_spread: f64,
    /// Horizontal reversals per unit of rise, over the whole run.
    pub reversals_per_rise: f64,
    /// Mean dispersed fraction over steps with live sparks.
    pub dispersed_fraction: f64,
    /// Mean dispersed-and-cool fraction over steps with live sparks.
    pub dispersed_cool_fraction: f64,
    /// Mean coverage over steps with live sparks.
    pub coverage: f64,
    /// Mean cool spread over steps with live sparks (the Fig. 3 claim).
    pub cool_spread: f64,
    /// Sums behind the means.
    #[cfg_attr(feature = "serde", serde(skip))]
    sums: Sums,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Sums {
    cool: f64,
    cool_n: u64,
    spread: f64,
    spread_n: u64,
    reversals: u64,
    rise: f64,
    dispersed: f64,
    dispersed_cool: f64,
    coverage: f64,
    cool_spread: f64,
}

impl RunMetrics {
    /// The metrics and their sums as 64-bit words (floats by their bits), for checkpoints.
    #[cfg(feature = "serde")]
    pub(crate) fn to_words(self) -> Vec<u64> {
        let s = &self.sums;
        vec![
            self.steps,
            self.cool_fraction.to_bits(),
            self.speed_spread.to_bits(),
            self.reversals_per_rise.to_bits(),
            self.dispersed_fraction.to_bits(),
            self.dispersed_cool_fraction.to_bits(),
            self.coverage.to_bits(),
            self.cool_spread.to_bits(),
            s.cool.to_bits(),
            s.cool_n,
            s.spread.to_bits(),
            s.spread_n,
            s.reversals,
            s.rise.to_bits(),
            s.dispersed.to_bits(),
            s.dispersed_cool.to_bits(),
            s.coverage.to_bits(),
            s.cool_spread.to_bits(),
        ]
    }

    /// The inverse of [`RunMetrics::to_words`]; `None` for the wrong number of words.
    #[cfg(feature = "serde")]
    pub(crate) fn from_words(w: &[u64]) -> Option<Self> {
        let &[
            steps,
            cool_f,
            spread_f,
            rpr,
            disp_f,
            disp_cool_f,
            cov_f,
            cool_spread_f,
            cool,
            cool_n,
            spread,
            spread_n,
            reversals,
            rise,
            dispersed,
            dispersed_cool,
            coverage,
            cool_spread,
        ] = w
        else {
            return None;
        };
        let f = f64::from_bits;
        Some(Self {
            steps,
            cool_fraction: f(cool_f),
            speed_spread: f(spread_f),
            reversals_per_rise: f(rpr),
            dispersed_fraction: f(disp_f),
            dispersed_cool_fraction: f(disp_cool_f),
            coverage: f(cov_f),
            cool_spread: f(cool_spread_f),
            sums: Sums {
                cool: f(cool),
                cool_n,
                spread: f(spread),
                spread_n,
                reversals,
                rise: f(rise),
                dispersed: f(dispersed),
                dispersed_cool: f(dispersed_cool),
                coverage: f(coverage),
                cool_spread: f(cool_spread),
            },
        })
    }

    /// Adds one step (`live` sparks, `spread_valid` when a spread could be measured).
    pub fn add(&mut self, m: &StepMetrics, live: usize, spread_valid: bool) {
        self.steps += 1;
        let s = &mut self.sums;
        if live > 0 {
            s.cool += m.cool_fraction;
            s.dispersed += m.dispersed_fraction;
            s.dispersed_cool += m.dispersed_cool_fraction;
            s.coverage += m.coverage;
            s.cool_spread += m.cool_spread;
            s.cool_n += 1;
        }
        if spread_valid {
            s.spread += m.speed_spread;
            s.spread_n += 1;
        }
        s.reversals += m.reversals;
        s.rise += m.rise;
        let mean = |a: f64, n: u64| if n > 0 { a / n as f64 } else { 0.0 };
        self.cool_fraction = mean(s.cool, s.cool_n);
        self.dispersed_fraction = mean(s.dispersed, s.cool_n);
        self.dispersed_cool_fraction = mean(s.dispersed_cool, s.cool_n);
        self.coverage = mean(s.coverage, s.cool_n);
        self.cool_spread = mean(s.cool_spread, s.cool_n);
        self.speed_spread = mean(s.spread, s.spread_n);
        self.reversals_per_rise = if s.rise > 0.0 { s.reversals as f64 / s.rise } else { 0.0 };
    }
}

/// Per-neighbourhood sums, reused every step (no allocation once sized).
#[derive(Debug, Clone, Default)]
pub(crate) struct SpreadBins {
    count: Vec<u32>,
    sum: Vec<f64>,
    sum_sq: Vec<f64>,
    nx: usize,
    ny: usize,
    nz: usize,
}

impl SpreadBins {
    /// Speed spread over neighbourhoods (`None` when no neighbourhood is populated enough)
    /// and the fraction of neighbourhoods holding a spark.
    pub(crate) fn spread<D: Dim>(
        &mut self,
        shape: &GridShape,
        positions: &[D],
        speeds: impl Iterator<Item = Real>,
    ) -> (Option<f64>, f64) {
        self.nx = shape.nx().div_ceil(NEIGHBOURHOOD_CELLS);
        self.ny = shape.ny().div_ceil(NEIGHBOURHOOD_CELLS);
        self.nz = if D::DIM == 3 { shape.nz().div_ceil(NEIGHBOURHOOD_CELLS) } else { 1 };
        let n = self.nx * self.ny * self.nz;
        for v in [&mut self.sum, &mut self.sum_sq] {
            v.clear();
            v.resize(n, 0.0);
        }
        self.count.clear();
        self.count.resize(n, 0);
        let cell = shape.h() * NEIGHBOURHOOD_CELLS as Real;
        for (p, s) in positions.iter().zip(speeds) {
            let i = ((p.axis(0) / cell) as usize).min(self.nx - 1);
            let j = ((p.axis(1) / cell) as usize).min(self.ny - 1);
            let k = if D::DIM == 3 { ((p.axis(2) / cell) as usize).min(self.nz - 1) } else { 0 };
            let b = (k * self.ny + j) * self.nx + i;
            self.count[b] += 1;
            self.sum[b] += f64::from(s);
            self.sum_sq[b] += f64::from(s) * f64::from(s);
        }
        let (mut weighted, mut total) = (0.0, 0u64);
        for b in 0..n {
            let c = self.count[b];
            if c < MIN_NEIGHBOURS {
                continue;
            }
            let mean = self.sum[b] / f64::from(c);
            if mean <= 0.0 {
                continue;
            }
            let var = (self.sum_sq[b] / f64::from(c) - mean * mean).max(0.0);
            weighted += f64::from(c) * var.sqrt() / mean;
            total += u64::from(c);
        }
        let occupied = self.count.iter().filter(|&&c| c > 0).count();
        ((total > 0).then(|| weighted / total as f64), occupied as f64 / n as f64)
    }
}

/// The tiles of the Fig. 3 spread that hold a spark in cool air: one bit per tile, reused
/// every step (no allocation once sized).
#[derive(Debug, Clone, Default)]
pub(crate) struct CoolTiles {
    bits: Vec<u64>,
    rows: usize,
    /// Tiles along z (1 in 2D).
    slabs: usize,
    occupied: usize,
}

impl CoolTiles {
    /// Clears every tile for a new step on `shape`'s domain.
    pub(crate) fn clear(&mut self, shape: &GridShape) {
        // ceil(COOL_SPREAD_TILES * ny h) with h = 1 / nx, in integers.
        self.rows = (COOL_SPREAD_TILES * shape.ny()).div_ceil(shape.nx()).max(1);
        self.slabs =
            if shape.is_3d() { (COOL_SPREAD_TILES * shape.nz()).div_ceil(shape.nx()).max(1) } else { 1 };
        self.bits.clear();
        self.bits.resize((COOL_SPREAD_TILES * self.rows * self.slabs).div_ceil(64), 0);
        self.occupied = 0;
    }

    /// Marks the tile holding `p` (clamped into the domain; NaN reads as the first tile).
    #[inline]
    pub(crate) fn mark<D: Dim>(&mut self, p: D) {
        let scale = COOL_SPREAD_TILES as Real;
        let i = ((p.axis(0) * scale) as usize).min(COOL_SPREAD_TILES - 1);
        let j = ((p.axis(1) * scale) as usize).min(self.rows - 1);
        let k = if D::DIM == 3 { ((p.axis(2) * scale) as usize).min(self.slabs - 1) } else { 0 };
        let b = (k * self.rows + j) * COOL_SPREAD_TILES + i;
        let (word, bit) = (&mut self.bits[b / 64], 1u64 << (b % 64));
        self.occupied += usize::from(*word & bit == 0);
        *word |= bit;
    }

    /// Distinct tiles marked since [`CoolTiles::clear`].
    pub(crate) fn occupied(&self) -> usize {
        self.occupied
    }

    /// Those tiles as a fraction of all tiles.
    pub(crate) fn fraction(&self) -> f64 {
        self.occupied() as f64 / (COOL_SPREAD_TILES * self.rows * self.slabs) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ff_grid::{Vector, Vector3};

    #[test]
    fn cool_tiles_count_distinct_tiles_of_a_32nd_of_the_width() {
        // 256 x 128 cells: one unit wide, half a unit high: 32 x 16 tiles of 8 cells.
        let shape = GridShape::new(256, 128).unwrap();
        let mut t = CoolTiles::default();
        t.clear(&shape);
        assert_eq!(t.rows, 16);
        let tile = 1.0 / 32.0;
        t.mark(Vector::new(0.1 * tile, 0.1 * tile));
        t.mark(Vector::new(0.9 * tile, 0.9 * tile)); // the same tile
        t.mark(Vector::new(1.1 * tile, 0.5 * tile)); // its right neighbour
        t.mark(Vector::new(1.0, 0.5)); // the top-right corner, clamped in
        t.mark(Vector::new(0.99, 0.49)); // the same tile
        assert_eq!(t.occupied(), 3);
        assert_eq!(t.fraction(), 3.0 / 512.0);
        t.clear(&shape);
        assert_eq!(t.occupied(), 0);
        // A height that is not a whole number of tiles rounds up: 48 x 64 -> 32 x 43.
        t.clear(&GridShape::new(48, 64).unwrap());
        assert_eq!(t.rows, 43);
        t.mark(Vector::new(0.5, 64.0 / 48.0));
        assert_eq!(t.occupied(), 1);
    }

    #[test]
    fn cool_tiles_are_cubes_in_3d() {
        // 64 x 32 x 16 cells: 32 x 16 x 8 tiles of 2 cells.
        let shape = GridShape::new_3d(64, 32, 16).unwrap();
        let mut t = CoolTiles::default();
        t.clear(&shape);
        assert_eq!((t.rows, t.slabs), (16, 8));
        let tile = 1.0 / 32.0;
        t.mark(Vector3::new(0.5 * tile, 0.5 * tile, 0.5 * tile));
        t.mark(Vector3::new(0.5 * tile, 0.5 * tile, 1.5 * tile)); // one slab further back
        t.mark(Vector3::new(0.6 * tile, 0.4 * tile, 1.4 * tile)); // the same tile
        assert_eq!(t.occupied(), 2);
        assert_eq!(t.fraction(), 2.0 / (32.0 * 16.0 * 8.0));
    }
}
