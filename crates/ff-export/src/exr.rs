//! Multi-layer OpenEXR frames: `frames/frame_NNNNN.exr`, half-float linear light for a
//! compositor, beside the 8-bit PNG frames of the same run.
//!
//! # Layers
//!
//! One part, scan lines, rows top first, the data and display windows both the frame
//! (the PNG's size). Channels are named by layer prefix, as Nuke's Read node, Houdini's
//! COPs and Blender's compositor show layers:
//!
//! | Layer | Channels | Type | What |
//! |---|---|---|---|
//! | beauty (unnamed) | `R`, `G`, `B`, `A` | half | flame + sparks |
//! | `flame` | `flame.R`, `flame.G`, `flame.B` (3D also `flame.A`) | half | the flame's light and its glow on the air |
//! | `sparks` | `sparks.R`, `sparks.G`, `sparks.B`, `sparks.A` | half | the sparks' additive light |
//! | `depth` (3D only) | `depth.Z` | float (32-bit) | distance from the camera, scene units |
//!
//! # What the numbers mean
//!
//! The values are linear light with no display transform: the PNG frame is a display
//! transform of the beauty, per channel,
//!
//! ```text
//! png = 1 - exp(-beauty)        (then 8-bit rounding)
//! beauty = flame + sparks
//! ```
//!
//! The frame renderer composes its display colour as the flame's display colour `f`
//! (the blackbody ramp plus its glow) screened with the sparks' exposure,
//! `1 - (1 - f) exp(-sparks)`; the linear flame light is the one whose exposure is `f`,
//! `flame = -ln(1 - f)` ([`light_of_display`]), so that the two terms add in linear light
//! and the same display transform ([`display_of_light`]) gives the PNG back to within its
//! 8-bit rounding. A display value of 1 is an infinite light: the flame's display colour
//! is capped at [`DISPLAY_MAX`] (`1 - 2^-10`, which the PNG still shows as 255), so the
//! flame's light is at most [`LIGHT_MAX`] (`10 ln 2`, about 6.93). Hot cores read well
//! above 1.0: a white-hot flame core and the sparks' cores are HDR, the cool veil and
//! the air are below 1. The flame layer includes the dark night behind the flame (the
//! ramp's coldest colour, linear about `(0.010, 0.008, 0.016)`), so the beauty is the
//! whole frame; under a plate, add the beauty or subtract that floor first.
//!
//! To see the PNG's look in Nuke, apply `1 - exp(-x)` to the beauty (an Expression node:
//! `1-exp(-r)` on each channel) instead of the sRGB viewer curve.
//!
//! Alpha is coverage for comp, not part of the light:
//!
//! - `sparks.A = 1 - exp(-max(sparks.R, sparks.G, sparks.B))`: the sparks' display
//!   brightness, a soft matte of the streaks ([`spark_alpha`]).
//! - `flame.A` (3D only) = `1 - transmittance` along the pixel's ray through the gas: how
//!   much of what lies behind the flame it hides. The 2D frames draw the flame as light
//!   alone (nothing it hides), so there is no `flame.A` in 2D and it reads as 0.
//! - `A = 1 - (1 - flame.A)(1 - sparks.A)`: the two coverages, screened (2D: `sparks.A`).
//!
//! The colour is premultiplied in the OpenEXR sense: where `A` is 0 the light is pure
//! emission, added over whatever is behind.
//!
//! # Depth
//!
//! `depth.Z` is the camera-space depth of each pixel in scene (domain) units: the
//! distance along the camera's axis from the eye (the depth of `Renderer3::project`),
//! not along the ray, the convention of Blender's and Houdini's Z passes and of Nuke's
//! ZDefocus ("depth" math). It is 32-bit float, as depth usually is. A pixel reads the
//! nearer of the depth at which its ray's flame opacity passes 0.5 and the depth of a
//! spark core drawn on it; where neither (the empty night) it reads [`DEPTH_FAR`],
//! `1e10`, the background depth Blender writes.
//!
//! # Compression
//!
//! RLE, chosen by measuring the frames of the default 2D scene (512 x 512) and of a 3D
//! one (384 x 512) in every lossless compression the `exr` crate writes: RLE stores the
//! 2D frames in about 70% of their raw size and the 3D ones (mostly empty night) in
//! about 35%, in a few milliseconds a frame; ZIP, the smallest (about 45% and 15%),
//! takes five to ten times as long, past the 15 ms a 512 x 512 frame may take, and PIZ
//! is both larger and slower than ZIP here (the crate's README has the numbers). The RLE scan lines are packed here, by the format's rule (the bytes
//! split, differenced, runs of three or more coded as runs), eight bytes at a time; the
//! `exr` crate lays out the file (header, offset table, chunks) and compresses every
//! other choice, which [`frame_exr_with`] writes. Every compression here is lossless:
//! the file holds exactly the half (and depth float) values of the layers.
//!
//! # Determinism
//!
//! Blocks are compressed one after another on the calling thread: the same layers give
//! the same bytes, at any thread count.
//!
//! # Example
//!
//! ```
//! use ff_export::exr::{Layers, frame_exr, frame_path};
//!
//! // A 4 x 2 frame with a hot flame pixel and one spark.
//! let mut layers = Layers::new(4, 2);
//! layers.flame[1] = [4.0, 1.5, 0.3];
//! layers.sparks[6] = [2.0, 1.2, 0.5, 0.86];
//! let bytes = frame_exr(&layers).unwrap();
//! assert_eq!(&bytes[..4], &[0x76, 0x2f, 0x31, 0x01]); // the OpenEXR magic number
//! assert_eq!(frame_path(3), "frames/frame_00003.exr");
//! // The beauty of pixel 1: the flame alone, fully transparent (pure emission).
//! assert_eq!(layers.beauty(1), [4.0, 1.5, 0.3, 0.0]);
//! ```

