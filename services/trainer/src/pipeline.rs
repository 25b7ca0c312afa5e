//! Each training stage from its inputs to a saved model: what a training
//! job ([`crate::jobs`]) and `tandem train` both run, so the two cannot
//! drift apart. A stage trains, saves the model and its manifest (the
//! settings, and the metrics below) into a directory, and hands back what
//! it trained for the caller's own use: a job's gate and publication, the
//! command line's tables, figures and summary.

use std::collections::BTreeMap;
use std::path::Path;

use tandem_env::GridConfig;
use tandem_env::human::Replay;
use tandem_models::{Cvae, Features, InputLayout, ModelError, Policy, save_policy};

use crate::cvae::{
    CvaeConfig, CvaeError, CvaeTrained, ProbeReport, Windows, build_windows, metrics, train_cvae,
};
use crate::humans::PoolError;
use crate::ppo::Progress;
use crate::pretrain::{PretrainConfig, Pretrained, pretrain as train_pretrain, trained_config};
use crate::record::StepRecord;
use crate::shared::{Checkpoint, Setup, SharedConfig, SharedTrained, train_shared};

/// A manifest's metrics, by name.
pub type Metrics = BTreeMap<String, f64>;

/// Why a stage did not end with a saved model.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// A model did not load, did not fit, or did not save.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The records do not make a cVAE training set, or training failed.
    #[error(transparent)]
    Cvae(#[from] CvaeError),
    /// The training humans cannot be built.
    #[error(transparent)]
    Humans(#[from] PoolError),
    /// The settings could not be written into the manifest.
    #[error("the stage's settings could not be recorded: {0}")]
    Settings(#[from] serde_json::Error),
    /// The Stage I policy's manifest does not say how it was trained.
    #[error("the pretrain model's manifest: {0}")]
    PretrainManifest(serde_json::Error),
}

/// Stage I: trains `config`, evaluates the policy on held-out layouts and
/// saves it into `out`. `on_update` returns `false` to stop early.
///
/// # Errors
/// [`StageError`] when the policy cannot be saved.
pub fn pretrain(
    config: &PretrainConfig,
    out: &Path,
    on_update: impl FnMut(&Progress) -> bool,
) -> Result<(Pretrained, Metrics), StageError> {
    let trained = train_pretrain(config, on_update);
    let (p, eval) = (&trained.progress, &trained.eval);
    let metrics = BTreeMap::from([
        ("success_rate".to_owned(), eval.success_rate),
        ("return_ratio".to_owned(), eval.return_ratio),
        ("mean_steps".to_owned(), eval.mean_steps),
        ("eval_layouts".to_owned(), eval.episodes as f64),
        ("steps".to_owned(), p.steps as f64),
        ("wall_s".to_owned(), p.wall_s),
        ("spr".to_owned(), p.spr),
    ]);
    save_policy(
        out,
        &trained.net,
        Features::grid(config.grid),
        serde_json::to_value(config)?,
        metrics.clone(),
    )?;
    Ok((trained, metrics))
}

/// What Stage II made: the windows it trained on, the trained cVAE, its
/// probes, and the manifest's metrics.
pub struct CvaeStage {
    /// The windows of the records.
    pub windows: Windows,
    /// The trained cVAE and its curves.
    pub trained: CvaeTrained,
    /// How well z1 tells the humans apart, beside its references.
    pub probes: ProbeReport,
    /// The manifest's metrics.
    pub metrics: Metrics,
}

/// Stage II on `grid`: the windows of `records`, each error labelled by
/// `surrogate`'s greedy action, the cVAE trained on them and probed, and
/// saved into `out`. The manifest's record of how it was trained holds the
/// settings and `source` (what the records came from, by name).
///
/// # Errors
/// [`StageError`] for records that make no training set, or a save that
/// fails.
pub fn cvae(
    grid: &GridConfig,
    records: &[StepRecord],
    surrogate: &mut Policy,
    config: &CvaeConfig,
    (out, source): (&Path, (&str, serde_json::Value)),
    on_epoch: impl FnMut(usize, f64, f64),
) -> Result<CvaeStage, StageError> {
    let windows = build_windows(grid, records, surrogate, config.history)?;
    let mut trained = train_cvae(grid, &windows, config, on_epoch)?;
    let probes = ProbeReport::new(&mut trained, &windows);
    let mut metrics = metrics(&trained, &probes);
    metrics.insert("trials".to_owned(), windows.trials.len() as f64);
    metrics.insert("windows".to_owned(), windows.len() as f64);
    let mut training = serde_json::json!({ "stage": "cvae", "config": config });
    training[source.0] = source.1;
    trained.cvae.save(out, grid, training, metrics.clone())?;
    Ok(CvaeStage {
        windows,
        trained,
        probes,
        metrics,
    })
}

/// What Stage III starts from: the Stage I policy (the surrogate optimum
/// and the warm start) with the reward scale it was trained with, and the
/// Stage II cVAE.
pub struct SharedInputs {
    /// The Stage I policy.
    pub pretrained: Policy,
    /// The reward scale the Stage I policy learnt with.
    pub reward_scale: f32,
    /// The cVAE whose encoder gives z1.
    pub cvae: Cvae,
}

impl SharedInputs {
    /// Loads the Stage I policy in `pretrained` and the cVAE in `cvae`; both
    /// must be of `grid` when one is given, else of the policy's grid.
    ///
    /// # Errors
    /// [`StageError`] for a model that does not load, is not a Stage I
    /// policy, or is of another grid.
    pub fn load(
        pretrained: &Path,
        cvae: &Path,
        grid: Option<&GridConfig>,
    ) -> Result<Self, StageError> {
        let policy = Policy::load(pretrained)?;
        let grid = *grid.unwrap_or(&policy.manifest().features.grid);
        policy.manifest().check(&grid, InputLayout::Grid)?;
        let reward_scale = trained_config(&policy)
            .map_err(StageError::PretrainManifest)?
            .ppo
            .reward_scale;
        let (cvae, _) = Cvae::load(cvae, &grid)?;
        Ok(Self {
            pretrained: policy,
            reward_scale,
            cvae,
        })
    }

    /// The grid both are of.
    pub fn grid(&self) -> GridConfig {
        self.pretrained.manifest().features.grid
    }

    /// The setting `config`'s policy is trained and scored in.
    pub fn setup(&self, config: &SharedConfig) -> Setup {
        Setup {
            grid: self.grid(),
            assist: config.assist,
            surrogate: self.pretrained.net().clone(),
            cvae: Some(self.cvae.clone()),
            z1: config.z1,
        }
    }
}

/// Stage III: `config`'s policy trained from `inputs` (with the human
/// actions of `replay` for replay humans). `on_update` returns `false` to
/// stop early. Save it with [`save_shared`] once it is scored.
///
/// # Errors
/// [`StageError`] when the humans cannot be built.
pub fn shared(
    config: &SharedConfig,
    inputs: &SharedInputs,
    replay: Option<&Replay>,
    on_update: impl FnMut(&Progress, Option<&Checkpoint>) -> bool,
) -> Result<SharedTrained, StageError> {
    Ok(train_shared(
        config,
        inputs.pretrained.net(),
        inputs.reward_scale,
        Some(inputs.cvae.clone()),
        replay,
        on_update,
    )?)
}

/// Saves `trained`, the policy of `config`, into `out`, its manifest's
/// metrics `scores` (the caller's scores of it, if any) with the training's
/// own.
///
/// # Errors
/// [`StageError`] when the save fails.
pub fn save_shared(
    config: &SharedConfig,
    trained: &SharedTrained,
    out: &Path,
    mut scores: Metrics,
) -> Result<Metrics, StageError> {
    scores.insert("spr".to_owned(), trained.progress.spr);
    scores.insert("steps".to_owned(), trained.progress.steps as f64);
    scores.insert(
        "mean_return".to_owned(),
        f64::from(trained.progress.mean_return),
    );
    save_policy(
        out,
        &trained.net,
        Features::assist(config.grid),
        serde_json::to_value(config)?,
        scores.clone(),
    )?;
    Ok(scores)
}
