//! Faults with real processes: the agent and the encoder killed in the
//! middle of trials (a simulated human's and an operator's) and started
//! again 5 s later on the same addresses; a trainer killed mid-job.

use std::time::{Duration, Instant, SystemTime};

use tandem_proto::v1::trainer_client::TrainerClient;
use tandem_proto::v1::{self, StartJobRequest, join_trial_response::Kind as Frame};
use tempfile::TempDir;

use super::stack::Peers;
use super::support::{Process, e2e, model, open_join, recorded, run_job, shared_spec, watch};
use super::{act, get_trial, join, next_frame, start, start_when_ready, wait_for_version};

/// How long the peers stay down.
const OUTAGE: Duration = Duration::from_secs(5);

/// A recorded shared trial of a simulated human, paced by the crane (a
/// fifth of its machine time per step) so that it outlasts the outage.
fn paced(fallback: v1::Fallback) -> v1::TrialSpec {
    v1::TrialSpec {
        seed: Some(5),
        human_timeout: Some(prost_types::Duration {
            seconds: 1,
            nanos: 0,
        }),
        time_scale: 0.2,
        fallback: fallback as i32,
        record: true,
        ..shared_spec(v1::HumanPreset::LeastNoisy)
    }
}

/// Now, in µs since the epoch (the clock the orchestrator stamps steps with).
fn micros_now() -> i64 {
    let since = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH);
    since.expect("a clock after 1970").as_micros() as i64
}

