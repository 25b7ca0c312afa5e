//! The operator UI in a real headless Chromium, driven over WebDriver: the
//! lobby, a manual trial played with the arrow keys (the end effector
//! moves, the crane animates between key points, the steps reach the
//! datastore, a reload rejoins), a shared trial
//! showing the agent's action, and a watched autonomous trial. Each run
//! keeps screenshots and the keypress-to-frame latencies measured in the
//! page under `$CARGO_TARGET_TMPDIR/web/`.

use fantoccini::Locator;
use fantoccini::key::Key;

use crate::browser_support::{Browser, artefacts, latency_report, play_presses, stop_trial};
use crate::support::with_platform;
use crate::web::wait_for_samples;

/// Starts a trial from the lobby with the mode button `button`, and waits
/// until the page plays (or watches) it; the trial's id.
async fn start_from_lobby(b: &Browser, web: &str, button: &str, state: &str) -> String {
    b.open(web, "lobby").await;
    b.click(button).await;
    b.until(&format!(
        "document.getElementById('st-conn').textContent === '{state}'"
    ))
    .await;
    b.eval("document.getElementById('st-trial').dataset.trialId")
        .await
        .as_str()
        .unwrap()
        .to_owned()
}

#[test]
fn operators_play_share_and_watch_in_a_real_browser() {
    with_platform(|p| async move {
        let web = p.web.clone();
        let channel = p.channel.clone();
        let b = Browser::start().await;

        // The lobby: a name, then a manual trial.
        b.client.goto(&format!("http://{web}/")).await.unwrap();
        b.until("document.title.startsWith('Tandem')").await;
        let name = b.client.find(Locator::Id("operator")).await.unwrap();
        name.send_keys("Ada").await.unwrap();
        b.screenshot("lobby").await;
        let id = start_from_lobby(&b, &web, "start-manual", "playing").await;
        assert_eq!(
            b.eval("document.getElementById('grid').dataset.ee").await,
            "0,0"
        );
        assert_eq!(b.text("st-mode").await, "manual");
        b.screenshot("lobby-manual-start").await;

        // ← moves the end effector from the storage cell to sector 1.
        b.until("tandem.Play.waiting === 0").await;
        b.press(Key::Left).await;
        b.until("document.getElementById('grid').dataset.ee === '1,0'")
            .await;
        assert!(
            b.text("ls-exec").await.contains("left"),
            "{}",
            b.text("ls-exec").await
        );
        assert!(b.text("ls-human").await.contains("left"));
        // The crane moved there: the page drew it at poses between the two
        // key points (slew 0 and 2π/8), in order, and came to rest at the
        // second; the option's time is shown.
        b.until("window.tandemArmLog.length > 0 && tandem.Play.motion === null")
            .await;
        let log: Vec<f64> = serde_json::from_value(b.eval("window.tandemArmLog").await).unwrap();
        let end = std::f64::consts::PI / 4.0;
        let between = log.iter().filter(|&&a| a > 0.01 && a < end - 0.01).count();
        assert!(between >= 3, "intermediate arm frames: {log:?}");
        assert!(log.windows(2).all(|w| w[1] >= w[0] - 1e-12), "{log:?}");
        assert!((log.last().unwrap() - end).abs() < 1e-9, "{log:?}");
        assert!(
            b.text("op-last").await.starts_with("O1 "),
            "{}",
            b.text("op-last").await
        );
        b.screenshot("crane").await;
        let recorded = wait_for_samples(&channel, &id, 1).await;
        assert_eq!(
            recorded[0].executed_action,
            tandem_proto::v1::Action::Left as i32
        );
        b.screenshot("manual").await;

        // A reload rejoins the same trial at the step it waits for.
        b.client.refresh().await.unwrap();
        b.until(
        "document.getElementById('st-conn').textContent === 'playing' && tandem.Play.waiting === 1",
    )
    .await;
        assert_eq!(
            b.eval("document.getElementById('grid').dataset.ee").await,
            "1,0"
        );
        assert_eq!(
            b.eval("document.getElementById('st-trial').dataset.trialId")
                .await,
            id.as_str()
        );

        // Keypress to frame, measured in the page.
        let latencies = play_presses(&b, 30).await;
        let report = latency_report(&b, &latencies).await;
        println!("keypress to frame: {report}");
        std::fs::write(artefacts().join("latency.json"), report.to_string()).unwrap();
        assert_eq!(latencies.len(), 30, "every press drew its step");
        assert!(latencies.iter().all(|&ms| ms > 0.0));
        // The event log numbers each step once, in its text ("12: left → …"):
        // the list adds no numbers of its own (it once showed "12. 12: …").
        assert_eq!(
            b.eval("getComputedStyle(document.querySelector('#log li')).listStyleType")
                .await,
            "none"
        );
        let line = b
            .eval("document.querySelector('#log li').textContent")
            .await;
        assert!(
            line.as_str()
                .unwrap()
                .starts_with(|c: char| c.is_ascii_digit()),
            "{line}"
        );

        // Leaving a trial being played asks first (browser_play.rs): stop it.
        stop_trial(&b).await;

        // A shared trial shows the agent's action, before and after a step.
        let shared = start_from_lobby(&b, &web, "start-shared", "playing").await;
        assert_ne!(shared, id);
        let agent_now = b.until("document.getElementById('agent-now').textContent !== '—' && document.getElementById('agent-now').textContent").await;
        assert!(agent_now.as_str().unwrap().contains(' '), "{agent_now}");
        b.until("tandem.Play.waiting === 0").await;
        b.press(Key::Up).await;
        let agent = b.until("document.getElementById('ls-agent').textContent !== '—' && document.getElementById('ls-agent').textContent").await;
        assert!(
            ["left", "right", "front", "back"]
                .iter()
                .any(|a| agent.as_str().unwrap().contains(a)),
            "{agent}"
        );
        assert!(b.text("ls-human").await.contains("front"));
        // A slider tabbed to takes the arrow keys, and says its value (issue
        // 31: it once stepped the crane instead); Apply hands them back to
        // the grid, where they steer the arm again.
        let focused = b
            .eval("(() => { document.getElementById('as-c2').focus(); return document.activeElement.id; })()")
            .await;
        assert_eq!(focused, "as-c2");
        let c2 = b.eval("document.getElementById('as-c2').value").await;
        b.until("tandem.Play.waiting === 1").await;
        b.press(Key::Left).await;
        let moved = b
            .until(&format!(
                "document.getElementById('as-c2').value !== {c2} && document.getElementById('as-c2-v').textContent"
            ))
            .await;
        assert_eq!(
            moved.as_str().unwrap().parse::<f64>().unwrap(),
            c2.as_str().unwrap().parse::<f64>().unwrap() - 0.5
        );
        assert_eq!(
            b.eval("tandem.Play.waiting").await,
            1,
            "the arrow stepped the arm"
        );
        b.click("as-apply").await;
        assert_eq!(b.eval("document.activeElement.id").await, "grid");
        b.press(Key::Left).await;
        b.until("document.getElementById('ls-human').textContent.includes('left')")
            .await;
        b.screenshot("shared").await;
        stop_trial(&b).await;

        // Watching the agent alone: the steps replay to the summary.
        start_from_lobby(&b, &web, "start-autonomous", "watching").await;
        b.eval("(document.getElementById('rp-speed').value = '40')")
            .await;
        b.until("!document.getElementById('summary').hidden").await;
        assert!(!b.text("sum-steps").await.is_empty());
        b.screenshot("watch").await;

        // The research page lists the trials just played.
        b.open(&web, "research").await;
        b.until("[...document.querySelectorAll('#research-trials tbody tr')].length >= 3")
            .await;
        // A short Stage I job started here draws its curves live.
        b.eval("(document.getElementById('job-config').value = '{\"steps\": 6144, \"seed\": 3}')")
            .await;
        b.click("job-form-start").await;
        b.until("Number(document.getElementById('curve-spr').dataset.points) >= 2")
            .await;
        b.until("[...document.querySelectorAll('#job-table tbody tr')].some(r => r.textContent.includes('succeeded'))").await;
        // Its row shows its result: the evaluation its gate compared.
        let result = b.until("[...document.querySelectorAll('#job-table tbody tr')].filter(r => r.textContent.includes('succeeded')).map(r => r.querySelector('td.result').textContent).find(t => t !== '—')").await;
        assert!(result.as_str().unwrap().contains(' '), "{result}");
        // A short Stage III job with checkpoints also draws how its policy
        // plays on held-out layouts.
        b.eval("(() => { const s = document.getElementById('job-stage'); s.value = 'shared'; s.dispatchEvent(new Event('change')); })()")
            .await;
        b.eval("(document.getElementById('job-config').value = '{\"steps\": 4096, \"seed\": 3, \"checkpoints\": {\"every_steps\": 2048, \"layouts\": 3}}')")
            .await;
        b.click("job-form-start").await;
        b.until("!document.getElementById('curve-greedy-figure').hidden && Number(document.getElementById('curve-greedy').dataset.points) >= 2")
            .await;
        b.screenshot("research").await;
        b.close().await;
    });
}

