//! A job request: the stage's settings parsed from `StartJobRequest`,
//! checked before the job is queued.

use std::collections::BTreeMap;

use serde::Deserialize;
use tandem_env::human::Preset;
use tandem_proto::v1::{self, Stage};
use tandem_wire::struct_to_json;

use crate::cvae::CvaeConfig;
use crate::ppo::PpoConfig;
use crate::pretrain::PretrainConfig;
use crate::shared::SharedConfig;
use tandem_proto::names::name;
use tandem_serving::limits::{LimitError, name as bounded};

/// A `StartJob` request that cannot run (INVALID_ARGUMENT on the wire,
/// `super::status`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RequestError {
    /// A setting that makes no sense, said in words.
    #[error("{0}")]
    Invalid(String),
    /// A name or list past its limit.
    #[error(transparent)]
    Limit(#[from] LimitError),
}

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
    pub(super) settings: Settings,
    pub(super) trial_ids: Vec<String>,
    pub(super) publish_as: String,
    pub(super) inputs: BTreeMap<String, String>,
}

/// The roles a job's `inputs` may name.
pub(super) const INPUT_ROLES: [&str; 2] = ["pretrain", "cvae"];

/// Most tests an evaluation plays per human (the paper's Stage IV is 10).
pub const MAX_EVAL_TESTS: usize = 10_000;
/// Most recorded trials one job trains on.
pub const MAX_TRIAL_IDS: usize = 100_000;

#[derive(Debug, Clone)]
pub(super) enum Settings {
    Pretrain(Box<PretrainConfig>),
    Cvae(CvaeConfig),
    Shared(Box<SharedConfig>),
    Eval(EvalConfig),
}

fn parse<T: for<'de> Deserialize<'de>>(
    config: serde_json::Value,
    stage: Stage,
) -> Result<T, RequestError> {
    serde_json::from_value(config)
        .map_err(|e| RequestError::Invalid(format!("{} job config: {e}", name(stage))))
}

/// The most environment steps one job may ask for (a thousand times the
/// paper's Stage I budget): a larger number would hold the job queue for days.
pub const MAX_JOB_STEPS: u64 = 1_000_000_000;

/// A training run takes between 1 and [`MAX_JOB_STEPS`] steps with PPO
/// settings it can run.
fn runnable(steps: u64, ppo: &PpoConfig) -> Result<(), RequestError> {
    if steps == 0 || steps > MAX_JOB_STEPS {
        return Err(RequestError::Invalid(format!(
            "steps must be between 1 and {MAX_JOB_STEPS}, not {steps}"
        )));
    }
    ppo.validate()
        .map_err(|e| RequestError::Invalid(e.to_string()))
}

/// The settings of a `stage` job from its `config`, checked.
fn settings(stage: Stage, config: serde_json::Value) -> Result<Settings, RequestError> {
    Ok(match stage {
        Stage::Pretrain => {
            let c: PretrainConfig = parse(config, stage)?;
            c.grid
                .validate()
                .map_err(|e| RequestError::Invalid(format!("grid: {e}")))?;
            runnable(c.steps, &c.ppo)?;
            c.timing()
                .map_err(|e| RequestError::Invalid(e.to_string()))?;
            Settings::Pretrain(Box::new(c))
        }
        Stage::Cvae => Settings::Cvae(parse(config, stage)?),
        Stage::Shared => {
            let c: SharedConfig = parse(config, stage)?;
            c.check()
                .map_err(|e| RequestError::Invalid(e.to_string()))?;
            runnable(c.steps, &c.ppo)?;
            Settings::Shared(Box::new(c))
        }
        Stage::Eval => {
            let c: EvalConfig = parse(config, stage)?;
            if c.tests == 0 || c.tests > MAX_EVAL_TESTS || c.humans.is_empty() {
                return Err(RequestError::Invalid(format!(
                    "eval needs tests from 1 to {MAX_EVAL_TESTS} and at least one human"
                )));
            }
            bounded("model_version", &c.model_version)?;
            Settings::Eval(c)
        }
        Stage::Unspecified => unreachable!("refused before the settings are read"),
    })
}

/// The name a `stage` job publishes as: `asked`, or the stage's own.
fn publish_as(stage: Stage, asked: &str) -> Result<String, RequestError> {
    let name = match (asked, stage) {
        ("", Stage::Pretrain) => "pretrain",
        ("", Stage::Cvae) => "cvae",
        ("", _) => "shared",
        (asked, _) => asked,
    };
    if !tandem_registry::valid_name(name) {
        return Err(RequestError::Invalid(format!(
            "publish_as ({} bytes) is not a model name: 1 to 64 of a-z, 0-9, '-', '_'",
            name.len()
        )));
    }
    Ok(name.to_owned())
}

/// Checks the request's inputs (known roles, bounded versions) and trial
/// ids (how many, each bounded).
fn check_sources(r: &v1::StartJobRequest) -> Result<(), RequestError> {
    if let Some(role) = r.inputs.keys().find(|k| !INPUT_ROLES.contains(&k.as_str())) {
        bounded("an input's role", role)?;
        return Err(RequestError::Invalid(format!(
            "input {role:?} is not one of {INPUT_ROLES:?}"
        )));
    }
    for version in r.inputs.values() {
        bounded("an input's model version", version)?;
    }
    if r.trial_ids.len() > MAX_TRIAL_IDS {
        return Err(RequestError::Invalid(format!(
            "{} trial ids; a job trains on at most {MAX_TRIAL_IDS}",
            r.trial_ids.len()
        )));
    }
    for id in &r.trial_ids {
        bounded("a trial id", id)?;
    }
    Ok(())
}

