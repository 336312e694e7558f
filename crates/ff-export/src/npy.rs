//! Fields as NumPy `.npy` arrays (ff-grid's layout).

use ff_grid::Field;

/// A field as `.npy` bytes (ff-grid's layout: `(height, width)` `float32`, row 0 at the
/// bottom; `(depth, height, width)` in 3D, z slowest).
#[must_use]
pub fn field_npy(f: &Field) -> Vec<u8> {
    let mut out = Vec::with_capacity(128 + f.as_slice().len() * 4);
    ff_grid::npy::write_npy(&mut out, f).expect("writing into memory does not fail");
    out
}