use exr::meta::attribute::{LineOrder, Text};
use exr::prelude::Compression;

/// The largest display value of the flame that [`light_of_display`] turns into light:
/// `1 - 2^-10`. Any display value above it shows as 255 in an 8-bit frame anyway.
pub const DISPLAY_MAX: f32 = 1.0 - 1.0 / 1024.0;

/// The largest light of the flame: `light_of_display(DISPLAY_MAX) = 10 ln 2`.
pub const LIGHT_MAX: f32 = 10.0 * std::f32::consts::LN_2;

/// The depth of a pixel with neither flame nor spark on it (and of a non-finite depth):
/// `1e10` scene units, as Blender writes for the background.
pub const DEPTH_FAR: f32 = 1e10;

/// The largest finite half float; colour samples above it are written as it.
const HALF_MAX: f32 = 65504.0;

/// The linear light whose display value is `d`: `-ln(1 - d)`, `d` clamped to
/// `[0, DISPLAY_MAX]` (NaN reads as 0).
///
/// ```
/// use ff_export::exr::{LIGHT_MAX, display_of_light, light_of_display};
///
/// assert_eq!(light_of_display(0.0), 0.0);
/// assert!((display_of_light(light_of_display(0.6)) - 0.6).abs() < 1e-6);
/// assert_eq!(light_of_display(1.0), LIGHT_MAX);
/// ```
#[inline]
#[must_use]
pub fn light_of_display(d: f32) -> f32 {
    if d >= DISPLAY_MAX {
        return LIGHT_MAX;
    }
    // `>` is false for NaN.
    if d > 0.0 { -(-d).ln_1p() } else { 0.0 }
}

/// The display value of linear light `l`: `1 - exp(-l)` (the PNG frames' transform;
/// 0 for `l <= 0` or NaN).
///
/// ```
/// use ff_export::exr::display_of_light;
///
/// assert_eq!(display_of_light(0.0), 0.0);
/// assert!(display_of_light(3.0) > 0.95 && display_of_light(3.0) < 1.0);
/// ```
#[inline]
#[must_use]
pub fn display_of_light(l: f32) -> f32 {
    if l > 0.0 { -(-l).exp_m1() } else { 0.0 }
}

/// The alpha of spark light `rgb`: `1 - exp(-max(r, g, b))`, the display brightness of
/// its brightest channel.
///
/// ```
/// use ff_export::exr::spark_alpha;
///
/// assert_eq!(spark_alpha([0.0; 3]), 0.0);
/// assert!((spark_alpha([0.1, 2.0, 0.5]) - (1.0 - (-2.0f32).exp())).abs() < 1e-6);
/// ```
#[inline]
#[must_use]
pub fn spark_alpha(rgb: [f32; 3]) -> f32 {
    display_of_light(rgb[0].max(rgb[1]).max(rgb[2]))
}

/// The path of frame `frame`'s OpenEXR file inside a run's folder:
/// `frames/frame_NNNNN.exr`.
///
/// ```
/// assert_eq!(ff_export::exr::frame_path(42), "frames/frame_00042.exr");
/// ```
#[must_use]
pub fn frame_path(frame: usize) -> String {
    format!("frames/frame_{frame:05}.exr")
}

