//! Hostile scene files: arbitrary bytes, arbitrary TOML over the real keys, mangled
//! built-in scenes, and sizes meant to exhaust memory. The parser and the validator never
//! panic and never allocate by a size they have not checked; `fireflake validate` and
//! `fireflake run` exit 3 naming the field, having written nothing.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use ff_chaos::MAX_ZETA;
use ff_emit::MAX_LIVE;
use ff_grid::MAX_CELLS;
use ff_sim::{Scene, Simulation, Wind};
use fireflake::scene_file;
use fireflake::scenes::BUILTINS;
use fireflake_tests::alloc::CountingAlloc;
use proptest::prelude::*;
use proptest::strategy::ValueTree;

mod common;
use common::TempDir;

// ---------------------------------------------------------------------------------------
// The largest single allocation, to show that no size is allocated before it is checked.

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// Runs `f` and returns its result with the largest single allocation this thread made
/// meanwhile.
fn largest_allocation<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let (t, _, largest) = fireflake_tests::alloc::measure(f);
    (t, largest)
}

// ---------------------------------------------------------------------------------------
// Parsing and validating, as `fireflake` does.

/// What `fireflake validate` does with a file's text: parse, then list every problem
/// (the command's limits included). Returns the problems' fields, or the parse errors'.
fn check_text(text: &str) -> Result<Vec<String>, Vec<String>> {
    let doc = scene_file::parse(text).map_err(|e| e.into_iter().map(|p| p.field).collect::<Vec<_>>())?;
    let located = scene_file::problems(&doc, Some(text));
    let unlocated = scene_file::problems(&doc, None);
    assert_eq!(located.len(), unlocated.len());
    let lines = text.lines().count().max(1);
    for p in &located {
        assert!(!p.field.is_empty() && !p.problem.is_empty(), "{p:?}");
        if let Some((l, c)) = p.at {
            assert!(l >= 1 && l <= lines + 1 && c >= 1, "{p:?} in a text of {lines} lines");
        }
    }
    if located.is_empty() {
        assert_valid_is_within_limits(&doc);
    }
    Ok(located.into_iter().map(|p| p.field).collect())
}

/// A scene without problems keeps every size under the command's limits; on a 16 x 16
/// grid (the rest of it as it is) it builds, with its wind, exactly as `fireflake run`
/// builds it, and a step then fails only by diverging (when the step is cheap enough to
/// take: substeps and solver iterations may be set to millions).
fn assert_valid_is_within_limits(doc: &Scene) {
    let (nx, ny, nz) = (doc.fluid.nx, doc.fluid.ny, doc.fluid.nz.unwrap_or(1));
    let cells = nx.checked_mul(ny).and_then(|c| c.checked_mul(nz));
    assert!(cells.is_some_and(|c| c <= MAX_CELLS), "{nx} x {ny} x {nz}");
    assert!(doc.frames <= Scene::MAX_FRAMES && doc.emission.max_live <= MAX_LIVE);
    assert!(doc.chaos.zeta <= MAX_ZETA);
    assert_eq!(doc.validate(), Ok(()));
    let mut small = doc.clone();
    // 16 cells across, the depth in proportion (a 3D scene's sources keep their place).
    small.fluid.nz = doc.fluid.nz.map(|nz| ((16 * nz).div_ceil(nx)).max(2));
    (small.fluid.nx, small.fluid.ny) = (16, 16);
    assert_eq!(scene_file::problems(&small, None), []);
    if small.dim() == 3 { step_small::<ff_sim::D3>(&small) } else { step_small::<ff_sim::D2>(&small) }
}

/// Builds `small` as `fireflake run` does and takes a step when that is cheap enough.
fn step_small<D: ff_sim::Dim>(small: &Scene) {
    let mut sim = Simulation::<D>::from_scene(small.clone())
        .unwrap_or_else(|e| panic!("a validated scene does not build: {e}"));
    let f = &small.fluid;
    let work = f.max_substeps.saturating_mul(f.max_iterations).saturating_mul(f.sources.len().max(1));
    if work <= 20_000 && small.chaos.zeta <= 64 {
        let _ = sim.step();
    }
}

