//! The live sessions of a server, and how each one ends.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use motion_proto::v1 as pb;
use tokio::sync::watch;

use super::open::Resolved;
use super::pushed::{self, PushSink, Pushed};
use super::replay_service::{self, Pacing};
use super::slot::{Live, Ready, Slot};
use super::task::{self, CommandSink, FirstState, StateSource};
use super::{ErrorKind, Foreign, Owner, ServiceError};
use crate::recording::Recorder;
use crate::session_core::{ParkReason, Phase, SessionCore, SessionParams};
use crate::session_store::{SessionEnd, SessionRow, Store, now_rfc3339};
use crate::wire::phase_to_wire;

/// Most sessions a server runs at once.
pub const MAX_SESSIONS: usize = 64;

/// The most sessions `--max-sessions` may allow.
pub const MAX_SESSIONS_LIMIT: usize = 4096;

/// Viewers of one session at most (`GET /sessions/{id}/live`).
pub const MAX_VIEWERS_PER_SESSION: usize = 8;

/// A session opened but not streamed within this time is closed.
pub const IDLE_OPEN_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(60);

/// Recordings live here, under the data directory.
pub const RECORDINGS_DIR: &str = "recordings";

/// A storage check's finding is reused this long: health requests do not each touch the disk.
pub const STORAGE_CHECK_TTL: std::time::Duration = std::time::Duration::from_secs(1);

/// Longest a storage check may take: storage that answers no sooner counts as unusable.
pub const STORAGE_CHECK_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(2);

/// The sessions of one server.
pub struct Registry {
    store: Store,
    data_dir: PathBuf,
    sessions: std::sync::Mutex<HashMap<String, Arc<Slot>>>,
    /// Opens in progress, counted against `max_sessions` ([`Opening`]).
    opening: AtomicUsize,
    /// Told whenever an open in progress ends (done, failed or cancelled).
    opened: tokio::sync::Notify,
    /// Sessions running at most ([`MAX_SESSIONS`] unless [`Registry::with_max_sessions`]).
    max_sessions: usize,
    shutting_down: AtomicBool,
    /// Fires at shutdown: the streams of ended sessions still being read to their end stop.
    stopping: tokio_util::sync::CancellationToken,
    /// Messages on sessions' keys from someone other than their clients.
    foreign: Foreign,
    /// What the last storage check found: `Err` with why sessions cannot be stored.
    storage: watch::Sender<Result<(), String>>,
    /// When storage was last checked; held while a check runs, so checks never pile up.
    storage_checked: tokio::sync::Mutex<Option<std::time::Instant>>,
    /// A check's file operations still running (on a disk that hangs, they may never return).
    disk_check_running: Arc<AtomicBool>,
}

/// No session `id` (quoted by a prefix: an id comes from outside).
fn unknown(id: &str) -> ServiceError {
    ServiceError::not_found(format!("no session {}", crate::text::shown(id)))
}

fn row_to_wire(row: SessionRow) -> pb::SessionInfo {
    pb::SessionInfo {
        session_id: row.id,
        phase: phase_to_wire(row.phase) as i32,
        created_at: row.created_at,
        ended_at: row.ended_at.unwrap_or_default(),
        end_reason: row.end_reason.unwrap_or_default(),
        sample_count: row.sample_count,
        rejected_count: row.rejected_count,
        labels: Some(row.labels.into()),
        fidelity_report_json: row.fidelity_report.unwrap_or_default(),
        recording_path: row.recording_path.unwrap_or_default(),
        cueing_toml: row.cueing_config,
        platform_toml: row.platform_config,
        parent_session_id: row.parent_session_id.unwrap_or_default(),
        run_id: row.run_id.unwrap_or(0),
    }
}

