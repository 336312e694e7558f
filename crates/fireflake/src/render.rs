//! Frames: the flame as a blackbody-like colour map of its temperature, the sparks drawn
//! additively as small glowing points with a motion-blur streak along their velocity.
//!
//! Rendering is deterministic at any thread count: the image is cut into bands of rows,
//! each band adds every spark that touches it in the sparks' order (a deposited spark's
//! samples in a margin around the band too), and each pixel's colour depends on nothing
//! else.
//!
//! # The sparks' cost
//!
//! A spark is two Gaussian streaks: a narrow hot core (its sigma, 0.5 to 4 pixels) and a
//! halo 3.2 times as wide. The halo is soft, so it is drawn at half the frame's
//! resolution, a quarter of the pixels, and read back bilinearly; the core at full
//! resolution. Each band of rows visits only the splats sorted into it.
//!
//! Most sparks are narrower than a pixel (a core of at most 0.75 pixels): those are
//! drawn as deposits (the private `deposit` module): their streak sampled about a pixel
//! apart, each sample adding its share of the streak's light to the four pixels around
//! it, and each band's deposits blurred once by a small Gaussian, so the spark is a
//! Gaussian of 0.6 pixels with the light its capsule had. The cost is a few additions
//! per pixel of streak and one pass per pixel, not a Gaussian per pixel per spark. Wider
//! sparks are weighed exactly, 8 pixels of a row at a time in a loop that vectorises,
//! with a polynomial exponential. A 256 x 256 frame of 50,000 sparks
//! (`cargo bench -p fireflake --bench render`) is mostly the deposits.
//!
//! The pieces that do not depend on the dimension (the colour ramps, a spark's colour and
//! fade, the streak splat, the glow's blur, the final composite) are shared with the 3D
//! frames of [`crate::render3d`].
//!
//! # Linear layers
//!
//! [`Renderer::render_with_layers`] also writes the frame's linear light for the
//! OpenEXR frames ([`ff_export::exr`]) in the same pass, without changing a bit of the
//! image. The image is a display transform of that light: each pixel composes the
//! flame's display colour `f` (the ramp plus its glow) with the sparks' additive light
//! `s` as `1 - (1 - f) exp(-s)`, which is `1 - exp(-(L + s))` with
//! `L = -ln(1 - f)` the flame's light; the layers hold `L` (the flame layer) and `s` (the
//! sparks layer), and the beauty is their sum. The flame's glow is blurred in display
//! values before that, so it is part of `f`, and of the flame layer.

use ff_export::exr::{Layers, light_of_display, spark_alpha};
use ff_forces::{SparkKind, SparkSet};
use ff_grid::{Dim, Field, GridShape, Real, Vector, Vector3};
use image::RgbImage;

use crate::deposit::{self, Light};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How sparks are coloured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ColorBy {
    /// By the spark's temperature: white-yellow in hot gas, deep orange in cool air. With
    /// `forces.ember_cooling` on, by each ember's own temperature, so embers dim as they
    /// fly away from the flame.
    #[default]
    Glow,
    /// Dispersed sparks pink, near-flame sparks blue (the paper's Fig. 4).
    Kind,
    /// By speed, blue (slow) to red (fast) (the paper's Fig. 5).
    Speed,
}

/// Rendering settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RenderSettings {
    /// Pixels per grid cell.
    pub scale: u32,
    /// Spark colouring.
    pub color_by: ColorBy,
    /// Streak length as a fraction of one step's motion (0.5: a 180-degree shutter).
    pub shutter: Real,
    /// Speed (domain units per second) drawn fully red under `--color-by speed`.
    pub speed_max: Real,
    /// Sparks fade out over their last this many seconds before `sparks.max_age`.
    pub fade: Real,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self { scale: 1, color_by: ColorBy::Glow, shutter: 0.5, speed_max: 0.6, fade: 1.0 }
    }
}

/// Rows per band of the parallel spark pass.
pub(crate) const BAND: usize = 16;
/// Entries of the flame colour table.
pub(crate) const LUT: usize = 1024;

/// The blackbody-like ramp of the flame: `(normalised temperature, colour)`, display
/// values.
pub(crate) const FLAME_RAMP: &[(f32, [f32; 3])] = &[
    (0.00, [0.010, 0.008, 0.016]),
    (0.06, [0.060, 0.012, 0.010]),
    (0.16, [0.300, 0.035, 0.004]),
    (0.30, [0.700, 0.140, 0.010]),
    (0.46, [0.960, 0.360, 0.030]),
    (0.64, [1.000, 0.600, 0.140]),
    (0.82, [1.000, 0.820, 0.450]),
    (1.00, [1.000, 0.960, 0.860]),
];

/// Blue (slow) to red (fast), through cyan, green and yellow.
pub(crate) const SPEED_RAMP: &[(f32, [f32; 3])] = &[
    (0.00, [0.10, 0.25, 1.00]),
    (0.25, [0.10, 0.80, 1.00]),
    (0.50, [0.25, 1.00, 0.35]),
    (0.75, [1.00, 0.85, 0.10]),
    (1.00, [1.00, 0.15, 0.08]),
];

/// The flame's colour at normalised temperature `t` (display values in `[0, 1]`).
#[must_use]
pub fn flame_color(t: f32) -> [f32; 3] {
    ramp(FLAME_RAMP, t)
}

/// The colour of `table` at `t` (clamped to `[0, 1]`; NaN reads as 0), linear between
/// its entries.
pub(crate) fn ramp(table: &[(f32, [f32; 3])], t: f32) -> [f32; 3] {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    for w in table.windows(2) {
        let ((t0, c0), (t1, c1)) = (w[0], w[1]);
        if t <= t1 {
            let s = (t - t0) / (t1 - t0);
            return [c0[0] + s * (c1[0] - c0[0]), c0[1] + s * (c1[1] - c0[1]), c0[2] + s * (c1[2] - c0[2])];
        }
    }
    table[table.len() - 1].1
}

/// The flame's colour table: [`LUT`] entries of [`FLAME_RAMP`] from 0 to 1.
pub(crate) fn flame_lut() -> Vec<[f32; 3]> {
    (0..LUT).map(|k| ramp(FLAME_RAMP, k as f32 / (LUT - 1) as f32)).collect()
}

/// The entry of a [`flame_lut`] for normalised temperature `t` (in `[0, 1]`) heated by
/// `heat`.
#[inline]
pub(crate) fn lut_index(t: f32, heat: f32) -> usize {
    (t * heat * (LUT - 1) as f32).round() as usize
}

/// How the flame steps back under a colouring: `(gain, heat)`. Under kind and speed
/// colours it is cooler and dimmer, so the sparks' colours read against it.
pub(crate) fn flame_look(color_by: ColorBy) -> (f32, f32) {
    match color_by {
        ColorBy::Glow => (1.0, 1.0),
        ColorBy::Kind | ColorBy::Speed => (0.5, 0.6),
    }
}

