//! The USD writer: the stage, the manifest and the frame layers as text (structure,
//! metadata, counts, determinism, 2D and 3D, named columns, an empty frame, every float
//! read back). The test that writes run folders for `xtask/interop/check_usd.py`, which
//! reads them with usd-core, is at the end.

use ff_export::points::sparks_csv;
use ff_export::usd::{
    FRAME_TEMPLATE, MANIFEST_PATH, STAGE_PATH, StageInfo, UsdError, frame_path, frame_usda, manifest_usda,
    stage_usda, vdb_path,
};
use ff_forces::{NewSpark, SparkKind, SparkSet};
use ff_grid::{D2, D3, Dim, Vector, Vector3};
use proptest::prelude::*;

/// `n` sparks of distinct, ordinary values (kinds alternating).
fn sparks<D: Dim>(n: usize) -> SparkSet<D> {
    let mut s = SparkSet::new();
    for i in 0..n {
        let f = i as f32;
        s.push(NewSpark {
            id: 10 + i as u64,
            position: D::from_vec3(Vector3::new(0.1 + 0.01 * f, 0.2 + 0.02 * f, 0.3 + 0.03 * f)),
            velocity: D::from_vec3(Vector3::new(-0.5 * f, 1.0 / 3.0, 0.25)),
            radius: 0.004 + 0.0001 * f,
            eta: 1.0 - 0.01 * f,
        });
    }
    let c = s.columns_mut();
    for i in 0..n {
        c.temperature[i] = 0.5 + 0.001 * i as f32;
        c.age[i] = 0.1 * i as f32;
        c.kind[i] = if i % 2 == 1 { SparkKind::Dispersed } else { SparkKind::NearFlame };
    }
    s
}

fn info() -> StageInfo {
    let mut info = StageInfo::new(10.0, 0.01);
    info.end_frame = 12;
    info
}

/// The elements of the time sample of `declaration` (e.g. `"float[] widths"`) at `frame`,
/// split at the top level (a vector `(x, y, z)` is one element).
fn sample(layer: &str, declaration: &str, frame: usize) -> Vec<String> {
    let head = format!("    {declaration}.timeSamples = {{\n        {frame}: [");
    let at = layer.find(&head).unwrap_or_else(|| panic!("no {head:?} in\n{layer}")) + head.len();
    let end = at + layer[at..].find("],\n    }\n").expect("the sample ends");
    let body = &layer[at..end];
    if body.is_empty() {
        return Vec::new();
    }
    let mut out = Vec::new();
    let (mut depth, mut start) = (0, 0);
    for (i, c) in body.char_indices() {
        match c {
            '(' => depth += 1,
            ')' => depth -= 1,
            ',' if depth == 0 => {
                out.push(body[start..i].trim().to_owned());
                start = i + 1;
            }
            _ => {}
        }
    }
    out.push(body[start..].trim().to_owned());
    out
}

/// `(x, y, z)` as three floats.
fn vector(text: &str) -> [f32; 3] {
    let inner = text.strip_prefix('(').and_then(|t| t.strip_suffix(')')).expect("a vector");
    let v: Vec<f32> = inner.split(", ").map(|t| t.parse().expect("a float")).collect();
    [v[0], v[1], v[2]]
}

fn floats(items: &[String]) -> Vec<f32> {
    items.iter().map(|t| t.parse().expect("a float")).collect()
}

#[test]
fn paths_follow_the_template() {
    assert_eq!(STAGE_PATH, "sparks.usda");
    assert_eq!(MANIFEST_PATH, "usd/manifest.usda");
    for k in [1, 42, 99_999, 100_000] {
        assert_eq!(frame_path(k), FRAME_TEMPLATE.replace("#####", &format!("{k:05}")));
    }
    assert_eq!(frame_path(1), "usd/frame.00001.usda");
    assert_eq!(vdb_path(12), "fields/frame_00012.vdb");
}

