//! Capacity: how many sessions one server carries on this machine, over gRPC and over Zenoh, at
//! 1 kHz and at 250 Hz, recording on:
//!
//! ```sh
//! cargo bench -p motion-server --bench capacity
//! cargo bench -p motion-server --bench capacity -- --seconds 2 --sessions 1,8,16 --transports grpc
//! cargo bench -p motion-server --bench capacity -- --transports zenoh --rates 250 --links 128
//! cargo bench -p motion-server --bench capacity -- --rates 250 --sessions 32,64,128 --phases 16
//! ```
//!
//! The server is the release `motion-server` binary in a process of its own (its defaults, a
//! fresh data directory, loopback ports, `--max-sessions 4096`), so its CPU time and resident set
//! are its own: CPU is the sum over its threads of `/proc/PID/task/*/schedstat` (nanoseconds on
//! the CPU) across the measured window, RSS `/proc/PID/status` at its end.
//!
//! One client process multiplexes the N sessions: gRPC streams on one HTTP/2 connection, or
//! Zenoh sessions on one Zenoh session, through the client library as a simulator uses it
//! (`--links K` spreads them round robin over K connections or Zenoh sessions, up to one each as
//! a lab's simulators have; the default is one), with Zenoh's runtimes as `motion-cli` runs them
//! (`motion_client::zenoh::RUNTIMES`) while the server runs its own
//! (`motion_server::zenoh::RUNTIMES`), unless `ZENOH_RUNTIME` says otherwise for both
//! (`ZENOH_RUNTIME='()'`: Zenoh's own defaults). One ticker thread sends every session its state
//! at each tick of the rate (the bundled `b747_turn_entries.csv`, looped and re-timed): all at
//! once by default, the worst case of simulators whose frames are in step; `--phases P` spreads
//! the sessions round robin over P instants evenly spaced in each period, as simulators with
//! clocks of their own would send. A reader per session notes when each state's command
//! arrives. States never wait for commands (a simulator at its frame rate), so a server that
//! falls behind shows as latency and, where commands are dropped, as losses. The first half
//! second is warm-up; the window after it is measured.
//!
//! Per run: the round trip (state sent → its command read) p50/p99/p99.9, commands lost (states
//! of the window without their command), states the server refused (commands flagged
//! `rejected`), server CPU per state, the client's CPU per state and how many cores the two used
//! together (the machine's share: near its core count, the client competes with the server and
//! the latencies are the machine's, not the server's), server RSS. At the end, per transport and
//! rate, the largest N with p99 < 1 ms and nothing lost, for the server and for its floor.
//! Nothing is asserted on time.
//!
//! The baseline, measured first in the same run: the CPU a bare TCP echo server (a thread of its
//! own, `TCP_NODELAY`, 4-byte length-prefixed frames of a state's and a command's size) spends
//! per message for one lock-step client at each rate — the floor of a message-per-syscall
//! transport on this machine, which a server answering each state as it comes cannot go under
//! while nothing batches its writes. Each run's server CPU per state is given as a ratio to it.
//!
//! The floors, measured at every N right before the server's row (`--no-floors` leaves them
//! out): the same transport with no session behind it, a bare gRPC echo of the service or a
//! bare Zenoh callback echo, each in a process of its own ([`floor`]). Their rows say what the
//! transport alone carries on this machine, and each server row gives its CPU per state as a
//! ratio to its floor's at the same N ("÷ echo's"): what the sessions add.

mod echo;
mod floor;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use motion_client::{Client, Connection, maneuver, v1, zenoh::ZenohClient};
use prost::Message as _;
use zenoh::Wait as _;

/// Warm-up before the measured window.
const WARM_UP: Duration = Duration::from_millis(500);

/// The measured window's length unless `--seconds` says otherwise.
const DEFAULT_SECONDS: f64 = 3.0;

const DEFAULT_SESSIONS: &[usize] = &[1, 8, 16, 32, 64, 128];

const RATES_HZ: &[f64] = &[1000.0, 250.0];

/// The server under test, or a floor, in its own process.
struct Server {
    child: Child,
    grpc_url: String,
    zenoh_endpoint: String,
    /// The server's data directory (a floor has none).
    data_dir: Option<std::path::PathBuf>,
}

