//! The `fireflake` command. `fireflake --help` lists the commands and exit codes.

use std::process::ExitCode;

use clap::Parser;
use fireflake::cli::{Cli, execute};

fn main() -> ExitCode {
    let mut args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    let cli = match Cli::try_parse_from(&args) {
        Ok(c) if c.command.is_none() => {
            // No command: `run` with its defaults (global flags kept).
            args.push("run".into());
            match Cli::try_parse_from(&args) {
                Ok(c) => c,
                Err(e) => e.exit(),
            }
        }
        Ok(c) => c,
        Err(e) => e.exit(),
    };
    match execute(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if !e.message.is_empty() {
                eprintln!("error: {e}");
            }
            ExitCode::from(e.kind.exit_code())
        }
    }
}
