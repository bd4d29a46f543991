//! The service over gRPC, end to end: a real server in-process on 127.0.0.1:0, the real client.

mod common;

use common::{TestServer, csv_of, maneuver, open_request, replay_csv, stream_all};
use motion_client::{maneuver as read_maneuver, v1};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_streamed_maneuver_equals_the_offline_replay_and_is_recorded() {
    let server = TestServer::start("grpc-replay").await;
    let mut client = server.client().await;
    let opened = client
        .open(open_request("moog-mb-e", "stewart-utias"))
        .await
        .expect("opens");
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
    let server = TestServer::start_in(data).await;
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
            let mut client = motion_client::Client::connect(url).await.expect("connects");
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
