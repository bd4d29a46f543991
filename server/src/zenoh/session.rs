//! One session over Zenoh: its subscriber, publisher and liveliness, as the session task's
//! source and sink.
//!
//! Opening declares everything before the reply leaves, so nothing the client sends after the
//! reply is lost: the subscriber on the state key, the liveliness subscriber on the client's
//! token, the command publisher and the session's own token. Commands go out express, at priority
//! `RealTime` (nothing else the service sends uses it) with congestion control `Drop`: a
//! subscriber that cannot keep up loses commands, and the session never waits for it. When the
//! session has ended, a DELETE on the command key carries its `SessionEnded`, then the session's
//! token goes.

use std::sync::Arc;

use motion_proto::keys;
use motion_proto::v1 as pb;
use prost::Message as _;
use tokio::sync::watch;
use zenoh::bytes::Encoding;
use zenoh::handlers::{FifoChannel, FifoChannelHandler};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::{Sample, SampleKind};

use super::payload::decode_state;
use crate::session::ParkReason;
use crate::sessions::{
    CommandSink, ErrorKind, FirstState, IDLE_OPEN_TIMEOUT, Inbound, Registry, ServiceError,
    StateSource,
};

/// States queued from Zenoh toward the session before Zenoh's receiving thread waits (back
/// pressure on the client's link, as HTTP/2 flow control gives over gRPC).
pub const STATE_QUEUE: usize = 256;

type Fifo = Subscriber<FifoChannelHandler<Sample>>;

/// What the server has seen of the client's liveliness token.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ClientToken {
    /// None yet (a client need not declare one).
    Unseen,
    /// Declared.
    Present,
    /// Declared, then gone.
    Gone,
}

/// The state key and the client's liveliness token.
pub struct ZenohStates {
    states: Fifo,
    /// Kept declared while the session runs; its callback moves `client`.
    _client_subscriber: Subscriber<()>,
    client: watch::Receiver<ClientToken>,
    client_key: String,
    expected: Encoding,
}

impl ZenohStates {
    fn read(&self, sample: &Sample) -> Inbound {
        if sample.kind() == SampleKind::Delete {
            return Inbound::Ended;
        }
        let payload = sample.payload().to_bytes();
        let decoded = if *sample.encoding() == self.expected {
            decode_state(&payload, None)
        } else {
            decode_state(&payload, Some(&sample.encoding().to_string()))
        };
        match decoded {
            Ok(state) => Inbound::State(state),
            Err((reason, detail)) => Inbound::Unreadable { reason, detail },
        }
    }
}

impl StateSource for ZenohStates {
    async fn next(&mut self) -> Inbound {
        loop {
            if *self.client.borrow_and_update() == ClientToken::Gone {
                return Inbound::Lost(format!(
                    "the client's liveliness token {} disappeared",
                    self.client_key
                ));
            }
            tokio::select! {
                sample = self.states.recv_async() => return match sample {
                    Ok(sample) => self.read(&sample),
                    Err(_) => Inbound::Lost("the Zenoh session closed".into()),
                },
                changed = self.client.changed() => {
                    if changed.is_err() {
                        // The subscriber went with the Zenoh session, at shutdown; the registry
                        // parks the session then.
                        std::future::pending::<()>().await;
                    }
                }
            }
        }
    }
}

/// The command key.
pub struct ZenohCommands {
    publisher: Arc<Publisher<'static>>,
    failed: bool,
    /// Where the end status goes, for the `SessionEnded` published once the session is finished.
    status: tokio::sync::oneshot::Sender<Option<ServiceError>>,
}

impl CommandSink for ZenohCommands {
    async fn send(&mut self, command: pb::PlatformCommand) -> Result<(), ParkReason> {
        // Drop congestion control: returns at once (after at most Zenoh's `wait_before_drop`
        // when a link's queue has just filled) whether or not every subscriber got it.
        if let Err(e) = self.publisher.put(command.encode_to_vec()).await
            && !self.failed
        {
            self.failed = true;
            tracing::warn!(key = %self.publisher.key_expr(), "publishing commands: {e}");
        }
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

/// Declares a just-opened session's Zenoh side and starts it.
pub async fn attach(
    zenoh: &zenoh::Session,
    registry: &Arc<Registry>,
    tracker: &tokio_util::task::TaskTracker,
    id: &str,
) -> Result<(), ServiceError> {
    let failed = |what: &str| {
        let what = format!("declaring {what} of session {id} on Zenoh");
        move |e: zenoh::Error| ServiceError::internal(&what, e)
    };
    let states = zenoh
        .declare_subscriber(keys::state(id))
        .with(FifoChannel::new(STATE_QUEUE))
        .await
        .map_err(failed("the state subscriber"))?;
    let client_key = keys::live_client(id);
    let (token_seen, client) = watch::channel(ClientToken::Unseen);
    let client_subscriber = zenoh
        .liveliness()
        .declare_subscriber(&client_key)
        .history(true)
        .callback(move |sample| {
            token_seen.send_modify(|t| {
                *t = match (sample.kind(), *t) {
                    (SampleKind::Put, _) => ClientToken::Present,
                    (SampleKind::Delete, ClientToken::Present) => ClientToken::Gone,
                    (SampleKind::Delete, other) => other,
                }
            });
        })
        .await
        .map_err(failed("the client liveliness subscriber"))?;
    let publisher = zenoh
        .declare_publisher(keys::command(id))
        .express(true)
        .priority(Priority::RealTime)
        .congestion_control(CongestionControl::Drop)
        .encoding(Encoding::APPLICATION_PROTOBUF.with_schema(keys::PLATFORM_COMMAND_SCHEMA))
        .await
        .map_err(failed("the command publisher"))?;
    let publisher = Arc::new(publisher);
    let token = zenoh
        .liveliness()
        .declare_token(keys::live_session(id))
        .await
        .map_err(failed("the session liveliness token"))?;
    let source = ZenohStates {
        states,
        _client_subscriber: client_subscriber,
        client,
        client_key,
        expected: Encoding::APPLICATION_PROTOBUF.with_schema(keys::VEHICLE_STATE_SCHEMA),
    };
    let (status_tx, status_rx) = tokio::sync::oneshot::channel();
    let sink = ZenohCommands {
        publisher: Arc::clone(&publisher),
        failed: false,
        status: status_tx,
    };
    registry
        .start_stream(id, source, |_| sink, FirstState::Within(IDLE_OPEN_TIMEOUT))
        .await?;
    let registry = Arc::clone(registry);
    let id = id.to_owned();
    tracker.spawn(async move {
        // No status: the task failed before its end (the registry has stored why).
        let status = status_rx.await.unwrap_or_else(|_| {
            Some(ServiceError::new(
                ErrorKind::Internal,
                "the session task failed",
            ))
        });
        match registry.ended(&id).await {
            Ok(info) => {
                let end = ended_message(status, info).encode_to_vec();
                if let Err(e) = publisher.delete().attachment(end).await {
                    tracing::warn!(session = %id, "publishing the end: {e}");
                }
            }
            Err(e) => tracing::error!(session = %id, "waiting for the end: {e}"),
        }
        drop(token);
    });
    Ok(())
}
