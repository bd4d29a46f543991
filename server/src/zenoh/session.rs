//! One session over Zenoh: its subscriber, publisher and liveliness. Each state is stepped in
//! the subscriber's own callback ([`crate::sessions::pushed`]) and its command queued from there
//! for Zenoh's transmit thread ([`super::outbox`]); the session's task keeps the watchdog, the
//! client's liveliness and the parking.
//!
//! Opening declares everything before the reply leaves, so nothing the client sends after the
//! reply is lost: the subscriber on the state key, the liveliness subscriber on the client's
//! token, the command publishers and the session's own token.
//!
//! Only the session's client steers it: Zenoh's callback drops every sample that is not on the
//! exact state key (a put on `motion/v1/session/*/state` reaches every session's subscriber) or
//! carries no valid, fresh proof of the session key ([`crate::sessions::Owner`]), and counts it
//! server-wide; such a sample never reaches the session, so it cannot count toward the session's
//! consecutive rejections. The client's liveliness key ends in a tag
//! made from the key, and a withdrawn token parks the session only once a liveliness query
//! confirms that no token is left on that key (so a copy of the token, declared and withdrawn
//! by someone who saw it, parks nothing).
//!
//! What a session sends and receives is sealed with its key ([`motion_proto::proof`]): a state is
//! opened once its proof is checked, into a buffer the session reuses; a command and the
//! final `SessionEnded` are sealed before they go out. Any client may subscribe to a command key,
//! but only holders of the session key read it.
//!
//! Nothing here waits in Zenoh's receiving threads (in the server binary two serve every link,
//! [`super::RUNTIMES`]):
//! the callback steps the session (about a microsecond), hands the pair to the recorder without
//! waiting, and queues the command without waiting; Zenoh's transmit thread puts it, and the put
//! never waits for a subscriber. A client that sends ahead
//! of real time is answered state by state as its link delivers them (its own link's Zenoh
//! congestion control throttles it); only its own session's states wait for it. Commands go out
//! at priority `RealTime`, not express — a link that is free sends each at once, a busy one
//! batches what waits (express, one command a batch, a link queue of 16 batches held 16
//! commands, and eight 1 kHz sessions on two cores lost 2–5 % of their commands in
//! `tests/soak.rs`, and some at 1 kHz in the capacity benchmark) — with congestion control
//! `Drop`: a subscriber that cannot keep up loses commands, and the session never waits for it.
//! When the session has ended, a DELETE on the command key carries its `SessionEnded` (through the
//! commands' queue, after the last of them, with their congestion control: a subscriber whose link
//! is full may miss it, and sees the session's token go; a replay's from a blocking thread), then,
//! half a second later, the session's token goes (withdrawn at once, its declaration could
//! overtake the end on a busy link).

use std::sync::Arc;

use motion_proto::keys;
use motion_proto::v1 as pb;

use prost::Message as _;
use tokio::sync::watch;
use zenoh::Wait as _;
use zenoh::bytes::Encoding;
use zenoh::pubsub::Subscriber;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::{Sample, SampleKind};

use super::outbox::{Outbox, Queued};
use super::payload::decode_state;
use crate::session_core::ParkReason;
use crate::sessions::pushed::{PushSink, Pushed};
use crate::sessions::{
    CommandSink, ErrorKind, FirstState, IDLE_OPEN_TIMEOUT, Inbound, Owner, Registry, ServiceError,
    Silent,
};
use motion_proto::proof::What;

/// Encodings a state is read in without looking at their text.
fn state_encodings() -> [Encoding; 4] {
    [
        Encoding::APPLICATION_PROTOBUF.with_schema(keys::VEHICLE_STATE_SCHEMA),
        Encoding::ZENOH_BYTES,
        Encoding::APPLICATION_OCTET_STREAM,
        Encoding::APPLICATION_PROTOBUF,
    ]
}

/// How long a liveliness query that confirms a withdrawn client token waits for replies.
const TOKEN_CONFIRM_WAIT: std::time::Duration = std::time::Duration::from_millis(500);

