//! The `tandem env` commands, run as a real process.

use std::path::PathBuf;

use assert_cmd::Command;
use predicates::str::contains;
use serde_json::Value;
use tempfile::TempDir;

fn tandem() -> Command {
    Command::cargo_bin("tandem").unwrap()
}

/// Runs `tandem ARGS…`, which must fail and say `needle` on stderr.
fn refused<S: AsRef<std::ffi::OsStr>>(args: &[S], needle: &str) {
    tandem()
        .args(args)
        .assert()
        .failure()
        .stderr(contains(needle));
}

fn write(dir: &TempDir, name: &str, text: &str) -> PathBuf {
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// The JSON lines `tandem ARGS… FILE` prints, succeeding.
fn lines_of(args: &[&str], file: &std::path::Path) -> Vec<Value> {
    let out = tandem().args(args).arg(file).assert().success();
    json_lines(&out.get_output().stdout)
}

fn json_lines(out: &[u8]) -> Vec<Value> {
    String::from_utf8_lossy(out)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

const LAYOUT: &str =
    r#"{"trees": [[0,0,0],[2,0,0],[0,0,0],[1,3,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#;

#[test]
fn sample_is_seeded_and_prints_one_valid_layout_per_line() {
    let run = |seed: &str| {
        tandem()
            .args(["env", "sample", "--seed", seed, "--count", "5"])
            .assert()
            .success()
            .get_output()
            .stdout
            .clone()
    };
    let a = run("3");
    assert_eq!(a, run("3"));
    assert_ne!(a, run("4"));
    let layouts = json_lines(&a);
    assert_eq!(layouts.len(), 5);
    for layout in layouts {
        let trees = layout["trees"].as_array().unwrap();
        assert_eq!(trees.len(), 8);
        assert!(trees.iter().all(|s| s.as_array().unwrap().len() == 3));
        assert_eq!(trees[0][0], 0);
    }
}

#[test]
fn sample_honours_the_config_file() {
    let dir = TempDir::new().unwrap();
    let config = write(&dir, "c.json", r#"{"n_c": 4, "n_r": 2}"#);
    for layout in lines_of(&["env", "sample", "--count", "2", "--config"], &config) {
        let trees = layout["trees"].as_array().unwrap();
        assert_eq!(trees.len(), 4);
        assert_eq!(trees[0].as_array().unwrap().len(), 2);
    }
}

#[test]
fn trace_prints_every_step_with_the_state_after_it() {
    let dir = TempDir::new().unwrap();
    let layout = write(&dir, "l.json", LAYOUT);
    let steps = lines_of(
        &["env", "trace", "--actions", "0,2,3,1", "--layout"],
        &layout,
    );
    assert_eq!(steps.len(), 4);
    assert_eq!(steps[0]["step"], 1);
    assert_eq!(steps[0]["action"], 0);
    assert_eq!(steps[0]["event"], "cut");
    assert_eq!(steps[0]["reward"], 40);
    assert_eq!(steps[0]["pos"], serde_json::json!([1, 0]));
    assert_eq!(steps[0]["payload"], 2);
    assert_eq!(steps[0]["trees"][1][0], 0);
    assert_eq!(steps[0]["s3"][0], 7, "storage is a subgoal while carrying");
    assert_eq!(steps[1]["event"], "move");
    assert_eq!(steps[1]["reward"], -12);
    assert_eq!(steps[3]["event"], "store");
    assert_eq!(steps[3]["terminated"], false);
    assert_eq!(steps[3]["truncated"], false);
}

#[test]
fn the_plan_replays_through_trace_to_its_return_and_the_goal() {
    let dir = TempDir::new().unwrap();
    let layout = write(&dir, "l.json", LAYOUT);
    let plan = lines_of(&["env", "plan", "--layout"], &layout).remove(0);
    let actions: Vec<String> = plan["actions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.to_string())
        .collect();
    let steps = lines_of(
        &["env", "trace", "--actions", &actions.join(","), "--layout"],
        &layout,
    );
    let total: i64 = steps.iter().map(|s| s["reward"].as_i64().unwrap()).sum();
    assert_eq!(total, plan["return"].as_i64().unwrap());
    let last = steps.last().unwrap();
    assert_eq!(last["event"], "goal");
    assert_eq!(last["terminated"], true);
}

/// `--options` adds the plan as π_E's options, timed by π_MA, and its
/// clusters; a machine that cannot reach the grid is refused with the ring.
#[test]
fn plan_with_options_prints_timed_options_and_clusters() {
    let dir = TempDir::new().unwrap();
    let layout = write(&dir, "l.json", LAYOUT);
    let plan = lines_of(&["env", "plan", "--options", "--layout"], &layout).remove(0);
    let actions = plan["actions"].as_array().unwrap();
    let steps = plan["steps"].as_array().unwrap();
    assert_eq!(steps.len(), actions.len());
    for (step, action) in steps.iter().zip(actions) {
        assert_eq!(
            step["action"].as_str().unwrap(),
            ["left", "right", "front", "back"][action.as_u64().unwrap() as usize]
        );
        assert!(
            step["motion_s"].as_f64().unwrap() > 0.0,
            "a plan never takes a blocked action: {step}"
        );
    }
    let clusters = plan["clusters"].as_array().unwrap();
    assert!(!clusters.is_empty());
    let reward: i64 = clusters.iter().map(|c| c["reward"].as_i64().unwrap()).sum();
    assert_eq!(reward, plan["return"].as_i64().unwrap());
    let time: f64 = clusters.iter().map(|c| c["time_s"].as_f64().unwrap()).sum();
    assert!((time - plan["time_s"].as_f64().unwrap()).abs() < 1e-9);

    // --figure draws it.
    let png = dir.path().join("plan.png");
    tandem()
        .args([
            "env",
            "plan",
            "--options",
            "--figure",
            png.to_str().unwrap(),
            "--layout",
        ])
        .arg(&layout)
        .assert()
        .success();
    let bytes = std::fs::read(&png).unwrap();
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 10_000,
        "{} bytes",
        bytes.len()
    );
    let layout = layout.to_str().unwrap();
    for (machine, needle) in [
        (
            r#"{"region": {"inner_radius": 3.0, "ring_width": 2.5}}"#,
            "ring 2's key points",
        ),
        (r#"{"crane": {"stik": 2.0}}"#, "unknown field"),
        (r#"{"crane": {"boom": -1.0}}"#, "lengths must be positive"),
    ] {
        let file = write(&dir, "machine.json", machine);
        let file = file.to_str().unwrap();
        refused(
            &[
                "env",
                "plan",
                "--options",
                "--machine",
                file,
                "--layout",
                layout,
            ],
            needle,
        );
    }
}

#[test]
fn trace_refuses_bad_actions_without_printing_a_partial_trace() {
    let dir = TempDir::new().unwrap();
    let layout = write(&dir, "l.json", LAYOUT);
    // One tree next door: cut, store (goal), then one action too many.
    let single = write(
        &dir,
        "one.json",
        r#"{"trees": [[0,0,0],[1,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#,
    );
    for (layout, actions, needle) in [
        (&layout, "0,4", "action 4 is out of range"),
        (&layout, "0,-1", "out of range"),
        (&layout, "0,x", "invalid"),
        (&single, "0,1,0", "after the episode ended at step 2"),
    ] {
        tandem()
            .args(["env", "trace", "--actions", actions, "--layout"])
            .arg(layout)
            .assert()
            .failure()
            .stdout("")
            .stderr(contains(needle));
    }
}

#[test]
fn bad_layouts_and_configs_exit_non_zero_with_the_reason() {
    let dir = TempDir::new().unwrap();
    let cases = [
        (r#"{"trees": [[0,0,0]]}"#, "1 sectors"),
        (
            r#"{"trees": [[0,0],[1,0],[0,0],[0,0],[0,0],[0,0],[0,0],[0,0]]}"#,
            "rings",
        ),
        (
            r#"{"trees": [[0,0,0],[-2,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#,
            "negative",
        ),
        (
            r#"{"trees": [[3,0,0],[1,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#,
            "storage",
        ),
        ("{not json", "invalid layout JSON"),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        let layout = write(&dir, &format!("bad{i}.json"), text);
        refused(
            &["env", "plan", "--layout", layout.to_str().unwrap()],
            needle,
        );
    }
    let configs = [
        (r#"{"n_c": 1}"#, "n_c must be at least 2"),
        (r#"{"n_r": 0}"#, "n_r must be at least 1"),
        (r#"{"p_max": 0}"#, "p_max must be between"),
        (
            r#"{"max_steps": 0}"#,
            "max_steps must be between 1 and 100000",
        ),
        (
            r#"{"max_steps": 4000000000}"#,
            "max_steps must be between 1 and 100000",
        ),
        (r#"{"n_c": 200, "n_r": 200}"#, "cells"),
        (r#"{"sectors": 8}"#, "unknown field"),
    ];
    for (i, (text, needle)) in configs.iter().enumerate() {
        let config = write(&dir, &format!("c{i}.json"), text);
        refused(
            &["env", "sample", "--config", config.to_str().unwrap()],
            needle,
        );
    }
    refused(
        &["env", "plan", "--layout", "/nonexistent/layout.json"],
        "cannot read",
    );
}

#[test]
fn plan_refuses_layouts_too_large_to_plan() {
    let dir = TempDir::new().unwrap();
    let row = "[200,200,200]";
    let text = format!(r#"{{"trees": [[0,200,200],{}]}}"#, [row; 7].join(","));
    let layout = write(&dir, "huge.json", &text);
    refused(
        &["env", "plan", "--layout", layout.to_str().unwrap()],
        "too many reachable states",
    );
}

#[test]
fn bench_reports_steps_per_second() {
    let out = tandem()
        .args(["env", "bench", "--steps", "20000", "--envs", "8"])
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let v: Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["steps"], 20000);
    assert!(v["steps_per_sec"].as_f64().unwrap() > 0.0);
    refused(&["env", "bench", "--envs", "0"], "--envs");
}

#[test]
fn play_needs_a_terminal() {
    tandem()
        .args(["env", "play"])
        .write_stdin("")
        .assert()
        .failure()
        .stderr(contains("interactive terminal"));
}
