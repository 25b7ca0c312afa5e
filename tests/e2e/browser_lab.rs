//! Issue 31's whole study in headless Chromium, as a lab runs one: two
//! participants from their links, with the participant view the study sets
//! (the task and the last step, no other researcher's panel); one closes
//! the tab mid-episode and comes back, answers a scale, a free-text item,
//! an attention check (one option) and a multiple choice, and finishes; the
//! other withdraws mid-episode, from the play screen. The researcher follows both live on
//! the research page. The export holds each trial's conditions, the
//! answers with the attention check's verdict, the withdrawal, and the
//! disconnect and the resume.

use fantoccini::key::Key;
use serde_json::{Value, json};

use crate::browser_study::{
    answer, at_stage, export_csv, layout, leave, open_first_study, play, read_csv, start_episode,
};
use crate::browser_support::Browser;
use crate::support::with_platform;
use crate::web::http;

/// The study: a practice, a manual and a shared block, four kinds of
/// question after each block.
fn study() -> Value {
    json!({
        "name": "lab-1",
        "consent": "You will steer a crane. Take part?",
        "instructions": "Cut the trees and bring them to storage.",
        "practice": {"name": "practice", "mode": "shared", "agent": "planner", "layouts": [layout()]},
        "blocks": [
            {"name": "alone", "mode": "manual", "layouts": [layout()]},
            {"name": "together", "mode": "shared", "agent": "planner", "c1": 5, "c2": 15, "layouts": [layout()]}
        ],
        "questionnaire": [
            {"id": "workload", "text": "How demanding was it?", "min": 1, "max": 7},
            {"id": "why", "kind": "text", "text": "What made it so?"},
            {"id": "check", "kind": "choice", "text": "To show you read this, pick green.",
             "options": ["red", "green", "blue"], "expect": "green"},
            {"id": "used", "kind": "choices", "text": "What did you steer with?", "options": ["keys", "pad"]}
        ],
        "participant_panels": ["step"],
        "completion_code": "LAB-DONE"
    })
}

/// Creates the study through the research page's API with `count`
/// participants (none for 0); their codes.
async fn create_study(web: &str, count: u32) -> Vec<String> {
    let (status, body) = http(web, "POST", "/api/v1/studies", Some(study())).await;
    assert_eq!(status, 201, "{body}");
    if count == 0 {
        return Vec::new();
    }
    let path = "/api/v1/studies/lab-1/participants";
    let (status, made) = http(web, "POST", path, Some(json!({"count": count}))).await;
    assert_eq!(status, 201, "{made}");
    made["participants"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["code"].as_str().unwrap().to_owned())
        .collect()
}

/// Opens participant `code`'s link in a new tab, and waits for `stage`.
async fn open_link(
    b: &Browser,
    web: &str,
    code: &str,
    stage: &str,
) -> fantoccini::wd::WindowHandle {
    let tab = b.client.new_window(true).await.unwrap().handle;
    b.client.switch_to_window(tab.clone()).await.unwrap();
    b.client
        .goto(&format!("http://{web}/p/{code}"))
        .await
        .unwrap();
    at_stage(b, stage).await;
    tab
}

/// Answers the four questions of a block.
/// Consents and plays the practice (two keys), up to the first block.
async fn consent_and_practice(b: &Browser) {
    b.click("sy-agree").await;
    b.click("sy-consent-go").await;
    at_stage(b, "practice").await;
    start_episode(b, "playing").await;
    play(b, 0, &['w', 's']).await;
    at_stage(b, "block").await;
}

async fn answer_all(b: &Browser, workload: u32, why: &str, check: &str, used: &[&str]) {
    b.until("document.querySelector('textarea[name=\"q-why\"]')")
        .await;
    b.eval(&format!(
        "(document.querySelector('textarea[name=\"q-why\"]').value = {}, true)",
        json!(why)
    ))
    .await;
    for option in used {
        b.eval(&format!(
            "(document.querySelector('input[name=\"q-used\"][value=\"{option}\"]').click(), true)"
        ))
        .await;
    }
    b.eval(&format!(
        "(document.querySelector('input[name=\"q-check\"][value=\"{check}\"]').click(), true)"
    ))
    .await;
    answer(b, &[("workload", workload)]).await;
}

