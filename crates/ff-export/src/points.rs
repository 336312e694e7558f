//! Sparks as CSV (one row per spark) and as a binary PLY point cloud.

use std::fmt::Write as _;

use ff_forces::{SparkKind, SparkSet};
use ff_grid::Dim;

/// The CSV header row of the built-in columns of 2D sparks (the sparks' named columns
/// follow `kind`).
pub const CSV_HEADER: &str = "id,x,y,vx,vy,temperature,eta,radius,age,kind";

/// The CSV header row of 3D sparks: `z` after `y`, `vz` after `vy`.
pub const CSV_HEADER_3D: &str = "id,x,y,z,vx,vy,vz,temperature,eta,radius,age,kind";

/// The `kind` column's spelling.
#[must_use]
pub fn kind_name(k: SparkKind) -> &'static str {
    match k {
        SparkKind::NearFlame => "near",
        SparkKind::Dispersed => "dispersed",
    }
}

/// The sparks as CSV: [`CSV_HEADER`] ([`CSV_HEADER_3D`] in 3D) and the names of the sparks' named columns (the
/// per-spark state forces declare, e.g. `ember_temperature`), then one row per spark in
/// store order. Without named columns the bytes are exactly those of earlier versions.
/// Numbers
/// use Rust's shortest round-trip formatting, so the same sparks give the same bytes and
/// every value parses back to the same `f32`.
#[must_use]
pub fn sparks_csv<D: Dim>(s: &SparkSet<D>) -> String {
    let mut out = String::with_capacity(64 + s.len() * 96);
    out.push_str(if D::DIM == 3 { CSV_HEADER_3D } else { CSV_HEADER });
    for name in s.column_names() {
        out.push(',');
        out.push_str(name);
    }
    out.push('\n');
    for i in 0..s.len() {
        let (p, v) = (s.positions()[i].to_vec3(), s.velocities()[i].to_vec3());
        if D::DIM == 3 {
            let _ = write!(out, "{},{},{},{},{},{},{},", s.ids()[i], p.x, p.y, p.z, v.x, v.y, v.z);
        } else {
            let _ = write!(out, "{},{},{},{},{},", s.ids()[i], p.x, p.y, v.x, v.y);
        }
        let _ = writeln!(
            out,
            "{},{},{},{},{}",
            s.temperatures()[i],
            s.etas()[i],
            s.radii()[i],
            s.ages()[i],
            kind_name(s.kinds()[i])
        );
        if s.column_names().next().is_some() {
            out.pop(); // the row's newline: the named columns go before it
            for (_, values) in s.named_columns() {
                let _ = write!(out, ",{}", values[i]);
            }
            out.push('\n');
        }
    }
    out
}

/// The sparks as a binary little-endian PLY point cloud (Houdini, Blender): `float x y z`
/// (z = 0 in 2D), `vx vy` (and `vz` in 3D), `temperature eta radius age`, one `float` per named column (in the
/// order they were added), `uint id` (ids beyond `u32::MAX`, which a run does not reach,
/// are stored as `u32::MAX`) and `uchar kind` (0 near-flame, 1 dispersed).
#[must_use]
pub fn sparks_ply<D: Dim>(s: &SparkSet<D>, comment: &str) -> Vec<u8> {
    let n = s.len();
    let mut header = String::from("ply\nformat binary_little_endian 1.0\n");
    for line in comment.lines() {
        let _ = writeln!(header, "comment {line}");
    }
    header.push_str("comment kind: 0 = near-flame, 1 = dispersed\n");
    let _ = writeln!(header, "element vertex {n}");
    let vz: &[&str] = if D::DIM == 3 { &["vz"] } else { &[] };
    let names = ["x", "y", "z", "vx", "vy"].iter().chain(vz).chain(&["temperature", "eta", "radius", "age"]);
    for name in names {
        let _ = writeln!(header, "property float {name}");
    }
    for name in s.column_names() {
        let _ = writeln!(header, "property float {name}");
    }
    header.push_str("property uint id\nproperty uchar kind\nend_header\n");
    let mut out = Vec::with_capacity(header.len() + n * 41);
    out.extend_from_slice(header.as_bytes());
    for i in 0..n {
        let (p, v) = (s.positions()[i].to_vec3(), s.velocities()[i].to_vec3());
        for x in [p.x, p.y, p.z, v.x, v.y] {
            out.extend_from_slice(&x.to_le_bytes());
        }
        if D::DIM == 3 {
            out.extend_from_slice(&v.z.to_le_bytes());
        }
        for x in [s.temperatures()[i], s.etas()[i], s.radii()[i], s.ages()[i]] {
            out.extend_from_slice(&x.to_le_bytes());
        }
        for (_, values) in s.named_columns() {
            out.extend_from_slice(&values[i].to_le_bytes());
        }
        let id = u32::try_from(s.ids()[i]).unwrap_or(u32::MAX);
        out.extend_from_slice(&id.to_le_bytes());
        out.push(s.kinds()[i] as u8);
    }
    out
}

