//! A user-written force (a gusting cross-wind) added beside the paper's built-in forces.
//!
//! `cargo run -p ff-forces --example gust_force_set` (the same force through a whole
//! simulation: `cargo run -p ff-sim --example custom_force`)

use ff_forces::{
    Airflow, Drag, FluidView, ForceContext, ForceSet, Lift, NewSpark, SparkForce, SparkSet, SparkVorticity,
    VaryingBuoyancy, Vector,
};
use ff_grid::{Field, GridShape, Lattice, MacGrid, StepContext};

/// A sideways push that blows in gusts: `strength * max(0, sin(2 pi t / period))`,
/// in domain units/s^2.
struct Gust {
    strength: f32,
    period: f32,
}

impl SparkForce for Gust {
    fn add_accelerations(&self, ctx: &ForceContext<'_>, accel: &mut [Vector]) {
        let t = ctx.step.time() as f32;
        let push = self.strength * (std::f32::consts::TAU * t / self.period).sin().max(0.0);
        for (a, inv_m) in accel.iter_mut().zip(ctx.inv_mass) {
            a.x += push * inv_m;
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let shape = GridShape::new(64, 64)?;
    // A rising, slowly turning plume, hot at the bottom.
    let velocity = MacGrid::from_fn(shape, |p| {
        let q = p - Vector::splat(0.5);
        Vector::new(-q.y, q.x) + Vector::new(0.0, 0.5)
    });
    let temperature = Field::from_fn(shape, Lattice::Centre, |p| 5.0 * (1.0 - p.y));
    let fluid = FluidView { velocity: &velocity, temperature: &temperature, t_max: 5.0 };

    let mut sparks = SparkSet::new();
    for id in 0..8u64 {
        sparks.push(NewSpark {
            id,
            position: Vector::new(0.45 + 0.01 * id as f32, 0.1),
            velocity: Vector::ZERO,
            radius: 0.004,
            eta: 1.0,
        });
    }

    let mut forces = ForceSet::new()
        .with(Airflow::default())
        .with(Drag::default())
        .with(Lift::default())
        .with(VaryingBuoyancy::default())
        .with(SparkVorticity::default())
        .with(Gust { strength: 0.3, period: 2.0 });

    let dt = 0.1;
    for step in 0..12 {
        let accel =
            forces.compute(&StepContext::new(*fluid.shape(), dt, 0).at(step), fluid, &mut sparks).to_vec();
        let c = sparks.columns_mut();
        for ((p, v), a) in c.position.iter_mut().zip(c.velocity.iter_mut()).zip(&accel) {
            *v += *a * dt;
            *p += *v * dt;
        }
        if step % 4 == 3 {
            println!("step {step:2}: spark 0 at {:.3} moving {:.3}", c.position[0], c.velocity[0]);
        }
    }
    for t in &forces.timings().forces {
        println!("{:>16}: {:?}", t.name, t.accelerations);
    }
    Ok(())
}
