//! `tandem reproduce --quick`, run as a real process on its own in-process
//! platform: the report's structure, numbers that move with the seed, and
//! verdicts that follow the stated rule from the report's own CSV.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use assert_cmd::Command;
use serde_json::Value;
use tempfile::TempDir;

/// Generous for 2 busy cores in a debug build; a hang fails here.
const TIMEOUT: Duration = Duration::from_secs(900);

/// The two-sided 95 % Student t quantile for 1 degree of freedom (from a
/// table, independent of the implementation's statrs).
const T_975_DF1: f64 = 12.706_204_7;
/// The one-sided 80 % quantile for 1 degree of freedom, tan(0.3π) (the t
/// distribution with one degree of freedom is Cauchy's).
const T_80_DF1: f64 = 1.376_381_9;

/// Every Stage III run of a seed.
const RUNS: usize = 21;

fn reproduce(out: &Path) {
    Command::cargo_bin("tandem")
        .unwrap()
        .args(["reproduce", "--quick", "--seeds", "2", "--out"])
        .arg(out)
        .env_remove("TANDEM_SERVER")
        .timeout(TIMEOUT)
        .assert()
        .success();
}

fn csv_rows(path: &Path) -> Vec<BTreeMap<String, String>> {
    let mut reader = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    let header = reader.headers().unwrap().clone();
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            header
                .iter()
                .zip(r.iter())
                .map(|(h, v)| (h.to_owned(), v.to_owned()))
                .collect()
        })
        .collect()
}

fn number(row: &BTreeMap<String, String>, key: &str) -> f64 {
    row[key]
        .parse()
        .unwrap_or_else(|e| panic!("{key} = {:?}: {e}", row[key]))
}

