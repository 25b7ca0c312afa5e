//! One owner per trial (issue 33, findings 1 and 2), against real
//! processes: a second orchestrator on a datastore another one holds
//! refuses to start and names the holder; a killed holder's trials are
//! taken over at once by the next one; and a replica that stalls past its
//! lease is fenced: the database refuses its writes, its client is told
//! ABORTED, and it stops, with nothing of its trial written after the end
//! the survivor recorded.

use std::process::{Command, Stdio};

use tandem_datastore::Datastore;
use tandem_proto::v1;
use tempfile::TempDir;
use tokio_stream::StreamExt;

use crate::support::{
    FreshDatabase, PATIENCE, Process, e2e, eventually, get_trial, open_join, start_client_trial,
};
use crate::{join, play_right};

fn orchestrator_args<'a>(datastore: &'a str, cache: &'a str) -> Vec<&'a str> {
    vec![
        "orchestrator",
        "--listen",
        "127.0.0.1:0",
        "--datastore",
        datastore,
        "--cache",
        cache,
    ]
}

/// Runs `tandem ARGS…` to its exit (within [`PATIENCE`]): its status and
/// what it wrote to stderr.
async fn refused(args: Vec<String>) -> (std::process::ExitStatus, String) {
    let run = tokio::task::spawn_blocking(move || {
        Command::new(env!("CARGO_BIN_EXE_tandem"))
            .args(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .output()
            .expect("tandem runs")
    });
    let out = tokio::time::timeout(PATIENCE, run)
        .await
        .expect("the second orchestrator exits instead of serving")
        .unwrap();
    (
        out.status,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_second_orchestrator_on_a_held_sqlite_datastore_refuses_and_names_the_holder() {
    e2e(async move {
        let dir = TempDir::new().unwrap();
        let url = format!("sqlite://{}", dir.path().join("tandem.db").display());
        let cache = |n: &str| dir.path().join(n).to_str().unwrap().to_owned();
        let (c1, c2, c3, c4) = (cache("c1"), cache("c2"), cache("c3"), cache("c4"));
        let first = Process::start(&orchestrator_args(&url, &c1));
        let a = first.channel().await;
        let open = start_client_trial(&a).await;

        // A second one on the same file: refused, the holder named; the
        // first one's trial is left alone.
        let args = orchestrator_args(&url, &c2)
            .into_iter()
            .map(str::to_owned)
            .collect();
        let (status, stderr) = refused(args).await;
        assert!(!status.success(), "{stderr}");
        assert!(
            stderr.contains("held by the sole orchestrator")
                && stderr.contains(&format!("pid {}", first.pid())),
            "{stderr}"
        );
        assert_eq!(
            get_trial(&a, open.clone()).await.state(),
            v1::TrialState::WaitingForHuman
        );

        // Killed, its lease is known dead at once (its process is gone):
        // the next one starts and marks its open trial interrupted.
        first.kill();
        let third = Process::start(&orchestrator_args(&url, &c3));
        let c = third.channel().await;
        let t = get_trial(&c, open.clone()).await;
        assert_eq!(t.outcome(), v1::TrialOutcome::Interrupted, "{t:?}");
        // Stopped cleanly, it gives the lease up: the next one starts.
        assert!(third.stop().success());
        let fourth = Process::start(&orchestrator_args(&url, &c4));
        fourth.channel().await;
    });
}

#[test]
fn a_replica_stalled_past_its_lease_is_fenced_its_client_told_and_nothing_written_after_the_end() {
    e2e(async move {
        let database = FreshDatabase::create("tandem_fencing").await;
        let dir = TempDir::new().unwrap();
        let start = |replica: &str| {
            let cache = dir.path().join(replica);
            let mut args = orchestrator_args(&database.url, cache.to_str().unwrap());
            args.extend(["--replica", replica, "--lease-seconds", "1"]);
            Process::start(&args)
        };
        let (r1, r2) = (start("r1"), start("r2"));
        let (a, b) = (r1.channel().await, r2.channel().await);

        // A client plays three steps of a trial on r1.
        let id = start_client_trial(&a).await;
        let (tx, mut frames) = open_join(a.clone(), join(&id)).await.unwrap();
        play_right(&tx, &mut frames, 3).await;

        // r1 stalls (SIGSTOP: swap, a paused VM) past its lease: r2 takes
        // its trial over as interrupted (read from the datastore: a call
        // through r2 would be forwarded to the stalled owner until then).
        // Only once its three steps are stored: a step the client saw but
        // the recorder had not yet committed is r1's to lose when fenced.
        let store = Datastore::connect(&database.url).await.unwrap();
        eventually("r1 stores the three steps", || async {
            (store.steps(&id, 0).await.unwrap().len() == 3).then_some(())
        })
        .await;
        r1.signal("STOP");
        let ended_us = eventually("r2 marks r1's trial interrupted", || async {
            let row = store.trial(&id).await.unwrap();
            (row.outcome == Some(v1::TrialOutcome::Interrupted)).then_some(row.ended_us)
        })
        .await
        .expect("an end time");
        r1.signal("CONT");

        // Back, r1 finds its lease gone: its client is told, and it stops.
        let told = loop {
            let next = tokio::time::timeout(PATIENCE, frames.next())
                .await
                .expect("the client hears within the patience")
                .expect("the stream ends with a status");
            if let Err(status) = next {
                break status;
            }
        };
        assert_eq!(told.code(), tonic::Code::Aborted, "{told:?}");
        assert!(told.message().contains("lost its lease"), "{told:?}");
        let status = r1.exited().await;
        assert!(!status.success(), "r1 exits with an error: {status:?}");

        // In the datastore: the end r2 recorded, kept; the three steps, and
        // no step after the end.
        let row = store.trial(&id).await.unwrap();
        assert_eq!(
            (row.outcome, row.ended_us),
            (Some(v1::TrialOutcome::Interrupted), Some(ended_us))
        );
        assert_eq!(
            get_trial(&b, id.clone()).await.outcome(),
            v1::TrialOutcome::Interrupted
        );
        let steps = store.steps(&id, 0).await.unwrap();
        assert_eq!(steps.len(), 3, "the steps before the stall, and no more");
        assert!(steps.iter().all(|s| s.time_us <= ended_us), "{steps:?}");
        store.close().await;

        // r2 serves on.
        let other = start_client_trial(&b).await;
        assert!(other.starts_with("r2."), "{other}");
        drop((tx, r2));
        database.remove().await;
    });
}
