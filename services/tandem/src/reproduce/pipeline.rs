//! One seed of the reproduction: the paper's four stages run as trainer jobs
//! on the platform, then every published model fetched back from the
//! registry and scored on held-out layouts beside its baselines.

mod scenarios;

use std::path::PathBuf;

use anyhow::{Context, Result};
use serde_json::json;
use tandem_env::human::Preset;
use tandem_env::{GridConfig, GridWorld, GuardRule, Layout, Observation};
use tandem_models::{Cvae, Policy};
use tandem_proto::v1::Stage;
use tandem_trainer::cvae::{CvaeConfig, build_windows, encode_windows};
use tandem_trainer::eval::{EvalSummary, distinct_layouts};
use tandem_trainer::pretrain::{PretrainConfig, evaluate_policy};
use tandem_trainer::shaping::{
    Comparison, Referee, ShapingRow, Team, TestEpisode, VALIDATION_SEED, compare, score,
    stage_four_layout, test_episodes, validation_for,
};
use tandem_trainer::shared::{Checkpoints, Setup, SharedConfig};

use super::client::{FinishedJob, JobSpec, Platform};
use super::stats::pca2;
use crate::env::render::{draw, to_lines};

pub use scenarios::{
    Budget, Encoder, HELD_OUT_SEED, LITERAL, MAIN, NORMALISED, SCENARIOS, STAGE_FOUR_HUMANS,
    Scenario,
};

/// A Stage I example episode (the paper's sparse and crowded examples).
#[derive(Debug, Clone)]
pub struct Example {
    /// `sparse` or `crowded`.
    pub kind: &'static str,
    /// Trees on the layout.
    pub trees: u32,
    /// The grid and the layout.
    pub grid: GridConfig,
    /// See `grid`.
    pub layout: Layout,
    /// The start state drawn as text.
    pub drawing: String,
    /// The greedy policy's actions.
    pub actions: Vec<usize>,
    /// Whether it reached the goal.
    pub success: bool,
    /// Its ΣR1 and the exact planner's optimum.
    pub r1: i64,
    /// The optimum.
    pub optimum: i64,
}

/// Stage I of one seed.
#[derive(Debug)]
pub struct StageOne {
    /// The trainer's job.
    pub job: FinishedJob,
    /// The published policy on the held-out layouts.
    pub held_out: EvalSummary,
    /// Two example episodes.
    pub examples: Vec<Example>,
}

/// Stage II of one seed.
#[derive(Debug)]
pub struct StageTwo {
    /// The cVAE on trials of all four presets.
    pub mixed: FinishedJob,
    /// The cVAE on the expert's trials only.
    pub expert: FinishedJob,
    /// Windows the mixed cVAE saw.
    pub windows: usize,
    /// `z1` of every window on its first two principal components, with
    /// the window's human.
    pub pca: Vec<(String, f64, f64)>,
    /// Variance share of the two components.
    pub pca_share: [f64; 2],
}

/// A Stage III run, trained and scored.
#[derive(Debug)]
pub struct ScenarioRun {
    /// Which.
    pub scenario: &'static Scenario,
    /// The trainer's job.
    pub job: FinishedJob,
    /// `π_sh` with the scenario's human on the held-out layouts.
    pub shared: ShapingRow,
    /// The Stage I policy on the same episodes.
    pub stage_one: ShapingRow,
}

/// Stage IV of one seed.
#[derive(Debug)]
pub struct StageFour {
    /// The trainer's eval job (test trials on the orchestrator).
    pub platform: FinishedJob,
    /// The fixed start layout.
    pub layout: Layout,
    /// The paper's tests on it, beside the baselines.
    pub fixed: Comparison,
    /// The held-out layouts, beside the baselines.
    pub held_out: Comparison,
}

/// Everything one seed produced.
#[derive(Debug)]
pub struct SeedRun {
    /// The seed.
    pub seed: u64,
    /// Stage I.
    pub stage1: StageOne,
    /// Stage II.
    pub stage2: StageTwo,
    /// Stage III, in [`SCENARIOS`] order.
    pub stage3: Vec<ScenarioRun>,
    /// Stage IV.
    pub stage4: StageFour,
}

