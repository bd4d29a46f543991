//! `/api/v1/campaigns…`, `/pilots`, `/questionnaires`, `/runs…`: experiment campaigns over REST
//! (issue #6): build a campaign (conditions, pilots, tasks, a questionnaire), plan its
//! counterbalanced runs, give a pilot their next run (blinded: the condition's code, never its
//! name), take ratings, and read the results per condition and item (JSON) or per run and item
//! (CSV, for R or pandas).

// utoipa's `params(...)` expands to paths this lint flags.
#![allow(unused_qualifications)]

use std::fmt::Write as _;
use std::sync::Arc;

use axum::Json;
use axum::body::Bytes;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use motion_cueing::presets::PresetKind;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use super::problem::{ApiPath, ApiQuery, Problem};
use super::sessions::{ConfigJson, config_text};
use crate::campaigns::stats;
use crate::campaigns::store::{
    Answer, Campaign, CampaignError, CampaignStore, ConditionKind, Pilot, Questionnaire, Rating,
    ResultRow, Run, Task,
};
use crate::sessions::Registry;

impl From<CampaignError> for Problem {
    fn from(e: CampaignError) -> Self {
        match e {
            CampaignError::NotFound { .. } => Problem::not_found(e.to_string()),
            CampaignError::Conflict(m) => Problem::new(StatusCode::CONFLICT, m),
            CampaignError::Invalid(m) => Problem::bad_request(m),
            CampaignError::Database(e) => Problem::internal("campaign storage", e),
        }
    }
}

fn store(registry: &Registry) -> CampaignStore {
    CampaignStore::new(registry.store())
}

fn body<T: serde::de::DeserializeOwned>(bytes: &Bytes) -> Result<T, Problem> {
    super::problem::json_body(bytes)
}

fn created<T: Serialize>(location: String, value: T) -> Response {
    match HeaderValue::from_str(&location) {
        Ok(l) => (StatusCode::CREATED, [(header::LOCATION, l)], Json(value)).into_response(),
        Err(_) => (StatusCode::CREATED, Json(value)).into_response(),
    }
}

/// `POST /campaigns`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewCampaign {
    /// Unique name.
    pub name: String,
    /// What it compares.
    #[serde(default)]
    pub description: String,
    /// The questionnaire its runs are rated on (`GET /questionnaires`; 1 and 2 are the
    /// templates).
    pub questionnaire_id: i64,
}

/// Creates a campaign.
#[utoipa::path(post, path = "/campaigns", operation_id = "createCampaign", tag = "campaigns", request_body = NewCampaign,
    responses((status = 201, body = Campaign), (status = 400, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn create_campaign(
    State(registry): State<Arc<Registry>>,
    bytes: Bytes,
) -> Result<Response, Problem> {
    let new: NewCampaign = body(&bytes)?;
    let campaigns = store(&registry);
    let id = campaigns
        .create_campaign(&new.name, &new.description, Some(new.questionnaire_id))
        .await?;
    Ok(created(
        format!("/api/v1/campaigns/{id}"),
        campaigns.campaign(id).await?,
    ))
}

/// Paging of `GET /campaigns`.
#[derive(Debug, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct CampaignsQuery {
    /// Campaigns per page, 1 to 1000 (default 50).
    pub limit: Option<u32>,
    /// The previous page's `next_cursor`.
    pub cursor: Option<i64>,
}

/// A page of campaigns, oldest first.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct CampaignPage {
    /// The campaigns.
    pub campaigns: Vec<Campaign>,
    /// Pass as `cursor` for the next page; absent on the last.
    pub next_cursor: Option<String>,
}

/// Lists campaigns.
#[utoipa::path(get, path = "/campaigns", operation_id = "listCampaigns", tag = "campaigns", params(CampaignsQuery),
    responses((status = 200, body = CampaignPage), (status = 400, body = Problem, content_type = "application/problem+json")))]
