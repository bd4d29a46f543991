//! Campaign storage: campaigns, conditions, pilots, tasks, planned runs and ratings in the
//! session database (migration `0002_campaigns.sql`).
//!
//! The schema refuses impossible data by itself (foreign keys, composite keys that keep a run's
//! pilot, condition and task in its campaign, checks, and triggers that keep a rating on its
//! item's scale and its campaign's questionnaire); this layer checks first where it can say more
//! — which value, which bound — and turns what the database refuses into a [`CampaignError`]
//! that names it.

use sqlx::Row as _;
use sqlx::sqlite::SqlitePool;

use super::plan;
use crate::storage::{Labels, Store, now_rfc3339};

/// A campaign failure a user can act on.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// Something named does not exist.
    #[error("no {what} {id}")]
    NotFound {
        /// `campaign`, `pilot`, ...
        what: &'static str,
        /// Its id.
        id: i64,
    },
    /// It exists already (a unique name, a second rating of an item).
    #[error("{0}")]
    Conflict(String),
    /// The data is impossible: a value off its scale, a pilot not in the campaign, ...
    #[error("{0}")]
    Invalid(String),
    /// The database failed.
    #[error("campaign storage: {0}")]
    Database(#[from] sqlx::Error),
}

fn refused(
    e: sqlx::Error,
    conflict: impl FnOnce() -> String,
    invalid: impl FnOnce() -> String,
) -> CampaignError {
    match e.as_database_error() {
        Some(db) if db.is_unique_violation() => CampaignError::Conflict(conflict()),
        Some(db) if db.is_foreign_key_violation() || db.is_check_violation() => {
            CampaignError::Invalid(invalid())
        }
        // A trigger's RAISE(ABORT, '...'): its text says what is wrong.
        Some(db) if db.message().starts_with("rating: ") => {
            CampaignError::Invalid(db.message().to_owned())
        }
        _ => CampaignError::Database(e),
    }
}

/// A condition: what is compared.
#[derive(Debug, Clone, PartialEq)]
pub enum ConditionKind {
    /// A washout (TOML) on the platform.
    Motion {
        /// The washout, TOML.
        cueing_toml: String,
    },
    /// The platform held at neutral.
    FixedBase,
}

/// A condition of a campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct Condition {
    /// Id.
    pub id: i64,
    /// Campaign.
    pub campaign_id: i64,
    /// Name (the experimenter's).
    pub name: String,
    /// What the pilot sees instead of the name.
    pub code: String,
    /// Motion or fixed base.
    pub kind: ConditionKind,
    /// The platform, TOML.
    pub platform_toml: String,
}

/// A run of a campaign.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct Run {
    /// Id.
    pub id: i64,
    /// Campaign.
    pub campaign_id: i64,
    /// Pilot.
    pub pilot_id: i64,
    /// Condition.
    pub condition_id: i64,
    /// Task.
    pub task_id: i64,
    /// Repetition, from 0.
    pub repetition: i64,
    /// Place in the pilot's queue, from 0.
    pub planned_order: i64,
    /// `planned`, `flying`, `flown`, `rated` or `aborted`.
    pub status: String,
    /// The session that flew it.
    pub session_id: Option<String>,
}

/// An answer to a questionnaire item.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Answer {
    /// A number on a numeric scale.
    Value(i64),
    /// Text, for a free-text item.
    Text(String),
}

/// A rating scale.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Scale {
    /// Name, e.g. `nine-step`.
    pub name: String,
    /// Inclusive range; `None` for free text.
    pub range: Option<(i64, i64)>,
}

/// A table whose rows are looked up by id before they are referred to.
#[derive(Debug, Clone, Copy)]
enum Table {
    Campaign,
    Pilot,
    Run,
    Questionnaire,
}

impl Table {
    fn select(self) -> &'static str {
        match self {
            Table::Campaign => "SELECT 1 FROM campaigns WHERE id = ?",
            Table::Pilot => "SELECT 1 FROM pilots WHERE id = ?",
            Table::Run => "SELECT 1 FROM runs WHERE id = ?",
            Table::Questionnaire => "SELECT 1 FROM questionnaires WHERE id = ?",
        }
    }

    fn what(self) -> &'static str {
        match self {
            Table::Campaign => "campaign",
            Table::Pilot => "pilot",
            Table::Run => "run",
            Table::Questionnaire => "questionnaire",
        }
    }
}

/// A campaign.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct Campaign {
    /// Id.
    pub id: i64,
    /// Unique name.
    pub name: String,
    /// What it compares.
    pub description: String,
    /// The questionnaire its runs are rated on.
    pub questionnaire_id: Option<i64>,
    /// RFC 3339, UTC.
    pub created_at: String,
}

/// A pilot.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct Pilot {
    /// Id.
    pub id: i64,
    /// Code or pseudonym.
    pub code: String,
    /// Experience notes.
    pub experience: String,
}

/// A task.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct Task {
    /// Id.
    pub id: i64,
    /// Name, e.g. a maneuver.
    pub name: String,
    /// Description.
    pub description: String,
}

/// A questionnaire item with its scale.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct Item {
    /// Id.
    pub id: i64,
    /// Position on the questionnaire, from 1.
    pub position: i64,
    /// The question.
    pub prompt: String,
    /// The scale's name.
    pub scale: String,
    /// Lowest value; absent for free text.
    pub min_value: Option<i64>,
    /// Highest value.
    pub max_value: Option<i64>,
    /// Names of the values from `min_value` up (may be empty).
    pub labels: Vec<String>,
}

/// A questionnaire.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct Questionnaire {
    /// Id.
    pub id: i64,
    /// Unique name.
    pub name: String,
    /// Where it comes from.
    pub description: String,
    /// Shipped with the service.
    pub template: bool,
    /// Its items, in order.
    pub items: Vec<Item>,
}

/// A rating as stored.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct Rating {
    /// The item.
    pub item_id: i64,
    /// A value on the item's scale.
    pub value: Option<i64>,
    /// Free text.
    pub text: Option<String>,
    /// The pilot's comment.
    pub comment: String,
    /// RFC 3339, UTC.
    pub rated_at: String,
}

/// One run × item of a campaign's results, with the run's session's objective metrics.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResultRow {
    /// Run.
    pub run_id: i64,
    /// Pilot code.
    pub pilot: String,
    /// Condition name.
    pub condition: String,
    /// Condition's blind code.
    pub condition_code: String,
    /// Task name.
    pub task: String,
    /// Repetition.
    pub repetition: i64,
    /// Planned order.
    pub planned_order: i64,
    /// Run status.
    pub status: String,
    /// The session that flew it.
    pub session_id: Option<String>,
    /// Item position.
    pub item: i64,
    /// Item prompt.
    pub prompt: String,
    /// Scale name.
    pub scale: String,
    /// The value given, if rated.
    pub value: Option<i64>,
    /// The text given, if rated.
    pub text: Option<String>,
    /// The comment.
    pub comment: Option<String>,
    /// The session's fidelity report (JSON), if flown.
    pub fidelity_report: Option<String>,
}

