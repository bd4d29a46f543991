//! The `motion-server` binary as a user runs it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use motion_proto::recording::RecordingWriter;

#[path = "../../tests/support/process.rs"]
mod process;

use process::{TempDir, maneuver, serving_in, stderr, stdout, until_serving};

fn motion_server(args: &[&str]) -> Output {
    process::run(env!("CARGO_BIN_EXE_motion-server"), args)
}

/// Every bundled preset is listed, one per line with its description, the descriptions starting
/// in one column.
#[test]
fn presets_lists_every_preset_with_a_description() {
    let o = motion_server(&["presets"]);
    assert!(o.status.success());
    let text = stdout(&o);
    let mut columns = std::collections::BTreeSet::new();
    for preset in motion_cueing::presets::all() {
        let line = text
            .lines()
            .find(|l| l.split_whitespace().nth(1) == Some(preset.name))
            .unwrap_or_else(|| panic!("{} listed", preset.name));
        let description = preset.description();
        assert!(!description.is_empty(), "{}", preset.name);
        let at = line
            .find(description)
            .unwrap_or_else(|| panic!("{} has its description: {line}", preset.name));
        columns.insert(at);
    }
    assert_eq!(columns.len(), 1, "descriptions aligned: {text}");
}

#[test]
fn a_shown_preset_can_be_edited_and_passed_back() {
    let dir = TempDir::new("presets-show");
    let out = dir.path("out.csv");
    let input = maneuver("b747_turbulence.csv");
    let baseline = motion_server(&["replay", "--input", &input, "--out", &out]);
    assert!(baseline.status.success(), "{}", stderr(&baseline));
    let baseline = std::fs::read(&out).expect("output");
    for (name, flag, from, to) in [
        (
            "moog-mb-e",
            "--cueing",
            "scale = [0.5, 0.5, 0.5]",
            "scale = [0.4, 0.4, 0.4]",
        ),
        (
            "stewart-utias",
            "--platform",
            "position = [0.65, 0.59, 0.52,",
            "position = [0.01, 0.01, 0.01,",
        ),
    ] {
        let shown = motion_server(&["presets", "show", name]);
        assert!(shown.status.success());
        let text = stdout(&shown);
        assert!(text.contains(from), "{name} shows `{from}`");
        let file = dir.path(&format!("{name}.toml"));
        std::fs::write(&file, text.replace(from, to)).expect("write");
        let o = motion_server(&["replay", "--input", &input, "--out", &out, flag, &file]);
        assert!(o.status.success(), "{}", stderr(&o));
        let edited = std::fs::read(&out).expect("output");
        assert!(edited != baseline, "the edit in {name} took effect");
    }
}

