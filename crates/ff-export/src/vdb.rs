//! The flame's fields as an OpenVDB file: a `temperature` fog volume and a `vel` vector
//! grid, written by this crate in OpenVDB's own file format.
//!
//! # Design
//!
//! [`fields_vdb`] turns one frame's temperature and MAC velocity into the bytes of a
//! `.vdb` file that OpenVDB 10 and later, and so Houdini and Blender, read. Nothing else is
//! involved: the layout follows OpenVDB's serialisation (`io::Archive`, `io::GridDescriptor`,
//! the root, internal and leaf nodes, `io::Compression`, `math::UniformScaleTranslateMap`).
//!
//! - **Version.** File format 224 (the one OpenVDB 10 writes and every later release
//!   reads), library version 10.0 in the header, grid offsets present so that readers can
//!   seek to one grid or read only the metadata.
//! - **Grids.** `temperature`, a `FloatGrid` (`Tree_float_5_4_3`) of class `fog volume`,
//!   then `vel`, a `Vec3SGrid` (`Tree_vec3s_5_4_3`) of class `unknown` with vector type
//!   `contravariant relative` (a velocity: it turns with the transform and ignores its
//!   translation). Both use OpenVDB's standard tree: a root table of 4096³ internal nodes
//!   (32³ children) over 128³ internal nodes (16³ children) over 8³ leaves. Only leaves
//!   holding an active voxel are stored, and no node stores tiles: every voxel outside the
//!   stored leaves, and every inactive voxel inside them, is the background 0.
//! - **What is active.** Voxel `(i, j, k)` is cell `(i, j, k)` of the grid (x, y, z;
//!   `k = 0` in 2D, one voxel deep). A `temperature` voxel is active where the cell's
//!   temperature is finite and above [`VdbOptions::temperature_threshold`]; it then holds
//!   exactly the [`Field`] value. A `vel` voxel holds the face velocities averaged to the
//!   cell centre in `f32`, `(0.5 (u[i] + u[i+1]), 0.5 (v[j] + v[j+1]), 0.5 (w[k] + w[k+1]))`
//!   (z is 0 in 2D), and is active where its `temperature` voxel is, as Houdini's pyro
//!   fields and Blender's fluid cache (which clips every grid by its density) share one
//!   sparse topology: motion blur and shading read `vel` wherever the flame is visible, and
//!   the velocity file is no denser than the temperature one. Air moving outside the flame
//!   (a closed box circulates everywhere) is written too where its speed
//!   `sqrt(x² + y² + z²)` is above [`VdbOptions::velocity_threshold`], for a tool that
//!   advects its own particles through `vel`; that rule is off by default (an infinite
//!   threshold). Either way a value is left out only where it is within its threshold of
//!   the background. Non-finite values (a diverged cell) are never active, so they read as
//!   0 and never reach a file.
//! - **Transform.** A `UniformScaleTranslateMap` of scale `h` (the cell size, in domain
//!   units, widened from `f32` exactly) and translation `(h/2, h/2, h/2)`: the domain's
//!   corner is the world origin and voxel `(i, j, k)`'s centre is at
//!   `((i + 1/2) h, (j + 1/2) h, (k + 1/2) h)`, where ff-grid puts the cell centre.
//! - **Metadata.** What OpenVDB writes and readers use: `class`, `creator`, `name`,
//!   `file_bbox_min`/`file_bbox_max` (the active voxels' index bounds), `file_voxel_count`,
//!   `file_compression`, `is_local_space` = false, `is_saved_as_half_float` = false, and
//!   `vector_type` on `vel`; sorted by name, as OpenVDB's metadata map is. The in-memory size
//!   `file_mem_bytes` is left out: it describes OpenVDB's allocations, not the file.
//! - **Compression.** OpenVDB's active-mask compression on every node: a node writes its
//!   active values only, and a reader restores the rest as the background. zlib is not
//!   used. OpenVDB itself never zips a fog volume, and on `vel` deflate does not pay: on a
//!   simulated frame it saves 3 to 5% of the values (a solver's low mantissa bits are
//!   noise) at 25 to 45 MB/s, and even the smooth bench frame, which it halves, takes
//!   some 150 ms to deflate against 8 ms to write. Blosc is not used either.
//! - **Determinism.** The bytes depend on the fields and options only. The header's UUID,
//!   which OpenVDB draws at random, is a 128-bit hash of everything after the header,
//!   written as an RFC 4122 version-8 UUID: two files have the same UUID exactly when they
//!   hold the same grids (readers only compare UUIDs, to recognise a file they have read).
//! - **Speed.** On the calling thread, with no allocation per voxel or per leaf: one pass
//!   over the temperature finds its active voxels 8 at a time (a byte of a leaf mask per
//!   row of 8 cells), one over the velocity where it can be active, then the leaves are
//!   filled in memory order, each staged in OpenVDB's bit order and its active values
//!   copied out. A 128 x 160 x 128 flame (2.6 M cells, 14% hot) is written in about 8 ms,
//!   a 6 MB file (`benches/vdb.rs`). [`fields_vdb_into`] reuses the caller's buffer, which
//!   spares a run the allocation of a new one per frame.
//!
//! # Example
//!
//! ```
//! use ff_export::vdb::{VdbOptions, fields_vdb, frame_path};
//! use ff_grid::{Field, GridShape, Lattice, MacGrid, Vector3};
//!
//! let shape = GridShape::new_3d(16, 24, 16)?;
//! // A hot ball in still air, rising at 0.25 domain units per second.
//! let hot = |p: Vector3| if p.distance(Vector3::new(0.5, 0.5, 0.5)) < 0.2 { 3.0 } else { 0.0 };
//! let temperature = Field::from_fn3(shape, Lattice::Centre, hot);
//! let velocity = MacGrid::from_fn3(shape, |p| Vector3::new(0.0, 0.25 * hot(p) / 3.0, 0.0));
//! let bytes = fields_vdb(&temperature, &velocity, &VdbOptions::default());
//! assert_eq!(&bytes[..8], &0x5644_4220_i64.to_le_bytes()); // OpenVDB's magic number
//! assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), 224);
//! assert_eq!(frame_path(7), "fields/frame_00007.vdb");
//! // Deterministic: the same fields give the same bytes, UUID included.
//! assert_eq!(bytes, fields_vdb(&temperature, &velocity, &VdbOptions::default()));
//! # Ok::<(), ff_grid::GridError>(())
//! ```

