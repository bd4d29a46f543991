//! The client over Zenoh: the same sessions as [`crate::Client`] gives over gRPC, on the key
//! expressions of [`motion_proto::keys`].
//!
//! The client runs in Zenoh client mode, connected to the server (or a router) by an explicit
//! endpoint, with multicast scouting off. Opening is a query; streaming declares the command
//! subscriber and the client's liveliness token before the first state goes out (Zenoh sends
//! declarations ahead of data on a link, so the first command cannot be missed), and a DELETE on
//! the state key ends the stream, as ending a gRPC stream does.
//!
//! Every state and the end are sealed and proven with the session key, and a command or end is
//! taken only when the server proved it, freshly, and is opened then ([`motion_proto::proof`]):
//! nobody else steers the session, ends it for the client, or reads its stream.
//!
//! States go out reliably (congestion control `Block`: never dropped, the sender waits for room);
//! commands come back as the server sends them, `Drop` under congestion: a client must read them
//! as fast as it sends states (a simulator in lock step, or at its frame rate, does).

use std::time::Duration;

use motion_proto::keys;
use motion_proto::proof::{PROOF_LEN, What};
use prost::Message as _;
use zenoh::Wait as _;
use zenoh::bytes::Encoding;
use zenoh::handlers::{FifoChannel, FifoChannelHandler};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::query::{ConsolidationMode, QueryTarget};
use zenoh::sample::{Sample, SampleKind};

use crate::session_keys::SessionKeys;
use crate::{ClientError, CommandStream, StateSender, v1};

/// Zenoh's runtimes for a simulator's process, as `motion-cli` sets them when `ZENOH_RUNTIME` is
/// unset: set `ZENOH_RUNTIME` to this in the simulator's environment (Zenoh reads it once, at its
/// first use), or call [`runtimes_by_default`].
///
/// By default Zenoh registers a link's socket with the runtime that opened it (`app` for a link
/// it connected) and reads it on another (`rx`), so each command that arrives wakes one thread,
/// which wakes another. Handing `rx` and `acc` over to `app` (two threads) reads each link on
/// the thread its socket wakes: one hand-off fewer per command, some 30–40 µs on a 2-core
/// machine. `motion-server` runs the same. The transmit runtime keeps its own thread: Zenoh must
/// never read a link on it (a read that waits for room would wait for itself).
pub const RUNTIMES: &str = "(rx: (handover: app), acc: (handover: app), app: (worker_threads: 2))";

/// Sets `ZENOH_RUNTIME` to [`RUNTIMES`] unless it is set already (what `motion-cli` does first).
///
/// # Safety
/// As [`std::env::set_var`]: nothing else may read or write the environment meanwhile. Call it
/// first thing in `main`, before any runtime or other thread starts.
#[allow(unsafe_code)]
pub unsafe fn runtimes_by_default() {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        // SAFETY: the caller's.
        unsafe { std::env::set_var("ZENOH_RUNTIME", RUNTIMES) };
    }
}

/// The server's default Zenoh endpoint.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// Commands queued from Zenoh before its receiving thread waits for the reader.
pub const COMMAND_QUEUE: usize = 1024;

/// How long a query waits for its reply. Closing waits for the platform to park.
const OPEN_TIMEOUT: Duration = Duration::from_secs(10);
const CLOSE_TIMEOUT: Duration = Duration::from_secs(60);

/// How long `stream` waits to see the session's liveliness token before it says the session does
/// not run on Zenoh.
const RUNNING_WAIT: Duration = Duration::from_secs(2);

/// After the session's liveliness token goes, how long to wait for the end it should have sent.
const END_GRACE: Duration = Duration::from_secs(1);

type Fifo = Subscriber<FifoChannelHandler<Sample>>;

/// Who answers a query.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Asked {
    /// One server (opening: exactly one server creates the session); its first reply.
    AnyServer,
    /// Every server, waiting at most this long: the one that has the session answers with it,
    /// the others `NOT_FOUND` (several servers may share a Zenoh network).
    EveryServer(Duration),
}