/// The temperature a spark glows by under [`ColorBy::Glow`]: its ember's own where a force
/// keeps one (`ember`), else (or where the ember's is unset, NaN) the gas temperature at
/// the spark; clamped to `[0, 1]`, NaN reads as 0.
#[inline]
pub(crate) fn glow_temperature(gas: Real, ember: Option<Real>) -> f32 {
    let t = ember.unwrap_or(gas);
    let t = if t.is_nan() { gas } else { t };
    if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) }
}

/// A spark's brightness by age: fading in over its first 0.15 s (from a quarter) and out
/// over its last `fade` seconds before `max_age`. 0 for a NaN age.
#[inline]
pub(crate) fn age_brightness(age: Real, max_age: Real, fade: Real) -> f32 {
    let life = if fade > 0.0 { ((max_age - age) / fade).clamp(0.0, 1.0) } else { 1.0 };
    let birth = (age / 0.15).clamp(0.25, 1.0);
    let k = life * birth;
    if k.is_nan() { 0.0 } else { k }
}

/// A streak of `len` pixels spreads the light of a spark of width `sigma` over more
/// pixels: the factor its brightness takes.
#[inline]
pub(crate) fn streak_spread(len: f32, sigma: f32) -> f32 {
    1.0 / (1.0 + len / (2.5 * sigma))
}

/// A spark's width in pixels (the core's Gaussian sigma) for a radius of `r_px` pixels.
#[inline]
pub(crate) fn spark_sigma(r_px: f32) -> f32 {
    (0.45 * r_px).clamp(0.5, 4.0)
}

/// The light of one spark: its hot core (whiter than its colour) and the halo of its
/// colour around it, each scaled by `k`. `glow_t` is its [`glow_temperature`], `speed`
/// its speed in domain units per second.
pub(crate) fn spark_light(
    settings: &RenderSettings,
    glow_t: f32,
    kind: SparkKind,
    speed: Real,
    k: f32,
) -> ([f32; 3], [f32; 3]) {
    let base = match settings.color_by {
        ColorBy::Glow => {
            let t = glow_t;
            let cool = [1.0, 0.36, 0.06];
            let hot = [1.0, 0.86, 0.55];
            let k = 0.9 + 0.9 * t;
            [
                k * (cool[0] + t * (hot[0] - cool[0])),
                k * (cool[1] + t * (hot[1] - cool[1])),
                k * (cool[2] + t * (hot[2] - cool[2])),
            ]
        }
        ColorBy::Kind => match kind {
            SparkKind::Dispersed => [1.6, 0.42, 0.95],
            SparkKind::NearFlame => [0.2, 0.55, 2.4],
        },
        ColorBy::Speed => {
            let c = ramp(SPEED_RAMP, speed / settings.speed_max.max(1e-6));
            [1.5 * c[0], 1.5 * c[1], 1.5 * c[2]]
        }
    };
    // A hot core, whiter than the spark's colour, inside a glow of that colour.
    let white = match settings.color_by {
        ColorBy::Glow => 0.12 + 0.4 * glow_t,
        ColorBy::Kind | ColorBy::Speed => 0.25,
    };
    let core = base.map(|c| k * (c + white * (1.4 - c)));
    let halo = base.map(|c| k * 0.18 * c);
    (core, halo)
}

/// One spark, ready to splat: the streak from `a` to `b` in pixels, its colour and
/// width, the pixel bounds of its core and the bounds of its halo in the texels of the
/// half-resolution [`Halos`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct Splat {
    a: Vector,
    b: Vector,
    core: [f32; 3],
    halo: [f32; 3],
    inv_2s2: f32,
    /// `1 / (2 sigma_halo^2)` in half-resolution texels.
    inv_2h2: f32,
    /// The core's sigma in pixels and the halo's in texels.
    sigma: f32,
    halo_sigma: f32,
    /// Drawn as a deposit ([`crate::deposit`]): the core is at most
    /// [`deposit::FINE_SIGMA`] wide.
    fine: bool,
    /// Camera-space depth of the streak's tail and head (3D; 0 in 2D).
    pub(crate) za: f32,
    pub(crate) zb: f32,
    x0: i32,
    x1: i32,
    y0: i32,
    y1: i32,
    hx0: i32,
    hx1: i32,
    hy0: i32,
    hy1: i32,
}

/// The core's reach, in its sigmas: past it the core's light is under `4e-5` of its peak.
const CORE_REACH: f32 = 4.5;
/// The halo's width, in the core's sigmas.
const HALO_SIGMA: f32 = 3.2;
/// The halo's reach, in its own sigmas.
const HALO_REACH: f32 = 2.2;

/// The bounds `(x0, x1, y0, y1)` of the streak from `a` to `b` widened by `reach`,
/// clipped to `w` x `h`; empty (`x0 > x1`) where it misses.
fn bounds(a: Vector, b: Vector, reach: f32, (w, h): (i32, i32)) -> [i32; 4] {
    let x0 = deposit::floor_i32(a.x.min(b.x) - reach);
    let x1 = deposit::ceil_i32(a.x.max(b.x) + reach);
    let y0 = deposit::floor_i32(a.y.min(b.y) - reach);
    let y1 = deposit::ceil_i32(a.y.max(b.y) + reach);
    if x1 < 0 || y1 < 0 || x0 >= w || y0 >= h {
        return [0, -1, 0, -1];
    }
    [x0.max(0), x1.min(w - 1), y0.max(0), y1.min(h - 1)]
}

/// The columns of the live sparks a frame reads, borrowed from a [`SparkSet`] of either
/// dimension ([`SparkView::of`]); `V` is the sparks' vector type.
#[derive(Debug, Clone, Copy)]
pub struct SparkView<'a, V> {
    /// Positions, domain units.
    pub positions: &'a [V],
    /// Velocities, domain units per second.
    pub velocities: &'a [V],
    /// Radii, domain units.
    pub radii: &'a [Real],
    /// Normalised gas temperatures at the sparks.
    pub temperatures: &'a [Real],
    /// Near-flame or dispersed.
    pub kinds: &'a [SparkKind],
    /// Ages, seconds.
    pub ages: &'a [Real],
    /// Each ember's own temperature (`forces.ember_cooling`), when the sparks carry one.
    pub ember: Option<&'a [Real]>,
}

impl<'a, D: Dim> SparkView<'a, D> {
    /// The view of `sparks`.
    #[must_use]
    pub fn of(sparks: &'a SparkSet<D>) -> Self {
        Self {
            positions: sparks.positions(),
            velocities: sparks.velocities(),
            radii: sparks.radii(),
            temperatures: sparks.temperatures(),
            kinds: sparks.kinds(),
            ages: sparks.ages(),
            ember: sparks.column(ff_forces::EMBER_TEMPERATURE),
        }
    }

    /// Number of sparks.
    #[must_use]
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there are no sparks.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// The same view with 2D vectors, when `D` is 2D.
    #[must_use]
    pub fn as_2d(&self) -> Option<SparkView<'a, Vector>> {
        Some(SparkView {
            positions: D::as_2d(self.positions)?,
            velocities: D::as_2d(self.velocities)?,
            radii: self.radii,
            temperatures: self.temperatures,
            kinds: self.kinds,
            ages: self.ages,
            ember: self.ember,
        })
    }

    /// The same view with 3D vectors, when `D` is 3D.
    #[must_use]
    pub fn as_3d(&self) -> Option<SparkView<'a, Vector3>> {
        Some(SparkView {
            positions: D::as_3d(self.positions)?,
            velocities: D::as_3d(self.velocities)?,
            radii: self.radii,
            temperatures: self.temperatures,
            kinds: self.kinds,
            ages: self.ages,
            ember: self.ember,
        })
    }
}

