//! `nebula`: render and export procedural emission nebulae.
//!
//! Glue only: parse the flags, check everything that can be checked before any work starts
//! (parameters, memory, input headers, that the output can be written), run the library, and map
//! every failure to one line on stderr and exit code 2.

mod animate;
mod args;
mod config;
mod jobs;
mod prepared;
mod report;
mod skybox;
mod sysmem;

use std::process::ExitCode;

use clap::error::ErrorKind;
use clap::parser::ValueSource;
use clap::{CommandFactory, FromArgMatches, Parser};

use args::{Cli, Command, ExportCommand};

fn main() -> ExitCode {
    // An interrupted run leaves no partial output: the handler removes open temporary files.
    // (SIGKILL, e.g. from the out-of-memory killer, cannot be caught; memory is checked up front.)
    let _ = ctrlc::set_handler(|| {
        nebula::io::remove_pending();
        eprintln!("\ninterrupted; no partial file left behind");
        std::process::exit(130);
    });
    if let Ok(name) = std::env::var("NEBULA_SIMD") {
        match nebula::sys::simd::Level::from_name(&name) {
            Some(level) => nebula::sys::simd::set_cap(level),
            None => {
                eprintln!("error: NEBULA_SIMD: expected scalar, avx2 or avx512, got {name}");
                return ExitCode::from(2);
            }
        }
    }
    let matches = match Cli::command().try_get_matches() {
        Ok(matches) => matches,
        Err(e) => return clap_failure(e),
    };
    let cli = match Cli::from_arg_matches(&matches) {
        Ok(cli) => cli,
        Err(e) => return clap_failure(e),
    };
    // The flags typed on the command line (not defaulted): what overrides a scene file.
    let given: Vec<String> = matches
        .subcommand()
        .map(|(_, m)| {
            m.ids()
                .filter(|id| m.value_source(id.as_str()) == Some(ValueSource::CommandLine))
                .map(|id| id.to_string())
                .collect()
        })
        .unwrap_or_default();
    let command = match cli.command {
        Some(command) => command,
        // A bare `nebula` renders the default nebula.
        None => match Cli::try_parse_from(["nebula", "render"]) {
            Ok(Cli { command: Some(command) }) => command,
            _ => unreachable!("`nebula render` parses"),
        },
    };
    let result = match command {
        Command::Render(args) => jobs::render(args, &given),
        Command::Export(ExportCommand::Density(args)) => jobs::export_density(args),
        Command::Export(ExportCommand::Emission(args)) => jobs::export_emission(args),
        Command::Export(ExportCommand::Ionization(args)) => jobs::export_ionization(args),
        Command::View(args) => jobs::view(args, &given),
        Command::Skybox(args) => skybox::run(args, &given),
        Command::Animate(args) => animate::run(args, &given),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            eprintln!("error: {failure}");
            ExitCode::from(2)
        }
    }
}

/// Help and version go to stdout with success; every real parse error becomes one line.
fn clap_failure(e: clap::Error) -> ExitCode {
    if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
        let _ = e.print();
        return ExitCode::SUCCESS;
    }
    if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
        let _ = e.print();
        return ExitCode::from(2);
    }
    eprintln!("{}", one_line(&e.to_string()));
    ExitCode::from(2)
}

/// Clap's message without the usage and tips that follow it, on one line.
fn one_line(message: &str) -> String {
    let mut parts = Vec::new();
    for line in message.lines().map(str::trim) {
        if line.starts_with("Usage:") || line.starts_with("For more information") {
            break;
        }
        if !line.is_empty() && !line.starts_with("tip:") {
            parts.push(line);
        }
    }
    parts.join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clap_messages_fold_to_one_line() {
        let text = "error: invalid value 'x' for '--palette <PALETTE>'\n  [possible values: sho, hydrogen]\n\n\
                    For more information, try '--help'.\n";
        assert_eq!(
            one_line(text),
            "error: invalid value 'x' for '--palette <PALETTE>' [possible values: sho, hydrogen]"
        );
    }
}