/// [`check_text`] of any bytes (invalid UTF-8 replaced: the loader itself refuses it, as
/// `arbitrary_bytes_never_panic` checks).
fn check_bytes(bytes: &[u8]) {
    let _ = check_text(&String::from_utf8_lossy(bytes));
}

// ---------------------------------------------------------------------------------------
// Generators.

/// A key a scene file may hold: its table header (empty for the top level, in double
/// brackets for the array of tables `[[fluid.sources]]`), its name and its default value
/// (which gives its type).
#[derive(Debug, Clone)]
struct Key {
    header: String,
    name: String,
    default: toml::Value,
}

/// Every key of a scene file, from the default scene with a wind.
fn real_keys() -> Vec<Key> {
    fn walk(prefix: &str, t: &toml::Table, out: &mut Vec<Key>) {
        let join = |k: &str| if prefix.is_empty() { k.to_owned() } else { format!("{prefix}.{k}") };
        for (k, v) in t {
            match v {
                toml::Value::Table(sub) => walk(&join(k), sub, out),
                toml::Value::Array(items) if !items.is_empty() && items.iter().all(toml::Value::is_table) => {
                    let header = format!("[[{}]]", join(k));
                    for item in items.iter().filter_map(toml::Value::as_table) {
                        for (name, default) in item {
                            if !out.iter().any(|key| key.header == header && &key.name == name) {
                                out.push(Key {
                                    header: header.clone(),
                                    name: name.clone(),
                                    default: default.clone(),
                                });
                            }
                        }
                    }
                }
                _ => out.push(Key { header: prefix.to_owned(), name: k.clone(), default: v.clone() }),
            }
        }
    }
    let doc = Scene { wind: Some(Wind::default()), ..Scene::default() };
    let table = toml::Table::try_from(&doc).unwrap();
    let mut out = Vec::new();
    walk("", &table, &mut out);
    // `version` has a line of its own (see `version_line`).
    out.retain(|k| k.name != "version");
    assert!(out.len() >= 59, "the walk found only {} keys", out.len());
    out
}

/// Keys in the wrong place: a table as a value, a value where a table is, a key the file
/// may not set (`fluid.seed` comes from the scene's seed).
const MISPLACED: [(&str, &str); 5] =
    [("fluid", "sources"), ("", "fluid"), ("fluid", "seed"), ("forces", "drag"), ("", "wind")];

fn float_literal(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{x:?}")
    }
}

/// Integers at the edges of every integer type, beyond what TOML holds, and in TOML's
/// other spellings.
const INTS: [&str; 23] = [
    "0",
    "1",
    "2",
    "-1",
    "7",
    "64",
    "255",
    "256",
    "65535",
    "65536",
    "2147483647",
    "4294967295",
    "4294967296",
    "1000000",
    "1000000000000",
    "9223372036854775807",
    "-9223372036854775808",
    "18446744073709551615",
    "99999999999999999999999",
    "0x7fffffff",
    "0o777",
    "0b1010",
    "1_000_000",
];

/// Floats at the edges: NaN, infinities, beyond `f32` and `f64`, subnormals, the
/// validators' bounds.
const FLOATS: [&str; 22] = [
    "nan",
    "+nan",
    "-nan",
    "inf",
    "+inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e309",
    "5e-324",
    "-0.0",
    "0.0",
    "3.4028235e38",
    "3.5e38",
    "1e-45",
    "1e30",
    "-1e30",
    "0.1",
    "100.0",
    "100.00001",
    "1e6",
    "1.0e+6",
];

/// The spellings of the scene's enums, and a few other strings.
const WORDS: [&str; 10] = [
    "paper",
    "kim2017",
    "circle",
    "rect",
    "semi-lagrangian",
    "mac-cormack",
    "mgpcg",
    "jacobi",
    "",
    "rising-flame",
];

