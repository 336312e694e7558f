//! Encoding one 512 x 512 OpenEXR frame ([`ff_export::exr::frame_exr_with`]) in each
//! compression, single-threaded: a 2D frame (flame and sparks) and a 3D one (with the
//! flame's alpha and the depth). The layers are synthetic but shaped like a frame's: a
//! smooth plume of HDR flame light over the dark night, a few hundred spark streaks, and
//! in 3D the ray march's fine per-pixel grain and a depth that steps between the flame,
//! the sparks and the far background.
//!
//! `FF_EXR_BENCH_FRAMES=a.exr,b.exr` benches those frames too (read back with
//! [`ff_export::exr::read_frame_exr`]), for instance the frames of a real run.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use ff_export::exr::{DEPTH_FAR, ExrCompression, Layers, frame_exr_with, light_of_display, spark_alpha};
use ff_grid::seed::SplitMix64;

const SIZE: usize = 512;

/// A frame's layers: `three_d` adds the march's grain, the flame's alpha and the depth.
fn frame(three_d: bool) -> Layers {
    let mut layers = Layers::default();
    layers.reset(SIZE, SIZE, three_d);
    let mut rng = SplitMix64::new(7);
    let n = SIZE as f32;
    for y in 0..SIZE {
        for x in 0..SIZE {
            let (u, v) = (x as f32 / n - 0.5, 1.0 - y as f32 / n);
            let width = 0.08 + 0.12 * v;
            let heat = (-(u * u) / (width * width)).exp() * (1.1 - v).max(0.0);
            let grain = if three_d { 1.0 + 0.04 * (rng.next_unit() - 0.5) } else { 1.0 };
            let t = (heat * grain).min(1.0);
            // A blackbody-like ramp in display values, as the renderer's.
            let display = [0.01 + 0.99 * (2.0 * t).min(1.0), 0.008 + 0.95 * t * t, 0.016 + 0.85 * t.powi(4)];
            let i = y * SIZE + x;
            layers.flame[i] = display.map(light_of_display);
            if three_d {
                let alpha = (1.6 * t).min(1.0);
                layers.flame_alpha.as_mut().expect("3D layers")[i] = alpha;
                layers.depth.as_mut().expect("3D layers")[i] =
                    if alpha > 0.5 { 2.0 + 0.3 * u } else { DEPTH_FAR };
            }
        }
    }
    for _ in 0..400 {
        let (cx, cy) = (rng.next_unit() * n, rng.next_unit() * n);
        let (vx, vy) = (rng.next_unit() * 12.0 - 6.0, -8.0 * rng.next_unit());
        let light = [1.6, 0.9 + 0.4 * rng.next_unit(), 0.4];
        let z = 1.5 + rng.next_unit();
        for k in 0..8 {
            let (px, py) = (cx + vx * k as f32 / 8.0, cy + vy * k as f32 / 8.0);
            for dy in -3i32..=3 {
                for dx in -3i32..=3 {
                    let (x, y) = (px as i32 + dx, py as i32 + dy);
                    if x < 0 || y < 0 || x >= SIZE as i32 || y >= SIZE as i32 {
                        continue;
                    }
                    let w = (-((dx * dx + dy * dy) as f32) / 3.0).exp() * 0.3;
                    let i = y as usize * SIZE + x as usize;
                    let s = &mut layers.sparks[i];
                    for c in 0..3 {
                        s[c] += w * light[c];
                    }
                    if let Some(d) = layers.depth.as_mut()
                        && w > 0.15
                    {
                        d[i] = d[i].min(z);
                    }
                }
            }
        }
    }
    for s in &mut layers.sparks {
        s[3] = spark_alpha([s[0], s[1], s[2]]);
    }
    layers
}

fn bench(c: &mut Criterion) {
    let mut frames = vec![("2d".to_string(), frame(false)), ("3d".to_string(), frame(true))];
    if let Ok(paths) = std::env::var("FF_EXR_BENCH_FRAMES") {
        for (k, path) in paths.split(',').filter(|p| !p.is_empty()).enumerate() {
            let bytes = std::fs::read(path).expect("a frame to read");
            let frame = ff_export::exr::read_frame_exr(&bytes).expect("an OpenEXR frame");
            frames.push((format!("file{k}"), frame.layers));
        }
    }
    for (name, layers) in frames {
        let mut group = c.benchmark_group(format!("exr_frame_{}x{}_{name}", layers.width, layers.height));
        group.sample_size(20);
        for compression in ExrCompression::ALL {
            let bytes = frame_exr_with(&layers, compression).expect("a valid frame");
            eprintln!("{name} {:>5}: {:>8} bytes", compression.name(), bytes.len());
            group.bench_function(compression.name(), |b| {
                b.iter(|| frame_exr_with(black_box(&layers), compression).expect("a valid frame"));
            });
        }
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