use ff_grid::{Field, Lattice, MacGrid, Real};

/// The OpenVDB file format version written: 224, the version of OpenVDB 10 (also read by
/// every later release).
pub const FILE_FORMAT_VERSION: u32 = 224;

/// The OpenVDB library version written in the header: 10.0.
pub const LIBRARY_VERSION: (u32, u32) = (10, 0);

/// The name of the temperature grid.
pub const TEMPERATURE_GRID: &str = "temperature";

/// The name of the velocity grid (Houdini's name for velocity).
pub const VELOCITY_GRID: &str = "vel";

/// The `creator` metadata of both grids.
pub const CREATOR: &str = "fireflake";

/// OpenVDB's magic number, the file's first 8 bytes (little-endian `i64`).
const MAGIC: i64 = 0x5644_4220;
/// `io::COMPRESS_ACTIVE_MASK`: inactive values are not stored.
const COMPRESS_ACTIVE_MASK: u32 = 0x2;
/// The per-node byte saying that every inactive value is the background
/// (`NO_MASK_OR_INACTIVE_VALS`).
const NO_MASK_OR_INACTIVE_VALS: u8 = 0;
/// Log2 of a leaf's side (8 voxels).
const LEAF_LOG2: usize = 3;
/// Log2 of a lower internal node's side in leaves (16).
const LOWER_LOG2: usize = 4;
/// Log2 of an upper internal node's side in lower nodes (32).
const UPPER_LOG2: usize = 5;
/// Log2 of an upper internal node's side in voxels (4096).
const ROOT_CHILD_LOG2: usize = LEAF_LOG2 + LOWER_LOG2 + UPPER_LOG2;
/// Bytes of the header before its UUID: magic, format version, library version, offsets flag.
const UUID_AT: usize = 8 + 4 + 4 + 4 + 1;
/// Bytes of the UUID text (`8-4-4-4-12` hex digits).
const UUID_LEN: usize = 36;

/// What [`fields_vdb`] writes as active.
///
/// Each threshold bounds the error of the sparse file: a voxel left out reads as 0, and
/// where a rule leaves a voxel out its value (for `vel`, its speed) is at most the
/// threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VdbOptions {
    /// A `temperature` voxel is active where the cell's temperature is above this
    /// (temperature units of the scene; ambient is 0). `vel` is active there too.
    /// Default `1e-3`, about 1/5000 of an inlet's default temperature of 5.
    pub temperature_threshold: Real,
    /// A `vel` voxel is also active, wherever the temperature is, when the cell-centred
    /// speed is above this (domain units per second). Default [`Real::INFINITY`]: `vel`
    /// is active exactly where `temperature` is. A finite value, such as `1e-3` (a
    /// thousandth of the domain's width per second), also writes the air around the flame;
    /// in a closed domain that air moves nearly everywhere, and the grid becomes dense.
    pub velocity_threshold: Real,
}

impl Default for VdbOptions {
    fn default() -> Self {
        Self { temperature_threshold: 1e-3, velocity_threshold: Real::INFINITY }
    }
}

/// The path of frame `frame`'s `.vdb` file in a run folder: `fields/frame_{frame:05}.vdb`.
///
/// ```
/// assert_eq!(ff_export::vdb::frame_path(12), "fields/frame_00012.vdb");
/// ```
#[must_use]
pub fn frame_path(frame: usize) -> String {
    format!("fields/frame_{frame:05}.vdb")
}

/// The `.vdb` bytes of one frame: grids `temperature` and `vel` (see the [module
/// docs](self) for the layout, the active voxels and the transform).
///
/// Non-finite values are written as inactive background (0), so a diverged cell never
/// makes a broken file. A NaN temperature threshold makes every voxel inactive (two empty
/// grids, which OpenVDB reads as such); a NaN velocity threshold, like an infinite one,
/// turns the speed rule off.
///
/// # Panics
///
/// When the shapes do not match, a programmer error: `temperature` must be a
/// [`Lattice::Centre`] field and `velocity` a [`MacGrid`] of the same [`ff_grid::GridShape`],
/// each of its components on its own face lattice with the sizes that lattice has.
///
/// # Example
///
/// ```
/// use ff_export::vdb::{VdbOptions, fields_vdb};
/// use ff_grid::{Field, GridShape, Lattice, MacGrid};
///
/// // A 2D grid: one voxel deep. Nothing is hot and nothing moves: two empty grids.
/// let shape = GridShape::new(32, 48)?;
/// let bytes = fields_vdb(&Field::zeros(shape, Lattice::Centre), &MacGrid::zeros(shape), &VdbOptions::default());
/// assert!(bytes.len() < 2000);
/// # Ok::<(), ff_grid::GridError>(())
/// ```
#[must_use]
pub fn fields_vdb(temperature: &Field, velocity: &MacGrid, options: &VdbOptions) -> Vec<u8> {
    let mut out = Vec::new();
    fields_vdb_into(&mut out, temperature, velocity, options);
    out
}

