//! The OpenVDB writer, read back by two readers: a strict one here, which follows
//! OpenVDB's read path (`io::File`, `GridDescriptor::read`, `RootNode::readTopology`,
//! `io::readCompressedValues`) and insists that every byte is accounted for, and the
//! independent `vdb-rs` crate (for the float grid; it cannot read `Vec3s` trees).
//! `xtask/interop/check_vdb.py` checks the same files with OpenVDB itself.

use std::collections::BTreeMap;
use std::io::Cursor;

use ff_export::vdb::{FILE_FORMAT_VERSION, VdbOptions, fields_vdb, fields_vdb_into, frame_path};
use ff_grid::{Field, GridShape, Lattice, MacGrid, Real};
use proptest::prelude::*;

// ---------------------------------------------------------------------------------------
// A strict reader

#[derive(Debug, Clone, PartialEq)]
enum Meta {
    Str(String),
    Bool(bool),
    Vec3i([i32; 3]),
    Int64(i64),
}

#[derive(Debug)]
struct Grid {
    name: String,
    tree_type: String,
    compression: u32,
    meta: BTreeMap<String, Meta>,
    /// Metadata names in file order.
    meta_order: Vec<String>,
    map_type: String,
    /// translation, scale, voxel size, 1/scale, 1/scale², 1/(2 scale)
    map: [[f64; 3]; 6],
    /// Voxel values by index coordinate, active voxels only; value = components.
    active: BTreeMap<[i32; 3], Vec<f32>>,
    leaves: usize,
    lower_nodes: usize,
    root_children: Vec<[i32; 3]>,
}

#[derive(Debug)]
struct File {
    version: u32,
    library: (u32, u32),
    uuid: String,
    grids: Vec<Grid>,
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> &'a [u8] {
        assert!(self.at + n <= self.b.len(), "read past the end at {} (+{n})", self.at);
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        s
    }
    fn u8(&mut self) -> u8 {
        self.take(1)[0]
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take(4).try_into().unwrap())
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take(4).try_into().unwrap())
    }
    fn i64(&mut self) -> i64 {
        i64::from_le_bytes(self.take(8).try_into().unwrap())
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take(4).try_into().unwrap())
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take(8).try_into().unwrap())
    }
    fn string(&mut self) -> String {
        let n = self.u32() as usize;
        String::from_utf8(self.take(n).to_vec()).expect("names are UTF-8")
    }
    fn mask(&mut self, log2: u32) -> Vec<u64> {
        (0..(1usize << (3 * log2)) / 64)
            .map(|_| u64::from_le_bytes(self.take(8).try_into().unwrap()))
            .collect()
    }
    fn metadata(&mut self) -> (BTreeMap<String, Meta>, Vec<String>) {
        let n = self.u32();
        let (mut map, mut order) = (BTreeMap::new(), Vec::new());
        for _ in 0..n {
            let name = self.string();
            let ty = self.string();
            let size = self.u32() as usize;
            let start = self.at;
            let value = match ty.as_str() {
                "string" => Meta::Str(String::from_utf8(self.take(size).to_vec()).unwrap()),
                "bool" => Meta::Bool(self.u8() != 0),
                "vec3i" => Meta::Vec3i([self.i32(), self.i32(), self.i32()]),
                "int64" => Meta::Int64(self.i64()),
                other => panic!("unexpected metadata type {other}"),
            };
            assert_eq!(self.at - start, size, "metadata {name}: size field");
            order.push(name.clone());
            assert!(map.insert(name, value).is_none(), "duplicate metadata");
        }
        (map, order)
    }
}

fn bits(mask: &[u64]) -> impl Iterator<Item = usize> + '_ {
    mask.iter()
        .enumerate()
        .flat_map(|(w, word)| (0..64).filter(move |b| word >> b & 1 == 1).map(move |b| w * 64 + b))
}

/// Local coordinates of offset `n` in a node of side `2^log2` (x slowest, z fastest).
fn local(n: usize, log2: u32) -> [i32; 3] {
    let m = (1 << log2) - 1;
    [(n >> (2 * log2)) as i32, ((n >> log2) & m) as i32, (n & m) as i32]
}

