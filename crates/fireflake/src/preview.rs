//! The animated GIF preview: every few frames, at most 256 pixels across.

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbImage, RgbaImage, imageops};

/// Most frames in a preview.
const MAX_FRAMES: usize = 100;
/// Largest preview side, pixels.
const MAX_SIDE: u32 = 256;

/// Collects preview frames during a run.
#[derive(Debug)]
pub(crate) struct Preview {
    every: usize,
    delay_ms: u32,
    frames: Vec<RgbImage>,
}

impl Preview {
    /// A preview of a run of `frames` frames: every `k`-th frame (at most 100), shown at
    /// 20 frames per second.
    #[must_use]
    pub(crate) fn new(frames: usize) -> Self {
        let every = frames.div_ceil(MAX_FRAMES).max(1);
        Self { every, delay_ms: 50, frames: Vec::new() }
    }

    /// Offers frame `k` (from 1).
    pub(crate) fn add(&mut self, k: usize, img: &RgbImage) {
        if !(k - 1).is_multiple_of(self.every) {
            return;
        }
        let side = img.width().max(img.height());
        let small = if side > MAX_SIDE {
            let f = f64::from(MAX_SIDE) / f64::from(side);
            let (w, h) =
                ((f64::from(img.width()) * f).round() as u32, (f64::from(img.height()) * f).round() as u32);
            imageops::resize(img, w.max(1), h.max(1), imageops::FilterType::Triangle)
        } else {
            img.clone()
        };
        self.frames.push(small);
    }

    /// The GIF's bytes.
    #[must_use]
    pub(crate) fn encode(self) -> Vec<u8> {
        let mut buf = Vec::new();
        {
            let mut enc = GifEncoder::new_with_speed(&mut buf, 20);
            let _ = enc.set_repeat(Repeat::Infinite);
            for img in self.frames {
                let rgba: RgbaImage = image::DynamicImage::ImageRgb8(img).into_rgba8();
                let frame = Frame::from_parts(rgba, 0, 0, Delay::from_numer_denom_ms(self.delay_ms, 1));
                if enc.encode_frame(frame).is_err() {
                    break;
                }
            }
        }
        buf
    }
}
