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

/// `eprintln!` that cannot fail: a line for stderr, dropped where stderr is gone (a full disk, a
/// closed pipe, a closed terminal), since the run's outcome must not hang on its messages.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}
pub(crate) use say;

fn main() -> ExitCode {
    quiet_wayland_probe();
    report_panics_on_one_line();
    handle_signals();
    if let Err(why) = start_worker_threads() {
        say!("error: {why}");
        return ExitCode::from(2);
    }
    if let Ok(name) = std::env::var("NEBULA_SIMD").map(|n| n.trim().to_string())
        && !name.is_empty()
    {
        match nebula::sys::simd::Level::from_name(&name) {
            Some(level) => nebula::sys::simd::set_cap(level),
            None => {
                say!("error: NEBULA_SIMD: expected scalar, avx2 or avx512, got {}", name.escape_debug());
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
            say!("error: {}", on_one_line(&failure.to_string()));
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

/// The most worker threads a run starts, as a multiple of the cores: far more threads than cores
/// only adds switching (2000 threads on two cores ran 50 times slower, and 100,000 asked for
/// brought a two-core machine to a load of 1,000).
const MOST_THREADS_PER_CORE: usize = 4;

/// Starts rayon's global pool with the threads asked for (`RAYON_NUM_THREADS`, else one a core),
/// at most [`MOST_THREADS_PER_CORE`] a core, and as many of them as the machine lets this process
/// start (a pids cgroup, `ulimit -v`): halved until they start, with a warning, rather than the
/// panic rayon gives when its pool cannot be made lazily.
fn start_worker_threads() -> Result<(), String> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let text = std::env::var("RAYON_NUM_THREADS").unwrap_or_default();
    let asked = match text.trim().parse::<usize>() {
        Ok(0) | Err(_) => {
            if !text.trim().is_empty() && text.trim() != "0" {
                say!(
                    "warning: RAYON_NUM_THREADS={} is not a whole number; it is ignored",
                    text.escape_debug()
                );
            }
            cores
        }
        Ok(n) if n > MOST_THREADS_PER_CORE * cores => {
            let most = MOST_THREADS_PER_CORE * cores;
            say!(
                "warning: RAYON_NUM_THREADS={n} is far more than this machine's {cores} cores; using {most}"
            );
            most
        }
        Ok(n) => n,
    };
    let threads = threads_that_start(asked, |n| probe_threads(n).map_err(|e| e.to_string()))?;
    if threads < asked {
        say!("warning: only {threads} of {asked} worker threads could be started here; running on {threads}");
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .map_err(|e| format!("cannot start {threads} worker threads: {e}"))
}

/// The most threads, from `asked` halving down to 1, that `start` can start; the error of a
/// single one where not even that starts.
fn threads_that_start(asked: usize, start: impl Fn(usize) -> Result<(), String>) -> Result<usize, String> {
    let mut n = asked.max(1);
    loop {
        match start(n) {
            Ok(()) => return Ok(n),
            Err(why) if n == 1 => {
                return Err(format!(
                    "cannot start a worker thread: {why} (a process or memory limit on this machine?)"
                ));
            }
            Err(_) => n /= 2,
        }
    }
}

/// Starts `n` threads, holds them all alive at once, then lets them end and joins them: whether
/// a pool of `n` can exist here. Joined threads have exited, so their slots are free again for
/// the pool itself, or for the next, smaller try.
fn probe_threads(n: usize) -> std::io::Result<()> {
    let mut started = Vec::with_capacity(n);
    let mut failure = Ok(());
    for _ in 0..n {
        // Each waits until its sender is dropped.
        let (hold, held) = std::sync::mpsc::channel::<()>();
        match std::thread::Builder::new().spawn(move || {
            let _ = held.recv();
        }) {
            Ok(handle) => started.push((hold, handle)),
            Err(e) => {
                failure = Err(e);
                break;
            }
        }
    }
    for (hold, handle) in started {
        drop(hold);
        let _ = handle.join();
    }
    failure
}

/// A panic is a bug, but even then the run ends as every failure does: one line on stderr
/// (which still says "panicked", so that tests can tell a bug from a refusal), no partial
/// output left behind, exit code 2.
fn report_panics_on_one_line() {
    std::panic::set_hook(Box::new(|info| {
        let message = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "no message".into());
        let at = info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
        let line = message.lines().map(str::trim).collect::<Vec<_>>().join(" ");
        nebula::io::remove_pending_before_exit();
        say!("error: internal error, panicked{at}: {line}");
        std::process::exit(2);
    }));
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
            // the exit must happen whatever the message does. On a terminal a progress bar may
            // hold the line: the message starts a new one.
            use std::io::{IsTerminal, Write};
            let fresh_line = if std::io::stderr().is_terminal() { "\n" } else { "" };
            let _ = writeln!(std::io::stderr(), "{fresh_line}{name}; no partial file left behind");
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
                say!("error: cannot write the help to stdout: {why}");
                ExitCode::from(2)
            }
        };
    }
    if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
        let _ = e.print();
        return ExitCode::from(2);
    }
    say!("{}", one_line(&e.to_string()));
    ExitCode::from(2)
}

/// A message as one line whatever it quotes: a file name or value holding a newline or another
/// control character shows it escaped (`\n`), as Rust writes it.
fn on_one_line(message: &str) -> String {
    message
        .chars()
        .map(|c| if c.is_control() { c.escape_default().to_string() } else { c.to_string() })
        .collect()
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
    fn a_quoted_newline_keeps_the_message_on_one_line() {
        assert_eq!(on_one_line("-o a\nb.png: No such file"), "-o a\\nb.png: No such file");
        assert_eq!(on_one_line("tab\there, bell\u{7}"), "tab\\there, bell\\u{7}");
        assert_eq!(on_one_line("plain, é and 光"), "plain, é and 光");
    }

    #[test]
    fn worker_threads_are_halved_until_they_start() {
        let fits = |most: usize| move |n: usize| if n <= most { Ok(()) } else { Err("EAGAIN".to_string()) };
        assert_eq!(threads_that_start(8, fits(8)), Ok(8));
        assert_eq!(threads_that_start(64, fits(6)), Ok(4));
        assert_eq!(threads_that_start(3, fits(1)), Ok(1));
        assert_eq!(threads_that_start(0, fits(1)), Ok(1));
        let none = threads_that_start(16, fits(0)).unwrap_err();
        assert!(none.starts_with("cannot start a worker thread: EAGAIN"), "{none}");
        // Real threads: a few start anywhere.
        assert!(probe_threads(3).is_ok());
    }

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