/// A node's values as `io::readCompressedValues` reads them (mask compression; no zip):
/// the flag, then the active values only. Returns how many were stored.
fn node_values(r: &mut Reader<'_>, value_mask: &[u64], comps: usize, out: &mut Vec<f32>) {
    let flag = r.u8();
    assert_eq!(flag, 0, "every node's inactive values are the background");
    let n = bits(value_mask).count();
    for _ in 0..n * comps {
        out.push(r.f32());
    }
}

fn read_file(bytes: &[u8]) -> File {
    let mut r = Reader { b: bytes, at: 0 };
    assert_eq!(r.i64(), 0x5644_4220, "magic");
    let version = r.u32();
    let library = (r.u32(), r.u32());
    assert_eq!(r.u8(), 1, "has grid offsets");
    let uuid = String::from_utf8(r.take(36).to_vec()).unwrap();
    let (file_meta, _) = r.metadata();
    assert!(file_meta.is_empty());
    let count = r.i32();
    let mut grids = Vec::new();
    for _ in 0..count {
        let name = r.string();
        let tree_type = r.string();
        assert_eq!(r.string(), "", "no instance parent");
        let (grid_pos, block_pos, end_pos) = (r.i64() as usize, r.i64() as usize, r.i64() as usize);
        assert_eq!(grid_pos, r.at, "{name}: grid position");
        let comps = match tree_type.as_str() {
            "Tree_float_5_4_3" => 1,
            "Tree_vec3s_5_4_3" => 3,
            t => panic!("unexpected tree type {t}"),
        };
        let compression = r.u32();
        assert_eq!(compression, 2, "{name}: active-mask compression only");
        let (meta, meta_order) = r.metadata();
        let map_type = r.string();
        let mut map = [[0.0; 3]; 6];
        for v in &mut map {
            *v = [r.f64(), r.f64(), r.f64()];
        }
        // Topology.
        assert_eq!(r.i32(), 1, "buffer count");
        let background: Vec<f32> = (0..comps).map(|_| r.f32()).collect();
        assert!(background.iter().all(|&c| c.to_bits() == 0), "background +0");
        let (tiles, children) = (r.u32(), r.u32());
        assert_eq!(tiles, 0, "no root tiles");
        let mut root_children = Vec::new();
        // Leaf origins and masks in topology order, to match against the buffers.
        let mut leaf_heads: Vec<([i32; 3], Vec<u64>)> = Vec::new();
        let mut lower_nodes = 0;
        for _ in 0..children {
            let origin = [r.i32(), r.i32(), r.i32()];
            assert!(origin.iter().all(|c| c % 4096 == 0), "root child origin {origin:?}");
            if let Some(prev) = root_children.last() {
                assert!(*prev < origin, "root children sorted");
            }
            root_children.push(origin);
            let child_mask = r.mask(5);
            let value_mask = r.mask(5);
            let mut tiles = Vec::new();
            node_values(&mut r, &value_mask, comps, &mut tiles);
            assert!(tiles.is_empty(), "no active tiles");
            for slot in bits(&child_mask).collect::<Vec<_>>() {
                let l = local(slot, 5);
                let o1 = [0, 1, 2].map(|a| origin[a] + l[a] * 128);
                lower_nodes += 1;
                let child_mask = r.mask(4);
                let value_mask = r.mask(4);
                node_values(&mut r, &value_mask, comps, &mut tiles);
                assert!(tiles.is_empty(), "no active tiles");
                assert!(child_mask.iter().any(|w| *w != 0), "no empty lower node");
                for slot in bits(&child_mask).collect::<Vec<_>>() {
                    let l = local(slot, 4);
                    let o0 = [0, 1, 2].map(|a| o1[a] + l[a] * 8);
                    let mask = r.mask(3);
                    assert!(mask.iter().any(|w| *w != 0), "no empty leaf");
                    leaf_heads.push((o0, mask));
                }
            }
        }
        assert_eq!(block_pos, r.at, "{name}: block position");
        let mut active = BTreeMap::new();
        for (origin, mask) in &leaf_heads {
            assert_eq!(&r.mask(3), mask, "buffer mask repeats the topology's");
            let mut values = Vec::new();
            node_values(&mut r, mask, comps, &mut values);
            for (n, v) in bits(mask).zip(values.chunks_exact(comps)) {
                let l = local(n, 3);
                active.insert([0, 1, 2].map(|a| origin[a] + l[a]), v.to_vec());
            }
        }
        assert_eq!(end_pos, r.at, "{name}: end position");
        grids.push(Grid {
            name,
            tree_type,
            compression,
            meta,
            meta_order,
            map_type,
            map,
            active,
            leaves: leaf_heads.len(),
            lower_nodes,
            root_children,
        });
    }
    assert_eq!(r.at, bytes.len(), "nothing after the last grid");
    File { version, library, uuid, grids }
}

