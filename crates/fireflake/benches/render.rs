//! 2D frames: a 256 x 256 frame of a synthetic plume with 50,000 sparks, streaks and
//! glow as the default look draws them, warm renderer, on rayon's global pool
//! (`cargo bench -p fireflake --bench render`; `RAYON_NUM_THREADS=1` for one thread).
//! `cargo xtask bench` reports `render/frame_256px_50k_sparks` as `render_ms_50k_sparks`.

#[path = "../tests/plume/mod.rs"]
mod plume;

use criterion::{Criterion, criterion_group, criterion_main};
use ff_export::exr::Layers;
use ff_grid::GridShape;
use fireflake::render::{RenderSettings, Renderer};

fn frame(c: &mut Criterion) {
    let shape = GridShape::new(256, 256).unwrap();
    let temperature = plume::plume_temperature_2d(shape);
    let s = plume::plume_sparks_2d(&temperature, 50_000);
    // The default scene's step and life.
    let input = s.input(&temperature, 0.1, 8.0);
    let mut group = c.benchmark_group("render");
    group.sample_size(30);
    let mut r = Renderer::new(shape, RenderSettings::default());
    assert_eq!(r.size(), (256, 256));
    let _ = r.render(&input);
    group.bench_function("frame_256px_50k_sparks", |b| b.iter(|| r.render(&input)));
    let mut layers = Layers::default();
    let _ = r.render_with_layers(&input, &mut layers);
    group.bench_function("frame_256px_50k_sparks_layers", |b| {
        b.iter(|| r.render_with_layers(&input, &mut layers));
    });
    group.finish();
}

criterion_group!(benches, frame);
criterion_main!(benches);
