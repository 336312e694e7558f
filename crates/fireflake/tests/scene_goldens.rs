//! Every built-in scene, built as the `fireflake` command builds it: the same bits across
//! runs and at 1 and 2 threads, and against a committed golden hash.

use ff_sim::Scene;
use ff_sim::Simulation;
use fireflake::Overrides;
use fireflake::scene_file;
use fireflake::scenes::BUILTINS;

// The workspace tests' hash and pool helpers, so that every golden hash of the project is
// the same function of the state.
use fireflake_tests::{hash_state, in_pool};

/// Steps before the state is hashed: enough for more than 8192 live sparks.
fn steps(name: &str) -> usize {
    match name {
        "torch-in-crosswind" => 40,
        // A 3D flame's candidate cells are fewer per cell of grid: it takes longer to
        // fill with sparks.
        "rising-flame-3d" | "campfire-3d" => 50,
        _ => 30,
    }
}

/// Committed hashes (see `support::hash_state`) after [`steps`] steps of each built-in scene as
/// [`scene`] sets it up. They change only when the numerics change on purpose: rerun with
/// `FF_UPDATE_GOLDEN=1` to see the new values, then commit them.
const GOLDEN: [(&str, u64); 5] = [
    ("rising-flame", 0xf990_c575_8cd4_4ab5),
    ("campfire", 0x3884_bf94_8790_eebf),
    ("torch-in-crosswind", 0x3ea0_9b35_aecb_9c22),
    ("rising-flame-3d", 0xaee3_1a69_591e_6707),
    ("campfire-3d", 0x5956_46ff_247b_03e7),
];

/// Cells across for each scene: the scenes' own flames, sources, winds, methods and
/// seeds at a reduced size that still has at least 32 Ki cells, so that the flame's
/// parallel kernels run on more than one thread.
fn size(name: &str) -> usize {
    match name {
        "campfire" => 224, // 224 x 149
        // Its wind carries the sparks out through the open right face within a couple of
        // seconds: a finer grid (more candidate cells in the small torch) keeps enough
        // of them alive.
        "torch-in-crosswind" => 320,
        // 3D: 48 x 60 x 48 (138 240 cells) and 64 x 64 x 64 (the campfire's low, wide
        // flame needs the finer grid for its sparks).
        "rising-flame-3d" => 48,
        "campfire-3d" => 64,
        _ => 192, // 192 x 192
    }
}

/// The built-in scene `name` at [`size`], with emission opened up (every candidate cell
/// spawns, up to 1500 a step and 40 000 live) so that more than 8192 sparks are alive and
/// every per-spark pass runs in parallel too.
fn scene(name: &str) -> Scene {
    let mut doc = fireflake::scenes::builtin(name).unwrap();
    Overrides { size: Some(size(name)), ..Overrides::default() }.apply(&mut doc);
    doc.emission.probability = 1.0;
    doc.emission.budget_per_step = 1500;
    doc.emission.max_live = 40_000;
    if doc.dim() == 3 {
        // A 3D flame this small has few cells where eq. 9 holds: a lower threshold on the
        // rate of change of energy makes enough of them candidates.
        doc.emission.k_e = 0.1;
        doc.emission.k_t = 1.0;
    }
    let problems = scene_file::problems(&doc, None);
    assert!(problems.is_empty(), "{name}: {problems:?}");
    doc
}

/// Hash and live count after [`steps`] steps of the simulation `fireflake run` builds.
fn run(name: &str) -> (u64, usize) {
    let doc = scene(name);
    if doc.dim() == 3 { run_in::<ff_sim::D3>(name, doc) } else { run_in::<ff_sim::D2>(name, doc) }
}

fn run_in<D: ff_sim::Dim>(name: &str, doc: Scene) -> (u64, usize) {
    let mut sim = Simulation::<D>::from_scene(doc).unwrap();
    for _ in 0..steps(name) {
        sim.step().unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    (hash_state(&sim), sim.sparks().len())
}

/// `0x` and four groups of four hex digits, as the constant is written.
fn hex(h: u64) -> String {
    format!("0x{:04x}_{:04x}_{:04x}_{:04x}", h >> 48, (h >> 32) & 0xffff, (h >> 16) & 0xffff, h & 0xffff)
}

/// The thread-count and run-to-run equalities are checked for every scene first and do
/// not depend on the goldens; the goldens are compared after, all of them, and every new
/// value is printed when any differs.
#[test]
fn built_in_scenes_are_bit_identical_across_runs_and_thread_counts_and_golden() {
    let names: Vec<&str> = BUILTINS.iter().map(|b| b.name).collect();
    assert_eq!(names, GOLDEN.map(|g| g.0), "one golden per built-in scene");
    let mut hashes = Vec::new();
    for name in names {
        let doc = scene(name);
        assert!(
            doc.fluid.shape().unwrap().n_cells() >= 32 * 1024,
            "{name}: too small for the parallel flame"
        );
        let (one, n) = in_pool(1, || run(name));
        let (two, n2) = in_pool(2, || run(name));
        let (again, _) = in_pool(2, || run(name));
        assert!(n > 8192, "{name}: only {n} sparks, the parallel spark passes did not run");
        assert_eq!(n, n2, "{name}: 1 and 2 threads keep different numbers of sparks");
        assert_eq!(one, two, "{name}: 1 and 2 threads differ");
        assert_eq!(two, again, "{name}: two runs differ");
        hashes.push((name, one));
    }
    let update = std::env::var_os("FF_UPDATE_GOLDEN").is_some();
    let changed: Vec<String> = hashes
        .iter()
        .zip(GOLDEN)
        .filter(|((_, h), (_, g))| update || h != g)
        .map(|((name, h), _)| format!("    (\"{name}\", {}),", hex(*h)))
        .collect();
    if update {
        eprintln!("new golden hashes:\n{}", changed.join("\n"));
    } else {
        assert!(changed.is_empty(), "golden hashes changed, new values:\n{}", changed.join("\n"));
    }
}

/// The hash sees the seed (a guard against hashing something that does not change).
#[test]
fn a_different_seed_changes_the_hash() {
    let name = "torch-in-crosswind";
    let hash = |seed: u64| {
        let mut doc = scene(name);
        doc.seed = seed;
        let mut sim = Simulation::new(doc).unwrap();
        for _ in 0..10 {
            sim.step().unwrap();
        }
        hash_state(&sim)
    };
    assert_ne!(hash(3), hash(4));
}
