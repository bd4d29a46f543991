//! Zenoh under congestion, end to end, in a test binary of its own: these tests hold Zenoh's
//! receiving threads busy (a stuck subscriber, a flooding client), and those threads are shared
//! by every Zenoh session of the process, so they must not run beside the other Zenoh tests, nor
//! beside each other ([`ONE_AT_A_TIME`]).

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

/// Held by each test for its whole run.
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// A server with small socket buffers on its side of every link, so a reader that stops fills
/// its link within a few dozen commands.
async fn server_with_small_buffers(name: &str) -> TestServer {
    TestServer::builder(name)
        .zenoh_config(|c| {
            c.insert_json5("transport/link/tcp/so_sndbuf", "8192")
                .expect("so_sndbuf");
        })
        .start()
        .await
}

/// A monitor stuck on every session's commands: its handler stops at the first one until the
/// returned sender is dropped (it blocks one of Zenoh's receiving threads, as a slow subscriber
/// of this process would). Keep the session and the subscriber while it should stay stuck.
async fn stuck_monitor(
    endpoint: &str,
) -> (
    zenoh::Session,
    zenoh::pubsub::Subscriber<()>,
    std::sync::mpsc::Sender<()>,
) {
    let slow = raw_session(&format!("{endpoint}#so_rcvbuf=4096")).await;
    let (release, released) = std::sync::mpsc::channel::<()>();
    let released = std::sync::Mutex::new(released);
    let stuck = slow
        .declare_subscriber(keys::ALL_COMMANDS)
        .callback(move |_| {
            if let Ok(r) = released.lock() {
                let _ = r.recv_timeout(Duration::from_secs(120));
            }
        })
        .await
        .expect("subscribes");
    (slow, stuck, release)
}

/// How late a command may come in these tests: a session's watchdog, which a session that waited
/// for a stuck subscriber would pass.
const WATCHDOG_MS: u32 = 2_000;

/// Opens a Zenoh session with a watchdog of [`WATCHDOG_MS`], drives `states` in lock step (every
/// state waits for its command) and closes it.
async fn drive_watched(
    server: &TestServer,
    states: &[v1::VehicleState],
) -> (motion_client::drive::Driven, v1::SessionInfo) {
    use motion_client::drive::{Pacing, drive};
    let mut client = server.connection("zenoh").await;
    let opened = client
        .open(v1::OpenSessionRequest {
            watchdog_timeout_ms: WATCHDOG_MS,
            ..open_request("moog-mb-e", "stewart-utias")
        })
        .await
        .expect("opens");
    let driven = drive(
        &mut client,
        &opened.session_id,
        states,
        Pacing::Lockstep,
        |_| {},
    )
    .await
    .expect("drives");
    let info = client.close(&opened.session_id).await.expect("closes");
    (driven, info)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscriber_that_stops_reading_never_stalls_a_session_or_the_others() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let server = server_with_small_buffers("zenoh-slow").await;
    let endpoint = server.zenoh.clone().expect("zenoh");
    let (slow, _stuck, release) = stuck_monitor(&endpoint).await;

    // Two sessions at once, each driven in lock step: every state waits for its command.
    let states = read_maneuver::read(&maneuver("b747_turbulence.csv")).expect("reads");
    let results = futures::future::join_all([
        drive_watched(&server, &states),
        drive_watched(&server, &states),
    ])
    .await;
    let replay = replay_csv(
        &maneuver("b747_turbulence.csv"),
        "moog-mb-e",
        "stewart-utias",
    );
    for (driven, info) in &results {
        assert!(driven.end.is_ok(), "{:?}", driven.end);
        assert!(csv_of(&driven.answers) == replay, "every command, in order");
        assert_eq!(info.end_reason, "the client ended its stream");
        // Had a session waited for the stuck reader, a command would have come later than the
        // session's own watchdog tolerates from its simulator (and a blocking publisher waits
        // 5 s before giving up on a link).
        let slowest_us = driven.round_trip_percentile_us(100.0);
        assert!(
            slowest_us < f64::from(WATCHDOG_MS) * 1e3,
            "a command took {slowest_us:.0} µs: the session waited for the stuck subscriber"
        );
    }
    // (Verified when this test was written: with `Block` instead of `Drop` on the command
    // publisher, both sessions stall behind the stuck link until their watchdogs park them.)
    drop(release); // every wait in the handler ends at once
    slow.close().await.expect("closes");
}

