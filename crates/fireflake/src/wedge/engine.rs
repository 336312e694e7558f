//! One run of a wedge (`--index N`), and the local engine that runs them K at a time as
//! child processes of this binary.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use crate::error::{CliError, CliResult, ErrorKind};
use crate::output::{FolderLock, Policy, write_atomic};
use crate::resume;
use crate::run::{RunPlan, resume_plan, run};
use crate::session;

use super::spec::{ResolvedRun, Spec};
use super::{RunStatus, SCENE_FILE, collect, folder_status, run_dir, write_plan};

/// Runs run `index` of `spec` into `dir/runs/NNNN`: skipped when finished, resumed from
/// its checkpoint when interrupted, started afresh otherwise.
pub fn run_index(spec: &Spec, dir: &Path, index: usize, quiet: bool) -> CliResult<()> {
    let resolved = spec.resolve(index).map_err(|problems| {
        CliError::scene(format!(
            "invalid wedge spec `{}`:\n{}",
            spec.path.display(),
            problems.iter().map(|p| format!("  {p}")).collect::<Vec<_>>().join("\n")
        ))
    })?;
    let rdir = run_dir(dir, index);
    // A folder of another scene is refused before anything is written; the status is
    // read again once the folder is locked (another process may have finished the run
    // meanwhile).
    let _ = folder_status(dir, index, &resolved.toml)?;
    write_plan(spec, dir)?;
    let lock = FolderLock::take(&rdir)?;
    let status = folder_status(dir, index, &resolved.toml)?;
    let label = spec.label(&resolved.point);
    match status {
        RunStatus::Done => {
            if !quiet {
                eprintln!("fireflake: run {index} ({label}) is done already: {}", rdir.display());
            }
            Ok(())
        }
        RunStatus::Diverged(at) => Err(CliError::diverged(format!(
            "run {index} ({label}) diverged ({at}); running it again does the same; see {}",
            rdir.join("run.json").display()
        ))),
        RunStatus::Incomplete { .. } if rdir.join(resume::CHECKPOINT_FILE).is_file() => {
            let plan = resume_plan(&lock, Some(resolved.scene.doc.frames), spec.checkpoint_every, quiet)?;
            if plan.scene.doc.fingerprint() != resolved.scene.doc.fingerprint() {
                return Err(CliError::io(format!(
                    "the checkpoint in `{}` is of another scene than run {index} of this spec; \
                     choose another --out, or remove that folder to run it again",
                    rdir.display()
                )));
            }
            if !quiet {
                eprintln!(
                    "fireflake: run {index} ({label}) resumes from its checkpoint at frame {}",
                    plan.resume.as_ref().map_or(0, |r| r.state.frame)
                );
            }
            run(&plan, Some(lock))
        }
        RunStatus::Missing | RunStatus::Incomplete { .. } => {
            write_atomic(&rdir.join(SCENE_FILE), resolved.toml.as_bytes())?;
            run(&fresh_plan(spec, &resolved, rdir, quiet), Some(lock))
        }
    }
}

/// The plan of a run started afresh: an earlier, unfinished run in its folder is
/// replaced; its `scene.toml` stays beside the run's files.
fn fresh_plan(spec: &Spec, r: &ResolvedRun, out: PathBuf, quiet: bool) -> RunPlan {
    RunPlan {
        frames: r.scene.doc.frames,
        scene: r.scene.clone(),
        out,
        policy: Policy::Force,
        render: spec.render,
        outputs: spec.outputs,
        gif: spec.gif,
        quiet,
        checkpoint_every: spec.checkpoint_every,
        resume: None,
    }
}

/// The runs at a time the local engine runs by default: the cores over the threads of
/// one run, at least 1.
#[must_use]
pub fn default_jobs(threads: u16) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    (cores / usize::from(threads.max(1))).max(1)
}

/// A run's log under `dir/logs/`.
#[must_use]
pub fn log_path(dir: &Path, index: usize) -> PathBuf {
    dir.join("logs").join(format!("{index:04}.log"))
}