// ---------------------------------------------------------------------------------------
// Expected values

/// Active temperature voxels: finite and above the threshold, with their values.
fn expected_temperature(t: &Field, options: &VdbOptions) -> BTreeMap<[i32; 3], Vec<f32>> {
    let mut out = BTreeMap::new();
    for k in 0..t.depth() {
        for j in 0..t.height() {
            for i in 0..t.width() {
                let v = t.get3(i, j, k);
                if v.is_finite() && v > options.temperature_threshold {
                    out.insert([i as i32, j as i32, k as i32], vec![v]);
                }
            }
        }
    }
    out
}

fn centre_velocity(vel: &MacGrid, i: usize, j: usize, k: usize) -> [f32; 3] {
    let x = 0.5 * (vel.u.get3(i, j, k) + vel.u.get3(i + 1, j, k));
    let y = 0.5 * (vel.v.get3(i, j, k) + vel.v.get3(i, j + 1, k));
    let z = if vel.shape().is_3d() { 0.5 * (vel.w.get3(i, j, k) + vel.w.get3(i, j, k + 1)) } else { 0.0 };
    [x, y, z]
}

fn expected_velocity(t: &Field, vel: &MacGrid, options: &VdbOptions) -> BTreeMap<[i32; 3], Vec<f32>> {
    let hot = expected_temperature(t, options);
    let mut out = BTreeMap::new();
    for k in 0..t.depth() {
        for j in 0..t.height() {
            for i in 0..t.width() {
                let c = centre_velocity(vel, i, j, k);
                let key = [i as i32, j as i32, k as i32];
                let speed = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
                if c.iter().all(|x| x.is_finite())
                    && (hot.contains_key(&key) || speed > options.velocity_threshold)
                {
                    out.insert(key, c.to_vec());
                }
            }
        }
    }
    out
}

/// Bitwise equality of two voxel maps, with the first difference named.
fn assert_same_voxels(grid: &str, got: &BTreeMap<[i32; 3], Vec<f32>>, want: &BTreeMap<[i32; 3], Vec<f32>>) {
    let bits = |m: &BTreeMap<[i32; 3], Vec<f32>>| -> Vec<([i32; 3], Vec<u32>)> {
        m.iter().map(|(k, v)| (*k, v.iter().map(|x| x.to_bits()).collect())).collect()
    };
    let (g, w) = (bits(got), bits(want));
    if g != w {
        let first = g.iter().zip(&w).find(|(a, b)| a != b).map(|(a, b)| format!("{a:?} vs {b:?}"));
        panic!(
            "{grid}: {} active voxels written, {} expected; first difference: {first:?}",
            g.len(),
            w.len()
        );
    }
}

// ---------------------------------------------------------------------------------------
// Fields

/// A small flame: a hot ball, rising and swirling, plus a faint warm haze below the
/// threshold everywhere else.
fn flame(shape: GridShape) -> (Field, MacGrid) {
    let c = ff_grid::Vector3::new(0.5, 0.3, 0.5 * shape.nz() as Real * shape.h());
    let t = Field::from_fn3(shape, Lattice::Centre, |p| {
        let d = (p - c).length();
        if d < 0.2 { 4.0 * (1.0 - d / 0.2) + 1e-2 } else { 1e-4 }
    });
    let vel = MacGrid::from_fn3(shape, |p| {
        let r = p - c;
        ff_grid::Vector3::new(-r.y * 0.3, 0.2 + r.x * 0.3, 0.1 * r.x)
    });
    (t, vel)
}

// ---------------------------------------------------------------------------------------
// Tests

