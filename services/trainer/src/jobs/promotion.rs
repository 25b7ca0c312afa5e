//! The gate an admin's promotion passes (`tandem model promote`, the
//! research page's Promote, a publication with `--promote`): the version is
//! scored beside its name's live one the way a job of its kind scores its
//! candidate ([`super::gate`]), and it goes live only if it scores higher.
//!
//! - A Stage I policy: the return ratio on the Stage I evaluation's
//!   held-out layouts (the default configuration's, whatever the version's
//!   manifest says, so a version cannot pick its own test).
//! - A Stage III policy: the mean return with the preset humans of its
//!   training configuration on the gate's layouts, beside the live
//!   `pretrain` (the surrogate) and `cvae` (its `z1`), as its job would be.
//! - A cVAE: how well a probe tells simulated preset humans apart from its
//!   `z1`, on manual trials recorded here with the live `pretrain` as the
//!   surrogate (a job compares on its own records, which a promotion lacks).
//!
//! A version that cannot be scored (it does not load, nothing live to score
//! it with) is refused: only `--force` makes it live.

use std::path::Path;
use std::sync::Arc;

use tandem_env::human::Preset;
use tandem_env::{GridConfig, GuardRule};
use tandem_models::{Cvae, InputLayout, MANIFEST_FILE, Manifest, ModelKind, Policy};
use tandem_proto::v1::Evaluation;
use tandem_registry::{Candidacy, Gate, Registry};

use super::gate::{self, LiveModel, StageTwoData, Verdict};
use crate::cvae::{build_windows, encode_windows, probe};
use crate::pretrain::{PretrainConfig, evaluate_policy};
use crate::record::{StepRecord, record_manual};
use crate::shared::{Setup, SharedConfig};

/// Manual trials recorded for a cVAE's gate, per preset human.
pub const CVAE_GATE_EPISODES: usize = 12;
/// Their seed (apart from every training and gate seed).
pub const CVAE_GATE_SEED: u64 = 7_000_011;

/// The trainer's gate, for the registry it serves beside.
#[derive(Debug, Clone)]
pub struct PromotionGate {
    registry: Arc<Registry>,
}

impl PromotionGate {
    /// Scores versions of `registry`, using its live `pretrain` and `cvae`
    /// where a version's kind needs them.
    pub fn new(registry: Arc<Registry>) -> Self {
        Self { registry }
    }

    /// The live version of `name`'s directory.
    fn live_dir(&self, name: &str) -> Result<std::path::PathBuf, String> {
        self.registry
            .get(name, 0)
            .map(|(_, dir)| dir)
            .map_err(|_| format!("no {name} model is live to score it with"))
    }

    fn verdict(&self, name: &str, dir: &Path, live: &LiveModel) -> Result<Verdict, String> {
        let manifest = Manifest::read(&dir.join(MANIFEST_FILE)).map_err(|e| e.to_string())?;
        let grid = manifest.features.grid;
        match (manifest.kind, manifest.features.layout) {
            (ModelKind::Policy, InputLayout::Grid) => {
                let config = PretrainConfig {
                    grid,
                    ..PretrainConfig::default()
                };
                let mut policy = Policy::load(dir).map_err(|e| e.to_string())?;
                let own = evaluate_policy(
                    &mut policy,
                    &config.grid,
                    config.eval_layouts,
                    config.eval_seed,
                    GuardRule::Greedy,
                )
                .return_ratio;
                Ok(gate::pretrain(name, &config, own, Some(live)))
            }
            (ModelKind::Policy, InputLayout::Assist) => {
                let config: SharedConfig =
                    serde_json::from_value(manifest.training.clone()).unwrap_or_default();
                let policy = Policy::load(dir).map_err(|e| e.to_string())?;
                let surrogate =
                    Policy::load(&self.live_dir("pretrain")?).map_err(|e| e.to_string())?;
                let cvae = match self.live_dir("cvae") {
                    Ok(d) => Some(Cvae::load(&d, &grid).map_err(|e| e.to_string())?.0),
                    Err(_) => None,
                };
                let setup = Setup {
                    grid,
                    assist: config.assist,
                    surrogate: surrogate.net().clone(),
                    cvae,
                    z1: config.z1,
                };
                Ok(gate::shared(
                    name,
                    &setup,
                    &config.humans,
                    policy.net(),
                    config.seed,
                    Some(live),
                ))
            }
            (ModelKind::Cvae, _) => self.cvae_verdict(name, dir, &grid, live),
            (kind, layout) => Err(format!("no gate scores a {kind:?} reading {layout:?}")),
        }
    }

    fn cvae_verdict(
        &self,
        name: &str,
        dir: &Path,
        grid: &GridConfig,
        live: &LiveModel,
    ) -> Result<Verdict, String> {
        let (mut cvae, _) = Cvae::load(dir, grid).map_err(|e| e.to_string())?;
        let mut surrogate = Policy::load(&self.live_dir("pretrain")?).map_err(|e| e.to_string())?;
        let records = preset_trials(grid);
        let windows = build_windows(grid, &records, &mut surrogate, cvae.spec().history)
            .map_err(|e| e.to_string())?;
        // Two trials of every three fit the probe, the third scores it:
        // each human is on both sides (its trials are recorded together).
        let train: Vec<bool> = (0..windows.trials.len()).map(|t| t % 3 != 2).collect();
        let own = probe(
            &encode_windows(&mut cvae, &windows),
            cvae.spec().z_dim,
            &windows,
            &train,
        );
        let data = StageTwoData {
            records: &records,
            windows: &windows,
            surrogate: &mut surrogate,
        };
        Ok(gate::cvae(name, grid, &train, data, own, Some(live)))
    }
}

