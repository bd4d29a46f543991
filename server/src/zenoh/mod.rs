//! The Zenoh transport: the same sessions as over gRPC, on the key expressions of
//! [`motion_proto::keys`] (documented in `proto/motion/v1/zenoh.proto` and `docs/src/protocol.md`).
//!
//! - queryable `motion/v1/sessions/open`: `OpenSessionRequest` in, `OpenSessionResponse` out; the
//!   session starts at once (`session::attach`);
//! - queryables `motion/v1/session/*/close` and `motion/v1/session/*/info`: `SessionInfo` out;
//!   a close of a running session needs a fresh proof of its key ([`motion_proto::proof`]);
//! - queryable `motion/v1/sessions/list`: `ListSessionsRequest` in, `SessionList` out, this
//!   server's page of sessions ([`lab`]);
//! - a failed query is answered with a `ServiceError` reply carrying the gRPC code.
//!
//! Several servers may share a Zenoh network: the open queryable is *complete*, so a client's
//! best-matching query opens the session on exactly one of them; close and info are asked of
//! every server, and the one that has the session answers with it (the others `NOT_FOUND`).
//! They need a Zenoh configuration with access control of their own: by default every link is a
//! client's, held by Zenoh's access control to what a client does (`access`).
//!
//! Each query is served in a task of its own, so a slow close never holds up an open.

mod access;
mod config;
pub mod lab;
mod outbox;
mod payload;
mod session;

use std::future::Future;
use std::sync::Arc;

use motion_proto::keys;
use motion_proto::v1 as pb;
use prost::Message as _;
use tokio_util::task::TaskTracker;
use zenoh::Wait as _;
use zenoh::handlers::FifoChannel;
use zenoh::query::Query;

pub use access::{has_own_access_control, restrict_links};
pub use config::{
    CREDENTIALS_FILE, DEFAULT_LISTEN, RUNTIMES, ZENOH_USER, ZenohConfigError, ZenohOptions,
    require_token,
};

use crate::sessions::{Registry, ServiceError, open, replay_service};

/// Queries queued per queryable before Zenoh's receiving thread waits.
const QUERY_QUEUE: usize = 64;

/// Longest wait at shutdown for the ends of parked sessions to go out.
const END_WAIT: std::time::Duration = std::time::Duration::from_secs(5);

/// The server's Zenoh side: its session and the tasks serving it.
pub struct ZenohTransport {
    session: zenoh::Session,
    /// The server as a member of the lab on this Zenoh network.
    lab: lab::Lab,
    /// The queryables' loops and the queries being served.
    queries: TaskTracker,
    /// One per running session: publishes its end once it has ended.
    ends: TaskTracker,
    /// Where live sessions' commands are put from (Zenoh's transmit thread).
    outbox: outbox::Outbox,
}

/// Zenoh could not be joined.
#[derive(Debug, thiserror::Error)]
#[error("Zenoh: {what}: {error}")]
pub struct ZenohError {
    what: &'static str,
    error: String,
}

impl ZenohError {
    fn new(what: &'static str, error: impl std::fmt::Display) -> Self {
        Self {
            what,
            error: error.to_string(),
        }
    }
}

/// Answers `query`. Off the async runtime's workers: a reply is a synchronous put that waits
/// for room on a congested querier's link (replies take the query's congestion control).
async fn reply<M: prost::Message>(query: Query, result: Result<M, ServiceError>) {
    let result = result.map(|message| message.encode_to_vec());
    let sent = tokio::task::spawn_blocking(move || {
        let sent = match result {
            Ok(bytes) => query.reply(query.key_expr().clone(), bytes).wait(),
            Err(e) => {
                let error = pb::ServiceError {
                    code: e.kind.grpc_code() as i32,
                    message: e.message,
                };
                query.reply_err(error.encode_to_vec()).wait()
            }
        };
        sent.map_err(|e| format!("replying on {}: {e}", query.key_expr()))
    })
    .await;
    match sent {
        Ok(Ok(())) => {}
        Ok(Err(e)) => tracing::warn!("{e}"),
        Err(e) => tracing::warn!("replying: {e}"),
    }
}

/// A query about one session, answered with its `SessionInfo`.
#[derive(Debug, Clone, Copy)]
enum SessionCall {
    /// `motion/v1/session/{id}/close`: park, end, then the summary.
    Close,
    /// `motion/v1/session/{id}/info`: the state now.
    Info,
}

