//! Tuning jobs over REST: `POST /tuning` starts [`crate::tuning::tune`] on ended sessions'
//! recordings, `GET /tuning/{id}` follows its progress and gives the tuned TOML once it is done,
//! `DELETE /tuning/{id}` stops it.
//!
//! One job runs at a time (a second is refused with 409 while it does), on a thread of its own
//! replaying one maneuver at a time, so a tuning takes at most one core from the sessions. Jobs
//! live in the server's memory: the last [`KEPT_JOBS`] are kept, and a restart forgets them (the
//! result is a TOML document to save, not a record).

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use axum::Json;
use axum::body::Bytes;
use axum::extract::{Extension, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use motion_cueing::presets::PresetKind;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::problem::{ApiPath, Problem};
use super::sessions::{ConfigJson, config_text};
use crate::sessions::Registry;
use crate::tuning::{self, Bounds, Maneuver, Parameter, SearchMethod, TuneSpec};

/// Finished jobs kept for `GET /tuning/{id}`.
pub const KEPT_JOBS: usize = 16;

/// Sessions a job may tune on, and hold out.
pub const MAX_SESSIONS: usize = 16;

/// Evaluations a job may ask for.
pub const MAX_EVALUATIONS: usize = 2000;

/// `POST /tuning`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TuningBody {
    /// The starting washout.
    pub cueing: ConfigJson,
    /// The platform; `stewart-utias` when absent.
    #[serde(default)]
    pub platform: Option<ConfigJson>,
    /// Ended, recorded sessions whose states the score is taken on (1 to 16).
    pub sessions: Vec<String>,
    /// Ended, recorded sessions the start and the result are compared on (0 to 16).
    #[serde(default)]
    pub held_out: Vec<String>,
    /// Parameters to search, `KEY=LO..HI` or `KEY=LO..HI:log`; the washout's own set when empty.
    #[serde(default)]
    pub parameters: Vec<String>,
    /// Evaluations at most (1 to 2000, default 100).
    #[serde(default)]
    pub evaluations: Option<usize>,
    /// How to search: `cma-es` (default, global) or `nelder-mead` (local).
    #[serde(default)]
    pub search: Option<String>,
    /// The search's seed (default 1).
    #[serde(default)]
    pub seed: Option<u64>,
    /// Largest share of any session's rows the envelope may limit; when absent, no session may
    /// have more rows limited than the start has on it.
    #[serde(default)]
    pub max_limited_share: Option<f64>,
    /// Largest peak use of any limit, % (default 100).
    #[serde(default)]
    pub max_limit_use: Option<f64>,
}

/// A tuning job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TuningJob {
    /// Its id.
    pub id: String,
    /// `running`, `done`, `failed` or `stopped`.
    pub status: String,
    /// Evaluations made so far.
    pub evaluations_done: usize,
    /// Evaluations at most.
    pub evaluations_total: usize,
    /// The best feasible score so far (`null` before one is found).
    pub best_score: Option<f64>,
    /// Why it failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The tuned configuration, once done (save it and pass it as `--cueing FILE.toml`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cueing_toml: Option<String>,
    /// The comparison of the start and the result, once done (the JSON of
    /// `motion-server tune --report`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub report: Option<serde_json::Value>,
    /// The same as text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<String>,
}

/// A started job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TuningStarted {
    /// Its id.
    pub id: String,
    /// Where to follow it.
    pub location: String,
}

/// A job and the flag that stops it.
#[derive(Debug, Clone)]
struct Entry {
    job: Arc<Mutex<TuningJob>>,
    stop: Arc<AtomicBool>,
}

/// The server's tuning jobs.
#[derive(Debug, Default)]
pub struct TuningJobs {
    jobs: Mutex<VecDeque<Entry>>,
}