/// A number, as TOML text: an integer or a float (see [`integer`] and [`float`]).
fn number() -> impl Strategy<Value = String> {
    prop_oneof![integer(), float(false)]
}

/// A key for an inline table: a real one or a made-up one.
fn inline_key() -> impl Strategy<Value = String> {
    prop_oneof![
        proptest::sample::select(
            &["shape", "centre", "radius", "size", "x", "velocity", "k_drag", "version"][..]
        )
        .prop_map(String::from),
        "[a-z_]{1,8}",
        "\"[ -~]{0,6}\"",
    ]
}

/// Any TOML value, as text: numbers, strings (the enums' spellings among them), booleans,
/// dates, arrays and inline tables, nested.
fn value() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        4 => number(),
        1 => proptest::sample::select(&WORDS[..]).prop_map(|w| format!("\"{w}\"")),
        1 => any::<String>().prop_map(|s| toml::Value::String(s).to_string()),
        1 => any::<bool>().prop_map(|b| b.to_string()),
        1 => Just("1979-05-27T07:32:00Z".to_owned()),
        1 => Just("07:32:00".to_owned()),
    ];
    leaf.prop_recursive(3, 24, 4, |inner| {
        prop_oneof![
            proptest::collection::vec(inner.clone(), 0..4).prop_map(|v| format!("[{}]", v.join(", "))),
            proptest::collection::vec((inline_key(), inner), 0..4).prop_map(|kv| {
                let body: Vec<String> = kv.into_iter().map(|(k, v)| format!("{k} = {v}")).collect();
                format!("{{ {} }}", body.join(", "))
            }),
        ]
    })
}

/// An integer, as TOML text: any `i64`, small counts, the edges of every integer type
/// and integers TOML cannot hold.
fn integer() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => (0usize..600).prop_map(|n| n.to_string()),
        1 => any::<i64>().prop_map(|i| i.to_string()),
        2 => proptest::sample::select(&INTS[..]).prop_map(String::from),
    ]
}

/// A float, as TOML text: any `f64`, everyday magnitudes and the edges, integers among
/// them; the ones TOML cannot hold (`1e309`, integers beyond `i64`) only when not strict.
fn float(strict: bool) -> BoxedStrategy<String> {
    let edges: Vec<&str> = FLOATS
        .iter()
        .copied()
        .filter(|f| {
            !strict || f.parse::<f64>().is_ok_and(f64::is_finite) || f.contains("nan") || f.contains("inf")
        })
        .collect();
    let ints = if strict { (0usize..600).prop_map(|n| n.to_string()).boxed() } else { integer().boxed() };
    prop_oneof![
        3 => (-2.0f64..10.0).prop_map(float_literal),
        1 => any::<f64>().prop_map(float_literal),
        2 => proptest::sample::select(edges).prop_map(String::from),
        1 => ints,
    ]
    .boxed()
}

