//! The research page's studies: its example definition is taken as it is;
//! a researcher deletes a study there: refused (and the study kept) while
//! one of its trials runs; once it ended, the study, its participant and,
//! asked for, the trial they played go, and `tandem study delete` says what
//! went.

use serde_json::json;
use tandem_proto::v1;
use tandem_proto::v1::studies_client::StudiesClient;

use crate::browser_study::{definition, layout};
use crate::browser_support::Browser;
use crate::support::{cli, enrol, recorded_trials, terminate, with_platform};
use crate::web::http;

/// The ids of the trials the datastore lists.
async fn recorded_ids(channel: &tonic::transport::Channel) -> Vec<String> {
    recorded_trials(channel)
        .await
        .into_iter()
        .map(|t| t.id)
        .collect()
}

/// Whether the research page's study table lists `name`.
fn listed(name: &str) -> String {
    format!(
        "[...document.querySelectorAll('#study-table tbody tr')].some(r => r.cells[0].firstChild.textContent === '{name}')"
    )
}

#[test]
fn a_study_is_deleted_from_the_research_page_once_its_trials_ended() {
    with_platform(|p| async move {
        let blocks = json!([{"name": "alone", "mode": "manual", "layouts": [layout()]}]);
        for name in ["wood-3", "wood-4"] {
            let (status, made) = http(
                &p.web,
                "POST",
                "/api/v1/studies",
                Some(definition(name, blocks.clone())),
            )
            .await;
            assert_eq!(status, 201, "{made}");
        }
        // Its participant consents and starts the practice: a trial that
        // waits for them.
        let mut studies = StudiesClient::new(p.channel.clone());
        let code = enrol(&p.channel, "wood-3").await;
        let advance = |m: v1::advance_request::Move| v1::AdvanceRequest {
            code: code.clone(),
            r#move: Some(m),
        };
        studies
            .advance(advance(v1::advance_request::Move::Consent(
                v1::Consent::default(),
            )))
            .await
            .unwrap();
        let trial = studies
            .advance(advance(v1::advance_request::Move::Start(
                v1::StartEpisode {},
            )))
            .await
            .unwrap()
            .into_inner()
            .trial
            .unwrap();

        let b = Browser::start().await;
        b.open(&p.web, "research").await;
        // The definition box's example (every field a study may have) is a
        // study the orchestrator takes as it is.
        b.eval("document.getElementById('study-new').open = true")
            .await;
        b.click("study-create").await;
        b.until(&listed("trust-1")).await;
        b.until(&listed("wood-3")).await;
        b.eval("([...document.querySelectorAll('#study-table tbody tr')].find(r => r.cells[0].firstChild.textContent === 'wood-3').querySelector('button').click(), true)").await;
        b.until("document.getElementById('study-name').textContent === 'wood-3'")
            .await;
        b.click("study-delete-trials").await;
        // While the trial runs: refused, the study stays.
        b.eval("(window.confirm = () => true, true)").await;
        b.click("study-delete").await;
        b.until("document.getElementById('toast').textContent.includes('has not ended')")
            .await;
        assert!(b.eval(&listed("wood-3")).await.as_bool().unwrap());
        assert_eq!(
            http(&p.web, "GET", &format!("/api/v1/participants/{code}"), None)
                .await
                .0,
            200
        );

        terminate(&p.channel, &trial.id).await;
        assert!(recorded_ids(&p.channel).await.contains(&trial.id));
        b.click("study-delete").await;
        b.until("document.getElementById('toast').textContent.includes('deleted: 1 participants, 1 trials')")
            .await;
        b.until(&format!("!({})", listed("wood-3"))).await;
        assert!(
            b.eval("document.getElementById('study-detail').hidden")
                .await
                .as_bool()
                .unwrap()
        );
        assert!(
            b.eval(&listed("wood-4")).await.as_bool().unwrap(),
            "the other study stays"
        );
        b.close().await;
        assert_eq!(
            http(&p.web, "GET", &format!("/api/v1/participants/{code}"), None)
                .await
                .0,
            404
        );
        assert!(!recorded_ids(&p.channel).await.contains(&trial.id));

        // The CLI: what went, and an unknown study is a clear error.
        let gone = cli(&p.addr, &["study", "delete", "wood-4", "--json"]).await;
        assert!(
            gone.status.success(),
            "{}",
            String::from_utf8_lossy(&gone.stderr)
        );
        let said: serde_json::Value = serde_json::from_slice(&gone.stdout).unwrap();
        assert_eq!(
            said,
            json!({"name": "wood-4", "participants": 0, "trials": 0})
        );
        let again = cli(&p.addr, &["study", "delete", "wood-4"]).await;
        assert!(!again.status.success());
        let stderr = String::from_utf8_lossy(&again.stderr);
        assert!(
            stderr.contains("no study") && !stderr.contains("panicked"),
            "{stderr}"
        );
    });
}
