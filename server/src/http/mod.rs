//! The REST API (axum) under `/api/v1` on `--http-addr`: past and running
//! sessions, their recordings and time series, replays and comparisons, presets, health, and
//! the OpenAPI document generated from the handlers (utoipa, `GET /api/v1/openapi.json`).
//!
//! JSON throughout; errors are RFC 9457 problems ([`problem`]). With a token
//! ([`crate::auth`]) every route but `/api/v1/health` requires `Authorization: Bearer <token>`.
//! `GET /` serves the campaign page ([`PAGE`]).

pub mod campaigns;
pub mod host;
pub mod live;
pub mod presets;
pub mod problem;
pub mod samples;
pub mod sessions;
pub mod tuning;

use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::{Json, Router};
use utoipa::OpenApi as _;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use crate::auth::AuthToken;
use crate::sessions::Registry;
use campaigns::{campaign, conditions, pilots, questionnaires, ratings, runs, tasks};
use problem::Problem;

/// Where the API lives.
pub const BASE: &str = "/api/v1";

#[derive(utoipa::OpenApi)]
#[openapi(
    info(
        title = "motion-cueing service",
        description = "Past and running motion-cueing sessions: recordings, time series, replays, comparisons, presets."
    ),
    tags(
        (name = "sessions", description = "Sessions, their recordings, replays and comparisons"),
        (name = "presets", description = "Washout and platform presets"),
        (name = "tuning", description = "Tuning jobs: a washout's parameters searched on ended sessions' recordings"),
        (name = "campaigns", description = "Experiment campaigns: conditions, pilots, tasks, run plans, ratings, results"),
        (name = "server", description = "The server itself")
    ),
    // Schemas only a query parameter names (`?format=`): utoipa collects those of bodies and
    // responses by itself, not these, and a `$ref` to a schema not listed here resolves nowhere.
    components(schemas(samples::SampleFormat))
)]
struct ApiDoc;

/// The OpenAPI document of this API.
#[utoipa::path(get, path = "/openapi.json", operation_id = "showOpenApi", tag = "server",
    responses((status = 200, description = "This document", content_type = "application/json")))]
async fn openapi_json(
    State(doc): State<Arc<utoipa::openapi::OpenApi>>,
) -> Result<Response, Problem> {
    let text = doc
        .to_json()
        .map_err(|e| Problem::internal("encoding the OpenAPI document", e))?;
    Ok((
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/json"),
        )],
        text,
    )
        .into_response())
}

/// The server's health.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct Health {
    /// `ok` while the server serves and can open sessions; `degraded` while its storage cannot
    /// take them (see `storage`).
    pub status: String,
    /// The server's version.
    pub version: String,
    /// Sessions running now.
    pub sessions_running: usize,
    /// Messages on sessions' Zenoh keys refused since start because they were not from the
    /// sessions' clients (wildcard keys, no or a wrong proof, a proof seen before).
    pub refused_foreign: u64,
    /// Whether sessions can be stored: a file can be created in the recordings directory and
    /// the database answers (checked at most once a second).
    pub storage: StorageHealth,
}

/// Whether sessions can be stored.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct StorageHealth {
    /// Sessions can be stored and recorded.
    pub ok: bool,
    /// Why not, when not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// Marks the health document, which answers 503 as itself rather than as a problem.
#[derive(Debug, Clone, Copy)]
struct HealthDocument;

/// Whether the server serves and can open sessions (open without a token, for probes): 200,
/// or 503 while its storage cannot take sessions.
#[utoipa::path(get, path = "/health", operation_id = "showHealth", tag = "server",
    responses((status = 200, body = Health),
        (status = 503, description = "The storage cannot take sessions: opening one fails", body = Health)))]
async fn health(State(registry): State<Arc<Registry>>) -> Response {
    let storage = registry.storage_health().await;
    let (code, status) = match storage {
        Ok(()) => (StatusCode::OK, "ok"),
        Err(_) => (StatusCode::SERVICE_UNAVAILABLE, "degraded"),
    };
    let body = Health {
        status: status.into(),
        version: env!("CARGO_PKG_VERSION").into(),
        sessions_running: registry.running(),
        refused_foreign: registry.foreign().count(),
        storage: StorageHealth {
            ok: storage.is_ok(),
            error: storage.err(),
        },
    };
    let mut response = (code, Json(body)).into_response();
    response.extensions_mut().insert(HealthDocument);
    response
}