/// The linear layers of one frame (see the [module docs](self) for what the values
/// mean). Every buffer holds one entry per pixel, rows top first, `width` entries a
/// row. Plain data: a renderer fills it and [`frame_exr`] writes it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Layers {
    /// Frame width, pixels.
    pub width: usize,
    /// Frame height, pixels.
    pub height: usize,
    /// The flame's linear light (glow and night background included).
    pub flame: Vec<[f32; 3]>,
    /// The flame's opacity, `1 - transmittance` (3D); `None` where the flame is light
    /// alone (2D).
    pub flame_alpha: Option<Vec<f32>>,
    /// The sparks' linear light and their alpha ([`spark_alpha`]).
    pub sparks: Vec<[f32; 4]>,
    /// Camera-space depth, scene units, [`DEPTH_FAR`] where empty (3D); `None` in 2D.
    pub depth: Option<Vec<f32>>,
}

impl Layers {
    /// A black, transparent 2D frame of `width` x `height` (no flame alpha, no depth).
    #[must_use]
    pub fn new(width: usize, height: usize) -> Self {
        let mut layers = Self::default();
        layers.reset(width, height, false);
        layers
    }

    /// Makes the layers a black, transparent frame of `width` x `height`, with a flame
    /// alpha and depth ([`DEPTH_FAR`]) where `three_d`, keeping the buffers' memory (a
    /// renderer calls it each frame and allocates nothing after the first).
    pub fn reset(&mut self, width: usize, height: usize, three_d: bool) {
        let n = width.saturating_mul(height);
        self.width = width;
        self.height = height;
        refill(&mut self.flame, n, [0.0; 3]);
        refill(&mut self.sparks, n, [0.0; 4]);
        if three_d {
            refill(self.flame_alpha.get_or_insert_with(Vec::new), n, 0.0);
            refill(self.depth.get_or_insert_with(Vec::new), n, DEPTH_FAR);
        } else {
            self.flame_alpha = None;
            self.depth = None;
        }
    }

    /// Pixels in the frame.
    #[must_use]
    pub fn len(&self) -> usize {
        self.width.saturating_mul(self.height)
    }

    /// Whether the frame has no pixel.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The beauty of pixel `i` (rows top first), the one place it is computed:
    /// `flame + sparks` for the colour, `1 - (1 - flame.A)(1 - sparks.A)` for alpha.
    /// `[0; 4]` for a pixel past the buffers.
    ///
    /// ```
    /// use ff_export::exr::Layers;
    ///
    /// let mut layers = Layers::new(1, 1);
    /// layers.flame[0] = [1.0, 0.5, 0.25];
    /// layers.sparks[0] = [0.5, 0.5, 0.5, 0.5];
    /// assert_eq!(layers.beauty(0), [1.5, 1.0, 0.75, 0.5]);
    /// ```
    #[must_use]
    pub fn beauty(&self, i: usize) -> [f32; 4] {
        let (Some(f), Some(s)) = (self.flame.get(i), self.sparks.get(i)) else {
            return [0.0; 4];
        };
        let fa = self.flame_alpha.as_ref().and_then(|a| a.get(i)).copied().unwrap_or(0.0);
        [beauty_light(f[0], s[0]), beauty_light(f[1], s[1]), beauty_light(f[2], s[2]), beauty_alpha(fa, s[3])]
    }

    /// Checks that the frame has pixels and every buffer one entry per pixel.
    ///
    /// # Errors
    ///
    /// [`ExrError::Empty`] for a frame with no pixel or too large for OpenEXR,
    /// [`ExrError::Length`] naming the buffer of the wrong length.
    pub fn validate(&self) -> Result<(), ExrError> {
        let fits = |n: usize| n > 0 && i32::try_from(n).is_ok();
        let n = self.width.checked_mul(self.height);
        let Some(n) = n.filter(|_| fits(self.width) && fits(self.height)) else {
            return Err(ExrError::Empty { width: self.width, height: self.height });
        };
        let check = |field: &'static str, len: usize| {
            if len == n { Ok(()) } else { Err(ExrError::Length { field, len, expected: n }) }
        };
        check("flame", self.flame.len())?;
        check("sparks", self.sparks.len())?;
        if let Some(a) = &self.flame_alpha {
            check("flame_alpha", a.len())?;
        }
        if let Some(d) = &self.depth {
            check("depth", d.len())?;
        }
        Ok(())
    }
}

/// `v` made `n` entries of `value`, in its own memory where it has room.
fn refill<T: Copy>(v: &mut Vec<T>, n: usize, value: T) {
    v.clear();
    v.resize(n, value);
}

/// The lossless compressions [`frame_exr_with`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ExrCompression {
    /// None: the largest files, the fastest to write.
    Uncompressed,
    /// Run-length over single scan lines (the frames' compression): fast, and the empty
    /// night, the sparks layer's black and the flame's smooth high bytes shrink well.
    #[default]
    Rle,
    /// zlib over single scan lines.
    Zips,
    /// zlib over blocks of 16 scan lines: the smallest files, several times slower.
    Zip,
    /// Wavelet and Huffman over blocks of 32 scan lines (the best for grainy images).
    Piz,
}

