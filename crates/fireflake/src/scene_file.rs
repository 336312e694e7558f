//! Scene files: TOML with a required `version`, unknown keys rejected, every missing key
//! taking the paper's value; errors located by file, line and column.

use std::ops::Range;
use std::path::{Path, PathBuf};

use ff_chaos::ChaosConfig;
use ff_emit::EmitterConfig;
use ff_fluid::FluidConfig;
use ff_sim::{ForceParams, Method, SCENE_VERSION, Scene, SparkParams};
use serde::{Deserialize, Serialize};
use toml::de::{DeTable, DeValue};

use crate::error::{CliError, CliResult};
use crate::scenes;
use crate::wind::Wind;

/// Most grid cells a run accepts: 2048 x 2048. Larger grids are refused by validation,
/// before anything is allocated.
pub const MAX_RUN_CELLS: usize = 2048 * 2048;
/// Most cells along one axis a run accepts.
pub const MAX_RUN_AXIS: usize = 8192;
/// Most live sparks a scene may allow (`emission.max_live`).
pub const MAX_RUN_SPARKS: usize = 5_000_000;
/// Most uniform draws per chaos sample (`chaos.zeta`): the solver's own bound, which the
/// scene's validation applies.
pub use ff_chaos::MAX_ZETA;
/// Most frames a run writes (`frames`, or `--frames`). A run lists the files it will
/// write before it starts and keeps every frame's statistics for `run.json`, some 2 KB
/// a frame in all: a million frames is about 2 GB, and more is refused before anything
/// is allocated.
pub const MAX_RUN_FRAMES: usize = 1_000_000;
/// Most bytes a scene file may hold: 1 MiB (a scene is a few kilobytes of TOML). A
/// larger file is refused (exit 4) without being read, and the file is read through a
/// bound of this many bytes, so one that grows while it is read is refused as well and
/// memory stays bounded. Paths that are not regular files (FIFOs, devices, sockets) are
/// refused before they are opened.
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// A scene file: every setting of [`Scene`] plus the command's own `[wind]` table.
///
/// The top-level keys are those of [`Scene`] (one `version`, `name`, `method`, `seed`,
/// `frames` and the tables `fluid`, `sparks`, `emission`, `forces`, `chaos`) and the
/// optional `[wind]`. Unknown keys are errors at every level; a missing key takes the
/// paper's value, except `version`, which every file must state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneDoc {
    /// Format version; required in a file, must be [`SCENE_VERSION`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub version: Option<u32>,
    /// See [`Scene::name`].
    pub name: String,
    /// See [`Scene::method`].
    pub method: Method,
    /// See [`Scene::seed`].
    pub seed: u64,
    /// See [`Scene::frames`].
    pub frames: usize,
    /// See [`Scene::fluid`].
    pub fluid: FluidConfig,
    /// See [`Scene::sparks`].
    pub sparks: SparkParams,
    /// See [`Scene::emission`].
    pub emission: EmitterConfig,
    /// See [`Scene::forces`].
    pub forces: ForceParams,
    /// See [`Scene::chaos`].
    pub chaos: ChaosConfig,
    /// A steady cross-wind on the sparks (absent: no wind).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wind: Option<Wind>,
}

impl Default for SceneDoc {
    fn default() -> Self {
        let mut doc = Self::from_scene(Scene::default(), None);
        doc.version = None;
        doc
    }
}

impl SceneDoc {
    /// The document of `scene` (with `version` set) and an optional wind.
    #[must_use]
    pub fn from_scene(scene: Scene, wind: Option<Wind>) -> Self {
        let Scene { version, name, method, seed, frames, fluid, sparks, emission, forces, chaos } = scene;
        Self {
            version: Some(version),
            name,
            method,
            seed,
            frames,
            fluid,
            sparks,
            emission,
            forces,
            chaos,
            wind,
        }
    }

    /// The simulation's scene (the `[wind]` table is the command's, not the scene's).
    #[must_use]
    pub fn scene(&self) -> Scene {
        Scene {
            version: self.version.unwrap_or(SCENE_VERSION),
            name: self.name.clone(),
            method: self.method,
            seed: self.seed,
            frames: self.frames,
            fluid: self.fluid.clone(),
            sparks: self.sparks,
            emission: self.emission,
            forces: self.forces,
            chaos: self.chaos,
        }
    }

