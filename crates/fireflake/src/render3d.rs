//! 3D frames: the flame ray-marched as a glowing, absorbing volume seen through a
//! perspective [`Camera`], the sparks drawn as streaks in depth over it.
//!
//! The counterpart of [`crate::render`] for 3D grids, with the same look: the flame takes
//! the 2D frames' blackbody ramp ([`crate::render::flame_color`]), the sparks their
//! colours ([`ColorBy`](crate::render::ColorBy)), fade, streak and glow, and the frame
//! the same composite. What is new is the camera and the depth.
//!
//! # The flame
//!
//! Each pixel's ray crosses the grid's box `[0, 1] x [0, ny h] x [0, nz h]` (y up) in steps
//! of half a cell, reading the temperature trilinearly ([`ff_grid::sample::Sampler::sample3`]).
//! Gas above a faint threshold both glows and absorbs, in proportion to how far its
//! normalised temperature is above it: where the gas is thick it shows the 2D colour of
//! its temperature, where it is thin it lets what lies behind it through, so the hot core
//! reads as a bright, solid tongue inside a softer orange veil. The steps composite front
//! to back and stop once almost nothing behind could show. The gas fades out over the last
//! cells before the box's sides and the last tenth of its height (not toward the bottom,
//! where a burner usually sits), so a flame that leaves through the open top is not cut
//! by a hard edge.
//!
//! The volume is cut into bricks of 8^3 cells; a ray walks the bricks it crosses and
//! skips, in one jump, those whose gas is all below the threshold, which changes nothing
//! it would have drawn (such gas is invisible); through the others it samples sixteen
//! steps at a time ([`ff_grid::sample::Sampler::sample3_lanes`], the same bits as one at a
//! time). Each pixel's steps start at a fixed, per-pixel offset within the first step
//! (interleaved gradient noise), which trades the wood-grain banding of fixed steps for a
//! fine grain that stays put from frame to frame.
//!
//! The flame's bright parts then cast a glow on the air around them: the frame's flame
//! light, weighted by its brightness, averaged over blocks of 4 x 4 pixels and box-blurred
//! three times, as the 2D frames' glow is.
//!
//! # The sparks
//!
//! Each spark's streak, from `p - shutter dt v` to `p`, is cut at the camera's near plane
//! and projected; its width follows its projected radius and its brightness falls with
//! its distance, so near sparks are large and bright and far ones small and faint. A spark
//! behind the flame's opaque core is dimmed by what the core lets through (the depth at
//! which each pixel's ray became half opaque is kept for this). Sparks behind the camera,
//! outside the frame, faded out, or with a non-finite position, velocity or age draw
//! nothing; a NaN temperature reads as cold, a NaN radius as the smallest spark. As in
//! 2D, the cores are drawn at full resolution and the halos at half
//! ([`crate::render`], "The sparks' cost").
//!
//! # Linear layers
//!
//! [`Renderer3::render_with_layers`] writes, in the same pass and without changing a bit
//! of the image, the frame's linear light for the OpenEXR frames ([`ff_export::exr`]),
//! as the 2D frames do: the flame layer is `-ln(1 - f)` of the flame's display colour
//! `f` (the march's light, the background it lets through, and the glow), the sparks
//! layer the sparks' additive light, so that the image is `1 - exp(-(flame + sparks))`.
//! The 3D frames add:
//!
//! - `flame.A`: `1 - T`, with `T` the transmittance the march leaves behind the flame
//!   (where the march stops at an opaque core, `T` is below 1/512);
//! - `depth.Z`: the camera-space depth (along the camera's axis) at which the ray's
//!   transmittance fell to one half (the depth sparks behind the flame are dimmed by),
//!   or, where nearer, the depth of a spark core drawn on the pixel (inside the core's
//!   half maximum, where its light there is at least 0.05; the streak's depth between
//!   its tail and its head); [`ff_export::exr::DEPTH_FAR`] where neither.
//!
//! # Orientation
//!
//! The camera's screen x is `up x forward` with `up` the world's y (the world's z for a
//! camera looking straight up or down): a camera on the front side (`z < 0`, as
//! [`Camera::framing`] places it) looking along `+z` sees x to the right and y up, the
//! orientation of the 2D frames, with z going into the picture.
//!
//! # Determinism and cost
//!
//! Every pixel's ray is independent and the sparks are added per band of rows in their
//! order, so a frame is the same bits at any thread count. After the first frame a
//! renderer allocates nothing ([`Renderer3::render_into`]; [`Renderer3::render`] allocates
//! only the image it returns).
//!
//! ```
//! use ff_grid::{Field, GridShape, Lattice, Vector3};
//! use fireflake::render::RenderSettings;
//! use fireflake::render3d::{FrameInput3, Renderer3};
//!
//! let shape = GridShape::new_3d(16, 16, 16).unwrap();
//! // A hot ball in the middle of the box.
//! let temperature = Field::from_fn3(shape, Lattice::Centre, |p| {
//!     5.0 * (-(p - Vector3::splat(0.5)).length_squared() / 0.02).exp()
//! });
//! let camera = ff_sim::Camera::framing(shape.extent3().to_array());
//! let mut renderer = Renderer3::new(shape, camera, RenderSettings::default());
//! let img = renderer.render(&FrameInput3::flame_only(&temperature, 5.0));
//! assert_eq!(img.dimensions(), renderer.size());
//! // The ball glows at the centre of the frame.
//! let (w, h) = renderer.size();
//! let centre = img.get_pixel(w / 2, h / 2).0;
//! let corner = img.get_pixel(2, 2).0;
//! assert!(centre[0] > corner[0] + 100);
//! ```

use ff_export::exr::{DEPTH_FAR, Layers};
use ff_forces::SparkKind;
use ff_grid::sample::{LANES, Sampler};
use ff_grid::{Field, GridShape, Real, Vector, Vector3};
use ff_sim::Camera;
use image::RgbImage;
use rayon::prelude::*;

use crate::deposit::{self, Light};
use crate::render::{
    BAND, Bands, BlurScratch, Halos, LUT, LayerBand, RenderSettings, Splat, age_brightness, bilinear,
    box_blur, compose, core_band_len, core_planes_len, cores, flame_look, flame_lut, glow_temperature, less,
    lut_index, spark_light, spark_sigma, splat_depth, streak_spread,
};

