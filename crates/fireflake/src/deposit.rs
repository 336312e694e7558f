//! Sub-pixel sparks drawn as deposits and one blur, instead of one Gaussian each.
//!
//! Most sparks are narrower than a pixel (a core sigma of 0.5 to 0.75 pixels at the
//! default sizes), and most of a frame's pixels hold some spark's light. Weighing a
//! Gaussian for every pixel around every spark then costs sparks x pixels-a-spark
//! exponentials; for these narrow sparks that is wasted work, since what the eye sees of a
//! sub-pixel spark is how much light it puts where, not its exact width.
//!
//! So a narrow spark ([`FINE_SIGMA`]) is drawn in two steps, whose cost is one pass per
//! pixel of the band plus a few additions per pixel of streak:
//!
//! 1. **Deposit:** its streak is sampled a pixel apart from tail to head, and each sample
//!    adds its share of the streak's light to the four pixels around it (bilinear
//!    weights). The shares keep the light of the Gaussian capsule it stands for: along
//!    the streak `sqrt(2 pi) sigma` per pixel of length, each end's half disc `pi sigma^2`,
//!    brighter toward the head as the exact streak is (`0.35 + 0.65 t`).
//! 2. **Blur:** the band's deposits are blurred once by a small separable Gaussian, so
//!    that with the bilinear deposit's own spread each spark ends up a Gaussian of about
//!    [`CORE_SIGMA`] pixels (cores) or [`HALO_SIGMA`] texels (halos, at half resolution).
//!
//! Wider sparks (large sparks or frames drawn at `scale` 2 and more) keep the exact
//! streak of [`crate::render`], added after the blur.
//!
//! A band of rows deposits into its rows and a margin of the blur's radius above and
//! below it, so that it needs no other band's work: the frame is the same bits at any
//! thread count. A band's light is one [`Light`] a pixel (red, green and blue, and a
//! fourth lane that keeps each addition one vector operation), laid out by
//! [`plane_rows`].

use ff_grid::Vector;
use wide::f32x4;

/// A pixel's light: red, green, blue and an unused lane (always 0), so that adding light
/// to a pixel is one 4-lane operation.
pub(crate) type Light = f32x4;

/// No light.
pub(crate) const DARK: Light = f32x4::ZERO;

/// The light `rgb` as a [`Light`].
#[inline(always)]
pub(crate) fn light(rgb: [f32; 3]) -> Light {
    f32x4::from_array([rgb[0], rgb[1], rgb[2], 0.0])
}

/// The red, green and blue of `l`.
#[inline(always)]
pub(crate) fn rgb(l: Light) -> [f32; 3] {
    let [r, g, b, _] = l.to_array();
    [r, g, b]
}

/// Adds `l * k` to the pixel `p`.
#[inline(always)]
pub(crate) fn add_light(p: &mut Light, l: &Light, k: f32) {
    *p += *l * f32x4::splat(k);
}

/// Core widths (sigma, in pixels) up to which a spark is drawn as a deposit.
pub(crate) const FINE_SIGMA: f32 = 0.75;

/// The Gaussian width (pixels) of a deposited core: the bilinear deposit's spread and the
/// blur's together.
pub(crate) const CORE_SIGMA: f32 = 0.6;

/// The Gaussian width (half-resolution texels) of a deposited halo.
pub(crate) const HALO_SIGMA: f32 = 1.0;

/// The most pixels between a core's deposits: twice its width, for a ripple along the
/// streak under 2%.
pub(crate) const CORE_SPACING: f32 = 2.0 * CORE_SIGMA;

/// The most texels between a halo's deposits.
pub(crate) const HALO_SPACING: f32 = 2.0 * HALO_SIGMA;

/// The blur radius of the cores (rows of margin a band deposits above and below it).
pub(crate) const CORE_MARGIN: usize = 1;

/// The blur radius of the halos, in texels.
pub(crate) const HALO_MARGIN: usize = 2;

