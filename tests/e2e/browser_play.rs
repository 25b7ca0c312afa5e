//! The play page's figures and controls in headless Chromium: what a manual
//! trial counts (grid steps against the episode's limit, ticks against the
//! trial's, the score) and its summary, stopping and leaving a trial from
//! the page, and a watched trial's replay (pause, step back, the scrub bar).

use fantoccini::key::Key;
use tandem_proto::v1;

use crate::browser_support::{Browser, stop_trial};
use crate::support::{eventually, get_trial, samples, with_platform};
use crate::web::wait_for_samples;

/// Starts a trial of `mode` from the lobby as operator `name`; its id once
/// the page plays (or watches) it.
pub async fn start(b: &Browser, web: &str, name: &str, button: &str, state: &str) -> String {
    b.open(web, "lobby").await;
    b.eval(&format!(
        "(document.getElementById('operator').value = '{name}')"
    ))
    .await;
    b.click(button).await;
    shown_trial(b, state).await
}

/// The id of the trial the play view shows once its connection says
/// `state` (`playing`, `watching`).
pub async fn shown_trial(b: &Browser, state: &str) -> String {
    b.until(&format!(
        "document.getElementById('st-conn').textContent === '{state}' && document.getElementById('st-trial').dataset.trialId"
    ))
    .await
    .as_str()
    .unwrap()
    .to_owned()
}

/// The alert the page opened, once it is open.
async fn alert_text(b: &Browser) -> String {
    eventually("an alert the page opened", || async {
        b.client.get_alert_text().await.ok()
    })
    .await
}

fn score(steps: &[v1::Step]) -> i64 {
    steps.iter().map(|s| i64::from(s.r1)).sum()
}

#[test]
fn a_manual_trial_counts_grid_steps_ticks_and_score_and_stops_from_the_page() {
    with_platform(|p| async move {
        let b = Browser::start().await;
        let id = start(&b, &p.web, "Bo", "start-manual", "playing").await;
        // One move, then a tick without a key: it moves nothing and counts.
        b.until("tandem.Play.waiting === 0").await;
        b.press(Key::Left).await;
        b.until("tandem.Play.waiting === 1").await;
        b.press(Key::Space).await;
        b.until("tandem.Play.waiting === 2").await;
        let steps = wait_for_samples(&p.channel, &id, 2).await;
        assert_eq!(steps[1].executed_action, v1::Action::Unspecified as i32);
        let config = tandem_env::GridConfig::default();
        // The page once showed "step 2 / 200" here: ticks against twice
        // the episode's limit, where the episode ends after its own.
        assert_eq!(b.text("st-step").await, "1");
        assert_eq!(b.text("st-max").await, config.max_steps.to_string());
        assert_eq!(b.text("st-tick").await, "2");
        assert_eq!(
            b.text("st-tick-max").await,
            tandem_env::manual_tick_limit(&config).to_string()
        );
        assert_eq!(b.text("st-score").await, score(&steps).to_string());
        b.screenshot("manual-counts").await;

        // Stop trial: the trial ends, terminated, and the summary says what
        // a manual trial has (no agent acted; the score beside the return).
        stop_trial(&b).await;
        let recorded = samples(&p.channel, &id, true).await;
        assert_eq!(recorded.len(), 2);
        let ended = get_trial(&p.channel, id.clone()).await;
        assert_eq!(ended.outcome(), v1::TrialOutcome::Terminated);
        let metrics = ended.metrics.unwrap();
        assert_eq!(metrics.score, score(&recorded));
        assert_eq!(b.text("sum-outcome").await, "terminated");
        assert!(
            b.text("sum-aa").await.contains("no agent"),
            "{}",
            b.text("sum-aa").await
        );
        assert_eq!(b.text("sum-score").await, metrics.score.to_string());
        assert_eq!(
            b.eval("document.getElementById('st-stop').hidden").await,
            true
        );
        b.screenshot("manual-summary").await;

        // "Another episode" starts one of the same kind (it once always
        // started a manual one).
        let shared = start(&b, &p.web, "Bo", "start-shared", "playing").await;
        stop_trial(&b).await;
        b.click("sum-again").await;
        let again = b
            .until(&format!(
                "document.getElementById('st-conn').textContent === 'playing' && document.getElementById('st-trial').dataset.trialId !== '{shared}' && document.getElementById('st-mode').textContent"
            ))
            .await;
        assert_eq!(again, "shared");
        b.close().await;
    });
}

