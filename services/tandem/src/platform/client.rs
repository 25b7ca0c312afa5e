//! The researcher's commands, on the same gRPC API any client uses:
//! `tandem trial …`, `tandem data export`, `tandem job …`, `tandem model list`.
//! Output is for people; `--json` prints one JSON object per line instead.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use serde_json::json;
use tandem_env::human::Preset;
use tandem_proto::v1::datastore_client::DatastoreClient;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::trainer_client::TrainerClient;
use tandem_proto::v1::{
    self, CancelJobRequest, GetTrialRequest, ListJobsRequest, ListModelsRequest,
    ListRecordedTrialsRequest, ListTrialsRequest, RetrieveSamplesRequest, Stage, StartJobRequest,
    StartTrialRequest, TerminateTrialRequest, TrialKind, WatchJobRequest, WatchTrialRequest,
    trial_event,
};
use tandem_proto::wire::{json_to_struct, preset_to_wire};
use tokio_stream::StreamExt;
use tonic::transport::Channel;

use super::stack::channel;

/// Where the platform is.
#[derive(Debug, Args)]
pub struct ServerArg {
    /// The Tandem gRPC address (`tandem up`'s, or the orchestrator's).
    #[arg(
        long,
        global = true,
        default_value = "127.0.0.1:50051",
        env = "TANDEM_SERVER"
    )]
    server: String,
    /// One JSON object per line instead of text.
    #[arg(long, global = true)]
    json: bool,
}

impl ServerArg {
    fn channel(&self) -> Result<Channel> {
        channel(&self.server)
    }

    /// The address given.
    pub fn address(&self) -> &str {
        &self.server
    }
}

/// `tandem trial …`.
#[derive(Debug, Subcommand)]
pub enum TrialCommand {
    /// Start a trial.
    Start(StartArgs),
    /// List the orchestrator's trials.
    List {
        /// Only running ones.
        #[arg(long)]
        running: bool,
    },
    /// Stream a trial's steps as they happen, then its metrics.
    Watch {
        /// Trial id.
        id: String,
    },
    /// End a running trial.
    Stop {
        /// Trial id.
        id: String,
    },
    /// Show one trial.
    Get {
        /// Trial id.
        id: String,
    },
}

/// Who the human is, on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum HumanArg {
    /// No human (an autonomous trial).
    None,
    /// A client actor joins with JoinTrial (the browser, or a program).
    Client,
    /// idle(0.2, expert).
    Expert,
    /// idle(0.2, noisy(0.1, expert)).
    LeastNoisy,
    /// idle(0.2, noisy(0.5, expert)).
    Medium,
    /// idle(0.3, random).
    Random,
}

/// Arguments of `tandem trial start`.
#[derive(Debug, Args)]
pub struct StartArgs {
    /// The human.
    #[arg(long, value_enum, default_value = "medium")]
    human: HumanArg,
    /// The operator's name (client humans).
    #[arg(long, default_value = "")]
    name: String,
    /// The agent: `latest`, a model version (`shared:2`, `pretrain`),
    /// `planner`, or `none` (a manual trial).
    #[arg(long, default_value = "latest")]
    agent: String,
    /// Replay the human actions of these recorded trials instead of --human.
    #[arg(long, value_delimiter = ',')]
    replay: Vec<String>,
    /// Weight of R1.
    #[arg(long, default_value_t = 10.0)]
    c1: f64,
    /// Weight of R2.
    #[arg(long, default_value_t = 10.0)]
    c2: f64,
    /// Human override probability (enables override).
    #[arg(long = "override")]
    override_p: Option<f64>,
    /// The unit of R1 in the reward: literal or normalised (R1 / 20); the
    /// platform's default when absent.
    #[arg(long)]
    r1_scale: Option<tandem_env::R1Scale>,
    /// Seed (layout, simulated human, override); random when absent.
    #[arg(long)]
    seed: Option<u64>,
    /// Human timeout in milliseconds (0: wait for the client).
    #[arg(long, default_value_t = 0)]
    timeout_ms: u64,
    /// Do not record the trial in the datastore.
    #[arg(long)]
    no_record: bool,
    /// Free-form label KEY=VALUE; repeat.
    #[arg(long = "label", value_parser = parse_label)]
    labels: Vec<(String, String)>,
    /// Stream the trial's steps until it ends.
    #[arg(long)]
    watch: bool,
}