/// What a session flying a run is opened with.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSetup {
    /// The condition's washout, TOML (the `fixed-base` preset for the fixed base).
    pub cueing_toml: String,
    /// The condition's platform, TOML.
    pub platform_toml: String,
    /// Pilot code, campaign name, the condition's blind code, task name.
    pub labels: Labels,
}

/// What of a campaign's make-up can be removed before its runs are planned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// A condition.
    Condition,
    /// A task.
    Task,
    /// A pilot's enrolment.
    Pilot,
}

impl Part {
    fn delete(self) -> &'static str {
        match self {
            Part::Condition => "DELETE FROM conditions WHERE campaign_id = ? AND id = ?",
            Part::Task => "DELETE FROM tasks WHERE campaign_id = ? AND id = ?",
            Part::Pilot => "DELETE FROM campaign_pilots WHERE campaign_id = ? AND pilot_id = ?",
        }
    }

    fn what(self) -> &'static str {
        match self {
            Part::Condition => "condition",
            Part::Task => "task",
            Part::Pilot => "pilot",
        }
    }
}

/// Campaign tables over the session database.
#[derive(Debug, Clone)]
pub struct CampaignStore {
    pool: SqlitePool,
}

/// Ends the flight of `run` in `session` (see [`CampaignStore::end_run`]); also used at start-up
/// for the sessions a crash left open.
pub(crate) async fn end_run(
    pool: &SqlitePool,
    run: i64,
    session: &str,
    flown: bool,
) -> Result<(), sqlx::Error> {
    sqlx::query(
        "UPDATE runs SET status = CASE WHEN ? THEN 'flown' ELSE 'planned' END, \
         session_id = CASE WHEN ? THEN session_id ELSE NULL END \
         WHERE id = ? AND session_id = ? AND status = 'flying'",
    )
    .bind(flown)
    .bind(flown)
    .bind(run)
    .bind(session)
    .execute(pool)
    .await?;
    if !flown {
        sqlx::query("UPDATE sessions SET run_id = NULL WHERE id = ?")
            .bind(session)
            .execute(pool)
            .await?;
    }
    Ok(())
}

/// The value or text to store for `answer` on `scale`, or why it does not fit.
fn checked<'a>(
    item: i64,
    answer: &'a Answer,
    scale: &Scale,
) -> Result<(Option<i64>, Option<&'a str>), CampaignError> {
    match (answer, scale.range) {
        (Answer::Value(v), Some((min, max))) if (min..=max).contains(v) => Ok((Some(*v), None)),
        (Answer::Value(v), Some((min, max))) => Err(CampaignError::Invalid(format!(
            "rating of item {item}: value = {v} is outside the {} scale [{min}, {max}]",
            scale.name
        ))),
        (Answer::Value(v), None) => Err(CampaignError::Invalid(format!(
            "rating of item {item}: value = {v}, but the item takes free text"
        ))),
        (Answer::Text(_), Some((min, max))) => Err(CampaignError::Invalid(format!(
            "rating of item {item}: text, but the item takes a value on the {} scale [{min}, {max}]",
            scale.name
        ))),
        (Answer::Text(t), None) => Ok((None, Some(t.as_str()))),
    }
}

fn campaign_of(r: &sqlx::sqlite::SqliteRow) -> Campaign {
    Campaign {
        id: r.get("id"),
        name: r.get("name"),
        description: r.get("description"),
        questionnaire_id: r.get("questionnaire_id"),
        created_at: r.get("created_at"),
    }
}

fn run_of(r: &sqlx::sqlite::SqliteRow) -> Run {
    Run {
        id: r.get("id"),
        campaign_id: r.get("campaign_id"),
        pilot_id: r.get("pilot_id"),
        condition_id: r.get("condition_id"),
        task_id: r.get("task_id"),
        repetition: r.get("repetition"),
        planned_order: r.get("planned_order"),
        status: r.get("status"),
        session_id: r.get("session_id"),
    }
}

impl CampaignStore {
    /// The campaign tables of `store`'s database.
    pub fn new(store: &Store) -> Self {
        Self {
            pool: store.pool().clone(),
        }
    }

    async fn exists(&self, table: Table, id: i64) -> Result<(), CampaignError> {
        let found = sqlx::query(table.select())
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        found.map(|_| ()).ok_or(CampaignError::NotFound {
            what: table.what(),
            id,
        })
    }

    /// Creates a campaign rated on `questionnaire` (a template or one of the experimenter's, which
    /// the campaign refers to). Returns its id.
    pub async fn create_campaign(
        &self,
        name: &str,
        description: &str,
        questionnaire: Option<i64>,
    ) -> Result<i64, CampaignError> {
        if let Some(q) = questionnaire {
            self.exists(Table::Questionnaire, q).await?;
        }
        let row = sqlx::query(
            "INSERT INTO campaigns (name, description, questionnaire_id, created_at) VALUES (?, ?, ?, ?) RETURNING id",
        )
        .bind(name)
        .bind(description)
        .bind(questionnaire)
        .bind(now_rfc3339())
        .fetch_one(&self.pool)
        .await
        .map_err(|e| {
            refused(
                e,
                || format!("a campaign named `{name}` exists already"),
                || format!("campaign name `{name}` must be 1 to 200 characters"),
            )
        })?;
        Ok(row.get("id"))
    }

    /// Adds a condition; its configurations must parse. Returns its id.
    pub async fn add_condition(
        &self,
        campaign: i64,
        name: &str,
        code: &str,
        kind: &ConditionKind,
        platform_toml: &str,
    ) -> Result<i64, CampaignError> {
        self.not_planned(campaign, "adding a condition").await?;
        motion_cueing::PlatformConfig::from_toml(platform_toml)
            .map_err(|e| CampaignError::Invalid(format!("condition `{name}`: platform: {e}")))?;
        let (kind_name, cueing) = match kind {
            ConditionKind::Motion { cueing_toml } => {
                motion_cueing::CueingConfig::from_toml(cueing_toml).map_err(|e| {
                    CampaignError::Invalid(format!("condition `{name}`: cueing: {e}"))
                })?;
                ("motion", Some(cueing_toml.as_str()))
            }
            ConditionKind::FixedBase => ("fixed-base", None),
        };
        let row = sqlx::query(
            "INSERT INTO conditions (campaign_id, name, code, kind, cueing_config, platform_config) \
             VALUES (?, ?, ?, ?, ?, ?) RETURNING id",
        )
        .bind(campaign)
        .bind(name)
        .bind(code)
        .bind(kind_name)
        .bind(cueing)
        .bind(platform_toml)
        .fetch_one(&self.pool)
        .await
        .map_err(|e| {
            refused(
                e,
                || format!("campaign {campaign} has a condition named `{name}` or coded `{code}` already"),
                || format!("condition name `{name}` must be 1 to 200 characters and code `{code}` 1 to 20"),
            )
        })?;
        Ok(row.get("id"))
    }

