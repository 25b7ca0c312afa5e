//! A researcher's trial whose client left is offered again (issue 15,
//! defect 6): the orchestrator's `Trial.client` names who is joined now,
//! so the lobby shows **Claim** once a gRPC client's stream has gone (it
//! said "another client is playing" with nobody there), an operator claims
//! and plays it in Chromium, and while their page is away the trial stays
//! theirs: listed under their name, refused to another operator.

use fantoccini::key::Key;
use serde_json::json;
use tandem_proto::v1;
use tonic::transport::Channel;

use crate::browser_study::leave;
use crate::browser_support::Browser;
use crate::support::{eventually, get_trial, open_join, start_client_trial, with_platform};
use crate::web::{http, wait_for_samples};

/// Waits until trial `id`'s client is `name`.
async fn until_client(channel: &Channel, id: &str, name: &str) {
    eventually(format!("{id}'s client becoming {name:?}"), || async {
        (get_trial(channel, id).await.client == name).then_some(())
    })
    .await;
}

#[test]
fn a_trial_whose_client_left_is_claimed_in_the_lobby_and_stays_its_operators() {
    with_platform(|p| async move {
        let id = start_client_trial(&p.channel).await;
        let join = v1::JoinTrialRequest {
            kind: Some(v1::join_trial_request::Kind::Join(v1::Join {
                trial_id: id.clone(),
                name: "stock".into(),
            })),
        };
        let (tx, mut frames) = open_join(p.channel.clone(), join).await.unwrap();
        frames.message().await.unwrap().expect("an observation");
        until_client(&p.channel, &id, "stock").await;
        drop((tx, frames));
        until_client(&p.channel, &id, "").await;

        let b = Browser::start().await;
        b.open(&p.web, "lobby").await;
        b.eval("(document.getElementById('operator').value = 'Bo')")
            .await;
        b.eval("document.getElementById('operator').dispatchEvent(new Event('change'))")
            .await;
        let row = format!("document.querySelector('#trial-table tr[data-trial-id=\"{id}\"]')");
        b.until(&format!(
            "[...({row})?.querySelectorAll('button') ?? []].some((x) => x.textContent === 'Claim')"
        ))
        .await;
        b.eval(&format!(
            "[...{row}.querySelectorAll('button')].find((x) => x.textContent === 'Claim').click()"
        ))
        .await;
        b.until(&format!(
            "document.getElementById('st-conn').textContent === 'playing' && document.getElementById('st-trial').dataset.trialId === '{id}'"
        ))
        .await;
        b.until("tandem.Play.waiting === 0").await;
        b.press(Key::Left).await;
        wait_for_samples(&p.channel, &id, 1).await;

        // Bo's page goes: nobody is joined, and the trial is still Bo's.
        leave(&b).await;
        until_client(&p.channel, &id, "").await;
        let (status, listed) = http(&p.web, "GET", &format!("/api/v1/trials/{id}"), None).await;
        assert_eq!(status, 200, "{listed}");
        assert_eq!(
            (listed["operator"].as_str(), listed["joined"].as_bool()),
            (Some("Bo"), Some(false))
        );
        let claim_path = format!("/api/v1/trials/{id}/claim");
        let claim = |operator: &str| {
            let body = json!({ "operator": operator });
            http(&p.web, "POST", &claim_path, Some(body))
        };
        let (status, refused) = claim("Eve").await;
        assert_eq!(status, 409, "{refused}");
        let message = refused["error"]["message"].as_str().unwrap();
        assert!(message.contains("another operator"), "{message}");
        // Bo, on another device (no token), gets the claim back.
        let (status, again) = claim("Bo").await;
        assert_eq!(status, 200, "{again}");
        assert!(again["token"].is_string());
        b.close().await;
    });
}