/// A lock that a panicked holder does not make unusable (a job's thread that panicked leaves its
/// job readable, and marked failed).
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl TuningJobs {
    fn entry(&self, id: &str) -> Option<Entry> {
        lock(&self.jobs)
            .iter()
            .find(|e| lock(&e.job).id == id)
            .cloned()
    }

    fn find(&self, id: &str) -> Option<TuningJob> {
        self.entry(id).map(|e| lock(&e.job).clone())
    }

    /// Adds a job unless one is running; drops the oldest finished ones past [`KEPT_JOBS`].
    fn start(&self, total: usize) -> Result<Entry, Problem> {
        let mut jobs = lock(&self.jobs);
        if let Some(running) = jobs
            .iter()
            .map(|e| lock(&e.job))
            .find(|j| j.status == "running")
        {
            return Err(Problem::new(
                StatusCode::CONFLICT,
                format!(
                    "tuning job {} is running ({} of {} evaluations): one runs at a time",
                    running.id, running.evaluations_done, running.evaluations_total
                ),
            ));
        }
        while jobs.len() >= KEPT_JOBS {
            jobs.pop_front();
        }
        let job = Arc::new(Mutex::new(TuningJob {
            id: uuid::Uuid::new_v4().to_string(),
            status: "running".into(),
            evaluations_done: 0,
            evaluations_total: total,
            best_score: None,
            error: None,
            cueing_toml: None,
            report: None,
            table: None,
        }));
        let entry = Entry {
            job,
            stop: Arc::new(AtomicBool::new(false)),
        };
        jobs.push_back(entry.clone());
        Ok(entry)
    }
}

async fn maneuvers(
    registry: &Registry,
    field: &str,
    ids: &[String],
) -> Result<Vec<Maneuver>, Problem> {
    let mut out = Vec::with_capacity(ids.len());
    for (i, id) in ids.iter().enumerate() {
        let (_, path) = registry.ended_recording(id).await?;
        let maneuver = tokio::task::spawn_blocking(move || Maneuver::from_file(&path))
            .await
            .map_err(|e| Problem::internal("reading a recording", e))?
            .map_err(|e| Problem::new(StatusCode::CONFLICT, format!("{field}[{i}]: {e}")))?;
        out.push(Maneuver {
            name: id.clone(),
            ..maneuver
        });
    }
    Ok(out)
}

/// Starts a tuning of a washout on ended sessions' recordings; answers at once (202) with the
/// job, which runs until done or failed.
#[utoipa::path(post, path = "/tuning", operation_id = "startTuning", tag = "tuning",
    request_body = TuningBody,
    responses((status = 202, body = TuningStarted),
        (status = 400, body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "A session is not known", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "A session is running or not recorded, or a job is running", body = Problem, content_type = "application/problem+json")))]
