//! The OpenEXR frames, read back with the `exr` crate's own reader (not this crate's):
//! channel names and types, one part, the beauty as flame plus sparks, HDR values, depth
//! only in 3D, every compression lossless, the same bytes every time, bad layers refused.

use exr::prelude::{FlatSamples, ReadChannels, ReadLayers, f16, read};
use ff_export::exr::{
    DEPTH_FAR, ExrCompression, ExrError, Layers, frame_exr, frame_exr_with, light_of_display, read_frame_exr,
    spark_alpha,
};
use proptest::prelude::*;

/// Every channel of a file: name, whether it is half (else 32-bit float), its samples.
struct Read {
    width: usize,
    height: usize,
    parts: usize,
    channels: Vec<(String, bool, Vec<f32>)>,
}

impl Read {
    fn of(bytes: &[u8]) -> Self {
        let image = read()
            .no_deep_data()
            .largest_resolution_level()
            .all_channels()
            .all_layers()
            .all_attributes()
            .non_parallel()
            .from_buffered(std::io::Cursor::new(bytes))
            .expect("a readable OpenEXR file");
        let layer = &image.layer_data[0];
        let channels = layer
            .channel_data
            .list
            .iter()
            .map(|c| {
                let half = matches!(c.sample_data, FlatSamples::F16(_));
                (c.name.to_string(), half, c.sample_data.values_as_f32().collect())
            })
            .collect();
        Self { width: layer.size.x(), height: layer.size.y(), parts: image.layer_data.len(), channels }
    }

    fn names(&self) -> Vec<&str> {
        self.channels.iter().map(|c| c.0.as_str()).collect()
    }

    fn get(&self, name: &str) -> &[f32] {
        &self.channels.iter().find(|c| c.0 == name).unwrap_or_else(|| panic!("no channel {name}")).2
    }
}

/// A frame of `w` x `h` shaped like a rendered one: a hot flame core (HDR), a dim night,
/// spark light; in 3D the flame's opacity and depth.
fn frame(w: usize, h: usize, three_d: bool) -> Layers {
    let mut layers = Layers::default();
    layers.reset(w, h, three_d);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let (u, v) = (x as f32 / w as f32 - 0.5, y as f32 / h as f32);
            let t = (-(u * u) / 0.02).exp() * v;
            let display = [0.01 + 0.99 * (1.6 * t).min(1.0), 0.008 + 0.95 * t * t, 0.016 + 0.8 * t.powi(4)];
            layers.flame[i] = display.map(light_of_display);
            if (x * 7 + y * 3) % 23 == 0 {
                let light = [1.8 * v, 0.9 * v, 0.3 * v];
                layers.sparks[i] = [light[0], light[1], light[2], spark_alpha(light)];
            }
            if three_d {
                let a = (1.4 * t).min(1.0);
                layers.flame_alpha.as_mut().unwrap()[i] = a;
                layers.depth.as_mut().unwrap()[i] = if a > 0.5 { 2.0 + u } else { DEPTH_FAR };
            }
        }
    }
    layers
}

fn half(v: f32) -> f32 {
    f16::from_f32(v).to_f32()
}

const COLOUR_2D: [&str; 11] =
    ["A", "B", "G", "R", "flame.B", "flame.G", "flame.R", "sparks.A", "sparks.B", "sparks.G", "sparks.R"];

#[test]
fn a_2d_frame_has_the_beauty_flame_and_sparks_in_half_and_no_depth() {
    let layers = frame(40, 24, false);
    let file = Read::of(&frame_exr(&layers).unwrap());
    assert_eq!((file.parts, file.width, file.height), (1, 40, 24));
    assert_eq!(file.names(), COLOUR_2D);
    assert!(file.channels.iter().all(|c| c.1), "colour is half");
    // The beauty is flame + sparks, each stored once in half.
    for c in ["R", "G", "B"] {
        let (b, f, s) = (file.get(c), file.get(&format!("flame.{c}")), file.get(&format!("sparks.{c}")));
        for i in 0..layers.len() {
            let tol = 2f32.powi(-10) * b[i].abs().max(f[i] + s[i]) + 2f32.powi(-24);
            assert!((b[i] - (f[i] + s[i])).abs() <= tol, "{c} {i}: {} vs {} + {}", b[i], f[i], s[i]);
        }
    }
    // 2D: the beauty's alpha is the sparks'.
    assert_eq!(file.get("A"), file.get("sparks.A"));
    let hottest = file.get("R").iter().copied().fold(0.0, f32::max);
    assert!(hottest > 1.0, "a hot core is HDR: {hottest}");
    assert!(file.get("R").iter().any(|&r| r < 0.05), "the night is dark");
}

