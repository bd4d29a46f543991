//! Serving: `run(data_dir, listener, zenoh, shutdown)` in the style of mini-redis — the caller
//! binds gRPC (and says how to join Zenoh, if at all), `run` serves until `shutdown` resolves,
//! then parks every session, finishes their recordings, leaves Zenoh and closes the database
//! before returning. [`run_with`] also serves the REST API on a bound listener and requires a
//! token ([`Options`]).

use std::future::Future;
use std::path::Path;
use std::sync::Arc;

use motion_proto::v1::motion_cueing_server::MotionCueingServer;
use tokio::net::TcpListener;

use crate::auth::AuthToken;
use crate::grpc::Service;
use crate::grpc::coalesce::Coalesced;
use crate::session_store::{StorageError, Store};
use crate::sessions::Registry;
use crate::tls::{TlsFiles, TlsListener};
use crate::zenoh::ZenohTransport;

/// How long the REST API's open connections may take to finish once the shutdown began.
const HTTP_SHUTDOWN_GRACE: std::time::Duration = std::time::Duration::from_secs(5);

/// Why serving stopped.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// Another server serves the data directory.
    #[error(transparent)]
    DataDir(#[from] crate::data_lock::LockError),
    /// The database could not be opened.
    #[error(transparent)]
    Storage(#[from] StorageError),
    /// gRPC reflection could not be built from the descriptor sets.
    #[error("building gRPC reflection: {0}")]
    Reflection(String),
    /// The gRPC server failed.
    #[error("gRPC server: {0}")]
    Transport(String),
    /// Zenoh could not be joined.
    #[error(transparent)]
    Zenoh(#[from] crate::zenoh::ZenohError),
    /// Zenoh's credentials could not be set up.
    #[error(transparent)]
    ZenohConfig(crate::zenoh::ZenohConfigError),
    /// TLS could not be set up.
    #[error("TLS: {0}")]
    Tls(#[from] crate::tls::TlsError),
    /// The campaign runs of sessions that ended while the server was down could not be settled.
    #[error("settling campaign runs: {0}")]
    Campaigns(#[from] crate::campaigns::store::CampaignError),
    /// The Foxglove server could not start.
    #[error(transparent)]
    Foxglove(#[from] crate::foxglove::live::FoxgloveError),
}

/// The HTTP/2 flow-control window of one gRPC stream, bytes: what a client may send ahead of
/// what its session has read. A session that does not read for a while (blocked on a client
/// that reads no command, or parking) holds at most this much of its stream unread.
const STREAM_WINDOW_BYTES: u32 = 8 * 1024;

/// The window of a whole connection, bytes. h2 ends a connection (GOAWAY `ENHANCE_YOUR_CALM`,
/// every stream on it) once the small DATA frames it holds unread cost more than half of it (at
/// most 249 bytes of budget per frame). One stream's window of the smallest state messages
/// (7 bytes a frame: 1170 frames, 291 KB of budget) then takes 1/110 of the budget: more
/// streams than the server runs sessions must stall at once before any of them is ended. Only
/// the streams' windows are ever held, so this is a budget, not memory.
const CONNECTION_WINDOW_BYTES: u32 = 64 * 1024 * 1024;

/// How often the server checks that its storage can take sessions, for gRPC health (the REST
/// health resource checks when asked, see [`Registry::storage_health`]).
const STORAGE_CHECK_INTERVAL: std::time::Duration = std::time::Duration::from_secs(2);

/// Keeps gRPC health of `motion.v1.MotionCueing` to what the storage allows: NOT_SERVING while
/// sessions cannot be stored (an open would fail), SERVING again once they can. Checks every
/// [`STORAGE_CHECK_INTERVAL`] and follows every other check (a REST health request). Reports
/// only while `open` holds true: at shutdown the server says NOT_SERVING for good.
async fn report_storage(
    registry: Arc<Registry>,
    reporter: tonic_health::server::HealthReporter,
    open: Arc<tokio::sync::Mutex<bool>>,
) {
    let mut found = registry.storage_changes();
    let mut ticker = tokio::time::interval(STORAGE_CHECK_INTERVAL);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // Serving was reported at start.
    let mut serving = true;
    loop {
        tokio::select! {
            _ = ticker.tick() => {
                let _ = registry.storage_health().await;
            }
            changed = found.changed() => {
                if changed.is_err() {
                    return;
                }
            }
        }
        let storage = found.borrow_and_update().clone();
        if storage.is_ok() == serving {
            continue;
        }
        let open = open.lock().await;
        if !*open {
            return;
        }
        match &storage {
            Ok(()) => {
                tracing::info!(
                    "storage usable again: sessions can be opened (gRPC health SERVING)"
                );
                reporter.set_serving::<MotionCueingServer<Service>>().await;
            }
            Err(why) => {
                tracing::error!(
                    "storage unusable, sessions cannot be opened (gRPC health NOT_SERVING): {why}"
                );
                reporter
                    .set_not_serving::<MotionCueingServer<Service>>()
                    .await;
            }
        }
        serving = storage.is_ok();
    }
}

/// Serves gRPC on `listener` (and Zenoh with `zenoh`, unless `None`) with data in `data_dir`
/// until `shutdown` resolves; no REST API, no token.
pub async fn run(
    data_dir: &Path,
    listener: TcpListener,
    zenoh: Option<zenoh::Config>,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), ServeError> {
    let options = Options {
        grpc: listener,
        http: None,
        zenoh,
        auth_token: None,
        max_sessions: crate::sessions::MAX_SESSIONS,
        allowed_hosts: Vec::new(),
        tls: None,
        foxglove: None,
    };
    run_with(data_dir, options, shutdown).await
}

/// What a server serves on.
pub struct Options {
    /// gRPC.
    pub grpc: TcpListener,
    /// The REST API, if any.
    pub http: Option<TcpListener>,
    /// How to join Zenoh, if at all.
    pub zenoh: Option<zenoh::Config>,
    /// The token the REST API and the gRPC service require, if any.
    pub auth_token: Option<AuthToken>,
    /// Sessions running at most (1 to [`crate::sessions::MAX_SESSIONS_LIMIT`]); more are
    /// refused with `RESOURCE_EXHAUSTED`.
    pub max_sessions: usize,
    /// Host names the REST API answers besides the loopback names and its own address
    /// ([`crate::http::host`]).
    pub allowed_hosts: Vec<String>,
    /// TLS on gRPC, the REST API and Zenoh's `tls/` endpoints, if any.
    pub tls: Option<TlsFiles>,
    /// Where to serve the running sessions to Foxglove ([`crate::foxglove::live`]), if at all.
    pub foxglove: Option<std::net::SocketAddr>,
}

/// The gRPC server as this one is built, before TLS and services: its HTTP/2 windows (the
/// capacity benchmark's echo floor is served with it too, so the two differ by the service alone).
pub fn grpc_builder() -> tonic::transport::Server {
    tonic::transport::Server::builder()
        .initial_stream_window_size(Some(STREAM_WINDOW_BYTES))
        .initial_connection_window_size(Some(CONNECTION_WINDOW_BYTES))
}

/// The gRPC listener's connections as accepted, each with `TCP_NODELAY`: a command is a few
/// hundred bytes, which Nagle's algorithm would hold back until the client's delayed ACK (about
/// 40 ms on Linux) whenever an earlier one is still unacknowledged. (tonic's own `tcp_nodelay`
/// setting applies only to the listeners it binds.) Their writes are [`Coalesced`]: the commands
/// ready together leave together.
pub fn grpc_incoming(
    listener: TcpListener,
) -> impl futures::Stream<Item = std::io::Result<Coalesced<tokio::net::TcpStream>>> {
    use futures::StreamExt as _;
    tonic::transport::server::TcpIncoming::from(listener)
        .with_nodelay(Some(true))
        .map(|accepted| accepted.map(Coalesced::new))
}

/// Serves as `options` say with data in `data_dir` until `shutdown` resolves.
pub async fn run_with(
    data_dir: &Path,
    options: Options,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), ServeError> {
    let Options {
        grpc: listener,
        http,
        zenoh,
        auth_token,
        max_sessions,
        allowed_hosts,
        tls,
        foxglove,
    } = options;
    // TLS is set up before anything starts: a bad certificate stops the server at once.
    let mut grpc_server = grpc_builder();
    let mut rest_tls = None;
    if let Some(tls) = &tls {
        grpc_server = grpc_server
            .tls_config(tls.grpc())
            .map_err(|e| ServeError::Tls(crate::tls::TlsError::Config(e.to_string())))?;
        rest_tls = Some(tls.rustls()?);
    }
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(motion_proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()
        .map_err(|e| ServeError::Reflection(e.to_string()))?;
    // Held until the server has stopped (the end of this function): one server per directory.
    let _data_dir_lock = crate::data_lock::DataDirLock::take(data_dir)?;
    let store = Store::open(data_dir).await?;
    let recovered = match store.recover_aborted().await {
        Ok(ids) => ids,
        Err(e) => {
            store.close().await;
            return Err(e.into());
        }
    };
    for id in recovered {
        tracing::warn!(session = %id, "closed as aborted: it was left open when the server last stopped");
    }
    match crate::campaigns::store::CampaignStore::new(&store)
        .settle_ended_runs()
        .await
    {
        Ok(0) => {}
        Ok(settled) => tracing::warn!(
            runs = settled,
            "settled the campaign runs of sessions that ended while the server was down"
        ),
        Err(e) => {
            store.close().await;
            return Err(e.into());
        }
    }
    let registry = Arc::new(Registry::new(store.clone(), data_dir).with_max_sessions(max_sessions));
    // Zenoh's `tls/` endpoints take the same certificate.
    let zenoh = match (zenoh, &tls) {
        (Some(mut config), Some(tls)) => {
            if let Err(e) = tls.zenoh(&mut config) {
                store.close().await;
                return Err(e.into());
            }
            Some(config)
        }
        (zenoh, _) => zenoh,
    };
    // With a token, every Zenoh link authenticates with it too.
    let zenoh = match (zenoh, &auth_token) {
        (Some(mut config), Some(token)) => {
            if let Err(e) = crate::zenoh::require_token(&mut config, data_dir, token.secret()) {
                store.close().await;
                return Err(ServeError::ZenohConfig(e));
            }
            Some(config)
        }
        (zenoh, _) => zenoh,
    };
    // Every link is a client's (crate::zenoh::access).
    let zenoh = match zenoh {
        Some(config) if crate::zenoh::has_own_access_control(&config) => {
            tracing::warn!(
                "WARNING: the Zenoh configuration has its own `access_control`: the server's \
                 rules for clients are not installed, so what a Zenoh client may do is up to it"
            );
            Some(config)
        }
        Some(mut config) => {
            if let Err(e) = crate::zenoh::restrict_links(&mut config) {
                store.close().await;
                return Err(ServeError::ZenohConfig(e));
            }
            Some(config)
        }
        None => None,
    };
    // What the server's lab listings say of where it answers REST.
    let rest_url = http
        .as_ref()
        .and_then(|l| l.local_addr().ok())
        .map(|a| format!("{}://{a}", if tls.is_some() { "https" } else { "http" }))
        .unwrap_or_default();
    let zenoh = match zenoh {
        Some(config) => {
            match ZenohTransport::start(config, Arc::clone(&registry), rest_url).await {
                Ok(z) => {
                    // Zenoh read the user dictionary when it opened: the token need not stay on disk.
                    if auth_token.is_some() {
                        let _ = std::fs::remove_file(data_dir.join(crate::zenoh::CREDENTIALS_FILE));
                    }
                    Some(z)
                }
                Err(e) => {
                    store.close().await;
                    return Err(e.into());
                }
            }
        }
        None => None,
    };
    let foxglove_stop = tokio_util::sync::CancellationToken::new();
    let foxglove = match foxglove {
        Some(addr) => {
            match crate::foxglove::live::start(addr, Arc::clone(&registry), foxglove_stop.clone())
                .await
            {
                Ok((_, task)) => Some(task),
                Err(e) => {
                    if let Some(zenoh) = zenoh {
                        zenoh.stop().await;
                    }
                    store.close().await;
                    return Err(e.into());
                }
            }
        }
        None => None,
    };
    let (health_reporter, health) = tonic_health::server::health_reporter();
    health_reporter
        .set_serving::<MotionCueingServer<Service>>()
        .await;
    let health_open = Arc::new(tokio::sync::Mutex::new(true));
    let storage_health = tokio::spawn(report_storage(
        Arc::clone(&registry),
        health_reporter.clone(),
        Arc::clone(&health_open),
    ));
    let health_closing = Arc::clone(&health_open);
    let address = listener
        .local_addr()
        .map(|a| a.to_string())
        .unwrap_or_default();
    tracing::info!(grpc = %address, data_dir = %data_dir.display(), "serving");
    let parking = Arc::clone(&registry);
    let after = Arc::clone(&registry);
    // The REST API stops when gRPC does (after every session has parked).
    let (http_stop, http_stopped) = tokio::sync::watch::channel(false);
    let rest = http.map(|listener| {
        let address = listener
            .local_addr()
            .map(|a| a.to_string())
            .unwrap_or_default();
        tracing::info!(http = %address, "serving the REST API under {}", crate::http::BASE);
        let hosts =
            crate::http::host::AllowedHosts::new(listener.local_addr().ok(), &allowed_hosts);
        let lab = zenoh.as_ref().map(|z| z.lab().clone());
        let app = crate::http::router(Arc::clone(&registry), auth_token.clone(), hosts, lab);
        let mut stopped = http_stopped.clone();
        let until_stopped = async move {
            let _ = stopped.wait_for(|s| *s).await;
        };
        match rest_tls.clone() {
            None => tokio::spawn(async move {
                use axum::serve::ListenerExt as _;
                let listener = listener.tap_io(|stream| {
                    let _ = stream.set_nodelay(true);
                });
                axum::serve(listener, app)
                    .with_graceful_shutdown(until_stopped)
                    .await
            }),
            Some(config) => tokio::spawn(async move {
                axum::serve(TlsListener::new(listener, config)?, app)
                    .with_graceful_shutdown(until_stopped)
                    .await
            }),
        }
    });
    let motion = tonic::service::interceptor::InterceptedService::new(
        MotionCueingServer::new(Service::new(registry)),
        crate::auth::grpc_interceptor(auth_token),
    );
    let result = grpc_server
        .add_service(health)
        .add_service(reflection)
        .add_service(motion)
        .serve_with_incoming_shutdown(grpc_incoming(listener), async move {
            shutdown.await;
            tracing::info!("shutting down: parking every session");
            // No storage check reports SERVING after this.
            *health_closing.lock().await = false;
            health_reporter
                .set_not_serving::<MotionCueingServer<Service>>()
                .await;
            parking.park_all().await;
        })
        .await;
    // Again, in case serving failed before the shutdown: no session outlives the server, and
    // every one has ended before Zenoh goes and the database closes.
    after.park_all().await;
    *health_open.lock().await = false;
    storage_health.abort();
    let _ = http_stop.send(true);
    if let Some(mut rest) = rest {
        // A client that reads nothing (a stalled live view) would hold its connection, and the
        // shutdown, for as long as its TCP peer acknowledges.
        match tokio::time::timeout(HTTP_SHUTDOWN_GRACE, &mut rest).await {
            Ok(Ok(Ok(()))) => {}
            Ok(Ok(Err(e))) => tracing::error!("REST API: {e}"),
            Ok(Err(e)) => tracing::error!("REST API task: {e}"),
            Err(_) => {
                tracing::warn!(
                    "REST API: connections still open {HTTP_SHUTDOWN_GRACE:?} after the shutdown began (clients that read nothing): closed"
                );
                rest.abort();
            }
        }
    }
    foxglove_stop.cancel();
    if let Some(foxglove) = foxglove
        && let Err(e) = foxglove.await
    {
        tracing::error!("Foxglove task: {e}");
    }
    if let Some(zenoh) = zenoh {
        zenoh.stop().await;
    }
    store.close().await;
    tracing::info!("stopped");
    result.map_err(|e| ServeError::Transport(e.to_string()))
}

#[cfg(test)]
mod tests {
    use tokio_stream::StreamExt as _;

    /// A connection the gRPC server accepts sends each write at once (no Nagle delay).
    #[tokio::test]
    async fn accepted_grpc_connections_have_tcp_nodelay() {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("binds");
        let address = listener.local_addr().expect("address");
        let mut incoming = std::pin::pin!(super::grpc_incoming(listener));
        let _client = tokio::net::TcpStream::connect(address)
            .await
            .expect("connects");
        let accepted = incoming
            .next()
            .await
            .expect("a connection")
            .expect("accepted");
        assert!(accepted.get_ref().nodelay().expect("reads TCP_NODELAY"));
    }
}
