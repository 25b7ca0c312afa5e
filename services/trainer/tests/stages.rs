//! The learning stages end to end: the cVAE learns who the human is, and the
//! shipped models meet their targets.

use std::path::PathBuf;

use tandem_env::human::Preset;
use tandem_env::{GridConfig, GuardRule};
use tandem_models::{Cvae, InputLayout, Policy};
use tandem_trainer::cvae::{CvaeConfig, ProbeReport, Windows, build_windows, train_cvae};
use tandem_trainer::eval::{EvalSet, distinct_layouts, evaluate};
use tandem_trainer::humans::HumanSource;
use tandem_trainer::pretrain::PretrainConfig;
use tandem_trainer::record::{StepRecord, record_manual};
use tandem_trainer::shaping::{
    Referee, ShapingRow, Team, compare, score, test_episodes, validation_for,
};
use tandem_trainer::shared::{Checkpoints, Setup, SharedConfig, SharedTrained, train_shared};

fn asset(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../models/assets")
        .join(name)
}

fn shipped_stage_one() -> Policy {
    Policy::load(&asset("pretrain")).unwrap()
}

/// Stage II's test data: trials of each preset.
const TRIALS_PER_HUMAN: usize = 30;
/// How far below the likelihood-ratio classifier's it may be. The target is
/// 0.05 and is met with the full budget (docs/learning.md, "What z1 knows":
/// +0.017 on eight seeds, 60 trials a human, 20 epochs); this test's 30
/// trials and 6 epochs measured 0.09 below.
const Z1_BELOW_LIKELIHOOD_RATIO: f64 = 0.15;

/// Stage II's test windows of `history` steps: `TRIALS_PER_HUMAN` simulated
/// trials of every preset, errors against the shipped Stage I policy.
fn stage_two_windows(grid: &GridConfig, history: usize) -> Windows {
    let records = four_humans(grid, TRIALS_PER_HUMAN, 21);
    build_windows(grid, &records, &mut shipped_stage_one(), history).unwrap()
}

/// Simulated manual trials of every preset, `trials` each.
fn four_humans(grid: &GridConfig, trials: usize, seed: u64) -> Vec<StepRecord> {
    let mut records = Vec::new();
    for (k, preset) in Preset::ALL.into_iter().enumerate() {
        let mut human = preset.build();
        records.extend(record_manual(
            grid,
            human.as_mut(),
            preset.name(),
            trials,
            seed + k as u64,
            None,
        ));
    }
    records
}

/// Stage II's default encoder learns something of who the human is: on
/// trials it never trained on, a probe of its `z1` tells the four presets
/// apart better than one of an untrained encoder of the same shape, and not
/// far below the likelihood-ratio classifier that knows the presets'
/// definitions. An encoder that ignored the human's actions, or a probe
/// scored by plain accuracy (the random human's long trials are most
/// windows), fails it.
#[test]
fn z1_tells_the_four_humans_apart_better_than_an_untrained_encoder() {
    let grid = GridConfig::default();
    let config = CvaeConfig {
        epochs: 6,
        seed: 5,
        ..CvaeConfig::default()
    };
    let windows = stage_two_windows(&grid, config.history);
    assert_eq!(windows.trials.len(), 4 * TRIALS_PER_HUMAN);
    let mut trained = train_cvae(&grid, &windows, &config, |_, _, _| {}).unwrap();
    let last = *trained.val_loss.last().unwrap();
    assert!(
        last < trained.initial_val_loss,
        "validation loss {} -> {last}",
        trained.initial_val_loss
    );
    let probes = ProbeReport::new(&mut trained, &windows);
    assert_eq!(
        probes.classes,
        ["expert", "least-noisy", "medium", "random"]
    );
    let (z1, untrained, lr) = (
        probes.trained.unwrap(),
        probes.untrained.unwrap(),
        probes.likelihood_ratio.unwrap(),
    );
    // Training must add something over the untrained encoder. The issue's
    // target is 0.3 above it, more than even the likelihood-ratio
    // classifier is (docs/learning.md, "What z1 knows": +0.14 and +0.12);
    // a collapsed encoder (z1 the same for everyone, 0.25) falls below the
    // untrained one's ~0.27.
    assert!(z1 > untrained, "{probes:?}");
    assert!(z1 >= lr - Z1_BELOW_LIKELIHOOD_RATIO, "{probes:?}");
    assert!(probes.raw_window.unwrap() > 0.25, "{probes:?}");
    let keys: Vec<&str> = probes.metrics().iter().map(|(k, _)| *k).collect();
    assert_eq!(keys.len(), 4, "{keys:?}");
}

