//! Reading and writing fields as numpy `.npy` files (format version 1.0).
//!
//! A field of `width x height` values is stored as a C-ordered `float32` array of shape
//! `(height, width)`: `numpy.load("T.npy")[j, i]` is cell `(i, j)`, row 0 at the bottom
//! (use `origin="lower"` with matplotlib's `imshow`). A 3D field is a `(depth, height,
//! width)` array, z slowest: `numpy.load("T.npy")[k, j, i]` is cell `(i, j, k)`. Reading
//! also accepts `float64` (`<f8`) arrays, converted to `f32`.

use std::io::{Read, Write};

use crate::field::{Field, GridError, GridShape, Lattice};
use crate::math::Real;

const MAGIC: &[u8; 6] = b"\x93NUMPY";
/// Headers larger than this are refused (numpy itself writes well under 200 bytes).
const MAX_HEADER: usize = 1 << 16;

/// Errors of `.npy` I/O.
#[derive(Debug, thiserror::Error)]
pub enum NpyError {
    /// The underlying reader or writer failed.
    #[error("npy I/O failed: {0}")]
    Io(#[from] std::io::Error),
    /// The bytes are not a `.npy` file this crate understands.
    #[error("not a supported .npy file: {0}")]
    Format(String),
    /// The array does not fit a field.
    #[error(transparent)]
    Grid(#[from] GridError),
}

/// A 2D or 3D array read from a `.npy` file: `depth` slices of `height` rows of `width`
/// values, row-major (`depth` is `None` for a 2D array).
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Values along the last axis.
    pub width: usize,
    /// Values along the second-to-last axis.
    pub height: usize,
    /// Values along the first axis of a 3D array; `None` for a 2D array.
    pub depth: Option<usize>,
    /// Row-major values.
    pub data: Vec<Real>,
}

impl NpyArray {
    /// Interprets the array as a field on `lattice` of `shape`; fails when the array's
    /// shape is not the lattice's.
    pub fn into_field(self, shape: GridShape, lattice: Lattice) -> Result<Field, NpyError> {
        let (w, h, d) = lattice.dims3(&shape);
        let expected = shape.is_3d().then_some(d);
        if (self.width, self.height, self.depth) != (w, h, expected) {
            let text = |d: Option<usize>, h: usize, w: usize| match d {
                Some(d) => format!("({d}, {h}, {w})"),
                None => format!("({h}, {w})"),
            };
            return Err(NpyError::Format(format!(
                "array shape {} does not match the {lattice:?} lattice shape {}",
                text(self.depth, self.height, self.width),
                text(expected, h, w)
            )));
        }
        Ok(Field::from_vec(shape, lattice, self.data)?)
    }
}

/// Writes `field` as a `(height, width)` `float32` `.npy` array, or `(depth, height,
/// width)` for a field of a 3D grid.
pub fn write_npy<W: Write>(mut w: W, field: &Field) -> Result<(), NpyError> {
    let dims = if field.shape().is_3d() {
        format!("({}, {}, {})", field.depth(), field.height(), field.width())
    } else {
        format!("({}, {})", field.height(), field.width())
    };
    let dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {dims}, }}");
    // magic (6) + version (2) + header length (2) + dict + padding + '\n', a multiple of 64.
    let unpadded = 10 + dict.len() + 1;
    let pad = (64 - unpadded % 64) % 64;
    let header_len = dict.len() + pad + 1;
    let mut header = Vec::with_capacity(10 + header_len);
    header.extend_from_slice(MAGIC);
    header.extend_from_slice(&[1, 0]);
    header.extend_from_slice(&(header_len as u16).to_le_bytes());
    header.extend_from_slice(dict.as_bytes());
    header.resize(header.len() + pad, b' ');
    header.push(b'\n');
    w.write_all(&header)?;
    let mut bytes = Vec::with_capacity(field.as_slice().len() * 4);
    for &x in field.as_slice() {
        bytes.extend_from_slice(&x.to_le_bytes());
    }
    w.write_all(&bytes)?;
    w.flush()?;
    Ok(())
}

/// Reads a 2D or 3D `float32` or `float64` little-endian, C-ordered `.npy` array.
pub fn read_npy<R: Read>(mut r: R) -> Result<NpyArray, NpyError> {
    let mut pre = [0u8; 8];
    r.read_exact(&mut pre)?;
    if &pre[..6] != MAGIC {
        return Err(NpyError::Format("missing the \\x93NUMPY magic".into()));
    }
    let header_len = match pre[6] {
        1 => {
            let mut b = [0u8; 2];
            r.read_exact(&mut b)?;
            usize::from(u16::from_le_bytes(b))
        }
        2 | 3 => {
            let mut b = [0u8; 4];
            r.read_exact(&mut b)?;
            u32::from_le_bytes(b) as usize
        }
        v => {
            return Err(NpyError::Format(format!("format version {v} is not supported")));
        }
    };
    if header_len > MAX_HEADER {
        return Err(NpyError::Format(format!("header of {header_len} bytes is too large")));
    }
    let mut header = vec![0u8; header_len];
    r.read_exact(&mut header)?;
    let header = String::from_utf8(header).map_err(|_| NpyError::Format("header is not UTF-8".into()))?;
    let descr = dict_value(&header, "descr")?;
    let elem = match descr.trim_matches(|c| c == '\'' || c == '"') {
        "<f4" => 4,
        "<f8" => 8,
        d => {
            return Err(NpyError::Format(format!("dtype {d} is not supported (need <f4 or <f8)")));
        }
    };
    if dict_value(&header, "fortran_order")? != "False" {
        return Err(NpyError::Format("Fortran-ordered arrays are not supported".into()));
    }
    let shape = dict_value(&header, "shape")?;
    let dims: Vec<usize> = shape
        .trim_matches(|c| c == '(' || c == ')')
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| NpyError::Format(format!("bad shape {shape}"))))
        .collect::<Result<_, _>>()?;
    let (depth, height, width) = match dims[..] {
        [height, width] => (None, height, width),
        [depth, height, width] => (Some(depth), height, width),
        _ => return Err(NpyError::Format(format!("shape {shape} is not 2D or 3D"))),
    };
    let count = width
        .checked_mul(height)
        .and_then(|c| c.checked_mul(depth.unwrap_or(1)))
        .filter(|&c| c <= crate::field::MAX_CELLS * 2)
        .ok_or_else(|| NpyError::Format(format!("shape {shape} is too large")))?;
    let mut raw = vec![0u8; count * elem];
    r.read_exact(&mut raw)?;
    let data = if elem == 4 {
        raw.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
    } else {
        raw.chunks_exact(8)
            .map(|b| f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]) as f32)
            .collect()
    };
    Ok(NpyArray { width, height, depth, data })
}