#[test]
fn leaving_a_trial_from_the_page_asks_first_and_stops_it() {
    with_platform(|p| async move {
        let b = Browser::start().await;
        let id = start(&b, &p.web, "Cy", "start-manual", "playing").await;
        b.until("tandem.Play.waiting === 0").await;

        // Declined: the page stays on the trial, which still waits.
        b.click("nav-lobby").await;
        assert!(alert_text(&b).await.contains("Leave this trial"));
        b.client.dismiss_alert().await.unwrap();
        b.until(
            "!document.getElementById('view-play').hidden && location.hash.startsWith('#/play/')",
        )
        .await;
        assert_ne!(
            get_trial(&p.channel, id.clone()).await.state(),
            v1::TrialState::Ended
        );

        // Accepted: the lobby, and the trial ended (it had no human timeout
        // and once waited for ever).
        b.click("nav-lobby").await;
        alert_text(&b).await;
        b.client.accept_alert().await.unwrap();
        b.until("!document.getElementById('view-lobby').hidden")
            .await;
        samples(&p.channel, &id, true).await;
        let ended = get_trial(&p.channel, id.clone()).await;
        assert_eq!(ended.state(), v1::TrialState::Ended);
        assert_eq!(ended.outcome(), v1::TrialOutcome::Terminated);
        b.close().await;
    });
}

#[test]
fn a_watched_trial_pauses_steps_back_and_scrubs() {
    with_platform(|p| async move {
        let b = Browser::start().await;
        let id = start(&b, &p.web, "Di", "start-autonomous", "watching").await;
        b.until("tandem.Play.replay.shown >= 1").await;

        // Pause holds the replay: no step already timed slips through.
        b.click("rp-play").await;
        assert_eq!(
            b.eval("tandem.Play.replay.timer").await,
            serde_json::Value::Null
        );
        let shown = b.eval("tandem.Play.replay.shown").await;
        let speed: u64 = b
            .eval("Number(document.getElementById('rp-speed').value)")
            .await
            .as_u64()
            .unwrap();
        b.client
            .execute_async(
                "const done = arguments[arguments.length - 1]; setTimeout(done, arguments[0]);",
                vec![serde_json::json!(2 * speed)],
            )
            .await
            .unwrap();
        assert_eq!(b.eval("tandem.Play.replay.shown").await, shown);

        // To the end: the count says where the replay is, nothing queued.
        let recorded = samples(&p.channel, &id, true).await;
        let n = recorded.len();
        b.until("tandem.Play.replay.end !== null").await;
        scrub(&b, n - 1).await;
        b.click("rp-step").await;
        b.until("!document.getElementById('summary').hidden").await;
        assert_eq!(b.text("rp-pos").await, format!("step {n} / {n}"));

        // One step back (the summary closed): the world after the step
        // before the last.
        b.click("sum-close").await;
        b.click("rp-back").await;
        assert_eq!(
            b.eval("document.getElementById('summary').hidden").await,
            true
        );
        let before_last = recorded[n - 2].after.clone().unwrap();
        assert_eq!(
            b.eval("document.getElementById('grid').dataset.ee").await,
            format!("{},{}", before_last.sector, before_last.ring)
        );
        assert_eq!(
            b.eval("document.querySelectorAll('#log li').length").await,
            n - 1
        );

        // The scrub bar: back to the start, then to the middle.
        scrub(&b, 0).await;
        let first = recorded[0].state.clone().unwrap();
        assert_eq!(
            b.eval("document.getElementById('grid').dataset.ee").await,
            format!("{},{}", first.sector, first.ring)
        );
        assert_eq!(b.text("st-step").await, "0");
        assert_eq!(b.text("st-score").await, "0");
        let k = n / 2;
        scrub(&b, k).await;
        assert_eq!(b.text("st-step").await, k.to_string());
        assert_eq!(b.text("st-score").await, score(&recorded[..k]).to_string());
        assert_eq!(b.text("rp-pos").await, format!("step {k} / {n}"));
        b.screenshot("replay-scrubbed").await;
        b.close().await;
    });
}