impl SessionCall {
    fn name(self) -> &'static str {
        match self {
            SessionCall::Close => "close",
            SessionCall::Info => "info",
        }
    }

    /// Answers the call on session `id`; a close of a running session must carry a fresh proof
    /// of its key as the query's attachment (`proof`).
    async fn run(
        self,
        registry: &Arc<Registry>,
        id: &str,
        proof: Option<&[u8]>,
    ) -> Result<pb::SessionInfo, ServiceError> {
        match self {
            SessionCall::Close => {
                if let Ok(owner) = registry.owner(id)
                    && owner
                        .accept(motion_proto::proof::What::Close, &[], proof)
                        .is_none()
                {
                    registry.foreign().note();
                    return Err(ServiceError::new(
                        crate::sessions::ErrorKind::PermissionDenied,
                        format!(
                            "the close query carries no fresh proof of session {id}'s key: only \
                             the client that opened a session can close it"
                        ),
                    ));
                }
                registry.close(id).await
            }
            SessionCall::Info => registry.info(id).await,
        }
    }
}

/// The session a query on `motion/v1/session/{id}/{call}` names; a wildcard names none (a
/// query on `motion/**` must not close every session).
fn session_id(query: &Query, call: &str) -> Result<String, ServiceError> {
    let key = query.key_expr().as_str();
    keys::session_of(key)
        .filter(|id| keys::is_session_id(id) && key == format!("motion/v1/session/{id}/{call}"))
        .map(str::to_owned)
        .ok_or_else(|| {
            ServiceError::invalid_argument(format!(
                "`{}` names no one session: query motion/v1/session/{{id}}/{call} with the id",
                crate::text::shown(key)
            ))
        })
}

impl ZenohTransport {
    /// Joins Zenoh with `config` and serves the queryables over `registry`; the server's REST
    /// API answers at `rest_url` (empty: it serves none), which its list replies say.
    pub async fn start(
        config: zenoh::Config,
        registry: Arc<Registry>,
        rest_url: String,
    ) -> Result<Self, ZenohError> {
        let listen = config.get_json("listen/endpoints").unwrap_or_default();
        let session = zenoh::open(config)
            .await
            .map_err(|e| ZenohError::new("opening the session", e))?;
        let transport = Self {
            lab: lab::Lab::new(session.clone(), rest_url),
            session,
            queries: TaskTracker::new(),
            ends: TaskTracker::new(),
            outbox: outbox::Outbox::start(),
        };
        let zenoh = transport.session.clone();
        let tracker = transport.ends.clone();
        let outbox = transport.outbox.clone();
        let r = Arc::clone(&registry);
        transport
            .serve(keys::OPEN, true, move |query| {
                let (zenoh, tracker, registry) = (zenoh.clone(), tracker.clone(), Arc::clone(&r));
                let outbox = outbox.clone();
                async move {
                    let opened = open_session(&zenoh, &outbox, &registry, &tracker, &query).await;
                    reply(query, opened).await;
                }
            })
            .await?;
        let (zenoh, tracker, r) = (
            transport.session.clone(),
            transport.ends.clone(),
            Arc::clone(&registry),
        );
        transport
            .serve(keys::REPLAY, true, move |query| {
                let (zenoh, tracker, registry) = (zenoh.clone(), tracker.clone(), Arc::clone(&r));
                async move { replay_session(zenoh, registry, tracker, query).await }
            })
            .await?;
        for (key, call) in [
            (keys::ANY_CLOSE, SessionCall::Close),
            (keys::ANY_INFO, SessionCall::Info),
        ] {
            let r = Arc::clone(&registry);
            transport
                .serve(key, false, move |query| {
                    let registry = Arc::clone(&r);
                    async move {
                        let proof = query.attachment().map(|a| a.to_bytes().into_owned());
                        let info = match session_id(&query, call.name()) {
                            Ok(id) => call.run(&registry, &id, proof.as_deref()).await,
                            Err(e) => Err(e),
                        };
                        reply(query, info).await;
                    }
                })
                .await?;
        }
        let (r, member) = (Arc::clone(&registry), transport.lab.clone());
        transport
            .serve(keys::LIST, false, move |query| {
                let (registry, member) = (Arc::clone(&r), member.clone());
                async move {
                    let payload = query.payload().map(|p| p.to_bytes().into_owned());
                    let key = query.key_expr().as_str().to_owned();
                    let list = lab::answer(&registry, &member, &key, payload.as_deref()).await;
                    reply(query, list).await;
                }
            })
            .await?;
        tracing::info!(zenoh = %listen, zid = %transport.session.zid(), "joined Zenoh");
        Ok(transport)
    }

    /// The server as a member of the lab on this Zenoh network.
    pub fn lab(&self) -> &lab::Lab {
        &self.lab
    }

    /// Serves the queryable `key`, each query in a task of its own. `complete`: this server
    /// answers every query on the key (opening), so a query for the best match reaches exactly
    /// one server even when several share the Zenoh network.
    async fn serve<F, Fut>(
        &self,
        key: &'static str,
        complete: bool,
        handle: F,
    ) -> Result<(), ZenohError>
    where
        F: Fn(Query) -> Fut + Send + 'static,
        Fut: Future<Output = ()> + Send + 'static,
    {
        let queryable = self
            .session
            .declare_queryable(key)
            .complete(complete)
            .with(FifoChannel::new(QUERY_QUEUE))
            .await
            .map_err(|e| ZenohError::new("declaring a queryable", e))?;
        let tasks = self.queries.clone();
        self.queries.spawn(async move {
            while let Ok(query) = queryable.recv_async().await {
                tasks.spawn(handle(query));
            }
        });
        Ok(())
    }

