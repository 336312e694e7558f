//! 3D frames (`fireflake::render3d`): where the flame and the sparks land, what is not
//! drawn, colours, thread counts, hostile input and allocation.

mod plume;

use ff_forces::SparkKind;
use ff_grid::{Field, GridShape, Lattice, Real, Vector3};
use ff_sim::Camera;
use fireflake::render::{ColorBy, RenderSettings};
use fireflake::render3d::{FrameInput3, MIN_WIDTH, Renderer3};
use fireflake_tests::alloc::{CountingAlloc, measure};
use fireflake_tests::in_pool;
use image::RgbImage;

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// Sparks of one frame, owned.
#[derive(Debug, Clone, Default)]
struct Sparks {
    positions: Vec<Vector3>,
    velocities: Vec<Vector3>,
    radii: Vec<Real>,
    temperatures: Vec<Real>,
    kinds: Vec<SparkKind>,
    ages: Vec<Real>,
}

impl Sparks {
    /// A spark at `p` moving at `v`, of radius 0.006, hot gas 0.5, one second old.
    fn push(&mut self, p: Vector3, v: Vector3, kind: SparkKind) -> &mut Self {
        self.positions.push(p);
        self.velocities.push(v);
        self.radii.push(0.006);
        self.temperatures.push(0.5);
        self.kinds.push(kind);
        self.ages.push(1.0);
        self
    }

    fn input<'a>(&'a self, temperature: &'a Field) -> FrameInput3<'a> {
        FrameInput3 {
            temperature,
            positions: &self.positions,
            velocities: &self.velocities,
            radii: &self.radii,
            temperatures: &self.temperatures,
            kinds: &self.kinds,
            ages: &self.ages,
            ember: None,
            t_max: 5.0,
            dt: 0.1,
            max_age: 8.0,
        }
    }
}

fn cube(n: usize) -> GridShape {
    GridShape::new_3d(n, n, n).unwrap()
}

/// A front camera two units before the box's centre, looking along +z.
fn front() -> Camera {
    Camera { position: [0.5, 0.5, -2.0], target: [0.5, 0.5, 0.5], fov: 40.0 }
}

fn total(c: [u8; 3]) -> u32 {
    c.iter().map(|&x| u32::from(x)).sum()
}

/// Whether two frames are the same, naming the first pixel where they differ.
fn same(a: &RgbImage, b: &RgbImage) -> Result<(), String> {
    if a.dimensions() != b.dimensions() {
        return Err(format!("sizes {:?} and {:?}", a.dimensions(), b.dimensions()));
    }
    match a.enumerate_pixels().zip(b.pixels()).find(|((_, _, p), q)| p != q) {
        Some(((x, y, p), q)) => Err(format!("pixel ({x}, {y}): {:?} vs {:?}", p.0, q.0)),
        None => Ok(()),
    }
}

/// The brightest pixel and its colour.
fn peak(img: &RgbImage) -> ((u32, u32), [u8; 3]) {
    let mut best = ((0, 0), [0; 3]);
    for (x, y, p) in img.enumerate_pixels() {
        if total(p.0) > total(best.1) {
            best = ((x, y), p.0);
        }
    }
    best
}

/// A hot Gaussian blob of radius ~0.1 at `centre` in a 32^3 field.
fn blob(centre: Vector3) -> Field {
    Field::from_fn3(cube(32), Lattice::Centre, |p| 6.0 * (-(p - centre).length_squared() / 0.01).exp())
}