impl Registry {
    /// A registry over a store whose files live in `data_dir`.
    pub fn new(store: Store, data_dir: &Path) -> Self {
        Self {
            store,
            data_dir: data_dir.to_owned(),
            sessions: std::sync::Mutex::new(HashMap::new()),
            opening: AtomicUsize::new(0),
            opened: tokio::sync::Notify::new(),
            max_sessions: MAX_SESSIONS,
            shutting_down: AtomicBool::new(false),
            stopping: tokio_util::sync::CancellationToken::new(),
            foreign: Foreign::default(),
            storage: watch::channel(Ok(())).0,
            storage_checked: tokio::sync::Mutex::new(None),
            disk_check_running: Arc::new(AtomicBool::new(false)),
        }
    }

    /// The registry with at most `max` sessions running (from 1 to [`MAX_SESSIONS_LIMIT`]).
    pub fn with_max_sessions(mut self, max: usize) -> Self {
        self.max_sessions = max.clamp(1, MAX_SESSIONS_LIMIT);
        self
    }

    /// The session database.
    pub fn store(&self) -> &Store {
        &self.store
    }

    /// Where the database and recordings live.
    pub fn data_dir(&self) -> &Path {
        &self.data_dir
    }

    /// Sessions running now.
    pub fn running(&self) -> usize {
        self.sessions.lock().map_or(0, |s| s.len())
    }

    fn slot(&self, id: &str) -> Option<Arc<Slot>> {
        self.sessions.lock().ok().and_then(|s| s.get(id).cloned())
    }

    /// Every running session's live phase, states received and states refused, by id — what
    /// [`Registry::info`] shows of each, read from the counters their tasks publish (never
    /// waiting on a session).
    pub fn live_counts(&self) -> HashMap<String, (Phase, u64, u64)> {
        self.sessions.lock().map_or_else(
            |_| HashMap::new(),
            |sessions| {
                sessions
                    .iter()
                    .map(|(id, slot)| {
                        let counts = (
                            slot.live.phase(),
                            slot.live.samples.load(Ordering::Relaxed),
                            slot.live.rejected.load(Ordering::Relaxed),
                        );
                        (id.clone(), counts)
                    })
                    .collect()
            },
        )
    }

    /// Whether new sessions can be stored: `Err` with why not. Checks (see
    /// `Registry::check_storage`) at most once per `STORAGE_CHECK_TTL`; callers meanwhile
    /// get the last finding, and callers during a check wait for it (at most
    /// `STORAGE_CHECK_TIMEOUT`).
    pub async fn storage_health(&self) -> Result<(), String> {
        let mut checked = self.storage_checked.lock().await;
        if let Some(at) = *checked
            && at.elapsed() < STORAGE_CHECK_TTL
        {
            return self.storage.borrow().clone();
        }
        let found = match tokio::time::timeout(STORAGE_CHECK_TIMEOUT, self.check_storage()).await {
            Ok(found) => found,
            Err(_) => Err(format!(
                "the storage in {} did not answer within {} s",
                self.data_dir.display(),
                STORAGE_CHECK_TIMEOUT.as_secs_f64()
            )),
        };
        *checked = Some(std::time::Instant::now());
        self.storage.send_if_modified(|last| {
            let changed = *last != found;
            if changed {
                last.clone_from(&found);
            }
            changed
        });
        found
    }

    /// What [`Registry::storage_health`] finds, as it changes.
    pub fn storage_changes(&self) -> watch::Receiver<Result<(), String>> {
        self.storage.subscribe()
    }

    /// What opening a session needs of the storage: a file can be created (and removed) in the
    /// recordings directory, as a recording is, and the database answers.
    async fn check_storage(&self) -> Result<(), String> {
        let dir = self.data_dir.join(RECORDINGS_DIR);
        if self.disk_check_running.swap(true, Ordering::SeqCst) {
            return Err(format!(
                "creating a file in {} has not returned since the last check",
                dir.display()
            ));
        }
        let running = Arc::clone(&self.disk_check_running);
        // Off the runtime's workers: a slow disk holds a blocking thread, not a worker.
        tokio::task::spawn_blocking(move || {
            let written = write_and_remove_a_file(&dir);
            running.store(false, Ordering::SeqCst);
            written
        })
        .await
        .map_err(|e| format!("checking the recordings directory: {e}"))??;
        sqlx::query("SELECT 1 FROM sessions LIMIT 1")
            .fetch_optional(self.store.pool())
            .await
            .map_err(|e| {
                format!(
                    "database {}: {e}",
                    self.data_dir
                        .join(crate::session_store::DATABASE_FILE)
                        .display()
                )
            })?;
        Ok(())
    }

