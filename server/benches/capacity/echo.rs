//! The gRPC echo baseline of the benchmarks: the service's gRPC interface answering every state
//! with one command of the real size (its `seq` and `time_s` the state's) and doing nothing
//! else. The capacity benchmark serves it as its gRPC floor (`floor.rs`, served as
//! `motion-server` serves gRPC), the latency benchmark (`benches/latency.rs`, which includes this
//! file) as its tonic echo (served with tonic's defaults).

use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};

use futures::{Stream, StreamExt as _};
use motion_client::v1;
use motion_proto::v1::motion_cueing_server::{MotionCueing, MotionCueingServer};
use tonic::{Request, Response, Status, Streaming};

/// Opens sessions of fresh ids and answers each state with its command.
pub struct Echo {
    command: v1::PlatformCommand,
    opened: AtomicU64,
}

/// The echo as a tonic service, answering with `command`.
pub fn service(command: v1::PlatformCommand) -> MotionCueingServer<Echo> {
    MotionCueingServer::new(Echo {
        command,
        opened: AtomicU64::new(0),
    })
}

type Commands = Pin<Box<dyn Stream<Item = Result<v1::PlatformCommand, Status>> + Send>>;

#[tonic::async_trait]
impl MotionCueing for Echo {
    async fn open_session(
        &self,
        _: Request<v1::OpenSessionRequest>,
    ) -> Result<Response<v1::OpenSessionResponse>, Status> {
        let n = self.opened.fetch_add(1, Ordering::Relaxed);
        Ok(Response::new(v1::OpenSessionResponse {
            session_id: format!("echo-{n}"),
            // A key of the right form: the client keeps it and shows it back, unchecked here.
            session_key: "00".repeat(32),
            ..Default::default()
        }))
    }
    type StreamSessionStream = Commands;
    async fn stream_session(
        &self,
        request: Request<Streaming<v1::VehicleState>>,
    ) -> Result<Response<Commands>, Status> {
        let template = self.command.clone();
        let answers = request.into_inner().map(move |state| {
            let state = state?;
            Ok(v1::PlatformCommand {
                seq: state.seq,
                time_s: state.time_s,
                ..template.clone()
            })
        });
        Ok(Response::new(Box::pin(answers)))
    }
    async fn close_session(
        &self,
        _: Request<v1::CloseSessionRequest>,
    ) -> Result<Response<v1::SessionInfo>, Status> {
        Ok(Response::new(v1::SessionInfo::default()))
    }
    async fn get_session(
        &self,
        _: Request<v1::GetSessionRequest>,
    ) -> Result<Response<v1::SessionInfo>, Status> {
        Ok(Response::new(v1::SessionInfo::default()))
    }
    type ReplaySessionStream = Commands;
    async fn replay_session(
        &self,
        _: Request<v1::ReplaySessionRequest>,
    ) -> Result<Response<Commands>, Status> {
        Err(Status::unimplemented("the echo baseline replays nothing"))
    }
}