/// A value for a key whose default is `default`. Strict: always of the key's type, with
/// integers that fit it, so the validator (not the type check) is what sees it. Otherwise
/// mostly of the key's type, sometimes anything.
fn value_for(default: &toml::Value, strict: bool) -> BoxedStrategy<String> {
    let typed: BoxedStrategy<String> = match default {
        toml::Value::Integer(_) if strict => prop_oneof![
            6 => (0usize..600).prop_map(|n| n.to_string()),
            1 => (0u32..=u32::MAX).prop_map(|n| n.to_string()),
            1 => proptest::sample::select(INTS.iter().copied().filter(|i| i.parse::<u32>().is_ok()).collect::<Vec<_>>())
                .prop_map(String::from),
        ]
        .boxed(),
        toml::Value::Integer(_) => integer().boxed(),
        toml::Value::Float(_) => float(strict),
        toml::Value::Boolean(_) => any::<bool>().prop_map(|b| b.to_string()).boxed(),
        toml::Value::String(own) if strict => Just(format!("\"{own}\"")).boxed(),
        toml::Value::String(own) => prop_oneof![
            3 => Just(format!("\"{own}\"")),
            2 => proptest::sample::select(&WORDS[..]).prop_map(|w| format!("\"{w}\"")),
            1 => any::<String>().prop_map(|s| toml::Value::String(s).to_string()),
        ]
        .boxed(),
        toml::Value::Array(items) => {
            let item = items.first().map_or_else(|| float(strict), |d| value_for(d, strict));
            let n = items.len();
            let lengths = if strict { n..n + 1 } else { 0..4 };
            prop_oneof![
                4 => proptest::collection::vec(item.clone(), n..=n),
                1 => proptest::collection::vec(item, lengths),
            ]
            .prop_map(|v| format!("[{}]", v.join(", ")))
            .boxed()
        }
        toml::Value::Table(_) => region(strict),
        toml::Value::Datetime(_) => value().boxed(),
    };
    if strict { typed } else { prop_oneof![8 => typed, 1 => value()].boxed() }
}

/// A source region: a well-formed circle or rectangle with any numbers, or (unless
/// strict) any value.
fn region(strict: bool) -> BoxedStrategy<String> {
    let circle = (float(strict), float(strict), float(strict))
        .prop_map(|(x, y, r)| format!("{{ shape = \"circle\", centre = [{x}, {y}], radius = {r} }}"));
    let rect = (float(strict), float(strict), float(strict), float(strict))
        .prop_map(|(x, y, w, h)| format!("{{ shape = \"rect\", centre = [{x}, {y}], size = [{w}, {h}] }}"));
    if strict {
        prop_oneof![circle, rect].boxed()
    } else {
        prop_oneof![2 => circle, 2 => rect, 1 => value()].boxed()
    }
}

/// The `version` line: mostly right, sometimes any value, sometimes missing.
fn version_line() -> impl Strategy<Value = String> {
    prop_oneof![8 => Just("version = 1".to_owned()), 1 => value().prop_map(|v| format!("version = {v}")), 1 => Just(String::new())]
}

/// A scene file over the real keys: a random subset of them, each with a random value
/// (see [`value_for`]), zero to three sources, and unless strict a version line that may
/// be wrong and sometimes a stray key.
fn structured(strict: bool) -> impl Strategy<Value = String> {
    let keys = real_keys();
    let top: Vec<Key> = keys.iter().filter(|k| !k.header.starts_with("[[")).cloned().collect();
    let in_source: Vec<Key> = keys.iter().filter(|k| k.header.starts_with("[[")).cloned().collect();
    let line = |keys: Vec<Key>| {
        (0..keys.len()).prop_flat_map(move |i| (Just(keys[i].clone()), value_for(&keys[i].default, strict)))
    };
    let region = if strict {
        region(true).prop_map(Some).boxed()
    } else {
        proptest::option::weighted(0.9, region(false)).boxed()
    };
    let source = (region, proptest::collection::vec(line(in_source), 0..5));
    let stray = prop_oneof![
        ("[a-z_]{1,10}", value()).prop_map(|(k, v)| (String::new(), k, v)),
        (proptest::sample::select(&MISPLACED[..]), value()).prop_map(|((h, k), v)| (
            h.to_owned(),
            k.to_owned(),
            v
        )),
    ];
    let version = if strict { Just("version = 1".to_owned()).boxed() } else { version_line().boxed() };
    (
        version,
        proptest::collection::vec(line(top), 0..24),
        proptest::collection::vec(source, 0..3),
        if strict { Just(None).boxed() } else { proptest::option::weighted(0.2, stray).boxed() },
    )
        .prop_map(|(version, picked, sources, stray)| {
            let mut tables: BTreeMap<String, Vec<String>> = BTreeMap::new();
            let mut seen: Vec<(String, String)> = Vec::new();
            for (key, v) in picked {
                let id = (key.header.clone(), key.name.clone());
                if !seen.contains(&id) {
                    tables.entry(key.header).or_default().push(format!("{} = {v}", key.name));
                    seen.push(id);
                }
            }
            if let Some((header, k, v)) = stray {
                tables.entry(header).or_default().push(format!("{k} = {v}"));
            }
            let mut text = format!("{version}\n");
            for line in tables.remove("").unwrap_or_default() {
                text.push_str(&line);
                text.push('\n');
            }
            for (header, lines) in tables {
                text.push_str(&format!("[{header}]\n{}\n", lines.join("\n")));
            }
            for (region, lines) in sources {
                text.push_str("[[fluid.sources]]\n");
                let mut used = Vec::new();
                if let Some(r) = region {
                    text.push_str(&format!("region = {r}\n"));
                    used.push("region".to_owned());
                }
                for (key, v) in lines {
                    if !used.contains(&key.name) {
                        text.push_str(&format!("{} = {v}\n", key.name));
                        used.push(key.name);
                    }
                }
            }
            text
        })
}

