//! End-to-end: real `tandem` processes on port 0, driven over gRPC the way
//! a browser gateway, a researcher or a trainer would. Each trial's recorded
//! steps are checked against its own stream.

mod abandon;
mod accounts;
mod auth;
mod bench;
mod browser;
mod browser_access;
mod browser_agent;
mod browser_claim;
mod browser_delete;
mod browser_lab;
mod browser_models;
mod browser_pages;
mod browser_play;
mod browser_research;
mod browser_resume;
mod browser_study;
mod browser_support;
mod config;
mod faults;
mod history;
mod logins;
mod metrics;
mod nemesis;
mod ownership;
mod promotion;
mod replicas;
mod stack;
mod study_logins;
mod support;
mod tls;
mod tour;
mod web;

use std::time::Duration;

use stack::Peers;
use support::{
    Process, assert_same_steps, cli, e2e, eventually, get_trial, metrics_of, model, open_join,
    preset, recorded, recorded_trials, run_job, run_recorded_shared_trial, run_watched, samples,
    shared_spec, socket, terminate, watch, with_platform,
};
use tandem_env::arm::{MachineConfig, Site};
use tandem_env::{GridConfig, GridWorld, Layout, Operation, option_plan, plan};
use tandem_proto::v1::agent_client::AgentClient;
use tandem_proto::v1::datastore_client::DatastoreClient;
use tandem_proto::v1::encoder_client::EncoderClient;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::trainer_client::TrainerClient;
use tandem_proto::v1::{
    self, GetTrialRequest, InfoRequest, JoinTrialRequest, ListRecordedTrialsRequest,
    StartJobRequest, StartTrialRequest, TerminateTrialRequest, join_trial_request,
    join_trial_response,
};
use tandem_serving::auth::{Bearer, authed};
use tempfile::TempDir;
use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tonic::Code;
use tonic::transport::Channel;

const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/assets");

/// The world a trial on the default grid started from.
fn default_world_of(trial: &v1::Trial) -> GridWorld {
    let grid = GridConfig::default();
    let layout = trial.layout.as_ref().expect("a trial reports its layout");
    let trees = layout.trees.iter().map(|&t| t as u8).collect();
    GridWorld::new(grid, &Layout::from_flat(&grid, trees).unwrap())
}

fn client_spec(record: bool) -> v1::TrialSpec {
    v1::TrialSpec {
        seed: Some(11),
        human: Some(v1::HumanSpec {
            kind: Some(v1::human_spec::Kind::Client(v1::ClientHuman {
                name: "ada".into(),
            })),
        }),
        record,
        record_suggestion: true,
        ..v1::TrialSpec::default()
    }
}

fn join(trial_id: &str) -> JoinTrialRequest {
    JoinTrialRequest {
        kind: Some(join_trial_request::Kind::Join(v1::Join {
            trial_id: trial_id.to_owned(),
            name: "ada".into(),
        })),
    }
}

fn act(step: u32, action: i32) -> JoinTrialRequest {
    JoinTrialRequest {
        kind: Some(join_trial_request::Kind::Action(v1::HumanActionFrame {
            step,
            action,
        })),
    }
}

async fn next_frame(
    frames: &mut tonic::Streaming<v1::JoinTrialResponse>,
) -> join_trial_response::Kind {
    tokio::time::timeout(Duration::from_secs(10), frames.next())
        .await
        .expect("a frame within 10 s")
        .expect("the stream is open")
        .expect("a frame, not an error")
        .kind
        .expect("a frame kind")
}

/// A joined client actor plays `n` steps, each a move to the right that the
/// trial answers with its step.
async fn play_right(
    tx: &mpsc::Sender<JoinTrialRequest>,
    frames: &mut tonic::Streaming<v1::JoinTrialResponse>,
    n: usize,
) {
    for _ in 0..n {
        let join_trial_response::Kind::Observation(o) = next_frame(frames).await else {
            panic!("an observation")
        };
        tx.send(act(o.step, v1::Action::Right as i32))
            .await
            .unwrap();
        let join_trial_response::Kind::Step(s) = next_frame(frames).await else {
            panic!("the step")
        };
        assert_eq!(s.step, o.step);
    }
}

/// A real-time trial paced by machine time: after a step the next
/// observation comes no sooner than the step's options took on the crane,
/// times the trial's time scale. A lockstep trial ignores the scale.
#[test]
fn a_real_time_trial_waits_for_the_crane_and_a_lockstep_one_does_not() {
    with_platform(|p| async move {
        let channel = p.channel.clone();
        let mut orchestrator = OrchestratorClient::new(channel.clone());
        let start = |timeout_ms: i32, time_scale: f64| StartTrialRequest {
            spec: Some(v1::TrialSpec {
                agent: None,
                record_suggestion: false,
                human_timeout: Some(prost_types::Duration {
                    seconds: 0,
                    nanos: timeout_ms * 1_000_000,
                }),
                time_scale,
                ..client_spec(false)
            }),
        };
        for (timeout_ms, scale) in [(2000, 0.2), (0, 100.0)] {
            let trial = orchestrator
                .start_trial(start(timeout_ms, scale))
                .await
                .unwrap();
            let trial = trial.into_inner();
            let (tx, mut frames) = open_join(channel.clone(), join(&trial.id)).await.unwrap();
            let join_trial_response::Kind::Observation(first) = next_frame(&mut frames).await
            else {
                panic!("an observation first")
            };
            // Left: one sector counter-clockwise, a move on the crane.
            tx.send(act(first.step, v1::Action::Left as i32))
                .await
                .unwrap();
            let step = loop {
                if let join_trial_response::Kind::Step(s) = next_frame(&mut frames).await {
                    if s.executed_action != 0 {
                        break s;
                    }
                }
            };
            let heard = std::time::Instant::now();
            let options = step.options.expect("the step carries its options");
            let machine = options.motion_s + options.operation_s;
            assert!(options.motion_s > 0.0, "{options:?}");
            let join_trial_response::Kind::Observation(_) = next_frame(&mut frames).await else {
                panic!("the next observation")
            };
            if timeout_ms > 0 {
                let waited = heard.elapsed().as_secs_f64();
                // A lower bound: however slow the machine, never sooner.
                assert!(
                    waited >= machine * scale - 0.01,
                    "waited {waited} s of {machine} s × {scale}"
                );
            }
            // (The lockstep trial's 100× pause would outlast next_frame's 10 s.)
            orchestrator
                .terminate_trial(TerminateTrialRequest { id: trial.id })
                .await
                .unwrap();
        }
    });
}

