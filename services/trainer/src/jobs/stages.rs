//! What each stage's job does.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use tandem_models::Policy;
use tandem_proto::v1::{JobProgress, TrialKind};
use tandem_wire::trial::{AgentSource, HumanSource, TrialRequest};

use super::context::{JobContext, Outcome};
use super::error::JobError;
use super::gate::{self, LiveModel, Verdict};
use super::handle::JobHandle;
use super::platform::{orchestrator, pull_records, test_trial};
use super::request::{EvalConfig, JobRequest, Settings};
use crate::cvae::CvaeConfig;
use crate::pipeline::{self, Metrics, SharedInputs};
use crate::pretrain::PretrainConfig;
use crate::record::replay_table;
use crate::shaping::FollowCounts;
use crate::shared::{Checkpoint, SharedConfig};

/// Runs a job to its end.
///
/// # Errors
/// Why the job failed.
pub async fn run(
    request: JobRequest,
    context: &JobContext,
    job: &Arc<JobHandle>,
) -> Result<Outcome, JobError> {
    match request.settings.clone() {
        Settings::Pretrain(c) => run_pretrain(*c, &request, context, job).await,
        Settings::Cvae(c) => run_cvae(c, &request, context, job).await,
        Settings::Shared(c) => run_shared(*c, &request, context, job).await,
        Settings::Eval(c) => run_eval(c, context, job).await,
    }
}

type JobResult = Result<Outcome, JobError>;

/// Runs CPU-bound training on the blocking pool, off the runtime's worker
/// threads (a panic there is re-raised here, where the job catches it).
async fn blocking<T: Send + 'static>(
    work: impl FnOnce() -> Result<T, JobError> + Send + 'static,
) -> Result<T, JobError> {
    match tokio::task::spawn_blocking(work).await {
        Ok(result) => result,
        Err(e) if e.is_panic() => std::panic::resume_unwind(e.into_panic()),
        Err(_) => Err(JobError::Stopped),
    }
}

fn progress_of(p: &crate::ppo::Progress) -> JobProgress {
    JobProgress {
        step: p.steps,
        total_steps: p.total_steps,
        mean_reward: f64::from(p.mean_return),
        spr: p.spr,
        loss: f64::from(p.loss.loss),
        ..JobProgress::default()
    }
}

/// A scratch directory for a model before it is published.
fn scratch() -> std::io::Result<tempfile::TempDir> {
    tempfile::Builder::new().prefix("tandem-job-").tempdir()
}

/// The directory of the model a job builds on in `role`: the version its
/// request names (`name` or `name:version`), else the live version of `role`.
fn input(context: &JobContext, request: &JobRequest, role: &str) -> Result<PathBuf, JobError> {
    let named = request.inputs.get(role).map_or(role, String::as_str);
    let (name, version) = tandem_registry::split_label(named).ok_or_else(|| {
        JobError::Input(format!(
            "input {role}: {named:?} is not name or name:version"
        ))
    })?;
    let version = version.unwrap_or(0);
    context
        .registry
        .get(name, version)
        .map(|(_, dir)| dir)
        .map_err(|_| JobError::Input(format!("the registry has no {named:?} model ({role})")))
}

/// The version live under the name `request` publishes as, for the gate.
fn live(context: &JobContext, request: &JobRequest) -> Option<LiveModel> {
    LiveModel::of(&context.registry, &request.publish_as)
}

async fn run_pretrain(
    config: PretrainConfig,
    request: &JobRequest,
    context: &JobContext,
    job: &Arc<JobHandle>,
) -> JobResult {
    let dir = scratch()?;
    let (out, trainer) = (dir.path().to_owned(), Arc::clone(job));
    let (name, live) = (request.publish_as.clone(), live(context, request));
    let (metrics, verdict) = blocking(move || {
        let job = trainer;
        let (trained, metrics) = pipeline::pretrain(&config, &out, |p| {
            job.report(progress_of(p));
            !job.is_cancelled()
        })?;
        let ratio = trained.eval.return_ratio;
        let verdict = gate::pretrain(&name, &config, ratio, live.as_ref());
        Ok((metrics, verdict))
    })
    .await?;
    finish(context, request, job, dir.path(), metrics, &verdict)
}

/// Publishes the trained model as the gate says, unless the job was
/// cancelled.
fn finish(
    context: &JobContext,
    request: &JobRequest,
    job: &JobHandle,
    dir: &std::path::Path,
    metrics: BTreeMap<String, f64>,
    verdict: &Verdict,
) -> JobResult {
    if job.is_cancelled() {
        return Ok(Outcome::default());
    }
    let by = format!("job {}", job.job().id);
    let v = context
        .registry
        .publish_dir(&request.publish_as, dir, verdict.publication(by))?;
    Ok(Outcome {
        model_version: format!("{}:{}", v.name, v.version),
        metrics,
        evaluation: v.evaluation,
    })
}

