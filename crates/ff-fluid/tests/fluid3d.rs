//! Laws of the 3D flame: projection, the extrusion of a 2D scene, determinism, walls,
//! solids and open faces, and the configuration's 3D checks.

use ff_fluid::{
    Advection, Boundary, Face, FluidConfig, FluidSim, MAX_FLUID_BYTES, Source, SourceShape, Vector3,
};
use ff_grid::{Field, MacGrid};
use proptest::prelude::*;

/// A tiny deterministic generator for test inputs (independent of the crates under test).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

/// A 3D flame with no sources and no forces: only what a test sets moves.
fn quiet3(nx: usize, ny: usize, nz: usize) -> FluidConfig {
    FluidConfig {
        nx,
        ny,
        nz: Some(nz),
        sources: vec![],
        buoyancy: 0.0,
        vorticity: 0.0,
        cooling: 0.0,
        ..FluidConfig::default()
    }
}

/// The rising flame on an `n^3` grid.
fn flame3(n: usize) -> FluidConfig {
    FluidConfig {
        nx: n,
        ny: n,
        nz: Some(n),
        sources: vec![Source::rising_flame_3d()],
        ..FluidConfig::default()
    }
}

fn random_velocity(vel: &mut MacGrid, seed: u64) {
    let mut rng = Lcg(seed);
    for f in [&mut vel.u, &mut vel.v, &mut vel.w] {
        for x in f.as_mut_slice() {
            *x = rng.next();
        }
    }
}

fn faces(vel: &MacGrid) -> [&Field; 3] {
    [&vel.u, &vel.v, &vel.w]
}

fn l2_diff(a: &MacGrid, b: &MacGrid) -> f64 {
    let d = |x: &Field, y: &Field| {
        x.as_slice().iter().zip(y.as_slice()).map(|(p, q)| f64::from(p - q).powi(2)).sum::<f64>()
    };
    faces(a).iter().zip(faces(b)).map(|(x, y)| d(x, y)).sum::<f64>().sqrt()
}

fn l2(a: &MacGrid) -> f64 {
    faces(a)
        .iter()
        .map(|x| x.as_slice().iter().map(|&p| f64::from(p).powi(2)).sum::<f64>())
        .sum::<f64>()
        .sqrt()
}

/// Largest `|div u|` over all cells that are not solid.
fn max_div(vel: &MacGrid, solid: &[bool]) -> f32 {
    let s = vel.shape();
    let (nx, ny, nz) = (s.nx(), s.ny(), s.nz());
    let mut m: f32 = 0.0;
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if solid.is_empty() || !solid[(k * ny + j) * nx + i] {
                    m = m.max(vel.divergence3(i, j, k).abs());
                }
            }
        }
    }
    m
}

fn face(open: bool) -> Face {
    if open { Face::Open } else { Face::Wall }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// After projection the 3D velocity is divergence-free to 1e-5 of the divergence it
    /// started with, and projecting again changes it by no more than that, on random
    /// non-cubic grids, random open faces and random solids.
    #[test]
    fn projection_3d_is_divergence_free_and_idempotent(
        nx in 2usize..=16,
        ny in 2usize..=16,
        nz in 2usize..=16,
        seed in any::<u64>(),
        open in proptest::collection::vec(any::<bool>(), 6),
        solid_fraction in prop_oneof![Just(0.0f32), 0.0f32..0.35],
    ) {
        let boundary = Boundary {
            left: face(open[0]),
            right: face(open[1]),
            bottom: face(open[2]),
            top: face(open[3]),
            front: face(open[4]),
            back: face(open[5]),
        };
        let mut sim = FluidSim::new(FluidConfig { boundary, ..quiet3(nx, ny, nz) }, 1).unwrap();
        let mut rng = Lcg(seed ^ 0xABCD);
        let mask: Vec<bool> = (0..nx * ny * nz).map(|_| rng.next() * 0.5 + 0.5 < solid_fraction).collect();
        sim.set_solid_mask(&mask).unwrap();
        random_velocity(sim.velocity_mut(), seed);
        let input_max = sim.velocity().max_abs();
        let before = max_div(sim.velocity(), &mask);
        let stats = sim.project();
        prop_assert!(stats.converged, "{stats:?}");
        let after = max_div(sim.velocity(), &mask);
        prop_assert_eq!(after, sim.max_divergence());
        // Relative to the divergence the projection removed (floored at f32 working
        // precision of the input, where the geometry admits no flow at all).
        let scale = before.max(f32::EPSILON * input_max * sim.shape().inv_h());
        prop_assert!(after <= 1e-5 * scale, "max|div| {after:e} after, {before:e} before");
        let once = sim.velocity().clone();
        sim.reset_pressure();
        sim.project();
        prop_assert!(max_div(sim.velocity(), &mask) <= 1e-5 * scale);
        let change = l2_diff(&once, sim.velocity()) / l2(&once).max(f64::from(f32::EPSILON * input_max));
        prop_assert!(change <= 1e-5, "second projection changed the field by {change:e} (relative L2)");
    }
}

