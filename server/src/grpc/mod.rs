//! The gRPC transport: service `motion.v1.MotionCueing`.
//!
//! A thin adapter over [`crate::sessions`]: requests go to the registry, and a `StreamSession`
//! becomes a session stepped in its response stream, with the request stream as its source
//! once it parks ([`stream`]). Errors become
//! `tonic::Status` here, with the message naming the field, the value and the bound.

pub mod coalesce;
pub mod stream;

use std::sync::Arc;
use std::time::Duration;

use motion_proto::proof::SESSION_KEY_METADATA;
use motion_proto::v1 as pb;
use motion_proto::v1::motion_cueing_server::MotionCueing;
use tonic::{Request, Response, Status, Streaming};

use crate::sessions::pushed::Pushed;
use crate::sessions::{FirstState, Registry, open, replay_service};
use stream::{CommandStream, GrpcCommands, Stepped, SteppedCommands};
use tokio::sync::oneshot;

/// Request metadata key carrying the session id on `StreamSession`, and response metadata key
/// naming the new session of `ReplaySession`.
pub const SESSION_ID_METADATA: &str = "motion-session-id";

/// Response metadata key of `ReplaySession` carrying the encoded `ReplaySessionResponse`.
pub const REPLAY_METADATA: &str = "motion-replay-bin";

/// How long a replay waits for a client that reads no command before it parks: a replay has no
/// watchdog of its own to share, and a client may read commands more slowly than they are made.
pub const REPLAY_READ_TIMEOUT: Duration = Duration::from_secs(10);

/// The service.
#[derive(Clone)]
pub struct Service {
    registry: Arc<Registry>,
}

impl Service {
    /// A service over a registry.
    pub fn new(registry: Arc<Registry>) -> Self {
        Self { registry }
    }
}

#[tonic::async_trait]
impl MotionCueing for Service {
    async fn open_session(
        &self,
        request: Request<pb::OpenSessionRequest>,
    ) -> Result<Response<pb::OpenSessionResponse>, Status> {
        let opened = open::open(&self.registry, request.into_inner()).await?;
        Ok(Response::new(opened))
    }

    type StreamSessionStream = CommandStream;

    async fn stream_session(
        &self,
        request: Request<Streaming<pb::VehicleState>>,
    ) -> Result<Response<Self::StreamSessionStream>, Status> {
        let id = request
            .metadata()
            .get(SESSION_ID_METADATA)
            .ok_or_else(|| {
                Status::invalid_argument(format!("metadata `{SESSION_ID_METADATA}` is required"))
            })?
            .to_str()
            .map_err(|_| {
                Status::invalid_argument(format!("metadata `{SESSION_ID_METADATA}` is not text"))
            })?
            .to_owned();
        let key = request
            .metadata()
            .get(SESSION_KEY_METADATA)
            .and_then(|v| v.to_str().ok());
        // Not running: `start_pushed` says whether it ended or never was.
        if let Ok(owner) = self.registry.owner(&id) {
            owner.check_key(key)?;
        }
        let mut queues = None;
        let pushed = Pushed::new();
        let states = stream::shared_states(request.into_inner());
        let taken = Arc::clone(&states);
        // Never sent on: dropped with the response stream, when the client is gone.
        let (gone, lost) = oneshot::channel::<()>();
        self.registry
            .start_pushed(
                &id,
                &pushed,
                |params| {
                    let (sink, stepped, commands) =
                        SteppedCommands::new(Duration::from_secs_f64(params.watchdog_timeout_s));
                    queues = Some((stepped, commands));
                    sink
                },
                async move {
                    let _ = lost.await;
                    "the client stopped receiving".to_owned()
                },
                move || stream::take_states(&taken),
                FirstState::Watchdog,
            )
            .await?;
        let (stepped, commands) =
            queues.ok_or_else(|| Status::internal("the session made no stream"))?;
        Ok(Response::new(Box::pin(Stepped::new(
            pushed, states, stepped, commands, gone,
        ))))
    }

    async fn close_session(
        &self,
        request: Request<pb::CloseSessionRequest>,
    ) -> Result<Response<pb::SessionInfo>, Status> {
        let request = request.into_inner();
        let key = Some(request.session_key.as_str()).filter(|k| !k.is_empty());
        Ok(Response::new(
            self.registry
                .close_as_client(&request.session_id, key)
                .await?,
        ))
    }

    type ReplaySessionStream = CommandStream;

    async fn replay_session(
        &self,
        request: Request<pb::ReplaySessionRequest>,
    ) -> Result<Response<Self::ReplaySessionStream>, Status> {
        let opened = replay_service::open(&self.registry, request.into_inner()).await?;
        let id = opened.response.session_id.clone();
        let opened_response = opened.response.clone();
        let (sink, commands) = GrpcCommands::new(REPLAY_READ_TIMEOUT);
        if let Err(e) = opened.start(&self.registry, sink) {
            let _ = self.registry.close(&id).await;
            return Err(e.into());
        }
        let mut response = Response::new(commands);
        let value = id
            .parse()
            .map_err(|_| Status::internal(format!("session id {id} is not metadata")))?;
        let metadata = response.metadata_mut();
        metadata.insert(SESSION_ID_METADATA, value);
        metadata.insert_bin(
            REPLAY_METADATA,
            tonic::metadata::MetadataValue::from_bytes(&prost::Message::encode_to_vec(
                &opened_response,
            )),
        );
        Ok(response)
    }

    async fn get_session(
        &self,
        request: Request<pb::GetSessionRequest>,
    ) -> Result<Response<pb::SessionInfo>, Status> {
        Ok(Response::new(
            self.registry.info(&request.into_inner().session_id).await?,
        ))
    }
}