/// The API's routes and their OpenAPI document.
pub fn api(registry: Arc<Registry>) -> (Router, utoipa::openapi::OpenApi) {
    let v1 = OpenApiRouter::new()
        .routes(routes!(sessions::list))
        .routes(routes!(sessions::show))
        .routes(routes!(sessions::recording))
        .routes(routes!(sessions::samples))
        .routes(routes!(live::live))
        .routes(routes!(sessions::replay))
        .routes(routes!(sessions::compare))
        .routes(routes!(tuning::start))
        .routes(routes!(tuning::show, tuning::stop))
        .routes(routes!(presets::list))
        .routes(routes!(presets::show))
        .routes(routes!(health))
        .routes(routes!(campaign::create_campaign, campaign::list_campaigns))
        .routes(routes!(
            campaign::show_campaign,
            campaign::update_campaign,
            campaign::delete_campaign
        ))
        .routes(routes!(conditions::add_condition))
        .routes(routes!(conditions::remove_condition))
        .routes(routes!(pilots::add_pilot, pilots::list_pilots))
        .routes(routes!(pilots::update_pilot, pilots::delete_pilot))
        .routes(routes!(
            questionnaires::show_questionnaire,
            questionnaires::delete_questionnaire
        ))
        .routes(routes!(pilots::enroll))
        .routes(routes!(pilots::remove_pilot))
        .routes(routes!(tasks::add_task))
        .routes(routes!(tasks::remove_task))
        .routes(routes!(
            questionnaires::list_questionnaires,
            questionnaires::create_questionnaire
        ))
        .routes(routes!(runs::plan))
        .routes(routes!(runs::runs))
        .routes(routes!(runs::next_run))
        .routes(routes!(runs::show_run))
        .routes(routes!(ratings::rate, ratings::ratings))
        .routes(routes!(ratings::results))
        .with_state(registry);
    let (router, mut doc) = OpenApiRouter::with_openapi(ApiDoc::openapi())
        .nest(BASE, v1)
        .split_for_parts();
    // The document lists itself too.
    let (_, own, _) = routes!(openapi_json);
    for (path, item) in own.paths {
        doc.paths.paths.insert(format!("{BASE}{path}"), item);
    }
    (router, doc)
}

/// The whole HTTP service: the API, its document, access control and a problem for any other
/// path; `lab`, when the server is on Zenoh, lets the listing ask the lab's other servers.
pub fn router(
    registry: Arc<Registry>,
    token: Option<AuthToken>,
    allowed_hosts: host::AllowedHosts,
    lab: Option<crate::zenoh::lab::Lab>,
) -> Router {
    let (api, doc) = api(registry);
    let doc = Router::new()
        .route(
            &format!("{BASE}/openapi.json"),
            axum::routing::get(openapi_json),
        )
        .with_state(Arc::new(doc));
    api.merge(doc)
        .route("/", axum::routing::get(page))
        .method_not_allowed_fallback(|request: Request| async move {
            Problem::new(
                StatusCode::METHOD_NOT_ALLOWED,
                format!(
                    "{} is not a method of {} (GET {BASE}/openapi.json lists them)",
                    request.method(),
                    crate::text::shown(request.uri().path())
                ),
            )
        })
        .fallback(|request: Request| async move {
            Problem::not_found(format!(
                "no route {} {} (GET {BASE}/openapi.json lists them)",
                request.method(),
                crate::text::shown(request.uri().path())
            ))
        })
        .layer(axum::Extension(lab))
        .layer(axum::Extension(Arc::new(tuning::TuningJobs::default())))
        .layer(axum::middleware::from_fn_with_state(token, authorize))
        .layer(axum::middleware::from_fn(same_origin))
        .layer(axum::middleware::from_fn_with_state(
            allowed_hosts,
            host::allowed_host,
        ))
        .layer(axum::middleware::from_fn(bounded_uri))
        .layer(axum::extract::DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(axum::middleware::map_response(as_problem))
}

/// Largest request body read, bytes (axum's default limit, stated).
pub const MAX_BODY_BYTES: usize = 2 * 1024 * 1024;

/// Longest request target (path and query) served, bytes.
pub const MAX_URI_BYTES: usize = 8 * 1024;

/// Refuses a request target longer than [`MAX_URI_BYTES`] (414), before any route parses it.
async fn bounded_uri(request: Request, next: Next) -> Response {
    let len = request
        .uri()
        .path_and_query()
        .map_or(0, |p| p.as_str().len());
    if len > MAX_URI_BYTES {
        return Problem::new(
            StatusCode::URI_TOO_LONG,
            format!(
                "the request target is {len} bytes long, more than the {MAX_URI_BYTES} allowed"
            ),
        )
        .into_response();
    }
    next.run(request).await
}

/// Turns an error the framework answered itself (a body over the limit, a bad header) into a
/// problem, so every error of the API is `application/problem+json`.
async fn as_problem(response: Response) -> Response {
    let status = response.status();
    let is_problem = response
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|c| c.as_bytes() == problem::PROBLEM_JSON.as_bytes());
    let is_health = response.extensions().get::<HealthDocument>().is_some();
    if !(status.is_client_error() || status.is_server_error()) || is_problem || is_health {
        return response;
    }
    let (parts, body) = response.into_parts();
    let text = axum::body::to_bytes(body, 4096)
        .await
        .map(|b| String::from_utf8_lossy(&b).trim().to_owned())
        .unwrap_or_default();
    let detail = if status == StatusCode::PAYLOAD_TOO_LARGE {
        format!("the request body is larger than the {MAX_BODY_BYTES} bytes allowed")
    } else if text.is_empty() {
        status.canonical_reason().unwrap_or("error").to_owned()
    } else {
        text
    };
    let mut problem = Problem::new(status, detail).into_response();
    for (name, value) in &parts.headers {
        if name != header::CONTENT_TYPE && name != header::CONTENT_LENGTH {
            problem.headers_mut().insert(name.clone(), value.clone());
        }
    }
    problem
}