impl ExrCompression {
    /// Every compression, in the order of the list above.
    pub const ALL: [Self; 5] = [Self::Uncompressed, Self::Rle, Self::Zips, Self::Zip, Self::Piz];

    /// The compression's name in OpenEXR's tools (`exrheader`).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Uncompressed => "none",
            Self::Rle => "rle",
            Self::Zips => "zips",
            Self::Zip => "zip",
            Self::Piz => "piz",
        }
    }

    fn to_exr(self) -> Compression {
        match self {
            Self::Uncompressed => Compression::Uncompressed,
            Self::Rle => Compression::RLE,
            Self::Zips => Compression::ZIP1,
            Self::Zip => Compression::ZIP16,
            Self::Piz => Compression::PIZ,
        }
    }
}

/// Why a frame could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ExrError {
    /// A frame of no pixel, or wider or taller than OpenEXR allows.
    #[error(
        "exr frame: size {width} x {height} is not a frame OpenEXR can hold (each side 1 to 2^31 - 1 pixels)"
    )]
    Empty {
        /// Width, pixels.
        width: usize,
        /// Height, pixels.
        height: usize,
    },
    /// A buffer whose length is not the frame's pixel count.
    #[error("exr frame: `{field}` holds {len} entries, the frame has {expected} pixels")]
    Length {
        /// The buffer.
        field: &'static str,
        /// Its length.
        len: usize,
        /// The frame's pixel count.
        expected: usize,
    },
    /// The OpenEXR encoder refused the image.
    #[error("exr frame: encoding failed: {0}")]
    Encode(String),
    /// Bytes that are no OpenEXR image.
    #[error("exr frame: not a readable OpenEXR file: {0}")]
    Decode(String),
    /// A file without one of a frame's channels.
    #[error("exr frame: the file has no channel `{0}`")]
    Channel(&'static str),
}

/// The bytes of the OpenEXR file of `layers` (see the [module docs](self)), RLE
/// compressed.
///
/// # Errors
///
/// [`Layers::validate`]'s, or [`ExrError::Encode`] where the encoder fails.
pub fn frame_exr(layers: &Layers) -> Result<Vec<u8>, ExrError> {
    frame_exr_with(layers, ExrCompression::default())
}

/// [`frame_exr`] with another (lossless) `compression`.
///
/// Colour is written as half floats, rounded to nearest: a NaN sample as 0, one beyond
/// the largest half (65504) as it; a non-finite depth as [`DEPTH_FAR`].
///
/// # Errors
///
/// As [`frame_exr`].
///
/// ```
/// use ff_export::exr::{ExrCompression, Layers, frame_exr_with};
///
/// let layers = Layers::new(64, 32);
/// for c in ExrCompression::ALL {
///     assert!(frame_exr_with(&layers, c).is_ok(), "{}", c.name());
/// }
/// ```
pub fn frame_exr_with(layers: &Layers, compression: ExrCompression) -> Result<Vec<u8>, ExrError> {
    use exr::block::chunk::{Chunk, CompressedBlock, CompressedScanLineBlock};
    use exr::block::writer::ChunksWriter;
    use exr::meta::BlockDescription;
    use exr::prelude::{ChannelDescription, SampleType, SmallVec};

    layers.validate()?;
    let planes = planes(layers);
    let channels: SmallVec<[ChannelDescription; 5]> = planes
        .iter()
        .map(|p| {
            let kind = if matches!(p, Plane::Depth) { SampleType::F32 } else { SampleType::F16 };
            ChannelDescription::new(p.name(), kind, true)
        })
        .collect();
    let mut header = exr::meta::header::Header::new(Text::from(""), (layers.width, layers.height), channels)
        .with_encoding(compression.to_exr(), BlockDescription::ScanLines, LineOrder::Increasing);
    header.own_attributes.layer_name = None;
    header.own_attributes.software_name = Some(Text::from("fireflake"));
    let headers: SmallVec<[exr::meta::header::Header; 3]> = SmallVec::from_elem(header, 1);
    let lines = compression.to_exr().scan_lines_per_block();
    let mut out = std::io::Cursor::new(Vec::with_capacity(layers.len() * 8));
    exr::block::write(&mut out, headers, true, |meta, writer| {
        let mut scratch = LineScratch::default();
        if compression == ExrCompression::Rle {
            // One scan line a block, packed here (see `rle_pack`).
            let (mut delta, mut packed) = (Vec::new(), Vec::new());
            for y in 0..layers.height {
                line_words(layers, &planes, y, &mut scratch);
                let words = &scratch.words;
                rle_pack(words, &mut delta, &mut packed);
                // A line that does not shrink is stored as it is (readers tell by its size).
                let bytes = if packed.len() < 2 * words.len() {
                    std::mem::take(&mut packed)
                } else {
                    let mut raw = vec![0u8; 2 * words.len()];
                    for (o, w) in raw.chunks_exact_mut(2).zip(words) {
                        o.copy_from_slice(&w.to_le_bytes());
                    }
                    raw
                };
                let block = CompressedScanLineBlock { y_coordinate: y as i32, compressed_pixels_le: bytes };
                writer.write_chunk(
                    y,
                    Chunk { layer_index: 0, compressed_block: CompressedBlock::ScanLine(block) },
                )?;
            }
            return Ok(());
        }
        let blocks = meta.collect_ordered_block_data(|block| {
            let (y0, rows) = (block.pixel_position.y(), block.pixel_size.y());
            debug_assert!(rows <= lines);
            let mut raw = Vec::with_capacity(2 * scratch.words.len() * rows);
            for y in y0..y0 + rows {
                line_words(layers, &planes, y, &mut scratch);
                native_bytes(&scratch.words, &planes, layers.width, &mut raw);
            }
            raw
        });
        let mut compressor = writer.sequential_blocks_compressor(&meta);
        for (index, block) in blocks {
            compressor.compress_block(index, block)?;
        }
        Ok(())
    })
    .map_err(|e| ExrError::Encode(e.to_string()))?;
    Ok(out.into_inner())
}

