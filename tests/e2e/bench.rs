//! `tandem bench platform --floor --json`, run small: the floor is
//! measured, and every ratio is the platform's figure over the floor's.

use std::process::Command;

use serde_json::Value;

use crate::support::{e2e, succeeds};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

#[test]
fn the_platform_bench_measures_its_floor_and_reports_ratios_to_it() {
    e2e(async {
        let mut command = Command::new(env!("CARGO_BIN_EXE_tandem"));
        command.args([
            "bench",
            "platform",
            "--floor",
            "--json",
            "--steps",
            "60",
            "--concurrent",
            "4",
            "--seconds",
            "1",
            "--idle",
            "10",
        ]);
        let out = succeeds(command).await;
        let report: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
        let f = |v: &Value| v.as_f64().unwrap_or_else(|| panic!("a number: {v}"));
        let floor = &report["floor"];
        assert!(f(&floor["unary_calls_per_s"]) > 0.0, "{report}");
        assert_eq!(floor["ping_pong"]["samples"], 60, "one sample a round trip");
        assert!(f(&floor["ping_pong"]["p50_us"]) > 0.0);
        let ratio = &report["vs_floor"];
        assert!(close(
            f(&ratio["throughput"]),
            f(&report["throughput_steps_per_s"]) / f(&floor["unary_calls_per_s"])
        ));
        assert!(close(
            f(&ratio["client_step_p50"]),
            f(&report["client_step"]["p50_us"]) / f(&floor["ping_pong"]["p50_us"])
        ));
        assert!(close(
            f(&ratio["client_step_p99"]),
            f(&report["client_step"]["p99_us"]) / f(&floor["ping_pong"]["p99_us"])
        ));
        assert!(f(&report["client_step"]["samples"]) >= 60.0);
        // The server's CPU a step: something, and never more than the
        // machine's cores could give it over the run.
        let cpu = f(&report["server_cpu_us_per_step"]);
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as f64;
        assert!(cpu > 0.0, "{report}");
        assert!(
            cpu * f(&report["throughput_steps_per_s"]) <= cores * 1e6 * 1.05,
            "more CPU than {cores} cores: {report}"
        );
    });
}
