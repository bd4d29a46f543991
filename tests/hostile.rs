//! A second, hostile client on the same network, against real servers on 127.0.0.1: it floods
//! wildcard keys, learns session ids from the command keys, injects, replays and forges states,
//! ends streams, closes sessions, forges commands and ends toward the clients and withdraws
//! copies of liveliness tokens (the clients' and the server's). None of it may touch a
//! session it did not open: the sessions' commands stay bit-identical to the offline replay, they
//! count no rejection, and the server counts what it refused. Two layers are tried: the session
//! keys alone (Zenoh's access control left open, as behind a router that lets clients see each
//! other), and the server's own access control on top (what a client cannot even send).

mod common;

use std::time::Duration;

use common::{
    TestServer, csv_of, drive_lockstep, maneuver, open_default, open_request, raw_session,
    replay_csv,
};
use motion_client::{maneuver as read_maneuver, v1};
use motion_proto::keys;
use motion_proto::proof::{SESSION_KEY_METADATA, SessionKey, What};
use prost::Message as _;
use zenoh::handlers::FifoChannel;

/// `refused_foreign` from the server's health resource.
async fn refused_foreign(server: &TestServer) -> u64 {
    let url = format!("http://{}/api/v1/health", server.http.expect("a REST API"));
    let health: serde_json::Value = reqwest::get(url)
        .await
        .expect("health")
        .json()
        .await
        .expect("json");
    health["refused_foreign"].as_u64().expect("a count")
}