    /// A condition.
    pub async fn condition(&self, id: i64) -> Result<Condition, CampaignError> {
        let r = sqlx::query("SELECT * FROM conditions WHERE id = ?")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or(CampaignError::NotFound {
                what: "condition",
                id,
            })?;
        let cueing: Option<String> = r.get("cueing_config");
        Ok(Condition {
            id,
            campaign_id: r.get("campaign_id"),
            name: r.get("name"),
            code: r.get("code"),
            kind: match cueing {
                Some(cueing_toml) => ConditionKind::Motion { cueing_toml },
                None => ConditionKind::FixedBase,
            },
            platform_toml: r.get("platform_config"),
        })
    }

    /// Adds a pilot (a code or pseudonym, never a name). Returns their id.
    pub async fn add_pilot(&self, code: &str, experience: &str) -> Result<i64, CampaignError> {
        let row = sqlx::query("INSERT INTO pilots (code, experience) VALUES (?, ?) RETURNING id")
            .bind(code)
            .bind(experience)
            .fetch_one(&self.pool)
            .await
            .map_err(|e| {
                refused(
                    e,
                    || format!("a pilot coded `{code}` exists already"),
                    || format!("pilot code `{code}` must be 1 to 100 characters"),
                )
            })?;
        Ok(row.get("id"))
    }

    /// Enrolls a pilot in a campaign.
    pub async fn enroll(&self, campaign: i64, pilot: i64) -> Result<(), CampaignError> {
        self.not_planned(campaign, "adding a pilot").await?;
        self.exists(Table::Pilot, pilot).await?;
        sqlx::query("INSERT INTO campaign_pilots (campaign_id, pilot_id) VALUES (?, ?)")
            .bind(campaign)
            .bind(pilot)
            .execute(&self.pool)
            .await
            .map_err(|e| {
                refused(
                    e,
                    || format!("pilot {pilot} is in campaign {campaign} already"),
                    || format!("pilot {pilot} cannot join campaign {campaign}"),
                )
            })?;
        Ok(())
    }

    /// Adds a task. Returns its id.
    pub async fn add_task(
        &self,
        campaign: i64,
        name: &str,
        description: &str,
    ) -> Result<i64, CampaignError> {
        self.not_planned(campaign, "adding a task").await?;
        let row = sqlx::query(
            "INSERT INTO tasks (campaign_id, name, description) VALUES (?, ?, ?) RETURNING id",
        )
        .bind(campaign)
        .bind(name)
        .bind(description)
        .fetch_one(&self.pool)
        .await
        .map_err(|e| {
            refused(
                e,
                || format!("campaign {campaign} has a task named `{name}` already"),
                || format!("task name `{name}` must be 1 to 200 characters"),
            )
        })?;
        Ok(row.get("id"))
    }

    async fn ids(&self, sql: &'static str, campaign: i64) -> Result<Vec<i64>, CampaignError> {
        let rows = sqlx::query(sql)
            .bind(campaign)
            .fetch_all(&self.pool)
            .await?;
        Ok(rows.iter().map(|r| r.get::<i64, _>(0)).collect())
    }