#[test]
fn the_stage_carries_the_metadata_and_the_template_clips() {
    let mut info = info();
    info.start_frame = 3;
    let stage = stage_usda(&info).unwrap();
    assert!(stage.starts_with("#usda 1.0\n(\n"));
    for line in [
        "    defaultPrim = \"Sparks\"\n",
        "    endTimeCode = 12\n",
        "    framesPerSecond = 10\n",
        "    metersPerUnit = 0.01\n",
        "    startTimeCode = 3\n",
        "    timeCodesPerSecond = 10\n",
        "    upAxis = \"Y\"\n",
        "def Points \"Sparks\" (\n",
        "            asset manifestAssetPath = @./usd/manifest.usda@\n",
        "            string primPath = \"/Sparks\"\n",
        "            string templateAssetPath = \"./usd/frame.#####.usda\"\n",
        "            double templateEndTime = 12\n",
        "            double templateStartTime = 3\n",
        "            double templateStride = 1\n",
        "    int[] primvars:kind (\n        interpolation = \"vertex\"\n    )\n",
        "    float[] widths (\n        interpolation = \"vertex\"\n    )\n",
    ] {
        assert!(stage.contains(line), "{line:?} missing from\n{stage}");
    }
    for name in ["temperature", "eta", "age"] {
        assert!(
            stage.contains(&format!("    float[] primvars:{name} (\n        interpolation = \"vertex\"\n"))
        );
    }
    assert!(!stage.contains("Volume"), "no volume unless asked");
    // No time samples in the top level: its size does not grow with the run.
    assert!(!stage.contains("timeSamples"));
    let mut long = info.clone();
    long.end_frame = 999_999;
    assert_eq!(stage_usda(&long).unwrap().len(), stage.len() + 8);
}

#[test]
fn the_volume_prim_names_both_grids_through_the_clips() {
    let mut info = info();
    info.volume = true;
    let stage = stage_usda(&info).unwrap();
    for line in [
        "def Volume \"Flame\" (\n",
        "            string primPath = \"/Flame\"\n",
        "    custom rel field:density = </Flame/temperature>\n",
        "    custom rel field:temperature = </Flame/temperature>\n",
        "    custom rel field:vel = </Flame/vel>\n",
        "    def OpenVDBAsset \"temperature\"\n    {\n        token fieldDataType = \"float\"\n        token fieldName = \"temperature\"\n    }\n",
        "    def OpenVDBAsset \"vel\"\n    {\n        token fieldDataType = \"float3\"\n        token fieldName = \"vel\"\n        token vectorDataRoleHint = \"Vector\"\n    }\n",
    ] {
        assert!(stage.contains(line), "{line:?} missing from\n{stage}");
    }
    let manifest = manifest_usda(&info).unwrap();
    assert!(
        manifest
            .contains("over \"Flame\"\n{\n    over \"temperature\"\n    {\n        asset filePath\n    }\n")
    );
    assert!(manifest.contains("    over \"vel\"\n    {\n        asset filePath\n    }\n}\n"));
    let frame = frame_usda(&sparks::<D2>(2), 7, &info).unwrap();
    assert_eq!(frame.matches("            7: @../fields/frame_00007.vdb@,\n").count(), 2, "{frame}");
    // A frame layer is a one-frame stage of its own: the volume complete, path included.
    assert!(frame.contains(
        "    def OpenVDBAsset \"vel\"\n    {\n        token fieldDataType = \"float3\"\n        token fieldName = \"vel\"\n        \
         token vectorDataRoleHint = \"Vector\"\n        asset filePath.timeSamples = {\n            7: @../fields/frame_00007.vdb@,\n"
    ));
    assert!(frame.contains("    custom rel field:vel = </Flame/vel>\n"));
}