impl Splat {
    /// A splat that draws nothing.
    pub(crate) const NONE: Self = Self {
        a: Vector::ZERO,
        b: Vector::ZERO,
        core: [0.0; 3],
        halo: [0.0; 3],
        inv_2s2: 0.0,
        inv_2h2: 0.0,
        sigma: 0.0,
        halo_sigma: 0.0,
        fine: false,
        za: 0.0,
        zb: 0.0,
        x0: 0,
        x1: -1,
        y0: 0,
        y1: -1,
        hx0: 0,
        hx1: -1,
        hy0: 0,
        hy1: -1,
    };

    /// The streak from `a` to `b` (pixels) of core width `sigma` and the light
    /// `(core, halo)` of [`spark_light`], clipped to a `width` x `height` frame; `None`
    /// where it misses the frame.
    pub(crate) fn new(
        a: Vector,
        b: Vector,
        sigma: f32,
        (core, halo): ([f32; 3], [f32; 3]),
        (width, height): (i32, i32),
    ) -> Option<Self> {
        // The halo in half-resolution texels: half the distances.
        let halo_sigma = 0.5 * HALO_SIGMA * sigma;
        // A NaN width is not fine: it keeps the exact streak's reach.
        let fine = sigma <= deposit::FINE_SIGMA;
        let (mut core_reach, mut halo_reach) = (CORE_REACH * sigma, HALO_REACH * halo_sigma);
        if fine {
            core_reach = core_reach.max(deposit::reach(deposit::CORE_MARGIN));
            halo_reach = halo_reach.max(deposit::reach(deposit::HALO_MARGIN));
        }
        let [x0, x1, y0, y1] = bounds(a, b, core_reach, (width, height));
        let half = Halos::size((width, height));
        let [hx0, hx1, hy0, hy1] = bounds(a * 0.5, b * 0.5, halo_reach, half);
        if x0 > x1 && hx0 > hx1 {
            return None;
        }
        Some(Self {
            a,
            b,
            core,
            halo,
            inv_2s2: 1.0 / (2.0 * sigma * sigma),
            inv_2h2: 1.0 / (2.0 * halo_sigma * halo_sigma),
            sigma,
            halo_sigma,
            fine,
            za: 0.0,
            zb: 0.0,
            x0,
            x1,
            y0,
            y1,
            hx0,
            hx1,
            hy0,
            hy1,
        })
    }

    /// Whether the splat's core touches a row of `row0..=row1`.
    #[inline]
    pub(crate) fn touches(&self, row0: i32, row1: i32) -> bool {
        self.y1 >= row0 && self.y0 <= row1 && self.x0 <= self.x1
    }

    /// Whether the splat's halo touches a half-resolution row of `row0..=row1`.
    #[inline]
    fn halo_touches(&self, row0: i32, row1: i32) -> bool {
        self.hy1 >= row0 && self.hy0 <= row1 && self.hx0 <= self.hx1
    }

    /// Whether the splat draws nothing.
    #[inline]
    pub(crate) fn is_none(&self) -> bool {
        (self.x0 > self.x1 || self.y0 > self.y1) && (self.hx0 > self.hx1 || self.hy0 > self.hy1)
    }
}

/// What a 2D frame shows.
#[derive(Debug, Clone, Copy)]
pub struct FrameInput<'a> {
    /// The flame's temperature (cell centres).
    pub temperature: &'a Field,
    /// The live sparks.
    pub sparks: SparkView<'a, Vector>,
    /// Grid temperature drawn as the hottest colour (`sparks.t_max`).
    pub t_max: Real,
    /// The step (seconds), for the streak length.
    pub dt: Real,
    /// `sparks.max_age`, for the fade-out.
    pub max_age: Real,
}

/// Draws frames of one grid size; keeps its buffers between frames.
#[derive(Debug)]
pub struct Renderer {
    settings: RenderSettings,
    shape: GridShape,
    width: usize,
    height: usize,
    /// The sparks' light: per band of rows, [`core_band_len`] pixels.
    hdr: Vec<Light>,
    lut: Vec<[f32; 3]>,
    splats: Vec<Splat>,
    bands: Bands,
    halos: Halos,
    glow: Vec<[f32; 3]>,
    scratch: BlurScratch,
}

impl Renderer {
    /// A renderer for a grid of `shape`: frames of `nx * scale` x `ny * scale` pixels.
    #[must_use]
    pub fn new(shape: GridShape, settings: RenderSettings) -> Self {
        let s = settings.scale.max(1) as usize;
        let (width, height) = (shape.nx() * s, shape.ny() * s);
        let lut = flame_lut();
        Self {
            settings,
            shape,
            width,
            height,
            hdr: vec![deposit::DARK; core_planes_len(width, height)],
            lut,
            splats: Vec::new(),
            bands: Bands::default(),
            halos: Halos::default(),
            glow: Vec::new(),
            scratch: BlurScratch::default(),
        }
    }

    /// Frame width and height in pixels.
    #[must_use]
    pub fn size(&self) -> (u32, u32) {
        (self.width as u32, self.height as u32)
    }

