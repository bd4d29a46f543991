//! The campaign page at `/` in a real browser: Debian's Chromium, headless, driven through
//! ChromeDriver's W3C WebDriver HTTP API (`.ci/run` installs `chromium` and `chromium-driver`).
//! A campaign is created in the page, a run is flown by the client over gRPC with a bundled
//! maneuver, rated in the form that appears when the run has been flown, and its result shown.

mod common;

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use common::{TestServer, fly_run, maneuver};
use motion_client::maneuver as read_maneuver;
use serde_json::{Value, json};

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
/// The W3C key of an element reference.
const ELEMENT: &str = "element-6066-11e4-a52e-4f735466cecf";

/// ChromeDriver on a free loopback port, killed on drop.
struct Driver {
    child: Child,
    base: String,
    http: reqwest::Client,
    session: String,
}

impl Drop for Driver {
    fn drop(&mut self) {
        // End the browser session first (a test that panicked did not), so no Chromium outlives
        // its driver: a plain HTTP DELETE, since a drop cannot await.
        if !self.session.is_empty()
            && let Some(address) = self.base.strip_prefix("http://")
            && let Ok(mut stream) = std::net::TcpStream::connect(address)
        {
            use std::io::{Read as _, Write as _};
            let _ = stream.set_read_timeout(Some(Duration::from_secs(10)));
            let request = format!(
                "DELETE /session/{} HTTP/1.1\r\nHost: {address}\r\nConnection: close\r\n\r\n",
                self.session
            );
            if stream.write_all(request.as_bytes()).is_ok() {
                let _ = stream.read_to_end(&mut Vec::new());
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Driver {
    async fn start() -> Self {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let child = Command::new(CHROMEDRIVER)
            .args([format!("--port={port}"), "--allowed-ips=127.0.0.1".into()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("starts chromedriver");
        let base = format!("http://127.0.0.1:{port}");
        let http = reqwest::Client::new();
        let mut driver = Self {
            child,
            base,
            http,
            session: String::new(),
        };
        for _ in 0..100 {
            if driver
                .http
                .get(format!("{}/status", driver.base))
                .send()
                .await
                .is_ok()
            {
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        let created = driver
            .call(
                "POST",
                "/session",
                json!({"capabilities": {"alwaysMatch": {"browserName": "chrome", "goog:chromeOptions": {
                    "binary": CHROMIUM,
                    "args": ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                             "--no-first-run", "--disable-extensions", "--window-size=1200,1600"]}}}}),
            )
            .await;
        driver.session = created["sessionId"]
            .as_str()
            .expect("a WebDriver session")
            .to_owned();
        driver
    }

    async fn call(&self, method: &str, path: &str, body: Value) -> Value {
        let url = format!("{}{path}", self.base);
        let request = match method {
            "GET" => self.http.get(url),
            "DELETE" => self.http.delete(url),
            _ => self.http.post(url).json(&body),
        };
        let answer: Value = request
            .send()
            .await
            .expect("chromedriver answers")
            .json()
            .await
            .expect("JSON");
        answer["value"].clone()
    }

    async fn session_call(&self, method: &str, path: &str, body: Value) -> Value {
        self.call(method, &format!("/session/{}{path}", self.session), body)
            .await
    }

    async fn go(&self, url: &str) {
        self.session_call("POST", "/url", json!({"url": url})).await;
    }

    /// The element `css` selects now, if any.
    async fn element(&self, css: &str) -> Option<String> {
        let found = self
            .session_call(
                "POST",
                "/element",
                json!({"using": "css selector", "value": css}),
            )
            .await;
        found[ELEMENT].as_str().map(str::to_owned)
    }

    /// The element `css` selects, waiting up to 10 s for it to appear.
    async fn find(&self, css: &str) -> String {
        for _ in 0..200 {
            if let Some(id) = self.element(css).await {
                return id;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let error = self.text("#error").await;
        panic!("no `{css}` on the page (page error: {error:?})");
    }

    /// How many elements `css` selects now.
    async fn count(&self, css: &str) -> usize {
        let found = self
            .session_call(
                "POST",
                "/elements",
                json!({"using": "css selector", "value": css}),
            )
            .await;
        found.as_array().map_or(0, Vec::len)
    }

    /// Runs `script` in the page; its return value.
    async fn run(&self, script: &str) -> Value {
        self.session_call(
            "POST",
            "/execute/sync",
            json!({"script": script, "args": []}),
        )
        .await
    }

    /// An attribute (or, for `textContent`, the text) of what `css` selects, read in one step in
    /// the page (a view redrawn 30 times a second replaces its elements between two WebDriver
    /// calls).
    async fn now(&self, css: &str, what: &str) -> String {
        let css = serde_json::to_string(css).expect("JSON");
        let read = if what == "textContent" {
            "e.textContent".to_owned()
        } else {
            format!(
                "e.getAttribute({})",
                serde_json::to_string(what).expect("JSON")
            )
        };
        self.run(&format!(
            "const e = document.querySelector({css}); return e ? {read} : null;"
        ))
        .await
        .as_str()
        .unwrap_or_default()
        .to_owned()
    }

    /// Whether the element `css` selects is shown (waiting for it to exist).
    async fn displayed(&self, css: &str) -> bool {
        let id = self.find(css).await;
        self.session_call("GET", &format!("/element/{id}/displayed"), Value::Null)
            .await
            .as_bool()
            .unwrap_or(false)
    }

    /// Where the element `css` selects is on the page: x, y, width, height (CSS pixels).
    async fn rect(&self, css: &str) -> [f64; 4] {
        let id = self.find(css).await;
        let r = self
            .session_call("GET", &format!("/element/{id}/rect"), Value::Null)
            .await;
        ["x", "y", "width", "height"].map(|k| r[k].as_f64().unwrap_or(f64::NAN))
    }

    /// A screenshot of the page, saved as `name` in the test's directory: its PNG bytes.
    async fn screenshot(&self, name: &str) -> Vec<u8> {
        use base64::Engine as _;
        let png = self.session_call("GET", "/screenshot", Value::Null).await;
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(png.as_str().expect("a screenshot"))
            .expect("base64");
        let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
        std::fs::write(&path, &bytes).expect("saves the screenshot");
        bytes
    }

    async fn click(&self, css: &str) {
        let id = self.find(css).await;
        self.session_call("POST", &format!("/element/{id}/click"), json!({}))
            .await;
    }

    async fn type_in(&self, css: &str, text: &str) {
        let id = self.find(css).await;
        self.session_call("POST", &format!("/element/{id}/clear"), json!({}))
            .await;
        self.session_call(
            "POST",
            &format!("/element/{id}/value"),
            json!({"text": text}),
        )
        .await;
    }

    async fn text(&self, css: &str) -> String {
        match self.element(css).await {
            Some(id) => self
                .session_call("GET", &format!("/element/{id}/text"), Value::Null)
                .await
                .as_str()
                .unwrap_or_default()
                .to_owned(),
            None => String::new(),
        }
    }

    /// Waits until `css`'s text contains `needle`; returns the text.
    async fn wait_text(&self, css: &str, needle: &str) -> String {
        for _ in 0..200 {
            let text = self.text(css).await;
            if text.contains(needle) {
                return text;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        panic!(
            "`{css}` never showed `{needle}`: {:?} (page error: {:?})",
            self.text(css).await,
            self.text("#error").await
        );
    }
}

fn browser_installed() -> bool {
    if std::path::Path::new(CHROMIUM).exists() && std::path::Path::new(CHROMEDRIVER).exists() {
        return true;
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "CI must install chromium and chromium-driver"
    );
    eprintln!(
        "skipped: Debian's chromium and chromium-driver are not installed (apt-get install chromium chromium-driver)"
    );
    false
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_campaign_is_created_flown_rated_and_its_result_shown_in_the_page() {
    if !browser_installed() {
        return;
    }
    let server = TestServer::builder("web").http().start().await;
    let page = format!("http://{}/", server.http.expect("REST"));
    let browser = Driver::start().await;

    // Create the campaign and everything in it through the page.
    browser.go(&page).await;
    browser.type_in("#new-campaign-name", "web campaign").await;
    browser
        .click("#new-campaign-questionnaire option[value='1']")
        .await;
    browser.click("#create-campaign").await;
    browser.wait_text("#campaign-name", "web campaign").await;
    browser.type_in("#condition-name", "third order").await;
    browser.type_in("#condition-code", "A").await;
    browser
        .click("#condition-cueing option[value='classical-third-order']")
        .await;
    browser.click("#add-condition").await;
    browser.wait_text("#conditions", "third order").await;
    browser.type_in("#pilot-code", "P1").await;
    browser.click("#add-pilot").await;
    browser.wait_text("#pilots", "P1").await;
    browser.type_in("#task-name", "landing").await;
    browser.click("#add-task").await;
    browser.wait_text("#tasks", "landing").await;
    browser.click("#plan-runs").await;
    browser.wait_text("#planned", "1 runs planned").await;

    // The pilot's kiosk shows the run by its code; the simulator flies it. Every request the
    // page makes from here is recorded: the kiosk must not fetch the campaign (its conditions'
    // names and configurations) nor any session.
    browser
        .run("window.fetched = []; const f = window.fetch; window.fetch = (url, o) => { window.fetched.push(String(url)); return f(url, o); };")
        .await;
    browser.click(".pilot-link").await;
    let next = browser.wait_text("#next-run", "condition A").await;
    assert!(!next.contains("third order"), "blinded: {next}");
    assert!(
        !browser.displayed("#sessions-link").await,
        "the kiosk hides the navigation"
    );
    let run_id: i64 = next
        .rsplit("run id ")
        .next()
        .and_then(|s| s.trim().parse().ok())
        .expect("the run id on the page");
    let states: Vec<_> = read_maneuver::read(&maneuver("b737_landing.csv"))
        .expect("reads")
        .into_iter()
        .take(300)
        .collect();
    let mut client = server.connection("grpc").await;
    fly_run(&mut client, run_id, &states).await;

    // The rating form appears; submitted half done, it says what is left next to the button.
    browser.find("#rating-form").await;
    browser.click("#rate-1-3").await;
    browser.click("#submit-ratings").await;
    let left = browser
        .wait_text("#form-error", "rate every item: 2, 3, 4, 5 are left")
        .await;
    assert!(!left.is_empty());
    let (button, error) = (
        browser.rect("#submit-ratings").await,
        browser.rect("#form-error").await,
    );
    assert!(
        error[2] > 0.0 && (error[1] - button[1]).abs() < button[3] && error[0] > button[0],
        "the error beside the button: {error:?} vs {button:?}"
    );
    let png = browser.screenshot("web-rating-form.png").await;
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 10_000,
        "a screenshot of the form"
    );
    // Rate every Langley item with large buttons and submit.
    for (item, value) in [(1, 3), (2, 4), (3, 2), (4, 5), (5, 3)] {
        browser.click(&format!("#rate-{item}-{value}")).await;
    }
    browser.click("#submit-ratings").await;
    browser.wait_text("#rated", "Thank you").await;
    let fetched = browser.run("return window.fetched;").await;
    let fetched: Vec<&str> = fetched
        .as_array()
        .expect("recorded")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    let allowed = [
        "/api/v1/campaigns/1/pilots/1/next".to_owned(),
        format!("/api/v1/runs/{run_id}"),
        format!("/api/v1/runs/{run_id}/ratings"),
        "/api/v1/questionnaires/1".to_owned(),
    ];
    assert!(
        fetched.iter().all(|url| allowed.iter().any(|a| a == url)) && fetched.len() >= 4,
        "the kiosk fetched only its queue, its run and the questionnaire: {fetched:?}"
    );
    assert!(
        !browser.text("main").await.contains("third order"),
        "no condition name on the kiosk"
    );

    // The result: the median of item 1 is the one rating, and the queue is done.
    browser.go(&format!("{page}#/campaign/1/results")).await;
    let results = browser.wait_text("#results", "A third order").await;
    let first = results
        .lines()
        .find(|l| l.starts_with("A third order 1 "))
        .expect("item 1's row");
    assert_eq!(first, "A third order 1 1 3 0", "{results}");
    // A plot per rated item, each with its axis and a labelled tick per scale value; PI1 and
    // PI2 of the flown run.
    assert_eq!(browser.count(".item-plot").await, 5, "a plot per item");
    assert_eq!(browser.count(".item-plot .axis").await, 5);
    assert!(browser.count(".item-plot .tick").await >= 5 * 5);
    assert_eq!(browser.count(".item-plot .median").await, 5);
    let pi1 = browser.text("#measures .pi1").await;
    assert!(pi1.parse::<f64>().is_ok(), "PI1 of the flown run: {pi1:?}");
    let png = browser.screenshot("web-results.png").await;
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 10_000,
        "a screenshot of the results"
    );
    // The campaign's runs: who flew what, with the session it was flown in.
    browser.go(&format!("{page}#/campaign/1")).await;
    let runs = browser.wait_text("#runs", "rated").await;
    assert!(runs.contains("P1") && runs.contains("landing"), "{runs}");
    assert_eq!(browser.count("#runs a.live-link").await, 1);
    let progress = browser.text("#progress").await;
    assert!(progress.contains("P1 1 1 0 of 1"), "{progress}");
    browser.go(&format!("{page}#/campaign/1/pilot/1")).await;
    browser
        .wait_text("#queue-done", "has no run left to fly")
        .await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_running_session_is_watched_live_in_the_page() {
    if !browser_installed() {
        return;
    }
    let server = TestServer::builder("web-live").http().start().await;
    let page = format!("http://{}/", server.http.expect("REST"));
    let mut client = server.connection("grpc").await;
    let opened = client
        .open(common::open_request("moog-mb-e", "stewart-utias"))
        .await
        .expect("opens");
    let id = opened.session_id.clone();
    // The browser first (it can take seconds to start on a loaded machine), the session
    // listed in its page before it streams, so the stream is still running when it is watched.
    let browser = Driver::start().await;
    browser.go(&format!("{page}#/sessions")).await;
    // 8 s of the take-off at its own pace (200 Hz): engaging for 2 s, then active.
    let states: Vec<_> = read_maneuver::read(&maneuver("b737_takeoff.csv"))
        .expect("reads")
        .into_iter()
        .take(1600)
        .collect();
    let streaming = tokio::spawn({
        let id = id.clone();
        async move {
            use motion_client::drive::{Pacing, drive};
            let driven = drive(&mut client, &id, &states, Pacing::Realtime, |_| {})
                .await
                .expect("drives");
            assert!(driven.end.is_ok(), "{:?}", driven.end);
            client.close(&id).await.expect("closes")
        }
    });
    browser
        .click(&format!("a.live-link[href='#/session/{id}/live']"))
        .await;
    browser.wait_text("#live-phase", "ACTIVE").await;
    // The page follows the session: its counters move, its plots and drawing are there.
    let samples = |text: String| text.parse::<u64>().expect("a count");
    let before = samples(browser.now("#live-samples", "textContent").await);
    tokio::time::sleep(Duration::from_millis(600)).await;
    let after = samples(browser.now("#live-samples", "textContent").await);
    assert!(after > before, "the counter moved: {before} → {after}");
    assert_eq!(browser.count("#live-plots svg").await, 6, "fx fy fz p q r");
    assert!(
        browser
            .now("#plot-fx polyline.felt", "points")
            .await
            .split(' ')
            .count()
            > 10,
        "the felt fx is drawn"
    );
    assert_eq!(
        browser.count("#platform line.leg").await,
        12,
        "six legs, two views"
    );
    assert_eq!(browser.count("#limit-use tr.limit").await, 7);
    let info = streaming.await.expect("streams");
    assert_eq!(info.sample_count, 1600);
    browser
        .wait_text("#live-ended", "ended: the client ended its stream")
        .await;
    assert_eq!(browser.text("#live-samples").await, "1600");
    server.stop().await;
}
