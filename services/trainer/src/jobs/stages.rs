//! What each stage's job does.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Deserialize;
use tandem_env::human::Preset;
use tandem_env::{Action, GridConfig, GridWorld, Layout};
use tandem_models::{Cvae, Features, InputLayout, Policy, save_policy};
use tandem_proto::action_index;
use tandem_proto::v1::datastore_client::DatastoreClient;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::{
    self, JobProgress, ListRecordedTrialsRequest, RetrieveSamplesRequest, Stage, StartTrialRequest,
    TrialKind, WatchTrialRequest, trial_event,
};
use tandem_proto::wire::{grid_from_wire, preset_to_wire, struct_to_json};
use tokio_stream::StreamExt;
use tonic::Status;
use tonic::transport::Channel;

use super::{JobContext, JobHandle, Outcome, stage_name};
use crate::cvae::{CvaeConfig, ProbeReport, build_windows, metrics, train_cvae};
use crate::pretrain::{PretrainConfig, pretrain};
use crate::record::{StepRecord, replay_table};
use crate::shaping::{FollowCounts, PlayedStep, trial_follow_counts};
use crate::shared::{Setup, SharedConfig, shared_inputs, train_shared};

/// Stage IV settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// The model version under test (`latest`, `shared`, `shared:3`).
    pub model_version: String,
    /// Tests per human.
    pub tests: usize,
    /// The humans (the paper's three).
    pub humans: Vec<Preset>,
    /// Seed of the first test's layout; test `i` uses `seed + i`.
    pub seed: u64,
    /// Record the test trials in the datastore.
    pub record: bool,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            model_version: "latest".to_owned(),
            tests: 10,
            humans: vec![Preset::Random, Preset::Medium, Preset::LeastNoisy],
            seed: 1000,
            record: true,
        }
    }
}

/// A validated job.
#[derive(Debug, Clone)]
pub struct JobRequest {
    /// The stage.
    pub stage: Stage,
    settings: Settings,
    trial_ids: Vec<String>,
    publish_as: String,
    inputs: BTreeMap<String, String>,
}

/// The roles a job's `inputs` may name.
const INPUT_ROLES: [&str; 2] = ["pretrain", "cvae"];

#[derive(Debug, Clone)]
enum Settings {
    Pretrain(Box<PretrainConfig>),
    Cvae(CvaeConfig),
    Shared(Box<SharedConfig>),
    Eval(EvalConfig),
}

fn parse<T: for<'de> Deserialize<'de>>(
    config: serde_json::Value,
    stage: Stage,
) -> Result<T, Status> {
    serde_json::from_value(config)
        .map_err(|e| Status::invalid_argument(format!("{} job config: {e}", stage_name(stage))))
}