    /// Leaves Zenoh once every session has ended (call after the registry parked them all):
    /// waits (at most `END_WAIT`) for the sessions' ends to be published, then closes the Zenoh
    /// session and waits for the queries being served.
    pub async fn stop(self) {
        self.ends.close();
        if tokio::time::timeout(END_WAIT, self.ends.wait())
            .await
            .is_err()
        {
            tracing::warn!("{} session ends not published on Zenoh", self.ends.len());
        }
        if let Err(e) = self.session.close().await {
            tracing::warn!("closing the Zenoh session: {e}");
        }
        self.queries.close();
        self.queries.wait().await;
    }
}

/// Opens a session from a query and declares its Zenoh side before the reply.
async fn open_session(
    zenoh: &zenoh::Session,
    outbox: &outbox::Outbox,
    registry: &Arc<Registry>,
    tracker: &TaskTracker,
    query: &Query,
) -> Result<pb::OpenSessionResponse, ServiceError> {
    if query.key_expr().as_str() != keys::OPEN {
        return Err(ServiceError::invalid_argument(format!(
            "`{}` is not {}: a session opens only on that key",
            query.key_expr(),
            keys::OPEN
        )));
    }
    // An empty payload is a request of defaults; no payload at all is no request.
    let payload = query.payload().map(|p| p.to_bytes()).ok_or_else(|| {
        ServiceError::invalid_argument(
            "the query carries no OpenSessionRequest (send one as its payload; empty for the defaults)",
        )
    })?;
    let request = pb::OpenSessionRequest::decode(payload.as_ref()).map_err(|e| {
        ServiceError::invalid_argument(format!(
            "the query payload is not a motion.v1.OpenSessionRequest: {e}"
        ))
    })?;
    let opened = open::open(registry, request).await?;
    if let Err(e) = session::attach(zenoh, outbox, registry, tracker, &opened.session_id).await {
        let _ = registry.close(&opened.session_id).await;
        return Err(e);
    }
    Ok(opened)
}

/// How long a replay opened over Zenoh waits for its client (its liveliness token) before it
/// starts anyway (it is recorded either way).
pub const REPLAY_SUBSCRIBER_WAIT: std::time::Duration = std::time::Duration::from_secs(10);

/// Opens a replay from a query, replies with its id, then starts it once the client has
/// subscribed to its command key and said so with its liveliness token.
async fn replay_session(
    zenoh: zenoh::Session,
    registry: Arc<Registry>,
    tracker: TaskTracker,
    query: Query,
) {
    let opened = async {
        if query.key_expr().as_str() != keys::REPLAY {
            return Err(ServiceError::invalid_argument(format!(
                "`{}` is not {}: a replay starts only on that key",
                crate::text::shown(query.key_expr().as_str()),
                keys::REPLAY
            )));
        }
        let payload = query.payload().map(|p| p.to_bytes()).unwrap_or_default();
        let request = pb::ReplaySessionRequest::decode(payload.as_ref()).map_err(|e| {
            ServiceError::invalid_argument(format!(
                "the query payload is not a motion.v1.ReplaySessionRequest: {e}"
            ))
        })?;
        let opened = replay_service::open(&registry, request).await?;
        let id = opened.response.session_id.clone();
        let declared = match registry.owner(&id) {
            Ok(owner) => {
                session::CommandSide::declare(&zenoh, owner, &id, session::Route::Replay).await
            }
            Err(e) => Err(e),
        };
        match declared {
            Ok(commands) => Ok((opened, commands)),
            Err(e) => {
                let _ = registry.close(&id).await;
                Err(e)
            }
        }
    }
    .await;
    let (opened, commands) = match opened {
        Ok(o) => o,
        Err(e) => return reply::<pb::ReplaySessionResponse>(query, Err(e)).await,
    };
    let id = opened.response.session_id.clone();
    reply(query, Ok(opened.response.clone())).await;
    let client_key = registry
        .owner(&id)
        .map(|owner| keys::live_client(&id, owner.key()));
    let seen = match client_key {
        Ok(key) => session::wait_for_client(&zenoh, &key, REPLAY_SUBSCRIBER_WAIT).await,
        Err(_) => false,
    };
    if !seen {
        tracing::info!(session = %id, "the replay's client did not show up: replaying anyway");
    }
    let sink = commands.publish_end_when_done(&registry, &tracker, &id);
    if let Err(e) = opened.start(&registry, sink) {
        tracing::warn!(session = %id, "starting the replay: {e}");
        let _ = registry.close(&id).await;
    }
}