    /// Messages on sessions' keys that were not from their clients, refused server-wide.
    pub fn foreign(&self) -> &Foreign {
        &self.foreign
    }

    /// Who may steer and end running session `id`.
    pub fn owner(&self, id: &str) -> Result<Arc<Owner>, ServiceError> {
        self.slot(id)
            .map(|slot| Arc::clone(&slot.owner))
            .ok_or_else(|| {
                ServiceError::not_found(format!("no running session {}", crate::text::shown(id)))
            })
    }

    /// Ends running session `id` for a caller that showed `key` (gRPC `CloseSession`); an ended
    /// session's summary needs no key.
    pub async fn close_as_client(
        self: &Arc<Self>,
        id: &str,
        key: Option<&str>,
    ) -> Result<pb::SessionInfo, ServiceError> {
        if let Some(slot) = self.slot(id) {
            slot.owner.check_key(key)?;
        }
        self.close(id).await
    }

    /// Creates a session: engine, recording, database row. A session that has not started
    /// streaming within [`IDLE_OPEN_TIMEOUT`] is closed.
    pub(crate) async fn open(
        self: &Arc<Self>,
        r: Resolved,
    ) -> Result<(String, Arc<Owner>), ServiceError> {
        // Reserve a place under the lock, so concurrent opens cannot exceed the limit.
        {
            let sessions = self
                .sessions
                .lock()
                .map_err(|_| ServiceError::new(ErrorKind::Internal, "session registry poisoned"))?;
            if self.shutting_down.load(Ordering::SeqCst) {
                return Err(ServiceError::unavailable("the server is shutting down"));
            }
            if sessions.len() + self.opening.load(Ordering::SeqCst) >= self.max_sessions {
                return Err(ServiceError::new(
                    ErrorKind::ResourceExhausted,
                    format!(
                        "{} sessions are running, the most this server runs (--max-sessions)",
                        self.max_sessions
                    ),
                ));
            }
            self.opening.fetch_add(1, Ordering::SeqCst);
        }
        let opening = Opening(Arc::clone(self));
        let registry = Arc::clone(self);
        // Made in a task of its own: a caller that goes away mid-open (a client that hung up)
        // cancels nothing half done — the row, the recording and a campaign run's state are
        // all made, and the session is closed as never streamed after its idle time.
        let created = tokio::spawn(async move {
            let opened = registry.create(r).await;
            drop(opening);
            if let Ok((id, _)) = &opened {
                registry.close_if_never_streamed(id.clone());
            }
            opened
        });
        match created.await {
            Ok(opened) => opened,
            Err(e) => Err(ServiceError::internal("opening the session", e)),
        }
    }

    /// Closes session `id` if it has not started streaming within [`IDLE_OPEN_TIMEOUT`].
    fn close_if_never_streamed(self: &Arc<Self>, id: String) {
        let registry = Arc::clone(self);
        let idle_id = id;
        tokio::spawn(async move {
            tokio::time::sleep(IDLE_OPEN_TIMEOUT).await;
            if let Some(slot) = registry.slot(&idle_id)
                && slot.ready.lock().is_ok_and(|r| r.is_some())
            {
                let _ = registry
                    .end(
                        &idle_id,
                        ParkReason::NeverStreamed {
                            idle_s: IDLE_OPEN_TIMEOUT.as_secs_f64(),
                        },
                    )
                    .await;
            }
        });
    }