#[test]
fn a_hot_blob_is_brighter_at_its_projected_centre_than_at_the_corner() {
    let centre = Vector3::new(0.4, 0.6, 0.55);
    let temperature = blob(centre);
    for camera in [front(), Camera::framing([1.0, 1.0, 1.0]), Camera { position: [1.9, 1.2, 0.3], ..front() }]
    {
        let mut r = Renderer3::new(cube(32), camera, RenderSettings::default());
        let img = r.render(&FrameInput3::flame_only(&temperature, 5.0));
        let ([x, y], _) = r.project(centre).unwrap();
        let at = img.get_pixel(x as u32, y as u32).0;
        let corner = img.get_pixel(1, 1).0;
        assert!(total(at) > total(corner) + 300, "{camera:?}: centre {at:?} vs corner {corner:?}");
        // The hot core is white-yellow: red saturated, green high.
        assert!(at[0] == 255 && at[1] > 180, "{camera:?}: {at:?}");
        // The blob is small: halfway to the frame's edge the gas is dark again (only the
        // glow is left).
        let (w, _) = r.size();
        let far = img.get_pixel(((x as u32) + w / 3).min(w - 1), y as u32).0;
        assert!(total(far) < total(at) / 4, "{camera:?}: {far:?} vs {at:?}");
    }
}

#[test]
fn frames_are_at_least_384_wide_and_framed_to_the_box() {
    let r = Renderer3::new(cube(32), Camera::framing([1.0; 3]), RenderSettings::default());
    assert_eq!(r.size(), (MIN_WIDTH, MIN_WIDTH));
    let r = Renderer3::new(
        cube(32),
        Camera::framing([1.0; 3]),
        RenderSettings { scale: 3, ..RenderSettings::default() },
    );
    assert_eq!(r.size(), (3 * MIN_WIDTH, 3 * MIN_WIDTH));
    let tall = GridShape::new_3d(32, 48, 32).unwrap();
    let r = Renderer3::new(tall, Camera::framing(tall.extent3().to_array()), RenderSettings::default());
    assert_eq!(r.size(), (MIN_WIDTH, MIN_WIDTH * 4 / 3), "a tall box gets a 3:4 frame");
    let wide = GridShape::new_3d(512, 16, 16).unwrap();
    let r = Renderer3::new(wide, Camera::framing(wide.extent3().to_array()), RenderSettings::default());
    assert_eq!(r.size().0, 512, "a finer grid than 384 cells across gets a pixel per cell");
    // An invalid camera frames the grid by default instead.
    let bad = Camera { position: [0.5; 3], target: [0.5; 3], fov: 40.0 };
    let r = Renderer3::new(cube(32), bad, RenderSettings::default());
    assert_eq!(*r.camera(), Camera::framing([1.0; 3]));
}

/// The corners of a grid's box, projected through `r`: the pixel positions, and the
/// bounds of their bounding rectangle.
fn projected_box(r: &Renderer3, shape: GridShape) -> (Vec<[f32; 2]>, [f32; 2], [f32; 2]) {
    let e = shape.extent3();
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    let mut out = Vec::new();
    for corner in 0..8 {
        let p = Vector3::new(
            if corner & 1 == 0 { 0.0 } else { e.x },
            if corner & 2 == 0 { 0.0 } else { e.y },
            if corner & 4 == 0 { 0.0 } else { e.z },
        );
        let ([x, y], _) = r.project(p).unwrap();
        out.push([x, y]);
        lo = [lo[0].min(x), lo[1].min(y)];
        hi = [hi[0].max(x), hi[1].max(y)];
    }
    (out, lo, hi)
}

proptest::proptest! {
    /// The default framing of any box, through the frame it gets, shows the whole box:
    /// every corner lands inside the frame.
    #[test]
    fn the_default_framing_holds_the_whole_box(nx in 2usize..64, ny in 2usize..64, nz in 2usize..64) {
        let shape = GridShape::new_3d(nx, ny, nz).unwrap();
        let r = Renderer3::new(shape, Camera::framing(shape.extent3().to_array()), RenderSettings::default());
        let (w, h) = r.size();
        for [x, y] in projected_box(&r, shape).0 {
            proptest::prop_assert!((0.0..=w as f32).contains(&x) && (0.0..=h as f32).contains(&y), "({x}, {y}) in {w} x {h}");
        }
    }

    /// ... and a box of a flame's proportions (no side more than four times another) is
    /// not lost in it: it spans more than half the frame's width or height.
    #[test]
    fn the_default_framing_fills_the_frame(nx in 8usize..48, a in 0.25f32..4.0, b in 0.25f32..4.0) {
        let (ny, nz) = ((nx as f32 * a) as usize, (nx as f32 * b) as usize);
        proptest::prop_assume!(ny >= 2 && nz >= 2 && ny <= 4 * nz && nz <= 4 * ny);
        let shape = GridShape::new_3d(nx, ny, nz).unwrap();
        let r = Renderer3::new(shape, Camera::framing(shape.extent3().to_array()), RenderSettings::default());
        let (w, h) = r.size();
        let (_, lo, hi) = projected_box(&r, shape);
        proptest::prop_assert!(hi[0] - lo[0] > 0.5 * w as f32 || hi[1] - lo[1] > 0.5 * h as f32, "{lo:?} {hi:?} in {w} x {h}");
    }
}