/// Largest `|a - b|` over the values of slice `k` of a 3D field against a 2D field of the
/// same lattice, and the 2D field's largest `|b|`.
fn slice_error(f3: &Field, f2: &Field, k: usize) -> (f32, f32) {
    let plane = f2.as_slice().len();
    let s3 = &f3.as_slice()[k * plane..(k + 1) * plane];
    let err = s3.iter().zip(f2.as_slice()).fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
    (err, f2.max_abs())
}

/// MODEL.md's extrusion check: a 2D scene run in 3D with a z-invariant inlet (a box
/// through the whole depth), walls in front and behind and no z forcing gives the 2D
/// fields on every z slice, to relative 1e-5 after 20 steps, and `w` stays zero; with
/// buoyancy, vorticity confinement and cooling on.
///
/// The default flame is held to that at the default solver tolerance (it stays near
/// 1e-6). The 2D and 3D solves stop at different residuals of the same system, and
/// MacCormack, which does not diffuse, lets that difference grow to about 1e-5 over 20
/// steps at the default tolerance; with both solves tight (1e-9) every scheme agrees to
/// f32 rounding, which shows that what differs is the solves' stopping points and not the
/// discretisation.
#[test]
fn an_extruded_2d_scene_gives_the_2d_fields_on_every_slice() {
    let cases =
        [(Advection::SemiLagrangian, 1e-6), (Advection::SemiLagrangian, 1e-9), (Advection::MacCormack, 1e-9)];
    for (advection, tolerance) in cases {
        let (nx, ny, nz) = (32, 40, 4);
        let depth = nz as f32 / nx as f32;
        let inlet = Source { turbulence: 0.0, velocity: [0.05, 0.3], ..Source::rising_flame() };
        let two =
            FluidConfig { nx, ny, advection, tolerance, sources: vec![inlet], ..FluidConfig::default() };
        let SourceShape::Rect { centre, size } = inlet.region else { unreachable!() };
        let slab = SourceShape::Box {
            centre: [centre[0], centre[1], 0.5 * depth],
            size: [size[0], size[1], 2.0 * depth],
        };
        let three =
            FluidConfig { nz: Some(nz), sources: vec![Source { region: slab, ..inlet }], ..two.clone() };
        let mut a = FluidSim::new(two, 5).unwrap();
        let mut b = FluidSim::new(three, 5).unwrap();
        for _ in 0..20 {
            let (sa, sb) = (a.step(), b.step());
            assert!(sa.converged && sb.converged, "{sa:?} {sb:?}");
        }
        let (va, vb) = (a.velocity(), b.velocity());
        assert!(va.v.max_abs() > 0.1, "the flame should rise");
        for k in 0..nz {
            for (name, f3, f2) in
                [("u", &vb.u, &va.u), ("v", &vb.v, &va.v), ("T", b.temperature(), a.temperature())]
            {
                let (err, scale) = slice_error(f3, f2, k);
                assert!(
                    err <= 1e-5 * scale,
                    "{advection:?}, tol {tolerance:e}: {name} on slice {k} differs by {err:e} (max {scale})"
                );
            }
        }
        let w = vb.w.max_abs();
        assert!(w <= 1e-5 * va.v.max_abs(), "{advection:?}: w reached {w:e}");
    }
}

