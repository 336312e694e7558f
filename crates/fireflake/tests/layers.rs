//! The linear layers of the frames (`render_with_layers`) and their OpenEXR files: the
//! image is unchanged, it is the display transform of the beauty, hot cores are HDR, 3D
//! frames carry the flame's opacity and a depth where the flame and the sparks are.

use std::path::Path;

use ff_export::exr::{
    DEPTH_FAR, ExrCompression, Layers, display_of_light, frame_exr, frame_exr_with, frame_path,
    read_frame_exr,
};
use ff_forces::SparkKind;
use ff_grid::{D2, D3, Dim, Field, GridShape, Lattice, Vector3};
use ff_sim::{Camera, Scene, Simulation};
use fireflake::frames::{Frame, FrameRenderer};
use fireflake::render::{ColorBy, RenderSettings, encode_png};
use fireflake::render3d::{FrameInput3, Renderer3};
use fireflake_tests::in_pool;
use image::RgbImage;

/// The paper's 2D scene on a smaller grid.
fn scene_2d(n: usize) -> Scene {
    let mut scene = Scene::default();
    scene.fluid.nx = n;
    scene.fluid.ny = n;
    scene
}

/// A small 3D scene: a box inlet on the floor, sparks every step.
fn scene_3d(nx: usize, ny: usize, nz: usize) -> Scene {
    let mut scene = Scene::default();
    scene.fluid.nx = nx;
    scene.fluid.ny = ny;
    scene.fluid.nz = Some(nz);
    scene.fluid.sources = vec![ff_fluid::Source::rising_flame_3d()];
    scene.emission.probability = 1.0;
    scene
}

/// `sim` after `steps` steps.
fn run<D: Dim>(scene: Scene, steps: usize) -> Simulation<D> {
    let mut sim = Simulation::<D>::from_scene(scene).unwrap();
    for _ in 0..steps {
        sim.step().unwrap();
    }
    sim
}

/// The largest difference, in 8-bit steps, between `img` and the display transform of
/// `beauty` (per channel), and where.
fn display_mismatch(img: &RgbImage, beauty: &[[f32; 4]]) -> (i32, usize) {
    let mut worst = (0, 0);
    for (i, (px, b)) in img.as_raw().chunks_exact(3).zip(beauty).enumerate() {
        for c in 0..3 {
            let shown = (display_of_light(b[c]).clamp(0.0, 1.0) * 255.0).round() as i32;
            let d = (shown - i32::from(px[c])).abs();
            if d > worst.0 {
                worst = (d, i);
            }
        }
    }
    worst
}

fn beauty_of(layers: &Layers) -> Vec<[f32; 4]> {
    (0..layers.len()).map(|i| layers.beauty(i)).collect()
}

/// Checks what every frame's layers must hold: the image unchanged, the PNG the display
/// transform of the beauty (in `f32` and as written to the OpenEXR file), no NaN,
/// alphas in `[0, 1]`.
fn check_frame<D: Dim>(renderer: &mut FrameRenderer, sim: &Simulation<D>, layers: &mut Layers) -> RgbImage {
    let frame = Frame::of(sim);
    let img = renderer.render_with_layers(&frame, layers);
    assert_eq!(img, renderer.render(&frame), "the image is the same with layers");
    assert_eq!((layers.width as u32, layers.height as u32), img.dimensions());
    let (d, at) = display_mismatch(&img, &beauty_of(layers));
    assert!(d <= 1, "f32 beauty vs PNG: {d} steps at pixel {at}");
    let back = read_frame_exr(&frame_exr(layers).unwrap()).unwrap();
    let (d, at) = display_mismatch(&img, &back.beauty);
    assert!(d <= 1, "half beauty vs PNG: {d} steps at pixel {at}");
    for (i, b) in back.beauty.iter().enumerate() {
        assert!(b.iter().all(|v| v.is_finite()), "pixel {i}: {b:?}");
        assert!((0.0..=1.0).contains(&b[3]), "pixel {i}: alpha {}", b[3]);
    }
    img
}

#[test]
fn a_2d_frame_with_layers_is_the_same_image_and_its_display_transform() {
    let sim = run::<D2>(scene_2d(64), 40);
    assert!(!sim.sparks().is_empty());
    for color_by in [ColorBy::Glow, ColorBy::Kind, ColorBy::Speed] {
        let settings = RenderSettings { scale: 2, color_by, ..RenderSettings::default() };
        let mut renderer = FrameRenderer::of(&sim, settings);
        let mut layers = Layers::default();
        check_frame(&mut renderer, &sim, &mut layers);
        assert!(
            layers.depth.is_none() && layers.flame_alpha.is_none(),
            "2D frames have no depth, no flame alpha"
        );
        // The hot core is HDR (its red is past the display's 1), the night is not.
        let beauty = beauty_of(&layers);
        let hottest = beauty.iter().map(|b| b[0]).fold(0.0, f32::max);
        assert!(hottest > 1.0, "{color_by:?}: hottest {hottest}");
        let dim = beauty.iter().filter(|b| b[0] < 0.1).count();
        assert!(dim > beauty.len() / 4, "{color_by:?}: most of the frame is the dark night ({dim})");
        // Spark light sits in the sparks layer, with a matching alpha.
        let lit = layers.sparks.iter().filter(|s| s[0] > 0.05).count();
        assert!(lit > 20, "{color_by:?}: {lit} pixels of spark light");
        for s in &layers.sparks {
            let a = 1.0 - (-s[0].max(s[1]).max(s[2])).exp();
            assert!((s[3] - a).abs() < 1e-6, "{s:?}");
        }
    }
}

