//! The service over Zenoh, end to end: a real server in-process (Zenoh peer on a free
//! `tcp/127.0.0.1` port, multicast scouting off), real Zenoh clients in client mode.

mod common;

use std::time::Duration;

use common::{
    TestServer, csv_of, drive_lockstep, ended, maneuver, open_default, open_request, raw_session,
    replay_csv,
};
use motion_client::{maneuver as read_maneuver, v1};
use motion_proto::keys;
use prost::Message as _;
use zenoh::handlers::FifoChannel;
use zenoh::sample::SampleKind;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_maneuver_over_zenoh_equals_grpc_and_the_offline_replay_and_monitors_see_it() {
    let server = TestServer::builder("zenoh-replay").zenoh().start().await;
    let input = maneuver("b747_turbulence.csv");
    let states = read_maneuver::read(&input).expect("reads");
    let replay = replay_csv(&input, "moog-mb-e", "stewart-utias");

    // A monitor on every session's commands, from a Zenoh session of its own.
    let monitor = raw_session(server.zenoh.as_deref().expect("zenoh")).await;
    let watching = monitor
        .declare_subscriber(keys::ALL_COMMANDS)
        .with(FifoChannel::new(states.len() * 2))
        .await
        .expect("subscribes");

    let mut zenoh = server.connection("zenoh").await;
    let opened = open_default(&mut zenoh).await;
    let over_zenoh = drive_lockstep(&mut zenoh, &opened.session_id, &states).await;
    assert!(over_zenoh.end.is_ok(), "{:?}", over_zenoh.end);
    assert_eq!(over_zenoh.answers.len(), states.len());
    assert!(
        csv_of(&over_zenoh.answers) == replay,
        "Zenoh ≠ offline replay"
    );
    let info = zenoh.close(&opened.session_id).await.expect("closes");
    assert_eq!(info.end_reason, "the client ended its stream");
    assert_eq!(info.sample_count, states.len() as u64);
    assert_eq!(info.phase, v1::Phase::Parked as i32);
    // The recording holds what went out, as over gRPC.
    let recording = motion_server::recording::read(&server.data_dir().join(&info.recording_path))
        .expect("recording");
    assert!(recording.complete);
    assert_eq!(recording.states, states);
    let sent: Vec<_> = over_zenoh
        .answers
        .iter()
        .chain(&over_zenoh.parking)
        .cloned()
        .collect();
    assert!(recording.commands == sent, "recorded ≠ sent");

    let mut grpc = server.connection("grpc").await;
    let opened_grpc = open_default(&mut grpc).await;
    let over_grpc = drive_lockstep(&mut grpc, &opened_grpc.session_id, &states).await;
    assert!(
        over_grpc.answers == over_zenoh.answers,
        "identical input and config give identical commands over both transports"
    );

    // The monitor took every command of the Zenoh session, sealed: with the session's key (its
    // client may hand it to a monitor) they open to the same commands, then its end; without it
    // not one of them reads as a command.
    let key = keys::command(&opened.session_id);
    let session_key = common::session_key(&opened);
    let mut seen = Vec::new();
    let mut readable_without_the_key = 0;
    let end = loop {
        let sample = tokio::time::timeout(Duration::from_secs(10), watching.recv_async())
            .await
            .expect("the monitor hears the session")
            .expect("sample");
        if sample.key_expr().as_str() != key {
            continue;
        }
        match sample.kind() {
            SampleKind::Put => {
                let sealed = sample.payload().to_bytes();
                if v1::PlatformCommand::decode(sealed.as_ref())
                    .is_ok_and(|c| sent.get(seen.len()) == Some(&c))
                {
                    readable_without_the_key += 1;
                }
                seen.push(common::open_command(&session_key, &sample));
            }
            SampleKind::Delete => {
                // The server's proof, then the sealed `SessionEnded`.
                let attachment = sample.attachment().expect("the end is attached").to_bytes();
                let (proof, sealed) = attachment.split_at(motion_proto::proof::PROOF_LEN);
                let mut ended = sealed.to_vec();
                assert!(
                    session_key.from_server(
                        motion_proto::proof::What::Ended,
                        &mut ended,
                        Some(proof)
                    ),
                    "the server's end"
                );
                break v1::SessionEnded::decode(ended.as_slice()).expect("decodes");
            }
        }
    };
    assert!(
        seen == sent,
        "the monitor, given the key, saw what the simulator saw"
    );
    assert_eq!(
        readable_without_the_key, 0,
        "without the key no command reads as the one sent"
    );
    assert_eq!(end.code, 0);
    let ended_info = end.info.expect("summary");
    assert_eq!(ended_info.session_id, opened.session_id);
    assert_eq!(ended_info.sample_count, states.len() as u64);
    monitor.close().await.expect("closes");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_zenoh_sessions_at_once_each_equal_their_replay() {
    let server = TestServer::builder("zenoh-two").zenoh().start().await;
    let input = maneuver("b747_throttle_impulse.csv");
    let states = read_maneuver::read(&input).expect("reads");
    let run = |cueing: &'static str, platform: &'static str| {
        let states = states.clone();
        let connecting = server.connection("zenoh");
        async move {
            let mut client = connecting.await;
            let opened = client
                .open(open_request(cueing, platform))
                .await
                .expect("opens");
            let streamed = drive_lockstep(&mut client, &opened.session_id, &states).await;
            (cueing, platform, streamed)
        }
    };
    let results = futures::future::join_all([
        run("moog-mb-e", "stewart-utias"),
        run("classical-third-order", "moog-mb-e-6dof-24"),
    ])
    .await;
    for (cueing, platform, streamed) in results {
        assert!(streamed.end.is_ok(), "{cueing}: {:?}", streamed.end);
        assert!(
            csv_of(&streamed.answers) == replay_csv(&input, cueing, platform),
            "{cueing} on {platform}: live ≠ replay"
        );
    }
}

/// A landing through the adaptive washout's ground regime over Zenoh is answered bit for bit as
/// its offline replay, as over gRPC (`tests/grpc.rs`): the states' −0 rates and the faded
/// translations' zeros cross as the wire carries them.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_landing_through_the_ground_regime_over_zenoh_equals_its_replay() {
    let server = TestServer::builder("zenoh-ground").zenoh().start().await;
    let input = maneuver("b737_landing.csv");
    let states = read_maneuver::read(&input).expect("reads");
    let (cueing, platform) = ("adaptive-langley-ground", "langley-vms");
    let mut client = server.connection("zenoh").await;
    let opened = client
        .open(open_request(cueing, platform))
        .await
        .expect("opens");
    let streamed = drive_lockstep(&mut client, &opened.session_id, &states).await;
    assert!(streamed.end.is_ok(), "{:?}", streamed.end);
    assert!(
        csv_of(&streamed.answers) == replay_csv(&input, cueing, platform),
        "live ≠ replay"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_watchdog_parks_a_zenoh_session_on_the_servers_clock() {
    let server = TestServer::builder("zenoh-watchdog").zenoh().start().await;
    let mut client = server.connection("zenoh").await;
    let opened = client
        .open(v1::OpenSessionRequest {
            watchdog_timeout_ms: 500,
            ..open_request("moog-mb-e", "stewart-utias")
        })
        .await
        .expect("opens");
    // A session that has not had its first state yet is not parked by the watchdog.
    tokio::time::sleep(Duration::from_millis(800)).await;
    let info = client.get(&opened.session_id).await.expect("info");
    assert!(info.ended_at.is_empty(), "waiting for its first state");

    let states = read_maneuver::read(&maneuver("b747_turbulence.csv")).expect("reads");
    let (tx, mut commands) = client.stream(&opened.session_id).await.expect("streams");
    for state in &states[..400] {
        tx.send(*state).await.expect("sends");
        let answer = commands.message().await.expect("answer").expect("command");
        assert_eq!(answer.seq, state.seq);
    }
    let stalled = std::time::Instant::now();
    // The simulator stalls (its stream stays open): the server parks on its own clock, once the
    // watchdog's 500 ms have passed (not the longer wait for a first state it had before).
    let mut parking = 0;
    let end = loop {
        match commands.message().await {
            Ok(Some(c)) => {
                assert!(
                    c.phase == v1::Phase::Parking as i32 || c.phase == v1::Phase::Parked as i32
                );
                if parking == 0 {
                    let waited = stalled.elapsed();
                    assert!(
                        // The server's 500 ms began when it stepped the last state, before its
                        // answer reached this client: a loaded machine's delivery takes from it.
                        waited >= Duration::from_millis(300) && waited < Duration::from_secs(3),
                        "parking began {waited:?} after the last state, for a 500 ms watchdog"
                    );
                }
                parking += 1;
            }
            Ok(None) => break Ok(()),
            Err(status) => break Err(status),
        }
    };
    let status = end.expect_err("the stream ends with the watchdog's status");
    assert_eq!(status.code(), tonic::Code::DeadlineExceeded);
    assert_eq!(
        status.message(),
        "parked: watchdog: no valid state for 500 ms"
    );
    assert!(parking > 0, "parking commands went out");
    let info = ended(&mut client, &opened.session_id).await;
    assert_eq!(info.phase, v1::Phase::Parked as i32);
    assert_eq!(info.end_reason, "watchdog: no valid state for 500 ms");
    drop(tx);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_whose_liveliness_token_disappears_is_parked() {
    let server = TestServer::builder("zenoh-liveliness")
        .zenoh()
        .start()
        .await;
    let endpoint = server.zenoh.clone().expect("zenoh");
    let mut observer = server.connection("zenoh").await;
    let opened = open_default(&mut observer).await;
    let id = opened.session_id.clone();

    // The simulator: its own Zenoh session, holding the client token, streaming states.
    let key = common::session_key(&opened);
    let simulator = raw_session(&endpoint).await;
    let _token = simulator
        .liveliness()
        .declare_token(keys::live_client(&id, key.key()))
        .await
        .expect("token");
    let commands = simulator
        .declare_subscriber(keys::command(&id))
        .with(FifoChannel::new(1024))
        .await
        .expect("subscribes");
    let states = read_maneuver::read(&maneuver("b747_turbulence.csv")).expect("reads");
    for state in &states[..300] {
        common::put_vehicle_state(&simulator, &id, &key, state).await;
        let sample = commands.recv_async().await.expect("command");
        let command = common::open_command(&key, &sample);
        assert_eq!(command.seq, state.seq);
    }
    // The simulator dies; its watchdog (5 s in these tests) has not fired when the server
    // parks the session for the lost token.
    simulator.close().await.expect("closes");
    let info = ended(&mut observer, &id).await;
    assert_eq!(info.phase, v1::Phase::Parked as i32);
    assert_eq!(
        info.end_reason,
        format!(
            "the stream broke: the client's liveliness token {} disappeared",
            keys::live_client(&id, key.key())
        )
    );
    assert_eq!(info.sample_count, 300);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_payloads_are_refused_and_counted_and_the_session_goes_on() {
    let server = TestServer::builder("zenoh-bad").zenoh().start().await;
    let endpoint = server.zenoh.clone().expect("zenoh");
    let mut observer = server.connection("zenoh").await;
    let opened = open_default(&mut observer).await;
    let id = opened.session_id.clone();
    // No client token: nothing parks the session for lack of one.
    let key = common::session_key(&opened);
    let simulator = raw_session(&endpoint).await;
    let commands = simulator
        .declare_subscriber(keys::command(&id))
        .with(FifoChannel::new(64))
        .await
        .expect("subscribes");
    let state = |seq: u64, fx: f64| {
        motion_client::vehicle_state(seq, seq as f64 * 0.01, [fx, 0.0, -9.81], [0.0; 3])
    };
    let not_a_state = v1::PlatformCommand {
        seq: 77,
        time_s: 0.5,
        phase: v1::Phase::Active as i32,
        rejected: true,
        reject_reason: "a command, not a state".into(),
        ..Default::default()
    };
    let schema = |name: &str| zenoh::bytes::Encoding::APPLICATION_PROTOBUF.with_schema(name);
    let payloads: Vec<(Vec<u8>, zenoh::bytes::Encoding, Option<&str>)> = vec![
        (
            state(0, 0.0).encode_to_vec(),
            schema(keys::VEHICLE_STATE_SCHEMA),
            None,
        ),
        (
            state(1, 0.1).encode_to_vec(),
            zenoh::bytes::Encoding::default(),
            None,
        ),
        (
            b"{\"seq\": 2, \"fx\": 0.1}".to_vec(),
            zenoh::bytes::Encoding::default(),
            Some("not protobuf"),
        ),
        (
            not_a_state.encode_to_vec(),
            zenoh::bytes::Encoding::default(),
            Some("fields a VehicleState does not"),
        ),
        (
            state(3, 0.1).encode_to_vec(),
            schema("motion.v1.PlatformCommand"),
            Some("another schema"),
        ),
        (
            state(4, f64::NAN).encode_to_vec(),
            schema(keys::VEHICLE_STATE_SCHEMA),
            Some("specific_force.x = NaN is not finite"),
        ),
        (
            state(5, 0.2).encode_to_vec(),
            schema(keys::VEHICLE_STATE_SCHEMA),
            None,
        ),
    ];
    for (k, (payload, encoding, refused)) in payloads.iter().enumerate() {
        common::put_state(&simulator, &id, &key, payload.clone(), encoding.clone()).await;
        let sample = tokio::time::timeout(Duration::from_secs(10), commands.recv_async())
            .await
            .expect("every message is answered")
            .expect("sample");
        let c = common::open_command(&key, &sample);
        match refused {
            None => assert!(!c.rejected, "payload {k}: {}", c.reject_reason),
            Some(why) => {
                assert!(c.rejected, "payload {k} refused");
                assert!(
                    c.reject_reason.contains(why),
                    "payload {k}: {}",
                    c.reject_reason
                );
            }
        }
    }
    let info = observer.get(&id).await.expect("info");
    assert!(info.ended_at.is_empty(), "the session goes on");
    assert_eq!((info.sample_count, info.rejected_count), (7, 4));
    let info = observer.close(&id).await.expect("closes");
    let report: serde_json::Value =
        serde_json::from_str(&info.fidelity_report_json).expect("report");
    let by_reason = |name: &str| {
        report["rejected_by_reason"]
            .as_array()
            .expect("array")
            .iter()
            .find(|r| r["reason"] == name)
            .map(|r| r["count"].clone())
    };
    assert_eq!(by_reason("unreadable"), Some(3.into()));
    assert_eq!(by_reason("not_finite"), Some(1.into()));
    simulator.close().await.expect("closes");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn queries_answer_errors_with_their_grpc_code() {
    let server = TestServer::builder("zenoh-errors").zenoh().start().await;
    let mut client = server.connection("zenoh").await;
    let err = client
        .open(v1::OpenSessionRequest {
            nominal_rate_hz: 5.0,
            ..Default::default()
        })
        .await
        .expect_err("refused");
    let status = err.status().expect("a status");
    assert_eq!(status.code(), tonic::Code::InvalidArgument);
    assert_eq!(
        status.message(),
        "nominal_rate_hz = 5 is out of range [10, 10000]"
    );
    let err = client.get("no-such-session").await.expect_err("unknown");
    assert_eq!(err.status().map(|s| s.code()), Some(tonic::Code::NotFound));
    let err = client.close("no-such-session").await.expect_err("unknown");
    assert_eq!(err.status().map(|s| s.code()), Some(tonic::Code::NotFound));

    // A query payload that is not an OpenSessionRequest.
    let raw = raw_session(server.zenoh.as_deref().expect("zenoh")).await;
    let replies = raw
        .get(keys::OPEN)
        .payload(vec![0xff, 0xff, 0xff])
        .await
        .expect("queries");
    let reply = replies.recv_async().await.expect("a reply");
    let error = reply.result().expect_err("an error reply");
    let error = v1::ServiceError::decode(error.payload().to_bytes().as_ref()).expect("decodes");
    assert_eq!(error.code, tonic::Code::InvalidArgument as i32);
    assert!(
        error
            .message
            .starts_with("the query payload is not a motion.v1.OpenSessionRequest"),
        "{}",
        error.message
    );
    raw.close().await.expect("closes");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stopping_the_server_parks_zenoh_sessions_and_tells_their_clients() {
    let server = TestServer::builder("zenoh-shutdown").zenoh().start().await;
    let mut client = server.connection("zenoh").await;
    let opened = open_default(&mut client).await;
    let states = read_maneuver::read(&maneuver("b747_turbulence.csv")).expect("reads");
    let (tx, mut commands) = client.stream(&opened.session_id).await.expect("streams");
    for state in &states[..1000] {
        tx.send(*state).await.expect("sends");
        commands.message().await.expect("answer").expect("command");
    }
    let stopping = tokio::spawn(server.stop());
    let mut last = None;
    let end = loop {
        match commands.message().await {
            Ok(Some(c)) => last = Some(c),
            Ok(None) => break Ok(()),
            Err(status) => break Err(status),
        }
    };
    let status = end.expect_err("ended by the server");
    assert_eq!(status.code(), tonic::Code::Unavailable, "{status:?}");
    assert_eq!(status.message(), "parked: the server shut down");
    let last = last.expect("parking commands");
    assert_eq!(last.phase, v1::Phase::Parked as i32);
    assert_eq!(last.pose, Some(v1::Dof6::default()));
    stopping.await.expect("stops");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_python_zenoh_client_runs_a_session() {
    if !common::python_has("zenoh, grpc_tools", "eclipse-zenoh grpcio-tools") {
        return;
    }
    let server = TestServer::builder("zenoh-python").zenoh().start().await;
    let result =
        common::python_client("zenoh_session.py", server.zenoh.as_deref().expect("zenoh")).await;
    assert_eq!(result["answers"], 200);
    assert_eq!(result["seqs_match"], true);
    assert!(
        result["max_x"].as_f64().is_some_and(|x| x > 0.0),
        "the surge push moved the platform forward"
    );
    assert!(
        result["parking"].as_u64().is_some_and(|n| n > 0),
        "the platform parked back from the push"
    );
    assert_eq!(result["code"], 0);
    assert_eq!(result["samples"], 200);
    assert_eq!(result["end_reason"], "the client ended its stream");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_servers_on_one_zenoh_network_open_each_session_once_and_answer_for_it() {
    // Servers that serve through each other bring their own Zenoh access control (the server's
    // own takes every link, the one it opened to the other server too, for a client's): here one
    // that allows everything, as on a network of trusted processes.
    let first = TestServer::builder("zenoh-first")
        .zenoh_config(common::open_access_control)
        .start()
        .await;
    let first_endpoint = first.zenoh.clone().expect("zenoh");
    let second = TestServer::builder("zenoh-second")
        .zenoh_config(|c| {
            common::open_access_control(c);
            c.insert_json5("connect/endpoints", &format!("[\"{first_endpoint}\"]"))
                .expect("connect");
        })
        .start()
        .await;
    // A client of each server: opened through one, a session is streamed, closed and asked
    // about through the other, one hop away.
    let mut near = [
        first.connection("zenoh").await,
        second.connection("zenoh").await,
    ];
    let states = read_maneuver::read(&maneuver("b747_turbulence.csv")).expect("reads");
    let mut ids = Vec::new();
    for k in 0..4 {
        let opened = open_default(&mut near[k % 2]).await;
        let other = &mut near[(k + 1) % 2];
        // The key travels with the id from the client that opened the session.
        other
            .keys()
            .keep(&opened.session_id, &opened.session_key)
            .expect("a key");
        let streamed = drive_lockstep(other, &opened.session_id, &states[..200]).await;
        assert!(streamed.end.is_ok(), "{:?}", streamed.end);
        let info = other.close(&opened.session_id).await.expect("closes");
        assert_eq!(info.sample_count, 200);
        let again = near[k % 2].get(&opened.session_id).await.expect("known");
        assert_eq!(again.end_reason, "the client ended its stream");
        ids.push(opened.session_id);
    }
    let client = &mut near[1];
    // Each session lives on exactly one server: one row, one recording, in one data directory.
    for id in &ids {
        let recorded = [first.data_dir(), second.data_dir()]
            .iter()
            .filter(|dir| dir.join("recordings").join(format!("{id}.mcap")).exists())
            .count();
        assert_eq!(recorded, 1, "session {id} was opened once");
    }
    let err = client.get("no-such-session").await.expect_err("unknown");
    assert_eq!(err.status().map(|s| s.code()), Some(tonic::Code::NotFound));
}

/// A lab of three servers on one Zenoh network (each connects to those up before it; no
/// router): the REST listing of any, with `scope=network`, shows the sessions of all, newest first,
/// each with the server that has it, and the recording is fetched from that server's REST API.
/// Without the scope a listing is the server's own; a cursor does not page a lab listing.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_labs_listing_shows_every_servers_sessions_with_their_owner() {
    let first = TestServer::builder("lab-first")
        .zenoh_config(common::open_access_control)
        .http()
        .start()
        .await;
    let first_endpoint = first.zenoh.clone().expect("zenoh");
    let second = TestServer::builder("lab-second")
        .zenoh_config(|c| {
            common::open_access_control(c);
            c.insert_json5("connect/endpoints", &format!("[\"{first_endpoint}\"]"))
                .expect("connect");
        })
        .http()
        .start()
        .await;
    let second_endpoint = second.zenoh.clone().expect("zenoh");
    let third = TestServer::builder("lab-third")
        .zenoh_config(|c| {
            common::open_access_control(c);
            c.insert_json5(
                "connect/endpoints",
                &format!("[\"{first_endpoint}\", \"{second_endpoint}\"]"),
            )
            .expect("connect");
        })
        .http()
        .start()
        .await;
    let lab_servers = [&first, &second, &third];
    let states = read_maneuver::read(&maneuver("b747_turbulence.csv")).expect("reads");
    // Two sessions on each server, over gRPC, streamed to their end; the second server's first
    // one in campaign C1.
    let mut ids = [Vec::new(), Vec::new(), Vec::new()];
    for (k, server) in lab_servers.into_iter().enumerate() {
        let mut client = server.connection("grpc").await;
        for n in 0..2 {
            let campaign = if (k, n) == (1, 0) { "C1" } else { "" };
            let opened = client
                .open(v1::OpenSessionRequest {
                    labels: Some(v1::SessionLabels {
                        campaign: campaign.into(),
                        ..Default::default()
                    }),
                    ..open_request("moog-mb-e", "stewart-utias")
                })
                .await
                .expect("opens");
            let streamed = drive_lockstep(&mut client, &opened.session_id, &states[..100]).await;
            assert!(streamed.end.is_ok(), "{:?}", streamed.end);
            client.close(&opened.session_id).await.expect("closes");
            ids[k].push(opened.session_id);
        }
    }
    let http = reqwest::Client::new();
    let base = |s: &TestServer| format!("http://{}", s.http.expect("REST"));
    let get = |url: String| {
        let http = http.clone();
        async move {
            let answer = http.get(&url).send().await.expect("answers");
            let status = answer.status();
            let body: serde_json::Value = answer.json().await.expect("JSON");
            (status, body)
        }
    };
    // Zenoh's routes between the two take a moment after they connect.
    let mut lab = serde_json::Value::Null;
    for _ in 0..50 {
        let (status, body) = get(format!("{}/api/v1/sessions?scope=network", base(&first))).await;
        assert_eq!(status, 200, "{body}");
        lab = body;
        if lab["sessions"].as_array().is_some_and(|s| s.len() == 6) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let listed = lab["sessions"].as_array().expect("sessions");
    assert_eq!(listed.len(), 6, "{lab}");
    let servers = lab["servers"]
        .as_array()
        .expect("the servers that answered");
    assert_eq!(servers.len(), 3, "{lab}");
    assert!(lab["next_cursor"].is_null());
    let created: Vec<&str> = listed
        .iter()
        .map(|s| s["created_at"].as_str().expect("created_at"))
        .collect();
    assert!(
        created.windows(2).all(|w| w[0] >= w[1]),
        "newest first: {created:?}"
    );
    let mut named = std::collections::HashMap::new();
    for (k, server) in lab_servers.into_iter().enumerate() {
        for id in &ids[k] {
            let row = listed
                .iter()
                .find(|s| s["id"] == id.as_str())
                .unwrap_or_else(|| panic!("session {id} listed: {lab}"));
            // The owner is named by its Zenoh id (the server asked is listed first), one id per
            // server, and by its REST API, from which its recording comes.
            assert_eq!(row["server_url"], base(server).as_str(), "{row}");
            let name = named.entry(k).or_insert_with(|| row["server"].clone());
            assert_eq!(row["server"], *name, "{row}");
            assert!(servers.contains(name), "{row}");
            assert_eq!(row["sample_count"], 100);
            let recording = http
                .get(format!(
                    "{}/api/v1/sessions/{id}/recording",
                    row["server_url"].as_str().expect("url")
                ))
                .send()
                .await
                .expect("answers");
            assert_eq!(recording.status(), 200);
            let bytes = recording.bytes().await.expect("the recording");
            assert!(bytes.starts_with(b"\x89MCAP0\r\n"), "an MCAP file");
        }
    }
    let ids_of = |page: &serde_json::Value| -> Vec<String> {
        page["sessions"]
            .as_array()
            .map(|s| s.iter().map(|s| s["id"].to_string()).collect())
            .unwrap_or_default()
    };
    assert_eq!(named[&0], servers[0]);
    assert_eq!(
        named
            .values()
            .collect::<std::collections::HashSet<_>>()
            .len(),
        3
    );
    // Every listing hears every server, from any (each server replies on the same key: none of
    // the replies may fold into another).
    for server in [&first, &second, &third, &first, &second, &third] {
        let (_, again) = get(format!("{}/api/v1/sessions?scope=network", base(server))).await;
        assert_eq!(ids_of(&again), ids_of(&lab), "{again}");
        assert_eq!(
            again["servers"].as_array().map(Vec::len),
            Some(3),
            "{again}"
        );
    }
    // The second server's own listing is its own.
    let (_, own) = get(format!("{}/api/v1/sessions", base(&second))).await;
    assert_eq!(own["sessions"].as_array().map(Vec::len), Some(2), "{own}");
    assert!(own.get("servers").is_none() && own["sessions"][0].get("server").is_none());
    // Filters and the limit apply to every server's part, and to the whole: the newest three of
    // the lab; an empty label is a filter on every server (sessions without a campaign).
    let (_, newest) = get(format!(
        "{}/api/v1/sessions?scope=network&limit=3&phase=parked",
        base(&first)
    ))
    .await;
    assert_eq!(ids_of(&newest), ids_of(&lab)[..3], "{newest}");
    let quoted = |id: &str| format!("\"{id}\"");
    let (_, no_campaign) = get(format!(
        "{}/api/v1/sessions?scope=network&campaign=",
        base(&first)
    ))
    .await;
    let mut expected = ids_of(&lab);
    expected.retain(|id| *id != quoted(&ids[1][0]));
    assert_eq!(ids_of(&no_campaign), expected, "{no_campaign}");
    let (_, c1) = get(format!(
        "{}/api/v1/sessions?scope=network&campaign=C1",
        base(&first)
    ))
    .await;
    assert_eq!(ids_of(&c1), [quoted(&ids[1][0])], "{c1}");
    let (_, none) = get(format!(
        "{}/api/v1/sessions?scope=network&pilot=nobody",
        base(&first)
    ))
    .await;
    assert_eq!(none["sessions"].as_array().map(Vec::len), Some(0), "{none}");
    for (query, says) in [
        (
            "scope=network&cursor=2026-12-12T16:13:04.123456Z~4",
            "cursor",
        ),
        ("scope=everywhere", "scope"),
        ("scope=network&phase=flying", "phase"),
    ] {
        let (status, problem) = get(format!("{}/api/v1/sessions?{query}", base(&first))).await;
        assert_eq!(status, 400, "{query}: {problem}");
        assert!(
            problem["detail"].as_str().is_some_and(|d| d.contains(says)),
            "{query}: {problem}"
        );
    }
    third.stop().await;
    second.stop().await;
    first.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn wildcard_keys_name_no_session() {
    let server = TestServer::builder("zenoh-wildcards").zenoh().start().await;
    let endpoint = server.zenoh.clone().expect("zenoh");
    let mut client = server.connection("zenoh").await;
    let opened = open_default(&mut client).await;
    let id = opened.session_id.clone();
    let raw = raw_session(&endpoint).await;
    let commands = raw
        .declare_subscriber(keys::command(&id))
        .with(FifoChannel::new(64))
        .await
        .expect("subscribes");
    let state = motion_client::vehicle_state(0, 0.0, [0.0, 0.0, -9.81], [0.0; 3]);
    // A put on every session's state key is no session's state: dropped before the session,
    // never answered nor counted against it (tests/hostile.rs counts it server-wide).
    raw.put("motion/v1/session/*/state", state.encode_to_vec())
        .await
        .expect("puts");
    let answer = tokio::time::timeout(Duration::from_millis(500), commands.recv_async()).await;
    assert!(answer.is_err(), "a wildcard put is not answered");
    // ... and a DELETE on it ends no stream; nor does a query on every session close one.
    raw.delete("motion/v1/session/*/state")
        .await
        .expect("deletes");
    let replies = raw.get("motion/v1/session/*/close").await.expect("queries");
    let reply = replies.recv_async().await.expect("a reply");
    let error = v1::ServiceError::decode(
        reply
            .result()
            .expect_err("refused")
            .payload()
            .to_bytes()
            .as_ref(),
    )
    .expect("decodes");
    assert_eq!(error.code, tonic::Code::InvalidArgument as i32);
    // A query on everything opens nothing.
    let replies = raw.get("motion/**").await.expect("queries");
    while let Ok(reply) = replies.recv_async().await {
        assert!(
            reply.result().is_err(),
            "nothing answers a wildcard with success"
        );
    }
    let info = client.get(&id).await.expect("info");
    assert!(info.ended_at.is_empty(), "the session runs on");
    assert_eq!((info.sample_count, info.rejected_count), (0, 0));
    assert!(
        !server
            .data_dir()
            .join("recordings")
            .read_dir()
            .expect("dir")
            .any(|e| e
                .ok()
                .is_some_and(|e| !e.file_name().to_string_lossy().starts_with(&id))),
        "no other session was opened"
    );
    // The client library refuses ids that are not one session's.
    let err = client.get("*").await.expect_err("refused");
    assert_eq!(err.to_string(), "`*` is not a session id");
    raw.close().await.expect("closes");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streaming_a_session_that_does_not_run_on_zenoh_fails_at_once() {
    let server = TestServer::builder("zenoh-not-running")
        .zenoh()
        .start()
        .await;
    let mut zenoh = server.connection("zenoh").await;
    let status = |r: Result<
        (motion_client::StateSender, motion_client::CommandStream),
        motion_client::ClientError,
    >| {
        r.err()
            .and_then(|e| e.status().map(|s| (s.code(), s.message().to_owned())))
    };
    let unknown = status(zenoh.stream("no-such-session").await);
    assert_eq!(unknown.map(|s| s.0), Some(tonic::Code::NotFound));
    let mut grpc = server.connection("grpc").await;
    let over_grpc = open_default(&mut grpc).await;
    let id = over_grpc.session_id;
    assert_eq!(
        status(zenoh.stream(&id).await),
        Some((
            tonic::Code::FailedPrecondition,
            format!("session {id} is not a Zenoh session (it was opened over gRPC)")
        ))
    );
    grpc.close(&id).await.expect("closes");
    assert_eq!(
        status(zenoh.stream(&id).await),
        Some((
            tonic::Code::FailedPrecondition,
            format!("session {id} has ended")
        ))
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recordings_of_live_sessions_replay_bit_for_bit_over_both_transports() {
    use motion_server::replay::{RecordedSetup, replay_recording};
    let server = TestServer::builder("zenoh-replay-recording")
        .zenoh()
        .start()
        .await;
    let states: Vec<_> = read_maneuver::read(&maneuver("b747_turn_entries.csv"))
        .expect("reads")
        .into_iter()
        .take(2000)
        .collect();
    for transport in ["grpc", "zenoh"] {
        let mut client = server.connection(transport).await;
        let opened = client
            .open(open_request("classical-third-order", "moog-mb-e-6dof-24"))
            .await
            .expect("opens");
        let live = drive_lockstep(&mut client, &opened.session_id, &states).await;
        assert!(live.end.is_ok(), "{transport}: {:?}", live.end);
        let info = client.close(&opened.session_id).await.expect("closes");
        let recording =
            motion_server::recording::read(&server.data_dir().join(&info.recording_path))
                .expect("recording");
        let setup = RecordedSetup::of(&recording).expect("setup");
        let session = |cueing_toml: &str| {
            motion_server::session_core::SessionCore::new(
                &motion_cueing::CueingConfig::from_toml(cueing_toml).expect("valid"),
                &motion_cueing::PlatformConfig::from_toml(&setup.platform_toml).expect("valid"),
                setup.params,
            )
            .expect("session")
        };
        let replayed =
            replay_recording(&recording, &mut session(&setup.cueing_toml)).expect("replays");
        let recorded: Vec<_> = replayed
            .answers
            .iter()
            .chain(&replayed.parking)
            .cloned()
            .collect();
        assert!(
            recorded == recording.commands,
            "{transport}: the replay through the recorded configuration is the recording, parking included"
        );
        assert!(replayed.answers == live.answers, "{transport}");
        // Another washout on the same states moves the platform otherwise.
        let other =
            motion_cueing::presets::find(motion_cueing::presets::PresetKind::Cueing, "moog-mb-e")
                .expect("preset")
                .toml;
        let compared = replay_recording(&recording, &mut session(other)).expect("replays");
        assert_eq!(compared.answers.len(), replayed.answers.len());
        assert!(
            compared.answers != replayed.answers,
            "{transport}: an override changes the commands"
        );
    }
}