pub async fn start(
    State(registry): State<Arc<Registry>>,
    Extension(jobs): Extension<Arc<TuningJobs>>,
    bytes: Bytes,
) -> Result<Response, Problem> {
    let request: TuningBody = super::problem::json_body(&bytes)?;
    if request.sessions.is_empty() || request.sessions.len() > MAX_SESSIONS {
        return Err(Problem::bad_request(format!(
            "sessions holds {} ids: give 1 to {MAX_SESSIONS}",
            request.sessions.len()
        )));
    }
    if request.held_out.len() > MAX_SESSIONS {
        return Err(Problem::bad_request(format!(
            "held_out holds {} ids: give at most {MAX_SESSIONS}",
            request.held_out.len()
        )));
    }
    let evaluations = request.evaluations.unwrap_or(100);
    if !(1..=MAX_EVALUATIONS).contains(&evaluations) {
        return Err(Problem::bad_request(format!(
            "evaluations = {evaluations} is out of range [1, {MAX_EVALUATIONS}]"
        )));
    }
    let max_limit_use = request.max_limit_use.unwrap_or(100.0);
    if !(max_limit_use > 0.0 && max_limit_use.is_finite()) {
        return Err(Problem::bad_request(format!(
            "max_limit_use = {max_limit_use} is out of range: must be > 0"
        )));
    }
    if let Some(share) = request.max_limited_share
        && !(0.0..=1.0).contains(&share)
    {
        return Err(Problem::bad_request(format!(
            "max_limited_share = {share} is out of range [0, 1]"
        )));
    }
    let parameters = request
        .parameters
        .iter()
        .enumerate()
        .map(|(i, p)| {
            Parameter::parse(p).map_err(|e| Problem::bad_request(format!("parameters[{i}]: {e}")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let search = match request.search.as_deref() {
        None => SearchMethod::default(),
        Some(name) => SearchMethod::from_name(name).ok_or_else(|| {
            Problem::bad_request(format!(
                "search: {name:?} is not a search method: cma-es or nelder-mead"
            ))
        })?,
    };
    let cueing_toml = config_text(PresetKind::Cueing, "cueing", &request.cueing)?;
    motion_cueing::CueingConfig::from_toml(&cueing_toml)
        .map_err(|e| Problem::bad_request(format!("cueing: {e}")))?;
    let platform_text = match &request.platform {
        Some(p) => config_text(PresetKind::Platform, "platform", p)?,
        None => config_text(
            PresetKind::Platform,
            "platform",
            &ConfigJson::Preset("stewart-utias".into()),
        )?,
    };
    let platform = motion_cueing::PlatformConfig::from_toml(&platform_text)
        .map_err(|e| Problem::bad_request(format!("platform: {e}")))?;
    let tuning_on = maneuvers(&registry, "sessions", &request.sessions).await?;
    let held_out = maneuvers(&registry, "held_out", &request.held_out).await?;
    let Entry { job, stop } = jobs.start(evaluations)?;
    let id = lock(&job).id.clone();
    let thread_job = Arc::clone(&job);
    let seed = request.seed.unwrap_or(1);
    let start_name = match &request.cueing {
        ConfigJson::Preset(p) => p.clone(),
        ConfigJson::Toml(_) => "the given TOML".into(),
    };
    let spawned = std::thread::Builder::new()
        .name("tuning".into())
        .spawn(move || {
            let job = thread_job;
            let run = || {
                let spec = TuneSpec {
                    cueing_toml,
                    platform,
                    parameters,
                    maneuvers: tuning_on,
                    held_out,
                    bounds: Bounds {
                        max_limited_fraction: request.max_limited_share,
                        max_limit_use_percent: max_limit_use,
                    },
                    evaluations,
                    search,
                    seed,
                    threads: 1,
                };
                let progress = |done: usize, _: usize, best: f64| {
                    let mut j = lock(&job);
                    j.evaluations_done = done;
                    j.best_score = best.is_finite().then_some(best);
                };
                let tuned = tuning::tune(&spec, &progress, &stop)?;
                Ok::<_, tuning::TuneError>((
                    tuning::annotated(&tuned, &spec, &start_name),
                    tuning::report_json(&tuned, &spec),
                    tuning::table(&tuned, &spec),
                    tuned.result.score,
                ))
            };
            // A panic in the search fails the job instead of leaving it running for ever.
            let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(run));
            let mut j = lock(&job);
            match outcome {
                Ok(Ok((toml, report, table, score))) => {
                    j.status = "done".into();
                    j.best_score = Some(score);
                    j.cueing_toml = Some(toml);
                    j.report = Some(report);
                    j.table = Some(table);
                }
                Ok(Err(tuning::TuneError::Stopped)) => {
                    j.status = "stopped".into();
                    j.error = Some("stopped by DELETE".into());
                }
                Ok(Err(e)) => {
                    j.status = "failed".into();
                    j.error = Some(e.to_string());
                }
                Err(_) => {
                    j.status = "failed".into();
                    j.error = Some("the search stopped unexpectedly (a panic; see the log)".into());
                }
            }
        });
    if let Err(e) = spawned {
        let mut j = lock(&job);
        j.status = "failed".into();
        j.error = Some(format!("starting the tuning thread: {e}"));
        return Err(Problem::internal("starting the tuning thread", e));
    }
    let location = format!("/api/v1/tuning/{id}");
    let header_value =
        HeaderValue::from_str(&location).map_err(|e| Problem::internal("location", e))?;
    Ok((
        StatusCode::ACCEPTED,
        [(header::LOCATION, header_value)],
        Json(TuningStarted { id, location }),
    )
        .into_response())
}

/// A tuning job: its progress, and once done the tuned TOML and the comparison.
#[utoipa::path(get, path = "/tuning/{id}", operation_id = "showTuning", tag = "tuning",
    params(("id" = String, Path, description = "The job")),
    responses((status = 200, body = TuningJob), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn show(
    Extension(jobs): Extension<Arc<TuningJobs>>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<TuningJob>, Problem> {
    jobs.find(&id)
        .map(Json)
        .ok_or_else(|| Problem::not_found(format!("no tuning job {}", crate::text::shown(&id))))
}

/// Stops a running tuning job at its next evaluation (it ends `stopped`); a finished one is
/// left as it is. Answers with the job as it stands.
#[utoipa::path(delete, path = "/tuning/{id}", operation_id = "stopTuning", tag = "tuning",
    params(("id" = String, Path, description = "The job")),
    responses((status = 200, body = TuningJob), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn stop(
    Extension(jobs): Extension<Arc<TuningJobs>>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<TuningJob>, Problem> {
    let entry = jobs
        .entry(&id)
        .ok_or_else(|| Problem::not_found(format!("no tuning job {}", crate::text::shown(&id))))?;
    entry.stop.store(true, Ordering::Relaxed);
    Ok(Json(lock(&entry.job).clone()))
}