#[test]
fn a_3d_frame_with_layers_is_the_same_image_and_its_display_transform() {
    let sim = run::<D3>(scene_3d(24, 32, 20), 25);
    assert!(!sim.sparks().is_empty());
    let mut renderer = FrameRenderer::of(&sim, RenderSettings::default());
    let mut layers = Layers::default();
    check_frame(&mut renderer, &sim, &mut layers);
    let (alpha, depth) = (layers.flame_alpha.as_ref().unwrap(), layers.depth.as_ref().unwrap());
    let beauty = beauty_of(&layers);
    assert!(beauty.iter().any(|b| b[0] > 1.0), "a hot core is HDR");
    // Where the flame is more than half opaque, the depth is in the box (the camera frames
    // it from a distance of about 2 to 3); where nothing is, it is far.
    let FrameRenderer::Volume(r) = &renderer else { panic!("a 3D renderer") };
    let near = r.project(Vector3::new(0.5, 0.5, 0.0)).unwrap().1 - 1.0;
    let far = r.project(Vector3::new(0.5, 0.5, 0.625)).unwrap().1 + 1.0;
    let opaque = alpha.iter().filter(|&&a| a > 0.5).count();
    assert!(opaque > 100, "{opaque} pixels of opaque flame");
    for (i, (&a, &z)) in alpha.iter().zip(depth).enumerate() {
        if a > 0.5 {
            assert!(z > near && z < far, "pixel {i}: alpha {a}, depth {z} outside {near}..{far}");
        }
        assert!(z > 0.0 && (z < far || z == DEPTH_FAR), "pixel {i}: depth {z}");
    }
    assert!(depth.iter().filter(|&&z| z == DEPTH_FAR).count() > depth.len() / 4, "the night is far");
    // Some depth comes from sparks alone: pixels in front of no opaque flame.
    let sparks_only = alpha.iter().zip(depth).filter(|&(&a, &z)| a <= 0.5 && z < DEPTH_FAR).count();
    assert!(sparks_only > 0, "no spark marks a depth");
}

#[test]
fn layers_are_the_same_at_any_thread_count_and_keep_their_memory() {
    let sim2 = run::<D2>(scene_2d(48), 30);
    let sim3 = run::<D3>(scene_3d(16, 24, 16), 20);
    let draw = |threads: usize| {
        in_pool(threads, || {
            let mut out = Vec::new();
            let mut r2 = FrameRenderer::of(&sim2, RenderSettings { scale: 2, ..RenderSettings::default() });
            let mut r3 = FrameRenderer::of(&sim3, RenderSettings::default());
            let mut layers = Layers::default();
            r2.render_with_layers(&Frame::of(&sim2), &mut layers);
            out.push(frame_exr(&layers).unwrap());
            r3.render_with_layers(&Frame::of(&sim3), &mut layers);
            let ptr =
                (layers.flame.as_ptr(), layers.sparks.as_ptr(), layers.depth.as_ref().unwrap().as_ptr());
            out.push(frame_exr(&layers).unwrap());
            // A second 3D frame reuses the buffers.
            r3.render_with_layers(&Frame::of(&sim3), &mut layers);
            let again =
                (layers.flame.as_ptr(), layers.sparks.as_ptr(), layers.depth.as_ref().unwrap().as_ptr());
            assert_eq!(ptr, again, "the layers' buffers are reused");
            out
        })
    };
    assert_eq!(draw(1), draw(3), "the same bytes at 1 and 3 threads");
}

