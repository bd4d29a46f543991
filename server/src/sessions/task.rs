//! One streaming session's task, whatever the transport: states in, commands out, the watchdog,
//! and parking on the server's own clock.
//!
//! A transport hands the task a [`StateSource`] (what arrived: a state, a message that could not
//! be read as one, the end of the stream, a lost client) and a [`CommandSink`] (where commands go).
//! Each state is answered as soon as it is computed, with its `seq`; a message that could not be
//! read is refused like a bad state and answered with the last readable state's `seq`. The
//! watchdog deadline moves only on a valid state. Other sessions never wait for this one: each has
//! its own task. Recording is a non-blocking hand-off to the writer thread.

use std::sync::atomic::Ordering;
use std::time::Duration;

use motion_cueing::RejectReason;
use motion_proto::v1 as pb;
use tokio::sync::watch;
use tokio::time::{Instant, MissedTickBehavior};

use super::registry::Slot;
use super::{ErrorKind, ServiceError};
use crate::recording::Recorder;
use crate::session::{ParkReason, SessionCore};
use crate::wire::{command_to_wire, sample_from_wire};

/// Refused states logged one by one per session before only every hundredth is.
const REFUSALS_LOGGED: u64 = 20;

/// What a transport received for a session.
#[derive(Debug)]
pub enum Inbound {
    /// A vehicle state.
    State(pb::VehicleState),
    /// A message that is not a vehicle state: refused and counted; the session goes on.
    Unreadable {
        /// Why, as the command's `reject_reason` says it.
        reason: RejectReason,
        /// The decoder's own words, for the log.
        detail: String,
    },
    /// The client ended its stream: the session parks normally.
    Ended,
    /// The client is gone (transport error, lost liveliness): the session parks.
    Lost(String),
    /// The stream cannot go on (a message it cannot read past), but the client is there: the
    /// session parks for this reason and the client is told.
    Broken(ParkReason),
}

impl Inbound {
    /// Whether more may come after this.
    fn goes_on(&self) -> bool {
        matches!(self, Inbound::State(_) | Inbound::Unreadable { .. })
    }
}

/// Where a session's states come from.
pub trait StateSource: Send {
    /// Whether what still arrives after the session ended must be read (and thrown away) until
    /// the stream ends, rather than left: gRPC, whose connection h2 would end over frames
    /// nobody reads.
    const DRAIN_AFTER_END: bool = false;

    /// The next thing received (cancel-safe: the task selects on it with its timers).
    fn next(&mut self) -> impl Future<Output = Inbound> + Send;
}

/// Longest a client may go on sending after its session ended before its stream is dropped
/// (h2 then resets that stream alone).
pub const DRAIN_LIMIT: Duration = Duration::from_secs(30);

/// Reads and throws away what `source` still gets until its stream ends, `stop` (the server's
/// shutdown) fires, or [`DRAIN_LIMIT`] has passed.
pub async fn drain(mut source: impl StateSource, stop: tokio_util::sync::CancellationToken) {
    tokio::select! {
        () = stop.cancelled() => {}
        () = tokio::time::sleep(DRAIN_LIMIT) => {}
        () = async { while source.next().await.goes_on() {} } => {}
    }
}

/// Where a session's commands go.
pub trait CommandSink: Send {
    /// Sends a command; `Err` with the reason to park when the client just stopped taking them.
    fn send(
        &mut self,
        command: pb::PlatformCommand,
    ) -> impl Future<Output = Result<(), ParkReason>> + Send;
    /// The client is gone: nothing more needs to reach it.
    fn lost(&mut self);
    /// The session has parked; `status` is why, when it was not the client's doing.
    fn end(self, status: Option<ServiceError>) -> impl Future<Output = ()> + Send;
}

/// How long the task waits for the first state, and what it parks for when none comes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FirstState {
    /// Within the watchdog timeout, as every later one (gRPC: the client started a stream).
    Watchdog,
    /// Within this time (Zenoh: the session starts at open; the watchdog arms on the first
    /// state, and a client that never publishes is treated as one that never streamed).
    Within(Duration),
}

/// The status a stream ends with after parking for `reason` (`None`: it ends normally).
pub fn end_status(reason: &ParkReason) -> Option<ServiceError> {
    let kind = match reason {
        ParkReason::Closed
        | ParkReason::StreamEnded
        | ParkReason::ReplayEnded
        | ParkReason::NeverStreamed { .. } => {
            return None;
        }
        ParkReason::Watchdog { .. } => ErrorKind::DeadlineExceeded,
        // A client that stopped reading, if it reads again, learns why.
        ParkReason::TooManyRejections { .. } | ParkReason::StreamBroken(_) => ErrorKind::Aborted,
        ParkReason::Shutdown => ErrorKind::Unavailable,
        ParkReason::RecordingFailed(_) => ErrorKind::DataLoss,
        ParkReason::BadMessage {
            too_large: true, ..
        } => ErrorKind::ResourceExhausted,
        ParkReason::BadMessage { .. } => ErrorKind::InvalidArgument,
    };
    Some(ServiceError::new(kind, format!("parked: {reason}")))
}

