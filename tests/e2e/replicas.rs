//! Three orchestrators on one PostgreSQL: each trial's id names the
//! orchestrator it runs in, any of them answers for any trial (forwarding
//! to the owner), and when one is killed the others mark its open trials
//! interrupted once its lease runs out.

use std::time::Duration;

use tandem_proto::v1;
use tandem_proto::v1::advance_request::Move;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::studies_client::StudiesClient;
use tempfile::TempDir;
use tokio_stream::StreamExt;
use tonic::transport::Channel;

use crate::support::{
    FreshDatabase, Process, e2e, enrol, get_trial, open_join, start_client_trial, terminate,
};
use crate::{join, play_right};

async fn listed(channel: &Channel) -> Vec<String> {
    OrchestratorClient::new(channel.clone())
        .list_trials(v1::ListTrialsRequest::default())
        .await
        .unwrap()
        .into_inner()
        .trials
        .into_iter()
        .map(|t| t.id)
        .collect()
}

/// A study's participant starts an episode through r1; asked through r2
/// (the next call of their page may land on any replica), the running
/// trial comes back whole — spec, state, layout — not as a bare id.
async fn a_participants_trial_on_r1_comes_back_whole_through_r2(a: &Channel, b: &Channel) {
    let studies = |channel: &Channel| StudiesClient::new(channel.clone());
    let definition = v1::StudyDefinition {
        name: "across-replicas".into(),
        blocks: vec![v1::StudyBlock {
            name: "with-the-planner".into(),
            mode: v1::StudyMode::Shared as i32,
            agent: "planner".into(),
            episodes: 1,
            ..v1::StudyBlock::default()
        }],
        ..v1::StudyDefinition::default()
    };
    studies(a)
        .create_study(v1::CreateStudyRequest {
            definition: Some(definition),
        })
        .await
        .expect("a study with one shared block");
    let code = enrol(a, "across-replicas").await;
    let advance = |channel: &Channel, step: Move| {
        let request = v1::AdvanceRequest {
            code: code.clone(),
            r#move: Some(step),
        };
        let mut client = studies(channel);
        async move { client.advance(request).await.unwrap().into_inner() }
    };
    advance(a, Move::Consent(v1::Consent::default())).await;
    let started = advance(a, Move::Start(v1::StartEpisode {}))
        .await
        .trial
        .expect("the episode's trial");
    assert!(started.id.starts_with("r1."), "{}", started.id);
    let again = advance(b, Move::Start(v1::StartEpisode {}))
        .await
        .trial
        .expect("the running trial");
    assert_eq!(again.id, started.id, "the same episode, not a second trial");
    assert_eq!(again.state(), v1::TrialState::WaitingForHuman);
    assert_eq!(again.spec, started.spec, "the trial whole, with its spec");
    assert_eq!(again.layout, started.layout);
    let listed = studies(b)
        .get_participant(v1::GetParticipantRequest { code: code.clone() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(listed.trial_id, started.id, "r2 sees the episode running");
    // Withdrawn through r2, the participant's trial on r1 ends.
    advance(b, Move::Withdraw(v1::Withdraw {})).await;
    assert_eq!(
        get_trial(a, started.id.clone()).await.outcome(),
        v1::TrialOutcome::Terminated
    );
}

#[test]
fn three_orchestrators_on_one_postgres_answer_for_each_others_trials() {
    e2e(async move {
        let database = FreshDatabase::create("tandem_replicas").await;
        let url = database.url.clone();
        let dir = TempDir::new().unwrap();
        // Started together, on a database none has migrated.
        let starting: Vec<_> = ["r1", "r2", "r3"]
            .into_iter()
            .map(|replica| {
                let (url, cache) = (url.clone(), dir.path().join(replica));
                std::thread::spawn(move || {
                    Process::start(&[
                        "orchestrator",
                        "--listen",
                        "127.0.0.1:0",
                        "--datastore",
                        &url,
                        "--cache",
                        cache.to_str().unwrap(),
                        "--replica",
                        replica,
                        "--lease-seconds",
                        "1",
                    ])
                })
            })
            .collect();
        let mut replicas: Vec<Process> = starting.into_iter().map(|t| t.join().unwrap()).collect();
        let (a, b, c) = (
            replicas[0].channel().await,
            replicas[1].channel().await,
            replicas[2].channel().await,
        );

        // A trial started through r1 is joined through r2 and watched
        // through r3.
        let id = start_client_trial(&a).await;
        assert!(id.starts_with("r1."), "{id}");
        let mut watched = OrchestratorClient::new(c.clone())
            .watch_trial(v1::WatchTrialRequest { id: id.clone() })
            .await
            .expect("r3 forwards the watch")
            .into_inner();
        let (tx, mut frames) = open_join(b.clone(), join(&id))
            .await
            .expect("r2 forwards the join");
        play_right(&tx, &mut frames, 3).await;
        let other = start_client_trial(&c).await;
        assert!(other.starts_with("r3."), "{other}");
        for channel in [&a, &b, &c] {
            let ids = listed(channel).await;
            assert!(ids.contains(&id) && ids.contains(&other), "{ids:?}");
        }
        let seen = get_trial(&c, id.clone()).await;
        assert_eq!((seen.state(), seen.steps), (v1::TrialState::Running, 3));

        // Terminated through r2: the watcher on r3 sees the three steps and
        // the end.
        let ended = terminate(&b, id.clone()).await;
        assert_eq!(ended.outcome(), v1::TrialOutcome::Terminated);
        let (mut steps, mut end) = (0, None);
        while let Some(event) = watched.next().await {
            match event.unwrap().kind {
                Some(v1::trial_event::Kind::Step(_)) => steps += 1,
                Some(v1::trial_event::Kind::Ended(t)) => end = Some(t),
                _ => {}
            }
        }
        assert_eq!(steps, 3);
        assert_eq!(end.unwrap().outcome(), v1::TrialOutcome::Terminated);
        drop(tx);

        a_participants_trial_on_r1_comes_back_whole_through_r2(&a, &b).await;

        // r1 dies with a trial open: once its lease has run out, the others
        // mark it interrupted; r3's trial runs on.
        let open = start_client_trial(&a).await;
        replicas.remove(0).kill();
        let interrupted = loop {
            let t = get_trial(&b, open.clone()).await;
            if t.outcome() == v1::TrialOutcome::Interrupted {
                break t;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        };
        assert!(interrupted.error.contains("stopped"), "{interrupted:?}");
        assert_eq!(
            get_trial(&c, open.clone()).await.outcome(),
            v1::TrialOutcome::Interrupted
        );
        assert_eq!(
            get_trial(&b, other.clone()).await.state(),
            v1::TrialState::WaitingForHuman,
            "r3's trial, with no client yet, runs on"
        );
        assert!(!listed(&b).await.contains(&open));

        drop(replicas);
        database.remove().await;
    });
}