    /// The settings.
    #[must_use]
    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }

    /// Renders one frame.
    pub fn render(&mut self, input: &FrameInput<'_>) -> RgbImage {
        self.draw(input, None)
    }

    /// Renders one frame, and in the same pass its linear light into `layers` (resized
    /// to the frame, its memory kept from frame to frame): the flame's light and the
    /// sparks' light and alpha, no flame alpha and no depth (see [`ff_export::exr`] for
    /// what the values mean). The image is the same bits as [`Renderer::render`]'s, and
    /// it is [`ff_export::exr::display_of_light`] of the layers' beauty to within its
    /// 8-bit rounding.
    ///
    /// ```
    /// use ff_export::exr::{Layers, display_of_light};
    /// use ff_grid::{Field, GridShape, Lattice};
    /// use fireflake::render::{FrameInput, RenderSettings, Renderer, SparkView};
    ///
    /// let shape = GridShape::new(32, 32).unwrap();
    /// let temperature = Field::from_fn(shape, Lattice::Centre, |p| 6.0 * (1.0 - p.y));
    /// let sparks = ff_forces::SparkSet::new();
    /// let input =
    ///     FrameInput { temperature: &temperature, sparks: SparkView::of(&sparks), t_max: 5.0, dt: 0.01, max_age: 8.0 };
    /// let mut renderer = Renderer::new(shape, RenderSettings::default());
    /// let mut layers = Layers::default();
    /// let img = renderer.render_with_layers(&input, &mut layers);
    /// assert_eq!(img, renderer.render(&input));
    /// // The white-hot bottom row is HDR light, and the PNG is its display transform.
    /// let bottom = (layers.height - 1) * layers.width;
    /// assert!(layers.beauty(bottom)[0] > 1.0);
    /// let shown = (display_of_light(layers.beauty(bottom)[1]) * 255.0).round() as u8;
    /// assert_eq!(shown, img.as_raw()[bottom * 3 + 1]);
    /// ```
    pub fn render_with_layers(&mut self, input: &FrameInput<'_>, layers: &mut Layers) -> RgbImage {
        self.draw(input, Some(layers))
    }

    /// [`Renderer::render`], filling `layers` where given.
    fn draw(&mut self, input: &FrameInput<'_>, layers: Option<&mut Layers>) -> RgbImage {
        self.prepare_splats(input);
        let (w, h) = (self.width, self.height);
        let scale = self.settings.scale.max(1) as f32;
        let cell = self.shape.h();
        let to_domain = cell / scale;
        let (flame_gain, flame_heat) = flame_look(self.settings.color_by);
        let inv_tmax = if input.t_max > 0.0 { 1.0 / input.t_max } else { 0.0 };
        self.prepare_glow(input.temperature, inv_tmax, flame_heat);
        self.bands.order_by_rows(h, &mut self.splats);
        self.halos.draw((w, h), &self.splats);
        self.bands.sort_cores(h, &self.splats);
        let (splats, bands, halos) = (&self.splats, &self.bands, &self.halos);
        let lut = &self.lut;
        let glow = &self.glow;
        let (gw, gh) = (self.shape.nx(), self.shape.ny());
        let glow_at = |x: usize, y: usize| -> [f32; 3] {
            // Bilinear in cell units, row 0 at the bottom.
            let gx = ((x as f32 + 0.5) / scale - 0.5).clamp(0.0, (gw - 1) as f32);
            let gy = (((h - y) as f32 - 0.5) / scale - 0.5).clamp(0.0, (gh - 1) as f32);
            bilinear(glow, gw, gh, gx, gy)
        };
        let kernel = deposit::Kernel::core();
        let band = |band: usize, hdr: &mut [Light], rgb: &mut [u8], mut lin: Option<LayerBand<'_>>| {
            let row0 = band * BAND;
            let core = cores(hdr, w, row0 as i32, BAND.min(h - row0), splats, bands.of(band), &kernel);
            let row0 = row0 as i32;
            for (k, out) in rgb.chunks_exact_mut(3).enumerate() {
                let (x, y) = (k % w, row0 as usize + k / w);
                let halo = halos.at(x, y);
                let c = deposit::rgb(core[k]);
                let px = [c[0] + halo[0], c[1] + halo[1], c[2] + halo[2]];
                let p =
                    Vector::new((x as f32 + 0.5) * to_domain, (h - y) as f32 * to_domain - 0.5 * to_domain);
                let t = input.temperature.sample(p) * inv_tmax;
                let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
                let f = lut[lut_index(t, flame_heat)];
                let g = glow_at(x, y);
                let flame = std::array::from_fn(|c| (f[c] + g[c]) * flame_gain);
                out.copy_from_slice(&compose(flame, px));
                if let Some(lin) = &mut lin {
                    lin.set(k, flame, px);
                }
            }
        };
        let mut out = vec![0u8; w * h * 3];
        let bands = self.hdr.par_chunks_mut(core_band_len(w)).zip(out.par_chunks_mut(BAND * w * 3));
        match layers {
            None => bands.enumerate().for_each(|(b, (hdr, rgb))| band(b, hdr, rgb, None)),
            Some(layers) => {
                layers.reset(w, h, false);
                let lin = layers.flame.par_chunks_mut(BAND * w).zip(layers.sparks.par_chunks_mut(BAND * w));
                bands.zip(lin).enumerate().for_each(|(b, ((hdr, rgb), (flame, sparks)))| {
                    band(b, hdr, rgb, Some(LayerBand { flame, sparks }));
                });
            }
        }
        RgbImage::from_raw(w as u32, h as u32, out).expect("buffer has the image's size")
    }

    /// The light the flame casts on the air around it: its hot colours, blurred wide,
    /// at grid resolution.
    fn prepare_glow(&mut self, temperature: &Field, inv_tmax: f32, heat: f32) {
        let (nx, ny) = (self.shape.nx(), self.shape.ny());
        let lut = &self.lut;
        self.glow.clear();
        self.glow.extend(temperature.as_slice().iter().take(nx * ny).map(|&t| {
            let t = (t * inv_tmax).clamp(0.0, 1.0);
            let t = if t.is_finite() { t } else { 0.0 };
            let c = lut[lut_index(t, heat)];
            let k = GLOW * t;
            [k * c[0], k * c[1], k * c[2]]
        }));
        self.glow.resize(nx * ny, [0.0; 3]);
        let r = (nx.max(ny) / 20).max(2);
        for _ in 0..3 {
            box_blur(&mut self.glow, nx, ny, r, &mut self.scratch);
        }
    }

    fn prepare_splats(&mut self, input: &FrameInput<'_>) {
        let settings = self.settings;
        let px_per_unit = self.shape.inv_h() * settings.scale.max(1) as f32;
        let height = self.height as f32;
        let (wi, hi) = (self.width as i32, self.height as i32);
        let s = input.sparks;
        let streak = input.dt * settings.shutter;
        let fade = settings.fade;
        let max_age = input.max_age;
        // `glow` colours by the ember's own temperature where a force keeps one
        // (`ember_cooling`), else by the gas temperature at the spark.
        let ember = s.ember;
        let n = s.len();
        self.splats.clear();
        self.splats.par_extend((0..n).into_par_iter().filter_map(|i| {
            let (p, v) = (s.positions[i], s.velocities[i]);
            if !(p.is_finite() && v.is_finite()) {
                return None;
            }
            let to_px = |q: Vector| Vector::new(q.x * px_per_unit, height - q.y * px_per_unit);
            let b = to_px(p);
            let a = to_px(p - v * streak);
            let r_px = s.radii[i] * px_per_unit;
            let sigma = spark_sigma(r_px);
            let len = (b - a).length();
            // Longer streaks spread the same light over more pixels.
            let k =
                age_brightness(s.ages[i], max_age, fade) * streak_spread(len, sigma) * r_px.clamp(0.6, 1.6);
            let glow_t = glow_temperature(s.temperatures[i], ember.map(|e| e[i]));
            let light = spark_light(&settings, glow_t, s.kinds[i], v.length(), k);
            Splat::new(a, b, sigma, light, (wi, hi))
        }));
    }
}

/// Strength of the flame's glow on the air around it.
const GLOW: f32 = 1.0;

/// The buffers of [`box_blur`], kept between frames.
#[derive(Debug, Default)]
pub(crate) struct BlurScratch {
    rows: Vec<[f32; 3]>,
    sums: Vec<[f32; 3]>,
}