impl JobRequest {
    /// Validates a `StartJob` request.
    ///
    /// # Errors
    /// INVALID_ARGUMENT naming what is wrong.
    pub fn from_proto(r: &v1::StartJobRequest) -> Result<Self, Status> {
        let stage = Stage::try_from(r.stage)
            .ok()
            .filter(|s| *s != Stage::Unspecified)
            .ok_or_else(|| {
                Status::invalid_argument(format!(
                    "stage {} is not one of 1 pretrain, 2 cvae, 3 shared, 4 eval",
                    r.stage
                ))
            })?;
        let config = r
            .config
            .as_ref()
            .map_or(serde_json::json!({}), struct_to_json);
        let settings = match stage {
            Stage::Pretrain => {
                let c: PretrainConfig = parse(config, stage)?;
                c.grid
                    .validate()
                    .map_err(|e| Status::invalid_argument(format!("grid: {e}")))?;
                if c.steps == 0 || c.ppo.n_envs == 0 {
                    return Err(Status::invalid_argument(
                        "steps and ppo.n_envs must be positive",
                    ));
                }
                Settings::Pretrain(Box::new(c))
            }
            Stage::Cvae => Settings::Cvae(parse(config, stage)?),
            Stage::Shared => {
                let c: SharedConfig = parse(config, stage)?;
                c.assist
                    .validate()
                    .map_err(|e| Status::invalid_argument(format!("assist: {e}")))?;
                if c.steps == 0 || c.ppo.n_envs == 0 {
                    return Err(Status::invalid_argument(
                        "steps and ppo.n_envs must be positive",
                    ));
                }
                if c.humans.is_empty() {
                    return Err(Status::invalid_argument(
                        "shared training needs at least one human",
                    ));
                }
                Settings::Shared(Box::new(c))
            }
            Stage::Eval => {
                let c: EvalConfig = parse(config, stage)?;
                if c.tests == 0 || c.humans.is_empty() {
                    return Err(Status::invalid_argument(
                        "eval needs tests > 0 and at least one human",
                    ));
                }
                Settings::Eval(c)
            }
            Stage::Unspecified => unreachable!("refused above"),
        };
        let publish_as = if r.publish_as.is_empty() {
            match stage {
                Stage::Pretrain => "pretrain",
                Stage::Cvae => "cvae",
                _ => "shared",
            }
            .to_owned()
        } else {
            r.publish_as.clone()
        };
        if let Some(role) = r.inputs.keys().find(|k| !INPUT_ROLES.contains(&k.as_str())) {
            return Err(Status::invalid_argument(format!(
                "input {role:?} is not one of {INPUT_ROLES:?}"
            )));
        }
        let inputs: BTreeMap<String, String> = r
            .inputs
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        Ok(Self {
            stage,
            settings,
            trial_ids: r.trial_ids.clone(),
            publish_as,
            inputs,
        })
    }
}

/// Runs a job to its end.
pub async fn run(
    request: JobRequest,
    context: &JobContext,
    job: &JobHandle,
) -> Result<Outcome, String> {
    let result = match request.settings.clone() {
        Settings::Pretrain(c) => run_pretrain(*c, &request, context, job).await,
        Settings::Cvae(c) => run_cvae(c, &request, context, job).await,
        Settings::Shared(c) => run_shared(*c, &request, context, job).await,
        Settings::Eval(c) => run_eval(c, context, job).await,
    };
    result.map_err(|e| e.to_string())
}

type BoxError = Box<dyn std::error::Error + Send + Sync>;
type JobResult = Result<Outcome, BoxError>;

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
/// request names (`name` or `name:version`), else the latest of `role`.
fn input(context: &JobContext, request: &JobRequest, role: &str) -> Result<PathBuf, Status> {
    let named = request.inputs.get(role).map_or(role, String::as_str);
    let (name, version) = match named.rsplit_once(':') {
        Some((name, v)) => (
            name,
            v.parse::<u32>().map_err(|_| {
                Status::invalid_argument(format!("input {role}: {named:?} is not name:version"))
            })?,
        ),
        None => (named, 0),
    };
    context
        .registry
        .get(name, version)
        .map(|(_, dir)| dir)
        .map_err(|_| Status::not_found(format!("the registry has no {named:?} model ({role})")))
}

fn publish(context: &JobContext, name: &str, dir: &std::path::Path) -> Result<String, String> {
    let v = context
        .registry
        .publish_dir(name, dir)
        .map_err(|e| e.to_string())?;
    Ok(format!("{}:{}", v.name, v.version))
}

async fn run_pretrain(
    config: PretrainConfig,
    request: &JobRequest,
    context: &JobContext,
    job: &JobHandle,
) -> JobResult {
    let dir = scratch()?;
    let out = dir.path().to_owned();
    let metrics = tokio::task::block_in_place(|| -> Result<BTreeMap<String, f64>, BoxError> {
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
        let features = Features {
            layout: InputLayout::Grid,
            len: config.grid.feature_len(),
            grid: config.grid,
        };
        save_policy(
            &out,
            &r.net,
            features,
            serde_json::to_value(&config)?,
            metrics.clone(),
        )?;
        Ok(metrics)
    })?;
    finish(context, request, job, dir.path(), metrics)
}

/// Publishes the trained model unless the job was cancelled.
fn finish(
    context: &JobContext,
    request: &JobRequest,
    job: &JobHandle,
    dir: &std::path::Path,
    metrics: BTreeMap<String, f64>,
) -> JobResult {
    if job.is_cancelled() {
        return Ok(Outcome::default());
    }
    Ok(Outcome {
        model_version: publish(context, &request.publish_as, dir)?,
        metrics,
    })
}