#[test]
fn header_grids_metadata_and_transform() {
    let shape = GridShape::new_3d(20, 30, 12).unwrap();
    let (t, vel) = flame(shape);
    let bytes = fields_vdb(&t, &vel, &VdbOptions::default());
    let f = read_file(&bytes);
    assert_eq!((f.version, f.library), (FILE_FORMAT_VERSION, (10, 0)));
    assert_eq!(FILE_FORMAT_VERSION, 224);
    let groups: Vec<usize> = f.uuid.split('-').map(str::len).collect();
    assert_eq!(groups, [8, 4, 4, 4, 12], "UUID {}", f.uuid);
    let names: Vec<&str> = f.grids.iter().map(|g| g.name.as_str()).collect();
    assert_eq!(names, ["temperature", "vel"]);
    let types: Vec<&str> = f.grids.iter().map(|g| g.tree_type.as_str()).collect();
    assert_eq!(types, ["Tree_float_5_4_3", "Tree_vec3s_5_4_3"]);

    let h = f64::from(shape.h());
    for g in &f.grids {
        assert_eq!(g.compression, 2);
        assert_eq!(g.map_type, "UniformScaleTranslateMap");
        assert_eq!(g.map, [[h / 2.0; 3], [h; 3], [h; 3], [1.0 / h; 3], [1.0 / (h * h); 3], [0.5 / h; 3]]);
        let mut sorted = g.meta_order.clone();
        sorted.sort();
        assert_eq!(g.meta_order, sorted, "metadata sorted by name, as OpenVDB's map is");
        let m = &g.meta;
        assert_eq!(m["name"], Meta::Str(g.name.clone()));
        assert_eq!(m["creator"], Meta::Str("fireflake".into()));
        assert_eq!(m["is_local_space"], Meta::Bool(false));
        assert_eq!(m["is_saved_as_half_float"], Meta::Bool(false));
        assert_eq!(m["file_compression"], Meta::Str("active values".into()));
        assert_eq!(m["file_voxel_count"], Meta::Int64(g.active.len() as i64));
        let lo = [0, 1, 2].map(|a| g.active.keys().map(|k| k[a]).min().unwrap());
        let hi = [0, 1, 2].map(|a| g.active.keys().map(|k| k[a]).max().unwrap());
        assert_eq!((&m["file_bbox_min"], &m["file_bbox_max"]), (&Meta::Vec3i(lo), &Meta::Vec3i(hi)));
    }
    assert_eq!(f.grids[0].meta["class"], Meta::Str("fog volume".into()));
    assert!(!f.grids[0].meta.contains_key("vector_type"));
    assert_eq!(f.grids[1].meta["vector_type"], Meta::Str("contravariant relative".into()));
    // World position of voxel (i, j, k)'s centre: index * scale + translation.
    let world = |i: f64| i * f.grids[0].map[1][0] + f.grids[0].map[0][0];
    assert_eq!((world(0.0), world(3.0)), (0.5 * h, 3.5 * h));
}

#[test]
fn values_match_the_fields_in_3d() {
    let shape = GridShape::new_3d(21, 34, 13).unwrap(); // not multiples of 8
    let (t, vel) = flame(shape);
    let options = VdbOptions::default();
    let f = read_file(&fields_vdb(&t, &vel, &options));
    let want_t = expected_temperature(&t, &options);
    assert!(!want_t.is_empty() && want_t.len() < shape.n_cells() / 2, "a flame in part of the box");
    assert_same_voxels("temperature", &f.grids[0].active, &want_t);
    assert_same_voxels("vel", &f.grids[1].active, &expected_velocity(&t, &vel, &options));
    // By default vel is active exactly where temperature is.
    assert!(f.grids[1].active.keys().eq(f.grids[0].active.keys()));
    assert!(f.grids[1].active.values().any(|v| v[2] != 0.0), "a z component");
}

