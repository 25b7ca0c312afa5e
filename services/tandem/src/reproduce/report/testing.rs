//! Stage IV in the report: test trials, the team verdicts, the reward scale.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use tandem_trainer::failure::FailureCounts;
use tandem_trainer::shaping::{Comparison, ShapingRow};

use crate::reproduce::pipeline::{LITERAL, MAIN, NORMALISED, STAGE_FOUR_HUMANS, SeedRun, row};
use crate::reproduce::stats::{mean_sd, pm};

use super::hypotheses::{per_seed, rate};
use super::shaping::{SHAPING_HEADER, shaping_csv_row};
use super::tables::{Csv, num, opt, sequence};

/// The paper's Stage IV rewards per test (its Tables 5–7 averages), for the
/// reward-scale section.
const PAPER_TEST_REWARDS: (f64, f64) = (12.5, 24.3);

pub(super) fn stage_four(
    md: &mut String,
    dir: &Path,
    runs: &[SeedRun],
    platform_tests: usize,
) -> Result<()> {
    writeln!(
        md,
        "## Stage IV: shared testing of the shipped recipe's π_sh (`{MAIN}`)\n"
    )?;
    let Some(first) = runs.first() else {
        return Ok(());
    };
    writeln!(
        md,
        "One fixed start layout like the paper's, the same for every seed (an optimal episode of 26 steps: five tree cells on three trips to storage): `{}`. Tables 2–4: the AA, HA and executed sequences of the first test per human (seed {}); −1 is \"no action\" (HA) or \"nothing moved\" (executed).\n",
        serde_json::to_string(&first.stage4.layout)?,
        first.seed
    )?;
    sequences(md, first)?;
    tests_csv(dir, runs)?;
    paper_tables(md, first)?;
    comparisons(md, dir, runs)?;
    platform_job(md, dir, runs, platform_tests)
}

/// Tables 2–4: the sequences of the first test per human of seed `first`.
fn sequences(md: &mut String, first: &SeedRun) -> Result<()> {
    for r in crate::reproduce::pipeline::shared_rows(&first.stage4.fixed) {
        if let Some(e) = r.results.first() {
            writeln!(
                md,
                "**{}** human: AA `{}` · HA `{}` · executed `{}`\n",
                r.human.name(),
                sequence(&e.aa),
                sequence(&e.ha),
                sequence(&e.executed)
            )?;
        }
    }
    Ok(())
}

/// Every seed's tests on the fixed layout, as CSV.
fn tests_csv(dir: &Path, runs: &[SeedRun]) -> Result<()> {
    let mut tests = Csv::create(
        dir,
        "stage4_tests.csv",
        &[
            "seed",
            "human",
            "test",
            "steps",
            "ha_interactions",
            "aa_followed",
            "reward",
            "r1",
            "r2",
            "success",
            "aa",
            "ha",
            "executed",
        ],
    )?;
    for r in runs {
        for row in crate::reproduce::pipeline::shared_rows(&r.stage4.fixed) {
            for (i, e) in row.results.iter().enumerate() {
                tests.row([
                    r.seed.to_string(),
                    row.human.name().to_owned(),
                    i.to_string(),
                    e.steps.to_string(),
                    e.ha_interactions.to_string(),
                    e.aa_followed.to_string(),
                    num(e.return_),
                    e.r1.to_string(),
                    num(e.r2),
                    u8::from(e.success).to_string(),
                    sequence(&e.aa),
                    sequence(&e.ha),
                    sequence(&e.executed),
                ])?;
            }
        }
    }
    tests.finish()?;
    Ok(())
}

/// Tables 5–7: seed `first`'s tests per human, with their averages.
fn paper_tables(md: &mut String, first: &SeedRun) -> Result<()> {
    writeln!(
        md,
        "Tables 5–7 (seed {}; every seed's tests in [stage4_tests.csv](stage4_tests.csv)):\n",
        first.seed
    )?;
    for row in crate::reproduce::pipeline::shared_rows(&first.stage4.fixed) {
        writeln!(
            md,
            "*{}* human\n\n| test | steps | HA interactions | AA followed | reward | success |\n| --- | --- | --- | --- | --- | --- |",
            row.human.name()
        )?;
        for (i, e) in row.results.iter().enumerate() {
            writeln!(
                md,
                "| {} | {} | {} | {} | {:.1} | {} |",
                i + 1,
                e.steps,
                e.ha_interactions,
                e.aa_followed,
                e.return_,
                u8::from(e.success)
            )?;
        }
        writeln!(
            md,
            "| avg. | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} |\n",
            row.mean_steps,
            row.mean_ha_interactions,
            row.mean_aa_followed,
            row.mean_return,
            row.success_rate
        )?;
    }
    Ok(())
}

