//! Sparks (and, optionally, the flame's OpenVDB volumes) as a time-sampled USD stage in
//! the text format `.usda`, for Houdini (Solaris, the USD Import SOP), Blender 4.4+ and
//! usdview.
//!
//! # Layout of a run folder
//!
//! ```text
//! DIR/sparks.usda              the stage: open this one (about 1 kB, 2 kB with the volume, whatever the length)
//! DIR/usd/manifest.usda        the attributes the frames provide (written once)
//! DIR/usd/frame.00001.usda     frame 1 at time code 1, frame 2 at time code 2, ...
//! DIR/fields/frame_00001.vdb   the flame's volumes, when the run writes them (not by this module)
//! ```
//!
//! The stage has one `UsdGeomPoints` prim, `/Sparks` (the default prim), with per frame:
//! `points`, `velocities` (domain units per second, the sparks' own velocities, so
//! renderers motion-blur them: with `timeCodesPerSecond` set to the frame rate, a
//! renderer moves a point by `velocity * dt` across the shutter), `ids` (`int64`, an id
//! beyond `i64::MAX`, which a run never reaches, is written as `i64::MAX`), `widths` (the
//! diameter, twice the radius), `extent` (the points' box grown by their radii), and the
//! vertex primvars `temperature`, `eta`, `age` (`float`), `kind` (`int`: 0 near-flame, 1
//! dispersed) and one `float` primvar for each named column a force declares
//! ([`SparkSet::named_columns`], e.g. `ember_temperature`). 2D sparks lie in the plane
//! `z = 0`, their velocities too. Stage metadata: `upAxis = "Y"` (the simulation's up),
//! `metersPerUnit` (the caller's scale), `timeCodesPerSecond = framesPerSecond` = the frame
//! rate (one frame is one simulation step, so the rate is `1 / dt`, see
//! [`frames_per_second`]), `startTimeCode`/`endTimeCode` = the first and last frame.
//!
//! With [`StageInfo::volume`], a `UsdVolVolume` prim `/Flame` has two `OpenVDBAsset`
//! children, `temperature` and `vel`, whose `filePath` names frame k's
//! `fields/frame_0000k.vdb` at time code k, and the relationships `field:temperature`,
//! `field:vel` and `field:density`. The relationship name is the name renderers bind a
//! field by (Karma, Storm and the Hydra delegates read `field:NAME`; Blender's importer
//! loads the `.vdb` file the fields name, all of its grids under their own names, and
//! recognises the numbered files as a sequence from the time samples). The run writes no
//! smoke density, so `field:density` also targets the temperature grid: a viewer that
//! shades `density` by default (as usdview's Storm does) shows the hot gas rather than
//! nothing, and a fire shader reads `temperature` (and `vel` for motion blur) directly.
//! The volume prim authors no `extent`: the fields' bounds are in the files.
//!
//! # Design: one small layer a frame, stitched by template value clips
//!
//! A run writes frames one at a time and may be killed or resumed, and a long run has
//! hundreds of thousands of frames. So the stage is not one file holding every time
//! sample (which would have to be rewritten, ever larger, after every frame, and which a
//! killed run would leave half written). Each frame is its own layer,
//! `usd/frame.NNNNN.usda` ([`frame_path`], written once by [`frame_usda`]), holding that
//! frame's values as time samples at its own time code; the top-level `sparks.usda`
//! ([`stage_usda`]) declares the prims, the primvars' interpolation and the metadata, and
//! reaches the frames through *template value clips*:
//!
//! ```text
//! clips = { dictionary default = {
//!     string templateAssetPath = "./usd/frame.#####.usda"
//!     double templateStartTime = 1, templateEndTime = N, templateStride = 1
//!     asset manifestAssetPath = @./usd/manifest.usda@
//!     string primPath = "/Sparks" } }
//! ```
//!
//! The top level is the same few lines whatever the length: the caller rewrites it (under
//! a temporary name, then renamed into place) after each frame with the new end frame, so
//! a killed run leaves a stage that reads every frame written so far, and a resumed run
//! just goes on rewriting it. The manifest ([`manifest_usda`]) declares the attributes the
//! clips provide; USD reads clip values only for those.
//!
//! USD's template clips want the frame number as its own dot-separated field of the file
//! name (`basename.#####.usda`; usd-core rejects `frame_#####.usda`), hence
//! `usd/frame.00001.usda` beside the CSV's and the volumes' `frame_00001`. Five hash marks
//! pad to five digits; frame 100000 and later take six, in USD's expansion and in
//! [`frame_path`] alike.
//!
//! What usd-core does with these clips, checked by `xtask/interop/check_usd.py` on real
//! runs: at time code k the value of every attribute is frame k's, exactly (clip k is
//! active from k until k + 1, and clip times equal stage times, so a frame layer authors
//! its samples at its own frame number); between k and k + 1 frame k's value is held
//! (arrays of different lengths are never interpolated, and a renderer moves points by
//! their velocities instead); before the first frame the first is held, after the last
//! the last. A frame with no sparks authors empty arrays, so it reads as empty rather than
//! as a neighbour's sparks. Every frame layer authors every attribute of the manifest:
//! with `interpolateMissingClipValues` left at its default (false), an attribute a clip
//! lacked would read as having no value at that frame (never a neighbour's), but a frame
//! layer whose *file* is missing drops out of the clip set and its neighbour's values
//! show through, so a caller writes frame k's layer before the stage that ends at k.
//! Asset paths in a frame layer resolve from that layer: `usd/frame.00001.usda` names
//! `@../fields/frame_00001.vdb@`. Clips contribute time samples only, so the prim types,
//! the primvars' `interpolation` and the volume's static attributes are in the top level.
//! Each frame layer is also a complete one-frame stage of its own (`def Points`, its own
//! metadata), which usdview opens alone.
//!
//! # Numbers
//!
//! Floats are written with Rust's shortest round-trip digits ([`push_f32`]): the text of
//! `{}` (the CSV's) for `1e-7 <= |x| < 1e15`, the text of `{:e}` outside (usd-core reads
//! a literal with neither point nor exponent as an integer, and warns when it is beyond
//! `i64`), NaN as `nan`, the infinities as `inf` and `-inf`. usd-core reads a `float` by
//! rounding the text to a double and the double to a float, and for a few floats the
//! shortest text, read that way, lands on the neighbour (`7.038531e-26`, the shortest text
//! of the `f32` of bits `0x15ae43fd`, reads as `0x15ae43fe`); those few get the next
//! shortest text that reads back both ways (`7.0385307e-26`). So usd-core reads every
//! value back bit for bit, as the CSV's text denotes it. The digits come from a
//! shortest-digit conversion in this module (the Ryu method: fixed-point products with
//! precomputed powers of five, ties rounded up as `core::fmt` rounds them), identical to
//! `core::fmt`'s in about a third of the instructions, checked against it for every `f32`; the text
//! goes into one buffer sized up front. The same sparks always give the same bytes.
//!
//! # Opening a run
//!
//! - usdview: `usdview DIR/sparks.usda` (play the time line; one frame a step).
//! - Houdini: in Solaris, a Sublayer or Reference LOP on `DIR/sparks.usda`; in SOPs, a USD
//!   Import SOP (velocities, ids and widths become the point attributes `v`, `id` and
//!   `pscale`, the primvars attributes of their own names). The volume prim loads through the same LOP.
//! - Blender 4.4+: File > Import > Universal Scene Description (`.usda`): the sparks as an
//!   animated point cloud, the flame as a volume object whose `.vdb` sequence follows the
//!   time line.
//!
//! # Example
//!
//! ```
//! use ff_export::usd::{frame_path, frame_usda, manifest_usda, stage_usda, StageInfo};
//! use ff_forces::{NewSpark, SparkSet};
//! use ff_grid::Vector;
//!
//! let mut sparks = SparkSet::new();
//! sparks.push(NewSpark {
//!     id: 7,
//!     position: Vector::new(0.5, 0.25),
//!     velocity: Vector::new(0.0, 1.5),
//!     radius: 0.004,
//!     eta: 1.0,
//! });
//! // Frame 3 of a run of 10 frames a second in which one domain unit is 2 m.
//! let mut info = StageInfo::new(10.0, 2.0);
//! info.end_frame = 3;
//! let frame = frame_usda(&sparks, 3, &info)?; // written to DIR/usd/frame.00003.usda
//! assert_eq!(frame_path(3), "usd/frame.00003.usda");
//! assert!(frame.contains("point3f[] points.timeSamples = {\n        3: [(0.5, 0.25, 0)],"));
//! assert!(frame.contains("vector3f[] velocities.timeSamples = {\n        3: [(0, 1.5, 0)],"));
//! assert!(frame.contains("float[] widths.timeSamples = {\n        3: [0.008],"));
//! let stage = stage_usda(&info)?; // DIR/sparks.usda, rewritten after every frame
//! assert!(stage.contains("string templateAssetPath = \"./usd/frame.#####.usda\""));
//! assert!(stage.contains("endTimeCode = 3\n"));
//! let manifest = manifest_usda(&info)?; // DIR/usd/manifest.usda, once
//! assert!(manifest.contains("float[] primvars:temperature\n"));
//! # Ok::<(), ff_export::usd::UsdError>(())
//! ```
//!
//! The example `crates/ff-export/examples/usd_points.rs` writes a whole run folder from a
//! running simulation.