    async fn create(self: &Arc<Self>, r: Resolved) -> Result<(String, Arc<Owner>), ServiceError> {
        let id = uuid::Uuid::new_v4().to_string();
        let owner = Arc::new(Owner::generate(&id)?);
        let core = SessionCore::new(&r.cueing, &r.platform, r.params)
            .map_err(|e| ServiceError::invalid_argument(e.to_string()))?;
        let created_at = now_rfc3339();
        let recording_path = r.record.then(|| format!("{RECORDINGS_DIR}/{id}.mcap"));
        let recorder = match &recording_path {
            Some(relative) => {
                // Files are created off the runtime's workers: other sessions keep running.
                let dir = self.data_dir.join(RECORDINGS_DIR);
                let file = self.data_dir.join(relative);
                let metadata = session_metadata(&id, &created_at, &r);
                let rate_hz = r.params.nominal_rate_hz;
                let shape = crate::shape::Shape::of(core.platform());
                let created = tokio::task::spawn_blocking(move || {
                    std::fs::create_dir_all(&dir)
                        .map_err(|e| format!("creating {}: {e}", dir.display()))?;
                    Recorder::create(&file, metadata, rate_hz, Some(shape))
                        .map_err(|e| e.to_string())
                })
                .await
                .map_err(|e| ServiceError::internal("recording", e))?;
                Some(created.map_err(|e| ServiceError::internal("recording", e))?)
            }
            None => None,
        };
        let row = SessionRow {
            id: id.clone(),
            created_at: created_at.clone(),
            ended_at: None,
            cueing_config: r.cueing_toml.clone(),
            platform_config: r.platform_toml.clone(),
            labels: r.labels.clone(),
            phase: Phase::Engaging,
            end_reason: None,
            sample_count: 0,
            rejected_count: 0,
            fidelity_report: None,
            recording_path: recording_path.clone(),
            parent_session_id: r.parent.clone(),
            run_id: r.run,
        };
        let stored = match self.store.insert(&row).await {
            Ok(()) => match r.run {
                // The run is taken only once its session exists; a run another simulator took
                // first is refused.
                Some(run) => crate::campaigns::store::CampaignStore::new(&self.store)
                    .start_run(run, &id)
                    .await
                    .map_err(|e| ServiceError::failed_precondition(e.to_string())),
                None => Ok(()),
            },
            Err(e) => Err(ServiceError::internal("storing the session", e)),
        };
        if let Err(e) = stored {
            if let (Some(recorder), Some(relative)) = (recorder, &recording_path) {
                drop(recorder);
                let _ = std::fs::remove_file(self.data_dir.join(relative));
            }
            let _ = self.store.discard(&id).await;
            return Err(e);
        }
        let slot = Arc::new(Slot {
            id: id.clone(),
            created_at,
            labels: r.labels,
            cueing_toml: r.cueing_toml,
            platform_toml: r.platform_toml,
            recording_path,
            parent: r.parent,
            run: r.run,
            live: Live::default(),
            view: Arc::default(),
            owner: Arc::clone(&owner),
            ready: std::sync::Mutex::new(Some(Ready { core, recorder })),
            park: watch::channel(None).0,
            done: watch::channel(None).0,
        });
        let shutting_down = {
            let mut sessions = self
                .sessions
                .lock()
                .map_err(|_| ServiceError::new(ErrorKind::Internal, "session registry poisoned"))?;
            sessions.insert(id.clone(), Arc::clone(&slot));
            self.shutting_down.load(Ordering::SeqCst)
        };
        if shutting_down {
            // The shutdown may have missed it: end it here, at neutral.
            let _ = self.end(&id, ParkReason::Shutdown).await;
            return Err(ServiceError::unavailable("the server is shutting down"));
        }
        tracing::info!(session = %id, "opened");
        Ok((id, owner))
    }