/// Everything an attacker on the Zenoh network can do to two sessions driven in lock step.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_hostile_zenoh_client_cannot_park_steer_end_or_close_sessions_it_did_not_open() {
    let server = TestServer::builder("hostile-zenoh")
        .zenoh_config(common::open_access_control)
        .http()
        .start()
        .await;
    let endpoint = server.zenoh.clone().expect("zenoh");
    let attacker = raw_session(&endpoint).await;
    // What an observer of the network sees: every session's commands, states and tokens.
    let seen_commands = attacker
        .declare_subscriber("motion/v1/session/*/command")
        .with(FifoChannel::new(100_000))
        .await
        .expect("subscribes");
    let seen_states = attacker
        .declare_subscriber("motion/v1/session/*/state")
        .with(FifoChannel::new(100_000))
        .await
        .expect("subscribes");
    let seen_tokens = attacker
        .liveliness()
        .declare_subscriber("motion/v1/live/client/**")
        .history(true)
        .with(FifoChannel::new(64))
        .await
        .expect("subscribes");
    let before = refused_foreign(&server).await;

    let input = maneuver("b747_turbulence.csv");
    let states = read_maneuver::read(&input).expect("reads");
    let mut drivers = Vec::new();
    for _ in 0..2 {
        let mut client = server.connection("zenoh").await;
        let states = states.clone();
        drivers.push(tokio::spawn(async move {
            let opened = open_default(&mut client).await;
            let id = opened.session_id.clone();
            let streamed = drive_lockstep(&mut client, &id, &states).await;
            let info = client.close(&id).await.expect("its own client closes it");
            (streamed, info)
        }));
    }

    // The attacker learns the ids from the commands, and a proven state and the tokens from the
    // network.
    let mut ids = Vec::new();
    while ids.len() < 2 {
        let sample = tokio::time::timeout(Duration::from_secs(20), seen_commands.recv_async())
            .await
            .expect("commands flow")
            .expect("sample");
        let id = keys::session_of(sample.key_expr().as_str())
            .expect("a session key")
            .to_owned();
        if !ids.contains(&id) {
            ids.push(id);
        }
    }
    let captured = tokio::time::timeout(Duration::from_secs(20), seen_states.recv_async())
        .await
        .expect("states flow")
        .expect("sample");
    let token = tokio::time::timeout(Duration::from_secs(20), seen_tokens.recv_async())
        .await
        .expect("tokens are seen")
        .expect("sample");
    let victim = ids[0].clone();
    let mut sent_on_exact_keys = 0u64;
    let garbage = motion_client::vehicle_state(1_000_000, 1.0e6, [f64::NAN, 0.0, 0.0], [0.0; 3])
        .encode_to_vec();
    let plausible =
        motion_client::vehicle_state(1, 0.005, [30.0, 0.0, -9.81], [0.0; 3]).encode_to_vec();
    for _ in 0..20 {
        // Wildcards reach every session's subscriber.
        attacker
            .put("motion/v1/session/*/state", garbage.clone())
            .await
            .expect("puts");
        attacker
            .delete("motion/v1/session/*/state")
            .await
            .expect("deletes");
        for id in &ids {
            // No proof, a forged one, another session's proof, the captured one again.
            attacker
                .put(keys::state(id), plausible.clone())
                .await
                .expect("puts");
            let forged =
                SessionKey::from_bytes([7; 32]).prove(What::State, id, 1 << 40, &plausible);
            attacker
                .put(keys::state(id), plausible.clone())
                .attachment(forged.to_vec())
                .await
                .expect("puts");
            let mut replayed =
                attacker.put(captured.key_expr().clone(), captured.payload().clone());
            if let Some(proof) = captured.attachment() {
                replayed = replayed.attachment(proof.clone());
            }
            replayed.await.expect("puts");
            attacker.delete(keys::state(id)).await.expect("deletes");
            sent_on_exact_keys += 4;
            // The clients' side: a forged command and a forged end on the command key, which a
            // client must not take for the server's.
            let forged_command = v1::PlatformCommand {
                seq: 1,
                time_s: 0.005,
                phase: v1::Phase::Active as i32,
                pose: Some(v1::Dof6 {
                    x: 0.5,
                    ..Default::default()
                }),
                ..Default::default()
            };
            attacker
                .put(keys::command(id), forged_command.encode_to_vec())
                .await
                .expect("puts");
            let fake_end = v1::SessionEnded::default().encode_to_vec();
            let mut attachment = vec![0u8; motion_proto::proof::PROOF_LEN];
            attachment.extend_from_slice(&fake_end);
            attacker
                .delete(keys::command(id))
                .attachment(attachment)
                .await
                .expect("deletes");
        }
    }
    // A copy of each server liveliness token, declared and withdrawn: the clients must not take
    // the session for lost.
    for id in &ids {
        let copy = attacker
            .liveliness()
            .declare_token(keys::live_session(id))
            .await
            .expect("declares");
        tokio::time::sleep(Duration::from_millis(20)).await;
        copy.undeclare().await.expect("withdraws");
    }
    // Close without a proof: refused, and named.
    let replies = attacker
        .get(keys::close(&victim))
        .target(zenoh::query::QueryTarget::All)
        .timeout(Duration::from_secs(10))
        .await
        .expect("queries");
    let reply = replies.recv_async().await.expect("a reply");
    let error = reply.result().expect_err("refused");
    let error = v1::ServiceError::decode(error.payload().to_bytes().as_ref()).expect("decodes");
    assert_eq!(
        error.code,
        tonic::Code::PermissionDenied as i32,
        "{}",
        error.message
    );
    assert!(
        error.message.contains("only the client that opened"),
        "{}",
        error.message
    );
    // A copy of a client's token, declared and withdrawn.
    let copy = attacker
        .liveliness()
        .declare_token(token.key_expr().clone())
        .await
        .expect("declares");
    tokio::time::sleep(Duration::from_millis(50)).await;
    copy.undeclare().await.expect("withdraws");
    // The attack happened while the sessions ran (else it proved nothing).
    let mut observer = server.connection("zenoh").await;
    for id in &ids {
        let info = observer.get(id).await.expect("info");
        assert!(
            info.ended_at.is_empty(),
            "session {id} still runs after the attack"
        );
    }

    let input_csv = replay_csv(&input, "moog-mb-e", "stewart-utias");
    for driver in drivers {
        let (streamed, info) = driver.await.expect("driver");
        assert!(
            streamed.end.is_ok(),
            "the stream ends as its client asked: {:?}",
            streamed.end
        );
        assert!(
            csv_of(&streamed.answers) == input_csv,
            "every command equals the offline replay"
        );
        assert_eq!(info.rejected_count, 0, "nothing the attacker sent counted");
        assert_eq!(info.sample_count, states.len() as u64);
        assert_eq!(info.end_reason, "the client ended its stream");
    }
    let refused = refused_foreign(&server).await - before;
    // Every message on an exact key, each wildcard put and delete (20 of each, reaching at least
    // one running session's subscriber) and the close query.
    let expected = sent_on_exact_keys + 40 + 1;
    assert!(
        refused >= expected,
        "refused {refused} of at least {expected} foreign messages"
    );
    attacker.close().await.expect("closes");
}

