//! A study in headless Chromium: a participant runs a whole study from
//! their link (consent, practice with its hints, a manual and a real-time
//! shared block, the questionnaire after each, the finish page, their own
//! replays), and the CLI's export holds every step the datastore recorded
//! and every answer given, and never the recruitment id in clear. The
//! helpers here drive the participant page (`browser_resume` too).

use std::collections::HashMap;

use fantoccini::key::Key;
use serde_json::{Value, json};
use tandem_proto::v1;
use tandem_proto::v1::studies_client::StudiesClient;
use tonic::transport::Channel;

use crate::browser_play::shown_trial;
use crate::browser_support::Browser;
use crate::support::{cli, get_trial, samples, with_platform};

/// Two trees at (sector 0, ring 1): front cuts them, back stores them, and
/// the episode is won in two steps.
pub fn layout() -> Vec<u32> {
    let mut trees = vec![0; 24];
    trees[1] = 2;
    trees
}

pub fn definition(name: &str, blocks: Value) -> Value {
    json!({
        "name": name,
        "consent": "You will steer a crane. Take part?",
        "instructions": "Cut the trees and bring them to storage.",
        "practice": {"name": "practice", "mode": "shared", "agent": "planner", "layouts": [layout()]},
        "blocks": blocks,
        "questionnaire": [
            {"id": "workload", "text": "How demanding was it?", "min": 1, "max": 7,
             "min_label": "very low", "max_label": "very high"},
            {"id": "trust", "text": "How much did you trust the machine?", "min": 1, "max": 5}
        ],
        "completion_code": "WOOD-DONE"
    })
}

pub async fn participant(channel: &Channel, code: &str) -> v1::Participant {
    StudiesClient::new(channel.clone())
        .get_participant(v1::GetParticipantRequest {
            code: code.to_owned(),
        })
        .await
        .expect("the participant is known")
        .into_inner()
}

/// Waits until the participant page shows `stage`.
pub async fn at_stage(b: &Browser, stage: &str) {
    b.until(&format!(
        "!document.getElementById('view-study').hidden && window.tandemStudy && tandemStudy.stage === '{stage}'"
    ))
    .await;
}

/// Clicks the study page's start (or resume) button; the trial's id once
/// the play view has it, joined as `state`.
pub async fn start_episode(b: &Browser, state: &str) -> String {
    b.click("sy-start").await;
    shown_trial(b, state).await
}

/// Presses `keys`, one per observed step from step `from`, then waits for
/// the summary and continues.
pub async fn play(b: &Browser, from: u32, keys: &[char]) {
    for (i, key) in keys.iter().enumerate() {
        b.until(&format!("tandem.Play.waiting === {}", from + i as u32))
            .await;
        b.press(*key).await;
    }
    finish_episode(b).await;
}

async fn finish_episode(b: &Browser) {
    b.until("!document.getElementById('summary').hidden").await;
    b.click("sum-next").await;
}

/// Picks each answer and sends the questionnaire.
pub async fn answer(b: &Browser, answers: &[(&str, u32)]) {
    for (item, value) in answers {
        b.eval(&format!(
            "document.querySelector('input[name=\"q-{item}\"][value=\"{value}\"]').click()"
        ))
        .await;
    }
    b.click("sy-answer").await;
}

/// Closes the page's tab (a fresh one takes its place): its WebSocket goes
/// with it, which navigating away need not do (the back-forward cache).
pub async fn leave(b: &Browser) {
    let fresh = b.client.new_window(true).await.unwrap().handle;
    b.client.close_window().await.unwrap();
    if b.client.get_alert_text().await.is_ok() {
        b.client.accept_alert().await.unwrap();
    }
    b.client.switch_to_window(fresh).await.unwrap();
}