#[test]
fn quick_reproduction_writes_the_whole_report_with_seed_dependent_numbers() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("report");
    reproduce(&out);

    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for section in [
        "## Hypotheses",
        "## Stage I",
        "## Stage II",
        "## Stage III",
        "## Stage IV",
        "## Reward scale",
        "**Rule**",
    ] {
        assert!(md.contains(section), "report.md lacks {section:?}");
    }
    // Every Markdown table row has as many cells as its header.
    let cells = |line: &str| line.replace("\\|", "").matches('|').count();
    let mut header: Option<usize> = None;
    for line in md.lines() {
        if line.starts_with('|') {
            let n = cells(line);
            let h = *header.get_or_insert(n);
            assert_eq!(
                n, h,
                "a table row with {n} separators under a header with {h}: {line}"
            );
        } else {
            header = None;
        }
    }
    // Every figure the report shows exists as a PNG, and every linked CSV.
    for link in md.split("](").skip(1) {
        let target = &link[..link.find(')').unwrap()];
        let path = out.join(target);
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{target}: {e}"));
        if target.ends_with(".png") {
            assert!(bytes.starts_with(b"\x89PNG"), "{target} is not a PNG");
        } else {
            assert!(target.ends_with(".csv"), "unexpected link {target}");
            assert!(
                bytes.iter().filter(|&&b| b == b'\n').count() >= 2,
                "{target} has no rows"
            );
        }
    }

    // Both seeds ran every stage; their numbers differ (nothing constant).
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["seeds"], serde_json::json!([1, 2]));
    let seeds = json["per_seed"].as_array().unwrap();
    assert_eq!(seeds.len(), 2);
    for key in [
        "stage1_final_mean_reward",
        "stage2_final_val_loss",
        "stage1_return_ratio",
    ] {
        let (a, b) = (&seeds[0][key], &seeds[1][key]);
        assert!(a.is_number() && b.is_number(), "{key}: {a} {b}");
        assert_ne!(a, b, "{key} is the same for both seeds");
    }
    let auc = |i: usize| seeds[i]["stage3_auc"].as_object().unwrap().clone();
    assert_eq!(auc(0).len(), RUNS, "every Stage III run: {:?}", auc(0));
    for (scenario, a) in auc(0) {
        assert_ne!(
            a,
            auc(1)[&scenario],
            "{scenario}'s curve is the same for both seeds"
        );
    }
    let curves = csv_rows(&out.join("stage3_curves.csv"));
    for seed in ["1", "2"] {
        let scenarios: std::collections::BTreeSet<&str> = curves
            .iter()
            .filter(|r| r["seed"] == seed)
            .map(|r| r["scenario"].as_str())
            .collect();
        assert_eq!(scenarios.len(), RUNS, "seed {seed}: {scenarios:?}");
    }
    // Every run has checkpoints, the last at its final step.
    let checkpoints = csv_rows(&out.join("stage3_checkpoints.csv"));
    let greedy_mean = |scenario: &str, seed: &str| {
        let r1: Vec<f64> = checkpoints
            .iter()
            .filter(|r| r["scenario"] == scenario && r["seed"] == seed)
            .map(|r| number(r, "mean_r1"))
            .collect();
        assert!(
            r1.len() >= 2,
            "{scenario} seed {seed}: {} checkpoints",
            r1.len()
        );
        r1.iter().sum::<f64>() / r1.len() as f64
    };
    // Stage IV's tables list every test of every human, with its sequences.
    let tests = csv_rows(&out.join("stage4_tests.csv"));
    assert_eq!(tests.len(), 2 * 3 * 3, "2 seeds × 3 humans × 3 tests");
    for t in &tests {
        let steps = number(t, "steps") as usize;
        assert_eq!(t["executed"].split(' ').count(), steps, "{t:?}");
    }
    // The held-out comparison has all five teams for all four humans.
    let held = csv_rows(&out.join("stage4_held_out.csv"));
    assert_eq!(held.len(), 2 * 5 * 4, "{}", held.len());

    // Each verdict is the stated rule applied to the per-seed differences.
    let runs = csv_rows(&out.join("stage3_runs.csv"));
    let rows = csv_rows(&out.join("hypotheses.csv"));
    let ids: std::collections::BTreeSet<&str> =
        rows.iter().map(|r| r["hypothesis"].as_str()).collect();
    for h in [
        "H1",
        "H2",
        "H2·mix",
        "H2·scratch",
        "H3",
        "H4",
        "H4·norm",
        "ref·oracle",
    ] {
        assert!(ids.contains(h), "hypotheses.csv lacks {h}: {ids:?}");
    }
    // H2 is measured on the checkpoints, not on the training reward.
    for (i, seed) in ["1", "2"].into_iter().enumerate() {
        let h2: Vec<_> = rows.iter().filter(|r| r["hypothesis"] == "H2").collect();
        for (column, scenario) in [("a", "s1_z1"), ("b", "s1_no_z1")] {
            let expected = greedy_mean(scenario, seed);
            let got = number(h2[i], column);
            assert!(
                (got - expected).abs() < 1e-6 * (1.0 + expected.abs()),
                "H2 {column}: {got} vs {expected}"
            );
        }
    }
    for h in ids {
        let mine: Vec<_> = rows.iter().filter(|r| r["hypothesis"] == h).collect();
        assert_eq!(mine.len(), 2, "{h}: one row per seed");
        let d: Vec<f64> = mine
            .iter()
            .map(|r| number(r, "a") - number(r, "b"))
            .collect();
        let mean = (d[0] + d[1]) / 2.0;
        let sd = ((d[0] - mean).powi(2) + (d[1] - mean).powi(2)).sqrt();
        let half = T_975_DF1 * sd / 2f64.sqrt();
        let (low, high) = (number(mine[0], "ci_low"), number(mine[0], "ci_high"));
        assert!(
            (low - (mean - half)).abs() < 1e-6 * (1.0 + half.abs()),
            "{h}: {low} vs {}",
            mean - half
        );
        assert!(
            (high - (mean + half)).abs() < 1e-6 * (1.0 + half.abs()),
            "{h}: {high}"
        );
        // The minimum detectable effect at 80 % power, from the same spread.
        let detectable = (T_975_DF1 + T_80_DF1) * sd / 2f64.sqrt();
        let got = number(mine[0], "detectable");
        assert!(
            (got - detectable).abs() < 1e-6 * (1.0 + detectable),
            "{h}: detectable {got} vs {detectable}"
        );
        let verdict = mine[0]["verdict"].as_str();
        let by_interval = if high < 0.0 {
            "not supported"
        } else if low > 0.0 {
            "supported"
        } else {
            "inconclusive"
        };
        // H1 also needs Scenario 1's π_sh to succeed with the expert.
        let holds = h != "H1" || {
            let s1: Vec<f64> = runs
                .iter()
                .filter(|r| r["scenario"] == "s1_z1")
                .map(|r| number(r, "success_rate"))
                .collect();
            s1.iter().sum::<f64>() / s1.len() as f64 >= 0.95
        };
        let expected = if holds { by_interval } else { "not supported" };
        assert_eq!(verdict, expected, "{h}");
        assert!(
            md.contains(&format!("**{verdict}**")),
            "report.md shows {h}'s verdict"
        );
    }
}