    /// Starts a session stepped in its transport's callback ([`pushed`]): what `pushed` held
    /// is answered now, later states as they come; a task keeps its clocks and parks it, and
    /// `lost` resolves (with why) if the client is gone. Once it parks, `rest` takes the
    /// transport's state source, if it has one to give (`None`: the callback drops what still
    /// arrives): the task reads it while parking, as a streamed session's does, and drains it
    /// afterwards ([`StateSource::DRAIN_AFTER_END`]).
    pub async fn start_pushed<Sink: PushSink, Source: StateSource + 'static>(
        self: &Arc<Self>,
        id: &str,
        pushed: &Arc<Pushed<Sink>>,
        sink: impl FnOnce(&SessionParams) -> Sink,
        lost: impl Future<Output = String> + Send + 'static,
        rest: impl FnOnce() -> Option<Source> + Send + 'static,
        first: FirstState,
    ) -> Result<(), ServiceError> {
        let slot = self.streamable(id).await?;
        let (Ready { core, recorder }, park) = self.take_ready(&slot, "is already streaming")?;
        let sink = sink(core.params());
        pushed.start(Arc::clone(&slot), core, recorder, sink, first);
        let stopping = self.stopping.clone();
        let pushed = Arc::clone(pushed);
        let task = tokio::spawn(async move {
            let (core, recorder, rest) = pushed::keep(pushed, park, lost, rest).await?;
            if let Some(rest) = rest.filter(|_| Source::DRAIN_AFTER_END) {
                tokio::spawn(task::drain(rest, stopping));
            }
            Some((core, recorder))
        });
        self.finish_when_done(slot, task);
        Ok(())
    }

    /// The slot of a running session `id`, to stream; an ended one is refused as such.
    async fn streamable(&self, id: &str) -> Result<Arc<Slot>, ServiceError> {
        match self.slot(id) {
            Some(slot) => Ok(slot),
            None if self.store.get(id).await.ok().flatten().is_some() => Err(
                ServiceError::failed_precondition(format!("session {id} has ended")),
            ),
            None => Err(unknown(id)),
        }
    }

    /// Takes what a session that has not started is made of, and what tells its task to park;
    /// `started` says why it cannot be taken (it has started before).
    fn take_ready(
        &self,
        slot: &Slot,
        started: &str,
    ) -> Result<(Ready, watch::Receiver<Option<ParkReason>>), ServiceError> {
        if self.shutting_down.load(Ordering::SeqCst) {
            return Err(ServiceError::unavailable("the server is shutting down"));
        }
        // Subscribe before taking the session, so a park request sent right after is seen.
        let park = slot.park.subscribe();
        let ready = slot.ready.lock().ok().and_then(|mut r| r.take());
        let ready = ready.ok_or_else(|| {
            ServiceError::failed_precondition(format!("session {} {started}", slot.id))
        })?;
        Ok((ready, park))
    }

    /// Finishes the session once its task has returned it.
    fn finish_when_done(
        self: &Arc<Self>,
        slot: Arc<Slot>,
        task: tokio::task::JoinHandle<Option<(SessionCore, Option<Recorder>)>>,
    ) {
        let registry = Arc::clone(self);
        tokio::spawn(async move {
            match task.await {
                Ok(Some((core, recorder))) => {
                    registry.finish(&slot, core, recorder).await;
                }
                Ok(None) => {
                    registry
                        .finish_failed(&slot, "internal error: stepping the session failed")
                        .await
                }
                Err(e) => {
                    registry
                        .finish_failed(&slot, &format!("internal error: {e}"))
                        .await
                }
            }
        });
    }

    /// The stored row of an ended session, and where its recording is, for a replay of it.
    pub async fn ended_recording(&self, id: &str) -> Result<(SessionRow, PathBuf), ServiceError> {
        if self.slot(id).is_some() {
            return Err(ServiceError::failed_precondition(format!(
                "session {id} is still running: replay it once it has ended"
            )));
        }
        let row = self
            .store
            .get(id)
            .await
            .map_err(|e| ServiceError::internal("reading the session", e))?
            .ok_or_else(|| unknown(id))?;
        let Some(relative) = row.recording_path.clone() else {
            return Err(ServiceError::failed_precondition(format!(
                "session {id} was not recorded (it was opened with record = false)"
            )));
        };
        let path = self.data_dir.join(relative);
        Ok((row, path))
    }

    /// Starts a replay session opened with [`Registry::open`]: a thread of its own steps it
    /// through `states` at `pacing` and sends its commands to `sink`.
    pub(super) fn start_replay<Sink: CommandSink + 'static>(
        self: &Arc<Self>,
        id: &str,
        states: Vec<pb::VehicleState>,
        pacing: Pacing,
        sink: Sink,
    ) -> Result<(), ServiceError> {
        let slot = self.slot(id).ok_or_else(|| unknown(id))?;
        let (Ready { core, recorder }, park) = self.take_ready(&slot, "has already started")?;
        let running = Arc::clone(&slot);
        let runtime = tokio::runtime::Handle::current();
        let task = tokio::task::spawn_blocking(move || {
            Some(replay_service::run(
                &running, core, recorder, &states, pacing, sink, park, &runtime,
            ))
        });
        self.finish_when_done(slot, task);
        Ok(())
    }

    /// Waits until a session has ended and returns its summary (at once for an ended one).
    pub async fn ended(&self, id: &str) -> Result<pb::SessionInfo, ServiceError> {
        let Some(slot) = self.slot(id) else {
            return self.stored(id).await;
        };
        wait_done(&slot).await
    }

    /// Ends a session: parks it if it is streaming and waits until it has ended.
    pub async fn close(self: &Arc<Self>, id: &str) -> Result<pb::SessionInfo, ServiceError> {
        self.end(id, ParkReason::Closed).await
    }

    async fn end(
        self: &Arc<Self>,
        id: &str,
        reason: ParkReason,
    ) -> Result<pb::SessionInfo, ServiceError> {
        let Some(slot) = self.slot(id) else {
            return self.stored(id).await;
        };
        let ready = slot.ready.lock().ok().and_then(|mut r| r.take());
        if let Some(Ready { mut core, recorder }) = ready {
            // Never streamed: at neutral already. Finished in a task of its own, so a caller that
            // gives up half-way (a cancelled CloseSession) cannot leave the session half-ended.
            core.start_parking(reason);
            let registry = Arc::clone(self);
            let finishing = Arc::clone(&slot);
            return tokio::spawn(async move { registry.finish(&finishing, core, recorder).await })
                .await
                .map_err(|e| ServiceError::internal("ending the session", e));
        }
        slot.park.send_replace(Some(reason));
        wait_done(&slot).await
    }

    /// The platform the running session `id` runs (TOML), if it runs here.
    pub fn platform_toml(&self, id: &str) -> Option<String> {
        self.slot(id).map(|slot| slot.platform_toml.clone())
    }

    /// A viewer of the running session `id`: `Ok(None)` when it is not running here, `Err` when
    /// it has [`MAX_VIEWERS_PER_SESSION`] viewers already.
    pub fn view(&self, id: &str) -> Result<Option<super::view::Viewer>, ServiceError> {
        let Some(slot) = self.slot(id) else {
            return Ok(None);
        };
        super::view::Viewer::new(
            &slot.view,
            slot.done.subscribe(),
            slot.platform_toml.clone(),
            MAX_VIEWERS_PER_SESSION,
        )
        .map(Some)
        .ok_or_else(|| {
            ServiceError::new(
                ErrorKind::ResourceExhausted,
                format!(
                    "session {id} has {MAX_VIEWERS_PER_SESSION} viewers already, the most it takes"
                ),
            )
        })
    }

    /// The state of a session, live or stored.
    pub async fn info(&self, id: &str) -> Result<pb::SessionInfo, ServiceError> {
        match self.slot(id) {
            Some(slot) => Ok(slot.info(
                slot.live.phase(),
                slot.live.samples.load(Ordering::Relaxed),
                slot.live.rejected.load(Ordering::Relaxed),
            )),
            None => self.stored(id).await,
        }
    }

    async fn stored(&self, id: &str) -> Result<pb::SessionInfo, ServiceError> {
        match self
            .store
            .get(id)
            .await
            .map_err(|e| ServiceError::internal("reading the session", e))?
        {
            Some(row) => Ok(row_to_wire(row)),
            None => Err(unknown(id)),
        }
    }

    /// Records how a session ended, finishes its recording, and forgets it.
    async fn finish(
        &self,
        slot: &Slot,
        core: SessionCore,
        recorder: Option<Recorder>,
    ) -> pb::SessionInfo {
        let mut end_reason = core
            .park_reason()
            .map_or_else(|| ParkReason::Closed.to_string(), ToString::to_string);
        let (samples, rejected) = core.counts();
        let report = serde_json::to_string(&core.report()).unwrap_or_default();
        let mut phase = core.phase();
        if let Some(recorder) = recorder {
            let summary = BTreeMap::from([
                ("end_reason".to_owned(), end_reason.clone()),
                ("phase".to_owned(), phase.name().to_owned()),
                ("sample_count".to_owned(), samples.to_string()),
                ("rejected_count".to_owned(), rejected.to_string()),
                ("fidelity_report".to_owned(), report.clone()),
            ]);
            let finished = tokio::task::spawn_blocking(move || recorder.finish(summary)).await;
            match finished {
                Ok(Ok(_)) => {}
                Ok(Err(e)) => {
                    tracing::error!(session = %slot.id, "recording: {e}");
                    end_reason = format!("{end_reason}; recording failed: {e}");
                    phase = Phase::Faulted;
                }
                Err(e) => tracing::error!(session = %slot.id, "recording writer: {e}"),
            }
        }
        tracing::info!(session = %slot.id, samples, rejected, reason = %end_reason, "ended");
        let end = SessionEnd {
            phase,
            end_reason,
            sample_count: samples,
            rejected_count: rejected,
            fidelity_report: report,
        };
        self.conclude(slot, end).await
    }

    /// Stores the end, forgets the session and tells whoever waits for it.
    async fn conclude(&self, slot: &Slot, end: SessionEnd) -> pb::SessionInfo {
        if let Err(e) = self.store.finish(&slot.id, &end).await {
            tracing::error!(session = %slot.id, "storing the end: {e}");
        }
        if let Some(run) = slot.run {
            let campaigns = crate::campaigns::store::CampaignStore::new(&self.store);
            if let Err(e) = campaigns.end_run(run, &slot.id, end.sample_count > 0).await {
                tracing::error!(session = %slot.id, run, "storing the run's end: {e}");
            }
        }
        slot.live.set_phase(end.phase);
        let info = pb::SessionInfo {
            ended_at: now_rfc3339(),
            end_reason: end.end_reason,
            fidelity_report_json: end.fidelity_report,
            ..slot.info(end.phase, end.sample_count, end.rejected_count)
        };
        if let Ok(mut sessions) = self.sessions.lock() {
            sessions.remove(&slot.id);
        }
        slot.done.send_replace(Some(info.clone()));
        info
    }

    /// Parks every session (server shutdown) and waits until all have ended; refuses new ones.
    pub async fn park_all(self: &Arc<Self>) {
        self.shutting_down.store(true, Ordering::SeqCst);
        self.stopping.cancel();
        loop {
            // Registered before the count is read, so an open that ends meanwhile is not missed.
            let open_ended = self.opened.notified();
            tokio::pin!(open_ended);
            open_ended.as_mut().enable();
            let ids: Vec<String> = self
                .sessions
                .lock()
                .map(|s| s.keys().cloned().collect())
                .unwrap_or_default();
            let opening = self.opening.load(Ordering::SeqCst);
            if ids.is_empty() && opening == 0 {
                return;
            }
            let ends = ids.iter().map(|id| self.end(id, ParkReason::Shutdown));
            for result in futures::future::join_all(ends).await {
                if let Err(e) = result {
                    tracing::warn!("parking at shutdown: {e}");
                }
            }
            // An open in flight ends on its own (it sees the flag, or makes a session the next
            // round parks): wait for one to end, then look again.
            if opening > 0 {
                open_ended.await;
            }
        }
    }

    /// Ends a session whose task failed: faulted, with the counts it had published.
    async fn finish_failed(&self, slot: &Slot, reason: &str) {
        tracing::error!(session = %slot.id, "{reason}");
        let end = SessionEnd {
            phase: Phase::Faulted,
            end_reason: reason.to_owned(),
            sample_count: slot.live.samples.load(Ordering::Relaxed),
            rejected_count: slot.live.rejected.load(Ordering::Relaxed),
            fidelity_report: String::new(),
        };
        self.conclude(slot, end).await;
    }
}