/// Bilinear read of a `gw` x `gh` image at `(gx, gy)` (pixel units, in range).
#[inline]
pub(crate) fn bilinear(img: &[[f32; 3]], gw: usize, gh: usize, gx: f32, gy: f32) -> [f32; 3] {
    let (i0, j0) = (gx as usize, gy as usize);
    let (i1, j1) = ((i0 + 1).min(gw - 1), (j0 + 1).min(gh - 1));
    let (fx, fy) = (gx - i0 as f32, gy - j0 as f32);
    let g = |i: usize, j: usize| img[j * gw + i];
    let (a, b, c, d) = (g(i0, j0), g(i1, j0), g(i0, j1), g(i1, j1));
    std::array::from_fn(|k| {
        (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy) + (c[k] * (1.0 - fx) + d[k] * fx) * fy
    })
}

/// One band of rows of a frame's [`Layers`]: the flame's and the sparks' linear light.
pub(crate) struct LayerBand<'a> {
    pub(crate) flame: &'a mut [[f32; 3]],
    pub(crate) sparks: &'a mut [[f32; 4]],
}

impl LayerBand<'_> {
    /// Pixel `k` of the band from what [`compose`] reads: the flame's display colour
    /// `flame` (its light `-ln(1 - flame)`) and the sparks' light `spark`, with its alpha.
    #[inline]
    pub(crate) fn set(&mut self, k: usize, flame: [f32; 3], spark: [f32; 3]) {
        self.flame[k] = flame.map(light_of_display);
        self.sparks[k] = [spark[0], spark[1], spark[2], spark_alpha(spark)];
    }
}

/// A pixel's display colour: the flame's light `flame` (display values) under the
/// sparks' additive light `spark` (exposure: `1 - exp(-spark)`), screened together.
///
/// In linear light this is one display transform of a sum: with the flame's light
/// `L = -ln(1 - flame)` ([`light_of_display`]), `1 - (1 - flame) exp(-spark) =
/// 1 - exp(-(L + spark))`, the relation the frames' [`Layers`] are written by.
#[inline]
pub(crate) fn compose(flame: [f32; 3], spark: [f32; 3]) -> [u8; 3] {
    std::array::from_fn(|c| {
        // exp(-0) is exactly 1: most pixels hold no spark light. The polynomial
        // exponential is exact to far below the 8-bit step; negative light (NaN too)
        // reads as none.
        let dark = if spark[c] > 0.0 { falloff(-spark[c]) } else { 1.0 };
        let v = 1.0 - (1.0 - flame[c]) * dark;
        // Rounded to nearest (a non-negative value: no libm `roundf`).
        (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
    })
}

/// A box blur of radius `r` along rows, then columns (three make a near-Gaussian).
pub(crate) fn box_blur(img: &mut [[f32; 3]], w: usize, h: usize, r: usize, scratch: &mut BlurScratch) {
    let BlurScratch { rows: scratch, sums } = scratch;
    scratch.clear();
    scratch.resize(img.len(), [0.0; 3]);
    let norm = 1.0 / (2 * r + 1) as f32;
    // Rows, in parallel: a running sum along each row (edges clamp).
    img.par_chunks(w).zip(scratch.par_chunks_mut(w)).for_each(|(src, dst)| {
        let n = src.len() as isize;
        let get = |k: isize| src[k.clamp(0, n - 1) as usize];
        let mut sum = [0.0f32; 3];
        for k in -(r as isize)..=(r as isize) {
            add3(&mut sum, get(k));
        }
        for (k, d) in dst.iter_mut().enumerate() {
            *d = sum.map(|s| s * norm);
            let k = k as isize;
            let (add, sub) = (get(k + r as isize + 1), get(k - r as isize));
            for c in 0..3 {
                sum[c] += add[c] - sub[c];
            }
        }
    });
    // Columns: one running sum per column, advanced a whole row at a time (the same
    // additions per column as a column-by-column pass, in a loop that vectorises).
    let row = |k: isize| {
        let j = k.clamp(0, h as isize - 1) as usize;
        &scratch[j * w..(j + 1) * w]
    };
    sums.clear();
    sums.resize(w, [0.0f32; 3]);
    for k in -(r as isize)..=(r as isize) {
        for (s, v) in sums.iter_mut().zip(row(k)) {
            add3(s, *v);
        }
    }
    for (k, out) in img.chunks_mut(w).enumerate() {
        let k = k as isize;
        let (add, sub) = (row(k + r as isize + 1), row(k - r as isize));
        for (((o, s), a), b) in out.iter_mut().zip(sums.iter_mut()).zip(add).zip(sub) {
            *o = s.map(|x| x * norm);
            for c in 0..3 {
                s[c] += a[c] - b[c];
            }
        }
    }
}

#[inline]
fn add3(sum: &mut [f32; 3], v: [f32; 3]) {
    for c in 0..3 {
        sum[c] += v[c];
    }
}

/// For each band of rows, the splats that touch it, in the splats' order: a counting
/// sort by band, so that a band visits its own splats rather than testing them all.
/// Kept between frames.
#[derive(Debug, Default)]
pub(crate) struct Bands {
    start: Vec<u32>,
    items: Vec<u32>,
    /// The splats in the order of [`Bands::order_by_rows`].
    ordered: Vec<Splat>,
}

impl Bands {
    /// Sorts `splats` into `count` bands; `span` gives the first and last band a splat
    /// touches (clipped to the bands), `None` for none.
    pub(crate) fn sort(
        &mut self,
        count: usize,
        splats: &[Splat],
        span: impl Fn(&Splat) -> Option<(usize, usize)>,
    ) {
        self.start.clear();
        self.start.resize(count + 1, 0);
        for s in splats {
            if let Some((b0, b1)) = span(s) {
                for b in b0..=b1.min(count - 1) {
                    self.start[b + 1] += 1;
                }
            }
        }
        for b in 0..count {
            self.start[b + 1] += self.start[b];
        }
        self.items.resize(self.start[count] as usize, 0);
        // Fill each band from its start, in the splats' order (`start[b]` advances).
        for (i, s) in splats.iter().enumerate() {
            if let Some((b0, b1)) = span(s) {
                for b in b0..=b1.min(count - 1) {
                    self.items[self.start[b] as usize] = i as u32;
                    self.start[b] += 1;
                }
            }
        }
        // Each start now holds the next band's start: shift them back.
        for b in (1..=count).rev() {
            self.start[b] = self.start[b - 1];
        }
        self.start[0] = 0;
    }

    /// The splats of band `b`.
    #[inline]
    pub(crate) fn of(&self, b: usize) -> &[u32] {
        &self.items[self.start[b] as usize..self.start[b + 1] as usize]
    }

    /// Puts `splats` in the order of the band of [`BAND`] rows of a frame `height`
    /// pixels high where each streak starts (its top), keeping the order of those that
    /// start in the same band (a counting sort: the same order at any thread count). A
    /// band then reads its splats, and those of the halos' bands, from one stretch of
    /// memory rather than from all over a frame's splats.
    pub(crate) fn order_by_rows(&mut self, height: usize, splats: &mut Vec<Splat>) {
        let count = height.div_ceil(BAND).max(1);
        let band = |s: &Splat| (deposit::floor_i32(s.a.y.min(s.b.y)).max(0) as usize / BAND).min(count - 1);
        self.start.clear();
        self.start.resize(count + 1, 0);
        for s in splats.iter() {
            self.start[band(s) + 1] += 1;
        }
        for b in 0..count {
            self.start[b + 1] += self.start[b];
        }
        self.ordered.clear();
        // As much room as the splats have, which the two then swap: a warm frame
        // allocates neither.
        self.ordered.reserve(splats.capacity());
        self.ordered.resize(splats.len(), Splat::NONE);
        for s in splats.iter() {
            let at = &mut self.start[band(s)];
            self.ordered[*at as usize] = *s;
            *at += 1;
        }
        std::mem::swap(splats, &mut self.ordered);
    }

    /// Sorts `splats` into the bands of [`BAND`] rows of a frame `height` pixels high by
    /// their cores.
    pub(crate) fn sort_cores(&mut self, height: usize, splats: &[Splat]) {
        self.sort(height.div_ceil(BAND), splats, |s| {
            (s.x0 <= s.x1 && s.y0 <= s.y1 && s.y1 >= 0)
                .then(|| (s.y0.max(0) as usize / BAND, s.y1 as usize / BAND))
        });
    }
}

/// Rows of one plane of a band of cores ([`cores`]).
const CORE_PLANE_ROWS: usize = deposit::plane_rows(BAND, deposit::CORE_MARGIN);

/// The pixels of one band's light for [`cores`] in a frame `w` pixels wide.
pub(crate) fn core_band_len(w: usize) -> usize {
    CORE_PLANE_ROWS * w
}

/// The pixels of the light of every band of a `w` x `h` frame, [`core_band_len`] each.
pub(crate) fn core_planes_len(w: usize, h: usize) -> usize {
    h.div_ceil(BAND) * core_band_len(w)
}

/// Draws the cores of the splats `band` (indices into `splats`, in order) on the `rows`
/// rows from `row0` of a frame `w` pixels wide, in one band's light `px`
/// ([`core_band_len`] long): the narrow ones deposited and blurred by `kernel`
/// ([`crate::deposit`]), then the wide ones as exact streaks. Returns the band's light,
/// `rows * w` pixels.
pub(crate) fn cores<'p>(
    px: &'p mut [Light],
    w: usize,
    row0: i32,
    rows: usize,
    splats: &[Splat],
    band: &[u32],
    kernel: &deposit::Kernel,
) -> &'p [Light] {
    px.fill(deposit::DARK);
    let row1 = row0 + rows as i32 - 1;
    let m = deposit::CORE_MARGIN;
    let mut deposited = false;
    let splats = || band.iter().map(|&i| &splats[i as usize]);
    for s in splats() {
        if s.fine && s.touches(row0, row1) {
            let first = row0 - m as i32;
            let streak = deposit::Streak::new((s.a, s.b), (s.sigma, deposit::CORE_SPACING), s.core);
            deposit::deposit(px, w, first, (rows + 2 * m) as i32, &streak);
            deposited = true;
        }
    }
    if deposited {
        deposit::blur(px, w, rows, kernel);
    }
    for s in splats() {
        if !s.fine && s.touches(row0, row1) {
            splat(px, w, row0, row1, s);
        }
    }
    &px[..rows * w]
}