/// [`fields_vdb`] into `out`, whose contents it replaces: the same bytes, in memory the
/// caller keeps. A run that writes a `.vdb` every frame and hands `out` back each time
/// spares the system the allocation and first touch of a new buffer per frame, which for
/// a large dense grid costs as much as the writing.
///
/// # Panics
///
/// As [`fields_vdb`], when the shapes do not match.
///
/// ```
/// use ff_export::vdb::{VdbOptions, fields_vdb, fields_vdb_into};
/// use ff_grid::{Field, GridShape, Lattice, MacGrid};
///
/// let shape = GridShape::new_3d(8, 8, 8)?;
/// let (t, vel) = (Field::filled(shape, Lattice::Centre, 1.0), MacGrid::zeros(shape));
/// let mut out = vec![1, 2, 3];
/// fields_vdb_into(&mut out, &t, &vel, &VdbOptions::default());
/// assert_eq!(out, fields_vdb(&t, &vel, &VdbOptions::default()));
/// # Ok::<(), ff_grid::GridError>(())
/// ```
pub fn fields_vdb_into(out: &mut Vec<u8>, temperature: &Field, velocity: &MacGrid, options: &VdbOptions) {
    let shape = *temperature.shape();
    assert_eq!(
        temperature.lattice(),
        Lattice::Centre,
        "fields_vdb: temperature must be a cell-centred field"
    );
    assert_eq!(*velocity.shape(), shape, "fields_vdb: velocity and temperature must be on the same grid");
    for (name, field, lattice) in [
        ("u", &velocity.u, Lattice::FaceX),
        ("v", &velocity.v, Lattice::FaceY),
        ("w", &velocity.w, Lattice::FaceZ),
    ] {
        let want = lattice.dims3(&shape);
        let got = (field.width(), field.height(), field.depth());
        assert!(
            field.lattice() == lattice && *field.shape() == shape && got == want,
            "fields_vdb: velocity.{name} must be a {lattice:?} field of the grid ({want:?} values), got {:?} {got:?}",
            field.lattice()
        );
    }
    let dims = [shape.nx(), shape.ny(), shape.nz()];
    let frame = Frame {
        dims,
        t: temperature.as_slice(),
        u: velocity.u.as_slice(),
        v: velocity.v.as_slice(),
        w: if shape.is_3d() { velocity.w.as_slice() } else { &[] },
    };

    let hot_masks = temperature_masks(&frame, options.temperature_threshold);
    let velocity_grid = velocity_masks(&frame, &hot_masks, options).into_grid();
    let temperature_grid = hot_masks.into_grid();

    out.clear();
    out.reserve(
        UUID_AT
            + UUID_LEN
            + 8
            + temperature_grid.bytes_estimate(f32::SIZE)
            + velocity_grid.bytes_estimate(<[f32; 3]>::SIZE),
    );
    let mut out = Out { buf: out };
    // Header (`io::Archive::writeHeader`), then the file's metadata (none) and grid count.
    out.i64(MAGIC);
    out.u32(FILE_FORMAT_VERSION);
    out.u32(LIBRARY_VERSION.0);
    out.u32(LIBRARY_VERSION.1);
    out.u8(1); // grid offsets present: readers may seek to each grid
    debug_assert_eq!(out.buf.len(), UUID_AT);
    out.bytes(&[b'0'; UUID_LEN]); // replaced by the content's UUID below
    out.u32(0);
    out.i32(2);

    let h = f64::from(shape.h());
    write_grid(
        &mut out,
        TEMPERATURE_GRID,
        &temperature_grid,
        h,
        &[("class", Meta::Str("fog volume"))],
        &frame,
        |r, i| r.t[i],
    );
    write_grid(
        &mut out,
        VELOCITY_GRID,
        &velocity_grid,
        h,
        &[("class", Meta::Str("unknown")), ("vector_type", Meta::Str("contravariant relative"))],
        &frame,
        |r, i| centre_velocity(r.u, r.v0, r.v1, r.w0, r.w1, i),
    );

    let uuid = uuid_text(content_hash(&out.buf[UUID_AT + UUID_LEN..]));
    out.buf[UUID_AT..UUID_AT + UUID_LEN].copy_from_slice(&uuid);
}

// ---------------------------------------------------------------------------------------
// Values

/// A voxel value type of a grid.
trait VdbValue: Copy {
    /// OpenVDB's tree type name (`Tree_float_5_4_3`).
    const TREE_TYPE: &'static str;
    /// Bytes of one value.
    const SIZE: usize;
    /// The background (and every inactive value): zero.
    const ZERO: Self;
    /// The value's little-endian bytes into `out` (`SIZE` bytes long).
    fn write_to(self, out: &mut [u8]);
}

impl VdbValue for f32 {
    const TREE_TYPE: &'static str = "Tree_float_5_4_3";
    const SIZE: usize = 4;
    const ZERO: Self = 0.0;
    #[inline(always)]
    fn write_to(self, out: &mut [u8]) {
        out.copy_from_slice(&self.to_le_bytes());
    }
}

impl VdbValue for [f32; 3] {
    const TREE_TYPE: &'static str = "Tree_vec3s_5_4_3";
    const SIZE: usize = 12;
    const ZERO: Self = [0.0; 3];
    #[inline(always)]
    fn write_to(self, out: &mut [u8]) {
        for (chunk, c) in out.chunks_exact_mut(4).zip(self) {
            chunk.copy_from_slice(&c.to_le_bytes());
        }
    }
}

/// The cell-centred velocity of cell `i` of a row: the mean of its two faces along each
/// axis. `u` is the row's x faces from face 0; `v0`, `v1` the y faces below and above;
/// `w0`, `w1` the z faces behind and in front (empty in 2D: z is 0).
#[inline(always)]
fn centre_velocity(u: &[f32], v0: &[f32], v1: &[f32], w0: &[f32], w1: &[f32], i: usize) -> [f32; 3] {
    let x = 0.5 * (u[i] + u[i + 1]);
    let y = 0.5 * (v0[i] + v1[i]);
    let z = if w0.is_empty() { 0.0 } else { 0.5 * (w0[i] + w1[i]) };
    [x, y, z]
}

/// Whether a temperature is written as active: finite and above the threshold (written
/// as two comparisons that NaN fails, so that rows of them vectorise).
#[inline(always)]
fn hot(t: Real, threshold: Real) -> bool {
    t > threshold && t < Real::INFINITY
}

/// Whether a cell-centred velocity is written as active, given whether its temperature is.
#[inline(always)]
fn moving(c: [f32; 3], hot: bool, threshold: Real) -> bool {
    let [x, y, z] = c;
    let finite = (x.abs() < Real::INFINITY) & (y.abs() < Real::INFINITY) & (z.abs() < Real::INFINITY);
    finite & (hot | ((x * x + y * y + z * z).sqrt() > threshold))
}

/// The rows of the fields a voxel row `(j, k)` reads.
struct Rows<'a> {
    t: &'a [f32],
    u: &'a [f32],
    v0: &'a [f32],
    v1: &'a [f32],
    w0: &'a [f32],
    w1: &'a [f32],
}

/// The fields of one frame, with the row arithmetic of their lattices.
struct Frame<'a> {
    dims: [usize; 3],
    t: &'a [f32],
    u: &'a [f32],
    v: &'a [f32],
    w: &'a [f32],
}

