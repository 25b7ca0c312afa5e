//! H1–H4: each hypothesis's paired per-seed effect, its verdict, and its
//! section of the report.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use serde::Serialize;
use tandem_proto::v1::JobProgress;

use crate::reproduce::pipeline::{MAIN, SeedRun};
use crate::reproduce::stats::{Effect, Verdict, mean_sd, pm};

use super::tables::{Csv, cell, num};

/// One hypothesis with its evidence and verdict.
#[derive(Debug, Clone, Serialize)]
pub struct Hypothesis {
    /// `H1` … `H4`, a variant of one (`H2·mix`), or a reference row.
    pub id: &'static str,
    /// The paper's claim (for a reference row: what it bounds).
    pub claim: &'static str,
    /// What is measured, per seed, as `a − b`.
    pub measure: &'static str,
    /// A reference row: no claim of the paper, but the yardstick of one
    /// (the oracle arm: the most any z1 could add), judged by the same rule.
    pub reference: bool,
    /// Per-seed `a`.
    pub a: Vec<f64>,
    /// Per-seed `b`.
    pub b: Vec<f64>,
    /// The paired effect, with its interval and minimum detectable effect.
    pub effect: Effect,
    /// The side condition, in words, if any, and whether it holds.
    pub condition: Option<(String, bool)>,
    /// The verdict by [`Verdict::of`].
    pub verdict: Verdict,
}

/// Mean of a training curve's reward over its updates (the area under the
/// curve per update): how much reward the run collected while learning.
pub(super) fn auc(curve: &[JobProgress]) -> f64 {
    mean_sd(&curve.iter().map(|p| p.mean_reward).collect::<Vec<_>>()).0
}

/// Mean greedy ΣR1 over a run's checkpoints (evenly spaced, so the area
/// under the checkpoint curve per checkpoint): how well the policy played
/// on held-out layouts while it learned.
pub(super) fn checkpoint_auc(curve: &[JobProgress]) -> f64 {
    mean_sd(
        &curve
            .iter()
            .filter_map(|p| p.checkpoint_r1)
            .collect::<Vec<_>>(),
    )
    .0
}

/// The first checkpoint's step count at which the policy reached
/// `ratio` of the exact optimum on the held-out layouts (NaN if it never did).
pub(super) fn steps_to(curve: &[JobProgress], ratio: f64) -> f64 {
    curve
        .iter()
        .find(|p| p.checkpoint_r1_ratio.is_some_and(|r| r >= ratio))
        .map_or(f64::NAN, |p| p.step as f64)
}

/// The ratio of the optimum [`steps_to`] is reported for.
pub(super) const THRESHOLD: f64 = 0.95;

pub(super) fn per_seed(runs: &[SeedRun], f: impl Fn(&SeedRun) -> f64) -> Vec<f64> {
    runs.iter().map(f).collect()
}

