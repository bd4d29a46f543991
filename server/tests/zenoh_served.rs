//! The `motion-server` binary over Zenoh with Zenoh's runtimes as it sets them
//! (`motion_server::zenoh::RUNTIMES`): the other Zenoh tests run the server in their own process,
//! on Zenoh's default runtimes, which every Zenoh session of a process shares. Here the server is
//! a process of its own, and a monitor that stops reading, in this process, must not hold up its
//! sessions.

use std::process::{Command, Stdio};
use std::time::Duration;

use motion_client::drive::{Pacing, drive};
use motion_client::zenoh::ZenohClient;
use motion_client::{Connection, maneuver as read_maneuver, v1};
use motion_proto::keys;

#[path = "../../tests/support/process.rs"]
mod process;

use process::{KillOnDrop, TempDir, maneuver};

/// How late a command may come: the sessions' watchdog, which a session that waited for the
/// stuck monitor would pass.
const WATCHDOG_MS: u32 = 2_000;

/// Starts `motion-server serve` with Zenoh on a free loopback port, its side of every link with
/// a small send buffer, on the runtimes it sets itself (`ZENOH_RUNTIME` removed); returns it and
/// its Zenoh endpoint once it serves.
fn serve(dir: &TempDir) -> (KillOnDrop, String) {
    let endpoint = format!("tcp/127.0.0.1:{}", process::free_port());
    let config = dir.path("zenoh.json5");
    std::fs::write(
        &config,
        format!(
            "{{ mode: \"peer\", listen: {{ endpoints: [\"{endpoint}\"] }}, \
             transport: {{ link: {{ tcp: {{ so_sndbuf: 8192 }} }} }} }}"
        ),
    )
    .expect("writes the Zenoh configuration");
    let mut command = Command::new(env!("CARGO_BIN_EXE_motion-server"));
    process::serve_on_loopback(process::isolated(&mut command))
        .args(["--zenoh-config", &config, "--data-dir", &dir.path("data")])
        .env_remove("ZENOH_RUNTIME")
        .env("RUST_LOG", "info")
        .stderr(Stdio::piped());
    let mut server = KillOnDrop(command.spawn().expect("starts"));
    process::until_serving(&mut server.0).expect("the server logs that it serves before it exits");
    (server, endpoint)
}

/// Opens a session with a watchdog of [`WATCHDOG_MS`] on the server at `endpoint` and drives
/// `states` in lock step (every state waits for its command), then closes it.
async fn drive_watched(
    endpoint: &str,
    states: &[v1::VehicleState],
) -> (motion_client::drive::Driven, v1::SessionInfo) {
    let mut client = Connection::Zenoh(ZenohClient::connect(endpoint).await.expect("connects"));
    let opened = client
        .open(v1::OpenSessionRequest {
            watchdog_timeout_ms: WATCHDOG_MS,
            ..Default::default()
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
async fn a_monitor_that_stops_reading_never_holds_up_the_served_sessions() {
    let dir = TempDir::new("zenoh-served-stuck");
    let (_server, endpoint) = serve(&dir);
    // A monitor on every session's commands whose handler stops at the first one until released
    // (it blocks one of this process's Zenoh receiving threads), with a small receive buffer.
    let mut config = zenoh::Config::default();
    for (key, value) in [
        ("mode", "\"client\"".to_owned()),
        ("scouting/multicast/enabled", "false".to_owned()),
        (
            "connect/endpoints",
            format!("[\"{endpoint}#so_rcvbuf=4096\"]"),
        ),
    ] {
        config.insert_json5(key, &value).expect("zenoh config");
    }
    let monitor = zenoh::open(config).await.expect("joins Zenoh");
    let (release, released) = std::sync::mpsc::channel::<()>();
    let released = std::sync::Mutex::new(released);
    let received = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let counted = std::sync::Arc::clone(&received);
    let _stuck = monitor
        .declare_subscriber(keys::ALL_COMMANDS)
        .callback(move |_| {
            counted.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            if let Ok(r) = released.lock() {
                let _ = r.recv_timeout(Duration::from_secs(120));
            }
        })
        .await
        .expect("subscribes");

    // Two sessions at once, each in lock step.
    let states =
        read_maneuver::read(std::path::Path::new(&maneuver("b747_turbulence.csv"))).expect("reads");
    let results = futures::future::join_all([
        drive_watched(&endpoint, &states),
        drive_watched(&endpoint, &states),
    ])
    .await;
    for (driven, info) in &results {
        assert!(driven.end.is_ok(), "{:?}", driven.end);
        assert_eq!(
            driven.answers.len(),
            states.len(),
            "a command for every state"
        );
        assert!(
            driven
                .answers
                .iter()
                .zip(&states)
                .all(|(command, state)| command.seq == state.seq),
            "in order"
        );
        assert_eq!(info.end_reason, "the client ended its stream");
        assert_eq!(info.sample_count, states.len() as u64);
        let slowest_us = driven.round_trip_percentile_us(100.0);
        assert!(
            slowest_us < f64::from(WATCHDOG_MS) * 1e3,
            "a command took {slowest_us:.0} µs: the session waited for the stuck monitor"
        );
    }
    drop(release);
    // What was queued for the monitor comes in once it reads again. Its link was full while the
    // sessions ran: the server queues at most 16 batches of 64 KiB for it, about a megabyte,
    // and the two sessions sent it some 10,000 commands of a few hundred bytes, so it lost
    // some (congestion control `Drop`), and had the sessions waited for it, they would have
    // passed their watchdogs above.
    tokio::time::sleep(Duration::from_secs(2)).await;
    let got = received.load(std::sync::atomic::Ordering::Relaxed);
    assert!(
        got > 0 && got < 2 * states.len(),
        "the monitor got {got} of {} commands: its link never filled",
        2 * states.len()
    );
    monitor.close().await.expect("closes");
}