fn orchestrator(context: &JobContext) -> Result<Channel, String> {
    context
        .orchestrator
        .clone()
        .ok_or_else(|| "this trainer has no orchestrator to read recorded trials from".to_owned())
}

/// Recorded steps of trials (`trial_ids`, or every ended trial of `kind`),
/// pulled from the datastore over gRPC.
///
/// # Errors
/// The datastore's status; FAILED_PRECONDITION when there is nothing to pull.
pub async fn pull_records(
    channel: Channel,
    trial_ids: &[String],
    kind: TrialKind,
) -> Result<Vec<StepRecord>, Status> {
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
        return Err(Status::failed_precondition(
            "no recorded trials to learn from",
        ));
    }
    let human_of = |id: &str| {
        listed
            .iter()
            .find(|t| t.id == id)
            .map(|t| t.human.clone())
            .unwrap_or_default()
    };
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
            human: human_of(&step.trial_id),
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

fn grid_of(policy: &Policy) -> GridConfig {
    policy.manifest().features.grid
}

async fn run_cvae(
    config: CvaeConfig,
    request: &JobRequest,
    context: &JobContext,
    job: &JobHandle,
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
    let out = dir.path().to_owned();
    let metrics = tokio::task::block_in_place(|| -> Result<BTreeMap<String, f64>, BoxError> {
        let mut surrogate = Policy::load(&surrogate_dir)?;
        let grid = grid_of(&surrogate);
        let windows = build_windows(&grid, &records, &mut surrogate)?;
        let mut trained = train_cvae(&grid, &windows, &config, |epoch, train, val| {
            job.report(JobProgress {
                step: epoch as u64,
                total_steps: epochs,
                loss: val,
                mean_reward: train,
                ..JobProgress::default()
            });
        })?;
        let probes = ProbeReport::new(&mut trained, &windows, "expert");
        let mut m = metrics(&trained, &probes);
        m.insert("trials".to_owned(), trial_count as f64);
        m.insert("windows".to_owned(), windows.len() as f64);
        let training =
            serde_json::json!({ "stage": "cvae", "config": config, "trials": trial_count });
        trained.cvae.save(&out, &grid, training, m.clone())?;
        Ok(m)
    })?;
    finish(context, request, job, dir.path(), metrics)
}

async fn run_shared(
    mut config: SharedConfig,
    request: &JobRequest,
    context: &JobContext,
    job: &JobHandle,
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
    let out = dir.path().to_owned();
    let metrics = tokio::task::block_in_place(|| -> Result<BTreeMap<String, f64>, BoxError> {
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
            |p, _| {
                job.report(progress_of(p));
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
        let features = Features {
            layout: InputLayout::Assist,
            len: shared_inputs(&grid),
            grid,
        };
        save_policy(
            &out,
            &trained.net,
            features,
            serde_json::to_value(&config)?,
            m.clone(),
        )?;
        Ok(m)
    })?;
    finish(context, request, job, dir.path(), metrics)
}

/// Stage IV: test trials launched on the orchestrator, watched to the end.
async fn run_eval(config: EvalConfig, context: &JobContext, job: &JobHandle) -> JobResult {
    let channel = orchestrator(context)?;
    let total = (config.tests * config.humans.len()) as u64;
    let mut metrics = BTreeMap::new();
    let mut done = 0u64;
    let mut version = String::new();
    for &human in &config.humans {
        let preset = preset_to_wire(human);
        let mut tests = Vec::new();
        for i in 0..config.tests {
            let spec = v1::TrialSpec {
                seed: Some(config.seed + i as u64),
                human: Some(v1::HumanSpec {
                    kind: Some(v1::human_spec::Kind::Preset(preset as i32)),
                }),
                agent: Some(v1::AgentSpec {
                    kind: Some(v1::agent_spec::Kind::ModelVersion(
                        config.model_version.clone(),
                    )),
                }),
                record: config.record,
                labels: [("job".to_owned(), job.job().id)].into_iter().collect(),
                ..v1::TrialSpec::default()
            };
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
    })
}

/// A test trial started on the orchestrator and watched to its end: the
/// trial, its metrics, and its follow counts against the exact planner
/// (`None` when its layout cannot be planned).
async fn test_trial(
    channel: Channel,
    spec: v1::TrialSpec,
) -> Result<(v1::Trial, v1::EpisodeMetrics, Option<FollowCounts>), Status> {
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
            Some(trial_event::Kind::Step(step)) => steps.push(played_step(&step)),
            Some(trial_event::Kind::Ended(t)) => {
                let m = t.metrics.unwrap_or_default();
                let counts = start_world(&t).and_then(|w| trial_follow_counts(&w, &steps));
                return Ok((t, m, counts));
            }
            None => {}
        }
    }
    Err(Status::data_loss(format!(
        "trial {} ended without its metrics",
        trial.id
    )))
}