/// With the server's own access control, a client on the Zenoh network sees no other client's
/// states or tokens, cannot serve as the server (its queryables get no query, its replies reach
/// no one), and what it puts on command keys or declares as a session's token reaches no one,
/// while a monitor still receives every session's commands (sealed: with the session's key they
/// prove to be the server's, each one).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_servers_access_control_keeps_a_zenoh_client_to_its_own_part() {
    let server = TestServer::builder("hostile-zenoh-acl")
        .zenoh()
        .http()
        .start()
        .await;
    let endpoint = server.zenoh.clone().expect("zenoh");
    let attacker = raw_session(&endpoint).await;
    // Its eyes in a session of their own (a session gets its own puts whatever the network).
    let spy = raw_session(&endpoint).await;
    let everything = spy
        .declare_subscriber("**")
        .with(FifoChannel::new(100_000))
        .await
        .expect("subscribes");
    let states_seen = spy
        .declare_subscriber("motion/v1/session/*/state")
        .with(FifoChannel::new(100_000))
        .await
        .expect("subscribes");
    let tokens_seen = spy
        .liveliness()
        .declare_subscriber("motion/v1/live/**")
        .history(true)
        .with(FifoChannel::new(1024))
        .await
        .expect("subscribes");
    // Queryables that would answer opens and infos as a server would.
    let served = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let mut fakes = Vec::new();
    for key in [keys::OPEN, keys::ANY_INFO, keys::ANY_CLOSE] {
        let served = std::sync::Arc::clone(&served);
        fakes.push(
            attacker
                .declare_queryable(key)
                .complete(true)
                .callback(move |query| {
                    served.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let _ = zenoh::Wait::wait(query.reply(query.key_expr().clone(), "forged"));
                })
                .await
                .expect("declares"),
        );
    }
    // A monitor (with no key of its own) receives every session's commands.
    let observer = raw_session(&endpoint).await;
    let monitored = observer
        .declare_subscriber(keys::ALL_COMMANDS)
        .with(FifoChannel::new(100_000))
        .await
        .expect("subscribes");
    tokio::time::sleep(Duration::from_millis(200)).await;

    let states = read_maneuver::read(&maneuver("b747_turbulence.csv")).expect("reads");
    let mut client = server.connection("zenoh").await;
    let opened = open_default(&mut client).await;
    let id = opened.session_id.clone();
    let key = SessionKey::from_hex(&opened.session_key).expect("a key");
    // What the attacker sends toward the client: a command, an end, a session token.
    let forged_command = v1::PlatformCommand {
        seq: 1,
        time_s: 0.005,
        phase: v1::Phase::Active as i32,
        ..Default::default()
    };
    for _ in 0..20 {
        attacker
            .put(keys::command(&id), forged_command.encode_to_vec())
            .await
            .expect("puts");
    }
    let fake_token = attacker
        .liveliness()
        .declare_token(keys::live_session("a-session-of-the-attackers"))
        .await
        .expect("declares");
    let streamed = drive_lockstep(&mut client, &id, &states[..400]).await;
    assert!(streamed.end.is_ok(), "{:?}", streamed.end);
    // The server's, and only the server's, answer to a query every queryable gets.
    let replies = observer
        .get(keys::info(&id))
        .target(zenoh::query::QueryTarget::All)
        .timeout(Duration::from_secs(5))
        .await
        .expect("queries");
    let mut answers = 0;
    while let Ok(reply) = replies.recv_async().await {
        let sample = reply.result().expect("the server answers with the session");
        v1::SessionInfo::decode(sample.payload().to_bytes().as_ref())
            .expect("a SessionInfo, not the attacker's reply");
        answers += 1;
    }
    assert_eq!(answers, 1, "one server, one answer");
    let sessions = observer
        .liveliness()
        .get(keys::LIVE_SESSIONS)
        .timeout(Duration::from_secs(2))
        .await
        .expect("asks");
    while let Ok(reply) = sessions.recv_async().await {
        let token = reply.result().expect("a token");
        assert_eq!(
            token.key_expr().as_str(),
            keys::live_session(&id),
            "only the server holds session tokens"
        );
    }
    fake_token.undeclare().await.expect("withdraws");
    let info = client.close(&id).await.expect("its own client closes it");
    assert_eq!(info.sample_count, 400);
    assert_eq!(info.rejected_count, 0);
    tokio::time::sleep(Duration::from_millis(200)).await;

    assert_eq!(
        served.load(std::sync::atomic::Ordering::Relaxed),
        0,
        "no query reached the attacker's queryables"
    );
    assert!(
        states_seen.try_recv().ok().flatten().is_none(),
        "no state reached the attacker"
    );
    assert!(
        everything.try_recv().ok().flatten().is_none(),
        "`**` reaches nothing"
    );
    while let Ok(Some(token)) = tokens_seen.try_recv() {
        assert!(
            !token
                .key_expr()
                .as_str()
                .starts_with("motion/v1/live/client/"),
            "a client's token reached the attacker: {}",
            token.key_expr()
        );
    }
    // Every command the monitor saw is the server's, proven with the session's key: none of the
    // attacker's reached it (nor, then, the client).
    let mut commands = 0;
    while let Ok(Some(sample)) = monitored.try_recv() {
        let attachment = sample
            .attachment()
            .map(|a| a.to_bytes().to_vec())
            .unwrap_or_default();
        let proven = match sample.kind() {
            zenoh::sample::SampleKind::Put => key
                .check(
                    What::Command,
                    &id,
                    &sample.payload().to_bytes(),
                    &attachment,
                )
                .is_some(),
            zenoh::sample::SampleKind::Delete => {
                let (proof, ended) =
                    attachment.split_at(motion_proto::proof::PROOF_LEN.min(attachment.len()));
                key.check(What::Ended, &id, ended, proof).is_some()
            }
        };
        assert!(
            proven,
            "a command the server did not send reached a monitor"
        );
        commands += 1;
    }
    assert!(
        commands > 400,
        "the monitor read every answer and the parking ({commands})"
    );
    // A client may ask for the server's list of sessions (what its REST API lists), and it is
    // the server that answers.
    let replies = attacker
        .get(keys::LIST)
        .timeout(Duration::from_secs(10))
        .await
        .expect("asks");
    let reply = replies.recv_async().await.expect("a reply");
    let list = v1::SessionList::decode(
        reply
            .result()
            .expect("the server's list")
            .payload()
            .to_bytes()
            .as_ref(),
    )
    .expect("decodes");
    assert!(
        !list.sessions.is_empty() && !list.server.is_empty(),
        "{list:?}"
    );
    for fake in fakes {
        fake.undeclare().await.expect("withdraws");
    }
    attacker.close().await.expect("closes");
    spy.close().await.expect("closes");
    observer.close().await.expect("closes");
}