/// Every team on the held-out layouts and the fixed one, as CSV and
/// tables, and the verdicts.
fn comparisons(md: &mut String, dir: &Path, runs: &[SeedRun]) -> Result<()> {
    let Some(first) = runs.first() else {
        return Ok(());
    };
    let mut held = Csv::create(dir, "stage4_held_out.csv", &SHAPING_HEADER)?;
    let mut fixed = Csv::create(dir, "stage4_fixed_layout.csv", &SHAPING_HEADER)?;
    for r in runs {
        for row in &r.stage4.held_out.rows {
            held.row(shaping_csv_row(r.seed, row))?;
        }
        for row in &r.stage4.fixed.rows {
            fixed.row(shaping_csv_row(r.seed, row))?;
        }
    }
    held.finish()?;
    fixed.finish()?;
    writeln!(
        md,
        "On {} held-out layouts per human, every team on the same episodes (best copilot α per seed: {}). `masked`: the same π_sh shown \"no action\" whatever the human proposes.\n",
        first.stage4.held_out.rows.first().map_or(0, |r| r.episodes),
        runs.iter()
            .map(|r| format!("{}", r.stage4.held_out.copilot_alpha))
            .collect::<Vec<_>>()
            .join(", ")
    )?;
    teams_table(md, runs, |r| &r.stage4.held_out)?;
    writeln!(
        md,
        "\nThe same teams on the fixed start layout ({} tests per human and seed, α chosen on as many validation layouts):\n",
        first.stage4.fixed.rows.first().map_or(0, |r| r.episodes)
    )?;
    teams_table(md, runs, |r| &r.stage4.fixed)?;
    writeln!(
        md,
        "\n([held-out CSV](stage4_held_out.csv), [fixed-layout CSV](stage4_fixed_layout.csv))\n"
    )?;
    team_verdicts(md, runs)?;
    Ok(())
}

/// The trainer's Stage IV job on the platform: its metrics over the seeds.
fn platform_job(
    md: &mut String,
    dir: &Path,
    runs: &[SeedRun],
    platform_tests: usize,
) -> Result<()> {
    let mut platform = Csv::create(dir, "stage4_platform.csv", &["seed", "metric", "value"])?;
    let mut keys: Vec<String> = Vec::new();
    for r in runs {
        for (k, v) in &r.stage4.platform.job.metrics {
            platform.row([r.seed.to_string(), k.clone(), num(*v)])?;
            if !keys.contains(k) {
                keys.push(k.clone());
            }
        }
    }
    platform.finish()?;
    keys.sort();
    writeln!(
        md,
        "The trainer's Stage IV job on the platform ({platform_tests} test trials per human on the orchestrator, each on a fresh layout, z1 from the encoder service, each step checked against the exact planner):\n\n| metric | value |\n| --- | --- |"
    )?;
    for k in keys {
        writeln!(
            md,
            "| {k} | {} |",
            pm(&per_seed(runs, |r| r.stage4.platform.metric(&k)), 3)
        )?;
    }
    writeln!(md, "\n([CSV](stage4_platform.csv))\n")?;
    Ok(())
}