pub async fn list_campaigns(
    State(registry): State<Arc<Registry>>,
    ApiQuery(query): ApiQuery<CampaignsQuery>,
) -> Result<Json<CampaignPage>, Problem> {
    let limit = query.limit.unwrap_or(super::sessions::DEFAULT_PAGE);
    if !(1..=super::sessions::MAX_PAGE).contains(&limit) {
        return Err(Problem::bad_request(format!(
            "query parameter limit = {limit} is out of range [1, {}]",
            super::sessions::MAX_PAGE
        )));
    }
    let (campaigns, more) = store(&registry)
        .campaigns(limit, query.cursor.unwrap_or(0))
        .await?;
    let next_cursor = more
        .then(|| campaigns.last().map(|c| c.id.to_string()))
        .flatten();
    Ok(Json(CampaignPage {
        campaigns,
        next_cursor,
    }))
}

/// A condition as the experimenter sees it.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct ConditionJson {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// The blind code the pilot sees.
    pub code: String,
    /// `motion` or `fixed-base`.
    pub kind: String,
}

/// A campaign with everything in it.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct CampaignDetail {
    /// The campaign.
    #[serde(flatten)]
    pub campaign: Campaign,
    /// Its conditions.
    pub conditions: Vec<ConditionJson>,
    /// Its pilots.
    pub pilots: Vec<Pilot>,
    /// Its tasks.
    pub tasks: Vec<Task>,
    /// Its questionnaire.
    pub questionnaire: Option<Questionnaire>,
}