impl<'a> Frame<'a> {
    #[inline]
    fn rows(&self, j: usize, k: usize) -> Rows<'a> {
        let [nx, ny, _] = self.dims;
        let row = |f: &'a [f32], width: usize, at: usize| &f[at..at + width];
        let t = row(self.t, nx, (k * ny + j) * nx);
        let u = row(self.u, nx + 1, (k * ny + j) * (nx + 1));
        let v0 = row(self.v, nx, (k * (ny + 1) + j) * nx);
        let v1 = row(self.v, nx, (k * (ny + 1) + j + 1) * nx);
        let (w0, w1) = if self.w.is_empty() {
            (&self.w[..0], &self.w[..0])
        } else {
            (row(self.w, nx, (k * ny + j) * nx), row(self.w, nx, ((k + 1) * ny + j) * nx))
        };
        Rows { t, u, v0, v1, w0, w1 }
    }
}

// ---------------------------------------------------------------------------------------
// Masks: which voxels are active, found in one pass in memory order.

/// Active voxels of every leaf of a box, as found row by row: `z_major[block]` has the
/// bit of local voxel `(x, y, z)` at `z << 6 | y << 3 | x`, so that one row of 8 voxels
/// along x is one byte.
struct BlockMasks {
    blocks: [usize; 3],
    z_major: Vec<[u64; 8]>,
}

impl BlockMasks {
    fn new(dims: [usize; 3]) -> Self {
        let blocks = dims.map(|n| n.div_ceil(1 << LEAF_LOG2));
        Self { blocks, z_major: vec![[0; 8]; blocks.iter().product()] }
    }

    /// The activity byte of voxels `8 bx .. 8 bx + 8` of row `(j, k)`.
    #[inline]
    fn row_byte(&self, bx: usize, j: usize, k: usize) -> u8 {
        let b = ((k >> LEAF_LOG2) * self.blocks[1] + (j >> LEAF_LOG2)) * self.blocks[0] + bx;
        (self.z_major[b][k & 7] >> (8 * (j & 7))) as u8
    }

    /// Whether any leaf of the band of leaves at `(by, bz)` has an active voxel.
    fn band_has_leaves(&self, by: usize, bz: usize) -> bool {
        let first = (bz * self.blocks[1] + by) * self.blocks[0];
        self.z_major[first..first + self.blocks[0]].iter().any(|m| *m != [0; 8])
    }

    /// Marks the voxels of row `(j, k)` whose bits are set in `byte(bx)`, the activity
    /// of voxels `8 bx .. 8 bx + 8` (bit `x`).
    #[inline]
    fn set_row(&mut self, j: usize, k: usize, mut byte: impl FnMut(usize) -> u8) {
        let first = ((k >> LEAF_LOG2) * self.blocks[1] + (j >> LEAF_LOG2)) * self.blocks[0];
        let shift = 8 * (j & 7);
        for (bx, masks) in self.z_major[first..first + self.blocks[0]].iter_mut().enumerate() {
            masks[k & 7] |= u64::from(byte(bx)) << shift;
        }
    }

    /// The leaves with an active voxel, in OpenVDB's order.
    fn into_grid(self) -> SparseGrid {
        let [bx, by, _] = self.blocks;
        let mut leaves: Vec<(usize, Leaf)> = self
            .z_major
            .iter()
            .enumerate()
            .filter(|(_, m)| **m != [0; 8])
            .map(|(b, m)| {
                // Blocks are below 2^13 (ff-grid's axis limit over 8).
                let block = [b % bx, (b / bx) % by, b / (bx * by)].map(|c| c as u32);
                (b, Leaf { block, mask: x_major(m) })
            })
            .collect();
        leaves.sort_unstable_by_key(|(_, leaf)| leaf.tree_key());
        let mut slot = vec![NO_LEAF; self.z_major.len()];
        for (n, (b, _)) in leaves.iter().enumerate() {
            slot[*b] = u32::try_from(n).expect("fewer leaves than cells, at most 2^24");
        }
        let leaves: Vec<Leaf> = leaves.into_iter().map(|(_, leaf)| leaf).collect();
        let active = leaves.iter().map(Leaf::count).sum();
        let nodes = (
            runs(&leaves, Leaf::root_origin).len(),
            runs(&leaves, |l| (l.root_origin(), l.upper_slot())).len(),
        );
        SparseGrid { leaves, slot, active, nodes }
    }
}

/// [`SparseGrid::slot`] of a block without a leaf.
const NO_LEAF: u32 = u32::MAX;

/// An 8 x 8 bit matrix (byte `r`, bit `c`) transposed (byte `c`, bit `r`).
#[inline]
fn transpose8(mut x: u64) -> u64 {
    let t = (x ^ (x >> 7)) & 0x00aa_00aa_00aa_00aa;
    x ^= t ^ (t << 7);
    let t = (x ^ (x >> 14)) & 0x0000_cccc_0000_cccc;
    x ^= t ^ (t << 14);
    let t = (x ^ (x >> 28)) & 0x0000_0000_f0f0_f0f0;
    x ^= t ^ (t << 28);
    x
}

/// A leaf mask from bit `z << 6 | y << 3 | x` to OpenVDB's `x << 6 | y << 3 | z`.
fn x_major(z_major: &[u64; 8]) -> [u64; 8] {
    let mut out = [0u64; 8];
    for y in 0..8 {
        // Byte z: the row (y, z) along x. Transposed, byte x: the column (x, y) along z.
        let zx = z_major.iter().enumerate().fold(0u64, |m, (z, w)| m | (((w >> (8 * y)) & 0xff) << (8 * z)));
        let xz = transpose8(zx);
        for (x, word) in out.iter_mut().enumerate() {
            *word |= ((xz >> (8 * x)) & 0xff) << (8 * y);
        }
    }
    out
}

/// The activity byte of 8 values: bit `n` for `on(n)`.
#[inline(always)]
fn byte8(on: impl Fn(usize) -> bool) -> u8 {
    let mut b = 0u8;
    for n in 0..8 {
        b |= u8::from(on(n)) << n;
    }
    b
}

/// The activity byte of up to 8 values: bit `n` for `values[n]`.
#[inline(always)]
fn byte_of(values: impl Iterator<Item = bool>) -> u8 {
    values.enumerate().fold(0u8, |b, (n, on)| b | (u8::from(on) << n))
}

