//! `tandem bench soak` for a minute, as CI runs it: a real `tandem up` under
//! many recorded trials, then the audit of its datastore.

use assert_cmd::Command;

#[test]
fn a_one_minute_soak_loses_and_duplicates_no_step() {
    let out = Command::cargo_bin("tandem")
        .unwrap()
        .args([
            "bench",
            "soak",
            "--minutes",
            "1",
            "--concurrent",
            "100",
            "--sample-seconds",
            "15",
            "--json",
        ])
        // A minute of trials, their last ones, the stop and the audit.
        .timeout(std::time::Duration::from_secs(240))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    for zero in [
        "lost_steps",
        "duplicated_steps",
        "gap_steps",
        "out_of_order_steps",
        "unacknowledged_steps",
        "interrupted_trials",
    ] {
        assert_eq!(report[zero], 0, "{zero}: {report}");
    }
    // Trials ran, and the datastore holds every step that was streamed.
    let streamed = report["steps_streamed"].as_u64().unwrap();
    assert!(report["trials"].as_u64().unwrap() >= 100, "{report}");
    assert_eq!(report["steps_stored"].as_u64().unwrap(), streamed);
    assert!(report["step_latency"]["p99_us"].as_f64().unwrap() > 0.0);
    // A sample at the start, every 15 s, and at the end.
    assert!(report["memory"].as_array().unwrap().len() >= 5, "{report}");
}
