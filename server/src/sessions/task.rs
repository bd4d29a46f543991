//! One streaming session's task: states in, commands out, the watchdog, and parking on the
//! server's own clock (DESIGN.md §8).
//!
//! Each state is answered as soon as it is computed, with its `seq`. The watchdog deadline moves
//! only on a valid state. Commands go to the client through a bounded queue; a client that stops
//! reading for longer than the watchdog timeout, or vanishes, breaks the stream, and the session
//! parks on its own — other sessions never wait for it, each has its own task. Recording is a
//! non-blocking hand-off to the writer thread.

use std::sync::atomic::Ordering;
use std::time::Duration;

use motion_proto::v1 as pb;
use tokio::sync::{mpsc, watch};
use tokio::time::{Instant, MissedTickBehavior};
use tonic::{Status, Streaming};

use super::registry::Slot;
use crate::recording::Recorder;
use crate::session::{ParkReason, SessionCore};
use crate::wire::{command_to_wire, sample_from_wire};

/// How long the session waits to hand its final status to a slow client.
const FINAL_STATUS_WAIT: Duration = Duration::from_secs(2);

/// Refused states logged one by one per session before only every hundredth is.
const REFUSALS_LOGGED: u64 = 20;

/// The status the stream ends with after parking for `reason` (`None`: it ends normally).
pub fn status_for(reason: &ParkReason) -> Option<Status> {
    let message = format!("parked: {reason}");
    match reason {
        ParkReason::Closed | ParkReason::StreamEnded | ParkReason::NeverStreamed { .. } => None,
        ParkReason::Watchdog { .. } => Some(Status::deadline_exceeded(message)),
        // A client that stopped reading, if it reads again, learns why.
        ParkReason::TooManyRejections { .. } | ParkReason::StreamBroken(_) => {
            Some(Status::aborted(message))
        }
        ParkReason::Shutdown => Some(Status::unavailable(message)),
        ParkReason::RecordingFailed(_) => Some(Status::data_loss(message)),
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

struct Outbound {
    tx: mpsc::Sender<Result<pb::PlatformCommand, Status>>,
    patience: Duration,
    client: Client,
}

impl Outbound {
    /// Sends a command; `Err` with the reason when the client just stopped reading or went.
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

    /// Ends the stream with `status`, waiting up to [`FINAL_STATUS_WAIT`] (or the patience, if
    /// longer) for a slow client to make room.
    async fn end(self, status: Status) {
        if self.client != Client::Gone {
            let _ = self
                .tx
                .send_timeout(Err(status), self.patience.max(FINAL_STATUS_WAIT))
                .await;
        }
    }
}

fn record(
    recorder: &mut Option<Recorder>,
    core: &mut SessionCore,
    state: Option<pb::VehicleState>,
    command: &pb::PlatformCommand,
) {
    let Some(r) = recorder else { return };
    let result = match state {
        Some(s) => r.state(s).and_then(|()| r.command(command.clone())),
        None => r.command(command.clone()),
    };
    if let Err(e) = result {
        core.start_parking(ParkReason::RecordingFailed(e.to_string()));
    }
}

/// Runs the session until it is parked; returns it for the registry to finish.
pub(super) async fn run(
    slot: &Slot,
    mut core: SessionCore,
    mut recorder: Option<Recorder>,
    mut inbound: Streaming<pb::VehicleState>,
    tx: mpsc::Sender<Result<pb::PlatformCommand, Status>>,
    mut park: watch::Receiver<Option<ParkReason>>,
) -> (SessionCore, Option<Recorder>) {
    let params = *core.params();
    let watchdog = Duration::from_secs_f64(params.watchdog_timeout_s);
    let mut out = Outbound {
        tx,
        patience: watchdog,
        client: Client::Reading,
    };
    // One timer for the session, moved on each valid state (no timer created per state).
    let watchdog_timer = tokio::time::sleep(watchdog);
    tokio::pin!(watchdog_timer);
    let mut last_seq = 0;
    let mut logged = 0u64;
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
                core.start_parking(ParkReason::Watchdog { timeout_s: params.watchdog_timeout_s });
            }
            next = inbound.message() => match next {
                Ok(None) => core.start_parking(ParkReason::StreamEnded),
                Err(status) => {
                    out.client = Client::Gone;
                    core.start_parking(ParkReason::StreamBroken(status.message().to_owned()));
                }
                Ok(Some(state)) => {
                    let Some(outcome) = core.on_sample(sample_from_wire(&state)) else { break };
                    last_seq = state.seq;
                    if outcome.valid {
                        watchdog_timer.as_mut().reset(Instant::now() + watchdog);
                    } else if let Some(reason) = &outcome.command.command.rejection {
                        logged += 1;
                        if logged <= REFUSALS_LOGGED || logged.is_multiple_of(100) {
                            tracing::warn!(session = %slot.id, seq = state.seq, refused = logged, "refused state: {reason}");
                        }
                    }
                    let command = command_to_wire(state.seq, &outcome.command);
                    let (samples, rejected) = core.counts();
                    slot.live.samples.store(samples, Ordering::Relaxed);
                    slot.live.rejected.store(rejected, Ordering::Relaxed);
                    slot.live.set_phase(core.phase());
                    record(&mut recorder, &mut core, Some(state), &command);
                    if let Err(reason) = out.send(command).await {
                        core.start_parking(reason);
                    }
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
        ticker.tick().await;
        let command = command_to_wire(last_seq, &phased);
        record(&mut recorder, &mut core, None, &command);
        // A client that went away while parking changes nothing: the platform still parks.
        let _ = out.send(command).await;
    }
    slot.live.set_phase(core.phase());
    if let Some(status) = core.park_reason().and_then(status_for) {
        out.end(status).await;
    }
    (core, recorder)
}
