//! Stage III in the report: the shared policies' curves and follow rates.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use tandem_proto::v1::JobProgress;
use tandem_trainer::report::{Band, PALETTE, plot_bands};
use tandem_trainer::shaping::ShapingRow;

use crate::reproduce::pipeline::{LITERAL, MAIN, NORMALISED, SCENARIOS, Scenario, SeedRun};
use crate::reproduce::stats::pm;

use super::hypotheses::{THRESHOLD, auc, checkpoint_auc, per_seed, rate, steps_to};
use super::tables::{Csv, band, num, opt};

pub(super) fn stage_three(
    md: &mut String,
    dir: &Path,
    runs: &[SeedRun],
    checkpoint_every: u64,
) -> Result<()> {
    writeln!(md, "## Stage III: shared training\n")?;
    writeln!(
        md,
        "PPO on the assist MDP (batch 64, lr 1e-4, the platform's Stage III defaults otherwise: warm start from Stage I at temperature 3, GAE λ 0.5, literal R1 unless said); the `guided` runs (the shipped recipe) add a cross-entropy term towards the exact planner's advice for the human's proposal — follow it when it is optimal, else the optimal action closest to it — at lr 3e-4; the reward and the MDP are the same. Scenario 1 and 3 train with the expert preset, Scenario 2 with the noisy `medium` preset (noisy(0.5, expert) — the paper's Appendix B perturbation); the paper's z1 \"fine-tuned to the expert\" is a cVAE trained on the expert's trials only, so in Scenario 2 it is mismatched. The four presets mixed per episode are the setting where z1 can matter (the agent cannot see tree counts or obstacles, the human can, and how far to trust a proposal depends on who proposes it): there z1 is on, zeroed, shuffled (the encoder's z1 of the seat's previous episode, step for step: the same values, no tie to the human proposing) or an oracle one-hot of the preset (the most any z1 could tell), each warm-started and from scratch (fresh orthogonal weights). Each run is then scored greedily on the held-out layouts with its scenario's human, beside the Stage I policy on the same episodes.\n"
    )?;
    curve_files(dir, runs)?;
    figures(md, dir, runs)?;
    runs_table(md, dir, runs, checkpoint_every)
}

/// Every run's training curve and greedy checkpoints, as CSV.
fn curve_files(dir: &Path, runs: &[SeedRun]) -> Result<()> {
    let mut csv = Csv::create(
        dir,
        "stage3_curves.csv",
        &["scenario", "seed", "step", "mean_reward", "spr"],
    )?;
    let mut greedy = Csv::create(
        dir,
        "stage3_checkpoints.csv",
        &[
            "scenario",
            "seed",
            "step",
            "mean_r1",
            "success_rate",
            "r1_ratio",
        ],
    )?;
    for r in runs {
        for s in &SCENARIOS {
            let lead = [s.key.to_owned(), r.seed.to_string()];
            csv.curve(&lead, &r.run(s.key).job.curve)?;
            for p in checkpoints(&r.run(s.key).job.curve) {
                greedy.row([
                    s.key.to_owned(),
                    r.seed.to_string(),
                    p.step.to_string(),
                    num(p.checkpoint_r1.unwrap_or(f64::NAN)),
                    num(p.checkpoint_success.unwrap_or(f64::NAN)),
                    num(p.checkpoint_r1_ratio.unwrap_or(f64::NAN)),
                ])?;
            }
        }
    }
    csv.finish()?;
    greedy.finish()?;
    Ok(())
}