/// Over gRPC, a session's id (listed by the REST API to anyone) is not enough to stream or close
/// it: the key is.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_grpc_client_can_neither_stream_nor_close_a_session_it_did_not_open() {
    let server = TestServer::start("hostile-grpc").await;
    let mut owner = server.connection("grpc").await;
    let opened = open_default(&mut owner).await;
    let id = opened.session_id.clone();
    let mut raw = v1::motion_cueing_client::MotionCueingClient::connect(server.url())
        .await
        .expect("connects");
    let wrong_key = SessionKey::from_bytes([1; 32]).to_hex();
    for key in [None, Some(wrong_key.as_str()), Some("not-a-key")] {
        let mut request = tonic::Request::new(futures::stream::empty::<v1::VehicleState>());
        request
            .metadata_mut()
            .insert("motion-session-id", id.parse().expect("metadata"));
        if let Some(key) = key {
            request
                .metadata_mut()
                .insert(SESSION_KEY_METADATA, key.parse().expect("metadata"));
        }
        let refused = raw.stream_session(request).await.expect_err("refused");
        assert_eq!(refused.code(), tonic::Code::PermissionDenied, "{key:?}");
        assert!(
            refused.message().contains(&format!("session {id}")),
            "{}",
            refused.message()
        );
        assert!(
            !refused.message().contains(&wrong_key),
            "the key shown is not echoed"
        );
        let refused = raw
            .close_session(v1::CloseSessionRequest {
                session_id: id.clone(),
                session_key: key.unwrap_or_default().to_owned(),
            })
            .await
            .expect_err("refused");
        assert_eq!(refused.code(), tonic::Code::PermissionDenied, "{key:?}");
    }
    // A library client that did not open it is refused by the server.
    let mut other = server.client().await;
    let err = other.stream(&id).await.expect_err("not its session");
    assert_eq!(
        err.status().map(tonic::Status::code),
        Some(tonic::Code::PermissionDenied),
        "{err}"
    );
    // The owner's session is untouched: it streams and closes as if nothing happened.
    let states = read_maneuver::read(&maneuver("b747_turbulence.csv")).expect("reads");
    let streamed = drive_lockstep(&mut owner, &id, &states[..500]).await;
    assert!(streamed.end.is_ok(), "{:?}", streamed.end);
    let info = owner.close(&id).await.expect("closes");
    assert_eq!((info.sample_count, info.rejected_count), (500, 0));
    // An ended session's summary needs no key.
    let summary = raw
        .close_session(v1::CloseSessionRequest {
            session_id: id.clone(),
            session_key: String::new(),
        })
        .await
        .expect("an ended session's summary")
        .into_inner();
    assert_eq!(summary.sample_count, 500);
}

