//! The REST API under `/api/v1`: every endpoint with real data (sessions recorded by a real
//! server, then served by the router in-process with `oneshot`) and with bad input; paging;
//! the OpenAPI document; and, over a real socket, access with and without the token.

mod common;

use std::collections::BTreeSet;
use std::sync::Arc;

use axum::body::Body;
use axum::http::{Method, Request, StatusCode, header};
use common::{TestServer, open_request};
use http_body_util::BodyExt as _;
use motion_client::v1;
use motion_server::session_store::Store;
use motion_server::sessions::Registry;
use serde_json::{Value, json};
use tower::ServiceExt as _;

struct Answer {
    status: StatusCode,
    content_type: String,
    body: Vec<u8>,
}

impl Answer {
    fn json(&self) -> Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&self.body)))
    }

    /// The problem's detail, checking it is an RFC 9457 problem with `status`.
    fn problem(&self, status: StatusCode) -> String {
        assert_eq!(
            self.status,
            status,
            "{}",
            String::from_utf8_lossy(&self.body)
        );
        assert_eq!(self.content_type, "application/problem+json");
        let p = self.json();
        assert_eq!(p["status"], status.as_u16());
        assert_eq!(p["type"], "about:blank");
        p["detail"].as_str().expect("a detail").to_owned()
    }
}

/// The hosts a server on loopback answers.
fn loopback() -> motion_server::http::host::AllowedHosts {
    motion_server::http::host::AllowedHosts::new(None, &[])
}

async fn call(router: &axum::Router, method: Method, uri: &str, body: Option<Value>) -> Answer {
    let mut request = Request::builder()
        .method(method)
        .uri(uri)
        .header(header::HOST, "127.0.0.1:8080");
    let body = match body {
        Some(v) => {
            request = request.header(header::CONTENT_TYPE, "application/json");
            Body::from(v.to_string())
        }
        None => Body::empty(),
    };
    let response = router
        .clone()
        .oneshot(request.body(body).expect("request"))
        .await
        .expect("answers");
    let status = response.status();
    let content_type = response
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or_default()
        .to_owned();
    let body = response
        .into_body()
        .collect()
        .await
        .expect("body")
        .to_bytes()
        .to_vec();
    Answer {
        status,
        content_type,
        body,
    }
}

async fn get(router: &axum::Router, uri: &str) -> Answer {
    call(router, Method::GET, uri, None).await
}

/// Flies `count` states of a bundled maneuver in a new session labelled `pilot`.
async fn fly(server: &TestServer, pilot: &str, record: bool, count: usize) -> String {
    let request = v1::OpenSessionRequest {
        labels: Some(v1::SessionLabels {
            pilot: pilot.into(),
            campaign: "C1".into(),
            ..Default::default()
        }),
        record: Some(record),
        ..open_request("classical-third-order", "stewart-utias")
    };
    common::fly(server, "b737_landing.csv", count, request)
        .await
        .0
}

/// A router over the data a real server left behind.
async fn router_over(server: TestServer) -> (axum::Router, Arc<Registry>, common::TempDir) {
    let data = server.stop().await;
    let store = Store::open(&data.0).await.expect("opens the database");
    let registry = Arc::new(Registry::new(store, &data.0));
    (
        motion_server::http::router(Arc::clone(&registry), None, loopback(), None),
        registry,
        data,
    )
}

