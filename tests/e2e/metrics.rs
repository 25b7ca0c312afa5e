//! Prometheus metrics: each service run as its own process (as in a
//! container) serves `/metrics` on its `--metrics` port, the text parses,
//! and its figures move with the work it does: a recorded shared trial
//! (orchestrator, agent, encoder, datastore), a Stage I job (trainer), a
//! WebSocket session (gateway). The same port answers gRPC health in
//! plaintext, for Kubernetes' probes.

use std::collections::BTreeSet;

use prometheus_parse::{Scrape, Value};
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::{self, StartJobRequest};
use tempfile::TempDir;
use tonic::transport::Endpoint;
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;

use crate::stack::Peers;
use crate::support::{Process, e2e, run_job, run_watched, shared_spec};
use crate::wait_for_version;
use crate::web::{hear_type, http, say, try_socket};

/// One scrape: the samples, after checking every line is a comment or a
/// `name{labels} value` sample (the parser below skips lines it does not
/// know, so it alone would accept garbage).
async fn scrape(addr: &str) -> Scrape {
    let (status, body) = http(addr, "GET", "/metrics", None).await;
    assert_eq!(status, 200, "{body}");
    let text = body.as_str().expect("plain text").to_owned();
    for line in text
        .lines()
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
    {
        let (name, value) = line.rsplit_once(' ').expect("a sample line has a value");
        let bare = name.split('{').next().unwrap();
        assert!(
            !bare.is_empty()
                && bare.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_')
                && bare
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':'),
            "bad metric name in {line:?}"
        );
        assert!(
            name == bare || (name.ends_with('}') && name.contains("=\"")),
            "bad labels in {line:?}"
        );
        assert!(
            matches!(value, "+Inf" | "-Inf" | "NaN") || value.parse::<f64>().is_ok(),
            "bad value in {line:?}"
        );
    }
    Scrape::parse(text.lines().map(|l| Ok(l.to_owned()))).expect("Prometheus text")
}

/// The sum of a counter's or gauge's samples (a histogram's count) named
/// `metric` whose labels include `label` (`("", "")`: any).
fn total(scrape: &Scrape, metric: &str, label: (&str, &str)) -> f64 {
    scrape
        .samples
        .iter()
        .filter(|s| s.metric == metric)
        .filter(|s| label.0.is_empty() || s.labels.get(label.0) == Some(label.1))
        .map(|s| match &s.value {
            Value::Counter(v) | Value::Gauge(v) | Value::Untyped(v) => *v,
            Value::Histogram(buckets) => buckets
                .iter()
                .find(|b| b.less_than.is_infinite())
                .map_or(0.0, |b| b.count),
            Value::Summary(_) => panic!("{metric} is a summary"),
        })
        .sum()
}

fn names(scrape: &Scrape) -> BTreeSet<String> {
    scrape.samples.iter().map(|s| s.metric.clone()).collect()
}