fn parse_label(s: &str) -> Result<(String, String), String> {
    s.split_once('=')
        .map(|(k, v)| (k.to_owned(), v.to_owned()))
        .ok_or_else(|| format!("{s:?} is not KEY=VALUE"))
}

impl StartArgs {
    fn spec(&self) -> v1::TrialSpec {
        let preset = |p: Preset| Some(v1::human_spec::Kind::Preset(preset_to_wire(p) as i32));
        let human = if self.replay.is_empty() {
            match self.human {
                HumanArg::None => None,
                HumanArg::Client => Some(v1::human_spec::Kind::Client(v1::ClientHuman {
                    name: self.name.clone(),
                })),
                HumanArg::Expert => preset(Preset::Expert),
                HumanArg::LeastNoisy => preset(Preset::LeastNoisy),
                HumanArg::Medium => preset(Preset::Medium),
                HumanArg::Random => preset(Preset::Random),
            }
        } else {
            Some(v1::human_spec::Kind::Replay(v1::ReplayHuman {
                trial_ids: self.replay.clone(),
            }))
        };
        let agent = match self.agent.as_str() {
            "none" => None,
            "planner" => Some(v1::agent_spec::Kind::Planner(true)),
            v => Some(v1::agent_spec::Kind::ModelVersion(v.to_owned())),
        };
        v1::TrialSpec {
            seed: self.seed,
            human: human.map(|k| v1::HumanSpec { kind: Some(k) }),
            agent: agent.map(|k| v1::AgentSpec { kind: Some(k) }),
            assist: Some(v1::AssistSettings {
                c1: self.c1,
                c2: self.c2,
                override_enabled: self.override_p.is_some(),
                override_probability: self.override_p.unwrap_or(0.0),
                r1_scale: tandem_proto::wire::r1_scale_to_wire(self.r1_scale) as i32,
            }),
            human_timeout: (self.timeout_ms > 0).then(|| prost_types::Duration {
                seconds: (self.timeout_ms / 1000) as i64,
                nanos: ((self.timeout_ms % 1000) * 1_000_000) as i32,
            }),
            record: !self.no_record,
            record_suggestion: true,
            labels: self.labels.iter().cloned().collect(),
            ..v1::TrialSpec::default()
        }
    }
}

fn state_name(state: i32) -> &'static str {
    match v1::TrialState::try_from(state) {
        Ok(v1::TrialState::WaitingForHuman) => "waiting-for-human",
        Ok(v1::TrialState::Running) => "running",
        Ok(v1::TrialState::Ended) => "ended",
        _ => "?",
    }
}

fn outcome_name(outcome: i32) -> &'static str {
    match v1::TrialOutcome::try_from(outcome) {
        Ok(v1::TrialOutcome::Goal) => "goal",
        Ok(v1::TrialOutcome::Trapped) => "trapped",
        Ok(v1::TrialOutcome::Truncated) => "truncated",
        Ok(v1::TrialOutcome::Terminated) => "terminated",
        _ => "",
    }
}

fn action_name(a: i32) -> &'static str {
    match v1::Action::try_from(a) {
        Ok(v1::Action::Left) => "left",
        Ok(v1::Action::Right) => "right",
        Ok(v1::Action::Front) => "front",
        Ok(v1::Action::Back) => "back",
        _ => "-",
    }
}

fn event_name(e: i32) -> String {
    v1::Event::try_from(e).map_or("?".to_owned(), |e| {
        e.as_str_name()
            .trim_start_matches("EVENT_")
            .to_ascii_lowercase()
    })
}

