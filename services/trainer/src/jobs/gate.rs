//! The promotion gate: a job's model is a candidate, scored beside the
//! version live under its name on the job's own evaluation (the same
//! layouts, humans and seeds), and it goes live only if it scores higher.
//! Anything that cannot be compared (no evaluation, a live model of another
//! shape) stays a candidate. An admin's promotion passes the same gates
//! ([`super::promotion`]) unless forced.

use std::path::{Path, PathBuf};

use tandem_env::human::{GreedyPolicy, Preset};
use tandem_env::{GridConfig, GuardRule};
use tandem_models::{Cvae, Features, Policy};
use tandem_proto::v1::{Evaluation, ModelVersion};
use tandem_registry::{Promotion, Publication};

use crate::cvae::{Windows, build_windows, encode_windows, probe};
use crate::eval::distinct_layouts;
use crate::humans::HumanSource;
use crate::pretrain::{PretrainConfig, evaluate_policy};
use crate::record::StepRecord;
use crate::shaping::{Referee, Team, score, test_episodes};
use crate::shared::Setup;

/// Held-out layouts a Stage III candidate and the live policy play.
pub const SHARED_GATE_LAYOUTS: usize = 40;
/// Their generator's seed (apart from every training seed).
pub const SHARED_GATE_SEED: u64 = 7_000_003;

/// The version live under the name a job publishes as, when there is one.
#[derive(Debug, Clone)]
pub struct LiveModel {
    /// Its version.
    pub version: u32,
    /// Its checkpoint directory.
    pub dir: PathBuf,
}

impl LiveModel {
    /// The live version of `name` in `registry`.
    pub fn of(registry: &tandem_registry::Registry, name: &str) -> Option<Self> {
        registry
            .get(name, 0)
            .ok()
            .map(|(v, dir): (ModelVersion, PathBuf)| Self {
                version: v.version,
                dir,
            })
    }
}

/// What a job's candidate scored: its metric and value, and the live
/// version's on the same evaluation (or why it has none).
#[derive(Debug, Clone)]
pub struct Verdict {
    evaluation: Evaluation,
}

impl Verdict {
    /// Compares `candidate` with `live`'s score from `score_live`; `Err`
    /// from it is why the two cannot be compared.
    pub fn new(
        name: &str,
        metric: &str,
        candidate: Option<f64>,
        live: Option<&LiveModel>,
        score_live: impl FnOnce(&Path) -> Result<f64, String>,
    ) -> Self {
        let base = Evaluation {
            metric: metric.to_owned(),
            candidate: candidate.unwrap_or(f64::NAN),
            ..Evaluation::default()
        };
        let evaluation = match (live, candidate) {
            (None, _) => Evaluation {
                promoted: true,
                verdict: format!("the first version of {name}"),
                ..base
            },
            (Some(_), None) => Evaluation {
                verdict: format!(
                    "the job could not measure its {metric}; a candidate for an admin to promote"
                ),
                ..base
            },
            (Some(live), Some(c)) => match score_live(&live.dir) {
                Err(why) => Evaluation {
                    verdict: format!(
                        "not compared with {name}:{}: {why}; a candidate for an admin to promote",
                        live.version
                    ),
                    ..base
                },
                Ok(l) => {
                    let beats = c > l;
                    let verdict = if beats {
                        format!("{metric} {c:.4} beats {name}:{}'s {l:.4}", live.version)
                    } else {
                        format!(
                            "{metric} {c:.4} does not beat {name}:{}'s {l:.4}; it stays a candidate",
                            live.version
                        )
                    };
                    Evaluation {
                        live_version: live.version,
                        live: l,
                        promoted: beats,
                        verdict,
                        ..base
                    }
                }
            },
        };
        Self { evaluation }
    }

    /// How the candidate is published, by `by`.
    pub fn publication(&self, by: String) -> Publication {
        Publication {
            promotion: if self.evaluation.promoted {
                Promotion::IfLiveIs(self.evaluation.live_version)
            } else {
                Promotion::Candidate
            },
            evaluation: Some(self.evaluation.clone()),
            by,
        }
    }

    /// The comparison, as the registry keeps it.
    pub fn into_evaluation(self) -> Evaluation {
        self.evaluation
    }
}

/// Stage I: the held-out return ratio of the job's final evaluation,
/// replayed with the live policy.
pub fn pretrain(
    name: &str,
    config: &PretrainConfig,
    return_ratio: f64,
    live: Option<&LiveModel>,
) -> Verdict {
    Verdict::new(name, "return_ratio", Some(return_ratio), live, |dir| {
        let mut policy = Policy::load(dir).map_err(|e| e.to_string())?;
        if policy.manifest().features != Features::grid(config.grid) {
            return Err("it is a policy for other features".to_owned());
        }
        Ok(evaluate_policy(
            &mut policy,
            &config.grid,
            config.eval_layouts,
            config.eval_seed,
            // As the candidate's own figure was measured in training.
            GuardRule::Greedy,
        )
        .return_ratio)
    })
}