#[test]
fn a_manual_trial_is_played_through_join_trial_and_recorded_as_streamed() {
    with_platform(|p| async move {
        let channel = p.channel.clone();
        let mut orchestrator = OrchestratorClient::new(channel.clone());
        let trial = orchestrator
            .start_trial(StartTrialRequest {
                spec: Some(v1::TrialSpec {
                    agent: None,
                    ..client_spec(true)
                }),
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(trial.state(), v1::TrialState::WaitingForHuman);

        // Join, then misbehave: an action for the wrong step and one out of
        // range get error frames with their codes; the stream stays open.
        let (tx, mut frames) = open_join(channel.clone(), join(&trial.id)).await.unwrap();
        let join_trial_response::Kind::Observation(first) = next_frame(&mut frames).await else {
            panic!("an observation first")
        };
        assert_eq!(first.step, 0);
        tx.send(act(5, 1)).await.unwrap();
        let join_trial_response::Kind::Error(e) = next_frame(&mut frames).await else {
            panic!("an error frame for the wrong step")
        };
        assert_eq!(e.code, Code::FailedPrecondition as i32, "{}", e.message);
        assert!(e.message.contains("step 5"), "{}", e.message);
        tx.send(act(0, 9)).await.unwrap();
        let join_trial_response::Kind::Error(e) = next_frame(&mut frames).await else {
            panic!("an error frame for a bad action")
        };
        assert_eq!(e.code, Code::InvalidArgument as i32, "{}", e.message);
        // The human slot is taken.
        let second = open_join(channel.clone(), join(&trial.id))
            .await
            .unwrap_err();
        assert_eq!(second.code(), Code::AlreadyExists, "{second}");

        // Play the optimal plan for the trial's layout.
        let world = default_world_of(&trial);
        let actions = plan(&world).unwrap().actions;
        let mut streamed = Vec::new();
        tx.send(act(0, actions[0].index() as i32 + 1))
            .await
            .unwrap();
        let mut durable = 0;
        let ended = loop {
            match next_frame(&mut frames).await {
                join_trial_response::Kind::Observation(o) => {
                    // What is committed grows, and never past the steps
                    // played.
                    assert!(
                        o.durable_steps >= durable && o.durable_steps <= o.step,
                        "{o:?}"
                    );
                    durable = o.durable_steps;
                    let a = actions[o.step as usize];
                    tx.send(act(o.step, a.index() as i32 + 1)).await.unwrap();
                }
                join_trial_response::Kind::Step(s) => streamed.push(s),
                join_trial_response::Kind::Ended(t) => break t,
                other => panic!("unexpected frame {other:?}"),
            }
        };
        assert_eq!(ended.outcome(), v1::TrialOutcome::Goal);
        assert_eq!(streamed.len(), actions.len());
        for (s, a) in streamed.iter().zip(&actions) {
            assert_eq!(s.human_action, a.index() as i32 + 1);
            assert_eq!(
                s.executed_action, s.human_action,
                "manual: the human's action is executed"
            );
            assert_ne!(s.agent_action, 0, "the surrogate's suggestion is recorded");
        }
        assert_eq!(ended.metrics.unwrap(), metrics_of(&streamed));
        assert_same_steps(&streamed, &recorded(&channel, &trial.id).await);
        let listed = DatastoreClient::new(channel.clone())
            .list_trials(ListRecordedTrialsRequest {
                kind: v1::TrialKind::Manual as i32,
                human: "ada".into(),
                ..ListRecordedTrialsRequest::default()
            })
            .await
            .unwrap()
            .into_inner()
            .trials;
        assert_eq!(listed.len(), 1);
        assert!(listed[0].ended);
    });
}

#[test]
fn shared_and_autonomous_trials_record_what_they_stream() {
    with_platform(|p| async move {
        let channel = p.channel.clone();
        // Shared: a simulated human, the shipped π_sh with z1 from the encoder.
        let (started, steps, ended) = run_watched(
            &channel,
            v1::TrialSpec {
                seed: Some(5),
                record: true,
                ..shared_spec(v1::HumanPreset::Medium)
            },
        )
        .await;
        assert_eq!(started.agent_version, "shared:1");
        assert!(!steps.is_empty());
        assert!(steps.iter().all(|s| s.z1.len() == 5 && s.agent_action != 0));
        assert!(
            steps.windows(2).any(|w| w[0].z1 != w[1].z1),
            "z1 follows the human"
        );
        assert_eq!(ended.metrics.unwrap(), metrics_of(&steps));
        assert_same_steps(&steps, &recorded(&channel, &started.id).await);
        let got = get_trial(&channel, started.id.clone()).await;
        assert_eq!(got.metrics, ended.metrics);

        // Autonomous, with the exact planner: the optimum, every step.
        let (planned, steps, ended) = run_watched(
            &channel,
            v1::TrialSpec {
                seed: Some(5),
                agent: Some(v1::AgentSpec {
                    kind: Some(v1::agent_spec::Kind::Planner(true)),
                    ..Default::default()
                }),
                record: true,
                ..v1::TrialSpec::default()
            },
        )
        .await;
        assert_eq!(ended.outcome(), v1::TrialOutcome::Goal);
        assert!(steps.iter().all(|s| s.human_action == 0 && s.z1.is_empty()));
        let world = default_world_of(&planned);
        let optimum = plan(&world).unwrap();
        assert_eq!(steps.len(), optimum.actions.len());
        assert_same_steps(&steps, &recorded(&channel, &planned.id).await);
        // Each step is timed as options by the default machine's crane,
        // exactly as tandem-env's π_E and π_MA time the same plan.
        let site = Site::new(&GridConfig::default(), MachineConfig::default()).unwrap();
        let expected = option_plan(&world, &site, &optimum).unwrap();
        for (step, want) in steps.iter().zip(&expected.steps) {
            let o = step.options.expect("every step carries its options");
            assert_eq!(
                (o.motion_s, o.operation_s),
                (want.motion_s, want.operation_s)
            );
            let trees = match want.operation {
                Operation::Cut { trees } | Operation::Deposit { trees } => u32::from(trees),
                Operation::None => 0,
            };
            assert_eq!(o.operation_trees, trees, "step {}", step.step);
            assert!(o.motion_s > 0.0, "the planner never takes a blocked action");
        }
        let metrics = ended.metrics.unwrap();
        assert!((metrics.machine_time_s - expected.time_s).abs() < 1e-9);
        assert_eq!(metrics, metrics_of(&steps));

        // Autonomous with the Stage I policy, pinned by version.
        let (pinned, steps, _) = run_watched(
            &channel,
            v1::TrialSpec {
                seed: Some(6),
                agent: model("pretrain:1"),
                record: true,
                ..v1::TrialSpec::default()
            },
        )
        .await;
        assert_eq!(pinned.agent_version, "pretrain:1");
        assert_same_steps(&steps, &recorded(&channel, &pinned.id).await);
    });
}

/// The shipped Stage I policy, acting greedily (the paper's argmax), never
/// finishes two of the layouts its agent plays on the orchestrator: on seed
/// 111's it repeats a blocked action, on seed 63's it circles. Under the
/// default rule (the loop guard) the same trials reach the goal; the rule
/// travels in the spec and back, and the CLI names it too.
#[test]
fn the_agent_acts_under_the_loop_guard_unless_the_trial_asks_for_greedy() {
    with_platform(|p| async move {
        let channel = p.channel.clone();
        let autonomous = |seed: u64, rule: v1::AgentRule| v1::TrialSpec {
            seed: Some(seed),
            agent: Some(v1::AgentSpec {
                kind: Some(v1::agent_spec::Kind::ModelVersion("pretrain:1".into())),
                rule: rule as i32,
            }),
            ..v1::TrialSpec::default()
        };
        for (seed, looping_event) in [(111, "collision"), (63, "move")] {
            let (greedy, steps, ended) =
                run_watched(&channel, autonomous(seed, v1::AgentRule::Greedy)).await;
            assert_eq!(ended.outcome(), v1::TrialOutcome::Truncated, "seed {seed}");
            let rule = greedy
                .spec
                .as_ref()
                .and_then(|s| s.agent.as_ref())
                .map(|a| a.rule());
            assert_eq!(rule, Some(v1::AgentRule::Greedy));
            let last = steps.last().unwrap();
            assert_eq!(
                tandem_proto::names::name_of::<v1::Event>(last.event),
                looping_event
            );
            let (_, steps, ended) =
                run_watched(&channel, autonomous(seed, v1::AgentRule::Unspecified)).await;
            assert_eq!(ended.outcome(), v1::TrialOutcome::Goal, "seed {seed}");
            assert!(steps.len() < 50, "seed {seed}: {} steps", steps.len());
        }
        let mut bad = autonomous(1, v1::AgentRule::Greedy);
        bad.agent.as_mut().unwrap().rule = 99;
        let status = refused(&channel, bad).await;
        assert_eq!(status.code(), Code::InvalidArgument);
        assert!(status.message().contains("agent.rule 99"), "{status:?}");
        // The CLI: `--agent-rule greedy` loops on seed 63, the default does not.
        for (rule, outcome) in [(Some("greedy"), "truncated"), (None, "goal")] {
            let mut args = vec!["trial", "start", "--human", "none", "--agent", "pretrain"];
            args.extend(["--seed", "63", "--no-record", "--watch"]);
            if let Some(r) = rule {
                args.extend(["--agent-rule", r]);
            }
            let out = cli(&p.addr, &args).await;
            assert!(out.status.success(), "{out:?}");
            let text = String::from_utf8_lossy(&out.stdout);
            let last = text.lines().last().unwrap_or_default();
            assert!(last.contains(outcome), "{rule:?}: {last}");
        }
        let out = cli(&p.addr, &["trial", "start", "--agent-rule", "sideways"]).await;
        assert!(!out.status.success());
        assert!(String::from_utf8_lossy(&out.stderr).contains("unknown agent rule"));
    });
}

async fn publish(channel: &Channel, name: &str, dir: &str) -> u32 {
    let dir = std::path::Path::new(SHIPPED).join(dir);
    let open = authed(channel.clone(), Bearer::default());
    let mut registry = ModelRegistryClient::new(open);
    // The same weights do not beat the live version: forced past the gate.
    let live = tandem_registry::GoLive::Forced;
    let published = tandem_registry::publish(&mut registry, name, &dir, live).await;
    published.unwrap().version
}

async fn wait_for_version(channel: &Channel, agent: bool, version: &str) {
    eventually(format!("{version} served"), || async {
        let info = if agent {
            AgentClient::new(channel.clone()).info(InfoRequest {}).await
        } else {
            EncoderClient::new(channel.clone())
                .info(InfoRequest {})
                .await
        };
        info.is_ok_and(|i| i.into_inner().version == version)
            .then_some(())
    })
    .await;
}

/// `tandem model publish` sends a checkpoint directory as the next version
/// (a candidate) and `tandem model list` shows it; `promote` and `rollback`
/// move `shared@live`; a directory that holds no checkpoint, an unknown
/// version or a rollback with nothing before exit non-zero with the reason.
#[test]
fn the_cli_publishes_a_checkpoint_and_lists_it() {
    with_platform(|p| async move {
        let shared = format!("{SHIPPED}/shared");
        let out = cli(&p.addr, &["model", "publish", "shared", &shared, "--json"]).await;
        assert!(out.status.success(), "{out:?}");
        let published: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(
            (published["name"].as_str(), published["version"].as_u64()),
            (Some("shared"), Some(2))
        );
        assert_eq!(published["kind"], "policy");
        let empty = TempDir::new().unwrap();
        let empty = empty.path().to_str().unwrap();
        let out = cli(&p.addr, &["model", "publish", "shared", empty]).await;
        assert!(!out.status.success(), "{out:?}");
        let said = String::from_utf8_lossy(&out.stderr);
        assert!(said.contains("cannot read the checkpoint"), "{said}");
        // Version 2 is a candidate: shared@live is still 1 until promoted.
        assert_eq!(published["live"], false);
        let listed = || async {
            let out = cli(&p.addr, &["model", "list", "--name", "shared", "--json"]).await;
            assert!(out.status.success(), "{out:?}");
            String::from_utf8_lossy(&out.stdout)
                .lines()
                .map(|l| {
                    let v: serde_json::Value = serde_json::from_str(l).unwrap();
                    (v["version"].as_u64().unwrap(), v["live"].as_bool().unwrap())
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(listed().await, [(1, true), (2, false)]);
        // The same weights do not beat shared:1 on the Stage III gate: the
        // promotion is refused with the verdict; --force passes.
        let out = cli(&p.addr, &["model", "promote", "shared:2"]).await;
        assert!(!out.status.success(), "{out:?}");
        let said = String::from_utf8_lossy(&out.stderr);
        assert!(
            said.contains("mean_return") && said.contains("does not beat shared:1"),
            "{said}"
        );
        assert_eq!(listed().await, [(1, true), (2, false)]);
        for (args, live) in [
            (
                &["model", "promote", "shared:2", "--force", "--json"][..],
                2,
            ),
            (&["model", "rollback", "shared", "--json"][..], 1),
        ] {
            let out = cli(&p.addr, args).await;
            assert!(out.status.success(), "{out:?}");
            let now: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            assert_eq!(
                (now["version"].as_u64(), now["live"].as_bool()),
                (Some(live), Some(true))
            );
            assert_eq!(listed().await, [(1, live == 1), (2, live == 2)]);
        }
        for (args, words) in [
            (&["model", "promote", "shared"][..], "NAME:VERSION"),
            (&["model", "promote", "shared:7"][..], "no model"),
            (&["model", "rollback", "shared"][..], "no earlier version"),
        ] {
            let out = cli(&p.addr, args).await;
            assert!(!out.status.success(), "{args:?}: {out:?}");
            let said = String::from_utf8_lossy(&out.stderr);
            assert!(said.contains(words), "{args:?}: {said}");
        }
    });
}

#[test]
fn a_published_version_is_served_by_the_running_agent_without_a_restart() {
    with_platform(|p| async move {
        let channel = p.channel.clone();
        wait_for_version(&channel, true, "shared:1").await;
        assert_eq!(publish(&channel, "shared", "shared").await, 2);
        wait_for_version(&channel, true, "shared:2").await;
        let spec = |version: &str| v1::TrialSpec {
            seed: Some(3),
            human: preset(v1::HumanPreset::Expert),
            agent: model(version),
            ..v1::TrialSpec::default()
        };
        let (latest, steps, _) = run_watched(&channel, spec("latest")).await;
        assert_eq!(latest.agent_version, "shared:2");
        // The old version can still be pinned; the same weights act the same.
        let (old, old_steps, _) = run_watched(&channel, spec("shared:1")).await;
        assert_eq!(old.agent_version, "shared:1");
        assert_eq!(steps, {
            let mut s = old_steps.clone();
            for (a, b) in s.iter_mut().zip(&steps) {
                a.trial_id.clone_from(&b.trial_id);
                a.time = b.time;
            }
            s
        });
        let missing = OrchestratorClient::new(channel.clone())
            .start_trial(StartTrialRequest {
                spec: Some(spec("shared:9")),
            })
            .await
            .unwrap_err();
        assert_eq!(missing.code(), Code::NotFound, "{missing}");
        assert!(missing.message().contains("shared:9"), "{missing}");
    });
}

async fn start(channel: &Channel, spec: v1::TrialSpec) -> Result<v1::Trial, tonic::Status> {
    OrchestratorClient::new(channel.clone())
        .start_trial(StartTrialRequest { spec: Some(spec) })
        .await
        .map(tonic::Response::into_inner)
}

/// Starts a trial once the orchestrator has loaded the surrogate optimum
/// from the registry (UNAVAILABLE until then).
async fn start_when_ready(channel: &Channel, spec: v1::TrialSpec) -> v1::Trial {
    eventually("a trial started once the surrogate loads", || async {
        match start(channel, spec.clone()).await {
            Ok(trial) => Some(trial),
            Err(s) if s.code() == Code::Unavailable => None,
            Err(s) => panic!("StartTrial: {s}"),
        }
    })
    .await
}

/// StartTrial of `spec`, which must be refused; the status.
async fn refused(channel: &Channel, spec: v1::TrialSpec) -> tonic::Status {
    start(channel, spec).await.expect_err("the spec is refused")
}

/// A client trial on `grid`.
fn on_grid(grid: v1::GridConfig) -> v1::TrialSpec {
    v1::TrialSpec {
        grid: Some(grid),
        ..client_spec(false)
    }
}

/// A trial of `human`, otherwise as [`client_spec`].
fn with_human(human: v1::human_spec::Kind) -> v1::TrialSpec {
    v1::TrialSpec {
        human: Some(v1::HumanSpec { kind: Some(human) }),
        ..client_spec(false)
    }
}

/// Every size a client controls is bounded (issue 13, "unbounded requests"):
/// refused with INVALID_ARGUMENT and a short message that does not echo the
/// oversized value, and nothing of it is kept.
#[test]
fn oversized_requests_are_refused_without_echoing_them() {
    with_platform(|p| async move {
        let channel = p.channel.clone();
        let huge = "q".repeat(1 << 20);
        let long_episode = refused(
            &channel,
            on_grid(v1::GridConfig {
                max_steps: Some(4_000_000_000),
                ..v1::GridConfig::default()
            }),
        )
        .await;
        assert!(
            long_episode.message().contains("max_steps"),
            "{long_episode}"
        );
        let labelled = |labels| v1::TrialSpec {
            labels,
            ..client_spec(false)
        };
        let big_label = refused(
            &channel,
            labelled([("study".to_owned(), "l".repeat(3 << 20))].into()),
        )
        .await;
        let many_labels = refused(
            &channel,
            labelled((0..1000).map(|i| (i.to_string(), String::new())).collect()),
        )
        .await;
        let long_name = refused(
            &channel,
            with_human(v1::human_spec::Kind::Client(v1::ClientHuman {
                name: huge.clone(),
            })),
        )
        .await;
        let long_replay = refused(
            &channel,
            v1::TrialSpec {
                agent: model("latest"),
                ..with_human(v1::human_spec::Kind::Replay(v1::ReplayHuman {
                    trial_ids: vec!["t".to_owned(); 5000],
                }))
            },
        )
        .await;
        let mut orchestrator = OrchestratorClient::new(channel.clone());
        let mut datastore = DatastoreClient::new(channel.clone());
        let long_get = orchestrator
            .get_trial(GetTrialRequest { id: huge.clone() })
            .await
            .unwrap_err();
        let long_terminate = orchestrator
            .terminate_trial(TerminateTrialRequest { id: huge.clone() })
            .await
            .unwrap_err();
        let long_join = open_join(channel.clone(), join(&huge)).await.unwrap_err();
        let long_samples = datastore
            .retrieve_samples(v1::RetrieveSamplesRequest {
                trial_ids: vec![huge.clone()],
                follow: false,
            })
            .await
            .unwrap_err();
        let many_deleted = datastore
            .delete_trials(v1::DeleteTrialsRequest {
                trial_ids: vec!["t".to_owned(); 5000],
            })
            .await
            .unwrap_err();
        for status in [
            long_episode,
            big_label,
            many_labels,
            long_name,
            long_replay,
            long_get,
            long_terminate,
            long_join,
            long_samples,
            many_deleted,
        ] {
            assert_eq!(status.code(), Code::InvalidArgument, "{status}");
            assert!(status.message().len() < 200, "{}", status.message());
        }
        let listed = OrchestratorClient::new(channel.clone())
            .list_trials(v1::ListTrialsRequest::default())
            .await
            .unwrap()
            .into_inner();
        assert!(listed.trials.is_empty(), "a refused trial was kept");
    });
}

#[test]
fn bad_requests_get_the_right_status_and_the_service_keeps_serving() {
    with_platform(|p| async move {
        let channel = p.channel.clone();
        let mut orchestrator = OrchestratorClient::new(channel.clone());
        let sectors = |n| v1::GridConfig {
            n_c: Some(n),
            ..v1::GridConfig::default()
        };
        let other_grid = v1::TrialSpec {
            agent: model("latest"),
            ..on_grid(sectors(6))
        };
        for spec in [on_grid(sectors(1)), v1::TrialSpec::default(), other_grid] {
            let status = refused(&channel, spec).await;
            assert_eq!(status.code(), Code::InvalidArgument, "{status}");
        }
        for status in [
            orchestrator
                .get_trial(GetTrialRequest { id: "nope".into() })
                .await
                .unwrap_err(),
            orchestrator
                .terminate_trial(TerminateTrialRequest { id: "nope".into() })
                .await
                .unwrap_err(),
            open_join(channel.clone(), join("nope")).await.unwrap_err(),
        ] {
            assert_eq!(status.code(), Code::NotFound, "{status}");
        }
        let simulated = start(&channel, shared_spec(v1::HumanPreset::Random))
            .await
            .unwrap();
        let refused = open_join(channel.clone(), join(&simulated.id))
            .await
            .unwrap_err();
        assert!(
            matches!(refused.code(), Code::FailedPrecondition | Code::NotFound),
            "{refused}"
        );
        let no_join = open_join(channel.clone(), act(0, 1)).await.unwrap_err();
        assert_eq!(no_join.code(), Code::InvalidArgument, "{no_join}");
        let bad_job = TrainerClient::new(channel.clone())
            .start_job(StartJobRequest {
                stage: 9,
                ..StartJobRequest::default()
            })
            .await
            .unwrap_err();
        assert_eq!(bad_job.code(), Code::InvalidArgument, "{bad_job}");
        // Still serving, and healthy by the standard protocol.
        let waiting = start(&channel, client_spec(false)).await.unwrap();
        let ended = terminate(&channel, waiting.id.clone()).await;
        assert_eq!(ended.outcome(), v1::TrialOutcome::Terminated);
        let mut health = tonic_health::pb::health_client::HealthClient::new(channel.clone());
        for service in [
            "tandem.v1.Orchestrator",
            "tandem.v1.Datastore",
            "tandem.v1.Agent",
            "tandem.v1.Encoder",
            "tandem.v1.Trainer",
            "tandem.v1.ModelRegistry",
            "tandem.v1.Studies",
        ] {
            let status = health
                .check(tonic_health::pb::HealthCheckRequest {
                    service: service.into(),
                })
                .await
                .unwrap()
                .into_inner()
                .status();
            assert_eq!(
                status,
                tonic_health::pb::health_check_response::ServingStatus::Serving,
                "{service}"
            );
        }
    });
}

/// `tandem up` as a process on a fresh data directory, and a channel to it.
async fn fresh_process() -> (TempDir, Process, Channel) {
    let data = TempDir::new().unwrap();
    let up = Process::up(data.path(), &[]);
    let channel = up.channel().await;
    (data, up, channel)
}

/// Starts a recorded trial with a client human, joins it and plays `n`
/// steps (always `back`); the trial and the open `JoinTrial` stream.
async fn recorded_client_trial(
    channel: &Channel,
    n: u32,
) -> (
    v1::Trial,
    mpsc::Sender<JoinTrialRequest>,
    tonic::Streaming<v1::JoinTrialResponse>,
) {
    let trial = start(channel, client_spec(true)).await.unwrap();
    let (tx, mut frames) = open_join(channel.clone(), join(&trial.id)).await.unwrap();
    let mut played = 0;
    while played < n {
        match next_frame(&mut frames).await {
            join_trial_response::Kind::Observation(o) => tx.send(act(o.step, 3)).await.unwrap(),
            join_trial_response::Kind::Step(_) => played += 1,
            other => panic!("unexpected {other:?}"),
        }
    }
    (trial, tx, frames)
}

#[test]
fn stopping_the_process_ends_running_trials_and_keeps_their_steps() {
    e2e(async move {
        let (data, up, channel) = fresh_process().await;
        let (trial, _tx, mut frames) = recorded_client_trial(&channel, 3).await;
        assert!(up.stop().success(), "a clean exit on SIGTERM");
        // The client saw the end.
        let mut saw_end = false;
        while let Some(Ok(frame)) = frames.next().await {
            if let Some(join_trial_response::Kind::Ended(t)) = frame.kind {
                assert_eq!(t.outcome(), v1::TrialOutcome::Terminated);
                saw_end = true;
            }
        }
        assert!(saw_end, "the client actor is told the trial ended");
        let again = Process::up(data.path(), &[]);
        let channel = again.channel().await;
        let got = get_trial(&channel, trial.id.clone()).await;
        assert_eq!(got.outcome(), v1::TrialOutcome::Terminated);
        let (steps, _) = watch(&channel, &trial.id).await;
        assert_eq!(steps.len(), 3, "every step made before the stop is kept");
        assert_eq!(recorded(&channel, &trial.id).await.len(), 3);
        assert!(again.stop().success());
    });
}

/// A watcher's count of a recorded trial's durable steps, once it reaches
/// `n` (the `durable` events of `WatchTrial`).
async fn durable_steps(channel: &Channel, id: &str, n: u32) -> u32 {
    let mut events = OrchestratorClient::new(channel.clone())
        .watch_trial(v1::WatchTrialRequest { id: id.to_owned() })
        .await
        .unwrap()
        .into_inner();
    while let Some(event) = events.next().await {
        if let Some(v1::trial_event::Kind::Durable(d)) = event.unwrap().kind
            && d.steps >= n
        {
            return d.steps;
        }
    }
    panic!("the watch of {id} ended before {n} steps were durable");
}

/// A crash (SIGKILL) leaves no trial open for ever: the next orchestrator
/// on the datastore marks the trials it left open INTERRUPTED with the steps
/// that were recorded — every step a watcher was told is durable — and a
/// `follow` of them ends.
#[test]
fn trials_a_crash_left_open_are_marked_interrupted_with_their_steps() {
    e2e(async move {
        let (data, up, channel) = fresh_process().await;
        let (trial, _tx, _frames) = recorded_client_trial(&channel, 4).await;
        // What the protocol acknowledges as durable, then the crash.
        assert_eq!(durable_steps(&channel, &trial.id, 4).await, 4);
        let waiting = start(&channel, client_spec(true)).await.unwrap();
        up.kill();
        let again = Process::up(data.path(), &[]);
        let channel = again.channel().await;
        for (id, steps) in [(&trial.id, 4), (&waiting.id, 0)] {
            let got = get_trial(&channel, id.clone()).await;
            assert_eq!(got.state(), v1::TrialState::Ended);
            assert_eq!(got.outcome(), v1::TrialOutcome::Interrupted, "{id}");
            assert!(got.error.contains("stopped"), "the reason is kept: {got:?}");
            assert_eq!(got.steps, steps, "{id}");
            assert!(got.ended.is_some());
            let listed = recorded_trials(&channel).await;
            let row = listed.iter().find(|t| &t.id == id).expect("still listed");
            assert!(row.ended, "the datastore says it ended");
        }
        // A follow of an interrupted trial ends with its steps.
        assert_eq!(samples(&channel, &trial.id, true).await.len(), 4);
        // The integrity check: every trial's steps stored once each, none
        // missing below the last.
        let url = format!("sqlite://{}", data.path().join("tandem.db").display());
        let store = tandem_datastore::Datastore::connect(&url).await.unwrap();
        let counts = store.step_counts().await.unwrap();
        assert!(!counts.is_empty());
        for c in counts {
            assert_eq!(
                (c.rows, c.distinct),
                (c.distinct, u64::from(c.last) + 1),
                "{c:?}"
            );
        }
        store.close().await;
        let ended = terminate(&channel, trial.id.clone()).await;
        assert_eq!(ended.outcome(), v1::TrialOutcome::Interrupted);
        assert!(again.stop().success());
    });
}

/// SIGTERM while StartTrials are in flight leaves no trial open: each one
/// is refused, or starts and is terminated with its records written.
#[test]
fn sigterm_during_start_trials_leaves_no_trial_open() {
    e2e(async move {
        let (data, up, channel) = fresh_process().await;
        let (tx, mut answers) = mpsc::channel(64);
        for _ in 0..48 {
            let (channel, tx) = (channel.clone(), tx.clone());
            tokio::spawn(async move {
                let _ = tx.send(start(&channel, client_spec(true)).await).await;
            });
        }
        drop(tx);
        // The first answer: the others are in flight.
        let first = answers.recv().await.expect("an answer");
        let stopped = tokio::task::spawn_blocking(move || up.stop())
            .await
            .unwrap();
        assert!(stopped.success(), "a clean exit on SIGTERM");
        let mut answered = vec![first];
        while let Some(answer) = answers.recv().await {
            answered.push(answer);
        }
        assert!(answered.iter().any(Result::is_ok), "some trials started");
        let again = Process::up(data.path(), &[]);
        let channel = again.channel().await;
        let recorded = recorded_trials(&channel).await;
        let started = answered.iter().filter_map(|a| a.as_ref().ok());
        for id in recorded.iter().map(|t| &t.id).chain(started.map(|t| &t.id)) {
            let trial = get_trial(&channel, id.clone()).await;
            assert_eq!(
                trial.outcome(),
                v1::TrialOutcome::Terminated,
                "trial {id} was left open by the shutdown"
            );
        }
        assert!(again.stop().success());
    });
}

/// A peer that stops answering (SIGSTOP: a hung host) fails the call that
/// needs it within the peer deadline instead of holding `StartTrial`.
#[test]
fn a_stopped_agent_fails_start_trial_with_deadline_exceeded() {
    e2e(async move {
        let dir = TempDir::new().unwrap();
        let path = |p: &str| dir.path().join(p).to_str().unwrap().to_owned();
        let agent = Process::start(&[
            "agent",
            "--listen",
            "127.0.0.1:0",
            "--registry",
            "127.0.0.1:9",
            "--cache",
            &path("a"),
        ]);
        let datastore = format!("sqlite://{}", path("trials.db"));
        let orchestrator = Process::start(&[
            "orchestrator",
            "--listen",
            "127.0.0.1:0",
            "--agent",
            &agent.addr,
            "--datastore",
            &datastore,
            "--cache",
            &path("o"),
        ]);
        let channel = orchestrator.channel().await;
        agent.signal("STOP");
        let refused = start(&channel, shared_spec(v1::HumanPreset::Random))
            .await
            .unwrap_err();
        agent.signal("CONT");
        assert_eq!(refused.code(), Code::DeadlineExceeded, "{refused}");
        assert!(refused.message().contains("agent"), "{refused}");
    });
}

#[test]
fn services_run_as_separate_processes_and_the_cvae_job_pulls_trials_over_grpc() {
    e2e(async move {
        let dir = TempDir::new().unwrap();
        let path = |p: &str| dir.path().join(p).to_str().unwrap().to_owned();
        // Each needs the other's address: the orchestrator's socket is
        // opened here and handed to it.
        let (orchestrator_socket, orchestrator_addr) = socket();
        let trainer = Process::start(&[
            "trainer",
            "--listen",
            "127.0.0.1:0",
            "--registry-dir",
            &path("registry"),
            "--orchestrator",
            &orchestrator_addr,
        ]);
        let agent = Process::model_service("agent", "127.0.0.1:0", &trainer.addr, &path("a"), &[]);
        let encoder =
            Process::model_service("encoder", "127.0.0.1:0", &trainer.addr, &path("e"), &[]);
        let peers = Peers {
            agent: &agent.addr,
            encoder: &encoder.addr,
            registry: &trainer.addr,
        };
        let orchestrator =
            Process::orchestrator_on(Some(orchestrator_socket), &peers, dir.path(), &[]);
        assert_eq!(
            orchestrator.addr, orchestrator_addr,
            "it serves on the socket it was handed"
        );
        let channel = orchestrator.channel().await;
        let trainer_channel = trainer.channel().await;
        wait_for_version(&agent.channel().await, true, "shared:1").await;
        wait_for_version(&encoder.channel().await, false, "cvae:1").await;

        // Stage II data: manual trials of an expert and a random human.
        let mut ids = Vec::new();
        let mut total_steps = 0;
        for (i, human) in [v1::HumanPreset::Expert, v1::HumanPreset::Random]
            .into_iter()
            .cycle()
            .take(8)
            .enumerate()
        {
            let (t, steps, _) = run_watched(
                &channel,
                v1::TrialSpec {
                    seed: Some(100 + i as u64),
                    human: preset(human),
                    record: true,
                    record_suggestion: true,
                    ..v1::TrialSpec::default()
                },
            )
            .await;
            assert_same_steps(&steps, &recorded(&channel, &t.id).await);
            total_steps += steps.len();
            ids.push(t.id);
        }
        let _trainer_client = TrainerClient::new(trainer_channel.clone());
        let config = prost_types::Struct {
            fields: [(
                "epochs".to_owned(),
                prost_types::Value {
                    kind: Some(prost_types::value::Kind::NumberValue(2.0)),
                },
            )]
            .into_iter()
            .collect(),
        };
        let (done, reports) = run_job(
            &trainer_channel,
            StartJobRequest {
                stage: v1::Stage::Cvae as i32,
                config: Some(config),
                trial_ids: ids,
                ..StartJobRequest::default()
            },
        )
        .await;
        assert_eq!(reports.last().unwrap().state(), v1::JobState::Succeeded);
        assert_eq!(
            reports.iter().filter(|p| p.total_steps == 2).count(),
            2,
            "one report per epoch"
        );
        assert_eq!(done.model_version, "cvae:2", "{}", done.error);
        assert_eq!(
            done.metrics["windows"], total_steps as f64,
            "one window per recorded step"
        );
        assert_eq!(done.metrics["trials"], 8.0);
        // The job's gate scored its candidate beside the shipped cVAE on the
        // same windows; promoted or not, the registry keeps the verdict.
        let gate = done.evaluation.as_ref().expect("the job's gate");
        assert_eq!(
            (gate.metric.as_str(), gate.live_version),
            ("probe_balanced_accuracy", 1),
            "{gate:?}"
        );
        assert_eq!(gate.promoted, gate.candidate > gate.live, "{gate:?}");
        let mut registry = ModelRegistryClient::new(trainer_channel.clone());
        if !gate.promoted {
            registry
                .promote(v1::PromoteRequest {
                    name: "cvae".into(),
                    version: 2,
                    force: true,
                })
                .await
                .unwrap();
        }
        // The encoder (another process) picks the live cVAE up.
        wait_for_version(&encoder.channel().await, false, "cvae:2").await;
        // A shared trial still runs across the four processes.
        run_recorded_shared_trial(&channel).await;
        for p in [orchestrator, encoder, agent, trainer] {
            assert!(p.stop().success());
        }
    });
}

#[test]
fn a_stock_grpc_client_uses_every_service_through_reflection_and_health() {
    with_platform(|p| async move {
        // Python's grpcio, installed by ./dev (TANDEM_GRPC_PYTHON names it).
        let python = std::env::var("TANDEM_GRPC_PYTHON").expect(
            "TANDEM_GRPC_PYTHON is not set: run the tests with ./dev test (it installs grpcio)",
        );
        let addr = p.addr.clone();
        let script = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../tests/e2e/stock_client.py"
        );
        let mut command = std::process::Command::new(python);
        command.arg(script).arg(addr);
        let out = support::succeeds(command).await;
        let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let services: Vec<&str> = summary["services"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_str().unwrap())
            .collect();
        for s in [
            "grpc.health.v1.Health",
            "tandem.v1.Agent",
            "tandem.v1.Datastore",
            "tandem.v1.Encoder",
            "tandem.v1.ModelRegistry",
            "tandem.v1.Orchestrator",
            "tandem.v1.Studies",
            "tandem.v1.Trainer",
        ] {
            assert!(services.contains(&s), "{s} in {services:?}");
            if s.starts_with("tandem") {
                assert_eq!(summary["serving"][s], "SERVING", "{s}");
            }
        }
        assert_eq!(
            summary["models"],
            serde_json::json!(["cvae:1", "pretrain:1", "shared:1"])
        );
        assert_eq!(summary["agent"], "shared:1");
        assert_eq!(summary["encoder"], "cvae:1");
        assert!(summary["steps"].as_u64().unwrap() > 0);
        assert_eq!(summary["recorded"], summary["steps"]);
        // The watch said every step was durable before it ended.
        assert_eq!(summary["durable"], summary["steps"]);
        assert_eq!(summary["outcome"], "TRIAL_OUTCOME_GOAL");
        assert_eq!(summary["unknown_trial"], "NOT_FOUND");
    });
}

#[test]
fn a_silent_client_gets_no_action_after_the_human_timeout() {
    with_platform(|p| async move {
        let channel = p.channel.clone();
        let trial = start(
            &channel,
            v1::TrialSpec {
                agent: model("latest"),
                human_timeout: Some(prost_types::Duration {
                    seconds: 0,
                    nanos: 20_000_000,
                }),
                ..client_spec(true)
            },
        )
        .await
        .unwrap();
        let (tx, mut frames) = open_join(channel.clone(), join(&trial.id)).await.unwrap();
        // Say nothing: every step times out with a_H = -1 and the agent acts alone.
        let mut steps = Vec::new();
        let ended = loop {
            match next_frame(&mut frames).await {
                join_trial_response::Kind::Step(s) => steps.push(s),
                join_trial_response::Kind::Ended(t) => break t,
                _ => {}
            }
        };
        drop(tx);
        assert!(!steps.is_empty());
        assert!(
            steps
                .iter()
                .all(|s| s.human_action == 0 && s.agent_action != 0)
        );
        assert_eq!(ended.metrics.unwrap().ha_interactions, 0);
        assert_same_steps(&steps, &recorded(&channel, &trial.id).await);
    });
}

#[test]
fn tandem_up_records_into_postgresql_when_the_url_says_so() {
    e2e(async move {
        let database = support::FreshDatabase::create("tandem_e2e").await;
        let url = database.url.clone();
        let data = TempDir::new().unwrap();
        let up = Process::up(data.path(), &["--datastore", &url]);
        let channel = up.channel().await;
        let trial = run_recorded_shared_trial(&channel).await;
        let mut datastore = DatastoreClient::new(channel.clone());
        let deleted = datastore
            .delete_trials(v1::DeleteTrialsRequest {
                trial_ids: vec![trial.id.clone()],
            })
            .await
            .unwrap()
            .into_inner()
            .deleted;
        assert_eq!(deleted, 1);
        let gone = datastore
            .retrieve_samples(v1::RetrieveSamplesRequest {
                trial_ids: vec![trial.id],
                follow: false,
            })
            .await
            .unwrap_err();
        assert_eq!(gone.code(), Code::NotFound, "{gone}");
        assert!(up.stop().success());
        database.remove().await;
    });
}

/// The Stage IV job scores its test trials with the shaping metrics, from
/// each streamed step against the exact planner. Cross-checks that need no
/// planner: every expert proposal is optimal, so the expert's follow |
/// optimal is its plain follow rate and it has no follow | not optimal; the
/// random human's plain follow rate lies between its two shaping rates.
#[test]
fn the_stage_four_job_reports_the_shaping_metrics() {
    with_platform(|p| async move {
        let channel = p.channel.clone();
        let config = tandem_wire::json_to_struct(serde_json::json!({
            "tests": 8, "humans": ["expert", "random"], "record": false
        }));
        let (done, progress) = run_job(
            &channel,
            StartJobRequest {
                stage: v1::Stage::Eval as i32,
                config,
                ..StartJobRequest::default()
            },
        )
        .await;
        assert_eq!(progress.last().unwrap().state(), v1::JobState::Succeeded);
        let m = &done.metrics;
        let expert = m["expert_follow_optimal"];
        assert!(expert > 0.0 && expert <= 1.0, "{m:?}");
        assert!((expert - m["expert_follow_rate"]).abs() < 1e-12, "{m:?}");
        assert!(!m.contains_key("expert_follow_not_optimal"), "{m:?}");
        let (good, bad, all) = (
            m["random_follow_optimal"],
            m["random_follow_not_optimal"],
            m["random_follow_rate"],
        );
        assert!(good.min(bad) <= all && all <= good.max(bad), "{m:?}");
        assert!(
            good > bad,
            "π_sh takes good advice more often than bad: {m:?}"
        );
    });
}