impl JobRequest {
    /// Validates a `StartJob` request.
    ///
    /// # Errors
    /// A [`RequestError`] naming what is wrong.
    pub fn from_proto(r: &v1::StartJobRequest) -> Result<Self, RequestError> {
        let stage = Stage::try_from(r.stage)
            .ok()
            .filter(|s| *s != Stage::Unspecified)
            .ok_or_else(|| {
                RequestError::Invalid(format!(
                    "stage {} is not one of 1 pretrain, 2 cvae, 3 shared, 4 eval",
                    r.stage
                ))
            })?;
        let config = r
            .config
            .as_ref()
            .map_or(serde_json::json!({}), struct_to_json);
        let settings = settings(stage, config)?;
        let publish_as = publish_as(stage, &r.publish_as)?;
        check_sources(r)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use tandem_wire::json_to_struct;

    fn request(stage: Stage, config: serde_json::Value) -> v1::StartJobRequest {
        v1::StartJobRequest {
            stage: stage as i32,
            config: json_to_struct(config),
            ..v1::StartJobRequest::default()
        }
    }

    /// Issue 33, finding 5: a 1 MB `publish_as` and an eval of 1e9 tests
    /// were queued. Every string field a job names has a bound, said
    /// without echoing the value, and so has an evaluation's size.
    #[test]
    fn oversized_fields_are_refused_without_echoing_them() {
        let huge = "x".repeat(1 << 20);
        let mut named = request(Stage::Pretrain, serde_json::json!({}));
        named.publish_as = huge.clone();
        let mut input = request(Stage::Shared, serde_json::json!({}));
        input.inputs.insert("pretrain".into(), huge.clone());
        let mut trial = request(Stage::Cvae, serde_json::json!({}));
        trial.trial_ids = vec![huge.clone()];
        let mut many = request(Stage::Cvae, serde_json::json!({}));
        many.trial_ids = vec!["t".to_owned(); MAX_TRIAL_IDS + 1];
        let tests = request(Stage::Eval, serde_json::json!({"tests": 1_000_000_000u64}));
        let version = request(Stage::Eval, serde_json::json!({"model_version": huge}));
        for (r, words) in [
            (named, "publish_as (1048576 bytes) is not a model name"),
            (input, "an input's model version is 1048576 bytes"),
            (trial, "a trial id is 1048576 bytes"),
            (many, "100001 trial ids"),
            (tests, "tests from 1 to 10000"),
            (version, "model_version is 1048576 bytes"),
        ] {
            // A `RequestError`: INVALID_ARGUMENT on the wire (status.rs).
            let e = JobRequest::from_proto(&r).unwrap_err().to_string();
            assert!(e.contains(words), "{words}: {e}");
            assert!(e.len() < 200, "{words}: the value is echoed");
        }
        let mut fine = request(Stage::Pretrain, serde_json::json!({}));
        fine.publish_as = "pretrain-b".into();
        fine.trial_ids = vec!["t".to_owned(); MAX_TRIAL_IDS];
        assert!(JobRequest::from_proto(&fine).is_ok());
    }

    /// The semi-MDP discount: accepted for Stage I with a positive unit and
    /// a machine that reaches the grid, refused otherwise, naming why; and
    /// settings PPO cannot run (a zero batch once panicked inside training)
    /// or a step budget that would hold the queue for days.
    #[test]
    fn unrunnable_training_settings_are_refused_naming_the_setting() {
        let timed = serde_json::json!({"ppo": {"discount_by": {"machine_time": {"seconds": 2.0}}}});
        assert!(JobRequest::from_proto(&request(Stage::Pretrain, timed.clone())).is_ok());
        let refused = [
            (Stage::Shared, timed, "Stage I"),
            (
                Stage::Pretrain,
                serde_json::json!({"ppo": {"discount_by": {"machine_time": {"seconds": -1.0}}}}),
                "positive",
            ),
            (
                Stage::Pretrain,
                serde_json::json!({
                    "ppo": {"discount_by": {"machine_time": {"seconds": 2.0}}},
                    "machine": {"region": {"inner_radius": 30.0}}
                }),
                "machine",
            ),
        ];
        let more = [
            (
                Stage::Pretrain,
                serde_json::json!({"ppo": {"batch_size": 0}}),
                "ppo.batch_size",
            ),
            (
                Stage::Shared,
                serde_json::json!({"ppo": {"n_epochs": 0}}),
                "ppo.n_epochs",
            ),
            (
                Stage::Pretrain,
                serde_json::json!({"steps": 1e15}),
                "steps must be between",
            ),
            (
                Stage::Pretrain,
                serde_json::json!({"steps": 0}),
                "steps must be between",
            ),
            (
                Stage::Shared,
                serde_json::json!({"ppo": {"gamma": 1.5}}),
                "ppo.gamma",
            ),
            (
                Stage::Pretrain,
                serde_json::json!({"ppo": {"hidden": []}}),
                "ppo.hidden",
            ),
        ];
        for (stage, config, words) in refused.into_iter().chain(more) {
            let e = JobRequest::from_proto(&request(stage, config))
                .unwrap_err()
                .to_string();
            assert!(e.contains(words), "{words}: {e}");
        }
    }
}