/// The noise on the grid features keeps Stage II off the training trials'
/// layouts: with the paper's small noise on every input the networks learn
/// which layout a window is from, and the validation loss is worse after
/// the same epochs on the same windows and seed. A trainer that left the
/// features' noise at the classes' (or did not apply it) fails.
#[test]
fn noise_on_the_grid_features_keeps_the_cvae_from_learning_the_layouts() {
    let grid = GridConfig::default();
    let config = CvaeConfig {
        epochs: 6,
        seed: 5,
        ..CvaeConfig::default()
    };
    let paper_noise = CvaeConfig {
        state_noise_std: config.noise_std,
        ..config.clone()
    };
    assert!(config.state_noise_std > paper_noise.state_noise_std);
    let windows = stage_two_windows(&grid, config.history);
    let last_val = |config: &CvaeConfig| {
        let trained = train_cvae(&grid, &windows, config, |_, _, _| {}).unwrap();
        *trained.val_loss.last().unwrap()
    };
    let (noised, paper) = (last_val(&config), last_val(&paper_noise));
    assert!(noised < paper, "validation loss {noised} against {paper}");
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
    let summary = evaluate(&mut policy, &set, GuardRule::Greedy);
    assert!(summary.success_rate >= 0.97, "{summary:?}");
    assert!(summary.return_ratio >= 0.95, "{summary:?}");
}

fn shipped_shared_setup() -> (Policy, Setup) {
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
    (shared, setup)
}

fn rate(rows: &[ShapingRow], human: Preset) -> f64 {
    let row = rows.iter().find(|r| r.human == human).unwrap();
    row.follow_optimal.unwrap()
}

/// The shipped Stage I policy, acting greedily as the paper's does, leaves
/// some of these layouts unfinished, and for both reasons the loop guard
/// exists (a blocked action repeated, circling); under the guard it finishes
/// every one, and loses no return on the others.
#[test]
fn the_loop_guard_finishes_what_the_greedy_stage_one_policy_loops_on() {
    let grid = GridConfig::default();
    let set = EvalSet::new(&grid, distinct_layouts(&grid, 1000, 101));
    let mut policy = shipped_stage_one();
    let greedy = evaluate(&mut policy, &set, GuardRule::Greedy);
    let guarded = evaluate(&mut policy, &set, GuardRule::Guarded);
    let f = greedy.failures;
    assert!(f.blocked_repeat > 0 && f.circling > 0, "{greedy:?}");
    assert_eq!(guarded.failures.total(), 0, "{guarded:?}");
    assert_eq!(guarded.success_rate, 1.0);
    assert!(
        guarded.return_ratio > greedy.return_ratio,
        "{guarded:?} {greedy:?}"
    );
    // Ruling out blocked actions alone leaves the circles.
    let blocked = evaluate(&mut policy, &set, GuardRule::Blocked);
    assert_eq!(blocked.failures.blocked_repeat, 0, "{blocked:?}");
    assert!(blocked.failures.circling > 0, "{blocked:?}");
}