/// A participant link in Chromium, against `tandem up --tokens`: the page
/// logs in with the token in the link's fragment, drops it from the address
/// bar, plays under the participant's name only (the name is locked, the
/// research page hidden), and starts that operator's manual trial; a page
/// without a login shows the login form.
#[test]
fn a_participant_link_logs_in_and_plays_under_its_name() {
    crate::support::e2e(async move {
        let data = tempfile::TempDir::new().unwrap();
        let tokens = data.path().join("tokens.json");
        let p17 =
            tandem_serving::auth::add_token(&tokens, "p17", tandem_serving::auth::Role::Operator)
                .unwrap();
        let mut config = tandem::AppConfig::local(&data.path().join("platform"));
        config.guard.tokens = Some(tokens);
        let up = crate::support::InProcess::start(&config).await;
        let web = up.web().to_owned();
        let b = Browser::start().await;

        b.client.goto(&format!("http://{web}/")).await.unwrap();
        b.until("!document.getElementById('view-login').hidden")
            .await;
        b.log_in(&web, &p17).await;
        assert_eq!(b.eval("location.hash").await, "#/lobby");
        assert_eq!(
            b.eval("document.getElementById('operator').value").await,
            "p17"
        );
        assert_eq!(
            b.eval("document.getElementById('operator').disabled").await,
            true
        );
        assert_eq!(
            b.eval("document.getElementById('nav-research').hidden")
                .await,
            true
        );
        b.click("start-manual").await;
        b.until("document.getElementById('st-conn').textContent === 'playing'")
            .await;
        b.screenshot("participant-link").await;
        b.close().await;
        up.stop().await;
    });
}