/// The world a trial started from, if its grid and layout are well formed.
fn start_world(trial: &v1::Trial) -> Option<GridWorld> {
    let grid = grid_from_wire(trial.spec.as_ref()?.grid.as_ref()).ok()?;
    let trees = trial.layout.as_ref()?.trees.iter();
    let trees = trees
        .map(|&t| u8::try_from(t).ok())
        .collect::<Option<Vec<u8>>>()?;
    let layout = Layout::from_flat(&grid, trees).ok()?;
    Some(GridWorld::new(grid, &layout))
}

/// What the follow counts need of a streamed step.
fn played_step(step: &v1::Step) -> PlayedStep {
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

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use tonic::Code;

    use super::*;
    use tandem_registry::Registry;

    fn request(inputs: &[(&str, &str)]) -> Result<JobRequest, Status> {
        JobRequest::from_proto(&v1::StartJobRequest {
            stage: Stage::Shared as i32,
            inputs: inputs
                .iter()
                .map(|&(k, v)| (k.to_owned(), v.to_owned()))
                .collect(),
            ..v1::StartJobRequest::default()
        })
    }

    fn publish(registry: &Registry, name: &str) {
        let asset = |f: &str| {
            std::fs::read(
                std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../models/assets/cvae")
                    .join(f),
            )
            .unwrap()
        };
        let manifest = String::from_utf8(asset("manifest.json")).unwrap();
        registry
            .publish(name, &manifest, &asset("model.safetensors"))
            .unwrap();
    }

    #[test]
    fn inputs_name_the_models_a_job_builds_on() {
        let unknown = request(&[("surrogate", "pretrain")]).unwrap_err();
        assert_eq!(unknown.code(), Code::InvalidArgument, "{unknown}");

        let dir = tempfile::tempdir().unwrap();
        let registry = Arc::new(Registry::open(dir.path()).unwrap());
        for name in ["cvae", "cvae", "cvae-expert", "cvae"] {
            publish(&registry, name);
        }
        let context = JobContext {
            registry: Arc::clone(&registry),
            orchestrator: None,
        };
        let dir_of = |name: &str, version: u32| registry.get(name, version).unwrap().1;
        // Left out: the latest of the role's own name.
        let r = request(&[]).unwrap();
        assert_eq!(input(&context, &r, "cvae").unwrap(), dir_of("cvae", 3));
        // A name: its latest; name:version: that version.
        let r = request(&[("cvae", "cvae-expert")]).unwrap();
        assert_eq!(
            input(&context, &r, "cvae").unwrap(),
            dir_of("cvae-expert", 1)
        );
        let r = request(&[("cvae", "cvae:2")]).unwrap();
        assert_eq!(input(&context, &r, "cvae").unwrap(), dir_of("cvae", 2));
        let missing = request(&[("cvae", "cvae:9")]).unwrap();
        let err = input(&context, &missing, "cvae").unwrap_err();
        assert_eq!(err.code(), Code::NotFound, "{err}");
        let bad = request(&[("cvae", "cvae:two")]).unwrap();
        let err = input(&context, &bad, "cvae").unwrap_err();
        assert_eq!(err.code(), Code::InvalidArgument, "{err}");
    }
}