#[test]
fn the_manifest_declares_every_attribute_a_frame_writes() {
    let mut s = sparks::<D3>(3);
    s.add_column("ember_temperature", 0.5);
    let info = StageInfo { columns: vec!["ember_temperature".into()], ..info() };
    let manifest = manifest_usda(&info).unwrap();
    let frame = frame_usda(&s, 4, &info).unwrap();
    let declared: Vec<&str> =
        manifest.lines().filter(|l| l.starts_with("    ") && l.contains("[] ")).map(str::trim).collect();
    assert_eq!(declared.len(), 10, "{manifest}");
    for d in &declared {
        assert!(frame.contains(&format!("    {d}.timeSamples = {{\n        4: [")), "{d} not in the frame");
    }
    assert_eq!(frame.matches(".timeSamples").count(), declared.len(), "the frame writes only these");
    assert!(manifest.starts_with("#usda 1.0\n"));
    assert!(!manifest.contains("Flame"));
}

#[test]
fn a_frame_holds_every_spark_at_its_own_time_code() {
    let s = sparks::<D3>(5);
    let frame = frame_usda(&s, 9, &info()).unwrap();
    for line in ["    endTimeCode = 9\n", "    startTimeCode = 9\n", "def Points \"Sparks\"\n{\n"] {
        assert!(frame.contains(line), "{line:?}");
    }
    let points = sample(&frame, "point3f[] points", 9);
    let velocities = sample(&frame, "vector3f[] velocities", 9);
    assert_eq!((points.len(), velocities.len()), (5, 5));
    for i in 0..5 {
        assert_eq!(vector(&points[i]), s.positions()[i].to_array());
        assert_eq!(vector(&velocities[i]), s.velocities()[i].to_array());
    }
    let ids: Vec<i64> = sample(&frame, "int64[] ids", 9).iter().map(|t| t.parse().unwrap()).collect();
    assert_eq!(ids, [10, 11, 12, 13, 14]);
    let widths = floats(&sample(&frame, "float[] widths", 9));
    assert_eq!(widths, s.radii().iter().map(|r| 2.0 * r).collect::<Vec<_>>());
    assert_eq!(floats(&sample(&frame, "float[] primvars:temperature", 9)), s.temperatures());
    assert_eq!(floats(&sample(&frame, "float[] primvars:eta", 9)), s.etas());
    assert_eq!(floats(&sample(&frame, "float[] primvars:age", 9)), s.ages());
    assert_eq!(sample(&frame, "int[] primvars:kind", 9), ["0", "1", "0", "1", "0"]);
    assert!(frame.contains("    float[] primvars:age (\n        interpolation = \"vertex\"\n    )\n"));
    // The extent holds every sphere, and touches the outermost.
    let extent = sample(&frame, "float3[] extent", 9);
    let (lo, hi) = (vector(&extent[0]), vector(&extent[1]));
    for (p, r) in s.positions().iter().zip(s.radii()) {
        for k in 0..3 {
            assert!(lo[k] <= p[k] - r && p[k] + r <= hi[k]);
        }
    }
    assert_eq!(lo[0], s.positions()[0].x - s.radii()[0]);
    assert_eq!(hi[1], s.positions()[4].y + s.radii()[4]);
}

#[test]
fn two_d_sparks_lie_in_the_plane_z_0() {
    let s = sparks::<D2>(3);
    let frame = frame_usda(&s, 1, &info()).unwrap();
    let points = sample(&frame, "point3f[] points", 1);
    let velocities = sample(&frame, "vector3f[] velocities", 1);
    for i in 0..3 {
        let (p, v) = (s.positions()[i], s.velocities()[i]);
        assert_eq!(vector(&points[i]), [p.x, p.y, 0.0]);
        assert_eq!(vector(&velocities[i]), [v.x, v.y, 0.0]);
        assert!(points[i].ends_with(", 0)"));
    }
    // The extent's depth is the largest sphere's.
    let extent = sample(&frame, "float3[] extent", 1);
    let r = s.radii()[2];
    assert_eq!((vector(&extent[0])[2], vector(&extent[1])[2]), (-r, r));
}

