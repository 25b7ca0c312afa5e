//! Model promotion (issue 13, Found 8: a 20k-step Stage I job started from
//! the research page scored success 0.035 and the live agent used it at
//! once). A job's model is a candidate; it goes live only when it beats the
//! live version on the job's own evaluation, or when an admin promotes it;
//! the page shows the candidate's numbers first. An admin's promotion passes
//! the same gate unless forced, and the version's history records who
//! forced it (issue 33, finding 4).

use serde_json::json;
use tandem_proto::v1::agent_client::AgentClient;
use tandem_proto::v1::trainer_client::TrainerClient;
use tandem_proto::v1::{self, ListJobsRequest, PrepareRequest, WatchJobRequest};
use tandem_serving::auth::{AuthChannel, Bearer, Role, authed};

use crate::accounts::{login_cookie, publish_untrained, with_tokens};
use crate::support::{all, cli, e2e};
use crate::web::http_full;

/// Starts a 20k-step Stage I job from the page (published as `pretrain`)
/// and waits for its end over gRPC.
async fn page_job(web: &str, cookie: &str, trainer: &mut TrainerClient<AuthChannel>) -> v1::Job {
    let (status, _, body) = http_full(
        web,
        "POST",
        "/api/v1/jobs",
        &[("cookie", cookie)],
        Some(json!({"stage": "pretrain", "config": {"steps": 20000, "seed": 1}})),
    )
    .await;
    assert_eq!(status, 201, "{body}");
    let id = body["id"].as_str().unwrap().to_owned();
    let progress = trainer
        .watch_job(WatchJobRequest { id: id.clone() })
        .await
        .unwrap()
        .into_inner();
    all(progress).await;
    let jobs = trainer.list_jobs(ListJobsRequest {}).await.unwrap();
    let job = jobs.into_inner().jobs.into_iter().find(|j| j.id == id);
    let job = job.expect("the job is listed");
    assert_eq!(job.state(), v1::JobState::Succeeded, "{}", job.error);
    job
}

/// The version the agent serves for `pretrain` (its live one).
async fn agent_pretrain(agent: &mut AgentClient<AuthChannel>) -> String {
    agent
        .prepare(PrepareRequest {
            model_version: "pretrain".into(),
        })
        .await
        .unwrap()
        .into_inner()
        .version
}

/// `pretrain:VERSION`'s history as `tandem model list --json` shows it:
/// each entry's kind and who made it.
async fn history_of(addr: &str, token: &str, version: u64) -> Vec<(String, String)> {
    let out = cli(
        addr,
        &[
            "model", "list", "--name", "pretrain", "--json", "--token", token,
        ],
    )
    .await;
    assert!(out.status.success(), "{out:?}");
    let listed = String::from_utf8_lossy(&out.stdout);
    let line = listed
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .find(|v| v["version"] == version)
        .unwrap_or_else(|| panic!("pretrain:{version} in {listed}"));
    line["history"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["kind"].as_str().unwrap().to_owned(),
                e["by"].as_str().unwrap().to_owned(),
            )
        })
        .collect()
}