fn zenoh_error(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> ClientError {
    let what = what.into();
    move |e| ClientError::Zenoh {
        what,
        error: e.to_string(),
    }
}

/// The Zenoh user a client authenticates as with a server's token.
pub const ZENOH_USER: &str = "motion";

/// How long a query that no queryable took waits before it is asked again.
const REASK_AFTER: Duration = Duration::from_millis(20);

/// A Zenoh connection to a motion-cueing server.
#[derive(Clone)]
pub struct ZenohClient {
    session: zenoh::Session,
    keys: SessionKeys,
}

impl std::fmt::Debug for ZenohClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZenohClient")
            .field("zid", &self.session.zid())
            .finish()
    }
}

impl ZenohClient {
    /// Connects in client mode to `endpoint`, e.g. `tcp/127.0.0.1:7447`.
    pub async fn connect(endpoint: &str) -> Result<Self, ClientError> {
        Self::connect_with_token(endpoint, None).await
    }

    /// Connects in client mode to `endpoint`, authenticating with `token` (a server started with
    /// `--auth-token`: Zenoh user [`ZENOH_USER`], the token as password, answered to a challenge
    /// so it never crosses the link).
    pub async fn connect_with_token(
        endpoint: &str,
        token: Option<&str>,
    ) -> Result<Self, ClientError> {
        Self::connect_tls(endpoint, token, None).await
    }

    /// Connects as [`Self::connect_with_token`]; a `tls/HOST:PORT` endpoint is TLS, the server's
    /// certificate checked against the authority in `ca_file` (PEM, `--tls-ca`).
    pub async fn connect_tls(
        endpoint: &str,
        token: Option<&str>,
        ca_file: Option<&std::path::Path>,
    ) -> Result<Self, ClientError> {
        let mut config = zenoh::Config::default();
        if endpoint.starts_with("tls/") {
            let ca = ca_file.ok_or_else(|| ClientError::NoCa(endpoint.to_owned()))?;
            let ca = serde_json::to_string(&ca.display().to_string()).unwrap_or_default();
            config
                .insert_json5("transport/link/tls/root_ca_certificate", &ca)
                .map_err(zenoh_error("the certificate authority"))?;
        }
        if let Some(token) = token {
            let credentials = [
                ("transport/auth/usrpwd/user", ZENOH_USER),
                ("transport/auth/usrpwd/password", token),
            ];
            for (key, value) in credentials {
                let value = serde_json::to_string(value).unwrap_or_default();
                config
                    .insert_json5(key, &value)
                    .map_err(|_| ClientError::Token)?;
            }
        }
        let connect = |what: &str| {
            let what = format!("connecting to {endpoint}: {what}");
            move |e: zenoh::Error| ClientError::Zenoh {
                what,
                error: e.to_string(),
            }
        };
        config
            .insert_json5("mode", "\"client\"")
            .map_err(connect("mode"))?;
        config
            .insert_json5("scouting/multicast/enabled", "false")
            .map_err(connect("scouting"))?;
        let endpoints = serde_json::to_string(&[endpoint]).unwrap_or_default();
        config
            .insert_json5("connect/endpoints", &endpoints)
            .map_err(connect("not a Zenoh endpoint (e.g. tcp/127.0.0.1:7447)"))?;
        Self::with_config(config).await.map_err(|e| match e {
            ClientError::Zenoh { error, .. } => ClientError::Zenoh {
                what: format!("connecting to {endpoint}"),
                error,
            },
            other => other,
        })
    }

    /// Joins Zenoh with a configuration of the caller's (keep multicast scouting off).
    pub async fn with_config(config: zenoh::Config) -> Result<Self, ClientError> {
        let session = zenoh::open(config)
            .await
            .map_err(zenoh_error("opening a Zenoh session"))?;
        Ok(Self {
            session,
            keys: SessionKeys::default(),
        })
    }

    /// The keys of the sessions this client opened ([`crate::Client::keys`]).
    pub fn keys(&self) -> &SessionKeys {
        &self.keys
    }