fn fnv1a(hash: &mut u64, data: &[f32]) {
    for x in data {
        for b in x.to_bits().to_le_bytes() {
            *hash ^= u64::from(b);
            *hash = hash.wrapping_mul(0x100_0000_01b3);
        }
    }
}

/// The 3D rising flame at 32^3 after 30 steps, and the hash of its fields.
fn flame3_after_30() -> (FluidSim, u64) {
    let mut sim = FluidSim::new(flame3(32), 1).unwrap();
    for _ in 0..30 {
        let stats = sim.step();
        assert!(stats.converged, "{stats:?}");
    }
    let mut h = 0xcbf2_9ce4_8422_2325;
    let vel = sim.velocity();
    for f in [&vel.u, &vel.v, &vel.w, sim.temperature()] {
        fnv1a(&mut h, f.as_slice());
    }
    (sim, h)
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(f)
}

/// The committed hash of the 3D rising flame after 30 steps at 32^3 (`u`, `v`, `w`, `T`,
/// FNV-1a over their bits). Changes only when the numerics change on purpose; regenerate
/// with `FF_UPDATE_GOLDEN=1 cargo test -p ff-fluid --test fluid3d flame_3d` and commit the
/// value the failure printed.
const GOLDEN_FLAME_3D_HASH: u64 = 0xb431_1412_5c0e_eddd;

/// A 32^3 flame stays finite, rises, gives the same bits on one and two threads and
/// matches its golden hash.
#[test]
fn flame_3d_rises_is_bit_identical_at_one_and_two_threads_and_matches_golden() {
    let (sim, one) = in_pool(1, flame3_after_30);
    let (_, two) = in_pool(2, flame3_after_30);
    assert_eq!(one, two, "1 and 2 threads differ");
    let vel = sim.velocity();
    for f in [&vel.u, &vel.v, &vel.w, sim.temperature()] {
        assert!(f.as_slice().iter().all(|x| x.is_finite()), "non-finite {:?}", f.lattice());
    }
    // The plume: cells hotter than a tenth of the inlet; their mean vertical velocity
    // (cell-centred) is upward, and heat has risen well above the inlet.
    let (s, t) = (sim.shape(), sim.temperature());
    let (nx, ny, nz) = (s.nx(), s.ny(), s.nz());
    let (mut sum, mut cells, mut top) = (0.0f64, 0usize, 0usize);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if t.get3(i, j, k) > 0.5 {
                    sum += f64::from(0.5 * (vel.v.get3(i, j, k) + vel.v.get3(i, j + 1, k)));
                    cells += 1;
                    top = top.max(j);
                }
            }
        }
    }
    assert!(cells > 50, "only {cells} hot cells");
    assert!(sum / cells as f64 > 0.02, "mean plume velocity {}", sum / cells as f64);
    assert!(top >= ny / 3, "the plume only reached row {top}");
    // The flame is 3D: the flicker varies over x and z, so the flow does too.
    assert!(vel.w.max_abs() > 1e-3, "w stayed {}", vel.w.max_abs());
    if std::env::var_os("FF_UPDATE_GOLDEN").is_none() {
        assert_eq!(one, GOLDEN_FLAME_3D_HASH, "golden 3D flame hash changed: new value {one:#018x}");
    }
}