/// What the server has seen of the client's liveliness token.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ClientToken {
    /// None yet (a client need not declare one).
    Unseen,
    /// Declared.
    Present,
    /// Declared, then gone: no token is left on its key.
    Gone,
}

/// What a sample the callback let through (on the state key, proven by the session's client as
/// its message number `counter`) says: a state, a message that is not one, or the end. `opened`
/// is the session's reused buffer.
fn read_state(
    sample: &Sample,
    counter: u64,
    owner: &Owner,
    known: &[Encoding],
    opened: &mut Vec<u8>,
) -> Inbound {
    if sample.kind() == SampleKind::Delete {
        return Inbound::Ended;
    }
    opened.clear();
    for slice in sample.payload().slices() {
        opened.extend_from_slice(slice);
    }
    owner.open(What::State, counter, opened);
    let decoded = if known.contains(sample.encoding()) {
        decode_state(opened, None)
    } else {
        decode_state(opened, Some(&sample.encoding().to_string()))
    };
    match decoded {
        Ok(state) => Inbound::State(state),
        Err((reason, detail)) => Inbound::Unreadable { reason, detail },
    }
}

/// Resolves, with why, once the client's liveliness token is gone (never, if the watch ends
/// with the Zenoh session: the registry parks every session at shutdown).
async fn client_lost(mut client: watch::Receiver<ClientToken>, key: String) -> String {
    loop {
        if *client.borrow_and_update() == ClientToken::Gone {
            return format!("the client's liveliness token {key} disappeared");
        }
        if client.changed().await.is_err() {
            std::future::pending::<()>().await;
        }
    }
}

/// The counter of `sample`'s proof when it is from the session's client: on the exact state key
/// `key`, with a fresh proof of the session key for what it is (a state or the end of the
/// stream); `None` otherwise.
fn from_client(sample: &Sample, key: &str, owner: &Owner) -> Option<u64> {
    if sample.key_expr().as_str() != key {
        return None;
    }
    let proof = sample.attachment().map(|a| a.to_bytes());
    let (what, payload) = match sample.kind() {
        SampleKind::Put => (What::State, sample.payload().to_bytes()),
        SampleKind::Delete => (What::End, std::borrow::Cow::Borrowed(&[][..])),
    };
    owner.accept(what, &payload, proof.as_deref())
}

/// The client's states, stepped in Zenoh's callback by `pushed`; anything else is dropped there
/// and counted in the registry's [`crate::sessions::Foreign`].
fn step_states(
    zenoh: &zenoh::Session,
    key: String,
    owner: Arc<Owner>,
    registry: Arc<Registry>,
    pushed: Arc<Pushed<ZenohCommands>>,
) -> impl Future<Output = zenoh::Result<Subscriber<()>>> {
    let known = state_encodings();
    let declaring = zenoh
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            // Another key (a wildcard put reaches every session) is dropped without the lock.
            if sample.key_expr().as_str() != key {
                registry.foreign().note();
                return;
            }
            pushed.push(|opened| match from_client(&sample, &key, &owner) {
                Some(counter) => Some(read_state(&sample, counter, &owner, &known, opened)),
                None => {
                    registry.foreign().note();
                    None
                }
            });
        });
    async move { declaring.await }
}