use std::fmt::Write as _;

use ff_forces::SparkSet;
use ff_grid::Dim;

/// The stage's path in a run folder: the file to open.
pub const STAGE_PATH: &str = "sparks.usda";

/// The clip manifest's path in a run folder.
pub const MANIFEST_PATH: &str = "usd/manifest.usda";

/// The template of the frame layers' paths, as the stage's `templateAssetPath` names them
/// (relative to the stage, with a leading `./`).
pub const FRAME_TEMPLATE: &str = "usd/frame.#####.usda";

/// The path of the sparks prim.
pub const SPARKS_PRIM: &str = "/Sparks";

/// The path of the volume prim.
pub const FLAME_PRIM: &str = "/Flame";

/// The primvars every frame carries, before the named columns. A named column may not
/// take one of these names.
pub const BUILT_IN_PRIMVARS: [&str; 4] = ["temperature", "eta", "age", "kind"];

/// The OpenVDB grids the volume prim names, each an `OpenVDBAsset` child of `/Flame` of
/// the same name, with its `fieldDataType`.
pub const VOLUME_FIELDS: [(&str, &str); 2] = [("temperature", "float"), ("vel", "float3")];

/// Frame `frame`'s layer, relative to the run folder: `usd/frame.00001.usda` for frame 1
/// (five digits, more from frame 100000 on, as USD expands [`FRAME_TEMPLATE`]).
///
/// ```
/// assert_eq!(ff_export::usd::frame_path(42), "usd/frame.00042.usda");
/// assert_eq!(ff_export::usd::frame_path(123456), "usd/frame.123456.usda");
/// ```
#[must_use]
pub fn frame_path(frame: usize) -> String {
    format!("usd/frame.{frame:05}.usda")
}

/// Frame `frame`'s OpenVDB file, relative to the run folder, as the volume prim names it:
/// `fields/frame_00001.vdb` for frame 1.
///
/// ```
/// assert_eq!(ff_export::usd::vdb_path(7), "fields/frame_00007.vdb");
/// ```
#[must_use]
pub fn vdb_path(frame: usize) -> String {
    crate::vdb::frame_path(frame)
}

/// The frame rate of a run whose frame is one step of `dt` seconds: `1 / dt`, with `dt`
/// read as the decimal it is written as (`0.1` gives 10 frames a second, not the
/// `9.99999985...` of `1 / f64::from(0.1f32)`), so a scene's `dt = 0.04` gives 25.
///
/// ```
/// assert_eq!(ff_export::usd::frames_per_second(0.1), 10.0);
/// assert_eq!(ff_export::usd::frames_per_second(0.04), 25.0);
/// ```
#[must_use]
pub fn frames_per_second(dt: f32) -> f64 {
    let decimal: f64 = dt.to_string().parse().unwrap_or(f64::from(dt));
    1.0 / decimal
}

/// What is wrong with a [`StageInfo`] or with the sparks given with it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UsdError {
    /// `frames_per_second` is not a finite number `> 0`.
    #[error("StageInfo.frames_per_second must be finite and > 0, got {0}")]
    FramesPerSecond(f64),
    /// `meters_per_unit` is not a finite number `> 0`.
    #[error("StageInfo.meters_per_unit must be finite and > 0, got {0}")]
    MetersPerUnit(f64),
    /// `end_frame` is before `start_frame`.
    #[error("StageInfo.end_frame ({end}) is before StageInfo.start_frame ({start}): a stage needs one frame")]
    FrameRange {
        /// The first frame.
        start: usize,
        /// The last frame.
        end: usize,
    },
    /// A named column is not a USD property name.
    #[error(
        "StageInfo.columns: {0:?} is not a USD name (ASCII letters, digits and '_', not starting with a digit, \
         ':' between such parts)"
    )]
    ColumnName(String),
    /// A named column takes the name of a built-in primvar.
    #[error("StageInfo.columns: {0:?} is the name of a built-in primvar ({BUILT_IN_PRIMVARS:?})")]
    ReservedColumn(String),
    /// A named column is listed twice.
    #[error("StageInfo.columns: {0:?} is listed twice")]
    DuplicateColumn(String),
    /// The sparks lack a column the stage declares.
    #[error("the sparks have no named column {0:?}, which StageInfo.columns lists")]
    MissingColumn(String),
    /// The sparks have a column the stage does not declare.
    #[error("the sparks' named column {0:?} is not in StageInfo.columns (the manifest would not declare it)")]
    UndeclaredColumn(String),
}

