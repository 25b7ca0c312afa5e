//! `tandem trial …`: start, list, watch, stop and get trials.

use std::time::Duration;

use anyhow::Result;
use clap::{Args, Subcommand, ValueEnum};
use tandem_env::human::Preset;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::{
    self, GetTrialRequest, ListTrialsRequest, StartTrialRequest, TerminateTrialRequest,
    WatchTrialRequest, trial_event,
};
use tandem_serving::auth::AuthChannel;
use tandem_wire::trial::{AgentSource, HumanSource, LATEST, TrialRequest};
use tokio_stream::StreamExt;

use super::ServerArg;
use super::rows::{StepRow, TrialRow};
use tandem_proto::names::name_of;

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

/// What stands in for the agent while it cannot be reached.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FallbackArg {
    /// The human's proposal; hold position without one.
    Human,
    /// Hold position.
    Hold,
    /// The exact planner.
    Planner,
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
    #[arg(long, default_value = LATEST)]
    agent: String,
    /// How a model agent acts on its policy: `guarded` (never a blocked
    /// action again, the least-tried way out of a cell it comes back to),
    /// `blocked`, or `greedy` (the paper's argmax).
    #[arg(long, default_value = "guarded")]
    agent_rule: tandem_env::GuardRule,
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
    /// What stands in for the agent while it cannot be reached (the steps
    /// are recorded degraded).
    #[arg(long, value_enum, default_value = "human")]
    fallback: FallbackArg,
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
        let human = if self.replay.is_empty() {
            match self.human {
                HumanArg::None => HumanSource::None,
                HumanArg::Client => HumanSource::Client(self.name.clone()),
                HumanArg::Expert => HumanSource::Preset(Preset::Expert),
                HumanArg::LeastNoisy => HumanSource::Preset(Preset::LeastNoisy),
                HumanArg::Medium => HumanSource::Preset(Preset::Medium),
                HumanArg::Random => HumanSource::Preset(Preset::Random),
            }
        } else {
            HumanSource::Replay(self.replay.clone())
        };
        let agent =
            AgentSource::named(&self.agent).unwrap_or_else(|| AgentSource::default_for(&human));
        TrialRequest::new(&human, &agent)
            .rule(self.agent_rule)
            .seed(self.seed)
            .assist(Some(v1::AssistSettings {
                c1: self.c1,
                c2: self.c2,
                override_enabled: self.override_p.is_some(),
                override_probability: self.override_p.unwrap_or(0.0),
                r1_scale: tandem_wire::r1_scale_to_wire(self.r1_scale) as i32,
            }))
            .lockstep((self.timeout_ms > 0).then(|| Duration::from_millis(self.timeout_ms)))
            .record(!self.no_record)
            .record_suggestion(true)
            .labels(self.labels.iter().cloned())
            .fallback(match self.fallback {
                FallbackArg::Human => v1::Fallback::Human,
                FallbackArg::Hold => v1::Fallback::Hold,
                FallbackArg::Planner => v1::Fallback::Planner,
            })
            .build()
    }
}

fn print_trial(t: &v1::Trial, json: bool) {
    if json {
        println!("{}", serde_json::json!(TrialRow::new(t)));
        return;
    }
    let m = t.metrics.unwrap_or_default();
    println!(
        "{}  {:<17} {:<10} steps {:>3}  return {:>8.1}  success {}  agent {}",
        t.id,
        name_of::<v1::TrialState>(t.state),
        name_of::<v1::TrialOutcome>(t.outcome),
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

/// An action's name, `-` for none.
fn action(a: i32) -> String {
    let name = name_of::<v1::Action>(a);
    if name.is_empty() {
        "-".to_owned()
    } else {
        name
    }
}

fn print_step(s: &v1::Step, json: bool) {
    if json {
        println!("{}", serde_json::json!(StepRow::new(s, "", |l| l)));
        return;
    }
    let state = s.state.clone().unwrap_or_default();
    println!(
        "step {:>3}  at ({},{}) payload {}  human {:<5} agent {:<5} executed {:<5}{}  R1 {:>4}  R2 {:>5.2}  R {:>7.1}  {}",
        s.step,
        state.sector,
        state.ring,
        state.payload,
        action(s.human_action),
        action(s.agent_action),
        action(s.executed_action),
        if s.overridden { " (override)" } else { "" },
        s.r1,
        s.r2,
        s.reward,
        name_of::<v1::Event>(s.event),
    );
}

async fn watch(client: &mut OrchestratorClient<AuthChannel>, id: &str, json: bool) -> Result<()> {
    let mut events = client
        .watch_trial(WatchTrialRequest { id: id.to_owned() })
        .await?
        .into_inner();
    while let Some(event) = events.next().await {
        match event?.kind {
            Some(trial_event::Kind::Step(s)) => print_step(&s, json),
            Some(trial_event::Kind::Ended(t)) => print_trial(&t, json),
            // How far the datastore has it: the end says it all.
            Some(trial_event::Kind::Durable(_)) | None => {}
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
        TrialCommand::Stop { id } | TrialCommand::Get { id } => {
            let id = id.clone();
            let t = if matches!(command, TrialCommand::Stop { .. }) {
                client.terminate_trial(TerminateTrialRequest { id }).await?
            } else {
                client.get_trial(GetTrialRequest { id }).await?
            };
            print_trial(&t.into_inner(), server.json);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        start: StartArgs,
    }

    fn spec(args: &[&str]) -> v1::TrialSpec {
        let args = std::iter::once("start").chain(args.iter().copied());
        Cli::try_parse_from(args).unwrap().start.spec()
    }

    #[test]
    fn the_fallback_goes_into_the_spec() {
        assert_eq!(spec(&[]).fallback, v1::Fallback::Human as i32);
        assert_eq!(
            spec(&["--fallback", "planner"]).fallback,
            v1::Fallback::Planner as i32
        );
        assert_eq!(
            spec(&["--fallback", "hold"]).fallback,
            v1::Fallback::Hold as i32
        );
        assert!(Cli::try_parse_from(["start", "--fallback", "agent"]).is_err());
    }

    #[test]
    fn the_agent_is_the_one_named() {
        let kind = |args: &[&str]| spec(args).agent.and_then(|a| a.kind);
        let version = |v: &str| Some(v1::agent_spec::Kind::ModelVersion(v.into()));
        assert_eq!(kind(&[]), version("latest"));
        assert_eq!(kind(&["--agent", "shared:2"]), version("shared:2"));
        assert_eq!(
            kind(&["--agent", "planner"]),
            Some(v1::agent_spec::Kind::Planner(true))
        );
        assert_eq!(kind(&["--agent", "none"]), None);
        let greedy = spec(&["--agent", "pretrain", "--agent-rule", "greedy"]);
        assert_eq!(greedy.agent.unwrap().rule, v1::AgentRule::Greedy as i32);
        let replay = spec(&["--replay", "a,b"]).human.and_then(|h| h.kind);
        assert_eq!(
            replay,
            Some(v1::human_spec::Kind::Replay(v1::ReplayHuman {
                trial_ids: vec!["a".into(), "b".into()]
            }))
        );
    }
}
