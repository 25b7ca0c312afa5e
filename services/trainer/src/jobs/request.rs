//! A job request: the stage's settings parsed from `StartJobRequest`,
//! checked before the job is queued.

use std::collections::BTreeMap;

use serde::Deserialize;
use tandem_env::human::Preset;
use tandem_proto::v1::{self, Stage};
use tandem_proto::wire::struct_to_json;
use tonic::Status;

use crate::cvae::CvaeConfig;
use crate::pretrain::PretrainConfig;
use crate::shared::SharedConfig;
use tandem_proto::names::name;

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
) -> Result<T, Status> {
    serde_json::from_value(config)
        .map_err(|e| Status::invalid_argument(format!("{} job config: {e}", name(stage))))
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
