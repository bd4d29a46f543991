//! The live view's server push, `GET /api/v1/sessions/{id}/live`, from outside: a viewer that
//! never reads while a session streams misses frames and delays nothing; what a frame says is
//! what the session sent (its drawing checked against the legs' lengths the command carries); an
//! ended session's summary comes at once, an unknown one is a 404.

mod common;

use std::io::{Read as _, Write as _};

use common::{TestServer, drive_lockstep, maneuver, open_request};
use serde_json::Value;

/// A viewer on a plain socket that sends its request and reads nothing until told to.
struct Viewer {
    socket: std::net::TcpStream,
    /// What it has read so far.
    raw: Vec<u8>,
}

impl Viewer {
    fn open(server: &TestServer, path: &str) -> Self {
        let http = server.http.expect("REST");
        let mut socket = std::net::TcpStream::connect(http).expect("connects");
        // A server that stops answering fails the test instead of hanging it.
        socket
            .set_read_timeout(Some(std::time::Duration::from_secs(60)))
            .expect("a read timeout");
        write!(
            socket,
            "GET /api/v1{path} HTTP/1.1\r\nHost: {http}\r\nConnection: close\r\n\r\n"
        )
        .expect("sends");
        Self {
            socket,
            raw: Vec::new(),
        }
    }

    /// Reads until the response's headers have come: the server has taken this viewer on.
    fn wait_for_headers(&mut self) {
        self.read_until(|text| text.contains("\r\n\r\n"));
    }

    /// Reads until the first whole event has come.
    fn wait_for_an_event(&mut self) {
        self.read_until(|text| !events(text).is_empty());
    }

    fn read_until(&mut self, done: impl Fn(&str) -> bool) {
        let mut chunk = [0_u8; 4096];
        while !done(&String::from_utf8_lossy(&self.raw)) {
            let n = self.socket.read(&mut chunk).expect("reads");
            assert!(n > 0, "the response ended early: {:?}", self.text());
            self.raw.extend_from_slice(&chunk[..n]);
        }
    }

    fn text(&self) -> String {
        String::from_utf8_lossy(&self.raw).into_owned()
    }

    /// Everything the server sent, to the end of the response: the status line and the events
    /// (`event` name and its data, parsed).
    fn read_all(mut self) -> (String, Vec<(String, Value)>) {
        self.socket.read_to_end(&mut self.raw).expect("reads");
        let text = self.text();
        let status = text.lines().next().unwrap_or_default().to_owned();
        (status, events(&text))
    }
}

/// The whole events in a response read so far.
fn events(text: &str) -> Vec<(String, Value)> {
    let mut events = Vec::new();
    let (mut name, mut data) = (String::new(), String::new());
    for line in text.lines() {
        if let Some(n) = line.strip_prefix("event: ") {
            name = n.to_owned();
        } else if let Some(d) = line.strip_prefix("data: ") {
            data.push_str(d);
        } else if line.is_empty() && !name.is_empty() {
            let parsed = serde_json::from_str(&data).unwrap_or(Value::Null);
            events.push((std::mem::take(&mut name), parsed));
            data.clear();
        }
    }
    events
}