/// Stage II: the probe's balanced accuracy telling the job's humans apart
/// on its validation trials (those `train_trials` does not mark), from the
/// candidate's `z1` and from the live encoder's (over windows of the live
/// encoder's own history, built from the same records, so both are scored
/// on the same trials).
pub fn cvae(
    name: &str,
    grid: &GridConfig,
    train_trials: &[bool],
    data: StageTwoData<'_>,
    accuracy: Option<f64>,
    live: Option<&LiveModel>,
) -> Verdict {
    Verdict::new(name, "probe_balanced_accuracy", accuracy, live, |dir| {
        let (mut cvae, _) = Cvae::load(dir, grid).map_err(|e| e.to_string())?;
        let history = cvae.spec().history;
        let rebuilt;
        let windows = if history == data.windows.history {
            data.windows
        } else {
            rebuilt = build_windows(grid, data.records, data.surrogate, history)
                .map_err(|e| e.to_string())?;
            &rebuilt
        };
        let z = encode_windows(&mut cvae, windows);
        probe(&z, cvae.spec().z_dim, windows, train_trials)
            .ok_or_else(|| "the probe lacks a class".to_owned())
    })
}

/// What a Stage II job trained on: its records, the windows built from them,
/// and the surrogate that labelled their errors.
pub struct StageTwoData<'a> {
    /// The records.
    pub records: &'a [StepRecord],
    /// The candidate's windows.
    pub windows: &'a Windows,
    /// The surrogate optimum.
    pub surrogate: &'a mut dyn GreedyPolicy,
}

/// The preset humans a Stage III gate plays with: the job's own presets, or
/// the expert and the medium human when it trained on replays only.
pub(super) fn gate_humans(humans: &[HumanSource]) -> Vec<Preset> {
    let presets: Vec<Preset> = humans
        .iter()
        .filter_map(|h| match h {
            HumanSource::Preset(p) => Some(*p),
            _ => None,
        })
        .collect();
    if presets.is_empty() {
        vec![Preset::Expert, Preset::Medium]
    } else {
        presets
    }
}

/// Stage III: the mean return of the candidate and of the live policy with
/// the job's humans on held-out layouts, both under the job's setup.
pub fn shared(
    name: &str,
    setup: &Setup,
    humans: &[HumanSource],
    candidate: &tandem_models::ActorCritic,
    seed: u64,
    live: Option<&LiveModel>,
) -> Verdict {
    let layouts = distinct_layouts(&setup.grid, SHARED_GATE_LAYOUTS, SHARED_GATE_SEED);
    let tests = test_episodes(&layouts, &gate_humans(humans), seed);
    let mean_return = |net: &tandem_models::ActorCritic| {
        let rows = score(
            &mut Referee::new(setup, GuardRule::default()),
            Team::Shared(net),
            &tests,
        );
        let episodes: usize = rows.iter().map(|r| r.episodes).sum();
        rows.iter()
            .map(|r| r.mean_return * r.episodes as f64)
            .sum::<f64>()
            / episodes.max(1) as f64
    };
    let own = mean_return(candidate);
    Verdict::new(name, "mean_return", Some(own), live, |dir| {
        let policy = Policy::load(dir).map_err(|e| e.to_string())?;
        if policy.manifest().features != Features::assist(setup.grid) {
            return Err("it is a policy for other features".to_owned());
        }
        Ok(mean_return(policy.net()))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn live(version: u32) -> LiveModel {
        LiveModel {
            version,
            dir: PathBuf::from("/nonexistent"),
        }
    }

    #[test]
    fn a_candidate_goes_live_only_when_it_beats_the_live_version() {
        let first = Verdict::new("m", "x", Some(0.1), None, |_| unreachable!());
        assert!(first.evaluation.promoted);
        assert_eq!(
            first.publication("job 1".into()).promotion,
            Promotion::IfLiveIs(0)
        );

        let better = Verdict::new("m", "x", Some(0.9), Some(&live(3)), |_| Ok(0.5));
        assert!(better.evaluation.promoted);
        assert_eq!(better.evaluation.live_version, 3);
        assert_eq!(
            better.publication("job 1".into()).promotion,
            Promotion::IfLiveIs(3)
        );

        for (candidate, live_score) in [(0.5, 0.5), (0.035, 0.9)] {
            let worse = Verdict::new("m", "x", Some(candidate), Some(&live(3)), |_| {
                Ok(live_score)
            });
            assert!(!worse.evaluation.promoted, "{candidate} vs {live_score}");
            assert_eq!(
                worse.publication("job 1".into()).promotion,
                Promotion::Candidate
            );
            assert!(worse.evaluation.verdict.contains("does not beat m:3"));
        }

        let other = Verdict::new("m", "x", Some(0.9), Some(&live(3)), |_| {
            Err("it is a policy for other features".into())
        });
        assert!(!other.evaluation.promoted);
        assert!(other.evaluation.verdict.contains("other features"));
        let unmeasured = Verdict::new("m", "x", None, Some(&live(3)), |_| Ok(0.0));
        assert!(!unmeasured.evaluation.promoted);
        // NaN never beats anything either.
        let nan = Verdict::new("m", "x", Some(f64::NAN), Some(&live(3)), |_| Ok(0.0));
        assert!(!nan.evaluation.promoted);
    }
}
