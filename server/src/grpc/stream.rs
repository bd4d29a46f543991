//! A gRPC `StreamSession` as a session's source and sink: states from the request stream,
//! commands into a bounded queue that becomes the response stream.
//!
//! A client that stops reading for longer than the watchdog timeout, or vanishes, breaks the
//! stream, and the session parks on its own; the stream ends with the status of
//! [`crate::sessions::end_status`].

use std::time::Duration;

use motion_proto::v1 as pb;
use tokio::sync::mpsc;
use tonic::{Status, Streaming};

use crate::session::ParkReason;
use crate::sessions::{CommandSink, Inbound, ServiceError, StateSource};

/// Commands queued toward one client before the session waits for it (at most the watchdog
/// timeout, then the session parks).
pub const COMMAND_QUEUE: usize = 256;

/// How long the session waits to hand its final status to a slow client.
const FINAL_STATUS_WAIT: Duration = Duration::from_secs(2);

/// The request stream of states.
pub struct GrpcStates(pub Streaming<pb::VehicleState>);

impl StateSource for GrpcStates {
    async fn next(&mut self) -> Inbound {
        match self.0.message().await {
            Ok(Some(state)) => Inbound::State(state),
            Ok(None) => Inbound::Ended,
            Err(status) => Inbound::Lost(status.message().to_owned()),
        }
    }
}

/// The client's side of the stream as the session sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Client {
    /// Reading commands.
    Reading,
    /// Read nothing for the whole patience: still sent to, without waiting.
    Slow,
    /// Gone.
    Gone,
}

/// The response stream of commands, through a bounded queue.
pub struct GrpcCommands {
    tx: mpsc::Sender<Result<pb::PlatformCommand, Status>>,
    patience: Duration,
    client: Client,
}

impl GrpcCommands {
    /// A sink into `tx` that waits at most `patience` (the watchdog timeout) for a full queue.
    pub fn new(tx: mpsc::Sender<Result<pb::PlatformCommand, Status>>, patience: Duration) -> Self {
        Self {
            tx,
            patience,
            client: Client::Reading,
        }
    }
}

impl CommandSink for GrpcCommands {
    async fn send(&mut self, command: pb::PlatformCommand) -> Result<(), ParkReason> {
        match self.client {
            Client::Gone => Ok(()),
            Client::Slow => {
                if let Err(mpsc::error::TrySendError::Closed(_)) = self.tx.try_send(Ok(command)) {
                    self.client = Client::Gone;
                }
                Ok(())
            }
            Client::Reading => match self.tx.send_timeout(Ok(command), self.patience).await {
                Ok(()) => Ok(()),
                Err(mpsc::error::SendTimeoutError::Timeout(_)) => {
                    self.client = Client::Slow;
                    Err(ParkReason::StreamBroken(format!(
                        "the client read no command for {} ms",
                        self.patience.as_millis()
                    )))
                }
                Err(mpsc::error::SendTimeoutError::Closed(_)) => {
                    self.client = Client::Gone;
                    Err(ParkReason::StreamBroken(
                        "the client stopped receiving".into(),
                    ))
                }
            },
        }
    }

    fn lost(&mut self) {
        self.client = Client::Gone;
    }

    /// Ends the stream with `status`, waiting up to [`FINAL_STATUS_WAIT`] (or the patience, if
    /// longer) for a slow client to make room.
    async fn end(self, status: Option<ServiceError>) {
        if let Some(status) = status
            && self.client != Client::Gone
        {
            let _ = self
                .tx
                .send_timeout(Err(status.into()), self.patience.max(FINAL_STATUS_WAIT))
                .await;
        }
    }
}