/// OpenEXR's RLE of one scan line into `out` (`delta` is working memory). The line is
/// its little-endian bytes, here its 16-bit `words` (each sample is one or two): the
/// bytes split into the even and the odd ones (the words' low, then their high bytes),
/// each byte replaced by its difference from the byte before it plus 128, then runs of
/// three to 128 equal bytes written as `(length - 1, byte)` and the bytes between them as
/// `(-length, bytes)` (1 to 127). Runs and their ends are found eight bytes at a time.
fn rle_pack(words: &[u16], delta: &mut Vec<u8>, out: &mut Vec<u8>) {
    let n = words.len();
    delta.clear();
    delta.resize(2 * n, 0);
    out.clear();
    let (Some(&first), Some(&last)) = (words.first(), words.last()) else {
        return;
    };
    let (lo, hi) = delta.split_at_mut(n);
    let [l0, h0] = first.to_le_bytes();
    lo[0] = l0;
    hi[0] = h0.wrapping_sub(last.to_le_bytes()[0]).wrapping_add(128);
    for ((l, h), (&b, &a)) in lo[1..].iter_mut().zip(&mut hi[1..]).zip(words[1..].iter().zip(words)) {
        let ([bl, bh], [al, ah]) = (b.to_le_bytes(), a.to_le_bytes());
        *l = bl.wrapping_sub(al).wrapping_add(128);
        *h = bh.wrapping_sub(ah).wrapping_add(128);
    }
    let (d, n) = (&delta[..], 2 * n);
    let mut i = 0;
    while i < n {
        let run = run_length(d, i, 128);
        if run >= 3 {
            out.push((run - 1) as u8);
            out.push(d[i]);
            i += run;
            continue;
        }
        let end = next_triple(d, i + 1, (i + 127).min(n));
        out.push((i as isize - end as isize) as u8);
        out.extend_from_slice(&d[i..end]);
        i = end;
    }
}

/// Eight bytes of `d` from `i` as a little-endian word.
#[inline]
fn word(d: &[u8], i: usize) -> u64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&d[i..i + 8]);
    u64::from_le_bytes(b)
}

/// The bytes of a word that are zero, flagged by their high bit; the lowest flag is
/// exact (higher ones may be false).
#[inline]
fn zero_bytes(z: u64) -> u64 {
    z.wrapping_sub(0x0101_0101_0101_0101) & !z & 0x8080_8080_8080_8080
}

/// How many bytes from `i` on equal `d[i]`, at most `max`.
#[inline]
fn run_length(d: &[u8], i: usize, max: usize) -> usize {
    let end = (i + max).min(d.len());
    let splat = u64::from(d[i]) * 0x0101_0101_0101_0101;
    let mut j = i + 1;
    while j + 8 <= end {
        let diff = word(d, j) ^ splat;
        if diff != 0 {
            return j - i + (diff.trailing_zeros() / 8) as usize;
        }
        j += 8;
    }
    while j < end && d[j] == d[i] {
        j += 1;
    }
    j - i
}