/// Manual trials of every preset human, labelled with its name.
fn preset_trials(grid: &GridConfig) -> Vec<StepRecord> {
    Preset::ALL
        .into_iter()
        .enumerate()
        .flat_map(|(i, preset)| {
            record_manual(
                grid,
                preset.build().as_mut(),
                preset.name(),
                CVAE_GATE_EPISODES,
                CVAE_GATE_SEED + i as u64,
                None,
            )
        })
        .collect()
}

impl Gate for PromotionGate {
    fn evaluate(&self, candidacy: &Candidacy) -> Evaluation {
        let name = candidacy.version.name.as_str();
        let live = LiveModel {
            version: candidacy.live.version,
            dir: candidacy.live_dir.clone(),
        };
        match self.verdict(name, &candidacy.dir, &live) {
            Ok(verdict) => verdict.into_evaluation(),
            Err(why) => Evaluation {
                metric: String::new(),
                candidate: f64::NAN,
                live_version: live.version,
                live: f64::NAN,
                promoted: false,
                verdict: format!(
                    "{name}:{} could not be scored beside {name}:{}: {why}",
                    candidacy.version.version, live.version
                ),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use tandem_models::{ActorCritic, ActorCriticSpec, CvaeSpec, Features, save_policy};
    use tandem_registry::{Approval, Publication};

    use super::*;

    fn asset(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../models/assets")
            .join(name)
    }

    /// A registry holding the shipped models, each live as version 1.
    fn shipped() -> (tempfile::TempDir, Arc<Registry>) {
        let dir = tempfile::tempdir().unwrap();
        let registry = Arc::new(Registry::open(dir.path()).unwrap());
        for name in ["pretrain", "cvae", "shared"] {
            registry
                .publish_dir(name, &asset(name), Publication::default())
                .unwrap();
        }
        (dir, registry)
    }

    /// An untrained model of `name`'s kind, published as its version 2.
    fn untrained(registry: &Registry, name: &str) {
        let out = tempfile::tempdir().unwrap();
        let grid = GridConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let policy = |features: Features, rng: &mut ChaCha8Rng| {
            let net = ActorCritic::new(ActorCriticSpec::paper(features.len), rng);
            save_policy(
                out.path(),
                &net,
                features,
                serde_json::json!({}),
                Default::default(),
            )
            .unwrap();
        };
        match name {
            "pretrain" => policy(Features::grid(grid), &mut rng),
            "shared" => policy(Features::assist(grid), &mut rng),
            _ => {
                Cvae::new(CvaeSpec::paper(&grid), &mut rng)
                    .save(out.path(), &grid, serde_json::json!({}), Default::default())
                    .unwrap();
            }
        }
        let v = registry
            .publish_dir(name, out.path(), Publication::default())
            .unwrap();
        assert_eq!((v.version, v.live), (2, false));
    }

    fn gate(registry: &Arc<Registry>, name: &str, version: u32) -> Evaluation {
        let candidacy = registry.candidacy(name, version).unwrap();
        PromotionGate::new(Arc::clone(registry)).evaluate(&candidacy)
    }

    /// The gate scores each kind beside the live version, on the metric its
    /// job's gate uses: an untrained policy does not beat a shipped one and
    /// a shipped one beats an untrained one live; a cVAE is scored on the
    /// probe (trained and untrained encoders are close on it, DESIGN §5, so
    /// only that both were scored and the verdict follows the scores).
    #[test]
    fn each_kind_is_scored_beside_the_live_version_as_its_job_would_be() {
        let (_dir, registry) = shipped();
        for (name, metric) in [
            ("pretrain", "return_ratio"),
            ("shared", "mean_return"),
            ("cvae", "probe_balanced_accuracy"),
        ] {
            untrained(&registry, name);
            let worse = gate(&registry, name, 2);
            assert_eq!(
                (worse.metric.as_str(), worse.live_version),
                (metric, 1),
                "{name}: {worse:?}"
            );
            assert!(
                worse.candidate.is_finite() && worse.live.is_finite(),
                "{name}: {worse:?}"
            );
            assert_eq!(
                worse.promoted,
                worse.candidate > worse.live,
                "{name}: {worse:?}"
            );
            registry.promote(name, 2, "test", Approval::Forced).unwrap();
            let back = gate(&registry, name, 1);
            assert_eq!(back.live_version, 2, "{name}: {back:?}");
            assert_eq!(
                back.promoted,
                back.candidate > back.live,
                "{name}: {back:?}"
            );
            if name != "cvae" {
                assert!(!worse.promoted, "{name}: {worse:?}");
                assert!(
                    worse.verdict.contains(&format!("does not beat {name}:1")),
                    "{worse:?}"
                );
                assert!(back.promoted, "{name}: {back:?}");
            }
        }
    }

    /// What cannot be scored is refused: a policy for the grid whose
    /// surrogate is missing (no `pretrain` live to play a Stage III policy
    /// beside), with why.
    #[test]
    fn a_version_that_cannot_be_scored_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let registry = Arc::new(Registry::open(dir.path()).unwrap());
        registry
            .publish_dir("shared", &asset("shared"), Publication::default())
            .unwrap();
        untrained(&registry, "shared");
        let refused = gate(&registry, "shared", 2);
        assert!(!refused.promoted, "{refused:?}");
        assert!(
            refused.verdict.contains("no pretrain model is live"),
            "{refused:?}"
        );
    }
}
