//! The output folder: files written whole or not at all, nothing foreign touched.
//!
//! Every file goes to a temporary name beside its destination (`.NAME.fireflake-tmp`)
//! and is renamed into place once complete, so a reader never sees half a file. The
//! folder's `.fireflake-manifest` lists the files fireflake wrote there; a file not
//! listed is *foreign* and is never overwritten or removed. A folder holding anything is
//! refused unless `--force` (or, for the default folder, when all it holds is an earlier
//! run); with `--force` an earlier run's files are replaced (removed before the new run
//! writes anything, so no file of the earlier run stays behind) and foreign files stay as
//! they were.
//!
//! One run writes a folder at a time: a run holds an exclusive lock (the operating
//! system's file lock, [`std::fs::File::try_lock`]) on the folder's `.fireflake-lock`
//! from before it looks at the folder until it ends, and a second run into the folder is
//! refused (exit 4) naming the first (its PID and command line, which the lock file
//! holds as text). The system releases the lock when its process ends, however it ends,
//! so a lock file left by a killed run blocks nothing.

use std::collections::BTreeSet;
use std::fs;
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::error::{CliError, CliResult};

/// The manifest's file name, in the output folder.
pub const MANIFEST: &str = ".fireflake-manifest";
const MANIFEST_HEADER: &str = "# fireflake output manifest 1: the files fireflake wrote in this folder";
const TMP_SUFFIX: &str = ".fireflake-tmp";
/// The lock file's name, in the output folder. It is neither listed in the manifest nor
/// foreign: folder scans pass it over, and no run removes it (but the one that created it,
/// when it refuses the folder before writing anything there).
pub const LOCK_FILE: &str = ".fireflake-lock";
/// How long a run refused by a held lock waits for the holder to write who it is.
const LOCK_WAIT: Duration = Duration::from_secs(1);
/// Most bytes of a lock file read back for the refusal's message.
const LOCK_TEXT_MAX: u64 = 4096;
/// Folder scans stop at this depth (deeper entries are foreign by definition).
const MAX_DEPTH: usize = 6;

/// How a folder that already holds an earlier run is treated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// Only an empty or missing folder is accepted.
    EmptyOnly,
    /// An earlier run's files are replaced; foreign files are kept (`--force`).
    Force,
    /// The default folder: an earlier run is replaced, foreign files are refused.
    ReplaceEarlierRun,
    /// `run --resume`: the folder's run goes on; its files stay (and stay listed) unless
    /// rewritten, foreign files are kept.
    Resume,
}

/// The exclusive lock on an output folder, held as long as this value lives (see the
/// module's documentation).
#[derive(Debug)]
pub struct FolderLock {
    root: PathBuf,
    file: fs::File,
    /// This run created the lock file (the folder had none).
    created: bool,
    /// The run writes into the folder: the lock file stays there. Until then, a lock file
    /// this run created is removed again when the lock is dropped, so a refused folder is
    /// left exactly as it was.
    keep: bool,
}