/// The first `j` in `from..limit` where three equal bytes start (`d[j] == d[j + 1] ==
/// d[j + 2]`), else `limit`.
#[inline]
fn next_triple(d: &[u8], from: usize, limit: usize) -> usize {
    let mut j = from;
    while j + 10 <= d.len() && j < limit {
        let (a, b, c) = (word(d, j), word(d, j + 1), word(d, j + 2));
        let hit = zero_bytes((a ^ b) | (b ^ c));
        if hit != 0 {
            return (j + (hit.trailing_zeros() / 8) as usize).min(limit);
        }
        j += 8;
    }
    while j < limit {
        if j + 2 < d.len() && d[j] == d[j + 1] && d[j + 1] == d[j + 2] {
            return j;
        }
        j += 1;
    }
    limit
}

/// One channel of a frame's file, where its samples come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Plane {
    /// The beauty's colour channel `c` (flame + sparks) or, for 3, its alpha.
    Beauty(usize),
    /// The flame's colour channel `c`.
    Flame(usize),
    /// The flame's alpha.
    FlameAlpha,
    /// The sparks' channel `c` (3: alpha).
    Sparks(usize),
    /// The depth (32-bit float).
    Depth,
}

impl Plane {
    fn name(self) -> &'static str {
        const RGBA: [&str; 4] = ["R", "G", "B", "A"];
        match self {
            Plane::Beauty(c) => RGBA[c],
            Plane::Flame(c) => ["flame.R", "flame.G", "flame.B"][c],
            Plane::FlameAlpha => "flame.A",
            Plane::Sparks(c) => ["sparks.R", "sparks.G", "sparks.B", "sparks.A"][c],
            Plane::Depth => "depth.Z",
        }
    }
}

/// The channels of `layers`' file, in OpenEXR's order (sorted by name).
fn planes(layers: &Layers) -> Vec<Plane> {
    let mut planes = vec![Plane::Beauty(3), Plane::Beauty(2), Plane::Beauty(1), Plane::Beauty(0)];
    if layers.depth.is_some() {
        planes.push(Plane::Depth);
    }
    if layers.flame_alpha.is_some() {
        planes.push(Plane::FlameAlpha);
    }
    planes.extend([Plane::Flame(2), Plane::Flame(1), Plane::Flame(0)]);
    planes.extend([Plane::Sparks(3), Plane::Sparks(2), Plane::Sparks(1), Plane::Sparks(0)]);
    debug_assert!(planes.windows(2).all(|w| w[0].name() < w[1].name()));
    planes
}

/// The working memory of [`line_words`].
#[derive(Debug, Default)]
struct LineScratch {
    /// The line's beauty, `R, G, B, A` per pixel, then as halves.
    beauty: Vec<f32>,
    beauty_h: Vec<u16>,
    /// The flame's and the sparks' halves, pixel after pixel.
    flame_h: Vec<u16>,
    sparks_h: Vec<u16>,
    /// The line's samples, as the file orders them.
    words: Vec<u16>,
}

/// The samples of scan line `y` into `scratch.words`, as the 16-bit words of its
/// little-endian bytes: each channel's samples in turn, a half as one word, the depth's
/// float as two (low, then high). The halves are converted a whole line at a time
/// ([`halves`]), then picked out channel by channel.
fn line_words(layers: &Layers, planes: &[Plane], y: usize, scratch: &mut LineScratch) {
    let w = layers.width;
    let range = y * w..(y + 1) * w;
    let flame = &layers.flame[range.clone()];
    let sparks = &layers.sparks[range.clone()];
    let flame_alpha = layers.flame_alpha.as_deref().map(|v| &v[range.clone()]);
    let depth = layers.depth.as_deref().map_or(&[][..], |v| &v[range.clone()]);
    let LineScratch { beauty, beauty_h, flame_h, sparks_h, words } = scratch;
    beauty.clear();
    for (k, (f, s)) in flame.iter().zip(sparks).enumerate() {
        let fa = flame_alpha.map_or(0.0, |a| a[k]);
        let [r, g, b] = std::array::from_fn(|c| beauty_light(f[c], s[c]));
        beauty.extend([r, g, b, beauty_alpha(fa, s[3])]);
    }
    halves(beauty, beauty_h);
    halves(flame.as_flattened(), flame_h);
    halves(sparks.as_flattened(), sparks_h);
    words.clear();
    for &plane in planes {
        match plane {
            Plane::Depth => {
                words.reserve(2 * depth.len());
                for &z in depth {
                    let bits = if z.is_finite() { z } else { DEPTH_FAR }.to_bits();
                    words.extend([bits as u16, (bits >> 16) as u16]);
                }
            }
            Plane::Beauty(c) => words.extend(beauty_h.chunks_exact(4).map(|p| p[c])),
            Plane::Flame(c) => words.extend(flame_h.chunks_exact(3).map(|p| p[c])),
            Plane::FlameAlpha => {
                let start = words.len();
                words.resize(start + w, 0);
                halves_into(flame_alpha.unwrap_or(&[]), &mut words[start..]);
            }
            Plane::Sparks(c) => words.extend(sparks_h.chunks_exact(4).map(|p| p[c])),
        }
    }
}

