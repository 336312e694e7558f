//! A spark whose state stops being finite is removed in the step that made it so,
//! counted as `non_finite`, and never drawn or exported.

use ff_export::points::{CSV_HEADER, sparks_csv, sparks_ply};
use ff_forces::{ForceContext, NewSpark, SparkForce, SparkSet};
use ff_grid::{Real, Vector};
use ff_sim::{Method, Scene, Simulation};
use fireflake::render::{FrameInput, RenderSettings, Renderer};
use fireflake::run::render_now;

/// Writes `accel` as the acceleration of every spark whose id `selects`.
struct Poison {
    accel: Vector,
    selects: fn(u64) -> bool,
}

impl SparkForce for Poison {
    fn name(&self) -> &str {
        "poison"
    }

    fn add_accelerations(&self, ctx: &ForceContext<'_>, accel: &mut [Vector]) {
        for (a, &id) in accel.iter_mut().zip(ctx.sparks.ids()) {
            if (self.selects)(id) {
                *a = self.accel;
            }
        }
    }
}

fn small(method: Method) -> Scene {
    let mut s = Scene { method, ..Scene::default() };
    s.fluid.nx = 48;
    s.fluid.ny = 48;
    s
}

/// Every float the CSV holds parses back as a finite number (no `NaN`, no `inf`).
#[track_caller]
fn assert_csv_finite(csv: &str) {
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(CSV_HEADER));
    for row in lines {
        let cols: Vec<&str> = row.split(',').collect();
        assert_eq!(cols.len(), 10, "{row}");
        for c in &cols[1..9] {
            let x: f32 = c.parse().unwrap_or_else(|e| panic!("`{c}` in `{row}`: {e}"));
            assert!(x.is_finite(), "non-finite `{c}` exported: {row}");
        }
    }
    let lower = csv.to_ascii_lowercase();
    assert!(!lower.contains("nan") && !lower.contains("inf"), "{csv}");
}

/// The PLY body (after `end_header`) holds only finite floats.
#[track_caller]
fn assert_ply_finite(ply: &[u8], n: usize) {
    let end = ply.windows(11).position(|w| w == b"end_header\n").expect("a PLY header") + 11;
    let header = std::str::from_utf8(&ply[..end]).unwrap();
    assert!(header.contains(&format!("element vertex {n}\n")), "{header}");
    let body = &ply[end..];
    assert_eq!(body.len(), n * 41);
    for row in body.chunks_exact(41) {
        for k in 0..9 {
            let x = f32::from_le_bytes(row[4 * k..4 * k + 4].try_into().unwrap());
            assert!(x.is_finite(), "non-finite value {x} in PLY column {k}");
        }
    }
}

/// One step with a NaN, an infinite and a huge (finite) acceleration on three of four
/// hand-placed sparks: the first two are removed as non-finite; the huge one is held to
/// the speed limit and kept; the fourth is untouched. Under both methods (the chaos term
/// of `paper` must not resurrect or spread the NaN).
#[test]
fn a_nan_or_infinite_acceleration_removes_exactly_that_spark() {
    for method in [Method::Paper, Method::Kim2017] {
        let scene = small(method);
        let limit = scene.sparks.speed_limit;
        let mut sim = Simulation::builder(scene)
            .emission(false)
            .force(Poison { accel: Vector::new(Real::NAN, 0.0), selects: |id| id == 1 })
            .force(Poison { accel: Vector::new(Real::INFINITY, 0.0), selects: |id| id == 2 })
            .force(Poison { accel: Vector::new(1e30, -1e30), selects: |id| id == 3 })
            .build()
            .unwrap();
        for k in 0..4 {
            let id = sim.spawn(Vector::new(0.3 + 0.1 * k as Real, 0.5), Vector::ZERO, 0.004);
            assert_eq!(id, k);
        }
        let r = sim.step().unwrap();
        assert_eq!(r.removed.non_finite, 2, "{method}: {:?}", r.removed);
        assert_eq!(r.removed.total(), 2, "{method}: {:?}", r.removed);
        assert_eq!(r.live, 2);
        assert_eq!(sim.removed_total().non_finite, 2);
        let s = sim.sparks();
        let mut ids = s.ids().to_vec();
        ids.sort_unstable();
        assert_eq!(ids, [0, 3], "{method}");
        for i in 0..s.len() {
            let finite = s.positions()[i].is_finite()
                && s.velocities()[i].is_finite()
                && s.temperatures()[i].is_finite()
                && s.etas()[i].is_finite()
                && s.ages()[i].is_finite()
                && s.radii()[i].is_finite();
            assert!(finite, "{method}: spark {} is not finite", s.ids()[i]);
            assert!(s.velocities()[i].length() <= limit * (1.0 + 1e-6));
        }
        let csv = sparks_csv(s);
        assert_csv_finite(&csv);
        assert_eq!(csv.lines().count(), 3);
        assert_ply_finite(&sparks_ply(s, "test"), 2);
        // The next steps keep them (the poisoned ones are gone for good).
        for _ in 0..3 {
            let r = sim.step().unwrap();
            assert_eq!(r.removed.non_finite, 0, "{method}: {:?}", r.removed);
        }
    }
}