/// What the stage, the manifest and every frame layer of a run agree on.
///
/// ```
/// use ff_export::usd::StageInfo;
///
/// let info = StageInfo::new(10.0, 1.0);
/// assert_eq!((info.start_frame, info.end_frame), (1, 1));
/// assert!(info.validate().is_ok());
/// let bad = StageInfo { frames_per_second: 0.0, ..info };
/// assert!(bad.validate().unwrap_err().to_string().contains("frames_per_second"));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct StageInfo {
    /// Frames (time codes) per second: `1 / dt`, one frame being one step. Finite, `> 0`.
    pub frames_per_second: f64,
    /// The first frame (usually 1).
    pub start_frame: usize,
    /// The last frame written so far, `>= start_frame`.
    pub end_frame: usize,
    /// Metres per domain unit, the stage's `metersPerUnit`. Finite, `> 0`.
    pub meters_per_unit: f64,
    /// The sparks' named columns ([`SparkSet::column_names`]), each a `float` primvar of
    /// the same name, in this order. USD names: ASCII letters, digits, `_` (not first a
    /// digit), optionally `:`-namespaced; none of [`BUILT_IN_PRIMVARS`].
    pub columns: Vec<String>,
    /// Whether the run writes OpenVDB volumes (`fields/frame_NNNNN.vdb`, grids
    /// `temperature` and `vel`): adds the `/Flame` volume prim.
    pub volume: bool,
}

impl StageInfo {
    /// A stage of `frames_per_second` and `meters_per_unit`, of frame 1 alone, without
    /// named columns or volume.
    #[must_use]
    pub fn new(frames_per_second: f64, meters_per_unit: f64) -> Self {
        Self {
            frames_per_second,
            start_frame: 1,
            end_frame: 1,
            meters_per_unit,
            columns: Vec::new(),
            volume: false,
        }
    }

    /// The same, declaring the named columns of `sparks`.
    ///
    /// ```
    /// use ff_export::usd::StageInfo;
    /// use ff_forces::SparkSet;
    ///
    /// let mut sparks: SparkSet = SparkSet::new();
    /// sparks.add_column("ember_temperature", 0.0);
    /// assert_eq!(StageInfo::new(10.0, 1.0).with_columns_of(&sparks).columns, ["ember_temperature"]);
    /// ```
    #[must_use]
    pub fn with_columns_of<D: Dim>(mut self, sparks: &SparkSet<D>) -> Self {
        self.columns = sparks.column_names().map(str::to_owned).collect();
        self
    }

    /// Checks every field (the first problem found).
    ///
    /// # Errors
    ///
    /// A [`UsdError`] naming the field and the problem.
    pub fn validate(&self) -> Result<(), UsdError> {
        let positive = |x: f64| x.is_finite() && x > 0.0;
        if !positive(self.frames_per_second) {
            return Err(UsdError::FramesPerSecond(self.frames_per_second));
        }
        if !positive(self.meters_per_unit) {
            return Err(UsdError::MetersPerUnit(self.meters_per_unit));
        }
        if self.end_frame < self.start_frame {
            return Err(UsdError::FrameRange { start: self.start_frame, end: self.end_frame });
        }
        for (i, name) in self.columns.iter().enumerate() {
            if !is_usd_name(name) {
                return Err(UsdError::ColumnName(name.clone()));
            }
            if BUILT_IN_PRIMVARS.contains(&name.as_str()) {
                return Err(UsdError::ReservedColumn(name.clone()));
            }
            if self.columns[..i].contains(name) {
                return Err(UsdError::DuplicateColumn(name.clone()));
            }
        }
        Ok(())
    }
}

/// Whether `name` is a USD property name: identifiers (`[A-Za-z_][A-Za-z0-9_]*`) joined
/// by `:`.
fn is_usd_name(name: &str) -> bool {
    name.split(':').all(|part| {
        let mut bytes = part.bytes();
        bytes.next().is_some_and(|b| b.is_ascii_alphabetic() || b == b'_')
            && bytes.all(|b| b.is_ascii_alphanumeric() || b == b'_')
    })
}

/// A finite `f64` as `.usda` text: `{}` (shortest, no exponent) for `1e-7 <= |x| < 1e15`
/// and zero, `{:e}` outside, so that no literal reads as an integer beyond `i64`.
struct Double(f64);

impl std::fmt::Display for Double {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let x = self.0;
        if x == 0.0 || (1e-7..1e15).contains(&x.abs()) { write!(f, "{x}") } else { write!(f, "{x:e}") }
    }
}

/// The `#usda 1.0` line and the layer metadata of a layer of time codes `start..=end`.
fn layer_header(out: &mut String, info: &StageInfo, start: usize, end: usize, doc: &str) {
    let fps = Double(info.frames_per_second);
    let _ = write!(
        out,
        "#usda 1.0\n(\n    defaultPrim = \"Sparks\"\n    doc = \"{doc}\"\n    endTimeCode = {end}\n    \
         framesPerSecond = {fps}\n    metersPerUnit = {}\n    startTimeCode = {start}\n    \
         timeCodesPerSecond = {fps}\n    upAxis = \"Y\"\n)\n\n",
        Double(info.meters_per_unit)
    );
}

/// A clip set over the frame layers for the prim at `prim_path` (the prim's metadata).
fn clips(out: &mut String, info: &StageInfo, prim_path: &str) {
    let _ = write!(
        out,
        " (\n    clips = {{\n        dictionary default = {{\n            \
         asset manifestAssetPath = @./{MANIFEST_PATH}@\n            string primPath = \"{prim_path}\"\n            \
         string templateAssetPath = \"./{FRAME_TEMPLATE}\"\n            \
         double templateEndTime = {}\n            double templateStartTime = {}\n            \
         double templateStride = 1\n        }}\n    }}\n)\n",
        info.end_frame, info.start_frame
    );
}

/// A vertex primvar's declaration with its `interpolation`, no value.
fn primvar_declaration(out: &mut String, type_name: &str, name: &str) {
    let _ = write!(out, "    {type_name}[] primvars:{name} (\n        interpolation = \"vertex\"\n    )\n");
}

/// The primvars of a frame, `(USD type, name)`, in the order every layer writes them.
fn primvars(info: &StageInfo) -> impl Iterator<Item = (&'static str, &str)> {
    [("float", "temperature"), ("float", "eta"), ("float", "age"), ("int", "kind")]
        .into_iter()
        .chain(info.columns.iter().map(|c| ("float", c.as_str())))
}

