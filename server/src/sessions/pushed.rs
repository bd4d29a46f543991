//! A session stepped where its states arrive, with no hand-off to a task per state: in the
//! transport's own callback (Zenoh's subscriber), or where the transport asks for the next
//! command (a gRPC response stream, [`crate::grpc::stream`]).
//!
//! Handing each state from Zenoh's receiving thread to a session task and its command back
//! costs two thread wake-ups per state; on this project's 2-core test machine that was the
//! largest part of a Zenoh session's round trip (a ping-pong answered in the callback, 2026-12-23:
//! 206 µs at p50, through a task 251 µs), and over gRPC a session task between the request and
//! the response streams cost about 4 µs of a 100 µs round trip (2026-12-24). Here the transport
//! answers the state at once: it locks the session (held by nobody else while it streams),
//! steps it, records the pair (a non-blocking hand-off to the writer thread) and sends the
//! command (a put that never waits for a subscriber; the response stream hands it over). The
//! session's own task (`keep`) keeps only the clocks and the signals: the watchdog, a park
//! request, the client's loss; once the session parks, the task takes it, and the transport's
//! state source if it has one to give, and parks it on the server's own clock, as every session
//! does (`park_to_neutral`).
//!
//! The transport checks the watchdog's deadline before it steps, as a biased select would: a
//! state that comes after the deadline has passed parks the session unanswered, even when the
//! task's timer has not run yet. A transport may say its client is holding it up
//! ([`Pushed::mark_unread`]: it has work the client does not let it do): a watchdog that passes
//! after that parks the session for a client that read no command. While a transport waits for
//! the recording's writer before it reads the next state ([`Pushed::hold_watchdog`]), the
//! watchdog does not count the wait, for at most [`HELD_AT_MOST`]. A step that panics fails the session
//! instead of unwinding into Zenoh's receiving thread or hyper's task, and nothing is stepped
//! after it.
//!
//! States that arrive before the session has started (a client that publishes as soon as it has
//! the open reply) are held, at most [`HELD_BEFORE_START`], and answered in order when it starts;
//! past that they are refused as unreadable, and counted; an end of the stream is kept whatever
//! came before it.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use motion_cueing::RejectReason;
use motion_proto::v1 as pb;
use tokio::sync::{Notify, watch};

use super::slot::Slot;
use super::task::{
    self, Answer, Answerer, CommandSink, FirstState, Inbound, StateSource, Watchdog,
};
use crate::recording::{Backlog, Recorder, WRITER_STALL};
use crate::session_core::{ParkReason, SessionCore};

/// States held from before the session started (at 1 kHz, a quarter of a second).
pub const HELD_BEFORE_START: usize = 256;

/// Where a pushed session's commands go from the callback: at once, never waiting.
pub trait PushSink: CommandSink + 'static {
    /// Sends a command without waiting (a subscriber that cannot take it loses it).
    fn send_now(&mut self, command: pb::PlatformCommand);
}

/// A session stepped from a callback.
pub struct Pushed<Sink> {
    cell: Mutex<Inner<Sink>>,
    /// Told when the callback began parking the session, failed, brought the watchdog's
    /// deadline closer or released it.
    look_again: Notify,
    /// Since when (ns after `epoch`; 0: not) the transport has had work for its client that
    /// the client has not let it do ([`Pushed::mark_unread`]): a watchdog that passes after
    /// that parks the session for a client that read no command, not for its silence.
    unread_since_ns: AtomicU64,
    epoch: tokio::time::Instant,
}

/// What [`Pushed::take_unread`] took, for [`Pushed::restore_unread`].
#[derive(Debug, Clone, Copy)]
pub struct Unread(u64);

struct Inner<Sink> {
    cell: Cell<Sink>,
    /// A message being read (opened, decoded), reused: its capacity grows to the largest, once.
    scratch: Vec<u8>,
}

/// What arrived before the session started.
#[derive(Default)]
struct Held {
    /// In order, at most [`HELD_BEFORE_START`].
    inbound: Vec<Inbound>,
    /// States that came after those: each refused once the session starts.
    dropped: u64,
    /// The end of the stream (or its loss) when it came after the held ones were full: kept
    /// whatever came before, answered last.
    last: Option<Inbound>,
}