/// Pixels of a row a splat weighs at once: [`streak`]'s weights are computed for this
/// many pixels in a loop of its own (which vectorises), then added.
const SPLAT_RUN: usize = 8;

/// Adds one spark's core to the rows `row0..=row1` held in `hdr`, `w` pixels a row.
pub(crate) fn splat(hdr: &mut [Light], w: usize, row0: i32, row1: i32, s: &Splat) {
    let rows = [s.y0.max(row0), s.y1.min(row1)];
    streak(hdr, w, row0, rows, [s.x0, s.x1], (s.a, s.b), s.inv_2s2, s.core, 0.0);
}

/// The light of a streak from `a` to `b` with a Gaussian falloff `exp(-d^2 inv_2s2)`
/// of the distance `d` to its nearest point, brighter toward its head (`b`), times
/// `light`, added to the pixels of `rows` (inclusive) x `cols` (inclusive) of `px`
/// (rows from `row0`, `w` a row). Pixels whose weight is under `dark` are left as they
/// are. Each row is weighed [`SPLAT_RUN`] pixels at a time, branch-free, with
/// [`falloff`], then the run is added.
#[expect(clippy::too_many_arguments, reason = "one streak's geometry, passed in registers")]
#[inline]
fn streak(
    px: &mut [Light],
    w: usize,
    row0: i32,
    rows: [i32; 2],
    [x0, x1]: [i32; 2],
    (a, b): (Vector, Vector),
    inv_2s2: f32,
    light: [f32; 3],
    dark: f32,
) {
    let ab = b - a;
    let len2 = ab.length_squared();
    let inv_len2 = if len2 > 1e-12 { 1.0 / len2 } else { 0.0 };
    if x0 > x1 {
        return;
    }
    let light = deposit::light(light);
    for y in rows[0]..=rows[1] {
        let at = (y - row0) as usize * w;
        let py = y as f32 + 0.5;
        let dot_y = (py - a.y) * ab.y;
        let mut x = x0;
        while x <= x1 {
            let m = ((x1 - x + 1) as usize).min(SPLAT_RUN);
            let mut weight = [0.0f32; SPLAT_RUN];
            for (k, out) in weight.iter_mut().enumerate() {
                let px = (x + k as i32) as f32 + 0.5;
                let t = (((px - a.x) * ab.x + dot_y) * inv_len2).clamp(0.0, 1.0);
                let (dx, dy) = (px - (a.x + ab.x * t), py - (a.y + ab.y * t));
                let d2 = dx * dx + dy * dy;
                // Brighter toward the head of the streak (the spark's position now).
                let g = falloff(-d2 * inv_2s2) * (0.35 + 0.65 * t);
                // Adding a zero leaves a pixel as it is; a NaN is not dark.
                *out = if g < dark { 0.0 } else { g };
            }
            let i = at + x as usize;
            for (p, &g) in px[i..][..m].iter_mut().zip(&weight) {
                deposit::add_light(p, &light, g);
            }
            x += m as i32;
        }
    }
}

/// Half-resolution rows per band of the parallel halo pass.
const HALO_BAND: usize = 8;

/// Rows of one plane of a band of halos.
const HALO_PLANE_ROWS: usize = deposit::plane_rows(HALO_BAND, deposit::HALO_MARGIN);

/// The sparks' halos, wide and soft, drawn at half the frame's resolution (a quarter of
/// the pixels) and read back bilinearly: per band of [`HALO_BAND`] texel rows, a plane
/// of red, of green, of blue. Kept between frames.
#[derive(Debug, Default)]
pub(crate) struct Halos {
    w: usize,
    h: usize,
    light: Vec<Light>,
    bands: Bands,
}

impl Halos {
    /// Texels across and down for a `width` x `height` frame.
    fn size((width, height): (i32, i32)) -> (i32, i32) {
        ((width + 1) / 2, (height + 1) / 2)
    }