/// The top-level stage, `DIR/sparks.usda`: the metadata, the `/Sparks` points prim (and
/// the `/Flame` volume prim with [`StageInfo::volume`]) with their static attributes, and
/// the template clip sets that read frames `start_frame..=end_frame` from
/// [`FRAME_TEMPLATE`]. Its length does not depend on the number of frames; the caller
/// rewrites it after every frame with the new `end_frame`.
///
/// # Errors
///
/// [`StageInfo::validate`]'s.
pub fn stage_usda(info: &StageInfo) -> Result<String, UsdError> {
    info.validate()?;
    let mut out = String::with_capacity(2048);
    layer_header(
        &mut out,
        info,
        info.start_frame,
        info.end_frame,
        "fireflake sparks: frame k at time code k, each frame a layer usd/frame.#####.usda read through value clips",
    );
    out.push_str("def Points \"Sparks\"");
    clips(&mut out, info, SPARKS_PRIM);
    out.push_str("{\n");
    for (type_name, name) in primvars(info) {
        primvar_declaration(&mut out, type_name, name);
    }
    out.push_str("    float[] widths (\n        interpolation = \"vertex\"\n    )\n}\n");
    if info.volume {
        out.push_str("\ndef Volume \"Flame\"");
        clips(&mut out, info, FLAME_PRIM);
        volume_body(&mut out, None);
    }
    Ok(out)
}

/// The body of the `/Flame` volume prim, `{ ... }`: the field relationships and the
/// `OpenVDBAsset` children with their static attributes, and with `frame` the file path
/// of that frame's volumes (relative to a frame layer in `usd/`).
fn volume_body(out: &mut String, frame: Option<usize>) {
    out.push_str("{\n    custom rel field:density = </Flame/temperature>\n");
    for (name, _) in VOLUME_FIELDS {
        let _ = writeln!(out, "    custom rel field:{name} = </Flame/{name}>");
    }
    for (name, data_type) in VOLUME_FIELDS {
        let _ = write!(
            out,
            "\n    def OpenVDBAsset \"{name}\"\n    {{\n        token fieldDataType = \"{data_type}\"\n        \
             token fieldName = \"{name}\"\n"
        );
        if data_type == "float3" {
            out.push_str("        token vectorDataRoleHint = \"Vector\"\n");
        }
        if let Some(k) = frame {
            let _ = write!(
                out,
                "        asset filePath.timeSamples = {{\n            {k}: @../{}@,\n        }}\n",
                vdb_path(k)
            );
        }
        out.push_str("    }\n");
    }
    out.push_str("}\n");
}

/// The clip manifest, `DIR/usd/manifest.usda`: every attribute the frame layers provide,
/// declared with its type and no value. Written once per run (it depends on the columns
/// and [`StageInfo::volume`], not on the frames).
///
/// # Errors
///
/// [`StageInfo::validate`]'s.
pub fn manifest_usda(info: &StageInfo) -> Result<String, UsdError> {
    info.validate()?;
    let mut out = String::with_capacity(1024);
    out.push_str(
        "#usda 1.0\n(\n    doc = \"fireflake: the attributes the value clips usd/frame.#####.usda provide\"\n)\n\n\
         over \"Sparks\"\n{\n    float3[] extent\n    int64[] ids\n    point3f[] points\n",
    );
    for (type_name, name) in primvars(info) {
        let _ = writeln!(out, "    {type_name}[] primvars:{name}");
    }
    out.push_str("    vector3f[] velocities\n    float[] widths\n}\n");
    if info.volume {
        out.push_str("\nover \"Flame\"\n{\n");
        for (i, (name, _)) in VOLUME_FIELDS.iter().enumerate() {
            let sep = if i == 0 { "" } else { "\n" };
            let _ = write!(out, "{sep}    over \"{name}\"\n    {{\n        asset filePath\n    }}\n");
        }
        out.push_str("}\n");
    }
    Ok(out)
}

/// Frame `frame`'s layer, `DIR/usd/frame.NNNNN.usda` ([`frame_path`]): the sparks as time
/// samples at time code `frame`, every attribute of the manifest (empty arrays when there
/// are no sparks), and with [`StageInfo::volume`] the file paths of the frame's volumes
/// (`@../fields/frame_NNNNN.vdb@`, relative to this layer). The layer is also a one-frame
/// stage of its own. One buffer, sized up front; no allocation per spark.
///
/// # Errors
///
/// [`StageInfo::validate`]'s, [`UsdError::MissingColumn`] when the sparks lack a column
/// of `info.columns`, [`UsdError::UndeclaredColumn`] when they have one it does not list.
pub fn frame_usda<D: Dim>(sparks: &SparkSet<D>, frame: usize, info: &StageInfo) -> Result<String, UsdError> {
    info.validate()?;
    let mut columns = Vec::with_capacity(info.columns.len());
    for name in &info.columns {
        columns.push(sparks.column(name).ok_or_else(|| UsdError::MissingColumn(name.clone()))?);
    }
    if let Some(extra) = sparks.column_names().find(|c| !info.columns.iter().any(|d| d == c)) {
        return Err(UsdError::UndeclaredColumn(extra.to_owned()));
    }

    let n = sparks.len();
    let mut head = String::with_capacity(1024);
    layer_header(
        &mut head,
        info,
        frame,
        frame,
        "fireflake sparks: one frame, a value clip of ../sparks.usda",
    );
    // Per spark: two vectors of up to ~45 bytes, the id, five floats, the kind; a float's
    // text rarely passes 12 bytes.
    let mut out =
        Text::with_capacity(head.len() + 2048 + n * (2 * 45 + 22 + 5 * 14 + 3 + 14 * columns.len()));
    out.s(&head);
    out.s("def Points \"Sparks\"\n{\n");

    let p = sparks.positions();
    out.sample_open("point3f[] points", frame);
    out.vectors(p);
    out.sample_close();

    out.sample_open("vector3f[] velocities", frame);
    out.vectors(sparks.velocities());
    out.sample_close();

    out.sample_open("int64[] ids", frame);
    for (i, &id) in sparks.ids().iter().enumerate() {
        out.sep(i);
        out.u64(id.min(i64::MAX as u64));
    }
    out.sample_close();

    out.s("    float[] widths (\n        interpolation = \"vertex\"\n    )\n");
    out.sample_open("float[] widths", frame);
    for (i, &r) in sparks.radii().iter().enumerate() {
        out.sep(i);
        out.f32(2.0 * r);
    }
    out.sample_close();

    out.sample_open("float3[] extent", frame);
    let [lo, hi] = extent(p, sparks.radii());
    out.s("(");
    out.vector(lo);
    out.s("), (");
    out.vector(hi);
    out.s(")");
    out.sample_close();

    let built_in = [sparks.temperatures(), sparks.etas(), sparks.ages()];
    for (k, (type_name, name)) in primvars(info).enumerate() {
        out.s("    ");
        out.s(type_name);
        out.s("[] primvars:");
        out.s(name);
        out.s(" (\n        interpolation = \"vertex\"\n    )\n    ");
        out.s(type_name);
        out.s("[] primvars:");
        out.s(name);
        out.s(".timeSamples = {\n        ");
        out.u64(frame as u64);
        out.s(": [");
        if k == 3 {
            for (i, &kind) in sparks.kinds().iter().enumerate() {
                out.sep(i);
                out.byte(b'0' + kind as u8);
            }
        } else {
            let values = if k < 3 { built_in[k] } else { columns[k - 4] };
            for (i, &x) in values.iter().enumerate() {
                out.sep(i);
                out.f32(x);
            }
        }
        out.sample_close();
    }
    out.s("}\n");

    if info.volume {
        let mut volume = String::from("\ndef Volume \"Flame\"\n");
        volume_body(&mut volume, Some(frame));
        out.s(&volume);
    }
    Ok(out.into_string())
}