/// Calls `f(j, k)` for every voxel row of a `dims` box, band by band: the 8 x 8 rows of
/// the leaves at one `(y, z)` leaf position, then the next. Rows are contiguous along x,
/// and a band's leaves stay in cache while they are filled. `band(by, bz)` says whether
/// to visit a band at all.
#[inline(always)]
fn for_each_row(
    dims: [usize; 3],
    mut band: impl FnMut(usize, usize) -> bool,
    mut f: impl FnMut(usize, usize),
) {
    let [_, ny, nz] = dims;
    for bz in 0..nz.div_ceil(1 << LEAF_LOG2) {
        for by in 0..ny.div_ceil(1 << LEAF_LOG2) {
            if !band(by, bz) {
                continue;
            }
            for k in bz << LEAF_LOG2..((bz + 1) << LEAF_LOG2).min(nz) {
                for j in by << LEAF_LOG2..((by + 1) << LEAF_LOG2).min(ny) {
                    f(j, k);
                }
            }
        }
    }
}

/// The active temperature voxels: finite values above the threshold.
fn temperature_masks(frame: &Frame<'_>, threshold: Real) -> BlockMasks {
    let mut masks = BlockMasks::new(frame.dims);
    for_each_row(
        frame.dims,
        |_, _| true,
        |j, k| {
            let t = frame.rows(j, k).t;
            masks.set_row(j, k, |bx| match t.get(bx << LEAF_LOG2..(bx + 1) << LEAF_LOG2) {
                // A whole row of a leaf: eight comparisons at once.
                Some(row) => {
                    let row: &[f32; 8] = row.try_into().expect("8 values");
                    byte8(|n| hot(row[n], threshold))
                }
                None => byte_of(t[bx << LEAF_LOG2..].iter().map(|&v| hot(v, threshold))),
            });
        },
    );
    masks
}

/// The active velocity voxels: finite cell-centred velocities where the temperature is
/// active or the speed is above the threshold. Without a speed rule, only the hot
/// voxels are looked at.
fn velocity_masks(frame: &Frame<'_>, hot_masks: &BlockMasks, options: &VdbOptions) -> BlockMasks {
    let nx = frame.dims[0];
    let v_threshold = options.velocity_threshold;
    let speed_rule = v_threshold < Real::INFINITY;
    let mut masks = BlockMasks::new(frame.dims);
    let band = |by: usize, bz: usize| speed_rule || hot_masks.band_has_leaves(by, bz);
    for_each_row(frame.dims, band, |j, k| {
        let r = frame.rows(j, k);
        masks.set_row(j, k, |bx| {
            let hot_byte = hot_masks.row_byte(bx, j, k);
            if hot_byte == 0 && !speed_rule {
                return 0;
            }
            let i0 = bx << LEAF_LOG2;
            let hot_at = |n: usize| hot_byte >> n & 1 == 1;
            if i0 + 8 <= nx {
                // A whole row of a leaf, from fixed-size rows of the faces: vectorised.
                let row8 = |f: &[f32]| -> [f32; 8] { f[i0..i0 + 8].try_into().expect("8 values") };
                let u: &[f32; 9] = r.u[i0..i0 + 9].try_into().expect("9 faces");
                let (v0, v1) = (row8(r.v0), row8(r.v1));
                let (w0, w1) = if r.w0.is_empty() { ([0.0; 8], [0.0; 8]) } else { (row8(r.w0), row8(r.w1)) };
                byte8(|n| {
                    let c = [0.5 * (u[n] + u[n + 1]), 0.5 * (v0[n] + v1[n]), 0.5 * (w0[n] + w1[n])];
                    moving(c, hot_at(n), v_threshold)
                })
            } else {
                byte_of((i0..nx).map(|i| {
                    moving(centre_velocity(r.u, r.v0, r.v1, r.w0, r.w1, i), hot_at(i - i0), v_threshold)
                }))
            }
        });
    });
    masks
}

// ---------------------------------------------------------------------------------------
// The sparse grid: the leaves holding active voxels, in the order OpenVDB stores them.

/// One 8³ leaf with at least one active voxel.
#[derive(Debug, Clone, Copy)]
struct Leaf {
    /// The leaf's position in leaves (voxel origin / 8), per axis.
    block: [u32; 3],
    /// Active voxels: bit `n` of the 512 is voxel `n = x << 6 | y << 3 | z` (local
    /// coordinates), word `n >> 6`, as in OpenVDB's `NodeMask`.
    mask: [u64; 8],
}

impl Leaf {
    /// The key that orders leaves as OpenVDB writes them: by root child (x, then y, then
    /// z), then by position in the upper internal node, then in the lower one, each
    /// x-major as OpenVDB's node offsets are.
    fn tree_key(&self) -> u64 {
        let [x, y, z] = self.block.map(u64::from);
        let root = |c: u64| c >> (LOWER_LOG2 + UPPER_LOG2);
        let upper = |c: u64| (c >> LOWER_LOG2) & ((1 << UPPER_LOG2) - 1);
        let lower = |c: u64| c & ((1 << LOWER_LOG2) - 1);
        // Blocks are below 2^13, so roots fit in 4 bits each.
        (root(x) << 60)
            | (root(y) << 56)
            | (root(z) << 52)
            | (upper(x) << 32)
            | (upper(y) << 27)
            | (upper(z) << 22)
            | (lower(x) << 8)
            | (lower(y) << 4)
            | lower(z)
    }

    /// The origin, in voxels, of the root child (4096³ node) holding this leaf.
    fn root_origin(&self) -> [i32; 3] {
        self.block.map(|b| ((b >> (LOWER_LOG2 + UPPER_LOG2)) << ROOT_CHILD_LOG2) as i32)
    }

    /// The bit of this leaf's lower node in its upper node's child mask.
    fn upper_slot(&self) -> usize {
        let [x, y, z] = self.block.map(|b| (b as usize >> LOWER_LOG2) & ((1 << UPPER_LOG2) - 1));
        (x << (2 * UPPER_LOG2)) | (y << UPPER_LOG2) | z
    }

    /// The bit of this leaf in its lower node's child mask.
    fn lower_slot(&self) -> usize {
        let [x, y, z] = self.block.map(|b| b as usize & ((1 << LOWER_LOG2) - 1));
        (x << (2 * LOWER_LOG2)) | (y << LOWER_LOG2) | z
    }