/// Every team beside the others, per human: rates pooled over steps and,
/// in brackets, the mean of the per-episode rates (one long looping episode
/// weighs in a pooled rate as much as several short ones).
fn teams_table(
    md: &mut String,
    runs: &[SeedRun],
    of: impl Fn(&SeedRun) -> &Comparison,
) -> Result<()> {
    writeln!(
        md,
        "| human | team | success | unfinished (all seeds) | follow \\| optimal (per episode) | follow \\| not optimal (per episode) | ΣR1 | ΣR2 | return |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    )?;
    for human in STAGE_FOUR_HUMANS {
        for team in ["shared", "masked", "human_alone", "agent_alone", "copilot"] {
            let rows: Vec<&ShapingRow> = runs
                .iter()
                .filter_map(|r| row(of(r), team, human))
                .collect();
            if rows.is_empty() {
                continue;
            }
            let v = |f: &dyn Fn(&ShapingRow) -> f64, d| {
                pm(&rows.iter().map(|r| f(r)).collect::<Vec<_>>(), d)
            };
            let mut failures = FailureCounts::default();
            for r in &rows {
                for e in &r.results {
                    failures.record(e.failure);
                }
            }
            writeln!(
                md,
                "| {} | {} | {} | {} | {} ({}) | {} ({}) | {} | {} | {} |",
                human.name(),
                team,
                v(&|r| r.success_rate, 3),
                failures.describe(),
                v(&|r| rate(r.follow_optimal), 3),
                v(&|r| rate(r.episode_follow_optimal), 3),
                v(&|r| rate(r.follow_not_optimal), 3),
                v(&|r| rate(r.episode_follow_not_optimal), 3),
                v(&|r| r.mean_r1, 0),
                v(&|r| r.mean_r2, 1),
                v(&|r| r.mean_return, 0),
            )?;
        }
    }
    Ok(())
}

/// Where the team beats both the human alone and the agent alone (by mean
/// ΣR1 over the seeds), per human.
pub(super) fn team_verdicts(md: &mut String, runs: &[SeedRun]) -> Result<()> {
    writeln!(
        md,
        "Shared autonomy earns its name where the team beats both the human alone and the agent alone. By mean ΣR1 per episode (literal, so c does not favour the team):\n"
    )?;
    for human in STAGE_FOUR_HUMANS {
        let mean = |team: &str| {
            mean_sd(
                &runs
                    .iter()
                    .filter_map(|r| row(&r.stage4.held_out, team, human))
                    .map(|r| r.mean_r1)
                    .collect::<Vec<_>>(),
            )
            .0
        };
        let (team, alone, agent) = (mean("shared"), mean("human_alone"), mean("agent_alone"));
        let word = if team > alone && team > agent {
            "beats both"
        } else if team > alone {
            "beats the human alone, not the agent alone"
        } else if team > agent {
            "beats the agent alone, not the human alone"
        } else {
            "beats neither"
        };
        writeln!(
            md,
            "- {}: π_sh {team:.0}, human alone {alone:.0}, agent alone {agent:.0} — {word}.",
            human.name()
        )?;
        for member in ["human_alone", "agent_alone", "copilot"] {
            let seeds: Vec<String> = runs
                .iter()
                .flat_map(|r| &r.stage4.held_out.members)
                .filter(|m| m.human == human && m.member == member)
                .map(|m| {
                    format!(
                        "{:+.2} {} {}",
                        m.effect.mean,
                        m.effect.interval(),
                        m.verdict
                    )
                })
                .collect();
            if !seeds.is_empty() {
                writeln!(
                    md,
                    "  - π_sh − {member}, paired over the episodes, per seed: {}",
                    seeds.join("; ")
                )?;
            }
        }
    }
    writeln!(md)?;
    Ok(())
}

pub(super) fn reward_scale(md: &mut String, dir: &Path, runs: &[SeedRun]) -> Result<()> {
    writeln!(md, "## Reward scale: literal against normalised R1\n")?;
    writeln!(
        md,
        "The same recipe (four presets, warm start) trained at DESIGN's literal `c1·R1` (−20 a move, +4000 the goal) and with R1 normalised (R1/20: −1 a move, so `c2·R2` ∈ {{−10, 0, +10}} weighs as much as a step), scored with the medium human on the held-out layouts, and the mean reward of one Stage IV test on the fixed layout beside the paper's {}–{} (its Tables 5–7).\n",
        PAPER_TEST_REWARDS.0, PAPER_TEST_REWARDS.1
    )?;
    let mut csv = Csv::create(
        dir,
        "reward_scale.csv",
        &[
            "seed",
            "scale",
            "follow_optimal",
            "follow_not_optimal",
            "success_rate",
            "mean_r1",
            "mean_return",
        ],
    )?;
    writeln!(
        md,
        "| R1 scale | follow \\| optimal | follow \\| not optimal | success | ΣR1 | return per episode |\n| --- | --- | --- | --- | --- | --- |"
    )?;
    for key in [LITERAL, NORMALISED] {
        for r in runs {
            let s = &r.run(key).shared;
            csv.row([
                r.seed.to_string(),
                key.to_owned(),
                opt(s.follow_optimal),
                opt(s.follow_not_optimal),
                num(s.success_rate),
                num(s.mean_r1),
                num(s.mean_return),
            ])?;
        }
        let v =
            |f: &dyn Fn(&ShapingRow) -> f64, d| pm(&per_seed(runs, |r| f(&r.run(key).shared)), d);
        writeln!(
            md,
            "| {key} | {} | {} | {} | {} | {} |",
            v(&|s| rate(s.follow_optimal), 3),
            v(&|s| rate(s.follow_not_optimal), 3),
            v(&|s| s.success_rate, 3),
            v(&|s| s.mean_r1, 0),
            v(&|s| s.mean_return, 1),
        )?;
    }
    csv.finish()?;
    let test_reward = |r: &SeedRun| {
        let rows: Vec<f64> = crate::reproduce::pipeline::shared_rows(&r.stage4.fixed)
            .map(|row| row.mean_return)
            .collect();
        mean_sd(&rows).0
    };
    let literal = per_seed(runs, test_reward);
    let (m, _) = mean_sd(&literal);
    writeln!(
        md,
        "\nAt the literal scale a Stage IV test on the fixed layout returns {} (mean over the three humans), {:.0}× the top of the paper's {}–{}; the normalised scale divides its R1 part by 20. ([CSV](reward_scale.csv))\n",
        pm(&literal, 1),
        m / PAPER_TEST_REWARDS.1,
        PAPER_TEST_REWARDS.0,
        PAPER_TEST_REWARDS.1,
    )?;
    Ok(())
}