/// Walls hold zero normal velocity after a step, on every wall face of the box and on
/// every face of a solid; an open top lets the plume out and a closed one does not.
#[test]
fn walls_and_solids_hold_zero_normal_velocity_and_an_open_top_lets_the_plume_out() {
    let (nx, ny, nz) = (20, 16, 16);
    let base = FluidConfig { nx, ny, nz: Some(nz), ..flame3(nx) };
    // A solid block beside the plume.
    let solid: Vec<bool> = (0..nx * ny * nz)
        .map(|c| {
            let (i, j, k) = (c % nx, c / nx % ny, c / (nx * ny));
            (3..7).contains(&i) && (6..9).contains(&j) && (5..11).contains(&k)
        })
        .collect();
    let mut top_flux = Vec::new();
    for top in [Face::Open, Face::Wall] {
        let boundary = Boundary { top, ..Boundary::default() };
        let mut sim = FluidSim::new(FluidConfig { boundary, ..base.clone() }, 3).unwrap();
        sim.set_solid_mask(&solid).unwrap();
        for _ in 0..60 {
            assert!(sim.step().converged);
        }
        let vel = sim.velocity();
        for k in 0..nz {
            for j in 0..ny {
                assert_eq!(vel.u.get3(0, j, k), 0.0);
                assert_eq!(vel.u.get3(nx, j, k), 0.0);
            }
        }
        for k in 0..nz {
            for i in 0..nx {
                assert_eq!(vel.v.get3(i, 0, k), 0.0);
            }
        }
        for j in 0..ny {
            for i in 0..nx {
                assert_eq!(vel.w.get3(i, j, 0), 0.0);
                assert_eq!(vel.w.get3(i, j, nz), 0.0);
            }
        }
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    if solid[(k * ny + j) * nx + i] {
                        let faces = [
                            vel.u.get3(i, j, k),
                            vel.u.get3(i + 1, j, k),
                            vel.v.get3(i, j, k),
                            vel.v.get3(i, j + 1, k),
                            vel.w.get3(i, j, k),
                            vel.w.get3(i, j, k + 1),
                        ];
                        assert_eq!(faces, [0.0; 6], "{top:?}: solid cell ({i}, {j}, {k})");
                    }
                }
            }
        }
        assert!(sim.max_divergence() * sim.shape().h() <= 1e-5 * vel.max_abs());
        // The heat carried out through the top, `sum v T` over its faces (walls elsewhere
        // make the net volume flux through it zero: what leaves is hot, what enters is
        // ambient).
        let (mut heat, mut hot) = (0.0f64, 0.0f64);
        for k in 0..nz {
            for i in 0..nx {
                let t = f64::from(sim.temperature().get3(i, ny - 1, k));
                heat += f64::from(vel.v.get3(i, ny, k)) * t;
                hot += t;
            }
        }
        assert!(hot > 1.0, "{top:?}: no heat reached the top row ({hot})");
        top_flux.push(heat);
    }
    assert!(top_flux[0] > 0.01, "open top: heat outflow {}", top_flux[0]);
    assert_eq!(top_flux[1], 0.0, "closed top: heat outflow {}", top_flux[1]);
}

/// With the front and back open, a wind along z blows through the box: the flow leaves
/// by the back face; with them walls, nothing crosses them.
#[test]
fn a_wind_along_z_blows_through_open_front_and_back_faces() {
    let (nx, ny, nz) = (16, 20, 16);
    let mut through = Vec::new();
    for open in [true, false] {
        let boundary = Boundary { front: face(open), back: face(open), ..Boundary::default() };
        let config = FluidConfig { nx, ny, nz: Some(nz), boundary, ..flame3(nx) };
        let mut sim = FluidSim::new(config, 2).unwrap();
        sim.set_wind(Some(Vector3::new(0.0, 0.0, 0.4)), 2.0);
        for _ in 0..15 {
            assert!(sim.step().converged);
        }
        let w = &sim.velocity().w;
        let back: f64 = (0..ny)
            .flat_map(|j| (0..nx).map(move |i| (i, j)))
            .map(|(i, j)| f64::from(w.get3(i, j, nz)))
            .sum();
        through.push(back / (nx * ny) as f64);
    }
    assert!(through[0] > 0.2, "open: mean w through the back {}", through[0]);
    assert_eq!(through[1], 0.0, "walls: mean w through the back {}", through[1]);
}