/// What a 3D frame shows: the flame's temperature and the live sparks, one entry per spark
/// in each spark slice.
///
/// The spark slices are meant to be equally long; a frame draws as many sparks as the
/// shortest holds.
#[derive(Debug, Clone, Copy)]
pub struct FrameInput3<'a> {
    /// The flame's temperature: cell centres of the renderer's 3D grid (a field of
    /// another 3D grid is drawn in its own box; a 2D field draws no flame).
    pub temperature: &'a Field,
    /// Spark positions, domain units.
    pub positions: &'a [Vector3],
    /// Spark velocities, domain units per second (the streaks).
    pub velocities: &'a [Vector3],
    /// Spark radii, domain units (the streaks' width).
    pub radii: &'a [Real],
    /// Normalised gas temperature at each spark, `[0, 1]` (the glow colouring; NaN reads
    /// as 0).
    pub temperatures: &'a [Real],
    /// Each spark's kind (the kind colouring).
    pub kinds: &'a [SparkKind],
    /// Each spark's age, seconds (the fade in and out).
    pub ages: &'a [Real],
    /// The embers' own temperatures where a force keeps them
    /// (`ff_forces::EMBER_TEMPERATURE`): the glow colouring uses them instead of the gas.
    pub ember: Option<&'a [Real]>,
    /// Grid temperature drawn as the hottest colour (`sparks.t_max`).
    pub t_max: Real,
    /// The step (seconds), for the streak length.
    pub dt: Real,
    /// `sparks.max_age`, for the fade-out.
    pub max_age: Real,
}

impl<'a> FrameInput3<'a> {
    /// The flame of `temperature` alone, no sparks, `t_max` its hottest colour.
    #[must_use]
    pub fn flame_only(temperature: &'a Field, t_max: Real) -> Self {
        Self {
            temperature,
            positions: &[],
            velocities: &[],
            radii: &[],
            temperatures: &[],
            kinds: &[],
            ages: &[],
            ember: None,
            t_max,
            dt: 0.0,
            max_age: Real::INFINITY,
        }
    }

    /// Sparks drawn: the length of the shortest spark slice.
    fn n_sparks(&self) -> usize {
        let n = self.positions.len().min(self.velocities.len()).min(self.radii.len());
        let n = n.min(self.temperatures.len()).min(self.kinds.len()).min(self.ages.len());
        self.ember.map_or(n, |e| n.min(e.len()))
    }
}

/// The narrowest frame, pixels.
pub const MIN_WIDTH: u32 = 384;
/// The widest frame, pixels (a larger `scale` is cut to it).
pub const MAX_WIDTH: u32 = 8192;

/// Cells along each side of a brick of the empty-space skip.
const BRICK: usize = 8;
/// Normalised temperature below which the gas is invisible (neither glows nor absorbs).
const T_VISIBLE: f32 = 0.02;
/// Extinction of gas at the hottest colour, per domain unit: a hot core a fifth of the
/// width across is nearly opaque, the cooler veil around it translucent.
const DENSITY: f32 = 24.0;
/// Light of thick gas over the 2D colour of its temperature: above 1, the gas glows more
/// than it hides, so a hot core shines through the cooler veil in front of it and thick
/// hot gas reaches the white of the 2D flame's core.
const EMIT: f32 = 1.5;
/// Cells over which the gas fades out toward the box's sides (at least; see
/// [`TOP_FADE`]).
const EDGE_CELLS: f32 = 3.0;
/// The fraction of the box's height over which the gas fades out below its top.
const TOP_FADE: f32 = 0.1;
/// Transmittance below which a ray stops: what lies behind adds under 1/255.
const OPAQUE: f32 = 1.0 / 512.0;
/// Transmittance at which a ray records the depth of the flame (sparks behind it dim).
const HALF: f32 = 0.5;
/// Downsampling of the flame's glow (pixels per glow texel along each axis).
const GLOW_DOWN: usize = 4;
/// Strength of the flame's glow on the air around it.
const GLOW3: f32 = 0.6;
/// The near plane, domain units in front of the eye.
const NEAR: f32 = 0.02;

/// The ratios a frame's width over height is snapped to.
const ASPECTS: [f32; 7] = [9.0 / 16.0, 2.0 / 3.0, 3.0 / 4.0, 1.0, 4.0 / 3.0, 3.0 / 2.0, 16.0 / 9.0];

/// One ray-march step through gas of a tabulated temperature: the light it adds (already
/// weighted by its opacity) and the fraction of the light behind it that it lets through.
#[derive(Debug, Clone, Copy, Default)]
struct VolumeStep {
    emit: [f32; 3],
    keep: f32,
}

/// The camera's frame in world space, with the pixel geometry.
#[derive(Debug, Clone, Copy)]
struct View {
    eye: Vector3,
    forward: Vector3,
    right: Vector3,
    up: Vector3,
    /// Focal length, pixels.
    focal: f32,
    /// Image centre, pixels.
    cx: f32,
    cy: f32,
}

impl View {
    /// The view of a valid `camera` (tangent-plane units when `height` is 2 and
    /// `width` 0: the focal length is then `1 / tan(fov / 2)`).
    fn new(camera: &Camera, width: f32, height: f32) -> Self {
        let eye = Vector3::from_array(camera.position);
        let forward = (Vector3::from_array(camera.target) - eye).normalize();
        // World y is up, unless the camera looks (nearly) straight up or down.
        let up_ref = if forward.y.abs() > 0.999 { Vector3::Z } else { Vector3::Y };
        let right = up_ref.cross(forward).normalize();
        let up = forward.cross(right);
        let focal = 0.5 * height / (0.5 * camera.fov.to_radians()).tan();
        Self { eye, forward, right, up, focal, cx: 0.5 * width, cy: 0.5 * height }
    }

    /// `p` in camera coordinates: `(right, up, depth)`.
    #[inline]
    fn in_camera(&self, p: Vector3) -> Vector3 {
        let d = p - self.eye;
        Vector3::new(d.dot(self.right), d.dot(self.up), d.dot(self.forward))
    }

    /// The pixel position of camera-space `c` (depth > 0), y down.
    #[inline]
    fn project(&self, c: Vector3) -> Vector {
        let k = self.focal / c.z;
        Vector::new(self.cx + c.x * k, self.cy - c.y * k)
    }