/// The box of the spheres of `radii` at `positions` (non-finite ones left out), as
/// `[min, max]`; for no (finite) sparks the empty box USD computes for no points,
/// `[(f32::MAX, ..), (-f32::MAX, ..)]`.
fn extent<D: Dim>(positions: &[D], radii: &[f32]) -> [[f32; 3]; 2] {
    let (mut lo, mut hi) = ([f32::MAX; 3], [-f32::MAX; 3]);
    for (p, &r) in positions.iter().zip(radii) {
        let p = p.to_vec3().to_array();
        let (a, b) = (p.map(|x| x - r), p.map(|x| x + r));
        if a.iter().chain(&b).all(|x| x.is_finite()) {
            for k in 0..3 {
                lo[k] = lo[k].min(a[k]);
                hi[k] = hi[k].max(b[k]);
            }
        }
    }
    [lo, hi]
}

/// The text of a layer being written (ASCII only): a zeroed buffer written by index, `len`
/// bytes of it used so far, so that a write is a bounds check and a copy.
struct Text {
    buf: Vec<u8>,
    len: usize,
}

impl Text {
    fn with_capacity(n: usize) -> Self {
        Self { buf: vec![0; n], len: 0 }
    }

    /// Makes room for `n` more bytes.
    #[inline]
    fn room(&mut self, n: usize) {
        if self.len + n > self.buf.len() {
            self.buf.resize((2 * self.buf.len()).max(self.len + n), 0);
        }
    }

    #[inline]
    fn s(&mut self, s: &str) {
        self.room(s.len());
        self.buf[self.len..self.len + s.len()].copy_from_slice(s.as_bytes());
        self.len += s.len();
    }

    #[inline]
    fn byte(&mut self, b: u8) {
        self.room(1);
        self.buf[self.len] = b;
        self.len += 1;
    }

    #[inline]
    fn f32(&mut self, x: f32) {
        self.room(shortest::MAX_LEN);
        let at = self.len;
        let room: &mut [u8; shortest::MAX_LEN] =
            (&mut self.buf[at..at + shortest::MAX_LEN]).try_into().expect("MAX_LEN bytes");
        self.len += shortest::write(x, room);
    }

    fn u64(&mut self, v: u64) {
        let mut digits = [0u8; 20];
        let mut at = digits.len();
        let mut v = v;
        loop {
            at -= 1;
            digits[at] = b'0' + (v % 10) as u8;
            v /= 10;
            if v == 0 {
                break;
            }
        }
        self.room(20);
        let n = digits.len() - at;
        self.buf[self.len..self.len + n].copy_from_slice(&digits[at..]);
        self.len += n;
    }

    fn into_string(mut self) -> String {
        self.buf.truncate(self.len);
        String::from_utf8(self.buf).expect("the writer writes ASCII only")
    }

    /// `", "` before every element but the first.
    #[inline]
    fn sep(&mut self, i: usize) {
        if i > 0 {
            self.s(", ");
        }
    }

    /// `x, y, z` (z = 0 for a 2D vector).
    fn vector(&mut self, v: [f32; 3]) {
        self.f32(v[0]);
        self.s(", ");
        self.f32(v[1]);
        self.s(", ");
        self.f32(v[2]);
    }

    /// `(x, y, z), ...` of the vectors (z = 0 in 2D).
    fn vectors<D: Dim>(&mut self, vs: &[D]) {
        for (i, v) in vs.iter().enumerate() {
            self.sep(i);
            self.s("(");
            self.vector(v.to_vec3().to_array());
            self.s(")");
        }
    }

    /// `    DECLARATION.timeSamples = {\n        FRAME: [`.
    fn sample_open(&mut self, declaration: &str, frame: usize) {
        self.s("    ");
        self.s(declaration);
        self.s(".timeSamples = {\n        ");
        self.u64(frame as u64);
        self.s(": [");
    }

    fn sample_close(&mut self) {
        self.s("],\n    }\n");
    }
}

/// Appends the `.usda` text of `x`: Rust's shortest text that reads back as `x`, laid
/// out as `{}` lays it out for `1e-7 <= |x| < 1e15` and zero (the CSV's text), as `{:e}`
/// does outside that range (usd-core reads a literal without a point or an exponent as an
/// integer, and warns beyond `i64`'s range), and NaN as `nan` (`inf`, `-inf` as both
/// write them). The text reads back as `x` bit for bit (`-0` included) both in a reader
/// that rounds it straight to an `f32` and in one that rounds it to an `f64` first, as
/// usd-core does: for the few floats whose shortest text a double reader misreads, the
/// shortest longer text that both read right.
///
/// ```
/// let mut s = String::new();
/// for x in [0.1f32, -2.0, 1.0e-7, 3.0e-8, f32::MAX, f32::NAN, f32::NEG_INFINITY] {
///     ff_export::usd::push_f32(&mut s, x);
///     s.push(' ');
/// }
/// assert_eq!(s, "0.1 -2 0.0000001 3e-8 3.4028235e38 nan -inf ");
/// // Shortest: 7.038531e-26, which reads through an f64 as the next float up.
/// s.clear();
/// ff_export::usd::push_f32(&mut s, f32::from_bits(0x15ae_43fd));
/// assert_eq!(s, "7.0385307e-26");
/// ```
pub fn push_f32(out: &mut String, x: f32) {
    let mut buf = [0u8; shortest::MAX_LEN];
    let len = shortest::write(x, &mut buf);
    out.push_str(std::str::from_utf8(&buf[..len]).expect("ASCII"));
}

/// The shortest decimal digits of an `f32` that read back as it (Ulf Adams, "Ryu: fast
/// float-to-string conversion", PLDI 2018), laid out as Rust's `{}` lays them out.
mod shortest {
    /// Room for the longest text: a sign, `0.`, 6 zeros and 9 digits (18 bytes); a sign,
    /// 9 digits, a point, `e-45` (15); a sign and 15 digits (16).
    pub(super) const MAX_LEN: usize = 24;

