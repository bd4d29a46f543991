//! `motion-server`: the motion-cueing service's command line.
//!
//! - `motion-server serve` (the default: `motion-server --grpc-addr …` serves too) serves gRPC
//!   and Zenoh until Ctrl-C or SIGTERM, then parks every session, finishes the recordings and
//!   closes the database.
//! - `motion-server presets` lists every preset; `motion-server presets show NAME` prints one as
//!   TOML that can be saved, edited and passed back with `--cueing FILE.toml` / `--platform`.
//! - `motion-server replay --input FILE.csv|SESSION.mcap --out OUT.csv` runs logged vehicle states
//!   (or a session's recording, through its own configurations by default) through a washout and
//!   platform offline, writes the commands and the fidelity report;
//! - `motion-server compare --input SESSION.mcap --cueing A --cueing B` replays one recording
//!   through its own washout and others and prints their fidelity side by side.
//! - `motion-server completions SHELL` and `motion-server man` print a shell completion script
//!   and the manual page.
//!
//! Each command lives in its own module under `cli/`.

mod cli;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "motion-server",
    version,
    about = "Networked motion-cueing service",
    long_about = "Networked motion-cueing service. With no command it serves, taking the \
                  options of `serve` (`motion-server --grpc-addr ADDR` is `motion-server serve \
                  --grpc-addr ADDR`)."
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// On an error, also print where it was made (a backtrace).
    #[arg(long, global = true)]
    backtrace: bool,
}

impl Cli {
    /// The command line, `serve` understood when options come without a command: only `serve`
    /// reads its options (and their `MOTION_*` variables), so a bad one never stops `presets`.
    fn parse_serving_by_default() -> Self {
        use clap::CommandFactory as _;
        let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
        if args.is_empty() {
            return Self::parse();
        }
        let command = Self::command();
        let names: Vec<&str> = command
            .get_subcommands()
            .map(|c| c.get_name())
            .chain(["help"])
            .collect();
        let named = args[1..]
            .iter()
            .any(|a| a.to_str().is_some_and(|a| names.contains(&a)));
        // Help and version are the program's own; anything else, nothing included, is serving
        // (so a bare `motion-server` reads `serve`'s `MOTION_*` variables too).
        let asks_about_us = args[1..]
            .iter()
            .any(|a| matches!(a.to_str(), Some("-h" | "--help" | "-V" | "--version")));
        if named || asks_about_us {
            return Self::parse_from(args);
        }
        let mut serving = vec![args[0].clone(), "serve".into()];
        serving.extend(args[1..].iter().cloned());
        Self::parse_from(serving)
    }
}

#[derive(Subcommand)]
enum Command {
    /// Serve the motion-cueing service (the default).
    Serve(cli::serve::ServeArgs),
    /// List the presets, or print one as TOML.
    Presets {
        #[command(subcommand)]
        action: Option<cli::presets::PresetsAction>,
    },
    /// Replay vehicle states from a CSV file or a recording offline and write the platform commands.
    Replay(cli::replay::ReplayArgs),
    /// Replay one recording through several washouts and compare their fidelity side by side.
    Compare(cli::compare::CompareArgs),
    /// Search a washout's parameters on recorded or CSV maneuvers and write the tuned TOML.
    Tune(cli::tune::TuneArgs),
    /// Print a shell completion script, e.g. `motion-server completions bash >
    /// ~/.local/share/bash-completion/completions/motion-server`.
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
    /// Print the manual page (roff), e.g. `motion-server man > ~/.local/share/man/man1/motion-server.1`.
    Man,
}

fn main() -> std::process::ExitCode {
    zenoh_runtimes_by_default();
    let cli = Cli::parse_serving_by_default();
    // Not while serving: a server keeps its default of errors, never signals.
    if !matches!(cli.command, None | Some(Command::Serve(_))) {
        quiet_on_closed_stdout();
    }
    if cli.backtrace {
        capture_backtraces();
    }
    let backtrace = cli.backtrace;
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // A reader that stopped reading (`| head`) is no error of ours.
        Err(e)
            if e.downcast_ref::<std::io::Error>()
                .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            // One line, the causes after the context (`RUST_BACKTRACE` alone adds nothing).
            eprintln!("error: {e:#}");
            if backtrace {
                eprintln!("{}", e.backtrace());
            }
            std::process::ExitCode::FAILURE
        }
    }
}

/// A closed standard output (`motion-server presets | head`) ends an offline command quietly, as
/// it does a C tool, instead of `println!` panicking: `SIGPIPE` back to its default. Only for
/// commands that open no socket (a socket written with `writev` raises the signal too); the
/// server itself keeps it ignored.
#[allow(unsafe_code)]
fn quiet_on_closed_stdout() {
    #[cfg(unix)]
    // SAFETY: sets a signal's disposition to its default; no handler of ours is involved.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Zenoh's runtimes as [`motion_server::zenoh::RUNTIMES`] has them, unless `ZENOH_RUNTIME`
/// already says how.
#[allow(unsafe_code)]
fn zenoh_runtimes_by_default() {
    if std::env::var_os(zenoh_runtime::ZENOH_RUNTIME_ENV).is_none() {
        // SAFETY: called first thing in `main`, before any other thread exists (the runtime and
        // every worker start later), so nothing reads the environment concurrently.
        unsafe {
            std::env::set_var(
                zenoh_runtime::ZENOH_RUNTIME_ENV,
                motion_server::zenoh::RUNTIMES,
            )
        };
    }
}

/// Makes every error record where it was made, for `--backtrace`.
#[allow(unsafe_code)]
fn capture_backtraces() {
    // SAFETY: called first thing in `main`, before any other thread exists (the runtime and
    // every worker start later), so nothing reads the environment concurrently.
    unsafe { std::env::set_var("RUST_LIB_BACKTRACE", "1") };
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        // Not reached from the command line (`parse_serving_by_default` names `serve`).
        None => cli::serve::run(cli::serve::ServeArgs::default()),
        Some(Command::Serve(args)) => cli::serve::run(args),
        Some(Command::Presets { action }) => cli::presets::run(action),
        Some(Command::Replay(args)) => cli::replay::run(&args),
        Some(Command::Compare(args)) => cli::compare::run(&args),
        Some(Command::Tune(args)) => cli::tune::run(&args),
        Some(Command::Completions { shell }) => {
            use clap::CommandFactory as _;
            let mut command = Cli::command();
            command.set_bin_name("motion-server");
            command.build();
            clap_complete::Generator::try_generate(&shell, &command, &mut std::io::stdout())?;
            Ok(())
        }
        Some(Command::Man) => {
            use clap::CommandFactory as _;
            clap_mangen::Man::new(Cli::command()).render(&mut std::io::stdout())?;
            Ok(())
        }
    }
}
