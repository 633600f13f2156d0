//! The `sigmatask` command line: a thin shell over the library.

#![forbid(unsafe_code)]

use clap::{Parser, Subcommand};
use sigmatask::diagnostic::{self, Style};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "sigmatask",
    version,
    about = "Robotic assembly under uncertainty"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Parse and check task files; print every diagnostic.
    ///
    /// Exit status: 0 when every file is clean, 1 when any has errors, 2 when
    /// a file cannot be read.
    Check {
        /// The task files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Check { files } => check(&files),
    }
}

fn check(files: &[PathBuf]) -> ExitCode {
    let style = if std::io::stdout().is_terminal() {
        Style::Colour
    } else {
        Style::Plain
    };
    let width = 100;
    let (mut errors, mut warnings, mut failed_files, mut unreadable) = (0, 0, 0, 0);
    for file in files {
        let source = match std::fs::read_to_string(file) {
            Ok(source) => source,
            Err(error) => {
                eprintln!("error: cannot read {}: {error}", file.display());
                unreadable += 1;
                continue;
            }
        };
        let compiled = sigmatask::compile(&source, Some(file));
        let name = file.display().to_string();
        print!(
            "{}",
            diagnostic::render(&compiled.diagnostics, &name, &source, style, width)
        );
        let file_errors = compiled.diagnostics.iter().filter(|d| d.is_error()).count();
        errors += file_errors;
        warnings += compiled.diagnostics.len() - file_errors;
        if file_errors > 0 {
            failed_files += 1;
        }
    }
    let checked = files.len() - unreadable;
    let plural = |n: usize, word: &str| format!("{n} {word}{}", if n == 1 { "" } else { "s" });
    println!(
        "checked {}: {}, {}{}",
        plural(checked, "file"),
        plural(errors, "error"),
        plural(warnings, "warning"),
        if unreadable > 0 {
            format!(", {} unreadable", plural(unreadable, "file"))
        } else {
            String::new()
        }
    );
    if unreadable > 0 {
        ExitCode::from(2)
    } else if failed_files > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}