async fn until_ended(router: &axum::Router, id: &str) -> Value {
    for _ in 0..1000 {
        let s = get(router, &format!("/api/v1/sessions/{id}")).await.json();
        if !s["ended_at"].is_null() {
            return s;
        }
        tokio::time::sleep(std::time::Duration::from_millis(10)).await;
    }
    panic!("session {id} did not end");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_their_recordings_samples_replays_and_comparisons() {
    let server = TestServer::start("rest-sessions").await;
    let first = fly(&server, "P1", true, 800).await;
    let second = fly(&server, "P2", true, 600).await;
    let unrecorded = fly(&server, "P2", false, 100).await;
    let (router, _registry, data) = router_over(server).await;

    let health = get(&router, "/api/v1/health").await;
    assert_eq!(health.status, StatusCode::OK);
    assert_eq!(health.json()["status"], "ok");

    // Listing, newest first, and filters.
    let all = get(&router, "/api/v1/sessions").await.json();
    let ids: Vec<&str> = all["sessions"]
        .as_array()
        .expect("a list")
        .iter()
        .map(|s| s["id"].as_str().expect("id"))
        .collect();
    assert_eq!(ids, [unrecorded.as_str(), second.as_str(), first.as_str()]);
    assert!(all["next_cursor"].is_null());
    let p1 = get(
        &router,
        "/api/v1/sessions?pilot=P1&phase=parked&campaign=C1",
    )
    .await
    .json();
    assert_eq!(p1["sessions"].as_array().expect("list").len(), 1);
    assert_eq!(p1["sessions"][0]["id"], first.as_str());
    assert_eq!(p1["sessions"][0]["sample_count"], 800);
    let none = get(&router, "/api/v1/sessions?since=2999-01-01T00:00:00Z")
        .await
        .json();
    assert_eq!(none["sessions"], json!([]));
    let until_now = get(
        &router,
        "/api/v1/sessions?until=2999-01-01T00:00:00%2B01:00",
    )
    .await
    .json();
    assert_eq!(until_now["sessions"].as_array().expect("list").len(), 3);
    for (query, expected) in [
        (
            "phase=flying",
            "query parameter phase = `flying` is not one of ENGAGING, ACTIVE, PARKING, PARKED, FAULTED",
        ),
        (
            "limit=0",
            "query parameter limit = 0 is out of range [1, 1000]",
        ),
        (
            "cursor=abc",
            "query parameter cursor = `abc` is not a cursor: pass a page's next_cursor as it is",
        ),
    ] {
        let detail = get(&router, &format!("/api/v1/sessions?{query}"))
            .await
            .problem(StatusCode::BAD_REQUEST);
        assert_eq!(detail, expected);
    }
    let detail = get(&router, "/api/v1/sessions?limit=ten")
        .await
        .problem(StatusCode::BAD_REQUEST);
    assert!(
        detail.starts_with("query parameter limit: invalid digit"),
        "{detail}"
    );
    let detail = get(&router, "/api/v1/sessions?pilott=P1")
        .await
        .problem(StatusCode::BAD_REQUEST);
    assert!(detail.contains("unknown field `pilott`"), "{detail}");
    let detail = get(&router, "/api/v1/sessions?since=yesterday")
        .await
        .problem(StatusCode::BAD_REQUEST);
    assert!(
        detail.starts_with("query parameter since = `yesterday` is not an RFC 3339 time"),
        "{detail}"
    );

    // One session.
    let shown = get(&router, &format!("/api/v1/sessions/{first}")).await;
    assert_eq!(shown.status, StatusCode::OK);
    let shown = shown.json();
    assert_eq!(shown["phase"], "PARKED");
    assert_eq!(shown["labels"]["pilot"], "P1");
    assert!(
        shown["cueing_toml"]
            .as_str()
            .expect("toml")
            .contains("3rd-order translational high-pass"),
        "{}",
        shown["cueing_toml"]
    );
    assert_eq!(shown["fidelity_report"]["accepted"], 800);
    assert_eq!(shown["recorded"], true);
    let detail = get(&router, "/api/v1/sessions/nope")
        .await
        .problem(StatusCode::NOT_FOUND);
    assert_eq!(detail, "no session nope");

    // The recording, byte for byte.
    let file = data.0.join(format!("recordings/{first}.mcap"));
    let download = get(&router, &format!("/api/v1/sessions/{first}/recording")).await;
    assert_eq!(download.status, StatusCode::OK);
    assert_eq!(download.content_type, "application/octet-stream");
    assert_eq!(download.body, std::fs::read(&file).expect("the file"));
    let detail = get(&router, &format!("/api/v1/sessions/{unrecorded}/recording"))
        .await
        .problem(StatusCode::NOT_FOUND);
    assert!(
        detail.ends_with("was not recorded (it was opened with record = false)"),
        "{detail}"
    );

    // Samples: what the recording holds, selected.
    let recording = motion_server::recording::read(&file).expect("reads");
    let expected = motion_proto::samples::samples(&recording);
    let all = get(&router, &format!("/api/v1/sessions/{first}/samples")).await;
    assert_eq!(all.content_type, "application/json");
    let all: Vec<motion_proto::samples::Sample> =
        serde_json::from_value(all.json()["samples"].clone()).expect("samples");
    assert!(
        all == expected,
        "the samples are the recording's ({} vs {})",
        all.len(),
        expected.len()
    );
    assert!(
        all[0].vehicle.is_some() && all.last().expect("some").vehicle.is_none(),
        "parking has no vehicle"
    );
    let some: Vec<motion_proto::samples::Sample> = serde_json::from_value(
        get(
            &router,
            &format!("/api/v1/sessions/{first}/samples?from=1&to=2&every=10"),
        )
        .await
        .json()["samples"]
            .clone(),
    )
    .expect("samples");
    let chosen: Vec<_> = expected
        .iter()
        .filter(|s| (1.0..=2.0).contains(&s.time_s))
        .step_by(10)
        .cloned()
        .collect();
    assert!(!chosen.is_empty());
    assert!(some == chosen);
    let csv = get(
        &router,
        &format!("/api/v1/sessions/{first}/samples?format=csv&every=100"),
    )
    .await;
    assert_eq!(csv.content_type, "text/csv");
    let text = String::from_utf8(csv.body).expect("text");
    let mut lines = text.lines();
    let head = lines.next().expect("a header");
    assert!(
        head.starts_with("time_s,seq,phase,rejected,vehicle_fx_mps2,"),
        "{head}"
    );
    assert!(head.ends_with(",leg6_m"), "{head}");
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), expected.len().div_ceil(100));
    let first_row: Vec<&str> = rows[0].split(',').collect();
    assert_eq!(first_row.len(), head.split(',').count());
    assert_eq!(
        first_row[0].parse::<f64>().expect("time"),
        expected[0].time_s
    );
    assert_eq!(
        first_row[4].parse::<f64>().expect("fx"),
        expected[0].vehicle.expect("vehicle").specific_force_mps2[0]
    );
    for (query, needle) in [
        ("every=0", "query parameter every = 0 must be at least 1"),
        (
            "format=xml",
            "query parameter format: unknown variant `xml`",
        ),
        ("from=3&to=1", "query parameter from = 3 is after to = 1"),
        ("from=soon", "query parameter from: "),
    ] {
        let detail = get(
            &router,
            &format!("/api/v1/sessions/{first}/samples?{query}"),
        )
        .await
        .problem(StatusCode::BAD_REQUEST);
        assert!(detail.starts_with(needle), "{query}: {detail}");
    }

    // A replay as recorded: a new session linked to its parent with the same commands.
    let started = call(
        &router,
        Method::POST,
        &format!("/api/v1/sessions/{first}/replay"),
        None,
    )
    .await;
    assert_eq!(
        started.status,
        StatusCode::ACCEPTED,
        "{}",
        String::from_utf8_lossy(&started.body)
    );
    let started = started.json();
    assert_eq!(started["parent_session_id"], first.as_str());
    assert_eq!(started["state_count"], 800);
    let replay_id = started["session_id"].as_str().expect("id").to_owned();
    assert_eq!(started["location"], format!("/api/v1/sessions/{replay_id}"));
    let replayed = until_ended(&router, &replay_id).await;
    assert_eq!(replayed["parent_session_id"], first.as_str());
    assert_eq!(replayed["phase"], "PARKED");
    assert_eq!(replayed["fidelity_report"], shown["fidelity_report"]);
    let own = motion_server::recording::read(&data.0.join(format!("recordings/{replay_id}.mcap")))
        .expect("its recording");
    assert!(
        own.commands == recording.commands,
        "bit-identical to the recorded commands"
    );
    // With an override: other commands, still linked.
    let started = call(
        &router,
        Method::POST,
        &format!("/api/v1/sessions/{first}/replay"),
        Some(json!({"cueing": {"preset": "moog-mb-e"}, "labels": {"notes": "other washout"}})),
    )
    .await
    .json();
    let other_id = started["session_id"].as_str().expect("id").to_owned();
    let other = until_ended(&router, &other_id).await;
    assert_eq!(other["labels"]["notes"], "other washout");
    let other_recording =
        motion_server::recording::read(&data.0.join(format!("recordings/{other_id}.mcap")))
            .expect("its recording");
    assert!(other_recording.commands != recording.commands);
    let replays = get(&router, &format!("/api/v1/sessions?parent={first}"))
        .await
        .json();
    let replay_ids: BTreeSet<&str> = replays["sessions"]
        .as_array()
        .expect("list")
        .iter()
        .map(|s| s["id"].as_str().expect("id"))
        .collect();
    assert_eq!(
        replay_ids,
        BTreeSet::from([replay_id.as_str(), other_id.as_str()])
    );
    let detail = call(
        &router,
        Method::POST,
        &format!("/api/v1/sessions/{first}/replay"),
        Some(json!({"cueing": {"name": "x"}})),
    )
    .await
    .problem(StatusCode::BAD_REQUEST);
    assert!(
        detail.starts_with("request body: unknown variant `name`"),
        "{detail}"
    );
    let detail = call(
        &router,
        Method::POST,
        &format!("/api/v1/sessions/{first}/replay"),
        Some(json!({"cueing": {"preset": "x"}})),
    )
    .await
    .problem(StatusCode::BAD_REQUEST);
    assert!(
        detail.starts_with("cueing.preset = `x` is not a cueing preset"),
        "{detail}"
    );
    let detail = call(&router, Method::POST, "/api/v1/sessions/nope/replay", None)
        .await
        .problem(StatusCode::NOT_FOUND);
    assert_eq!(detail, "no session nope");
    let detail = call(
        &router,
        Method::POST,
        &format!("/api/v1/sessions/{unrecorded}/replay"),
        None,
    )
    .await
    .problem(StatusCode::CONFLICT);
    assert!(detail.contains("was not recorded"), "{detail}");

    // A comparison: the recorded washout's column is the session's own report.
    let compared = call(
        &router,
        Method::POST,
        &format!("/api/v1/sessions/{second}/compare"),
        Some(json!({"cueing": [{"preset": "moog-mb-e"}]})),
    )
    .await;
    assert_eq!(
        compared.status,
        StatusCode::OK,
        "{}",
        String::from_utf8_lossy(&compared.body)
    );
    let compared = compared.json();
    assert_eq!(compared["columns"][0]["name"], "recorded");
    assert_eq!(compared["columns"][1]["name"], "moog-mb-e");
    let second_shown = get(&router, &format!("/api/v1/sessions/{second}"))
        .await
        .json();
    assert_eq!(
        compared["columns"][0]["report"],
        second_shown["fidelity_report"]
    );
    assert_ne!(
        compared["columns"][1]["report"],
        compared["columns"][0]["report"]
    );
    assert!(compared["table"].as_str().expect("table").contains("PI1"));
    let detail = call(
        &router,
        Method::POST,
        &format!("/api/v1/sessions/{second}/compare"),
        Some(json!({"cueing": []})),
    )
    .await
    .problem(StatusCode::BAD_REQUEST);
    assert_eq!(detail, "cueing holds 0 washouts: give 1 to 8");
    let detail = call(
        &router,
        Method::POST,
        &format!("/api/v1/sessions/{second}/compare"),
        None,
    )
    .await
    .problem(StatusCode::BAD_REQUEST);
    assert!(
        detail.starts_with("cueing holds 0"),
        "an empty body compares nothing: {detail}"
    );

    // Presets.
    let presets = get(&router, "/api/v1/presets").await.json();
    assert!(
        presets
            .as_array()
            .expect("list")
            .iter()
            .any(|p| p["name"] == "moog-mb-e" && p["kind"] == "cueing")
    );
    let one = get(&router, "/api/v1/presets/platform/stewart-utias")
        .await
        .json();
    assert_eq!(
        one["toml"],
        motion_cueing::presets::find(
            motion_cueing::presets::PresetKind::Platform,
            "stewart-utias"
        )
        .expect("preset")
        .toml
    );
    let detail = get(&router, "/api/v1/presets/engine/x")
        .await
        .problem(StatusCode::BAD_REQUEST);
    assert_eq!(
        detail,
        "path parameter kind = `engine` is not `cueing` or `platform`"
    );
    let detail = get(&router, "/api/v1/presets/cueing/nope")
        .await
        .problem(StatusCode::NOT_FOUND);
    assert!(
        detail.starts_with("no cueing preset named `nope`"),
        "{detail}"
    );
    let detail = get(&router, "/api/v1/session")
        .await
        .problem(StatusCode::NOT_FOUND);
    assert_eq!(
        detail,
        "no route GET /api/v1/session (GET /api/v1/openapi.json lists them)"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_openapi_document_lists_every_route_and_each_one_is_served() {
    let dir = common::TempDir::new("rest-openapi");
    let store = Store::open(&dir.0).await.expect("opens");
    let registry = Arc::new(Registry::new(store, &dir.0));
    let router = motion_server::http::router(registry, None, loopback(), None);
    let doc = get(&router, "/api/v1/openapi.json").await;
    assert_eq!(doc.status, StatusCode::OK);
    let doc = doc.json();
    assert!(doc["openapi"].as_str().expect("version").starts_with("3."));
    let mut routes = BTreeSet::new();
    for (path, item) in doc["paths"].as_object().expect("paths") {
        for method in item.as_object().expect("methods").keys() {
            routes.insert(format!("{} {path}", method.to_uppercase()));
        }
    }
    let expected: BTreeSet<String> = [
        "GET /api/v1/campaigns",
        "POST /api/v1/campaigns",
        "GET /api/v1/campaigns/{id}",
        "PATCH /api/v1/campaigns/{id}",
        "DELETE /api/v1/campaigns/{id}",
        "POST /api/v1/campaigns/{id}/conditions",
        "DELETE /api/v1/campaigns/{id}/conditions/{condition}",
        "POST /api/v1/campaigns/{id}/pilots",
        "DELETE /api/v1/campaigns/{id}/pilots/{pilot}",
        "GET /api/v1/campaigns/{id}/pilots/{pilot}/next",
        "POST /api/v1/campaigns/{id}/plan",
        "GET /api/v1/campaigns/{id}/results",
        "GET /api/v1/campaigns/{id}/runs",
        "POST /api/v1/campaigns/{id}/tasks",
        "DELETE /api/v1/campaigns/{id}/tasks/{task}",
        "GET /api/v1/pilots",
        "POST /api/v1/pilots",
        "PATCH /api/v1/pilots/{id}",
        "DELETE /api/v1/pilots/{id}",
        "GET /api/v1/questionnaires",
        "POST /api/v1/questionnaires",
        "GET /api/v1/questionnaires/{id}",
        "DELETE /api/v1/questionnaires/{id}",
        "GET /api/v1/runs/{id}",
        "GET /api/v1/runs/{id}/ratings",
        "POST /api/v1/runs/{id}/ratings",
        "GET /api/v1/health",
        "GET /api/v1/openapi.json",
        "GET /api/v1/presets",
        "GET /api/v1/presets/{kind}/{name}",
        "GET /api/v1/sessions",
        "GET /api/v1/sessions/{id}",
        "GET /api/v1/sessions/{id}/live",
        "GET /api/v1/sessions/{id}/recording",
        "GET /api/v1/sessions/{id}/samples",
        "POST /api/v1/sessions/{id}/compare",
        "POST /api/v1/sessions/{id}/replay",
        "POST /api/v1/tuning",
        "GET /api/v1/tuning/{id}",
        "DELETE /api/v1/tuning/{id}",
    ]
    .into_iter()
    .map(str::to_owned)
    .collect();
    assert_eq!(routes, expected);
    // Each documented route is served (a route the router lacked would hit the fallback's
    // "no route" problem).
    for route in &routes {
        let (method, path) = route.split_once(' ').expect("method and path");
        let uri = path
            .replace("{id}", "x")
            .replace("{kind}", "cueing")
            .replace("{name}", "x");
        let answer = call(&router, method.parse().expect("method"), &uri, None).await;
        let text = String::from_utf8_lossy(&answer.body);
        assert!(!text.contains("no route"), "{route}: {text}");
    }
    // Every error is a problem: a path parameter of the wrong type, a method a route lacks.
    let detail = get(&router, "/api/v1/runs/abc")
        .await
        .problem(StatusCode::BAD_REQUEST);
    assert!(detail.starts_with("path parameter: "), "{detail}");
    let detail = call(&router, Method::PUT, "/api/v1/sessions", None)
        .await
        .problem(StatusCode::METHOD_NOT_ALLOWED);
    assert_eq!(
        detail,
        "PUT is not a method of /api/v1/sessions (GET /api/v1/openapi.json lists them)"
    );
    // What another site's page could make a browser send is refused.
    let forged = |origin: Option<&str>, content_type: &str| {
        let mut request = Request::builder()
            .method(Method::POST)
            .uri("/api/v1/pilots")
            .header(header::HOST, "127.0.0.1:8080")
            .header(header::CONTENT_TYPE, content_type)
            .header(header::CONTENT_LENGTH, "14");
        if let Some(origin) = origin {
            request = request.header(header::ORIGIN, origin);
        }
        request
            .body(Body::from(r#"{"code":"X1"}"#.to_owned() + " "))
            .expect("request")
    };
    for (request, status) in [
        (
            forged(Some("http://evil.example"), "application/json"),
            StatusCode::FORBIDDEN,
        ),
        (
            forged(None, "text/plain"),
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
        ),
        (
            forged(Some("http://127.0.0.1:8080"), "application/json"),
            StatusCode::CREATED,
        ),
    ] {
        let answer = router.clone().oneshot(request).await.expect("answers");
        assert_eq!(answer.status(), status);
    }

    let params: Vec<&str> = doc["paths"]["/api/v1/sessions"]["get"]["parameters"]
        .as_array()
        .expect("parameters")
        .iter()
        .map(|p| p["name"].as_str().expect("name"))
        .collect();
    assert_eq!(
        params,
        [
            "phase",
            "pilot",
            "campaign",
            "condition",
            "task",
            "since",
            "until",
            "parent",
            "limit",
            "cursor",
            "scope"
        ]
    );
}

/// Every `$ref` under `value`, with the JSON pointer of the object that holds it.
fn refs_in<'a>(value: &'a Value, at: &str, out: &mut Vec<(String, &'a str)>) {
    match value {
        Value::Object(map) => {
            for (key, v) in map {
                match (key.as_str(), v) {
                    ("$ref", Value::String(target)) => out.push((at.to_owned(), target)),
                    _ => refs_in(
                        v,
                        &format!("{at}/{}", key.replace('~', "~0").replace('/', "~1")),
                        out,
                    ),
                }
            }
        }
        Value::Array(items) => {
            for (i, v) in items.iter().enumerate() {
                refs_in(v, &format!("{at}/{i}"), out);
            }
        }
        _ => {}
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_ref_of_the_openapi_document_resolves_and_its_operation_ids_are_unique() {
    let dir = common::TempDir::new("rest-openapi-refs");
    let store = Store::open(&dir.0).await.expect("opens");
    let registry = Arc::new(Registry::new(store, &dir.0));
    let router = motion_server::http::router(registry, None, loopback(), None);
    let doc = get(&router, "/api/v1/openapi.json").await.json();

    // Every reference is to a component of this document that exists.
    let mut refs = Vec::new();
    refs_in(&doc, "", &mut refs);
    assert!(refs.len() > 50, "the document refers to its schemas");
    let dangling: Vec<String> = refs
        .iter()
        .filter(|(_, target)| {
            !target.starts_with("#/components/")
                || doc.pointer(target.trim_start_matches('#')).is_none()
        })
        .map(|(at, target)| format!("{at}: {target}"))
        .collect();
    assert!(dangling.is_empty(), "unresolved $ref: {dangling:#?}");

    // Every operation has an operationId, none used twice, all lowerCamelCase.
    let methods = [
        "get", "put", "post", "delete", "options", "head", "patch", "trace",
    ];
    let mut ids: std::collections::BTreeMap<&str, Vec<String>> = Default::default();
    let mut operations = 0;
    for (path, item) in doc["paths"].as_object().expect("paths") {
        for (method, operation) in item.as_object().expect("path item") {
            if !methods.contains(&method.as_str()) {
                continue;
            }
            operations += 1;
            let id = operation["operationId"]
                .as_str()
                .unwrap_or_else(|| panic!("{method} {path} has no operationId"));
            ids.entry(id)
                .or_default()
                .push(format!("{} {path}", method.to_uppercase()));
        }
    }
    assert_eq!(operations, 40, "every route is an operation");
    let twice: Vec<_> = ids.iter().filter(|(_, ops)| ops.len() > 1).collect();
    assert!(
        twice.is_empty(),
        "operationIds used more than once: {twice:?}"
    );
    let styled_otherwise: Vec<_> = ids
        .keys()
        .filter(|id| {
            !(id.starts_with(|c: char| c.is_ascii_lowercase())
                && id.chars().all(|c| c.is_ascii_alphanumeric()))
        })
        .collect();
    assert!(
        styled_otherwise.is_empty(),
        "operationIds not in lowerCamelCase: {styled_otherwise:?}"
    );
    assert_eq!(ids["listSessions"], ["GET /api/v1/sessions"]);
    assert_eq!(ids["listPresets"], ["GET /api/v1/presets"]);

    // `?format=` of the samples and the results: `json` or `csv`, as the handlers take it.
    for path in [
        "/api/v1/sessions/{id}/samples",
        "/api/v1/campaigns/{id}/results",
    ] {
        let operation = &doc["paths"][path]["get"];
        let format = operation["parameters"]
            .as_array()
            .expect("parameters")
            .iter()
            .find(|p| p["name"] == "format")
            .unwrap_or_else(|| panic!("{path} has a format parameter"));
        let schema = &format["schema"];
        let schema = match schema["$ref"].as_str() {
            Some(target) => doc
                .pointer(target.trim_start_matches('#'))
                .expect("resolves"),
            None => schema,
        };
        assert_eq!(schema["enum"], json!(["json", "csv"]), "{path}");
        // Both answers are documented under 200.
        let content = operation["responses"]["200"]["content"]
            .as_object()
            .expect("content");
        assert_eq!(
            content.keys().collect::<Vec<_>>(),
            ["application/json", "text/csv"],
            "{path}"
        );
    }
}

/// The document a real server serves passes a real OpenAPI validator (Python's
/// `openapi-spec-validator`, as a client generator's users would run it). CI installs it
/// (`.ci/run`); elsewhere the test says it cannot run rather than pass silently.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_openapi_document_a_server_serves_passes_an_openapi_validator() {
    if !common::python_has("openapi_spec_validator", "openapi-spec-validator") {
        return;
    }
    let server = TestServer::builder("rest-openapi-validator")
        .http()
        .start()
        .await;
    let file = served_openapi(&server).await;
    let output = std::process::Command::new("python3")
        .arg(python_script("validate_openapi.py"))
        .arg(&file)
        .output()
        .expect("runs python3");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "the served document is not valid OpenAPI:\n{stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert_eq!(stdout.trim(), "valid OpenAPI 3.1.0");
    server.stop().await;
}

/// The OpenAPI document `server` serves, saved in its data directory.
async fn served_openapi(server: &TestServer) -> std::path::PathBuf {
    let url = format!("http://{}/api/v1/openapi.json", server.http.expect("REST"));
    let answer = reqwest::get(&url).await.expect("answers");
    assert_eq!(answer.status(), StatusCode::OK);
    let text = answer.text().await.expect("a body");
    let file = server.data_dir().join("openapi.json");
    std::fs::write(&file, &text).expect("writes");
    file
}

fn python_script(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/python")
        .join(name)
}

/// A client generated from the served document by `openapi-python-client` (what "generated
/// clients break" meant) reads a real server's answers: health, presets, a recorded session in
/// the listing, its detail, samples and a comparison, the questionnaires, and a 404 problem.
/// Its models refuse an answer that lacks a field the document calls required.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_generated_from_the_openapi_document_reads_the_servers_answers() {
    if !common::python_has(
        "openapi_python_client, httpx, attrs",
        "openapi-python-client",
    ) {
        return;
    }
    let server = TestServer::builder("rest-openapi-client")
        .http()
        .start()
        .await;
    let file = served_openapi(&server).await;
    let package = server.data_dir().join("generated");
    let generated = std::process::Command::new("openapi-python-client")
        .args(["generate", "--meta", "none", "--path"])
        .arg(&file)
        .arg("--output-path")
        .arg(package.join("motion_rest"))
        .output()
        .expect("runs openapi-python-client");
    let warnings = String::from_utf8_lossy(&generated.stdout).to_string()
        + &String::from_utf8_lossy(&generated.stderr);
    assert!(generated.status.success(), "generation failed:\n{warnings}");
    assert!(
        !warnings.to_lowercase().contains("warning"),
        "the generator skipped part of the document:\n{warnings}"
    );

    let id = fly(&server, "P1", true, 400).await;
    let base = format!("http://{}", server.http.expect("REST"));
    let http = reqwest::Client::new();
    let mut ended = false;
    for _ in 0..500 {
        let (_, session) = get_json(&http, &format!("{base}/api/v1/sessions/{id}")).await;
        if session["phase"] == "PARKED" {
            ended = true;
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    assert!(ended, "session {id} parked");

    let output = std::process::Command::new("python3")
        .arg(python_script("generated_client.py"))
        .arg(&package)
        .arg(&base)
        .arg(&id)
        .output()
        .expect("runs python3");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "the generated client failed:\n{stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert_eq!(
        stdout.lines().last(),
        Some("generated client ok: 9 operations"),
        "{stdout}"
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pages_walk_a_long_list_with_no_duplicates_or_gaps() {
    let dir = common::TempDir::new("rest-pages");
    let store = Store::open(&dir.0).await.expect("opens");
    let mut inserted = Vec::new();
    for i in 0..137 {
        let row = motion_server::session_store::SessionRow {
            id: format!("session-{i:03}"),
            created_at: motion_server::session_store::now_rfc3339(),
            ended_at: None,
            cueing_config: String::new(),
            platform_config: String::new(),
            labels: motion_server::session_store::Labels {
                pilot: if i % 2 == 0 { "even" } else { "odd" }.into(),
                ..Default::default()
            },
            phase: motion_server::session_core::Phase::Parked,
            end_reason: None,
            sample_count: 0,
            rejected_count: 0,
            fidelity_report: None,
            recording_path: None,
            parent_session_id: None,
            run_id: None,
        };
        store.insert(&row).await.expect("inserted");
        inserted.push(row.id);
    }
    let registry = Arc::new(Registry::new(store, &dir.0));
    let router = motion_server::http::router(registry, None, loopback(), None);
    for (filter, expected) in [
        ("", inserted.clone()),
        (
            "&pilot=odd",
            inserted
                .iter()
                .filter(|id| id.ends_with(['1', '3', '5', '7', '9']))
                .cloned()
                .collect(),
        ),
    ] {
        let mut seen = Vec::new();
        let mut uri = format!("/api/v1/sessions?limit=20{filter}");
        let mut pages = 0;
        loop {
            let page = get(&router, &uri).await.json();
            pages += 1;
            let sessions = page["sessions"].as_array().expect("list");
            assert!(sessions.len() <= 20);
            seen.extend(
                sessions
                    .iter()
                    .map(|s| s["id"].as_str().expect("id").to_owned()),
            );
            match page["next_cursor"].as_str() {
                Some(cursor) => uri = format!("/api/v1/sessions?limit=20{filter}&cursor={cursor}"),
                None => break,
            }
        }
        let mut newest_first = expected.clone();
        newest_first.reverse();
        assert_eq!(seen, newest_first, "filter `{filter}`");
        assert_eq!(pages, expected.len().div_ceil(20));
    }
    // A server not on Zenoh has no lab to list.
    let lab = get(&router, "/api/v1/sessions?scope=network").await;
    assert_eq!(lab.status, StatusCode::CONFLICT);
    assert!(
        lab.json()["detail"]
            .as_str()
            .is_some_and(|d| d.contains("not on Zenoh"))
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_a_token_rest_and_grpc_require_it_over_real_sockets() {
    const TOKEN: &str = "a-long-shared-secret-1234";
    let server = TestServer::builder("rest-auth")
        .http()
        .token(TOKEN)
        .start()
        .await;
    let base = format!("http://{}", server.http.expect("REST"));
    let http = reqwest::Client::new();
    let sessions = format!("{base}/api/v1/sessions");
    let refused = http.get(&sessions).send().await.expect("answers");
    assert_eq!(refused.status(), StatusCode::UNAUTHORIZED);
    assert_eq!(refused.headers()[header::WWW_AUTHENTICATE], "Bearer");
    assert_eq!(
        refused.headers()[header::CONTENT_TYPE],
        "application/problem+json"
    );
    let problem: Value = refused.json().await.expect("a problem");
    assert_eq!(
        problem["detail"],
        "this server requires `authorization: Bearer <token>` (the server's --auth-token)"
    );
    let wrong = http
        .get(&sessions)
        .bearer_auth("a-long-shared-secret-1235")
        .send()
        .await
        .expect("answers");
    assert_eq!(wrong.status(), StatusCode::UNAUTHORIZED);
    let open = http
        .get(format!("{base}/api/v1/health"))
        .send()
        .await
        .expect("answers");
    assert_eq!(open.status(), StatusCode::OK, "health probes need no token");

    // gRPC: refused without the token, served with it.
    let mut anonymous = motion_client::Client::connect(server.url())
        .await
        .expect("connects");
    let status = anonymous
        .open(v1::OpenSessionRequest::default())
        .await
        .expect_err("refused")
        .status()
        .expect("a status")
        .clone();
    assert_eq!(status.code(), tonic::Code::Unauthenticated);
    let id = fly(&server, "P1", true, 200).await;
    let listed: Value = http
        .get(&sessions)
        .bearer_auth(TOKEN)
        .send()
        .await
        .expect("answers")
        .json()
        .await
        .expect("JSON");
    assert_eq!(listed["sessions"][0]["id"], id.as_str());
    server.stop().await;

    // Without a token both are open (the router tests above run that way too).
    let server = TestServer::builder("rest-no-auth").http().start().await;
    let base = format!("http://{}", server.http.expect("REST"));
    let listed = http
        .get(format!("{base}/api/v1/sessions"))
        .send()
        .await
        .expect("answers");
    assert_eq!(listed.status(), StatusCode::OK);
    server.stop().await;
}

/// GET `url` over a real socket: its status and JSON body.
async fn get_json(http: &reqwest::Client, url: &str) -> (StatusCode, Value) {
    let answer = http.get(url).send().await.expect("answers");
    let status = answer.status();
    let text = answer.text().await.expect("a body");
    let body = serde_json::from_str(&text).unwrap_or_else(|e| panic!("not JSON ({e}): {text}"));
    (status, body)
}

/// The ids of a listing's rows.
fn ids_of(page: &Value) -> Vec<String> {
    page["sessions"]
        .as_array()
        .expect("a list")
        .iter()
        .map(|s| s["id"].as_str().expect("id").to_owned())
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_listing_shows_running_sessions_live_and_newest_first_by_creation() {
    let server = TestServer::builder("rest-live-listing")
        .http()
        .start()
        .await;
    let base = format!("http://{}/api/v1", server.http.expect("REST"));
    let http = reqwest::Client::new();
    let mut client = server.connection("grpc").await;

    // One after the other: the calls' order is the order of creation.
    let mut one_by_one = Vec::new();
    for _ in 0..3 {
        one_by_one.push(common::open_default(&mut client).await.session_id);
    }
    // Several at once, recorded and not: creating a recording takes a while, creating none does
    // not, so the rows of a batch reach the database in another order than they were created.
    let mut at_once = Vec::new();
    for _ in 0..4 {
        let batch = (0..6).map(|i| {
            let url = server.url();
            async move {
                let mut c = motion_client::Client::connect(url).await.expect("connects");
                let request = v1::OpenSessionRequest {
                    record: Some(i % 2 == 0),
                    ..open_request("moog-mb-e", "stewart-utias")
                };
                c.open(request).await.expect("opens").session_id
            }
        });
        at_once.extend(futures::future::join_all(batch).await);
    }
    // The last one opened runs: streamed past its engagement, and still streaming.
    let running = client
        .open(v1::OpenSessionRequest {
            engage_time_s: Some(0.5),
            watchdog_timeout_ms: 10_000,
            ..open_request("moog-mb-e", "stewart-utias")
        })
        .await
        .expect("opens")
        .session_id;
    let states: Vec<_> = motion_client::maneuver::read(&common::maneuver("b737_landing.csv"))
        .expect("reads")
        .into_iter()
        .take(300)
        .collect();
    let (tx, mut commands) = client.stream(&running).await.expect("streams");
    for state in states {
        tx.send(state).await.expect("sends");
        commands
            .message()
            .await
            .expect("a command")
            .expect("still running");
    }

    // Its row in the listing is what GET /sessions/{id} shows: live, not the row stored at open.
    let (status, shown) = get_json(&http, &format!("{base}/sessions/{running}")).await;
    assert_eq!(status, StatusCode::OK);
    let (status, listed) = get_json(&http, &format!("{base}/sessions")).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(shown["phase"], "ACTIVE", "{shown}");
    assert_eq!(shown["sample_count"], 300, "{shown}");
    let row = listed["sessions"]
        .as_array()
        .expect("a list")
        .iter()
        .find(|s| s["id"] == running.as_str())
        .expect("the running session is listed");
    for field in [
        "phase",
        "sample_count",
        "rejected_count",
        "created_at",
        "ended_at",
        "labels",
        "recorded",
    ] {
        assert_eq!(
            row[field], shown[field],
            "{field} of the running session: listed vs GET /sessions/{{id}}"
        );
    }

    // Newest first by creation: the running session (opened last), the batches, then the three
    // opened one by one in the reverse order of their calls.
    let ids = ids_of(&listed);
    let mut every: Vec<String> = one_by_one.iter().chain(&at_once).cloned().collect();
    every.push(running.clone());
    assert_eq!(
        ids.iter().collect::<BTreeSet<_>>(),
        every.iter().collect::<BTreeSet<_>>(),
        "every session once"
    );
    assert_eq!(ids.len(), every.len());
    let rows = listed["sessions"].as_array().expect("a list");
    for pair in rows.windows(2) {
        let (newer, older) = (&pair[0], &pair[1]);
        assert!(
            newer["created_at"].as_str() >= older["created_at"].as_str(),
            "{} (created {}) is listed before {} (created {})",
            newer["id"],
            newer["created_at"],
            older["id"],
            older["created_at"]
        );
    }
    assert_eq!(ids[0], running);
    let mut oldest: Vec<String> = one_by_one.clone();
    oldest.reverse();
    assert_eq!(ids[ids.len() - 3..], oldest[..]);
    // Each session's creation time in the listing is the one GET /sessions/{id} shows.
    for s in rows {
        let id = s["id"].as_str().expect("id");
        let (_, one) = get_json(&http, &format!("{base}/sessions/{id}")).await;
        assert_eq!(s["created_at"], one["created_at"], "{id}");
    }

    // Pages of 4 (5 with a filter) walk the same list, every session once.
    for (filter, expected) in [("", ids.clone()), ("&phase=ENGAGING", ids[1..].to_vec())] {
        let mut walked = Vec::new();
        let mut url = format!("{base}/sessions?limit=4{filter}");
        loop {
            let (status, page) = get_json(&http, &url).await;
            assert_eq!(status, StatusCode::OK, "{page}");
            let on_page = ids_of(&page);
            assert!(on_page.len() <= 4);
            walked.extend(on_page);
            match page["next_cursor"].as_str() {
                Some(cursor) => url = format!("{base}/sessions?limit=4{filter}&cursor={cursor}"),
                None => break,
            }
        }
        assert_eq!(walked, expected, "filter `{filter}`");
    }
    // A phase filter agrees with the phase rows show.
    let (_, active) = get_json(&http, &format!("{base}/sessions?phase=active")).await;
    assert_eq!(ids_of(&active), [running.as_str()]);
    assert_eq!(active["sessions"][0]["sample_count"], 300);

    drop(tx);
    while let Ok(Some(_)) = commands.message().await {}
    let (_, ended) = get_json(&http, &format!("{base}/sessions?limit=1")).await;
    assert_eq!(ended["sessions"][0]["id"], running.as_str());
    assert_eq!(ended["sessions"][0]["phase"], "PARKED");
    assert_eq!(ended["sessions"][0]["sample_count"], 300);
    server.stop().await;
}

/// `grpc.health.v1` messages, for a check without the generated client.
#[derive(Clone, PartialEq, prost::Message)]
struct HealthCheckRequest {
    #[prost(string, tag = "1")]
    service: String,
}

#[derive(Clone, PartialEq, prost::Message)]
struct HealthCheckResponse {
    #[prost(int32, tag = "1")]
    status: i32,
}

/// `grpc.health.v1.HealthCheckResponse.ServingStatus.SERVING`.
const SERVING: i32 = 1;
/// `… NOT_SERVING`.
const NOT_SERVING: i32 = 2;

/// A protobuf codec of one request and one response type.
struct Protobuf<E, D>(std::marker::PhantomData<(E, D)>);

struct ProtobufEncoder<E>(std::marker::PhantomData<E>);
struct ProtobufDecoder<D>(std::marker::PhantomData<D>);

impl<E: prost::Message + Send + 'static, D: prost::Message + Default + Send + 'static>
    tonic::codec::Codec for Protobuf<E, D>
{
    type Encode = E;
    type Decode = D;
    type Encoder = ProtobufEncoder<E>;
    type Decoder = ProtobufDecoder<D>;

    fn encoder(&mut self) -> Self::Encoder {
        ProtobufEncoder(std::marker::PhantomData)
    }

    fn decoder(&mut self) -> Self::Decoder {
        ProtobufDecoder(std::marker::PhantomData)
    }
}

impl<E: prost::Message> tonic::codec::Encoder for ProtobufEncoder<E> {
    type Item = E;
    type Error = tonic::Status;

    fn encode(
        &mut self,
        item: E,
        dst: &mut tonic::codec::EncodeBuf<'_>,
    ) -> Result<(), tonic::Status> {
        item.encode(dst)
            .map_err(|e| tonic::Status::internal(e.to_string()))
    }
}

impl<D: prost::Message + Default> tonic::codec::Decoder for ProtobufDecoder<D> {
    type Item = D;
    type Error = tonic::Status;

    fn decode(
        &mut self,
        src: &mut tonic::codec::DecodeBuf<'_>,
    ) -> Result<Option<D>, tonic::Status> {
        D::decode(src)
            .map(Some)
            .map_err(|e| tonic::Status::internal(e.to_string()))
    }
}

/// What the server's gRPC health service says of `service`.
async fn grpc_health(server: &TestServer, service: &str) -> i32 {
    let channel = tonic::transport::Channel::from_shared(server.url())
        .expect("a URL")
        .connect()
        .await
        .expect("connects");
    let mut grpc = tonic::client::Grpc::new(channel);
    grpc.ready().await.expect("ready");
    let answer: tonic::Response<HealthCheckResponse> = grpc
        .unary(
            tonic::Request::new(HealthCheckRequest {
                service: service.to_owned(),
            }),
            axum::http::uri::PathAndQuery::from_static("/grpc.health.v1.Health/Check"),
            Protobuf::<HealthCheckRequest, HealthCheckResponse>(std::marker::PhantomData),
        )
        .await
        .expect("a health answer");
    answer.into_inner().status
}

/// How a test made a directory unusable, to undo it.
enum Broken {
    /// Mode 0o500 (an ordinary user cannot write in it).
    ReadOnly,
    /// Moved aside and replaced by a regular file (root writes through any mode).
    File(std::path::PathBuf),
}

/// Makes the directory `dir` unusable for new files: read-only, or, for a user that writes
/// through modes (root), a regular file in its place.
fn make_unusable(dir: &std::path::Path) -> Broken {
    use std::os::unix::fs::PermissionsExt as _;
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o500)).expect("chmod");
    let probe = dir.join("can-i-write");
    if std::fs::write(&probe, b"x").is_err() {
        return Broken::ReadOnly;
    }
    let _ = std::fs::remove_file(&probe);
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    let aside = dir.with_extension("aside");
    std::fs::rename(dir, &aside).expect("moves the directory aside");
    std::fs::write(dir, b"not a directory").expect("a file in its place");
    Broken::File(aside)
}

fn make_usable(dir: &std::path::Path, broken: Broken) {
    use std::os::unix::fs::PermissionsExt as _;
    match broken {
        Broken::ReadOnly => {
            std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o755)).expect("chmod")
        }
        Broken::File(aside) => {
            std::fs::remove_file(dir).expect("removes the file");
            std::fs::rename(aside, dir).expect("moves the directory back");
        }
    }
}

/// Polls `check` every 50 ms for 10 s until it holds; false if it never did.
async fn eventually<F: Future<Output = bool>>(mut check: impl FnMut() -> F) -> bool {
    for _ in 0..200 {
        if check().await {
            return true;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    false
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_reflects_storage_that_cannot_take_sessions_and_its_recovery() {
    const SERVICE: &str = "motion.v1.MotionCueing";
    let server = TestServer::builder("rest-health-storage")
        .http()
        .start()
        .await;
    let url = format!("http://{}/api/v1/health", server.http.expect("REST"));
    let http = reqwest::Client::new();
    let mut client = server.connection("grpc").await;

    let (status, health) = get_json(&http, &url).await;
    assert_eq!(status, StatusCode::OK, "{health}");
    assert_eq!(health["status"], "ok");
    assert_eq!(health["storage"]["ok"], true, "{health}");
    assert_eq!(grpc_health(&server, SERVICE).await, SERVING);

    // Recordings cannot be created: sessions cannot open.
    let recordings = server.data_dir().join("recordings");
    std::fs::create_dir_all(&recordings).expect("the recordings directory");
    let broken = make_unusable(&recordings);
    let refused = client
        .open(open_request("moog-mb-e", "stewart-utias"))
        .await
        .expect_err("no session opens without a place for its recording");
    assert_eq!(
        refused.status().expect("a status").code(),
        tonic::Code::Internal,
        "{refused}"
    );
    let mut last = Value::Null;
    let mut degraded = false;
    for _ in 0..200 {
        let (status, health) = get_json(&http, &url).await;
        last = health;
        if status == StatusCode::SERVICE_UNAVAILABLE {
            degraded = true;
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    assert!(degraded, "health stays {last}");
    assert_eq!(last["status"], "degraded");
    assert_eq!(last["storage"]["ok"], false);
    let reason = last["storage"]["error"].as_str().expect("a reason");
    assert!(reason.contains("recordings"), "{reason}");
    for field in ["version", "sessions_running", "refused_foreign"] {
        assert!(!last[field].is_null(), "{field} is still there: {last}");
    }
    assert!(
        eventually(|| async { grpc_health(&server, SERVICE).await == NOT_SERVING }).await,
        "gRPC health stays SERVING"
    );

    // Repaired: healthy again, and sessions open.
    make_usable(&recordings, broken);
    assert!(
        eventually(|| async { get_json(&http, &url).await.0 == StatusCode::OK }).await,
        "health stays degraded"
    );
    let (_, health) = get_json(&http, &url).await;
    assert_eq!(health["status"], "ok");
    assert_eq!(health["storage"]["ok"], true, "{health}");
    assert!(health["storage"]["error"].is_null(), "{health}");
    assert!(
        eventually(|| async { grpc_health(&server, SERVICE).await == SERVING }).await,
        "gRPC health stays NOT_SERVING"
    );
    let opened = common::open_default(&mut client).await;
    client.close(&opened.session_id).await.expect("closes");
    server.stop().await;
}

/// A tuning job over REST: started on one ended session, held out on another, followed to its
/// end; the tuned TOML it gives validates, and the comparison covers the held-out session.
/// Unknown sessions, bad parameters and unknown jobs get their problems.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_tuning_job_runs_on_ended_sessions_and_gives_a_valid_configuration() {
    let server = TestServer::builder("rest-tuning").http().start().await;
    let base = format!("http://{}/api/v1", server.http.expect("REST"));
    let http = reqwest::Client::new();
    let tuned_on = fly(&server, "P1", true, 600).await;
    let held_out = fly(&server, "P2", true, 600).await;
    for id in [&tuned_on, &held_out] {
        let mut ended = false;
        for _ in 0..500 {
            let (_, s) = get_json(&http, &format!("{base}/sessions/{id}")).await;
            if !s["ended_at"].is_null() {
                ended = true;
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        }
        assert!(ended, "session {id} ended");
    }
    let post = |body: Value| {
        let http = http.clone();
        let url = format!("{base}/tuning");
        async move {
            let answer = http.post(url).json(&body).send().await.expect("answers");
            let status = answer.status();
            (status, answer.json::<Value>().await.expect("JSON"))
        }
    };
    let (status, problem) =
        post(json!({"cueing": {"preset": "moog-mb-e"}, "sessions": ["nope"]})).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{problem}");
    let (status, problem) = post(json!({
        "cueing": {"preset": "moog-mb-e"}, "sessions": [tuned_on], "parameters": ["scale"]
    }))
    .await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{problem}");
    assert!(
        problem["detail"]
            .as_str()
            .is_some_and(|d| d.starts_with("parameters[0]: parameter `scale`")),
        "{problem}"
    );
    let (status, problem) = post(json!({
        "cueing": {"preset": "moog-mb-e"}, "sessions": [tuned_on], "search": "annealing"
    }))
    .await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{problem}");
    assert!(
        problem["detail"]
            .as_str()
            .is_some_and(|d| d.starts_with("search: \"annealing\" is not a search method")),
        "{problem}"
    );
    let (status, started) = post(json!({
        "cueing": {"preset": "classical-third-order"},
        "platform": {"preset": "stewart-utias"},
        "sessions": [tuned_on],
        "held_out": [held_out],
        "parameters": ["translational.scale[0]=0.1..1", "rotational.scale[1]=0.1..1"],
        "evaluations": 8,
        "search": "nelder-mead",
        "seed": 5,
        "max_limited_share": 0.05
    }))
    .await;
    assert_eq!(status, StatusCode::ACCEPTED, "{started}");
    let location = started["location"].as_str().expect("a location").to_owned();
    let mut job = Value::Null;
    for _ in 0..600 {
        let (status, j) = get_json(
            &http,
            &format!("http://{}{location}", server.http.expect("REST")),
        )
        .await;
        assert_eq!(status, StatusCode::OK, "{j}");
        job = j;
        if job["status"] != "running" {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
    assert_eq!(job["status"], "done", "{job}");
    assert_eq!(job["evaluations_total"], 8);
    assert_eq!(job["evaluations_done"], 8);
    let toml = job["cueing_toml"].as_str().expect("the tuned TOML");
    motion_cueing::CueingConfig::from_toml(toml).expect("the tuned TOML validates");
    assert!(toml.starts_with(
        "# Tuned by `motion-server tune` from classical-third-order (seed 5, nelder-mead, 8 \
         evaluations)"
    ));
    assert_eq!(job["report"]["search"], "nelder-mead");
    assert_eq!(
        job["report"]["held_out"]["tuned"]["per_maneuver"][0]["maneuver"],
        held_out.as_str()
    );
    assert!(
        job["report"]["tuned"]["largest_limited_fraction"]
            .as_f64()
            .expect("a number")
            <= 0.05
    );
    let (status, _) = get_json(&http, &format!("{base}/tuning/no-such-job")).await;
    assert_eq!(status, StatusCode::NOT_FOUND);

    // One job at a time: a second is refused while a long one runs; DELETE stops it.
    let long = json!({
        "cueing": {"preset": "moog-mb-e"}, "sessions": [tuned_on], "evaluations": 2000
    });
    let (status, started) = post(long.clone()).await;
    assert_eq!(status, StatusCode::ACCEPTED, "{started}");
    let (status, problem) = post(long).await;
    assert_eq!(status, StatusCode::CONFLICT, "{problem}");
    let url = format!(
        "http://{}{}",
        server.http.expect("REST"),
        started["location"].as_str().expect("location")
    );
    let stopped = http.delete(&url).send().await.expect("answers");
    assert_eq!(stopped.status(), StatusCode::OK);
    let mut job = Value::Null;
    for _ in 0..300 {
        job = get_json(&http, &url).await.1;
        if job["status"] != "running" {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
    assert_eq!(job["status"], "stopped", "{job}");
    assert!(
        job["evaluations_done"].as_u64().expect("a count") < 2000,
        "{job}"
    );
    server.stop().await;
}
