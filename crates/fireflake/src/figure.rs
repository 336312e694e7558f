//! Helpers for composing figures from frames: read, place side by side, write.

use std::path::Path;

use crate::error::{CliError, CliResult};
use crate::output::write_atomic;
use crate::render::encode_png;

/// Reads a PNG as RGB.
pub fn load_png(path: &Path) -> CliResult<RgbImage> {
    image::open(path)
        .map(|i| i.to_rgb8())
        .map_err(|e| CliError::io(format!("cannot read `{}`: {e}", path.display())))
}

/// Writes `img` as a PNG with the best compression, whole or not at all.
pub fn save_png(path: &Path, img: &RgbImage) -> CliResult<()> {
    write_atomic(path, &encode_png(img, true))
}

/// The images in a row, top-aligned, `gap` pixels of `background` between them.
#[must_use]
pub fn hstack(images: &[RgbImage], gap: u32, background: [u8; 3]) -> RgbImage {
    let w = images.iter().map(RgbImage::width).sum::<u32>() + gap * images.len().saturating_sub(1) as u32;
    let h = images.iter().map(RgbImage::height).max().unwrap_or(0);
    let mut out = RgbImage::from_pixel(w, h, image::Rgb(background));
    let mut x = 0;
    for img in images {
        image::imageops::replace(&mut out, img, i64::from(x), 0);
        x += img.width() + gap;
    }
    out
}
/// The image type of frames and figures.
pub use image::RgbImage;
