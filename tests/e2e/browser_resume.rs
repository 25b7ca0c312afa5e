//! A study participant who closes the page resumes where they were: in the
//! same trial at its step, and at the questionnaire they had not sent; the
//! researcher made the study and the link on the research page, and its
//! export (the page's zip) holds every recorded step and every answer.

use std::collections::HashMap;
use std::io::Read;

use bytes::Bytes;
use fantoccini::key::Key;
use http_body_util::{BodyExt, Full};
use hyper_util::client::legacy::Client;
use hyper_util::rt::TokioExecutor;
use serde_json::{Value, json};
use tandem_proto::v1;

use crate::browser_study::{
    answer, at_stage, definition, layout, leave, participant, play, recorded, start_episode,
};
use crate::browser_support::Browser;
use crate::support::with_platform;

/// The body of `GET path`.
async fn download(web: &str, path: &str) -> (u16, Bytes) {
    let client = Client::builder(TokioExecutor::new()).build_http::<Full<Bytes>>();
    let req = http::Request::get(format!("http://{web}{path}"))
        .body(Full::new(Bytes::new()))
        .unwrap();
    let res = client.request(req).await.expect("the gateway answers");
    let status = res.status().as_u16();
    (status, res.into_body().collect().await.unwrap().to_bytes())
}

fn unzip(data: &[u8]) -> HashMap<String, String> {
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(data)).expect("a zip");
    let mut files = HashMap::new();
    for i in 0..zip.len() {
        let mut f = zip.by_index(i).unwrap();
        let mut text = String::new();
        f.read_to_string(&mut text).unwrap();
        files.insert(f.name().to_owned(), text);
    }
    files
}

#[test]
fn a_participant_who_closes_the_page_resumes_where_they_were() {
    with_platform(|p| async move {
        let b = Browser::start().await;
        // The researcher makes the study and a link on the research page.
        b.open(&p.web, "research").await;
        let blocks = json!([{"name": "alone", "mode": "manual", "layouts": [layout()]}]);
        let def = definition("wood-2", blocks).to_string();
        b.client
            .execute(
                "document.getElementById('study-def').value = arguments[0]",
                vec![json!(def)],
            )
            .await
            .unwrap();
        b.eval("document.getElementById('study-new').open = true")
            .await;
        b.click("study-create").await;
        b.until("!document.getElementById('study-detail').hidden")
            .await;
        b.click("study-links").await;
        let link = b
            .until("document.querySelector('#participant-table a.participant-link')?.href")
            .await
            .as_str()
            .unwrap()
            .to_owned();
        let export = b
            .eval("document.getElementById('study-export-jsonl').getAttribute('href')")
            .await;
        let code = link.rsplit('/').next().unwrap().to_owned();

        b.client.goto(&link).await.unwrap();
        at_stage(&b, "consent").await;
        b.click("sy-agree").await;
        b.click("sy-consent-go").await;
        at_stage(&b, "practice").await;
        let practice = start_episode(&b, "playing").await;
        b.until("tandem.Play.waiting === 0").await;
        b.press('w').await;
        b.until("tandem.Play.waiting === 1").await;

        // Closed mid-trial: the link again resumes that trial at its step.
        leave(&b).await;
        b.client.goto(&link).await.unwrap();
        at_stage(&b, "practice").await;
        assert_eq!(b.text("sy-start").await, "Resume");
        let again = start_episode(&b, "playing").await;
        assert_eq!(again, practice, "the same trial, not a new one");
        play(&b, 1, &['s']).await;

        at_stage(&b, "block").await;
        let alone = start_episode(&b, "playing").await;
        play(&b, 0, &[Key::Up.into(), Key::Down.into()]).await;
        at_stage(&b, "questionnaire").await;

        // Closed at the questionnaire: it is still there.
        leave(&b).await;
        b.client.goto(&link).await.unwrap();
        at_stage(&b, "questionnaire").await;
        answer(&b, &[("workload", 3), ("trust", 2)]).await;
        at_stage(&b, "finished").await;
        b.close().await;

        // The research page's export (one zip) holds what was recorded.
        let (status, zipped) = download(&p.web, export.as_str().unwrap()).await;
        assert_eq!(status, 200);
        let files = unzip(&zipped);
        let lines = |name: &str| -> Vec<Value> {
            files[&format!("wood-2/{name}")]
                .lines()
                .map(|l| serde_json::from_str(l).unwrap())
                .collect()
        };
        let trials = lines("trials.jsonl");
        let ids: Vec<&str> = trials
            .iter()
            .map(|t| t["trial_id"].as_str().unwrap())
            .collect();
        assert_eq!(
            ids,
            vec![practice.as_str(), alone.as_str()],
            "resuming made no trial of its own"
        );
        let stored = recorded(&p.channel, &[practice.clone(), alone.clone()]).await;
        let steps = lines("steps.jsonl");
        assert_eq!(steps.len(), stored.len());
        assert_eq!(stored.len(), 4);
        for s in &steps {
            let key = (
                s["trial_id"].as_str().unwrap().to_owned(),
                s["step"].as_u64().unwrap() as u32,
            );
            assert_eq!(s["r1"], json!(stored[&key].r1));
        }
        let answers: Vec<(String, u64)> = lines("answers.jsonl")
            .iter()
            .map(|a| {
                (
                    a["item"].as_str().unwrap().to_owned(),
                    a["value"].as_u64().unwrap(),
                )
            })
            .collect();
        assert_eq!(answers.len(), 2);
        assert!(
            answers.contains(&("workload".into(), 3)) && answers.contains(&("trust".into(), 2))
        );
        let finished = participant(&p.channel, &code).await;
        assert_eq!(finished.stage(), v1::ParticipantStage::Finished);
        assert!(files.contains_key("wood-2/README.md"));
    });
}