/// One spark in an empty box: it marks its own depth at its head, its light is in the
/// sparks layer and none of it in the flame's; behind an opaque flame it marks nothing.
#[test]
fn a_spark_marks_its_depth_unless_the_flame_hides_it() {
    let shape = GridShape::new_3d(32, 32, 32).unwrap();
    let camera = Camera { position: [0.5, 0.5, -2.0], target: [0.5, 0.5, 0.5], fov: 40.0 };
    let mut r = Renderer3::new(shape, camera, RenderSettings::default());
    let p = Vector3::new(0.62, 0.41, 0.3);
    let (positions, velocities) = ([p], [Vector3::new(0.0, 0.3, 0.0)]);
    let input = |temperature| FrameInput3 {
        temperature,
        positions: &positions,
        velocities: &velocities,
        radii: &[0.01],
        temperatures: &[0.8],
        kinds: &[SparkKind::NearFlame],
        ages: &[1.0],
        ember: None,
        t_max: 5.0,
        dt: 0.1,
        max_age: 8.0,
    };
    let cold = Field::zeros(shape, Lattice::Centre);
    let mut layers = Layers::default();
    r.render_with_layers(&input(&cold), &mut layers);
    let ([x, y], z) = r.project(p).unwrap();
    let at = y as usize * layers.width + x as usize;
    let depth = layers.depth.as_ref().unwrap();
    assert!((depth[at] - z).abs() < 0.01, "depth {} vs the spark's {z}", depth[at]);
    assert!(layers.sparks[at][3] > 0.5, "{:?}", layers.sparks[at]);
    assert!(layers.flame_alpha.as_ref().unwrap().iter().all(|&a| a == 0.0), "no flame, no flame alpha");
    let marked = depth.iter().filter(|&&d| d < DEPTH_FAR).count();
    assert!(marked > 0 && marked < 200, "{marked} pixels mark the spark's depth");
    // A wall of hot gas between the camera and the spark: the wall's depth wins.
    let wall = Field::from_fn3(shape, Lattice::Centre, |q| if q.z < 0.2 { 6.0 } else { 0.0 });
    r.render_with_layers(&input(&wall), &mut layers);
    let depth = layers.depth.as_ref().unwrap();
    assert!(depth[at] < z - 0.05, "the flame in front: depth {} vs the spark's {z}", depth[at]);
    assert!(layers.flame_alpha.as_ref().unwrap()[at] > 0.9);
}

/// Writes `frames` frames of `sim` as `dir/frames/frame_NNNNN.{png,exr}` after `warm`
/// steps, one every `every` steps, and a `run.json` naming the grid; prints, per
/// compression, the mean size and the single-threaded encoding time.
fn write_frames<D: Dim>(
    dir: &Path,
    mut sim: Simulation<D>,
    settings: RenderSettings,
    warm: usize,
    every: usize,
) {
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    let nz = sim.scene().fluid.nz.map_or("null".to_string(), |n| n.to_string());
    std::fs::write(dir.join("run.json"), format!("{{\"scene\": {{\"fluid\": {{\"nz\": {nz}}}}}}}\n"))
        .unwrap();
    for _ in 0..warm {
        sim.step().unwrap();
    }
    let mut renderer = FrameRenderer::of(&sim, settings);
    let mut layers = Layers::default();
    let mut stats = vec![(0usize, 0.0f64); ExrCompression::ALL.len()];
    let n = 4;
    for k in 0..n {
        for _ in 0..every {
            sim.step().unwrap();
        }
        let img = renderer.render_with_layers(&Frame::of(&sim), &mut layers);
        std::fs::write(dir.join(frame_path(k)).with_extension("png"), encode_png(&img, false)).unwrap();
        std::fs::write(dir.join(frame_path(k)), frame_exr(&layers).unwrap()).unwrap();
        for (c, s) in ExrCompression::ALL.into_iter().zip(&mut stats) {
            let best = (0..5)
                .map(|_| {
                    let t = std::time::Instant::now();
                    let bytes = in_pool(1, || frame_exr_with(&layers, c).unwrap());
                    (bytes.len(), t.elapsed().as_secs_f64())
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            s.0 += best.0;
            s.1 += best.1;
        }
    }
    let (w, h) = renderer.size();
    for (c, (bytes, secs)) in ExrCompression::ALL.into_iter().zip(stats) {
        eprintln!(
            "{} {w}x{h} {:>5}: {:>9} bytes {:>7.2} ms",
            dir.display(),
            c.name(),
            bytes / n,
            1e3 * secs / n as f64
        );
    }
}

/// Writes a 2D and a 3D run's frames under `$FF_EXR_DIR/2d` and `$FF_EXR_DIR/3d` for
/// `xtask/interop/check_exr.py` (and prints the compressions' sizes and times).
#[test]
#[ignore = "writes frames for the OpenEXR reader check: FF_EXR_DIR=dir cargo test -p fireflake --test layers -- --ignored"]
fn write_frames_for_the_reader_check() {
    let Some(dir) = std::env::var_os("FF_EXR_DIR") else {
        panic!("set FF_EXR_DIR to the folder to write to");
    };
    let dir = Path::new(&dir);
    let settings = RenderSettings { scale: 2, ..RenderSettings::default() };
    write_frames(&dir.join("2d"), Simulation::<D2>::from_scene(scene_2d(256)).unwrap(), settings, 60, 10);
    let sim = Simulation::<D3>::from_scene(scene_3d(48, 64, 40)).unwrap();
    write_frames(&dir.join("3d"), sim, RenderSettings::default(), 30, 8);
}
