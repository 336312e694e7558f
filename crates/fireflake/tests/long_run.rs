//! Long runs of every built-in scene, built as the `fireflake` command builds them (the
//! scene's own forces plus its `[wind]`): every field and spark stays finite, the live
//! count levels off under the emission cap, no spark outruns `sparks.speed_limit`, and
//! memory stays flat once the run is warm (a counting global allocator).
//!
//! `cargo test` runs 10 000 steps of each 2D scene at 64 cells across (the `--size 64`
//! override) and 2000 steps of each 3D scene at 24 cells across; `cargo test --
//! --ignored` runs the 2D scenes at their own sizes and the 3D ones at 48 across.

use std::time::Instant;

use ff_forces::{ForceSet, SparkSet};
use ff_sim::{Dim, Scene, Simulation};
use fireflake::Overrides;
use fireflake::scene_file;
use fireflake::scenes::{self, BUILTINS};
use fireflake_tests::alloc::{self, CountingAlloc};

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// This thread's live bytes and allocations so far.
fn counters() -> (isize, u64) {
    let c = alloc::counters();
    (c.live_bytes, c.allocations)
}

/// Steps of every long run of a 2D scene (3D: [`STEPS_3D`]). The first quarter is the
/// warm-up: 25 spark lifetimes (`sparks.max_age` is 8 s, 80 steps) and hundreds of flame
/// turnovers, by when every buffer has met the live counts the run keeps meeting.
const STEPS: usize = 10_000;
/// Steps of every long run of a 3D scene: its first quarter is six spark lifetimes.
const STEPS_3D: usize = 2000;

/// What one long run measured.
#[derive(Debug)]
struct Report {
    name: &'static str,
    steps: usize,
    cells: usize,
    nx: usize,
    ny: usize,
    cap: usize,
    speed_limit: f32,
    /// Mean live count over each quarter of the run.
    quarter_means: [f64; 4],
    max_live: usize,
    max_speed: f32,
    max_face_speed: f32,
    emitted: u64,
    /// Bytes this run's thread held after warm-up and at the end.
    bytes_warm: isize,
    bytes_end: isize,
    /// Allocations after warm-up, and in the last quarter alone.
    allocations_after_warm_up: u64,
    allocations_last_quarter: u64,
    /// New highs of the live count after warm-up (each may grow the per-spark buffers).
    new_highs_after_warm_up: usize,
    seconds: f64,
}

/// The document of built-in scene `name`, with `--size` applied when given.
fn scene(name: &str, size: Option<usize>) -> Scene {
    let mut doc = scenes::builtin(name).unwrap_or_else(|| panic!("no built-in scene `{name}`"));
    Overrides { size, ..Overrides::default() }.apply(&mut doc);
    let problems = scene_file::problems(&doc, None);
    assert!(problems.is_empty(), "{name}: {problems:?}");
    doc
}

/// The simulation `fireflake run` builds.
fn build<D: Dim>(doc: &Scene) -> Simulation<D> {
    Simulation::<D>::from_scene(doc.clone()).unwrap()
}

/// `STEPS` steps of `name` on a one-thread rayon pool of its own (so that every
/// allocation of the run is this thread's; a run is bit-identical at any thread count),
/// asserting at every step what must hold at every step.
fn long_run(name: &'static str, size: Option<usize>, steps: usize) -> Report {
    if scene(name, size).dim() == 3 {
        long_run_in::<ff_sim::D3>(name, size, steps)
    } else {
        long_run_in::<ff_sim::D2>(name, size, steps)
    }
}

