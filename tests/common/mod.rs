//! A real server in-process on 127.0.0.1:0 with its own data directory, and helpers.
#![allow(dead_code)]

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use motion_client::zenoh::ZenohClient;
use motion_client::{Client, Connection, v1};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

#[path = "../support/process.rs"]
pub mod process;

pub use process::TempDir;

/// The bundled maneuver `name`.
pub fn maneuver(name: &str) -> PathBuf {
    PathBuf::from(process::maneuver(name))
}

/// A running server; stops (parking its sessions) when `stop` is awaited or it is dropped.
pub struct TestServer {
    pub addr: SocketAddr,
    /// Its REST API, when it serves one.
    pub http: Option<SocketAddr>,
    /// The token it requires, if any.
    pub token: Option<String>,
    /// Its Zenoh endpoint (`tcp/127.0.0.1:PORT`), when it joined Zenoh.
    pub zenoh: Option<String>,
    /// The certificate authority (PEM) of its TLS certificate, when it serves TLS.
    pub tls_ca: Option<Vec<u8>>,
    /// Where it serves Foxglove, when it does.
    pub foxglove: Option<SocketAddr>,
    pub data: TempDir,
    shutdown: Option<oneshot::Sender<()>>,
    task: Option<JoinHandle<()>>,
}

/// A change to a test server's Zenoh configuration.
type ZenohChange<'a> = Box<dyn FnOnce(&mut zenoh::Config) + 'a>;

/// What a [`TestServer`] serves: gRPC always; Zenoh, the REST API, a token and TLS when asked.
pub struct TestServerBuilder<'a> {
    data: TempDir,
    zenoh: bool,
    zenoh_changes: Vec<ZenohChange<'a>>,
    http: bool,
    token: Option<String>,
    tls: Option<&'a TestCertificates>,
    foxglove: bool,
}

impl<'a> TestServerBuilder<'a> {
    /// Serves the running sessions to Foxglove too, on a free loopback port.
    pub fn foxglove(mut self) -> Self {
        self.foxglove = true;
        self
    }

    /// Serves Zenoh too: peer mode on a free loopback port (`tls/` with [`Self::tls`]), multicast
    /// scouting off.
    pub fn zenoh(mut self) -> Self {
        self.zenoh = true;
        self
    }

    /// Serves Zenoh, its configuration changed by `change` (e.g. [`open_access_control`], what a
    /// session's keys alone must withstand, as behind a router whose rules let clients see each
    /// other).
    pub fn zenoh_config(mut self, change: impl FnOnce(&mut zenoh::Config) + 'a) -> Self {
        self.zenoh = true;
        self.zenoh_changes.push(Box::new(change));
        self
    }

    /// Serves the REST API too, on a free loopback port.
    pub fn http(mut self) -> Self {
        self.http = true;
        self
    }

    /// Requires `token` on every transport.
    pub fn token(mut self, token: &str) -> Self {
        self.token = Some(token.to_owned());
        self
    }

    /// Serves TLS on every transport, with a certificate from [`TestCertificates`].
    pub fn tls(mut self, certificates: &'a TestCertificates) -> Self {
        self.tls = Some(certificates);
        self
    }

    /// Starts the server and waits until it answers.
    pub async fn start(self) -> TestServer {
        let zenoh = self.zenoh.then(|| {
            let (endpoint, mut config) = zenoh_on(if self.tls.is_some() { "tls" } else { "tcp" });
            for change in self.zenoh_changes {
                change(&mut config);
            }
            (endpoint, config)
        });
        let tls = self.tls.map(|certificates| {
            let files = motion_server::tls::TlsFiles::read(&certificates.cert, &certificates.key)
                .expect("the test certificate");
            (files, certificates.ca_pem.clone())
        });
        let foxglove = self
            .foxglove
            .then(|| SocketAddr::from(([127, 0, 0, 1], process::free_port())));
        TestServer::serve_with(
            self.data,
            zenoh,
            self.http,
            self.token.as_deref(),
            tls,
            foxglove,
        )
        .await
    }
}

