//! The service over gRPC, end to end: a real server in-process on 127.0.0.1:0, the real client.

mod common;

use common::{
    TestServer, csv_of, drive_lockstep, ended, maneuver, open_default, open_request, replay_csv,
    stream_all,
};
use motion_client::{maneuver as read_maneuver, v1};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_streamed_maneuver_equals_the_offline_replay_and_is_recorded() {
    let server = TestServer::start("grpc-replay").await;
    let mut client = server.connection("grpc").await;
    let opened = open_default(&mut client).await;
    let input = maneuver("b747_turbulence.csv");
    let states = read_maneuver::read(&input).expect("reads");
    let streamed = stream_all(&mut client, &opened.session_id, states.clone()).await;
    assert!(streamed.end.is_ok(), "ended normally: {:?}", streamed.end);

    // Exactly one command per state, in order, with its seq.
    assert_eq!(streamed.answers.len(), states.len());
    assert!(
        streamed
            .answers
            .iter()
            .zip(&states)
            .all(|(c, s)| c.seq == s.seq && c.time_s == s.time_s)
    );
    // Bit for bit what the offline replay of the same file and configuration writes.
    assert!(
        csv_of(&streamed.answers) == replay_csv(&input, "moog-mb-e", "stewart-utias"),
        "live ≠ replay"
    );
    // Then the server parked the platform on its own clock, back to neutral.
    let last = streamed.parking.last().expect("parking commands");
    assert_eq!(last.phase, v1::Phase::Parked as i32);
    assert_eq!(last.pose, Some(v1::Dof6::default()));

    let info = client.close(&opened.session_id).await.expect("closes");
    assert_eq!(info.sample_count, states.len() as u64);
    assert_eq!(info.rejected_count, 0);
    assert_eq!(info.phase, v1::Phase::Parked as i32);
    assert_eq!(info.end_reason, "the client ended its stream");
    let report: serde_json::Value =
        serde_json::from_str(&info.fidelity_report_json).expect("report JSON");
    assert_eq!(report["accepted"], states.len());

    // The recording holds every state and every command sent, as sent.
    let recording = motion_server::recording::read(&server.data_dir().join(&info.recording_path))
        .expect("recording");
    assert!(recording.complete);
    assert_eq!(recording.states, states);
    let sent: Vec<_> = streamed
        .answers
        .iter()
        .chain(&streamed.parking)
        .cloned()
        .collect();
    assert!(
        recording.commands == sent,
        "recorded commands differ from those sent"
    );
    assert_eq!(
        recording.metadata["session"]["session_id"],
        opened.session_id
    );
    assert_eq!(
        recording.metadata["summary"]["end_reason"],
        "the client ended its stream"
    );

    // The row says the same after the server restarts.
    let data = server.stop().await;
    let server = TestServer::builder_in(data).start().await;
    let stored = server
        .client()
        .await
        .get(&opened.session_id)
        .await
        .expect("stored");
    assert_eq!(
        (
            stored.sample_count,
            stored.phase,
            stored.end_reason.as_str()
        ),
        (
            states.len() as u64,
            v1::Phase::Parked as i32,
            "the client ended its stream"
        )
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_sessions_with_different_configs_do_not_interfere() {
    let server = TestServer::start("grpc-two").await;
    let input = maneuver("b747_throttle_impulse.csv");
    let states = read_maneuver::read(&input).expect("reads");
    let run = |cueing: &'static str, platform: &'static str| {
        let states = states.clone();
        let url = server.url();
        async move {
            let mut client = motion_client::Connection::Grpc(
                motion_client::Client::connect(url).await.expect("connects"),
            );
            let opened = client
                .open(open_request(cueing, platform))
                .await
                .expect("opens");
            let streamed = stream_all(&mut client, &opened.session_id, states).await;
            (cueing, platform, streamed)
        }
    };
    let (a, b) = tokio::join!(
        run("moog-mb-e", "stewart-utias"),
        run("classical-third-order", "moog-mb-e-6dof-24")
    );
    for (cueing, platform, streamed) in [a, b] {
        assert!(
            csv_of(&streamed.answers) == replay_csv(&input, cueing, platform),
            "{cueing}/{platform}: live ≠ replay"
        );
    }
}

/// A landing through the adaptive washout's ground regime (touchdown, bounce, braking on the
/// ground) streamed live is answered bit for bit as its offline replay: the regime reads only the
/// states, so live and replayed sessions switch at the same sample.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_landing_through_the_ground_regime_live_equals_its_replay() {
    let input = maneuver("b737_landing.csv");
    let states = read_maneuver::read(&input).expect("reads");
    assert!(states.iter().any(|s| s.on_ground) && states.iter().any(|s| !s.on_ground));
    live_equals_replay(
        "grpc-ground",
        "adaptive-langley-ground",
        "langley-vms",
        "b737_landing.csv",
    )
    .await;
}

/// The model-predictive washout's plans, solved live inside the session, are the replay's bit for
/// bit: the solver reads nothing but the states and its own warm start.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_model_predictive_session_live_equals_its_replay() {
    live_equals_replay(
        "grpc-mpc",
        "mpc-perceived",
        "stewart-utias",
        "b737_takeoff.csv",
    )
    .await;
}

