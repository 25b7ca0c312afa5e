//! Tokens and roles on every gRPC service (issue 13, "no authentication"):
//! each role is refused what it may not do and allowed what it may, the
//! web UI and the CLI work with their tokens, and a server off loopback
//! does not start open.

use serde_json::json;
use tandem_proto::v1::datastore_client::DatastoreClient;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::studies_client::StudiesClient;
use tandem_proto::v1::trainer_client::TrainerClient;
use tandem_proto::v1::{
    self, DeleteTrialsRequest, JoinTrialRequest, ListJobsRequest, ListTrialsRequest,
    StartTrialRequest, TerminateTrialRequest, join_trial_request, join_trial_response,
};
use tandem_serving::auth::{AuthChannel, Bearer, Role, authed};
use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tonic::Code;

use crate::accounts::{login_cookie, with_tokens};
use crate::support::{cli, e2e, open_join, terminate};
use crate::web::{http, http_full};

fn client_trial(name: &str) -> StartTrialRequest {
    StartTrialRequest {
        spec: Some(v1::TrialSpec {
            seed: Some(5),
            human: Some(v1::HumanSpec {
                kind: Some(v1::human_spec::Kind::Client(v1::ClientHuman {
                    name: name.to_owned(),
                })),
            }),
            record: true,
            ..v1::TrialSpec::default()
        }),
    }
}

/// Joins trial `id` as `name` (see [`open_join`]).
async fn join_as(
    channel: &AuthChannel,
    id: &str,
    name: &str,
) -> Result<
    (
        mpsc::Sender<JoinTrialRequest>,
        tonic::Streaming<v1::JoinTrialResponse>,
    ),
    tonic::Status,
> {
    let join = JoinTrialRequest {
        kind: Some(join_trial_request::Kind::Join(v1::Join {
            trial_id: id.to_owned(),
            name: name.to_owned(),
        })),
    };
    open_join(channel.clone(), join).await
}