#[cfg(test)]
mod tests {
    use ff_forces::NewSpark;
    use ff_grid::Vector;

    use super::*;

    fn sparks() -> SparkSet {
        let mut s = SparkSet::new();
        for id in [3, 9] {
            let f = id as f32;
            s.push(NewSpark {
                id,
                position: Vector::new(0.1 * f, 0.3),
                velocity: Vector::new(-0.5, 1.0 / 3.0),
                radius: 0.004,
                eta: 1.0,
            });
        }
        s
    }

    #[test]
    fn csv_rows_round_trip_every_float() {
        let s = sparks();
        let csv = sparks_csv(&s);
        let rows: Vec<&str> = csv.lines().collect();
        assert_eq!(rows[0], CSV_HEADER);
        assert_eq!(rows.len(), 3);
        let c: Vec<&str> = rows[2].split(',').collect();
        assert_eq!(c[0], "9");
        assert_eq!(c[1].parse::<f32>().unwrap(), s.positions()[1].x);
        assert_eq!(c[4].parse::<f32>().unwrap(), 1.0 / 3.0);
        assert_eq!(c[9], "near");
    }

    #[test]
    fn ply_is_binary_little_endian_with_one_vertex_per_spark() {
        let ply = sparks_ply(&sparks(), "test");
        let end = ply.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        let header = std::str::from_utf8(&ply[..end]).unwrap();
        assert!(header.starts_with("ply\nformat binary_little_endian 1.0\ncomment test\n"));
        assert!(header.contains("element vertex 2\n"));
        assert_eq!(ply.len() - end, 2 * 41);
        assert_eq!(f32::from_le_bytes(ply[end..end + 4].try_into().unwrap()), 0.3);
    }

    /// 3D sparks: `z` after `y` and `vz` after `vy` in the CSV; the real `z` and a `vz`
    /// property in the PLY.
    #[test]
    fn three_d_sparks_carry_z_and_vz() {
        let mut s: SparkSet<ff_grid::D3> = SparkSet::new();
        s.push(NewSpark {
            id: 4,
            position: ff_grid::Vector3::new(0.1, 0.2, 0.7),
            velocity: ff_grid::Vector3::new(-0.5, 1.0 / 3.0, 0.25),
            radius: 0.004,
            eta: 1.0,
        });
        let csv = sparks_csv(&s);
        let rows: Vec<&str> = csv.lines().collect();
        assert_eq!(rows[0], "id,x,y,z,vx,vy,vz,temperature,eta,radius,age,kind");
        let c: Vec<&str> = rows[1].split(',').collect();
        assert_eq!((c[3], c[6], c[11]), ("0.7", "0.25", "near"));
        let ply = sparks_ply(&s, "test");
        let end = ply
            .windows(11)
            .position(|w| {
                w == b"end_header
"
            })
            .unwrap()
            + 11;
        let header = std::str::from_utf8(&ply[..end]).unwrap();
        assert!(
            header.contains(
                "property float vy
property float vz
property float temperature
"
            ),
            "{header}"
        );
        let float = |k: usize| f32::from_le_bytes(ply[end + 4 * k..end + 4 * k + 4].try_into().unwrap());
        assert_eq!((float(2), float(5)), (0.7, 0.25));
        assert_eq!(ply.len() - end, 10 * 4 + 4 + 1); // ten floats, the id, the kind
    }

    /// A force's named column is exported after the built-in attributes, in both formats.
    #[test]
    fn named_columns_follow_the_built_in_attributes() {
        let mut s = sparks();
        s.add_column("ember_temperature", 0.0);
        s.column_mut("ember_temperature").unwrap().copy_from_slice(&[0.25, 0.75]);
        let csv = sparks_csv(&s);
        let rows: Vec<&str> = csv.lines().collect();
        assert_eq!(rows[0], format!("{CSV_HEADER},ember_temperature"));
        assert!(rows[1].ends_with(",near,0.25") && rows[2].ends_with(",near,0.75"), "{csv}");
        let ply = sparks_ply(&s, "test");
        let end = ply.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        let header = std::str::from_utf8(&ply[..end]).unwrap();
        assert!(header.contains("property float age\nproperty float ember_temperature\nproperty uint id\n"));
        assert_eq!(ply.len() - end, 2 * 45);
        let at = end + 9 * 4; // the tenth float of the first vertex
        assert_eq!(f32::from_le_bytes(ply[at..at + 4].try_into().unwrap()), 0.25);
    }
}