/// Refuses what a web page of another site could make a browser send (CSRF): a request that
/// changes something from another origin, or with a body that is not JSON (a "simple" request
/// that needs no preflight).
async fn same_origin(request: Request, next: Next) -> Response {
    let method = request.method();
    if method == axum::http::Method::GET || method == axum::http::Method::HEAD {
        return next.run(request).await;
    }
    let headers = request.headers();
    if let Some(origin) = headers.get(header::ORIGIN).and_then(|o| o.to_str().ok()) {
        let host = headers
            .get(header::HOST)
            .and_then(|h| h.to_str().ok())
            .unwrap_or("");
        let origin_host = origin.split_once("://").map_or(origin, |(_, h)| h);
        if origin_host != host {
            return Problem::new(
                StatusCode::FORBIDDEN,
                format!(
                    "a request from {} to change {}'s data is refused (another site's page)",
                    problem::shown(origin),
                    problem::shown(host)
                ),
            )
            .into_response();
        }
    }
    let has_body = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|l| l.to_str().ok())
        .is_some_and(|l| l != "0")
        || headers.contains_key(header::TRANSFER_ENCODING);
    let json = headers
        .get(header::CONTENT_TYPE)
        .and_then(|c| c.to_str().ok())
        .is_some_and(|c| c.trim_start().starts_with("application/json"));
    if has_body && !json {
        return Problem::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "the request body must be JSON: send `content-type: application/json`",
        )
        .into_response();
    }
    next.run(request).await
}

/// The campaign page (plain HTML and JavaScript over this API, `server/web/index.html`).
pub const PAGE: &str = include_str!("../../web/index.html");

/// `GET /`: the campaign page.
async fn page() -> axum::response::Html<&'static str> {
    axum::response::Html(PAGE)
}

/// Refuses a request without the server's token (when it has one), except health probes and the
/// page (which holds no data; its calls to the API carry the token the user enters).
async fn authorize(
    State(token): State<Option<AuthToken>>,
    request: Request,
    next: Next,
) -> Response {
    let Some(token) = token else {
        return next.run(request).await;
    };
    let path = request.uri().path();
    if path == format!("{BASE}/health") || path == "/" {
        return next.run(request).await;
    }
    let header = request
        .headers()
        .get(header::AUTHORIZATION)
        .map(HeaderValue::as_bytes);
    match token.check(header) {
        Ok(()) => next.run(request).await,
        Err(refused) => {
            let mut response =
                Problem::new(StatusCode::UNAUTHORIZED, refused.to_string()).into_response();
            response
                .headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            response
        }
    }
}
