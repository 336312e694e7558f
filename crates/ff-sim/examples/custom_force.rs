//! A user-written force, added through the public API and run: a gusting cross-wind that
//! pushes sparks sideways in bursts.
//!
//! ```text
//! cargo run --release -p ff-sim --example custom_force
//! ```

use ff_forces::{ForceContext, SparkForce};
use ff_grid::Vector;
use ff_sim::{Scene, Simulation};

/// A cross-wind gusting with `period` seconds, `strength` domain units/s^2 at its peak.
struct Gust {
    strength: f32,
    period: f32,
}

impl SparkForce for Gust {
    fn name(&self) -> &str {
        "gust"
    }

    fn add_accelerations(&self, ctx: &ForceContext<'_>, accel: &mut [Vector]) {
        let t = ctx.step.time() as f32;
        let push = self.strength * (std::f32::consts::TAU * t / self.period).sin().max(0.0);
        for a in accel.iter_mut() {
            a.x += push;
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut scene = Scene::default();
    scene.fluid.nx = 128;
    scene.fluid.ny = 128;
    let mut sim = Simulation::builder(scene).force(Gust { strength: 0.8, period: 3.0 }).build()?;
    let mut drift = Vec::new();
    for _ in 0..120 {
        let report = sim.step()?;
        let xs = sim.sparks().positions();
        let mean_x = xs.iter().map(|p| p.x).sum::<f32>() / xs.len().max(1) as f32;
        drift.push(mean_x);
        if report.step % 20 == 19 {
            println!("step {:>3}: {:>5} live sparks, mean x {:.3}", report.step + 1, report.live, mean_x);
        }
    }
    let names: Vec<&str> = sim.forces().forces().iter().map(|f| f.name()).collect();
    println!("forces: {}", names.join(", "));
    Ok(())
}