/// How far (in pixels, or texels for halos) from its streak a deposited spark's light
/// reaches: the bilinear deposit's pixel and the blur's radius, rounded up.
pub(crate) const fn reach(margin: usize) -> f32 {
    margin as f32 + 1.5
}

/// Rows of the light of a band of `rows` rows blurred with radius `margin`: the rows, the
/// margins above and below, and one scratch row. After [`blur`] the band's light is in
/// its first `rows` rows.
pub(crate) const fn plane_rows(rows: usize, margin: usize) -> usize {
    rows + 2 * margin + 1
}

/// `floor(x)` as an integer (saturating), without a call to libm's `floorf` (the
/// baseline x86-64 target has no rounding instruction): the same value as
/// `x.floor() as i32`, 0 for NaN.
#[inline(always)]
pub(crate) fn floor_i32(x: f32) -> i32 {
    let i = x as i32;
    i.saturating_sub(i32::from(x < i as f32))
}

/// `ceil(x)` as an integer (saturating): the same value as `x.ceil() as i32`, 0 for NaN.
#[inline(always)]
pub(crate) fn ceil_i32(x: f32) -> i32 {
    let i = x as i32;
    i.saturating_add(i32::from(x > i as f32))
}

/// The variance of a bilinear deposit's spread along one axis (a tent of one pixel,
/// averaged over the sample's offset).
const TENT_VARIANCE: f32 = 1.0 / 6.0;

/// A normalised Gaussian blur of radius `r` (at most 2).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Kernel {
    taps: [f32; 5],
    r: usize,
}

impl Kernel {
    /// The blur that widens a bilinear deposit to a Gaussian of `sigma`, cut at radius
    /// `r`.
    pub(crate) fn widening_to(sigma: f32, r: usize) -> Self {
        debug_assert!(r <= 2);
        let var = (sigma * sigma - TENT_VARIANCE).max(1e-3);
        let mut taps = [0.0f32; 5];
        let mut sum = 0.0;
        for (k, t) in taps.iter_mut().enumerate().take(2 * r + 1) {
            let d = k as f32 - r as f32;
            *t = (-d * d / (2.0 * var)).exp();
            sum += *t;
        }
        for t in &mut taps {
            *t /= sum;
        }
        Self { taps, r }
    }

    /// The kernel of the cores.
    pub(crate) fn core() -> Self {
        Self::widening_to(CORE_SIGMA, CORE_MARGIN)
    }

    /// The kernel of the halos.
    pub(crate) fn halo() -> Self {
        Self::widening_to(HALO_SIGMA, HALO_MARGIN)
    }
}

/// One streak, ready to deposit: the streak from `a` to `b` (pixel coordinates of its
/// frame) of a Gaussian width `sigma` and peak light `light`, sampled at most `spacing`
/// apart ([`CORE_SPACING`], [`HALO_SPACING`]): what a band needs of it that does not
/// depend on the band.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Streak {
    a: Vector,
    ab: Vector,
    /// `1 / ab.y`, or 0 for a level streak (every sample can touch every row).
    inv_aby: f32,
    /// Segments; 0 for a point.
    n: u32,
    inv_n: f32,
    /// Light of a whole segment along the streak, before its head weight.
    along: f32,
    /// Light of each end's half disc.
    cap: f32,
    light: Light,
}

impl Streak {
    /// A streak that deposits nothing.
    pub(crate) const NONE: Self = Self {
        a: Vector::ZERO,
        ab: Vector::ZERO,
        inv_aby: 0.0,
        n: 0,
        inv_n: 0.0,
        along: 0.0,
        cap: 0.0,
        light: DARK,
    };