    /// The scene as a TOML document that parses back to `self`, with a short header.
    #[must_use]
    pub fn to_toml(&self) -> String {
        let mut doc = self.clone();
        doc.version = Some(doc.version.unwrap_or(SCENE_VERSION));
        let body = toml::to_string(&doc).unwrap_or_else(|e| format!("# could not print the scene: {e}\n"));
        format!(
            "# fireflake scene `{}`. Every key except `version` is optional: a missing key\n\
             # takes the paper's value. docs/scenes.md describes every key.\n{body}",
            self.name
        )
    }
}

/// Where a scene came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SceneSource {
    /// A file on disk.
    File(PathBuf),
    /// A built-in scene, by name.
    Builtin(&'static str),
    /// The scene of a checkpoint; the text is where that run's scene came from.
    Checkpoint(String),
}

impl std::fmt::Display for SceneSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SceneSource::File(p) => write!(f, "{}", p.display()),
            SceneSource::Builtin(n) => write!(f, "built-in scene `{n}`"),
            SceneSource::Checkpoint(s) => f.write_str(s),
        }
    }
}

/// A scene read from a file or the built-ins, not yet validated.
#[derive(Debug, Clone)]
pub struct LoadedScene {
    /// The settings.
    pub doc: SceneDoc,
    /// Where they came from.
    pub source: SceneSource,
    /// The file's text (for locating validation problems), if it came from a file.
    pub text: Option<String>,
}

/// One problem of a scene: where (line and column, when known), which field, what.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Located {
    /// 1-based line and column in the file.
    pub at: Option<(usize, usize)>,
    /// Dotted field path, e.g. `fluid.dt` or `fluid.sources[0].region.radius`.
    pub field: String,
    /// What is wrong.
    pub problem: String,
}

impl Located {
    /// `FILE:LINE:COL: FIELD: PROBLEM` (the location only when known).
    #[must_use]
    pub fn render(&self, file: &str) -> String {
        match self.at {
            Some((l, c)) => format!("{file}:{l}:{c}: {}: {}", self.field, self.problem),
            None => format!("{file}: {}: {}", self.field, self.problem),
        }
    }
}

/// Reads the scene named by `arg`: a TOML file, or a built-in scene's name; `None` is
/// the built-in `rising-flame`.
pub fn load(arg: Option<&str>) -> CliResult<LoadedScene> {
    let Some(arg) = arg else {
        return Ok(builtin_scene("rising-flame").expect("rising-flame is built in"));
    };
    let path = Path::new(arg);
    if !path.exists() {
        if let Some(s) = builtin_scene(arg) {
            return Ok(s);
        }
        let names = scenes::BUILTINS.iter().map(|b| b.name).collect::<Vec<_>>().join(", ");
        return Err(CliError::io(format!(
            "scene file `{arg}` not found (and `{arg}` is not a built-in scene: {names})"
        )));
    }
    let bytes = read_scene_file(arg, path)?;
    let text = String::from_utf8(bytes).map_err(|e| {
        CliError::scene(format!(
            "{arg}: not UTF-8 text (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        ))
    })?;
    let doc = parse(&text).map_err(|problems| scene_error(arg, &problems))?;
    Ok(LoadedScene { doc, source: SceneSource::File(path.to_owned()), text: Some(text) })
}

/// Reads a scene file's bytes: a regular file (a symlink to one is followed) of at most
/// [`MAX_FILE_BYTES`]; anything else is exit 4, naming the path and what it is. The type
/// and size are checked before the file is opened (opening a FIFO with no writer would
/// block), checked again on the opened file, and the read itself stops one byte past the
/// limit.
fn read_scene_file(arg: &str, path: &Path) -> CliResult<Vec<u8>> {
    use std::io::Read;
    let not_a_file = |kind: std::fs::FileType| {
        CliError::io(format!(
            "scene file `{arg}` is {}, not a regular file; a scene is a TOML file",
            file_kind(kind)
        ))
    };
    let too_large = |size: String| {
        CliError::io(format!(
            "scene file `{arg}` is too large: {size}; a scene file holds at most {MAX_FILE_BYTES} bytes (1 MiB)"
        ))
    };
    let meta = std::fs::metadata(path).map_err(|e| CliError::io_at("cannot read scene file", path, &e))?;
    if !meta.file_type().is_file() {
        return Err(not_a_file(meta.file_type()));
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(too_large(format!("{} bytes", meta.len())));
    }
    let mut options = std::fs::OpenOptions::new();
    options.read(true);
    // A second guard, should the path be swapped for a FIFO after the check: opening it
    // without blocking (O_NONBLOCK; it has no effect on a regular file).
    #[cfg(any(target_os = "linux", target_os = "android"))]
    std::os::unix::fs::OpenOptionsExt::custom_flags(&mut options, 0o4000);
    let file = options.open(path).map_err(|e| CliError::io_at("cannot read scene file", path, &e))?;
    let meta = file.metadata().map_err(|e| CliError::io_at("cannot read scene file", path, &e))?;
    if !meta.file_type().is_file() {
        return Err(not_a_file(meta.file_type()));
    }
    let cap = meta.len().min(MAX_FILE_BYTES) as usize + 1;
    let mut bytes = Vec::with_capacity(cap);
    file.take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| CliError::io_at("cannot read scene file", path, &e))?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(too_large(format!("more than {MAX_FILE_BYTES} bytes")));
    }
    Ok(bytes)
}