    /// The unit direction of the ray through pixel position `(x, y)`.
    #[inline]
    fn ray(&self, x: f32, y: f32) -> Vector3 {
        let u = (x - self.cx) / self.focal;
        let v = (self.cy - y) / self.focal;
        (self.forward + self.right * u + self.up * v).normalize()
    }
}

/// Draws 3D frames of one grid and camera; keeps its buffers between frames.
#[derive(Debug)]
pub struct Renderer3 {
    settings: RenderSettings,
    shape: GridShape,
    camera: Camera,
    view: View,
    width: usize,
    height: usize,
    /// The march's steps by tabulated temperature.
    steps: Vec<VolumeStep>,
    /// The background colour, seen where the gas lets it through.
    background: [f32; 3],
    /// The flame's light per pixel, background included.
    flame: Vec<[f32; 3]>,
    /// Per pixel: the depth at which the flame's transmittance fell to [`HALF`]
    /// (infinite where it never did) and the transmittance left behind the flame.
    depth: Vec<[f32; 2]>,
    /// Hottest normalised temperature a sample inside each brick can read.
    bricks: Vec<f32>,
    /// The bricks' maxima along x for every row of cells, then along y for every slice.
    brick_rows: Vec<f32>,
    brick_planes: Vec<f32>,
    /// The range of bricks (lowest, one past the highest along each axis) that holds all
    /// visible gas; `None` where none is visible.
    visible: Option<([usize; 3], [usize; 3])>,
    glow: Vec<[f32; 3]>,
    blur: BlurScratch,
    splats: Vec<Splat>,
    halos: Halos,
    /// The splats of each band of rows.
    bands: Bands,
    /// The sparks' light: per band of rows, `render::core_band_len` pixels.
    hdr: Vec<Light>,
}

impl Renderer3 {
    /// The width and height of the frames [`Renderer3::new`] would draw, computed without
    /// allocating anything (for refusing a frame size before a run starts).
    #[must_use]
    pub fn frame_size(shape: GridShape, camera: &Camera, scale: u32) -> (u32, u32) {
        let extent = shape.extent3();
        let width = (MIN_WIDTH.max(shape.nx() as u32).saturating_mul(scale.max(1))).min(MAX_WIDTH);
        let width = width & !1;
        let aspect = frame_aspect(camera, extent);
        let height = ((((width as f32 / aspect) as u32).max(2)) + 1) & !1;
        (width, height)
    }

