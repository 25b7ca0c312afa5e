//! Ended trials leave memory: a recorded trial's steps once the datastore
//! has committed them (watchers are then served from the datastore); a
//! trial that did not record keeps them (within `KEEP_ENDED_STEPS`).

use std::sync::Arc;
use std::time::{Duration, Instant};

use tandem_datastore::Datastore;
use tandem_datastore::Recorder;
use tandem_orchestrator::{OrchestratorService, Peers, Trials};
use tandem_proto::v1::orchestrator_server::Orchestrator;
use tandem_proto::v1::{self, StartTrialRequest, WatchTrialRequest, trial_event};
use tandem_registry::ModelSlot;
use tempfile::TempDir;
use tokio_stream::StreamExt;
use tonic::Request;

/// An autonomous trial of the exact planner (no peers needed).
fn planner_trial(record: bool, seed: u64) -> StartTrialRequest {
    StartTrialRequest {
        spec: Some(v1::TrialSpec {
            seed: Some(seed),
            agent: Some(v1::AgentSpec {
                kind: Some(v1::agent_spec::Kind::Planner(true)),
                ..Default::default()
            }),
            record,
            ..v1::TrialSpec::default()
        }),
    }
}

/// Every step `WatchTrial` sends for trial `id`, and the trial at its end.
async fn watch(service: &OrchestratorService, id: &str) -> (Vec<v1::Step>, v1::Trial) {
    let request = Request::new(WatchTrialRequest { id: id.to_owned() });
    let mut events = service.watch_trial(request).await.unwrap().into_inner();
    let mut steps = Vec::new();
    while let Some(event) = events.next().await {
        match event.unwrap().kind.unwrap() {
            trial_event::Kind::Step(s) => steps.push(s),
            trial_event::Kind::Ended(t) => return (steps, t),
            trial_event::Kind::Durable(_) => {}
        }
    }
    panic!("the watch of {id} ended without the trial's end");
}

#[tokio::test]
async fn an_ended_recorded_trial_keeps_no_steps_in_memory_and_is_still_watched_whole() {
    let dir = TempDir::new().unwrap();
    let url = format!("sqlite://{}", dir.path().join("tandem.db").display());
    let store = Datastore::connect(&url).await.unwrap();
    let (recorder, writer) = Recorder::start(store.clone());
    let peers = Peers {
        agent: None,
        encoder: None,
        surrogate: Arc::new(ModelSlot::default()),
    };
    let trials = Arc::new(Trials::new(peers, Some(store), Some(recorder.clone())));
    let service = OrchestratorService::new(Arc::clone(&trials));

    let kept = service
        .start_trial(Request::new(planner_trial(false, 1)))
        .await
        .unwrap()
        .into_inner();
    let mut recorded = Vec::new();
    for seed in 2..6 {
        let request = Request::new(planner_trial(true, seed));
        recorded.push(service.start_trial(request).await.unwrap().into_inner());
    }
    let mut first = Vec::new();
    for trial in &recorded {
        first.push(watch(&service, &trial.id).await);
    }
    let (kept_steps, _) = watch(&service, &kept.id).await;

    // Each recorded trial lets go of its steps once they are committed
    // (after its end: the watchers above have seen it end already).
    let deadline = Instant::now() + Duration::from_secs(30);
    while trials.steps_in_memory() > kept_steps.len() {
        assert!(
            Instant::now() < deadline,
            "{} steps still in memory, {} expected",
            trials.steps_in_memory(),
            kept_steps.len()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(!kept_steps.is_empty());
    assert_eq!(trials.steps_in_memory(), kept_steps.len());

    // Watching again: the same steps, now from the datastore, and the end.
    for (trial, (steps, end)) in recorded.iter().zip(&first) {
        assert!(!steps.is_empty());
        let (again, again_end) = watch(&service, &trial.id).await;
        assert_eq!(again.len(), steps.len(), "trial {}", trial.id);
        for (a, b) in again.iter().zip(steps) {
            assert_eq!((a.step, &a.state, &a.trees), (b.step, &b.state, &b.trees));
            assert_eq!(a.executed_action, b.executed_action);
        }
        assert_eq!(again_end.outcome, end.outcome);
        assert_eq!(again_end.steps, end.steps);
    }
    // The one that did not record is served from memory still.
    let (again, _) = watch(&service, &kept.id).await;
    assert_eq!(again, kept_steps);

    trials.shutdown().await;
    recorder.close(writer).await;
}
