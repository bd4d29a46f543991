//! What every streaming session is made of, whatever the transport: what a transport receives
//! ([`Inbound`]), the answer to each message, the watchdog, and parking on the server's own
//! clock.
//!
//! A transport steps its session where the messages arrive ([`super::pushed`]: Zenoh's
//! callback, a gRPC response stream) and hands the session's task a [`CommandSink`] (where
//! parking commands go) and, once the session parks, the [`StateSource`] still open, if any.
//! Each state is answered as soon as it is computed, with its `seq`; a message that could not be
//! read is refused like a bad state and answered with the last readable state's `seq`. The
//! watchdog deadline moves only on a valid state. Other sessions never wait for this one.
//! Recording is a non-blocking hand-off to the writer thread.

use std::sync::atomic::Ordering;
use std::time::Duration;

use motion_cueing::RejectReason;
use motion_proto::v1 as pb;
use tokio::sync::watch;
use tokio::time::{Instant, MissedTickBehavior};

use super::slot::Slot;
use super::{ErrorKind, ServiceError};
use crate::recording::Recorder;
use crate::session_core::{ParkReason, SessionCore};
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
    pub fn goes_on(&self) -> bool {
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
    /// The client is not taking commands now: later ones go out without waiting for it.
    fn not_reading(&mut self) {}
    /// The session has parked; `status` is why, when it was not the client's doing.
    fn end(self, status: Option<ServiceError>) -> impl Future<Output = ()> + Send;
}

/// How long the watchdog waits for the first state, and what the session parks for when none
/// comes.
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

/// What one inbound message came to.
#[expect(
    clippy::large_enum_variant,
    reason = "made and matched once per state: boxing the command would allocate on the hot path"
)]
pub(super) enum Answer {
    /// The command that answers it, and whether the state was valid (the watchdog moves).
    Command {
        command: pb::PlatformCommand,
        valid: bool,
    },
    /// The session parks now (the stream ended, broke or was lost); `lost`: the client is gone.
    Parks { lost: bool },
    /// The session had already begun parking: nothing to answer.
    Parked,
}

/// Answers a session's inbound messages one by one, for the transport that steps it
/// ([`super::pushed`]).
#[derive(Debug, Default)]
pub(super) struct Answerer {
    /// The `seq` of the last readable state: a command answers it.
    pub(super) last_seq: u64,
    /// Refusals so far (the log says the first few, then every hundredth).
    logged: u64,
}

impl Answerer {
    /// Steps `core` with `inbound`, keeps the live counters, records the pair; the command to
    /// send, if any.
    pub(super) fn answer(
        &mut self,
        slot: &Slot,
        core: &mut SessionCore,
        recorder: &mut Option<Recorder>,
        inbound: Inbound,
    ) -> Answer {
        let (state, sample) = match inbound {
            Inbound::Ended => {
                core.start_parking(ParkReason::StreamEnded);
                return Answer::Parks { lost: false };
            }
            Inbound::Lost(why) => {
                core.start_parking(ParkReason::StreamBroken(why));
                return Answer::Parks { lost: true };
            }
            Inbound::Broken(reason) => {
                core.start_parking(reason);
                return Answer::Parks { lost: false };
            }
            Inbound::State(state) => {
                self.last_seq = state.seq;
                let sample = sample_from_wire(&state);
                (Some(state), sample)
            }
            Inbound::Unreadable { reason, detail } => {
                tracing::debug!(session = %slot.id, "unreadable message: {detail}");
                (None, Err(reason))
            }
        };
        let Some(outcome) = core.on_sample(sample) else {
            return Answer::Parked;
        };
        if !outcome.valid
            && let Some(reason) = &outcome.command.command.rejection
        {
            self.logged += 1;
            if self.logged <= REFUSALS_LOGGED || self.logged.is_multiple_of(100) {
                tracing::warn!(session = %slot.id, seq = self.last_seq, refused = self.logged, "refused state: {reason}");
            }
        }
        let command = command_to_wire(self.last_seq, &outcome.command);
        let (samples, rejected) = core.counts();
        slot.live.samples.store(samples, Ordering::Relaxed);
        slot.live.rejected.store(rejected, Ordering::Relaxed);
        slot.live.set_phase(core.phase());
        slot.view
            .publish(state.as_ref(), &command, samples, rejected);
        record(recorder, core, state, &command);
        Answer::Command {
            command,
            valid: outcome.valid,
        }
    }
}