/// A web page whose name was made to resolve to 127.0.0.1 (DNS rebinding) reaches the loopback
/// server, but by a name that is not the server's: refused, reads included, token or not.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_rebinding_page_can_neither_read_nor_change_anything() {
    let server = TestServer::builder("hostile-rebinding")
        .http()
        .start()
        .await;
    let port = server.http.expect("a REST API").port();
    let base = format!("http://127.0.0.1:{port}/api/v1");
    let http = reqwest::Client::new();
    let post = |host: &str| {
        http.post(format!("{base}/campaigns"))
            .header("host", host)
            .header("origin", format!("http://{host}"))
            .json(&serde_json::json!({"name": "rebound", "questionnaire_id": 1}))
            .send()
    };
    let refused = post(&format!("attacker.example:{port}"))
        .await
        .expect("answers");
    assert_eq!(refused.status(), reqwest::StatusCode::MISDIRECTED_REQUEST);
    assert_eq!(
        refused.headers()["content-type"],
        "application/problem+json"
    );
    let detail = refused.json::<serde_json::Value>().await.expect("problem")["detail"]
        .as_str()
        .expect("detail")
        .to_owned();
    assert!(
        detail.starts_with(&format!(
            "Host `attacker.example:{port}` is not a name of this server"
        )),
        "{detail}"
    );
    let read = http
        .get(format!("{base}/campaigns"))
        .header("host", format!("attacker.example:{port}"))
        .send()
        .await
        .expect("answers");
    assert_eq!(read.status(), reqwest::StatusCode::MISDIRECTED_REQUEST);
    // The server's own names work, and nothing was stored by the refused request.
    let created = post(&format!("localhost:{port}")).await.expect("answers");
    assert_eq!(created.status(), reqwest::StatusCode::CREATED);
    let listed: serde_json::Value = http
        .get(format!("{base}/campaigns"))
        .send()
        .await
        .expect("answers")
        .json()
        .await
        .expect("json");
    assert_eq!(
        listed["campaigns"].as_array().map(Vec::len),
        Some(1),
        "{listed}"
    );
}