#[test]
fn an_empty_frame_writes_empty_arrays() {
    let empty: SparkSet<D3> = SparkSet::new();
    let frame = frame_usda(&empty, 3, &info()).unwrap();
    for d in
        ["point3f[] points", "vector3f[] velocities", "int64[] ids", "float[] widths", "int[] primvars:kind"]
    {
        assert!(sample(&frame, d, 3).is_empty(), "{d}");
    }
    assert!(frame.contains("    float[] primvars:temperature.timeSamples = {\n        3: [],\n    }\n"));
    // USD's own empty box (what UsdGeomPoints computes for no points).
    let extent = sample(&frame, "float3[] extent", 3);
    assert_eq!(vector(&extent[0]), [f32::MAX; 3]);
    assert_eq!(vector(&extent[1]), [-f32::MAX; 3]);
    assert!(extent[0].contains("3.4028235e38"), "exponent form, not a 39-digit integer literal");
}

#[test]
fn named_columns_become_float_primvars() {
    let mut s = sparks::<D2>(2);
    s.add_column("ember_temperature", 0.0);
    s.column_mut("ember_temperature").unwrap().copy_from_slice(&[0.25, f32::NAN]);
    s.add_column("charge", 1.5);
    let info = StageInfo { columns: vec!["ember_temperature".into(), "charge".into()], ..info() };
    assert_eq!(StageInfo::new(10.0, 0.01).with_columns_of(&s).columns, info.columns);
    let frame = frame_usda(&s, 2, &info).unwrap();
    assert_eq!(sample(&frame, "float[] primvars:ember_temperature", 2), ["0.25", "nan"]);
    assert_eq!(sample(&frame, "float[] primvars:charge", 2), ["1.5", "1.5"]);
    // In the declared order, after the built-in primvars, in every layer.
    let at = |t: &str, name: &str| t.find(&format!("primvars:{name} (")).unwrap();
    for text in
        [frame.as_str(), &stage_usda(&info).unwrap(), &manifest_usda(&info).unwrap().replace('\n', " (\n")]
    {
        assert!(
            at(text, "kind") < at(text, "ember_temperature")
                && at(text, "ember_temperature") < at(text, "charge")
        );
    }

    let only_one = StageInfo { columns: vec!["ember_temperature".into()], ..info.clone() };
    assert_eq!(frame_usda(&s, 2, &only_one), Err(UsdError::UndeclaredColumn("charge".into())));
    let one_more =
        StageInfo { columns: vec!["ember_temperature".into(), "charge".into(), "spin".into()], ..info };
    let e = frame_usda(&s, 2, &one_more).unwrap_err();
    assert_eq!(e, UsdError::MissingColumn("spin".into()));
    assert!(e.to_string().contains("\"spin\""), "{e}");
}

#[test]
fn bad_stage_info_is_refused_with_the_field_named() {
    let s = sparks::<D2>(1);
    let cases: Vec<(StageInfo, &str)> = vec![
        (StageInfo { frames_per_second: 0.0, ..info() }, "frames_per_second"),
        (StageInfo { frames_per_second: f64::NAN, ..info() }, "frames_per_second"),
        (StageInfo { meters_per_unit: -1.0, ..info() }, "meters_per_unit"),
        (StageInfo { meters_per_unit: f64::INFINITY, ..info() }, "meters_per_unit"),
        (StageInfo { start_frame: 5, end_frame: 4, ..info() }, "end_frame"),
        (StageInfo { columns: vec!["two words".into()], ..info() }, "\"two words\""),
        (StageInfo { columns: vec!["9lives".into()], ..info() }, "\"9lives\""),
        (StageInfo { columns: vec!["a:".into()], ..info() }, "\"a:\""),
        (StageInfo { columns: vec!["eta".into()], ..info() }, "built-in"),
        (StageInfo { columns: vec!["x".into(), "x".into()], ..info() }, "twice"),
    ];
    for (bad, needle) in cases {
        let e = stage_usda(&bad).unwrap_err().to_string();
        assert!(e.contains(needle), "{e:?} lacks {needle:?}");
        assert_eq!(manifest_usda(&bad).unwrap_err().to_string(), e);
        assert!(frame_usda(&s, 1, &bad).is_err());
    }
    let namespaced = StageInfo { columns: vec!["ember:glow_2".into()], ..info() };
    assert!(namespaced.validate().is_ok());
    // Extreme but valid scales: exponent form, never a long integer literal.
    let far = stage_usda(&StageInfo { meters_per_unit: 1e30, frames_per_second: 2.5e-9, ..info() }).unwrap();
    assert!(
        far.contains("    metersPerUnit = 1e30\n") && far.contains("    timeCodesPerSecond = 2.5e-9\n"),
        "{far}"
    );
}