/// The Stage III figures: file, title, and the runs drawn in each.
const FIGURES: [(&str, &str, &[&str]); 8] = [
    (
        "stage3_scenario1",
        "Scenario 1 (expert): with and without z1",
        &["s1_z1", "s1_no_z1"],
    ),
    (
        "stage3_scenario2",
        "Scenario 2 (noisy): mismatched z1, zeroed, c = [10, 5]",
        &["s2_mismatched", "s2_no_z1", "s2_c5"],
    ),
    (
        "stage3_scenario3",
        "Scenario 3: expert with and without an 80 % override",
        &["s1_z1", "s3_override"],
    ),
    (
        "stage3_recipe",
        "Four presets: literal against normalised R1",
        &[LITERAL, NORMALISED],
    ),
    (
        "stage3_guided",
        "Four presets: the paper's PPO against planner-guided PPO (with and without z1)",
        &[LITERAL, MAIN, "guided_no_z1"],
    ),
    (
        "stage3_z1_arms",
        "Four presets, warm start: z1 on, zeroed, shuffled, oracle",
        &[LITERAL, "mix_zeroed", "mix_shuffled", "mix_oracle"],
    ),
    (
        "stage3_scratch",
        "Four presets from scratch: z1 on, zeroed, shuffled, oracle",
        &[
            "scratch_z1",
            "scratch_zeroed",
            "scratch_shuffled",
            "scratch_oracle",
        ],
    ),
    (
        "stage3_guided_z1_arms",
        "The shipped recipe (planner-guided): z1 on, zeroed, shuffled, oracle",
        &[MAIN, "guided_no_z1", "guided_shuffled", "guided_oracle"],
    ),
];

/// Each figure's bands over the seeds (training return, SPR, greedy ΣR1),
/// drawn and linked.
fn figures(md: &mut String, dir: &Path, runs: &[SeedRun]) -> Result<()> {
    for (file, title, keys) in FIGURES {
        for (what, f, y) in [
            (
                "reward",
                (|p: &JobProgress| p.mean_reward) as fn(&JobProgress) -> f64,
                "mean training return",
            ),
            ("spr", |p: &JobProgress| p.spr, "samples per second (SPR)"),
            (
                "greedy",
                |p: &JobProgress| p.checkpoint_r1.unwrap_or(f64::NAN),
                "greedy ΣR1 on held-out layouts",
            ),
        ] {
            let bands: Vec<Band> = keys
                .iter()
                .enumerate()
                .map(|(i, key)| {
                    let curves: Vec<Vec<JobProgress>> = runs
                        .iter()
                        .map(|r| {
                            let curve = &r.run(key).job.curve;
                            if what == "greedy" {
                                checkpoints(curve).cloned().collect()
                            } else {
                                curve.clone()
                            }
                        })
                        .collect();
                    let curves: Vec<&[JobProgress]> = curves.iter().map(Vec::as_slice).collect();
                    band(key, PALETTE[i], &curves, f)
                })
                .collect();
            plot_bands(
                &dir.join(format!("{file}_{what}.png")),
                &format!("{title}: {y}"),
                "environment steps",
                y,
                &bands,
            )?;
        }
        writeln!(
            md,
            "**{title}**\n\n![{title}]({file}_reward.png)\n![{title}, greedy on held-out layouts]({file}_greedy.png)\n![{title}, SPR]({file}_spr.png)\n"
        )?;
    }
    writeln!(
        md,
        "([CSV of every curve](stage3_curves.csv), [of every checkpoint](stage3_checkpoints.csv))\n"
    )?;
    Ok(())
}