/// The text of `'key': value` in a numpy header dict (a tuple value kept whole).
fn dict_value<'a>(header: &'a str, key: &str) -> Result<&'a str, NpyError> {
    let missing = || NpyError::Format(format!("header has no '{key}'"));
    let start = header
        .find(&format!("'{key}'"))
        .or_else(|| header.find(&format!("\"{key}\"")))
        .ok_or_else(missing)?;
    let rest = &header[start + key.len() + 2..];
    let rest = rest.trim_start().strip_prefix(':').ok_or_else(missing)?.trim_start();
    let end = if rest.starts_with('(') { rest.find(')').map(|e| e + 1) } else { rest.find([',', '}']) }
        .ok_or_else(missing)?;
    Ok(rest[..end].trim())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_64_byte_aligned_and_round_trips() {
        let shape = GridShape::new(5, 3).unwrap();
        let f = Field::from_fn(shape, Lattice::FaceX, |p| p.x * 10.0 + p.y);
        let mut buf = Vec::new();
        write_npy(&mut buf, &f).unwrap();
        let header_len = u16::from_le_bytes([buf[8], buf[9]]) as usize;
        assert_eq!((10 + header_len) % 64, 0);
        assert_eq!(buf.len(), 10 + header_len + 4 * 6 * 3);
        let back = read_npy(&buf[..]).unwrap();
        assert_eq!((back.width, back.height), (6, 3));
        assert_eq!(back.into_field(shape, Lattice::FaceX).unwrap(), f);
    }

    #[test]
    fn a_3d_field_is_written_z_slowest_and_round_trips() {
        let shape = GridShape::new_3d(5, 3, 4).unwrap();
        let f = Field::from_fn3(shape, Lattice::FaceZ, |p| p.x * 100.0 + p.y * 10.0 + p.z);
        let mut buf = Vec::new();
        write_npy(&mut buf, &f).unwrap();
        let text = String::from_utf8_lossy(&buf[..128]).into_owned();
        assert!(text.contains("'shape': (5, 3, 5)"), "{text}");
        let back = read_npy(&buf[..]).unwrap();
        assert_eq!(back.depth, Some(5));
        assert_eq!(back.data[f.idx3(1, 2, 3)], f.get3(1, 2, 3));
        assert!(back.clone().into_field(shape, Lattice::Centre).is_err());
        assert_eq!(back.into_field(shape, Lattice::FaceZ).unwrap(), f);
    }

    #[test]
    fn reads_float64_and_rejects_other_dtypes() {
        let dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (1, 2), }";
        let mut buf = Vec::from(&MAGIC[..]);
        buf.extend_from_slice(&[1, 0]);
        buf.extend_from_slice(&(dict.len() as u16 + 1).to_le_bytes());
        buf.extend_from_slice(dict.as_bytes());
        buf.push(b'\n');
        buf.extend_from_slice(&1.5f64.to_le_bytes());
        buf.extend_from_slice(&(-2.0f64).to_le_bytes());
        let a = read_npy(&buf[..]).unwrap();
        assert_eq!(a.data, vec![1.5, -2.0]);
        let bad = String::from_utf8(buf[10..10 + dict.len()].to_vec()).unwrap().replace("<f8", "<i4");
        let mut buf2 = Vec::from(&MAGIC[..]);
        buf2.extend_from_slice(&[1, 0]);
        buf2.extend_from_slice(&(bad.len() as u16 + 1).to_le_bytes());
        buf2.extend_from_slice(bad.as_bytes());
        buf2.push(b'\n');
        assert!(matches!(read_npy(&buf2[..]), Err(NpyError::Format(m)) if m.contains("<i4")));
    }

    #[test]
    fn truncated_and_garbage_input_are_errors() {
        assert!(read_npy(&b"hello world"[..]).is_err());
        let shape = GridShape::new(4, 4).unwrap();
        let mut buf = Vec::new();
        write_npy(&mut buf, &Field::zeros(shape, Lattice::Centre)).unwrap();
        assert!(read_npy(&buf[..buf.len() - 1]).is_err());
        let wrong = read_npy(&buf[..]).unwrap().into_field(shape, Lattice::FaceX);
        assert!(wrong.is_err());
    }
}
