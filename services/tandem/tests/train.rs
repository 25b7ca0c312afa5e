//! `tandem train …` and `tandem eval`, run as a real process.

use std::path::PathBuf;

use assert_cmd::Command;
use predicates::str::contains;
use serde_json::Value;
use tempfile::TempDir;

fn tandem() -> Command {
    Command::cargo_bin("tandem").unwrap()
}

fn asset(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../models/assets")
        .join(name)
}

fn stdout_json(cmd: &mut Command) -> Value {
    let out = cmd.assert().success().get_output().stdout.clone();
    serde_json::from_slice(&out).unwrap()
}

#[test]
fn pretrain_writes_a_loadable_policy_and_a_json_summary() {
    let dir = TempDir::new().unwrap();
    let config = dir.path().join("grid.json");
    std::fs::write(
        &config,
        r#"{"n_c": 4, "n_r": 2, "p_max": 2, "max_steps": 40}"#,
    )
    .unwrap();
    let out = dir.path().join("policy");
    let summary = stdout_json(
        tandem()
            .args([
                "train",
                "pretrain",
                "--steps",
                "4096",
                "--eval-layouts",
                "10",
                "--json",
            ])
            .arg("--config")
            .arg(&config)
            .arg("--out")
            .arg(&out),
    );
    for key in ["steps", "wall_s", "spr", "success_rate", "return_ratio"] {
        assert!(summary[key].is_number(), "{key} in {summary}");
    }
    assert_eq!(summary["steps"], 4096);
    for file in [
        "model.safetensors",
        "manifest.json",
        "metrics.csv",
        "curves.png",
    ] {
        assert!(out.join(file).is_file(), "{file}");
    }
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert!(csv.starts_with("steps,wall_s,spr,"), "{csv}");
    assert_eq!(csv.lines().count(), 3, "a header and one row per update");
    // The saved policy evaluates on its own grid, and is refused on another.
    let eval = stdout_json(
        tandem()
            .args(["eval", "--layouts", "5", "--json", "--policy"])
            .arg(&out),
    );
    assert_eq!(eval["layouts"], 5);
    // A config that is missing, then one of another grid (the default).
    let config = dir.path().join("default.json");
    for (written, needle) in [(false, "cannot read"), (true, "does not fit")] {
        if written {
            std::fs::write(&config, "{}").unwrap();
        }
        tandem()
            .args(["eval", "--policy"])
            .arg(&out)
            .arg("--config")
            .arg(&config)
            .assert()
            .failure()
            .stderr(contains(needle));
    }
}

#[test]
fn eval_scores_the_shipped_policies() {
    let grid = stdout_json(
        tandem()
            .args(["eval", "--layouts", "50", "--json", "--policy"])
            .arg(asset("pretrain")),
    );
    assert!(grid["success_rate"].as_f64().unwrap() >= 0.9, "{grid}");
    // The shipped π_sh with its surrogate and cVAE, and `how` many episodes.
    let shared = |how: [&str; 2]| {
        stdout_json(
            tandem()
                .args(["eval", how[0], how[1], "--json", "--policy"])
                .arg(asset("shared"))
                .arg("--surrogate")
                .arg(asset("pretrain"))
                .arg("--cvae")
                .arg(asset("cvae")),
        )
    };
    let table = shared(["--layouts", "5"]);
    // π_sh, its masked twin, the human alone, Stage I, the copilot: four humans each.
    let rows = table["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 5 * 4);
    assert_eq!(rows[0]["team"], "shared");
    assert_eq!(rows[0]["human"], "expert");
    assert_eq!(rows[1]["results"].as_array().unwrap().len(), 5);
    assert!(rows[0]["follow_optimal"].as_f64().is_some(), "{}", rows[0]);
    assert!(
        rows[0]["follow_not_optimal"].is_null(),
        "the expert is never wrong"
    );
    let alpha = table["copilot_alpha"].as_f64().unwrap();
    assert!(alpha > 0.0 && alpha < 1.0);
    // The paper's tables: every test of every team on one start layout.
    let fixed = shared(["--tests", "4"]);
    let rows = fixed["rows"].as_array().unwrap();
    let optima: std::collections::HashSet<i64> = rows
        .iter()
        .flat_map(|r| r["results"].as_array().unwrap())
        .map(|e| e["optimum"].as_i64().unwrap())
        .collect();
    assert_eq!(optima.len(), 1, "one start layout: {optima:?}");
    let first = &rows[0]["results"].as_array().unwrap()[0];
    let steps = first["steps"].as_u64().unwrap() as usize;
    assert_eq!(first["aa"].as_array().unwrap().len(), steps);
    assert_eq!(first["ha"].as_array().unwrap().len(), steps);
    for (model, needle) in [("shared", "--surrogate"), ("cvae", "not a policy")] {
        tandem()
            .args(["eval", "--policy"])
            .arg(asset(model))
            .assert()
            .failure()
            .stderr(contains(needle));
    }
}

#[test]
fn record_then_cvae_and_bad_records_are_named() {
    let dir = TempDir::new().unwrap();
    let data = dir.path().join("trials.jsonl");
    for (human, append) in [("expert", false), ("random", true)] {
        let mut cmd = tandem();
        cmd.args([
            "train",
            "record",
            "--episodes",
            "4",
            "--human",
            human,
            "--out",
        ])
        .arg(&data);
        if append {
            cmd.arg("--append");
        }
        cmd.assert().success();
    }
    let text = std::fs::read_to_string(&data).unwrap();
    let first: Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    for key in ["trial", "human", "step", "pos", "payload", "s3", "a_h"] {
        assert!(!first[key].is_null(), "{key}");
    }
    let out = dir.path().join("cvae");
    let summary = stdout_json(
        tandem()
            .args(["train", "cvae", "--epochs", "2", "--json", "--data"])
            .arg(&data)
            .arg("--surrogate")
            .arg(asset("pretrain"))
            .arg("--out")
            .arg(&out),
    );
    assert_eq!(summary["trials"], 8);
    assert!(
        summary["final_val_loss"].as_f64().unwrap() < summary["initial_val_loss"].as_f64().unwrap()
    );
    let bad = dir.path().join("bad.jsonl");
    std::fs::write(
        &bad,
        format!("{}\n{{\"trial\": 3}}\n", text.lines().next().unwrap()),
    )
    .unwrap();
    tandem()
        .args(["train", "cvae", "--data"])
        .arg(&bad)
        .arg("--surrogate")
        .arg(asset("pretrain"))
        .arg("--out")
        .arg(dir.path().join("x"))
        .assert()
        .failure()
        .stderr(contains("line 2"));
    tandem()
        .args(["train", "record", "--human", "sloppy", "--out"])
        .arg(dir.path().join("y"))
        .assert()
        .failure()
        .stderr(contains("unknown human preset"));
    // PPO settings training cannot run are refused before it starts.
    for (ppo, words) in [
        (r#"{"batch_size": 0}"#, "ppo.batch_size must be positive"),
        (
            r#"{"discount_by": {"machine_time": {"seconds": 2}}}"#,
            "Stage I",
        ),
    ] {
        tandem()
            .args(["train", "shared", "--ppo", ppo, "--pretrained"])
            .arg(asset("pretrain"))
            .arg("--cvae")
            .arg(asset("cvae"))
            .arg("--out")
            .arg(dir.path().join("z"))
            .assert()
            .failure()
            .stderr(contains(words));
    }
}