/// A change to a file's bytes.
#[derive(Debug, Clone)]
enum Mutation {
    /// Remove `len` bytes at `at`.
    Delete(usize, usize),
    /// Insert bytes at `at`.
    Insert(usize, Vec<u8>),
    /// Give the `k`-th `key = value` line another value.
    Revalue(usize, String),
    /// Repeat line `k`.
    Duplicate(usize),
    /// Swap two lines.
    Swap(usize, usize),
    /// Cut the file at `at`.
    Truncate(usize),
    /// Replace one byte.
    Byte(usize, u8),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let inserted = prop_oneof![
        proptest::collection::vec(any::<u8>(), 1..8),
        "[\\[\\]{}=\",.#\n ]{1,4}".prop_map(String::into_bytes),
    ];
    prop_oneof![
        1 => (any::<usize>(), 1usize..16).prop_map(|(a, n)| Mutation::Delete(a, n)),
        1 => (any::<usize>(), inserted).prop_map(|(a, b)| Mutation::Insert(a, b)),
        3 => (any::<usize>(), value()).prop_map(|(k, v)| Mutation::Revalue(k, v)),
        1 => any::<usize>().prop_map(Mutation::Duplicate),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::Swap(a, b)),
        1 => any::<usize>().prop_map(Mutation::Truncate),
        1 => (any::<usize>(), any::<u8>()).prop_map(|(a, b)| Mutation::Byte(a, b)),
    ]
}

fn mutate(text: &[u8], mutations: &[Mutation]) -> Vec<u8> {
    let mut bytes = text.to_vec();
    for m in mutations {
        let len = bytes.len().max(1);
        let mut lines: Vec<Vec<u8>> = bytes.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect();
        match m {
            Mutation::Delete(a, n) => {
                let a = a % len;
                let b = (a + n).min(bytes.len());
                bytes.drain(a.min(b)..b);
            }
            Mutation::Insert(a, ins) => {
                let a = a % (bytes.len() + 1);
                bytes.splice(a..a, ins.iter().copied());
            }
            Mutation::Revalue(k, v) => {
                let with_value: Vec<usize> =
                    (0..lines.len()).filter(|&i| lines[i].windows(3).any(|w| w == b" = ")).collect();
                if !with_value.is_empty() {
                    let i = with_value[k % with_value.len()];
                    let at = lines[i].windows(3).position(|w| w == b" = ").unwrap() + 3;
                    lines[i].truncate(at);
                    lines[i].extend_from_slice(v.as_bytes());
                    bytes = lines.join(&b'\n');
                }
            }
            Mutation::Duplicate(k) => {
                let i = k % lines.len();
                let line = lines[i].clone();
                lines.insert(i, line);
                bytes = lines.join(&b'\n');
            }
            Mutation::Swap(a, b) => {
                let n = lines.len();
                lines.swap(a % n, b % n);
                bytes = lines.join(&b'\n');
            }
            Mutation::Truncate(a) => bytes.truncate(a % len),
            Mutation::Byte(a, b) => {
                if !bytes.is_empty() {
                    let i = a % bytes.len();
                    bytes[i] = *b;
                }
            }
        }
    }
    bytes
}