fn long_run_in<D: Dim>(name: &'static str, size: Option<usize>, steps: usize) -> Report {
    let warm_up = steps / 4;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    pool.install(|| {
        let started = Instant::now();
        let doc = scene(name, size);
        let (cap, speed_limit) = (doc.emission.max_live, doc.sparks.speed_limit);
        let mut sim = build::<D>(&doc);
        let mut sums = [0.0f64; 4];
        let (mut max_live, mut max_speed, mut max_face_speed) = (0, 0.0f32, 0.0f32);
        let (mut bytes_warm, mut allocations_warm, mut allocations_q4) = (0, 0, 0);
        let mut new_highs = 0;
        for step in 0..steps {
            if step == warm_up {
                (bytes_warm, allocations_warm) = counters();
            }
            if step == 3 * steps / 4 {
                allocations_q4 = counters().1;
            }
            let r = sim.step().unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(r.live <= cap, "{name} step {step}: {} live > cap {cap}", r.live);
            assert_eq!(r.removed.non_finite, 0, "{name} step {step}: a spark went non-finite");
            assert!(r.fluid.converged, "{name} step {step}: the pressure solve did not converge");
            let f = sim.fluid();
            let (u, v, w, t) = (
                f.velocity().u.as_slice(),
                f.velocity().v.as_slice(),
                f.velocity().w.as_slice(),
                f.temperature().as_slice(),
            );
            assert!(
                u.iter().chain(v).chain(w).chain(t).all(|x| x.is_finite()),
                "{name} step {step}: a field value"
            );
            max_face_speed = max_face_speed.max(f.velocity().max_abs());
            let s = sim.sparks();
            for i in 0..s.len() {
                let (p, vel) = (s.positions()[i], s.velocities()[i]);
                assert!(p.is_finite() && vel.is_finite(), "{name} step {step}: spark {}", s.ids()[i]);
                max_speed = max_speed.max(vel.length());
            }
            // The clamp is `v *= limit / |v|`: a few ulps of rounding at most.
            assert!(max_speed <= speed_limit * (1.0 + 1e-6), "{name} step {step}: speed {max_speed}");
            if step >= warm_up && r.live > max_live {
                new_highs += 1;
            }
            max_live = max_live.max(r.live);
            sums[4 * step / steps] += r.live as f64;
        }
        let (bytes_end, allocations_end) = counters();
        let shape = *sim.fluid().shape();
        Report {
            name,
            steps,
            cells: shape.n_cells(),
            nx: shape.nx(),
            ny: shape.ny(),
            cap,
            speed_limit,
            quarter_means: sums.map(|s| s / (steps / 4) as f64),
            max_live,
            max_speed,
            max_face_speed,
            emitted: sim.emitted_total(),
            bytes_warm,
            bytes_end,
            allocations_after_warm_up: allocations_end - allocations_warm,
            allocations_last_quarter: allocations_end - allocations_q4,
            new_highs_after_warm_up: new_highs,
            seconds: started.elapsed().as_secs_f64(),
        }
    })
}

