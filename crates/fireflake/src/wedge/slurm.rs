//! `--engine slurm`: the wedge as a Slurm job array (`DIR/wedge.sbatch`), submitted
//! with `sbatch` on `--submit`, waited for on `--wait`.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::error::{CliError, CliResult, ErrorKind};
use crate::output::write_atomic;

use super::engine::task_args;
use super::spec::{ResolvedRun, Spec};
use super::{RunStatus, WedgePlan, collect, folder_status, run_dir, write_plan};

/// The job script's name in the wedge folder.
pub const SCRIPT: &str = "wedge.sbatch";

/// A word quoted for the shell (`'...'`, each `'` written `'\''`).
#[must_use]
pub fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The job script of a wedge of `n` runs in `dir` (absolute), run by `exe`: an array
/// `0-(n-1)` (`%max_parallel` when given), the spec's resources, logs in `dir/logs/`,
/// and SIGINT a minute before the time limit (the run then writes its checkpoint and
/// stops after a whole frame; the next submission resumes it).
#[must_use]
pub fn script(spec: &Spec, dir: &Path, exe: &Path, n: usize, max_parallel: Option<u32>) -> String {
    let s = &spec.slurm;
    let mut lines = vec![
        "#!/bin/bash".to_owned(),
        format!("# fireflake wedge: {n} runs of {} into {}.", spec.path.display(), dir.display()),
        "# Written by `fireflake wedge --engine slurm`; each task runs one run (docs/wedge.md).".to_owned(),
        format!("#SBATCH --job-name={}", s.job_name.as_deref().unwrap_or("fireflake-wedge")),
    ];
    let array = match max_parallel {
        Some(k) => format!("#SBATCH --array=0-{}%{k}", n - 1),
        None => format!("#SBATCH --array=0-{}", n - 1),
    };
    lines.push(array);
    lines.push(format!("#SBATCH --cpus-per-task={}", s.cpus_per_task.unwrap_or(spec.threads)));
    if let Some(m) = &s.mem {
        lines.push(format!("#SBATCH --mem={m}"));
    }
    if let Some(t) = &s.time {
        lines.push(format!("#SBATCH --time={t}"));
    }
    if let Some(p) = &s.partition {
        lines.push(format!("#SBATCH --partition={p}"));
    }
    let logs = dir.join("logs").join("slurm-%A_%a.log");
    lines.push(format!("#SBATCH --output={}", logs.display()));
    lines.push("#SBATCH --signal=B:INT@60".to_owned());
    for o in &s.options {
        lines.push(format!("#SBATCH {o}"));
    }
    let mut task: Vec<String> = vec![shell_quote(&exe.display().to_string())];
    task.extend(task_args(spec, dir).iter().map(|a| shell_quote(a)));
    task.push("\"$SLURM_ARRAY_TASK_ID\"".to_owned());
    lines.push(format!("exec {}", task.join(" ")));
    let mut text = lines.join("\n");
    text.push('\n');
    text
}

/// The program `name` on `PATH`, if there is one.
#[must_use]
pub fn on_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join(name)).find(|p| p.is_file())
}

/// Writes `DIR/wedge.sbatch`; with `--submit` runs `sbatch` (exit 4, nothing written,
/// when it is not on `PATH`); with `--wait` waits for the array (`sbatch --wait`),
/// collects, and exits 6 naming the runs that did not finish.
pub fn run_slurm(
    spec: &Spec,
    runs: &[ResolvedRun],
    dir: &Path,
    plan: &WedgePlan,
    quiet: bool,
) -> CliResult<()> {
    let sbatch = if plan.submit {
        Some(on_path("sbatch").ok_or_else(|| {
            CliError::io(
                "--submit runs `sbatch`, which is not on PATH (is this a Slurm login node?); nothing was \
                 started: write the script without --submit and submit DIR/wedge.sbatch where Slurm is",
            )
        })?)
    } else {
        None
    };
    for r in runs {
        folder_status(dir, r.point.index, &r.toml)?;
    }
    let exe = std::env::current_exe()
        .map_err(|e| CliError::io(format!("cannot find this program's own path for the job script: {e}")))?;
    std::fs::create_dir_all(dir.join("logs"))
        .map_err(|e| CliError::io_at("cannot create wedge folder", &dir.join("logs"), &e))?;
    let dir = std::fs::canonicalize(dir).map_err(|e| CliError::io_at("cannot use wedge folder", dir, &e))?;
    write_plan(spec, &dir)?;
    let max_parallel = plan.jobs.or(spec.slurm.max_parallel);
    let path = dir.join(SCRIPT);
    write_atomic(&path, script(spec, &dir, &exe, runs.len(), max_parallel).as_bytes())?;
    let Some(sbatch) = sbatch else {
        if !quiet {
            eprintln!(
                "fireflake: wrote {} ({} tasks); submit it with `sbatch {}`, then gather the runs with \
                 `fireflake wedge collect {}`",
                path.display(),
                runs.len(),
                path.display(),
                dir.display()
            );
        }
        return Ok(());
    };
    let mut cmd = Command::new(&sbatch);
    cmd.arg("--parsable");
    if plan.wait {
        cmd.arg("--wait");
    }
    cmd.arg(&path);
    if !quiet {
        eprintln!(
            "fireflake: submitting {} ({} tasks){}",
            path.display(),
            runs.len(),
            if plan.wait { ", waiting for the array" } else { "" }
        );
    }
    let out = cmd.output().map_err(|e| CliError::io(format!("cannot start `{}`: {e}", sbatch.display())))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let job = stdout.lines().next().unwrap_or("").split(';').next().unwrap_or("").trim().to_owned();
    if job.is_empty() || !job.chars().all(|c| c.is_ascii_digit()) {
        return Err(CliError::io(format!(
            "`sbatch` did not submit the job ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    if !plan.wait {
        if !quiet {
            eprintln!(
                "fireflake: submitted job {job}; logs in {}; when it ends: `fireflake wedge collect {}`",
                dir.join("logs").display(),
                dir.display()
            );
        }
        println!("{job}");
        return Ok(());
    }
    // The array has ended (`sbatch --wait` returns when every task has): what each run's
    // folder says decides, whatever the exit status of sbatch.
    collect::collect(&dir, quiet)?;
    let mut failed = Vec::new();
    for r in runs {
        let i = r.point.index;
        let status = super::status_of(super::read_run_json(&run_dir(&dir, i)).as_ref());
        if status != RunStatus::Done {
            failed.push(format!(
                "\n  run {i:04}: {}; see {}",
                status.word(),
                dir.join("logs").join(format!("slurm-{job}_{i}.log")).display()
            ));
        }
    }
    if failed.is_empty() {
        if !quiet {
            eprintln!("fireflake: job {job}: all {} runs done", runs.len());
        }
        return Ok(());
    }
    let n = failed.len();
    failed.truncate(20);
    if n > 20 {
        failed.push(format!("\n  and {} more", n - 20));
    }
    Err(CliError {
        kind: ErrorKind::RunsFailed,
        message: format!("job {job}: {n} of {} runs failed:{}", runs.len(), failed.concat()),
    })
}