/// Oversized fields, bodies, URLs and ids each get a problem that names the bound, and no answer
/// echoes more than a short prefix of what was sent.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_input_gets_problems_that_name_the_bound_and_echo_nothing_long() {
    let server = TestServer::builder("hostile-bounds").http().start().await;
    let base = format!("http://{}/api/v1", server.http.expect("a REST API"));
    // A connection per request: the server closes one on which it refused a body unread (413),
    // and a pooled client would send its next request into the closed connection.
    let http = reqwest::Client::builder()
        .pool_max_idle_per_host(0)
        .build()
        .expect("a client");
    let problem = |response: reqwest::Response, status: reqwest::StatusCode| async move {
        assert_eq!(response.status(), status);
        assert_eq!(
            response.headers()["content-type"],
            "application/problem+json"
        );
        let text = response.text().await.expect("body");
        assert!(text.len() < 1_000, "a short problem: {} bytes", text.len());
        let p: serde_json::Value = serde_json::from_str(&text).expect("problem");
        p["detail"].as_str().expect("detail").to_owned()
    };
    // A 1.9 MB name: under the body limit, over the field's bound.
    let long_name = "n".repeat(1_900_000);
    let detail = problem(
        http.post(format!("{base}/campaigns"))
            .json(&serde_json::json!({"name": long_name, "questionnaire_id": 1}))
            .send()
            .await
            .expect("answers"),
        reqwest::StatusCode::BAD_REQUEST,
    )
    .await;
    assert_eq!(
        detail,
        "request body: name is 1900000 characters long, more than the 200 allowed"
    );
    let detail = problem(
        http.post(format!("{base}/campaigns"))
            .json(&serde_json::json!({"name": "ok", "description": "d".repeat(4_001), "questionnaire_id": 1}))
            .send()
            .await
            .expect("answers"),
        reqwest::StatusCode::BAD_REQUEST,
    )
    .await;
    assert!(
        detail.contains("description is 4001 characters long, more than the 4000 allowed"),
        "{detail}"
    );
    // A body over the limit.
    let detail = problem(
        http.post(format!("{base}/campaigns"))
            .header("content-type", "application/json")
            .body(format!("{{\"name\": \"{}\"}}", "n".repeat(3_000_000)))
            .send()
            .await
            .expect("answers"),
        reqwest::StatusCode::PAYLOAD_TOO_LARGE,
    )
    .await;
    assert_eq!(
        detail,
        "the request body is larger than the 2097152 bytes allowed"
    );
    // A URL over the limit.
    let detail = problem(
        http.get(format!("{base}/sessions?pilot={}", "p".repeat(20_000)))
            .send()
            .await
            .expect("answers"),
        reqwest::StatusCode::URI_TOO_LONG,
    )
    .await;
    assert!(detail.contains("more than the 8192 allowed"), "{detail}");
    // A long id: not found, quoted by a prefix.
    let detail = problem(
        http.get(format!("{base}/sessions/{}", "x".repeat(5_000)))
            .send()
            .await
            .expect("answers"),
        reqwest::StatusCode::NOT_FOUND,
    )
    .await;
    assert!(detail.len() < 700, "{} characters", detail.len());
    // A 300-digit number where a number belongs.
    let detail = problem(
        http.get(format!("{base}/sessions?limit={}", "9".repeat(300)))
            .send()
            .await
            .expect("answers"),
        reqwest::StatusCode::BAD_REQUEST,
    )
    .await;
    assert!(!detail.contains(&"9".repeat(60)), "{detail}");
    // Over gRPC, a 100,000-character id is NOT_FOUND, not a status too large to deliver.
    let mut client = server.client().await;
    let err = client.get(&"x".repeat(100_000)).await.expect_err("unknown");
    assert_eq!(
        err.status().map(tonic::Status::code),
        Some(tonic::Code::NotFound),
        "{err}"
    );
    assert!(err.to_string().len() < 200, "{err}");
    // Labels are bounded as the REST fields are.
    let err = client
        .open(v1::OpenSessionRequest {
            labels: Some(v1::SessionLabels {
                pilot: "p".repeat(10_000),
                ..Default::default()
            }),
            ..Default::default()
        })
        .await
        .expect_err("refused");
    assert_eq!(
        err.status().map(|s| (s.code(), s.message().to_owned())),
        Some((
            tonic::Code::InvalidArgument,
            "labels.pilot is 10000 characters long, more than the 200 allowed".to_owned()
        ))
    );
}