impl FolderLock {
    /// Takes the lock on `root`, creating the folder if it is missing (and refusing a
    /// path that is not a folder): exit 4 when another run holds it, naming that run.
    pub fn take(root: &Path) -> CliResult<Self> {
        let shown = root.display();
        match fs::symlink_metadata(root) {
            Ok(m) if m.is_dir() => {}
            Ok(_) => {
                return Err(CliError::io(format!(
                    "output folder `{shown}` exists and is not a folder; choose another --out"
                )));
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                fs::create_dir_all(root)
                    .map_err(|e| CliError::io_at("cannot create output folder", root, &e))?;
            }
            Err(e) => return Err(CliError::io_at("cannot use output folder", root, &e)),
        }
        let path = root.join(LOCK_FILE);
        let deadline = Instant::now() + LOCK_WAIT;
        loop {
            if let Some((mut file, created)) = open_lock_file(&path)? {
                match file.try_lock() {
                    // Locked, but the file may have been removed (by a run that created it
                    // and then refused the folder) or replaced since it was opened: the
                    // lock counts only on the file the folder names; otherwise, again.
                    Ok(()) if is_same_file(&file, &path) => {
                        let lock = Self { root: root.to_path_buf(), file, created, keep: false };
                        lock.record_holder(&path)?;
                        return Ok(lock);
                    }
                    Ok(()) => {}
                    Err(fs::TryLockError::WouldBlock) => {
                        if let Some(holder) = read_holder(&mut file) {
                            return Err(in_use(root, &holder));
                        }
                        // The holder has not written who it is yet, or is letting go.
                    }
                    Err(fs::TryLockError::Error(e)) => {
                        return Err(CliError::io_at("cannot lock output folder", &path, &e));
                    }
                }
            }
            if Instant::now() >= deadline {
                return Err(in_use(root, "which has not said which it is"));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The folder.
    #[must_use]
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Writes this process's PID and command line into the lock file, for the message of
    /// a run it refuses.
    fn record_holder(&self, path: &Path) -> CliResult<()> {
        let command: Vec<String> = std::env::args_os()
            .map(|a| a.to_string_lossy().chars().map(|c| if c.is_control() { '?' } else { c }).collect())
            .collect();
        let mut command = command.join(" ");
        if command.len() > 1000 {
            let mut end = 1000;
            while !command.is_char_boundary(end) {
                end -= 1;
            }
            command.truncate(end);
            command.push_str("...");
        }
        let text = format!(
            "# fireflake: the run writing this folder holds this file locked\npid {}\ncommand {command}\n",
            std::process::id()
        );
        self.file
            .set_len(0)
            .and_then(|()| (&self.file).write_all(text.as_bytes()))
            .map_err(|e| CliError::io_at("cannot write", path, &e))
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        if self.created && !self.keep {
            // Removed while still locked: a run that opened it meanwhile finds, once it
            // holds the lock, that the folder no longer names it, and opens again.
            let _ = fs::remove_file(self.root.join(LOCK_FILE));
        } else {
            // No holder: nothing for a refused run to read as one.
            let _ = self.file.set_len(0);
        }
        // The lock itself goes when the file is closed, right after this.
    }
}

/// Opens (or creates) the lock file at `path` for reading and writing, never truncating
/// it: the file and whether this call created it; `None` when it appeared or vanished
/// meanwhile (try again). Anything but a regular file there is refused.
fn open_lock_file(path: &Path) -> CliResult<Option<(fs::File, bool)>> {
    let mut options = fs::OpenOptions::new();
    options.read(true).write(true);
    let opened = match fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_file() => options.open(path).map(|f| (f, false)),
        Ok(_) => {
            return Err(CliError::io(format!(
                "`{}` is in the way of fireflake's lock file and is not a file fireflake wrote; \
                 move it or choose another --out",
                path.display()
            )));
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            options.create_new(true).open(path).map(|f| (f, true))
        }
        Err(e) => Err(e),
    };
    match opened {
        Ok(f) => Ok(Some(f)),
        Err(e) if matches!(e.kind(), std::io::ErrorKind::NotFound | std::io::ErrorKind::AlreadyExists) => {
            Ok(None)
        }
        Err(e) => Err(CliError::io_at("cannot open the lock file", path, &e)),
    }
}

/// Whether the open `file` is the file `path` names now (not a symlink to it).
fn is_same_file(file: &fs::File, path: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (file.metadata(), fs::symlink_metadata(path)) {
            (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino() && b.file_type().is_file(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = file;
        fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_file())
    }
}

/// The holder a lock file names (`pid N: `command``), once it has written it whole.
fn read_holder(file: &mut fs::File) -> Option<String> {
    let mut text = String::new();
    file.rewind().ok()?;
    file.take(LOCK_TEXT_MAX).read_to_string(&mut text).ok()?;
    if !text.ends_with('\n') {
        return None;
    }
    let field = |key: &str| text.lines().find_map(|l| l.strip_prefix(key)).map(str::trim);
    let pid = field("pid ")?;
    Some(match field("command ") {
        Some(c) if !c.is_empty() => format!("pid {pid}: `{c}`"),
        _ => format!("pid {pid}"),
    })
}

fn in_use(root: &Path, holder: &str) -> CliError {
    CliError::io(format!(
        "output folder `{}` is in use by another fireflake run ({holder}); one run writes a folder \
         at a time: wait for that run to end, or choose another --out",
        root.display()
    ))
}

/// An output folder being written.
#[derive(Debug)]
pub struct OutDir {
    root: PathBuf,
    /// Held while the folder is written.
    _lock: FolderLock,
    planned: BTreeSet<String>,
    written: Vec<String>,
    /// `written[..synced]` are known to be on the disk (see [`OutDir::sync_written`]).
    synced: usize,
    bytes: u64,
    replaced: usize,
    kept_foreign: usize,
}

/// What an existing folder holds.
struct Scan {
    ours: Vec<String>,
    foreign: Vec<String>,
}

impl OutDir {
    /// Checks and prepares `root` for a run that will write the files `planned`
    /// (relative paths with `/`): creates it if missing, takes its lock
    /// ([`FolderLock::take`]), refuses it per `policy`, refuses any planned path a
    /// foreign file occupies, removes the files of an earlier run (under
    /// [`Policy::Resume`], only those the run does not go on with), and records the plan
    /// in the manifest.
    pub fn prepare(
        root: &Path,
        planned: impl IntoIterator<Item = String>,
        policy: Policy,
    ) -> CliResult<Self> {
        Self::prepare_locked(FolderLock::take(root)?, planned, policy)
    }

    /// [`OutDir::prepare`] of the folder `lock` holds (taken earlier, e.g. before the
    /// folder's checkpoint is read).
    pub fn prepare_locked(
        mut lock: FolderLock,
        planned: impl IntoIterator<Item = String>,
        policy: Policy,
    ) -> CliResult<Self> {
        let mut planned: BTreeSet<String> = planned.into_iter().collect();
        let root = lock.root().to_path_buf();
        let root = root.as_path();
        let shown = root.display();
        let scan = scan(root)?;
        let earlier: Vec<&String> = scan.ours.iter().filter(|f| f.as_str() != MANIFEST).collect();
        if policy == Policy::Resume {
            planned.extend(scan.ours.iter().filter(|f| f.as_str() != MANIFEST && !is_tmp(f)).cloned());
        }
        if !scan.foreign.is_empty() && !matches!(policy, Policy::Force | Policy::Resume) {
            return Err(CliError::io(format!(
                "output folder `{shown}` holds files fireflake did not write ({}); pass --force to \
                 write beside them (they are never changed or removed), or choose an empty --out",
                list_some(&scan.foreign)
            )));
        }
        if !earlier.is_empty() && policy == Policy::EmptyOnly {
            return Err(CliError::io(format!(
                "output folder `{shown}` holds an earlier fireflake run ({} files); pass --force to \
                 replace it, or choose an empty --out",
                earlier.len()
            )));
        }
        let ours: BTreeSet<&str> = scan.ours.iter().map(String::as_str).collect();
        for p in &planned {
            let mut prefix = root.to_path_buf();
            let parts: Vec<&str> = p.split('/').collect();
            for (k, part) in parts.iter().enumerate() {
                prefix.push(part);
                let Ok(m) = fs::symlink_metadata(&prefix) else { break };
                let last = k + 1 == parts.len();
                let clash = if last { m.is_dir() || !ours.contains(p.as_str()) } else { !m.is_dir() };
                if clash {
                    return Err(CliError::io(format!(
                        "`{}` is in the way of an output and was not written by fireflake; it is never \
                         overwritten: move it or choose another --out",
                        prefix.display()
                    )));
                }
            }
        }
        // From here on the folder is this run's.
        lock.keep = true;
        // An earlier run's files go, all of them (what this run writes it writes anew), so
        // the folder never mixes two runs: not a checkpoint this run does not write, nor
        // frames past where it stops. A resumed run keeps its own.
        let mut replaced = 0;
        for f in &scan.ours {
            if f == MANIFEST || (policy == Policy::Resume && planned.contains(f)) {
                replaced += usize::from(planned.contains(f));
                continue;
            }
            let path = root.join(f);
            fs::remove_file(&path)
                .map_err(|e| CliError::io_at("cannot remove an earlier run's file", &path, &e))?;
            replaced += 1;
        }
        let out = Self {
            root: root.to_path_buf(),
            _lock: lock,
            planned,
            written: Vec::new(),
            synced: 0,
            bytes: 0,
            replaced,
            kept_foreign: scan.foreign.len(),
        };
        out.write_manifest(out.planned.iter().map(String::as_str))?;
        Ok(out)
    }

    /// The folder.
    #[must_use]
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Writes `bytes` to `rel` (a planned path): to a temporary name, then renamed into
    /// place.
    pub fn write(&mut self, rel: &str, bytes: &[u8]) -> CliResult<()> {
        self.put(rel, bytes, false)
    }

    /// Like [`OutDir::write`], and the file's bytes are flushed to the disk before the
    /// rename (and the rename itself after it): for checkpoints, which must survive a
    /// power cut.
    pub fn write_durable(&mut self, rel: &str, bytes: &[u8]) -> CliResult<()> {
        self.put(rel, bytes, true)
    }

    /// Flushes every file written since the last call (and the folders that name them) to
    /// the disk. A run calls it before each checkpoint, so that a checkpoint that survives
    /// a power cut never counts a frame that did not.
    pub fn sync_written(&mut self) -> CliResult<()> {
        let fresh = &self.written[self.synced..];
        let mut folders = BTreeSet::new();
        for rel in fresh {
            let path = self.root.join(rel);
            fs::File::open(&path)
                .and_then(|f| f.sync_all())
                .map_err(|e| CliError::io_at("cannot flush to disk", &path, &e))?;
            folders.insert(path.parent().map(Path::to_path_buf).unwrap_or_else(|| self.root.clone()));
        }
        for folder in folders {
            // As in `write_file`: not every platform can open a folder for this.
            if let Ok(d) = fs::File::open(&folder) {
                let _ = d.sync_all();
            }
        }
        self.synced = self.written.len();
        Ok(())
    }

    /// How many of the files written so far [`OutDir::sync_written`] has flushed.
    #[must_use]
    pub fn synced(&self) -> usize {
        self.synced
    }

    fn put(&mut self, rel: &str, bytes: &[u8], durable: bool) -> CliResult<()> {
        if !self.planned.contains(rel) {
            return Err(CliError::io(format!(
                "internal: `{rel}` was not planned for `{}`",
                self.root.display()
            )));
        }
        write_file(&self.root.join(rel), bytes, durable)?;
        self.written.push(rel.to_owned());
        if durable && self.synced + 1 == self.written.len() {
            self.synced += 1;
        }
        self.bytes += bytes.len() as u64;
        Ok(())
    }

    /// Files written so far, in order.
    #[must_use]
    pub fn written(&self) -> &[String] {
        &self.written
    }

    /// How many different files were written so far (a file rewritten, as `run.json` and
    /// the checkpoint are, counts once).
    #[must_use]
    pub fn files_written(&self) -> usize {
        self.written.iter().collect::<BTreeSet<_>>().len()
    }

    /// Bytes written so far.
    #[must_use]
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Earlier-run files replaced or removed, and foreign files left as they were.
    #[must_use]
    pub fn replaced_and_kept(&self) -> (usize, usize) {
        (self.replaced, self.kept_foreign)
    }

    /// Records the files that exist now in the manifest.
    pub fn finish(&self) -> CliResult<()> {
        let present: Vec<&str> =
            self.planned.iter().map(String::as_str).filter(|p| self.root.join(p).is_file()).collect();
        self.write_manifest(present.into_iter())
    }

    fn write_manifest<'a>(&self, files: impl Iterator<Item = &'a str>) -> CliResult<()> {
        let mut text = String::from(MANIFEST_HEADER);
        text.push('\n');
        for f in files {
            text.push_str(f);
            text.push('\n');
        }
        write_atomic(&self.root.join(MANIFEST), text.as_bytes())
    }
}

/// Writes `bytes` to `path` whole or not at all: a temporary file beside it, then a
/// rename. Creates the parent folders.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> CliResult<()> {
    write_file(path, bytes, false)
}

fn is_tmp(rel: &str) -> bool {
    rel.rsplit('/').next().is_some_and(|n| n.starts_with('.') && n.ends_with(TMP_SUFFIX))
}

fn write_file(path: &Path, bytes: &[u8], durable: bool) -> CliResult<()> {
    let parent = path.parent().unwrap_or(Path::new("."));
    fs::create_dir_all(parent).map_err(|e| CliError::io_at("cannot create folder", parent, &e))?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = parent.join(format!(".{name}{TMP_SUFFIX}"));
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.flush()?;
        if durable {
            f.sync_all()?;
        }
        drop(f);
        fs::rename(&tmp, path)?;
        if durable {
            // The rename is durable once the folder's entry is; not every platform can
            // open a folder for this, which costs only durability, not correctness.
            if let Ok(d) = fs::File::open(parent) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    })();
    result.map_err(|e| {
        let _ = fs::remove_file(&tmp);
        CliError::io_at("cannot write", path, &e)
    })
}