/// Follows the client's liveliness token on `key`: a withdrawal is believed only once a
/// liveliness query finds no token left there (someone who saw the token may declare a copy and
/// withdraw it; the client's own is still there).
async fn watch_client_token(
    zenoh: &zenoh::Session,
    key: String,
) -> zenoh::Result<(Subscriber<()>, watch::Receiver<ClientToken>)> {
    let (token_seen, client) = watch::channel(ClientToken::Unseen);
    let runtime = tokio::runtime::Handle::current();
    let querier = zenoh.clone();
    let confirm_key = key.clone();
    let exact = key.clone();
    let subscriber = zenoh
        .liveliness()
        .declare_subscriber(&key)
        .history(true)
        .callback(move |sample| match sample.kind() {
            // A token on a wildcard key that covers the client's (anyone may declare one) is
            // not the client's: only the exact key counts.
            _ if sample.key_expr().as_str() != exact => {}
            // Gone stays gone: a token declared again after the client was lost does not undo
            // the loss.
            SampleKind::Put => {
                token_seen.send_if_modified(|t| {
                    let was = *t;
                    if was == ClientToken::Unseen {
                        *t = ClientToken::Present;
                    }
                    was == ClientToken::Unseen
                });
            }
            SampleKind::Delete => {
                let (querier, key, seen) =
                    (querier.clone(), confirm_key.clone(), token_seen.clone());
                runtime.spawn(async move {
                    let left = token_left(&querier, &key).await;
                    seen.send_if_modified(|t| {
                        let lost = !left && *t == ClientToken::Present;
                        if lost {
                            *t = ClientToken::Gone;
                        }
                        lost
                    });
                });
            }
        })
        .await?;
    Ok((subscriber, client))
}

/// True when a liveliness query finds a token on `key` (a failed query counts as one: the
/// session is then left to its watchdog).
async fn token_left(zenoh: &zenoh::Session, key: &str) -> bool {
    let replies = match zenoh
        .liveliness()
        .get(key)
        .timeout(TOKEN_CONFIRM_WAIT)
        .await
    {
        Ok(replies) => replies,
        Err(e) => {
            tracing::warn!(key, "asking whether the client's token is left: {e}");
            return true;
        }
    };
    while let Ok(reply) = replies.recv_async().await {
        // Only a token on the exact key is the client's (a wildcard one covers it too).
        if reply
            .result()
            .is_ok_and(|s| s.kind() == SampleKind::Put && s.key_expr().as_str() == key)
        {
            return true;
        }
    }
    false
}

/// The command key.
pub struct ZenohCommands {
    publisher: Arc<Queued>,
    /// Through the transmit thread's queue (live) or from here (a replay).
    route: Route,
    /// Proves each command is the server's.
    owner: Arc<Owner>,
    failed: bool,
    /// Where the end status goes, for the `SessionEnded` published once the session is finished.
    status: tokio::sync::oneshot::Sender<Option<ServiceError>>,
}

impl ZenohCommands {
    /// Seals and puts a command. A live session's (Drop) is queued for Zenoh's transmit thread
    /// ([`Outbox`]) and returns at once, whether or not every subscriber gets it. A replay's
    /// (Block) is put here and waits for room; it runs on a thread of its own.
    fn put(&mut self, command: &pb::PlatformCommand) {
        let mut payload = command.encode_to_vec();
        let proof = self.owner.seal_sent(What::Command, &mut payload).to_vec();
        match &self.route {
            Route::Live(outbox) => outbox.put(&self.publisher, payload, proof),
            Route::Replay => {
                let publisher = self.publisher.publisher();
                if let Err(e) = publisher.put(payload).attachment(proof).wait()
                    && !self.failed
                {
                    self.failed = true;
                    tracing::warn!(key = %publisher.key_expr(), "publishing commands: {e}");
                }
            }
        }
    }
}

impl PushSink for ZenohCommands {
    fn send_now(&mut self, command: pb::PlatformCommand) {
        self.put(&command);
    }
}

impl CommandSink for ZenohCommands {
    async fn send(&mut self, command: pb::PlatformCommand) -> Result<(), ParkReason> {
        self.put(&command);
        Ok(())
    }

    fn lost(&mut self) {}

    async fn end(self, status: Option<ServiceError>) {
        // The end goes out once the session is finished, with its summary: see `attach`.
        let _ = self.status.send(status);
    }
}

/// The `SessionEnded` of a finished session.
fn ended_message(status: Option<ServiceError>, info: pb::SessionInfo) -> pb::SessionEnded {
    let (code, message) = match status {
        Some(e) => (e.kind.grpc_code() as i32, e.message),
        None => (0, String::new()),
    };
    pb::SessionEnded {
        code,
        message,
        info: Some(info),
    }
}