enum Cell<Sink> {
    /// Not started.
    Waiting(Held),
    /// Streaming: the callback steps it.
    Running(Box<Running<Sink>>),
    /// A step panicked: nothing is stepped any more, and the task ends the session as failed.
    Failed,
    /// Parking or ended: the task has it; what still arrives is dropped.
    Done,
}

struct Running<Sink> {
    slot: Arc<Slot>,
    core: SessionCore,
    recorder: Option<Recorder>,
    sink: Sink,
    answerer: Answerer,
    watchdog: Watchdog,
    /// Since when the transport waits for the recording's writer before it reads the next
    /// state (a client faster than the disk): that is not the client's silence, and the
    /// watchdog is held.
    held_since: Option<tokio::time::Instant>,
}

/// The longest a hold keeps the watchdog from running ([`Pushed::hold_watchdog`]). A wait for
/// the recording's writer ends once the writer has taken the buffer, and a writer that took
/// nothing for [`WRITER_STALL`] is not waited for; a hold longer than twice that is a transport
/// that is not polled any more (a gRPC client that stopped reading while its stream waited for
/// the disk), and the watchdog runs again.
pub const HELD_AT_MOST: Duration = WRITER_STALL.saturating_mul(2);

impl<Sink> Running<Sink> {
    /// When the watchdog parks the session: its deadline, later by [`HELD_AT_MOST`] while it
    /// is held.
    fn deadline(&self) -> tokio::time::Instant {
        match self.held_since {
            Some(_) => self.watchdog.deadline() + HELD_AT_MOST,
            None => self.watchdog.deadline(),
        }
    }
}

/// Why a session whose watchdog passed parks: the client stopped taking commands (as far as
/// its transport can tell: it had work the client did not let it do since `unread_since`,
/// before the deadline), or sent no valid state.
fn missed(watchdog: &mut Watchdog, unread_since: Option<tokio::time::Instant>) -> ParkReason {
    if unread_since.is_some_and(|since| since <= watchdog.deadline()) {
        ParkReason::StreamBroken(format!(
            "the client read no command for {} ms",
            watchdog.timeout().as_millis()
        ))
    } else {
        watchdog.missed()
    }
}

impl<Sink: PushSink> Running<Sink> {
    /// Answers `inbound`; true when the task must look again: the session now parks, or the
    /// watchdog's deadline came closer (the first valid state arms the watchdog, whose timeout
    /// may be shorter than the wait for a first state).
    fn step(&mut self, inbound: Inbound, unread_since: Option<tokio::time::Instant>) -> bool {
        let deadline = self.watchdog.deadline();
        // The watchdog first, as a task's biased select has it: a state that comes after the
        // deadline has passed, before the task's timer has run, does not keep the session.
        if tokio::time::Instant::now() >= deadline {
            let reason = missed(&mut self.watchdog, unread_since);
            self.core.start_parking(reason);
            return true;
        }
        match self
            .answerer
            .answer(&self.slot, &mut self.core, &mut self.recorder, inbound)
        {
            Answer::Command { command, valid } => {
                if valid {
                    self.watchdog.fed(&self.slot.id);
                }
                self.sink.send_now(command);
            }
            Answer::Parks { lost } => {
                if lost {
                    self.sink.lost();
                }
            }
            Answer::Parked => {}
        }
        self.core.park_reason().is_some() || self.watchdog.deadline() < deadline
    }

    /// Answers what arrived before the start, in order, until the session parks.
    fn step_held(&mut self, held: Held) -> bool {
        let refused = (0..held.dropped).map(|_| Inbound::Unreadable {
            reason: RejectReason::Unreadable {
                why: "the session had not started and held as many states as it can",
            },
            detail: format!("{HELD_BEFORE_START} states held before the start"),
        });
        let mut look_again = false;
        for inbound in held.inbound.into_iter().chain(refused).chain(held.last) {
            if self.core.park_reason().is_some() {
                break;
            }
            look_again |= self.step(inbound, None);
        }
        look_again
    }
}

impl<Sink: PushSink> Default for Pushed<Sink> {
    fn default() -> Self {
        Self {
            cell: Mutex::new(Inner {
                cell: Cell::Waiting(Held::default()),
                scratch: Vec::new(),
            }),
            look_again: Notify::new(),
            unread_since_ns: AtomicU64::new(0),
            epoch: tokio::time::Instant::now(),
        }
    }
}