/// Writes study `name`'s export as CSV into `out` with the CLI.
pub async fn export_csv(addr: &str, name: &str, out: &std::path::Path) {
    let export = cli(
        addr,
        &[
            "data",
            "export",
            "--study",
            name,
            "--format",
            "csv",
            "--out",
            out.to_str().unwrap(),
        ],
    )
    .await;
    assert!(
        export.status.success(),
        "{}",
        String::from_utf8_lossy(&export.stderr)
    );
}

/// Opens the research page's first study in the studies table (its
/// participants, followed live) and waits for `rows` participants.
pub async fn open_first_study(b: &Browser, rows: usize) {
    b.until("document.querySelector('#study-table tbody tr button')")
        .await;
    b.eval("(document.querySelector('#study-table tbody tr button').click(), true)")
        .await;
    b.until(&format!(
        "document.querySelectorAll('#participant-table tbody tr').length === {rows}"
    ))
    .await;
}

/// A CSV file's rows by column name.
pub fn read_csv(path: &std::path::Path) -> Vec<HashMap<String, String>> {
    let mut reader = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    reader.deserialize().map(Result::unwrap).collect()
}

/// Every step of `trials` the datastore holds, by (trial, step).
pub async fn recorded(channel: &Channel, trials: &[String]) -> HashMap<(String, u32), v1::Step> {
    let mut all = HashMap::new();
    for id in trials {
        for s in samples(channel, id, false).await {
            all.insert((id.clone(), s.step), s);
        }
    }
    all
}