pub(super) fn rate(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

/// What a hypothesis compares: its id, the claim, the measure in words,
/// and the two runs (Stage III scenario keys) whose per-seed `a − b` it is.
type Comparing = (
    &'static str,
    &'static str,
    &'static str,
    &'static str,
    &'static str,
);

const H2: &str = "z1 makes training with an expert human more efficient.";
const MORE: &str = "z1 makes training more efficient where who proposes matters (the four presets mixed per episode).";
const ORACLE: &str = "The most any z1 could add: a one-hot of who the human is.";

/// The hypotheses measured on the mean greedy ΣR1 over a run's
/// checkpoints on held-out layouts (the area under the checkpoint curve).
const BY_CHECKPOINTS: [Comparing; 9] = [
    (
        "H2",
        H2,
        "mean greedy ΣR1 over the run's checkpoints on held-out layouts (area under the checkpoint curve), Scenario 1: z1 on − z1 zeroed",
        "s1_z1",
        "s1_no_z1",
    ),
    (
        "H2·mix",
        MORE,
        "the same, four presets, warm start: z1 on − z1 zeroed",
        "mix_literal",
        "mix_zeroed",
    ),
    (
        "H2·scratch",
        MORE,
        "the same, four presets, from scratch: z1 on − z1 zeroed",
        "scratch_z1",
        "scratch_zeroed",
    ),
    (
        "H2·guided",
        MORE,
        "the same, the shipped recipe (four presets, planner-guided): z1 on − z1 zeroed",
        MAIN,
        "guided_no_z1",
    ),
    (
        "ref·oracle",
        ORACLE,
        "the same, four presets, warm start: oracle one-hot − z1 zeroed",
        "mix_oracle",
        "mix_zeroed",
    ),
    (
        "ref·oracle·scratch",
        ORACLE,
        "the same, four presets, from scratch: oracle one-hot − z1 zeroed",
        "scratch_oracle",
        "scratch_zeroed",
    ),
    (
        "ref·oracle·guided",
        ORACLE,
        "the same, the shipped recipe: oracle one-hot − z1 zeroed",
        "guided_oracle",
        "guided_no_z1",
    ),
    (
        "ref·shuffled",
        "What z1 adds because it is tied to the human proposing, not as an input of its own.",
        "the same, four presets, warm start: z1 on − z1 of another episode (shuffled)",
        "mix_literal",
        "mix_shuffled",
    ),
    (
        "H3",
        "A mismatched (expert-tuned) z1 hurts training with a noisy human.",
        "mean greedy ΣR1 over the run's checkpoints, Scenario 2: z1 zeroed − mismatched z1 (positive = the mismatched z1 hurt)",
        "s2_no_z1",
        "s2_mismatched",
    ),
];

/// The hypotheses measured on ΣR1 (literal, c-independent) per held-out
/// episode with the scenario's human.
const BY_HELD_OUT: [Comparing; 2] = [
    (
        "H4",
        "With a noisy human, a lower c2 improves training.",
        "mean ΣR1 (literal, c-independent) per held-out episode with the noisy human: c = [10, 5] − c = [10, 10]",
        "s2_c5",
        "s2_mismatched",
    ),
    (
        "H4·norm",
        "With a noisy human, a lower c2 improves training (at the normalised R1 scale, where c2 changes what is optimal).",
        "the same at the normalised scale: c = [10, 5] − c = [10, 10]",
        "s2_normalised_c5",
        "s2_normalised",
    ),
];

/// A hypothesis judged on the per-seed `a` and `b` (and its side
/// condition, if any).
fn judged(
    (id, claim, measure): (&'static str, &'static str, &'static str),
    a: Vec<f64>,
    b: Vec<f64>,
    condition: Option<(String, bool)>,
) -> Hypothesis {
    let effect = Effect::paired(&a, &b);
    let verdict = Verdict::of(&effect, condition.as_ref().is_none_or(|c| c.1));
    Hypothesis {
        id,
        claim,
        measure,
        reference: id.starts_with("ref"),
        a,
        b,
        effect,
        condition,
        verdict,
    }
}

/// H1–H4 (with their variants and reference rows) from the runs.
pub fn hypotheses(runs: &[SeedRun]) -> Vec<Hypothesis> {
    let greedy = |key: &'static str| per_seed(runs, move |r| checkpoint_auc(&r.run(key).job.curve));
    let r1 = |key: &'static str| per_seed(runs, move |r| r.run(key).shared.mean_r1);
    let s1_success = per_seed(runs, |r| r.run("s1_z1").shared.success_rate);
    let success = mean_sd(&s1_success).0;
    let h1 = judged(
        (
            "H1",
            "A shared-autonomy policy can be trained with an expert human.",
            "follow | optimal of π_sh (Scenario 1) − of the human-blind Stage I policy, expert human, held-out layouts",
        ),
        per_seed(runs, |r| rate(r.run("s1_z1").shared.follow_optimal)),
        per_seed(runs, |r| rate(r.run("s1_z1").stage_one.follow_optimal)),
        Some((
            format!("π_sh's success with the expert ≥ 0.95 (mean {success:.3})"),
            success >= 0.95,
        )),
    );
    let by = |(id, claim, measure, a, b): Comparing, f: &dyn Fn(&'static str) -> Vec<f64>| {
        judged((id, claim, measure), f(a), f(b), None)
    };
    std::iter::once(h1)
        .chain(BY_CHECKPOINTS.into_iter().map(|c| by(c, &greedy)))
        .chain(BY_HELD_OUT.into_iter().map(|c| by(c, &r1)))
        .collect()
}

pub(super) fn hypotheses_section(md: &mut String, dir: &Path, hs: &[Hypothesis]) -> Result<()> {
    writeln!(md, "## Hypotheses\n")?;
    writeln!(
        md,
        "**Rule** (applied by the program, never by hand): for each hypothesis a per-seed paired difference `a − b` is measured; its mean and {:.0} % t confidence interval over the seeds are computed. Interval entirely above 0 (and the side condition, if any, holds) → **supported**; interval entirely below 0, or the side condition fails → **not supported**; otherwise (0 inside, or fewer than two seeds) → **inconclusive**.\n",
        crate::reproduce::stats::CONFIDENCE * 100.0
    )?;
    writeln!(
        md,
        "| | claim | measure (a − b) | a | b | effect | 95 % CI | MDE | verdict |"
    )?;
    writeln!(
        md,
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    )?;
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
            "detectable",
            "verdict",
        ],
    )?;
    for h in hs {
        let condition = h.condition.as_ref().map_or(String::new(), |(c, ok)| {
            format!("; condition: {c} — {}", if *ok { "holds" } else { "fails" })
        });
        writeln!(
            md,
            "| {} | {} | {}{} | {} | {} | {:+.4} | {} | {} | **{}** |",
            h.id,
            h.claim,
            cell(h.measure),
            cell(&condition),
            pm(&h.a, 4),
            pm(&h.b, 4),
            h.effect.mean,
            h.effect.interval(),
            detectable(&h.effect),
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
                num(h.effect.detectable),
                h.verdict.label().to_owned(),
            ])?;
        }
    }
    csv.finish()?;
    writeln!(md)?;
    power(md, hs)?;
    Ok(())
}