impl TestServer {
    /// Starts a server serving gRPC only and waits until it answers.
    pub async fn start(name: &str) -> Self {
        Self::builder(name).start().await
    }

    /// A server to configure, in a fresh data directory named after `name`.
    pub fn builder(name: &str) -> TestServerBuilder<'static> {
        Self::builder_in(TempDir::new(name))
    }

    /// A server to configure on an existing data directory (a restart).
    pub fn builder_in<'a>(data: TempDir) -> TestServerBuilder<'a> {
        TestServerBuilder {
            data,
            zenoh: false,
            zenoh_changes: Vec::new(),
            http: false,
            token: None,
            tls: None,
            foxglove: false,
        }
    }

    async fn serve_with(
        data: TempDir,
        zenoh: Option<(String, zenoh::Config)>,
        with_http: bool,
        token: Option<&str>,
        tls: Option<(motion_server::tls::TlsFiles, Vec<u8>)>,
        foxglove: Option<SocketAddr>,
    ) -> Self {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("binds");
        let addr = listener.local_addr().expect("address");
        let http = if with_http {
            Some(
                tokio::net::TcpListener::bind("127.0.0.1:0")
                    .await
                    .expect("binds"),
            )
        } else {
            None
        };
        let http_addr = http.as_ref().map(|l| l.local_addr().expect("address"));
        let (tx, rx) = oneshot::channel();
        let dir = data.0.clone();
        let (endpoint, config) = zenoh.unzip();
        let options = motion_server::server::Options {
            grpc: listener,
            http,
            zenoh: config,
            auth_token: token
                .map(|t| motion_server::auth::AuthToken::new(t).expect("a valid token")),
            max_sessions: motion_server::sessions::MAX_SESSIONS,
            allowed_hosts: Vec::new(),
            tls: tls.as_ref().map(|(files, _)| files.clone()),
            foxglove,
        };
        let task = tokio::spawn(async move {
            motion_server::server::run_with(&dir, options, async {
                let _ = rx.await;
            })
            .await
            .expect("serves");
        });
        let server = Self {
            addr,
            http: http_addr,
            token: token.map(str::to_owned),
            zenoh: endpoint,
            tls_ca: tls.map(|(_, ca)| ca),
            foxglove,
            data,
            shutdown: Some(tx),
            task: Some(task),
        };
        // Readiness: poll until a call succeeds (a NOT_FOUND answer means it serves).
        for _ in 0..200 {
            if let Ok(mut c) =
                Client::connect_tls(server.url(), token, server.tls_ca.as_deref()).await
                && c.get("readiness")
                    .await
                    .err()
                    .and_then(|e| e.status().map(|s| s.code()))
                    == Some(tonic::Code::NotFound)
            {
                return server;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        panic!("server did not come up");
    }

    pub fn url(&self) -> String {
        let scheme = if self.tls_ca.is_some() {
            "https"
        } else {
            "http"
        };
        format!("{scheme}://{}", self.addr)
    }

    pub async fn client(&self) -> Client {
        Client::connect_tls(self.url(), self.token.as_deref(), self.tls_ca.as_deref())
            .await
            .expect("connects")
    }

    /// A Zenoh client (client mode, multicast scouting off) connected to this server.
    pub async fn zenoh_client(&self) -> ZenohClient {
        let endpoint = self.zenoh.as_deref().expect("the server serves Zenoh");
        let ca = self.tls_ca.as_ref().map(|_| {
            let ca = self.data.0.join("test-ca.pem");
            std::fs::write(&ca, self.tls_ca.as_deref().unwrap_or_default()).expect("writes");
            ca
        });
        ZenohClient::connect_tls(endpoint, self.token.as_deref(), ca.as_deref())
            .await
            .expect("connects over Zenoh")
    }

    /// A connection over `transport` ("grpc" or "zenoh").
    pub async fn connection(&self, transport: &str) -> Connection {
        match transport {
            "grpc" => Connection::Grpc(self.client().await),
            _ => Connection::Zenoh(self.zenoh_client().await),
        }
    }

    pub fn data_dir(&self) -> &Path {
        &self.data.0
    }

    /// Stops the server (as Ctrl-C would) and waits for it; returns the data directory.
    pub async fn stop(mut self) -> TempDir {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        if let Some(task) = self.task.take() {
            task.await.expect("server task");
        }
        let data = std::mem::replace(&mut self.data, TempDir(PathBuf::new()));
        std::mem::forget(self);
        data
    }
}

impl Drop for TestServer {
    fn drop(&mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
    }
}

/// A certificate authority and a server certificate it signed for `127.0.0.1` and `localhost`,
/// made for one test (rcgen), as PEM files in `dir`.
pub struct TestCertificates {
    /// The authority's certificate, PEM.
    pub ca_pem: Vec<u8>,
    /// The authority's certificate file.
    pub ca: PathBuf,
    /// The server's certificate file.
    pub cert: PathBuf,
    /// The server's key file.
    pub key: PathBuf,
}

impl TestCertificates {
    /// New certificates in `dir`.
    pub fn new(dir: &Path) -> Self {
        let ca_key = rcgen::KeyPair::generate().expect("a key");
        let mut ca_params = rcgen::CertificateParams::new(Vec::<String>::new()).expect("params");
        ca_params.is_ca = rcgen::IsCa::Ca(rcgen::BasicConstraints::Unconstrained);
        ca_params
            .distinguished_name
            .push(rcgen::DnType::CommonName, "motion test authority");
        let ca_cert = ca_params.self_signed(&ca_key).expect("the authority");
        let issuer = rcgen::Issuer::new(ca_params, ca_key);
        let key = rcgen::KeyPair::generate().expect("a key");
        let params = rcgen::CertificateParams::new(vec!["127.0.0.1".into(), "localhost".into()])
            .expect("params");
        let cert = params.signed_by(&key, &issuer).expect("the server's");
        let files = Self {
            ca_pem: ca_cert.pem().into_bytes(),
            ca: dir.join("ca.pem"),
            cert: dir.join("server.pem"),
            key: dir.join("server-key.pem"),
        };
        std::fs::write(&files.ca, &files.ca_pem).expect("writes");
        std::fs::write(&files.cert, cert.pem()).expect("writes");
        std::fs::write(&files.key, key.serialize_pem()).expect("writes");
        files
    }
}

/// A server's Zenoh endpoint `PROTOCOL/127.0.0.1:PORT` on a free port, and its configuration
/// listening there (peer mode, multicast scouting off).
fn zenoh_on(protocol: &str) -> (String, zenoh::Config) {
    let endpoint = free_zenoh_endpoint().replacen("tcp/", &format!("{protocol}/"), 1);
    let options = motion_server::zenoh::ZenohOptions {
        listen: vec![endpoint.clone()],
        ..Default::default()
    };
    (endpoint, options.config().expect("zenoh config"))
}

/// `tcp/127.0.0.1:PORT` on a port that was free a moment ago.
pub fn free_zenoh_endpoint() -> String {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    format!("tcp/127.0.0.1:{port}")
}

/// An open request with preset names.
pub fn open_request(cueing: &str, platform: &str) -> v1::OpenSessionRequest {
    let preset = |name: &str| {
        Some(v1::ConfigSource {
            source: Some(v1::config_source::Source::Preset(name.to_owned())),
        })
    };
    // A watchdog far above what a loaded CI machine can stall a test for: only the watchdog test
    // itself sets the real 100 ms.
    v1::OpenSessionRequest {
        cueing: preset(cueing),
        platform: preset(platform),
        nominal_rate_hz: 200.0,
        watchdog_timeout_ms: 5_000,
        ..Default::default()
    }
}

/// Opens a session with the default presets (`moog-mb-e` on `stewart-utias`).
pub async fn open_default(client: &mut Connection) -> v1::OpenSessionResponse {
    client
        .open(open_request("moog-mb-e", "stewart-utias"))
        .await
        .expect("opens")
}

/// What streaming a whole maneuver gave back.
pub struct Streamed {
    /// Commands answering states, in order.
    pub answers: Vec<v1::PlatformCommand>,
    /// Parking commands after the last answer.
    pub parking: Vec<v1::PlatformCommand>,
    /// The status the stream ended with (`Ok` for a normal end).
    pub end: Result<(), tonic::Status>,
}

/// Streams `states` (pipelined: sending and receiving at once), then ends the stream and reads
/// every command until the server ends it.
pub async fn stream_all(
    client: &mut Connection,
    session_id: &str,
    states: Vec<v1::VehicleState>,
) -> Streamed {
    let (tx, mut commands) = client.stream(session_id).await.expect("streams");
    let count = states.len();
    let sender = tokio::spawn(async move {
        for s in states {
            if tx.send(s).await.is_err() {
                break;
            }
        }
    });
    let mut answers = Vec::with_capacity(count);
    let mut parking = Vec::new();
    let end = loop {
        match commands.message().await {
            Ok(Some(c))
                if answers.len() < count
                    && c.phase != v1::Phase::Parking as i32
                    && c.phase != v1::Phase::Parked as i32 =>
            {
                answers.push(c)
            }
            Ok(Some(c)) => parking.push(c),
            Ok(None) => break Ok(()),
            Err(status) => break Err(status),
        }
    };
    sender.await.expect("sender");
    Streamed {
        answers,
        parking,
        end,
    }
}

/// Drives `states` in lock step (each state once the previous command has arrived, as a
/// simulator waiting for its motion answer does), then ends the stream and reads every command
/// until the server ends it.
pub async fn drive_lockstep(
    client: &mut Connection,
    session_id: &str,
    states: &[v1::VehicleState],
) -> Streamed {
    use motion_client::drive::{Pacing, drive};
    let driven = drive(client, session_id, states, Pacing::Lockstep, |_| {})
        .await
        .expect("drives");
    Streamed {
        answers: driven.answers,
        parking: driven.parking,
        end: driven.end,
    }
}

/// Flies the first `count` states of the bundled `maneuver` in lock step over gRPC in a session
/// opened with `request`, closes it and returns its id and summary.
pub async fn fly(
    server: &TestServer,
    maneuver_name: &str,
    count: usize,
    request: v1::OpenSessionRequest,
) -> (String, v1::SessionInfo) {
    let states: Vec<_> = motion_client::maneuver::read(&maneuver(maneuver_name))
        .expect("reads")
        .into_iter()
        .take(count)
        .collect();
    let mut client = server.connection("grpc").await;
    let opened = client.open(request).await.expect("opens");
    let live = drive_lockstep(&mut client, &opened.session_id, &states).await;
    assert!(live.end.is_ok(), "{:?}", live.end);
    let info = client.close(&opened.session_id).await.expect("closes");
    (opened.session_id, info)
}

/// Flies a campaign run in lock step: opens its session (`run_id`), drives `states`, closes it;
/// returns what was streamed and the session's summary.
pub async fn fly_run(
    client: &mut Connection,
    run_id: i64,
    states: &[v1::VehicleState],
) -> (Streamed, v1::SessionInfo) {
    let opened = client
        .open(v1::OpenSessionRequest {
            run_id: Some(run_id),
            nominal_rate_hz: 200.0,
            watchdog_timeout_ms: 5_000,
            ..Default::default()
        })
        .await
        .expect("opens the run's session");
    assert_eq!(opened.run_id, run_id);
    let flown = drive_lockstep(client, &opened.session_id, states).await;
    assert!(flown.end.is_ok(), "{:?}", flown.end);
    let info = client.close(&opened.session_id).await.expect("closes");
    (flown, info)
}

/// The replay CSV of `commands`.
pub fn csv_of(commands: &[v1::PlatformCommand]) -> Vec<u8> {
    let mut out = Vec::new();
    motion_proto::csv::write_header(&mut out, &motion_proto::csv::Layout::HEXAPOD).expect("writes");
    for c in commands {
        motion_proto::csv::write_row(&mut out, &motion_proto::csv::Layout::HEXAPOD, c)
            .expect("writes");
    }
    out
}

/// What `motion-server replay` writes for `input` with these presets and the session defaults.
pub fn replay_csv(input: &Path, cueing: &str, platform: &str) -> Vec<u8> {
    use motion_cueing::presets::{PresetKind, find};
    let mut session = motion_server::session_core::SessionCore::new(
        &motion_cueing::CueingConfig::from_toml(
            find(PresetKind::Cueing, cueing).expect("preset").toml,
        )
        .expect("valid"),
        &motion_cueing::PlatformConfig::from_toml(
            find(PresetKind::Platform, platform).expect("preset").toml,
        )
        .expect("valid"),
        motion_server::session_core::SessionParams::replay(),
    )
    .expect("session");
    let mut out = Vec::new();
    let file = std::fs::File::open(input).expect("maneuver");
    motion_server::replay::replay_csv(file, &mut out, &mut session, |_, _| {}).expect("replays");
    out
}

/// Waits until the session has ended and returns its summary: up to 30 s, far above a parking
/// (which runs in real time) and its storing on a loaded machine.
pub async fn ended(client: &mut Connection, id: &str) -> v1::SessionInfo {
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while std::time::Instant::now() < deadline {
        let info = client.get(id).await.expect("known");
        if !info.ended_at.is_empty() {
            return info;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    panic!("session {id} did not end in 30 s");
}

/// Whether `python3` can import `modules` (comma-separated). CI installs the `packages` (`.ci/run`)
/// and must have them; elsewhere a test that needs them says it cannot run rather than pass.
pub fn python_has(modules: &str, packages: &str) -> bool {
    let probe = std::process::Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .output();
    if probe.is_ok_and(|o| o.status.success()) {
        return true;
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "CI must install {packages}"
    );
    eprintln!("skipped: python3 with {packages} is not installed (pip install {packages})");
    false
}

/// A raw Zenoh client session (client mode, multicast off) to `endpoint`, for what the
/// motion client library would not do: bad payloads, monitors, a crash.
pub async fn raw_session(endpoint: &str) -> zenoh::Session {
    zenoh::open(raw_config(endpoint))
        .await
        .expect("joins Zenoh")
}

/// The configuration of [`raw_session`].
pub fn raw_config(endpoint: &str) -> zenoh::Config {
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", "\"client\"").expect("mode");
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .expect("scouting");
    config
        .insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .expect("endpoint");
    config
}

/// An ended session `id` of `samples` samples stored in the data directory `data` (as a server
/// leaves one), with a recording whose messages the caller writes (finish it before serving).
pub async fn stored_session(
    data: &Path,
    id: &str,
    samples: u64,
) -> motion_proto::recording::RecordingWriter<std::io::BufWriter<std::fs::File>> {
    let store = motion_server::session_store::Store::open(data)
        .await
        .expect("opens");
    let row = motion_server::session_store::SessionRow {
        id: id.into(),
        created_at: motion_server::session_store::now_rfc3339(),
        ended_at: Some(motion_server::session_store::now_rfc3339()),
        cueing_config: String::new(),
        platform_config: String::new(),
        labels: Default::default(),
        phase: motion_server::session_core::Phase::Parked,
        end_reason: Some("the client ended its stream".into()),
        sample_count: samples,
        rejected_count: 0,
        fidelity_report: None,
        recording_path: Some(format!("recordings/{id}.mcap")),
        parent_session_id: None,
        run_id: None,
    };
    store.insert(&row).await.expect("inserted");
    store.close().await;
    std::fs::create_dir_all(data.join("recordings")).expect("dir");
    let file = std::fs::File::create(data.join(format!("recordings/{id}.mcap"))).expect("file");
    motion_proto::recording::RecordingWriter::new(std::io::BufWriter::new(file), Default::default())
        .expect("writer")
}

/// The key of a session opened elsewhere, to prove a raw client's messages with (as the session's
/// own client does).
pub fn session_key(
    opened: &v1::OpenSessionResponse,
) -> std::sync::Arc<motion_client::session_keys::Held> {
    let keys = motion_client::session_keys::SessionKeys::default();
    keys.keep(&opened.session_id, &opened.session_key)
        .expect("a session key");
    keys.require(&opened.session_id).expect("kept")
}

/// The command in `sample` from session's command key, its proof checked and its payload opened
/// with `key` (panics unless the server sealed and proved it, freshly).
pub fn open_command(
    key: &motion_client::session_keys::Held,
    sample: &zenoh::sample::Sample,
) -> v1::PlatformCommand {
    motion_client::zenoh::read_command(key, sample)
        .expect("a command the server sealed and proved")
        .expect("decodes")
}

/// Puts `state` on session `id`'s state key from a raw Zenoh session, as the client library does
/// (sealed and proven with `key`, Zenoh's default encoding).
pub async fn put_vehicle_state(
    zenoh: &zenoh::Session,
    id: &str,
    key: &motion_client::session_keys::Held,
    state: &v1::VehicleState,
) {
    put_state(
        zenoh,
        id,
        key,
        prost::Message::encode_to_vec(state),
        Default::default(),
    )
    .await;
}

/// Puts `payload` on session `id`'s state key from a raw Zenoh session, sealed and proven with
/// `key`.
pub async fn put_state(
    zenoh: &zenoh::Session,
    id: &str,
    key: &motion_client::session_keys::Held,
    mut payload: Vec<u8>,
    encoding: zenoh::bytes::Encoding,
) {
    let proof = key
        .seal(motion_proto::proof::What::State, &mut payload)
        .to_vec();
    zenoh
        .put(motion_proto::keys::state(id), payload)
        .encoding(encoding)
        .attachment(proof)
        .await
        .expect("puts");
}

/// A Zenoh access control that allows everything (an `access_control` section of its own, which
/// the server keeps): servers that serve through each other, or a router whose rules let
/// clients see each other.
pub fn open_access_control(config: &mut zenoh::Config) {
    config
        .insert_json5(
            "access_control",
            "{ enabled: false, default_permission: \"allow\" }",
        )
        .expect("access control");
}

/// Runs the Python client `tests/python/SCRIPT` against `server` (it compiles the protos into a
/// temporary directory first) and returns the JSON it prints.
pub async fn python_client(script: &str, server: impl AsRef<std::ffi::OsStr>) -> serde_json::Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = TempDir::new(&format!("python-{script}"));
    let output = tokio::process::Command::new("python3")
        .arg(root.join("tests/python").join(script))
        .arg(server)
        .arg(root.join("proto"))
        .arg(&out.0)
        .output()
        .await
        .expect("runs python3");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("JSON")
}

/// Judges a stream of commands received for `platform` (a preset) from outside with
/// [`motion_cueing::audit`]: divided differences of what is sent against the platform's limits,
/// joints against the pose, breaks. Panics naming the first command that breaks a limit.
pub fn audit(platform: &str, commands: &[v1::PlatformCommand]) {
    let config = motion_server::config_source::platform(platform).expect("platform preset");
    let platform = motion_cueing::platform::Platform::new(&config);
    let mut audit = motion_cueing::audit::Audit::new(&platform, 0.1);
    let dof6 = |d: &Option<v1::Dof6>| d.map(|d| [d.x, d.y, d.z, d.roll, d.pitch, d.yaw]);
    for c in commands {
        let pose = dof6(&c.pose).expect("a pose");
        let servo = dof6(&c.servo_pose);
        let joints: [f64; 6] = if c.actuator_lengths_m.is_empty() {
            c.joint_positions.as_slice().try_into().expect("six joints")
        } else {
            c.actuator_lengths_m
                .as_slice()
                .try_into()
                .expect("six legs")
        };
        let sent = motion_cueing::audit::Sent {
            time_s: c.time_s,
            pose: &pose,
            joints: &joints,
            servo_pose: servo.as_ref(),
        };
        if let Err(v) = audit.check(&sent) {
            panic!("{v}");
        }
    }
}