    /// The Zenoh session, to declare more (a monitor's subscriber, say).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// Asks `key` and decodes the first reply; a query that no queryable takes at once (the
    /// server's declarations not yet known to a client that has just connected) is asked again,
    /// every [`REASK_AFTER`], until `timeout`.
    async fn query<M: prost::Message + Default>(
        &self,
        call: &'static str,
        key: &str,
        payload: Vec<u8>,
        proof: Option<Vec<u8>>,
        asked: Asked,
    ) -> Result<M, ClientError> {
        let (target, timeout) = match asked {
            Asked::AnyServer => (QueryTarget::BestMatching, OPEN_TIMEOUT),
            Asked::EveryServer(timeout) => (QueryTarget::All, timeout),
        };
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(tokio::time::Instant::now());
            let mut query = self.session.get(key).payload(payload.clone());
            if let Some(proof) = &proof {
                query = query.attachment(proof.clone());
            }
            let replies = query
                .target(target)
                // Every reply, even several on one key (several servers): the owner's must not
                // be folded away.
                .consolidation(ConsolidationMode::None)
                .timeout(left)
                .await
                .map_err(zenoh_error(format!("querying {key}")))?;
            let mut refused = None;
            let mut answered = false;
            while let Ok(reply) = replies.recv_async().await {
                answered = true;
                match reply.result() {
                    Ok(sample) => {
                        return M::decode(sample.payload().to_bytes().as_ref()).map_err(|e| {
                            ClientError::Decode {
                                what: call,
                                error: e.to_string(),
                            }
                        });
                    }
                    Err(error) => {
                        let error = v1::ServiceError::decode(error.payload().to_bytes().as_ref())
                            .map_err(|e| ClientError::Decode {
                            what: "ServiceError",
                            error: e.to_string(),
                        })?;
                        refused.get_or_insert(ClientError::Rpc {
                            call,
                            status: tonic::Status::new(
                                tonic::Code::from(error.code),
                                error.message,
                            ),
                        });
                        if asked == Asked::AnyServer {
                            break;
                        }
                    }
                }
            }
            if let Some(refused) = refused {
                return Err(refused);
            }
            let now = tokio::time::Instant::now();
            if answered || now + REASK_AFTER >= deadline {
                return Err(ClientError::NoReply {
                    key: key.to_owned(),
                    timeout_s: timeout.as_secs_f64(),
                });
            }
            tokio::time::sleep(REASK_AFTER).await;
        }
    }

    /// Opens a session; it starts at once, waiting for its first state.
    pub async fn open(
        &self,
        request: v1::OpenSessionRequest,
    ) -> Result<v1::OpenSessionResponse, ClientError> {
        let opened: v1::OpenSessionResponse = self
            .query(
                "OpenSession",
                keys::OPEN,
                request.encode_to_vec(),
                None,
                Asked::AnyServer,
            )
            .await?;
        self.keys.keep(&opened.session_id, &opened.session_key)?;
        Ok(opened)
    }

    /// Fails unless the session runs on Zenoh: its server's liveliness token shows up on
    /// `session_live` within [`RUNNING_WAIT`] (a session that has ended, or was opened over gRPC,
    /// would never answer; a token of a server one hop away may take a moment to be known).
    async fn running(&self, session_id: &str, session_live: &Fifo) -> Result<(), ClientError> {
        let seen = tokio::time::timeout(RUNNING_WAIT, async {
            while let Ok(sample) = session_live.recv_async().await {
                if sample.kind() == SampleKind::Put {
                    return true;
                }
            }
            false
        })
        .await;
        if seen == Ok(true) {
            return Ok(());
        }
        // Not running here: say why, as the server knows it.
        let info = self.get(session_id).await?;
        Err(ClientError::Rpc {
            call: "StreamSession",
            status: tonic::Status::failed_precondition(if info.ended_at.is_empty() {
                format!("session {session_id} is not a Zenoh session (it was opened over gRPC)")
            } else {
                format!("session {session_id} has ended")
            }),
        })
    }

    /// Streams a session: states go into the sender, commands come out of the stream; dropping
    /// the sender ends the stream (a DELETE on the state key) and the session parks.
    pub async fn stream(
        &self,
        session_id: &str,
    ) -> Result<(StateSender, CommandStream), ClientError> {
        let session_id = checked(session_id)?;
        let session_live = self.session_live(session_id).await?;
        self.running(session_id, &session_live).await?;
        let held = self.keys.require(session_id)?;
        let stream = self.commands(session_id, session_live).await?;
        // Reliable and in order, as over gRPC: a state is never dropped on the way.
        let publisher = self
            .session
            .declare_publisher(keys::state(session_id))
            .express(true)
            .priority(Priority::RealTime)
            .congestion_control(CongestionControl::Block)
            .encoding(Encoding::APPLICATION_PROTOBUF.with_schema(keys::VEHICLE_STATE_SCHEMA))
            .await
            .map_err(zenoh_error("declaring the state publisher"))?;
        let states = StatePublisher {
            publisher,
            held,
            in_order: std::sync::Mutex::new(()),
        };
        Ok((StateSender::zenoh(states), CommandStream::zenoh(stream)))
    }

    /// Subscribes to the liveliness token the server holds while a session runs.
    async fn session_live(&self, session_id: &str) -> Result<Fifo, ClientError> {
        self.session
            .liveliness()
            .declare_subscriber(keys::live_session(session_id))
            .history(true)
            .with(FifoChannel::new(4))
            .await
            .map_err(zenoh_error("subscribing to the session's liveliness"))
    }

    /// Subscribes to a session's commands and declares this client's liveliness token for it.
    async fn commands(
        &self,
        session_id: &str,
        session_live: Fifo,
    ) -> Result<ZenohCommands, ClientError> {
        let commands = self
            .session
            .declare_subscriber(keys::command(session_id))
            .with(FifoChannel::new(COMMAND_QUEUE))
            .await
            .map_err(zenoh_error("subscribing to the commands"))?;
        let key = self.keys.require(session_id)?;
        let token = self
            .session
            .liveliness()
            .declare_token(keys::live_client(session_id, key.key()))
            .await
            .map_err(zenoh_error("declaring the client's liveliness token"))?;
        Ok(ZenohCommands {
            commands,
            session_live,
            zenoh: self.session.clone(),
            session_key: keys::live_session(session_id),
            held: key,
            _token: token,
            lost_at: None,
            confirming: None,
            ended: false,
            refused: 0,
        })
    }

    /// Replays an ended, recorded session as a new session and streams its commands; the
    /// replay starts once this client has subscribed to them and declared its liveliness token.
    pub async fn replay(
        &self,
        request: v1::ReplaySessionRequest,
    ) -> Result<(v1::ReplaySessionResponse, CommandStream), ClientError> {
        let response: v1::ReplaySessionResponse = self
            .query(
                "ReplaySession",
                keys::REPLAY,
                request.encode_to_vec(),
                None,
                Asked::AnyServer,
            )
            .await?;
        let session_id = checked(&response.session_id)?;
        self.keys.keep(session_id, &response.session_key)?;
        let session_live = self.session_live(session_id).await?;
        let stream = self.commands(session_id, session_live).await?;
        Ok((response, CommandStream::zenoh(stream)))
    }

    /// Closes a session (parking it if it moves) and returns its summary.
    pub async fn close(&self, session_id: &str) -> Result<v1::SessionInfo, ClientError> {
        let session_id = checked(session_id)?;
        // An ended session's summary needs no proof.
        let proof = self
            .keys
            .get(session_id)
            .map(|k| k.seal(What::Close, &mut []).to_vec());
        let info = self
            .query(
                "CloseSession",
                &keys::close(session_id),
                Vec::new(),
                proof,
                Asked::EveryServer(CLOSE_TIMEOUT),
            )
            .await?;
        self.keys.forget(session_id);
        Ok(info)
    }

    /// The state of a session.
    pub async fn get(&self, session_id: &str) -> Result<v1::SessionInfo, ClientError> {
        let session_id = checked(session_id)?;
        self.query(
            "GetSession",
            &keys::info(session_id),
            Vec::new(),
            None,
            Asked::EveryServer(OPEN_TIMEOUT),
        )
        .await
    }
}