/// On common episodes (same layouts, same human draws) the shipped team —
/// `π_sh` under the loop guard — scores more ΣR1 than the agent alone and
/// than the copilot (α chosen on other layouts), with a paired interval
/// above zero for the good humans, finishes every episode, and stays within
/// 1 % of the exact optimum.
#[test]
fn the_shipped_team_beats_the_agent_alone_and_the_copilot() {
    let (shared, setup) = shipped_shared_setup();
    let layouts = distinct_layouts(&setup.grid, 120, 5151);
    let humans = [Preset::Expert, Preset::LeastNoisy, Preset::Medium];
    let tests = test_episodes(&layouts, &humans, 17);
    let validation = validation_for(&setup.grid, &tests, 77);
    assert!(
        validation
            .iter()
            .all(|v| !layouts.iter().any(|l| l == &v.layout)),
        "the copilot's α is never chosen on a test layout"
    );
    let c = compare(
        &setup,
        shared.net(),
        &tests,
        &validation,
        GuardRule::Guarded,
    );
    for m in c.members.iter().filter(|m| m.member != "human_alone") {
        assert!(m.effect.mean > 0.0, "{m:?}");
        if m.human != Preset::Medium {
            assert_eq!(m.verdict, "beats", "{m:?}");
        }
    }
    for human in humans {
        let team = c.row("shared", human).unwrap();
        assert_eq!(team.failures.total(), 0, "{team:?}");
        assert!(
            team.mean_r1 >= 0.99 * team.mean_optimum,
            "{human}: {}",
            team.mean_r1
        );
        let alone = c.row("human_alone", human).unwrap();
        if human != Preset::Expert {
            assert!(team.mean_r1 > alone.mean_r1, "{human}");
        }
    }
}

/// A policy that ignores `a_H` follows optimal proposals exactly as often as
/// its masked twin; the shipped `π_sh` must follow them clearly more often
/// than that twin and than the human-blind Stage I policy, on the same
/// episodes, without taking bad advice or losing the goal.
#[test]
fn the_shipped_shared_policy_takes_good_advice_that_blind_policies_do_not() {
    let (shared, setup) = shipped_shared_setup();
    let layouts = distinct_layouts(&setup.grid, 60, 4242);
    let tests = test_episodes(&layouts, &[Preset::Expert, Preset::Medium], 9);
    let mut referee = Referee::new(&setup, GuardRule::default());
    let with = score(&mut referee, Team::Shared(shared.net()), &tests);
    let masked = score(&mut referee, Team::Masked(shared.net()), &tests);
    let blind = score(&mut referee, Team::AgentAlone, &tests);
    for human in [Preset::Expert, Preset::Medium] {
        let (w, m, b) = (
            rate(&with, human),
            rate(&masked, human),
            rate(&blind, human),
        );
        assert!(w > m + 0.05, "{human}: follow|optimal {w} vs masked {m}");
        assert!(w > b + 0.2, "{human}: follow|optimal {w} vs Stage I {b}");
    }
    for row in &with {
        assert!(row.success_rate >= 0.95, "{row:?}");
        if let Some(bad) = row.follow_not_optimal {
            assert!(bad <= 0.1, "{}: follows bad advice {bad}", row.human);
        }
    }
}

/// The human alone with the random preset rarely finishes, the expert
/// alone always does: the baseline teams measure what they say.
#[test]
fn the_baselines_behave_as_their_definitions_say() {
    let (_, setup) = shipped_shared_setup();
    let layouts = distinct_layouts(&setup.grid, 30, 99);
    let tests = test_episodes(&layouts, &[Preset::Expert, Preset::Random], 3);
    // The baselines as defined, acting greedily: the loop guard would take
    // another way out of a cell the human's action already led out of.
    let mut referee = Referee::new(&setup, GuardRule::Greedy);
    let alone = score(&mut referee, Team::HumanAlone, &tests);
    let (expert, random) = (&alone[0], &alone[1]);
    assert_eq!(expert.success_rate, 1.0, "{expert:?}");
    // The expert alone reaches the optimum of every layout (idle ticks move nothing).
    assert!((expert.r1_ratio - 1.0).abs() < 1e-9, "{expert:?}");
    assert!(random.success_rate < 0.5, "{random:?}");
    assert_eq!(expert.follow_optimal, None);
    // The copilot with α → 0 keeps only the best action: the Stage I policy.
    let blind = score(&mut referee, Team::AgentAlone, &tests);
    let strict = score(&mut referee, Team::Copilot(1e-9), &tests);
    for (b, c) in blind.iter().zip(&strict) {
        assert_eq!(b.mean_r1, c.mean_r1);
        assert_eq!(b.follow_optimal, c.follow_optimal);
    }
    // With α → 1 every action is kept and the human's is executed.
    let loose = score(&mut referee, Team::Copilot(1.0), &tests);
    assert_eq!(loose[0].follow_optimal, Some(1.0));
    assert_eq!(loose[1].follow_not_optimal, Some(1.0));
}