    /// Active voxels.
    fn count(&self) -> usize {
        self.mask.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// The index bounds `(min, max)` of the active voxels (the mask is never empty).
    fn bounds(&self) -> ([i32; 3], [i32; 3]) {
        // x is the word; y the byte within a word; z the bit within a byte.
        let xs: u8 = self.mask.iter().enumerate().fold(0, |acc, (x, w)| acc | (u8::from(*w != 0) << x));
        let any = self.mask.iter().fold(0u64, |acc, w| acc | w);
        let ys: u8 = (0..8).fold(0, |acc, y| acc | (u8::from((any >> (8 * y)) & 0xff != 0) << y));
        let zs: u8 = (0..8).fold(0, |acc, y| acc | ((any >> (8 * y)) & 0xff) as u8);
        let origin = self.block.map(|b| (b << LEAF_LOG2) as i32);
        let lo = [xs, ys, zs].map(|m| m.trailing_zeros() as i32);
        let hi = [xs, ys, zs].map(|m| 7 - m.leading_zeros() as i32);
        (
            [origin[0] + lo[0], origin[1] + lo[1], origin[2] + lo[2]],
            [origin[0] + hi[0], origin[1] + hi[1], origin[2] + hi[2]],
        )
    }
}

/// The active voxels of one grid.
struct SparseGrid {
    /// Leaves with an active voxel, in the order OpenVDB stores them.
    leaves: Vec<Leaf>,
    /// For each block of the box (x fastest), its leaf's index in `leaves`, or [`NO_LEAF`].
    slot: Vec<u32>,
    /// Active voxels.
    active: usize,
    /// Internal nodes: upper (root children) and lower.
    nodes: (usize, usize),
}

impl SparseGrid {
    /// The index bounds of the active voxels; OpenVDB's empty box (`min` = `i32::MAX`,
    /// `max` = `i32::MIN`) for an empty grid.
    fn bounds(&self) -> ([i32; 3], [i32; 3]) {
        self.leaves.iter().fold(([i32::MAX; 3], [i32::MIN; 3]), |(lo, hi), leaf| {
            let (a, b) = leaf.bounds();
            (
                [lo[0].min(a[0]), lo[1].min(a[1]), lo[2].min(a[2])],
                [hi[0].max(b[0]), hi[1].max(b[1]), hi[2].max(b[2])],
            )
        })
    }

    /// The grid's bytes in the file, its descriptor and metadata rounded up.
    fn bytes_estimate(&self, value_size: usize) -> usize {
        // Per leaf: its mask twice (topology, buffers) and a flag; per internal node: an
        // origin (upper nodes only), two masks and a flag.
        let (upper, lower) = self.nodes;
        let tree = upper * (12 + 2 * 4096 + 1) + lower * (2 * 512 + 1) + self.leaves.len() * (2 * 64 + 1);
        self.active * value_size + tree + 1024
    }
}

// ---------------------------------------------------------------------------------------
// Writing

/// A metadata value (`TypedMetadata<T>` of OpenVDB).
#[derive(Debug, Clone, Copy)]
enum Meta<'a> {
    Str(&'a str),
    Bool(bool),
    Vec3i([i32; 3]),
    Int64(i64),
}

/// The file's bytes, growing.
struct Out<'a> {
    buf: &'a mut Vec<u8>,
}

