//! The reproduction report: `report.md`, a PNG per figure, the CSV behind
//! every figure and table, and `report.json` (the figures a program reads).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;
use tandem_proto::v1::JobProgress;
use tandem_trainer::report::{Band, Group, RGBColor, plot_bands, plot_scatter};
use tandem_trainer::shaping::ShapingRow;

use super::pipeline::{
    Budget, LITERAL, MAIN, NORMALISED, SCENARIOS, STAGE_FOUR_HUMANS, SeedRun, row,
};
use super::stats::{Effect, Verdict, mean_sd, pm};

/// The paper's Stage IV rewards per test (its Tables 5–7 averages), for the
/// reward-scale section.
const PAPER_TEST_REWARDS: (f64, f64) = (12.5, 24.3);

/// Colours of the lines, in order.
const PALETTE: [RGBColor; 8] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// What produced the report.
#[derive(Debug, Clone, Serialize)]
pub struct RunInfo {
    /// The command line.
    pub command: String,
    /// The machine, in words.
    pub machine: String,
    /// Where the platform ran.
    pub platform: String,
    /// Wall seconds of the whole run.
    pub wall_s: f64,
    /// The budgets.
    pub budget: Budget,
    /// Whether `--quick`.
    pub quick: bool,
    /// When, UTC.
    pub date: String,
}

/// One hypothesis with its evidence and verdict.
#[derive(Debug, Clone, Serialize)]
pub struct Hypothesis {
    /// `H1` … `H4`.
    pub id: &'static str,
    /// The paper's claim.
    pub claim: &'static str,
    /// What is measured, per seed, as `a − b`.
    pub measure: &'static str,
    /// Per-seed `a`.
    pub a: Vec<f64>,
    /// Per-seed `b`.
    pub b: Vec<f64>,
    /// The paired effect.
    pub effect: Effect,
    /// The side condition, in words, if any, and whether it holds.
    pub condition: Option<(String, bool)>,
    /// The verdict by [`Verdict::of`].
    pub verdict: Verdict,
}

/// Mean of a training curve's reward over its updates (the area under the
/// curve per update): how much reward the run collected while learning.
fn auc(curve: &[JobProgress]) -> f64 {
    mean_sd(&curve.iter().map(|p| p.mean_reward).collect::<Vec<_>>()).0
}

fn per_seed(runs: &[SeedRun], f: impl Fn(&SeedRun) -> f64) -> Vec<f64> {
    runs.iter().map(f).collect()
}