#[test]
fn the_same_sparks_give_the_same_bytes() {
    let mut a = sparks::<D3>(40);
    a.add_column("ember_temperature", 0.3);
    let info = StageInfo::new(25.0, 1.0).with_columns_of(&a);
    let b = a.clone();
    let first = frame_usda(&a, 17, &info).unwrap();
    assert_eq!(first, frame_usda(&b, 17, &info).unwrap());
    assert_eq!(first, frame_usda(&a, 17, &info).unwrap());
    assert_eq!(stage_usda(&info).unwrap(), stage_usda(&info.clone()).unwrap());
    assert!(first.is_ascii());
    // A different frame differs only in its time code.
    let other = frame_usda(&a, 18, &info).unwrap();
    assert_ne!(other, first);
    assert_eq!(
        other.replace("        18: [", "        17: [").replace("TimeCode = 18\n", "TimeCode = 17\n"),
        first
    );
}

/// Large ids are clamped to the `int64` range rather than wrapping.
#[test]
fn ids_beyond_i64_are_clamped() {
    let mut s: SparkSet<D2> = SparkSet::new();
    for id in [0, i64::MAX as u64, u64::MAX] {
        s.push(NewSpark { id, position: Vector::ZERO, velocity: Vector::ZERO, radius: 0.001, eta: 1.0 });
    }
    let frame = frame_usda(&s, 1, &info()).unwrap();
    assert_eq!(sample(&frame, "int64[] ids", 1), ["0", "9223372036854775807", "9223372036854775807"]);
}

proptest! {
    /// Any float, NaN, the infinities, subnormals and -0 included, is written as text that
    /// reads back as the same `f32`, both straight and through an `f64` (as usd-core
    /// reads a `float`).
    #[test]
    fn every_float_reads_back(bits in proptest::collection::vec(any::<u32>(), 1..40)) {
        let x: Vec<f32> = bits.iter().map(|&b| f32::from_bits(b)).collect();
        let n = x.len();
        let mut s: SparkSet<D3> = SparkSet::new();
        for i in 0..n {
            let at = |k: usize| x[(i + k) % n];
            s.push(NewSpark {
                id: i as u64,
                position: Vector3::new(at(0), at(1), at(2)),
                velocity: Vector3::new(at(3), at(4), at(5)),
                radius: at(6),
                eta: at(7),
            });
        }
        s.add_column("c", 0.0);
        s.column_mut("c").unwrap().copy_from_slice(&x);
        let frame = frame_usda(&s, 1, &StageInfo::new(10.0, 1.0).with_columns_of(&s)).unwrap();
        let same = |t: &str, want: f32| {
            let direct: f32 = t.parse().unwrap();
            let via: f64 = t.parse().unwrap();
            if want.is_nan() {
                t == "nan"
            } else {
                direct.to_bits() == want.to_bits() && (via as f32).to_bits() == want.to_bits()
            }
        };
        let c = sample(&frame, "float[] primvars:c", 1);
        let eta = sample(&frame, "float[] primvars:eta", 1);
        let points = sample(&frame, "point3f[] points", 1);
        for i in 0..n {
            prop_assert!(same(&c[i], x[i]), "{:#010x} written {}", bits[i], c[i]);
            prop_assert!(same(&eta[i], s.etas()[i]));
            let inner = points[i].trim_matches(['(', ')']);
            for (t, want) in inner.split(", ").zip(s.positions()[i].to_array()) {
                prop_assert!(same(t, want), "{t} vs {want}");
            }
        }
    }
}