    /// A renderer for a 3D grid of `shape` seen through `camera`.
    ///
    /// Frames are `max(384, nx) * scale` pixels wide (at most [`MAX_WIDTH`]), so
    /// `settings.scale` multiplies the width as it does in 2D; the height follows the
    /// box's outline as the camera sees it, snapped to the narrowest of 9:16, 2:3, 3:4,
    /// 1:1, 4:3, 3:2 and 16:9 that holds it. Both are even. A camera that fails
    /// [`Camera::validate`] is replaced by [`Camera::framing`] of the grid (scenes
    /// validate theirs first).
    #[must_use]
    pub fn new(shape: GridShape, camera: Camera, settings: RenderSettings) -> Self {
        let extent = shape.extent3();
        let camera = if camera.validate().is_ok() { camera } else { Camera::framing(extent.to_array()) };
        let (width, height) = Self::frame_size(shape, &camera, settings.scale);
        let (width, height) = (width as usize, height as usize);
        let view = View::new(&camera, width as f32, height as f32);
        let (gain, heat) = flame_look(settings.color_by);
        let lut = flame_lut();
        let ds = 0.5 * shape.h();
        let steps = (0..LUT)
            .map(|k| {
                let t = k as f32 / (LUT - 1) as f32;
                let sigma = DENSITY * (t - T_VISIBLE).max(0.0);
                let keep = (-sigma * ds).exp();
                let c = lut[lut_index(t, heat)];
                VolumeStep { emit: c.map(|c| c * gain * EMIT * (1.0 - keep)), keep }
            })
            .collect();
        let background = lut[0].map(|c| c * gain);
        let n = width * height;
        Self {
            settings,
            shape,
            camera,
            view,
            width,
            height,
            steps,
            background,
            flame: vec![[0.0; 3]; n],
            depth: vec![[0.0; 2]; n],
            bricks: Vec::new(),
            brick_rows: Vec::new(),
            brick_planes: Vec::new(),
            visible: None,
            glow: Vec::new(),
            blur: BlurScratch::default(),
            splats: Vec::new(),
            halos: Halos::default(),
            bands: Bands::default(),
            hdr: vec![deposit::DARK; core_planes_len(width, height)],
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

    /// The grid the frames are drawn for.
    #[must_use]
    pub fn shape(&self) -> &GridShape {
        &self.shape
    }

    /// The camera the frames are seen through.
    #[must_use]
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The pixel position (x right, y down, `(0, 0)` the top-left corner of the frame)
    /// of world point `p`, and its depth along the camera's axis; `None` for a point at or
    /// behind the near plane, or not finite. Positions outside the frame are returned as
    /// they are.
    #[must_use]
    pub fn project(&self, p: Vector3) -> Option<([f32; 2], f32)> {
        let c = self.view.in_camera(p);
        if !(c.is_finite() && c.z > NEAR) {
            return None;
        }
        Some((self.view.project(c).to_array(), c.z))
    }

    /// Renders one frame into a new image.
    pub fn render(&mut self, input: &FrameInput3<'_>) -> RgbImage {
        let mut img = RgbImage::new(self.width as u32, self.height as u32);
        self.render_into(input, &mut img);
        img
    }

    /// Renders one frame into `img` (resized to [`Renderer3::size`] if it has another
    /// size). Allocates nothing once the renderer has drawn a frame with as many sparks.
    pub fn render_into(&mut self, input: &FrameInput3<'_>, img: &mut RgbImage) {
        self.draw(input, img, None);
    }

    /// Renders one frame into a new image, and in the same pass its linear light into
    /// `layers` (resized to the frame, its memory kept from frame to frame): the flame's
    /// light and opacity, the sparks' light and alpha, and the depth (see
    /// [`ff_export::exr`] for what the values mean). The image is the same bits as
    /// [`Renderer3::render`]'s, and it is [`ff_export::exr::display_of_light`] of the
    /// layers' beauty to within its 8-bit rounding.
    ///
    /// ```
    /// use ff_export::exr::{DEPTH_FAR, Layers};
    /// use ff_grid::{Field, GridShape, Lattice, Vector3};
    /// use fireflake::render::RenderSettings;
    /// use fireflake::render3d::{FrameInput3, Renderer3};
    ///
    /// let shape = GridShape::new_3d(16, 16, 16).unwrap();
    /// let temperature = Field::from_fn3(shape, Lattice::Centre, |p| {
    ///     9.0 * (-(p - Vector3::splat(0.5)).length_squared() / 0.02).exp()
    /// });
    /// let camera = ff_sim::Camera::framing(shape.extent3().to_array());
    /// let mut renderer = Renderer3::new(shape, camera, RenderSettings::default());
    /// let input = FrameInput3::flame_only(&temperature, 5.0);
    /// let mut layers = Layers::default();
    /// let img = renderer.render_with_layers(&input, &mut layers);
    /// assert_eq!(img, renderer.render(&input));
    /// let (w, h) = renderer.size();
    /// let (centre, corner) = ((h as usize / 2) * w as usize + w as usize / 2, 2 * w as usize + 2);
    /// let depth = layers.depth.as_ref().unwrap();
    /// // The ball's opaque core: HDR light, and a depth a little in front of the centre.
    /// assert!(layers.beauty(centre)[0] > 1.0 && layers.beauty(centre)[3] > 0.5);
    /// let (_, to_centre) = renderer.project(Vector3::splat(0.5)).unwrap();
    /// assert!(depth[centre] < to_centre && depth[centre] > to_centre - 0.3);
    /// // The night around it: far away, transparent.
    /// assert_eq!((depth[corner], layers.beauty(corner)[3]), (DEPTH_FAR, 0.0));
    /// ```
    pub fn render_with_layers(&mut self, input: &FrameInput3<'_>, layers: &mut Layers) -> RgbImage {
        let mut img = RgbImage::new(self.width as u32, self.height as u32);
        self.render_into_with_layers(input, &mut img, layers);
        img
    }

    /// [`Renderer3::render_with_layers`] into `img`, as [`Renderer3::render_into`]:
    /// allocates nothing once the renderer and `layers` have drawn a frame of as many
    /// sparks.
    pub fn render_into_with_layers(
        &mut self,
        input: &FrameInput3<'_>,
        img: &mut RgbImage,
        layers: &mut Layers,
    ) {
        self.draw(input, img, Some(layers));
    }

    /// [`Renderer3::render_into`], filling `layers` where given.
    fn draw(&mut self, input: &FrameInput3<'_>, img: &mut RgbImage, layers: Option<&mut Layers>) {
        if img.dimensions() != self.size() {
            *img = RgbImage::new(self.width as u32, self.height as u32);
        }
        let inv_tmax = if input.t_max > 0.0 && input.t_max.is_finite() { 1.0 / input.t_max } else { 0.0 };
        let volume = input.temperature.shape().is_3d() && input.temperature.depth() >= 2;
        if volume {
            self.prepare_bricks(input.temperature, inv_tmax);
        } else {
            self.visible = None;
        }
        self.march(volume.then_some(input.temperature), inv_tmax);
        self.prepare_glow();
        self.prepare_splats(input);
        let w = self.width;
        let (gw, gh) = glow_size(self.width, self.height);
        self.bands.order_by_rows(self.height, &mut self.splats);
        self.halos.draw((w, self.height), &self.splats);
        self.bands.sort_cores(self.height, &self.splats);
        let (flame, depth, glow, splats, bands, halos) =
            (&self.flame, &self.depth, &self.glow, &self.splats, &self.bands, &self.halos);
        let down = GLOW_DOWN as f32;
        let kernel = deposit::Kernel::core();
        let height = self.height;
        let band = |band: usize, hdr: &mut [Light], rgb: &mut [u8], mut lin: Option<LayerBand3<'_>>| {
            let row0 = band * BAND;
            let rows = BAND.min(height - row0);
            let n = rows * w;
            let core = cores(hdr, w, row0 as i32, rows, splats, bands.of(band), &kernel);
            let (row0, row1) = (row0 as i32, (row0 + rows) as i32 - 1);
            let flame = &flame[band * BAND * w..][..n];
            for (k, (f, out)) in flame.iter().zip(rgb.chunks_exact_mut(3)).enumerate() {
                let (x, y) = (k % w, row0 as usize + k / w);
                let halo = halos.at(x, y);
                let c = deposit::rgb(core[k]);
                let px = [c[0] + halo[0], c[1] + halo[1], c[2] + halo[2]];
                let gx = ((x as f32 + 0.5) / down - 0.5).clamp(0.0, (gw - 1) as f32);
                let gy = ((y as f32 + 0.5) / down - 0.5).clamp(0.0, (gh - 1) as f32);
                let g = bilinear(glow, gw, gh, gx, gy);
                let flame = std::array::from_fn(|c| f[c] + g[c]);
                out.copy_from_slice(&compose(flame, px));
                if let Some(lin) = &mut lin {
                    lin.light.set(k, flame, px);
                }
            }
            if let Some(lin) = lin {
                // The flame's opacity and half-opacity depth, then the spark cores in
                // front of it.
                let depth = &depth[band * BAND * w..][..n];
                for ((a, z), &[half, tr]) in lin.alpha.iter_mut().zip(lin.depth.iter_mut()).zip(depth) {
                    *a = 1.0 - tr;
                    *z = if half.is_finite() { half } else { DEPTH_FAR };
                }
                for s in bands.of(band).iter().map(|&i| &splats[i as usize]) {
                    if s.touches(row0, row1) {
                        splat_depth(lin.depth, w, row0, row1, s);
                    }
                }
            }
        };
        let bands = self.hdr.par_chunks_mut(core_band_len(w)).zip(img.par_chunks_mut(BAND * w * 3));
        match layers {
            None => bands.enumerate().for_each(|(b, (hdr, rgb))| band(b, hdr, rgb, None)),
            Some(layers) => {
                layers.reset(w, self.height, true);
                let Layers { flame, sparks, flame_alpha, depth, .. } = layers;
                // Both are there after a 3D reset.
                let (alpha, depth) =
                    (flame_alpha.get_or_insert_with(Vec::new), depth.get_or_insert_with(Vec::new));
                let lin = flame
                    .par_chunks_mut(BAND * w)
                    .zip(sparks.par_chunks_mut(BAND * w))
                    .zip(alpha.par_chunks_mut(BAND * w))
                    .zip(depth.par_chunks_mut(BAND * w));
                bands.zip(lin).enumerate().for_each(
                    |(b, ((hdr, rgb), (((flame, sparks), alpha), depth)))| {
                        let light = LayerBand { flame, sparks };
                        band(b, hdr, rgb, Some(LayerBand3 { light, alpha, depth }));
                    },
                );
            }
        }
    }

    /// The hottest normalised temperature that a trilinear sample inside each brick can
    /// read: the largest over the brick's cells and one cell around it (NaN reads as 0),
    /// found one axis at a time; and the bricks' bounds that hold visible gas.
    fn prepare_bricks(&mut self, temperature: &Field, inv_tmax: f32) {
        let (nx, ny, nz) = (temperature.width(), temperature.height(), temperature.depth());
        let [bx, by, bz] = brick_dims(temperature);
        // The cells whose values a sample inside brick `c` of an axis of `n` cells reads.
        let span = |c: usize, n: usize| (c * BRICK).saturating_sub(1)..((c + 1) * BRICK + 1).min(n);
        // `>` is false for NaN: a NaN value never wins.
        let hotter = |m: f32, v: f32| if v > m { v } else { m };
        let data = temperature.as_slice();
        // Along x: every row of cells to one value per brick.
        self.brick_rows.resize(nz * ny * bx, 0.0);
        self.brick_rows.par_chunks_mut(bx).enumerate().for_each(|(row, out)| {
            let cells = &data[row * nx..][..nx];
            for (bi, o) in out.iter_mut().enumerate() {
                *o = cells[span(bi, nx)].iter().fold(0.0, |m, &v| hotter(m, v));
            }
        });
        // Along y, then z.
        let rows = &self.brick_rows;
        self.brick_planes.resize(nz * by * bx, 0.0);
        self.brick_planes.par_chunks_mut(by * bx).enumerate().for_each(|(k, out)| {
            for (b, o) in out.iter_mut().enumerate() {
                let (bi, bj) = (b % bx, b / bx);
                *o = span(bj, ny).fold(0.0, |m, j| hotter(m, rows[(k * ny + j) * bx + bi]));
            }
        });
        let planes = &self.brick_planes;
        self.bricks.resize(bz * by * bx, 0.0);
        ff_grid::par::for_each_item(&mut self.bricks, |b, out| {
            let (bij, bk) = (b % (bx * by), b / (bx * by));
            let hottest = span(bk, nz).fold(0.0, |m, k| hotter(m, planes[k * by * bx + bij]));
            *out = unit(hottest * inv_tmax);
        });
        let mut lo = [usize::MAX; 3];
        let mut hi = [0usize; 3];
        for (b, &v) in self.bricks.iter().enumerate() {
            if v > T_VISIBLE {
                let c = [b % bx, (b / bx) % by, b / (bx * by)];
                for a in 0..3 {
                    lo[a] = lo[a].min(c[a]);
                    hi[a] = hi[a].max(c[a] + 1);
                }
            }
        }
        self.visible = (lo[0] < hi[0]).then_some((lo, hi));
    }

    /// Marches every pixel's ray through the flame (`None`: no flame, the background).
    fn march(&mut self, temperature: Option<&Field>, inv_tmax: f32) {
        let (w, view, background) = (self.width, self.view, self.background);
        let (Some(temperature), Some((vis_lo, vis_hi))) = (temperature, self.visible) else {
            self.flame.fill(background);
            self.depth.fill([f32::INFINITY, 1.0]);
            return;
        };
        let vs = VolumeShared {
            sampler: temperature.sampler(),
            steps: &self.steps,
            bricks: &self.bricks,
            bdims: brick_dims(temperature),
            vis_lo,
            vis_hi,
            h: temperature.shape().h(),
            ds: 0.5 * self.shape.h(),
            inv_h: temperature.shape().inv_h(),
            extent: temperature.shape().extent3(),
            cells: temperature.shape().extent3() * temperature.shape().inv_h(),
            inv_top_fade: 1.0 / (temperature.height() as f32 * TOP_FADE).max(EDGE_CELLS),
            inv_tmax,
        };
        self.flame.par_chunks_mut(BAND * w).zip(self.depth.par_chunks_mut(BAND * w)).enumerate().for_each(
            |(band, (flame, depth))| {
                for (k, (f, d)) in flame.iter_mut().zip(depth.iter_mut()).enumerate() {
                    let (x, y) = (k % w, band * BAND + k / w);
                    let dir = view.ray(x as f32 + 0.5, y as f32 + 0.5);
                    let jitter = interleaved_noise(x as f32, y as f32);
                    let (light, tr, s_half) = vs.march(view.eye, dir, jitter);
                    *f = std::array::from_fn(|c| light[c] + tr * background[c]);
                    *d = [s_half * dir.dot(view.forward), tr];
                }
            },
        );
    }

    /// The light the flame casts on the air around it: its bright pixels, averaged over
    /// blocks of [`GLOW_DOWN`]^2 pixels and blurred wide.
    fn prepare_glow(&mut self) {
        let (w, h) = (self.width, self.height);
        let (gw, gh) = glow_size(w, h);
        let (flame, background) = (&self.flame, self.background);
        self.glow.resize(gw * gh, [0.0; 3]);
        self.glow.par_chunks_mut(gw).enumerate().for_each(|(gy, row)| {
            for (gx, out) in row.iter_mut().enumerate() {
                let mut sum = [0.0f32; 3];
                let mut n = 0.0f32;
                for y in gy * GLOW_DOWN..((gy + 1) * GLOW_DOWN).min(h) {
                    for x in gx * GLOW_DOWN..((gx + 1) * GLOW_DOWN).min(w) {
                        let f = flame[y * w + x];
                        let c: [f32; 3] = std::array::from_fn(|c| (f[c] - background[c]).max(0.0));
                        // Weighted by brightness: the hot core glows, the dim veil barely.
                        let k = (0.3 * c[0] + 0.59 * c[1] + 0.11 * c[2]).min(1.0);
                        for ch in 0..3 {
                            sum[ch] += k * c[ch];
                        }
                        n += 1.0;
                    }
                }
                *out = sum.map(|s| GLOW3 * s / n);
            }
        });
        let r = (gw.max(gh) / 20).max(2);
        for _ in 0..3 {
            box_blur(&mut self.glow, gw, gh, r, &mut self.blur);
        }
    }

    fn prepare_splats(&mut self, input: &FrameInput3<'_>) {
        let settings = self.settings;
        let (view, w, h) = (self.view, self.width, self.height);
        let (wi, hi) = (w as i32, h as i32);
        let streak = input.dt * settings.shutter;
        let (fade, max_age) = (settings.fade, input.max_age);
        // Distance to the point looked at: a spark there is drawn as a 2D spark of its
        // projected size.
        let reference = (Vector3::from_array(self.camera.target) - view.eye).length().max(NEAR);
        let depth = &self.depth;
        let n = input.n_sparks();
        self.splats.clear();
        self.splats.resize(n, Splat::NONE);
        ff_grid::par::for_each_item(&mut self.splats, |i, out| {
            let (p, v, age) = (input.positions[i], input.velocities[i], input.ages[i]);
            if !(p.is_finite() && v.is_finite() && age.is_finite()) {
                return;
            }
            let tail = p - v * streak;
            let tail = if tail.is_finite() { tail } else { p };
            let (mut cb, mut ca) = (view.in_camera(p), view.in_camera(tail));
            // Cut the streak at the near plane; behind the camera it draws nothing.
            if cb.z <= NEAR && ca.z <= NEAR {
                return;
            }
            if cb.z <= NEAR {
                cb = ca + (cb - ca) * ((NEAR - ca.z) / (cb.z - ca.z));
            } else if ca.z <= NEAR {
                ca = cb + (ca - cb) * ((NEAR - cb.z) / (ca.z - cb.z));
            }
            let (a, b) = (view.project(ca), view.project(cb));
            if !(a.is_finite() && b.is_finite()) {
                return;
            }
            let radius = unit(input.radii[i]);
            let r_px = radius * view.focal / cb.z;
            let sigma = spark_sigma(r_px);
            let len = (b - a).length();
            // Farther sparks are fainter as well as smaller.
            let distance = (reference / cb.z).clamp(0.25, 4.0);
            let mut k = age_brightness(age, max_age, fade)
                * streak_spread(len, sigma)
                * r_px.clamp(0.6, 1.6)
                * distance;
            // Behind the flame's opaque core, dimmed by what the core lets through.
            let (px, py) = (b.x.floor(), b.y.floor());
            if px >= 0.0 && py >= 0.0 && px < w as f32 && py < h as f32 {
                let [half, tr] = depth[py as usize * w + px as usize];
                if cb.z > half {
                    k *= 0.1 + 0.9 * tr;
                }
            }
            // Faded out (or of no finite age): nothing to draw.
            if k.is_nan() || k <= 0.0 {
                return;
            }
            let glow_t = glow_temperature(input.temperatures[i], input.ember.map(|e| e[i]));
            let light = spark_light(&settings, glow_t, input.kinds[i], v.length(), k);
            if let Some(mut s) = Splat::new(a, b, sigma, light, (wi, hi)) {
                (s.za, s.zb) = (ca.z, cb.z);
                *out = s;
            }
        });
        self.splats.retain(|s| !s.is_none());
    }
}

/// One band of rows of a 3D frame's [`Layers`].
struct LayerBand3<'a> {
    light: LayerBand<'a>,
    alpha: &'a mut [f32],
    depth: &'a mut [f32],
}

