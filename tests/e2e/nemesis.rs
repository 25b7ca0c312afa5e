//! `tandem bench faults`, a short schedule on each datastore (issue 33,
//! item 7): orchestrators killed, paused, cut off from PostgreSQL and their
//! backends terminated while clients play; the checker then finds no
//! anomaly of any kind. The checker's own power (each kind of anomaly found
//! in a datastore that has it) is tested in its unit tests.

use std::process::Command;

use serde_json::Value;

use crate::support::{e2e, succeeds};

/// Runs the suite with `args` and returns its report.
async fn faults(args: &[&str]) -> Value {
    let mut command = Command::new(env!("CARGO_BIN_EXE_tandem"));
    command.args(["bench", "faults", "--json"]).args(args);
    let out = succeeds(command).await;
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

fn n(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("a count: {v}"))
}

/// What every run must show: trials played and stored through the faults,
/// and no anomaly.
fn played_through(report: &Value) {
    assert!(n(&report["trials_started"]) >= 10, "{report}");
    assert!(n(&report["ends_seen"]) >= 5, "{report}");
    assert!(n(&report["steps_acknowledged_durable"]) > 0, "{report}");
    assert!(n(&report["steps_stored"]) >= n(&report["steps_acknowledged_durable"]));
    assert_eq!(n(&report["anomalies_total"]), 0, "{report}");
}

#[test]
fn three_replicas_on_postgres_under_the_nemesis_lose_nothing_and_never_share_a_trial() {
    e2e(async {
        let report = faults(&[
            "--datastore",
            "postgres",
            "--replicas",
            "3",
            "--minutes",
            "1",
            "--seed",
            "33",
        ])
        .await;
        let f = &report["faults"];
        for kind in ["kills", "pauses", "cuts", "backend_rounds"] {
            assert!(n(&f[kind]) > 0, "no {kind}: {report}");
        }
        // Stalls past the lease happened, so trials were taken over.
        assert!(
            n(&f["pauses_past_lease"]) + n(&f["cuts_past_lease"]) > 0,
            "{report}"
        );
        played_through(&report);
    });
}

#[test]
fn the_sole_sqlite_orchestrator_killed_and_paused_loses_nothing() {
    e2e(async {
        let report = faults(&["--datastore", "sqlite", "--minutes", "0.5", "--seed", "33"]).await;
        let f = &report["faults"];
        assert!(n(&f["kills"]) > 0 && n(&f["pauses"]) > 0, "{report}");
        assert_eq!(n(&f["cuts"]) + n(&f["backend_rounds"]), 0);
        assert!(
            report["outcomes"]["interrupted"].as_u64().unwrap_or(0) > 0,
            "{report}"
        );
        played_through(&report);
    });
}