/// A spark lands where the pinhole camera puts it: the focal length is half the frame's
/// height over `tan(fov / 2)`; the front camera sees x to the right and y up, a camera
/// on the -x side looking along +x sees -z to the right.
#[test]
fn a_spark_lands_at_the_pixel_the_camera_predicts() {
    let cold = Field::zeros(cube(32), Lattice::Centre);
    let side = Camera { position: [-2.0, 0.5, 0.5], target: [0.5, 0.5, 0.5], fov: 30.0 };
    // (camera, spark, its offsets to the right and up of the camera's axis, its depth)
    let p = Vector3::new(0.62, 0.71, 0.45);
    let cases = [(front(), p, (0.12, 0.21), 2.45), (side, p, (0.05, 0.21), 2.62)];
    for (camera, p, (right, up), depth) in cases {
        let mut r = Renderer3::new(cube(32), camera, RenderSettings::default());
        let (w, h) = r.size();
        let focal = 0.5 * h as f32 / (0.5 * camera.fov.to_radians()).tan();
        let x = 0.5 * w as f32 + focal * right / depth;
        let y = 0.5 * h as f32 - focal * up / depth;
        let ([px, py], d) = r.project(p).unwrap();
        assert!((px - x).abs() < 1e-3 && (py - y).abs() < 1e-3 && (d - depth).abs() < 1e-5, "{px} {py} {d}");
        let mut s = Sparks::default();
        s.push(p, Vector3::ZERO, SparkKind::NearFlame);
        let img = r.render(&s.input(&cold));
        let ((bx, by), c) = peak(&img);
        assert!(total(c) > 120, "the spark is drawn: {c:?}");
        assert_eq!((bx, by), (x as u32, y as u32), "{camera:?}: expected ({x}, {y})");
    }
}

/// A moving spark's streak runs back along its velocity from its head, in depth too: a
/// spark flying at the camera is a dot, one flying across it a line.
#[test]
fn streaks_follow_the_projected_motion() {
    let cold = Field::zeros(cube(32), Lattice::Centre);
    let mut r =
        Renderer3::new(cube(32), front(), RenderSettings { shutter: 1.0, ..RenderSettings::default() });
    // How many pixels across the lit part of the frame spans.
    let span = |img: &RgbImage| {
        let xs: Vec<u32> =
            img.enumerate_pixels().filter(|(_, _, p)| total(p.0) > 20).map(|(x, _, _)| x).collect();
        xs.iter().max().unwrap() - xs.iter().min().unwrap() + 1
    };
    let p = Vector3::new(0.5, 0.5, 0.5);
    let mut across = Sparks::default();
    across.push(p, Vector3::new(1.0, 0.0, 0.0), SparkKind::NearFlame);
    let mut towards = Sparks::default();
    towards.push(p, Vector3::new(0.0, 0.0, -1.0), SparkKind::NearFlame);
    let (a, t) = (r.render(&across.input(&cold)), r.render(&towards.input(&cold)));
    // 0.1 units across at depth 2.5 is ~21 pixels: the streak lies left of the head.
    let ([hx, hy], _) = r.project(p).unwrap();
    let (left, right) = (a.get_pixel(hx as u32 - 12, hy as u32).0, a.get_pixel(hx as u32 + 12, hy as u32).0);
    assert!(total(left) > 30 && total(left) > 3 * total(right), "left {left:?}, right {right:?}");
    let (sa, st) = (span(&a), span(&t));
    assert!(sa > 20 && sa > 2 * st, "across {sa} px vs towards {st} px");
}