    /// The streak from `a` to `b` of width `sigma`, samples at most `spacing` apart, of
    /// peak light `light`; [`Streak::NONE`] where an end is not finite.
    pub(crate) fn new((a, b): (Vector, Vector), (sigma, spacing): (f32, f32), light: [f32; 3]) -> Self {
        if !(a.is_finite() && b.is_finite()) {
            return Self::NONE;
        }
        let ab = b - a;
        let len = ab.length();
        // The light of the capsule, per pixel of length and in each end's half disc.
        let line = (std::f32::consts::TAU).sqrt() * sigma;
        let cap = std::f32::consts::PI * sigma * sigma;
        // A point (the exact streak weighs it all as its tail) is one sample. Otherwise
        // samples `spacing` apart at most: the blurred streak's ripple along its length
        // stays under 2% (`2 exp(-2 pi^2 sigma^2 / spacing^2)` of a Gaussian of `sigma`).
        let n = if len > 1e-6 { (floor_i32(len / spacing) + 1).clamp(1, 1 << 14) as u32 } else { 0 };
        let inv_n = if n > 0 { 1.0 / n as f32 } else { 0.0 };
        let inv_aby = if ab.y.abs() > 1e-6 { 1.0 / ab.y } else { 0.0 };
        Self { a, ab, inv_aby, n, inv_n, along: line * len * inv_n, cap, light: self::light(light) }
    }
}

/// Adds the streak `s` as bilinear deposits to the rows `first..first + rows` held in
/// `px` (`w` pixels a row from row `first`). Deposits outside those rows or the frame's
/// columns are dropped.
#[inline]
pub(crate) fn deposit(px: &mut [Light], w: usize, first: i32, rows: i32, s: &Streak) {
    let Streak { a, ab, inv_aby, n, inv_n, along, cap, light } = *s;
    let n = n as usize;
    let last = first + rows;
    // The samples whose pixels can be in the rows: `y - 1/2` in `[first - 1, last)`.
    let (ylo, yhi) = (first as f32 - 0.5, last as f32 + 0.5);
    let (y0, y1) = (a.y.min(a.y + ab.y), a.y.max(a.y + ab.y));
    if y1 < ylo || y0 >= yhi {
        return;
    }
    let (mut lo, mut hi) = (0, n);
    if inv_aby != 0.0 && n > 0 {
        let (t0, t1) = ((ylo - a.y) * inv_aby, (yhi - a.y) * inv_aby);
        let (t0, t1) = (t0.min(t1) * n as f32, t0.max(t1) * n as f32);
        // One sample of slack each way: the tests below are the exact ones.
        lo = (floor_i32(t0) - 1).clamp(0, n as i32) as usize;
        hi = (ceil_i32(t1) + 1).clamp(0, n as i32) as usize;
    }
    // The sample `p` (pixel centres at half-integers) weighs `weight` on the four pixels
    // around it. The tests in floats come first (NaN fails them): past them, `p` is at
    // most a pixel before the rows and the columns, so `(f + 1) as i32 - 1` is its
    // floor (or, rounded up by the addition, the next integer, with a bilinear weight
    // of 0 on the row or column dropped: the same light). Nothing here depends on
    // `first`, so a band's samples are the same bits as the whole frame's.
    let (y_lo, y_hi, x_hi) = ((first - 1) as f32, last as f32, w as f32);
    for i in lo..=hi {
        let t = i as f32 * inv_n;
        let head = 0.35 + 0.65 * t;
        // Along the streak, `sqrt(2 pi) sigma` a pixel, the ends with half a step each.
        let weight = if n == 0 {
            2.0 * cap * 0.35
        } else if i == 0 {
            0.5 * along * head + cap * 0.35
        } else if i == n {
            0.5 * along * head + cap
        } else {
            along * head
        };
        let p = a + ab * t;
        let (fx, fy) = (p.x - 0.5, p.y - 0.5);
        if !(fy >= y_lo && fy < y_hi && fx >= -1.0 && fx < x_hi) {
            continue;
        }
        let (i0, j0) = ((fx + 1.0) as i32 - 1, (fy + 1.0) as i32 - 1);
        let (wx, wy) = (fx - i0 as f32, fy - j0 as f32);
        let (w0, w1) = (weight * (1.0 - wy), weight * wy);
        let taps = [(w0 * (1.0 - wx), w0 * wx), (w1 * (1.0 - wx), w1 * wx)];
        if j0 >= first && j0 + 1 < last && i0 >= 0 && i0 + 1 < w as i32 {
            // All four pixels are in the band (most samples): no more tests.
            let at = (j0 - first) as usize * w + i0 as usize;
            let p = &mut px[at..][..w + 2];
            add_light(&mut p[0], &light, taps[0].0);
            add_light(&mut p[1], &light, taps[0].1);
            add_light(&mut p[w], &light, taps[1].0);
            add_light(&mut p[w + 1], &light, taps[1].1);
            continue;
        }
        for (dj, (t0, t1)) in taps.into_iter().enumerate() {
            let j = j0 + dj as i32;
            if j < first || j >= last {
                continue;
            }
            let row = (j - first) as usize * w;
            for (i, k) in [(i0, t0), (i0 + 1, t1)] {
                if i < 0 || i >= w as i32 {
                    continue;
                }
                add_light(&mut px[row + i as usize], &light, k);
            }
        }
    }
}