/// A run with emission where every fifth spark is poisoned with a NaN acceleration: each
/// one is removed in the step it is born (forces act on newborn sparks in their first
/// step), so the non-finite count equals the number of poisoned ids exactly, and no frame
/// or export ever holds one.
#[test]
fn poisoned_sparks_of_a_running_scene_are_counted_and_never_exported_or_drawn() {
    let poisoned = |id: u64| id.is_multiple_of(5);
    let mut sim = Simulation::builder(small(Method::Paper))
        .force(Poison { accel: Vector::new(Real::NAN, Real::NAN), selects: poisoned })
        .build()
        .unwrap();
    let settings = RenderSettings::default();
    let mut drawn_with_sparks = 0;
    for step in 0..120 {
        let r = sim.step().unwrap();
        let s = sim.sparks();
        assert!(s.ids().iter().all(|&id| !poisoned(id)), "step {step}: a poisoned spark survived");
        let csv = sparks_csv(s);
        assert_csv_finite(&csv);
        assert_eq!(csv.lines().count(), s.len() + 1);
        assert_ply_finite(&sparks_ply(s, "test"), s.len());
        if step % 20 == 19 {
            // What a frame draws is the store's sparks, all finite and none poisoned
            // (and the renderer skips non-finite ones anyway: the test below).
            let img = render_now(&sim, settings);
            assert_eq!(img.dimensions(), (48, 48));
            drawn_with_sparks += usize::from(!s.is_empty());
        }
        assert_eq!(r.live, s.len());
    }
    let emitted = sim.emitted_total();
    assert!(emitted >= 50, "too few sparks ({emitted}) for the test to mean anything");
    let expected = emitted.div_ceil(5);
    assert_eq!(sim.removed_total().non_finite, expected, "{:?}", sim.removed_total());
    assert!(drawn_with_sparks > 0);
}

/// The renderer itself skips sparks with a non-finite position or velocity: a frame of
/// finite sparks plus such sparks is the frame of the finite sparks alone.
#[test]
fn the_renderer_skips_non_finite_sparks() {
    let sim = Simulation::new(small(Method::Paper)).unwrap();
    let shape = *sim.fluid().shape();
    let spark = |id, position, velocity| NewSpark { id, position, velocity, radius: 0.004, eta: 1.0 };
    let mut finite = SparkSet::new();
    finite.push(spark(0, Vector::new(0.4, 0.4), Vector::new(0.1, 0.2)));
    finite.push(spark(1, Vector::new(0.6, 0.7), Vector::ZERO));
    let mut mixed = finite.clone();
    let bad = [Real::NAN, Real::INFINITY, Real::NEG_INFINITY];
    let mut id = 10;
    for &b in &bad {
        for (p, v) in [
            (Vector::new(b, 0.5), Vector::ZERO),
            (Vector::new(0.5, b), Vector::ZERO),
            (Vector::new(0.5, 0.5), Vector::new(b, 0.0)),
            (Vector::new(0.5, 0.5), Vector::new(0.0, b)),
        ] {
            mixed.push(spark(id, p, v));
            id += 1;
        }
    }
    let draw = |sparks: &SparkSet| {
        Renderer::new(shape, RenderSettings::default()).render(&FrameInput {
            temperature: sim.fluid().temperature(),
            sparks: fireflake::render::SparkView::of(sparks),
            t_max: 5.0,
            dt: 0.1,
            max_age: 8.0,
        })
    };
    let reference = draw(&finite);
    assert!(reference.pixels().any(|p| p.0 != [0, 0, 0]), "the finite sparks are drawn");
    assert_eq!(draw(&mixed), reference);
}