/// Moves the replay's scrub bar to step `n`, as a drag would.
async fn scrub(b: &Browser, n: usize) {
    b.eval(&format!(
        "(() => {{ const s = document.getElementById('rp-scrub'); s.value = {n}; s.dispatchEvent(new Event('input')); return true; }})()"
    ))
    .await;
}

/// The event log's lines.
async fn log_lines(b: &Browser) -> serde_json::Value {
    b.eval("[...document.querySelectorAll('#log li')].map(li => li.textContent)")
        .await
}

#[test]
fn a_reload_restores_the_page_and_a_replaced_page_takes_the_trial_back() {
    with_platform(|p| async move {
        let b = Browser::start().await;
        // The lobby's options outlive a reload.
        b.open(&p.web, "lobby").await;
        b.eval("(() => { for (const [id, v] of [['opt-seed', '11'], ['opt-c1', '7.5']]) { const f = document.getElementById(id); f.value = v; f.dispatchEvent(new Event('change')); } return true; })()")
            .await;
        b.client.refresh().await.unwrap();
        b.until("!document.getElementById('view-lobby').hidden")
            .await;
        assert_eq!(
            b.eval("document.getElementById('opt-seed').value").await,
            "11"
        );
        assert_eq!(
            b.eval("document.getElementById('opt-c1').value").await,
            "7.5"
        );

        // A reload mid-trial restores the event log and "Last step".
        let id = start(&b, &p.web, "Ed", "start-manual", "playing").await;
        for (n, key) in [Key::Left, Key::Right].into_iter().enumerate() {
            b.until(&format!("tandem.Play.waiting === {n}")).await;
            b.press(key).await;
        }
        b.until("tandem.Play.waiting === 2 && document.querySelectorAll('#log li').length === 2")
            .await;
        let (lines, last) = (log_lines(&b).await, b.text("ls-exec").await);
        b.client.refresh().await.unwrap();
        b.until("document.getElementById('st-conn').textContent === 'playing' && tandem.Play.waiting === 2 && document.querySelectorAll('#log li').length === 2")
            .await;
        assert_eq!(log_lines(&b).await, lines);
        assert_eq!(b.text("ls-exec").await, last);
        assert_eq!(b.text("st-step").await, "2");

        // Opened in a second tab, the trial plays there; the first tab
        // watches it, and "Play here" takes it back.
        let first = b.client.window().await.unwrap();
        let second = b.client.new_window(true).await.unwrap().handle;
        b.client.switch_to_window(second.clone()).await.unwrap();
        b.client
            .goto(&format!("http://{}/#/play/{id}", p.web))
            .await
            .unwrap();
        b.until("document.getElementById('st-conn').textContent === 'playing'")
            .await;
        b.client.switch_to_window(first).await.unwrap();
        b.until("document.getElementById('st-conn').textContent === 'watching' && !document.getElementById('st-take').hidden")
            .await;
        // It says so above the grid, for as long as it holds, not in a
        // toast over the replay's controls.
        assert!(b.text("st-note").await.contains("Play here"));
        assert_eq!(
            b.eval("document.getElementById('toast').classList.contains('show')")
                .await,
            false
        );
        // Its arrow keys step through the replay, and the note says how to
        // play here instead.
        b.until("tandem.Play.replay.shown === 2").await;
        b.press(Key::Left).await;
        b.until("tandem.Play.replay.shown === 1 && tandem.Play.replay.paused")
            .await;
        b.press(Key::Right).await;
        b.until("tandem.Play.replay.shown === 2").await;
        b.screenshot("replaced").await;
        b.click("st-take").await;
        b.until("document.getElementById('st-conn').textContent === 'playing' && tandem.Play.waiting === 2")
            .await;
        b.client.switch_to_window(second).await.unwrap();
        b.until("document.getElementById('st-conn').textContent === 'watching' && !document.getElementById('st-take').hidden")
            .await;
        b.close().await;
    });
}

