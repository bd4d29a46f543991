//! A gRPC `StreamSession` as a session stepped in its response stream, with the request stream
//! as its state source once it parks; and the bounded queue of commands a replay (and a parking
//! session) sends into, which becomes a response stream.
//!
//! While the session streams, it is stepped where its commands are wanted: the response stream
//! ([`Stepped`]), when hyper polls it for the next command, reads the next state, steps the
//! session ([`crate::sessions::pushed`]) and hands the command over, in the one task hyper runs
//! per stream. A session task between the two (as the first version had) cost each state two
//! more task wake-ups. The session's own task keeps the clocks: the watchdog, a park request,
//! the client's loss; once the session parks it takes the request stream and parks on the
//! server's own clock, as every session does.
//!
//! A client that stops reading for longer than the watchdog timeout (hyper polls the stream no
//! more once the client's flow-control window is full), or vanishes, breaks the stream, and the
//! session parks on its own. A client faster than the disk is slowed: its next state is read
//! only once the recording's writer has caught up, and that wait is not counted as its silence
//! (for at most [`crate::sessions::pushed::HELD_AT_MOST`]: a client that stops reading during
//! the wait is parked once the watchdog timeout and that have passed).
//! The response stream always ends with the status of [`crate::sessions::end_status`]: it is
//! handed over beside the queue, not through it, so a full queue never turns it into `OK`. The
//! request stream is read to its end even after the session has parked
//! ([`StateSource::DRAIN_AFTER_END`]): h2 keeps the frames nobody reads, and past its budget it
//! ends the whole connection (`ENHANCE_YOUR_CALM`), every other session on it included.

use std::collections::VecDeque;
use std::pin::Pin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll, Wake, Waker};
use std::time::Duration;

use futures::StreamExt as _;
use motion_proto::v1 as pb;
use tokio::sync::{mpsc, oneshot};
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Code, Status, Streaming};

use crate::recording::Backlog;
use crate::session_core::ParkReason;
use crate::sessions::pushed::{PushSink, Pushed};
use crate::sessions::{CommandSink, Inbound, ServiceError, StateSource};

/// Commands queued toward one client (a replay's, a parking session's) before the sender waits
/// for it (at most its patience; a replay then parks).
pub const COMMAND_QUEUE: usize = 256;

/// A response stream of commands.
pub type CommandStream =
    Pin<Box<dyn futures::Stream<Item = Result<pb::PlatformCommand, Status>> + Send>>;

/// The request stream of states.
pub struct GrpcStates(pub Streaming<pb::VehicleState>);

impl StateSource for GrpcStates {
    const DRAIN_AFTER_END: bool = true;

    async fn next(&mut self) -> Inbound {
        GrpcStates::inbound(self.0.message().await)
    }
}