#[test]
fn a_3d_frame_adds_the_flame_alpha_and_a_float_depth() {
    let layers = frame(32, 48, true);
    let file = Read::of(&frame_exr(&layers).unwrap());
    let mut want: Vec<&str> = COLOUR_2D.to_vec();
    want.extend(["depth.Z", "flame.A"]);
    want.sort_unstable();
    assert_eq!(file.names(), want);
    for (name, half, _) in &file.channels {
        assert_eq!(*half, name != "depth.Z", "{name}: half for colour, float for depth");
    }
    // The depth is exact (32-bit), the far background 1e10.
    assert_eq!(file.get("depth.Z"), layers.depth.as_ref().unwrap().as_slice());
    assert!(file.get("depth.Z").contains(&DEPTH_FAR) && file.get("depth.Z").iter().any(|&z| z < 3.0));
    let (a, fa, sa) = (file.get("A"), file.get("flame.A"), file.get("sparks.A"));
    for i in 0..layers.len() {
        let want = 1.0 - (1.0 - fa[i]) * (1.0 - sa[i]);
        assert!((a[i] - want).abs() <= 2f32.powi(-10), "A {i}: {} vs {want}", a[i]);
    }
}

#[test]
fn every_compression_stores_the_same_samples() {
    for three_d in [false, true] {
        let layers = frame(37, 21, three_d);
        let want = Read::of(&frame_exr_with(&layers, ExrCompression::Uncompressed).unwrap());
        let mut sizes = Vec::new();
        for c in ExrCompression::ALL {
            let bytes = frame_exr_with(&layers, c).unwrap();
            sizes.push((c.name(), bytes.len()));
            let got = Read::of(&bytes);
            assert_eq!(got.names(), want.names(), "{}", c.name());
            for ((name, _, a), (_, _, b)) in got.channels.iter().zip(&want.channels) {
                assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()), "{} {name}", c.name());
            }
        }
        let raw = sizes[0].1;
        assert!(sizes[1..].iter().all(|&(_, n)| n < raw), "every compression shrinks the frame: {sizes:?}");
    }
    // Uncompressed samples are the inputs rounded to half.
    let layers = frame(9, 5, false);
    let file = Read::of(&frame_exr_with(&layers, ExrCompression::Uncompressed).unwrap());
    let flame_g: Vec<f32> = layers.flame.iter().map(|f| half(f[1])).collect();
    assert_eq!(file.get("flame.G"), flame_g.as_slice());
}

#[test]
fn the_same_layers_give_the_same_bytes() {
    let layers = frame(64, 64, true);
    for c in ExrCompression::ALL {
        assert_eq!(
            frame_exr_with(&layers, c).unwrap(),
            frame_exr_with(&layers.clone(), c).unwrap(),
            "{}",
            c.name()
        );
    }
}

#[test]
fn nan_and_out_of_range_samples_are_written_finite() {
    let mut layers = frame(8, 4, true);
    layers.flame[0] = [f32::NAN, f32::INFINITY, -1e9];
    layers.sparks[1] = [1e6, 0.0, 0.0, f32::NAN];
    layers.depth.as_mut().unwrap()[2] = f32::NAN;
    layers.depth.as_mut().unwrap()[3] = f32::INFINITY;
    let file = Read::of(&frame_exr(&layers).unwrap());
    assert!(file.channels.iter().all(|c| c.2.iter().all(|v| v.is_finite())), "nothing non-finite is written");
    assert_eq!(
        [file.get("flame.R")[0], file.get("flame.G")[0], file.get("flame.B")[0]],
        [0.0, 65504.0, -65504.0]
    );
    assert_eq!(file.get("sparks.R")[1], 65504.0);
    assert_eq!(&file.get("depth.Z")[2..4], &[DEPTH_FAR, DEPTH_FAR]);
}

