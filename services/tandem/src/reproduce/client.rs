//! The reproduction's side of the platform: every stage is a trainer job
//! started and watched over gRPC, Stage II's trials are simulated trials on
//! the orchestrator, recorded in its datastore, and every model the report
//! analyses is fetched back from the registry.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use tandem_env::human::Preset;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::trainer_client::TrainerClient;
use tandem_proto::v1::{
    self, Job, JobProgress, JobState, ListJobsRequest, Stage, StartJobRequest, TrialKind,
    WatchJobRequest,
};
use tandem_registry::fetch;
use tandem_serving::auth::AuthChannel;
use tandem_trainer::jobs::pull_records;
use tandem_trainer::record::StepRecord;
use tandem_wire::json_to_struct;
use tandem_wire::trial::{AgentSource, HumanSource, TrialRequest};
use tokio_stream::StreamExt;

/// How many simulated trials run at once while Stage II records.
const RECORDING_CONCURRENCY: usize = 16;

/// A job that ran to its end: the job as the trainer lists it and every
/// progress report it streamed.
#[derive(Debug, Clone)]
pub struct FinishedJob {
    /// The trainer's record (state, published version, final metrics).
    pub job: Job,
    /// Progress after every update.
    pub curve: Vec<JobProgress>,
}

impl FinishedJob {
    /// A final metric, NaN when the job did not report it.
    pub fn metric(&self, key: &str) -> f64 {
        self.job.metrics.get(key).copied().unwrap_or(f64::NAN)
    }
}

/// What a job is asked to do.
pub struct JobSpec<'a> {
    /// The stage.
    pub stage: Stage,
    /// Its settings (the trainer's configuration JSON).
    pub config: serde_json::Value,
    /// Recorded trials it learns from.
    pub trial_ids: &'a [String],
    /// The name it publishes under.
    pub publish_as: &'a str,
    /// The model versions it builds on, by role.
    pub inputs: &'a [(&'a str, &'a str)],
}

/// A client of one platform address.
#[derive(Clone)]
pub struct Platform {
    channel: AuthChannel,
    cache: PathBuf,
}

impl Platform {
    /// A client of the platform on `channel`; fetched models go to `cache`.
    pub fn new(channel: AuthChannel, cache: &Path) -> Self {
        Self {
            channel,
            cache: cache.to_owned(),
        }
    }

    /// Starts a job and watches it to its end.
    ///
    /// # Errors
    /// The trainer's status, or the job's own error if it did not succeed.
    pub async fn run_job(&self, spec: JobSpec<'_>) -> Result<FinishedJob> {
        let mut trainer = TrainerClient::new(self.channel.clone());
        let config = json_to_struct(spec.config.clone())
            .with_context(|| format!("job config {} is not a JSON object", spec.config))?;
        let job = trainer
            .start_job(StartJobRequest {
                stage: spec.stage as i32,
                config: Some(config),
                trial_ids: spec.trial_ids.to_vec(),
                publish_as: spec.publish_as.to_owned(),
                inputs: spec
                    .inputs
                    .iter()
                    .map(|&(role, name)| (role.to_owned(), name.to_owned()))
                    .collect::<HashMap<_, _>>(),
            })
            .await
            .context("starting a training job")?
            .into_inner();
        let mut stream = trainer
            .watch_job(WatchJobRequest { id: job.id.clone() })
            .await?
            .into_inner();
        let mut curve = Vec::new();
        while let Some(p) = stream.next().await {
            let p = p?;
            // The stream's last message carries the final state, no figures.
            if !tandem_trainer::jobs::terminal(p.state()) {
                curve.push(p);
            }
        }
        let ended = trainer
            .list_jobs(ListJobsRequest {})
            .await?
            .into_inner()
            .jobs
            .into_iter()
            .find(|j| j.id == job.id)
            .with_context(|| format!("the trainer no longer lists job {}", job.id))?;
        if ended.state() != JobState::Succeeded {
            bail!(
                "job {} ({}) ended {:?}: {}",
                ended.id,
                spec.publish_as,
                ended.state(),
                ended.error
            );
        }
        Ok(FinishedJob { job: ended, curve })
    }