/// Writes `sparks` as frame `frame` of the run folder `dir`, as a run does.
fn write_frame<D: Dim>(dir: &std::path::Path, sparks: &SparkSet<D>, frame: usize, info: &mut StageInfo) {
    let put = |rel: &str, text: &str| {
        let path = dir.join(rel);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, text).unwrap();
    };
    put(&frame_path(frame), &frame_usda(sparks, frame, info).unwrap());
    put(&format!("particles/frame_{frame:05}.csv"), &sparks_csv(sparks));
    if info.volume {
        // Empty stand-ins: the check resolves the paths, it does not read the volumes.
        put(&vdb_path(frame), "");
    }
    info.end_frame = frame;
    put(STAGE_PATH, &stage_usda(info).unwrap());
}

/// Run folders of awkward frames for `xtask/interop/check_usd.py`, in
/// `target/tmp/usd-interop-2d` and `-3d`: frame 1 empty, the counts varying (a spark
/// leaves, two arrive), floats of every kind (NaN, infinities, -0, subnormals, the
/// largest, `7.038531e-26`'s float, whose shortest text a double reader misreads), a
/// named column, both kinds, and a volume prim. The Rust side checks the layout.
#[test]
fn writes_run_folders_for_the_usd_core_check() {
    fn run<D: Dim>(name: &str) {
        let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
        let _ = std::fs::remove_dir_all(&dir);
        let awkward = [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            -0.0,
            f32::from_bits(1),
            f32::MIN_POSITIVE,
            f32::MAX,
            f32::from_bits(0x15ae_43fd),
            1.0e-7,
            9.999_999e-8,
            1.0e15,
            123_456_790.0,
            1.0 / 3.0,
        ];
        let mut s: SparkSet<D> = sparks(6);
        s.add_column("ember_temperature", f32::NAN);
        let mut info = StageInfo::new(10.0, 0.25).with_columns_of(&s);
        info.volume = true;
        std::fs::create_dir_all(dir.join("usd")).unwrap();
        std::fs::write(dir.join(MANIFEST_PATH), manifest_usda(&info).unwrap()).unwrap();
        write_frame(&dir, &empty_like(&s), 1, &mut info);
        for frame in 2..=6 {
            let mut keep = vec![true; s.len()];
            keep[frame % s.len()] = false;
            s.retain_mask(&keep);
            for k in 0..2 {
                let id = 100 * frame as u64 + k;
                let a = |j: usize| awkward[(frame * 3 + k as usize + j) % awkward.len()];
                s.push(NewSpark {
                    id,
                    position: D::from_vec3(Vector3::new(a(0), 0.5, a(1))),
                    velocity: D::from_vec3(Vector3::new(a(2), a(3), a(4))),
                    radius: 0.003,
                    eta: a(5),
                });
            }
            let c = s.columns_mut();
            let n = c.age.len();
            c.age[n - 1] = awkward[frame % awkward.len()];
            c.temperature[n - 2] = awkward[(frame + 7) % awkward.len()];
            let ember = s.column_mut("ember_temperature").unwrap();
            ember[0] = awkward[(frame + 1) % awkward.len()];
            write_frame(&dir, &s, frame, &mut info);
        }
        let stage = std::fs::read_to_string(dir.join(STAGE_PATH)).unwrap();
        assert!(stage.contains("    endTimeCode = 6\n"));
        for frame in 1..=6 {
            assert!(dir.join(frame_path(frame)).is_file());
            assert!(dir.join(format!("particles/frame_{frame:05}.csv")).is_file());
        }
        println!("wrote {}", dir.display());
    }
    run::<D2>("usd-interop-2d");
    run::<D3>("usd-interop-3d");
}

/// An empty set with the named columns of `like`.
fn empty_like<D: Dim>(like: &SparkSet<D>) -> SparkSet<D> {
    let mut s = SparkSet::new();
    for name in like.column_names() {
        s.add_column(name, like.column_initial(name).unwrap_or(0.0));
    }
    s
}