#[test]
fn sparks_behind_the_camera_or_outside_the_frame_draw_nothing() {
    let temperature = blob(Vector3::new(0.5, 0.4, 0.5));
    let mut r = Renderer3::new(cube(32), front(), RenderSettings::default());
    let reference = r.render(&FrameInput3::flame_only(&temperature, 5.0));
    let mut s = Sparks::default();
    // Behind the eye (z < -2), beside it, far outside the field of view, and a streak
    // whose both ends lie behind the camera.
    s.push(Vector3::new(0.5, 0.5, -2.5), Vector3::ZERO, SparkKind::NearFlame)
        .push(Vector3::new(0.6, 0.4, -2.0), Vector3::ZERO, SparkKind::Dispersed)
        .push(Vector3::new(5.0, 0.5, 0.5), Vector3::ZERO, SparkKind::NearFlame)
        .push(Vector3::new(0.5, -4.0, 0.0), Vector3::ZERO, SparkKind::NearFlame)
        .push(Vector3::new(0.5, 0.5, -3.0), Vector3::new(0.0, 0.0, 2.0), SparkKind::NearFlame);
    same(&r.render(&s.input(&temperature)), &reference).unwrap();
    // A spark in front of the camera does change the frame (the test can fail).
    s.push(Vector3::new(0.5, 0.5, 0.0), Vector3::ZERO, SparkKind::NearFlame);
    assert!(same(&r.render(&s.input(&temperature)), &reference).is_err());
}

/// A frame of the synthetic plume with its sparks.
fn plume_frame(threads: usize, color_by: ColorBy) -> RgbImage {
    let shape = GridShape::new_3d(40, 48, 36).unwrap();
    let temperature = plume::plume_temperature(shape);
    let s = plume::plume_sparks(&temperature, 3000);
    let input = s.input3(&temperature, 0.05, 3.0);
    let camera = Camera::framing(shape.extent3().to_array());
    in_pool(threads, || {
        Renderer3::new(shape, camera, RenderSettings { color_by, ..RenderSettings::default() }).render(&input)
    })
}

#[test]
fn frames_are_the_same_bits_at_one_and_two_threads() {
    for color_by in [ColorBy::Glow, ColorBy::Speed] {
        let one = plume_frame(1, color_by);
        assert!(one.pixels().filter(|p| total(p.0) > 300).count() > 500, "the plume is drawn");
        same(&one, &plume_frame(2, color_by)).unwrap();
        same(&one, &plume_frame(3, color_by)).unwrap();
    }
}

