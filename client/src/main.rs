//! `motion-cli`: the command line of the motion-cueing client.
//!
//! - `motion-cli stream --input FILE.csv` streams a maneuver to a server and writes the commands;
//! - `motion-cli bridge flightgear|xplane` streams a running FlightGear or X-Plane through a
//!   session;
//! - `motion-cli sessions list|show|download|replay|compare` asks the REST API (`--rest`) about
//!   past sessions;
//! - `motion-cli campaign …` runs an experiment campaign (REST, and the session transport to fly
//!   a run);
//! - `motion-cli plot FILE.mcap|SESSION_ID --out cues.svg|cues.png` draws a recorded session's
//!   cues and platform motion against its limits (a session id's recording comes over REST).
//!
//! - `motion-cli completions SHELL` and `motion-cli man` print a shell completion script and the
//!   manual page.
//!
//! `stream`, `bridge` (and `campaign fly`) go over gRPC (`--server`) or, with `--transport zenoh`, over
//! Zenoh (`--zenoh-connect`); everything else asks the REST API (`--rest`). With `--auth-token`
//! (or `MOTION_AUTH_TOKEN`) every call carries the server's token.

mod cli;

use anyhow::Context as _;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "motion-cli",
    version,
    about = "Client of the motion-cueing service"
)]
struct Cli {
    /// The server.
    #[arg(
        long,
        global = true,
        env = "MOTION_SERVER",
        default_value = "http://127.0.0.1:50051"
    )]
    server: String,
    /// The transport: gRPC to `--server`, or Zenoh to `--zenoh-connect`.
    #[arg(
        long,
        global = true,
        env = "MOTION_TRANSPORT",
        value_enum,
        default_value = "grpc"
    )]
    transport: cli::Transport,
    /// The Zenoh endpoint of the server (or a router), with `--transport zenoh`.
    #[arg(
        long,
        global = true,
        env = "MOTION_ZENOH_SERVER",
        default_value = motion_client::zenoh::DEFAULT_ENDPOINT
    )]
    zenoh_connect: String,
    /// The server's REST API, for `sessions` and `plot SESSION_ID`.
    #[arg(long, global = true, env = "MOTION_REST", default_value = motion_client::rest::DEFAULT_URL)]
    rest: String,
    /// The token of a server started with `--auth-token` (REST, gRPC and Zenoh).
    #[arg(long, global = true, env = "MOTION_AUTH_TOKEN", hide_env_values = true)]
    auth_token: Option<String>,
    /// The certificate authority (PEM) that signed a TLS server's certificate: for `https://`
    /// gRPC and REST URLs and `tls/` Zenoh endpoints.
    #[arg(long, global = true, env = "MOTION_TLS_CA")]
    tls_ca: Option<std::path::PathBuf>,
    /// On an error, also print where it was made (a backtrace).
    #[arg(long, global = true)]
    backtrace: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Stream a maneuver (CSV) through a new session and report how it went.
    Stream(Box<cli::stream::StreamArgs>),
    /// Stream a running simulator (FlightGear, X-Plane) through a new session.
    Bridge {
        #[command(subcommand)]
        simulator: cli::bridge::BridgeCommand,
    },
    /// Past and running sessions over the REST API: list, show, download, replay, compare.
    Sessions {
        #[command(subcommand)]
        action: cli::sessions::SessionsCommand,
    },
    /// Experiment campaigns over the REST API: create, add conditions, pilots and tasks, plan,
    /// fly a pilot's next run, rate it, results.
    Campaign {
        #[command(subcommand)]
        action: cli::campaign::CampaignCommand,
    },
    /// Plot a recorded session: vehicle vs simulated cues, platform DOFs and legs vs limits.
    Plot(cli::plot::PlotArgs),
    /// Print a shell completion script, e.g. `motion-cli completions bash >
    /// ~/.local/share/bash-completion/completions/motion-cli`.
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
    /// Print the manual page (roff), e.g. `motion-cli man > ~/.local/share/man/man1/motion-cli.1`.
    Man,
}

fn main() -> std::process::ExitCode {
    // SAFETY: first thing in `main`, before any other thread exists (the runtime and every
    // worker start later), so nothing reads the environment concurrently.
    #[allow(unsafe_code)]
    unsafe {
        motion_client::zenoh::runtimes_by_default()
    };
    let cli = Cli::parse();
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

/// Makes every error record where it was made, for `--backtrace`.
#[allow(unsafe_code)]
fn capture_backtraces() {
    // SAFETY: called first thing in `main`, before any other thread exists (the runtime and
    // every worker start later), so nothing reads the environment concurrently.
    unsafe { std::env::set_var("RUST_LIB_BACKTRACE", "1") };
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Completions { shell } => {
            use clap::CommandFactory as _;
            let mut command = Cli::command();
            command.set_bin_name("motion-cli");
            command.build();
            clap_complete::Generator::try_generate(&shell, &command, &mut std::io::stdout())?;
            return Ok(());
        }
        Command::Man => {
            use clap::CommandFactory as _;
            clap_mangen::Man::new(Cli::command()).render(&mut std::io::stdout())?;
            return Ok(());
        }
        _ => {}
    }
    let runtime = tokio::runtime::Runtime::new()?;
    let target = cli::Target {
        transport: cli.transport,
        server: cli.server,
        zenoh_connect: cli.zenoh_connect,
        auth_token: cli.auth_token.clone(),
        tls_ca: cli.tls_ca.clone(),
    };
    let rest = match &cli.tls_ca {
        Some(ca) => motion_client::rest::RestClient::with_ca(
            &cli.rest,
            cli.auth_token.as_deref(),
            &std::fs::read(ca).with_context(|| format!("reading {}", ca.display()))?,
        )?,
        None => motion_client::rest::RestClient::new(&cli.rest, cli.auth_token.as_deref()),
    };
    runtime.block_on(async move {
        match cli.command {
            Command::Stream(args) => cli::stream::run(&target, *args).await,
            Command::Bridge { simulator } => cli::bridge::run(&target, simulator).await,
            Command::Sessions { action } => cli::sessions::run(&rest, action).await,
            Command::Campaign { action } => cli::campaign::run(&rest, &target, action).await,
            Command::Plot(args) => cli::plot::run(&rest, &args).await,
            Command::Completions { .. } | Command::Man => Ok(()),
        }
    })
}
