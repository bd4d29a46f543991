//! Replays through the service (`ReplaySession` over gRPC, `motion/v1/sessions/replay` over
//! Zenoh): a recorded live session replayed as a new session linked to it, bit-identical with its
//! own configurations, other commands with an override, paced or as fast as possible.

mod common;

use std::time::{Duration, Instant};

use common::{TestServer, fly, open_request};
use motion_client::{CommandStream, Connection, v1};

fn preset(name: &str) -> Option<v1::ConfigSource> {
    Some(v1::ConfigSource {
        source: Some(v1::config_source::Source::Preset(name.to_owned())),
    })
}

fn replay_of(parent: &str) -> v1::ReplaySessionRequest {
    v1::ReplaySessionRequest {
        parent_session_id: parent.to_owned(),
        ..Default::default()
    }
}

async fn all_commands(mut commands: CommandStream) -> Vec<v1::PlatformCommand> {
    let mut out = Vec::new();
    loop {
        match commands.message().await {
            Ok(Some(c)) => out.push(c),
            Ok(None) => return out,
            Err(status) => panic!(
                "the replay ended with {status:?} after {} commands",
                out.len()
            ),
        }
    }
}

/// Records a live gRPC session of the first `count` states of a bundled maneuver.
async fn recorded_session(server: &TestServer, count: usize) -> (String, v1::SessionInfo) {
    let request = open_request("classical-third-order", "moog-mb-e-6dof-24");
    fly(server, "b747_turn_entries.csv", count, request).await
}