    /// Draws the halos of `splats` for a `width` x `height` frame: each band of texel
    /// rows adds every halo that touches it in the splats' order, in parallel over the
    /// bands (the same bits at any thread count). A texel the halo leaves under `1e-3`
    /// is left as it is.
    pub(crate) fn draw(&mut self, (width, height): (usize, usize), splats: &[Splat]) {
        let (w, h) = Self::size((width as i32, height as i32));
        let (w, h) = (w as usize, h as usize);
        let bands = h.div_ceil(HALO_BAND);
        (self.w, self.h) = (w, h);
        let plane = HALO_PLANE_ROWS * w;
        self.light.resize(plane * bands, deposit::DARK);
        let kernel = deposit::Kernel::halo();
        let m = deposit::HALO_MARGIN;
        self.bands.sort(bands, splats, |s| {
            (s.hx0 <= s.hx1 && s.hy0 <= s.hy1 && s.hy1 >= 0)
                .then(|| (s.hy0.max(0) as usize / HALO_BAND, s.hy1 as usize / HALO_BAND))
        });
        let lists = &self.bands;
        self.light.par_chunks_mut(plane).enumerate().for_each(|(band, px)| {
            px.fill(deposit::DARK);
            let row0 = (band * HALO_BAND) as i32;
            let row1 = row0 + HALO_BAND as i32 - 1;
            let mut deposited = false;
            let splats = || lists.of(band).iter().map(|&i| &splats[i as usize]);
            for s in splats() {
                if s.fine && s.halo_touches(row0, row1) {
                    let (first, rows) = (row0 - m as i32, (HALO_BAND + 2 * m) as i32);
                    let ends = (s.a * 0.5, s.b * 0.5);
                    let streak = deposit::Streak::new(ends, (s.halo_sigma, deposit::HALO_SPACING), s.halo);
                    deposit::deposit(px, w, first, rows, &streak);
                    deposited = true;
                }
            }
            if deposited {
                deposit::blur(px, w, HALO_BAND, &kernel);
            }
            for s in splats() {
                if !s.fine && s.halo_touches(row0, row1) {
                    let rows = [s.hy0.max(row0), s.hy1.min(row1)];
                    let ends = (s.a * 0.5, s.b * 0.5);
                    streak(px, w, row0, rows, [s.hx0, s.hx1], ends, s.inv_2h2, s.halo, 1e-3);
                }
            }
        });
    }

    /// The halos' light at the frame's pixel `(x, y)`: bilinear between the texels'
    /// centres, clamped at the edges.
    #[inline]
    pub(crate) fn at(&self, x: usize, y: usize) -> [f32; 3] {
        let (w, h) = (self.w, self.h);
        let gx = ((x as f32 + 0.5) * 0.5 - 0.5).clamp(0.0, (w - 1) as f32);
        let gy = ((y as f32 + 0.5) * 0.5 - 0.5).clamp(0.0, (h - 1) as f32);
        let (i0, j0) = (gx as usize, gy as usize);
        let (i1, j1) = ((i0 + 1).min(w - 1), (j0 + 1).min(h - 1));
        let (fx, fy) = (gx - i0 as f32, gy - j0 as f32);
        let plane = HALO_PLANE_ROWS * w;
        let row = |j: usize| (j / HALO_BAND) * plane + (j % HALO_BAND) * w;
        let (r0, r1) = (row(j0), row(j1));
        let l = &self.light;
        let (a, b, d, e) = (l[r0 + i0], l[r0 + i1], l[r1 + i0], l[r1 + i1]);
        let (gx, hx) = (wide::f32x4::splat(1.0 - fx), wide::f32x4::splat(fx));
        let (gy, hy) = (wide::f32x4::splat(1.0 - fy), wide::f32x4::splat(fy));
        deposit::rgb((a * gx + b * hx) * gy + (d * gx + e * hx) * hy)
    }
}

/// `exp(x)` for `x <= 0` to a relative 1e-5 (a splat's Gaussian falloff), 0 for NaN
/// and for `x` below -86.6 (`2^-125`), so that it never returns a subnormal (whose
/// arithmetic is many times slower): `2^y` with `y = x log2(e)` split into the nearest
/// integer `i` (rounded by adding `1.5 * 2^23`, whose low mantissa bits then hold it) and
/// a fraction in `[-0.5, 0.5]`, `2^i` going straight into the float's exponent bits and
/// the fraction's power through a degree-5 polynomial.
#[inline]
pub(crate) fn falloff(x: f32) -> f32 {
    const ROUND: f32 = 12_582_912.0;
    let y = x * std::f32::consts::LOG2_E;
    // NaN fails the comparison too.
    let inside = y > -125.0;
    let y = if inside { less(y, 0.0) } else { -125.0 };
    let r = y + ROUND;
    let i = r.to_bits() as i32 - ROUND.to_bits() as i32;
    let f = y - (r - ROUND);
    let p = 1.0
        + f * (std::f32::consts::LN_2
            + f * (0.240_226_5 + f * (0.055_504_1 + f * (0.009_618_13 + f * 0.001_333_36))));
    let e = f32::from_bits(((i + 127) as u32) << 23) * p;
    if inside { e } else { 0.0 }
}