impl GrpcStates {
    /// What the request stream's next message is to the session.
    fn inbound(next: Result<Option<pb::VehicleState>, Status>) -> Inbound {
        match next {
            Ok(Some(state)) => Inbound::State(state),
            Ok(None) => Inbound::Ended,
            // tonic's decoder: over the message size limit, or not a protobuf message. The
            // request stream cannot go on after either, but the client is there to be told.
            Err(status)
                if status.code() == Code::OutOfRange
                    && status
                        .message()
                        .starts_with("Error, decoded message length too large") =>
            {
                Inbound::Broken(ParkReason::BadMessage {
                    too_large: true,
                    why: status.message().to_owned(),
                })
            }
            Err(status)
                if status.code() == Code::Internal
                    && status.message().starts_with("failed to decode") =>
            {
                Inbound::Broken(ParkReason::BadMessage {
                    too_large: false,
                    why: status.message().to_owned(),
                })
            }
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

/// The response stream of commands, through a bounded queue, and its final status.
pub struct GrpcCommands {
    tx: mpsc::Sender<Result<pb::PlatformCommand, Status>>,
    /// Taken by [`CommandSink::end`]; still here when dropped, the session failed (its task,
    /// or a step that panicked).
    status: Option<oneshot::Sender<Status>>,
    patience: Duration,
    client: Client,
}

impl Drop for GrpcCommands {
    /// A sink dropped before its end (the session failed) ends the stream `INTERNAL`, never
    /// `OK`.
    fn drop(&mut self) {
        if let Some(status) = self.status.take() {
            let _ = status.send(Status::internal(
                "the session failed inside the server before it ended",
            ));
        }
    }
}

impl GrpcCommands {
    /// A sink that waits at most `patience` (the watchdog timeout) for a full queue, and the
    /// response stream it feeds: every command, then the final status once the session ends
    /// with one (none: the stream ends `OK`).
    pub fn new(patience: Duration) -> (Self, CommandStream) {
        let (tx, rx) = mpsc::channel(COMMAND_QUEUE);
        let (status, last) = oneshot::channel();
        let sink = Self {
            tx,
            status: Some(status),
            patience,
            client: Client::Reading,
        };
        let last = futures::stream::once(last).filter_map(|s| async move { s.ok().map(Err) });
        (sink, Box::pin(ReceiverStream::new(rx).chain(last)))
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

    fn not_reading(&mut self) {
        if self.client == Client::Reading {
            self.client = Client::Slow;
        }
    }

    /// Ends the stream with `status`: after the commands still queued, whenever the client
    /// reads them.
    async fn end(mut self, status: Option<ServiceError>) {
        let sender = self.status.take();
        if let (Some(sender), Some(status)) = (sender, status) {
            let _ = sender.send(status.into());
        }
    }
}

/// The commands of the states a response stream steps, handed straight to it.
type SteppedSlot = Arc<Mutex<VecDeque<pb::PlatformCommand>>>;

/// A stepped session's sink: the command of each state the response stream steps goes straight
/// to that stream, which hands it over before anything else; parking commands and the final
/// status go through the queue ([`GrpcCommands`]). (Not the queue for both: tokio's cooperative
/// budget may hold the queue's receiver back while the stream goes on stepping states, and the
/// queue would overflow.)
pub struct SteppedCommands {
    queue: GrpcCommands,
    stepped: SteppedSlot,
}

impl SteppedCommands {
    /// A sink that waits at most `patience` (the watchdog timeout) for a parking command to
    /// be taken, and the response stream's queue.
    pub fn new(patience: Duration) -> (Self, SteppedSlot, CommandStream) {
        let (queue, commands) = GrpcCommands::new(patience);
        let stepped = Arc::new(Mutex::new(VecDeque::with_capacity(1)));
        let sink = Self {
            queue,
            stepped: Arc::clone(&stepped),
        };
        (sink, stepped, commands)
    }
}

impl PushSink for SteppedCommands {
    fn send_now(&mut self, command: pb::PlatformCommand) {
        lock(&self.stepped).push_back(command);
    }
}

impl CommandSink for SteppedCommands {
    async fn send(&mut self, command: pb::PlatformCommand) -> Result<(), ParkReason> {
        self.queue.send(command).await
    }

    fn lost(&mut self) {
        self.queue.lost();
    }

    fn not_reading(&mut self) {
        self.queue.not_reading();
    }

    async fn end(self, status: Option<ServiceError>) {
        self.queue.end(status).await;
    }
}

/// The request stream, read by the response stream while the session streams and taken by the
/// session's task once it parks.
pub type SharedStates = Arc<Mutex<Option<GrpcStates>>>;

/// Locks `m`; nothing in this module that holds one of its locks can leave it half done.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// The request stream of a session, shared with its response stream, and the taking of it for
/// the session's task once it parks.
pub fn shared_states(states: Streaming<pb::VehicleState>) -> SharedStates {
    Arc::new(Mutex::new(Some(GrpcStates(states))))
}

/// Takes the request stream from the response stream (`None`: it has ended).
pub fn take_states(states: &SharedStates) -> Option<GrpcStates> {
    lock(states).take()
}

/// The waker the request stream is polled with: a state that arrives wakes the response
/// stream's task, and until hyper polls that stream again the client counts as not reading
/// (hyper polls it only while the client's flow-control window has room).
struct StateWaker {
    pushed: Arc<Pushed<SteppedCommands>>,
    /// The task of the last poll.
    task: Mutex<Option<Waker>>,
}

impl Wake for StateWaker {
    fn wake(self: Arc<Self>) {
        self.wake_by_ref();
    }

    fn wake_by_ref(self: &Arc<Self>) {
        self.pushed.mark_unread();
        let task = lock(&self.task);
        if let Some(task) = task.as_ref() {
            task.wake_by_ref();
        }
    }
}

/// The response stream of a session stepped inline (see the module): each poll hands over what
/// is queued (the last state's command, parking commands, the final status), or reads and steps
/// the next state.
///
/// Whether the client reads its commands is told from the polls: once a state has come in
/// after the last poll (or a command was handed over, and tonic has not polled again: its
/// buffer was full), the stream has work to do, and only hyper's wait for the client's
/// flow-control window keeps it from being polled. Should the watchdog pass then, the session
/// parks for a client that read no command.
pub struct Stepped {
    pushed: Arc<Pushed<SteppedCommands>>,
    states: SharedStates,
    /// The command of the state just stepped.
    stepped: SteppedSlot,
    /// The request stream's waker ([`StateWaker`]), and what it wraps.
    state_waker: Waker,
    waker: Arc<StateWaker>,
    commands: CommandStream,
    /// The session's recording buffer, while the stream reads states: whether the client
    /// outruns the disk.
    backlog: Option<Backlog>,
    /// The wait for the writer before the next state is read.
    waiting: Option<Pin<Box<dyn Future<Output = ()> + Send>>>,
    /// Dropped with the stream (the client is gone, or the stream is over): the session's
    /// task learns of it.
    _gone: oneshot::Sender<()>,
}

impl Stepped {
    /// The response stream of the session `pushed` (started, the commands of its steps put in
    /// `stepped`, the others queued to `commands`), reading `states`; `gone` is dropped with
    /// it.
    pub fn new(
        pushed: Arc<Pushed<SteppedCommands>>,
        states: SharedStates,
        stepped: SteppedSlot,
        commands: CommandStream,
        gone: oneshot::Sender<()>,
    ) -> Self {
        let backlog = pushed.backlog();
        let waker = Arc::new(StateWaker {
            pushed: Arc::clone(&pushed),
            task: Mutex::new(None),
        });
        Self {
            state_waker: Waker::from(Arc::clone(&waker)),
            waker,
            pushed,
            states,
            stepped,
            commands,
            backlog,
            waiting: None,
            _gone: gone,
        }
    }

    /// Nothing to hand over yet, and the client is not waited for.
    fn pending(&self) -> Poll<Option<Result<pb::PlatformCommand, Status>>> {
        self.pushed.clear_unread();
        Poll::Pending
    }
}

impl futures::Stream for Stepped {
    type Item = Result<pb::PlatformCommand, Status>;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        let this = &mut *self;
        {
            let mut task = lock(&this.waker.task);
            if !task.as_ref().is_some_and(|t| t.will_wake(cx.waker())) {
                *task = Some(cx.waker().clone());
            }
        }
        loop {
            let stepped = lock(&this.stepped).pop_front();
            if let Some(command) = stepped {
                // Handed over: until hyper polls again, the client has not taken it.
                this.pushed.mark_unread();
                return Poll::Ready(Some(Ok(command)));
            }
            if let Poll::Ready(item) = this.commands.poll_next_unpin(cx) {
                if item.is_some() {
                    this.pushed.mark_unread();
                }
                return Poll::Ready(item);
            }
            if let Some(waiting) = &mut this.waiting {
                // Polled with the request stream's waker: once the writer has caught up, the
                // stream has work again, and hyper's not polling it says the client is not
                // reading.
                this.pushed.clear_unread();
                if waiting
                    .as_mut()
                    .poll(&mut Context::from_waker(&this.state_waker))
                    .is_pending()
                {
                    return Poll::Pending;
                }
                this.waiting = None;
                this.pushed.release_watchdog();
            } else if let Some(backlog) = this.backlog.as_ref().filter(|b| b.behind()) {
                // A client faster than the disk: its next state waits for the writer (the
                // stream's flow control slows the client).
                this.pushed.hold_watchdog();
                this.waiting = Some(Box::pin(backlog.clone().caught_up()));
                continue;
            }
            let mut states = lock(&this.states);
            // Taken by the session's task (it parks) or ended: only the queue is left.
            let Some(source) = states.as_mut() else {
                drop(states);
                this.backlog = None;
                return this.pending();
            };
            // Cleared before the poll that registers the waker, so a state that comes in
            // right after it is not missed; what it said is kept for the state this poll reads
            // (it may be late for having waited on a client that did not read).
            let unread = this.pushed.take_unread();
            let Poll::Ready(next) = source
                .0
                .poll_next_unpin(&mut Context::from_waker(&this.state_waker))
            else {
                return Poll::Pending;
            };
            let inbound = GrpcStates::inbound(next.transpose());
            if !inbound.goes_on() {
                *states = None;
            }
            drop(states);
            this.pushed.restore_unread(unread);
            this.pushed.push(|_| Some(inbound));
        }
    }
}