#[test]
fn a_participant_runs_a_whole_study_and_the_export_has_every_step_and_answer() {
    with_platform(|p| async move {
        let blocks = json!([
            {"name": "alone", "mode": "manual", "layouts": [layout()]},
            {"name": "together", "mode": "shared", "agent": "planner", "tick_ms": 300, "layouts": [layout()]}
        ]);
        let dir = tempfile::TempDir::new().unwrap();
        let file = dir.path().join("study.json");
        let mut def = definition("wood-1", blocks);
        // The study shows its participants the event log besides the task.
        def["participant_panels"] = json!(["events"]);
        def["final_questionnaire"] =
            json!([{"id": "again", "text": "Would you drive it again?", "min": 1, "max": 2}]);
        std::fs::write(&file, def.to_string()).unwrap();
        let made = cli(&p.addr, &["study", "create", file.to_str().unwrap()]).await;
        assert!(
            made.status.success(),
            "{}",
            String::from_utf8_lossy(&made.stderr)
        );
        let base = format!("http://{}", p.web);
        let links = cli(
            &p.addr,
            &["study", "links", "wood-1", "--base-url", &base, "--json"],
        )
        .await;
        assert!(
            links.status.success(),
            "{}",
            String::from_utf8_lossy(&links.stderr)
        );
        let link: Value = serde_json::from_slice(&links.stdout).unwrap();
        let code = link["code"].as_str().unwrap().to_owned();

        let b = Browser::start().await;
        // The link as a recruitment platform sends it, with its own id.
        b.client
            .goto(&format!(
                "{}?PROLIFIC_PID=abc123",
                link["link"].as_str().unwrap()
            ))
            .await
            .unwrap();
        at_stage(&b, "consent").await;
        assert_eq!(
            b.eval("document.getElementById('sy-consent-go').disabled")
                .await,
            true
        );
        b.click("sy-agree").await;
        b.click("sy-consent-go").await;
        at_stage(&b, "practice").await;
        assert_eq!(
            b.eval("document.getElementById('sy-hints').hidden").await,
            false,
            "the practice shows its hints"
        );
        assert_eq!(
            b.eval("location.search").await,
            "",
            "the recruitment id leaves the address bar"
        );
        assert!(participant(&p.channel, &code).await.recruited);
        b.screenshot("study-participant").await;

        // The practice, steered with W and S, with its hints on the play
        // screen, and none of a researcher's panels there.
        let practice = start_episode(&b, "playing").await;
        assert_eq!(
            b.eval("document.getElementById('panel-hints').offsetParent !== null")
                .await,
            true,
            "the practice's hints are on the play screen"
        );
        let shown = b
            .eval("['panel-step', 'st-trial', 'panel-crane', 'panel-z1', 'panel-log', 'ls-reward', 'sum-return'].filter(id => { const e = document.getElementById(id); return getComputedStyle(e.closest('[data-view]') || e).display !== 'none'; })")
            .await;
        assert_eq!(
            shown,
            json!(["panel-log"]),
            "a researcher's panels on a participant's page, but the one the study shows"
        );
        let words = b
            .eval("document.getElementById('view-play').innerText")
            .await;
        for jargon in ["π_MA", "z1", "R1", "R2", &practice[..8]] {
            assert!(
                !words.as_str().unwrap().contains(jargon),
                "{jargon:?} on a participant's play screen"
            );
        }
        b.screenshot("participant-practice").await;
        play(&b, 0, &['w', 's']).await;
        let steps = samples(&p.channel, &practice, false).await;
        let human: Vec<i32> = steps.iter().map(|s| s.human_action).collect();
        assert_eq!(
            human,
            vec![v1::Action::Front as i32, v1::Action::Back as i32],
            "W and S are front and back"
        );

        // Block 1, manual, then its questionnaire.
        at_stage(&b, "block").await;
        assert!(b.text("sy-block-text").await.starts_with("alone"));
        assert_eq!(b.text("sy-title").await, "Part 1 of 2");
        let alone = start_episode(&b, "playing").await;
        assert_eq!(
            b.eval("document.getElementById('panel-hints').offsetParent")
                .await,
            json!(null),
            "hints are the practice's"
        );
        play(&b, 0, &[Key::Up.into(), Key::Down.into()]).await;
        at_stage(&b, "questionnaire").await;
        assert_eq!(b.text("sy-title").await, "Questions about part 1 of 2");
        answer(&b, &[("workload", 5), ("trust", 4)]).await;

        // Block 2, real time: 3-2-1 before it begins; no step meanwhile.
        at_stage(&b, "block").await;
        b.click("sy-start").await;
        b.until("!document.getElementById('countdown').hidden")
            .await;
        let counting = b.eval("tandem.Play.id").await.as_str().unwrap().to_owned();
        assert_eq!(b.text("countdown-n").await, "3");
        let waiting = get_trial(&p.channel, counting.clone()).await;
        assert_eq!(
            waiting.state(),
            v1::TrialState::WaitingForHuman,
            "nothing ticks during the countdown"
        );
        assert_eq!(waiting.steps, 0);
        finish_episode(&b).await;
        at_stage(&b, "questionnaire").await;
        answer(&b, &[("workload", 2), ("trust", 5)]).await;

        // The final questionnaire, once, after the last block's.
        b.until("document.getElementById('sy-q-title').textContent === 'Last questions'")
            .await;
        answer(&b, &[("again", 2)]).await;

        // The finish page, and the participant's own replays.
        at_stage(&b, "finished").await;
        assert_eq!(b.text("sy-code").await, "WOOD-DONE");
        b.click("sy-code-copy").await;
        b.until("document.getElementById('sy-code-copy').textContent !== 'Copy'")
            .await;
        assert_eq!(b.text("sy-code-copy").await, "Copied");
        b.until("document.querySelectorAll('#sy-trials tbody tr').length === 3")
            .await;
        b.eval("document.querySelector('#sy-trials tbody tr button').click()")
            .await;
        b.until("tandem.Play.role === 'watcher' && tandem.Play.replay.end !== null")
            .await;
        assert_eq!(b.eval("tandem.Play.replay.steps.length").await, 2);
        // The lobby lists the participant's trials, and never their code.
        b.client
            .goto(&format!("http://{}/#/lobby", p.web))
            .await
            .unwrap();
        b.until(&format!(
            "document.querySelector('#trial-table tr[data-trial-id=\"{practice}\"]')"
        ))
        .await;
        let lobby = b.eval("document.body.innerHTML").await;
        assert!(
            !lobby.as_str().unwrap().contains(&code),
            "a participant's code in the lobby"
        );
        b.close().await;

        let done = participant(&p.channel, &code).await;
        assert_eq!(done.stage(), v1::ParticipantStage::Finished);
        assert_eq!(
            done.trial_ids,
            vec![practice.clone(), alone.clone(), counting.clone()]
        );

        // The CLI's export: every recorded step, every answer.
        let out = dir.path().join("export");
        export_csv(&p.addr, "wood-1", &out).await;
        let stored = recorded(&p.channel, &done.trial_ids).await;
        assert_eq!(stored.len(), 6, "two steps in each of three trials");
        let rows = read_csv(&out.join("steps.csv"));
        assert_eq!(rows.len(), stored.len());
        for row in &rows {
            let key = (row["trial_id"].clone(), row["step"].parse().unwrap());
            let s = &stored[&key];
            assert_eq!(row["participant"], code);
            assert_eq!(
                row["human_action"],
                tandem_proto::action_index(s.human_action()).to_string(),
                "{key:?}"
            );
            assert_eq!(
                row["executed_action"],
                tandem_proto::action_index(s.executed_action()).to_string(),
                "{key:?}"
            );
            assert_eq!(row["r1"], s.r1.to_string(), "{key:?}");
        }
        let trials = read_csv(&out.join("trials.csv"));
        let outcomes: Vec<(&str, &str)> = trials
            .iter()
            .map(|t| (t["block_name"].as_str(), t["outcome"].as_str()))
            .collect();
        assert_eq!(
            outcomes,
            vec![
                ("practice", "goal"),
                ("alone", "goal"),
                ("together", "goal")
            ]
        );
        // Each with the conditions it ran under; the manual block has no
        // agent, so neither a follow rate nor c1 and c2.
        let conditions: Vec<[&str; 5]> = trials
            .iter()
            .map(|t| {
                ["follow_rate", "c1", "c2", "tick_ms", "human_timeout_ms"].map(|k| t[k].as_str())
            })
            .collect();
        assert_eq!(
            conditions,
            vec![
                ["1.0", "10.0", "10.0", "0", "0"],
                ["", "", "", "0", "0"],
                ["", "10.0", "10.0", "300", "2300"]
            ],
            "{trials:?}"
        );
        let answers: Vec<(String, String, String)> = read_csv(&out.join("answers.csv"))
            .into_iter()
            .map(|a| {
                (
                    a["block_name"].clone(),
                    a["item"].clone(),
                    a["value"].clone(),
                )
            })
            .collect();
        let given = [
            ("alone", "trust", "4"),
            ("alone", "workload", "5"),
            ("final", "again", "2"),
            ("together", "trust", "5"),
            ("together", "workload", "2"),
        ];
        let mut sorted = answers.clone();
        sorted.sort();
        assert_eq!(
            sorted,
            given
                .map(|(b, i, v)| (b.to_owned(), i.to_owned(), v.to_owned()))
                .to_vec()
        );
        let events: Vec<String> = read_csv(&out.join("events.csv"))
            .into_iter()
            .map(|e| e["event"].clone())
            .collect();
        assert_eq!(
            events,
            [
                "enrolled",
                "consented",
                "trial_started",
                "trial_started",
                "answered",
                "trial_started",
                "answered",
                "answered",
                "finished"
            ]
        );
        let people = read_csv(&out.join("participants.csv"));
        let hash = &people[0]["recruitment_id_sha256"];
        assert!(
            hash.len() == 64 && hash.chars().all(|c| c.is_ascii_hexdigit()),
            "{hash}"
        );
        for f in std::fs::read_dir(&out).unwrap() {
            let text = std::fs::read_to_string(f.unwrap().path()).unwrap();
            assert!(!text.contains("abc123"), "the recruitment id in clear");
        }
        assert!(out.join("README.md").exists() && out.join("study.json").exists());
    });
}