/// How long a liveliness query confirming a withdrawn token waits for replies.
const TOKEN_CONFIRM_WAIT: Duration = Duration::from_millis(500);

/// True when a liveliness query finds a token on `key` (a failed query counts as one).
async fn token_left(zenoh: &zenoh::Session, key: &str) -> bool {
    let Ok(replies) = zenoh
        .liveliness()
        .get(key)
        .timeout(TOKEN_CONFIRM_WAIT)
        .await
    else {
        return true;
    };
    while let Ok(reply) = replies.recv_async().await {
        if reply.result().is_ok_and(|s| s.kind() == SampleKind::Put) {
            return true;
        }
    }
    false
}

/// `id` if it names one session (no Zenoh wildcard or separator).
fn checked(id: &str) -> Result<&str, ClientError> {
    if keys::is_session_id(id) {
        Ok(id)
    } else {
        Err(ClientError::SessionId(id.to_owned()))
    }
}

/// A session's states on Zenoh: each sealed and put by the caller (no thread or task between),
/// in order; dropped, it ends the stream with a sealed DELETE.
pub struct StatePublisher {
    publisher: zenoh::pubsub::Publisher<'static>,
    held: std::sync::Arc<crate::session_keys::Held>,
    /// Held while a state is sealed and put, so the proofs' counters go out in order whoever
    /// sends.
    in_order: std::sync::Mutex<()>,
}