#[test]
fn each_role_is_refused_what_it_may_not_do_and_allowed_what_it_may() {
    e2e(async move {
        let (_data, up, [ada, eve, rex, root]) = with_tokens([
            ("ada", Role::Operator),
            ("eve", Role::Operator),
            ("rex", Role::Researcher),
            ("root", Role::Admin),
        ])
        .await;
        let plain = up.channel().await;
        let with = |token: Option<&str>| authed(plain.clone(), Bearer::new(token).unwrap());
        let (nobody, ada_ch, eve_ch, rex_ch, root_ch) = (
            with(None),
            with(Some(&ada)),
            with(Some(&eve)),
            with(Some(&rex)),
            with(Some(&root)),
        );

        // Nobody: refused everything but health.
        let refused = OrchestratorClient::new(nobody.clone())
            .list_trials(ListTrialsRequest::default())
            .await
            .unwrap_err();
        assert_eq!(refused.code(), Code::Unauthenticated, "{refused}");
        let wrong = OrchestratorClient::new(with(Some("tdm_not-a-token")))
            .list_trials(ListTrialsRequest::default())
            .await
            .unwrap_err();
        assert_eq!(wrong.code(), Code::Unauthenticated, "{wrong}");
        let health = tonic_health::pb::health_client::HealthClient::new(plain.clone())
            .check(tonic_health::pb::HealthCheckRequest {
                service: "tandem.v1.Orchestrator".into(),
            })
            .await;
        assert!(health.is_ok(), "health stays open: {health:?}");

        // A researcher runs trials; an operator joins only its own.
        let trial = OrchestratorClient::new(rex_ch.clone())
            .start_trial(client_trial("ada"))
            .await
            .unwrap()
            .into_inner();
        let theirs = join_as(&eve_ch, &trial.id, "eve").await.unwrap_err();
        assert_eq!(theirs.code(), Code::PermissionDenied, "{theirs}");
        let (tx, mut frames) = join_as(&ada_ch, &trial.id, "ada").await.unwrap();
        let first = frames.next().await.unwrap().unwrap().kind.unwrap();
        let join_trial_response::Kind::Observation(o) = first else {
            panic!("expected an observation, got {first:?}");
        };
        tx.send(JoinTrialRequest {
            kind: Some(join_trial_request::Kind::Action(v1::HumanActionFrame {
                step: o.step,
                action: 3,
            })),
        })
        .await
        .unwrap();
        loop {
            match frames.next().await.unwrap().unwrap().kind.unwrap() {
                join_trial_response::Kind::Step(_) => break,
                join_trial_response::Kind::Observation(_) => {}
                other => panic!("unexpected {other:?}"),
            }
        }
        for denied in [
            OrchestratorClient::new(ada_ch.clone())
                .start_trial(client_trial("ada"))
                .await
                .unwrap_err(),
            OrchestratorClient::new(ada_ch.clone())
                .terminate_trial(TerminateTrialRequest {
                    id: trial.id.clone(),
                })
                .await
                .unwrap_err(),
            TrainerClient::new(ada_ch.clone())
                .list_jobs(ListJobsRequest {})
                .await
                .unwrap_err(),
            DatastoreClient::new(rex_ch.clone())
                .delete_trials(DeleteTrialsRequest {
                    trial_ids: vec![trial.id.clone()],
                })
                .await
                .unwrap_err(),
            ModelRegistryClient::new(rex_ch.clone())
                .publish(tokio_stream::iter(vec![v1::ModelChunk::default()]))
                .await
                .unwrap_err(),
            // Refused by the guard, before the service could say NOT_FOUND.
            StudiesClient::new(rex_ch.clone())
                .delete_study(v1::DeleteStudyRequest {
                    study: "none".into(),
                    trials: true,
                })
                .await
                .unwrap_err(),
        ] {
            assert_eq!(denied.code(), Code::PermissionDenied, "{denied}");
        }
        TrainerClient::new(rex_ch.clone())
            .list_jobs(ListJobsRequest {})
            .await
            .expect("a researcher lists jobs");
        let ended = terminate(&rex_ch, trial.id.clone()).await;
        assert_eq!(ended.outcome(), v1::TrialOutcome::Terminated);

        // An admin publishes (a garbage upload gets past the guard to the
        // registry's own check) and deletes.
        let garbage = ModelRegistryClient::new(root_ch.clone())
            .publish(tokio_stream::iter(vec![v1::ModelChunk::default()]))
            .await
            .unwrap_err();
        assert_eq!(garbage.code(), Code::InvalidArgument, "{garbage}");
        let deleted = DatastoreClient::new(root_ch.clone())
            .delete_trials(DeleteTrialsRequest {
                trial_ids: vec![trial.id.clone()],
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(deleted.deleted, 1);

        // The web UI has logins from the same file, and calls the services
        // with the process's own token.
        let anonymous = json!({"mode": "manual", "operator": "ada"});
        let (status, body) = http(up.web(), "POST", "/api/v1/trials", Some(anonymous)).await;
        assert_eq!(status, 401, "{body}");
        let cookie = login_cookie(up.web(), &ada).await;
        let (status, _, body) = http_full(
            up.web(),
            "POST",
            "/api/v1/trials",
            &[("cookie", &cookie)],
            Some(json!({"mode": "manual", "operator": "ada"})),
        )
        .await;
        assert_eq!(status, 201, "{body}");

        // The CLI: refused without a token, served with one.
        let out = cli(&up.addr, &["trial", "list"]).await;
        assert!(!out.status.success());
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("token"),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let out = cli(&up.addr, &["trial", "list", "--token", &rex]).await;
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // A password in `--server` is never printed back: not when the
        // server refuses the call, not when nothing answers there.
        let closed = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let nobody = closed.local_addr().unwrap().to_string();
        drop(closed);
        for (addr, said) in [
            (&up.addr, "refused the call"),
            (&nobody, "cannot reach Tandem"),
        ] {
            let out = cli(&format!("http://ann:s3cret@{addr}"), &["trial", "list"]).await;
            let told = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "{told}");
            assert!(told.contains(said), "{told}");
            assert!(
                told.contains("ann:***@") && !told.contains("s3cret"),
                "{told}"
            );
        }
        up.stop().await;
    });
}
