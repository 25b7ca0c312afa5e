//! H1–H4: each hypothesis's paired per-seed effect, its verdict, and its
//! section of the report.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use serde::Serialize;
use tandem_proto::v1::JobProgress;

use crate::reproduce::pipeline::SeedRun;
use crate::reproduce::stats::{Effect, Verdict, mean_sd, pm};

use super::*;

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
pub(super) fn auc(curve: &[JobProgress]) -> f64 {
    mean_sd(&curve.iter().map(|p| p.mean_reward).collect::<Vec<_>>()).0
}

pub(super) fn per_seed(runs: &[SeedRun], f: impl Fn(&SeedRun) -> f64) -> Vec<f64> {
    runs.iter().map(f).collect()
}

pub(super) fn rate(v: Option<f64>) -> f64 {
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

pub(super) fn hypotheses_section(md: &mut String, dir: &Path, hs: &[Hypothesis]) -> Result<()> {
    writeln!(md, "## Hypotheses\n")?;
    writeln!(
        md,
        "**Rule** (applied by the program, never by hand): for each hypothesis a per-seed paired difference `a − b` is measured; its mean and {:.0} % t confidence interval over the seeds are computed. Interval entirely above 0 (and the side condition, if any, holds) → **supported**; interval entirely below 0, or the side condition fails → **not supported**; otherwise (0 inside, or fewer than two seeds) → **inconclusive**.\n",
        crate::reproduce::stats::CONFIDENCE * 100.0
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