fn trial_json(t: &v1::Trial) -> serde_json::Value {
    let m = t.metrics.unwrap_or_default();
    json!({
        "id": t.id,
        "state": state_name(t.state),
        "outcome": outcome_name(t.outcome),
        "steps": t.steps,
        "agent_version": t.agent_version,
        "seed": t.seed,
        "client": t.client,
        "error": t.error,
        "metrics": {
            "steps": m.steps, "ha_interactions": m.ha_interactions,
            "aa_followed": m.aa_followed, "return": m.r#return, "success": m.success,
        },
    })
}

fn step_json(s: &v1::Step) -> serde_json::Value {
    let state = s.state.clone().unwrap_or_default();
    json!({
        "trial_id": s.trial_id,
        "step": s.step,
        "sector": state.sector, "ring": state.ring, "payload": state.payload,
        "s3": state.s3,
        "human_action": tandem_proto::action_index(s.human_action()),
        "agent_action": (s.agent_action != 0).then(|| tandem_proto::action_index(s.agent_action())),
        "executed_action": tandem_proto::action_index(s.executed_action()),
        "overridden": s.overridden,
        "z1": s.z1,
        "r1": s.r1, "r2": s.r2, "reward": s.reward,
        "event": event_name(s.event),
        "terminated": s.terminated, "truncated": s.truncated,
        "time_us": s.time.as_ref().map(tandem_orchestrator::micros),
        "trees": s.trees,
    })
}

fn print_trial(t: &v1::Trial, json: bool) {
    if json {
        println!("{}", trial_json(t));
        return;
    }
    let m = t.metrics.unwrap_or_default();
    println!(
        "{}  {:<17} {:<10} steps {:>3}  return {:>8.1}  success {}  agent {}",
        t.id,
        state_name(t.state),
        outcome_name(t.outcome),
        t.steps,
        m.r#return,
        m.success,
        if t.agent_version.is_empty() {
            "-"
        } else {
            &t.agent_version
        },
    );
    if !t.error.is_empty() {
        println!("  error: {}", t.error);
    }
}

fn print_step(s: &v1::Step, json: bool) {
    if json {
        println!("{}", step_json(s));
        return;
    }
    let state = s.state.clone().unwrap_or_default();
    println!(
        "step {:>3}  at ({},{}) payload {}  human {:<5} agent {:<5} executed {:<5}{}  R1 {:>4}  R2 {:>5.2}  R {:>7.1}  {}",
        s.step,
        state.sector,
        state.ring,
        state.payload,
        action_name(s.human_action),
        action_name(s.agent_action),
        action_name(s.executed_action),
        if s.overridden { " (override)" } else { "" },
        s.r1,
        s.r2,
        s.reward,
        event_name(s.event),
    );
}

async fn watch(client: &mut OrchestratorClient<Channel>, id: &str, json: bool) -> Result<()> {
    let mut events = client
        .watch_trial(WatchTrialRequest { id: id.to_owned() })
        .await?
        .into_inner();
    while let Some(event) = events.next().await {
        match event?.kind {
            Some(trial_event::Kind::Step(s)) => print_step(&s, json),
            Some(trial_event::Kind::Ended(t)) => print_trial(&t, json),
            None => {}
        }
    }
    Ok(())
}

/// Runs a `tandem trial` command.
pub async fn trial(command: &TrialCommand, server: &ServerArg) -> Result<()> {
    let mut client = OrchestratorClient::new(server.channel()?);
    match command {
        TrialCommand::Start(args) => {
            let trial = client
                .start_trial(StartTrialRequest {
                    spec: Some(args.spec()),
                })
                .await?
                .into_inner();
            print_trial(&trial, server.json);
            if args.watch {
                watch(&mut client, &trial.id, server.json).await?;
            }
        }
        TrialCommand::List { running } => {
            let mut token = String::new();
            loop {
                let page = client
                    .list_trials(ListTrialsRequest {
                        state: if *running {
                            v1::TrialState::Running as i32
                        } else {
                            0
                        },
                        page_size: 500,
                        page_token: token.clone(),
                    })
                    .await?
                    .into_inner();
                for t in &page.trials {
                    print_trial(t, server.json);
                }
                if page.next_page_token.is_empty() {
                    break;
                }
                token = page.next_page_token;
            }
        }
        TrialCommand::Watch { id } => watch(&mut client, id, server.json).await?,
        TrialCommand::Stop { id } => {
            let t = client
                .terminate_trial(TerminateTrialRequest { id: id.clone() })
                .await?
                .into_inner();
            print_trial(&t, server.json);
        }
        TrialCommand::Get { id } => {
            let t = client
                .get_trial(GetTrialRequest { id: id.clone() })
                .await?
                .into_inner();
            print_trial(&t, server.json);
        }
    }
    Ok(())
}

