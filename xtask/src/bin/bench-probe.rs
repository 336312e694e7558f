//! The measurements of `cargo xtask bench` that criterion does not give: pressure
//! iteration counts, Jacobi's cost per sweep and its single solves, where a spark step
//! spends its time (per phase and per force), the memory a spark costs, and the 3D
//! flame's iterations and bytes per cell.
//!
//! Built and run in release by `cargo xtask bench`; prints one JSON object on stdout.
//! Thread count: rayon's global pool, so `RAYON_NUM_THREADS` applies.
//!
//! ```text
//! bench-probe fluid SIZES JACOBI_SIZES REPEATS   e.g. fluid 128,256,512 128 1
//! bench-probe sparks SIZES STEPS                 e.g. sparks 10000,100000,1000000 16
//! bench-probe sparks3d N STEPS                   e.g. sparks3d 1000000 8
//! bench-probe memory N                           e.g. memory 1000000
//! bench-probe fluid3d N                          e.g. fluid3d 128
//! ```

use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use ff_fluid::{FluidConfig, FluidSim, Jacobi, PressureSolver, Substepping};
use ff_forces::SparkSet;
use ff_grid::MacGrid;
use ff_sim::{Dim, Method, PhaseTimes, Simulation};
use serde_json::{Value, json};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let sizes = |k: usize| -> Result<Vec<usize>> {
        let s = args.get(k).map_or("", String::as_str);
        if s.is_empty() || s == "-" {
            return Ok(Vec::new());
        }
        s.split(',').map(|x| x.parse().with_context(|| format!("bad size `{x}`"))).collect()
    };
    let number = |k: usize| -> Result<usize> {
        args.get(k).with_context(|| format!("argument {k} missing"))?.parse().context("bad number")
    };
    let out = match args.first().map(String::as_str) {
        Some("fluid") => fluid(&sizes(1)?, &sizes(2)?, number(3)?),
        Some("sparks") => sparks(&sizes(1)?, number(2)?),
        Some("sparks3d") => sparks_3d(number(1)?, number(2)?),
        Some("memory") => memory(number(1)?),
        Some("fluid3d") => fluid_3d(number(1)?),
        Some("substeps") => substeps(number(1)?, number(2)?, number(3)?),
        _ => bail!(
            "usage: bench-probe fluid SIZES JACOBI_SIZES REPEATS | sparks SIZES STEPS | sparks3d N STEPS | \
             memory N | fluid3d N | substeps N STEPS SCENE_STEPS"
        ),
    };
    println!("{}", serde_json::to_string(&out)?);
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Fluid: the same flames as crates/ff-fluid/benches/fluid.rs, from the same file.

#[path = "../../../crates/ff-fluid/benches/fixtures/flame.rs"]
mod flame;
use flame::{Warm, projection_input};

/// MGPCG steps whose pressure iterations are averaged.
const COUNT_STEPS: usize = 3;

fn project_from_zero(sim: &mut FluidSim, input: &MacGrid) -> (usize, Duration) {
    sim.velocity_mut().u.copy_from(&input.u);
    sim.velocity_mut().v.copy_from(&input.v);
    sim.reset_pressure();
    let t0 = Instant::now();
    let stats = sim.project();
    (stats.iterations, t0.elapsed())
}

/// Seconds per Jacobi sweep on the `n x n` pressure problem (the residual check every
/// ten sweeps included, as in a solve): the median of five timings of about 0.1 s each,
/// and the sweeps per timing.
fn jacobi_sweep_seconds(sim: &FluidSim) -> (f64, usize) {
    const TIMINGS: usize = 5;
    let problem = sim.poisson();
    let cells = problem.nx() * problem.ny();
    let sweeps = ((20_000_000 / cells).max(20) / 10) * 10;
    let mut b = vec![0.0; problem.len()];
    for j in 0..problem.ny() {
        for i in 0..problem.nx() {
            b[problem.index(i, j)] = ((i * 7 + j * 13) % 17) as f64 - 8.0;
        }
    }
    let mut x = vec![0.0; problem.len()];
    let mut jacobi = Jacobi::new();
    // One short solve first so the scratch is allocated outside the timing.
    jacobi.solve(problem, &b, &mut x, 0.0, 10);
    let mut per_sweep: Vec<f64> = (0..TIMINGS)
        .map(|_| {
            x.fill(0.0);
            let t0 = Instant::now();
            let stats = jacobi.solve(problem, &b, &mut x, 0.0, sweeps);
            t0.elapsed().as_secs_f64() / stats.iterations.max(1) as f64
        })
        .collect();
    per_sweep.sort_by(f64::total_cmp);
    (per_sweep[TIMINGS / 2], sweeps)
}