/// A client that puts every state of a maneuver at once, reading no command: its session answers
/// each state as its link delivers it (in Zenoh's callback: no queue to fill), loses none, and a
/// simulator in lock step on another session is untouched.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_flooding_its_session_is_answered_state_by_state_and_never_holds_up_another() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let server = TestServer::builder("zenoh-flood").zenoh().start().await;
    let endpoint = server.zenoh.clone().expect("zenoh");
    let mut observer = server.connection("zenoh").await;
    let flooded = open_default(&mut observer).await;
    let id = flooded.session_id.clone();
    let raw = raw_session(&endpoint).await;
    let answers = raw
        .declare_subscriber(keys::command(&id))
        .with(FifoChannel::new(20_000))
        .await
        .expect("subscribes");
    let states = read_maneuver::read(&maneuver("b747_turbulence.csv")).expect("reads");
    // Meanwhile a simulator in lock step on its own session.
    let steady = {
        let mut client = server.connection("zenoh").await;
        let states = states.clone();
        tokio::spawn(async move {
            let opened = open_default(&mut client).await;
            drive_lockstep(&mut client, &opened.session_id, &states).await
        })
    };
    // Every state put at once, without waiting for a command.
    let publisher = raw
        .declare_publisher(keys::state(&id))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .await
        .expect("publisher");
    let key = common::session_key(&flooded);
    for state in &states {
        let mut payload = state.encode_to_vec();
        let proof = key
            .seal(motion_proto::proof::What::State, &mut payload)
            .to_vec();
        publisher
            .put(payload)
            .attachment(proof)
            .await
            .expect("puts");
    }
    // Then the end of its stream.
    let end = key.seal(motion_proto::proof::What::End, &mut []).to_vec();
    publisher
        .delete()
        .attachment(end)
        .await
        .expect("ends the stream");
    let steady = steady.await.expect("steady session");
    assert!(steady.end.is_ok(), "{:?}", steady.end);
    assert!(
        csv_of(&steady.answers)
            == replay_csv(
                &maneuver("b747_turbulence.csv"),
                "moog-mb-e",
                "stewart-utias"
            ),
        "the steady session is untouched"
    );
    // The flooded session took every state (`Block` on the flooder's link: none lost on the
    // way), refused none (good states, only early), answered each, and parked at the end of
    // its stream.
    let info = ended(&mut observer, &id).await;
    assert_eq!(info.sample_count, states.len() as u64, "every state taken");
    assert_eq!(info.rejected_count, 0);
    assert_eq!(info.end_reason, "the client ended its stream");
    // The flooder reads its commands late, so some may have been dropped on its link (congestion
    // control `Drop`); the recording holds every one the session sent, one per state, in order.
    let recording = motion_server::recording::read(&server.data_dir().join(&info.recording_path))
        .expect("recording");
    let answers_sent: Vec<u64> = recording
        .commands
        .iter()
        .filter(|c| c.phase != v1::Phase::Parking as i32 && c.phase != v1::Phase::Parked as i32)
        .map(|c| c.seq)
        .collect();
    let seqs: Vec<u64> = states.iter().map(|s| s.seq).collect();
    assert_eq!(answers_sent, seqs, "one command per state, in order");
    assert!(answers.try_recv().is_ok(), "the flooder heard its session");
    raw.close().await.expect("closes");
}

/// A replay's commands wait for room on a stuck subscriber's link (congestion control `Block`),
/// and a message waiting for room holds that link's queue for its priority. Live commands are put
/// from Zenoh's transmit thread, which also sends every link: had they shared the replay's
/// priority, each live command to that subscriber would have held the thread until Zenoh gave up
/// on the link (`wait_before_close`, 5 s), and every session with it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replay_waiting_for_a_stuck_subscriber_never_holds_up_a_live_session() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let server = server_with_small_buffers("zenoh-replay-stuck").await;
    let endpoint = server.zenoh.clone().expect("zenoh");
    // A recorded session to replay, flown before anyone is stuck.
    let (parent, parent_info) = common::fly(
        &server,
        "b747_turbulence.csv",
        5000,
        open_request("moog-mb-e", "stewart-utias"),
    )
    .await;
    let (slow, _stuck, release) = stuck_monitor(&endpoint).await;
    // The replay, as fast as its subscribers take it: it soon waits for the monitor's link.
    let mut replayer = server.connection("zenoh").await;
    let (_, mut replayed) = replayer
        .replay(v1::ReplaySessionRequest {
            parent_session_id: parent,
            ..Default::default()
        })
        .await
        .expect("replays");
    let replay = tokio::spawn(async move {
        let mut count = 0usize;
        while let Some(_command) = replayed.message().await.expect("the replay's commands") {
            count += 1;
        }
        count
    });
    tokio::time::sleep(Duration::from_millis(300)).await;
    // Meanwhile a simulator in lock step on a live session.
    let states = read_maneuver::read(&maneuver("b747_turbulence.csv")).expect("reads");
    let (driven, _) = drive_watched(&server, &states[..2000]).await;
    assert!(
        !replay.is_finished(),
        "the replay was still waiting for the monitor while the live session ran"
    );
    assert!(driven.end.is_ok(), "{:?}", driven.end);
    let offline = replay_csv(
        &maneuver("b747_turbulence.csv"),
        "moog-mb-e",
        "stewart-utias",
    );
    let offline_rows: Vec<&[u8]> = offline.split(|b| *b == b'\n').take(2001).collect();
    let live = csv_of(&driven.answers);
    let live_rows: Vec<&[u8]> = live.split(|b| *b == b'\n').take(2001).collect();
    assert!(live_rows == offline_rows, "every command, in order");
    let slowest_us = driven.round_trip_percentile_us(100.0);
    assert!(
        slowest_us < f64::from(WATCHDOG_MS) * 1e3,
        "a command took {slowest_us:.0} µs: the live session waited behind the replay"
    );
    // Released (or cut off by Zenoh), the monitor no longer holds the replay, which ends whole:
    // its own client read every command.
    drop(release);
    let count = tokio::time::timeout(Duration::from_secs(60), replay)
        .await
        .expect("the replay ends")
        .expect("the replay's reader");
    let recorded =
        motion_server::recording::read(&server.data_dir().join(&parent_info.recording_path))
            .expect("the parent's recording");
    assert_eq!(
        count,
        recorded.commands.len(),
        "every recorded command, parking included"
    );
    slow.close().await.expect("closes");
}