/// Runs `step` on `running`; a panic fails the session instead of unwinding into Zenoh's
/// receiving thread (which serves other links too), and the session half-stepped by it is
/// stepped no more.
fn guarded<Sink>(cell: &mut Cell<Sink>, step: impl FnOnce(&mut Running<Sink>) -> bool) -> bool {
    let Cell::Running(running) = cell else {
        return false;
    };
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| step(running))) {
        Ok(look_again) => look_again,
        Err(_) => {
            tracing::error!(session = %running.slot.id, "stepping the session panicked: it ends as failed");
            *cell = Cell::Failed;
            true
        }
    }
}

impl<Sink: PushSink> Pushed<Sink> {
    /// A session not started yet: what is pushed is held until `Self::start`.
    pub fn new() -> Arc<Self> {
        Arc::new(Self::default())
    }

    fn inner(&self) -> MutexGuard<'_, Inner<Sink>> {
        // Steps run under `guarded`, so a panic never poisons the lock while a session is
        // stepped; whatever else panicked with it held left nothing half done.
        self.cell
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// What the transport received for the session, from its callback: `read` makes it of the
    /// message (in a buffer the session reuses), or `None` when it is not the session's
    /// client's. Reading under the session's lock keeps messages from two links in the order
    /// their proofs were accepted.
    pub fn push(&self, read: impl FnOnce(&mut Vec<u8>) -> Option<Inbound>) {
        let mut inner = self.inner();
        let Inner { cell, scratch } = &mut *inner;
        let look_again = match cell {
            Cell::Waiting(held) => {
                if let Some(inbound) = read(scratch) {
                    if held.inbound.len() < HELD_BEFORE_START {
                        held.inbound.push(inbound);
                    } else if inbound.goes_on() {
                        held.dropped += 1;
                    } else {
                        held.last.get_or_insert(inbound);
                    }
                }
                false
            }
            // Once it parks, the task takes it; what still arrives is dropped.
            Cell::Running(running) if running.core.park_reason().is_none() => {
                let unread_since = self.unread_since();
                guarded(cell, |running| {
                    read(scratch).is_some_and(|i| running.step(i, unread_since))
                })
            }
            Cell::Running(_) | Cell::Failed | Cell::Done => false,
        };
        if look_again {
            self.look_again.notify_one();
        }
    }

    /// Starts the session: answers what was held, then hands the cell to the callback.
    pub(super) fn start(
        &self,
        slot: Arc<Slot>,
        core: SessionCore,
        recorder: Option<Recorder>,
        sink: Sink,
        first: FirstState,
    ) {
        let watchdog = Watchdog::new(first, core.params());
        let running = Box::new(Running {
            slot,
            core,
            recorder,
            sink,
            answerer: Answerer::default(),
            watchdog,
            held_since: None,
        });
        let mut inner = self.inner();
        let held = match std::mem::replace(&mut inner.cell, Cell::Running(running)) {
            Cell::Waiting(held) => held,
            _ => Held::default(),
        };
        // (A session that parks while its held states are answered is taken by the task at
        // once: `keep` finds its park reason before it waits.)
        if guarded(&mut inner.cell, |running| running.step_held(held)) {
            self.look_again.notify_one();
        }
    }

    /// The running session, taken from the callback (`None`: taken already, or not started).
    fn take(&self) -> Option<Box<Running<Sink>>> {
        match std::mem::replace(&mut self.inner().cell, Cell::Done) {
            Cell::Running(running) => Some(running),
            _ => None,
        }
    }

    /// When the watchdog parks the session while it streams (see [`Running::deadline`]; a
    /// release makes the task look again); `None` once it parks or failed.
    fn deadline(&self) -> Option<tokio::time::Instant> {
        match &self.inner().cell {
            Cell::Running(r) if r.core.park_reason().is_none() => Some(r.deadline()),
            _ => None,
        }
    }