/// What every ray of one frame's march reads.
struct VolumeShared<'a> {
    sampler: Sampler<'a>,
    steps: &'a [VolumeStep],
    bricks: &'a [f32],
    /// Bricks along x, y, z.
    bdims: [usize; 3],
    /// The bricks that hold visible gas: lowest, one past the highest.
    vis_lo: [usize; 3],
    vis_hi: [usize; 3],
    /// The field's cell size and its inverse.
    h: f32,
    inv_h: f32,
    /// The march's step: half a cell of the renderer's grid (the step table's).
    ds: f32,
    extent: Vector3,
    /// The box's size in cells.
    cells: Vector3,
    /// One over the cells the gas fades over below the top.
    inv_top_fade: f32,
    inv_tmax: f32,
}

/// What a march has gathered so far: light, transmittance, the distance at which the
/// transmittance fell to [`HALF`].
#[derive(Debug, Clone, Copy)]
struct Gathered {
    light: [f32; 3],
    tr: f32,
    s_half: f32,
}

impl VolumeShared<'_> {
    /// The light along the ray from `o` in unit direction `d` (steps offset by `jitter`
    /// of a step), the transmittance left behind the flame, and the distance at which it
    /// fell to [`HALF`] (infinite where it never did).
    ///
    /// The steps lie at fixed distances from where the ray enters the grid's box (so they
    /// stay put from frame to frame); the ray walks the bricks of visible gas it crosses
    /// (a 3D DDA over the bricks' bounds) and samples each run of them [`LANES`] steps at
    /// a time ([`Sampler::sample3_lanes`]), compositing in order.
    #[inline]
    fn march(&self, o: Vector3, d: Vector3, jitter: f32) -> ([f32; 3], f32, f32) {
        let mut g = Gathered { light: [0.0; 3], tr: 1.0, s_half: f32::INFINITY };
        let inv_d = d.recip();
        let Some((enter, exit)) = slab(o, inv_d, Vector3::ZERO, self.extent) else {
            return (g.light, g.tr, g.s_half);
        };
        let ds = self.ds;
        let s0 = enter + jitter * ds;
        let side = BRICK as f32 * self.h;
        let lo = Vector3::new(self.vis_lo[0] as f32, self.vis_lo[1] as f32, self.vis_lo[2] as f32) * side;
        let hi = Vector3::new(self.vis_hi[0] as f32, self.vis_hi[1] as f32, self.vis_hi[2] as f32) * side;
        let Some((a, b)) = slab(o, inv_d, lo, hi.min(self.extent)) else {
            return (g.light, g.tr, g.s_half);
        };
        let (a, b) = (a.max(enter), b.min(exit));
        if a >= b {
            return (g.light, g.tr, g.s_half);
        }
        // The DDA: the brick at `a`, and along each axis the distance to its next face.
        let p = (o + d * a) * (1.0 / side);
        let mut idx = [0usize; 3];
        let mut next = [f32::INFINITY; 3];
        let mut delta = [f32::INFINITY; 3];
        let mut up = [false; 3];
        for ax in 0..3 {
            idx[ax] = (p[ax].max(0.0) as usize).clamp(self.vis_lo[ax], self.vis_hi[ax] - 1);
            up[ax] = d[ax] > 0.0;
            if d[ax] != 0.0 {
                let face = (idx[ax] + usize::from(up[ax])) as f32 * side;
                next[ax] = (face - o[ax]) * inv_d[ax];
                delta[ax] = side * inv_d[ax].abs();
            }
        }
        let [bx, by, _] = self.bdims;
        let mut run: Option<f32> = None;
        let mut s = a;
        loop {
            let out = next[0].min(next[1]).min(next[2]).min(b);
            let visible = self.bricks[(idx[2] * by + idx[1]) * bx + idx[0]] > T_VISIBLE;
            if visible {
                run.get_or_insert(s);
            } else if let Some(start) = run.take()
                && self.composite(o, d, s0, ds, start, s, &mut g)
            {
                return (g.light, g.tr, g.s_half);
            }
            if out >= b {
                break;
            }
            // Step into the next brick along the axis whose face comes first.
            let ax = if next[0] <= next[1] && next[0] <= next[2] {
                0
            } else if next[1] <= next[2] {
                1
            } else {
                2
            };
            s = out;
            next[ax] += delta[ax];
            if up[ax] {
                idx[ax] += 1;
                if idx[ax] >= self.vis_hi[ax] {
                    break;
                }
            } else {
                if idx[ax] == self.vis_lo[ax] {
                    break;
                }
                idx[ax] -= 1;
            }
        }
        if let Some(start) = run {
            self.composite(o, d, s0, ds, start, b, &mut g);
        }
        (g.light, g.tr, g.s_half)
    }

    /// Composites the steps `s0 + n ds` that lie in `[from, to)` into `g`; true once
    /// the ray is opaque.
    #[inline]
    #[expect(clippy::too_many_arguments, reason = "the ray's fixed parts, passed in registers")]
    fn composite(
        &self,
        o: Vector3,
        d: Vector3,
        s0: f32,
        ds: f32,
        from: f32,
        to: f32,
        g: &mut Gathered,
    ) -> bool {
        let inv_ds = 1.0 / ds;
        let (n0, n1) = (step_at(from, s0, inv_ds), step_at(to, s0, inv_ds));
        let (c0, dc) = (o * self.inv_h, d * self.inv_h);
        let top = LUT as f32 - 1.0;
        let lanes = self.sampler.lanes_apply();
        let mut n = n0;
        while n < n1 {
            let m = (n1 - n).min(LANES as i32);
            // The steps' positions in cell units (lanes past the run read clamped samples
            // that are not used).
            let (mut x, mut y, mut z) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
            for k in 0..LANES {
                let s = s0 + (n + k as i32) as f32 * ds;
                x[k] = c0.x + dc.x * s;
                y[k] = c0.y + dc.y * s;
                z[k] = c0.z + dc.z * s;
            }
            let mut t = [0.0f32; LANES];
            if lanes {
                t = self.sampler.sample3_lanes(&x, &y, &z);
            } else {
                for (k, t) in t.iter_mut().enumerate().take(m as usize) {
                    *t = self.sampler.sample3(x[k], y[k], z[k]);
                }
            }
            // The gas fades toward the box's sides and top, so that the faces a flame
            // leaves through (the top, by default) cut it with no hard edge. Not toward
            // the bottom, where the burner usually is.
            let mut fade = [0.0f32; LANES];
            for k in 0..LANES {
                let side = less(less(x[k], z[k]), less(self.cells.x - x[k], self.cells.z - z[k]));
                let top = (self.cells.y - y[k]) * self.inv_top_fade;
                fade[k] = less(less(side * (1.0 / EDGE_CELLS), top), 1.0);
            }
            for (k, (&t, &fade)) in t.iter().zip(&fade).enumerate().take(m as usize) {
                let t = t * self.inv_tmax * fade;
                if t.is_nan() || t <= T_VISIBLE {
                    continue;
                }
                // `t > 0`: adding a half and truncating rounds to nearest.
                let step = self.steps[if t < 1.0 { (t * top + 0.5) as i32 as usize } else { LUT - 1 }];
                for ch in 0..3 {
                    g.light[ch] += g.tr * step.emit[ch];
                }
                g.tr *= step.keep;
                if g.tr < HALF && g.s_half.is_infinite() {
                    g.s_half = s0 + (n + k as i32) as f32 * ds;
                }
                if g.tr < OPAQUE {
                    return true;
                }
            }
            n += m;
        }
        false
    }
}