/// What a path that is not a regular file is, for the error naming it.
fn file_kind(kind: std::fs::FileType) -> &'static str {
    if kind.is_dir() {
        return "a folder";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if kind.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if kind.is_socket() {
            return "a socket";
        }
        if kind.is_char_device() {
            return "a character device";
        }
        if kind.is_block_device() {
            return "a block device";
        }
    }
    "a special file"
}

fn builtin_scene(name: &str) -> Option<LoadedScene> {
    let b = scenes::BUILTINS.iter().find(|b| b.name == name)?;
    Some(LoadedScene { doc: (b.build)(), source: SceneSource::Builtin(b.name), text: None })
}

/// The error of a scene with `problems` (exit 3): one line per problem.
#[must_use]
pub fn scene_error(file: &str, problems: &[Located]) -> CliError {
    let n = problems.len();
    let head = if n == 1 {
        format!("invalid scene `{file}`:")
    } else {
        format!("invalid scene `{file}` ({n} problems):")
    };
    let lines: Vec<String> = problems.iter().map(|p| format!("  {}", p.render(file))).collect();
    CliError::scene(format!("{head}\n{}", lines.join("\n")))
}

/// Parses a scene file's text. Errors are the syntax or type error, located.
pub fn parse(text: &str) -> Result<SceneDoc, Vec<Located>> {
    let table = match DeTable::parse(text) {
        Ok(t) => t,
        Err(e) => {
            let span = e.span().unwrap_or(0..0);
            let at = line_col(text, span.start);
            let field = key_at_line(text, at.0).unwrap_or_else(|| "(syntax)".into());
            return Err(vec![Located { at: Some(at), field, problem: clean_message(e.message()) }]);
        }
    };
    if table.get_ref().get("version").is_none() {
        return Err(vec![Located {
            at: Some((1, 1)),
            field: "version".into(),
            problem: format!("missing; a scene file must start with `version = {SCENE_VERSION}`"),
        }]);
    }
    toml::from_str::<SceneDoc>(text).map_err(|e| {
        let span = e.span().unwrap_or(0..0);
        let field = path_at(table.get_ref(), &span).unwrap_or_else(|| "(document)".into());
        vec![Located { at: Some(line_col(text, span.start)), field, problem: clean_message(e.message()) }]
    })
}

fn clean_message(m: &str) -> String {
    m.trim().replace('\n', " ")
}

/// Every problem of a scene: the simulation's validation plus this command's limits,
/// each located in `text` when it is given.
#[must_use]
pub fn problems(doc: &SceneDoc, text: Option<&str>) -> Vec<Located> {
    let mut out: Vec<(String, String)> =
        doc.scene().problems().into_iter().map(|p| (p.field, p.problem)).collect();
    let (nx, ny) = (doc.fluid.nx, doc.fluid.ny);
    let cells = nx.checked_mul(ny);
    let grid_ok = ff_grid::GridShape::new(nx, ny).is_ok();
    if grid_ok && (nx > MAX_RUN_AXIS || ny > MAX_RUN_AXIS || cells.is_none_or(|c| c > MAX_RUN_CELLS)) {
        out.push((
            "fluid.nx, fluid.ny".into(),
            format!(
                "a {nx} x {ny} grid is larger than this command runs (at most {MAX_RUN_CELLS} cells, \
                 e.g. 2048 x 2048, and {MAX_RUN_AXIS} per axis)"
            ),
        ));
    }
    // Where the simulation's own (larger) bound already names a field, one problem is
    // enough.
    if doc.emission.max_live > MAX_RUN_SPARKS && !out.iter().any(|(f, _)| f == "emission.max_live") {
        out.push((
            "emission.max_live".into(),
            format!("must be at most {MAX_RUN_SPARKS}, got {}", doc.emission.max_live),
        ));
    }
    if doc.frames > MAX_RUN_FRAMES && !out.iter().any(|(f, _)| f == "frames") {
        out.push((
            "frames".into(),
            format!("must be at most {MAX_RUN_FRAMES} for a run, got {}", doc.frames),
        ));
    }
    if let Some(w) = &doc.wind {
        out.extend(w.problems().into_iter().map(|(f, p)| (format!("wind.{f}"), p)));
    }
    let table = text.and_then(|t| DeTable::parse(t).ok());
    let mut located: Vec<Located> = out
        .into_iter()
        .map(|(field, problem)| {
            let at = table.as_ref().and_then(|t| {
                let first = field.split(',').next().unwrap_or(&field).trim();
                span_of(t.get_ref(), first).map(|s| line_col(text.unwrap_or_default(), s.start))
            });
            Located { at, field, problem }
        })
        .collect();
    // In file order; problems of keys the file does not set (defaults) last.
    located.sort_by_key(|p| p.at.unwrap_or((usize::MAX, 0)));
    located
}