/// A session's command side on Zenoh: the sink, and what publishes its end.
pub struct CommandSide {
    /// The session task's sink.
    pub sink: ZenohCommands,
    ending: Ending,
}

/// What publishes a session's end once it is finished.
struct Ending {
    end_publisher: Arc<Queued>,
    /// A live session's end goes through its commands' queue, after them.
    route: Route,
    owner: Arc<Owner>,
    token: zenoh::liveliness::LivelinessToken,
    status: tokio::sync::oneshot::Receiver<Option<ServiceError>>,
}

fn declare_failed(id: &str, what: &str) -> impl FnOnce(zenoh::Error) -> ServiceError {
    let what = format!("declaring {what} of session {id} on Zenoh");
    move |e: zenoh::Error| ServiceError::internal(&what, e)
}

/// How long the session's liveliness token outlives the end it follows.
const END_BEFORE_TOKEN: std::time::Duration = std::time::Duration::from_millis(500);

/// How a session's commands go out.
#[derive(Clone)]
pub enum Route {
    /// A live session's: priority `RealTime`, congestion control `Drop` (it never waits for a
    /// subscriber), put from Zenoh's transmit thread through this queue.
    Live(Outbox),
    /// A replay's: priority `DataHigh`, `Block` (it loses nothing: as fast as possible is as fast
    /// as its subscriber takes them), put from the replay's own thread. A put that waits for room
    /// holds its link's queue for its priority, so a replay never shares live commands' priority:
    /// a live command to the same subscriber would wait behind it, on the transmit thread.
    Replay,
}

impl CommandSide {
    /// Declares the command publishers and the session's liveliness token.
    pub async fn declare(
        zenoh: &zenoh::Session,
        owner: Arc<Owner>,
        id: &str,
        route: Route,
    ) -> Result<Self, ServiceError> {
        let (commands, priority) = match route {
            Route::Live(_) => (CongestionControl::Drop, Priority::RealTime),
            Route::Replay => (CongestionControl::Block, Priority::DataHigh),
        };
        let publisher = zenoh
            .declare_publisher(keys::command(id))
            .express(false)
            .priority(priority)
            .congestion_control(commands)
            .encoding(Encoding::APPLICATION_PROTOBUF.with_schema(keys::PLATFORM_COMMAND_SCHEMA))
            .await
            .map_err(declare_failed(id, "the command publisher"))?;
        // The end goes out on the same key and priority (so after every command), with the same
        // congestion control: a live session's end never waits for a stuck subscriber (with
        // `Block` it waited, and with it every client's end, while a monitor's link stayed full).
        let end_publisher = zenoh
            .declare_publisher(keys::command(id))
            .express(true)
            .priority(priority)
            .congestion_control(commands)
            .await
            .map_err(declare_failed(id, "the end publisher"))?;
        let token = zenoh
            .liveliness()
            .declare_token(keys::live_session(id))
            .await
            .map_err(declare_failed(id, "the session liveliness token"))?;
        let (status_tx, status_rx) = tokio::sync::oneshot::channel();
        Ok(Self {
            sink: ZenohCommands {
                publisher: Queued::new(publisher),
                route: route.clone(),
                owner: Arc::clone(&owner),
                failed: false,
                status: status_tx,
            },
            ending: Ending {
                end_publisher: Queued::new(end_publisher),
                route,
                owner,
                token,
                status: status_rx,
            },
        })
    }