fn record(
    recorder: &mut Option<Recorder>,
    core: &mut SessionCore,
    state: Option<pb::VehicleState>,
    command: &pb::PlatformCommand,
) {
    let Some(r) = recorder else { return };
    let result = match state {
        Some(s) => r.state(&s).and_then(|()| r.command(command)),
        None => r.command(command),
    };
    if let Err(e) = result {
        core.start_parking(ParkReason::RecordingFailed(e.to_string()));
    }
}

/// Runs the session until it is parked; returns it for the registry to finish, and the source
/// if its stream has not ended yet.
pub(super) async fn run<Source: StateSource>(
    slot: &Slot,
    mut core: SessionCore,
    mut recorder: Option<Recorder>,
    mut source: Source,
    mut sink: impl CommandSink,
    first: FirstState,
    mut park: watch::Receiver<Option<ParkReason>>,
) -> (SessionCore, Option<Recorder>, Option<Source>) {
    let params = *core.params();
    let watchdog = Duration::from_secs_f64(params.watchdog_timeout_s);
    let (first_wait, missed) = match first {
        FirstState::Watchdog => (
            watchdog,
            ParkReason::Watchdog {
                timeout_s: params.watchdog_timeout_s,
            },
        ),
        FirstState::Within(wait) => (
            wait,
            ParkReason::NeverStreamed {
                idle_s: wait.as_secs_f64(),
            },
        ),
    };
    let mut missed = Some(missed);
    // One timer for the session, moved on each valid state (no timer created per state).
    let watchdog_timer = tokio::time::sleep(first_wait);
    tokio::pin!(watchdog_timer);
    let mut last_seq = 0;
    let mut logged = 0u64;
    // Whether the source's stream may still bring something.
    let mut open = true;
    while core.park_reason().is_none() {
        tokio::select! {
            biased;
            changed = park.changed() => {
                let reason = park.borrow().clone();
                match (changed, reason) {
                    (Ok(()), Some(reason)) => core.start_parking(reason),
                    (Err(_), _) => core.start_parking(ParkReason::Shutdown),
                    _ => {}
                }
            }
            () = &mut watchdog_timer => {
                core.start_parking(missed.take().unwrap_or(ParkReason::Watchdog {
                    timeout_s: params.watchdog_timeout_s,
                }));
            }
            next = source.next() => {
                open = next.goes_on();
                let (state, sample) = match next {
                    Inbound::Ended => {
                        core.start_parking(ParkReason::StreamEnded);
                        continue;
                    }
                    Inbound::Lost(why) => {
                        sink.lost();
                        core.start_parking(ParkReason::StreamBroken(why));
                        continue;
                    }
                    Inbound::Broken(reason) => {
                        core.start_parking(reason);
                        continue;
                    }
                    Inbound::State(state) => {
                        last_seq = state.seq;
                        let sample = sample_from_wire(&state);
                        (Some(state), sample)
                    }
                    Inbound::Unreadable { reason, detail } => {
                        tracing::debug!(session = %slot.id, "unreadable message: {detail}");
                        (None, Err(reason))
                    }
                };
                let Some(outcome) = core.on_sample(sample) else { break };
                if outcome.valid {
                    if missed.take().is_some() {
                        tracing::debug!(session = %slot.id, "first state: the watchdog is armed");
                    }
                    watchdog_timer.as_mut().reset(Instant::now() + watchdog);
                } else if let Some(reason) = &outcome.command.command.rejection {
                    logged += 1;
                    if logged <= REFUSALS_LOGGED || logged.is_multiple_of(100) {
                        tracing::warn!(session = %slot.id, seq = last_seq, refused = logged, "refused state: {reason}");
                    }
                }
                let command = command_to_wire(last_seq, &outcome.command);
                let (samples, rejected) = core.counts();
                slot.live.samples.store(samples, Ordering::Relaxed);
                slot.live.rejected.store(rejected, Ordering::Relaxed);
                slot.live.set_phase(core.phase());
                record(&mut recorder, &mut core, state, &command);
                if let Err(reason) = sink.send(command).await {
                    core.start_parking(reason);
                }
            }
        }
    }
    if let Some(reason) = core.park_reason() {
        tracing::info!(session = %slot.id, "parking: {reason}");
    }
    slot.live.set_phase(core.phase());
    // Parking commands on the server's own clock at the nominal rate, until at neutral.
    let mut ticker = tokio::time::interval(Duration::from_secs_f64(1.0 / params.nominal_rate_hz));
    ticker.set_missed_tick_behavior(MissedTickBehavior::Delay);
    while let Some(phased) = core.park_tick() {
        // What the client still sends is read and thrown away (see `StateSource`).
        loop {
            tokio::select! {
                biased;
                _ = ticker.tick() => break,
                next = source.next(), if open => open = next.goes_on(),
            }
        }
        let command = command_to_wire(last_seq, &phased);
        record(&mut recorder, &mut core, None, &command);
        // A client that went away while parking changes nothing: the platform still parks.
        let _ = sink.send(command).await;
    }
    slot.live.set_phase(core.phase());
    sink.end(core.park_reason().and_then(end_status)).await;
    let rest = (open && Source::DRAIN_AFTER_END).then_some(source);
    (core, recorder, rest)
}