#[test]
fn a_lab_runs_a_whole_study_with_a_withdrawal_and_follows_it_live() {
    with_platform(|p| async move {
        let web = p.web.clone();
        let codes = create_study(&web, 2).await;
        let (ada, bo) = (codes[0].clone(), codes[1].clone());

        // The researcher opens the study's live view.
        let b = Browser::start().await;
        b.open(&web, "research").await;
        open_first_study(&b, 2).await;
        let research = b.client.window().await.unwrap();
        let row = |code: &str| {
            format!("document.querySelector('#participant-table tr[data-code=\"{code}\"]')")
        };

        // Ada: consent, the practice, then the manual block, where she
        // closes the tab after one key and comes back.
        open_link(&b, &web, &ada, "consent").await;
        b.click("sy-agree").await;
        b.click("sy-consent-go").await;
        at_stage(&b, "practice").await;
        start_episode(&b, "playing").await;
        // The study's participant view: the last step, no other panel of a
        // researcher's.
        let shown = b
            .eval("['panel-step', 'st-trial', 'panel-crane', 'panel-z1', 'panel-log', 'ls-reward'].filter(id => { const e = document.getElementById(id); return getComputedStyle(e.closest('[data-view]') || e).display !== 'none'; })")
            .await;
        assert_eq!(shown, json!(["panel-step"]));
        play(&b, 0, &['w', 's']).await;
        at_stage(&b, "block").await;
        let alone = start_episode(&b, "playing").await;
        b.until("tandem.Play.waiting === 0").await;
        b.press(Key::Up).await;
        b.until("tandem.Play.waiting === 1").await;
        leave(&b).await;
        b.client.switch_to_window(research.clone()).await.unwrap();
        b.until(&format!(
            "{}.cells[8].classList.contains('away')",
            row(&ada)
        ))
        .await;
        let tab = open_link(&b, &web, &ada, "block").await;
        assert_eq!(b.text("sy-start").await, "Resume");
        assert_eq!(start_episode(&b, "playing").await, alone, "the same trial");
        // The live view sees her back (the trial waits for her key).
        b.client.switch_to_window(research.clone()).await.unwrap();
        b.until(&format!(
            "{}.cells[8].classList.contains('playing')",
            row(&ada)
        ))
        .await;
        b.client.switch_to_window(tab).await.unwrap();
        play(&b, 1, &[Key::Down.into()]).await;
        at_stage(&b, "questionnaire").await;
        answer_all(&b, 5, "the pad was handy", "green", &["pad"]).await;
        at_stage(&b, "block").await;
        start_episode(&b, "playing").await;
        play(&b, 0, &['w', 's']).await;
        at_stage(&b, "questionnaire").await;
        answer_all(&b, 2, "", "red", &["keys", "pad"]).await;
        at_stage(&b, "finished").await;
        assert_eq!(b.text("sy-code").await, "LAB-DONE");
        b.screenshot("lab-finished").await;

        // Bo: consent, the practice, then withdraws; he is asked first.
        b.client
            .goto(&format!("http://{web}/p/{bo}"))
            .await
            .unwrap();
        at_stage(&b, "consent").await;
        consent_and_practice(&b).await;
        b.click("sy-withdraw").await;
        b.click("sy-withdraw-no").await;
        assert_eq!(
            b.eval("window.tandemStudy.stage").await,
            "block",
            "No keeps him in"
        );
        // He starts the block's episode and withdraws from the play
        // screen, mid-episode: the episode's trial ends with it.
        let his = start_episode(&b, "playing").await;
        b.until("tandem.Play.waiting === 0").await;
        b.click("pl-withdraw").await;
        b.click("pl-withdraw-yes").await;
        at_stage(&b, "withdrawn").await;
        let (_, ended) = http(&web, "GET", &format!("/api/v1/trials/{his}"), None).await;
        assert_eq!(
            (ended["state"].as_str(), ended["outcome"].as_str()),
            (Some("ended"), Some("terminated")),
            "{ended}"
        );
        assert_eq!(
            b.eval("document.getElementById('sy-withdrawn').hidden")
                .await,
            false
        );
        assert_eq!(
            b.eval("document.getElementById('sy-start').offsetParent")
                .await,
            json!(null),
            "no episode is offered after a withdrawal"
        );
        // A move after it is refused.
        let (status, _) = http(
            &web,
            "POST",
            &format!("/api/v1/participants/{bo}/episode"),
            Some(json!({})),
        )
        .await;
        assert_eq!(status, 409);

        // The live view: Ada finished, Bo withdrawn, and what happened.
        b.client.switch_to_window(research).await.unwrap();
        b.until(&format!(
            "{}.cells[3].textContent === 'finished' && {}.cells[3].textContent === 'withdrawn'",
            row(&ada),
            row(&bo)
        ))
        .await;
        // The study's counts follow as well.
        b.until("document.querySelector('#study-table tr[data-study=\"lab-1\"]').cells[4].textContent === '1'")
            .await;
        let log = b.text("study-live-log").await;
        assert!(
            log.contains("left their trial") && log.contains("came back"),
            "{log}"
        );
        b.screenshot("lab-live").await;
        b.close().await;

        // The export.
        let dir = tempfile::TempDir::new().unwrap();
        let out = dir.path().join("export");
        export_csv(&p.addr, "lab-1", &out).await;
        let people = read_csv(&out.join("participants.csv"));
        let withdrawn: Vec<(&str, bool)> = people
            .iter()
            .map(|p| (p["participant"].as_str(), !p["withdrawn_us"].is_empty()))
            .collect();
        assert_eq!(withdrawn, [(ada.as_str(), false), (bo.as_str(), true)]);
        let events: Vec<(String, String, String)> = read_csv(&out.join("events.csv"))
            .into_iter()
            .map(|e| {
                (
                    e["participant"].clone(),
                    e["event"].clone(),
                    e["trial_id"].clone(),
                )
            })
            .collect();
        let of_alone: Vec<&str> = events
            .iter()
            .filter(|(_, _, t)| *t == alone)
            .map(|(_, e, _)| e.as_str())
            .collect();
        assert_eq!(of_alone, ["trial_started", "disconnected", "resumed"]);
        let bos: Vec<&str> = events
            .iter()
            .filter(|(c, _, _)| *c == bo)
            .map(|(_, e, _)| e.as_str())
            .collect();
        assert_eq!(bos.last(), Some(&"withdrew"), "{bos:?}");
        let answers: Vec<[String; 5]> = read_csv(&out.join("answers.csv"))
            .into_iter()
            .map(|a| {
                ["block_name", "item", "value", "text", "attention_passed"].map(|k| a[k].clone())
            })
            .collect();
        let mut answers = answers;
        answers.sort();
        let expected = [
            ["alone", "check", "", "green", "true"],
            ["alone", "used", "", r#"["pad"]"#, ""],
            ["alone", "why", "", "the pad was handy", ""],
            ["alone", "workload", "5", "", ""],
            ["together", "check", "", "red", "false"],
            ["together", "used", "", r#"["keys","pad"]"#, ""],
            ["together", "why", "", "", ""],
            ["together", "workload", "2", "", ""],
        ]
        .map(|r| r.map(str::to_owned));
        assert_eq!(answers, expected.to_vec());
        // Each trial with the conditions it ran under.
        let trials = read_csv(&out.join("trials.csv"));
        let together = trials
            .iter()
            .find(|t| t["block_name"] == "together")
            .unwrap();
        assert_eq!(
            (together["c1"].as_str(), together["c2"].as_str()),
            ("5.0", "15.0")
        );
        let alone_row = trials.iter().find(|t| t["trial_id"] == alone).unwrap();
        assert_eq!(
            (alone_row["c1"].as_str(), alone_row["follow_rate"].as_str()),
            ("", "")
        );
    });
}

/// A researcher previews the study from the research page: a participant's
/// page in a new tab, saying it is a preview, that plays the practice and
/// asks the questions as a participant's would, and leaves no participant
/// in the study's listing or export.
#[test]
fn a_preview_plays_the_study_and_records_no_participant() {
    with_platform(|p| async move {
        let web = p.web.clone();
        create_study(&web, 0).await;
        let b = Browser::start().await;
        b.open(&web, "research").await;
        open_first_study(&b, 0).await;
        let before = b.client.windows().await.unwrap();
        b.click("study-preview").await;
        let mut opened = None;
        for _ in 0..100 {
            let now = b.client.windows().await.unwrap();
            opened = now.into_iter().find(|w| !before.contains(w));
            if opened.is_some() {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(100)).await;
        }
        b.client
            .switch_to_window(opened.expect("the preview opens a tab"))
            .await
            .unwrap();
        at_stage(&b, "consent").await;
        assert_eq!(
            b.eval("document.getElementById('sy-preview').hidden").await,
            false
        );
        consent_and_practice(&b).await;
        start_episode(&b, "playing").await;
        play(&b, 0, &[Key::Up.into(), Key::Down.into()]).await;
        at_stage(&b, "questionnaire").await;
        answer_all(&b, 3, "a try", "green", &[]).await;
        at_stage(&b, "block").await;
        b.close().await;

        let (_, listed) = http(&web, "GET", "/api/v1/studies/lab-1/participants", None).await;
        assert_eq!(listed["participants"], json!([]), "{listed}");
        let dir = tempfile::TempDir::new().unwrap();
        let out = dir.path().join("export");
        export_csv(&p.addr, "lab-1", &out).await;
        assert!(read_csv(&out.join("participants.csv")).is_empty());
        assert!(read_csv(&out.join("trials.csv")).is_empty());
        assert!(read_csv(&out.join("answers.csv")).is_empty());
    });
}