/// [`half_bits`] of every value of `src` into `out` (resized to it).
fn halves(src: &[f32], out: &mut Vec<u16>) {
    out.clear();
    out.resize(src.len(), 0);
    halves_into(src, out);
}

/// [`half_bits`] of every value of `src` into `out`, as many as the shorter holds (a
/// loop that vectorises).
fn halves_into(src: &[f32], out: &mut [u16]) {
    for (o, &x) in out.iter_mut().zip(src) {
        *o = half_bits(x);
    }
}

/// The native-endian bytes of a line of [`line_words`] (what the encoder's blocks hold)
/// appended to `out`.
fn native_bytes(words: &[u16], planes: &[Plane], width: usize, out: &mut Vec<u8>) {
    let start = out.len();
    out.resize(start + 2 * words.len(), 0);
    let (mut rest, mut dst) = (words, &mut out[start..]);
    for &plane in planes {
        let n = if plane == Plane::Depth { 2 * width } else { width };
        let (src, after) = rest.split_at(n);
        let (bytes, tail) = std::mem::take(&mut dst).split_at_mut(2 * n);
        if plane == Plane::Depth {
            for (o, p) in bytes.chunks_exact_mut(4).zip(src.chunks_exact(2)) {
                o.copy_from_slice(&(u32::from(p[0]) | u32::from(p[1]) << 16).to_ne_bytes());
            }
        } else {
            for (o, h) in bytes.chunks_exact_mut(2).zip(src) {
                o.copy_from_slice(&h.to_ne_bytes());
            }
        }
        (rest, dst) = (after, tail);
    }
}

/// The beauty's light of a channel: flame plus sparks.
#[inline]
fn beauty_light(flame: f32, sparks: f32) -> f32 {
    flame + sparks
}

/// The beauty's alpha: the flame's and the sparks' coverage, screened.
#[inline]
fn beauty_alpha(flame: f32, sparks: f32) -> f32 {
    1.0 - (1.0 - flame) * (1.0 - sparks)
}

/// The bits of the half float nearest `x` (ties to even), NaN read as 0 and `x` clamped to
/// the finite halves (`+-65504`). Branch-free in its result, so rows of it vectorise.
#[inline]
fn half_bits(x: f32) -> u16 {
    let x = if x.is_nan() { 0.0 } else { x.clamp(-HALF_MAX, HALF_MAX) };
    let b = x.to_bits();
    let sign = ((b >> 16) & 0x8000) as u16;
    let a = b & 0x7fff_ffff;
    // Below 2^-14 the half is subnormal, a multiple of 2^-24: adding 0.5 (whose last place
    // is 2^-24) rounds to it, ties to even, and leaves the multiple in the low bits.
    // (Each branch is computed for every input and one kept: both wrap where unused.)
    let sub = (f32::from_bits(a) + 0.5).to_bits().wrapping_sub(0x3f00_0000) as u16;
    // Normal: rebias the exponent (127 to 15) and round the mantissa's 13 dropped bits to
    // nearest, ties to even; a carry moves into the exponent as it should.
    let m = a.wrapping_sub(0x3800_0000);
    let normal = (m.wrapping_add(0x0fff + ((m >> 13) & 1)) >> 13) as u16;
    sign | if a < 0x3880_0000 { sub } else { normal }
}

/// An OpenEXR frame read back ([`read_frame_exr`]): its beauty and its layers.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ExrFrame {
    /// The beauty `R, G, B, A` per pixel, rows top first.
    pub beauty: Vec<[f32; 4]>,
    /// The flame, sparks and depth layers (a flame alpha and depth where the file holds
    /// them).
    pub layers: Layers,
}

