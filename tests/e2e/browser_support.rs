//! A headless Chromium (Debian's `chromium` and `chromium-driver`, which
//! `./dev test` installs) driven over WebDriver, for the browser tests and
//! the keypress-latency benchmark.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use fantoccini::actions::{InputSource, KeyAction, KeyActions};
use fantoccini::key::Key;
use fantoccini::{Client, ClientBuilder, Locator};
use hyper_util::client::legacy::connect::HttpConnector;
use serde_json::{Value, json};

/// Where a run's screenshots and figures go.
pub fn artefacts() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("web");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn program(var: &str, candidates: &[&str]) -> String {
    if let Ok(p) = std::env::var(var) {
        return p;
    }
    candidates
        .iter()
        .find(|c| std::path::Path::new(c).exists())
        .map(|c| (*c).to_owned())
        .unwrap_or_else(|| {
            panic!(
                "none of {candidates:?} exists (set {var}); `./dev test` installs Debian's chromium and chromium-driver"
            )
        })
}

/// Starts chromedriver on port 0 (it binds a free port itself and says
/// which) and returns it with its port. On two busy cores chromedriver has
/// been seen to exit at start without a word on stdout: such a start is
/// tried again, twice, and a third failure says what it wrote on stderr.
fn start_driver(driver_bin: &str) -> (Child, u16) {
    use std::io::{BufRead, BufReader, Read};
    let mut failures = Vec::new();
    for _ in 0..3 {
        let mut driver = Command::new(driver_bin)
            .arg("--port=0")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("chromedriver starts");
        let mut lines = BufReader::new(driver.stdout.take().expect("piped stdout")).lines();
        let port = lines.by_ref().map_while(Result::ok).find_map(|line| {
            line.split_once("started successfully on port ")
                .and_then(|(_, rest)| rest.trim_end_matches('.').parse::<u16>().ok())
        });
        let mut stderr = driver.stderr.take().expect("piped stderr");
        if let Some(port) = port {
            // Keep draining its output so it never blocks on a full pipe.
            std::thread::spawn(move || lines.for_each(drop));
            std::thread::spawn(move || std::io::copy(&mut stderr, &mut std::io::sink()));
            return (driver, port);
        }
        // Its stdout ended without the port: it has exited, or is about to.
        let status = driver.wait().expect("chromedriver is reaped");
        let mut said = String::new();
        let _ = stderr.read_to_string(&mut said);
        failures.push(format!("{status}: {}", said.trim()));
    }
    panic!("chromedriver never said its port: {failures:?}");
}

/// A chromedriver process and a headless Chromium session at 1280×800.
pub struct Browser {
    driver: Child,
    /// The WebDriver session.
    pub client: Client,
}