/// 1-based line and column (in characters) of byte `offset` in `text`.
#[must_use]
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let mut offset = offset;
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let start = before.rfind('\n').map_or(0, |k| k + 1);
    (line, before[start..].chars().count() + 1)
}

/// The dotted key of line `line` of a file that does not parse: the key before `=` on
/// that line, under the last `[table]` header above it.
fn key_at_line(text: &str, line: usize) -> Option<String> {
    let mut header = String::new();
    for (k, l) in text.lines().enumerate() {
        let l = l.trim();
        if k + 1 == line {
            let key = l.split('=').next()?.trim();
            if l.contains('=') && !key.is_empty() && !key.starts_with('[') {
                return Some(if header.is_empty() { key.to_owned() } else { format!("{header}.{key}") });
            }
            if l.starts_with('[') {
                return Some(l.trim_matches(|c| c == '[' || c == ']').trim().to_owned());
            }
            return None;
        }
        if l.starts_with('[') {
            header = l.trim_matches(|c| c == '[' || c == ']').trim().to_owned();
        }
    }
    None
}

/// The dotted path of the smallest key or value whose span holds the start of `span`.
fn path_at(table: &DeTable<'_>, span: &Range<usize>) -> Option<String> {
    let mut best: Option<(String, usize)> = None;
    walk_table(table, "", span.start, &mut best);
    best.map(|b| b.0)
}

fn consider(s: Range<usize>, path: &str, off: usize, best: &mut Option<(String, usize)>) {
    let holds = s.contains(&off) || (s.is_empty() && s.start == off);
    if holds && best.as_ref().is_none_or(|b| s.len() < b.1) {
        *best = Some((path.to_owned(), s.len()));
    }
}

fn walk_table(table: &DeTable<'_>, prefix: &str, off: usize, best: &mut Option<(String, usize)>) {
    for (k, v) in table.iter() {
        let path =
            if prefix.is_empty() { k.get_ref().to_string() } else { format!("{prefix}.{}", k.get_ref()) };
        consider(k.span(), &path, off, best);
        consider(v.span(), &path, off, best);
        walk_value(v.get_ref(), &path, off, best);
    }
}

fn walk_value(v: &DeValue<'_>, path: &str, off: usize, best: &mut Option<(String, usize)>) {
    match v {
        DeValue::Table(t) => walk_table(t, path, off, best),
        DeValue::Array(a) => {
            for (i, item) in a.iter().enumerate() {
                let p = format!("{path}[{i}]");
                consider(item.span(), &p, off, best);
                walk_value(item.get_ref(), &p, off, best);
            }
        }
        _ => {}
    }
}

/// The span of the key (or array element) at dotted path `path`, e.g.
/// `fluid.sources[0].region.radius`.
fn span_of(table: &DeTable<'_>, path: &str) -> Option<Range<usize>> {
    let mut cur: Option<&DeValue<'_>> = None;
    let mut span = None;
    for seg in path.split('.') {
        let (name, indices) = match seg.find('[') {
            Some(k) => (&seg[..k], &seg[k..]),
            None => (seg, ""),
        };
        let t = match cur {
            None => table,
            Some(DeValue::Table(t)) => t,
            Some(_) => return span,
        };
        let (key, value) = t.get_key_value(name)?;
        span = Some(key.span());
        cur = Some(value.get_ref());
        for idx in indices.split(']').filter(|s| !s.is_empty()) {
            let i: usize = idx.trim_start_matches('[').parse().ok()?;
            let Some(DeValue::Array(a)) = cur else { return span };
            let item = a.get(i)?;
            span = Some(item.span());
            cur = Some(item.get_ref());
        }
    }
    span
}