/// Blurs the deposits of one band held in `px` (`w` a row, [`plane_rows`] of `rows` and
/// the kernel's radius) by `kernel` along rows and columns; the band's light is then in
/// its first `rows` rows. Light blurred past the frame's edges is dropped, as light
/// drawn there is.
pub(crate) fn blur(px: &mut [Light], w: usize, rows: usize, kernel: &Kernel) {
    let r = kernel.r;
    let taps = &kernel.taps[..2 * r + 1];
    let stored = rows + 2 * r;
    debug_assert!(px.len() >= (stored + 1) * w);
    let (body, scratch) = px.split_at_mut(stored * w);
    let scratch = &mut scratch[..w];
    // Along rows, through the scratch row.
    for row in body.chunks_exact_mut(w) {
        scratch.copy_from_slice(row);
        let edge = |x: usize| {
            let mut sum = DARK;
            for (k, t) in taps.iter().enumerate() {
                let xi = x + k;
                if xi >= r && xi - r < w {
                    add_light(&mut sum, &scratch[xi - r], *t);
                }
            }
            sum
        };
        if w <= 2 * r {
            for (x, out) in row.iter_mut().enumerate() {
                *out = edge(x);
            }
            continue;
        }
        for x in (0..r).chain(w - r..w) {
            row[x] = edge(x);
        }
        for (out, window) in row[r..w - r].iter_mut().zip(scratch.windows(2 * r + 1)) {
            let mut sum = DARK;
            for (t, v) in taps.iter().zip(window) {
                add_light(&mut sum, v, *t);
            }
            *out = sum;
        }
    }
    // Along columns: output row `y` (its stored row `y + r`) reads stored rows
    // `y..=y + 2r` and goes to stored row `y`, which no later row reads.
    for y in 0..rows {
        let (head, tail) = body.split_at_mut((y + 1) * w);
        let out = &mut head[y * w..];
        for (x, o) in out.iter_mut().enumerate() {
            let mut sum = DARK;
            add_light(&mut sum, o, taps[0]);
            for (k, t) in taps.iter().enumerate().skip(1) {
                add_light(&mut sum, &tail[(k - 1) * w + x], *t);
            }
            *o = sum;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pixels(w: usize, rows: usize, margin: usize) -> Vec<Light> {
        vec![DARK; plane_rows(rows, margin) * w]
    }

    /// A deposited streak, blurred, keeps the capsule's light, and puts it where the
    /// streak is.
    #[test]
    fn a_deposit_keeps_the_capsules_light() {
        let (w, rows) = (64, 40);
        let k = Kernel::core();
        let mut p = pixels(w, rows, CORE_MARGIN);
        let (a, b) = (Vector::new(20.3, 20.7), Vector::new(31.8, 12.2));
        let sigma = 0.5;
        let s = Streak::new((a, b), (sigma, CORE_SPACING), [1.0, 2.0, 0.5]);
        deposit(&mut p, w, -(CORE_MARGIN as i32), (rows + 2 * CORE_MARGIN) as i32, &s);
        blur(&mut p, w, rows, &k);
        let len = (b - a).length();
        // The exact capsule's light: sqrt(2 pi) sigma per length at the mean head
        // weight, and the two half discs at their ends' weights.
        let want = (std::f32::consts::TAU).sqrt() * sigma * len * (0.35 + 0.325)
            + std::f32::consts::PI * sigma * sigma * 1.35;
        let sum: f32 = p[..rows * w].iter().map(|l| rgb(*l)[0]).sum();
        assert!((sum / want - 1.0).abs() < 1e-3, "{sum} vs {want}");
        let green: f32 = p[..rows * w].iter().map(|l| rgb(*l)[1]).sum();
        assert!((green / sum - 2.0).abs() < 1e-4);
        assert!(p.iter().all(|l| l.to_array()[3] == 0.0), "the fourth lane stays dark");
        // The light is within reach of the segment.
        for y in 0..rows {
            for x in 0..w {
                let v = rgb(p[y * w + x])[0];
                if v > 0.0 {
                    let q = Vector::new(x as f32 + 0.5, y as f32 + 0.5);
                    let t = ((q - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
                    let d = (q - (a + (b - a) * t)).length();
                    assert!(d <= reach(CORE_MARGIN) * std::f32::consts::SQRT_2, "light at {d} px");
                }
            }
        }
        // Brighter toward the head.
        let at = |q: Vector| rgb(p[q.y as usize * w + q.x as usize])[0];
        assert!(at(b) > at(a));
    }

    /// The fast floor and ceiling are libm's, everywhere.
    #[test]
    fn floor_and_ceil_are_libms() {
        let values =
            [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.0, 0.0, -0.5, 0.5, -1.0, 1.0, 2.5e9, -2.5e9];
        let sweep = (-30..34).flat_map(|e| (0..64).map(move |m| (1.0 + m as f32 / 64.0) * 2f32.powi(e)));
        for v in values.into_iter().chain(sweep.flat_map(|v| [v, -v, v + 0.5, -v - 0.5])) {
            assert_eq!(floor_i32(v), v.floor() as i32, "{v}");
            assert_eq!(ceil_i32(v), v.ceil() as i32, "{v}");
        }
    }

    /// A band drawn alone holds the same light as the same rows of the whole frame: the
    /// margins bring in what the neighbouring rows' deposits blur into it.
    #[test]
    fn bands_are_the_rows_of_the_whole() {
        let (w, h) = (48, 48);
        let k = Kernel::halo();
        let m = HALO_MARGIN;
        let streaks = [
            (Vector::new(10.2, 3.1), Vector::new(12.9, 30.4)),
            (Vector::new(40.0, 17.5), Vector::new(5.5, 16.1)),
            (Vector::new(24.0, 24.0), Vector::new(24.0, 24.0)),
        ];
        let draw = |first: usize, rows: usize| {
            let mut p = pixels(w, rows, m);
            for &(a, b) in &streaks {
                let start = first as i32 - m as i32;
                let s = Streak::new((a, b), (0.9, HALO_SPACING), [1.0, 1.0, 1.0]);
                deposit(&mut p, w, start, (rows + 2 * m) as i32, &s);
            }
            blur(&mut p, w, rows, &k);
            p[..rows * w].to_vec()
        };
        let whole = draw(0, h);
        for (first, rows) in [(0, 8), (8, 8), (16, 16), (40, 8)] {
            let band = draw(first, rows);
            // The same additions in the same order: the same bits.
            assert_eq!(band, whole[first * w..][..rows * w], "rows {first}..{}", first + rows);
        }
    }
}