impl SeedRun {
    /// The Stage III run of `key`.
    pub fn run(&self, key: &str) -> &ScenarioRun {
        self.stage3
            .iter()
            .find(|r| r.scenario.key == key)
            .unwrap_or_else(|| unreachable!("every scenario runs"))
    }
}

/// Runs one seed through the platform.
///
/// # Errors
/// A job that fails, or a platform call that does.
pub async fn run_seed(
    platform: &Platform,
    budget: &Budget,
    seed: u64,
    say: &dyn Fn(&str),
) -> Result<SeedRun> {
    let work = SeedWork {
        platform,
        budget,
        seed,
    };
    say(&format!("seed {seed}: Stage I (pretrain job)"));
    let stage1_job = work.pretrain().await?;
    let pretrain_version = stage1_job.job.model_version.clone();
    let mut surrogate = Policy::load(&platform.fetch(&pretrain_version).await?)?;
    let grid = surrogate.manifest().features.grid;

    say(&format!(
        "seed {seed}: Stage II (recording trials, cVAE jobs)"
    ));
    let (stage2, mixed_cvae, expert_cvae) =
        work.stage_two(&pretrain_version, &mut surrogate).await?;

    let layouts = distinct_layouts(&grid, budget.held_out, HELD_OUT_SEED);
    let stage1 = stage_one(stage1_job, &mut surrogate, &layouts, budget.held_out);

    let mut stage3 = Vec::with_capacity(SCENARIOS.len());
    let mut main_policy = None;
    for scenario in &SCENARIOS {
        say(&format!("seed {seed}: Stage III {}", scenario.key));
        let (cvae_version, cvae) = match scenario.encoder {
            Encoder::Mixed => (&stage2.mixed.job.model_version, &mixed_cvae),
            Encoder::Expert => (&stage2.expert.job.model_version, &expert_cvae),
        };
        let setup = Setup {
            grid,
            assist: scenario.assist(),
            surrogate: surrogate.net().clone(),
            cvae: Some(cvae.clone()),
            z1: scenario.z1,
        };
        let versions = [
            ("pretrain", pretrain_version.as_str()),
            ("cvae", cvae_version.as_str()),
        ];
        let (run, policy) = work
            .stage_three(scenario, &versions, &setup, &layouts)
            .await?;
        if scenario.key == MAIN {
            main_policy = Some((policy, setup, run.job.job.model_version.clone()));
        }
        stage3.push(run);
    }

    say(&format!("seed {seed}: Stage IV"));
    let main = main_policy.context("the main scenario ran")?;
    // The trials' encoder and surrogate serve the live versions: this seed's.
    platform.promote(&pretrain_version).await?;
    platform.promote(&stage2.mixed.job.model_version).await?;
    platform
        .await_encoder(&stage2.mixed.job.model_version)
        .await?;
    let stage4 = work.stage_four(&main, &layouts).await?;
    Ok(SeedRun {
        seed,
        stage1,
        stage2,
        stage3,
        stage4,
    })
}

/// One seed on its way through the platform: each stage's jobs and what
/// the report measures of them.
struct SeedWork<'a> {
    platform: &'a Platform,
    budget: &'a Budget,
    seed: u64,
}