fn xyz(v: &Value) -> [f64; 3] {
    std::array::from_fn(|i| v[i].as_f64().expect("a number"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_viewer_that_never_reads_misses_frames_and_delays_no_command() {
    let server = TestServer::builder("live-slow-viewer").http().start().await;
    let mut client = server.connection("grpc").await;
    let opened = client
        .open(open_request("moog-mb-e", "stewart-utias"))
        .await
        .expect("opens");
    // At 60 frames a second, the most it may ask for; taken on before the first state, after
    // which it reads nothing until the session has ended.
    let mut slow = Viewer::open(
        &server,
        &format!("/sessions/{}/live?hz=60", opened.session_id),
    );
    slow.wait_for_headers();
    let states: Vec<_> = motion_client::maneuver::read(&maneuver("b737_landing.csv"))
        .expect("reads")
        .into_iter()
        .take(3000)
        .collect();
    let started = std::time::Instant::now();
    let flown = drive_lockstep(&mut client, &opened.session_id, &states).await;
    let streamed_s = started.elapsed().as_secs_f64();
    assert!(flown.end.is_ok(), "{:?}", flown.end);
    assert_eq!(flown.answers.len(), 3000, "every state answered");
    let info = client.close(&opened.session_id).await.expect("closes");
    assert_eq!(info.sample_count, 3000);

    let (status, events) = slow.read_all();
    assert_eq!(status, "HTTP/1.1 200 OK");
    let frames: Vec<&Value> = events
        .iter()
        .filter(|(name, _)| name == "frame")
        .map(|(_, v)| v)
        .collect();
    // One frame per tick at most, whatever the session sent: the rest were skipped, not queued.
    let ticks = 60.0 * (streamed_s + started.elapsed().as_secs_f64()) + 2.0;
    assert!(
        !frames.is_empty() && (frames.len() as f64) <= ticks && frames.len() < 3000 / 4,
        "{} frames for 3000 states in {streamed_s:.2} s",
        frames.len()
    );
    let seqs: Vec<u64> = frames
        .iter()
        .map(|f| f["seq"].as_u64().expect("seq"))
        .collect();
    assert!(
        seqs.windows(2).all(|w| w[0] <= w[1]),
        "frames in order: {seqs:?}"
    );
    // The end: the session's summary, last.
    let (name, ended) = events.last().expect("events");
    assert_eq!(name, "ended");
    assert_eq!(ended["sample_count"], 3000);
    assert_eq!(ended["end_reason"], "the client ended its stream");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_frame_shows_what_the_session_sent_and_draws_the_legs_it_commanded() {
    let server = TestServer::builder("live-frame").http().start().await;
    let mut client = server.connection("grpc").await;
    let opened = client
        .open(open_request("moog-mb-e", "stewart-utias"))
        .await
        .expect("opens");
    let states: Vec<_> = motion_client::maneuver::read(&maneuver("b737_takeoff.csv"))
        .expect("reads")
        .into_iter()
        .take(1200)
        .collect();
    // In lock step with the stream kept open: the session is running, its last frame the
    // answer to the last state.
    let (states_tx, mut commands) = client.stream(&opened.session_id).await.expect("streams");
    let mut answered = None;
    for state in &states {
        states_tx.send(*state).await.expect("sends");
        answered = Some(commands.message().await.expect("answer").expect("command"));
    }
    let last = answered.expect("answers");
    let mut viewer = Viewer::open(&server, &format!("/sessions/{}/live", opened.session_id));
    viewer.wait_for_an_event();
    // Closing parks it: the parking commands go out on the stream until the server ends it.
    let parking = tokio::spawn(async move {
        let mut parking = Vec::new();
        while let Ok(Some(command)) = commands.message().await {
            parking.push(command);
        }
        parking
    });
    let info = client.close(&opened.session_id).await.expect("closes");
    let parking = parking.await.expect("reads the parking commands");
    drop(states_tx);
    let (_, events) = viewer.read_all();
    let (name, frame) = events.first().expect("a frame first");
    assert_eq!(name, "frame", "{events:?}");
    assert_eq!(frame["seq"], last.seq);
    assert_eq!(frame["time_s"].as_f64(), Some(last.time_s));
    assert_eq!(frame["phase"], "ACTIVE");
    assert_eq!(frame["samples"], states.len());
    // The vehicle's cues are the last state's; the felt ones the last command's.
    let state = states.last().expect("states");
    let f = state.specific_force.expect("force");
    assert_eq!(
        xyz(&frame["vehicle"]["specific_force_mps2"]),
        [f.x, f.y, f.z]
    );
    let felt = last.simulated_specific_force.expect("felt");
    assert_eq!(
        xyz(&frame["felt"]["specific_force_mps2"]),
        [felt.x, felt.y, felt.z]
    );
    // The drawing, checked from outside: each leg drawn from its base joint to its platform
    // joint is as long as the command's leg (1e-9 m: the two are computed apart, the same
    // kinematics in a different order of operations).
    let drawing = &frame["drawing"];
    assert_eq!(drawing["legs"], true);
    for (i, length) in last.actuator_lengths_m.iter().enumerate() {
        let (base, top) = (xyz(&drawing["base"][i]), xyz(&drawing["top"][i]));
        let drawn = (0..3)
            .map(|k| (top[k] - base[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(
            (drawn - length).abs() < 1e-9,
            "leg {i}: {drawn} vs {length}"
        );
    }
    // The end: the session's summary, after the last parking command's frame (none is lost
    // however the ticks fall). Parked at neutral: no limit used.
    let [.., (name, frame), (end, _)] = &events[..] else {
        panic!("a frame and the end: {events:?}");
    };
    assert_eq!((name.as_str(), end.as_str()), ("frame", "ended"));
    let parked = parking.last().expect("parking commands");
    assert_eq!(frame["seq"], parked.seq);
    assert_eq!(frame["phase"], "PARKED");
    assert_eq!(frame["samples"], info.sample_count);
    let used: Vec<&Value> = frame["limit_use"]
        .as_array()
        .expect("limit use")
        .iter()
        .collect();
    assert_eq!(used.len(), 7, "six coordinates and the legs");
    assert!(
        used.iter()
            .take(6)
            .all(|u| u["use"].as_f64().is_some_and(|x| x < 1e-6)),
        "{used:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_ended_session_gets_its_summary_at_once_and_an_unknown_one_is_a_404() {
    let server = TestServer::builder("live-ended").http().start().await;
    let (id, info) = common::fly(
        &server,
        "b747_turbulence.csv",
        200,
        open_request("moog-mb-e", "stewart-utias"),
    )
    .await;
    let (status, events) = Viewer::open(&server, &format!("/sessions/{id}/live")).read_all();
    assert_eq!(status, "HTTP/1.1 200 OK");
    assert_eq!(events.len(), 1, "{events:?}");
    assert_eq!(events[0].0, "ended");
    assert_eq!(events[0].1["sample_count"], info.sample_count);
    let (status, _) = Viewer::open(&server, "/sessions/no-such-session/live").read_all();
    assert_eq!(status, "HTTP/1.1 404 Not Found");
    let (status, _) = Viewer::open(&server, &format!("/sessions/{id}/live?hz=1000")).read_all();
    assert_eq!(status, "HTTP/1.1 400 Bad Request");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_takes_eight_viewers_and_refuses_a_ninth() {
    let server = TestServer::builder("live-many").http().start().await;
    let mut client = server.connection("grpc").await;
    let opened = client
        .open(open_request("moog-mb-e", "stewart-utias"))
        .await
        .expect("opens");
    let path = format!("/sessions/{}/live", opened.session_id);
    let mut viewers: Vec<Viewer> = (0..motion_server::sessions::MAX_VIEWERS_PER_SESSION)
        .map(|_| Viewer::open(&server, &path))
        .collect();
    // Each is counted once its request is served: wait for every one's headers.
    for viewer in &mut viewers {
        viewer.wait_for_headers();
    }
    let (status, _) = Viewer::open(&server, &path).read_all();
    assert_eq!(status, "HTTP/1.1 429 Too Many Requests");
    // Closing the session ends every viewer's stream with its summary; their places are free.
    client.close(&opened.session_id).await.expect("closes");
    for viewer in viewers {
        let (status, events) = viewer.read_all();
        assert_eq!(status, "HTTP/1.1 200 OK");
        assert_eq!(events.last().map(|(n, _)| n.as_str()), Some("ended"));
    }
}