/// The wind of a scene document as a force, if it has one.
#[must_use]
pub fn wind_of(doc: &SceneDoc) -> Option<Wind> {
    doc.wind.filter(|w| w.is_active())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_lines_and_characters() {
        let t = "ab\ncdé\nf";
        assert_eq!(line_col(t, 0), (1, 1));
        assert_eq!(line_col(t, 3), (2, 1));
        assert_eq!(line_col(t, 7), (2, 4));
        assert_eq!(line_col(t, 8), (3, 1));
        assert_eq!(line_col(t, 999), (3, 2));
    }

    #[test]
    fn the_document_has_the_scenes_top_level_keys() {
        let scene = toml::Table::try_from(Scene::default()).unwrap();
        let doc =
            toml::Table::try_from(SceneDoc::from_scene(Scene::default(), Some(Wind::default()))).unwrap();
        let mut a: Vec<String> = scene.keys().cloned().collect();
        a.push("wind".to_owned());
        let mut b: Vec<String> = doc.keys().cloned().collect();
        a.sort();
        b.sort();
        assert_eq!(a, b);
    }

    #[test]
    fn missing_keys_take_the_papers_values() {
        let doc = parse("version = 1\n").unwrap();
        assert_eq!(doc.scene(), Scene::default());
        assert!(doc.wind.is_none());
    }

    #[test]
    fn errors_name_field_line_and_column() {
        let e = parse("version = 1\n[fluid]\ndt = \"x\"\n").unwrap_err();
        assert_eq!((e[0].field.as_str(), e[0].at), ("fluid.dt", Some((3, 6))));
        let e = parse("version = 1\n[[fluid.sources]]\nregion = { shape = \"circle\", centre = [0.5, 0.1], radius = \"r\" }\n")
            .unwrap_err();
        assert!(e[0].field.starts_with("fluid.sources[0].region"), "{e:?}");
        let e = parse("version = 1\n[fluid\n").unwrap_err();
        assert_eq!(e[0].at.unwrap().0, 2);
        let e = parse("name = \"x\"\n").unwrap_err();
        assert_eq!(e[0].field, "version");
    }

    #[test]
    fn validation_problems_are_located_in_file_order() {
        let text = "version = 1\n[fluid]\ncooling = -1.0\ndt = 0.0\n[forces.drag]\nk_drag = nan\n";
        let doc = parse(text).unwrap();
        let p = problems(&doc, Some(text));
        let fields: Vec<&str> = p.iter().map(|p| p.field.as_str()).collect();
        assert_eq!(fields, ["fluid.cooling", "fluid.dt", "forces.drag.k_drag"]);
        assert_eq!(p[0].at, Some((3, 1)));
    }

    #[test]
    fn huge_sizes_are_refused_naming_one_field_each() {
        for (text, field) in [
            ("version = 1\nframes = 1000001\n", "frames"),
            ("version = 1\nframes = 9223372036854775807\n", "frames"),
            ("version = 1\n[emission]\nmax_live = 5000001\n", "emission.max_live"),
            ("version = 1\n[emission]\nmax_live = 9223372036854775807\n", "emission.max_live"),
            ("version = 1\n[chaos]\nzeta = 4294967295\n", "chaos.zeta"),
            ("version = 1\n[fluid]\nnx = 4294967296\nny = 4294967296\n", "fluid.nx"),
        ] {
            let p = problems(&parse(text).unwrap(), Some(text));
            assert_eq!(p.len(), 1, "{text}: {p:?}");
            assert!(p[0].field.starts_with(field) && p[0].at.is_some(), "{text}: {p:?}");
        }
        assert_eq!(problems(&parse("version = 1\nframes = 1000000\n").unwrap(), None), []);
    }

    #[test]
    fn large_grids_are_refused_before_allocation() {
        let text = "version = 1\n[fluid]\nnx = 4096\nny = 4096\n";
        let p = problems(&parse(text).unwrap(), Some(text));
        assert_eq!(p.len(), 1, "{p:?}");
        assert!(p[0].field.contains("fluid.nx") && p[0].problem.contains("larger"), "{p:?}");
    }
}