/// Every 3D configuration error names its field: 2D shapes in a 3D flame and 3D shapes
/// in a 2D one, a z velocity in 2D, a grid past the cell cap, and one past the memory
/// guard (naming `nz` and the bytes).
#[test]
fn invalid_3d_configurations_name_their_fields() {
    let paths = |c: &FluidConfig| c.validate().unwrap_err().into_iter().map(|p| p.path).collect::<Vec<_>>();
    let mut c = FluidConfig { nz: Some(16), ..FluidConfig::default() };
    assert_eq!(paths(&c), ["sources[0].region"]);
    c.sources = vec![Source::rising_flame_3d(), Source::rising_flame()];
    assert_eq!(paths(&c), ["sources[1].region"]);
    c.sources[0].region = SourceShape::Sphere { centre: [0.5, f32::NAN, 0.5], radius: -1.0 };
    c.sources[1] = Source::rising_flame_3d();
    assert_eq!(paths(&c), ["sources[0].region.centre[1]", "sources[0].region.radius"]);
    let mut d = FluidConfig::default();
    d.sources[0].velocity_z = 0.1;
    d.sources.push(Source::rising_flame_3d());
    assert_eq!(paths(&d), ["sources[0].velocity_z", "sources[1].region"]);
    let e = FluidConfig { nz: Some(1), ..flame3(16) };
    assert_eq!(paths(&e), ["nx, ny, nz"]);
    let f = FluidConfig { nz: Some(1 << 20), ..flame3(64) };
    assert_eq!(paths(&f), ["nx, ny, nz"], "past MAX_CELLS");
    // A grid of MAX_CELLS cells whose flame needs more than MAX_FLUID_BYTES: a thin one,
    // whose padded pressure vectors hold twice as many values as it has cells.
    let thin = FluidConfig { nx: 2, ny: 128, nz: Some(1 << 16), ..flame3(2) };
    let bytes = thin.estimated_bytes().unwrap();
    assert!(bytes > MAX_FLUID_BYTES, "{bytes}");
    let problems = thin.validate().unwrap_err();
    assert_eq!(problems.len(), 1, "{problems:?}");
    assert_eq!(problems[0].path, "nz");
    assert!(problems[0].message.contains(&bytes.to_string()), "{}", problems[0].message);
    assert!(FluidSim::new(thin, 1).is_err());
    // The default 3D flame of that many cells in a cube fits, MacCormack too.
    let cube = FluidConfig { ny: 256, nz: Some(256), ..flame3(256) };
    assert_eq!(cube.validate(), Ok(()));
    assert_eq!(FluidConfig { advection: Advection::MacCormack, ..cube }.validate(), Ok(()));
    // In 2D the guard names `nx`: 4096^2 cells is within MAX_CELLS but not within the
    // bytes; 2048^2 fits with every option.
    let wide = FluidConfig { nx: 4096, ny: 4096, ..FluidConfig::default() };
    assert_eq!(paths(&wide), ["nx"]);
    let all = FluidConfig {
        nx: 2048,
        ny: 2048,
        advection: Advection::MacCormack,
        viscosity: 1e-4,
        ..FluidConfig::default()
    };
    assert_eq!(all.validate(), Ok(()));
}

/// Source shapes in 3D: a box and a sphere contain what they should, a 2D shape is its
/// extrusion along z.
#[test]
fn source_shapes_contain_their_points_in_3d() {
    let b = SourceShape::Box { centre: [0.5, 0.2, 0.3], size: [0.2, 0.1, 0.4] };
    assert!(b.contains3(Vector3::new(0.59, 0.24, 0.49)));
    assert!(!b.contains3(Vector3::new(0.59, 0.24, 0.51)));
    let (lo, hi) = b.bounds3();
    assert!((lo - Vector3::new(0.4, 0.15, 0.1)).abs().max_element() < 1e-6);
    assert!((hi - Vector3::new(0.6, 0.25, 0.5)).abs().max_element() < 1e-6);
    let r = SourceShape::Rect { centre: [0.5, 0.2], size: [0.2, 0.1] };
    assert!(r.contains3(Vector3::new(0.55, 0.22, 123.0)));
    assert!(r.bounds3().0.z.is_infinite() && r.bounds3().1.z.is_infinite());
    assert!(b.is_3d() && !r.is_3d());
}