impl Browser {
    /// Starts chromedriver on a free port and opens a session.
    pub async fn start() -> Self {
        let driver_bin = program(
            "TANDEM_CHROMEDRIVER",
            &["/usr/bin/chromedriver", "/usr/lib/chromium/chromedriver"],
        );
        let chromium = program(
            "TANDEM_CHROMIUM",
            &["/usr/bin/chromium", "/usr/bin/chromium-browser"],
        );
        let (driver, port) = start_driver(&driver_bin);
        let caps: serde_json::Map<String, Value> = serde_json::from_value(json!({
            "goog:chromeOptions": {
                "binary": chromium,
                "args": [
                    "--headless=new", "--no-sandbox", "--disable-gpu",
                    "--disable-background-networking", "--disable-component-update",
                    "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
                    "--window-size=1280,800"
                ]
            }
        }))
        .unwrap();
        let mut last = None;
        for _ in 0..100 {
            match ClientBuilder::new(HttpConnector::new())
                .capabilities(caps.clone())
                .connect(&format!("http://127.0.0.1:{port}"))
                .await
            {
                Ok(client) => return Self { driver, client },
                Err(e) => last = Some(e),
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        panic!("no WebDriver session: {last:?}");
    }

    /// Evaluates a JavaScript expression in the page.
    pub async fn eval(&self, expression: &str) -> Value {
        self.client
            .execute(&format!("return ({expression});"), vec![])
            .await
            .unwrap_or_else(|e| panic!("{expression}: {e}"))
    }

    /// Waits until `expression` is truthy (30 s at most: what a page does
    /// in well under a second can take seconds on two busy cores).
    pub async fn until(&self, expression: &str) -> Value {
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        while std::time::Instant::now() < deadline {
            let v = self.eval(expression).await;
            if !(v.is_null() || v == false || v == "" || v == 0) {
                return v;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        self.screenshot("timeout").await;
        // What the page showed, for a failure read from a CI log alone.
        let seen = self
            .eval(
                "JSON.stringify({ url: location.href, conn: (document.getElementById('st-conn') || {}).textContent, \
                 play: window.tandem && tandem.Play ? { id: tandem.Play.id, role: tandem.Play.role, waiting: tandem.Play.waiting, watchOnly: tandem.Play.watchOnly } : null, \
                 log: [...document.querySelectorAll('#log li')].map((l) => l.textContent).slice(-6), \
                 toast: (document.getElementById('toast') || {}).textContent })",
            )
            .await;
        panic!("never true: {expression}\nthe page: {seen}");
    }

    /// Opens the web UI at `web` on its `view` (`lobby`, `research`, …)
    /// and waits until the view shows.
    pub async fn open(&self, web: &str, view: &str) {
        self.client
            .goto(&format!("http://{web}/#/{view}"))
            .await
            .unwrap_or_else(|e| panic!("the {view} page loads: {e}"));
        self.until(&format!("!document.getElementById('view-{view}').hidden"))
            .await;
    }

    /// Follows the login link of `token` at `web` and waits for the lobby
    /// it lands on.
    pub async fn log_in(&self, web: &str, token: &str) {
        self.client
            .goto(&format!("http://{web}/#/login/{token}"))
            .await
            .unwrap_or_else(|e| panic!("the login link loads: {e}"));
        self.until("!document.getElementById('view-lobby').hidden")
            .await;
    }

    async fn element(&self, id: &str) -> fantoccini::elements::Element {
        self.client.find(Locator::Id(id)).await.unwrap()
    }

    /// An element's text.
    pub async fn text(&self, id: &str) -> String {
        self.element(id).await.text().await.unwrap()
    }

    /// Clicks the element with `id`.
    pub async fn click(&self, id: &str) {
        self.element(id).await.click().await.unwrap();
    }

    /// Waits for the page's `event` unless `ready` (a JavaScript
    /// expression) already holds; no polling.
    pub async fn wait_event(&self, event: &str, ready: &str) {
        let script = "const [ready, name, done] = [arguments[0], arguments[1], arguments[arguments.length - 1]];\n\
             const check = () => Function('return (' + ready + ')')();\n\
             if (check()) { done(true); return; }\n\
             const on = () => { if (check()) { window.removeEventListener(name, on); done(true); } };\n\
             window.addEventListener(name, on);";
        if let Err(e) = self
            .client
            .execute_async(script, vec![json!(ready), json!(event)])
            .await
        {
            self.screenshot("timeout").await;
            panic!("no {event} with {ready}: {e}");
        }
    }

    /// Presses and releases a key (a [`Key`] or a character).
    pub async fn press(&self, key: impl Into<char>) {
        let value = key.into();
        let actions = KeyActions::new("keyboard".to_owned())
            .then(KeyAction::Down { value })
            .then(KeyAction::Up { value });
        self.client.perform_actions(actions).await.unwrap();
    }

    /// Saves a screenshot as `NAME.png` among the artefacts.
    pub async fn screenshot(&self, name: &str) {
        if let Ok(png) = self.client.screenshot().await {
            let _ = std::fs::write(artefacts().join(format!("{name}.png")), png);
        }
    }

    /// Ends the session and the driver.
    pub async fn close(mut self) {
        let _ = self.client.clone().close().await;
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

/// Stops the trial the page plays with its button, says yes when the page
/// asks, and waits for the summary.
pub async fn stop_trial(b: &Browser) {
    if b.eval("!document.getElementById('summary').hidden").await == true {
        return;
    }
    b.click("st-stop").await;
    b.until("!document.getElementById('stop-ask').hidden").await;
    b.click("stop-yes").await;
    b.until("!document.getElementById('summary').hidden").await;
}

/// The `p` quantile of sorted samples (nearest rank).
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i]
}

/// Plays `presses` lockstep key presses (alternating → and ←, always legal
/// around the storage cell), starting another manual episode whenever one
/// ends; returns the page's keypress-to-frame latencies (ms). The page
/// announces its frames with events, so nothing polls it while a step is
/// on its way.
pub async fn play_presses(b: &Browser, presses: usize) -> Vec<f64> {
    b.eval("(window.tandemLatencies = [], window.tandemBreakdown = [])")
        .await;
    let mut key = Key::Right;
    for n in 0..presses {
        if b.eval("!document.getElementById('summary').hidden").await == true {
            b.click("sum-again").await;
        }
        b.wait_event(
            "tandem:observation",
            "document.getElementById('summary').hidden && tandem.Play.waiting !== null && tandem.Play.acted !== tandem.Play.waiting",
        )
        .await;
        b.press(key).await;
        key = if matches!(key, Key::Right) {
            Key::Left
        } else {
            Key::Right
        };
        b.wait_event(
            "tandem:step",
            &format!("window.tandemLatencies.length > {n}"),
        )
        .await;
    }
    let v = b.eval("window.tandemLatencies").await;
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// p50/p95 and the samples of keypress-to-frame latencies, as JSON, with
/// the page's breakdown (key event to handler, handler to the step's
/// message, drawing).
pub async fn latency_report(b: &Browser, latencies: &[f64]) -> Value {
    let mut sorted = latencies.to_vec();
    sorted.sort_by(f64::total_cmp);
    let breakdown = b.eval("window.tandemBreakdown").await;
    let mean = |k: &str| {
        let items = breakdown.as_array().map(Vec::as_slice).unwrap_or_default();
        items.iter().filter_map(|i| i[k].as_f64()).sum::<f64>() / items.len().max(1) as f64
    };
    json!({
        "n": sorted.len(),
        "p50_ms": percentile(&sorted, 0.5),
        "p95_ms": percentile(&sorted, 0.95),
        "max_ms": sorted.last().copied().unwrap_or_default(),
        "mean_input_ms": mean("input"),
        "mean_network_ms": mean("network"),
        "mean_draw_ms": mean("draw"),
        "samples_ms": latencies,
    })
}