/// What a z1 hypothesis's power against its oracle arm says.
fn power_word(h: &Effect, oracle: &Effect) -> &'static str {
    if h.detectable.is_nan() {
        "too few seeds to say"
    } else if oracle.low.is_nan() || oracle.low <= 0.0 {
        "not answerable: the oracle's own effect is not clear of zero, so no z1 could be shown to help at these seeds (and, if the oracle's true effect is about zero, at any number of seeds)"
    } else if h.detectable < oracle.mean {
        "powered: an encoder as informative as the oracle would have been found"
    } else {
        "not powered: the oracle's effect is real but smaller than the MDE; more seeds are needed"
    }
}

fn detectable(e: &Effect) -> String {
    if e.detectable.is_nan() {
        "—".to_owned()
    } else {
        format!("{:.4}", e.detectable)
    }
}

/// Whether the z1 hypotheses could have found an effect the size of the
/// oracle's: their minimum detectable effect against the oracle arm's.
fn power(md: &mut String, hs: &[Hypothesis]) -> Result<()> {
    let find = |id: &str| hs.iter().find(|h| h.id == id);
    let seeds = hs.first().map_or(0, |h| h.effect.differences.len());
    writeln!(
        md,
        "**Power.** MDE is each row's minimum detectable effect: the smallest true mean difference that {seeds} seeds with the spread measured would find (the interval clear of zero) with probability {:.0} %, `(t₀.₉₇₅ + t₀.₈)·sd/√n`. A z1 hypothesis can only be answered where its MDE is below what an oracle one-hot of the human adds:\n",
        tandem_trainer::stats::POWER * 100.0
    )?;
    for (h2, oracle) in [
        ("H2·mix", "ref·oracle"),
        ("H2·scratch", "ref·oracle·scratch"),
        ("H2·guided", "ref·oracle·guided"),
    ] {
        let (Some(h), Some(o)) = (find(h2), find(oracle)) else {
            continue;
        };
        writeln!(
            md,
            "- {h2}: MDE {} against the oracle's effect {:+.4} {} — {}.",
            detectable(&h.effect),
            o.effect.mean,
            o.effect.interval(),
            power_word(&h.effect, &o.effect)
        )?;
    }
    writeln!(md)?;
    Ok(())
}