/// One campaign: conditions, pilots, tasks, questionnaire.
#[utoipa::path(get, path = "/campaigns/{id}", operation_id = "showCampaign", tag = "campaigns", params(("id" = i64, Path, description = "Campaign id")),
    responses((status = 200, body = CampaignDetail), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn show_campaign(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<CampaignDetail>, Problem> {
    let campaigns = store(&registry);
    let campaign = campaigns.campaign(id).await?;
    let conditions = campaigns
        .conditions(id)
        .await?
        .into_iter()
        .map(|c| ConditionJson {
            id: c.id,
            name: c.name,
            code: c.code,
            kind: match c.kind {
                ConditionKind::Motion { .. } => "motion".into(),
                ConditionKind::FixedBase => "fixed-base".into(),
            },
        })
        .collect();
    let questionnaire = match campaign.questionnaire_id {
        Some(q) => Some(campaigns.questionnaire(q).await?),
        None => None,
    };
    Ok(Json(CampaignDetail {
        conditions,
        pilots: campaigns.pilots(Some(id)).await?,
        tasks: campaigns.tasks(id).await?,
        questionnaire,
        campaign,
    }))
}

/// `POST /campaigns/{id}/conditions`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewCondition {
    /// Name (the experimenter's).
    pub name: String,
    /// Blind code the pilot sees, e.g. `A`.
    pub code: String,
    /// `motion` (with `cueing`) or `fixed-base`.
    pub kind: String,
    /// The washout of a motion condition.
    pub cueing: Option<ConfigJson>,
    /// The platform.
    pub platform: ConfigJson,
}

/// Adds a condition.
#[utoipa::path(post, path = "/campaigns/{id}/conditions", operation_id = "addCondition", tag = "campaigns", params(("id" = i64, Path, description = "Campaign id")),
    request_body = NewCondition,
    responses((status = 201, body = ConditionJson), (status = 400, body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"), (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn add_condition(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
    bytes: Bytes,
) -> Result<Response, Problem> {
    let new: NewCondition = body(&bytes)?;
    let kind = match (new.kind.as_str(), &new.cueing) {
        ("motion", Some(c)) => ConditionKind::Motion {
            cueing_toml: config_text(PresetKind::Cueing, "cueing", c)?,
        },
        ("motion", None) => {
            return Err(Problem::bad_request("a motion condition needs `cueing`"));
        }
        ("fixed-base", None) => ConditionKind::FixedBase,
        ("fixed-base", Some(_)) => {
            return Err(Problem::bad_request(
                "a fixed-base condition takes no `cueing` (the platform stays at neutral)",
            ));
        }
        (other, _) => {
            return Err(Problem::bad_request(format!(
                "kind = `{other}` is not `motion` or `fixed-base`"
            )));
        }
    };
    let platform = config_text(PresetKind::Platform, "platform", &new.platform)?;
    let condition = store(&registry)
        .add_condition(id, &new.name, &new.code, &kind, &platform)
        .await?;
    Ok(created(
        format!("/api/v1/campaigns/{id}"),
        ConditionJson {
            id: condition,
            name: new.name,
            code: new.code,
            kind: new.kind,
        },
    ))
}

/// `POST /pilots`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewPilot {
    /// Code or pseudonym (never a name).
    pub code: String,
    /// Experience notes.
    #[serde(default)]
    pub experience: String,
}

/// Adds a pilot.
#[utoipa::path(post, path = "/pilots", operation_id = "addPilot", tag = "campaigns", request_body = NewPilot,
    responses((status = 201, body = Pilot), (status = 400, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn add_pilot(
    State(registry): State<Arc<Registry>>,
    bytes: Bytes,
) -> Result<Response, Problem> {
    let new: NewPilot = body(&bytes)?;
    let id = store(&registry)
        .add_pilot(&new.code, &new.experience)
        .await?;
    Ok(created(
        "/api/v1/pilots".into(),
        Pilot {
            id,
            code: new.code,
            experience: new.experience,
        },
    ))
}

/// Every pilot.
#[utoipa::path(get, path = "/pilots", operation_id = "listPilots", tag = "campaigns", responses((status = 200, body = Vec<Pilot>)))]
pub async fn list_pilots(
    State(registry): State<Arc<Registry>>,
) -> Result<Json<Vec<Pilot>>, Problem> {
    Ok(Json(store(&registry).pilots(None).await?))
}

/// `POST /campaigns/{id}/pilots`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Enrolment {
    /// The pilot.
    pub pilot_id: i64,
}

/// Enrols a pilot in the campaign.
#[utoipa::path(post, path = "/campaigns/{id}/pilots", operation_id = "enrollPilot", tag = "campaigns", params(("id" = i64, Path, description = "Campaign id")),
    request_body = Enrolment,
    responses((status = 204, description = "Enrolled"), (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn enroll(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
    bytes: Bytes,
) -> Result<StatusCode, Problem> {
    let e: Enrolment = body(&bytes)?;
    store(&registry).enroll(id, e.pilot_id).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// `POST /campaigns/{id}/tasks`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewTask {
    /// Name, e.g. a maneuver.
    pub name: String,
    /// Description.
    #[serde(default)]
    pub description: String,
}

/// Adds a task.
#[utoipa::path(post, path = "/campaigns/{id}/tasks", operation_id = "addTask", tag = "campaigns", params(("id" = i64, Path, description = "Campaign id")),
    request_body = NewTask,
    responses((status = 201, body = Task), (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn add_task(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
    bytes: Bytes,
) -> Result<Response, Problem> {
    let new: NewTask = body(&bytes)?;
    let task = store(&registry)
        .add_task(id, &new.name, &new.description)
        .await?;
    Ok(created(
        format!("/api/v1/campaigns/{id}"),
        Task {
            id: task,
            name: new.name,
            description: new.description,
        },
    ))
}

/// Every questionnaire (the templates first), with items and scales.
#[utoipa::path(get, path = "/questionnaires", operation_id = "listQuestionnaires", tag = "campaigns", responses((status = 200, body = Vec<Questionnaire>)))]
pub async fn list_questionnaires(
    State(registry): State<Arc<Registry>>,
) -> Result<Json<Vec<Questionnaire>>, Problem> {
    Ok(Json(store(&registry).questionnaires().await?))
}

/// `POST /campaigns/{id}/plan`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanBody {
    /// Times each pilot flies each condition of each task, 1 to 100.
    pub repetitions: u32,
}

/// Plans the campaign's runs: every pilot flies every condition of every task, in a
/// counterbalanced order (Williams designs).
#[utoipa::path(post, path = "/campaigns/{id}/plan", operation_id = "planRuns", tag = "campaigns", params(("id" = i64, Path, description = "Campaign id")),
    request_body = PlanBody,
    responses((status = 201, body = Vec<Run>), (status = 400, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn plan(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
    bytes: Bytes,
) -> Result<Response, Problem> {
    let plan: PlanBody = body(&bytes)?;
    let runs = store(&registry).plan_runs(id, plan.repetitions).await?;
    Ok(created(format!("/api/v1/campaigns/{id}/runs"), runs))
}

/// Which runs.
#[derive(Debug, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct RunsQuery {
    /// Only this pilot's.
    pub pilot: Option<i64>,
}

/// The campaign's runs, in each pilot's order.
#[utoipa::path(get, path = "/campaigns/{id}/runs", operation_id = "listRuns", tag = "campaigns", params(("id" = i64, Path, description = "Campaign id"), RunsQuery),
    responses((status = 200, body = Vec<Run>), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn runs(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(query): ApiQuery<RunsQuery>,
) -> Result<Json<Vec<Run>>, Problem> {
    let campaigns = store(&registry);
    campaigns.campaign(id).await?;
    Ok(Json(campaigns.runs(id, query.pilot).await?))
}

/// A run as the pilot sees it: the condition's code, never its name.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct NextRun {
    /// The run (pass as `run_id` to OpenSession).
    pub run_id: i64,
    /// Place in the pilot's queue, from 0.
    pub planned_order: i64,
    /// Runs of the pilot's queue still to fly, this one included.
    pub remaining: usize,
    /// The condition's blind code.
    pub condition_code: String,
    /// The task.
    pub task: String,
    /// Which repetition, from 0.
    pub repetition: i64,
    /// `planned` (to fly), `flying`, or `flown` (to rate before the next).
    pub status: String,
}

/// The pilot's next run: one being flown, or flown and not yet rated, first; else the next to
/// fly (open its session with OpenSession `run_id`); 404 when every run is rated.
#[utoipa::path(get, path = "/campaigns/{id}/pilots/{pilot}/next", operation_id = "showNextRun", tag = "campaigns",
    params(("id" = i64, Path, description = "Campaign id"), ("pilot" = i64, Path, description = "Pilot id")),
    responses((status = 200, body = NextRun), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn next_run(
    State(registry): State<Arc<Registry>>,
    ApiPath((id, pilot)): ApiPath<(i64, i64)>,
) -> Result<Json<NextRun>, Problem> {
    let campaigns = store(&registry);
    campaigns.campaign(id).await?;
    let Some(run) = campaigns.next_run(id, pilot).await? else {
        return Err(Problem::not_found(format!(
            "pilot {pilot} has no run left to fly in campaign {id}"
        )));
    };
    let remaining = campaigns
        .runs(id, Some(pilot))
        .await?
        .iter()
        .filter(|r| r.status == "planned")
        .count();
    let condition = campaigns.condition(run.condition_id).await?;
    let task = campaigns
        .tasks(id)
        .await?
        .into_iter()
        .find(|t| t.id == run.task_id)
        .map(|t| t.name)
        .unwrap_or_default();
    Ok(Json(NextRun {
        run_id: run.id,
        planned_order: run.planned_order,
        remaining,
        condition_code: condition.code,
        task,
        repetition: run.repetition,
        status: run.status,
    }))
}

/// One run.
#[utoipa::path(get, path = "/runs/{id}", operation_id = "showRun", tag = "campaigns", params(("id" = i64, Path, description = "Run id")),
    responses((status = 200, body = Run), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn show_run(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<Run>, Problem> {
    Ok(Json(store(&registry).run(id).await?))
}

/// One answer of `POST /runs/{id}/ratings`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewRating {
    /// The questionnaire item.
    pub item_id: i64,
    /// A value on the item's scale.
    pub value: Option<i64>,
    /// Text, for a free-text item.
    pub text: Option<String>,
    /// A comment.
    #[serde(default)]
    pub comment: String,
}

/// `POST /runs/{id}/ratings`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RatingsBody {
    /// The answers.
    pub ratings: Vec<NewRating>,
}

/// Rates a flown run: all the answers are kept, or none (the first refused one is named).
#[utoipa::path(post, path = "/runs/{id}/ratings", operation_id = "rateRun", tag = "campaigns", params(("id" = i64, Path, description = "Run id")),
    request_body = RatingsBody,
    responses((status = 201, body = Vec<Rating>), (status = 400, body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"), (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn rate(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
    bytes: Bytes,
) -> Result<Response, Problem> {
    let rated: RatingsBody = body(&bytes)?;
    let campaigns = store(&registry);
    let run = campaigns.run(id).await?;
    if run.status != "flown" && run.status != "rated" {
        return Err(Problem::new(
            StatusCode::CONFLICT,
            format!(
                "run {id} is {}: a run is rated once it has been flown",
                run.status
            ),
        ));
    }
    let answers: Vec<(i64, Answer, String)> = rated
        .ratings
        .into_iter()
        .map(|r| match (r.value, r.text) {
            (Some(v), None) => Ok((r.item_id, Answer::Value(v), r.comment)),
            (None, Some(t)) => Ok((r.item_id, Answer::Text(t), r.comment)),
            _ => Err(Problem::bad_request(format!(
                "rating of item {}: give either `value` or `text`",
                r.item_id
            ))),
        })
        .collect::<Result<_, _>>()?;
    campaigns.rate_all(id, &answers).await?;
    campaigns.mark_rated_if_complete(id).await?;
    Ok(created(
        format!("/api/v1/runs/{id}/ratings"),
        campaigns.ratings(id).await?,
    ))
}

/// A run's ratings.
#[utoipa::path(get, path = "/runs/{id}/ratings", operation_id = "listRatings", tag = "campaigns", params(("id" = i64, Path, description = "Run id")),
    responses((status = 200, body = Vec<Rating>), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn ratings(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<Vec<Rating>>, Problem> {
    let campaigns = store(&registry);
    campaigns.run(id).await?;
    Ok(Json(campaigns.ratings(id).await?))
}

/// The results format.
#[derive(Debug, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct ResultsQuery {
    /// `json` (per condition and item) or `csv` (per run and item).
    pub format: Option<super::samples::SampleFormat>,
}

/// An item's ratings under one condition.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct ItemResult {
    /// Item position.
    pub item: i64,
    /// Its prompt.
    pub prompt: String,
    /// Ratings.
    pub count: usize,
    /// Median (absent without ratings).
    pub median: Option<f64>,
    /// First quartile (R type 7).
    pub q1: Option<f64>,
    /// Third quartile.
    pub q3: Option<f64>,
    /// Inter-quartile range.
    pub iqr: Option<f64>,
}

/// One condition's results.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct ConditionResult {
    /// Name.
    pub condition: String,
    /// Blind code.
    pub code: String,
    /// Runs flown.
    pub runs_flown: usize,
    /// Per item.
    pub items: Vec<ItemResult>,
    /// Mean PI1 over the flown runs' sessions.
    pub pi1_mean: Option<f64>,
    /// Mean PI2.
    pub pi2_mean: Option<f64>,
    /// Mean of the runs' task-error means (where the simulator sent task errors).
    pub task_error_mean: Option<f64>,
    /// Standard deviation of the runs' task-error means.
    pub task_error_sd: Option<f64>,
}

/// A campaign's results.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct Results {
    /// The campaign.
    pub campaign_id: i64,
    /// Per condition, in the order they were added.
    pub conditions: Vec<ConditionResult>,
}

fn report_number(report: &serde_json::Value, path: &[&str]) -> Option<f64> {
    path.iter()
        .try_fold(report, |v, key| v.get(key))
        .and_then(serde_json::Value::as_f64)
}

fn results_of(campaign_id: i64, rows: &[ResultRow]) -> Results {
    let mut conditions: Vec<(String, String)> = Vec::new();
    for r in rows {
        if !conditions.iter().any(|(name, _)| *name == r.condition) {
            conditions.push((r.condition.clone(), r.condition_code.clone()));
        }
    }
    let conditions = conditions
        .into_iter()
        .map(|(name, code)| {
            let mine: Vec<&ResultRow> = rows.iter().filter(|r| r.condition == name).collect();
            let mut items: Vec<(i64, String)> = Vec::new();
            for r in &mine {
                if !items.iter().any(|(i, _)| *i == r.item) {
                    items.push((r.item, r.prompt.clone()));
                }
            }
            let items = items
                .into_iter()
                .map(|(item, prompt)| {
                    let values: Vec<f64> = mine
                        .iter()
                        .filter(|r| r.item == item)
                        .filter_map(|r| r.value.map(|v| v as f64))
                        .collect();
                    let s = stats::summary(&values);
                    ItemResult {
                        item,
                        prompt,
                        count: values.len(),
                        median: s.map(|s| s.median),
                        q1: s.map(|s| s.q1),
                        q3: s.map(|s| s.q3),
                        iqr: s.map(|s| s.iqr()),
                    }
                })
                .collect();
            // One report per flown run (rows repeat it per item).
            let mut reports: Vec<(i64, serde_json::Value)> = Vec::new();
            for r in &mine {
                if let Some(text) = &r.fidelity_report
                    && !reports.iter().any(|(run, _)| *run == r.run_id)
                    && let Ok(v) = serde_json::from_str(text)
                {
                    reports.push((r.run_id, v));
                }
            }
            let numbers = |path: &[&str]| -> Vec<f64> {
                reports
                    .iter()
                    .filter_map(|(_, r)| report_number(r, path))
                    .collect()
            };
            let task = stats::mean_sd(&numbers(&["task_error", "mean"]));
            ConditionResult {
                condition: name,
                code,
                runs_flown: reports.len(),
                items,
                pi1_mean: stats::mean_sd(&numbers(&["pi1"])).map(|(m, _)| m),
                pi2_mean: stats::mean_sd(&numbers(&["pi2"])).map(|(m, _)| m),
                task_error_mean: task.map(|(m, _)| m),
                task_error_sd: task.map(|(_, sd)| sd),
            }
        })
        .collect();
    Results {
        campaign_id,
        conditions,
    }
}

/// A CSV field, quoted when it must be.
fn field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_owned()
    }
}

fn results_csv(rows: &[ResultRow]) -> String {
    let mut out = String::from(
        "run_id,pilot,condition,condition_code,task,repetition,planned_order,status,session_id,\
         item,prompt,scale,value,text,comment,pi1,pi2,task_error_mean,task_error_sd\n",
    );
    for r in rows {
        let report: Option<serde_json::Value> = r
            .fidelity_report
            .as_deref()
            .and_then(|t| serde_json::from_str(t).ok());
        let number = |path: &[&str]| {
            report
                .as_ref()
                .and_then(|v| report_number(v, path))
                .map(|x| x.to_string())
                .unwrap_or_default()
        };
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.run_id,
            field(&r.pilot),
            field(&r.condition),
            field(&r.condition_code),
            field(&r.task),
            r.repetition,
            r.planned_order,
            r.status,
            r.session_id.as_deref().unwrap_or(""),
            r.item,
            field(&r.prompt),
            r.scale,
            r.value.map(|v| v.to_string()).unwrap_or_default(),
            field(r.text.as_deref().unwrap_or("")),
            field(r.comment.as_deref().unwrap_or("")),
            number(&["pi1"]),
            number(&["pi2"]),
            number(&["task_error", "mean"]),
            number(&["task_error", "std_dev"]),
        );
    }
    out
}

/// The campaign's results: per condition and item, the count, median and quartiles of the
/// ratings with the sessions' PI1, PI2 and task error (JSON); or one row per run and item (CSV).
#[utoipa::path(get, path = "/campaigns/{id}/results", operation_id = "showResults", tag = "campaigns", params(("id" = i64, Path, description = "Campaign id"), ResultsQuery),
    responses((status = 200, description = "Per condition and item (`format=json`, the default) or one row per run and item (`format=csv`)",
            content((Results = "application/json"), (String = "text/csv"))),
        (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn results(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(query): ApiQuery<ResultsQuery>,
) -> Result<Response, Problem> {
    let rows = store(&registry).results(id).await?;
    Ok(match query.format.unwrap_or_default() {
        super::samples::SampleFormat::Json => Json(results_of(id, &rows)).into_response(),
        super::samples::SampleFormat::Csv => (
            [(header::CONTENT_TYPE, HeaderValue::from_static("text/csv"))],
            results_csv(&rows),
        )
            .into_response(),
    })
}

/// `PATCH /campaigns/{id}`: what to change.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CampaignChange {
    /// A new name.
    pub name: Option<String>,
    /// A new description.
    pub description: Option<String>,
}

/// Renames a campaign or changes its description.
#[utoipa::path(patch, path = "/campaigns/{id}", operation_id = "updateCampaign", tag = "campaigns", params(("id" = i64, Path, description = "Campaign id")),
    request_body = CampaignChange,
    responses((status = 200, body = Campaign), (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn update_campaign(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
    bytes: Bytes,
) -> Result<Json<Campaign>, Problem> {
    let change: CampaignChange = body(&bytes)?;
    Ok(Json(
        store(&registry)
            .update_campaign(id, change.name.as_deref(), change.description.as_deref())
            .await?,
    ))
}

/// Deletes a campaign and everything in it; refused (409) once a run has been flown.
#[utoipa::path(delete, path = "/campaigns/{id}", operation_id = "deleteCampaign", tag = "campaigns", params(("id" = i64, Path, description = "Campaign id")),
    responses((status = 204, description = "Deleted"), (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn delete_campaign(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
) -> Result<StatusCode, Problem> {
    store(&registry).delete_campaign(id).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Removes a condition before the runs are planned.
#[utoipa::path(delete, path = "/campaigns/{id}/conditions/{condition}", operation_id = "removeCondition", tag = "campaigns",
    params(("id" = i64, Path, description = "Campaign id"), ("condition" = i64, Path, description = "Condition id")),
    responses((status = 204, description = "Removed"), (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn remove_condition(
    State(registry): State<Arc<Registry>>,
    ApiPath((id, condition)): ApiPath<(i64, i64)>,
) -> Result<StatusCode, Problem> {
    store(&registry)
        .remove(id, crate::campaigns::store::Part::Condition, condition)
        .await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Removes a task before the runs are planned.
#[utoipa::path(delete, path = "/campaigns/{id}/tasks/{task}", operation_id = "removeTask", tag = "campaigns",
    params(("id" = i64, Path, description = "Campaign id"), ("task" = i64, Path, description = "Task id")),
    responses((status = 204, description = "Removed"), (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn remove_task(
    State(registry): State<Arc<Registry>>,
    ApiPath((id, task)): ApiPath<(i64, i64)>,
) -> Result<StatusCode, Problem> {
    store(&registry)
        .remove(id, crate::campaigns::store::Part::Task, task)
        .await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Takes a pilot out of the campaign before the runs are planned.
#[utoipa::path(delete, path = "/campaigns/{id}/pilots/{pilot}", operation_id = "removePilot", tag = "campaigns",
    params(("id" = i64, Path, description = "Campaign id"), ("pilot" = i64, Path, description = "Pilot id")),
    responses((status = 204, description = "Removed"), (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn remove_pilot(
    State(registry): State<Arc<Registry>>,
    ApiPath((id, pilot)): ApiPath<(i64, i64)>,
) -> Result<StatusCode, Problem> {
    store(&registry)
        .remove(id, crate::campaigns::store::Part::Pilot, pilot)
        .await?;
    Ok(StatusCode::NO_CONTENT)
}

/// `PATCH /pilots/{id}`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PilotChange {
    /// New experience notes.
    pub experience: String,
}

/// Changes a pilot's experience notes.
#[utoipa::path(patch, path = "/pilots/{id}", operation_id = "updatePilot", tag = "campaigns", params(("id" = i64, Path, description = "Pilot id")),
    request_body = PilotChange,
    responses((status = 200, body = Pilot), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn update_pilot(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
    bytes: Bytes,
) -> Result<Json<Pilot>, Problem> {
    let change: PilotChange = body(&bytes)?;
    Ok(Json(
        store(&registry)
            .update_pilot(id, &change.experience)
            .await?,
    ))
}

/// One item of `POST /questionnaires`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewItem {
    /// The question.
    pub prompt: String,
    /// A scale: `nine-step`, `cooper-harper`, `misc`, `free-text`, `five-step`, `difficulty`,
    /// `frequency`.
    pub scale: String,
}

/// `POST /questionnaires`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewQuestionnaire {
    /// Unique name.
    pub name: String,
    /// Where it comes from.
    #[serde(default)]
    pub description: String,
    /// Its items, in order.
    pub items: Vec<NewItem>,
}

/// Creates a questionnaire of items on the known scales.
#[utoipa::path(post, path = "/questionnaires", operation_id = "createQuestionnaire", tag = "campaigns", request_body = NewQuestionnaire,
    responses((status = 201, body = Questionnaire), (status = 400, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn create_questionnaire(
    State(registry): State<Arc<Registry>>,
    bytes: Bytes,
) -> Result<Response, Problem> {
    let new: NewQuestionnaire = body(&bytes)?;
    let items: Vec<(String, String)> = new.items.into_iter().map(|i| (i.prompt, i.scale)).collect();
    let campaigns = store(&registry);
    let id = campaigns
        .create_questionnaire(&new.name, &new.description, &items)
        .await?;
    Ok(created(
        "/api/v1/questionnaires".into(),
        campaigns.questionnaire(id).await?,
    ))
}

/// Deletes a pilot who is in no campaign.
#[utoipa::path(delete, path = "/pilots/{id}", operation_id = "deletePilot", tag = "campaigns", params(("id" = i64, Path, description = "Pilot id")),
    responses((status = 204, description = "Deleted"), (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn delete_pilot(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
) -> Result<StatusCode, Problem> {
    store(&registry).delete_pilot(id).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// One questionnaire with its items and scales.
#[utoipa::path(get, path = "/questionnaires/{id}", operation_id = "showQuestionnaire", tag = "campaigns", params(("id" = i64, Path, description = "Questionnaire id")),
    responses((status = 200, body = Questionnaire), (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn show_questionnaire(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<Questionnaire>, Problem> {
    Ok(Json(store(&registry).questionnaire(id).await?))
}

/// Deletes a questionnaire of one's own that no campaign uses.
#[utoipa::path(delete, path = "/questionnaires/{id}", operation_id = "deleteQuestionnaire", tag = "campaigns", params(("id" = i64, Path, description = "Questionnaire id")),
    responses((status = 204, description = "Deleted"), (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json")))]
pub async fn delete_questionnaire(
    State(registry): State<Arc<Registry>>,
    ApiPath(id): ApiPath<i64>,
) -> Result<StatusCode, Problem> {
    store(&registry).delete_questionnaire(id).await?;
    Ok(StatusCode::NO_CONTENT)
}
