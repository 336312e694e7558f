//! Draws the synthetic 2D flame of the `render` benchmark with its sparks and writes the
//! frames as PNG.
//!
//! ```text
//! cargo run --release -p fireflake --example plume2d -- OUT_PREFIX [CELLS] [SPARKS] [SCALE]
//! ```
//!
//! writes `OUT_PREFIX-glow.png`, `OUT_PREFIX-kind.png` and `OUT_PREFIX-speed.png`: a
//! `CELLS`^2 flame (default 256) and `SPARKS` sparks (default 50,000), `SCALE` (default
//! 1) pixels per cell.

#[path = "../tests/plume/mod.rs"]
mod plume;

use std::time::Instant;

use ff_grid::GridShape;
use fireflake::render::{ColorBy, RenderSettings, Renderer, encode_png};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let prefix =
        args.next().ok_or_else(|| anyhow::anyhow!("usage: plume2d OUT_PREFIX [CELLS] [SPARKS] [SCALE]"))?;
    let cells: usize = args.next().map_or(Ok(256), |a| a.parse())?;
    let n: usize = args.next().map_or(Ok(50_000), |a| a.parse())?;
    let scale: u32 = args.next().map_or(Ok(1), |a| a.parse())?;
    let shape = GridShape::new(cells, cells)?;
    let temperature = plume::plume_temperature_2d(shape);
    let s = plume::plume_sparks_2d(&temperature, n);
    let input = s.input(&temperature, 0.1, 8.0);
    for (name, color_by) in [("glow", ColorBy::Glow), ("kind", ColorBy::Kind), ("speed", ColorBy::Speed)] {
        let mut r = Renderer::new(shape, RenderSettings { color_by, scale, ..RenderSettings::default() });
        let mut img = r.render(&input);
        // The fastest of a few frames: the cost of a warm renderer.
        let mut ms = f64::INFINITY;
        for _ in 0..5 {
            let t = Instant::now();
            img = r.render(&input);
            ms = ms.min(t.elapsed().as_secs_f64() * 1e3);
        }
        let path = format!("{prefix}-{name}.png");
        std::fs::write(&path, encode_png(&img, false))?;
        println!("{path}: {} x {}, {ms:.1} ms", img.width(), img.height());
    }
    Ok(())
}
