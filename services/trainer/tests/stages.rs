//! The learning stages end to end: the cVAE learns who the human is, and the
//! shipped models meet their targets.

use std::path::PathBuf;

use tandem_env::GridConfig;
use tandem_env::human::Preset;
use tandem_models::{Cvae, InputLayout, Policy};
use tandem_trainer::cvae::{CvaeConfig, build_windows, linear_probe, train_cvae};
use tandem_trainer::eval::{EvalSet, distinct_layouts, evaluate};
use tandem_trainer::pretrain::PretrainConfig;
use tandem_trainer::record::record_manual;
use tandem_trainer::shared::{Setup, SharedConfig, stage_four};

fn asset(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../models/assets")
        .join(name)
}

fn shipped_stage_one() -> Policy {
    Policy::load(&asset("pretrain")).unwrap()
}

#[test]
fn the_cvae_learns_and_z1_tells_expert_from_random_humans() {
    let grid = GridConfig::default();
    let mut surrogate = shipped_stage_one();
    let mut records = Vec::new();
    for (preset, seed) in [(Preset::Expert, 21), (Preset::Random, 22)] {
        let mut human = preset.build();
        records.extend(record_manual(
            &grid,
            human.as_mut(),
            preset.name(),
            20,
            seed,
            None,
        ));
    }
    let windows = build_windows(&grid, &records, &mut surrogate).unwrap();
    assert_eq!(windows.trials.len(), 40);
    let config = CvaeConfig {
        epochs: 8,
        seed: 5,
        ..CvaeConfig::default()
    };
    let mut trained = train_cvae(&grid, &windows, &config, |_, _, _| {}).unwrap();
    let last = *trained.val_loss.last().unwrap();
    assert!(
        last < 0.7 * trained.initial_val_loss,
        "validation loss {} -> {last}",
        trained.initial_val_loss
    );
    // Held-out trials: the probe is fitted on the training trials' z1 only.
    let accuracy = linear_probe(&mut trained, &windows, "expert").unwrap();
    assert!(accuracy >= 0.8, "probe accuracy {accuracy}");
}

#[test]
fn the_shipped_stage_one_policy_meets_its_targets_on_held_out_layouts() {
    let mut policy = shipped_stage_one();
    let config: PretrainConfig =
        serde_json::from_value(policy.manifest().training.clone()).unwrap();
    policy
        .manifest()
        .check(&config.grid, InputLayout::Grid)
        .unwrap();
    // The test layouts training excluded, rebuilt from the recorded seed.
    let set = EvalSet::new(
        &config.grid,
        distinct_layouts(&config.grid, config.eval_layouts, config.eval_seed),
    );
    assert_eq!(set.layouts().len(), 200);
    let summary = evaluate(&mut policy, &set);
    assert!(summary.success_rate >= 0.97, "{summary:?}");
    assert!(summary.return_ratio >= 0.95, "{summary:?}");
}

#[test]
fn the_shipped_shared_policy_reaches_the_goal_and_follows_better_humans_more() {
    let shared = Policy::load(&asset("shared")).unwrap();
    let config: SharedConfig = serde_json::from_value(shared.manifest().training.clone()).unwrap();
    let (cvae, _) = Cvae::load(&asset("cvae"), &config.grid).unwrap();
    let setup = Setup {
        grid: config.grid,
        assist: config.assist,
        surrogate: shipped_stage_one().net().clone(),
        cvae: Some(cvae),
        z1: config.z1,
    };
    let rows = stage_four(
        &setup,
        shared.net(),
        &[Preset::Random, Preset::Medium, Preset::LeastNoisy],
        100,
        77,
    );
    let (random, medium, least) = (&rows[0], &rows[1], &rows[2]);
    assert!(medium.success_rate >= 0.95, "{medium:?}");
    assert!(
        least.follow_rate > random.follow_rate,
        "{least:?} vs {random:?}"
    );
}