fn fluid(sizes: &[usize], jacobi_sizes: &[usize], repeats: usize) -> Value {
    let mut base = None;
    let mut all: Vec<usize> = sizes.iter().chain(jacobi_sizes).copied().collect();
    all.sort_unstable();
    all.dedup();
    let mut rows = Vec::new();
    for n in all {
        let t0 = Instant::now();
        let warm = Warm::at(n, &mut base);
        let mut row = json!({ "n": n, "setup_s": t0.elapsed().as_secs_f64() });
        // MGPCG: iterations per warm step and per projection from zero.
        let mut sim = warm.build();
        let input = projection_input(&sim);
        let mut iters = 0;
        let mut substeps = 0;
        for _ in 0..COUNT_STEPS {
            let s = sim.step();
            iters += s.pressure_iterations;
            substeps += s.substeps;
        }
        let mut sim = warm.build();
        let (p_iters, _) = project_from_zero(&mut sim, &input);
        row["mgpcg"] = json!({
            "step_iterations": iters as f64 / COUNT_STEPS as f64,
            "step_substeps": substeps as f64 / COUNT_STEPS as f64,
            "projection_iterations": p_iters,
        });
        let (sweep_s, sweeps) = jacobi_sweep_seconds(&sim);
        row["jacobi_sweep_s"] = json!(sweep_s);
        row["jacobi_sweeps_timed"] = json!(sweeps);
        if jacobi_sizes.contains(&n) {
            let mut step_s = Vec::new();
            let mut step_iters = 0;
            let mut proj_s = Vec::new();
            let mut proj_iters = 0;
            for _ in 0..repeats.max(1) {
                let mut sim = warm.build();
                sim.set_solver(Box::new(Jacobi::new()));
                let t0 = Instant::now();
                let s = sim.step();
                step_s.push(t0.elapsed().as_secs_f64());
                step_iters = s.pressure_iterations;
                let mut sim = warm.build();
                sim.set_solver(Box::new(Jacobi::new()));
                let (it, d) = project_from_zero(&mut sim, &input);
                proj_s.push(d.as_secs_f64());
                proj_iters = it;
            }
            row["jacobi"] = json!({
                "step_iterations": step_iters,
                "step_s": step_s,
                "projection_iterations": proj_iters,
                "projection_s": proj_s,
            });
        }
        eprintln!("    fluid {n}x{n}: done in {:.1} s", t0.elapsed().as_secs_f64());
        rows.push(row);
    }
    json!({ "threads": rayon::current_num_threads(), "sizes": rows })
}

/// The 3D flame the `fluid_step_3d_128` benchmark measures, from the same file.
#[path = "../../../crates/ff-fluid/benches/fixtures/flame3d.rs"]
mod flame3d;

/// The warm `n^3` flame of `fluid_step_3d_128`: its bytes per cell ([`FluidSim::bytes`]
/// once every buffer a step uses exists, and [`ff_fluid::FluidConfig::estimated_bytes`]),
/// then the pressure iterations and substeps of `COUNT_STEPS` further steps and their
/// times.
fn fluid_3d(n: usize) -> Value {
    let t0 = Instant::now();
    let mut sim = flame3d::warm_3d(n);
    let setup_s = t0.elapsed().as_secs_f64();
    let cells = sim.shape().n_cells();
    let bytes = sim.bytes();
    let estimated = sim.config().estimated_bytes();
    let mut iters = 0;
    let mut substeps = 0;
    let mut step_s = Vec::new();
    for _ in 0..COUNT_STEPS {
        let t0 = Instant::now();
        let s = sim.step();
        step_s.push(t0.elapsed().as_secs_f64());
        iters += s.pressure_iterations;
        substeps += s.substeps;
    }
    eprintln!("    fluid {n}^3: done in {:.1} s", t0.elapsed().as_secs_f64());
    json!({
        "threads": rayon::current_num_threads(),
        "n": n,
        "cells": cells,
        "warm_steps": flame3d::WARM_STEPS_3D,
        "setup_s": setup_s,
        "bytes": bytes,
        "bytes_per_cell": bytes as f64 / cells as f64,
        "estimated_bytes": estimated,
        "estimated_bytes_per_cell": estimated.map(|b| b as f64 / cells as f64),
        "step_iterations": iters as f64 / COUNT_STEPS as f64,
        "step_substeps": substeps as f64 / COUNT_STEPS as f64,
        "step_s": step_s,
        "max_cfl": sim.cfl(),
    })
}

