//! `motion-server serve` (the default command): serve gRPC, the REST API and Zenoh until Ctrl-C
//! or SIGTERM, then park every session, finish the recordings and close the database.
//!
//! The flags are read here; how they merge with the `--config` file and the defaults, and what
//! may be exposed beyond loopback, is [`motion_server::settings`].

use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::Context as _;
use motion_server::settings::{ServeOptions, Settings};

/// `serve`'s options (the defaults are [`motion_server::settings`]'s).
#[derive(clap::Args, Default)]
pub struct ServeArgs {
    /// gRPC listen address [default: 127.0.0.1:50051].
    #[arg(long, env = "MOTION_GRPC_ADDR")]
    grpc_addr: Option<SocketAddr>,
    /// REST listen address (the API under /api/v1) [default: 127.0.0.1:8080].
    #[arg(long, env = "MOTION_HTTP_ADDR")]
    http_addr: Option<SocketAddr>,
    /// Require `Authorization: Bearer TOKEN` on the REST API and the gRPC service.
    #[arg(long, env = "MOTION_AUTH_TOKEN", hide_env_values = true)]
    auth_token: Option<String>,
    /// Sessions running at most; more are refused with RESOURCE_EXHAUSTED [default: 64].
    #[arg(long, env = "MOTION_MAX_SESSIONS")]
    max_sessions: Option<usize>,
    /// Serve on addresses other than loopback without a token (or Zenoh on them at all).
    #[arg(long, env = "MOTION_ALLOW_REMOTE_WITHOUT_AUTH")]
    allow_remote_without_auth: bool,
    /// A host name the REST API answers to besides localhost, the loopback addresses and its
    /// own address (the `Host` header; DNS rebinding is refused), repeatable.
    #[arg(
        long = "allowed-host",
        env = "MOTION_ALLOWED_HOSTS",
        value_delimiter = ','
    )]
    allowed_hosts: Vec<String>,
    /// TLS certificate chain (PEM) for gRPC, the REST API and Zenoh's tls/ endpoints.
    #[arg(long, env = "MOTION_TLS_CERT")]
    tls_cert: Option<PathBuf>,
    /// The certificate's private key (PEM).
    #[arg(long, env = "MOTION_TLS_KEY")]
    tls_key: Option<PathBuf>,
    /// Where the database and recordings live [default: ./motion-data].
    #[arg(long, env = "MOTION_DATA_DIR")]
    data_dir: Option<PathBuf>,
    /// Zenoh endpoint to listen on, repeatable [default: tcp/127.0.0.1:7447].
    #[arg(long, env = "MOTION_ZENOH_LISTEN", value_delimiter = ',')]
    zenoh_listen: Vec<String>,
    /// Zenoh endpoint to connect to (a router or peer), repeatable.
    #[arg(long, env = "MOTION_ZENOH_CONNECT", value_delimiter = ',')]
    zenoh_connect: Vec<String>,
    /// A Zenoh JSON5 configuration file (multicast scouting is turned off whatever it says).
    #[arg(long, env = "MOTION_ZENOH_CONFIG")]
    zenoh_config: Option<PathBuf>,
    /// Serve the running sessions to Foxglove's app over its WebSocket protocol on this
    /// address (loopback; off unless given), e.g. 127.0.0.1:8765.
    #[arg(long, env = "MOTION_FOXGLOVE_ADDR")]
    foxglove_addr: Option<SocketAddr>,
    /// Do not join Zenoh.
    #[arg(long, env = "MOTION_NO_ZENOH", conflicts_with_all = ["zenoh_listen", "zenoh_connect", "zenoh_config"])]
    no_zenoh: bool,
    /// A TOML file with `grpc_addr`, `http_addr`, `data_dir`, `zenoh_listen`, `zenoh_connect`,
    /// `zenoh_config`, `no_zenoh`, `auth_token`, `max_sessions`, `allow_remote_without_auth`,
    /// `allowed_hosts`, `tls_cert`, `tls_key` and `foxglove_addr`; flags and the environment
    /// win.
    #[arg(long, env = "MOTION_CONFIG")]
    config: Option<PathBuf>,
}

impl ServeArgs {
    /// What the flags (and their variables) say, and the `--config` file they name.
    fn into_options(self) -> (ServeOptions, Option<PathBuf>) {
        let list = |l: Vec<String>| (!l.is_empty()).then_some(l);
        let flags = ServeOptions {
            grpc_addr: self.grpc_addr,
            http_addr: self.http_addr,
            data_dir: self.data_dir,
            zenoh_listen: list(self.zenoh_listen),
            zenoh_connect: list(self.zenoh_connect),
            zenoh_config: self.zenoh_config,
            no_zenoh: self.no_zenoh.then_some(true),
            auth_token: self.auth_token,
            max_sessions: self.max_sessions,
            allow_remote_without_auth: self.allow_remote_without_auth.then_some(true),
            allowed_hosts: list(self.allowed_hosts),
            tls_cert: self.tls_cert,
            tls_key: self.tls_key,
            foxglove_addr: self.foxglove_addr,
        };
        (flags, self.config)
    }
}

/// Serves until Ctrl-C or SIGTERM.
pub fn run(args: ServeArgs) -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        // A log that cannot be written (stderr closed: a pipe whose reader went away) is lost;
        // by default the subscriber says so with `eprintln!`, which panics on that same stderr,
        // in whatever task logged: every session's open failed so.
        .log_internal_errors(false)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"))
                // Zenoh logs its whole configuration at debug level, the token (its user
                // password) included: never below info there.
                .add_directive(
                    "zenoh::api::session=info"
                        .parse()
                        .context("the log filter for Zenoh")?,
                ),
        )
        .init();
    let (flags, config) = args.into_options();
    let file = match &config {
        Some(path) => ServeOptions::from_file(path)?,
        None => ServeOptions::default(),
    };
    let settings = Settings::resolve(flags, file)?;
    // The user said the network is trusted: say loudly what that means, on stderr and in the log.
    for what in settings.check_exposure()? {
        eprintln!("WARNING --allow-remote-without-auth: {what}");
        tracing::warn!("--allow-remote-without-auth: {what}");
    }
    let Settings {
        grpc_addr,
        http_addr,
        data_dir,
        zenoh,
        auth_token,
        max_sessions,
        allowed_hosts,
        tls,
        foxglove_addr,
        allow_remote_without_auth: _,
    } = settings;
    let runtime = tokio::runtime::Runtime::new().context("starting the runtime")?;
    runtime.block_on(async {
        let grpc = bind(grpc_addr, "gRPC").await?;
        let http = bind(http_addr, "the REST API").await?;
        let options = motion_server::server::Options {
            grpc,
            http: Some(http),
            zenoh,
            auth_token,
            max_sessions,
            allowed_hosts,
            tls,
            foxglove: foxglove_addr,
        };
        motion_server::server::run_with(&data_dir, options, shutdown_signal()).await?;
        Ok(())
    })
}

async fn bind(addr: SocketAddr, what: &str) -> anyhow::Result<tokio::net::TcpListener> {
    tokio::net::TcpListener::bind(addr)
        .await
        .with_context(|| format!("binding {what} on {addr}"))
}

/// Resolves on Ctrl-C or SIGTERM.
async fn shutdown_signal() {
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(e) => {
                tracing::warn!("cannot listen for SIGTERM: {e}");
                std::future::pending::<()>().await;
            }
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        () = terminate => {}
    }
}
