//! Round-trip latency of one session at 1 kHz in lock-step, over gRPC against a bare tonic
//! bidirectional echo of the same messages and a raw TCP echo (the floor of a socket round trip
//! here), and over Zenoh against two bare Zenoh ping-pongs — one whose answer goes through a task
//! as the service's does, one answering inside the subscriber's callback as Zenoh's own
//! `z_ping`/`z_pong` do (the floor of a Zenoh round trip here) — measured in the same run on the
//! same machine:
//!
//! ```sh
//! cargo bench -p motion-tests --bench latency
//! ```
//!
//! Zenoh's runtimes are the client library's (`motion_client::zenoh::RUNTIMES`, as `motion-cli`
//! runs them) unless `ZENOH_RUNTIME` says otherwise (`ZENOH_RUNTIME='()'`: Zenoh's own defaults),
//! shared by every Zenoh path of the process, the service's included (the server binary's own,
//! `motion_server::zenoh::RUNTIMES`, are the same values; the capacity benchmark runs the
//! binary in a process of its own). Every server runs in-process on loopback (gRPC on 127.0.0.1:0, Zenoh peers on free
//! `tcp/127.0.0.1` ports, multicast scouting off). Each stream gets a state every millisecond and
//! waits for its command before the next (a simulator that waits for its motion answer); the seven
//! streams are interleaved a seventh of a period apart so all see the same machine, in an order
//! that changes from period to period so that none always follows the same one ([`order`]). The
//! baselines answer each state with a precomputed command of the real size, through the same
//! machinery (tonic streams; a Zenoh subscriber feeding a task, or its callback, that publishes at
//! `RealTime`, not express, as the service does; length-prefixed frames on a socket with
//! `TCP_NODELAY`, as every server socket here has), and the Zenoh clients of every Zenoh path are
//! the same code, so each difference is what the service adds: validation, sealing and proofs,
//! washout, envelope, kinematics, recording hand-off. A seventh stream is a second gRPC session
//! watched by eight live views ([`viewers`]) (`GET /sessions/{id}/live` at 60 frames a second, each read
//! as it comes): its round trip over the unwatched session's is what viewers cost a session.

use std::time::{Duration, Instant};

use motion_client::zenoh::ZenohClient;
use motion_client::{Client, maneuver, v1};
use motion_proto::keys;
use prost::Message as _;
use zenoh::Wait as _;
use zenoh::handlers::{FifoChannel, FifoChannelHandler};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Sample;

/// The tonic echo: the capacity benchmark's gRPC floor, the same service, here served with
/// tonic's defaults.
#[path = "../server/benches/capacity/echo.rs"]
mod echo;