/// The async worker threads of a child (the server or a floor), to compare:
/// `CAPACITY_SERVER_WORKERS` as the child's `TOKIO_WORKER_THREADS`, which tokio reads.
fn pass_workers(command: &mut Command) {
    if let Ok(workers) = std::env::var("CAPACITY_SERVER_WORKERS") {
        command.env("TOKIO_WORKER_THREADS", workers);
    }
}

/// Passes the caller's `ZENOH_RUNTIME` to a child, if there was one, else none: the child runs
/// its own default (not the client's, which this process set for itself).
fn pass_zenoh_runtime(command: &mut Command) {
    match ZENOH_RUNTIME_GIVEN.get().and_then(Option::as_ref) {
        Some(given) => command.env("ZENOH_RUNTIME", given),
        None => command.env_remove("ZENOH_RUNTIME"),
    };
}

impl Server {
    fn start() -> Self {
        let data_dir = std::env::temp_dir().join(format!("motion-capacity-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&data_dir);
        let (grpc, http, zenoh) = (free_port(), free_port(), free_port());
        let mut command = Command::new(env!("CARGO_BIN_EXE_motion-server"));
        pass_workers(&mut command);
        pass_zenoh_runtime(&mut command);
        let child = command
            .arg("serve")
            .arg("--data-dir")
            .arg(&data_dir)
            .args(["--grpc-addr", &format!("127.0.0.1:{grpc}")])
            .args(["--http-addr", &format!("127.0.0.1:{http}")])
            .args(["--zenoh-listen", &format!("tcp/127.0.0.1:{zenoh}")])
            .args(["--max-sessions", "4096"])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("starts motion-server");
        Self {
            child,
            grpc_url: format!("http://127.0.0.1:{grpc}"),
            zenoh_endpoint: format!("tcp/127.0.0.1:{zenoh}"),
            data_dir: Some(data_dir),
        }
    }

    /// The floor of `transport` ([`floor`]): this binary as an echo answering with `template`,
    /// over Zenoh on the keys of `sessions` sessions.
    fn echo(transport: Transport, template: &v1::PlatformCommand, sessions: usize) -> Self {
        let port = free_port();
        let (listen, grpc_url, zenoh_endpoint) = match transport {
            Transport::Grpc => (
                format!("127.0.0.1:{port}"),
                format!("http://127.0.0.1:{port}"),
                String::new(),
            ),
            Transport::Zenoh => (
                format!("tcp/127.0.0.1:{port}"),
                String::new(),
                format!("tcp/127.0.0.1:{port}"),
            ),
        };
        let mut command = Command::new(std::env::current_exe().expect("this benchmark's binary"));
        pass_workers(&mut command);
        pass_zenoh_runtime(&mut command);
        let child = command
            .args(["--echo-server", transport.arg(), "--listen", &listen])
            .args(["--template", &floor::hex(&template.encode_to_vec())])
            .args(["--echo-sessions", &sessions.to_string()])
            .stdout(Stdio::null())
            .spawn()
            .expect("starts the echo floor");
        Self {
            child,
            grpc_url,
            zenoh_endpoint,
            data_dir: None,
        }
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Its threads' time on the CPU so far, ns.
    fn cpu_ns(&self) -> u64 {
        cpu_ns(&self.pid().to_string())
    }

    /// Its resident set, bytes.
    fn rss_bytes(&self) -> u64 {
        std::fs::read_to_string(format!("/proc/{}/status", self.pid()))
            .unwrap_or_default()
            .lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
            .map_or(0, |kb| kb * 1024)
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        if let Some(dir) = &self.data_dir {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

/// The time on the CPU so far of process `pid` (`self` for this one), summed over its threads, ns.
fn cpu_ns(pid: &str) -> u64 {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return 0;
    };
    tasks
        .flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .sum()
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Transport {
    Grpc,
    Zenoh,
}

impl Transport {
    fn name(self) -> &'static str {
        match self {
            Transport::Grpc => "gRPC",
            Transport::Zenoh => "Zenoh",
        }
    }

    /// Its name on the command line.
    fn arg(self) -> &'static str {
        match self {
            Transport::Grpc => "grpc",
            Transport::Zenoh => "zenoh",
        }
    }
}

async fn connect(server: &Server, transport: Transport) -> Connection {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let connected = match transport {
            Transport::Grpc => Client::connect(server.grpc_url.clone())
                .await
                .map(Connection::Grpc),
            Transport::Zenoh => ZenohClient::connect(&server.zenoh_endpoint)
                .await
                .map(Connection::Zenoh),
        };
        match connected {
            Ok(c) => return c,
            Err(e) if Instant::now() > deadline => {
                let at = match transport {
                    Transport::Grpc => &server.grpc_url,
                    Transport::Zenoh => &server.zenoh_endpoint,
                };
                panic!("nothing answers on {at}: {e}")
            }
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    }
}

/// What one run measured.
struct Run {
    round_trips_us: Vec<f64>,
    lost: u64,
    refused: u64,
    states: u64,
    cpu_ns: u64,
    client_cpu_ns: u64,
    /// The measured window as it ran, s.
    window_s: f64,
    rss_bytes: u64,
}

/// The time on the CPU of the calling thread so far, ns.
fn thread_cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

/// The baseline: a bare TCP echo server's CPU per message, µs, for one client in lock step at
/// `rate_hz` for `window`.
async fn tcp_echo_floor_us(rate_hz: f64, window: Duration) -> f64 {
    use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("binds");
    let address = listener.local_addr().expect("address");
    let (tx, rx) = tokio::sync::oneshot::channel::<(u64, u64)>();
    std::thread::spawn(move || {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("runtime");
        runtime.block_on(async move {
            listener.set_nonblocking(true).expect("non-blocking");
            let listener = tokio::net::TcpListener::from_std(listener).expect("listener");
            let Ok((mut stream, _)) = listener.accept().await else {
                return;
            };
            let _ = stream.set_nodelay(true);
            let mut frame = vec![0u8; 4096];
            let mut answer = vec![0u8; 4 + 300];
            answer[..4].copy_from_slice(&300u32.to_be_bytes());
            let (mut messages, start) = (0u64, thread_cpu_ns());
            while let Ok(len) = stream.read_u32().await {
                let len = (len as usize).min(frame.len());
                if stream.read_exact(&mut frame[..len]).await.is_err()
                    || stream.write_all(&answer).await.is_err()
                {
                    break;
                }
                messages += 1;
            }
            let _ = tx.send((messages, thread_cpu_ns() - start));
        });
    });
    let mut client = tokio::net::TcpStream::connect(address)
        .await
        .expect("connects");
    client.set_nodelay(true).expect("TCP_NODELAY");
    let mut state = vec![0u8; 4 + 200];
    state[..4].copy_from_slice(&200u32.to_be_bytes());
    let mut answer = vec![0u8; 4096];
    let mut ticker = tokio::time::interval(Duration::from_secs_f64(1.0 / rate_hz));
    for _ in 0..(window.as_secs_f64() * rate_hz).round() as usize {
        ticker.tick().await;
        client.write_all(&state).await.expect("sends");
        let len = client.read_u32().await.expect("answer") as usize;
        client
            .read_exact(&mut answer[..len.min(4096)])
            .await
            .expect("answer");
    }
    drop(client);
    let (messages, cpu_ns) = rx.await.expect("the echo's count");
    cpu_ns as f64 / 1e3 / messages.max(1) as f64
}

/// How a run's sessions reach the process under test, round robin over its links.
enum Links<'a> {
    /// Sessions opened through the client library (the server, or the gRPC echo).
    Sessions(&'a mut [Connection]),
    /// The Zenoh echo's keys, each link a Zenoh session of the client library's configuration.
    ZenohEcho(&'a [ZenohClient]),
}

impl Links<'_> {
    fn len(&self) -> usize {
        match self {
            Links::Sessions(connections) => connections.len(),
            Links::ZenohEcho(clients) => clients.len(),
        }
    }
}

/// Where a session's states go.
enum Sender {
    Session(motion_client::StateSender),
    Echo(zenoh::pubsub::Publisher<'static>),
}

impl Sender {
    fn send(&self, runtime: &tokio::runtime::Handle, state: v1::VehicleState) {
        match self {
            Sender::Session(tx) => runtime.block_on(tx.send(state)).expect("sends"),
            Sender::Echo(publisher) => publisher
                .put(state.encode_to_vec())
                .wait()
                .expect("puts a state"),
        }
    }
}

/// Where a session's commands come from.
enum Commands {
    Session(motion_client::CommandStream),
    Echo(zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>),
}

impl Commands {
    /// The next command, `None` once there are no more (the Zenoh echo's: never).
    async fn next(&mut self) -> Option<v1::PlatformCommand> {
        match self {
            Commands::Session(stream) => stream.message().await.ok().flatten(),
            Commands::Echo(subscriber) => loop {
                let sample = subscriber.recv_async().await.ok()?;
                let bytes = sample.payload().to_bytes();
                if let Ok(command) = v1::PlatformCommand::decode(bytes.as_ref()) {
                    return Some(command);
                }
            },
        }
    }
}

/// A Zenoh echo session's publisher and subscriber on `zenoh`, once the echo's subscriber is
/// known (so no state of the warm-up is put to nobody).
async fn echo_session(zenoh: &zenoh::Session, session: usize) -> (Sender, Commands) {
    let commands = zenoh
        .declare_subscriber(floor::command_key(session))
        .with(zenoh::handlers::FifoChannel::new(
            motion_client::zenoh::COMMAND_QUEUE,
        ))
        .await
        .expect("subscribes to the echo's commands");
    let publisher = zenoh
        .declare_publisher(floor::state_key(session))
        .express(true)
        .priority(zenoh::qos::Priority::RealTime)
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .encoding(
            zenoh::bytes::Encoding::APPLICATION_PROTOBUF
                .with_schema(motion_proto::keys::VEHICLE_STATE_SCHEMA),
        )
        .await
        .expect("declares a state publisher");
    let deadline = Instant::now() + Duration::from_secs(30);
    while !publisher
        .matching_status()
        .await
        .is_ok_and(|status| status.matching())
    {
        assert!(
            Instant::now() < deadline,
            "the Zenoh echo does not subscribe"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    (Sender::Echo(publisher), Commands::Echo(commands))
}

/// One session's log: when each state went out and when its command came back.
struct Log {
    sent: Vec<Option<Instant>>,
    answered: Vec<Option<Instant>>,
    refused: u64,
}

async fn run(
    server: &Server,
    mut links: Links<'_>,
    states: &[v1::VehicleState],
    sessions: usize,
    (rate_hz, phases): (f64, usize),
    window: Duration,
) -> Run {
    let ticks = ((WARM_UP + window).as_secs_f64() * rate_hz).round() as usize;
    let first_measured = (WARM_UP.as_secs_f64() * rate_hz).round() as usize;
    let link_count = links.len();
    let mut ids = Vec::with_capacity(sessions);
    if let Links::Sessions(connections) = &mut links {
        for i in 0..sessions {
            let opened = connections[i % link_count]
                .open(v1::OpenSessionRequest {
                    nominal_rate_hz: rate_hz,
                    watchdog_timeout_ms: 2_000,
                    ..Default::default()
                })
                .await
                .expect("opens");
            ids.push(opened.session_id);
        }
    }
    let mut senders = Vec::with_capacity(sessions);
    let mut logs = Vec::with_capacity(sessions);
    let mut readers = Vec::with_capacity(sessions);
    for i in 0..sessions {
        let (tx, mut commands) = match &mut links {
            Links::Sessions(connections) => {
                let (tx, commands) = connections[i % link_count]
                    .stream(&ids[i])
                    .await
                    .expect("streams");
                (Sender::Session(tx), Commands::Session(commands))
            }
            Links::ZenohEcho(clients) => echo_session(clients[i % link_count].session(), i).await,
        };
        let log = Arc::new(Mutex::new(Log {
            sent: vec![None; ticks],
            answered: vec![None; ticks],
            refused: 0,
        }));
        let noted = Arc::clone(&log);
        readers.push(tokio::spawn(async move {
            while let Some(command) = commands.next().await {
                let at = Instant::now();
                let Ok(mut log) = noted.lock() else { return };
                let seq = command.seq as usize;
                if command.phase != v1::Phase::Parking as i32
                    && seq < ticks
                    && log.answered[seq].is_none()
                {
                    log.answered[seq] = Some(at);
                    if command.rejected {
                        log.refused += 1;
                    }
                }
            }
        }));
        senders.push(tx);
        logs.push(log);
    }

    // The ticker: a thread of its own, since Tokio's timer counts whole milliseconds and the
    // phases of a 1 kHz period are fractions of one. Late, it sends at once (no tick skipped).
    let ticker = {
        let (logs, states) = (logs.clone(), states.to_vec());
        let (server_pid, phases) = (server.pid().to_string(), phases.min(sessions).max(1));
        // Session `i` is on link `i % link_count`: its phase counts along its link, so that each
        // link's sessions are spread over the phases too.
        let groups: Vec<Vec<usize>> = (0..phases)
            .map(|phase| {
                (0..sessions)
                    .filter(|i| (i / link_count) % phases == phase)
                    .collect()
            })
            .collect();
        let handle = tokio::runtime::Handle::current();
        let period = Duration::from_secs_f64(1.0 / rate_hz);
        tokio::task::spawn_blocking(move || {
            let (mut cpu_start, mut client_cpu_start) = (0, 0);
            let mut window_start = Instant::now();
            let start = Instant::now();
            for k in 0..ticks {
                let state = v1::VehicleState {
                    seq: k as u64,
                    time_s: k as f64 / rate_hz,
                    ..states[k % states.len()]
                };
                for (phase, group) in groups.iter().enumerate() {
                    let at = start + period.mul_f64(k as f64 + phase as f64 / phases as f64);
                    if let Some(wait) = at.checked_duration_since(Instant::now()) {
                        std::thread::sleep(wait);
                    }
                    if k == first_measured && phase == 0 {
                        cpu_start = cpu_ns(&server_pid);
                        client_cpu_start = cpu_ns("self");
                        window_start = Instant::now();
                    }
                    for &i in group {
                        if let Ok(mut log) = logs[i].lock() {
                            log.sent[k] = Some(Instant::now());
                        }
                        senders[i].send(&handle, state);
                    }
                }
            }
            (cpu_start, client_cpu_start, window_start, senders)
        })
    };
    let (cpu_start, client_cpu_start, window_start, senders) =
        ticker.await.expect("the ticker ran");
    // The window ends when its last states have had a little time to be answered.
    tokio::time::sleep(Duration::from_millis(20)).await;
    let cpu_end = server.cpu_ns();
    let client_cpu_end = cpu_ns("self");
    let window_s = window_start.elapsed().as_secs_f64();
    let rss_bytes = server.rss_bytes();
    drop(senders);
    if let Links::ZenohEcho(_) = links {
        // The Zenoh echo's commands never end: its readers stop once every state of the window
        // is answered or after the wait a session's reader gets at most (what has not come by
        // then is lost).
        let deadline = Instant::now() + Duration::from_secs(60);
        while Instant::now() < deadline && !all_answered(&logs, first_measured..ticks) {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        readers.iter().for_each(tokio::task::JoinHandle::abort);
    }
    for reader in readers {
        let _ = tokio::time::timeout(Duration::from_secs(60), reader).await;
    }
    if let Links::Sessions(connections) = links {
        let closing = ids.iter().enumerate().map(|(i, id)| {
            let mut connection = connections[i % link_count].clone();
            async move {
                let _ = connection.close(id).await;
            }
        });
        futures::future::join_all(closing).await;
    }

    let mut round_trips_us = Vec::new();
    let (mut lost, mut refused) = (0, 0);
    for log in &logs {
        let Ok(log) = log.lock() else { continue };
        refused += log.refused;
        for k in first_measured..ticks {
            match (log.sent[k], log.answered[k]) {
                (Some(sent), Some(answered)) => {
                    round_trips_us.push(answered.duration_since(sent).as_secs_f64() * 1e6);
                }
                _ => lost += 1,
            }
        }
    }
    round_trips_us.sort_by(f64::total_cmp);
    Run {
        round_trips_us,
        lost,
        refused,
        states: ((ticks - first_measured) * sessions) as u64,
        cpu_ns: cpu_end.saturating_sub(cpu_start),
        client_cpu_ns: client_cpu_end.saturating_sub(client_cpu_start),
        window_s,
        rss_bytes,
    }
}

/// Whether every session's states of `ticks` have their commands.
fn all_answered(logs: &[Arc<Mutex<Log>>], ticks: std::ops::Range<usize>) -> bool {
    logs.iter().all(|log| {
        log.lock()
            .is_ok_and(|log| log.answered[ticks.clone()].iter().all(Option::is_some))
    })
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[(((p / 100.0) * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1)]
}

/// `--seconds S`, `--sessions 1,8,…`, `--transports grpc,zenoh`, `--rates 1000,250`,
/// `--links K`, `--phases P`, `--no-floors`.
struct Options {
    window: Duration,
    sessions: Vec<usize>,
    transports: Vec<Transport>,
    rates_hz: Vec<f64>,
    links: usize,
    phases: usize,
    floors: bool,
}

/// The value after `flag` on this process's command line.
fn arg_value(flag: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    args.iter()
        .position(|a| a == flag)
        .and_then(|i| args.get(i + 1))
        .cloned()
}

fn options() -> Options {
    let mut options = Options {
        window: Duration::from_secs_f64(DEFAULT_SECONDS),
        sessions: DEFAULT_SESSIONS.to_vec(),
        transports: vec![Transport::Grpc, Transport::Zenoh],
        rates_hz: RATES_HZ.to_vec(),
        links: 1,
        phases: 1,
        floors: !std::env::args().any(|a| a == "--no-floors"),
    };
    let value = arg_value;
    if let Some(s) = value("--seconds") {
        options.window = Duration::from_secs_f64(s.parse().expect("--seconds: a number"));
    }
    if let Some(s) = value("--sessions") {
        options.sessions = s
            .split(',')
            .map(|n| n.parse().expect("--sessions: numbers"))
            .collect();
    }
    if let Some(s) = value("--rates") {
        options.rates_hz = s
            .split(',')
            .map(|n| n.parse().expect("--rates: numbers"))
            .collect();
    }
    if let Some(s) = value("--links") {
        options.links = s.parse().expect("--links: a number");
        assert!(options.links > 0, "--links: at least one");
    }
    if let Some(s) = value("--phases") {
        options.phases = s.parse().expect("--phases: a number");
        assert!(options.phases > 0, "--phases: at least one");
    }
    if let Some(s) = value("--transports") {
        options.transports = s
            .split(',')
            .map(|t| match t {
                "grpc" => Transport::Grpc,
                "zenoh" => Transport::Zenoh,
                other => panic!("--transports: grpc or zenoh, not {other}"),
            })
            .collect();
    }
    options
}

/// The `ZENOH_RUNTIME` this benchmark was started with, if any (read before it sets its own).
static ZENOH_RUNTIME_GIVEN: std::sync::OnceLock<Option<std::ffi::OsString>> =
    std::sync::OnceLock::new();

/// A command the server made, to answer with: the last of a few states of a fresh session.
async fn real_command(server: &Server, states: &[v1::VehicleState]) -> v1::PlatformCommand {
    let mut connection = connect(server, Transport::Grpc).await;
    let id = connection
        .open(v1::OpenSessionRequest {
            nominal_rate_hz: 1000.0,
            ..Default::default()
        })
        .await
        .expect("opens")
        .session_id;
    let (tx, mut commands) = connection.stream(&id).await.expect("streams");
    let mut last = None;
    for (k, state) in states.iter().take(10).enumerate() {
        let state = v1::VehicleState {
            seq: k as u64,
            time_s: k as f64 / 1000.0,
            ..*state
        };
        tx.send(state).await.expect("sends");
        last = commands.message().await.expect("a command");
    }
    drop(tx);
    while let Ok(Some(_)) = commands.message().await {}
    let _ = connection.close(&id).await;
    let command = last.expect("a command");
    assert_ne!(
        command.phase,
        v1::Phase::Parking as i32,
        "a running session's command"
    );
    command
}

/// What a row of the table says, the label aside.
struct Row {
    p99_us: f64,
    cpu_us_per_state: f64,
    lost: u64,
}

/// Prints the row of run `r`, its server CPU per state over `tcp_floor_us` and, for a server,
/// over its echo floor's `echo_cpu_us` at the same N.
fn print_row(
    label: &str,
    rate_hz: f64,
    n: usize,
    r: &Run,
    tcp_floor_us: f64,
    echo_cpu_us: Option<f64>,
) -> Row {
    let (p50, p99, p999) = (
        percentile(&r.round_trips_us, 50.0),
        percentile(&r.round_trips_us, 99.0),
        percentile(&r.round_trips_us, 99.9),
    );
    let cpu = r.cpu_ns as f64 / 1e3 / r.states as f64;
    let over_echo = echo_cpu_us.map_or("–".to_owned(), |echo| format!("{:.2}", cpu / echo));
    println!(
        "| {label} | {rate_hz} Hz | {n} | {p50:.0} | {p99:.0} | {p999:.0} | {} | {} | {cpu:.1} | {:.2} | {over_echo} | {:.1} | {:.2} | {:.0} |",
        r.lost,
        r.refused,
        cpu / tcp_floor_us,
        r.client_cpu_ns as f64 / 1e3 / r.states as f64,
        (r.cpu_ns + r.client_cpu_ns) as f64 / 1e9 / r.window_s,
        r.rss_bytes as f64 / 1e6
    );
    Row {
        p99_us: p99,
        cpu_us_per_state: cpu,
        lost: r.lost,
    }
}

/// The floor of a transport and how this process reaches it: the gRPC echo through the client
/// library's connections, the Zenoh echo through its Zenoh sessions.
struct Floor {
    echo: Server,
    links: FloorLinks,
}

enum FloorLinks {
    Grpc(Vec<Connection>),
    Zenoh(Vec<ZenohClient>),
}

impl Floor {
    async fn start(
        transport: Transport,
        template: &v1::PlatformCommand,
        options: &Options,
    ) -> Self {
        let most = options.sessions.iter().copied().max().unwrap_or(1);
        let echo = Server::echo(transport, template, most);
        let mut links = match transport {
            Transport::Grpc => FloorLinks::Grpc(Vec::new()),
            Transport::Zenoh => FloorLinks::Zenoh(Vec::new()),
        };
        for _ in 0..options.links {
            match (&mut links, connect(&echo, transport).await) {
                (FloorLinks::Zenoh(clients), Connection::Zenoh(client)) => clients.push(client),
                (FloorLinks::Grpc(connections), connection) => connections.push(connection),
                (FloorLinks::Zenoh(_), Connection::Grpc(_)) => {
                    unreachable!("a Zenoh echo is reached over Zenoh")
                }
            }
        }
        Self { echo, links }
    }

    /// The echo, and its links for a run over `links` of them.
    fn links(&mut self, links: usize) -> (&Server, Links<'_>) {
        let links = match &mut self.links {
            FloorLinks::Grpc(connections) => Links::Sessions(&mut connections[..links]),
            FloorLinks::Zenoh(clients) => Links::ZenohEcho(&clients[..links]),
        };
        (&self.echo, links)
    }
}

fn main() {
    let _ = ZENOH_RUNTIME_GIVEN.set(std::env::var_os("ZENOH_RUNTIME"));
    if let Some(transport) = arg_value("--echo-server") {
        // A floor runs the server's Zenoh runtimes, as `motion-server` does, unless
        // `ZENOH_RUNTIME` says otherwise.
        if std::env::var_os("ZENOH_RUNTIME").is_none() {
            // SAFETY: first thing in `main`, before any other thread exists.
            #[allow(unsafe_code)]
            unsafe {
                std::env::set_var("ZENOH_RUNTIME", motion_server::zenoh::RUNTIMES)
            };
        }
        floor::serve(floor::EchoArgs {
            transport,
            listen: arg_value("--listen").expect("--listen"),
            template_hex: arg_value("--template").expect("--template"),
            sessions: arg_value("--echo-sessions")
                .and_then(|n| n.parse().ok())
                .expect("--echo-sessions: a number"),
        });
        return;
    }
    // Zenoh's runtimes in this process as `motion-cli` runs them, unless `ZENOH_RUNTIME` says
    // otherwise (the server sets its own; see `Server::start`).
    // SAFETY: first thing in `main`, before any other thread exists.
    #[allow(unsafe_code)]
    unsafe {
        motion_client::zenoh::runtimes_by_default()
    };
    let options = options();
    let states = maneuver::read(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../client/maneuvers/b747_turn_entries.csv"),
    )
    .expect("the maneuver");
    let runtime = tokio::runtime::Runtime::new().expect("runtime");
    let server = Server::start();
    println!(
        "capacity of one motion-server (pid {}), {} s windows after {} ms warm-up, recording on, the sessions over up to {} client connection(s), their states sent at up to {} phase(s) of each period",
        server.pid(),
        options.window.as_secs_f64(),
        WARM_UP.as_millis(),
        options.links,
        options.phases
    );
    println!(
        "| transport | rate | sessions | p50 µs | p99 µs | p99.9 µs | lost | refused | server CPU µs/state | ÷ TCP echo's | ÷ echo's | client CPU µs/state | both, cores | server RSS MB |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut best = Vec::new();
    let floors: Vec<(f64, f64)> = runtime.block_on(async {
        let mut floors = Vec::new();
        for &rate_hz in &options.rates_hz {
            floors.push((rate_hz, tcp_echo_floor_us(rate_hz, options.window).await));
        }
        floors
    });
    let floor_at = |rate_hz: f64| {
        floors
            .iter()
            .find(|(r, _)| *r == rate_hz)
            .map_or(f64::NAN, |(_, f)| *f)
    };
    runtime.block_on(async {
        let template = if options.floors {
            Some(real_command(&server, &states).await)
        } else {
            None
        };
        for &transport in &options.transports {
            let mut connections = Vec::with_capacity(options.links);
            for _ in 0..options.links {
                connections.push(connect(&server, transport).await);
            }
            let mut floor = match &template {
                Some(template) => Some(Floor::start(transport, template, &options).await),
                None => None,
            };
            let echo_label = format!("{} echo", transport.name());
            for &rate_hz in &options.rates_hz {
                let (mut largest, mut largest_echo) = (None, None);
                for &n in &options.sessions {
                    let links = options.links.min(n);
                    let mut echo_cpu = None;
                    if let Some(floor) = &mut floor {
                        let (echo, echo_links) = floor.links(links);
                        let r = run(
                            echo,
                            echo_links,
                            &states,
                            n,
                            (rate_hz, options.phases),
                            options.window,
                        )
                        .await;
                        let row = print_row(&echo_label, rate_hz, n, &r, floor_at(rate_hz), None);
                        if row.p99_us < 1_000.0 && row.lost == 0 {
                            largest_echo = Some(n);
                        }
                        echo_cpu = Some(row.cpu_us_per_state);
                    }
                    let r = run(
                        &server,
                        Links::Sessions(&mut connections[..links]),
                        &states,
                        n,
                        (rate_hz, options.phases),
                        options.window,
                    )
                    .await;
                    let row = print_row(
                        transport.name(),
                        rate_hz,
                        n,
                        &r,
                        floor_at(rate_hz),
                        echo_cpu,
                    );
                    if row.p99_us < 1_000.0 && row.lost == 0 {
                        largest = Some(n);
                    }
                }
                if floor.is_some() {
                    best.push((echo_label.clone(), rate_hz, largest_echo));
                }
                best.push((transport.name().to_owned(), rate_hz, largest));
            }
        }
    });
    for (rate_hz, floor) in &floors {
        println!(
            "baseline at {rate_hz} Hz: a bare TCP echo server spends {floor:.1} µs of CPU per message"
        );
    }
    for (label, rate_hz, largest) in best {
        match largest {
            Some(n) => {
                println!("{label} at {rate_hz} Hz: largest N with p99 < 1 ms and nothing lost: {n}")
            }
            None => println!("{label} at {rate_hz} Hz: no N with p99 < 1 ms and nothing lost"),
        }
    }
}
