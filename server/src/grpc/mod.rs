//! The gRPC transport: service `motion.v1.MotionCueing` (DESIGN.md §9).
//!
//! A thin adapter over [`crate::sessions`]: requests go to the registry, and a `StreamSession`
//! becomes a session's state source and command sink ([`stream`]). Errors become
//! `tonic::Status` here, with the message naming the field, the value and the bound.

pub mod stream;

use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;

use futures::Stream;
use motion_proto::v1 as pb;
use motion_proto::v1::motion_cueing_server::MotionCueing;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};

use crate::sessions::{FirstState, Registry, open};
use stream::{COMMAND_QUEUE, GrpcCommands, GrpcStates};

/// Request metadata key carrying the session id on `StreamSession`.
pub const SESSION_ID_METADATA: &str = "motion-session-id";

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

type CommandStream =
    Pin<Box<dyn Stream<Item = Result<pb::PlatformCommand, Status>> + Send + 'static>>;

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
        let (tx, rx) = tokio::sync::mpsc::channel(COMMAND_QUEUE);
        self.registry
            .start_stream(
                &id,
                GrpcStates(request.into_inner()),
                |params| GrpcCommands::new(tx, Duration::from_secs_f64(params.watchdog_timeout_s)),
                FirstState::Watchdog,
            )
            .await?;
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    async fn close_session(
        &self,
        request: Request<pb::CloseSessionRequest>,
    ) -> Result<Response<pb::SessionInfo>, Status> {
        Ok(Response::new(
            self.registry
                .close(&request.into_inner().session_id)
                .await?,
        ))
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