#[test]
fn a_jobs_model_goes_live_only_when_it_beats_the_live_one_or_an_admin_promotes_it() {
    e2e(async move {
        let (_data, up, [rex, root]) =
            with_tokens([("rex", Role::Researcher), ("root", Role::Admin)]).await;
        let researcher = authed(up.channel().await, Bearer::new(Some(&rex)).unwrap());
        let mut trainer = TrainerClient::new(researcher.clone());
        let mut agent = AgentClient::new(researcher.clone());
        assert_eq!(agent_pretrain(&mut agent).await, "pretrain:1");
        // The researcher's page logs in.
        let cookie = login_cookie(up.web(), &rex).await;

        // The Found case: a short job does not beat the shipped model, so it
        // stays a candidate and nothing serves it.
        let job = page_job(up.web(), &cookie, &mut trainer).await;
        assert_eq!(job.model_version, "pretrain:2");
        let gate = job.evaluation.clone().expect("the job's gate");
        assert_eq!(
            (gate.metric.as_str(), gate.live_version, gate.promoted),
            ("return_ratio", 1, false),
            "{gate:?}"
        );
        assert!(gate.candidate < gate.live, "{gate:?}");
        assert!(
            gate.verdict.contains("does not beat pretrain:1"),
            "{gate:?}"
        );
        assert_eq!(agent_pretrain(&mut agent).await, "pretrain:1");

        // The page shows the candidate's numbers beside the live version's.
        let (status, _, body) = http_full(
            up.web(),
            "GET",
            "/api/v1/models",
            &[("cookie", &cookie)],
            None,
        )
        .await;
        assert_eq!(status, 200, "{body}");
        let models = body["models"].as_array().unwrap();
        let find = |version: u64| {
            models
                .iter()
                .find(|m| m["name"] == "pretrain" && m["version"] == version)
                .unwrap_or_else(|| panic!("pretrain:{version} in {body}"))
        };
        let (candidate, live) = (find(2), find(1));
        assert_eq!(
            (candidate["live"].as_bool(), live["live"].as_bool()),
            (Some(false), Some(true))
        );
        assert_eq!(candidate["evaluation"]["promoted"], false);
        assert_eq!(candidate["evaluation"]["live"].as_f64(), Some(gate.live));
        assert_eq!(
            candidate["metrics"]["success_rate"].as_f64(),
            job.metrics.get("success_rate").copied()
        );

        // A researcher may not promote. An admin's promotion passes the
        // gate: the candidate does not beat pretrain:1, so it is refused
        // with the verdict; forced, it goes live, and its history says who.
        let promote = ["model", "promote", "pretrain:2", "--json"];
        let out = cli(&up.addr, &[&promote[..], &["--token", &rex]].concat()).await;
        assert!(!out.status.success(), "{out:?}");
        let said = String::from_utf8_lossy(&out.stderr);
        assert!(said.contains("admin"), "{said}");
        let out = cli(&up.addr, &[&promote[..], &["--token", &root]].concat()).await;
        assert!(!out.status.success(), "{out:?}");
        let said = String::from_utf8_lossy(&out.stderr);
        assert!(
            said.contains("does not beat pretrain:1") && said.contains("force"),
            "{said}"
        );
        assert_eq!(agent_pretrain(&mut agent).await, "pretrain:1");
        let forced = [&promote[..], &["--force", "--token", &root]].concat();
        let out = cli(&up.addr, &forced).await;
        assert!(out.status.success(), "{out:?}");
        assert_eq!(agent_pretrain(&mut agent).await, "pretrain:2");
        let history = history_of(&up.addr, &root, 2).await;
        assert_eq!(
            history,
            [
                ("published".to_owned(), format!("job {}", job.id)),
                ("refused".to_owned(), "root".to_owned()),
                ("forced".to_owned(), "root".to_owned()),
            ]
        );
        let out = cli(
            &up.addr,
            &["model", "rollback", "pretrain", "--token", &root],
        )
        .await;
        assert!(out.status.success(), "{out:?}");
        assert_eq!(agent_pretrain(&mut agent).await, "pretrain:1");

        // Against a worse live model (an untrained net an admin put live),
        // the same job beats it and goes live by itself.
        publish_untrained(&up.addr, &root, true).await;
        assert_eq!(agent_pretrain(&mut agent).await, "pretrain:3");
        let job = page_job(up.web(), &cookie, &mut trainer).await;
        let gate = job.evaluation.clone().expect("the job's gate");
        assert_eq!((gate.live_version, gate.promoted), (3, true), "{gate:?}");
        assert!(gate.candidate > gate.live, "{gate:?}");
        assert_eq!(job.model_version, "pretrain:4");
        assert_eq!(agent_pretrain(&mut agent).await, "pretrain:4");

        // With the untrained net live again, the first candidate beats it:
        // the admin's promotion passes the gate without --force.
        let out = cli(
            &up.addr,
            &["model", "rollback", "pretrain", "--token", &root],
        )
        .await;
        assert!(out.status.success(), "{out:?}");
        assert_eq!(agent_pretrain(&mut agent).await, "pretrain:3");
        let out = cli(&up.addr, &[&promote[..], &["--token", &root]].concat()).await;
        assert!(out.status.success(), "{out:?}");
        assert_eq!(agent_pretrain(&mut agent).await, "pretrain:2");
        let history = history_of(&up.addr, &root, 2).await;
        assert_eq!(
            history.last().unwrap(),
            &("promoted".to_owned(), "root".to_owned())
        );
        up.stop().await;
    });
}