const SAMPLES: usize = 10_000;
/// Live views of the watched session unless `MOTION_BENCH_VIEWERS` says how many (0: the second
/// session is a control, what its slot alone costs): the most one session takes.
fn viewers() -> usize {
    std::env::var("MOTION_BENCH_VIEWERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(motion_server::sessions::MAX_VIEWERS_PER_SESSION)
}
const PERIOD: Duration = Duration::from_millis(1);

/// An open lock-step stream.
struct Lockstep {
    client: Client,
    session_id: String,
    tx: motion_client::StateSender,
    commands: motion_client::CommandStream,
}

impl Lockstep {
    async fn open(url: String) -> Self {
        let mut client = Client::connect(url).await.expect("connects");
        let request = v1::OpenSessionRequest {
            nominal_rate_hz: 1000.0,
            engage_time_s: Some(0.0),
            // The streams wait for each other to be set up before the first state.
            watchdog_timeout_ms: 5_000,
            ..Default::default()
        };
        let session_id = client.open(request).await.expect("opens").session_id;
        let (tx, commands) = client.stream(&session_id).await.expect("streams");
        Self {
            client,
            session_id,
            tx,
            commands,
        }
    }

    /// One state out, its command back: the round trip in µs, and the command.
    async fn round_trip(&mut self, state: v1::VehicleState) -> (f64, v1::PlatformCommand) {
        let sent = Instant::now();
        self.tx.send(state).await.expect("sends");
        let command = self
            .commands
            .message()
            .await
            .expect("answer")
            .expect("answer");
        (sent.elapsed().as_secs_f64() * 1e6, command)
    }

    async fn close(mut self) {
        drop(self.tx);
        while let Ok(Some(_)) = self.commands.message().await {}
        let _ = self.client.close(&self.session_id).await;
    }
}

/// Zenoh in `mode` on `endpoint` (`key` says listen or connect), multicast scouting off. A
/// peer (a ping-pong's answering side) holds no batch back to gather more, as the service's
/// server holds none.
fn zenoh_config(mode: &str, key: &str, endpoint: &str) -> zenoh::Config {
    let mut config = zenoh::Config::default();
    for (k, v) in [
        ("mode", format!("\"{mode}\"")),
        ("scouting/multicast/enabled", "false".into()),
        (key, format!("[\"{endpoint}\"]")),
    ] {
        config.insert_json5(k, &v).expect("zenoh config");
    }
    if mode == "peer" {
        config
            .insert_json5("transport/link/tx/queue/batching/time_limit", "0")
            .expect("zenoh config");
    }
    config
}

fn free_endpoint() -> String {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    format!("tcp/127.0.0.1:{port}")
}

/// The bare Zenoh baseline: a peer that answers every state on `bench/ping` with a command of the
/// real size on `bench/pong`, as the service's session does (subscriber → task → `RealTime`
/// put, not express, as the service's commands go out).
async fn zenoh_echo(endpoint: &str, template: v1::PlatformCommand) -> zenoh::Session {
    let (session, pong) = pong_peer(endpoint).await;
    let pings = session
        .declare_subscriber("bench/ping")
        .with(FifoChannel::new(256))
        .await
        .expect("subscribes");
    tokio::spawn(async move {
        while let Ok(sample) = pings.recv_async().await {
            if let Some(answer) = answer_to(&template, &sample.payload().to_bytes()) {
                let _ = pong.put(answer).await;
            }
        }
    });
    session
}

/// The bare Zenoh floor: a peer that answers every state on `bench/ping` with a command of the
/// real size on `bench/pong` from inside the subscriber's callback (Zenoh's `z_pong`).
async fn zenoh_callback_echo(endpoint: &str, template: v1::PlatformCommand) -> zenoh::Session {
    let (session, pong) = pong_peer(endpoint).await;
    session
        .declare_subscriber("bench/ping")
        .callback(move |sample| {
            if let Some(answer) = answer_to(&template, &sample.payload().to_bytes()) {
                let _ = pong.put(answer).wait();
            }
        })
        .background()
        .await
        .expect("subscribes");
    session
}

/// A Zenoh baseline's peer, listening on `endpoint`, and its publisher on `bench/pong`, which
/// answers as the service's commands go out (`RealTime`, not express, `Drop`).
async fn pong_peer(endpoint: &str) -> (zenoh::Session, Publisher<'static>) {
    let session = zenoh::open(zenoh_config("peer", "listen/endpoints", endpoint))
        .await
        .expect("joins Zenoh");
    let pong = session
        .declare_publisher("bench/pong")
        .express(false)
        .priority(Priority::RealTime)
        .congestion_control(CongestionControl::Drop)
        .await
        .expect("publisher");
    (session, pong)
}

/// A baseline's answer to the encoded state `payload`: `template` with the state's `seq` and
/// time, encoded; `None` for a payload that is not a state.
fn answer_to(template: &v1::PlatformCommand, payload: &[u8]) -> Option<Vec<u8>> {
    let state = v1::VehicleState::decode(payload).ok()?;
    let answer = v1::PlatformCommand {
        seq: state.seq,
        time_s: state.time_s,
        ..template.clone()
    };
    Some(answer.encode_to_vec())
}

/// The socket floor: a TCP echo on 127.0.0.1 that answers every length-prefixed state with a
/// length-prefixed command of the real size, `TCP_NODELAY` on both ends.
async fn tcp_echo(template: v1::PlatformCommand) -> std::net::SocketAddr {
    use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("binds");
    let address = listener.local_addr().expect("address");
    tokio::spawn(async move {
        let Ok((mut stream, _)) = listener.accept().await else {
            return;
        };
        let _ = stream.set_nodelay(true);
        let mut frame = Vec::new();
        loop {
            let Ok(len) = stream.read_u32().await else {
                return;
            };
            frame.resize(len as usize, 0);
            if stream.read_exact(&mut frame).await.is_err() {
                return;
            }
            let Some(answer) = answer_to(&template, &frame) else {
                return;
            };
            let mut out = Vec::with_capacity(4 + answer.len());
            out.extend_from_slice(&(answer.len() as u32).to_be_bytes());
            out.extend_from_slice(&answer);
            if stream.write_all(&out).await.is_err() {
                return;
            }
        }
    });
    address
}

/// A lock-step client of [`tcp_echo`].
struct TcpLockstep(tokio::net::TcpStream);

impl TcpLockstep {
    async fn open(address: std::net::SocketAddr) -> Self {
        let stream = tokio::net::TcpStream::connect(address)
            .await
            .expect("connects");
        stream.set_nodelay(true).expect("TCP_NODELAY");
        Self(stream)
    }

    async fn round_trip(&mut self, state: v1::VehicleState) -> f64 {
        use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};
        let sent = Instant::now();
        let payload = state.encode_to_vec();
        let mut out = Vec::with_capacity(4 + payload.len());
        out.extend_from_slice(&(payload.len() as u32).to_be_bytes());
        out.extend_from_slice(&payload);
        self.0.write_all(&out).await.expect("sends");
        let len = self.0.read_u32().await.expect("answer");
        let mut answer = vec![0; len as usize];
        self.0.read_exact(&mut answer).await.expect("answer");
        let command = v1::PlatformCommand::decode(answer.as_slice()).expect("decodes");
        assert_eq!(command.seq, state.seq, "the answer to this state");
        sent.elapsed().as_secs_f64() * 1e6
    }
}

