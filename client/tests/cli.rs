//! The `motion-cli` binary as a user runs it, where no server is needed to see it answer.

use std::process::{Command, Output};

fn motion_cli(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_motion-cli"))
        .args(args)
        .output()
        .expect("runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn maneuver(name: &str) -> String {
    format!("{}/maneuvers/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn an_unreachable_server_is_named() {
    let o = motion_cli(&[
        "--server",
        "http://127.0.0.1:1",
        "stream",
        "--input",
        &maneuver("b747_turbulence.csv"),
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("connecting to http://127.0.0.1:1"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_bad_maneuver_file_is_named_before_connecting() {
    let o = motion_cli(&[
        "--server",
        "http://127.0.0.1:1",
        "stream",
        "--input",
        "no/such/file.csv",
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("opening no/such/file.csv"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn pacing_options_are_exclusive_and_checked() {
    let input = maneuver("b747_turbulence.csv");
    let o = motion_cli(&["stream", "--input", &input, "--rate", "100", "--lockstep"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("cannot be used with"), "{}", stderr(&o));
    let o = motion_cli(&[
        "--server",
        "http://127.0.0.1:1",
        "stream",
        "--input",
        &input,
        "--rate=-5",
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("--rate -5 must be a rate > 0 Hz"),
        "{}",
        stderr(&o)
    );
}
