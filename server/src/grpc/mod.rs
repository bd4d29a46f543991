//! The gRPC transport: service `motion.v1.MotionCueing` (DESIGN.md §9).
//!
//! A thin adapter: it resolves configurations, keeps the registry of live sessions, and runs one
//! task per streaming session ([`stream`]) that feeds the [`crate::session::SessionCore`] and
//! carries its commands away. Errors become `tonic::Status` here, with a message naming the field,
//! the value and the bound.

mod open;
mod registry;
pub mod stream;

use std::pin::Pin;
use std::sync::Arc;

use futures::Stream;
use motion_proto::v1 as pb;
use motion_proto::v1::motion_cueing_server::MotionCueing;
use tonic::{Request, Response, Status, Streaming};

pub use registry::Registry;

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
        let commands = self
            .registry
            .start_stream(&id, request.into_inner())
            .await?;
        Ok(Response::new(Box::pin(commands)))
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