    const POW5_INV_BITCOUNT: i32 = 59;
    const POW5_BITCOUNT: i32 = 61;

    /// `ceil(log2(5^e))` for `e >= 1` (and 1 for `e = 0`).
    const fn pow5bits(e: i32) -> i32 {
        ((e as u32 * 1_217_359) >> 19) as i32 + 1
    }

    /// `floor(log10(2^e))`.
    const fn log10_pow2(e: i32) -> u32 {
        (e as u32 * 78_913) >> 18
    }

    /// `floor(log10(5^e))`.
    const fn log10_pow5(e: i32) -> u32 {
        (e as u32 * 732_923) >> 20
    }

    /// `floor(2^(pow5bits(i) - 1 + 59) / 5^i) + 1`: 5^-i, scaled into 59 bits.
    const POW5_INV_SPLIT: [u64; 31] = {
        let mut t = [0u64; 31];
        let (mut i, mut p) = (0, 1u128);
        while i < t.len() {
            let s = pow5bits(i as i32) - 1 + POW5_INV_BITCOUNT;
            // 2^128 / 5^i, for i >= 1, is (2^128 - 1) / 5^i (5^i does not divide 2^128).
            let q = if s >= 128 { u128::MAX / p } else { (1u128 << s) / p };
            t[i] = (q + 1) as u64;
            p *= 5;
            i += 1;
        }
        t
    };

    /// `5^i` scaled to 61 bits: `floor(5^i / 2^(pow5bits(i) - 61))`.
    const POW5_SPLIT: [u64; 48] = {
        let mut t = [0u64; 48];
        let (mut i, mut p) = (0, 1u128);
        while i < t.len() {
            let bits = pow5bits(i as i32);
            t[i] =
                if bits > POW5_BITCOUNT { p >> (bits - POW5_BITCOUNT) } else { p << (POW5_BITCOUNT - bits) }
                    as u64;
            p *= 5;
            i += 1;
        }
        t
    };

    /// `floor(m * factor / 2^shift)`, `32 < shift < 96`, in two 32 x 32-bit halves (`m`
    /// has at most 26 bits and `factor` 61, so the sum does not overflow).
    fn mul_shift(m: u32, factor: u64, shift: i32) -> u32 {
        let low = u64::from(m) * (factor & 0xffff_ffff);
        let high = u64::from(m) * (factor >> 32);
        (((low >> 32) + high) >> (shift - 32)) as u32
    }

    fn pow5_factor(mut v: u32) -> u32 {
        let mut count = 0;
        while v.is_multiple_of(5) {
            v /= 5;
            count += 1;
        }
        count
    }

    fn multiple_of_power_of_5(v: u32, p: u32) -> bool {
        pow5_factor(v) >= p
    }

    /// The shortest `(digits, exponent)` with `digits * 10^exponent` in the rounding
    /// interval of the finite, non-zero float of `mantissa` and biased `exponent` bits,
    /// the closest to it among those; no trailing zeros in `digits`.
    fn decimal(mantissa: u32, exponent: u32) -> (u32, i32) {
        let (e2, m2) = if exponent == 0 {
            (1 - 127 - 23 - 2, mantissa)
        } else {
            (exponent as i32 - 127 - 23 - 2, (1 << 23) | mantissa)
        };
        let accept_bounds = m2 & 1 == 0;
        let mv = 4 * m2;
        let mp = 4 * m2 + 2;
        let mm_shift = u32::from(mantissa != 0 || exponent <= 1);
        let mm = 4 * m2 - 1 - mm_shift;

        let (mut vr, mut vp, mut vm, e10);
        let mut vm_trailing_zeros = false;
        let mut last_removed = 0u32;
        if e2 >= 0 {
            let q = log10_pow2(e2);
            e10 = q as i32;
            let k = POW5_INV_BITCOUNT + pow5bits(q as i32) - 1;
            let i = -e2 + q as i32 + k;
            let f = POW5_INV_SPLIT[q as usize];
            (vr, vp, vm) = (mul_shift(mv, f, i), mul_shift(mp, f, i), mul_shift(mm, f, i));
            if q != 0 && (vp - 1) / 10 <= vm / 10 {
                // The last digit removed is needed for rounding (below, the loop removes
                // at most one digit less than `q`).
                let l = POW5_INV_BITCOUNT + pow5bits(q as i32 - 1) - 1;
                last_removed = mul_shift(mv, POW5_INV_SPLIT[q as usize - 1], -e2 + q as i32 - 1 + l) % 10;
            }
            // Only one of mp, mv and mm can be a multiple of 5, if any. (Whether vr is
            // exact matters only for rounding a tie to even, and a tie rounds up here.)
            if q <= 9 && mv % 5 != 0 {
                if accept_bounds {
                    vm_trailing_zeros = multiple_of_power_of_5(mm, q);
                } else {
                    vp -= u32::from(multiple_of_power_of_5(mp, q));
                }
            }
        } else {
            let q = log10_pow5(-e2);
            e10 = q as i32 + e2;
            let i = -e2 - q as i32;
            let k = pow5bits(i) - POW5_BITCOUNT;
            let j = q as i32 - k;
            let f = POW5_SPLIT[i as usize];
            (vr, vp, vm) = (mul_shift(mv, f, j), mul_shift(mp, f, j), mul_shift(mm, f, j));
            if q != 0 && (vp - 1) / 10 <= vm / 10 {
                let j = q as i32 - 1 - (pow5bits(i + 1) - POW5_BITCOUNT);
                last_removed = mul_shift(mv, POW5_SPLIT[i as usize + 1], j) % 10;
            }
            if q <= 1 {
                if accept_bounds {
                    vm_trailing_zeros = mm_shift == 1;
                } else {
                    vp -= 1;
                }
            }
        }

        let mut removed = 0;
        let output = if vm_trailing_zeros {
            // The rare case of a lower bound that is itself a short decimal, and included.
            while vp / 10 > vm / 10 {
                vm_trailing_zeros &= vm % 10 == 0;
                last_removed = vr % 10;
                (vr, vp, vm) = (vr / 10, vp / 10, vm / 10);
                removed += 1;
            }
            if vm_trailing_zeros {
                while vm % 10 == 0 {
                    last_removed = vr % 10;
                    (vr, vp, vm) = (vr / 10, vp / 10, vm / 10);
                    removed += 1;
                }
            }
            // Exactly halfway (`last_removed == 5`, nothing after it) rounds up, as
            // `core::fmt` does (the paper rounds such ties to even).
            vr + u32::from((vr == vm && (!accept_bounds || !vm_trailing_zeros)) || last_removed >= 5)
        } else {
            // Two digits at a time first (most floats lose two or more here).
            if vp / 100 > vm / 100 {
                last_removed = vr % 100 / 10;
                (vr, vp, vm) = (vr / 100, vp / 100, vm / 100);
                removed += 2;
            }
            while vp / 10 > vm / 10 {
                last_removed = vr % 10;
                (vr, vp, vm) = (vr / 10, vp / 10, vm / 10);
                removed += 1;
            }
            vr + u32::from(vr == vm || last_removed >= 5)
        };
        let (mut output, mut exp) = (output, e10 + removed);
        while output % 10 == 0 {
            output /= 10;
            exp += 1;
        }
        (output, exp)
    }

