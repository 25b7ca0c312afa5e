//! Stages I and II in the report: pretraining curves, the cVAE's losses,
//! probes and latent maps.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use tandem_env::arm::{MachineConfig, Site};
use tandem_env::{Action, GridWorld, option_episode};
use tandem_proto::v1::JobProgress;
use tandem_trainer::report::{Group, PALETTE, plot_bands, plot_scatter};

use crate::reproduce::pipeline::{Example, SeedRun};
use crate::reproduce::stats::pm;

use super::hypotheses::per_seed;
use super::tables::{Csv, band, num};

pub(super) fn stage_one(md: &mut String, dir: &Path, runs: &[SeedRun]) -> Result<()> {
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
        csv.curve(&[r.seed.to_string()], &r.stage1.job.curve)?;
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
    held_out(md, dir, runs)?;
    if let Some(first) = runs.first() {
        examples(md, dir, first)?;
    }
    Ok(())
}

/// The Stage I policies on the held-out layouts, per seed and over them.
fn held_out(md: &mut String, dir: &Path, runs: &[SeedRun]) -> Result<()> {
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
    Ok(())
}

/// Seed `first`'s two example episodes, drawn and described.
fn examples(md: &mut String, dir: &Path, first: &SeedRun) -> Result<()> {
    writeln!(
        md,
        "Two example episodes of seed {}'s policy (the paper's sparse and crowded examples), each drawn as the hierarchy sees it (the paper's `fig:exa1_EM_fig` and `fig:exa2_EM_fig`): key points, the envelope, the head's path along the default crane's trajectories, coloured per trip to storage, and the clusters (trees cut between two deposits) as yellow rectangles. Text drawing: `S` storage, `@` the end effector, `T`n n accessible trees, `x` trees blocked by a full head, `%` trees shadowed under the arm; actions 0 left, 1 right, 2 front, 3 back.\n",
        first.seed
    )?;
    for e in &first.stage1.examples {
        let png = format!("stage1_example_{}.png", e.kind);
        let clusters = example_figure(&dir.join(&png), e)?;
        writeln!(
            md,
            "![{} example: options and clusters]({png}) — {} cluster(s): {}.\n",
            e.kind,
            clusters.len(),
            clusters.join("; ")
        )?;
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
    Ok(())
}

pub(super) fn stage_two(md: &mut String, dir: &Path, runs: &[SeedRun]) -> Result<()> {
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
        "Stage II: cVAE loss on trials of all four humans (mean ± SD over seeds)",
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
    probes(md, dir, runs)?;
    latent_map(md, dir, runs)
}

/// The probes of who the human is, on z1 and its three references.
fn probes(md: &mut String, dir: &Path, runs: &[SeedRun]) -> Result<()> {
    let probes = [
        ("probe_balanced_accuracy", "trained encoder's z1"),
        ("probe_untrained", "untrained encoder of the same shape"),
        (
            "probe_raw_window",
            "the raw window's error and action classes",
        ),
        (
            "probe_likelihood_ratio",
            "likelihood-ratio classifier with the presets' definitions",
        ),
    ];
    let mut csv = Csv::create(dir, "stage2_probe.csv", &["seed", "probe", "accuracy"])?;
    writeln!(
        md,
        "A probe (multinomial logistic regression, classes weighted alike) tells the recorded humans apart from one window of {} steps; fitted on the cVAE's training trials, scored by **balanced** accuracy (the mean of the per-human recalls; chance is one over the number of humans) on its held-out trials. {} windows per seed.\n",
        pm(&per_seed(runs, |r| r.stage2.mixed.metric("history")), 0),
        pm(&per_seed(runs, |r| r.stage2.windows as f64), 0)
    )?;
    writeln!(md, "| probe on | balanced accuracy |\n| --- | --- |")?;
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
        "\nThe references: an untrained encoder of the same shape (what the architecture gives for free), a probe on the raw window's error and action classes, and a likelihood-ratio classifier that knows the presets' definitions (idle and noise rates) and scores each window's error classes under each; the trained z1 earns its place only above the first and near the last.\n"
    )?;
    Ok(())
}

/// z1 of every window on its first two principal components: every seed's
/// as CSV, the first seed's drawn.
fn latent_map(md: &mut String, dir: &Path, runs: &[SeedRun]) -> Result<()> {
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

/// Draws an example episode as options and clusters on the default
/// machine; each cluster described in words.
fn example_figure(path: &Path, e: &Example) -> Result<Vec<String>> {
    let grid = e.grid;
    let world = GridWorld::new(grid, &e.layout);
    let site = Site::new(&grid, MachineConfig::default())?;
    let actions: Vec<Action> = e
        .actions
        .iter()
        .filter_map(|&a| Action::from_index(a as i64).ok())
        .collect();
    let episode = option_episode(&world, &site, &actions)?;
    let title = format!("Stage I policy, {} layout", e.kind);
    tandem_trainer::report::plot_episode(path, &title, &world, &site, &episode)?;
    Ok(episode
        .clusters
        .iter()
        .map(|c| {
            format!(
                "{} trees in {} cell(s), {:.1} s, R1 {}",
                c.trees,
                c.cells.len(),
                c.time_s,
                c.reward
            )
        })
        .collect())
}