    /// Plans the campaign's runs: every enrolled pilot flies every condition of every task
    /// `repetitions` times in a counterbalanced order ([`plan::plan`]; pilots, conditions and
    /// tasks in the order they were added). Refused once runs exist. Returns the runs.
    pub async fn plan_runs(
        &self,
        campaign: i64,
        repetitions: u32,
    ) -> Result<Vec<Run>, CampaignError> {
        self.exists(Table::Campaign, campaign).await?;
        if !(1..=100).contains(&repetitions) {
            return Err(CampaignError::Invalid(format!(
                "repetitions = {repetitions} is out of range [1, 100]"
            )));
        }
        let pilots = self
            .ids(
                "SELECT pilot_id FROM campaign_pilots WHERE campaign_id = ? ORDER BY pilot_id",
                campaign,
            )
            .await?;
        let conditions = self
            .ids(
                "SELECT id FROM conditions WHERE campaign_id = ? ORDER BY id",
                campaign,
            )
            .await?;
        let tasks = self
            .ids(
                "SELECT id FROM tasks WHERE campaign_id = ? ORDER BY id",
                campaign,
            )
            .await?;
        for (what, list) in [
            ("pilots", &pilots),
            ("conditions", &conditions),
            ("tasks", &tasks),
        ] {
            if list.is_empty() {
                return Err(CampaignError::Invalid(format!(
                    "campaign {campaign} has no {what}: add them before planning its runs"
                )));
            }
        }
        let mut tx = self.pool.begin().await?;
        let planned: Option<i64> = sqlx::query("SELECT COUNT(*) FROM runs WHERE campaign_id = ?")
            .bind(campaign)
            .fetch_one(&mut *tx)
            .await?
            .get::<Option<i64>, _>(0);
        if planned.unwrap_or(0) > 0 {
            return Err(CampaignError::Conflict(format!(
                "campaign {campaign} has its runs planned already"
            )));
        }
        for run in plan::plan(
            pilots.len(),
            conditions.len(),
            tasks.len(),
            repetitions as usize,
        ) {
            sqlx::query(
                "INSERT INTO runs (campaign_id, pilot_id, condition_id, task_id, repetition, planned_order) \
                 VALUES (?, ?, ?, ?, ?, ?)",
            )
            .bind(campaign)
            .bind(pilots[run.pilot])
            .bind(conditions[run.condition])
            .bind(tasks[run.task])
            .bind(run.repetition as i64)
            .bind(run.order as i64)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        self.runs(campaign, None).await
    }

    /// The campaign's runs (one pilot's, if given), in each pilot's planned order.
    pub async fn runs(&self, campaign: i64, pilot: Option<i64>) -> Result<Vec<Run>, CampaignError> {
        let rows = sqlx::query(
            "SELECT * FROM runs WHERE campaign_id = ? AND (? IS NULL OR pilot_id = ?) \
             ORDER BY pilot_id, planned_order",
        )
        .bind(campaign)
        .bind(pilot)
        .bind(pilot)
        .fetch_all(&self.pool)
        .await?;
        Ok(rows.iter().map(run_of).collect())
    }

    /// The pilot's next run: one being flown or flown but not yet rated first (a rating page
    /// reloaded mid-run finds it again), else the next planned one.
    pub async fn next_run(&self, campaign: i64, pilot: i64) -> Result<Option<Run>, CampaignError> {
        let row = sqlx::query(
            "SELECT * FROM runs WHERE campaign_id = ? AND pilot_id = ? \
             AND status IN ('flying', 'flown', 'planned') \
             ORDER BY CASE WHEN status = 'planned' THEN 1 ELSE 0 END, planned_order LIMIT 1",
        )
        .bind(campaign)
        .bind(pilot)
        .fetch_optional(&self.pool)
        .await?;
        Ok(row.as_ref().map(run_of))
    }

    /// What a session flying `run` is opened with; refused unless the run is still planned.
    pub async fn run_setup(&self, run: i64) -> Result<RunSetup, CampaignError> {
        let r = sqlx::query(
            "SELECT r.status, c.cueing_config, c.platform_config, c.code, p.code AS pilot, \
             k.name AS campaign, t.name AS task FROM runs r \
             JOIN conditions c ON c.id = r.condition_id JOIN pilots p ON p.id = r.pilot_id \
             JOIN campaigns k ON k.id = r.campaign_id JOIN tasks t ON t.id = r.task_id WHERE r.id = ?",
        )
        .bind(run)
        .fetch_optional(&self.pool)
        .await?
        .ok_or(CampaignError::NotFound { what: "run", id: run })?;
        let status: String = r.get("status");
        if status != "planned" {
            return Err(CampaignError::Conflict(format!(
                "run {run} is {status}: only a planned run is flown"
            )));
        }
        let cueing: Option<String> = r.get("cueing_config");
        let cueing_toml = match cueing {
            Some(toml) => toml,
            None => motion_cueing::presets::find(
                motion_cueing::presets::PresetKind::Cueing,
                "fixed-base",
            )
            .map(|p| p.toml.to_owned())
            .ok_or_else(|| CampaignError::Invalid("the fixed-base preset is missing".into()))?,
        };
        Ok(RunSetup {
            cueing_toml,
            platform_toml: r.get("platform_config"),
            labels: Labels {
                pilot: r.get("pilot"),
                campaign: r.get("campaign"),
                condition: r.get("code"),
                task: r.get("task"),
                notes: format!("run {run}"),
            },
        })
    }

    /// Marks a planned run as being flown in `session`; refused if it is not planned any more (a
    /// second simulator took it first).
    pub async fn start_run(&self, run: i64, session: &str) -> Result<(), CampaignError> {
        let done = sqlx::query(
            "UPDATE runs SET status = 'flying', session_id = ? WHERE id = ? AND status = 'planned'",
        )
        .bind(session)
        .bind(run)
        .execute(&self.pool)
        .await?;
        if done.rows_affected() == 0 {
            return Err(CampaignError::Conflict(format!(
                "run {run} is not planned any more: another session took it"
            )));
        }
        Ok(())
    }

    /// A run's session has ended: the run is `flown` if the session took states, `planned` again
    /// (to fly later) if it took none — and then the session no longer counts as its flight.
    pub async fn end_run(&self, run: i64, session: &str, flown: bool) -> Result<(), CampaignError> {
        end_run(&self.pool, run, session, flown).await?;
        Ok(())
    }

    /// The scale of a questionnaire item.
    pub async fn scale_of(&self, item: i64) -> Result<Scale, CampaignError> {
        let r = sqlx::query(
            "SELECT s.name, s.min_value, s.max_value FROM questionnaire_items i \
             JOIN scales s ON s.name = i.scale WHERE i.id = ?",
        )
        .bind(item)
        .fetch_optional(&self.pool)
        .await?
        .ok_or(CampaignError::NotFound {
            what: "questionnaire item",
            id: item,
        })?;
        let min: Option<i64> = r.get("min_value");
        let max: Option<i64> = r.get("max_value");
        Ok(Scale {
            name: r.get("name"),
            range: min.zip(max),
        })
    }

    /// Rates one item for one run.
    pub async fn rate(
        &self,
        run: i64,
        item: i64,
        answer: &Answer,
        comment: &str,
    ) -> Result<(), CampaignError> {
        self.rate_all(run, &[(item, answer.clone(), comment.to_owned())])
            .await
    }

    /// Renames a campaign or changes its description.
    pub async fn update_campaign(
        &self,
        id: i64,
        name: Option<&str>,
        description: Option<&str>,
    ) -> Result<Campaign, CampaignError> {
        self.exists(Table::Campaign, id).await?;
        sqlx::query(
            "UPDATE campaigns SET name = COALESCE(?, name), description = COALESCE(?, description) WHERE id = ?",
        )
        .bind(name)
        .bind(description)
        .bind(id)
        .execute(&self.pool)
        .await
        .map_err(|e| {
            refused(
                e,
                || format!("a campaign named `{}` exists already", name.unwrap_or("")),
                || format!("campaign name `{}` must be 1 to 200 characters", name.unwrap_or("")),
            )
        })?;
        self.campaign(id).await
    }

    /// Deletes a campaign with its conditions, tasks, enrolments, runs and ratings; refused once
    /// a run has been flown (its session keeps it).
    pub async fn delete_campaign(&self, id: i64) -> Result<(), CampaignError> {
        self.exists(Table::Campaign, id).await?;
        sqlx::query("DELETE FROM campaigns WHERE id = ?")
            .bind(id)
            .execute(&self.pool)
            .await
            .map_err(|e| match e.as_database_error() {
                // Sessions refer to its runs: a state of the data, not a bad request.
                Some(db) if db.is_foreign_key_violation() => CampaignError::Conflict(format!(
                    "campaign {id} has runs flown in sessions: it is kept with them"
                )),
                _ => CampaignError::Database(e),
            })?;
        Ok(())
    }

    /// Refuses a change to what the plan was made of once runs are planned.
    async fn not_planned(&self, campaign: i64, change: &str) -> Result<(), CampaignError> {
        self.exists(Table::Campaign, campaign).await?;
        let planned: i64 = sqlx::query("SELECT COUNT(*) FROM runs WHERE campaign_id = ?")
            .bind(campaign)
            .fetch_one(&self.pool)
            .await?
            .get(0);
        if planned > 0 {
            return Err(CampaignError::Conflict(format!(
                "campaign {campaign} has its runs planned: {change} would change the plan"
            )));
        }
        Ok(())
    }

    /// Removes a condition, a task or a pilot's enrolment before the runs are planned.
    pub async fn remove(&self, campaign: i64, part: Part, id: i64) -> Result<(), CampaignError> {
        self.not_planned(campaign, &format!("removing {} {id}", part.what()))
            .await?;
        let done = sqlx::query(part.delete())
            .bind(campaign)
            .bind(id)
            .execute(&self.pool)
            .await?;
        if done.rows_affected() == 0 {
            return Err(CampaignError::NotFound {
                what: part.what(),
                id,
            });
        }
        Ok(())
    }

    /// Deletes a pilot who is in no campaign.
    pub async fn delete_pilot(&self, id: i64) -> Result<(), CampaignError> {
        self.exists(Table::Pilot, id).await?;
        sqlx::query("DELETE FROM pilots WHERE id = ?")
            .bind(id)
            .execute(&self.pool)
            .await
            .map_err(|e| match e.as_database_error() {
                Some(db) if db.is_foreign_key_violation() => CampaignError::Conflict(format!(
                    "pilot {id} is in a campaign: take them out of it first"
                )),
                _ => CampaignError::Database(e),
            })?;
        Ok(())
    }

    /// Deletes a questionnaire of one's own that no campaign uses (templates stay).
    pub async fn delete_questionnaire(&self, id: i64) -> Result<(), CampaignError> {
        if self.questionnaire(id).await?.template {
            return Err(CampaignError::Conflict(format!(
                "questionnaire {id} is a template shipped with the service: it stays"
            )));
        }
        sqlx::query("DELETE FROM questionnaires WHERE id = ?")
            .bind(id)
            .execute(&self.pool)
            .await
            .map_err(|e| match e.as_database_error() {
                Some(db) if db.is_foreign_key_violation() => CampaignError::Conflict(format!(
                    "questionnaire {id} is used by a campaign: it stays with it"
                )),
                _ => CampaignError::Database(e),
            })?;
        Ok(())
    }

    /// Changes a pilot's experience notes.
    pub async fn update_pilot(&self, id: i64, experience: &str) -> Result<Pilot, CampaignError> {
        self.exists(Table::Pilot, id).await?;
        sqlx::query("UPDATE pilots SET experience = ? WHERE id = ?")
            .bind(experience)
            .bind(id)
            .execute(&self.pool)
            .await?;
        self.pilots(None)
            .await?
            .into_iter()
            .find(|p| p.id == id)
            .ok_or(CampaignError::NotFound { what: "pilot", id })
    }

    /// Creates a questionnaire of `items` (prompt, scale name), in order. Returns its id.
    pub async fn create_questionnaire(
        &self,
        name: &str,
        description: &str,
        items: &[(String, String)],
    ) -> Result<i64, CampaignError> {
        if items.is_empty() {
            return Err(CampaignError::Invalid(format!(
                "questionnaire `{name}` has no items"
            )));
        }
        let scales: Vec<String> = sqlx::query("SELECT name FROM scales ORDER BY name")
            .fetch_all(&self.pool)
            .await?
            .iter()
            .map(|r| r.get::<String, _>(0))
            .collect();
        for (i, (_, scale)) in items.iter().enumerate() {
            if !scales.contains(scale) {
                return Err(CampaignError::Invalid(format!(
                    "item {}: scale `{scale}` is not one of {}",
                    i + 1,
                    scales.join(", ")
                )));
            }
        }
        let mut tx = self.pool.begin().await?;
        let id: i64 = sqlx::query(
            "INSERT INTO questionnaires (name, description) VALUES (?, ?) RETURNING id",
        )
        .bind(name)
        .bind(description)
        .fetch_one(&mut *tx)
        .await
        .map_err(|e| {
            refused(
                e,
                || format!("a questionnaire named `{name}` exists already"),
                || format!("questionnaire name `{name}` must be 1 to 200 characters"),
            )
        })?
        .get(0);
        for (i, (prompt, scale)) in items.iter().enumerate() {
            sqlx::query(
                "INSERT INTO questionnaire_items (questionnaire_id, position, prompt, scale) VALUES (?, ?, ?, ?)",
            )
            .bind(id)
            .bind(i as i64 + 1)
            .bind(prompt)
            .bind(scale)
            .execute(&mut *tx)
            .await
            .map_err(|e| {
                refused(
                    e,
                    || format!("item {} is given twice", i + 1),
                    || format!("item {}: the prompt must not be empty", i + 1),
                )
            })?;
        }
        tx.commit().await?;
        Ok(id)
    }

    /// A campaign.
    pub async fn campaign(&self, id: i64) -> Result<Campaign, CampaignError> {
        let r = sqlx::query("SELECT * FROM campaigns WHERE id = ?")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or(CampaignError::NotFound {
                what: "campaign",
                id,
            })?;
        Ok(campaign_of(&r))
    }

    /// At most `limit` campaigns after id `after`, oldest first; and whether more follow.
    pub async fn campaigns(
        &self,
        limit: u32,
        after: i64,
    ) -> Result<(Vec<Campaign>, bool), CampaignError> {
        let rows = sqlx::query("SELECT * FROM campaigns WHERE id > ? ORDER BY id LIMIT ?")
            .bind(after)
            .bind(i64::from(limit) + 1)
            .fetch_all(&self.pool)
            .await?;
        let more = rows.len() > limit as usize;
        Ok((
            rows.iter().take(limit as usize).map(campaign_of).collect(),
            more,
        ))
    }

    /// The campaign's conditions, in the order they were added.
    pub async fn conditions(&self, campaign: i64) -> Result<Vec<Condition>, CampaignError> {
        let ids = self
            .ids(
                "SELECT id FROM conditions WHERE campaign_id = ? ORDER BY id",
                campaign,
            )
            .await?;
        let mut out = Vec::with_capacity(ids.len());
        for id in ids {
            out.push(self.condition(id).await?);
        }
        Ok(out)
    }

    /// Every pilot, or a campaign's.
    pub async fn pilots(&self, campaign: Option<i64>) -> Result<Vec<Pilot>, CampaignError> {
        let rows = sqlx::query(
            "SELECT p.* FROM pilots p WHERE ? IS NULL OR p.id IN \
             (SELECT pilot_id FROM campaign_pilots WHERE campaign_id = ?) ORDER BY p.id",
        )
        .bind(campaign)
        .bind(campaign)
        .fetch_all(&self.pool)
        .await?;
        Ok(rows
            .iter()
            .map(|r| Pilot {
                id: r.get("id"),
                code: r.get("code"),
                experience: r.get("experience"),
            })
            .collect())
    }

    /// The campaign's tasks.
    pub async fn tasks(&self, campaign: i64) -> Result<Vec<Task>, CampaignError> {
        let rows = sqlx::query("SELECT * FROM tasks WHERE campaign_id = ? ORDER BY id")
            .bind(campaign)
            .fetch_all(&self.pool)
            .await?;
        Ok(rows
            .iter()
            .map(|r| Task {
                id: r.get("id"),
                name: r.get("name"),
                description: r.get("description"),
            })
            .collect())
    }

    /// A questionnaire with its items.
    pub async fn questionnaire(&self, id: i64) -> Result<Questionnaire, CampaignError> {
        let q = sqlx::query("SELECT * FROM questionnaires WHERE id = ?")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or(CampaignError::NotFound {
                what: "questionnaire",
                id,
            })?;
        let items = sqlx::query(
            "SELECT i.id, i.position, i.prompt, i.scale, s.min_value, s.max_value, s.labels \
             FROM questionnaire_items i JOIN scales s ON s.name = i.scale \
             WHERE i.questionnaire_id = ? ORDER BY i.position",
        )
        .bind(id)
        .fetch_all(&self.pool)
        .await?;
        Ok(Questionnaire {
            id,
            name: q.get("name"),
            description: q.get("description"),
            template: q.get::<i64, _>("template") == 1,
            items: items
                .iter()
                .map(|r| Item {
                    id: r.get("id"),
                    position: r.get("position"),
                    prompt: r.get("prompt"),
                    scale: r.get("scale"),
                    min_value: r.get("min_value"),
                    max_value: r.get("max_value"),
                    labels: serde_json::from_str(&r.get::<String, _>("labels")).unwrap_or_default(),
                })
                .collect(),
        })
    }

    /// Every questionnaire, templates first.
    pub async fn questionnaires(&self) -> Result<Vec<Questionnaire>, CampaignError> {
        let ids: Vec<i64> = sqlx::query("SELECT id FROM questionnaires ORDER BY id")
            .fetch_all(&self.pool)
            .await?
            .iter()
            .map(|r| r.get::<i64, _>(0))
            .collect();
        let mut out = Vec::with_capacity(ids.len());
        for id in ids {
            out.push(self.questionnaire(id).await?);
        }
        Ok(out)
    }

    /// A run.
    pub async fn run(&self, id: i64) -> Result<Run, CampaignError> {
        let r = sqlx::query("SELECT * FROM runs WHERE id = ?")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or(CampaignError::NotFound { what: "run", id })?;
        Ok(run_of(&r))
    }

    /// A run's ratings, by item position.
    pub async fn ratings(&self, run: i64) -> Result<Vec<Rating>, CampaignError> {
        let rows = sqlx::query(
            "SELECT g.* FROM ratings g JOIN questionnaire_items i ON i.id = g.item_id \
             WHERE g.run_id = ? ORDER BY i.position",
        )
        .bind(run)
        .fetch_all(&self.pool)
        .await?;
        Ok(rows
            .iter()
            .map(|r| Rating {
                item_id: r.get("item_id"),
                value: r.get("value"),
                text: r.get("text"),
                comment: r.get("comment"),
                rated_at: r.get("rated_at"),
            })
            .collect())
    }

    /// Marks a flown run rated (every item of its questionnaire has an answer).
    pub async fn mark_rated_if_complete(&self, run: i64) -> Result<(), CampaignError> {
        sqlx::query(
            "UPDATE runs SET status = 'rated' WHERE id = ? AND status = 'flown' AND NOT EXISTS ( \
             SELECT 1 FROM runs r JOIN campaigns c ON c.id = r.campaign_id \
             JOIN questionnaire_items i ON i.questionnaire_id = c.questionnaire_id \
             WHERE r.id = ? AND NOT EXISTS (SELECT 1 FROM ratings g WHERE g.run_id = r.id AND g.item_id = i.id))",
        )
        .bind(run)
        .bind(run)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// One row per run × item of the campaign's questionnaire, in the pilots' run order.
    pub async fn results(&self, campaign: i64) -> Result<Vec<ResultRow>, CampaignError> {
        self.exists(Table::Campaign, campaign).await?;
        let rows = sqlx::query(
            "SELECT r.id AS run_id, p.code AS pilot, c.name AS condition, c.code AS condition_code, \
             t.name AS task, r.repetition, r.planned_order, r.status, r.session_id, i.position, i.prompt, \
             i.scale, g.value, g.text, g.comment, s.fidelity_report \
             FROM runs r JOIN campaigns k ON k.id = r.campaign_id \
             JOIN pilots p ON p.id = r.pilot_id JOIN conditions c ON c.id = r.condition_id \
             JOIN tasks t ON t.id = r.task_id \
             JOIN questionnaire_items i ON i.questionnaire_id = k.questionnaire_id \
             LEFT JOIN ratings g ON g.run_id = r.id AND g.item_id = i.id \
             LEFT JOIN sessions s ON s.id = r.session_id \
             WHERE r.campaign_id = ? ORDER BY r.pilot_id, r.planned_order, i.position",
        )
        .bind(campaign)
        .fetch_all(&self.pool)
        .await?;
        Ok(rows
            .iter()
            .map(|r| ResultRow {
                run_id: r.get("run_id"),
                pilot: r.get("pilot"),
                condition: r.get("condition"),
                condition_code: r.get("condition_code"),
                task: r.get("task"),
                repetition: r.get("repetition"),
                planned_order: r.get("planned_order"),
                status: r.get("status"),
                session_id: r.get("session_id"),
                item: r.get("position"),
                prompt: r.get("prompt"),
                scale: r.get("scale"),
                value: r.get("value"),
                text: r.get("text"),
                comment: r.get("comment"),
                fidelity_report: r.get("fidelity_report"),
            })
            .collect())
    }

    /// Rates several items of one run at once: every answer is kept, or none (the first refused
    /// is named).
    pub async fn rate_all(
        &self,
        run: i64,
        answers: &[(i64, Answer, String)],
    ) -> Result<(), CampaignError> {
        self.exists(Table::Run, run).await?;
        // Checked before the transaction, which then holds its one connection alone.
        let mut checked_answers = Vec::with_capacity(answers.len());
        for (item, answer, comment) in answers {
            let scale = self.scale_of(*item).await?;
            let (value, text) = checked(*item, answer, &scale)?;
            checked_answers.push((*item, value, text, comment));
        }
        let mut tx = self.pool.begin().await?;
        for (item, value, text, comment) in checked_answers {
            sqlx::query(
                "INSERT INTO ratings (run_id, item_id, value, text, comment, rated_at) VALUES (?, ?, ?, ?, ?, ?)",
            )
            .bind(run)
            .bind(item)
            .bind(value)
            .bind(text)
            .bind(comment)
            .bind(now_rfc3339())
            .execute(&mut *tx)
            .await
            .map_err(|e| {
                refused(
                    e,
                    || format!("item {item} of run {run} is rated already"),
                    || format!("rating of item {item} for run {run} is not possible"),
                )
            })?;
        }
        tx.commit().await?;
        Ok(())
    }

    /// The numeric ratings of `item` over the runs of `condition`, in run order.
    pub async fn values(&self, condition: i64, item: i64) -> Result<Vec<i64>, CampaignError> {
        let rows = sqlx::query(
            "SELECT g.value FROM ratings g JOIN runs r ON r.id = g.run_id \
             WHERE r.condition_id = ? AND g.item_id = ? AND g.value IS NOT NULL ORDER BY r.id",
        )
        .bind(condition)
        .bind(item)
        .fetch_all(&self.pool)
        .await?;
        Ok(rows.iter().map(|r| r.get::<i64, _>(0)).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use motion_cueing::presets::{PresetKind, find};

    fn preset(kind: PresetKind, name: &str) -> String {
        find(kind, name).expect("preset").toml.to_owned()
    }

    #[tokio::test]
    async fn a_campaign_is_planned_rated_and_kept_across_a_restart_and_impossible_data_is_refused()
    {
        let dir = std::env::temp_dir().join(format!("motion-campaigns-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let store = Store::open(&dir).await.expect("opens");
        let campaigns = CampaignStore::new(&store);
        let platform = preset(PresetKind::Platform, "stewart-utias");
        // Template 1: the Langley motion-cue items on the nine-step scale.
        let c = campaigns
            .create_campaign("washouts", "linear vs third order", Some(1))
            .await
            .expect("created");
        let motion = ConditionKind::Motion {
            cueing_toml: preset(PresetKind::Cueing, "moog-mb-e"),
        };
        let a = campaigns
            .add_condition(c, "moog", "A", &motion, &platform)
            .await
            .expect("condition");
        let b = campaigns
            .add_condition(c, "fixed base", "B", &ConditionKind::FixedBase, &platform)
            .await
            .expect("condition");
        let mut pilots = Vec::new();
        for code in ["P1", "P2", "P3"] {
            let p = campaigns.add_pilot(code, "").await.expect("pilot");
            campaigns.enroll(c, p).await.expect("enrolled");
            pilots.push(p);
        }
        let landing = campaigns
            .add_task(c, "landing", "b737_landing")
            .await
            .expect("task");
        campaigns
            .add_task(c, "turns", "b747_turn_entries")
            .await
            .expect("task");
        let runs = campaigns.plan_runs(c, 1).await.expect("planned");
        assert_eq!(runs.len(), 2 * 3 * 2);
        let next = campaigns
            .next_run(c, pilots[1])
            .await
            .expect("reads")
            .expect("a run");
        assert_eq!((next.planned_order, next.status.as_str()), (0, "planned"));
        assert_eq!(
            next.condition_id, b,
            "pilot 2 starts with the second condition (Williams)"
        );

        // Ratings: on the scale, once per item and run.
        let run = runs[0].id;
        campaigns
            .rate(run, 1, &Answer::Value(3), "crisp")
            .await
            .expect("rated");
        let e = campaigns
            .rate(run, 1, &Answer::Value(4), "")
            .await
            .expect_err("twice");
        assert_eq!(e.to_string(), "item 1 of run 1 is rated already");
        let e = campaigns
            .rate(run, 2, &Answer::Value(10), "")
            .await
            .expect_err("off the scale");
        assert_eq!(
            e.to_string(),
            "rating of item 2: value = 10 is outside the nine-step scale [1, 9]"
        );
        let e = campaigns
            .rate(run, 2, &Answer::Text("ok".into()), "")
            .await
            .expect_err("text");
        assert!(
            e.to_string()
                .contains("takes a value on the nine-step scale"),
            "{e}"
        );
        // Item 6 belongs to the Schmidt & Conrad template, not this campaign's questionnaire.
        let e = campaigns
            .rate(run, 6, &Answer::Value(2), "")
            .await
            .expect_err("other questionnaire");
        assert_eq!(
            e.to_string(),
            "rating: the item is not on the questionnaire of the run's campaign"
        );

        // Impossible campaigns.
        let e = campaigns
            .create_campaign("washouts", "", None)
            .await
            .expect_err("same name");
        assert_eq!(e.to_string(), "a campaign named `washouts` exists already");
        let e = campaigns
            .add_condition(c, "late", "C", &motion, &platform)
            .await
            .expect_err("after planning");
        assert_eq!(
            e.to_string(),
            "campaign 1 has its runs planned: adding a condition would change the plan"
        );
        let draft = campaigns
            .create_campaign("draft", "", Some(2))
            .await
            .expect("created");
        campaigns
            .add_condition(draft, "moog", "A", &motion, &platform)
            .await
            .expect("condition");
        let e = campaigns
            .add_condition(draft, "moog", "C", &motion, &platform)
            .await
            .expect_err("same name");
        assert!(
            e.to_string().contains("has a condition named `moog`"),
            "{e}"
        );
        let e = campaigns
            .add_condition(
                draft,
                "bad",
                "D",
                &ConditionKind::Motion {
                    cueing_toml: "x = 1".into(),
                },
                &platform,
            )
            .await
            .expect_err("bad TOML");
        assert!(
            e.to_string().starts_with("condition `bad`: cueing: "),
            "{e}"
        );
        let e = campaigns.plan_runs(c, 1).await.expect_err("planned twice");
        assert_eq!(e.to_string(), "campaign 1 has its runs planned already");
        let outsider = campaigns.add_pilot("P9", "").await.expect("pilot");
        let e = sqlx::query(
            "INSERT INTO runs (campaign_id, pilot_id, condition_id, task_id, repetition, planned_order) \
             VALUES (?, ?, ?, ?, 0, 99)",
        )
        .bind(c)
        .bind(outsider)
        .bind(a)
        .bind(landing)
        .execute(&campaigns.pool)
        .await
        .expect_err("a pilot not in the campaign");
        assert!(
            e.as_database_error()
                .is_some_and(|d| d.is_foreign_key_violation()),
            "{e}"
        );
        let e = campaigns.enroll(draft, 999).await.expect_err("no pilot");
        assert_eq!(e.to_string(), "no pilot 999");
        store.close().await;

        // Nothing lost across a restart.
        let store = Store::open(&dir).await.expect("reopens");
        let campaigns = CampaignStore::new(&store);
        assert_eq!(campaigns.runs(c, None).await.expect("runs"), runs);
        assert_eq!(
            campaigns
                .values(runs[0].condition_id, 1)
                .await
                .expect("values"),
            [3]
        );
        assert_eq!(
            campaigns.condition(b).await.expect("condition").kind,
            ConditionKind::FixedBase
        );
        store.close().await;
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[tokio::test]
    async fn a_run_whose_server_crashed_mid_flight_can_be_flown_again() {
        let dir =
            std::env::temp_dir().join(format!("motion-campaigns-crash-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let store = Store::open(&dir).await.expect("opens");
        let campaigns = CampaignStore::new(&store);
        let platform = preset(PresetKind::Platform, "stewart-utias");
        let c = campaigns
            .create_campaign("crash", "", Some(1))
            .await
            .expect("campaign");
        campaigns
            .add_condition(c, "fixed", "A", &ConditionKind::FixedBase, &platform)
            .await
            .expect("condition");
        let p = campaigns.add_pilot("P1", "").await.expect("pilot");
        campaigns.enroll(c, p).await.expect("enrolled");
        campaigns.add_task(c, "t", "").await.expect("task");
        let run = campaigns.plan_runs(c, 1).await.expect("planned")[0].id;
        // A session opened for the run, then the server died (no end recorded, no recording).
        let row = crate::storage::SessionRow {
            id: "s1".into(),
            created_at: now_rfc3339(),
            ended_at: None,
            cueing_config: String::new(),
            platform_config: String::new(),
            labels: Labels::default(),
            phase: crate::session::Phase::Active,
            end_reason: None,
            sample_count: 0,
            rejected_count: 0,
            fidelity_report: None,
            recording_path: None,
            parent_session_id: None,
            run_id: Some(run),
        };
        store.insert(&row).await.expect("session");
        campaigns.start_run(run, "s1").await.expect("taken");
        assert_eq!(campaigns.run(run).await.expect("run").status, "flying");
        store.close().await;
        let store = Store::open(&dir).await.expect("reopens");
        assert_eq!(store.recover_aborted().await.expect("recovers"), ["s1"]);
        let campaigns = CampaignStore::new(&store);
        let after = campaigns.run(run).await.expect("run");
        assert_eq!(
            (after.status.as_str(), after.session_id),
            ("planned", None),
            "to fly again"
        );
        assert_eq!(
            store.get("s1").await.expect("reads").expect("row").run_id,
            None
        );
        assert!(campaigns.next_run(c, p).await.expect("next").is_some());
        campaigns
            .delete_campaign(c)
            .await
            .expect("no flown run keeps it");
        store.close().await;
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    /// What a raw `UPDATE` on the database file tries (sqlite3, a script): the database's message.
    async fn raw_update(db: &mut sqlx::SqliteConnection, sql: &'static str) -> Result<u64, String> {
        sqlx::query(sql)
            .execute(&mut *db)
            .await
            .map(|done| done.rows_affected())
            .map_err(|e| match e.as_database_error() {
                Some(d) => d.message().to_owned(),
                None => panic!("{sql}: not refused by the database: {e}"),
            })
    }

    #[tokio::test]
    async fn a_stored_rating_cannot_be_changed_off_its_scale_or_its_questionnaire() {
        use sqlx::Connection as _;

        let dir =
            std::env::temp_dir().join(format!("motion-campaigns-update-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let store = Store::open(&dir).await.expect("opens");
        let campaigns = CampaignStore::new(&store);
        let platform = preset(PresetKind::Platform, "stewart-utias");
        // Template 1: the Langley motion-cue items 1-5 on the nine-step scale [1, 9].
        let c = campaigns
            .create_campaign("updates", "", Some(1))
            .await
            .expect("campaign");
        let condition = campaigns
            .add_condition(c, "fixed", "A", &ConditionKind::FixedBase, &platform)
            .await
            .expect("condition");
        let p = campaigns.add_pilot("P1", "").await.expect("pilot");
        campaigns.enroll(c, p).await.expect("enrolled");
        campaigns.add_task(c, "t", "").await.expect("task");
        let run = campaigns.plan_runs(c, 1).await.expect("planned")[0].id;
        campaigns
            .rate(run, 1, &Answer::Value(3), "")
            .await
            .expect("rated");

        // Another connection to the same file, as sqlite3 or a script would open it.
        let options = sqlx::sqlite::SqliteConnectOptions::new()
            .filename(dir.join(crate::storage::DATABASE_FILE))
            .foreign_keys(true);
        let mut db = sqlx::SqliteConnection::connect_with(&options)
            .await
            .expect("connects");
        let off_the_scale = "rating: the value is not on the item's scale";
        let off_the_questionnaire =
            "rating: the item is not on the questionnaire of the run's campaign";
        for (sql, refused) in [
            ("UPDATE ratings SET value = 42", off_the_scale),
            ("UPDATE ratings SET value = 0", off_the_scale),
            (
                "UPDATE ratings SET value = NULL, text = 'fine'",
                off_the_scale,
            ),
            // Item 6 is on the Schmidt & Conrad template, not this campaign's questionnaire.
            ("UPDATE ratings SET item_id = 6", off_the_questionnaire),
            // What the checks read elsewhere: the item's scale, the scale's bounds, the
            // campaign's questionnaire, the item's questionnaire.
            (
                "UPDATE questionnaire_items SET scale = 'free-text' WHERE id = 1",
                off_the_scale,
            ),
            (
                "UPDATE scales SET min_value = 5 WHERE name = 'nine-step'",
                off_the_scale,
            ),
            (
                "UPDATE campaigns SET questionnaire_id = 2",
                off_the_questionnaire,
            ),
            (
                "UPDATE questionnaire_items SET questionnaire_id = 2, position = 99 WHERE id = 1",
                off_the_questionnaire,
            ),
        ] {
            assert_eq!(
                raw_update(&mut db, sql).await,
                Err(refused.to_owned()),
                "{sql}"
            );
        }
        assert_eq!(
            campaigns.values(condition, 1).await.expect("values"),
            [3],
            "the rating as stored"
        );

        // A change that keeps it on its scale and questionnaire is kept.
        for sql in [
            "UPDATE ratings SET value = 9, comment = 'on second thought'",
            "UPDATE ratings SET item_id = 2",
            "UPDATE questionnaire_items SET scale = 'cooper-harper' WHERE id = 2",
        ] {
            assert_eq!(raw_update(&mut db, sql).await, Ok(1), "{sql}");
        }
        assert_eq!(campaigns.values(condition, 2).await.expect("values"), [9]);
        db.close().await.expect("closes");
        store.close().await;
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