impl SeedWork<'_> {
    /// Stage I's job.
    async fn pretrain(&self) -> Result<FinishedJob> {
        let config = PretrainConfig {
            steps: self.budget.pretrain_steps,
            seed: self.seed,
            ..PretrainConfig::default()
        };
        self.platform
            .run_job(JobSpec {
                stage: Stage::Pretrain,
                config: serde_json::to_value(&config)?,
                trial_ids: &[],
                publish_as: "pretrain",
                inputs: &[],
            })
            .await
    }

    /// Stage II: every preset's trials recorded, so the encoder sees (and
    /// the probe scores) a contrast between all four humans; the cVAE jobs
    /// on them and, for Scenario 1, on the expert's alone (the paper's
    /// data); the mixed cVAE's z1 of every window on two principal
    /// components. Also the two cVAEs, loaded.
    async fn stage_two(
        &self,
        pretrain_version: &str,
        surrogate: &mut Policy,
    ) -> Result<(StageTwo, Cvae, Cvae)> {
        let (platform, seed) = (self.platform, self.seed);
        let label = format!("seed-{seed}");
        let mut by_preset = Vec::with_capacity(Preset::ALL.len());
        for (k, preset) in Preset::ALL.into_iter().enumerate() {
            let ids = platform
                .record_trials(
                    preset,
                    self.budget.trials_per_human,
                    seed * 10_000 + 2_500 * k as u64,
                    &label,
                )
                .await?;
            by_preset.push((preset, ids));
        }
        let expert_ids = by_preset[0].1.clone();
        let all_ids: Vec<String> = by_preset.into_iter().flat_map(|(_, ids)| ids).collect();
        let mixed = self.cvae_job(pretrain_version, &all_ids, "cvae").await?;
        let expert = self
            .cvae_job(pretrain_version, &expert_ids, "cvae-expert")
            .await?;
        let grid = surrogate.manifest().features.grid;
        let load = |dir: PathBuf| Cvae::load(&dir, &grid).map(|(cvae, _)| cvae);
        let mut mixed_cvae = load(platform.fetch(&mixed.job.model_version).await?)?;
        let expert_cvae = load(platform.fetch(&expert.job.model_version).await?)?;
        let records = platform.records(&all_ids).await?;
        let windows = build_windows(&grid, &records, surrogate, mixed_cvae.spec().history)?;
        let z = encode_windows(&mut mixed_cvae, &windows);
        let (points, pca_share) = pca2(&z, mixed_cvae.spec().z_dim);
        let pca = points
            .into_iter()
            .enumerate()
            .map(|(i, (x, y))| (windows.labels[windows.trial[i]].clone(), x, y))
            .collect();
        let stage2 = StageTwo {
            mixed,
            expert,
            windows: windows.len(),
            pca,
            pca_share,
        };
        Ok((stage2, mixed_cvae, expert_cvae))
    }

    /// A cVAE job on `trial_ids`, published as `name`.
    async fn cvae_job(
        &self,
        pretrain_version: &str,
        trial_ids: &[String],
        name: &str,
    ) -> Result<FinishedJob> {
        let config = json!(CvaeConfig {
            epochs: self.budget.cvae_epochs,
            seed: self.seed,
            ..CvaeConfig::default()
        });
        self.platform
            .run_job(JobSpec {
                stage: Stage::Cvae,
                config,
                trial_ids,
                publish_as: name,
                inputs: &[("pretrain", pretrain_version)],
            })
            .await
    }

    /// Stage III's job for `scenario` on the model `versions`, then its
    /// policy scored greedily in `setup` on `layouts` with the scenario's
    /// human, beside the Stage I policy on the same episodes.
    async fn stage_three(
        &self,
        scenario: &'static Scenario,
        versions: &[(&str, &str)],
        setup: &Setup,
        layouts: &[Layout],
    ) -> Result<(ScenarioRun, Policy)> {
        let base = if scenario.guided {
            SharedConfig::default().guided()
        } else {
            SharedConfig::default()
        };
        let config = SharedConfig {
            assist: scenario.assist(),
            humans: scenario
                .humans
                .iter()
                .map(|&p| tandem_trainer::humans::HumanSource::Preset(p))
                .collect(),
            z1: scenario.z1,
            init: scenario.init,
            steps: self.budget.shared_steps,
            seed: self.seed,
            checkpoints: Some(Checkpoints {
                every_steps: self.budget.checkpoint_every,
                layouts: self.budget.checkpoint_layouts,
                ..Checkpoints::default()
            }),
            ..base
        };
        let job = self
            .platform
            .run_job(JobSpec {
                stage: Stage::Shared,
                config: serde_json::to_value(&config)?,
                trial_ids: &[],
                publish_as: &format!("shared-{}", scenario.key.replace('_', "-")),
                inputs: versions,
            })
            .await?;
        let policy = Policy::load(&self.platform.fetch(&job.job.model_version).await?)?;
        let tests = test_episodes(layouts, &[scenario.eval_human], self.seed);
        let mut referee = Referee::new(setup, GuardRule::default());
        let shared = first(score(&mut referee, Team::Shared(policy.net()), &tests))?;
        let stage_one = first(score(&mut referee, Team::AgentAlone, &tests))?;
        let run = ScenarioRun {
            scenario,
            job,
            shared,
            stage_one,
        };
        Ok((run, policy))
    }

    /// Stage IV of the main policy (with its setting and version): the
    /// trainer's eval job of test trials on the platform, then the paper's
    /// tests on the fixed start layout and the held-out layouts, beside the
    /// baselines.
    async fn stage_four(
        &self,
        (policy, setup, version): &(Policy, Setup, String),
        layouts: &[Layout],
    ) -> Result<StageFour> {
        let (budget, seed, grid) = (self.budget, self.seed, setup.grid);
        let platform = self
            .platform
            .run_job(JobSpec {
                stage: Stage::Eval,
                config: json!({
                    "model_version": version,
                    "tests": budget.platform_tests,
                    "humans": STAGE_FOUR_HUMANS,
                    "seed": 100_000 * seed,
                    "record": false,
                }),
                trial_ids: &[],
                publish_as: "",
                inputs: &[],
            })
            .await?;
        // The fixed start layout, like the paper's one (the same for every seed).
        let layout = stage_four_layout(&grid).context("the Stage IV start layout")?;
        let fixed_tests = test_episodes(
            &vec![layout.clone(); budget.tests],
            &STAGE_FOUR_HUMANS[1..],
            seed,
        );
        let validate = |tests: &[TestEpisode]| validation_for(&grid, tests, VALIDATION_SEED + seed);
        let against = |tests: &[TestEpisode]| {
            compare(
                setup,
                policy.net(),
                tests,
                &validate(tests),
                GuardRule::default(),
            )
        };
        let fixed = against(&fixed_tests);
        let held_out = against(&test_episodes(layouts, &STAGE_FOUR_HUMANS, seed + 1));
        Ok(StageFour {
            platform,
            layout,
            fixed,
            held_out,
        })
    }
}