/// Sizes the window so that its viewport is `w` × `h` (the window's own
/// frame takes some of its size).
pub async fn viewport(b: &Browser, w: i64, h: i64) {
    let (mut outer_w, mut outer_h) = (w, h);
    for _ in 0..5 {
        let size = |v: i64| u32::try_from(v).unwrap();
        b.client
            .set_window_size(size(outer_w), size(outer_h))
            .await
            .unwrap();
        let inner = b.eval("[window.innerWidth, window.innerHeight]").await;
        let (iw, ih) = (inner[0].as_i64().unwrap(), inner[1].as_i64().unwrap());
        if (iw, ih) == (w, h) {
            return;
        }
        outer_w += w - iw;
        outer_h += h - ih;
    }
    panic!("no {w}×{h} viewport");
}

/// Whether each of `ids` lies inside the viewport as the page opens (no
/// scrolling), and the page is no wider than the viewport; JSON with what
/// did not fit.
const FITS: &str = "((ids) => {
  const w = window.innerWidth, h = window.innerHeight, out = [];
  for (const id of ids) {
    const r = document.getElementById(id).getBoundingClientRect();
    if (r.width === 0 || r.left < 0 || r.top < 0 || r.right > w || r.bottom > h)
      out.push(`${id} ${Math.round(r.left)},${Math.round(r.top)}–${Math.round(r.right)},${Math.round(r.bottom)}`);
  }
  const wide = document.documentElement.scrollWidth;
  if (wide > w) {
    const over = [...document.querySelectorAll('body *')].filter((e) => e.getBoundingClientRect().right > w).map((e) => e.id || e.className || e.tagName);
    out.push(`page ${wide} px wide: ${over.slice(0, 6).join(' ')}`);
  }
  return { w, h, grid: Math.round(document.getElementById('grid').getBoundingClientRect().width), out };
})";

#[test]
fn the_play_view_fits_the_grid_and_its_controls_from_phone_to_desktop() {
    with_platform(|p| async move {
        let b = Browser::start().await;
        start(&b, &p.web, "Fay", "start-shared", "playing").await;
        b.until("tandem.Play.waiting === 0").await;
        // On a phone the grid and the pad; from 800×600 up "Last step" and
        // the agent's choice as well.
        let phone = "['grid', 'pad', 'st-step', 'st-stop']";
        let wider = "['grid', 'pad', 'panel-step', 'agent-now', 'st-step', 'st-stop']";
        for (w, h, ids) in [
            (360, 740, phone),
            (390, 844, phone),
            (800, 600, wider),
            (1280, 800, wider),
            (1920, 1080, wider),
        ] {
            viewport(&b, w, h).await;
            b.eval("(window.scrollTo(0, 0), true)").await;
            let fit = b.eval(&format!("{FITS}({ids})")).await;
            println!("{w}×{h}: {fit}");
            assert_eq!(fit["out"], serde_json::json!([]), "{w}×{h}: {fit}");
            // The grid takes the room there is, up to its drawn size (it
            // once stayed 468 px and ran off a phone's screen).
            let (vw, vh) = (fit["w"].as_i64().unwrap(), fit["h"].as_i64().unwrap());
            let room = 468.min(vw - 48).min(vh - 160);
            assert!(fit["grid"].as_i64().unwrap() >= room, "{w}×{h}: {fit}");
            b.screenshot(&format!("layout-{w}x{h}")).await;
        }
        b.close().await;
    });
}