/// What every long run must show once it is over.
fn check(r: &Report) {
    let name = r.name;
    eprintln!(
        "{name}: {} x {}, {} steps in {:.1} s; live per quarter {:.1?}, max {} (cap {}); \
         max spark speed {} (limit {}), max gas speed {}; {} emitted; {} bytes held when warm, \
         {} at the end; {} allocations after warm-up, {} in the last quarter, {} new live highs",
        r.nx,
        r.ny,
        r.steps,
        r.seconds,
        r.quarter_means,
        r.max_live,
        r.cap,
        r.max_speed,
        r.speed_limit,
        r.max_face_speed,
        r.emitted,
        r.bytes_warm,
        r.bytes_end,
        r.allocations_after_warm_up,
        r.allocations_last_quarter,
        r.new_highs_after_warm_up
    );
    assert!(r.emitted > 1000, "{name}: only {} sparks emitted, the run shows nothing", r.emitted);
    assert!(r.max_live > 0 && r.max_live <= r.cap, "{name}: max live {} (cap {})", r.max_live, r.cap);
    assert!(r.max_speed <= r.speed_limit * (1.0 + 1e-6), "{name}: speed {}", r.max_speed);
    // The flame: well under one domain width per step at dt = 0.1 (the inlets blow at
    // 0.2-0.5 units/s and buoyancy adds about as much). A blow-up would be orders of
    // magnitude beyond.
    assert!(r.max_face_speed < 10.0, "{name}: gas at {} units/s", r.max_face_speed);
    // A plateau: the last quarter's mean live count is within 20% of the third's. Each
    // mean is over 2500 steps, some 30 spark lifetimes, of a flickering but statistically
    // steady flame (the measured difference is a few percent); sparks that were never
    // removed would instead pile up by about `emitted / 4` per quarter, many times the
    // mean.
    let [_, _, q3, q4] = r.quarter_means;
    assert!(q3 > 0.0, "{name}: no sparks alive in the third quarter");
    assert!((q4 - q3).abs() <= 0.2 * q3.max(q4), "{name}: live count still moving: {:?}", r.quarter_means);
    // Flat memory: what the run holds at the end is what it held when warm, but for the
    // per-spark buffers growing past a new high of the live count (a `Vec` at most doubles:
    // at most `max_live` more elements per buffer: the spark columns, the forces' scratch
    // and the step's own masks, pre-chaos velocities and sort order) and the emitter's
    // candidate list (at most one `u32` per cell). A leak of a few bytes a step over the
    // 7500 warm steps would exceed this.
    let growth = r.bytes_end - r.bytes_warm;
    // (The 3D sizes, the larger, bound both dimensions.)
    let per_spark =
        SparkSet::<ff_sim::D3>::BYTES_PER_SPARK + ForceSet::<ff_sim::D3>::SCRATCH_BYTES_PER_SPARK + 64;
    let spark_slack = if r.new_highs_after_warm_up > 0 { r.max_live * per_spark } else { 0 };
    let slack = (spark_slack + 4 * r.cells + 4096) as isize;
    assert!(growth <= slack, "{name}: {growth} bytes more after warm-up (slack {slack})");
    // Allocations after warm-up come only from buffers growing at a new high of the live
    // count (some two dozen per-spark buffers, each at most once per high) and the odd
    // growth of a buffer sized by the flame (the emitter's candidates): zero or a few in
    // practice. One allocation a step would count in thousands.
    let bound = 32 * r.new_highs_after_warm_up as u64 + 16;
    assert!(
        r.allocations_after_warm_up <= bound,
        "{name}: {} allocations after warm-up ({} new highs)",
        r.allocations_after_warm_up,
        r.new_highs_after_warm_up
    );
    assert!(
        r.allocations_last_quarter <= bound,
        "{name}: {} in the last quarter",
        r.allocations_last_quarter
    );
}

fn all_scenes(size: Option<usize>, size_3d: usize) {
    let reports: Vec<Report> = std::thread::scope(|s| {
        let runs: Vec<_> = BUILTINS
            .iter()
            .map(|b| {
                let three_d = scenes::builtin(b.name).is_some_and(|d| d.dim() == 3);
                let (size, steps) = if three_d { (Some(size_3d), STEPS_3D) } else { (size, STEPS) };
                s.spawn(move || long_run(b.name, size, steps))
            })
            .collect();
        runs.into_iter().map(|r| r.join().unwrap()).collect()
    });
    for r in &reports {
        check(r);
    }
}

/// 10 000 steps (1000 s of simulated time) of every built-in scene at 64 cells across.
#[test]
fn ten_thousand_steps_of_every_built_in_scene_at_64_across() {
    all_scenes(Some(64), 24);
}

/// The same at the scenes' own sizes (256 x 256, 384 x 256, 256 x 256): some minutes.
#[test]
#[ignore = "full resolution: minutes; run with `cargo test -p fireflake --test long_run -- --ignored`"]
fn ten_thousand_steps_of_every_built_in_scene_at_full_size() {
    all_scenes(None, 48);
}