    /// Splits into the sink (for the session task) and a task, kept by `tracker`, that publishes
    /// the end once the session is finished.
    pub fn publish_end_when_done(
        self,
        registry: &Arc<Registry>,
        tracker: &tokio_util::task::TaskTracker,
        id: &str,
    ) -> ZenohCommands {
        let Ending {
            end_publisher,
            route,
            owner,
            token,
            status,
        } = self.ending;
        let registry = Arc::clone(registry);
        let id = id.to_owned();
        tracker.spawn(async move {
            // No status: the task failed before its end (the registry has stored why).
            let status = status.await.unwrap_or_else(|_| {
                Some(ServiceError::new(
                    ErrorKind::Internal,
                    "the session task failed",
                ))
            });
            match registry.ended(&id).await {
                Ok(info) => {
                    // The proof, then the `SessionEnded` it proves.
                    let mut ended = ended_message(status, info).encode_to_vec();
                    let mut end = owner.seal_sent(What::Ended, &mut ended).to_vec();
                    end.extend_from_slice(&ended);
                    let sent = match route {
                        Route::Live(outbox) => outbox.delete(end_publisher, end).await,
                        // A replay's blocking put may wait for a congested subscriber: off the
                        // runtime's workers.
                        Route::Replay => tokio::task::spawn_blocking(move || {
                            end_publisher.publisher().delete().attachment(end).wait()
                        })
                        .await
                        .map_err(|e| e.to_string())
                        .and_then(|put| put.map_err(|e| e.to_string())),
                    };
                    if let Err(e) = sent {
                        tracing::warn!(session = %id, "publishing the end: {e}");
                    }
                }
                Err(e) => tracing::error!(session = %id, "waiting for the end: {e}"),
            }
            // The token's withdrawal is a declaration, which Zenoh sends at a higher priority
            // than the end's data: withdrawn at once, it could overtake an end still queued on
            // a busy link (seen over TLS), and the client would read a server gone without an end.
            tokio::time::sleep(END_BEFORE_TOKEN).await;
            drop(token);
        });
        self.sink
    }
}

/// Waits until the client's liveliness token `key` (which only the session key's holder can
/// name, and which the client library declares once it has subscribed to the commands) is seen,
/// at most `wait`; true if it was. A replay starts then, so its requester misses no command —
/// any other subscriber to the command key (a monitor) does not start it.
pub async fn wait_for_client(zenoh: &zenoh::Session, key: &str, wait: std::time::Duration) -> bool {
    let Ok(tokens) = zenoh
        .liveliness()
        .declare_subscriber(key)
        .history(true)
        .with(zenoh::handlers::FifoChannel::new(4))
        .await
    else {
        return false;
    };
    tokio::time::timeout(wait, async {
        while let Ok(sample) = tokens.recv_async().await {
            // Only a token on the exact key is the client's (a wildcard one covers it too).
            if sample.kind() == SampleKind::Put && sample.key_expr().as_str() == key {
                return true;
            }
        }
        false
    })
    .await
    .unwrap_or(false)
}

/// Declares a just-opened session's Zenoh side and starts it.
pub async fn attach(
    zenoh: &zenoh::Session,
    outbox: &Outbox,
    registry: &Arc<Registry>,
    tracker: &tokio_util::task::TaskTracker,
    id: &str,
) -> Result<(), ServiceError> {
    let owner = registry.owner(id)?;
    let pushed = Pushed::new();
    let subscriber = step_states(
        zenoh,
        keys::state(id),
        Arc::clone(&owner),
        Arc::clone(registry),
        Arc::clone(&pushed),
    )
    .await
    .map_err(declare_failed(id, "the state subscriber"))?;
    let client_key = keys::live_client(id, owner.key());
    let (client_subscriber, client) = watch_client_token(zenoh, client_key.clone())
        .await
        .map_err(declare_failed(id, "the client liveliness subscriber"))?;
    let commands =
        CommandSide::declare(zenoh, Arc::clone(&owner), id, Route::Live(outbox.clone())).await?;
    // The subscribers stay declared while the session's task waits on this, until it parks.
    let lost = async move {
        let _declared = (subscriber, client_subscriber);
        client_lost(client, client_key).await
    };
    // The closure runs only once the stream starts: before that there is no end to publish.
    registry
        .start_pushed(
            id,
            &pushed,
            |_| commands.publish_end_when_done(registry, tracker, id),
            lost,
            // What still arrives once it parks is dropped in the callback.
            || None::<Silent>,
            FirstState::Within(IDLE_OPEN_TIMEOUT),
        )
        .await
}