/// Runs the wedge on this machine: `jobs` runs at a time (default [`default_jobs`]),
/// each `fireflake --threads T wedge SPEC --out DIR --index N` with its output in
/// `DIR/logs/NNNN.log`, one progress bar for all; then [`collect::collect`]. Exit 6
/// naming the runs that failed, 130 when interrupted.
pub fn run_local(
    spec: &Spec,
    runs: &[ResolvedRun],
    dir: &Path,
    jobs: Option<u32>,
    quiet: bool,
) -> CliResult<()> {
    // Every folder is checked before any run starts (one of another scene refuses the
    // wedge).
    let mut todo = Vec::new();
    for r in runs {
        if folder_status(dir, r.point.index, &r.toml)? != RunStatus::Done {
            todo.push(r.point.index);
        }
    }
    let exe = std::env::current_exe()
        .map_err(|e| CliError::io(format!("cannot find this program's own path to start the runs: {e}")))?;
    std::fs::create_dir_all(dir.join("logs"))
        .map_err(|e| CliError::io_at("cannot create wedge folder", &dir.join("logs"), &e))?;
    let dir = std::fs::canonicalize(dir).map_err(|e| CliError::io_at("cannot use wedge folder", dir, &e))?;
    write_plan(spec, &dir)?;
    let k = jobs.map_or_else(|| default_jobs(spec.threads), |j| j as usize).max(1);
    resume::install_interrupt_handler(quiet);
    let bar = session::progress_of(runs.len() as u64, quiet, "wedge", "runs");
    bar.set_position((runs.len() - todo.len()) as u64);
    if !quiet && todo.len() < runs.len() {
        eprintln!("fireflake: {} of {} runs are done already", runs.len() - todo.len(), runs.len());
    }
    let mut queue = todo.into_iter();
    let mut running: Vec<(usize, Child)> = Vec::new();
    let mut failed: Vec<(usize, Option<i32>)> = Vec::new();
    let mut start_error = None;
    loop {
        while running.len() < k && !resume::interrupted() && start_error.is_none() {
            let Some(i) = queue.next() else { break };
            match start(&exe, spec, &dir, i) {
                Ok(child) => running.push((i, child)),
                Err(e) => start_error = Some(e),
            }
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
        let mut still = Vec::with_capacity(running.len());
        for (i, mut child) in running {
            match child.try_wait() {
                Ok(Some(status)) => {
                    if !status.success() {
                        failed.push((i, status.code()));
                    }
                    bar.inc(1);
                }
                Ok(None) => still.push((i, child)),
                Err(_) => {
                    let _ = child.wait();
                    failed.push((i, None));
                    bar.inc(1);
                }
            }
        }
        running = still;
        let now: Vec<String> = running.iter().map(|(i, _)| format!("{i:04}")).collect();
        bar.set_message(if now.is_empty() { String::new() } else { format!("(running {})", now.join(" ")) });
    }
    bar.finish_and_clear();
    if let Some(e) = start_error {
        return Err(e);
    }
    let interrupted = resume::interrupted();
    collect::collect(&dir, quiet)?;
    failed.sort_unstable();
    if interrupted {
        return Err(CliError::interrupted(format!(
            "the wedge was interrupted; the runs stopped after a whole frame; run the same command \
             again to finish them (finished runs are kept, interrupted ones resume){}",
            failures_text(&dir, &failed)
        )));
    }
    if !failed.is_empty() {
        return Err(CliError {
            kind: ErrorKind::RunsFailed,
            message: format!(
                "{} of {} runs failed{}",
                failed.len(),
                runs.len(),
                failures_text(&dir, &failed)
            ),
        });
    }
    Ok(())
}

fn failures_text(dir: &Path, failed: &[(usize, Option<i32>)]) -> String {
    if failed.is_empty() {
        return String::new();
    }
    let mut lines: Vec<String> = failed
        .iter()
        .take(20)
        .map(|(i, code)| {
            let how = code.map_or_else(|| "killed by a signal".to_owned(), |c| format!("exit {c}"));
            format!("\n  run {i:04}: {how}; see {}", log_path(dir, *i).display())
        })
        .collect();
    if failed.len() > 20 {
        lines.push(format!("\n  and {} more", failed.len() - 20));
    }
    format!(":{}", lines.concat())
}

/// Starts run `i` as a child process, its output into its log.
fn start(exe: &Path, spec: &Spec, dir: &Path, i: usize) -> CliResult<Child> {
    let log_file = log_path(dir, i);
    let log = std::fs::File::create(&log_file).map_err(|e| CliError::io_at("cannot write", &log_file, &e))?;
    let err = log.try_clone().map_err(|e| CliError::io_at("cannot write", &log_file, &e))?;
    Command::new(exe)
        .args(task_args(spec, dir))
        .arg(i.to_string())
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err)
        .spawn()
        .map_err(|e| CliError::io(format!("cannot start run {i} (`{}`): {e}", exe.display())))
}

/// The arguments of one run's command line, all but the index: `--threads T wedge SPEC
/// --out DIR --index`.
#[must_use]
pub fn task_args(spec: &Spec, dir: &Path) -> Vec<String> {
    vec![
        "--threads".into(),
        spec.threads.to_string(),
        "wedge".into(),
        spec.path.display().to_string(),
        "--out".into(),
        dir.display().to_string(),
        "--index".into(),
    ]
}
