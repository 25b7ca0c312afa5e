//! What each stage's job does.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use tandem_env::GridConfig;
use tandem_models::{Cvae, Features, Policy, save_policy};
use tandem_proto::trial::{AgentSource, HumanSource, TrialRequest};
use tandem_proto::v1::{JobProgress, TrialKind};
use tonic::Status;

use super::context::{JobContext, Outcome};
use super::error::JobError;
use super::gate::{self, LiveModel, Verdict};
use super::handle::JobHandle;
use super::platform::{orchestrator, pull_records, test_trial};
use super::request::{EvalConfig, JobRequest, Settings};
use crate::cvae::{CvaeConfig, ProbeReport, build_windows, metrics, train_cvae};
use crate::pretrain::{PretrainConfig, pretrain};
use crate::record::replay_table;
use crate::shaping::FollowCounts;
use crate::shared::{Setup, SharedConfig, train_shared};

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
fn input(context: &JobContext, request: &JobRequest, role: &str) -> Result<PathBuf, Status> {
    let named = request.inputs.get(role).map_or(role, String::as_str);
    let (name, version) = tandem_registry::split_label(named).ok_or_else(|| {
        Status::invalid_argument(format!(
            "input {role}: {named:?} is not name or name:version"
        ))
    })?;
    let version = version.unwrap_or(0);
    context
        .registry
        .get(name, version)
        .map(|(_, dir)| dir)
        .map_err(|_| Status::not_found(format!("the registry has no {named:?} model ({role})")))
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
        let r = pretrain(&config, |p| {
            job.report(progress_of(p));
            !job.is_cancelled()
        });
        let metrics = BTreeMap::from([
            ("success_rate".to_owned(), r.eval.success_rate),
            ("return_ratio".to_owned(), r.eval.return_ratio),
            ("spr".to_owned(), r.progress.spr),
            ("steps".to_owned(), r.progress.steps as f64),
        ]);
        save_policy(
            &out,
            &r.net,
            Features::grid(config.grid),
            serde_json::to_value(&config)?,
            metrics.clone(),
        )?;
        let verdict = gate::pretrain(&name, &config, r.eval.return_ratio, live.as_ref());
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

fn grid_of(policy: &Policy) -> GridConfig {
    policy.manifest().features.grid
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
        let grid = grid_of(&surrogate);
        let windows = build_windows(&grid, &records, &mut surrogate, config.history)?;
        let mut trained = train_cvae(&grid, &windows, &config, |epoch, train, val| {
            job.report(JobProgress {
                step: epoch as u64,
                total_steps: epochs,
                loss: val,
                mean_reward: train,
                ..JobProgress::default()
            });
        })?;
        let probes = ProbeReport::new(&mut trained, &windows);
        let mut m = metrics(&trained, &probes);
        m.insert("trials".to_owned(), trial_count as f64);
        m.insert("windows".to_owned(), windows.len() as f64);
        let training =
            serde_json::json!({ "stage": "cvae", "config": config, "trials": trial_count });
        trained.cvae.save(&out, &grid, training, m.clone())?;
        let data = gate::StageTwoData {
            records: &records,
            windows: &windows,
            surrogate: &mut surrogate,
        };
        let verdict = gate::cvae(
            &name,
            &grid,
            &trained.train_trials,
            data,
            probes.trained,
            live.as_ref(),
        );
        Ok((m, verdict))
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
        return Err(Status::invalid_argument(
            "a replay human needs the recorded trials to replay (trial_ids)",
        )
        .into());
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
    let pretrained = Policy::load(&input(context, request, "pretrain")?)?;
    let grid = grid_of(&pretrained);
    config.grid = grid;
    let (cvae, _) = Cvae::load(&input(context, request, "cvae")?, &grid)?;
    let scale = crate::pretrain::trained_config(&pretrained)
        .map_err(|e| Status::failed_precondition(format!("the pretrain model's manifest: {e}")))?
        .ppo
        .reward_scale;
    let dir = scratch()?;
    let (out, trainer) = (dir.path().to_owned(), Arc::clone(job));
    let shared = config.clone();
    let (name, live) = (request.publish_as.clone(), live(context, request));
    let (metrics, verdict) = blocking(move || {
        let (job, config) = (trainer, shared);
        let setup = Setup {
            grid,
            assist: config.assist,
            surrogate: pretrained.net().clone(),
            cvae: Some(cvae),
            z1: config.z1,
        };
        let trained = train_shared(
            &config,
            &setup.surrogate,
            scale,
            setup.cvae.clone(),
            replay.as_ref(),
            |p, checkpoint| {
                job.report(JobProgress {
                    checkpoint_r1: checkpoint.map(|c| c.mean_r1),
                    checkpoint_success: checkpoint.map(|c| c.success_rate),
                    checkpoint_r1_ratio: checkpoint.map(|c| c.r1_ratio),
                    ..progress_of(p)
                });
                !job.is_cancelled()
            },
        )?;
        let m = BTreeMap::from([
            ("spr".to_owned(), trained.progress.spr),
            ("steps".to_owned(), trained.progress.steps as f64),
            (
                "mean_return".to_owned(),
                f64::from(trained.progress.mean_return),
            ),
        ]);
        save_policy(
            &out,
            &trained.net,
            Features::assist(grid),
            serde_json::to_value(&config)?,
            m.clone(),
        )?;
        let verdict = gate::shared(
            &name,
            &setup,
            &config.humans,
            &trained.net,
            config.seed,
            live.as_ref(),
        );
        Ok((m, verdict))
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
