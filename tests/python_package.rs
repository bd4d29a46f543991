//! The Python client package (`client/python`, `motion_client`) against a live server: its own
//! tests (sessions over gRPC and Zenoh, the REST API, recordings read into pandas, the shipped
//! protobuf modules current, the JSBSim bridge's parts), and the JSBSim bridge flying a real
//! JSBSim 737 through a session, whose commands must equal an offline replay of the states it
//! sent. The package is tested from its source (`PYTHONPATH`); CI also installs it (`.ci/run`)
//! and the Python packages it needs.

mod common;
#[path = "support/replay.rs"]
mod replay;

use std::path::{Path, PathBuf};

use common::TestServer;

/// What the package's tests and the bridge import, and the packages that hold them.
const MODULES: &str = "grpc, grpc_tools, zenoh, cryptography, mcap, mcap_protobuf, pandas, jsbsim";
const PACKAGES: &str =
    "grpcio-tools eclipse-zenoh cryptography mcap mcap-protobuf-support pandas jsbsim";

fn package_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("client/python")
}

/// `python3 ARGS…` with the package on the path and the server's endpoints in the environment.
fn python(server: &TestServer, args: &[&str]) -> tokio::process::Command {
    let mut command = tokio::process::Command::new("python3");
    command
        .args(args)
        .current_dir(package_dir())
        .env("PYTHONPATH", package_dir())
        .env("MOTION_TEST_GRPC", server.addr.to_string())
        .env(
            "MOTION_TEST_ZENOH",
            server.zenoh.as_deref().expect("the server is on Zenoh"),
        )
        .env(
            "MOTION_TEST_REST",
            format!("http://{}", server.http.expect("the server serves REST")),
        );
    command
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_python_package_passes_its_tests_against_a_live_server() {
    if !common::python_has(MODULES, PACKAGES) {
        return;
    }
    let server = TestServer::builder("python-package")
        .zenoh()
        .http()
        .start()
        .await;
    let output = python(
        &server,
        &["-m", "unittest", "discover", "-s", "tests", "-v"],
    )
    .output()
    .await
    .expect("runs python3");
    let report = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{report}");
    // Every test ran: none was skipped, and the live ones are there.
    assert!(
        report.contains("\nOK\n") && !report.contains("skipped"),
        "{report}"
    );
    for live in [
        "test_sessions.Zenoh.test_a_quiet_simulator_is_parked_by_the_watchdog",
        "test_sessions.BothTransports",
        "test_rest.RestAndRecordings.test_the_recording_reads_back_as_tables_of_what_was_sent",
        "test_generated.GeneratedModules.test_the_generated_modules_are_current",
    ] {
        assert!(report.contains(live), "{live} did not run:\n{report}");
    }
}

/// The numbers of a CSV's rows after its header, bit for bit.
fn cells(csv: &str) -> Vec<Vec<u64>> {
    csv.lines()
        .skip(1)
        .map(|row| {
            row.split(',')
                .map(|cell| cell.parse::<f64>().expect("a number").to_bits())
                .collect()
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_jsbsim_bridge_lands_a_737_through_a_session_and_its_commands_equal_an_offline_replay()
{
    if !common::python_has(MODULES, PACKAGES) {
        return;
    }
    let server = TestServer::builder("python-jsbsim")
        .zenoh()
        .http()
        .start()
        .await;
    let states = server.data.0.join("states.csv");
    let commands = server.data.0.join("commands.csv");
    let output = python(
        &server,
        &[
            "-m",
            "motion_client.jsbsim_bridge",
            "--maneuver",
            "landing",
            "--duration",
            "10",
            "--rate",
            "100",
            "--pilot",
            "jsbsim",
            // Far above what a loaded machine can stall the lock-step bridge for.
            "--watchdog-ms",
            "5000",
        ],
    )
    .arg("--server")
    .arg(server.addr.to_string())
    .arg("--states")
    .arg(&states)
    .arg("--commands")
    .arg(&commands)
    .output()
    .await
    .expect("runs python3");
    let printed = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{printed}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(
        printed.starts_with("states sent 1000, commands 1000 (+"),
        "{printed}"
    );
    assert!(
        printed.contains(": 1000 samples, 0 rejected, ended: the client ended its stream"),
        "{printed}"
    );

    let sent = std::fs::read_to_string(&states).expect("--states written");
    // A landing: in the air at first, on the runway (touchdown about 7 s in) at the end.
    let on_ground: Vec<&str> = sent
        .lines()
        .skip(1)
        .map(|row| row.split(',').nth(10).expect("on_ground"))
        .collect();
    assert_eq!((on_ground[0], on_ground[999]), ("0", "1"));
    let replayed = String::from_utf8(replay::offline_replay(sent.as_bytes(), 100.0)).expect("CSV");
    let live = std::fs::read_to_string(&commands).expect("--commands written");
    let (live, replayed) = (cells(&live), cells(&replayed));
    assert_eq!(live.len(), 1000);
    assert!(
        live == replayed,
        "the bridge's commands ≠ an offline replay of its states"
    );
}