#[test]
fn a_2d_grid_is_one_voxel_deep_with_no_z_velocity() {
    let shape = GridShape::new(40, 56).unwrap();
    let (t, vel) = {
        let c = ff_grid::Vector::new(0.5, 0.4);
        let t = Field::from_fn(shape, Lattice::Centre, |p| (1.0 - (p - c).length() * 4.0).max(0.0));
        let vel = MacGrid::from_fn(shape, |p| ff_grid::Vector::new(p.y - 0.4, 0.5 - p.x));
        (t, vel)
    };
    let options = VdbOptions::default();
    let f = read_file(&fields_vdb(&t, &vel, &options));
    for g in &f.grids {
        assert!(!g.active.is_empty());
        assert!(g.active.keys().all(|k| k[2] == 0), "{}: k = 0 only", g.name);
    }
    assert!(f.grids[1].active.values().all(|v| v[2].to_bits() == 0), "z velocity +0");
    assert_same_voxels("temperature", &f.grids[0].active, &expected_temperature(&t, &options));
    assert_same_voxels("vel", &f.grids[1].active, &expected_velocity(&t, &vel, &options));
    // With the speed rule on, the swirl is written where it is fast enough, hot or not.
    let fast = VdbOptions { velocity_threshold: 0.2, ..options };
    let f = read_file(&fields_vdb(&t, &vel, &fast));
    let want = expected_velocity(&t, &vel, &fast);
    assert!(want.len() > f.grids[0].active.len(), "more vel than temperature voxels");
    assert_same_voxels("vel", &f.grids[1].active, &want);
}

#[test]
fn only_leaves_with_active_voxels_are_stored() {
    // One hot cell in a 64^3 box: one leaf, one lower node, one root child per grid, and
    // a file whose size is the fixed cost of the tree levels plus that leaf.
    let shape = GridShape::new_3d(64, 64, 64).unwrap();
    let mut t = Field::zeros(shape, Lattice::Centre);
    t.set3(37, 5, 60, 2.5);
    let vel = MacGrid::zeros(shape);
    let bytes = fields_vdb(&t, &vel, &VdbOptions::default());
    let f = read_file(&bytes);
    for g in &f.grids {
        assert_eq!((g.leaves, g.lower_nodes, g.root_children.clone()), (1, 1, vec![[0, 0, 0]]), "{}", g.name);
        assert_eq!(g.active.keys().collect::<Vec<_>>(), [&[37, 5, 60]]);
    }
    assert_eq!(f.grids[1].active[&[37, 5, 60]], [0.0; 3], "a still hot cell: vel active, zero");
    // Per grid: 2 upper masks of 4 KiB, 2 lower masks of 512 B, 2 leaf masks of 64 B.
    let tree_bytes = 2 * 4096 + 2 * 512 + 2 * 64;
    assert!(bytes.len() < 2 * (tree_bytes + 700), "{} bytes", bytes.len());
    // Nothing active: empty trees, no nodes at all.
    let f = read_file(&fields_vdb(&Field::zeros(shape, Lattice::Centre), &vel, &VdbOptions::default()));
    for g in &f.grids {
        assert_eq!((g.leaves, g.root_children.len()), (0, 0));
        assert_eq!(g.meta["file_voxel_count"], Meta::Int64(0));
        assert_eq!(g.meta["file_bbox_min"], Meta::Vec3i([i32::MAX; 3]), "OpenVDB's empty box");
        assert_eq!(g.meta["file_bbox_max"], Meta::Vec3i([i32::MIN; 3]));
    }
}

#[test]
fn trees_spanning_several_nodes_keep_openvdb_order() {
    // 4100 cells along x: two root children; 140 along y: two lower nodes per column.
    let shape = GridShape::new_3d(4100, 140, 2).unwrap();
    let t = Field::from_fn3(shape, Lattice::Centre, |p| {
        let (i, j) = ((p.x * 4100.0) as usize, (p.y * 4100.0) as usize);
        if (i % 97 == 3 || i > 4090) && j % 13 < 3 { 1.0 + (i * 7 + j) as Real * 1e-3 } else { 0.0 }
    });
    let vel = MacGrid::from_fn3(shape, |p| ff_grid::Vector3::new(p.y, -p.x, 0.25));
    let options = VdbOptions::default();
    let f = read_file(&fields_vdb(&t, &vel, &options));
    assert_eq!(f.grids[0].root_children, [[0, 0, 0], [4096, 0, 0]]);
    assert!(f.grids[0].lower_nodes > 2 * 32);
    assert_same_voxels("temperature", &f.grids[0].active, &expected_temperature(&t, &options));
    assert_same_voxels("vel", &f.grids[1].active, &expected_velocity(&t, &vel, &options));
}

