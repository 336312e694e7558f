//! 3D frames: a 384 x 384 frame of the synthetic plume on a 128^3 grid with 20,000
//! sparks, on one and two threads (`cargo bench -p fireflake --bench render3d`).

#[path = "../tests/plume/mod.rs"]
mod plume;

use criterion::{Criterion, criterion_group, criterion_main};
use ff_grid::GridShape;
use fireflake::render::RenderSettings;
use fireflake::render3d::Renderer3;

fn frame(c: &mut Criterion) {
    let shape = GridShape::new_3d(128, 128, 128).unwrap();
    let temperature = plume::plume_temperature(shape);
    let s = plume::plume_sparks(&temperature, 20_000);
    let input = s.input3(&temperature, 1.0 / 24.0, 8.0);
    let camera = ff_sim::Camera::framing(shape.extent3().to_array());
    let mut group = c.benchmark_group("render3d");
    group.sample_size(20);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut r = Renderer3::new(shape, camera, RenderSettings::default());
        assert_eq!(r.size(), (384, 384));
        let mut img = r.render(&input);
        group.bench_function(format!("frame_128c_384px_20k_sparks/{threads}t"), |b| {
            b.iter(|| pool.install(|| r.render_into(&input, &mut img)));
        });
    }
    group.finish();
}

criterion_group!(benches, frame);
criterion_main!(benches);