/// A lock-step stream over Zenoh on `out` / `back`, by the same means as the client library:
/// each state put by the caller (sealed and proven, for a session), commands from a FIFO
/// subscriber (checked and opened, for a session).
struct ZenohLockstep {
    out: Publisher<'static>,
    back: Subscriber<FifoChannelHandler<Sample>>,
    key: Option<std::sync::Arc<motion_client::session_keys::Held>>,
}

impl Drop for ZenohLockstep {
    /// The end of the stream.
    fn drop(&mut self) {
        let mut end = self.out.delete();
        if let Some(key) = &self.key {
            end = end.attachment(key.seal(motion_proto::proof::What::End, &mut []).to_vec());
        }
        let _ = end.wait();
    }
}

impl ZenohLockstep {
    async fn open(
        session: &zenoh::Session,
        out: String,
        back: String,
        key: Option<std::sync::Arc<motion_client::session_keys::Held>>,
    ) -> Self {
        let back = session
            .declare_subscriber(back)
            .with(FifoChannel::new(1024))
            .await
            .expect("subscribes");
        let out = session
            .declare_publisher(out)
            .express(true)
            .priority(Priority::RealTime)
            .congestion_control(CongestionControl::Block)
            .await
            .expect("publisher");
        Self { out, back, key }
    }

    async fn round_trip(&mut self, state: v1::VehicleState) -> f64 {
        let sent = Instant::now();
        let mut payload = state.encode_to_vec();
        let put = match &self.key {
            Some(key) => {
                let proof = key.seal(motion_proto::proof::What::State, &mut payload);
                self.out.put(payload).attachment(proof.to_vec())
            }
            None => self.out.put(payload),
        };
        put.wait().expect("puts");
        let sample = self.back.recv_async().await.expect("answer");
        let command = match &self.key {
            Some(key) => {
                motion_client::zenoh::read_command(key, &sample).expect("the server's command")
            }
            None => v1::PlatformCommand::decode(sample.payload().to_bytes().as_ref()),
        }
        .expect("decodes");
        assert_eq!(command.seq, state.seq, "the answer to this state");
        sent.elapsed().as_secs_f64() * 1e6
    }
}

/// A live view of session `id` on the REST API at `http`, read as it comes until the stream
/// ends: the bytes it got.
async fn watch(http: std::net::SocketAddr, id: String) -> usize {
    use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};
    let mut stream = tokio::net::TcpStream::connect(http)
        .await
        .expect("connects");
    let request = format!(
        "GET /api/v1/sessions/{id}/live?hz=60 HTTP/1.1\r\nHost: {http}\r\nConnection: close\r\n\r\n"
    );
    stream.write_all(request.as_bytes()).await.expect("asks");
    let (mut total, mut buffer) = (0, vec![0u8; 64 * 1024]);
    while let Ok(n) = stream.read(&mut buffer).await {
        if n == 0 {
            break;
        }
        total += n;
    }
    total
}

