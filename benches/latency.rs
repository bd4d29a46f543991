//! Round-trip latency of one session at 1 kHz in lock-step, against a bare tonic bidirectional
//! echo of the same messages, measured in the same run on the same machine:
//!
//! ```sh
//! cargo bench -p motion-tests --bench latency
//! ```
//!
//! Both servers run in-process on 127.0.0.1:0. Each stream gets a state every millisecond and
//! waits for its command before the next (a simulator that waits for its motion answer); the two
//! streams are interleaved half a period apart so both see the same machine. The
//! baseline answers each state with a precomputed command of the real size, so the difference is
//! what the service adds: validation, washout, envelope, kinematics, recording hand-off.

use std::pin::Pin;
use std::time::{Duration, Instant};

use futures::{Stream, StreamExt as _};
use motion_client::{Client, maneuver, v1};
use motion_proto::v1::motion_cueing_server::{MotionCueing, MotionCueingServer};
use tonic::{Request, Response, Status, Streaming};

const SAMPLES: usize = 10_000;
const PERIOD: Duration = Duration::from_millis(1);

/// The baseline: answers every state with a command of the real size, and nothing else.
struct Echo {
    command: v1::PlatformCommand,
}

type Commands = Pin<Box<dyn Stream<Item = Result<v1::PlatformCommand, Status>> + Send>>;

#[tonic::async_trait]
impl MotionCueing for Echo {
    async fn open_session(
        &self,
        _: Request<v1::OpenSessionRequest>,
    ) -> Result<Response<v1::OpenSessionResponse>, Status> {
        Ok(Response::new(v1::OpenSessionResponse {
            session_id: "echo".into(),
            ..Default::default()
        }))
    }
    type StreamSessionStream = Commands;
    async fn stream_session(
        &self,
        request: Request<Streaming<v1::VehicleState>>,
    ) -> Result<Response<Commands>, Status> {
        let template = self.command.clone();
        let answers = request.into_inner().map(move |state| {
            let state = state?;
            Ok(v1::PlatformCommand {
                seq: state.seq,
                time_s: state.time_s,
                ..template.clone()
            })
        });
        Ok(Response::new(Box::pin(answers)))
    }
    async fn close_session(
        &self,
        _: Request<v1::CloseSessionRequest>,
    ) -> Result<Response<v1::SessionInfo>, Status> {
        Ok(Response::new(v1::SessionInfo::default()))
    }
    async fn get_session(
        &self,
        _: Request<v1::GetSessionRequest>,
    ) -> Result<Response<v1::SessionInfo>, Status> {
        Ok(Response::new(v1::SessionInfo::default()))
    }
}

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

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[(((p / 100.0) * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1)]
}

fn main() {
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
        let service = tokio::spawn(async move {
            motion_server::server::run(&service_dir, listener, None, async {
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

        let echo_listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("binds");
        let echo_url = format!("http://{}", echo_listener.local_addr().expect("address"));
        tokio::spawn(
            tonic::transport::Server::builder()
                .add_service(MotionCueingServer::new(Echo { command }))
                .serve_with_incoming(tokio_stream::wrappers::TcpListenerStream::new(
                    echo_listener,
                )),
        );
        tokio::time::sleep(Duration::from_millis(100)).await;

        // Interleaved, so both see the same machine: the session at t = k ms, the echo half a
        // period later, each in lock-step at 1 kHz.
        let (mut session, mut echo) = (
            Lockstep::open(service_url).await,
            Lockstep::open(echo_url).await,
        );
        let (mut service_rtt, mut echo_rtt) =
            (Vec::with_capacity(SAMPLES), Vec::with_capacity(SAMPLES));
        let start = tokio::time::Instant::now();
        for (k, state) in states.iter().enumerate() {
            tokio::time::sleep_until(start + PERIOD * k as u32).await;
            service_rtt.push(session.round_trip(*state).await.0);
            tokio::time::sleep_until(start + PERIOD * k as u32 + PERIOD / 2).await;
            echo_rtt.push(echo.round_trip(*state).await.0);
        }
        session.close().await;
        echo.close().await;

        let _ = stop_service.send(());
        let _ = service.await;
        let _ = std::fs::remove_dir_all(&data);

        println!("round trip, {SAMPLES} states at 1 kHz in lock-step (µs):");
        println!("{:<24}{:>10}{:>10}{:>10}", "", "p50", "p99", "p99.9");
        let mut rows = Vec::new();
        for (name, mut rtt) in [
            ("motion-cueing session", service_rtt),
            ("bare tonic echo", echo_rtt),
        ] {
            rtt.sort_by(f64::total_cmp);
            let row = [
                percentile(&rtt, 50.0),
                percentile(&rtt, 99.0),
                percentile(&rtt, 99.9),
            ];
            println!("{name:<24}{:>10.1}{:>10.1}{:>10.1}", row[0], row[1], row[2]);
            rows.push(row);
        }
        let (s, e) = (rows[0], rows[1]);
        println!(
            "{:<24}{:>10.2}{:>10.2}{:>10.2}",
            "ratio",
            s[0] / e[0],
            s[1] / e[1],
            s[2] / e[2]
        );
        println!(
            "p50 over the baseline: {:.1} µs (target ≤ 20 µs); p99 ratio {:.2} (target ≤ 1.5)",
            s[0] - e[0],
            s[1] / e[1]
        );
    });
}
