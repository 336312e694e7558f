//! The paper-claim metrics (MODEL.md, "What the figures claim, as numbers").

use ff_grid::{GridShape, Real, Vector};

/// Neighbourhoods for the speed spread: the domain is cut into cells of this many grid
/// cells per side (16 at 256^2: a 16 x 16 tiling).
pub const NEIGHBOURHOOD_CELLS: usize = 16;

/// A neighbourhood needs at least this many sparks to contribute a spread.
pub const MIN_NEIGHBOURS: u32 = 4;

/// A horizontal velocity below this (domain units per second) has no direction: sign
/// flips through it are not counted as reversals.
pub const REVERSAL_DEADBAND: Real = 1e-3;

/// The metrics of one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StepMetrics {
    /// Fraction of live sparks whose normalised temperature is below
    /// `sparks.cool_threshold` (Fig. 3: `paper` keeps more sparks in cool air).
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
            s.cool.to_bits(),
            s.cool_n,
            s.spread.to_bits(),
            s.spread_n,
            s.reversals,
            s.rise.to_bits(),
            s.dispersed.to_bits(),
            s.dispersed_cool.to_bits(),
            s.coverage.to_bits(),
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
            cool,
            cool_n,
            spread,
            spread_n,
            reversals,
            rise,
            dispersed,
            dispersed_cool,
            coverage,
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
}

impl SpreadBins {
    /// Speed spread over neighbourhoods (`None` when no neighbourhood is populated enough)
    /// and the fraction of neighbourhoods holding a spark.
    pub(crate) fn spread(
        &mut self,
        shape: &GridShape,
        positions: &[Vector],
        speeds: impl Iterator<Item = Real>,
    ) -> (Option<f64>, f64) {
        self.nx = shape.nx().div_ceil(NEIGHBOURHOOD_CELLS);
        self.ny = shape.ny().div_ceil(NEIGHBOURHOOD_CELLS);
        let n = self.nx * self.ny;
        for v in [&mut self.sum, &mut self.sum_sq] {
            v.clear();
            v.resize(n, 0.0);
        }
        self.count.clear();
        self.count.resize(n, 0);
        let cell = shape.h() * NEIGHBOURHOOD_CELLS as Real;
        for (p, s) in positions.iter().zip(speeds) {
            let i = ((p.x / cell) as usize).min(self.nx - 1);
            let j = ((p.y / cell) as usize).min(self.ny - 1);
            let b = j * self.nx + i;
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