/// The order of the seven streams in period `k`: stream `(k + n·m) mod 7` in slot `n`, with a
/// step `m` of 1 to 6 that changes every seven periods. Over 42 periods each stream takes every
/// slot and, within a period, follows every other stream equally often (across a period's end,
/// where `m` is 6, a stream follows itself: one period in six). A fixed order measured the
/// order: a round trip right after another on the same threads finds them awake, and on this
/// 2-core machine (2026-12-25) the Zenoh ping-pong answered in the callback, always right after
/// the one through a task, measured 48–61 µs faster than the session right after the raw TCP
/// echo, while run alone the two were 10 µs apart.
fn order(k: usize) -> [usize; 7] {
    let step = 1 + (k / 7) % 6;
    std::array::from_fn(|n| (k + n * step) % 7)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[(((p / 100.0) * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1)]
}

fn main() {
    // Zenoh's runtimes as `motion-cli` runs them, unless `ZENOH_RUNTIME` says otherwise.
    // SAFETY: first thing in `main`, before any other thread exists.
    #[allow(unsafe_code)]
    unsafe {
        motion_client::zenoh::runtimes_by_default()
    };
    let runtime = tokio::runtime::Runtime::new().expect("runtime");
    runtime.block_on(async {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("client/maneuvers/b747_turbulence.csv");
        let file = maneuver::read(&path).expect("maneuver");
        // The turbulence maneuver's values, replayed at 1 kHz.
        let states: Vec<v1::VehicleState> = (0..SAMPLES)
            .map(|k| v1::VehicleState {
                seq: k as u64,
                time_s: k as f64 * 0.001,
                ..file[k % file.len()]
            })
            .collect();

        let data = std::env::temp_dir().join(format!("motion-bench-{}", std::process::id()));
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("binds");
        let service_url = format!("http://{}", listener.local_addr().expect("address"));
        let (stop_service, stopped) = tokio::sync::oneshot::channel::<()>();
        let service_dir = data.clone();
        let service_zenoh = free_endpoint();
        let zenoh_options = motion_server::zenoh::ZenohOptions {
            listen: vec![service_zenoh.clone()],
            ..Default::default()
        };
        let config = zenoh_options.config().expect("zenoh config");
        let http_listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("binds");
        let http_address = http_listener.local_addr().expect("address");
        let options = motion_server::server::Options {
            grpc: listener,
            http: Some(http_listener),
            zenoh: Some(config),
            auth_token: None,
            max_sessions: motion_server::sessions::MAX_SESSIONS,
            allowed_hosts: Vec::new(),
            tls: None,
            foxglove: None,
        };
        let service = tokio::spawn(async move {
            motion_server::server::run_with(&service_dir, options, async {
                let _ = stopped.await;
            })
            .await
            .expect("serves");
        });
        tokio::time::sleep(Duration::from_millis(200)).await;
        // The baseline answers with a command of the real size: take one from the service.
        let mut probe = Lockstep::open(service_url.clone()).await;
        let (_, command) = probe.round_trip(states[0]).await;
        probe.close().await;
        let command_template = command.clone();

        let echo_listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("binds");
        let echo_url = format!("http://{}", echo_listener.local_addr().expect("address"));
        tokio::spawn(
            tonic::transport::Server::builder()
                .add_service(echo::service(command))
                .serve_with_incoming(
                    tonic::transport::server::TcpIncoming::from(echo_listener)
                        .with_nodelay(Some(true)),
                ),
        );
        let tcp_echo_address = tcp_echo(command_template.clone()).await;
        tokio::time::sleep(Duration::from_millis(100)).await;

        // The Zenoh baseline, and the Zenoh clients (one per path, the same code).
        let echo_zenoh = free_endpoint();
        let echo_peer = zenoh_echo(&echo_zenoh, command_template.clone()).await;
        let zenoh_service = ZenohClient::connect(&service_zenoh)
            .await
            .expect("connects over Zenoh");
        let opened = zenoh_service
            .open(v1::OpenSessionRequest {
                nominal_rate_hz: 1000.0,
                engage_time_s: Some(0.0),
                ..Default::default()
            })
            .await
            .expect("opens over Zenoh");
        let key = zenoh_service
            .keys()
            .require(&opened.session_id)
            .expect("the session's key");
        let mut zenoh_session = ZenohLockstep::open(
            zenoh_service.session(),
            keys::state(&opened.session_id),
            keys::command(&opened.session_id),
            Some(key),
        )
        .await;
        let echo_client = zenoh::open(zenoh_config("client", "connect/endpoints", &echo_zenoh))
            .await
            .expect("joins Zenoh");
        let mut zenoh_echo =
            ZenohLockstep::open(&echo_client, "bench/ping".into(), "bench/pong".into(), None).await;
        let callback_zenoh = free_endpoint();
        let callback_peer = zenoh_callback_echo(&callback_zenoh, command_template.clone()).await;
        let callback_client =
            zenoh::open(zenoh_config("client", "connect/endpoints", &callback_zenoh))
                .await
                .expect("joins Zenoh");
        let mut zenoh_callback = ZenohLockstep::open(
            &callback_client,
            "bench/ping".into(),
            "bench/pong".into(),
            None,
        )
        .await;
        let mut tcp = TcpLockstep::open(tcp_echo_address).await;
        tokio::time::sleep(Duration::from_millis(200)).await;

        // Interleaved, so all see the same machine: each stream in lock-step at 1 kHz, a seventh
        // of a period after the one before, in an order that changes (`order`).
        let (mut session, mut echo) = (
            Lockstep::open(service_url.clone()).await,
            Lockstep::open(echo_url).await,
        );
        let mut watched = Lockstep::open(service_url).await;
        let watching = viewers();
        let viewers: Vec<_> = (0..watching)
            .map(|_| tokio::spawn(watch(http_address, watched.session_id.clone())))
            .collect();
        tokio::time::sleep(Duration::from_millis(200)).await;
        let mut rtt: [Vec<f64>; 7] = std::array::from_fn(|_| Vec::with_capacity(SAMPLES));
        let start = tokio::time::Instant::now();
        for (k, state) in states.iter().enumerate() {
            for (n, stream) in order(k).into_iter().enumerate() {
                tokio::time::sleep_until(start + PERIOD * k as u32 + PERIOD * n as u32 / 7).await;
                let round_trip_us = match stream {
                    0 => session.round_trip(*state).await.0,
                    1 => echo.round_trip(*state).await.0,
                    2 => tcp.round_trip(*state).await,
                    3 => zenoh_session.round_trip(*state).await,
                    4 => zenoh_echo.round_trip(*state).await,
                    5 => zenoh_callback.round_trip(*state).await,
                    _ => watched.round_trip(*state).await.0,
                };
                rtt[stream].push(round_trip_us);
            }
        }
        session.close().await;
        watched.close().await;
        let mut watched_bytes = 0;
        for viewer in viewers {
            watched_bytes += viewer.await.expect("a viewer");
        }
        echo.close().await;
        drop(zenoh_session);
        let _ = zenoh_service.close(&opened.session_id).await;
        let _ = echo_client.close().await;
        let _ = echo_peer.close().await;
        drop(zenoh_callback);
        let _ = callback_client.close().await;
        let _ = callback_peer.close().await;

        let _ = stop_service.send(());
        let _ = service.await;
        let _ = std::fs::remove_dir_all(&data);

        println!("round trip, {SAMPLES} states at 1 kHz in lock-step (µs):");
        println!("{:<28}{:>10}{:>10}{:>10}", "", "p50", "p99", "p99.9");
        let rows: Vec<[f64; 3]> = rtt
            .into_iter()
            .map(|mut r| {
                r.sort_by(f64::total_cmp);
                [50.0, 99.0, 99.9].map(|p| percentile(&r, p))
            })
            .collect();
        let names = [
            "session over gRPC",
            "bare tonic echo",
            "raw TCP echo",
            "session over Zenoh",
            "Zenoh ping-pong, task",
            "Zenoh ping-pong, callback",
            "session over gRPC, watched",
        ];
        for (name, row) in names.iter().zip(&rows) {
            println!("{name:<28}{:>10.1}{:>10.1}{:>10.1}", row[0], row[1], row[2]);
        }
        for (session, baseline, target) in [
            (0, 1, Some(10.0)),
            (0, 2, None),
            (3, 5, Some(10.0)),
            (3, 4, None),
            (6, 0, None),
        ] {
            let (s, e) = (rows[session], rows[baseline]);
            let target = target.map_or(String::new(), |t| format!(" (target ≤ {t} µs)"));
            println!(
                "{} over {}: ratio {:.2} {:.2} {:.2}; p50 +{:.1} µs{target}",
                names[session],
                names[baseline],
                s[0] / e[0],
                s[1] / e[1],
                s[2] / e[2],
                s[0] - e[0],
            );
        }
        println!(
            "Zenoh session p50 / gRPC session p50: {:.2} (target ≤ 1)",
            rows[3][0] / rows[0][0]
        );
        println!(
            "the watched session had {watching} live views at 60 Hz, which read {:.1} MB in all",
            watched_bytes as f64 / 1e6
        );
    });
}