async fn ended_info(client: &mut Connection, id: &str) -> v1::SessionInfo {
    for _ in 0..1000 {
        let info = client.get(id).await.expect("known");
        if !info.ended_at.is_empty() {
            return info;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    panic!("session {id} did not end");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replay_over_either_transport_is_a_linked_session_with_the_recorded_commands() {
    let server = TestServer::builder("replay-service").zenoh().start().await;
    let (parent, parent_info) = recorded_session(&server, 1500).await;
    let recorded =
        motion_server::recording::read(&server.data_dir().join(&parent_info.recording_path))
            .expect("the parent's recording");
    for transport in ["grpc", "zenoh"] {
        let mut client = server.connection(transport).await;
        let (replay, commands) = client.replay(replay_of(&parent)).await.expect("replays");
        assert_eq!(replay.parent_session_id, parent, "{transport}");
        assert_eq!(replay.state_count, 1500, "{transport}");
        assert_ne!(replay.session_id, parent, "{transport}: a new session");
        let streamed = all_commands(commands).await;
        assert!(
            streamed == recorded.commands,
            "{transport}: the replay's commands are the recorded ones, parking included ({} vs {})",
            streamed.len(),
            recorded.commands.len()
        );
        let info = ended_info(&mut client, &replay.session_id).await;
        assert_eq!(
            info.parent_session_id, parent,
            "{transport}: linked to its parent"
        );
        assert_eq!(info.phase, v1::Phase::Parked as i32, "{transport}");
        assert_eq!(info.end_reason, "the replay took the last recorded state");
        assert_eq!(info.sample_count, 1500, "{transport}");
        assert_eq!(info.cueing_toml, parent_info.cueing_toml, "{transport}");
        assert_eq!(
            info.fidelity_report_json, parent_info.fidelity_report_json,
            "{transport}: the same states through the same washout report the same fidelity"
        );
        let own = motion_server::recording::read(&server.data_dir().join(&info.recording_path))
            .expect("the replay has its own recording");
        assert_ne!(info.recording_path, parent_info.recording_path);
        assert!(
            own.commands == streamed,
            "{transport}: it recorded what it sent"
        );
        assert!(own.states == recorded.states, "{transport}");
        assert_eq!(
            own.metadata["session"]["parent_session_id"], parent,
            "{transport}: the recording names its parent"
        );
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_override_changes_the_commands_and_pacing_follows_the_recorded_clock() {
    let server = TestServer::start("replay-override").await;
    let (parent, parent_info) = recorded_session(&server, 1000).await;
    let recorded =
        motion_server::recording::read(&server.data_dir().join(&parent_info.recording_path))
            .expect("recording");
    let mut client = server.connection("grpc").await;

    let (replay, commands) = client
        .replay(v1::ReplaySessionRequest {
            cueing: preset("moog-mb-e"),
            labels: Some(v1::SessionLabels {
                notes: "moog-mb-e instead".into(),
                ..Default::default()
            }),
            ..replay_of(&parent)
        })
        .await
        .expect("replays");
    let other = all_commands(commands).await;
    let answers = |c: &[v1::PlatformCommand]| {
        c.iter()
            .filter(|c| c.phase != v1::Phase::Parking as i32 && c.phase != v1::Phase::Parked as i32)
            .count()
    };
    assert_eq!(
        answers(&other),
        answers(&recorded.commands),
        "one answer per state"
    );
    assert!(
        other != recorded.commands,
        "another washout moves the platform otherwise"
    );
    let info = ended_info(&mut client, &replay.session_id).await;
    assert_eq!(info.parent_session_id, parent);
    assert!(
        info.cueing_toml.contains("Machado"),
        "the override is in force"
    );
    assert_eq!(info.labels.expect("labels").notes, "moog-mb-e instead");

    // 1000 states at 200 Hz are 5 s of recorded time: at ×10 the replay takes at least 0.5 s
    // (a lower bound only: a loaded machine may take longer), and gives the same commands.
    let started = Instant::now();
    let (_, commands) = client
        .replay(v1::ReplaySessionRequest {
            pacing: v1::Pacing::Recorded as i32,
            speed: 10.0,
            ..replay_of(&parent)
        })
        .await
        .expect("replays");
    let paced = all_commands(commands).await;
    assert!(
        started.elapsed() >= Duration::from_millis(490),
        "{:?}",
        started.elapsed()
    );
    assert!(paced == recorded.commands, "pacing changes when, not what");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replay_closed_half_way_parks_and_bad_requests_are_named() {
    let server = TestServer::start("replay-close").await;
    let (parent, _) = recorded_session(&server, 1000).await;
    let mut client = server.connection("grpc").await;

    // Real time: 5 s; closed after a moment it parks and its stream ends normally.
    let (replay, mut commands) = client
        .replay(v1::ReplaySessionRequest {
            pacing: v1::Pacing::Recorded as i32,
            ..replay_of(&parent)
        })
        .await
        .expect("replays");
    // Closed once the platform has left neutral (a session closed at neutral is parked at once,
    // with no parking command to send).
    loop {
        let command = commands
            .message()
            .await
            .expect("a command")
            .expect("the replay goes on");
        let pose = command.pose.unwrap_or_default();
        if [pose.x, pose.y, pose.z, pose.roll, pose.pitch, pose.yaw]
            .iter()
            .any(|v| *v != 0.0)
        {
            break;
        }
    }
    let closed = client.close(&replay.session_id).await.expect("closes");
    assert!(
        closed.sample_count < 1000,
        "closed before the end: {}",
        closed.sample_count
    );
    assert_eq!(closed.phase, v1::Phase::Parked as i32);
    assert!(
        closed.end_reason.contains("closed"),
        "{}",
        closed.end_reason
    );
    let rest = all_commands(commands).await;
    assert_eq!(
        rest.last().map(|c| c.phase),
        Some(v1::Phase::Parked as i32),
        "the platform was parked"
    );

    let refused =
        |r: Result<(v1::ReplaySessionResponse, CommandStream), motion_client::ClientError>| {
            let e = r.expect_err("refused");
            let status = e.status().expect("a status").clone();
            (status.code(), status.message().to_owned())
        };
    let (code, message) = refused(client.replay(replay_of("no-such-session")).await);
    assert_eq!(
        (code, message.as_str()),
        (tonic::Code::NotFound, "no session no-such-session")
    );
    let (code, message) = refused(
        client
            .replay(v1::ReplaySessionRequest {
                pacing: v1::Pacing::Recorded as i32,
                speed: 5000.0,
                ..replay_of(&parent)
            })
            .await,
    );
    assert_eq!(code, tonic::Code::InvalidArgument);
    assert_eq!(message, "speed = 5000 is out of range (0, 1000]");
    let (code, message) = refused(
        client
            .replay(v1::ReplaySessionRequest {
                cueing: preset("nope"),
                ..replay_of(&parent)
            })
            .await,
    );
    assert_eq!(code, tonic::Code::InvalidArgument);
    assert!(message.starts_with("cueing.preset = `nope`"), "{message}");

    // A session still running, and one not recorded, cannot be replayed.
    let running = client
        .open(open_request("moog-mb-e", "stewart-utias"))
        .await
        .expect("opens");
    let (code, message) = refused(client.replay(replay_of(&running.session_id)).await);
    assert_eq!(code, tonic::Code::FailedPrecondition);
    assert!(
        message.ends_with("is still running: replay it once it has ended"),
        "{message}"
    );
    client.close(&running.session_id).await.expect("closes");
    let unrecorded = client
        .open(v1::OpenSessionRequest {
            record: Some(false),
            ..open_request("moog-mb-e", "stewart-utias")
        })
        .await
        .expect("opens");
    client.close(&unrecorded.session_id).await.expect("closes");
    let (code, message) = refused(client.replay(replay_of(&unrecorded.session_id)).await);
    assert_eq!(code, tonic::Code::FailedPrecondition);
    assert!(message.contains("was not recorded"), "{message}");
    server.stop().await;
}