/// Non-finite spark positions, velocities, temperatures, radii or ages, a non-finite
/// gas and nonsense frame parameters draw nothing wrong: such sparks are skipped (or
/// read as cold) and the rest of the frame is what it would be without them.
#[test]
fn non_finite_input_neither_panics_nor_poisons_the_frame() {
    let temperature = blob(Vector3::new(0.5, 0.45, 0.5));
    let mut r = Renderer3::new(cube(32), front(), RenderSettings::default());
    let mut finite = Sparks::default();
    finite.push(Vector3::new(0.4, 0.5, 0.3), Vector3::new(0.1, 0.2, 0.0), SparkKind::NearFlame);
    finite.push(Vector3::new(0.6, 0.7, 0.6), Vector3::ZERO, SparkKind::Dispersed);
    let reference = r.render(&finite.input(&temperature));
    let mut mixed = finite.clone();
    for b in [Real::NAN, Real::INFINITY, Real::NEG_INFINITY] {
        for (p, v) in [
            (Vector3::new(b, 0.5, 0.5), Vector3::ZERO),
            (Vector3::new(0.5, b, 0.5), Vector3::ZERO),
            (Vector3::new(0.5, 0.5, b), Vector3::ZERO),
            (Vector3::splat(0.5), Vector3::new(b, 0.0, 0.0)),
            (Vector3::splat(0.5), Vector3::new(0.0, 0.0, b)),
            (Vector3::splat(1e30), Vector3::splat(1e30)),
        ] {
            mixed.push(p, v, SparkKind::NearFlame);
        }
        // A spark whose age is not finite is not drawn either.
        mixed.push(Vector3::splat(0.5), Vector3::ZERO, SparkKind::NearFlame);
        *mixed.ages.last_mut().unwrap() = b;
    }
    same(&r.render(&mixed.input(&temperature)), &reference).unwrap();

    // A NaN temperature reads as cold gas, an infinite one as the hottest; a NaN radius as
    // the smallest spark.
    let mut cold = finite.clone();
    cold.temperatures[0] = 0.0;
    let mut nan = finite.clone();
    nan.temperatures[0] = Real::NAN;
    same(&r.render(&nan.input(&temperature)), &r.render(&cold.input(&temperature))).unwrap();
    let mut hot = finite.clone();
    hot.temperatures[0] = 1.0;
    let mut inf = finite.clone();
    inf.temperatures[0] = Real::INFINITY;
    same(&r.render(&inf.input(&temperature)), &r.render(&hot.input(&temperature))).unwrap();
    let mut zero = finite.clone();
    zero.radii[0] = 0.0;
    let mut nan_r = finite.clone();
    nan_r.radii[0] = Real::NAN;
    same(&r.render(&nan_r.input(&temperature)), &r.render(&zero.input(&temperature))).unwrap();

    // Non-finite gas: no panic, the frame is still drawn (the finite part of the blob
    // glows), and NaN nowhere turns into black holes in the bright core.
    let mut poisoned = temperature.clone();
    poisoned.set3(2, 2, 2, Real::NAN);
    poisoned.set3(30, 3, 28, Real::INFINITY);
    poisoned.set3(3, 29, 4, Real::NEG_INFINITY);
    let img = r.render(&finite.input(&poisoned));
    let ([x, y], _) = r.project(Vector3::new(0.5, 0.45, 0.5)).unwrap();
    assert_eq!(img.get_pixel(x as u32, y as u32), reference.get_pixel(x as u32, y as u32));

    // Nonsense frame parameters.
    for (t_max, dt, max_age) in
        [(Real::NAN, Real::NAN, Real::NAN), (0.0, Real::INFINITY, -1.0), (-5.0, 0.0, 0.0)]
    {
        let input = FrameInput3 { t_max, dt, max_age, ..finite.input(&temperature) };
        let img = r.render(&input);
        assert_eq!(img.dimensions(), r.size());
    }
    // Slices of unequal length draw the sparks all of them hold.
    let mut short = finite.clone();
    short.ages.truncate(1);
    let mut one = finite.clone();
    for v in [&mut one.positions, &mut one.velocities] {
        v.truncate(1);
    }
    one.radii.truncate(1);
    one.temperatures.truncate(1);
    one.kinds.truncate(1);
    one.ages.truncate(1);
    same(&r.render(&short.input(&temperature)), &r.render(&one.input(&temperature))).unwrap();
    // A 2D field draws no flame, only the sparks.
    let flat = Field::filled(GridShape::new(32, 32).unwrap(), Lattice::Centre, 5.0);
    let img = r.render(&finite.input(&flat));
    assert_eq!(
        img.get_pixel(1, 1).0,
        r.render(&finite.input(&Field::zeros(cube(32), Lattice::Centre))).get_pixel(1, 1).0
    );
}