/// Stage I's `job` and its policy `surrogate`, scored greedily on
/// `held_out` held-out layouts, with two example episodes among `layouts`.
fn stage_one(
    job: FinishedJob,
    surrogate: &mut Policy,
    layouts: &[Layout],
    held_out: usize,
) -> StageOne {
    let grid = surrogate.manifest().features.grid;
    StageOne {
        held_out: evaluate_policy(surrogate, &grid, held_out, HELD_OUT_SEED, GuardRule::Greedy),
        examples: examples(surrogate, &grid, layouts),
        job,
    }
}

fn first(rows: Vec<ShapingRow>) -> Result<ShapingRow> {
    rows.into_iter().next().context("no episodes were scored")
}

/// The greedy Stage I policy on the sparsest and the most crowded held-out
/// layout.
fn examples(policy: &mut Policy, grid: &GridConfig, layouts: &[Layout]) -> Vec<Example> {
    let sparse = layouts.iter().min_by_key(|l| l.total());
    let crowded = layouts.iter().max_by_key(|l| l.total());
    [("sparse", sparse), ("crowded", crowded)]
        .into_iter()
        .filter_map(|(kind, layout)| Some(example(policy, grid, kind, layout?)))
        .collect()
}

fn example(policy: &mut Policy, grid: &GridConfig, kind: &'static str, layout: &Layout) -> Example {
    use tandem_env::human::GreedyPolicy;
    let mut world = GridWorld::new(*grid, layout);
    let drawing = to_lines(&draw(&world, 2.0)).join("\n");
    let optimum = tandem_env::Solution::solve(&world, tandem_env::DEFAULT_STATE_LIMIT)
        .map_or(0, |s| s.optimal_return());
    let mut features = vec![0.0; grid.feature_len()];
    let (mut actions, mut r1, mut success) = (Vec::new(), 0i64, false);
    while !world.is_done() {
        Observation::of(&world).write_features(grid, &mut features);
        let action = policy.greedy(&features);
        let Ok(outcome) = world.step(action) else {
            break;
        };
        actions.push(action.index());
        r1 += i64::from(outcome.reward);
        success |= outcome.success();
    }
    Example {
        kind,
        trees: layout.total(),
        grid: *grid,
        layout: layout.clone(),
        drawing,
        actions,
        success,
        r1,
        optimum,
    }
}

/// Fixed-layout tests of one seed as the paper's Stage IV rows.
pub fn shared_rows(c: &Comparison) -> impl Iterator<Item = &ShapingRow> {
    c.rows.iter().filter(|r| r.team == "shared")
}

/// The episodes of a comparison's rows for one team and human.
pub fn row<'c>(c: &'c Comparison, team: &str, human: Preset) -> Option<&'c ShapingRow> {
    c.rows.iter().find(|r| r.team == team && r.human == human)
}