impl Out<'_> {
    fn bytes(&mut self, b: &[u8]) {
        self.buf.extend_from_slice(b);
    }
    fn u8(&mut self, x: u8) {
        self.buf.push(x);
    }
    fn u32(&mut self, x: u32) {
        self.bytes(&x.to_le_bytes());
    }
    fn i32(&mut self, x: i32) {
        self.bytes(&x.to_le_bytes());
    }
    fn i64(&mut self, x: i64) {
        self.bytes(&x.to_le_bytes());
    }
    fn f64(&mut self, x: f64) {
        self.bytes(&x.to_le_bytes());
    }
    /// A `u32` length, then the bytes (OpenVDB's `writeString`).
    fn string(&mut self, s: &str) {
        self.u32(u32::try_from(s.len()).expect("metadata strings are short"));
        self.bytes(s.as_bytes());
    }
    /// A node mask: its 64-bit words, little-endian.
    fn mask(&mut self, words: &[u64]) {
        for w in words {
            self.bytes(&w.to_le_bytes());
        }
    }
    /// Patches an `i64` written earlier at `at`.
    fn set_i64(&mut self, at: usize, x: i64) {
        self.buf[at..at + 8].copy_from_slice(&x.to_le_bytes());
    }
    /// The current length as a stream position.
    fn pos(&self) -> i64 {
        i64::try_from(self.buf.len()).expect("a file in memory is shorter than 2^63 bytes")
    }
    /// A metadata map (`MetaMap::writeMeta`): count, then name, type name, size, value.
    fn metadata(&mut self, entries: &[(&str, Meta<'_>)]) {
        self.u32(u32::try_from(entries.len()).expect("a few metadata entries"));
        for (name, value) in entries {
            self.string(name);
            match *value {
                Meta::Str(s) => {
                    self.string("string");
                    self.string(s);
                }
                Meta::Bool(b) => {
                    self.string("bool");
                    self.u32(1);
                    self.u8(u8::from(b));
                }
                Meta::Vec3i(v) => {
                    self.string("vec3i");
                    self.u32(12);
                    v.iter().for_each(|c| self.i32(*c));
                }
                Meta::Int64(x) => {
                    self.string("int64");
                    self.u32(8);
                    self.i64(x);
                }
            }
        }
    }
    /// A node's values after mask compression when every inactive value is the
    /// background and none is active: the flag alone.
    fn no_values(&mut self) {
        self.u8(NO_MASK_OR_INACTIVE_VALS);
    }
}

/// One grid: its descriptor, then (from the descriptor's grid position) compression,
/// metadata, transform, topology and, from its block position, the leaf buffers.
fn write_grid<T: VdbValue>(
    out: &mut Out<'_>,
    name: &str,
    grid: &SparseGrid,
    h: f64,
    extra: &[(&str, Meta<'_>)],
    frame: &Frame<'_>,
    value: impl Fn(&Rows<'_>, usize) -> T,
) {
    // `io::GridDescriptor::writeHeader`: unique name, type, instance parent (none), and
    // the three stream positions, patched once known.
    out.string(name);
    out.string(T::TREE_TYPE);
    out.string("");
    let positions_at = out.buf.len();
    out.bytes(&[0; 24]);
    let grid_pos = out.pos();

    out.u32(COMPRESS_ACTIVE_MASK);

    let (bbox_min, bbox_max) = grid.bounds();
    let voxel_count = i64::try_from(grid.active).expect("at most 2^24 voxels");
    let mut meta: Vec<(&str, Meta<'_>)> = vec![
        ("creator", Meta::Str(CREATOR)),
        ("file_bbox_max", Meta::Vec3i(bbox_max)),
        ("file_bbox_min", Meta::Vec3i(bbox_min)),
        ("file_compression", Meta::Str("active values")),
        ("file_voxel_count", Meta::Int64(voxel_count)),
        ("is_local_space", Meta::Bool(false)),
        ("is_saved_as_half_float", Meta::Bool(false)),
        ("name", Meta::Str(name)),
    ];
    meta.extend_from_slice(extra);
    meta.sort_by(|a, b| a.0.cmp(b.0));
    out.metadata(&meta);

    // `math::Transform::write`: the map's type, then UniformScaleTranslateMap's six vectors.
    out.string("UniformScaleTranslateMap");
    for v in [0.5 * h, h, h, 1.0 / h, 1.0 / (h * h), 0.5 / h] {
        // translation, scale, voxel size, inverse scale, inverse scale squared, half inverse scale
        (0..3).for_each(|_| out.f64(v));
    }

    write_topology::<T>(out, grid);
    let block_pos = out.pos();
    write_buffers(out, grid, frame, value);
    let end_pos = out.pos();
    out.set_i64(positions_at, grid_pos);
    out.set_i64(positions_at + 8, block_pos);
    out.set_i64(positions_at + 16, end_pos);
}

/// The tree's structure (`Tree::writeTopology`): one buffer, the root (background, no
/// tiles, its children by origin), each internal node depth first (child mask, an empty
/// value mask, no tile values) down to the leaves' value masks.
fn write_topology<T: VdbValue>(out: &mut Out<'_>, grid: &SparseGrid) {
    out.i32(1); // buffer count
    let mut background = [0u8; 12];
    T::ZERO.write_to(&mut background[..T::SIZE]);
    out.bytes(&background[..T::SIZE]);
    let leaves = &grid.leaves;
    let roots = runs(leaves, Leaf::root_origin);
    out.u32(0); // tiles
    out.u32(u32::try_from(roots.len()).expect("few root children"));
    let mut upper_mask = vec![0u64; (1 << (3 * UPPER_LOG2)) / 64];
    let empty_upper = vec![0u64; upper_mask.len()];
    for root in roots {
        let leaves = &leaves[root];
        leaves[0].root_origin().iter().for_each(|c| out.i32(*c));
        upper_mask.fill(0);
        for leaf in leaves {
            let slot = leaf.upper_slot();
            upper_mask[slot >> 6] |= 1 << (slot & 63);
        }
        out.mask(&upper_mask);
        out.mask(&empty_upper);
        out.no_values();
        for lower in runs(leaves, Leaf::upper_slot) {
            let leaves = &leaves[lower];
            let mut lower_mask = [0u64; (1 << (3 * LOWER_LOG2)) / 64];
            for leaf in leaves {
                let slot = leaf.lower_slot();
                lower_mask[slot >> 6] |= 1 << (slot & 63);
            }
            out.mask(&lower_mask);
            out.mask(&[0; (1 << (3 * LOWER_LOG2)) / 64]);
            out.no_values();
            for leaf in leaves {
                out.mask(&leaf.mask);
            }
        }
    }
}

/// The leaf buffers (`LeafNode::writeBuffers`), leaf after leaf in tree order: the value
/// mask again, the compression flag, the active values in bit order.
///
/// The layout is known from the masks, so the leaves are filled in band order rather
/// than tree order: a leaf's 64 rows are read as the fields store them, its neighbour
/// along x reads the other half of the same cache lines, and its values are staged in
/// OpenVDB's bit order on the stack before the active ones are copied out.
fn write_buffers<T: VdbValue>(
    out: &mut Out<'_>,
    grid: &SparseGrid,
    frame: &Frame<'_>,
    value: impl Fn(&Rows<'_>, usize) -> T,
) {
    let [nx, ny, nz] = frame.dims;
    // Where each leaf's values start.
    let mut starts = Vec::with_capacity(grid.leaves.len());
    let mut len = 0;
    for leaf in &grid.leaves {
        len += 8 * 8 + 1;
        starts.push(len);
        len += leaf.count() * T::SIZE;
    }
    let base = out.buf.len();
    out.buf.resize(base + len, 0);
    let buf = &mut out.buf[base..];
    let mut stage = [T::ZERO; 512];
    // Blocks in memory order: band after band, x fastest.
    for &slot in &grid.slot {
        if slot == NO_LEAF {
            continue;
        }
        let (leaf, start) = (&grid.leaves[slot as usize], starts[slot as usize]);
        for (chunk, w) in buf[start - 65..start - 1].chunks_exact_mut(8).zip(leaf.mask) {
            chunk.copy_from_slice(&w.to_le_bytes());
        }
        buf[start - 1] = NO_MASK_OR_INACTIVE_VALS;
        // Stage the leaf: voxel (x, y, z) at x << 6 | y << 3 | z.
        let [i0, j0, k0] = leaf.block.map(|c| (c as usize) << LEAF_LOG2);
        let xs = (nx - i0).min(8);
        for k in k0..(k0 + 8).min(nz) {
            for j in j0..(j0 + 8).min(ny) {
                let rows = frame.rows(j, k);
                let yz = ((j - j0) << 3) | (k - k0);
                for x in 0..xs {
                    stage[(x << 6) | yz] = value(&rows, i0 + x);
                }
            }
        }
        // Copy the active values out, in bit order.
        let mut dst = buf[start..start + leaf.count() * T::SIZE].chunks_exact_mut(T::SIZE);
        for (x, &word) in leaf.mask.iter().enumerate() {
            let mut w = word;
            while w != 0 {
                let n = (x << 6) | w.trailing_zeros() as usize;
                w &= w - 1;
                stage[n].write_to(dst.next().expect("one slot per active voxel"));
            }
        }
    }
}

/// The index ranges of the runs of consecutive leaves with equal `key`.
fn runs<K: PartialEq>(leaves: &[Leaf], key: impl Fn(&Leaf) -> K) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..=leaves.len() {
        if i == leaves.len() || key(&leaves[i]) != key(&leaves[start]) {
            out.push(start..i);
            start = i;
        }
    }
    out
}

// ---------------------------------------------------------------------------------------
// The UUID

/// A 128-bit hash of `bytes`: four 64-bit multiply-xor lanes over 8-byte words (four
/// independent chains, so that hashing runs at memory speed), folded into two and
/// finished with the `splitmix64` mixer. Not cryptographic; it only tells files apart.
fn content_hash(bytes: &[u8]) -> [u64; 2] {
    const K: [u64; 4] =
        [0x9e37_79b9_7f4a_7c15, 0xc2b2_ae3d_27d4_eb4f, 0x1656_67b1_9e37_79f9, 0xd6e8_feb8_6659_fd93];
    let mut lanes =
        [0x243f_6a88_85a3_08d3_u64, 0x1319_8a2e_0370_7344, 0xa409_3822_299f_31d0, 0x082e_fa98_ec4e_6c89];
    let mut chunks = bytes.chunks_exact(32);
    for chunk in &mut chunks {
        for (n, lane) in lanes.iter_mut().enumerate() {
            let w = u64::from_le_bytes(chunk[8 * n..8 * n + 8].try_into().expect("8 bytes"));
            *lane = (*lane ^ w).wrapping_mul(K[n]).rotate_left(29);
        }
    }
    let mut tail = [0u8; 32];
    tail[..chunks.remainder().len()].copy_from_slice(chunks.remainder());
    for (n, lane) in lanes.iter_mut().enumerate() {
        let w = u64::from_le_bytes(tail[8 * n..8 * n + 8].try_into().expect("8 bytes"));
        *lane = splitmix64(*lane ^ w);
    }
    let len = bytes.len() as u64;
    [
        splitmix64(lanes[0] ^ lanes[1].rotate_left(17) ^ len),
        splitmix64(lanes[2] ^ lanes[3].rotate_left(17) ^ !len),
    ]
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A hash as the 36 characters of an RFC 4122 version-8 UUID, upper-case hex as OpenVDB
/// writes its own.
fn uuid_text(hash: [u64; 2]) -> [u8; UUID_LEN] {
    let mut b = [0u8; 16];
    b[..8].copy_from_slice(&hash[0].to_be_bytes());
    b[8..].copy_from_slice(&hash[1].to_be_bytes());
    b[6] = (b[6] & 0x0f) | 0x80; // version 8: a custom, here content-derived, UUID
    b[8] = (b[8] & 0x3f) | 0x80; // the RFC 4122 variant
    const HEX: &[u8; 16] = b"0123456789ABCDEF";
    let mut out = [b'-'; UUID_LEN];
    let mut at = 0;
    for (n, byte) in b.iter().enumerate() {
        if matches!(n, 4 | 6 | 8 | 10) {
            at += 1; // a hyphen
        }
        out[at] = HEX[usize::from(byte >> 4)];
        out[at + 1] = HEX[usize::from(byte & 0xf)];
        at += 2;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uuid_has_the_layout_readers_expect() {
        let text = uuid_text(content_hash(b"some grid bytes"));
        let s = std::str::from_utf8(&text).unwrap();
        let groups: Vec<usize> = s.split('-').map(str::len).collect();
        assert_eq!(groups, [8, 4, 4, 4, 12]);
        assert_eq!(&s[14..15], "8", "version 8");
        assert!(matches!(&s[19..20], "8" | "9" | "A" | "B"), "RFC 4122 variant");
        assert!(s.chars().all(|c| c == '-' || c.is_ascii_hexdigit() && !c.is_ascii_lowercase()));
        assert_ne!(text, uuid_text(content_hash(b"some grid bytez")));
    }

    #[test]
    fn leaf_order_is_root_then_upper_then_lower_x_major() {
        let leaf = |b: [u32; 3]| Leaf { block: b, mask: [1, 0, 0, 0, 0, 0, 0, 0] };
        // Lower nodes are 16 leaves wide, upper nodes 512, x slowest at every level.
        let ordered = [
            [0, 0, 0],
            [0, 0, 1],
            [0, 1, 0],
            [1, 0, 0],
            [15, 15, 15],
            [0, 0, 16],
            [0, 16, 0],
            [16, 0, 0],
            [511, 511, 511],
            [0, 0, 512],
            [0, 512, 0],
            [512, 0, 0],
        ];
        let keys: Vec<u64> = ordered.iter().map(|b| leaf(*b).tree_key()).collect();
        assert!(keys.windows(2).all(|w| w[0] < w[1]), "{keys:x?}");
        assert_eq!(leaf([512, 3, 0]).root_origin(), [4096, 0, 0]);
        assert_eq!(leaf([16 * 2 + 5, 16, 0]).upper_slot(), (2 << 10) | (1 << 5));
        assert_eq!(leaf([16 * 2 + 5, 16, 7]).lower_slot(), (5 << 8) | 7);
    }

    #[test]
    fn masks_turn_from_z_major_to_x_major() {
        // Every single bit, and a dense pseudo-random pattern, against the definition.
        let naive = |z: &[u64; 8]| {
            let mut x = [0u64; 8];
            for n in 0..512 {
                let (lz, ly, lx) = (n >> 6, (n >> 3) & 7, n & 7);
                if z[lz] >> (n & 63) & 1 == 1 {
                    x[lx] |= 1 << ((ly << 3) | lz);
                }
            }
            x
        };
        for n in 0..512 {
            let mut z = [0u64; 8];
            z[n >> 6] = 1 << (n & 63);
            assert_eq!(x_major(&z), naive(&z), "bit {n}");
        }
        let mut state = 0x1234_5678_u64;
        for _ in 0..64 {
            let z = [0; 8].map(|_: u64| {
                state = splitmix64(state);
                state
            });
            assert_eq!(x_major(&z), naive(&z));
        }
    }

    #[test]
    fn leaf_bounds_follow_the_mask_bits() {
        let mut mask = [0u64; 8];
        // voxel (x=2, y=5, z=1) and (x=6, y=0, z=7)
        mask[2] |= 1 << ((5 << 3) | 1);
        mask[6] |= 1 << 7;
        let leaf = Leaf { block: [1, 2, 3], mask };
        assert_eq!(leaf.bounds(), ([8 + 2, 16, 24 + 1], [8 + 6, 16 + 5, 24 + 7]));
        assert_eq!(leaf.count(), 2);
    }
}