/// The watchdog's first wait, and what the session parks for when nothing valid comes in it.
fn first_wait(
    first: FirstState,
    params: &crate::session_core::SessionParams,
) -> (Duration, ParkReason) {
    match first {
        FirstState::Watchdog => (
            Duration::from_secs_f64(params.watchdog_timeout_s),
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
    }
}

/// The watchdog: its deadline moves on each valid state; what it parks for once it passes.
#[derive(Debug)]
pub(super) struct Watchdog {
    timeout: Duration,
    timeout_s: f64,
    /// Until the first valid state: why the session parks if none comes in the first wait.
    missed: Option<ParkReason>,
    deadline: Instant,
}

impl Watchdog {
    pub(super) fn new(first: FirstState, params: &crate::session_core::SessionParams) -> Self {
        let (wait, missed) = first_wait(first, params);
        Self {
            timeout: Duration::from_secs_f64(params.watchdog_timeout_s),
            timeout_s: params.watchdog_timeout_s,
            missed: Some(missed),
            deadline: Instant::now() + wait,
        }
    }

    /// A valid state came (of `session`): the deadline moves.
    pub(super) fn fed(&mut self, session: &str) {
        if self.missed.take().is_some() {
            tracing::debug!(session, "first state: the watchdog is armed");
        }
        self.deadline = Instant::now() + self.timeout;
    }

    /// The session could not read for `waited` (it waited for the disk): that is not the
    /// client's silence, so the deadline moves by as much.
    pub(super) fn postpone(&mut self, waited: Duration) {
        self.deadline += waited;
    }

    pub(super) fn deadline(&self) -> Instant {
        self.deadline
    }

    /// How long a valid state keeps the session.
    pub(super) fn timeout(&self) -> Duration {
        self.timeout
    }

    /// Why the session parks now that the deadline has passed.
    pub(super) fn missed(&mut self) -> ParkReason {
        self.missed.take().unwrap_or(ParkReason::Watchdog {
            timeout_s: self.timeout_s,
        })
    }
}

/// A source with nothing (more) to read: a session whose states arrive elsewhere (Zenoh's
/// callback drops what comes once it parks).
pub struct Silent;

impl StateSource for Silent {
    async fn next(&mut self) -> Inbound {
        std::future::pending().await
    }
}

/// Parks the session on the server's own clock at the nominal rate, until at neutral, sending
/// each parking command; reads and throws away what `source` still gets while `open`; then ends
/// the sink with the session's status.
pub(super) async fn park_to_neutral<Source: StateSource>(
    slot: &Slot,
    core: &mut SessionCore,
    recorder: &mut Option<Recorder>,
    last_seq: u64,
    source: &mut Source,
    open: &mut bool,
    mut sink: impl CommandSink,
) {
    if let Some(reason) = core.park_reason() {
        tracing::info!(session = %slot.id, "parking: {reason}");
    }
    slot.live.set_phase(core.phase());
    let rate_hz = core.params().nominal_rate_hz;
    let mut ticker = tokio::time::interval(Duration::from_secs_f64(1.0 / rate_hz));
    ticker.set_missed_tick_behavior(MissedTickBehavior::Delay);
    while let Some(phased) = core.park_tick() {
        // What the client still sends is read and thrown away (see `StateSource`).
        loop {
            tokio::select! {
                biased;
                _ = ticker.tick() => break,
                next = source.next(), if *open => *open = next.goes_on(),
            }
        }
        let command = command_to_wire(last_seq, &phased);
        let (samples, rejected) = core.counts();
        slot.view.publish(None, &command, samples, rejected);
        record(recorder, core, None, &command);
        // A client that went away while parking changes nothing: the platform still parks.
        let _ = sink.send(command).await;
    }
    slot.live.set_phase(core.phase());
    sink.end(core.park_reason().and_then(end_status)).await;
}

/// What a change of the registry's park request asks for: a reason to park, or `Shutdown` when
/// the registry is gone.
pub(super) fn requested(
    changed: Result<(), watch::error::RecvError>,
    park: &watch::Receiver<Option<ParkReason>>,
) -> Option<ParkReason> {
    match changed {
        Ok(()) => park.borrow().clone(),
        Err(_) => Some(ParkReason::Shutdown),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // The watchdog's rules on tokio's paused clock: time moves only when the test says so, so
    // each deadline is checked to the nanosecond. (Whole sessions, on a real store, are tested
    // in `pushed`, on real time.)

    fn params(watchdog_timeout_s: f64) -> crate::session_core::SessionParams {
        crate::session_core::SessionParams {
            watchdog_timeout_s,
            ..Default::default()
        }
    }

    #[tokio::test(flavor = "current_thread", start_paused = true)]
    async fn the_watchdog_moves_its_deadline_on_each_valid_state_and_parks_for_it() {
        let start = Instant::now();
        let mut watchdog = Watchdog::new(FirstState::Watchdog, &params(0.1));
        // gRPC: the first state is due within the timeout, as every later one.
        assert_eq!(watchdog.deadline(), start + Duration::from_millis(100));
        tokio::time::advance(Duration::from_millis(70)).await;
        watchdog.fed("s");
        assert_eq!(watchdog.deadline(), start + Duration::from_millis(170));
        tokio::time::advance(Duration::from_millis(70)).await;
        watchdog.fed("s");
        assert_eq!(watchdog.deadline(), start + Duration::from_millis(240));
        assert_eq!(
            watchdog.missed(),
            ParkReason::Watchdog { timeout_s: 0.1 },
            "a session that streamed parks for the watchdog"
        );
    }

    #[tokio::test(flavor = "current_thread", start_paused = true)]
    async fn a_session_that_never_streams_within_its_first_wait_parks_as_never_streamed() {
        let start = Instant::now();
        let first = Duration::from_secs(60);
        let mut watchdog = Watchdog::new(FirstState::Within(first), &params(0.1));
        // Zenoh: the session starts at open; the short timeout waits for the first state.
        assert_eq!(watchdog.deadline(), start + first);
        assert_eq!(
            watchdog.missed(),
            ParkReason::NeverStreamed { idle_s: 60.0 },
            "no state came at all"
        );
        // Once a state came, the watchdog's own timeout holds, from that state.
        let mut watchdog = Watchdog::new(FirstState::Within(first), &params(0.1));
        tokio::time::advance(Duration::from_secs(30)).await;
        watchdog.fed("s");
        assert_eq!(
            watchdog.deadline(),
            start + Duration::from_secs(30) + Duration::from_millis(100)
        );
        assert_eq!(watchdog.missed(), ParkReason::Watchdog { timeout_s: 0.1 });
    }
}
