//! One frame's USD layer of 50,000 sparks (3D with a named column, and 2D), single
//! threaded, and the CSV of the same 3D sparks (written with `core::fmt`) for scale.
//!
//! ```text
//! cargo bench -p ff-export --bench usd
//! ```

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use ff_export::points::sparks_csv;
use ff_export::usd::{StageInfo, frame_usda};
use ff_forces::{NewSpark, SparkKind, SparkSet};
use ff_grid::seed::SplitMix64;
use ff_grid::{D2, D3, Dim, Vector3};

const N: usize = 50_000;

/// `N` sparks with values of every digit count, as a run has them: positions in the unit
/// box (z = 0 in 2D), velocities of either sign, radii, temperatures, lifetimes, ages and
/// kinds and an `ember_temperature` column.
fn sparks<D: Dim>() -> SparkSet<D> {
    let mut rng = SplitMix64::new(7);
    let mut u = move || rng.next_unit();
    let mut s = SparkSet::with_capacity(N);
    s.add_column("ember_temperature", 0.0);
    for id in 0..N as u64 {
        let p = Vector3::new(u(), u(), u());
        let v = Vector3::new(2.0 * u() - 1.0, 3.0 * u(), 0.5 - u()) * 1.7;
        s.push(NewSpark {
            id: 1000 + 3 * id,
            position: D::from_vec3(p),
            velocity: D::from_vec3(v),
            radius: 0.002 + 0.004 * u(),
            eta: 0.5 + u(),
        });
    }
    let cols = s.columns_mut();
    for i in 0..N {
        cols.temperature[i] = u().sqrt();
        cols.age[i] = 0.1 * (1.0 + (30.0 * u()).floor());
        cols.kind[i] = if u() < 0.3 { SparkKind::Dispersed } else { SparkKind::NearFlame };
    }
    for x in s.column_mut("ember_temperature").expect("added above") {
        *x = u() * 0.9;
    }
    s
}

fn usd(c: &mut Criterion) {
    let three = sparks::<D3>();
    let two = sparks::<D2>();
    let mut info = StageInfo::new(10.0, 1.0).with_columns_of(&three);
    info.end_frame = 100;
    let mut g = c.benchmark_group("usd");
    g.sample_size(20);
    g.bench_function("frame_3d_50k", |b| {
        b.iter(|| frame_usda(black_box(&three), 100, &info).map(|s| s.len()))
    });
    g.bench_function("frame_2d_50k", |b| b.iter(|| frame_usda(black_box(&two), 100, &info).map(|s| s.len())));
    g.bench_function("csv_3d_50k", |b| b.iter(|| sparks_csv(black_box(&three)).len()));
    g.finish();
}

criterion_group!(benches, usd);
criterion_main!(benches);
