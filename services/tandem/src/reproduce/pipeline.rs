//! One seed of the reproduction: the paper's four stages run as trainer jobs
//! on the platform, then every published model fetched back from the
//! registry and scored on held-out layouts beside its baselines.

mod scenarios;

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
    say(&format!("seed {seed}: Stage I (pretrain job)"));
    let pretrain_config = PretrainConfig {
        steps: budget.pretrain_steps,
        seed,
        ..PretrainConfig::default()
    };
    let stage1_job = platform
        .run_job(JobSpec {
            stage: Stage::Pretrain,
            config: serde_json::to_value(&pretrain_config)?,
            trial_ids: &[],
            publish_as: "pretrain",
            inputs: &[],
        })
        .await?;
    let pretrain_version = stage1_job.job.model_version.clone();
    let pretrain_dir = platform.fetch(&pretrain_version).await?;

    say(&format!(
        "seed {seed}: Stage II (recording trials, cVAE jobs)"
    ));
    let label = format!("seed-{seed}");
    // Every preset's trials, so the encoder sees (and the probe scores) a
    // contrast between all four humans; Scenario 1's encoder keeps the
    // paper's expert-only data.
    let mut by_preset = Vec::with_capacity(Preset::ALL.len());
    for (k, preset) in Preset::ALL.into_iter().enumerate() {
        let ids = platform
            .record_trials(
                preset,
                budget.trials_per_human,
                seed * 10_000 + 2_500 * k as u64,
                &label,
            )
            .await?;
        by_preset.push((preset, ids));
    }
    let expert_ids = by_preset[0].1.clone();
    let all_ids: Vec<String> = by_preset.into_iter().flat_map(|(_, ids)| ids).collect();
    let cvae_config = json!(CvaeConfig {
        epochs: budget.cvae_epochs,
        seed,
        ..CvaeConfig::default()
    });
    let inputs = [("pretrain", pretrain_version.as_str())];
    let mixed = platform
        .run_job(JobSpec {
            stage: Stage::Cvae,
            config: cvae_config.clone(),
            trial_ids: &all_ids,
            publish_as: "cvae",
            inputs: &inputs,
        })
        .await?;
    let expert = platform
        .run_job(JobSpec {
            stage: Stage::Cvae,
            config: cvae_config,
            trial_ids: &expert_ids,
            publish_as: "cvae-expert",
            inputs: &inputs,
        })
        .await?;
    let mixed_dir = platform.fetch(&mixed.job.model_version).await?;
    let expert_dir = platform.fetch(&expert.job.model_version).await?;
    let mut surrogate = Policy::load(&pretrain_dir)?;
    let grid = surrogate.manifest().features.grid;
    let (mut mixed_cvae, _) = Cvae::load(&mixed_dir, &grid)?;
    let (expert_cvae, _) = Cvae::load(&expert_dir, &grid)?;
    let records = platform.records(&all_ids).await?;
    let windows = build_windows(&grid, &records, &mut surrogate, mixed_cvae.spec().history)?;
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

    let layouts = distinct_layouts(&grid, budget.held_out, HELD_OUT_SEED);
    let stage1 = StageOne {
        held_out: evaluate_policy(
            &mut surrogate,
            &grid,
            budget.held_out,
            HELD_OUT_SEED,
            GuardRule::Greedy,
        ),
        examples: examples(&mut surrogate, &grid, &layouts),
        job: stage1_job,
    };

    let mut stage3 = Vec::with_capacity(SCENARIOS.len());
    let mut main_policy = None;
    for scenario in &SCENARIOS {
        say(&format!("seed {seed}: Stage III {}", scenario.key));
        let (cvae_version, cvae) = match scenario.encoder {
            Encoder::Mixed => (&stage2.mixed.job.model_version, &mixed_cvae),
            Encoder::Expert => (&stage2.expert.job.model_version, &expert_cvae),
        };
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
            steps: budget.shared_steps,
            seed,
            checkpoints: Some(Checkpoints {
                every_steps: budget.checkpoint_every,
                layouts: budget.checkpoint_layouts,
                ..Checkpoints::default()
            }),
            ..base
        };
        let job = platform
            .run_job(JobSpec {
                stage: Stage::Shared,
                config: serde_json::to_value(&config)?,
                trial_ids: &[],
                publish_as: &format!("shared-{}", scenario.key.replace('_', "-")),
                inputs: &[
                    ("pretrain", pretrain_version.as_str()),
                    ("cvae", cvae_version.as_str()),
                ],
            })
            .await?;
        let policy = Policy::load(&platform.fetch(&job.job.model_version).await?)?;
        let setup = Setup {
            grid,
            assist: scenario.assist(),
            surrogate: surrogate.net().clone(),
            cvae: Some(cvae.clone()),
            z1: scenario.z1,
        };
        let tests = test_episodes(&layouts, &[scenario.eval_human], seed);
        let mut referee = Referee::new(&setup, GuardRule::default());
        let shared = first(score(&mut referee, Team::Shared(policy.net()), &tests))?;
        let stage_one = first(score(&mut referee, Team::AgentAlone, &tests))?;
        if scenario.key == MAIN {
            main_policy = Some((policy, setup, job.job.model_version.clone()));
        }
        stage3.push(ScenarioRun {
            scenario,
            job,
            shared,
            stage_one,
        });
    }

    say(&format!("seed {seed}: Stage IV"));
    let (policy, setup, version) = main_policy.context("the main scenario ran")?;
    // The trials' encoder and surrogate serve the live versions: this seed's.
    platform.promote(&pretrain_version).await?;
    platform.promote(&stage2.mixed.job.model_version).await?;
    platform
        .await_encoder(&stage2.mixed.job.model_version)
        .await?;
    let platform_eval = platform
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
    let rule = GuardRule::default();
    let validate = |tests: &[TestEpisode]| validation_for(&grid, tests, VALIDATION_SEED + seed);
    let fixed = compare(
        &setup,
        policy.net(),
        &fixed_tests,
        &validate(&fixed_tests),
        rule,
    );
    let held_out_tests = test_episodes(&layouts, &STAGE_FOUR_HUMANS, seed + 1);
    let held_out = compare(
        &setup,
        policy.net(),
        &held_out_tests,
        &validate(&held_out_tests),
        rule,
    );
    Ok(SeedRun {
        seed,
        stage1,
        stage2,
        stage3,
        stage4: StageFour {
            platform: platform_eval,
            layout,
            fixed,
            held_out,
        },
    })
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
