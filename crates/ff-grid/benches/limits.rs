//! What this machine can do at best on the two access patterns the simulation is made
//! of, so that the pipeline's numbers can be read as fractions of a limit:
//!
//! `limits/stencil_sweep/<n>`: one five-point stencil sweep
//! `out = a c + b (n + s + e + w)` over an `n x n` `f32` grid (1024^2 and 2048^2: 4 and
//! 16 MB per buffer, larger than the caches), the access pattern of every grid kernel of
//! the flame. Throughput in cells per second.
//!
//! `limits/gather3/<order>`: one million bilinear samples of three `f32` fields of a
//! 256^2 grid (`u` on x faces, `v` on y faces, `T` at centres) with [`Field::sample`], the
//! same code the spark gather runs, at uniformly random positions (`random`) and at the
//! same positions sorted by cell (`sorted`, as the simulation keeps its sparks).
//! Throughput in samples per second (one sample = three fields read at one position).
//!
//! Both use every core (`RAYON_NUM_THREADS` when set, else all available), split into
//! contiguous bands with scoped threads.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use ff_grid::{Field, GridShape, Lattice, Vector};

/// Worker threads: `RAYON_NUM_THREADS` when set to a positive number (the pool size the
/// simulation would use), else every available core.
fn threads() -> usize {
    std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from))
}

/// Runs `f(first_index, band)` over `threads` contiguous bands of `data` (bands are a
/// multiple of `unit` long), one band per scoped thread.
fn bands<T: Send>(data: &mut [T], unit: usize, threads: usize, f: impl Fn(usize, &mut [T]) + Sync) {
    let units = data.len() / unit;
    let per = units.div_ceil(threads.max(1)).max(1) * unit;
    std::thread::scope(|s| {
        let mut chunks = data.chunks_mut(per).enumerate();
        let first = chunks.next();
        for (k, chunk) in chunks {
            let f = &f;
            s.spawn(move || f(k * per, chunk));
        }
        if let Some((_, chunk)) = first {
            f(0, chunk);
        }
    });
}

/// One sweep of the five-point stencil over the interior of an `n x n` grid.
fn sweep(src: &[f32], dst: &mut [f32], n: usize, threads: usize) {
    let (a, b) = (0.2f32, 0.2f32);
    bands(dst, n, threads, |start, band| {
        let j0 = start / n;
        for (r, row) in band.chunks_exact_mut(n).enumerate() {
            let j = j0 + r;
            if j == 0 || j + 1 == n {
                continue;
            }
            let (up, mid, down) =
                (&src[(j + 1) * n..(j + 2) * n], &src[j * n..(j + 1) * n], &src[(j - 1) * n..j * n]);
            for i in 1..n - 1 {
                row[i] = a * mid[i] + b * (up[i] + down[i] + mid[i - 1] + mid[i + 1]);
            }
        }
    });
}

fn stencil(c: &mut Criterion) {
    let threads = threads();
    let mut g = c.benchmark_group("limits");
    g.sample_size(20);
    for n in [1024usize, 2048] {
        let src: Vec<f32> = (0..n * n).map(|k| (k % 97) as f32 * 0.01).collect();
        let mut dst = vec![0.0f32; n * n];
        g.throughput(Throughput::Elements((n * n) as u64));
        g.bench_function(BenchmarkId::new("stencil_sweep", n), |b| {
            b.iter(|| sweep(black_box(&src), &mut dst, n, threads));
        });
    }
    g.finish();
}

/// Test data: uniform on [0, 1) from the workspace's one SplitMix64.
struct Rng(ff_grid::seed::SplitMix64);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(ff_grid::seed::SplitMix64::new(seed))
    }

    fn next(&mut self) -> f32 {
        self.0.next_unit()
    }
}

/// Samples of the gather probe.
const SAMPLES: usize = 1_000_000;

fn gather(c: &mut Criterion) {
    let threads = threads();
    let shape = GridShape::new(256, 256).expect("valid grid");
    let u = Field::from_fn(shape, Lattice::FaceX, |p| (3.0 * p.y).sin());
    let v = Field::from_fn(shape, Lattice::FaceY, |p| (2.0 * p.x).cos());
    let t = Field::from_fn(shape, Lattice::Centre, |p| 5.0 * (1.0 - p.y));
    let mut rng = Rng::new(11);
    let random: Vec<Vector> = (0..SAMPLES).map(|_| Vector::new(rng.next(), rng.next())).collect();
    let mut sorted = random.clone();
    sorted.sort_by_key(|&p| {
        let (i, j) = shape.cell_of(p);
        j * shape.nx() + i
    });
    let mut out = vec![[0.0f32; 3]; SAMPLES];

    let mut g = c.benchmark_group("limits");
    g.sample_size(20);
    g.throughput(Throughput::Elements(SAMPLES as u64));
    for (name, positions) in [("random", &random), ("sorted", &sorted)] {
        g.bench_function(BenchmarkId::new("gather3", name), |b| {
            b.iter(|| {
                bands(&mut out, 1, threads, |start, band| {
                    for (o, &p) in band.iter_mut().zip(&positions[start..]) {
                        *o = [u.sample(p), v.sample(p), t.sample(p)];
                    }
                });
                black_box(&out);
            });
        });
    }
    g.finish();
}

criterion_group!(benches, stencil, gather);
criterion_main!(benches);