#[test]
fn every_service_serves_metrics_that_move_with_its_work() {
    e2e(async move {
        let dir = TempDir::new().unwrap();
        let path = |p: &str| dir.path().join(p).to_str().unwrap().to_owned();
        let metrics = ["--metrics", "127.0.0.1:0"];
        let trainer = Process::start(
            &[
                &[
                    "trainer",
                    "--listen",
                    "127.0.0.1:0",
                    "--registry-dir",
                    &path("registry"),
                ][..],
                &metrics,
            ]
            .concat(),
        );
        let agent =
            Process::model_service("agent", "127.0.0.1:0", &trainer.addr, &path("a"), &metrics);
        let encoder = Process::model_service(
            "encoder",
            "127.0.0.1:0",
            &trainer.addr,
            &path("e"),
            &metrics,
        );
        let peers = Peers {
            agent: &agent.addr,
            encoder: &encoder.addr,
            registry: &trainer.addr,
        };
        let orchestrator = Process::orchestrator(&peers, dir.path(), &metrics);
        let gateway = Process::start(
            &[
                &[
                    "gateway",
                    "--listen",
                    "127.0.0.1:0",
                    "--orchestrator",
                    &orchestrator.addr,
                    "--trainer",
                    &trainer.addr,
                ][..],
                &metrics,
            ]
            .concat(),
        );
        let gateway_web = gateway.addr.trim_start_matches("http://").to_owned();
        let all = [&trainer, &agent, &encoder, &orchestrator, &gateway];

        // The ops port answers gRPC health without TLS or a token.
        for p in all {
            let channel = Endpoint::from_shared(format!("http://{}", p.metrics()))
                .unwrap()
                .connect()
                .await
                .expect("the metrics port takes gRPC");
            let health = HealthClient::new(channel)
                .check(HealthCheckRequest::default())
                .await
                .expect("health answers")
                .into_inner();
            assert_eq!(health.status(), ServingStatus::Serving, "{}", p.line);
        }

        wait_for_version(&agent.channel().await, true, "shared:1").await;
        wait_for_version(&encoder.channel().await, false, "cvae:1").await;
        let before: Vec<Scrape> = {
            let mut v = Vec::new();
            for p in all {
                v.push(scrape(&p.metrics()).await);
            }
            v
        };
        let started = |s: &Scrape| total(s, "tandem_trials_started_total", ("", ""));

        // The work.
        let spec = v1::TrialSpec {
            record: true,
            ..shared_spec(v1::HumanPreset::LeastNoisy)
        };
        let channel = orchestrator.channel().await;
        let (started_trial, streamed, _) = run_watched(&channel, spec).await;
        let trial = OrchestratorClient::new(channel)
            .get_trial(v1::GetTrialRequest {
                id: started_trial.id,
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(trial.state(), v1::TrialState::Ended);
        let steps = streamed.len() as f64;
        assert!(steps > 0.0);
        let (job, _) = run_job(
            &trainer.channel().await,
            StartJobRequest {
                stage: v1::Stage::Pretrain as i32,
                config: tandem_wire::json_to_struct(serde_json::json!({ "steps": 2048 })),
                ..StartJobRequest::default()
            },
        )
        .await;
        assert_eq!(job.state(), v1::JobState::Succeeded, "{job:?}");
        let mut socket = try_socket(&gateway_web, &[]).await.expect("a WebSocket");
        // The handshake's answer comes before the gateway runs the session;
        // a pong comes from the running session, so it is counted by then.
        say(&mut socket, serde_json::json!({ "v": 1, "type": "ping" })).await;
        hear_type(&mut socket, "pong").await;
        let gateway_open = scrape(&gateway.metrics()).await;
        drop(socket);

        let after: Vec<Scrape> = {
            let mut v = Vec::new();
            for p in all {
                v.push(scrape(&p.metrics()).await);
            }
            v
        };
        let [trainer_m, agent_m, encoder_m, orchestrator_m, gateway_m] = &after[..] else {
            unreachable!()
        };
        let o0 = &before[3];
        let moved = |a: &Scrape, b: &Scrape, metric: &str, label: (&str, &str)| {
            total(a, metric, label) - total(b, metric, label)
        };

        // The orchestrator: one trial started and ended, each step timed once
        // and through each hop, each step written.
        assert_eq!(started(orchestrator_m) - started(o0), 1.0);
        assert_eq!(
            moved(
                orchestrator_m,
                o0,
                "tandem_trials_started_total",
                ("kind", "shared")
            ),
            1.0,
            "{:?}",
            names(orchestrator_m)
        );
        assert_eq!(
            moved(
                orchestrator_m,
                o0,
                "tandem_trials_ended_total",
                ("outcome", trial.outcome().as_str_name())
            ),
            1.0
        );
        assert_eq!(
            moved(orchestrator_m, o0, "tandem_step_seconds", ("", "")),
            steps
        );
        for hop in ["agent", "encoder", "datastore_queue"] {
            let calls = moved(orchestrator_m, o0, "tandem_step_hop_seconds", ("hop", hop));
            assert!(calls >= steps, "{hop}: {calls} calls for {steps} steps");
        }
        assert_eq!(
            moved(
                orchestrator_m,
                o0,
                "tandem_datastore_steps_written_total",
                ("", "")
            ),
            steps
        );
        assert!(
            moved(
                orchestrator_m,
                o0,
                "tandem_datastore_write_seconds",
                ("", "")
            ) >= 1.0
        );
        assert_eq!(
            total(orchestrator_m, "tandem_trials_running", ("", "")),
            0.0
        );

        // The agent and the encoder answered every step, in batches.
        assert!(
            moved(
                agent_m,
                &before[1],
                "tandem_agent_decisions_total",
                ("", "")
            ) >= steps
        );
        assert!(moved(agent_m, &before[1], "tandem_agent_batch_size", ("", "")) >= 1.0);
        assert!(
            moved(
                encoder_m,
                &before[2],
                "tandem_encoder_encodings_total",
                ("", "")
            ) >= steps
        );
        assert!(moved(encoder_m, &before[2], "tandem_encoder_batch_size", ("", "")) >= 1.0);

        // The trainer: the job's rate and figures, and its end.
        assert!(
            total(
                trainer_m,
                "tandem_training_spr",
                ("stage", "STAGE_PRETRAIN")
            ) > 0.0
        );
        assert!(
            total(
                trainer_m,
                "tandem_training_step",
                ("stage", "STAGE_PRETRAIN")
            ) > 0.0
        );
        assert_eq!(
            moved(
                trainer_m,
                &before[0],
                "tandem_training_jobs_ended_total",
                ("state", "JOB_STATE_SUCCEEDED")
            ),
            1.0
        );

        // The gateway counts its open WebSocket sessions.
        assert_eq!(
            total(&gateway_open, "tandem_websocket_sessions", ("", "")),
            1.0
        );
        assert_eq!(
            moved(
                gateway_m,
                &before[4],
                "tandem_websocket_sessions_total",
                ("", "")
            ),
            1.0
        );

        // Every metric the shipped Grafana dashboard plots is one a service
        // serves.
        let served: BTreeSet<String> = after
            .iter()
            .chain([&gateway_open])
            .flat_map(names)
            .collect();
        let dashboard: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../deploy/observability/grafana/dashboards/tandem.json"
            ))
            .unwrap(),
        )
        .unwrap();
        for panel in dashboard["panels"].as_array().unwrap() {
            for target in panel["targets"].as_array().unwrap() {
                let expr = target["expr"].as_str().unwrap();
                for word in expr.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_')) {
                    if let Some(base) = word.strip_prefix("tandem_") {
                        let base = ["_bucket", "_sum", "_count"]
                            .iter()
                            .find_map(|s| base.strip_suffix(s))
                            .unwrap_or(base);
                        assert!(
                            served.contains(&format!("tandem_{base}")),
                            "the dashboard plots tandem_{base}, which no service serves ({served:?})"
                        );
                    }
                }
            }
        }
    });
}
