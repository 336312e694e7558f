//! Draws a synthetic 3D flame with its sparks and writes the frames as PNG.
//!
//! ```text
//! cargo run --release -p fireflake --example plume3d -- OUT_PREFIX [CELLS] [SPARKS] [SCALE]
//! ```
//!
//! writes `OUT_PREFIX-glow.png`, `OUT_PREFIX-kind.png` and `OUT_PREFIX-speed.png`: a
//! `CELLS`^3 flame (default 128) and `SPARKS` sparks (default 4000), seen through the
//! default camera of the grid, `SCALE` (default 1) times the narrowest frame.

#[path = "../tests/plume/mod.rs"]
mod plume;

use std::time::Instant;

use ff_grid::GridShape;
use fireflake::render::{ColorBy, RenderSettings, encode_png};
use fireflake::render3d::Renderer3;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let prefix =
        args.next().ok_or_else(|| anyhow::anyhow!("usage: plume3d OUT_PREFIX [CELLS] [SPARKS] [SCALE]"))?;
    let cells: usize = args.next().map_or(Ok(128), |a| a.parse())?;
    let n: usize = args.next().map_or(Ok(4000), |a| a.parse())?;
    let scale: u32 = args.next().map_or(Ok(1), |a| a.parse())?;
    let shape = GridShape::new_3d(cells, cells, cells)?;
    let temperature = plume::plume_temperature(shape);
    let s = plume::plume_sparks(&temperature, n);
    let input = s.input3(&temperature, 1.0 / 24.0, 8.0);
    let camera = ff_sim::Camera::framing(shape.extent3().to_array());
    for (name, color_by) in [("glow", ColorBy::Glow), ("kind", ColorBy::Kind), ("speed", ColorBy::Speed)] {
        let mut r =
            Renderer3::new(shape, camera, RenderSettings { color_by, scale, ..RenderSettings::default() });
        let mut img = r.render(&input);
        // The fastest of a few frames: the cost of a warm renderer.
        let mut ms = f64::INFINITY;
        for _ in 0..5 {
            let t = Instant::now();
            r.render_into(&input, &mut img);
            ms = ms.min(t.elapsed().as_secs_f64() * 1e3);
        }
        let path = format!("{prefix}-{name}.png");
        std::fs::write(&path, encode_png(&img, false))?;
        println!("{path}: {} x {}, {ms:.1} ms", img.width(), img.height());
    }
    Ok(())
}