    /// Runs `episodes` manual trials of the simulated `human` (seeds
    /// `seed`, `seed + 1`, …), recorded, each watched to its end; their ids.
    ///
    /// # Errors
    /// The orchestrator's status.
    pub async fn record_trials(
        &self,
        human: Preset,
        episodes: usize,
        seed: u64,
        label: &str,
    ) -> Result<Vec<String>> {
        let mut ids = Vec::with_capacity(episodes);
        let seeds: Vec<u64> = (0..episodes as u64).map(|i| seed + i).collect();
        for chunk in seeds.chunks(RECORDING_CONCURRENCY) {
            let trials = chunk.iter().map(|&s| self.recorded_trial(human, s, label));
            for id in futures_util::future::try_join_all(trials).await? {
                ids.push(id);
            }
        }
        Ok(ids)
    }

    async fn recorded_trial(&self, human: Preset, seed: u64, label: &str) -> Result<String> {
        let spec = TrialRequest::new(&HumanSource::Preset(human), &AgentSource::None)
            .seed(Some(seed))
            .record(true)
            .label("reproduce", label)
            .build();
        let (trial, _) = tandem_trainer::jobs::run_trial(self.channel.clone(), spec)
            .await
            .context("a Stage II trial")?;
        Ok(trial.id)
    }

    /// The recorded steps of `trial_ids`, from the datastore.
    ///
    /// # Errors
    /// The datastore's status.
    pub async fn records(&self, trial_ids: &[String]) -> Result<Vec<StepRecord>> {
        Ok(pull_records(self.channel.clone(), trial_ids, TrialKind::Unspecified).await?)
    }

    /// Fetches a published `name:version` from the registry.
    ///
    /// # Errors
    /// The registry's status, or a version label that is not `name:version`.
    pub async fn fetch(&self, label: &str) -> Result<PathBuf> {
        let (name, version) = split_label(label)?;
        let mut client = ModelRegistryClient::new(self.channel.clone());
        fetch(&mut client, name, version, &self.cache)
            .await
            .with_context(|| format!("fetching {label} from the registry"))
    }

    /// Makes `label` (`name:version`) its name's live version, whatever the
    /// gate says (forced, so the version's history records it): a seed's
    /// Stage IV is served that seed's models.
    ///
    /// # Errors
    /// The registry's status (an admin's call on a platform with tokens).
    pub async fn promote(&self, label: &str) -> Result<()> {
        let (name, version) = split_label(label)?;
        ModelRegistryClient::new(self.channel.clone())
            .promote(v1::PromoteRequest {
                name: name.to_owned(),
                version,
                force: true,
            })
            .await
            .with_context(|| format!("promoting {label}"))?;
        Ok(())
    }

    /// Waits until the encoder serves `label` (it follows the registry).
    ///
    /// # Errors
    /// If it does not within a minute.
    pub async fn await_encoder(&self, label: &str) -> Result<()> {
        let mut client = v1::encoder_client::EncoderClient::new(self.channel.clone());
        let deadline = tokio::time::Instant::now() + std::time::Duration::from_secs(60);
        loop {
            if let Ok(info) = client.info(v1::InfoRequest {}).await {
                if info.into_inner().version == label {
                    return Ok(());
                }
            }
            if tokio::time::Instant::now() > deadline {
                bail!("the encoder did not pick up {label} within a minute");
            }
            tokio::time::sleep(std::time::Duration::from_millis(100)).await;
        }
    }
}

/// `name:version` split.
fn split_label(label: &str) -> Result<(&str, u32)> {
    match tandem_registry::split_label(label) {
        Some((name, Some(version))) => Ok((name, version)),
        _ => bail!("{label:?} is not a model version name:version"),
    }
}