/// The built-in scenes as `fireflake scenes --print` writes them.
fn builtin_texts() -> Vec<String> {
    BUILTINS.iter().map(|b| scene_file::to_toml(&(b.build)())).collect()
}

// ---------------------------------------------------------------------------------------
// The properties.

/// A file of this process's own, for the loader.
fn scratch_file() -> PathBuf {
    std::env::temp_dir().join(format!("fireflake-hostile-{}.toml", std::process::id()))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4096, ..ProptestConfig::default() })]

    /// Any bytes at all, through the file loader (size, UTF-8) and the parser.
    #[test]
    fn arbitrary_bytes_never_panic(
        bytes in prop_oneof![
            proptest::collection::vec(any::<u8>(), 0..512),
            "[\\[\\]{}=\"'.,_ a-z0-9#+\\-\n]{0,256}".prop_map(String::into_bytes),
            "(version = 1\n)?[\\[\\]{}=\"'.,_ a-z0-9#+\\-\n]{0,256}".prop_map(String::into_bytes),
        ]
    ) {
        check_bytes(&bytes);
        let path = scratch_file();
        fs::write(&path, &bytes).unwrap();
        let loaded = scene_file::load(Some(path.to_str().unwrap()));
        let _ = fs::remove_file(&path);
        match loaded {
            Ok(loaded) => {
                let _ = scene_file::problems(&loaded.doc, loaded.text.as_deref());
            }
            Err(e) => prop_assert_eq!(e.kind.exit_code(), 3, "{:?}", e),
        }
    }

    /// Random subsets of the real keys with random values of random types.
    #[test]
    fn arbitrary_toml_over_the_real_keys_never_panics(text in structured(false)) {
        let _ = check_text(&text);
    }

    /// Random subsets of the real keys with random values of the right types: what the
    /// validator (rather than the parser) has to refuse.
    #[test]
    fn well_typed_toml_with_arbitrary_values_never_panics(text in structured(true)) {
        prop_assert!(check_text(&text).is_ok(), "a well-typed file does not parse:\n{}", text);
    }

    /// The built-in scenes' files, mangled.
    #[test]
    fn mangled_built_in_scenes_never_panic(
        scene in 0..BUILTINS.len(),
        mutations in proptest::collection::vec(mutation(), 1..6),
    ) {
        let bytes = mutate(builtin_texts()[scene].as_bytes(), &mutations);
        check_bytes(&bytes);
    }
}

/// The generators reach every part of the parser and the validator: valid scenes,
/// located problems and parse errors; and each built-in scene as printed is valid.
#[test]
fn the_generators_reach_valid_and_invalid_scenes() {
    for text in builtin_texts() {
        assert_eq!(check_text(&text), Ok(vec![]), "{text}");
    }
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    for strict in [false, true] {
        let (mut valid, mut problems, mut errors) = (0, 0, 0);
        let strategy = structured(strict);
        for _ in 0..400 {
            let text = strategy.new_tree(&mut runner).unwrap().current();
            match check_text(&text) {
                Ok(p) if p.is_empty() => valid += 1,
                Ok(_) => problems += 1,
                Err(_) => errors += 1,
            }
        }
        let counts = format!("strict {strict}: valid {valid}, problems {problems}, errors {errors}");
        if strict {
            assert!(errors == 0 && valid > 20 && problems > 100, "{counts}");
        } else {
            assert!(errors > 100 && problems > 20, "{counts}");
        }
    }
}

// ---------------------------------------------------------------------------------------
// Sizes.