/// `--color-by kind`: a dispersed spark pink (red over blue over green), a near-flame
/// one blue.
#[test]
fn kind_colours_a_dispersed_spark_pink_and_a_near_flame_one_blue() {
    let cold = Field::zeros(cube(32), Lattice::Centre);
    let mut r = Renderer3::new(
        cube(32),
        front(),
        RenderSettings { color_by: ColorBy::Kind, ..RenderSettings::default() },
    );
    let mut colour = |kind| {
        let mut s = Sparks::default();
        s.push(Vector3::new(0.5, 0.5, -0.5), Vector3::ZERO, kind);
        peak(&r.render(&s.input(&cold))).1
    };
    let pink = colour(SparkKind::Dispersed);
    let blue = colour(SparkKind::NearFlame);
    assert!(pink[0] > pink[2] && pink[2] > pink[1] + 20, "dispersed: {pink:?}");
    assert!(blue[2] > blue[1] && blue[1] > blue[0] && blue[2] > blue[0] + 60, "near-flame: {blue:?}");
}

/// Under `kind` and `speed` the flame steps back: the same gas is dimmer than under
/// `glow`.
#[test]
fn the_flame_steps_back_under_kind_and_speed() {
    let temperature = blob(Vector3::splat(0.5));
    let frame = |color_by| {
        let mut r =
            Renderer3::new(cube(32), front(), RenderSettings { color_by, ..RenderSettings::default() });
        let img = r.render(&FrameInput3::flame_only(&temperature, 5.0));
        let ([x, y], _) = r.project(Vector3::splat(0.5)).unwrap();
        img.get_pixel(x as u32, y as u32).0
    };
    let glow = frame(ColorBy::Glow);
    for c in [ColorBy::Kind, ColorBy::Speed] {
        let dim = frame(c);
        assert!(total(dim) + 150 < total(glow), "{c:?}: {dim:?} vs glow {glow:?}");
    }
}

/// A spark behind the flame's opaque core is dimmer than the same spark in front of it.
#[test]
fn sparks_behind_dense_hot_gas_are_dimmed() {
    let temperature = Field::from_fn3(cube(32), Lattice::Centre, |p| {
        // A hot, thick slab across the middle of the box.
        if (p.z - 0.5).abs() < 0.15 && (p.x - 0.5).abs() < 0.3 && (p.y - 0.5).abs() < 0.3 { 3.0 } else { 0.0 }
    });
    let mut r = Renderer3::new(
        cube(32),
        front(),
        RenderSettings { color_by: ColorBy::Kind, ..RenderSettings::default() },
    );
    let base = r.render(&FrameInput3::flame_only(&temperature, 5.0));
    let mut added = |z: Real| {
        let p = Vector3::new(0.5, 0.5, z);
        let mut s = Sparks::default();
        s.push(p, Vector3::ZERO, SparkKind::NearFlame);
        let img = r.render(&s.input(&temperature));
        let ([x, y], _) = r.project(p).unwrap();
        let (a, b) = (img.get_pixel(x as u32, y as u32).0, base.get_pixel(x as u32, y as u32).0);
        // Blue light added over the flame.
        i32::from(a[2]) - i32::from(b[2])
    };
    let (front_of, behind) = (added(0.2), added(0.8));
    assert!(front_of > 40, "in front: +{front_of}");
    assert!(behind < front_of / 2, "behind: +{behind} vs in front +{front_of}");
}

/// A warm renderer allocates nothing but the image `render` returns: `render_into`
/// reuses every buffer (one thread, so the counter sees all the work).
#[test]
fn warm_frames_do_not_allocate() {
    let shape = GridShape::new_3d(32, 40, 32).unwrap();
    let temperature = plume::plume_temperature(shape);
    let s = plume::plume_sparks(&temperature, 2000);
    let input = s.input3(&temperature, 0.05, 3.0);
    in_pool(1, || {
        let mut r =
            Renderer3::new(shape, Camera::framing(shape.extent3().to_array()), RenderSettings::default());
        let mut img = r.render(&input);
        let ((), n, _) = measure(|| {
            for _ in 0..3 {
                r.render_into(&input, &mut img);
            }
        });
        assert_eq!(n, 0, "{n} allocations in 3 warm frames");
        // The counter does see an allocation on this thread, and a new image is one.
        let (_, probe, _) = measure(|| r.render(&input));
        assert!(probe >= 1);
        assert!(img.pixels().any(|p| total(p.0) > 300), "the frames are drawn");
    });
}