/// `tandem data …`.
#[derive(Debug, Subcommand)]
pub enum DataCommand {
    /// Write recorded steps (all trials, or those named) as JSON lines or CSV.
    Export(ExportArgs),
    /// List recorded trials.
    List,
}

/// Export formats.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Format {
    /// One JSON object per step.
    Jsonl,
    /// A header and one row per step.
    Csv,
}

/// Arguments of `tandem data export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Output format.
    #[arg(long, value_enum, default_value = "jsonl")]
    format: Format,
    /// Trials to export (default: every recorded trial).
    #[arg(long, value_delimiter = ',')]
    trial: Vec<String>,
    /// Only trials of this kind.
    #[arg(long, value_parser = ["manual", "shared", "autonomous"])]
    kind: Option<String>,
    /// Only trials of this human (preset or operator name).
    #[arg(long)]
    human: Option<String>,
    /// Output file (default: stdout).
    #[arg(long)]
    out: Option<PathBuf>,
}

const CSV_COLUMNS: [&str; 20] = [
    "trial_id",
    "step",
    "sector",
    "ring",
    "payload",
    "s3",
    "human_action",
    "agent_action",
    "executed_action",
    "overridden",
    "z1",
    "r1",
    "r2",
    "reward",
    "event",
    "terminated",
    "truncated",
    "time_us",
    "trees",
    "human",
];

fn kind_of(name: Option<&str>) -> TrialKind {
    match name {
        Some("manual") => TrialKind::Manual,
        Some("shared") => TrialKind::Shared,
        Some("autonomous") => TrialKind::Autonomous,
        _ => TrialKind::Unspecified,
    }
}

/// Runs a `tandem data` command.
pub async fn data(command: &DataCommand, server: &ServerArg) -> Result<()> {
    let mut client = DatastoreClient::new(server.channel()?);
    let list = |kind: TrialKind, human: Option<String>| ListRecordedTrialsRequest {
        kind: kind as i32,
        human: human.unwrap_or_default(),
        ..ListRecordedTrialsRequest::default()
    };
    match command {
        DataCommand::List => {
            let trials = client
                .list_trials(list(TrialKind::Unspecified, None))
                .await?
                .into_inner()
                .trials;
            for t in trials {
                if server.json {
                    println!(
                        "{}",
                        json!({"id": t.id, "kind": t.kind().as_str_name(), "human": t.human,
                               "agent_version": t.agent_version, "steps": t.steps, "ended": t.ended})
                    );
                } else {
                    println!(
                        "{}  {:<10} human {:<12} agent {:<10} steps {:>3}{}",
                        t.id,
                        t.kind()
                            .as_str_name()
                            .trim_start_matches("TRIAL_KIND_")
                            .to_ascii_lowercase(),
                        t.human,
                        t.agent_version,
                        t.steps,
                        if t.ended { "" } else { "  (not ended)" }
                    );
                }
            }
        }
        DataCommand::Export(args) => {
            let listed = client
                .list_trials(list(kind_of(args.kind.as_deref()), args.human.clone()))
                .await?
                .into_inner()
                .trials;
            let ids: Vec<String> = if args.trial.is_empty() {
                listed.iter().map(|t| t.id.clone()).collect()
            } else {
                args.trial.clone()
            };
            let mut out: Box<dyn Write> = match &args.out {
                Some(path) => Box::new(std::io::BufWriter::new(
                    std::fs::File::create(path)
                        .with_context(|| format!("cannot write {}", path.display()))?,
                )),
                None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
            };
            if ids.is_empty() {
                if let Format::Csv = args.format {
                    writeln!(out, "{}", CSV_COLUMNS.join(","))?;
                }
                out.flush()?;
                return Ok(());
            }
            let human_of = |id: &str| {
                listed
                    .iter()
                    .find(|t| t.id == id)
                    .map(|t| t.human.clone())
                    .unwrap_or_default()
            };
            let mut steps = client
                .retrieve_samples(RetrieveSamplesRequest {
                    trial_ids: ids,
                    follow: false,
                })
                .await?
                .into_inner();
            let mut sink = match args.format {
                Format::Csv => {
                    let mut w = csv::Writer::from_writer(out);
                    w.write_record(CSV_COLUMNS)?;
                    Sink::Csv(Box::new(w))
                }
                Format::Jsonl => Sink::Json(out),
            };
            while let Some(step) = steps.next().await {
                let mut row = step_json(&step?);
                let id = row["trial_id"].as_str().unwrap_or_default().to_owned();
                row["human"] = json!(human_of(&id));
                match &mut sink {
                    Sink::Json(out) => writeln!(out, "{row}")?,
                    Sink::Csv(w) => {
                        let cells: Vec<String> = CSV_COLUMNS
                            .iter()
                            .map(|c| match &row[*c] {
                                serde_json::Value::String(s) => s.clone(),
                                serde_json::Value::Null => String::new(),
                                v => v.to_string(),
                            })
                            .collect();
                        w.write_record(&cells)?;
                    }
                }
            }
            match sink {
                Sink::Json(mut out) => out.flush()?,
                Sink::Csv(mut w) => w.flush()?,
            }
        }
    }
    Ok(())
}

