//! A server killed with SIGKILL mid-session, then restarted on the same data directory: the
//! session is closed as aborted, and its recording is finished (every whole message, a summary
//! record, MCAP's summary section and footer) so that indexed readers open it too. And a Python
//! client over Zenoh whose server is killed is told `UNAVAILABLE` at its next state, not left
//! waiting.

use std::io::{BufRead as _, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use motion_client::{Client, maneuver, v1};

#[path = "../../tests/support/process.rs"]
mod process;

/// A `motion-server serve` process, killed on drop.
struct Server {
    /// Killed when the test ends, however it ends.
    _process: process::KillOnDrop,
    url: String,
    /// Its Zenoh endpoint.
    zenoh: String,
}

/// Starts `motion-server serve` on a free loopback port and reads the address it logs.
fn start(data_dir: &Path) -> Server {
    let zenoh = format!("tcp/127.0.0.1:{}", process::free_port());
    let mut child =
        process::serve_on_loopback(&mut Command::new(env!("CARGO_BIN_EXE_motion-server")))
            .args(["--zenoh-listen", &zenoh, "--data-dir"])
            .arg(data_dir)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("starts");
    let serving = process::until_serving(&mut child).expect("logs that it serves before exiting");
    let url = process::grpc_url(&serving);
    Server {
        _process: process::KillOnDrop(child),
        url,
        zenoh,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_server_leaves_an_aborted_session_with_a_readable_recording() {
    let data_dir =
        PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("crash-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&data_dir);
    let states = maneuver::read(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../client/maneuvers/b747_turbulence.csv"),
    )
    .expect("reads");

    let server = start(&data_dir);
    let mut client = Client::connect(server.url.clone()).await.expect("connects");
    let opened = client
        .open(v1::OpenSessionRequest {
            nominal_rate_hz: 200.0,
            watchdog_timeout_ms: 5_000,
            ..Default::default()
        })
        .await
        .expect("opens");
    let (tx, mut commands) = client.stream(&opened.session_id).await.expect("streams");
    for s in states.iter().take(400) {
        tx.send(*s).await.expect("sends");
        commands.message().await.expect("answer").expect("answer");
    }
    // Keep the session alive (states every 20 ms, inside the watchdog) until the writer has
    // flushed the first 400 states to disk, then kill the server mid-session.
    let recording = data_dir
        .join("recordings")
        .join(format!("{}.mcap", opened.session_id));
    let mut flushed = 0;
    for s in states.iter().skip(400).take(500) {
        tx.send(*s).await.expect("sends");
        commands.message().await.expect("answer").expect("answer");
        flushed = motion_server::recording::read(&recording).map_or(0, |r| r.states.len());
        if flushed >= 400 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(
        flushed >= 400,
        "the writer flushed within a few seconds ({flushed} states on disk)"
    );
    drop(server); // SIGKILL

    let server = start(&data_dir);
    let mut client = Client::connect(server.url.clone()).await.expect("connects");
    let info = client
        .get(&opened.session_id)
        .await
        .expect("known after the restart");
    assert!(
        info.end_reason.starts_with(
            "aborted: the server stopped without closing the session; its recording was \
             finished on restart with every whole message ("
        ),
        "{}",
        info.end_reason
    );
    assert_eq!(info.phase, v1::Phase::Faulted as i32);
    let read = motion_server::recording::read(&recording).expect("readable");
    assert!(read.complete, "finished on restart: it has its footer");
    assert_eq!(
        read.metadata["summary"]["end_reason"],
        "aborted: the server stopped without closing the session"
    );
    assert!(
        info.end_reason
            .contains(&format!("({} states, ", read.states.len())),
        "{}",
        info.end_reason
    );
    assert!(
        read.states.len() >= 400,
        "up to the last flush: {}",
        read.states.len()
    );
    assert_eq!(
        read.states[..400],
        states[..400],
        "what was flushed is intact"
    );
    assert_eq!(
        info.sample_count,
        read.states.len() as u64,
        "counts come from the recording"
    );
    // Python's `mcap` reader, which seeks through the summary section, reads every message.
    if Command::new("python3")
        .args(["-c", "import mcap, mcap_protobuf"])
        .output()
        .is_ok_and(|o| o.status.success())
    {
        let decoded = process::python_on_recording("read_recording.py", &recording);
        assert_eq!(
            decoded["counts"]["/vehicle_state"],
            read.states.len(),
            "the indexed reader sees every state"
        );
        assert_eq!(decoded["counts"]["/platform_command"], read.commands.len());
    } else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must install mcap, mcap-protobuf-support"
        );
        eprintln!("skipped the Python check: pip install mcap mcap-protobuf-support");
    }
    drop(server);
    let _ = std::fs::remove_dir_all(&data_dir);
}

/// A Python simulator (the `motion_client` package) over Zenoh, told to step once more after its
/// server was killed: it learns `UNAVAILABLE` from the server's liveliness token, at once.
const PYTHON_ZENOH_CLIENT: &str = r#"
import json, sys
from motion_client import MotionError, ZenohClient, vehicle_state
with ZenohClient(sys.argv[1], timeout_s=20.0) as client:
    session = client.open(rate_hz=100, watchdog_ms=5000)
    for k in range(10):
        session.step(vehicle_state(k / 100, (0.0, 0.0, -9.81), seq=k))
    print("ready", flush=True)
    sys.stdin.readline()
    try:
        session.step(vehicle_state(0.1, (0.0, 0.0, -9.81), seq=10))
        print(json.dumps({"code": "none"}))
    except MotionError as e:
        print(json.dumps({"code": e.code, "message": e.message}))
"#;

#[test]
fn a_python_zenoh_client_is_told_unavailable_when_its_server_is_killed() {
    use std::io::Write as _;
    let probe = Command::new("python3")
        .args(["-c", "import zenoh, cryptography, grpc"])
        .output();
    if !probe.is_ok_and(|o| o.status.success()) {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must install eclipse-zenoh, cryptography and grpcio"
        );
        eprintln!("skipped: python3 with eclipse-zenoh, cryptography and grpcio is not installed");
        return;
    }
    let data_dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("crash-python-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&data_dir);
    let server = start(&data_dir);
    let mut python = process::KillOnDrop(
        Command::new("python3")
            .args(["-c", PYTHON_ZENOH_CLIENT, &server.zenoh])
            .env(
                "PYTHONPATH",
                Path::new(env!("CARGO_MANIFEST_DIR")).join("../client/python"),
            )
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("runs python3"),
    );
    let mut stdout = BufReader::new(python.0.stdout.take().expect("stdout"));
    let mut line = String::new();
    stdout.read_line(&mut line).expect("reads");
    assert_eq!(line, "ready\n", "the session streamed before the kill");
    drop(server); // SIGKILL
    std::thread::sleep(Duration::from_millis(500));
    writeln!(python.0.stdin.take().expect("stdin")).expect("tells it to step");
    line.clear();
    stdout.read_line(&mut line).expect("reads");
    let told: serde_json::Value = serde_json::from_str(&line).unwrap_or_else(|_| {
        let mut errors = String::new();
        let _ = std::io::Read::read_to_string(
            &mut python.0.stderr.take().expect("stderr"),
            &mut errors,
        );
        panic!("not JSON: {line:?}\n{errors}")
    });
    assert_eq!(told["code"], "UNAVAILABLE", "{told}");
    assert!(
        told["message"]
            .as_str()
            .is_some_and(|m| m.contains("liveliness token for the session disappeared")),
        "{told}"
    );
    let _ = std::fs::remove_dir_all(&data_dir);
}