// ---------------------------------------------------------------------------------------
// Sparks: the same fixed sets over the same held flame as crates/ff-sim/benches/sparks.rs,
// from the same file.

#[path = "../../../crates/ff-sim/benches/fixtures/sparks.rs"]
mod spark_fixture;
use spark_fixture::held_flame;

/// Phase and per-force times of `steps` spark updates of `set` (sorted by cell first)
/// in `sim`, after one untimed update; each update starts from the same set.
fn spark_run<D: Dim>(sim: &mut Simulation<D>, set: SparkSet<D>, steps: usize) -> Value {
    sim.replace_sparks(set);
    sim.sort_sparks();
    let initial = sim.replace_sparks(SparkSet::new());
    let n = initial.len();
    let mut times = PhaseTimes::default();
    let names: Vec<String> = sim.forces().timings().forces.iter().map(|f| f.name.clone()).collect();
    let mut per_force = vec![0.0f64; names.len()];
    let mut wall = 0.0f64;
    let mut live = 0usize;
    // One untimed step first: buffers grow to the spark count.
    sim.replace_sparks(initial.clone());
    sim.advance_sparks();
    for _ in 0..steps.max(1) {
        sim.replace_sparks(initial.clone());
        let t0 = Instant::now();
        let report = sim.advance_sparks();
        wall += t0.elapsed().as_secs_f64();
        times.accumulate(&report.times);
        live += report.live;
        for (acc, f) in per_force.iter_mut().zip(&sim.forces().timings().forces) {
            *acc += (f.update_state + f.accelerations).as_secs_f64();
        }
    }
    let forces: serde_json::Map<String, Value> =
        names.iter().cloned().zip(per_force.iter().map(|&s| json!(s))).collect();
    json!({
        "n": n,
        "steps": steps.max(1),
        "wall_s": wall,
        "mean_live_after": live as f64 / steps.max(1) as f64,
        "phases_s": {
            "emission": times.emission,
            "sort": times.sort,
            "gather": times.gather,
            "neighbours": times.neighbours,
            "forces": times.forces,
            "fused": times.fused,
            "chaos": times.chaos,
            "integrate": times.integrate,
            "cull": times.cull,
        },
        "forces_s": forces,
    })
}

fn sparks(sizes: &[usize], steps: usize) -> Value {
    let mut rows = Vec::new();
    for method in [Method::Paper, Method::Kim2017] {
        let mut sim = held_flame(method);
        for &n in sizes {
            let mut row = spark_run(&mut sim, spark_fixture::sparks(n), steps);
            row["method"] = json!(method.as_str());
            rows.push(row);
            eprintln!("    sparks {} {n}: done", method.as_str());
        }
    }
    json!({ "threads": rayon::current_num_threads(), "runs": rows })
}

/// The 3D form of [`sparks`]: `paper` at `n` 3D sparks over the held 3D flame of
/// `benches/sparks.rs`'s `spark_update_3d`.
fn sparks_3d(n: usize, steps: usize) -> Value {
    let mut sim = spark_fixture::held_flame_3d(Method::Paper);
    let mut row = spark_run(&mut sim, spark_fixture::sparks_3d(n), steps);
    row["method"] = json!(Method::Paper.as_str());
    row["grid"] = json!(spark_fixture::HELD_3D);
    eprintln!("    sparks 3d paper {n}: done");
    json!({ "threads": rayon::current_num_threads(), "runs": [row] })
}

// ---------------------------------------------------------------------------------------
// Memory: resident bytes per spark of a running `paper` simulation.

/// Current resident memory, bytes (Linux `VmRSS`).
fn rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

