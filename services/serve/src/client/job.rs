//! `tandem job …`: start, watch, list and cancel training jobs.

use anyhow::{Context, Result, bail};
use clap::{Subcommand, ValueEnum};
use tandem_proto::v1::trainer_client::TrainerClient;
use tandem_proto::v1::{
    self, CancelJobRequest, ListJobsRequest, Stage, StartJobRequest, WatchJobRequest,
};
use tandem_serving::auth::AuthChannel;
use tandem_wire::json_to_struct;
use tokio_stream::StreamExt;

use super::ServerArg;
use tandem_proto::names::name_of;

/// `tandem job …`.
#[derive(Debug, Subcommand)]
pub enum JobCommand {
    /// Start a training job.
    Start {
        /// The stage.
        #[arg(value_enum)]
        stage: StageArg,
        /// Stage settings as JSON (e.g. '{"steps": 200000, "seed": 1}').
        #[arg(long, default_value = "{}")]
        config: String,
        /// Recorded trials to learn from (Stage II; Stage III replay).
        #[arg(long, value_delimiter = ',')]
        trials: Vec<String>,
        /// Publish the model under this name.
        #[arg(long, default_value = "")]
        publish_as: String,
        /// A model the job builds on, ROLE=NAME[:VERSION] with ROLE
        /// `pretrain` or `cvae` (default: the latest of the role's name).
        #[arg(long = "input", value_name = "ROLE=NAME", value_parser = parse_input)]
        inputs: Vec<(String, String)>,
        /// Follow its progress until it ends.
        #[arg(long)]
        watch: bool,
    },
    /// Stream a job's progress until it ends.
    Watch {
        /// Job id.
        id: String,
    },
    /// List jobs.
    List,
    /// Cancel a job.
    Cancel {
        /// Job id.
        id: String,
    },
}

/// The stages, on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum StageArg {
    /// Stage I: PPO on the grid world.
    Pretrain,
    /// Stage II: the cVAE from recorded trials.
    Cvae,
    /// Stage III: PPO on the assist MDP.
    Shared,
    /// Stage IV: test trials against simulated humans.
    Eval,
}

fn print_job(j: &v1::Job, json: bool) {
    let metrics: std::collections::BTreeMap<&String, &f64> = j.metrics.iter().collect();
    if json {
        println!(
            "{}",
            serde_json::json!({"id": j.id, "stage": j.stage().as_str_name(), "state": name_of::<v1::JobState>(j.state),
                   "model_version": j.model_version, "error": j.error, "metrics": metrics})
        );
    } else {
        println!(
            "{}  {:<14} {:<10} {}{}",
            j.id,
            name_of::<Stage>(j.stage),
            name_of::<v1::JobState>(j.state),
            j.model_version,
            if j.error.is_empty() {
                String::new()
            } else {
                format!("  error: {}", j.error)
            }
        );
        for (k, v) in metrics {
            println!("  {k:<24} {v:.4}");
        }
    }
}

async fn watch_job(client: &mut TrainerClient<AuthChannel>, id: &str, json: bool) -> Result<()> {
    let mut progress = client
        .watch_job(WatchJobRequest { id: id.to_owned() })
        .await?
        .into_inner();
    while let Some(p) = progress.next().await {
        let p = p?;
        if json {
            println!(
                "{}",
                serde_json::json!({"job_id": p.job_id, "step": p.step, "total_steps": p.total_steps,
                       "mean_reward": p.mean_reward, "spr": p.spr, "loss": p.loss,
                       "state": name_of::<v1::JobState>(p.state)})
            );
        } else if p.total_steps > 0 {
            println!(
                "{:>9}/{:<9} reward {:>9.2}  spr {:>8.0}  loss {:>9.4}",
                p.step, p.total_steps, p.mean_reward, p.spr, p.loss
            );
        }
    }
    let job = client
        .list_jobs(ListJobsRequest {})
        .await?
        .into_inner()
        .jobs
        .into_iter()
        .find(|j| j.id == id);
    if let Some(job) = job {
        print_job(&job, json);
        if job.state() == v1::JobState::Failed {
            bail!("job {id} failed: {}", job.error);
        }
    }
    Ok(())
}

/// Parses `--input ROLE=NAME`.
fn parse_input(s: &str) -> Result<(String, String), String> {
    s.split_once('=')
        .filter(|(role, name)| !role.is_empty() && !name.is_empty())
        .map(|(role, name)| (role.to_owned(), name.to_owned()))
        .ok_or_else(|| format!("{s:?} is not ROLE=NAME"))
}

/// Runs a `tandem job` command.
pub async fn job(command: &JobCommand, server: &ServerArg) -> Result<()> {
    let mut client = TrainerClient::new(server.channel()?);
    match command {
        JobCommand::Start {
            stage,
            config,
            trials,
            publish_as,
            inputs,
            watch,
        } => {
            let config: serde_json::Value =
                serde_json::from_str(config).context("--config is not JSON")?;
            let stage = match stage {
                StageArg::Pretrain => Stage::Pretrain,
                StageArg::Cvae => Stage::Cvae,
                StageArg::Shared => Stage::Shared,
                StageArg::Eval => Stage::Eval,
            };
            let job = client
                .start_job(StartJobRequest {
                    stage: stage as i32,
                    config: Some(json_to_struct(config.clone()).with_context(|| {
                        format!("--config must be a JSON object, got {config}")
                    })?),
                    trial_ids: trials.clone(),
                    publish_as: publish_as.clone(),
                    inputs: inputs.iter().cloned().collect(),
                })
                .await?
                .into_inner();
            print_job(&job, server.json);
            if *watch {
                watch_job(&mut client, &job.id, server.json).await?;
            }
        }
        JobCommand::Watch { id } => watch_job(&mut client, id, server.json).await?,
        JobCommand::List => {
            for j in client
                .list_jobs(ListJobsRequest {})
                .await?
                .into_inner()
                .jobs
            {
                print_job(&j, server.json);
            }
        }
        JobCommand::Cancel { id } => {
            let j = client
                .cancel_job(CancelJobRequest { id: id.clone() })
                .await?
                .into_inner();
            print_job(&j, server.json);
        }
    }
    Ok(())
}