/// An open in progress: counted in [`Registry::opening`] until dropped, whether it finished,
/// failed or was cancelled (a client that hung up mid-open), so a shutdown never waits for one
/// that is gone.
struct Opening(Arc<Registry>);

impl Drop for Opening {
    fn drop(&mut self) {
        self.0.opening.fetch_sub(1, Ordering::SeqCst);
        self.0.opened.notify_waiters();
    }
}

/// Creates `dir` if needed (as opening a recorded session does), then creates, writes and removes
/// a small file in it.
fn write_and_remove_a_file(dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("creating {}: {e}", dir.display()))?;
    let file = dir.join(format!(".storage-check-{}", uuid::Uuid::new_v4()));
    std::fs::write(&file, b"motion-server storage check\n")
        .map_err(|e| format!("creating a file in {}: {e}", dir.display()))?;
    std::fs::remove_file(&file).map_err(|e| format!("removing {}: {e}", file.display()))
}

/// Waits for a session's summary.
async fn wait_done(slot: &Slot) -> Result<pb::SessionInfo, ServiceError> {
    let mut done = slot.done.subscribe();
    let info = done
        .wait_for(Option::is_some)
        .await
        .map_err(|_| ServiceError::new(ErrorKind::Internal, "the session task stopped"))?;
    info.clone().ok_or_else(|| {
        ServiceError::new(ErrorKind::Internal, "the session ended without a summary")
    })
}