/// Reads back a frame written by [`frame_exr`]: the beauty as stored, and the layers,
/// every half sample widened to `f32`.
///
/// # Errors
///
/// [`ExrError::Decode`] for bytes that are no OpenEXR file, [`ExrError::Channel`] for a
/// file without one of the channels every frame has (`R`, `G`, `B`, `A`, `flame.R`,
/// `flame.G`, `flame.B`, `sparks.R`, `sparks.G`, `sparks.B`, `sparks.A`).
///
/// ```
/// use ff_export::exr::{Layers, frame_exr, read_frame_exr};
///
/// let mut layers = Layers::new(3, 2);
/// layers.reset(3, 2, true);
/// layers.flame[4] = [2.5, 1.0, 0.125];
/// let back = read_frame_exr(&frame_exr(&layers).unwrap()).unwrap();
/// assert_eq!(back.layers, layers); // values exact in half float survive as they are
/// assert_eq!(back.beauty[4], [2.5, 1.0, 0.125, 0.0]);
/// assert!(read_frame_exr(b"not an exr").is_err());
/// ```
pub fn read_frame_exr(bytes: &[u8]) -> Result<ExrFrame, ExrError> {
    use exr::prelude::{ReadChannels, ReadLayers};
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(|e| ExrError::Decode(e.to_string()))?;
    let layer = &image.layer_data;
    let (width, height) = (layer.size.x(), layer.size.y());
    let find = |name: &str| layer.channel_data.list.iter().find(|c| c.name.eq(name));
    let get = |name: &'static str| -> Result<Vec<f32>, ExrError> {
        find(name).map(|c| c.sample_data.values_as_f32().collect()).ok_or(ExrError::Channel(name))
    };
    let [r, g, b, a] = ["R", "G", "B", "A"].map(get);
    let (r, g, b, a) = (r?, g?, b?, a?);
    let [fr, fg, fb] = ["flame.R", "flame.G", "flame.B"].map(get);
    let (fr, fg, fb) = (fr?, fg?, fb?);
    let [sr, sg, sb, sa] = ["sparks.R", "sparks.G", "sparks.B", "sparks.A"].map(get);
    let (sr, sg, sb, sa) = (sr?, sg?, sb?, sa?);
    let n = width * height;
    let layers = Layers {
        width,
        height,
        flame: (0..n).map(|i| [fr[i], fg[i], fb[i]]).collect(),
        flame_alpha: find("flame.A").map(|c| c.sample_data.values_as_f32().collect()),
        sparks: (0..n).map(|i| [sr[i], sg[i], sb[i], sa[i]]).collect(),
        depth: find("depth.Z").map(|c| c.sample_data.values_as_f32().collect()),
    };
    let beauty = (0..n).map(|i| [r[i], g[i], b[i], a[i]]).collect();
    Ok(ExrFrame { beauty, layers })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn light_and_display_are_inverse() {
        for k in 0..=1000 {
            let d = k as f32 / 1000.0 * DISPLAY_MAX;
            let back = display_of_light(light_of_display(d));
            assert!((back - d).abs() < 2e-6, "{d}: {back}");
        }
        assert_eq!(light_of_display(f32::NAN), 0.0);
        assert_eq!(light_of_display(-0.5), 0.0);
        assert_eq!(light_of_display(f32::INFINITY), LIGHT_MAX);
        assert!((light_of_display(DISPLAY_MAX) - LIGHT_MAX).abs() < 1e-5);
    }

    /// The writer's own half conversion is the `half` crate's (round to nearest, ties to
    /// even) on every finite half's range: every 61st float bit pattern, and around
    /// every boundary of the subnormals, the normals and the largest half.
    #[test]
    fn half_bits_round_to_nearest_even() {
        use exr::prelude::f16;
        let check = |x: f32| {
            let want = f16::from_f32(x).to_bits();
            assert_eq!(half_bits(x), want, "{x:e} ({:#010x})", x.to_bits());
        };
        let top = 65504.0f32.to_bits();
        for bits in (0..=top).step_by(61).chain(top - 10_000..=top) {
            check(f32::from_bits(bits));
            check(-f32::from_bits(bits));
        }
        for edge in [2.0f32.powi(-24), 2.0f32.powi(-25), 2.0f32.powi(-14), 1.0, 2048.0, 65504.0] {
            for d in -300i32..=300 {
                check(f32::from_bits((edge.to_bits() as i32 + d) as u32));
            }
        }
        assert_eq!(half_bits(f32::NAN), 0);
        assert_eq!(half_bits(1e9), f16::from_f32(65504.0).to_bits());
        assert_eq!(half_bits(f32::NEG_INFINITY), f16::from_f32(-65504.0).to_bits());
    }

    #[test]
    fn validate_names_the_buffer() {
        let mut layers = Layers::new(3, 2);
        assert!(layers.validate().is_ok());
        layers.sparks.pop();
        let e = layers.validate().unwrap_err().to_string();
        assert!(e.contains("`sparks`") && e.contains("5 entries") && e.contains("6 pixels"), "{e}");
        let mut layers = Layers::new(3, 2);
        layers.reset(3, 2, true);
        layers.depth.as_mut().unwrap().push(0.0);
        assert!(layers.validate().unwrap_err().to_string().contains("`depth`"));
        let e = Layers::new(0, 4).validate().unwrap_err().to_string();
        assert!(e.contains("0 x 4"), "{e}");
        assert!(frame_exr(&Layers::new(4, 0)).is_err());
    }
}