impl std::fmt::Debug for StatePublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StatePublisher")
            .field("key", &self.publisher.key_expr().as_str())
            .finish_non_exhaustive()
    }
}

impl StatePublisher {
    /// Seals and puts `state` (reliable, `Block`: never dropped). The put runs on the calling
    /// thread and returns at once unless Zenoh's queue toward the server is full (the server or
    /// the network falls behind); it then waits for room, at most Zenoh's `wait_before_close`
    /// (5 s by default) before the link is closed, and other clones of the sender wait behind it.
    pub(crate) fn put(&self, state: &v1::VehicleState) -> Result<(), ClientError> {
        // It guards no data: a panic elsewhere with it held leaves nothing to undo.
        let _in_order = self
            .in_order
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        // Encoded into a buffer of its own, which Zenoh then owns: no copy.
        let mut payload = state.encode_to_vec();
        let proof = self.held.seal(What::State, &mut payload);
        self.publisher
            .put(payload)
            .attachment(proof.as_slice())
            .wait()
            .map_err(zenoh_error("putting a state"))
    }
}

impl Drop for StatePublisher {
    /// The end of the stream (a put like the states': it may wait as `put` does).
    fn drop(&mut self) {
        let proof = self.held.seal(What::End, &mut []);
        let _ = self.publisher.delete().attachment(proof.as_slice()).wait();
    }
}

/// A session's commands over Zenoh, until the server's end (a DELETE carrying `SessionEnded`).
/// Only what the server proved with the session key is taken ([`motion_proto::proof`]): a
/// command or an end put on the key by anyone else is dropped and counted
/// ([`ZenohCommands::refused`]), and the server's liveliness token is believed gone only once a
/// liveliness query finds none left.
pub struct ZenohCommands {
    commands: Fifo,
    session_live: Fifo,
    zenoh: zenoh::Session,
    session_key: String,
    held: std::sync::Arc<crate::session_keys::Held>,
    /// Held while the commands are read: the server parks the session if it disappears.
    _token: LivelinessToken,
    lost_at: Option<tokio::time::Instant>,
    /// A liveliness query asking whether the server's token is really gone.
    confirming: Option<tokio::task::JoinHandle<bool>>,
    ended: bool,
    refused: u64,
}

