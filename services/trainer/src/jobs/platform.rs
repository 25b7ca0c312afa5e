//! What a job reads from the platform over gRPC: recorded steps from the
//! datastore, and test trials run on the orchestrator.

use std::collections::HashMap;

use super::context::JobContext;
use super::error::JobError;
use crate::record::StepRecord;
use crate::shaping::{FollowCounts, PlayedStep, trial_follow_counts};
use tandem_env::{Action, GridWorld, Layout};
use tandem_proto::action_index;
use tandem_proto::v1::datastore_client::DatastoreClient;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::{
    self, ListRecordedTrialsRequest, RetrieveSamplesRequest, StartTrialRequest, TrialKind,
    WatchTrialRequest, trial_event,
};
use tandem_serving::auth::AuthChannel;
use tandem_wire::grid_from_wire;
use tokio_stream::StreamExt;

pub(super) fn orchestrator(context: &JobContext) -> Result<AuthChannel, JobError> {
    context.orchestrator.clone().ok_or_else(|| {
        JobError::Input("this trainer has no orchestrator to read recorded trials from".into())
    })
}

/// Recorded steps of trials (`trial_ids`, or every ended trial of `kind`),
/// pulled from the datastore over gRPC.
///
/// # Errors
/// The datastore's status; [`JobError::Input`] when there is nothing to pull.
pub async fn pull_records(
    channel: AuthChannel,
    trial_ids: &[String],
    kind: TrialKind,
) -> Result<Vec<StepRecord>, JobError> {
    let mut client = DatastoreClient::new(channel);
    let listed = client
        .list_trials(ListRecordedTrialsRequest {
            kind: kind as i32,
            ..ListRecordedTrialsRequest::default()
        })
        .await?
        .into_inner()
        .trials;
    let ids: Vec<String> = if trial_ids.is_empty() {
        listed
            .iter()
            .filter(|t| t.ended)
            .map(|t| t.id.clone())
            .collect()
    } else {
        trial_ids.to_vec()
    };
    if ids.is_empty() {
        return Err(JobError::Input("no recorded trials to learn from".into()));
    }
    let humans: HashMap<String, String> = listed.into_iter().map(|t| (t.id, t.human)).collect();
    let mut stream = client
        .retrieve_samples(RetrieveSamplesRequest {
            trial_ids: ids,
            follow: false,
        })
        .await?
        .into_inner();
    let mut records = Vec::new();
    while let Some(step) = stream.next().await {
        let step = step?;
        let state = step.state.clone().unwrap_or_default();
        let index = |a: i32| v1::Action::try_from(a).map(action_index).unwrap_or(-1);
        let executed = index(step.executed_action);
        records.push(StepRecord {
            human: humans.get(&step.trial_id).cloned().unwrap_or_default(),
            trial: step.trial_id.clone(),
            step: step.step,
            pos: [state.sector as u16, state.ring as u16],
            payload: state.payload as u8,
            s3: state.s3.iter().map(|&v| v as i16).collect(),
            a_h: index(step.human_action),
            a_a: (step.agent_action != 0).then(|| index(step.agent_action)),
            executed: (executed >= 0).then_some(executed),
            reward: Some(step.r1),
            event: None,
        });
    }
    Ok(records)
}

/// Starts a trial on the orchestrator and watches it to its end: the
/// ended trial and every step it streamed.
///
/// # Errors
/// The orchestrator's status; [`JobError::Unfinished`] if the stream ends
/// before the trial.
pub async fn run_trial(
    channel: AuthChannel,
    spec: v1::TrialSpec,
) -> Result<(v1::Trial, Vec<v1::Step>), JobError> {
    let mut client = OrchestratorClient::new(channel);
    let trial = client
        .start_trial(StartTrialRequest { spec: Some(spec) })
        .await?
        .into_inner();
    let mut events = client
        .watch_trial(WatchTrialRequest {
            id: trial.id.clone(),
        })
        .await?
        .into_inner();
    let mut steps = Vec::new();
    while let Some(event) = events.next().await {
        match event?.kind {
            Some(trial_event::Kind::Step(step)) => steps.push(step),
            Some(trial_event::Kind::Ended(t)) => return Ok((t, steps)),
            Some(trial_event::Kind::Durable(_)) | None => {}
        }
    }
    Err(JobError::Unfinished(trial.id))
}

/// A test trial run to its end: the trial, its metrics, and its follow
/// counts against the exact planner (`None` when its layout cannot be
/// planned).
pub(super) async fn test_trial(
    channel: AuthChannel,
    spec: v1::TrialSpec,
) -> Result<(v1::Trial, v1::EpisodeMetrics, Option<FollowCounts>), JobError> {
    let (trial, steps) = run_trial(channel, spec).await?;
    let played: Vec<PlayedStep> = steps.iter().map(played_step).collect();
    let metrics = trial.metrics.unwrap_or_default();
    let counts = start_world(&trial).and_then(|w| trial_follow_counts(&w, &played));
    Ok((trial, metrics, counts))
}

/// The world a trial started from, if its grid and layout are well formed.
pub(super) fn start_world(trial: &v1::Trial) -> Option<GridWorld> {
    let grid = grid_from_wire(trial.spec.as_ref()?.grid.as_ref()).ok()?;
    let trees = trial.layout.as_ref()?.trees.iter();
    let trees = trees
        .map(|&t| u8::try_from(t).ok())
        .collect::<Option<Vec<u8>>>()?;
    let layout = Layout::from_flat(&grid, trees).ok()?;
    Some(GridWorld::new(grid, &layout))
}

/// What the follow counts need of a streamed step.
pub(super) fn played_step(step: &v1::Step) -> PlayedStep {
    let state = step.state.clone().unwrap_or_default();
    let action = |a: v1::Action| Action::from_index(i64::from(action_index(a))).ok();
    PlayedStep {
        position: (state.sector as u16, state.ring as u16),
        payload: state.payload as u8,
        trees_after: step.trees.iter().map(|&t| t as u8).collect(),
        human: action(step.human_action()),
        agent: action(step.agent_action()),
    }
}