/// The runs' table: training, checkpoints and the held-out scores beside
/// Stage I's, each seed in the CSV and mean ± spread in the report.
fn runs_table(md: &mut String, dir: &Path, runs: &[SeedRun], checkpoint_every: u64) -> Result<()> {
    let mut csv = Csv::create(
        dir,
        "stage3_runs.csv",
        &[
            "scenario",
            "seed",
            "model_version",
            "mean_training_reward",
            "final_training_reward",
            "checkpoint_mean_r1",
            "steps_to_threshold",
            "spr",
            "eval_human",
            "follow_optimal",
            "follow_not_optimal",
            "success_rate",
            "mean_r1",
            "mean_r2",
            "mean_return",
            "stage1_follow_optimal",
            "stage1_follow_not_optimal",
            "stage1_success_rate",
            "stage1_mean_r1",
        ],
    )?;
    writeln!(
        md,
        "| run | mean training reward | greedy ΣR1 over the checkpoints | steps to {THRESHOLD} of the optimum | SPR | held-out human | follow \\| optimal | (Stage I) | follow \\| not optimal | (Stage I) | success | ΣR1 |"
    )?;
    writeln!(
        md,
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    )?;
    for s in &SCENARIOS {
        for r in runs {
            csv.row(run_row(s, r))?;
        }
        let v = |f: &dyn Fn(&SeedRun) -> f64, d| pm(&per_seed(runs, f), d);
        writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            s.title,
            v(&|r| auc(&r.run(s.key).job.curve), 1),
            v(&|r| checkpoint_auc(&r.run(s.key).job.curve), 1),
            v(&|r| steps_to(&r.run(s.key).job.curve, THRESHOLD), 0),
            v(&|r| r.run(s.key).job.metric("spr"), 0),
            s.eval_human.name(),
            v(&|r| rate(r.run(s.key).shared.follow_optimal), 3),
            v(&|r| rate(r.run(s.key).stage_one.follow_optimal), 3),
            v(&|r| rate(r.run(s.key).shared.follow_not_optimal), 3),
            v(&|r| rate(r.run(s.key).stage_one.follow_not_optimal), 3),
            v(&|r| r.run(s.key).shared.success_rate, 3),
            v(&|r| r.run(s.key).shared.mean_r1, 0),
        )?;
    }
    csv.finish()?;
    writeln!(
        md,
        "\n([CSV](stage3_runs.csv)) Training rewards are only comparable between runs with the same c and scale. The checkpoints play each run's policy greedily (under the loop guard) on the same held-out layouts and human draws every {} steps and after the last update; their ΣR1 is literal, so every run's is comparable. A step count is the first checkpoint at {THRESHOLD} of the exact optimum (— where a seed's run never did).\n",
        checkpoint_every
    )?;
    Ok(())
}

/// The CSV row of seed run `r`'s run of scenario `s`.
fn run_row(s: &Scenario, r: &SeedRun) -> [String; 19] {
    let run = r.run(s.key);
    [
        s.key.to_owned(),
        r.seed.to_string(),
        run.job.job.model_version.clone(),
        num(auc(&run.job.curve)),
        num(run.job.curve.last().map_or(f64::NAN, |p| p.mean_reward)),
        num(checkpoint_auc(&run.job.curve)),
        num(steps_to(&run.job.curve, THRESHOLD)),
        num(run.job.metric("spr")),
        s.eval_human.name().to_owned(),
        opt(run.shared.follow_optimal),
        opt(run.shared.follow_not_optimal),
        num(run.shared.success_rate),
        num(run.shared.mean_r1),
        num(run.shared.mean_r2),
        num(run.shared.mean_return),
        opt(run.stage_one.follow_optimal),
        opt(run.stage_one.follow_not_optimal),
        num(run.stage_one.success_rate),
        num(run.stage_one.mean_r1),
    ]
}

/// The updates of a curve that carry a checkpoint.
fn checkpoints(curve: &[JobProgress]) -> impl Iterator<Item = &JobProgress> {
    curve.iter().filter(|p| p.checkpoint_r1.is_some())
}

pub(super) fn shaping_csv_row(seed: u64, r: &ShapingRow) -> Vec<String> {
    vec![
        seed.to_string(),
        r.team.to_owned(),
        r.label.clone(),
        r.human.name().to_owned(),
        r.episodes.to_string(),
        num(r.success_rate),
        opt(r.follow_optimal),
        opt(r.follow_not_optimal),
        num(r.mean_steps),
        num(r.mean_r1),
        num(r.mean_r2),
        num(r.mean_return),
        num(r.sd_return),
        num(r.r1_ratio),
    ]
}

pub(super) const SHAPING_HEADER: [&str; 14] = [
    "seed",
    "team",
    "label",
    "human",
    "episodes",
    "success_rate",
    "follow_optimal",
    "follow_not_optimal",
    "mean_steps",
    "mean_r1",
    "mean_r2",
    "mean_return",
    "sd_return",
    "r1_ratio",
];