/// Streams `file` live through `cueing` on `platform` and compares every command with an
/// offline replay of the same file, byte for byte.
async fn live_equals_replay(name: &str, cueing: &str, platform: &str, file: &str) {
    let server = TestServer::start(name).await;
    let input = maneuver(file);
    let states = read_maneuver::read(&input).expect("reads");
    let mut client = server.connection("grpc").await;
    let opened = client
        .open(open_request(cueing, platform))
        .await
        .expect("opens");
    let streamed = stream_all(&mut client, &opened.session_id, states).await;
    assert!(streamed.end.is_ok(), "{:?}", streamed.end);
    let (live, replayed) = (
        csv_of(&streamed.answers),
        replay_csv(&input, cueing, platform),
    );
    if live != replayed {
        let live = String::from_utf8_lossy(&live);
        let replayed = String::from_utf8_lossy(&replayed);
        let first = live
            .lines()
            .zip(replayed.lines())
            .enumerate()
            .find(|(_, (a, b))| a != b);
        panic!("live ≠ replay, first at {first:?}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_watchdog_parks_a_silent_session_on_the_server_clock() {
    let server = TestServer::start("grpc-watchdog").await;
    let mut client = server.connection("grpc").await;
    let mut request = open_request("moog-mb-e", "stewart-utias");
    request.nominal_rate_hz = 100.0;
    // Long enough that no stall of a loaded machine inside the lock-step stream trips it.
    request.watchdog_timeout_ms = 2_000;
    let opened = client.open(request).await.expect("opens");
    let states = read_maneuver::read(&maneuver("b737_takeoff.csv")).expect("reads");
    let (tx, mut commands) = client.stream(&opened.session_id).await.expect("streams");
    // 12 s of the take-off (the platform is tilted by the sustained thrust), then silence with the
    // stream still open.
    let mut answers = Vec::new();
    for s in states.iter().take(2400) {
        tx.send(*s).await.expect("sends");
        let c = commands.message().await.expect("answer").expect("answer");
        assert_eq!(c.seq, s.seq);
        answers.push(c);
    }
    let last_time = states[2399].time_s;
    let mut parking = Vec::new();
    let end = loop {
        match commands.message().await {
            Ok(Some(c)) => parking.push(c),
            Ok(None) => break None,
            Err(status) => break Some(status),
        }
    };
    let status = end.expect("the stream ends with a status");
    assert_eq!(status.code(), tonic::Code::DeadlineExceeded);
    assert_eq!(
        status.message(),
        "parked: watchdog: no valid state for 2000 ms"
    );
    // Parking commands: at the nominal rate (10 ms of simulated time apart), ending at neutral,
    // and the whole stream inside the envelope, judged from outside.
    assert!(
        parking.len() > 10,
        "parked over several ticks: {}",
        parking.len()
    );
    for (k, c) in parking.iter().enumerate() {
        let expected = last_time + (k as f64 + 1.0) * 0.01;
        assert!(
            (c.time_s - expected).abs() < 1e-9,
            "tick {k}: {} vs {expected}",
            c.time_s
        );
    }
    answers.extend(parking.iter().cloned());
    common::audit("stewart-utias", &answers);
    let last = parking.last().expect("parked");
    assert_eq!(
        (last.phase, last.pose),
        (v1::Phase::Parked as i32, Some(v1::Dof6::default()))
    );
    drop(tx);
    let info = ended(&mut client, &opened.session_id).await;
    assert_eq!(info.end_reason, "watchdog: no valid state for 2000 ms");
    let recording = motion_server::recording::read(&server.data_dir().join(&info.recording_path))
        .expect("recording");
    assert_eq!(
        recording.commands.len(),
        2400 + parking.len(),
        "parking is recorded"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_disconnects_mid_stream_gets_its_session_parked_and_recorded() {
    let server = TestServer::start("grpc-disconnect").await;
    let mut client = server.connection("grpc").await;
    let opened = open_default(&mut client).await;
    let states = read_maneuver::read(&maneuver("b747_turn_entries.csv")).expect("reads");
    {
        // The simulator reaches the server through a TCP relay that the test cuts, as a crash or
        // a pulled cable would: the connection goes away with the stream open.
        let relay = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("binds");
        let relay_addr = relay.local_addr().expect("address");
        let target = server.addr;
        let relay_task = tokio::spawn(async move {
            let (mut inbound, _) = relay.accept().await.expect("accepts");
            let mut outbound = tokio::net::TcpStream::connect(target)
                .await
                .expect("connects");
            let _ = tokio::io::copy_bidirectional(&mut inbound, &mut outbound).await;
        });
        let mut streaming = motion_client::Client::connect(format!("http://{relay_addr}"))
            .await
            .expect("connects");
        // The session was opened on another connection: this one is given its key.
        streaming
            .keys()
            .keep(&opened.session_id, &opened.session_key)
            .expect("a key");
        let (tx, mut commands) = streaming.stream(&opened.session_id).await.expect("streams");
        for s in states.iter().take(1000) {
            tx.send(*s).await.expect("sends");
            commands.message().await.expect("answer").expect("answer");
        }
        relay_task.abort();
        let _ = relay_task.await;
        // Nothing of the client's may end the stream politely afterwards.
        std::mem::forget((tx, commands, streaming));
    }
    let info = ended(&mut client, &opened.session_id).await;
    assert!(
        info.end_reason.starts_with("the stream broke"),
        "{}",
        info.end_reason
    );
    assert_eq!(info.phase, v1::Phase::Parked as i32);
    assert_eq!(info.sample_count, 1000);
    let recording = motion_server::recording::read(&server.data_dir().join(&info.recording_path))
        .expect("recording");
    assert_eq!(recording.states.len(), 1000);
    let last = recording.commands.last().expect("commands");
    assert_eq!(
        (last.phase, last.pose),
        (v1::Phase::Parked as i32, Some(v1::Dof6::default())),
        "parked to neutral"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_gets_the_documented_answers() {
    let server = TestServer::start("grpc-bad").await;
    let mut client = server.connection("grpc").await;

    // Invalid configurations and parameters: INVALID_ARGUMENT naming the field.
    let mut bad = open_request("moog-mb-e", "stewart-utias");
    bad.platform = Some(v1::ConfigSource {
        source: Some(v1::config_source::Source::Toml(
            "kind = \"hexapod\"\n[limits]\n".into(),
        )),
    });
    let err = client.open(bad).await.expect_err("invalid platform");
    let status = err.status().expect("status");
    assert_eq!(status.code(), tonic::Code::InvalidArgument);
    assert!(
        status.message().starts_with("platform: "),
        "{}",
        status.message()
    );
    let mut bad = open_request("moog-mb-e", "stewart-utias");
    bad.engage_time_s = Some(-1.0);
    let status = client
        .open(bad)
        .await
        .expect_err("negative engage")
        .status()
        .cloned()
        .expect("status");
    assert_eq!(
        (status.code(), status.message()),
        (
            tonic::Code::InvalidArgument,
            "engage_time_s = -1 is out of range [0, 60]"
        )
    );

    // Unknown session: NOT_FOUND; missing metadata: INVALID_ARGUMENT.
    let err = client
        .stream("00000000-0000-0000-0000-000000000000")
        .await
        .expect_err("unknown");
    assert_eq!(
        err.status().map(tonic::Status::code),
        Some(tonic::Code::NotFound)
    );
    assert_eq!(
        client
            .get("nope")
            .await
            .expect_err("unknown")
            .status()
            .map(tonic::Status::code),
        Some(tonic::Code::NotFound)
    );
    let mut raw = v1::motion_cueing_client::MotionCueingClient::connect(server.url())
        .await
        .expect("connects");
    let no_metadata = raw
        .stream_session(futures::stream::empty::<v1::VehicleState>())
        .await
        .expect_err("no metadata");
    assert_eq!(no_metadata.code(), tonic::Code::InvalidArgument);
    assert_eq!(
        no_metadata.message(),
        "metadata `motion-session-id` is required"
    );

    // Bad states are flagged and counted, never fed to the washout; the session goes on. One
    // with a usable time is answered at its time, the platform coasting on; one with a stale
    // time repeats the command in force.
    let opened = open_default(&mut client).await;
    let (tx, mut commands) = client.stream(&opened.session_id).await.expect("streams");
    let second = client
        .clone()
        .stream(&opened.session_id)
        .await
        .expect_err("one stream per session");
    assert_eq!(
        second.status().map(tonic::Status::code),
        Some(tonic::Code::FailedPrecondition)
    );
    let mut seq = 0;
    let mut send = |time_s: f64, fx: f64| {
        seq += 1;
        motion_client::vehicle_state(seq, time_s, [fx, 0.0, -9.81], [0.0, 0.05, 0.0])
    };
    let script = [
        (send(0.000, 0.5), None),
        (send(0.005, 0.5), None),
        (
            send(0.010, f64::NAN),
            Some("specific_force.x = NaN is not finite"),
        ),
        (
            send(0.015, 1e9),
            Some("|specific_force| = 1000000000.0000001 exceeds the bound 100"),
        ),
        (
            send(0.005, 0.5),
            Some("time_s = 0.005 does not increase past the previous sample's 0.015"),
        ),
        (send(0.020, 0.5), None),
    ];
    let mut previous: Option<v1::PlatformCommand> = None;
    for (state, refusal) in script {
        tx.send(state).await.expect("sends");
        let c = commands.message().await.expect("answer").expect("answer");
        assert_eq!(c.seq, state.seq);
        assert_eq!(c.rejected, refusal.is_some());
        if let Some(reason) = refusal {
            assert_eq!(c.reject_reason, reason);
            let before = previous.as_ref().expect("an answer before");
            if reason.starts_with("time_s") {
                assert_eq!(
                    (c.time_s, c.pose),
                    (before.time_s, before.pose),
                    "a stale state repeats the command in force"
                );
            } else {
                assert_eq!(c.time_s, state.time_s, "answered at its time");
                assert_ne!(c.pose, before.pose, "the platform coasts on");
            }
        }
        previous = Some(c);
    }
    drop(tx);
    while let Ok(Some(_)) = commands.message().await {}
    let info = client.close(&opened.session_id).await.expect("closes");
    assert_eq!((info.sample_count, info.rejected_count), (6, 3));
    assert_eq!(
        info.end_reason, "the client ended its stream",
        "isolated bad states do not end it"
    );
    // An ended session cannot stream again.
    let again = client.stream(&opened.session_id).await.expect_err("ended");
    assert_eq!(
        again.status().map(tonic::Status::code),
        Some(tonic::Code::FailedPrecondition)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn consecutive_bad_states_park_the_session_with_aborted() {
    let server = TestServer::start("grpc-rejections").await;
    let mut client = server.connection("grpc").await;
    let opened = open_default(&mut client).await;
    let (tx, mut commands) = client.stream(&opened.session_id).await.expect("streams");
    for k in 0..20u64 {
        let fx = if k < 5 { 0.5 } else { f64::INFINITY };
        // The session parks after the tenth bad state and may close the stream before the last.
        let _ = tx
            .send(motion_client::vehicle_state(
                k,
                k as f64 * 0.005,
                [fx, 0.0, -9.81],
                [0.0; 3],
            ))
            .await;
    }
    let mut answered = 0;
    let mut times_s = Vec::new();
    let status = loop {
        match commands.message().await {
            Ok(Some(c))
                if c.phase != v1::Phase::Parking as i32 && c.phase != v1::Phase::Parked as i32 =>
            {
                answered += 1;
                times_s.push(c.time_s);
            }
            Ok(Some(c)) => times_s.push(c.time_s),
            Ok(None) => panic!("ends with a status"),
            Err(status) => break status,
        }
    };
    assert_eq!(
        answered, 15,
        "5 good and 10 bad states answered, then parked"
    );
    // Time never goes back: the answers follow the simulator's clock, and parking goes on from
    // the last command sent, one tick of the nominal rate each (rounding: 1e-9 s).
    assert!(
        times_s[..15].windows(2).all(|w| w[1] >= w[0]),
        "answers in time order: {:?}",
        &times_s[..15]
    );
    let tick_s = times_s[16] - times_s[15];
    assert!(tick_s > 0.0, "parking moves forward");
    for (k, w) in times_s[14..].windows(2).enumerate() {
        assert!(
            (w[1] - w[0] - tick_s).abs() < 1e-9,
            "parking command {k} at {} s after {} s",
            w[1],
            w[0]
        );
    }
    assert_eq!(status.code(), tonic::Code::Aborted);
    assert_eq!(
        status.message(),
        "parked: 10 consecutive bad states, the last: specific_force.x = inf is not finite"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stopping_the_server_parks_a_streaming_session() {
    let server = TestServer::start("grpc-shutdown").await;
    let mut client = server.connection("grpc").await;
    let opened = open_default(&mut client).await;
    let states = read_maneuver::read(&maneuver("b737_landing.csv")).expect("reads");
    let (tx, mut commands) = client.stream(&opened.session_id).await.expect("streams");
    for s in states.iter().take(600) {
        tx.send(*s).await.expect("sends");
        commands.message().await.expect("answer").expect("answer");
    }
    let stopping = tokio::spawn(server.stop());
    let status = loop {
        match commands.message().await {
            Ok(Some(_)) => {}
            Ok(None) => panic!("ends with a status"),
            Err(status) => break status,
        }
    };
    assert_eq!(status.code(), tonic::Code::Unavailable);
    assert_eq!(status.message(), "parked: the server shut down");
    let data = stopping.await.expect("stopped");
    let server = TestServer::builder_in(data).start().await;
    let info = server
        .client()
        .await
        .get(&opened.session_id)
        .await
        .expect("stored");
    assert_eq!(
        (info.phase, info.end_reason.as_str()),
        (v1::Phase::Parked as i32, "the server shut down")
    );
    assert_eq!(info.sample_count, 600);
}

/// The recordings decode in Python with `mcap` + `mcap-protobuf-support`. CI
/// installs both (`.ci/run`); elsewhere the test says it cannot run rather than pass silently.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recordings_decode_in_python() {
    if !common::python_has("mcap, mcap_protobuf", "mcap mcap-protobuf-support") {
        return;
    }
    let server = TestServer::start("grpc-python").await;
    let mut client = server.connection("grpc").await;
    let opened = open_default(&mut client).await;
    let states: Vec<_> = read_maneuver::read(&maneuver("b747_turn_entries.csv"))
        .expect("reads")
        .into_iter()
        .take(1000)
        .collect();
    let streamed = stream_all(&mut client, &opened.session_id, states).await;
    let info = client.close(&opened.session_id).await.expect("closes");
    let decoded = common::process::python_on_recording(
        "read_recording.py",
        &server.data_dir().join(&info.recording_path),
    );
    assert_eq!(decoded["counts"]["/vehicle_state"], 1000);
    assert_eq!(
        decoded["counts"]["/platform_command"],
        1000 + streamed.parking.len()
    );
    assert_eq!(
        decoded["metadata"],
        serde_json::json!(["session", "summary"])
    );
    assert_eq!(
        decoded["first"][2].as_array().map(Vec::len),
        Some(6),
        "six leg lengths"
    );
    assert_eq!(decoded["last"][1], v1::Phase::Parked as i32);
}

/// The .proto files compile as they are for Python (grpcio-tools) and a Python simulator can run
/// a session. CI installs grpcio-tools (`.ci/run`); elsewhere the test says it cannot run.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_python_grpc_client_runs_a_session() {
    if !common::python_has("grpc, grpc_tools", "grpcio-tools") {
        return;
    }
    let server = TestServer::start("grpc-python-client").await;
    let result = common::python_client("stream_session.py", server.addr.to_string()).await;
    assert_eq!(result["answers"], 200);
    assert_eq!(result["seqs_match"], true);
    assert!(
        result["max_x"].as_f64().is_some_and(|x| x > 0.0),
        "the surge push moved the platform forward"
    );
    assert_eq!(result["samples"], 200);
    assert_eq!(result["end_reason"], "the client ended its stream");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_stops_reading_commands_parks_its_session_with_aborted() {
    let server = TestServer::start("grpc-slow-reader").await;
    let mut client = server.connection("grpc").await;
    let mut request = open_request("moog-mb-e", "stewart-utias");
    request.watchdog_timeout_ms = 200;
    let opened = client.open(request).await.expect("opens");
    let states = read_maneuver::read(&maneuver("b747_turn_entries.csv")).expect("reads");
    let (tx, mut commands) = client.stream(&opened.session_id).await.expect("streams");
    // Send states and never read a command: the queues fill, the server gives up waiting.
    let sender = tokio::spawn(async move {
        for s in states {
            if tx.send(s).await.is_err() {
                break;
            }
        }
    });
    let mut watcher = server.connection("grpc").await;
    for _ in 0..500 {
        let info = watcher.get(&opened.session_id).await.expect("known");
        if info.phase == v1::Phase::Parked as i32 || !info.ended_at.is_empty() {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(10)).await;
    }
    // Reading again now, the client learns why it was parked.
    let status = loop {
        match commands.message().await {
            Ok(Some(_)) => {}
            Ok(None) => panic!("ends with a status"),
            Err(status) => break status,
        }
    };
    sender.abort();
    assert_eq!(status.code(), tonic::Code::Aborted, "{}", status.message());
    assert_eq!(
        status.message(),
        "parked: the stream broke: the client read no command for 200 ms"
    );
    let info = ended(&mut client, &opened.session_id).await;
    assert_eq!(info.phase, v1::Phase::Parked as i32);
    let recording = motion_server::recording::read(&server.data_dir().join(&info.recording_path))
        .expect("recording");
    let last = recording.commands.last().expect("commands");
    assert_eq!(
        last.pose,
        Some(v1::Dof6::default()),
        "parked to neutral, and recorded"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_client_drives_a_maneuver_in_every_pacing_over_both_transports_and_equals_the_replay() {
    use motion_client::drive::{Pacing, drive};
    let server = TestServer::builder("grpc-drive").zenoh().start().await;
    let input = maneuver("b747_turbulence.csv");
    let states = read_maneuver::read(&input).expect("reads");
    let replay = replay_csv(&input, "moog-mb-e", "stewart-utias");
    let head = |n: usize| {
        let text = String::from_utf8(replay.clone()).expect("utf-8");
        text.lines()
            .take(n + 1)
            .map(|l| format!("{l}\n"))
            .collect::<String>()
            .into_bytes()
    };
    for (transport, pacing, count) in ["grpc", "zenoh"].into_iter().flat_map(|t| {
        [
            (t, Pacing::Lockstep, states.len()),
            // 1 kHz, a session's top nominal rate. (At 2 kHz, with this binary's other tests
            // sharing the process's two Zenoh receive threads on 2 cores, the server's link to
            // the client congested now and then and dropped commands, as congestion control
            // `Drop` is meant to: this test is about pacing, not about a starved process.)
            (
                t,
                Pacing::Interval(std::time::Duration::from_millis(1)),
                states.len(),
            ),
            (t, Pacing::Realtime, 200),
        ]
    }) {
        let mut client = server.connection(transport).await;
        let opened = open_default(&mut client).await;
        let mut seen = 0;
        let driven = drive(
            &mut client,
            &opened.session_id,
            &states[..count],
            pacing,
            |_| seen += 1,
        )
        .await
        .expect("drives");
        let pacing = format!("{transport} {pacing:?}");
        assert!(driven.end.is_ok(), "{pacing}: {:?}", driven.end);
        assert_eq!(
            (driven.answers.len(), seen, driven.round_trips_us.len()),
            (count, count, count),
            "{pacing}"
        );
        assert_eq!(
            driven.parking.last().map(|c| c.phase),
            Some(v1::Phase::Parked as i32),
            "{pacing}: parked after the last state"
        );
        assert!(driven.round_trip_percentile_us(50.0) > 0.0);
        assert!(
            csv_of(&driven.answers) == head(count),
            "{pacing}: live ≠ replay"
        );
    }
}

/// A whole session over gRPC — engage from neutral, 15 s of turbulence with a bad state every
/// 101st, parking after the stream ends — judged from outside by [`motion_cueing::audit`] (the
/// divided differences of what is sent against the platform's limits, joints against the pose)
/// on a hexapod, the gimbal platform and the centrifuge, each ending parked at neutral.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_whole_session_from_engage_to_parked_passes_the_outside_check() {
    let server = TestServer::start("grpc-audit").await;
    let mut client = server.connection("grpc").await;
    let states: Vec<_> = read_maneuver::read(&maneuver("b747_turbulence.csv"))
        .expect("reads")
        .into_iter()
        .take(3000)
        .enumerate()
        .map(|(k, mut s)| {
            if k % 101 == 100 {
                s.specific_force.as_mut().expect("force").x = f64::NAN;
            }
            s
        })
        .collect();
    for (cueing, platform) in [
        ("moog-mb-e", "stewart-utias"),
        ("coordinated-ames", "ames-aamg"),
        ("spherical-desdemona-g-load", "desdemona"),
    ] {
        let opened = client
            .open(open_request(cueing, platform))
            .await
            .expect("opens");
        let streamed = drive_lockstep(&mut client, &opened.session_id, &states).await;
        assert!(streamed.end.is_ok(), "{platform}: {:?}", streamed.end);
        assert_eq!(
            streamed.answers.iter().filter(|c| c.rejected).count(),
            states.len() / 101,
            "{platform}: every bad state refused"
        );
        let last = streamed.parking.last().expect("parked after the stream");
        assert_eq!(last.phase, v1::Phase::Parked as i32, "{platform}");
        let mut all = streamed.answers;
        all.extend(streamed.parking);
        common::audit(platform, &all);
    }
}

/// Two streams on one HTTP/2 connection: one in lock step, one flooding states without reading a
/// command. The flooder is parked and told so (`ABORTED`, even when it reads only long after);
/// its neighbour never notices (every command, the end it asked for).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flooding_stream_never_ends_its_neighbour_on_the_same_connection() {
    let server = TestServer::start("grpc-neighbours").await;
    let client = server.client().await;
    // Clones share the connection.
    let mut neighbour = motion_client::Connection::Grpc(client.clone());
    let mut flooder = client.clone();
    let mut request = open_request("moog-mb-e", "stewart-utias");
    request.watchdog_timeout_ms = 200;
    let flooded = flooder.open(request).await.expect("opens");
    let opened = open_default(&mut neighbour).await;
    let (tx, mut flood_commands) = flooder.stream(&flooded.session_id).await.expect("streams");
    let flood = tokio::spawn(async move {
        let mut sent = 0u64;
        for k in 0..30_000u64 {
            let state =
                motion_client::vehicle_state(k, k as f64 * 0.001, [0.5, 0.0, -9.81], [0.0; 3]);
            if tx.send(state).await.is_err() {
                break;
            }
            sent += 1;
            // One message per DATA frame, as a simulator sending state by state does (h2
            // budgets small frames that nobody reads).
            tokio::task::yield_now().await;
        }
        sent
    });
    let states = read_maneuver::read(&maneuver("b747_turn_entries.csv")).expect("reads");
    let states = &states[..2000];
    let streamed = drive_lockstep(&mut neighbour, &opened.session_id, states).await;
    assert!(
        streamed.end.is_ok(),
        "the neighbour ends as it asked: {:?}",
        streamed.end
    );
    assert_eq!(streamed.answers.len(), states.len(), "every state answered");
    let flood_sent = tokio::time::timeout(std::time::Duration::from_secs(60), flood)
        .await
        .expect("the parked stream is read to its end, not left full")
        .expect("flood");
    assert_eq!(flood_sent, 30_000, "the parked stream is read to its end");
    // The flooder reads only now, long after its session ended: it is still told why.
    let mut watcher = server.connection("grpc").await;
    let info = ended(&mut watcher, &flooded.session_id).await;
    assert_eq!(
        info.end_reason,
        "the stream broke: the client read no command for 200 ms"
    );
    tokio::time::sleep(std::time::Duration::from_millis(2500)).await;
    let status = loop {
        match flood_commands.message().await {
            Ok(Some(_)) => {}
            Ok(None) => panic!("a parked stream ends with its status, not OK"),
            Err(status) => break status,
        }
    };
    assert_eq!(status.code(), tonic::Code::Aborted, "{}", status.message());
    assert_eq!(
        status.message(),
        "parked: the stream broke: the client read no command for 200 ms"
    );
}

/// Raw bytes as gRPC messages, for what the client library would never send.
#[derive(Clone, Copy, Default)]
struct RawCodec;

impl tonic::codec::Codec for RawCodec {
    type Encode = Vec<u8>;
    type Decode = Vec<u8>;
    type Encoder = RawCodec;
    type Decoder = RawCodec;
    fn encoder(&mut self) -> Self::Encoder {
        RawCodec
    }
    fn decoder(&mut self) -> Self::Decoder {
        RawCodec
    }
}

impl tonic::codec::Encoder for RawCodec {
    type Item = Vec<u8>;
    type Error = tonic::Status;
    fn encode(
        &mut self,
        item: Vec<u8>,
        dst: &mut tonic::codec::EncodeBuf<'_>,
    ) -> Result<(), tonic::Status> {
        prost::bytes::BufMut::put_slice(dst, &item);
        Ok(())
    }
}

impl tonic::codec::Decoder for RawCodec {
    type Item = Vec<u8>;
    type Error = tonic::Status;
    fn decode(
        &mut self,
        src: &mut tonic::codec::DecodeBuf<'_>,
    ) -> Result<Option<Vec<u8>>, tonic::Status> {
        let n = prost::bytes::Buf::remaining(src);
        Ok(Some(prost::bytes::Buf::copy_to_bytes(src, n).to_vec()))
    }
}

/// A stream whose messages are `messages` (raw bytes) on a session opened for it; the status
/// it ends with.
async fn stream_raw(server: &TestServer, messages: Vec<Vec<u8>>) -> tonic::Status {
    let mut client = server.connection("grpc").await;
    let opened = open_default(&mut client).await;
    let channel = tonic::transport::Channel::from_shared(server.url())
        .expect("url")
        .connect()
        .await
        .expect("connects");
    let mut grpc = tonic::client::Grpc::new(channel);
    grpc.ready().await.expect("ready");
    let mut request = tonic::Request::new(futures::stream::iter(messages));
    let metadata = request.metadata_mut();
    metadata.insert(
        motion_server::grpc::SESSION_ID_METADATA,
        opened.session_id.parse().expect("metadata"),
    );
    metadata.insert(
        motion_proto::proof::SESSION_KEY_METADATA,
        opened.session_key.parse().expect("metadata"),
    );
    let path = tonic::codegen::http::uri::PathAndQuery::from_static(
        "/motion.v1.MotionCueing/StreamSession",
    );
    let mut commands = grpc
        .streaming(request, path, RawCodec)
        .await
        .expect("the stream starts")
        .into_inner();
    loop {
        match commands.message().await {
            Ok(Some(_)) => {}
            Ok(None) => panic!("ends with a status, not OK"),
            Err(status) => break status,
        }
    }
}

/// A message the stream cannot go on after parks the session and says why with its own code:
/// over the 4 MiB limit `RESOURCE_EXHAUSTED`, not a protobuf message `INVALID_ARGUMENT`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_message_the_stream_cannot_go_on_after_ends_it_with_its_code() {
    use prost::Message as _;
    let server = TestServer::start("grpc-bad-messages").await;
    let good = |k: u64| {
        motion_client::vehicle_state(k, k as f64 * 0.005, [0.5, 0.0, -9.81], [0.0; 3])
            .encode_to_vec()
    };
    let mut too_large: Vec<Vec<u8>> = (0..5).map(good).collect();
    too_large.push(vec![0u8; 5 << 20]);
    let status = stream_raw(&server, too_large).await;
    assert_eq!(
        status.code(),
        tonic::Code::ResourceExhausted,
        "{}",
        status.message()
    );
    assert!(
        status
            .message()
            .starts_with("parked: a message the stream cannot go on after: Error, decoded message length too large"),
        "{}",
        status.message()
    );
    let mut not_protobuf: Vec<Vec<u8>> = (0..5).map(good).collect();
    not_protobuf.push(vec![0xff; 16]);
    let status = stream_raw(&server, not_protobuf).await;
    assert_eq!(
        status.code(),
        tonic::Code::InvalidArgument,
        "{}",
        status.message()
    );
    assert!(
        status
            .message()
            .starts_with("parked: a message the stream cannot go on after: failed to decode"),
        "{}",
        status.message()
    );
}

/// `--max-sessions`: the server runs at most that many sessions at once; one more is refused
/// with `RESOURCE_EXHAUSTED` naming the limit, and a place freed is taken again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_session_cap_is_the_configured_one() {
    let data = common::TempDir::new("grpc-max-sessions");
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("binds");
    let url = format!("http://{}", listener.local_addr().expect("address"));
    let options = motion_server::server::Options {
        grpc: listener,
        http: None,
        zenoh: None,
        auth_token: None,
        max_sessions: 2,
        allowed_hosts: Vec::new(),
        tls: None,
        foxglove: None,
    };
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let dir = data.0.clone();
    let server = tokio::spawn(async move {
        motion_server::server::run_with(&dir, options, async {
            let _ = stopped.await;
        })
        .await
        .expect("serves");
    });
    let mut client = loop {
        if let Ok(c) = motion_client::Client::connect(url.clone()).await {
            break c;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    };
    let request = || open_request("moog-mb-e", "stewart-utias");
    let first = client.open(request()).await.expect("the first");
    client.open(request()).await.expect("the second");
    let err = client
        .open(request())
        .await
        .expect_err("a third is one too many");
    let status = err.status().expect("a status");
    assert_eq!(status.code(), tonic::Code::ResourceExhausted);
    assert_eq!(
        status.message(),
        "2 sessions are running, the most this server runs (--max-sessions)"
    );
    client.close(&first.session_id).await.expect("closes");
    client.open(request()).await.expect("a place was freed");
    let _ = stop.send(());
    server.await.expect("stops");
}
