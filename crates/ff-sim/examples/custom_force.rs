//! A user-written force, added through the public API and run: a gusting cross-wind that
//! pushes sparks sideways in bursts. The force is written once, generic over the
//! dimension, and runs in a 2D and in a 3D flame.
//!
//! ```text
//! cargo run --release -p ff-sim --example custom_force
//! ```

use ff_forces::{ForceContext, SparkForce};
use ff_sim::{D2, D3, Dim, Scene, Simulation};

/// A cross-wind gusting with `period` seconds, `strength` domain units/s^2 at its peak.
struct Gust {
    strength: f32,
    period: f32,
}

impl<D: Dim> SparkForce<D> for Gust {
    fn name(&self) -> &str {
        "gust"
    }

    fn add_accelerations(&self, ctx: &ForceContext<'_, D>, accel: &mut [D]) {
        let t = ctx.step.time() as f32;
        let push = self.strength * (std::f32::consts::TAU * t / self.period).sin().max(0.0);
        for (a, inv_m) in accel.iter_mut().zip(ctx.inv_mass) {
            *a += D::X * (push * inv_m);
        }
    }
}

/// Runs `scene` with the gust for `steps` steps, printing the sparks' drift.
fn run<D: Dim>(scene: Scene, steps: usize) -> Result<(), Box<dyn std::error::Error>> {
    let mut sim = Simulation::<D>::builder_for(scene).force(Gust { strength: 0.8, period: 3.0 }).build()?;
    for _ in 0..steps {
        let report = sim.step()?;
        let xs = sim.sparks().positions();
        let mean_x = xs.iter().map(|p| p.axis(0)).sum::<f32>() / xs.len().max(1) as f32;
        if report.step % 20 == 19 {
            println!(
                "{} step {:>3}: {:>5} live sparks, mean x {:.3}",
                D::NAME,
                report.step + 1,
                report.live,
                mean_x
            );
        }
    }
    let names: Vec<&str> = sim.forces().forces().iter().map(|f| f.name()).collect();
    println!("{} forces: {}", D::NAME, names.join(", "));
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut scene = Scene::default();
    scene.fluid.nx = 128;
    scene.fluid.ny = 128;
    run::<D2>(scene, 120)?;
    // The same force in a 3D flame: a scene with `fluid.nz` and a 3D inlet.
    let mut scene = Scene::default();
    (scene.fluid.nx, scene.fluid.ny, scene.fluid.nz) = (48, 64, Some(48));
    scene.fluid.sources = vec![ff_fluid::Source::rising_flame_3d()];
    run::<D3>(scene, 60)
}