/// `x` clamped to `[0, 1]`, NaN read as 0.
#[inline]
#[expect(clippy::manual_clamp, reason = "`clamp` keeps a NaN; `max` drops it")]
fn unit(x: f32) -> f32 {
    x.max(0.0).min(1.0)
}

/// The first step `n` (of steps `s0 + n ds`, `inv_ds = 1 / ds`) at or past distance `s`.
#[inline]
fn step_at(s: f32, s0: f32, inv_ds: f32) -> i32 {
    let x = (s - s0) * inv_ds;
    if x > 0.0 {
        // Below 2^24 steps: exact.
        let f = x.min(1.6e7) as i32;
        f + i32::from((f as f32) < x)
    } else {
        0
    }
}

/// Bricks along x, y and z of a 3D field.
fn brick_dims(field: &Field) -> [usize; 3] {
    [field.width().div_ceil(BRICK), field.height().div_ceil(BRICK), field.depth().div_ceil(BRICK)]
}

/// The distances at which the ray `o + s d` (`inv_d = 1 / d`) enters and leaves the box
/// `[lo, hi]`, the entry clamped to 0 (the eye); `None` where it misses.
#[inline]
fn slab(o: Vector3, inv_d: Vector3, lo: Vector3, hi: Vector3) -> Option<(f32, f32)> {
    let a = (lo - o) * inv_d;
    let b = (hi - o) * inv_d;
    // `min`/`max` drop a NaN (a ray along a face): that axis does not bound the ray.
    let near = a.x.min(b.x).max(a.y.min(b.y)).max(a.z.min(b.z)).max(0.0);
    let far = a.x.max(b.x).min(a.y.max(b.y)).min(a.z.max(b.z));
    (near < far).then_some((near, far))
}

