//! Scene files: TOML with a required `version`, unknown keys rejected, every missing key
//! taking the paper's value; errors located by file, line and column.

use std::ops::Range;
use std::path::{Path, PathBuf};

use ff_sim::{SCENE_VERSION, Scene};
use toml::de::{DeTable, DeValue};

use crate::error::{CliError, CliResult};
use crate::scenes;

/// Most bytes a scene file may hold: 1 MiB (a scene is a few kilobytes of TOML). A
/// larger file is refused (exit 4) without being read, and the file is read through a
/// bound of this many bytes, so one that grows while it is read is refused as well and
/// memory stays bounded. Paths that are not regular files (FIFOs, devices, sockets) are
/// refused before they are opened.
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// The scene as a TOML document that parses back to it, with a short header.
#[must_use]
pub fn to_toml(scene: &Scene) -> String {
    let body = toml::to_string(scene).unwrap_or_else(|e| format!("# could not print the scene: {e}\n"));
    format!(
        "# fireflake scene `{}`. Every key except `version` is optional: a missing key\n\
         # takes the paper's value. docs/scenes.md describes every key.\n{body}",
        scene.name
    )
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
    pub doc: Scene,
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
    let bytes = read_bounded("scene file", arg, path)?;
    let text = String::from_utf8(bytes).map_err(|e| {
        CliError::scene(format!(
            "{arg}: not UTF-8 text (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        ))
    })?;
    let doc = parse(&text).map_err(|problems| scene_error(arg, &problems))?;
    Ok(LoadedScene { doc, source: SceneSource::File(path.to_owned()), text: Some(text) })
}

/// Reads the bytes of a scene file (or, as `what` names it, another input of the same
/// bounds, such as a wedge spec): a regular file (a symlink to one is followed) of at most
/// [`MAX_FILE_BYTES`]; anything else is exit 4, naming the path and what it is. The type
/// and size are checked before the file is opened (opening a FIFO with no writer would
/// block), checked again on the opened file, and the read itself stops one byte past the
/// limit.
pub(crate) fn read_bounded(what: &str, arg: &str, path: &Path) -> CliResult<Vec<u8>> {
    use std::io::Read;
    let not_a_file = |kind: std::fs::FileType| {
        CliError::io(format!(
            "{what} `{arg}` is {}, not a regular file; a {what} is a TOML file",
            file_kind(kind)
        ))
    };
    let too_large = |size: String| {
        CliError::io(format!(
            "{what} `{arg}` is too large: {size}; a {what} holds at most {MAX_FILE_BYTES} bytes (1 MiB)"
        ))
    };
    let cannot = format!("cannot read {what}");
    let meta = std::fs::metadata(path).map_err(|e| CliError::io_at(&cannot, path, &e))?;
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
    let file = options.open(path).map_err(|e| CliError::io_at(&cannot, path, &e))?;
    let meta = file.metadata().map_err(|e| CliError::io_at(&cannot, path, &e))?;
    if !meta.file_type().is_file() {
        return Err(not_a_file(meta.file_type()));
    }
    let cap = meta.len().min(MAX_FILE_BYTES) as usize + 1;
    let mut bytes = Vec::with_capacity(cap);
    file.take(MAX_FILE_BYTES + 1).read_to_end(&mut bytes).map_err(|e| CliError::io_at(&cannot, path, &e))?;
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

/// Parses a scene file's text straight into a [`Scene`]. Errors are the syntax or type
/// error, located; a file must state its `version`.
pub fn parse(text: &str) -> Result<Scene, Vec<Located>> {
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
    toml::from_str::<Scene>(text).map_err(|e| {
        let span = e.span().unwrap_or(0..0);
        let field = path_at(table.get_ref(), &span).unwrap_or_else(|| "(document)".into());
        vec![Located { at: Some(line_col(text, span.start)), field, problem: clean_message(e.message()) }]
    })
}

fn clean_message(m: &str) -> String {
    m.trim().replace('\n', " ")
}

/// Every problem of a scene ([`Scene::validate`], which bounds every size and count),
/// each located in `text` when it is given.
#[must_use]
pub fn problems(doc: &Scene, text: Option<&str>) -> Vec<Located> {
    let out = doc.validate().err().unwrap_or_default();
    let table = text.and_then(|t| DeTable::parse(t).ok());
    let mut located: Vec<Located> = out
        .into_iter()
        .map(|p| {
            let at = table.as_ref().and_then(|t| {
                let first = p.path.split(',').next().unwrap_or(&p.path).trim();
                span_of(t.get_ref(), first).map(|s| line_col(text.unwrap_or_default(), s.start))
            });
            Located { at, field: p.path, problem: p.message }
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
    fn a_scene_round_trips_through_its_toml() {
        let scene = Scene { wind: Some(ff_sim::Wind::default()), ..Scene::default() };
        assert_eq!(parse(&to_toml(&scene)).unwrap(), scene);
        assert_eq!(parse(&to_toml(&Scene::default())).unwrap(), Scene::default());
    }

    #[test]
    fn missing_keys_take_the_papers_values() {
        let doc = parse("version = 1\n").unwrap();
        assert_eq!(doc, Scene::default());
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
        let text = "version = 1\n[fluid]\nnx = 8192\nny = 8192\n";
        let p = problems(&parse(text).unwrap(), Some(text));
        assert_eq!(p.len(), 1, "{p:?}");
        assert!(p[0].field.contains("fluid.nx") && p[0].problem.contains("invalid"), "{p:?}");
    }
}
