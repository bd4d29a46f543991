//! The `motion-cli` binary as a user runs it, where no server is needed to see it answer.

use std::process::{Command, Output};

#[path = "../../tests/support/process.rs"]
mod process;
#[path = "../../tests/support/replay.rs"]
mod replay;

use process::{maneuver, stderr, stdout};

fn motion_cli(args: &[&str]) -> Output {
    process::run(env!("CARGO_BIN_EXE_motion-cli"), args)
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

/// An error is one line, its causes after its context, even with `RUST_BACKTRACE=1` set; the
/// backtrace only with `--backtrace`.
#[test]
fn an_error_is_one_line_unless_a_backtrace_is_asked_for() {
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_motion-cli"))
            .args(["stream", "--input", "no/such/file.csv"])
            .args(extra)
            .env("RUST_BACKTRACE", "1")
            .output()
            .expect("runs")
    };
    let o = run(&[]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(
        stderr(&o),
        "error: opening no/such/file.csv: No such file or directory (os error 2)\n"
    );
    let o = run(&["--backtrace"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).lines().count() > 3, "{}", stderr(&o));
}

/// Completion scripts for the shells clap knows, and a manual page that names every command.
#[test]
fn completions_and_the_manual_page_cover_every_command() {
    for shell in ["bash", "zsh", "fish", "elvish", "powershell"] {
        let o = motion_cli(&["completions", shell]);
        assert!(o.status.success(), "{shell}: {}", stderr(&o));
        let script = stdout(&o);
        for command in ["stream", "bridge", "sessions", "campaign", "plot"] {
            assert!(script.contains(command), "{shell} completes `{command}`");
        }
    }
    let o = motion_cli(&["man"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let page = stdout(&o);
    assert!(page.contains(".TH motion-cli 1"), "{page}");
    for command in [
        "stream",
        "bridge",
        "sessions",
        "campaign",
        "plot",
        "completions",
    ] {
        assert!(page.contains(command), "the page names `{command}`");
    }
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

/// A real server (gRPC and Zenoh on free loopback ports) on a runtime of its own; stops on drop.
struct Server {
    grpc: String,
    http: String,
    zenoh: String,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
    data: std::path::PathBuf,
}

impl Server {
    fn start(name: &str) -> Self {
        Self::start_with_token(name, None)
    }

    /// A server whose REST API and gRPC service require `token`, if any.
    fn start_with_token(name: &str, token: Option<&str>) -> Self {
        let data = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&data);
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let zenoh = format!("tcp/127.0.0.1:{port}");
        let config = motion_server::zenoh::ZenohOptions {
            listen: vec![zenoh.clone()],
            ..Default::default()
        }
        .config()
        .expect("zenoh config");
        let runtime = tokio::runtime::Runtime::new().expect("runtime");
        let listener = runtime
            .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
            .expect("binds");
        let grpc = format!("http://{}", listener.local_addr().expect("address"));
        let http_listener = runtime
            .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
            .expect("binds");
        let http = format!("http://{}", http_listener.local_addr().expect("address"));
        let options = motion_server::server::Options {
            grpc: listener,
            http: Some(http_listener),
            zenoh: Some(config),
            auth_token: token.map(|t| motion_server::auth::AuthToken::new(t).expect("valid")),
            max_sessions: motion_server::sessions::MAX_SESSIONS,
            allowed_hosts: Vec::new(),
            tls: None,
            foxglove: None,
        };
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let dir = data.clone();
        let thread = std::thread::spawn(move || {
            runtime.block_on(async move {
                motion_server::server::run_with(&dir, options, async {
                    let _ = stopped.await;
                })
                .await
                .expect("serves");
            });
        });
        Self {
            grpc,
            http,
            zenoh,
            stop: Some(stop),
            thread: Some(thread),
            data,
        }
    }
}

impl Server {
    /// Waits (at most 10 s) until the server's Zenoh endpoint takes a client: a bridge connects
    /// before it waits for its simulator, and fails if nothing listens yet.
    fn wait_for_zenoh(&self) {
        let runtime = tokio::runtime::Runtime::new().expect("runtime");
        for _ in 0..100 {
            if runtime
                .block_on(motion_client::zenoh::ZenohClient::connect(&self.zenoh))
                .is_ok()
            {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        panic!("the server's Zenoh endpoint {} did not answer", self.zenoh);
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
        let _ = std::fs::remove_dir_all(&self.data);
    }
}

#[test]
fn stream_over_zenoh_works_as_over_grpc_with_the_same_summary() {
    let server = Server::start("cli-transports");
    let input = maneuver("b747_turbulence.csv");
    let run = |transport: &str| {
        let out = server.data.join(format!("{transport}.csv"));
        let out_arg = out.to_string_lossy().into_owned();
        // Retried while the server comes up (it answers within a second).
        for _ in 0..50 {
            let o = motion_cli(&[
                "--server",
                &server.grpc,
                "--transport",
                transport,
                "--zenoh-connect",
                &server.zenoh,
                "stream",
                "--input",
                &input,
                "--out",
                &out_arg,
            ]);
            if o.status.success() {
                let commands = std::fs::read(&out).expect("--out written");
                return (stdout(&o), commands);
            }
            assert!(
                stderr(&o).contains("connecting to") || stderr(&o).contains("no motion server"),
                "{transport}: {}",
                stderr(&o)
            );
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        panic!("{transport}: the server did not answer");
    };
    let (grpc_summary, grpc_commands) = run("grpc");
    let (zenoh_summary, zenoh_commands) = run("zenoh");
    assert!(
        grpc_commands == zenoh_commands,
        "the same commands over both transports"
    );
    // ... and what `motion-server replay` writes for the same file and presets.
    let mut replayed = Vec::new();
    let mut session = motion_server::session_core::SessionCore::new(
        &motion_server::config_source::cueing("moog-mb-e").expect("preset"),
        &motion_server::config_source::platform("stewart-utias").expect("preset"),
        motion_server::session_core::SessionParams::replay(),
    )
    .expect("session");
    motion_server::replay::replay_csv(
        std::fs::File::open(&input).expect("maneuver"),
        &mut replayed,
        &mut session,
        |_, _| {},
    )
    .expect("replays");
    assert!(
        zenoh_commands == replayed,
        "live over Zenoh ≠ offline replay"
    );
    let lines = |bytes: &[u8]| bytes.iter().filter(|&&b| b == b'\n').count();
    let states = lines(&std::fs::read(&input).expect("maneuver")) - 1;
    assert_eq!(
        lines(&grpc_commands),
        1 + states,
        "header and one row per state"
    );
    // The same summary, line by line, but for what differs between two sessions (ids, times,
    // round trips).
    let shape = |summary: &str| -> Vec<String> {
        summary
            .lines()
            .map(|l| l.split_whitespace().next().unwrap_or("").to_owned())
            .collect()
    };
    assert_eq!(shape(&grpc_summary), shape(&zenoh_summary));
    let first = |s: &str| s.lines().next().unwrap_or("").to_owned();
    assert_eq!(first(&grpc_summary), first(&zenoh_summary));
    assert!(
        first(&zenoh_summary).starts_with(&format!("states sent {states}, commands {states} (+")),
        "{zenoh_summary}"
    );
    assert!(
        zenoh_summary.contains("(the client ended its stream)"),
        "{zenoh_summary}"
    );
}

/// A session the server ends otherwise than the client asked (here: parked `ABORTED` after a run
/// of states the engine refuses) makes `motion-cli stream` fail with the status, after printing
/// its summary, over either transport.
#[test]
fn a_session_that_did_not_end_as_asked_fails_the_stream_command() {
    let server = Server::start("cli-not-as-asked");
    let mut csv = String::from("t,fx,fy,fz,p,q,r\n");
    for k in 0..60 {
        let t = f64::from(k) * 0.01;
        if (20..40).contains(&k) {
            csv += &format!("{t:.2},NaN,0,-9.80665,0,0,0\n");
        } else {
            csv += &format!("{t:.2},0.1,0,-9.80665,0,0,0\n");
        }
    }
    let input = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cli-refused-{}.csv", std::process::id()));
    std::fs::write(&input, csv).expect("writes the maneuver");
    let input_arg = input.to_string_lossy().into_owned();
    server.wait_for_zenoh();
    for transport in ["grpc", "zenoh"] {
        let o = motion_cli(&[
            "--server",
            &server.grpc,
            "--transport",
            transport,
            "--zenoh-connect",
            &server.zenoh,
            "stream",
            "--input",
            &input_arg,
        ]);
        assert!(!o.status.success(), "{transport}: {}", stdout(&o));
        assert!(
            stderr(&o).contains("the session did not end as asked: the stream ended Aborted: "),
            "{transport}: {}",
            stderr(&o)
        );
        assert!(
            stdout(&o).starts_with("states sent "),
            "{transport}: the summary is still printed: {}",
            stdout(&o)
        );
    }
    let _ = std::fs::remove_file(&input);
}

#[test]
fn an_unreachable_zenoh_server_is_named() {
    let o = motion_cli(&[
        "--transport",
        "zenoh",
        "--zenoh-connect",
        "tcp/127.0.0.1:1",
        "stream",
        "--input",
        &maneuver("b747_turbulence.csv"),
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("connecting to tcp/127.0.0.1:1"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn sessions_over_rest_list_show_download_replay_compare_and_plot_by_id() {
    const TOKEN: &str = "cli-test-token-0123456789";
    let server = Server::start_with_token("cli-rest", Some(TOKEN));
    let input = maneuver("b747_turbulence.csv");
    let cli = |args: &[&str]| {
        let mut all = vec![
            "--server",
            &server.grpc,
            "--rest",
            &server.http,
            "--auth-token",
            TOKEN,
        ];
        all.extend_from_slice(args);
        motion_cli(&all)
    };
    let mut streamed = None;
    for _ in 0..50 {
        let o = cli(&["stream", "--input", &input, "--pilot", "P7"]);
        if o.status.success() {
            streamed = Some(o);
            break;
        }
        assert!(stderr(&o).contains("connecting to"), "{}", stderr(&o));
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    assert!(streamed.is_some(), "the server did not answer");

    let o = cli(&["sessions", "list", "--pilot", "P7"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let listed = stdout(&o);
    assert!(listed.starts_with("SESSION "), "a header first: {listed}");
    let id = listed
        .lines()
        .nth(1)
        .and_then(|l| l.split_whitespace().next())
        .expect("a session")
        .to_owned();
    assert_eq!(listed.lines().count(), 2, "{listed}");
    // An empty listing says so.
    // A reader that closes the output before it is written (`| head`) ends the listing
    // quietly: no panic, nothing on stderr.
    let mut listing = Command::new(env!("CARGO_BIN_EXE_motion-cli"))
        .args([
            "--rest",
            &server.http,
            "--auth-token",
            TOKEN,
            "sessions",
            "list",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("runs");
    drop(listing.stdout.take());
    let closed = listing.wait_with_output().expect("ends");
    assert_eq!(String::from_utf8_lossy(&closed.stderr), "", "quietly");
    assert!(closed.status.success());
    let o = cli(&["sessions", "list", "--pilot", "nobody"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(stdout(&o), "no session matches\n");
    assert!(
        listed.contains("PARKED") && listed.contains("P7"),
        "{listed}"
    );
    let o = motion_cli(&["--rest", &server.http, "sessions", "list"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("401: this server requires `authorization: Bearer <token>`"),
        "{}",
        stderr(&o)
    );

    let o = cli(&["sessions", "show", &id]);
    let shown = stdout(&o);
    assert!(
        shown.starts_with(&format!("session   {id}\nphase     PARKED\n")),
        "{shown}"
    );
    assert!(
        shown.contains("pilot     P7") && shown.contains("PI1 "),
        "{shown}"
    );
    let o = cli(&["sessions", "show", "nope"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("404: no session nope"),
        "{}",
        stderr(&o)
    );

    let file = server.data.join("download.mcap");
    let o = cli(&[
        "sessions",
        "download",
        &id,
        "--out",
        &file.to_string_lossy(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read(&file).expect("downloaded"),
        std::fs::read(server.data.join(format!("recordings/{id}.mcap"))).expect("stored"),
    );

    let o = cli(&[
        "sessions",
        "replay",
        &id,
        "--cueing",
        "classical-third-order",
        "--notes",
        "third order",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let replayed = stdout(&o);
    assert!(replayed.contains("phase     PARKED"), "{replayed}");
    assert!(replayed.contains(&format!("replay of {id}")), "{replayed}");
    assert!(
        replayed.contains("notes     third order") && replayed.contains("pilot     P7"),
        "{replayed}"
    );
    let o = cli(&["sessions", "list", "--parent", &id]);
    assert_eq!(stdout(&o).lines().count(), 2, "{}", stdout(&o));
    assert!(stdout(&o).contains(&format!("replay of {id}")));

    let o = cli(&[
        "sessions",
        "compare",
        &id,
        "--cueing",
        "classical-third-order",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = stdout(&o);
    assert!(
        table.contains("recorded")
            && table.contains("classical-third-order")
            && table.contains("PI1"),
        "{table}"
    );

    let figure = server.data.join("cues.svg");
    let o = cli(&["plot", &id, "--out", &figure.to_string_lossy()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let svg = std::fs::read_to_string(&figure).expect("written");
    assert!(svg.starts_with("<svg") && svg.contains(&format!("session {id}")));
}

#[test]
fn a_campaign_from_the_terminal_created_flown_rated_and_summarised() {
    let server = Server::start("cli-campaign");
    let input = maneuver("b737_landing.csv");
    let cli = |args: &[&str]| {
        let mut all = vec!["--server", &server.grpc, "--rest", &server.http];
        all.extend_from_slice(args);
        motion_cli(&all)
    };
    let ok = |o: Output| {
        assert!(o.status.success(), "{}", stderr(&o));
        stdout(&o)
    };
    // Retried while the server comes up.
    let mut created = None;
    for _ in 0..50 {
        let o = cli(&["campaign", "create", "cli campaign", "--questionnaire", "1"]);
        if o.status.success() {
            created = Some(stdout(&o));
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    assert_eq!(created.as_deref(), Some("campaign 1\n"));
    ok(cli(&[
        "campaign",
        "add-condition",
        "1",
        "--name",
        "moog",
        "--code",
        "A",
        "--cueing",
        "moog-mb-e",
    ]));
    ok(cli(&[
        "campaign",
        "add-condition",
        "1",
        "--name",
        "fixed",
        "--code",
        "B",
        "--fixed-base",
    ]));
    assert_eq!(
        ok(cli(&["campaign", "add-pilot", "1", "--code", "P1"])),
        "pilot 1 (P1) in campaign 1\n"
    );
    ok(cli(&["campaign", "add-task", "1", "--name", "landing"]));
    assert_eq!(ok(cli(&["campaign", "plan", "1"])), "2 runs planned\n");
    let first = ok(cli(&[
        "campaign", "fly", "1", "--pilot", "P1", "--input", &input,
    ]));
    assert!(
        first.starts_with("run 1: condition A task landing: "),
        "{first}"
    );
    assert_eq!(
        ok(cli(&[
            "campaign", "rate", "1", "--run", "1", "--item", "1=2", "--item", "2=3", "--item",
            "3=2", "--item", "4=2", "--item", "5=3"
        ])),
        "run 1 rated\n"
    );
    // The next run flown as any stream, by its id: the session takes the run's condition.
    let second = ok(cli(&["stream", "--run-id", "2", "--input", &input]));
    assert!(second.contains("condition B"), "{second}");
    let o = cli(&[
        "stream",
        "--run-id",
        "2",
        "--cueing",
        "moog-mb-e",
        "--input",
        &input,
    ]);
    assert!(stderr(&o).contains("cannot be used with"), "{}", stderr(&o));
    // A run is rated within its campaign.
    let o = cli(&["campaign", "rate", "7", "--run", "2", "--item", "1=5"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("run 2 is a run of campaign 1, not of campaign 7"),
        "{}",
        stderr(&o)
    );
    let o = cli(&["campaign", "rate", "1", "--run", "2", "--item", "1=12"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("value = 12 is outside the nine-step scale [1, 9]"),
        "{}",
        stderr(&o)
    );
    ok(cli(&[
        "campaign", "rate", "1", "--run", "2", "--item", "1=7", "--item", "2=8", "--item", "3=7",
        "--item", "4=6", "--item", "5=8",
    ]));
    let o = cli(&["campaign", "fly", "1", "--pilot", "P1", "--input", &input]);
    assert!(
        stderr(&o).contains("has no run left to fly"),
        "{}",
        stderr(&o)
    );
    let csv = server.data.join("results.csv");
    let results = ok(cli(&[
        "campaign",
        "results",
        "1",
        "--csv",
        &csv.to_string_lossy(),
    ]));
    assert!(
        results
            .lines()
            .any(|l| l.split_whitespace().collect::<Vec<_>>()
                == ["A", "moog", "1", "1", "2.0", "0.0"]),
        "{results}"
    );
    assert!(
        results
            .lines()
            .any(|l| l.split_whitespace().collect::<Vec<_>>()
                == ["B", "fixed", "1", "1", "7.0", "0.0"]),
        "{results}"
    );
    let rows = std::fs::read_to_string(&csv).expect("written");
    assert_eq!(rows.lines().count(), 1 + 2 * 5, "{rows}");
    // The listing's columns line up with its header.
    let listed = ok(cli(&["campaign", "list"]));
    assert_eq!(
        listed,
        format!(
            "{:>4}  {:<30} DESCRIPTION\n{:>4}  {:<30} \n",
            "ID", "NAME", 1, "cli campaign"
        )
    );
    let shown = ok(cli(&["campaign", "show", "1"]));
    assert!(
        shown.contains("runs      2 planned, 2 flown or rated"),
        "{shown}"
    );
}

/// One FlightGear frame as its generic output writes it with the shipped protocol file (each
/// chunk through its `<format>`: feet, degrees and knots as FlightGear has them).
fn flightgear_line(s: &motion_client::v1::VehicleState) -> Vec<u8> {
    let f = s.specific_force.unwrap_or_default();
    let w = s.angular_velocity.unwrap_or_default();
    let a = s.attitude.unwrap_or_default();
    let ft = |m: f64| m / 0.3048;
    format!(
        "{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.4},{:.4},{:.4},{},{:.4}\n",
        s.time_s,
        ft(f.x),
        ft(f.y),
        ft(f.z),
        w.x,
        w.y,
        w.z,
        a.roll.to_degrees(),
        a.pitch.to_degrees(),
        a.yaw.to_degrees(),
        u8::from(s.on_ground),
        s.ground_speed / (1852.0 / 3600.0),
    )
    .into_bytes()
}

/// A state as a maneuver CSV row, every value in full (Rust's shortest exact form).
fn maneuver_row(s: &motion_client::v1::VehicleState) -> String {
    let f = s.specific_force.unwrap_or_default();
    let w = s.angular_velocity.unwrap_or_default();
    let a = s.attitude.unwrap_or_default();
    format!(
        "{},{},{},{},{},{},{},{},{},{},{},{}\n",
        s.time_s,
        f.x,
        f.y,
        f.z,
        w.x,
        w.y,
        w.z,
        a.roll,
        a.pitch,
        a.yaw,
        u8::from(s.on_ground),
        s.ground_speed
    )
}

/// FlightGear, as its frames arrive on the wire: a landing (touchdown inside) sent over UDP the
/// way the shipped protocol makes FlightGear send it, three malformed datagrams among the frames
/// and a valid frame from another process, then silence. The bridge streams every good frame of
/// FlightGear's (the other process's never), skips and counts the bad ones, ends when the
/// watchdog parks the quiet session, and its commands are those of an offline replay of the
/// states it decoded.
#[test]
fn a_flightgear_bridge_streams_its_frames_skips_bad_ones_and_parks_when_flightgear_goes_quiet() {
    let server = Server::start("cli-bridge-flightgear");
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free port")
        .port();
    let listen = format!("127.0.0.1:{port}");
    let out = server.data.join("flightgear.csv");
    let (mut bridge, waiting, stderr_rest) =
        spawn_bridge(&server, false, &["flightgear", "--listen", &listen], &out);
    assert!(
        waiting.starts_with(&format!("waiting for FlightGear on {listen}"))
            && waiting.contains(&format!(
                "--generic=socket,out,200,127.0.0.1,{port},udp,motion-cueing"
            )),
        "{waiting}"
    );

    // 2 s of the landing at 200 Hz, touching down a second in.
    let states = motion_client::maneuver::read(std::path::Path::new(&maneuver("b737_landing.csv")))
        .expect("reads")[400..800]
        .to_vec();
    assert!(states.iter().any(|s| s.on_ground) && states.iter().any(|s| !s.on_ground));
    let flightgear = std::net::UdpSocket::bind("127.0.0.1:0").expect("binds");
    // Another process on the machine, sending a valid frame once FlightGear is streaming.
    let intruder = std::net::UdpSocket::bind("127.0.0.1:0").expect("binds");
    let mut decoded = Vec::new();
    for (k, state) in states.iter().enumerate() {
        let line = flightgear_line(state);
        decoded.push(motion_client::bridge::flightgear::decode(&line).expect("a good frame"));
        flightgear.send_to(&line, &listen).expect("sends");
        match k {
            50 => intruder
                .send_to(&flightgear_line(&states[0]), &listen)
                .expect("sends"),
            100 => flightgear
                .send_to(b"not,a,frame\n", &listen)
                .expect("sends"),
            200 => flightgear.send_to(&[0xff; 40], &listen).expect("sends"),
            300 => flightgear
                .send_to(b"1,0,0,-32,0,0,nan,0,0,0,0,0\n", &listen)
                .expect("sends"),
            _ => 0,
        };
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    // Then FlightGear is closed: nothing more comes.
    let (printed, warnings) = ended_quiet(&mut bridge, stderr_rest, "FlightGear", 1);
    assert!(
        printed.contains("watchdog: no valid state for 300 ms"),
        "{printed}"
    );
    for expected in [
        "skipped a malformed datagram (1 so far): 3 fields, 12 expected",
        "skipped a malformed datagram (2 so far): not text",
        "skipped a malformed datagram (3 so far): field 7 (r_rad_s): NaN is not finite",
    ] {
        assert!(warnings.contains(expected), "{expected}:\n{warnings}");
    }

    assert_replayed(&decoded, &out);
}

/// Starts `motion-cli bridge SIMULATOR…` against `server` (over gRPC, or over Zenoh if `zenoh`)
/// at 200 Hz with a 300 ms watchdog, writing the commands to `out`: the process, the first line
/// it wrote to stderr, and the thread that collects the rest.
fn spawn_bridge(
    server: &Server,
    zenoh: bool,
    simulator: &[&str],
    out: &std::path::Path,
) -> (
    process::KillOnDrop,
    String,
    std::thread::JoinHandle<Vec<String>>,
) {
    use std::io::BufRead as _;
    std::fs::create_dir_all(&server.data).expect("data dir");
    let mut bridge = process::KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_motion-cli"))
            .args(["--server", &server.grpc])
            .args(if zenoh {
                vec!["--transport", "zenoh", "--zenoh-connect", &server.zenoh]
            } else {
                vec![]
            })
            .arg("bridge")
            .args(simulator)
            .args(["--rate", "200", "--watchdog-ms", "300"])
            .arg("--out")
            .arg(out)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("starts"),
    );
    let mut stderr_lines = std::io::BufReader::new(bridge.0.stderr.take().expect("stderr")).lines();
    let first = stderr_lines.next().expect("a first line").expect("utf-8");
    let rest = std::thread::spawn(move || stderr_lines.map_while(Result::ok).collect());
    (bridge, first, rest)
}

/// Waits (at most a minute) for a bridge to end, and checks that it ended well after streaming
/// 400 frames, skipping 3 and ignoring `foreign` from other senders, the simulator `name` gone
/// quiet: what it printed on stdout and on stderr.
fn ended_quiet(
    bridge: &mut process::KillOnDrop,
    stderr_rest: std::thread::JoinHandle<Vec<String>>,
    name: &str,
    foreign: u64,
) -> (String, String) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let status = loop {
        if let Some(status) = bridge.0.try_wait().expect("waits") {
            break status;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the bridge did not end"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let mut printed = String::new();
    std::io::Read::read_to_string(&mut bridge.0.stdout.take().expect("stdout"), &mut printed)
        .expect("reads");
    let warnings = stderr_rest.join().expect("stderr").join("\n");
    assert!(status.success(), "{status}: {printed}\n{warnings}");
    assert!(
        printed.starts_with("frames streamed 400, malformed and skipped 3, commands 400 (+"),
        "{printed}"
    );
    assert!(
        printed.contains(&format!(
            "{name} went quiet: the session's watchdog parked it"
        )),
        "{printed}"
    );
    assert!(
        printed.contains(&format!(
            "datagrams from other senders than {name} ignored: {foreign}\n"
        )),
        "{printed}"
    );
    (printed, warnings)
}

/// One X-Plane answer to the bridge's subscriptions, as X-Plane 11 sends it: `RREF,`, then an
/// `(index, value)` pair per dataref (little-endian i32 and f32), in X-Plane's units: g-loads
/// (axial positive aft, side positive right, normal positive up), rad/s, degrees, m/s.
fn xplane_answer(s: &motion_client::v1::VehicleState) -> Vec<u8> {
    let f = s.specific_force.unwrap_or_default();
    let w = s.angular_velocity.unwrap_or_default();
    let a = s.attitude.unwrap_or_default();
    let g0 = 9.80665;
    let values = [
        s.time_s,
        -f.x / g0,
        f.y / g0,
        -f.z / g0,
        w.x,
        w.y,
        w.z,
        a.roll.to_degrees(),
        a.pitch.to_degrees(),
        a.yaw.to_degrees(),
        f64::from(u8::from(s.on_ground)),
        s.ground_speed,
    ];
    let mut packet = b"RREF,".to_vec();
    // X-Plane's order is its own: the ground speed first.
    for index in [11, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10] {
        packet.extend_from_slice(&(index as i32).to_le_bytes());
        packet.extend_from_slice(&(values[index] as f32).to_le_bytes());
    }
    packet
}

/// The next request X-Plane receives from the bridge: (rate, index, dataref).
fn xplane_request(xplane: &std::net::UdpSocket) -> ((i32, i32, String), std::net::SocketAddr) {
    let mut packet = [0u8; 1024];
    let (length, from) = xplane.recv_from(&mut packet).expect("a request");
    assert_eq!(length, 413, "a request is 413 bytes");
    assert_eq!(&packet[..5], b"RREF\0");
    let int = |at: usize| i32::from_le_bytes(packet[at..at + 4].try_into().expect("4 bytes"));
    let path = &packet[13..413];
    let end = path.iter().position(|&b| b == 0).expect("NUL-terminated");
    assert!(path[end..].iter().all(|&b| b == 0), "NUL-padded");
    let path = String::from_utf8(path[..end].to_vec()).expect("a path");
    ((int(5), int(9), path), from)
}

/// X-Plane, as it answers on the wire, streamed over Zenoh: the bridge subscribes to its twelve datarefs (and asks
/// again while X-Plane has not answered), X-Plane answers with a landing at 200 Hz, three
/// malformed packets and another process's valid one among them, then goes quiet. The bridge
/// streams X-Plane's answers only, skips and counts the bad ones, ends when the watchdog parks
/// the session, tells X-Plane to stop sending, and its commands are an offline replay's of the
/// states it decoded.
#[test]
fn an_xplane_bridge_subscribes_streams_the_answers_and_unsubscribes_when_x_plane_goes_quiet() {
    let server = Server::start("cli-bridge-xplane");
    server.wait_for_zenoh();
    let xplane = std::net::UdpSocket::bind("127.0.0.1:0").expect("binds");
    xplane
        .set_read_timeout(Some(std::time::Duration::from_secs(10)))
        .expect("a timeout");
    let xplane_at = xplane.local_addr().expect("an address").to_string();
    let out = server.data.join("xplane.csv");
    let (mut bridge, asking, stderr_rest) =
        spawn_bridge(&server, true, &["xplane", "--xplane", &xplane_at], &out);
    assert!(
        asking.starts_with(&format!(
            "asking X-Plane at {xplane_at} for 12 datarefs at 200 Hz"
        )),
        "{asking}"
    );

    // The subscriptions, twice: X-Plane (still loading) did not answer the first ones.
    let mut bridge_at = None;
    for round in 0..2 {
        for index in 0..12 {
            let (request, from) = xplane_request(&xplane);
            assert_eq!(
                request,
                (
                    200,
                    index,
                    motion_client::bridge::xplane::DATAREFS[index as usize].to_owned()
                ),
                "round {round}"
            );
            assert!(bridge_at.is_none_or(|at| at == from));
            bridge_at = Some(from);
        }
    }
    let bridge_at = bridge_at.expect("the bridge's address");

    let states = motion_client::maneuver::read(std::path::Path::new(&maneuver("b737_landing.csv")))
        .expect("reads")[400..800]
        .to_vec();
    assert!(states.iter().any(|s| s.on_ground) && states.iter().any(|s| !s.on_ground));
    // Another host (another loopback address: still this machine) answering first, valid as
    // it is: not X-Plane's host, so never taken.
    let elsewhere = std::net::UdpSocket::bind("127.0.0.2:0").expect("binds");
    elsewhere
        .send_to(&xplane_answer(&states[0]), bridge_at)
        .expect("sends");
    std::thread::sleep(std::time::Duration::from_millis(50));
    let intruder = std::net::UdpSocket::bind("127.0.0.1:0").expect("binds");
    let mut decoded = Vec::new();
    for (k, state) in states.iter().enumerate() {
        let answer = xplane_answer(state);
        decoded.push(motion_client::bridge::xplane::decode(&answer).expect("a good answer"));
        xplane.send_to(&answer, bridge_at).expect("sends");
        match k {
            50 => intruder
                .send_to(&xplane_answer(&states[0]), bridge_at)
                .expect("sends"),
            100 => xplane
                .send_to(b"DATA*\x03\0\0\0", bridge_at)
                .expect("sends"),
            200 => xplane
                .send_to(&answer[..answer.len() - 3], bridge_at)
                .expect("sends"),
            300 => {
                let mut bad = answer.clone();
                // The eighth pair is Rrad's (index 6: the ground speed comes first).
                bad[5 + 7 * 8 + 4..5 + 7 * 8 + 8].copy_from_slice(&f32::NAN.to_le_bytes());
                xplane.send_to(&bad, bridge_at).expect("sends")
            }
            _ => 0,
        };
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    // Then X-Plane stops answering.
    let (_, warnings) = ended_quiet(&mut bridge, stderr_rest, "X-Plane", 2);
    for expected in [
        "skipped a malformed datagram (1 so far): header `DATA` is not RREF",
        "skipped a malformed datagram (2 so far): 98 bytes: not a 5-byte header and whole 8-byte \
         (index, value) pairs",
        "skipped a malformed datagram (3 so far): field 6 (sim/flightmodel/position/Rrad): NaN is \
         not finite",
    ] {
        assert!(warnings.contains(expected), "{expected}:\n{warnings}");
    }
    // At the end, every subscription is ended (rate 0), from the address X-Plane sent to.
    let mut stopped = Vec::new();
    while stopped.len() < 12 {
        let ((rate, index, _), from) = xplane_request(&xplane);
        assert_eq!(from, bridge_at);
        if rate == 0 {
            stopped.push(index);
        } else {
            assert!(stopped.is_empty(), "a subscription after the first stop");
        }
    }
    assert_eq!(stopped, (0..12).collect::<Vec<_>>());

    assert_replayed(&decoded, &out);
}

/// The commands a bridge wrote to `out` are an offline replay's of the states it decoded, bit for
/// bit (the session: `moog-mb-e` on `stewart-utias` at 200 Hz).
fn assert_replayed(decoded: &[motion_client::v1::VehicleState], out: &std::path::Path) {
    let mut csv = String::from("t,fx,fy,fz,p,q,r,phi,theta,psi,on_ground,ground_speed\n");
    for s in decoded {
        csv.push_str(&maneuver_row(s));
    }
    let replayed = replay::offline_replay(csv.as_bytes(), 200.0);
    let live = std::fs::read(out).expect("--out written");
    assert!(
        live == replayed,
        "the bridge's commands ≠ an offline replay"
    );
}

#[test]
fn the_flightgear_protocol_file_is_printed_as_shipped() {
    // With the server named in the environment, as on a configured machine.
    let o = Command::new(env!("CARGO_BIN_EXE_motion-cli"))
        .args(["bridge", "flightgear", "--print-protocol"])
        .env("MOTION_SERVER", "http://127.0.0.1:1")
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        stdout(&o),
        std::fs::read_to_string(format!(
            "{}/bridges/flightgear/motion-cueing.xml",
            env!("CARGO_MANIFEST_DIR")
        ))
        .expect("the shipped file")
    );
    let o = motion_cli(&["bridge", "flightgear", "--rate", "0"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("--rate 0 must be a rate > 0 Hz"),
        "{}",
        stderr(&o)
    );
}