/// The command `sample` (a put on a session's command key) carries, when the server sealed and
/// proved it, fresher than any `key` took before: opened and decoded. `None`: it is not the
/// server's (drop it). For the client's own stream, and for a monitor or platform driver given
/// the session's key (its own copy: each command is taken once per copy).
pub fn read_command(
    key: &crate::session_keys::Held,
    sample: &Sample,
) -> Option<Result<v1::PlatformCommand, prost::DecodeError>> {
    let mut bytes = sample.payload().to_bytes().into_owned();
    let proof = sample.attachment().map(|a| a.to_bytes());
    key.from_server(What::Command, &mut bytes, proof.as_deref())
        .then(|| v1::PlatformCommand::decode(bytes.as_slice()))
}

impl ZenohCommands {
    /// Samples on the command key that were not the server's, dropped so far.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// The command or end in `sample` (`None`: not the server's, dropped).
    fn read(
        &mut self,
        sample: &Sample,
    ) -> Option<Result<Option<v1::PlatformCommand>, tonic::Status>> {
        if sample.kind() == SampleKind::Put {
            return Some(
                read_command(&self.held, sample)?.map(Some).map_err(|e| {
                    tonic::Status::data_loss(format!("a command did not decode: {e}"))
                }),
            );
        }
        // The end: the proof, then the `SessionEnded` it proves.
        let mut attachment = sample
            .attachment()
            .map(|a| a.to_bytes().into_owned())
            .unwrap_or_default();
        if attachment.len() < PROOF_LEN {
            return None;
        }
        let (proof, ended) = attachment.split_at_mut(PROOF_LEN);
        if !self.held.from_server(What::Ended, ended, Some(proof)) {
            return None;
        }
        self.ended = true;
        let end = match v1::SessionEnded::decode(&*ended) {
            Ok(end) => end,
            Err(e) => {
                return Some(Err(tonic::Status::data_loss(format!(
                    "the session's end did not decode: {e}"
                ))));
            }
        };
        Some(match end.code {
            0 => Ok(None),
            code => Err(tonic::Status::new(tonic::Code::from(code), end.message)),
        })
    }

    /// The next command; `Ok(None)` once the session ended normally, `Err` with the status that
    /// says why it parked otherwise.
    pub async fn message(&mut self) -> Result<Option<v1::PlatformCommand>, tonic::Status> {
        if self.ended {
            return Ok(None);
        }
        loop {
            let grace = self.lost_at.map(|at| at + END_GRACE);
            tokio::select! {
                biased;
                sample = self.commands.recv_async() => match sample {
                    Ok(sample) => match self.read(&sample) {
                        Some(taken) => return taken,
                        None => self.refused += 1,
                    },
                    Err(_) => return Err(tonic::Status::unavailable("the Zenoh session closed")),
                },
                live = self.session_live.recv_async(), if self.lost_at.is_none() && self.confirming.is_none() => match live {
                    Ok(s) if s.kind() == SampleKind::Delete => {
                        // Believed only once no token is left on the key (a copy declared and
                        // withdrawn by someone else ends nothing), asked off this loop.
                        let (zenoh, key) = (self.zenoh.clone(), self.session_key.clone());
                        self.confirming = Some(tokio::spawn(async move {
                            token_left(&zenoh, &key).await
                        }));
                    }
                    Ok(_) => {}
                    Err(_) => return Err(tonic::Status::unavailable("the Zenoh session closed")),
                },
                left = async { self.confirming.as_mut().expect("guarded").await }, if self.confirming.is_some() => {
                    self.confirming = None;
                    if !left.unwrap_or(true) {
                        self.lost_at = Some(tokio::time::Instant::now());
                    }
                }
                () = async { tokio::time::sleep_until(grace.unwrap_or_else(tokio::time::Instant::now)).await }, if grace.is_some() => {
                    self.ended = true;
                    return Err(tonic::Status::unavailable(format!(
                        "the session's liveliness token {} disappeared without an end: the server stopped or the connection broke",
                        self.session_key
                    )));
                }
            }
        }
    }
}
