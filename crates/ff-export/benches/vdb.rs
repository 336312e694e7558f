//! The OpenVDB writer on a production-sized 3D frame, on the calling thread.
//!
//! A 128 x 160 x 128 grid (2.6 M cells) holding a flame: a hot plume rising from the
//! floor (a cone of temperature over about 15% of the cells, a faint haze below the
//! threshold elsewhere) in air that moves everywhere, as it does in a closed box.
//!
//! `vdb/default`: [`VdbOptions::default`], `vel` active where `temperature` is.
//! `vdb/speed_rule`: `vel` also active where the speed is above `1e-3` (nearly every cell
//! here: the densest file the writer makes of this frame).
//! `vdb/<rule>_into`: the same through [`fields_vdb_into`] with one buffer kept across
//! iterations, as a run writing a file per frame can.
//!
//! Each prints its file size once. Throughput is in grid cells per second.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use ff_export::vdb::{VdbOptions, fields_vdb, fields_vdb_into};
use ff_grid::{Field, GridShape, Lattice, MacGrid, Real, Vector3};

/// The bench frame: temperature and velocity of a plume in a 128 x 160 x 128 box.
fn frame() -> (Field, MacGrid) {
    let shape = GridShape::new_3d(128, 160, 128).expect("a valid grid");
    let (cx, cz) = (0.5, 0.5);
    let height = 160.0 * shape.h();
    let plume = move |p: Vector3| {
        // A cone: radius 0.32 at the floor, narrowing to 0.08 at the top.
        let r = ((p.x - cx).powi(2) + (p.z - cz).powi(2)).sqrt();
        let radius = 0.32 - 0.24 * p.y / height;
        (1.0 - r / radius).max(0.0)
    };
    let temperature = Field::from_fn3(shape, Lattice::Centre, |p| {
        let s = plume(p);
        if s > 0.0 { 5.0 * s * (-(p.y as f64) as Real).exp() + 2e-3 } else { 1e-4 }
    });
    let velocity = MacGrid::from_fn3(shape, |p| {
        let s = plume(p);
        let swirl = 0.05 * ((p.y * 9.0).sin() + 1.2);
        Vector3::new(-(p.z - cz) * swirl, 0.02 + 0.4 * s, (p.x - cx) * swirl)
    });
    (temperature, velocity)
}

fn bench(c: &mut Criterion) {
    let (temperature, velocity) = frame();
    let cells = temperature.as_slice().len();
    let hot =
        temperature.as_slice().iter().filter(|&&t| t > VdbOptions::default().temperature_threshold).count();
    println!(
        "vdb bench frame: {cells} cells, {hot} ({:.1}%) above the temperature threshold",
        100.0 * hot as f64 / cells as f64
    );
    let mut group = c.benchmark_group("vdb");
    group.throughput(Throughput::Elements(cells as u64));
    let rules = [
        ("default", VdbOptions::default()),
        ("speed_rule", VdbOptions { velocity_threshold: 1e-3, ..VdbOptions::default() }),
    ];
    for (name, options) in rules {
        let bytes = fields_vdb(&temperature, &velocity, &options);
        println!("vdb/{name}: {} bytes ({:.2} MB)", bytes.len(), bytes.len() as f64 / 1e6);
        group.bench_function(name, |b| {
            b.iter(|| fields_vdb(black_box(&temperature), black_box(&velocity), &options))
        });
        let mut out = Vec::new();
        group.bench_function(format!("{name}_into"), |b| {
            b.iter(|| fields_vdb_into(&mut out, black_box(&temperature), black_box(&velocity), &options))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