/// With a token, Zenoh too needs it: a client without it, or with another, cannot open a
/// session or put a state; with it, a session runs as in clear.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_a_token_an_unauthenticated_zenoh_client_can_neither_open_nor_put() {
    const TOKEN: &str = "zenoh-token-0123456789";
    let server = TestServer::builder("hostile-zenoh-auth")
        .zenoh()
        .http()
        .token(TOKEN)
        .start()
        .await;
    let endpoint = server.zenoh.clone().expect("zenoh");
    // The user dictionary Zenoh read when it opened (owner-only while it existed) is gone.
    assert!(
        !server
            .data_dir()
            .join(motion_server::zenoh::CREDENTIALS_FILE)
            .exists(),
        "the token does not stay on disk"
    );
    // The authenticated client works.
    let mut client = server.connection("zenoh").await;
    let opened = open_default(&mut client).await;
    let states = read_maneuver::read(&maneuver("b747_turbulence.csv")).expect("reads");
    let streamed = drive_lockstep(&mut client, &opened.session_id, &states[..200]).await;
    assert!(streamed.end.is_ok(), "{:?}", streamed.end);
    // The first 200 rows of the maneuver, replayed offline: the same commands as in clear.
    let dir = common::TempDir::new("hostile-zenoh-auth-input");
    let first_rows = dir.0.join("first_rows.csv");
    let text = std::fs::read_to_string(maneuver("b747_turbulence.csv")).expect("reads");
    let head: Vec<&str> = text.lines().take(201).collect();
    std::fs::write(&first_rows, head.join("\n") + "\n").expect("writes");
    assert!(
        csv_of(&streamed.answers) == replay_csv(&first_rows, "moog-mb-e", "stewart-utias"),
        "the same commands as in clear"
    );
    // Without the token, or with another, Zenoh refuses the link.
    for password in [None, Some("another-token-0123456789")] {
        let mut config = common::raw_config(&endpoint);
        if let Some(password) = password {
            config
                .insert_json5("transport/auth/usrpwd/user", "\"motion\"")
                .expect("user");
            config
                .insert_json5("transport/auth/usrpwd/password", &format!("\"{password}\""))
                .expect("password");
        }
        match zenoh::open(config).await {
            Err(e) => assert!(!e.to_string().is_empty()),
            Ok(outsider) => {
                // If the session opens at all, nothing reaches the server.
                let replies = outsider
                    .get(keys::OPEN)
                    .payload(Vec::<u8>::new())
                    .timeout(Duration::from_secs(2))
                    .await
                    .expect("queries");
                assert!(
                    replies.recv_async().await.is_err(),
                    "{password:?}: no server answers"
                );
                outsider.close().await.expect("closes");
            }
        }
    }
    let health: serde_json::Value = reqwest::get(format!(
        "http://{}/api/v1/health",
        server.http.expect("REST")
    ))
    .await
    .expect("health")
    .json()
    .await
    .expect("json");
    assert_eq!(health["sessions_running"], 0, "no session was opened");
}