fn session_metadata(id: &str, created_at: &str, r: &Resolved) -> BTreeMap<String, String> {
    let SessionParams {
        nominal_rate_hz,
        watchdog_timeout_s,
        engage_time_s,
        max_consecutive_rejections,
    } = r.params;
    BTreeMap::from([
        ("session_id".to_owned(), id.to_owned()),
        ("created_at".to_owned(), created_at.to_owned()),
        ("cueing_toml".to_owned(), r.cueing_toml.clone()),
        ("platform_toml".to_owned(), r.platform_toml.clone()),
        ("nominal_rate_hz".to_owned(), nominal_rate_hz.to_string()),
        (
            "watchdog_timeout_s".to_owned(),
            watchdog_timeout_s.to_string(),
        ),
        ("engage_time_s".to_owned(), engage_time_s.to_string()),
        (
            "max_consecutive_rejections".to_owned(),
            max_consecutive_rejections.to_string(),
        ),
        ("pilot".to_owned(), r.labels.pilot.clone()),
        ("campaign".to_owned(), r.labels.campaign.clone()),
        ("condition".to_owned(), r.labels.condition.clone()),
        ("task".to_owned(), r.labels.task.clone()),
        ("notes".to_owned(), r.labels.notes.clone()),
        (
            "parent_session_id".to_owned(),
            r.parent.clone().unwrap_or_default(),
        ),
    ])
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::super::open;
    use super::super::testing::lab;
    use super::*;

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn an_open_whose_caller_goes_away_is_made_whole_and_not_left_counted() {
        let lab = lab("open-cancelled").await;
        let request = pb::OpenSessionRequest {
            nominal_rate_hz: 100.0,
            record: Some(true),
            ..Default::default()
        };
        let mut opening = Box::pin(open::open(&lab.registry, request));
        // One poll starts the open (it waits for its recording's file); then its caller is gone.
        assert!(futures::poll!(&mut opening).is_pending());
        drop(opening);
        // The session is made all the same (its idle time closes it if nobody streams) …
        for _ in 0..500 {
            if lab.registry.running() == 1 {
                break;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        assert_eq!(
            lab.registry.running(),
            1,
            "the open finished without its caller"
        );
        // … and a shutdown waits for no open that is gone.
        tokio::time::timeout(Duration::from_secs(10), lab.registry.park_all())
            .await
            .expect("the shutdown ends");
        assert_eq!(lab.registry.running(), 0);
    }
}