fn memory(n: usize) -> Value {
    let mut sim = held_flame(Method::Paper);
    // A few steps with a handful of sparks, so that everything sized by the grid exists.
    sim.replace_sparks(spark_fixture::sparks(1000));
    for _ in 0..2 * ff_sim::SORT_EVERY {
        sim.advance_sparks();
    }
    sim.replace_sparks(SparkSet::new());
    let before = rss_bytes();
    sim.replace_sparks(spark_fixture::sparks(n));
    // Past at least one periodic sort, so its scratch is counted too.
    let mut live = n;
    for _ in 0..=ff_sim::SORT_EVERY {
        live = sim.advance_sparks().live;
    }
    let after = rss_bytes();
    let per_spark = match (before, after) {
        (Some(b), Some(a)) => json!(a.saturating_sub(b) as f64 / n as f64),
        _ => Value::Null,
    };
    json!({ "n": n, "live_at_end": live, "rss_before": before, "rss_after": after, "bytes_per_spark": per_spark })
}

// ---------------------------------------------------------------------------------------
// Substepping policies: the accuracy of `Trace` and `Split` against a reference of four
// times the substeps, and the paper metrics of the default scene under each.

/// The flame at `n x n` under `config`'s policy, the fields after each step in `at`:
/// `(velocity values, temperatures)` per checkpoint.
fn policy_run(config: FluidConfig, at: &[usize]) -> Vec<(Vec<f32>, Vec<f32>)> {
    let mut sim = FluidSim::new(config, 1).expect("valid config");
    let last = at.iter().copied().max().unwrap_or(0);
    let mut out = Vec::new();
    for step in 1..=last {
        sim.step();
        if at.contains(&step) {
            let v = sim.velocity();
            let vel = v.u.as_slice().iter().chain(v.v.as_slice()).copied().collect();
            out.push((vel, sim.temperature().as_slice().to_vec()));
        }
    }
    out
}

/// `|a - r|_2 / |r|_2`.
fn relative_l2(a: &[f32], r: &[f32]) -> f64 {
    let (mut d, mut n) = (0.0f64, 0.0f64);
    for (&x, &y) in a.iter().zip(r) {
        d += (f64::from(x) - f64::from(y)).powi(2);
        n += f64::from(y).powi(2);
    }
    if n > 0.0 { (d / n).sqrt() } else { d.sqrt() }
}

fn substeps(n: usize, steps: usize, scene_steps: usize) -> Value {
    let t0 = Instant::now();
    let base = flame::config(n);
    let at = [20.min(steps), steps];
    // The reference: the whole step split four times as finely as the previous default.
    let reference = FluidConfig {
        substepping: Substepping::Split,
        max_cfl: base.max_cfl / 4.0,
        max_substeps: base.max_substeps * 4,
        ..base.clone()
    };
    let split = FluidConfig { substepping: Substepping::Split, ..base.clone() };
    let trace = FluidConfig { substepping: Substepping::Trace, ..base.clone() };
    let r = policy_run(reference, &at);
    let errors = |runs: &[(Vec<f32>, Vec<f32>)]| -> Value {
        let by: Vec<Value> = runs
            .iter()
            .zip(&r)
            .zip(at)
            .map(|(((v, t), (rv, rt)), step)| {
                json!({"step": step, "velocity": relative_l2(v, rv), "temperature": relative_l2(t, rt)})
            })
            .collect();
        Value::Array(by)
    };
    let old = errors(&policy_run(split, &at));
    let new = errors(&policy_run(trace, &at));
    eprintln!("    substep policies {n}^2, {steps} steps: done in {:.1} s", t0.elapsed().as_secs_f64());
    // The paper metrics of the default scene under each policy.
    let metrics = |substepping: Substepping| -> Value {
        let mut scene = ff_sim::Scene::default();
        scene.fluid.substepping = substepping;
        let mut sim = Simulation::new(scene).expect("the default scene is valid");
        for _ in 0..scene_steps {
            sim.step().expect("the default scene does not diverge");
        }
        serde_json::to_value(sim.run_metrics()).expect("metrics serialise")
    };
    let (metrics_split, metrics_trace) = (metrics(Substepping::Split), metrics(Substepping::Trace));
    eprintln!("    substep policies, paper metrics: done in {:.1} s", t0.elapsed().as_secs_f64());
    json!({
        "n": n,
        "steps": steps,
        "reference": {"substepping": "split", "max_cfl": base.max_cfl / 4.0},
        "split": old,
        "trace": new,
        "scene_steps": scene_steps,
        "metrics_split": metrics_split,
        "metrics_trace": metrics_trace,
    })
}
