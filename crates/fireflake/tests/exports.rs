//! `--export usd,vdb,exr` and `--no-png` through the binary: which files a run writes,
//! and that they are the bytes the `ff-export` library writes for the same simulation (a
//! program using the crates without the command gets the same files).

mod common;

use std::fs;

use common::{TempDir, assert_ok, fireflake, stderr};
use ff_export::{exr, usd, vdb};
use ff_sim::{Scene, Simulation};

const SCENE_TOML: &str = r#"
version = 1
name = "exports"
frames = 6
meters_per_unit = 0.5

[fluid]
nx = 40
ny = 48

[emission]
probability = 0.3

[forces.ember_cooling]
"#;

#[test]
fn the_command_writes_the_bytes_the_library_writes() {
    let t = TempDir::new("exports-lib");
    fs::write(t.join("scene.toml"), SCENE_TOML).unwrap();
    let o = fireflake(
        &["run", "scene.toml", "--export", "usd,vdb,exr", "--no-png", "--out", "run", "--quiet"],
        t.path(),
    );
    assert_ok(&o);
    let run = t.join("run");
    assert!(!run.join("frames/frame_00001.png").exists(), "--no-png writes no PNG");
    let json: serde_json::Value = serde_json::from_slice(&fs::read(run.join("run.json")).unwrap()).unwrap();
    assert_eq!(json["exports"], serde_json::json!(["usd", "vdb", "exr"]));

    // The same scene, stepped by the library.
    let scene: Scene = toml::from_str(SCENE_TOML).unwrap();
    let mut sim = Simulation::new(scene.clone()).unwrap();
    let mut info =
        usd::StageInfo::new(usd::frames_per_second(scene.fluid.dt), 0.5).with_columns_of(sim.sparks());
    info.volume = true;
    assert_eq!(info.columns, ["ember_temperature"]);
    let mut sparks_seen = 0;
    for k in 1..=6 {
        sim.step().unwrap();
        sparks_seen += sim.sparks().len();
        let layer = usd::frame_usda(sim.sparks(), k, &info).unwrap();
        assert_eq!(fs::read_to_string(run.join(usd::frame_path(k))).unwrap(), layer, "frame {k}'s USD layer");
        let f = sim.fluid();
        let bytes = vdb::fields_vdb(f.temperature(), f.velocity(), &vdb::VdbOptions::default());
        assert!(fs::read(run.join(vdb::frame_path(k))).unwrap() == bytes, "frame {k}'s VDB");
        let frame = exr::read_frame_exr(&fs::read(run.join(exr::frame_path(k))).unwrap()).unwrap();
        assert_eq!((frame.layers.width, frame.layers.height), (40, 48), "frame {k}'s EXR");
        assert!(frame.layers.depth.is_none(), "2D frames have no depth layer");
    }
    assert!(sparks_seen > 0, "the scene emits sparks within its six frames");
    info.end_frame = 6;
    assert_eq!(fs::read_to_string(run.join(usd::STAGE_PATH)).unwrap(), usd::stage_usda(&info).unwrap());
    assert_eq!(fs::read_to_string(run.join(usd::MANIFEST_PATH)).unwrap(), usd::manifest_usda(&info).unwrap());
    let stage = fs::read_to_string(run.join(usd::STAGE_PATH)).unwrap();
    assert!(stage.contains("metersPerUnit = 0.5"), "the scene's meters_per_unit: {stage}");
    assert!(stage.contains("timeCodesPerSecond = 10"), "one frame a step of 0.1 s: {stage}");
}

#[test]
fn exr_frames_need_rendering() {
    let t = TempDir::new("exports-exr-no-render");
    let o = fireflake(&["run", "--size", "32", "--frames", "2", "--export", "exr", "--no-render"], t.path());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--export exr") && stderr(&o).contains("--no-render"), "{}", stderr(&o));
    assert!(!t.join("out").exists(), "nothing written");
}

#[test]
fn no_png_with_nothing_else_to_draw_writes_no_frames() {
    let t = TempDir::new("exports-png-only");
    let o = fireflake(
        &["run", "--size", "32", "--frames", "2", "--no-png", "--export", "vdb", "--out", "a"],
        t.path(),
    );
    assert_ok(&o);
    assert!(t.join("a/fields/frame_00002.vdb").is_file());
    assert!(!t.join("a/frames").exists(), "--no-png with nothing else to draw writes no frames folder");
}

#[test]
fn a_3d_run_writes_depth_in_its_exr_and_z_in_its_usd() {
    let t = TempDir::new("exports-3d");
    let o = fireflake(
        &[
            "run",
            "rising-flame-3d",
            "--size",
            "24",
            "--frames",
            "4",
            "--export",
            "usd,exr",
            "--no-png",
            "--out",
            "r",
        ],
        t.path(),
    );
    assert_ok(&o);
    let frame = exr::read_frame_exr(&fs::read(t.join("r").join(exr::frame_path(4))).unwrap()).unwrap();
    let depth = frame.layers.depth.expect("3D frames carry depth.Z");
    assert!(depth.iter().any(|&z| z < exr::DEPTH_FAR), "something is in front of the far plane");
    let stage = fs::read_to_string(t.join("r").join(usd::STAGE_PATH)).unwrap();
    assert!(stage.contains("endTimeCode = 4"), "{stage}");
    assert!(!stage.contains("/Flame"), "no volume prim without --export vdb: {stage}");
}