    /// The transport has work for its client that the client has not let it do yet: a
    /// command handed over, or a state come in, and the transport not polled since. The
    /// earliest mark stands until [`Pushed::clear_unread`] or [`Pushed::take_unread`].
    pub fn mark_unread(&self) {
        let now = u64::try_from(self.epoch.elapsed().as_nanos())
            .unwrap_or(u64::MAX)
            .max(1);
        let _ = self
            .unread_since_ns
            .compare_exchange(0, now, Ordering::AcqRel, Ordering::Acquire);
    }

    /// The transport is waiting for the client's next state: it has nothing the client holds
    /// up.
    pub fn clear_unread(&self) {
        self.unread_since_ns.store(0, Ordering::Release);
    }

    /// The mark, cleared (before a poll that registers a waker, which may mark it again).
    pub fn take_unread(&self) -> Unread {
        Unread(self.unread_since_ns.swap(0, Ordering::AcqRel))
    }

    /// Puts back a mark taken (the poll read what had waited since): the earlier one stands.
    pub fn restore_unread(&self, taken: Unread) {
        if taken.0 != 0 {
            let _ = self
                .unread_since_ns
                .fetch_update(Ordering::AcqRel, Ordering::Acquire, |now| {
                    (now == 0 || now > taken.0).then_some(taken.0)
                });
        }
    }

    /// Since when the transport has had work its client holds up, if it has.
    fn unread_since(&self) -> Option<tokio::time::Instant> {
        match self.unread_since_ns.load(Ordering::Acquire) {
            0 => None,
            ns => Some(self.epoch + Duration::from_nanos(ns)),
        }
    }

    /// The running session's recording buffer, for a transport that slows a client faster
    /// than the disk ([`Pushed::hold_watchdog`]); `None` when it records nothing or is not
    /// running.
    pub fn backlog(&self) -> Option<Backlog> {
        match &self.inner().cell {
            Cell::Running(r) => r.recorder.as_ref().map(Recorder::backlog),
            _ => None,
        }
    }

    /// The transport waits for the recording's writer before it reads the next state: until
    /// [`Pushed::release_watchdog`], the watchdog does not run (for at most [`HELD_AT_MOST`]).
    pub fn hold_watchdog(&self) {
        if let Cell::Running(r) = &mut self.inner().cell {
            r.held_since.get_or_insert_with(tokio::time::Instant::now);
        }
    }

    /// The wait for the writer is over: the watchdog's deadline moves by as long as it took
    /// (at most [`HELD_AT_MOST`]).
    pub fn release_watchdog(&self) {
        if let Cell::Running(r) = &mut self.inner().cell
            && let Some(since) = r.held_since.take()
        {
            r.watchdog.postpone(since.elapsed().min(HELD_AT_MOST));
        }
        self.look_again.notify_one();
    }

    /// Begins parking for `reason` (a park request, the client's loss).
    fn start_parking(&self, reason: ParkReason) {
        if let Cell::Running(r) = &mut self.inner().cell {
            r.core.start_parking(reason);
        }
    }

    /// The watchdog's deadline may have passed: parks when it has (a state may have moved it,
    /// a hold delays it).
    fn check_watchdog(&self) {
        let unread_since = self.unread_since();
        if let Cell::Running(r) = &mut self.inner().cell
            && r.deadline() <= tokio::time::Instant::now()
        {
            let reason = missed(&mut r.watchdog, unread_since);
            r.core.start_parking(reason);
        }
    }
}