/// `tune` on two bundled maneuvers, one held out: it writes a configuration `replay` takes and
/// a JSON comparison, and prints the table; a bad parameter or search is named.
#[test]
fn tune_writes_a_configuration_replay_takes_and_compares_it_on_held_out_maneuvers() {
    let dir = TempDir::new("tune");
    let (out, report) = (dir.path("tuned.toml"), dir.path("tuning.json"));
    let o = motion_server(&[
        "tune",
        "--cueing",
        "moog-mb-e",
        "--input",
        &maneuver("b747_throttle_impulse.csv"),
        "--held-out",
        &maneuver("b747_turbulence.csv"),
        "--parameter",
        "translational.scale[0]=0.2..1",
        "--evaluations",
        "6",
        "--out",
        &out,
        "--report",
        &report,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let printed = stdout(&o);
    assert!(printed.starts_with("translational.scale[0]"), "{printed}");
    assert!(
        printed.contains("held out: b747_turbulence.csv"),
        "{printed}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report")).expect("JSON");
    assert_eq!(json["evaluations"], 6);
    assert_eq!(json["search"], "cma-es", "the default search");
    assert_eq!(json["parameters"][0]["key"], "translational.scale[0]");
    let rows = &json["tuned"]["per_maneuver"][0]["limited_rows"];
    assert!(rows.is_u64(), "rows limited per maneuver: {json}");
    let replayed = motion_server(&[
        "replay",
        "--input",
        &maneuver("b747_turbulence.csv"),
        "--cueing",
        &out,
        "--out",
        &dir.path("commands.csv"),
    ]);
    assert!(replayed.status.success(), "{}", stderr(&replayed));
    for (flag, value, message) in [
        (
            "--parameter",
            "translational.scale[0]",
            "parameter `translational.scale[0]`: expected KEY=LO..HI",
        ),
        (
            "--search",
            "annealing",
            "--search annealing: must be cma-es or nelder-mead",
        ),
    ] {
        let o = motion_server(&[
            "tune",
            "--cueing",
            "moog-mb-e",
            "--input",
            &maneuver("b747_throttle_impulse.csv"),
            flag,
            value,
            "--out",
            &out,
        ]);
        assert!(!o.status.success(), "{flag} {value}");
        assert!(stderr(&o).contains(message), "{}", stderr(&o));
    }
}

#[test]
fn replay_writes_commands_and_the_report() {
    let dir = TempDir::new("replay");
    let (out, report) = (dir.path("out.csv"), dir.path("report.json"));
    let o = motion_server(&[
        "replay",
        "--input",
        &maneuver("b747_throttle_impulse.csv"),
        "--out",
        &out,
        "--report",
        &report,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("PI1"),
        "table on stderr: {}",
        stderr(&o)
    );
    let csv = std::fs::read_to_string(&out).expect("output");
    assert!(csv.starts_with(
        "t,x,y,z,roll,pitch,yaw,l1,l2,l3,l4,l5,l6,sim_fx,sim_fy,sim_fz,sim_p,sim_q,sim_r,limited,rejected\n"
    ));
    assert_eq!(csv.lines().count(), 8002, "header + one row per input row");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report")).expect("JSON");
    assert_eq!(json["accepted"], 8001);
    assert_eq!(json["rejected"], 0);
    assert!(json["pi1"].as_f64().is_some_and(|v| v > 0.0));
    assert_eq!(json["channels"].as_array().map(Vec::len), Some(6));
    assert_eq!(json["workspace"].as_array().map(Vec::len), Some(6));
    // Per limited coordinate: how often limited, and the peak use of each limit, in the JSON and
    // the table on stderr.
    let limits = json["limits"].as_array().expect("limits");
    assert_eq!(limits.len(), 6);
    assert_eq!(limits[4]["coordinate"], "pitch");
    assert!(limits.iter().all(|l| {
        l["peak_acceleration_percent"]
            .as_f64()
            .is_some_and(|v| (0.0..=100.0 * (1.0 + 1e-6)).contains(&v))
    }));
    assert!(
        json["limited_fraction"]
            .as_f64()
            .is_some_and(|f| (0.0..=1.0).contains(&f))
    );
    assert!(stderr(&o).contains("peak acc %"), "{}", stderr(&o));
}

/// `motion-server replay` of a bundled maneuver through `cueing` on `platform`: the CSV's header
/// and its rows as numbers.
fn replay_rows(
    dir: &TempDir,
    maneuver_name: &str,
    cueing: &str,
    platform: &str,
) -> (String, Vec<Vec<f64>>) {
    let out = dir.path("replay.csv");
    let o = motion_server(&[
        "replay",
        "--input",
        &maneuver(maneuver_name),
        "--cueing",
        cueing,
        "--platform",
        platform,
        "--out",
        &out,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(&out).expect("output");
    let mut lines = csv.lines();
    let header = lines.next().expect("a header").to_owned();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    (header, rows)
}

/// On a gimbal platform the joint columns are named for its drives and gimbals and hold them:
/// the drives are the pose's x, y, z, and on the turn entries (mostly roll) the roll gimbal
/// follows the roll.
#[test]
fn replay_on_a_gimbal_platform_names_its_joint_columns() {
    let dir = TempDir::new("replay-gimbal");
    let (header, rows) = replay_rows(
        &dir,
        "b747_turn_entries.csv",
        "coordinated-ames",
        "ames-aamg",
    );
    assert_eq!(
        header,
        "t,x,y,z,roll,pitch,yaw,x_drive_m,y_drive_m,z_drive_m,pitch_gimbal_rad,yaw_gimbal_rad,\
         roll_gimbal_rad,sim_fx,sim_fy,sim_fz,sim_p,sim_q,sim_r,limited,rejected"
    );
    assert_eq!(rows.len(), 8001);
    let mut largest_roll = 0.0f64;
    for r in &rows {
        assert_eq!(&r[1..4], &r[7..10], "the drives are the pose's x, y, z");
        largest_roll = largest_roll.max(r[4].abs());
        // Small pitch and yaw: the roll gimbal is the roll to within their product.
        assert!(
            (r[12] - r[4]).abs() < 0.01,
            "roll gimbal {} vs roll {}",
            r[12],
            r[4]
        );
    }
    assert!(largest_roll > 0.01, "the cab rolled: {largest_roll}");
}

/// On the Desdemona centrifuge the joint columns are the arm, its drives and the cab's gimbals,
/// and they agree with the pose: the radius and arm angle of the cab's position about the centre
/// 3 m to the pilot's left, the heave its z (to 1e-12). The spherical washout on a hexapod is
/// refused, naming the platform kind it needs.
#[test]
fn replay_on_a_centrifuge_names_its_joint_columns_and_needs_one() {
    let dir = TempDir::new("replay-centrifuge");
    let (header, rows) = replay_rows(&dir, "b737_takeoff.csv", "spherical-desdemona", "desdemona");
    assert_eq!(
        header,
        "t,x,y,z,roll,pitch,yaw,central_yaw_rad,radius_m,heave_m,cab_roll_rad,cab_yaw_rad,\
         cab_pitch_rad,sim_fx,sim_fy,sim_fz,sim_p,sim_q,sim_r,limited,rejected"
    );
    assert_eq!(rows.len(), 5001);
    let mut longest_arc = 0.0f64;
    for r in &rows {
        let (x, y_from_centre) = (r[1], r[2] + 3.0);
        assert!(
            (r[8] - x.hypot(y_from_centre)).abs() < 1e-12,
            "radius {r:?}"
        );
        assert!(
            (r[7] - (-x).atan2(y_from_centre)).abs() < 1e-12,
            "arm {r:?}"
        );
        assert_eq!(r[9], r[3], "heave is z");
        longest_arc = longest_arc.max(r[7].abs() * r[8]);
    }
    assert!(longest_arc > 0.5, "the arm turned: {longest_arc} m of arc");

    let refused = motion_server(&[
        "replay",
        "--input",
        &maneuver("b737_takeoff.csv"),
        "--cueing",
        "spherical-desdemona",
        "--out",
        &dir.path("hexapod.csv"),
    ]);
    assert!(!refused.status.success());
    assert!(
        stderr(&refused).contains("kind = \"centrifuge\""),
        "{}",
        stderr(&refused)
    );
}

#[test]
fn errors_name_what_is_wrong() {
    let dir = TempDir::new("errors");
    let bad_csv = dir.path("bad.csv");
    std::fs::write(&bad_csv, "t,fx,fy,fz,p,q\n0,0,0,-9.8,0,0\n").expect("write");
    let o = motion_server(&["replay", "--input", &bad_csv, "--out", &dir.path("o.csv")]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("missing required column `r`"),
        "{}",
        stderr(&o)
    );

    let bad_toml = dir.path("bad.toml");
    let text = stdout(&motion_server(&["presets", "show", "moog-mb-e"]))
        .replace("hp_zeta = [0.9, 0.9, 0.9]", "hp_zeta = [0.9, 0.9]");
    std::fs::write(&bad_toml, text).expect("write");
    let turbulence = maneuver("b747_turbulence.csv");
    let o = motion_server(&[
        "replay",
        "--input",
        &turbulence,
        "--out",
        &dir.path("o.csv"),
        "--cueing",
        &bad_toml,
    ]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains("bad.toml") && err.contains("hp_zeta") && err.contains("length"),
        "{err}"
    );

    let o = motion_server(&[
        "replay",
        "--input",
        &turbulence,
        "--out",
        &dir.path("o.csv"),
        "--platform",
        "hexapod",
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("no platform preset named `hexapod`"),
        "{}",
        stderr(&o)
    );
}

/// A reader that closes the output before it is written (`| head`) ends the program quietly:
/// no panic, nothing on stderr.
#[cfg(unix)]
#[test]
fn a_closed_output_ends_the_program_quietly() {
    use std::io::Read as _;
    let mut child = Command::new(env!("CARGO_BIN_EXE_motion-server"))
        .arg("presets")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("runs");
    // Closed at once, before the program (still starting) has printed its first line.
    drop(child.stdout.take());
    let mut errors = String::new();
    child
        .stderr
        .take()
        .expect("stderr")
        .read_to_string(&mut errors)
        .expect("stderr");
    child.wait().expect("ends");
    assert_eq!(errors, "", "quietly");
}

/// Completion scripts for the shells clap knows, and a manual page that names every command.
#[test]
fn completions_and_the_manual_page_cover_every_command() {
    for shell in ["bash", "zsh", "fish", "elvish", "powershell"] {
        let o = motion_server(&["completions", shell]);
        assert!(o.status.success(), "{shell}: {}", stderr(&o));
        let script = stdout(&o);
        for word in ["serve", "presets", "replay", "compare", "tune", "grpc-addr"] {
            assert!(script.contains(word), "{shell} completes `{word}`");
        }
    }
    let o = motion_server(&["man"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let page = stdout(&o);
    assert!(page.contains(".TH motion-server 1"), "{page}");
    for word in [
        "serve",
        "presets",
        "replay",
        "compare",
        "tune",
        "grpc\\-addr",
    ] {
        assert!(page.contains(word), "the page names `{word}`");
    }
}

/// An error is one line, its causes after its context, even with `RUST_BACKTRACE=1` set (as on
/// many developer machines); `--backtrace` adds where it was made.
#[test]
fn an_error_is_one_line_unless_a_backtrace_is_asked_for() {
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_motion-server"))
            .args(args)
            .env("RUST_BACKTRACE", "1")
            .output()
            .expect("runs")
    };
    let o = run(&["replay", "--input", "/no/such.csv", "--out", "/no/out.csv"]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(
        stderr(&o),
        "error: opening /no/such.csv: No such file or directory (os error 2)\n"
    );
    let o = run(&["presets", "show", "nope", "--backtrace"]);
    assert_eq!(o.status.code(), Some(1));
    let text = stderr(&o);
    assert!(
        text.starts_with("error: no preset named `nope`; `motion-server presets` lists them\n"),
        "{text}"
    );
    assert!(text.contains("motion_server::run"), "a backtrace: {text}");
}

/// The line a server logs once it serves (`serving grpc=…`), or `None` if it exited first; the
/// server is killed then.
fn serving_line(command: &mut Command) -> Option<String> {
    let mut child = process::KillOnDrop(
        command
            .env("RUST_LOG", "info")
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("starts"),
    );
    until_serving(&mut child.0)
}

/// `motion-server serve` on loopback (gRPC and REST on any port, Zenoh on a free one, in a data
/// directory of `dir`), logging at info to a piped stderr, without the caller's `MOTION_*`
/// variables; and its Zenoh endpoint.
fn serve_with_zenoh(dir: &TempDir) -> (Command, String) {
    let zenoh = format!("tcp/127.0.0.1:{}", process::free_port());
    let mut command = Command::new(env!("CARGO_BIN_EXE_motion-server"));
    process::serve_on_loopback(process::isolated(&mut command))
        .args(["--zenoh-listen", &zenoh, "--data-dir", &dir.path("data")])
        .env("RUST_LOG", "info")
        .stderr(std::process::Stdio::piped());
    (command, zenoh)
}

/// `motion-server` with `serve`'s options and no command serves, as its help says; another
/// command with them is refused rather than ignoring them.
#[test]
fn with_no_command_the_server_serves_with_the_options_given() {
    let dir = TempDir::new("cli-default-serve");
    let data = dir.path("data");
    let serving = serving_line(
        Command::new(env!("CARGO_BIN_EXE_motion-server"))
            .args(["--grpc-addr", "127.0.0.1:0", "--http-addr", "127.0.0.1:0"])
            .args(["--no-zenoh", "--data-dir", &data]),
    )
    .expect("it served");
    assert!(
        serving.contains(&data),
        "in the data directory given: {serving}"
    );
    // A bare `motion-server`, configured by the environment alone (a service unit): it serves
    // with serve's variables, not the defaults.
    let from_env = dir.path("from-env");
    let serving = serving_line(
        Command::new(env!("CARGO_BIN_EXE_motion-server"))
            .env("MOTION_GRPC_ADDR", "127.0.0.1:0")
            .env("MOTION_HTTP_ADDR", "127.0.0.1:0")
            .env("MOTION_NO_ZENOH", "true")
            .env("MOTION_DATA_DIR", &from_env),
    )
    .expect("it served");
    assert!(
        serving.contains(&from_env),
        "in the data directory of MOTION_DATA_DIR: {serving}"
    );
    let o = motion_server(&["--grpc-addr", "127.0.0.1:0", "presets"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("unexpected argument '--grpc-addr'"),
        "{}",
        stderr(&o)
    );
    // Serving's variables are serving's: a bad one does not stop another command.
    let o = Command::new(env!("CARGO_BIN_EXE_motion-server"))
        .arg("presets")
        .env("MOTION_GRPC_ADDR", "not an address")
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", stderr(&o));
}

/// A second server on a data directory another one serves stops at once, saying so; once the
/// first is gone (killed: its lock goes with its process), the directory is free again.
#[test]
fn a_second_server_on_one_data_directory_is_refused_until_the_first_is_gone() {
    let dir = TempDir::new("cli-data-lock");
    let data = dir.path("data");
    let args = [
        "serve",
        "--grpc-addr",
        "127.0.0.1:0",
        "--http-addr",
        "127.0.0.1:0",
        "--no-zenoh",
        "--data-dir",
        &data,
    ];
    let mut first = process::KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_motion-server"))
            .args(args)
            .env("RUST_LOG", "info")
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("starts"),
    );
    assert!(
        until_serving(&mut first.0).is_some(),
        "the first server exited"
    );
    let second = motion_server(&args);
    assert!(!second.status.success());
    assert!(
        stderr(&second).contains(&format!(
            "another motion-server is serving the data directory {data} (it holds {data}/.lock): \
             stop it, or give this one another --data-dir"
        )),
        "{}",
        stderr(&second)
    );
    drop(first);
    assert!(
        serving_line(Command::new(env!("CARGO_BIN_EXE_motion-server")).args(args)).is_some(),
        "the directory is free once the first server is gone"
    );
}

#[test]
fn serve_names_a_bad_zenoh_endpoint_a_taken_port_and_conflicting_flags() {
    let dir = TempDir::new("cli-zenoh");
    let data = dir.path("data");
    let serve = |zenoh: &[&str]| {
        let mut args = vec![
            "serve",
            "--grpc-addr",
            "127.0.0.1:0",
            "--http-addr",
            "127.0.0.1:0",
            "--data-dir",
            &data,
        ];
        args.extend_from_slice(zenoh);
        motion_server(&args)
    };
    let o = serve(&["--zenoh-listen", "bogus"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("Zenoh configuration `listen/endpoints` = [\"bogus\"]"),
        "{}",
        stderr(&o)
    );
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("binds");
    let port = taken.local_addr().expect("address").port();
    let o = serve(&["--zenoh-listen", &format!("tcp/127.0.0.1:{port}")]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("Zenoh: opening the session"),
        "{}",
        stderr(&o)
    );
    let o = serve(&["--no-zenoh", "--zenoh-connect", "tcp/127.0.0.1:7447"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("cannot be used with"), "{}", stderr(&o));
    let o = serve(&["--no-zenoh", "--max-sessions", "0"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("--max-sessions 0 is outside 1..=4096"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn serve_refuses_to_expose_the_service_beyond_loopback_unprotected() {
    let dir = TempDir::new("cli-exposure");
    let data = dir.path("data");
    // Each is refused before anything is bound.
    let serve = |extra: &[&str]| {
        let mut args = vec!["serve", "--grpc-addr", "127.0.0.1:0", "--data-dir", &data];
        args.extend_from_slice(extra);
        motion_server(&args)
    };
    let o = serve(&["--http-addr", "0.0.0.0:0"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains(
            "refusing to serve the REST API on 0.0.0.0:0 without a token: anyone who reaches it could move the platform"
        ),
        "{}",
        stderr(&o)
    );
    let o = motion_server(&[
        "serve",
        "--grpc-addr",
        "0.0.0.0:0",
        "--http-addr",
        "127.0.0.1:0",
        "--data-dir",
        &data,
    ]);
    assert!(
        stderr(&o).contains("refusing to serve gRPC on 0.0.0.0:0 without a token"),
        "{}",
        stderr(&o)
    );
    let o = serve(&[
        "--http-addr",
        "127.0.0.1:0",
        "--auth-token",
        "a-long-shared-secret-1234",
        "--zenoh-listen",
        "tcp/192.168.1.10:7447",
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains(
            "refusing to listen for Zenoh on tcp/192.168.1.10:7447: beyond loopback Zenoh needs a tls/ endpoint"
        ),
        "{}",
        stderr(&o)
    );
    // A Zenoh configuration file is checked too: no endpoints means Zenoh's every-interface
    // default, and connecting to a remote router exposes the service as listening would.
    let file = dir.path("zenoh.json5");
    std::fs::write(&file, "{ mode: \"peer\" }").expect("writes");
    let o = serve(&["--http-addr", "127.0.0.1:0", "--zenoh-config", &file]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("refusing to listen for Zenoh on tcp/[::]"),
        "{}",
        stderr(&o)
    );
    let o = serve(&[
        "--http-addr",
        "127.0.0.1:0",
        "--zenoh-connect",
        "tcp/10.1.2.3:7447",
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("refusing to connect to Zenoh on tcp/10.1.2.3:7447"),
        "{}",
        stderr(&o)
    );
    // A token alone is not enough beyond loopback: it and the session keys would cross the
    // network in clear.
    let o = serve(&[
        "--http-addr",
        "0.0.0.0:0",
        "--auth-token",
        "a-long-shared-secret-1234",
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains(
            "refusing to serve the REST API on 0.0.0.0:0 without TLS: the token, the session keys and the states would cross the network in clear"
        ),
        "{}",
        stderr(&o)
    );
    let o = serve(&["--http-addr", "127.0.0.1:0", "--tls-cert", "cert.pem"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("--tls-cert and --tls-key go together"),
        "{}",
        stderr(&o)
    );
    let o = serve(&["--http-addr", "127.0.0.1:0", "--auth-token", "short"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains(
            "--auth-token must be 16 to 512 visible ASCII characters (it is 5 characters)"
        ),
        "{}",
        stderr(&o)
    );
}

/// Records a live session of `count` states of `maneuver` on an in-process server and returns
/// the recording's path and the commands that answered the states.
fn record_live_session(
    data: &Path,
    maneuver_csv: &str,
    count: usize,
) -> (PathBuf, Vec<motion_client::v1::PlatformCommand>) {
    let runtime = tokio::runtime::Runtime::new().expect("runtime");
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("binds");
        let url = format!("http://{}", listener.local_addr().expect("address"));
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let dir = data.to_owned();
        let server = tokio::spawn(async move {
            motion_server::server::run(&dir, listener, None, async {
                let _ = stopped.await;
            })
            .await
            .expect("serves");
        });
        let mut client = None;
        for _ in 0..100 {
            if let Ok(c) = motion_client::Client::connect(url.clone()).await {
                client = Some(c);
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        }
        let mut client = motion_client::Connection::Grpc(client.expect("connects"));
        let opened = client
            .open(motion_client::v1::OpenSessionRequest {
                nominal_rate_hz: 200.0,
                watchdog_timeout_ms: 5_000,
                ..Default::default()
            })
            .await
            .expect("opens");
        let states = motion_client::maneuver::read(Path::new(maneuver_csv)).expect("reads");
        let driven = motion_client::drive::drive(
            &mut client,
            &opened.session_id,
            &states[..count],
            motion_client::drive::Pacing::Lockstep,
            |_| {},
        )
        .await
        .expect("drives");
        let info = client.close(&opened.session_id).await.expect("closes");
        let _ = stop.send(());
        server.await.expect("server");
        (data.join(info.recording_path), driven.answers)
    })
}

#[test]
fn replay_of_a_recording_gives_its_commands_and_takes_overrides() {
    let dir = TempDir::new("cli-replay-mcap");
    let (recording, answers) =
        record_live_session(&dir.0.join("data"), &maneuver("b747_turbulence.csv"), 800);
    let recording = recording.to_string_lossy().into_owned();
    let mut live = Vec::new();
    motion_proto::csv::write_header(&mut live, &motion_proto::csv::Layout::HEXAPOD)
        .expect("writes");
    for c in &answers {
        motion_proto::csv::write_row(&mut live, &motion_proto::csv::Layout::HEXAPOD, c)
            .expect("writes");
    }
    let out = dir.path("replayed.csv");
    let o = motion_server(&["replay", "--input", &recording, "--out", &out]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::read(&out).expect("written") == live,
        "the replay of the recording is the live session's commands"
    );
    assert!(
        stderr(&o).contains("PI1"),
        "the fidelity report: {}",
        stderr(&o)
    );
    let other = dir.path("other.csv");
    let o = motion_server(&[
        "replay",
        "--input",
        &recording,
        "--out",
        &other,
        "--cueing",
        "classical-third-order",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let other = std::fs::read(&other).expect("written");
    assert_eq!(
        other.iter().filter(|&&b| b == b'\n').count(),
        live.iter().filter(|&&b| b == b'\n').count()
    );
    assert!(
        other != live,
        "another washout moves the platform otherwise"
    );
    // Into MCAP: a recording of the replay, with the live session's commands and parking, that
    // replays to the same commands again and records the override it ran with.
    let recorded = motion_server::recording::read(Path::new(&recording)).expect("reads");
    let as_mcap = dir.path("replayed.mcap");
    let o = motion_server(&["replay", "--input", &recording, "--out", &as_mcap]);
    assert!(o.status.success(), "{}", stderr(&o));
    let replayed = motion_server::recording::read(Path::new(&as_mcap)).expect("a recording");
    assert!(replayed.complete);
    assert!(replayed.states == recorded.states);
    assert!(
        replayed.commands == recorded.commands,
        "bit-identical, parking included"
    );
    let session = &replayed.metadata["session"];
    assert_eq!(session["replay_of"], recording);
    assert_eq!(
        session["parent_session_id"],
        recorded.metadata["session"]["session_id"]
    );
    assert_eq!(
        replayed.metadata["summary"]["end_reason"],
        "replayed offline"
    );
    let again = dir.path("again.csv");
    let o = motion_server(&["replay", "--input", &as_mcap, "--out", &again]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::read(&again).expect("written") == live,
        "the output replays as its input"
    );
    let other_mcap = dir.path("other.mcap");
    let o = motion_server(&[
        "replay",
        "--input",
        &recording,
        "--out",
        &other_mcap,
        "--cueing",
        "classical-third-order",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let other_recording = motion_server::recording::read(Path::new(&other_mcap)).expect("reads");
    assert_eq!(
        other_recording.metadata["session"]["cueing_toml"],
        motion_cueing::presets::find(
            motion_cueing::presets::PresetKind::Cueing,
            "classical-third-order"
        )
        .expect("preset")
        .toml
    );
    let o = motion_server(&[
        "replay",
        "--input",
        &maneuver("b747_turbulence.csv"),
        "--out",
        &as_mcap,
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("a replay is written as MCAP only from a recording"),
        "{}",
        stderr(&o)
    );
    // Not a recording: named.
    let fake = dir.path("fake.mcap");
    std::fs::write(&fake, "t,fx\n0,0\n").expect("writes");
    let o = motion_server(&["replay", "--input", &fake, "--out", &out]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("fake.mcap: not an MCAP recording"),
        "{}",
        stderr(&o)
    );
    // Written over its own input, however spelled: refused before anything is touched.
    let before = std::fs::read(&recording).expect("reads");
    let file_name = Path::new(&recording).file_name().expect("a file");
    let spelled_otherwise = Path::new(&recording)
        .parent()
        .expect("a directory")
        .join(".")
        .join(file_name);
    for (flag, target) in [
        ("--out", recording.clone()),
        ("--out", spelled_otherwise.to_string_lossy().into_owned()),
        ("--report", recording.clone()),
    ] {
        let mut args = vec!["replay", "--input", &recording, "--out", &as_mcap];
        if flag == "--out" {
            args[4] = &target;
        } else {
            args.extend(["--report", &target]);
        }
        let o = motion_server(&args);
        assert!(!o.status.success(), "{flag} {target}");
        assert!(
            stderr(&o).contains("that is the input; write it to another file"),
            "{}",
            stderr(&o)
        );
    }
    assert!(
        std::fs::read(&recording).expect("reads") == before,
        "the input is intact"
    );
    // A recording that answered a message it does not hold: refused once read, and the output it
    // could not finish is not left behind.
    let doctored = dir.path("doctored.mcap");
    let file = std::fs::File::create(&doctored).expect("created");
    let mut writer =
        RecordingWriter::new(file, recorded.metadata["session"].clone()).expect("writer");
    for (i, (state, command)) in recorded.states.iter().zip(&recorded.commands).enumerate() {
        writer.state(i as u64, state).expect("state");
        writer.command(i as u64, command).expect("command");
        if i == 100 {
            writer.command(i as u64, command).expect("command");
        }
    }
    writer.finish().expect("finished");
    let refused = dir.path("refused.mcap");
    let o = motion_server(&["replay", "--input", &doctored, "--out", &refused]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("1 answers to messages that were not vehicle states"),
        "{}",
        stderr(&o)
    );
    assert!(
        !Path::new(&refused).exists(),
        "the unfinished output is removed"
    );
    // A recording cut short (its server was killed after flushing its chunks of a hundred
    // states): replayed as far as it goes, and said so.
    let mut bytes = std::io::Cursor::new(Vec::new());
    let mut writer =
        RecordingWriter::new(&mut bytes, recorded.metadata["session"].clone()).expect("writer");
    for (i, (state, command)) in recorded.states.iter().zip(&recorded.commands).enumerate() {
        writer.state(i as u64, state).expect("state");
        writer.command(i as u64, command).expect("command");
        if i % 100 == 99 {
            writer.flush().expect("flushed");
        }
    }
    writer.finish().expect("finished");
    let bytes = bytes.into_inner();
    let cut = dir.path("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 4]).expect("writes");
    let o = motion_server(&["replay", "--input", &cut, "--out", &refused]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("cut.mcap: the recording ends early"),
        "{}",
        stderr(&o)
    );
    let partial = motion_server::recording::read(Path::new(&refused)).expect("reads");
    assert!(partial.complete);
    let held = motion_server::recording::read(Path::new(&cut)).expect("reads");
    assert!(!held.complete);
    assert!(held.states.len() >= 400 && held.states.len() < 800);
    assert!(partial.states == held.states);
}

#[test]
fn compare_puts_the_recorded_washout_and_others_side_by_side() {
    let dir = TempDir::new("cli-compare");
    let (recording, _) = record_live_session(
        &dir.0.join("data"),
        &maneuver("b747_turn_entries.csv"),
        1500,
    );
    let recording = recording.to_string_lossy().into_owned();
    let json = dir.path("compare.json");
    let o = motion_server(&[
        "compare",
        "--input",
        &recording,
        "--cueing",
        "classical-third-order",
        "--json",
        &json,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = stdout(&o);
    let header = table.lines().next().unwrap_or("");
    assert!(
        header.contains("recorded") && header.contains("classical-third-order"),
        "{table}"
    );
    // The recorded column is the recording's own replay: its PI1 is what `replay` reports.
    let report = dir.path("report.json");
    let o = motion_server(&[
        "replay",
        "--input",
        &recording,
        "--out",
        &dir.path("out.csv"),
        "--report",
        &report,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let replayed: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report")).expect("json");
    let compared: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("json");
    assert_eq!(compared["recorded"]["pi1"], replayed["pi1"]);
    assert_ne!(
        compared["recorded"]["pi1"], compared["classical-third-order"]["pi1"],
        "another washout scores otherwise"
    );
    let pi1: Vec<&str> = table
        .lines()
        .find(|l| l.starts_with("PI1"))
        .map(|l| l.split_whitespace().skip(1).collect())
        .unwrap_or_default();
    assert_eq!(pi1.len(), 2, "{table}");
    for label in [
        "PI2",
        "limited samples",
        "rms error fx",
        "above threshold p s",
        "perceived above p s",
        "workspace pitch %",
        "limited %",
        "limited roll %",
        "peak pitch acc %",
    ] {
        assert!(
            table.lines().any(|l| l.starts_with(label)),
            "{label}: {table}"
        );
    }
    let o = motion_server(&["compare", "--input", &recording]);
    assert!(!o.status.success(), "a washout to compare with is required");
}

/// `recorded`'s messages written again as a live session writes them, its chunks closed every
/// hundred states (as a server closes them every second), each state's bytes as `encode` gives
/// them.
fn rechunked(
    recorded: &motion_server::recording::Recording,
    encode: impl Fn(usize, &motion_proto::v1::VehicleState) -> Vec<u8>,
) -> Vec<u8> {
    let mut bytes = std::io::Cursor::new(Vec::new());
    let mut writer =
        RecordingWriter::new(&mut bytes, recorded.metadata["session"].clone()).expect("writer");
    let mut commands = recorded.commands.iter();
    for (i, state) in recorded.states.iter().enumerate() {
        let ns = i as u64 * 5_000_000;
        writer
            .encoded_state(ns, state.time_s, &encode(i, state))
            .expect("state");
        writer
            .command(ns, commands.next().expect("an answer"))
            .expect("command");
        if i % 100 == 99 {
            writer.flush().expect("flushed");
        }
    }
    for parking in commands {
        writer.command(0, parking).expect("command");
    }
    writer.finish().expect("finished");
    bytes.into_inner()
}

/// The chunks of a finished recording: (start, length) in the file, in order.
fn chunks(bytes: &[u8]) -> Vec<(usize, usize)> {
    let summary = mcap::Summary::read(bytes)
        .expect("a summary")
        .expect("a summary");
    summary
        .chunk_indexes
        .iter()
        .map(|c| (c.chunk_start_offset as usize, c.chunk_length as usize))
        .collect()
}

/// The commands as CSV rows after the hexapod's header.
fn csv_of(commands: &[motion_client::v1::PlatformCommand]) -> Vec<u8> {
    let mut csv = Vec::new();
    let layout = motion_proto::csv::Layout::HEXAPOD;
    motion_proto::csv::write_header(&mut csv, &layout).expect("writes");
    for c in commands {
        motion_proto::csv::write_row(&mut csv, &layout, c).expect("writes");
    }
    csv
}

/// Files in `dir` whose name starts with a dot (a replay's output under its temporary name).
fn hidden_files(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .expect("lists")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|name| name.starts_with('.'))
        .collect()
}

/// Replays a damaged recording into CSV and into MCAP: each refused with the damage named and
/// nothing written (an earlier output of that name left as it was), then with `--partial`
/// replayed up to the damage, said so on stderr, each output holding exactly the `whole` states
/// before it. The damage is at `message` (states and commands counted from 0), the reader's or
/// decoder's error starting with `detail`. Returns the MCAP output.
fn damaged_replays(
    dir: &TempDir,
    name: &str,
    bytes: &[u8],
    (message, whole, detail): (usize, usize, &str),
    answers: &[motion_client::v1::PlatformCommand],
) -> motion_server::recording::Recording {
    let input = dir.path(&format!("{name}.mcap"));
    std::fs::write(&input, bytes).expect("writes");
    let csv = dir.path(&format!("{name}.csv"));
    let mcap = dir.path(&format!("{name}-replayed.mcap"));
    for out in [&csv, &mcap] {
        std::fs::write(out, "an earlier output\n").expect("writes");
        let o = motion_server(&["replay", "--input", &input, "--out", out]);
        assert!(!o.status.success(), "{out}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains(&format!(
                "{name}.mcap: damaged at message {message} of the recording (states and commands \
                 counted together from 0; {whole} whole states come before it): {detail}"
            )) && err.contains(&format!(
                "; nothing was written to {out} (give --partial to replay the {whole} whole \
                 states before the damage)"
            )),
            "{out}: {err}"
        );
        assert_eq!(
            std::fs::read_to_string(out).expect("reads"),
            "an earlier output\n",
            "{out}: untouched"
        );
        assert!(
            hidden_files(&dir.0).is_empty(),
            "{:?}",
            hidden_files(&dir.0)
        );
        std::fs::remove_file(out).expect("removes");
        let o = motion_server(&["replay", "--input", &input, "--out", out]);
        assert!(!o.status.success(), "{out}: {}", stderr(&o));
        assert!(!Path::new(out).exists(), "{out}: no output is left behind");
        assert!(
            hidden_files(&dir.0).is_empty(),
            "{:?}",
            hidden_files(&dir.0)
        );

        let o = motion_server(&["replay", "--input", &input, "--out", out, "--partial"]);
        assert!(o.status.success(), "{out}: {}", stderr(&o));
        let warning = stderr(&o)
            .lines()
            .find(|l| l.starts_with("warning: "))
            .map(str::to_owned)
            .unwrap_or_default();
        assert!(
            warning.contains(&format!(
                "{name}.mcap: partial replay of a damaged recording: replayed the {whole} states \
                 before the damage at message {message} (states and commands counted together \
                 from 0): {detail}"
            )),
            "{out}: {}",
            stderr(&o)
        );
        assert!(
            hidden_files(&dir.0).is_empty(),
            "{:?}",
            hidden_files(&dir.0)
        );
    }
    assert!(
        std::fs::read(&csv).expect("written") == csv_of(&answers[..whole]),
        "the CSV holds the answers to the {whole} states before the damage"
    );
    let replayed = motion_server::recording::read(Path::new(&mcap)).expect("a recording");
    assert!(replayed.complete);
    assert_eq!(replayed.states.len(), whole);
    assert!(
        replayed.metadata["summary"]["partial"].starts_with(&format!(
            "partial: the input is damaged; this replays its {whole} states"
        )),
        "{:?}",
        replayed.metadata["summary"]
    );
    replayed
}

#[test]
fn a_damaged_recording_is_refused_unless_replayed_partially() {
    let dir = TempDir::new("cli-replay-damaged");
    let (recording, answers) =
        record_live_session(&dir.0.join("data"), &maneuver("b747_turbulence.csv"), 800);
    let recorded = motion_server::recording::read(&recording).expect("reads");
    let bytes = rechunked(&recorded, |_, state| prost::Message::encode_to_vec(state));
    let chunks = chunks(&bytes);
    // The schemas and channels, eight of a hundred states and their answers, the parking.
    assert_eq!(chunks.len(), 10, "{chunks:?}");
    // Chunk 5 holds states 400 to 499, and before it come 400 states and their 400 answers.
    let (start, len) = chunks[5];
    let streamed_before = {
        let mut reader = motion_proto::recording::StateReader::from_bytes(&bytes[..start], "cut")
            .expect("opens");
        let mut batch = motion_proto::recording::StateBatch::default();
        reader.read_states(&mut batch, usize::MAX).expect("reads")
    };
    assert_eq!(streamed_before, 400);

    // Bytes overwritten in the middle of the chunk.
    let mut overwritten = bytes.clone();
    for b in &mut overwritten[start + len / 2..start + len / 2 + 16] {
        *b ^= 0x5a;
    }
    let detail = format!("the chunk at byte {start}, which holds it, does not read: ");
    let damage = (800, 400, detail.as_str());
    let replayed = damaged_replays(&dir, "overwritten", &overwritten, damage, &answers);
    assert!(replayed.states == recorded.states[..400]);
    // As the recording cut right before the damaged chunk replays (which ends early).
    let cut = dir.path("cut.mcap");
    std::fs::write(&cut, &bytes[..start]).expect("writes");
    let cut_replayed = dir.path("cut-replayed.mcap");
    let o = motion_server(&["replay", "--input", &cut, "--out", &cut_replayed]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("cut.mcap: the recording ends early"));
    let cut_replayed = motion_server::recording::read(Path::new(&cut_replayed)).expect("reads");
    assert!(replayed.states == cut_replayed.states);
    assert!(replayed.commands == cut_replayed.commands);

    // A chunk cut short in the middle of the file: the rest of the file follows it.
    let cut_short = [&bytes[..start + len / 2], &bytes[start + len / 2 + 500..]].concat();
    damaged_replays(&dir, "cut-short", &cut_short, damage, &answers);

    // The damage is named: what the reader says of the chunk.
    let o = motion_server(&[
        "replay",
        "--input",
        &dir.path("overwritten.mcap"),
        "--out",
        &dir.path("o.csv"),
    ]);
    let err = stderr(&o);
    assert!(
        err.contains("Chunk CRC failed") || err.contains("decompression"),
        "{err}"
    );
}

#[test]
fn a_state_that_does_not_decode_is_damage_and_a_killed_writer_is_not() {
    let dir = TempDir::new("cli-replay-undecodable");
    let (recording, answers) =
        record_live_session(&dir.0.join("data"), &maneuver("b747_turbulence.csv"), 800);
    let recorded = motion_server::recording::read(&recording).expect("reads");
    // State 450 is no protobuf message: message 900, after 450 states and their answers.
    let bytes = rechunked(&recorded, |i, state| {
        if i == 450 {
            vec![0xff, 0xff, 0xff]
        } else {
            prost::Message::encode_to_vec(state)
        }
    });
    let (start, _) = chunks(&bytes)[5];
    let detail = format!(
        "the chunk at byte {start} holds it, and it does not decode as a state (state 450 on \
         /vehicle_state): "
    );
    let replayed = damaged_replays(&dir, "undecodable", &bytes, (900, 450, &detail), &answers);
    assert!(replayed.states == recorded.states[..450]);
    // Damaged at its first state: nothing to replay, --partial or not.
    let first = dir.path("first.mcap");
    std::fs::write(
        &first,
        rechunked(&recorded, |i, state| {
            if i == 0 {
                vec![0xff, 0xff, 0xff]
            } else {
                prost::Message::encode_to_vec(state)
            }
        }),
    )
    .expect("writes");
    for out in ["first.csv", "first-replayed.mcap"] {
        for partial in [false, true] {
            let out = dir.path(out);
            let mut args = vec!["replay", "--input", &first, "--out", &out];
            if partial {
                args.push("--partial");
            }
            let o = motion_server(&args);
            assert!(!o.status.success());
            assert!(
                stderr(&o).contains(
                    "first.mcap: damaged at message 0 of the recording (states and commands \
                     counted together from 0; 0 whole states come before it)"
                ) && stderr(&o).contains("nothing to replay, nothing was written to"),
                "{}",
                stderr(&o)
            );
            assert!(!Path::new(&out).exists());
        }
    }

    // A writer killed after 650 states (its last chunks flushed at 600): no damage, with or
    // without --partial; replayed as far as it goes, and said so.
    let mut killed = std::io::Cursor::new(Vec::new());
    let mut writer =
        RecordingWriter::new(&mut killed, recorded.metadata["session"].clone()).expect("writer");
    for (i, (state, command)) in recorded.states.iter().zip(&recorded.commands).enumerate() {
        if i == 650 {
            break;
        }
        writer.state(i as u64, state).expect("state");
        writer.command(i as u64, command).expect("command");
        if i % 100 == 99 {
            writer.flush().expect("flushed");
        }
    }
    let _ = writer.abandon();
    let killed_path = dir.path("killed.mcap");
    std::fs::write(&killed_path, killed.into_inner()).expect("writes");
    let held = motion_server::recording::read(Path::new(&killed_path)).expect("reads");
    assert!(!held.complete && held.states.len() >= 600);
    for out in ["killed.csv", "killed-replayed.mcap"] {
        for partial in [false, true] {
            let out = dir.path(out);
            let mut args = vec!["replay", "--input", &killed_path, "--out", &out];
            if partial {
                args.push("--partial");
            }
            let o = motion_server(&args);
            assert!(o.status.success(), "{}", stderr(&o));
            assert!(
                stderr(&o).contains("killed.mcap: the recording ends early")
                    && !stderr(&o).contains("warning"),
                "{}",
                stderr(&o)
            );
            if out.ends_with(".csv") {
                assert!(
                    std::fs::read(&out).expect("written") == csv_of(&answers[..held.states.len()])
                );
            } else {
                let replayed = motion_server::recording::read(Path::new(&out)).expect("reads");
                assert!(replayed.states == held.states);
                assert!(!replayed.metadata["summary"].contains_key("partial"));
            }
        }
    }
    // --partial is for recordings.
    let o = motion_server(&[
        "replay",
        "--input",
        &maneuver("b747_turbulence.csv"),
        "--out",
        &dir.path("o.csv"),
        "--partial",
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("--partial replays a damaged recording"),
        "{}",
        stderr(&o)
    );
}

/// The names of a serving server's threads, with `ZENOH_RUNTIME` as `runtime` gives it (`None`:
/// unset), once it has said it serves (Zenoh listening on a loopback port) and a Zenoh client
/// has connected.
#[cfg(target_os = "linux")]
fn serving_threads(runtime: Option<&str>) -> Vec<String> {
    let dir = TempDir::new("cli-zenoh-runtimes");
    let (mut command, zenoh) = serve_with_zenoh(&dir);
    match runtime {
        Some(runtime) => command.env("ZENOH_RUNTIME", runtime),
        None => command.env_remove("ZENOH_RUNTIME"),
    };
    let mut server = process::KillOnDrop(command.spawn().expect("starts"));
    assert!(until_serving(&mut server.0).is_some(), "the server exited");
    // A client's link, so the server has one to read and transmit on.
    let runtime = tokio::runtime::Runtime::new().expect("a runtime");
    let _client = runtime.block_on(async {
        let client = motion_client::zenoh::ZenohClient::connect(&zenoh)
            .await
            .expect("connects");
        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
        client
    });
    let tasks = format!("/proc/{}/task", server.0.id());
    std::fs::read_dir(&tasks)
        .expect("the server's threads")
        .filter_map(|task| std::fs::read_to_string(task.ok()?.path().join("comm")).ok())
        .map(|name| name.trim().to_owned())
        .collect()
}

/// The server reads its Zenoh links on the threads their sockets wake, Zenoh's `app` runtime,
/// with no `acc` or `rx` runtime to hand each message on to, and transmits on a thread of its own
/// (`motion_server::zenoh::RUNTIMES`), a client's link open; a `ZENOH_RUNTIME` of the user's is
/// kept.
#[cfg(target_os = "linux")]
#[test]
fn zenoh_reads_links_where_their_sockets_wake_unless_zenoh_runtime_says_otherwise() {
    let ours = serving_threads(None);
    assert!(ours.iter().any(|t| t == "tx-0"), "tx-0 in {ours:?}");
    assert!(
        !ours
            .iter()
            .any(|t| t.starts_with("acc-") || t.starts_with("rx-")),
        "no acceptor or receiving runtime of its own: {ours:?}"
    );
    let theirs = serving_threads(Some("(app: (worker_threads: 2))"));
    for name in ["acc-0", "rx-0", "tx-0"] {
        assert!(
            theirs.iter().any(|t| t == name),
            "the user's runtimes: {name} in {theirs:?}"
        );
    }
}

/// A server whose log goes nowhere any more (its stderr a pipe whose reader went away, as with
/// `motion-server serve 2>&1 | head`) keeps serving: sessions open and stream over gRPC and
/// Zenoh, their log lines lost.
#[test]
fn a_server_whose_log_is_closed_keeps_serving() {
    let dir = TempDir::new("cli-closed-log");
    let (mut command, zenoh) = serve_with_zenoh(&dir);
    let mut server = process::KillOnDrop(command.spawn().expect("starts"));
    let mut log = std::io::BufReader::new(server.0.stderr.take().expect("stderr"));
    let serving = serving_in(&mut log).expect("the server serves");
    drop(log);
    let grpc = process::grpc_url(&serving);
    let states = motion_client::maneuver::read(Path::new(&maneuver("b747_turbulence.csv")))
        .expect("reads")
        .into_iter()
        .take(200)
        .collect::<Vec<_>>();
    let runtime = tokio::runtime::Runtime::new().expect("a runtime");
    runtime.block_on(async {
        let connections = [
            motion_client::Connection::Grpc(
                motion_client::Client::connect(grpc)
                    .await
                    .expect("connects"),
            ),
            motion_client::Connection::Zenoh(
                motion_client::zenoh::ZenohClient::connect(&zenoh)
                    .await
                    .expect("connects"),
            ),
        ];
        for mut client in connections {
            let opened = client.open(Default::default()).await.expect("opens");
            let driven = motion_client::drive::drive(
                &mut client,
                &opened.session_id,
                &states,
                motion_client::drive::Pacing::Lockstep,
                |_| {},
            )
            .await
            .expect("drives");
            assert!(driven.end.is_ok(), "{:?}", driven.end);
            assert_eq!(driven.answers.len(), states.len());
        }
    });
    assert!(
        server.0.try_wait().expect("waits").is_none(),
        "still serving"
    );
}
