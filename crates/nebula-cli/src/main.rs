//! `nebula`: render and export procedural emission nebulae.
//!
//! Glue only: parse the flags, check everything that can be checked before any work starts
//! (parameters, memory, input headers, that the output can be written), run the library, and map
//! every failure to one line on stderr and exit code 2.

mod animate;
mod args;
mod config;
mod jobs;
mod report;
mod skybox;

use std::process::ExitCode;

use clap::error::ErrorKind;
use clap::parser::ValueSource;
use clap::{CommandFactory, FromArgMatches, Parser};

use args::{Cli, Command, ExportCommand};

fn main() -> ExitCode {
    quiet_wayland_probe();
    handle_signals();
    warn_about_threads();
    if let Ok(name) = std::env::var("NEBULA_SIMD").map(|n| n.trim().to_string())
        && !name.is_empty()
    {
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

/// Mesa's Vulkan device-select layer looks for a Wayland compositor when the adapters are listed,
/// and with no `XDG_RUNTIME_DIR` libwayland prints "error: XDG_RUNTIME_DIR is invalid" for
/// every try: noise for a headless render, where no compositor can be found anyway. There the
/// layer is turned off (`NODEVICE_SELECT`, its documented switch). It must run before any thread
/// starts, as setting the environment is only sound then.
fn quiet_wayland_probe() {
    let set = |name: &str| std::env::var_os(name).is_some_and(|v| !v.is_empty());
    let runtime_dir = std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| std::path::Path::new(&d).is_dir());
    if !runtime_dir && !set("WAYLAND_DISPLAY") && !set("WAYLAND_SOCKET") && !set("NODEVICE_SELECT") {
        // SAFETY: called first in main, while this is the only thread.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}

/// Rayon takes `RAYON_NUM_THREADS` as given; far more threads than cores only adds switching
/// (2000 threads on two cores ran 50 times slower), and a value it cannot read is ignored.
fn warn_about_threads() {
    let Ok(text) = std::env::var("RAYON_NUM_THREADS") else { return };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    match text.trim().parse::<usize>() {
        Ok(n) if n > 4 * cores => eprintln!(
            "warning: RAYON_NUM_THREADS={n} is far more than this machine's {cores} cores; it runs slower, not faster"
        ),
        Err(_) if !text.trim().is_empty() => {
            eprintln!("warning: RAYON_NUM_THREADS={text} is not a whole number; it is ignored")
        }
        _ => {}
    }
}

/// An interrupted run leaves no partial output and exits with the shell's code for the signal,
/// 128 + its number: 130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP. Unfinished outputs are
/// anonymous files that vanish with the process, or named ones that the handler removes; SIGKILL
/// cannot be caught, but leaves only anonymous files, which the kernel frees.
fn handle_signals() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else {
        return;
    };
    std::thread::spawn(move || {
        if let Some(signal) = signals.forever().next() {
            nebula::io::remove_pending_before_exit();
            let name = match signal {
                SIGINT => "interrupted",
                SIGTERM => "terminated",
                _ => "hung up",
            };
            // Not eprintln!, which panics where stderr is gone (a closed terminal after SIGHUP):
            // the exit must happen whatever the message does.
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "\n{name}; no partial file left behind");
            std::process::exit(128 + signal);
        }
    });
}

/// Help and version go to stdout with success (or exit 2 if stdout cannot take them); every real
/// parse error becomes one line.
fn clap_failure(e: clap::Error) -> ExitCode {
    if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
        use std::io::Write;
        let written = write!(std::io::stdout(), "{}", e.render()).and_then(|()| std::io::stdout().flush());
        return match written {
            Ok(()) => ExitCode::SUCCESS,
            Err(why) => {
                eprintln!("error: cannot write the help to stdout: {why}");
                ExitCode::from(2)
            }
        };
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