fn list_some(files: &[String]) -> String {
    let mut shown: Vec<String> = files.iter().take(4).map(|f| format!("`{f}`")).collect();
    if files.len() > 4 {
        shown.push(format!("and {} more", files.len() - 4));
    }
    shown.join(", ")
}

/// Lists `root`'s files (relative, `/`-separated) as fireflake's or foreign.
fn scan(root: &Path) -> CliResult<Scan> {
    let manifest: BTreeSet<String> = match fs::read_to_string(root.join(MANIFEST)) {
        Ok(text) if text.starts_with(MANIFEST_HEADER) => {
            text.lines().filter(|l| !l.starts_with('#') && !l.is_empty()).map(str::to_owned).collect()
        }
        _ => BTreeSet::new(),
    };
    let has_manifest = root.join(MANIFEST).is_file();
    let mut scan = Scan { ours: Vec::new(), foreign: Vec::new() };
    let mut stack = vec![(root.to_path_buf(), String::new(), 0usize)];
    while let Some((dir, rel, depth)) = stack.pop() {
        let entries =
            fs::read_dir(&dir).map_err(|e| CliError::io_at("cannot list output folder", &dir, &e))?;
        let mut empty = true;
        for entry in entries {
            empty = false;
            let entry = entry.map_err(|e| CliError::io_at("cannot list output folder", &dir, &e))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let path = if rel.is_empty() { name.clone() } else { format!("{rel}/{name}") };
            let kind = entry.file_type().map_err(|e| CliError::io_at("cannot inspect", &entry.path(), &e))?;
            if path == LOCK_FILE && kind.is_file() {
                continue;
            }
            if kind.is_dir() && depth < MAX_DEPTH {
                stack.push((entry.path(), path, depth + 1));
            } else if kind.is_file()
                && ((path == MANIFEST && has_manifest)
                    || manifest.contains(&path)
                    || (has_manifest && name.starts_with('.') && name.ends_with(TMP_SUFFIX)))
            {
                scan.ours.push(path);
            } else {
                scan.foreign.push(path);
            }
        }
        if empty && !rel.is_empty() && !["frames", "particles", "fields", "usd"].contains(&rel.as_str()) {
            scan.foreign.push(format!("{rel}/"));
        }
    }
    scan.ours.sort();
    scan.foreign.sort();
    Ok(scan)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(tag: &str) -> PathBuf {
        static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let p = std::env::temp_dir().join(format!("fireflake-out-{tag}-{}-{n}", std::process::id()));
        let _ = fs::remove_dir_all(&p);
        p
    }

    fn plan(files: &[&str]) -> Vec<String> {
        files.iter().map(|f| (*f).to_owned()).collect()
    }

    #[test]
    fn sync_flushes_what_was_written_since_the_last_sync() {
        let root = temp("sync");
        let files = ["frames/1.png", "frames/2.png", "check.ffc", "frames/3.png"];
        let mut out = OutDir::prepare(&root, plan(&files), Policy::EmptyOnly).unwrap();
        out.write("frames/1.png", b"1").unwrap();
        out.write("frames/2.png", b"2").unwrap();
        assert_eq!(out.synced(), 0);
        out.sync_written().unwrap();
        assert_eq!(out.synced(), 2);
        // A durable write right after a sync leaves nothing behind it unsynced.
        out.write_durable("check.ffc", b"c").unwrap();
        assert_eq!(out.synced(), 3);
        out.write("frames/3.png", b"3").unwrap();
        assert_eq!(out.synced(), 3);
        // A file that vanished before it could be flushed is an error naming it, and the
        // count stays where it was.
        fs::remove_file(root.join("frames/3.png")).unwrap();
        let err = out.sync_written().unwrap_err().to_string();
        assert!(err.contains("3.png"), "{err}");
        assert_eq!(out.synced(), 3);
        fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn writes_whole_files_and_a_manifest() {
        let root = temp("whole");
        let mut out = OutDir::prepare(&root, plan(&["a.txt", "sub/b.txt"]), Policy::EmptyOnly).unwrap();
        out.write("a.txt", b"hello").unwrap();
        out.write("sub/b.txt", b"world").unwrap();
        assert!(out.write("c.txt", b"x").is_err());
        out.finish().unwrap();
        assert_eq!(fs::read(root.join("sub/b.txt")).unwrap(), b"world");
        let m = fs::read_to_string(root.join(MANIFEST)).unwrap();
        assert!(m.contains("a.txt\n") && m.contains("sub/b.txt\n"));
        let names: Vec<_> = fs::read_dir(root.join("sub")).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "no temporary file is left: {names:?}");
        fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn policies() {
        let root = temp("policy");
        let out = OutDir::prepare(&root, plan(&["a.txt", "old.txt"]), Policy::EmptyOnly).unwrap();
        write_atomic(&root.join("a.txt"), b"1").unwrap();
        write_atomic(&root.join("old.txt"), b"1").unwrap();
        out.finish().unwrap();
        drop(out);
        // An earlier run: refused when the folder must be empty, replaced otherwise.
        assert!(OutDir::prepare(&root, plan(&["a.txt"]), Policy::EmptyOnly).is_err());
        OutDir::prepare(&root, plan(&["a.txt"]), Policy::ReplaceEarlierRun).unwrap();
        assert!(
            !root.join("old.txt").exists(),
            "the earlier run's file the new run does not write is removed"
        );
        assert!(
            !root.join("a.txt").exists(),
            "and so is one it plans: it may not write it (a checkpoint, frames past a divergence)"
        );
        // A foreign file: refused unless forced, and never touched.
        fs::write(root.join("mine.txt"), b"keep").unwrap();
        assert!(OutDir::prepare(&root, plan(&["a.txt"]), Policy::ReplaceEarlierRun).is_err());
        OutDir::prepare(&root, plan(&["a.txt"]), Policy::Force).unwrap();
        assert!(OutDir::prepare(&root, plan(&["mine.txt"]), Policy::Force).is_err());
        assert_eq!(fs::read(root.join("mine.txt")).unwrap(), b"keep");
        fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn one_holder_at_a_time() {
        let root = temp("lock");
        let out = OutDir::prepare(&root, plan(&["a.txt"]), Policy::EmptyOnly).unwrap();
        let text = fs::read_to_string(root.join(LOCK_FILE)).unwrap();
        assert!(text.contains(&format!("pid {}\n", std::process::id())), "{text}");
        // Even this process's second try is refused (a lock per open file), naming it,
        // whatever the policy.
        for policy in [Policy::EmptyOnly, Policy::Force, Policy::Resume] {
            let err = OutDir::prepare(&root, plan(&["a.txt"]), policy).unwrap_err();
            assert_eq!(err.kind.exit_code(), 4);
            assert!(err.message.contains(&format!("pid {}", std::process::id())), "{}", err.message);
        }
        drop(out);
        assert_eq!(fs::read_to_string(root.join(LOCK_FILE)).unwrap(), "", "emptied when let go");
        // The lock file is neither foreign nor listed: the folder counts as empty.
        let out = OutDir::prepare(&root, plan(&["a.txt"]), Policy::EmptyOnly).unwrap();
        assert!(!fs::read_to_string(root.join(MANIFEST)).unwrap().contains(LOCK_FILE));
        drop(out);
        fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn a_refused_folder_keeps_no_lock_file_of_its_refusal() {
        let root = temp("refused");
        fs::create_dir_all(&root).unwrap();
        fs::write(root.join("mine.txt"), b"keep").unwrap();
        assert!(OutDir::prepare(&root, plan(&["a.txt"]), Policy::EmptyOnly).is_err());
        assert!(!root.join(LOCK_FILE).exists(), "the refused run removed the lock file it created");
        // Something else where the lock file goes is refused, and left alone.
        fs::create_dir(root.join(LOCK_FILE)).unwrap();
        let err = OutDir::prepare(&root, plan(&["a.txt"]), Policy::Force).unwrap_err();
        assert!(err.message.contains("in the way"), "{}", err.message);
        assert!(root.join(LOCK_FILE).is_dir());
        fs::remove_dir_all(root).unwrap();
    }
}