/// The smaller of `a` and `b` (`b` where either is NaN), in one instruction.
#[inline(always)]
pub(crate) fn less(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// Light of a spark's core (its brightest channel) above which it marks the depth of the
/// pixels inside its half maximum.
pub(crate) const SPARK_DEPTH_LIGHT: f32 = 0.05;

/// Lowers `depth` (the rows `row0..=row1`, `w` a row) to the camera-space depth of the
/// spark `s` where its core is drawn: inside the core's half maximum
/// (`exp(-d^2 / 2 sigma^2) >= 1/2`), where its light there reaches [`SPARK_DEPTH_LIGHT`].
/// The depth is the streak's, between its tail's and its head's, at the nearest point.
pub(crate) fn splat_depth(depth: &mut [f32], w: usize, row0: i32, row1: i32, s: &Splat) {
    let peak = s.core[0].max(s.core[1]).max(s.core[2]);
    if peak.is_nan() || peak < SPARK_DEPTH_LIGHT {
        return;
    }
    let ab = s.b - s.a;
    let len2 = ab.length_squared();
    let inv_len2 = if len2 > 1e-12 { 1.0 / len2 } else { 0.0 };
    // The core's half maximum: d^2 / (2 sigma^2) <= ln 2.
    let reach2 = std::f32::consts::LN_2 / s.inv_2s2;
    let reach = reach2.sqrt();
    let x0 = ((s.a.x.min(s.b.x) - reach).floor() as i32).max(s.x0);
    let x1 = ((s.a.x.max(s.b.x) + reach).ceil() as i32).min(s.x1);
    let y0 = ((s.a.y.min(s.b.y) - reach).floor() as i32).max(s.y0).max(row0);
    let y1 = ((s.a.y.max(s.b.y) + reach).ceil() as i32).min(s.y1).min(row1);
    for y in y0..=y1 {
        let row = &mut depth[(y - row0) as usize * w..][..w];
        let py = y as f32 + 0.5;
        for x in x0..=x1 {
            let p = Vector::new(x as f32 + 0.5, py);
            let t = ((p - s.a).dot(ab) * inv_len2).clamp(0.0, 1.0);
            let d2 = (p - (s.a + ab * t)).length_squared();
            if d2 > reach2 {
                continue;
            }
            let head = 0.35 + 0.65 * t;
            let light = peak * (-d2 * s.inv_2s2).exp() * head;
            if light < SPARK_DEPTH_LIGHT {
                continue;
            }
            let z = s.za + t * (s.zb - s.za);
            let d = &mut row[x as usize];
            if z < *d {
                *d = z;
            }
        }
    }
}

/// Encodes `img` as PNG (fast compression: frames are many).
#[must_use]
pub fn encode_png(img: &RgbImage, best: bool) -> Vec<u8> {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let mut buf = Vec::with_capacity(img.as_raw().len() / 2);
    let (c, f) = if best {
        (CompressionType::Best, FilterType::Adaptive)
    } else {
        (CompressionType::Fast, FilterType::Sub)
    };
    PngEncoder::new_with_quality(&mut buf, c, f)
        .write_image(img.as_raw(), img.width(), img.height(), image::ExtendedColorType::Rgb8)
        .expect("encoding into memory does not fail");
    buf
}

#[cfg(test)]
mod tests {
    use ff_forces::{EMBER_TEMPERATURE, NewSpark};
    use ff_grid::{Lattice, Vector};

    use super::*;

    /// One spark in cold gas, drawn under `glow`: without an ember column it glows by the
    /// gas temperature (0); with one, by the ember's own, so a hot ember is brighter and
    /// whiter than a cold one, and an unset (NaN) ember falls back to the gas.
    #[test]
    fn glow_draws_the_embers_own_temperature() {
        let shape = GridShape::new(32, 32).unwrap();
        let cold = Field::zeros(shape, Lattice::Centre);
        let draw = |ember: Option<Real>| {
            let mut s = SparkSet::new();
            s.push(NewSpark {
                id: 0,
                position: Vector::splat(0.5),
                velocity: Vector::ZERO,
                radius: 0.02,
                eta: 1.0,
            });
            s.columns_mut().age[0] = 1.0;
            if let Some(t) = ember {
                s.add_column(EMBER_TEMPERATURE, t);
            }
            let input = FrameInput {
                temperature: &cold,
                sparks: SparkView::of(&s),
                t_max: 5.0,
                dt: 0.1,
                max_age: 8.0,
            };
            let img = Renderer::new(shape, RenderSettings::default()).render(&input);
            // The spark's brightest pixel (the rest of the frame is the night background).
            let peak = img.pixels().map(|p| p.0).max_by_key(|c| c.iter().map(|&x| u32::from(x)).sum::<u32>());
            peak.unwrap_or_default()
        };
        let total = |c: [u8; 3]| c.iter().map(|&x| u32::from(x)).sum::<u32>();
        let (gas, cold_ember, hot_ember, unset) =
            (draw(None), draw(Some(0.0)), draw(Some(1.0)), draw(Some(Real::NAN)));
        assert!(total(gas) > 0, "the spark is drawn");
        assert_eq!(cold_ember, gas, "an ember at the gas temperature looks like no ember column");
        assert_eq!(unset, gas, "an unset ember falls back to the gas temperature");
        // Brighter, and whiter: green and blue gain more than red.
        assert!(total(hot_ember) > 3 * total(cold_ember) / 2, "hot {hot_ember:?} vs cold {cold_ember:?}");
        assert!(hot_ember[1] > 2 * cold_ember[1], "hot {hot_ember:?} vs cold {cold_ember:?}");
    }
    /// The splats' exponential is `exp` to a relative 1.5e-5 over the range they use.
    #[test]
    fn falloff_is_exp() {
        for k in 0..=20_000 {
            let x = -(k as f32) * 0.004;
            let (got, want) = (falloff(x), x.exp());
            assert!((got - want).abs() <= 1.5e-5 * want, "exp({x}): {got} vs {want}");
        }
        assert_eq!(falloff(0.0), 1.0);
        assert_eq!([falloff(-1e30), falloff(f32::NEG_INFINITY), falloff(f32::NAN)], [0.0; 3]);
        // Never subnormal.
        for k in 0..=40_000 {
            let v = falloff(-80.0 - k as f32 * 0.001);
            assert!(v == 0.0 || v.is_normal(), "{v}");
        }
    }

    /// A synthetic frame: a warm column of gas and sparks of both kinds, of every age, hot
    /// and cold, some with an ember temperature, one with none set.
    fn synthetic_frame(color_by: ColorBy, scale: u32) -> RgbImage {
        let shape = GridShape::new(40, 48).unwrap();
        let temperature = Field::from_fn(shape, Lattice::Centre, |p| {
            let dx = (p.x - 0.5) / (0.12 + 0.1 * p.y);
            5.0 * (-dx * dx).exp() * (1.0 - 0.5 * p.y)
        });
        let mut s = SparkSet::new();
        for id in 0..60u64 {
            let a = id as Real * 0.61;
            s.push(NewSpark {
                id,
                position: Vector::new(0.5 + 0.35 * a.sin(), 0.1 + 0.019 * id as Real),
                velocity: Vector::new(0.3 * a.cos(), 0.05 * id as Real),
                radius: 0.002 + 0.0001 * id as Real,
                eta: 1.0,
            });
        }
        let c = s.columns_mut();
        for i in 0..60 {
            c.age[i] = 0.13 * i as Real;
            c.temperature[i] = (i as Real / 59.0).min(1.0);
            if i % 3 == 0 {
                c.kind[i] = SparkKind::Dispersed;
            }
        }
        let ember: Vec<Real> =
            (0..60).map(|i| if i == 7 { Real::NAN } else { 1.0 - i as Real / 60.0 }).collect();
        if color_by == ColorBy::Glow && scale == 2 {
            s.set_column(EMBER_TEMPERATURE, 0.0, ember);
        }
        let input = FrameInput {
            temperature: &temperature,
            sparks: SparkView::of(&s),
            t_max: 5.0,
            dt: 0.1,
            max_age: 7.0,
        };
        let settings = RenderSettings { scale, color_by, ..RenderSettings::default() };
        Renderer::new(shape, settings).render(&input)
    }

    fn fnv(bytes: &[u8]) -> u64 {
        bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
    }

    /// The frames of [`synthetic_frame`] keep their bits: a change to the 2D renderer
    /// that moves a pixel shows here.
    #[test]
    fn frames_keep_their_bits() {
        let got: Vec<u64> = [(ColorBy::Glow, 1), (ColorBy::Glow, 2), (ColorBy::Kind, 1), (ColorBy::Speed, 3)]
            .into_iter()
            .map(|(c, s)| fnv(synthetic_frame(c, s).as_raw()))
            .collect();
        assert_eq!(got, GOLDEN_FRAMES);
    }

    const GOLDEN_FRAMES: [u64; 4] =
        [0x235f_3747_f6c7_c553, 0x78c2_7d19_5032_daed, 0x7f91_e875_7e38_1562, 0x96c3_a279_a743_dc95];
}