async fn run_cvae(
    config: CvaeConfig,
    request: &JobRequest,
    context: &JobContext,
    job: &Arc<JobHandle>,
) -> JobResult {
    let records = pull_records(
        orchestrator(context)?,
        &request.trial_ids,
        TrialKind::Manual,
    )
    .await?;
    let surrogate_dir = input(context, request, "pretrain")?;
    let dir = scratch()?;
    let epochs = config.epochs as u64;
    let trial_count = crate::record::trials(&records).len();
    let (out, trainer) = (dir.path().to_owned(), Arc::clone(job));
    let (name, live) = (request.publish_as.clone(), live(context, request));
    let (metrics, verdict) = blocking(move || {
        let job = trainer;
        let mut surrogate = Policy::load(&surrogate_dir)?;
        let grid = surrogate.manifest().features.grid;
        let source = ("trials", serde_json::json!(trial_count));
        let stage = pipeline::cvae(
            &grid,
            &records,
            &mut surrogate,
            &config,
            (&out, source),
            |epoch, train, val| {
                job.report(JobProgress {
                    step: epoch as u64,
                    total_steps: epochs,
                    loss: val,
                    mean_reward: train,
                    ..JobProgress::default()
                });
            },
        )?;
        let data = gate::StageTwoData {
            records: &records,
            windows: &stage.windows,
            surrogate: &mut surrogate,
        };
        let verdict = gate::cvae(
            &name,
            &grid,
            &stage.trained.train_trials,
            data,
            stage.probes.trained,
            live.as_ref(),
        );
        Ok((stage.metrics, verdict))
    })
    .await?;
    finish(context, request, job, dir.path(), metrics, &verdict)
}

async fn run_shared(
    mut config: SharedConfig,
    request: &JobRequest,
    context: &JobContext,
    job: &Arc<JobHandle>,
) -> JobResult {
    let needs_replay = config.humans.iter().any(|h| h.needs_replay());
    if needs_replay && request.trial_ids.is_empty() {
        return Err(JobError::Input(
            "a replay human needs the recorded trials to replay (trial_ids)".into(),
        ));
    }
    let replay = if request.trial_ids.is_empty() {
        None
    } else {
        let records = pull_records(
            orchestrator(context)?,
            &request.trial_ids,
            TrialKind::Unspecified,
        )
        .await?;
        config.use_replay(request.trial_ids.join(","));
        Some(replay_table(&records))
    };
    let inputs = SharedInputs::load(
        &input(context, request, "pretrain")?,
        &input(context, request, "cvae")?,
        None,
    )?;
    config.grid = inputs.grid();
    let dir = scratch()?;
    let (out, trainer) = (dir.path().to_owned(), Arc::clone(job));
    let (name, live) = (request.publish_as.clone(), live(context, request));
    let (metrics, verdict) = blocking(move || {
        let job = trainer;
        let on_update = |p: &crate::ppo::Progress, checkpoint: Option<&Checkpoint>| {
            job.report(JobProgress {
                checkpoint_r1: checkpoint.map(|c| c.mean_r1),
                checkpoint_success: checkpoint.map(|c| c.success_rate),
                checkpoint_r1_ratio: checkpoint.map(|c| c.r1_ratio),
                ..progress_of(p)
            });
            !job.is_cancelled()
        };
        let trained = pipeline::shared(&config, &inputs, replay.as_ref(), on_update)?;
        let metrics = pipeline::save_shared(&config, &trained, &out, Metrics::new())?;
        let verdict = gate::shared(
            &name,
            &inputs.setup(&config),
            &config.humans,
            &trained.net,
            config.seed,
            live.as_ref(),
        );
        Ok((metrics, verdict))
    })
    .await?;
    finish(context, request, job, dir.path(), metrics, &verdict)
}

/// Stage IV: test trials launched on the orchestrator, watched to the end.
async fn run_eval(config: EvalConfig, context: &JobContext, job: &Arc<JobHandle>) -> JobResult {
    let channel = orchestrator(context)?;
    let total = (config.tests * config.humans.len()) as u64;
    let mut metrics = BTreeMap::new();
    let mut done = 0u64;
    let mut version = String::new();
    let agent = AgentSource::named(&config.model_version).unwrap_or(AgentSource::Live);
    for &human in &config.humans {
        let mut tests = Vec::new();
        for i in 0..config.tests {
            let spec = TrialRequest::new(&HumanSource::Preset(human), &agent)
                .seed(Some(config.seed + i as u64))
                .record(config.record)
                .label("job", job.job().id)
                .build();
            tests.push(test_trial(channel.clone(), spec));
        }
        let results = futures_util::future::try_join_all(tests).await?;
        let n = results.len() as f64;
        let (mut success, mut ha, mut followed, mut ret) = (0.0, 0.0, 0.0, 0.0);
        let mut follow = FollowCounts::default();
        for (trial, m, counts) in &results {
            if let Some(c) = counts {
                follow.add(c);
            }
            version.clone_from(&trial.agent_version);
            success += f64::from(u8::from(m.success));
            ha += f64::from(m.ha_interactions);
            followed += f64::from(m.aa_followed);
            ret += m.r#return;
        }
        done += results.len() as u64;
        job.report(JobProgress {
            step: done,
            total_steps: total,
            mean_reward: ret / n,
            ..JobProgress::default()
        });
        metrics.insert(format!("{}_success_rate", human.name()), success / n);
        metrics.insert(
            format!("{}_follow_rate", human.name()),
            if ha > 0.0 { followed / ha } else { 0.0 },
        );
        metrics.insert(format!("{}_mean_return", human.name()), ret / n);
        // The shaping metrics (DESIGN §3), from each step against the plan.
        if let Some(f) = follow.follow_optimal() {
            metrics.insert(format!("{}_follow_optimal", human.name()), f);
        }
        if let Some(f) = follow.follow_not_optimal() {
            metrics.insert(format!("{}_follow_not_optimal", human.name()), f);
        }
        if job.is_cancelled() {
            break;
        }
    }
    Ok(Outcome {
        model_version: version,
        metrics,
        evaluation: None,
    })
}

#[cfg(test)]
mod tests;