/// What a short Stage III run from the shipped Stage I policy scores on
/// held-out episodes of one human, beside the Stage I policy on the same ones.
struct ShortRun {
    trained: SharedTrained,
    shared: Vec<ShapingRow>,
    blind: Vec<ShapingRow>,
}

/// Trains `π_sh` on an expert and a medium human with `config`'s settings,
/// then scores it and Stage I on `human`'s episodes (drawn from `seed`) on held-out layouts.
fn short_stage_three_run(
    config: SharedConfig,
    layout_seed: u64,
    human: Preset,
    seed: u64,
) -> ShortRun {
    let (_, mut setup) = shipped_shared_setup();
    let surrogate = shipped_stage_one();
    let config = SharedConfig {
        humans: vec![
            HumanSource::Preset(Preset::Expert),
            HumanSource::Preset(Preset::Medium),
        ],
        ..config
    };
    let trained = train_shared(
        &config,
        surrogate.net(),
        0.01,
        setup.cvae.clone(),
        None,
        |_, _| true,
    )
    .unwrap();
    setup.z1 = config.z1;
    let layouts = distinct_layouts(&setup.grid, 60, layout_seed);
    let tests = test_episodes(&layouts, &[human], seed);
    // What the training learned, scored as the policy acts on its own: a
    // briefly trained policy circles, and the guard's ways out of a circle
    // are not the policy's choices.
    let mut referee = Referee::new(&setup, GuardRule::Greedy);
    let shared = score(&mut referee, Team::Shared(&trained.net), &tests);
    let blind = score(&mut referee, Team::AgentAlone, &tests);
    ShortRun {
        trained,
        shared,
        blind,
    }
}

/// Stage III learns to take the human's good advice: a short run from the
/// Stage I policy follows optimal proposals more often than the Stage I
/// policy does on the same episodes (the warm start begins exactly there).
#[test]
fn a_short_stage_three_run_raises_follow_given_optimal_above_the_baseline() {
    let config = SharedConfig {
        steps: 150_000,
        seed: 11,
        ..SharedConfig::default()
    };
    let ShortRun { shared, blind, .. } = short_stage_three_run(config, 777, Preset::Expert, 5);
    let (s, b) = (rate(&shared, Preset::Expert), rate(&blind, Preset::Expert));
    assert!(
        s > b + 0.03,
        "follow|optimal after training {s}, Stage I {b}"
    );
    assert!(shared[0].success_rate >= 0.95, "{:?}", shared[0]);
}

/// Planner guidance teaches the human's role: a short guided run from the
/// Stage I policy follows a noisy human's optimal proposals far more often
/// than the Stage I policy does on the same episodes, and takes its bad
/// proposals hardly more often (a policy that just copied `a_H` would take
/// them all).
#[test]
fn a_short_guided_stage_three_run_follows_good_advice_and_refuses_bad_advice() {
    let config = SharedConfig {
        steps: 100_000,
        seed: 12,
        ..SharedConfig::default().guided()
    };
    let ShortRun {
        trained,
        shared,
        blind,
    } = short_stage_three_run(config, 778, Preset::Medium, 6);
    assert!(trained.progress.loss.guide > 0.0, "the guidance term ran");
    let (s, b) = (rate(&shared, Preset::Medium), rate(&blind, Preset::Medium));
    assert!(
        s > b + 0.15,
        "follow|optimal after guided training {s}, Stage I {b}"
    );
    let (bad, blind_bad) = (
        shared[0].follow_not_optimal.unwrap(),
        blind[0].follow_not_optimal.unwrap(),
    );
    assert!(
        bad <= blind_bad + 0.08,
        "follows bad advice {bad}, Stage I {blind_bad}"
    );
    assert!(shared[0].success_rate >= 0.95, "{:?}", shared[0]);
}

