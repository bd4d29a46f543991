//! The floors a server is measured against at the same N: what its transports cost with no
//! session behind them.
//!
//! - **gRPC echo** ([`super::echo`]): the service's own gRPC interface answering every state
//!   with a command of the real size (one the server made) and doing nothing else, served as
//!   `motion-server` serves it ([`motion_server::server::grpc_builder`]'s
//!   HTTP/2 windows, [`motion_server::server::grpc_incoming`]'s `TCP_NODELAY` and coalesced
//!   writes) and driven by the same client code as the sessions.
//! - **Zenoh echo**: a peer with the server's Zenoh configuration, access-control rules and
//!   runtimes, on sessions' keys, that answers each state inside its subscriber's callback, as
//!   Zenoh's own `z_pong` does, on a publisher set as the server's command publishers are
//!   (`RealTime`, not express, dropping when a link is full, the same encoding). Its client is
//!   this benchmark's: per session a publisher set as the client library's state publisher
//!   (`RealTime`, express, blocking, the same encoding) and a subscriber read through a queue of
//!   the library's size. It seals and proves nothing, so next to a session it leaves out the
//!   client's sealing as well as the server's work. It is Zenoh as its own examples use it, not
//!   a lower bound: the server puts its commands from Zenoh's transmit runtime instead of the
//!   callback (`server/src/zenoh/outbox.rs` says why), and can spend less per state than this
//!   echo.
//!
//! Each floor is this benchmark's own binary in a process of its own (`--echo-server grpc` or
//! `--echo-server zenoh`, see [`serve`]), so that its CPU and memory are its own, as the server's
//! are.

use motion_client::v1;
use motion_proto::keys;
use prost::Message as _;
use zenoh::Wait as _;
use zenoh::bytes::Encoding;
use zenoh::qos::{CongestionControl, Priority};

/// The key a Zenoh echo session's states are put on: a session's key, so that the server's
/// access-control rules check it as they check a session's.
pub fn state_key(session: usize) -> String {
    keys::state(&format!("echo-{session}"))
}

/// The key a Zenoh echo session's commands come back on.
pub fn command_key(session: usize) -> String {
    keys::command(&format!("echo-{session}"))
}

/// What a floor's process is told on its command line.
pub struct EchoArgs {
    /// `grpc` or `zenoh`.
    pub transport: String,
    /// The gRPC address (`127.0.0.1:PORT`) or Zenoh endpoint (`tcp/127.0.0.1:PORT`) to listen on.
    pub listen: String,
    /// The command every state is answered with, encoded, in hex.
    pub template_hex: String,
    /// Zenoh: how many sessions' keys to answer on.
    pub sessions: usize,
}

/// Serves as `args` say until killed: the child process's whole life.
pub fn serve(args: EchoArgs) {
    let template = v1::PlatformCommand::decode(unhex(&args.template_hex).as_slice())
        .expect("--template: an encoded PlatformCommand in hex");
    let runtime = tokio::runtime::Runtime::new().expect("runtime");
    match args.transport.as_str() {
        "grpc" => runtime.block_on(serve_grpc(&args.listen, template)),
        "zenoh" => runtime.block_on(serve_zenoh(&args.listen, template, args.sessions)),
        other => panic!("--echo-server: grpc or zenoh, not {other}"),
    }
}

/// Hex of `bytes`.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(text: &str) -> Vec<u8> {
    (0..text.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&text[i..i + 2], 16).expect("--template: hex"))
        .collect()
}

async fn serve_grpc(listen: &str, command: v1::PlatformCommand) {
    let listener = tokio::net::TcpListener::bind(listen)
        .await
        .expect("the gRPC echo binds");
    motion_server::server::grpc_builder()
        .add_service(super::echo::service(command))
        .serve_with_incoming(motion_server::server::grpc_incoming(listener))
        .await
        .expect("the gRPC echo serves");
}

async fn serve_zenoh(listen: &str, template: v1::PlatformCommand, sessions: usize) {
    let options = motion_server::zenoh::ZenohOptions {
        listen: vec![listen.to_owned()],
        ..Default::default()
    };
    let mut config = options.config().expect("the server's Zenoh configuration");
    motion_server::zenoh::restrict_links(&mut config).expect("the server's access control");
    let zenoh = zenoh::open(config).await.expect("the Zenoh echo opens");
    let mut held = Vec::with_capacity(sessions);
    for session in 0..sessions {
        let publisher = zenoh
            .declare_publisher(command_key(session))
            .express(false)
            .priority(Priority::RealTime)
            .congestion_control(CongestionControl::Drop)
            .encoding(Encoding::APPLICATION_PROTOBUF.with_schema(keys::PLATFORM_COMMAND_SCHEMA))
            .await
            .expect("declares a command publisher");
        let template = template.clone();
        let subscriber = zenoh
            .declare_subscriber(state_key(session))
            .callback(move |sample| {
                let bytes = sample.payload().to_bytes();
                if let Ok(state) = v1::VehicleState::decode(bytes.as_ref()) {
                    let command = v1::PlatformCommand {
                        seq: state.seq,
                        time_s: state.time_s,
                        ..template.clone()
                    };
                    let _ = publisher.put(command.encode_to_vec()).wait();
                }
            })
            .await
            .expect("declares a state subscriber");
        held.push(subscriber);
    }
    std::future::pending::<()>().await;
}
