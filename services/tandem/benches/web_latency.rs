//! Keypress to the next frame drawn, measured in the browser: `tandem up`'s
//! services (this build, in this process) on loopback, the operator UI in headless
//! Chromium, 200 lockstep arrow-key presses in manual trials. Prints one JSON
//! object (p50, p95, max, where the time went) and keeps it with the last
//! screenshot under `$CARGO_TARGET_TMPDIR/web/`.
//!
//! `cargo bench -p tandem --bench web_latency` (needs Debian's chromium and
//! chromium-driver, which `./dev test` installs).

// The e2e tests' helpers: this benchmark uses a part of them.
#[allow(dead_code)]
#[path = "../../../tests/e2e/browser_support.rs"]
mod browser_support;
#[allow(dead_code)]
#[path = "../../../tests/e2e/support.rs"]
mod support;

use browser_support::{Browser, artefacts, latency_report, play_presses};

const PRESSES: usize = 200;

/// The allocator `tandem up` runs with: the services run in this process.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// `tandem up`'s services on a runtime of their own, as in their own
/// process (sharing the benchmark's runtime doubled the network share);
/// the web UI's address.
fn serve(data: std::path::PathBuf) -> String {
    let (addr, web) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let runtime = tokio::runtime::Runtime::new().expect("a runtime for the services");
        runtime.block_on(async move {
            let app = tandem::App::start(&tandem::AppConfig::local(&data))
                .await
                .expect("the platform starts");
            addr.send(app.web.expect("the web UI listens").to_string())
                .expect("the benchmark waits for the address");
            std::future::pending::<()>().await;
        });
    });
    web.recv().expect("the platform starts")
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let data = tempfile::TempDir::new().expect("a temporary data directory");
    let web = serve(data.path().to_owned());
    let b = Browser::start().await;
    b.open(&web, "lobby").await;
    b.eval("(document.getElementById('operator').value = 'bench')")
        .await;
    b.click("start-manual").await;
    b.until("document.getElementById('st-conn').textContent === 'playing'")
        .await;
    let latencies = play_presses(&b, PRESSES).await;
    let report = latency_report(&b, &latencies).await;
    b.screenshot("bench").await;
    std::fs::write(artefacts().join("bench-latency.json"), report.to_string())
        .expect("the report is written");
    let mut summary = report.clone();
    if let Some(o) = summary.as_object_mut() {
        o.remove("samples_ms");
    }
    println!("{summary}");
    b.close().await;
}