/// `(scene text, the field its problem must name)`: sizes that would exhaust memory (or
/// overflow `usize`) if anything were allocated by them before the check.
const HUGE: &[(&str, &str)] = &[
    ("[fluid]\nnx = 1000000\nny = 1000000\n", "fluid.nx"),
    ("[fluid]\nnx = 4294967296\nny = 4294967296\n", "fluid.nx"),
    ("[fluid]\nnx = 9223372036854775807\nny = 3\n", "fluid.nx"),
    ("[fluid]\nnx = 8192\nny = 8192\n", "fluid.nx"),
    ("[fluid]\nnx = 99999999999999999999\n", "fluid.nx"),
    ("[fluid]\nnx = -64\n", "fluid.nx"),
    ("[fluid]\nny = 1e6\n", "fluid.ny"),
    ("[fluid]\nmax_substeps = 9223372036854775807\n", "fluid.max_substeps"),
    ("[emission]\nmax_live = 9223372036854775807\n", "emission.max_live"),
    ("[emission]\nmax_live = 4294967295\n", "emission.max_live"),
    ("[emission]\nmax_live = 5000001\n", "emission.max_live"),
    ("frames = 9223372036854775807\n", "frames"),
    ("frames = 10000000\n", "frames"),
    ("frames = 1000001\n", "frames"),
    ("[chaos]\nzeta = 4294967295\n", "chaos.zeta"),
    ("[forces.vorticity]\nradius_cells = 1e30\n", "forces.vorticity.radius_cells"),
];

/// Through the parser and the validator: one problem, naming the field, located, and no
/// allocation beyond a few kilobytes on the way.
#[test]
fn huge_sizes_are_refused_by_the_validator_before_any_allocation() {
    for &(body, field) in HUGE {
        let text = format!("version = 1\n{body}");
        let (fields, largest) = largest_allocation(|| check_text(&text));
        let fields = fields.unwrap_or_else(|e| e);
        assert_eq!(fields.len(), 1, "{body}: {fields:?}");
        assert!(fields[0].starts_with(field), "{body}: {fields:?}");
        assert!(largest < 64 * 1024, "{body}: an allocation of {largest} bytes");
    }
}

/// Deeply nested arrays and inline tables stop at the parser's recursion limit.
#[test]
fn deep_nesting_is_an_error_not_a_stack_overflow() {
    for n in [1_000, 100_000] {
        for (open, close) in [("[", "]"), ("{ a = ", "}")] {
            let text = format!("version = 1\n[fluid]\nnx = {}{}\n", open.repeat(n), close.repeat(n));
            let e = scene_file::parse(&text).unwrap_err();
            assert_eq!(e[0].field, "fluid.nx", "{e:?}");
        }
    }
}

// ---------------------------------------------------------------------------------------
// Through the command.