#[test]
fn non_finite_values_are_inactive_background() {
    let shape = GridShape::new_3d(16, 16, 16).unwrap();
    let (mut t, mut vel) = flame(shape);
    let hot = (8, 5, 8);
    assert!(t.get3(hot.0, hot.1, hot.2) > 1.0);
    t.set3(hot.0, hot.1, hot.2, Real::NAN);
    t.set3(hot.0 + 1, hot.1, hot.2, Real::INFINITY);
    t.set3(hot.0 + 2, hot.1, hot.2, Real::NEG_INFINITY);
    vel.v.set3(hot.0 - 1, hot.1, hot.2, Real::NAN); // the cells below and above this face
    vel.u.set3(hot.0 - 2, hot.1, hot.2, Real::MAX); // finite face, overflowing average
    vel.u.set3(hot.0 - 1, hot.1, hot.2, Real::MAX);
    let options = VdbOptions::default();
    let f = read_file(&fields_vdb(&t, &vel, &options));
    let c = |i: usize, j: usize| [i as i32, j as i32, hot.2 as i32];
    for i in [hot.0, hot.0 + 1, hot.0 + 2] {
        assert!(!f.grids[0].active.contains_key(&c(i, hot.1)));
    }
    for key in [c(hot.0 - 1, hot.1), c(hot.0 - 1, hot.1 - 1), c(hot.0 - 2, hot.1)] {
        assert!(!f.grids[1].active.contains_key(&key), "vel {key:?}");
    }
    assert!(f.grids.iter().flat_map(|g| g.active.values().flatten()).all(|x| x.is_finite()));
    assert_same_voxels("temperature", &f.grids[0].active, &expected_temperature(&t, &options));
    assert_same_voxels("vel", &f.grids[1].active, &expected_velocity(&t, &vel, &options));
    // A NaN threshold writes nothing, and still a valid file.
    let f = read_file(&fields_vdb(&t, &vel, &VdbOptions { temperature_threshold: Real::NAN, ..options }));
    assert!(f.grids.iter().all(|g| g.active.is_empty()));
}

#[test]
fn same_fields_same_bytes_and_the_uuid_follows_the_content() {
    let shape = GridShape::new_3d(24, 24, 24).unwrap();
    let (t, vel) = flame(shape);
    let options = VdbOptions::default();
    let a = fields_vdb(&t, &vel, &options);
    let b = fields_vdb(&t.clone(), &vel.clone(), &options);
    assert_eq!(a, b);
    let mut t2 = t.clone();
    t2.set3(12, 7, 12, t.get3(12, 7, 12) + 1e-3);
    let c = fields_vdb(&t2, &vel, &options);
    assert_eq!(a.len(), c.len());
    let (ua, uc) = (read_file(&a).uuid, read_file(&c).uuid);
    assert_ne!(ua, uc, "a changed value changes the UUID");
    // Apart from the UUID and the changed value, the bytes are the same.
    let differing = a.iter().zip(&c).filter(|(x, y)| x != y).count();
    assert!(differing <= 36 + 4, "{differing} bytes differ");
    // A reused buffer, longer and full of other bytes, ends up holding the same file.
    let mut reused = vec![0xa5; a.len() * 3];
    fields_vdb_into(&mut reused, &t2, &vel, &options);
    assert_eq!(reused, c);
    fields_vdb_into(&mut reused, &t, &vel, &options);
    assert_eq!(reused, a);
}

#[test]
fn vdb_rs_reads_the_temperature_grid() {
    let shape = GridShape::new_3d(30, 20, 18).unwrap();
    let (t, vel) = flame(shape);
    let options = VdbOptions::default();
    let bytes = fields_vdb(&t, &vel, &options);
    let got = vdb_rs_temperature(&bytes);
    assert_eq!(
        got,
        expected_temperature(&t, &options).into_iter().map(|(k, v)| (k, v[0].to_bits())).collect()
    );
}

/// The temperature grid's active voxels as vdb-rs reads them.
fn vdb_rs_temperature(bytes: &[u8]) -> BTreeMap<[i32; 3], u32> {
    let mut reader = vdb_rs::VdbReader::new(Cursor::new(bytes)).expect("vdb-rs reads the header");
    let mut names = reader.available_grids();
    names.sort();
    assert_eq!(names, ["temperature", "vel"]);
    let grid = reader.read_grid::<f32>("temperature").expect("vdb-rs reads the grid");
    let mut out = BTreeMap::new();
    for (pos, value, level) in grid.iter() {
        assert!(level == vdb_rs::VdbLevel::Voxel, "voxels only");
        let key = [pos.x as i32, pos.y as i32, pos.z as i32];
        assert!(out.insert(key, value.to_bits()).is_none());
    }
    out
}