fn rate(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

/// H1–H4 from the runs.
pub fn hypotheses(runs: &[SeedRun]) -> Vec<Hypothesis> {
    let make = |id, claim, measure, a: Vec<f64>, b: Vec<f64>, condition: Option<(String, bool)>| {
        let effect = Effect::paired(&a, &b);
        let verdict = Verdict::of(&effect, condition.as_ref().is_none_or(|c| c.1));
        Hypothesis {
            id,
            claim,
            measure,
            a,
            b,
            effect,
            condition,
            verdict,
        }
    };
    let s1_success = per_seed(runs, |r| r.run("s1_z1").shared.success_rate);
    let success = mean_sd(&s1_success).0;
    vec![
        make(
            "H1",
            "A shared-autonomy policy can be trained with an expert human.",
            "follow | optimal of π_sh (Scenario 1) − of the human-blind Stage I policy, expert human, held-out layouts",
            per_seed(runs, |r| rate(r.run("s1_z1").shared.follow_optimal)),
            per_seed(runs, |r| rate(r.run("s1_z1").stage_one.follow_optimal)),
            Some((
                format!("π_sh's success with the expert ≥ 0.95 (mean {success:.3})"),
                success >= 0.95,
            )),
        ),
        make(
            "H2",
            "z1 makes training with an expert human more efficient.",
            "mean training reward over the run (area under the curve per update), Scenario 1: z1 on − z1 zeroed",
            per_seed(runs, |r| auc(&r.run("s1_z1").job.curve)),
            per_seed(runs, |r| auc(&r.run("s1_no_z1").job.curve)),
            None,
        ),
        make(
            "H3",
            "A mismatched (expert-tuned) z1 hurts training with a noisy human.",
            "mean training reward over the run, Scenario 2: z1 zeroed − mismatched z1 (positive = the mismatched z1 hurt)",
            per_seed(runs, |r| auc(&r.run("s2_no_z1").job.curve)),
            per_seed(runs, |r| auc(&r.run("s2_mismatched").job.curve)),
            None,
        ),
        make(
            "H4",
            "With a noisy human, a lower c2 improves training.",
            "mean ΣR1 (literal, c-independent) per held-out episode with the noisy human: c = [10, 5] − c = [10, 10]",
            per_seed(runs, |r| r.run("s2_c5").shared.mean_r1),
            per_seed(runs, |r| r.run("s2_mismatched").shared.mean_r1),
            None,
        ),
    ]
}

/// A CSV file under the report.
struct Csv {
    writer: csv::Writer<std::fs::File>,
    path: String,
}

impl Csv {
    fn create(dir: &Path, name: &str, header: &[&str]) -> Result<Self> {
        let path = dir.join(name);
        let mut writer = csv::Writer::from_path(&path)
            .with_context(|| format!("creating {}", path.display()))?;
        writer.write_record(header)?;
        Ok(Self {
            writer,
            path: path.display().to_string(),
        })
    }

    fn row<I: IntoIterator<Item = String>>(&mut self, fields: I) -> Result<()> {
        self.writer
            .write_record(fields.into_iter().collect::<Vec<_>>())
            .with_context(|| format!("writing {}", self.path))
    }

    fn finish(mut self) -> Result<()> {
        self.writer
            .flush()
            .with_context(|| format!("writing {}", self.path))
    }
}

fn num(v: f64) -> String {
    if v.is_nan() {
        String::new()
    } else {
        format!("{v}")
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or_else(String::new, num)
}

/// Mean and SD over seeds of curves with the same update schedule.
fn band(
    label: &str,
    color: RGBColor,
    curves: &[&[JobProgress]],
    f: fn(&JobProgress) -> f64,
) -> Band {
    let len = curves.iter().map(|c| c.len()).min().unwrap_or(0);
    let points = (0..len)
        .map(|i| {
            let ys: Vec<f64> = curves.iter().map(|c| f(&c[i])).collect();
            let (m, s) = mean_sd(&ys);
            (curves[0][i].step as f64, m, s)
        })
        .collect();
    Band {
        label: label.to_owned(),
        color,
        points,
    }
}

/// Text for a Markdown table cell (a `|` would end the cell).
fn cell(text: &str) -> String {
    text.replace('|', "\\|")
}

fn sequence(v: &[i8]) -> String {
    v.iter().map(i8::to_string).collect::<Vec<_>>().join(" ")
}

/// Writes the whole report into `dir`.
///
/// # Errors
/// If a file cannot be written.
pub fn write(dir: &Path, info: &RunInfo, runs: &[SeedRun]) -> Result<Vec<Hypothesis>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let hypotheses = hypotheses(runs);
    let mut md = String::new();
    let seeds: Vec<String> = runs.iter().map(|r| r.seed.to_string()).collect();
    writeln!(md, "# Tandem: a reproduction of the paper's four stages\n")?;
    writeln!(
        md,
        "Produced by `{}` on {} ({}), {} seeds ({}), in **{:.0} s** of wall time{}.\n",
        info.command,
        info.machine,
        info.date,
        runs.len(),
        seeds.join(", "),
        info.wall_s,
        if info.quick {
            " — a `--quick` run: tiny budgets, the chain and the report's shape, not the science"
        } else {
            ""
        }
    )?;
    writeln!(
        md,
        "Every stage ran on the platform ({}): Stage I–III as trainer jobs started and watched over gRPC, Stage II's trials as simulated trials on the orchestrator recorded in its datastore and pulled back by the job, every model published to the registry and fetched back from it for the scoring below; Stage IV also as the trainer's eval job, whose test trials ran on the orchestrator. Budgets: {}. Every number with ± is a mean ± standard deviation over the seeds; every figure has its CSV beside it.\n",
        info.platform,
        serde_json::to_string(&info.budget)?
    )?;

    hypotheses_section(&mut md, dir, &hypotheses)?;
    stage_one(&mut md, dir, runs)?;
    stage_two(&mut md, dir, runs)?;
    stage_three(&mut md, dir, runs)?;
    stage_four(&mut md, dir, runs, info.budget.platform_tests)?;
    reward_scale(&mut md, dir, runs)?;
    std::fs::write(dir.join("report.md"), md).context("writing report.md")?;
    let json = serde_json::json!({
        "info": info,
        "seeds": runs.iter().map(|r| r.seed).collect::<Vec<_>>(),
        "hypotheses": hypotheses,
        "per_seed": runs.iter().map(|r| serde_json::json!({
            "seed": r.seed,
            "stage1_success_rate": r.stage1.held_out.success_rate,
            "stage1_return_ratio": r.stage1.held_out.return_ratio,
            "stage1_final_mean_reward": r.stage1.job.curve.last().map(|p| p.mean_reward),
            "stage2_final_val_loss": r.stage2.mixed.metric("final_val_loss"),
            "stage2_probe": r.stage2.mixed.metric("probe_accuracy_expert_vs_random"),
            "stage3_auc": SCENARIOS.iter().map(|s| (s.key, auc(&r.run(s.key).job.curve))).collect::<std::collections::BTreeMap<_, _>>(),
            "stage4_platform": r.stage4.platform.job.metrics,
        })).collect::<Vec<_>>(),
    });
    std::fs::write(
        dir.join("report.json"),
        serde_json::to_string_pretty(&json)?,
    )
    .context("writing report.json")?;
    Ok(hypotheses)
}

fn hypotheses_section(md: &mut String, dir: &Path, hs: &[Hypothesis]) -> Result<()> {
    writeln!(md, "## Hypotheses\n")?;
    writeln!(
        md,
        "**Rule** (applied by the program, never by hand): for each hypothesis a per-seed paired difference `a − b` is measured; its mean and {:.0} % t confidence interval over the seeds are computed. Interval entirely above 0 (and the side condition, if any, holds) → **supported**; interval entirely below 0, or the side condition fails → **not supported**; otherwise (0 inside, or fewer than two seeds) → **inconclusive**.\n",
        super::stats::CONFIDENCE * 100.0
    )?;
    writeln!(
        md,
        "| | claim | measure (a − b) | a | b | effect | 95 % CI | verdict |"
    )?;
    writeln!(md, "| --- | --- | --- | --- | --- | --- | --- | --- |")?;
    let mut csv = Csv::create(
        dir,
        "hypotheses.csv",
        &[
            "hypothesis",
            "seed_index",
            "a",
            "b",
            "difference",
            "mean",
            "ci_low",
            "ci_high",
            "verdict",
        ],
    )?;
    for h in hs {
        let condition = h.condition.as_ref().map_or(String::new(), |(c, ok)| {
            format!("; condition: {c} — {}", if *ok { "holds" } else { "fails" })
        });
        writeln!(
            md,
            "| {} | {} | {}{} | {} | {} | {:+.4} | {} | **{}** |",
            h.id,
            h.claim,
            cell(h.measure),
            cell(&condition),
            pm(&h.a, 4),
            pm(&h.b, 4),
            h.effect.mean,
            h.effect.interval(),
            h.verdict.label()
        )?;
        for (i, (a, b)) in h.a.iter().zip(&h.b).enumerate() {
            csv.row([
                h.id.to_owned(),
                i.to_string(),
                num(*a),
                num(*b),
                num(a - b),
                num(h.effect.mean),
                num(h.effect.low),
                num(h.effect.high),
                h.verdict.label().to_owned(),
            ])?;
        }
    }
    csv.finish()?;
    writeln!(md)?;
    Ok(())
}

fn stage_one(md: &mut String, dir: &Path, runs: &[SeedRun]) -> Result<()> {
    writeln!(
        md,
        "## Stage I: the pre-trained (surrogate optimal) policy\n"
    )?;
    let mut csv = Csv::create(
        dir,
        "stage1_curve.csv",
        &["seed", "step", "mean_reward", "spr"],
    )?;
    for r in runs {
        for p in &r.stage1.job.curve {
            csv.row([
                r.seed.to_string(),
                p.step.to_string(),
                num(p.mean_reward),
                num(p.spr),
            ])?;
        }
    }
    csv.finish()?;
    let curves: Vec<&[JobProgress]> = runs.iter().map(|r| r.stage1.job.curve.as_slice()).collect();
    plot_bands(
        &dir.join("stage1_curve.png"),
        "Stage I: mean episode return (mean ± SD over seeds)",
        "environment steps",
        "mean return (last 100 episodes)",
        &[band(
            "PPO, paper hyper-parameters",
            PALETTE[0],
            &curves,
            |p| p.mean_reward,
        )],
    )?;
    writeln!(
        md,
        "![Stage I learning curve](stage1_curve.png) ([CSV](stage1_curve.csv))\n"
    )?;
    let mut csv = Csv::create(
        dir,
        "stage1_held_out.csv",
        &[
            "seed",
            "layouts",
            "success_rate",
            "return_ratio",
            "mean_steps",
            "spr",
        ],
    )?;
    for r in runs {
        let h = &r.stage1.held_out;
        csv.row([
            r.seed.to_string(),
            h.episodes.to_string(),
            num(h.success_rate),
            num(h.return_ratio),
            num(h.mean_steps),
            num(r.stage1.job.metric("spr")),
        ])?;
    }
    csv.finish()?;
    let f = |g: fn(&SeedRun) -> f64| pm(&per_seed(runs, g), 3);
    writeln!(
        md,
        "On {} held-out layouts (never trained on): success **{}**, return / exact optimum **{}**, {} steps; SPR {} samples/s ([CSV](stage1_held_out.csv)).\n",
        runs.first().map_or(0, |r| r.stage1.held_out.episodes),
        f(|r| r.stage1.held_out.success_rate),
        f(|r| r.stage1.held_out.return_ratio),
        f(|r| r.stage1.held_out.mean_steps),
        pm(&per_seed(runs, |r| r.stage1.job.metric("spr")), 0),
    )?;
    if let Some(first) = runs.first() {
        writeln!(
            md,
            "Two example episodes of seed {}'s policy (the paper's sparse and crowded examples). Drawing: `S` storage, `@` the end effector, `T`n n accessible trees, `x` trees blocked by a full head, `%` trees shadowed under the arm; actions 0 left, 1 right, 2 front, 3 back.\n",
            first.seed
        )?;
        for e in &first.stage1.examples {
            writeln!(
                md,
                "**{}** layout ({} trees): {} in {} steps, ΣR1 {} of the optimum {}.\n\n```text\n{}\n```\nactions: `{}`\n",
                e.kind,
                e.trees,
                if e.success {
                    "goal reached"
                } else {
                    "goal not reached"
                },
                e.actions.len(),
                e.r1,
                e.optimum,
                e.drawing,
                e.actions
                    .iter()
                    .map(usize::to_string)
                    .collect::<Vec<_>>()
                    .join(" ")
            )?;
        }
    }
    Ok(())
}

fn stage_two(md: &mut String, dir: &Path, runs: &[SeedRun]) -> Result<()> {
    writeln!(
        md,
        "## Stage II: the cVAE and what z1 knows about the human\n"
    )?;
    let mut csv = Csv::create(
        dir,
        "stage2_loss.csv",
        &["seed", "encoder", "epoch", "train_loss", "val_loss"],
    )?;
    for r in runs {
        for (name, job) in [("mixed", &r.stage2.mixed), ("expert", &r.stage2.expert)] {
            for p in &job.curve {
                csv.row([
                    r.seed.to_string(),
                    name.to_owned(),
                    (p.step + 1).to_string(),
                    num(p.mean_reward),
                    num(p.loss),
                ])?;
            }
        }
    }
    csv.finish()?;
    let curves: Vec<&[JobProgress]> = runs
        .iter()
        .map(|r| r.stage2.mixed.curve.as_slice())
        .collect();
    plot_bands(
        &dir.join("stage2_loss.png"),
        "Stage II: cVAE loss on expert + random trials (mean ± SD over seeds)",
        "epoch (from 0)",
        "loss (reconstruction + KL)",
        &[
            band("training", PALETTE[0], &curves, |p| p.mean_reward),
            band("validation (held-out trials)", PALETTE[1], &curves, |p| {
                p.loss
            }),
        ],
    )?;
    writeln!(
        md,
        "![Stage II losses](stage2_loss.png) ([CSV](stage2_loss.csv))\n"
    )?;
    let probes = [
        (
            "probe_accuracy_expert_vs_random",
            "trained encoder's z1 (n_h = 2)",
        ),
        (
            "probe_untrained_expert_vs_random",
            "untrained encoder of the same shape",
        ),
        (
            "probe_error_classes_expert_vs_random",
            "the window's raw error classes",
        ),
        (
            "probe_mean_z1_5_expert_vs_random",
            "trained z1 averaged over the last 5 windows",
        ),
        (
            "probe_mean_z1_10_expert_vs_random",
            "trained z1 averaged over the last 10 windows",
        ),
    ];
    let mut csv = Csv::create(dir, "stage2_probe.csv", &["seed", "probe", "accuracy"])?;
    writeln!(
        md,
        "A linear probe (logistic regression) tells expert from random windows; trained on the cVAE's training trials, scored on its held-out trials. {} windows per seed.\n",
        pm(&per_seed(runs, |r| r.stage2.windows as f64), 0)
    )?;
    writeln!(md, "| probe on | accuracy |\n| --- | --- |")?;
    for (key, label) in probes {
        for r in runs {
            csv.row([
                r.seed.to_string(),
                key.to_owned(),
                num(r.stage2.mixed.metric(key)),
            ])?;
        }
        writeln!(
            md,
            "| {label} | {} |",
            pm(&per_seed(runs, |r| r.stage2.mixed.metric(key)), 3)
        )?;
    }
    csv.finish()?;
    writeln!(
        md,
        "\nThe encoder's n_h stays the paper's 2 (the platform's encoder, policy inputs and wire format are built for it); the longer-history rows average its z1 over more windows of the same trial — a longer history through the same encoder, not a retrained one.\n"
    )?;
    let mut csv = Csv::create(dir, "stage2_pca.csv", &["seed", "human", "pc1", "pc2"])?;
    for r in runs {
        for (h, x, y) in &r.stage2.pca {
            csv.row([r.seed.to_string(), h.clone(), num(*x), num(*y)])?;
        }
    }
    csv.finish()?;
    if let Some(first) = runs.first() {
        let mut humans: Vec<String> = first.stage2.pca.iter().map(|p| p.0.clone()).collect();
        humans.sort();
        humans.dedup();
        let groups: Vec<_> = humans
            .iter()
            .enumerate()
            .map(|(i, h)| {
                let points = first
                    .stage2
                    .pca
                    .iter()
                    .filter(|p| &p.0 == h)
                    .map(|p| (p.1, p.2))
                    .collect();
                Group {
                    label: h.clone(),
                    color: PALETTE[i % PALETTE.len()],
                    points,
                }
            })
            .collect();
        plot_scatter(
            &dir.join("stage2_pca.png"),
            &format!(
                "Stage II: z1 of every window, first two principal components (seed {})",
                first.seed
            ),
            ("PC1", "PC2"),
            &groups,
        )?;
        writeln!(
            md,
            "![z1 PCA](stage2_pca.png) ([CSV](stage2_pca.csv)): the two components explain {:.0} % and {:.0} % of z1's variance (seed {}).\n",
            100.0 * first.stage2.pca_share[0],
            100.0 * first.stage2.pca_share[1],
            first.seed
        )?;
    }
    Ok(())
}

fn stage_three(md: &mut String, dir: &Path, runs: &[SeedRun]) -> Result<()> {
    writeln!(md, "## Stage III: shared training\n")?;
    writeln!(
        md,
        "PPO on the assist MDP (batch 64, lr 1e-4, the platform's Stage III defaults otherwise: warm start from Stage I at temperature 3, GAE λ 0.5, literal R1 unless said); the `guided` runs (the shipped recipe) add a cross-entropy term towards the exact planner's advice for the human's proposal — follow it when it is optimal, else the optimal action closest to it — at lr 3e-4; the reward and the MDP are the same. Scenario 1 and 3 train with the expert preset, Scenario 2 with the noisy `medium` preset (noisy(0.5, expert) — the paper's Appendix B perturbation); the paper's z1 \"fine-tuned to the expert\" is a cVAE trained on the expert's trials only, so in Scenario 2 it is mismatched. Each run is then scored greedily on the held-out layouts with its scenario's human, beside the Stage I policy on the same episodes.\n"
    )?;
    let mut csv = Csv::create(
        dir,
        "stage3_curves.csv",
        &["scenario", "seed", "step", "mean_reward", "spr"],
    )?;
    for r in runs {
        for s in &SCENARIOS {
            for p in &r.run(s.key).job.curve {
                csv.row([
                    s.key.to_owned(),
                    r.seed.to_string(),
                    p.step.to_string(),
                    num(p.mean_reward),
                    num(p.spr),
                ])?;
            }
        }
    }
    csv.finish()?;
    let figures: [(&str, &str, &[&str]); 5] = [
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
    ];
    for (file, title, keys) in figures {
        for (what, f, y) in [
            (
                "reward",
                (|p: &JobProgress| p.mean_reward) as fn(&JobProgress) -> f64,
                "mean training return",
            ),
            ("spr", |p: &JobProgress| p.spr, "samples per second (SPR)"),
        ] {
            let bands: Vec<Band> = keys
                .iter()
                .enumerate()
                .map(|(i, key)| {
                    let curves: Vec<&[JobProgress]> = runs
                        .iter()
                        .map(|r| r.run(key).job.curve.as_slice())
                        .collect();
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
            "**{title}**\n\n![{title}]({file}_reward.png)\n![{title}, SPR]({file}_spr.png)\n"
        )?;
    }
    writeln!(md, "([CSV of every curve](stage3_curves.csv))\n")?;
    let mut csv = Csv::create(
        dir,
        "stage3_runs.csv",
        &[
            "scenario",
            "seed",
            "model_version",
            "mean_training_reward",
            "final_training_reward",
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
        "| run | mean training reward | SPR | held-out human | follow \\| optimal | (Stage I) | follow \\| not optimal | (Stage I) | success | ΣR1 |"
    )?;
    writeln!(
        md,
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    )?;
    for s in &SCENARIOS {
        for r in runs {
            let run = r.run(s.key);
            csv.row([
                s.key.to_owned(),
                r.seed.to_string(),
                run.job.job.model_version.clone(),
                num(auc(&run.job.curve)),
                num(run.job.curve.last().map_or(f64::NAN, |p| p.mean_reward)),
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
            ])?;
        }
        let v = |f: &dyn Fn(&SeedRun) -> f64, d| pm(&per_seed(runs, f), d);
        writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            s.title,
            v(&|r| auc(&r.run(s.key).job.curve), 1),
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
        "\n([CSV](stage3_runs.csv)) Training rewards are only comparable between runs with the same c and scale.\n"
    )?;
    Ok(())
}

fn shaping_csv_row(seed: u64, r: &ShapingRow) -> Vec<String> {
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

const SHAPING_HEADER: [&str; 14] = [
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

fn stage_four(md: &mut String, dir: &Path, runs: &[SeedRun], platform_tests: usize) -> Result<()> {
    writeln!(
        md,
        "## Stage IV: shared testing of the shipped recipe's π_sh (`{MAIN}`)\n"
    )?;
    let Some(first) = runs.first() else {
        return Ok(());
    };
    writeln!(
        md,
        "One fixed start layout (the first held-out layout, the same for every seed): `{}`. Tables 2–4: the AA, HA and executed sequences of the first test per human (seed {}); −1 is \"no action\" (HA) or \"nothing moved\" (executed).\n",
        serde_json::to_string(&first.stage4.layout)?,
        first.seed
    )?;
    for r in super::pipeline::shared_rows(&first.stage4.fixed) {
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
        for row in super::pipeline::shared_rows(&r.stage4.fixed) {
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
    writeln!(
        md,
        "Tables 5–7 (seed {}; every seed's tests in [stage4_tests.csv](stage4_tests.csv)):\n",
        first.seed
    )?;
    for row in super::pipeline::shared_rows(&first.stage4.fixed) {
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
    writeln!(
        md,
        "| human | team | success | follow \\| optimal | follow \\| not optimal | ΣR1 | ΣR2 | return |\n| --- | --- | --- | --- | --- | --- | --- | --- |"
    )?;
    for human in STAGE_FOUR_HUMANS {
        for team in ["shared", "masked", "human_alone", "agent_alone", "copilot"] {
            let rows: Vec<&ShapingRow> = runs
                .iter()
                .filter_map(|r| row(&r.stage4.held_out, team, human))
                .collect();
            if rows.is_empty() {
                continue;
            }
            let v = |f: &dyn Fn(&ShapingRow) -> f64, d| {
                pm(&rows.iter().map(|r| f(r)).collect::<Vec<_>>(), d)
            };
            writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                human.name(),
                team,
                v(&|r| r.success_rate, 3),
                v(&|r| rate(r.follow_optimal), 3),
                v(&|r| rate(r.follow_not_optimal), 3),
                v(&|r| r.mean_r1, 0),
                v(&|r| r.mean_r2, 1),
                v(&|r| r.mean_return, 0),
            )?;
        }
    }
    writeln!(
        md,
        "\n([held-out CSV](stage4_held_out.csv), [fixed-layout CSV](stage4_fixed_layout.csv))\n"
    )?;
    team_verdicts(md, runs)?;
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

/// Where the team beats both the human alone and the agent alone (by mean
/// ΣR1 over the seeds), per human.
fn team_verdicts(md: &mut String, runs: &[SeedRun]) -> Result<()> {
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
    }
    writeln!(md)?;
    Ok(())
}

fn reward_scale(md: &mut String, dir: &Path, runs: &[SeedRun]) -> Result<()> {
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
        let rows: Vec<f64> = super::pipeline::shared_rows(&r.stage4.fixed)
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