    /// `10^0` to `10^22`, each exactly an `f64`.
    const POW10_F64: [f64; 23] = [
        1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17,
        1e18, 1e19, 1e20, 1e21, 1e22,
    ];

    /// A small text buffer on the stack.
    struct Stack {
        buf: [u8; 48],
        len: usize,
    }

    impl std::fmt::Write for Stack {
        fn write_str(&mut self, s: &str) -> std::fmt::Result {
            let end = self.len + s.len();
            self.buf.get_mut(self.len..end).ok_or(std::fmt::Error)?.copy_from_slice(s.as_bytes());
            self.len = end;
            Ok(())
        }
    }

    impl Stack {
        fn new() -> Self {
            Self { buf: [0; 48], len: 0 }
        }

        fn as_str(&self) -> &str {
            std::str::from_utf8(&self.buf[..self.len]).unwrap_or("")
        }
    }

    /// Whether `digits * 10^exp`, rounded to the nearest `f64` and that to the nearest
    /// `f32` (as usd-core, Python's `float` then numpy's `float32` and many other readers
    /// read a `float`), is `x` (positive, finite). The shortest decimal of an `f32` lies
    /// inside its rounding interval, but a few lie within half an `f64` step of the
    /// interval's edge, and rounding them to an `f64` first lands on the edge, which then
    /// rounds to the even neighbour: `7.038531e-26` is the shortest text of the `f32` of
    /// bits `0x15ae43fd` and reads, through an `f64`, as `0x15ae43fe`.
    pub(super) fn reads_back_through_f64(x: f32, digits: u32, exp: i32) -> bool {
        let d = match exp {
            // Clinger's fast path: both operands exact, one correctly rounded operation.
            0..=22 => f64::from(digits) * POW10_F64[exp as usize],
            -22..=-1 => f64::from(digits) / POW10_F64[exp.unsigned_abs() as usize],
            _ => {
                let mut text = Stack::new();
                let _ = std::fmt::Write::write_fmt(&mut text, format_args!("{digits}e{exp}"));
                text.as_str().parse::<f64>().unwrap_or(f64::NAN)
            }
        };
        d as f32 == x
    }

    /// The shortest correctly rounded decimal of `x` (positive, finite) longer than its
    /// shortest one that reads back as `x` both directly and through an `f64`: at nine
    /// significant digits the decimal is always well inside the interval (an `f32` step is
    /// at least `2^-24` of the value, a nine-digit rounding moves it at most `5e-9` of
    /// it). Rare, and only then `core::fmt` (into a buffer on the stack) does the rounding.
    fn longer(x: f32) -> (u32, i32) {
        let mut best = (0, 0);
        for precision in 1..=8 {
            let mut text = Stack::new();
            let _ = std::fmt::Write::write_fmt(&mut text, format_args!("{x:.precision$e}"));
            let t = text.as_str();
            let Some((mantissa, e)) = t.split_once('e') else { continue };
            let digits: u32 =
                mantissa.bytes().filter(u8::is_ascii_digit).fold(0, |a, b| 10 * a + u32::from(b - b'0'));
            let exp = e.parse::<i32>().unwrap_or(0) - precision as i32;
            best = (digits, exp);
            if t.parse::<f32>().is_ok_and(|y| y == x) && reads_back_through_f64(x, digits, exp) {
                break;
            }
        }
        let (mut digits, mut exp) = best;
        while digits % 10 == 0 && digits != 0 {
            digits /= 10;
            exp += 1;
        }
        (digits, exp)
    }

    const POW10: [u32; 10] =
        [1, 10, 100, 1_000, 10_000, 100_000, 1_000_000, 10_000_000, 100_000_000, 1_000_000_000];

    /// The number of decimal digits of `v`, `1 <= v < 10^9` (an `f32` has at most nine
    /// significant digits).
    fn digit_count(v: u32) -> usize {
        v.checked_ilog10().unwrap_or(0) as usize + 1
    }

    /// The eight ASCII digits of `v < 10^8` (leading zeros included), the first in the
    /// lowest byte: four-digit halves in 32-bit lanes, split into two-digit quarters in
    /// 16-bit lanes, split into digits in bytes (`n * 10486 >> 20 = n / 100` for
    /// `n < 10^4`, `n * 103 >> 10 = n / 10` for `n < 100`).
    fn eight_digits(v: u32) -> u64 {
        let v = u64::from(v);
        let x = (v / 10_000) | ((v % 10_000) << 32);
        let hundreds = ((x * 10_486) >> 20) & 0x0000_007f_0000_007f;
        let y = hundreds | ((x - 100 * hundreds) << 16);
        let tens = ((y * 103) >> 10) & 0x000f_000f_000f_000f;
        let z = tens | ((y - 10 * tens) << 8);
        z | 0x3030_3030_3030_3030
    }

    /// Writes the `len` digits of `v` (`1 <= len <= 9`, `v < 10^len`, leading zeros as
    /// needed) at `buf[at..]`, and ASCII zeros after them up to `at + 8` (`at + 9 <=
    /// MAX_LEN`).
    fn put_digits(buf: &mut [u8; MAX_LEN], mut at: usize, mut v: u32, mut len: usize) {
        if len == 9 {
            buf[at] = b'0' + (v / 100_000_000) as u8;
            (at, v, len) = (at + 1, v % 100_000_000, 8);
        }
        // The digits to the low bytes, ASCII zeros after them.
        let digits = (eight_digits(v) >> (8 * (8 - len))) | 0x3030_3030_3030_3030;
        buf[at..at + 8].copy_from_slice(&digits.to_le_bytes());
    }