#[test]
fn frame_paths() {
    assert_eq!(frame_path(0), "fields/frame_00000.vdb");
    assert_eq!(frame_path(123_456), "fields/frame_123456.vdb");
}

#[test]
#[should_panic(expected = "same grid")]
fn mismatched_grids_panic() {
    let a = GridShape::new_3d(8, 8, 8).unwrap();
    let b = GridShape::new_3d(8, 8, 9).unwrap();
    let _ = fields_vdb(&Field::zeros(a, Lattice::Centre), &MacGrid::zeros(b), &VdbOptions::default());
}

#[test]
#[should_panic(expected = "cell-centred")]
fn a_face_field_as_temperature_panics() {
    let a = GridShape::new(8, 8).unwrap();
    let _ = fields_vdb(&Field::zeros(a, Lattice::FaceX), &MacGrid::zeros(a), &VdbOptions::default());
}

#[test]
#[should_panic(expected = "velocity.v")]
fn a_velocity_component_on_the_wrong_lattice_panics() {
    let a = GridShape::new(8, 8).unwrap();
    let mut vel = MacGrid::zeros(a);
    vel.v = Field::zeros(a, Lattice::FaceX);
    let _ = fields_vdb(&Field::zeros(a, Lattice::Centre), &vel, &VdbOptions::default());
}

/// A field of `n` values from a seed: mostly background, some hot, a few non-finite.
fn values(seed: &[u32], n: usize, scale: Real) -> Vec<Real> {
    (0..n)
        .map(|i| {
            let x = seed[i % seed.len()].wrapping_mul(2_654_435_761).wrapping_add(i as u32 * 40_503);
            match x % 16 {
                0..=8 => 0.0,
                9 => 5e-4,
                10 if x.is_multiple_of(97) => Real::NAN,
                11 if x.is_multiple_of(89) => Real::INFINITY,
                _ => ((x >> 8) % 10_000) as Real * scale - 0.2 * scale * 10_000.0,
            }
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Random small fields, 2D and 3D, with random thresholds: both readers give back
    /// exactly the active voxels the rule selects, with their values.
    #[test]
    fn readers_give_back_the_fields(
        nx in 2usize..20, ny in 2usize..20, nz in prop_oneof![Just(1usize), 2usize..12],
        seed in prop::collection::vec(any::<u32>(), 1..16),
        t_threshold in prop_oneof![Just(1e-3 as Real), -1.0 as Real..1.0],
        v_threshold in prop_oneof![Just(Real::INFINITY), 0.0 as Real..0.5],
    ) {
        let shape = if nz == 1 { GridShape::new(nx, ny) } else { GridShape::new_3d(nx, ny, nz) }.unwrap();
        let field = |lattice: Lattice, salt: u32, scale: Real| {
            let (w, h, d) = lattice.dims3(&shape);
            let s: Vec<u32> = seed.iter().map(|x| x ^ salt).collect();
            Field::from_vec(shape, lattice, values(&s, w * h * d, scale)).unwrap()
        };
        let t = field(Lattice::Centre, 0, 1e-3);
        let mut vel = MacGrid::zeros(shape);
        vel.u = field(Lattice::FaceX, 0x1111, 1e-4);
        vel.v = field(Lattice::FaceY, 0x2222, 1e-4);
        if shape.is_3d() {
            vel.w = field(Lattice::FaceZ, 0x3333, 1e-4);
        }
        let options = VdbOptions { temperature_threshold: t_threshold, velocity_threshold: v_threshold };
        let bytes = fields_vdb(&t, &vel, &options);
        let f = read_file(&bytes);
        let want_t = expected_temperature(&t, &options);
        assert_same_voxels("temperature", &f.grids[0].active, &want_t);
        assert_same_voxels("vel", &f.grids[1].active, &expected_velocity(&t, &vel, &options));
        let from_vdb_rs = vdb_rs_temperature(&bytes);
        prop_assert_eq!(from_vdb_rs, want_t.into_iter().map(|(k, v)| (k, v[0].to_bits())).collect::<BTreeMap<_, _>>());
        prop_assert_eq!(bytes, fields_vdb(&t, &vel, &options), "deterministic");
    }
}