/// Runs `fireflake` with at most 4 GiB of address space (on Linux; an attempt to
/// allocate by an unchecked size aborts instead of swapping) and at most 60 seconds.
fn fireflake(args: &[&str], cwd: &Path) -> Output {
    let exe = env!("CARGO_BIN_EXE_fireflake");
    let mut cmd = if cfg!(target_os = "linux") {
        let mut c = Command::new("sh");
        c.arg("-c").arg("ulimit -v 4194304 && exec \"$0\" \"$@\"").arg(exe);
        c
    } else {
        Command::new(exe)
    };
    let mut child = cmd
        .args(args)
        .current_dir(cwd)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary runs");
    let started = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("`fireflake {}` still running after 60 s", args.join(" "));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

#[track_caller]
fn assert_exit_3_naming(o: &Output, needles: &[&str], what: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{what}: stderr:\n{err}");
    assert!(!err.contains("panicked"), "{what}: {err}");
    for n in needles {
        assert!(err.contains(n), "{what}: stderr lacks `{n}`:\n{err}");
    }
}

/// `fireflake validate` and `fireflake run` of each huge scene: exit 3 naming the field,
/// and `run` writes nothing (not even its output folder).
#[test]
fn the_command_refuses_huge_sizes_with_exit_3_naming_the_field() {
    let dir = TempDir::new("sizes");
    for (k, &(body, field)) in HUGE.iter().enumerate() {
        let name = format!("huge{k}.toml");
        fs::write(dir.path().join(&name), format!("version = 1\n{body}")).unwrap();
        let o = fireflake(&["validate", &name], dir.path());
        assert_exit_3_naming(&o, &[field, &name], &format!("validate {body}"));
        let out = format!("out{k}");
        let o = fireflake(&["run", &name, "--out", &out, "--no-render"], dir.path());
        assert_exit_3_naming(&o, &[field], &format!("run {body}"));
        assert!(!dir.path().join(&out).exists(), "{body}: run wrote its output folder");
    }
}

/// The command line's own sizes: `--frames` beyond what a run holds, a `--scale` past the
/// largest frame, and `--size` that stretches a tall scene past the largest grid.
#[test]
fn the_command_refuses_huge_frames_and_sizes_from_flags() {
    let dir = TempDir::new("flags");
    fs::write(dir.path().join("tiny.toml"), "version = 1\n[fluid]\nnx = 16\nny = 16\n").unwrap();
    fs::write(dir.path().join("tall.toml"), "version = 1\n[fluid]\nnx = 2\nny = 8192\n").unwrap();
    let o = fireflake(&["validate", "tall.toml"], dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // `--frames` beyond what a run holds, and a `--scale` that would make frames too large
    // to hold, are usage errors (exit 2) naming the flag.
    let usage: [(&[&str], &str); 3] = [
        (&["run", "tiny.toml", "--frames", "10000000", "--out", "o1"], "--frames"),
        (
            &["run", "tiny.toml", "--frames", "1000001", "--out", "o2", "--export", "particles,fields"],
            "--frames",
        ),
        (&["run", "tiny.toml", "--size", "1024", "--scale", "8", "--out", "o4"], "--scale"),
    ];
    for (args, flag) in usage {
        let o = fireflake(args, dir.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{}: {err}", args.join(" "));
        assert!(err.contains(flag), "{}: {err}", args.join(" "));
        assert!(!dir.path().join(args[args.iter().position(|a| *a == "--out").unwrap() + 1]).exists());
    }
    let o = fireflake(&["run", "tall.toml", "--size", "2048", "--out", "o3"], dir.path());
    assert_exit_3_naming(&o, &["fluid.nx"], "run tall.toml --size 2048");
    assert!(!dir.path().join("o3").exists());
}

/// Files that are not scenes at all: not UTF-8, nested past the parser's limit (exit 3),
/// too large (exit 4, as for every file that cannot be read as a scene: see
/// `bad_paths.rs`).
#[test]
fn the_command_refuses_files_that_are_not_scenes() {
    let dir = TempDir::new("files");
    let big = format!("version = 1\n# {}\n", "x".repeat(17 << 20));
    fs::write(dir.path().join("big.toml"), big).unwrap();
    fs::write(dir.path().join("binary.toml"), b"version = 1\nname = \"\xff\xfe\"\n").unwrap();
    let deep = format!("version = 1\n[fluid]\nnx = {}{}\n", "[".repeat(100_000), "]".repeat(100_000));
    fs::write(dir.path().join("deep.toml"), deep).unwrap();
    for (file, needle) in [("binary.toml", "UTF-8"), ("deep.toml", "fluid.nx")] {
        let o = fireflake(&["validate", file], dir.path());
        assert_exit_3_naming(&o, &[needle], file);
        let o = fireflake(&["run", file, "--out", "o"], dir.path());
        assert_exit_3_naming(&o, &[needle], file);
        assert!(!dir.path().join("o").exists());
    }
    for args in [&["validate", "big.toml"][..], &["run", "big.toml", "--out", "o"]] {
        let o = fireflake(args, dir.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(4), "{args:?}: {err}");
        assert!(err.contains("too large") && err.contains("big.toml"), "{args:?}: {err}");
        assert!(!dir.path().join("o").exists());
    }
}
