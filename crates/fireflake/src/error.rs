//! The errors of the command, each with its exit code.

use std::fmt;
use std::path::Path;

/// What went wrong, which decides the exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// The command line was wrong (exit 2; clap's own errors exit 2 as well).
    Usage,
    /// The scene could not be parsed or has problems (exit 3).
    InvalidScene,
    /// A file or folder could not be read or written (exit 4).
    Io,
    /// The simulation diverged (exit 5).
    Diverged,
    /// Some runs of a wedge failed (exit 6); the message names them.
    RunsFailed,
    /// Stopped by Ctrl-C (exit 130, as a shell reports SIGINT).
    Interrupted,
}

impl ErrorKind {
    /// The process exit code of this kind of failure.
    #[must_use]
    pub fn exit_code(self) -> u8 {
        match self {
            ErrorKind::Usage => 2,
            ErrorKind::InvalidScene => 3,
            ErrorKind::Io => 4,
            ErrorKind::Diverged => 5,
            ErrorKind::RunsFailed => 6,
            ErrorKind::Interrupted => 130,
        }
    }
}

/// A failure of a command: its kind and a message for the user (possibly several
/// lines).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CliError {
    /// Decides the exit code.
    pub kind: ErrorKind,
    /// What happened and, where possible, how to fix it.
    pub message: String,
}

impl CliError {
    /// A usage error (exit 2).
    #[must_use]
    pub fn usage(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::Usage, message: message.into() }
    }

    /// An invalid scene (exit 3).
    #[must_use]
    pub fn scene(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::InvalidScene, message: message.into() }
    }

    /// An I/O failure (exit 4).
    #[must_use]
    pub fn io(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::Io, message: message.into() }
    }

    /// An I/O failure on `path`, naming it and the operating system's reason.
    #[must_use]
    pub fn io_at(what: &str, path: &Path, err: &std::io::Error) -> Self {
        Self::io(format!("{what} `{}`: {}", path.display(), io_reason(err)))
    }

    /// Stopped by Ctrl-C after a whole frame (exit 130).
    #[must_use]
    pub fn interrupted(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::Interrupted, message: message.into() }
    }

    /// The simulation diverged (exit 5).
    #[must_use]
    pub fn diverged(message: impl Into<String>) -> Self {
        Self { kind: ErrorKind::Diverged, message: message.into() }
    }
}

/// The operating system's reason without Rust's ` (os error N)` suffix.
fn io_reason(err: &std::io::Error) -> String {
    let s = err.to_string();
    match s.find(" (os error") {
        Some(k) => s[..k].to_owned(),
        None => s,
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for CliError {}

/// The result of a command.
pub type CliResult<T> = Result<T, CliError>;