/// Peers that are down cost each step its retries, then the fallback
/// stands in and the step is recorded `degraded`: no trial ends for it, an
/// operator's included, and once the peers are back the steps are whole
/// again.
#[test]
fn trials_go_on_degraded_while_the_agent_and_encoder_are_down_and_recover() {
    e2e(async move {
        let dir = TempDir::new().unwrap();
        let path = |p: &str| dir.path().join(p).to_str().unwrap().to_owned();
        // `tandem up` is the registry, with the shipped models.
        let up = Process::up(&dir.path().join("up"), &[]);
        let peer = |kind: &str, listen: &str| {
            Process::model_service(kind, listen, &up.addr, &path(kind), &[])
        };
        let (agent, encoder) = (peer("agent", "127.0.0.1:0"), peer("encoder", "127.0.0.1:0"));
        let (agent_addr, encoder_addr) = (agent.addr.clone(), encoder.addr.clone());
        let peers = Peers {
            agent: &agent_addr,
            encoder: &encoder_addr,
            registry: &up.addr,
        };
        let orchestrator = Process::orchestrator(&peers, dir.path(), &[]);
        let channel = orchestrator.channel().await;
        wait_for_version(&agent.channel().await, true, "shared:1").await;
        wait_for_version(&encoder.channel().await, false, "cvae:1").await;

        let fallbacks = [
            v1::Fallback::Human,
            v1::Fallback::Hold,
            v1::Fallback::Planner,
        ];
        let mut simulated = Vec::new();
        for fallback in fallbacks {
            simulated.push((fallback, start_when_ready(&channel, paced(fallback)).await));
        }
        // The operator holds while the agent is away, so the trial cannot
        // end during the outage.
        let operator = v1::TrialSpec {
            seed: Some(7),
            human: Some(v1::HumanSpec {
                kind: Some(v1::human_spec::Kind::Client(v1::ClientHuman {
                    name: "ada".into(),
                })),
            }),
            agent: model("latest"),
            fallback: v1::Fallback::Hold as i32,
            record: true,
            ..v1::TrialSpec::default()
        };
        let operator = start(&channel, operator).await.unwrap();
        let (tx, mut frames) = open_join(channel.clone(), join(&operator.id))
            .await
            .unwrap();
        // Plays one step: the agent's suggestion as the proposal (or
        // `front`); the step, or the trial at its end.
        let mut play = async || -> Result<v1::Step, v1::Trial> {
            loop {
                match next_frame(&mut frames).await {
                    Frame::Observation(o) => {
                        let proposal = if o.agent_action == 0 {
                            v1::Action::Front as i32
                        } else {
                            o.agent_action
                        };
                        tx.send(act(o.step, proposal)).await.unwrap();
                    }
                    Frame::Step(s) => return Ok(s),
                    Frame::Ended(t) => return Err(t),
                    other => panic!("unexpected {other:?}"),
                }
            }
        };
        let mut before = Vec::new();
        for _ in 0..2 {
            before.push(play().await.expect("the operator's trial runs"));
        }
        assert!(before.iter().all(|s| !s.degraded), "{before:?}");

        // Every simulated trial has stepped with its peers up.
        for (fallback, trial) in &simulated {
            let deadline = Instant::now() + Duration::from_secs(30);
            while get_trial(&channel, trial.id.clone()).await.steps == 0 {
                assert!(Instant::now() < deadline, "{fallback:?}: no first step");
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        }
        agent.kill();
        encoder.kill();
        let down = Instant::now();
        let down_at = micros_now();
        let mut during = Vec::new();
        while down.elapsed() < OUTAGE {
            during.push(play().await.expect("the trial goes on without its peers"));
        }
        let back_at = micros_now();
        let agent = peer("agent", &agent_addr);
        let encoder = peer("encoder", &encoder_addr);
        wait_for_version(&agent.channel().await, true, "shared:1").await;
        wait_for_version(&encoder.channel().await, false, "cvae:1").await;
        let mut after = Vec::new();
        let ended = loop {
            match play().await {
                Ok(s) => after.push(s),
                Err(trial) => break trial,
            }
        };

        // The operator's trial: held (nothing moved) while the peers were
        // down, whole again once they were back, ended by the rules.
        // (The first was decided before the kill, when its observation was
        // shown.)
        assert!(during.len() >= 2, "{during:?}");
        for s in &during[1..] {
            assert!(s.degraded, "step {} during the outage", s.step);
            assert_eq!(s.event, v1::Event::Idle as i32, "{s:?}");
            assert_eq!(s.executed_action, v1::Action::Unspecified as i32);
        }
        let last = after.last().expect("steps after the peers came back");
        assert!(!last.degraded, "recovered by the end: {last:?}");
        assert_ne!(ended.outcome(), v1::TrialOutcome::Terminated, "{ended:?}");
        assert!(ended.error.is_empty(), "{}", ended.error);
        let stored = recorded(&channel, &operator.id).await;
        let streamed: Vec<bool> = before
            .iter()
            .chain(&during)
            .chain(&after)
            .map(|s| s.degraded)
            .collect();
        let kept: Vec<bool> = stored.iter().map(|s| s.degraded).collect();
        assert_eq!(
            kept, streamed,
            "the datastore keeps which steps were degraded"
        );

        // The simulated humans' trials.
        for (fallback, trial) in simulated {
            let (_, ended) = watch(&channel, &trial.id).await;
            assert!(
                matches!(
                    ended.outcome(),
                    v1::TrialOutcome::Goal
                        | v1::TrialOutcome::Trapped
                        | v1::TrialOutcome::Truncated
                ),
                "{fallback:?}: {ended:?}"
            );
            assert!(ended.error.is_empty(), "{fallback:?}: {}", ended.error);
            let steps = recorded(&channel, &trial.id).await;
            assert_eq!(steps.len() as u32, ended.steps, "{fallback:?}");
            assert!(
                steps.iter().any(|s| s.degraded),
                "{fallback:?}: no degraded step"
            );
            assert!(!steps[0].degraded, "{fallback:?}: the first step was whole");
            let last = steps.last().unwrap();
            assert!(!last.degraded, "{fallback:?}: recovered by the end");
            // Steps decided (within the 1 s budget before their time) while
            // both peers were down, with a margin.
            let both_down = |s: &&v1::Step| {
                let at = s.time.as_ref().map_or(0, tandem_wire::micros_of_timestamp);
                at > down_at + 2_000_000 && at < back_at
            };
            let outage: Vec<&v1::Step> = steps.iter().filter(both_down).collect();
            assert!(
                !outage.is_empty(),
                "{fallback:?}: no step while both were down"
            );
            for s in outage {
                assert!(s.degraded, "{fallback:?}: {s:?}");
                let held = s.event == v1::Event::Idle as i32;
                match fallback {
                    // The human's proposal stood in (a least-noisy human
                    // always proposes).
                    v1::Fallback::Human => {
                        let proposed = s.human_action != v1::Action::Unspecified as i32;
                        assert_eq!(held, !proposed, "{s:?}");
                        assert_eq!(s.agent_action, s.human_action, "{s:?}");
                    }
                    v1::Fallback::Hold => assert!(held, "{s:?}"),
                    // The planner stood in: the machine moved.
                    _ => assert!(!held && s.agent_action != 0, "{s:?}"),
                }
                // z1 = 0: the encoder was down too.
                assert!(s.z1.iter().all(|&z| z == 0.0), "{s:?}");
            }
        }
        drop((agent, encoder, orchestrator, up));
    });
}

/// Reads a job's progress until it reports a step of training.
async fn first_progress(channel: &tonic::transport::Channel, id: &str) {
    let mut stream = TrainerClient::new(channel.clone())
        .watch_job(v1::WatchJobRequest { id: id.to_owned() })
        .await
        .unwrap()
        .into_inner();
    while let Some(p) = stream.message().await.unwrap() {
        if p.step > 0 && p.state() == v1::JobState::Running {
            return;
        }
    }
    panic!("job {id} ended without training");
}

/// A trainer killed (SIGKILL) in the middle of a job: the next trainer on
/// the same directory lists the job FAILED with the reason, and the job
/// that had finished as it was.
#[test]
fn a_job_a_killed_trainer_left_running_fails_with_the_reason() {
    e2e(async move {
        let dir = TempDir::new().unwrap();
        let registry = dir.path().join("registry");
        let registry = registry.to_str().unwrap();
        let trainer = |listen: &str| {
            Process::start(&["trainer", "--listen", listen, "--registry-dir", registry])
        };
        let first = trainer("127.0.0.1:0");
        let channel = first.channel().await;
        let pretrain = |steps: u64| StartJobRequest {
            stage: v1::Stage::Pretrain as i32,
            config: tandem_wire::json_to_struct(serde_json::json!({ "steps": steps })),
            ..StartJobRequest::default()
        };
        let (done, _) = run_job(&channel, pretrain(2048)).await;
        assert_eq!(done.state(), v1::JobState::Succeeded, "{done:?}");
        let long = TrainerClient::new(channel.clone())
            .start_job(pretrain(100_000_000))
            .await
            .unwrap()
            .into_inner();
        first_progress(&channel, &long.id).await;
        // The journal has it running, with its progress (it is rewritten
        // within 250 ms of a change).
        let journal = dir.path().join("registry").join("jobs.json");
        let deadline = Instant::now() + Duration::from_secs(10);
        let running = |j: &str| {
            j.contains(&long.id) && j.contains("\"state\":2") && j.contains(",100000000,")
        };
        while !std::fs::read_to_string(&journal).is_ok_and(|j| running(&j)) {
            assert!(
                Instant::now() < deadline,
                "the journal never showed the job running"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        first.kill();

        let second = trainer("127.0.0.1:0");
        let channel = second.channel().await;
        let jobs = TrainerClient::new(channel.clone())
            .list_jobs(v1::ListJobsRequest {})
            .await
            .unwrap()
            .into_inner()
            .jobs;
        assert_eq!(jobs.len(), 2, "{jobs:?}");
        assert_eq!(jobs[0], done, "the finished job, as it was");
        assert_eq!(jobs[1].id, long.id);
        assert_eq!(jobs[1].state(), v1::JobState::Failed);
        assert!(
            jobs[1].error.contains("stopped while the job was running"),
            "{}",
            jobs[1].error
        );
        // Watching it ends at once, with its last progress.
        let mut stream = TrainerClient::new(channel)
            .watch_job(v1::WatchJobRequest { id: long.id })
            .await
            .unwrap()
            .into_inner();
        let last = stream.message().await.unwrap().expect("its last progress");
        assert!(last.step > 0, "{last:?}");
        assert_eq!(last.total_steps, 100_000_000);
        // That one message carries the final state, and the stream ends
        // cleanly: no extra 0/0 report.
        assert_eq!(last.state(), v1::JobState::Failed, "{last:?}");
        assert_eq!(stream.message().await.unwrap(), None);
    });
}