/// Where exported rows go.
enum Sink {
    Json(Box<dyn Write>),
    Csv(Box<csv::Writer<Box<dyn Write>>>),
}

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

fn job_state(state: i32) -> &'static str {
    match v1::JobState::try_from(state) {
        Ok(v1::JobState::Queued) => "queued",
        Ok(v1::JobState::Running) => "running",
        Ok(v1::JobState::Succeeded) => "succeeded",
        Ok(v1::JobState::Failed) => "failed",
        Ok(v1::JobState::Cancelled) => "cancelled",
        _ => "?",
    }
}

fn print_job(j: &v1::Job, json: bool) {
    let metrics: std::collections::BTreeMap<&String, &f64> = j.metrics.iter().collect();
    if json {
        println!(
            "{}",
            json!({"id": j.id, "stage": j.stage().as_str_name(), "state": job_state(j.state),
                   "model_version": j.model_version, "error": j.error, "metrics": metrics})
        );
    } else {
        println!(
            "{}  {:<14} {:<10} {}{}",
            j.id,
            j.stage()
                .as_str_name()
                .trim_start_matches("STAGE_")
                .to_ascii_lowercase(),
            job_state(j.state),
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

async fn watch_job(client: &mut TrainerClient<Channel>, id: &str, json: bool) -> Result<()> {
    let mut progress = client
        .watch_job(WatchJobRequest { id: id.to_owned() })
        .await?
        .into_inner();
    while let Some(p) = progress.next().await {
        let p = p?;
        if json {
            println!(
                "{}",
                json!({"job_id": p.job_id, "step": p.step, "total_steps": p.total_steps,
                       "mean_reward": p.mean_reward, "spr": p.spr, "loss": p.loss,
                       "state": job_state(p.state)})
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

/// Runs `tandem model list`.
pub async fn models(name: &str, server: &ServerArg) -> Result<()> {
    let mut client = ModelRegistryClient::new(server.channel()?);
    let versions = client
        .list(ListModelsRequest {
            name: name.to_owned(),
        })
        .await?
        .into_inner()
        .versions;
    for v in versions {
        if server.json {
            println!(
                "{}",
                json!({"name": v.name, "version": v.version, "kind": v.kind, "size_bytes": v.size_bytes,
                       "created_us": v.created.as_ref().map(tandem_orchestrator::micros)})
            );
        } else {
            println!(
                "{}:{}  {:<7} {:>8} bytes",
                v.name, v.version, v.kind, v.size_bytes
            );
        }
    }
    Ok(())
}