/// DESIGN §5's hyper-parameters are the defaults of each stage.
#[test]
fn the_design_hyper_parameters_are_the_defaults() {
    let stage_one = PretrainConfig::default();
    let p = &stage_one.ppo;
    assert_eq!((p.batch_size, p.learning_rate, p.gamma), (32, 1e-3, 0.99));
    assert_eq!(p.hidden, [64, 64]);
    assert_eq!((p.gae_lambda, p.clip_range, p.n_epochs), (0.95, 0.2, 10));
    assert_eq!(p.n_envs * p.n_steps, 2048);
    assert_eq!(p.max_grad_norm, 0.5);
    let cvae = CvaeConfig::default();
    assert_eq!((cvae.batch_size, cvae.learning_rate), (5, 5e-4));
    assert_eq!(cvae.train_fraction, 0.7);
    let spec = tandem_models::CvaeSpec::paper(&GridConfig::default());
    assert_eq!((spec.history, spec.z_dim), (2, 5));
    // The paper's Stage II stays one call away; the default differs by
    // measurement (docs/learning.md, "What z1 knows").
    let paper = CvaeConfig::paper();
    assert_eq!(
        (paper.history, paper.kl_weight, paper.balance),
        (2, 1.0, false)
    );
    assert_eq!(
        paper.objective,
        tandem_trainer::cvae::Objective::Reconstruct
    );
    // One white noise for every input, the paper's 0.05.
    assert_eq!((paper.noise_std, paper.state_noise_std), (0.05, 0.05));
    let shared = SharedConfig::default();
    let p = &shared.ppo;
    assert_eq!((p.batch_size, p.learning_rate), (64, 1e-4));
    assert_eq!(shared.steps, 500_000);
    assert_eq!(shared.assist, tandem_env::AssistConfig::default());
    assert_eq!((shared.assist.c1, shared.assist.c2), (10.0, 10.0));
}

/// Checkpoints play the policy as it stands on the same held-out episodes
/// each time: every `every_steps` and after the last update, reported to
/// the caller as they happen, the last one the trained policy itself.
#[test]
fn checkpoints_play_the_policy_as_it_stands_on_fixed_held_out_episodes() {
    let (_, setup) = shipped_shared_setup();
    let surrogate = shipped_stage_one();
    let humans = [Preset::Expert, Preset::Random];
    let config = SharedConfig {
        steps: 10_240,
        seed: 3,
        humans: humans.into_iter().map(HumanSource::Preset).collect(),
        checkpoints: Some(Checkpoints {
            every_steps: 4_096,
            layouts: 8,
            seed: 99,
        }),
        ..SharedConfig::default()
    };
    let mut reported = Vec::new();
    let trained = train_shared(
        &config,
        surrogate.net(),
        0.01,
        setup.cvae.clone(),
        None,
        |p, checkpoint| {
            if let Some(c) = checkpoint {
                assert_eq!(c.steps, p.steps);
                reported.push(*c);
            }
            true
        },
    )
    .unwrap();
    let steps: Vec<u64> = trained.checkpoints.iter().map(|c| c.steps).collect();
    assert_eq!(steps, [4_096, 8_192, 10_240], "updates of 2,048 steps");
    assert_eq!(reported, trained.checkpoints);
    // The last: the trained policy on 8 layouts × the training presets,
    // scored here by the referee on its own.
    let layouts = distinct_layouts(&setup.grid, 8, 99);
    let tests = test_episodes(&layouts, &humans, 100);
    let mut referee = Referee::new(&setup, GuardRule::default());
    let rows = score(&mut referee, Team::Shared(&trained.net), &tests);
    let episodes: usize = rows.iter().map(|r| r.episodes).sum();
    assert_eq!(episodes, 16);
    let mean_r1 = rows
        .iter()
        .map(|r| r.mean_r1 * r.episodes as f64)
        .sum::<f64>()
        / 16.0;
    let last = trained.checkpoints.last().unwrap();
    assert!(
        (last.mean_r1 - mean_r1).abs() < 1e-9,
        "{last:?} vs {mean_r1}"
    );
    assert!(last.r1_ratio > 0.5 && last.r1_ratio <= 1.0, "{last:?}");
}
