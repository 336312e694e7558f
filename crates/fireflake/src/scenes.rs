//! The built-in scenes.

use ff_fluid::{Face, Source, SourceShape};
use ff_sim::{Scene, Wind};

/// A built-in scene: its name, what it shows and how to build it.
#[derive(Debug, Clone, Copy)]
pub struct Builtin {
    /// The name to pass instead of a file (`fireflake run campfire`).
    pub name: &'static str,
    /// One line for `fireflake scenes`.
    pub about: &'static str,
    /// Builds the scene.
    pub build: fn() -> Scene,
}

/// Every built-in scene; the first is the default.
pub const BUILTINS: &[Builtin] = &[
    Builtin {
        name: "rising-flame",
        about: "the paper's rising flame: 256 x 256, dt 0.1, one wide inlet at the bottom (the default)",
        build: rising_flame,
    },
    Builtin {
        name: "campfire",
        about: "a wide, low fire of three logs and two embers on a 384 x 256 grid",
        build: campfire,
    },
    Builtin {
        name: "torch-in-crosswind",
        about: "a small torch high on the left, flame and sparks blown right by a steady wind",
        build: torch_in_crosswind,
    },
    Builtin {
        name: "rising-flame-3d",
        about: "the rising flame in 3D: 128 x 160 x 128, one square inlet on the floor, a perspective camera",
        build: rising_flame_3d,
    },
    Builtin {
        name: "campfire-3d",
        about: "a campfire in 3D: three crossed logs and two embers on a 128 x 128 x 128 grid",
        build: campfire_3d,
    },
];

/// The built-in scene called `name`.
#[must_use]
pub fn builtin(name: &str) -> Option<Scene> {
    BUILTINS.iter().find(|b| b.name == name).map(|b| (b.build)())
}

fn rising_flame() -> Scene {
    Scene::default()
}

fn campfire() -> Scene {
    let mut scene = Scene { name: "campfire".into(), ..Scene::default() };
    scene.fluid.nx = 384;
    scene.fluid.ny = 256;
    let log = |x: f32, w: f32, t: f32, vy: f32| Source {
        region: SourceShape::Rect { centre: [x, 0.045], size: [w, 0.03] },
        temperature: t,
        velocity: [0.0, vy],
        velocity_z: 0.0,
        turbulence: 0.8,
    };
    let ember = |x: f32, r: f32| Source {
        region: SourceShape::Circle { centre: [x, 0.035], radius: r },
        temperature: 4.5,
        velocity: [0.0, 0.2],
        velocity_z: 0.0,
        turbulence: 0.9,
    };
    scene.fluid.sources = vec![
        log(0.36, 0.12, 5.0, 0.22),
        log(0.5, 0.14, 5.0, 0.26),
        log(0.64, 0.12, 5.0, 0.22),
        ember(0.27, 0.018),
        ember(0.73, 0.018),
    ];
    scene.fluid.cooling = 0.8;
    scene.emission.budget_per_step = 96;
    scene.seed = 3;
    scene
}

fn torch_in_crosswind() -> Scene {
    let mut scene = Scene { name: "torch-in-crosswind".into(), ..Scene::default() };
    scene.fluid.sources = vec![Source {
        region: SourceShape::Circle { centre: [0.35, 0.4], radius: 0.03 },
        temperature: 5.0,
        velocity: [0.0, 0.3],
        velocity_z: 0.0,
        turbulence: 0.7,
    }];
    // The wind blows in through the left face and out through the right one: it leans
    // the flame and carries the sparks.
    scene.fluid.boundary.left = Face::Open;
    scene.fluid.boundary.right = Face::Open;
    scene.emission.probability = 0.08;
    scene.seed = 3;
    scene.wind = Some(Wind { velocity: [0.3, 0.0, 0.0], strength: 0.8 });
    scene
}

fn rising_flame_3d() -> Scene {
    let mut scene = Scene { name: "rising-flame-3d".into(), frames: 240, ..Scene::default() };
    scene.fluid.nx = 128;
    scene.fluid.ny = 160;
    scene.fluid.nz = Some(128);
    scene.fluid.sources = vec![Source::rising_flame_3d()];
    scene
}

fn campfire_3d() -> Scene {
    let mut scene = Scene { name: "campfire-3d".into(), frames: 240, seed: 3, ..Scene::default() };
    scene.fluid.nx = 128;
    scene.fluid.ny = 128;
    scene.fluid.nz = Some(128);
    scene.fluid.cooling = 0.8;
    // Three logs lying across one another, and two embers glowing beside them.
    let log = |centre: [f32; 3], size: [f32; 3], vy: f32| Source {
        region: SourceShape::Box { centre, size },
        temperature: 5.0,
        velocity: [0.0, vy],
        velocity_z: 0.0,
        turbulence: 0.8,
    };
    let ember = |x: f32, z: f32| Source {
        region: SourceShape::Sphere { centre: [x, 0.035, z], radius: 0.025 },
        temperature: 4.5,
        velocity: [0.0, 0.2],
        velocity_z: 0.0,
        turbulence: 0.9,
    };
    scene.fluid.sources = vec![
        log([0.5, 0.045, 0.42], [0.34, 0.03, 0.05], 0.22),
        log([0.5, 0.05, 0.58], [0.34, 0.03, 0.05], 0.22),
        log([0.5, 0.06, 0.5], [0.06, 0.035, 0.34], 0.26),
        ember(0.3, 0.35),
        ember(0.7, 0.64),
    ];
    scene.emission.budget_per_step = 96;
    scene
}