/// A recording that does not decode near its start is answered with a problem naming the
/// message, not with a 200 whose body stops short (the stream starts only once its first chunk
/// is ready).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn samples_of_a_damaged_recording_are_a_problem_not_a_short_body() {
    let data = common::TempDir::new("hostile-damaged-samples");
    {
        let mut writer = common::stored_session(&data.0, "damaged", 2).await;
        let state = motion_client::vehicle_state(0, 0.0, [0.0, 0.0, -9.81], [0.0; 3]);
        writer.state(0, &state).expect("state");
        // Not a VehicleState: the wire type of field 1 is wrong.
        writer
            .encoded_state(1, 0.005, &[0x0d, 0xff])
            .expect("state");
        writer.finish().expect("finishes");
    }
    let server = TestServer::builder_in(data).http().start().await;
    for format in ["json", "csv"] {
        let response = reqwest::get(format!(
            "http://{}/api/v1/sessions/damaged/samples?format={format}",
            server.http.expect("REST")
        ))
        .await
        .expect("answers");
        assert_eq!(
            response.status(),
            reqwest::StatusCode::INTERNAL_SERVER_ERROR,
            "{format}"
        );
        let problem: serde_json::Value = response.json().await.expect("a problem");
        let detail = problem["detail"].as_str().expect("detail");
        assert!(
            detail.contains("message 1 on /vehicle_state does not decode"),
            "{format}: {detail}"
        );
    }
}

/// A liveliness token on a wildcard key that covers every client's (which the access control
/// lets any client declare) keeps no session alive: a simulator that vanishes is still parked
/// for its lost token, as if the wildcard token were not there.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wildcard_liveliness_token_hides_no_clients_loss() {
    let server = TestServer::builder("hostile-wildcard-token")
        .zenoh()
        .start()
        .await;
    let endpoint = server.zenoh.clone().expect("zenoh");
    let attacker = raw_session(&endpoint).await;
    let _cover = attacker
        .liveliness()
        .declare_token(keys::LIVE_CLIENTS)
        .await
        .expect("declares");
    let mut observer = server.connection("zenoh").await;
    // The longest watchdog there is, so a slow machine's token-loss detection is not mistaken
    // for it.
    let opened = observer
        .open(v1::OpenSessionRequest {
            watchdog_timeout_ms: 10_000,
            ..open_request("moog-mb-e", "stewart-utias")
        })
        .await
        .expect("opens");
    let id = opened.session_id.clone();
    let key = common::session_key(&opened);
    let simulator = raw_session(&endpoint).await;
    let _token = simulator
        .liveliness()
        .declare_token(keys::live_client(&id, key.key()))
        .await
        .expect("token");
    let states = read_maneuver::read(&maneuver("b747_turbulence.csv")).expect("reads");
    for state in &states[..100] {
        common::put_vehicle_state(&simulator, &id, &key, state).await;
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    simulator.close().await.expect("vanishes");
    // Parked for the lost token, well before its watchdog (10 s) would.
    let started = std::time::Instant::now();
    let info = common::ended(&mut observer, &id).await;
    assert_eq!(
        info.end_reason,
        format!(
            "the stream broke: the client's liveliness token {} disappeared",
            keys::live_client(&id, key.key())
        )
    );
    assert!(
        started.elapsed() < Duration::from_secs(8),
        "parked for the token, not by the watchdog"
    );
    attacker.close().await.expect("closes");
}