    /// Writes the text of `x` into `buf`, returning its length.
    pub(super) fn write(x: f32, buf: &mut [u8; MAX_LEN]) -> usize {
        let bits = x.to_bits();
        let (negative, exponent, mantissa) = (bits >> 31 != 0, (bits >> 23) & 0xff, bits & 0x7f_ffff);
        if exponent == 0xff {
            let s: &[u8] = match (mantissa != 0, negative) {
                (true, _) => b"nan",
                (false, false) => b"inf",
                (false, true) => b"-inf",
            };
            buf[..s.len()].copy_from_slice(s);
            return s.len();
        }
        buf[0] = b'-';
        let at = usize::from(negative);
        if exponent == 0 && mantissa == 0 {
            buf[at] = b'0';
            return at + 1;
        }
        let (digits, exp) = decimal(mantissa, exponent);
        let magnitude = f32::from_bits(bits & 0x7fff_ffff);
        let (digits, exp) =
            if reads_back_through_f64(magnitude, digits, exp) { (digits, exp) } else { longer(magnitude) };
        let len = digit_count(digits);
        // The decimal point sits `point` digits after the first digit: x is in
        // [10^(point - 1), 10^point).
        let point = len as i32 + exp;
        if !(-6..=15).contains(&point) {
            // |x| < 1e-7 or >= 1e15: `{:e}`'s layout, `d.ddde-N`.
            let rest = len - 1;
            buf[at] = b'0' + (digits / POW10[rest]) as u8;
            let mut at = at + 1;
            if rest > 0 {
                buf[at] = b'.';
                put_digits(buf, at + 1, digits % POW10[rest], rest);
                at += 1 + rest;
            }
            buf[at] = b'e';
            at += 1;
            let e = point - 1;
            if e < 0 {
                buf[at] = b'-';
                at += 1;
            }
            let e = e.unsigned_abs();
            if e >= 10 {
                buf[at] = b'0' + (e / 10) as u8;
                at += 1;
            }
            buf[at] = b'0' + (e % 10) as u8;
            at + 1
        } else if point <= 0 {
            // 0.000ddd: "0." and up to six zeros, then the digits over the zeros' tail.
            buf[at..at + 8].copy_from_slice(b"0.000000");
            let at = at + 2 + point.unsigned_abs() as usize;
            put_digits(buf, at, digits, len);
            at + len
        } else if (point as usize) < len {
            // ddd.ddd
            let (p, frac) = (point as usize, len - point as usize);
            put_digits(buf, at, digits / POW10[frac], p);
            buf[at + p] = b'.';
            put_digits(buf, at + p + 1, digits % POW10[frac], frac);
            at + len + 1
        } else {
            // ddd000: fifteen zeros, then the digits over their head.
            buf[at..at + 15].copy_from_slice(b"000000000000000");
            put_digits(buf, at, digits, len);
            at + point as usize
        }
    }
}

#[cfg(test)]
mod tests {
    use super::shortest;

    fn text(x: f32) -> String {
        let mut buf = [0u8; shortest::MAX_LEN];
        let len = shortest::write(x, &mut buf);
        String::from_utf8(buf[..len].to_vec()).unwrap()
    }

    /// Rust's text: `{}` for 1e-7 <= |x| < 1e15 and zero, `{:e}` outside.
    fn std_text(x: f32) -> String {
        if x == 0.0 || x.is_infinite() || (1e-7..1e15).contains(&x.abs()) {
            format!("{x}")
        } else {
            format!("{x:e}")
        }
    }

    fn through_f64(t: &str) -> Option<u32> {
        t.parse::<f64>().ok().map(|d| (d as f32).to_bits())
    }

    /// Checks the text of `x`: it reads back as `x` directly and through an `f64`, and it
    /// is Rust's text unless Rust's does not read back through an `f64` (then it has
    /// more digits). Returns whether it differs from Rust's.
    fn check(x: f32) -> bool {
        let t = text(x);
        if x.is_nan() {
            assert_eq!(t, "nan");
            return false;
        }
        let bits = x.to_bits();
        assert_eq!(t.parse::<f32>().map(f32::to_bits), Ok(bits), "{bits:#010x}: {t}");
        assert_eq!(through_f64(&t), Some(bits), "{bits:#010x}: {t}");
        let rust = std_text(x);
        if t == rust {
            return false;
        }
        assert_ne!(through_f64(&rust), Some(bits), "{bits:#010x}: {t} where Rust's {rust} would do");
        let digits = |t: &str| t.split('e').next().unwrap().bytes().filter(u8::is_ascii_digit).count();
        assert!(digits(&t) > digits(rust.trim_start_matches(['-', '0', '.'])), "{bits:#010x}: {t} vs {rust}");
        true
    }

    #[test]
    fn edge_cases_are_written_as_rust_writes_them() {
        let cases = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            0.3,
            1.0 / 3.0,
            100.0,
            123_456_790.0,
            1.0e7,
            1.0e-7,
            9.999999e-8,
            1.0e15,
            999_999_900_000_000.0,
            f32::MIN_POSITIVE,
            f32::from_bits(1),
            f32::from_bits(0x007f_ffff),
            f32::MAX,
            -f32::MAX,
            f32::EPSILON,
            16_777_216.0,
            16_777_217.0,
            2.0f32.powi(-126) * 3.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        for x in cases {
            assert!(!check(x), "{:#010x}", x.to_bits());
            assert_eq!(text(x), std_text(x));
        }
        assert_eq!(text(f32::NAN), "nan");
        assert_eq!(text(-f32::NAN), "nan");
        assert_eq!(text(1.0e-7), "0.0000001");
        assert_eq!(text(3.0e-8), "3e-8");
        assert_eq!(text(f32::MAX), "3.4028235e38");
        assert_eq!(text(-0.0), "-0");
    }

    /// The shortest text of the `f32` of bits `0x15ae43fd` is `7.038531e-26`, which reads
    /// through an `f64` as `0x15ae43fe`: the writer takes eight digits there.
    #[test]
    fn a_shortest_text_that_a_double_reader_misreads_gets_more_digits() {
        let x = f32::from_bits(0x15ae_43fd);
        assert_eq!(std_text(x), "7.038531e-26");
        assert_eq!(through_f64("7.038531e-26"), Some(0x15ae_43fe));
        assert!(check(x));
        assert_eq!(text(x), "7.0385307e-26");
        assert!(check(-x));
        assert_eq!(text(-x), "-7.0385307e-26");
    }

    /// Every power of two and its neighbours (the asymmetric rounding intervals).
    #[test]
    fn powers_of_two_and_neighbours() {
        for e in 0..255u32 {
            for m in [0u32, 1, 2, 0x7f_fffe, 0x7f_ffff] {
                check(f32::from_bits((e << 23) | m));
                check(f32::from_bits((1 << 31) | (e << 23) | m));
            }
        }
    }

    /// Every 97th bit pattern (about 44 million floats, both signs).
    #[test]
    fn a_sweep_of_all_floats() {
        let differ = (0..=u32::MAX).step_by(97).filter(|&b| check(f32::from_bits(b))).count();
        assert!(differ < 1000, "{differ} texts differ from Rust's");
    }

    /// Every one of the 2^32 floats (about ten minutes: `cargo test -p ff-export --lib --
    /// --ignored every_float`).
    #[test]
    #[ignore = "exhaustive: all 2^32 floats"]
    fn every_float_reads_back_directly_and_through_f64() {
        let differ = (0..=u32::MAX).filter(|&b| check(f32::from_bits(b))).count();
        println!("{differ} of 2^32 texts have more digits than Rust's shortest");
    }
}