/// The session's task: waits for the watchdog, a park request (`park`), the client's loss
/// (`lost`, resolving with why) or the callback's own parking; then parks the session on the
/// server's clock, reading and throwing away what the source `rest` takes from the transport
/// still gets (`None`: the callback drops it), and returns the session for the registry to
/// finish, with the source if its stream has not ended.
pub(super) async fn keep<Sink: PushSink, Source: StateSource>(
    pushed: Arc<Pushed<Sink>>,
    mut park: watch::Receiver<Option<ParkReason>>,
    lost: impl Future<Output = String> + Send,
    rest: impl FnOnce() -> Option<Source> + Send,
) -> Option<(SessionCore, Option<Recorder>, Option<Source>)> {
    tokio::pin!(lost);
    while let Some(deadline) = pushed.deadline() {
        tokio::select! {
            biased;
            changed = park.changed() => {
                if let Some(reason) = task::requested(changed, &park) {
                    pushed.start_parking(reason);
                }
            }
            why = &mut lost => pushed.start_parking(ParkReason::StreamBroken(why)),
            () = pushed.look_again.notified() => {}
            () = tokio::time::sleep_until(deadline) => pushed.check_watchdog(),
        }
    }
    let Running {
        slot,
        mut core,
        mut recorder,
        mut sink,
        answerer,
        ..
    } = *pushed.take()?;
    // A client that is not taking commands now is not waited for while parking.
    if pushed.unread_since().is_some() {
        sink.not_reading();
    }
    let mut source = rest();
    let mut open = source.is_some();
    match &mut source {
        Some(source) => {
            task::park_to_neutral(
                &slot,
                &mut core,
                &mut recorder,
                answerer.last_seq,
                source,
                &mut open,
                sink,
            )
            .await;
        }
        None => {
            task::park_to_neutral(
                &slot,
                &mut core,
                &mut recorder,
                answerer.last_seq,
                &mut task::Silent,
                &mut open,
                sink,
            )
            .await;
        }
    }
    Some((core, recorder, source.filter(|_| open)))
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    use std::time::Duration;

    use super::*;
    use crate::sessions::testing::{
        Commands, Ended, Lab, answers, end_reason, lab, opened, parked, state, state_with_surge,
    };
    use crate::sessions::{ErrorKind, ServiceError};

    /// Commands the session sent, how many `send_now` calls panic first, and the status the
    /// sink was ended with.
    #[derive(Clone, Default)]
    struct Sent {
        commands: Commands,
        panics: Arc<AtomicUsize>,
        calls: Arc<AtomicUsize>,
        ended: Ended,
        /// Whether the session's task said the client is not reading.
        not_reading: Arc<AtomicBool>,
    }

    impl Sent {
        /// The kind of status the sink was ended with: `None` until it is, then `None` for OK.
        fn status(&self) -> Option<Option<ErrorKind>> {
            self.ended
                .lock()
                .expect("ended")
                .as_ref()
                .map(|s| s.as_ref().map(|e| e.kind))
        }
    }

    impl PushSink for Sent {
        fn send_now(&mut self, command: pb::PlatformCommand) {
            self.calls.fetch_add(1, Ordering::SeqCst);
            if self.panics.load(Ordering::SeqCst) > 0 {
                self.panics.fetch_sub(1, Ordering::SeqCst);
                panic!("the sink failed");
            }
            self.commands.lock().expect("commands").push(command);
        }
    }

    impl CommandSink for Sent {
        async fn send(&mut self, command: pb::PlatformCommand) -> Result<(), ParkReason> {
            self.commands.lock().expect("commands").push(command);
            Ok(())
        }
        fn lost(&mut self) {}
        fn not_reading(&mut self) {
            self.not_reading.store(true, Ordering::SeqCst);
        }
        async fn end(self, status: Option<ServiceError>) {
            *self.ended.lock().expect("ended") = Some(status);
        }
    }

    /// A lab named `name` with a session started on a [`Sent`] sink.
    async fn started(name: &str) -> (Lab, String, Arc<Pushed<Sent>>, Sent) {
        let lab = lab(name).await;
        let id = opened(&lab).await;
        let (pushed, sent) = (Pushed::new(), Sent::default());
        start(&lab, &id, &pushed, &sent).await;
        (lab, id, pushed, sent)
    }

    async fn start(lab: &Lab, id: &str, pushed: &Arc<Pushed<Sent>>, sent: &Sent) {
        let sink = sent.clone();
        lab.registry
            .start_pushed(
                id,
                pushed,
                |_| sink,
                std::future::pending(),
                || None::<task::Silent>,
                FirstState::Watchdog,
            )
            .await
            .expect("starts");
    }

    // One thread: while the test blocks it, the session's task cannot run its timer.
    #[tokio::test(flavor = "current_thread")]
    async fn a_state_after_the_watchdogs_deadline_parks_the_session_unanswered() {
        let (lab, id, pushed, sent) = started("late").await;
        pushed.push(|_| Some(state(1)));
        std::thread::sleep(Duration::from_millis(150));
        pushed.push(|_| Some(state(2)));
        assert_eq!(
            end_reason(&lab, &id).await,
            "watchdog: no valid state for 100 ms"
        );
        assert_eq!(
            answers(&sent.commands),
            [1],
            "the late state is not answered"
        );
    }

    /// A late state parks the session for a client that read no command only when its
    /// transport had work held up since before the deadline; a state that merely came late
    /// (the simulator paused, then went on) is the client's silence.
    #[tokio::test(flavor = "current_thread")]
    async fn a_late_state_parks_for_not_reading_only_when_held_up_since_before_the_deadline() {
        for held_up_before_the_deadline in [false, true] {
            let (lab, id, pushed, sent) =
                started(&format!("late-unread-{held_up_before_the_deadline}")).await;
            pushed.push(|_| Some(state(1)));
            if held_up_before_the_deadline {
                pushed.mark_unread();
            }
            std::thread::sleep(Duration::from_millis(150));
            if !held_up_before_the_deadline {
                // The state came in after the deadline, and woke the transport.
                pushed.mark_unread();
            }
            pushed.push(|_| Some(state(2)));
            let expected = if held_up_before_the_deadline {
                "the stream broke: the client read no command for 100 ms"
            } else {
                "watchdog: no valid state for 100 ms"
            };
            assert_eq!(end_reason(&lab, &id).await, expected);
            assert_eq!(
                answers(&sent.commands),
                [1],
                "the late state is not answered"
            );
        }
    }

    #[tokio::test(flavor = "current_thread")]
    async fn a_step_that_panics_fails_the_session_and_nothing_more_is_stepped() {
        let (lab, id, pushed, sent) = started("panic").await;
        pushed.push(|_| Some(state(1)));
        sent.panics.store(1, Ordering::SeqCst);
        pushed.push(|_| Some(state(2)));
        pushed.push(|_| Some(state(3)));
        assert_eq!(
            sent.calls.load(Ordering::SeqCst),
            2,
            "nothing after the panic"
        );
        assert!(
            end_reason(&lab, &id)
                .await
                .contains("stepping the session failed")
        );
        assert_eq!(answers(&sent.commands), [1]);
    }

    #[tokio::test(flavor = "current_thread")]
    async fn what_came_before_the_start_is_answered_in_order_and_an_end_past_the_held_is_kept() {
        let lab = lab("held").await;
        let id = opened(&lab).await;
        let (pushed, sent) = (Pushed::new(), Sent::default());
        let extra = 3;
        for seq in 1..=(HELD_BEFORE_START + extra) as u64 {
            pushed.push(|_| Some(state(seq)));
        }
        pushed.push(|_| Some(Inbound::Ended));
        // Not the client's: nothing is held for it.
        pushed.push(|_| None);
        start(&lab, &id, &pushed, &sent).await;
        assert_eq!(end_reason(&lab, &id).await, "the client ended its stream");
        let seqs = answers(&sent.commands);
        // The held states in order, then each state that did not fit, refused (answered with
        // the last readable state's seq).
        let held: Vec<u64> = (1..=HELD_BEFORE_START as u64).collect();
        assert_eq!(&seqs[..HELD_BEFORE_START], held.as_slice());
        assert_eq!(
            &seqs[HELD_BEFORE_START..],
            [HELD_BEFORE_START as u64; 3].as_slice()
        );
        let commands = sent.commands.lock().expect("commands");
        let refused = commands.iter().filter(|c| c.rejected).count();
        assert_eq!(refused, extra);
    }

    // The tests below run on real time (the registry's SQLite thread would let a paused clock
    // jump), with margins.

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_stalled_client_is_parked_by_the_watchdog_on_the_servers_clock() {
        let (lab, id, pushed, sent) = started("pushed-watchdog").await;
        // A surge that moves the platform, so parking has somewhere to bring it back from.
        for seq in 1..=50 {
            pushed.push(|_| Some(state_with_surge(seq, 3.0)));
        }
        // Then nothing, the stream still open.
        assert_eq!(
            end_reason(&lab, &id).await,
            "watchdog: no valid state for 100 ms"
        );
        assert_eq!(sent.status(), Some(Some(ErrorKind::DeadlineExceeded)));
        assert_eq!(answers(&sent.commands), (1..=50).collect::<Vec<_>>());
        // Parking continues the last answer's clock at the nominal rate, each command answering
        // the last state, and ends at neutral.
        let parking = parked(&sent.commands, true);
        assert!(!parking.is_empty(), "parking commands went out");
        let mut time_s = parked(&sent.commands, false)
            .last()
            .expect("answers")
            .time_s;
        for c in &parking {
            assert_eq!(c.seq, 50);
            assert!(
                (c.time_s - (time_s + 0.01)).abs() < 1e-9,
                "{} after {time_s}",
                c.time_s
            );
            time_s = c.time_s;
        }
        assert_eq!(
            parking.last().map(|c| c.phase),
            Some(pb::Phase::Parked as i32)
        );
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_stream_that_ends_parks_and_ends_ok_and_refusals_are_answered() {
        let (lab, id, pushed, sent) = started("pushed-ended").await;
        pushed.push(|_| Some(state(1)));
        pushed.push(|_| {
            Some(Inbound::Unreadable {
                reason: RejectReason::Unreadable { why: "not a state" },
                detail: "test".into(),
            })
        });
        pushed.push(|_| Some(state(2)));
        pushed.push(|_| Some(Inbound::Ended));
        assert_eq!(end_reason(&lab, &id).await, "the client ended its stream");
        assert_eq!(sent.status(), Some(None));
        // The unreadable message is answered with the last readable state's seq, refused.
        assert_eq!(answers(&sent.commands), [1, 1, 2]);
        let refused: Vec<bool> = parked(&sent.commands, false)
            .iter()
            .map(|c| c.rejected)
            .collect();
        assert_eq!(refused, [false, true, false]);
    }

    /// A transport that handed a command its client has not taken when the watchdog passes
    /// (a gRPC stream hyper stopped polling for want of the client's window) parks the session
    /// for that, and the client, reading again, is told `ABORTED`.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_client_that_takes_no_command_parks_as_not_reading() {
        let (lab, id, pushed, sent) = started("pushed-not-reading").await;
        pushed.push(|_| Some(state(1)));
        pushed.mark_unread();
        assert_eq!(
            end_reason(&lab, &id).await,
            "the stream broke: the client read no command for 100 ms"
        );
        assert_eq!(sent.status(), Some(Some(ErrorKind::Aborted)));
        assert_eq!(answers(&sent.commands), [1]);
        assert!(
            sent.not_reading.load(Ordering::SeqCst),
            "parking does not wait for a client that is not reading"
        );
    }

    /// A hold nobody releases (a gRPC stream that hyper stopped polling while it waited for
    /// the disk) keeps the watchdog off for at most `HELD_AT_MOST`.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_hold_never_released_lets_the_watchdog_run_again() {
        let (lab, id, pushed, _sent) = started("pushed-held-forever").await;
        let held = std::time::Instant::now();
        pushed.push(|_| Some(state(1)));
        pushed.hold_watchdog();
        let ended = tokio::time::timeout(Duration::from_secs(5), end_reason(&lab, &id)).await;
        assert_eq!(
            ended.as_deref(),
            Ok("watchdog: no valid state for 100 ms"),
            "parked within 5 s"
        );
        let waited = held.elapsed();
        assert!(
            waited >= HELD_AT_MOST + Duration::from_millis(100),
            "the hold counted for {waited:?}"
        );
    }

    /// While the transport waits for the recording's writer (a client faster than the disk),
    /// the watchdog is held; released, its deadline moves by as long as the wait took.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn waiting_for_the_disk_is_not_the_clients_silence() {
        let (lab, id, pushed, sent) = started("pushed-held").await;
        pushed.push(|_| Some(state(1)));
        pushed.hold_watchdog();
        // Two and a half watchdog timeouts.
        tokio::time::sleep(Duration::from_millis(250)).await;
        let info = lab.registry.info(&id).await.expect("known");
        assert!(info.ended_at.is_empty(), "held, the session goes on");
        assert_eq!(info.phase, pb::Phase::Active as i32);
        pushed.release_watchdog();
        // Answered: the deadline moved by the wait, so this state is not late.
        pushed.push(|_| Some(state(2)));
        pushed.push(|_| Some(Inbound::Ended));
        assert_eq!(end_reason(&lab, &id).await, "the client ended its stream");
        assert_eq!(answers(&sent.commands), [1, 2]);
    }
}
