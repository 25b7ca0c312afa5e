//! A trial whose operator's page closed: the web UI stops it once its
//! abandon time has passed, unless a page has come back to it.

use std::time::Duration;

use serde_json::json;
use tandem_proto::v1;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;

use crate::support::{InProcess, e2e, samples};
use crate::web::{Socket, act, hear_type, join, socket, start};

const ABANDON: Duration = Duration::from_secs(2);

/// A lockstep manual trial without a human timeout (it waits for its
/// operator for ever), joined by a page; its id and the page's socket.
async fn joined(web: &str, operator: &str) -> (String, String, Socket) {
    let (trial, token) = start(
        web,
        json!({"mode": "manual", "operator": operator, "human_timeout_ms": 0}),
    )
    .await;
    let (id, token) = (trial["id"].as_str().unwrap().to_owned(), token.unwrap());
    let mut ws = socket(web).await;
    join(&mut ws, &id, &token).await;
    hear_type(&mut ws, "welcome").await;
    hear_type(&mut ws, "observation").await;
    (id, token, ws)
}

#[test]
fn a_trial_whose_page_left_is_stopped_unless_a_page_comes_back() {
    e2e(async move {
        let data = tempfile::TempDir::new().unwrap();
        let mut config = tandem::AppConfig::local(data.path());
        config.web.abandon_after = Some(ABANDON);
        let up = InProcess::start(&config).await;
        let web = up.web().to_owned();
        let channel = up.channel().await;
        let (left, _, mut a) = joined(&web, "gus").await;
        let (back, token, mut b) = joined(&web, "hal").await;

        // Both pages close; one comes back at once.
        a.close(None).await.unwrap();
        b.close(None).await.unwrap();
        let mut b = socket(&web).await;
        join(&mut b, &back, &token).await;
        hear_type(&mut b, "welcome").await;
        hear_type(&mut b, "observation").await;

        // The trial left alone ends, terminated (its steps stream ends with it).
        samples(&channel, &left, true).await;
        let get = |id: &str| {
            let mut client = OrchestratorClient::new(channel.clone());
            let request = v1::GetTrialRequest { id: id.to_owned() };
            async move { client.get_trial(request).await.unwrap().into_inner() }
        };
        let ended = get(&left).await;
        assert_eq!(ended.state(), v1::TrialState::Ended);
        assert_eq!(ended.outcome(), v1::TrialOutcome::Terminated);

        // The one a page came back to still waits for its operator, well
        // after its first page's abandon time, and plays on.
        tokio::time::sleep(3 * ABANDON).await;
        assert_ne!(get(&back).await.state(), v1::TrialState::Ended);
        act(&mut b, 0, 0).await;
        let step = hear_type(&mut b, "step").await;
        assert_eq!(step["step"], 0);
        up.stop().await;
    });
}