#[test]
fn bad_layers_are_refused_naming_the_buffer() {
    let mut layers = frame(6, 4, true);
    layers.flame_alpha.as_mut().unwrap().truncate(5);
    match frame_exr(&layers) {
        Err(ExrError::Length { field: "flame_alpha", len: 5, expected: 24 }) => {}
        other => panic!("{other:?}"),
    }
    let mut layers = frame(6, 4, false);
    layers.width = 7;
    let e = frame_exr(&layers).unwrap_err().to_string();
    assert!(e.contains("`flame`") && e.contains("28 pixels"), "{e}");
    assert!(matches!(frame_exr(&Layers::new(0, 0)), Err(ExrError::Empty { .. })));
    let huge = Layers { width: 1 << 31, height: 1, ..Layers::default() };
    assert!(matches!(frame_exr(&huge), Err(ExrError::Empty { .. })), "wider than OpenEXR allows");
    assert!(matches!(read_frame_exr(&[0x76, 0x2f, 0x31, 0x01, 2, 0, 0, 0]), Err(ExrError::Decode(_))));
}

/// Lines the RLE packer cannot shrink (noise) are stored as they are, lines of long runs
/// shrink to a few bytes, and both read back exactly.
#[test]
fn rle_stores_noise_raw_and_runs_short() {
    let (w, h) = (300, 3);
    let mut layers = Layers::new(w, h);
    let mut x = 0x2545_f491_u32;
    for (i, f) in layers.flame.iter_mut().enumerate() {
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            f32::from_bits(0x3f80_0000 | (x >> 9))
        };
        // Row 0 noise, row 1 constant, row 2 a ramp of short runs.
        *f = match i / w {
            0 => [next(), next(), next()],
            1 => [2.5; 3],
            _ => [((i % w) / 3) as f32 * 0.25; 3],
        };
    }
    let rle = frame_exr_with(&layers, ExrCompression::Rle).unwrap();
    let raw = frame_exr_with(&layers, ExrCompression::Uncompressed).unwrap();
    assert!(rle.len() < raw.len() - w * 11, "{} vs {}", rle.len(), raw.len());
    let (a, b) = (Read::of(&rle), Read::of(&raw));
    for ((name, _, x), (_, _, y)) in a.channels.iter().zip(&b.channels) {
        assert!(x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()), "{name}");
    }
    assert_eq!(read_frame_exr(&rle).unwrap().layers, read_frame_exr(&raw).unwrap().layers);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Any layers of any size read back, through every compression, as their values
    /// rounded to half (colour) and as they are (depth), and the beauty as the sum.
    #[test]
    fn any_layers_read_back_as_their_halves(
        w in 1usize..40,
        h in 1usize..20,
        three_d in any::<bool>(),
        seed in any::<u64>(),
        runs in 0usize..4,
    ) {
        let mut layers = Layers::default();
        layers.reset(w, h, three_d);
        let mut s = seed | 1;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            // Values of every kind: zero (runs), small, HDR, subnormal halves.
            match s % 7 {
                0..=2 if runs > 0 => 0.0,
                3 => ((s >> 11) % 4096) as f32 / 256.0,
                4 => ((s >> 11) % 1000) as f32 * 1e-7,
                _ => ((s >> 11) as f32 / (1u64 << 53) as f32) * 12.0,
            }
        };
        for p in &mut layers.flame { *p = [next(), next(), next()]; }
        for p in &mut layers.sparks { *p = [next(), next(), next(), next().min(1.0)]; }
        if let Some(a) = &mut layers.flame_alpha { a.iter_mut().for_each(|v| *v = next().min(1.0)); }
        if let Some(d) = &mut layers.depth { d.iter_mut().for_each(|v| *v = 1.0 + next()); }
        for c in ExrCompression::ALL {
            let back = read_frame_exr(&frame_exr_with(&layers, c).unwrap()).unwrap();
            prop_assert_eq!((back.layers.width, back.layers.height), (w, h));
            for i in 0..layers.len() {
                let (f, s) = (layers.flame[i], layers.sparks[i]);
                prop_assert_eq!(back.layers.flame[i], f.map(half), "{} flame {}", c.name(), i);
                prop_assert_eq!(back.layers.sparks[i], s.map(half), "{} sparks {}", c.name(), i);
                let b = layers.beauty(i);
                prop_assert_eq!(back.beauty[i], b.map(half), "{} beauty {}", c.name(), i);
            }
            prop_assert_eq!(&back.layers.depth, &layers.depth);
            prop_assert_eq!(back.layers.flame_alpha.is_some(), three_d);
        }
    }
}