/// Scene-file form (`--features serde`): a 2D configuration writes neither `nz` nor
/// `velocity_z`, so 2D files read and write as before; a 3D one round-trips with its
/// depth, its `box` and `sphere` inlets and their z velocity.
#[cfg(feature = "serde")]
#[test]
fn configurations_round_trip_and_2d_files_keep_their_keys() {
    let two = FluidConfig::default();
    let json = serde_json::to_string(&two).unwrap();
    assert!(!json.contains("nz") && !json.contains("velocity_z"), "{json}");
    assert!(!json.contains("front") && !json.contains("back"), "{json}");
    assert_eq!(serde_json::from_str::<FluidConfig>(&json).unwrap(), two);
    let mut three = flame3(24);
    three.sources[0].velocity_z = -0.05;
    three.sources.push(Source {
        region: SourceShape::Sphere { centre: [0.3, 0.2, 0.6], radius: 0.05 },
        ..Source::rising_flame_3d()
    });
    let json = serde_json::to_string(&three).unwrap();
    for key in ["\"nz\":24", "\"shape\":\"box\"", "\"shape\":\"sphere\"", "\"velocity_z\":-0.05"] {
        assert!(json.contains(key), "`{key}` missing from {json}");
    }
    let back: FluidConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(back, three);
    assert_eq!(back.validate(), Ok(()));
    // A file sets the depth and a 3D inlet by these keys.
    let text = r#"{"nx": 16, "ny": 16, "nz": 8,
        "sources": [{"region": {"shape": "box", "centre": [0.5, 0.1, 0.25], "size": [0.2, 0.1, 0.2]},
                     "velocity_z": 0.1}]}"#;
    let read: FluidConfig = serde_json::from_str(text).unwrap();
    assert_eq!((read.nz, read.sources[0].velocity3()), (Some(8), Vector3::new(0.0, 0.25, 0.1)));
    assert_eq!(read.validate(), Ok(()));
}

/// Every part of the 3D step runs on the smallest grids and odd shapes (rows shorter than
/// a block of lanes, two cells along an axis), with every option on at once, and keeps the
/// fields finite and the velocity divergence-free.
#[test]
fn tiny_and_odd_3d_grids_step_with_every_option() {
    for (nx, ny, nz) in [(2, 2, 2), (3, 2, 5), (17, 3, 2), (2, 19, 33), (33, 18, 7)] {
        for advection in [Advection::SemiLagrangian, Advection::MacCormack] {
            let boundary = Boundary { left: Face::Open, back: Face::Open, ..Boundary::default() };
            let config = FluidConfig {
                nx,
                ny,
                nz: Some(nz),
                advection,
                viscosity: 1e-3,
                boundary,
                sources: vec![Source {
                    region: SourceShape::Sphere { centre: [0.5, 0.1, 0.1], radius: 0.3 },
                    velocity_z: 0.1,
                    ..Source::rising_flame_3d()
                }],
                ..FluidConfig::default()
            };
            let mut sim = FluidSim::new(config, 9).unwrap();
            let solid: Vec<bool> = (0..nx * ny * nz).map(|c| c % 11 == 5).collect();
            sim.set_solid_mask(&solid).unwrap();
            sim.set_wind(Some(Vector3::new(0.2, 0.0, -0.1)), 1.0);
            for _ in 0..5 {
                let stats = sim.step();
                assert!(stats.converged, "{nx}x{ny}x{nz} {advection:?}: {stats:?}");
            }
            let vel = sim.velocity();
            for f in [&vel.u, &vel.v, &vel.w, sim.temperature()] {
                assert!(f.as_slice().iter().all(|x| x.is_finite()), "{nx}x{ny}x{nz} {advection:?}");
            }
            let rel = sim.max_divergence() * sim.shape().h() / vel.max_abs().max(f32::MIN_POSITIVE);
            assert!(rel <= 1e-5, "{nx}x{ny}x{nz} {advection:?}: max|div| h / max|u| = {rel:e}");
        }
    }
}
