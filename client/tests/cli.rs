//! The `motion-cli` binary as a user runs it, where no server is needed to see it answer.

use std::process::{Command, Output};

fn motion_cli(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_motion-cli"))
        .args(args)
        .output()
        .expect("runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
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

/// A real server (gRPC and Zenoh on free loopback ports) on a runtime of its own; stops on drop.
struct Server {
    grpc: String,
    zenoh: String,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
    data: std::path::PathBuf,
}

impl Server {
    fn start(name: &str) -> Self {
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
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let dir = data.clone();
        let thread = std::thread::spawn(move || {
            runtime.block_on(async move {
                motion_server::server::run(&dir, listener, Some(config), async {
                    let _ = stopped.await;
                })
                .await
                .expect("serves");
            });
        });
        Self {
            grpc,
            zenoh,
            stop: Some(stop),
            thread: Some(thread),
            data,
        }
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
    let mut session = motion_server::session::SessionCore::new(
        &motion_server::config_source::cueing("moog-mb-e").expect("preset"),
        &motion_server::config_source::platform("stewart-utias").expect("preset"),
        motion_server::session::SessionParams::replay(),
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