/// A fixed per-pixel offset in `[0, 1)` (interleaved gradient noise): neighbouring pixels
/// start their steps at well-spread fractions of a step.
#[inline]
fn interleaved_noise(x: f32, y: f32) -> f32 {
    (52.982_918 * (0.067_110_56 * x + 0.005_837_15 * y).fract()).fract()
}

/// The glow's texels along x and y for a `w` x `h` frame.
fn glow_size(w: usize, h: usize) -> (usize, usize) {
    (w.div_ceil(GLOW_DOWN).max(2), h.div_ceil(GLOW_DOWN).max(2))
}

/// Width over height of a frame that holds the box `[0, extent]` as `camera` sees it:
/// the ratio of its projected half-width to half-height about the frame's centre, snapped
/// to the narrowest of [`ASPECTS`] that is not narrower than the box (within 3%; 1:1
/// where a corner lies behind the camera, the widest for a box wider than all).
fn frame_aspect(camera: &Camera, extent: Vector3) -> f32 {
    let view = View::new(camera, 0.0, 2.0);
    let (mut hw, mut hh) = (0.0f32, 0.0f32);
    for corner in 0..8 {
        let p = Vector3::new(
            if corner & 1 == 0 { 0.0 } else { extent.x },
            if corner & 2 == 0 { 0.0 } else { extent.y },
            if corner & 4 == 0 { 0.0 } else { extent.z },
        );
        let c = view.in_camera(p);
        if c.z <= NEAR {
            return 1.0;
        }
        hw = hw.max((c.x / c.z).abs());
        hh = hh.max((c.y / c.z).abs());
    }
    let raw = if hh > 0.0 && hw > 0.0 { hw / hh } else { 1.0 };
    ASPECTS.into_iter().find(|&a| a >= 0.97 * raw).unwrap_or(ASPECTS[ASPECTS.len() - 1])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first step at or past a distance, steps `s0 + n ds`.
    #[test]
    fn step_at_rounds_up() {
        let (s0, ds) = (0.25, 0.5);
        assert_eq!(step_at(0.0, s0, 1.0 / ds), 0);
        assert_eq!(step_at(0.25, s0, 1.0 / ds), 0);
        assert_eq!(step_at(0.26, s0, 1.0 / ds), 1);
        assert_eq!(step_at(0.75, s0, 1.0 / ds), 1);
        assert_eq!(step_at(0.76, s0, 1.0 / ds), 2);
        assert!(step_at(f32::INFINITY, s0, 1.0 / ds) > 15_000_000);
        assert_eq!(step_at(f32::NAN, s0, 1.0 / ds), 0);
    }

    /// A ray meets a box where the slabs say, misses it beside it, and a ray along a face
    /// or from inside is handled.
    #[test]
    fn slab_finds_the_box() {
        let (lo, hi) = (Vector3::ZERO, Vector3::ONE);
        let o = Vector3::new(0.5, 0.5, -2.0);
        let (a, b) = slab(o, Vector3::Z.recip(), lo, hi).unwrap();
        assert!((a - 2.0).abs() < 1e-6 && (b - 3.0).abs() < 1e-6);
        assert!(slab(Vector3::new(1.5, 0.5, -2.0), Vector3::Z.recip(), lo, hi).is_none());
        let (a, b) = slab(Vector3::splat(0.5), Vector3::X.recip(), lo, hi).unwrap();
        assert!(a == 0.0 && (b - 0.5).abs() < 1e-6, "from inside: {a} {b}");
        assert!(slab(o, (-Vector3::Z).recip(), lo, hi).is_none(), "looking away");
    }

    /// Aspects: a cube from the front is square, a tall box portrait, a wide one
    /// landscape; never narrower than the box.
    #[test]
    fn frames_take_the_box_aspect() {
        let front = |e: Vector3| Camera {
            position: [0.5 * e.x, 0.5 * e.y, -3.0],
            target: [0.5 * e.x, 0.5 * e.y, 0.5 * e.z],
            fov: 40.0,
        };
        for (e, want) in [
            (Vector3::ONE, 1.0),
            (Vector3::new(1.0, 1.5, 1.0), 2.0 / 3.0),
            (Vector3::new(1.0, 0.5, 1.0), 16.0 / 9.0),
            (Vector3::new(1.0, 0.75, 1.0), 4.0 / 3.0),
            (Vector3::new(1.0, 8.0, 1.0), 9.0 / 16.0),
        ] {
            assert_eq!(frame_aspect(&front(e), e), want, "{e}");
        }
        // A camera inside the box: square.
        let inside = Camera { position: [0.5; 3], target: [0.5, 0.5, 1.0], fov: 40.0 };
        assert_eq!(frame_aspect(&inside, Vector3::ONE), 1.0);
    }

    /// The camera's frame: forward at the target, x to the right from the front, the
    /// focal length from the field of view; looking straight down works too.
    #[test]
    fn the_view_is_a_pinhole_camera() {
        let cam = Camera { position: [0.0, 0.0, -1.0], target: [0.0, 0.0, 0.0], fov: 90.0 };
        let v = View::new(&cam, 200.0, 100.0);
        assert!((v.focal - 50.0).abs() < 1e-4);
        assert!((v.right - Vector3::X).length() < 1e-6 && (v.up - Vector3::Y).length() < 1e-6);
        let p = v.project(v.in_camera(Vector3::new(0.5, 0.25, 0.0)));
        assert!((p - Vector::new(125.0, 37.5)).length() < 1e-4, "{p}");
        // The ray through that pixel passes through the point.
        let d = v.ray(125.0, 37.5);
        assert!((d - Vector3::new(0.5, 0.25, 1.0).normalize()).length() < 1e-5);
        let down = Camera { position: [0.5, 3.0, 0.5], target: [0.5, 0.0, 0.5], fov: 40.0 };
        let v = View::new(&down, 100.0, 100.0);
        assert!(v.right.is_finite() && v.up.is_finite() && (v.forward + Vector3::Y).length() < 1e-6);
    }

    #[test]
    fn interleaved_noise_is_in_the_unit_interval() {
        for y in 0..64 {
            for x in 0..512 {
                let n = interleaved_noise(x as f32, y as f32);
                assert!((0.0..1.0).contains(&n), "({x}, {y}): {n}");
            }
        }
    }
}
